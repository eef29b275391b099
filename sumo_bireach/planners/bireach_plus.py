"""``bireach-plus`` (SPEC §7): bireach's risk assessment, and a commitment rule beyond the paper.

Ours, not the paper's. Every step it runs bireach's particle filter unchanged
(:class:`~sumo_bireach.planners.shared.reachability.BidirectionalReachability`: particles, FRS,
BRS with the observed-vehicle rule, w_s, eqs. 11-13, DBSCAN, with the ``bireach`` section's
numbers): its command is the *nominal* one and its risk regions are what ``explain`` shows.
Then a commitment gate decides whether the ego may take that command:

- **Per-zone commitment.** For each conflict zone still ahead (the shared gates and overlap
  tables, with both footprints placed as SUMO places them: front on the lane, heading along the
  chord from the back; the path point with the segment's heading is up to a metre off at a
  corner on a tight turn), the hypotheses that could arrive there: the whole set hidden
  behind the leading edge of the view upstream of the zone, moving at ``hidden_speed_mps``
  (so judged from the visible stretch upstream of *this* zone), and every observed vehicle at
  its measured speed. A
  candidate acceleration held for one step is *go-safe* when full acceleration afterwards clears
  every zone before any hypothesis overlaps the ego (the time the ego needs to clear each zone,
  not a fixed horizon), and *stop-safe* when braking at ``stop_decel_mps2`` afterwards stops the
  ego before every zone it has not entered. Merge zones (the shared exit lane) count as cleared
  only at the goal: a hypothesis that reaches the ego from behind on the shared lane before then
  is a collision (others never yield), so merging is a gap rule. The command is the nominal one
  when it is go- or stop-safe, else the safe candidate closest to it: the ego never commits to a
  zone it cannot clear.
- **Creep.** While no candidate is go-safe and the ego is at or past its stop line, it creeps
  at ``creep_speed_mps`` towards the zone (still stop-safe) instead of waiting where the view
  never opens; once a crossing is go-safe it goes at the desired action or faster, whatever the
  particles say (their 1.5 s horizon cannot judge a crossing that takes longer).
- **Refuges.** Where the zones leave a gap along the route (a median, the middle of a wide
  junction), crossing the zones before it and stopping there is a third plan: the ego may cross
  in two stages, each judged like a whole crossing.
- **Exact stops.** The stop plans are the controller's own stepped braking (the last, partial
  step as SUMO integrates it), so a stop-safe state stays stop-safe from step to step.
- **Never stop inside a zone.** Inside a zone, or committed (no stop-safe candidate, and no
  emergency stop at a_min either), it keeps the go-safe candidate closest to max(nominal, u_d),
  or full acceleration when none is: braking there only waits for the collision.
- **Threats from behind.** An observed vehicle behind the ego on its route (after a merge) is a
  hypothesis too: a plan it would run into is neither go- nor stop-safe, so the ego accelerates
  away rather than braking in front of it.
- **Ground seen empty** (the memory of Foresee the Unseen): a hidden vehicle can only have come
  ``hidden_speed_mps`` x dt past where the hidden set's front was one step ago, so a stretch
  seen empty and then shadowed by a passing car stays empty (``memory``).
- **Traffic that reacts** (SPEC §3's ``sumo`` model; none of this can apply to constant
  traffic, which never stands and never drives below its minimum speed):
  - a hidden vehicle cannot pass a standing one on its lane: where nothing hides between that
    vehicle and the zone, the hidden set waits behind it, and moves only as that vehicle may
    when it starts;
  - an observed vehicle slower than ``slow_mps`` may be speeding up (at ``start_accel_mps2``),
    so the ego does not pull out in front of a car that stands at its line and may go;
  - a vehicle that has stood at (or past) its stop line for ``yield_after_s`` while the ego
    held the junction (its front past its own line) yields to the ego: SUMO keeps the ego's
    junction request while it is inside, so that car stays, and so does everything behind it.
    The ego commits past it instead of waiting for a car that waits for it.

Cost: bireach's (flat in the occluded area) plus the gate's, which samples each zone's
movement at fixed cells and checks a fixed number of candidates over a fixed horizon.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numba
import numpy as np

from ..network import Movement
from .base import Command, EgoObs, Observation, Planner
from .shared.conflicts import candidate_zones
from .shared.gates import Agents, Gate, gates_for_route, plans_clear
from .shared.lane_visibility import leading_edges_within
from .shared.particles import frs_position, np_maximum, np_minimum
from .shared.reachability import BidirectionalReachability

# Added to the stop plans' positions (m) beyond their exact stepped stop: rounding only.
_STOP_EPS_M = 1e-3
# Room (m) the comfortable stop plan keeps before a zone. A stop chosen now must still be
# possible one step later, when SUMO's position and speed differ from the plan by millimetres;
# without it the ego could creep to within a millimetre of a zone, find at the next step that
# not even the emergency stop (which decides only whether it is committed, and keeps no room)
# stays out, and go. Seen in the sweep: a creep that ended 0.4 mm short, then full acceleration
# in front of an observed car.
_STOP_ROOM_M = 0.05
# The refuge plan brakes off the step grid; this covers the stepped stop's overshoot there.
_STOP_BUFFER_M = 0.04
# A refuge must leave this much room between two zones (m of centre positions); the ego stops
# this far before the next one.
_REFUGE_MIN_M = 0.5
_REFUGE_BACK_M = 0.25
# Below this speed (m/s) an observed vehicle stands.
_STAND_MPS = 0.1
# A vehicle whose front is this close (m) to its stop line, or past it, waits at the line.
_AT_LINE_M = 2.0
# The leading edge may lie this far (m) past a standing vehicle's front and still be its shadow
# (the visibility's cells along the lane are half a metre).
_BARRIER_TOL_M = 1.0


class PlusExplain(Mapping):
    """bireach's explanation (FRS, BRS, w_s, ...) plus the gate's: ``mode`` (free, approach,
    creep, commit, committed, escape, brake), ``go_safe`` and ``stop_safe`` (per candidate),
    ``candidates``, ``phantoms_xy`` (the leading edge of each active zone), ``nominal`` (bireach's
    command), ``chosen``, and ``zones``: per zone not yet cleared, the other movement, the hidden
    set's front centre along it (-inf: nothing hides, or it waits behind a standing vehicle),
    when it could reach the zone, the observed vehicles that may come through it, and whether
    it alone rules out the go plan
    of the command the ego wants (max(nominal, u_d)): the zone it waits for."""

    _LAZY = ("phantoms_xy", "zones")  # computed on first access: only figures and --explain

    def __init__(self, base: Mapping, extra: dict[str, Any], zones=None) -> None:
        self._base, self._extra, self._zones = base, extra, zones

    def __getitem__(self, key: str) -> Any:
        if key == "phantoms_xy" and key not in self._extra:
            self._extra[key] = np.array([mv.path.xy(s) for mv, s in self._extra["phantoms"]],
                                        dtype=float).reshape(-1, 2)
        if key == "zones" and key not in self._extra:
            self._extra[key] = self._zones() if self._zones is not None else []
        if key in self._extra:
            return self._extra[key]
        return self._base[key]

    def _keys(self) -> list[str]:
        keys = list(self._base)
        keys += [k for k in (*self._extra, *self._LAZY) if k not in keys]
        return keys

    def __iter__(self) -> Iterator[str]:
        return iter(self._keys())

    def __len__(self) -> int:
        return len(self._keys())


def refuge(gates: list[Gate], clear_of: dict[int, float], s0: float) -> float | None:
    """The farthest centre position of the first refuge ahead: a gap between the zones along
    the route (a median, a wide junction's middle) where a standing ego overlaps no other
    movement; None when the zones ahead leave none."""
    spans = sorted((g.table.ego_extent[0], clear_of[id(g)]) for g in gates
                   if math.isfinite(g.table.ego_extent[0]))
    if not spans:
        return None
    reach = spans[0][1]
    for lo, hi in spans[1:]:
        if lo > reach + _REFUGE_MIN_M and reach > s0:
            return lo - _REFUGE_BACK_M
        reach = max(reach, hi)
    return None


def refuge_positions(s1: np.ndarray, v1: np.ndarray, tail: np.ndarray, target: float,
                     a: float, b: float, v_max: float) -> tuple[np.ndarray, np.ndarray]:
    """Centre positions (C, T) of "full acceleration, then braking at ``b`` to a stop at
    ``target``" from (s1, v1) (C,) over the times ``tail`` (T,) after it, and whether such a
    plan exists (C,): not when even braking at once overshoots the target."""
    s1, v1 = s1[:, None], v1[:, None]
    dist = target - s1
    # the speed u at which braking starts: (u² − v1²)/(2a) + u²/(2b) = dist
    u = np.sqrt(np.maximum(dist + v1 * v1 / (2 * a), 0.0) / (1 / (2 * a) + 1 / (2 * b)))
    ok = (dist > 0) & (u >= v1 - 1e-9)
    u = np.clip(u, v1, v_max)
    t_acc = (u - v1) / a
    d_acc = (u * u - v1 * v1) / (2 * a)
    d_brk = u * u / (2 * b)
    t_cru = np.maximum(dist - d_acc - d_brk, 0.0) / np.maximum(u, 1e-9)
    t = tail[None, :]
    t1 = np.minimum(t, t_acc)
    s = s1 + v1 * t1 + 0.5 * a * t1 * t1
    t2 = np.clip(t - t_acc, 0.0, t_cru)
    s = s + u * t2
    t3 = np.clip(t - t_acc - t_cru, 0.0, u / b)
    s = s + u * t3 - 0.5 * b * t3 * t3
    return s, ok[:, 0]


@numba.njit(cache=True)
def _first_step(s0, v0, cands, dt, t, v_max):
    """BireachPlusPlanner._first_step's arithmetic, the numpy code it replaced in its order:
    (s1, v1) (C,), the held positions (C, n) at the n check times t <= dt, the times after."""
    n_c, n_t = cands.shape[0], t.shape[0]
    v1 = np.empty(n_c)
    s1 = np.empty(n_c)
    half = 0.5 * dt
    for c in range(n_c):
        v1[c] = np_minimum(np_maximum(v0 + cands[c] * dt, 0.0), v_max)
        s1[c] = s0 + (v0 + v1[c]) * half
    n_first = 0
    for j in range(n_t):
        n_first += t[j] <= dt
    held = np.empty((n_c, n_first))
    for c in range(n_c):
        for j in range(n_first):
            held[c, j] = s0 + (s1[c] - s0) * (t[j] / dt)
    tail = np.empty(n_t)
    for j in range(n_t):
        tail[j] = np_maximum(t[j] - dt, 0.0)
    return s1, v1, held, tail


@numba.njit(cache=True)
def _go_plan(s1, v1, held, tail, a_max, v_max):
    """The go plans (C, T): the held positions ``held`` (C, n) at the first n check times, then
    full acceleration from (s1, v1) (:func:`frs_position` over the times ``tail`` after the first
    step, as the numpy code it replaced)."""
    n_c, n_t, n_first = s1.shape[0], tail.shape[0], held.shape[1]
    out = np.empty((n_c, n_t))
    for c in range(n_c):
        for j in range(n_first):
            out[c, j] = held[c, j]
        for j in range(n_first, n_t):
            out[c, j] = frs_position(s1[c], v1[c], a_max, tail[j], v_max)
    return out


@numba.njit(cache=True)
def _braking(s1, v1, tail, b, dt, v_max, room, has_room):
    """BireachPlusPlanner._braking's arithmetic, the numpy code it replaced in its order: the
    continuous stop (frs_position), the stepped stop's extra distance once stopped and
    _STOP_EPS_M, then ``room`` when ``has_room``."""
    n_c, n_t = s1.shape[0], tail.shape[0]
    out = np.empty((n_c, n_t))
    bdt = b * dt
    for c in range(n_c):
        r = v1[c] - np.floor(v1[c] / bdt + 1e-12) * bdt
        extra = 0.5 * dt * r - r * r / (2.0 * b)
        t_stop = v1[c] / b - 1e-12
        for j in range(n_t):
            x = frs_position(s1[c], v1[c], -b, tail[j], v_max)
            x = x + ((extra if tail[j] >= t_stop else 0.0) + _STOP_EPS_M)
            out[c, j] = x + room if has_room else x
    return out


@numba.njit(cache=True)
def _closest(cands, mask, target):
    """The candidate of ``mask`` closest to ``target``, the first of equals (as np.argmin of
    np.abs(cands[mask] - target), where the first NaN distance wins); ``mask`` has at least one
    candidate."""
    best, pick = np.inf, -1
    for c in range(cands.shape[0]):
        if mask[c]:
            d = abs(cands[c] - target)
            if d != d:
                return cands[c]
            if pick < 0 or d < best:
                best, pick = d, c
    return cands[pick]


def warm_up() -> None:
    """Load (or, the first time on a machine, compile) the compiled loops with the argument
    types the planner passes."""
    t = np.arange(0.0, 1.0, 0.25)
    t.setflags(write=False)  # as the planner's check times
    s1, v1, held, tail = _first_step(0.0, 1.0, np.zeros(2), 0.1, t, 10.0)
    _go_plan(s1, v1, held, tail, 2.0, 10.0)
    for has_room in (False, True):
        _braking(s1, v1, tail, 3.0, 0.1, 10.0, 0.05 if has_room else 0.0, has_room)
    _closest(np.zeros(2), np.ones(2, dtype=bool), 0.5)


class Plans(NamedTuple):
    """Centre positions (C, T) of each candidate held for one step and then: full acceleration
    (``go``), the comfortable stop (``stop``), and full acceleration then the comfortable stop at
    the refuge (``refuge``: -inf for a candidate that cannot stop there; None without a
    refuge)."""

    go: np.ndarray
    stop: np.ndarray
    refuge: np.ndarray | None


@dataclass
class Threats:
    """Who may meet the ego at this step: the gates not yet cleared (``active``) with who may
    come through each (``agents``), the leading edge of the view upstream of each (``phantoms``:
    the other movement and the hidden set's front centre), and observed vehicles on the ego's own
    lanes ahead (``leaders``) and behind (``followers``) as (centre s, speed, length)."""

    active: list[Gate]
    agents: list[Agents]
    phantoms: list[tuple[Movement, float]]
    leaders: list[tuple[float, float, float]] = field(default_factory=list)
    followers: list[tuple[float, float, float]] = field(default_factory=list)
    # the agents the stop plans are judged against, where a vehicle yields (None: ``agents``)
    stop_agents: list[Agents] | None = None

    def for_stops(self) -> Threats:
        """These threats as the stop plans see them."""
        if self.stop_agents is None:
            return self
        return Threats(self.active, self.stop_agents, self.phantoms, self.leaders,
                       self.followers)


@dataclass
class Verdicts:
    """Per candidate (C,) bool: go-safe, stop-safe, refuge-safe and (checked only when no
    comfortable stop is safe) emergency-stop-safe."""

    go: np.ndarray
    stop: np.ndarray
    refuge: np.ndarray
    emergency: np.ndarray

    @property
    def any_stop(self) -> bool:
        """Whether some stop (comfortable, emergency or at the refuge) stays clear."""
        return bool(self.stop.any() or self.emergency.any() or self.refuge.any())


class BireachPlusPlanner(Planner):
    """bireach's risk assessment with the commitment gate; see the module docstring."""

    name = "bireach-plus"

    def __init__(self, config, roadmap, route, rng) -> None:
        super().__init__(config, roadmap, route, rng)
        pc, tr = config.bireach_plus, config.traffic
        self._reach = BidirectionalReachability(config, config.bireach, roadmap, route, rng)
        # the fixed candidate accelerations and the check times, the same every step
        self._grid = np.linspace(config.ego.accel_min_mps2, config.ego.accel_max_mps2,
                                 pc.n_candidates)
        self._t = np.arange(0.0, pc.horizon_s + 0.5 * pc.check_dt_s, pc.check_dt_s)
        self._t.setflags(write=False)
        # the route's gates, the same every step of the episode
        self._gates = gates_for_route(roadmap, route, config.ego.length_m, config.ego.width_m,
                                      tr.length_m, tr.width_m, pc.margin_m)
        # where each gate counts as cleared (by id), for the goal the observations carry
        self._clear_of: dict[int, float] = {}
        self._goal_c: float | None = None
        # since when each observed vehicle stands (by id), and since when the ego holds the
        # junction
        self._stand_since: dict[str, float] = {}
        self._held_since: float | None = None
        # each zone's hidden-set front at the last step, and who was seen on its movement
        self._memory: dict[int, tuple[float, set[str]]] = {}
        self._memory_t = -np.inf

    # --- plans -----------------------------------------------------------------------------

    def _first_step(self, s0: float, v0: float, cands: np.ndarray, dt: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Each candidate's first step as the controller and SUMO take it (ballistic, the speed
        clipped): (s1, v1) at its end (C,), the positions ``held`` (C, n) at the check times
        within it (a prefix of them) and the times ``tail`` (T,) after it."""
        return _first_step(float(s0), float(v0), np.asarray(cands, dtype=float), float(dt),
                           self._t, float(self.config.ego.speed_max_mps))

    def _braking(self, s1: np.ndarray, v1: np.ndarray, tail: np.ndarray, decel_mps2: float,
                 dt: float, room_m: float | None = None) -> np.ndarray:
        """Centre positions (C, T) of braking at ``decel_mps2`` to a stop from (s1, v1), as the
        controller brakes: in steps, the continuous positions until the last, partial step,
        which SUMO integrates as dt·r/2 (r: the speed left) where the continuous stop takes
        r²/(2b); that difference comes after the stop. ``room_m`` is then added, when given."""
        return _braking(s1, v1, tail, float(decel_mps2), float(dt),
                        float(self.config.ego.speed_max_mps), 0.0 if room_m is None else room_m,
                        room_m is not None)

    def _comfort_plans(self, s0: float, v0: float, cands: np.ndarray, dt: float,
                       refuge_s: float | None) -> Plans:
        """The go, comfortable-stop and (where there is a refuge) refuge plans of each
        candidate. Every row depends on its own candidate and continuation alone."""
        ec, pc = self.config.ego, self.config.bireach_plus
        s1, v1, held, tail = self._first_step(s0, v0, cands, dt)
        n_first = held.shape[1]
        go = _go_plan(s1, v1, held, tail, float(ec.accel_max_mps2), float(ec.speed_max_mps))
        stop = self._braking(s1, v1, tail, pc.stop_decel_mps2, dt, _STOP_ROOM_M)
        ref = None
        if refuge_s is not None:
            ref = np.full((len(cands), len(tail)), -np.inf)
            pos, ok = refuge_positions(s1, v1, tail, refuge_s, ec.accel_max_mps2,
                                       pc.stop_decel_mps2, ec.speed_max_mps)
            ref[ok] = pos[ok] + _STOP_BUFFER_M
            ref[:, :n_first] = held
        stop[:, :n_first] = held
        return Plans(go, stop, ref)

    def _emergency_plan(self, s0: float, v0: float, cands: np.ndarray, dt: float) -> np.ndarray:
        """Centre positions (C, T) of each candidate held for one step, then the emergency stop
        at a_min."""
        s1, v1, held, tail = self._first_step(s0, v0, cands, dt)
        out = self._braking(s1, v1, tail, -self.config.ego.accel_min_mps2, dt)
        out[:, :held.shape[1]] = held
        return out

    # --- one step --------------------------------------------------------------------------

    def _clearing_points(self, goal_c: float) -> dict[int, float]:
        """Where each gate counts as cleared (by id): an observed vehicle on a merging movement
        must not reach the ego on the shared lane before the goal (others never yield); the
        hidden ones are judged up to the merge (leading-edge's clearing point), after which the
        ego sees behind it."""
        if goal_c != self._goal_c:
            self._clear_of = {id(g): max(goal_c, g.clear_s) if g.merge else g.clear_s
                              for g in self._gates}
            self._goal_c = goal_c
        return self._clear_of

    def _threats(self, obs: Observation, clear_of: dict[int, float]) -> Threats:
        """The gates not yet cleared, the hidden set behind the leading edge of the view
        upstream of each (past a merge's clearing point only observed vehicles still count),
        and every observed vehicle sorted into the zones it may come through or the ego's own
        lanes. Where a vehicle yields to the ego, the stop plans are judged as if it did not
        (``stop_agents``): the ego may cross in front of it, never stop in its way."""
        cfg, pc = self.config, self.config.bireach_plus
        ego, route, len_o = obs.ego, obs.route, cfg.traffic.length_m
        active = [g for g in self._gates if ego.s_m < clear_of[id(g)]]
        hide = [g for g in active if ego.s_m < g.clear_s]
        edges = leading_edges_within(obs.visibility, [g.zone.other for g in hide],
                                     [g.other_last_s + 0.5 * len_o for g in hide],
                                     pc.hidden_speed_mps * pc.horizon_s + len_o,
                                     cfg.bireach.lane_sample_m)
        edge_of = {id(g): e - 0.5 * len_o for g, e in zip(hide, edges, strict=True)}
        fronts = [edge_of.get(id(g), -np.inf) for g in active]
        index = {id(g.zone): k for k, g in enumerate(active)}
        stood = self._standing_times(obs)
        held = self._held_for(obs)
        # per zone k, the observed vehicles that may come through it: (centre, speed, length,
        # standing, yielding)
        on: list[list[tuple[float, float, float, bool, bool]]] = [[] for _ in active]
        leaders: list[tuple[float, float, float]] = []
        followers: list[tuple[float, float, float]] = []
        seen_on: dict[int, set[str]] = {}  # the observed vehicles on each gate's movement
        for veh in obs.observed:
            front = route.s_of(veh.lane_id, veh.lane_pos_m)
            if front is not None:  # on the ego's own lanes: ahead or behind it
                s_v = front - 0.5 * veh.length_m
                (leaders if s_v > ego.s_m else followers).append(
                    (s_v, veh.speed_mps, veh.length_m))
                continue
            standing = veh.vehicle_id in stood
            for z, s_o in candidate_zones(tuple(g.zone for g in active), veh.lane_id,
                                          veh.lane_pos_m, veh.length_m):
                k = index[id(z)]
                if s_o > active[k].other_last_s:
                    continue
                yielding = standing and min(stood[veh.vehicle_id], held) >= pc.yield_after_s \
                    and s_o + 0.5 * veh.length_m >= z.other.stop_s - _AT_LINE_M
                on[k].append((s_o, veh.speed_mps, veh.length_m, standing, yielding))
                seen_on.setdefault(id(active[k]), set()).add(veh.vehicle_id)
        if pc.memory:
            fronts = self._remember(obs, active, fronts, seen_on)
        agents = [self._agents(g, f, vs, True) for g, f, vs in zip(active, fronts, on,
                                                                     strict=True)]
        stop_agents = None
        if any(y for vs in on for *_, y in vs):
            stop_agents = [self._agents(g, f, vs, False) for g, f, vs in zip(active, fronts, on,
                                                                               strict=True)]
        phantoms = [(g.zone.other, agents[index[id(g.zone)]].phantom_front_s) for g in hide]
        return Threats(active, agents, [p for p in phantoms if math.isfinite(p[1])],
                       leaders, followers, stop_agents)

    def _agents(self, g: Gate, front: float, on: list[tuple[float, float, float, bool, bool]],
                yields: bool) -> Agents:
        """Who may come through gate ``g``: the hidden set from ``front`` and the observed
        vehicles ``on`` it; a yielding one is taken to stay (with everything behind it) only
        when ``yields``."""
        cfg, pc, len_o = self.config, self.config.bireach_plus, self.config.traffic.length_m
        ag = Agents(front, pc.hidden_speed_mps)
        barrier = None  # the standing vehicle nearest to the zone upstream: (centre, length,
        # yielding, whether it may start)
        for s_o, v_o, len_v, standing, yielding in on:
            yielding = yielding and yields
            starts = v_o < pc.slow_mps and not yielding  # it may be speeding up
            if starts:
                ag.observed.append((s_o, v_o, pc.start_accel_mps2,
                                    max(cfg.bireach.other_speed_max_mps, v_o)))
            else:
                ag.observed.append((s_o, v_o))
            if standing and s_o < g.other_in_s and (barrier is None or s_o > barrier[0]):
                barrier = (s_o, len_v, yielding, starts)
        if barrier is None:
            return ag
        s_b, len_b, yielding, starts = barrier
        # a hidden vehicle cannot pass a standing one on its lane: when nothing hides between it
        # and the zone, the hidden set is behind it, and moves only as that vehicle may (not at
        # all behind one that stays: it yields, or nothing says it may start)
        if math.isfinite(front) and front + 0.5 * len_o <= s_b + 0.5 * len_b + _BARRIER_TOL_M:
            if starts:
                ag.phantom_front_s = min(front, s_b - 0.5 * (len_b + len_o))
                ag.phantom_start = (pc.start_accel_mps2, pc.hidden_speed_mps)
            else:
                ag.phantom_front_s = -np.inf
        if yielding:
            ag.observed = [e for e in ag.observed if e[0] >= s_b]
        return ag

    def _remember(self, obs: Observation, active: list[Gate], fronts: list[float],
                  seen_on: dict[int, set[str]]) -> list[float]:
        """Ground seen empty (Foresee the Unseen's memory): a hidden vehicle can only have come
        ``hidden_speed_mps`` x dt past where the hidden set's front was one step ago, so a
        stretch seen empty then and shadowed now (by a passing car, say) stays empty. The
        memory of a zone is dropped when a vehicle seen on its movement one step ago is not
        seen now (it may be in the shadow), and after a step without a plan. Returns the
        fronts with the memory applied."""
        pc, t = self.config.bireach_plus, obs.t_s
        ids = {v.vehicle_id for v in obs.observed}
        memory: dict[int, tuple[float, set[str]]] = {}
        out = list(fronts)
        fresh = abs(t - obs.step_s - self._memory_t) < 1e-6
        for k, g in enumerate(active):
            if not math.isfinite(out[k]):
                continue
            prev = self._memory.get(id(g))
            if prev is not None and fresh and prev[1] <= ids:
                out[k] = min(out[k], prev[0] + pc.hidden_speed_mps * obs.step_s)
            memory[id(g)] = (out[k], seen_on.get(id(g), set()))
        self._memory, self._memory_t = memory, t
        return out

    def _standing_times(self, obs: Observation) -> dict[str, float]:
        """How long (s) each observed vehicle that stands now has stood, as far as the ego saw:
        a vehicle lost from view starts again when seen again."""
        since = {v.vehicle_id: self._stand_since.get(v.vehicle_id, obs.t_s)
                 for v in obs.observed if v.speed_mps < _STAND_MPS}
        self._stand_since = since
        return {vid: obs.t_s - t0 for vid, t0 in since.items()}

    def _held_for(self, obs: Observation) -> float:
        """How long (s) the ego has held the junction: its front past its stop line (-inf
        before)."""
        if self._held_since is None and obs.ego.front_s_m > obs.route.stop_s:
            self._held_since = obs.t_s
        return -np.inf if self._held_since is None else obs.t_s - self._held_since

    def _candidates(self, nominal: float, u_d: float, creep: float) -> np.ndarray:
        """The fixed grid plus the nominal command, u_d and the creep acceleration, ascending
        and without repeats (np.unique, cheaper)."""
        cands = np.concatenate((self._grid, (nominal, u_d, creep)))
        cands.sort()
        keep = np.empty(len(cands), dtype=bool)
        keep[0] = True
        np.not_equal(cands[1:], cands[:-1], out=keep[1:])
        return cands[keep]

    def _clear(self, s: np.ndarray, th: Threats, ego: EgoObs, goal_c: float,
               clear_of: dict[int, float]) -> np.ndarray:
        """Which plans (P, C) of positions ``s`` (P, C, T) stay clear of every hypothesis: of
        those that could come through a zone, of a leader (every plan follows it, never passes
        through it) and of a follower (it must not run into the ego from behind before the
        goal). ``s`` is clipped in place to the leaders and the ego's position."""
        cfg, pc, t = self.config, self.config.bireach_plus, self._t
        for s_l, v_l, len_l in th.leaders:
            np.minimum(s, s_l + v_l * t - 0.5 * (ego.length_m + len_l)
                       - cfg.desired.idm_min_gap_m, out=s)
        np.maximum(s, ego.s_m, out=s)
        ok = plans_clear(s, t, th.active, th.agents, ego.s_m, ego.speed_mps,
                         [g.clear_s for g in th.active], [clear_of[id(g)] for g in th.active])
        before_goal = s < goal_c
        for s_f, v_f, len_f in th.followers:
            reach = s_f + v_f * t + 0.5 * (ego.length_m + len_f) + pc.margin_m
            ok &= ~np.any(before_goal & (reach >= s), axis=-1)
        return ok

    def _verdicts(self, obs: Observation, cands: np.ndarray, th: Threats, goal_c: float,
                  clear_of: dict[int, float]) -> Verdicts:
        """Each candidate's go, stop and refuge plans checked at once; the emergency stop only
        when no comfortable stop is safe (the only time it decides anything)."""
        ego, dt = obs.ego, obs.step_s
        plans = self._comfort_plans(ego.s_m, ego.speed_mps, cands, dt,
                                    refuge(th.active, clear_of, ego.s_m))
        # without a refuge (the usual case) there is no refuge plan: nothing to check; where a
        # candidate cannot stop at the refuge its row is the stop plan's, and never counts
        has_ref = np.zeros(len(cands), dtype=bool)
        stack = [plans.go, plans.stop]
        if plans.refuge is not None:
            has_ref = plans.refuge[:, -1] > -np.inf
            plans.refuge[~has_ref] = plans.stop[~has_ref]
            stack.append(plans.refuge)
        if th.stop_agents is None:
            ok = self._clear(np.stack(stack), th, ego, goal_c, clear_of)
        else:  # a vehicle yields: the stops are judged as if it did not
            ok = np.concatenate((self._clear(plans.go[None], th, ego, goal_c, clear_of),
                                 self._clear(np.stack(stack[1:]), th.for_stops(), ego, goal_c,
                                             clear_of)))
        go_ok, stop_ok = ok[0], ok[1]
        ref_ok = ok[2] & has_ref if plans.refuge is not None else has_ref
        em_ok = np.zeros(len(cands), dtype=bool)
        if not (stop_ok.any() or ref_ok.any()):
            em = self._emergency_plan(ego.s_m, ego.speed_mps, cands, dt)
            em_ok = self._clear(em[None], th.for_stops(), ego, goal_c, clear_of)[0]
        return Verdicts(go_ok, stop_ok, ref_ok, em_ok)

    @staticmethod
    def _mode(v: Verdicts, th: Threats, cands: np.ndarray, nominal: float, u_d: float,
              creep: float, at_line: bool, a_max: float) -> tuple[str, float]:
        """The mode (free, committed, escape, commit, refuge, creep, approach, brake) and its
        acceleration, from the verdicts; see the module docstring."""

        def closest(mask: np.ndarray, target: float) -> float:
            return float(_closest(cands, mask, float(target)))

        allowed = v.go | v.stop | v.refuge
        if not th.active and (not th.followers or allowed[cands == nominal].any()):
            return "free", nominal  # nothing ahead, and no follower that is a threat
        if not v.any_stop:
            # inside a zone or committed to one (no stop that stays clear of every
            # hypothesis): never brake there; the go-safe candidate closest to the desired
            # action or the nominal one. A threat from behind: get away, at full acceleration.
            if th.followers:
                return "escape", a_max
            return "committed", closest(v.go, max(nominal, u_d)) if v.go.any() else a_max
        if v.go.any() and at_line:
            return "commit", closest(allowed, max(nominal, u_d))
        if v.refuge.any() and at_line:  # cross to the refuge, and wait there
            return "refuge", closest(v.refuge | v.stop, max(nominal, u_d))
        if at_line and v.stop.any():  # no go-safe candidate here
            return "creep", closest(v.stop, creep)
        if allowed.any():
            return "approach", closest(allowed, nominal)
        return "brake", closest(v.emergency, nominal)  # only an emergency stop is left

    def _plan(self, obs: Observation) -> Command:
        base = self._reach.step(obs)
        ec, pc = self.config.ego, self.config.bireach_plus
        ego, route, dt = obs.ego, obs.route, obs.step_s
        nominal, u_d = float(base.accel_mps2), float(base.explain["u_d"])
        goal_c = (obs.goal_front_s_m if obs.goal_front_s_m is not None else route.length) \
            - 0.5 * ego.length_m
        clear_of = self._clearing_points(goal_c)
        th = self._threats(obs, clear_of)
        creep = min(max((pc.creep_speed_mps - ego.speed_mps) / dt, ec.accel_min_mps2),
                    ec.accel_max_mps2)
        cands = self._candidates(nominal, u_d, creep)
        v = self._verdicts(obs, cands, th, goal_c, clear_of)
        at_line = ego.front_s_m >= route.stop_s - 1.0
        mode, accel = self._mode(v, th, cands, nominal, u_d, creep, at_line, ec.accel_max_mps2)
        explain = PlusExplain(base.explain, {
            "mode": mode, "nominal": nominal, "chosen": accel, "candidates": cands,
            "go_safe": v.go, "stop_safe": v.stop, "phantoms": th.phantoms},
            zones=lambda: self._zone_report(obs, th, max(nominal, u_d), clear_of))
        return Command(accel, risk=base.risk, explain=explain)

    def _zone_report(self, obs: Observation, th: Threats, want: float,
                     clear_of: dict[int, float]) -> list[dict[str, Any]]:
        """Per active zone: the other movement, the hidden set's front centre, the observed
        vehicles there and whether the go plan of ``want`` is clear of that zone alone (for
        ``--explain``; not computed in sweeps)."""
        ego, dt = obs.ego, obs.step_s
        plans = self._comfort_plans(ego.s_m, ego.speed_mps, np.array([want]), dt, None)
        out = []
        for g, ag in zip(th.active, th.agents, strict=True):
            one = Threats([g], [ag], [], th.leaders, [])
            go = plans.go[None].copy()
            ok = bool(self._clear(go, one, ego, float("inf"), clear_of)[0, 0])
            out.append({"movement": g.zone.other.movement_id,
                        "phantom_front_s": ag.phantom_front_s,
                        "hidden_arrival_s": max(g.other_in_s - ag.phantom_front_s, 0.0)
                        / ag.phantom_speed_mps,
                        "observed": len(ag.observed), "merge": g.merge, "binding": not ok})
        return out
