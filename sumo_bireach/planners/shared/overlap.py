"""Overlap tables: for ego centre positions along its route, the interval of another movement's
centre positions where the two footprints (placed as SUMO places them) overlap, per conflict
zone. Shared by the leading-edge rule, the bireach-plus gate and the occluded-particles baseline.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numba
import numpy as np

from ...caches import cache
from ...geometry.footprint import rect_pair_overlaps
from ...network import Movement, RoadMap
from .conflicts import GRID_M, ConflictZone, zones_for_route

# Sideways growth (m) of the footprints in the tables: a quarter-metre step along a curved path
# turns a footprint slightly.
_CURVE_PAD_M = 0.1


@dataclass(frozen=True, eq=False)
class OverlapTable:
    """For ego centre positions on a grid along its route: the interval of the other's centre
    positions on its path (one conflict zone's movement) where the two footprints overlap.

    Computed with rectangle tests of the model footprints (centre on the path, heading of the
    path), the other's inflated by ``margin_m`` on every side, on grids of GRID_M along both
    paths; both footprints are grown by half a cell at either end so that no overlap between
    grid points is lost. Entry k covers ego centres in [s_k, s_k+1] with s_k = ego_s0 + k·GRID_M:
    the hull of both ends' intervals, widened by one cell, so that a lookup by floor index is
    never optimistic. No overlap: lo = +inf, hi = -inf.
    """

    zone: ConflictZone
    ego_s0: float
    lo: np.ndarray  # (n,) m
    hi: np.ndarray  # (n,) m

    def lookup(self, s_e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) for ego centre positions ``s_e`` (any shape); (+inf, -inf) off the table."""
        lo, hi, _ = self.padded
        k = self.padded_cells(s_e)
        return lo[k], hi[k]

    def padded_cells(self, s_e: np.ndarray) -> np.ndarray:
        """Indices into :attr:`padded` (int64, the shape of ``s_e``) of ego centre positions:
        cell floor((s - ego_s0) / GRID_M) + 1, and the sentinels 0 and n + 1 off the table."""
        k = np.floor((np.asarray(s_e, dtype=float) - self.ego_s0) / GRID_M).astype(np.int64)
        np.clip(k, -1, len(self.lo), out=k)
        k += 1
        return k

    @functools.cached_property
    def padded(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(lo, hi, lo <= hi) with one "no overlap" entry (+inf, -inf) before and after the
        table, indexed by :meth:`padded_cells`: a lookup is then one gather."""
        lo = np.concatenate([[np.inf], self.lo, [np.inf]])
        hi = np.concatenate([[-np.inf], self.hi, [-np.inf]])
        out = (lo, hi, lo <= hi)
        for arr in out:
            arr.setflags(write=False)
        return out

    @functools.cached_property
    def padded_ranges(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Range queries on :attr:`padded`'s lo and hi in O(1): (least lo (L, n + 2), greatest
        hi (L, n + 2), floor(log2(k)) for k = 0 .. n + 2): the extremes of the padded entries
        a .. b (a <= b) are those of rows j = floor(log2(b - a + 1)) at a and at b - 2^j + 1
        (a sparse table)."""
        lo, hi, _ = self.padded
        out = _sparse_tables(lo, hi)
        for arr in out:
            arr.setflags(write=False)
        return out

    @functools.cached_property
    def ego_extent(self) -> tuple[float, float]:
        """First and last ego centre position (m) of any overlap; (inf, -inf) if there is none."""
        k = np.flatnonzero(self.lo <= self.hi)
        if not len(k):
            return np.inf, -np.inf
        return self.ego_s0 + GRID_M * float(k[0]), self.ego_s0 + GRID_M * float(k[-1] + 1)


def overlap_tables(rm: RoadMap, route: Movement, ego_length_m: float, ego_width_m: float,
                   other_length_m: float, other_width_m: float, margin_m: float,
                   sumo_pose: bool = True) -> tuple[OverlapTable, ...]:
    """One table per conflict zone of ``route`` (cached per network, route, sizes and margin).

    Both footprints are placed as SUMO places them (:meth:`Path.vehicle_pose`: front on the
    path, heading along the chord from the back). ``sumo_pose=False`` places them at the path
    point with the segment's heading instead, as the baselines did before; on a tight turn the
    two differ by up to about a metre at a corner and 12° (measured on the committed networks),
    more than the usual margin. It is kept only for the test that shows this.
    """
    return _tables(rm, route.movement_id, round(ego_length_m, 6), round(ego_width_m, 6),
                   round(other_length_m, 6), round(other_width_m, 6), round(margin_m, 6),
                   bool(sumo_pose))


def _poses(mv: Movement, s: np.ndarray, length: float, sumo_pose: bool
           ) -> tuple[np.ndarray, np.ndarray]:
    if sumo_pose:
        return mv.path.vehicle_pose(s, length)
    return mv.path.xy(s), mv.path.heading(s)


@cache(maxsize=256)
def _tables(rm: RoadMap, route_id: str, le: float, we: float, lo: float, wo: float, m: float,
            sumo_pose: bool = True) -> tuple[OverlapTable, ...]:
    route = rm.movements[route_id]
    lo_m, wo_m = lo + 2.0 * m, wo + 2.0 * m
    reach = 0.5 * (np.hypot(le + GRID_M, we + _CURVE_PAD_M)
                   + np.hypot(lo_m + GRID_M, wo_m + _CURVE_PAD_M))
    out = []
    for z in zones_for_route(rm, route, le, we, lo, wo):
        # the zones come from corridors; the footprints reach up to ``reach`` beyond them
        e0 = GRID_M * np.floor(max(z.ego_s_in - reach, 0.0) / GRID_M)
        s_e = np.arange(e0, min(z.ego_s_out + reach, route.length) + 1.5 * GRID_M, GRID_M)
        s_o = np.arange(max(z.other_s_in - reach, 0.0),
                        min(z.other_s_out + reach, z.other.length) + GRID_M, GRID_M)
        (e_xy, e_hd), (o_xy, o_hd) = (_poses(route, s_e, le, sumo_pose),
                                      _poses(z.other, s_o, lo, sumo_pose))
        # both footprints grown by half a grid cell at either end (and a little sideways for
        # curved paths): any overlap between grid points shows at the nearest grid points
        lo_k, hi_k = _overlap_hull(reach * reach, e_xy, np.cos(e_hd), np.sin(e_hd), o_xy,
                                   np.cos(o_hd), np.sin(o_hd), s_o,
                                   0.5 * (le + GRID_M), 0.5 * (we + _CURVE_PAD_M),
                                   0.5 * (lo_m + GRID_M), 0.5 * (wo_m + _CURVE_PAD_M))
        lo_u = np.minimum(lo_k[:-1], lo_k[1:]) - GRID_M
        hi_u = np.maximum(hi_k[:-1], hi_k[1:]) + GRID_M
        for arr in (lo_u, hi_u):
            arr.flags.writeable = False
        out.append(OverlapTable(z, float(s_e[0]), lo_u, hi_u))
    return tuple(out)


# The pairs _overlap_hull tests: squared centre distance below reach² (1 + this). Two
# rectangles that overlap (by more than footprint's tolerance on every axis) have their centres
# closer than the sum of their half diagonals, ``reach``; the slack only keeps rounding of the
# distance from dropping such a pair (the array code this replaced prefiltered with
# |e|² + |o|² - 2 e·o, whose rounding near the bound differs; the rectangle test decides).
_REACH_SLACK = 1e-9


@numba.njit(cache=True)
def _overlap_hull(reach2, e_xy, e_cos, e_sin, o_xy, o_cos, o_sin, s_o, la, wa, lb, wb):
    """Per ego grid point i, the least and greatest s_o[j] whose footprint overlaps the ego's
    (+inf and -inf if none): the rectangle test of :func:`rect_pair_overlaps` with the half
    sizes la, wa (ego) and lb, wb (other), made for the pairs whose centres are within reach
    (``reach2``, squared, with :data:`_REACH_SLACK`); no pair beyond it can overlap."""
    n_e, n_o = e_xy.shape[0], o_xy.shape[0]
    bound = reach2 * (1.0 + _REACH_SLACK)
    lo = np.full(n_e, np.inf)
    hi = np.full(n_e, -np.inf)
    for i in range(n_e):
        ex, ey, ca, sa = e_xy[i, 0], e_xy[i, 1], e_cos[i], e_sin[i]
        for j in range(n_o):
            dx, dy = o_xy[j, 0] - ex, o_xy[j, 1] - ey
            if dx * dx + dy * dy < bound and rect_pair_overlaps(dx, dy, ca, sa, o_cos[j],
                                                                o_sin[j], la, wa, lb, wb):
                lo[i] = min(lo[i], s_o[j])
                hi[i] = max(hi[i], s_o[j])
    return lo, hi


@numba.njit(cache=True)
def _sparse_tables(lo, hi):
    """OverlapTable.padded_ranges: row j of each table holds the least lo (greatest hi) of
    the 2^j entries from each position on (where that many remain)."""
    n = lo.shape[0]
    levels = 1
    while (1 << levels) <= n:
        levels += 1
    lo_t = np.full((levels, n), np.inf)
    hi_t = np.full((levels, n), -np.inf)
    lo_t[0] = lo
    hi_t[0] = hi
    for j in range(1, levels):
        half = 1 << (j - 1)
        for i in range(n - (1 << j) + 1):
            lo_t[j, i] = min(lo_t[j - 1, i], lo_t[j - 1, i + half])
            hi_t[j, i] = max(hi_t[j - 1, i], hi_t[j - 1, i + half])
    log2 = np.zeros(n + 1, np.int64)
    for k in range(2, n + 1):
        log2[k] = log2[k // 2] + 1
    return lo_t, hi_t, log2


def warm_up() -> None:
    """Load (or, the first time on a machine, compile) the compiled loops with the argument
    types the tables pass."""
    one, xy = np.ones(1), np.zeros((1, 2))
    _overlap_hull(1.0, xy, one, one, xy, one, one, one, 1.0, 1.0, 1.0, 1.0)
    lo, hi = np.array([np.inf, 1.0, np.inf]), np.array([-np.inf, 1.0, -np.inf])
    for arr in (lo, hi):
        arr.setflags(write=False)  # as OverlapTable.padded
    _sparse_tables(lo, hi)
