"""Scalar random draws for the per-packet path: uniforms in blocks, laws by inversion.

The event-driven scheduler handles one packet per call. One numpy call per
draw costs about 1-2 us (plus array wrapping), so it takes uniforms from a
:class:`UniformBlocks` buffer (``rng.random(block)`` refilled when empty, read
as Python floats) and turns them into discrete draws by inverting their exact
CDFs (:func:`invert_cdf`, :func:`binomial_by_inversion`). The laws are those
of the vectorised numpy draws; only the stream differs. Same generator state,
same sequence of calls: same draws, bit for bit.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

UNIFORM_BLOCK = 512  # uniforms drawn per refill [1]
# inversion of Binomial(n, p) runs up to min(p, 1 - p) n + 1 steps; above this n
# (or where (1 - p)^n underflows) the generator's own binomial draw is used [1]
INVERSION_MAX_TRIALS = 500


class UniformBlocks:
    """Uniforms on [0, 1) from ``rng``, drawn ``block`` at a time.

    ``next()`` returns the next one as a Python float. The buffer is filled on
    first use, so creating one draws nothing.
    """

    def __init__(self, rng: np.random.Generator, block: int = UNIFORM_BLOCK) -> None:
        if block < 1:
            raise ValueError(f"block must be >= 1, got {block}")
        self.rng = rng
        self._block = block
        self._values: list[float] = []
        self._index = 0

    def next(self) -> float:
        """The next uniform on [0, 1)."""
        index = self._index
        if index >= len(self._values):
            self._values = self.rng.random(self._block).tolist()
            index = 0
        self._index = index + 1
        return self._values[index]


def cdf_table(pmf: Sequence[float] | NDArray[np.float64]) -> list[float]:
    """Cumulative sums of ``pmf`` normalised so that the last entry is exactly 1."""
    cumulative = np.cumsum(np.clip(np.asarray(pmf, dtype=np.float64), 0.0, None))
    if cumulative.size == 0 or cumulative[-1] <= 0.0:
        raise ValueError("pmf must have positive mass")
    table: list[float] = (cumulative / cumulative[-1]).tolist()
    table[-1] = 1.0
    return table


def invert_cdf(cdf: list[float], u: float) -> int:
    """Smallest ``i`` with ``u < cdf[i]`` (``u`` in [0, 1)): a draw of the tabulated law."""
    return bisect_right(cdf, u)


def binomial_pmf(n: int, p: float) -> NDArray[np.float64]:
    """Probabilities of 0..n successes of Binomial(n, p) (log space, no overflow)."""
    if n < 0 or not 0.0 <= p <= 1.0:
        raise ValueError(f"need n >= 0 and p in [0, 1], got n={n}, p={p}")
    pmf = np.zeros(n + 1)
    if p == 0.0:
        pmf[0] = 1.0
        return pmf
    if p == 1.0:
        pmf[n] = 1.0
        return pmf
    k = np.arange(n + 1, dtype=np.float64)
    log_choose = np.array(
        [math.lgamma(n + 1) - math.lgamma(i + 1) - math.lgamma(n - i + 1) for i in range(n + 1)]
    )
    result: NDArray[np.float64] = np.exp(log_choose + k * math.log(p) + (n - k) * math.log1p(-p))
    return result


def binomial_by_inversion(n: int, p: float, u: float) -> int | None:
    """Binomial(n, p) from one uniform ``u`` by sequential inversion of its CDF.

    Works on the smaller of p and 1 - p (``n - X`` is Binomial(n, 1 - p)).
    Returns None when ``n`` exceeds :data:`INVERSION_MAX_TRIALS` or ``(1 - p)^n``
    underflows; the caller then draws from the generator.
    """
    if p <= 0.0 or n <= 0:
        return 0
    if p >= 1.0:
        return n
    if n > INVERSION_MAX_TRIALS:
        return None
    flipped = p > 0.5
    if flipped:
        p = 1.0 - p
    q = 1.0 - p
    probability = q**n
    if probability < 1e-300:
        return None
    ratio = p / q
    cumulative = probability
    successes = 0
    while u >= cumulative and successes < n:
        probability *= ratio * (n - successes) / (successes + 1)
        successes += 1
        cumulative += probability
    return n - successes if flipped else successes
