"""Constraint tightening of the Tube-MPC (paper IV-C), derived from delta_P99.

Two rules, selected by ``ControllerConfig.tightening``:

``paper`` (labelled, the paper's literal rule, eq. 6):
    epsilon = L_u * delta_P99 with L_u = ||B(x)||_inf = 1, subtracted from both
    input limits: v_max - epsilon [m/s], omega_max - epsilon [rad/s]. The paper
    mixes units here (delta_P99 is in seconds, the limits in m/s and rad/s), and
    it leaves the obstacle (state) constraints untightened. Kept for comparison.

``state`` (default, derived from the deviation a held previous input causes):
    While a command is late by up to Delta <= delta_P99 relative to the nominal
    delay, the plant runs the previous input u_prev instead of the planned u.
    Over that window the two motions differ by at most

    * heading:  e_theta = |omega_prev - omega| * Delta <= 2 omega_max delta_P99 [rad]
    * position: |v_prev b(theta_prev) - v b(theta)| * Delta <= 2 v_max delta_P99 [m]
      (b(theta) = [cos theta, sin theta], unit length),

    and for the rest of the step (at most h) both run the same input with a
    heading apart by e_theta, which moves the positions apart by at most
    v_max * e_theta * h (|b(a) - b(c)| <= |a - c|). The one-step position
    deviation is therefore bounded by

        e_p = 2 v_max delta_P99 (1 + omega_max h)   [m],

    which is the obstacle margin: every predicted position keeps e_p more
    clearance. The controller re-plans from the measured state each step, so
    the deviation does not accumulate along the plan (a constant tube). The
    inputs keep the headroom to remove that deviation over the horizon, N steps
    of h, so the plan re-computed from the deviated state stays feasible and can
    steer back onto the nominal by its end:

        v margin     = e_p / (N h)                  [m/s]
        omega margin = 2 omega_max delta_P99 / (N h) [rad/s].

    (The earlier form, e / h, demanded the recovery within ONE step: at
    delta_P99 ~ 90 ms it cut the limits to 10 % and the robot crawled. Removing
    the deviation over N h is what the constant-tube argument needs: the next
    plans re-plan from the measured state anyway.) The tightened set is non-empty
    while delta_P99 < N h / (2 (1 + omega_max h)) (v) and delta_P99 < N h / 2
    (omega): N times the paper's feasibility bound (8), delta_P99 < h / (2 L_u),
    which still applies to the one-step deviation bound e_p. Beyond it the input
    margins are clipped so that ``MIN_INPUT_FRACTION`` of each limit remains, and
    the result is flagged ``clipped``.

Both margins vanish at delta_P99 = 0 and grow with it. Non-tube variants use no
margins.

``residual`` (wireless-aware controller, written-down bound):
    The plan buffer plays the previous plans until the new plan takes effect at
    t_e, which the controller predicts; the residual timing error is
    delta = P(coverage) of |t_e - t_e_hat| (``timing.service_spread``, the
    service-time spread: the TWT release is deterministic). While the effect is
    late or early by up to delta, the played input differs from the predicted one
    by the jump at the switch, which the OCP's slew rows bound by
    (dv, domega) = ``slew_limit`` (the first played input against the input in
    effect). Starting from the same state, over that window the heading drifts by
    at most domega * delta and the positions by dv * delta + v_max domega delta^2 / 2;
    until a plan computed from the deviated state takes effect (at most
    T_c = h + the worst predicted delay later) the heading error moves the positions
    apart by at most v_max * domega * delta * T_c more. So

        e_p = delta (dv + v_max domega (delta / 2 + T_c))   [m]
        e_theta = domega delta                             [rad]

    with the recovery headroom of the ``state`` rule (e_p / (N h), e_theta / (N h)).
    It holds for the packets whose timing error is within delta (the stated
    coverage per packet); a lost plan is not covered (its successor replaces it
    one period later; the measured error of the ``quantile`` rule includes losses).

``quantile`` (wireless-aware controller, conformal style):
    The obstacle margin is the finite-sample quantile of the one-step position
    prediction error |x(t_{k+1}) - x_hat(t_{k+1} | t_k)| measured on calibration
    rollouts (their own seeds' streams, none of the evaluated ones): the
    ceil((n + 1) coverage)-th smallest of n scores (``residual_position``), the
    heading's likewise; input headroom as above. Consecutive errors of a rollout
    are correlated, not exchangeable, so the nominal coverage is checked on
    held-out rollouts (tests/controller/test_wireless.py, docs/controller.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from wifi_mpc_controller.config import ControllerConfig

MIN_INPUT_FRACTION = 0.1
"""Fraction of each input limit kept when a margin would empty the input set."""

UNICYCLE_L_U = 1.0
"""||B(x)||_inf of the unicycle input Jacobian (see analysis.input_lipschitz_bound)."""


@dataclass(frozen=True)
class Margins:
    """Tightening used by one controller.

    Attributes:
        obstacle: extra clearance added to every obstacle radius [m].
        v: subtracted from v_max [m/s].
        omega: subtracted from omega_max [rad/s].
        clipped: an input margin was clipped to keep the input set non-empty.
    """

    obstacle: float = 0.0
    v: float = 0.0
    omega: float = 0.0
    clipped: bool = False

    def to_dict(self) -> dict[str, float]:
        """The form carried in ``ControlResult.margins``."""
        return {"obstacle": self.obstacle, "v": self.v, "omega": self.omega}


def state_rule_margins(
    delta_p99: float, dt: float, v_max: float, omega_max: float, horizon: int = 1
) -> tuple[float, float, float]:
    """Unclipped margins of the ``state`` rule: (obstacle [m], v [m/s], omega [rad/s]).

    Args:
        delta_p99: P99(|d - d_bar|) [s].
        dt: control period h [s].
        v_max: speed limit [m/s].
        omega_max: turn-rate limit [rad/s].
        horizon: steps N over which the deviation is to be recovered (the input margins
            are the deviations divided by N h).
    """
    heading_deviation = 2.0 * omega_max * delta_p99
    position_deviation = 2.0 * v_max * delta_p99 * (1.0 + omega_max * dt)
    recovery_time = horizon * dt
    return position_deviation, position_deviation / recovery_time, heading_deviation / recovery_time


def paper_rule_margins(delta_p99: float, l_u: float = UNICYCLE_L_U) -> tuple[float, float, float]:
    """Unclipped margins of the paper's rule: (0 [m], epsilon, epsilon), epsilon = L_u delta_P99."""
    epsilon = l_u * delta_p99
    return 0.0, epsilon, epsilon


