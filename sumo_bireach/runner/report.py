"""summary.csv and table.md from the rows of a runs.csv; ``sumo-bireach report``.

Both files are pure functions of runs.csv (the sweep writes them with these same functions when
it ends), so ``report`` rebuilds them byte for byte. Definitions:

- rates (``*_rate``) are shares of ALL runs of a (network, planner), errors included, so that
  goal + collision + timeout + error = 1;
- means of terminal speed, maximum deceleration and abrupt brakes are over the runs that did not
  fail (``error`` rows have no values); the mean time to goal is over ``goal`` runs;
- table.md follows the paper's Table 1: per planner, the median over intersections of the
  per-intersection collision rate, and how many intersections had no collision at all.
"""

from __future__ import annotations

import math
import statistics
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

from ..planners.registry import KNOWN
from .results import RUNS_CSV, atomic_write_text, read_rows

SUMMARY_CSV = "summary.csv"
TABLE_MD = "table.md"
SUMMARY_COLUMNS = (
    "network", "planner", "runs", "goal_rate", "collision_rate", "timeout_rate", "error_rate",
    "avoidable_collision_rate", "infeasible_scenarios", "unobserved_collision_rate",
    "mean_terminal_speed_mps", "mean_time_to_goal_s",
    "mean_max_decel_mps2", "mean_abrupt_brakes", "mean_planner_ms",
)
OUTCOMES = ("goal", "collision", "timeout", "error")
BASELINES = {"leading-edge": "Orzechowski et al. 2018",
             "occluded-particles": "Yu et al. 2019"}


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
    return "" if x is None else f"{x:.{digits}f}"


def _pct(x: float | None) -> str:
    """A rate in [0, 1] as a percentage with 2 decimals ("" for none)."""
    return _fmt(None if x is None else 100.0 * x, 2)


def _group(rows: Iterable[Mapping[str, str]], *cols: str) -> dict[tuple, list[Mapping[str, str]]]:
    groups: dict[tuple, list[Mapping[str, str]]] = defaultdict(list)
    for r in rows:
        groups[tuple(r[c] for c in cols)].append(r)
    return groups


def _stats(rows: Sequence[Mapping[str, str]]) -> dict[str, float | int | None]:
    n = len(rows)
    counts = {o: sum(1 for r in rows if r["outcome"] == o) for o in OUTCOMES}
    ok = [r for r in rows if r["outcome"] != "error"]
    unobserved = sum(1 for r in rows if r["outcome"] == "collision"
                     and r.get("collision_other_observed") == "false")
    avoidable = sum(1 for r in rows if r["outcome"] == "collision"
                    and r.get("feasible") == "true")
    infeasible = len({(r["network"], r["scenario_index"]) for r in rows
                      if r.get("feasible") == "false"})
    return {
        "runs": n,
        **{f"{o}_rate": counts[o] / n if n else None for o in OUTCOMES},
        "avoidable_collision_rate": avoidable / n if n else None,
        "infeasible_scenarios": infeasible,
        "collisions": counts["collision"],
        "errors": counts["error"],
        "unobserved_collisions": unobserved,
        "unobserved_collision_rate": unobserved / n if n else None,
        "mean_terminal_speed_mps": _mean(_floats(ok, "terminal_speed_mps")),
        "mean_time_to_goal_s": _mean(_floats([r for r in rows if r["outcome"] == "goal"],
                                             "time_to_goal_s")),
        "mean_max_decel_mps2": _mean(_floats(ok, "max_decel_mps2")),
        "mean_abrupt_brakes": _mean(_floats(ok, "abrupt_brakes")),
        "mean_planner_ms": _mean(_floats(ok, "planner_mean_ms")),
    }


def summarize(rows: Iterable[Mapping[str, str]]) -> list[dict[str, str]]:
    """One formatted summary row per (network, planner), sorted by network then planner order."""
    groups = _group(rows, "network", "planner")
    order = planner_order(p for _, p in groups)
    out = []
    for (net, planner) in sorted(groups, key=lambda k: (k[0], order.index(k[1]))):
        st = _stats(groups[(net, planner)])
        rec = {"network": net, "planner": planner, "runs": str(st["runs"])}
        for c in SUMMARY_COLUMNS[3:]:
            rec[c] = (str(st[c]) if c == "infeasible_scenarios" else
                      _fmt(st[c], 4 if c.endswith("_ms") else 6))  # type: ignore[arg-type]
        out.append(rec)
    return out


