"""Metrics on plain arrays against hand-computed answers; the worker pool's error path."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wifi_nmpc_bringup.batch.workers import WorkerError, WorkerPool
from wifi_nmpc_bringup.experiments.metrics import (
    clearances,
    collision_flags,
    lap_completed,
    latency_summary,
    mean_std,
    rmse,
    rollout_metrics,
    solver_time_summary,
    summarise_condition,
    tracking_errors,
    violation_flags,
)
from wifi_nmpc_common.errors import ConfigError

OBSTACLES = np.array([[0.0, 0.0, 0.15]])


def test_tracking_errors_and_rmse() -> None:
    states = np.array([[3.0, 4.0, 0.0], [0.0, 0.0, 1.0]])
    reference = np.zeros((2, 3))
    np.testing.assert_allclose(tracking_errors(states, reference), [5.0, 0.0])
    assert rmse(states, reference) == pytest.approx(math.sqrt(12.5))
    with pytest.raises(ValueError, match="differ in length"):
        tracking_errors(states, reference[:1])


def test_violation_collision_and_clearance() -> None:
    positions = np.array([[0.1, 0.0], [0.2, 0.0], [0.25, 0.0], [0.0, -0.5]])
    np.testing.assert_array_equal(violation_flags(positions, OBSTACLES, 0.1), [1, 1, 0, 0])
    np.testing.assert_array_equal(collision_flags(positions, OBSTACLES), [1, 0, 0, 0])
    np.testing.assert_allclose(clearances(positions, OBSTACLES, 0.1), [-0.15, -0.05, 0.0, 0.25])
    assert np.all(np.isinf(clearances(positions, np.zeros((0, 3)), 0.1)))


def test_rollout_metrics_rates() -> None:
    states = np.array([[0.1, 0.0], [0.2, 0.0], [1.0, 0.0], [2.0, 0.0]])
    metrics = rollout_metrics(states, states, OBSTACLES, 0.1, [0.001, 0.002, 0.003, 0.1])
    assert metrics.violation_rate == 0.5
    assert metrics.collision_rate == 0.25
    assert metrics.rmse == 0.0
    assert metrics.solver_max == 0.1
    assert metrics.lap_completed  # no checkpoints: final error 0


def test_lap_completed_needs_every_checkpoint() -> None:
    path = np.column_stack((np.linspace(0.0, 1.0, 11), np.zeros(11)))
    assert lap_completed(path, path, [[1.0, 0.0]], 0.1)
    assert not lap_completed(path, path, [[1.0, 1.0]], 0.1)
    stalled = np.zeros_like(path)
    assert not lap_completed(stalled, path, [[0.0, 0.0]], 0.1)


def test_solver_and_latency_summaries() -> None:
    summary = solver_time_summary(np.arange(1, 101) * 1e-3)
    assert summary.median == pytest.approx(0.0505)
    assert summary.p99 == pytest.approx(0.09901)
    assert summary.max == pytest.approx(0.1) and summary.count == 100
    latency = latency_summary([0.001, 0.003, np.nan, 0.002], [True, True, False, True])
    assert latency.mean == pytest.approx(0.002)
    assert latency.loss_rate == 0.25
    assert latency.max == pytest.approx(0.003)


def test_mean_std_and_condition_summary() -> None:
    assert mean_std([1.0, 3.0]).mean == 2.0 and mean_std([1.0, 3.0]).std == 1.0
    assert math.isnan(mean_std([]).mean)
    assert mean_std([0.1, 0.2]).format(100, 1, "%") == "15.0 ± 5.0%"
    m = rollout_metrics(np.zeros((2, 2)) + 1.0, np.zeros((2, 2)), OBSTACLES, 0.1, [0.001])
    row = summarise_condition("X", [m, m])
    assert row.rollouts == 2 and row.rmse.mean == pytest.approx(math.sqrt(2.0))


def test_worker_errors_reach_the_parent() -> None:
    with WorkerPool(1) as pool, pytest.raises(WorkerError, match="unknown job kind"):
        list(pool.run([("tag", ("bogus",))]))


def test_violation_and_collision_rates_count_moving_discs_where_they_are() -> None:
    # the robot waits at the origin; a disc r = 0.25 m passes along y = 0 at 1 m/s from x = -2:
    # its centre is at x = t - 2, so the discs (robot r = 0.1) overlap for |t - 2| < 0.35 s and
    # the centre is inside for |t - 2| < 0.25 s; samples every 0.1 s over [0.1, 4.0]
    from wifi_nmpc_common.world.moving import MovingObstacle

    times = np.arange(1, 41) * 0.1
    states = np.zeros((times.size, 3))
    disc = MovingObstacle(0.25, (-2.0, 0.0), velocity=(1.0, 0.0))
    static = np.zeros((0, 3))
    metrics = rollout_metrics(states, states, static, 0.1, np.zeros(3), times=times, moving=[disc])
    assert metrics.violation_rate == pytest.approx(7 / 40)  # t = 1.7 ... 2.3
    assert metrics.collision_rate == pytest.approx(5 / 40)  # t = 1.8 ... 2.2
    assert metrics.min_clearance == pytest.approx(-0.35)
    # without the moving disc nothing is violated (the old, static-only count)
    assert rollout_metrics(states, states, static, 0.1, np.zeros(3)).violation_rate == 0.0
    with pytest.raises(ConfigError, match="times"):
        rollout_metrics(states, states, static, 0.1, np.zeros(3), moving=[disc])
