"""The report's statistics: the exact McNemar test against closed forms, Wilson intervals, and
the coverage of the two-stage bootstrap on a population whose truth is known."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sumo_bireach.runner.analysis.stats import bootstrap_rates, mcnemar_exact, wilson

pytestmark = pytest.mark.unit


def test_mcnemar_exact_closed_forms():
    # 5 discordant pairs all one way: p = 2 * (1/2)^5
    assert mcnemar_exact(0, 5) == pytest.approx(2 / 32)
    assert mcnemar_exact(5, 0) == mcnemar_exact(0, 5)  # two-sided, symmetric
    # 1 against 9: p = 2 * (C(10,0) + C(10,1)) / 2^10
    assert mcnemar_exact(1, 9) == pytest.approx(2 * 11 / 1024)
    assert mcnemar_exact(3, 3) == 1.0 and mcnemar_exact(0, 0) == 1.0
    # 11 fixed, 1 new: the paired study of the issue quotes p = 0.006
    assert mcnemar_exact(11, 1) == pytest.approx(2 * 13 / 4096)
    assert round(mcnemar_exact(11, 1), 3) == 0.006


def test_mcnemar_exact_on_a_large_sweep():
    # a 44 400-run sweep pairs thousands of goal outcomes: 2.0**n overflows a float past n = 1023
    assert mcnemar_exact(1500, 1500) == 1.0
    # 600 against 0: p = 2 / 2^600, representable
    assert mcnemar_exact(0, 600) == pytest.approx(2.0 ** -599, rel=1e-12)
    assert mcnemar_exact(0, 2000) == 0.0  # below the smallest float, not an error
    # symmetric binomial: 2 * P(X <= 990) for X ~ Bin(2000, 1/2), normal approximation z = -0.47
    assert mcnemar_exact(990, 1010) == pytest.approx(0.67, abs=0.01)
    # counts straight from numpy or pandas sums give the same p-values, not an int64 overflow
    assert mcnemar_exact(np.int64(29), np.int64(499)) == mcnemar_exact(29, 499) > 0.0
    assert mcnemar_exact(np.int64(0), np.int64(190)) == pytest.approx(2.0 ** -189, rel=1e-12)


def test_wilson_interval_closed_forms():
    lo, hi = wilson(0, 10)
    z = 1.959963984540054
    assert lo == pytest.approx(0.0, abs=1e-12)
    assert hi == pytest.approx(z * z / (10 + z * z))  # k = 0: z²/(n + z²)
    lo, hi = wilson(5, 10)
    assert lo == pytest.approx(1 - hi) and lo < 0.5 < hi  # symmetric about 1/2
    assert all(math.isnan(x) for x in wilson(0, 0))


def test_bootstrap_is_reproducible_and_degenerate_cases():
    a = bootstrap_rates([1, 0, 3], [100, 100, 100])
    assert a == bootstrap_rates([1, 0, 3], [100, 100, 100])  # fixed seed: same numbers
    z = bootstrap_rates([0, 0, 0], [50, 50, 50])
    assert z.median == (0.0, 0.0) and z.pooled == (0.0, 0.0) and z.zero == (3.0, 3.0)


@pytest.mark.parametrize("statistic", ["pooled", "median"])
def test_bootstrap_intervals_cover_the_truth_about_95_percent(statistic):
    """A population of intersections whose collision rates are Beta(2, 60) (mean 3.2%); each
    repetition draws 40 of them and 100 scenarios at each, as a sweep does, and asks whether the
    interval contains the population's mean rate (pooled, equal runs per network) or its median
    rate. Over 400 seeded repetitions the share is about 0.95."""
    rng = np.random.default_rng(7)
    a, b = 2.0, 60.0
    truth_mean = a / (a + b)
    truth_median = float(np.median(rng.beta(a, b, 2_000_000)))
    hits, reps = 0, 400
    for rep in range(reps):
        p = rng.beta(a, b, 40)
        k = rng.binomial(100, p)
        ci = bootstrap_rates(k, np.full(40, 100), seed=rep, replicates=1000)
        lo, hi = ci.pooled if statistic == "pooled" else ci.median
        truth = truth_mean if statistic == "pooled" else truth_median
        hits += lo <= truth <= hi
    share = hits / reps
    assert 0.90 <= share <= 0.99, share


def test_zero_count_interval_holds_its_estimate():
    # 30 networks with no collision, 40 with exactly one in 100 runs: the count is 30, and a
    # second-stage resample (which turns a single collision into none 37% of the time) must not
    # push the interval above it
    events = np.array([0] * 30 + [1] * 40)
    runs = np.full(70, 100)
    z = bootstrap_rates(events, runs).zero
    assert z[0] <= 30 <= z[1]
    assert z[1] - z[0] < 20  # a binomial spread over 70 networks, sd about 4
