"""What the controller's tick logic asks its node to do, and the status levels (pure).

:class:`~wifi_mpc_controller.control_loop.ControlLoop` answers each event with these
actions, in order; :func:`tick_level` is also the batch loop's status rule.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from enum import IntEnum

from wifi_mpc_controller.config import ControllerConfig
from wifi_mpc_controller.controller import Fallback
from wifi_nmpc_common.wire import IN_OBSTACLE, ControllerStatus


class Level(IntEnum):
    """Level of the status (``diagnostic_msgs/DiagnosticStatus``: OK, WARN, ERROR)."""

    OK = 0
    WARN = 1
    ERROR = 2


@dataclass(frozen=True)
class SendCommand:
    """Publish the command ``v`` [m/s], ``omega`` [rad/s] of the tick ``tick_ns`` [ns]; a
    packetized controller's whole plan (``plan``: (v, omega) per slot, slot j starting
    ``(lead + j) h`` after the tick)."""

    v: float
    omega: float
    tick_ns: int = 0
    plan: tuple[tuple[float, float], ...] = ()
    lead: int = 0


@dataclass(frozen=True)
class PublishStatus:
    """Publish the tick's status (header stamp = ``status.tick_ns``)."""

    status: ControllerStatus
    level: Level
    message: str


@dataclass(frozen=True)
class Log:
    """Log ``text`` (``warning``: at warning level)."""

    text: str
    warning: bool = False


Action = SendCommand | PublishStatus | Log


def status_level(fallback: str) -> Level:
    """ERROR on a brake, WARN on any other fallback, else OK."""
    if fallback == Fallback.BRAKE:
        return Level.ERROR
    return Level.WARN if fallback else Level.OK


def ready_logs(config: ControllerConfig, margins: Mapping[str, float]) -> list[Action]:
    """The node's start-up line: what it runs."""
    playback = f", playback {config.playback}" if config.packetized else ""
    return [
        Log(
            f"ready; {config.variant} / {config.backend}, N = {config.horizon}, "
            f"h = {config.dt:g} s{playback}, margins {dict(margins)}"
        )
    ]


def tick_level(fallback: str, status: str, clearance: float) -> tuple[Level, str]:
    """The level and message of a tick: ERROR, ``in_obstacle: ...`` while the robot's disc
    overlaps an obstacle's (``clearance`` < 0 [m]); else :func:`status_level`, ``status``.

    ROS diagnostics: ERROR is a fault of the component's function (here: the robot is
    in collision with the world), WARN a degraded one (a fallback plan).
    """
    if clearance < 0.0:
        return (
            Level.ERROR,
            f"{IN_OBSTACLE}: robot disc {-clearance:.3f} m into an obstacle; {status}",
        )
    return status_level(fallback), status
