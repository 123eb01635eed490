"""The unicycle plant with delayed, reordered and lost commands (pure core).

Semantics (``../shared/DESIGN.md``, delayed input, paper eq. 2):

- command ``seq`` is computed and sent at ``send_time`` and takes effect at its
  ``arrival_time``; it holds until a newer command takes effect;
- a command that arrives after a newer one (higher ``seq``) has taken effect is
  stale and is discarded; a lost command is simply never submitted;
- command timeout, as ros2_controllers' diff_drive_controller
  (``cmd_vel_timeout``, default 0.5 s): when no command has taken effect for
  ``command_timeout`` seconds the plant brakes to ``[0, 0]``; the next command
  that takes effect ends the braking. Only commands that take effect refresh
  the timer (a discarded stale one does not). Before the first command the
  input is ``[0, 0]``.
- packetized plans (:mod:`unicycle_sim.plan_buffer`) are played by the plan
  buffer; ``plan_timeout`` says how long: ``command_timeout`` (default, as single
  commands: brake ``command_timeout`` after the last accepted plan or at its
  run-out, whichever is first) or ``run_out`` (a plan is a time-stamped trajectory
  valid until its end: brake only when it runs out).

Between events the input is constant and the state advances by the exact arc
(:func:`wifi_nmpc_common.world.dynamics.arc_step`). Optional noise, drawn from the
generator passed in:

- process noise: a Wiener increment added to the state over each integrated
  segment, standard deviation ``process_noise_density * sqrt(duration)``
  per component ([m/sqrt(s)], [m/sqrt(s)], [rad/sqrt(s)]); none for a segment
  shorter than half a nanosecond (:data:`NOISE_MIN_SEGMENT`: two instants that
  differ by float rounding only, e.g. a tick ``k * dt`` and an odometry instant
  ``j / rate``, are one instant, as on the graph's integer-ns clock);
- odometry noise: Gaussian noise on :meth:`UnicyclePlant.measure`
  (standard deviations [m], [m], [rad]).

With all noise zero the plant draws no random numbers at all.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from unicycle_sim.plan_buffer import PlanBuffer, StampedPlan
from wifi_nmpc_common.errors import ConfigError, WifiNmpcError
from wifi_nmpc_common.schema import Section, setting
from wifi_nmpc_common.world.dynamics import arc_step

FloatArray = NDArray[np.float64]
NOISE_MIN_SEGMENT = 0.5e-9  # [s] shorter segments draw no process noise (see the docstring)
NOISE_BLOCK = 384
"""Standard normals drawn per refill of the noise buffer: the plant owns its generator, and
``rng.normal(0, 1, n)`` gives the draws of n calls ``rng.normal(0, 1, 1)`` in order, so
buffering changes no value, only how far the generator has run ahead."""

PLAN_TIMEOUT_COMMAND = "command_timeout"
PLAN_TIMEOUT_RUN_OUT = "run_out"
PLAN_TIMEOUTS = (PLAN_TIMEOUT_COMMAND, PLAN_TIMEOUT_RUN_OUT)
"""The choices of ``plant.plan_timeout``."""


@dataclass(frozen=True)
class PlantConfig(Section):
    """Section ``plant`` of a scenario."""

    FIELD = "plant"

    command_timeout: float | None = setting(
        0.5,
        "brake when no command took effect for this long (diff_drive_controller's "
        "cmd_vel_timeout); null disables it",
        "s",
        low=0.0,
        low_open=True,
    )
    plan_timeout: str = setting(
        PLAN_TIMEOUT_COMMAND,
        "how long a received plan may be played: 'command_timeout' (until the plan runs out "
        "or command_timeout after the last accepted plan, whichever is first) or 'run_out' "
        "(until the plan runs out: a plan is valid over its horizon); single commands "
        "always use command_timeout",
        choices=PLAN_TIMEOUTS,
    )
    initial_state: tuple[float, float, float] | None = setting(
        None, "[px, py, theta] at t = 0; null starts on the reference at t = 0", "m, m, rad"
    )
    initial_offset: tuple[float, float, float] = setting(
        (0.0, 0.0, 0.0), "added to the initial state", "m, m, rad"
    )
    process_noise_density: tuple[float, float, float] = setting(
        (0.0, 0.0, 0.0),
        "[x, y, theta] Wiener intensities",
        "m/sqrt(s), m/sqrt(s), rad/sqrt(s)",
        low=0.0,
    )
    odometry_noise_std: tuple[float, float, float] = setting(
        (0.0, 0.0, 0.0), "[x, y, theta] measurement noise", "m, m, rad", low=0.0
    )

    @property
    def plan_command_timeout(self) -> float | None:
        """The plan buffer's timeout after the last accepted plan [s] (None: run-out only)."""
        return None if self.plan_timeout == PLAN_TIMEOUT_RUN_OUT else self.command_timeout

    def start_state(self, reference_start: Sequence[float] | FloatArray) -> FloatArray:
        """The initial state: ``initial_state`` (or the reference's) plus the offset."""
        base = self.initial_state if self.initial_state is not None else reference_start
        start: FloatArray = np.asarray(base, dtype=float)[:3] + np.asarray(
            self.initial_offset, dtype=float
        )
        return start


