"""Latency statistics exactly as ``DESIGN.md`` defines them.

``d_bar`` is the mean latency over delivered packets and
``delta_p99 = P99(|d - d_bar|)`` (paper eq. 6). Percentiles use numpy's default
(linear interpolation between order statistics).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike


@dataclass(frozen=True)
class LatencyStatistics:
    """Summary of a latency trace. Every time is [s] over delivered packets (NaN if none)."""

    n_packets: int
    n_delivered: int
    loss_rate: float
    """Dropped / all packets."""
    mean: float
    std: float
    p50: float
    p90: float
    p99: float
    p999: float
    max: float
    d_bar: float
    """Nominal delay = mean [s]."""
    delta_p99: float
    """P99(|d - d_bar|) [s]."""

    def to_dict(self) -> dict[str, float | int]:
        """Plain-data form (JSON-safe apart from NaN)."""
        return dataclasses.asdict(self)


def latency_statistics(delays: ArrayLike, dropped: ArrayLike | None = None) -> LatencyStatistics:
    """Statistics of per-packet ``delays`` [s]; ``dropped`` marks lost packets.

    Without ``dropped``, NaN delays count as dropped.
    """
    d = np.asarray(delays, dtype=np.float64).ravel()
    lost = np.isnan(d) if dropped is None else np.asarray(dropped, dtype=bool).ravel()
    if lost.shape != d.shape:
        raise ValueError(f"delays {d.shape} and dropped {lost.shape} differ in shape")
    delivered = d[~lost & ~np.isnan(d)]
    n = int(d.size)
    loss = float(np.count_nonzero(lost)) / n if n else float("nan")
    if delivered.size == 0:
        nan = float("nan")
        return LatencyStatistics(n, 0, loss, nan, nan, nan, nan, nan, nan, nan, nan, nan)
    mean = float(delivered.mean())
    p50, p90, p99, p999 = (float(v) for v in np.percentile(delivered, [50.0, 90.0, 99.0, 99.9]))
    delta = float(np.percentile(np.abs(delivered - mean), 99.0))
    return LatencyStatistics(
        n_packets=n,
        n_delivered=int(delivered.size),
        loss_rate=loss,
        mean=mean,
        std=float(delivered.std()),
        p50=p50,
        p90=p90,
        p99=p99,
        p999=p999,
        max=float(delivered.max()),
        d_bar=mean,
        delta_p99=delta,
    )
