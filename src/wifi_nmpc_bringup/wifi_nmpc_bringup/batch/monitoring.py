"""The latency monitor and the adaptation inside the batch loop.

Per tick ``t_k`` (after the plant has advanced to it, before the solve) the monitor
(:class:`~wifi_mpc_controller.online.OnlineMonitor`) reads what the robot side
reports (``feedback``: the plant's :attr:`~unicycle_sim.plant.UnicyclePlant.received`,
the sequence numbers and arrival times of the commands that reached it) or, in the
labelled ``oracle`` mode, the link's own outcome of each command (the batch
counterpart of ``/wifi/latency``); it estimates, and the adapter retunes the
controller. The trace of every tick (the estimates and the figures the controller
used) goes into ``RolloutResult.extra["monitor"]``.
"""

from __future__ import annotations

import math
from typing import Any

from unicycle_sim.plant import UnicyclePlant
from wifi6_link_emulator.schedule import ScheduledLink
from wifi_mpc_controller.adaptation import DelayFigures, LatencyRetunable
from wifi_mpc_controller.controller import Controller
from wifi_mpc_controller.monitor import LatencyEstimate
from wifi_mpc_controller.online import OnlineMonitor
from wifi_mpc_controller.timing_adaptation import retuner_for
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
    "twt_wake_start",
    "residual_mean",
    "residual_delta_p99",
    "samples",
    "valid",
)

TIMING_TRACE = ("wake_interval", "phase", "wake_duration", "service_mean", "service_spread")
"""The wireless-aware controller's timing figures in use, traced as ``used_<name>``."""


def retunable_of(controller: object) -> LatencyRetunable | None:
    """The controller's :class:`LatencyRetunable` (its own, or
    :func:`~wifi_mpc_controller.timing_adaptation.retuner_for`'s)."""
    if hasattr(controller, "retune_latency") and hasattr(controller, "current"):
        return controller
    if isinstance(controller, Controller):
        return retuner_for(controller)
    return None


class RolloutMonitor:
    """One rollout's monitor, adapter and trace (see the module docstring)."""

    def __init__(self, scenario: Scenario, controller: object) -> None:
        self.config = scenario.monitor
        initial = DelayFigures(
            scenario.controller.nominal_delay,
            scenario.controller.delta_p99,
            scenario.controller.tau_max,
        )
        retunable = retunable_of(controller) if self.config.adapt else None
        self.online = OnlineMonitor(self.config, scenario.dt, initial, retunable)
        self._reported = 0
        self.renegotiations: list[float] = []
        self.trace: dict[str, list[Any]] = {name: [] for name in TRACE_FIELDS}
        for name in ("time", "used_nominal_delay", "used_delta_p99", "used_tau_max"):
            self.trace[name] = []
        for name in TIMING_TRACE:
            self.trace[f"used_{name}"] = []

    def tick(
        self, now: float, plant: UnicyclePlant, link: ScheduledLink | None = None
    ) -> LatencyEstimate:
        """Read the robot's reports up to ``now`` [s], estimate, adapt (and renegotiate)."""
        if self.config.source == "feedback":
            received = plant.received
            for report in received[self._reported :]:
                self.online.received(report.seq, report.arrival_time)
            self._reported = len(received)
        estimate = self.online.tick(now)
        advice = self.online.advice
        acting = advice is not None and not advice.aligned_now  # the commands wait now
        if self.config.apply_advice and acting and link is not None and advice is not None:
            tolerance = self.config.advice_tolerance
            interval, wake, duration = advice.interval, advice.wake_time, advice.duration
            if link.renegotiate(now, interval, wake, duration, tolerance):
                self.renegotiations.append(now)
                self.online.renegotiated(now)
        self.trace["time"].append(now)
        values = estimate.to_dict()
        for name in TRACE_FIELDS:
            self.trace[name].append(values[name])
        used = self.online.figures
        self.trace["used_nominal_delay"].append(used.nominal_delay)
        self.trace["used_delta_p99"].append(used.delta_p99)
        self.trace["used_tau_max"].append(used.tau_max)
        adapter = self.online.timing_adapter
        for name in TIMING_TRACE:
            value = math.nan if adapter is None else getattr(adapter.timing, name)
            self.trace[f"used_{name}"].append(value)
        return estimate

    def sent(self, seq: int, send_time: float, delay: float, delivered: bool) -> None:
        """Command ``seq`` left at ``send_time`` [s]; the link's outcome feeds only the oracle."""
        self.online.sent(seq, send_time)
        if self.config.source == "oracle":
            self.online.observe(seq, send_time, send_time + delay if delivered else None)

    def result(self) -> dict[str, Any]:
        """The trace, the change times and the advice (JSON-ready apart from NaN)."""
        advice = self.online.advice
        return {
            "source": self.config.source,
            "trace": self.trace,
            "change_times": list(self.online.monitor.change_times),
            "retunes": self.online.retunes,
            "timing_refused": getattr(self.online.timed, "refused", 0),
            "advice": None if advice is None else advice.to_dict(),
            "renegotiations": list(self.renegotiations),
        }
