"""A content-addressed store of BSS access tables on disk, shared by processes and runs.

An access table (:func:`~.contention.build_access_table`) is a pure function
of its arguments: the link configuration's fields the tables depend on
(:meth:`~.contention.ContentionModel.key_of`), the EDCA parameters, the packet
error rate, the sample count, the model's table entropy (from the scenario's
seed), the table's key, and the code that simulates it. The store names each
table by the SHA-256 of all of these (:func:`table_digest`), the code by
:data:`TABLE_MODEL_VERSION` plus a digest of the simulating modules' sources
and numpy's version (its generators make the draws). A table loaded from the
store is therefore the table a build would give, bit for bit (the arrays are
saved as they are, dtype included).

Entries are ``<root>/access_tables/<2 hex>/<64 hex>.npz``, written to a
temporary file in the same directory and renamed (atomic on POSIX), so
workers racing on one key are safe (the last rename wins; both wrote the same
bytes). Each entry holds its full key text and a SHA-256 of its arrays; an
entry that cannot be read, is for another key or fails the checksum is
reported as missing (and overwritten by the rebuild).
"""

from __future__ import annotations

import hashlib
import importlib.util
import math
import time
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO

import numpy as np

from wifi6_link_emulator.bss import robot_access
from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.tables import DelayTable
from wifi_nmpc_common.cache import cache_subdirectory, write_atomically

if TYPE_CHECKING:
    from wifi6_link_emulator.contention import EdcaParameters

TABLE_MODEL_VERSION = 1
"""Bump when an access table's content changes for the same inputs in a way the
source digest below does not see (e.g. a change in a module not listed)."""
SIMULATING_MODULES = (
    "wifi6_link_emulator.bss",
    "wifi6_link_emulator.bss_mu",
    "wifi6_link_emulator.bss_times",
    "wifi6_link_emulator.contention",
    "wifi6_link_emulator.phy",
    "wifi6_link_emulator.tables",
    "wifi6_link_emulator.table_store",
)
"""Modules whose source is part of every table's key."""
SUBDIRECTORY = "access_tables"
_ARRAYS = ("service", "dropped", "attempts", "sender", "contenders")


AccessJob = tuple[LinkConfig, "EdcaParameters", float, int, int, tuple[object, ...]]


def build_access_table(
    config: LinkConfig,
    edca: EdcaParameters,
    per: float,
    samples: int,
    entropy: int,
    key: tuple[object, ...],
) -> DelayTable:
    """The access table of ``key`` (:meth:`~.contention.ContentionModel.access_key`).

    A function of its arguments only (a worker process may build it): the stream
    is seeded by (``entropy``, channel state, the key's CRC-32).
    """
    state = int(key[-1])  # type: ignore[call-overload]
    seed = [entropy, 1 + state, zlib.crc32(repr(key).encode())]
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    window = key[0] == "window"
    run = robot_access(
        config,
        edca,
        per,
        rng,
        samples,
        doze=float(key[2]) if window else None,  # type: ignore[arg-type]
        stations=int(key[1]) if window else config.contention.n_stations,  # type: ignore[call-overload]
        wake_duration=float(key[3]) if window else math.inf,  # type: ignore[arg-type]
        since=float(key[4]) if window else 0.0,  # type: ignore[arg-type]
    )
    order = np.lexsort((run.delay, run.dropped))
    return DelayTable(
        run.delay[order],
        run.dropped[order],
        run.attempts[order],
        run.sender[order],
        run.backlog[order] + 1,
    )


def code_digest() -> str:
    """SHA-256 of :data:`TABLE_MODEL_VERSION`, numpy's version and the simulating sources."""
    digest = hashlib.sha256(f"{TABLE_MODEL_VERSION}\0{np.__version__}\0".encode())
    for module in SIMULATING_MODULES:
        spec = importlib.util.find_spec(module)
        origin = spec.origin if spec is not None else None
        digest.update(module.encode() + b"\0")
        digest.update(Path(origin).read_bytes() if origin else b"missing")
    return digest.hexdigest()


def table_digest(code: str, inputs: tuple[object, ...]) -> tuple[str, str]:
    """``(hex digest, key text)`` of a table built by ``code`` from ``inputs`` (reprs)."""
    text = repr((code, inputs))
    return hashlib.sha256(text.encode("utf-8")).hexdigest(), text


def _arrays_digest(arrays: dict[str, np.ndarray]) -> str:
    digest = hashlib.sha256()
    for name in _ARRAYS:
        array = np.ascontiguousarray(arrays[name])
        digest.update(f"{name}:{array.dtype.str}:{array.shape}\0".encode())
        digest.update(array.tobytes())
    return digest.hexdigest()


