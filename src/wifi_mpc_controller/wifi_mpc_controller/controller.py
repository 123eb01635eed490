"""The controller object the node and the batch experiments call each tick.

    controller = make_controller(config, obstacles=[(x, y, r), ...], robot_radius=r)
    result = controller.solve(state, reference_states, reference_inputs, u_prev)

The OCP and its solver are built once (:func:`make_controller`); every call warm-starts
from the shifted previous solution. A solver failure falls back to the shifted previous
plan (while it lasts), else brakes (``ControlResult.fallback``); so does a non-finite
state or reference, with a flagged result, instead of raising.

Obstacles on the reference (the deadlock remedy: ``reference_detour`` and the
stalled-warm-start re-seed ``stall_speed``): see :mod:`wifi_mpc_controller.detour`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wifi_mpc_controller.backends import Backend, BackendOutcome, Plan, make_backend
from wifi_mpc_controller.config import ControllerConfig, structure_differences
from wifi_mpc_controller.detour import detour_reference, pursuit_inputs, stalled, validate_obstacles
from wifi_mpc_controller.margins import Margins, tube_margins
from wifi_mpc_controller.ocp import INPUT_SIZE, STATE_SIZE, StageModel, make_obstacle_set
from wifi_mpc_controller.plan_grid import PlanGrid
from wifi_mpc_controller.tick_inputs import clip_inputs, continuous_reference, near
from wifi_mpc_controller.wireless import Playback, TickPrediction
from wifi_nmpc_common.errors import ConfigError, WifiNmpcError

FloatArray = NDArray[np.float64]

RESEED_ITERATIONS = 5
"""Least SQP iterations (RTI backend) from a re-seed, and of the warm start's answer kept on
a stalled tick: one RTI step from a plan at rest does not converge (S4d rollout 7 parked on
it: docs/controller.md, "the stall rule")."""


class Fallback(StrEnum):
    """What the controller sent instead of a solved plan's first input.

    The values are the strings results, bags and statuses carry (``""``: none).
    """

    NONE = ""  # the solver converged
    SHIFTED_PLAN = "shifted_plan"  # the previous plan, shifted by one step
    BRAKE = "brake"  # zero input: no plan left


class ControllerInputError(WifiNmpcError, ValueError):
    """An argument of :meth:`Controller.solve` has the wrong shape."""


@dataclass(frozen=True)
class ControlResult:
    """Outcome of one controller call.

    Attributes:
        u: command to send now [v m/s, omega rad/s], shape (2,).
        success: the solver converged (False on every fallback).
        status: solver status text (or ``invalid_input``).
        fallback: :class:`Fallback` (a str: "" none, "shifted_plan" or "brake").
        cost: optimal cost of the solved problem (NaN on fallback).
        solve_time: wall time of the whole call [s].
        predicted_states: (N+1, 3) [px m, py m, theta rad] of the plan in use.
        predicted_inputs: (plan slots, 2) [m/s, rad/s] of the plan in use (N, or
            ``config.plan_slots`` for wireless_aware: the stages' inputs over their slots).
        margins: tightening used: "obstacle" [m], "v" [m/s], "omega" [rad/s].
        plan_stamp: start of the plan's slot 0 [s] (the tick); NaN unless packetized.
        effect_time: predicted time the plan takes effect [s] (wireless_aware; else NaN).
    """

    u: FloatArray
    success: bool
    status: str
    fallback: Fallback
    cost: float
    solve_time: float
    predicted_states: FloatArray
    predicted_inputs: FloatArray
    margins: dict[str, float] = field(default_factory=dict)
    plan_stamp: float = math.nan
    effect_time: float = math.nan


class SolvingController(Protocol):
    """What a closed loop needs of a controller (:class:`Controller` is one)."""

    def solve(
        self,
        state: FloatArray,
        reference_states: FloatArray,
        reference_inputs: FloatArray,
        u_prev: FloatArray,
        moving_centres: FloatArray | None = None,
        now: float | None = None,
        measured_at: float | None = None,
    ) -> ControlResult:
        """One control step (``moving_centres``: predicted moving discs [m], see
        :meth:`Controller.solve`; ``now``: the tick [s] and ``measured_at``: the state's
        stamp [s], for the wireless-aware variant)."""

    def reset(self) -> None:
        """Forget the warm start."""


def _array(name: str, value: ArrayLike, shape: tuple[int, ...]) -> FloatArray:
    array = np.asarray(value, dtype=float)
    if array.shape != shape:
        raise ControllerInputError(f"{name}: must have shape {shape}, got {array.shape}")
    return array


class Controller:
    """NMPC / delay-compensated NMPC / Tube-MPC with a named backend (built once)."""

    def __init__(
        self,
        config: ControllerConfig,
        obstacles: Sequence[tuple[float, float, float]] = (),
        robot_radius: float = 0.0,
        moving_radii: Sequence[float] = (),
    ) -> None:
        self.config = config
        self.obstacles = validate_obstacles(obstacles, float(robot_radius))
        self.robot_radius = float(robot_radius)
        obstacle_set = make_obstacle_set(self.obstacles, self.robot_radius, config.clearance_buffer)
        self.moving_radii = tuple(float(radius) for radius in moving_radii)
        if any(not math.isfinite(radius) or radius < 0.0 for radius in self.moving_radii):
            raise ConfigError("moving_radii", "must be finite radii in [0, inf) [m]")
        self._no_centres = np.zeros(0)
        self.model = StageModel(
            config,
            obstacle_set,
            [radius + self.robot_radius + config.clearance_buffer for radius in self.moving_radii],
        )
        self.backend: Backend = make_backend(self.model)
        self._plan: Plan | None = None
        self._plan_age = 0
        self._u_limit = np.array([config.v_max, config.omega_max])
        self._u_floor = -self._u_limit
        self._detour_sides: dict[int, float] = {}
        self._rollout = self.model.step.mapaccum(config.horizon)
        self._playback = Playback(config) if self.model.wireless else None
        self._grid = PlanGrid.of(config)  # the stages' slots in the plan (plan_step)
        self._tick = 0
        self._seq = 0
        self._now = 0.0
        self._plan_stamp = math.nan
        self._prediction: TickPrediction | None = None
        self._apply_margins(tube_margins(config))
        self.reseeds = 0
        """Calls that also solved from a moving (pure-pursuit) seed: the warm start was stalled."""
        self.reseeds_taken = 0
        """Of those, calls whose answer came from the moving seed."""

    @property
    def horizon(self) -> int:
        """Prediction horizon N [steps]."""
        return self.config.horizon

    def _apply_margins(self, margins: Margins) -> None:
        """Use ``margins``: the OCP's tightening parameters, input box and detour discs."""
        self.margins = margins
        self._tightening = self.model.tightening_parameters(margins)
        self._input_lower, self._input_upper = self.model.input_bounds(margins)
        self._obstacle_rows = [
            (float(c[0]), float(c[1]), float(r) + margins.obstacle)
            for c, r in zip(
                self.model.obstacles.centres, self.model.obstacles.clearance, strict=True
            )
        ]
        self._rows = self.config.reference_rows

    def retune(self, config: ControllerConfig, reset: bool = True) -> None:
        """Switch to ``config`` without rebuilding the solver, and reset (unless not ``reset``).

        Allowed when ``config`` has this controller's OCP structure (the same
        :func:`~wifi_mpc_controller.config.structure_key`): the tube's figures may differ
        (they move only the OCP's margin parameters); the result is that of a new build.
        ``reset=False`` keeps the previous plan as the warm start (online adaptation).

        Raises:
            ConfigError: ``config`` changes the OCP's structure (names the first field).
        """
        differences = structure_differences(self.config, config)
        if differences:
            field_name = differences[0]
            raise ConfigError(
                f"controller.{field_name}",
                f"differs from the built controller's ({getattr(self.config, field_name)!r} "
                f"-> {getattr(config, field_name)!r}); it changes the OCP, build a new controller",
            )
        self.config = config
        self._apply_margins(tube_margins(config))
        if self._playback is not None:  # its timing may differ; an online retune keeps the plans
            self._playback = Playback(config) if reset else self._playback.retimed(config)
        if reset:
            self.reset()

    def reset(self) -> None:
        """Forget the previous plan and the solver's warm-start data (next call starts cold)."""
        self._forget()
        self._tick = 0
        self._plan_stamp = math.nan
        if self._playback is not None:
            self._playback.reset()

    def acknowledge(self, receptions: Sequence[tuple[int, float]], known_until: float) -> None:
        """The robot's report (:meth:`~wifi_mpc_controller.wireless.Playback.acknowledge`);
        used with ``playback: acknowledged`` only."""
        if self._playback is not None and self.config.playback == "acknowledged":
            self._playback.acknowledge(receptions, known_until)

    def predict_state(self, state: ArrayLike, start: float, end: float) -> FloatArray:
        """The state at ``end`` [s] from ``state`` at ``start`` under the predicted playback
        (``wireless_aware``, else ControllerInputError; outside :meth:`solve`'s timing)."""
        if self._playback is None:
            raise ControllerInputError("predict_state: only variant wireless_aware predicts")
        return self._playback.integrate(_array("state", state, (STATE_SIZE,)), start, end)

    def _forget(self) -> None:
        """Drop the plan and the warm-start data (the clock and the sent plans stay)."""
        self._plan = None
        self._plan_age = 0
        self._detour_sides.clear()
        self.backend.reset()

    # ---- per-tick call -----------------------------------------------------
    def solve(
        self,
        state: ArrayLike,
        reference_states: ArrayLike,
        reference_inputs: ArrayLike,
        u_prev: ArrayLike,
        moving_centres: ArrayLike | None = None,
        now: float | None = None,
        measured_at: float | None = None,
    ) -> ControlResult:
        """Compute the command for ``state`` [px, py, theta].

        Args:
            state: (3,) measured state [m, m, rad].
            reference_states: (R, 3) reference over the horizon, first row at now;
                R = ``config.reference_rows`` (N + 1, or for ``wireless_aware`` its plan's
                slots + 1 + its ``reference_lead``: the plan starts at its effect slot).
            reference_inputs: (R - 1, 2) feed-forward inputs [m/s, rad/s].
            u_prev: (2,) the last command sent [m/s, rad/s] (``wireless_aware`` uses
                its own prediction of the input in effect instead).
            moving_centres: (R - 1, M, 2) predicted centres of the M moving discs at
                ``t + (k+1) h``, k = 0..R-2 [m] (required when built with moving discs;
                ``wireless_aware`` uses the N rows from its plan's effect slot).
            now: the tick's time on the control clock [s] (``wireless_aware``; default
                ``ticks since reset * dt``).
            measured_at: when ``state`` was measured [s] (the odometry's stamp, <= now;
                default ``now``): ``wireless_aware`` predicts from there, through the
                plans it sent, to the effect time; the other variants ignore it.
        """
        start = time.perf_counter()
        dt = self.config.dt
        tick_time = self._tick * dt if now is None else float(now)
        self._now = tick_time  # seq: the tick's control step (as the loop and the robot count)
        self._seq = self._tick if now is None else round(tick_time / dt)
        self._tick += 1
        self._prediction = None
        n = self.config.horizon
        x = _array("state", state, (STATE_SIZE,))
        rows = self._rows
        x_ref = _array("reference_states", reference_states, (rows, STATE_SIZE))
        u_ref = _array("reference_inputs", reference_inputs, (rows - 1, INPUT_SIZE))
        u_last = _array("u_prev", u_prev, (INPUT_SIZE,))
        if not math.isfinite(x.sum() + x_ref.sum() + u_ref.sum() + u_last.sum()):
            self._forget()
            return self._brake(x, start, "invalid_input: non-finite state, reference or u_prev")
        # headings: make the reference continuous and within pi of the measured heading
        x_ref = continuous_reference(x_ref, float(x[2]))
        hold = self._no_centres
        side_state = x  # the detour's side: from where the new plan starts acting
        if self._playback is not None:
            stamp = tick_time if measured_at is None else min(float(measured_at), tick_time)
            self._prediction = self._playback.prepare(x, tick_time, stamp)
            side_state = self._prediction.state
        lead = 0 if self._prediction is None else self._prediction.slot  # the effect slot
        if rows > n + 1:  # the plan starts at the slot of its predicted effect time
            x_ref, u_ref = self._grid.stage_reference(x_ref, u_ref, lead)
        if self.config.reference_detour and self.model.obstacles.count:
            x_ref = self._detoured(side_state, x_ref)
        if self._prediction is not None:
            z_init = np.concatenate([self._prediction.state, self._prediction.u_in])
            hold = self._prediction.hold
        elif self.model.delay_compensated:
            z_init = np.concatenate([x, u_last])
        else:
            z_init = x
        centres = self._no_centres
        if self.model.moving_count:
            shape = (rows - 1, self.model.moving_count, 2)
            given = np.full(shape, np.nan) if moving_centres is None else moving_centres
            stages = _array("moving_centres", given, shape)[self._grid.centre_rows(lead)]
            centres = stages.ravel()
            if not np.isfinite(centres.sum()):
                self._forget()
                return self._brake(x, start, "invalid_input: non-finite moving obstacle centres")
        parameters = np.concatenate(
            [z_init, x_ref.ravel(), u_ref.ravel(), centres, hold, self._tightening]
        )
        guess = self._warm_start(z_init, x_ref, u_ref)
        try:
            outcome = self._solve_from(parameters, guess, z_init, x_ref, u_ref)
        except RuntimeError as error:  # CasADi reports evaluation errors as RuntimeError
            self.backend.reset()
            first_line = str(error).strip().splitlines()[0] if str(error).strip() else ""
            return self._fall_back(x, start, f"solver_error: {first_line}")
        plan = outcome.plan
        if outcome.success and np.isfinite(plan.inputs).all() and np.isfinite(plan.states).all():
            self._plan = plan
            self._plan_age = 0
            inputs = clip_inputs(plan.inputs, self._u_floor, self._u_limit)
            return self._result(start, inputs, plan.states, outcome.status, outcome.cost)
        return self._fall_back(x, start, outcome.status)

    def _result(
        self,
        start: float,
        inputs: FloatArray,
        states: FloatArray,
        status: str,
        cost: float,
        fallback: Fallback = Fallback.NONE,
    ) -> ControlResult:
        """The call's result (the stages' inputs over their slots); a wireless-aware plan is
        recorded as sent."""
        prediction = self._prediction
        inputs = self._grid.expand(inputs)
        stamp = effect = math.nan
        if self.config.packetized:
            stamp = self._now if prediction is None else prediction.stamp
        if self._playback is not None and prediction is not None:
            self._playback.record(self._seq, prediction, inputs)
            self._plan_stamp = prediction.stamp
            effect = prediction.effect
        return ControlResult(  # inputs: a new array of the caller's (record copies its own)
            u=inputs[0].copy(),
            success=fallback == Fallback.NONE,
            status=status,
            fallback=fallback,
            cost=cost,
            predicted_states=states[:, :STATE_SIZE].copy(),
            predicted_inputs=inputs,
            margins=self.margins.to_dict(),
            plan_stamp=stamp,
            effect_time=effect,
            # last: the call's own work (copies, margins, prediction) is inside the time
            solve_time=time.perf_counter() - start,
        )

    # ---- warm start, stall re-seeding and fallbacks -------------------------
    def _stalled(self, guess: Plan, u_ref: FloatArray) -> bool:
        """The warm start stands still while the reference moves (wifi_mpc_controller.detour)."""
        return self._plan is not None and stalled(guess.inputs, u_ref, self.config.stall_speed)

    def _pursuit_guess(self, z_init: FloatArray, targets: FloatArray) -> Plan:
        """Inputs steering from ``z_init`` through the points ``targets`` (N, 2) [m].

        Pure pursuit, one target per step: turn towards the next point (rate within the
        tightened omega bound) and drive at the speed that reaches it in one step (within
        the v bound, scaled by the cosine of the heading error), on the exact unicycle
        arc. The states are the model's rollout of those inputs, so the guess is
        dynamically consistent and moves (v > 0), where the unicycle linearisation is
        controllable.
        """
        lower, upper = self._input_lower, self._input_upper
        dt, n = self.config.dt, self.config.horizon
        # how long each stage's input acts (wireless-aware: the hold stages' a_k)
        acting = (dt * self._grid.counts).tolist()
        if self._prediction is not None:
            for k, duration in enumerate(self._prediction.hold[0::2].tolist()):
                acting[k] = duration
        held = z_init[STATE_SIZE:] if self.model.augmented else np.zeros(INPUT_SIZE)
        inputs = pursuit_inputs(z_init[:STATE_SIZE], held, targets, acting, dt, lower, upper)
        if self._prediction is None:
            trajectory = np.asarray(self._rollout(z_init, inputs.T), dtype=float).T
            states = np.vstack([z_init, trajectory])
        else:
            states = self.model.rollout(z_init, inputs, self._prediction.hold)
        slacks = np.zeros((n, self.model.ns))
        return Plan(states=states, inputs=inputs, slacks=slacks)

    def _detoured(self, x: FloatArray, x_ref: FloatArray) -> FloatArray:
        """``x_ref`` with rows 1..N pushed round the obstacles (wifi_mpc_controller.detour;
        skipped, keeping no side, when no disc is :func:`~.tick_inputs.near` them)."""
        rows, margin, sides = self._obstacle_rows, self.config.detour_margin, self._detour_sides
        if near(x_ref, rows, margin):
            return detour_reference(x, x_ref, rows, margin, sides)
        sides.clear()
        return x_ref

    def _solve_from(
        self,
        parameters: FloatArray,
        guess: Plan,
        z_init: FloatArray,
        x_ref: FloatArray,
        u_ref: FloatArray,
    ) -> BackendOutcome:
        """Solve from the warm start; from a stalled one, also from a moving seed.

        The seed is pure pursuit of the reference (rolled out through the model), solved
        with ``RESEED_ITERATIONS`` (RTI). It is kept if it succeeds at a lower cost than
        the warm start's usual answer (both solve the same problem, so their costs
        compare); else the warm start's answer is solved again with as many iterations
        and kept. The backend's warm-start data follow the answer kept.
        """
        if not self._stalled(guess, u_ref):
            return self.backend.solve(parameters, guess)
        iterations = max(self.config.rti_iterations, RESEED_ITERATIONS)
        before = self.backend.save_warm_start()
        warm = self.backend.solve(parameters, guess)
        self.backend.restore_warm_start(before)
        seed = self._pursuit_guess(z_init, x_ref[1:, :2])
        seeded = self.backend.solve(parameters, seed, iterations=iterations)
        self.reseeds += 1
        if seeded.success and (not warm.success or seeded.cost < warm.cost):
            self.reseeds_taken += 1
            return seeded
        self.backend.restore_warm_start(before)
        return self.backend.solve(parameters, guess, iterations=iterations)

    def _shift(self) -> int:
        """Slots from the last plan's grid to this one's: 1, or its stamp's change (0, 1, ...)."""
        if self._prediction is None or math.isnan(self._plan_stamp):
            return 1
        slots = round((self._prediction.stamp - self._plan_stamp) / self.config.dt)
        return min(max(slots, 0), self._grid.slots - 1)

    def _shifted(self, plan: Plan) -> Plan:
        """``plan`` moved :meth:`_shift` slots earlier (new arrays)."""
        return self._grid.shifted_plan(plan, self._shift())

    def _warm_start(self, z_init: FloatArray, x_ref: FloatArray, u_ref: FloatArray) -> Plan:
        lower, upper = self._input_lower, self._input_upper
        if self._plan is not None:
            guess = self._shifted(self._plan)  # new arrays: changed in place here
            states = guess.states
            turns = round((z_init[2] - states[0, 2]) / (2.0 * math.pi))
            states[:, 2] += 2.0 * math.pi * turns
            states[0] = z_init
            return guess
        inputs = np.clip(u_ref, lower, upper)
        states = x_ref.copy()
        if self.model.augmented:
            previous = np.vstack([z_init[STATE_SIZE:], inputs])
            states = np.hstack([states, previous])
        states[0] = z_init
        slacks = np.zeros((self.config.horizon, self.model.ns))
        return Plan(states=states, inputs=inputs, slacks=slacks)

    def _fall_back(self, x: FloatArray, start: float, status: str) -> ControlResult:
        if self._plan is not None and self._plan_age < self.config.horizon - 1:
            shifted = self._shifted(self._plan)
            self._plan = shifted
            self._plan_age += 1
            inputs = clip_inputs(shifted.inputs, self._u_floor, self._u_limit)
            fallback = Fallback.SHIFTED_PLAN
            return self._result(start, inputs, shifted.states, status, math.nan, fallback)
        self._forget()  # the sent plans stay: the brake plan is recorded as sent too
        return self._brake(x, start, status)

    def _brake(self, x: FloatArray, start: float, status: str) -> ControlResult:
        n = self.config.horizon
        hold = np.where(np.isfinite(x), x, 0.0)
        zeros, states = np.zeros((n, INPUT_SIZE)), np.tile(hold, (n + 1, 1))
        return self._result(start, zeros, states, status, math.nan, Fallback.BRAKE)


def make_controller(
    config: ControllerConfig,
    obstacles: Sequence[tuple[float, float, float]] = (),
    robot_radius: float = 0.0,
    moving_radii: Sequence[float] = (),
) -> Controller:
    """Build the controller ``config`` describes (OCP and solver built once).

    Args:
        config: the controller section.
        obstacles: circular obstacles [(x [m], y [m], radius [m]), ...].
        robot_radius: radius of the robot's disc [m].
        moving_radii: radii of the moving discs [m], whose predicted centres each
            :meth:`Controller.solve` takes (``moving_centres``).

    Raises:
        ConfigError: an obstacle radius or the robot radius is negative.
    """
    return Controller(config, obstacles, robot_radius, moving_radii)
