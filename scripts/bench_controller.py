"""Benchmark every controller backend on the reference closed loop, in one run.

Lemniscate a = 1.5 m (wifi_nmpc_common.world.reference), the three r = 0.15 m obstacles of
wifi_nmpc_common.world.world, 200 steps at h = 0.1 s, no link delay (S1-like); plant =
wifi_nmpc_common.world.dynamics.integrate_arc (exact arc).

Headline: the raw solve times, each controller call timed once, in the loop, as a
control loop sees it (median / P99 / max over every call of every repeat), the
raw-P99 ratio against IPOPT in the same run, tracking RMSE and its difference to
IPOPT's. Secondary column: the P99 of the per-step minimum over the repeats (the
loop is deterministic, so the minimum removes preemption by other processes).

The RTI horizon scaling (N = 10..80, time and memory) is ``scripts/bench_horizon.py``.

    python scripts/bench_controller.py [--steps 200] [--backends rti fatrop ipopt]
    python scripts/bench_controller.py --wireless S3w   # + the wireless-aware controller

With ``--wireless SCENARIO`` each backend also runs that scenario's wireless-aware
controller (calibrated from its link; plans played from their predicted effect times);
a second table gives its raw P99 against the standard NMPC's, same backend, same run.
``--cpu-latency 0`` holds idle CPUs polling for the run (wifi_nmpc_common.cpu_latency).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from wifi_mpc_controller.backends import RtiBackend
from wifi_mpc_controller.config import BACKENDS, ControllerConfig
from wifi_mpc_controller.controller import make_controller
from wifi_mpc_controller.rollout import LoopRecord, run_closed_loop
from wifi_nmpc_common.cpu_latency import CPU_LATENCY_RANGE, held_cpu_latency
from wifi_nmpc_common.errors import WifiNmpcError
from wifi_nmpc_common.world.dynamics import integrate_arc
from wifi_nmpc_common.world.world import World

RAW_P99_TARGET = 0.25e-3  # [s] the target for the RTI backend's raw P99
IPOPT_RATIO_TARGET = 20.0  # IPOPT's raw P99 / RTI's raw P99, same run
RMSE_TOLERANCE = 0.05  # relative RMSE difference to IPOPT's
WIRELESS_RATIO_TARGET = 1.5  # wireless-aware / standard NMPC, raw P99 and median, same run


@dataclass(frozen=True)
class BackendFigures:
    """Figures of one backend's closed loop (times [s], RMSE [m])."""

    backend: str
    median: float  # raw: every call of every repeat, each timed once
    p99: float  # raw
    max: float  # raw
    min_p99: float  # P99 of the per-step minimum over the repeats (secondary)
    rmse: float
    violation_rate: float
    failures: int
    solver: str = ""  # how the backend solves (RTI: transcription, QP solver, compiled)
    backend_median: float = float("nan")  # raw, of the backend's solve calls alone
    backend_p99: float = float("nan")
    backend_cpu_median: float = float("nan")  # CPU (thread) time of those calls

    @classmethod
    def of(
        cls,
        backend: str,
        repeats: Sequence[np.ndarray],
        rmse: float,
        violation_rate: float,
        failures: int,
        solver: str,
        backend_times: Sequence[float],
        backend_cpu: Sequence[float],
    ) -> BackendFigures:
        """The figures from each repeat's per-step solve times [s] and the backend's calls."""
        raw = np.concatenate(list(repeats))
        minima = np.min(np.vstack(list(repeats)), axis=0)
        inner = np.asarray(backend_times)
        return cls(
            backend=backend,
            median=float(np.median(raw)),
            p99=float(np.percentile(raw, 99)),
            max=float(np.max(raw)),
            min_p99=float(np.percentile(minima, 99)),
            rmse=rmse,
            violation_rate=violation_rate,
            failures=failures,
            solver=solver,
            backend_median=float(np.median(inner)),
            backend_p99=float(np.percentile(inner, 99)),
            backend_cpu_median=float(np.median(backend_cpu)),
        )


