"""The link calibration of a scenario, applied once (pure).

A scenario whose ``controller.calibrate`` is true asks for the tube / delay
compensation figures (``nominal_delay``, ``tau_max``, ``delta_p99``) to be
measured on the link model before the run (and, for ``variant: wireless_aware``,
the link's timing figures, ``controller.timing``: the TWT schedule as configured
and the service time left after it, see :func:`link_timing`).
:func:`calibrated_scenario` is the
one place that does it; the batch loop, the graph's parameters and the bag
analysis all call it, and everything downstream (the nodes, the workers) sees
only resolved scenarios, whose controller section carries no ``calibrate`` key.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.contention import ContentionModel
from wifi6_link_emulator.model import LatencyModel, LatencySamples
from wifi6_link_emulator.statistics import LatencyStatistics, latency_statistics
from wifi6_link_emulator.streams import contention_tables
from wifi_mpc_controller.config import ControllerConfig
from wifi_mpc_controller.timing import LinkTiming
from wifi_nmpc_bringup.config.scenario import Scenario
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.rng import child_rng


@dataclass(frozen=True)
class Calibration:
    """Latency figures the tube / delay compensation are calibrated with.

    Attributes:
        statistics: latency statistics of the calibration packets.
        nominal_delay: ``d_bar`` written into the controller [s].
        tau_max: P99 delay written into the controller [s].
        delta_p99: ``P99(|d - d_bar|)`` written into the controller [s].
        packets: packets sent; compute_time: their offset after each tick [s].
    """

    statistics: LatencyStatistics
    nominal_delay: float
    tau_max: float
    delta_p99: float
    packets: int
    compute_time: float
    timing: LinkTiming | None = None
    residuals: ResidualCalibration | None = None

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping (JSON-ready; ``timing``/``residuals`` only when calibrated)."""
        data: dict[str, Any] = {
            "statistics": self.statistics.to_dict(),
            "nominal_delay": self.nominal_delay,
            "tau_max": self.tau_max,
            "delta_p99": self.delta_p99,
            "packets": self.packets,
            "compute_time": self.compute_time,
        }
        if self.timing is not None:
            data["timing"] = self.timing.to_dict()
        if self.residuals is not None:
            data["residuals"] = self.residuals.to_dict()
        return data

    def with_residuals(self, residuals: ResidualCalibration) -> Calibration:
        """This calibration with the measured residuals of the ``quantile`` tube."""
        return dataclasses.replace(self, residuals=residuals)


