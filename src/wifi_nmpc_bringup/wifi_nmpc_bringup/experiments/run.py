"""The batch experiment of paper section VI: Table II and Figs. 1-4 in one command.

    experiment                          # S1 S2 S3 S4 S4d x 8 rollouts, 2 workers
    experiment --rollouts 2 --scenarios S1 S4 --output results/experiments/quick

For each scenario: calibrate the tube from the link model (``controller.calibrate``),
run the rollouts across worker processes (:mod:`wifi_nmpc_bringup.batch.workers`: one job
per rollout, each worker builds each controller once and resets it per rollout),
then write

- ``table2.md`` / ``table2.csv``: mean ± std over rollouts of violation rate,
  collision rate, RMSE, P99 solver time, beside the paper's Table II;
- ``summary.json``: scenarios (with seeds), calibrations, per-rollout metrics, timing;
- ``rollouts.npz``: the arrays of every rollout (states, reference, solve times, delays);
- ``fig1_trajectories.png``, ``fig2_error_cdf.png``, ``fig3_violation_rate.png``,
  ``fig4_solver_time.png``.

The command prints the wall time and the share of it spent outside solver calls.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from wifi_nmpc_bringup.batch.loop import RolloutResult
from wifi_nmpc_bringup.batch.workers import Job, Prepared, WorkerCaches, WorkerPool, run_job
from wifi_nmpc_bringup.config.calibration import Calibration
from wifi_nmpc_bringup.config.scenario import (
    PAPER_CONDITIONS,
    Scenario,
    load_scenario,
    scenario_from_dict,
)
from wifi_nmpc_bringup.experiments import figures
from wifi_nmpc_bringup.experiments.metrics import (
    ConditionSummary,
    summarise_condition,
    tracking_errors,
)
from wifi_nmpc_common.errors import ConfigError, WifiNmpcError
from wifi_nmpc_common.world.world import World

EXIT_BAD_INPUT = 2

PAPER_TABLE_II: dict[str, dict[str, float]] = {
    # The paper's Table II (violation rate [-], RMSE [m], P99 solver time [s]).
    "S1": {"violation_rate": 0.151, "rmse": 0.138, "solver_p99": 0.0527},
    "S2": {"violation_rate": 0.151, "rmse": 0.138, "solver_p99": 0.0527},
    "S3": {"violation_rate": 0.148, "violation_std": 0.005, "rmse": 0.138, "solver_p99": 0.0650},
    "S4": {"violation_rate": 0.111, "violation_std": 0.008, "rmse": 0.191, "solver_p99": 0.0572},
    "S4d": {"violation_rate": 0.115, "violation_std": 0.003, "rmse": 0.189, "solver_p99": 0.0572},
}


@dataclass
class ConditionResult:
    """One scenario's rollouts, calibration and Table II row."""

    scenario: Scenario
    calibration: Calibration | None
    rollouts: list[RolloutResult]
    summary: ConditionSummary


