"""Key frames of one run, drawn like the paper's Figures 1 and 2, and an animated GIF.

Buildings grey, observable polygon green, ego blue with its FRS particles, other vehicles red
(observed solid, hidden outlined), BRS initial points coloured by risk, goal as a yellow star,
axes in metres.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import shapely  # noqa: E402
from matplotlib.patches import Polygon as MplPolygon  # noqa: E402

from ..geometry.footprint import rectangle_corners  # noqa: E402

VIEW_HALF_M = 60.0


def _add_geom(ax, geom, **kw) -> None:
    if geom is None or geom.is_empty:
        return
    for g in getattr(geom, "geoms", [geom]):
        if g.geom_type == "Polygon":
            path_pts = [np.asarray(g.exterior.coords)]
            # holes are drawn by painting the interiors over with the face colour of the axes
            ax.add_patch(MplPolygon(path_pts[0], closed=True, **kw))
            for ring in g.interiors:
                ax.add_patch(MplPolygon(np.asarray(ring.coords), closed=True, facecolor="white",
                                        edgecolor="none", zorder=kw.get("zorder", 1)))
        elif hasattr(g, "geoms"):
            _add_geom(ax, g, **kw)


def _draw_static(ax, rm, center, half) -> None:
    view = shapely.box(center[0] - half, center[1] - half, center[0] + half, center[1] + half)
    _add_geom(ax, rm.occluders.intersection(view), facecolor="0.6", edgecolor="0.45",
              linewidth=0.4, zorder=1)
    _add_geom(ax, rm.surface.intersection(view), facecolor="0.93", edgecolor="0.8",
              linewidth=0.3, zorder=1.5)


def _center(rm) -> np.ndarray:
    if not rm.junction_shape.is_empty:
        return np.asarray(rm.junction_shape.centroid.coords[0])
    return np.array([(rm.bbox[0] + rm.bbox[2]) / 2, (rm.bbox[1] + rm.bbox[3]) / 2])


def view_half(rm, scenario, route) -> float:
    """Half the side of the square view: at least VIEW_HALF_M, and wide enough that the ego's
    whole footprint at its start, and the goal, are inside with a margin."""
    center = _center(rm)
    start = route.path.xy(scenario.ego.start_front_s_m - 0.5 * 4.5)
    goal = route.path.xy(scenario.ego.goal_front_s_m)
    reach = max(np.abs(start - center).max(), np.abs(goal - center).max()) + 8.0
    return max(VIEW_HALF_M, float(reach))


def legend_handles() -> list:
    """Proxy artists for every kind of thing a frame may show."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    return [
        Patch(facecolor="0.6", edgecolor="0.45", label="buildings"),
        Patch(facecolor=(0.2, 0.75, 0.3, 0.35), edgecolor=(0.1, 0.5, 0.2, 0.8),
              label="observable region"),
        Patch(facecolor="tab:blue", edgecolor="navy", label="ego"),
        Patch(facecolor="tab:red", edgecolor="darkred", label="other, observed"),
        Patch(facecolor="none", edgecolor="darkred", linestyle="--", label="other, hidden"),
        Line2D([], [], ls="none", marker="o", ms=3, color="tab:blue", alpha=0.6,
               label="FRS: ego at T (particles)"),
        Line2D([], [], ls="none", marker="o", ms=3, color="0.35", alpha=0.5,
               label="BRS: other at t=0, ruled out (w_s = 1)"),
        Line2D([], [], ls="none", marker="o", ms=4, color="#c0392b",
               label="BRS: risk-inducing, colour 1 - w_s"),
        Line2D([], [], ls="none", marker="x", ms=6, color="darkred",
               label="phantom (leading edge)"),
        Line2D([], [], ls="none", marker="*", ms=12, color="gold",
               markeredgecolor="darkgoldenrod", label="goal"),
    ]


