"""The exact oracle's search (SPEC §7): the fastest collision-free speed profile along the ego's
route when every other vehicle's future is known.

The others keep their speeds exactly (speed mode 0) along known movements, so the world is a
function of time: at every step t_k = t0 + k·dt of the episode, the set of ego centre positions
whose footprint overlaps some other's is known in advance (the *blocked* cells of the s–t plane).
The ego's dynamics are the controller's, exactly: an acceleration a held for one step,
v_k+1 = clip(v_k + a·dt, 0, v_max), d_k+1 = d_k + dt·(v_k + v_k+1)/2 (SUMO's ballistic update, in
SUMO's lane-position units d; see :meth:`~sumo_bireach.network.Movement.sumo_distance`).

The search is a breadth-first sweep over time: every state of step k is expanded by every
action, states in a blocked cell are dropped, and the states of step k+1 are thinned to one per
(distance, speed) bin. Each kept state is an exact state reached by an exact action sequence, so
the plan that comes out is executable as it is. It is conservative: a cell is blocked when any
centre position inside it overlaps an other inflated by the margin (the ego's footprint grown by
the cell and the heading change across it), so a plan it calls collision-free, replayed in SUMO,
never collides. The first step that reaches the goal gives the soonest arrival (at the action and
bin resolution); no goal before the timeout: the plan that stays collision-free longest.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ...config import Config
from ...geometry.footprint import rect_pairs_overlap
from ...network import Movement, RoadMap
from ..base import TrueVehicle

# Goal and presence comparisons: SUMO's positions are exact to about 1e-6 m.
_EPS = 1e-9
# Bin size factors (x bin_d_m, bin_v_mps) of the successive sweeps: a coarse sweep finds most
# plans in milliseconds (measured on the committed networks: at most one step later than the
# finest sweep's in 26 of 370 scenarios); only where it finds none do finer ones run, down to
# half the configured bins before a scenario is called infeasible.
_BINS = (4.0, 2.0, 1.0, 0.5)
# The per-vehicle searches that explain an infeasible scenario stop at the configured bins.
_BINS_EXPLAIN = (4.0, 2.0, 1.0)


@dataclass(frozen=True)
class KnownOther:
    """Another vehicle whose future is known: its front starts at SUMO distance ``depart_d`` on
    its movement at ``depart_s`` and moves at ``speed_mps``; it is on the network while its front
    has not passed the end of its route."""

    vehicle_id: str
    movement: Movement
    speed_mps: float
    depart_s: float
    depart_d: float
    length_m: float
    width_m: float

    def front_d(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(front SUMO distance, present) at scenario times ``t``."""
        t = np.asarray(t, dtype=float)
        d = self.depart_d + self.speed_mps * (t - self.depart_s)
        present = (t >= self.depart_s - _EPS) & (d <= self.movement.sumo_length + _EPS)
        return d, present


@dataclass(frozen=True)
class SearchSettings:
    """Resolution of the search; see :class:`~sumo_bireach.config.OracleConfig`."""

    actions: tuple[float, ...]
    dt_s: float
    speed_max_mps: float
    margin_m: float
    cell_m: float
    bin_d_m: float
    bin_v_mps: float


