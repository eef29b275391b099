"""``sumo-bireach bench sweep``: throughput of a fixed small sweep, with 1 and with 2 jobs.

The sweep: ``networks/synthetic`` plus the first two other networks under ``networks/`` (by
name; only the synthetic one, built in a temporary folder, when there is no ``networks/``),
10 scenarios each, root seed 0, each planner on its own through the real sweep path (worker
pool, journal, fsync), in a temporary results folder. Workers are started, have imported the
simulation code (libsumo and the built-in planners included) and loaded the networks before
the clock starts.

The sweep is repeated ``rounds`` times (default 3). Within a round every planner runs once per
job count, in an order that rotates from round to round, and ``naive`` always runs: it is the
baseline, measured in the same round on the same machine state. Reported per planner and job
count, each the median over the rounds:

- ``sims_per_s``: simulations finished per wall-clock second;
- ``core_s_per_sim``: the workers' CPU time summed over the runs (``time.process_time`` around
  each run, SUMO included since libsumo runs in-process), divided by the runs;
- ``core_s_vs_naive``: ``core_s_per_sim`` over naive's in the same round and job count (the
  median of the rounds' ratios): a machine that runs everything 1.5 times slower leaves it be;
- ``wall_core_s_per_sim``: wall time × jobs / runs (what the machine was reserved for, idle
  workers at the end of the sweep included);
- the speedup from 1 to 2 jobs (the ratio of the medians of sims_per_s).

Every measurement starts fresh workers (warmed up as above, nothing more), so none finds the
per-route caches (conflict zones, overlap tables) of an earlier one: each is the cost of a
10-scenario sweep from scratch, which a long sweep amortises further.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from ...config import Config
from ...errors import InputError
from ..sweep.executors import LocalExecutor, usable_cores
from ..sweep.sweep import NetworkRef, check_planners, find_networks, run_sweep

SCENARIOS = 10
ROOT_SEED = 0
JOBS = (1, 2)
ROUNDS = 3
BASELINE = "naive"
TARGETS_CORE_S = {"bireach": 0.25, "bireach-plus": 0.25}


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
            for planner in timed[k:] + timed[:k]:
                for jobs in jobs_list:
                    # fresh workers for every measurement: no cache of an earlier one helps
                    with LocalExecutor(config, jobs) as ex:
                        ex.warm_up([str(n.path) for n in nets])
                        out = tmp_path / f"jobs{jobs}-round{rnd}-{planner}"
                        t0 = time.perf_counter()
                        res = run_sweep(nets, [planner], scenarios, ROOT_SEED, out, config,
                                        executor=ex, progress=False)
                        wall = time.perf_counter() - t0
                    sims = res.sims.get(planner, 0)
                    per.setdefault((planner, jobs), []).append({
                        "sims": sims, "wall_s": wall,
                        "core_s": res.cpu_s.get(planner, 0.0), "errors": res.errors})
    records = []
    for planner in timed:
        for jobs in jobs_list:
            runs = per[(planner, jobs)]
            core, base_core = _core_per_sim(runs), _core_per_sim(per[(BASELINE, jobs)])
            sims = runs[0]["sims"]
            records.append({
                "planner": planner, "jobs": jobs, "sims": sims, "rounds": rounds,
                "wall_s": _median([r["wall_s"] for r in runs], 3),
                "sims_per_s": _median([r["sims"] / r["wall_s"] for r in runs
                                       if r["wall_s"] > 0], 4),
                "core_s_per_sim": _median(core, 4),
                "core_s_vs_naive": _median([c / b for c, b in zip(core, base_core, strict=True)
                                            if b > 0], 3),
                "wall_core_s_per_sim": _median([r["wall_s"] * jobs / r["sims"] for r in runs
                                                if r["sims"]], 4),
                "rounds_core_s_per_sim": [None if np.isnan(c) else round(c, 4) for c in core],
                "errors": sum(r["errors"] for r in runs),
            })
    base = {r["planner"]: r for r in records if r["jobs"] == jobs_list[0]}
    for r in records:
        b = base.get(r["planner"])
        if r["jobs"] != jobs_list[0] and b and b["sims_per_s"] and r["sims_per_s"]:
            r[f"speedup_vs_jobs_{jobs_list[0]}"] = round(r["sims_per_s"] / b["sims_per_s"], 3)
    return records, [n.name for n in nets]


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
    head += f"{f'vs naive j={jobs_list[0]}':>15}{'speedup':>9}{'wall·jobs/sim':>15}"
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
        line += f"{_num(by[(p, jobs_list[0])].get('core_s_vs_naive'), 2):>15}"
        last = by.get((p, jobs_list[-1]), {})
        line += f"{_num(last.get(f'speedup_vs_jobs_{jobs_list[0]}'), 2):>9}"
        line += f"{_num(last.get('wall_core_s_per_sim')):>15}"
        lines.append(line)
    lines += ["", ("core-s/sim: workers' CPU time per simulation (SUMO included); vs naive: "
                   "core-s/sim over naive's in the same round; "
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
