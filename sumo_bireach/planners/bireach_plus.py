"""``bireach-plus`` (SPEC §7): bireach's risk assessment, and a commitment rule beyond the paper.

Ours, not the paper's. Every step it runs :class:`~sumo_bireach.planners.bireach.BireachPlanner`
unchanged (particles, FRS, BRS with the observed-vehicle rule, w_s, eqs. 11-13, DBSCAN): its
command is the *nominal* one and its risk regions are what ``explain`` shows. Then a commitment
gate decides whether the ego may take that command:

- **Per-zone commitment.** For each conflict zone still ahead (leading-edge's gates and overlap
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

Cost: bireach's (flat in the occluded area) plus the gate's, which samples each zone's
movement at fixed cells and checks a fixed number of candidates over a fixed horizon.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np

from .base import Command, Observation
from .bireach import BireachPlanner
from .lane_visibility import leading_edges_within
from .leading_edge import Agents, Gate, gates_for_route, plans_clear
from .naive import candidate_zones
from .particles import frs_const_accel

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


class PlusExplain(Mapping):
    """bireach's explanation (FRS, BRS, w_s, ...) plus the gate's: ``mode`` (free, approach,
    creep, commit, committed, escape, brake), ``go_safe`` and ``stop_safe`` (per candidate),
    ``candidates``, ``phantoms_xy`` (the leading edge of each active zone), ``nominal`` (bireach's
    command) and ``chosen``."""

    def __init__(self, base: Mapping, extra: dict[str, Any]) -> None:
        self._base, self._extra = base, extra

    def __getitem__(self, key: str) -> Any:
        if key == "phantoms_xy":  # computed on first access: only figures need it
            if key not in self._extra:
                self._extra[key] = np.array([mv.path.xy(s) for mv, s in self._extra["phantoms"]],
                                            dtype=float).reshape(-1, 2)
            return self._extra[key]
        if key in self._extra:
            return self._extra[key]
        return self._base[key]

    def _keys(self) -> list[str]:
        keys = list(self._base)
        keys += [k for k in (*self._extra, "phantoms_xy") if k not in keys]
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
                   if np.isfinite(g.table.ego_extent[0]))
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


class BireachPlusPlanner(BireachPlanner):
    """bireach's risk assessment with the commitment gate; see the module docstring."""

    name = "bireach-plus"

    def __init__(self, config, roadmap, route, rng) -> None:
        super().__init__(config, roadmap, route, rng)
        pc = config.bireach_plus
        # the fixed candidate accelerations and the check times, the same every step
        self._grid = np.linspace(config.ego.accel_min_mps2, config.ego.accel_max_mps2,
                                 pc.n_candidates)
        self._t = np.arange(0.0, pc.horizon_s + 0.5 * pc.check_dt_s, pc.check_dt_s)
        self._t.setflags(write=False)
        # the route's gates, and where each counts as cleared (by id), per episode
        self._gates: tuple[Gate, ...] = ()
        self._clear_of: dict[int, float] = {}
        self._gates_key: tuple | None = None

    def _plans(self, s0: float, v0: float, cands: np.ndarray, t: np.ndarray, dt: float,
               refuge_s: float | None, emergency: bool = False) -> np.ndarray:
        """Centre positions (P, C, T) of each candidate held for one step ``dt`` and then: full
        acceleration (go), the comfortable stop, and full acceleration then the comfortable
        stop at the refuge (-inf where there is none; left out when there is no refuge); or,
        with ``emergency``, only the emergency stop at a_min (1, C, T). Every row depends on
        its own candidate and continuation alone, so any subset is computed exactly as in the
        full stack."""
        ec, pc = self.config.ego, self.config.bireach_plus
        v_max = ec.speed_max_mps
        # the first step as the controller and SUMO take it (ballistic, the speed clipped)
        v1 = np.minimum(np.maximum(v0 + cands * dt, 0.0), v_max)
        s1 = s0 + (v0 + v1) * (0.5 * dt)
        n_first = int(np.count_nonzero(t <= dt))  # the times within the first step: a prefix
        held = s0 + (s1 - s0)[:, None] * (t[:n_first] / dt)[None, :]  # t / dt in [0, 1]
        tail = np.maximum(t - dt, 0.0)
        if emergency:
            cont = np.array([ec.accel_min_mps2])
        else:
            cont = np.array([ec.accel_max_mps2, -pc.stop_decel_mps2])
        after, _ = frs_const_accel(s1[None, :, None], v1[None, :, None], cont[:, None, None],
                                   tail[None, None, :], v_max)
        # The controller brakes in steps: at the step times the positions are the continuous
        # ones until the last, partial step, which SUMO integrates as dt·r/2 (r: the speed left)
        # where the continuous stop takes r²/(2b); that difference comes after the stop.
        brakes = after if emergency else after[1:]
        b = -cont[-1:, None]
        r = v1[None, :] - np.floor(v1[None, :] / (b * dt) + 1e-12) * (b * dt)
        extra = 0.5 * dt * r - r * r / (2.0 * b)  # (1, C), >= 0
        stopped = tail[None, None, :] >= (v1[None, :] / b)[..., None] - 1e-12
        brakes += np.where(stopped, extra[..., None], 0.0) + _STOP_EPS_M
        if not emergency:
            after[1] += _STOP_ROOM_M
        if refuge_s is None or emergency:
            out = after
        else:
            ref = np.full((len(cands), len(t)), -np.inf)
            pos, ok = refuge_positions(s1, v1, tail, refuge_s, ec.accel_max_mps2,
                                       pc.stop_decel_mps2, v_max)
            ref[ok] = pos[ok] + _STOP_BUFFER_M
            out = np.concatenate([after, ref[None]])
        out[:, :, :n_first] = held[None]
        return out

    def _plan(self, obs: Observation) -> Command:
        base = super()._plan(obs)
        cfg, pc = self.config, self.config.bireach_plus
        ego, route, dt = obs.ego, obs.route, obs.step_s
        a_min, a_max = cfg.ego.accel_min_mps2, cfg.ego.accel_max_mps2
        nominal = float(base.accel_mps2)
        u_d = float(base.explain["u_d"])
        len_o = cfg.traffic.length_m
        goal_c = (obs.goal_front_s_m if obs.goal_front_s_m is not None else route.length) \
            - 0.5 * ego.length_m
        key = (id(obs.roadmap), route.movement_id, ego.length_m, ego.width_m, goal_c)
        if key != self._gates_key:  # the route's gates: the same every step of an episode
            gates = gates_for_route(obs.roadmap, route, ego.length_m, ego.width_m, len_o,
                                    cfg.traffic.width_m, pc.margin_m)
            # an observed vehicle on a merging movement must not reach the ego on the shared
            # lane before the goal (others never yield); the hidden ones are judged up to the
            # merge (leading-edge's clearing point), after which the ego sees behind it
            self._clear_of = {id(g): max(goal_c, g.clear_s) if g.merge else g.clear_s
                              for g in gates}
            self._gates, self._gates_key = gates, key
        clear_of = self._clear_of
        active: list[Gate] = [g for g in self._gates if ego.s_m < clear_of[id(g)]]
        # the leading edge of the view upstream of each zone not yet cleared; past a merge's
        # clearing point only observed vehicles still count
        hide = [g for g in active if ego.s_m < g.clear_s]
        edges = leading_edges_within(obs.visibility, [g.zone.other for g in hide],
                                     [g.other_last_s + 0.5 * len_o for g in hide],
                                     pc.hidden_speed_mps * pc.horizon_s + len_o,
                                     cfg.bireach.lane_sample_m)
        edge_of = {id(g): e - 0.5 * len_o for g, e in zip(hide, edges, strict=True)}
        agents = [Agents(edge_of[id(g)], pc.hidden_speed_mps) if id(g) in edge_of else Agents()
                  for g in active]
        ph_xy = [(g.zone.other, edge_of[id(g)]) for g in hide]
        index = {id(g.zone): k for k, g in enumerate(active)}
        leaders, followers = [], []
        for veh in obs.observed:
            front = route.s_of(veh.lane_id, veh.lane_pos_m)
            if front is not None:  # on the ego's own lanes: ahead or behind it
                s_v = front - 0.5 * veh.length_m
                (leaders if s_v > ego.s_m else followers).append(
                    (s_v, veh.speed_mps, veh.length_m))
                continue
            for z, s_o in candidate_zones(tuple(g.zone for g in active), veh.lane_id,
                                          veh.lane_pos_m, veh.length_m):
                k = index[id(z)]
                if s_o <= active[k].other_last_s:
                    agents[k].observed.append((s_o, veh.speed_mps))

        creep = min(max((pc.creep_speed_mps - ego.speed_mps) / dt, a_min), a_max)
        cands = np.concatenate((self._grid, (nominal, u_d, creep)))
        cands.sort()
        keep = np.empty(len(cands), dtype=bool)  # np.unique, cheaper
        keep[0] = True
        np.not_equal(cands[1:], cands[:-1], out=keep[1:])
        cands = cands[keep]
        t = self._t
        refuge_s = refuge(active, clear_of, ego.s_m)
        g_clear = [g.clear_s for g in active]
        o_clear = [clear_of[id(g)] for g in active]

        def safe(s: np.ndarray) -> np.ndarray:
            """Which plans (P, C) stay clear of every hypothesis: of those that could come
            through a zone, of a leader (every plan follows it, never passes through it) and
            of a follower (it must not run into the ego from behind before the goal)."""
            for s_l, v_l, len_l in leaders:
                np.minimum(s, s_l + v_l * t - 0.5 * (ego.length_m + len_l)
                           - cfg.desired.idm_min_gap_m, out=s)
            np.maximum(s, ego.s_m, out=s)
            ok = plans_clear(s, t, active, agents, ego.s_m, ego.speed_mps, g_clear, o_clear)
            before_goal = s < goal_c
            for s_f, v_f, len_f in followers:
                reach = s_f + v_f * t + 0.5 * (ego.length_m + len_f) + pc.margin_m
                ok &= ~np.any(before_goal & (reach >= s), axis=-1)
            return ok

        s = self._plans(ego.s_m, ego.speed_mps, cands, t, dt, refuge_s)
        # without a refuge (the usual case) there is no refuge plan: nothing to check
        has_ref = np.zeros(len(cands), dtype=bool)
        if len(s) == 3:
            has_ref = s[2, :, -1] > -np.inf
            s[2, ~has_ref] = s[1, ~has_ref]
        ok = safe(s)
        go_ok, stop_ok = ok[0], ok[1]
        ref_ok = ok[2] & has_ref if len(ok) == 3 else has_ref
        # the emergency stop only matters when no comfortable stop is safe: checked only then
        if stop_ok.any() or ref_ok.any():
            em_ok = np.zeros(len(cands), dtype=bool)
        else:
            em_ok = safe(self._plans(ego.s_m, ego.speed_mps, cands, t, dt, None, True))[0]
        at_line = ego.front_s_m >= route.stop_s - 1.0

        def closest(mask: np.ndarray, target: float) -> float:
            return float(cands[mask][np.argmin(np.abs(cands[mask] - target))])

        allowed = go_ok | stop_ok | ref_ok
        if not active and not followers:
            mode, accel = "free", nominal
        elif not active and allowed[cands == nominal].any():
            mode, accel = "free", nominal  # a follower, but not a threat
        elif not (stop_ok.any() or em_ok.any() or ref_ok.any()):
            # inside a zone or committed to one (no stop that stays clear of every
            # hypothesis): never brake there; the go-safe candidate closest to the desired
            # action or the nominal one. A threat from behind: get away, at full acceleration.
            if followers:
                mode, accel = "escape", a_max
            else:
                mode = "committed"
                accel = closest(go_ok, max(nominal, u_d)) if go_ok.any() else a_max
        elif go_ok.any() and at_line:
            mode, target = "commit", max(nominal, u_d)
            accel = closest(allowed, target)
        elif ref_ok.any() and at_line:  # cross to the refuge, and wait there
            mode = "refuge"
            accel = closest(ref_ok | stop_ok, max(nominal, u_d))
        elif not go_ok.any() and at_line and stop_ok.any():
            mode = "creep"
            accel = closest(stop_ok, creep)
        elif allowed.any():
            mode = "approach"
            accel = closest(allowed, nominal)
        else:  # only an emergency stop is left
            mode = "brake"
            accel = closest(em_ok, nominal)
        explain = PlusExplain(base.explain, {
            "mode": mode, "nominal": nominal, "chosen": accel, "candidates": cands,
            "go_safe": go_ok, "stop_safe": stop_ok, "phantoms": ph_xy})
        return Command(accel, risk=base.risk, explain=explain)
