"""Where the project's on-disk caches live: the one home of the default and its overrides.

Everything kept there is a pure function of its key, so deleting the
directory only costs time. Subdirectories: ``access_tables`` (the link
model's BSS access tables, :mod:`wifi6_link_emulator.table_store`),
``calibrations`` (the batch loop's controller calibrations), ``codegen``
(compiled controller ticks, :mod:`wifi_mpc_controller.codegen`, which keeps
its own override ``WIFI_NMPC_CACHE_DIR``).

Resolution of the root: ``$WIFI_NMPC_CACHE_ROOT``, else
``$XDG_CACHE_HOME/wifi-nmpc``, else ``~/.cache/wifi-nmpc``.
``WIFI_NMPC_CACHE=0`` turns the stores of tables and calibrations off (nothing
read, nothing written; codegen's cache is not affected). ``sweep --cache-dir``
and ``--no-cache`` set these for their workers.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

ROOT_ENV = "WIFI_NMPC_CACHE_ROOT"
"""Directory of every cache (default ``$XDG_CACHE_HOME/wifi-nmpc``)."""
ENABLED_ENV = "WIFI_NMPC_CACHE"
"""``0`` / ``off`` / ``false``: no table or calibration store."""
APP_DIRECTORY = "wifi-nmpc"
"""The subdirectory of ``$XDG_CACHE_HOME`` (default ``~/.cache``)."""


def cache_root() -> Path:
    """The cache directory (see the module doc for the order of overrides)."""
    configured = os.environ.get(ROOT_ENV, "").strip()
    if configured:
        return Path(configured)
    xdg = os.environ.get("XDG_CACHE_HOME", "").strip()
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / APP_DIRECTORY


def caching_enabled() -> bool:
    """False when ``WIFI_NMPC_CACHE`` is ``0``, ``off``, ``false`` or ``no``."""
    return os.environ.get(ENABLED_ENV, "1").strip().lower() not in ("0", "off", "false", "no")


def cache_subdirectory(name: str) -> Path | None:
    """``cache_root() / name``, or None when caching is off."""
    return cache_root() / name if caching_enabled() else None


def write_atomically(path: Path, write: Callable[[BinaryIO], object]) -> bool:
    """Write ``path`` by ``write`` on a temporary file beside it, renamed into place (a
    reader sees the old entry or the whole new one, never a part); False when it cannot
    be written (the temporary file is removed)."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        handle, temporary = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        try:
            with os.fdopen(handle, "wb") as stream:
                write(stream)
            os.replace(temporary, path)
        finally:
            if os.path.exists(temporary):
                os.unlink(temporary)
    except OSError:
        return False
    return True


__all__ = [
    "APP_DIRECTORY",
    "ENABLED_ENV",
    "ROOT_ENV",
    "cache_root",
    "cache_subdirectory",
    "caching_enabled",
    "write_atomically",
]