def draw_frame(ax, rec, rm, scenario, route, half: float = VIEW_HALF_M,
               static: bool = True) -> None:
    """One key frame of a recorded step on a matplotlib axis (static=False: dynamic parts only,
    over a background drawn once)."""
    center = _center(rm)
    if static:
        _draw_static(ax, rm, center, half)
    poly = rec.visibility.polygon()
    _add_geom(ax, poly, facecolor=(0.2, 0.75, 0.3, 0.35), edgecolor=(0.1, 0.5, 0.2, 0.8),
              linewidth=0.5, zorder=2)
    ex = rec.command.explain or {}
    if "frs_xy" in ex and len(ex["frs_xy"]):
        frs = np.asarray(ex["frs_xy"])
        ax.scatter(frs[:, 0], frs[:, 1], s=2, color="tab:blue", alpha=0.3, zorder=4,
                   label="FRS (ego)")
    if "brs_xy" in ex and len(ex["brs_xy"]):
        brs = np.asarray(ex["brs_xy"])
        ws = np.asarray(ex.get("brs_ws", np.ones(len(brs))))
        risky = ws < 1.0
        if (~risky).any():
            ax.scatter(brs[~risky, 0], brs[~risky, 1], s=2, color="0.35", alpha=0.25, zorder=4)
        if risky.any():
            ax.scatter(brs[risky, 0], brs[risky, 1], s=4, c=1.0 - ws[risky], cmap="Reds",
                       vmin=0, vmax=1, zorder=5, label="BRS (risk-inducing)")
    if "phantoms_xy" in ex and len(ex["phantoms_xy"]):
        ph = np.asarray(ex["phantoms_xy"])
        ax.scatter(ph[:, 0], ph[:, 1], s=8, marker="x", color="darkred", zorder=5,
                   label="phantoms")
    ego = rec.ego
    ec = rectangle_corners(np.array([ego.x_m, ego.y_m]), ego.heading_rad, ego.length_m,
                           ego.width_m)
    ax.add_patch(MplPolygon(ec, closed=True, facecolor="tab:blue", edgecolor="navy", zorder=6))
    for o in rec.snapshot.others:
        oc = rectangle_corners(np.array([o.x_m, o.y_m]), o.heading_rad, o.length_m, o.width_m)
        seen = o.vehicle_id in rec.observed_ids
        ax.add_patch(MplPolygon(oc, closed=True, facecolor="tab:red" if seen else "none",
                                edgecolor="darkred", linestyle="-" if seen else "--",
                                linewidth=1.0, zorder=6))
    goal = route.path.xy(scenario.ego.goal_front_s_m)
    ax.plot([goal[0]], [goal[1]], marker="*", markersize=14, color="gold",
            markeredgecolor="darkgoldenrod", zorder=7)
    ax.set_xlim(center[0] - half, center[0] + half)
    ax.set_ylim(center[1] - half, center[1] + half)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"t = {rec.t_s:.1f} s   v = {ego.speed_mps:.1f} m/s   "
                 f"a = {rec.command.accel_mps2:+.2f} m/s²   risk = {rec.command.risk:.2f}",
                 fontsize=8)


def key_frame_indices(steps, n_frames: int) -> list[int]:
    """The steps to draw: the first and the last, the step of highest risk (if any), the
    slowest step after the start, then steps as far as possible from those chosen, up to
    ``n_frames`` in all (fewer when the run is shorter), in time order.

    Raises:
        ValueError: ``n_frames`` below 1 (no frame is not one frame).
    """
    if n_frames < 1:
        raise ValueError(f"n_frames must be at least 1, got {n_frames}")
    n = len(steps)
    if n == 0:
        return []
    want = min(n_frames, n)
    risk = np.array([r.command.risk for r in steps], dtype=float)
    speed = np.array([r.ego.speed_mps for r in steps], dtype=float)
    candidates = [0, n - 1]
    if risk.max() > 0.0:
        candidates.append(int(np.argmax(risk)))
    if n > 1:
        candidates.append(1 + int(np.argmin(speed[1:])))
    chosen: list[int] = []
    for c in candidates:
        if len(chosen) < want and c not in chosen:
            chosen.append(c)
    idx = np.arange(n)
    while len(chosen) < want:  # farthest from every chosen step (ties: the earliest)
        gap = np.min(np.abs(idx[:, None] - np.array(chosen)[None, :]), axis=1)
        chosen.append(int(np.argmax(gap)))
    return sorted(chosen)


def plot_run(result, rm, scenario, config, out_dir: Path, n_frames: int = 6,
             animate: bool = False, dpi: int = 90) -> list[Path]:
    """Write key frames ``frame_XXX.png`` (and ``run.gif`` with animate) to out_dir."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    route = rm.movements[scenario.ego.movement_id]
    half = view_half(rm, scenario, route)
    written = []
    fig, ax = plt.subplots(figsize=(8.6, 6))
    fig.subplots_adjust(left=0.08, right=0.66)
    _legend(fig)
    for i in key_frame_indices(result.steps, n_frames):
        ax.clear()
        draw_frame(ax, result.steps[i], rm, scenario, route, half)
        path = out_dir / f"frame_{i:03d}.png"
        fig.savefig(path, dpi=dpi)
        written.append(path)
    if animate and result.steps:
        written.append(_gif(fig, ax, result, rm, scenario, route, out_dir / "run.gif", half))
    plt.close(fig)
    return written


def _legend(fig) -> None:
    """The legend and the w_s colour scale, right of the map (drawn once per figure)."""
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    fig.legend(handles=legend_handles(), loc="upper left", bbox_to_anchor=(0.67, 0.93),
               fontsize=7, frameon=False)
    cax = fig.add_axes((0.69, 0.12, 0.02, 0.25))
    cb = fig.colorbar(ScalarMappable(norm=Normalize(0, 1), cmap="Reds"), cax=cax)
    cb.set_label("BRS risk, 1 - w_s", fontsize=7)
    cb.ax.tick_params(labelsize=6)


def _gif(fig, ax, result, rm, scenario, route, path: Path, half: float,
         every: int = 2) -> Path:
    from PIL import Image

    images = []
    ax.clear()
    _draw_static(ax, rm, _center(rm), half)
    static = set(ax.patches) | set(ax.collections) | set(ax.lines)
    for rec in result.steps[::every]:
        for artist in list(ax.patches) + list(ax.collections) + list(ax.lines):
            if artist not in static:
                artist.remove()
        draw_frame(ax, rec, rm, scenario, route, half, static=False)
        fig.canvas.draw()
        buf = np.asarray(fig.canvas.buffer_rgba())[..., :3]
        images.append(Image.fromarray(buf.copy()).quantize(colors=64, method=2))
    images[0].save(path, save_all=True, append_images=images[1:], duration=100 * every, loop=0)
    return path
