"""Visibility along a movement's path, computed once per planning step: the visible cells along
arc length and their prefix sums, so that the visible time fraction of any constant-speed
stretch [s_a, s_b] costs O(1) per query (vectorised over particles).

Cells are ``ds`` long; cell k covers [k·ds, (k+1)·ds) and is visible when its midpoint is.
Everything outside [0, path length] is off the map and counts as not visible (a vehicle may be
coming from there).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from ...caches import cache
from ...geometry.visibility import Visibility, point_visible
from ...network import Movement
from .particles import np_maximum, np_minimum


@cache(maxsize=4096)
def _cell_midpoints(movement: Movement, ds: float) -> np.ndarray:
    n = max(1, int(np.ceil(movement.length / ds)))
    mid = (np.arange(n) + 0.5) * ds
    xy = movement.path.xy(np.minimum(mid, movement.length))
    xy.flags.writeable = False
    return xy


@dataclass(frozen=True, eq=False)
class PathVisibility:
    """Which cells of one movement's path are inside the observable region at this step."""

    movement: Movement
    ds: float
    visible: np.ndarray  # (n,) bool per cell
    cum: np.ndarray  # (n+1,) visible length up to each cell boundary, m

    @property
    def occluded_m(self) -> float:
        """Length of the path that is not visible (occluded or out of range), m."""
        return float(self.ds * np.count_nonzero(~self.visible))

    def _F(self, s: np.ndarray) -> np.ndarray:
        """Visible length over [0, s] (m); s clipped to the path."""
        n = len(self.visible)
        s = np.clip(s, 0.0, n * self.ds)
        k = np.minimum((s / self.ds).astype(np.int64), n - 1)
        return self.cum[k] + (s - k * self.ds) * self.visible[k]

    def at(self, s: np.ndarray) -> np.ndarray:
        """Whether arc length(s) ``s`` lie in a visible cell (off the path: False)."""
        s = np.asarray(s, dtype=float)
        n = len(self.visible)
        k = np.floor(s / self.ds).astype(np.int64)
        inside = (k >= 0) & (k < n)
        return inside & self.visible[np.clip(k, 0, n - 1)]

    def fraction(self, s_a: np.ndarray, s_b: np.ndarray) -> np.ndarray:
        """Visible fraction of the stretch from s_a to s_b (s_a <= s_b), i.e. the time fraction
        a constant-speed mover spends visible; where s_a == s_b, the indicator at s_a."""
        s_a = np.asarray(s_a, dtype=float)
        s_b = np.asarray(s_b, dtype=float)
        length = s_b - s_a
        safe = np.where(length > 1e-9, length, 1.0)
        frac = (self._F(s_b) - self._F(s_a)) / safe
        return np.where(length > 1e-9, np.clip(frac, 0.0, 1.0), self.at(s_a).astype(float))

    def leading_edge(self, s_before: float) -> float:
        """Arc length of the nearest non-visible point upstream of ``s_before``: the downstream
        end of the nearest invisible cell, where a hidden vehicle could first emerge. When all of
        [0, s_before) is visible it is 0, the map's edge (off the map counts as not visible)."""
        n = len(self.visible)
        k_end = int(min(max(np.ceil(s_before / self.ds), 0), n))
        hidden = np.flatnonzero(~self.visible[:k_end])
        if len(hidden):
            return float(min((hidden[-1] + 1) * self.ds, s_before))
        return 0.0


def path_visibility(vis: Visibility, movement: Movement, ds: float = 0.5) -> PathVisibility:
    """Sample the observable region along a movement's path (cells of ``ds`` metres)."""
    mid = _cell_midpoints(movement, float(ds))
    visible = vis.visible(mid)
    cum = np.concatenate([[0.0], np.cumsum(visible) * ds])
    return PathVisibility(movement, float(ds), visible, cum)


