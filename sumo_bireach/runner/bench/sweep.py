"""``sumo-bireach bench sweep``: throughput of a fixed small sweep, with 1 and with 2 jobs.

The sweep: ``networks/synthetic`` plus the first two other networks under ``networks/`` (by
name; only the synthetic one, built in a temporary folder, when there is no ``networks/``),
10 scenarios each, root seed 0, each planner on its own through the real sweep path (worker
pool, journal, fsync), in a temporary results folder. Workers are started, have imported the
simulation code (libsumo and the built-in planners included) and loaded the networks before
the clock starts.

The sweep is repeated ``rounds`` times (default 3). Within a round and job count every planner
has its own fresh workers, and the planners take turns network by network (10 simulations
each), in an order that rotates from round to round; ``naive`` always runs: it is the
baseline, measured within seconds of every other planner, so that the machine's slow spells
(on a shared machine they come and go within a minute) fall on all of them alike. Reported
per planner and job count, each the median over the rounds:

- ``sims_per_s``: simulations finished per wall-clock second;
- ``core_s_per_sim``: the workers' CPU time summed over the runs (``time.process_time`` around
  each run, SUMO included since libsumo runs in-process), divided by the runs;
- ``core_s_vs_naive``: ``core_s_per_sim`` over naive's in the same round and job count (the
  median of the rounds' ratios): a machine that runs everything 1.5 times slower leaves it be;
- ``steps_per_sim`` and ``steps_vs_naive``: the simulation steps per simulation, and over
  naive's (the runs are deterministic: every round has the same), and ``per_step_vs_naive``,
  ``core_s_vs_naive`` over ``steps_vs_naive``: what a step costs against naive's. A planner
  that drives slower or times out runs more steps, each of which pays the floor (SUMO, the
  world read, the visibility polygon) as naive's do;
- ``wall_core_s_per_sim``: wall time × jobs / runs (what the machine was reserved for, idle
  workers at the end of the sweep included);
- the speedup from 1 to 2 jobs (the ratio of the medians of sims_per_s).

Every planner's workers start fresh in each round (warmed up as above, nothing more), so none
finds the per-route caches (conflict zones, overlap tables) of another planner or round: each
is the cost of a 10-scenario sweep from scratch, which a long sweep amortises further.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from contextlib import ExitStack
from pathlib import Path

import numpy as np

from ...config import Config
from ...errors import InputError
from ...records import read_rows
from ..sweep.executors import LocalExecutor, usable_cores
from ..sweep.sweep import NetworkRef, check_planners, find_networks, run_sweep

SCENARIOS = 10
ROOT_SEED = 0
JOBS = (1, 2)
ROUNDS = 3
BASELINE = "naive"
TARGETS_CORE_S = {"bireach": 0.25, "bireach-plus": 0.25}
# the paper-scale issue's targets: core-s per simulation over naive's, in the same round
TARGETS_VS_NAIVE = {"bireach": 1.8, "bireach-plus": 3.5, "leading-edge": 2.0,
                    "occluded-particles": 4.0}


def bench_networks(tmp: Path, root: Path = Path("networks")) -> list[NetworkRef]:
    """synthetic + up to two real networks from ``root``; a fresh synthetic one if none."""
    if root.is_dir():
        try:
            nets = find_networks([root])
        except InputError:
            nets = []
        synth = [n for n in nets if n.name == "synthetic"]
        others = [n for n in nets if n.name != "synthetic"][:2]
        if synth or others:
            return synth + others
    from ...netbuild.synthetic import build_synthetic

    return find_networks([build_synthetic(tmp / "networks" / "synthetic")])


def run_bench(config: Config, planners: list[str] | None = None,
              jobs_list: tuple[int, ...] = JOBS, scenarios: int = SCENARIOS,
              rounds: int = ROUNDS, root: Path = Path("networks")
              ) -> tuple[list[dict], list[str]]:
    """Time the fixed sweep ``rounds`` times; returns one record per (planner, jobs), the
    medians over the rounds (``rounds_core_s_per_sim`` keeps each round's figure), and the
    network names."""
    if rounds < 1:
        raise InputError(f"--rounds: must be at least 1, got {rounds}")
    planners = check_planners(planners)
    timed = planners + [BASELINE] * (BASELINE not in planners)
    per: dict[tuple[str, int], list[dict]] = {}
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        tmp_path = Path(tmp)
        nets = bench_networks(tmp_path, root)
        for rnd in range(rounds):
            k = rnd % len(timed)
            order = timed[k:] + timed[:k]
            for jobs in jobs_list:
                for planner, run in _interleaved(config, order, jobs, nets, scenarios,
                                                 tmp_path / f"jobs{jobs}-round{rnd}").items():
                    per.setdefault((planner, jobs), []).append(run)
    records = []
    for planner in timed:
        for jobs in jobs_list:
            runs = per[(planner, jobs)]
            core, base_core = _core_per_sim(runs), _core_per_sim(per[(BASELINE, jobs)])
            ratios = [c / b if b > 0 else np.nan for c, b in zip(core, base_core, strict=True)]
            sims = runs[0]["sims"]
            steps = _median([r["steps"] / r["sims"] for r in runs if r["sims"]], 2)
            base_steps = _median([r["steps"] / r["sims"]
                                  for r in per[(BASELINE, jobs)] if r["sims"]], 2)
            steps_ratio = round(steps / base_steps, 3) if steps and base_steps else None
            core_ratio = _median(ratios, 3)
            records.append({
                "planner": planner, "jobs": jobs, "sims": sims, "rounds": rounds,
                "wall_s": _median([r["wall_s"] for r in runs], 3),
                "sims_per_s": _median([r["sims"] / r["wall_s"] for r in runs
                                       if r["wall_s"] > 0], 4),
                "core_s_per_sim": _median(core, 4),
                "core_s_vs_naive": core_ratio,
                "steps_per_sim": steps,
                "steps_vs_naive": steps_ratio,
                "per_step_vs_naive": (round(core_ratio / steps_ratio, 3)
                                      if core_ratio and steps_ratio else None),
                "wall_core_s_per_sim": _median([r["wall_s"] * jobs / r["sims"] for r in runs
                                                if r["sims"]], 4),
                "rounds_core_s_per_sim": [None if np.isnan(c) else round(c, 4) for c in core],
                "rounds_core_s_vs_naive": [None if np.isnan(q) else round(q, 3)
                                           for q in ratios],
                "errors": sum(r["errors"] for r in runs),
            })
    base = {r["planner"]: r for r in records if r["jobs"] == jobs_list[0]}
    for r in records:
        b = base.get(r["planner"])
        if r["jobs"] != jobs_list[0] and b and b["sims_per_s"] and r["sims_per_s"]:
            r[f"speedup_vs_jobs_{jobs_list[0]}"] = round(r["sims_per_s"] / b["sims_per_s"], 3)
    return records, [n.name for n in nets]


def _interleaved(config: Config, planners: list[str], jobs: int, nets: list[NetworkRef],
                 scenarios: int, out: Path) -> dict[str, dict]:
    """One round at one job count: every planner's sweep of ``nets`` through its own fresh
    workers (started and warmed up before any clock runs; so no planner finds another's
    per-route caches), network by network in turn, so that every planner and naive are timed
    within seconds of each other and a slow spell of the machine falls on all of them."""
    runs = {p: {"sims": 0, "wall_s": 0.0, "core_s": 0.0, "errors": 0, "steps": 0}
            for p in planners}
    with ExitStack() as stack:
        pools = {}
        for p in planners:
            pools[p] = stack.enter_context(LocalExecutor(config, jobs))
            pools[p].warm_up([str(n.path) for n in nets])
        for net in nets:
            for p in planners:
                t0 = time.perf_counter()
                res = run_sweep([net], [p], scenarios, ROOT_SEED, out / p / net.name, config,
                                executor=pools[p], progress=False)
                run = runs[p]
                run["wall_s"] += time.perf_counter() - t0
                run["sims"] += res.sims.get(p, 0)
                run["core_s"] += res.cpu_s.get(p, 0.0)
                run["errors"] += res.errors
                run["steps"] += sum(int(row["steps"] or 0) for row in read_rows(res.out))
    return runs


def _core_per_sim(runs: list[dict]) -> list[float]:
    """Each round's CPU seconds per simulation (NaN for a round with none)."""
    return [r["core_s"] / r["sims"] if r["sims"] else np.nan for r in runs]


def _median(values: list[float], digits: int) -> float | None:
    vals = [v for v in values if v is not None and np.isfinite(v)]
    return round(float(np.median(vals)), digits) if vals else None


def _load_average() -> float | None:
    try:
        return os.getloadavg()[0]
    except (AttributeError, OSError):  # pragma: no cover - not on this platform
        return None


def format_bench(records: list[dict], networks: list[str], scenarios: int = SCENARIOS,
                 load_before: float | None = None) -> str:
    jobs_list = sorted({r["jobs"] for r in records})
    planners = list(dict.fromkeys(r["planner"] for r in records))
    by = {(r["planner"], r["jobs"]): r for r in records}
    head = f"{'planner':<20}{'sims':>6}"
    for j in jobs_list:
        head += f"{f'sims/s j={j}':>14}{f'core-s/sim j={j}':>17}"
    head += (f"{f'vs naive j={jobs_list[0]}':>15}{'steps':>7}{'per step':>10}{'speedup':>9}"
             f"{'wall·jobs/sim':>15}")
    rounds = records[0]["rounds"] if records else 0
    title = (f"bench sweep: {len(networks)} networks ({', '.join(networks)}) x {scenarios} "
             f"scenarios, root seed {ROOT_SEED}, {usable_cores()} usable cores; medians of "
             f"{rounds} rounds")
    lines = [title]
    cores = usable_cores()
    if load_before is not None:
        busy = load_before > 0.5 * cores
        lines.append(f"load average before the bench: {load_before:.2f} on {cores} cores"
                     + (" (a busy machine: speedups and rates are unreliable)" if busy else ""))
    lines += ["", head]
    for p in planners:
        line = f"{p:<20}{by[(p, jobs_list[0])]['sims']:>6}"
        for j in jobs_list:
            r = by.get((p, j), {})
            line += f"{_num(r.get('sims_per_s')):>14}{_num(r.get('core_s_per_sim')):>17}"
        first = by[(p, jobs_list[0])]
        line += f"{_num(first.get('core_s_vs_naive'), 2):>15}"
        line += (f"{_num(first.get('steps_vs_naive'), 2):>7}"
                 f"{_num(first.get('per_step_vs_naive'), 2):>10}")
        last = by.get((p, jobs_list[-1]), {})
        line += f"{_num(last.get(f'speedup_vs_jobs_{jobs_list[0]}'), 2):>9}"
        line += f"{_num(last.get('wall_core_s_per_sim')):>15}"
        lines.append(line)
    lines += ["", ("core-s/sim: workers' CPU time per simulation (SUMO included); vs naive: "
                   "core-s/sim over naive's in the same round; steps: simulation steps per "
                   "simulation over naive's (the runs are deterministic, so every round has "
                   "the same); per step: vs naive over steps, the cost of a step; "
                   f"wall·jobs/sim: wall time x jobs / sims at j={jobs_list[-1]}; "
                   f"speedup: sims/s j={jobs_list[-1]} over j={jobs_list[0]}.")]
    for p, target in TARGETS_CORE_S.items():
        r = by.get((p, jobs_list[0]))
        if r and r["core_s_per_sim"] is not None:
            ok = "meets" if r["core_s_per_sim"] <= target else "MISSES"
            each = ", ".join(_num(c) for c in r["rounds_core_s_per_sim"])
            lines.append(f"target: {p} <= {target} core-s/sim at j={jobs_list[0]}: "
                         f"{r['core_s_per_sim']:.3f} ({ok}; rounds {each}; "
                         f"{_num(r.get('core_s_vs_naive'), 2)} x naive)")
    for p, target in TARGETS_VS_NAIVE.items():
        r = by.get((p, jobs_list[0]))
        if r and r["core_s_vs_naive"] is not None:
            ok = "meets" if r["core_s_vs_naive"] <= target else "MISSES"
            each = ", ".join(_num(q, 2) for q in r["rounds_core_s_vs_naive"])
            lines.append(f"target: {p} <= {target} x naive at j={jobs_list[0]}: "
                         f"{r['core_s_vs_naive']:.2f} ({ok}; rounds {each})")
    errs = sum(r["errors"] for r in records)
    if errs:
        lines.append(f"warning: {errs} runs ended in 'error'")
    return "\n".join(lines)


def _num(x, digits: int = 3) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def bench_sweep_command(config: Config, *, planners: list[str] | None = None,
                        rounds: int = ROUNDS, as_json: bool = False) -> int:
    """``sumo-bireach bench sweep [--planners ...] [--rounds R] [--json]``: :func:`run_bench`'s
    records, printed as a table (with the load average before it) or JSON."""
    load = _load_average()
    records, nets = run_bench(config, planners, rounds=int(rounds))
    if as_json:
        print(json.dumps(records))
    else:
        print(format_bench(records, nets, load_before=load))
    return 0
