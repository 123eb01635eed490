"""The controller's ticks in simulated time, decided from /clock (no ROS)."""

from __future__ import annotations

import pytest

from wifi_mpc_controller.sim_ticks import SimTicks

H = 100_000_000  # [ns]


def test_a_tick_is_due_at_each_multiple_of_h_once_as_the_timer_fires() -> None:
    ticks = SimTicks(H)
    # the lockstep's clocks of S2: tick, send (+2 ms), delivery, next tick ...
    stamps = [0, 0, 2_000_000, 2_500_000, H, H, H + 2_000_000, 2 * H, 2 * H + 1]
    due = [t for t in stamps if ticks.on_clock(t)]
    assert due == [H, 2 * H]  # tick 0 is the control loop's (at t0), not the timer's
    assert ticks.now_ns == 2 * H + 1


def test_a_jump_over_several_periods_ticks_once_and_the_clock_never_goes_back() -> None:
    ticks = SimTicks(H)
    assert ticks.on_clock(3 * H + 5)
    assert not ticks.on_clock(3 * H + 7)
    assert ticks.on_clock(4 * H)
    assert not ticks.on_clock(H)  # an old /clock: no tick, the newest stays
    assert ticks.now(0) == 4 * H and ticks.now(5 * H) == 5 * H


def test_a_period_must_be_positive() -> None:
    with pytest.raises(ValueError, match="dt_ns"):
        SimTicks(0)
