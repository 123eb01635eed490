"""Event-driven link: takes each packet's real arrival time and keeps the link's state.

For the link emulator node and the batch closed loop. State kept between calls:
the time the station's previous frame leaves the MAC (a new frame queues
behind it and goes out in the same TWT service period: a station stays awake
while it has buffered frames), the burst model's state, and the TWT schedule
(fixed on the link's clock, so the resonance comes from the real send times).
Per call the same physics as :class:`~.model.LatencyModel` (shared tables),
on Python floats: the TWT wait by :func:`~.twt.twt_wait_scalar`, the
contenders by :class:`~.model.ContenderLaw`, the uniforms from blocks drawn
from the generator (:class:`~.draws.UniformBlocks`). Same generator, same
arrival times: same outcomes, bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from wifi6_link_emulator.burst import BurstProcess
from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.contention import ContentionModel
from wifi6_link_emulator.draws import UniformBlocks
from wifi6_link_emulator.model import COMPONENTS, ContenderLaw
from wifi6_link_emulator.twt import twt_wait_scalar

if TYPE_CHECKING:
    from wifi6_link_emulator.ofdma_events import OfdmaScheduler


@dataclass(frozen=True)
class PacketOutcome:
    """Fate of one packet: delivered at ``arrival_time + delay`` or dropped."""

    delivered: bool
    delay: float
    """[s], NaN if dropped."""
    components: dict[str, float] = field(default_factory=dict)
    """"queue", "twt", "backoff", "phy", "impairment" [s]."""
    contenders: int = 1
    attempts: int = 0


class LinkScheduler:
    """Stateful per-packet link model driven by real arrival times [s]."""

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
        self._busy_until = -math.inf
        self._access_time = self.contention.single_access_time()
        self._uniform = UniformBlocks(rng).next
        self._contenders = ContenderLaw(config, self._access_time, rng)
        self._exchange = self.contention.airtime.exchange
        self._agc_settling = config.channel.agc_settling_us * 1e-6
        self._ofdma: OfdmaScheduler | None = None
        if config.access.mode == "ofdma":  # the AP schedules the frames on RUs
            # imported here: ofdma_events builds on this module
            from wifi6_link_emulator.ofdma_events import OfdmaScheduler

            self._ofdma = OfdmaScheduler(config, rng, self.contention)

    @property
    def busy_until(self) -> float:
        """Time at which the station's MAC is free again [s]."""
        if self._ofdma is not None:
            return self._ofdma.busy_until
        return float(self._busy_until)

    def reset(self) -> None:
        """Forget the queue (a new run on a new clock)."""
        self._busy_until = -math.inf
        if self._ofdma is not None:
            self._ofdma.reset()

    def transmit(self, arrival_time: float) -> PacketOutcome:
        """Send a packet handed to the MAC at ``arrival_time`` [s] (the link's clock)."""
        if not self.config.enabled:
            return PacketOutcome(True, 0.0, dict.fromkeys(COMPONENTS, 0.0), 1, 0)
        if self._ofdma is not None:
            return self._ofdma.transmit(arrival_time)
        arrival = float(arrival_time)
        twt, since = twt_wait_scalar(arrival, self.config.twt)
        # behind the station's previous frame: sent in the same service period
        # (the station stays awake while it has buffered frames)
        queue = max(0.0, self._busy_until - (arrival + twt))
        uniform = self._uniform
        k = self._contenders.draw(since, uniform)
        u, state = self._burst.step(uniform)
        tabulated = self.contention.tabulated_contender(k, uniform)
        service, dropped, attempts = self.contention.table(tabulated, state).at(u)
        self._busy_until = arrival + twt + queue + service
        if dropped:
            nan = math.nan
            return PacketOutcome(False, nan, dict.fromkeys(COMPONENTS, nan), k, attempts)
        phy = self._exchange
        imp = attempts * self._agc_settling
        parts = {
            "queue": queue,
            "twt": twt,
            "backoff": service - phy,
            "phy": phy,
            "impairment": imp,
        }
        return PacketOutcome(True, queue + twt + service + imp, parts, k, attempts)
