"""Simulated time: a tick solves only once the lockstep's manifest of it is held (pure).

The plant's lockstep publishes, per tick k, a :class:`~wifi_nmpc_common.tick_manifest.TickManifest`:
the newest odometry and moving-disc state stamps delivered by ``k h`` and the number of
command echoes published (:mod:`wifi_nmpc_common.tick_manifest`). Those messages reach the
controller on their own DDS readers, in no fixed order with ``/clock`` or the manifest, so
:class:`TickGate` keeps what has been received and tells the tick logic
(:class:`~wifi_mpc_controller.control_loop.ControlLoop`) what tick k still misses: its
manifest, or a message the manifest names. The tick solves when nothing is missing; every
reception re-tries it. The gate is used in simulated time only (``tick_manifest``); in
real time nothing waits for a manifest.
"""

from __future__ import annotations

from wifi_nmpc_common.tick_manifest import TickManifest
from wifi_nmpc_common.wire import ns_to_seconds


class TickGate:
    """What the controller holds against the manifests of its ticks.

    Args:
        echoes: the controller reads the robot's command echoes (its plan reports or its
            latency monitor): a manifest's echo count is waited for.
    """

    def __init__(self, echoes: bool) -> None:
        self._echoes = echoes
        self._manifests: dict[int, TickManifest] = {}  # tick [ns] -> its manifest
        self._solved_ns = -1  # the newest tick solved [ns]: older manifests are dropped
        self.newest_odom_ns: int | None = None
        self.newest_obstacles_ns: int | None = None
        self.echoes_received = 0

    def on_manifest(self, manifest: TickManifest) -> None:
        """The manifest of tick ``manifest.tick_ns`` arrived (a repeat replaces it)."""
        if manifest.tick_ns > self._solved_ns:
            self._manifests[manifest.tick_ns] = manifest

    def on_odometry(self, stamp_ns: int) -> None:
        """An odometry message stamped ``stamp_ns`` [ns] arrived."""
        if self.newest_odom_ns is None or stamp_ns > self.newest_odom_ns:
            self.newest_odom_ns = stamp_ns

    def on_obstacles(self, stamp_ns: int) -> None:
        """A moving-disc state stamped ``stamp_ns`` [ns] arrived."""
        if self.newest_obstacles_ns is None or stamp_ns > self.newest_obstacles_ns:
            self.newest_obstacles_ns = stamp_ns

    def on_echo(self) -> None:
        """A command echo arrived."""
        self.echoes_received += 1

    def missing(self, tick_ns: int) -> str:
        """What the tick at ``tick_ns`` [ns] still lacks ("" = nothing: it may solve)."""
        manifest = self._manifests.get(tick_ns)
        if manifest is None:
            return f"the manifest of tick {ns_to_seconds(tick_ns):.3f} s"
        lacks = [
            f"{name} stamped {ns_to_seconds(wanted):.3f} s (newest held: {_stamp(held)})"
            for name, wanted, held in (
                ("odometry", manifest.odom_ns, self.newest_odom_ns),
                ("the discs' state", manifest.obstacles_ns, self.newest_obstacles_ns),
            )
            if wanted is not None and (held is None or held < wanted)
        ]
        if self._echoes and self.echoes_received < manifest.echoes:
            lacks.append(f"{manifest.echoes} command echoes ({self.echoes_received} received)")
        return ", ".join(lacks)

    def solved(self, tick_ns: int) -> None:
        """The tick at ``tick_ns`` [ns] is decided: its manifest and older ones are dropped."""
        self._solved_ns = max(self._solved_ns, tick_ns)
        for stamp in [t for t in self._manifests if t <= tick_ns]:
            del self._manifests[stamp]


def _stamp(stamp_ns: int | None) -> str:
    return "none" if stamp_ns is None else f"{ns_to_seconds(stamp_ns):.3f} s"
