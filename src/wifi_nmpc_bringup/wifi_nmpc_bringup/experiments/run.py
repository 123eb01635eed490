"""The batch experiment of paper section VI: Table II and Figs. 1-4 in one command.

    experiment                          # S1 S2 S3 S4 S4d x 8 rollouts, 2 workers
    experiment --rollouts 2 --scenarios S1 S4 --output results/experiments/quick

For each scenario: calibrate the tube from the link model (``controller.calibrate``),
run the rollouts across worker processes (:mod:`wifi_nmpc_bringup.batch.workers`: one job
per rollout, each worker builds each controller once and resets it per rollout,
in the order of :class:`wifi_nmpc_bringup.batch.jobs.Schedule`), then write the
tables, the summary, the arrays and the figures
(:mod:`wifi_nmpc_bringup.experiments.report`).

The command prints the wall time and the share of it spent outside solver calls.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TextIO

from wifi_nmpc_bringup.batch.jobs import Job, JobKind, Prepared, Schedule, Tag
from wifi_nmpc_bringup.batch.workers import WorkerCaches, WorkerPool, run_job
from wifi_nmpc_bringup.config.scenario import (
    PAPER_CONDITIONS,
    Scenario,
    load_scenario,
    scenario_from_dict,
)
from wifi_nmpc_bringup.experiments.metrics import summarise_condition
from wifi_nmpc_bringup.experiments.report import table_markdown, timing_lines, write_outputs
from wifi_nmpc_bringup.experiments.results import ConditionResult, ExperimentResult
from wifi_nmpc_common.errors import EXIT_BAD_INPUT, ConfigError, WifiNmpcError


class Progress:
    """One self-overwriting progress line on a stream (stderr)."""

    def __init__(self, total: int, stream: TextIO | None, start: float) -> None:
        self.total = total
        self.done = 0
        self.stream = stream
        self.start = start

    def advance(self, count: int, label: str) -> None:
        """Count ``count`` finished rollouts of ``label`` and redraw."""
        self.done += count
        if self.stream is None:
            return
        elapsed = time.perf_counter() - self.start
        width = 30
        filled = int(width * self.done / max(self.total, 1))
        bar = "#" * filled + "." * (width - filled)
        self.stream.write(
            f"\r[{bar}] {self.done}/{self.total} rollouts  last: {label:<4}  {elapsed:6.1f} s"
        )
        if self.done >= self.total:
            self.stream.write("\n")
        self.stream.flush()


def run_experiment(
    scenarios: Sequence[Scenario],
    workers: int = 2,
    progress: TextIO | None = None,
) -> ExperimentResult:
    """Calibrate and run every scenario's rollouts, across ``workers`` processes.

    Preparations go first, as jobs on the pool (per scenario: link tables,
    calibration and, with a fixed compute time, every rollout's link outcomes,
    which the rollout jobs carry, so no table crosses a pipe; with ``measured``
    the tables are shipped to each worker once), overlapping the rollouts of
    the scenarios that need none; a scenario's rollouts are queued as soon as
    its preparation is back; one job per rollout goes to whichever worker is free.
    With ``workers == 1`` everything runs in this process. The results do not
    depend on the number of workers or on the order jobs ran in.

    Args:
        scenarios: the conditions (their ``rollouts`` say how many).
        workers: processes; 1 runs in this process.
        progress: stream for the progress line (None: silent).
    """
    if workers < 1:
        raise ConfigError("workers", f"must be an integer in [1, inf), got {workers}")
    start = time.perf_counter()
    schedule = Schedule(scenarios)
    bar = Progress(sum(s.rollouts for s in scenarios), progress, start)

    def take(tag: Tag, answer: Any) -> list[tuple[Tag, Job]]:
        if tag.kind is JobKind.ROLLOUT:
            bar.advance(1, scenarios[tag.index].name)
        return schedule.take(tag, answer)

    if workers == 1:
        caches = WorkerCaches()
        queue = schedule.first_jobs()
        while queue:
            tag, job = queue.pop(0)
            queue += take(tag, run_job(job, caches))
        wall_time = time.perf_counter() - start
        shutdown_time = 0.0
    else:
        with WorkerPool(workers) as pool:
            for tag, answer in pool.run(schedule.first_jobs()):
                if isinstance(answer, Prepared) and answer.tables_key is not None:
                    pool.attach(answer.tables_key, answer.tables)
                for next_tag, job in take(tag, answer):
                    pool.push(next_tag, job)
            # the last rollout is back: the wall time ends here, the workers'
            # shut-down (reported apart) is not part of the run
            wall_time = time.perf_counter() - start
        shutdown_time = time.perf_counter() - start - wall_time
    conditions = []
    for scenario, calibration, results in schedule.conditions():
        summary = summarise_condition(scenario.name, [r.metrics for r in results])
        conditions.append(ConditionResult(scenario, calibration, results, summary))
    rollouts = [r for c in conditions for r in c.rollouts]
    return ExperimentResult(
        conditions=conditions,
        wall_time=wall_time,
        solver_time=float(sum(r.solver_call_time for r in rollouts)),
        loop_time=float(sum(r.loop_wall_time for r in rollouts)),
        build_time=schedule.build_time,
        calibration_time=schedule.prepare_time,
        workers=workers,
        job_time=float(sum(r.extra.get("job_wall_time", 0.0) for r in rollouts)),
        shutdown_time=shutdown_time,
    )


# ---- command line ------------------------------------------------------------------


def _compute_time(text: str) -> float | str:
    if text == "measured":
        return text
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(
            "--compute-time", f"must be 'measured' or seconds >= 0, got {text!r}"
        ) from None
    if not math.isfinite(value) or value < 0:
        raise ConfigError(
            "--compute-time", f"must be 'measured' or seconds in [0, inf), got {text}"
        )
    return value


def prepare_scenarios(
    names: Sequence[str],
    rollouts: int | None = None,
    steps: int | None = None,
    backend: str | None = None,
    compute_time: float | str | None = None,
) -> list[Scenario]:
    """Load scenarios (names or paths) and apply command-line overrides (validated)."""
    scenarios = []
    for name in names:
        scenario = load_scenario(name)
        if rollouts is not None:
            if rollouts < 1:
                raise ConfigError("--rollouts", f"must be an integer in [1, inf), got {rollouts}")
            scenario = scenario.replace(rollouts=rollouts)
        if steps is not None:
            if steps < 1:
                raise ConfigError("--steps", f"must be an integer in [1, inf), got {steps}")
            scenario = scenario.replace(steps=steps)
        if backend is not None:
            scenario = scenario.with_controller(backend=backend)
        if compute_time is not None:
            data = scenario.to_dict()
            data["batch"]["compute_time"] = compute_time
            scenario = scenario_from_dict(data, scenario.source)
        scenarios.append(scenario)
    return scenarios


def experiment(
    names: Sequence[str] = PAPER_CONDITIONS,
    output: Path = Path("results/experiments/table2"),
    rollouts: int | None = None,
    steps: int | None = None,
    workers: int = 2,
    backend: str | None = None,
    compute_time: float | str | None = None,
    draw_figures: bool = True,
    progress: TextIO | None = sys.stderr,
    report: Callable[[str], None] = print,
) -> ExperimentResult:
    """Run the experiment, write its outputs and report the table and timing."""
    scenarios = prepare_scenarios(names, rollouts, steps, backend, compute_time)
    result = run_experiment(scenarios, workers=workers, progress=progress)
    figure_start = time.perf_counter()
    write_outputs(result, output, draw_figures)
    output_time = time.perf_counter() - figure_start
    report(table_markdown(result))
    for line in timing_lines(result, output_time):
        report(line)
    for name, path in result.outputs.items():
        report(f"{name}: {path}")
    return result


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``experiment`` (see ``--help``)."""
    parser = argparse.ArgumentParser(
        prog="experiment", description="Batch experiment: Table II and Figs. 1-4 of the paper."
    )
    parser.add_argument(
        "--scenarios",
        nargs="+",
        default=list(PAPER_CONDITIONS),
        help="scenario names (shipped) or YAML paths [default: S1 S2 S3 S4 S4d]",
    )
    parser.add_argument("--rollouts", type=int, help="rollouts per scenario [default: the file's]")
    parser.add_argument("--steps", type=int, help="steps per rollout [default: the file's]")
    parser.add_argument(
        "--workers",
        type=int,
        default=min(2, os.cpu_count() or 1),
        help="worker processes [default: 2]",
    )
    parser.add_argument("--backend", help="controller backend override (rti, ipopt, fatrop)")
    parser.add_argument(
        "--compute-time",
        type=str,
        help="send offset after each tick [s] or 'measured' [default: the file's]",
    )
    parser.add_argument(
        "--output",
        type=Path,
        default=Path("results/experiments/table2"),
        help="output directory [default: results/experiments/table2]",
    )
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument("--quiet", action="store_true", help="no progress line")
    args = parser.parse_args(argv)
    try:
        if args.workers < 1:
            raise ConfigError("--workers", f"must be an integer in [1, inf), got {args.workers}")
        experiment(
            names=args.scenarios,
            output=args.output,
            rollouts=args.rollouts,
            steps=args.steps,
            workers=args.workers,
            backend=args.backend,
            compute_time=None if args.compute_time is None else _compute_time(args.compute_time),
            draw_figures=not args.no_figures,
            progress=None if args.quiet else sys.stderr,
        )
    except WifiNmpcError as error:
        print(f"experiment: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return 0


if __name__ == "__main__":
    sys.exit(main())
