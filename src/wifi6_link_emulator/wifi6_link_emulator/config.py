"""Configuration of the 802.11ax link model: section ``link`` of a scenario.

Every section is a declarative :class:`~wifi_nmpc_common.schema.Section`: each
field's description, unit and range are declared once and give ``from_dict``
(validates, rejects unknown keys, raises
:class:`~wifi_nmpc_common.errors.ConfigError` naming the dotted field and its
allowed range) and ``to_dict`` (round-trips); the rules across fields are in
each section's ``check`` (and ``prepare``). Times are seconds unless a field
name says otherwise (``*_us`` [us], ``*_ns`` [ns]).

``LinkConfig.from_dict({})`` is the paper's working point: 5.2 GHz, 20 MHz,
HE-MCS7 (64-QAM 5/6 as the standard defines it), 200-byte frames, SNR 20 dB,
8 stations, TWT wake interval 0.1 s. ``{"enabled": False}`` is an ideal link.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from wifi6_link_emulator.access import AccessConfig, check_ofdma_phy
from wifi6_link_emulator.config_sections import BurstConfig, TrafficConfig
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.schema import Section, setting, subsection
from wifi_nmpc_common.validation import require_int

# IEEE 802.11-2020 Table 9-155 default EDCA parameter set (non-AP STA):
# access category -> (AIFSN, CWmin, CWmax).
EDCA_ACCESS_CATEGORIES: dict[str, tuple[int, int, int]] = {
    "BK": (7, 15, 1023),
    "BE": (3, 15, 1023),
    "VI": (2, 7, 15),
    "VO": (2, 3, 7),
}
# The paper's contention window "CW in [16, 128]" with DIFS (AIFSN 2): no access
# category of the standard; selectable as access_category "custom" (the default
# values of cw_min/cw_max/aifsn are the paper's).
PAPER_CW_MIN = 16
PAPER_CW_MAX = 128
PAPER_AIFSN = 2

GUARD_INTERVALS_US = (0.8, 1.6, 3.2)
HE_LTF_TYPES = (1, 2, 4)
# HE SU PPDU: allowed (HE-LTF type, GI [us]) combinations (IEEE 802.11ax-2021 27.3.11.10).
HE_SU_LTF_GI = {(1, 0.8), (2, 0.8), (2, 1.6), (4, 0.8), (4, 3.2)}
BANDWIDTHS_MHZ = (20, 40, 80)
NON_HT_RATES_MBPS = (6.0, 9.0, 12.0, 18.0, 24.0, 36.0, 48.0, 54.0)


@dataclass(frozen=True)
class PhyConfig(Section):
    """HE SU PPDU parameters of the control frames (IEEE 802.11ax-2021 clause 27)."""

    FIELD = "link.phy"

    mcs: int = setting(7, "HE-MCS index (7 = 64-QAM rate 5/6)", low=0, high=11)
    bandwidth_mhz: int = setting(
        20,
        "channel width (242-, 484-, 996-tone RU)",
        "MHz",
        numbers=tuple(float(b) for b in BANDWIDTHS_MHZ),
    )
    guard_interval_us: float = setting(
        0.8, "guard interval of data and HE-LTF symbols", "us", numbers=GUARD_INTERVALS_US
    )
    he_ltf: int = setting(
        2,
        "HE-LTF type: 1 (1x, 3.2 us), 2 (2x, 6.4 us) or 4 (4x, 12.8 us); an HE SU "
        "combination with guard_interval_us",
        numbers=HE_LTF_TYPES,
    )
    coding: str = setting(
        "bcc",
        "FEC: bcc (6 tail bits; RUs up to 242 tones and MCS 0-9) or ldpc",
        choices=("bcc", "ldpc"),
    )
    spatial_streams: int = setting(1, "number of spatial streams", low=1, high=8)
    payload_bytes: int = setting(
        200, "frame body (the control message)", "bytes", low=1, high=11454
    )
    mac_header_bytes: int = setting(
        26, "MAC header (QoS Data: 26; +4 with HT Control)", "bytes", low=10, high=64
    )
    ack: str = setting(
        "ack",
        "response frame: ack (14 bytes) or block_ack (compressed BlockAck, 32 bytes)",
        choices=("ack", "block_ack"),
    )
    ack_rate_mbps: float = setting(
        24.0, "non-HT rate of the response frame", "Mb/s", numbers=NON_HT_RATES_MBPS
    )
    carrier_frequency_ghz: float = setting(
        5.2,
        "carrier frequency, in [2.4, 2.5] or [5.15, 7.125]; 2.4-2.5 GHz uses SIFS 10 us + "
        "6 us signal extension",
        "GHz",
        low=2.4,
        high=7.125,
    )

    def check(self, field: str) -> None:
        """An HE SU LTF + GI combination, BCC only where defined, no carrier in the gap."""
        ltf, gi = self.he_ltf, self.guard_interval_us
        if (ltf, gi) not in HE_SU_LTF_GI:
            raise ConfigError(
                f"{field}.he_ltf",
                f"{ltf}x HE-LTF with {gi} us GI is not an HE SU combination; allowed "
                f"(he_ltf, guard_interval_us): {sorted(HE_SU_LTF_GI)}",
            )
        if self.coding == "bcc" and (self.bandwidth_mhz > 20 or self.mcs > 9):
            raise ConfigError(
                f"{field}.coding",
                "BCC is only defined for RUs up to 242 tones (20 MHz) and MCS 0-9; use 'ldpc'",
            )
        fc = self.carrier_frequency_ghz
        if 2.5 < fc < 5.15:
            raise ConfigError(
                f"{field}.carrier_frequency_ghz",
                f"must be in [2.4, 2.5] or [5.15, 7.125], got {fc}",
            )


CUSTOM_ONLY = ("cw_min", "cw_max", "aifsn")
"""Contention fields given only with ``access_category: custom`` (the others fix them)."""


@dataclass(frozen=True)
class ContentionConfig(Section):
    """EDCA/DCF contention among the stations of the BSS."""

    FIELD = "link.contention"

    n_stations: int = setting(
        8, "stations contending (the robot's station included)", low=1, high=1024
    )
    access_category: str = setting(
        "custom",
        "BE, BK, VI, VO (standard EDCA parameters) or custom (cw_min/cw_max/aifsn)",
        choices=(*EDCA_ACCESS_CATEGORIES, "custom"),
    )
    cw_min: int = setting(
        PAPER_CW_MIN,
        "custom CWmin (backoff uniform in [0, CW]); default: the paper's 16; only with custom",
        low=1,
        high=1023,
    )
    cw_max: int = setting(
        PAPER_CW_MAX,
        "custom CWmax, in [cw_min, 32767]; default: the paper's 128; only with custom",
    )
    aifsn: int = setting(
        PAPER_AIFSN, "custom AIFSN (2 = DIFS as the paper's DCF); only with custom", low=1, high=15
    )
    retry_limit: int = setting(
        7,
        "transmission attempts before the frame is dropped (dot11ShortRetryLimit)",
        low=1,
        high=255,
    )
    other_traffic: str = setting(
        "periodic",
        "traffic of the other stations",
        choices=("periodic", "poisson", "saturated"),
    )
    other_load_hz: float = setting(
        10.0,
        "offered load of each other station (periodic: 1/period)",
        "packets/s",
        low=0.0,
        high=1e6,
    )
    other_load_mbps: float | None = setting(
        None,
        "uplink offered load of each other station; set, it replaces other_load_hz "
        "(give one of the two)",
        "Mb/s",
        low=0.0,
        high=1000.0,
    )
    other_frame_bytes: tuple[int, ...] = setting(
        (),
        "frame bodies of the other stations' frames; empty: the robot's payload_bytes",
        "bytes",
        low=1,
        high=11454,
    )
    other_frame_weights: tuple[float, ...] = setting(
        (),
        "probabilities of other_frame_bytes, one weight >= 0 per entry with a positive sum "
        "(empty: equal)",
        low=0.0,
        high=1e9,
    )
    downlink_load_mbps: float = setting(
        0.0,
        "downlink offered load from the AP to each other station",
        "Mb/s",
        low=0.0,
        high=1000.0,
    )

    def other_frame_rate(self, payload_bytes: int) -> float:
        """Uplink frames per second of each other station [1/s]."""
        if self.other_load_mbps is None:
            return self.other_load_hz
        return self.other_load_mbps * 1e6 / (8.0 * self.mean_other_frame_bytes(payload_bytes))

    def downlink_frame_rate(self, payload_bytes: int) -> float:
        """Downlink frames per second to each other station [1/s]."""
        return self.downlink_load_mbps * 1e6 / (8.0 * self.mean_other_frame_bytes(payload_bytes))

    def other_frame_mix(self, payload_bytes: int) -> tuple[tuple[int, ...], tuple[float, ...]]:
        """(frame bodies [bytes], probabilities) of the other stations' frames."""
        sizes = self.other_frame_bytes or (payload_bytes,)
        weights = self.other_frame_weights or tuple(1.0 for _ in sizes)
        total = sum(weights)
        return sizes, tuple(w / total for w in weights)

    def mean_other_frame_bytes(self, payload_bytes: int) -> float:
        """Mean frame body of the other stations' frames [bytes]."""
        sizes, weights = self.other_frame_mix(payload_bytes)
        return sum(b * w for b, w in zip(sizes, weights, strict=True))

    @classmethod
    def prepare(cls, data: Mapping[str, Any], field: str) -> Mapping[str, Any]:
        """A standard access category fixes cw_min/cw_max/aifsn; one of the two load forms."""
        category = data.get("access_category", "custom")
        if isinstance(category, str) and category in EDCA_ACCESS_CATEGORIES:
            for key in CUSTOM_ONLY:
                if key in data:
                    raise ConfigError(
                        f"{field}.{key}",
                        f"only allowed with access_category 'custom' ({category} fixes it)",
                    )
            aifsn, cw_min, cw_max = EDCA_ACCESS_CATEGORIES[category]
            data = {**data, "cw_min": cw_min, "cw_max": cw_max, "aifsn": aifsn}
        if data.get("other_load_mbps") is not None and "other_load_hz" in data:
            raise ConfigError(
                f"{field}.other_load_mbps",
                f"give either other_load_mbps or other_load_hz, not both (in {field})",
            )
        return data

    def check(self, field: str) -> None:
        """cw_max >= cw_min; one frame weight per frame size, with a positive sum."""
        require_int(f"{field}.cw_max", self.cw_max, self.cw_min, 32767)
        sizes, weights = self.other_frame_bytes, self.other_frame_weights
        if weights and (len(weights) != len(sizes) or sum(weights) <= 0.0):
            raise ConfigError(
                f"{field}.other_frame_weights",
                f"must hold one weight >= 0 per other_frame_bytes entry ({len(sizes)}), "
                "with a positive sum",
            )

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form that :meth:`from_dict` accepts (only the keys it may be given)."""
        out = super().to_dict()
        if self.access_category != "custom":
            for key in CUSTOM_ONLY:
                del out[key]
        if self.other_load_mbps is None:
            del out["other_load_mbps"]
        else:
            del out["other_load_hz"]
        return out


@dataclass(frozen=True)
class ChannelConfig(Section):
    """Radio channel, frame-error model and hardware impairments."""

    FIELD = "link.channel"

    snr_db: float = setting(20.0, "mean SNR at the receiver", "dB", low=-10.0, high=60.0)
    per_model: str = setting(
        "model_d_esm",
        "model_d_esm (TGn/TGax model D PDP + effective-SNR mapping), awgn or none",
        choices=("model_d_esm", "awgn", "none"),
    )
    delay_spread_ns: float = setting(
        50.0,
        "RMS delay spread of the power-delay profile (model D: 50)",
        "ns",
        low=0.0,
        high=1000.0,
    )
    channel_realisations: int = setting(
        2000, "channel realisations averaged for the packet error rate", low=16, high=1_000_000
    )
    rx_antennas: int = setting(
        2, "receive antennas combined by MRC; SNR is per antenna", low=1, high=8
    )
    phase_noise_deg: float = setting(1.0, "RMS phase noise", "deg", low=0.0, high=30.0)
    cfo_ppm: float = setting(10.0, "carrier frequency offset", "ppm", low=0.0, high=100.0)
    cfo_residual: float = setting(
        0.01, "fraction of the CFO left after preamble-based correction", low=0.0, high=1.0
    )
    iq_amplitude_db: float = setting(0.1, "IQ amplitude imbalance", "dB", low=0.0, high=3.0)
    iq_phase_deg: float = setting(0.0, "IQ phase imbalance", "deg", low=0.0, high=10.0)
    agc_settling_us: float = setting(
        3.0, "AGC settling added per transmission attempt", "us", low=0.0, high=100.0
    )


WAKE_DURATION = 0.005
"""Default nominal minimum TWT wake duration [s] (the wake interval when that is shorter)."""


@dataclass(frozen=True)
class TwtConfig(Section):
    """TWT schedule of the robot's station and of the others.

    ``agreement`` "broadcast": one broadcast TWT schedule, every station wakes
    at the same SP start. "individual": individual agreements whose wake times
    are staggered over ``wake_offsets`` offsets ``wake_interval / wake_offsets``
    apart, the stations spread evenly over them (the robot's SP is shared by
    ``ceil(n_stations / wake_offsets)`` stations, itself included).
    """

    FIELD = "link.twt"

    enabled: bool = setting(True, "TWT on (false: the station is always awake)")
    wake_interval: float = setting(
        0.1, "TWT wake interval (the paper's SP)", "s", low=0.0, high=3600.0, low_open=True
    )
    wake_duration: float = setting(
        WAKE_DURATION,
        "nominal minimum TWT wake duration, in (0, wake_interval] and at most "
        "wake_interval / wake_offsets (default: 0.005 or the wake interval if shorter)",
        "s",
    )
    phase: float = setting(
        0.0, "start of the first wake window on the link's clock, in [0, wake_interval)", "s"
    )
    agreement: str = setting(
        "broadcast",
        "broadcast (all stations wake together) or individual (staggered wake offsets)",
        choices=("broadcast", "individual"),
    )
    wake_offsets: int = setting(
        1,
        "individual agreements: distinct wake offsets the stations are spread over "
        "(1 with broadcast)",
        low=1,
        high=1024,
    )

    def stations_per_sp(self, n_stations: int) -> int:
        """Stations whose SP is the robot's (itself included)."""
        if self.agreement == "broadcast":
            return n_stations
        return math.ceil(n_stations / self.wake_offsets)

    @classmethod
    def prepare(cls, data: Mapping[str, Any], field: str) -> Mapping[str, Any]:
        """``wake_duration`` defaults to 0.005 s or the wake interval if that is shorter."""
        interval = data.get("wake_interval", 0.1)
        if "wake_duration" in data or isinstance(interval, bool):
            return data
        if not isinstance(interval, (int, float)):
            return data  # wake_interval's own check names it
        return {**data, "wake_duration": min(WAKE_DURATION, interval)}

    def check(self, field: str) -> None:
        """Duration and phase within the interval; SPs of different offsets do not overlap."""
        interval, duration, offsets = self.wake_interval, self.wake_duration, self.wake_offsets
        if not 0.0 < duration <= interval:
            raise ConfigError(
                f"{field}.wake_duration",
                f"must be in (0, {interval:g}] (at most {field}.wake_interval), got {duration:g}",
            )
        if not 0.0 <= self.phase < interval:
            raise ConfigError(
                f"{field}.phase",
                f"must be in [0, {interval:g}) (below {field}.wake_interval), got {self.phase:g}",
            )
        if self.agreement == "broadcast" and offsets != 1:
            raise ConfigError(
                f"{field}.wake_offsets", f"must be 1 with agreement 'broadcast', got {offsets}"
            )
        if duration > interval / offsets * (1.0 + 1e-12):
            raise ConfigError(
                f"{field}.wake_duration",
                f"must be at most wake_interval / wake_offsets = {interval / offsets:g} "
                f"(SPs of different offsets must not overlap), got {duration:g}",
            )


