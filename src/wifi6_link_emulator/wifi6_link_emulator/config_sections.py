"""Shared helpers of the link config sections, and the sections ``traffic`` and ``burst``.

Re-exported by :mod:`wifi6_link_emulator.config` (import them from there).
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
    require_mapping,
    require_number,
    require_range,
)


def _section(field: str, data: object, known: tuple[str, ...]) -> Mapping[str, Any]:
    mapping = require_mapping(field, data)
    reject_unknown_keys(field, mapping, known)
    return mapping


def _sequence(field: str, data: Mapping[str, Any], key: str) -> list[Any]:
    value = data.get(key, [])
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
        raise ConfigError(field, f"must be a list, got {value!r}")
    return list(value)


def _names(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls))


def _choice_number(field: str, value: object, choices: tuple[float, ...]) -> float:
    number = require_number(field, value)
    for choice in choices:
        if math.isclose(number, choice):
            return choice
    raise ConfigError(field, f"must be one of {list(choices)}, got {number:g}")


class _Section:
    """Shared ``to_dict`` of the flat config sections."""

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form that ``from_dict`` accepts."""
        data: dict[str, Any] = dataclasses.asdict(self)  # type: ignore[call-overload]
        return data


@dataclass(frozen=True)
class TrafficConfig(_Section):
    """The robot's own control traffic as the vectorised sampler generates it.

    Packet k arrives at ``k * control_period + compute_time`` (+ Gaussian jitter).
    The event-driven scheduler takes real arrival times instead.
    """

    control_period: float = 0.1
    """Control period h [s], > 0."""
    compute_time: float = 0.0
    """Offset of the send instant after the control tick [s] (solve time), >= 0."""
    compute_jitter: float = 0.0
    """Standard deviation of the send instant [s], >= 0."""

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], field: str = "link.traffic") -> TrafficConfig:
        """Validate ``data`` into a :class:`TrafficConfig`."""
        data = _section(field, data, _names(cls))
        d = cls()
        period = require_range(
            f"{field}.control_period",
            data.get("control_period", d.control_period),
            0.0,
            3600.0,
            low_open=True,
        )
        compute = require_range(
            f"{field}.compute_time", data.get("compute_time", d.compute_time), 0.0, 3600.0
        )
        jitter = require_range(
            f"{field}.compute_jitter", data.get("compute_jitter", d.compute_jitter), 0.0, 3600.0
        )
        return cls(period, compute, jitter)


@dataclass(frozen=True)
class BurstConfig(_Section):
    """Temporal correlation of the per-packet channel/contention outcome."""

    model: str = "none"
    """"none", "geometric" (the paper's Geometric(p)) or "gilbert_elliott"."""
    p: float = 0.128
    """Geometric(p): probability that a burst ends after each packet, in (0, 1]."""
    p_good_to_bad: float = 0.02
    """Gilbert-Elliott: per-packet probability good -> bad, in (0, 1]."""
    p_bad_to_good: float = 0.128
    """Gilbert-Elliott: per-packet probability bad -> good, in (0, 1]."""
    bad_snr_drop_db: float = 10.0
    """Gilbert-Elliott: SNR loss in the bad state [dB], in [0, 60]."""

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], field: str = "link.burst") -> BurstConfig:
        """Validate ``data`` into a :class:`BurstConfig`."""
        data = _section(field, data, _names(cls))
        d = cls()
        model = require_choice(
            f"{field}.model", data.get("model", d.model), ("none", "geometric", "gilbert_elliott")
        )

        def prob(key: str) -> float:
            value = data.get(key, getattr(d, key))
            return require_range(f"{field}.{key}", value, 0.0, 1.0, low_open=True)

        drop = require_range(
            f"{field}.bad_snr_drop_db", data.get("bad_snr_drop_db", d.bad_snr_drop_db), 0.0, 60.0
        )
        return cls(model, prob("p"), prob("p_good_to_bad"), prob("p_bad_to_good"), drop)
