"""The two transcriptions of the OCP of :mod:`wifi_mpc_controller.ocp`.

* multiple shooting, variables ordered [z_0, u_0, s_0, z_1, u_1, s_1, ..., z_N]
  and constraints stage by stage (IPOPT, fatrop, the stage-structured RTI QP);
* single shooting (states eliminated, variables [u_0, s_0, ..., u_{N-1},
  s_{N-1}]), the condensed form the real-time iteration solves.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from wifi_mpc_controller.ocp import INPUT_SIZE, StageModel

FloatArray = NDArray[np.float64]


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
