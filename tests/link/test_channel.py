"""Frame-error model: impairments as SNR loss, model-D profile, PER monotone in SNR."""

from __future__ import annotations

import math

import numpy as np

from wifi6_link_emulator.channel import (
    SENSITIVITY_PSDU_BYTES,
    awgn_per,
    awgn_snr_threshold_db,
    exponential_pdp,
    impaired_snr_db,
    impairment_error_power,
    packet_error_rate,
    rms_delay_spread_ns,
)
from wifi6_link_emulator.config import ChannelConfig, PhyConfig


def test_awgn_threshold_is_10_percent_at_the_sensitivity_length() -> None:
    for mcs in range(12):
        per = float(awgn_per(awgn_snr_threshold_db(mcs), mcs, SENSITIVITY_PSDU_BYTES))
        assert math.isclose(per, 0.1, rel_tol=1e-9)
    # the standard's sensitivity steps: MCS7 -64 dBm vs MCS0 -82 dBm -> 18 dB apart
    assert math.isclose(awgn_snr_threshold_db(7) - awgn_snr_threshold_db(0), 18.0)


def test_per_falls_with_snr_and_grows_with_length() -> None:
    snr = np.linspace(0, 40, 81)
    per = awgn_per(snr, 7, 236)
    assert np.all(np.diff(per) <= 0) and per[0] > 0.99 and per[-1] < 1e-6
    assert float(awgn_per(20.0, 7, 1500)) > float(awgn_per(20.0, 7, 236))


def test_impairments_lower_the_snr() -> None:
    channel, phy = ChannelConfig(), PhyConfig()
    powers = impairment_error_power(channel, phy)
    assert math.isclose(powers["phase_noise"], math.radians(1.0) ** 2)
    # 10 ppm at 5.2 GHz = 52 kHz, 1 % left: eps = 520 / 78125
    assert math.isclose(powers["cfo"], (math.pi * 520 / 78125) ** 2 / 3)
    assert 19.0 < impaired_snr_db(channel, phy) < 20.0
    clean = ChannelConfig(phase_noise_deg=0.0, cfo_ppm=0.0, iq_amplitude_db=0.0)
    assert math.isclose(impaired_snr_db(clean, phy), 20.0)


def test_model_d_delay_spread() -> None:
    assert abs(rms_delay_spread_ns(exponential_pdp(50.0)) - 50.0) < 2.0
    assert math.isclose(float(exponential_pdp(50.0).sum()), 1.0)


def test_fading_costs_snr_against_awgn() -> None:
    rng = np.random.default_rng(6)
    phy = PhyConfig()
    faded = packet_error_rate(ChannelConfig(snr_db=25.0), phy, 236, rng)
    awgn = packet_error_rate(ChannelConfig(snr_db=25.0, per_model="awgn"), phy, 236, rng)
    none = packet_error_rate(ChannelConfig(per_model="none"), phy, 236, rng)
    assert faded > awgn and none == 0.0
    worse = packet_error_rate(ChannelConfig(snr_db=15.0), phy, 236, rng)
    assert worse > faded
