"""Retuning a controller's delay figures from the latency monitor (pure).

    retuner = ControllerRetuner(controller)          # or any LatencyRetunable
    adapter = LatencyAdapter(config, retuner.current())
    figures = adapter.step(now, estimate)            # None: nothing to change
    if figures is not None:
        retuner.retune_latency(figures)

The adapter follows the monitor's predicted figures (``predicted_d_bar``,
``predicted_p99``, ``predicted_delta_p99``: the control timeline's delays under
the fitted TWT schedule) with

* hysteresis: nothing changes while every target is within ``hysteresis`` (relative)
  or ``hysteresis_abs`` of the figure in use;
* bounded rate: a figure rises by at most ``rate_up`` and falls by at most
  ``rate_down`` seconds per second since the previous step (tighten fast, relax slowly);
* only valid estimates (enough samples in the window since the last change) move
  anything, and none while a change may be under way (``change_pending``).

:class:`LatencyRetunable` is the small interface a controller offers for this; the
tube / NMPC :class:`~wifi_mpc_controller.controller.Controller` implements it through
:class:`ControllerRetuner` (its ``retune``: margins only, same solver); another
controller (e.g. a packetized one with its own delay prediction) implements
``current`` and ``retune_latency`` itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from wifi_mpc_controller.controller import Controller
from wifi_mpc_controller.monitor import LatencyEstimate
from wifi_mpc_controller.monitor_config import MonitorConfig
from wifi_nmpc_common.errors import ConfigError

RETUNABLE_VARIANTS = ("nmpc", "tube")
"""Variants whose delay figures are OCP parameters (``Controller.retune`` keeps the solver)."""


@dataclass(frozen=True)
class DelayFigures:
    """The delay figures a controller uses [s]."""

    nominal_delay: float
    delta_p99: float
    tau_max: float

    def as_tuple(self) -> tuple[float, float, float]:
        """``(nominal_delay, delta_p99, tau_max)`` [s]."""
        return self.nominal_delay, self.delta_p99, self.tau_max


class LatencyRetunable(Protocol):
    """What the adaptation needs of a controller."""

    def current(self) -> DelayFigures:
        """The delay figures in use [s]."""

    def retune_latency(self, figures: DelayFigures) -> None:
        """Use ``figures`` from the next solve on."""


class ControllerRetuner:
    """:class:`LatencyRetunable` for :class:`Controller` (variants nmpc and tube).

    Raises:
        ConfigError: the controller's variant has its delay in the OCP's structure.
    """

    def __init__(self, controller: Controller) -> None:
        if controller.config.variant not in RETUNABLE_VARIANTS:
            raise ConfigError(
                "monitor.adapt",
                f"needs controller.variant in {list(RETUNABLE_VARIANTS)}, got "
                f"{controller.config.variant!r} (its delay is part of the OCP)",
            )
        self.controller = controller
        self.retunes = 0

    def current(self) -> DelayFigures:
        """The figures of the controller's config [s]."""
        config = self.controller.config
        return DelayFigures(config.nominal_delay, config.delta_p99, config.tau_max)

    def retune_latency(self, figures: DelayFigures) -> None:
        """``Controller.retune`` with the figures, keeping the warm start."""
        config = self.controller.config.with_latency(
            figures.nominal_delay, figures.delta_p99, figures.tau_max
        )
        self.controller.retune(config, reset=False)
        self.retunes += 1


def _toward(current: float, target: float, up: float, down: float) -> float:
    if target > current:
        return min(target, current + up)
    return max(target, current - down)


class LatencyAdapter:
    """Hysteresis and rate limits between the monitor and a controller (module docstring)."""

    def __init__(self, config: MonitorConfig, initial: DelayFigures) -> None:
        self.config = config
        self.figures = initial
        self._last_time = math.nan

    def _within_band(self, current: float, target: float) -> bool:
        band = self.config.hysteresis * max(abs(current), abs(target)) + self.config.hysteresis_abs
        return abs(target - current) <= band

    def step(self, now: float, estimate: LatencyEstimate) -> DelayFigures | None:
        """The figures to use from ``now`` [s] on, or None when they stay."""
        elapsed = 0.0 if math.isnan(self._last_time) else max(0.0, now - self._last_time)
        self._last_time = now
        if not self.config.adapt or not estimate.valid or estimate.change_pending:
            return None
        targets = (
            estimate.predicted_d_bar,
            estimate.predicted_delta_p99,
            max(estimate.predicted_p99, estimate.predicted_d_bar),
        )
        if not all(math.isfinite(t) and t >= 0.0 for t in targets):
            return None
        current = self.figures.as_tuple()
        if all(self._within_band(c, t) for c, t in zip(current, targets, strict=True)):
            return None
        up, down = self.config.rate_up * elapsed, self.config.rate_down * elapsed
        moved = [_toward(c, t, up, down) for c, t in zip(current, targets, strict=True)]
        nominal, delta, tau = moved
        updated = DelayFigures(nominal, delta, max(tau, nominal))
        if updated == self.figures:
            return None
        self.figures = updated
        return updated
