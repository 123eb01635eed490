"""Closed-loop metrics on plain arrays (batch rollouts and recorded bags alike).

Definitions (``../shared/DESIGN.md``, shared definitions):

- tracking error: Euclidean position error against the time-indexed reference
  at each sample [m]; RMSE is its root mean square over all samples;
- violation: a sample at which the robot's disc (``robot_radius``) overlaps an
  obstacle's disc (static, or moving where it is at the sample's instant);
  violation rate = violating samples / all samples;
- collision: the robot's centre inside an obstacle's disc, counted apart;
- solver time: wall time of one controller solve [s]; median, P99, max;
- lap completed: the final position error and the closest approach to each
  checkpoint (the lobe tips) are below a tolerance: the robot went round, it
  did not stall behind an obstacle.

Every function takes numpy arrays (times, states, reference states, obstacle
``(x, y, radius)`` rows, solve times, delays), so the ROS-graph analysis can
feed it what it reads from a bag.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.world.clearance import disc_clearance, row_min
from wifi_nmpc_common.world.moving import MovingObstacle

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def _positions(states: ArrayLike) -> FloatArray:
    array = np.asarray(states, dtype=float)
    if array.ndim != 2 or array.shape[1] < 2:
        raise ValueError(f"states must be an (n, >=2) array of positions, got shape {array.shape}")
    return array[:, :2]


def _obstacle_rows(obstacles: ArrayLike | Sequence[Sequence[float]]) -> FloatArray:
    array = np.asarray(obstacles, dtype=float)
    if array.size == 0:
        return np.zeros((0, 3))
    if array.ndim != 2 or array.shape[1] != 3:
        raise ValueError(f"obstacles must be (m, 3) rows of (x, y, radius), got {array.shape}")
    return array


def tracking_errors(states: ArrayLike, reference: ArrayLike) -> FloatArray:
    """Position error at each sample [m]: ``|p - p_ref|`` for (n, >=2) arrays."""
    positions, reference_positions = _positions(states), _positions(reference)
    if positions.shape != reference_positions.shape:
        raise ValueError(
            f"states {positions.shape} and reference {reference_positions.shape} differ in length"
        )
    errors: FloatArray = np.hypot(*(positions - reference_positions).T)
    return errors


def rmse(states: ArrayLike, reference: ArrayLike) -> float:
    """Root-mean-square position error over all samples [m]."""
    errors = tracking_errors(states, reference)
    return float(np.sqrt(np.mean(errors * errors))) if errors.size else math.nan


def clearances(states: ArrayLike, obstacles: ArrayLike, robot_radius: float) -> FloatArray:
    """Smallest gap between robot disc and any obstacle disc at each sample [m] (< 0: overlap)."""
    positions = _positions(states)
    rows = _obstacle_rows(obstacles)
    if rows.shape[0] == 0:
        return np.full(positions.shape[0], np.inf)
    offsets = positions[:, None, :] - rows[None, :, :2]
    gaps = np.hypot(offsets[..., 0], offsets[..., 1]) - rows[None, :, 2] - robot_radius
    result: FloatArray = row_min(gaps)
    return result


def violation_flags(states: ArrayLike, obstacles: ArrayLike, robot_radius: float) -> BoolArray:
    """True at samples where the robot's disc overlaps an obstacle's disc (strictly)."""
    result: BoolArray = clearances(states, obstacles, robot_radius) < 0.0
    return result


def collision_flags(states: ArrayLike, obstacles: ArrayLike) -> BoolArray:
    """True at samples where the robot's centre is strictly inside an obstacle's disc."""
    return violation_flags(states, obstacles, 0.0)


def percentile(values: ArrayLike, q: float) -> float:
    """``q``-th percentile (linear interpolation) of the finite values, NaN if none."""
    array = np.asarray(values, dtype=float)
    array = array[np.isfinite(array)]
    return float(np.percentile(array, q)) if array.size else math.nan


@dataclass(frozen=True)
class SolverTimeSummary:
    """Median, P99 and max of the solve times [s], and the sample count."""

    median: float
    p99: float
    max: float
    count: int


def solver_time_summary(solve_times: ArrayLike) -> SolverTimeSummary:
    """Summarise per-step solve times [s]."""
    array = np.asarray(solve_times, dtype=float)
    finite = array[np.isfinite(array)]
    return SolverTimeSummary(
        median=percentile(finite, 50.0),
        p99=percentile(finite, 99.0),
        max=float(np.max(finite)) if finite.size else math.nan,
        count=int(finite.size),
    )


@dataclass(frozen=True)
class LatencySummary:
    """Delivered-packet delay figures [s] and the loss rate [-]."""

    mean: float
    p50: float
    p99: float
    max: float
    delta_p99: float
    loss_rate: float
    count: int


def latency_summary(delays: ArrayLike, delivered: ArrayLike | None = None) -> LatencySummary:
    """Summarise command delays [s]; lost packets are NaN or ``delivered == False``."""
    array = np.asarray(delays, dtype=float)
    mask = np.isfinite(array)
    if delivered is not None:
        mask &= np.asarray(delivered, dtype=bool)
    kept = array[mask]
    mean = float(np.mean(kept)) if kept.size else math.nan
    return LatencySummary(
        mean=mean,
        p50=percentile(kept, 50.0),
        p99=percentile(kept, 99.0),
        max=float(np.max(kept)) if kept.size else math.nan,
        delta_p99=percentile(np.abs(kept - mean), 99.0) if kept.size else math.nan,
        loss_rate=float(1.0 - mask.mean()) if array.size else math.nan,
        count=int(array.size),
    )


def lap_completed(
    states: ArrayLike,
    reference: ArrayLike,
    checkpoints: ArrayLike,
    tolerance: float,
) -> bool:
    """True if the robot ends near the reference's end and passed every checkpoint.

    Args:
        states: (n, >=2) robot positions over the run [m].
        reference: (n, >=2) reference positions at the same samples [m].
        checkpoints: (k, 2) points the lap must pass near, e.g. the lobe tips [m].
        tolerance: largest allowed final error and checkpoint miss distance [m].
    """
    positions = _positions(states)
    errors = tracking_errors(states, reference)
    if errors.size == 0 or errors[-1] > tolerance:
        return False
    for point in np.asarray(checkpoints, dtype=float).reshape(-1, 2):
        if np.min(np.hypot(*(positions - point).T)) > tolerance:
            return False
    return True


@dataclass(frozen=True)
class RolloutMetrics:
    """Metrics of one closed-loop run (see the module docstring for definitions)."""

    violation_rate: float
    collision_rate: float
    rmse: float
    max_error: float
    min_clearance: float
    solver_median: float
    solver_p99: float
    solver_max: float
    lap_completed: bool
    samples: int

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping (JSON-ready)."""
        return asdict(self)


