"""Solver backends, selectable by name, all built once and warm-started per call.

* ``ipopt``: the paper's baseline, made fair: the NLP is built once (multiple
  shooting, expanded to SX), warm-started with the shifted previous solution,
  no printing.
* ``fatrop``: CasADi's structure-exploiting interior-point solver on the same
  stage-ordered multiple-shooting NLP (``structure_detection: auto``).
* ``rti``: real-time iteration. The condensed (single-shooting) problem is
  linearised at the shifted previous plan with the Gauss-Newton Hessian
  J_r^T J_r of the least-squares cost, and one QP (daqp by default; qpoases,
  qrqp, osqp, piqp) is solved per tick (``rti_iterations`` > 1 gives a plain
  SQP). Linearisation and QP are one CasADi Function built once; per call only
  numbers move, and the QP's multipliers are warm-started (shifted one stage).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from wifi_mpc_controller.ocp import (
    INPUT_SIZE,
    StageModel,
    input_margin_map,
    multiple_shooting,
    single_shooting,
)

FloatArray = NDArray[np.float64]

_HESSIAN_REGULARISATION = 1e-8
_QP_FEASIBILITY_TOLERANCE = 1e-6  # largest constraint violation of an accepted QP answer


@dataclass
class Plan:
    """A predicted trajectory: states (N+1, nz), inputs (N, 2), slacks (N, ns)."""

    states: FloatArray
    inputs: FloatArray
    slacks: FloatArray


@dataclass
class BackendOutcome:
    """What a backend returns: success flag, status text, cost and the plan."""

    success: bool
    status: str
    cost: float
    plan: Plan


class Backend(Protocol):
    """A solver of the OCP of a :class:`StageModel`."""

    name: str

    def solve(
        self, parameters: FloatArray, guess: Plan, iterations: int | None = None
    ) -> BackendOutcome:
        """Solve for ``parameters`` starting from ``guess``.

        ``iterations``: SQP iterations of the RTI backend for this call (default its
        ``rti_iterations``); the NLP backends iterate to convergence and ignore it.
        """

    def reset(self) -> None:
        """Forget any warm-start data kept between calls."""

    def save_warm_start(self) -> object:
        """The warm-start data kept between calls (opaque)."""

    def restore_warm_start(self, data: object) -> None:
        """Put back data from :meth:`save_warm_start`."""


class _MultipleShootingLayout:
    """Index arrays mapping a :class:`Plan` to the multiple-shooting vector."""

    def __init__(self, model: StageModel) -> None:
        n, nz, nu, ns = model.horizon, model.nz, model.nu, model.ns
        block = nz + nu + ns
        self.size = n * block + nz
        base = np.arange(n)[:, None] * block
        self.z_index = np.vstack([base + np.arange(nz), [n * block + np.arange(nz)]])
        self.u_index = base + nz + np.arange(nu)
        self.s_index = base + nz + nu + np.arange(ns)

    def pack(self, plan: Plan) -> FloatArray:
        w = np.empty(self.size)
        w[self.z_index] = plan.states
        w[self.u_index] = plan.inputs
        w[self.s_index] = plan.slacks
        return w

    def unpack(self, w: FloatArray) -> Plan:
        return Plan(states=w[self.z_index], inputs=w[self.u_index], slacks=w[self.s_index])


def _status_text(solver: str, stats: dict[str, Any]) -> str:
    """IPOPT's return status text; fatrop's numeric code with CasADi's unified status."""
    status = stats.get("return_status", "unknown")
    if isinstance(status, str):
        return status
    unified = stats.get("unified_return_status", "")
    return f"{solver} return status {status} ({unified})"


class NlpBackend:
    """IPOPT or fatrop on the stage-ordered multiple-shooting NLP."""

    def __init__(self, model: StageModel, solver: str) -> None:
        self.name = solver
        self.model = model
        problem = multiple_shooting(model)
        self.layout = _MultipleShootingLayout(model)
        nlp = {"x": problem.w, "p": problem.p, "f": problem.cost, "g": problem.g}
        iterations = model.config.max_iterations
        options: dict[str, Any] = {"expand": True, "print_time": False}
        if solver == "ipopt":
            options["ipopt"] = {
                "print_level": 0,
                "sb": "yes",
                "max_iter": iterations,
            }
        else:
            options["structure_detection"] = "auto"
            options["equality"] = [
                bool(lo == hi) for lo, hi in zip(problem.lbg, problem.ubg, strict=True)
            ]
            options["debug"] = False
            options["fatrop"] = {"print_level": 0, "max_iter": iterations}
        self.solver = ca.nlpsol(f"{solver}_ocp", solver, nlp, options)
        self.bounds = {
            "lbx": problem.lbw,
            "ubx": problem.ubw,
            "lbg": problem.lbg,
            "ubg": problem.ubg,
        }
        # the input margins (the parameter vector's last two entries) tighten lbx/ubx
        self._input_margin_map = input_margin_map(problem)

    def reset(self) -> None:
        """Nothing kept between calls (the primal guess comes from the controller)."""

    def save_warm_start(self) -> object:
        """Nothing kept between calls."""
        return None

    def restore_warm_start(self, data: object) -> None:
        """Nothing kept between calls."""

    def solve(
        self, parameters: FloatArray, guess: Plan, iterations: int | None = None
    ) -> BackendOutcome:
        """Solve the NLP from the packed guess (primal warm start); ``iterations`` unused."""
        nz = self.model.nz
        shift = self._input_margin_map @ parameters[-INPUT_SIZE:]
        lbx = self.bounds["lbx"] + shift
        ubx = self.bounds["ubx"] - shift
        lbx[:nz] = parameters[:nz]
        ubx[:nz] = parameters[:nz]
        solution = self.solver(
            x0=self.layout.pack(guess),
            p=parameters,
            lbx=lbx,
            ubx=ubx,
            lbg=self.bounds["lbg"],
            ubg=self.bounds["ubg"],
        )
        stats = self.solver.stats()
        w = np.asarray(solution["x"], dtype=float).ravel()
        return BackendOutcome(
            success=bool(stats.get("success", False)),
            status=_status_text(self.name, stats),
            cost=float(solution["f"]),
            plan=self.layout.unpack(w),
        )


