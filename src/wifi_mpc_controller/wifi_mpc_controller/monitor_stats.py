"""Small statistics of the latency monitor: quantiles, their bounds, the change test (pure).

Everything here works on a few dozen samples per call, so it avoids numpy's general
``percentile`` machinery (about 30 us a call) for index arithmetic on sorted arrays.
"""

from __future__ import annotations

import math
from statistics import NormalDist

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def sorted_quantile(sorted_values: FloatArray, quantile: float) -> float:
    """numpy's default (linear) quantile of already sorted samples; NaN if empty."""
    n = sorted_values.size
    if n == 0:
        return math.nan
    position = quantile * (n - 1)
    low = math.floor(position)
    high = min(low + 1, n - 1)
    weight = position - low
    return float(sorted_values[low] + weight * (sorted_values[high] - sorted_values[low]))


def order_statistic_bounds(
    sorted_values: FloatArray, quantile: float, confidence: float
) -> tuple[float, float]:
    """Distribution-free bounds of a quantile from sorted samples (normal approx. to ranks)."""
    n = sorted_values.size
    if n == 0:
        return math.nan, math.nan
    z = NormalDist().inv_cdf(0.5 + confidence / 2.0)
    spread = z * math.sqrt(n * quantile * (1.0 - quantile))
    # 1-based ranks j <= k with P(X_(j) <= x_q <= X_(k)) ~ confidence
    low_rank = math.floor(n * quantile - spread)
    high_rank = math.ceil(n * quantile + spread)
    low = float(sorted_values[low_rank - 1]) if low_rank >= 1 else -math.inf
    high = float(sorted_values[high_rank - 1]) if high_rank <= n else math.inf
    return low, high


def wilson_interval(successes: int, trials: int, confidence: float) -> tuple[float, float]:
    """Wilson score interval of a proportion [-]."""
    if trials == 0:
        return math.nan, math.nan
    z = NormalDist().inv_cdf(0.5 + confidence / 2.0)
    phat = successes / trials
    denominator = 1.0 + z * z / trials
    centre = (phat + z * z / (2 * trials)) / denominator
    half = z * math.sqrt(phat * (1 - phat) / trials + z * z / (4 * trials * trials)) / denominator
    return max(0.0, centre - half), min(1.0, centre + half)


def lag1_burst_p(seqs: NDArray[np.int64], values: FloatArray) -> float:
    """``1 - rho_1`` over consecutive sequence numbers, clipped to (0, 1]; NaN if < 3 pairs."""
    if seqs.size < 2:
        return math.nan
    order = np.argsort(seqs)
    s, v = seqs[order], values[order]
    pairs = np.flatnonzero(np.diff(s) == 1)
    if pairs.size < 3:
        return math.nan
    a, b = v[pairs], v[pairs + 1]
    sa, sb = float(a.std()), float(b.std())
    if sa == 0.0 or sb == 0.0:
        return math.nan
    rho = float(np.mean((a - a.mean()) * (b - b.mean()))) / (sa * sb)
    return float(min(1.0, max(1e-6, 1.0 - rho)))


def binomial_critical_count(trials: int, probability: float, alpha: float) -> int:
    """The least k with ``P(Binomial(trials, probability) >= k) <= alpha`` (trials + 1: none).

    The exceedance test of :mod:`wifi_mpc_controller.monitor` declares a change when k
    of the last ``trials`` residuals lie beyond the reference's quantile bound, which
    each exceeds with probability at most ``probability`` while nothing changed.
    """
    tail = 0.0
    for k in range(trials, -1, -1):
        term = math.comb(trials, k) * probability**k * (1.0 - probability) ** (trials - k)
        if tail + term > alpha:
            return k + 1
        tail += term
    return 0
