"""scripts/bench_controller.py: the figures it computes and its bad-input handling."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import pytest

SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"


def test_short_benchmark_reports_every_backend(load_script: Callable[[str], ModuleType]) -> None:
    bench = load_script("bench_controller")
    figures = bench.benchmark(["rti", "ipopt"], steps=5, repeats=2)
    assert [f.backend for f in figures] == ["rti", "ipopt"]
    for f in figures:
        assert 0.0 < f.median <= f.p99 <= f.max
        assert 0.0 < f.min_p99 <= f.p99  # the per-step minimum is at most the raw figure
        assert math.isfinite(f.rmse) and f.rmse >= 0.0
    table = bench.format_table(figures)
    assert "x faster" in table and "rti" in table
    verdict = bench.target_verdict(figures)
    assert verdict.startswith("target, backend rti: raw P99") and "below IPOPT's raw P99" in verdict


def test_horizon_scaling_runs_each_horizon_in_a_fresh_process(
    load_script: Callable[[str], ModuleType],
) -> None:
    bench = load_script("bench_horizon")
    points = bench.horizon_scaling([4, 16], steps=3, overrides={})
    assert [p.horizon for p in points] == [4, 16]
    for p in points:
        assert 0.0 < p.median <= p.p99 and math.isfinite(p.p99)
        assert p.peak_rss_mb > 10.0 and math.isfinite(p.rmse)
    table = bench.format_horizons(points)
    assert "target, N = 16 against N = 4: raw P99 ratio" in table


@pytest.mark.parametrize(
    "argv",
    [
        ["--steps", "0"],
        ["--backends", "snopt"],
        ["--repeats", "0"],
        ["--delay", "0.2"],
        ["--idle", "-1"],
        ["--cpu-latency", "-2"],
    ],
)
def test_bad_arguments_exit_2(
    argv: list[str], capsys: pytest.CaptureFixture[str], load_script: Callable[[str], ModuleType]
) -> None:
    assert load_script("bench_controller").main(argv) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


@pytest.mark.parametrize("argv", [["--horizons", "10,x"], ["--horizons", "0,10"], ["--steps", "0"]])
def test_bad_horizon_arguments_exit_2(
    argv: list[str], capsys: pytest.CaptureFixture[str], load_script: Callable[[str], ModuleType]
) -> None:
    assert load_script("bench_horizon").main(argv) == 2
    error = capsys.readouterr().err.strip()
    assert error.startswith("bench_horizon: ") and len(error.splitlines()) == 1


def test_wireless_table_prints_both_ratios_against_the_target(
    load_script: Callable[[str], ModuleType],
) -> None:
    bench = load_script("bench_controller")

    def figures(median: float, p99: float) -> object:
        return bench.BackendFigures("rti", median, p99, 2 * p99, p99, 0.2, 0.0, 0)

    table = bench.format_wireless_table([figures(1e-4, 2e-4)], [figures(1.6e-4, 2.8e-4)])
    header, row = table.splitlines()
    assert "P99 ratio" in header and "med ratio" in header and "<= 1.5x" in header
    assert "1.40x" in row and "1.60x" in row  # P99 1.4x (met), median 1.6x (not met)
    assert row.split()[-2:] == ["yes", "NO"]


def test_standard_must_be_a_standard_nmpc(
    capsys: pytest.CaptureFixture[str], load_script: Callable[[str], ModuleType]
) -> None:
    argv = ["--standard", "stress/wireless_aware", "--backends", "rti"]
    assert load_script("bench_controller").main(argv) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "not variant nmpc" in error[0]
