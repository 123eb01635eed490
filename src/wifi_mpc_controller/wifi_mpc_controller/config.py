"""Configuration of the NMPC / delay-compensated NMPC / Tube-MPC (section ``controller``).

Defaults are the paper's (section IV-A, VI-A): N = 10, h = 0.1 s,
Q = diag(10, 10, 1), R = diag(1, 0.5), v_max = 0.8 m/s. The paper does not give
omega_max; the default 2.0 rad/s is our choice (a typical small differential-drive
robot) and is documented in ``docs/controller.md``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from wifi_mpc_controller.resources import check_build_fits
from wifi_mpc_controller.timing import LinkTiming
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.run import DEFAULT_DT
from wifi_nmpc_common.schema import Section, setting, subsection
from wifi_nmpc_common.validation import require_number

VARIANTS = ("nmpc", "delay_compensated", "tube", "wireless_aware")
BACKENDS = ("rti", "ipopt", "fatrop")
INTEGRATORS = ("euler", "rk4")
TIGHTENINGS = ("state", "paper", "residual", "quantile")
DELAY_PREDICTIONS = ("twt", "constant")
PLAYBACKS = ("predicted", "acknowledged")
RESIDUAL_TIGHTENINGS = ("residual", "quantile")
INPUT_COSTS = ("deviation", "absolute")
RTI_QP_SOLVERS = ("daqp", "qpoases", "qrqp", "osqp", "piqp", "hpipm")

Matrix = tuple[tuple[float, ...], ...]

_PSD_TOLERANCE = 1e-12


def _as_matrix(field: str, value: object, size: int) -> Matrix:
    """Read a weight: a list of ``size`` diagonal entries or a ``size`` x ``size`` matrix."""
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        raise ConfigError(
            field, f"must be a list of {size} diagonal entries or a {size}x{size} matrix"
        )
    if len(value) != size:
        raise ConfigError(field, f"must have {size} rows (or {size} diagonal entries)")
    if all(not isinstance(item, Sequence) for item in value):
        diagonal = [require_number(f"{field}[{i}]", item) for i, item in enumerate(value)]
        matrix = np.diag(diagonal)
    else:
        rows = []
        for i, row in enumerate(value):
            if isinstance(row, (str, bytes)) or not isinstance(row, Sequence) or len(row) != size:
                raise ConfigError(f"{field}[{i}]", f"must be a row of {size} numbers")
            rows.append([require_number(f"{field}[{i}][{j}]", item) for j, item in enumerate(row)])
        matrix = np.array(rows, dtype=float)
    if not np.allclose(matrix, matrix.T, atol=1e-12):
        raise ConfigError(field, "must be symmetric")
    smallest = float(np.min(np.linalg.eigvalsh(matrix)))
    if smallest < -_PSD_TOLERANCE:
        raise ConfigError(
            field, f"must be positive semidefinite, smallest eigenvalue is {smallest:g}"
        )
    return tuple(tuple(float(x) for x in row) for row in matrix)


def _weight(size: int) -> Callable[[str, Any], Matrix]:
    return lambda field, value: _as_matrix(field, value, size)


@dataclass(frozen=True)
class ControllerConfig(Section):
    """Everything the OCP builder and the controllers need (section ``controller``).

    Each field's description, unit and range are declared below
    (:mod:`wifi_nmpc_common.schema`); ``docs/controller.md`` explains the
    choices. Cross-field rule: ``tau_max >= nominal_delay``.
    """

    FIELD = "controller"

    variant: str = setting(
        "nmpc",
        "nmpc (paper IV-A), delay_compensated (IV-B, state augmented with the previously "
        "applied input), tube (IV-C) or wireless_aware (packetized plan, TWT-aware effect "
        "time, slew limits, residual tube)",
        choices=VARIANTS,
    )
    horizon: int = setting(10, "prediction horizon N", "steps", low=1, high=500)
    dt: float = setting(
        DEFAULT_DT, "control period and prediction step h", "s", low=0.0, low_open=True
    )
    Q: Matrix = setting(
        ((10.0, 0.0, 0.0), (0.0, 10.0, 0.0), (0.0, 0.0, 1.0)),
        "state weight on the [px, py, theta] error (3 diagonal entries or 3x3, PSD)",
        parse=_weight(3),
    )
    R: Matrix = setting(
        ((1.0, 0.0), (0.0, 0.5)),
        "input weight (2 diagonal entries or 2x2, PSD) on u - u_ref (input_cost deviation) "
        "or on u (absolute, the paper's literal stage cost)",
        parse=_weight(2),
    )
    Q_terminal: Matrix | None = setting(
        None, "terminal weight on the final state error (3x3, PSD); null: Q", parse=_weight(3)
    )
    v_max: float = setting(0.8, "|v| <= v_max", "m/s", low=0.0, low_open=True)
    omega_max: float = setting(
        2.0,
        "|omega| <= omega_max (the paper is silent; our choice)",
        "rad/s",
        low=0.0,
        low_open=True,
    )
    backend: str = setting("rti", "solver backend (rti: fastest)", choices=BACKENDS)
    integrator: str = setting(
        "euler", "discretisation of eq. (1): euler (the paper's) or rk4", choices=INTEGRATORS
    )
    input_cost: str = setting(
        "deviation", "what R weighs: u - u_ref (deviation) or u (absolute)", choices=INPUT_COSTS
    )
    nominal_delay: float = setting(
        0.0,
        "delay the delay-compensated variant predicts; the model holds the previous input for "
        "min(nominal_delay, dt) of each step",
        "s",
        low=0.0,
    )
    tau_max: float = setting(
        0.0,
        "largest delay the delay-compensated variant guards the first predicted state against "
        "(P99 of the latency), >= nominal_delay",
        "s",
        low=0.0,
    )
    delta_p99: float = setting(
        0.0,
        "P99(|d - d_bar|) the tube uses (the state rule is derived for delta_p99 < dt; beyond, "
        "the input margins are clipped and flagged)",
        "s",
        low=0.0,
    )
    tightening: str = setting(
        "state",
        "state (derived from the deviation a held input causes), paper (epsilon = L_u * "
        "delta_P99 on both inputs), residual (slew limit x timing residual, wireless_aware) or "
        "quantile (measured one-step prediction error, wireless_aware)",
        choices=TIGHTENINGS,
    )
    obstacle_slack_weight: float = setting(
        1000.0,
        "0: hard obstacle constraints; > 0: soft, exact L1 penalty of this weight plus a "
        "quadratic term",
        "1/m",
        low=0.0,
    )
    clearance_buffer: float = setting(
        0.005,
        "extra clearance on every obstacle (absorbs solver tolerance and the Euler-vs-exact-arc "
        "mismatch)",
        "m",
        low=0.0,
        high=1.0,
    )
    max_iterations: int = setting(
        200, "iteration limit of the NLP backends (ipopt, fatrop)", low=1, high=100_000
    )
    rti_qp_solver: str = setting(
        "daqp",
        "QP solver of the RTI backend's condensed QP; hpipm: always the stage-structured QP",
        choices=RTI_QP_SOLVERS,
    )
    rti_condensing_horizon: int = setting(
        12,
        "horizons up to this are condensed (dense QP with rti_qp_solver); longer ones keep the "
        "states and solve the stage-structured QP with hpipm (time and memory linear in N); "
        "0: always hpipm, 500: always condensed",
        "steps",
        low=0,
        high=500,
    )
    rti_iterations: int = setting(
        1,
        "most SQP iterations per tick of the RTI backend (1: real-time iteration)",
        low=1,
        high=100,
    )
    rti_step_tolerance: float = setting(
        1e-10,
        "further RTI iterations stop once the step's largest entry is below this; 0 runs all",
        "input units",
        low=0.0,
    )
    stall_speed: float = setting(
        0.05,
        "a warm start whose planned speeds are all below this while the reference moves faster "
        "is stalled: the controller also solves from a moving seed; 0: off",
        "m/s",
        low=0.0,
    )
    reference_detour: bool = setting(
        True,
        "push reference points inside an obstacle's clearance disc sideways to its boundary "
        "(no deadlock with near-hard obstacle constraints)",
    )
    detour_margin: float = setting(
        0.03,
        "inflation of the clearance disc for the detour (below ~0.02 m the robot can meet the "
        "constraint head on under 90 ms delays and park)",
        "m",
        low=0.0,
        high=10.0,
    )
    packetized: bool = setting(
        False,
        "send the whole plan (inputs over the horizon, stamped) for the actuator's plan buffer "
        "instead of one command",
    )
    tube: bool = setting(
        False, "the tube's margins on delay_compensated or wireless_aware (tube: variant tube)"
    )
    delay_prediction: str = setting(
        "twt",
        "how wireless_aware predicts a plan's effect time: twt (the schedule in timing) or "
        "constant (nominal_delay)",
        choices=DELAY_PREDICTIONS,
    )
    playback: str = setting(
        "predicted",
        "what wireless_aware assumes the actuator plays: predicted (every plan arrives at its "
        "predicted effect time) or acknowledged (the robot's reports of the plans it received: "
        "reported plans from their arrival, unreported ones past their time lost)",
        choices=PLAYBACKS,
    )
    slew_limit: tuple[float, float] | None = setting(
        None,
        "[dv, domega] bound on |u_k - u_(k-1)| per step and on the jump from the input in "
        "effect; null: none",
        "m/s, rad/s",
        low=0.0,
        low_open=True,
    )
    coverage: float = setting(
        0.99,
        "level of the residual tube: the quantile rule's quantile and the timing quantile of "
        "the residual bound",
        low=0.5,
        high=0.9999,
    )
    residual_position: float = setting(
        0.0,
        "measured one-step position prediction error quantile (the quantile rule's obstacle "
        "margin; filled by the batch calibration)",
        "m",
        low=0.0,
    )
    residual_heading: float = setting(0.0, "the same for the heading", "rad", low=0.0)
    plan_step: int = setting(
        1,
        "wireless_aware: slots (control periods h) each OCP stage after the first spans; the "
        "plan sent repeats each stage's input over its slots (1 + (N - 1) plan_step slots: a "
        "longer plan for the same stages)",
        "slots",
        low=1,
        high=50,
    )
    reference_lead_min: int = setting(
        0,
        "least reference lead of wireless_aware (room for an online retune of its timing to a "
        "longer TWT wait, e.g. by the latency monitor; it only caps the effect slot)",
        "steps",
        low=0,
        high=500,
    )
    timing: LinkTiming = subsection(
        LinkTiming, "the link's schedule and service times (filled by calibrate: true)"
    )

    @property
    def tube_on(self) -> bool:
        """Whether the tube's margins apply (``variant: tube`` or ``tube: true``)."""
        return self.variant == "tube" or self.tube

    @functools.cached_property
    def reference_lead(self) -> int:
        """Slots by which a wireless-aware plan may start after its tick [steps]: the
        predicted effect time falls at most this many slots later (0 for the others;
        computed once per config: the controller reads it every tick)."""
        if self.variant != "wireless_aware":
            return 0
        worst = self.timing.worst_delay() if self.delay_prediction == "twt" else self.nominal_delay
        lead = max(math.floor(worst / self.dt + 1e-9), self.reference_lead_min)
        return max(0, min(self.horizon, lead))

    @property
    def hold_stages(self) -> int:
        """Stages of the OCP whose input acts for a per-tick time: 1 (the first) for
        ``wireless_aware``, else 0."""
        return 1 if self.variant == "wireless_aware" else 0

    @property
    def plan_slots(self) -> int:
        """Slots of the plan sent: N, or with ``plan_step`` m: 1 + (N - 1) m [steps]."""
        return 1 + (self.horizon - 1) * self.plan_step

    @property
    def reference_rows(self) -> int:
        """Reference states ``Controller.solve`` takes: :attr:`plan_slots` + 1 +
        :attr:`reference_lead` (the plan starts at the slot of its predicted effect time)."""
        return self.plan_slots + 1 + self.reference_lead

    @property
    def terminal_weight(self) -> Matrix:
        """The terminal weight in use: ``Q_terminal`` or, when unset, ``Q``."""
        return self.Q if self.Q_terminal is None else self.Q_terminal

    def check(self, field: str) -> None:
        """``tau_max >= nominal_delay``; no unsound combination (:func:`unsound_combination`);
        the horizon's build fits this machine's memory."""
        check_build_fits(f"{field}.horizon" if field else "horizon", self.backend, self.horizon)
        if self.tau_max < self.nominal_delay:
            name = f"{field}.tau_max" if field else "tau_max"
            raise ConfigError(
                name,
                f"must be in [nominal_delay, inf) = [{self.nominal_delay:g}, inf), "
                f"got {self.tau_max:g}",
            )
        reason = unsound_combination(self)
        if reason is not None:
            raise ConfigError(f"{field}.{reason[0]}" if field else reason[0], reason[1])

    def with_timing(self, timing: LinkTiming) -> ControllerConfig:
        """This config with the link's timing figures (``calibrate: true``)."""
        return ControllerConfig.from_dict({**self.to_dict(), "timing": timing.to_dict()})

    def with_residuals(self, position: float, heading: float) -> ControllerConfig:
        """This config with the measured prediction-error quantiles [m], [rad]."""
        data = {**self.to_dict(), "residual_position": position, "residual_heading": heading}
        return ControllerConfig.from_dict(data)

    def with_latency(
        self, d_bar: float, delta_p99: float, p99: float | None = None
    ) -> ControllerConfig:
        """This config with the latency figures filled in (``calibrate: true``).

        Args:
            d_bar: mean latency [s] -> ``nominal_delay``.
            delta_p99: P99(|d - d_bar|) [s] -> ``delta_p99``.
            p99: P99 of the latency [s] -> ``tau_max`` (default: d_bar).

        Raises:
            ConfigError: a figure is negative or not finite.
        """
        data = self.to_dict()
        data["nominal_delay"] = d_bar
        data["delta_p99"] = delta_p99
        data["tau_max"] = max(d_bar, d_bar if p99 is None else p99)
        return ControllerConfig.from_dict(data)


