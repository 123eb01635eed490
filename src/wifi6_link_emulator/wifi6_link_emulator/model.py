"""The vectorised per-packet latency sampler (paper eq. 4 plus queueing).

``d = d_queue + d_TWT + d_backoff + d_PHY + d_imp`` for a train of control
packets of one station, arriving at ``k h + compute_time`` (or the arrival
times given); the delay ends with the data PPDU at the receiver (the ACK
exchange is reported apart: ``ack``, ``sender_delay``):

1. TWT wait from the arrival time and the schedule (:mod:`.twt`).
2. Access delay (residual busy time, AIFS, backoff, collisions, retries, drop)
   from the :class:`~.contention.ContentionModel` access table of the packet's
   context: without TWT the stationary BSS with its background traffic, with
   TWT the SP start (or ``since`` after it) with the frames the stations of the
   SP buffered during the doze (:mod:`.bss`), drawn at a quantile ``u`` from
   the burst model. ``d_PHY`` is the data PPDU, the rest of the access is
   ``backoff``.
3. ``d_imp``: AGC settling per attempt.
4. Queueing behind the station's own previous frame (Lindley recursion on the
   sender's service time, vectorised with a running maximum); a queued frame
   goes out in the same service period (the station stays awake while it has
   buffered frames).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Generic, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wifi6_link_emulator.burst import BurstProcess
from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.contention import ContentionModel
from wifi6_link_emulator.twt import twt_wait
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.validation import require_int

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
    """Stations with a frame queued when the packet reached the medium (itself included)."""
    attempts: NDArray[np.int64]
    ack: NDArray[np.float64] | None = None
    """SIFS + ACK after the data PPDU [s] (the sender's business; NaN where dropped)."""

    @property
    def sender_delay(self) -> NDArray[np.float64]:
        """Delay as the sender sees it: to the end of the ACK [s] (NaN where dropped)."""
        result: NDArray[np.float64] = self.delay + (0.0 if self.ack is None else self.ack)
        return result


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


OfdmaT = TypeVar("OfdmaT")


class StationLink(Generic[OfdmaT]):
    """What both link models of one station build first (:class:`LatencyModel`, ``LinkScheduler``).

    From ``rng``, in this order: the contention tables (``contention`` if it was
    built for ``config``'s tables, else new ones), the burst process, the model's
    own state (:meth:`_setup`), and with ``access.mode: ofdma`` the OFDMA model
    that then serves every packet (:meth:`_ofdma_link`; the AP schedules the
    frames on RUs).
    """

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
        self._setup()
        self._ofdma: OfdmaT | None = None
        if config.access.scheduled_triggers:  # the AP schedules the frames on RUs
            self._ofdma = self._ofdma_link()

    def _setup(self) -> None:
        """The model's own state, before the OFDMA model is built (default: none)."""

    def _ofdma_link(self) -> OfdmaT:
        """The OFDMA counterpart of this model (built from the same ``rng`` and tables)."""
        raise NotImplementedError


class LatencyModel(StationLink["OfdmaLatencyModel"]):
    """I.i.d./vectorised sampler of the link latency for sweeps and the batch loop."""

    def _ofdma_link(self) -> OfdmaLatencyModel:
        # imported here: ofdma builds on this module
        from wifi6_link_emulator.ofdma import OfdmaLatencyModel

        return OfdmaLatencyModel(self.config, self._rng, self.contention)

    def arrival_times(self, n_packets: int) -> NDArray[np.float64]:
        """The control timeline ``k h + compute_time`` (+ jitter) of ``n_packets`` [s]."""
        n_packets = require_int("n_packets", n_packets, 0, 10**9)
        traffic = self.config.traffic
        ticks = np.arange(n_packets, dtype=np.float64)
        t = np.asarray(ticks * traffic.control_period + traffic.compute_time, dtype=np.float64)
        if traffic.compute_jitter > 0.0:
            jitter = self._rng.normal(0.0, traffic.compute_jitter, n_packets)
            t = np.asarray(np.maximum(t + jitter, 0.0), dtype=np.float64)
        return t

    def sample(self, n_packets: int, arrival_times: ArrayLike | None = None) -> LatencySamples:
        """Latency of ``n_packets`` (on the control timeline, or at ``arrival_times`` [s]).

        ``n_packets``: an integer >= 0 (ignored when ``arrival_times`` are given);
        ``arrival_times``: finite and non-negative.
        """
        if arrival_times is None:
            arrival = self.arrival_times(require_int("n_packets", n_packets, 0, 10**9))
        else:
            arrival = np.asarray(arrival_times, dtype=np.float64).ravel()
            if not np.all(np.isfinite(arrival)) or (arrival.size and arrival.min() < 0.0):
                raise ConfigError("arrival_times", "must be finite and >= 0 [s]")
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
                zeros.copy(),
            )
        if self._ofdma is not None:
            return self._ofdma.sample_at(arrival)
        # the control timeline is in order: no sort and no inverse permutation then
        in_order = bool(np.all(arrival[1:] >= arrival[:-1]))
        order = np.arange(n) if in_order else np.argsort(arrival, kind="stable")
        sorted_arrival = arrival if in_order else arrival[order]
        wait = twt_wait(sorted_arrival, self.config.twt)
        u, state = self._burst.sample(n)
        service, sender, dropped, attempts, k = self.contention.draw_access(
            self.config.twt, wait.since_start, u, state
        )
        access_start = sorted_arrival + wait.wait
        queue = queue_delays(access_start, sender)
        phy = np.full(n, self.contention.airtime.ppdu)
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
        ack = sender - service
        if dropped.any():  # every array here is this call's own
            for value in (delay, ack, *parts.values()):
                value[dropped] = np.nan
        if not in_order:  # back to the order of the arrival times given
            inverse = np.empty_like(order)
            inverse[order] = np.arange(n)
            delay, ack = delay[inverse], ack[inverse]
            dropped, k, attempts = dropped[inverse], k[inverse], attempts[inverse]
            parts = {name: value[inverse] for name, value in parts.items()}
        return LatencySamples(arrival, delay, dropped, parts, k, attempts, ack)
