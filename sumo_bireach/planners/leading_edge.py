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

import numba
import numpy as np

from .base import Command, Observation, Planner
from .shared.conflicts import candidate_zones
from .shared.desired import desired_for
from .shared.explain import LazyExplain
from .shared.gates import (
    Agents,
    Gate,
    clear_inputs,
    gates_for_route,
    prepare_clear,
    row_clear,
)
from .shared.lane_visibility import leading_edges_within
from .shared.particles import (
    frs_position,
    frs_speed,
    np_maximum,
)

# How far ahead (s) and how finely (s) the plans are checked against the others.
_CHECK_HORIZON_S = 10.0
_CHECK_DT_S = 0.05
_CHECK_T = np.arange(0.0, _CHECK_HORIZON_S + 0.5 * _CHECK_DT_S, _CHECK_DT_S)
_CHECK_T.flags.writeable = False


@numba.njit(cache=True)
def plan_row(row, brake, s0, v0, a, t, dt, a_stop, v_max):
    """One plan of candidate ``a`` into ``row`` (T,): the ego centre arc lengths at times ``t``
    with ``a`` held (``brake`` False), or held for one step ``dt`` and then ``a_stop`` to a
    stop (``brake`` True). Each position is
    :func:`~sumo_bireach.planners.shared.particles.frs_const_accel`'s, its arithmetic as the
    numpy code this replaced made it."""
    if not brake:
        for j in range(t.shape[0]):
            row[j] = frs_position(s0, v0, a, t[j], v_max)
        return
    s1 = frs_position(s0, v0, a, dt, v_max)
    v1 = frs_speed(v0, a, dt, v_max)
    for j in range(t.shape[0]):
        row[j] = _braking_at(s0, v0, a, s1, v1, t[j], dt, a_stop, v_max)


@numba.njit(inline="always")
def _braking_at(s0, v0, a, s1, v1, tq, dt, a_stop, v_max):
    """The position at time ``tq`` of candidate ``a`` held for one step ``dt`` (reaching
    (s1, v1)) and then ``a_stop`` to a stop."""
    if tq <= dt:  # held there
        return frs_position(s0, v0, a, tq, v_max)
    return frs_position(s1, v1, a_stop, np_maximum(tq - dt, 0.0), v_max)


def warm_up() -> None:
    """Load (or compile) the compiled loops with the argument types the planner passes."""
    grid = np.array([[np.inf, 1.0, np.inf]])
    clear, cells = np.ones(1), np.ones(1, dtype=np.int64)
    for standing in (False, True):  # as clear_inputs gives them, with the read-only times
        _admissible(0.0, 1.0, np.zeros(2), 0.1, -6.0, 10.0, 0.0, standing, 1.0 / 0.25, grid,
                    -grid, cells, cells, clear, clear, np.array([[0.0, 1.0, 1.0, 2.0]]),
                    np.ones(1, dtype=bool), np.array([[0.0, 1.0, np.nan, np.nan]]),
                    np.zeros(1, dtype=np.int64), _CHECK_T)
    leader_safe(0.0, 1.0, np.zeros(2), [(10.0, 1.0, 4.5)], 4.5, 1.0, 0.1, -6.0, 10.0)
    cands = candidates_with(np.arange(3.0), 0.5)
    for leaders in ([], [(10.0, 1.0, 4.5)]):  # the planner's search, without any gate
        first_admissible(0.0, 1.0, cands, np.arange(len(cands)), [], [], leaders, 4.5, 1.0,
                         0.1, -6.0, 10.0)


def candidates_with(grid: np.ndarray, u_d: float) -> np.ndarray:
    """``np.unique(np.append(grid, u_d))`` for a strictly ascending grid (m/s²): u_d put in its
    place (no sort); a grid that is not strictly ascending, a NaN u_d, and a zero u_d on a zero
    of the grid (two zeros of either sign), go through ``np.unique`` itself."""
    grid = np.asarray(grid, dtype=float)
    placed, out = _insert_ascending(grid, float(u_d))
    return out if placed else np.unique(np.append(grid, u_d))


