"""Section ``monitor`` of a scenario: the online latency monitor and the adaptation.

Defaults, ranges and their reasons are here, once (``docs/controller.md``, "Online
latency monitor"); the fields are :mod:`wifi_nmpc_common.schema` settings. Times [s],
rates [s/s].
"""

from __future__ import annotations

from dataclasses import dataclass

from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.schema import Section, setting

SOURCES = ("feedback", "oracle")
"""``feedback``: the robot's reports of the commands it received (a real observable);
``oracle``: the emulator's ``/wifi/latency`` records (labelled so in results)."""

MAX_CANDIDATES = 100_000
"""Most candidate TWT intervals of the grid."""


@dataclass(frozen=True)
class MonitorConfig(Section):
    """The monitor's settings (section ``monitor``); each field's meaning is its description."""

    FIELD = "monitor"

    enabled: bool = setting(False, "run the monitor (false: the loop is as without it)")
    source: str = setting(
        "feedback", "feedback: the robot's reports; oracle: the emulator's records", choices=SOURCES
    )
    window: float = setting(
        4.0, "sliding window of the estimates, by send time", "s", low=0.0, high=600.0,
        low_open=True,
    )  # fmt: skip
    min_samples: int = setting(
        6, "delivered commands in the window before an estimate is valid", low=3, high=100_000
    )
    confidence: float = setting(
        0.95, "level of the confidence bounds", low=0.0, high=1.0, low_open=True, high_open=True
    )
    loss_timeout: float = setting(
        0.5, "a command not reported this long after its send is lost", "s", low=0.0,
        high=60.0, low_open=True,
    )  # fmt: skip
    interval_min: float = setting(
        0.01, "smallest candidate TWT interval", "s", low=0.0, high=10.0, low_open=True
    )
    interval_max: float = setting(
        0.5, "largest candidate TWT interval (above interval_min)", "s", low=0.0, high=10.0,
        low_open=True,
    )  # fmt: skip
    interval_step: float = setting(
        0.0005, "spacing of the candidate intervals", "s", low=0.0, high=10.0, low_open=True
    )
    coherence: float = setting(
        0.95, "least mean resultant length of the deliveries modulo a fitted interval",
        low=0.0, high=1.0, low_open=True, high_open=True,
    )  # fmt: skip
    change_threshold: float = setting(
        4.0, "a deviation beyond this many robust standard deviations is an outlier",
        low=0.0, high=100.0, low_open=True,
    )  # fmt: skip
    change_count: int = setting(
        3, "consecutive outliers of one sign that declare a change", low=1, high=1000
    )
    change_floor: float = setting(
        0.002, "least deviation scale of the outlier-run change test", "s", low=0.0, high=1.0
    )
    change_quantile: float = setting(
        0.75, "the exceedance test compares new residuals with this quantile's confidence "
        "bounds in the window (and those of 1 - it)", low=0.5, high=0.99, low_open=True,
    )  # fmt: skip
    change_block: int = setting(
        14, "the exceedance test counts over this many latest deliveries", low=3, high=1000
    )
    change_alpha: float = setting(
        1e-5, "false-alarm level of one exceedance count (binomial tail)", low=0.0, high=0.5,
        low_open=True,
    )  # fmt: skip
    change_reference: float = setting(
        60.0, "the exceedance test's reference: the deliveries since the last change, at "
        "most this long (long enough to have seen the link's bursts)", "s", low=0.0,
        high=3600.0, low_open=True,
    )  # fmt: skip
    change_resolution: float = setting(
        1e-4, "residuals are rounded to this before the exceedance test: shifts below it do "
        "not matter to the controller (its figures are ms)",
        "s", low=0.0, high=0.01,
    )  # fmt: skip
    fit_every: float = setting(
        1.0, "refit the TWT schedule at most this often once it fits (and whenever the "
        "delivered commands in the window grew by half since the last fit)", "s", low=0.0,
        high=600.0,
    )  # fmt: skip
    adapt: bool = setting(True, "retune the controller from the estimates")
    rate_up: float = setting(
        0.2, "largest rate at which the used delay figures rise", "s/s", low=0.0, high=1000.0
    )
    rate_down: float = setting(
        0.05, "largest rate at which the used delay figures fall", "s/s", low=0.0, high=1000.0
    )
    hysteresis: float = setting(
        0.1, "relative change below which the used figures stay", low=0.0, high=1.0
    )
    hysteresis_abs: float = setting(
        0.001, "absolute change below which the used figures stay", "s", low=0.0, high=1.0
    )
    advice_margin: float = setting(
        0.0015, "the advised wake start leads the early sends by this", "s", low=0.0, high=1.0
    )
    advice_after: float = setting(
        2.0, "no advice before this long after the first tick", "s", low=0.0, high=1e6
    )
    apply_advice: bool = setting(
        False, "the link follows the advice (the station renegotiates its TWT agreement)"
    )
    advice_tolerance: float = setting(
        0.002, "advice is acted on only when the commands wait longer, and differs from the "
        "schedule in force by more", "s", low=0.0, high=1.0,
    )  # fmt: skip

    def check(self, field: str) -> None:
        """interval_max above interval_min; at most :data:`MAX_CANDIDATES` candidates."""
        span = self.interval_max - self.interval_min
        if span <= 0.0:
            raise ConfigError(
                f"{field}.interval_max",
                f"must be in ({self.interval_min:g}, 10] (above interval_min), "
                f"got {self.interval_max:g}",
            )
        if span / self.interval_step > MAX_CANDIDATES:
            raise ConfigError(
                f"{field}.interval_step",
                f"gives more than {MAX_CANDIDATES} candidates; must be in "
                f"[{span / MAX_CANDIDATES:g}, {span:g}]",
            )
