"""OFDMA airtime against hand computation (IEEE 802.11ax-2021 tone plans, preambles, frames)."""

from __future__ import annotations

import pytest

from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.mu_scheduler import OfdmaAirtime
from wifi6_link_emulator.phy import (
    RU_DATA_SUBCARRIERS,
    RUS_IN_20_MHZ,
    he_mu_preamble,
    he_sig_b_bits,
    he_sig_b_symbols,
    he_tb_preamble,
    multi_sta_block_ack_bytes,
    non_ht_duration,
    psdu_bytes,
    ru_data_bits_per_symbol,
    ru_data_rate,
    ru_data_symbols,
    ru_for_users,
    trigger_frame_bytes,
)

US = 1e-6


def test_tone_plan_of_20_mhz() -> None:
    assert RU_DATA_SUBCARRIERS == {26: 24, 52: 48, 106: 102, 242: 234}
    assert RUS_IN_20_MHZ == {26: 9, 52: 4, 106: 2, 242: 1}


@pytest.mark.parametrize(
    ("mcs", "tones", "n_dbps"),
    [
        (0, 26, 12),  # 24 x 1 x 1/2
        (7, 26, 120),  # 24 x 6 x 5/6
        (9, 26, 160),  # 24 x 8 x 5/6
        (7, 52, 240),
        (4, 52, 144),  # 48 x 4 x 3/4
        (5, 106, 408),  # 102 x 6 x 2/3
        (7, 106, 510),
        (7, 242, 1170),
        (11, 242, 1950),
    ],
)
def test_n_dbps_per_ru(mcs: int, tones: int, n_dbps: int) -> None:
    assert ru_data_bits_per_symbol(mcs, tones) == n_dbps


def test_ru_rate_26_tone_mcs7() -> None:
    # 120 bits per 12.8 + 1.6 us symbol = 8.33 Mb/s; 0.8 us GI: 8.82 Mb/s (the standard's 8.8)
    assert ru_data_rate(7, 26, 1.6) == pytest.approx(120 / 14.4e-6)
    assert ru_data_rate(7, 26, 0.8) / 1e6 == pytest.approx(8.82, abs=0.01)