@numba.njit(cache=True)
def _insert_ascending(grid, u_d):
    """candidates_with's loop: (True, the candidates) for a strictly ascending ``grid``, u_d
    inserted at ``np.searchsorted``'s place (or the grid copied where u_d is on it); (False,
    empty) where np.unique must decide (see candidates_with)."""
    n = grid.shape[0]
    for i in range(n - 1):
        if not grid[i + 1] > grid[i]:
            return False, grid[:0].copy()
    if u_d != u_d:
        return False, grid[:0].copy()
    k = 0
    while k < n and grid[k] < u_d:
        k += 1
    if k < n and grid[k] == u_d:
        if u_d == 0.0:
            return False, grid[:0].copy()
        return True, grid.copy()
    out = np.empty(n + 1)
    out[:k] = grid[:k]
    out[k] = u_d
    out[k + 1:] = grid[k:]
    return True, out


def admissible(s0: float, v0: float, cands: np.ndarray, gates: list[Gate] | tuple[Gate, ...],
               agents: list[Agents], dt: float, a_min: float, v_max: float) -> np.ndarray:
    """Which candidate accelerations are admissible (C,) bool.

    A candidate is admissible when one of its two plans (:func:`plan_row`: held, or held for
    one step and then braking at a_min) is clear at every zone at once
    (:func:`~sumo_bireach.planners.shared.gates.plans_clear`), checked on a 0.05 s grid over
    10 s. One compiled pass: the held plan first, the braking plan only where the held one is
    not clear, and neither where nothing may come through any zone.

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
    inputs = clear_inputs(_CHECK_T, gates, agents, s0, v0)
    if inputs is None:
        return np.ones(len(cands), dtype=bool)
    return _admissible(float(s0), float(v0), cands, float(dt), float(a_min), float(v_max),
                       *inputs)


@numba.njit(cache=True)
def _admissible(s0, v0, cands, dt, a_stop, v_max, s0_c, standing, inv_grid, lo_g, hi_g, first,
                last, g_clear, o_clear, sets, has, tracks, owner, t):
    """admissible's loop: :func:`_candidate_clear` of every candidate."""
    n_c, n_t = cands.shape[0], t.shape[0]
    front, track, finite = prepare_clear(sets, has, tracks, t)
    ok = np.zeros(n_c, dtype=np.bool_)
    row = np.empty(n_t)
    cell = np.empty(n_t, dtype=np.int64)
    for c in range(n_c):
        ok[c] = _candidate_clear(cands[c], s0, v0, dt, a_stop, v_max, row, cell, s0_c,
                                 standing, inv_grid, lo_g, hi_g, first, last, g_clear, o_clear,
                                 front, has, track, owner, finite, t)
    return ok


@numba.njit(cache=True)
def _candidate_clear(a, s0, v0, dt, a_stop, v_max, row, cell, s0_c, standing, inv_grid, lo_g,
                     hi_g, first, last, g_clear, o_clear, front, has, track, owner, finite, t):
    """Whether candidate ``a`` is admissible: its two plans (:func:`plan_row`: held, then held
    for dt and braking at ``a_stop``), each checked by
    :func:`~sumo_bireach.planners.shared.gates.row_clear` as
    :func:`~sumo_bireach.planners.shared.gates.plans_clear` checks it (after
    :func:`~sumo_bireach.planners.shared.gates.prepare_clear`); the braking plan only where
    the held one is not clear. ``row`` and ``cell`` are scratch space."""
    plan_row(row, False, s0, v0, a, t, dt, a_stop, v_max)
    if row_clear(row, cell, s0_c, standing, inv_grid, lo_g, hi_g, first, last, g_clear,
                 o_clear, front, has, track, owner, finite):
        return True
    plan_row(row, True, s0, v0, a, t, dt, a_stop, v_max)
    return row_clear(row, cell, s0_c, standing, inv_grid, lo_g, hi_g, first, last, g_clear,
                     o_clear, front, has, track, owner, finite)


def leader_safe(s0: float, v0: float, cands: np.ndarray, leaders: list[tuple[float, float, float]],
                ego_length_m: float, margin_m: float, dt: float, a_min: float, v_max: float
                ) -> np.ndarray:
    """(C,) bool: one step of each candidate, then braking at ``a_min`` to a stop, keeps the ego
    more than ``margin_m`` behind every observed vehicle ahead on its route (centre s, speed,
    length), which the model holds at constant speed."""
    cands = np.asarray(cands, dtype=float)
    if not leaders:
        return np.ones(len(cands), dtype=bool)
    return _leader_safe(float(s0), float(v0), cands, *_leader_inputs(v0, cands, leaders, dt,
                                                                      a_min, v_max),
                        float(ego_length_m), float(margin_m), float(dt), float(a_min),
                        float(v_max))