@dataclass
class ExperimentResult:
    """The whole experiment and its timing.

    Attributes:
        conditions: per scenario, in the order given.
        wall_time: from start to the last rollout's result [s] (figures and the
            workers' shut-down excluded).
        solver_time: time in solver calls: the controller calls, timed around
            each call by the rollout loops [s] (the Table II solve times are the
            controller's own timing of each solve, a little shorter).
        loop_time: sum of the rollout loops' wall times [s].
        build_time: sum of the controller builds [s].
        calibration_time: sum of the preparations (link tables, calibration, the
            rollouts' link outcomes) [s].
        workers: processes used.
        outputs: name -> path of every file written.
    """

    conditions: list[ConditionResult]
    wall_time: float
    solver_time: float
    loop_time: float
    build_time: float
    calibration_time: float
    workers: int
    outputs: dict[str, Path] = field(default_factory=dict)
    job_time: float = 0.0
    """Sum of the rollout jobs' wall times in the workers (builds included) [s]."""
    shutdown_time: float = 0.0
    """Stopping the worker processes after the last rollout [s] (not in ``wall_time``)."""

    @property
    def rollout_count(self) -> int:
        """Rollouts run."""
        return sum(len(c.rollouts) for c in self.conditions)

    @property
    def step_count(self) -> int:
        """Control steps run."""
        return sum(len(r.solve_times) for c in self.conditions for r in c.rollouts)

    @property
    def solve_time(self) -> float:
        """Sum of the controllers' own timing of each solve [s] (inside ``solver_time``)."""
        return float(sum(r.solver_time_total for c in self.conditions for r in c.rollouts))

    @property
    def solve_overhead_share(self) -> float:
        """:attr:`overhead_share` counting only the controllers' own solve timing."""
        available = self.wall_time * self.workers
        return 1.0 - self.solve_time / available if available > 0 else math.nan

    @property
    def overhead_share(self) -> float:
        """Share of the available worker time (wall x workers) not spent in solver calls."""
        available = self.wall_time * self.workers
        return 1.0 - self.solver_time / available if available > 0 else math.nan

    @property
    def loop_overhead_share(self) -> float:
        """Share of the rollout loops' own time not spent in solver calls."""
        return 1.0 - self.solver_time / self.loop_time if self.loop_time > 0 else math.nan

    def time_breakdown(self) -> dict[str, float]:
        """Where the available worker time (wall x workers) went [s]; the parts sum to it.

        ``solver``: solver calls; ``loops``: the rollout loops outside them
        (link, plant, the loop's own Python); ``rollout_setup``: rollout jobs
        outside their loops and builds (set-up, metrics, job hand-over in the
        worker); ``builds``: controller builds; ``preparations``: link tables,
        calibration, the rollouts' link outcomes run before them; ``other``: the
        rest (pool start-up, scheduling, results crossing the pipes, workers idle
        at the end).
        """
        parts = {
            "solver": self.solver_time,
            "loops": self.loop_time - self.solver_time,
            "rollout_setup": self.job_time - self.loop_time - self.build_time
            if self.job_time > 0
            else 0.0,
            "builds": self.build_time,
            "preparations": self.calibration_time,
        }
        parts["other"] = self.wall_time * self.workers - sum(parts.values())
        return parts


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
    prepared: list[Prepared | None] = [None] * len(scenarios)
    collected: list[list[RolloutResult]] = [[] for _ in scenarios]
    bar = Progress(sum(s.rollouts for s in scenarios), progress, start)
    totals = {"build": 0.0, "prepare": 0.0}

    def rollout_jobs(index: int, ready: Prepared) -> list[tuple[Any, Job]]:
        return [
            (
                ("rollout", index),
                (
                    "rollout",
                    ready.scenario,
                    rollout,
                    ready.tables_key,
                    ready.link[rollout] if ready.link else None,
                ),
            )
            for rollout in range(scenarios[index].rollouts)
        ]

    def needs_preparation(scenario: Scenario) -> bool:
        return bool(scenario.calibrate or scenario.link.enabled)

    first: list[tuple[Any, Job]] = []
    for index, scenario in enumerate(scenarios):
        if needs_preparation(scenario):
            first.append((("prepare", index), ("prepare", scenario.to_dict())))
    for index, scenario in enumerate(scenarios):
        if not needs_preparation(scenario):
            ready = Prepared(scenario.to_dict(), None, 0.0)
            prepared[index] = ready
            first.extend(rollout_jobs(index, ready))

    def handle(
        tag: tuple[str, int],
        payload: Any,
        queue: Callable[[Any, Job], None],
        attach: Callable[[str, Any], None] | None = None,
    ) -> None:
        kind, index = tag
        if kind == "prepare":
            prepared[index] = payload
            totals["prepare"] += payload.time
            if attach is not None and payload.tables_key is not None:
                attach(payload.tables_key, payload.tables)
            for job_tag, job in rollout_jobs(index, payload):
                queue(job_tag, job)
        else:
            result, build_time = payload
            collected[index].append(result)
            totals["build"] += build_time
            bar.advance(1, scenarios[index].name)

    if workers == 1:
        caches = WorkerCaches()
        queue = list(first)
        while queue:
            tag, job = queue.pop(0)
            handle(tag, run_job(job, caches), lambda t, j: queue.append((t, j)))
        wall_time = time.perf_counter() - start
        shutdown_time = 0.0
    else:
        with WorkerPool(workers) as pool:
            for tag, payload in pool.run(first):
                handle(tag, payload, pool.push, pool.attach)
            # the last rollout is back: the wall time ends here, the workers'
            # shut-down (reported apart) is not part of the run
            wall_time = time.perf_counter() - start
        shutdown_time = time.perf_counter() - start - wall_time
    calibrated: list[tuple[Scenario, Calibration | None]] = []
    for done in prepared:
        if done is None:  # pragma: no cover - every scenario is prepared above
            raise WifiNmpcError("a scenario was not prepared")
        calibrated.append((scenario_from_dict(done.scenario), done.calibration))
    build_time, calibration_time = totals["build"], totals["prepare"]

    conditions = []
    for (scenario, calibration), results in zip(calibrated, collected, strict=True):
        results.sort(key=lambda r: r.rollout)
        summary = summarise_condition(scenario.name, [r.metrics for r in results])
        conditions.append(ConditionResult(scenario, calibration, results, summary))
    rollouts = [r for c in conditions for r in c.rollouts]
    return ExperimentResult(
        conditions=conditions,
        wall_time=wall_time,
        solver_time=float(sum(r.solver_call_time for r in rollouts)),
        loop_time=float(sum(r.loop_wall_time for r in rollouts)),
        build_time=build_time,
        calibration_time=calibration_time,
        workers=workers,
        job_time=float(sum(r.extra.get("job_wall_time", 0.0) for r in rollouts)),
        shutdown_time=shutdown_time,
    )


