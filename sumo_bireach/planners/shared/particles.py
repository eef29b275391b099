"""Particle machinery shared by the particle planners (``bireach``, ``occluded-particles``).

The ego's forward reachable states in closed form (SPEC §5, §6.2), the action transition
P(θ⁺|θ⁻) (paper eq. 6, SPEC §6.1), the desired-action weight w_d (eq. 11), the combined weight
(eq. 12), systematic resampling and the DBSCAN selection of the command (SPEC §6.5-7).
Particles are plain numpy arrays; nothing here loops over particles in Python.
"""

from __future__ import annotations

import numba
import numpy as np

from ...config import Clusterer
from .dbscan1d import (
    _BRUTE_MAX_N,
    ascending_labels,
    ascending_spans,
    dbscan_1d,
    dbscan_1d_sklearn,
    min_core_count,
)

__all__ = [
    "combined_weight",
    "desired_weight",
    "frs_const_accel",
    "frs_position_at",
    "resample",
    "resample_select",
    "resampled_labels",
    "sample_actions",
    "select_action",
    "select_command",
    "weigh_and_resample",
]


@numba.njit(inline="always")
def np_maximum(x, y):
    """``np.maximum`` of two floats: the second when they compare equal (0.0 and -0.0), NaN
    propagates."""
    return x if (x > y or x != x) else y


@numba.njit(inline="always")
def np_minimum(x, y):
    """``np.minimum`` of two floats: the second when they compare equal, NaN propagates."""
    return x if (x < y or x != x) else y


@numba.njit(inline="always")
def frs_speed(v0, a, T, v_max):
    """The speed of :func:`frs_const_accel` for one particle."""
    v0 = np_minimum(np_maximum(v0, 0.0), v_max)
    return np_minimum(np_maximum(a * T + v0, 0.0), v_max)


@numba.njit(inline="always")
def frs_position(s0, v0, a, T, v_max):
    """The arc length of :func:`frs_const_accel` for one particle: v·T − (v − v0)²/(2a) + s0
    with the clipped speed v, as (v − v0)·(v − v0)/a · −0.5 + v·T + s0 in that order; (v − v0)/a
    is the time before the clip (T when never clipped) and (v − v0) = 0 whenever a = 0."""
    v0 = np_minimum(np_maximum(v0, 0.0), v_max)
    v = np_minimum(np_maximum(a * T + v0, 0.0), v_max)
    dv = v - v0
    dv = (dv * (dv / (1.0 if a == 0.0 else a))) * -0.5
    dv += v * T
    return dv + s0


@numba.vectorize(["float64(float64, float64, float64, float64, float64)"], cache=True)
def _frs_s(s0, v0, a, T, v_max):
    return frs_position(s0, v0, a, T, v_max)


@numba.vectorize(["float64(float64, float64, float64, float64)"], cache=True)
def _frs_v(v0, a, T, v_max):
    return frs_speed(v0, a, T, v_max)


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
    return _frs_s(s0, v0, a, T, v_max), _frs_v(v0, a, T, v_max)


def frs_position_at(s0: np.ndarray | float, v0: np.ndarray | float, a: np.ndarray | float,
                    T: np.ndarray | float, v_max: float, out: np.ndarray | None = None,
                    ) -> np.ndarray:
    """The arc length of :func:`frs_const_accel` alone (its speed not computed), into ``out``
    (of the broadcast shape) when given."""
    return _frs_s(s0, v0, a, T, v_max, out=out)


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
    n_u = min(n, round(uniform_fraction * n))
    offset, uniform = (rng.random(), rng.random(n_u)) if n_u else (0.0, out[:0])
    return _transition(out, prev, float(std), offset, uniform, n / max(n_u, 1), float(a_min),
                       float(a_max), float(a_max) - float(a_min))


