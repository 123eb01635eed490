"""Configuration of the 802.11ax link model: section ``link`` of a scenario.

Every section is a frozen dataclass with ``from_dict`` (validates, rejects
unknown keys, raises :class:`~wifi_nmpc_common.errors.ConfigError` naming the
dotted field and its allowed range) and ``to_dict`` (round-trips). Times are
seconds unless a field name says otherwise (``*_us`` [us], ``*_ns`` [ns]).

``LinkConfig.from_dict({})`` is the paper's working point: 5.2 GHz, 20 MHz,
HE-MCS7 (64-QAM 5/6 as the standard defines it), 200-byte frames, SNR 20 dB,
8 stations, TWT wake interval 0.1 s. ``{"enabled": False}`` is an ideal link.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from wifi6_link_emulator.access import AccessConfig, check_ofdma_phy
from wifi6_link_emulator.config_sections import (
    BurstConfig,
    TrafficConfig,
    _choice_number,
    _names,
    _Section,
    _section,
    _sequence,
)
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.validation import (
    require_bool,
    require_choice,
    require_int,
    require_number,
    require_range,
)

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
class PhyConfig(_Section):
    """HE SU PPDU parameters of the control frames (IEEE 802.11ax-2021 clause 27)."""

    mcs: int = 7
    """HE-MCS index, 0-11 (7 = 64-QAM rate 5/6)."""
    bandwidth_mhz: int = 20
    """Channel width [MHz]: 20, 40 or 80 (242-, 484-, 996-tone RU)."""
    guard_interval_us: float = 0.8
    """Guard interval of data and HE-LTF symbols [us]: 0.8, 1.6, 3.2."""
    he_ltf: int = 2
    """HE-LTF type: 1 (1x, 3.2 us), 2 (2x, 6.4 us) or 4 (4x, 12.8 us)."""
    coding: str = "bcc"
    """FEC: "bcc" (6 tail bits) or "ldpc"."""
    spatial_streams: int = 1
    """Number of spatial streams, 1-8."""
    payload_bytes: int = 200
    """Frame body (the control message) [bytes]."""
    mac_header_bytes: int = 26
    """MAC header [bytes] (QoS Data: 26; +4 with HT Control)."""
    ack: str = "ack"
    """Response frame: "ack" (14 bytes) or "block_ack" (compressed BlockAck, 32 bytes)."""
    ack_rate_mbps: float = 24.0
    """Non-HT rate of the response frame [Mb/s]."""
    carrier_frequency_ghz: float = 5.2
    """Carrier frequency [GHz]; 2.4-2.5 GHz uses SIFS 10 us + 6 us signal extension."""

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], field: str = "link.phy") -> PhyConfig:
        """Validate ``data`` into a :class:`PhyConfig`."""
        data = _section(field, data, _names(cls))
        d = cls()
        mcs = require_int(f"{field}.mcs", data.get("mcs", d.mcs), 0, 11)
        bandwidth = int(
            _choice_number(
                f"{field}.bandwidth_mhz",
                data.get("bandwidth_mhz", d.bandwidth_mhz),
                tuple(float(b) for b in BANDWIDTHS_MHZ),
            )
        )
        gi = _choice_number(
            f"{field}.guard_interval_us",
            data.get("guard_interval_us", d.guard_interval_us),
            GUARD_INTERVALS_US,
        )
        ltf = require_int(f"{field}.he_ltf", data.get("he_ltf", d.he_ltf))
        if ltf not in HE_LTF_TYPES:
            raise ConfigError(f"{field}.he_ltf", f"must be one of {list(HE_LTF_TYPES)}, got {ltf}")
        if (ltf, gi) not in HE_SU_LTF_GI:
            raise ConfigError(
                f"{field}.he_ltf",
                f"{ltf}x HE-LTF with {gi} us GI is not an HE SU combination; allowed "
                f"(he_ltf, guard_interval_us): {sorted(HE_SU_LTF_GI)}",
            )
        coding = require_choice(f"{field}.coding", data.get("coding", d.coding), ("bcc", "ldpc"))
        if coding == "bcc" and (bandwidth > 20 or mcs > 9):
            raise ConfigError(
                f"{field}.coding",
                "BCC is only defined for RUs up to 242 tones (20 MHz) and MCS 0-9; use 'ldpc'",
            )
        n_ss = require_int(f"{field}.spatial_streams", data.get("spatial_streams", 1), 1, 8)
        payload = require_int(f"{field}.payload_bytes", data.get("payload_bytes", 200), 1, 11454)
        header = require_int(f"{field}.mac_header_bytes", data.get("mac_header_bytes", 26), 10, 64)
        ack = require_choice(f"{field}.ack", data.get("ack", d.ack), ("ack", "block_ack"))
        ack_rate = _choice_number(
            f"{field}.ack_rate_mbps", data.get("ack_rate_mbps", d.ack_rate_mbps), NON_HT_RATES_MBPS
        )
        fc = require_range(
            f"{field}.carrier_frequency_ghz",
            data.get("carrier_frequency_ghz", d.carrier_frequency_ghz),
            2.4,
            7.125,
        )
        if 2.5 < fc < 5.15:
            raise ConfigError(
                f"{field}.carrier_frequency_ghz",
                f"must be in [2.4, 2.5] or [5.15, 7.125], got {fc}",
            )
        return cls(mcs, bandwidth, gi, ltf, coding, n_ss, payload, header, ack, ack_rate, fc)


@dataclass(frozen=True)
class ContentionConfig(_Section):
    """EDCA/DCF contention among the stations of the BSS."""

    n_stations: int = 8
    """Stations contending (the robot's station included), >= 1."""
    access_category: str = "custom"
    """"BE", "BK", "VI", "VO" (standard EDCA parameters) or "custom" (cw_min/cw_max/aifsn)."""
    cw_min: int = PAPER_CW_MIN
    """Custom CWmin (backoff uniform in [0, CW]); default: the paper's 16. Only with "custom"."""
    cw_max: int = PAPER_CW_MAX
    """Custom CWmax; default: the paper's 128. Only with "custom"."""
    aifsn: int = PAPER_AIFSN
    """Custom AIFSN (2 = DIFS as the paper's DCF). Only with "custom"."""
    retry_limit: int = 7
    """Transmission attempts before the frame is dropped (dot11ShortRetryLimit), 1-255."""
    other_traffic: str = "periodic"
    """Traffic of the other stations: "periodic", "poisson" or "saturated"."""
    other_load_hz: float = 10.0
    """Offered load of each other station [packets/s] (periodic: 1/period), >= 0."""
    other_load_mbps: float | None = None
    """Uplink offered load of each other station [Mb/s]; set, it replaces ``other_load_hz``."""
    other_frame_bytes: tuple[int, ...] = ()
    """Frame bodies of the other stations' frames [bytes]; empty: the robot's ``payload_bytes``."""
    other_frame_weights: tuple[float, ...] = ()
    """Probabilities of ``other_frame_bytes`` (empty: equal)."""
    downlink_load_mbps: float = 0.0
    """Downlink offered load from the AP to each other station [Mb/s], >= 0."""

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
    def from_dict(cls, data: Mapping[str, Any], field: str = "link.contention") -> ContentionConfig:
        """Validate ``data`` into a :class:`ContentionConfig`."""
        data = _section(field, data, _names(cls))
        d = cls()
        n = require_int(f"{field}.n_stations", data.get("n_stations", d.n_stations), 1, 1024)
        ac = require_choice(
            f"{field}.access_category",
            data.get("access_category", d.access_category),
            (*EDCA_ACCESS_CATEGORIES, "custom"),
        )
        if ac != "custom":
            for key in ("cw_min", "cw_max", "aifsn"):
                if key in data:
                    raise ConfigError(
                        f"{field}.{key}",
                        f"only allowed with access_category 'custom' ({ac} fixes it)",
                    )
            aifsn, cw_min, cw_max = EDCA_ACCESS_CATEGORIES[ac]
        else:
            cw_min = require_int(f"{field}.cw_min", data.get("cw_min", d.cw_min), 1, 1023)
            cw_max = require_int(f"{field}.cw_max", data.get("cw_max", d.cw_max), cw_min, 32767)
            aifsn = require_int(f"{field}.aifsn", data.get("aifsn", d.aifsn), 1, 15)
        retry = require_int(f"{field}.retry_limit", data.get("retry_limit", d.retry_limit), 1, 255)
        other = require_choice(
            f"{field}.other_traffic",
            data.get("other_traffic", d.other_traffic),
            ("periodic", "poisson", "saturated"),
        )
        load = require_range(
            f"{field}.other_load_hz", data.get("other_load_hz", d.other_load_hz), 0.0, 1e6
        )
        mbps: float | None = None
        if data.get("other_load_mbps") is not None:
            if "other_load_hz" in data:
                raise ConfigError(
                    f"{field}.other_load_mbps",
                    f"give either other_load_mbps or other_load_hz, not both (in {field})",
                )
            mbps = require_range(f"{field}.other_load_mbps", data["other_load_mbps"], 0.0, 1000.0)
        sizes = tuple(
            require_int(f"{field}.other_frame_bytes[{i}]", b, 1, 11454)
            for i, b in enumerate(
                _sequence(f"{field}.other_frame_bytes", data, "other_frame_bytes")
            )
        )
        weights = tuple(
            require_range(f"{field}.other_frame_weights[{i}]", w, 0.0, 1e9)
            for i, w in enumerate(
                _sequence(f"{field}.other_frame_weights", data, "other_frame_weights")
            )
        )
        if weights and (len(weights) != len(sizes) or sum(weights) <= 0.0):
            raise ConfigError(
                f"{field}.other_frame_weights",
                f"must hold one weight >= 0 per other_frame_bytes entry ({len(sizes)}), "
                "with a positive sum",
            )
        downlink = require_range(
            f"{field}.downlink_load_mbps",
            data.get("downlink_load_mbps", d.downlink_load_mbps),
            0.0,
            1000.0,
        )
        return cls(n, ac, cw_min, cw_max, aifsn, retry, other, load, mbps, sizes, weights, downlink)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form that :meth:`from_dict` accepts."""
        out = dataclasses.asdict(self)
        if self.access_category != "custom":
            for key in ("cw_min", "cw_max", "aifsn"):
                del out[key]
        if self.other_load_mbps is None:
            del out["other_load_mbps"]
        else:
            del out["other_load_hz"]
        out["other_frame_bytes"] = list(self.other_frame_bytes)
        out["other_frame_weights"] = list(self.other_frame_weights)
        return out


@dataclass(frozen=True)
class ChannelConfig(_Section):
    """Radio channel, frame-error model and hardware impairments."""

    snr_db: float = 20.0
    """Mean SNR at the receiver [dB], in [-10, 60]."""
    per_model: str = "model_d_esm"
    """"model_d_esm" (TGn/TGax model D PDP + effective-SNR mapping), "awgn" or "none"."""
    delay_spread_ns: float = 50.0
    """RMS delay spread of the power-delay profile [ns] (model D: 50)."""
    channel_realisations: int = 2000
    """Channel realisations averaged for the packet error rate."""
    rx_antennas: int = 2
    """Receive antennas combined by MRC (1-8); SNR is per antenna."""
    phase_noise_deg: float = 1.0
    """RMS phase noise [deg]."""
    cfo_ppm: float = 10.0
    """Carrier frequency offset [ppm]."""
    cfo_residual: float = 0.01
    """Fraction of the CFO left after preamble-based correction, in [0, 1]."""
    iq_amplitude_db: float = 0.1
    """IQ amplitude imbalance [dB]."""
    iq_phase_deg: float = 0.0
    """IQ phase imbalance [deg]."""
    agc_settling_us: float = 3.0
    """AGC settling added per transmission attempt [us]."""

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], field: str = "link.channel") -> ChannelConfig:
        """Validate ``data`` into a :class:`ChannelConfig`."""
        data = _section(field, data, _names(cls))
        d = cls()

        def num(key: str, low: float, high: float) -> float:
            return require_range(f"{field}.{key}", data.get(key, getattr(d, key)), low, high)

        per_model = require_choice(
            f"{field}.per_model",
            data.get("per_model", d.per_model),
            ("model_d_esm", "awgn", "none"),
        )
        realisations = require_int(
            f"{field}.channel_realisations",
            data.get("channel_realisations", d.channel_realisations),
            16,
            1_000_000,
        )
        rx = require_int(f"{field}.rx_antennas", data.get("rx_antennas", d.rx_antennas), 1, 8)
        return cls(
            snr_db=num("snr_db", -10.0, 60.0),
            per_model=per_model,
            delay_spread_ns=num("delay_spread_ns", 0.0, 1000.0),
            channel_realisations=realisations,
            rx_antennas=rx,
            phase_noise_deg=num("phase_noise_deg", 0.0, 30.0),
            cfo_ppm=num("cfo_ppm", 0.0, 100.0),
            cfo_residual=num("cfo_residual", 0.0, 1.0),
            iq_amplitude_db=num("iq_amplitude_db", 0.0, 3.0),
            iq_phase_deg=num("iq_phase_deg", 0.0, 10.0),
            agc_settling_us=num("agc_settling_us", 0.0, 100.0),
        )


@dataclass(frozen=True)
class TwtConfig(_Section):
    """TWT schedule of the robot's station and of the others.

    ``agreement`` "broadcast": one broadcast TWT schedule, every station wakes
    at the same SP start. "individual": individual agreements whose wake times
    are staggered over ``wake_offsets`` offsets ``wake_interval / wake_offsets``
    apart, the stations spread evenly over them (the robot's SP is shared by
    ``ceil(n_stations / wake_offsets)`` stations, itself included).
    """

    enabled: bool = True
    wake_interval: float = 0.1
    """TWT wake interval [s] (the paper's "SP"), > 0."""
    wake_duration: float = 0.005
    """Nominal minimum TWT wake duration [s], in (0, wake_interval]."""
    phase: float = 0.0
    """Start of the first wake window on the link's clock [s], in [0, wake_interval)."""
    agreement: str = "broadcast"
    """"broadcast" (all stations wake together) or "individual" (staggered wake offsets)."""
    wake_offsets: int = 1
    """Individual agreements: distinct wake offsets the stations are spread over, >= 1."""

    def stations_per_sp(self, n_stations: int) -> int:
        """Stations whose SP is the robot's (itself included)."""
        if self.agreement == "broadcast":
            return n_stations
        return math.ceil(n_stations / self.wake_offsets)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], field: str = "link.twt") -> TwtConfig:
        """Validate ``data`` into a :class:`TwtConfig`."""
        data = _section(field, data, _names(cls))
        d = cls()
        enabled = require_bool(f"{field}.enabled", data.get("enabled", d.enabled))
        interval = require_range(
            f"{field}.wake_interval",
            data.get("wake_interval", d.wake_interval),
            0.0,
            3600.0,
            low_open=True,
        )
        duration_value = data.get("wake_duration", min(d.wake_duration, interval))
        duration = require_number(f"{field}.wake_duration", duration_value)
        if not 0.0 < duration <= interval:
            raise ConfigError(
                f"{field}.wake_duration",
                f"must be in (0, {interval:g}] (at most {field}.wake_interval), got {duration:g}",
            )
        phase = require_number(f"{field}.phase", data.get("phase", d.phase))
        if not 0.0 <= phase < interval:
            raise ConfigError(
                f"{field}.phase",
                f"must be in [0, {interval:g}) (below {field}.wake_interval), got {phase:g}",
            )
        agreement = require_choice(
            f"{field}.agreement", data.get("agreement", d.agreement), ("broadcast", "individual")
        )
        offsets = require_int(
            f"{field}.wake_offsets", data.get("wake_offsets", d.wake_offsets), 1, 1024
        )
        if agreement == "broadcast" and offsets != 1:
            raise ConfigError(
                f"{field}.wake_offsets", f"must be 1 with agreement 'broadcast', got {offsets}"
            )
        if duration > interval / offsets * (1.0 + 1e-12):
            raise ConfigError(
                f"{field}.wake_duration",
                f"must be at most wake_interval / wake_offsets = {interval / offsets:g} "
                f"(SPs of different offsets must not overlap), got {duration:g}",
            )
        return cls(enabled, interval, duration, phase, agreement, offsets)


