"""LinkConfig: defaults are the paper's working point, round-trip, bad input names the field."""

from __future__ import annotations

from typing import Any

import pytest

from wifi6_link_emulator.config import LinkConfig
from wifi_nmpc_common.errors import ConfigError


def test_defaults_are_the_papers_working_point() -> None:
    config = LinkConfig.from_dict({})
    assert config.enabled
    assert config.phy.carrier_frequency_ghz == 5.2
    assert config.phy.bandwidth_mhz == 20
    assert config.phy.mcs == 7
    assert config.phy.payload_bytes == 200
    assert config.channel.snr_db == 20.0
    assert config.contention.n_stations == 8
    assert config.twt.wake_interval == 0.1
    assert (config.contention.cw_min, config.contention.cw_max) == (16, 128)


def test_round_trip() -> None:
    data = {
        "phy": {"mcs": 9, "bandwidth_mhz": 20},
        "contention": {"access_category": "VO", "n_stations": 32, "other_traffic": "poisson"},
        "twt": {"wake_interval": 0.19, "wake_duration": 0.004, "phase": 0.01},
        "burst": {"model": "gilbert_elliott"},
    }
    config = LinkConfig.from_dict(data)
    assert LinkConfig.from_dict(config.to_dict()) == config
    assert config.contention.cw_min == 3 and config.contention.cw_max == 7
    assert config.contention.aifsn == 2


def test_updated_revalidates() -> None:
    config = LinkConfig.from_dict({}).updated({"twt": {"wake_interval": 0.19}})
    assert config.twt.wake_interval == 0.19
    assert config.updated({"contention": {"access_category": "BE"}}).contention.cw_max == 1023
    with pytest.raises(ConfigError):
        config.updated({"twt": {"wake_interval": -1.0}})


@pytest.mark.parametrize(
    ("data", "field", "allowed"),
    [
        ({"twt": {"wake_interval": 0.0}}, "link.twt.wake_interval", "(0, 3600]"),
        ({"twt": {"wake_interval": -0.1}}, "link.twt.wake_interval", "(0, 3600]"),
        (
            {"twt": {"wake_interval": 0.05, "wake_duration": 0.06}},
            "link.twt.wake_duration",
            "(0, 0.05]",
        ),
        ({"contention": {"n_stations": 0}}, "link.contention.n_stations", "[1, 1024]"),
        ({"channel": {"snr_db": float("nan")}}, "link.channel.snr_db", "finite"),
        ({"phy": {"mcs": 12}}, "link.phy.mcs", "[0, 11]"),
        ({"phy": {"mcs": -1}}, "link.phy.mcs", "[0, 11]"),
        ({"contention": {"other_load_hz": -1.0}}, "link.contention.other_load_hz", "[0, 1e+06]"),
        ({"phy": {"bandwidth_mhz": 160}}, "link.phy.bandwidth_mhz", "[20.0, 40.0, 80.0]"),
        ({"phy": {"bandwidth_mhz": 80}}, "link.phy.coding", "ldpc"),
        ({"phy": {"he_ltf": 1, "guard_interval_us": 3.2}}, "link.phy.he_ltf", "HE SU"),
        (
            {"contention": {"access_category": "BE", "cw_min": 16}},
            "link.contention.cw_min",
            "custom",
        ),
        ({"twt": {"phase": 0.2}}, "link.twt.phase", "[0, 0.1)"),
        ({"burst": {"p": 0.0}}, "link.burst.p", "(0, 1]"),
        ({"bogus": 1}, "link.bogus", "unknown key"),
        ({"twt": {"interval": 0.1}}, "link.twt.interval", "unknown key"),
        ({"enabled": "yes"}, "link.enabled", "true or false"),
    ],
)
def test_bad_input_names_field_and_range(data: dict[str, Any], field: str, allowed: str) -> None:
    with pytest.raises(ConfigError) as info:
        LinkConfig.from_dict(data)
    assert info.value.field == field
    assert allowed in str(info.value)


def test_disabled_is_valid() -> None:
    assert not LinkConfig.from_dict({"enabled": False}).enabled


def test_background_and_individual_twt_fields() -> None:
    data = {
        "contention": {
            "other_load_mbps": 2.0,
            "other_frame_bytes": [100, 1500],
            "other_frame_weights": [3, 1],
            "downlink_load_mbps": 1.0,
        },
        "twt": {"agreement": "individual", "wake_offsets": 4},
    }
    config = LinkConfig.from_dict(data)
    assert LinkConfig.from_dict(config.to_dict()) == config
    c = config.contention
    assert c.mean_other_frame_bytes(200) == 0.75 * 100 + 0.25 * 1500
    assert abs(c.other_frame_rate(200) - 2e6 / (8 * 450)) < 1e-9
    assert config.twt.stations_per_sp(32) == 8
    assert LinkConfig.from_dict({}).contention.other_frame_rate(200) == 10.0  # packets/s
    # the load form just given wins over the one in the base
    assert config.updated({"contention": {"other_load_hz": 5.0}}).contention.other_load_mbps is None
    scenario_like = LinkConfig.from_dict({"contention": {"other_load_hz": 10.0}})
    assert (
        scenario_like.updated({"contention": {"other_load_mbps": 1.0}}).contention.other_load_mbps
        == 1.0
    )


@pytest.mark.parametrize(
    ("data", "field", "allowed"),
    [
        (
            {"contention": {"other_load_mbps": 1.0, "other_load_hz": 5.0}},
            "link.contention.other_load_mbps",
            "not both",
        ),
        ({"contention": {"other_load_mbps": -1.0}}, "link.contention.other_load_mbps", "[0, 1000]"),
        (
            {"contention": {"other_frame_bytes": [0]}},
            "link.contention.other_frame_bytes[0]",
            "[1, 11454]",
        ),
        (
            {"contention": {"other_frame_bytes": [100], "other_frame_weights": [1, 2]}},
            "link.contention.other_frame_weights",
            "one weight",
        ),
        ({"twt": {"wake_offsets": 4}}, "link.twt.wake_offsets", "broadcast"),
        (
            {"twt": {"agreement": "individual", "wake_offsets": 40}},
            "link.twt.wake_duration",
            "wake_interval / wake_offsets",
        ),
        ({"twt": {"agreement": "pairwise"}}, "link.twt.agreement", "individual"),
    ],
)
def test_bad_background_and_twt_input(data: dict[str, Any], field: str, allowed: str) -> None:
    with pytest.raises(ConfigError) as info:
        LinkConfig.from_dict(data)
    assert info.value.field == field
    assert allowed in str(info.value)
