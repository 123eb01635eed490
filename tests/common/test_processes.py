"""Process stopping: SIGINT first, escalation when a child ignores it."""

from __future__ import annotations

import signal
import sys
import time
from pathlib import Path

import pytest

from wifi_nmpc_common.ament import find_executable
from wifi_nmpc_common.errors import WifiNmpcError
from wifi_nmpc_common.processes import ManagedProcess, start_process, stop_process


def _wait_for(process: ManagedProcess, text: str) -> None:
    deadline = time.monotonic() + 30
    while text not in process.log_text() and time.monotonic() < deadline:
        time.sleep(0.05)


def test_sigint_stops_a_cooperative_process(tmp_path: Path) -> None:
    code = (
        "import time\n"
        "try:\n"
        "    print('ready', flush=True)\n"
        "    time.sleep(60)\n"
        "except KeyboardInterrupt:\n"
        "    print('bye')\n"
    )
    process = start_process("sleeper", [sys.executable, "-c", code], log_path=tmp_path / "a.log")
    _wait_for(process, "ready")
    assert stop_process(process, sigint_timeout=5.0) == 0
    assert "bye" in process.log_text()


def test_escalates_to_kill_when_sigint_and_sigterm_are_ignored(tmp_path: Path) -> None:
    code = (
        "import signal, time\n"
        "signal.signal(signal.SIGINT, signal.SIG_IGN)\n"
        "signal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
        "print('ready', flush=True)\n"
        "time.sleep(60)\n"
    )
    process = start_process("stubborn", [sys.executable, "-c", code], log_path=tmp_path / "b.log")
    _wait_for(process, "ready")
    assert stop_process(process, sigint_timeout=0.3, sigterm_timeout=0.3) == -signal.SIGKILL


def test_find_executable_names_missing_package() -> None:
    with pytest.raises(WifiNmpcError, match="no_such_package"):
        find_executable("no_such_package", "node")
