"""The exact oracle's plan in the s–t plane: the ego's centre arc length along its route over
time, and, per other vehicle, the centre positions at which the ego would overlap it at each
step (the blocked intervals), so one figure shows why a scenario is or is not feasible."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402


def draw_plan(plan, route, goal_front_s_m: float, ego_length_m: float, path: Path,
              title: str = "", driven: tuple | None = None, dpi: int = 110) -> Path:
    """Write the s–t figure of ``plan`` (a :class:`~sumo_bireach.planners.shared.st_search.Plan`).

    Args:
        plan: the search's answer, with its obstacles.
        route: the ego's movement (for the stop line and the junction's exit).
        goal_front_s_m: the goal as the ego front's arc length (m).
        ego_length_m: the ego's length (m): the figure's s is its footprint centre.
        path: the PNG to write.
        title: first line of the title (e.g. network, scenario).
        driven: (planner name, times, centre arc lengths) of a run to draw beside the plan.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(8, 5))
    obst = plan.obstacles
    cmap = plt.get_cmap("tab10")
    handles = []
    if obst is not None:
        ivals = obst.intervals()
        ids = list(obst.vehicle_ids)
        for j, vid in enumerate(ids):
            boxes = [[(t, lo), (t + obst.dt_s, lo), (t + obst.dt_s, hi), (t, hi)]
                     for v, t, lo, hi in ivals if v == vid]
            if not boxes:
                continue
            colour = cmap(j % 10)
            ax.add_collection(PolyCollection(boxes, facecolors=colour, edgecolors="none",
                                             alpha=0.55, zorder=2))
            blocker = " (blocks every plan)" if vid in plan.blockers else ""
            handles.append(Patch(facecolor=colour, alpha=0.55,
                                 label=f"ego would overlap {vid}{blocker}"))
    t_end = float(plan.t[-1]) if len(plan.t) else 0.0
    ax.plot(plan.t, plan.s, color="tab:blue", lw=2.0, zorder=3)
    handles.append(Line2D([], [], color="tab:blue", lw=2.0, label="ego plan (centre)"))
    if driven is not None:
        name, t_run, s_run = driven
        ax.plot(t_run, s_run, color="tab:red", lw=1.4, ls="--", zorder=3)
        handles.append(Line2D([], [], color="tab:red", lw=1.4, ls="--",
                              label=f"{name} as driven"))
        t_end = max(t_end, float(t_run[-1]) if len(t_run) else t_end)
    if plan.ends == "collision" and len(plan.t):
        ax.plot(plan.t[-1], plan.s[-1], marker="X", color="black", ms=10, zorder=4)
        handles.append(Line2D([], [], marker="X", color="black", ls="none",
                              label="no plan survives the next step"))
    half = 0.5 * ego_length_m
    for s, text, style in ((route.stop_s - half, "front at stop line", ":"),
                           (route.exit_s + half, "back past junction", "-."),
                           (goal_front_s_m - half, "goal", "--")):
        ax.axhline(s, color="0.35", ls=style, lw=0.9, zorder=1)
        ax.text(0.0, s, f" {text}", va="bottom", ha="left", fontsize=7, color="0.3")
    x_max = max(t_end + 2.0, 5.0)
    ax.set_xlim(float(plan.t[0]) if len(plan.t) else 0.0, x_max)
    ax.set_ylim(0.0, min(route.length, goal_front_s_m + 10.0))
    ax.set_xlabel("time (s)")
    ax.set_ylabel("ego centre along its route (m)")
    verdict = (f"feasible: reaches the goal at {plan.t_goal_s:.1f} s" if plan.feasible else
               f"infeasible ({plan.ends} at {t_end:.1f} s); blocked by "
               f"{', '.join(plan.blockers) or 'nobody'}")
    ax.set_title(f"{title}\n{verdict}" if title else verdict, fontsize=9)
    ax.legend(handles=handles, loc="upper left", fontsize=7, framealpha=0.9)
    ax.grid(True, lw=0.3, alpha=0.5)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return path
