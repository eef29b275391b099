"""The numpy code that the particle filters' compiled loops replaced, kept as their bit-for-bit
oracles: the closed-form FRS, the action transition, the selection's cluster means and
bireach's whole step."""

from __future__ import annotations

import numpy as np

from sumo_bireach.config import Clusterer, ObservedRule, Risk
from sumo_bireach.planners.shared.conflicts import GRID_M
from sumo_bireach.planners.shared.dbscan1d import dbscan_1d, dbscan_1d_sklearn
from sumo_bireach.planners.shared.desired import desired_for
from sumo_bireach.planners.shared.particles import (
    combined_weight,
    desired_weight,
    resample,
)
from sumo_bireach.planners.shared.reachability import _visible_fraction


def select_numpy(actions, eps, min_fraction, clusterer, any_risk, u_d, a_min):
    """select_action with its cluster means from np.bincount (the code the compiled lowest
    mean replaced)."""
    x = np.asarray(actions, dtype=float)
    min_samples = min_fraction * len(x)
    if Clusterer(clusterer) is Clusterer.SKLEARN:
        labels = np.asarray(dbscan_1d_sklearn(x, eps, min_samples))
    else:
        labels = dbscan_1d(x, eps, min_samples)
    member = labels >= 0
    if not member.any():
        return (float(a_min) if any_risk else float(u_d)), labels
    lab = labels[member]
    sums = np.bincount(lab, weights=x[member])
    counts = np.bincount(lab)
    means = sums / np.maximum(counts, 1)
    means[counts == 0] = np.inf
    return float(means.min()), labels


def frs_numpy(s0, v0, a, T, v_max):
    """frs_const_accel as numpy arithmetic (the code the compiled ufuncs replaced)."""
    v0 = np.minimum(np.maximum(np.asarray(v0, dtype=float), 0.0), v_max)
    a = np.asarray(a, dtype=float)
    T = np.asarray(T, dtype=float)
    v = np.asarray(a * T + v0, dtype=float)
    np.maximum(v, 0.0, out=v)
    np.minimum(v, v_max, out=v)
    dv = v - v0
    tc = dv / np.where(a == 0.0, 1.0, a)
    dv *= tc
    dv *= -0.5
    dv += v * T
    dv += s0
    return dv, v


def transition_numpy(rng, prev, n, std, uniform_fraction, a_min, a_max):
    """sample_actions after its first step, as numpy arithmetic (the code _transition replaced)."""
    prev = np.asarray(prev, dtype=float)
    if len(prev) != n:
        prev = prev[((np.arange(n) + rng.random()) * (len(prev) / n)).astype(np.int64)]
    out = rng.standard_normal(n)
    out *= std
    out += prev
    n_u = min(n, round(uniform_fraction * n))
    if n_u:
        pos = ((np.arange(n_u) + rng.random()) * (n / n_u)).astype(np.int64)
        out[pos] = rng.uniform(a_min, a_max, n_u)
    out -= a_min
    np.abs(out, out=out)
    out -= a_max - a_min
    np.abs(out, out=out)
    np.subtract(a_max, out, out=out)
    return np.maximum(out, a_min, out=out)


def pairs_numpy(geo, s):
    """The (particle, zone) pairs of arc lengths ``s`` in a zone, as numpy: grid cell
    k = trunc(s / GRID_M) clipped to the grid, the zones of cell k (the rows of a membership
    matrix built from the geometry's lists) and the matching points interpolated within the
    cell. Returns (the particles in a zone, per pair the index into them, the zone, the
    matching point in cell coordinates)."""
    nz = len(geo.zones)
    member = np.zeros((geo.n_grid, nz), dtype=bool)
    for k in range(geo.n_grid):
        member[k, geo.zone_list[geo.zone_start[k]:geo.zone_start[k + 1]]] = True
    x = np.asarray(s, dtype=float) * (1.0 / GRID_M)
    k = np.clip(x.astype(np.int64), 0, geo.n_grid - 1)
    frac = x - k
    cand = np.flatnonzero(member[k].any(axis=1))
    cc, jj = member[k[cand]].nonzero()
    flat = k[cand][cc] * nz + jj
    x_match = geo.dmatch_x[flat] * frac[cand][cc] + geo.match_x[flat]
    return cand, cc, jj, x_match


