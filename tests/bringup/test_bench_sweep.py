"""scripts/bench_sweep.py (quick mode: it runs, prints its figures, they are finite) and
scripts/compare_rollouts.py (it finds a changed field). No timing is asserted."""

from __future__ import annotations

import math
import re
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"
QUICK = ("--repeats", "1", "--rollouts", "1", "--cells-rollouts", "1")


def test_bench_sweep_quick_prints_finite_figures() -> None:
    result = subprocess.run(
        [sys.executable, str(SCRIPTS / "bench_sweep.py"), "--before", "none", *QUICK],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    rows = [line for line in result.stdout.splitlines() if re.match(r"\S+\s+now\s", line)]
    assert len(rows) == 4  # stress/baseline, stress/nmpc, stress/wireless_aware, S3
    for row in rows:
        values = [float(v.rstrip("%")) for v in row.split()[2:]]
        assert len(values) == 6 and all(math.isfinite(v) and v >= 0.0 for v in values), row
    sweep = re.search(
        r"now\s+(\d+) steps/s per worker against a solve bound of\s+(\d+)", result.stdout
    )
    assert sweep is not None and 0 < int(sweep.group(1)) <= int(sweep.group(2)), result.stdout
    assert "target (issue 10, per step)" in result.stdout


@pytest.mark.parametrize("argv", [["--repeats", "0"], ["--rollouts", "0"]])
def test_bench_sweep_refuses_bad_counts(
    argv: list[str], capsys: pytest.CaptureFixture[str], load_script: Callable[[str], ModuleType]
) -> None:
    assert load_script("bench_sweep").main(argv) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_compare_rollouts_finds_a_changed_field(load_script: Callable[[str], ModuleType]) -> None:
    compare = load_script("compare_rollouts")
    runs = compare._scenario_runs("S2", 1, 5)
    assert compare.first_difference(runs, runs) == ""
    name = next(iter(runs))
    fields, record = runs[name]
    key = next(k for k, v in fields.items() if isinstance(v, np.ndarray) and v.dtype.kind == "f")
    moved = fields[key].copy()
    moved.flat[-1] = np.nextafter(moved.flat[-1], np.inf)
    changed = {**runs, name: ({**fields, key: moved}, record)}
    assert compare.first_difference(runs, changed) == f"{name}: {key} differs"
