"""The controller object the node and the batch experiments call each tick.

    controller = make_controller(config, obstacles=[(x, y, r), ...], robot_radius=r)
    result = controller.solve(state, reference_states, reference_inputs, u_prev)

The OCP and its solver are built once (in :func:`make_controller`); every call
warm-starts from the shifted previous solution. A solver failure never leaves
the robot without a command: the controller falls back to the shifted previous
plan (while it lasts), else brakes, and says so in ``ControlResult.fallback``.
A non-finite state or reference also brakes, with a flagged result, instead of
raising.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wifi_mpc_controller.backends import Backend, Plan, make_backend
from wifi_mpc_controller.config import ControllerConfig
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

FALLBACK_NONE = ""
FALLBACK_SHIFTED = "shifted_plan"
FALLBACK_BRAKE = "brake"


class ControllerInputError(WifiNmpcError, ValueError):
    """An argument of :meth:`Controller.solve` has the wrong shape."""


@dataclass(frozen=True)
class ControlResult:
    """Outcome of one controller call.

    Attributes:
        u: command to send now [v m/s, omega rad/s], shape (2,).
        success: the solver converged (False on every fallback).
        status: solver status text (or ``invalid_input``).
        fallback: "" (none), "shifted_plan" or "brake".
        cost: optimal cost of the solved problem (NaN on fallback).
        solve_time: wall time of the whole call [s].
        predicted_states: (N+1, 3) [px m, py m, theta rad] of the plan in use.
        predicted_inputs: (N, 2) [m/s, rad/s] of the plan in use.
        margins: tightening used: "obstacle" [m], "v" [m/s], "omega" [rad/s].
    """

    u: FloatArray
    success: bool
    status: str
    fallback: str
    cost: float
    solve_time: float
    predicted_states: FloatArray
    predicted_inputs: FloatArray
    margins: dict[str, float] = field(default_factory=dict)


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
    ) -> None:
        self.config = config
        self.obstacles = _validate_obstacles(obstacles, float(robot_radius))
        self.robot_radius = float(robot_radius)
        self.margins: Margins = tube_margins(config)
        obstacle_set = make_obstacle_set(
            self.obstacles, self.robot_radius, self.margins.obstacle + config.clearance_buffer
        )
        self.model = StageModel(config, obstacle_set, self.margins)
        self.backend: Backend = make_backend(self.model)
        self._plan: Plan | None = None
        self._plan_age = 0
        self._u_limit = np.array([config.v_max, config.omega_max])

    @property
    def horizon(self) -> int:
        """Prediction horizon N [steps]."""
        return self.config.horizon

    def reset(self) -> None:
        """Forget the previous plan and the solver's warm-start data (next call starts cold)."""
        self._plan = None
        self._plan_age = 0
        self.backend.reset()

    # ---- per-tick call -----------------------------------------------------
    def solve(
        self,
        state: ArrayLike,
        reference_states: ArrayLike,
        reference_inputs: ArrayLike,
        u_prev: ArrayLike,
    ) -> ControlResult:
        """Compute the command for ``state`` [px, py, theta].

        Args:
            state: (3,) measured state [m, m, rad].
            reference_states: (N+1, 3) reference over the horizon, first row at now.
            reference_inputs: (N, 2) feed-forward inputs [m/s, rad/s].
            u_prev: (2,) the last command sent [m/s, rad/s].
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
        z_init = np.concatenate([x, u_last]) if self.model.delay_compensated else x
        parameters = np.concatenate([z_init, x_ref.ravel(), u_ref.ravel()])
        guess = self._warm_start(z_init, x_ref, u_ref)
        try:
            outcome = self.backend.solve(parameters, guess)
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
                fallback=FALLBACK_NONE,
                cost=outcome.cost,
                solve_time=time.perf_counter() - start,
                predicted_states=plan.states[:, :STATE_SIZE].copy(),
                predicted_inputs=plan.inputs.copy(),
                margins=self.margins.to_dict(),
            )
        return self._fall_back(x, start, outcome.status)

    # ---- warm start and fallbacks -----------------------------------------
    def _shifted(self, plan: Plan) -> Plan:
        states = np.vstack([plan.states[1:], plan.states[-1:]])
        inputs = np.vstack([plan.inputs[1:], plan.inputs[-1:]])
        slacks = np.vstack([plan.slacks[1:], plan.slacks[-1:]])
        return Plan(states=states, inputs=inputs, slacks=slacks)

    def _warm_start(self, z_init: FloatArray, x_ref: FloatArray, u_ref: FloatArray) -> Plan:
        lower, upper = self.model.input_bounds()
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
                fallback=FALLBACK_SHIFTED,
                cost=float("nan"),
                solve_time=time.perf_counter() - start,
                predicted_states=shifted.states[:, :STATE_SIZE].copy(),
                predicted_inputs=shifted.inputs.copy(),
                margins=self.margins.to_dict(),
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
            fallback=FALLBACK_BRAKE,
            cost=float("nan"),
            solve_time=time.perf_counter() - start,
            predicted_states=np.tile(hold, (n + 1, 1)),
            predicted_inputs=np.zeros((n, INPUT_SIZE)),
            margins=self.margins.to_dict(),
        )


def make_controller(
    config: ControllerConfig,
    obstacles: Sequence[tuple[float, float, float]] = (),
    robot_radius: float = 0.0,
) -> Controller:
    """Build the controller ``config`` describes (OCP and solver built once).

    Args:
        config: the controller section.
        obstacles: circular obstacles [(x [m], y [m], radius [m]), ...].
        robot_radius: radius of the robot's disc [m].

    Raises:
        ConfigError: an obstacle radius or the robot radius is negative.
    """
    return Controller(config, obstacles, robot_radius)
