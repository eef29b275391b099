"""The ``occluded-particles`` baseline (SPEC §7, the paper's Baseline 2): a reimplementation, from
the paper's description, of Yu et al. 2019 ("Occlusion-aware risk assessment for autonomous driving
in urban environments"); not the authors' code.

Phantom agents fill every occluded stretch of every movement that conflicts with the ego's route,
``phantoms_per_m`` per metre, with speeds U[v_min, v_max], and move forward at constant speed. An
ego particle's w_s is the fraction of phantoms whose footprint never overlaps the ego's at the same
time over [0, T] (and 0 when an observed vehicle, held at its measured speed, does); then the
same w_d, combined weight, resampling and DBSCAN selection as ``bireach``. Its cost grows with the
occluded length by design; the overlap test is a compiled loop (numba) that only meets the
phantoms of zones the particle reaches, and of those only the run that can overlap it (a
particle with none there is passed over before its trajectory is computed).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..caches import cache
from .base import Command, Observation, Planner
from .shared.conflicts import GRID_M, candidate_zones
from .shared.desired import desired_for
from .shared.explain import LazyExplain
from .shared.lane_visibility import PathVisibility, paths_visible
from .shared.overlap import OverlapTable, overlap_tables
from .shared.particles import (
    desired_weight,
    frs_position,
    frs_position_at,
    np_maximum,
    np_minimum,
    sample_actions,
    select_command,
    weigh_and_resample,
)

# Largest spacing (s) of the times at which a particle's trajectory is checked against others.
_CHECK_DT_S = 0.1


def sample_phantoms(rng: np.random.Generator, pv: PathVisibility, per_m: float, v_min: float,
                    v_max: float) -> tuple[np.ndarray, np.ndarray]:
    """Phantoms on the non-visible stretches of one path: per contiguous stretch of length L,
    round(L·per_m) centre positions uniform in it, each with a speed U[v_min, v_max].

    Returns:
        (s, v): centre arc lengths (K,) m and speeds (K,) m/s.
    """
    return phantoms_on(rng, pv.visible, pv.ds, pv.movement.length, per_m, v_min, v_max)


def phantoms_on(rng: np.random.Generator, visible: np.ndarray, ds: float, length_m: float,
                per_m: float, v_min: float, v_max: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`sample_phantoms` for a path of ``length_m`` whose cells of ``ds`` are
    ``visible`` (n,) bool: the stretches laid out in one compiled pass, then ``rng``'s two
    draws (uniform positions, then speeds), then the positions placed in a second pass."""
    start, length, count, n = _hidden_stretches(visible, float(ds), float(length_m),
                                                float(per_m))
    if not len(start):
        return np.zeros(0), np.zeros(0)
    r = rng.random(n)
    v = rng.random(n)  # as rng.uniform(v_min, v_max, n) draws them; _place maps them
    return _place(start, length, count, r, v, float(v_min), float(v_max) - float(v_min)), v


@numba.njit(cache=True)
def _hidden_stretches(visible, ds, path_len, per_m):
    """Each maximal run of non-visible cells k0 .. k1 - 1: its start k0·ds, its length
    max(min(k1·ds, path_len) − k0·ds, 0) and its phantom count floor(length·per_m + 0.5);
    and the counts' total."""
    n = visible.shape[0]
    start = np.empty(n)
    length = np.empty(n)
    count = np.empty(n, np.int64)
    k = 0
    c = 0
    total = 0
    while c < n:
        if visible[c]:
            c += 1
            continue
        c0 = c
        while c < n and not visible[c]:
            c += 1
        a = c0 * ds
        stretch = np_maximum(np_minimum(c * ds, path_len) - a, 0.0)
        start[k], length[k] = a, stretch
        count[k] = np.int64(math.floor(stretch * per_m + 0.5))
        total += count[k]
        k += 1
    return start[:k], length[:k], count[:k], total


@numba.njit(cache=True)
def _place(start, length, count, r, v, v_min, v_span):
    """Phantom j of stretch k at start_k + r_j·length_k, stretch by stretch (np.repeat's
    order); the uniform draws ``v`` become, in place, the speeds v_min + v_span·v
    (``Generator.uniform``'s arithmetic on the same draws)."""
    s = np.empty(r.shape[0])
    j = 0
    for k in range(start.shape[0]):
        for _ in range(count[k]):
            s[j] = start[k] + r[j] * length[k]
            j += 1
    for j in range(v.shape[0]):
        v[j] = v_min + v_span * v[j]
    return s


