"""The real-time iteration's tick as one CasADi Function: linearisation, QP and checks.

One tick, for a packed input [w, p, lam_x, lam_a] (the linearisation point, the
parameters and the QP's warm-start multipliers), returns one packed output
[w_next, cost, |step|_inf, violation, lam_x, lam_a, vec(states)]: the
Gauss-Newton QP of the transcription at w (Hessian 2 J_r^T J_r of the
least-squares residual plus the slack penalty's exact Hessian), its solution,
the cost and states at w + step, and the largest violation of the QP's
linearised constraints by the answer (the success test: the status of a
QP solver embedded in a Function is not observable from outside).

Two transcriptions of the same OCP (:mod:`wifi_mpc_controller.transcription`):

* ``condensed``: single shooting, variables [u_k, s_k]; a dense QP (daqp by
  default) warm-started with the previous multipliers shifted one stage. Cheapest
  for short horizons; its Hessian and Jacobian are dense, so build and solve grow
  with N^2 and beyond.
* ``sparse``: multiple shooting, variables [z_k, u_k, s_k, ..., z_N]; the
  stage-structured QP is solved by hpipm (Riccati recursion inside an interior
  point method): time and memory linear in N. z_0 is fixed by its bounds.

Both are generic over the transcription's constraints: rows are assigned to
stages by the sparsity of their Jacobian, so constraint rows added to the
:class:`~wifi_mpc_controller.ocp.StageModel` flow through. If a row of the
multiple-shooting QP is not stage-wise (touches two stages other than through
the dynamics), hpipm cannot take it and :func:`build_tick` raises
:class:`StructureError`; the backend then condenses.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from wifi_mpc_controller.ocp import INPUT_SIZE, StageModel
from wifi_mpc_controller.transcription import (
    Transcription,
    input_margin_map,
    multiple_shooting,
    single_shooting,
)
from wifi_nmpc_common.errors import WifiNmpcError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

CONDENSED = "condensed"
SPARSE = "sparse"
HESSIAN_REGULARISATION = 1e-8
SPARSE_QP_SOLVER = "hpipm"
_HPIPM_OPTIONS: dict[str, Any] = {"mode": "speed_abs", "iter_max": 50}


class StructureError(WifiNmpcError):
    """The multiple-shooting QP is not stage-wise (hpipm cannot take it)."""


@dataclass(frozen=True)
class TickLayout:
    """Where a plan and the multipliers sit in the tick's packed vectors.

    Attributes:
        transcription: ``condensed`` or ``sparse``.
        qp_solver: the QP solver inside the tick.
        size: number of QP variables (len(w)).
        rows: number of QP constraint rows.
        z_index: (N+1, nz) positions of the states in w (sparse only, else None).
        u_index: (N, nu) positions of the inputs in w.
        s_index: (N, ns) positions of the slacks in w.
        lam_x_shift: (size,) source of each variable multiplier after a shift of
            one stage (the last stage keeps its own).
        lam_a_shift: (rows,) source row of each row multiplier after the shift, -1 = 0.
        out_splits: split points of the packed output.
        states_shape: (N+1, nz) of the predicted states.
    """

    transcription: str
    qp_solver: str
    size: int
    rows: int
    z_index: IntArray | None
    u_index: IntArray
    s_index: IntArray
    lam_x_shift: IntArray
    lam_a_shift: IntArray
    out_splits: list[int]
    states_shape: tuple[int, int]


def _variable_stages(model: StageModel, transcription: str) -> tuple[IntArray, IntArray]:
    """(stage, offset within the stage's block) of every variable of w."""
    n, nz, nu, ns = model.horizon, model.nz, model.nu, model.ns
    block = nu + ns if transcription == CONDENSED else nz + nu + ns
    size = n * block + (nz if transcription == SPARSE else 0)
    index = np.arange(size)
    return (index // block).astype(np.int64), (index % block).astype(np.int64)


def _row_extents(jacobian: ca.Sparsity) -> tuple[IntArray, IntArray]:
    """Smallest and largest column of each row of ``jacobian`` (-1 for an empty row)."""
    transposed = jacobian.T
    colind = np.asarray(transposed.colind(), dtype=np.int64)
    rowind = np.asarray(transposed.row(), dtype=np.int64)
    rows = int(jacobian.size1())
    low = np.full(rows, -1, dtype=np.int64)
    high = np.full(rows, -1, dtype=np.int64)
    for r in range(rows):
        if colind[r + 1] > colind[r]:
            low[r] = rowind[colind[r]]
            high[r] = rowind[colind[r + 1] - 1]
    return low, high


def _row_keys(
    model: StageModel, transcription: str, jacobian: ca.Sparsity
) -> tuple[list[tuple[str, int]], list[int]]:
    """Each row's (kind, stage): kind ``gap`` (dynamics) or ``path``; and hpipm's ng.

    Raises:
        StructureError: (sparse) a row is not stage-wise or the rows are not in
            hpipm's order [gap_0, path_0, gap_1, path_1, ..., path_N].
    """
    stages, offsets = _variable_stages(model, transcription)
    low, high = _row_extents(jacobian)
    n, nz = model.horizon, model.nz
    keys: list[tuple[str, int]] = []
    for r in range(len(low)):
        if low[r] < 0:
            if transcription == SPARSE:
                raise StructureError(f"constraint row {r} depends on no variable")
            keys.append(("path", 0))
            continue
        first, last = int(stages[low[r]]), int(stages[high[r]])
        if transcription == CONDENSED:
            keys.append(("path", last))
        elif last == first:
            keys.append(("path", first))
        elif last == first + 1 and int(offsets[high[r]]) < nz:
            keys.append(("gap", first))
        else:
            raise StructureError(f"constraint row {r} couples stages {first} and {last}")
    counts = [0] * (n + 1)
    if transcription == SPARSE:
        expected: list[tuple[str, int]] = []
        for k in range(n + 1):
            counts[k] = sum(1 for key in keys if key == ("path", k))
            if k < n:
                expected += [("gap", k)] * nz
            expected += [("path", k)] * counts[k]
        if keys != expected:
            raise StructureError("constraint rows are not in stage order (gap, path) per stage")
    return keys, counts


def _shift_maps(
    model: StageModel, transcription: str, keys: list[tuple[str, int]]
) -> tuple[IntArray, IntArray]:
    """Source indices of the multipliers shifted one stage forward."""
    stages, offsets = _variable_stages(model, transcription)
    position = {(int(s), int(o)): i for i, (s, o) in enumerate(zip(stages, offsets, strict=True))}
    lam_x = np.array(
        [
            position.get((int(s) + 1, int(o)), i)
            for i, (s, o) in enumerate(zip(stages, offsets, strict=True))
        ],
        dtype=np.int64,
    )
    groups: dict[tuple[str, int], list[int]] = {}
    for r, key in enumerate(keys):
        groups.setdefault(key, []).append(r)
    last_stage = max((stage for _, stage in keys), default=0)
    lam_a = np.full(len(keys), -1, dtype=np.int64)
    for (kind, stage), members in groups.items():
        source = groups.get((kind, min(stage + 1, last_stage)), [])
        for slot, r in enumerate(members):
            if slot < len(source):
                lam_a[r] = source[slot]
    return lam_x, lam_a


def _qp_options(qp_solver: str) -> dict[str, Any]:
    if qp_solver == "qrqp":
        return {
            "print_iter": False,
            "print_header": False,
            "print_info": False,
            "error_on_fail": False,
            "max_iter": 100,
        }
    if qp_solver == "osqp":
        return {
            "error_on_fail": False,
            "osqp": {"verbose": False, "eps_abs": 1e-6, "eps_rel": 1e-6, "polish": True},
        }
    if qp_solver == "qpoases":
        return {"error_on_fail": False, "printLevel": "none"}
    if qp_solver == "piqp":
        return {"error_on_fail": False, "piqp": {"verbose": False}}
    return {"error_on_fail": False}


def _gauss_newton(problem: Transcription, size: int) -> tuple[ca.SX, ca.SX, ca.SX]:
    """(Hessian, gradient, constraint Jacobian) of the Gauss-Newton QP at w."""
    w = problem.w
    jacobian_residual = ca.jacobian(problem.residual, w)
    hessian = 2.0 * ca.mtimes(jacobian_residual.T, jacobian_residual)
    if problem.slack_cost_total.nnz() and ca.depends_on(problem.slack_cost_total, w):
        hessian = hessian + ca.hessian(problem.slack_cost_total, w)[0]
    hessian = hessian + HESSIAN_REGULARISATION * ca.SX.eye(size)
    return hessian, ca.gradient(problem.cost, w), ca.jacobian(problem.g, w)


def build_tick(
    model: StageModel, transcription: str, qp_solver: str
) -> tuple[ca.Function, TickLayout]:
    """The tick Function (packed vector in, packed vector out) and its layout.

    Raises:
        StructureError: ``sparse`` asked for a QP that is not stage-wise.
    """
    sparse = transcription == SPARSE
    problem = multiple_shooting(model) if sparse else single_shooting(model)
    w, p = problem.w, problem.p
    size, rows = int(w.shape[0]), int(problem.g.shape[0])
    hessian, gradient, jacobian = _gauss_newton(problem, size)
    keys, path_counts = _row_keys(model, transcription, jacobian.sparsity())
    options = _qp_options(qp_solver)
    if sparse:
        n = model.horizon
        options.update(
            {
                "N": n,
                "nx": [model.nz] * (n + 1),
                "nu": [model.nu + model.ns] * n + [0],
                "ng": path_counts,
                "hpipm": dict(_HPIPM_OPTIONS),
            }
        )
    structure = {"h": hessian.sparsity(), "a": jacobian.sparsity()}
    try:
        qp = ca.conic("rti_qp", qp_solver, structure, options)
    except RuntimeError as error:  # hpipm's interface rejects a block structure it cannot map
        raise StructureError(str(error).strip().splitlines()[-1]) from error
    linearise = ca.Function("rti_linearise", [w, p], [hessian, gradient, problem.g, jacobian])
    evaluate = ca.Function("rti_evaluate", [w, p], [problem.cost, problem.states])
    w_in = ca.MX.sym("w", size)
    p_in = ca.MX.sym("p", int(p.shape[0]))
    lam_x_in = ca.MX.sym("lam_x", size)
    lam_a_in = ca.MX.sym("lam_a", rows)
    # the input limits tightened by the input margins, the parameters' last two entries
    shift = ca.mtimes(ca.DM(input_margin_map(problem)), p_in[-INPUT_SIZE:])
    lbw = ca.DM(problem.lbw) + shift
    ubw = ca.DM(problem.ubw) - shift
    if sparse:  # z_0 = z_init through its bounds (the parameters' first nz entries)
        nz = model.nz
        lbw = ca.vertcat(p_in[:nz], lbw[nz:])
        ubw = ca.vertcat(p_in[:nz], ubw[nz:])
    lbg, ubg = ca.DM(problem.lbg), ca.DM(problem.ubg)
    h_val, g_val, c_val, a_val = linearise(w_in, p_in)
    solution = qp(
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
    packed_out = ca.vertcat(
        w_next,
        cost_next,
        ca.norm_inf(step),
        violation,
        solution["lam_x"],
        solution["lam_a"],
        ca.vec(states_next),
    )
    inner = ca.Function("rti_tick_inner", [w_in, p_in, lam_x_in, lam_a_in], [packed_out])
    packed = ca.MX.sym("packed", 2 * size + rows + int(p.shape[0]))
    splits = np.cumsum([0, size, int(p.shape[0]), size, rows]).tolist()
    tick = ca.Function("rti_tick", [packed], [inner(*ca.vertsplit(packed, splits))])
    lam_x_shift, lam_a_shift = _shift_maps(model, transcription, keys)
    n, nz, nu, ns = model.horizon, model.nz, model.nu, model.ns
    block = nz + nu + ns if sparse else nu + ns
    base = np.arange(n)[:, None] * block + (nz if sparse else 0)
    z_index = (
        np.vstack([np.arange(n)[:, None] * block + np.arange(nz), [n * block + np.arange(nz)]])
        if sparse
        else None
    )
    layout = TickLayout(
        transcription=transcription,
        qp_solver=qp_solver,
        size=size,
        rows=rows,
        z_index=z_index,
        u_index=(base + np.arange(nu)).astype(np.int64),
        s_index=(base + nu + np.arange(ns)).astype(np.int64),
        lam_x_shift=lam_x_shift,
        lam_a_shift=lam_a_shift,
        out_splits=np.cumsum([size, 1, 1, 1, size, rows]).tolist(),
        states_shape=(n + 1, nz),
    )
    return tick, layout
