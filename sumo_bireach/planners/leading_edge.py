"""The ``leading-edge`` baseline (SPEC §7): a reimplementation, from the paper's description, of the
set-based occlusion handling of Orzechowski et al. 2018 ("Tackling occlusions & limited sensor
range with set-based safety verification"); not the authors' code.

Per conflict zone, one phantom at the leading edge of the observable region upstream of the zone:
the set of every vehicle that may hide behind that edge, moving at up to the phantom speed, so
its front reaches any point at the earliest possible time. Observed vehicles keep their measured
speed. A held acceleration is admissible when holding it, or holding it for one step and then
braking at a_min, keeps the ego's footprint clear of all of them until the ego has left every zone
or stands still outside them. The command is the admissible one closest to u_d. Deterministic.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from ..network import Movement, RoadMap
from .base import Command, Observation, Planner
from .conflicts import GRID_M, ConflictZone
from .desired import desired_for
from .lane_visibility import path_visibility
from .naive import candidate_zones
from .occluded_particles import OverlapTable, overlap_tables
from .particles import frs_const_accel

# Paths closer than this (m) run along the same lane: the zone is a merge, not a crossing.
_COINCIDE_M = 0.5
# How far ahead (s) and how finely (s) the plans are checked against the others.
_CHECK_HORIZON_S = 10.0
_CHECK_DT_S = 0.05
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
    t = 0 and speed, on the zone's movement)."""

    phantom_front_s: float = -np.inf
    phantom_speed_mps: float = 12.0
    observed: list[tuple[float, float]] = field(default_factory=list)


def gates_for_route(rm: RoadMap, route: Movement, ego_length_m: float, ego_width_m: float,
                    other_length_m: float, other_width_m: float, margin_m: float
                    ) -> tuple[Gate, ...]:
    """The gates of every conflict zone of ``route`` (cached per network, route, sizes, margin),
    on :func:`~.occluded_particles.overlap_tables`."""
    return _gates(rm, route.movement_id, round(ego_length_m, 6), round(ego_width_m, 6),
                  round(other_length_m, 6), round(other_width_m, 6), round(margin_m, 6))


@functools.lru_cache(maxsize=256)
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


def plan_positions(s0: float, v0: float, cands: np.ndarray, t: np.ndarray, dt: float,
                   a_min: float, v_max: float, go_accel: float | None = None,
                   stop_accel: float | None = None) -> np.ndarray:
    """Ego centre arc lengths (2, C, T) of the two plans of each candidate at times ``t``: the
    candidate for one step ``dt`` and then ``go_accel`` (plan 0; None: the candidate held), and
    the candidate for one step and then ``stop_accel`` (default ``a_min``) to a stop (plan 1)."""
    cands = np.asarray(cands, dtype=float)
    held, _ = frs_const_accel(s0, v0, cands[:, None], t[None, :], v_max)
    s1, v1 = frs_const_accel(s0, v0, cands[:, None], dt, v_max)
    tail = np.maximum(t[None, :] - dt, 0.0)
    if go_accel is None:
        go = held
    else:
        go, _ = frs_const_accel(s1, v1, np.full_like(s1, go_accel), tail, v_max)
        go = np.where(t[None, :] <= dt, held, go)
    a_stop = a_min if stop_accel is None else stop_accel
    after, _ = frs_const_accel(s1, v1, np.full_like(s1, a_stop), tail, v_max)
    return np.stack([go, np.where(t[None, :] <= dt, held, after)])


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
    # every zone at once: (G, P, C, T) overlap intervals from the gates' stacked grids. Every
    # grid entry is either an interval (lo <= hi, both finite) or "no overlap" (+inf, -inf), so
    # a finite lo already says the ego is in overlap reach, and an other's position o >= lo can
    # only hold there: the upper ends are needed only for the observed vehicles.
    lo_g, hi_g = stacked_grids(tuple(gates[k] for k in keep))
    np.minimum(cell, lo_g.shape[1] - 1, out=cell)
    np.maximum(cell, 0, out=cell)
    lo = np.take(lo_g, cell, axis=1)
    lo_p = np.minimum(lo[..., :-1], lo[..., 1:])  # per step [t_j, t_j+1]
    g_clear = np.array([gates[k].clear_s if clear_s is None else clear_s[k] for k in keep])
    before = s[None] < g_clear[:, None, None, None]  # (G, P, C, T)
    front0 = np.array([agents[k].phantom_front_s for k in keep])
    speed = np.array([agents[k].phantom_speed_mps for k in keep])
    has = np.isfinite(front0)
    front = np.where(has, front0, -np.inf)[:, None] + speed[:, None] * t[None, 1:]  # (G, T-1)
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
        for s_o, v_o in ag.observed:
            o = s_o + v_o * t
            bad[j] |= np.any(live_o & (o[1:] >= lo_p[j]) & (o[:-1] <= hi_p[j]), axis=-1)
    return ~bad.any(axis=0)