def benchmark(
    backends: Sequence[str],
    steps: int,
    variant: str = "nmpc",
    repeats: int = 3,
    overrides: dict[str, object] | None = None,
    delay: float = 0.0,
    idle: float = 0.0,
    spin: bool = False,
) -> list[BackendFigures]:
    """Run the reference closed loop ``repeats`` times per backend and collect the figures.

    Every call's ``solve_time`` (the controller's own clock round the whole call) is
    taken once, as it happens; the headline statistics pool every call of every
    repeat. The loop is deterministic (no delay noise, warm starts reset), so the
    repeats solve the same problems (checked), and the per-step minimum over them is
    kept as a secondary, preemption-free figure.

    ``idle`` [s]: the loop sleeps this long after each tick (outside the timed call),
    as a periodic control loop idles between ticks; 0 runs the ticks back to back.
    ``spin``: spend ``idle`` in a busy loop instead (the CPU is never released).
    """
    world = World()
    reference = world.reference
    initial_state = reference.state(0.0)
    figures = []
    calls_per_step = 2 if delay > 0.0 else 1  # the plant runs the held input, then the new

    def plant(x: np.ndarray, v: float, w: float, t: float) -> np.ndarray:
        end = time.perf_counter() + idle / calls_per_step
        while spin and time.perf_counter() < end:
            pass
        if idle > 0.0 and not spin:
            time.sleep(idle / calls_per_step)
        return np.asarray(integrate_arc(x, v, w, t), dtype=float)  # type: ignore[operator]

    for backend in backends:
        config = ControllerConfig.from_dict(
            {"backend": backend, "variant": variant, **(overrides or {})}
        )
        controller = make_controller(
            config,
            obstacles=world.obstacle_tuples(),  # type: ignore[attr-defined]
            robot_radius=world.robot_radius,  # type: ignore[attr-defined]
        )
        # one untimed warm-up call builds any lazily initialised solver memory
        run_closed_loop(controller, reference.states, reference.inputs, initial_state, 1)
        backend_times, backend_cpu = _time_backend_calls(controller)
        records: list[LoopRecord] = [
            run_closed_loop(
                controller,
                reference.states,
                reference.inputs,
                initial_state,
                steps,
                delays=np.full(steps, delay) if delay > 0.0 else None,
                plant_step=plant,
            )
            for _ in range(repeats)
        ]
        record = records[0]
        if any(not np.allclose(r.states, record.states, atol=1e-9) for r in records[1:]):
            raise WifiNmpcError(f"backend {backend}: repeats of the closed loop differ")
        violations = np.mean([world.violates(state) for state in record.states[1:]])  # type: ignore[attr-defined]
        figures.append(
            BackendFigures.of(
                backend,
                [r.solve_times for r in records],
                record.rmse,
                float(violations),
                int(np.sum(~record.success)),
                _describe(controller.backend),
                backend_times,
                backend_cpu,
            )
        )
    return figures


def _time_backend_calls(controller: object) -> tuple[list[float], list[float]]:
    """Time every call of ``controller.backend.solve`` from now on (the solver part of a
    controller call; the rest is the controller's own work): wall and CPU (thread) time.
    Returns the two growing lists."""
    backend = controller.backend  # type: ignore[attr-defined]
    solve = backend.solve
    wall: list[float] = []
    cpu: list[float] = []

    def timed(*args: object, **kwargs: object) -> object:
        start, start_cpu = time.perf_counter(), time.thread_time()
        outcome = solve(*args, **kwargs)
        cpu.append(time.thread_time() - start_cpu)
        wall.append(time.perf_counter() - start)
        return outcome

    backend.solve = timed
    return wall, cpu


def _describe(backend: object) -> str:
    """RTI: its transcription, QP solver and whether the tick is compiled C."""
    layout = getattr(backend, "layout", None)
    if not isinstance(backend, RtiBackend) or layout is None:  # (older RTI: no layout)
        return str(getattr(backend, "name", ""))
    runs = "compiled C" if backend.compiled else "CasADi VM"
    return f"{layout.transcription} QP, {layout.qp_solver}, {runs}"


