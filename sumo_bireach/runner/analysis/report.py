"""summary.csv and table.md from the rows of a runs.csv.

Both files are pure functions of runs.csv (the sweep writes them with these same functions when
it ends; the bootstrap's generator has a fixed seed), so ``report`` rebuilds them byte for byte.
Definitions:

- rates (``*_rate``) are shares of the runs that FINISHED (not ``error``), so that goal +
  collision + timeout = 1; the errors are counted beside them. A network whose runs all failed
  has no rate: it is neither a zero-collision network nor part of the median;
- means of terminal speed, maximum deceleration and abrupt brakes are over finished runs; the
  mean time to goal is over ``goal`` runs;
- table.md follows the paper's Table 1: per planner, the median over intersections of the
  per-intersection collision rate and how many intersections had no collision, each with a 95%
  two-stage bootstrap interval (networks, then runs within them; the zero-collision count over
  networks alone, see stats.bootstrap_rates), the pooled rate with its
  interval, and the avoidable collision rate (collisions in feasible scenarios);
- the paired comparisons take the scenarios that both planners finished: how many collide (or
  reach the goal) under both, under one only, under neither, the exact McNemar p-value of the
  discordant pairs, and per network which planner had fewer collisions.
"""

from __future__ import annotations

import csv
import io
import math
import statistics
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from ...outputs import atomic_write_text
from ...planners.registry import KNOWN
from ...records import BASELINES, OUTCOMES
from .stats import bootstrap_rates, mcnemar_exact, wilson

SUMMARY_CSV = "summary.csv"
TABLE_MD = "table.md"
ALL = "ALL"  # the network column of a planner's totals in summary.csv
SUMMARY_COLUMNS = (
    "network", "planner", "runs", "finished", "errors", "goal_rate", "collision_rate",
    "collision_rate_lo", "collision_rate_hi", "timeout_rate", "avoidable_collision_rate",
    "infeasible_scenarios", "unobserved_collision_rate", "median_collision_rate",
    "median_collision_rate_lo", "median_collision_rate_hi", "zero_collision_networks",
    "zero_collision_networks_lo", "zero_collision_networks_hi", "mean_terminal_speed_mps",
    "mean_time_to_goal_s", "mean_max_decel_mps2", "mean_abrupt_brakes", "mean_planner_ms",
)
# The comparisons table.md shows when both planners are in the runs: each against naive, and
# the ones the discussion needs.
DEFAULT_PAIRS = (("bireach", "naive"), ("bireach-plus", "naive"),
                 ("occluded-particles", "naive"), ("leading-edge", "naive"),
                 ("bireach-plus", "bireach"), ("bireach", "occluded-particles"),
                 ("bireach-plus", "occluded-particles"))


def planner_order(names: Iterable[str]) -> list[str]:
    """Planners in the registry's order (the order of the paper's tables), others after, A-Z."""
    known = list(KNOWN)
    return sorted(set(names), key=lambda n: (known.index(n) if n in known else len(known), n))


def _floats(rows: Iterable[Mapping[str, str]], col: str) -> list[float]:
    out = []
    for r in rows:
        v = r.get(col, "")
        if v not in ("", None):
            x = float(v)
            if math.isfinite(x):
                out.append(x)
    return out


def _mean(xs: Sequence[float]) -> float | None:
    return math.fsum(xs) / len(xs) if xs else None


def _fmt(x: float | None, digits: int = 6) -> str:
    return "" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def _pct(x: float | None, digits: int = 2) -> str:
    """A rate in [0, 1] as a percentage ("" for none)."""
    return _fmt(None if x is None else 100.0 * x, digits)


def _group(rows: Iterable[Mapping[str, str]], *cols: str) -> dict[tuple, list[Mapping[str, str]]]:
    groups: dict[tuple, list[Mapping[str, str]]] = defaultdict(list)
    for r in rows:
        groups[tuple(r[c] for c in cols)].append(r)
    return groups


