"""Child processes started and stopped the way ROS 2 tooling does it.

A process runs in its own session (process group), so stopping it reaches
everything it spawned. :func:`stop_process` sends SIGINT (what Ctrl-C sends,
letting rclpy nodes and recorders close cleanly), then escalates to SIGTERM and
finally SIGKILL if the process has not exited in time.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO


@dataclass
class ManagedProcess:
    """A started child process with a name for messages and its log file."""

    name: str
    popen: subprocess.Popen[bytes]
    log_path: Path | None = None
    log_file: IO[bytes] | None = field(default=None, repr=False)

    @property
    def returncode(self) -> int | None:
        """Exit status, or None while running."""
        return self.popen.poll()

    def log_text(self) -> str:
        """What the process printed so far (empty when it had no log file)."""
        if self.log_path is None or not self.log_path.exists():
            return ""
        return self.log_path.read_text(errors="replace")


def _child_setup(niceness: int, cpus: Collection[int] | None = None) -> Callable[[], None]:
    """What the child runs before exec: SIGINT back to its default action, ``nice``, and
    the CPUs it may run on (``cpus``; None: unchanged).

    A shell without job control starts background commands with SIGINT ignored,
    and an ignored signal stays ignored across exec: the child (a node, Python)
    would never see the SIGINT that :func:`stop_process` sends first.
    """

    def setup() -> None:
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        if niceness:
            os.nice(niceness)
        if cpus is not None:
            os.sched_setaffinity(0, set(cpus))

    return setup


def start_process(
    name: str,
    command: Sequence[str],
    env: Mapping[str, str] | None = None,
    log_path: Path | None = None,
    cwd: Path | None = None,
    niceness: int = 0,
    cpus: Collection[int] | None = None,
) -> ManagedProcess:
    """Start ``command`` in a new session; stdout and stderr go to ``log_path``.

    ``niceness`` [0, 19] is added to the child's nice value (lower CPU priority);
    ``cpus``: the CPUs it and its threads may run on (None: as this process's).
    """
    log_file: IO[bytes] | None = None
    if log_path is not None:
        log_path.parent.mkdir(parents=True, exist_ok=True)
        log_file = open(log_path, "wb")  # noqa: SIM115 - closed in stop_process
    popen = subprocess.Popen(
        list(command),
        env=dict(env) if env is not None else None,
        cwd=cwd,
        stdin=subprocess.DEVNULL,
        stdout=log_file if log_file is not None else subprocess.DEVNULL,
        stderr=subprocess.STDOUT if log_file is not None else subprocess.DEVNULL,
        start_new_session=True,
        preexec_fn=_child_setup(niceness, cpus),  # noqa: PLW1509 - signal, nice, affinity
    )
    return ManagedProcess(name=name, popen=popen, log_path=log_path, log_file=log_file)


def _signal_group(process: ManagedProcess, sig: signal.Signals) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(process.popen.pid, sig)


def stop_process(
    process: ManagedProcess, sigint_timeout: float = 5.0, sigterm_timeout: float = 3.0
) -> int:
    """Stop ``process`` (SIGINT, then SIGTERM, then SIGKILL) and return its exit code.

    Args:
        process: the process to stop.
        sigint_timeout: time to wait after SIGINT [s].
        sigterm_timeout: time to wait after SIGTERM [s].
    """
    try:
        for sig, timeout in ((signal.SIGINT, sigint_timeout), (signal.SIGTERM, sigterm_timeout)):
            if process.popen.poll() is not None:
                break
            _signal_group(process, sig)
            try:
                process.popen.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                continue
        if process.popen.poll() is None:
            _signal_group(process, signal.SIGKILL)
            process.popen.wait()
        # Children left in the group (the process exited but they did not).
        _signal_group(process, signal.SIGKILL)
    finally:
        if process.log_file is not None:
            process.log_file.close()
    return process.popen.returncode
