"""The report's figures, drawn from the numbers they are handed: collision rate per intersection
and planner (one row per intersection, so it reads at 74 networks and at 300), collision rate
against goal rate per planner with 95% intervals, terminal-speed distributions and outcome
shares. Each figure shows the planners it is given, in that order. Matplotlib with the Agg
backend (no display)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from ..records import BASELINES, OUTCOMES

OUTCOME_COLOURS = {"goal": "#4c9a2a", "collision": "#c0392b", "timeout": "#e0a000",
                   "error": "#7f7f7f"}
MARKERS = "osD^vP*X<>"

# One point of the collision-against-goal figure: (label, collision rate, its 95% interval's low
# and high end, goal rate, low, high), every rate in [0, 1].
RatePoint = tuple[str, float, float, float, float, float, float]


def _note(planners: Sequence[str]) -> str:
    base = [p for p in planners if p in BASELINES]
    if not base:
        return ""
    return (f"{', '.join(base)}: reimplementation{'s' if len(base) > 1 else ''} from the "
            "papers' descriptions, not the authors' code.")


def _save(fig, path: Path, planners: Sequence[str]) -> Path:
    note = _note(planners)
    if note:
        fig.text(0.01, 0.005, note, fontsize=7, color="0.35", ha="left", va="bottom")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _style(planners: Sequence[str]) -> dict[str, tuple[str, str]]:
    cmap = plt.get_cmap("tab10")
    return {p: (cmap(i % 10), MARKERS[i % len(MARKERS)]) for i, p in enumerate(planners)}


def collision_rate_plot(rate_pct: Mapping[tuple[str, str], float], planners: Sequence[str],
                        path: Path) -> Path:
    """Collision rate per intersection, one row each, sorted by the mean over planners (highest
    at the top), one marker per planner.

    Args:
        rate_pct: collision rate (%, of the finished runs) by (network, planner).
        planners: the planners to show, in the legend's order.
        path: the PNG to write.
    """
    nets = sorted({n for n, _ in rate_pct})

    def mean_rate(net: str) -> float:
        vals = [rate_pct[(net, p)] for p in planners if (net, p) in rate_pct]
        return sum(vals) / len(vals)

    nets.sort(key=lambda n: (mean_rate(n), n))
    style = _style(planners)
    height = max(3.0, 0.16 * len(nets) + 1.6)
    fig, ax = plt.subplots(figsize=(7.5, height))
    for p in planners:
        ys = [i for i, n in enumerate(nets) if (n, p) in rate_pct]
        xs = [rate_pct[(n, p)] for n in nets if (n, p) in rate_pct]
        colour, marker = style[p]
        ax.scatter(xs, ys, s=18, marker=marker, color=colour, label=p, alpha=0.85, zorder=3)
    ax.set_yticks(range(len(nets)))
    ax.set_yticklabels(nets, fontsize=6 if len(nets) > 40 else 8)
    ax.set_ylim(-0.7, len(nets) - 0.3)
    ax.set_xlabel("collision rate (%) of the finished runs")
    ax.set_title(f"Collision rate per intersection ({len(nets)} intersections)")
    ax.grid(axis="x", alpha=0.3)
    ax.grid(axis="y", alpha=0.12)
    ax.legend(fontsize=7, loc="lower right", framealpha=0.9)
    fig.tight_layout(rect=(0, 0.02, 1, 1))
    return _save(fig, path, planners)


def tradeoff_plot(points: Sequence[RatePoint], planners: Sequence[str], path: Path,
                  extra: Sequence[RatePoint] = (), curve_label: str = "") -> Path:
    """Pooled collision rate against goal rate per planner, with 95% intervals.

    Args:
        points: one per planner that has finished runs, labelled with its name.
        planners: every planner of the figure, in the legend's order (their colours and markers
            follow it).
        path: the PNG to write.
        extra: points drawn joined as a curve, e.g. one planner's parameter sweep.
        curve_label: the curve's legend entry.
    """
    style = _style(planners)
    fig, ax = plt.subplots(figsize=(7.0, 5.0))
    for p, coll, coll_lo, coll_hi, goal, goal_lo, goal_hi in points:
        c, g = 100 * coll, 100 * goal
        colour, marker = style[p]
        ax.errorbar(g, c, xerr=_bars(g, 100 * goal_lo, 100 * goal_hi),
                    yerr=_bars(c, 100 * coll_lo, 100 * coll_hi),
                    fmt=marker, color=colour, ms=7, capsize=3, label=p, zorder=3)
    if extra:
        xs = [100 * e[4] for e in extra]
        ys = [100 * e[1] for e in extra]
        ax.plot(xs, ys, "-", color="0.4", lw=1.0, zorder=2, label=curve_label or None)
        for label, c, c_lo, c_hi, g, g_lo, g_hi in extra:
            ax.errorbar(100 * g, 100 * c, xerr=_bars(100 * g, 100 * g_lo, 100 * g_hi),
                        yerr=_bars(100 * c, 100 * c_lo, 100 * c_hi), fmt="o", color="0.4",
                        ms=4, capsize=2, zorder=2)
            ax.annotate(label, (100 * g, 100 * c), textcoords="offset points", xytext=(4, 4),
                        fontsize=7, color="0.3")
    ax.set_xlabel("goal rate (%)")
    ax.set_ylabel("collision rate, all finished runs (%)")
    ax.set_title("Safety against progress (95% intervals)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", framealpha=0.9)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    return _save(fig, path, planners)


def _bars(x: float, lo: float, hi: float) -> list[list[float]]:
    """Error-bar lengths below and above x (a percentile interval may sit beside its point
    estimate by rounding; never negative)."""
    return [[max(x - lo, 0.0)], [max(hi - x, 0.0)]]


def terminal_speed_plot(speeds_mps: Mapping[str, Sequence[float]], planners: Sequence[str],
                        path: Path) -> Path:
    """Distribution of the ego's terminal speed (m/s, ``speeds_mps`` by planner), one box per
    planner in the order of ``planners``."""
    fig, ax = plt.subplots(figsize=(max(6.5, 1.1 * len(planners) + 2), 4.2))
    if planners:
        ax.boxplot([speeds_mps[p] for p in planners], showmeans=True)
        ax.set_xticks(range(1, len(planners) + 1))
        ax.set_xticklabels(planners, fontsize=8)
    ax.set_ylabel("terminal speed (m/s)")
    ax.set_title("Terminal speed per planner")
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    return _save(fig, path, planners)


def outcome_plot(counts: Mapping[str, Mapping[str, int]], planners: Sequence[str],
                 path: Path) -> Path:
    """Share of goal / collision / timeout / error outcomes per planner (stacked bars), from the
    number of runs of each outcome (``counts`` by planner, then outcome)."""
    fig, ax = plt.subplots(figsize=(7.5, 0.6 * max(1, len(planners)) + 1.8))
    left = [0.0] * len(planners)
    for o in OUTCOMES:
        shares = [100.0 * counts[p][o] / max(1, sum(counts[p].values())) for p in planners]
        ax.barh(planners, shares, left=left, color=OUTCOME_COLOURS[o], label=o)
        left = [a + b for a, b in zip(left, shares, strict=True)]
    ax.set_xlim(0, 100)
    ax.set_xlabel("share of runs (%)")
    ax.set_title("Outcomes per planner")
    ax.invert_yaxis()
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    return _save(fig, path, planners)
