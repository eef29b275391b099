"""Gates: each conflict zone of the ego's route as a set check sees it (the exact footprint
overlaps of its overlap table, where it counts as cleared, how far along the other's path an other
still matters, crossing or merge), who may come through it (:class:`Agents`), and the check of
whole ego plans against all of them at once (:func:`plans_clear`). Shared by the leading-edge
baseline and the bireach-plus gate.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from ...caches import cache
from ...network import Movement, RoadMap
from .conflicts import GRID_M, ConflictZone
from .overlap import OverlapTable, overlap_tables

# Paths closer than this (m) run along the same lane: the zone is a merge, not a crossing.
_COINCIDE_M = 0.5
# plans_clear checks zone by zone from this many plan points (P·C·T) on.
BY_ZONE_MIN_POINTS = 8192
# A standing ego may have rolled this far (m) past where its plan stopped it; it may stay there.
_STANDING_TOL_M = 0.1


@dataclass(frozen=True, eq=False)
class Gate:
    """One conflict zone as the leading-edge rule sees it: the exact footprint overlaps of the
    zone (the other's footprint inflated by the margin), where it counts as cleared, and how far
    along the other's path an other still matters. Arc lengths are footprint centres (m)."""

    table: OverlapTable
    clear_s: float  # the ego's centre past this: the zone is behind it
    other_in_s: float  # the other's first centre position at which the footprints may overlap
    other_last_s: float  # an other whose centre is beyond this no longer matters
    merge: bool  # the two paths end on the same lane

    @property
    def zone(self) -> ConflictZone:
        return self.table.zone

    @functools.cached_property
    def _route_grid(self) -> tuple[np.ndarray, np.ndarray]:
        """The table on the grid k·GRID_M from arc length 0 (one entry per cell, plus a last one
        with no overlap for every position off the table)."""
        k0 = int(round(self.table.ego_s0 / GRID_M))
        n = k0 + len(self.table.lo) + 1
        lo, hi = np.full(n, np.inf), np.full(n, -np.inf)
        lo[k0:n - 1], hi[k0:n - 1] = self.table.lo, self.table.hi
        return lo, hi

    def lookup_cells(self, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) for grid cells ``k`` = floor(s / GRID_M), any shape (see OverlapTable)."""
        lo, hi = self._route_grid
        kc = np.clip(k, 0, len(lo) - 1)
        return lo[kc], hi[kc]


@dataclass
class Agents:
    """Who may come through one zone: the phantom set (the front of the hidden vehicles' centres
    at t = 0, moving at ``speed``; -inf when nothing hides) and observed vehicles (centre at
    t = 0 and speed, on the zone's movement; a third and fourth entry, an acceleration and the
    speed it stops at, for one that may be speeding up)."""

    phantom_front_s: float = -np.inf
    phantom_speed_mps: float = 12.0
    observed: list[tuple[float, ...]] = field(default_factory=list)
    # (a, v_cap): the hidden set waits behind a standing vehicle that may start at a; its front
    # then moves as that vehicle's rear may, from rest at a up to v_cap (None: at its speed)
    phantom_start: tuple[float, float] | None = None

    def phantom_front(self, t: np.ndarray) -> np.ndarray:
        """The front of the phantom set at the times ``t``."""
        if self.phantom_start is None:
            return self.phantom_front_s + self.phantom_speed_mps * t
        return observed_track((self.phantom_front_s, 0.0, *self.phantom_start), t)


def observed_track(entry: tuple[float, ...], t: np.ndarray) -> np.ndarray:
    """An observed vehicle's centre at the times ``t`` (T,): at constant speed, or for an entry
    (s, v, a, v_cap) speeding up at ``a`` from ``v`` to ``v_cap``."""
    if len(entry) == 2:
        s_o, v_o = entry
        return s_o + v_o * t
    s_o, v_o, a_o, cap = entry
    t_up = max(cap - v_o, 0.0) / a_o
    tt = np.minimum(t, t_up)
    return s_o + v_o * tt + 0.5 * a_o * tt * tt + max(cap, v_o) * (t - tt)


def gates_for_route(rm: RoadMap, route: Movement, ego_length_m: float, ego_width_m: float,
                    other_length_m: float, other_width_m: float, margin_m: float
                    ) -> tuple[Gate, ...]:
    """The gates of every conflict zone of ``route`` (cached per network, route, sizes, margin),
    on :func:`~.occluded_particles.overlap_tables`."""
    return _gates(rm, route.movement_id, round(ego_length_m, 6), round(ego_width_m, 6),
                  round(other_length_m, 6), round(other_width_m, 6), round(margin_m, 6))


@cache(maxsize=256)
def _gates(rm: RoadMap, route_id: str, le: float, we: float, lo: float, wo: float, m: float
           ) -> tuple[Gate, ...]:
    route = rm.movements[route_id]
    out = []
    for tab in overlap_tables(rm, route, le, we, lo, wo, m):
        z = tab.zone
        first, last = tab.ego_extent
        if not np.isfinite(first):
            continue
        has = tab.lo <= tab.hi
        other_in, other_last = float(tab.lo[has].min()), float(tab.hi[has].max())
        gap = np.hypot(*(route.path.xy(z.ego_s) - z.other.path.xy(z.match_s)).T)
        coincide = gap < _COINCIDE_M
        merge = bool(coincide[-1])
        clear = last
        if merge:
            # The zone runs on along the shared lane to the route's end. It counts as cleared
            # once the ego is a car length (and the margin) past the merge point: an other that
            # meets it after that runs into it from behind.
            apart = np.flatnonzero(~coincide)
            k = int(apart[-1]) + 1 if len(apart) else 0
            clear = min(float(z.ego_s[k]) + 0.5 * (le + lo) + m + GRID_M, route.length)
            other_last = float(z.match_s[k])
        out.append(Gate(tab, clear, other_in, other_last, merge))
    return tuple(out)



def plans_clear(s: np.ndarray, t: np.ndarray, gates: list[Gate] | tuple[Gate, ...],
                agents: list[Agents], s0: float, v0: float,
                clear_s: list[float] | None = None,
                observed_clear_s: list[float] | None = None) -> np.ndarray:
    """Which plans are clear at every zone at once, (P, C) bool for positions ``s`` (P, C, T) at
    times ``t`` (T,).

    A plan is clear at a zone when, at every checked time before the ego passes the zone's
    clearing point (``clear_s``, default each gate's own; for observed vehicles
    ``observed_clear_s`` when given), the ego's footprint overlaps neither the phantom set
    (whose front moves at the phantom speed; everything behind it may be there) nor an observed
    vehicle (constant speed); each step [t_j, t_j+1] is checked against the union of its two
    ends' overlap intervals. A plan that ends inside a zone is never clear of a
    phantom: the phantom set arrives eventually.
    """
    keep = [k for k, ag in enumerate(agents)
            if np.isfinite(ag.phantom_front_s) or ag.observed]
    if not keep:
        return np.ones(s.shape[:2], dtype=bool)
    look = s
    if v0 <= 1e-3:  # standing: it may stay where SUMO let it come to rest
        look = np.where(np.abs(s - s0) <= 1e-9, s - _STANDING_TOL_M, s)
    cell = np.floor(look * (1.0 / GRID_M)).astype(np.int64)
    # Every grid entry is either an interval (lo <= hi, both finite) or "no overlap" (+inf,
    # -inf), so a finite lo already says the ego is in overlap reach, and an other's position
    # o >= lo can only hold there: the upper ends are needed only for the observed vehicles.
    lo_g, hi_g = stacked_grids(tuple(gates[k] for k in keep))
    np.minimum(cell, lo_g.shape[1] - 1, out=cell)
    np.maximum(cell, 0, out=cell)
    args = (s, t, cell, lo_g, hi_g, keep, gates, agents, clear_s, observed_clear_s)
    # Two exact ways (both tested against the definition): every zone at once, or zone by zone
    # on only what comes within its reach, which pays its Python loop back on large checks.
    return _clear_by_zone(*args) if s.size >= BY_ZONE_MIN_POINTS else _clear_stacked(*args)


def _clear_stacked(s: np.ndarray, t: np.ndarray, cell: np.ndarray, lo_g: np.ndarray,
                   hi_g: np.ndarray, keep: list[int], gates, agents, clear_s, observed_clear_s
                   ) -> np.ndarray:
    """:func:`plans_clear` with every zone at once: (G, P, C, T) overlap intervals from the
    gates' stacked grids (``cell``: the plans' grid cells, clipped to them)."""
    lo = np.take(lo_g, cell, axis=1)
    lo_p = np.minimum(lo[..., :-1], lo[..., 1:])  # per step [t_j, t_j+1]
    g_clear = np.array([gates[k].clear_s if clear_s is None else clear_s[k] for k in keep])
    before = s[None] < g_clear[:, None, None, None]  # (G, P, C, T)
    front0 = np.array([agents[k].phantom_front_s for k in keep])
    speed = np.array([agents[k].phantom_speed_mps for k in keep])
    has = np.isfinite(front0)
    front = np.where(has, front0, -np.inf)[:, None] + speed[:, None] * t[None, 1:]  # (G, T-1)
    for j, k in enumerate(keep):
        if has[j] and agents[k].phantom_start is not None:
            front[j] = agents[k].phantom_front(t[1:])
    hit = front[:, None, None, :] >= lo_p  # in overlap reach and the phantom set is there
    hit &= before[..., :-1]  # before clearing
    bad = hit.any(axis=-1)  # (G, P, C)
    # still inside a zone at the end: the phantom set gets there eventually
    bad |= before[..., -1] & (lo[..., -1] < np.inf) & has[:, None, None]
    if any(agents[k].observed for k in keep):
        hi = np.take(hi_g, cell, axis=1)
        hi_p = np.maximum(hi[..., :-1], hi[..., 1:])
    for j, k in enumerate(keep):
        ag = agents[k]
        if not ag.observed:
            continue
        live_o = before[j, ..., :-1] if observed_clear_s is None else \
            s[..., :-1] < observed_clear_s[k]
        for entry in ag.observed:
            o = observed_track(entry, t)
            bad[j] |= np.any(live_o & (o[1:] >= lo_p[j]) & (o[:-1] <= hi_p[j]), axis=-1)
    return ~bad.any(axis=0)


def _clear_by_zone(s: np.ndarray, t: np.ndarray, cell: np.ndarray, lo_g: np.ndarray,
                   hi_g: np.ndarray, keep: list[int], gates, agents, clear_s, observed_clear_s
                   ) -> np.ndarray:
    """:func:`plans_clear` zone by zone, each on the plans and steps within its reach."""
    ok = np.ones(s.shape[:2], dtype=bool)
    # A zone's intervals are finite only on a run of cells [k_a, k_b] (its reach): wherever a
    # plan's cell is outside it, lo is +inf and nothing can be hit there. So each zone checks
    # only the plans whose cell range meets its reach, over the steps [t_j, t_j+1] that touch
    # a time when some plan's cell is in reach (decided on the cells' ranges per plan and per
    # time: no monotonicity of the plans is assumed).
    n_t = s.shape[-1]
    s_f, cell_f = s.reshape(-1, n_t), cell.reshape(-1, n_t)
    r_min, r_max = cell_f.min(axis=1), cell_f.max(axis=1)  # per plan
    c_min, c_max = cell_f.min(axis=0), cell_f.max(axis=0)  # per time
    reach_a, reach_b = reach_cells(tuple(gates[k] for k in keep))
    ok_f = ok.reshape(-1)
    for j, k in enumerate(keep):
        times = np.flatnonzero((c_max >= reach_a[j]) & (c_min <= reach_b[j]))
        if not len(times):
            continue  # no plan ever in reach of this zone: all clear of it
        rows = np.flatnonzero((r_max >= reach_a[j]) & (r_min <= reach_b[j]))
        # steps i in [first - 1, last] (step i joins times i and i + 1), as times [i0, i1)
        i0, i1 = max(int(times[0]) - 1, 0), min(int(times[-1]) + 1, n_t - 1) + 1
        bad = _zone_bad(s_f[rows, i0:i1], t[i0:i1], cell_f[rows, i0:i1], lo_g[j], hi_g[j],
                        gates[k].clear_s if clear_s is None else clear_s[k], agents[k],
                        None if observed_clear_s is None else observed_clear_s[k],
                        i1 == n_t)
        if bad is not None:
            ok_f[rows[bad]] = False
    return ok


def _zone_bad(s: np.ndarray, t: np.ndarray, cell: np.ndarray, lo_row: np.ndarray,
              hi_row: np.ndarray, g_clear: float, ag: Agents, observed_clear: float | None,
              at_end: bool) -> np.ndarray | None:
    """:func:`plans_clear`'s verdict at one zone for plans ``s`` (R, W) over a window of W
    times (the last one the plans' last time when ``at_end``): (R,) bool, True where the plan
    is not clear (None: all clear)."""
    lo = np.take(lo_row, cell)
    lo_p = np.minimum(lo[..., :-1], lo[..., 1:])  # per step [t_j, t_j+1]
    before = s < g_clear
    bad = None
    if np.isfinite(ag.phantom_front_s):
        front = ag.phantom_front(t[1:])
        hit = front >= lo_p  # in overlap reach and the phantom set is there
        hit &= before[..., :-1]  # before clearing
        bad = hit.any(axis=-1)
        if at_end:
            # still inside a zone at the end: the phantom set gets there eventually
            bad |= before[..., -1] & (lo[..., -1] < np.inf)
    if ag.observed:
        hi = np.take(hi_row, cell)
        hi_p = np.maximum(hi[..., :-1], hi[..., 1:])
        live_o = before[..., :-1] if observed_clear is None else s[..., :-1] < observed_clear
        if bad is None:
            bad = np.zeros(s.shape[:-1], dtype=bool)
        for entry in ag.observed:
            o = observed_track(entry, t)
            bad |= np.any(live_o & (o[1:] >= lo_p) & (o[:-1] <= hi_p), axis=-1)
    return bad


@cache(maxsize=512)
def reach_cells(gates: tuple[Gate, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Per gate of :func:`stacked_grids`, the first and last grid cell with an interval (G,)
    each; (0, -1) for a gate without any (cached per tuple of gates, like the grids)."""
    lo_s, _ = stacked_grids(gates)
    first, last = np.zeros(len(gates), dtype=np.int64), np.full(len(gates), -1, dtype=np.int64)
    for j in range(len(gates)):
        k = np.flatnonzero(np.isfinite(lo_s[j]))
        if len(k):
            first[j], last[j] = k[0], k[-1]
    return first, last


@cache(maxsize=512)
def stacked_grids(gates: tuple[Gate, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The gates' overlap grids (:attr:`Gate._route_grid`) stacked (G, n), padded with "no
    overlap" to a common length (cached per tuple of gates, which hash by identity)."""
    grids = [g._route_grid for g in gates]
    n = max(len(lo) for lo, _ in grids)
    lo_s, hi_s = np.full((len(gates), n), np.inf), np.full((len(gates), n), -np.inf)
    for j, (lo, hi) in enumerate(grids):
        lo_s[j, :len(lo)], hi_s[j, :len(hi)] = lo, hi
    return lo_s, hi_s