def _leader_inputs(v0: float, cands: np.ndarray, leaders: list[tuple[float, float, float]],
                   dt: float, a_min: float, v_max: float) -> tuple[np.ndarray, np.ndarray]:
    """The leaders (L, 3) and the times of their check: up to the fastest candidate's stop."""
    v_hi = min(max(v0, 0.0) + max(float(cands.max()), 0.0) * dt, v_max)
    t = np.arange(0.0, dt + v_hi / -a_min + 2 * _CHECK_DT_S, _CHECK_DT_S)
    return np.array(leaders, dtype=float).reshape(-1, 3), t


@numba.njit(cache=True)
def _leader_safe(s0, v0, cands, leaders, t, ego_length, margin, dt, a_min, v_max):
    """leader_safe's loop: :func:`_candidate_behind` of every candidate."""
    ok = np.ones(cands.shape[0], dtype=np.bool_)
    for c in range(cands.shape[0]):
        ok[c] = _candidate_behind(cands[c], s0, v0, leaders, t, ego_length, margin, dt, a_min,
                                  v_max)
    return ok


@numba.njit(cache=True)
def _candidate_behind(a, s0, v0, leaders, t, ego_length, margin, dt, a_min, v_max):
    """Whether candidate ``a`` stays behind the leaders: at every time its position held for
    dt and then braking at a_min (frs_const_accel's arithmetic, in the order of the numpy code
    it replaced) leaves every leader's gap s_l + v_l·t − s_e − (ego length + its length)/2 −
    margin above 0."""
    s_hold = frs_position(s0, v0, a, dt, v_max)
    v_hold = frs_speed(v0, a, dt, v_max)
    for q in range(t.shape[0]):
        tq = t[q]
        s_e = _braking_at(s0, v0, a, s_hold, v_hold, tq, dt, a_min, v_max)
        for m in range(leaders.shape[0]):
            gap = leaders[m, 0] + leaders[m, 1] * tq - s_e \
                - 0.5 * (ego_length + leaders[m, 2]) - margin
            if not gap > 0.0:
                return False
    return True


def first_admissible(s0: float, v0: float, cands: np.ndarray, order: np.ndarray,
                     gates: list[Gate] | tuple[Gate, ...], agents: list[Agents],
                     leaders: list[tuple[float, float, float]], ego_length_m: float,
                     margin_m: float, dt: float, a_min: float, v_max: float) -> int:
    """The first candidate in ``order`` (indices into ``cands``) that is :func:`admissible`
    and :func:`leader_safe`, -1 if none is: the same verdicts, each candidate checked only
    until one passes."""
    cands = np.asarray(cands, dtype=float)
    inputs = clear_inputs(_CHECK_T, gates, agents, s0, v0)
    lead = _leader_inputs(v0, cands, leaders, dt, a_min, v_max) if leaders else _NO_LEADERS
    return int(_first_admissible(np.asarray(order, dtype=np.int64), float(s0), float(v0),
                                 cands, float(dt), float(a_min), float(v_max),
                                 inputs is not None, *lead, float(ego_length_m),
                                 float(margin_m), *(inputs or _NO_GATES)))


_NO_LEADERS = (np.zeros((0, 3)), np.zeros(0))
# clear_inputs' types, for a check with nothing that may come through any zone (not made)
_NO_GATES = (0.0, False, 1.0, np.full((1, 2), np.inf), np.full((1, 2), -np.inf),
             np.full(1, 2, dtype=np.int64), np.full(1, -1, dtype=np.int64), np.zeros(1),
             np.zeros(1), np.zeros((1, 4)), np.zeros(1, dtype=np.bool_), np.zeros((0, 4)),
             np.zeros(0, dtype=np.int64), _CHECK_T)


@numba.njit(cache=True)
def _first_admissible(order, s0, v0, cands, dt, a_stop, v_max, check_gates, leaders, lead_t,
                      ego_length, margin, s0_c, standing, inv_grid, lo_g, hi_g, first, last,
                      g_clear, o_clear, sets, has, tracks, owner, t):
    """first_admissible's loop: :func:`_candidate_behind`, then (``check_gates``)
    :func:`_candidate_clear`, candidate by candidate in ``order``."""
    n_t = t.shape[0]
    front, track, finite = prepare_clear(sets, has, tracks, t)
    row = np.empty(n_t)
    cell = np.empty(n_t, dtype=np.int64)
    for k in order:
        a = cands[k]
        if leaders.shape[0] and not _candidate_behind(a, s0, v0, leaders, lead_t, ego_length,
                                                      margin, dt, a_stop, v_max):
            continue
        if check_gates and not _candidate_clear(a, s0, v0, dt, a_stop, v_max, row, cell, s0_c,
                                                standing, inv_grid, lo_g, hi_g, first, last,
                                                g_clear, o_clear, front, has, track, owner,
                                                finite, t):
            continue
        return k
    return -1


