"""The lockstep's configuration and what it waits for (pure; :mod:`unicycle_sim.lockstep`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from wifi_nmpc_common.errors import ConfigError

WaitKind = Literal["status", "record", "delivery", "flow_record", "flow_delivery"]


@dataclass(frozen=True)
class LockstepConfig:
    """Timing of the lockstep.

    Attributes:
        dt_ns: control period h [ns] (ticks at k h).
        odom_period_ns: odometry period [ns].
        end_ns: end of the run [ns] on the simulated clock; None: never.
        timeout: wall time one wait may last before the lockstep goes on [s].
        odom_through_link: the odometry reaches the controller over link 1.
        moving_obstacles: publish the moving discs' state at each tick.
        obstacles_link: the link index their state crosses (None: none).
        handshake_period: wall time between the handshake's repeats [s].
        handshake_timeout: wall time the start may wait for the controller [s].
        progress_every: a :class:`LogProgress` every this many ticks.
        clock_at_odometry: also publish ``/clock`` at odometry instants between events.
    """

    dt_ns: int
    odom_period_ns: int
    end_ns: int | None = None
    timeout: float = 2.0
    odom_through_link: bool = False
    moving_obstacles: bool = False
    obstacles_link: int | None = None
    handshake_period: float = 0.2
    handshake_timeout: float = 30.0
    progress_every: int = 20
    clock_at_odometry: bool = False

    def __post_init__(self) -> None:
        if self.dt_ns <= 0:
            raise ConfigError("lockstep.dt_ns", f"must be in (0, inf) ns, got {self.dt_ns}")
        if self.odom_period_ns <= 0:
            raise ConfigError(
                "lockstep.odom_period_ns", f"must be in (0, inf) ns, got {self.odom_period_ns}"
            )
        if self.end_ns is not None and self.end_ns <= 0:
            raise ConfigError("lockstep.end_ns", f"must be in (0, inf) ns, got {self.end_ns}")
        for name in ("timeout", "handshake_period", "handshake_timeout"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"lockstep.{name}", f"must be in (0, inf) s, got {value:g}")
        if self.progress_every < 1:
            raise ConfigError(
                "lockstep.progress_every", f"must be in [1, inf), got {self.progress_every}"
            )


@dataclass(frozen=True)
class Wait:
    """What the lockstep waits for before the clock moves on.

    ``status``: the controller's status of tick ``value``; ``record``: the
    command link's records of ``value`` commands; ``delivery``: ``value``
    Twists at the plant; ``flow_record`` / ``flow_delivery``: every feedback message
    published so far recorded by its link and every one due so far delivered
    (``value``: messages published / deliveries due, for the log).
    """

    kind: WaitKind
    value: int

    def __str__(self) -> str:
        return f"({self.kind!r}, {self.value})"
