"""Exact one-dimensional DBSCAN that reproduces scikit-learn's labels.

``dbscan_1d(x, eps, min_samples, sample_weight)`` returns the same ``labels_`` as
``sklearn.cluster.DBSCAN(eps=eps, min_samples=min_samples).fit(x.reshape(-1, 1),
sample_weight=sample_weight)`` (noise = -1), using one sort and either a compiled
two-pointer pass (unweighted input) or a searchsorted-style merge and a few prefix sums /
accumulations -- no tree and no per-point neighbourhood lists.

How scikit-learn decides things (read from the 1.9.1 sources: cluster/_dbscan.py,
_dbscan_inner.pyx, neighbors/_binary_tree.pxi.tp, _kd_tree.pyx.tp and the
pairwise-distances-reduction RadiusNeighbors), and how it is reproduced here
-------------------------------------------------------------------------------------
* Neighbourhood.  ``NearestNeighbors(radius=eps)`` with ``algorithm='auto'`` and its
  default ``n_neighbors=5`` picks brute force when ``5 >= n // 2`` (n <= 11) and a
  KD-tree otherwise.

  - KD-tree (n >= 12): a point j is a neighbour of i iff
    ``(x_i - x_j)**2 <= eps**2`` in float64 (leaf test ``rdist <= r*r``).  The
    node-level shortcuts (prune if the nearest bound is ``> eps``, take the whole
    node if the farthest bound is ``<= eps``) are consistent with this test because
    squaring is strictly monotone on normal doubles and ``pow(pow(m, 2), 0.5) == m``.
    The test is symmetric and monotone in ``x_j``, so in sorted order every
    neighbourhood is a contiguous range; its end is located like
    ``searchsorted(x, x + eps)`` and then corrected with the exact test, so ties at
    exactly ``eps`` match bit for bit (0.0/0.2 and 0.1/0.3 are neighbours, 0.6/0.8 are
    not although ``0.6 + 0.2 == 0.8`` in float64).
  - Brute force (n <= 11): squared distances come from the GEMM expansion
    ``(x_i**2 + (-2 * x_i * x_j)) + x_j**2`` clipped at 0 and compared with
    ``eps**2``.  This relation is not even symmetric, so for these tiny inputs the
    dense matrix and sklearn's depth-first traversal are replicated literally.

* Core points.  ``n_neighbors >= min_samples`` where ``n_neighbors`` is the
  neighbour count (a point counts itself) or ``np.sum(sample_weight[neighbours])``,
  summed in the order the KD-tree lists the neighbours.  Here the weight sums are
  prefix-sum differences.  They are exact (hence equal to sklearn's) when the weights
  are multiples of a common power of two whose partial sums fit in 53 bits -- integer
  weights, halves, quarters, zeros.  For other weights only neighbourhoods whose sum is
  within a rigorous rounding bound of ``min_samples`` could be decided differently;
  those few are re-summed the way sklearn does it: for equal weights (e.g. ``1/N``) the
  order does not matter, otherwise the neighbours are added in the order of sklearn's
  own ``KDTree(leaf_size=30)`` (built only in that rare case; it imports sklearn).
  Weights are used as float64 (sklearn would keep float32 weights in float32).

* Labels.  ``dbscan_inner`` walks points in index order and starts a depth-first
  search at every still-unlabelled core point; the search labels the whole
  connected component of core points plus every non-core point within reach of it
  (non-core points are never relabelled).  Hence: clusters are numbered by the
  smallest original index of a *core* point in the component, and a border point
  adjacent to two clusters (possible in 1-D: it can sit between them) takes the
  smaller of their labels.

* Ascending, unweighted input with n >= 12 (what bireach passes, once per step) takes a
  shorter route (``_dbscan_ascending``): one compiled pass (numba) finds every range with
  two pointers, making sklearn's test at each step of a pointer (as the equivalent
  comparison of the difference with the largest float whose square passes), so ties at
  exactly ``eps`` come out as in sklearn; clusters are then contiguous spans.

* Unweighted input in any order with n >= 12 (occluded-particles' resampled actions) is
  sorted and takes the same ranges (``_dbscan_sorted``); its clusters are then renumbered
  by the smallest original index of a core point, and a border point shared by two
  clusters takes the smaller of the two new labels.

``min_samples`` may be any real (e.g. ``100.0`` or ``0.05 * N``); sklearn's parameter
validation only accepts integers, and ``dbscan_1d_sklearn`` skips that validation for
non-integers, where ``DBSCAN.fit`` itself performs the same ``>=`` comparison.
"""

