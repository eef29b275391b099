"""Why bireach-plus times out: rerun a sample of its timeouts and name what blocks it at the end.

    python tools/timeout_causes.py RESULTS_DIR [--sample 40] [--seed 7] [--networks networks]

For each sampled timeout of RESULTS_DIR/runs.csv (root seed and config from the sweep's
config.toml), the run is repeated and, at its last step, every go plan (a candidate for one
step, then full acceleration) is checked against each zone still ahead on its own, once against
the vehicles that may hide behind the leading edge of the view upstream of that zone and once
against the observed vehicles on it. Prints one line per run (the zones that block every go
plan, with their visible stretch: from the edge of the view to where the other's footprint may
first overlap, and the ego's distance to that zone's start and to its clearing point) and a
tally. A diagnostic: it watches the planner's own check (``plans_clear``) as it runs.
"""

from __future__ import annotations

import argparse
import collections
import statistics
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import sumo_bireach.planners.bireach_plus as bp  # noqa: E402
from sumo_bireach.config import load_config  # noqa: E402
from sumo_bireach.network import load_roadmap  # noqa: E402
from sumo_bireach.planners.shared.gates import Agents, plans_clear  # noqa: E402
from sumo_bireach.records import read_rows  # noqa: E402
from sumo_bireach.runner.episode.loop import run_episode  # noqa: E402
from sumo_bireach.scenario import generate_scenario  # noqa: E402


def _last_check(rm, sc, cfg) -> tuple:
    """Run the scenario; the arguments of bireach-plus's last call of plans_clear."""
    seen: dict[str, tuple] = {}

    def watch(s, t, gates, agents, s0, v0, clear_s, observed_clear_s):
        # the step's main check has the go plan first (and the stop plan, and the refuge's);
        # the emergency stop, checked alone afterwards when no stop is safe, has one plan
        if len(s) >= 2:
            seen["last"] = (s.copy(), t, list(gates),
                            [Agents(a.phantom_front_s, a.phantom_speed_mps, list(a.observed))
                             for a in agents], s0, v0, list(clear_s), list(observed_clear_s))
        return plans_clear(s, t, gates, agents, s0, v0, clear_s, observed_clear_s)

    bp.plans_clear = watch
    try:
        row = run_episode(rm, sc, "bireach-plus", cfg).row
    finally:
        bp.plans_clear = plans_clear
    return row, seen["last"]


def blockers(check: tuple) -> list[tuple[str, float, float, float]]:
    """(kind, visible stretch m, distance to the zone's start m, distance to clear it m) of
    every zone that alone blocks every go plan; kind is "<cross|merge>-<hidden|observed>"."""
    s, t, gates, agents, s0, v0, clear_s, observed_clear_s = check
    go = s[:1]
    out = []
    for k, (g, ag) in enumerate(zip(gates, agents, strict=True)):
        kind = "merge" if g.merge else "cross"
        vis = g.other_in_s - ag.phantom_front_s
        where = (g.table.ego_extent[0] - s0, clear_s[k] - s0)
        for who, agent in (("hidden", Agents(ag.phantom_front_s, ag.phantom_speed_mps)),
                           ("observed", Agents(-np.inf, ag.phantom_speed_mps, ag.observed))):
            ok = plans_clear(go, t, [g], [agent], s0, v0, [clear_s[k]], [observed_clear_s[k]])
            if not ok.any():
                out.append((f"{kind}-{who}", float(vis), *where))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", type=Path)
    ap.add_argument("--sample", type=int, default=40)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--networks", type=Path, default=Path("networks"))
    args = ap.parse_args(argv)
    cfg = load_config(args.results / "config.toml")
    rows = [r for r in read_rows(args.results / "runs.csv")
            if r["planner"] == "bireach-plus" and r["outcome"] == "timeout"]
    if not rows:
        print(f"{args.results}: no bireach-plus timeouts")
        return 0
    rng = np.random.default_rng(args.seed)
    pick = sorted(rng.choice(len(rows), min(args.sample, len(rows)), replace=False))
    tally: collections.Counter = collections.Counter()
    stretches, clear = [], []
    for i in pick:
        r = rows[int(i)]
        rm = load_roadmap(args.networks / r["network"], cfg.world)
        sc = generate_scenario(rm, int(r["root_seed"]), int(r["scenario_index"]), cfg)
        row, check = _last_check(rm, sc, cfg)
        if row["outcome"] != "timeout":
            print(f"{r['network']} #{r['scenario_index']}: the rerun ended in {row['outcome']}, "
                  "not timeout (the code or config differ from the sweep's)", file=sys.stderr)
            return 1
        found = blockers(check)
        speed = check[5]
        desc = "; ".join(f"{k} (visible {v:.1f} m, zone {a:.1f} m ahead, cleared at {c:.1f} m)"
                         for k, v, a, c in found) or "none blocks on its own"
        print(f"{r['network']} #{r['scenario_index']} {r['ego_direction']}, "
              f"speed {speed:.2f} m/s: {desc}", flush=True)
        for kind in {k for k, *_ in found} or {"none"}:
            tally[(r["ego_direction"], kind)] += 1
        stretches += [v for k, v, *_ in found if k.endswith("hidden")]
        clear += [c for k, _, _, c in found if k.endswith("hidden")]
    print(f"\n{len(pick)} of {len(rows)} timeouts; runs per (direction, blocking kind):")
    for (direction, kind), n in sorted(tally.items()):
        print(f"  {direction:9s} {kind:16s} {n}")
    if stretches:
        print(f"zones blocked by hidden vehicles: {len(stretches)}; their visible stretch: "
              f"median {statistics.median(stretches):.1f} m; the ego's distance to clear them: "
              f"median {statistics.median(clear):.1f} m")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