def _stats(rows: Sequence[Mapping[str, str]]) -> dict[str, Any]:
    """Counts and rates of one group of rows (rates over the finished runs)."""
    ok = [r for r in rows if r["outcome"] != "error"]
    n = len(ok)
    counts = {o: sum(1 for r in rows if r["outcome"] == o) for o in OUTCOMES}
    coll = [r for r in ok if r["outcome"] == "collision"]
    unobserved = sum(1 for r in coll if r.get("collision_other_observed") == "false")
    avoidable = sum(1 for r in coll if r.get("feasible") == "true")
    infeasible = len({(r["network"], r["scenario_index"]) for r in rows
                      if r.get("feasible") == "false"})
    judged = any(r.get("feasible") in ("true", "false") for r in ok)
    lo, hi = wilson(counts["collision"], n)
    return {
        "runs": len(rows), "finished": n, "errors": counts["error"],
        **{f"{o}_rate": counts[o] / n if n else None for o in OUTCOMES if o != "error"},
        "collision_rate_lo": lo if n else None, "collision_rate_hi": hi if n else None,
        "collisions": counts["collision"], "goals": counts["goal"],
        "avoidable_collisions": avoidable,
        "avoidable_collision_rate": avoidable / n if n and judged else None,
        "infeasible_scenarios": infeasible,
        "unobserved_collisions": unobserved,
        "unobserved_collision_rate": unobserved / n if n else None,
        "mean_terminal_speed_mps": _mean(_floats(ok, "terminal_speed_mps")),
        "mean_time_to_goal_s": _mean(_floats([r for r in rows if r["outcome"] == "goal"],
                                             "time_to_goal_s")),
        "mean_max_decel_mps2": _mean(_floats(ok, "max_decel_mps2")),
        "mean_abrupt_brakes": _mean(_floats(ok, "abrupt_brakes")),
        "mean_planner_ms": _mean(_floats(ok, "planner_mean_ms")),
    }


def planner_totals(rows: Sequence[Mapping[str, str]], seed_offset: int = 0) -> dict[str, Any]:
    """A planner's headline numbers over all its networks, with bootstrap intervals."""
    per_net = _group(rows, "network")
    finished = {k[0]: _stats(g) for k, g in sorted(per_net.items())}
    rated = {k: s for k, s in finished.items() if s["finished"]}
    coll = [s["collision_rate"] for s in rated.values()]
    st = _stats(rows)
    ci = bootstrap_rates([s["collisions"] for s in rated.values()],
                         [s["finished"] for s in rated.values()],
                         seed=_seed(seed_offset))
    st.update(
        networks=len(per_net), networks_rated=len(rated),
        median_collision_rate=statistics.median(coll) if coll else None,
        median_collision_rate_lo=ci.median[0] if coll else None,
        median_collision_rate_hi=ci.median[1] if coll else None,
        zero_collision_networks=sum(1 for c in coll if c == 0),
        zero_collision_networks_lo=ci.zero[0] if coll else None,
        zero_collision_networks_hi=ci.zero[1] if coll else None,
        # over all networks, the pooled rate's interval is the bootstrap's, not Wilson's
        collision_rate_lo=ci.pooled[0] if coll else None,
        collision_rate_hi=ci.pooled[1] if coll else None)
    return st


def _seed(offset: int) -> int:
    from .stats import BOOTSTRAP_SEED

    return BOOTSTRAP_SEED + offset


def summarize(rows: Iterable[Mapping[str, str]]) -> list[dict[str, str]]:
    """One formatted summary row per (network, planner), sorted by network then planner order,
    then one ``ALL`` row per planner with its totals and bootstrap intervals."""
    rows = list(rows)
    groups = _group(rows, "network", "planner")
    order = planner_order(p for _, p in groups)
    out = []
    for (net, planner) in sorted(groups, key=lambda k: (k[0], order.index(k[1]))):
        out.append(_format_summary(net, planner, _stats(groups[(net, planner)])))
    by_planner = _group(rows, "planner")
    for i, planner in enumerate(order):
        out.append(_format_summary(ALL, planner, planner_totals(by_planner[(planner,)], i)))
    return out


def _format_summary(net: str, planner: str, st: dict[str, Any]) -> dict[str, str]:
    rec = {"network": net, "planner": planner}
    for c in SUMMARY_COLUMNS[2:]:
        v = st.get(c)
        if c in ("runs", "finished", "errors", "infeasible_scenarios",
                 "zero_collision_networks"):
            rec[c] = "" if v is None else str(v)
        else:
            rec[c] = _fmt(v, 4 if c.endswith("_ms") else 6)
    return rec


def summary_csv_text(rows: Iterable[Mapping[str, str]]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=SUMMARY_COLUMNS, lineterminator="\n")
    w.writeheader()
    w.writerows(summarize(rows))
    return buf.getvalue()


def _distinct(rows: Iterable[Mapping[str, str]], col: str) -> str:
    vals = sorted({r.get(col, "") for r in rows} - {""})
    return ", ".join(vals) if vals else "unknown"


# --- paired comparisons -------------------------------------------------------------------------


