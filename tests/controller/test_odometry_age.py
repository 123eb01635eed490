"""The verdict on a tick's odometry: fresh, wait, stale (brake) or ahead."""

from __future__ import annotations

import numpy as np

from wifi_mpc_controller.odometry import OdomVerdict, odometry_verdict, stale_brake, stale_status

S = 1_000_000_000


def test_fresh_within_max_age_at_once() -> None:
    assert odometry_verdict(10 * S, 10 * S, 0, 0.0, 0.0) is OdomVerdict.FRESH
    assert odometry_verdict(10 * S, 10 * S - S // 20, S // 20, 0.0, 0.0) is OdomVerdict.FRESH


def test_old_odometry_is_waited_for_then_stale() -> None:
    hour_old = 10 * S - 3600 * S
    assert odometry_verdict(10 * S, hour_old, S // 20, 0.01, 0.05) is OdomVerdict.WAIT
    assert odometry_verdict(10 * S, hour_old, S // 20, 0.05, 0.05) is OdomVerdict.STALE
    assert odometry_verdict(10 * S, hour_old, S // 20, 0.0, 0.0) is OdomVerdict.STALE


def test_odometry_after_the_tick_is_ahead_not_stale() -> None:
    assert odometry_verdict(10 * S, 11 * S, S, 0.0, 0.5) is OdomVerdict.WAIT
    assert odometry_verdict(10 * S, 11 * S, S, 0.5, 0.5) is OdomVerdict.AHEAD


def test_brake_is_a_zero_command_flagged_brake() -> None:
    result = stale_brake(np.array([1.0, 2.0, 0.3]), 10, stale_status(3600.0, 0.05))
    assert np.all(result.u == 0.0)
    assert result.fallback == "brake" and not result.success
    assert result.status.startswith("stale_odometry: 3600.000 s old > max_odom_age 0.05 s")
    assert result.predicted_states.shape == (11, 3) and result.predicted_inputs.shape == (10, 2)
    assert np.allclose(result.predicted_states, [1.0, 2.0, 0.3])
