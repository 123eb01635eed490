"""scripts/bench_monitor.py: before/after in one run, and its bad-input handling."""

from __future__ import annotations

import re
import subprocess
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "bench_monitor.py"


def test_before_and_now_find_the_same_switch(
    capsys: pytest.CaptureFixture, load_script: Callable[[str], ModuleType]
) -> None:
    found = subprocess.run(
        ["git", "-C", str(SCRIPT.parent), "cat-file", "-t", "05f2450"],
        capture_output=True,
        check=False,
    )
    if found.returncode != 0:
        pytest.skip("no git history with revision 05f2450 (an exported tree)")
    bench = load_script("bench_monitor")
    # the revision before issue 12's session 2 still has the old monitor
    assert bench.main(["--ticks", "120", "--repeats", "1", "--before", "05f2450"]) == 0
    out = capsys.readouterr().out
    lines = {line.split(":")[0].strip(): line for line in out.splitlines() if ":" in line}
    for name in ("before", "now"):
        assert "changes found 1" in lines[name]  # the 100 -> 190 ms switch, by both
        figures = [float(x) for x in re.findall(r"([0-9.]+) ms", lines[name])]
        assert len(figures) == 4 and all(f > 0.0 for f in figures)
    assert "before/now (same run)" in out


def test_bad_arguments_exit_two(
    capsys: pytest.CaptureFixture, load_script: Callable[[str], ModuleType]
) -> None:
    bench = load_script("bench_monitor")
    assert bench.main(["--ticks", "5"]) == 2
    assert "--ticks" in capsys.readouterr().err
