"""Declaring node parameters once, with a descriptor and a range (ROS layer, imports rclpy).

Every wifi-nmpc node declares its parameters through these helpers, so each has
a description, a type and (for numbers) a ``FloatingPointRange`` /
``IntegerRange`` that ``ros2 param describe`` shows, and a value outside the
range or of the wrong type raises :class:`~wifi_nmpc_common.errors.ConfigError`
naming the node and the parameter; ``run_node`` turns that into one line and
exit code 2.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

import yaml
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.schema import Section, Spec, spec_of

SectionT = TypeVar("SectionT", bound=Section)


def _field(node: Node, name: str) -> str:
    return f"{node.get_name()}.{name}"


def _declare(node: Node, name: str, default: Any, descriptor: ParameterDescriptor) -> Any:
    try:
        return node.declare_parameter(name, default, descriptor).value
    except InvalidParameterTypeException as error:
        raise ConfigError(
            _field(node, name), f"wrong type ({error}); expected {type(default).__name__}"
        ) from error
    except InvalidParameterValueException as error:
        raise ConfigError(_field(node, name), f"out of range: {error}") from error
    except ParameterException as error:
        raise ConfigError(_field(node, name), str(error)) from error


def declare_float(
    node: Node,
    name: str,
    default: float,
    low: float | None,
    high: float | None,
    description: str,
) -> float:
    """Declare a double parameter in ``[low, high]`` (None: unbounded) and return its value."""
    descriptor = ParameterDescriptor(description=description)
    if low is not None and high is not None:
        descriptor.floating_point_range = [
            FloatingPointRange(from_value=low, to_value=high, step=0.0)
        ]
    value = _declare(node, name, float(default), descriptor)
    if isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    lo = -math.inf if low is None else low
    hi = math.inf if high is None else high
    if not isinstance(value, float) or not math.isfinite(value) or not lo <= value <= hi:
        raise ConfigError(_field(node, name), f"must be in [{lo:g}, {hi:g}], got {value!r}")
    return value


def declare_int(
    node: Node, name: str, default: int, low: int | None, high: int | None, description: str
) -> int:
    """Declare an integer parameter in ``[low, high]`` (None: unbounded) and return its value."""
    descriptor = ParameterDescriptor(description=description)
    if low is not None and high is not None:
        descriptor.integer_range = [IntegerRange(from_value=low, to_value=high, step=1)]
    value = _declare(node, name, int(default), descriptor)
    in_range = (low is None or value >= low) and (high is None or value <= high)
    if isinstance(value, bool) or not isinstance(value, int) or not in_range:
        lo = "-inf" if low is None else str(low)
        hi = "inf" if high is None else str(high)
        raise ConfigError(_field(node, name), f"must be an integer in [{lo}, {hi}], got {value!r}")
    return value


def declare_bool(node: Node, name: str, default: bool, description: str) -> bool:
    """Declare a boolean parameter and return its value."""
    value = _declare(node, name, bool(default), ParameterDescriptor(description=description))
    if not isinstance(value, bool):
        raise ConfigError(_field(node, name), f"must be true or false, got {value!r}")
    return value


def declare_string(
    node: Node,
    name: str,
    default: str,
    description: str,
    choices: Sequence[str] | None = None,
) -> str:
    """Declare a string parameter (one of ``choices`` when given) and return its value."""
    text = description if choices is None else f"{description}; one of {list(choices)}"
    value = _declare(node, name, str(default), ParameterDescriptor(description=text))
    if not isinstance(value, str):
        raise ConfigError(_field(node, name), f"must be a string, got {value!r}")
    if choices is not None and value not in choices:
        raise ConfigError(_field(node, name), f"must be one of {list(choices)}, got {value!r}")
    return value


def declare_string_list(
    node: Node, name: str, default: Sequence[str], description: str
) -> list[str]:
    """Declare a string-array parameter and return its non-empty entries.

    ROS 2 cannot infer the type of an empty list, so the declared default is
    ``[""]`` when ``default`` is empty; empty entries are dropped.
    """
    descriptor = ParameterDescriptor(description=description)
    initial = list(default) if default else [""]
    try:
        value = node.declare_parameter(name, initial, descriptor).value
    except InvalidParameterTypeException as error:
        raise ConfigError(_field(node, name), f"must be a list of strings ({error})") from error
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
        raise ConfigError(_field(node, name), f"must be a list of strings, got {value!r}")
    return [v for v in value if v]


def read_config_sections(
    node: Node, path_text: str, sections: Sequence[str]
) -> dict[str, Mapping[str, Any]]:
    """The node's configuration sections from the YAML file of parameter ``config_file``.

    The file (``wifi_nmpc_bringup.graph.params`` writes one per node from the
    resolved scenario) maps section names (e.g. ``run``, ``plant``, ``world``)
    to mappings, each validated afterwards by its package's config class. Every
    name of ``sections`` is in the result; an absent one (or an empty path) is
    ``{}``, the class's defaults. A section outside ``sections`` is rejected.
    """
    data: Any = {}
    where = _field(node, "config_file")
    if path_text:
        path = Path(path_text)
        try:
            data = yaml.safe_load(path.read_text())
        except OSError as error:
            raise ConfigError(where, f"cannot read {path}: {error}") from error
        except yaml.YAMLError as error:
            raise ConfigError(where, f"{path} is not YAML: {error}") from error
    data = {} if data is None else data
    if not isinstance(data, Mapping):
        raise ConfigError(where, f"{path_text} does not hold a mapping")
    unknown = sorted(str(key) for key in data if key not in sections)
    if unknown:
        raise ConfigError(
            f"{node.get_name()}.config_file.{unknown[0]}",
            f"unknown section; this node reads {list(sections)}",
        )
    result: dict[str, Mapping[str, Any]] = {}
    for name in sections:
        value = data.get(name, {})
        if not isinstance(value, Mapping):
            raise ConfigError(name, f"must be a mapping, got {type(value).__name__}")
        result[name] = value
    return result


def declare_config_file(node: Node, sections: Sequence[str]) -> dict[str, Mapping[str, Any]]:
    """Declare parameter ``config_file`` and read the node's ``sections`` from it."""
    path_text = declare_string(
        node,
        "config_file",
        "",
        f"YAML of this node's resolved configuration sections {list(sections)} "
        "(orchestrate writes it; empty: the packages' defaults)",
    )
    return read_config_sections(node, path_text, sections)


