"""The controller's per-tick preparation of the OCP's inputs, on the solve path.

Used by :meth:`wifi_mpc_controller.controller.Controller.solve` every tick, so each
is written for a few microseconds at N ~ 10 (plain Python on the few scalars, or one
numpy gather through indices built once) and gives the same floats as the plain
numpy formula it replaces (tests/controller/test_tick_inputs.py compares them):

* :func:`continuous_reference`: reference headings made continuous and within pi of
  the measured heading;
* :class:`PlanShift`: a plan moved k slots earlier, its last row repeated (the warm
  start and the shifted-plan fallback);
* :func:`near_discs`: whether any detour disc reaches the reference's rows 1..N at all
  (the detour itself, :func:`wifi_mpc_controller.detour.detour_reference`, is skipped
  when none does);
* :func:`pursuit_plan`: the moving seed of a stalled warm start (re-seeding).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from wifi_mpc_controller.backends import Plan
from wifi_mpc_controller.detour import pursuit_inputs
from wifi_mpc_controller.ocp import INPUT_SIZE, STATE_SIZE, StageModel

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

_TWO_PI = 2.0 * math.pi


def continuous_reference(reference_states: FloatArray, heading: float) -> FloatArray:
    """A copy of ``reference_states`` (R, 3) with continuous headings within pi of
    ``heading`` [rad]: each jump between rows is taken modulo 2 pi, then the whole
    column is moved by the whole turns between its first row and ``heading``.

    The same floats as ``h[1:] -= 2 pi cumsum(round(diff(h) / 2 pi))`` followed by
    ``h += 2 pi round((heading - h[0]) / 2 pi)`` (round halves to even in both), in
    plain Python over the R scalars: a row is rewritten only once a jump of more
    than half a turn has occurred before it (else it would change by 0.0, and the
    final addition of the offset, never -0.0, turns any -0.0 into 0.0 either way).
    """
    headings = reference_states[:, 2].tolist()
    previous = headings[0]
    turns = 0  # whole turns removed so far
    changed = False
    for index in range(1, len(headings)):
        value = headings[index]
        jump = (value - previous) / _TWO_PI
        if jump > 0.5 or jump < -0.5:  # round(jump) != 0
            turns += round(jump)
        if turns:
            headings[index] = value - _TWO_PI * turns
            changed = True
        previous = value
    continuous = reference_states.copy()
    if changed:
        continuous[:, 2] = headings
    continuous[:, 2] += _TWO_PI * round((heading - headings[0]) / _TWO_PI)
    return continuous


def near_discs(reference_states: FloatArray, discs: Sequence[tuple[float, float, float]]) -> bool:
    """Some disc (x [m], y [m], radius^2 [m^2]) comes nearer than its radius to the
    bounding box of rows 1..N of ``reference_states``.

    False means no row is strictly inside any disc: a row's squared distance to a
    centre is at least the box's (floating-point subtraction and squaring are
    monotone), so the test is conservative.
    """
    xs, ys = reference_states[1:, 0].tolist(), reference_states[1:, 1].tolist()
    low_x, high_x, low_y, high_y = min(xs), max(xs), min(ys), max(ys)
    for cx, cy, radius_squared in discs:
        dx = max(low_x - cx, 0.0, cx - high_x)
        dy = max(low_y - cy, 0.0, cy - high_y)
        if dx * dx + dy * dy < radius_squared:
            return True
    return False


def _shift_rows(rows: int, width: int, k: int) -> IntArray:
    """Flat indices (rows, width) into a C-ordered (rows, width) array of its rows
    k, k+1, ..., rows-1 followed by the last row k times."""
    source = np.minimum(np.arange(rows) + k, rows - 1)
    index: IntArray = (source[:, None] * width + np.arange(width)).astype(np.intp)
    return index


class PlanShift:
    """Plans of a horizon moved k slots earlier (the last row repeated k times).

    The same arrays as ``vstack([a[k:], repeat(a[-1:], k, axis=0)])`` for the states,
    inputs and slacks, each by one gather through flat indices built once per k.
    """

    def __init__(self, horizon: int, state_size: int, input_size: int, slack_size: int) -> None:
        self._shapes = ((horizon + 1, state_size), (horizon, input_size), (horizon, slack_size))
        self._indices: dict[int, tuple[IntArray, ...]] = {}

    def __call__(self, plan: Plan, k: int) -> Plan:
        """``plan`` shifted by ``k`` >= 0 slots, as new (contiguous) arrays."""
        indices = self._indices.get(k)
        if indices is None:
            indices = tuple(_shift_rows(rows, width, k) for rows, width in self._shapes)
            self._indices[k] = indices
        states, inputs, slacks = (
            np.ascontiguousarray(array).ravel()[index]
            for array, index in zip((plan.states, plan.inputs, plan.slacks), indices, strict=True)
        )
        return Plan(states=states, inputs=inputs, slacks=slacks)


def pursuit_plan(
    model: StageModel,
    rollout: ca.Function,
    z_init: FloatArray,
    targets: FloatArray,
    bounds: tuple[FloatArray, FloatArray],
    hold: FloatArray | None = None,
) -> Plan:
    """Inputs steering from ``z_init`` through the points ``targets`` (N, 2) [m].

    Pure pursuit, one target per step: turn towards the next point (rate within the
    tightened omega bound) and drive at the speed that reaches it in one step (within
    the v bound, scaled by the cosine of the heading error), on the exact unicycle
    arc. The states are the model's rollout of those inputs, so the guess is
    dynamically consistent and moves (v > 0), where the unicycle linearisation is
    controllable. ``rollout``: ``model.step.mapaccum(N)`` (built once by the caller);
    ``bounds``: the tightened input box (lower, upper) [m/s, rad/s];
    ``hold``: the wireless-aware tick's hold parameters (None: every stage acts for h).
    """
    lower, upper = bounds
    config = model.config
    dt, n = config.dt, config.horizon
    # how long each stage's input acts (wireless-aware: the hold stages' a_k)
    acting = [dt] * n
    if hold is not None:
        for k, duration in enumerate(hold[0::2].tolist()):
            acting[k] = duration
    held = z_init[STATE_SIZE:] if model.augmented else np.zeros(INPUT_SIZE)
    inputs = pursuit_inputs(z_init[:STATE_SIZE], held, targets, acting, dt, lower, upper)
    if hold is None:
        trajectory = np.asarray(rollout(z_init, inputs.T), dtype=float).T
        states = np.vstack([z_init, trajectory])
    else:
        states = model.rollout(z_init, inputs, hold)
    return Plan(states=states, inputs=inputs, slacks=np.zeros((n, model.ns)))
