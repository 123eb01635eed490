"""Benchmark every controller backend on the reference closed loop, in one run.

Lemniscate a = 1.5 m (wifi_nmpc_common.world.reference), the three r = 0.15 m obstacles of
wifi_nmpc_common.world.world, 200 steps at h = 0.1 s, no link delay (S1-like); plant =
wifi_nmpc_common.world.dynamics.integrate_arc (exact arc). Prints median / P99 / max solve
time and tracking RMSE per backend, the P99 ratio against IPOPT and the RMSE
difference.

    python scripts/bench_controller.py [--steps 200] [--backends rti fatrop ipopt]
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from wifi_mpc_controller.config import BACKENDS, ControllerConfig
from wifi_mpc_controller.controller import make_controller
from wifi_mpc_controller.rollout import LoopRecord, run_closed_loop
from wifi_nmpc_common.errors import WifiNmpcError
from wifi_nmpc_common.world.dynamics import integrate_arc
from wifi_nmpc_common.world.world import World


@dataclass(frozen=True)
class BackendFigures:
    """Figures of one backend's closed loop."""

    backend: str
    median: float  # [s] of the per-step minimum over repeats
    p99: float  # [s] of the per-step minimum over repeats
    max: float  # [s] of the per-step minimum over repeats
    raw_p99: float  # [s] over every call of every repeat (includes preemption)
    rmse: float  # [m]
    violation_rate: float
    failures: int


def benchmark(
    backends: Sequence[str],
    steps: int,
    variant: str = "nmpc",
    repeats: int = 3,
    overrides: dict[str, object] | None = None,
    delay: float = 0.0,
) -> list[BackendFigures]:
    """Run the reference closed loop ``repeats`` times per backend and collect the figures.

    The loop is deterministic (no delay, no noise, warm starts reset), so every
    repeat solves the same sequence of problems; the per-step minimum over the
    repeats removes preemption by other processes on a shared machine. The raw
    P99 over all calls is reported next to it.
    """
    world = World()
    reference = world.reference
    initial_state = reference.state(0.0)
    figures = []
    for backend in backends:
        config = ControllerConfig.from_dict(
            {"backend": backend, "variant": variant, **(overrides or {})}
        )
        controller = make_controller(
            config, obstacles=world.obstacle_tuples(), robot_radius=world.robot_radius
        )
        # one untimed warm-up call builds any lazily initialised solver memory
        run_closed_loop(controller, reference.states, reference.inputs, initial_state, 1)
        records: list[LoopRecord] = [
            run_closed_loop(
                controller,
                reference.states,
                reference.inputs,
                initial_state,
                steps,
                delays=np.full(steps, delay) if delay > 0.0 else None,
                plant_step=lambda x, v, w, t: np.asarray(integrate_arc(x, v, w, t), dtype=float),
            )
            for _ in range(repeats)
        ]
        record = records[0]
        if any(not np.allclose(r.states, record.states, atol=1e-9) for r in records[1:]):
            raise WifiNmpcError(f"backend {backend}: repeats of the closed loop differ")
        all_times = np.concatenate([r.solve_times for r in records])
        violations = np.mean([world.violates(state) for state in record.states[1:]])
        times = np.min(np.vstack([r.solve_times for r in records]), axis=0)
        figures.append(
            BackendFigures(
                backend=backend,
                median=float(np.median(times)),
                p99=float(np.percentile(times, 99)),
                max=float(np.max(times)),
                raw_p99=float(np.percentile(all_times, 99)),
                rmse=record.rmse,
                violation_rate=float(violations),
                failures=int(np.sum(~record.success)),
            )
        )
    return figures


def format_table(figures: Sequence[BackendFigures]) -> str:
    """The benchmark table, with ratios against IPOPT when it ran."""
    lines = [
        f"{'backend':<8} {'median ms':>10} {'P99 ms':>9} {'max ms':>9} {'RMSE m':>8} "
        f"{'viol %':>7} {'fails':>6} {'P99 vs ipopt':>13} {'RMSE vs ipopt':>14} {'raw P99 ms':>11}"
    ]
    baseline = next((f for f in figures if f.backend == "ipopt"), None)
    for f in figures:
        ratio = f"{baseline.p99 / f.p99:.1f}x faster" if baseline else "-"
        rmse_delta = f"{100 * (f.rmse / baseline.rmse - 1):+.1f} %" if baseline else "-"
        lines.append(
            f"{f.backend:<8} {1e3 * f.median:>10.3f} {1e3 * f.p99:>9.3f} {1e3 * f.max:>9.3f} "
            f"{f.rmse:>8.4f} {100 * f.violation_rate:>7.1f} {f.failures:>6d} "
            f"{ratio:>13} {rmse_delta:>14} {1e3 * f.raw_p99:>11.3f}"
        )
    return "\n".join(lines)


