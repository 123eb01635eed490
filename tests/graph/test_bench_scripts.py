"""The graph benchmark scripts in their quick mode: they run, print, their figures are finite.

No timing is asserted (the machine is shared): only that each figure is printed
and is a finite number.
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"
_NUMBER = r"([-+0-9.eE]+|nan|inf)"


def _run(script: str, env: dict[str, str], *args: str) -> str:
    command = [sys.executable, str(SCRIPTS / script), *args]
    done = subprocess.run(
        command, check=False, env=env, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return done.stdout


def _finite(pattern: str, text: str) -> list[float]:
    found = re.findall(pattern, text)
    values = [float(v) for hit in found for v in (hit if isinstance(hit, tuple) else (hit,))]
    assert values, f"{pattern!r} not in:\n{text}"
    assert all(math.isfinite(v) for v in values), text
    return values


def test_bench_graph_quick_prints_finite_figures(ros_env: dict[str, str]) -> None:
    out = _run("bench_graph.py", ros_env, "--quick")  # both: separate processes, one process
    assert len(_finite(rf"solve median: graph +{_NUMBER} ms, standalone +{_NUMBER} ms", out)) == 4
    _finite(rf"solve P99 +: graph +{_NUMBER} ms, standalone +{_NUMBER} ms", out)
    _finite(rf"ratio +{_NUMBER}", out)
    assert len(_finite(rf"{_NUMBER}x real time", out)) == 2
    diffs = _finite(rf"max \|state diff\| {_NUMBER} m", out)
    assert len(diffs) == 2 and max(diffs) < 1e-6  # graph == batch (exactness, not timing)
    assert len(_finite(rf"waits per tick \[ms\]: \w+ {_NUMBER}", out)) == 2
    shares = _finite(rf"_node {_NUMBER} %", out)
    assert len(shares) == 4  # separate processes
    _finite(rf"graph_nodes {_NUMBER} %", out)  # one process
    _finite(rf"one process / separate processes \(same run\): speed {_NUMBER}x", out)
    _finite(rf"real-time factor \(target >= 10x, .*\): four processes {_NUMBER}x", out)
    _finite(rf"; one process {_NUMBER}x", out)
    assert len(_finite(rf"bag {_NUMBER} of {_NUMBER} tick states", out)) == 4


def test_bench_link_emulator_quick_prints_finite_figures(ros_env: dict[str, str]) -> None:
    out = _run("bench_link_emulator.py", ros_env, "--quick")
    _finite(rf"receiver side: P99 at 10 Hz {_NUMBER} ms at the DDS reception", out)
    _finite(rf"{_NUMBER} ms at the take", out)
    _finite(rf"transport floor P50 {_NUMBER} ms", out)
    _finite(rf"idle CPUs polling \(cpu_latency 0, .*\): receiver P99 at 10 Hz {_NUMBER}", out)
    _finite(rf"transport floor P50 {_NUMBER} against {_NUMBER} ms", out)
    _finite(rf"1 kHz: node CPU {_NUMBER} % of a core", out)
    _finite(rf"{_NUMBER} us per packet", out)
    _finite(rf"load average {_NUMBER}", out)


def test_bench_dds_hop_quick_prints_finite_figures(ros_env: dict[str, str]) -> None:
    out = _run("bench_dds_hop.py", ros_env, "--quick")
    rows = re.findall(r"^loopback \+ shm \(shipped\) .*$", out, flags=re.MULTILINE)
    assert len(rows) == 6, out  # 2 rates x 3 modes
    for row in rows:
        received, sent = _finite(rf"{_NUMBER}/{_NUMBER} \|", row)
        assert received == sent  # every message through
        assert len(_finite(rf"\| +{_NUMBER} +{_NUMBER}", row)) == 10  # 5 parts x P50, P99
    _finite(rf"hop P50 at 10 Hz / at 1 kHz \(same run, serialized\): {_NUMBER} / {_NUMBER} us", out)
    _finite(rf"with the warm-up at 10 Hz: {_NUMBER} us", out)
    _finite(rf"load average {_NUMBER}", out)
