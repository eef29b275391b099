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
from dataclasses import dataclass, replace

import numba
import numpy as np

from ..config import Clusterer
from .base import Command, Observation, Planner
from .shared.conflicts import GRID_M, candidate_zones
from .shared.desired import desired_for
from .shared.explain import LazyExplain
from .shared.lane_visibility import PathVisibility, path_visibility
from .shared.overlap import OverlapTable, overlap_tables
from .shared.particles import (
    desired_weight,
    frs_position_at,
    sample_actions,
    select_action,
    select_unsorted,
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
    hidden = ~pv.visible
    if not hidden.any():
        return np.zeros(0), np.zeros(0)
    padded = np.concatenate([[False], hidden, [False]])
    change = np.flatnonzero(padded[1:] != padded[:-1])
    start, stop = change[::2] * pv.ds, np.minimum(change[1::2] * pv.ds, pv.movement.length)
    length = np.maximum(stop - start, 0.0)
    count = np.floor(length * per_m + 0.5).astype(np.int64)
    n = int(count.sum())
    s = np.repeat(start, count) + rng.random(n) * np.repeat(length, count)
    v = rng.uniform(v_min, v_max, n)
    return s, v


@dataclass(frozen=True)
class NearTable:
    """The ego particles whose trajectories come within one table's ego extent, with their
    overlap intervals: the part of ``count_overlaps`` that does not depend on the others, done
    once per table and plan. Time-major: one row per sample time, one column per particle."""

    table: OverlapTable
    inside: np.ndarray  # (n,) indices of those particles
    lo: np.ndarray  # (M, n) m
    hi: np.ndarray  # (M, n) m
    tau: np.ndarray  # (M, n) s
    n_particles: int


def near_table(table: OverlapTable, s_e: np.ndarray, tau: np.ndarray) -> NearTable:
    """Look up, for the particles that reach the table's ego extent, their overlap intervals.

    Args:
        table: the zone's overlap table.
        s_e: ego centre positions (M, N) of each particle (a column) at its sample times (the
            rows), nondecreasing down each column (speeds are never negative).
        tau: the sample times (M, N), s, nonnegative.
    """
    e_lo, e_hi = table.ego_extent
    lo_p, hi_p, has = table.padded
    inside, lo, hi, tau_in = _near(np.ascontiguousarray(s_e, dtype=float),
                                   np.ascontiguousarray(tau, dtype=float), e_lo, e_hi,
                                   table.ego_s0, GRID_M, lo_p, hi_p, has)
    return NearTable(table, inside, lo, hi, tau_in, s_e.shape[1])


@numba.njit(cache=True)
def _near(s_e, tau, e_lo, e_hi, ego_s0, grid_m, lo_p, hi_p, has):
    """near_table's loop: the columns of s_e whose positions run into [e_lo, e_hi) and meet an
    overlap at one of their samples (a lookup is finite only for ego centres in [e_lo, e_hi)),
    with their padded lookups (OverlapTable.padded_cells) and times, time-major."""
    m, n = s_e.shape
    last_cell = len(lo_p) - 2  # the table's n; the padded cells run 0..n + 1
    cells = np.empty((m, n), np.int64)
    inside = np.empty(n, np.intp)
    n_in = 0
    for i in range(n):
        if not (s_e[m - 1, i] >= e_lo and s_e[0, i] < e_hi):
            continue
        meets = False
        for r in range(m):
            k = np.int64(math.floor((s_e[r, i] - ego_s0) / grid_m))
            k = min(max(k, -1), last_cell) + 1
            cells[r, n_in] = k
            meets |= has[k]
        if meets:
            inside[n_in] = i
            n_in += 1
    lo = np.empty((m, n_in))
    hi = np.empty((m, n_in))
    tau_in = np.empty((m, n_in))
    for r in range(m):
        for j in range(n_in):
            lo[r, j] = lo_p[cells[r, j]]
            hi[r, j] = hi_p[cells[r, j]]
            tau_in[r, j] = tau[r, inside[j]]
    return inside[:n_in].copy(), lo, hi, tau_in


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
    counts[near.inside] = _count(near.lo, near.hi, near.tau,
                                 np.asarray(s_o, dtype=float)[order],
                                 np.asarray(v_o, dtype=float)[order], _BAND_SLACK_M)
    return counts


@numba.njit(cache=True)
def _count(lo, hi, tau, s_o, v_o, slack):
    """count_overlaps' loop, the others sorted by s_o. Other k overlaps particle i at time m
    when lo[m, i] <= s_k + v_k tau[m, i] <= hi[m, i], so only if s_k lies in the particle's band
    [min_m(lo - v_max tau), max_m(hi - v_min tau)] (widened by a slack against rounding): a run
    of the sorted others. The test itself is then made, as written, on that run only."""
    m, n = lo.shape
    v_max, v_min = v_o.max(), v_o.min()
    out = np.zeros(n, np.int64)
    for i in range(n):
        first, last = np.inf, -np.inf
        for r in range(m):
            first = min(first, lo[r, i] - v_max * tau[r, i])
            last = max(last, hi[r, i] - v_min * tau[r, i])
        k0 = np.searchsorted(s_o, first - slack, "left")
        k1 = np.searchsorted(s_o, last + slack, "right")
        hits = 0
        for k in range(k0, k1):
            for r in range(m):
                pos = s_o[k] + v_o[k] * tau[r, i]
                if pos >= lo[r, i] and pos <= hi[r, i]:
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
    s_e = np.zeros((2, 1))
    _, lo, hi, tau = _near(s_e, s_e.copy(), 0.0, 1.0, 0.0, GRID_M, lo_p, hi_p, has)
    _count(lo, hi, tau, np.zeros(1), np.ones(1), _BAND_SLACK_M)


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
                e_lo = min(tb.ego_extent[0] for tb in tables)
                e_hi = max(tb.ego_extent[1] for tb in tables)
                rows = np.flatnonzero((s_e >= e_lo) & (s0 < e_hi))
                # time-major (M, rows), as near_table wants them
                tau = np.linspace(0.0, 1.0, m)[:, None] * t[None, rows]
                s_traj = frs_position_at(s0[None, rows], v0[None, rows], a[None, rows], tau,
                                         v_max)
                traj = (rows, s_traj, tau)
            if i not in near:
                rows, s_traj, tau = traj
                nt = near_table(tables[i], s_traj, tau)
                near[i] = replace(nt, inside=rows[nt.inside], n_particles=n)
            return near[i]

        for i, tab in enumerate(tables):
            mv = tab.zone.other
            pv = path_visibility(obs.visibility, mv, ocfg.lane_sample_m)
            s_o, v_o = sample_phantoms(rng, pv, ocfg.phantoms_per_m, ocfg.speed_min_mps,
                                       ocfg.speed_max_mps)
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
        _, counts = weigh_and_resample(rng, w_s, w_d, bcfg.epsilon, n)
        actions = a.repeat(counts)
        self._prev_actions = actions
        risk = float(1.0 - w_s.min())
        if bcfg.clusterer is Clusterer.FAST:
            accel, _ = select_unsorted(actions, bcfg.dbscan_eps_mps2, bcfg.dbscan_min_fraction,
                                       risk > 0.0, u_d, a_min)
        else:
            accel, _ = select_action(actions, bcfg.dbscan_eps_mps2, bcfg.dbscan_min_fraction,
                                     bcfg.clusterer, risk > 0.0, u_d, a_min)
        explain = LazyExplain(
            {"u_d": u_d, "w_s": w_s, "n_phantoms": n_phantoms, "risk": risk},
            {"frs_xy": lambda: route.path.xy(s_e),
             "phantoms_xy": lambda: _phantoms_xy(phantoms)},
            order=("u_d", "frs_xy", "w_s", "phantoms_xy", "n_phantoms", "risk"))
        return Command(accel, risk=risk, explain=explain)