from __future__ import annotations

import math
import numbers
from typing import NamedTuple

import numba
import numpy as np

__all__ = ["ascending_labels", "ascending_spans", "dbscan_1d", "dbscan_1d_sklearn",
           "min_core_count", "neighbour_ranges", "sorted_labels", "within_bound"]

# sklearn's NearestNeighbors(algorithm="auto") uses brute force iff n_neighbors (5) >= n // 2.
_BRUTE_MAX_N = 11
_UNIT_ROUNDOFF = 2.0**-53


def _as_1d_float(x: np.ndarray) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim == 2 and arr.shape[1] == 1:
        arr = arr[:, 0]
    if arr.ndim != 1:
        raise ValueError(f"x must be one-dimensional (or shape (n, 1)), got shape {arr.shape}")
    return arr


def _as_weights(sample_weight: np.ndarray | None, n: int) -> np.ndarray | None:
    if sample_weight is None:
        return None
    w = np.asarray(sample_weight, dtype=np.float64)
    if w.ndim == 0:  # sklearn broadcasts a scalar weight
        w = np.full(n, float(w))
    if w.shape != (n,):
        raise ValueError(f"sample_weight.shape == {w.shape}, expected {(n,)}")
    if not np.isfinite(w).all():
        raise ValueError("sample_weight must be finite")
    if n and not w.any():  # same refusal as sklearn's _check_sample_weight
        raise ValueError("Sample weights must contain at least one non-zero number.")
    return w


def _prefix_sums_are_exact(w: np.ndarray, total: float) -> bool:
    """True if every partial sum of ``w`` (in any order) is exactly representable.

    Holds when all weights are integer multiples of ``2**-s`` and ``total = sum|w| < 2**(52-s)``.
    """
    if total == 0.0:
        return True
    _, e = np.frexp(total)  # total < 2**e
    scaled = np.ldexp(w, 52 - int(e))  # then |any partial sum| * 2**s < 2**52
    return bool(np.all(scaled == np.floor(scaled)))


def _dbscan_small(
    x: np.ndarray, eps: float, min_samples: float, w: np.ndarray | None
) -> np.ndarray:
    """Literal replica of sklearn's brute-force radius query + dbscan_inner (n <= 11)."""
    n = x.shape[0]
    xn = x * x
    d2 = (xn[:, None] + (-2.0 * (x[:, None] * x[None, :]))) + xn[None, :]
    adj = np.maximum(d2, 0.0) <= eps * eps
    neigh = [np.flatnonzero(adj[i]) for i in range(n)]
    if w is None:
        strength = np.array([len(nb) for nb in neigh])
    else:
        strength = np.array([np.sum(w[nb]) for nb in neigh])
    core = strength >= min_samples
    labels = np.full(n, -1, dtype=np.intp)
    label_num = 0
    for start in range(n):
        if labels[start] != -1 or not core[start]:
            continue
        stack: list[int] = []
        i = start
        while True:
            if labels[i] == -1:
                labels[i] = label_num
                if core[i]:
                    stack.extend(int(v) for v in neigh[i] if labels[v] == -1)
            if not stack:
                break
            i = stack.pop()
        label_num += 1
    return labels


