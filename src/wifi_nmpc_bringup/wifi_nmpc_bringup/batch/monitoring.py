"""The latency monitor and the adaptation inside the batch loop.

Per tick ``t_k`` (after the plant has advanced to it, before the solve) the monitor
reads what the robot side reports (``feedback``: the plant's
:attr:`~unicycle_sim.plant.UnicyclePlant.received`, the sequence numbers and
arrival times of the commands that reached it) or, in the labelled ``oracle``
mode, the link's own outcome of each command (the batch counterpart of
``/wifi/latency``); it estimates, and the adapter retunes the controller. The
trace of every tick (the estimates and the figures the controller used) goes into
``RolloutResult.extra["monitor"]``.
"""

from __future__ import annotations

import math
from typing import Any

from unicycle_sim.plant import UnicyclePlant
from wifi_mpc_controller.adaptation import (
    ControllerRetuner,
    DelayFigures,
    LatencyAdapter,
    LatencyRetunable,
)
from wifi_mpc_controller.advice import TwtAdvice, twt_advice
from wifi_mpc_controller.controller import Controller
from wifi_mpc_controller.monitor import LatencyEstimate, LatencyMonitor
from wifi_mpc_controller.monitor_config import MonitorConfig
from wifi_nmpc_bringup.config.scenario import Scenario

TRACE_FIELDS = (
    "d_bar",
    "d_bar_low",
    "d_bar_high",
    "p99",
    "delta_p99",
    "delta_p99_low",
    "delta_p99_high",
    "predicted_d_bar",
    "predicted_p99",
    "predicted_delta_p99",
    "loss_rate",
    "burst_p",
    "twt_interval",
    "twt_phase",
    "samples",
    "valid",
)


def retunable_of(controller: object) -> LatencyRetunable | None:
    """The controller's :class:`LatencyRetunable` (its own, or :class:`ControllerRetuner`)."""
    if hasattr(controller, "retune_latency") and hasattr(controller, "current"):
        return controller
    if isinstance(controller, Controller):
        return ControllerRetuner(controller)
    return None


class RolloutMonitor:
    """One rollout's monitor, adapter and trace (see the module docstring)."""

    def __init__(self, scenario: Scenario, controller: object, send_offset: float) -> None:
        config: MonitorConfig = scenario.monitor
        self.config = config
        self.monitor = LatencyMonitor(config, scenario.dt)
        self.send_offset = send_offset
        self.dt = scenario.dt
        self.retunable = retunable_of(controller) if config.adapt else None
        initial = DelayFigures(
            scenario.controller.nominal_delay,
            scenario.controller.delta_p99,
            scenario.controller.tau_max,
        )
        if self.retunable is not None and self.retunable.current() != initial:
            self.retunable.retune_latency(initial)
        self.adapter = LatencyAdapter(config, initial)
        self._reported = 0
        self.trace: dict[str, list[Any]] = {name: [] for name in TRACE_FIELDS}
        self.trace["time"] = []
        for name in ("used_nominal_delay", "used_delta_p99", "used_tau_max"):
            self.trace[name] = []
        self.last: LatencyEstimate | None = None

    def tick(self, now: float, plant: UnicyclePlant) -> LatencyEstimate:
        """Read the robot's reports up to ``now`` [s], estimate, adapt."""
        if self.config.source == "feedback":
            received = plant.received
            for report in received[self._reported :]:
                self.monitor.received(report.seq, report.arrival_time)
            self._reported = len(received)
        estimate = self.monitor.update(now)
        figures = self.adapter.step(now, estimate)
        if figures is not None and self.retunable is not None:
            self.retunable.retune_latency(figures)
        self.trace["time"].append(now)
        values = estimate.to_dict()
        for name in TRACE_FIELDS:
            self.trace[name].append(values[name])
        used = self.adapter.figures
        self.trace["used_nominal_delay"].append(used.nominal_delay)
        self.trace["used_delta_p99"].append(used.delta_p99)
        self.trace["used_tau_max"].append(used.tau_max)
        self.last = estimate
        return estimate

    def sent(self, seq: int, send_time: float, delay: float, delivered: bool) -> None:
        """Command ``seq`` left at ``send_time`` [s]; the link's outcome feeds only the oracle."""
        if self.config.source == "oracle":
            arrival = send_time + delay if delivered else None
            self.monitor.observe(seq, send_time, arrival)
        else:
            self.monitor.sent(seq, send_time)

    def advice(self) -> TwtAdvice | None:
        """The TWT advice from the last estimate (None without a fitted schedule)."""
        if self.last is None:
            return None
        return twt_advice(self.last, self.dt, self.send_offset, self.config.advice_margin)

    def result(self) -> dict[str, Any]:
        """The trace, the change times and the advice (JSON-ready apart from NaN)."""
        advice = self.advice()
        return {
            "source": self.config.source,
            "trace": self.trace,
            "change_times": list(self.monitor.change_times),
            "retunes": getattr(self.retunable, "retunes", math.nan),
            "advice": None if advice is None else advice.to_dict(),
        }
