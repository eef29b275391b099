"""dbscan_1d must return exactly scikit-learn's DBSCAN labels (1-D, Euclidean)."""

from __future__ import annotations

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from sumo_bireach.planners.shared import dbscan1d as dbscan1d_module
from sumo_bireach.planners.shared.dbscan1d import dbscan_1d, dbscan_1d_sklearn

EPS = 0.2


@pytest.fixture(autouse=True)
def _single_threaded_sklearn():
    # sklearn's brute-force radius query (n <= 11) spends most of its time in OpenMP
    # start-up when the machine is busy; labels do not depend on the thread count.
    with threadpool_limits(limits=1):
        yield


def assert_same(x, eps, min_samples, sample_weight=None) -> np.ndarray:
    got = dbscan_1d(x, eps, min_samples, sample_weight)
    want = dbscan_1d_sklearn(x, eps, min_samples, sample_weight)
    assert got.dtype == want.dtype
    if not np.array_equal(got, want):
        bad = np.flatnonzero(got != want)
        i = int(bad[0])
        raise AssertionError(
            f"n={len(x)} eps={eps} min_samples={min_samples!r} "
            f"weights={'none' if sample_weight is None else 'given'}: {bad.size} labels differ, "
            f"first at i={i} x={float(np.asarray(x)[i])!r} got={got[i]} sklearn={want[i]}\n"
            f"x={np.asarray(x).tolist()!r}\n"
            f"w={None if sample_weight is None else list(sample_weight)}"
        )
    return got


# ----------------------------------------------------------------------------- random inputs


def _values(rng: np.random.Generator, n: int, kind: str) -> np.ndarray:
    if kind == "grid01":  # many duplicates, many pairs exactly 0.2 apart (as float or not)
        return np.round(rng.normal(0.0, rng.uniform(0.1, 1.5), n) / 0.1) * 0.1
    if kind == "grid005":
        return np.round(rng.normal(0.0, rng.uniform(0.05, 1.0), n) / 0.05) * 0.05
    if kind == "grid_round":  # same grid spelled as np.round(., 1): other float neighbours
        return np.round(rng.uniform(-6.0, 2.5, n), 1)
    if kind == "int_times":  # k * 0.1 for integer k (not the same doubles as rounding)
        return rng.integers(-60, 26, n) * 0.1
    if kind == "continuous":
        return rng.normal(0.0, rng.uniform(0.1, 2.0), n)
    if kind == "mixture":  # what the planner sees: two acceleration modes, clipped
        pick = rng.random(n) < rng.uniform(0.2, 0.8)
        x = np.where(pick, rng.normal(0.0, 0.3, n), rng.normal(-3.0, 0.3, n))
        return np.clip(x, -6.0, 2.5)
    if kind == "clumps":  # a few tight clumps with gaps near eps, plus scattered noise
        centres = np.cumsum(rng.uniform(0.15, 0.6, rng.integers(1, 8)))
        x = centres[rng.integers(0, centres.size, n)] + rng.normal(0.0, 0.02, n)
        noise = rng.random(n) < 0.1
        x[noise] = rng.uniform(-1.0, centres[-1] + 1.0, int(noise.sum()))
        return x
    raise ValueError(kind)


