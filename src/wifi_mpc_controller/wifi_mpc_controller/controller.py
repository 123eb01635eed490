"""The controller object the node and the batch experiments call each tick.

    controller = make_controller(config, obstacles=[(x, y, r), ...], robot_radius=r)
    result = controller.solve(state, reference_states, reference_inputs, u_prev)

The OCP and its solver are built once (in :func:`make_controller`); every call
warm-starts from the shifted previous solution. A solver failure never leaves
the robot without a command: the controller falls back to the shifted previous
plan (while it lasts), else brakes, and says so in ``ControlResult.fallback``.
A non-finite state or reference also brakes, with a flagged result, instead of
raising.

Obstacles on the reference (the deadlock remedy). The scenarios' obstacles sit
on the time-indexed path, so with (near-)hard obstacle constraints the tracking
OCP has a local minimum in front of each one: the robot parks on the constraint
boundary facing the disc while the reference runs on through it. There the plan
stands still (v = 0 along the horizon), and the unicycle linearised at rest is
not controllable (d position / d omega = 0), so neither an RTI step nor IPOPT
from that warm start sees any gain in turning. Re-seeding alone (below) does not
remove it: with the reference behind the obstacle, waiting is a true local
minimum of the 1 s horizon problem (IPOPT re-seeded from moving guesses still
waits ~8 steps per obstacle). Two remedies, each a config option:

* ``reference_detour`` (default on): the reference points of the horizon that lie
  inside an obstacle's clearance disc inflated by ``detour_margin`` are pushed
  sideways, along the reference's normal, to that disc's boundary; their
  headings become the pushed path's direction. The side is chosen once per
  obstacle pass, as the side of the reference line (through the point nearest
  the obstacle) the robot is on, and kept while the horizon's reference is in
  the disc, so the plan cannot flip sides. The OCP's constraints are unchanged
  (still hard); only its target is the nearest collision-free path, so the cost
  no longer pulls the robot into the disc. The margin makes the detour start
  before the robot meets the constraint (at margin 0 it still meets it head on
  and parks). RMSE is still measured against the original reference.
* ``stall_speed`` (> 0 on): if the warm start is stalled (every planned speed
  below it while the reference moves faster), the controller also solves from a
  moving seed (pure pursuit of the, possibly detoured, reference, rolled out
  through the model: v > 0, controllable) and keeps the lower-cost answer.
  Both run on every backend.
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
from wifi_mpc_controller.margins import Margins, tube_margins
from wifi_mpc_controller.ocp import (
    INPUT_SIZE,
    STATE_SIZE,
    StageModel,
    make_obstacle_set,
)
from wifi_nmpc_common.errors import ConfigError, WifiNmpcError

FloatArray = NDArray[np.float64]

_TWO_PI = 2.0 * math.pi

RESEED_ITERATIONS = 5
"""Least SQP iterations (RTI backend) from a re-seed: its answer is compared by cost with
the stalled warm start's, which has had many ticks to converge."""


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
        predicted_inputs: (N, 2) [m/s, rad/s] of the plan in use.
        margins: tightening used: "obstacle" [m], "v" [m/s], "omega" [rad/s].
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


class SolvingController(Protocol):
    """What a closed loop needs of a controller (:class:`Controller` is one)."""

    def solve(
        self,
        state: FloatArray,
        reference_states: FloatArray,
        reference_inputs: FloatArray,
        u_prev: FloatArray,
        moving_centres: FloatArray | None = None,
    ) -> ControlResult:
        """One control step (``moving_centres``: (N, M, 2) predicted moving discs [m])."""

    def reset(self) -> None:
        """Forget the warm start."""