def compare(rows: Sequence[Mapping[str, str]], a: str, b: str) -> dict[str, Any]:
    """The paired comparison of planners ``a`` and ``b`` over the scenarios both finished."""
    ra = {(r["network"], r["scenario_index"]): r for r in rows
          if r["planner"] == a and r["outcome"] != "error"}
    rb = {(r["network"], r["scenario_index"]): r for r in rows
          if r["planner"] == b and r["outcome"] != "error"}
    keys = sorted(set(ra) & set(rb))
    out: dict[str, Any] = {"a": a, "b": b, "scenarios": len(keys)}
    for what in ("collision", "goal"):
        both = sum(1 for k in keys if ra[k]["outcome"] == what and rb[k]["outcome"] == what)
        only_a = sum(1 for k in keys if ra[k]["outcome"] == what and rb[k]["outcome"] != what)
        only_b = sum(1 for k in keys if ra[k]["outcome"] != what and rb[k]["outcome"] == what)
        out[what] = {"both": both, "only_a": only_a, "only_b": only_b,
                     "neither": len(keys) - both - only_a - only_b,
                     "p_mcnemar": mcnemar_exact(only_a, only_b)}
    per_net: dict[str, list[int]] = defaultdict(lambda: [0, 0])
    for k in keys:
        per_net[k[0]][0] += ra[k]["outcome"] == "collision"
        per_net[k[0]][1] += rb[k]["outcome"] == "collision"
    out["networks"] = {"a_fewer": sum(1 for x, y in per_net.values() if x < y),
                       "b_fewer": sum(1 for x, y in per_net.values() if y < x),
                       "equal": sum(1 for x, y in per_net.values() if x == y)}
    return out


def _p(p: float) -> str:
    return f"{p:.2g}" if p < 0.01 else f"{p:.3f}"


