"""HE (802.11ax) PHY airtime of one data frame exchange, per IEEE 802.11ax-2021.

HE SU PPDU = pre-HE preamble (L-STF 8, L-LTF 8, L-SIG 4, RL-SIG 4, HE-SIG-A 8 us)
+ HE-STF 4 us + N_HE-LTF x (HE-LTF symbol + GI) + N_SYM data symbols of
12.8 us + GI, then SIFS and the non-HT response (ACK or compressed BlockAck).
The PSDU is an A-MPDU (an HE PPDU always carries one): 4-byte delimiter +
MPDU (MAC header + frame body + FCS), padded to a 4-byte boundary.

The packet extension (PE) field is 0 us (nominal packet padding 0 us) and the
LDPC extra-symbol segment is not modelled; see docs/latency_model.md.
All durations are [s].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from wifi6_link_emulator.config import PhyConfig

US = 1e-6
# pre-HE and HE-STF fields of an HE SU PPDU [s]
L_STF = 8 * US
L_LTF = 8 * US
L_SIG = 4 * US
RL_SIG = 4 * US
HE_SIG_A = 8 * US
HE_STF = 4 * US
HE_LTF_SYMBOL = {1: 3.2 * US, 2: 6.4 * US, 4: 12.8 * US}  # without GI
HE_DATA_SYMBOL = 12.8 * US  # without GI
SERVICE_BITS = 16
TAIL_BITS = 6
FCS_BYTES = 4
AMPDU_DELIMITER_BYTES = 4
ACK_BYTES = 14
BLOCK_ACK_BYTES = 32  # compressed BlockAck, 64-bit bitmap
SLOT_TIME = 9 * US  # OFDM PHY (5 GHz and 2.4 GHz short slot)
RX_PHY_START_DELAY = 20 * US  # non-HT: the ACK timeout waits SIFS + slot + this

# HE-MCS -> (bits per subcarrier N_BPSCS, code rate R) (Table 27-55 ff.)
HE_MCS: dict[int, tuple[int, float]] = {
    0: (1, 1 / 2),
    1: (2, 1 / 2),
    2: (2, 3 / 4),
    3: (4, 1 / 2),
    4: (4, 3 / 4),
    5: (6, 2 / 3),
    6: (6, 3 / 4),
    7: (6, 5 / 6),
    8: (8, 3 / 4),
    9: (8, 5 / 6),
    10: (10, 3 / 4),
    11: (10, 5 / 6),
}
MODULATION_NAME = {1: "BPSK", 2: "QPSK", 4: "16-QAM", 6: "64-QAM", 8: "256-QAM", 10: "1024-QAM"}
# data subcarriers N_SD of the full-band RU: 242-, 484-, 996-tone
DATA_SUBCARRIERS = {20: 234, 40: 468, 80: 980}
# non-HT (clause 17) data bits per 4 us symbol at each rate [Mb/s]
NON_HT_DBPS = {6.0: 24, 9.0: 36, 12.0: 48, 18.0: 72, 24.0: 96, 36.0: 144, 48.0: 192, 54.0: 216}
NON_HT_PREAMBLE = 20 * US  # L-STF + L-LTF + L-SIG
NON_HT_SYMBOL = 4 * US

# the paper's figures, for comparison only (labelled as the paper's in the docs)
PAPER_PREAMBLE = 64 * US
PAPER_SIFS_ACK = 60 * US


def n_he_ltf(spatial_streams: int) -> int:
    """Number of HE-LTF symbols for ``spatial_streams`` (1, 2, 4, 4, 6, 6, 8, 8)."""
    return {1: 1, 2: 2, 3: 4, 4: 4, 5: 6, 6: 6, 7: 8, 8: 8}[spatial_streams]


def data_bits_per_symbol(mcs: int, bandwidth_mhz: int, spatial_streams: int = 1) -> int:
    """N_DBPS of an HE data symbol on the full-band RU of ``bandwidth_mhz``."""
    n_bpscs, rate = HE_MCS[mcs]
    return round(DATA_SUBCARRIERS[bandwidth_mhz] * n_bpscs * rate * spatial_streams)


def data_rate(
    mcs: int, bandwidth_mhz: int, guard_interval_us: float, spatial_streams: int = 1
) -> float:
    """PHY data rate [b/s]."""
    symbol = HE_DATA_SYMBOL + guard_interval_us * US
    return data_bits_per_symbol(mcs, bandwidth_mhz, spatial_streams) / symbol


def he_data_symbols(
    psdu_bytes: int, mcs: int, bandwidth_mhz: int, coding: str = "bcc", spatial_streams: int = 1
) -> int:
    """N_SYM for a PSDU of ``psdu_bytes``: ceil((8 L + SERVICE [+ tail]) / N_DBPS)."""
    bits = 8 * psdu_bytes + SERVICE_BITS + (TAIL_BITS if coding == "bcc" else 0)
    return math.ceil(bits / data_bits_per_symbol(mcs, bandwidth_mhz, spatial_streams))


def he_su_preamble(he_ltf: int, guard_interval_us: float, spatial_streams: int = 1) -> float:
    """HE SU PPDU preamble duration up to the first data symbol [s]."""
    ltf = n_he_ltf(spatial_streams) * (HE_LTF_SYMBOL[he_ltf] + guard_interval_us * US)
    return L_STF + L_LTF + L_SIG + RL_SIG + HE_SIG_A + HE_STF + ltf


def psdu_bytes(payload_bytes: int, mac_header_bytes: int) -> int:
    """A-MPDU length carrying one MPDU: delimiter + header + body + FCS, 4-byte aligned."""
    mpdu = mac_header_bytes + payload_bytes + FCS_BYTES
    return 4 * math.ceil((AMPDU_DELIMITER_BYTES + mpdu) / 4)


def non_ht_duration(frame_bytes: int, rate_mbps: float) -> float:
    """Non-HT (legacy OFDM) PPDU duration of a frame [s]."""
    bits = SERVICE_BITS + 8 * frame_bytes + TAIL_BITS
    return NON_HT_PREAMBLE + NON_HT_SYMBOL * math.ceil(bits / NON_HT_DBPS[rate_mbps])


def sifs(carrier_frequency_ghz: float) -> float:
    """SIFS [s]: 16 us at 5/6 GHz, 10 us at 2.4 GHz."""
    return (10 if carrier_frequency_ghz < 3.0 else 16) * US


def signal_extension(carrier_frequency_ghz: float) -> float:
    """Signal extension after an OFDM PPDU [s]: 6 us at 2.4 GHz, else 0."""
    return (6 if carrier_frequency_ghz < 3.0 else 0) * US


@dataclass(frozen=True)
class Airtime:
    """Durations [s] of one data frame exchange."""

    preamble: float
    data_symbols: int
    data: float
    ppdu: float
    """Data PPDU incl. signal extension."""
    sifs: float
    response: float
    """ACK or BlockAck PPDU."""
    slot: float
    exchange: float
    """PPDU + SIFS + response: channel time of a successful attempt."""
    failed_exchange: float
    """PPDU + ACK timeout (SIFS + slot + RX PHY start delay): a failed attempt."""

    @property
    def paper_exchange(self) -> float:
        """The paper's d_PHY for the same data: 64 us preamble + data + 60 us SIFS+ACK [s]."""
        return PAPER_PREAMBLE + self.data + PAPER_SIFS_ACK


