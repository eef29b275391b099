"""The particle machinery shared by bireach and occluded-particles, against independent oracles."""

from __future__ import annotations

import numpy as np
import pytest
from filter_oracles import frs_numpy, select_numpy, transition_numpy

from sumo_bireach.config import Clusterer
from sumo_bireach.planners.shared.dbscan1d import dbscan_1d, dbscan_1d_sklearn
from sumo_bireach.planners.shared.particles import (
    combined_weight,
    desired_weight,
    frs_const_accel,
    resample,
    resample_select,
    resampled_labels,
    sample_actions,
    select_action,
    weigh_and_resample,
)

pytestmark = pytest.mark.unit

A_MIN, A_MAX, V_MAX = -6.0, 2.5, 12.0


def _integrate(s0: float, v0: float, a: float, T: float, v_max: float, dt: float = 1e-4):
    """Fine-step integration of s' = v, v' = a with v clipped to [0, v_max] (trapezoidal)."""
    s, v = s0, v0
    n = int(np.ceil(T / dt))
    h = T / n if n else 0.0
    for _ in range(n):
        v_new = min(max(v + a * h, 0.0), v_max)
        s += 0.5 * (v + v_new) * h
        v = v_new
    return s, v


def test_frs_matches_fine_step_integration_with_stop_and_speed_limit():
    rng = np.random.default_rng(3)
    cases = [(0.0, 3.0, -6.0, 1.5), (10.0, 0.5, -2.0, 1.5),  # stops within the horizon
             (0.0, 11.0, 2.5, 1.5), (5.0, 12.0, 1.0, 1.0),  # hits / stays at v_max
             (0.0, 0.0, -3.0, 1.0), (0.0, 4.0, 0.0, 1.5), (1.0, 2.0, 1.0, 0.0)]
    for _ in range(25):
        cases.append((float(rng.uniform(0, 100)), float(rng.uniform(0, V_MAX)),
                      float(rng.uniform(A_MIN, A_MAX)), float(rng.uniform(0, 3.0))))
    s0, v0, a, T = (np.array(c) for c in zip(*cases, strict=True))
    s, v = frs_const_accel(s0, v0, a, T, V_MAX)
    for i, c in enumerate(cases):
        s_ref, v_ref = _integrate(*c, V_MAX)
        assert s[i] == pytest.approx(s_ref, abs=2e-3), c
        assert v[i] == pytest.approx(v_ref, abs=1e-6), c
    # a stopped vehicle stays where it stopped (no rolling backwards)
    s_far, v_far = frs_const_accel(0.0, 3.0, -6.0, 10.0, V_MAX)
    assert float(s_far) == pytest.approx(0.75) and float(v_far) == 0.0


def test_frs_broadcasts_particles_against_time_grids():
    s0 = np.zeros((3, 1))
    v0 = np.full((3, 1), 5.0)
    a = np.array([[-2.0], [0.0], [2.0]])
    t = np.array([0.0, 1.0, 3.0])
    s, v = frs_const_accel(s0, v0, a, t, V_MAX)
    assert s.shape == v.shape == (3, 3)
    np.testing.assert_allclose(s, [[0.0, 4.0, 6.25], [0.0, 5.0, 15.0], [0.0, 6.0, 24.0]])
    np.testing.assert_allclose(v, [[5.0, 3.0, 0.0], [5.0, 5.0, 5.0], [5.0, 7.0, 11.0]])


def test_first_step_actions_are_uniform_over_the_action_space():
    a = sample_actions(np.random.default_rng(0), None, 20000, 0.3, 0.1, A_MIN, A_MAX)
    assert a.min() >= A_MIN and a.max() <= A_MAX
    hist, _ = np.histogram(a, bins=17, range=(A_MIN, A_MAX))
    assert hist.min() > 0.9 * len(a) / 17 and hist.max() < 1.1 * len(a) / 17


