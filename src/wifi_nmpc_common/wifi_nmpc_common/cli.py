"""What every command line of wifi-nmpc shares: one-line errors, output checks, stop signals.

Bad input ends a command with one line on stderr (``<prog>: <what>``) and exit
status 2, never a usage block or a traceback. Output paths are checked before
any work starts, so a command does not fail after minutes of computing.
SIGTERM and SIGHUP stop a command the way Ctrl-C does (``KeyboardInterrupt``),
so the same clean-up runs (children stopped, files closed).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import NoReturn

from wifi_nmpc_common.errors import EXIT_BAD_INPUT, ConfigError

STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


class ArgumentParser(argparse.ArgumentParser):
    """An :class:`argparse.ArgumentParser` whose errors are one line (``prog: error``), exit 2."""

    def error(self, message: str) -> NoReturn:
        """Print ``<prog>: <message>`` (no usage block) and exit with status 2."""
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: {message} (see --help)\n")


def check_output_directory(flag: str, path: Path) -> Path:
    """Create ``path`` (with parents) and check that files can be written in it.

    Raises:
        ConfigError: naming ``flag`` and the reason (not a directory, no permission).
    """
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path, prefix=".write-check-"):
            pass
    except OSError as error:
        reason = error.strerror or type(error).__name__
        raise ConfigError(flag, f"cannot write to {path}: {reason}") from None
    return path


def check_output_file(flag: str, path: Path) -> Path:
    """Check that file ``path`` can be written (its directory is created when missing)."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(flag, f"{path} is a directory, expected a file path")
    if path.exists() and not os.access(path, os.W_OK):
        raise ConfigError(flag, f"cannot write to {path}: permission denied")
    check_output_directory(flag, path.parent if str(path.parent) else Path("."))
    return path


def _raise_interrupt(signum: int, _frame: object) -> None:
    raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")


@contextlib.contextmanager
def stop_signals_interrupt() -> Iterator[None]:
    """Within the block, SIGTERM and SIGHUP raise ``KeyboardInterrupt`` as Ctrl-C does."""
    previous = {sig: signal.signal(sig, _raise_interrupt) for sig in STOP_SIGNALS}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def fail(prog: str, message: str, status: int = EXIT_BAD_INPUT) -> int:
    """Print ``<prog>: <message>`` on stderr as one line; return ``status``."""
    text = " ".join(str(message).split())
    print(f"{prog}: {text}", file=sys.stderr)
    return status
