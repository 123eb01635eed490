"""Declarative config sections: one declaration gives validation, round trip and docs."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import yaml

from unicycle_sim.plant import PlantConfig
from unicycle_sim.plant_settings import PlantNodeConfig
from wifi6_link_emulator.access import AccessConfig
from wifi6_link_emulator.config import (
    BurstConfig,
    ChannelConfig,
    ContentionConfig,
    LinkConfig,
    PhyConfig,
    TrafficConfig,
    TwtConfig,
)
from wifi6_link_emulator.delay_line import HopConfig, LinkNodeConfig
from wifi_mpc_controller.config import ControllerConfig
from wifi_mpc_controller.control_loop import ControllerNodeConfig
from wifi_mpc_controller.monitor_config import MonitorConfig
from wifi_nmpc_bringup.config.graph import GraphConfig
from wifi_nmpc_bringup.config.scenario import BatchConfig
from wifi_nmpc_bringup.graph.recording import RecorderConfig
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.run import RunConfig
from wifi_nmpc_common.schema import Section, describe, required, setting, spec_of, subsection
from wifi_nmpc_common.world.reference import ReferenceConfig
from wifi_nmpc_common.world.world import Obstacle, WorldConfig

REPO_ROOT = Path(__file__).resolve().parents[2]
SECTIONS: list[type[Section]] = [
    RunConfig,
    PlantConfig,
    WorldConfig,
    ReferenceConfig,
    Obstacle,
    BatchConfig,
    GraphConfig,
    ControllerConfig,
    PlantNodeConfig,
    ControllerNodeConfig,
    LinkNodeConfig,
    HopConfig,
    RecorderConfig,
    MonitorConfig,
    LinkConfig,
    PhyConfig,
    ContentionConfig,
    ChannelConfig,
    TwtConfig,
    TrafficConfig,
    BurstConfig,
    AccessConfig,
]


@dataclass(frozen=True)
class _Inner(Section):
    gain: float = setting(1.0, "a gain", "1/s", low=0.0, low_open=True)


@dataclass(frozen=True)
class _Example(Section):
    FIELD = "example"

    name: str = required("a name")
    rate: float = setting(50.0, "a rate", "Hz", low=0.1, high=1000.0)
    count: int = setting(3, "a count", low=1, high=10)
    mode: str = setting("a", "a mode", choices=("a", "b"))
    flag: bool = setting(False, "a flag")
    offset: float | None = setting(None, "an optional offset", "s", low=0.0, high=1.0)
    noise: tuple[float, float, float] = setting((0.0, 0.0, 0.0), "noise", "m", low=0.0)
    names: tuple[str, ...] = setting((), "names")
    sizes: tuple[int, ...] = setting((), "sizes", "bytes", low=1, high=9)
    width: int = setting(20, "a width", "MHz", numbers=(20.0, 40.0))
    step: float = setting(0.8, "a step", "us", numbers=(0.8, 1.6))
    inner: _Inner = subsection(_Inner, "a nested section")
    items: tuple[_Inner, ...] = setting((), "nested sections")


def test_valid_mappings_round_trip() -> None:
    data = {
        "name": "x",
        "rate": 10,
        "offset": 0.5,
        "noise": [0.1, 0.2, 0.3],
        "names": ["a"],
        "inner": {"gain": 2.0},
        "items": [{"gain": 3.0}],
    }
    section = _Example.from_dict(data)
    assert section.rate == 10.0 and section.noise == (0.1, 0.2, 0.3)
    assert section.inner == _Inner(2.0) and section.items == (_Inner(3.0),)
    assert _Example.from_dict(section.to_dict()) == section
    assert section.to_dict()["items"] == [{"gain": 3.0}]


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({}, r"example\.name: is required"),
        ({"name": "x", "rate": 0.0}, r"example\.rate: must be in \[0\.1, 1000\], got 0"),
        ({"name": "x", "count": 11}, r"example\.count: must be an integer in \[1, 10\]"),
        ({"name": "x", "mode": "c"}, r"example\.mode: must be one of \['a', 'b'\]"),
        ({"name": "x", "flag": "yes"}, r"example\.flag: must be true or false"),
        ({"name": "x", "offset": 2.0}, r"example\.offset: must be in \[0, 1\]"),
        ({"name": "x", "noise": [0.0, -1.0, 0.0]}, r"example\.noise\[1\]: must be in \[0, inf\)"),
        ({"name": "x", "noise": [0.0]}, r"example\.noise: must have 3 items"),
        ({"name": "x", "names": "a"}, r"example\.names: must be a list of strings"),
        ({"name": "x", "sizes": [1, 0]}, r"example\.sizes\[1\]: must be an integer in \[1, 9\]"),
        ({"name": "x", "sizes": 3}, r"example\.sizes: must be a list of integers"),
        ({"name": "x", "width": 30}, r"example\.width: must be one of \[20\.0, 40\.0\], got 30"),
        ({"name": "x", "step": 1.0}, r"example\.step: must be one of \[0\.8, 1\.6\], got 1$"),
        ({"name": "x", "inner": {"gain": 0.0}}, r"example\.inner\.gain: must be in \(0, inf\)"),
        ({"name": "x", "items": [{"g": 1}]}, r"example\.items\[0\]\.g: unknown key"),
        ({"name": "x", "typo": 1}, r"example\.typo: unknown key"),
    ],
)
def test_bad_values_name_the_dotted_field_and_the_range(data: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        _Example.from_dict(data)


def test_number_choices_are_taken_as_declared_and_int_tuples_as_ints() -> None:
    section = _Example.from_dict({"name": "x", "width": 40.0, "step": 1.6000000001, "sizes": [2]})
    assert section.width == 40 and isinstance(section.width, int)
    assert section.step == 1.6 and section.sizes == (2,)
    assert section.to_dict()["sizes"] == [2]


@dataclass(frozen=True)
class _Prepared(Section):
    FIELD = "prepared"

    mode: str = setting("fixed", "a mode", choices=("fixed", "free"))
    level: int = setting(1, "a level (free only; fixed: 5)", low=0, high=9)

    @classmethod
    def prepare(cls, data: Mapping[str, Any], field: str) -> Mapping[str, Any]:
        if data.get("mode", "fixed") == "fixed":
            if "level" in data:
                raise ConfigError(f"{field}.level", "only with mode 'free'")
            return {**data, "level": 5}
        return data


def test_prepare_sees_the_keys_given_before_the_fields_are_checked() -> None:
    assert _Prepared.from_dict({}).level == 5
    assert _Prepared.from_dict({"mode": "free"}).level == 1
    with pytest.raises(ConfigError, match=r"^prepared\.level: only with mode 'free'"):
        _Prepared.from_dict({"level": 2})
    with pytest.raises(ConfigError, match=r"^prepared\.typo: unknown key"):
        _Prepared.from_dict({"typo": 2, "level": 2})


def test_describe_flattens_nested_sections_with_units_and_ranges() -> None:
    rows = {row.name: row for row in describe(_Example)}
    assert rows["width"].allowed == "one of [20.0, 40.0]"
    assert rows["rate"].unit == "Hz" and rows["rate"].allowed == "[0.1, 1000]"
    assert rows["inner.gain"].allowed == "(0, inf)" and rows["name"].default == "required"
    assert rows["mode"].allowed == "one of ['a', 'b']"


@pytest.mark.parametrize("section", SECTIONS, ids=lambda s: s.__name__)
def test_every_converted_section_declares_each_field(section: type[Section]) -> None:
    for field in dataclasses.fields(section):  # type: ignore[arg-type]
        assert spec_of(field).description, f"{section.__name__}.{field.name} has no description"
    minimal = {RecorderConfig: {"output": "x"}, Obstacle: {"x": 0, "y": 0, "radius": 1}}
    defaults = section.from_dict(minimal.get(section, {}))
    assert section.from_dict(defaults.to_dict()) == defaults


@pytest.mark.parametrize(
    ("path", "node", "section"),
    [
        ("src/unicycle_sim/config/plant.yaml", "plant", PlantNodeConfig),
        ("src/wifi_mpc_controller/config/controller.yaml", "controller", ControllerNodeConfig),
        ("src/wifi6_link_emulator/config/link_emulator.yaml", "link_emulator", LinkNodeConfig),
    ],
)
def test_packaged_params_files_hold_the_declared_defaults(
    path: str, node: str, section: type[Section]
) -> None:
    parameters = yaml.safe_load((REPO_ROOT / path).read_text())[node]["ros__parameters"]
    declared = section.from_dict({}).to_dict()
    for name, value in declared.items():
        given = parameters[name]
        if isinstance(value, list):
            given = [v for v in given if v]  # ROS needs [""] for an empty string list
        assert given == value, f"{path}: {name} = {given!r}, declared {value!r}"
    hops = set(parameters.get("links", []))
    undeclared = set(parameters) - set(declared) - {"config_file"} - hops - {"odom"}
    assert not undeclared, f"{path} sets parameters no section declares: {undeclared}"
