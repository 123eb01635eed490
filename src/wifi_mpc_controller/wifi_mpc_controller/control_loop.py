"""The controller node's tick logic without ROS: events in, actions out (pure).

:class:`ControlLoop` decides when the controller solves and what leaves:

- the reference's time origin t0 arrives (:meth:`ControlLoop.on_path`);
- odometry arrives into a short buffer (:meth:`ControlLoop.on_odometry`); a
  tick uses the newest one stamped at or before it (a replayed bag can deliver
  odometry ahead of its clock; a tick never uses a measurement from its future);
- tick 0 happens at t0 once the odometry of t0 is there; later ticks come from
  the node's timer (:meth:`ControlLoop.on_timer`). With ``skip_without_odometry``
  (simulated time, odometry over the link: the batch loop's rule) tick 0 is at t0
  whatever arrives later, and a tick with no odometry yet is skipped: a status
  (fallback :data:`NO_ODOMETRY`, no send time), no command;
- a tick whose odometry is older than ``max_odom_age`` waits for a fresher one
  up to ``odom_wait_timeout`` wall seconds (:meth:`ControlLoop.on_wait_check`);
  still older then, it brakes (zero command; status ERROR, fallback ``brake``,
  message ``stale_odometry: ...``; :mod:`wifi_mpc_controller.odometry`) instead of
  solving on a state it no longer knows;
- the command leaves ``send_offset`` after its tick: at once when that time
  has come, else from the outbox when the clock reaches it
  (:meth:`ControlLoop.on_clock`);
- no tick before the node's publishers are matched (``matched`` of each event);
- a tick whose odometry puts the robot's disc over an obstacle's (``clearance``:
  the world's, moving obstacles where they were at the odometry's stamp) has
  level ERROR and the message ``in_obstacle: ...`` (:func:`tick_level`).
- moving discs (``moving``: their state at t0 from the world section, which the
  controller holds until a message comes, as the batch loop's perception feed):
  their states arrive by :meth:`ControlLoop.on_obstacles`; a tick predicts them over
  its horizon from the newest stamped at or before it
  (:func:`~wifi_nmpc_common.world.moving.horizon_centres`) and waits, like the
  odometry, for one no older than ``max_obstacle_age`` (then solves with what it has).
- the robot's plan reports (``reports``, ``playback: acknowledged``;
  :mod:`wifi_mpc_controller.plan_reports`): each plan sent is noted, each echo
  (:meth:`ControlLoop.on_echo`) credited to its plan, and each solve acknowledges the
  receptions that arrived by its odometry's stamp, as the batch loop.
- simulated time with ``tick_manifest`` (``gate``: :mod:`wifi_mpc_controller.tick_gate`): a
  tick solves only once the lockstep's manifest of it is in (:meth:`ControlLoop.on_manifest`)
  and every message it names has been received; each reception re-tries the waiting tick.
  After ``manifest_timeout`` wall seconds the tick goes on with what it holds and logs a
  warning naming what was missing (a lost message cannot hang the run).

Each event returns the :class:`SendCommand`, :class:`PublishStatus` and
:class:`Log` actions the node carries out, in order. Clocks are given as
callables (the node clock [ns], a monotonic wall clock [s]) so tests drive them.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wifi_mpc_controller.controller import ControlResult, SolvingController
from wifi_mpc_controller.loop_actions import (
    Action,
    Level,
    Log,
    PublishStatus,
    SendCommand,
    ready_logs,
    status_level,
    tick_level,
)
from wifi_mpc_controller.loop_settings import ControllerNodeConfig
from wifi_mpc_controller.odometry import (
    OdomVerdict,
    odometry_verdict,
    stale_brake,
    stale_status,
)
from wifi_mpc_controller.plan_reports import PlanReports
from wifi_mpc_controller.tick_gate import TickGate
from wifi_nmpc_common.tick_manifest import TickManifest
from wifi_nmpc_common.wire import ControllerStatus, ns_to_seconds, seconds_to_ns
from wifi_nmpc_common.world.moving import ObstacleObservation, horizon_centres

# the tick logic's public names (settings and actions have their own modules)
__all__ = [
    "NO_ODOMETRY",
    "Action",
    "ControlLoop",
    "ControllerNodeConfig",
    "Level",
    "Log",
    "PublishStatus",
    "SendCommand",
    "ready_logs",
    "status_level",
    "tick_level",
]

FloatArray = NDArray[np.float64]
ODOM_BUFFER = 16  # odometry messages held (0.3 s at 50 Hz)
NO_ODOMETRY = "no_odometry"
"""``fallback`` of a tick skipped before any odometry arrived (no solve, no command)."""


class Reference(Protocol):
    """The time-indexed reference (``wifi_nmpc_common.world.reference.Lemniscate``)."""

    def states(self, times: ArrayLike) -> FloatArray: ...

    def inputs(self, times: ArrayLike) -> FloatArray: ...


class ControlLoop:
    """The tick logic of the controller node; see the module docstring.

    Args:
        controller: solves one step (``reset`` when a tick brakes on stale odometry).
        reference: the time-indexed reference (t = node time - t0).
        dt: control period h [s]; horizon: N.
        settings: the node's timing parameters.
        clock: the node's clock [ns]; wall: a monotonic wall clock [s].
        clearance: the robot disc's gap to the obstacles [m] at a state at reference time
            t [s] (``World.clearance_at``); None: not checked.
        moving: the moving discs' state at t0 (None: no moving discs).
        reports: the robot's plan reports (``playback: acknowledged``; None: not used):
            each plan sent is noted, each echo (:meth:`on_echo`) matched, and each solve
            acknowledges the receptions up to its odometry's stamp.
        gate: simulated time with ``tick_manifest``: each tick waits for its manifest and
            what it names (None: no manifests).
    """

    def __init__(
        self,
        controller: SolvingController,
        reference: Reference,
        dt: float,
        horizon: int,
        settings: ControllerNodeConfig,
        clock: Callable[[], int],
        wall: Callable[[], float],
        clearance: Callable[[FloatArray, float], float] | None = None,
        moving: ObstacleObservation | None = None,
        reports: PlanReports | None = None,
        gate: TickGate | None = None,
    ) -> None:
        self.controller = controller
        self.gate = gate
        self._gate_warned: int | None = None  # the tick whose missing manifest was logged
        self.reports = reports
        self._clearance = clearance
        self.reference = reference
        self.dt = dt
        self.horizon = horizon
        self.settings = settings
        self._clock = clock
        self._wall = wall
        self.t0_ns: int | None = None
        self._odoms: deque[tuple[int, FloatArray]] = deque(maxlen=ODOM_BUFFER)
        self._pending: int | None = None
        self._pending_since = 0.0
        self.ticks = 0
        self._u_prev = np.zeros(2)
        self._outbox: list[tuple[int, SendCommand]] = []
        self._first = False  # tick 0 requested
        self._moving = moving
        self._obstacles: deque[tuple[int, FloatArray, FloatArray]] = deque(maxlen=ODOM_BUFFER)
        self._offsets = dt * np.arange(1, horizon + 1, dtype=float)  # as the batch loop

    # -- events ---------------------------------------------------------------------------
    def on_path(self, t0_ns: int, matched: bool) -> list[Action]:
        """The reference path arrived, stamped with the time origin ``t0_ns`` [ns]."""
        actions: list[Action] = []
        if self.t0_ns != t0_ns:
            self.t0_ns = t0_ns
            actions.append(Log(f"reference time origin t0 = {ns_to_seconds(t0_ns):.3f} s"))
            if self._moving is not None and not self._obstacles:  # what is known at t0
                self._obstacles.append((t0_ns, self._moving.centres, self._moving.velocities))
        return actions + self._maybe_first_tick(matched)

    def on_odometry(self, stamp_ns: int, state: FloatArray, matched: bool) -> list[Action]:
        """An odometry ``state`` [m, m, rad] stamped ``stamp_ns`` [ns] arrived."""
        self._odoms.append((stamp_ns, np.asarray(state, dtype=float)))
        if self.gate is not None:
            self.gate.on_odometry(stamp_ns)
        return self._maybe_first_tick(matched) + self._try_solve()

    def on_obstacles(
        self, stamp_ns: int, centres: FloatArray, velocities: FloatArray
    ) -> list[Action]:
        """The moving discs' ``centres`` (M, 2) [m], ``velocities`` [m/s] true at ``stamp_ns``."""
        count = 0 if self._moving is None else len(self._moving.radii)
        centres = np.asarray(centres, dtype=float).reshape(-1, 2)
        if centres.shape[0] != count:
            return [
                Log(f"obstacle state of {centres.shape[0]} discs ignored: {count} expected", True)
            ]
        if not (self._obstacles and self._obstacles[-1][0] >= stamp_ns):  # not a repeat
            velocities = np.asarray(velocities, dtype=float).reshape(-1, 2)
            self._obstacles.append((stamp_ns, centres, velocities))
        if self.gate is not None:
            self.gate.on_obstacles(stamp_ns)
        return self._try_solve()

    def on_echo(self, v: float, omega: float, arrival_ns: int) -> list[Action]:
        """The robot echoes the plan (first slot ``v`` [m/s], ``omega`` [rad/s]) it received
        at ``arrival_ns`` [ns] (``plant/cmd_received``); used with ``reports`` (and counted
        against the tick's manifest)."""
        if self.reports is not None and self.t0_ns is not None:
            self.reports.echoed(v, omega, ns_to_seconds(arrival_ns - self.t0_ns))
        if self.gate is None:
            return []
        self.gate.on_echo()
        return self._try_solve()

    def on_manifest(self, manifest: TickManifest) -> list[Action]:
        """The lockstep's manifest of a tick arrived (used with ``gate`` only)."""
        if self.gate is None:
            return []
        self.gate.on_manifest(manifest)
        return self._try_solve()

    def on_timer(self, matched: bool) -> list[Action]:
        """The period-h timer fired: a tick at the node clock's now."""
        if self.t0_ns is None or not matched:
            return []
        if not self._odoms and not self.settings.skip_without_odometry:
            return []
        return self._request_tick(self._clock())

    def on_wait_check(self) -> list[Action]:
        """Periodic wall-clock check of a tick waiting for fresh odometry."""
        return self._try_solve() if self._pending is not None else []

    def on_clock(self, now_ns: int, matched: bool) -> list[Action]:
        """The clock reached ``now_ns`` [ns]: tick 0 if due, the commands due by then leave."""
        actions: list[Action] = self._maybe_first_tick(matched)
        while self._outbox and self._outbox[0][0] <= now_ns:
            actions.append(self._outbox.pop(0)[1])
        return actions

    @property
    def waiting_commands(self) -> int:
        """Commands in the outbox (sent later, ``send_offset`` > 0)."""
        return len(self._outbox)

    # -- decisions ------------------------------------------------------------------------
    def _maybe_first_tick(self, matched: bool) -> list[Action]:
        """Tick 0 as soon as the time origin and an odometry are known (and we are heard)."""
        if self.ticks or self._first or self._pending is not None:
            return []
        if self.t0_ns is None or not matched:
            return []
        if self.settings.skip_without_odometry:  # at t0 on what has arrived by then
            if self._clock() < self.t0_ns:
                return []
            self._first = True
            return self._request_tick(self.t0_ns)
        if not self._odoms:
            return []
        # at t0 itself when the odometry is the one of t0 (exact in simulated time);
        # otherwise the timer starts the ticks
        if self._odom_for(self.t0_ns)[0] == self.t0_ns:
            return self._request_tick(self.t0_ns)
        return []

    def _odom_for(self, tick_ns: int) -> tuple[int, FloatArray]:
        """The newest odometry stamped at or before ``tick_ns`` (else the oldest held)."""
        for entry in reversed(self._odoms):
            if entry[0] <= tick_ns:
                return entry
        return self._odoms[0]

    def _request_tick(self, tick_ns: int) -> list[Action]:
        actions: list[Action] = []
        if self._pending is not None:
            skipped = ns_to_seconds(self._pending)
            actions.append(Log(f"tick at {skipped:.3f} s skipped: no fresh odometry", True))
        self._pending = tick_ns
        self._pending_since = self._wall()
        return actions + self._try_solve()

    def _try_solve(self) -> list[Action]:
        if self._pending is None or self.t0_ns is None:
            return []
        tick_ns = self._pending
        waited = self._wall() - self._pending_since
        notes = self._gate_notes(tick_ns, waited)
        if notes is None:
            return []  # the manifest of the tick, or a message it names, is not in yet
        if not self._odoms:
            return [*notes, *self._skip(tick_ns)] if self.settings.skip_without_odometry else notes
        stamp, state = self._odom_for(tick_ns)
        verdict = odometry_verdict(
            tick_ns,
            stamp,
            seconds_to_ns(self.settings.max_odom_age),
            waited,
            self.settings.odom_wait_timeout,
        )
        if verdict is OdomVerdict.WAIT:
            return notes
        if not self._obstacles_fresh(tick_ns) and waited < self.settings.odom_wait_timeout:
            return notes  # the moving discs' state of this tick is not there yet
        self._decided(tick_ns)
        when = f"tick {ns_to_seconds(tick_ns):.3f} s"
        if verdict is OdomVerdict.STALE:
            text = stale_status(ns_to_seconds(tick_ns - stamp), self.settings.max_odom_age)
            self.controller.reset()  # the warm start belongs to a state no longer known
            result = stale_brake(state, self.horizon, text)
            return [*notes, Log(f"{when}: {text}", True), *self._act(tick_ns, stamp, result)]
        actions = notes
        if verdict is OdomVerdict.AHEAD:
            ahead_ms = (stamp - tick_ns) / 1e6
            actions.append(Log(f"{when}: odometry {ahead_ms:.1f} ms ahead; solving with it", True))
        return actions + self._solve(tick_ns)

    def _gate_notes(self, tick_ns: int, waited: float) -> list[Action] | None:
        """The manifest's verdict on the tick: None = wait; else the log lines (a warning
        once the wait for what was missing ran out, ``manifest_timeout``)."""
        if self.gate is None:
            return []
        missing = self.gate.missing(tick_ns)
        if not missing:
            return []
        timeout = self.settings.manifest_timeout
        if waited < timeout:
            return None
        if self._gate_warned == tick_ns:
            return []
        self._gate_warned = tick_ns
        when = f"tick {ns_to_seconds(tick_ns):.3f} s"
        return [
            Log(f"{when}: missing {missing} after {timeout:g} s; solving with what it holds", True)
        ]

    def _decided(self, tick_ns: int) -> None:
        """The pending tick is decided (solved, braked or skipped)."""
        self._pending = None
        if self.gate is not None:
            self.gate.solved(tick_ns)

    def _solve(self, tick_ns: int) -> list[Action]:
        assert self._odoms and self.t0_ns is not None
        odom_ns, state = self._odom_for(tick_ns)
        t = ns_to_seconds(tick_ns - self.t0_ns)
        times = t + self.dt * np.arange(self.horizon + 1)
        if self.reports is not None:  # what the robot reported up to the odometry's stamp
            self.reports.known_until(ns_to_seconds(odom_ns - self.t0_ns))
        result = self.controller.solve(
            state,
            self.reference.states(times),
            self.reference.inputs(times[:-1]),
            self._u_prev,
            moving_centres=self._predicted(tick_ns),
            now=t,
            measured_at=ns_to_seconds(odom_ns - self.t0_ns),
        )
        return self._act(tick_ns, odom_ns, result)

    def _obstacles_for(self, tick_ns: int) -> tuple[int, FloatArray, FloatArray] | None:
        """The newest moving-disc state stamped at or before ``tick_ns`` (None: none)."""
        return next((entry for entry in reversed(self._obstacles) if entry[0] <= tick_ns), None)

    def _obstacles_fresh(self, tick_ns: int) -> bool:
        if self._moving is None:
            return True
        entry = self._obstacles_for(tick_ns)
        return entry is not None and tick_ns - entry[0] <= seconds_to_ns(
            self.settings.max_obstacle_age
        )

    def _predicted(self, tick_ns: int) -> FloatArray | None:
        """(N, M, 2) centres of the moving discs over the horizon (None: no moving discs)."""
        entry = self._obstacles_for(tick_ns) if self._moving is not None else None
        if entry is None:
            return None
        stamp_ns, centres, velocities = entry
        return horizon_centres(
            centres, velocities, ns_to_seconds(tick_ns - stamp_ns), self._offsets
        )

    def _skip(self, tick_ns: int) -> list[Action]:
        """A tick before any odometry: its status (no send time), no command."""
        assert self.t0_ns is not None
        self._decided(tick_ns)
        tick = round(ns_to_seconds(tick_ns - self.t0_ns) / self.dt)
        nan = math.nan
        status = ControllerStatus(tick, tick_ns, None, None, nan, False, NO_ODOMETRY, nan, 0.0, 0.0)
        return [PublishStatus(status, Level.WARN, "no odometry yet: tick skipped")]

    def _act(self, tick_ns: int, odom_ns: int, result: ControlResult) -> list[Action]:
        """The status and the command of one tick's ``result``."""
        assert self.t0_ns is not None
        t = ns_to_seconds(tick_ns - self.t0_ns)
        self._u_prev = np.array(result.u, dtype=float)
        self.ticks += 1
        send_ns = tick_ns + seconds_to_ns(self.settings.send_offset)
        margins = result.margins or {}
        odom_t = ns_to_seconds(odom_ns - self.t0_ns)
        gap = (
            math.inf
            if self._clearance is None
            else self._clearance(self._odom_for(tick_ns)[1], odom_t)
        )
        status = ControllerStatus(
            tick=round(t / self.dt),
            tick_ns=tick_ns,
            send_ns=send_ns,
            odom_ns=odom_ns,
            solve_time=result.solve_time,
            success=result.success,
            fallback=result.fallback,
            cost=result.cost,
            v=float(result.u[0]),
            omega=float(result.u[1]),
            margin_obstacle=float(margins.get("obstacle", 0.0)),
            margin_v=float(margins.get("v", 0.0)),
            margin_omega=float(margins.get("omega", 0.0)),
            clearance=gap,
            obstacle_ns=None if (seen := self._obstacles_for(tick_ns)) is None else seen[0],
        )
        plan: tuple[tuple[float, float], ...] = ()
        lead = 0
        if math.isfinite(result.plan_stamp):  # packetized: the plan, from its effect slot
            plan = tuple((float(v), float(w)) for v, w in result.predicted_inputs.tolist())
            lead = round(result.plan_stamp / self.dt) - round(t / self.dt)
            if self.reports is not None:
                self.reports.sent(status.tick, plan[0])
        command = SendCommand(float(result.u[0]), float(result.u[1]), tick_ns, plan, lead)
        actions: list[Action] = [
            PublishStatus(status, *tick_level(result.fallback, str(result.status), gap))
        ]
        if send_ns <= self._clock():
            return [*actions, command]
        self._outbox.append((send_ns, command))
        return actions