def _phantoms_xy(gates: list[Gate], s_c: list[float]) -> np.ndarray:
    """Map coordinates (K, 2) of the phantoms' centres (``s_c`` on each gate's movement), m."""
    return np.array([g.zone.other.path.xy(s) for g, s in zip(gates, s_c, strict=True)],
                    dtype=float).reshape(-1, 2)


class LeadingEdgePlanner(Planner):
    """Set-based leading-edge baseline; see the module docstring."""

    name = "leading-edge"

    def __init__(self, config, roadmap, route, rng) -> None:
        super().__init__(config, roadmap, route, rng)
        ec, tr = config.ego, config.traffic
        self._gates = gates_for_route(roadmap, route, ec.length_m, ec.width_m, tr.length_m,
                                      tr.width_m, config.leading_edge.margin_m)
        self._grid = np.linspace(ec.accel_min_mps2, ec.accel_max_mps2,
                                 config.leading_edge.n_candidates)

    def _plan(self, obs: Observation) -> Command:
        cfg = self.config
        lcfg = cfg.leading_edge
        ego, route, dt = obs.ego, obs.route, obs.step_s
        a_min, v_max = cfg.ego.accel_min_mps2, cfg.ego.speed_max_mps
        len_o = cfg.traffic.length_m
        v_ph = lcfg.phantom_speed_mps
        u_d = desired_for(obs, cfg.desired, cfg.ego.accel_min_mps2)
        gates = self._gates
        # a zone the ego has cleared is irrelevant; one it is inside must still be cleared
        active = [g for g in gates if ego.s_m < g.clear_s]

        agents = []
        ph_mv, ph_s, ph_t = [], [], []
        # the phantom's front at the leading edge: the nearest a hidden vehicle can be (the
        # whole path upstream of the zone looked at: the window reaches back to arc length 0)
        edges = leading_edges_within(obs.visibility, [g.zone.other for g in active],
                                     [g.other_last_s + 0.5 * len_o for g in active], np.inf,
                                     lcfg.lane_sample_m)
        for g, edge in zip(active, edges, strict=True):
            s_c = edge - 0.5 * len_o
            agents.append(Agents(s_c, v_ph))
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

        cands = candidates_with(self._grid, u_d)
        # the admissible candidate closest to u_d (the first of equals): the candidates in that
        # order, until one is admissible; the whole admissible set only for the explanation
        order = np.argsort(np.abs(cands - u_d), kind="stable")
        k = first_admissible(ego.s_m, ego.speed_mps, cands, order, active, agents, leaders,
                             ego.length_m, lcfg.margin_m, dt, a_min, v_max)
        failsafe = k < 0
        accel = a_min if failsafe else float(cands[k])
        u_d_ok = k >= 0 and k == order[0]  # (u_d's own candidate is the first in the order)

        def safe_accels() -> np.ndarray:
            ok = admissible(ego.s_m, ego.speed_mps, cands, active, agents, dt, a_min, v_max)
            ok &= leader_safe(ego.s_m, ego.speed_mps, cands, leaders, ego.length_m,
                              lcfg.margin_m, dt, a_min, v_max)
            return cands[ok]

        explain = LazyExplain({
            "u_d": u_d,
            "phantom_movements": tuple(ph_mv),
            "phantom_s": np.array(ph_s, dtype=float),
            "phantom_arrival_s": np.array(ph_t, dtype=float),
            "candidates": cands,
            "chosen": accel,
            "failsafe": failsafe,
        }, {"phantoms_xy": lambda: _phantoms_xy(active, ph_s), "safe_accels": safe_accels},
            order=("u_d", "phantoms_xy", "phantom_movements", "phantom_s", "phantom_arrival_s",
                   "candidates", "safe_accels"))
        return Command(accel, risk=float(not u_d_ok), explain=explain)
