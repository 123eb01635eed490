"""HE PHY airtime against the standard's closed forms."""

from __future__ import annotations

import math

import pytest

from wifi6_link_emulator.config import PhyConfig
from wifi6_link_emulator.phy import (
    HE_MCS,
    MODULATION_NAME,
    airtime,
    data_bits_per_symbol,
    data_rate,
    he_data_symbols,
    he_su_preamble,
    non_ht_duration,
    psdu_bytes,
)

US = 1e-6


def test_worked_check_200_byte_mpdu_mcs7_is_two_symbols() -> None:
    # N_DBPS = 234 * 6 * 5/6 = 1170; ceil((8*200 + 16 + 6) / 1170) = ceil(1622/1170) = 2
    assert data_bits_per_symbol(7, 20) == 1170
    assert he_data_symbols(200, 7, 20, "bcc") == 2
    assert he_data_symbols(200, 7, 20, "ldpc") == 2


@pytest.mark.parametrize(
    ("mcs", "bw", "n_dbps"),
    [
        (0, 20, 117),
        (7, 20, 1170),
        (8, 20, 1404),
        (9, 20, 1560),
        (11, 20, 1950),
        (0, 40, 234),
        (7, 40, 2340),
        (11, 80, 8167),
        (7, 80, 4900),
    ],
)
def test_data_bits_per_symbol(mcs: int, bw: int, n_dbps: int) -> None:
    assert data_bits_per_symbol(mcs, bw) == n_dbps


def test_mcs7_is_64qam_5_6_and_86_mbps() -> None:
    bits, rate = HE_MCS[7]
    assert MODULATION_NAME[bits] == "64-QAM" and rate == 5 / 6
    assert (
        MODULATION_NAME[HE_MCS[8][0]] == "256-QAM" and HE_MCS[8][1] == 3 / 4
    )  # the paper's "MCS7"
    assert math.isclose(data_rate(7, 20, 0.8), 86.0e6, rel_tol=1e-3)
    assert math.isclose(data_rate(11, 80, 0.8), 600.4e6, rel_tol=1e-3)


def test_preamble_fields() -> None:
    # 8 + 8 + 4 + 4 + 8 + 4 + (6.4 + 0.8) = 43.2 us
    assert math.isclose(he_su_preamble(2, 0.8), 43.2 * US)
    assert math.isclose(he_su_preamble(1, 0.8), 40.0 * US)
    assert math.isclose(he_su_preamble(4, 3.2), 52.0 * US)
    assert math.isclose(he_su_preamble(2, 0.8, spatial_streams=2), 50.4 * US)


def test_non_ht_ack_and_block_ack() -> None:
    # ACK 14 B at 24 Mb/s: 16 + 112 + 6 = 134 bits -> 2 symbols -> 28 us
    assert math.isclose(non_ht_duration(14, 24.0), 28 * US)
    # BlockAck 32 B at 24 Mb/s: 278 bits -> 3 symbols -> 32 us; ACK at 6 Mb/s: 6 symbols -> 44 us
    assert math.isclose(non_ht_duration(32, 24.0), 32 * US)
    assert math.isclose(non_ht_duration(14, 6.0), 44 * US)


def test_default_exchange_and_the_papers_figures() -> None:
    air = airtime(PhyConfig())
    assert psdu_bytes(200, 26) == 236  # delimiter 4 + header 26 + body 200 + FCS 4 -> aligned
    assert air.data_symbols == 2
    assert math.isclose(air.ppdu, (43.2 + 2 * 13.6) * US)
    assert math.isclose(air.exchange, (70.4 + 16 + 28) * US)
    # the paper: 64 us preamble and 60 us SIFS+ACK; ours is shorter by 20.8 + 16 us
    assert math.isclose(air.paper_exchange - air.exchange, (64 - 43.2 + 60 - 44) * US)


def test_guard_interval_and_24_ghz() -> None:
    long_gi = airtime(PhyConfig(guard_interval_us=3.2, he_ltf=4))
    assert math.isclose(long_gi.data, 2 * 16.0 * US)
    band24 = airtime(PhyConfig(carrier_frequency_ghz=2.437))
    assert math.isclose(band24.sifs, 10 * US)
    assert math.isclose(band24.exchange, (70.4 + 6 + 10 + 28 + 6) * US)


def test_validation_frame_airtime_by_hand() -> None:
    # the ns-3 validation's robot frame: 200-byte UDP payload + UDP/IP/LLC = 236-byte body;
    # A-MPDU 4 + 26 + 236 + 4 = 270 -> 272 bytes; (8 * 272 + 22) / 1170 -> 2 symbols
    # PPDU = 43.2 us preamble (2x HE-LTF 6.4 + 0.8 GI) + 2 x 13.6 us = 70.4 us
    # (ns-3 3.37 reports 71.2 us: it takes 8 us per HE-LTF symbol; within 1 us)
    air = airtime(PhyConfig.from_dict({"payload_bytes": 236}))
    assert air.data_symbols == 2
    assert math.isclose(air.ppdu, 70.4e-6, rel_tol=1e-12)
    assert abs(air.ppdu - 71.2e-6) <= 1e-6
