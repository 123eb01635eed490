"""Ctrl-C (SIGINT) and SIGTERM end a busy node cleanly: exit 0, no traceback, every time."""

from __future__ import annotations

import random
import signal
import time
from typing import TYPE_CHECKING

import pytest

from wifi_nmpc_common.ament import find_executable

if TYPE_CHECKING:
    from conftest import ProcessPool

pytestmark = pytest.mark.ros

RUNS = 10


def _interrupt_while_busy(
    processes: ProcessPool, name: str, command: list[str], busy: str, delay: float, sig: int
) -> tuple[int | None, str]:
    process = processes.start(name, command)
    deadline = time.monotonic() + 60.0
    while busy not in process.log_text() and time.monotonic() < deadline:
        time.sleep(0.01)
    assert busy in process.log_text(), process.log_text()
    time.sleep(delay)
    process.popen.send_signal(sig)
    try:
        process.popen.wait(timeout=20.0)
    except Exception:
        return None, process.log_text()
    return process.popen.returncode, process.log_text()


def test_sigint_and_sigterm_during_publishing_exit_cleanly(processes: ProcessPool) -> None:
    """The plant publishing odometry at 1 kHz, interrupted at random instants."""
    draw = random.Random(14)
    command = [
        str(find_executable("unicycle_sim", "plant_node")),
        "--ros-args",
        "-p",
        "wait_for_subscribers:=0",
        "-p",
        "odom_rate:=1000.0",
    ]
    for run in range(RUNS):
        sig = signal.SIGINT if run % 2 == 0 else signal.SIGTERM
        code, log = _interrupt_while_busy(
            processes, f"plant_{run}", command, "started:", draw.uniform(0.0, 0.3), sig
        )
        assert code == 0, f"run {run} ({sig.name}): exit {code}\n{log}"
        assert "Traceback" not in log and "RCLError" not in log, f"run {run}:\n{log}"


def test_sigint_during_the_controllers_ticks_exits_cleanly(processes: ProcessPool) -> None:
    """The controller ticking (status and command published every 0.1 s), interrupted."""
    command = [str(find_executable("wifi_mpc_controller", "controller_node"))]
    for run in range(3):
        code, log = _interrupt_while_busy(
            processes, f"controller_{run}", command, "ready;", 0.2 * run, signal.SIGINT
        )
        assert code == 0, f"run {run}: exit {code}\n{log}"
        assert "Traceback" not in log and "RCLError" not in log, f"run {run}:\n{log}"
