"""The actuator-side plan buffer of packetized predictive control (pure core).

Semantics (``../shared/DESIGN.md``, Shared definitions, packetized plan):

- a plan is the controller's whole input sequence over its horizon: ``inputs[j]``
  holds on the slot ``[stamp + j * dt, stamp + (j + 1) * dt)``; it carries a
  sequence number ``seq`` (higher is newer) and the time it was sent;
- the buffer plays the newest plan that has arrived, by its stamps: at time ``t``
  the input is that of the slot containing ``t`` (before ``stamp``: slot 0);
- a plan that arrives after a newer one (higher ``seq``) is stale and discarded;
- a late or lost plan changes nothing: the buffer keeps playing the plan it has
  (through the gap);
- the buffer brakes (``[0, 0]``) when the plan runs out (``t >= stamp + n dt``) or
  when no plan has arrived for ``command_timeout`` seconds (diff_drive_controller's
  ``cmd_vel_timeout``; only plans that are accepted refresh the timer); the next
  accepted plan ends the braking. With ``command_timeout=None`` only the run-out
  brakes (the plant's ``plan_timeout: run_out``: packetized predictive control,
  where the buffer's run-out is the loss-safety rule).

The buffer has no clock of its own: :meth:`PlanBuffer.accept` and
:meth:`PlanBuffer.input_at` take the time [s], and :meth:`PlanBuffer.next_change`
tells an integrator when the input changes next (slot boundary, run-out or
timeout), so the plant can integrate exactly between changes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from wifi_nmpc_common.errors import WifiNmpcError

FloatArray = NDArray[np.float64]

BRAKE_NONE = ""
BRAKE_RUN_OUT = "run_out"
BRAKE_TIMEOUT = "timeout"

_GRID_TOLERANCE = 1e-6
"""Point times on the wire may be off the slot grid by this much [s] (integer ns)."""

_SLOT_TOLERANCE = 1e-9
"""A time within this of a slot boundary belongs to the later slot [s] (float rounding)."""


class PlanError(WifiNmpcError, ValueError):
    """A plan is malformed (empty, non-finite, bad slot length)."""


@dataclass(frozen=True)
class StampedPlan:
    """One packetized plan.

    Attributes:
        seq: sequence number (the control step that computed it); higher is newer.
        stamp: start of slot 0 [s] (the tick the plan was computed for).
        dt: slot length [s], > 0.
        inputs: ((v [m/s], omega [rad/s]), ...) per slot, at least one.
        send_time: when the controller sent it [s] (records only).
    """

    seq: int
    stamp: float
    dt: float
    inputs: tuple[tuple[float, float], ...]
    send_time: float = math.nan

    @classmethod
    def of(
        cls,
        seq: int,
        stamp: float,
        dt: float,
        inputs: Sequence[Sequence[float]] | FloatArray,
        send_time: float = math.nan,
    ) -> StampedPlan:
        """Build and check a plan from an (n, 2) array-like of inputs.

        Raises:
            PlanError: no slot, a non-finite value, or ``dt`` not in (0, inf).
        """
        rows = np.asarray(inputs, dtype=float)
        if rows.ndim != 2 or rows.shape[1] != 2 or rows.shape[0] < 1:
            raise PlanError(f"plan {seq}: inputs must have shape (n >= 1, 2), got {rows.shape}")
        values: list[list[float]] = rows.tolist()  # Python floats
        finite = math.isfinite
        if not all(finite(v) and finite(w) for v, w in values) or not finite(stamp):
            raise PlanError(f"plan {seq}: stamp and inputs must be finite")
        if not (finite(dt) and dt > 0.0):
            raise PlanError(f"plan {seq}: dt must be in (0, inf) [s], got {dt!r}")
        table = tuple((v, w) for v, w in values)
        return cls(int(seq), float(stamp), float(dt), table, float(send_time))

    @classmethod
    def from_points(
        cls,
        seq: int,
        origin: float,
        offsets: Sequence[float],
        inputs: Sequence[Sequence[float]],
        send_time: float = math.nan,
    ) -> StampedPlan:
        """Build a plan from point times after ``origin`` [s], as a trajectory message
        carries them: offsets o_0, o_0 + dt, o_0 + 2 dt, ... (o_0 >= 0); slot 0 starts
        at ``origin + o_0``.

        Raises:
            PlanError: fewer than two points, offsets off a uniform grid (by more than
                1 us) or negative, or a bad value.
        """
        if len(offsets) < 2 or len(offsets) != len(inputs):
            raise PlanError(f"plan {seq}: needs one time per input, at least two")
        dt = offsets[1] - offsets[0]
        uniform = all(
            abs(offset - offsets[0] - j * dt) <= _GRID_TOLERANCE for j, offset in enumerate(offsets)
        )
        if offsets[0] < -_GRID_TOLERANCE or not uniform:
            raise PlanError(f"plan {seq}: point times must be o, o + dt, o + 2 dt, ... (o >= 0)")
        return cls.of(seq, origin + max(offsets[0], 0.0), dt, inputs, send_time)

    @property
    def slots(self) -> int:
        """Number of slots n."""
        return len(self.inputs)

    @property
    def end(self) -> float:
        """End of the last slot, ``stamp + n dt`` [s]: the plan runs out here."""
        return self.stamp + self.slots * self.dt

    def slot_at(self, time: float) -> int:
        """Index of the slot containing ``time`` (0 before the stamp; n at or after the end)."""
        if time < self.stamp:
            return 0
        index = math.floor((time - self.stamp) / self.dt)
        # rounding: a time a hair before a boundary belongs to the next slot
        if self.stamp + (index + 1) * self.dt - time <= _SLOT_TOLERANCE:
            index += 1
        return min(index, self.slots)


class PlanBuffer:
    """Plays the newest accepted plan by its stamps; brakes on run-out or timeout.

    Args:
        command_timeout: brake when no plan was accepted for this long [s]; None: never.
    """

    def __init__(self, command_timeout: float | None = 0.5) -> None:
        if command_timeout is not None and not command_timeout > 0.0:
            raise PlanError(
                f"command_timeout must be in (0, inf) [s] or None, got {command_timeout}"
            )
        self.command_timeout = command_timeout
        self.plan: StampedPlan | None = None
        self.accepted_at = math.nan
        self.discarded: list[int] = []
        self.timeouts: list[float] = []
        self.run_outs: list[float] = []

    @property
    def seq(self) -> int:
        """``seq`` of the plan being played (-1 before the first)."""
        return -1 if self.plan is None else self.plan.seq

    def accept(self, plan: StampedPlan, time: float) -> bool:
        """Offer ``plan``, arriving at ``time`` [s]; False (and recorded) if it is stale."""
        if plan.seq <= self.seq:
            self.discarded.append(plan.seq)
            return False
        self.plan = plan
        self.accepted_at = float(time)
        return True

    def timeout_time(self) -> float:
        """When the timeout brakes, from the last accepted plan [s] (inf: never)."""
        if self.plan is None or self.command_timeout is None:
            return math.inf
        return self.accepted_at + self.command_timeout

    def brake_reason(self, time: float) -> str:
        """Why the buffer brakes at ``time``: "" (it plays), "run_out" or "timeout"."""
        if self.plan is None:
            return BRAKE_RUN_OUT
        if time >= self.timeout_time():
            return BRAKE_TIMEOUT
        if self.plan.slot_at(time) >= self.plan.slots:
            return BRAKE_RUN_OUT
        return BRAKE_NONE

    def input_at(self, time: float) -> tuple[float, float]:
        """The input [v m/s, omega rad/s] played at ``time`` ([0, 0] while braking)."""
        if self.brake_reason(time) or self.plan is None:
            return (0.0, 0.0)
        return self.plan.inputs[self.plan.slot_at(time)]

    def played(self, time: float) -> tuple[float, float, str]:
        """``(*input_at(time), brake_reason(time))`` at once (the plant's per-event call)."""
        plan = self.plan
        if plan is None:
            return 0.0, 0.0, BRAKE_RUN_OUT
        if time >= self.timeout_time():
            return 0.0, 0.0, BRAKE_TIMEOUT
        slot = plan.slot_at(time)
        if slot >= plan.slots:
            return 0.0, 0.0, BRAKE_RUN_OUT
        v, omega = plan.inputs[slot]
        return v, omega, BRAKE_NONE

    def next_change(self, time: float) -> float:
        """The first instant after ``time`` at which :meth:`input_at` may change [s].

        A slot boundary, the run-out or the timeout (inf when braking for good).
        """
        if self.plan is None:
            return math.inf
        timeout = self.timeout_time()
        if time >= timeout:
            return math.inf
        slot = self.plan.slot_at(time)
        if slot >= self.plan.slots:
            return math.inf
        boundary = (
            self.plan.stamp + (slot + 1) * self.plan.dt
            if time >= self.plan.stamp
            else (self.plan.stamp + self.plan.dt)
        )
        return min(boundary, timeout)

    def note_brake(self, time: float) -> None:
        """Record that braking began at ``time`` (for the plant's counters)."""
        reason = self.brake_reason(time)
        if reason == BRAKE_TIMEOUT:
            self.timeouts.append(float(time))
        elif reason == BRAKE_RUN_OUT and self.plan is not None:
            self.run_outs.append(float(time))
