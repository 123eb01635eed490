"""Feasibility and stability figures of the paper (sections II-B, IV-D, V), pure.

* :func:`input_lipschitz_bound`: L_u = sup_x ||B(x)|| of the unicycle input
  Jacobian (eq. 1, 3). B(x) = [[cos th, 0], [sin th, 0], [0, 1]] has orthonormal
  columns, so ||B||_2 = 1 for every heading; its row-sum norm ||B||_inf =
  max(|cos th|, |sin th|, 1) = 1 too. Computed here over a heading grid and
  checked against that closed form in the tests.
* :func:`feasibility_threshold` / :func:`is_feasible`: eq. (8),
  delta_P99 < h / (2 L_u).
* :func:`burst_exceedance` (Theorem 1): delta_burst = p^2 / (1 - p)^2.
* :func:`horizon_probability` (Corollary 2): (1 - p)^N.
* :func:`expected_burst_length`: 1 / p steps.
* :func:`measure_closed_loop_gain`: L_ctrl of eq. (7) from closed-loop rollouts.
* :func:`recommend_twt_interval`: a wake interval that divides h.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from wifi_mpc_controller.controller import Controller
from wifi_mpc_controller.rollout import run_closed_loop
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.world.dynamics import integrate_arc

FloatArray = NDArray[np.float64]


def input_jacobian(theta: float) -> FloatArray:
    """B(x) of eq. (1) at heading ``theta`` [rad], shape (3, 2)."""
    return np.array([[math.cos(theta), 0.0], [math.sin(theta), 0.0], [0.0, 1.0]])


def input_lipschitz_bound(norm: str = "inf", samples: int = 3601) -> float:
    """L_u = max over headings of ||B(x)|| in the induced ``norm`` ("inf" or "2")."""
    if norm not in ("inf", "2"):
        raise ConfigError("norm", f"must be one of ['inf', '2'], got {norm!r}")
    order = np.inf if norm == "inf" else 2
    headings = np.linspace(-math.pi, math.pi, samples)
    return float(max(np.linalg.norm(input_jacobian(t), ord=order) for t in headings))


def feasibility_threshold(dt: float, l_u: float = 1.0) -> float:
    """Largest delta_P99 of eq. (8): h / (2 L_u) [s]."""
    if dt <= 0.0:
        raise ConfigError("dt", f"must be in (0, inf), got {dt:g}")
    if l_u <= 0.0:
        raise ConfigError("l_u", f"must be in (0, inf), got {l_u:g}")
    return dt / (2.0 * l_u)


def is_feasible(delta_p99: float, dt: float, l_u: float = 1.0) -> bool:
    """Eq. (8): delta_P99 [s] < h / (2 L_u)."""
    return delta_p99 < feasibility_threshold(dt, l_u)


def _check_probability(p: float) -> None:
    if not 0.0 < p < 1.0:
        raise ConfigError("p", f"must be in (0, 1), got {p:g}")


def burst_exceedance(p: float) -> float:
    """delta_burst = p^2 / (1 - p)^2 of Theorem 1 (Geometric(p) bursts)."""
    _check_probability(p)
    return p**2 / (1.0 - p) ** 2


def horizon_probability(p: float, horizon: int) -> float:
    """Corollary 2: (1 - p)^N, the probability that N steps see no burst start."""
    _check_probability(p)
    if horizon < 1:
        raise ConfigError("horizon", f"must be an integer in [1, inf), got {horizon}")
    return float((1.0 - p) ** horizon)


def expected_burst_length(p: float) -> float:
    """Mean of Geometric(p) burst lengths: 1 / p [steps]."""
    _check_probability(p)
    return 1.0 / p


def recommend_twt_interval(
    dt: float, candidates: Sequence[float] | None = None, tolerance: float = 1e-9
) -> float:
    """The largest candidate wake interval [s] that divides h (h itself by default).

    A wake interval SP with h / SP integer keeps every control packet at the same
    phase of the TWT schedule (the paper's resonance, III-C).
    """
    options = [dt] if candidates is None else list(candidates)
    dividing = [
        sp for sp in options if sp > 0 and abs(dt / sp - round(dt / sp)) < tolerance * dt / sp
    ]
    if not dividing:
        raise ConfigError("candidates", f"no candidate wake interval divides h = {dt:g} s")
    return max(dividing)


@dataclass(frozen=True)
class ClosedLoopGain:
    """L_ctrl of eq. (7), measured from closed-loop rollouts.

    Attributes:
        per_step: ||x_{k+1} - x*_{k+1}|| / (||w_k|| h) at every step with a
            disturbance (dimensionless; w_k [m/s] of eq. 3 times h).
        l_ctrl: the P99 of ``per_step`` (the figure of eq. 7).
        l_ctrl_max: its maximum.
        amplification: max over the rest of the run of the closed-loop position
            deviation caused by the delays divided by the largest one-step
            deviation (how much the loop amplifies a one-step error).
    """

    per_step: FloatArray
    l_ctrl: float
    l_ctrl_max: float
    amplification: float


def measure_closed_loop_gain(
    controller: Controller,
    reference_states: Callable[[FloatArray], FloatArray],
    reference_inputs: Callable[[FloatArray], FloatArray],
    initial_state: FloatArray,
    delays: FloatArray,
) -> ClosedLoopGain:
    """Run the loop with ``delays`` [s] (< h) and evaluate eq. (7) at every step.

    x*_{k+1} is the next state had u_k taken effect at once (zero delay);
    x_{k+1} the one reached when u_{k-1} ran for d_k first; w_k = B(x_k)
    (u_{k-1} - u_k) (eq. 3). The ratio is normalised by h so it is
    dimensionless (eq. 7 as printed has units of 1/s).
    """
    dt = controller.config.dt
    steps = len(delays)
    delayed = run_closed_loop(
        controller, reference_states, reference_inputs, initial_state, steps, delays=delays
    )
    nominal = run_closed_loop(
        controller, reference_states, reference_inputs, initial_state, steps, delays=None
    )
    ratios = []
    one_step = []
    previous = np.zeros(2)
    for k in range(steps):
        x_k = delayed.states[k]
        u_k = delayed.inputs[k]
        w_k = input_jacobian(float(x_k[2])) @ (previous - u_k)
        x_star = integrate_arc(x_k, float(u_k[0]), float(u_k[1]), dt)
        deviation = float(np.linalg.norm(delayed.states[k + 1][:2] - x_star[:2]))
        norm_w = float(np.linalg.norm(w_k))
        if norm_w > 1e-9 and delays[k] > 0.0:
            ratios.append(deviation / (norm_w * dt))
            one_step.append(deviation)
        previous = u_k
    per_step = np.array(ratios)
    drift = np.linalg.norm(delayed.states[:, :2] - nominal.states[:, :2], axis=1)
    largest_one_step = max(one_step) if one_step else 0.0
    amplification = float(drift.max() / largest_one_step) if largest_one_step > 0 else 0.0
    return ClosedLoopGain(
        per_step=per_step,
        l_ctrl=float(np.percentile(per_step, 99)) if per_step.size else 0.0,
        l_ctrl_max=float(per_step.max()) if per_step.size else 0.0,
        amplification=amplification,
    )
