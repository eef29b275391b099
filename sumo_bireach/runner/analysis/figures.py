"""The report's figures: their file names, and the numbers each one shows, computed from the rows
of a runs.csv and handed to :mod:`~sumo_bireach.viz.report_plots`, which draws them.

Only the planners present in the rows appear, in :func:`~.report.planner_order`.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ...records import OUTCOMES
from .report import planner_order, planner_totals
from .stats import wilson

if TYPE_CHECKING:
    from ...viz.report_plots import RatePoint

COLLISION_RATE_PNG = "collision_rate_by_intersection.png"
TRADEOFF_PNG = "collision_vs_goal.png"
TERMINAL_SPEED_PNG = "terminal_speed.png"
OUTCOMES_PNG = "outcomes.png"
REPORT_FIGURES = (COLLISION_RATE_PNG, TRADEOFF_PNG, TERMINAL_SPEED_PNG, OUTCOMES_PNG)

Rows = Iterable[Mapping[str, str]]


def collision_rates_pct(rows: Rows) -> tuple[dict[tuple[str, str], float], list[str]]:
    """The collision rate (%, of the finished runs) by (network, planner), and the planners."""
    counts: dict[tuple[str, str], list[int]] = defaultdict(lambda: [0, 0])
    for r in rows:
        if r["outcome"] == "error":
            continue
        c = counts[(r["network"], r["planner"])]
        c[0] += r["outcome"] == "collision"
        c[1] += 1
    planners = planner_order(p for _, p in counts)
    return {k: 100.0 * c / n for k, (c, n) in counts.items()}, planners


def rate_point(totals: Mapping[str, Any], label: str) -> RatePoint:
    """A point of the collision-against-goal figure from a planner's totals
    (:func:`~.report.planner_totals`): the pooled collision rate with its bootstrap interval
    (over intersections and runs) and the goal rate with its Wilson interval."""
    goal_lo, goal_hi = wilson(totals["goals"], totals["finished"])
    return (label, totals["collision_rate"], totals["collision_rate_lo"],
            totals["collision_rate_hi"], totals["goal_rate"], goal_lo, goal_hi)


def tradeoff_points(rows: Rows) -> tuple[list[RatePoint], list[str]]:
    """One :func:`rate_point` per planner with finished runs, labelled with its name, and every
    planner of the rows."""
    by_planner: dict[str, list[Mapping[str, str]]] = defaultdict(list)
    for r in rows:
        by_planner[r["planner"]].append(r)
    planners = planner_order(by_planner)
    points = []
    for p in planners:
        st = planner_totals(by_planner[p])
        if st["finished"]:
            points.append(rate_point(st, p))
    return points, planners


def terminal_speeds_mps(rows: Rows) -> tuple[dict[str, list[float]], list[str]]:
    """The ego's terminal speeds (m/s) of the runs that did not fail, by planner."""
    speeds: dict[str, list[float]] = defaultdict(list)
    for r in rows:
        if r["outcome"] != "error" and r.get("terminal_speed_mps", "") != "":
            speeds[r["planner"]].append(float(r["terminal_speed_mps"]))
    return dict(speeds), planner_order(speeds)


def outcome_counts(rows: Rows) -> tuple[dict[str, dict[str, int]], list[str]]:
    """The number of runs of each outcome, by planner (every outcome present, 0 or more)."""
    counts: dict[str, dict[str, int]] = defaultdict(lambda: dict.fromkeys(OUTCOMES, 0))
    for r in rows:
        counts[r["planner"]][r["outcome"]] += 1
    return dict(counts), planner_order(counts)


def draw_report_figures(rows: Sequence[Mapping[str, str]], out_dir: Path) -> list[Path]:
    """Write the report's PNGs (:data:`REPORT_FIGURES`) into ``out_dir``; returns their paths."""
    from ...viz import report_plots as plots  # matplotlib loads only when a figure is drawn

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return [
        plots.collision_rate_plot(*collision_rates_pct(rows), out_dir / COLLISION_RATE_PNG),
        plots.tradeoff_plot(*tradeoff_points(rows), out_dir / TRADEOFF_PNG),
        plots.terminal_speed_plot(*terminal_speeds_mps(rows), out_dir / TERMINAL_SPEED_PNG),
        plots.outcome_plot(*outcome_counts(rows), out_dir / OUTCOMES_PNG),
    ]
