"""scripts/bench_monitor.py: before/after in one run, and its bad-input handling."""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "bench_monitor.py"


def load_script() -> ModuleType:
    spec = importlib.util.spec_from_file_location("bench_monitor", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_before_and_now_find_the_same_switch(capsys: pytest.CaptureFixture) -> None:
    found = subprocess.run(
        ["git", "-C", str(SCRIPT.parent), "cat-file", "-t", "05f2450"],
        capture_output=True,
        check=False,
    )
    if found.returncode != 0:
        pytest.skip("no git history with revision 05f2450 (an exported tree)")
    bench = load_script()
    # the revision before issue 12's session 2 still has the old monitor
    assert bench.main(["--ticks", "120", "--repeats", "1", "--before", "05f2450"]) == 0
    out = capsys.readouterr().out
    lines = {line.split(":")[0].strip(): line for line in out.splitlines() if ":" in line}
    for name in ("before", "now"):
        assert "changes found 1" in lines[name]  # the 100 -> 190 ms switch, by both
        figures = [float(x) for x in re.findall(r"([0-9.]+) ms", lines[name])]
        assert len(figures) == 4 and all(f > 0.0 for f in figures)
    assert "before/now (same run)" in out


def test_bad_arguments_exit_two(capsys: pytest.CaptureFixture) -> None:
    bench = load_script()
    assert bench.main(["--ticks", "5"]) == 2
    assert "--ticks" in capsys.readouterr().err