@dataclass
class TableStats:
    """What the tables of a model cost: built here and loaded from the store."""

    built: int = 0
    build_seconds: float = 0.0
    """Wall time of the builds [s] (stored or not)."""
    loaded: int = 0
    load_seconds: float = 0.0
    """Wall time of the store look-ups that found a table [s]."""
    missed: int = 0
    """Look-ups that found nothing (or a corrupt entry)."""

    def as_dict(self) -> dict[str, float]:
        """Flat numbers (for a cell's result)."""
        return {
            "tables_built": float(self.built),
            "table_build_time": self.build_seconds,
            "tables_loaded": float(self.loaded),
            "table_load_time": self.load_seconds,
        }


class TableStore:
    """Access tables under ``directory`` (see the module doc)."""

    def __init__(self, directory: Path) -> None:
        self.directory = Path(directory)
        self.code = code_digest()

    @classmethod
    def from_environment(cls) -> TableStore | None:
        """The store in the cache root (:mod:`wifi_nmpc_common.cache`), None when caching is off."""
        directory = cache_subdirectory(SUBDIRECTORY)
        return None if directory is None else cls(directory)

    def digest(self, inputs: tuple[object, ...]) -> str:
        """The entry name of ``inputs`` (:func:`table_digest` under this store's code)."""
        return table_digest(self.code, inputs)[0]

    def path_of(self, digest: str) -> Path:
        """The entry of ``digest``."""
        return self.directory / digest[:2] / f"{digest}.npz"

    def load(self, inputs: tuple[object, ...]) -> DelayTable | None:
        """The stored table of ``inputs``, or None (absent, unreadable, another key, corrupt)."""
        digest, text = table_digest(self.code, inputs)
        path = self.path_of(digest)
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {name: np.array(data[name]) for name in _ARRAYS}
                key = str(data["key"])
                checksum = str(data["checksum"])
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
            return None  # absent, truncated, damaged, not an npz
        if key != text or checksum != _arrays_digest(arrays):
            return None
        return DelayTable(
            arrays["service"],
            arrays["dropped"],
            arrays["attempts"],
            arrays["sender"],
            arrays["contenders"],
        )

    def save(self, inputs: tuple[object, ...], table: DelayTable) -> bool:
        """Store ``table`` under ``inputs`` atomically; False when it cannot be written."""
        if table.sender is None or table.contenders is None:
            raise ValueError("only access tables (with sender and contenders) are stored")
        digest, text = table_digest(self.code, inputs)
        arrays = {
            "service": table.service,
            "dropped": table.dropped,
            "attempts": table.attempts,
            "sender": table.sender,
            "contenders": table.contenders,
        }
        checksum = _arrays_digest(arrays)
        payload = {"key": np.array(text), "checksum": np.array(checksum), **arrays}

        def write(stream: BinaryIO) -> None:
            np.savez(stream, **payload)  # type: ignore[arg-type]

        return write_atomically(self.path_of(digest), write)


def timed_load(
    store: TableStore, inputs: tuple[object, ...], stats: TableStats
) -> DelayTable | None:
    """:meth:`TableStore.load`, counted in ``stats``."""
    start = time.perf_counter()
    table = store.load(inputs)
    if table is None:
        stats.missed += 1
    else:
        stats.loaded += 1
        stats.load_seconds += time.perf_counter() - start
    return table


def obtain_table(
    job: AccessJob,
    config_key: tuple[object, ...],
    store: TableStore | None,
    stats: TableStats,
) -> DelayTable:
    """The table :func:`build_access_table` gives for ``job``: from ``store``, else built.

    A table built is kept in ``store``. ``config_key``: the fields of the
    job's link configuration the table depends on (they, not the whole
    configuration, enter the store's key).
    """
    inputs = (config_key, *job[1:])
    if store is not None:
        table = timed_load(store, inputs, stats)
        if table is not None:
            return table
    start = time.perf_counter()
    table = build_access_table(*job)
    stats.built += 1
    stats.build_seconds += time.perf_counter() - start
    if store is not None:
        store.save(inputs, table)
    return table


__all__ = [
    "SIMULATING_MODULES",
    "TABLE_MODEL_VERSION",
    "AccessJob",
    "TableStats",
    "TableStore",
    "build_access_table",
    "code_digest",
    "obtain_table",
    "table_digest",
    "timed_load",
]
