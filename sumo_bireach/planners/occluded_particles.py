"""The ``occluded-particles`` baseline (SPEC §7, the paper's Baseline 2): a reimplementation, from
the paper's description, of Yu et al. 2019 ("Occlusion-aware risk assessment for autonomous driving
in urban environments"); not the authors' code.

Phantom agents fill every occluded stretch of every movement that conflicts with the ego's route,
``phantoms_per_m`` per metre, with speeds U[v_min, v_max], and move forward at constant speed. An
ego particle's w_s is the fraction of phantoms whose footprint never overlaps the ego's at the same
time over [0, T] (and 0 when an observed vehicle, held at its measured speed, does); then the
same w_d, combined weight, resampling and DBSCAN selection as ``bireach``. Its cost grows with the
occluded length by design; the overlap test is a compiled loop (numba) that only meets the
phantoms of zones the particle reaches, and of those only the run that can overlap it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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
    start, length, count = _hidden_stretches(visible, float(ds), float(length_m), float(per_m))
    if not len(start):
        return np.zeros(0), np.zeros(0)
    n = int(count.sum())
    r = rng.random(n)
    v = rng.uniform(v_min, v_max, n)
    return _place(start, length, count, r), v


@numba.njit(cache=True)
def _hidden_stretches(visible, ds, path_len, per_m):
    """Each maximal run of non-visible cells k0 .. k1 - 1: its start k0·ds, its length
    max(min(k1·ds, path_len) − k0·ds, 0) and its phantom count floor(length·per_m + 0.5)."""
    n = visible.shape[0]
    start = np.empty(n)
    length = np.empty(n)
    count = np.empty(n, np.int64)
    k = 0
    c = 0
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
        k += 1
    return start[:k], length[:k], count[:k]


@numba.njit(cache=True)
def _place(start, length, count, r):
    """Phantom j of stretch k at start_k + r_j·length_k, stretch by stretch (np.repeat's
    order)."""
    s = np.empty(r.shape[0])
    j = 0
    for k in range(start.shape[0]):
        for _ in range(count[k]):
            s[j] = start[k] + r[j] * length[k]
            j += 1
    return s


def trajectories(s0: np.ndarray, v0: np.ndarray, a: np.ndarray, t: np.ndarray, s_e: np.ndarray,
                 m: int, extent: tuple[float, float], v_max: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The particles' trajectories up to their times ``t``, each sampled at m times evenly
    from 0 to t (the first is x_e(0) = s0, the last x_e(T)), of only the particles that may
    reach the ego extent [lo, hi) of some table (``s_e`` = x_e(T) >= lo and s0 < hi), in
    one compiled pass.

    Returns:
        (rows (R,), positions (R, m) m, times (R, m) s): one row per particle, as
        :func:`near_table` wants them; position [j, r] is :func:`frs_position_at` of particle
        rows[j] at time [j, r] = linspace(0, 1, m)[r] · t[rows[j]].
    """
    return _trajectories(s0, v0, a, t, s_e, _unit_times(int(m)), float(extent[0]),
                         float(extent[1]), float(v_max))


@cache(maxsize=8)
def _unit_times(m: int) -> np.ndarray:
    """``np.linspace(0, 1, m)``, made once per m (np.linspace costs more than the loop it
    feeds); shared, so read-only."""
    lin = np.linspace(0.0, 1.0, m)
    lin.setflags(write=False)
    return lin


@numba.njit(cache=True)
def _trajectories(s0, v0, a, t, s_e, lin, e_lo, e_hi, v_max):
    n = s0.shape[0]
    rows = np.empty(n, np.intp)
    n_r = 0
    for i in range(n):
        if s_e[i] >= e_lo and s0[i] < e_hi:
            rows[n_r] = i
            n_r += 1
    m = lin.shape[0]
    pos = np.empty((n_r, m))
    tau = np.empty((n_r, m))
    for j in range(n_r):
        i = rows[j]
        for r in range(m):
            tau[j, r] = lin[r] * t[i]
            pos[j, r] = frs_position(s0[i], v0[i], a[i], tau[j, r], v_max)
    return rows[:n_r].copy(), pos, tau


@dataclass(frozen=True)
class NearTable:
    """The ego particles whose trajectories come within one table's ego extent, with their
    overlap intervals: the part of ``count_overlaps`` that does not depend on the others, done
    once per table and plan. One row per particle, one column per sample time; outside its
    samples ``first`` .. ``last`` a particle's intervals are all empty (lo = +inf)."""

    table: OverlapTable
    inside: np.ndarray  # (n,) indices of those particles
    lo: np.ndarray  # (n, M) m
    hi: np.ndarray  # (n, M) m
    tau: np.ndarray  # (n, M) s
    n_particles: int
    first: np.ndarray  # (n,) each particle's first sample with an interval
    last: np.ndarray  # (n,) and its last one


