"""The vectorised per-packet latency sampler (paper eq. 4 plus queueing).

``d = d_queue + d_TWT + d_backoff + d_PHY + d_imp`` for a train of control
packets of one station, arriving at ``k h + compute_time`` (or the arrival
times given):

1. TWT wait from the arrival time and the shared schedule (:mod:`.twt`).
2. Frames contending with it (:func:`contending_frames`): at a wake-window
   start the frames the stations of the shared schedule buffered during the
   doze time, elsewhere only the ones in service at that moment.
3. Access delay (backoff, collisions, retries, drop) drawn from the
   :class:`~.contention.ContentionModel` table at a quantile ``u`` from the
   burst model; ``d_PHY`` is the successful exchange, the rest is ``backoff``.
4. ``d_imp``: AGC settling per attempt.
5. Queueing behind the station's own previous frame (Lindley recursion,
   vectorised with a running maximum); a queued frame goes out in the same
   service period (the station stays awake while it has buffered frames).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wifi6_link_emulator.burst import BurstProcess
from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.contention import ContentionModel
from wifi6_link_emulator.draws import (
    binomial_by_inversion,
    binomial_pmf,
    cdf_table,
    invert_cdf,
)
from wifi6_link_emulator.twt import twt_wait

if TYPE_CHECKING:
    from wifi6_link_emulator.ofdma import OfdmaLatencyModel

COMPONENTS = ("queue", "twt", "backoff", "phy", "impairment")
QUEUE_RESOLUTION = 1e-9  # [s]


@dataclass(frozen=True)
class LatencySamples:
    """Per-packet outcome of :meth:`LatencyModel.sample`."""

    arrival: NDArray[np.float64]
    """Arrival time of each packet at the MAC [s]."""
    delay: NDArray[np.float64]
    """Total delay [s], NaN where dropped."""
    dropped: NDArray[np.bool_]
    components: dict[str, NDArray[np.float64]]
    """"queue", "twt", "backoff", "phy", "impairment" [s] (NaN where dropped)."""
    contenders: NDArray[np.int64]
    """Stations contending for the channel with the packet (itself included)."""
    attempts: NDArray[np.int64]


# frames buffered per other station at a window start are capped at this (long dozes) [1]
MAX_BUFFERED_PER_STATION = 4


def contending_frames(
    config: LinkConfig,
    since_window_start: NDArray[np.float64],
    access_time: float,
    rng: np.random.Generator,
) -> NDArray[np.int64]:
    """Frames contending with ours, ours included (the ``k`` of the delay tables).

    At a wake-window start every other station of the shared schedule brings
    the frames it buffered during the doze time ``T_d = SP - wake duration``:
    periodic traffic ``floor(x)`` or ``ceil(x)`` frames (``x = load T_d``),
    Poisson traffic ``Poisson(x)``, capped at ``MAX_BUFFERED_PER_STATION`` each;
    a station with several frames counts as several contenders. A frame
    released ``since_window_start`` [s] after the start joins what is left of
    that burst: each of its B frames is still pending with probability
    ``max(0, 1 - since / (B access_time))`` (the burst drains at about one
    frame per ``access_time``), plus the frames of other stations in service
    at that moment, ``Binomial(n - 1, 1 - exp(-load access_time))``. Without
    TWT (``since`` = inf) only the latter. Saturated others: ``n`` always.
    """
    contention = config.contention
    others = contention.n_stations - 1
    since = np.asarray(since_window_start, dtype=np.float64)
    shape = since.shape
    if contention.other_traffic == "saturated" or others == 0:
        return np.full(shape, contention.n_stations, dtype=np.int64)
    load = contention.other_load_hz
    busy = rng.binomial(others, -np.expm1(-load * access_time), size=shape)
    doze = config.twt.wake_interval - config.twt.wake_duration
    x = min(load * doze, float(MAX_BUFFERED_PER_STATION))
    if contention.other_traffic == "periodic":
        whole = int(np.floor(x))
        burst = others * whole + rng.binomial(others, x - whole, size=shape)
    else:
        per_station = rng.poisson(x, size=(*shape, others))
        burst = np.minimum(per_station, MAX_BUFFERED_PER_STATION).sum(axis=-1)
    with np.errstate(invalid="ignore"):  # inf / inf without TWT
        pending = np.clip(1.0 - since / (np.maximum(burst, 1) * access_time), 0.0, 1.0)
    pending = np.where(np.isfinite(since), pending, 0.0)
    remaining = rng.binomial(burst, pending)
    frames = 1 + remaining + np.where(since > 0.0, busy, 0)
    return np.asarray(frames, dtype=np.int64)


def _capped_poisson_sum_pmf(mean: float, stations: int) -> NDArray[np.float64]:
    """Law of the sum over ``stations`` of ``min(Poisson(mean), MAX_BUFFERED_PER_STATION)``."""
    cap = MAX_BUFFERED_PER_STATION
    single = np.array([math.exp(-mean) * mean**i / math.factorial(i) for i in range(cap)])
    single = np.append(single, max(0.0, 1.0 - float(single.sum())))
    total = np.ones(1)
    power, remaining = single, stations
    while remaining:  # binary powering of the convolution
        if remaining & 1:
            total = np.convolve(total, power)
        remaining >>= 1
        if remaining:
            power = np.convolve(power, power)
    result: NDArray[np.float64] = np.clip(total, 0.0, None)
    return result


class ContenderLaw:
    """:func:`contending_frames` for one packet at a time, from uniforms (the scheduler's path).

    The same law: the laws of the frames in service (Binomial) and of the
    window-start burst (periodic: ``others floor(x)`` + Binomial; Poisson: sum
    of capped Poisson) are tabulated once and inverted; the frames left of
    the burst, Binomial(B, pending), by sequential inversion (the generator's
    own draw for large B). Draws only what the packet needs: the frames in
    service only after a window start, the burst only with TWT.
    """

    def __init__(self, config: LinkConfig, access_time: float, rng: np.random.Generator) -> None:
        contention = config.contention
        others = contention.n_stations - 1
        self._rng = rng
        self._access_time = access_time
        self.fixed: int | None = None
        if contention.other_traffic == "saturated" or others == 0:
            self.fixed = contention.n_stations
            self._busy_cdf: list[float] = [1.0]
            self._burst_cdf: list[float] = [1.0]
            self._burst_offset = 0
            return
        load = contention.other_load_hz
        self._busy_cdf = cdf_table(binomial_pmf(others, -math.expm1(-load * access_time)))
        doze = config.twt.wake_interval - config.twt.wake_duration
        x = min(load * doze, float(MAX_BUFFERED_PER_STATION))
        if contention.other_traffic == "periodic":
            whole = math.floor(x)
            self._burst_offset = others * whole
            self._burst_cdf = cdf_table(binomial_pmf(others, x - whole))
        else:
            self._burst_offset = 0
            self._burst_cdf = cdf_table(_capped_poisson_sum_pmf(x, others))

    def draw(self, since_window_start: float, uniform: Callable[[], float]) -> int:
        """Frames contending with a packet released ``since_window_start`` [s] after a start.

        ``since_window_start`` is inf without TWT; ``uniform`` gives uniforms on [0, 1).
        """
        if self.fixed is not None:
            return self.fixed
        since = since_window_start
        frames = 1
        if since > 0.0:
            frames += invert_cdf(self._busy_cdf, uniform())
        if math.isfinite(since):
            burst = self._burst_offset + invert_cdf(self._burst_cdf, uniform())
            pending = min(max(1.0 - since / (max(burst, 1) * self._access_time), 0.0), 1.0)
            if pending >= 1.0:
                frames += burst
            elif pending > 0.0:
                remaining = binomial_by_inversion(burst, pending, uniform())
                if remaining is None:
                    remaining = int(self._rng.binomial(burst, pending))
                frames += remaining
        return frames


def queue_delays(start: NDArray[np.float64], service: NDArray[np.float64]) -> NDArray[np.float64]:
    """Wait behind earlier frames of a FIFO: ``c_k = max(start_k, c_{k-1}) + s_k`` [s].

    Vectorised: ``c_k = S_k + max_{j<=k}(start_j - S_{j-1})`` with ``S`` the
    cumulative service. Returns ``c_k - s_k - start_k`` (>= 0).
    """
    cumulative = np.cumsum(service)
    previous = cumulative - service
    completion = cumulative + np.maximum.accumulate(start - previous)
    queued = completion - service - start
    # below a nanosecond is rounding of the cumulative sums, not a queue
    result: NDArray[np.float64] = np.where(queued < QUEUE_RESOLUTION, 0.0, queued)
    return result


class LatencyModel:
    """I.i.d./vectorised sampler of the link latency for sweeps and the batch loop."""

    def __init__(
        self,
        config: LinkConfig,
        rng: np.random.Generator,
        contention: ContentionModel | None = None,
    ) -> None:
        self.config = config
        self._rng = rng
        self.contention = ContentionModel.shared_or_new(config, rng, contention)
        self._burst = BurstProcess(config.burst, rng)
        self._ofdma: OfdmaLatencyModel | None = None
        if config.access.mode == "ofdma":  # the AP schedules the frames on RUs
            # imported here: ofdma builds on this module
            from wifi6_link_emulator.ofdma import OfdmaLatencyModel

            self._ofdma = OfdmaLatencyModel(config, rng, self.contention)

    def arrival_times(self, n_packets: int) -> NDArray[np.float64]:
        """The control timeline ``k h + compute_time`` (+ jitter) of ``n_packets`` [s]."""
        traffic = self.config.traffic
        ticks = np.arange(n_packets, dtype=np.float64)
        t = np.asarray(ticks * traffic.control_period + traffic.compute_time, dtype=np.float64)
        if traffic.compute_jitter > 0.0:
            jitter = self._rng.normal(0.0, traffic.compute_jitter, n_packets)
            t = np.asarray(np.maximum(t + jitter, 0.0), dtype=np.float64)
        return t

    def sample(self, n_packets: int, arrival_times: ArrayLike | None = None) -> LatencySamples:
        """Latency of ``n_packets`` (on the control timeline, or at ``arrival_times`` [s])."""
        arrival = (
            self.arrival_times(n_packets)
            if arrival_times is None
            else np.asarray(arrival_times, dtype=np.float64).ravel()
        )
        n = arrival.size
        if not self.config.enabled:
            zeros = np.zeros(n)
            return LatencySamples(
                arrival,
                zeros.copy(),
                np.zeros(n, dtype=bool),
                {name: zeros.copy() for name in COMPONENTS},
                np.ones(n, dtype=np.int64),
                np.zeros(n, dtype=np.int64),
            )
        if self._ofdma is not None:
            return self._ofdma.sample_at(arrival)
        order = np.argsort(arrival, kind="stable")
        sorted_arrival = arrival[order]
        wait = twt_wait(sorted_arrival, self.config.twt)
        k = contending_frames(
            self.config, wait.since_start, self.contention.single_access_time(), self._rng
        )
        u, state = self._burst.sample(n)
        service, dropped, attempts = self.contention.draw(k, u, state, self._rng.random(n))
        access_start = sorted_arrival + wait.wait
        queue = queue_delays(access_start, service)
        phy = np.full(n, self.contention.airtime.exchange)
        imp = attempts * (self.config.channel.agc_settling_us * 1e-6)
        backoff = service - phy
        delay = queue + wait.wait + service + imp
        parts = {
            "queue": queue,
            "twt": wait.wait,
            "backoff": backoff,
            "phy": phy,
            "impairment": imp,
        }
        inverse = np.empty_like(order)
        inverse[order] = np.arange(n)
        nan_if_dropped = {
            name: np.where(dropped, np.nan, value)[inverse] for name, value in parts.items()
        }
        return LatencySamples(
            arrival,
            np.where(dropped, np.nan, delay)[inverse],
            dropped[inverse],
            nan_if_dropped,
            k[inverse],
            attempts[inverse],
        )
