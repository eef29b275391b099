"""``sumo-bireach bench planners``: the time of one ``plan()`` call on fixed, recorded observations.

Two cases, each one observation recorded from a real SUMO episode (the ``naive`` planner drives
the ego, alone, on the movement with the most conflict zones, from the scenario start; the
observation is the step where its front is closest to 1 m before the stop line, so that the
ego's reachable set overlaps the conflict zones):

- ``light``: ``networks/synthetic`` without buildings (``occluders = "osm"``, whose footprint file
  is empty for the synthetic network), recorded with a sensor range that covers the whole map
  (``LIGHT_RANGE_M``): nothing is hidden, so the occluded length is 0;
- ``heavy``: the first real network under ``networks/`` (by name) with the buffer occluders,
  many metres of occluded lane (``synthetic-buffer`` when there is no real network).

Per (planner, particle count, case): the not-visible length of the conflicting movements at the
observation (``occluded_m``: occluded or beyond sensor range, i.e. the sum of their
``PathVisibility.occluded_m``; ``hidden_in_range_m``: occluded within sensor range), the median
and 95th percentile of the planner's own per-call timing (ms) over ``calls`` calls after a
warm-up (a fresh planner per case, the same observation every call, so the particle planners
run in their steady state), the median CPU time per call (``median_cpu_ms``, the calling
thread's, which a loaded machine inflates less) and the heavy/light ratio of the medians.
Deterministic planners report particles = 0 once.
``bench feasibility`` times the exact oracle's search per scenario
(:func:`run_bench_feasibility`); ``bench sweep`` lives in :mod:`.sweep`.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...config import Config, Occluders, WorldConfig
from ...errors import BireachError
from ...network import Movement, RoadMap, load_roadmap
from ...planners.base import Observation
from ...planners.registry import available, planner_class
from ...planners.shared.conflicts import zones_for_route
from ...planners.shared.lane_visibility import path_visibility

LIGHT_RANGE_M = 1000.0  # the light case sees the whole map: no lane is hidden or out of range
from ...scenario import EgoSpec, Scenario, ego_start_front_s
from ..episode.loop import run_episode

NETWORKS_ROOT = Path("networks")
WARMUP_CALLS = 10
# Particle count of each particle planner: (config section, key).
PARTICLE_PLANNERS = {"bireach": ("bireach", "particles"),
                     "bireach-plus": ("bireach", "particles"),
                     "occluded-particles": ("occluded_particles", "particles")}
RECORD_BEFORE_STOP_M = 1.0


@dataclass(frozen=True)
class BenchCase:
    """One recorded observation and what it hides."""

    name: str
    network: str
    roadmap: RoadMap
    route: Movement
    observation: Observation
    occluded_m: float  # not visible (occluded or beyond sensor range), m of lane
    hidden_in_range_m: float  # not visible though within sensor range, m of lane


def _conflict_count(rm: RoadMap, mv: Movement, cfg: Config) -> int:
    return len(zones_for_route(rm, mv, cfg.ego.length_m, cfg.ego.width_m, cfg.traffic.length_m,
                               cfg.traffic.width_m))


def _busiest_route(rm: RoadMap, cfg: Config) -> Movement:
    """The ego movement with the most conflict zones (ties: by id)."""
    moves = [m for e in rm.incoming_edges for m in rm.edge_movements(e).values()]
    if not moves:
        raise BireachError(f"network {rm.name}: no ego movement to benchmark")
    moves.sort(key=lambda m: m.movement_id)
    return max(moves, key=lambda m: _conflict_count(rm, m, cfg))


def record_case(name: str, rm: RoadMap, cfg: Config) -> BenchCase:
    """Drive the ego alone with ``naive`` and keep the observation near the stop line."""
    route = _busiest_route(rm, cfg)
    start = ego_start_front_s(route, cfg.ego)  # as in generate_scenario
    goal = min(route.exit_s + cfg.ego.goal_after_junction_m, route.length)
    sc = Scenario(network=rm.name, network_path=str(rm.folder), root_seed=0, index=0,
                  ego=EgoSpec(route.movement_id, float(start), cfg.ego.start_speed_mps,
                              float(goal)), others=())
    res = run_episode(rm, sc, "naive", cfg, record=True)
    if not res.steps:
        raise BireachError(f"bench: recording on {rm.name} failed: {res.row.get('error')}")
    target = route.stop_s - RECORD_BEFORE_STOP_M
    st = min(res.steps, key=lambda r: abs(r.ego.front_s_m - target))
    obs = Observation(t_s=st.t_s, step_s=cfg.sim.step_s, ego=st.ego, route=route, roadmap=rm,
                      visibility=st.visibility, observed=())
    zones = zones_for_route(rm, route, st.ego.length_m, st.ego.width_m, cfg.traffic.length_m,
                            cfg.traffic.width_m)
    movements = {z.other.movement_id: z.other for z in zones}
    ds = cfg.bireach.lane_sample_m
    occluded = hidden = 0.0
    for mv in movements.values():
        pv = path_visibility(st.visibility, mv, ds)
        occluded += pv.occluded_m
        mid = mv.path.xy(np.minimum((np.arange(len(pv.visible)) + 0.5) * ds, mv.length))
        near = np.hypot(*(mid - st.visibility.sensor_xy).T) < st.visibility.range_m
        hidden += ds * np.count_nonzero(near & ~pv.visible)
    return BenchCase(name, rm.name, rm, route, obs, round(float(occluded), 3),
                     round(float(hidden), 3))


def bench_cases(cfg: Config, root: Path | None = None) -> list[BenchCase]:
    """The light and the heavy case (see the module docstring)."""
    root = NETWORKS_ROOT if root is None else Path(root)
    synthetic = root / "synthetic"
    if not (synthetic / "meta.json").is_file():
        from ...netbuild.synthetic import build_synthetic

        tmp = tempfile.mkdtemp(prefix="sumo-bireach-bench-")
        synthetic = build_synthetic(Path(tmp) / "synthetic")  # no networks/ here: a fresh one
    real = sorted(p for p in root.iterdir() if p.is_dir() and p.name != "synthetic"
                  and (p / "meta.json").is_file()) if root.is_dir() else []
    light = record_case("light", load_roadmap(synthetic, WorldConfig(occluders=Occluders.OSM)),
                        cfg.merged({"sensor": {"range_m": LIGHT_RANGE_M}}))
    world = WorldConfig(occluders=Occluders.BUFFER, buffer_m=cfg.world.buffer_m)
    if real:
        heavy = record_case("heavy", load_roadmap(real[0], world), cfg)
    else:
        heavy = record_case("heavy (synthetic-buffer)", load_roadmap(synthetic, world), cfg)
    return [light, heavy]


def time_planner(name: str, cfg: Config, case: BenchCase, calls: int) -> dict[str, float]:
    """Median and p95 of the planner's own per-call timing (wall clock, ms) after a warm-up, and
    the median CPU time of the calling thread per call (ms; on a loaded machine the wall time
    also counts the time other processes held the core)."""
    planner = planner_class(name)(cfg, case.roadmap, case.route, np.random.default_rng(0))
    for _ in range(WARMUP_CALLS):
        planner.plan(case.observation)
    planner.timings_ms.clear()
    cpu = np.empty(calls)
    for i in range(calls):
        t0 = time.thread_time_ns()
        planner.plan(case.observation)
        cpu[i] = (time.thread_time_ns() - t0) * 1e-6
    tm = np.asarray(planner.timings_ms)
    return {"median_ms": float(np.median(tm)), "p95_ms": float(np.percentile(tm, 95)),
            "median_cpu_ms": float(np.median(cpu))}


def run_bench(cfg: Config, planners: list[str] | None, particles: list[int], calls: int,
              root: Path | None = None) -> list[dict]:
    """One record per (planner, particles, case); see the module docstring."""
    if planners is not None and not planners:
        raise BireachError("--planners: no planner given (a comma-separated list of names)")
    names = planners or [p for p in available() if not planner_class(p).uses_oracle]
    for p in names:
        if planner_class(p).uses_oracle:  # unknown names fail here too, before any simulation
            raise BireachError(f"--planners: {p} reads hidden vehicles and the goal, not the "
                               "observation; bench planners times planners on recorded "
                               "observations only")
    if calls < 1:
        raise BireachError("bench planners: --calls must be at least 1")
    cases = bench_cases(cfg, root)
    out = []
    for name in names:
        counts = particles if name in PARTICLE_PLANNERS else [0]
        for n in counts:
            pcfg = cfg
            if name in PARTICLE_PLANNERS:
                section, key = PARTICLE_PLANNERS[name]
                pcfg = cfg.merged({section: {key: int(n)}})
            rows = [{"planner": name, "particles": int(n), "case": case.name,
                     "network": case.network, "occluded_m": case.occluded_m,
                     "hidden_in_range_m": case.hidden_in_range_m,
                     **_timed_or_error(name, pcfg, case, calls)} for case in cases]
            medians = [r.get("median_ms") for r in rows]
            ratio = medians[-1] / medians[0] if medians[0] and medians[-1] is not None else None
            for r in rows:
                r["ratio_heavy_light"] = round(ratio, 3) if ratio is not None else None
            out.extend(rows)
    return out


def _timed_or_error(name: str, cfg: Config, case: BenchCase, calls: int) -> dict:
    """:func:`time_planner`'s numbers (rounded), or ``{"error": message}`` when the planner
    raises: its failure is shown in its row, and the other planners are still timed."""
    try:
        t = time_planner(name, cfg, case, calls)
    except Exception as exc:  # noqa: BLE001 - any planner may fail any way
        first = (str(exc).strip().splitlines() or [""])[0]
        return {"error": f"{type(exc).__name__}: {first}" if first else type(exc).__name__}
    return {k: round(v, 4) for k, v in t.items()}


def format_bench(records: list[dict]) -> str:
    """A fixed-width table of :func:`run_bench` records."""
    head = (f"{'planner':<20} {'particles':>9} {'case':<26} {'occluded_m':>10} "
            f"{'hidden_m':>10} {'median_ms':>10} {'p95_ms':>9} {'cpu_ms':>8} {'heavy/light':>11}")
    lines = [head, "-" * len(head)]
    for r in records:
        heavy = r["case"].startswith("heavy") and r["ratio_heavy_light"] is not None
        ratio = f"{r['ratio_heavy_light']:.2f}" if heavy else ""
        case = (f"{r['planner']:<20} {r['particles']:>9} {r['case']:<26} "
                f"{r['occluded_m']:>10.1f} {r['hidden_in_range_m']:>10.1f} ")
        if "error" in r:
            lines.append(f"{case}error: {r['error']}")
            continue
        lines.append(f"{case}{r['median_ms']:>10.3f} {r['p95_ms']:>9.3f} "
                     f"{r['median_cpu_ms']:>8.3f} {ratio:>11}")
    return "\n".join(lines)


def bench_planners_command(config: Config, *, planners: list[str] | None,
                           particles: list[int], calls: int, as_json: bool = False) -> int:
    """``sumo-bireach bench planners``: :func:`run_bench`'s records, printed as a table (or
    JSON) with the networks of its cases."""
    records = run_bench(config, planners, list(particles), int(calls))
    if as_json:
        print(json.dumps(records))
    else:
        print(format_bench(records))
        nets = sorted({(r["case"], r["network"]) for r in records})
        print("cases: " + "; ".join(f"{c} = {n}" for c, n in nets))
    failed = [r for r in records if "error" in r]
    if failed:  # like a failed run: its row says what happened, and the exit status is 1
        r, more = failed[0], len(failed) - 1
        print(f"sumo-bireach: error: bench planners: {r['planner']} failed "
              f"({r['particles']} particles, {r['case']}): {r['error']}"
              + (f" (and {more} more cases)" if more else ""), file=sys.stderr)
        return 1
    return 0


def bench_feasibility_command(config: Config, *, scenarios: int, as_json: bool = False) -> int:
    """``sumo-bireach bench feasibility``: :func:`run_bench_feasibility`'s record, printed."""
    rec = run_bench_feasibility(config, int(scenarios))
    print(json.dumps(rec) if as_json else format_bench_feasibility(rec))
    return 0


