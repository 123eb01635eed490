"""One OCP builder for the unicycle (paper eq. 1 and 5), shared by every backend.

The optimal control problem, for k = 0 .. N-1:

    min  sum_k |x_k - xr_k|_Q^2 + |u_k - ur_k|_R^2  +  |x_N - xr_N|_Qf^2
         + w_s sum_k (s_k + s_k^2)                            (slack [m], if soft)
    s.t. z_{k+1} = F(z_k, u_k)                                (Euler or RK4 of eq. 1)
         |v_k| <= v_max - m_v,  |omega_k| <= omega_max - m_omega
         |p_{k+1} - o_i| - (r_i + r_robot + b + m_o) + s_k >= 0,  s_k >= 0 (s = 0 if hard)
         z_0 = z_init

The tube's margins (m_o, m_v, m_omega) are parameters of the problem, like
z_init and the reference (``b`` is the fixed clearance buffer): one build
serves the standard NMPC (zero margins) and every calibration of the tube, and
a controller can be retuned without rebuilding its solver.

``z`` is the state [px, py, theta] or, for the delay-compensated variant (paper
IV-B), the state augmented with the input the plant is running,
[px, py, theta, v_last, omega_last]: the new command lands after the nominal
delay d, so each step runs the old input for d and the new one for h - d.
The obstacle constraint of stage k is written on F(z_k, u_k) (= z_{k+1}), so
every constraint involves one stage only: this is the stage-wise structure
fatrop needs, and it constrains x_1 .. x_N (x_0 is given). The
delay-compensated variant adds, at stage 0, the same obstacle constraint on the
first state reached when the command lands only after tau_max.

The wireless-aware variant (packetized plans played by the actuator's buffer)
augments the state with the input in effect, [px, py, theta, v_in, omega_in],
and its first stage (``hold_stages`` = 1) takes two per-tick parameters: the
time ``a_0`` [s] (in [0, h]) for which its input acts, and ``c_0`` (1: it acts); the
later stages span ``plan_step`` slots of h each (:mod:`wifi_mpc_controller.plan_grid`):
one integrator step per slot, the static obstacle rows at every slot's end (the
moving discs' at the stage's end).
``z_init`` is the state predicted at the plan's effect time t_e (the previous
plans played up to it); the plan starts at the slot of t_e, so stage 0 acts
from t_e to that slot's end and the later stages for h. With ``slew_limit`` =
(dv, domega) every stage adds |u_k - u_in| <= (dv, domega) (u_in = the carried
input: at stage 0 the input in effect, so the jump at the switch is limited
too), as two two-sided rows.

Moving discs (``moving_clearance``): one more row per disc per stage on the same
position, whose centre at the stage's end is a parameter (after the reference, before
the hold parameters and the tightening, which stays the vector's tail).

The two transcriptions of the problem (multiple and single shooting) are in
:mod:`wifi_mpc_controller.transcription`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from wifi_mpc_controller.config import ControllerConfig
from wifi_mpc_controller.margins import Margins

FloatArray = NDArray[np.float64]

STATE_SIZE = 3
INPUT_SIZE = 2
TIGHTENING_SIZE = 3
"""Parameters [m_o [m], m_v [m/s], m_omega [rad/s]] at the end of the parameter vector."""
HOLD_SIZE = 2
"""Per-tick parameters of each hold stage: [acting time a_k [s], acts c_k [0/1]]."""
_DISTANCE_EPS = 1e-9  # [m^2] keeps the distance smooth at an obstacle's centre


def unicycle_rhs(state: ca.SX, control: ca.SX) -> ca.SX:
    """Paper eq. (1): d/dt [px, py, theta] = B(theta) [v, omega]."""
    return ca.vertcat(control[0] * ca.cos(state[2]), control[0] * ca.sin(state[2]), control[1])


def integrate(state: ca.SX, control: ca.SX, duration: float, integrator: str) -> ca.SX:
    """One step of length ``duration`` [s] with constant input: Euler or classical RK4."""
    if duration == 0.0:
        return state
    return integrate_for(state, control, duration, integrator)


def integrate_for(state: ca.SX, control: ca.SX, duration: ca.SX | float, integrator: str) -> ca.SX:
    """:func:`integrate` over a ``duration`` [s] that may be symbolic (a parameter of the OCP)."""
    if integrator == "euler":
        return state + duration * unicycle_rhs(state, control)
    k1 = unicycle_rhs(state, control)
    k2 = unicycle_rhs(state + 0.5 * duration * k1, control)
    k3 = unicycle_rhs(state + 0.5 * duration * k2, control)
    k4 = unicycle_rhs(state + duration * k3, control)
    return state + duration / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def matrix_square_root(matrix: FloatArray) -> FloatArray:
    """S with S^T S = matrix, for a symmetric PSD matrix (eigen-decomposition)."""
    values, vectors = np.linalg.eigh(matrix)
    root: FloatArray = (vectors * np.sqrt(np.clip(values, 0.0, None))) @ vectors.T
    return root


@dataclass(frozen=True)
class ObstacleSet:
    """Circular obstacles as arrays: centres (n, 2) [m] and clearance radii (n,) [m].

    The clearance radius is obstacle radius + robot radius + clearance buffer;
    the tube's obstacle margin comes on top, as a parameter of the OCP.
    """

    centres: FloatArray
    clearance: FloatArray

    @property
    def count(self) -> int:
        """Number of obstacles."""
        return int(self.centres.shape[0])


def make_obstacle_set(
    obstacles: Sequence[tuple[float, float, float]], robot_radius: float, buffer: float
) -> ObstacleSet:
    """Build the array form of ``obstacles`` = [(x, y, r), ...] [m] (``buffer`` [m] added)."""
    data = np.asarray(list(obstacles), dtype=float).reshape(-1, 3)
    return ObstacleSet(centres=data[:, :2].copy(), clearance=data[:, 2] + robot_radius + buffer)


class StageModel:
    """The symbolic stage functions of the OCP (built once per controller).

    Nothing here depends on the tube's margins (they are parameters), so the
    model is shared by every configuration with the same
    :func:`~wifi_mpc_controller.config.structure_key`.
    """

    def __init__(
        self,
        config: ControllerConfig,
        obstacles: ObstacleSet,
        moving_clearance: Sequence[float] = (),
    ) -> None:
        self.config = config
        self.obstacles = obstacles
        # moving discs: clearance radii (radius + robot + buffer) [m]; their centres at
        # t_k + (k+1) h are parameters of stage k (none: the static problem, unchanged)
        self.moving_clearance = np.asarray(list(moving_clearance), dtype=float)
        self.moving_count = int(self.moving_clearance.size)
        self.horizon = config.horizon
        self.delay_compensated = config.variant == "delay_compensated"
        self.wireless = config.variant == "wireless_aware"
        self.augmented = self.delay_compensated or self.wireless
        self.hold_stages = config.hold_stages
        self.slew = config.slew_limit if self.augmented else None
        self.nz = STATE_SIZE + (INPUT_SIZE if self.augmented else 0)
        self.nu = INPUT_SIZE
        # one slack per stage, shared by that stage's obstacle rows (an L-infinity exact
        # penalty: as exact as one slack per row, with fewer variables)
        discs = obstacles.count + self.moving_count
        self.ns = 1 if config.obstacle_slack_weight > 0.0 and discs > 0 else 0
        self.guard_active = (
            self.delay_compensated
            and obstacles.count > 0
            and config.tau_max > config.nominal_delay
            and config.tau_max < config.dt
        )
        z = ca.SX.sym("z", self.nz)
        u = ca.SX.sym("u", self.nu)
        s = ca.SX.sym("s", self.ns)
        margin = ca.SX.sym("obstacle_margin")
        z_next, inner = (
            self._slots(z, u) if self.wireless else (self._step(z, u, config.nominal_delay), [])
        )
        self.step = ca.Function("step", [z, u], [z_next])
        self.obstacle_count = obstacles.count
        # a stage of m slots: its static obstacle rows at every slot's end (the plant can
        # be at any of them when the next plan lands), the last one z_next's
        static = [self._clearance(position, s, margin) for position in inner]
        static.append(self._clearance(z_next[:2], s, margin))
        clearance = ca.vertcat(*static, self._slew_rows(z, u))
        self.stage_constraint = ca.Function("stage_constraint", [z, u, s, margin], [clearance])
        hold = ca.SX.sym("hold", HOLD_SIZE)
        acting = integrate_for(z[:STATE_SIZE], u, hold[0], config.integrator)
        carried = hold[1] * u + (1 - hold[1]) * z[STATE_SIZE:] if self.augmented else u
        held_next = ca.vertcat(acting, carried) if self.augmented else acting
        self.hold_step = ca.Function("hold_step", [z, u, hold], [held_next])
        held_rows = ca.vertcat(self._clearance(held_next[:2], s, margin), self._slew_rows(z, u))
        self.hold_constraint = ca.Function("hold_constraint", [z, u, s, margin, hold], [held_rows])
        if self.guard_active:
            guard_next = self._step(z, u, config.tau_max)
            guard = ca.vertcat(clearance, self._clearance(guard_next[:2], s, margin))
        else:
            guard = clearance
        self.first_stage_constraint = ca.Function(
            "first_stage_constraint", [z, u, s, margin], [guard]
        )
        if self.moving_count:
            centres = ca.SX.sym("moving_centres", 2 * self.moving_count)
            self.moving_constraint = ca.Function(
                "moving_constraint",
                [z, u, s, margin, centres],
                [self._moving_clearance(z_next[:2], s, margin, centres)],
            )
            self.moving_hold_constraint = ca.Function(
                "moving_hold_constraint",
                [z, u, s, margin, hold, centres],
                [self._moving_clearance(held_next[:2], s, margin, centres)],
            )

    def _moving_clearance(
        self, position: ca.SX, slack: ca.SX, margin: ca.SX, centres: ca.SX
    ) -> ca.SX:
        rows = []
        for i in range(self.moving_count):
            offset = position - centres[2 * i : 2 * i + 2]
            distance = ca.sqrt(ca.sumsqr(offset) + _DISTANCE_EPS)
            row = distance - (float(self.moving_clearance[i]) + margin)
            if self.ns:
                row = row + slack[0]
            rows.append(row)
        return ca.vertcat(*rows)

    def _slots(self, z: ca.SX, u: ca.SX) -> tuple[ca.SX, list[ca.SX]]:
        """A wireless-aware stage after the hold stage: ``plan_step`` slots of h (one
        integrator step each); z_next and the positions at the inner slots' ends."""
        state, inner = z[:STATE_SIZE], []
        for slot in range(self.config.plan_step):
            if slot:
                inner.append(state[:2])
            state = integrate(state, u, self.config.dt, self.config.integrator)
        return ca.vertcat(state, u), inner

    def _step(self, z: ca.SX, u: ca.SX, delay: float) -> ca.SX:
        dt = self.config.dt
        integrator = self.config.integrator
        if self.wireless:
            return self._slots(z, u)[0]
        if not self.delay_compensated:
            return integrate(z, u, dt, integrator)
        hold = min(delay, dt)  # a delay of a step or more: the new input acts next step
        held = integrate(z[:STATE_SIZE], z[STATE_SIZE:], hold, integrator)
        return ca.vertcat(integrate(held, u, dt - hold, integrator), u)

    def _slew_rows(self, z: ca.SX, u: ca.SX) -> ca.SX:
        """u - u_in, bounded by [-slew_limit, slew_limit] (:meth:`stage_bounds`)."""
        if self.slew is None:
            return ca.SX(0, 1)
        return u - z[STATE_SIZE:]

    def _clearance(self, position: ca.SX, slack: ca.SX, margin: ca.SX) -> ca.SX:
        rows = []
        for i in range(self.obstacles.count):
            offset = position - ca.DM(self.obstacles.centres[i])
            distance = ca.sqrt(ca.sumsqr(offset) + _DISTANCE_EPS)
            row = distance - (float(self.obstacles.clearance[i]) + margin)
            if self.ns:
                row = row + slack[0]
            rows.append(row)
        return ca.vertcat(*rows) if rows else ca.SX(0, 1)

    def rollout(self, z_init: FloatArray, inputs: FloatArray, hold: FloatArray) -> FloatArray:
        """The states (N+1, nz) of ``inputs`` (N, 2) from ``z_init``, numerically: the hold
        stages with their [a_k, c_k] from ``hold`` (flat), the others a full step."""
        rows = [np.asarray(z_init, dtype=float)]
        for k, u in enumerate(inputs):
            if k < self.hold_stages:
                step = self.hold_step(rows[-1], u, hold[HOLD_SIZE * k : HOLD_SIZE * (k + 1)])
            else:
                step = self.step(rows[-1], u)
            rows.append(np.asarray(step, dtype=float).ravel())
        return np.vstack(rows)

    # ---- bounds -------------------------------------------------------------
    def input_limits(self) -> FloatArray:
        """The untightened input limits [v_max m/s, omega_max rad/s]."""
        return np.array([self.config.v_max, self.config.omega_max])

    def input_bounds(self, margins: Margins) -> tuple[FloatArray, FloatArray]:
        """Input box (lower, upper) tightened by ``margins``, each (2,) [m/s, rad/s]."""
        upper = self.input_limits() - np.array([margins.v, margins.omega])
        return -upper, upper

    # ---- cost ---------------------------------------------------------------
    def stage_residual(self, z: ca.SX, u: ca.SX, x_ref: ca.SX, u_ref: ca.SX) -> ca.SX:
        """Least-squares residual of one stage (its square norm is the stage cost)."""
        q_root = matrix_square_root(np.array(self.config.Q))
        r_root = matrix_square_root(np.array(self.config.R))
        u_error = u - u_ref if self.config.input_cost == "deviation" else u
        return ca.vertcat(ca.DM(q_root) @ (z[:STATE_SIZE] - x_ref), ca.DM(r_root) @ u_error)

    def residual_at(
        self, stage: int, z: ca.SX, u: ca.SX, x_ref: ca.SX, u_ref: ca.SX, p: ca.SX
    ) -> ca.SX:
        """Stage residual (times sqrt(plan_step) after the hold stage: the cost of a stage
        of m slots approximates that of m one-slot stages); a hold stage splits its input
        weight by its acting share
        w = a_k / h: sqrt(w) R (u - u_ref) while it acts, sqrt(1 - w) R (u - u_in) for the
        rest of its slot (an input that never acts stays at the input in effect, so an
        early or late effect changes little)."""
        if stage >= self.hold_stages:
            residual = self.stage_residual(z, u, x_ref, u_ref)
            step = self.config.plan_step  # a stage of m slots weighs as m stages of one
            return residual if step == 1 else math.sqrt(step) * residual
        share = self.hold_parameters(p)[stage][0] / self.config.dt
        r_root = ca.DM(matrix_square_root(np.array(self.config.R)))
        q_root = ca.DM(matrix_square_root(np.array(self.config.Q)))
        u_error = u - u_ref if self.config.input_cost == "deviation" else u
        return ca.vertcat(
            q_root @ (z[:STATE_SIZE] - x_ref),
            ca.sqrt(share) * (r_root @ u_error),
            ca.sqrt(1.0 - share) * (r_root @ (u - z[STATE_SIZE:])),
        )

    def terminal_residual(self, z: ca.SX, x_ref: ca.SX) -> ca.SX:
        """Least-squares residual of the terminal cost."""
        root = matrix_square_root(np.array(self.config.terminal_weight))
        return ca.DM(root) @ (z[:STATE_SIZE] - x_ref)

    def slack_cost(self, s: ca.SX) -> ca.SX:
        """Exact L1 plus quadratic penalty of the slacks."""
        if not self.ns:
            return ca.SX(0)
        weight = self.config.obstacle_slack_weight
        return weight * (ca.sum1(s) + ca.sumsqr(s))

    def parameter_size(self) -> int:
        """Length of the parameter vector.

        [z_init, x_ref (N+1)x3, u_ref Nx2, (moving centres N x M x 2), hold
        (hold_stages x 2), m_o, m_v, m_omega].
        """
        return (
            self.nz
            + (self.horizon + 1) * STATE_SIZE
            + self.horizon * INPUT_SIZE
            + self.moving_parameter_size()
            + self.hold_stages * HOLD_SIZE
            + TIGHTENING_SIZE
        )

    def moving_parameter_size(self) -> int:
        """Entries of the moving discs' centres in the parameter vector (N x M x 2)."""
        return self.horizon * self.moving_count * 2

    def stage_centres(self, p: ca.SX, stage: int) -> ca.SX | None:
        """The moving discs' centres of ``stage`` in ``p`` (None without moving discs)."""
        if not self.moving_count:
            return None
        start = self.nz + (self.horizon + 1) * STATE_SIZE + self.horizon * INPUT_SIZE
        width = 2 * self.moving_count
        return p[start + stage * width : start + (stage + 1) * width]

    def hold_parameters(self, p: ca.SX) -> list[ca.SX]:
        """[a_k, c_k] of each hold stage (views of the parameter vector, after the moving
        discs' centres and before the tightening)."""
        end = int(p.shape[0]) - TIGHTENING_SIZE
        start = end - self.hold_stages * HOLD_SIZE
        return [
            p[start + HOLD_SIZE * k : start + HOLD_SIZE * (k + 1)] for k in range(self.hold_stages)
        ]

    def dynamics_at(self, stage: int, z: ca.SX, u: ca.SX, p: ca.SX) -> ca.SX:
        """z_{k+1} of ``stage`` (a hold stage reads its acting time from ``p``)."""
        if stage < self.hold_stages:
            return self.hold_step(z, u, self.hold_parameters(p)[stage])
        return self.step(z, u)

    @staticmethod
    def tightening_parameters(margins: Margins) -> FloatArray:
        """The last entries of the parameter vector: [m_o [m], m_v [m/s], m_omega [rad/s]]."""
        return np.array([margins.obstacle, margins.v, margins.omega])

    def split_parameters(self, p: ca.SX) -> tuple[ca.SX, list[ca.SX], list[ca.SX], ca.SX]:
        """(z_init, [x_ref_k], [u_ref_k], [m_o, m_v, m_omega]) views of the parameter vector."""
        z_init = p[: self.nz]
        offset = self.nz
        x_refs = []
        for _ in range(self.horizon + 1):
            x_refs.append(p[offset : offset + STATE_SIZE])
            offset += STATE_SIZE
        u_refs = []
        for _ in range(self.horizon):
            u_refs.append(p[offset : offset + INPUT_SIZE])
            offset += INPUT_SIZE
        # the tightening is the vector's tail (moving centres and hold stages before it)
        size = self.parameter_size()
        return z_init, x_refs, u_refs, p[size - TIGHTENING_SIZE : size]

    def stage_bounds(self, stage: int) -> tuple[list[float], list[float]]:
        """Lower and upper bounds of ``stage``'s rows: obstacle rows >= 0, slew rows in
        [-slew_limit, slew_limit]."""
        count = self.stage_constraint_size(stage)
        lower, upper = [0.0] * count, [np.inf] * count
        if self.slew is not None:
            start = self._static_rows(stage)  # the slew rows follow the static obstacle rows
            for i, limit in enumerate(self.slew):
                lower[start + i], upper[start + i] = -limit, limit
        return lower, upper

    def stage_constraint_size(self, stage: int) -> int:
        """Number of rows of ``stage``: static obstacles, slew, (guard), moving discs."""
        slew = 0 if self.slew is None else INPUT_SIZE
        if stage == 0 and self.guard_active:
            return 2 * self.obstacle_count + slew + self.moving_count
        return self._static_rows(stage) + slew + self.moving_count

    def _static_rows(self, stage: int) -> int:
        """Static obstacle rows of ``stage``: one set per slot it spans (``plan_step``
        after the hold stage of wireless_aware, else one)."""
        slots = self.config.plan_step if stage >= self.hold_stages else 1
        return self.obstacle_count * slots

    def constraint_at(
        self, stage: int, z: ca.SX, u: ca.SX, s: ca.SX, margin: ca.SX, p: ca.SX | None = None
    ) -> ca.SX:
        """Rows of ``stage`` (>= 0 when satisfied; slew rows within their bounds), obstacle
        margin ``margin`` [m]; ``p`` (the parameter vector) gives the hold stages' acting
        times and the moving discs' centres (:meth:`stage_centres`), so both need it."""
        if (stage < self.hold_stages or self.moving_count) and p is None:
            raise ValueError("constraint_at: hold stages and moving discs need the parameters")
        centres = None if p is None else self.stage_centres(p, stage)
        if stage < self.hold_stages:
            assert p is not None
            hold = self.hold_parameters(p)[stage]
            rows = self.hold_constraint(z, u, s, margin, hold)
            if centres is not None:
                rows = ca.vertcat(rows, self.moving_hold_constraint(z, u, s, margin, hold, centres))
            return rows
        function = self.first_stage_constraint if stage == 0 else self.stage_constraint
        rows = function(z, u, s, margin)
        if centres is not None:
            rows = ca.vertcat(rows, self.moving_constraint(z, u, s, margin, centres))
        return rows
