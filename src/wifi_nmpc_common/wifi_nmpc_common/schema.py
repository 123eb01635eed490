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
:meth:`Section.check` or a field ``parse`` function. A field whose allowed
range depends on another field declares no static range; its description
states the rule and ``check`` enforces it. Rules on which keys are given
together, and defaults that depend on another key, go into
:meth:`Section.prepare` (it sees the raw mapping before the fields are checked).
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Self, TypeVar

from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.validation import (
    reject_unknown_keys,
    require_bool,
    require_choice,
    require_int,
    require_mapping,
    require_number,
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
        numbers: the allowed values of a number field (a value within rounding of
            one is taken as it; an ``int`` field gets it as an int).
        parse: ``(dotted_field, raw) -> value`` for values beyond the plain kinds.
        dynamic: as a node parameter, may change while the node runs (validated and
            applied by the node); every other parameter is read once, read-only.
    """

    description: str = ""
    unit: str = ""
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str, ...] | None = None
    numbers: tuple[float, ...] | None = None
    parse: Callable[[str, Any], Any] | None = None
    dynamic: bool = False

    def range_text(self) -> str:
        """The allowed values in the usual notation (``[0, 1]``, ``(0, inf)``, choices)."""
        if self.choices is not None:
            return f"one of {list(self.choices)}"
        if self.numbers is not None:
            return f"one of {list(self.numbers)}"
        if self.low is None and self.high is None:
            return ""
        left = "(" if self.low_open or self.low is None else "["
        right = ")" if self.high_open or self.high is None else "]"
        lo = "-inf" if self.low is None else f"{self.low:g}"
        hi = "inf" if self.high is None else f"{self.high:g}"
        return f"{left}{lo}, {hi}{right}"


def required(description: str, unit: str = "", **limits: Any) -> Any:
    """A field without a default (``from_dict`` says "is required" when it is absent)."""
    spec = Spec(description=description, unit=unit, **limits)
    return dataclasses.field(metadata={SCHEMA_KEY: spec})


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
    numbers: Sequence[float] | None = None,
    parse: Callable[[str, Any], Any] | None = None,
    dynamic: bool = False,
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
        numbers=None if numbers is None else tuple(numbers),
        parse=parse,
        dynamic=dynamic,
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


_REQUIRED = object()


def _default(field: dataclasses.Field[Any]) -> Any:
    """The field's default; ``_REQUIRED`` when it has none."""
    if field.default is not dataclasses.MISSING:
        return field.default
    if field.default_factory is not dataclasses.MISSING:
        return field.default_factory()
    return _REQUIRED


def _optional_inner(hint: Any) -> Any | None:
    """``X`` of ``X | None``; None if ``hint`` is not optional."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(args) == 1 and len(typing.get_args(hint)) == 2:
            return args[0]
    return None


def _number(dotted: str, raw: Any, spec: Spec) -> float:
    return require_range(
        dotted, raw, spec.low, spec.high, low_open=spec.low_open, high_open=spec.high_open
    )


def _one_of_numbers(dotted: str, raw: Any, numbers: tuple[float, ...]) -> float:
    """The entry of ``numbers`` that ``raw`` is (within rounding)."""
    number = require_number(dotted, raw)
    for choice in numbers:
        if math.isclose(number, choice):
            return choice
    raise ConfigError(dotted, f"must be one of {list(numbers)}, got {number:g}")


def _integer(dotted: str, raw: Any, spec: Spec) -> int:
    low = None if spec.low is None else int(spec.low)
    high = None if spec.high is None else int(spec.high)
    return require_int(dotted, raw, low=low, high=high)


def _sequence(dotted: str, raw: Any, what: str) -> Sequence[Any]:
    if isinstance(raw, (str, bytes)) or not isinstance(raw, Sequence):
        raise ConfigError(dotted, f"must be a list of {what}, got {raw!r}")
    return raw


def check_value(dotted: str, raw: Any, hint: Any, spec: Spec) -> Any:
    """Validate one raw value against its type hint and spec; return it converted.

    Kinds: ``bool``, ``int``, ``float`` (range or numbers of the spec), ``str``
    (choices), ``tuple[str, ...]``, ``tuple[int, ...]``, ``tuple[float, ...]`` and
    fixed ``tuple[float, float, ...]`` (each item in the spec's range), a nested
    :class:`Section`, a tuple of sections, ``X | None`` (None allowed), or the
    spec's ``parse``.
    """
    inner = _optional_inner(hint)
    if inner is not None:
        if raw is None:
            return None
        hint = inner
    if spec.parse is not None:
        return spec.parse(dotted, raw)
    if isinstance(hint, type) and issubclass(hint, Section):
        return hint.from_dict(require_mapping(dotted, raw), dotted)
    if hint is bool:
        return require_bool(dotted, raw)
    if hint in (int, float) and spec.numbers is not None:
        choice = _one_of_numbers(dotted, raw, spec.numbers)
        return int(choice) if hint is int else choice
    if hint is int:
        return _integer(dotted, raw, spec)
    if hint is float:
        return _number(dotted, raw, spec)
    if hint is str:
        if spec.choices is not None:
            return require_choice(dotted, raw, spec.choices)
        if not isinstance(raw, str):
            raise ConfigError(dotted, f"must be a string, got {raw!r}")
        return raw
    args = typing.get_args(hint) if typing.get_origin(hint) is tuple else ()
    if args == (str, Ellipsis):
        items = _sequence(dotted, raw, "strings")
        if not all(isinstance(item, str) for item in items):
            raise ConfigError(dotted, f"must be a list of strings, got {raw!r}")
        return tuple(items)
    if args == (int, Ellipsis):
        items = _sequence(dotted, raw, "integers")
        return tuple(_integer(f"{dotted}[{i}]", item, spec) for i, item in enumerate(items))
    if args and all(a is float for a in args if a is not Ellipsis):
        items = _sequence(dotted, raw, "numbers")
        if Ellipsis not in args and len(items) != len(args):
            raise ConfigError(dotted, f"must have {len(args)} items, got {len(items)}")
        return tuple(_number(f"{dotted}[{i}]", item, spec) for i, item in enumerate(items))
    if len(args) == 2 and args[1] is Ellipsis and issubclass(args[0], Section):
        items = _sequence(dotted, raw, "mappings")
        return tuple(
            args[0].from_dict(require_mapping(f"{dotted}[{i}]", item), f"{dotted}[{i}]")
            for i, item in enumerate(items)
        )
    raise TypeError(f"{dotted}: no schema rule for type {hint!r}; give the field a parse function")


def _plain(value: Any) -> Any:
    """``value`` as YAML/JSON-ready data: sections to mappings, tuples to lists."""
    if isinstance(value, Section):
        return value.to_dict()
    if isinstance(value, tuple):
        return [_plain(item) for item in value]
    return value


class Section:
    """Base of a declarative config section: a frozen dataclass with :func:`setting` fields.

    ``FIELD`` is the section's dotted name in errors when ``from_dict`` is given none.
    """

    FIELD: ClassVar[str] = ""

    @classmethod
    def hints(cls) -> dict[str, Any]:
        """The resolved type hints of the fields."""
        return typing.get_type_hints(cls)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], field: str | None = None) -> Self:
        """Validate ``data`` (absent keys take the defaults) and build the section.

        Raises:
            ConfigError: naming ``<field>.<key>`` and the allowed values.
        """
        field = cls.FIELD if field is None else field
        require_mapping(field, data)
        fields = dataclasses.fields(cls)  # type: ignore[arg-type]
        reject_unknown_keys(field, data, [f.name for f in fields])
        data = cls.prepare(data, field)
        hints = cls.hints()
        values = {}
        for f in fields:
            dotted = _dotted(field, f.name)
            if f.name in data:
                values[f.name] = check_value(dotted, data[f.name], hints[f.name], spec_of(f))
                continue
            default = _default(f)
            if default is _REQUIRED:
                raise ConfigError(dotted, "is required")
            values[f.name] = default
        section = cls(**values)
        section.check(field)
        return section

    @classmethod
    def prepare(cls, data: Mapping[str, Any], field: str) -> Mapping[str, Any]:
        """The mapping the fields are checked on (default: ``data`` as given).

        A section overrides it for rules on which keys are given together (raise
        :class:`ConfigError` naming ``field``'s key) and for defaults that depend
        on another key (return ``data`` with them added). Runs after the unknown
        keys are rejected, before any field is checked.
        """
        return data

    def check(self, field: str) -> None:
        """Rules across fields; raise :class:`ConfigError` naming ``field``'s key."""

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping (YAML/JSON-ready) that :meth:`from_dict` reads back."""
        fields = dataclasses.fields(self)  # type: ignore[arg-type]
        return {f.name: _plain(getattr(self, f.name)) for f in fields}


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
        default = _default(f)
        shown = "required" if default is _REQUIRED else _plain(default)
        rows.append(Row(dotted, spec.unit, shown, spec.range_text(), spec.description))
    return rows