def test_transition_is_previous_actions_plus_noise_with_a_uniform_share():
    rng = np.random.default_rng(1)
    n = 20000
    prev = np.full(n, -1.0)
    a = sample_actions(rng, prev, n, 0.3, 0.1, A_MIN, A_MAX)
    far = np.abs(a + 1.0) > 1.5  # practically only the uniform draws land this far away
    uniform_share_far = 0.1 * (1.0 - 3.0 / (A_MAX - A_MIN))
    assert far.mean() == pytest.approx(uniform_share_far, abs=0.01)
    near = a[np.abs(a + 1.0) < 1.2]
    assert near.std() == pytest.approx(0.3, rel=0.1)  # (diluted a little by uniform draws)
    # without noise and uniform draws the previous set comes back unchanged
    prev = rng.uniform(A_MIN, A_MAX, 500)
    same = sample_actions(rng, prev, 500, 0.0, 0.0, A_MIN, A_MAX)
    np.testing.assert_allclose(np.sort(same), np.sort(prev), atol=1e-12)
    # a previous set of another size is thinned or replicated, never out of bounds
    assert sample_actions(rng, prev, 2000, 0.3, 0.1, A_MIN, A_MAX).shape == (2000,)


def test_transition_stays_in_bounds_without_piling_up_at_them():
    rng = np.random.default_rng(2)
    prev = np.full(5000, A_MIN)
    a = sample_actions(rng, prev, 5000, 0.3, 0.1, A_MIN, A_MAX)
    assert a.min() >= A_MIN and a.max() <= A_MAX
    assert np.count_nonzero(a == A_MIN) == 0  # reflected, so no atom for DBSCAN to find


def test_desired_weight_is_eq_11():
    a = np.array([-6.0, -1.0, 0.0, 0.5, 2.5])
    np.testing.assert_allclose(desired_weight(a, 0.5, 1.0), np.exp(-((0.5 - a) ** 2) / 2.0))
    np.testing.assert_allclose(desired_weight(a, 0.5, 2.0), np.exp(-((0.5 - a) ** 2) / 8.0))
    # the compiled exponent is the numpy expression's, bit for bit
    x = np.random.default_rng(3).uniform(A_MIN - 1.0, A_MAX + 1.0, 5000)
    for u_d, sigma in ((0.5, 0.3), (-2.7, 1.7), (1e-3, 0.05)):
        d = (x - u_d) * (1.0 / sigma)
        d *= d
        d *= -0.5
        assert desired_weight(x, u_d, sigma).tobytes() == np.exp(d).tobytes()


def test_combined_weight_is_eq_12():
    w_d = np.array([0.2, 1.0, 0.5, 0.9])
    # no risk anywhere: proportional to w_d
    w = combined_weight(np.ones(4), w_d, 1e-4)
    np.testing.assert_allclose(w / w.sum(), w_d / w_d.sum())
    w_s = np.array([1.0, 0.3, 0.0, 1.0])
    expected = w_s * (1e-4 * w_d + (1 - 1e-4) * (1 - 0.0))
    np.testing.assert_allclose(combined_weight(w_s, w_d, 1e-4), expected)
    # with some risk, the safe particle outweighs the desired but risky one
    w = combined_weight(np.array([1.0, 0.5]), np.array([1e-6, 1.0]), 1e-4)
    assert w[0] > 1.9 * w[1]


def test_systematic_resampling_copies_in_proportion():
    rng = np.random.default_rng(4)
    w = rng.random(50) ** 3
    n = 1000
    idx = resample(rng, w, n)
    assert idx.shape == (n,) and np.all(np.diff(idx) >= 0)
    counts = np.bincount(idx, minlength=50)
    expected = n * w / w.sum()
    assert np.all(counts >= np.floor(expected) - 1e-9) and np.all(counts <= np.ceil(expected))
    # zero weights are never drawn; NaN and negative count as zero
    w2 = np.array([0.0, 1.0, np.nan, 3.0, -1.0])
    counts2 = np.bincount(resample(rng, w2, 400), minlength=5)
    assert counts2[[0, 2, 4]].sum() == 0 and counts2[1] == 100 and counts2[3] == 300


