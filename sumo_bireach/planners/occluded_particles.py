"""The ``occluded-particles`` baseline (SPEC §7, the paper's Baseline 2): a reimplementation, from
the paper's description, of Yu et al. 2019 ("Occlusion-aware risk assessment for autonomous driving
in urban environments"); not the authors' code.

Phantom agents fill every occluded stretch of every movement that conflicts with the ego's route,
``phantoms_per_m`` per metre, with speeds U[v_min, v_max], and move forward at constant speed. An
ego particle's w_s is the fraction of phantoms whose footprint never overlaps the ego's at the same
time over [0, T] (and 0 when an observed vehicle, held at its measured speed, does); then the
same w_d, combined weight, resampling and DBSCAN selection as ``bireach``. Its cost grows with the
occluded length by design; the overlap test is vectorised and only meets phantoms of zones the
particle is in.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ..geometry.footprint import rect_pairs_overlap
from ..network import Movement, RoadMap
from .base import Command, Observation, Planner
from .conflicts import GRID_M, ConflictZone, zones_for_route
from .desired import desired_for
from .lane_visibility import PathVisibility, path_visibility
from .naive import candidate_zones
from .particles import (
    combined_weight,
    desired_weight,
    frs_const_accel,
    resample,
    sample_actions,
    select_action,
)

# Largest spacing (s) of the times at which a particle's trajectory is checked against others.
_CHECK_DT_S = 0.1
# Sideways growth (m) of the footprints in the tables: a quarter-metre step along a curved path
# turns a footprint slightly.
_CURVE_PAD_M = 0.1


@dataclass(frozen=True, eq=False)
class OverlapTable:
    """For ego centre positions on a grid along its route: the interval of the other's centre
    positions on its path (one conflict zone's movement) where the two footprints overlap.

    Computed with rectangle tests of the model footprints (centre on the path, heading of the
    path), the other's inflated by ``margin_m`` on every side, on grids of GRID_M along both
    paths; both footprints are grown by half a cell at either end so that no overlap between
    grid points is lost. Entry k covers ego centres in [s_k, s_k+1] with s_k = ego_s0 + k·GRID_M:
    the hull of both ends' intervals, widened by one cell, so that a lookup by floor index is
    never optimistic. No overlap: lo = +inf, hi = -inf.
    """

    zone: ConflictZone
    ego_s0: float
    lo: np.ndarray  # (n,) m
    hi: np.ndarray  # (n,) m

    def lookup(self, s_e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) for ego centre positions ``s_e`` (any shape); (+inf, -inf) off the table."""
        k = np.floor((np.asarray(s_e, dtype=float) - self.ego_s0) / GRID_M).astype(np.int64)
        inside = (k >= 0) & (k < len(self.lo))
        kc = np.clip(k, 0, len(self.lo) - 1)
        return np.where(inside, self.lo[kc], np.inf), np.where(inside, self.hi[kc], -np.inf)

    @functools.cached_property
    def ego_extent(self) -> tuple[float, float]:
        """First and last ego centre position (m) of any overlap; (inf, -inf) if there is none."""
        k = np.flatnonzero(self.lo <= self.hi)
        if not len(k):
            return np.inf, -np.inf
        return self.ego_s0 + GRID_M * float(k[0]), self.ego_s0 + GRID_M * float(k[-1] + 1)


def overlap_tables(rm: RoadMap, route: Movement, ego_length_m: float, ego_width_m: float,
                   other_length_m: float, other_width_m: float, margin_m: float,
                   sumo_pose: bool = True) -> tuple[OverlapTable, ...]:
    """One table per conflict zone of ``route`` (cached per network, route, sizes and margin).

    Both footprints are placed as SUMO places them (:meth:`Path.vehicle_pose`: front on the
    path, heading along the chord from the back). ``sumo_pose=False`` places them at the path
    point with the segment's heading instead, as the baselines did before; on a tight turn the
    two differ by up to about a metre at a corner and 12° (measured on the committed networks),
    more than the usual margin. It is kept only for the test that shows this.
    """
    return _tables(rm, route.movement_id, round(ego_length_m, 6), round(ego_width_m, 6),
                   round(other_length_m, 6), round(other_width_m, 6), round(margin_m, 6),
                   bool(sumo_pose))


def _poses(mv: Movement, s: np.ndarray, length: float, sumo_pose: bool
           ) -> tuple[np.ndarray, np.ndarray]:
    if sumo_pose:
        return mv.path.vehicle_pose(s, length)
    return mv.path.xy(s), mv.path.heading(s)


@functools.lru_cache(maxsize=256)
def _tables(rm: RoadMap, route_id: str, le: float, we: float, lo: float, wo: float, m: float,
            sumo_pose: bool = True) -> tuple[OverlapTable, ...]:
    route = rm.movements[route_id]
    lo_m, wo_m = lo + 2.0 * m, wo + 2.0 * m
    reach = 0.5 * (np.hypot(le + GRID_M, we + _CURVE_PAD_M)
                   + np.hypot(lo_m + GRID_M, wo_m + _CURVE_PAD_M))
    out = []
    for z in zones_for_route(rm, route, le, we, lo, wo):
        # the zones come from corridors; the footprints reach up to ``reach`` beyond them
        e0 = GRID_M * np.floor(max(z.ego_s_in - reach, 0.0) / GRID_M)
        s_e = np.arange(e0, min(z.ego_s_out + reach, route.length) + 1.5 * GRID_M, GRID_M)
        s_o = np.arange(max(z.other_s_in - reach, 0.0),
                        min(z.other_s_out + reach, z.other.length) + GRID_M, GRID_M)
        (e_xy, e_hd), (o_xy, o_hd) = (_poses(route, s_e, le, sumo_pose),
                                      _poses(z.other, s_o, lo, sumo_pose))
        d2 = (np.sum(e_xy * e_xy, axis=1)[:, None] + np.sum(o_xy * o_xy, axis=1)[None, :]
              - 2.0 * e_xy @ o_xy.T)
        i, j = np.nonzero(d2 < reach * reach)
        lo_k = np.full(len(s_e), np.inf)
        hi_k = np.full(len(s_e), -np.inf)
        if len(i):
            # both footprints grown by half a grid cell at either end (and a little sideways for
            # curved paths): any overlap between grid points shows at the nearest grid points
            hit = rect_pairs_overlap(e_xy[i], e_hd[i], le + GRID_M, we + _CURVE_PAD_M,
                                     o_xy[j], o_hd[j], lo_m + GRID_M, wo_m + _CURVE_PAD_M)
            np.minimum.at(lo_k, i[hit], s_o[j[hit]])
            np.maximum.at(hi_k, i[hit], s_o[j[hit]])
        lo_u = np.minimum(lo_k[:-1], lo_k[1:]) - GRID_M
        hi_u = np.maximum(hi_k[:-1], hi_k[1:]) + GRID_M
        for arr in (lo_u, hi_u):
            arr.flags.writeable = False
        out.append(OverlapTable(z, float(s_e[0]), lo_u, hi_u))
    return tuple(out)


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
    once per table and plan."""

    table: OverlapTable
    inside: np.ndarray  # (n,) indices of those particles
    lo: np.ndarray  # (n, M) m
    hi: np.ndarray  # (n, M) m
    tau: np.ndarray  # (n, M) s
    n_particles: int


def near_table(table: OverlapTable, s_e: np.ndarray, tau: np.ndarray) -> NearTable:
    """Look up, for the particles that reach the table's ego extent, their overlap intervals.

    Args:
        table: the zone's overlap table.
        s_e: ego centre positions (N, M) of each particle at its sample times, nondecreasing
            along each row (speeds are never negative).
        tau: the sample times (N, M), s.
    """
    e_lo, e_hi = table.ego_extent
    # a lookup is finite only for ego centres in [e_lo, e_hi); other particles never overlap
    cand = np.flatnonzero((s_e[:, -1] >= e_lo) & (s_e[:, 0] < e_hi))
    lo, hi = table.lookup(s_e[cand])
    reach = np.any(lo <= hi, axis=1)
    return NearTable(table, cand[reach], lo[reach], hi[reach], tau[cand[reach]], len(s_e))


def count_overlaps(near: NearTable, s_o: np.ndarray, v_o: np.ndarray, chunk: int = 1 << 21
                   ) -> np.ndarray:
    """Per ego particle, how many constant-speed others on the table's path ever overlap it.

    Args:
        near: the particles near the table (``near_table``).
        s_o, v_o: the others' centres at time 0 (K,) m and speeds (K,) m/s.
        chunk: bound on the (particles x times x others) block evaluated at once.

    Returns:
        (N,) int: for each particle, the number of others overlapping it at one of its times.
    """
    counts = np.zeros(near.n_particles, dtype=np.int64)
    inside, lo, hi, tau = near.inside, near.lo, near.hi, near.tau
    if not len(inside) or not len(s_o):
        return counts
    # only others that can be within the overlap range at some sampled time
    finite = lo <= hi
    t_max = float(tau.max())
    keep = (s_o <= hi[finite].max()) & (s_o + v_o * t_max >= lo[finite].min())
    s_o, v_o = s_o[keep], v_o[keep]
    if not len(s_o):
        return counts
    step = max(1, chunk // (len(s_o) * tau.shape[1]))
    for k0 in range(0, len(inside), step):
        sl = slice(k0, k0 + step)
        pos = s_o + v_o * tau[sl, :, None]  # (n, M, K)
        hit = (pos >= lo[sl, :, None]) & (pos <= hi[sl, :, None])
        counts[inside[sl]] = np.count_nonzero(hit.any(axis=1), axis=1)
    return counts


class OccludedParticlesPlanner(Planner):
    """Yu et al. 2019 baseline; see the module docstring."""

    name = "occluded-particles"

    def __init__(self, config, roadmap, route, rng) -> None:
        super().__init__(config, roadmap, route, rng)
        self._prev_actions: np.ndarray | None = None

    def _plan(self, obs: Observation) -> Command:
        cfg = self.config
        ocfg, bcfg = cfg.occluded_particles, cfg.bireach
        ego, route = obs.ego, obs.route
        rng = self.rng
        a_min, a_max, v_max = cfg.ego.accel_min_mps2, cfg.ego.accel_max_mps2, cfg.ego.speed_max_mps
        n = ocfg.particles
        u_d = desired_for(obs, cfg.desired, cfg.ego.accel_min_mps2)
        tables = overlap_tables(obs.roadmap, route, ego.length_m, ego.width_m,
                                cfg.traffic.length_m, cfg.traffic.width_m, ocfg.margin_m)

        # ego particles: initial state in a box around the measurement, action, time (SPEC §6.1)
        s0 = ego.s_m + rng.uniform(-bcfg.init_pos_m, bcfg.init_pos_m, n)
        v0 = np.clip(ego.speed_mps + rng.uniform(-bcfg.init_speed_mps, bcfg.init_speed_mps, n),
                     0.0, v_max)
        a = sample_actions(rng, self._prev_actions, n, bcfg.transition_std_mps2,
                           bcfg.uniform_fraction, a_min, a_max)
        t = rng.uniform(0.0, ocfg.horizon_s, n)
        s_e, _ = frs_const_accel(s0, v0, a, t, v_max)  # the FRS points x_e(T)
        m = int(np.ceil(ocfg.horizon_s / _CHECK_DT_S)) + 1

        # phantoms over every occluded stretch of every conflicting movement
        hits = np.zeros(n, dtype=np.int64)
        n_phantoms = 0
        ph_xy = []
        near: dict[int, NearTable] = {}  # per table, looked up only when something is on it

        traj: tuple[np.ndarray, np.ndarray] | None = None  # built on first use

        def near_of(i: int) -> NearTable:
            nonlocal traj
            if traj is None:
                # the trajectories up to T, sampled at most _CHECK_DT_S apart: "never
                # overlaps" is tested at every sample (the last one is x_e(T))
                tau = t[:, None] * np.linspace(0.0, 1.0, m)[None, :]
                s_traj, _ = frs_const_accel(s0[:, None], v0[:, None], a[:, None], tau, v_max)
                traj = (s_traj, tau)
            if i not in near:
                near[i] = near_table(tables[i], *traj)
            return near[i]

        for i, tab in enumerate(tables):
            mv = tab.zone.other
            pv = path_visibility(obs.visibility, mv, ocfg.lane_sample_m)
            s_o, v_o = sample_phantoms(rng, pv, ocfg.phantoms_per_m, ocfg.speed_min_mps,
                                       ocfg.speed_max_mps)
            n_phantoms += len(s_o)
            ph_xy.append(mv.path.xy(s_o).reshape(-1, 2))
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
        w = combined_weight(w_s, w_d, bcfg.epsilon)
        keep = resample(rng, w, n)
        actions = a[keep]
        self._prev_actions = actions
        risk = float(1.0 - w_s.min())
        accel, _ = select_action(actions, bcfg.dbscan_eps_mps2, bcfg.dbscan_min_fraction,
                                 bcfg.clusterer, risk > 0.0, u_d, a_min)
        explain = {
            "u_d": u_d,
            "frs_xy": route.path.xy(s_e),
            "w_s": w_s,
            "phantoms_xy": np.concatenate(ph_xy) if ph_xy else np.zeros((0, 2)),
            "n_phantoms": n_phantoms,
            "risk": risk,
        }
        return Command(accel, risk=risk, explain=explain)
