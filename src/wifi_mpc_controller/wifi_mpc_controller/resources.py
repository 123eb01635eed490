"""What a controller build costs this machine, and refusing one that cannot fit (pure).

The one home of the memory estimate: a function of the backend and the horizon
N. Measured peak resident memory of building a :class:`~wifi_mpc_controller.
controller.Controller` with the default options (no obstacles, daqp), minus the
interpreter's own ~38 MB, on the 2-core development machine:

==========  ======  ======  ======
backend     N = 40  N = 80  N = 120
==========  ======  ======  ======
rti          50 MB  356 MB  1176 MB
ipopt         -      12 MB    -
fatrop        -       8 MB    -
==========  ======  ======  ======

The real-time-iteration build (CasADi expression graph of the condensed QP and
its derivatives) grows like N^3; ``horizon: 500`` was OOM-killed at 24 GB. The
NLP backends grow linearly. When the backend changes (a structure-exploiting
QP grows linearly), change :data:`MEMORY_MODELS` here and nowhere else.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from wifi_nmpc_common.errors import ConfigError

_MB = 1024 * 1024


@dataclass(frozen=True)
class MemoryModel:
    """Build memory [B] = base + per_step * N + per_step3 * N^3."""

    base: float  # [B]
    per_step: float  # [B] per horizon step
    per_step3: float = 0.0  # [B] per cubed horizon step

    def bytes_for(self, horizon: int) -> float:
        """Estimated peak memory [B] of a build with horizon ``horizon``."""
        return self.base + self.per_step * horizon + self.per_step3 * horizon**3


RTI_BYTES_PER_N3 = 700.0  # [B] fitted to the table above (N = 40, 80, 120)
MEMORY_MODELS = {
    "rti": MemoryModel(base=20 * _MB, per_step=0.2 * _MB, per_step3=RTI_BYTES_PER_N3),
    "ipopt": MemoryModel(base=20 * _MB, per_step=0.2 * _MB),
    "fatrop": MemoryModel(base=20 * _MB, per_step=0.2 * _MB),
}
SAFETY_SHARE = 0.8  # refuse a build estimated above this share of the available memory


def estimated_build_memory(backend: str, horizon: int) -> float:
    """Estimated peak memory [B] of building a controller (see the module docstring)."""
    model = MEMORY_MODELS.get(backend, MEMORY_MODELS["rti"])
    return model.bytes_for(horizon)


def available_memory(meminfo: Path = Path("/proc/meminfo")) -> float | None:
    """Memory available to new work on this machine [B] (Linux MemAvailable), else None."""
    try:
        for line in meminfo.read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return float(line.split()[1]) * 1024.0
    except (OSError, ValueError, IndexError):
        return None
    try:
        return float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (OSError, ValueError):
        return None


def check_build_fits(
    field: str, backend: str, horizon: int, available: float | None = None
) -> None:
    """Refuse a horizon whose build cannot fit in this machine's memory.

    Raises:
        ConfigError: naming ``field``, the estimate, the memory available and
            the largest horizon that fits.
    """
    free = available_memory() if available is None else available
    if free is None:
        return
    budget = SAFETY_SHARE * free
    need = estimated_build_memory(backend, horizon)
    if need <= budget:
        return
    fits = horizon
    while fits > 1 and estimated_build_memory(backend, fits) > budget:
        fits -= 1
    raise ConfigError(
        field,
        f"{horizon} does not fit this machine: the {backend} build needs about "
        f"{need / _MB / 1024:.1f} GB, {budget / _MB / 1024:.1f} GB available "
        f"({SAFETY_SHARE:.0%} of MemAvailable); the largest horizon that fits is {fits}",
    )