def near_table(table: OverlapTable, s_e: np.ndarray, tau: np.ndarray,
               rows: np.ndarray | None = None, n_particles: int | None = None) -> NearTable:
    """Look up, for the particles that reach the table's ego extent, their overlap intervals.

    Args:
        table: the zone's overlap table.
        s_e: ego centre positions (N, M) of each particle (a row) at its sample times (the
            columns), nondecreasing along each row (speeds are never negative).
        tau: the sample times (N, M), s, nonnegative.
        rows, n_particles: when the rows are some of n_particles particles (those of
            :func:`trajectories`), which ones (N,); the table's indices are then theirs.
    """
    e_lo, e_hi = table.ego_extent
    lo_p, hi_p, has = table.padded
    inside, lo, hi, tau_in, first, last = _near(
        np.ascontiguousarray(s_e, dtype=float), np.ascontiguousarray(tau, dtype=float), e_lo,
        e_hi, table.ego_s0, lo_p, hi_p, has)
    if rows is not None:
        return NearTable(table, rows[inside], lo, hi, tau_in, int(n_particles), first, last)
    return NearTable(table, inside, lo, hi, tau_in, s_e.shape[0], first, last)


@numba.njit(cache=True)
def _near(s_e, tau, e_lo, e_hi, ego_s0, lo_p, hi_p, has):
    """near_table's loop: the rows of s_e whose positions run into [e_lo, e_hi) and meet an
    overlap at one of their samples (a lookup is finite only for ego centres in [e_lo, e_hi)),
    with their padded lookups (OverlapTable.padded_cells), times and first and last samples
    with an overlap."""
    n, m = s_e.shape
    last_cell = len(lo_p) - 2  # the table's n; the padded cells run 0..n + 1
    inside = np.empty(n, np.intp)
    first = np.empty(n, np.intp)
    last = np.empty(n, np.intp)
    cells = np.empty((n, m), np.int64)
    n_in = 0
    for i in range(n):
        if not (s_e[i, m - 1] >= e_lo and s_e[i, 0] < e_hi):
            continue
        r0, r1 = m, -1
        for r in range(m):
            # GRID_M, a power of two, is a constant here: the division compiles to the
            # multiplication by its reciprocal, which gives the same numbers
            k = np.int64(math.floor((s_e[i, r] - ego_s0) / GRID_M))
            k = min(max(k, -1), last_cell) + 1
            cells[n_in, r] = k
            if has[k]:
                r0 = min(r0, r)
                r1 = r
        if r1 >= 0:
            inside[n_in], first[n_in], last[n_in] = i, r0, r1
            n_in += 1
    lo = np.empty((n_in, m))
    hi = np.empty((n_in, m))
    tau_in = np.empty((n_in, m))
    for j in range(n_in):
        i = inside[j]
        for r in range(m):
            k = cells[j, r]
            lo[j, r] = lo_p[k]
            hi[j, r] = hi_p[k]
            tau_in[j, r] = tau[i, r]
    return inside[:n_in], lo, hi, tau_in, first[:n_in], last[:n_in]


# Slack (m) of the band prefilter in count_overlaps: far above the rounding of pos = s + v·tau.
_BAND_SLACK_M = 1e-6


def count_overlaps(near: NearTable, s_o: np.ndarray, v_o: np.ndarray) -> np.ndarray:
    """Per ego particle, how many constant-speed others on the table's path ever overlap it.

    Args:
        near: the particles near the table (``near_table``).
        s_o, v_o: the others' centres at time 0 (K,) m and speeds (K,) m/s.

    Returns:
        (N,) int: for each particle, the number of others overlapping it at one of its times.
    """
    counts = np.zeros(near.n_particles, dtype=np.int64)
    if not len(near.inside) or not len(s_o):
        return counts
    order = np.argsort(s_o)
    counts[near.inside] = _count(near.lo, near.hi, near.tau, near.first, near.last,
                                 np.asarray(s_o, dtype=float)[order],
                                 np.asarray(v_o, dtype=float)[order], _BAND_SLACK_M)
    return counts


@numba.njit(cache=True)
def _count(lo, hi, tau, first, last, s_o, v_o, slack):
    """count_overlaps' loop, the others sorted by s_o. Other k overlaps particle i at sample r
    when lo[i, r] <= s_k + v_k tau[i, r] <= hi[i, r], so only if s_k lies in the particle's
    band [min_r(lo - v_max tau), max_r(hi - v_min tau)] (widened by a slack against
    rounding): a run of the sorted others. The test itself is then made, as written, on that
    run only, and only at the samples first[i] .. last[i]: at the others lo is +inf and hi
    -inf, which no finite position meets (nor do they move the band)."""
    n = lo.shape[0]
    v_max, v_min = v_o.max(), v_o.min()
    out = np.zeros(n, np.int64)
    for i in range(n):
        r0, r1 = first[i], last[i] + 1
        band_lo, band_hi = np.inf, -np.inf
        for r in range(r0, r1):
            band_lo = min(band_lo, lo[i, r] - v_max * tau[i, r])
            band_hi = max(band_hi, hi[i, r] - v_min * tau[i, r])
        k0 = np.searchsorted(s_o, band_lo - slack, "left")
        k1 = np.searchsorted(s_o, band_hi + slack, "right")
        hits = 0
        for k in range(k0, k1):
            for r in range(r0, r1):
                pos = s_o[k] + v_o[k] * tau[i, r]
                if pos >= lo[i, r] and pos <= hi[i, r]:
                    hits += 1
                    break
        out[i] = hits
    return out