def compare_markdown(results: Sequence[dict[str, Any]]) -> str:
    """The paired comparisons as one Markdown table."""
    lines = [
        ("| A | B | Scenarios | Collide: both | only A | only B | neither | McNemar p "
         "| Goal: both | only A | only B | McNemar p | Networks: A fewer collisions "
         "| B fewer | equal |"),
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for c in results:
        col, goal, nets = c["collision"], c["goal"], c["networks"]
        lines.append(
            f"| {c['a']} | {c['b']} | {c['scenarios']} | {col['both']} | {col['only_a']} "
            f"| {col['only_b']} | {col['neither']} | {_p(col['p_mcnemar'])} | {goal['both']} "
            f"| {goal['only_a']} | {goal['only_b']} | {_p(goal['p_mcnemar'])} "
            f"| {nets['a_fewer']} | {nets['b_fewer']} | {nets['equal']} |")
    return "\n".join(lines) + "\n"


def default_pairs(planners: Iterable[str]) -> list[tuple[str, str]]:
    present = set(planners)
    return [(a, b) for a, b in DEFAULT_PAIRS if a in present and b in present]


# --- the headline table -------------------------------------------------------------------------


def _ci(lo: float | None, hi: float | None, pct: bool = True) -> str:
    if lo is None or hi is None:
        return ""
    return f"[{_pct(lo)}, {_pct(hi)}]" if pct else f"[{lo:.0f}, {hi:.0f}]"


def table_data(rows: Sequence[Mapping[str, str]]) -> dict[str, Any]:
    """Everything table.md and ``report --json`` show: per planner its totals, and the paired
    comparisons of :data:`DEFAULT_PAIRS`."""
    by_planner = _group(rows, "planner")
    planners = planner_order(k[0] for k in by_planner)
    totals = {p: planner_totals(by_planner[(p,)], i) for i, p in enumerate(planners)}
    comparisons = [compare(rows, a, b) for a, b in default_pairs(planners)]
    return {"planners": totals, "comparisons": comparisons}


def table_markdown(rows: Sequence[Mapping[str, str]],
                   data: dict[str, Any] | None = None) -> str:
    """The headline table (the paper's Table 1 form) with its footnotes, as Markdown."""
    data = data or table_data(rows)
    lines = [
        ("| Planner | Median collision rate (%) [95% CI] | Zero-collision intersections "
         "[95% CI] | Collision rate, all runs (%) [95% CI] | Avoidable collision rate (%) "
         "| Goal rate (%) | Mean terminal speed (m/s) | Runs | Errors |"),
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for planner, st in data["planners"].items():
        lines.append(
            f"| {planner} | {_pct(st['median_collision_rate'])} "
            f"{_ci(st['median_collision_rate_lo'], st['median_collision_rate_hi'])} "
            f"| {st['zero_collision_networks']} out of {st['networks_rated']} "
            f"{_ci(st['zero_collision_networks_lo'], st['zero_collision_networks_hi'], False)} "
            f"| {_pct(st['collision_rate'])} "
            f"{_ci(st['collision_rate_lo'], st['collision_rate_hi'])} "
            f"| {_pct(st['avoidable_collision_rate'])} | {_pct(st['goal_rate'])} "
            f"| {_fmt(st['mean_terminal_speed_mps'], 2)} | {st['runs']} | {st['errors']} |")
    lines += [
        "",
        ("| Planner | Timeout rate (%) | Mean time to goal (s) | Mean max. deceleration (m/s²) "
         "| Abrupt brakes per run | Collisions (with a never-observed vehicle) "
         "| Infeasible scenarios |"),
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for planner, st in data["planners"].items():
        lines.append(
            f"| {planner} | {_pct(st['timeout_rate'])} | {_fmt(st['mean_time_to_goal_s'], 2)} "
            f"| {_fmt(st['mean_max_decel_mps2'], 2)} | {_fmt(st['mean_abrupt_brakes'], 2)} "
            f"| {st['collisions']} ({st['unobserved_collisions']}) "
            f"| {st['infeasible_scenarios']} |")
    if data["comparisons"]:
        lines += ["", "Paired comparisons (the scenarios both planners finished):", "",
                  compare_markdown(data["comparisons"]).rstrip()]
    nets = _group(rows, "network")
    per_net_counts = sorted({len({r["scenario_index"] for r in g}) for g in nets.values()})
    scen = (f"{per_net_counts[0]}" if len(per_net_counts) == 1
            else f"{per_net_counts[0]}–{per_net_counts[-1]}") if per_net_counts else "0"
    present = set(data["planners"])
    baselines = [f"`{k}` ({v})" for k, v in BASELINES.items() if k in present]
    refs = [f"`{k}`" for k in ("naive", "oracle") if k in present]
    notes = []
    if baselines:
        notes.append(f"The baseline{'s' if len(baselines) > 1 else ''} "
                     f"{' and '.join(baselines)} {'are' if len(baselines) > 1 else 'is a'} "
                     f"reimplementation{'s' if len(baselines) > 1 else ''} from the papers' "
                     "descriptions, not the authors' code.")
    if refs:
        verb = "are references" if len(refs) > 1 else "is a reference"
        tail = "; `oracle` sees hidden vehicles and the future." if "oracle" in present else "."
        notes.append(f"{' and '.join(refs)} {verb}{tail}")
    if "bireach-plus" in present:
        notes.append("`bireach-plus` is ours, beyond the paper.")
    lines += [
        "",
        ("Rates are over the runs that finished (errors are counted apart and retried on a "
         "rerun). Collision rate: collisions over the finished runs of a planner at one "
         "intersection; the median is taken over intersections (those with a finished run); "
         "the all-runs rate pools every intersection's runs. Intervals: 95% two-stage "
         "bootstrap (intersections, then runs within them; fixed seed); for the "
         "zero-collision count over intersections only, since resampling an intersection's "
         "runs can drop its only collision but never add one. Avoidable: collisions "
         "in scenarios that the exact oracle's search calls feasible (a collision-free plan "
         "to the goal exists), over the finished runs. Infeasible scenarios: those with no "
         "such plan (the same for every planner). Collisions in brackets: those with a vehicle "
         "the ego never observed before the impact. Terminal speed: the ego's speed when the "
         "run ended (goal, collision or timeout)."),
        "",
        " ".join(notes),
        "",
        (f"Intersections: {len(nets)}; scenarios per intersection: {scen}; "
         f"root seed: {_distinct(rows, 'root_seed')}; "
         f"traffic: {_distinct(rows, 'traffic_model')}; "
         f"config hash: {_distinct(rows, 'config_hash')}; "
         f"SUMO {_distinct(rows, 'sumo_version')}; "
         f"sumo-bireach {_distinct(rows, 'package_version')}."),
    ]
    return "\n".join(lines) + "\n"


def write_reports(rows: Sequence[Mapping[str, str]], out_dir: Path) -> tuple[Path, Path, str]:
    """Write summary.csv and table.md into out_dir; returns their paths and the table text."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    table = table_markdown(rows)
    summary_path, table_path = out_dir / SUMMARY_CSV, out_dir / TABLE_MD
    atomic_write_text(summary_path, summary_csv_text(rows))
    atomic_write_text(table_path, table)
    return summary_path, table_path, table
