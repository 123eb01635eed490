"""SleepMargin: the release thread's spin margin follows its own sleeps' overshoots; the
CPU latency request is written to its device and held."""

from __future__ import annotations

import os
import struct
from pathlib import Path

from wifi6_link_emulator.wall_clock import SleepMargin, set_timer_slack
from wifi_nmpc_common.cpu_latency import held_cpu_latency, request_cpu_latency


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


def test_cpu_latency_request_is_written_and_held(tmp_path: Path) -> None:
    device = tmp_path / "cpu_dma_latency"
    device.write_bytes(b"")
    handle = request_cpu_latency(0, str(device))
    assert handle is not None
    os.close(handle)
    assert struct.unpack("i", device.read_bytes()) == (0,)
    assert request_cpu_latency(0, str(tmp_path / "missing" / "device")) is None


def test_held_cpu_latency_holds_the_request_for_the_block_only(tmp_path: Path) -> None:
    device = tmp_path / "cpu_dma_latency"
    device.write_bytes(b"")
    with held_cpu_latency(5, str(device)) as held:
        assert held and struct.unpack("i", device.read_bytes()) == (5,)
    with held_cpu_latency(-1, str(device)) as held:
        assert not held  # -1: nothing requested
    with held_cpu_latency(0, str(tmp_path / "missing")) as held:
        assert not held  # no device: the block runs without a request
