"""Visibility along a movement's path, computed once per planning step: the visible cells along
arc length and their prefix sums, so that the visible time fraction of any constant-speed
stretch [s_a, s_b] costs O(1) per query (vectorised over particles).

Cells are ``ds`` long; cell k covers [k·ds, (k+1)·ds) and is visible when its midpoint is.
Everything outside [0, path length] is off the map and counts as not visible (a vehicle may be
coming from there).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ..geometry.visibility import Visibility
from ..network import Movement


@functools.lru_cache(maxsize=4096)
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


def leading_edges_within(vis: Visibility, movements: list[Movement], s_before: list[float],
                         reach_m: float, ds: float = 0.5) -> list[float]:
    """Per movement, :meth:`PathVisibility.leading_edge` looking only ``reach_m`` upstream of
    its ``s_before``: the nearest non-visible point there, or the window's start when it is all
    visible (what lies beyond is treated as hidden; nothing from there reaches the zone within
    the horizon that set ``reach_m``). Samples only the windows' cells, in one call."""
    windows, pts = [], []
    for mv, s_b in zip(movements, s_before, strict=True):
        mid = _cell_midpoints(mv, float(ds))
        k_end = int(min(max(np.ceil(s_b / ds), 0), len(mid)))
        k_start = int(max(0, np.floor((s_b - reach_m) / ds)))
        windows.append((k_start, max(k_end, k_start), s_b))
        pts.append(mid[k_start:max(k_end, k_start)])
    visible = vis.visible(np.concatenate(pts)) if pts else np.zeros(0, dtype=bool)
    out, i = [], 0
    for k_start, k_end, s_b in windows:
        hidden = np.flatnonzero(~visible[i:i + k_end - k_start])
        i += k_end - k_start
        if k_end == k_start:
            out.append(float(max(min(s_b, k_end * ds), 0.0)))
        elif len(hidden):
            out.append(float(min((k_start + hidden[-1] + 1) * ds, s_b)))
        else:
            out.append(float(k_start * ds))
    return out
