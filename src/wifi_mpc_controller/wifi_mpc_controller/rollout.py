"""A minimal closed loop for the controller's own benchmark and analysis (pure).

The plant here is the exact unicycle arc (closed form of eq. 1 under a constant
input, :func:`wifi_nmpc_common.world.dynamics.integrate_arc`); a command computed
at t_k takes effect after ``delays[k]`` [s] (< h), the previous command running
until then. The full plant with loss, stale
commands and timeouts is ``unicycle_sim.plant``; this loop exists so the
analysis functions (L_ctrl, eq. 7) need no plant package.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from wifi_mpc_controller.controller import Controller
from wifi_nmpc_common.world.dynamics import integrate_arc

FloatArray = NDArray[np.float64]
ReferenceFunction = Callable[[FloatArray], FloatArray]
StepFunction = Callable[[FloatArray, float, float, float], FloatArray]


@dataclass(frozen=True)
class LoopRecord:
    """What a closed-loop run produced (k = 0 .. steps-1).

    Attributes:
        states: (steps+1, 3) true states [m, m, rad].
        inputs: (steps, 2) commands [m/s, rad/s].
        reference: (steps+1, 3) reference states at the same times.
        solve_times: (steps,) wall time of each controller call [s].
        success: (steps,) solver converged.
        fallbacks: the fallback text of each step.
    """

    states: FloatArray
    inputs: FloatArray
    reference: FloatArray
    solve_times: FloatArray
    success: NDArray[np.bool_]
    fallbacks: tuple[str, ...]

    @property
    def rmse(self) -> float:
        """Position RMSE against the time-indexed reference [m] (steps 1 .. end)."""
        error = self.states[1:, :2] - self.reference[1:, :2]
        return float(np.sqrt(np.mean(np.sum(error**2, axis=1))))


def run_closed_loop(
    controller: Controller,
    reference_states: ReferenceFunction,
    reference_inputs: ReferenceFunction,
    initial_state: FloatArray,
    steps: int,
    delays: FloatArray | None = None,
    plant_step: StepFunction = integrate_arc,
) -> LoopRecord:
    """Run ``steps`` control periods of ``controller`` against an exact-arc plant.

    Args:
        controller: the controller (its plan state is reset first).
        reference_states: times (n,) [s] -> states (n, 3).
        reference_inputs: times (n,) [s] -> feed-forward inputs (n, 2).
        initial_state: (3,) [m, m, rad].
        steps: number of control periods.
        delays: (steps,) per-command delay [s] in [0, h); None = no delay.
        plant_step: (state, v, omega, duration) -> state; default the exact arc.
    """
    config = controller.config
    dt, n = config.dt, config.horizon
    controller.reset()
    state = np.asarray(initial_state, dtype=float).copy()
    u_prev = np.zeros(2)
    states = [state.copy()]
    inputs, times, success, fallbacks = [], [], [], []
    for k in range(steps):
        horizon_times = (k + np.arange(n + 1, dtype=float)) * dt
        result = controller.solve(
            state,
            reference_states(horizon_times),
            reference_inputs(horizon_times[:n]),
            u_prev,
        )
        delay = 0.0 if delays is None else float(delays[k])
        if delay > 0.0:
            state = plant_step(state, float(u_prev[0]), float(u_prev[1]), delay)
        state = plant_step(state, float(result.u[0]), float(result.u[1]), dt - delay)
        u_prev = result.u
        states.append(state.copy())
        inputs.append(result.u)
        times.append(result.solve_time)
        success.append(result.success)
        fallbacks.append(result.fallback)
    return LoopRecord(
        states=np.array(states),
        inputs=np.array(inputs),
        reference=reference_states(np.arange(steps + 1, dtype=float) * dt),
        solve_times=np.array(times),
        success=np.array(success, dtype=bool),
        fallbacks=tuple(fallbacks),
    )