def airtime(config: PhyConfig) -> Airtime:
    """Airtime of one data frame exchange for ``config``."""
    pre = he_su_preamble(config.he_ltf, config.guard_interval_us, config.spatial_streams)
    n_sym = he_data_symbols(
        psdu_bytes(config.payload_bytes, config.mac_header_bytes),
        config.mcs,
        config.bandwidth_mhz,
        config.coding,
        config.spatial_streams,
    )
    data = n_sym * (HE_DATA_SYMBOL + config.guard_interval_us * US)
    ppdu = pre + data + signal_extension(config.carrier_frequency_ghz)
    response_bytes = ACK_BYTES if config.ack == "ack" else BLOCK_ACK_BYTES
    response = non_ht_duration(response_bytes, config.ack_rate_mbps) + signal_extension(
        config.carrier_frequency_ghz
    )
    s = sifs(config.carrier_frequency_ghz)
    return Airtime(
        preamble=pre,
        data_symbols=n_sym,
        data=data,
        ppdu=ppdu,
        sifs=s,
        response=response,
        slot=SLOT_TIME,
        exchange=ppdu + s + response,
        failed_exchange=ppdu + s + SLOT_TIME + RX_PHY_START_DELAY,
    )


# --- OFDMA: resource units, HE TB / HE MU PPDUs, Trigger and multi-STA BlockAck ---
# (IEEE 802.11ax-2021 27.3.2 RU tone plans, 27.3.11 preamble fields, 9.3.1.22
# Trigger frame, 9.3.1.8 BlockAck frame, 27.3.12.3 / 27.5 HE-MCS per RU size)

