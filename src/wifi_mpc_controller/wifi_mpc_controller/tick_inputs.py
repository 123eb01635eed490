"""The controller's per-tick preparation of the OCP's inputs, on the solve path.

Used by :meth:`wifi_mpc_controller.controller.Controller.solve` every tick, so each
is written for a few microseconds at N ~ 10 (plain Python on the few scalars) and
gives the same floats as the plain numpy formula it replaces
(tests/controller/test_tick_inputs.py compares them):

* :func:`continuous_reference`: reference headings made continuous and within pi of
  the measured heading;
* :func:`near`: whether any detour disc reaches the reference's rows 1..N at all (the
  detour itself, :func:`wifi_mpc_controller.detour.detour_reference`, is skipped when
  none does);
* :func:`clip_inputs`: the command within its limits.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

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


def near(
    reference_states: FloatArray, discs: Sequence[tuple[float, float, float]], margin: float
) -> bool:
    """Some disc (x [m], y [m], clearance radius [m]), inflated by ``margin`` [m], comes
    nearer than that radius to the bounding box of rows 1..N of ``reference_states``.

    False means no row is strictly inside any inflated disc (the test of
    :func:`~wifi_mpc_controller.detour.detour_reference`, on the same squared radius): a
    row's squared distance to a centre is at least the box's (floating-point subtraction
    and squaring are monotone), so the test is conservative.
    """
    xs, ys = reference_states[1:, 0].tolist(), reference_states[1:, 1].tolist()
    low_x, high_x, low_y, high_y = min(xs), max(xs), min(ys), max(ys)
    for cx, cy, clearance in discs:
        radius = clearance + margin
        dx = max(low_x - cx, 0.0, cx - high_x)
        dy = max(low_y - cy, 0.0, cy - high_y)
        if dx * dx + dy * dy < radius * radius:
            return True
    return False


def clip_inputs(inputs: FloatArray, lower: FloatArray, upper: FloatArray) -> FloatArray:
    """``inputs`` within [lower, upper] per column, a new array: the floats of
    ``np.clip`` (max, then min), with two ufunc calls instead of its wrapper."""
    clipped: FloatArray = np.minimum(np.maximum(inputs, lower), upper)
    return clipped


# The warm start's shift (one flat gather per array, indices built once per shift) is
# :meth:`wifi_mpc_controller.plan_grid.PlanGrid.shifted_plan`: one home for every plan_step.