def unsound_combination(config: ControllerConfig) -> tuple[str, str] | None:
    """Why ``config`` combines options unsoundly: (field, reason), or None if it is sound.

    * ``delay_compensated`` + ``packetized``: its model holds the last command for
      the delay, but a plan buffer plays the previous plan's next inputs instead.
    * ``wireless_aware`` without ``packetized``: one command cannot carry the inputs
      of the slots after its predicted effect time (use ``delay_compensated``).
    * ``tube: true`` on ``nmpc`` or ``tube``: that is ``variant: tube``.
    * ``residual``/``quantile`` tightening outside ``wireless_aware``: they size the
      error left after the effect time is predicted; without the prediction a
      command is late by the whole delay d, not by the residual.
    * ``plan_step`` > 1 outside ``wireless_aware``: one command plays one slot.
    * ``residual`` without ``slew_limit``: the bound is the slew limit times the
      timing residual; with no limit the input may jump by 2 v_max (the ``state`` rule).
    """
    if config.variant == "delay_compensated" and config.packetized:
        return (
            "packetized",
            "cannot combine with variant delay_compensated: its model holds the last "
            "command for the delay, a plan buffer plays the previous plan; use "
            "variant wireless_aware",
        )
    if config.variant == "wireless_aware" and not config.packetized:
        return (
            "packetized",
            "must be true for variant wireless_aware: a single command cannot carry the "
            "inputs after its predicted effect time (use variant delay_compensated)",
        )
    if config.plan_step > 1 and config.variant != "wireless_aware":
        return (
            "plan_step",
            "must be 1 unless variant is wireless_aware: only a plan buffer plays the "
            "stages' inputs over their slots",
        )
    if config.tube and config.variant in ("nmpc", "tube"):
        return ("tube", "is for delay_compensated / wireless_aware; use variant: tube")
    if config.tightening in RESIDUAL_TIGHTENINGS and config.tube_on:
        if config.variant != "wireless_aware":
            return (
                "tightening",
                f"{config.tightening!r} needs variant wireless_aware: without the "
                "effect-time prediction a command is late by the whole delay",
            )
        if config.tightening == "residual" and config.slew_limit is None:
            return (
                "tightening",
                "'residual' bounds the error by slew_limit x timing residual; set slew_limit",
            )
    return None


