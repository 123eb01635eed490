"""Section ``link.access`` of a scenario: SU EDCA access (default) or OFDMA through the AP.

``mode: su`` leaves the model as it is (every other field is ignored);
``mode: ofdma`` makes the AP schedule the robot's frames on resource units
(:mod:`.ofdma`). OFDMA is modelled at 20 MHz (RUs of 26, 52, 106, 242 tones).
Kept apart from :mod:`.config` (which holds the other sections and includes
this one in ``LinkConfig``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.schema import Section, setting
from wifi_nmpc_common.validation import require_int

# OFDMA PPDUs: allowed (HE-LTF type, GI [us]) (IEEE 802.11ax-2021 27.3.11.10):
# HE TB PPDU 1x/2x + 1.6 us, 4x + 3.2 us; HE MU PPDU 2x/4x + 0.8 us, 2x + 1.6 us, 4x + 3.2 us
HE_TB_LTF_GI = {(1, 1.6), (2, 1.6), (4, 3.2)}
HE_MU_LTF_GI = {(2, 0.8), (2, 1.6), (4, 0.8), (4, 3.2)}
OFDMA_GUARD_INTERVALS_US = (0.8, 1.6, 3.2)
# RU size [tones] -> RUs in 20 MHz (27.3.2.2)
OFDMA_RUS_IN_20_MHZ = {26: 9, 52: 4, 106: 2, 242: 1}
PACKET_EXTENSIONS_US = (0.0, 4.0, 8.0, 12.0, 16.0)


def _ru_tones(field: str, value: object) -> str | int:
    """``"auto"`` or an RU size [tones] of 20 MHz."""
    if value != "auto" and (
        isinstance(value, bool) or not isinstance(value, int) or value not in OFDMA_RUS_IN_20_MHZ
    ):
        raise ConfigError(
            field,
            f"must be 'auto' or one of {list(OFDMA_RUS_IN_20_MHZ)} (20 MHz), got {value!r}",
        )
    return value if isinstance(value, int) else "auto"


def _rus_fit(ru_tones: str | int) -> int:
    """RUs of ``ru_tones`` in 20 MHz (9 for "auto": the most stations served at once)."""
    return 9 if ru_tones == "auto" else OFDMA_RUS_IN_20_MHZ[int(ru_tones)]


@dataclass(frozen=True)
class AccessConfig(Section):
    """How the robot's frames reach the medium: SU EDCA (default) or OFDMA via the AP.

    The OFDMA fields are read only with ``mode: ofdma``.
    """

    FIELD = "link.access"

    mode: str = setting(
        "su",
        "su (EDCA contention, HE SU PPDU) or ofdma (the AP schedules RUs)",
        choices=("su", "ofdma"),
    )
    direction: str = setting(
        "uplink",
        "OFDMA: uplink (Trigger + HE TB PPDUs + multi-STA BlockAck) or downlink (HE MU PPDU)",
        choices=("uplink", "downlink"),
    )
    ru_tones: str | int = setting(
        "auto",
        "RU size: 26, 52, 106, 242, or auto (largest RU that fits the stations served)",
        "tones",
        parse=_ru_tones,
    )
    max_users: int = setting(
        9,
        "stations served per Trigger / MU PPDU, in [1, RUs of ru_tones in 20 MHz] "
        "(default: that number)",
    )
    uplink_access: str = setting(
        "scheduled",
        "scheduled (the AP knows every buffer: round robin) or uora (random-access RUs; "
        "direction uplink)",
        choices=("scheduled", "uora"),
    )
    ocw_min: int = setting(
        7, "UORA OCWmin (OBO uniform in [0, OCW]); the standard's 7", low=0, high=127
    )
    ocw_max: int = setting(31, "UORA OCWmax, in [ocw_min, 127]; the standard's 31")
    uora_triggers: int = setting(
        4, "UORA: Triggers with random-access RUs the AP sends per round", low=1, high=64
    )
    trigger_interval: float = setting(
        0.01,
        "UORA without TWT: a round of Triggers every this (with TWT: at each wake window)",
        "s",
        low=0.0,
        high=1.0,
        low_open=True,
    )
    he_ltf: int = setting(
        2,
        "HE-LTF type of the TB / MU PPDU: 1, 2 or 4 (an HE TB / HE MU combination with "
        "guard_interval_us)",
    )
    guard_interval_us: float = setting(
        1.6,
        "GI of the TB / MU PPDU (TB: 1.6 with 1x/2x HE-LTF, 3.2 with 4x)",
        "us",
        numbers=OFDMA_GUARD_INTERVALS_US,
    )
    packet_extension_us: float = setting(
        0.0, "packet extension after the TB / MU PPDU data", "us", numbers=PACKET_EXTENSIONS_US
    )
    sigb_mcs: int = setting(0, "HE-SIG-B MCS of the MU PPDU", low=0, high=5)
    trigger: str = setting(
        "scheduled",
        "when the AP triggers: scheduled (Trigger-only access, the AP knows every buffer and "
        "schedules the robot's frame at its release) or txop (ns-3 3.37's OFDMA: the stations "
        "keep their EDCA, the AP sends a DL MU PPDU or a Basic Trigger only when it wins a "
        "TXOP; direction uplink, uplink_access scheduled)",
        choices=("scheduled", "txop"),
    )

    @property
    def scheduled_triggers(self) -> bool:
        """OFDMA with Trigger-only access: the episode model of :mod:`.ofdma` serves the robot."""
        return self.mode == "ofdma" and self.trigger == "scheduled"

    @property
    def txop_triggers(self) -> bool:
        """OFDMA as ns-3 3.37 runs it: the robot on EDCA, the AP's TXOPs as MU exchanges."""
        return self.mode == "ofdma" and self.trigger == "txop"

    @classmethod
    def prepare(cls, data: Mapping[str, Any], field: str) -> Mapping[str, Any]:
        """``max_users`` defaults to the RUs of ``ru_tones`` in 20 MHz."""
        ru = data.get("ru_tones", "auto")
        if "max_users" in data or not isinstance(ru, int) or ru not in OFDMA_RUS_IN_20_MHZ:
            return data
        return {**data, "max_users": _rus_fit(ru)}

    def check(self, field: str) -> None:
        """max_users fits the RUs, UORA is uplink, OCWmin <= OCWmax, a TB / MU PPDU's LTF + GI."""
        require_int(f"{field}.max_users", self.max_users, 1, _rus_fit(self.ru_tones))
        if self.uplink_access == "uora" and self.direction == "downlink":
            raise ConfigError(f"{field}.uplink_access", "'uora' needs direction 'uplink'")
        if self.trigger == "txop" and (self.direction, self.uplink_access) != (
            "uplink",
            "scheduled",
        ):
            raise ConfigError(
                f"{field}.trigger",
                "'txop' (the AP's DL MU PPDUs and Basic Triggers) needs direction 'uplink' "
                "and uplink_access 'scheduled'",
            )
        require_int(f"{field}.ocw_max", self.ocw_max, self.ocw_min, 127)
        allowed = HE_TB_LTF_GI if self.direction == "uplink" else HE_MU_LTF_GI
        if (self.he_ltf, self.guard_interval_us) not in allowed:
            ppdu = "HE TB" if self.direction == "uplink" else "HE MU"
            raise ConfigError(
                f"{field}.he_ltf",
                f"{self.he_ltf}x HE-LTF with {self.guard_interval_us} us GI is not an {ppdu} "
                f"PPDU combination; allowed (he_ltf, guard_interval_us): {sorted(allowed)}",
            )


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