# ---- outputs -----------------------------------------------------------------------


def _paper_cell(name: str, key: str, scale: float, digits: int, unit: str) -> str:
    row = PAPER_TABLE_II.get(name)
    if row is None or key not in row:
        return "-"
    text = f"{row[key] * scale:.{digits}f}"
    std_key = "violation_std" if key == "violation_rate" else ""
    if std_key and std_key in row:
        text += f" ± {row[std_key] * scale:.{digits}f}"
    return text + unit


def table_rows(result: ExperimentResult) -> list[dict[str, Any]]:
    """Table II rows as plain mappings (CSV and JSON)."""
    rows = []
    for condition in result.conditions:
        s, summary = condition.scenario, condition.summary
        paper = PAPER_TABLE_II.get(s.name, {})
        rows.append(
            {
                "scenario": s.name,
                "seed": s.seed,
                "description": s.description,
                "rollouts": summary.rollouts,
                "laps_completed": summary.laps_completed,
                "violation_rate_mean": summary.violation_rate.mean,
                "violation_rate_std": summary.violation_rate.std,
                "collision_rate_mean": summary.collision_rate.mean,
                "collision_rate_std": summary.collision_rate.std,
                "rmse_mean_m": summary.rmse.mean,
                "rmse_std_m": summary.rmse.std,
                "solver_p99_mean_s": summary.solver_p99.mean,
                "solver_p99_std_s": summary.solver_p99.std,
                "delta_p99_s": (
                    condition.calibration.delta_p99
                    if condition.calibration
                    else s.controller.delta_p99
                ),
                "paper_violation_rate": paper.get("violation_rate", math.nan),
                "paper_rmse_m": paper.get("rmse", math.nan),
                "paper_solver_p99_s": paper.get("solver_p99", math.nan),
            }
        )
    return rows


