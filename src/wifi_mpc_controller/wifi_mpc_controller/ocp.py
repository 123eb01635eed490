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
time ``a_0`` [s] (in [0, h]) for which its input acts, and ``c_0`` (1: it acts).
``z_init`` is the state predicted at the plan's effect time t_e (the previous
plans played up to it); the plan starts at the slot of t_e, so stage 0 acts
from t_e to that slot's end and the later stages for h. With ``slew_limit`` =
(dv, domega) every stage adds |u_k - u_in| <= (dv, domega) (u_in = the carried
input: at stage 0 the input in effect, so the jump at the switch is limited
too), as two two-sided rows.

Two transcriptions of the same problem:
* multiple shooting, variables ordered [z_0, u_0, s_0, z_1, u_1, s_1, ..., z_N]
  and constraints stage by stage (IPOPT, fatrop);
* single shooting (states eliminated, variables [u_0, s_0, ..., u_{N-1},
  s_{N-1}]), the condensed form the real-time iteration solves.
"""

from __future__ import annotations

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
    if integrator == "euler":
        return state + duration * unicycle_rhs(state, control)
    k1 = unicycle_rhs(state, control)
    k2 = unicycle_rhs(state + 0.5 * duration * k1, control)
    k3 = unicycle_rhs(state + 0.5 * duration * k2, control)
    k4 = unicycle_rhs(state + duration * k3, control)
    return state + duration / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def integrate_for(state: ca.SX, control: ca.SX, duration: ca.SX, integrator: str) -> ca.SX:
    """:func:`integrate` over a symbolic ``duration`` [s] (a parameter of the OCP)."""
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

    def __init__(self, config: ControllerConfig, obstacles: ObstacleSet) -> None:
        self.config = config
        self.obstacles = obstacles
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
        self.ns = 1 if config.obstacle_slack_weight > 0.0 and obstacles.count > 0 else 0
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
        z_next = self._step(z, u, config.nominal_delay)
        self.step = ca.Function("step", [z, u], [z_next])
        self.obstacle_count = obstacles.count
        clearance = ca.vertcat(self._clearance(z_next[:2], s, margin), self._slew_rows(z, u))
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

    def _step(self, z: ca.SX, u: ca.SX, delay: float) -> ca.SX:
        dt = self.config.dt
        integrator = self.config.integrator
        if self.wireless:
            return ca.vertcat(integrate(z[:STATE_SIZE], u, dt, integrator), u)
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
        """Stage residual; a hold stage splits its input weight by its acting share
        w = a_k / h: sqrt(w) R (u - u_ref) while it acts, sqrt(1 - w) R (u - u_in) for the
        rest of its slot (an input that never acts stays at the input in effect, so an
        early or late effect changes little)."""
        if stage >= self.hold_stages:
            return self.stage_residual(z, u, x_ref, u_ref)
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
        """Length of the parameter vector [z_init, x_ref (N+1)x3, u_ref Nx2, hold
        (hold_stages x 2), m_o, m_v, m_omega]."""
        return (
            self.nz
            + (self.horizon + 1) * STATE_SIZE
            + self.horizon * INPUT_SIZE
            + self.hold_stages * HOLD_SIZE
            + TIGHTENING_SIZE
        )

    def hold_parameters(self, p: ca.SX) -> list[ca.SX]:
        """[a_k, c_k] of each hold stage (views of the parameter vector)."""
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
        end = int(p.shape[0])
        return z_init, x_refs, u_refs, p[end - TIGHTENING_SIZE : end]

    def stage_bounds(self, stage: int) -> tuple[list[float], list[float]]:
        """Lower and upper bounds of ``stage``'s rows: obstacle rows >= 0, slew rows in
        [-slew_limit, slew_limit]."""
        count = self.stage_constraint_size(stage)
        lower, upper = [0.0] * count, [np.inf] * count
        if self.slew is not None:
            start = self.obstacle_count  # the slew rows follow the stage's obstacle rows
            for i, limit in enumerate(self.slew):
                lower[start + i], upper[start + i] = -limit, limit
        return lower, upper

    def stage_constraint_size(self, stage: int) -> int:
        """Number of obstacle (and slew) rows of ``stage``."""
        slew = 0 if self.slew is None else INPUT_SIZE
        if stage == 0 and self.guard_active:
            return 2 * self.obstacle_count + slew
        return self.obstacle_count + slew

    def constraint_at(
        self, stage: int, z: ca.SX, u: ca.SX, s: ca.SX, margin: ca.SX, p: ca.SX | None = None
    ) -> ca.SX:
        """Obstacle (and slew) rows of ``stage`` (>= 0 when satisfied), obstacle margin
        ``margin`` [m]; ``p`` (the parameter vector) is needed by the hold stages."""
        if stage < self.hold_stages:
            if p is None:
                raise ValueError("constraint_at: a hold stage needs the parameter vector")
            return self.hold_constraint(z, u, s, margin, self.hold_parameters(p)[stage])
        function = self.first_stage_constraint if stage == 0 else self.stage_constraint
        return function(z, u, s, margin)


@dataclass
class Transcription:
    """A transcribed NLP: variables, parameters, cost, residual, constraints and bounds.

    ``lbw``/``ubw`` hold the untightened input limits; ``input_slots`` (N, 2)
    are the positions of [v_k, omega_k] in ``w``, where the input margins of
    the parameter vector tighten them (:func:`input_margin_map`).
    """

    w: ca.SX
    p: ca.SX
    cost: ca.SX
    residual: ca.SX
    slack_cost_total: ca.SX
    g: ca.SX
    lbw: FloatArray
    ubw: FloatArray
    lbg: FloatArray
    ubg: FloatArray
    states: ca.SX  # (nz, N+1) predicted states as expressions of w and p
    input_slots: NDArray[np.int64]


def input_margin_map(problem: Transcription) -> FloatArray:
    """(len(w), 2) matrix M with lbw + M [m_v, m_omega] the tightened lower bounds."""
    size = int(problem.w.shape[0])
    mapping = np.zeros((size, INPUT_SIZE))
    for column in range(INPUT_SIZE):
        mapping[problem.input_slots[:, column], column] = 1.0
    return mapping


def multiple_shooting(model: StageModel) -> Transcription:
    """Stage-ordered multiple-shooting NLP (fatrop's structure, also used by IPOPT).

    z_0 = z_init is not a constraint row here: the solver fixes z_0 by setting its
    bounds to z_init at each call (fatrop's structure detection reads an equality
    row on z_0 as a dynamics gap).
    """
    n = model.horizon
    p = ca.SX.sym("p", model.parameter_size())
    _, x_refs, u_refs, tightening = model.split_parameters(p)
    u_high = model.input_limits()
    u_low = -u_high
    w_parts: list[ca.SX] = []
    lbw: list[float] = []
    ubw: list[float] = []
    g_parts: list[ca.SX] = []
    lbg: list[float] = []
    ubg: list[float] = []
    residuals: list[ca.SX] = []
    slack_terms: list[ca.SX] = []
    input_slots: list[list[int]] = []
    zs = [ca.SX.sym(f"z{k}", model.nz) for k in range(n + 1)]
    for k in range(n):
        u = ca.SX.sym(f"u{k}", model.nu)
        s = ca.SX.sym(f"s{k}", model.ns)
        input_slots.append([len(lbw) + model.nz + i for i in range(model.nu)])
        w_parts += [zs[k], u, s]
        lbw += [-np.inf] * model.nz + list(u_low) + [0.0] * model.ns
        ubw += [np.inf] * model.nz + list(u_high) + [np.inf] * model.ns
        # fatrop's order: the gap-closing rows of a stage first, then its path rows
        g_parts.append(zs[k + 1] - model.dynamics_at(k, zs[k], u, p))
        lbg += [0.0] * model.nz
        ubg += [0.0] * model.nz
        rows = model.stage_constraint_size(k)
        if rows:
            g_parts.append(model.constraint_at(k, zs[k], u, s, tightening[0], p))
            lower, upper = model.stage_bounds(k)
            lbg += lower
            ubg += upper
        residuals.append(model.residual_at(k, zs[k], u, x_refs[k], u_refs[k], p))
        slack_terms.append(model.slack_cost(s))
    w_parts.append(zs[n])
    lbw += [-np.inf] * model.nz
    ubw += [np.inf] * model.nz
    residuals.append(model.terminal_residual(zs[n], x_refs[n]))
    residual = ca.vertcat(*residuals)
    slack_cost_total = ca.sum1(ca.vertcat(*slack_terms)) if slack_terms else ca.SX(0)
    return Transcription(
        w=ca.vertcat(*w_parts),
        p=p,
        cost=ca.sumsqr(residual) + slack_cost_total,
        residual=residual,
        slack_cost_total=slack_cost_total,
        g=ca.vertcat(*g_parts),
        lbw=np.array(lbw),
        ubw=np.array(ubw),
        lbg=np.array(lbg),
        ubg=np.array(ubg),
        states=ca.horzcat(*zs),
        input_slots=np.array(input_slots, dtype=np.int64),
    )


def single_shooting(model: StageModel) -> Transcription:
    """Condensed NLP: states eliminated, variables [u_0, s_0, ..., u_{N-1}, s_{N-1}]."""
    n = model.horizon
    p = ca.SX.sym("p", model.parameter_size())
    z_init, x_refs, u_refs, tightening = model.split_parameters(p)
    u_high = model.input_limits()
    u_low = -u_high
    w_parts: list[ca.SX] = []
    lbw: list[float] = []
    ubw: list[float] = []
    g_parts: list[ca.SX] = []
    lbg: list[float] = []
    ubg: list[float] = []
    residuals: list[ca.SX] = []
    slack_terms: list[ca.SX] = []
    input_slots: list[list[int]] = []
    z = z_init
    states = [z]
    for k in range(n):
        u = ca.SX.sym(f"u{k}", model.nu)
        s = ca.SX.sym(f"s{k}", model.ns)
        input_slots.append([len(lbw) + i for i in range(model.nu)])
        w_parts += [u, s]
        lbw += list(u_low) + [0.0] * model.ns
        ubw += list(u_high) + [np.inf] * model.ns
        if model.stage_constraint_size(k):
            g_parts.append(model.constraint_at(k, z, u, s, tightening[0], p))
            lower, upper = model.stage_bounds(k)
            lbg += lower
            ubg += upper
        residuals.append(model.residual_at(k, z, u, x_refs[k], u_refs[k], p))
        slack_terms.append(model.slack_cost(s))
        z = model.dynamics_at(k, z, u, p)
        states.append(z)
    residuals.append(model.terminal_residual(z, x_refs[n]))
    residual = ca.vertcat(*residuals)
    g = ca.vertcat(*g_parts) if g_parts else ca.SX(0, 1)
    slack_cost_total = ca.sum1(ca.vertcat(*slack_terms)) if slack_terms else ca.SX(0)
    return Transcription(
        w=ca.vertcat(*w_parts),
        p=p,
        cost=ca.sumsqr(residual) + slack_cost_total,
        residual=residual,
        slack_cost_total=slack_cost_total,
        g=g,
        lbw=np.array(lbw),
        ubw=np.array(ubw),
        lbg=np.array(lbg),
        ubg=np.array(ubg),
        states=ca.horzcat(*states),
        input_slots=np.array(input_slots, dtype=np.int64),
    )
