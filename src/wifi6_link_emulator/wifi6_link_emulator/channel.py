"""Frame errors from SNR: impairments, a model-D effective-SNR mapping, an AWGN PER curve.

1. Hardware impairments degrade the SNR as added error-vector power (EVM-style):
   ``1/SNR_eff = 1/SNR + sigma_pn^2 + ICI_cfo + IRR``, with phase noise
   ``sigma_pn`` [rad], the inter-carrier interference of the residual CFO
   ``(pi eps)^2 / 3`` (``eps`` = residual CFO / subcarrier spacing 78.125 kHz)
   and the image of the IQ imbalance ``(g_err^2 + phi^2) / 4``.
2. Channel: an exponential power-delay profile with the RMS delay spread of
   TGn/TGax model D (50 ns), 10 ns taps, Rayleigh taps; per realisation the
   per-subcarrier SNRs are combined by the capacity effective-SNR mapping
   ``SNR_eff = 2^mean(log2(1 + SNR_k)) - 1``; ``rx_antennas`` independent
   branches are combined by MRC (default 2: a commodity 2x2 Wi-Fi 6 client).
3. AWGN PER: a waterfall anchored at the SNR the standard's minimum receiver
   sensitivity implies (10 % PER at a 4096-byte PSDU, Table 27-51:
   ``SNR = sensitivity + 174 - 10 log10(B) - NF 10 - implementation loss 5``).
   The post-decoding bit error rate falls one decade per dB from its value at
   that threshold (capped at 0.5); ``PER = 1 - (1 - BER)^(8 L)``.

The packet error rate is averaged over ``channel_realisations`` channel draws
(block fading, independent per attempt). See docs/latency_model.md.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wifi6_link_emulator.config import ChannelConfig, PhyConfig
from wifi6_link_emulator.phy import DATA_SUBCARRIERS

SUBCARRIER_SPACING = 78.125e3  # HE [Hz]
# IEEE 802.11ax-2021 Table 27-51 (20 MHz) minimum input sensitivity [dBm], HE-MCS 0-11
HE_MIN_SENSITIVITY_DBM = (-82, -79, -77, -74, -70, -66, -65, -64, -59, -57, -54, -52)
SENSITIVITY_NOISE_FIGURE_DB = 10.0
SENSITIVITY_IMPLEMENTATION_LOSS_DB = 5.0
SENSITIVITY_PSDU_BYTES = 4096
SENSITIVITY_PER = 0.1
WATERFALL_DB_PER_DECADE = 1.0
TAP_SPACING_NS = 10.0


def awgn_snr_threshold_db(mcs: int) -> float:
    """SNR [dB] at which an ideal receiver reaches 10 % PER for a 4096-byte PSDU."""
    noise_dbm = -174.0 + 10.0 * math.log10(20e6)
    return (
        HE_MIN_SENSITIVITY_DBM[mcs]
        - noise_dbm
        - SENSITIVITY_NOISE_FIGURE_DB
        - SENSITIVITY_IMPLEMENTATION_LOSS_DB
    )


def awgn_per(snr_db: ArrayLike, mcs: int, frame_bytes: int) -> NDArray[np.float64]:
    """Packet error rate in AWGN of a ``frame_bytes`` PSDU at ``snr_db`` [dB]."""
    gap_db = np.asarray(snr_db, dtype=np.float64) - awgn_snr_threshold_db(mcs)
    bits_ref = 8.0 * SENSITIVITY_PSDU_BYTES
    # per-bit error at the threshold, so that the reference PSDU has 10 % PER there
    ber_threshold = -math.expm1(math.log1p(-SENSITIVITY_PER) / bits_ref)
    ber = np.minimum(0.5, ber_threshold * 10.0 ** (-gap_db / WATERFALL_DB_PER_DECADE))
    return np.asarray(-np.expm1(8.0 * frame_bytes * np.log1p(-ber)), dtype=np.float64)


def impairment_error_power(channel: ChannelConfig, phy: PhyConfig) -> dict[str, float]:
    """Error-vector power of each impairment relative to the signal (linear)."""
    sigma = math.radians(channel.phase_noise_deg)
    cfo_hz = channel.cfo_ppm * 1e-6 * phy.carrier_frequency_ghz * 1e9 * channel.cfo_residual
    eps = cfo_hz / SUBCARRIER_SPACING
    gain_error = 10.0 ** (channel.iq_amplitude_db / 20.0) - 1.0
    phi = math.radians(channel.iq_phase_deg)
    return {
        "phase_noise": sigma**2,
        "cfo": (math.pi * eps) ** 2 / 3.0,
        "iq_imbalance": (gain_error**2 + phi**2) / 4.0,
    }


def impaired_snr_db(channel: ChannelConfig, phy: PhyConfig, snr_db: float | None = None) -> float:
    """SNR [dB] after adding the impairments' error power to the noise."""
    snr = 10.0 ** ((channel.snr_db if snr_db is None else snr_db) / 10.0)
    total = 1.0 / snr + sum(impairment_error_power(channel, phy).values())
    return -10.0 * math.log10(total)


