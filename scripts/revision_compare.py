"""This tree against another git revision: the "before" side, and exact equality.

``compare_controller.py``, ``compare_rollouts.py`` and ``bench_sweep.py`` run the same
code on ``--before REV``'s packages and on this tree's, each in a fresh process; this
module is the one home of how the before side is made (``git archive REV src``,
unpacked into a scratch directory, each package's directory put first), of how a side
runs (:func:`run_worker`) and of what "identical" means for their results
(:func:`exactly_equal`).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import tarfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = (
    "wifi_nmpc_common",
    "wifi6_link_emulator",
    "unicycle_sim",
    "wifi_mpc_controller",
    "wifi_nmpc_bringup",
)


def revision_environment(revision: str, directory: Path) -> dict[str, str]:
    """This process's environment with ``revision``'s packages (unpacked into
    ``directory``) first on PYTHONPATH."""
    archive = directory / "src.tar"
    with archive.open("wb") as handle:
        subprocess.run(
            ["git", "-C", str(ROOT), "archive", revision, "src"], stdout=handle, check=True
        )
    with tarfile.open(archive) as tar:
        tar.extractall(directory, filter="data")
    paths = [str(directory / "src" / package) for package in PACKAGES]
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([*paths, env.get("PYTHONPATH", "")])
    return env


def run_worker(script: str, arguments: Sequence[str], env: dict[str, str]) -> None:
    """Run ``script`` (a path) with ``arguments`` in a fresh Python process with ``env``;
    SystemExit naming the script, with the end of its stderr, when it fails."""
    command = [sys.executable, script, *arguments]
    completed = subprocess.run(command, env=env, capture_output=True, text=True, check=False)
    if completed.returncode != 0:
        name = Path(script).stem
        raise SystemExit(f"{name}: worker failed:\n{completed.stderr[-3000:]}")


def exactly_equal(a: Any, b: Any) -> bool:
    """Bit for bit: arrays of one shape and dtype with equal elements (NaN equal to NaN),
    floats alike, dicts, lists and tuples element by element, anything else of one type
    and equal."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True)
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(exactly_equal(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(exactly_equal(x, y) for x, y in zip(a, b, strict=True))
    return type(a) is type(b) and bool(a == b)