FEASIBILITY_TARGET_MS = 500.0


def run_bench_feasibility(cfg: Config, scenarios: int, root: Path | None = None) -> dict:
    """The feasibility search (the exact oracle's plan) on every network under ``root`` x
    ``scenarios`` scenarios of root seed 0: per-scenario wall time (ms), and beside it, as the
    baseline measured in the same run, one SUMO simulation of the same scenario driven by
    ``naive`` (the cost of simulating it once)."""
    from ...scenario import generate_scenario
    from ..episode.feasibility import scenario_plan
    from ..sweep.sweep import find_networks

    if scenarios < 1:
        raise BireachError("bench feasibility: --scenarios must be at least 1")
    nets = find_networks([NETWORKS_ROOT if root is None else Path(root)])
    search_ms, sim_ms, feasible = [], [], 0
    for ref in nets:
        rm = load_roadmap(ref.path, cfg.world)
        for i in range(scenarios):
            sc = generate_scenario(rm, 0, i, cfg)
            if not search_ms:
                scenario_plan(rm, sc, cfg)  # warm-up: imports and caches
            t0 = time.perf_counter()
            plan = scenario_plan(rm, sc, cfg)
            search_ms.append((time.perf_counter() - t0) * 1e3)
            feasible += plan.feasible
            t0 = time.perf_counter()
            run_episode(rm, sc, "naive", cfg)
            sim_ms.append((time.perf_counter() - t0) * 1e3)
    s, b = np.asarray(search_ms), np.asarray(sim_ms)
    return {"networks": len(nets), "scenarios": len(s), "feasible": int(feasible),
            "search_median_ms": round(float(np.median(s)), 2),
            "search_p95_ms": round(float(np.percentile(s, 95)), 2),
            "search_max_ms": round(float(s.max()), 2),
            "naive_sim_median_ms": round(float(np.median(b)), 2),
            "ratio_search_to_sim": round(float(np.median(s) / np.median(b)), 3),
            "target_median_ms": FEASIBILITY_TARGET_MS}


def format_bench_feasibility(r: dict) -> str:
    ok = "meets" if r["search_median_ms"] <= r["target_median_ms"] else "MISSES"
    return "\n".join([
        f"bench feasibility: {r['scenarios']} scenarios ({r['networks']} networks), "
        f"{r['feasible']} feasible",
        f"search per scenario: median {r['search_median_ms']:.1f} ms, p95 "
        f"{r['search_p95_ms']:.1f} ms, max {r['search_max_ms']:.1f} ms",
        f"baseline, one naive SUMO simulation of the same scenario: median "
        f"{r['naive_sim_median_ms']:.1f} ms (search / simulation: {r['ratio_search_to_sim']:.2f})",
        f"target: median <= {r['target_median_ms']:.0f} ms ({ok})"])
