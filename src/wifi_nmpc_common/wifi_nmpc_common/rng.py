"""Seed handling: every random draw of a run flows from the scenario's one seed.

Components ask for a child generator by a stable name, so adding a new consumer
of randomness never shifts the streams of the existing ones.
"""

from __future__ import annotations

import zlib

import numpy as np


def child_rng(seed: int, *names: str | int) -> np.random.Generator:
    """Return a generator derived from ``seed`` and a stable path of ``names``.

    ``child_rng(7, "link", "cmd")`` always yields the same stream, independent
    of which other children were created before it.
    """
    keys = [zlib.crc32(str(name).encode("utf-8")) for name in names]
    return np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, *keys]))