def warm_up() -> None:
    """Load (or, the first time on a machine, compile) the compiled loops with the argument
    types the planner passes, so that a worker pays for it before it is timed."""
    lo_p = np.array([np.inf, 1.0, np.inf])
    hi_p = -lo_p
    has = lo_p <= hi_p
    for arr in (lo_p, hi_p, has):
        arr.setflags(write=False)  # as OverlapTable.padded
    s_e = np.zeros((1, 2))
    _, lo, hi, tau, first, last = _near(s_e, s_e.copy(), 0.0, 1.0, 0.0, lo_p, hi_p, has)
    _count(lo, hi, tau, first, last, np.zeros(1), np.ones(1), _BAND_SLACK_M)
    x = np.zeros(3)
    _trajectories(x, x, x, x, x, _unit_times(2), 0.0, 1.0, 10.0)
    start, length, count = _hidden_stretches(np.zeros(2, dtype=bool), 0.5, 1.0, 1.0)
    _place(start, length, count, np.zeros(int(count.sum())))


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
        if self._tables:
            self._extent = (min(tb.ego_extent[0] for tb in self._tables),
                            max(tb.ego_extent[1] for tb in self._tables))

    def _plan(self, obs: Observation) -> Command:
        cfg = self.config
        ocfg, bcfg = cfg.occluded_particles, cfg.bireach
        ego, route = obs.ego, obs.route
        rng = self.rng
        a_min, a_max, v_max = cfg.ego.accel_min_mps2, cfg.ego.accel_max_mps2, cfg.ego.speed_max_mps
        n = ocfg.particles
        u_d = desired_for(obs, cfg.desired, cfg.ego.accel_min_mps2)
        tables = self._tables

        # ego particles: initial state in a box around the measurement, action, time (SPEC §6.1)
        s0 = ego.s_m + rng.uniform(-bcfg.init_pos_m, bcfg.init_pos_m, n)
        v0 = np.clip(ego.speed_mps + rng.uniform(-bcfg.init_speed_mps, bcfg.init_speed_mps, n),
                     0.0, v_max)
        a = sample_actions(rng, self._prev_actions, n, bcfg.transition_std_mps2,
                           bcfg.uniform_fraction, a_min, a_max)
        t = rng.uniform(0.0, ocfg.horizon_s, n)
        s_e = frs_position_at(s0, v0, a, t, v_max)  # the FRS points x_e(T)
        m = int(np.ceil(ocfg.horizon_s / _CHECK_DT_S)) + 1

        # phantoms over every occluded stretch of every conflicting movement
        hits = np.zeros(n, dtype=np.int64)
        n_phantoms = 0
        phantoms = []  # (movement, centres) per table, for the explanation
        near: dict[int, NearTable] = {}  # per table, looked up only when something is on it

        traj: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # built on first use

        def near_of(i: int) -> NearTable:
            nonlocal traj
            if traj is None:
                # the trajectories up to T, sampled at most _CHECK_DT_S apart: "never
                # overlaps" is tested at every sample (the first one is x_e(0) = s0, the last
                # one x_e(T)); only of the particles that may reach some table's ego extent
                # (near_table would pass over the others)
                traj = trajectories(s0, v0, a, t, s_e, m, self._extent, v_max)
            if i not in near:
                rows, s_traj, tau = traj
                near[i] = near_table(tables[i], s_traj, tau, rows, n)
            return near[i]

        ds = ocfg.lane_sample_m
        seen, first = paths_visible(obs.visibility, self._others, ds)
        for i, tab in enumerate(tables):
            mv = tab.zone.other
            s_o, v_o = phantoms_on(rng, seen[first[i]:first[i + 1]], ds, mv.length,
                                   ocfg.phantoms_per_m, ocfg.speed_min_mps, ocfg.speed_max_mps)
            n_phantoms += len(s_o)
            phantoms.append((mv, s_o))
            if len(s_o):
                hits += count_overlaps(near_of(i), s_o, v_o)
        w_s = 1.0 - hits / n_phantoms if n_phantoms else np.ones(n)

        # observed vehicles: their measured speed, held; overlapping one rules the particle out
        for veh in obs.observed:
            for z, s_c in candidate_zones(tuple(tb.zone for tb in tables), veh.lane_id,
                                          veh.lane_pos_m, veh.length_m):
                i = next(k for k, tb in enumerate(tables) if tb.zone is z)
                hit = count_overlaps(near_of(i), np.array([s_c]), np.array([veh.speed_mps]))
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
