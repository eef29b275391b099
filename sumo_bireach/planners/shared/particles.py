"""Particle machinery shared by the particle planners (``bireach``, ``occluded-particles``).

The ego's forward reachable states in closed form (SPEC §5, §6.2), the action transition
P(θ⁺|θ⁻) (paper eq. 6, SPEC §6.1), the desired-action weight w_d (eq. 11), the combined weight
(eq. 12), systematic resampling and the DBSCAN selection of the command (SPEC §6.5-7).
Particles are plain numpy arrays; nothing here loops over particles in Python.
"""

from __future__ import annotations

import numpy as np

from ...config import Clusterer
from .dbscan1d import dbscan_1d, dbscan_1d_sklearn

__all__ = [
    "combined_weight",
    "desired_weight",
    "frs_const_accel",
    "resample",
    "sample_actions",
    "select_action",
]


def frs_const_accel(s0: np.ndarray | float, v0: np.ndarray | float, a: np.ndarray | float,
                    T: np.ndarray | float, v_max: float) -> tuple[np.ndarray, np.ndarray]:
    """State at time T under a constant acceleration with the speed clipped to [0, v_max].

    The speed runs v0 + a·t until it hits 0 (the vehicle stops and stays stopped) or v_max (it
    keeps v_max); the position is the exact integral of that clipped speed. All arguments
    broadcast against each other.

    Args:
        s0: initial arc length (m).
        v0: initial speed (m/s), assumed in [0, v_max] (values outside are clipped first).
        a: acceleration (m/s²).
        T: time (s), >= 0.
        v_max: speed limit of the model (m/s).

    Returns:
        (s, v) at T: arc length (m) and speed (m/s), float arrays of the broadcast shape.
    """
    v0 = np.minimum(np.maximum(np.asarray(v0, dtype=float), 0.0), v_max)
    a = np.asarray(a, dtype=float)
    T = np.asarray(T, dtype=float)
    v = np.asarray(a * T + v0, dtype=float)  # full broadcast shape (an in-place += cannot grow)
    np.maximum(v, 0.0, out=v)
    np.minimum(v, v_max, out=v)
    # Integral of the clipped speed: v·T − (v − v0)²/(2a); (v − v0)/a is the time before the
    # clip (T when never clipped) and (v − v0) = 0 whenever a = 0.
    dv = v - v0
    tc = dv / np.where(a == 0.0, 1.0, a)
    dv *= tc
    dv *= -0.5
    dv += v * T
    dv += s0
    return dv, v


def sample_actions(rng: np.random.Generator, prev_actions: np.ndarray | None, n: int, std: float,
                   uniform_fraction: float, a_min: float, a_max: float) -> np.ndarray:
    """Draw n constant accelerations θ_e from the transition P(θ⁺|θ⁻) (SPEC §6.1).

    Each previous resampled action (the previous set thinned or replicated systematically
    when its size is not n) plus N(0, std²) noise, reflected at a_min and a_max back into the
    action space; ``round(uniform_fraction·n)`` of them, at systematically spread positions
    with a random offset, are uniform draws over [a_min, a_max] instead, so that hard braking is
    always represented. Without previous actions (the first step) all n are uniform. The
    previous set is exchangeable (resampled), so which positions are replaced does not bias
    the mixture.

    Args:
        rng: the planner's generator.
        prev_actions: the previous step's resampled actions (m/s²), or None.
        n: number of particles.
        std: transition noise (m/s²).
        uniform_fraction: share of uniform draws in [0, 1].
        a_min, a_max: action bounds (m/s²).

    Returns:
        (n,) float array in [a_min, a_max].
    """
    if prev_actions is None or len(prev_actions) == 0:
        return rng.uniform(a_min, a_max, n)
    prev = np.asarray(prev_actions, dtype=float)
    if len(prev) != n:  # systematic thinning or replication of the previous set
        prev = prev[((np.arange(n) + rng.random()) * (len(prev) / n)).astype(np.int64)]
    out = rng.standard_normal(n)
    out *= std
    out += prev
    n_u = min(n, round(uniform_fraction * n))
    if n_u:
        pos = ((np.arange(n_u) + rng.random()) * (n / n_u)).astype(np.int64)
        out[pos] = rng.uniform(a_min, a_max, n_u)
    # Reflect at the bounds: a + |..| folds what fell below a_min back up, a_max − |..| what rose
    # above a_max back down. Clipping instead would pile up atoms at the bounds, which DBSCAN
    # would then find as clusters.
    out -= a_min
    np.abs(out, out=out)
    out -= a_max - a_min
    np.abs(out, out=out)
    np.subtract(a_max, out, out=out)
    return np.maximum(out, a_min, out=out)


