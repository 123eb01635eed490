"""Tables and figures of analysed bags: what ``analyse`` prints and draws (pure)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from wifi_nmpc_bringup.config.scenario import Scenario
from wifi_nmpc_bringup.experiments import figures
from wifi_nmpc_bringup.experiments.metrics import tracking_errors
from wifi_nmpc_common.world.world import World

if TYPE_CHECKING:
    from wifi_nmpc_bringup.bags.analysis import BagAnalysis


def metrics_table(analyses: Sequence[BagAnalysis]) -> str:
    """A markdown table of the batch experiments' metrics, one row per bag."""
    lines = [
        "| run | mode | steps | violation [%] | collision [%] | RMSE [m] | solver median / P99 "
        "[ms] | delay mean / P99 [ms] | delta_P99 [ms] | loss [%] | lap |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for a in analyses:
        m, lat = a.metrics, a.latency
        lines.append(
            f"| {a.scenario} | {a.time_mode} | {m.samples} | {100 * m.violation_rate:.1f} | "
            f"{100 * m.collision_rate:.1f} | {m.rmse:.4f} | {1e3 * m.solver_median:.2f} / "
            f"{1e3 * m.solver_p99:.2f} | {1e3 * lat.mean:.2f} / {1e3 * lat.p99:.2f} | "
            f"{1e3 * lat.delta_p99:.2f} | {100 * lat.loss_rate:.1f} | "
            f"{'yes' if m.lap_completed else 'no'} |"
        )
    return "\n".join(lines)


def safety_table(analyses: Sequence[BagAnalysis]) -> str:
    """A markdown table of the continuous-time safety along the ground truth's path (the
    batch loop's ``safety``: static and moving discs), one row per bag that has it."""
    lines = [
        "| run | mode | duration [s] | min clearance [mm] | max penetration [mm] | penetration "
        "integral [mm s] | time in violation [s] | episodes | collision time [s] | collisions |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for a in analyses:
        if (c := a.safety) is not None:
            lines.append(
                f"| {a.scenario} | {a.time_mode} | {c.duration:.2f} | {1e3 * c.min_clearance:.2f} "
                f"| {1e3 * c.max_penetration:.2f} | {1e3 * c.penetration_integral:.3f} | "
                f"{c.time_in_violation:.3f} | {c.violation_episodes} | {c.collision_time:.3f} | "
                f"{c.collisions} |"
            )
    return "\n".join(lines)


def draw_figures(analyses: Sequence[BagAnalysis], output: Path, scenario: Scenario) -> list[Path]:
    """The batch experiments' figures (trajectories, error CDF, violations, solve times)."""
    world = World(scenario.world)
    obstacles = np.array(world.obstacle_tuples()).reshape(-1, 3)
    reference = world.reference.states(np.linspace(0.0, world.reference.period, 801))
    labels = [f"{a.scenario} ({a.time_mode} graph)" for a in analyses]
    note = "; ".join(f"{a.scenario}: seed {a.seed}, bag {a.path}" for a in analyses)
    return [
        figures.trajectory_overlay(
            output / "graph_trajectories.png",
            {label: a.states for label, a in zip(labels, analyses, strict=True)},
            reference,
            obstacles,
            world.robot_radius,
            title="Trajectories recorded from the ROS graph",
            note=note,
        ),
        figures.error_cdf(
            output / "graph_error_cdf.png",
            {
                label: tracking_errors(a.states, a.reference)
                for label, a in zip(labels, analyses, strict=True)
            },
            title="Tracking error CDF (ROS graph)",
            note=note,
        ),
        figures.violation_bars(
            output / "graph_violation_rate.png",
            [a.scenario for a in analyses],
            [a.metrics.violation_rate for a in analyses],
            [0.0 for _ in analyses],
            title="Constraint violation rate (ROS graph, one rollout each)",
            note=note,
        ),
        figures.solver_time_distribution(
            output / "graph_solver_time.png",
            {label: a.solve_times for label, a in zip(labels, analyses, strict=True)},
            budget=scenario.dt,
            title="Solver time distribution (ROS graph)",
            note=note,
        ),
    ]