@dataclass(eq=False)
class Obstacles:
    """The blocked cells of the s–t plane: cell i covers ego centre positions [i·h, (i+1)·h)
    along the route, step k is time t0 + k·dt. ``hits`` lists every (vehicle, step, cell) that
    is blocked, for explanations and plots."""

    t0_s: float
    dt_s: float
    cell_m: float
    n_cells: int
    vehicle_ids: tuple[str, ...]
    hit_vehicle: np.ndarray  # (H,) index into vehicle_ids
    hit_step: np.ndarray  # (H,)
    hit_cell: np.ndarray  # (H,)
    n_steps: int

    def grid(self, without: frozenset[int] = frozenset()) -> np.ndarray:
        """(n_steps + 1, n_cells) bool: blocked, leaving out the vehicles in ``without``."""
        g = np.zeros((self.n_steps + 1, self.n_cells + 1), dtype=bool)  # last: off the route
        keep = ~np.isin(self.hit_vehicle, list(without)) if without else slice(None)
        g[self.hit_step[keep], self.hit_cell[keep]] = True
        return g

    def intervals(self) -> list[tuple[str, float, float, float]]:
        """Per vehicle and step, the blocked centre positions as (id, t, s_lo, s_hi) runs."""
        out = []
        if not len(self.hit_step):
            return out
        order = np.lexsort((self.hit_cell, self.hit_step, self.hit_vehicle))
        j, k, i = self.hit_vehicle[order], self.hit_step[order], self.hit_cell[order]
        brk = np.flatnonzero((np.diff(j) != 0) | (np.diff(k) != 0) | (np.diff(i) != 1)) + 1
        starts = np.concatenate([[0], brk])
        ends = np.concatenate([brk, [len(i)]]) - 1
        for a, b in zip(starts, ends, strict=True):
            out.append((self.vehicle_ids[j[a]], self.t0_s + k[a] * self.dt_s,
                        i[a] * self.cell_m, (i[b] + 1) * self.cell_m))
        return out


@dataclass(eq=False)
class Plan:
    """The search's answer. ``accels[k]`` is held from step k to k+1; ``t``, ``s`` (ego centre
    arc length, m) and ``v`` are the states of the plan, step 0 the start."""

    feasible: bool
    accels: np.ndarray
    t: np.ndarray
    s: np.ndarray
    v: np.ndarray
    d: np.ndarray  # SUMO route distance of the ego's front
    t_goal_s: float | None  # when the plan reaches the goal (None: it does not)
    collision_free_until_s: float  # the plan's last collision-free step
    ends: str  # "goal", "timeout" (collision-free but never at the goal) or "collision"
    blockers: tuple[str, ...] = ()  # infeasible: vehicles without which a plan exists
    obstacles: Obstacles | None = field(default=None, repr=False)
    expanded: int = 0  # states generated
    search_ms: float = 0.0

    def state_at(self, t_s: float) -> int | None:
        """The plan's step at scenario time ``t_s``, or None past its end."""
        k = int(round((t_s - float(self.t[0])) / (float(self.t[1] - self.t[0])
                                                    if len(self.t) > 1 else 1.0)))
        return k if 0 <= k < len(self.t) else None