def _kd_tree_order_sums(
    x: np.ndarray, w: np.ndarray, order: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> np.ndarray:
    """``np.sum`` of the weights of the points at sorted positions ``lo[k]:hi[k]``, added up in
    the order sklearn's KD-tree lists them.

    ``KDTree.query_radius`` walks the nodes depth first, left child first, and each node owns
    a contiguous slice of the tree's ``idx_array``; so a neighbourhood comes out as
    ``idx_array`` filtered to its members, in ``idx_array`` order.  The tree is rebuilt with
    the parameters ``DBSCAN`` uses (``leaf_size=30``); only near-tie windows get here.
    """
    from sklearn.neighbors import KDTree

    n = x.shape[0]
    tree_idx = np.asarray(KDTree(x.reshape(-1, 1), leaf_size=30).get_arrays()[1])
    tree_pos = np.empty(n, dtype=np.intp)
    tree_pos[tree_idx] = np.arange(n)
    w_tree = w[tree_idx]
    out = np.empty(lo.shape[0])
    for k, (a, b) in enumerate(zip(lo.tolist(), hi.tolist(), strict=True)):
        tp = tree_pos[order[a:b]]
        t0 = int(tp.min())
        mask = np.zeros(int(tp.max()) + 1 - t0, dtype=bool)
        mask[tp - t0] = True
        out[k] = np.sum(w_tree[t0 : t0 + mask.shape[0]][mask])
    return out


def _window_sums(
    x: np.ndarray,
    w: np.ndarray,
    order: np.ndarray,
    pos_lo: np.ndarray,
    pos_hi: np.ndarray,
    min_samples: float,
) -> np.ndarray:
    """Weight of the points at sorted positions ``pos_lo[k]:pos_hi[k]``, as sklearn gets it.

    Prefix-sum differences are exact when the weights are dyadic (see module docstring).
    Otherwise they are within ``4 (n + 2) u sum|w|`` of sklearn's ``np.sum`` (both sums err
    by at most ~``n u sum|w|``), so only windows that close to ``min_samples`` can be decided
    differently; those are re-summed exactly the way sklearn does it.
    """
    ws = w[order]
    prefix = np.empty(ws.shape[0] + 1)
    prefix[0] = 0.0
    np.cumsum(ws, out=prefix[1:])
    sums = prefix[pos_hi] - prefix[pos_lo]
    n = ws.shape[0]
    total = float(np.abs(ws).sum())
    tol = 4.0 * (n + 2) * _UNIT_ROUNDOFF * total
    amb = np.flatnonzero(np.abs(sums - min_samples) <= tol)
    if amb.size == 0 or _prefix_sums_are_exact(ws, total):
        return sums
    lo, hi = pos_lo[amb], pos_hi[amb]
    if ws.min() == ws.max():
        # Equal weights: np.sum of c equal values depends on c only, not on the order.
        lengths = hi - lo
        for c in np.unique(lengths):
            sums[amb[lengths == c]] = np.sum(ws[:c])
    else:
        _, first, inverse = np.unique(lo * (n + 1) + hi, return_index=True, return_inverse=True)
        sums[amb] = _kd_tree_order_sums(x, w, order, lo[first], hi[first])[inverse]
    return sums


def _fix_upper_bounds(u: np.ndarray, hi: np.ndarray, r2: float, sub: np.ndarray) -> None:
    """Move ``hi[sub]`` (in place) to the exact boundary of ``(u[j] - u[k])**2 <= r2``.

    ``hi`` starts within a few entries of the answer; each pass moves every wrong entry by one.
    """
    m = u.shape[0]
    h = hi[sub]
    us = u[sub]
    while True:  # shrink while the last member fails (h - 1 >= k always passes: d = 0)
        d = u[h - 1] - us
        step = d * d > r2
        if not step.any():
            break
        h -= step
    while True:  # grow while the first non-member passes
        d = u[np.minimum(h, m - 1)] - us
        step = (h < m) & (d * d <= r2)
        if not step.any():
            break
        h += step
    hi[sub] = h


@numba.njit(cache=True)
def within_bound(r2):
    """The largest float64 d >= 0 with ``d * d <= r2`` (r2 >= 0; +inf when r2 is): squaring
    rounds monotonically, so for d >= 0 the test ``d * d <= r2`` is ``d <= within_bound(r2)``.
    Found by bisection over the bit patterns, which order the non-negative floats."""
    if np.inf * np.inf <= r2:
        return np.inf
    bits = np.zeros(1, np.int64)
    value = bits.view(np.float64)
    lo = np.int64(0)  # 0.0: 0 <= r2
    hi = np.int64(0x7FF0000000000000)  # +inf: inf > r2
    while hi - lo > 1:
        bits[0] = lo + (hi - lo) // 2
        d = value[0]
        if d * d <= r2:
            lo = bits[0]
        else:
            hi = bits[0]
    bits[0] = lo
    return value[0]


@numba.njit(cache=True)
def neighbour_ranges(x, eps):
    """Per point k of ascending, finite ``x``, its neighbours lo[k] .. hi[k] - 1: the j with
    ``(x_j - x_k)**2 <= eps**2`` in float64, sklearn's KD-tree test, made as written.

    The test is symmetric (fl(a - b) = -fl(b - a)) and monotone in x_j on either side of x_k
    (rounding is monotone), so a neighbourhood is a contiguous range and both of its ends
    only move right as k does: two pointers. For d = fl(x_j - x_k) >= 0 the test is
    ``d <= within_bound(eps**2)``, so each step of a pointer is one subtraction and one
    comparison, and the pointers advance without branching (the flag is added); the two
    pointers' steps are interleaved, as they do not depend on each other.
    """
    n = x.shape[0]
    lo = np.empty(n + 1, np.intp)  # one slack entry each: the loops write before they test
    hi = np.empty(n + 1, np.intp)
    bound = within_bound(eps * eps)
    if bound == np.inf:  # every difference passes, even one that overflows
        lo[:] = 0
        hi[:] = n
        return lo[:n], hi[:n]
    xp = np.empty(n + 1)
    xp[:n] = x
    xp[n] = np.inf  # past the end: never a neighbour, so h stops at n
    h = k_h = first = k_lo = 0
    # hi[k]: h moves on while x_h is a neighbour of x_k (x_k is its own, so h > k when k moves
    # on); lo[k]: first moves on while x_first is not (x_k is, so first <= k)
    while k_h < n and k_lo < n:
        step = xp[h] - xp[k_h] <= bound
        hi[k_h] = h
        h += step
        k_h += 1 - step
        step = xp[k_lo] - xp[first] > bound
        lo[k_lo] = first
        first += step
        k_lo += 1 - step
    while k_h < n:
        step = xp[h] - xp[k_h] <= bound
        hi[k_h] = h
        h += step
        k_h += 1 - step
    while k_lo < n:
        step = xp[k_lo] - xp[first] > bound
        lo[k_lo] = first
        first += step
        k_lo += 1 - step
    return lo[:n], hi[:n]


@numba.njit(cache=True)
def _cluster_spans(lo, hi, min_count):
    """The clusters of ascending points with neighbours lo[k] .. hi[k] - 1, left to right:
    consecutive core points c < c' (at least ``min_count`` neighbours) are in one cluster iff
    hi[c] > c'. Returns each cluster's first core position and one past its last core point's
    last neighbour (each (n,), the first ``n_cl`` entries used) and ``n_cl``."""
    n = lo.shape[0]
    c_first = np.empty(n, np.int64)
    c_stop = np.empty(n, np.int64)
    n_cl = 0
    prev = -1  # the last core point met
    for c in range(n):
        if hi[c] - lo[c] < min_count:
            continue
        if prev < 0 or hi[prev] <= c:  # not a neighbour of the last core: a new cluster
            c_first[n_cl] = c
            n_cl += 1
        c_stop[n_cl - 1] = hi[c]
        prev = c
    return c_first, c_stop, n_cl


@numba.njit(cache=True)
def ascending_spans(x, eps, min_count):
    """The clusters of ascending ``x``, core points having at least ``min_count`` neighbours
    (themselves included), as spans of positions left to right: cluster k holds
    start[k] .. stop[k] - 1, a border point between two clusters going to the left one; and
    whether any border point is shared that way (it is in both clusters' reach)."""
    lo, hi = neighbour_ranges(x, eps)
    c_first, c_stop, n_cl = _cluster_spans(lo, hi, min_count)
    start = np.empty(n_cl, np.int64)
    shared = False
    end = 0  # where the previous cluster's span ends
    for k in range(n_cl):
        reach = lo[c_first[k]]
        shared |= reach < end
        start[k] = max(reach, end)
        end = c_stop[k]
    return start, c_stop[:n_cl], shared


@numba.njit(cache=True)
def ascending_labels(x, eps, min_count):
    """Labels of ascending ``x`` (see :func:`_dbscan_ascending`), core points having at least
    ``min_count`` neighbours (themselves included): the clusters of :func:`ascending_spans`
    numbered left to right."""
    start, stop, _ = ascending_spans(x, eps, min_count)
    labels = np.full(x.shape[0], -1, np.intp)
    for k in range(start.shape[0]):
        labels[start[k] : stop[k]] = k
    return labels


def min_core_count(n: int, min_samples: float) -> int | None:
    """The least neighbour count of a core point; None where no point can be core."""
    if not min_samples <= n:  # a neighbourhood holds at most n points (also catches NaN)
        return None
    # Counts are integers: count >= min_samples iff count >= ceil(min_samples); every point
    # counts itself, so min_samples <= 1 makes every point core.
    return math.ceil(max(min_samples, 1.0))


def _dbscan_ascending(x: np.ndarray, eps: float, min_samples: float) -> np.ndarray:
    """Ascending, finite, unweighted ``x`` with n > 11 (bireach's call), in one compiled pass.

    Works on the n points directly: duplicates get identical neighbourhood ranges, so they
    need no special care. Cluster i spans [lo of its first core, hi of its last core): every
    point in there is within eps of one of its core points (neighbourhoods are intervals),
    and no other point is. Clusters are numbered left to right (sklearn meets their cores in
    index order); where two spans overlap, the border points there keep the left (smaller)
    label, as in sklearn, so span i + 1 starts no earlier than span i ends.
    """
    min_count = min_core_count(x.shape[0], min_samples)
    if min_count is None:
        return np.full(x.shape[0], -1, dtype=np.intp)
    return ascending_labels(x, eps, min_count)


def _dbscan_sorted(x: np.ndarray, eps: float, min_samples: float) -> np.ndarray:
    """Unweighted, finite ``x`` in any order with n > 11 (occluded-particles' call): numpy's
    sort, then one compiled pass (:func:`sorted_labels`): the ascending path's clusters of the
    sorted copy, numbered as sklearn numbers them (by the smallest original index of a core
    point); a border point between two clusters takes the smaller of their labels.

    Duplicates need no stable sort: equal values share neighbourhood, core status and label.
    """
    min_count = min_core_count(x.shape[0], min_samples)
    if min_count is None:
        return np.full(x.shape[0], -1, dtype=np.intp)
    order = np.argsort(x)
    return sorted_labels(x[order], order, eps, min_count)


@numba.njit(cache=True)
def sorted_labels(xs, order, eps, min_count):
    """Labels of ``x`` with ``xs = x[order]`` ascending, core points having at least
    ``min_count`` neighbours: the clusters of the sorted copy (:func:`_cluster_spans`),
    numbered by the smallest original index of a core point in each; a border point between
    two clusters in the smaller label."""
    n = xs.shape[0]
    labels = np.full(n, -1, np.intp)
    lo, hi = neighbour_ranges(xs, eps)
    c_first, c_stop, n_cl = _cluster_spans(lo, hi, min_count)
    if n_cl == 0:
        return labels
    c_index = np.empty(n_cl, np.int64)  # the smallest index of a core point in each
    for k in range(n_cl):
        c_end = c_first[k + 1] if k + 1 < n_cl else n
        smallest = order[c_first[k]]
        for c in range(c_first[k] + 1, c_end):
            if hi[c] - lo[c] >= min_count:
                smallest = min(smallest, order[c])
        c_index[k] = smallest
    number = np.empty(n_cl, np.intp)
    number[np.argsort(c_index)] = np.arange(n_cl)
    end = 0
    prev_label = -1
    for k in range(n_cl):
        label = number[k]
        lo_first = lo[c_first[k]]
        for q in range(lo_first, end):  # border points of this cluster and the previous one
            labels[order[q]] = min(prev_label, label)
        for q in range(max(lo_first, end), c_stop[k]):
            labels[order[q]] = label
        end, prev_label = c_stop[k], label
    return labels


def _checked_input(
    x: np.ndarray, eps: float, min_samples: float, sample_weight: np.ndarray | None
) -> tuple[np.ndarray, float, float, np.ndarray | None]:
    """``dbscan_1d``'s arguments as a float64 vector, two floats and float64 weights (or None);
    ValueError for a bad shape, ``eps`` or weights (finiteness of ``x`` is checked later)."""
    x = _as_1d_float(x)
    eps = float(eps)
    if not eps > 0.0 or not math.isfinite(eps):
        raise ValueError(f"eps must be a positive finite float, got {eps}")
    min_samples = float(min_samples)
    w = _as_weights(sample_weight, x.shape[0])
    return x, eps, min_samples, w


def _fast_route_applies(x: np.ndarray, w: np.ndarray | None) -> bool:
    """Ascending (bireach's resampled actions), unweighted, n > 11 and finite ends.

    NaN fails every comparison, so a NaN anywhere fails the ascending test; sorted data is
    finite iff its two ends are.
    """
    return bool(
        w is None
        and x.shape[0] > _BRUTE_MAX_N
        and (x[1:] >= x[:-1]).all()
        and math.isfinite(x[0])
        and math.isfinite(x[-1])
    )


class _Distinct(NamedTuple):
    """The distinct values ``u[0] < ... < u[m-1]`` of the sorted input.

    Duplicates share neighbourhood, core status and label.  ``u[k]`` occupies sorted positions
    ``pos[k]:pos[k+1]``; ``first[k]`` is the lowest original index holding ``u[k]`` (the one
    sklearn's index-order loop meets first), None for ascending input, which does not need it.
    """

    u: np.ndarray
    pos: np.ndarray
    first: np.ndarray | None
    has_dups: bool


def _distinct_values(xs: np.ndarray, order: np.ndarray | None) -> _Distinct:
    """The distinct values of ``xs = x[order]`` (``order`` None: x is ascending, xs is x)."""
    n = xs.shape[0]
    dup = xs[1:] == xs[:-1]
    if not dup.any():
        return _Distinct(xs, np.arange(n + 1), order, False)
    is_new = np.empty(n, dtype=bool)
    is_new[0] = True
    np.logical_not(dup, out=is_new[1:])
    starts = np.flatnonzero(is_new)
    first = None if order is None else np.minimum.reduceat(order, starts)
    return _Distinct(xs[starts], np.append(starts, n), first, True)


def _neighbour_ranges(u: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray]:
    """``(lo, hi)``: the distinct values within ``eps`` of ``u[k]`` are ``u[lo[k]:hi[k]]``.

    ``hi[k]`` is one past the last j with ``(u[j]-u[k])**2 <= eps**2`` (sklearn's KD-tree leaf
    test; monotone in u[j], so the neighbourhood is a contiguous range).
    """
    m = u.shape[0]
    r2 = eps * eps
    # First guess: #{j : u[j] <= u[k] + eps}, i.e. searchsorted(u, u + eps, "right"),
    # computed as a stable merge of the two sorted runs (cheaper than binary searches).
    # Near exact ties that guess can be off, so check both sides of the boundary with the
    # exact test and fix the few values where it is.
    merged = np.argsort(np.concatenate((u, u + eps)), kind="stable")
    hi = np.flatnonzero(merged >= m) - np.arange(m)
    u_ext = np.append(u, np.inf)
    d_in = u_ext[hi - 1] - u
    d_out = u_ext[hi] - u
    off = (d_in * d_in > r2) | (d_out * d_out <= r2)
    if off.any():
        _fix_upper_bounds(u, hi, r2, np.flatnonzero(off))
    # The relation is symmetric, so lo[k] = #{j : hi[j] <= k} (first j whose range reaches k).
    lo = np.cumsum(np.bincount(hi, minlength=m + 1))[:m]
    return lo, hi


def _core_values(
    x: np.ndarray,
    w: np.ndarray | None,
    order: np.ndarray | None,
    values: _Distinct,
    lo: np.ndarray,
    hi: np.ndarray,
    min_samples: float,
) -> np.ndarray:
    """Which distinct values are core: neighbour count (or weight, summed as sklearn sums it)
    ``>= min_samples``."""
    pos = values.pos
    if w is None:
        strength = pos[hi] - pos[lo] if values.has_dups else hi - lo
    else:
        sorted_order = np.arange(x.shape[0]) if order is None else order
        strength = _window_sums(x, w, sorted_order, pos[lo], pos[hi], min_samples)
    return strength >= min_samples


def _cluster_numbers(
    comp: np.ndarray, start: np.ndarray, core: np.ndarray, first: np.ndarray | None
) -> np.ndarray:
    """Label of each connected component (by number), plus a last entry, the largest intp,
    where ``comp == -1`` (before the first cluster) maps.

    sklearn numbers clusters in the order its index-order loop meets their first core point;
    on ascending input (``first`` None) that is left to right, so the number is the label.
    """
    big = np.iinfo(np.intp).max
    if first is None:
        return np.append(np.arange(int(comp[-1]) + 1, dtype=np.intp), big)
    start_pos = np.flatnonzero(start)
    n_comp = start_pos.shape[0]
    first_core = np.minimum.reduceat(np.where(core, first, big), start_pos)
    comp_label = np.empty(n_comp + 1, dtype=np.intp)
    comp_label[np.argsort(first_core)] = np.arange(n_comp)
    comp_label[n_comp] = big
    return comp_label


def _label_values(
    core: np.ndarray, lo: np.ndarray, hi: np.ndarray, first: np.ndarray | None
) -> np.ndarray:
    """sklearn's label of each distinct value (noise -1), given at least one core value."""
    m = core.shape[0]
    # ncore[k] = number of core values before k, so [a, b) holds a core iff ncore[b] > ncore[a].
    ncore = np.empty(m + 1, dtype=np.intp)
    ncore[0] = 0
    np.cumsum(core, out=ncore[1:])
    ncore_lo = ncore[lo]
    ncore_k = ncore[:m]
    # A core value starts a new cluster iff no core value lies in [lo[k], k): consecutive core
    # values are in one cluster iff they are neighbours.  comp[k] = (#starts <= k) - 1.
    start = core & (ncore_k == ncore_lo)
    comp = np.cumsum(start) - 1
    comp_label = _cluster_numbers(comp, start, core, first)
    # Value k joins the cluster of the nearest core on its left if one lies in [lo[k], k], and
    # that of the nearest core on its right if one lies in [k, hi[k]).  The left one is in
    # cluster comp[k]; on the right at most one cluster starts within [k, hi[k]), so the right
    # one is in cluster comp[hi[k] - 1] (which is comp[k] when there is no core on the right).
    # Core values get their own cluster both ways; a border value reachable from two clusters
    # takes the one sklearn discovers first (the smaller label).
    left_ok = ncore[1:] > ncore_lo
    right_ok = ncore[hi] > ncore_k
    lab_left = comp_label[comp]
    lab_right = comp_label[comp[hi - 1]]
    return np.where(left_ok, np.minimum(lab_left, lab_right), np.where(right_ok, lab_right, -1))


def _dbscan_general(
    x: np.ndarray, eps: float, min_samples: float, w: np.ndarray | None
) -> np.ndarray:
    """Labels of finite input with n > 11, in any order, weighted or not: neighbourhood ranges
    on the distinct sorted values, their core status, then their clusters."""
    n = x.shape[0]
    # Ascending input (bireach's resampled actions) needs no sort: ``order`` None stands for
    # the identity permutation, and sklearn's clusters are then numbered left to right.
    ascending = not (x[1:] < x[:-1]).any()
    order = None if ascending else np.argsort(x)
    xs = x if ascending else x[order]
    values = _distinct_values(xs, order)
    lo, hi = _neighbour_ranges(values.u, eps)
    core = _core_values(x, w, order, values, lo, hi, min_samples)
    if not core.any():
        return np.full(n, -1, dtype=np.intp)
    labels_u = _label_values(core, lo, hi, values.first)
    per_point = np.repeat(labels_u, np.diff(values.pos)) if values.has_dups else labels_u
    if order is None:
        return per_point.astype(np.intp, copy=False)
    labels = np.empty(n, dtype=np.intp)
    labels[order] = per_point
    return labels


def warm_up() -> None:
    """Load (or compile) the compiled loops of both fast paths."""
    x = np.arange(2.0 * (_BRUTE_MAX_N + 1))
    dbscan_1d(x, 1.5, 2.0)
    dbscan_1d(x[::-1].copy(), 1.5, 2.0)


def dbscan_1d(
    x: np.ndarray,
    eps: float,
    min_samples: float,
    sample_weight: np.ndarray | None = None,
) -> np.ndarray:
    """Labels exactly as sklearn.cluster.DBSCAN(eps=eps, min_samples=min_samples,
    metric='euclidean').fit(x.reshape(-1,1), sample_weight=sample_weight).labels_ (noise = -1).

    ``x``: shape (n,) or (n, 1), any order, duplicates allowed; ``eps > 0``; ``min_samples``
    any real (int or float); ``sample_weight``: optional, shape (n,), may contain zeros (or
    negative values, which -- as in sklearn -- can stop a neighbour from being core).
    Returns an ``np.intp`` array of length n.  Empty input gives an empty array.
    """
    x, eps, min_samples, w = _checked_input(x, eps, min_samples, sample_weight)
    n = x.shape[0]
    if n == 0:
        return np.empty(0, dtype=np.intp)
    # Non-finite input that looks ascending goes on to the check below.
    if _fast_route_applies(x, w):
        labels = _dbscan_ascending(x, eps, min_samples)
        if labels is not None:  # (a test switches the fast paths off this way)
            return labels
    if not np.isfinite(x).all():
        raise ValueError("x must be finite")
    if n <= _BRUTE_MAX_N:
        return _dbscan_small(x, eps, min_samples, w)
    if w is None and (x[1:] < x[:-1]).any():  # in any order: sort, then the ascending path
        labels = _dbscan_sorted(x, eps, min_samples)
        if labels is not None:
            return labels
    return _dbscan_general(x, eps, min_samples, w)


def dbscan_1d_sklearn(
    x: np.ndarray,
    eps: float,
    min_samples: float,
    sample_weight: np.ndarray | None = None,
) -> np.ndarray:
    """Reference: ``sklearn.cluster.DBSCAN(...).fit(x.reshape(-1, 1)).labels_``.

    Non-integer ``min_samples`` (rejected by sklearn's parameter validation, but handled by
    ``DBSCAN.fit`` as a plain ``>=`` threshold) is passed with validation skipped.  Empty
    input, which sklearn refuses, returns an empty array.
    """
    import sklearn
    from sklearn.cluster import DBSCAN

    x2 = np.asarray(x, dtype=np.float64).reshape(-1, 1)
    if x2.shape[0] == 0:
        return np.empty(0, dtype=np.intp)
    est = DBSCAN(eps=eps, min_samples=min_samples, metric="euclidean")
    if isinstance(min_samples, numbers.Integral):
        est.fit(x2, sample_weight=sample_weight)
    else:
        with sklearn.config_context(skip_parameter_validation=True):
            est.fit(x2, sample_weight=sample_weight)
    return est.labels_