def test_symbols_of_the_control_frame_per_ru() -> None:
    psdu = psdu_bytes(200, 26)  # delimiter 4 + header 26 + body 200 + FCS 4 = 234 -> 236
    assert psdu == 236
    bits = 8 * 236 + 16 + 6  # 1910
    assert ru_data_symbols(psdu, 7, 26) == 16  # ceil(1910 / 120)
    assert ru_data_symbols(psdu, 7, 52) == 8  # ceil(1910 / 240)
    assert ru_data_symbols(psdu, 7, 106) == 4  # ceil(1910 / 510)
    assert ru_data_symbols(psdu, 7, 242) == 2  # ceil(1910 / 1170)
    assert ru_data_symbols(psdu, 7, 26, "ldpc") == -(-(bits - 6) // 120)


def test_ru_for_users() -> None:
    assert [ru_for_users(m) for m in range(1, 10)] == [242, 106, 52, 52, 26, 26, 26, 26, 26]
    with pytest.raises(ValueError):
        ru_for_users(10)


def test_tb_preamble() -> None:
    # L-STF 8 + L-LTF 8 + L-SIG 4 + RL-SIG 4 + HE-SIG-A 8 + HE-STF 8 (TB) + HE-LTF + GI
    assert he_tb_preamble(2, 1.6) == pytest.approx(48 * US)
    assert he_tb_preamble(1, 1.6) == pytest.approx(44.8 * US)
    assert he_tb_preamble(4, 3.2) == pytest.approx(56 * US)


def test_sig_b_and_mu_preamble() -> None:
    # common 8 + 4 + 6 = 18 bits; user blocks of two 21-bit fields + 10; last odd block 21 + 10
    assert he_sig_b_bits(1) == 18 + 31
    assert he_sig_b_bits(2) == 18 + 52
    assert he_sig_b_bits(9) == 18 + 4 * 52 + 31  # 257
    assert he_sig_b_symbols(9, 0) == 10  # ceil(257 / 26)
    assert he_sig_b_symbols(9, 5) == 2  # ceil(257 / 208)
    assert he_sig_b_symbols(1, 0) == 2  # ceil(49 / 26)
    # 32 pre-HE + 10 x 4 SIG-B + HE-STF 4 + HE-LTF 6.4 + 1.6
    assert he_mu_preamble(9, 0, 2, 1.6) == pytest.approx(84 * US)


def test_trigger_and_multi_sta_block_ack_lengths() -> None:
    assert trigger_frame_bytes(1) == 16 + 8 + 6 + 4  # 34
    assert trigger_frame_bytes(9) == 82
    assert multi_sta_block_ack_bytes(1) == 18 + 12 + 4  # 34
    assert multi_sta_block_ack_bytes(9) == 130
    # 24 Mb/s: 96 bits per 4 us symbol; 16 + 8 L + 6 bits
    assert non_ht_duration(82, 24.0) == pytest.approx((20 + 4 * 8) * US)  # 678 bits: 8 symbols
    assert non_ht_duration(130, 24.0) == pytest.approx((20 + 4 * 12) * US)  # 1062 bits: 12


def test_uplink_exchange_nine_users() -> None:
    air = OfdmaAirtime(LinkConfig.from_dict({"access": {"mode": "ofdma"}}))
    ex = air.exchange(9)
    assert (ex.ru_tones, ex.data_symbols) == (26, 16)
    assert ex.announce == pytest.approx(52 * US)  # Trigger, 9 User Info fields
    assert ex.ppdu == pytest.approx((48 + 16 * 14.4) * US)  # 278.4 us
    assert ex.delivery == pytest.approx((52 + 16 + 278.4) * US)  # 346.4 us
    assert ex.response == pytest.approx(68 * US)
    assert ex.exchange == pytest.approx((346.4 + 16 + 68) * US)  # 430.4 us


def test_uplink_exchange_one_user_and_random_access() -> None:
    air = OfdmaAirtime(LinkConfig.from_dict({"access": {"mode": "ofdma"}}))
    one = air.exchange(1)
    assert one.ru_tones == 242
    assert one.exchange == pytest.approx((36 + 16 + 48 + 2 * 14.4 + 16 + 36) * US)  # 180.8 us
    ra = air.random_access  # one User Info field for the 9 contiguous RA-RUs
    assert ra.announce == pytest.approx(36 * US)
    assert ra.exchange == pytest.approx((36 + 16 + 278.4 + 16 + 68) * US)


def test_downlink_exchange_nine_users() -> None:
    air = OfdmaAirtime(LinkConfig.from_dict({"access": {"mode": "ofdma", "direction": "downlink"}}))
    ex = air.exchange(9)
    assert ex.ppdu == pytest.approx((84 + 16 * 14.4) * US)  # HE MU PPDU 314.4 us
    assert ex.delivery == ex.ppdu
    # BlockAck in an A-MPDU (36 bytes: 310 bits) on a 26-tone RU: 3 symbols in an HE TB PPDU
    assert ex.response == pytest.approx((48 + 3 * 14.4) * US)
    assert ex.exchange == pytest.approx((314.4 + 16 + 91.2) * US)


def test_packet_extension_and_fixed_ru() -> None:
    config = LinkConfig.from_dict(
        {"access": {"mode": "ofdma", "ru_tones": 52, "packet_extension_us": 16}}
    )
    air = OfdmaAirtime(config)
    assert config.access.max_users == 4
    for m in (1, 4):
        assert air.exchange(m).ru_tones == 52
        assert air.exchange(m).ppdu == pytest.approx((48 + 8 * 14.4 + 16) * US)
