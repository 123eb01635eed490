"""Refusing a simulated clock that jumps (pure).

In simulated time the plant publishes ``/clock`` in small forward steps. A
message far in the future (a peer on the domain, a replayed bag) or a step
backwards would silently corrupt the run: the link would hold packets for a
time that never comes, the lockstep would time out. :class:`ClockGuard` turns
either into a :class:`~wifi_nmpc_common.errors.ClockJumpError`, which ends the
node (exit 1) and so fails the run.
"""

from __future__ import annotations

from wifi_nmpc_common.errors import ClockJumpError
from wifi_nmpc_common.wire import ns_to_seconds


class ClockGuard:
    """Checks successive clock readings [ns]: never backwards, never more than ``max_step_ns``.

    Args:
        max_step_ns: largest forward step between two readings [ns].
    """

    def __init__(self, max_step_ns: int) -> None:
        self.max_step_ns = max_step_ns
        self.last_ns: int | None = None

    def observe(self, now_ns: int) -> int:
        """Take reading ``now_ns`` [ns] and return it.

        Raises:
            ClockJumpError: it is before the last reading, or more than
                ``max_step_ns`` after it.
        """
        last = self.last_ns
        if last is not None:
            if now_ns < last:
                raise ClockJumpError(
                    f"/clock jumped backwards from {ns_to_seconds(last):.6f} s to "
                    f"{ns_to_seconds(now_ns):.6f} s"
                )
            if now_ns - last > self.max_step_ns:
                raise ClockJumpError(
                    f"/clock jumped forwards from {ns_to_seconds(last):.6f} s to "
                    f"{ns_to_seconds(now_ns):.6f} s (more than "
                    f"{ns_to_seconds(self.max_step_ns):g} s in one step)"
                )
        self.last_ns = now_ns
        return now_ns