def test_resampling_all_zero_weights_keeps_every_particle():
    idx = resample(np.random.default_rng(5), np.zeros(30), 30)
    np.testing.assert_array_equal(idx, np.arange(30))


def _random_actions(rng, kind: int, n: int) -> np.ndarray:
    if kind == 0:
        return rng.normal(-1.0, 0.6, n)
    if kind == 1:  # two modes and a clipped atom
        x = np.concatenate([rng.normal(-4.0, 0.2, n // 3), rng.normal(1.0, 0.3, n - n // 3)])
        return np.clip(x, A_MIN, A_MAX)
    if kind == 2:  # on a 0.1 grid: distances exactly at eps in decimal, not in binary
        return rng.choice(np.arange(-60, 26) / 10.0, n)
    return rng.uniform(A_MIN, A_MAX, n)


def test_fast_and_sklearn_clusterers_select_identically():
    rng = np.random.default_rng(6)
    for trial in range(30):
        n = int(rng.integers(20, 600))
        x = _random_actions(rng, trial % 4, n)
        if trial % 2:
            x = np.sort(x)  # bireach's resampled actions arrive sorted (the fast path)
        for frac in (0.05, 0.02):
            fast = select_action(x, 0.2, frac, Clusterer.FAST, True, 0.7, A_MIN)
            ref = select_action(x, 0.2, frac, Clusterer.SKLEARN, True, 0.7, A_MIN)
            assert fast[0] == ref[0]
            np.testing.assert_array_equal(fast[1], ref[1])


def test_sorted_fast_path_equals_sklearn_on_ties_and_duplicates():
    rng = np.random.default_rng(7)
    for trial in range(80):
        n = int(rng.integers(12, 300))
        x = np.sort(_random_actions(rng, trial % 4, n))
        for eps, ms in ((0.2, 0.05 * n), (0.1, 3.0), (0.3, 10)):
            np.testing.assert_array_equal(dbscan_1d(x, eps, ms),
                                          dbscan_1d_sklearn(x, eps, ms))


def test_selection_takes_the_most_decelerating_cluster_and_its_mean():
    rng = np.random.default_rng(8)
    brake = rng.normal(-3.0, 0.05, 300)
    go = rng.normal(1.0, 0.05, 700)
    cmd, labels = select_action(np.concatenate([go, brake]), 0.2, 0.05, "fast", True, 1.0, A_MIN)
    assert cmd == pytest.approx(brake.mean())
    assert len(set(labels[labels >= 0])) == 2


def test_selection_without_cluster_brakes_only_when_at_risk():
    x = np.linspace(A_MIN, A_MAX, 40)  # 0.22 apart: nobody has 5 % of N within ±0.2
    assert select_action(x, 0.2, 0.05, "fast", True, 0.7, A_MIN)[0] == A_MIN
    cmd, labels = select_action(x, 0.2, 0.05, "fast", False, 0.7, A_MIN)
    assert cmd == 0.7 and np.all(labels == -1)


@pytest.mark.unit
def test_frs_broadcasts_a_scalar_acceleration_against_column_states():
    s, v = frs_const_accel(np.zeros((3, 1)), np.ones((3, 1)), -6.0, np.arange(4.0)[None, :], 12.0)
    assert s.shape == v.shape == (3, 4)
    np.testing.assert_allclose(s[:, -1], 1.0 / 12.0)  # stops after 1/6 s, 1/12 m
    np.testing.assert_allclose(v[:, 1:], 0.0)


# --- the compiled loops against the numpy code they replaced (bit for bit) -------------------


def _same(x, y) -> bool:
    x, y = np.asarray(x), np.asarray(y)
    return x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes()


def test_compiled_frs_equals_the_numpy_formula_bit_for_bit():
    """Broadcast shapes, scalars, a = 0 and -0, speeds outside [0, v_max], stops and the
    speed limit within the horizon: the same bytes (so zeros keep their signs too)."""
    rng = np.random.default_rng(7)
    for k in range(60):
        c, m = int(rng.integers(1, 40)), int(rng.integers(1, 250))
        s0 = rng.uniform(-50.0, 200.0, (c, 1))
        v0 = rng.uniform(-1.0, V_MAX + 2.0, (c, 1))
        if k % 2:
            a = rng.choice([0.0, -0.0, A_MIN, A_MAX, 1e-300, -1e-300], (c, 1))
        else:
            a = rng.uniform(A_MIN, A_MAX, (c, 1))
        t = np.arange(m) * 0.05
        for args in ((s0, v0, a, t[None, :], V_MAX), (1.5, 3.0, a, t[None, :], V_MAX),
                     (s0[:, 0], v0[:, 0], a[:, 0], 0.1, V_MAX), (0.0, -0.0, -0.0, 0.0, V_MAX),
                     (s0, v0, -6.0, np.maximum(t - 0.1, 0.0)[None, :], V_MAX)):
            got, want = frs_const_accel(*args), frs_numpy(*args)
            assert _same(got[0], want[0]) and _same(got[1], want[1])


@pytest.mark.parametrize("n_prev, uniform_fraction", [(500, 0.1), (300, 0.1), (800, 0.25),
                                                      (500, 0.0), (500, 1.0)])
def test_transition_equals_the_numpy_arithmetic_bit_for_bit(n_prev, uniform_fraction):
    """Same draws, same order, same values: kept, thinned and replicated previous sets, with
    none, some or only uniform draws, and previous actions at and beyond the bounds."""
    prev = np.random.default_rng(8).uniform(A_MIN - 1.0, A_MAX + 1.0, n_prev)
    prev[:3] = A_MIN, A_MAX, 0.0
    for seed in range(5):
        got = sample_actions(np.random.default_rng(seed), prev, 500, 0.4, uniform_fraction,
                             A_MIN, A_MAX)
        want = transition_numpy(np.random.default_rng(seed), prev, 500, 0.4,
                                 uniform_fraction, A_MIN, A_MAX)
        assert _same(got, want)


def _chain_numpy(a, w_s, w_d, eps, u, dbscan_eps, min_fraction, u_d):
    """combined_weight, resample (its draw u), the sort and select_action: resample_select's
    oracle."""
    class _Draw:  # a generator whose one draw is u
        def random(self):
            return u

    risk = 1.0 - float(w_s.min())
    w = combined_weight(w_s, w_d, eps)
    resampled = np.sort(a[resample(_Draw(), w, len(a))])
    accel, labels = select_numpy(resampled, dbscan_eps, min_fraction, Clusterer.FAST,
                                 risk > 0.0, u_d, A_MIN)
    return w, resampled, labels, accel


@pytest.mark.parametrize("case", ["no risk", "risk", "concentrated", "all zero", "nan and negative",
                                  "no core point", "duplicates"])
def test_resample_select_equals_the_numpy_chain_bit_for_bit(case):
    rng = np.random.default_rng(9)
    n = 2000
    for _ in range(10):
        a = rng.uniform(A_MIN, A_MAX, n)
        w_s = np.ones(n)
        min_fraction = 0.05
        if case in ("risk", "nan and negative", "no core point"):
            w_s = np.where(rng.random(n) < 0.4, rng.random(n), 1.0)
        if case == "concentrated":
            w_s = np.where(np.abs(a + 2.0) < 0.3, 1.0, 1e-9 * rng.random(n))
        if case == "all zero":
            w_s = np.zeros(n)
        if case == "no core point":
            min_fraction = 1.5  # more than N: every point is noise
        if case == "duplicates":
            a = rng.choice(rng.uniform(A_MIN, A_MAX, 40), n)
        u_d = float(rng.uniform(-2.0, 1.0))
        w_d = desired_weight(a, u_d, 0.5)
        if case == "nan and negative":
            w_d[rng.integers(0, n, 5)] = np.nan
            w_s[rng.integers(0, n, 5)] = -0.5
        u = float(rng.random())
        eps = 1e-3
        with np.errstate(invalid="ignore"):
            want = _chain_numpy(a, w_s, w_d, eps, u, 0.2, min_fraction, u_d)
        got = resample_select(a, w_s, w_d, eps, 1.0 - float(w_s.min()), u, 0.2, min_fraction,
                              u_d, A_MIN)
        assert _same(got[0], want[0]) and _same(got[1], want[1]) and got[2] == want[3]
        # the labels, for the explanation only, from the resampled actions
        assert _same(resampled_labels(got[1], 0.2, min_fraction), want[2])


@pytest.mark.parametrize("case", ["no risk", "risk", "concentrated", "all zero", "nan and negative",
                                  "fewer than n"])
def test_weigh_and_resample_equals_combined_weight_and_resample(case):
    """occluded-particles' compiled weighing and resampling gives combined_weight's weights
    and the actions at resample's indices bit for bit, and takes the same one draw from the
    generator."""
    rng = np.random.default_rng(12)
    for _ in range(10):
        m = 2000 if case != "fewer than n" else int(rng.integers(20, 1500))
        n = 2000
        a = rng.uniform(A_MIN, A_MAX, m)
        w_s = np.ones(m)
        if case in ("risk", "nan and negative"):
            w_s = np.where(rng.random(m) < 0.4, rng.random(m), 1.0)
        if case == "concentrated":
            w_s = np.where(np.abs(a + 2.0) < 0.3, 1.0, 1e-9 * rng.random(m))
        if case == "all zero":
            w_s = np.zeros(m)
        w_d = desired_weight(a, float(rng.uniform(-2.0, 1.0)), 0.5)
        if case == "nan and negative":
            w_d[rng.integers(0, m, 5)] = np.nan
            w_s[rng.integers(0, m, 5)] = -0.5
        seed = int(rng.integers(1 << 30))
        want_rng, got_rng = np.random.default_rng(seed), np.random.default_rng(seed)
        with np.errstate(invalid="ignore"):
            want_w = combined_weight(w_s, w_d, 1e-3)
            want_idx = resample(want_rng, want_w, n)
        got_w, got_a = weigh_and_resample(got_rng, a, w_s, w_d, 1e-3, 1.0 - float(w_s.min()),
                                          n)
        assert _same(got_w, want_w)
        assert _same(got_a, a[want_idx])
        assert got_rng.random() == want_rng.random()  # the same draws taken


def _selection_case(rng, kind, m_low, shuffle_p):
    """Resampled actions as the planners select from (each particle's copies together, or
    shuffled with probability ``shuffle_p``): spread, clustered or tied, sometimes one
    survivor drawn m times; and DBSCAN's settings, some without any core point."""
    m = int(rng.integers(m_low, 2000))
    a = _random_actions(rng, kind, m)
    if rng.random() < 0.3:
        a = rng.choice(a[: max(1, m // 20)], m)  # ties between particles
    w = rng.random(m) ** float(rng.choice([1.0, 8.0, 40.0]))
    if rng.random() < 0.1:
        w = np.zeros(m)
        w[int(rng.integers(m))] = 1.0  # one particle drawn m times
    actions = a[resample(rng, w, m)]
    if rng.random() < shuffle_p:
        actions = rng.permutation(actions)
    eps = float(rng.choice([0.05, 0.2, 0.5]))
    min_fraction = float(rng.choice([0.01, 0.05, 0.2, 1.5]))
    return actions, eps, min_fraction, bool(rng.random() < 0.5)


@pytest.mark.parametrize("kind", range(4))
def test_select_command_is_select_actions_command(kind):
    """occluded-particles' selection without labels (numpy's sort, clusters as spans of values,
    means summed in index order) gives select_action's command bit for bit: on the inputs of
    the test below, on clusters sharing a border point (where it defers to select_action) and
    where it must decide itself most of the time."""
    from sumo_bireach.planners.shared.particles import _command_of_sorted, select_command

    rng = np.random.default_rng(20 + kind)
    decided = 0
    for case in range(40):
        actions, eps, min_fraction, any_risk = _selection_case(rng, kind, 12, 0.5)
        m = len(actions)
        want = select_action(actions, eps, min_fraction, Clusterer.FAST, any_risk, -0.3, A_MIN)
        got = select_command(actions, eps, min_fraction, Clusterer.FAST, any_risk, -0.3, A_MIN)
        assert got == want[0], case
        assert select_command(actions, eps, min_fraction, "sklearn", any_risk, -0.3,
                              A_MIN) == want[0]
        if min_fraction < 1.0:
            count = max(1, int(np.ceil(min_fraction * m)))
            decided += _command_of_sorted(actions, np.sort(actions), eps, count, 9.0)[0]
    assert decided > 20
    # a border point between two clusters: 0.35 (3 neighbours) is within 0.2 of the cores 0.19
    # and 0.51 (12 each); sklearn gives it the label of the cluster whose first core comes first
    # in index order
    left, right = [0.0] * 10 + [0.19], [0.51] + [0.7] * 10
    for x in (np.array(right + [0.35] + left), np.array(left + [0.35] + right),
              np.array([0.35] + right + left)):
        labels = dbscan_1d(x, 0.2, 6)
        assert sorted(set(labels)) == [0, 1]  # the border point is in one of two clusters
        assert not _command_of_sorted(x, np.sort(x), 0.2, 6, 9.0)[0]
        assert select_command(x, 0.2, 6 / len(x), Clusterer.FAST, False, 0.0, A_MIN) == \
            select_action(x, 0.2, 6 / len(x), Clusterer.FAST, False, 0.0, A_MIN)[0]
    # few actions (sklearn's brute-force regime), no core point, and non-finite actions
    x = np.array([0.5, 0.1, 0.12, 0.11, -3.0])
    assert select_command(x, 0.2, 0.5, Clusterer.FAST, False, 0.0, A_MIN) == \
        select_action(x, 0.2, 0.5, Clusterer.FAST, False, 0.0, A_MIN)[0]
    x = np.linspace(-5.0, 1.0, 50)
    assert select_command(x, 0.01, 0.1, Clusterer.FAST, True, 0.0, A_MIN) == A_MIN
    assert select_command(x, 0.01, 0.1, Clusterer.FAST, False, 0.25, A_MIN) == 0.25
    for bad in (np.r_[x, np.nan], np.r_[np.inf, x]):
        with pytest.raises(ValueError, match="finite"):
            select_command(bad, 0.2, 0.1, Clusterer.FAST, False, 0.0, A_MIN)


@pytest.mark.parametrize("kind", range(4))
def test_select_action_equals_its_numpy_formulation(kind):
    """The selection (dbscan_1d's labels, whose sorted path is one compiled pass after numpy's
    sort, then the lowest cluster mean in one compiled pass) gives the numpy formulation's
    command and labels (np.bincount's means; test_dbscan1d holds the labels to
    scikit-learn's), on actions in any order as occluded-particles' resampling leaves them
    (each particle's copies together) and ascending as bireach's: spread, clustered and tied
    actions, a single survivor, shuffled input and settings without any core point."""
    rng = np.random.default_rng(10 + kind)
    for _ in range(30):
        actions, eps, min_fraction, any_risk = _selection_case(rng, kind, 20, 0.3)
        for x in (actions, np.sort(actions)):
            want = select_numpy(x, eps, min_fraction, Clusterer.FAST, any_risk, -0.3, A_MIN)
            got = select_action(x, eps, min_fraction, Clusterer.FAST, any_risk, -0.3, A_MIN)
            assert got[0] == want[0]
            np.testing.assert_array_equal(got[1], want[1])