@numba.njit(cache=True)
def _transition(out, prev, std, offset, uniform, spacing, a_min, a_max, width):
    """sample_actions' arithmetic on its draws, in place on ``out`` (the normal draws): the
    same operations in the same order as the numpy code it replaced. The uniform draws
    ``uniform`` in [0, 1) become a_min + width·u (``Generator.uniform``'s arithmetic on the
    same draws) at positions trunc((k + offset)·spacing); then each action is reflected at the
    bounds: a + |..| folds what fell below a_min back up, a_max − |..| what rose above a_max
    back down. Clipping instead would pile up atoms at the bounds, which DBSCAN would then find
    as clusters."""
    n = out.shape[0]
    for i in range(n):
        out[i] = out[i] * std + prev[i]
    for k in range(uniform.shape[0]):
        out[np.int64((k + offset) * spacing)] = a_min + width * uniform[k]
    for i in range(n):
        x = abs(abs(out[i] - a_min) - width)
        out[i] = np_maximum(a_max - x, a_min)
    return out


def desired_weight(a: np.ndarray, u_d: float, sigma_u: float) -> np.ndarray:
    """w_d = exp(−δ²/(2σ_u²)), δ = u_d − a (paper eq. 11; constant actions, so the time mean of
    δ² is δ² itself).

    Args:
        a: actions (m/s²).
        u_d: the desired action at the current state (m/s²).
        sigma_u: scale σ_u (m/s²).
    """
    d = _exponent(np.asarray(a, dtype=float), float(u_d), 1.0 / sigma_u)
    return np.exp(d, out=d)


@numba.njit(cache=True)
def _exponent(a, u_d, inv_sigma):
    """desired_weight's exponent −δ²/(2σ_u²): the numpy code's operations in its order
    ((a − u_d)·(1/σ_u), squared, times −0.5); numpy's exp then takes it."""
    d = np.empty(a.shape[0])
    for i in range(a.shape[0]):
        x = (a[i] - u_d) * inv_sigma
        x = x * x
        d[i] = x * -0.5
    return d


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
    fallback = float(a_min) if any_risk else float(u_d)
    if not len(labels):
        return fallback, labels
    return float(_lowest_mean(x, labels, int(labels.max()) + 1, fallback)), labels


def select_command(actions: np.ndarray, eps: float, min_fraction: float,
                   clusterer: Clusterer | str, any_risk: bool, u_d: float,
                   a_min: float) -> float:
    """:func:`select_action`'s command without its labels, for actions in any order.

    With the fast clusterer, more than 11 finite actions and no border point shared by two
    clusters, the clusters are those of the sorted copy (numpy's sort, no argsort), and each
    cluster's mean is summed in index order over the actions in its span of values: the same
    numbers as the labels would give. Otherwise (a shared border point takes the label of the
    cluster sklearn numbers first, which needs the original indices) it is
    :func:`select_action`'s.
    """
    x = np.asarray(actions, dtype=float)
    n = len(x)
    if not isinstance(clusterer, Clusterer):
        clusterer = Clusterer(clusterer)
    e = float(eps)
    if clusterer is Clusterer.FAST and x.ndim == 1 and n > _BRUTE_MAX_N and 0.0 < e < np.inf:
        xs = np.sort(x)
        if np.isfinite(xs[0]) and np.isfinite(xs[-1]):  # NaN sorts last
            fallback = float(a_min) if any_risk else float(u_d)
            min_count = min_core_count(n, min_fraction * n)
            if min_count is None:
                return fallback
            decided, accel = _command_of_sorted(x, xs, e, min_count, fallback)
            if decided:
                return float(accel)
    return select_action(x, eps, min_fraction, clusterer, any_risk, u_d, a_min)[0]