def rollout_metrics(
    states: ArrayLike,
    reference: ArrayLike,
    obstacles: ArrayLike,
    robot_radius: float,
    solve_times: ArrayLike,
    checkpoints: ArrayLike | None = None,
    lap_tolerance: float = 0.5,
    times: ArrayLike | None = None,
    moving: Sequence[MovingObstacle] = (),
) -> RolloutMetrics:
    """All metrics of one run from plain arrays.

    Args:
        states: (n, >=2) robot states at the evaluated samples.
        reference: (n, >=2) reference states at the same samples.
        obstacles: (m, 3) rows ``(x, y, radius)`` [m] of the static discs.
        robot_radius: [m].
        solve_times: per-solve wall times [s].
        checkpoints: (k, 2) lap checkpoints; none = only the final error counts.
        lap_tolerance: [m], see :func:`lap_completed`.
        times: (n,) instants of the samples [s]; needed with ``moving``.
        moving: moving discs, taken where they are at each sample's instant (the
            violation and collision rates count them as the static ones).
    """
    errors = tracking_errors(states, reference)
    if moving:
        if times is None:
            raise ConfigError("times", "moving obstacles need the samples' times [s]")
        samples = np.asarray(states, dtype=float)
        rows = _obstacle_rows(obstacles)
        at = np.asarray(times, dtype=float)
        gaps = disc_clearance(samples, at, rows, moving, robot_radius)
        centre_gaps = disc_clearance(samples, at, rows, moving, 0.0)
    else:
        gaps = clearances(states, obstacles, robot_radius)
        centre_gaps = clearances(states, obstacles, 0.0)
    solver = solver_time_summary(solve_times)
    points = np.zeros((0, 2)) if checkpoints is None else checkpoints
    return RolloutMetrics(
        violation_rate=float(np.mean(gaps < 0.0)) if gaps.size else math.nan,
        collision_rate=float(np.mean(centre_gaps < 0.0)) if gaps.size else math.nan,
        rmse=float(np.sqrt(np.mean(errors * errors))) if errors.size else math.nan,
        max_error=float(np.max(errors)) if errors.size else math.nan,
        min_clearance=float(np.min(gaps)) if gaps.size else math.inf,
        solver_median=solver.median,
        solver_p99=solver.p99,
        solver_max=solver.max,
        lap_completed=lap_completed(states, reference, points, lap_tolerance),
        samples=int(errors.size),
    )


@dataclass(frozen=True)
class MeanStd:
    """Mean and (population) standard deviation over rollouts."""

    mean: float
    std: float

    def format(self, scale: float = 1.0, digits: int = 3, unit: str = "") -> str:
        """``mean ± std`` with the values multiplied by ``scale``."""
        return f"{self.mean * scale:.{digits}f} ± {self.std * scale:.{digits}f}{unit}"


def mean_std(values: ArrayLike) -> MeanStd:
    """Mean and population standard deviation of the finite ``values``."""
    array = np.asarray(values, dtype=float)
    array = array[np.isfinite(array)]
    if array.size == 0:
        return MeanStd(math.nan, math.nan)
    return MeanStd(float(np.mean(array)), float(np.std(array)))


@dataclass(frozen=True)
class ConditionSummary:
    """Table II row: mean ± std over rollouts of one condition."""

    name: str
    rollouts: int
    violation_rate: MeanStd
    collision_rate: MeanStd
    rmse: MeanStd
    solver_p99: MeanStd
    solver_median: MeanStd
    laps_completed: int

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping (JSON-ready)."""
        return asdict(self)


def summarise_condition(name: str, rollouts: Sequence[RolloutMetrics]) -> ConditionSummary:
    """Aggregate the metrics of a condition's rollouts (mean ± std)."""
    return ConditionSummary(
        name=name,
        rollouts=len(rollouts),
        violation_rate=mean_std([m.violation_rate for m in rollouts]),
        collision_rate=mean_std([m.collision_rate for m in rollouts]),
        rmse=mean_std([m.rmse for m in rollouts]),
        solver_p99=mean_std([m.solver_p99 for m in rollouts]),
        solver_median=mean_std([m.solver_median for m in rollouts]),
        laps_completed=sum(1 for m in rollouts if m.lap_completed),
    )