def exponential_pdp(delay_spread_ns: float) -> NDArray[np.float64]:
    """Tap powers (sum 1) of an exponential profile with RMS delay spread [ns], 10 ns taps."""
    if delay_spread_ns <= 0.0:
        return np.ones(1)
    n_taps = max(2, math.ceil(8.0 * delay_spread_ns / TAP_SPACING_NS))
    delays = np.arange(n_taps) * TAP_SPACING_NS
    power = np.exp(-delays / delay_spread_ns)
    return np.asarray(power / power.sum(), dtype=np.float64)


def rms_delay_spread_ns(power: NDArray[np.float64]) -> float:
    """RMS delay spread [ns] of a 10-ns-spaced profile."""
    delays = np.arange(power.size) * TAP_SPACING_NS
    mean = float(np.sum(power * delays) / power.sum())
    return math.sqrt(float(np.sum(power * (delays - mean) ** 2) / power.sum()))


def effective_snr_db(
    snr_db: float,
    delay_spread_ns: float,
    bandwidth_mhz: int,
    n: int,
    rng: np.random.Generator,
    rx_antennas: int = 1,
) -> NDArray[np.float64]:
    """Capacity-ESM effective SNR [dB] of ``n`` Rayleigh realisations of the profile.

    With ``rx_antennas`` > 1 the receiver combines independent branches (MRC):
    the per-subcarrier gain is the sum of the branch gains.
    """
    power = exponential_pdp(delay_spread_ns)
    shape = (n * rx_antennas, power.size)
    # single precision throughout (2.5x faster): the result is a mean over n
    # realisations, and float32 moves it by about 1e-7 dB
    taps = np.empty(shape, dtype=np.complex64)
    taps.real = rng.standard_normal(shape, dtype=np.float32)
    taps.imag = rng.standard_normal(shape, dtype=np.float32)
    taps *= np.sqrt(power / 2.0).astype(np.float32)
    n_sd = DATA_SUBCARRIERS[bandwidth_mhz]
    freqs = (np.arange(n_sd) - n_sd / 2.0) * SUBCARRIER_SPACING
    delays = np.arange(power.size) * TAP_SPACING_NS * 1e-9
    steering = np.exp(-2j * np.pi * np.outer(delays, freqs)).astype(np.complex64)
    branch_gain = np.abs(taps @ steering)
    branch_gain *= branch_gain
    snr = branch_gain.reshape(n, rx_antennas, -1).sum(axis=1)
    snr *= np.float32(10.0 ** (snr_db / 10.0))
    snr += np.float32(1.0)
    capacity = np.log2(snr, out=snr).mean(axis=1, dtype=np.float64)
    return np.asarray(10.0 * np.log10(np.maximum(np.exp2(capacity) - 1.0, 1e-30)), dtype=np.float64)


def packet_error_rate(
    channel: ChannelConfig,
    phy: PhyConfig,
    frame_bytes: int,
    rng: np.random.Generator,
    snr_offset_db: float = 0.0,
) -> float:
    """Mean PER of one attempt for the configured channel (``snr_offset_db`` shifts the SNR)."""
    if channel.per_model == "none":
        return 0.0
    snr = impaired_snr_db(channel, phy, channel.snr_db - snr_offset_db)
    if channel.per_model == "awgn":
        return float(awgn_per(snr, phy.mcs, frame_bytes))
    eff = effective_snr_db(
        snr,
        channel.delay_spread_ns,
        phy.bandwidth_mhz,
        channel.channel_realisations,
        rng,
        channel.rx_antennas,
    )
    return float(np.mean(awgn_per(eff, phy.mcs, frame_bytes)))