@numba.njit(cache=True)
def _command_of_sorted(x, xs, eps, min_count, fallback):
    """select_command's loop: (decided, command) from ``x`` and ``xs``, its ascending copy.
    The clusters are :func:`ascending_spans` of ``xs``; equal values share a neighbourhood, so
    a span of positions is a span of values [xs[start], xs[stop - 1]] and the actions of the
    cluster are those with a value in it. Not decided where a border point is shared (sklearn
    gives it to the cluster it numbers first)."""
    start, stop, shared = ascending_spans(xs, eps, min_count)
    n_cl = start.shape[0]
    if n_cl == 0:
        return True, fallback
    if shared:
        return False, fallback
    v_lo = xs[start]
    v_hi = xs[stop - 1]
    sums = np.zeros(n_cl)
    members = np.zeros(n_cl, np.int64)
    for i in range(x.shape[0]):
        xi = x[i]
        for k in range(n_cl):
            if xi <= v_hi[k]:
                if xi >= v_lo[k]:
                    sums[k] += xi
                    members[k] += 1
                break
    best = np.inf
    for k in range(n_cl):
        best = min(best, sums[k] / members[k])
    return True, best


@numba.njit(cache=True)
def _weigh_resample(a, w_s, w_d, eps, risk_term, u, n):
    """weigh_and_resample's loop: :func:`combined_weight`, and :func:`resample`'s copies of
    each particle's action ``a``, the same operations in the same order (np.cumsum adds in
    index order), the copies in index order (as ``a.repeat(counts)``)."""
    m = w_s.shape[0]
    w = np.empty(m)
    c = np.empty(m)
    acc = 0.0
    negative = False
    for i in range(m):
        wi = (w_d[i] * eps + risk_term) * w_s[i]
        w[i] = wi
        acc += wi
        c[i] = acc
        negative |= wi < 0.0
    total = c[m - 1]
    if not (np.isfinite(total) and total > 0.0) or negative:
        acc = 0.0
        for i in range(m):
            wi = w[i]
            acc += wi if (np.isfinite(wi) and wi > 0.0) else 0.0
            c[i] = acc
        total = c[m - 1]
        if not total > 0.0:
            for i in range(m):
                c[i] = i + 1.0
            total = float(m)
    # ceil(c_i·n/total − u) differenced, the last one exactly n (see resample). Each particle
    # writes its action at the next free position whether or not it has a copy there: one
    # without is overwritten by the next that has (the last one's copies reach n), so the
    # frequent counts 0 and 1 cost no branch
    scale = n / total
    out = np.empty(n)
    prev = 0
    for i in range(m):
        k = n if i == m - 1 else np.int64(np.ceil(c[i] * scale - u))
        k = min(max(k, 0), n)
        ai = a[i]
        if prev < n:
            out[prev] = ai
        for q in range(prev + 1, k):
            out[q] = ai
        prev = max(prev, k)
    return w, out


