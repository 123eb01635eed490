"""Where the wall time of a lockstep run goes: the time each kind of wait lasts (pure).

The plant's lockstep (:mod:`unicycle_sim.lockstep`) moves the clock, then waits for
the other nodes: the controller's status of a tick (``status``: ``/clock`` of the
tick -> the controller's timer -> solve -> status at the plant), the link's record of
a command (``record``: ``/clock`` of the send time -> the controller sends ->
the link stamps it -> its record at the plant), the Twist of a delivery
(``delivery``: ``/clock`` of the delivery -> the link releases -> the Twist at the
plant), and with a feedback flow over the link (odometry, perception) ``flow_record`` /
``flow_delivery``. :class:`WaitProfile` adds up the wall time from the step that set a
wait to the step that ended it (the plant's own publishing included), per kind;
``step`` is the wall time the plant spent in steps that waited for nothing (the
plant's own work between events: stepping the plant, publishing odometry).
"""

from __future__ import annotations


class WaitProfile:
    """Wall time per kind of lockstep wait [s] (see the module docstring)."""

    def __init__(self) -> None:
        self.totals: dict[str, float] = {}  # kind -> wall time [s]
        self.counts: dict[str, int] = {}  # kind -> waits
        self._kind: str | None = None
        self._since = 0.0

    def begin(self, kind: str | None, wall: float) -> None:
        """A step at wall time ``wall`` [s] left the lockstep waiting for ``kind``
        (None: for nothing; the next step follows at once)."""
        self._kind, self._since = kind or "step", wall

    def end(self, wall: float) -> None:
        """The wait begun last ended at wall time ``wall`` [s] (a step is due)."""
        if self._kind is None:
            return
        self.totals[self._kind] = self.totals.get(self._kind, 0.0) + max(0.0, wall - self._since)
        self.counts[self._kind] = self.counts.get(self._kind, 0) + 1
        self._kind = None

    def line(self, ticks: int) -> str:
        """``waits per tick [ms]: status 1.234 (200), ...``: mean wall time per tick of
        each kind (count of waits in brackets) and their sum, over ``ticks`` ticks."""
        if ticks <= 0 or not self.totals:
            return "waits per tick [ms]: none"
        parts = [
            f"{kind} {1e3 * total / ticks:.3f} ({self.counts[kind]})"
            for kind, total in sorted(self.totals.items(), key=lambda item: -item[1])
        ]
        total = 1e3 * sum(self.totals.values()) / ticks
        return f"waits per tick [ms]: {', '.join(parts)}; sum {total:.3f}"
