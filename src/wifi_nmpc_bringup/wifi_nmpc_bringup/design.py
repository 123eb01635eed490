"""``design``: the controller / TWT design report from latency statistics.

    design --d-bar 0.00214 --delta-p99 0.00192 --p99 0.00303 --p 0.128 --twt-interval 0.1
    design --stas 8 --twt-interval 0.1            # statistics from wifi6_link_emulator
    design --paper                                # the paper's two configurations (Table I)
    design --from-bag results/graph/S2_real_.../bag  # monitor + TWT advice from a recorded run
    design --from-bag BAG --oracle                   # the same from the emulator's records

Given d_bar, delta_P99 (and optionally the absolute P99 and the burst parameter
p) it prints L_u, the feasibility verdict of eq. (8), the tube margins of both
tightening rules, delta_burst, (1-p)^N, 1/p, the recommended TWT wake interval
(one that divides h) and the controller section to use.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wifi6_link_emulator.characterise import load_link_config
from wifi6_link_emulator.model import LatencyModel
from wifi6_link_emulator.statistics import latency_statistics
from wifi_mpc_controller.analysis import (
    burst_exceedance,
    expected_burst_length,
    feasibility_threshold,
    horizon_probability,
    input_lipschitz_bound,
    measure_closed_loop_gain,
    recommend_twt_interval,
)
from wifi_mpc_controller.config import ControllerConfig
from wifi_mpc_controller.controller import make_controller
from wifi_mpc_controller.margins import (
    MIN_INPUT_FRACTION,
    paper_rule_margins,
    state_rule_margins,
)
from wifi_nmpc_bringup.experiments.paper import PAPER_BURST_P, PAPER_CONFIGURATIONS
from wifi_nmpc_bringup.twt_advice import advise_from_bag, format_bag_advice
from wifi_nmpc_common import cli
from wifi_nmpc_common.errors import EXIT_BAD_INPUT, ConfigError, WifiNmpcError
from wifi_nmpc_common.rng import child_rng
from wifi_nmpc_common.validation import require_int, require_non_negative, require_range
from wifi_nmpc_common.world.reference import Lemniscate


@dataclass(frozen=True)
class LatencyFigures:
    """The latency statistics the design uses (all [s] except ``p``)."""

    label: str
    d_bar: float
    delta_p99: float
    p99: float | None = None
    burst_p: float | None = None
    twt_interval: float | None = None
    n_stations: int | None = None


@dataclass(frozen=True)
class DesignReport:
    """Every figure of the design report."""

    latency: LatencyFigures
    dt: float
    horizon: int
    l_u: float
    threshold: float
    feasible: bool
    state_rule_threshold: float
    state_margins: tuple[float, float, float]
    paper_margins: tuple[float, float, float]
    delta_burst: float | None
    horizon_probability: float | None
    burst_length: float | None
    recommended_twt_interval: float
    twt_aligned: bool | None
    controller_section: dict[str, object]


def make_report(latency: LatencyFigures, config: ControllerConfig) -> DesignReport:
    """Compute the design figures of ``latency`` for the controller ``config``."""
    require_non_negative("d_bar", latency.d_bar)
    require_non_negative("delta_p99", latency.delta_p99)
    if latency.burst_p is not None:
        require_range("p", latency.burst_p, 0.0, 1.0, low_open=True, high_open=True)
    dt = config.dt
    l_u = input_lipschitz_bound("inf")
    threshold = feasibility_threshold(dt, l_u)
    state_threshold = config.horizon * dt / (2.0 * (1.0 + config.omega_max * dt))
    delta = latency.delta_p99
    aligned = None
    if latency.twt_interval is not None:
        ratio = dt / latency.twt_interval
        aligned = abs(ratio - round(ratio)) < 1e-9 and round(ratio) >= 1
    section: dict[str, object] = {
        "variant": "tube",
        "tightening": "state",
        "delta_p99": round(delta, 6),
        "nominal_delay": round(latency.d_bar, 6),
    }
    if latency.p99 is not None:
        section["tau_max"] = round(max(latency.p99, latency.d_bar), 6)
    p = latency.burst_p
    return DesignReport(
        latency=latency,
        dt=dt,
        horizon=config.horizon,
        l_u=l_u,
        threshold=threshold,
        feasible=delta < threshold,
        state_rule_threshold=state_threshold,
        state_margins=state_rule_margins(delta, dt, config.v_max, config.omega_max, config.horizon),
        paper_margins=paper_rule_margins(delta, l_u),
        delta_burst=None if p is None else burst_exceedance(p),
        horizon_probability=None if p is None else horizon_probability(p, config.horizon),
        burst_length=None if p is None else expected_burst_length(p),
        recommended_twt_interval=recommend_twt_interval(dt),
        twt_aligned=aligned,
        controller_section=section,
    )


def _ms(value: float) -> str:
    return f"{1e3 * value:.2f} ms"


def format_report(report: DesignReport, config: ControllerConfig) -> str:
    """The design report as text."""
    lat = report.latency
    lines = [f"== design report: {lat.label}"]
    where = []
    if lat.n_stations is not None:
        where.append(f"{lat.n_stations} STAs")
    if lat.twt_interval is not None:
        where.append(f"TWT wake interval {_ms(lat.twt_interval)}")
    if where:
        lines.append("link: " + ", ".join(where))
    stats = f"d_bar = {_ms(lat.d_bar)}, delta_P99 = P99(|d - d_bar|) = {_ms(lat.delta_p99)}"
    if lat.p99 is not None:
        stats += f", P99 = {_ms(lat.p99)}"
    lines.append("latency: " + stats)
    lines.append(f"control: h = {_ms(report.dt)}, N = {report.horizon}")
    lines.append(f"L_u = sup ||B(x)||_inf = {report.l_u:.3f} (unicycle input Jacobian, eq. 1/3)")
    verdict = "FEASIBLE" if report.feasible else "INFEASIBLE"
    lines.append(
        f"eq. (8): delta_P99 < h/(2 L_u) = {_ms(report.threshold)} -> {verdict} "
        f"(delta_P99 is {100 * lat.delta_p99 / report.threshold:.1f} % of the bound)"
    )
    state_ok = lat.delta_p99 < report.state_rule_threshold
    lines.append(
        f"state-rule input set non-empty while delta_P99 < N h/(2(1 + omega_max h)) = "
        f"{_ms(report.state_rule_threshold)} -> {'yes' if state_ok else 'NO (margins clipped)'}"
    )
    obstacle, v_margin, omega_margin = report.state_margins
    v_used = min(v_margin, (1.0 - MIN_INPUT_FRACTION) * config.v_max)
    omega_used = min(omega_margin, (1.0 - MIN_INPUT_FRACTION) * config.omega_max)
    clipped = " (input margins clipped)" if (v_used, omega_used) != (v_margin, omega_margin) else ""
    lines.append(
        f"margins, tightening 'state' (default): obstacle +{1e3 * obstacle:.2f} mm, "
        f"v margin {v_margin:.4f} m/s, omega margin {omega_margin:.4f} rad/s; "
        f"v_max {config.v_max:g} -> {config.v_max - v_used:.4f} m/s, "
        f"omega_max {config.omega_max:g} -> {config.omega_max - omega_used:.4f} rad/s{clipped}"
    )
    _, epsilon, _ = report.paper_margins
    lines.append(
        f"margins, tightening 'paper' (eq. 6, epsilon = L_u delta_P99, units as printed): "
        f"epsilon = {1e3 * epsilon:.2f} 'mm/s' on v and omega, obstacle +0"
    )
    if report.delta_burst is not None and lat.burst_p is not None:
        lines.append(
            f"bursts, Geometric(p = {lat.burst_p:g}): delta_burst = p^2/(1-p)^2 = "
            f"{report.delta_burst:.4f}; (1-p)^N = {report.horizon_probability:.3f}; "
            f"expected burst length 1/p = {report.burst_length:.2f} steps"
        )
    twt = f"recommended TWT wake interval: {_ms(report.recommended_twt_interval)} (divides h)"
    if report.twt_aligned is False:
        twt += f"; the given {_ms(lat.twt_interval or 0.0)} does NOT divide h (misaligned)"
    elif report.twt_aligned:
        twt += "; the given interval divides h (aligned)"
    lines.append(twt)
    lines.append(f"controller section: {report.controller_section}")
    if not report.feasible:
        lines.append(
            "advice: eq. (8) fails; set the TWT wake interval to the recommended value "
            "(or a divisor of h) and re-measure before relying on the tube"
        )
    return "\n".join(lines)


def link_model_figures(
    n_stations: int,
    twt_interval: float,
    n_packets: int,
    seed: int,
    link_config: Path | None,
) -> LatencyFigures:
    """Latency statistics sampled from the ``wifi6_link_emulator`` model."""
    base = load_link_config(link_config)
    twt = {
        "enabled": True,
        "wake_interval": twt_interval,
        "wake_duration": min(base.twt.wake_duration, twt_interval),
        "phase": math.fmod(base.twt.phase, twt_interval),
    }
    config = base.updated({"contention": {"n_stations": n_stations}, "twt": twt})
    rng = child_rng(seed, "design", "latency", n_stations, round(twt_interval * 1e6))
    samples = LatencyModel(config, rng).sample(n_packets)
    stats = latency_statistics(samples.delay, samples.dropped)
    burst_p = config.burst.p if config.burst.model == "geometric" else None
    return LatencyFigures(
        label=f"link model, {n_stations} STAs, SP = {_ms(twt_interval)}, {n_packets} packets",
        d_bar=stats.d_bar,
        delta_p99=stats.delta_p99,
        p99=stats.p99,
        burst_p=burst_p,
        twt_interval=twt_interval,
        n_stations=n_stations,
    )


def closed_loop_gain_line(
    latency: LatencyFigures, config: ControllerConfig, seed: int, steps: int = 200
) -> str:
    """L_ctrl (eq. 7) measured on the reference lemniscate (the world core) without obstacles.

    Delays: d_bar + U(-delta_P99, delta_P99), clipped to [0, 0.99 h], drawn from
    ``child_rng(seed, "design", "l_ctrl")``; the controller is the NMPC of
    ``config`` (RTI backend).
    """
    rng = child_rng(seed, "design", "l_ctrl")
    delays = np.clip(
        latency.d_bar + rng.uniform(-latency.delta_p99, latency.delta_p99, size=steps),
        0.0,
        0.99 * config.dt,
    )
    reference = Lemniscate()
    controller = make_controller(config)
    gain = measure_closed_loop_gain(
        controller, reference.states, reference.inputs, reference.state(0.0), delays
    )
    return (
        f"L_ctrl (eq. 7, ||x_k+1 - x*_k+1|| / (||w_k|| h), {steps} steps on the lemniscate): "
        f"P99 {gain.l_ctrl:.3f}, max {gain.l_ctrl_max:.3f}; closed-loop amplification of the "
        f"one-step deviation {gain.amplification:.2f} (paper: L_ctrl ~ 15.6, units unstated)"
    )


def run_design(
    figures: Sequence[LatencyFigures],
    config: ControllerConfig,
    measure_l_ctrl: bool = False,
    seed: int = 1,
) -> str:
    """The reports of every entry of ``figures``, as one text."""
    texts = []
    for latency in figures:
        text = format_report(make_report(latency, config), config)
        if measure_l_ctrl:
            text += "\n" + closed_loop_gain_line(latency, config, seed)
        texts.append(text)
    return "\n\n".join(texts)


def _parser() -> cli.ArgumentParser:
    parser = cli.ArgumentParser(prog="design", description=__doc__.splitlines()[0])
    parser.add_argument("--paper", action="store_true", help="the paper's two configurations")
    parser.add_argument("--d-bar", type=float, help="mean latency [s]")
    parser.add_argument("--delta-p99", type=float, help="P99(|d - d_bar|) [s]")
    parser.add_argument("--p99", type=float, help="P99 of the latency [s] (tau_max)")
    parser.add_argument("--p", type=float, help="Geometric(p) burst parameter, in (0, 1)")
    parser.add_argument("--twt-interval", type=float, help="TWT wake interval [s]")
    parser.add_argument("--stas", type=int, help="stations (computes statistics from the model)")
    parser.add_argument("--link-config", type=Path, help="YAML with a link section")
    parser.add_argument("--packets", type=int, default=2000, help="packets to sample")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument(
        "--l-ctrl", action="store_true", help="measure L_ctrl from closed-loop rollouts"
    )
    parser.add_argument("--dt", type=float, default=0.1, help="control period h [s]")
    parser.add_argument("--horizon", type=int, default=10, help="N")
    parser.add_argument(
        "--from-bag", type=Path, help="bag of a run: latency monitor and TWT advice (twt_advice)"
    )
    parser.add_argument("--scenario", help="the bag's scenario (default <bag>/../scenario.yaml)")
    parser.add_argument(
        "--oracle",
        action="store_true",
        help="--from-bag from the emulator's /wifi/latency records (the oracle) instead of "
        "what the controller side observes (its sends and the robot's echoes)",
    )
    parser.add_argument("--omega-max", type=float, default=2.0, help="[rad/s]")
    parser.add_argument("--v-max", type=float, default=0.8, help="[m/s]")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Parse arguments, print the design report; bad input: one line, exit code 2."""
    args = _parser().parse_args(argv)
    try:
        require_int("--packets", args.packets, 1, 10_000_000)
        if args.from_bag is not None:
            source = "oracle" if args.oracle else "feedback"
            report = advise_from_bag(args.from_bag, args.scenario, source, args.packets)
            print(format_bag_advice(report))
            return 0
        config = ControllerConfig.from_dict(
            {
                "dt": args.dt,
                "horizon": args.horizon,
                "omega_max": args.omega_max,
                "v_max": args.v_max,
            },
            field="",
        )
        figures: list[LatencyFigures] = []
        if args.paper:
            for label, stations, sp, d_bar, p99, delta in PAPER_CONFIGURATIONS:
                figures.append(
                    LatencyFigures(label, d_bar, delta, p99, PAPER_BURST_P, sp, stations)
                )
        if args.d_bar is not None or args.delta_p99 is not None:
            if args.d_bar is None or args.delta_p99 is None:
                raise ConfigError("--d-bar/--delta-p99", "give both (seconds, >= 0)")
            figures.append(
                LatencyFigures(
                    "given statistics",
                    require_non_negative("--d-bar", args.d_bar),
                    require_non_negative("--delta-p99", args.delta_p99),
                    args.p99,
                    args.p,
                    args.twt_interval,
                    args.stas,
                )
            )
        elif args.stas is not None:
            if args.twt_interval is None:
                raise ConfigError("--twt-interval", "needed with --stas, in (0, inf) [s]")
            if args.stas < 1:
                raise ConfigError("--stas", f"must be an integer in [1, inf), got {args.stas}")
            interval = require_range("--twt-interval", args.twt_interval, 0.0, low_open=True)
            figures.append(
                link_model_figures(args.stas, interval, args.packets, args.seed, args.link_config)
            )
        if not figures:
            raise ConfigError("arguments", "give --paper, --d-bar and --delta-p99, or --stas")
        print(run_design(figures, config, measure_l_ctrl=args.l_ctrl, seed=args.seed))
    except WifiNmpcError as error:
        print(f"design: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return 0


if __name__ == "__main__":
    sys.exit(main())
