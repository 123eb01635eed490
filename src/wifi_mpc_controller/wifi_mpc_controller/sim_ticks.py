"""The controller's ticks in simulated time, taken from ``/clock`` (pure).

In simulated time the controller ticks at h on the simulated clock. rclpy's timer on
that clock fires once the clock has passed its due time; under rclpy 7.1.5's
EventsExecutor such a timer missed ticks when the machine was loaded (the plant's
lockstep then waited 2 s for a status that never came). :class:`SimTicks` makes the
same decision from the ``/clock`` messages themselves: a tick is due at the first clock
at or past the next multiple of h (once, however far the clock jumped: as the timer),
and it keeps the newest clock seen, which may be ahead of the node's clock (its time
source reads ``/clock`` on another subscription, in no fixed order with ours).
"""

from __future__ import annotations


class SimTicks:
    """Ticks at every multiple of ``dt_ns`` [ns] after 0, decided from ``/clock``."""

    def __init__(self, dt_ns: int) -> None:
        if dt_ns <= 0:
            raise ValueError(f"dt_ns must be > 0, got {dt_ns}")
        self.dt_ns = dt_ns
        self.now_ns = 0  # the newest /clock seen [ns]
        self._next_ns = dt_ns  # as a timer made at clock 0: first due at h

    def on_clock(self, stamp_ns: int) -> bool:
        """``/clock`` read ``stamp_ns`` [ns]: whether a tick is due now."""
        self.now_ns = max(self.now_ns, stamp_ns)
        if self.now_ns < self._next_ns:
            return False
        self._next_ns = (self.now_ns // self.dt_ns + 1) * self.dt_ns
        return True

    def now(self, node_ns: int) -> int:
        """The clock [ns]: the node's ``node_ns`` or the newest ``/clock``, the later."""
        return max(node_ns, self.now_ns)
