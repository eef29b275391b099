"""``OccludedIntersectionEnv``: one scenario of ``sumo-bireach run`` as a Gymnasium environment,
one step per controller step (``sim.step_s``).

The episode is the one ``run`` simulates (``runner.episode.loop.EpisodeStepper``, the same code
as ``run_episode``): ``reset(seed=S, options={"network": N, "scenario_index": I})`` is the
scenario of ``sumo-bireach run N --seed S --index I``, the action is the acceleration a
planner's :class:`~sumo_bireach.planners.base.Command` carries, and the finished episode is the
same result row.
"""

from __future__ import annotations

import math
import time
import weakref
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..config import Config, resolve_config
from ..errors import BireachError, InputError
from ..network import Movement, RoadMap, load_roadmap
from ..planners.base import Command, Observation
from ..runner.episode.feasibility import applies, feasibility_plan, feasible_text
from ..runner.episode.loop import EpisodeStepper, StepRecord
from ..runner.episode.rows import base_row
from ..scenario import Scenario, generate_scenario, validate_scenario
from .encoding import ObservationEncoder, ObservationLayout, one_acceleration
from .reward import RewardWeights

OPTIONS = ("network", "scenario_index")
FEASIBILITY_CACHE_MAX = 256  # verdicts an environment keeps, by (network folder, seed, index)

# libsumo runs one simulation per process: the stepper that holds it, and its environment.
_holder: dict[str, Any] = {"stepper": None, "env": None}