def desired_weight(a: np.ndarray, u_d: float, sigma_u: float) -> np.ndarray:
    """w_d = exp(−δ²/(2σ_u²)), δ = u_d − a (paper eq. 11; constant actions, so the time mean of
    δ² is δ² itself).

    Args:
        a: actions (m/s²).
        u_d: the desired action at the current state (m/s²).
        sigma_u: scale σ_u (m/s²).
    """
    d = (np.asarray(a, dtype=float) - u_d) * (1.0 / sigma_u)
    d *= d
    d *= -0.5
    return np.exp(d, out=d)


def combined_weight(w_s: np.ndarray, w_d: np.ndarray, eps: float) -> np.ndarray:
    """w = w_s·(ε·w_d + (1 − ε)·(1 − min_j w_s^[j])) (paper eq. 12).

    With no risk anywhere (all w_s = 1) w is proportional to w_d; as soon as any particle carries
    risk beyond ~10ε, w is in effect proportional to w_s.
    """
    w_s = np.asarray(w_s, dtype=float)
    risk = 1.0 - float(w_s.min()) if w_s.size else 0.0
    w = np.asarray(w_d, dtype=float) * eps
    w += (1.0 - eps) * risk
    w *= w_s
    return w


def resample(rng: np.random.Generator, weights: np.ndarray, n: int) -> np.ndarray:
    """Systematic resampling: n indices drawn in proportion to ``weights`` (one uniform draw).

    Indices come out in ascending order. Non-finite or negative weights count as 0; when every
    weight is 0 the particles are kept with equal weights (the weights carry no information).

    Returns:
        (n,) int array of indices into ``weights``.
    """
    w = np.asarray(weights, dtype=float)
    m = len(w)
    if m == 0:
        raise ValueError("cannot resample from zero particles")
    c = w.cumsum()
    total = c[-1]
    if not (np.isfinite(total) and total > 0.0) or (w < 0.0).any():
        w = np.where(np.isfinite(w) & (w > 0.0), w, 0.0)
        c = np.cumsum(w)
        total = c[-1]
        if not total > 0.0:
            c = np.arange(1.0, m + 1.0)
            total = float(m)
    # Positions (u + k)·total/n, k < n; #{k : position < c_i} is ceil(c_i·n/total − u), so the
    # copies of particle i are the differences of that count (no binary search needed).
    c *= n / total
    c -= rng.random()
    np.ceil(c, out=c)
    k = c.astype(np.int64)
    k[-1] = n  # c[-1] is exactly n − u before the ceiling
    np.maximum(k, 0, out=k)
    np.minimum(k, n, out=k)
    counts = np.empty(m, dtype=np.int64)
    counts[0] = k[0]
    np.subtract(k[1:], k[:-1], out=counts[1:])
    return np.arange(m).repeat(counts)


def select_action(actions: np.ndarray, eps: float, min_fraction: float,
                  clusterer: Clusterer | str, any_risk: bool, u_d: float,
                  a_min: float) -> tuple[float, np.ndarray]:
    """The command from the resampled actions (SPEC §6.7).

    DBSCAN over the actions (radius ``eps`` m/s², ``min_samples = min_fraction·len(actions)``,
    as a real number); the cluster with the most deceleration (lowest mean) wins and its mean is
    the command. Without any cluster: ``a_min`` if any particle carried risk, else ``u_d``.

    Args:
        actions: resampled actions (m/s²), shape (N,).
        eps: DBSCAN radius (m/s²).
        min_fraction: DBSCAN min_samples as a share of N.
        clusterer: ``Clusterer.FAST`` (exact vectorised 1-D DBSCAN; ascending input, as
            bireach passes it, skips the sorting) or ``Clusterer.SKLEARN``; both give identical
            labels.
        any_risk: whether min w_s < 1 at this step.
        u_d: desired action (m/s²).
        a_min: hardest braking (m/s²).

    Returns:
        (command in m/s², DBSCAN labels (N,) with -1 for noise).
    """
    x = np.asarray(actions, dtype=float)
    min_samples = min_fraction * len(x)
    if not isinstance(clusterer, Clusterer):
        clusterer = Clusterer(clusterer)
    if clusterer is Clusterer.SKLEARN:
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
