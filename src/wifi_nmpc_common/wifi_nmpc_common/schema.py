"""Declarative config sections: range, unit and description as dataclass field metadata (pure).

A section is a frozen dataclass whose fields are declared with :func:`setting`
(or :func:`subsection` for a nested section)::

    @dataclass(frozen=True)
    class GraphConfig(Section):
        odom_rate: float = setting(50.0, "odometry rate of the plant", "Hz", low=0.1, high=1000.0)

The one declaration feeds

- :meth:`Section.from_dict`: validation of a mapping (unknown keys rejected,
  every value checked against its type, range or choices; a
  :class:`~wifi_nmpc_common.errors.ConfigError` names the dotted field and
  the allowed range) and :meth:`Section.to_dict`, which round-trips;
- the ROS parameter descriptors (``wifi_nmpc_common.ros_params.declare_section``):
  description with the unit, ``FloatingPointRange`` / ``IntegerRange``;
- the documentation tables (:func:`describe`).

Rules across fields (``tau_max >= nominal_delay``) and values that are not
plain numbers, strings or string lists go into the section's
:meth:`Section.check` or a field ``parse`` function.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Self, TypeVar

from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.validation import (
    reject_unknown_keys,
    require_bool,
    require_choice,
    require_int,
    require_mapping,
    require_range,
)

T = TypeVar("T")
SCHEMA_KEY = "wifi_nmpc_schema"


@dataclass(frozen=True)
class Spec:
    """What a field declares beside its type and default.

    Attributes:
        description: one line for errors, descriptors and docs.
        unit: e.g. ``s``, ``m/s``, ``Hz``; "" for none.
        low, high: bounds of a number (None: unbounded); ``low_open`` /
            ``high_open`` make them exclusive.
        choices: the allowed strings of a string field.
        parse: ``(dotted_field, raw) -> value`` for values beyond the plain kinds.
    """

    description: str = ""
    unit: str = ""
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str, ...] | None = None
    parse: Callable[[str, Any], Any] | None = None

    def range_text(self) -> str:
        """The allowed values in the usual notation (``[0, 1]``, ``(0, inf)``, choices)."""
        if self.choices is not None:
            return f"one of {list(self.choices)}"
        if self.low is None and self.high is None:
            return ""
        left = "(" if self.low_open or self.low is None else "["
        right = ")" if self.high_open or self.high is None else "]"
        lo = "-inf" if self.low is None else f"{self.low:g}"
        hi = "inf" if self.high is None else f"{self.high:g}"
        return f"{left}{lo}, {hi}{right}"


def setting(
    default: T,
    description: str,
    unit: str = "",
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
    choices: Sequence[str] | None = None,
    parse: Callable[[str, Any], Any] | None = None,
) -> T:
    """A field of a :class:`Section` with its default, description, unit and range."""
    spec = Spec(
        description=description,
        unit=unit,
        low=low,
        high=high,
        low_open=low_open,
        high_open=high_open,
        choices=None if choices is None else tuple(choices),
        parse=parse,
    )
    field: T = dataclasses.field(default=default, metadata={SCHEMA_KEY: spec})
    return field


def subsection(factory: Callable[[], T], description: str) -> T:
    """A nested section field (its own class validates it, with the dotted prefix)."""
    field: T = dataclasses.field(
        default_factory=factory, metadata={SCHEMA_KEY: Spec(description=description)}
    )
    return field


def spec_of(field: dataclasses.Field[Any]) -> Spec:
    """The :class:`Spec` of a dataclass field (an empty one if it declares none)."""
    spec = field.metadata.get(SCHEMA_KEY)
    return spec if isinstance(spec, Spec) else Spec()


def _dotted(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix else name


def _default(field: dataclasses.Field[Any]) -> Any:
    if field.default is not dataclasses.MISSING:
        return field.default
    if field.default_factory is not dataclasses.MISSING:
        return field.default_factory()
    raise ConfigError(field.name, "is required")


def _optional_inner(hint: Any) -> Any | None:
    """``X`` of ``X | None``; None if ``hint`` is not optional."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(args) == 1 and len(typing.get_args(hint)) == 2:
            return args[0]
    return None


