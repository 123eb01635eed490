#!/usr/bin/env python3
"""The batch loop's own work per step against the solve, and a small sweep's solve-bound ratio.

    python scripts/bench_sweep.py [--before 83816cd] [--repeats 2] [--rollouts 4]
                                  [--cells-rollouts 4] [--no-cells]

Each measurement runs in a fresh Python process, alternately on the packages of
``--before`` (``git archive`` put first on ``PYTHONPATH``, as
``scripts/compare_controller.py`` does; ``--before none``: this tree only) and on
this tree, ``--repeats`` times each, so both sides share the machine's load.

1. **Per step** (issue 10's open target, the part of the batch loop): for each of
   ``SCENARIOS`` (RTI), calibrated and with its controller built and its link tables
   warm (every rollout run once first), ``--rollouts`` rollouts of ``run_rollout``
   timed whole: the solve (``ControlResult.solve_time``, the controller's whole call)
   against everything else per step, split into the loop itself and the work before
   and after it (link flows, metrics, continuous-time safety). Without the fixed
   costs per cell, the sweep's ratio to the solve bound is the rollouts' solve
   share: target >= 80 %, that is the loop's own work <= 25 % of the solve.
2. **Cells** (``--no-cells`` skips it): the sweep's own cell runner
   (:func:`~wifi_nmpc_bringup.experiments.cells.run_cell_group`, one worker) over
   ``CELL_SCENARIOS`` x TWT 0.1 / 0.19 s at 8 STAs, and ``sweep``'s throughput
   figure over them (:func:`~wifi_nmpc_bringup.experiments.sweep.throughput`),
   fixed costs per cell (BSS tables, calibration, builds) included.

Prints the median over the repeats of each side and the figures against the
targets. Timing on a shared machine: read the ratios of one run, and its load.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from revision_compare import revision_environment, run_worker

SCENARIOS = ("stress/baseline", "stress/nmpc", "stress/wireless_aware", "S3")
CELL_SCENARIOS = ("stress/baseline", "stress/nmpc", "stress/wireless_aware")
CELL_INTERVALS = (0.1, 0.19)
OVERHEAD_TARGET = 0.25  # the loop's own work per step over the solve (80 % solve-bound)
SOLVE_BOUND_TARGET = 0.8


def per_step(name: str, rollouts: int) -> dict[str, float]:
    """Totals [s] over ``rollouts`` warm rollouts of ``name`` (see the module docstring)."""
    from wifi6_link_emulator.streams import contention_tables
    from wifi_nmpc_bringup.batch.loop import build_controller, run_rollout
    from wifi_nmpc_bringup.batch.residuals import batch_calibrated
    from wifi_nmpc_bringup.batch.workers import single_threaded_blas
    from wifi_nmpc_bringup.config.scenario import load_scenario

    scenario = load_scenario(name)
    with single_threaded_blas():
        tables = contention_tables(scenario.link, scenario.seed) if scenario.link.enabled else None
        scenario, _ = batch_calibrated(scenario, tables)
        controller = build_controller(scenario)
        for rollout in range(rollouts):  # warm: link tables, solver, caches
            run_rollout(scenario, rollout, controller, tables)
        wall = solve = loop = 0.0
        for rollout in range(rollouts):
            start = time.perf_counter()
            result = run_rollout(scenario, rollout, controller, tables)
            wall += time.perf_counter() - start
            solve += result.solver_time_total
            loop += result.loop_wall_time
    return {"steps": float(rollouts * scenario.steps), "wall": wall, "solve": solve, "loop": loop}


def cells(rollouts: int) -> dict[str, float]:
    """The sweep's throughput figures over a small grid, run by its cell runner."""
    from wifi_nmpc_bringup.experiments.cells import (
        apply_overrides,
        load_raw,
        run_cell_group,
        tables_key,
    )
    from wifi_nmpc_bringup.experiments.sweep import throughput

    grid = []
    for interval in CELL_INTERVALS:
        overrides = {
            "rollouts": rollouts,
            "link.twt.wake_interval": interval,
            "link.contention.n_stations": 8,
        }
        grid += [apply_overrides(load_raw(name), overrides) for name in CELL_SCENARIOS]
    groups: dict[str, list[dict[str, Any]]] = {}
    for raw in grid:
        groups.setdefault(tables_key(raw), []).append(raw)
    start = time.perf_counter()
    results = [
        {**result, "ran": True} for group in groups.values() for result in run_cell_group(group)
    ]
    return throughput(results, 1, time.perf_counter() - start)


def worker(path: Path, rollouts: int, cell_rollouts: int) -> None:
    """Measure in this process (the packages on its path) and write JSON to ``path``."""
    import wifi_nmpc_bringup

    out: dict[str, Any] = {"origin": str(Path(wifi_nmpc_bringup.__file__).resolve())}
    out["per_step"] = {name: per_step(name, rollouts) for name in SCENARIOS}
    if cell_rollouts:
        out["cells"] = cells(cell_rollouts)
    path.write_text(json.dumps(out))


def _run(env: dict[str, str], path: Path, rollouts: int, cell_rollouts: int) -> dict[str, Any]:
    arguments = ["--worker", str(path), "--rollouts", str(rollouts)]
    arguments += ["--cells-rollouts", str(cell_rollouts)] if cell_rollouts else ["--no-cells"]
    run_worker(__file__, arguments, env)
    loaded: dict[str, Any] = json.loads(path.read_text())
    return loaded


