"""The command link of a batch rollout run before the rollout: its outcomes at the send instants.

With a fixed ``batch.compute_time`` the command of step ``k`` is sent at
``k * dt + compute_time`` whatever the controller computes, so the link's draws
(stream ``child_rng(seed, "rollout", r, "link")``) do not depend on the
controller: the whole flow runs at once
(:meth:`~wifi6_link_emulator.schedule.ScheduledLink.transmit_times`, the same
outcomes as one call per command), before the rollout or in the experiment's
preparation, and the loop reads the outcome of each step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from wifi6_link_emulator.contention import ContentionModel
from wifi6_link_emulator.schedule import ScheduledLink
from wifi_nmpc_bringup.config.calibration import nominal_compute_time
from wifi_nmpc_bringup.config.scenario import Scenario
from wifi_nmpc_common.errors import ConfigError

FloatArray = NDArray[np.float64]


def command_sends(scenario: Scenario, first: int = 0) -> list[float]:
    """The nominal send instants ``k * dt + compute_time`` of steps ``first ..`` [s] (the
    rollout loop's float expression; a fixed ``batch.compute_time``)."""
    dt, fixed = scenario.dt, float(scenario.batch.compute_time)
    return [k * dt + fixed for k in range(first, scenario.steps)]


def nominal_command_sends(scenario: Scenario) -> NDArray[np.float64]:
    """The send instants ``k * dt + compute_time`` of steps ``0 .. steps - 1`` [s], at the
    batch's nominal compute time (``measured``: its nominal value): where the link's tables
    are looked up before the rollouts run."""
    steps = np.arange(scenario.steps, dtype=np.float64)
    sends: NDArray[np.float64] = steps * scenario.dt + nominal_compute_time(scenario)
    return sends


def command_flow(
    scenario: Scenario, rollout: int, contention: ContentionModel, first: int = 0
) -> tuple[list[float], list[bool]]:
    """``(delays [s] (NaN: lost), delivered)`` of the commands of steps ``first ..``, sent at
    :func:`command_sends` on rollout ``rollout``'s link."""
    scheduler = ScheduledLink(
        scenario.rollout_link_schedule(rollout), scenario.seed, rollout, contention
    )
    return scheduler.transmit_times(command_sends(scenario, first))


@dataclass(frozen=True)
class LinkOutcomes:
    """The link's answer to every command of one rollout, sent at the nominal instants
    (see the module docstring): the rollout loop reads them instead of running the
    scheduler again (same floats, same results bit for bit).

    Attributes:
        rollout: the rollout index the outcomes belong to.
        send_times: (steps,) the send instants ``k * dt + compute_time`` [s].
        delays: (steps,) link delay of each command [s] (NaN: lost).
        delivered: (steps,) the command reached the plant.
    """

    rollout: int
    send_times: FloatArray
    delays: FloatArray
    delivered: NDArray[np.bool_]


def rollout_link_outcomes(
    scenario: Scenario, rollout: int, contention: ContentionModel
) -> LinkOutcomes:
    """Run rollout ``rollout``'s link stream at the nominal send times (see :class:`LinkOutcomes`).

    Builds, in ``contention``, every delay table the rollout's link looks up.

    Raises:
        ConfigError: the link is disabled or the compute time is ``measured``
            (the send times then depend on the solver).
    """
    if not scenario.link_schedule.enabled:
        raise ConfigError("link.enabled", "an ideal link has no outcomes to precompute")
    if isinstance(scenario.batch.compute_time, str):
        raise ConfigError(
            "batch.compute_time", "must be a fixed time [s] to precompute the link's outcomes"
        )
    delays, delivered = command_flow(scenario, rollout, contention)
    return LinkOutcomes(
        rollout,
        np.array(command_sends(scenario)),
        np.array(delays),
        np.array(delivered, dtype=bool),
    )


def precomputable_link(scenario: Scenario) -> bool:
    """Whether the rollouts' link outcomes can be run before the rollouts.

    An enabled link, a fixed compute time, no odometry over the link (then the
    ticks before the first odometry arrives send nothing), and no link that
    follows the controller's TWT advice (it depends on the run).
    """
    return (
        scenario.link_schedule.enabled
        and not isinstance(scenario.batch.compute_time, str)
        and not scenario.graph_config.link_odom
        and not scenario.monitor.apply_advice
    )


def warm_link_tables(scenario: Scenario, contention: ContentionModel) -> int:
    """Build, before the rollouts, every delay table their links will look up.

    Runs each rollout's link stream (``child_rng(seed, "rollout", r, "link")``)
    through a :class:`LinkScheduler` at the nominal send times ``t_k +
    compute_time``. With a fixed compute time the link's draws do not depend
    on the controller, so these are exactly the tables the rollouts use (none
    is built inside a rollout loop); with ``measured`` the send times differ a
    little and a rare table may still be built in the loop. Tables do not
    depend on the order they are built in, so results are unchanged.

    Returns:
        The number of tables the model holds afterwards.
    """
    if not scenario.link_schedule.enabled:
        return 0
    sends = nominal_command_sends(scenario)
    for rollout in range(scenario.rollouts):
        scheduler = ScheduledLink(
            scenario.rollout_link_schedule(rollout), scenario.seed, rollout, contention
        )
        scheduler.transmit_times(sends.tolist())
    return contention.table_count