@functools.lru_cache(maxsize=512)
def stacked_grids(gates: tuple[Gate, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The gates' overlap grids (:attr:`Gate._route_grid`) stacked (G, n), padded with "no
    overlap" to a common length (cached per tuple of gates, which hash by identity)."""
    grids = [g._route_grid for g in gates]
    n = max(len(lo) for lo, _ in grids)
    lo_s, hi_s = np.full((len(gates), n), np.inf), np.full((len(gates), n), -np.inf)
    for j, (lo, hi) in enumerate(grids):
        lo_s[j, :len(lo)], hi_s[j, :len(hi)] = lo, hi
    return lo_s, hi_s


def admissible(s0: float, v0: float, cands: np.ndarray, gates: list[Gate] | tuple[Gate, ...],
               agents: list[Agents], dt: float, a_min: float, v_max: float) -> np.ndarray:
    """Which candidate accelerations are admissible (C,) bool.

    A candidate is admissible when one of its two plans (:func:`plan_positions`: held, or held
    for one step and then braking at a_min) is clear at every zone at once
    (:func:`plans_clear`), checked on a 0.05 s grid over 10 s.

    Args:
        s0, v0: ego centre arc length (m) and speed (m/s).
        cands: candidate accelerations (C,), m/s².
        gates: the zones still ahead or occupied (K).
        agents: who may come through each zone (K).
        dt: one planning step (s).
        a_min: hardest braking (m/s², negative).
        v_max: the ego model's speed limit (m/s).
    """
    cands = np.asarray(cands, dtype=float)
    t = np.arange(0.0, _CHECK_HORIZON_S + 0.5 * _CHECK_DT_S, _CHECK_DT_S)
    s = plan_positions(s0, v0, cands, t, dt, a_min, v_max)  # (2, C, T)
    return plans_clear(s, t, gates, agents, s0, v0).any(axis=0)


def held_then_brake(s0: float, v0: float, a: np.ndarray, hold_s: float, a_brake: float,
                    t: np.ndarray, v_max: float) -> np.ndarray:
    """Centre arc lengths (C, T): accel a for hold_s, then a_brake to a stop, speed in [0, v_max].
    """
    a = np.asarray(a, dtype=float)[:, None]
    t = np.asarray(t, dtype=float)[None, :]
    s_hold, v_hold = frs_const_accel(s0, v0, a, hold_s, v_max)
    s1, _ = frs_const_accel(s0, v0, a, np.minimum(t, hold_s), v_max)
    s2, _ = frs_const_accel(s_hold, v_hold, a_brake, np.maximum(t - hold_s, 0.0), v_max)
    return np.where(t <= hold_s, s1, s2)


def leader_safe(s0: float, v0: float, cands: np.ndarray, leaders: list[tuple[float, float, float]],
                ego_length_m: float, margin_m: float, dt: float, a_min: float, v_max: float
                ) -> np.ndarray:
    """(C,) bool: one step of each candidate, then braking at ``a_min`` to a stop, keeps the ego
    more than ``margin_m`` behind every observed vehicle ahead on its route (centre s, speed,
    length), which the model holds at constant speed."""
    cands = np.asarray(cands, dtype=float)
    ok = np.ones(len(cands), dtype=bool)
    if not leaders:
        return ok
    v_hi = min(max(v0, 0.0) + max(float(cands.max()), 0.0) * dt, v_max)
    t = np.arange(0.0, dt + v_hi / -a_min + 2 * _CHECK_DT_S, _CHECK_DT_S)
    s_e = held_then_brake(s0, v0, cands, dt, a_min, t, v_max)  # (C, T)
    for s_l, v_l, len_l in leaders:
        gap = s_l + v_l * t[None, :] - s_e - 0.5 * (ego_length_m + len_l) - margin_m
        ok &= np.all(gap > 0.0, axis=1)
    return ok


class LeadingEdgePlanner(Planner):
    """Set-based leading-edge baseline; see the module docstring."""

    name = "leading-edge"

    def _plan(self, obs: Observation) -> Command:
        cfg = self.config
        lcfg = cfg.leading_edge
        ego, route, dt = obs.ego, obs.route, obs.step_s
        a_min, a_max, v_max = cfg.ego.accel_min_mps2, cfg.ego.accel_max_mps2, cfg.ego.speed_max_mps
        len_o = cfg.traffic.length_m
        v_ph = lcfg.phantom_speed_mps
        u_d = desired_for(obs, cfg.desired, cfg.ego.accel_min_mps2)
        gates = gates_for_route(obs.roadmap, route, ego.length_m, ego.width_m, len_o,
                                cfg.traffic.width_m, lcfg.margin_m)
        # a zone the ego has cleared is irrelevant; one it is inside must still be cleared
        active = [g for g in gates if ego.s_m < g.clear_s]

        agents = []
        ph_xy, ph_mv, ph_s, ph_t = [], [], [], []
        for g in active:
            pv = path_visibility(obs.visibility, g.zone.other, lcfg.lane_sample_m)
            # the phantom's front at the leading edge: the nearest a hidden vehicle can be
            edge = pv.leading_edge(g.other_last_s + 0.5 * len_o)
            s_c = edge - 0.5 * len_o
            agents.append(Agents(s_c, v_ph))
            ph_xy.append(g.zone.other.path.xy(s_c))
            ph_mv.append(g.zone.other.movement_id)
            ph_s.append(s_c)
            ph_t.append(max(g.other_in_s - s_c, 0.0) / v_ph)

        leaders: list[tuple[float, float, float]] = []
        index = {id(g.zone): k for k, g in enumerate(active)}
        for veh in obs.observed:
            front_on_route = route.s_of(veh.lane_id, veh.lane_pos_m)
            if front_on_route is not None:
                # on the ego's own lanes: a leader to stay behind, or a follower (its business)
                s_l = front_on_route - 0.5 * veh.length_m
                if s_l > ego.s_m:
                    leaders.append((s_l, veh.speed_mps, veh.length_m))
                continue
            for z, s_o in candidate_zones(tuple(g.zone for g in active), veh.lane_id,
                                          veh.lane_pos_m, veh.length_m):
                k = index[id(z)]
                if s_o <= active[k].other_last_s:  # not yet past the zone
                    agents[k].observed.append((s_o, veh.speed_mps))

        cands = np.unique(np.append(np.linspace(a_min, a_max, lcfg.n_candidates), u_d))
        ok = admissible(ego.s_m, ego.speed_mps, cands, active, agents, dt, a_min, v_max)
        ok &= leader_safe(ego.s_m, ego.speed_mps, cands, leaders, ego.length_m, lcfg.margin_m, dt,
                          a_min, v_max)
        failsafe = not ok.any()
        if failsafe:
            accel = a_min
        else:
            safe = cands[ok]
            accel = float(safe[np.argmin(np.abs(safe - u_d))])
        u_d_ok = bool(ok[np.argmin(np.abs(cands - u_d))])
        explain = {
            "u_d": u_d,
            "phantoms_xy": np.array(ph_xy, dtype=float).reshape(-1, 2),
            "phantom_movements": tuple(ph_mv),
            "phantom_s": np.array(ph_s, dtype=float),
            "phantom_arrival_s": np.array(ph_t, dtype=float),
            "candidates": cands,
            "safe_accels": cands[ok],
            "chosen": accel,
            "failsafe": failsafe,
        }
        return Command(accel, risk=float(not u_d_ok), explain=explain)