def target_verdict(figures: Sequence[BackendFigures]) -> str:
    """The issue's speed target: fastest P99 <= 1 ms, >= 20x below IPOPT, RMSE within 5 %."""
    baseline = next((f for f in figures if f.backend == "ipopt"), None)
    fastest = min(figures, key=lambda f: f.p99)
    if baseline is None or fastest is baseline:
        return f"fastest backend: {fastest.backend} (no IPOPT baseline to compare)"
    ratio = baseline.p99 / fastest.p99
    rmse_change = abs(fastest.rmse / baseline.rmse - 1.0)
    checks = [
        f"P99 {1e3 * fastest.p99:.3f} ms <= 1 ms: {'yes' if fastest.p99 <= 1e-3 else 'NO'}",
        f"{ratio:.1f}x below IPOPT's P99 (>= 20x): {'yes' if ratio >= 20 else 'NO'}",
        f"RMSE within 5 % of IPOPT's ({100 * rmse_change:.1f} %): "
        f"{'yes' if rmse_change <= 0.05 else 'NO'}",
    ]
    return f"target, fastest backend {fastest.backend}: " + "; ".join(checks)


def main(argv: list[str] | None = None) -> int:
    """Parse arguments, run the benchmark, print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=200, help="closed-loop steps (>= 1)")
    parser.add_argument("--backends", nargs="+", default=["rti", "fatrop", "ipopt"])
    parser.add_argument("--variant", default="nmpc", help="nmpc | delay_compensated | tube")
    parser.add_argument("--repeats", type=int, default=3, help="repeats per backend (>= 1)")
    parser.add_argument(
        "--slack-weight", type=float, help="obstacle_slack_weight (default: the config's)"
    )
    parser.add_argument("--integrator", help="euler | rk4 (default: the config's)")
    parser.add_argument(
        "--delay",
        type=float,
        default=0.0,
        help="constant command delay [s] in [0, h): each command lands after it "
        "(the previous one runs until then); use with --variant delay_compensated "
        "and --nominal-delay",
    )
    parser.add_argument("--nominal-delay", type=float, help="controller nominal_delay [s]")
    args = parser.parse_args(argv)
    if args.steps < 1:
        print("bench_controller: --steps must be an integer in [1, inf)", file=sys.stderr)
        return 2
    if args.repeats < 1:
        print("bench_controller: --repeats must be an integer in [1, inf)", file=sys.stderr)
        return 2
    unknown = [b for b in args.backends if b not in BACKENDS]
    if unknown:
        print(f"bench_controller: --backends must be in {list(BACKENDS)}", file=sys.stderr)
        return 2
    try:
        overrides: dict[str, object] = {}
        if args.slack_weight is not None:
            overrides["obstacle_slack_weight"] = args.slack_weight
        if args.integrator is not None:
            overrides["integrator"] = args.integrator
        if args.nominal_delay is not None:
            overrides["nominal_delay"] = args.nominal_delay
            overrides["tau_max"] = args.nominal_delay
        if not 0.0 <= args.delay < 0.1:
            print("bench_controller: --delay must be in [0, 0.1) [s]", file=sys.stderr)
            return 2
        figures = benchmark(
            args.backends, args.steps, args.variant, args.repeats, overrides, args.delay
        )
    except WifiNmpcError as error:
        print(f"bench_controller: {error}", file=sys.stderr)
        return 2
    print(
        f"reference closed loop: lemniscate a=1.5 m, 3 obstacles, {args.steps} steps, h=0.1 s, "
        f"delay {args.delay:g} s, variant {args.variant} {overrides or ''}; "
        "solve times: per-step minimum over "
        f"{args.repeats} repeats"
    )
    print(format_table(figures))
    print(target_verdict(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