MARGIN_VARIANTS = ("nmpc", "tube")
"""Variants whose OCPs differ only in the tube's margins (parameters of one build)."""

MARGIN_FIELDS = ("delta_p99", "tightening")
"""Fields that only move the tube's margins."""


MARGIN_ONLY_FIELDS = ("tube", "coverage", "residual_position", "residual_heading")
"""Fields that only move the margins of every variant."""


def structure_key(config: ControllerConfig) -> dict[str, Any]:
    """What the built OCP and solver depend on: ``config`` without its margin-only figures.

    Two configs with equal keys share one build
    (:meth:`~wifi_mpc_controller.controller.Controller.retune`): the standard NMPC
    and every calibration of the tube do. ``nmpc``/``tube`` become one variant
    (their margins are parameters), and ``nominal_delay``/``tau_max`` count only
    for the delay-compensated variant, whose model they are part of.
    """
    key = config.to_dict()
    for name in MARGIN_FIELDS + MARGIN_ONLY_FIELDS:
        key.pop(name)
    if config.variant != "wireless_aware":
        key.pop("timing")
        key.pop("delay_prediction")
    else:
        key["timing"] = config.reference_lead  # the figures are per-tick parameters
    if config.variant in MARGIN_VARIANTS:
        key["variant"] = "+".join(MARGIN_VARIANTS)
        key.pop("nominal_delay")
        key.pop("tau_max")
    return key


def structure_differences(built: ControllerConfig, wanted: ControllerConfig) -> list[str]:
    """Fields in which ``wanted`` changes the OCP structure of ``built`` (empty: none)."""
    a, b = structure_key(built), structure_key(wanted)
    return [name for name in a if a[name] != b.get(name)] + [name for name in b if name not in a]