def wireless_benchmark(
    backends: Sequence[str], steps: int, scenario_name: str, repeats: int = 3
) -> list[BackendFigures]:
    """The wireless-aware controller of ``scenario_name`` per backend (figures as above).

    The plant (unicycle_sim's, with its plan buffer) receives each plan at the
    controller's predicted effect time, so the loop is deterministic (checked) and the
    per-step minimum over the repeats applies as in :func:`benchmark`. Raw times are
    the headline, as there; RMSE [m] and violations over the states at the ticks.
    """
    from unicycle_sim.plan_buffer import StampedPlan
    from unicycle_sim.plant import PlantConfig, UnicyclePlant
    from wifi_nmpc_bringup.config.calibration import calibrated_scenario
    from wifi_nmpc_bringup.config.scenario import load_scenario

    scenario, _ = calibrated_scenario(load_scenario(scenario_name))
    if scenario.controller.variant != "wireless_aware":
        raise WifiNmpcError(f"--wireless {scenario_name}: its controller is not wireless_aware")
    world = World(scenario.world)
    reference = world.reference
    figures = []
    for backend in backends:
        config = ControllerConfig.from_dict({**scenario.controller.to_dict(), "backend": backend})
        controller = make_controller(
            config,
            obstacles=world.obstacle_tuples(),  # type: ignore[attr-defined]
            robot_radius=world.robot_radius,  # type: ignore[attr-defined]
        )
        dt, n = config.dt, config.reference_rows - 1  # N (+ the plan's lead)
        runs: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        backend_times: list[float] = []
        backend_cpu: list[float] = []
        for repeat in range(repeats + 1):  # the first run is an untimed warm-up
            if repeat == 1:
                backend_times, backend_cpu = _time_backend_calls(controller)
            controller.reset()
            plant = UnicyclePlant(PlantConfig(), reference.state(0.0))
            states, times, success = [], [], []
            for k in range(steps):
                now = k * dt
                plant.advance_to(now)
                states.append(plant.state)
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
            runs.append((np.array(times), np.array(success), np.array(states)))
        timed = runs[1:]
        first = timed[0][2]
        if any(not np.allclose(r[2], first, atol=1e-9) for r in timed[1:]):
            raise WifiNmpcError(f"backend {backend}: repeats of the wireless loop differ")
        reference_path = reference.states(np.arange(steps + 1, dtype=float) * dt)
        errors = np.linalg.norm(first[:, :2] - reference_path[:, :2], axis=1)
        violations = np.mean([world.violates(state) for state in first[1:]])  # type: ignore[attr-defined]
        figures.append(
            BackendFigures.of(
                backend,
                [t for t, _, _ in timed],
                float(np.sqrt(np.mean(errors**2))),
                float(violations),
                int(np.sum(~timed[0][1])),
                _describe(controller.backend),
                backend_times,
                backend_cpu,
            )
        )
    return figures


def format_wireless_table(
    standard: Sequence[BackendFigures], wireless: Sequence[BackendFigures]
) -> str:
    """The wireless-aware controller's raw solve times against the standard NMPC's (same
    run), per backend: the raw P99 ratio and the raw median ratio, each against the
    1.5x target; the per-step-minimum P99 ratio as the secondary figure."""
    target = f"<= {WIRELESS_RATIO_TARGET:g}x"
    lines = [
        f"{'backend':<8} {'std raw P99':>11} {'new raw P99':>11} {'P99 ratio':>9} "
        f"{'std raw med':>11} {'new raw med':>11} {'med ratio':>9} {'min-rep ratio':>13} "
        f"{'new RMSE m':>10} {'viol %':>7} {'P99 ' + target:>12} {'med ' + target:>12}"
    ]
    for std, new in zip(standard, wireless, strict=True):
        ratio, median_ratio = new.p99 / std.p99, new.median / std.median
        lines.append(
            f"{new.backend:<8} {1e3 * std.p99:>11.3f} {1e3 * new.p99:>11.3f} {ratio:>8.2f}x "
            f"{1e3 * std.median:>11.3f} {1e3 * new.median:>11.3f} {median_ratio:>8.2f}x "
            f"{new.min_p99 / std.min_p99:>12.2f}x {new.rmse:>10.4f} "
            f"{100 * new.violation_rate:>7.1f} {mark(ratio <= WIRELESS_RATIO_TARGET):>12} "
            f"{mark(median_ratio <= WIRELESS_RATIO_TARGET):>12}"
        )
    return "\n".join(lines)


