"""The AP's TXOPs as OFDMA exchanges inside the BSS simulation (``access.trigger: txop``).

ns-3 3.37's OFDMA (its ``RrMultiUserScheduler`` with UL OFDMA on and BSRP off,
``AccessReqInterval`` 0), which is one way an AP may use the standard's
machinery (IEEE 802.11ax-2021 26.5.1 DL MU, 26.5.2 UL MU, 9.2.4.5.6 Queue
Size, 26.2.7 MU EDCA):

* The stations keep their EDCA (no MU EDCA Parameter Set is advertised, so a
  TB PPDU does not change their backoff); the robot's frame goes out as an HE
  SU PPDU when its own backoff runs out first.
* The AP contends with EDCA like any station, and only while it has downlink
  frames. When it wins, the scheduler picks the exchange: a Basic Trigger if
  its previous TXOP was a DL MU PPDU and some station may have data, else a
  DL MU PPDU to up to ``max_users`` stations (one frame each here).
* "May have data": the AP knows a station's buffer only from the Queue Size
  subfield (the bytes in the station's queue, in units of 256 octets) of the
  QoS Null frames a station sends in a TB PPDU when it has nothing that fits
  (ns-3's ``QosFrameExchangeManager::SetQueueSize`` is false by default: its
  QoS Data frames carry no Queue Size); a report older than the BSR lifetime
  (20 ms), or none, is "unknown" and counts as data (ns-3 then sizes the TB
  PPDU for its ``UlPsduSize``, 500 bytes).
* A Basic Trigger goes to up to ``max_users`` such stations (in a random
  order: ns-3 orders them by its credits, a round robin), RU size by the
  stations served; the TB PPDU is sized for the largest buffer among them
  (at most the 5.484 ms HE PPDU limit); each station sends the frames of its
  queue that fit (none: a QoS Null, which still reports its buffer); the
  multi-STA BlockAck follows after SIFS.

Exchange times: DL = HE MU PPDU (HE-SIG-B for m users; each PSDU one
background frame plus the aggregated MU-BAR Trigger) + SIFS + the BlockAcks in
HE TB PPDUs; UL = Trigger + SIFS + HE TB PPDU + SIFS + multi-STA BlockAck.
All times [s].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from wifi6_link_emulator.access import HE_MU_LTF_GI
from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.phy import (
    AMPDU_DELIMITER_BYTES,
    BLOCK_ACK_BYTES,
    HE_DATA_SYMBOL,
    SERVICE_BITS,
    TAIL_BITS,
    US,
    he_mu_preamble,
    he_tb_preamble,
    multi_sta_block_ack_bytes,
    non_ht_duration,
    psdu_bytes,
    ru_data_bits_per_symbol,
    ru_data_symbols,
    ru_for_users,
    sifs,
    trigger_frame_bytes,
)

BSR_LIFETIME = 0.02  # ns-3 3.37 ApWifiMac BsrLifetime: older reports are unknown [s]
UL_PSDU_BYTES = 500  # ns-3 3.37 RrMultiUserScheduler UlPsduSize: TB PPDU for an unknown buffer
MAX_PPDU = 5.484e-3  # aPPDUMaxTime of an HE PPDU [s]
QUEUE_UNIT = 256  # Queue Size subfield unit [bytes]


@dataclass(frozen=True)
class MuTimes:
    """Exchange times of the AP's TXOPs, indexed by the number of users m (0 unused)."""

    max_users: int
    dl_exchange: NDArray[np.float64]
    """[size index, m]: DL MU PPDU of one frame of that size per user + SIFS + BlockAcks."""
    trigger: NDArray[np.float64]
    """Basic Trigger frame for m users."""
    tb_preamble: NDArray[np.float64]
    tb_bits: NDArray[np.float64]
    """N_DBPS on the RU of m users."""
    tb_symbol: float
    block_ack: NDArray[np.float64]
    """Multi-STA BlockAck for m users."""
    sifs: float
    frame_bytes: NDArray[np.float64]
    """A-MPDU subframe of each frame size index (0: the robot's) [bytes]."""

    def tb_ppdu(self, users: NDArray[np.int64], psdu: NDArray[np.float64]) -> NDArray[np.float64]:
        """HE TB PPDU carrying ``psdu`` bytes on the RU of ``users`` stations [s]."""
        symbols = np.ceil((8.0 * psdu + SERVICE_BITS + TAIL_BITS) / self.tb_bits[users])
        ppdu: NDArray[np.float64] = self.tb_preamble[users] + symbols * self.tb_symbol
        return np.minimum(ppdu, MAX_PPDU)

    def tb_capacity(
        self, users: NDArray[np.int64], ppdu: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Bytes a TB PPDU of duration ``ppdu`` carries on the RU of ``users`` stations."""
        symbols = np.floor((ppdu - self.tb_preamble[users]) / self.tb_symbol + 1e-9)
        return np.floor((symbols * self.tb_bits[users] - SERVICE_BITS - TAIL_BITS) / 8.0)


def mu_times(config: LinkConfig, frame_sizes: tuple[int, ...]) -> MuTimes:
    """:class:`MuTimes` of ``config`` for MSDUs of ``frame_sizes`` (index 0 the robot's) [bytes]."""
    phy, access = config.phy, config.access
    s = sifs(phy.carrier_frequency_ghz)
    users = range(1, access.max_users + 1)
    tones = [ru_for_users(m) if access.ru_tones == "auto" else int(access.ru_tones) for m in users]
    frames = [psdu_bytes(b, phy.mac_header_bytes) for b in frame_sizes]
    # the MU-BAR Trigger aggregated in each PSDU (ns-3's DL_MU_AGGREGATE_TF): one User Info
    mu_bar = 4 * -(-(AMPDU_DELIMITER_BYTES + trigger_frame_bytes(1) + 4) // 4)
    mu_ltf, mu_gi = (2, phy.guard_interval_us)
    if (mu_ltf, mu_gi) not in HE_MU_LTF_GI:
        mu_ltf, mu_gi = access.he_ltf, access.guard_interval_us
    mu_symbol = HE_DATA_SYMBOL + mu_gi * US
    tb_symbol = HE_DATA_SYMBOL + access.guard_interval_us * US
    pe = access.packet_extension_us * US
    tb_pre = he_tb_preamble(access.he_ltf, access.guard_interval_us, phy.spatial_streams) + pe
    ba_psdu = 4 * -(-(AMPDU_DELIMITER_BYTES + BLOCK_ACK_BYTES) // 4)
    dl = np.zeros((len(frames), access.max_users + 1))
    for m, ru in zip(users, tones, strict=True):
        pre = he_mu_preamble(m, access.sigb_mcs, mu_ltf, mu_gi, phy.spatial_streams)
        n_ba = ru_data_symbols(ba_psdu, phy.mcs, ru, phy.coding, phy.spatial_streams)
        for i, frame in enumerate(frames):
            n_sym = ru_data_symbols(frame + mu_bar, phy.mcs, ru, phy.coding, phy.spatial_streams)
            dl[i, m] = pre + n_sym * mu_symbol + pe + s + tb_pre + n_ba * tb_symbol
    pad = [math.nan]
    return MuTimes(
        max_users=access.max_users,
        dl_exchange=dl,
        trigger=np.array(
            pad + [non_ht_duration(trigger_frame_bytes(m), phy.ack_rate_mbps) for m in users]
        ),
        tb_preamble=np.full(access.max_users + 1, tb_pre),
        tb_bits=np.array(
            [1.0]
            + [float(ru_data_bits_per_symbol(phy.mcs, ru, phy.spatial_streams)) for ru in tones]
        ),
        tb_symbol=tb_symbol,
        block_ack=np.array(
            pad + [non_ht_duration(multi_sta_block_ack_bytes(m), phy.ack_rate_mbps) for m in users]
        ),
        sifs=s,
        frame_bytes=np.array(frames, dtype=np.float64),
    )


@dataclass
class MuOutcome:
    """What the AP's lone TXOPs of one step did (rows of the step's arrays)."""

    busy: NDArray[np.float64]
    """Channel time of the exchange (rows where the AP won; else 0)."""
    sent: NDArray[np.int64]
    """[row, station]: frames each station's queue lost (the AP's column: DL frames served)."""
    robot: NDArray[np.bool_]
    """The robot's frame went out in a TB PPDU."""
    robot_end: NDArray[np.float64]
    """End of that TB PPDU from the exchange start."""
    robot_ack: NDArray[np.float64]
    """End of the multi-STA BlockAck from the exchange start."""


class MuAccessPoint:
    """Per-row state of the AP's scheduler: last TXOP's format, the buffer reports it holds."""

    def __init__(self, times: MuTimes, rows: int, stations: int, ap: int) -> None:
        self.times = times
        self.ap = ap
        self.last_dl = np.zeros(rows, dtype=bool)
        self.report = np.zeros((rows, stations))  # bytes left at the last report
        self.report_at = np.full((rows, stations), -math.inf)  # never heard: unknown

    def keep(self, live: NDArray[np.bool_]) -> None:
        """Drop the rows that finished."""
        self.last_dl = self.last_dl[live]
        self.report = self.report[live]
        self.report_at = self.report_at[live]

    def serve(
        self,
        won: NDArray[np.bool_],
        now: NDArray[np.float64],
        q: NDArray[np.int64],
        size: NDArray[np.int64],
        per: float,
        rng: np.random.Generator,
    ) -> MuOutcome:
        """The exchanges of the rows ``won`` (the AP alone and without error) starting ``now``."""
        times, ap = self.times, self.ap
        R, S = q.shape
        out = MuOutcome(
            np.zeros(R),
            np.zeros((R, S), dtype=np.int64),
            np.zeros(R, dtype=bool),
            np.full(R, math.nan),
            np.full(R, math.nan),
        )
        stations = np.arange(S) != ap
        unknown = now[:, None] - self.report_at > BSR_LIFETIME
        may = stations[None, :] & (unknown | (self.report > 0.0))
        ul = won & self.last_dl & may.any(axis=1)
        dl = won & ~ul
        if dl.any():
            r = np.flatnonzero(dl)
            m = np.minimum(q[r, ap], times.max_users)
            out.busy[r] = times.dl_exchange[size[r, ap], m]
            out.sent[r, ap] = m
        if ul.any():
            r = np.flatnonzero(ul)
            keys = np.where(may[r], rng.random((r.size, S)), 2.0)
            rank = np.argsort(np.argsort(keys, axis=1), axis=1)
            chosen = may[r] & (rank < times.max_users)
            m = chosen.sum(axis=1)
            need = np.where(unknown[r], float(UL_PSDU_BYTES), self.report[r])
            psdu = np.where(chosen, need, 0.0).max(axis=1)
            ppdu = times.tb_ppdu(m, psdu)
            room = times.tb_capacity(m, ppdu)
            fit = np.floor(room[:, None] / times.frame_bytes[size[r]])
            sent = np.where(chosen, np.minimum(q[r], fit), 0).astype(np.int64)
            sent[:, 0] = np.where(sent[:, 0] > 0, rng.random(r.size) >= per, 0)
            sent[:, ap] = 0
            data_end = times.trigger[m] + times.sifs + ppdu
            out.busy[r] = data_end + times.sifs + times.block_ack[m]
            out.sent[r] = sent
            out.robot[r] = sent[:, 0] > 0
            out.robot_end[r] = data_end
            out.robot_ack[r] = out.busy[r]
            # a triggered station with nothing that fits sends a QoS Null, whose Queue
            # Size is the AP's only buffer report (ns-3's QoS Data carry none)
            null = chosen & (sent == 0)
            left = np.minimum(q[r], 10**6) * times.frame_bytes[size[r]]
            queued = np.ceil(left / QUEUE_UNIT) * QUEUE_UNIT
            self.report[r] = np.where(null, queued, self.report[r])
            self.report_at[r] = np.where(null, (now[r] + data_end)[:, None], self.report_at[r])
        self.last_dl = np.where(won, dl, self.last_dl)
        return out
