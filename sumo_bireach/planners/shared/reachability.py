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
from ...config import BireachConfig, Config, ObservedRule, Risk
from ...geometry.visibility import Visibility
from ...network import Movement, RoadMap
from ..base import Command, Observation
from .conflicts import GRID_M, ConflictZone, zones_for_route
from .desired import desired_for
from .particles import (
    combined_weight,
    desired_weight,
    frs_const_accel,
    resample,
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
      coordinates" x = s/ds − first cell of the window + offset of the window. Per step, one
      ``Visibility.visible`` call and one cumulative sum give the prefix sums; a hypothesis's two
      ends lie in the same window, so the prefix offsets of the other windows cancel.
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
        # a position in cell k is in a zone when grid point k or k + 1 is (see above)
        self.member2 = member[:-1] | member[1:]
        self.any2 = self.member2.any(axis=1)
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

    def pairs(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The (particle, zone) pairs of ego centre positions ``s`` (m) that lie in a zone.

        Returns:
            (cand, cc, jj, x_match): the indices of the positions in some zone; per pair the
            index into ``cand`` (ascending) and the zone; and the matching point in cell
            coordinates.
        """
        return _pairs(np.asarray(s, dtype=float), 1.0 / GRID_M, self.n_grid, self.any2,
                      self.member2, self.match_x, self.dmatch_x)

    def cells(self, vis: Visibility) -> tuple[np.ndarray, np.ndarray]:
        """(visible per cell, exclusive prefix count of visible cells) at this step."""
        visible = vis.visible(self.cell_xy)
        visible &= self.not_sentinel
        cum = visible.cumsum(dtype=float)
        cum -= visible
        return visible, cum

    def observed_cells(self, observed, inflate_m: float) -> np.ndarray:
        """Per cell: whether its midpoint lies on an observed vehicle's footprint inflated by
        ``inflate_m`` on every side (sentinels never)."""
        on = np.zeros(len(self.cell_xy), dtype=bool)
        for veh in observed:
            rel = self.cell_xy - (veh.x_m, veh.y_m)
            c, s = np.cos(veh.heading_rad), np.sin(veh.heading_rad)
            along = np.abs(rel[:, 0] * c + rel[:, 1] * s)
            across = np.abs(rel[:, 1] * c - rel[:, 0] * s)
            on |= (along <= 0.5 * veh.length_m + inflate_m) & (
                across <= 0.5 * veh.width_m + inflate_m)
        on &= self.not_sentinel
        return on

    def initial_on(self, on_cells: np.ndarray, jj: np.ndarray, xa: np.ndarray) -> np.ndarray:
        """Per pair: whether the initial point xa (cell coordinates of zone jj) lies in a cell
        flagged in ``on_cells`` (below the window: off the map, never)."""
        xa_cl = np.maximum(xa, self.floor_x[jj])
        return on_cells[xa_cl.astype(np.int64)] & (xa >= xa_cl)

    def visible_fraction(self, cells: tuple[np.ndarray, np.ndarray], jj: np.ndarray,
                         xa: np.ndarray, xb: np.ndarray, initial_only: bool) -> np.ndarray:
        """Per pair: the visible fraction of [xa, xb] (cell coordinates on zone jj's movement,
        xa <= xb, xb inside the window); the indicator at xa where the stretch is empty, or
        everywhere with ``initial_only``."""
        visible, cum = cells
        return _visible_fraction(visible, cum, self.floor_x, jj, xa, xb, initial_only)


@numba.njit(cache=True)
def _pairs(s, inv_grid, n_grid, any2, member2, match_x, dmatch_x):
    """ReachGeometry.pairs' loop: grid cell k = trunc(s / GRID_M) clipped to the grid; per zone
    of the cell, the matching point dmatch·(x - k) + match (cell coordinates)."""
    n, nz = s.shape[0], member2.shape[1]
    cand = np.empty(n, np.intp)
    cc = np.empty(n * nz, np.intp)
    jj = np.empty(n * nz, np.intp)
    xm = np.empty(n * nz)
    n_cand = n_pair = 0
    for i in range(n):
        x = s[i] * inv_grid
        k = min(max(np.int64(x), 0), n_grid - 1)
        if not any2[k]:
            continue
        frac = x - k
        for j in range(nz):
            if member2[k, j]:
                flat = k * nz + j
                cc[n_pair] = n_cand
                jj[n_pair] = j
                xm[n_pair] = dmatch_x[flat] * frac + match_x[flat]
                n_pair += 1
        cand[n_cand] = i
        n_cand += 1
    return cand[:n_cand].copy(), cc[:n_pair].copy(), jj[:n_pair].copy(), xm[:n_pair].copy()


@numba.njit(cache=True)
def _visible_fraction(visible, cum, floor_x, jj, xa, xb, initial_only):
    """ReachGeometry.visible_fraction's loop: per pair, the prefix counts at both ends (the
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


def warm_up() -> None:
    """Load (or compile) the compiled loops with the argument types the filter passes."""
    frozen = np.zeros(2), np.zeros((2, 1), dtype=bool), np.zeros(2, dtype=bool)
    for arr in frozen:
        arr.flags.writeable = False  # as ReachGeometry's arrays
    table, member2, any2 = frozen
    _, _, jj, xm = _pairs(np.zeros(1), 1.0 / GRID_M, 2, any2, member2, table, table)
    vis = np.zeros(2, dtype=bool)
    for initial_only in (False, True):
        _visible_fraction(vis, np.zeros(2), table, jj, xm, xm, initial_only)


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
                 values: dict[str, Any]) -> None:
        self._route, self._geo = route, geometry
        self._values = values
        values["brs_movement"], values["brs_particle"], self._brs_x, values["brs_ws"] = brs

    def _compute(self, key: str) -> Any:
        v = self._values
        if key == "frs_xy":
            return self._route.path.xy(v["frs_s"])
        if key == "movements":
            return tuple(z.other.movement_id for z in self._geo.zones)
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
        s0 = r[0]
        s0 *= 2.0 * bc.init_pos_m
        s0 += ego.s_m - bc.init_pos_m
        v0 = r[1]
        v0 *= 2.0 * bc.init_speed_mps
        v0 += ego.speed_mps - bc.init_speed_mps
        T = r[3]
        T *= bc.horizon_s
        v_o = r[2]
        v_o *= bc.other_speed_max_mps - bc.other_speed_min_mps
        v_o += bc.other_speed_min_mps
        reach_x = v_o * T  # v_o·T in visibility cells: how far upstream the hypothesis starts
        reach_x *= 1.0 / geo.ds
        a = sample_actions(rng, self.prev_actions, n, bc.transition_std_mps2,
                           bc.uniform_fraction, a_min, a_max)

        # 2. FRS_e
        s_T, _ = frs_const_accel(s0, v0, a, T, ec.speed_max_mps)

        # 3-4. BRS_o in every conflict zone the particle reaches at T; w_s (eq. 10) is the
        # product over those zones of the visible time fraction of the backward trajectory
        w_s = np.ones(n)
        cand, cc, jj, x_match = geo.pairs(s_T)
        if len(cand):
            x0 = x_match - reach_x[cand][cc]
            f = geo.visible_fraction(geo.cells(obs.visibility), jj, x0, x_match,
                                     bc.risk is Risk.INITIAL_STATE)
            if obs.observed and bc.observed is ObservedRule.ARE_VEHICLES:
                # a hypothesis that starts on an observed vehicle is that vehicle
                f[geo.initial_on(geo.observed_cells(obs.observed, bc.observed_inflate_m), jj,
                                 x0)] = 0.0
            new = np.empty(len(cc), dtype=bool)
            new[0] = True
            np.not_equal(cc[1:], cc[:-1], out=new[1:])
            w_s[cand] = np.multiply.reduceat(f, new.nonzero()[0])
            brs = (jj, cand[cc], x0, f)
        else:
            e = np.zeros(0, dtype=np.int64)
            brs = (e, e, np.zeros(0), np.zeros(0))
        risk = 1.0 - float(w_s.min())

        # 5-6. weights (eqs. 11, 12), resampling; sorted, so that DBSCAN sorts nothing (the
        # resampled set is exchangeable)
        w_d = desired_weight(a, u_d, bc.sigma_u_mps2)
        w = combined_weight(w_s, w_d, bc.epsilon)
        resampled = np.sort(a[resample(rng, w, n)])
        self.prev_actions = resampled

        # 7. selection
        accel, labels = select_action(resampled, bc.dbscan_eps_mps2, bc.dbscan_min_fraction,
                                      bc.clusterer, risk > 0.0, u_d, a_min)
        explain = BireachExplain(obs.route, geo, brs, {
            "frs_s": s_T, "frs_T": T, "v_o": v_o, "actions": a, "w_s": w_s, "w_d": w_d,
            "weights": w, "resampled": resampled, "labels": labels, "risk": risk, "u_d": u_d})
        return Command(accel, risk=risk, explain=explain)