# data subcarriers N_SD of each RU size (tones) and how many fit in 20 MHz
RU_DATA_SUBCARRIERS = {26: 24, 52: 48, 106: 102, 242: 234}
RUS_IN_20_MHZ = {26: 9, 52: 4, 106: 2, 242: 1}
RU_SIZES = tuple(sorted(RU_DATA_SUBCARRIERS))
HE_STF_TB = 8 * US  # HE-STF of an HE TB PPDU (the other HE PPDUs: 4 us)
HE_SIG_B_SYMBOL = 4 * US  # 3.2 us + 0.8 us GI
HE_SIG_B_DATA_SUBCARRIERS = 52  # per 20 MHz content channel
# HE-SIG-B (27.3.11.8): common field at 20 MHz = one 8-bit RU allocation + CRC 4 + tail 6;
# user-specific field: blocks of two 21-bit user fields + CRC 4 + tail 6 (last block may hold one)
SIG_B_COMMON_BITS_20MHZ = 8 + 4 + 6
SIG_B_USER_FIELD_BITS = 21
SIG_B_BLOCK_OVERHEAD_BITS = 4 + 6
# Trigger frame (9.3.1.22): FC 2 + Duration 2 + RA 6 + TA 6, Common Info 8, per user a
# User Info field of 5 bytes + 1 byte Trigger Dependent User Info (Basic Trigger), FCS 4
TRIGGER_FIXED_BYTES = 2 + 2 + 6 + 6 + 8 + FCS_BYTES
TRIGGER_USER_INFO_BYTES = 5 + 1
# Multi-STA BlockAck (9.3.1.8.7): FC 2 + Duration 2 + RA 6 + TA 6 + BA Control 2, per station
# a Per AID TID Info: AID TID Info 2 + Starting Sequence Control 2 + 64-bit bitmap 8, FCS 4
MULTI_STA_BA_FIXED_BYTES = 2 + 2 + 6 + 6 + 2 + FCS_BYTES
MULTI_STA_BA_PER_STA_BYTES = 2 + 2 + 8


def ru_data_bits_per_symbol(mcs: int, ru_tones: int, spatial_streams: int = 1) -> int:
    """N_DBPS of an HE data symbol on one RU of ``ru_tones`` (N_SD x N_BPSCS x R x N_SS)."""
    n_bpscs, rate = HE_MCS[mcs]
    return round(RU_DATA_SUBCARRIERS[ru_tones] * n_bpscs * rate * spatial_streams)


def ru_data_rate(
    mcs: int, ru_tones: int, guard_interval_us: float, spatial_streams: int = 1
) -> float:
    """PHY data rate of one RU [b/s]."""
    symbol = HE_DATA_SYMBOL + guard_interval_us * US
    return ru_data_bits_per_symbol(mcs, ru_tones, spatial_streams) / symbol


