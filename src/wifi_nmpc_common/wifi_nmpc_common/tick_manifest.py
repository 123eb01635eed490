"""The lockstep's tick manifests: what the controller must hold to solve a tick (wire, pure).

In simulated time the plant's lockstep stops the clock at tick k (``k h``) until the
controller's status of that tick is in. The controller solves on the feedback it holds
then: the odometry, the moving discs' state, the robot's command echoes. Each reaches it
on its own DDS reader, in no guaranteed order with ``/clock`` or with the plant's own
reader of the same messages, so "the plant saw it delivered" does not mean "the
controller has it". So the lockstep says what the tick must see. Once every feedback
message published so far is accounted for (recorded by its link, and every delivery due
by ``k h``, a zero-delay one included, seen by the plant), it publishes on
``lockstep/tick_manifest`` (``std_msgs/msg/Int64MultiArray``, :data:`TICK_MANIFEST_QOS`)
the :class:`TickManifest` of tick k, the four values ``[tick_ns, odom_ns, obstacles_ns,
echoes]``: the tick's instant, the newest odometry stamp and moving-disc state stamp
delivered to the controller by then (:data:`NOTHING`, -1: none), and the number of
command echoes the plant has published. The controller solves tick k once the manifest
is in and it holds each of them (``wifi_mpc_controller.tick_gate``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from wifi_nmpc_common.qos import QosSpec

TICK_MANIFEST_TOPIC = "lockstep/tick_manifest"  # plant (lockstep) -> controller
TICK_MANIFEST_TYPE = "std_msgs/msg/Int64MultiArray"
TICK_MANIFEST_QOS = QosSpec("reliable", 1000)  # every one arrives, in order
NOTHING = -1
"""On the wire: no message of that feed has to be held (none delivered yet, or no such feed)."""
_FIELDS = 4


@dataclass(frozen=True)
class TickManifest:
    """What the controller must hold before it solves the tick at ``tick_ns`` [ns].

    Attributes:
        tick_ns: the tick's instant on the simulated clock [ns].
        odom_ns: the newest odometry stamp delivered by then [ns] (None: none).
        obstacles_ns: the newest moving-disc state stamp delivered by then [ns] (None: none).
        echoes: command echoes (``plant/cmd_received``) published so far.
    """

    tick_ns: int
    odom_ns: int | None
    obstacles_ns: int | None
    echoes: int

    def __post_init__(self) -> None:
        stamps = (self.odom_ns, self.obstacles_ns)
        if self.tick_ns < 0 or self.echoes < 0 or any(s is not None and s < 0 for s in stamps):
            raise ValueError(f"tick manifest fields must be >= 0, got {self}")


def to_data(manifest: TickManifest) -> list[int]:
    """The ``Int64MultiArray.data`` of ``manifest``."""
    stamps = (manifest.odom_ns, manifest.obstacles_ns)
    return [manifest.tick_ns, *(NOTHING if s is None else s for s in stamps), manifest.echoes]


def from_data(data: Sequence[int]) -> TickManifest:
    """Decode ``Int64MultiArray.data``.

    Raises:
        ValueError: not four values, or a field out of range (stamps >= 0 or -1).
    """
    values = [int(v) for v in data]
    if len(values) != _FIELDS:
        raise ValueError(f"tick manifest: {len(values)} values, expected {_FIELDS}")
    tick_ns, odom, obstacles, echoes = values
    if odom < NOTHING or obstacles < NOTHING:
        raise ValueError(f"tick manifest: stamps must be >= 0 or {NOTHING}, got {values}")
    stamp = [None if s == NOTHING else s for s in (odom, obstacles)]
    return TickManifest(tick_ns, stamp[0], stamp[1], echoes)
