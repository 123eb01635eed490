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


class _Stages:
    """What both transcriptions write for each stage, in the order they write it.

    Variables and their bounds (the input limits, slacks >= 0, free states),
    the stage's path constraints, its residual and its slack cost; ``done``
    adds the terminal residual and returns the :class:`Transcription`.
    """

    def __init__(self, model: StageModel) -> None:
        self.model = model
        self.p = ca.SX.sym("p", model.parameter_size())
        self.z_init, self.x_refs, self.u_refs, self.tightening = model.split_parameters(self.p)
        self.u_high = model.input_limits()
        self.w_parts: list[ca.SX] = []
        self.lbw: list[float] = []
        self.ubw: list[float] = []
        self.g_parts: list[ca.SX] = []
        self.lbg: list[float] = []
        self.ubg: list[float] = []
        self.residuals: list[ca.SX] = []
        self.slack_terms: list[ca.SX] = []
        self.input_slots: list[list[int]] = []

    def free_state(self, z: ca.SX) -> None:
        """A state as a variable of ``w`` (multiple shooting), unbounded."""
        self.w_parts.append(z)
        self.lbw += [-np.inf] * self.model.nz
        self.ubw += [np.inf] * self.model.nz

    def variables(self, k: int, z: ca.SX | None = None) -> tuple[ca.SX, ca.SX]:
        """Stage ``k``'s (state ``z`` if given,) input and slack variables with their bounds."""
        model = self.model
        u = ca.SX.sym(f"u{k}", model.nu)
        s = ca.SX.sym(f"s{k}", model.ns)
        first = len(self.lbw) + (0 if z is None else model.nz)
        self.input_slots.append([first + i for i in range(model.nu)])
        if z is not None:
            self.free_state(z)
        self.w_parts += [u, s]
        self.lbw += list(-self.u_high) + [0.0] * model.ns
        self.ubw += list(self.u_high) + [np.inf] * model.ns
        return u, s

    def gap(self, k: int, z: ca.SX, u: ca.SX, z_next: ca.SX) -> None:
        """The equality rows closing the dynamics gap of stage ``k``."""
        self.g_parts.append(z_next - self.model.dynamics_at(k, z, u, self.p))
        self.lbg += [0.0] * self.model.nz
        self.ubg += [0.0] * self.model.nz

    def stage(self, k: int, z: ca.SX, u: ca.SX, s: ca.SX) -> None:
        """Stage ``k``'s path constraints (if any), residual and slack cost."""
        model = self.model
        if model.stage_constraint_size(k):
            self.g_parts.append(model.constraint_at(k, z, u, s, self.tightening[0], self.p))
            lower, upper = model.stage_bounds(k)
            self.lbg += lower
            self.ubg += upper
        self.residuals.append(model.residual_at(k, z, u, self.x_refs[k], self.u_refs[k], self.p))
        self.slack_terms.append(model.slack_cost(s))

    def done(self, z_final: ca.SX, states: list[ca.SX]) -> Transcription:
        """Add the terminal residual on ``z_final``; ``states`` are z_0..z_N."""
        self.residuals.append(
            self.model.terminal_residual(z_final, self.x_refs[self.model.horizon])
        )
        residual = ca.vertcat(*self.residuals)
        slack_terms = self.slack_terms
        slack_cost_total = ca.sum1(ca.vertcat(*slack_terms)) if slack_terms else ca.SX(0)
        return Transcription(
            w=ca.vertcat(*self.w_parts),
            p=self.p,
            cost=ca.sumsqr(residual) + slack_cost_total,
            residual=residual,
            slack_cost_total=slack_cost_total,
            g=ca.vertcat(*self.g_parts) if self.g_parts else ca.SX(0, 1),
            lbw=np.array(self.lbw),
            ubw=np.array(self.ubw),
            lbg=np.array(self.lbg),
            ubg=np.array(self.ubg),
            states=ca.horzcat(*states),
            input_slots=np.array(self.input_slots, dtype=np.int64),
        )


def multiple_shooting(model: StageModel) -> Transcription:
    """Stage-ordered multiple-shooting NLP (fatrop's structure, also used by IPOPT).

    z_0 = z_init is not a constraint row here: the solver fixes z_0 by setting its
    bounds to z_init at each call (fatrop's structure detection reads an equality
    row on z_0 as a dynamics gap).
    """
    n = model.horizon
    stages = _Stages(model)
    zs = [ca.SX.sym(f"z{k}", model.nz) for k in range(n + 1)]
    for k in range(n):
        u, s = stages.variables(k, zs[k])
        # fatrop's order: the gap-closing rows of a stage first, then its path rows
        stages.gap(k, zs[k], u, zs[k + 1])
        stages.stage(k, zs[k], u, s)
    stages.free_state(zs[n])
    return stages.done(zs[n], zs)


def single_shooting(model: StageModel) -> Transcription:
    """Condensed NLP: states eliminated, variables [u_0, s_0, ..., u_{N-1}, s_{N-1}]."""
    stages = _Stages(model)
    z = stages.z_init
    states = [z]
    for k in range(model.horizon):
        u, s = stages.variables(k)
        stages.stage(k, z, u, s)
        z = model.dynamics_at(k, z, u, stages.p)
        states.append(z)
    return stages.done(z, states)