def weigh_and_resample(rng: np.random.Generator, a: np.ndarray, w_s: np.ndarray,
                       w_d: np.ndarray, eps: float, risk: float, n: int,
                       ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`combined_weight` and :func:`resample` (its one uniform draw from ``rng``) in one
    compiled loop that gives the same numbers; ``risk`` is 1 − min w_s, as the caller has it.

    Returns:
        (the weights w (M,), the n resampled actions: ``a`` (M,) at :func:`resample`'s
        indices, in their ascending order).
    """
    w_s = np.asarray(w_s, dtype=float)
    if len(w_s) == 0:
        raise ValueError("cannot resample from zero particles")
    return _weigh_resample(np.asarray(a, dtype=float), w_s, np.asarray(w_d, dtype=float),
                           float(eps), (1.0 - eps) * risk, rng.random(), int(n))


@numba.njit(cache=True)
def _command_ascending(x, dbscan_eps, min_count, fallback):
    """resample_select's last loop: :func:`select_action`'s command on ascending ``x`` with the
    fast clusterer, without its labels. The clusters of :func:`ascending_labels` are the spans
    of :func:`ascending_spans`, so each cluster's sum runs over its span in index order, as
    ``np.bincount``'s over its labels; ``fallback`` without any cluster (or ``min_count`` < 0:
    no core point is possible)."""
    if min_count < 0:
        return fallback
    start, stop, _ = ascending_spans(x, dbscan_eps, min_count)
    if start.shape[0] == 0:
        return fallback
    best = np.inf
    for k in range(start.shape[0]):
        total = 0.0
        for q in range(start[k], stop[k]):
            total += x[q]
        best = min(best, total / (stop[k] - start[k]))
    return best


def resampled_labels(resampled: np.ndarray, dbscan_eps: float, min_fraction: float
                     ) -> np.ndarray:
    """The DBSCAN labels of :func:`resample_select`'s ascending resampled actions (those of
    :func:`ascending_labels`, -1 for noise), for explanations: the command does not need them.
    """
    x = np.asarray(resampled, dtype=float)
    min_count = min_core_count(len(x), min_fraction * len(x))
    if min_count is None:
        return np.full(len(x), -1, dtype=np.intp)
    return ascending_labels(x, float(dbscan_eps), min_count)


@numba.njit(cache=True)
def _lowest_mean(x, labels, n_lab, fallback):
    """select_action's command: the lowest mean over the clusters 0 .. n_lab - 1 of ``x``,
    each summed in index order (as ``np.bincount``); ``fallback`` without any cluster."""
    if n_lab <= 0:
        return fallback
    sums = np.zeros(n_lab)
    members = np.zeros(n_lab, np.int64)
    for i in range(x.shape[0]):
        lab = labels[i]
        if lab >= 0:
            sums[lab] += x[i]
            members[lab] += 1
    best = np.inf
    for lab in range(n_lab):
        if members[lab] > 0:
            best = min(best, sums[lab] / members[lab])
    return best


def resample_select(a: np.ndarray, w_s: np.ndarray, w_d: np.ndarray, eps: float, risk: float,
                    u: float, dbscan_eps: float, min_fraction: float, u_d: float,
                    a_min: float) -> tuple[np.ndarray, np.ndarray, float]:
    """:func:`combined_weight`, :func:`resample` with the uniform draw ``u``, the sort of the
    resampled actions and :func:`select_action`'s command with the fast clusterer, in two
    compiled loops around numpy's sort, giving the same numbers (the tests keep the numpy
    functions as their oracle); the labels, which the command does not need, are
    :func:`resampled_labels`'.

    Args:
        a: the sampled actions (m/s²), (N,); w_s, w_d: their weights (eqs. 10, 11).
        eps: ε of eq. 12; risk: 1 − min w_s.
        u: the resampling's uniform draw in [0, 1).
        dbscan_eps, min_fraction: DBSCAN's radius (m/s²) and min_samples as a share of N.
        u_d, a_min: the desired action and the hardest braking (m/s²).

    Returns:
        (weights w (N,), resampled actions ascending (N,), command).
    """
    a = np.asarray(a, dtype=float)
    n = len(a)
    if n == 0:
        raise ValueError("cannot resample from zero particles")
    w, resampled = _weigh_resample(a, np.asarray(w_s, dtype=float),
                                   np.asarray(w_d, dtype=float), float(eps), (1.0 - eps) * risk,
                                   float(u), n)
    resampled.sort()
    min_count = min_core_count(n, min_fraction * n)
    accel = _command_ascending(resampled, float(dbscan_eps),
                               -1 if min_count is None else min_count,
                               float(a_min) if risk > 0.0 else float(u_d))
    return w, resampled, float(accel)


def warm_up() -> None:
    """Load (or compile) the compiled loops with the argument types the filters pass."""
    sample_actions(np.random.default_rng(0), np.zeros(24), 24, 0.1, 0.25, -1.0, 1.0)
    desired_weight(np.zeros(24), 0.5, 1.0)
    x = np.linspace(-1.0, 1.0, 24)
    select_action(x[::-1].copy(), 0.1, 0.05, Clusterer.FAST, False, 0.0, -1.0)
    select_command(x[::-1].copy(), 0.1, 0.05, Clusterer.FAST, False, 0.0, -1.0)
    for risk in (0.0, 0.5):
        resample_select(x, np.full(24, 1.0 - risk), np.ones(24), 0.001, risk, 0.5, 0.1, 0.05,
                        0.0, -1.0)
