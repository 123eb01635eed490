"""Closed forms the contention simulators are checked against: Bianchi's fixed point."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.validation import require_int


def bianchi_fixed_point(
    n_stations: int,
    contention_windows: NDArray[np.int64] | list[int],
    retry_limit: int | None = None,
) -> tuple[float, float]:
    """Bianchi's (2000) saturation fixed point: (tau, p) for ``n_stations``.

    ``contention_windows`` are CW_0..CW_m (W_i = CW_i + 1 backoff values). With
    ``retry_limit`` None the last stage repeats (Bianchi's chain); otherwise a
    frame leaves after ``retry_limit`` attempts (Wu et al. 2002).
    """
    require_int("n_stations", n_stations, 1, 100_000)
    w = np.asarray(contention_windows, dtype=np.float64) + 1.0
    if w.ndim != 1 or w.size == 0 or not np.all(np.isfinite(w)) or w.min() < 1.0:
        raise ConfigError(
            "contention_windows", f"must be a non-empty list of CW >= 0, got {contention_windows}"
        )
    if retry_limit is not None:
        require_int("retry_limit", retry_limit, 1, 1_000_000)
    if n_stations == 1:
        return 2.0 / (w[0] + 1.0), 0.0

    def tau_of(p: float) -> float:
        if retry_limit is None:
            m = w.size - 1
            weights = np.array([p**i for i in range(m)] + [p**m / (1.0 - p)])
            windows = w
        else:
            stages = np.arange(retry_limit)
            weights = p**stages
            windows = w[np.minimum(stages, w.size - 1)]
        return float(weights.sum() / np.sum(weights * (windows + 1.0) / 2.0))

    def gap(p: float) -> float:
        return p - (1.0 - (1.0 - tau_of(p)) ** (n_stations - 1))

    p = float(brentq(gap, 1e-12, 1.0 - 1e-9, xtol=1e-12))
    return tau_of(p), p
