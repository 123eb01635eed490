"""How old the odometry of a control tick may be (pure).

At each tick the controller takes the newest odometry stamped at or before the
tick. :func:`odometry_verdict` says what to do with it: solve (fresh: at most
``max_age`` old), wait for a newer one (for up to ``wait_timeout`` wall
seconds), brake (stale: older than ``max_age`` after the wait; the controller
node then sends the zero command of :func:`stale_brake` and reports ERROR), or
solve with a measurement stamped after the tick (ahead: only a replayed bag
delivers those).
"""

from __future__ import annotations

from enum import StrEnum

import numpy as np
from numpy.typing import ArrayLike

from wifi_mpc_controller.controller import ControlResult, Fallback
from wifi_mpc_controller.ocp import INPUT_SIZE


class OdomVerdict(StrEnum):
    """What a tick does with its odometry."""

    FRESH = "fresh"
    WAIT = "wait"
    STALE = "stale"
    AHEAD = "ahead"


def odometry_verdict(
    tick_ns: int, odom_ns: int, max_age_ns: int, waited: float, wait_timeout: float
) -> OdomVerdict:
    """The verdict on odometry stamped ``odom_ns`` for the tick at ``tick_ns`` [ns].

    Args:
        max_age_ns: the oldest odometry a tick solves with [ns] (``max_odom_age``).
        waited: wall time the tick has waited so far [s].
        wait_timeout: wall time a tick waits for fresh odometry [s].
    """
    age_ns = tick_ns - odom_ns
    if 0 <= age_ns <= max_age_ns:
        return OdomVerdict.FRESH
    if waited < wait_timeout:
        return OdomVerdict.WAIT
    return OdomVerdict.STALE if age_ns > max_age_ns else OdomVerdict.AHEAD


def stale_status(age: float, max_age: float) -> str:
    """The status text of a tick that brakes on stale odometry (``age``, ``max_age`` [s])."""
    return f"stale_odometry: {age:.3f} s old > max_odom_age {max_age:g} s; braking"


def stale_brake(state: ArrayLike, horizon: int, status: str) -> ControlResult:
    """The result of a tick that brakes without solving: zero command, fallback ``brake``.

    Args:
        state: the last known state [m, m, rad] (held as the "plan").
        horizon: N of the controller (shapes of the predicted arrays).
        status: the status text (:func:`stale_status`).
    """
    x = np.asarray(state, dtype=float)
    hold = np.where(np.isfinite(x), x, 0.0)
    return ControlResult(
        u=np.zeros(INPUT_SIZE),
        success=False,
        status=status,
        fallback=Fallback.BRAKE,
        cost=float("nan"),
        solve_time=0.0,
        predicted_states=np.tile(hold, (horizon + 1, 1)),
        predicted_inputs=np.zeros((horizon, INPUT_SIZE)),
    )