def _min_samples(rng: np.random.Generator, n: int):
    r = rng.random()
    hi = max(2, n // 3 + 2)
    if r < 0.35:
        return int(rng.integers(1, hi))
    if r < 0.55:
        return max(1, int(round(0.05 * n)))
    if r < 0.75:
        return 0.05 * n if rng.random() < 0.5 else float(rng.integers(1, hi))
    if r < 0.9:
        return float(rng.integers(1, hi)) + float(rng.choice([0.25, 0.5, 0.999]))
    return float(rng.uniform(0.5, hi))


def _weights(rng: np.random.Generator, n: int, mode: str):
    if mode == "none":
        return None
    if mode == "int":  # integer weights, many zeros
        w = rng.integers(0, 4, n).astype(float)
    elif mode == "dyadic":  # quarters: sums exact, ties at min_samples exact
        w = rng.integers(0, 9, n) * 0.25
    elif mode == "uniform":
        w = rng.uniform(0.0, 2.0, n)
        w[rng.random(n) < 0.1] = 0.0
    elif mode == "equal":  # normalised particle weights: non-dyadic, all equal
        w = np.full(n, rng.choice([0.1, 1.0 / n, 0.3, 1.0 / 3.0]))
    elif mode == "levels":  # a few non-dyadic levels
        w = rng.choice([0.1, 0.2, 0.7], n)
    else:
        raise ValueError(mode)
    if not w.any():
        w[0] = 1.0
    return w


def _scale_min_samples(rng: np.random.Generator, ms, w):
    """Bring min_samples into the range of neighbourhood weight sums, often onto a tie."""
    if w is None:
        return ms
    if np.all(w == w[0]):  # k * w: whether k equal weights reach it depends on rounding
        return float(ms) * float(w[0])
    scaled = float(ms) * float(np.mean(w))
    return float(np.round(scaled * 4.0) / 4.0) if rng.random() < 0.5 else scaled


def _random_n(rng: np.random.Generator) -> int:
    r = rng.random()
    if r < 0.15:
        return int(rng.integers(1, 12))  # brute-force regime of sklearn
    if r < 0.25:
        return int(rng.integers(12, 20))  # just past the KD-tree switch
    if r < 0.88:
        return int(rng.integers(20, 300))
    if r < 0.975:
        return int(rng.integers(300, 1000))
    return int(rng.integers(1000, 3001))


KINDS = ["grid01", "grid005", "grid_round", "int_times", "continuous", "mixture", "clumps"]
WEIGHT_MODES = ["none", "none", "int", "dyadic", "uniform", "equal", "levels"]


@pytest.mark.unit
@pytest.mark.parametrize("ascending", [False, True], ids=["any-order", "ascending"])
@pytest.mark.parametrize("kind", KINDS)
def test_random_inputs_match_sklearn(kind, ascending):
    # ascending input takes its own path (no sort, clusters numbered left to right)
    rng = np.random.default_rng(100 + KINDS.index(kind) + 100 * ascending)
    for _ in range(120 if ascending else 250):
        n = _random_n(rng)
        x = _values(rng, n, kind)
        if ascending:
            x = np.sort(x)
        mode = WEIGHT_MODES[int(rng.integers(len(WEIGHT_MODES)))]
        w = _weights(rng, n, mode)
        ms = _scale_min_samples(rng, _min_samples(rng, n), w)
        assert_same(x, EPS, ms, w)


@pytest.mark.unit
@pytest.mark.parametrize("eps", [0.05, 0.1, 0.3, 0.5, 1.0])
def test_other_eps_on_grids(eps):
    rng = np.random.default_rng(int(eps * 1000))
    for _ in range(60):
        n = _random_n(rng)
        x = _values(rng, n, ["grid01", "grid005", "int_times"][int(rng.integers(3))])
        w = _weights(rng, n, ["none", "int", "equal"][int(rng.integers(3))])
        assert_same(x, eps, _scale_min_samples(rng, _min_samples(rng, n), w), w)


@pytest.mark.unit
def test_planner_sized_inputs():
    rng = np.random.default_rng(7)
    for n in (500, 2000, 3000):
        x = _values(rng, n, "mixture")
        for xx in (x, np.round(x, 1), np.round(x / 0.05) * 0.05):
            assert_same(xx, EPS, 0.05 * n)
            assert_same(xx, EPS, int(0.05 * n))
            assert_same(xx, EPS, 0.05 * n, rng.uniform(0.5, 1.5, n))
            assert_same(xx, EPS, 0.05, np.full(n, 1.0 / n))


# ----------------------------------------------------------------------------- hand-made cases


@pytest.mark.unit
def test_empty_input():
    out = dbscan_1d(np.array([]), EPS, 5)
    assert out.shape == (0,) and out.dtype == np.intp
    assert dbscan_1d(np.array([]), EPS, 5.0, np.array([])).shape == (0,)
    assert dbscan_1d_sklearn(np.array([]), EPS, 5).shape == (0,)


@pytest.mark.unit
@pytest.mark.parametrize("n", [1, 2, 5, 11, 12, 50, 1000])
def test_all_noise(n):
    x = np.arange(n) * 0.5  # no two points within eps
    assert np.array_equal(assert_same(x, EPS, 2), np.full(n, -1))
    assert np.array_equal(assert_same(x, EPS, 1), np.arange(n))  # every point its own cluster


@pytest.mark.unit
@pytest.mark.parametrize("n", [1, 7, 12, 300])
def test_single_cluster(n):
    x = np.random.default_rng(n).uniform(-0.1, 0.1, n)
    assert np.array_equal(assert_same(x, EPS, n), np.zeros(n, dtype=np.intp))
    assert np.array_equal(assert_same(x, EPS, n + 1), np.full(n, -1))


def _bridge(pad: bool):
    a = [-0.15, -0.1, -0.05, 0.0]  # cluster A: each sees >= 4 (min_samples 4)
    b = [0.38, 0.43, 0.48, 0.53]  # cluster B
    border = [0.19]  # sees 0.0, itself, 0.38: 3 < 4, within eps of a core of each cluster
    noise = [5.0 + k for k in range(4)] if pad else []
    return a, b, border, noise


@pytest.mark.unit
@pytest.mark.parametrize("pad", [False, True])  # n = 9 (brute) and n = 13 (KD-tree)
def test_border_point_between_two_clusters(pad):
    a, b, border, noise = _bridge(pad)
    # A listed first: A is cluster 0 and claims the border point.
    x = np.array(a + border + b + noise)
    lab = assert_same(x, EPS, 4)
    assert list(lab[:9]) == [0] * 5 + [1] * 4
    # B listed first: B is cluster 0 and claims it.
    x = np.array(b + border + a + noise)
    lab = assert_same(x, EPS, 4)
    assert list(lab[:9]) == [0] * 5 + [1] * 4
    # Border point first in index order: still not core; discovery order set by the cores.
    x = np.array(border + b[::-1] + noise + a)
    lab = assert_same(x, EPS, 4)
    assert lab[0] == 0 and set(lab[1:5]) == {0}
    # Any order: same as sklearn.
    rng = np.random.default_rng(3)
    base = np.array(a + border + b + noise)
    for _ in range(40):
        assert_same(base[rng.permutation(base.size)], EPS, 4)
        assert_same(base[rng.permutation(base.size)], EPS, 4.0, np.ones(base.size))


@pytest.mark.unit
def test_cluster_numbering_follows_first_core_index():
    # Index 0 is a border point of cluster P, but Q has the first *core* point: Q is 0.
    p = [1.32, 1.36, 1.40, 1.44, 1.48]
    x = np.array([1.62] + [0.0] * 5 + p + [9.0, 9.5])
    lab = assert_same(x, EPS, 5)
    assert list(lab) == [1] + [0] * 5 + [1] * 5 + [-1, -1]
    # Core points 3.0 (index 0) and the pair 0.0 / 0.12: numbering by first core index.
    x = np.array([3.0, 0.0, 0.0, 0.0, 3.0, 3.0, 3.0, 1.5, 0.12] + [9.0] * 3)
    lab = assert_same(x, EPS, 4)
    assert list(lab) == [0, 1, 1, 1, 0, 0, 0, -1, 1, -1, -1, -1]


@pytest.mark.unit
def test_ties_at_exactly_eps_kd_tree_regime():
    # fl(0.2 - 0.0) = 0.2 and fl(0.3 - 0.1) = 0.19999999999999998: neighbours (inclusive).
    # fl(0.8 - 0.6) = 0.20000000000000007: not neighbours, although 0.6 + 0.2 == 0.8 in
    # float64, so a plain searchsorted(x, x + eps) would wrongly join them.
    for lo, hi, joined in [
        (0.0, 0.2, True),
        (0.1, 0.3, True),
        (0.6, 0.8, False),
        (0.7, 0.9, False),
        (-0.9, -0.7, False),
        (2.0, 2.2, False),
    ]:
        x = np.array([lo] * 6 + [hi] * 6)
        want = np.zeros(12, dtype=np.intp) if joined else np.full(12, -1)
        assert np.array_equal(assert_same(x, EPS, 7), want), (lo, hi)
    # grids spelled in different ways
    for x in (
        np.array([0.0, 0.2, 0.4, 0.6, 0.8, 1.0] * 3),
        np.arange(-30, 30) * 0.1,
        np.round(np.arange(-30, 30) * 0.1, 1),
        np.arange(0, 40) * 0.05,
    ):
        for ms in range(1, 12):
            assert_same(x, EPS, ms)
            assert_same(x[::-1], EPS, float(ms) - 0.5)


@pytest.mark.unit
def test_ties_brute_force_regime_small_n():
    # sklearn uses brute force for n <= 11 with d^2 = (a^2 - 2ab) + b^2, which rounds
    # differently: -2.0 and -1.8 are neighbours for the KD-tree but not for brute force.
    assert np.array_equal(assert_same(np.array([-2.0] * 3 + [-1.8] * 3), EPS, 4), np.full(6, -1))
    assert np.array_equal(assert_same(np.array([-2.0] * 6 + [-1.8] * 6), EPS, 7), np.zeros(12))
    rng = np.random.default_rng(11)
    grid = np.round(np.arange(-60, 26) * 0.05, 2)
    for _ in range(300):
        n = int(rng.integers(1, 13))
        centre = rng.choice(grid)
        x = centre + rng.integers(-6, 7, n) * 0.05
        w = None
        if rng.random() < 0.5:
            w = rng.integers(0, 3, n).astype(float) + (rng.random() < 0.5) * 0.1
            if not w.any():
                w[0] = 1.0
        ms = int(rng.integers(1, 6)) if rng.random() < 0.5 else float(rng.uniform(0.5, 5))
        assert_same(x, EPS, ms, w)


@pytest.mark.unit
def test_float_min_samples():
    rng = np.random.default_rng(5)
    x = np.round(_values(rng, 2000, "mixture"), 1)
    assert_same(x, EPS, 100.0)
    assert_same(x, EPS, 100)
    assert np.array_equal(dbscan_1d(x, EPS, 100.0), dbscan_1d(x, EPS, 100))
    assert_same(x, EPS, 0.05 * 1234)  # 61.7: count >= 61.7 means count >= 62
    assert np.array_equal(dbscan_1d(x, EPS, 61.7), dbscan_1d(x, EPS, 62))
    assert_same(x, EPS, 0.5)  # below 1: every point is core


@pytest.mark.unit
def test_zero_and_negative_weights():
    rng = np.random.default_rng(9)
    for _ in range(60):
        n = int(rng.integers(12, 400))
        x = _values(rng, n, "grid01")
        w = rng.integers(0, 3, n).astype(float)
        w[: n // 2] = 0.0
        w[-1] = 1.0
        assert_same(x, EPS, float(rng.integers(1, 30)), w)
        w2 = rng.integers(-1, 4, n) * 0.5  # negative weights can stop a point being core
        w2[-1] = 1.0
        assert_same(x, EPS, float(rng.integers(1, 30)) * 0.5, w2)
    # A zero-weight point is core if its neighbours carry the weight.
    x = np.array([0.0] * 12)
    w = np.array([0.0] + [1.0] * 11)
    assert np.array_equal(assert_same(x, EPS, 11.0, w), np.zeros(12))
    # sklearn refuses all-zero weights; so does dbscan_1d.
    with pytest.raises(ValueError):
        dbscan_1d_sklearn(x, EPS, 1, np.zeros(12))
    with pytest.raises(ValueError):
        dbscan_1d(x, EPS, 1, np.zeros(12))


@pytest.mark.unit
def test_equal_non_dyadic_weights_ties_at_threshold():
    # weights 1/n and min_samples 0.05: a neighbourhood of exactly 5% of the points sums to
    # a value within an ulp of 0.05, decided by how np.sum rounds; must agree with sklearn.
    rng = np.random.default_rng(13)
    hits = 0
    for n in (200, 500, 1000, 2000):
        for _ in range(2):
            x = np.round(_values(rng, n, "mixture"), 1)
            w = np.full(n, 1.0 / n)
            for k in np.unique(rng.integers(int(0.03 * n), int(0.08 * n), 8)):
                ms = int(k) * (1.0 / n)
                lab = assert_same(x, EPS, ms, w)
                hits += int(lab.max() >= 0)
            assert_same(x, EPS, 0.1 * 7, np.full(n, 0.1))
    assert hits > 0


@pytest.mark.unit
def test_mixed_non_dyadic_weights_ties_at_threshold():
    # min_samples set to a neighbourhood weight exactly as sklearn sums it: the decision
    # then hinges on the last bit, i.e. on the order sklearn's KD-tree adds the weights.
    from sklearn.neighbors import NearestNeighbors

    rng = np.random.default_rng(17)
    for _ in range(15):
        n = int(rng.integers(12, 500))
        x = _values(rng, n, ["grid01", "grid_round", "continuous"][int(rng.integers(3))])
        w = rng.choice([0.1, 0.2, 0.7, 0.3], n) if rng.random() < 0.7 else rng.uniform(0, 1, n)
        nb = NearestNeighbors(radius=EPS).fit(x.reshape(-1, 1))
        neigh = nb.radius_neighbors(x.reshape(-1, 1), return_distance=False)
        for i in rng.integers(0, n, 3):
            assert_same(x, EPS, float(np.sum(w[neigh[i]])), w)


@pytest.mark.unit
def test_scalar_weight_and_shapes():
    x = np.round(np.random.default_rng(1).normal(0, 0.5, 100), 1)
    assert_same(x, EPS, 3.0, 0.5)
    assert np.array_equal(dbscan_1d(x.reshape(-1, 1), EPS, 5), dbscan_1d(x, EPS, 5))
    assert np.array_equal(dbscan_1d(list(x), EPS, 5), dbscan_1d(x, EPS, 5))
    assert np.array_equal(dbscan_1d(x, EPS, 5), dbscan_1d(x, EPS, 5, np.ones(100)))


@pytest.mark.unit
def test_invalid_input():
    x = np.zeros(20)
    with pytest.raises(ValueError):
        dbscan_1d(x, 0.0, 5)
    with pytest.raises(ValueError):
        dbscan_1d(np.array([0.0, np.nan] * 10), EPS, 5)
    with pytest.raises(ValueError):
        dbscan_1d(x, EPS, 5, np.ones(19))
    with pytest.raises(ValueError):
        dbscan_1d(np.zeros((4, 2)), EPS, 5)


# ----------------------------------------------------------------- ascending fast path


def _general_path(x, eps, min_samples) -> np.ndarray:
    """dbscan_1d with the fast paths (ascending, and sorted for any order) switched off (the
    pre-existing implementation)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(dbscan1d_module, "_dbscan_ascending", lambda *args: None)
        mp.setattr(dbscan1d_module, "_dbscan_sorted", lambda *args: None)
        return dbscan_1d(x, eps, min_samples)


def _fast_path(x, eps, min_samples):
    """The fast path alone: its labels."""
    x = np.asarray(x, dtype=np.float64)
    assert x.size > 11 and np.all(x[1:] >= x[:-1])
    return dbscan1d_module._dbscan_ascending(x, float(eps), float(min_samples))


def _resampled(rng: np.random.Generator, n: int, kind: str) -> np.ndarray:
    """Ascending samples with many exact duplicates, as resampling produces them."""
    m = int(rng.integers(1, n + 1))
    if kind == "continuous":  # bireach-like: two modes plus a uniform share, in [-8, 2]
        pick = rng.random(m)
        vals = np.where(pick < 0.45, rng.normal(-3.0, 0.4, m), rng.normal(0.5, 0.3, m))
        vals = np.where(pick > 0.9, rng.uniform(-8.0, 2.0, m), np.clip(vals, -8.0, 2.0))
    elif kind == "grid01":  # multiples of 0.1 (pairs exactly 0.2 apart, as float or not)
        vals = rng.integers(-40, 11, m) * 0.1
    elif kind == "grid02":
        vals = rng.integers(-20, 6, m) * 0.2
    elif kind == "round1":
        vals = np.round(rng.uniform(-4.0, 2.0, m), 1)
    elif kind == "sparse":  # gaps around eps: many small clusters and noise
        vals = np.cumsum(rng.exponential(rng.uniform(0.05, 0.4), m)) - 4.0
    else:
        raise ValueError(kind)
    return np.sort(vals[rng.integers(0, m, n)])


def _near_ties(rng: np.random.Generator, n: int, eps: float) -> np.ndarray:
    """Points a few dozen ulps (of max|x|) either side of x_k + eps, also at larger magnitudes.

    With only a few such points, some inputs stay clear of the ulps the fast path cannot
    certify (it then decides them, margin and all) and others do not (it defers).
    """
    scale = float(rng.choice([1.0, 1.0, 10.0, 1000.0, 1e6]))
    vals = rng.uniform(-4.0, 2.0, max(1, n // 2)) * scale
    n_near = int(rng.integers(1, 4))
    base = rng.choice(vals, n_near)
    if rng.random() < 0.3:
        base = np.round(base / eps) * eps  # integer multiples of eps: the sum may be exact
    near = base + eps
    # steps of about an ulp of max|x|, the unit of the fast path's margin
    ulp = np.spacing(np.abs(np.concatenate((vals, near))).max())
    near = near + rng.integers(-40, 41, n_near) * ulp
    vals = np.concatenate((vals, base, near, near, base + 2.0 * eps))
    return np.sort(vals[rng.integers(0, vals.size, n)])


def _exact_count(x: np.ndarray, i: int, eps: float) -> int:
    """Neighbour count of x[i] under sklearn's KD-tree test (itself included)."""
    return int(np.count_nonzero((x - x[i]) ** 2 <= eps * eps))


def _random_min_samples(rng: np.random.Generator, x: np.ndarray, eps: float):
    n = x.size
    r = rng.random()
    if r < 0.4:  # exactly a neighbour count (the >= boundary), as int, float, or just off it
        c = _exact_count(x, int(rng.integers(n)), eps)
        return [c, float(c), c + 0.5, c - 0.5, c + 1e-9][int(rng.integers(5))]
    if r < 0.6:
        return 0.05 * n  # bireach's min_fraction * N
    if r < 0.8:
        return float(rng.integers(1, max(2, n // 4)))
    return float(rng.choice([0.3, 1.0, 2.0, 2.5, n, n + 0.5]))


FAST_KINDS = ["continuous", "grid01", "grid02", "round1", "sparse", "near_ties"]


@pytest.mark.unit
@pytest.mark.parametrize("kind", FAST_KINDS)
def test_ascending_fast_path_matches_general_path_and_sklearn(kind):
    rng = np.random.default_rng(300 + FAST_KINDS.index(kind))
    decided = 0
    for trial in range(400):
        n = int(rng.integers(1, 3001)) if trial % 3 else int(rng.integers(1, 200))
        eps = float(rng.choice([0.2, 0.2, 0.1, 0.05, 0.25, 0.3, 1.0]))
        if kind == "near_ties":
            x = _near_ties(rng, n, eps)
        else:
            x = _resampled(rng, n, kind)
        ms = _random_min_samples(rng, x, eps)
        got = dbscan_1d(x, eps, ms)
        want = _general_path(x, eps, ms)
        assert got.dtype == want.dtype == np.intp
        assert np.array_equal(got, want), (kind, n, eps, ms)
        if n > 11:
            decided += 1
            assert np.array_equal(_fast_path(x, eps, ms), want), (kind, n, eps, ms)
        if trial % 5 == 0:  # sklearn is the reference, but slow: a share of the cases
            assert_same(x, eps, ms)
    assert decided > 200  # the fast path met many inputs of this kind


@pytest.mark.unit
def test_ascending_fast_path_on_bireach_input():
    from sumo_bireach.planners.shared.particles import resample, sample_actions

    rng = np.random.default_rng(0)
    a = sample_actions(rng, None, 2000, 0.3, 0.1, -8.0, 2.0)
    for step in range(12):
        w = np.exp(-((a - 0.5 + 0.3 * np.sin(step)) ** 2) / 2.0)
        res = np.sort(a[resample(rng, w, 2000)])
        assert np.unique(res).size < res.size  # duplicates, as in the planner
        fast = _fast_path(res, 0.2, 0.05 * 2000)
        assert fast is not None
        assert np.array_equal(fast, _general_path(res, 0.2, 0.05 * 2000))
        if step % 4 == 0:
            assert np.array_equal(assert_same(res, 0.2, 100.0), fast)
        a = sample_actions(rng, res, 2000, 0.3, 0.1, -8.0, 2.0)


@pytest.mark.unit
def test_within_bound_is_the_largest_passing_difference():
    from sumo_bireach.planners.shared.dbscan1d import within_bound

    rng = np.random.default_rng(5)
    eps = np.r_[0.2, 0.1, 1.0, 3.0, 1e-160, 1e-170, 1e-200, 5e-324, 1e150, 1.3e154,
                rng.uniform(0.0, 2.0, 300), 10.0 ** rng.uniform(-300, 300, 300)]
    for e in eps:
        with np.errstate(over="ignore"):  # eps² of 1e150 and beyond overflows, on purpose
            r2 = e * e
        d = within_bound(r2)
        if r2 == np.inf:
            assert d == np.inf, e
            continue
        assert d * d <= r2 and not np.nextafter(d, np.inf) ** 2 <= r2, e
    assert within_bound(0.0) > 0.0  # squares of tiny differences underflow to 0
    assert within_bound(np.inf) == np.inf  # 1e200**2 overflows: every difference passes


@pytest.mark.unit
def test_neighbour_ranges_match_the_pairwise_definition():
    from sumo_bireach.planners.shared.dbscan1d import neighbour_ranges

    rng = np.random.default_rng(6)
    cases = [
        (np.array([0.0, 0.2, 0.4, 0.6, 0.8, 1.0]), 0.2),  # ties at exactly eps, both ways
        (np.array([0.1, 0.3, 0.3, 0.5]), 0.2),
        (np.sort(rng.choice(np.arange(40) * 0.1, 300)), 0.2),  # duplicates and ties
        (np.sort(rng.normal(0.0, 1.0, 1000)), 0.2),
        (np.sort(rng.uniform(0.0, 1.0, 200)) * 1e15, 0.2),  # eps below an ulp
        (np.sort(rng.uniform(-1.0, 1.0, 200)) * 1e-158, 1e-160),  # eps**2 subnormal
        (np.sort(rng.uniform(-1.0, 1.0, 200)) * 1e-300, 1e-200),  # eps**2 is 0
        (np.array([-1e308, -1.0, 0.0, 1e308]), 1e200),  # eps**2 and differences overflow
        (np.array([-1e308, 1e308]), 1e154),
        (np.array([-0.0, 0.0, -0.0, 0.5]), 0.5),
        (np.array([3.0]), 0.2),
        (np.zeros(0), 0.2),
    ]
    for x, eps in cases:
        lo, hi = neighbour_ranges(x, eps)
        with np.errstate(over="ignore", invalid="ignore"):
            near = (x[None, :] - x[:, None]) ** 2 <= eps * eps  # near[k, j]
        for k in range(len(x)):
            j = np.flatnonzero(near[k])
            assert lo[k] == j[0] and hi[k] == j[-1] + 1 and len(j) == hi[k] - lo[k], (eps, k)


@pytest.mark.unit
def test_ascending_fast_path_edge_cases():
    rng = np.random.default_rng(21)
    # one cluster, everything core; and min_samples above the largest count: all noise
    x = np.sort(rng.uniform(0.4, 0.6, 500))
    assert np.array_equal(_fast_path(x, EPS, 100.0), np.zeros(500, dtype=np.intp))
    assert np.array_equal(_fast_path(x, EPS, 500.5), np.full(500, -1))
    assert np.array_equal(_fast_path(x, EPS, float("nan")), _general_path(x, EPS, float("nan")))
    # a border point between two clusters goes to the left one; gaps make noise
    a, b, border, noise = _bridge(pad=True)
    x = np.sort(np.array(a + border + b + noise))
    assert np.array_equal(_fast_path(x, EPS, 4), assert_same(x, EPS, 4))
    # many clusters, and magnitudes where eps is a few ulps: decided, and exact
    x = np.repeat(np.arange(100) * 0.5, 3)
    assert np.array_equal(_fast_path(x, EPS, 2), np.repeat(np.arange(100), 3))
    assert np.array_equal(assert_same(x, EPS, 2), np.repeat(np.arange(100), 3))
    x = np.sort(rng.uniform(0.0, 1.0, 200)) * 1e15
    assert np.array_equal(_fast_path(x, EPS, 2), assert_same(x, EPS, 2))
    # -0.0 and 0.0 are equal values
    x = np.array([-0.5] * 6 + [-0.0, 0.0] * 5 + [0.2] * 3)
    assert_same(x, EPS, 5)
    # non-finite input is rejected even when it looks ascending
    for bad in (
        np.r_[np.arange(20) * 0.1, np.inf],
        np.r_[-np.inf, np.arange(20) * 0.1],
        np.r_[np.arange(10) * 0.1, np.nan, np.arange(10, 20) * 0.1],
        np.r_[np.arange(20) * 0.1, np.nan],
        np.r_[np.nan, np.arange(20) * 0.1],
    ):
        with pytest.raises(ValueError, match="finite"):
            dbscan_1d(bad, EPS, 3)


@pytest.mark.unit
@pytest.mark.parametrize("kind", FAST_KINDS)
def test_sorted_path_on_shuffled_input_matches_general_path_and_sklearn(kind):
    """Input in any order (occluded-particles' resampled actions) is sorted and labelled on the
    ascending path, its clusters renumbered by their first core point's index: the same labels
    as the general path (and sklearn), border points between two clusters included."""
    rng = np.random.default_rng(500 + FAST_KINDS.index(kind))
    decided = 0
    for trial in range(300):
        n = int(rng.integers(12, 3001)) if trial % 3 else int(rng.integers(12, 200))
        eps = float(rng.choice([0.2, 0.2, 0.1, 0.05, 0.25, 0.3, 1.0]))
        x = _near_ties(rng, n, eps) if kind == "near_ties" else _resampled(rng, n, kind)
        x = x[rng.permutation(n)] if trial % 4 else x[::-1].copy()  # descending, too
        if not (x[1:] < x[:-1]).any():
            continue  # ascending after all: not this path
        ms = _random_min_samples(rng, x, eps)
        want = _general_path(x, eps, ms)
        sorted_path = dbscan1d_module._dbscan_sorted(x, eps, float(ms))
        decided += 1
        assert sorted_path.dtype == np.intp
        assert np.array_equal(sorted_path, want), (kind, n, eps, ms)
        assert np.array_equal(dbscan_1d(x, eps, ms), want)
        if trial % 10 == 0:
            assert_same(x, eps, ms)
    assert decided > 200


@pytest.mark.unit
@pytest.mark.parametrize("right_first", [False, True])
def test_sorted_path_gives_a_shared_border_point_the_smaller_label(right_first):
    """Cluster B (right of A) listed first is cluster 0: the border point between them is
    then B's, not A's as in sorted order."""
    a, b, border, noise = _bridge(pad=True)
    x = np.array((b + border + a + noise) if right_first else (a + border + b + noise))
    got = dbscan1d_module._dbscan_sorted(x, EPS, 4.0)
    assert got is not None
    assert np.array_equal(got, assert_same(x, EPS, 4))
    i_border = len(b) if right_first else len(a)
    assert got[i_border] == 0  # the cluster listed first claims it