def _ego_cells(route: Movement, n_cells: int, h: float, length: float, width: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per cell: the rectangle that contains the ego's footprint at every centre position in
    the cell, as (centre (G, 2), heading (G,), length (G,), width (G,), bounding radius (G,))."""
    mid = (np.arange(n_cells) + 0.5) * h
    c, hd = route.path.vehicle_pose(mid, length)
    _, hd_a = route.path.vehicle_pose(mid - 0.5 * h, length)
    _, hd_b = route.path.vehicle_pose(mid + 0.5 * h, length)
    turn = np.maximum(np.abs(np.angle(np.exp(1j * (hd_a - hd)))),
                      np.abs(np.angle(np.exp(1j * (hd_b - hd)))))
    # a rotation by `turn` about the centre moves a corner by at most r·turn; the centre itself
    # moves by at most h/2 (along the path, up to the chord's small angle)
    r = 0.5 * np.hypot(length, width)
    pad = r * turn + 0.5 * h * turn + 1e-6
    lg = length + h + 2.0 * pad
    wd = width + 2.0 * pad
    return c, hd, lg, wd, 0.5 * np.hypot(lg, wd)


def obstacles(route: Movement, ego_length_m: float, ego_width_m: float,
              others: tuple[KnownOther, ...], t0_s: float, n_steps: int,
              settings: SearchSettings) -> Obstacles:
    """The blocked cells of every step t0 + k·dt, k = 0..n_steps (see :class:`Obstacles`)."""
    h = settings.cell_m
    n_cells = max(1, int(np.ceil(route.length / h)))
    e_centre, e_hd, e_len, e_wid, e_r = _ego_cells(route, n_cells, h, ego_length_m, ego_width_m)
    t = t0_s + settings.dt_s * np.arange(n_steps + 1)
    # a coarse index of the route: cells in 2 m blocks, each with its bounding disc
    blk = 8
    nb = -(-n_cells // blk)
    pad_idx = np.minimum(np.arange(nb * blk), n_cells - 1).reshape(nb, blk)
    b_centre = e_centre[pad_idx].mean(axis=1)
    b_r = (np.hypot(*(e_centre[pad_idx] - b_centre[:, None]).transpose(2, 0, 1)).max(axis=1)
           + e_r[pad_idx].max(axis=1))
    hv, hk, hc = [], [], []
    m = settings.margin_m
    for j, o in enumerate(others):
        d, present = o.front_d(t)
        ks = np.flatnonzero(present)
        if not len(ks):
            continue
        s_c = o.movement.s_of_sumo_distance(d[ks]) - 0.5 * o.length_m
        o_c, o_hd = o.movement.path.vehicle_pose(s_c, o.length_m)
        o_r = 0.5 * np.hypot(o.length_m + 2 * m, o.width_m + 2 * m)
        # (step, block) pairs whose discs meet, then (step, cell) pairs, then the exact test
        dist = np.hypot(o_c[:, None, 0] - b_centre[None, :, 0],
                        o_c[:, None, 1] - b_centre[None, :, 1])
        kk, bb = np.nonzero(dist < b_r[None, :] + o_r)
        if not len(kk):
            continue
        cells = pad_idx[bb].ravel()
        kk = np.repeat(kk, blk)
        sel = np.concatenate([[True], (cells[1:] != cells[:-1]) | (kk[1:] != kk[:-1])])
        cells, kk = cells[sel], kk[sel]
        near = np.hypot(*(o_c[kk] - e_centre[cells]).T) < e_r[cells] + o_r
        cells, kk = cells[near], kk[near]
        if not len(kk):
            continue
        hit = rect_pairs_overlap(e_centre[cells], e_hd[cells], e_len[cells], e_wid[cells],
                                 o_c[kk], o_hd[kk], o.length_m + 2 * m, o.width_m + 2 * m)
        hv.append(np.full(int(hit.sum()), j))
        hk.append(ks[kk[hit]])
        hc.append(cells[hit])

    def cat(xs: list[np.ndarray]) -> np.ndarray:
        return np.concatenate(xs).astype(np.int64) if xs else np.zeros(0, np.int64)

    return Obstacles(t0_s, settings.dt_s, h, n_cells, tuple(o.vehicle_id for o in others),
                     cat(hv), cat(hk), cat(hc), n_steps)


def _sweep(route: Movement, d0: float, v0: float, ego_length_m: float, goal_front_s_m: float,
           blocked: np.ndarray, settings: SearchSettings, n_steps: int, bins: float = 1.0
           ) -> tuple[list[tuple[np.ndarray, np.ndarray]], int, int, bool, int]:
    """The breadth-first sweep over time on one blocked grid.

    Returns:
        (layers, last, at, goal, expanded): per step the kept states' (parent, action) arrays
        (layer 0: the start), the last non-empty step, the index in that step's layer of the
        goal state or else of the farthest state, whether it is the goal, and how many states
        were generated.
    """
    acts = np.asarray(settings.actions, dtype=float)
    dt, vmax, h = settings.dt_s, settings.speed_max_mps, settings.cell_m
    half = 0.5 * ego_length_m
    n_cells = blocked.shape[1] - 1
    bd, bv = settings.bin_d_m * bins, settings.bin_v_mps * bins
    d = np.array([d0])
    v = np.array([v0])
    layers: list[tuple[np.ndarray, np.ndarray]] = [(np.zeros(1, np.int64), np.zeros(1, np.int64))]
    expanded = 0
    na = len(acts)
    for k in range(n_steps):
        v2 = v[:, None] + acts[None, :] * dt
        np.clip(v2, 0.0, vmax, out=v2)
        d2 = (v[:, None] + v2) * (0.5 * dt) + d[:, None]
        v2, d2 = v2.ravel(), d2.ravel()
        expanded += len(d2)
        front = route.s_of_sumo_distance(d2)
        cell = np.floor((front - half) / h).astype(np.int64)
        cell = np.where((cell < 0) | (cell >= n_cells), n_cells, cell)
        free = ~blocked[k + 1, cell]
        idx = np.flatnonzero(free)
        if not len(idx):
            return layers, k, int(np.argmax(d)), False, expanded
        goal = idx[front[idx] >= goal_front_s_m - _EPS]
        if len(goal):
            g = goal[np.argmax(d2[goal])]
            layers.append((np.array([g // na]), np.array([g % na])))
            return layers, k + 1, 0, True, expanded
        # one state per (distance, speed) bin: the farthest, then the fastest
        key = np.floor(d2[idx] / bd).astype(np.int64) * 100003 + np.floor(v2[idx] / bv).astype(
            np.int64)
        order = np.lexsort((-v2[idx], -d2[idx], key))
        ks = key[order]
        first = np.concatenate([[True], ks[1:] != ks[:-1]])
        keep = idx[order[first]]
        layers.append((keep // na, keep % na))
        d, v = d2[keep], v2[keep]
    return layers, n_steps, int(np.argmax(d)), False, expanded


def _backtrack(layers, last: int, at: int, acts: np.ndarray) -> np.ndarray:
    out = np.zeros(last)
    i = at
    for k in range(last, 0, -1):
        parent, act = layers[k]
        out[k - 1] = acts[act[i]]
        i = int(parent[i])
    return out


def replay(route: Movement, d0: float, v0: float, accels: np.ndarray, t0_s: float,
           settings: SearchSettings, ego_length_m: float
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(t, centre s, v, d) of an action sequence from (d0, v0) at t0: the controller's exact
    kinematics (see the module docstring)."""
    n = len(accels)
    d = np.empty(n + 1)
    v = np.empty(n + 1)
    d[0], v[0] = d0, v0
    dt = settings.dt_s
    for k in range(n):  # sequential by nature; n <= a few hundred
        v[k + 1] = min(max(v[k] + accels[k] * dt, 0.0), settings.speed_max_mps)
        d[k + 1] = d[k] + (v[k] + v[k + 1]) * (0.5 * dt)
    t = t0_s + dt * np.arange(n + 1)
    return t, route.s_of_sumo_distance(d) - 0.5 * ego_length_m, v, d


def search(route: Movement, ego_front_s_m: float, ego_speed_mps: float, t0_s: float,
           timeout_s: float, goal_front_s_m: float, ego_length_m: float, ego_width_m: float,
           others: tuple[KnownOther, ...], settings: SearchSettings,
           explain_blockers: bool = True) -> Plan:
    """The soonest collision-free plan from the ego's state at ``t0_s`` to the goal.

    Args:
        route: the ego's movement.
        ego_front_s_m: the ego front's arc length on the route now (m).
        ego_speed_mps: its speed now (m/s).
        t0_s: scenario time now (s); the plan's steps are t0 + k·dt up to ``timeout_s``.
        timeout_s: the episode's timeout (s); a goal reached at that very step still counts.
        goal_front_s_m: the goal, as the front's arc length (m).
        ego_length_m, ego_width_m: the ego's footprint (m).
        others: every other vehicle of the scenario, with its known future.
        settings: resolution and margin.
        explain_blockers: when no plan reaches the goal, find the vehicles without which one
            would (one more search per vehicle).
    """
    w0 = time.perf_counter()
    n_steps = max(0, int(round((timeout_s - t0_s) / settings.dt_s + 1e-9)))
    obst = obstacles(route, ego_length_m, ego_width_m, others, t0_s, n_steps, settings)
    d0 = float(route.sumo_distance(ego_front_s_m))
    v0 = min(max(float(ego_speed_mps), 0.0), settings.speed_max_mps)
    acts = np.asarray(settings.actions, dtype=float)

    start = [(np.zeros(1, np.int64), np.zeros(1, np.int64))]

    def run(blocked: np.ndarray, bins: float):
        c0 = int(np.floor((ego_front_s_m - 0.5 * ego_length_m) / settings.cell_m))
        if 0 <= c0 < obst.n_cells and blocked[0, c0]:
            return start, -1, 0, False, 0
        if ego_front_s_m >= goal_front_s_m - _EPS:
            return start, 0, 0, True, 0
        return _sweep(route, d0, v0, ego_length_m, goal_front_s_m, blocked, settings, n_steps,
                      bins)

    def solve(blocked: np.ndarray, levels: tuple[float, ...]):
        """Sweeps from coarse to fine bins until one reaches the goal; the last, finest one
        also finds the plan that stays collision-free longest when none does."""
        expanded = 0
        for factor in levels:
            res = run(blocked, factor)
            expanded += res[4]
            if res[3]:
                break
        return (*res[:4], expanded)

    grid = obst.grid()
    layers, last, at, goal, expanded = solve(grid, _BINS)
    blockers: tuple[str, ...] = ()
    if last < 0:  # the start itself overlaps an other
        accels = np.zeros(0)
        ends = "collision"
    else:
        accels = _backtrack(layers, last, at, acts)
        ends = "goal" if goal else ("timeout" if last == n_steps else "collision")
    if not goal and explain_blockers:
        found = []
        for j, o in enumerate(others):
            res = solve(obst.grid(frozenset({j})), _BINS_EXPLAIN)
            expanded += res[4]
            if res[3]:
                found.append(o.vehicle_id)
        if not found:  # no single vehicle: all of those that block any cell on the way
            found = [obst.vehicle_ids[j] for j in sorted(set(obst.hit_vehicle.tolist()))]
        blockers = tuple(found)
    t, s, v, d = replay(route, d0, v0, accels, t0_s, settings, ego_length_m)
    t_goal = float(t[-1]) if goal else None
    free_until = float(t[-1]) if last >= 0 else t0_s - settings.dt_s
    return Plan(feasible=goal, accels=accels, t=t, s=s, v=v, d=d, t_goal_s=t_goal,
                collision_free_until_s=free_until, ends=ends, blockers=blockers, obstacles=obst,
                expanded=expanded, search_ms=(time.perf_counter() - w0) * 1e3)


# --- the search from the config and the true state (the oracle, the feasibility verdict) ---


def search_settings(config: Config) -> SearchSettings:
    """The search's resolution from the config (SPEC defaults: 18 actions over [-6, 2.5])."""
    oc, ec = config.oracle, config.ego
    actions = tuple(float(a) for a in np.linspace(ec.accel_min_mps2, ec.accel_max_mps2,
                                                  oc.n_actions))
    return SearchSettings(actions=actions, dt_s=config.sim.step_s, speed_max_mps=ec.speed_max_mps,
                          margin_m=oc.margin_m, cell_m=oc.cell_m, bin_d_m=oc.bin_d_m,
                          bin_v_mps=oc.bin_v_mps)


def known_others(truth: tuple[TrueVehicle, ...], rm: RoadMap) -> tuple[KnownOther, ...]:
    """The others' futures in the search's terms (SUMO distances along their movements)."""
    out = []
    for o in truth:
        mv = rm.movements[o.movement_id]
        out.append(KnownOther(o.vehicle_id, mv, o.speed_mps, o.depart_s,
                              float(mv.sumo_distance(o.depart_front_s_m)), o.length_m,
                              o.width_m))
    return tuple(out)


def plan_from(config: Config, rm: RoadMap, route: Movement, truth: tuple[TrueVehicle, ...],
              front_s_m: float, speed_mps: float, t_s: float, goal_front_s_m: float,
              ego_length_m: float, ego_width_m: float, explain_blockers: bool = True) -> Plan:
    """The soonest collision-free plan from an ego state at scenario time ``t_s``."""
    return search(route, front_s_m, speed_mps, t_s, config.sim.timeout_s, goal_front_s_m,
                  ego_length_m, ego_width_m, known_others(truth, rm), search_settings(config),
                  explain_blockers=explain_blockers)