class RtiBackend:
    """Real-time iteration: one Gauss-Newton SQP step of the condensed problem per call."""

    name = "rti"

    def __init__(self, model: StageModel) -> None:
        self.model = model
        config = model.config
        problem = single_shooting(model)
        n, nu, ns = model.horizon, model.nu, model.ns
        block = nu + ns
        base = np.arange(n)[:, None] * block
        self.u_index = base + np.arange(nu)
        self.s_index = base + nu + np.arange(ns)
        self.size = n * block
        w, p = problem.w, problem.p
        jacobian_residual = ca.jacobian(problem.residual, w)
        hessian = 2.0 * ca.mtimes(jacobian_residual.T, jacobian_residual)
        gradient = ca.gradient(problem.cost, w)
        if ns:
            hessian = hessian + ca.hessian(problem.slack_cost_total, w)[0]
        hessian = hessian + _HESSIAN_REGULARISATION * ca.SX.eye(self.size)
        jacobian_constraints = ca.jacobian(problem.g, w)
        linearise = ca.Function(
            "rti_linearise",
            [w, p],
            [hessian, gradient, problem.g, jacobian_constraints],
        ).expand()
        evaluate = ca.Function("rti_evaluate", [w, p], [problem.cost, problem.states])
        qp_structure = {
            "h": hessian.sparsity(),
            "a": jacobian_constraints.sparsity(),
        }
        if config.rti_qp_solver == "qrqp":
            qp_options: dict[str, Any] = {
                "print_iter": False,
                "print_header": False,
                "print_info": False,
                "error_on_fail": False,
                "max_iter": 100,
            }
        elif config.rti_qp_solver == "osqp":
            qp_options = {
                "error_on_fail": False,
                "osqp": {"verbose": False, "eps_abs": 1e-6, "eps_rel": 1e-6, "polish": True},
            }
        elif config.rti_qp_solver == "qpoases":
            qp_options = {"error_on_fail": False, "printLevel": "none"}
        elif config.rti_qp_solver == "piqp":
            qp_options = {"error_on_fail": False, "piqp": {"verbose": False}}
        else:
            qp_options = {"error_on_fail": False}
        self.qp = ca.conic("rti_qp", config.rti_qp_solver, qp_structure, qp_options)
        w_in = ca.MX.sym("w", self.size)
        p_in = ca.MX.sym("p", p.shape[0])
        rows = int(problem.g.shape[0])
        lam_x_in = ca.MX.sym("lam_x", self.size)
        lam_a_in = ca.MX.sym("lam_a", rows)
        # the input limits tightened by the input margins, the parameters' last two entries
        shift = ca.mtimes(ca.DM(input_margin_map(problem)), p_in[-INPUT_SIZE:])
        lbw = ca.DM(problem.lbw) + shift
        ubw = ca.DM(problem.ubw) - shift
        lbg = ca.DM(problem.lbg)
        ubg = ca.DM(problem.ubg)
        h_val, g_val, c_val, a_val = linearise(w_in, p_in)
        solution = self.qp(
            h=h_val,
            g=g_val,
            a=a_val,
            lba=lbg - c_val,
            uba=ubg - c_val,
            lbx=lbw - w_in,
            ubx=ubw - w_in,
            lam_x0=lam_x_in,
            lam_a0=lam_a_in,
        )
        step = solution["x"]
        w_next = w_in + step
        cost_next, states_next = evaluate(w_next, p_in)
        # primal infeasibility of the QP's answer: the QP status of an embedded conic is
        # not observable from the outer Function, so success is judged by the answer
        row_values = ca.mtimes(a_val, step)
        violation = ca.mmax(
            ca.vertcat(
                ca.fmax(lbg - c_val - row_values, 0),
                ca.fmax(row_values - (ubg - c_val), 0),
                ca.fmax(lbw - w_next, 0),
                ca.fmax(w_next - ubw, 0),
                ca.DM.zeros(1),
            )
        )
        # one packed input and one packed output: a single conversion each way per call
        packed_in = ca.vertcat(w_in, p_in, lam_x_in, lam_a_in)
        packed_out = ca.vertcat(
            w_next,
            cost_next,
            ca.norm_inf(step),
            violation,
            solution["lam_x"],
            solution["lam_a"],
            ca.vec(states_next),
        )
        inner = ca.Function("rti_step_inner", [w_in, p_in, lam_x_in, lam_a_in], [packed_out])
        packed_symbol = ca.MX.sym("packed", packed_in.shape[0])
        splits = np.cumsum([0, self.size, p.shape[0], self.size, rows]).tolist()
        pieces = ca.vertsplit(packed_symbol, splits)
        self.step = ca.Function("rti_step", [packed_symbol], [inner(*pieces)])
        self._out_splits = np.cumsum([self.size, 1, 1, 1, self.size, rows]).tolist()
        self._states_shape = (n + 1, model.nz)
        self.iterations = config.rti_iterations
        self.step_tolerance = config.rti_step_tolerance
        # the QP's multipliers of the last solve, shifted one stage for the next
        # (an active-set QP then starts from the previous active set)
        row_counts = [model.stage_constraint_size(k) for k in range(n)]
        row_starts = np.concatenate([[0], np.cumsum(row_counts)]).astype(int)
        self._lam_x_shift = np.concatenate(
            [np.arange(block, self.size), self.size - block + np.arange(block)]
        )
        shift_rows: list[int] = []
        for k in range(n):
            source = min(k + 1, n - 1)
            count = row_counts[k]
            source_rows = np.arange(row_starts[source], row_starts[source] + row_counts[source])
            shift_rows += list(source_rows[:count]) + [-1] * (count - min(count, len(source_rows)))
        self._lam_a_shift = np.array(shift_rows, dtype=int)
        self._lam_x = np.zeros(self.size)
        self._lam_a = np.zeros(rows)

    def reset(self) -> None:
        """Forget the multipliers of the last QP."""
        self._lam_x = np.zeros_like(self._lam_x)
        self._lam_a = np.zeros_like(self._lam_a)

    def save_warm_start(self) -> object:
        """The QP multipliers of the last solve."""
        return (self._lam_x, self._lam_a)

    def restore_warm_start(self, data: object) -> None:
        """Put back multipliers from :meth:`save_warm_start`."""
        assert isinstance(data, tuple)
        self._lam_x, self._lam_a = data

    def _shifted_duals(self) -> tuple[FloatArray, FloatArray]:
        lam_x = self._lam_x[self._lam_x_shift]
        lam_a = np.where(self._lam_a_shift >= 0, self._lam_a[np.maximum(self._lam_a_shift, 0)], 0.0)
        return lam_x, lam_a

    def solve(
        self, parameters: FloatArray, guess: Plan, iterations: int | None = None
    ) -> BackendOutcome:
        """Run ``iterations`` (default ``rti_iterations``) QP steps from the guess."""
        w = np.empty(self.size)
        w[self.u_index] = guess.inputs
        w[self.s_index] = guess.slacks
        success = True
        status = "Solve_Succeeded"
        cost = float("nan")
        states: FloatArray = guess.states
        lam_x, lam_a = self._shifted_duals()
        for _ in range(self.iterations if iterations is None else iterations):
            packed = np.concatenate([w, parameters, lam_x, lam_a])
            out = np.asarray(self.step(packed), dtype=float).ravel()
            w, cost_arr, step_arr, violation_arr, lam_x, lam_a, states_flat = np.split(
                out, self._out_splits
            )
            cost = float(cost_arr[0])
            violation = float(violation_arr[0])
            states = states_flat.reshape(self._states_shape)  # ca.vec is column-major
            success = violation <= _QP_FEASIBILITY_TOLERANCE
            status = "QP_Solved" if success else f"QP_Infeasible (violation {violation:.2e})"
            if not success or not np.all(np.isfinite(w)):
                success = False
                break
            if float(step_arr[0]) < self.step_tolerance:
                break
        if success:
            self._lam_x, self._lam_a = lam_x, lam_a
        else:
            self._lam_x = np.zeros_like(self._lam_x)
            self._lam_a = np.zeros_like(self._lam_a)
        plan = Plan(states=states, inputs=w[self.u_index], slacks=w[self.s_index])
        return BackendOutcome(success=success, status=status, cost=cost, plan=plan)


def make_backend(model: StageModel) -> Backend:
    """The backend ``model.config.backend`` names, built once."""
    name = model.config.backend
    if name == "rti":
        return RtiBackend(model)
    return NlpBackend(model, name)