def _validate_obstacles(
    obstacles: Sequence[tuple[float, float, float]], robot_radius: float
) -> list[tuple[float, float, float]]:
    checked = []
    for i, obstacle in enumerate(obstacles):
        if len(obstacle) != 3:
            raise ConfigError(f"obstacles[{i}]", "must be (x [m], y [m], radius [m])")
        x, y, radius = (float(value) for value in obstacle)
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ConfigError(f"obstacles[{i}]", "centre must be finite")
        if not math.isfinite(radius) or radius < 0.0:
            raise ConfigError(f"obstacles[{i}].radius", f"must be in [0, inf), got {radius:g}")
        checked.append((x, y, radius))
    if not math.isfinite(robot_radius) or robot_radius < 0.0:
        raise ConfigError("robot_radius", f"must be in [0, inf), got {robot_radius:g}")
    return checked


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
        self.obstacles = _validate_obstacles(obstacles, float(robot_radius))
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
        self._detour_sides: dict[int, float] = {}
        self._rollout = self.model.step.mapaccum(config.horizon)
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

    def retune(self, config: ControllerConfig, reset: bool = True) -> None:
        """Switch to ``config`` without rebuilding the solver, and reset (unless not ``reset``).

        Allowed when ``config`` has this controller's OCP structure (the same
        :func:`~wifi_mpc_controller.config.structure_key`): it may differ in the
        tube's figures (``variant`` nmpc/tube, ``delta_p99``, ``tightening``, and
        for those variants ``nominal_delay``/``tau_max``), which only move the
        margins, i.e. the OCP's parameters. The result is the same as a new
        controller built for ``config``. With ``reset=False`` the previous plan stays
        the warm start (the online adaptation: the margins move a little, the plan
        is still close).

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
        if reset:
            self.reset()

    def reset(self) -> None:
        """Forget the previous plan and the solver's warm-start data (next call starts cold)."""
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
    ) -> ControlResult:
        """Compute the command for ``state`` [px, py, theta].

        Args:
            state: (3,) measured state [m, m, rad].
            reference_states: (N+1, 3) reference over the horizon, first row at now.
            reference_inputs: (N, 2) feed-forward inputs [m/s, rad/s].
            u_prev: (2,) the last command sent [m/s, rad/s].
            moving_centres: (N, M, 2) predicted centres of the M moving discs at
                ``t + (k+1) h``, k = 0..N-1 [m] (required when built with moving discs).
        """
        start = time.perf_counter()
        n = self.config.horizon
        x = _array("state", state, (STATE_SIZE,))
        x_ref = _array("reference_states", reference_states, (n + 1, STATE_SIZE)).copy()
        u_ref = _array("reference_inputs", reference_inputs, (n, INPUT_SIZE))
        u_last = _array("u_prev", u_prev, (INPUT_SIZE,))
        if not np.isfinite(x.sum() + x_ref.sum() + u_ref.sum() + u_last.sum()):
            self.reset()
            return self._brake(x, start, "invalid_input: non-finite state, reference or u_prev")
        # headings: make the reference continuous and within pi of the measured heading
        headings = x_ref[:, 2]
        jumps = np.diff(headings)
        headings[1:] -= _TWO_PI * np.cumsum(np.round(jumps / _TWO_PI))
        headings += _TWO_PI * round((x[2] - headings[0]) / _TWO_PI)
        if self.config.reference_detour and self.model.obstacles.count:
            x_ref = self._detoured(x, x_ref)
        z_init = np.concatenate([x, u_last]) if self.model.delay_compensated else x
        centres = self._no_centres
        if self.model.moving_count:
            shape = (n, self.model.moving_count, 2)
            given = np.full(shape, np.nan) if moving_centres is None else moving_centres
            centres = _array("moving_centres", given, shape).ravel()
            if not np.isfinite(centres.sum()):
                self.reset()
                return self._brake(x, start, "invalid_input: non-finite moving obstacle centres")
        parameters = np.concatenate(
            [z_init, x_ref.ravel(), u_ref.ravel(), centres, self._tightening]
        )
        guess = self._warm_start(z_init, x_ref, u_ref)
        try:
            outcome = self._solve_from(parameters, guess, z_init, x_ref, u_ref)
        except RuntimeError as error:  # CasADi reports evaluation errors as RuntimeError
            self.backend.reset()
            first_line = str(error).strip().splitlines()[0] if str(error).strip() else ""
            return self._fall_back(x, start, f"solver_error: {first_line}")
        plan = outcome.plan
        finite = bool(np.all(np.isfinite(plan.inputs)) and np.all(np.isfinite(plan.states)))
        if outcome.success and finite:
            self._plan = plan
            self._plan_age = 0
            u = np.clip(plan.inputs[0], -self._u_limit, self._u_limit)
            return ControlResult(
                u=u,
                success=True,
                status=outcome.status,
                fallback=Fallback.NONE,
                cost=outcome.cost,
                predicted_states=plan.states[:, :STATE_SIZE].copy(),
                predicted_inputs=plan.inputs.copy(),
                margins=self.margins.to_dict(),
                # last: the call's own work (copies, margins) is inside the time
                solve_time=time.perf_counter() - start,
            )
        return self._fall_back(x, start, outcome.status)

    # ---- warm start, stall re-seeding and fallbacks -------------------------
    def _stalled(self, guess: Plan, u_ref: FloatArray) -> bool:
        """The warm start stands still while the reference moves (see module docstring)."""
        speed = self.config.stall_speed
        if speed <= 0.0 or self._plan is None:
            return False
        plan_speed = float(np.max(np.abs(guess.inputs[:, 0])))
        reference_speed = float(np.max(np.abs(u_ref[:, 0])))
        return plan_speed < speed < reference_speed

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
        dt = self.config.dt
        n = self.config.horizon
        inputs = np.zeros((n, INPUT_SIZE))
        px, py, theta = (float(value) for value in z_init[:STATE_SIZE])
        for k in range(n):
            dx, dy = float(targets[k, 0]) - px, float(targets[k, 1]) - py
            error = (math.atan2(dy, dx) - theta + math.pi) % _TWO_PI - math.pi
            omega = min(max(error / dt, float(lower[1])), float(upper[1]))
            speed = math.hypot(dx, dy) / dt * max(math.cos(error), 0.0)
            v = min(speed, float(upper[0]))
            inputs[k] = (v, omega)
            if abs(omega) < 1e-9:
                px += v * dt * math.cos(theta)
                py += v * dt * math.sin(theta)
            else:
                turned = theta + omega * dt
                px += v / omega * (math.sin(turned) - math.sin(theta))
                py -= v / omega * (math.cos(turned) - math.cos(theta))
                theta = turned
        trajectory = np.asarray(self._rollout(z_init, inputs.T), dtype=float).T
        states = np.vstack([z_init, trajectory])
        slacks = np.zeros((n, self.model.ns))
        return Plan(states=states, inputs=inputs, slacks=slacks)

    def _detoured(self, x: FloatArray, x_ref: FloatArray) -> FloatArray:
        """``x_ref`` with rows 1..N pushed round the obstacles (see the module docstring).

        Plain Python on N x M scalars: for N = 10 rows and a few obstacles this is several
        times faster than the same arithmetic on small numpy arrays.
        """
        rows = x_ref[1:].tolist()
        moved = [False] * len(rows)
        margin = self.config.detour_margin
        for index, (cx, cy, clearance) in enumerate(self._obstacle_rows):
            radius = clearance + margin
            radius_squared = radius * radius
            inside = [
                k
                for k, (px, py, _heading) in enumerate(rows)
                if (px - cx) * (px - cx) + (py - cy) * (py - cy) < radius_squared
            ]
            if not inside:
                self._detour_sides.pop(index, None)
                continue
            side = self._detour_sides.get(index)
            if side is None:
                nearest = min(inside, key=lambda k: (rows[k][0] - cx) ** 2 + (rows[k][1] - cy) ** 2)
                heading = rows[nearest][2]
                lateral = -math.sin(heading) * (x[0] - cx) + math.cos(heading) * (x[1] - cy)
                side = -1.0 if lateral < 0.0 else 1.0
                self._detour_sides[index] = side
            for k in inside:
                px, py, heading = rows[k]
                nx, ny = -side * math.sin(heading), side * math.cos(heading)
                ox, oy = px - cx, py - cy
                along = ox * nx + oy * ny
                # smallest t >= 0 with |offset + t n| = radius
                shift = -along + math.sqrt(
                    max(along * along - ox * ox - oy * oy + radius_squared, 0.0)
                )
                rows[k][0] = px + shift * nx
                rows[k][1] = py + shift * ny
                moved[k] = True
        if not any(moved):
            return x_ref
        previous_x, previous_y = float(x_ref[0, 0]), float(x_ref[0, 1])
        detoured = x_ref.copy()
        count = len(rows)
        for k, (px, py, reference_heading) in enumerate(rows):
            heading = reference_heading
            # rows whose point moved, and the row leading into a moved point
            if moved[k] or (k + 1 < count and moved[k + 1]):
                direction = math.atan2(py - previous_y, px - previous_x)
                heading += (direction - heading + math.pi) % _TWO_PI - math.pi
            detoured[k + 1] = (px, py, heading)
            previous_x, previous_y = px, py
        return detoured

    def _solve_from(
        self,
        parameters: FloatArray,
        guess: Plan,
        z_init: FloatArray,
        x_ref: FloatArray,
        u_ref: FloatArray,
    ) -> BackendOutcome:
        """Solve from the warm start; from a stalled one, also from a moving seed.

        The seed is pure pursuit of the reference (rolled out through the model). Of
        the successful answers the lower-cost one is kept (both solve the same
        problem, so their costs compare); the backend's warm-start data follow it.
        """
        if not self._stalled(guess, u_ref):
            return self.backend.solve(parameters, guess)
        before = self.backend.save_warm_start()
        warm = self.backend.solve(parameters, guess)
        warm_data = self.backend.save_warm_start()
        self.backend.restore_warm_start(before)
        seed = self._pursuit_guess(z_init, x_ref[1:, :2])
        iterations = max(self.config.rti_iterations, RESEED_ITERATIONS)
        seeded = self.backend.solve(parameters, seed, iterations=iterations)
        self.reseeds += 1
        if seeded.success and (not warm.success or seeded.cost < warm.cost):
            self.reseeds_taken += 1
            return seeded
        self.backend.restore_warm_start(warm_data)
        return warm

    def _shifted(self, plan: Plan) -> Plan:
        states = np.vstack([plan.states[1:], plan.states[-1:]])
        inputs = np.vstack([plan.inputs[1:], plan.inputs[-1:]])
        slacks = np.vstack([plan.slacks[1:], plan.slacks[-1:]])
        return Plan(states=states, inputs=inputs, slacks=slacks)

    def _warm_start(self, z_init: FloatArray, x_ref: FloatArray, u_ref: FloatArray) -> Plan:
        lower, upper = self._input_lower, self._input_upper
        if self._plan is not None:
            guess = self._shifted(self._plan)
            states = guess.states.copy()
            turns = round((z_init[2] - states[0, 2]) / (2.0 * math.pi))
            states[:, 2] += 2.0 * math.pi * turns
            states[0] = z_init
            return Plan(states=states, inputs=guess.inputs, slacks=guess.slacks)
        inputs = np.clip(u_ref, lower, upper)
        states = x_ref.copy()
        if self.model.delay_compensated:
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
            u = np.clip(shifted.inputs[0], -self._u_limit, self._u_limit)
            return ControlResult(
                u=u,
                success=False,
                status=status,
                fallback=Fallback.SHIFTED_PLAN,
                cost=float("nan"),
                predicted_states=shifted.states[:, :STATE_SIZE].copy(),
                predicted_inputs=shifted.inputs.copy(),
                margins=self.margins.to_dict(),
                # last: the call's own work (copies, margins) is inside the time
                solve_time=time.perf_counter() - start,
            )
        self.reset()
        return self._brake(x, start, status)

    def _brake(self, x: FloatArray, start: float, status: str) -> ControlResult:
        n = self.config.horizon
        hold = np.where(np.isfinite(x), x, 0.0)
        return ControlResult(
            u=np.zeros(INPUT_SIZE),
            success=False,
            status=status,
            fallback=Fallback.BRAKE,
            cost=float("nan"),
            predicted_states=np.tile(hold, (n + 1, 1)),
            predicted_inputs=np.zeros((n, INPUT_SIZE)),
            margins=self.margins.to_dict(),
            # last: the call's own work (copies, margins) is inside the time
            solve_time=time.perf_counter() - start,
        )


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