def _descriptor_text(spec: Spec) -> str:
    text = f"{spec.description} [{spec.unit}]" if spec.unit else spec.description
    allowed = spec.range_text() if spec.choices is None else ""
    return f"{text}; {allowed}" if allowed else text


def declare_section(
    node: Node,
    cls: type[SectionT],
    prefix: str = "",
    defaults: Mapping[str, Any] | None = None,
) -> SectionT:
    """Declare every field of the :class:`~wifi_nmpc_common.schema.Section` ``cls`` as a parameter.

    Each field becomes parameter ``<prefix><name>`` with the field's default (or
    ``defaults[name]``), its description and unit, and for numbers its range as a
    ``FloatingPointRange`` / ``IntegerRange``; the values are then validated by
    ``cls.from_dict`` (the same rules as a file section), errors naming
    ``<node>.<prefix><name>``.
    """
    hints = cls.hints()
    overrides = dict(defaults or {})
    values: dict[str, Any] = {}
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        spec, hint, name = spec_of(f), hints[f.name], f"{prefix}{f.name}"
        default = overrides.get(f.name, f.default)
        text = _descriptor_text(spec)
        low, high = spec.low, spec.high
        if hint is bool:
            values[f.name] = declare_bool(node, name, bool(default), text)
        elif hint is int:
            low_int = None if low is None else int(low)
            high_int = None if high is None else int(high)
            values[f.name] = declare_int(node, name, int(default), low_int, high_int, text)
        elif hint is float:
            values[f.name] = declare_float(node, name, float(default), low, high, text)
        elif hint is str:
            values[f.name] = declare_string(node, name, str(default), text, spec.choices)
        else:  # tuple[str, ...]
            values[f.name] = declare_string_list(node, name, list(default), text)
    where = f"{node.get_name()}.{prefix.rstrip('.')}" if prefix else node.get_name()
    return cls.from_dict(values, where)


def use_sim_time(node: Node) -> bool:
    """The node's ``use_sim_time`` (declared by rclpy itself)."""
    try:
        return bool(node.get_parameter("use_sim_time").value)
    except ParameterException:
        return False


__all__ = [
    "Parameter",
    "declare_bool",
    "declare_config_file",
    "declare_float",
    "declare_int",
    "declare_section",
    "declare_string",
    "declare_string_list",
    "read_config_sections",
    "use_sim_time",
]
