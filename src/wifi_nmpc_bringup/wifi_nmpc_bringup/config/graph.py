"""Section ``graph`` of a scenario: how the ROS 2 graph runs it (pure).

::

    graph:
      time_mode: sim          # sim: plant owns /clock, lockstep, faster than real time
                              # real: every node on the wall clock
      odom_rate: 50.0         # [Hz] odometry rate of the plant
      link_odom: false        # also carry /odom over an emulated link (second link "odom")
      lockstep_timeout: 2.0   # [s] wall time the clock owner waits for an event
      send_offset: null       # [s] sim mode: command leaves this long after its tick
                              #   (null: batch.compute_time when it is a number, else 0)
      startup_timeout: 120.0  # [s] wall time for the nodes to come up
      flush_period: 0.5       # [s] recorder flush period
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from wifi_nmpc_common.schema import Section, setting

TIME_MODES = ("sim", "real")


@dataclass(frozen=True)
class GraphConfig(Section):
    """How the graph runs a scenario (see the module docstring for the keys)."""

    FIELD = "graph"

    time_mode: str = setting(
        "sim",
        "sim: the plant owns /clock, lockstep, faster than real time; real: the wall clock",
        choices=TIME_MODES,
    )
    odom_rate: float = setting(50.0, "odometry rate of the plant", "Hz", low=0.1, high=1000.0)
    link_odom: bool = setting(False, "also carry /odom over an emulated link (link odom)")
    lockstep_timeout: float = setting(
        2.0, "wall time the clock owner waits for an event", "s", low=0.01, high=60.0
    )
    send_offset: float | None = setting(
        None,
        "sim mode: a command leaves this long after its tick (null: batch.compute_time when "
        "it is a number, else 0)",
        "s",
        low=0.0,
        high=1.0,
    )
    startup_timeout: float = setting(
        120.0, "wall time for the nodes to come up", "s", low=1.0, high=3600.0
    )
    flush_period: float = setting(0.5, "recorder flush period", "s", low=0.01, high=60.0)

    def replace(self, **changes: Any) -> GraphConfig:
        """A copy with ``changes``, validated again."""
        return GraphConfig.from_dict({**self.to_dict(), **changes})
