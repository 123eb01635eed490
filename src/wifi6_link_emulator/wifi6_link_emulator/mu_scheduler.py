"""OFDMA building blocks: exchange airtimes, the AP's round-robin RU scheduler, UORA backoff.

* :class:`OfdmaAirtime`: durations of one OFDMA exchange serving ``m`` stations
  (IEEE 802.11ax-2021): uplink = Trigger frame (non-HT at the basic rate) +
  SIFS + HE TB PPDUs in parallel on their RUs + SIFS + multi-STA BlockAck;
  downlink = HE MU PPDU (HE-SIG-B announcing the users) + SIFS + the
  stations' BlockAcks in HE TB PPDUs. The frame is delivered at the end of the
  data PPDU; the BlockAck closes the exchange (the sender's view, reported apart).
* :class:`RoundRobinScheduler`: which stations with data get RUs in which
  Trigger: the next ``max_users`` of them in ring order after the pointer; the
  RU size follows from the number served (``ru_tones: auto``) or is fixed.
* :class:`UoraStation`: a station's OFDMA random-access backoff (26.5.4):
  OBO uniform in [0, OCW]; at a Trigger with N eligible RA-RUs it transmits on
  one of them, chosen uniformly, if OBO <= N (OBO := 0), else OBO -= N; a
  failed attempt sets OCW = min(2 OCW + 1, OCWmax) and redraws OBO; a
  success resets OCW to OCWmin.

All durations [s].
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.phy import (
    AMPDU_DELIMITER_BYTES,
    BLOCK_ACK_BYTES,
    HE_DATA_SYMBOL,
    RUS_IN_20_MHZ,
    US,
    he_mu_preamble,
    he_tb_preamble,
    multi_sta_block_ack_bytes,
    non_ht_duration,
    psdu_bytes,
    ru_data_symbols,
    ru_for_users,
    sifs,
    signal_extension,
    trigger_frame_bytes,
)


@dataclass(frozen=True)
class MuExchange:
    """Durations [s] of one OFDMA exchange serving ``n_users`` stations (after channel access)."""

    n_users: int
    ru_tones: int
    data_symbols: int
    """N_SYM of one station's frame on its RU."""
    announce: float
    """Trigger frame (uplink) or 0 (downlink: the MU PPDU announces itself in HE-SIG-B)."""
    ppdu: float
    """HE TB PPDU (uplink) or HE MU PPDU (downlink), preamble and packet extension included."""
    response: float
    """Multi-STA BlockAck (uplink) or the HE TB PPDU of BlockAcks (downlink)."""
    sifs: float
    delivery: float
    """From the exchange start to the end of the data PPDU (the delivery instant)."""
    exchange: float
    """Channel time of the whole exchange: delivery + SIFS + response."""