def _standard_section(name: str) -> dict[str, object]:
    """The controller section of scenario ``name`` (its backend left to --backends)."""
    from wifi_nmpc_bringup.config.scenario import load_scenario

    section = load_scenario(name).controller
    if section.variant != "nmpc":
        raise WifiNmpcError(f"--standard {name}: its controller is not variant nmpc")
    data = section.to_dict()
    data.pop("backend")
    return data


def _plan_slots(name: str) -> int:
    """Slots of the plan the wireless-aware controller of scenario ``name`` sends."""
    from wifi_nmpc_bringup.config.scenario import load_scenario

    return load_scenario(name).controller.plan_slots


def format_table(figures: Sequence[BackendFigures]) -> str:
    """The benchmark table (raw times first), with ratios against IPOPT when it ran."""
    lines = [
        f"{'backend':<8} {'raw med ms':>10} {'raw P99 ms':>10} {'raw max ms':>10} "
        f"{'P99 vs ipopt':>13} {'RMSE m':>8} {'RMSE vs ipopt':>14} {'viol %':>7} "
        f"{'fails':>6} {'min-rep P99 ms':>15} {'solver med/P99 ms':>18}"
    ]
    baseline = next((f for f in figures if f.backend == "ipopt"), None)
    for f in figures:
        ratio = f"{baseline.p99 / f.p99:.1f}x faster" if baseline else "-"
        rmse_delta = f"{100 * (f.rmse / baseline.rmse - 1):+.1f} %" if baseline else "-"
        lines.append(
            f"{f.backend:<8} {1e3 * f.median:>10.3f} {1e3 * f.p99:>10.3f} {1e3 * f.max:>10.3f} "
            f"{ratio:>13} {f.rmse:>8.4f} {rmse_delta:>14} {100 * f.violation_rate:>7.1f} "
            f"{f.failures:>6d} {1e3 * f.min_p99:>15.3f} "
            f"{f'{1e3 * f.backend_median:.3f}/{1e3 * f.backend_p99:.3f}':>18}"
        )
    return "\n".join(lines)


def mark(ok: bool) -> str:
    """A target's verdict as printed."""
    return "yes" if ok else "NO"


def target_verdict(figures: Sequence[BackendFigures]) -> str:
    """The issue's speed target on raw P99s of the same run (RTI, else the fastest)."""
    baseline = next((f for f in figures if f.backend == "ipopt"), None)
    subject = next((f for f in figures if f.backend == "rti"), min(figures, key=lambda f: f.p99))
    head = f"target, backend {subject.backend}: raw P99 {1e3 * subject.p99:.3f} ms <= 0.25 ms: "
    head += mark(subject.p99 <= RAW_P99_TARGET)
    if baseline is None or subject is baseline:
        return head + " (no IPOPT baseline to compare)"
    ratio = baseline.p99 / subject.p99
    rmse_change = abs(subject.rmse / baseline.rmse - 1.0)
    checks = [
        head,
        f"{ratio:.1f}x below IPOPT's raw P99 (>= 20x): {mark(ratio >= IPOPT_RATIO_TARGET)}",
        f"RMSE within 5 % of IPOPT's ({100 * rmse_change:.1f} %): "
        f"{mark(rmse_change <= RMSE_TOLERANCE)}",
    ]
    return "; ".join(checks)


