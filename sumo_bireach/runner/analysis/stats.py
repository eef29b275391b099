"""Uncertainty for the reports: bootstrap intervals of the headline rates, Wilson intervals of one
network's rate, and the exact McNemar test of paired outcomes. Pure numpy; every random draw
comes from a fixed seed, so the same runs give the same bytes."""

from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

BOOTSTRAP_REPLICATES = 4000
BOOTSTRAP_SEED = 20261215
LEVEL = 0.95


def mcnemar_exact(b: int, c: int) -> float:
    """Two-sided exact McNemar p-value for b discordant pairs one way and c the other: under the
    null each discordant pair is a fair coin, so p = min(1, 2·P(X <= min(b, c))), X ~ Bin(b+c,
    1/2). 1.0 when there is no discordant pair. Exact integer arithmetic: a float 2**n overflows
    beyond about 1000 discordant pairs, which a large sweep's goal comparison reaches."""
    b, c = int(b), int(c)  # numpy integers would overflow in 2**n
    n = b + c
    if n == 0:
        return 1.0
    k = min(b, c)
    tail = sum(math.comb(n, i) for i in range(k + 1))
    return min(1.0, 2 * tail / 2**n)


def wilson(k: int, n: int, level: float = LEVEL) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion k/n ((nan, nan) when n = 0)."""
    if n == 0:
        return math.nan, math.nan
    z = _z(level)
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, centre - half), min(1.0, centre + half)


def _z(level: float) -> float:
    return NormalDist().inv_cdf(0.5 + level / 2.0)


@dataclass(frozen=True)
class RateIntervals:
    """Bootstrap percentile intervals of a planner's headline numbers."""

    median: tuple[float, float]  # median over networks of the per-network rate
    pooled: tuple[float, float]  # events over all finished runs
    zero: tuple[float, float]  # networks without an event


def bootstrap_rates(events: np.ndarray, runs: np.ndarray, seed: int = BOOTSTRAP_SEED,
                    replicates: int = BOOTSTRAP_REPLICATES, level: float = LEVEL
                    ) -> RateIntervals:
    """Two-stage bootstrap over networks and over the runs within them.

    Each replicate draws the networks with replacement, then each drawn network's runs with
    replacement; resampling n binary outcomes with replacement gives a count that is exactly
    Binomial(n, k/n), so the second stage is one binomial draw per network. The statistics are
    those of the table: the median over networks of events/runs, the pooled rate, and the number
    of networks with no event. That count's interval comes from the first stage alone (the drawn
    networks keep their own outcome): within a network, resampling can lose its only event but
    never gain one, so the second stage would push the count up, past the estimate itself.

    Args:
        events: per network, the number of runs with the event (e.g. a collision).
        runs: per network, the number of finished runs (> 0).
        seed: the generator's seed (fixed: same input, same bytes).
        replicates: bootstrap replicates.
        level: coverage of the percentile intervals.
    """
    k = np.asarray(events, dtype=np.int64)
    n = np.asarray(runs, dtype=np.int64)
    if len(k) == 0:
        nan = (math.nan, math.nan)
        return RateIntervals(nan, nan, nan)
    rng = np.random.default_rng(seed)
    m = len(k)
    idx = rng.integers(0, m, size=(replicates, m))
    kk = rng.binomial(n[idx], k[idx] / n[idx])
    rates = kk / n[idx]
    med = np.median(rates, axis=1)
    pooled = kk.sum(axis=1) / n[idx].sum(axis=1)
    zero = (k[idx] == 0).sum(axis=1).astype(float)
    q = [100 * (1 - level) / 2, 100 * (1 + level) / 2]

    def interval(x: np.ndarray) -> tuple[float, float]:
        lo, hi = np.percentile(x, q)
        return float(lo), float(hi)

    return RateIntervals(interval(med), interval(pooled), interval(zero))