class PlantError(WifiNmpcError):
    """The plant was asked something impossible (time going backwards, bad command)."""


@dataclass(frozen=True)
class AppliedCommand:
    """A command that took effect: when, which, and what [s], [-], [m/s], [rad/s]."""

    time: float
    seq: int
    send_time: float
    v: float
    omega: float


@dataclass(frozen=True)
class ReceivedCommand:
    """A command that reached the plant (applied or discarded as stale): the robot side's
    report of it, ``seq`` [-] and ``arrival_time`` [s] on the plant's clock."""

    seq: int
    arrival_time: float


@dataclass(order=True)
class _Pending:
    arrival_time: float
    seq: int
    send_time: float = field(compare=False)
    v: float = field(compare=False)
    omega: float = field(compare=False)


class UnicyclePlant:
    """Exact unicycle integration with delayed-command semantics.

    Args:
        config: timeout and noise settings.
        initial_state: ``[px, py, theta]`` at ``start_time``.
        rng: generator for process and odometry noise (unused when both are 0).
        start_time: the plant's clock at construction [s].
        record_segments: keep every integrated piece of the path in
            :attr:`segments` (``(t0, px, py, theta, v, omega, duration)``, the
            input of :func:`wifi_nmpc_common.world.clearance.continuous_safety`).
    """

    def __init__(
        self,
        config: PlantConfig,
        initial_state: Sequence[float] | FloatArray,
        rng: np.random.Generator | None = None,
        start_time: float = 0.0,
        record_segments: bool = False,
    ) -> None:
        state = np.asarray(initial_state, dtype=float)
        if state.shape != (3,) or not np.all(np.isfinite(state)):
            raise ConfigError("plant.initial_state", f"must be 3 finite numbers, got {state}")
        self.config = config
        self._rng = rng if rng is not None else np.random.default_rng(0)
        self._px, self._py, self._theta = (float(value) for value in state)
        self._time = float(start_time)
        self._v = 0.0
        self._omega = 0.0
        self._applied_seq = -1
        self._last_effect_time: float | None = None
        self._braked = False
        self._pending: list[_Pending] = []
        self._process_sigma = tuple(float(s) for s in config.process_noise_density)
        self._has_process_noise = any(s > 0.0 for s in self._process_sigma)
        self._odometry_sigma = tuple(float(s) for s in config.odometry_noise_std)
        self._has_odometry_noise = any(s > 0.0 for s in self._odometry_sigma)
        self._normals: list[float] = []  # buffered standard normals, taken from the end
        self.applied: list[AppliedCommand] = []
        self.received: list[ReceivedCommand] = []
        """Every command (or plan) that reached the plant, in arrival order (what the robot
        reports)."""
        self.discarded: list[int] = []
        self.timeouts: list[float] = []
        self._record_segments = bool(record_segments)
        self.segments: list[tuple[float, float, float, float, float, float, float]] = []
        self._last_truth: tuple[float, ...] | None = None  # take_truth's last entry
        self._buffer: PlanBuffer | None = None
        self._pending_plans: list[tuple[float, int, StampedPlan]] = []

    def take_truth(self) -> list[tuple[float, FloatArray, FloatArray]]:
        """The ground truth since the last call (a plant built with ``record_segments``):
        ``(time [s], state [m, m, rad], input [m/s, rad/s])`` at the start of every piece of
        the path integrated since (the pieces are handed over: removed from :attr:`segments`).

        Each piece holds one input and ends in its process-noise jump, so these entries
        and the state now give the exact path; a piece that starts where the last call
        left the plant (same time, state and input: the caller's truth then) is left out.
        """
        out = [
            (t, np.array((px, py, theta)), np.array((v, omega)))
            for t, px, py, theta, v, omega, _ in self.segments
            if (t, px, py, theta, v, omega) != self._last_truth
        ]
        self.segments = []
        self._last_truth = (self._time, self._px, self._py, self._theta, self._v, self._omega)
        return out

    # -- state -----------------------------------------------------------------------
    @property
    def state(self) -> FloatArray:
        """True state ``[px, py, theta]`` at :attr:`time`."""
        return np.array((self._px, self._py, self._theta))

    @property
    def time(self) -> float:
        """The plant's current time [s]."""
        return self._time

    @property
    def applied_input(self) -> FloatArray:
        """Input ``[v, omega]`` being applied now ([m/s], [rad/s])."""
        return np.array((self._v, self._omega))

    @property
    def applied_seq(self) -> int:
        """``seq`` of the command in effect (-1 before the first one)."""
        return self._applied_seq

    @property
    def braked(self) -> bool:
        """True while the command timeout holds the robot at ``[0, 0]``."""
        return self._braked

    def snapshot(self) -> tuple[float, float, float, float, float, int]:
        """``(px, py, theta, v, omega, applied_seq)`` now, as plain numbers (the batch
        loop's record of each tick)."""
        return (self._px, self._py, self._theta, self._v, self._omega, self._applied_seq)

    def _normal3(self) -> tuple[float, float, float]:
        """The generator's next three standard normals (from the buffer, see NOISE_BLOCK)."""
        normals = self._normals
        if len(normals) < 3:
            # reversed, so that pop() hands them out in the generator's order
            normals[:0] = self._rng.normal(0.0, 1.0, NOISE_BLOCK).tolist()[::-1]
        return normals.pop(), normals.pop(), normals.pop()

    def measure(self) -> FloatArray:
        """Odometry: the state plus optional Gaussian noise ([m], [m], [rad])."""
        if not self._has_odometry_noise:
            return self.state
        n0, n1, n2 = self._normal3()
        s0, s1, s2 = self._odometry_sigma
        return np.array((self._px + n0 * s0, self._py + n1 * s1, self._theta + n2 * s2))

    # -- commands --------------------------------------------------------------------
    def submit(
        self, seq: int, send_time: float, arrival_time: float, v: float, omega: float
    ) -> None:
        """Queue a delivered command; it takes effect at ``arrival_time`` [s].

        Args:
            seq: sequence number (control step) of the command; higher is newer.
            send_time: when the controller sent it [s] (kept for records).
            arrival_time: when it reaches the plant [s], not before :attr:`time`.
            v: linear velocity [m/s]; omega: angular velocity [rad/s].

        Raises:
            PlantError: ``arrival_time`` lies in the plant's past or a value is not finite.
        """
        if self._buffer is not None:
            raise PlantError("a plant that plays plans cannot also play single commands")
        if not (math.isfinite(arrival_time) and math.isfinite(v) and math.isfinite(omega)):
            raise PlantError(f"command {seq}: arrival_time, v and omega must be finite")
        if arrival_time < self._time:
            raise PlantError(
                f"command {seq} arrives at {arrival_time:.6f} s, before the plant's time "
                f"{self._time:.6f} s; advance the plant only up to the next arrival"
            )
        heapq.heappush(
            self._pending, _Pending(float(arrival_time), int(seq), float(send_time), v, omega)
        )

    def apply_now(self, seq: int, v: float, omega: float, send_time: float | None = None) -> bool:
        """Apply a command arriving at the plant's current time (the graph's path).

        Returns:
            True if it took effect, False if it was stale and discarded.

        Raises:
            PlantError: the plant plays plans (packetized mode).
        """
        if self._buffer is not None:
            raise PlantError("a plant that plays plans cannot also play single commands")
        return self._take_effect(
            _Pending(self._time, int(seq), self._time if send_time is None else send_time, v, omega)
        )

    def _take_effect(self, command: _Pending) -> bool:
        self.received.append(ReceivedCommand(command.seq, command.arrival_time))
        if command.seq <= self._applied_seq:
            self.discarded.append(command.seq)
            return False
        self._applied_seq = command.seq
        self._v = float(command.v)
        self._omega = float(command.omega)
        self._last_effect_time = command.arrival_time
        self._braked = False
        self.applied.append(
            AppliedCommand(
                command.arrival_time, command.seq, command.send_time, self._v, self._omega
            )
        )
        return True

    # -- packetized plans (unicycle_sim.plan_buffer) -------------------------------
    @property
    def plan_buffer(self) -> PlanBuffer | None:
        """The plan buffer (None until the first plan: the plant plays single commands)."""
        return self._buffer

    def _ensure_buffer(self) -> PlanBuffer:
        if self._buffer is None:
            if self._applied_seq >= 0 or self._pending:
                raise PlantError("a plant that played single commands cannot also play plans")
            self._buffer = PlanBuffer(self.config.plan_command_timeout)
        return self._buffer

    def submit_plan(self, plan: StampedPlan, arrival_time: float) -> None:
        """Queue a delivered plan; it is offered to the buffer at ``arrival_time`` [s].

        Raises:
            PlantError: ``arrival_time`` lies in the plant's past, or the plant
                already played single commands.
        """
        self._ensure_buffer()
        if not math.isfinite(arrival_time) or arrival_time < self._time:
            raise PlantError(
                f"plan {plan.seq} arrives at {arrival_time:.6f} s, before the plant's time "
                f"{self._time:.6f} s (or not finite)"
            )
        heapq.heappush(self._pending_plans, (float(arrival_time), plan.seq, plan))

    def apply_plan_now(self, plan: StampedPlan) -> bool:
        """Offer a plan arriving at the plant's current time (the graph's path).

        Returns:
            True if it was accepted, False if it was stale and discarded.
        """
        buffer = self._ensure_buffer()
        self.received.append(ReceivedCommand(plan.seq, self._time))
        accepted = buffer.accept(plan, self._time)
        if not accepted:
            self.discarded.append(plan.seq)
        self._play(buffer)
        return accepted

    def _play(self, buffer: PlanBuffer) -> None:
        """Set the input to what the buffer plays now (and record changes)."""
        v, omega, reason = buffer.played(self._time)
        braking = bool(reason)
        if braking and not self._braked and buffer.plan is not None:
            buffer.note_brake(self._time)
            if reason == "timeout":
                self.timeouts.append(self._time)
        self._braked = braking and buffer.plan is not None
        seq = buffer.seq
        if (v, omega) != (self._v, self._omega) or seq != self._applied_seq:
            self._v, self._omega = v, omega
            if seq != self._applied_seq:
                plan = buffer.plan
                send_time = math.nan if plan is None else plan.send_time
                self.applied.append(AppliedCommand(self._time, seq, send_time, v, omega))
            self._applied_seq = seq

    def _advance_plans(self, time: float, buffer: PlanBuffer) -> None:
        """:meth:`advance_to` while plans are played: arrivals and the buffer's changes."""
        while True:
            next_arrival = self._pending_plans[0][0] if self._pending_plans else math.inf
            event_time = min(next_arrival, buffer.next_change(self._time))
            if event_time > time:
                break
            self._integrate(event_time - self._time)
            self._time = event_time
            while self._pending_plans and self._pending_plans[0][0] <= self._time:
                _, _, plan = heapq.heappop(self._pending_plans)
                self.received.append(ReceivedCommand(plan.seq, self._time))
                if not buffer.accept(plan, self._time):
                    self.discarded.append(plan.seq)
            self._play(buffer)
        self._integrate(time - self._time)
        self._time = float(time)
        # a boundary within the slot tolerance of ``time`` counts as passed (as in
        # next_change): play what the buffer plays now
        self._play(buffer)

    # -- time ------------------------------------------------------------------------
    def _timeout_time(self) -> float:
        if self.config.command_timeout is None or self._braked or self._last_effect_time is None:
            return math.inf
        return self._last_effect_time + self.config.command_timeout

    def _integrate(self, duration: float) -> None:
        if duration <= 0.0:
            return
        if self._record_segments:
            self.segments.append(
                (self._time, self._px, self._py, self._theta, self._v, self._omega, duration)
            )
        self._px, self._py, self._theta = arc_step(
            self._px, self._py, self._theta, self._v, self._omega, duration
        )
        if self._has_process_noise and duration >= NOISE_MIN_SEGMENT:
            n0, n1, n2 = self._normal3()
            root = math.sqrt(duration)
            s0, s1, s2 = self._process_sigma
            self._px += n0 * root * s0
            self._py += n1 * root * s1
            self._theta += n2 * root * s2

    def advance_to(self, time: float) -> None:
        """Integrate exactly up to ``time`` [s], applying every event on the way.

        Events in time order: commands taking effect at their arrival time
        (ties broken by ``seq``), stale ones discarded, and the timeout brake.
        A command arriving exactly at ``time`` takes effect (it is applied
        before this call returns).

        Raises:
            PlantError: ``time`` lies before :attr:`time`.
        """
        if time < self._time:
            raise PlantError(f"cannot advance backwards from {self._time:.6f} s to {time:.6f} s")
        if self._buffer is not None:
            self._advance_plans(time, self._buffer)
            return
        while True:
            next_arrival = self._pending[0].arrival_time if self._pending else math.inf
            timeout = self._timeout_time()
            event_time = min(next_arrival, timeout)
            if event_time > time:
                break
            self._integrate(event_time - self._time)
            self._time = event_time
            if timeout <= next_arrival and timeout == event_time:
                self._v = 0.0
                self._omega = 0.0
                self._braked = True
                self.timeouts.append(event_time)
                continue
            self._take_effect(heapq.heappop(self._pending))
        self._integrate(time - self._time)
        self._time = float(time)
