"""scripts/bench_controller.py: the figures it computes and its bad-input handling."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "bench_controller.py"


def load_script() -> ModuleType:
    spec = importlib.util.spec_from_file_location("bench_controller", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def test_short_benchmark_reports_every_backend() -> None:
    bench = load_script()
    figures = bench.benchmark(["rti", "ipopt"], steps=5, repeats=2)
    assert [f.backend for f in figures] == ["rti", "ipopt"]
    for f in figures:
        assert 0.0 < f.median <= f.p99 <= f.max
        assert f.rmse >= 0.0
    table = bench.format_table(figures)
    assert "x faster" in table and "rti" in table
    assert "target, fastest backend" in bench.target_verdict(figures)


@pytest.mark.parametrize(
    "argv", [["--steps", "0"], ["--backends", "snopt"], ["--repeats", "0"], ["--delay", "0.2"]]
)
def test_bad_arguments_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert load_script().main(argv) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
