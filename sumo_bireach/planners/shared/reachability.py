"""Bidirectional reachability (SPEC §6; Yu, Vasudevan, Johnson-Roberson): the particle filter
that weighs each ego action by the visible fraction of every hypothetical other's backward
trajectory, shared by ``bireach`` (whose command it is) and ``bireach-plus`` (whose nominal
command and risk regions it gives).

Each step: N particles (ego start state, constant acceleration, the other's constant speed, a
time T); the ego's state at T in closed form (FRS_e); for every conflict zone the ego's centre
is in at T, the hypothetical other at the matching point at T, traced back at constant speed to
t = 0 (BRS_o); w_s = the visible time fraction of that backward trajectory (eq. 10), multiplied
over the zones; w_d (eq. 11), the combined weight (eq. 12), resampling and DBSCAN selection.

Observed vehicles: a hypothesis whose initial point lies on an observed vehicle (its footprint
inflated by ``observed_inflate_m``) IS that vehicle, so its w_s on that lane is 0 (SPEC §6.4: BRS_o
"tells us directly where the potentially dangerous agents are, no matter whether they are
occluded or not"). With ``observed = "cut-out"`` (the earlier reading) they need no special case:
their footprints and shadows are outside the observable region, so a hypothesis that starts at
or behind one is merely not ruled out. The per-step geometry is the visible cells along each
conflicting movement (the cells of
:func:`~sumo_bireach.planners.shared.lane_visibility.path_visibility`) and their prefix sums, so a
hypothesis costs O(1) whatever the number or the area of the occluded regions.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any

import numba
import numpy as np

from ...caches import cache
from ...config import BireachConfig, Clusterer, Config, ObservedRule, Risk
from ...geometry.visibility import Visibility, point_visible
from ...network import Movement, RoadMap
from ..base import Command, Observation
from .conflicts import GRID_M, ConflictZone, zones_for_route
from .desired import desired_for
from .particles import (
    combined_weight,
    desired_weight,
    frs_position,
    resample,
    resample_select,
    resampled_labels,
    sample_actions,
    select_action,
)

# Visible fractions this close to 1 are 1: prefix-sum rounding must not look like risk.
_FULL_TOL = 1e-9


class ReachGeometry:
    """Per-route precomputation for the BRS and w_s of every particle, vectorised over zones.

    * Zone membership and matching points on the conflict zones' 0.25 m grid of ego centre
      positions: a position between two grid points is in a zone when either neighbour is (a
      conservative reading of the sampled overlap test); the matching point is interpolated
      linearly between grid points, i.e. ``np.interp`` on the zone's ``ego_s``/``match_s``.
    * Visibility cells along each zone's movement exactly as
      :func:`~sumo_bireach.planners.shared.lane_visibility.path_visibility` lays them out (cell
      k covers [k·ds, (k+1)·ds) and is visible when its midpoint is; off the path is not
      visible), but
      only over the window a hypothesis can reach (from ``reach_m`` upstream of the first
      matching point to the last one), all zones concatenated, each window followed by one
      invisible sentinel cell. Positions along a zone's movement are handled as "cell
      coordinates" x = s/ds − first cell of the window + offset of the window. Per step, the
      visibility test of every cell's midpoint and one running count give the prefix sums; a
      hypothesis's two ends lie in the same window, so the prefix offsets of the other windows
      cancel.
    """

    def __init__(self, zones: tuple[ConflictZone, ...], route_length_m: float, ds_m: float,
                 reach_m: float) -> None:
        self.zones = zones
        self.ds = ds = float(ds_m)
        nz = len(zones)
        lo = np.zeros(nz, dtype=np.int64)  # first cell of each window on its movement
        n_win = np.zeros(nz, dtype=np.int64)
        mids = []
        for j, z in enumerate(zones):
            mv = z.other
            n_path = max(1, int(np.ceil(mv.length / ds)))
            first = int(np.floor(max(0.0, float(np.min(z.match_s)) - reach_m - 1.0) / ds))
            last = int(np.ceil(min(mv.length, float(np.max(z.match_s)) + 1.0) / ds))
            first = min(first, n_path - 1)
            last = min(max(last, first + 1), n_path)
            cells = np.arange(first, last)
            xy = mv.path.xy(np.minimum((cells + 0.5) * ds, mv.length))
            mids.append(np.vstack([xy, [[1e12, 1e12]]]))  # the sentinel, never visible
            lo[j], n_win[j] = first, last - first
        self.lo, self.n_win = lo, n_win
        self.base = np.concatenate([[0], np.cumsum(n_win + 1)[:-1]]).astype(np.int64)
        self.cell_xy = np.vstack(mids) if mids else np.zeros((0, 2))
        self.not_sentinel = np.ones(len(self.cell_xy), dtype=bool)
        self.not_sentinel[self.base + n_win] = False
        # lowest valid cell coordinate of each zone: its window's start (off the map below)
        self.floor_x = self.base.astype(float)

        self.n_grid = g = int(np.floor(route_length_m / GRID_M + 1e-9)) + 2
        member = np.zeros((g + 1, nz), dtype=bool)
        match_x = np.zeros((g + 1, nz))
        grid_s = np.arange(g + 1) * GRID_M
        for j, z in enumerate(zones):
            k = np.rint(np.asarray(z.ego_s) / GRID_M).astype(np.int64)
            member[np.clip(k, 0, g - 1), j] = True
            match_x[:, j] = np.interp(grid_s, z.ego_s, z.match_s) / ds - lo[j] + self.base[j]
        # a position in cell k is in a zone when grid point k or k + 1 is (see above); the
        # zones of cell k are zone_list[zone_start[k]:zone_start[k + 1]], ascending
        member2 = member[:-1] | member[1:]
        self.zone_start = np.concatenate([[0], np.cumsum(member2.sum(axis=1))]).astype(np.int64)
        self.zone_list = member2.nonzero()[1].astype(np.int64)
        self.match_x = match_x.ravel()
        dmatch = np.zeros_like(match_x)
        dmatch[:-1] = np.diff(match_x, axis=0)
        self.dmatch_x = dmatch.ravel()
        for arr in vars(self).values():  # shared between planners (see geometry_for)
            if isinstance(arr, np.ndarray):
                arr.flags.writeable = False

    def to_arc_length(self, jj: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Cell coordinates of zone jj back to arc lengths on its movement (m)."""
        return (x - self.base[jj] + self.lo[jj]) * self.ds

    def states_pairs(self, r: np.ndarray, a: np.ndarray, s_m: float, speed_mps: float,
                     bc: BireachConfig, v_max: float,
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """SPEC §6.1-3 for one step's uniform draws ``r`` (4, n) and actions ``a``, in one
        compiled pass. The rows of ``r`` become, in place, the initial arc length (m, a box
        of ±``init_pos_m`` around ``s_m``), speed (±``init_speed_mps`` around ``speed_mps``),
        the hypothetical other's speed v_o and the time T; the ego's arc length at T (FRS_e,
        :func:`~sumo_bireach.planners.shared.particles.frs_const_accel`); v_o·T in cells;
        and the (particle, zone) pairs of the arc lengths at T that lie in a zone.

        Returns:
            (s_T (n,), reach_x (n,), and per pair: the particle (ascending), the zone and the
            matching point in cell coordinates).
        """
        return _states_pairs(r, a, float(s_m), float(speed_mps), bc.init_pos_m,
                             bc.init_speed_mps, bc.horizon_s, bc.other_speed_min_mps,
                             bc.other_speed_max_mps, 1.0 / self.ds, v_max, 1.0 / GRID_M,
                             self.n_grid, self.zone_start, self.zone_list, self.match_x,
                             self.dmatch_x, len(self.zones))

    def zone_weights(self, vis: Visibility, boxes: np.ndarray | None, n: int, pi: np.ndarray,
                     jj: np.ndarray, x_match: np.ndarray, reach_x: np.ndarray,
                     initial_only: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """w_s of n particles from their (particle, zone) pairs (:meth:`states_pairs`), in
        one compiled pass: the visible cells at this step (a cell is visible when its midpoint
        is, sentinels never) and their exclusive prefix counts; the cells on an observed
        vehicle (midpoint within a footprint of ``boxes``, one row (x, y, cos, sin, half
        length, half width) per vehicle, already inflated; None: no such vehicle); each
        hypothesis starts ``reach_x`` cells upstream of its matching point, its visible
        fraction (of [x0, x_match]; the indicator at x0 where that stretch is empty, or
        everywhere with ``initial_only``), 0 where it starts on an observed vehicle's cell
        (below the window, off the map, never), and a particle's w_s is the product over its
        pairs, in order (1 without any).

        Returns:
            (w_s (n,), the initial points x0 and the visible fractions f per pair, min w_s).
        """
        has_on = boxes is not None
        return _weigh_zones(self.cell_xy, self.not_sentinel, *vis.point_test, self.floor_x,
                            boxes if has_on else _NO_BOXES, has_on, n, pi, jj, x_match,
                            reach_x, initial_only)


def observed_boxes(observed, inflate_m: float) -> np.ndarray:
    """Per observed vehicle: (x, y, cos, sin, half length, half width) of its footprint
    inflated by ``inflate_m`` on every side (m, rad)."""
    return np.array([(veh.x_m, veh.y_m, np.cos(veh.heading_rad), np.sin(veh.heading_rad),
                      0.5 * veh.length_m + inflate_m, 0.5 * veh.width_m + inflate_m)
                     for veh in observed], dtype=float).reshape(-1, 6)


_NO_BOXES = np.zeros((0, 6))
_NO_BOXES.flags.writeable = False


@numba.njit(cache=True)
def _states_pairs(r, a, s_c, v_c, init_pos, init_speed, horizon, vo_min, vo_max, inv_ds, v_max,
                  inv_grid, n_grid, zone_start, zone_list, match_x, dmatch_x, nz):
    """ReachGeometry.states_pairs' loop. Per particle: the initial-state box and
    :func:`frs_position` (the operations, in their order, of the numpy code they replaced);
    then grid cell k = trunc(s_T / GRID_M) clipped to the grid (and the pairs counted); in a
    second pass, per zone of the cell, the matching point dmatch·(x - k) + match (cell
    coordinates), x = s_T / GRID_M."""
    n = r.shape[1]
    s_T = np.empty(n)
    reach_x = np.empty(n)
    cell = np.empty(n, np.int64)
    pos2, pos0 = 2.0 * init_pos, s_c - init_pos
    spd2, spd0 = 2.0 * init_speed, v_c - init_speed
    vo_span = vo_max - vo_min
    n_pair = 0
    for i in range(n):
        s0 = r[0, i] * pos2 + pos0
        v0 = r[1, i] * spd2 + spd0
        v_o = r[2, i] * vo_span + vo_min
        T = r[3, i] * horizon
        r[0, i], r[1, i], r[2, i], r[3, i] = s0, v0, v_o, T
        reach_x[i] = (v_o * T) * inv_ds
        s = frs_position(s0, v0, a[i], T, v_max)
        s_T[i] = s
        k = min(max(np.int64(s * inv_grid), 0), n_grid - 1)
        cell[i] = k
        n_pair += zone_start[k + 1] - zone_start[k]
    pi = np.empty(n_pair, np.intp)
    jj = np.empty(n_pair, np.intp)
    xm = np.empty(n_pair)
    p = 0
    for i in range(n):
        k = cell[i]
        q0, q1 = zone_start[k], zone_start[k + 1]
        if q0 == q1:
            continue
        frac = s_T[i] * inv_grid - k
        for q in range(q0, q1):
            j = zone_list[q]
            flat = k * nz + j
            pi[p] = i
            jj[p] = j
            xm[p] = dmatch_x[flat] * frac + match_x[flat]
            p += 1
    return s_T, reach_x, pi, jj, xm


@numba.njit(cache=True)
def _visible_fraction(visible, cum, floor_x, jj, xa, xb, initial_only):
    """The visible fraction of each pair's stretch [xa, xb]: the prefix counts at both ends (the
    partial cells by their fractions), over the length; the indicator at xa if empty."""
    out = np.empty(xa.shape[0])
    for p in range(xa.shape[0]):
        a = xa[p]
        a_cl = max(a, floor_x[jj[p]])
        ka = np.int64(a_cl)
        at_a = 1.0 if (visible[ka] and a >= a_cl) else 0.0
        if initial_only:
            out[p] = at_a
            continue
        b = xb[p]
        kb = np.int64(b)
        fb = (b - kb) * (1.0 if visible[kb] else 0.0) + cum[kb]
        fb -= (a_cl - ka) * (1.0 if visible[ka] else 0.0) + cum[ka]
        length = b - a
        if length <= 1e-9:
            length = 1.0
            fb = at_a
        fb /= length
        fb = min(fb, 1.0)
        out[p] = 1.0 if fb > 1.0 - _FULL_TOL else fb
    return out


@numba.njit(cache=True)
def _weigh_zones(cell_xy, not_sentinel, sx, sy, width, n_bins, radius, r_max, floor_x, boxes,
                 has_on, n, pi, jj, x_match, reach_x, initial_only):
    """ReachGeometry.zone_weights' loop: the visible cells (:func:`point_visible` of each
    midpoint, sentinels never) and their exclusive prefix counts (as ``np.cumsum`` of the
    flags, minus the flags); the cells on a box (midpoint within the half length and half
    width of a box centred at columns 0, 1 with heading cosine and sine in columns 2, 3);
    x0 = x_match - reach_x of the pair's particle, the visible fraction
    (:func:`_visible_fraction`), the observed rule (the cell of the clipped initial point, if
    the point is not below its window), the product per particle (as
    ``np.multiply.reduceat``) and the least w_s (NaN if any is, as ``np.min``)."""
    n_cell = cell_xy.shape[0]
    visible = np.empty(n_cell, np.bool_)
    cum = np.empty(n_cell)
    count = 0.0
    for c in range(n_cell):
        v = not_sentinel[c] and point_visible(cell_xy[c, 0], cell_xy[c, 1], sx, sy, width,
                                              n_bins, radius, r_max)
        visible[c] = v
        cum[c] = count
        if v:
            count += 1.0
    n_pair = jj.shape[0]
    x0 = np.empty(n_pair)
    for p in range(n_pair):
        x0[p] = x_match[p] - reach_x[pi[p]]
    f = _visible_fraction(visible, cum, floor_x, jj, x0, x_match, initial_only)
    if has_on:
        for p in range(n_pair):
            a = x0[p]
            a_cl = max(a, floor_x[jj[p]])
            c = np.int64(a_cl)
            if a >= a_cl and not_sentinel[c]:
                rx0 = cell_xy[c, 0]
                ry0 = cell_xy[c, 1]
                for b in range(boxes.shape[0]):
                    x, y, cs, sn, half_l, half_w = boxes[b]
                    rx = rx0 - x
                    ry = ry0 - y
                    if abs(rx * cs + ry * sn) <= half_l and abs(ry * cs - rx * sn) <= half_w:
                        f[p] = 0.0
                        break
    w_s = np.ones(n)
    prev = -1
    for p in range(n_pair):
        i = pi[p]
        if i != prev:
            w_s[i] = f[p]
            prev = i
        else:
            w_s[i] *= f[p]
    w_min = np.inf
    for i in range(n):
        w = w_s[i]
        if w != w:
            w_min = w
            break
        w_min = min(w_min, w)
    return w_s, x0, f, w_min


def warm_up() -> None:
    """Load (or compile) the compiled loops with the argument types the filter passes."""
    table, cells, flags = np.zeros(2), np.zeros((2, 2)), np.zeros(2, dtype=bool)
    starts = np.zeros(3, dtype=np.int64)
    for arr in (table, cells, flags, starts):
        arr.flags.writeable = False  # as ReachGeometry's arrays
    _, reach_x, pi, jj, xm = _states_pairs(np.zeros((4, 1)), np.zeros(1), 0.0, 0.0, 0.0, 0.0,
                                           1.0, 0.0, 1.0, 1.0, 1.0, 1.0 / GRID_M, 2, starts,
                                           starts[:0], table, table, 1)
    for has_on in (False, True):  # (table: read-only, as a Visibility's radii)
        _weigh_zones(cells, flags, 0.0, 0.0, 1.0, 2, table, 1.0, table,
                     np.zeros((1, 6)) if has_on else _NO_BOXES, has_on, 1, pi, jj, xm, reach_x,
                     False)


@cache(maxsize=256)
def geometry_for(zones: tuple[ConflictZone, ...], route_length_m: float, ds_m: float,
                 reach_m: float) -> ReachGeometry:
    """One :class:`ReachGeometry` per route, sizes and settings, shared by every planner of a
    worker (``zones`` come cached from :func:`zones_for_route`, so they hash by identity)."""
    return ReachGeometry(zones, route_length_m, ds_m, reach_m)


class BireachExplain(Mapping):
    """Why bireach chose its command at one step; arrays are computed on first access.

    Per particle (N,): ``frs_xy`` (N, 2) the ego centre at T (map coordinates, m), ``frs_s`` its
    arc length on the route (m), ``frs_T`` T (s), ``v_o`` the hypothetical other's speed (m/s),
    ``actions`` the sampled accelerations (m/s²), ``w_s``, ``w_d`` and ``weights`` (eqs. 10-12).
    After resampling: ``resampled`` (N,) the resampled actions (ascending) and ``labels`` their
    DBSCAN labels (-1 noise). Per BRS hypothesis, one per (particle, conflict zone it reaches):
    ``brs_xy`` (K, 2) the initial point x_o(0) (map coordinates, m; off the map below the start
    of the path it is extrapolated), ``brs_s`` (K,) its arc length on the other movement (m),
    ``brs_ws`` (K,) its w_s on that lane, ``brs_movement`` (K,) an index into ``movements``
    (the ids of all the route's conflict zones), ``brs_particle`` (K,) its particle. Scalars:
    ``risk`` = 1 − min w_s, ``u_d`` (m/s²).
    """

    _KEYS = ("frs_xy", "frs_s", "frs_T", "v_o", "actions", "w_s", "w_d", "weights", "resampled",
             "labels", "brs_xy", "brs_s", "brs_ws", "brs_movement", "brs_particle", "movements",
             "risk", "u_d")

    def __init__(self, route: Movement, geometry: ReachGeometry,
                 brs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
                 values: dict[str, Any], settings: BireachConfig) -> None:
        self._route, self._geo, self._settings = route, geometry, settings
        self._values = values
        values["brs_movement"], values["brs_particle"], self._brs_x, values["brs_ws"] = brs

    def _compute(self, key: str) -> Any:
        v = self._values
        if key == "frs_xy":
            return self._route.path.xy(v["frs_s"])
        if key == "movements":
            return tuple(z.other.movement_id for z in self._geo.zones)
        if key == "labels":
            bc = self._settings
            return resampled_labels(v["resampled"], bc.dbscan_eps_mps2, bc.dbscan_min_fraction)
        if key == "brs_s":
            return self._geo.to_arc_length(v["brs_movement"], self._brs_x)
        if key == "brs_xy":
            jj, s0 = v["brs_movement"], self["brs_s"]
            xy = np.zeros((len(jj), 2))
            for j in np.unique(jj):
                sel = jj == j
                xy[sel] = self._geo.zones[j].other.path.xy(s0[sel])
            return xy
        raise KeyError(key)

    def __getitem__(self, key: str) -> Any:
        if key not in self._values:
            if key not in self._KEYS:
                raise KeyError(key)
            self._values[key] = self._compute(key)
        return self._values[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._KEYS)

    def __len__(self) -> int:
        return len(self._KEYS)


class BidirectionalReachability:
    """SPEC §6 for one episode: the per-route geometry (built here, once) and the resampled
    actions carried from step to step (the transition P(θ⁺|θ⁻)).

    Args:
        config: the resolved config; the particle filter's numbers come from ``settings``.
        settings: the section with the particle filter's numbers (``config.bireach`` for the
            paper's planner and for bireach-plus's nominal command).
        roadmap, route: the static map and the ego's movement.
        rng: the episode's generator (particles, resampling).
    """

    def __init__(self, config: Config, settings: BireachConfig, roadmap: RoadMap,
                 route: Movement, rng: np.random.Generator) -> None:
        self.config, self.settings, self.rng = config, settings, rng
        self.prev_actions: np.ndarray | None = None
        tr, ec = config.traffic, config.ego
        zones = zones_for_route(roadmap, route, ec.length_m, ec.width_m, tr.length_m,
                                tr.width_m)
        self.geometry = geometry_for(zones, route.length, settings.lane_sample_m,
                                     settings.other_speed_max_mps * settings.horizon_s)

    def step(self, obs: Observation) -> Command:
        """One iteration of SPEC §6 at this observation: the command, its risk (1 − min w_s)
        and the explanation (:class:`BireachExplain`)."""
        cfg = self.config
        bc, ec = self.settings, cfg.ego
        ego = obs.ego
        rng = self.rng
        n = bc.particles
        a_min, a_max = ec.accel_min_mps2, ec.accel_max_mps2
        u_d = desired_for(obs, cfg.desired, cfg.ego.accel_min_mps2)

        # 1. sample: initial state box, other's speed, T, actions from the transition
        geo = self.geometry
        r = rng.random((4, n))
        a = sample_actions(rng, self.prev_actions, n, bc.transition_std_mps2,
                           bc.uniform_fraction, a_min, a_max)

        # 2-3. FRS_e (r becomes s0, v0, v_o and T in place) and the conflict zones the
        # particle's ego centre is in at T
        s_T, reach_x, pi, jj, x_match = geo.states_pairs(r, a, ego.s_m, ego.speed_mps, bc,
                                                          ec.speed_max_mps)
        T, v_o = r[3], r[2]

        # 3-4. BRS_o in every such zone; w_s (eq. 10) is the product over those zones of the
        # visible time fraction of the backward trajectory
        if len(pi):
            boxes = (observed_boxes(obs.observed, bc.observed_inflate_m)
                     if obs.observed and bc.observed is ObservedRule.ARE_VEHICLES else None)
            w_s, x0, f, w_min = geo.zone_weights(obs.visibility, boxes, n, pi, jj, x_match,
                                                 reach_x, bc.risk is Risk.INITIAL_STATE)
            brs = (jj, pi, x0, f)
            risk = 1.0 - w_min
        else:
            w_s = np.ones(n)
            e = np.zeros(0, dtype=np.int64)
            brs = (e, e, np.zeros(0), np.zeros(0))
            risk = 0.0

        # 5-7. weights (eqs. 11, 12), resampling (sorted, so that DBSCAN sorts nothing: the
        # resampled set is exchangeable) and selection
        w_d = desired_weight(a, u_d, bc.sigma_u_mps2)
        if bc.clusterer is Clusterer.FAST:
            w, resampled, accel = resample_select(
                a, w_s, w_d, bc.epsilon, risk, rng.random(), bc.dbscan_eps_mps2,
                bc.dbscan_min_fraction, u_d, a_min)
            labels = None  # computed if the explanation is read
        else:  # scikit-learn's DBSCAN: the numpy path, step by step
            w = combined_weight(w_s, w_d, bc.epsilon)
            resampled = np.sort(a[resample(rng, w, n)])
            accel, labels = select_action(resampled, bc.dbscan_eps_mps2,
                                          bc.dbscan_min_fraction, bc.clusterer, risk > 0.0,
                                          u_d, a_min)
        self.prev_actions = resampled

        values = {"frs_s": s_T, "frs_T": T, "v_o": v_o, "actions": a, "w_s": w_s, "w_d": w_d,
                  "weights": w, "resampled": resampled, "risk": risk, "u_d": u_d}
        if labels is not None:
            values["labels"] = labels
        explain = BireachExplain(obs.route, geo, brs, values, bc)
        return Command(accel, risk=risk, explain=explain)