def step_numpy(reach, obs):
    """BidirectionalReachability.step as numpy arithmetic (the code its compiled loops
    replaced): the oracle of the compiled filter. Returns its outputs by name."""
    cfg, bc, ec = reach.config, reach.settings, reach.config.ego
    geo, rng = reach.geometry, reach.rng
    n, ego = bc.particles, obs.ego
    u_d = desired_for(obs, cfg.desired, ec.accel_min_mps2)
    r = rng.random((4, n))
    s0, v0, v_o, T = r
    s0 *= 2.0 * bc.init_pos_m
    s0 += ego.s_m - bc.init_pos_m
    v0 *= 2.0 * bc.init_speed_mps
    v0 += ego.speed_mps - bc.init_speed_mps
    T *= bc.horizon_s
    v_o *= bc.other_speed_max_mps - bc.other_speed_min_mps
    v_o += bc.other_speed_min_mps
    reach_x = v_o * T
    reach_x *= 1.0 / geo.ds
    if reach.prev_actions is None:
        a = rng.uniform(ec.accel_min_mps2, ec.accel_max_mps2, n)
    else:
        a = transition_numpy(rng, reach.prev_actions, n, bc.transition_std_mps2,
                              bc.uniform_fraction, ec.accel_min_mps2, ec.accel_max_mps2)
    s_T, _ = frs_numpy(s0, v0, a, T, ec.speed_max_mps)
    w_s = np.ones(n)
    cand, cc, jj, x_match = pairs_numpy(geo, s_T)
    f = np.zeros(0)
    if len(cand):
        x0 = x_match - reach_x[cand][cc]
        visible = obs.visibility.visible(geo.cell_xy) & geo.not_sentinel
        cum = visible.cumsum(dtype=float)
        cum -= visible
        f = _visible_fraction(visible, cum, geo.floor_x, jj, x0, x_match,
                              bc.risk is Risk.INITIAL_STATE)
        if obs.observed and bc.observed is ObservedRule.ARE_VEHICLES:
            on = np.zeros(len(geo.cell_xy), dtype=bool)
            for veh in obs.observed:
                rel = geo.cell_xy - (veh.x_m, veh.y_m)
                c, s = np.cos(veh.heading_rad), np.sin(veh.heading_rad)
                along = np.abs(rel[:, 0] * c + rel[:, 1] * s)
                across = np.abs(rel[:, 1] * c - rel[:, 0] * s)
                on |= (along <= 0.5 * veh.length_m + bc.observed_inflate_m) & (
                    across <= 0.5 * veh.width_m + bc.observed_inflate_m)
            on &= geo.not_sentinel
            x0_cl = np.maximum(x0, geo.floor_x[jj])  # below the window: off the map, never
            f[on[x0_cl.astype(np.int64)] & (x0 >= x0_cl)] = 0.0
        new = np.empty(len(cc), dtype=bool)
        new[0] = True
        np.not_equal(cc[1:], cc[:-1], out=new[1:])
        w_s[cand] = np.multiply.reduceat(f, new.nonzero()[0])
    risk = 1.0 - float(w_s.min())
    w = combined_weight(w_s, desired_weight(a, u_d, bc.sigma_u_mps2), bc.epsilon)
    resampled = np.sort(a[resample(rng, w, n)])
    reach.prev_actions = resampled
    accel, labels = select_numpy(resampled, bc.dbscan_eps_mps2, bc.dbscan_min_fraction,
                                 bc.clusterer, risk > 0.0, u_d, ec.accel_min_mps2)
    return {"accel": accel, "risk": risk, "frs_s": s_T, "frs_T": T, "v_o": v_o, "actions": a,
            "w_s": w_s, "weights": w, "resampled": resampled, "labels": labels, "brs_ws": f}
