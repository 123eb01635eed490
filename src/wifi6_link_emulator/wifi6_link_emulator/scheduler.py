"""Event-driven link: takes each packet's real arrival time and keeps the link's state.

For the link emulator node and the batch closed loop. State kept between calls:
the time the station's previous frame leaves the MAC (a new frame queues
behind it and goes out in the same TWT service period: a station stays awake
while it has buffered frames), the burst model's state, and the TWT schedule
(fixed on the link's clock, so the resonance comes from the real send times).
Per call the same physics as :class:`~.model.LatencyModel` (shared access
tables of the packet-level BSS simulation), on Python floats: the TWT wait by
:func:`~.twt.twt_wait_scalar`, the uniforms from blocks drawn from the
generator (:class:`~.draws.UniformBlocks`). Same generator, same arrival
times: same outcomes, bit for bit. Arrival times must be finite and must not
decrease from call to call (the link's clock runs forward; :meth:`reset`
starts a new clock).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from wifi6_link_emulator.contention import SINCE_STEP, DelayTable
from wifi6_link_emulator.draws import UniformBlocks
from wifi6_link_emulator.model import COMPONENTS, StationLink
from wifi6_link_emulator.twt import twt_wait, twt_wait_scalar
from wifi_nmpc_common.errors import ConfigError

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
    ack: float = math.nan
    """SIFS + ACK after the data PPDU [s] (the sender's view adds it; NaN if dropped)."""

    @property
    def sender_delay(self) -> float:
        """Delay to the end of the ACK [s] (NaN if dropped)."""
        return self.delay + self.ack


class LinkScheduler(StationLink["OfdmaScheduler"]):
    """Stateful per-packet link model driven by real arrival times [s]."""

    def _setup(self) -> None:
        self._busy_until = -math.inf
        self._last_arrival = -math.inf
        self._uniform = UniformBlocks(self._rng).next
        self._tables: dict[tuple[float, int], DelayTable] = {}
        self._ppdu = self.contention.airtime.ppdu
        self._agc_settling = self.config.channel.agc_settling_us * 1e-6

    def _ofdma_link(self) -> OfdmaScheduler:
        # imported here: ofdma_events builds on this module
        from wifi6_link_emulator.ofdma_events import OfdmaScheduler

        return OfdmaScheduler(self.config, self._rng, self.contention)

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
        self._last_arrival = -math.inf

    def _table(self, since: float, state: int) -> DelayTable:
        key = (round(since / SINCE_STEP) if math.isfinite(since) else -1.0, state)
        table = self._tables.get(key)
        if table is None:
            table = self.contention.access_table(self.config.twt, since, state)
            self._tables[key] = table
        return table

    def transmit(self, arrival_time: float) -> PacketOutcome:
        """Send a packet handed to the MAC at ``arrival_time`` [s] (the link's clock)."""
        if not self.config.enabled:
            return PacketOutcome(True, 0.0, dict.fromkeys(COMPONENTS, 0.0), 1, 0)
        arrival = float(arrival_time)
        if not math.isfinite(arrival):
            raise ConfigError("arrival_time", f"must be finite [s], got {arrival_time!r}")
        if arrival < self._last_arrival:
            raise ConfigError(
                "arrival_time",
                f"must not decrease (previous {self._last_arrival!r} s, got {arrival!r} s); "
                "reset() starts a new clock",
            )
        self._last_arrival = arrival
        if not self.config.enabled:
            return PacketOutcome(True, 0.0, dict.fromkeys(COMPONENTS, 0.0), 1, 0, 0.0)
        if self._ofdma is not None:
            return self._ofdma.transmit(arrival)
        twt, since = twt_wait_scalar(arrival, self.config.twt)
        # behind the station's previous frame: sent in the same service period
        # (the station stays awake while it has buffered frames)
        queue = max(0.0, self._busy_until - (arrival + twt))
        u, state = self._burst.step(self._uniform)
        service, sender, dropped, attempts, k = self._table(since, state).at_access(u)
        self._busy_until = arrival + twt + queue + sender
        if dropped:
            nan = math.nan
            return PacketOutcome(False, nan, dict.fromkeys(COMPONENTS, nan), k, attempts)
        phy = self._ppdu
        imp = attempts * self._agc_settling
        parts = {
            "queue": queue,
            "twt": twt,
            "backoff": service - phy,
            "phy": phy,
            "impairment": imp,
        }
        return PacketOutcome(
            True, queue + twt + service + imp, parts, k, attempts, sender - service
        )

    def transmit_times(self, arrival_times: Sequence[float]) -> tuple[list[float], list[bool]]:
        """:meth:`transmit` of every packet in turn, answering only ``(delays, delivered)``.

        The batch loop's path for a whole flow at once: the same draws in the same
        order (the burst model's, one packet after the other), the same tables and
        the same floats, so the same outcomes bit for bit and the link's state
        (queue, burst state, clock) continues as after the per-packet calls. The
        TWT wait of every packet comes from the vectorised :func:`~.twt.twt_wait`
        (the same operations as the scalar form) and each table is read once per
        group of packets; only the queue (behind the previous frame) runs packet by
        packet.

        Args:
            arrival_times: when each packet is handed to the MAC [s], finite and
                not decreasing (nor below the last call's).

        Returns:
            Each packet's delay [s] (NaN if dropped) and whether it was delivered.

        Raises:
            ConfigError: an arrival time is not finite or decreases (before any
                packet is sent).
        """
        arrivals = [float(value) for value in arrival_times]
        if not self.config.enabled or self._ofdma is not None or not arrivals:
            outcomes = [self.transmit(arrival) for arrival in arrivals]
            return [outcome.delay for outcome in outcomes], [o.delivered for o in outcomes]
        previous = self._last_arrival
        for arrival in arrivals:
            if not math.isfinite(arrival):
                raise ConfigError("arrival_time", f"must be finite [s], got {arrival!r}")
            if arrival < previous:
                raise ConfigError(
                    "arrival_time",
                    f"must not decrease (previous {previous!r} s, got {arrival!r} s); "
                    "reset() starts a new clock",
                )
            previous = arrival
        self._last_arrival = previous
        wait = twt_wait(np.array(arrivals), self.config.twt)
        waits: list[float] = wait.wait.tolist()
        since: list[float] = wait.since_start.tolist()
        draws = self._burst.steps(len(arrivals), self._uniform)  # (quantile, state) per packet
        count = len(arrivals)
        service = [0.0] * count
        sender = [0.0] * count
        dropped = [False] * count
        attempts = [0] * count
        groups: dict[tuple[float, int], list[int]] = {}
        for index, (_, state) in enumerate(draws):
            groups.setdefault((since[index], state), []).append(index)
        for (start, state), members in groups.items():
            table = self._table(start, state)
            quantiles = np.array([draws[index][0] for index in members])
            found = table.lookup_access(quantiles)
            for index, s, r, d, a in zip(
                members, *(column.tolist() for column in found[:4]), strict=True
            ):
                service[index], sender[index], dropped[index], attempts[index] = s, r, d, a
        delays: list[float] = []
        busy = self._busy_until
        agc, nan = self._agc_settling, math.nan
        for index, arrival in enumerate(arrivals):
            twt = waits[index]
            queue = max(0.0, busy - (arrival + twt))
            busy = arrival + twt + queue + sender[index]
            delays.append(
                nan if dropped[index] else queue + twt + service[index] + attempts[index] * agc
            )
        self._busy_until = busy
        return delays, [not value for value in dropped]
