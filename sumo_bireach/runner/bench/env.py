"""``sumo-bireach bench env``: the Gymnasium environment's step against the controller's own.

The same scenarios (``networks/synthetic`` and the first two other networks under
``networks/``, as ``bench sweep`` picks them; scenarios 0..``scenarios``-1 of root seed 0) are
driven with the same actions (``naive``'s accelerations, recorded once per scenario) two ways,
interleaved scenario by scenario (which goes first alternates) over ``rounds`` rounds:

- ``loop``: ``run_episode`` with a planner that replays the recorded accelerations; a step is
  the time from one ``plan()`` call to the next (the loop's own work: speed command, SUMO step,
  ego measurement, end check, sensing, and the replay's list lookup);
- ``env``: ``gymnasium.make("sumo_bireach/OccludedIntersection-v0")`` stepped with the same
  actions; a step is one ``env.step()`` (its wrappers, the encoding, the reward and ``info``
  included; ``reset`` excluded, and with it the feasibility search, which is off).

Reported: the median (and 90th percentile) milliseconds per step of each, and the ratio of
the medians env / loop (the target is at most :data:`TARGET_RATIO`). The replayed runs must end
as naive's did (a check that the two drive the same episodes).
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path
from typing import ClassVar

import numpy as np

from ...config import Config
from ...errors import BireachError, InputError
from ...network import load_roadmap
from ...planners.base import Command, Planner
from ...scenario import generate_scenario
from ..episode.loop import run_episode
from .sweep import bench_networks

SCENARIOS = 5
ROUNDS = 3
ROOT_SEED = 0
TARGET_RATIO = 1.2


class _Replay(Planner):
    """Replays ``accels`` step by step and stamps the clock at every call."""

    name = "replay"
    accels: ClassVar[list[float]] = []
    stamps: ClassVar[list[float]] = []

    def _plan(self, obs) -> Command:
        self.stamps.append(time.perf_counter())
        return Command(self.accels[len(self.stamps) - 1])


def _loop_steps_ms(rm, sc, config: Config, accels: list[float]) -> tuple[list[float], dict]:
    stamps: list[float] = []
    cls = type("Replay", (_Replay,), {"accels": accels, "stamps": stamps})
    row = run_episode(rm, sc, "replay", config, planner_factory=cls).row
    return list(np.diff(stamps) * 1e3), row


def _env_steps_ms(env, sc, accels: list[float]) -> tuple[list[float], dict]:
    env.reset(seed=sc.root_seed, options={"network": str(sc.network_path),
                                          "scenario_index": sc.index})
    out = []
    for a in accels:
        action = np.array([a], dtype=np.float64)
        t0 = time.perf_counter()
        _, _, terminated, truncated, info = env.step(action)
        out.append((time.perf_counter() - t0) * 1e3)
        if terminated or truncated:
            return out, info["row"]
    raise BireachError(f"bench env: {sc.network} #{sc.index}: the replay did not end the episode")


def run_bench_env(config: Config, scenarios: int = SCENARIOS, rounds: int = ROUNDS,
                  root: Path = Path("networks")) -> dict:
    """The measurement (see the module docstring) as a dict of its numbers."""
    if scenarios < 1:
        raise InputError(f"--scenarios: must be at least 1, got {scenarios}")
    if rounds < 1:
        raise InputError(f"--rounds: must be at least 1, got {rounds}")
    import gymnasium as gym

    from ...env import ENV_ID

    times: dict[str, list[float]] = {"loop": [], "env": []}
    with tempfile.TemporaryDirectory(prefix="bench-env-") as tmp:
        nets = bench_networks(Path(tmp), root)
        cases = []
        for ref in nets:
            rm = load_roadmap(ref.path, config.world)
            for i in range(scenarios):
                sc = generate_scenario(rm, ROOT_SEED, i, config)
                res = run_episode(rm, sc, "naive", config, record=True)
                if res.row["outcome"] == "error":
                    raise BireachError(f"bench env: naive failed on {rm.name} #{i}: "
                                       f"{res.row['error']}")
                cases.append((rm, sc, [r.command.accel_mps2 for r in res.steps], res.row))
        env = gym.make(ENV_ID, network=str(nets[0].path), config=config, feasibility=False)
        try:
            for rnd in range(rounds):
                for k, (rm, sc, accels, naive_row) in enumerate(cases):
                    order = ("loop", "env") if (rnd + k) % 2 == 0 else ("env", "loop")
                    for how in order:
                        if how == "loop":
                            steps, row = _loop_steps_ms(rm, sc, config, accels)
                        else:
                            steps, row = _env_steps_ms(env, sc, accels)
                        if (row["outcome"], row["steps"]) != (naive_row["outcome"],
                                                              naive_row["steps"]):
                            raise BireachError(f"bench env: {how} on {rm.name} #{sc.index} "
                                               f"ended {row['outcome']} after {row['steps']} "
                                               f"steps, naive {naive_row['outcome']} after "
                                               f"{naive_row['steps']}")
                        times[how].extend(steps)
        finally:
            env.close()
    med = {k: float(np.median(v)) for k, v in times.items()}
    return {"networks": [n.name for n in nets], "scenarios": scenarios, "rounds": rounds,
            "steps": {k: len(v) for k, v in times.items()},
            "median_ms": {k: round(v, 4) for k, v in med.items()},
            "p90_ms": {k: round(float(np.percentile(v, 90)), 4) for k, v in times.items()},
            "ratio": round(med["env"] / med["loop"], 3), "target_ratio": TARGET_RATIO}


def format_bench_env(res: dict) -> str:
    """The measurement as a few lines of text."""
    lines = [f"bench env: {len(res['networks'])} networks ({', '.join(res['networks'])}) x "
             f"{res['scenarios']} scenarios, root seed {ROOT_SEED}, naive's actions; "
             f"{res['rounds']} rounds, interleaved; steps timed: {res['steps']['env']} env, "
             f"{res['steps']['loop']} loop", "",
             f"{'':<24}{'median ms/step':>16}{'p90 ms/step':>14}"]
    for key, label in (("loop", "run_episode loop"), ("env", "environment step")):
        lines.append(f"{label:<24}{res['median_ms'][key]:>16.3f}{res['p90_ms'][key]:>14.3f}")
    ok = "meets" if res["ratio"] <= res["target_ratio"] else "MISSES"
    lines += ["", f"ratio env / loop (medians): {res['ratio']:.3f} (target <= "
                  f"{res['target_ratio']:g}: {ok})"]
    return "\n".join(lines)


def bench_env_command(config: Config, *, scenarios: int = SCENARIOS, rounds: int = ROUNDS,
                      as_json: bool = False, root: Path = Path("networks")) -> int:
    """``sumo-bireach bench env [--scenarios N] [--rounds R] [--json]``: :func:`run_bench_env`
    (on the networks under ``root``), printed as text or JSON."""
    res = run_bench_env(config, scenarios=int(scenarios), rounds=int(rounds), root=root)
    print(json.dumps(res) if as_json else format_bench_env(res))
    return 0
