"""SleepMargin: the release thread's spin margin follows its own sleeps' overshoots."""

from __future__ import annotations

from wifi6_link_emulator.wall_clock import SleepMargin, set_timer_slack


def test_margin_starts_short_rises_at_once_and_comes_back_down() -> None:
    margin = SleepMargin(low_ns=50_000, high_ns=300_000, guard_ns=30_000, window=4)
    assert margin.ns == 200_000  # a thread that never sleeps would never learn from a long one
    for _ in range(4):
        margin.observe(10_000)
    assert margin.ns == 50_000  # 10 us + 30 us guard, below the floor
    margin.observe(120_000)
    assert margin.ns == 150_000  # one late wake-up: up at once
    margin.observe(5_000_000)
    assert margin.ns == 300_000  # a preemption: capped (the spin stays bounded)
    for _ in range(4):
        margin.observe(20_000)
    assert margin.ns == 50_000  # the late ones left the window
    assert margin.sleeps == 10 and "50 us" in margin.report()


def test_timer_slack_can_be_set_on_linux() -> None:
    assert set_timer_slack(1) is True
    assert set_timer_slack(50_000) is True  # back to the kernel's default
