"""link.access: defaults, round trip, and bad input as ConfigError naming the field."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.model import LatencyModel
from wifi_nmpc_common.errors import ConfigError


def test_default_is_su_and_ofdma_round_trips() -> None:
    assert LinkConfig.from_dict({}).access.mode == "su"
    config = LinkConfig.from_dict(
        {"access": {"mode": "ofdma", "uplink_access": "uora", "ocw_min": 3, "uora_triggers": 8}}
    )
    assert LinkConfig.from_dict(config.to_dict()) == config
    assert config.updated({"access": {"ru_tones": 106}}).access.max_users == 2


@pytest.mark.parametrize(
    ("access", "field"),
    [
        ({"mode": "mu"}, "link.access.mode"),
        ({"ru_tones": 100}, "link.access.ru_tones"),
        ({"ru_tones": "big"}, "link.access.ru_tones"),
        ({"ru_tones": True}, "link.access.ru_tones"),
        ({"ru_tones": 52, "max_users": 5}, "link.access.max_users"),
        ({"max_users": 0}, "link.access.max_users"),
        ({"direction": "sideways"}, "link.access.direction"),
        ({"direction": "downlink", "uplink_access": "uora"}, "link.access.uplink_access"),
        ({"ocw_min": 15, "ocw_max": 7}, "link.access.ocw_max"),
        ({"uora_triggers": 0}, "link.access.uora_triggers"),
        ({"trigger_interval": 0.0}, "link.access.trigger_interval"),
        ({"he_ltf": 2, "guard_interval_us": 0.8}, "link.access.he_ltf"),  # not a TB PPDU combo
        ({"direction": "downlink", "he_ltf": 1}, "link.access.he_ltf"),  # not an MU PPDU combo
        ({"packet_extension_us": 5}, "link.access.packet_extension_us"),
        ({"sigb_mcs": 6}, "link.access.sigb_mcs"),
        ({"unknown": 1}, "link.access.unknown"),
    ],
)
def test_bad_access_names_the_field(access: dict[str, Any], field: str) -> None:
    with pytest.raises(ConfigError) as error:
        LinkConfig.from_dict({"access": {"mode": "ofdma", **access}})
    assert str(error.value).startswith(field + ":")


def test_ofdma_needs_20_mhz_and_no_1024_qam_on_small_rus() -> None:
    with pytest.raises(ConfigError, match=r"^link\.access\.mode: .*20 MHz"):
        LinkConfig.from_dict(
            {"access": {"mode": "ofdma"}, "phy": {"bandwidth_mhz": 40, "coding": "ldpc"}}
        )
    with pytest.raises(ConfigError, match=r"^link\.phy\.mcs: "):
        LinkConfig.from_dict({"access": {"mode": "ofdma"}, "phy": {"mcs": 10, "coding": "ldpc"}})
    ok = {"access": {"mode": "ofdma", "ru_tones": 242}, "phy": {"mcs": 11, "coding": "ldpc"}}
    assert LinkConfig.from_dict(ok).access.max_users == 1
    # su mode ignores the OFDMA fields and keeps every other bandwidth
    LinkConfig.from_dict({"phy": {"bandwidth_mhz": 80, "coding": "ldpc"}})


def test_su_mode_ignores_the_ofdma_fields() -> None:
    plain = LinkConfig.from_dict({})
    tuned = LinkConfig.from_dict({"access": {"mode": "su", "max_users": 3, "ru_tones": 52}})
    a = LatencyModel(plain, np.random.default_rng(5)).sample(3000)
    b = LatencyModel(tuned, np.random.default_rng(5)).sample(3000)
    np.testing.assert_array_equal(a.delay, b.delay)