def check_value(dotted: str, raw: Any, hint: Any, spec: Spec) -> Any:
    """Validate one raw value against its type hint and spec; return it converted."""
    if spec.parse is not None:
        return spec.parse(dotted, raw)
    inner = _optional_inner(hint)
    if inner is not None:
        return None if raw is None else check_value(dotted, raw, inner, spec)
    if isinstance(hint, type) and issubclass(hint, Section):
        return hint.from_dict(require_mapping(dotted, raw), dotted)
    if hint is bool:
        return require_bool(dotted, raw)
    if hint is int:
        low = None if spec.low is None else int(spec.low)
        high = None if spec.high is None else int(spec.high)
        return require_int(dotted, raw, low=low, high=high)
    if hint is float:
        return require_range(
            dotted, raw, spec.low, spec.high, low_open=spec.low_open, high_open=spec.high_open
        )
    if hint is str:
        if spec.choices is not None:
            return require_choice(dotted, raw, spec.choices)
        if not isinstance(raw, str):
            raise ConfigError(dotted, f"must be a string, got {raw!r}")
        return raw
    if typing.get_origin(hint) is tuple and typing.get_args(hint) == (str, Ellipsis):
        if isinstance(raw, str) or not isinstance(raw, Sequence):
            raise ConfigError(dotted, f"must be a list of strings, got {raw!r}")
        if not all(isinstance(item, str) for item in raw):
            raise ConfigError(dotted, f"must be a list of strings, got {raw!r}")
        return tuple(raw)
    raise TypeError(f"{dotted}: no schema rule for type {hint!r}; give the field a parse function")


class Section:
    """Base of a declarative config section: a frozen dataclass with :func:`setting` fields."""

    @classmethod
    def hints(cls) -> dict[str, Any]:
        """The resolved type hints of the fields."""
        return typing.get_type_hints(cls)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], field: str = "") -> Self:
        """Validate ``data`` (absent keys take the defaults) and build the section.

        Raises:
            ConfigError: naming ``<field>.<key>`` and the allowed values.
        """
        require_mapping(field, data)
        fields = dataclasses.fields(cls)  # type: ignore[arg-type]
        reject_unknown_keys(field, data, [f.name for f in fields])
        hints = cls.hints()
        values = {}
        for f in fields:
            dotted = _dotted(field, f.name)
            raw = data[f.name] if f.name in data else _default(f)
            values[f.name] = check_value(dotted, raw, hints[f.name], spec_of(f))
        section = cls(**values)
        section.check(field)
        return section

    def check(self, field: str) -> None:
        """Rules across fields; raise :class:`ConfigError` naming ``field``'s key."""

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping (YAML/JSON-ready) that :meth:`from_dict` reads back."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            if isinstance(value, Section):
                value = value.to_dict()
            elif isinstance(value, tuple) and all(isinstance(v, str) for v in value):
                value = list(value)
            out[f.name] = value
        return out


@dataclass(frozen=True)
class Row:
    """One documented field: dotted name, unit, default, allowed range, description."""

    name: str
    unit: str
    default: Any
    allowed: str
    description: str


def describe(cls: type[Section], prefix: str = "") -> list[Row]:
    """Every field of ``cls`` (nested sections flattened) as documentation rows."""
    rows: list[Row] = []
    hints = cls.hints()
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        spec = spec_of(f)
        hint = hints[f.name]
        dotted = _dotted(prefix, f.name)
        if isinstance(hint, type) and issubclass(hint, Section):
            rows.extend(describe(hint, dotted))
            continue
        rows.append(Row(dotted, spec.unit, _default(f), spec.range_text(), spec.description))
    return rows
