"""The batch experiment's outputs: Table II, the JSON summary, the arrays, Figs. 1-4 (pure).

:func:`write_outputs` writes into the output directory

- ``table2.md`` / ``table2.csv``: mean ± std over rollouts of violation rate,
  collision rate, RMSE, P99 solver time, beside the paper's Table II;
- ``summary.json``: scenarios (with seeds), calibrations, per-rollout metrics, timing;
- ``rollouts.npz``: the arrays of every rollout (states, reference, solve times, delays);
- ``fig1_trajectories.png``, ``fig2_error_cdf.png``, ``fig3_violation_rate.png``,
  ``fig4_solver_time.png``;

:func:`timing_lines` says where the wall time went.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from wifi_nmpc_bringup.experiments import figures
from wifi_nmpc_bringup.experiments.metrics import tracking_errors
from wifi_nmpc_bringup.experiments.paper import PAPER_TABLE_II
from wifi_nmpc_bringup.experiments.results import ConditionResult, ExperimentResult
from wifi_nmpc_common.world.world import World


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


def timing_lines(result: ExperimentResult, output_time: float) -> list[str]:
    """Where the time went: wall, solver share, breakdown (``output_time``: writing [s])."""
    lines = [
        f"wall time {result.wall_time:.2f} s for {result.rollout_count} rollouts x "
        f"{result.step_count // max(result.rollout_count, 1)} steps on {result.workers} workers "
        f"(link tables + calibration + link runs {result.calibration_time:.2f} s, "
        f"controller builds "
        f"{result.build_time:.2f} s); workers' shut-down {result.shutdown_time:.2f} s, "
        f"outputs and figures {output_time:.2f} s more",
        f"solver calls {result.solver_time:.2f} s; time outside solver calls: "
        f"{100 * result.overhead_share:.1f}% of wall x workers "
        f"({100 * result.solve_overhead_share:.1f}% by the controllers' own timing of "
        f"their solves, {result.solve_time:.2f} s), "
        f"{100 * result.loop_overhead_share:.1f}% of the rollout loops",
    ]
    available = result.wall_time * result.workers
    if available > 0:
        lines.append(
            "wall x workers "
            + f"{available:.2f} s: "
            + ", ".join(
                f"{name.replace('_', ' ')} {100 * value / available:.1f}%"
                for name, value in result.time_breakdown().items()
            )
        )
    return lines
