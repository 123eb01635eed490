"""Waking at a due instant on the wall clock, on time and without spinning long (pure).

The link's release thread (``delay_line.Releaser``, real time) sleeps until
``margin`` before a packet's due time and spins the rest. A fixed margin is either
too short (a sleep that overshoots it makes the packet late by the overshoot) or
burns CPU: with the 1 ms the thread used to spin, a 1 kHz stream kept it spinning
nearly all the time (87-96 % of a core). :class:`SleepMargin` learns the margin from
the thread's own sleeps instead: the largest overshoot (wake-up instant minus the
instant asked for) of the last ``window`` sleeps that ran to their timeout, plus
``guard``, within ``[low_ns, high_ns]``. It starts at ``start_ns`` (it must start
short: a thread whose next due time is always within the margin never sleeps, so
never learns), goes up at once when wake-ups get late (load) and back down once the
late ones have left the window, so the spin stays as long as it needs to be.

:func:`set_timer_slack` asks Linux to wake the calling thread's timed sleeps without
the default 50 us of timer slack (``prctl(PR_SET_TIMERSLACK)``); :func:`lateness_report`
gives the hand-overs' lateness in one line.

The release thread can also hold a PM QoS request for the CPUs' wake-up latency
(:mod:`wifi_nmpc_common.cpu_latency`, the node's ``cpu_latency``)
(``/dev/cpu_dma_latency``, as ``cyclictest`` does): with 0 the idle CPUs poll instead
of halting. On this machine (a VM whose idle driver is ``haltpoll`` with
``guest_halt_poll_ns=0``) an idle vCPU halts at once, and every wake-up of a thread
on it (Fast DDS's listener, the link's input thread, a receiver) waits for the host
to run the vCPU again: at 10 Hz every hop pays that (docs/performance.md).
"""

from __future__ import annotations

import ctypes
import ctypes.util
from collections import deque
from collections.abc import Sequence

PR_SET_TIMERSLACK = 29  # linux/prctl.h


class SleepMargin:
    """How long before a due instant a sleep must end [ns] (see the module docstring).

    Args:
        low_ns: the smallest margin [ns].
        high_ns: the largest margin [ns].
        guard_ns: added to the largest recent overshoot [ns].
        window: how many recent timed-out sleeps the margin looks at.
        start_ns: the first margin [ns] (within the bounds).
    """

    def __init__(
        self,
        low_ns: int = 50_000,
        high_ns: int = 1_000_000,
        guard_ns: int = 30_000,
        window: int = 64,
        start_ns: int = 200_000,
    ) -> None:
        self.low_ns, self.high_ns, self.guard_ns = low_ns, high_ns, guard_ns
        self._recent: deque[int] = deque(maxlen=window)
        self.ns = min(high_ns, max(low_ns, start_ns))
        self.sleeps = 0  # timed-out sleeps observed

    def observe(self, overshoot_ns: int) -> None:
        """One sleep that ran to its timeout woke ``overshoot_ns`` [ns] after the instant asked."""
        self.sleeps += 1
        self._recent.append(max(0, overshoot_ns))
        self.ns = min(self.high_ns, max(self.low_ns, max(self._recent) + self.guard_ns))

    def report(self) -> str:
        """The margin now and the sleeps it learnt from, in one line."""
        return f"release spin margin {self.ns / 1e3:.0f} us (learnt from {self.sleeps} sleeps)"


def set_timer_slack(slack_ns: int = 1) -> bool:
    """Set the calling thread's timer slack [ns] (Linux); False where it cannot be set."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        return int(libc.prctl(PR_SET_TIMERSLACK, ctypes.c_ulong(slack_ns), 0, 0, 0)) == 0
    except (OSError, AttributeError):
        return False


def lateness_report(lateness_ns: Sequence[int]) -> str:
    """The delivery lateness (hand-over - due) [ns] in one line: P50, P99, max, trend [ms].

    The trend is the last fifth's median lateness minus the first fifth's: a
    growing lag shows as a positive trend.
    """
    series = list(lateness_ns)
    late = sorted(abs(v) for v in series)
    p50 = late[len(late) // 2] / 1e6
    p99 = late[min(len(late) - 1, int(0.99 * len(late)))] / 1e6
    fifth = max(1, len(series) // 5)
    trend = (sorted(series[-fifth:])[fifth // 2] - sorted(series[:fifth])[fifth // 2]) / 1e6
    return (
        f"delivery lateness (hand-over to DDS - due) over {len(late)} packets: "
        f"P50 {p50:.3f} ms, P99 {p99:.3f} ms, max {late[-1] / 1e6:.3f} ms, trend {trend:+.3f} ms"
    )


__all__ = ["SleepMargin", "lateness_report", "set_timer_slack"]
