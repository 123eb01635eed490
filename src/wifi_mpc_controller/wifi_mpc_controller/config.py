"""Configuration of the NMPC / delay-compensated NMPC / Tube-MPC (section ``controller``).

Defaults are the paper's (section IV-A, VI-A): N = 10, h = 0.1 s,
Q = diag(10, 10, 1), R = diag(1, 0.5), v_max = 0.8 m/s. The paper does not give
omega_max; the default 2.0 rad/s is our choice (a typical small differential-drive
robot) and is documented in ``docs/controller.md``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from wifi_mpc_controller.timing import LinkTiming
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.run import DEFAULT_DT
from wifi_nmpc_common.validation import (
    reject_unknown_keys,
    require_choice,
    require_int,
    require_mapping,
    require_non_negative,
    require_number,
    require_positive,
    require_range,
)

VARIANTS = ("nmpc", "delay_compensated", "tube", "wireless_aware")
BACKENDS = ("rti", "ipopt", "fatrop")
INTEGRATORS = ("euler", "rk4")
TIGHTENINGS = ("state", "paper", "residual", "quantile")
DELAY_PREDICTIONS = ("twt", "constant")
RESIDUAL_TIGHTENINGS = ("residual", "quantile")
INPUT_COSTS = ("deviation", "absolute")
RTI_QP_SOLVERS = ("daqp", "qpoases", "qrqp", "osqp", "piqp")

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


def _matrix_to_list(matrix: Matrix) -> list[list[float]]:
    return [list(row) for row in matrix]


@dataclass(frozen=True)
class ControllerConfig:
    """Everything the OCP builder and the controllers need (section ``controller``).

    Attributes:
        variant: ``nmpc`` (paper IV-A), ``delay_compensated`` (IV-B, state augmented
            with the previously applied input), ``tube`` (IV-C) or ``wireless_aware``
            (packetized plan, per-tick predicted effect time, slew limits; see
            ``docs/controller.md``).
        horizon: prediction horizon N [steps], >= 1.
        dt: control period and prediction step h [s].
        Q: state weight on [px, py, theta] error (3x3, PSD).
        R: input weight (2x2, PSD) on ``u - u_ref`` (``input_cost: deviation``,
            default) or on ``u`` itself (``input_cost: absolute``, the paper's
            literal stage cost, which biases the speed down).
        Q_terminal: terminal weight on the final state error (3x3, PSD); default Q.
        v_max: |v| <= v_max [m/s].
        omega_max: |omega| <= omega_max [rad/s] (paper silent; default 2.0).
        backend: solver backend, ``rti`` (default, fastest), ``ipopt`` or ``fatrop``.
        integrator: ``euler`` (the paper's) or ``rk4`` discretisation of eq. (1).
        nominal_delay: delay the delay-compensated variant predicts [s], >= 0; the
            model holds the previous input for min(nominal_delay, dt) of each step
            (a delay of a whole step or more: the new command acts from the next step).
        tau_max: largest delay the delay-compensated variant guards the first
            predicted state against [s], >= nominal_delay (P99 of the latency).
        delta_p99: P99(|d - d_bar|) used by the tube [s], >= 0 (the ``state`` rule is
            derived for delta_p99 < dt; beyond, and whenever an input set would
            empty, the input margins are clipped and flagged).
        tightening: ``state`` (default, derived from the deviation a held input
            causes) or ``paper`` (epsilon = L_u * delta_P99 on both inputs).
        obstacle_slack_weight: 0 = hard obstacle constraints; > 0 = soft with an
            exact L1 penalty of this weight plus a quadratic term [1/m].
        clearance_buffer: extra clearance on every obstacle [m] (default 5 mm): absorbs
            solver tolerance and the Euler-vs-exact-arc mismatch, so a plan that
            touches a constraint does not count as a violation of the true disc.
        max_iterations: iteration limit of the NLP backends (ipopt, fatrop).
        rti_qp_solver: QP solver of the RTI backend: ``daqp`` (default), ``qpoases``,
            ``qrqp``, ``osqp`` or ``piqp``.
        rti_iterations: most SQP iterations per tick of the RTI backend (1 = real-time
            iteration, the default).
        rti_step_tolerance: further iterations stop once the step's largest entry is
            below this [input units]; 0 runs all ``rti_iterations``.
        stall_speed: a warm start whose planned speeds are all below this [m/s] while
            the reference moves faster is "stalled": the controller also solves from
            a moving seed and keeps the cheaper answer; 0 = off (default 0.05).
        reference_detour: push the reference points inside an obstacle's clearance
            disc (inflated by ``detour_margin``) sideways to its boundary, so that
            (near-)hard obstacle constraints do not deadlock (default true).
        detour_margin: inflation of the clearance disc for the detour [m] (default
            0.03), in [0, 10]; below ~0.02 m the robot can still meet the constraint
            head on under 90 ms delays and park (docs/controller.md).
        packetized: send the whole plan (inputs over the horizon, stamped) for the
            actuator's plan buffer instead of one command (default false).
        tube: add the tube's margins to ``delay_compensated`` or ``wireless_aware``
            (``variant: tube`` is the paper's tube on the plain NMPC).
        delay_prediction: how ``wireless_aware`` predicts a plan's effect time:
            ``twt`` (the schedule in ``timing``) or ``constant`` (``nominal_delay``).
        slew_limit: ``[dv m/s, domega rad/s]`` bound on |u_k - u_{k-1}| per step (and
            on the jump from the input in effect), or None (no limit).
        coverage: level of the residual tube [-] in (0, 1): the quantile of the
            ``quantile`` rule and the timing quantile of the ``residual`` bound.
        residual_position: measured one-step position prediction error quantile
            [m] (the ``quantile`` rule's obstacle margin; filled by calibration).
        residual_heading: the same for the heading [rad].
        timing: the link's schedule and service times (:class:`LinkTiming`).
    """

    variant: str = "nmpc"
    horizon: int = 10
    dt: float = DEFAULT_DT
    Q: Matrix = ((10.0, 0.0, 0.0), (0.0, 10.0, 0.0), (0.0, 0.0, 1.0))
    R: Matrix = ((1.0, 0.0), (0.0, 0.5))
    Q_terminal: Matrix | None = None
    v_max: float = 0.8
    omega_max: float = 2.0
    backend: str = "rti"
    integrator: str = "euler"
    input_cost: str = "deviation"
    nominal_delay: float = 0.0
    tau_max: float = 0.0
    delta_p99: float = 0.0
    tightening: str = "state"
    obstacle_slack_weight: float = 1000.0
    clearance_buffer: float = 0.005
    max_iterations: int = 200
    rti_qp_solver: str = "daqp"
    rti_iterations: int = 1
    rti_step_tolerance: float = 1e-10
    stall_speed: float = 0.05
    reference_detour: bool = True
    detour_margin: float = 0.03
    packetized: bool = False
    tube: bool = False
    delay_prediction: str = "twt"
    slew_limit: tuple[float, float] | None = None
    coverage: float = 0.99
    residual_position: float = 0.0
    residual_heading: float = 0.0
    timing: LinkTiming = field(default_factory=LinkTiming)

    @property
    def tube_on(self) -> bool:
        """Whether the tube's margins apply (``variant: tube`` or ``tube: true``)."""
        return self.variant == "tube" or self.tube

    @property
    def reference_lead(self) -> int:
        """Slots by which a wireless-aware plan may start after its tick [steps]: the
        predicted effect time falls at most this many slots later (0 for the others)."""
        if self.variant != "wireless_aware":
            return 0
        worst = self.timing.worst_delay() if self.delay_prediction == "twt" else self.nominal_delay
        return max(0, min(self.horizon, math.floor(worst / self.dt + 1e-9)))

    @property
    def hold_stages(self) -> int:
        """Stages of the OCP whose input acts for a per-tick time: 1 (the first) for
        ``wireless_aware``, else 0."""
        return 1 if self.variant == "wireless_aware" else 0

    @property
    def reference_rows(self) -> int:
        """Reference states :meth:`Controller.solve` takes: N + 1 + :attr:`reference_lead`
        (the plan starts at the slot of its predicted effect time)."""
        return self.horizon + 1 + self.reference_lead

    @property
    def terminal_weight(self) -> Matrix:
        """The terminal weight in use: ``Q_terminal`` or, when unset, ``Q``."""
        return self.Q if self.Q_terminal is None else self.Q_terminal

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], field: str = "controller") -> ControllerConfig:
        """Validate ``data`` (unknown keys rejected) and build the config.

        Raises:
            ConfigError: naming the dotted field and its allowed range.
        """
        data = require_mapping(field, data)
        known = [f for f in cls.__dataclass_fields__]
        reject_unknown_keys(field, data, known)
        defaults = cls()

        def get(name: str) -> Any:
            return data.get(name, getattr(defaults, name))

        def path(name: str) -> str:
            return f"{field}.{name}" if field else name

        variant = require_choice(path("variant"), get("variant"), VARIANTS)
        horizon = require_int(path("horizon"), get("horizon"), low=1, high=500)
        dt = require_positive(path("dt"), get("dt"))
        q_matrix = _as_matrix(path("Q"), get("Q"), 3)
        r_matrix = _as_matrix(path("R"), get("R"), 2)
        raw_terminal = data.get("Q_terminal")
        q_terminal = (
            None if raw_terminal is None else _as_matrix(path("Q_terminal"), raw_terminal, 3)
        )
        v_max = require_positive(path("v_max"), get("v_max"))
        omega_max = require_positive(path("omega_max"), get("omega_max"))
        backend = require_choice(path("backend"), get("backend"), BACKENDS)
        integrator = require_choice(path("integrator"), get("integrator"), INTEGRATORS)
        input_cost = require_choice(path("input_cost"), get("input_cost"), INPUT_COSTS)
        nominal_delay = require_non_negative(path("nominal_delay"), get("nominal_delay"))
        tau_max = require_non_negative(path("tau_max"), get("tau_max"))
        if tau_max < nominal_delay:
            raise ConfigError(
                path("tau_max"),
                f"must be in [nominal_delay, inf) = [{nominal_delay:g}, inf), got {tau_max:g}",
            )
        delta_p99 = require_non_negative(path("delta_p99"), get("delta_p99"))
        tightening = require_choice(path("tightening"), get("tightening"), TIGHTENINGS)
        slack = require_non_negative(path("obstacle_slack_weight"), get("obstacle_slack_weight"))
        clearance_buffer = require_range(
            path("clearance_buffer"), get("clearance_buffer"), 0.0, 1.0
        )
        max_iterations = require_int(path("max_iterations"), get("max_iterations"), 1, 100000)
        rti_qp_solver = require_choice(path("rti_qp_solver"), get("rti_qp_solver"), RTI_QP_SOLVERS)
        rti_iterations = require_int(path("rti_iterations"), get("rti_iterations"), 1, 100)
        rti_step_tolerance = require_non_negative(
            path("rti_step_tolerance"), get("rti_step_tolerance")
        )
        stall_speed = require_non_negative(path("stall_speed"), get("stall_speed"))
        reference_detour = get("reference_detour")
        if not isinstance(reference_detour, bool):
            raise ConfigError(path("reference_detour"), "must be true or false")
        detour_margin = require_range(path("detour_margin"), get("detour_margin"), 0.0, 10.0)
        flags = {}
        for name in ("packetized", "tube"):
            flags[name] = get(name)
            if not isinstance(flags[name], bool):
                raise ConfigError(path(name), "must be true or false")
        delay_prediction = require_choice(
            path("delay_prediction"), get("delay_prediction"), DELAY_PREDICTIONS
        )
        raw_slew = get("slew_limit")
        slew_limit = None
        if raw_slew is not None:
            if isinstance(raw_slew, (str, bytes)) or not isinstance(raw_slew, Sequence):
                raise ConfigError(path("slew_limit"), "must be [dv m/s, domega rad/s] or null")
            if len(raw_slew) != 2:
                raise ConfigError(path("slew_limit"), "must be [dv m/s, domega rad/s] or null")
            slew_limit = (
                require_positive(path("slew_limit[0]"), raw_slew[0]),
                require_positive(path("slew_limit[1]"), raw_slew[1]),
            )
        coverage = require_range(path("coverage"), get("coverage"), 0.5, 0.9999)
        residual_position = require_non_negative(
            path("residual_position"), get("residual_position")
        )
        residual_heading = require_non_negative(path("residual_heading"), get("residual_heading"))
        raw_timing = get("timing")
        timing = (
            raw_timing
            if isinstance(raw_timing, LinkTiming)
            else LinkTiming.from_dict(raw_timing, path("timing"))
        )
        config = cls(
            variant=variant,
            horizon=horizon,
            dt=dt,
            Q=q_matrix,
            R=r_matrix,
            Q_terminal=q_terminal,
            v_max=v_max,
            omega_max=omega_max,
            backend=backend,
            integrator=integrator,
            input_cost=input_cost,
            nominal_delay=nominal_delay,
            tau_max=tau_max,
            delta_p99=delta_p99,
            tightening=tightening,
            obstacle_slack_weight=slack,
            clearance_buffer=clearance_buffer,
            max_iterations=max_iterations,
            rti_qp_solver=rti_qp_solver,
            rti_iterations=rti_iterations,
            rti_step_tolerance=rti_step_tolerance,
            stall_speed=stall_speed,
            reference_detour=reference_detour,
            detour_margin=detour_margin,
            packetized=flags["packetized"],
            tube=flags["tube"],
            delay_prediction=delay_prediction,
            slew_limit=slew_limit,
            coverage=coverage,
            residual_position=residual_position,
            residual_heading=residual_heading,
            timing=timing,
        )
        reason = unsound_combination(config)
        if reason is not None:
            raise ConfigError(reason[0] if not field else f"{field}.{reason[0]}", reason[1])
        return config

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

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form that :meth:`from_dict` reads back to an equal config."""
        return {
            "variant": self.variant,
            "horizon": self.horizon,
            "dt": self.dt,
            "Q": _matrix_to_list(self.Q),
            "R": _matrix_to_list(self.R),
            "Q_terminal": None if self.Q_terminal is None else _matrix_to_list(self.Q_terminal),
            "v_max": self.v_max,
            "omega_max": self.omega_max,
            "backend": self.backend,
            "integrator": self.integrator,
            "input_cost": self.input_cost,
            "nominal_delay": self.nominal_delay,
            "tau_max": self.tau_max,
            "delta_p99": self.delta_p99,
            "tightening": self.tightening,
            "obstacle_slack_weight": self.obstacle_slack_weight,
            "clearance_buffer": self.clearance_buffer,
            "max_iterations": self.max_iterations,
            "rti_qp_solver": self.rti_qp_solver,
            "rti_iterations": self.rti_iterations,
            "rti_step_tolerance": self.rti_step_tolerance,
            "stall_speed": self.stall_speed,
            "reference_detour": self.reference_detour,
            "detour_margin": self.detour_margin,
            "packetized": self.packetized,
            "tube": self.tube,
            "delay_prediction": self.delay_prediction,
            "slew_limit": None if self.slew_limit is None else list(self.slew_limit),
            "coverage": self.coverage,
            "residual_position": self.residual_position,
            "residual_heading": self.residual_heading,
            "timing": self.timing.to_dict(),
        }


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
    * ``residual`` without ``slew_limit``: the bound is the slew limit times the
      timing residual; with no limit the input may jump by 2 v_max (the ``state`` rule).
    * ``wireless_aware`` with ``tube`` and the ``state`` rule but a ``delta_p99`` of the
      delay itself is allowed (conservative, sound); ``paper`` stays as the labelled rule.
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
