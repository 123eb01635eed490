"""The robot's reports of the plans it received, as the controller comes to know them (pure).

``controller.playback: acknowledged`` (:meth:`~wifi_mpc_controller.wireless.Playback.acknowledge`)
needs, at each solve, the receptions ``(seq, arrival [s])`` the controller knows and the
instant ``known_until`` [s] up to which they are complete. The rule, the same in the batch
loop and in the graph (:class:`PlanReports` is the one home of it):

- the robot reports every plan it received (a stale one it discarded too), stamped with
  the arrival;
- the reports travel with the odometry: at a solve on the odometry stamped ``s`` the
  controller knows every reception that arrived by ``s`` and none after it. A reception
  newer than ``s`` is held back until the controller has an odometry at or after it;
- each reception is passed on once, in order of arrival (then seq). A report that comes
  in late (after an odometry newer than its arrival was used) is passed with the next
  solve: it corrects the playback from then on;
- a plan never reported (lost on the link, or its report lost) is left to the playback:
  unreported once its predicted effect lies ``service_spread`` before ``known_until``, it
  counts as lost.

Where a report comes from: in the batch loop the plant's ``UnicyclePlant.received``
(seq and arrival, :meth:`PlanReports.received`); in the graph the plant's echo on
``plant/cmd_received`` (geometry_msgs/TwistStamped stamped with the arrival, carrying
the plan's first slot, the controller's ``u`` bit for bit): :meth:`PlanReports.echoed`
finds the plan by that slot among the plans sent (:meth:`PlanReports.sent`). The link
delivers in send order (one MAC queue), so an echo belongs to the oldest unreported
plan newer than the last one reported with those values; only if there is none (an
echo out of order) to the newest older one. Two plans in flight with the same first
slot, the older lost: the echo is credited to the older (the robot's report does not
tell them apart).
"""

from __future__ import annotations

import bisect
from collections import deque
from collections.abc import Callable, Sequence

from wifi_mpc_controller.config import ControllerConfig

SENT_KEPT = 64
"""Plans kept for matching echoes [-]: far more than are in flight at once (< 3 h of delay,
and the odometry's age over the link, about 1 s at most)."""

Acknowledge = Callable[[Sequence[tuple[int, float]], float], None]
"""``Controller.acknowledge(receptions, known_until)``."""


class PlanReports:
    """The reports of one run (see the module docstring).

    Args:
        acknowledge: where the known receptions go at each solve
            (:meth:`~wifi_mpc_controller.controller.Controller.acknowledge`).
    """

    def __init__(self, acknowledge: Acknowledge) -> None:
        self._acknowledge = acknowledge
        self._sent: deque[tuple[int, tuple[float, float]]] = deque(maxlen=SENT_KEPT)
        self._reported: set[int] = set()
        self._newest = -1  # the newest seq reported
        self._pending: list[tuple[float, int]] = []  # (arrival, seq), sorted
        self.unmatched = 0
        """Echoes that matched no plan sent (a forged or foreign message)."""

    def sent(self, seq: int, first_slot: tuple[float, float]) -> None:
        """Plan ``seq`` left with ``first_slot`` = (v [m/s], omega [rad/s]) (graph)."""
        self._sent.append((int(seq), (float(first_slot[0]), float(first_slot[1]))))

    def received(self, seq: int, arrival: float) -> None:
        """The robot reports plan ``seq`` arrived at ``arrival`` [s] (once per plan)."""
        seq = int(seq)
        if seq in self._reported:
            return
        self._reported.add(seq)
        self._newest = max(self._newest, seq)
        bisect.insort(self._pending, (float(arrival), seq))
        if len(self._reported) > 4 * SENT_KEPT:  # forget the reports of plans long gone
            oldest = self._sent[0][0] if self._sent else self._newest
            self._reported = {s for s in self._reported if s >= oldest}

    def echoed(self, v: float, omega: float, arrival: float) -> bool:
        """The robot echoes a plan whose first slot is ``(v, omega)``, received at
        ``arrival`` [s]; False if no plan sent matches (then nothing is reported)."""
        slot = (float(v), float(omega))
        candidates = [s for s, first in self._sent if first == slot and s not in self._reported]
        newer = [s for s in candidates if s > self._newest]
        if newer or candidates:
            self.received(min(newer) if newer else max(candidates), arrival)
            return True
        self.unmatched += 1
        return False

    def known_until(self, measured_at: float) -> None:
        """A solve on the odometry stamped ``measured_at`` [s]: acknowledge every reception
        that arrived by then and was not passed on yet, complete up to ``measured_at``."""
        cut = bisect.bisect_right(self._pending, (float(measured_at), float("inf")))
        due, self._pending = self._pending[:cut], self._pending[cut:]
        self._acknowledge([(seq, arrival) for arrival, seq in due], float(measured_at))


def uses_reports(config: ControllerConfig) -> bool:
    """Whether a controller of ``config`` reads the robot's plan reports: packetized with
    ``playback: acknowledged`` (else it predicts the playback, or sends no plans)."""
    return bool(config.packetized and config.playback == "acknowledged")


def plan_reports(config: ControllerConfig, acknowledge: Acknowledge) -> PlanReports | None:
    """The reports of a controller of ``config`` (None where it uses none, :func:`uses_reports`)."""
    return PlanReports(acknowledge) if uses_reports(config) else None
