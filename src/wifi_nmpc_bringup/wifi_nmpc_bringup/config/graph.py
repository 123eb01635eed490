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
      command: twist          # twist | twist_stamped | plan (wifi_nmpc_common.wire
                              #   COMMAND_KINDS); a packetized controller sends plans,
                              #   so it needs (and is resolved to) plan
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from wifi_nmpc_common.validation import (
    reject_unknown_keys,
    require_bool,
    require_choice,
    require_mapping,
    require_range,
)
from wifi_nmpc_common.wire import COMMAND_KINDS

TIME_MODES = ("sim", "real")


@dataclass(frozen=True)
class GraphConfig:
    """How the graph runs a scenario (see the module docstring for the keys)."""

    time_mode: str = "sim"
    odom_rate: float = 50.0
    link_odom: bool = False
    lockstep_timeout: float = 2.0
    send_offset: float | None = None
    startup_timeout: float = 120.0
    flush_period: float = 0.5
    command: str = "twist"

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], field: str = "graph") -> GraphConfig:
        """Validate ``data``; unknown keys are rejected, ranges named in the error."""
        require_mapping(field, data)
        reject_unknown_keys(field, data, [f.name for f in dataclasses.fields(cls)])
        d = cls()
        offset_raw = data.get("send_offset", d.send_offset)
        offset = (
            None
            if offset_raw is None
            else require_range(f"{field}.send_offset", offset_raw, 0.0, 1.0)
        )
        return cls(
            command=require_choice(
                f"{field}.command", data.get("command", d.command), COMMAND_KINDS
            ),
            time_mode=require_choice(
                f"{field}.time_mode", data.get("time_mode", d.time_mode), TIME_MODES
            ),
            odom_rate=require_range(
                f"{field}.odom_rate", data.get("odom_rate", d.odom_rate), 0.1, 1000.0
            ),
            link_odom=require_bool(f"{field}.link_odom", data.get("link_odom", d.link_odom)),
            lockstep_timeout=require_range(
                f"{field}.lockstep_timeout",
                data.get("lockstep_timeout", d.lockstep_timeout),
                0.01,
                60.0,
            ),
            send_offset=offset,
            startup_timeout=require_range(
                f"{field}.startup_timeout",
                data.get("startup_timeout", d.startup_timeout),
                1.0,
                3600.0,
            ),
            flush_period=require_range(
                f"{field}.flush_period", data.get("flush_period", d.flush_period), 0.01, 60.0
            ),
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping that :meth:`from_dict` reads back."""
        return dataclasses.asdict(self)

    def replace(self, **changes: Any) -> GraphConfig:
        """A copy with ``changes``, validated again."""
        return GraphConfig.from_dict({**self.to_dict(), **changes})