@dataclass(frozen=True)
class LinkConfig(Section):
    """Section ``link`` of a scenario: the whole 802.11ax link model."""

    FIELD = "link"

    enabled: bool = setting(True, "false: ideal link (zero delay, no loss)")
    phy: PhyConfig = subsection(PhyConfig, "HE SU PPDU of the control frames")
    contention: ContentionConfig = subsection(ContentionConfig, "EDCA/DCF contention of the BSS")
    channel: ChannelConfig = subsection(ChannelConfig, "radio channel and impairments")
    twt: TwtConfig = subsection(TwtConfig, "TWT schedule")
    traffic: TrafficConfig = subsection(TrafficConfig, "the robot's own control traffic")
    burst: BurstConfig = subsection(BurstConfig, "burst model of the per-packet outcome")
    access: AccessConfig = subsection(AccessConfig, "SU EDCA or OFDMA access")

    def check(self, field: str) -> None:
        """OFDMA at 20 MHz only, 1024-QAM only on 242-tone RUs."""
        check_ofdma_phy(self.access, self.phy.bandwidth_mhz, self.phy.mcs, field)

    def updated(self, changes: Mapping[str, Any]) -> LinkConfig:
        """A validated copy with some fields replaced (sections are merged).

        ``config.updated({"twt": {"wake_interval": 0.19}})``.
        """
        data = self.to_dict()
        for section, values in changes.items():
            if isinstance(data.get(section), dict) and isinstance(values, Mapping):
                merged = {**data[section], **values}
                if section == "contention" and merged.get("access_category") != "custom":
                    for key in CUSTOM_ONLY:
                        if key not in values:
                            merged.pop(key, None)
                if section == "contention":
                    # one of the two load forms: the one just given wins
                    if values.get("other_load_mbps") is not None:
                        merged.pop("other_load_hz", None)
                    elif "other_load_hz" in values:
                        merged.pop("other_load_mbps", None)
                if section == "access" and "ru_tones" in values and "max_users" not in values:
                    merged.pop("max_users", None)  # its default depends on the RU size
                data[section] = merged
            else:
                data[section] = values
        return LinkConfig.from_dict(data)


__all__ = [
    "BurstConfig",
    "ChannelConfig",
    "ContentionConfig",
    "LinkConfig",
    "PhyConfig",
    "TrafficConfig",
    "TwtConfig",
]