def paths_visible(vis: Visibility, movements: tuple[Movement, ...], ds: float = 0.5
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Which cells of each movement's path are visible (:attr:`PathVisibility.visible` of
    :func:`path_visibility` for each), in one call for all of them.

    Returns:
        (visible, first): the movements' cells one after another (P,) bool, and where each
        movement's cells start (M + 1,): movement k's are ``visible[first[k]:first[k + 1]]``.
    """
    pts, first = _stacked_midpoints(tuple(movements), float(ds))
    return vis.visible(pts), first


@cache(maxsize=1024)
def _stacked_midpoints(movements: tuple[Movement, ...], ds: float
                       ) -> tuple[np.ndarray, np.ndarray]:
    mids = [_cell_midpoints(mv, ds) for mv in movements]
    pts = np.concatenate(mids) if mids else np.zeros((0, 2))
    first = np.concatenate([[0], np.cumsum([len(m) for m in mids])]).astype(np.int64)
    for arr in (pts, first):
        arr.flags.writeable = False
    return pts, first


def leading_edges_within(vis: Visibility, movements: list[Movement], s_before: list[float],
                         reach_m: float, ds: float = 0.5) -> list[float]:
    """Per movement, :meth:`PathVisibility.leading_edge` looking only ``reach_m`` upstream of
    its ``s_before``: the nearest non-visible point there, or the window's start when it is all
    visible (what lies beyond is treated as hidden; nothing from there reaches the zone within
    the horizon that set ``reach_m``). Samples only the windows' cells, in one call; the
    windows' layout is computed once per (movements, s_before, reach_m, ds)."""
    return _windows(tuple(movements), tuple(float(s) for s in s_before), float(reach_m),
                    float(ds)).edges(vis)


@dataclass(frozen=True, eq=False)
class _EdgeWindows:
    """The cells of every window of :func:`leading_edges_within`, concatenated."""

    pts: np.ndarray  # (P, 2) cell midpoints of all windows
    k_start: np.ndarray  # (W,) first cell of each window on its movement
    k_end: np.ndarray  # (W,) one past its last cell
    s_before: np.ndarray  # (W,) m
    first: np.ndarray  # (W,) start of each window in pts
    ds: float

    def edges(self, vis: Visibility) -> list[float]:
        return _window_edges(self.pts, *vis.point_test, self.k_start, self.k_end,
                             self.s_before, self.first, self.ds).tolist()


@numba.njit(cache=True)
def _window_edges(pts, sx, sy, width, n_bins, radius, r_max, k_start, k_end, s_before, first,
                  ds):
    """_EdgeWindows.edges' loop: per window, the end of its last hidden cell (the cells' midpoints
    ``pts``, from ``first`` on, tested with :func:`point_visible` from the last cell back, so
    only until the first hidden one), capped at s_before; the window's start when all of it is
    seen; for an empty window, s_before clipped to [0, the path's end]."""
    out = np.empty(k_start.shape[0])
    for w in range(k_start.shape[0]):
        n = k_end[w] - k_start[w]
        if n <= 0:
            out[w] = np_maximum(np_minimum(s_before[w], k_end[w] * ds), 0.0)
            continue
        out[w] = k_start[w] * ds
        for q in range(n - 1, -1, -1):
            c = first[w] + q
            if not point_visible(pts[c, 0], pts[c, 1], sx, sy, width, n_bins, radius, r_max):
                out[w] = np_minimum((k_start[w] + q + 1) * ds, s_before[w])
                break
    return out


def warm_up() -> None:
    """Load (or compile) the compiled loop with the argument types the planners pass."""
    k0, k1, s = np.zeros(1, dtype=np.int64), np.ones(1, dtype=np.int64), np.ones(1)
    pts, radius = np.zeros((1, 2)), np.ones(8)
    for arr in (k0, k1, s, pts, radius):
        arr.flags.writeable = False  # as _EdgeWindows and Visibility hold them
    _window_edges(pts, 1.0, 0.0, 2.0 * np.pi / 8, 8, radius, 1.0, k0, k1, s, k0, 0.5)


@cache(maxsize=1024)
def _windows(movements: tuple[Movement, ...], s_before: tuple[float, ...], reach_m: float,
             ds: float) -> _EdgeWindows:
    k0, k1, pts = [], [], []
    for mv, s_b in zip(movements, s_before, strict=True):
        mid = _cell_midpoints(mv, ds)
        k_end = int(min(max(np.ceil(s_b / ds), 0), len(mid)))
        k_start = int(max(0, np.floor((s_b - reach_m) / ds)))
        k0.append(k_start)
        k1.append(max(k_end, k_start))
        pts.append(mid[k_start:max(k_end, k_start)])
    k_start, k_end = np.array(k0, dtype=np.int64), np.array(k1, dtype=np.int64)
    n = k_end - k_start
    first = np.concatenate([[0], np.cumsum(n)[:-1]]).astype(np.int64)
    allpts = np.concatenate(pts) if pts else np.zeros((0, 2))
    out = _EdgeWindows(allpts, k_start, k_end, np.array(s_before, dtype=float), first, ds)
    for arr in (out.pts, out.k_start, out.k_end, out.s_before, out.first):
        arr.flags.writeable = False
    return out