def table_markdown(result: ExperimentResult) -> str:
    """Table II as produced, each cell beside the paper's value."""
    backend = {c.scenario.controller.backend for c in result.conditions}
    lines = [
        "# Table II as produced (mean ± std over rollouts), beside the paper's",
        "",
        f"Backend: {', '.join(sorted(backend))}; wall time {result.wall_time:.1f} s on "
        f"{result.workers} workers; {result.rollout_count} rollouts, {result.step_count} steps.",
        "",
        "| Condition | seed | rollouts | laps | Viol. rate | paper | Collision rate | RMSE (m) "
        "| paper | P99 solver (ms) | paper | δ_P99 (ms) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for condition in result.conditions:
        s, m = condition.scenario, condition.summary
        delta = condition.calibration.delta_p99 if condition.calibration else None
        lines.append(
            f"| {s.name}: {s.description} | {s.seed} | {m.rollouts} | {m.laps_completed} "
            f"| {m.violation_rate.format(100, 1, '%')} "
            f"| {_paper_cell(s.name, 'violation_rate', 100, 1, '%')} "
            f"| {m.collision_rate.format(100, 1, '%')} "
            f"| {m.rmse.format(1, 3)} | {_paper_cell(s.name, 'rmse', 1, 3, '')} "
            f"| {m.solver_p99.format(1e3, 2)} | {_paper_cell(s.name, 'solver_p99', 1e3, 1, '')} "
            f"| {'-' if delta is None else f'{delta * 1e3:.2f}'} |"
        )
    lines.append("")
    return "\n".join(lines)


def write_outputs(result: ExperimentResult, output: Path, draw_figures: bool = True) -> None:
    """Write tables, JSON summary, arrays and figures into ``output``."""
    output.mkdir(parents=True, exist_ok=True)
    rows = table_rows(result)
    paths = result.outputs
    paths["table_md"] = output / "table2.md"
    paths["table_md"].write_text(table_markdown(result), encoding="utf-8")
    paths["table_csv"] = output / "table2.csv"
    with paths["table_csv"].open("w", newline="", encoding="utf-8") as stream:
        writer = csv.DictWriter(stream, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    summary = {
        "timing": {
            "wall_time_s": result.wall_time,
            "solver_time_s": result.solver_time,
            "loop_time_s": result.loop_time,
            "controller_build_time_s": result.build_time,
            "calibration_time_s": result.calibration_time,
            "workers": result.workers,
            "shutdown_time_s": result.shutdown_time,
            "overhead_share": result.overhead_share,
            "controller_solve_time_s": result.solve_time,
            "solve_overhead_share": result.solve_overhead_share,
            "loop_overhead_share": result.loop_overhead_share,
            "breakdown_s": result.time_breakdown(),
            "rollouts": result.rollout_count,
            "steps": result.step_count,
        },
        "table": rows,
        "conditions": [
            {
                "scenario": c.scenario.to_dict(),
                "calibration": None if c.calibration is None else c.calibration.to_dict(),
                "summary": c.summary.to_dict(),
                "rollouts": [
                    {
                        "rollout": r.rollout,
                        "seed": r.seed,
                        "metrics": r.metrics.to_dict(),
                        "fallbacks": sum(1 for f in r.fallback if f),
                        "lost_commands": int(np.sum(~r.delivered)),
                        "discarded_commands": r.discarded,
                        "timeouts": r.timeouts,
                        "mean_delay_s": float(np.nanmean(r.delays)) if r.delivered.any() else None,
                        "loop_wall_time_s": r.loop_wall_time,
                        "solver_time_s": r.solver_time_total,
                        "solver_call_time_s": r.solver_call_time,
                    }
                    for r in c.rollouts
                ],
            }
            for c in result.conditions
        ],
    }
    paths["summary"] = output / "summary.json"
    paths["summary"].write_text(json.dumps(summary, indent=2, default=_json_default), "utf-8")
    arrays: dict[str, np.ndarray] = {}
    for c in result.conditions:
        for r in c.rollouts:
            prefix = f"{r.scenario}_seed{r.seed}_r{r.rollout}"
            arrays[f"{prefix}_times"] = r.times
            arrays[f"{prefix}_states"] = r.states
            arrays[f"{prefix}_reference"] = r.reference
            arrays[f"{prefix}_commands"] = r.commands
            arrays[f"{prefix}_solve_times"] = r.solve_times
            arrays[f"{prefix}_delays"] = r.delays
    paths["arrays"] = output / "rollouts.npz"
    np.savez_compressed(paths["arrays"], **arrays)  # type: ignore[arg-type]
    if draw_figures:
        draw_experiment_figures(result, output)


def _json_default(value: object) -> object:
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON-serialisable: {type(value).__name__}")


def _label(condition: ConditionResult) -> str:
    return f"{condition.scenario.name} (seed {condition.scenario.seed})"


def draw_experiment_figures(result: ExperimentResult, output: Path) -> None:
    """Figs. 1-4 of the paper from the experiment's arrays."""
    by_name = {c.scenario.name: c for c in result.conditions}
    first = result.conditions[0]
    world = World(first.scenario.world)
    obstacles = np.array(world.obstacle_tuples()).reshape(-1, 3)
    note_all = "; ".join(
        f"{c.scenario.name}: seed {c.scenario.seed}, {len(c.rollouts)} rollouts"
        for c in result.conditions
    )
    reference = world.reference.states(np.linspace(0.0, world.reference.period, 801))
    pair = [by_name[n] for n in ("S1", "S4") if n in by_name] or result.conditions[:2]
    paths = result.outputs
    paths["fig1"] = figures.trajectory_overlay(
        output / "fig1_trajectories.png",
        {f"{_label(c)}, rollout {c.rollouts[0].rollout}": c.rollouts[0].states for c in pair},
        reference,
        obstacles,
        world.robot_radius,
        title="Trajectory overlay: " + " vs ".join(c.scenario.name for c in pair),
        note="; ".join(f"{c.scenario.name}: {c.scenario.description}" for c in pair),
    )
    errors = {
        _label(c): np.concatenate(
            [tracking_errors(r.states[1:], r.reference[1:]) for r in c.rollouts]
        )
        for c in result.conditions
    }
    paths["fig2"] = figures.error_cdf(
        output / "fig2_error_cdf.png", errors, title="Tracking error CDF", note=note_all
    )
    paths["fig3"] = figures.violation_bars(
        output / "fig3_violation_rate.png",
        [c.scenario.name for c in result.conditions],
        [c.summary.violation_rate.mean for c in result.conditions],
        [c.summary.violation_rate.std for c in result.conditions],
        paper={name: row["violation_rate"] for name, row in PAPER_TABLE_II.items()},
        title="Constraint violation rate (±1σ over rollouts)",
        note=note_all,
    )
    solver_pair = [by_name[n] for n in ("S1", "S4") if n in by_name] or result.conditions[:2]
    paths["fig4"] = figures.solver_time_distribution(
        output / "fig4_solver_time.png",
        {_label(c): np.concatenate([r.solve_times for r in c.rollouts]) for c in solver_pair},
        budget=first.scenario.dt,
        title="Solver time distribution (backend "
        + ", ".join(sorted({c.scenario.controller.backend for c in solver_pair}))
        + ")",
        note="; ".join(f"{c.scenario.name}: seed {c.scenario.seed}" for c in solver_pair),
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
    report(
        f"wall time {result.wall_time:.2f} s for {result.rollout_count} rollouts x "
        f"{result.step_count // max(result.rollout_count, 1)} steps on {result.workers} workers "
        f"(link tables + calibration + link runs {result.calibration_time:.2f} s, "
        f"controller builds "
        f"{result.build_time:.2f} s); workers' shut-down {result.shutdown_time:.2f} s, "
        f"outputs and figures {output_time:.2f} s more"
    )
    report(
        f"solver calls {result.solver_time:.2f} s; time outside solver calls: "
        f"{100 * result.overhead_share:.1f}% of wall x workers "
        f"({100 * result.solve_overhead_share:.1f}% by the controllers' own timing of "
        f"their solves, {result.solve_time:.2f} s), "
        f"{100 * result.loop_overhead_share:.1f}% of the rollout loops"
    )
    available = result.wall_time * result.workers
    if available > 0:
        report(
            "wall x workers "
            + f"{available:.2f} s: "
            + ", ".join(
                f"{name.replace('_', ' ')} {100 * value / available:.1f}%"
                for name, value in result.time_breakdown().items()
            )
        )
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