class OccludedIntersectionEnv(gym.Env):
    """An occluded intersection of sumo-bireach as a Gymnasium environment
    (``sumo_bireach/OccludedIntersection-v0``).

    The agent drives the ego's acceleration, every ``sim.step_s`` (0.1 s), through the same
    controller, sensor and end checks as ``sumo-bireach run``; SUMO drives the others.

    - Action: ``Box(accel_min_mps2, accel_max_mps2, (1,), float32)``, the ego's acceleration
      (m/s²) for the next step. Outside the limits it is clipped to them (as the planner base
      clips a command); NaN or infinite is a ``ValueError``. A float64 action is used exactly
      (:class:`~sumo_bireach.env.PlannerPolicy` relies on it).
    - Observation: the ``Dict`` of :mod:`sumo_bireach.env.encoding`, encoded from the same
      :class:`~sumo_bireach.planners.base.Observation` a planner gets (:attr:`observation`).
    - Reward: :class:`~sumo_bireach.env.reward.RewardWeights` (progress, goal, collision,
      timeout, comfort).
    - ``terminated`` at the goal or a collision, ``truncated`` at the timeout (``sim.timeout_s``).
    - ``info``: ``network``, ``root_seed``, ``scenario_index``, ``t_s`` (scenario time, s),
      ``outcome`` ('' while the episode goes on, then a word of ``records.OUTCOMES``: goal,
      collision or timeout), ``feasible`` (runs.csv's words: 'true', 'false', or '' when not
      computed), ``reward_terms`` (after a step); at the end also ``row``, the result row
      (:meth:`result_row`).

    Seeding: ``reset(seed=S)`` makes S the scenario's root seed, with ``scenario_index`` 0
    unless the options give one; each later ``reset()`` without a seed takes the next index of
    the same root seed. A first reset without any seed draws the root seed from
    :attr:`np_random`. With several networks and no ``options["network"]``, each reset draws one
    from :attr:`np_random`.

    libsumo runs one simulation per process: a reset closes the SUMO session of any other
    environment of the process (it takes over; that one's next ``step`` raises
    ``gymnasium.error.ResetNeeded``). Run environments side by side in subprocesses
    (``gymnasium.vector.AsyncVectorEnv``), and close an environment before ``run_episode`` runs
    in the same process. ``close()`` ends the session.

    Args:
        network: a network folder, or several (each reset picks one, see above); may be left
            out when every reset names one in ``options["network"]``.
        config: a :class:`Config`, a TOML file's path, or None (the defaults).
        config_sets: ``SECTION.KEY=VALUE`` overrides over ``config`` (as ``--set``).
        reward: the reward's weights, or a dict of some of them.
        layout: the observation's sizes (:class:`~sumo_bireach.env.encoding.ObservationLayout`).
        feasibility: compute each scenario's ``feasible`` verdict at reset (the exact oracle's
            search as ``run`` does, about 20 ms and up to 50; cached per scenario); False leaves
            it ''.
        truth: put the scenario's truth into :attr:`observation` (for planners that use the
            oracle through :class:`~sumo_bireach.env.PlannerPolicy`); never into the encoded
            observation.
        record: keep every step (:meth:`steps`), as ``run --trace`` does.
        planner: the ``planner`` column of the rows (default ``policy``).
        planner_source: their ``planner_source`` column.
        render_mode: None, or ``"rgb_array"`` (a key frame as ``run --plot`` draws it).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, network: str | Path | Sequence[str | Path] | None = None, *,
                 config: Config | str | Path | None = None, config_sets: Sequence[str] = (),
                 reward: RewardWeights | dict[str, float] | None = None,
                 layout: ObservationLayout | None = None, feasibility: bool = True,
                 truth: bool = False, record: bool = False, planner: str = "policy",
                 planner_source: str = "", render_mode: str | None = None) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise InputError(f"render_mode {render_mode!r}: expected None or one of "
                             f"{', '.join(self.metadata['render_modes'])}")
        self.render_mode = render_mode
        self.config = resolve_config(config, config_sets)
        self.networks = _network_paths(network)
        if isinstance(reward, dict):
            reward = RewardWeights.from_dict(reward)
        self.reward_weights = reward if reward is not None else RewardWeights()
        if not isinstance(self.reward_weights, RewardWeights):
            raise InputError(f"reward: expected RewardWeights or a dict, got {reward!r}")
        self.encoder = ObservationEncoder(self.config, layout)
        self.feasibility, self.truth, self.record = bool(feasibility), bool(truth), bool(record)
        self.planner, self.planner_source = str(planner), str(planner_source)
        ec = self.config.ego
        self.action_space = spaces.Box(np.float32(ec.accel_min_mps2),
                                       np.float32(ec.accel_max_mps2), shape=(1,),
                                       dtype=np.float32)
        self.observation_space = self.encoder.space
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.config.sim.step_s)}
        self.episode_id = 0  # counts the resets
        self.scenario: Scenario | None = None
        self.roadmap: RoadMap | None = None
        self.feasible = ""  # the current scenario's verdict (runs.csv's words)
        self._roadmaps: dict[str, RoadMap] = {}
        # (verdict, its plan without the obstacle grid) by (network folder, seed, index)
        self._verdicts: dict[tuple[str, int, int], tuple[str, Any]] = {}
        self._stepper: EpisodeStepper | None = None
        self._root_seed: int | None = None
        self._next_index = 0
        self._last_obs: Observation | None = None
        self._last_seen: Observation | None = None  # the last observation there was (render)
        self._last_encoded: dict[str, np.ndarray] | None = None
        self._last_command: Command | None = None
        self._timings_ms: list[float] = []
        self._t_returned = 0.0
        self._wall0 = 0.0
        self._figure = None

    # --- what the episode is ---------------------------------------------------------------------
    @property
    def route(self) -> Movement | None:
        """The ego's route (its movement) in the current episode."""
        return self._stepper.route if self._stepper is not None else None

    @property
    def observation(self) -> Observation | None:
        """The raw :class:`Observation` the last returned observation was encoded from (what a
        planner would get now); None before the first reset and when SUMO removed the ego at the
        goal."""
        return self._last_obs

    @property
    def snapshot(self):
        """The simulator's world at the current step (:class:`~sumo_bireach.sim.session.
        WorldSnapshot`: every vehicle, hidden ones too): the truth, for checks and debugging,
        never for the agent."""
        return self._stepper.snapshot if self._stepper is not None else None

    @property
    def done(self) -> bool:
        """Whether the current episode has ended (goal, collision or timeout)."""
        return self._stepper is not None and self._stepper.end is not None

    def steps(self) -> list[StepRecord]:
        """Every step of the current episode (with ``record=True``; else empty)."""
        return self._stepper.steps if self._stepper is not None else []

    # --- Gymnasium -------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Start the scenario (network, root seed, index) in SUMO: see the class docstring.

        Options: ``network`` (a network folder, or the folder name of one given at
        construction) and ``scenario_index`` (an integer >= 0).
        """
        super().reset(seed=seed)
        opts = dict(options or {})
        unknown = sorted(set(opts) - set(OPTIONS))
        if unknown:
            raise InputError(f"reset option {unknown[0]!r}: unknown (known: "
                             f"{', '.join(OPTIONS)})")
        if seed is not None:  # a non-negative int: super().reset checked it
            self._root_seed, self._next_index = int(seed), 0
        elif self._root_seed is None:
            self._root_seed = int(self.np_random.integers(0, 2**31 - 1))
        index = opts.get("scenario_index", self._next_index)
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or index < 0:
            raise InputError(f"scenario_index: must be a non-negative integer, got {index!r}")
        index = int(index)
        rm = self._roadmap(opts.get("network"))
        sc = generate_scenario(rm, self._root_seed, index, self.config)
        validate_scenario(sc, rm, self.config)
        self._next_index = index + 1
        self.feasible, plan = self._verdict(rm, sc)
        self._end_episode()
        _take_process_session(self)
        self.episode_id += 1
        self.roadmap, self.scenario = rm, sc
        self._timings_ms, self._last_command = [], None
        self._wall0 = time.perf_counter()
        self._stepper = EpisodeStepper(rm, sc, self.config, uses_oracle=self.truth,
                                       record=self.record, scenario_plan=plan)
        _holder["stepper"], _holder["env"] = self._stepper, weakref.ref(self)
        obs = self._stepper.start()
        if obs is None:
            end = self._stepper.end
            raise BireachError(f"scenario {sc.network} #{sc.index} (seed {sc.root_seed}) ended "
                               f"at its first step ({end.outcome} at t = {end.t_s:g} s)")
        return self._returned(obs), self._info("")

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool,
                                         dict[str, Any]]:
        """One controller step with the acceleration ``action`` (m/s², see the class docstring)."""
        return self.step_command(Command(one_acceleration(action, "action")))

    def step_command(self, command: Command) -> tuple[dict[str, np.ndarray], float, bool, bool,
                                                      dict[str, Any]]:
        """:meth:`step` with a whole :class:`Command` (its ``risk`` and ``explain`` go into the
        steps' record, as ``run --trace`` keeps them); the acceleration is checked and clipped
        as an action is."""
        st = self._running_stepper()
        a = self._clipped(float(command.accel_mps2))
        if a != command.accel_mps2:
            command = Command(a, command.risk, command.explain)
        self._timings_ms.append((time.perf_counter() - self._t_returned) * 1e3)
        before = self._last_obs
        obs = st.act(command, self._timings_ms[-1])
        self._last_command = command
        end = st.end
        outcome = end.outcome if end is not None else ""
        if obs is None:
            obs = st.final_observation()
        dt = self.config.sim.step_s
        goal = self.scenario.ego.goal_front_s_m
        front_before = min(before.ego.front_s_m, goal)
        front_after = min(obs.ego.front_s_m, goal) if obs is not None else goal
        terms = self.reward_weights.terms(front_after - front_before,
                                          (st.speed_command_mps - before.ego.speed_mps) / dt, dt,
                                          outcome)
        encoded = self._returned(obs) if obs is not None else _copied(self._last_encoded)
        if obs is None:
            self._last_obs = None
        info = self._info(outcome)
        info["reward_terms"] = terms
        if end is not None:
            info["row"] = self.result_row()
        return (encoded, float(sum(terms.values())), outcome in ("goal", "collision"),
                outcome == "timeout", info)

    def result_row(self, planner: str | None = None, planner_source: str | None = None
                   ) -> dict[str, Any]:
        """The ended episode's result row, the columns of runs.csv as ``run_episode`` fills
        them (``planner_mean_ms`` and ``planner_p95_ms``: the agent's time from an observation
        returned to its action received); ``planner`` and ``planner_source`` label it (default:
        the environment's)."""
        if not self.done:
            raise gym.error.Error("the episode has not ended")
        row = self._stepper.row(base_row(self.scenario, planner or self.planner, self.roadmap,
                                         self.config), self._timings_ms)
        row["wall_time_s"] = round(time.perf_counter() - self._wall0, 4)
        row["feasible"] = self.feasible
        row["planner_source"] = (self.planner_source if planner_source is None
                                 else planner_source)
        return row

    def render(self) -> np.ndarray | None:
        """With ``render_mode="rgb_array"``: the current step drawn as ``run --plot`` draws a
        key frame (the hidden vehicles outlined, which the agent does not see), an (H, W, 3)
        uint8 array."""
        if self.render_mode is None:
            gym.logger.warn("render() without a render_mode: nothing to draw (make the "
                            "environment with render_mode='rgb_array')")
            return None
        if self._stepper is None or self._stepper.snapshot is None:
            raise gym.error.ResetNeeded("render() before reset()")
        return self._draw()

    def close(self) -> None:
        """End the SUMO session (and the figure of ``render``); closing again does nothing."""
        self._end_episode()
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure[0])
            self._figure = None

    # --- inside ----------------------------------------------------------------------------------
    def _roadmap(self, network: str | Path | None) -> RoadMap:
        if network is None:
            if not self.networks:
                raise InputError("no network: make the environment with network=FOLDER, or "
                                 "reset it with options={'network': FOLDER}")
            folder = self.networks[int(self.np_random.integers(len(self.networks)))
                                   if len(self.networks) > 1 else 0]
        else:
            if not isinstance(network, (str, Path)):
                raise InputError(f"network: expected a folder, got {network!r}")
            by_name = {Path(p).name: p for p in self.networks}
            folder = (by_name[str(network)] if not Path(network).exists()
                      and str(network) in by_name else str(network))
        key = str(Path(folder).resolve())
        rm = self._roadmaps.get(key)
        if rm is None:
            rm = self._roadmaps[key] = load_roadmap(folder, self.config.world)
        return rm

    def _verdict(self, rm: RoadMap, sc: Scenario) -> tuple[str, Any]:
        """The scenario's verdict and the plan it came from (for ``Observation.scenario_plan``,
        so that a truth-seeing policy does not search it again); ("", None) without one."""
        if not (self.feasibility and applies(self.config)):
            return "", None
        key = (str(rm.folder), sc.root_seed, sc.index)
        if key not in self._verdicts:
            if len(self._verdicts) >= FEASIBILITY_CACHE_MAX:
                self._verdicts.pop(next(iter(self._verdicts)))
            # as run: a failed search is an unknown verdict, and the episode runs
            plan = feasibility_plan(rm, sc, self.config, warn=False)
            self._verdicts[key] = (feasible_text(plan),
                                   None if plan is None else replace(plan, obstacles=None))
        return self._verdicts[key]

    def _clipped(self, a: float) -> float:
        if not math.isfinite(a):
            raise ValueError(f"action: the acceleration must be finite, got {a}")
        lo, hi = self.config.ego.accel_min_mps2, self.config.ego.accel_max_mps2
        return min(max(a, lo), hi) if a < lo or a > hi else a

    def _running_stepper(self) -> EpisodeStepper:
        st = self._stepper
        if st is None:
            raise gym.error.ResetNeeded("step() before reset()")
        if st.end is not None:
            raise gym.error.ResetNeeded(f"the episode has ended ({st.end.outcome}): call "
                                        "reset()")
        if not st.running:
            raise gym.error.ResetNeeded(
                "this environment's SUMO session was closed: another environment of this "
                "process was reset (libsumo runs one simulation per process), or close() was "
                "called; call reset() (or run environments in subprocesses: "
                "gymnasium.vector.AsyncVectorEnv)")
        return st

    def _returned(self, obs: Observation) -> dict[str, np.ndarray]:
        self._last_obs = self._last_seen = obs
        self._last_encoded = encoded = self.encoder.encode(obs)  # new arrays every step
        self._t_returned = time.perf_counter()
        return encoded

    def _info(self, outcome: str) -> dict[str, Any]:
        sc = self.scenario
        t = self._stepper.end.t_s if self._stepper.end is not None else self._stepper.snapshot.t_s
        return {"network": sc.network, "root_seed": sc.root_seed, "scenario_index": sc.index,
                "t_s": float(t), "outcome": outcome, "feasible": self.feasible}

    def _end_episode(self) -> None:
        if self._stepper is not None:
            self._stepper.close()
            if _holder["stepper"] is self._stepper:
                _holder["stepper"] = _holder["env"] = None

    def _draw(self) -> np.ndarray:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from ..viz.frames import draw_frame, view_half

        st, obs = self._stepper, self._last_seen  # the last one seen, should the ego be gone
        if self._figure is None:
            fig, ax = plt.subplots(figsize=(6, 6))
            fig.subplots_adjust(left=0.1, right=0.97, bottom=0.08, top=0.94)
            self._figure = (fig, ax)
        fig, ax = self._figure
        ax.clear()
        rec = StepRecord(obs.t_s, st.snapshot, obs.ego, obs.visibility,
                         tuple(o.vehicle_id for o in obs.observed), self._last_command
                         or Command(0.0), st.speed_command_mps or obs.ego.speed_mps, 0.0)
        draw_frame(ax, rec, self.roadmap, self.scenario, st.route,
                   view_half(self.roadmap, self.scenario, st.route))
        fig.canvas.draw()
        return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


def _copied(encoded: dict[str, np.ndarray] | None) -> dict[str, np.ndarray]:
    return {k: v.copy() for k, v in encoded.items()}


def _network_paths(network: str | Path | Sequence[str | Path] | None) -> tuple[str, ...]:
    if network is None:
        return ()
    items = [network] if isinstance(network, (str, Path)) else list(network)
    out = []
    for n in items:
        if not isinstance(n, (str, Path)):
            raise InputError(f"network: expected a folder, got {n!r}")
        if not Path(n).is_dir():
            raise InputError(f"network folder not found: {n}")
        out.append(str(n))
    return tuple(out)


def _take_process_session(env: OccludedIntersectionEnv) -> None:
    """Close the SUMO session another environment of this process holds (one per process)."""
    stepper = _holder["stepper"]
    if stepper is not None:
        owner = _holder["env"]() if _holder["env"] is not None else None
        if owner is not env:
            stepper.close()
        _holder["stepper"] = _holder["env"] = None
