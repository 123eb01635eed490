"""Section ``monitor`` of a scenario: the online latency monitor and the adaptation.

Defaults, ranges and their reasons are here, once (``docs/controller.md``, "Online
latency monitor"). Times [s], rates [s/s].
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.validation import (
    reject_unknown_keys,
    require_bool,
    require_choice,
    require_int,
    require_mapping,
    require_range,
)

SOURCES = ("feedback", "oracle")
"""``feedback``: the robot's reports of the commands it received (a real observable);
``oracle``: the emulator's ``/wifi/latency`` records (labelled so in results)."""


@dataclass(frozen=True)
class MonitorConfig:
    """The monitor's settings (section ``monitor``).

    Attributes:
        enabled: run the monitor (default false: the loop is as without it).
        source: ``feedback`` or ``oracle`` (:data:`SOURCES`).
        window: sliding window of the estimates, by send time [s], in (0, 600].
        min_samples: delivered commands in the window before an estimate is valid.
        confidence: level of the confidence bounds, in (0, 1).
        loss_timeout: a command not reported this long after its send is lost [s],
            in (0, 60] (above the largest delay the link can produce).
        interval_min, interval_max, interval_step: grid of candidate TWT intervals [s].
        coherence: least mean resultant length of the deliveries modulo a candidate
            interval for a TWT fit, in (0, 1).
        change_threshold: a delivery deviating from the monitor's prediction by more
            than this many robust standard deviations (floored) is an outlier.
        change_count: consecutive outliers of one sign that declare a change.
        change_floor: least deviation scale of the change test [s].
        adapt: retune the controller from the estimates.
        rate_up, rate_down: largest rate at which the used delta_P99, nominal delay
            and P99 may rise / fall [s/s].
        hysteresis: relative change below which the used figures stay, in [0, 1].
        hysteresis_abs: absolute change below which they stay [s].
        advice_margin: the advised wake start leads the early sends by this [s].
        advice_after: no advice before this long after the first tick [s].
        apply_advice: the link follows the advice (emulates the station renegotiating
            its TWT agreement: graph and batch); advice_tolerance: only when the
            advised wake start differs from the schedule in force by more than this [s].
    """

    enabled: bool = False
    source: str = "feedback"
    window: float = 4.0
    min_samples: int = 6
    confidence: float = 0.95
    loss_timeout: float = 0.5
    interval_min: float = 0.01
    interval_max: float = 0.5
    interval_step: float = 0.0005
    coherence: float = 0.95
    change_threshold: float = 4.0
    change_count: int = 3
    change_floor: float = 0.002
    adapt: bool = True
    rate_up: float = 0.2
    rate_down: float = 0.05
    hysteresis: float = 0.1
    hysteresis_abs: float = 0.001
    advice_margin: float = 0.0015
    advice_after: float = 2.0
    apply_advice: bool = False
    advice_tolerance: float = 0.002

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], field: str = "monitor") -> MonitorConfig:
        """Validate ``data`` (unknown keys rejected); errors name the dotted field and range."""
        require_mapping(field, data)
        names = [f.name for f in dataclasses.fields(cls)]
        reject_unknown_keys(field, data, names)
        d = cls()

        def get(name: str) -> Any:
            return data.get(name, getattr(d, name))

        def number(name: str, low: float, high: float, *, low_open: bool = False) -> float:
            return require_range(f"{field}.{name}", get(name), low, high, low_open=low_open)

        interval_min = number("interval_min", 0.0, 10.0, low_open=True)
        interval_max = number("interval_max", 0.0, 10.0, low_open=True)
        if interval_max <= interval_min:
            raise ConfigError(
                f"{field}.interval_max",
                f"must be in ({interval_min:g}, 10] (above interval_min), got {interval_max:g}",
            )
        interval_step = number("interval_step", 0.0, interval_max - interval_min, low_open=True)
        if (interval_max - interval_min) / interval_step > 100_000:
            raise ConfigError(
                f"{field}.interval_step",
                f"gives more than 100000 candidates; must be in "
                f"[{(interval_max - interval_min) / 100_000:g}, {interval_max - interval_min:g}]",
            )
        confidence = number("confidence", 0.0, 1.0, low_open=True)
        if confidence >= 1.0:
            raise ConfigError(f"{field}.confidence", f"must be in (0, 1), got {confidence:g}")
        coherence = number("coherence", 0.0, 1.0, low_open=True)
        if coherence >= 1.0:
            raise ConfigError(f"{field}.coherence", f"must be in (0, 1), got {coherence:g}")
        return cls(
            enabled=require_bool(f"{field}.enabled", get("enabled")),
            source=require_choice(f"{field}.source", get("source"), SOURCES),
            window=number("window", 0.0, 600.0, low_open=True),
            min_samples=require_int(f"{field}.min_samples", get("min_samples"), 3, 100_000),
            confidence=confidence,
            loss_timeout=number("loss_timeout", 0.0, 60.0, low_open=True),
            interval_min=interval_min,
            interval_max=interval_max,
            interval_step=interval_step,
            coherence=coherence,
            change_threshold=number("change_threshold", 0.0, 100.0, low_open=True),
            change_count=require_int(f"{field}.change_count", get("change_count"), 1, 1000),
            change_floor=number("change_floor", 0.0, 1.0),
            adapt=require_bool(f"{field}.adapt", get("adapt")),
            rate_up=number("rate_up", 0.0, 1000.0),
            rate_down=number("rate_down", 0.0, 1000.0),
            hysteresis=number("hysteresis", 0.0, 1.0),
            hysteresis_abs=number("hysteresis_abs", 0.0, 1.0),
            advice_margin=number("advice_margin", 0.0, 1.0),
            advice_after=number("advice_after", 0.0, 1e6),
            apply_advice=require_bool(f"{field}.apply_advice", get("apply_advice")),
            advice_tolerance=number("advice_tolerance", 0.0, 1.0),
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping that :meth:`from_dict` reads back."""
        return dataclasses.asdict(self)