class OfdmaAirtime:
    """Exchange durations of a link configuration for 1..``max_users`` stations served."""

    def __init__(self, config: LinkConfig) -> None:
        self.config = config
        access, phy = config.access, config.phy
        self.sifs = sifs(phy.carrier_frequency_ghz)
        self._ext = signal_extension(phy.carrier_frequency_ghz)
        self._symbol = HE_DATA_SYMBOL + access.guard_interval_us * US
        self._pe = access.packet_extension_us * US
        self._data = psdu_bytes(phy.payload_bytes, phy.mac_header_bytes)
        # a BlockAck in an A-MPDU: delimiter + compressed BlockAck, 4-byte aligned
        self._block_ack = 4 * -(-(AMPDU_DELIMITER_BYTES + BLOCK_ACK_BYTES) // 4)
        self._exchanges = {m: self._build(m, m) for m in range(1, access.max_users + 1)}
        # UORA: one User Info field describes all the (contiguous) RA-RUs
        self.random_access = self._build(access.max_users, 1)

    def ru_of(self, n_users: int) -> int:
        """RU size [tones] when ``n_users`` stations are served."""
        tones = self.config.access.ru_tones
        return ru_for_users(n_users) if tones == "auto" else int(tones)

    def _tb_ppdu(self, psdu: int, tones: int) -> tuple[int, float]:
        phy, access = self.config.phy, self.config.access
        n_sym = ru_data_symbols(psdu, phy.mcs, tones, phy.coding, phy.spatial_streams)
        pre = he_tb_preamble(access.he_ltf, access.guard_interval_us, phy.spatial_streams)
        return n_sym, pre + n_sym * self._symbol + self._pe + self._ext

    def _build(self, n_users: int, n_user_info: int) -> MuExchange:
        phy, access = self.config.phy, self.config.access
        tones = self.ru_of(n_users)
        if n_users > RUS_IN_20_MHZ[tones]:
            raise ValueError(f"{n_users} users do not fit in 20 MHz with {tones}-tone RUs")
        if access.direction == "uplink":
            announce = non_ht_duration(trigger_frame_bytes(n_user_info), phy.ack_rate_mbps)
            announce += self._ext
            n_sym, ppdu = self._tb_ppdu(self._data, tones)
            response = non_ht_duration(multi_sta_block_ack_bytes(n_users), phy.ack_rate_mbps)
            response += self._ext
            delivery = announce + self.sifs + ppdu
        else:
            announce = 0.0
            n_sym = ru_data_symbols(self._data, phy.mcs, tones, phy.coding, phy.spatial_streams)
            pre = he_mu_preamble(
                n_users,
                access.sigb_mcs,
                access.he_ltf,
                access.guard_interval_us,
                phy.spatial_streams,
            )
            ppdu = pre + n_sym * self._symbol + self._pe + self._ext
            response = self._tb_ppdu(self._block_ack, tones)[1]
            delivery = ppdu
        return MuExchange(
            n_users,
            tones,
            n_sym,
            announce,
            ppdu,
            response,
            self.sifs,
            delivery,
            delivery + self.sifs + response,
        )

    def exchange(self, n_users: int) -> MuExchange:
        """The scheduled exchange serving ``n_users`` (1..max_users) stations."""
        return self._exchanges[n_users]


@dataclass(frozen=True)
class TriggerAllocation:
    """One Trigger (or MU PPDU): the stations served, in RU order, and the RU size."""

    stations: tuple[int, ...]
    ru_tones: int
    ru_index: tuple[int, ...]
    """Index of each station's RU among the RUs of that size in 20 MHz (0 = lowest)."""


class RoundRobinScheduler:
    """The AP's round robin over stations 0..n-1 with data.

    Each Trigger serves, in ring order starting at the pointer, the next
    ``min(max_users, stations with data)`` stations that have data; the pointer
    then moves to the station after the last one served. A station whose
    frame failed keeps its data and comes up again when the pointer returns.
    """

    def __init__(self, n_stations: int, max_users: int, ru_tones: str | int = "auto") -> None:
        if n_stations < 1 or not 1 <= max_users <= RUS_IN_20_MHZ[26]:
            raise ValueError(
                f"need n_stations >= 1 and max_users in [1, 9], got {n_stations}, {max_users}"
            )
        if ru_tones != "auto" and max_users > RUS_IN_20_MHZ[int(ru_tones)]:
            raise ValueError(f"{max_users} users do not fit with {ru_tones}-tone RUs")
        self.n_stations = n_stations
        self.max_users = max_users
        self.ru_tones = ru_tones
        self.pointer = 0
        """Station the next Trigger looks at first."""

    def next_trigger(self, with_data: Iterable[int]) -> TriggerAllocation | None:
        """Allocation of the next Trigger among the stations ``with_data`` (None: nobody)."""
        n = self.n_stations
        pending = sorted(set(with_data))
        if not pending:
            return None
        if pending[0] < 0 or pending[-1] >= n:
            raise ValueError(f"station ids must be in [0, {n - 1}], got {pending}")
        # ring order from the pointer: the ids >= pointer, then the ids below it
        split = next((i for i, s in enumerate(pending) if s >= self.pointer), len(pending))
        ring = pending[split:] + pending[:split]
        served = tuple(ring[: self.max_users])
        self.pointer = (served[-1] + 1) % n
        tones = ru_for_users(len(served)) if self.ru_tones == "auto" else int(self.ru_tones)
        return TriggerAllocation(served, tones, tuple(range(len(served))))


class UoraStation:
    """OFDMA random-access backoff of one station (OBO counter, OCW)."""

    def __init__(self, ocw_min: int, ocw_max: int, uniform: Callable[[], float]) -> None:
        self.ocw_min = ocw_min
        self.ocw_max = ocw_max
        self.ocw = ocw_min
        self._uniform = uniform
        self.obo = self._draw()

    def _draw(self) -> int:
        return min(int(self._uniform() * (self.ocw + 1)), self.ocw)

    def on_trigger(self, n_ra_rus: int) -> int | None:
        """A Trigger with ``n_ra_rus`` eligible RA-RUs: the RA-RU it transmits on, or None."""
        if n_ra_rus <= 0:
            return None
        if self.obo <= n_ra_rus:
            self.obo = 0
            return min(int(self._uniform() * n_ra_rus), n_ra_rus - 1)
        self.obo -= n_ra_rus
        return None

    def on_failure(self) -> None:
        """No acknowledgement (collision on the RA-RU or frame error): double OCW, redraw OBO."""
        self.ocw = min(2 * self.ocw + 1, self.ocw_max)
        self.obo = self._draw()

    def on_success(self) -> None:
        """Acknowledged: OCW back to OCWmin (a next frame draws a new OBO)."""
        self.ocw = self.ocw_min
        self.obo = self._draw()
