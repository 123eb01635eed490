"""Statistics over rollouts: bootstrap confidence intervals and paired comparisons.

- :func:`bootstrap_ci`: percentile bootstrap of the mean over rollouts (the
  rollouts are the independent units; resampling them keeps each rollout's
  within-run correlation intact);
- :func:`paired_difference`: controller B minus controller A on the same
  seeds (rollout r of both saw the same link draws, TWT phase, noise streams
  and obstacles): the mean difference with its bootstrap CI, its standard
  error, the difference in units of that standard error ("sigma"), and the
  two-sided p-value of the sign-flip permutation test (exact for n <= 16,
  otherwise Monte Carlo), which assumes only that the differences are
  symmetric about 0 under "no effect".

Every resampling draws from a generator the caller passes (seeded from the
scenario's seed), so the tables are reproducible bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
BOOTSTRAP_SAMPLES = 10_000
EXACT_SIGN_FLIP_LIMIT = 16
MONTE_CARLO_FLIPS = 50_000
SIGNIFICANCE_LEVEL = 0.05


@dataclass(frozen=True)
class Interval:
    """Mean over rollouts with a bootstrap confidence interval.

    Attributes:
        mean: sample mean; low, high: CI bounds; std: sample standard deviation
        (ddof = 1; 0 for one value); n: finite values used; level: CI level.
    """

    mean: float
    low: float
    high: float
    std: float
    n: int
    level: float

    def format(self, scale: float = 1.0, digits: int = 3) -> str:
        """``mean [low, high]`` with the values multiplied by ``scale``."""
        return (
            f"{self.mean * scale:.{digits}f} "
            f"[{self.low * scale:.{digits}f}, {self.high * scale:.{digits}f}]"
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping (JSON-ready)."""
        return asdict(self)


def _finite(values: ArrayLike) -> FloatArray:
    array = np.asarray(values, dtype=float).reshape(-1)
    result: FloatArray = array[np.isfinite(array)]
    return result


def bootstrap_ci(
    values: ArrayLike,
    rng: np.random.Generator,
    level: float = 0.95,
    samples: int = BOOTSTRAP_SAMPLES,
) -> Interval:
    """Percentile-bootstrap CI of the mean of the finite ``values``.

    Raises:
        ValueError: ``level`` outside (0, 1) or ``samples`` < 1.
    """
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level}")
    if samples < 1:
        raise ValueError(f"samples must be >= 1, got {samples}")
    data = _finite(values)
    n = int(data.size)
    if n == 0:
        return Interval(math.nan, math.nan, math.nan, math.nan, 0, level)
    mean = float(np.mean(data))
    std = float(np.std(data, ddof=1)) if n > 1 else 0.0
    if n == 1 or std == 0.0:
        return Interval(mean, mean, mean, std, n, level)
    picks = rng.integers(0, n, size=(samples, n))
    means = np.mean(data[picks], axis=1)
    tail = 0.5 * (1.0 - level)
    low, high = np.quantile(means, [tail, 1.0 - tail])
    return Interval(mean, float(low), float(high), std, n, level)


@dataclass(frozen=True)
class PairedDifference:
    """``b - a`` over paired rollouts (see the module docstring).

    Attributes:
        difference: mean and bootstrap CI of ``b - a``.
        std_error: standard error of the mean difference (sd / sqrt(n)).
        sigmas: mean difference / standard error (inf when every pair differs
            by the same non-zero amount, 0 when none differs).
        p_value: two-sided sign-flip permutation p-value.
        relative: mean difference / |mean of a| (NaN when a's mean is 0).
        n: pairs used (both finite).
    """

    difference: Interval
    std_error: float
    sigmas: float
    p_value: float
    relative: float
    n: int

    @property
    def significant(self) -> bool:
        """p below :data:`SIGNIFICANCE_LEVEL`."""
        return self.p_value < SIGNIFICANCE_LEVEL

    def statement(self) -> str:
        """One line: the difference, its CI, sigmas, p and the verdict."""
        verdict = "significant" if self.significant else "not significant"
        return (
            f"{self.difference.format(digits=4)}, {self.sigmas:.1f} sigma, "
            f"p = {self.p_value:.2g} ({verdict} at {SIGNIFICANCE_LEVEL:g}, n = {self.n} pairs)"
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping (JSON-ready)."""
        data = asdict(self)
        data["significant"] = self.significant
        return data


def sign_flip_p_value(differences: ArrayLike, rng: np.random.Generator) -> float:
    """Two-sided p-value of the sign-flip permutation test of mean(differences) = 0.

    Exact (all 2^n sign patterns) for n <= :data:`EXACT_SIGN_FLIP_LIMIT`,
    else :data:`MONTE_CARLO_FLIPS` random patterns (the observed one counted).
    """
    data = _finite(differences)
    n = int(data.size)
    if n == 0:
        return math.nan
    observed = abs(float(np.sum(data)))
    if observed == 0.0:
        return 1.0
    if n <= EXACT_SIGN_FLIP_LIMIT:
        patterns = np.arange(2**n, dtype=np.int64)[:, None] >> np.arange(n, dtype=np.int64)
        signs = 1.0 - 2.0 * (patterns & 1)
        sums = np.abs(signs @ data)
        tolerance = 1e-12 * max(observed, 1.0)
        return float(np.mean(sums >= observed - tolerance))
    signs = rng.choice(np.array([-1.0, 1.0]), size=(MONTE_CARLO_FLIPS, n))
    sums = np.abs(signs @ data)
    tolerance = 1e-12 * max(observed, 1.0)
    return float((np.sum(sums >= observed - tolerance) + 1) / (MONTE_CARLO_FLIPS + 1))


def paired_difference(
    a: ArrayLike, b: ArrayLike, rng: np.random.Generator, level: float = 0.95
) -> PairedDifference:
    """``b - a`` on paired rollouts (pairs where either is not finite are dropped).

    Raises:
        ValueError: ``a`` and ``b`` differ in length.
    """
    first = np.asarray(a, dtype=float).reshape(-1)
    second = np.asarray(b, dtype=float).reshape(-1)
    if first.shape != second.shape:
        raise ValueError(f"paired samples differ in length: {first.size} and {second.size}")
    keep = np.isfinite(first) & np.isfinite(second)
    differences = second[keep] - first[keep]
    n = int(differences.size)
    interval = bootstrap_ci(differences, rng, level)
    mean = interval.mean
    std_error = interval.std / math.sqrt(n) if n > 1 else math.nan
    if n > 1 and std_error > 0.0:
        sigmas = mean / std_error
    elif n > 1:
        sigmas = 0.0 if mean == 0.0 else math.copysign(math.inf, mean)
    else:
        sigmas = math.nan
    base = float(np.mean(first[keep])) if n else math.nan
    relative = mean / abs(base) if n and base != 0.0 else math.nan
    return PairedDifference(
        difference=interval,
        std_error=std_error,
        sigmas=sigmas,
        p_value=sign_flip_p_value(differences, rng),
        relative=relative,
        n=n,
    )