def main(argv: list[str] | None = None) -> int:
    """Parse arguments, run the benchmark, print the tables."""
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
        "--idle",
        type=float,
        default=0.0,
        help="sleep after each tick [s] in [0, 1] (a paced loop, as a periodic controller "
        "idles between ticks; default 0 = back to back)",
    )
    parser.add_argument("--spin", action="store_true", help="spend --idle in a busy loop")
    latency_help = "hold a CPU wake-up latency request [us] (0: idle CPUs poll; -1: none)"
    parser.add_argument("--cpu-latency", type=int, default=-1, help=latency_help)
    parser.add_argument(
        "--condensing-horizon", type=int, help="rti_condensing_horizon (default: the config's)"
    )
    wireless_help = "also run this scenario's wireless-aware controller (e.g. S3w) per backend"
    parser.add_argument("--wireless", metavar="SCENARIO", help=wireless_help)
    parser.add_argument(
        "--standard",
        metavar="SCENARIO",
        help="the standard NMPC's controller section from this scenario (e.g. stress/nmpc; "
        "variant nmpc); default: the config's defaults",
    )
    parser.add_argument(
        "--equal-preview",
        action="store_true",
        help="with --wireless: also compare with the standard NMPC at N = the wireless plan's "
        "slots (the same preview; secondary)",
    )
    args = parser.parse_args(argv)
    low, high = CPU_LATENCY_RANGE
    problems = [
        (args.steps < 1, "--steps must be an integer in [1, inf)"),
        (args.repeats < 1, "--repeats must be an integer in [1, inf)"),
        (any(b not in BACKENDS for b in args.backends), f"--backends must be in {list(BACKENDS)}"),
        (not 0.0 <= args.delay < 0.1, "--delay must be in [0, 0.1) [s]"),
        (not 0.0 <= args.idle <= 1.0, "--idle must be in [0, 1] [s]"),
        (not low <= args.cpu_latency <= high, f"--cpu-latency must be in [{low}, {high}] [us]"),
    ]
    for problem, message in problems:
        if problem:
            print(f"bench_controller: {message}", file=sys.stderr)
            return 2
    overrides: dict[str, object] = {}
    if args.slack_weight is not None:
        overrides["obstacle_slack_weight"] = args.slack_weight
    if args.integrator is not None:
        overrides["integrator"] = args.integrator
    if args.nominal_delay is not None:
        overrides["nominal_delay"] = args.nominal_delay
        overrides["tau_max"] = args.nominal_delay
    if args.condensing_horizon is not None:
        overrides["rti_condensing_horizon"] = args.condensing_horizon
    try:
        if args.standard:
            overrides = {**_standard_section(args.standard), **overrides}
        pace = (args.delay, args.idle, args.spin)
        with held_cpu_latency(args.cpu_latency) as held:
            figures = benchmark(
                args.backends, args.steps, args.variant, args.repeats, overrides, *pace
            )
        wireless = (
            wireless_benchmark(args.backends, args.steps, args.wireless, args.repeats)
            if args.wireless
            else None
        )
        preview = None
        if args.wireless and args.equal_preview:
            slots = _plan_slots(args.wireless)
            longer = {**overrides, "horizon": slots, "rti_condensing_horizon": slots}
            preview = (
                slots,
                benchmark(args.backends, args.steps, args.variant, args.repeats, longer),
            )
    except WifiNmpcError as error:
        print(f"bench_controller: {error}", file=sys.stderr)
        return 2
    described = f"the controller of {args.standard}" if args.standard else overrides or ""
    latency = f"; cpu_latency {args.cpu_latency} us: {'held' if held else 'NOT applied'}"
    print(
        f"reference closed loop: lemniscate a=1.5 m, 3 obstacles, {args.steps} steps, h=0.1 s, "
        f"delay {args.delay:g} s, variant {args.variant} {described}; raw times: every "
        f"call of {args.repeats} repeats, each timed once in the loop"
        + (f" (idle {args.idle:g} s after each tick" if args.idle > 0.0 else " (back to back")
        + (", spinning)" if args.spin and args.idle > 0.0 else ")")
        + (latency if args.cpu_latency >= 0 else "")
    )
    print(format_table(figures))
    print("; ".join(f"{f.backend}: {f.solver}" for f in figures if f.backend == "rti"))
    print(target_verdict(figures))
    if wireless is not None:
        print(
            f"wireless-aware controller of {args.wireless} (plans played from their predicted "
            f"effect times) against the standard NMPC above, same backend, same run, "
            f"{args.repeats} repeats; headline: the standard NMPC above (the suite's reference "
            "controller, as configured; the target compares against it)"
        )
        print(format_wireless_table(figures, wireless))
    if wireless is not None and preview is not None:
        print(
            f"secondary: against the standard NMPC at N = {preview[0]} (the wireless plan's "
            "preview, condensed), same run"
        )
        print(format_wireless_table(preview[1], wireless))
    return 0


if __name__ == "__main__":
    sys.exit(main())