def residual_bound(config: ControllerConfig) -> tuple[float, float]:
    """The ``residual`` rule's one-step deviation bound (e_p [m], e_theta [rad])."""
    if config.slew_limit is None:
        return math.inf, math.inf
    dv, domega = config.slew_limit
    delta = config.timing.service_spread
    settle = config.dt + config.timing.worst_delay()
    position = delta * (dv + config.v_max * domega * (0.5 * delta + settle))
    return position, domega * delta


def tube_margins(config: ControllerConfig) -> Margins:
    """The margins ``config`` asks for (zero unless the tube is on, see ``tube_on``)."""
    if not config.tube_on:
        return Margins()
    recovery = config.horizon * config.dt
    if config.tightening in ("residual", "quantile"):
        if config.tightening == "residual":
            position, heading = residual_bound(config)
        else:
            position, heading = config.residual_position, config.residual_heading
        return Margins(
            obstacle=position,
            v=min(position / recovery, (1.0 - MIN_INPUT_FRACTION) * config.v_max),
            omega=min(heading / recovery, (1.0 - MIN_INPUT_FRACTION) * config.omega_max),
        )
    if config.delta_p99 == 0.0:
        return Margins()
    if config.tightening == "paper":
        obstacle, v_margin, omega_margin = paper_rule_margins(config.delta_p99)
    else:
        obstacle, v_margin, omega_margin = state_rule_margins(
            config.delta_p99, config.dt, config.v_max, config.omega_max, config.horizon
        )
    v_cap = (1.0 - MIN_INPUT_FRACTION) * config.v_max
    omega_cap = (1.0 - MIN_INPUT_FRACTION) * config.omega_max
    clipped = v_margin > v_cap or omega_margin > omega_cap
    return Margins(
        obstacle=obstacle,
        v=min(v_margin, v_cap),
        omega=min(omega_margin, omega_cap),
        clipped=clipped,
    )