def ru_data_symbols(
    psdu: int, mcs: int, ru_tones: int, coding: str = "bcc", spatial_streams: int = 1
) -> int:
    """N_SYM of a PSDU of ``psdu`` bytes on an RU: ceil((8 L + SERVICE [+ tail]) / N_DBPS)."""
    bits = 8 * psdu + SERVICE_BITS + (TAIL_BITS if coding == "bcc" else 0)
    return math.ceil(bits / ru_data_bits_per_symbol(mcs, ru_tones, spatial_streams))


def ru_for_users(n_users: int) -> int:
    """The largest RU size of which ``n_users`` (1-9) fit in 20 MHz (242, 106, 52, 26)."""
    for tones in sorted(RUS_IN_20_MHZ, reverse=True):
        if RUS_IN_20_MHZ[tones] >= n_users:
            return tones
    raise ValueError(f"at most {RUS_IN_20_MHZ[26]} users fit in 20 MHz, got {n_users}")


def he_tb_preamble(he_ltf: int, guard_interval_us: float, spatial_streams: int = 1) -> float:
    """HE TB PPDU preamble: pre-HE 32 us + HE-STF 8 us + N_HE-LTF x (HE-LTF + GI) [s]."""
    ltf = n_he_ltf(spatial_streams) * (HE_LTF_SYMBOL[he_ltf] + guard_interval_us * US)
    return L_STF + L_LTF + L_SIG + RL_SIG + HE_SIG_A + HE_STF_TB + ltf


def he_sig_b_bits(n_users: int) -> int:
    """HE-SIG-B bits of a 20 MHz HE MU PPDU (one content channel) for ``n_users`` (>= 1)."""
    full, odd = divmod(n_users, 2)
    blocks = full * (2 * SIG_B_USER_FIELD_BITS + SIG_B_BLOCK_OVERHEAD_BITS)
    blocks += odd * (SIG_B_USER_FIELD_BITS + SIG_B_BLOCK_OVERHEAD_BITS)
    return SIG_B_COMMON_BITS_20MHZ + blocks


def he_sig_b_symbols(n_users: int, sigb_mcs: int) -> int:
    """HE-SIG-B symbols at HE-SIG-B MCS ``sigb_mcs`` (0-5, no DCM), 52 data subcarriers."""
    n_bpscs, rate = HE_MCS[sigb_mcs]
    return math.ceil(he_sig_b_bits(n_users) / round(HE_SIG_B_DATA_SUBCARRIERS * n_bpscs * rate))


def he_mu_preamble(
    n_users: int, sigb_mcs: int, he_ltf: int, guard_interval_us: float, spatial_streams: int = 1
) -> float:
    """HE MU PPDU preamble: pre-HE 32 us + HE-SIG-B + HE-STF 4 us + HE-LTFs [s]."""
    ltf = n_he_ltf(spatial_streams) * (HE_LTF_SYMBOL[he_ltf] + guard_interval_us * US)
    sig_b = he_sig_b_symbols(n_users, sigb_mcs) * HE_SIG_B_SYMBOL
    return L_STF + L_LTF + L_SIG + RL_SIG + HE_SIG_A + sig_b + HE_STF + ltf


def trigger_frame_bytes(n_user_info: int) -> int:
    """Basic Trigger frame length [bytes] with ``n_user_info`` User Info fields, no padding."""
    return TRIGGER_FIXED_BYTES + TRIGGER_USER_INFO_BYTES * n_user_info


def multi_sta_block_ack_bytes(n_stations: int) -> int:
    """Multi-STA BlockAck length [bytes] acknowledging ``n_stations`` (one TID each)."""
    return MULTI_STA_BA_FIXED_BYTES + MULTI_STA_BA_PER_STA_BYTES * n_stations