@dataclass(frozen=True)
class LinkConfig:
    """Section ``link`` of a scenario: the whole 802.11ax link model."""

    enabled: bool = True
    """False: ideal link (zero delay, no loss)."""
    phy: PhyConfig = dataclasses.field(default_factory=PhyConfig)
    contention: ContentionConfig = dataclasses.field(default_factory=ContentionConfig)
    channel: ChannelConfig = dataclasses.field(default_factory=ChannelConfig)
    twt: TwtConfig = dataclasses.field(default_factory=TwtConfig)
    traffic: TrafficConfig = dataclasses.field(default_factory=TrafficConfig)
    burst: BurstConfig = dataclasses.field(default_factory=BurstConfig)
    access: AccessConfig = dataclasses.field(default_factory=AccessConfig)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], field: str = "link") -> LinkConfig:
        """Validate ``data`` (a scenario's ``link`` section) into a :class:`LinkConfig`."""
        data = _section(field, data, _names(cls))
        enabled = require_bool(f"{field}.enabled", data.get("enabled", True))
        phy = PhyConfig.from_dict(data.get("phy", {}), f"{field}.phy")
        access = AccessConfig.from_dict(data.get("access", {}), f"{field}.access")
        check_ofdma_phy(access, phy.bandwidth_mhz, phy.mcs, field)
        return cls(
            enabled=enabled,
            phy=phy,
            contention=ContentionConfig.from_dict(
                data.get("contention", {}), f"{field}.contention"
            ),
            channel=ChannelConfig.from_dict(data.get("channel", {}), f"{field}.channel"),
            twt=TwtConfig.from_dict(data.get("twt", {}), f"{field}.twt"),
            traffic=TrafficConfig.from_dict(data.get("traffic", {}), f"{field}.traffic"),
            burst=BurstConfig.from_dict(data.get("burst", {}), f"{field}.burst"),
            access=access,
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form that :meth:`from_dict` accepts (round-trips)."""
        return {
            "enabled": self.enabled,
            "phy": self.phy.to_dict(),
            "contention": self.contention.to_dict(),
            "channel": self.channel.to_dict(),
            "twt": self.twt.to_dict(),
            "traffic": self.traffic.to_dict(),
            "burst": self.burst.to_dict(),
            "access": self.access.to_dict(),
        }

    def updated(self, changes: Mapping[str, Any]) -> LinkConfig:
        """A validated copy with some fields replaced (sections are merged).

        ``config.updated({"twt": {"wake_interval": 0.19}})``.
        """
        data = self.to_dict()
        for section, values in changes.items():
            if isinstance(data.get(section), dict) and isinstance(values, Mapping):
                merged = {**data[section], **values}
                if section == "contention" and merged.get("access_category") != "custom":
                    for key in ("cw_min", "cw_max", "aifsn"):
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
