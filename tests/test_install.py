"""A plain (non-editable) colcon install works with the sources out of reach.

What a ROS user does: ``colcon build`` (no ``--symlink-install``), ``source
install/setup.bash``, ``ros2 run wifi_nmpc_bringup orchestrate S2``. The
sources are copied to a scratch workspace, built, and the copy is deleted;
the run then has only the install (its ``setup.bash`` puts it first on
PYTHONPATH and alone in AMENT_PREFIX_PATH).
"""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
PACKAGES = sorted(p.parent.name for p in REPO_ROOT.glob("src/*/package.xml"))

pytestmark = [pytest.mark.slow, pytest.mark.ros]


@pytest.fixture(scope="module")
def plain_install(
    tmp_path_factory: pytest.TempPathFactory, colcon_build: Callable[..., Path]
) -> Path:
    """`colcon build --merge-install` of a copy of src/, the copy deleted; the install base."""
    base = tmp_path_factory.mktemp("plain_colcon")
    workspace = base / "ws"
    shutil.copytree(
        REPO_ROOT / "src",
        workspace / "src",
        ignore=shutil.ignore_patterns("__pycache__", "*.egg-info", "build"),
    )
    install = colcon_build(workspace, base, "--merge-install", timeout=900.0)
    shutil.rmtree(workspace)
    shutil.rmtree(base / "build")
    return install


def _in_install(install: Path, command: str, env: dict[str, str], cwd: Path) -> str:
    """Run ``command`` in bash after ``source <install>/setup.bash``; return its output."""
    clean = {k: v for k, v in env.items() if k not in ("AMENT_PREFIX_PATH", "PYTHONPATH")}
    script = f"source {install}/setup.bash && {command}"
    result = subprocess.run(
        ["bash", "-c", script],
        env=clean,
        cwd=cwd,
        capture_output=True,
        text=True,
        check=False,
        timeout=600,
    )
    assert result.returncode == 0, (
        f"{command}: exit {result.returncode}\n{result.stdout}\n{result.stderr}"
    )
    return result.stdout


def test_install_has_shell_setups_data_and_launch_files(plain_install: Path) -> None:
    for shell in ("sh", "bash", "zsh"):
        assert (plain_install / f"setup.{shell}").is_file(), f"no setup.{shell}"
    share = plain_install / "share" / "wifi_nmpc_bringup"
    assert {"S1.yaml", "S2.yaml", "S3.yaml", "S4.yaml", "S4d.yaml"} <= {
        p.name for p in (share / "scenarios").iterdir()
    }
    assert (share / "launch" / "scenario.launch.py").is_file()
    for package in PACKAGES:
        assert (plain_install / "share" / package / "package.xml").is_file()


def test_orchestrate_runs_from_the_install_alone(
    plain_install: Path, ros_env: dict[str, str], tmp_path: Path
) -> None:
    where = _in_install(
        plain_install,
        'python -c "import wifi_nmpc_bringup.config.scenario as m; print(m.__file__); '
        'print(m.scenario_path(\\"S2\\"))"',
        ros_env,
        tmp_path,
    )
    module_file, scenario_file = where.split()
    assert Path(module_file).is_relative_to(plain_install), module_file
    assert Path(scenario_file).is_relative_to(plain_install / "share"), scenario_file
    orchestrate = plain_install / "lib" / "wifi_nmpc_bringup" / "orchestrate"
    output = _in_install(
        plain_install,
        f"{orchestrate} S2 --time-mode sim --duration 1.0 --output {tmp_path / 'runs'}",
        {**ros_env, "PATH": os.environ["PATH"]},
        tmp_path,
    )
    assert "bag: " in output, output
    assert "S2 [sim]" in output and "RMSE" in output, output
