"""Gates: each conflict zone of the ego's route as a set check sees it (the exact footprint
overlaps of its overlap table, where it counts as cleared, how far along the other's path an other
still matters, crossing or merge), who may come through it (:class:`Agents`), and the check of
whole ego plans against all of them at once (:func:`plans_clear`). Shared by the leading-edge
baseline and the bireach-plus gate.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numba
import numpy as np

from ...caches import cache
from ...network import Movement, RoadMap
from .conflicts import GRID_M, ConflictZone
from .overlap import OverlapTable, overlap_tables
from .particles import np_minimum

# Paths closer than this (m) run along the same lane: the zone is a merge, not a crossing.
_COINCIDE_M = 0.5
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


def observed_track(entry: tuple[float, ...], t: np.ndarray) -> np.ndarray:
    """An observed vehicle's centre at the times ``t`` (T,): at constant speed, or for an entry
    (s, v, a, v_cap) speeding up at ``a`` from ``v`` to ``v_cap``; what :func:`plans_clear`'s
    compiled loop computes (:func:`_tracks`)."""
    row = tuple(entry) if len(entry) == 4 else (*entry, np.nan, np.nan)
    return _tracks(np.array([row], dtype=float), np.require(t, float, ("C", "W")))[0]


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
    inputs = clear_inputs(t, gates, agents, s0, v0, clear_s, observed_clear_s)
    if inputs is None:
        return np.ones(s.shape[:2], dtype=bool)
    n_t = s.shape[-1]
    ok = _clear(np.ascontiguousarray(s, dtype=float).reshape(-1, n_t), *inputs)
    return ok.reshape(s.shape[:2])


def clear_inputs(t: np.ndarray, gates: list[Gate] | tuple[Gate, ...], agents: list[Agents],
                 s0: float, v0: float, clear_s: list[float] | None = None,
                 observed_clear_s: list[float] | None = None) -> tuple | None:
    """The arguments after the plans of :func:`plans_clear`'s compiled check (:func:`_clear`,
    :func:`row_clear` after :func:`prepare_clear`) for these gates, agents and times; None when
    no zone has anything that may come through it (every plan is clear)."""
    keep = [k for k, ag in enumerate(agents)
            if math.isfinite(ag.phantom_front_s) or ag.observed]
    if not keep:
        return None
    # Every grid entry is either an interval (lo <= hi, both finite) or "no overlap" (+inf,
    # -inf), so a finite lo already says the ego is in overlap reach, and an other's position
    # o >= lo can only hold there: the upper ends are needed only for the observed vehicles.
    lo_g, hi_g, first, last = stacked_grids(tuple(gates[k] for k in keep))
    g_clear = np.array([gates[k].clear_s if clear_s is None else clear_s[k] for k in keep],
                       dtype=float)
    o_clear = g_clear if observed_clear_s is None else \
        np.array([observed_clear_s[k] for k in keep], dtype=float)
    # the phantom sets (front, speed and, for one waiting behind a standing vehicle, the
    # acceleration and speed of Agents.phantom_start; NaN otherwise) and every observed
    # vehicle (an observed_track entry, NaN-padded), with the index of its zone
    sets, has, tracks, owner = [], [], [], []
    for j, k in enumerate(keep):
        ag = agents[k]
        has.append(math.isfinite(ag.phantom_front_s))
        sets.append((ag.phantom_front_s, ag.phantom_speed_mps,
                     *(ag.phantom_start or (np.nan, np.nan))))
        for entry in ag.observed:
            tracks.append(entry if len(entry) == 4 else (*entry, np.nan, np.nan))
            owner.append(j)
    return (float(s0), v0 <= 1e-3, 1.0 / GRID_M, lo_g, hi_g, first, last, g_clear, o_clear,
            np.array(sets, dtype=float), np.array(has, dtype=np.bool_),
            np.array(tracks, dtype=float).reshape(len(tracks), 4),
            np.array(owner, dtype=np.int64), np.ascontiguousarray(t, dtype=float))


@numba.njit(cache=True)
def _track(s_o, v_o, a_o, cap, t):
    """:func:`observed_track` of one entry at one time: s + v·t for ``a_o`` NaN (constant
    speed), else speeding up at a_o from v_o until ``cap``."""
    if a_o != a_o:
        return s_o + v_o * t
    t_up = max(cap - v_o, 0.0) / a_o
    tt = np_minimum(t, t_up)
    return s_o + v_o * tt + 0.5 * a_o * tt * tt + max(cap, v_o) * (t - tt)


@numba.njit(cache=True)
def _tracks(tracks, t):
    """The observed tracks (rows s, v, a, cap; a NaN: constant speed) at the times t (M, T)."""
    track = np.empty((tracks.shape[0], t.shape[0]))
    for m in range(tracks.shape[0]):
        for q in range(t.shape[0]):
            track[m, q] = _track(tracks[m, 0], tracks[m, 1], tracks[m, 2], tracks[m, 3], t[q])
    return track


@numba.njit(cache=True)
def _fronts(sets, has, tracks, t):
    """The phantom fronts at t[1:] (K, T - 1; -inf where nothing hides): front + speed·t, or
    for a set waiting behind a standing vehicle (its row's a not NaN) that vehicle's rear from
    rest at a up to its cap; and the observed tracks at t (M, T, :func:`_tracks`)."""
    n_t = t.shape[0]
    front = np.full((sets.shape[0], max(n_t - 1, 0)), -np.inf)
    for j in range(sets.shape[0]):
        if has[j]:
            for q in range(n_t - 1):
                if sets[j, 2] != sets[j, 2]:
                    front[j, q] = sets[j, 0] + sets[j, 1] * t[q + 1]
                else:
                    front[j, q] = _track(sets[j, 0], 0.0, sets[j, 2], sets[j, 3], t[q + 1])
    return front, _tracks(tracks, t)


@numba.njit(cache=True)
def _clear(s, s0, standing, inv_grid, lo_g, hi_g, first, last, g_clear, o_clear, sets, has,
           tracks, owner, t):
    """:func:`plans_clear`'s loop, plan by plan (rows of ``s``, (N, T)): :func:`row_clear`
    of each row after :func:`prepare_clear`."""
    n, n_t = s.shape
    front, track, finite = prepare_clear(sets, has, tracks, t)
    ok = np.ones(n, dtype=np.bool_)
    cell = np.empty(n_t, dtype=np.int64)
    for i in range(n):
        ok[i] = row_clear(s[i], cell, s0, standing, inv_grid, lo_g, hi_g, first, last,
                          g_clear, o_clear, front, has, track, owner, finite)
    return ok


@numba.njit(cache=True)
def prepare_clear(sets, has, tracks, t):
    """The phantom fronts and observed tracks of :func:`_fronts`, and whether they are all
    finite (fronts below +inf, tracks finite): only then may :func:`row_clear` use the runs."""
    front, track = _fronts(sets, has, tracks, t)
    n_t = t.shape[0]
    finite = True
    for j in range(has.shape[0]):
        if has[j]:
            for q in range(front.shape[1]):
                finite &= front[j, q] < np.inf
    for m in range(track.shape[0]):
        for q in range(n_t):
            finite &= abs(track[m, q]) < np.inf
    return front, track, finite


@numba.njit(cache=True)
def row_clear(s, cell, s0, standing, inv_grid, lo_g, hi_g, first, last, g_clear, o_clear,
              front, has, track, owner, finite):
    """Whether one plan (positions ``s`` (T,)) is clear at every zone; ``cell`` (T,) is
    scratch space. A position's grid cell is floor(s / GRID_M) clipped to the grids, where a
    standing ego (``standing``) that has not moved from ``s0`` looks back by the standing
    tolerance. A plan is not clear at zone j when at some step q, before the clearing point
    (``s[q] < g_clear``), the phantom front at t[q+1] reaches the step's overlap interval
    (``front >= min(lo[q], lo[q+1])``), or it ends inside the zone while something hides
    (``s[-1] < g_clear`` and a finite lo there), or, before ``o_clear``, an observed track
    meets the step's interval (``o[q+1] >= min lo`` and ``o[q] <= max hi``).

    Only steps with an end in zone j's cells ``first[j] .. last[j]`` (where its lo is finite)
    can meet any of these: elsewhere lo is +inf and hi -inf, which no finite front or track
    reaches. Where the plan's cells never decrease, those steps are one run, found by binary
    search; a plan that goes back, or a front or track that is not finite (``finite``
    False), is checked step by step."""
    n_t = s.shape[0]
    n_g, n_cells = lo_g.shape
    ascending = finite
    for q in range(n_t):
        look = s[q]
        if standing and abs(look - s0) <= 1e-9:  # it may stay where SUMO let it rest
            look = look - _STANDING_TOL_M
        c = np.int64(np.floor(look * inv_grid))
        cell[q] = min(max(c, 0), n_cells - 1)
        if q and cell[q] < cell[q - 1]:
            ascending = False
    for j in range(n_g):
        q0, q1 = 0, n_t - 1  # the steps [t_q, t_q+1] to check, q0 <= q < q1
        if ascending:
            a = np.searchsorted(cell, first[j])  # the first sample in the zone's cells
            b = np.searchsorted(cell, last[j], "right")  # the first one past them
            q0, q1 = max(a - 1, 0), min(b, n_t - 1)
        if _conflict(s, cell, lo_g[j], hi_g[j], g_clear[j], o_clear[j], front[j], has[j],
                     track, owner, j, q0, q1):
            return False
    return True


@numba.njit(cache=True)
def _conflict(s, cell, lo, hi, clear, o_clear, front, has, track, owner, j, q0, q1):
    """Whether one plan (positions ``s`` in grid cells ``cell``) is not clear at zone ``j``
    (its grid ``lo``, ``hi``; see :func:`_clear`), its steps q0 <= q < q1 checked."""
    n_t = s.shape[0]
    if has:
        for q in range(q0, q1):
            if s[q] < clear and front[q] >= min(lo[cell[q]], lo[cell[q + 1]]):
                return True
        if s[n_t - 1] < clear and lo[cell[n_t - 1]] < np.inf:
            return True
    for m in range(track.shape[0]):
        if owner[m] != j:
            continue
        for q in range(q0, q1):
            if s[q] < o_clear:
                a, b = cell[q], cell[q + 1]
                if (track[m, q + 1] >= min(lo[a], lo[b])
                        and track[m, q] <= max(hi[a], hi[b])):
                    return True
    return False


def warm_up() -> None:
    """Load (or, the first time on a machine, compile) the compiled loop with the argument
    types the planners pass."""
    grid = np.array([[np.inf, 1.0, np.inf]])
    clear = np.ones(1)
    t = np.arange(2.0)
    t.flags.writeable = False  # (the planners' check times are read-only)
    for standing in (False, True):
        _clear(np.zeros((1, 2)), 0.0, standing, 1.0 / GRID_M, grid, -grid,
               np.ones(1, dtype=np.int64), np.ones(1, dtype=np.int64), clear, clear,
               np.array([[0.0, 1.0, 1.0, 2.0]]), np.ones(1, dtype=bool),
               np.array([[0.0, 1.0, np.nan, np.nan]]), np.zeros(1, dtype=np.int64), t)


@cache(maxsize=512)
def stacked_grids(gates: tuple[Gate, ...]
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The gates' overlap grids (:attr:`Gate._route_grid`) stacked (G, n), padded with "no
    overlap" to a common length, and per gate its first and last cell with an interval (G,)
    (n and -1 for a gate with none); cached per tuple of gates, which hash by identity."""
    grids = [g._route_grid for g in gates]
    n = max(len(lo) for lo, _ in grids)
    lo_s, hi_s = np.full((len(gates), n), np.inf), np.full((len(gates), n), -np.inf)
    first, last = np.full(len(gates), n, dtype=np.int64), np.full(len(gates), -1, dtype=np.int64)
    for j, (lo, hi) in enumerate(grids):
        lo_s[j, :len(lo)], hi_s[j, :len(hi)] = lo, hi
        cells = np.flatnonzero(lo < np.inf)
        if len(cells):
            first[j], last[j] = cells[0], cells[-1]
    return lo_s, hi_s, first, last

