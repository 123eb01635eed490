"""What the plant's cores ask the plant node to do, in the order given (pure).

The :class:`~unicycle_sim.lockstep.Lockstep` of simulated time and the
:class:`~unicycle_sim.plant_driver.PlantDriver` answer their events with these;
times are integers on the node's clock [ns].
"""

from __future__ import annotations

from dataclasses import dataclass

from wifi_nmpc_common.send_instants import SendInstant
from wifi_nmpc_common.tick_manifest import TickManifest


@dataclass(frozen=True)
class Start:
    """The run starts: plant time 0 is simulated time ``time_ns`` [ns] (t0)."""

    time_ns: int


@dataclass(frozen=True)
class AdvanceTo:
    """Integrate the plant up to ``time_ns`` [ns]; the node's clock reads it from now on."""

    time_ns: int


@dataclass(frozen=True)
class PublishOdometry:
    """Publish the odometry (and ground truth) stamped ``time_ns`` [ns]."""

    time_ns: int


@dataclass(frozen=True)
class PublishObstacles:
    """Publish the moving discs' state true at ``time_ns`` [ns] (stamped with it)."""

    time_ns: int


@dataclass(frozen=True)
class PublishClock:
    """Publish ``/clock`` = ``time_ns`` [ns]."""

    time_ns: int


@dataclass(frozen=True)
class AnnounceSend(SendInstant):
    """Tell the link emulator that packet ``count`` (0, 1, ...) of link ``link_index`` is
    sent at ``time_ns`` [ns] (:mod:`wifi_nmpc_common.send_instants`: it stamps its arrival
    with that instant)."""


@dataclass(frozen=True)
class PublishManifest:
    """Publish the manifest of a tick: what the controller must hold before it solves it
    (:mod:`wifi_nmpc_common.tick_manifest`)."""

    manifest: TickManifest


@dataclass(frozen=True)
class LogProgress:
    """Log the run's progress."""


@dataclass(frozen=True)
class Warn:
    """Log ``message`` as a warning."""

    message: str


@dataclass(frozen=True)
class Finish:
    """The run is over: stop the node."""


@dataclass(frozen=True)
class ReportCommand:
    """Report the command ``v`` [m/s], ``omega`` [rad/s] that reached the plant at
    ``time_ns`` [ns] (the robot's echo: ``wifi_nmpc_common.wire.CMD_RECEIVED_TOPIC``)."""

    time_ns: int
    v: float
    omega: float


Action = (
    Start
    | AdvanceTo
    | PublishOdometry
    | PublishObstacles
    | PublishClock
    | AnnounceSend
    | PublishManifest
    | LogProgress
    | Warn
    | Finish
    | ReportCommand
)
