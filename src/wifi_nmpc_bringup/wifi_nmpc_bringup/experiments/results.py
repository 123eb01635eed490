"""What the batch experiment produced: per condition and in all, with its timing (pure)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from wifi_nmpc_bringup.batch.loop import RolloutResult
from wifi_nmpc_bringup.config.calibration import Calibration
from wifi_nmpc_bringup.config.scenario import Scenario
from wifi_nmpc_bringup.experiments.metrics import ConditionSummary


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
