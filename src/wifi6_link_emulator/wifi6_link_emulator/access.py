"""Section ``link.access`` of a scenario: SU EDCA access (default) or OFDMA through the AP.

``mode: su`` leaves the model as it is (every other field is ignored);
``mode: ofdma`` makes the AP schedule the robot's frames on resource units
(:mod:`.ofdma`). OFDMA is modelled at 20 MHz (RUs of 26, 52, 106, 242 tones).
Kept apart from :mod:`.config` (which holds the other sections and includes
this one in ``LinkConfig``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.validation import (
    reject_unknown_keys,
    require_choice,
    require_int,
    require_mapping,
    require_number,
    require_range,
)

# OFDMA PPDUs: allowed (HE-LTF type, GI [us]) (IEEE 802.11ax-2021 27.3.11.10):
# HE TB PPDU 1x/2x + 1.6 us, 4x + 3.2 us; HE MU PPDU 2x/4x + 0.8 us, 2x + 1.6 us, 4x + 3.2 us
HE_TB_LTF_GI = {(1, 1.6), (2, 1.6), (4, 3.2)}
HE_MU_LTF_GI = {(2, 0.8), (2, 1.6), (4, 0.8), (4, 3.2)}
OFDMA_GUARD_INTERVALS_US = (0.8, 1.6, 3.2)
# RU size [tones] -> RUs in 20 MHz (27.3.2.2)
OFDMA_RUS_IN_20_MHZ = {26: 9, 52: 4, 106: 2, 242: 1}
PACKET_EXTENSIONS_US = (0.0, 4.0, 8.0, 12.0, 16.0)


def _choice(field: str, value: object, choices: tuple[float, ...]) -> float:
    number = require_number(field, value)
    for choice in choices:
        if math.isclose(number, choice):
            return choice
    raise ConfigError(field, f"must be one of {list(choices)}, got {number:g}")


@dataclass(frozen=True)
class AccessConfig:
    """How the robot's frames reach the medium: SU EDCA (default) or OFDMA via the AP.

    The OFDMA fields are read only with ``mode: ofdma``.
    """

    mode: str = "su"
    """"su" (EDCA contention, HE SU PPDU) or "ofdma" (the AP schedules RUs)."""
    direction: str = "uplink"
    """OFDMA: "uplink" (Trigger + HE TB PPDUs + multi-STA BlockAck) or "downlink" (HE MU PPDU)."""
    ru_tones: str | int = "auto"
    """RU size [tones]: 26, 52, 106, 242, or "auto" (largest RU that fits the stations served)."""
    max_users: int = 9
    """Stations served per Trigger / MU PPDU, 1-9 (at most the RUs of ``ru_tones`` in 20 MHz)."""
    uplink_access: str = "scheduled"
    """"scheduled" (the AP knows every buffer: round robin) or "uora" (random-access RUs)."""
    ocw_min: int = 7
    """UORA OCWmin (OBO uniform in [0, OCW]); default the standard's 7."""
    ocw_max: int = 31
    """UORA OCWmax; default the standard's 31."""
    uora_triggers: int = 4
    """UORA: Triggers with random-access RUs the AP sends per round, 1-64."""
    trigger_interval: float = 0.01
    """UORA without TWT: a round of Triggers every this [s] (with TWT: at each wake window)."""
    he_ltf: int = 2
    """HE-LTF type of the TB / MU PPDU: 1, 2 or 4."""
    guard_interval_us: float = 1.6
    """GI of the TB / MU PPDU [us] (TB: 1.6 with 1x/2x HE-LTF, 3.2 with 4x)."""
    packet_extension_us: float = 0.0
    """Packet extension after the TB / MU PPDU data [us]: 0, 4, 8, 12, 16."""
    sigb_mcs: int = 0
    """HE-SIG-B MCS of the MU PPDU, 0-5."""
    trigger: str = "scheduled"
    """When the AP triggers: "scheduled" (Trigger-only access, the AP knows every buffer and
    schedules the robot's frame at its release) or "txop" (ns-3 3.37's OFDMA: the stations keep
    their EDCA, the AP sends a DL MU PPDU or a Basic Trigger only when it wins a TXOP)."""

    @property
    def scheduled_triggers(self) -> bool:
        """OFDMA with Trigger-only access: the episode model of :mod:`.ofdma` serves the robot."""
        return self.mode == "ofdma" and self.trigger == "scheduled"

    @property
    def txop_triggers(self) -> bool:
        """OFDMA as ns-3 3.37 runs it: the robot on EDCA, the AP's TXOPs as MU exchanges."""
        return self.mode == "ofdma" and self.trigger == "txop"

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], field: str = "link.access") -> AccessConfig:
        """Validate ``data`` into an :class:`AccessConfig`."""
        data = require_mapping(field, data)
        reject_unknown_keys(field, data, tuple(f.name for f in dataclasses.fields(cls)))
        d = cls()
        mode = require_choice(f"{field}.mode", data.get("mode", d.mode), ("su", "ofdma"))
        direction = require_choice(
            f"{field}.direction", data.get("direction", d.direction), ("uplink", "downlink")
        )
        ru: str | int = data.get("ru_tones", d.ru_tones)
        if ru != "auto" and (
            isinstance(ru, bool) or not isinstance(ru, int) or ru not in OFDMA_RUS_IN_20_MHZ
        ):
            raise ConfigError(
                f"{field}.ru_tones",
                f"must be 'auto' or one of {list(OFDMA_RUS_IN_20_MHZ)} (20 MHz), got {ru!r}",
            )
        fit = 9 if ru == "auto" else OFDMA_RUS_IN_20_MHZ[int(ru)]
        users = require_int(f"{field}.max_users", data.get("max_users", fit), 1, fit)
        uplink = require_choice(
            f"{field}.uplink_access",
            data.get("uplink_access", d.uplink_access),
            ("scheduled", "uora"),
        )
        if uplink == "uora" and direction == "downlink":
            raise ConfigError(f"{field}.uplink_access", "'uora' needs direction 'uplink'")
        ocw_min = require_int(f"{field}.ocw_min", data.get("ocw_min", d.ocw_min), 0, 127)
        ocw_max = require_int(f"{field}.ocw_max", data.get("ocw_max", d.ocw_max), ocw_min, 127)
        triggers = require_int(
            f"{field}.uora_triggers", data.get("uora_triggers", d.uora_triggers), 1, 64
        )
        interval = require_range(
            f"{field}.trigger_interval",
            data.get("trigger_interval", d.trigger_interval),
            0.0,
            1.0,
            low_open=True,
        )
        ltf = require_int(f"{field}.he_ltf", data.get("he_ltf", d.he_ltf))
        gi = _choice(
            f"{field}.guard_interval_us",
            data.get("guard_interval_us", d.guard_interval_us),
            OFDMA_GUARD_INTERVALS_US,
        )
        allowed = HE_TB_LTF_GI if direction == "uplink" else HE_MU_LTF_GI
        if (ltf, gi) not in allowed:
            ppdu = "HE TB" if direction == "uplink" else "HE MU"
            raise ConfigError(
                f"{field}.he_ltf",
                f"{ltf}x HE-LTF with {gi} us GI is not an {ppdu} PPDU combination; allowed "
                f"(he_ltf, guard_interval_us): {sorted(allowed)}",
            )
        pe = _choice(
            f"{field}.packet_extension_us",
            data.get("packet_extension_us", d.packet_extension_us),
            PACKET_EXTENSIONS_US,
        )
        sigb = require_int(f"{field}.sigb_mcs", data.get("sigb_mcs", d.sigb_mcs), 0, 5)
        trigger = require_choice(
            f"{field}.trigger", data.get("trigger", d.trigger), ("scheduled", "txop")
        )
        if trigger == "txop" and (direction, uplink) != ("uplink", "scheduled"):
            raise ConfigError(
                f"{field}.trigger",
                "'txop' (the AP's DL MU PPDUs and Basic Triggers) needs direction 'uplink' "
                "and uplink_access 'scheduled'",
            )
        return cls(
            mode,
            direction,
            ru,
            users,
            uplink,
            ocw_min,
            ocw_max,
            triggers,
            interval,
            ltf,
            gi,
            pe,
            sigb,
            trigger,
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form that :meth:`from_dict` accepts."""
        data: dict[str, Any] = dataclasses.asdict(self)
        return data


def check_ofdma_phy(access: AccessConfig, bandwidth_mhz: int, mcs: int, field: str) -> None:
    """OFDMA is modelled at 20 MHz; 1024-QAM (HE-MCS 10, 11) needs RUs of >= 242 tones.

    ``field`` is the dotted name of the ``link`` section.
    """
    if access.mode != "ofdma":
        return
    if bandwidth_mhz != 20:
        raise ConfigError(
            f"{field}.access.mode",
            f"'ofdma' is modelled at 20 MHz only, got {field}.phy.bandwidth_mhz = {bandwidth_mhz}",
        )
    only_full_band = access.ru_tones == 242 or (access.ru_tones == "auto" and access.max_users == 1)
    if mcs > 9 and not only_full_band:
        raise ConfigError(
            f"{field}.phy.mcs",
            f"HE-MCS {mcs} (1024-QAM) needs 242-tone RUs; set {field}.access.ru_tones to 242 "
            "or use HE-MCS 0-9",
        )
