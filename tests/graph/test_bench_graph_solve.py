"""scripts/bench_graph_solve.py in its quick mode: it runs, prints, its figures are finite.

No timing is asserted (the machine is shared): only that each figure is printed, is a
finite number, and that the probe saw the solves the status topic carried.
"""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "bench_graph_solve.py"
_NUMBER = r"([-+0-9.eE]+|nan|inf)"


def test_bench_graph_solve_quick_prints_finite_figures(ros_env: dict[str, str]) -> None:
    cpus = sorted(os.sched_getaffinity(0))
    placed = len(cpus) >= 2  # the placed runs too: the controller on the last CPU
    spec = f"{cpus[-1]}:{','.join(map(str, cpus[:-1]))}" if placed else "off"
    done = subprocess.run(
        [sys.executable, str(SCRIPT), "--quick", "--cpu-placement", "auto" if placed else "off"],
        check=False,
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    out = done.stdout
    labels = (
        "graph, four processes",
        "graph, one process",
        "standalone, back to back",
        "standalone, paced",
        *((f"four processes, {spec}", f"one process, {spec}") if placed else ()),
    )
    for label in labels:
        line = next((row for row in out.splitlines() if row.startswith(label + " ")), None)
        assert line is not None, out
        calls, *figures = line[len(label) :].split()
        assert int(calls) == 20 and len(figures) == 10, line  # 2 s of robot time at h = 0.1 s
        assert all(math.isfinite(float(v)) for v in figures), line
    graphs = 4 if placed else 2
    assert out.count("the probe's values: equal") == graphs, out
    ratios = re.findall(rf"median {_NUMBER}, P99 {_NUMBER} \(<= 1.2", out)
    assert len(ratios) == 2 * graphs and all(
        math.isfinite(float(v)) for pair in ratios for v in pair
    ), out
    ticks = next(row for row in out.splitlines() if row.startswith("the compiled RTI tick alone"))
    times = re.findall(rf"(?:slept|spun) {_NUMBER} us \({_NUMBER}x\)", ticks)
    assert len(times) == 5 and all(math.isfinite(float(v)) for pair in times for v in pair), ticks
