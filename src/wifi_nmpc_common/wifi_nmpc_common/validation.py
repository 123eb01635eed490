"""Validation helpers that raise :class:`~wifi_nmpc_common.errors.ConfigError`.

Each helper checks one value and returns it converted, so config constructors
read as a list of checks::

    interval = require_range("twt.wake_interval", value, low=0.0, low_open=True)
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from wifi_nmpc_common.errors import ConfigError


def require_number(field: str, value: object) -> float:
    """Return ``value`` as a finite float, or raise naming ``field``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(field, f"must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise ConfigError(field, f"must be finite, got {number}")
    return number


def _range_text(low: float | None, high: float | None, low_open: bool, high_open: bool) -> str:
    left = "(" if low_open or low is None else "["
    right = ")" if high_open or high is None else "]"
    lo = "-inf" if low is None else f"{low:g}"
    hi = "inf" if high is None else f"{high:g}"
    return f"{left}{lo}, {hi}{right}"


def require_range(
    field: str,
    value: object,
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
    high_open: bool = False,
) -> float:
    """Return ``value`` as a finite float inside the given interval.

    ``low_open``/``high_open`` make the respective bound exclusive. The error
    message states the interval in the usual notation, e.g. ``(0, inf)``.
    """
    number = require_number(field, value)
    allowed = _range_text(low, high, low_open, high_open)
    if low is not None and (number < low or (low_open and number == low)):
        raise ConfigError(field, f"must be in {allowed}, got {number:g}")
    if high is not None and (number > high or (high_open and number == high)):
        raise ConfigError(field, f"must be in {allowed}, got {number:g}")
    return number


def require_positive(field: str, value: object) -> float:
    """Return ``value`` as a float in (0, inf)."""
    return require_range(field, value, low=0.0, low_open=True)


def require_non_negative(field: str, value: object) -> float:
    """Return ``value`` as a float in [0, inf)."""
    return require_range(field, value, low=0.0)


def require_int(field: str, value: object, low: int | None = None, high: int | None = None) -> int:
    """Return ``value`` as an int inside [low, high]."""
    if isinstance(value, bool) or not isinstance(value, int):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise ConfigError(field, f"must be an integer, got {value!r}")
    if (low is not None and value < low) or (high is not None and value > high):
        lo = "-inf" if low is None else str(low)
        hi = "inf" if high is None else str(high)
        raise ConfigError(field, f"must be an integer in [{lo}, {hi}], got {value}")
    return value


def require_choice(field: str, value: object, choices: Iterable[str]) -> str:
    """Return ``value`` if it is one of ``choices``."""
    allowed = list(choices)
    if not isinstance(value, str) or value not in allowed:
        raise ConfigError(field, f"must be one of {allowed}, got {value!r}")
    return value


def require_bool(field: str, value: object) -> bool:
    """Return ``value`` if it is a bool."""
    if not isinstance(value, bool):
        raise ConfigError(field, f"must be true or false, got {value!r}")
    return value


def require_vector(field: str, value: object, length: int | None = None) -> tuple[float, ...]:
    """Return ``value`` as a tuple of finite floats (of ``length`` items if given)."""
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        raise ConfigError(field, f"must be a list of numbers, got {value!r}")
    if length is not None and len(value) != length:
        raise ConfigError(field, f"must have {length} items, got {len(value)}")
    return tuple(require_number(f"{field}[{i}]", item) for i, item in enumerate(value))


def require_mapping(field: str, value: object) -> Mapping[str, Any]:
    """Return ``value`` if it is a mapping with string keys."""
    if not isinstance(value, Mapping):
        raise ConfigError(field, f"must be a mapping, got {type(value).__name__}")
    return value


def reject_unknown_keys(field: str, mapping: Mapping[str, Any], known: Iterable[str]) -> None:
    """Raise if ``mapping`` holds a key outside ``known`` (catches typos in files)."""
    allowed = set(known)
    unknown = sorted(str(key) for key in mapping if key not in allowed)
    if unknown:
        prefix = f"{field}." if field else ""
        raise ConfigError(
            f"{prefix}{unknown[0]}", f"unknown key; allowed keys are {sorted(allowed)}"
        )