def _median(runs: list[dict[str, Any]], pick: Any) -> float:
    return statistics.median(pick(run) for run in runs)


def _figures(entry: dict[str, float]) -> dict[str, float]:
    """One run's per-step figures [us] and the loop's own work over the solve [-]."""
    per_step = 1e6 / entry["steps"]
    own = entry["wall"] - entry["solve"]
    return {
        "solve": entry["solve"] * per_step,
        "loop": (entry["loop"] - entry["solve"]) * per_step,
        "outside": (entry["wall"] - entry["loop"]) * per_step,
        "own": own * per_step,
        "ratio": own / entry["solve"],
        "share": entry["solve"] / entry["wall"],
    }


def _per_step_rows(side: str, runs: list[dict[str, Any]]) -> list[str]:
    rows = []
    for name in SCENARIOS:
        figures = [_figures(run["per_step"][name]) for run in runs]

        def median(key: str, figures: list[dict[str, float]] = figures) -> float:
            return statistics.median(figure[key] for figure in figures)

        rows.append(
            f"{name:<24} {side:<7} {median('solve'):>9.1f} {median('loop'):>9.1f} "
            f"{median('outside'):>11.1f} {median('own'):>8.1f} {100 * median('ratio'):>9.0f}% "
            f"{100 * median('share'):>7.0f}%"
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    """Parse the arguments, run the sides alternately, print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", default="83816cd", help="git revision, or 'none'")
    parser.add_argument("--repeats", type=int, default=2, help="runs per side, >= 1")
    parser.add_argument("--rollouts", type=int, default=4, help="timed rollouts per scenario")
    parser.add_argument("--cells-rollouts", type=int, default=4, help="rollouts per cell")
    parser.add_argument("--no-cells", action="store_true", help="skip the small sweep")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.repeats < 1 or args.rollouts < 1 or args.cells_rollouts < 1:
        print(
            "bench_sweep: --repeats, --rollouts and --cells-rollouts must be in [1, inf)",
            file=sys.stderr,
        )
        return 2
    cell_rollouts = 0 if args.no_cells else args.cells_rollouts
    if args.worker:
        worker(Path(args.worker), args.rollouts, cell_rollouts)
        return 0
    sides: dict[str, list[dict[str, Any]]] = {}
    load_before = os.getloadavg()[0]
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as scratch:
        directory = Path(scratch)
        envs = {"now": dict(os.environ)}
        if args.before != "none":
            try:
                envs = {"before": revision_environment(args.before, directory), **envs}
            except subprocess.CalledProcessError:
                print(f"bench_sweep: --before {args.before}: not a git revision", file=sys.stderr)
                return 2
        for repeat in range(args.repeats):
            for side, env in envs.items():
                path = directory / f"{side}{repeat}.json"
                sides.setdefault(side, []).append(_run(env, path, args.rollouts, cell_rollouts))
    wall = time.perf_counter() - start
    print(
        f"bench_sweep: {args.repeats} alternating runs per side, {wall:.0f} s, load average "
        f"{load_before:.1f} -> {os.getloadavg()[0]:.1f} (medians over the runs; "
        f"before = {args.before}, now = this tree)"
    )
    print(
        f"per step [us], {args.rollouts} warm rollouts per scenario, RTI: the solve against "
        "the loop's own work (in the loop / before and after it)"
    )
    print(
        f"{'scenario':<24} {'side':<7} {'solve':>9} {'in loop':>9} {'before+after':>11} "
        f"{'own':>8} {'own/solve':>10} {'solve share':>8}  (medians over the runs)"
    )
    for side, runs in sides.items():
        for row in _per_step_rows(side, runs):
            print(row)
    now = sides["now"]
    worst = max(
        statistics.median(_figures(run["per_step"][name])["ratio"] for run in now)
        for name in SCENARIOS
    )
    print(
        f"target (issue 10, per step): the loop's own work <= {100 * OVERHEAD_TARGET:.0f}% of the "
        f"solve (solve share >= {100 * SOLVE_BOUND_TARGET:.0f}%): worst scenario "
        f"{100 * worst:.0f}%: {'met' if worst <= OVERHEAD_TARGET else 'NOT met'}"
    )
    if cell_rollouts:
        print(
            f"small sweep ({len(CELL_SCENARIOS)} scenarios x TWT {CELL_INTERVALS} s, 8 STAs, "
            f"{cell_rollouts} rollouts per cell, one worker; fixed costs per cell included):"
        )
        for side, runs in sides.items():
            ratio = _median(runs, lambda run: run["cells"]["ratio_to_solve_bound"])
            per_worker = _median(runs, lambda run: run["cells"]["steps_per_second_per_worker"])
            bound = _median(runs, lambda run: run["cells"]["solve_bound_steps_per_second"])
            print(
                f"  {side:<7} {per_worker:>7.0f} steps/s per worker against a solve bound of "
                f"{bound:>6.0f}: {100 * ratio:.0f}% (target >= {100 * SOLVE_BOUND_TARGET:.0f}%: "
                f"{'met' if ratio >= SOLVE_BOUND_TARGET else 'NOT met'})"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
