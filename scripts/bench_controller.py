"""Benchmark every controller backend on the reference closed loop, in one run.

Lemniscate a = 1.5 m (wifi_nmpc_common.world.reference), the three r = 0.15 m obstacles of
wifi_nmpc_common.world.world, 200 steps at h = 0.1 s, no link delay (S1-like); plant =
wifi_nmpc_common.world.dynamics.integrate_arc (exact arc). Prints median / P99 / max solve
time and tracking RMSE per backend, the P99 ratio against IPOPT and the RMSE
difference.

    python scripts/bench_controller.py [--steps 200] [--backends rti fatrop ipopt]
    python scripts/bench_controller.py --wireless S3w   # + the wireless-aware controller

With ``--wireless SCENARIO`` each backend also runs the wireless-aware controller of
that scenario (calibrated from its link): its plans are played by the plant's plan
buffer from their predicted effect times (the TWT schedule of the scenario's link),
and a second table prints its P99 against the standard NMPC's on the same backend.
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


def wireless_benchmark(
    backends: Sequence[str], steps: int, scenario_name: str, repeats: int = 3
) -> list[BackendFigures]:
    """The wireless-aware controller of ``scenario_name`` per backend (figures as above).

    The plant (unicycle_sim's, with its plan buffer) receives each plan at the
    controller's predicted effect time, so the loop is deterministic and the
    per-step minimum over repeats applies as in :func:`benchmark`.
    """
    from unicycle_sim.plan_buffer import StampedPlan
    from unicycle_sim.plant import PlantConfig, UnicyclePlant
    from wifi_nmpc_bringup.config.calibration import calibrated_scenario
    from wifi_nmpc_bringup.config.scenario import load_scenario
    from wifi_nmpc_common.world.world import World

    scenario, _ = calibrated_scenario(load_scenario(scenario_name))
    if scenario.controller.variant != "wireless_aware":
        raise WifiNmpcError(f"--wireless {scenario_name}: its controller is not wireless_aware")
    world = World(scenario.world)
    reference = world.reference
    figures = []
    for backend in backends:
        config = ControllerConfig.from_dict({**scenario.controller.to_dict(), "backend": backend})
        controller = make_controller(
            config, obstacles=world.obstacle_tuples(), robot_radius=world.robot_radius
        )
        dt, n = config.dt, config.reference_rows - 1  # N (+ the plan's lead)
        runs = []
        for _ in range(repeats + 1):  # the first run is an untimed warm-up
            controller.reset()
            plant = UnicyclePlant(PlantConfig(), reference.state(0.0))
            states, times, success = [plant.state], [], []
            for k in range(steps):
                now = k * dt
                plant.advance_to(now)
                horizon_times = (k + np.arange(n + 1, dtype=float)) * dt
                result = controller.solve(
                    plant.state,
                    reference.states(horizon_times),
                    reference.inputs(horizon_times[:n]),
                    np.zeros(2),
                    now=now,
                )
                plan = StampedPlan.of(k, result.plan_stamp, dt, result.predicted_inputs)
                plant.submit_plan(plan, max(result.effect_time, now))
                times.append(result.solve_time)
                success.append(result.success)
            plant.advance_to(steps * dt)
            states.append(plant.state)
            runs.append((np.array(times), np.array(success), plant.state))
        timed = runs[1:]
        table = np.vstack([t for t, _, _ in timed])
        per_step = np.min(table, axis=0)
        reference_path = reference.states(np.arange(steps + 1, dtype=float) * dt)
        del states
        figures.append(
            BackendFigures(
                backend=backend,
                median=float(np.median(per_step)),
                p99=float(np.percentile(per_step, 99)),
                max=float(np.max(per_step)),
                raw_p99=float(np.percentile(table, 99)),
                rmse=float(np.linalg.norm(timed[0][2][:2] - reference_path[-1, :2])),
                violation_rate=0.0,
                failures=int(np.sum(~timed[0][1])),
            )
        )
    return figures


def format_wireless_table(
    standard: Sequence[BackendFigures], wireless: Sequence[BackendFigures]
) -> str:
    """The wireless-aware controller's solve times against the standard NMPC's, per backend."""
    lines = [
        f"{'backend':<8} {'std P99 ms':>11} {'new P99 ms':>11} {'ratio':>7} "
        f"{'std median':>11} {'new median':>11} {'new raw P99':>12} {'<= 1.5x':>8}"
    ]
    for std, new in zip(standard, wireless, strict=True):
        ratio = new.p99 / std.p99
        lines.append(
            f"{new.backend:<8} {1e3 * std.p99:>11.3f} {1e3 * new.p99:>11.3f} {ratio:>6.2f}x "
            f"{1e3 * std.median:>11.3f} {1e3 * new.median:>11.3f} {1e3 * new.raw_p99:>12.3f} "
            f"{'yes' if ratio <= 1.5 else 'NO':>8}"
        )
    return "\n".join(lines)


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
    parser.add_argument(
        "--wireless",
        metavar="SCENARIO",
        help="also run this scenario's wireless-aware controller (e.g. S3w) per backend",
    )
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
        wireless = (
            wireless_benchmark(args.backends, args.steps, args.wireless, args.repeats)
            if args.wireless
            else None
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
    if wireless is not None:
        print(
            f"wireless-aware controller of {args.wireless} (plans played from their predicted "
            "effect times) against the standard NMPC above, same backend; the final position "
            "error stands in the RMSE column of its figures"
        )
        print(format_wireless_table(figures, wireless))
    return 0


if __name__ == "__main__":
    sys.exit(main())