def _initial_states(s_m: float, speed_mps: float, r_s: np.ndarray, r_v: np.ndarray,
                    r_t: np.ndarray, a: np.ndarray, pos_m: float, speed_box_mps: float,
                    horizon_s: float, v_max: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The ego particles' initial arc lengths s_m + U[-pos_m, pos_m], speeds speed_mps +
    U[-speed_box_mps, speed_box_mps] clipped to [0, v_max] and times U[0, horizon_s] from
    uniform draws in [0, 1) (``Generator.uniform``'s low + (high - low)·u), and the FRS
    points :func:`frs_position_at`, in one compiled pass.

    Returns:
        (s0, v0, T, x_e(T)), each (N,).
    """
    return _states(float(s_m), float(speed_mps), r_s, r_v, r_t, a, float(pos_m),
                   float(speed_box_mps), float(horizon_s), float(v_max))


@numba.njit(cache=True)
def _states(s_m, speed, r_s, r_v, r_t, a, pos, box, horizon, v_max):
    """_initial_states' loop: the numpy code's operations in its order (np.clip as
    minimum(maximum(v, 0), v_max))."""
    n = r_s.shape[0]
    s0, v0, t, s_e = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    pos_lo, pos_span = -pos, pos - -pos
    box_lo, box_span = -box, box - -box
    t_span = horizon - 0.0
    for i in range(n):
        s0[i] = s_m + (pos_lo + pos_span * r_s[i])
        v0[i] = np_minimum(np_maximum(speed + (box_lo + box_span * r_v[i]), 0.0), v_max)
        t[i] = 0.0 + t_span * r_t[i]
        s_e[i] = frs_position(s0[i], v0[i], a[i], t[i], v_max)
    return s0, v0, t, s_e


@cache(maxsize=8)
def _unit_times(m: int) -> np.ndarray:
    """``np.linspace(0, 1, m)``, made once per m (np.linspace costs more than the loop it
    feeds); shared, so read-only."""
    lin = np.linspace(0.0, 1.0, m)
    lin.setflags(write=False)
    return lin


# Slack (m) of the band prefilter in count_overlaps: far above the rounding of pos = s + v·tau.
_BAND_SLACK_M = 1e-6
# Slack (m) of a trajectory's range: its samples lie between its ends up to their rounding
# (speeds are never negative), far below this.
_RANGE_SLACK_M = 1e-6


def count_overlaps(table: OverlapTable, s0: np.ndarray, v0: np.ndarray, a: np.ndarray,
                   t: np.ndarray, m: int, v_max: float, s_o: np.ndarray, v_o: np.ndarray
                   ) -> np.ndarray:
    """Per ego particle, how many constant-speed others on the table's path ever overlap it.

    A particle's trajectory up to its time T is sampled at m times evenly from 0 to T (the
    first is x_e(0) = s0, the last x_e(T)): position r is :func:`frs_position_at` at time
    linspace(0, 1, m)[r]·T. An other overlaps it when at one of those times its centre (s + v
    t) is in the table's interval at the particle's position.

    Args:
        table: the zone's overlap table.
        s0, v0, a, t: the particles' initial arc lengths (m), speeds (m/s, in [0, v_max]),
            accelerations (m/s²) and times T (s, >= 0), each (N,).
        m: samples per trajectory (>= 2).
        v_max: the ego model's speed limit (m/s).
        s_o, v_o: the others' centres at time 0 (K,) m and speeds (K,) m/s.

    Returns:
        (N,) int: for each particle, the number of others overlapping it at one of its times.
    """
    counts = np.zeros(len(s0), dtype=np.int64)
    add_overlaps(counts, table, s0, v0, a, t, m, v_max, s_o, v_o)
    return counts


def add_overlaps(counts: np.ndarray, table: OverlapTable, s0: np.ndarray, v0: np.ndarray,
                 a: np.ndarray, t: np.ndarray, m: int, v_max: float, s_o: np.ndarray,
                 v_o: np.ndarray, s_e: np.ndarray | None = None) -> None:
    """:func:`count_overlaps`' counts added to ``counts`` (N,) int64, in place; ``s_e``:
    the particles' x_e(T) when the caller has them (computed otherwise)."""
    if not len(s_o) or not len(s0):
        return
    s0, v0, a, t = (np.ascontiguousarray(x, dtype=float) for x in (s0, v0, a, t))
    if s_e is None:
        s_e = frs_position_at(s0, v0, a, t, v_max)
    e_lo, e_hi = table.ego_extent
    lo_p, hi_p, _ = table.padded
    _count(s0, v0, a, t, np.ascontiguousarray(s_e, dtype=float), _unit_times(int(m)),
           float(v_max), e_lo, e_hi, table.ego_s0, lo_p, hi_p, *table.padded_ranges,
           np.asarray(s_o, dtype=float), np.asarray(v_o, dtype=float), _BAND_SLACK_M,
           _RANGE_SLACK_M, counts)


@numba.njit(inline="always")
def _cell(x, ego_s0, last_cell):
    """OverlapTable.padded_cells of one position (GRID_M, a power of two, is a constant here:
    the division compiles to the multiplication by its reciprocal, which gives the same
    numbers); monotone in x."""
    k = np.int64(math.floor((x - ego_s0) / GRID_M))
    return min(max(k, -1), last_cell) + 1


@numba.njit(cache=True)
def _count(s0, v0, a, t, s_e, lin, v_max, e_lo, e_hi, ego_s0, lo_p, hi_p, lo_t, hi_t, log2,
           s_o, v_o, slack, range_slack, counts):
    """count_overlaps' loop, adding to ``counts``, the others sorted by s_o (a count does not
    depend on the order of others with equal s_o).

    Other k overlaps particle i at sample r when lo_r <= s_k + v_k tau_r <= hi_r, so only
    if s_k lies in [lo_r - v_max tau_r, hi_r - v_min tau_r] for some r (v_min, v_max: the
    others' extremes), which holds, for every r, in [least lo - max(v_max, 0) T, greatest
    hi - min(v_min, 0) T] (widened by a slack against rounding), the extremes taken over the
    table's cells from that of x_e(0) to that of x_e(T) (each widened by the range slack):
    the cells of all its samples, since the positions never decrease. That is a run of the
    sorted others, found by binary search; the test itself is then made, as written, on that
    run only, the trajectory computed only then (a cell without an overlap has lo = +inf and
    hi = -inf, which no finite position meets). A particle whose trajectory does not run into
    [e_lo, e_hi), or whose cells have no overlap, is passed over at once."""
    order = np.argsort(s_o)
    s_o = s_o[order]
    v_o = v_o[order]
    v_up, v_down = max(v_o.max(), 0.0), min(v_o.min(), 0.0)
    m = lin.shape[0]
    last_cell = len(lo_p) - 2  # the table's n; the padded cells run 0..n + 1
    lo = np.empty(m)
    hi = np.empty(m)
    tau = np.empty(m)
    for i in range(s0.shape[0]):
        if not (s_e[i] >= e_lo and s0[i] < e_hi):
            continue
        ka = _cell(s0[i] - range_slack, ego_s0, last_cell)
        kb = max(_cell(s_e[i] + range_slack, ego_s0, last_cell), ka)
        j = log2[kb - ka + 1]
        kc = kb - (1 << j) + 1
        lo_min = min(lo_t[j, ka], lo_t[j, kc])
        if not lo_min < np.inf:
            continue
        hi_max = max(hi_t[j, ka], hi_t[j, kc])
        T = t[i]
        k0 = np.searchsorted(s_o, lo_min - v_up * T - slack, "left")
        k1 = np.searchsorted(s_o, hi_max - v_down * T + slack, "right")
        if k1 <= k0:
            continue
        for r in range(m):
            tau_r = lin[r] * T
            k = _cell(frs_position(s0[i], v0[i], a[i], tau_r, v_max), ego_s0, last_cell)
            lo[r] = lo_p[k]
            hi[r] = hi_p[k]
            tau[r] = tau_r
        hits = 0
        for k in range(k0, k1):
            for r in range(m):
                pos = s_o[k] + v_o[k] * tau[r]
                if pos >= lo[r] and pos <= hi[r]:
                    hits += 1
                    break
        counts[i] += hits


def warm_up() -> None:
    """Load (or, the first time on a machine, compile) the compiled loops with the argument
    types the planner passes, so that a worker pays for it before it is timed."""
    lo_p = np.array([np.inf, 1.0, np.inf])
    hi_p = -lo_p
    for arr in (lo_p, hi_p):
        arr.setflags(write=False)  # as OverlapTable.padded
    x = np.zeros(2)
    lo_t, hi_t, log2 = (np.zeros((2, 3)), np.zeros((2, 3)), np.zeros(4, dtype=np.int64))
    for arr in (lo_t, hi_t, log2):
        arr.setflags(write=False)  # as OverlapTable.padded_ranges
    _count(x, x, x, x, x, _unit_times(2), 10.0, 0.0, 1.0, 0.0, lo_p, hi_p, lo_t, hi_t, log2,
           np.zeros(1), np.ones(1), _BAND_SLACK_M, _RANGE_SLACK_M, np.zeros(2, dtype=np.int64))
    x = np.zeros(3)
    start, length, count, total = _hidden_stretches(np.zeros(2, dtype=bool), 0.5, 1.0, 1.0)
    _place(start, length, count, np.zeros(total), np.zeros(total), 4.0, 8.0)
    _initial_states(0.0, 1.0, x, x, x, x, 0.5, 0.5, 1.5, 10.0)


def _phantoms_xy(phantoms: list[tuple[object, np.ndarray]]) -> np.ndarray:
    """Map coordinates (K, 2) of the phantoms of every table, m."""
    xy = [mv.path.xy(s_o).reshape(-1, 2) for mv, s_o in phantoms]
    return np.concatenate(xy) if xy else np.zeros((0, 2))


class OccludedParticlesPlanner(Planner):
    """Yu et al. 2019 baseline; see the module docstring."""

    name = "occluded-particles"

    def __init__(self, config, roadmap, route, rng) -> None:
        super().__init__(config, roadmap, route, rng)
        self._prev_actions: np.ndarray | None = None
        ec, tr = config.ego, config.traffic
        self._tables = overlap_tables(roadmap, route, ec.length_m, ec.width_m, tr.length_m,
                                      tr.width_m, config.occluded_particles.margin_m)
        self._others = tuple(tab.zone.other for tab in self._tables)

    def _plan(self, obs: Observation) -> Command:
        cfg = self.config
        ocfg, bcfg = cfg.occluded_particles, cfg.bireach
        ego, route = obs.ego, obs.route
        rng = self.rng
        a_min, a_max, v_max = cfg.ego.accel_min_mps2, cfg.ego.accel_max_mps2, cfg.ego.speed_max_mps
        n = ocfg.particles
        u_d = desired_for(obs, cfg.desired, cfg.ego.accel_min_mps2)
        tables = self._tables

        # ego particles: initial state in a box around the measurement, action, time (SPEC
        # §6.1), and the FRS points x_e(T)
        r_s, r_v = rng.random(n), rng.random(n)
        a = sample_actions(rng, self._prev_actions, n, bcfg.transition_std_mps2,
                           bcfg.uniform_fraction, a_min, a_max)
        s0, v0, t, s_e = _initial_states(ego.s_m, ego.speed_mps, r_s, r_v, rng.random(n), a,
                                         bcfg.init_pos_m, bcfg.init_speed_mps, ocfg.horizon_s,
                                         v_max)
        m = int(np.ceil(ocfg.horizon_s / _CHECK_DT_S)) + 1

        # phantoms over every occluded stretch of every conflicting movement
        hits = np.zeros(n, dtype=np.int64)
        n_phantoms = 0
        phantoms = []  # (movement, centres) per table, for the explanation

        def add(i: int, s_o: np.ndarray, v_o: np.ndarray, counts: np.ndarray) -> None:
            # the trajectories up to T, sampled at most _CHECK_DT_S apart: "never overlaps"
            # is tested at every sample (the first one is x_e(0) = s0, the last one x_e(T))
            add_overlaps(counts, tables[i], s0, v0, a, t, m, v_max, s_o, v_o, s_e)

        ds = ocfg.lane_sample_m
        seen, first = paths_visible(obs.visibility, self._others, ds)
        for i, tab in enumerate(tables):
            mv = tab.zone.other
            s_o, v_o = phantoms_on(rng, seen[first[i]:first[i + 1]], ds, mv.length,
                                   ocfg.phantoms_per_m, ocfg.speed_min_mps, ocfg.speed_max_mps)
            n_phantoms += len(s_o)
            phantoms.append((mv, s_o))
            if len(s_o):
                add(i, s_o, v_o, hits)
        w_s = 1.0 - hits / n_phantoms if n_phantoms else np.ones(n)

        # observed vehicles: their measured speed, held; overlapping one rules the particle out
        for veh in obs.observed:
            for z, s_c in candidate_zones(tuple(tb.zone for tb in tables), veh.lane_id,
                                          veh.lane_pos_m, veh.length_m):
                i = next(k for k, tb in enumerate(tables) if tb.zone is z)
                hit = np.zeros(n, dtype=np.int64)
                add(i, np.array([s_c]), np.array([veh.speed_mps]), hit)
                w_s = np.where(hit > 0, 0.0, w_s)

        w_d = desired_weight(a, u_d, bcfg.sigma_u_mps2)
        risk = float(1.0 - w_s.min())
        _, actions = weigh_and_resample(rng, a, w_s, w_d, bcfg.epsilon, risk, n)
        self._prev_actions = actions
        accel = select_command(actions, bcfg.dbscan_eps_mps2, bcfg.dbscan_min_fraction,
                               bcfg.clusterer, risk > 0.0, u_d, a_min)
        explain = LazyExplain(
            {"u_d": u_d, "w_s": w_s, "n_phantoms": n_phantoms, "risk": risk},
            {"frs_xy": lambda: route.path.xy(s_e),
             "phantoms_xy": lambda: _phantoms_xy(phantoms)},
            order=("u_d", "frs_xy", "w_s", "phantoms_xy", "n_phantoms", "risk"))
        return Command(accel, risk=risk, explain=explain)
