#!/usr/bin/env python3
"""Benchmark of the batch experiment: the full Table II run and per-step costs.

Prints (1) the full run (5 conditions x 8 rollouts x 200 steps, fastest backend,
2 workers): wall time and the share outside solver calls; (2) in one process,
the per-step cost of each part of the loop against the solve itself (ratios in
the same process, robust to a loaded machine).

    python scripts/bench_experiment.py [--backend rti] [--workers 2]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from unicycle_sim.plant import UnicyclePlant
from wifi6_link_emulator.scheduler import LinkScheduler
from wifi6_link_emulator.streams import contention_tables
from wifi_nmpc_bringup.batch.loop import (
    build_controller,
    rollout_link_outcomes,
    run_rollout,
    warm_link_tables,
)
from wifi_nmpc_bringup.config.calibration import calibrated_scenario
from wifi_nmpc_bringup.config.scenario import PAPER_CONDITIONS, load_scenario
from wifi_nmpc_bringup.experiments.run import prepare_scenarios, run_experiment
from wifi_nmpc_common.rng import child_rng


def per_step_costs(backend: str, rollouts: int = 6) -> None:
    """Per-step cost [us] of loop, link, plant and solver in this process.

    S1: ideal link. S3: the loop as the experiment runs it (link outcomes run
    before the rollout, the loop reads them), and ``run_rollout`` running the command
    link itself (the whole flow at once before its loop; packet by packet in the loop
    only with a ``measured`` compute time or a link that follows the TWT advice).
    """
    for name in ("S1", "S3"):
        scenario, _ = calibrated_scenario(load_scenario(name).with_controller(backend=backend))
        controller = build_controller(scenario)
        tables = contention_tables(scenario.link, scenario.seed)
        warm_link_tables(scenario, tables)
        link_start = time.perf_counter()
        outcomes = (
            [rollout_link_outcomes(scenario, r, tables) for r in range(rollouts)]
            if scenario.link.enabled
            else None
        )
        link_time = time.perf_counter() - link_start
        run_rollout(scenario, 0, controller, tables)  # warm caches
        modes = [("command link run by run_rollout", False)]
        if outcomes is not None:
            modes.insert(0, ("link outcomes run before", True))
        for label, precomputed in modes:
            loop = solver = 0.0
            steps = 0
            for rollout in range(rollouts):
                if precomputed and outcomes is not None:
                    result = run_rollout(
                        scenario, rollout, controller, link_outcomes=outcomes[rollout]
                    )
                else:
                    result = run_rollout(scenario, rollout, controller, tables)
                loop += result.loop_wall_time
                solver += result.solver_call_time
                steps += scenario.steps
            print(
                f"{name} ({label if scenario.link.enabled else 'ideal link'}): per step "
                f"{1e6 * loop / steps:7.1f} us, solver calls {1e6 * solver / steps:7.1f} us,"
                f" outside solver calls {1e6 * (loop - solver) / steps:6.1f} us"
                f" ({100 * (1 - solver / loop):.1f}% of the loop)"
            )
            if not scenario.link.enabled:
                break
        if outcomes is not None:
            print(
                f"{name}: link outcomes run before the rollouts (tables built): "
                f"{1e6 * link_time / (rollouts * scenario.steps):.1f} us/step"
            )
    scenario = load_scenario("S3")
    scheduler = LinkScheduler(
        scenario.link, child_rng(0, "bench"), contention_tables(scenario.link, 0)
    )
    for k in range(2000):
        scheduler.transmit(0.1 * k + 0.002)
    start = time.perf_counter()
    count = 5000
    for k in range(2000, 2000 + count):
        scheduler.transmit(0.1 * k + 0.002)
    print(f"link scheduler transmit: {1e6 * (time.perf_counter() - start) / count:.1f} us/packet")
    plant = UnicyclePlant(scenario.plant, np.zeros(3))
    start = time.perf_counter()
    for k in range(count):
        plant.advance_to(0.1 * k)
        plant.measure()
        plant.submit(k, 0.1 * k + 0.002, 0.1 * k + 0.05, 0.4, 0.1)
    print(f"plant advance + measure + submit: {1e6 * (time.perf_counter() - start) / count:.1f} us")


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backend", default="rti")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    scenarios = prepare_scenarios(list(PAPER_CONDITIONS), backend=args.backend)
    result = run_experiment(scenarios, workers=args.workers)
    print(
        f"full Table II run ({result.rollout_count} rollouts, {result.step_count} steps, "
        f"backend {args.backend}, {args.workers} workers): wall {result.wall_time:.2f} s, "
        f"solver calls {result.solver_time:.2f} s, outside solver calls "
        f"{100 * result.overhead_share:.1f}% of wall x workers "
        f"({100 * result.solve_overhead_share:.1f}% by the controllers' own solve timing), "
        f"{100 * result.loop_overhead_share:.1f}% of the rollout loops "
        f"(controller builds {result.build_time:.2f} s, "
        f"preparations: link tables + calibration + link runs {result.calibration_time:.2f} s)"
    )
    available = result.wall_time * result.workers
    print(
        f"wall x workers {available:.2f} s: "
        + ", ".join(
            f"{name.replace('_', ' ')} {value:.2f} s ({100 * value / available:.1f}%)"
            for name, value in result.time_breakdown().items()
        )
    )
    per_step_costs(args.backend)
    print(f"(command: python {Path(__file__).name} --backend {args.backend})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
