"""Solver backends, selectable by name, all built once and warm-started per call.

* ``ipopt``: the paper's baseline, made fair: the NLP is built once (multiple
  shooting, expanded to SX), warm-started with the shifted previous solution,
  no printing.
* ``fatrop``: CasADi's structure-exploiting interior-point solver on the same
  stage-ordered multiple-shooting NLP (``structure_detection: auto``).
* ``rti``: real-time iteration. The problem is linearised at the shifted
  previous plan with the Gauss-Newton Hessian J_r^T J_r of the least-squares
  cost, and one QP is solved per tick (``rti_iterations`` > 1 gives a plain
  SQP). Linearisation, QP and checks are one CasADi Function of one packed
  vector (:mod:`wifi_mpc_controller.rti`), compiled to C at build time where the
  QP solver generates C (:mod:`wifi_mpc_controller.codegen`). Short horizons
  (N <= ``rti_condensing_horizon``) solve the condensed QP (daqp by default;
  qpoases, qrqp, osqp, piqp) with the multipliers warm-started (shifted one
  stage); longer ones the stage-structured QP with hpipm (linear in N).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from wifi_mpc_controller.codegen import (
    SOLVER_LIBRARIES,
    VectorFunction,
    VirtualMachineFunction,
    compile_vector_function,
)
from wifi_mpc_controller.ocp import INPUT_SIZE, StageModel
from wifi_mpc_controller.rti import CONDENSED, SPARSE, SPARSE_QP_SOLVER, StructureError, build_tick
from wifi_mpc_controller.transcription import input_margin_map, multiple_shooting

FloatArray = NDArray[np.float64]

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
    """Real-time iteration: one Gauss-Newton QP step per call, the tick compiled to C.

    The tick (:func:`wifi_mpc_controller.rti.build_tick`) is one CasADi Function of one
    packed vector; it runs as generated C compiled once per problem structure
    (:mod:`wifi_mpc_controller.codegen`), or in CasADi's virtual machine without a
    compiler. Horizons up to ``rti_condensing_horizon`` use the condensed QP with
    ``rti_qp_solver``; longer ones (and ``rti_qp_solver: hpipm``) the stage-structured
    QP with hpipm, which falls back to the condensed QP if the OCP's rows are not
    stage-wise.
    """

    name = "rti"

    def __init__(self, model: StageModel) -> None:
        self.model = model
        config = model.config
        sparse = (
            config.rti_qp_solver == SPARSE_QP_SOLVER
            or config.horizon > config.rti_condensing_horizon
        )
        tick: ca.Function | None = None
        self.structure_note = ""
        if sparse:
            try:
                tick, self.layout = build_tick(model, SPARSE, SPARSE_QP_SOLVER)
            except StructureError as error:
                self.structure_note = f"hpipm cannot take this OCP ({error}); condensed"
        if tick is None:
            qp_solver = "daqp" if config.rti_qp_solver == SPARSE_QP_SOLVER else config.rti_qp_solver
            tick, self.layout = build_tick(model, CONDENSED, qp_solver)
        libraries = SOLVER_LIBRARIES.get(self.layout.qp_solver)
        self.tick: VectorFunction = (
            compile_vector_function(tick, libraries)
            if libraries is not None
            else VirtualMachineFunction(tick)
        )
        self.iterations = config.rti_iterations
        self.step_tolerance = config.rti_step_tolerance
        layout = self.layout
        size, rows = layout.size, layout.rows
        parameters = model.parameter_size()
        # packed tick input [w, p, lam_x, lam_a]; the multipliers [lam_x, lam_a] are
        # contiguous in it and in the tick's output, so the shift of the last QP's
        # multipliers by one stage is one gather (and zeros where a row has no source)
        self._packed = np.zeros(2 * size + rows + parameters)
        self._p_slice = slice(size, size + parameters)
        self._lam_slice = slice(size + parameters, 2 * size + rows + parameters)
        self._lam_out = slice(size + 3, 2 * size + 3 + rows)
        self._lam_source = np.concatenate(
            [layout.lam_x_shift, size + np.maximum(layout.lam_a_shift, 0)]
        ).astype(np.int64)
        self._lam_zero = self._lam_slice.start + size + np.flatnonzero(layout.lam_a_shift < 0)
        self._lam = np.zeros(size + rows)
        self._states_out = slice(2 * size + 3 + rows, None)

    @property
    def transcription(self) -> str:
        """``condensed`` or ``sparse`` (see :mod:`wifi_mpc_controller.rti`)."""
        return self.layout.transcription

    @property
    def compiled(self) -> bool:
        """The tick runs as compiled C (else in CasADi's virtual machine)."""
        return self.tick.compiled

    def reset(self) -> None:
        """Forget the multipliers of the last QP."""
        self._lam = np.zeros_like(self._lam)

    def save_warm_start(self) -> object:
        """The QP multipliers of the last solve (never changed in place)."""
        return self._lam

    def restore_warm_start(self, data: object) -> None:
        """Put back multipliers from :meth:`save_warm_start`."""
        assert isinstance(data, np.ndarray) and data.shape == self._lam.shape
        self._lam = data

    def solve(
        self, parameters: FloatArray, guess: Plan, iterations: int | None = None
    ) -> BackendOutcome:
        """Run ``iterations`` (default ``rti_iterations``) QP steps from the guess."""
        layout = self.layout
        size = layout.size
        packed = self._packed
        if layout.z_index is not None:
            packed[layout.z_index] = guess.states
        packed[layout.u_index] = guess.inputs
        packed[layout.s_index] = guess.slacks
        packed[self._p_slice] = parameters
        # the multipliers of the last QP, shifted one stage
        packed[self._lam_slice] = self._lam[self._lam_source]
        packed[self._lam_zero] = 0.0
        success = True
        status = "QP_Solved"
        cost = float("nan")
        states: FloatArray = guess.states
        w_next: FloatArray | None = None
        lam = self._lam
        for _ in range(self.iterations if iterations is None else iterations):
            out = self.tick(packed)
            w_next = out[:size]
            cost, step, violation = out[size], out[size + 1], out[size + 2]
            lam = out[self._lam_out]
            states = out[self._states_out].reshape(layout.states_shape)  # column-major vec
            if not violation <= _QP_FEASIBILITY_TOLERANCE:
                success = False
                status = f"QP_Infeasible (violation {violation:.2e})"
                break
            if not np.isfinite(w_next).all():
                success = False
                break
            if step < self.step_tolerance:
                break
            packed[:size] = w_next
            packed[self._lam_slice] = lam
        if w_next is None:  # no iteration: the guess as it was packed
            w_next = packed[:size].copy()
        self._lam = lam if success else np.zeros_like(self._lam)
        plan = Plan(states=states, inputs=w_next[layout.u_index], slacks=w_next[layout.s_index])
        return BackendOutcome(success=success, status=status, cost=float(cost), plan=plan)


def make_backend(model: StageModel) -> Backend:
    """The backend ``model.config.backend`` names, built once."""
    name = model.config.backend
    if name == "rti":
        return RtiBackend(model)
    return NlpBackend(model, name)