@dataclass(frozen=True)
class ResidualCalibration:
    """The measured one-step prediction errors the ``quantile`` tube is sized from
    (:mod:`wifi_nmpc_bringup.batch.residuals` runs the calibration rollouts).

    Attributes:
        position: the position quantile [m]; heading: the heading quantile [rad].
        coverage: the stated level [-]; scores: one-step errors pooled.
        rollouts: the calibration rollout indices.
    """

    position: float
    heading: float
    coverage: float
    scores: int
    rollouts: tuple[int, ...]

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping (JSON-ready)."""
        return {
            "position": self.position,
            "heading": self.heading,
            "coverage": self.coverage,
            "scores": self.scores,
            "rollouts": list(self.rollouts),
        }


def link_timing(
    link: LinkConfig, samples: LatencySamples, send_offset: float, coverage: float
) -> LinkTiming:
    """The wireless-aware controller's timing figures from the link and its packets.

    The TWT schedule is copied from the link's configuration; the service time is
    what the calibration packets took after their release (``delay - TWT wait -
    queue``: the controller predicts the release exactly and models the queue
    behind its own previous frame). ``service_spread`` is the ``coverage`` quantile
    of ``|service - mean|`` [s].
    """
    twt = link.twt
    gated = bool(link.enabled and twt.enabled and twt.wake_duration < twt.wake_interval)
    delivered = ~samples.dropped
    service = (
        samples.delay[delivered]
        - samples.components["twt"][delivered]
        - samples.components["queue"][delivered]
    )
    mean = float(np.mean(service)) if service.size else 0.0
    spread = float(np.quantile(np.abs(service - mean), coverage)) if service.size else 0.0
    return LinkTiming(
        wake_interval=float(twt.wake_interval) if gated else 0.0,
        wake_duration=float(twt.wake_duration) if gated else 0.0,
        phase=float(twt.phase) if gated else 0.0,
        send_offset=float(send_offset),
        service_mean=mean,
        service_spread=spread,
        loss_rate=float(np.mean(samples.dropped)) if samples.dropped.size else 0.0,
    )


def rollout_controller(scenario: Scenario, rollout: int) -> ControllerConfig:
    """The controller section of rollout ``rollout``: for ``wireless_aware`` with a TWT
    phase drawn per rollout, its ``timing.phase`` is that rollout's phase (the station
    knows its TWT agreement: the schedule is negotiated, not measured); else unchanged."""
    config = scenario.controller
    if config.variant != "wireless_aware" or scenario.twt_phase_pinned or not config.timing.twt:
        return config
    phase = float(scenario.rollout_link(rollout).twt.phase)
    return config.with_timing(dataclasses.replace(config.timing, phase=phase))


def nominal_compute_time(scenario: Scenario) -> float:
    """The send offset used for calibration: the fixed compute time, or 0 if measured [s]."""
    compute = scenario.batch.compute_time
    return 0.0 if isinstance(compute, str) else float(compute)


def calibrate(scenario: Scenario, contention: ContentionModel | None = None) -> Calibration:
    """Send ``batch.calibration_packets`` through the link model on the control timeline.

    Packet ``k`` arrives at ``k * dt + compute_time``, the instants the closed
    loop sends at, so TWT phase effects are in the statistics. The link's
    vectorised sampler (:class:`LatencyModel`, same physics and queueing as the
    scheduler) draws them at once from ``child_rng(seed, "calibration", "link")``:
    independent of every rollout.
    """
    packets = scenario.batch.calibration_packets
    compute = nominal_compute_time(scenario)
    arrivals = np.arange(packets, dtype=float) * scenario.dt + compute
    model = LatencyModel(
        # a TWT phase drawn per rollout: the calibration has its own draw
        scenario.rollout_link("calibration"),
        child_rng(scenario.seed, "calibration", "link"),
        contention or contention_tables(scenario.link, scenario.seed),
    )
    samples = model.sample(packets, arrival_times=arrivals)
    delays, dropped = samples.delay, samples.dropped
    statistics = latency_statistics(delays, dropped)
    wireless = scenario.controller.variant == "wireless_aware"
    return Calibration(
        statistics=statistics,
        nominal_delay=float(statistics.d_bar),
        tau_max=float(statistics.p99),
        delta_p99=float(statistics.delta_p99),
        packets=packets,
        compute_time=compute,
        timing=dataclasses.replace(
            link_timing(scenario.link, samples, compute, scenario.controller.coverage),
            actuator_timeout=scenario.plant.plan_command_timeout or 0.0,
        )
        if wireless
        else None,
    )


def calibrated_scenario(
    scenario: Scenario, contention: ContentionModel | None = None
) -> tuple[Scenario, Calibration | None]:
    """Apply the link calibration to the controller when ``controller.calibrate`` is set.

    Raises:
        ConfigError: the calibrated figures are outside the controller's ranges
            (for example ``delta_p99 >= dt``: the tube is not defined there).
    """
    if not scenario.calibrate:
        return scenario, None
    calibration = calibrate(scenario, contention)
    try:
        controller = scenario.controller.with_latency(
            calibration.nominal_delay, calibration.delta_p99, calibration.tau_max
        )
        if calibration.timing is not None:
            controller = controller.with_timing(calibration.timing)
        updated = scenario.replace(controller=controller)
    except ConfigError as error:
        raise ConfigError(
            "controller.calibrate",
            f"the link's calibrated latency does not fit the controller ({error})",
        ) from error
    return updated.replace(calibrate=False), calibration
