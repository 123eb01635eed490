"""The link calibration of a scenario, applied once (pure).

A scenario whose ``controller.calibrate`` is true asks for the tube / delay
compensation figures (``nominal_delay``, ``tau_max``, ``delta_p99``) to be
measured on the link model before the run. :func:`calibrated_scenario` is the
one place that does it; the batch loop, the graph's parameters and the bag
analysis all call it, and everything downstream (the nodes, the workers) sees
only resolved scenarios, whose controller section carries no ``calibrate`` key.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from wifi6_link_emulator.contention import ContentionModel
from wifi6_link_emulator.model import LatencyModel
from wifi6_link_emulator.statistics import LatencyStatistics, latency_statistics
from wifi6_link_emulator.streams import contention_tables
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

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping (JSON-ready)."""
        return {
            "statistics": self.statistics.to_dict(),
            "nominal_delay": self.nominal_delay,
            "tau_max": self.tau_max,
            "delta_p99": self.delta_p99,
            "packets": self.packets,
            "compute_time": self.compute_time,
        }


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
    return Calibration(
        statistics=statistics,
        nominal_delay=float(statistics.d_bar),
        tau_max=float(statistics.p99),
        delta_p99=float(statistics.delta_p99),
        packets=packets,
        compute_time=compute,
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
        updated = scenario.replace(
            controller=scenario.controller.with_latency(
                calibration.nominal_delay, calibration.delta_p99, calibration.tau_max
            )
        )
    except ConfigError as error:
        raise ConfigError(
            "controller.calibrate",
            f"the link's calibrated latency does not fit the controller ({error})",
        ) from error
    return updated.replace(calibrate=False), calibration