def summary_csv_text(rows: Iterable[Mapping[str, str]]) -> str:
    import csv
    import io

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=SUMMARY_COLUMNS, lineterminator="\n")
    w.writeheader()
    w.writerows(summarize(rows))
    return buf.getvalue()


def _distinct(rows: Iterable[Mapping[str, str]], col: str) -> str:
    vals = sorted({r.get(col, "") for r in rows} - {""})
    return ", ".join(vals) if vals else "unknown"


def table_markdown(rows: Sequence[Mapping[str, str]]) -> str:
    """The headline table (the paper's Table 1 form) with its footnotes, as Markdown."""
    by_planner = _group(rows, "planner")
    lines = [
        ("| Planner | Median collision rate (%) | Zero-collision intersections "
         "| Mean terminal speed (m/s) | Goal rate (%) | Mean max. deceleration (m/s²) "
         "| Abrupt brakes per run | Collision rate, all runs (%) "
         "| Avoidable collision rate (%) "
         "| Collisions (with a never-observed vehicle) | Infeasible scenarios | Runs | Errors |"),
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for planner in planner_order(k[0] for k in by_planner):
        prow = by_planner[(planner,)]
        per_net = _group(prow, "network")
        coll = [_stats(g)["collision_rate"] for g in per_net.values()]
        zero = sum(1 for c in coll if c == 0)
        st = _stats(prow)
        med = statistics.median(coll) if coll else None
        lines.append(
            f"| {planner} | {_pct(med)} "
            f"| {zero} out of {len(per_net)} | {_fmt(st['mean_terminal_speed_mps'], 2)} "
            f"| {_pct(st['goal_rate'])} "
            f"| {_fmt(st['mean_max_decel_mps2'], 2)} | {_fmt(st['mean_abrupt_brakes'], 2)} "
            f"| {_pct(st['collision_rate'])} | {_pct(st['avoidable_collision_rate'])} "
            f"| {st['collisions']} ({st['unobserved_collisions']}) "
            f"| {st['infeasible_scenarios']} | {st['runs']} | {st['errors']} |")
    nets = _group(rows, "network")
    per_net_counts = sorted({len({r["scenario_index"] for r in g}) for g in nets.values()})
    scen = (f"{per_net_counts[0]}" if len(per_net_counts) == 1
            else f"{per_net_counts[0]}–{per_net_counts[-1]}") if per_net_counts else "0"
    baselines = " and ".join(f"`{k}` ({v})" for k, v in BASELINES.items())
    lines += [
        "",
        ("Collision rate: collisions over all runs of a planner at one intersection; the median "
         "is taken over intersections; the all-runs rate pools every intersection's runs. "
         "Avoidable: collisions in scenarios that the exact oracle's search calls feasible (a "
         "collision-free plan to the goal exists), over all runs. Infeasible scenarios: those "
         "with no such plan (the same for every planner). "
         "Collisions in brackets: those with a vehicle the ego never observed before the impact. "
         "Terminal speed: the ego's speed when the run ended (goal, "
         "collision or timeout), averaged over all runs that did not fail."),
        "",
        (f"The baselines {baselines} are reimplementations from the papers' descriptions, not "
         "the authors' code. `naive` and `oracle` are references; `oracle` sees hidden vehicles."),
        "",
        (f"Intersections: {len(nets)}; scenarios per intersection: {scen}; "
         f"root seed: {_distinct(rows, 'root_seed')}; "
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


def report_command(args, cfg) -> int:
    """``sumo-bireach report DIR [--out DIR]``: summary.csv, table.md and PNGs from runs.csv."""
    results = Path(args.results)
    out = Path(args.out) if args.out is not None else results
    rows = read_rows(results / RUNS_CSV)
    summary_path, table_path, table = write_reports(rows, out)
    from ..viz.report_plots import draw_report_plots

    pngs = draw_report_plots(rows, out)
    print(table, end="")
    print()
    print(f"{len(rows)} runs from {results / RUNS_CSV}")
    for p in (summary_path, table_path, *pngs):
        print(f"wrote {p}")
    return 0
