"""Where cells run: the local process pool, or a Dask cluster.

Both take groups of cells (scenario mappings sharing link tables) and yield
``(index, results)`` as groups finish, running
:func:`~wifi_nmpc_bringup.experiments.cells.run_cell_group` on each.
A cell's result depends only on its mapping, so the executor does not change
it (bit for bit, timing fields aside).

- :class:`LocalExecutor`: ``concurrent.futures.ProcessPoolExecutor`` with
  ``workers`` forked processes (the default);
- :class:`DaskExecutor`: a ``distributed.Client`` on ``scheduler`` (an
  address such as ``tcp://10.0.0.5:8786``, for several machines), or on a
  ``LocalCluster`` of ``workers`` single-threaded processes when no address is
  given. Dask is the optional extra ``dask``/``distributed`` (pinned in
  ``requirements.txt``); without it this class raises a one-line error.
"""

from __future__ import annotations

import importlib
import multiprocessing
import time
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, TextIO

from wifi6_link_emulator.table_store import TableStore
from wifi_nmpc_bringup.experiments.calibrations import CalibrationStore
from wifi_nmpc_bringup.experiments.cells import (
    code_version,
    run_cell_group,
    store_cell,
    stored_cell,
    tables_key,
)
from wifi_nmpc_bringup.experiments.table_prebuild import prebuild_cell_tables
from wifi_nmpc_common.errors import ConfigError

Cell = Mapping[str, Any]
Group = Sequence[Cell]


class Executor(Protocol):
    """What the sweep and the suite need of an executor."""

    workers: int
    name: str

    def run(self, groups: Sequence[Group]) -> Iterator[tuple[int, list[dict[str, Any]]]]:
        """Run ``groups`` of cells; yield ``(index, results)`` as each finishes."""

    def close(self) -> None:
        """Release the workers."""


class LocalExecutor:
    """Cells on a local pool of ``workers`` forked processes."""

    def __init__(self, workers: int = 2) -> None:
        if workers < 1:
            raise ConfigError("--workers", f"must be an integer in [1, inf), got {workers}")
        self.workers = workers
        self.name = f"local pool ({workers} processes)"
        self._pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork"))

    def run(self, groups: Sequence[Group]) -> Iterator[tuple[int, list[dict[str, Any]]]]:
        """Submit every group; yield results in finishing order."""
        pending: dict[Future[list[dict[str, Any]]], int] = {
            self._pool.submit(run_cell_group, [dict(cell) for cell in group]): index
            for index, group in enumerate(groups)
        }
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                index = pending.pop(future)
                yield index, future.result()

    def close(self) -> None:
        """Shut the pool down."""
        self._pool.shutdown(wait=True, cancel_futures=True)


class DaskExecutor:
    """Cells on a Dask cluster (``scheduler`` address, or a LocalCluster)."""

    def __init__(
        self, scheduler: str | None = None, workers: int = 2, processes: bool = True
    ) -> None:
        try:
            distributed = importlib.import_module("distributed")
        except ModuleNotFoundError as error:
            raise ConfigError(
                "--executor",
                "dask needs the optional packages dask and distributed "
                "(pip install -r requirements.txt)",
            ) from error
        self._cluster: Any = None
        if scheduler:
            self._client: Any = distributed.Client(scheduler)
            info = self._client.scheduler_info()
            self.workers = max(1, len(info.get("workers", {})))
            self.name = f"dask at {scheduler} ({self.workers} workers)"
        else:
            if workers < 1:
                raise ConfigError("--workers", f"must be an integer in [1, inf), got {workers}")
            self._cluster = distributed.LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=processes,
                dashboard_address=None,
            )
            self._client = distributed.Client(self._cluster)
            self.workers = workers
            self.name = f"dask LocalCluster ({workers} workers)"
        self._as_completed = distributed.as_completed

    def run(self, groups: Sequence[Group]) -> Iterator[tuple[int, list[dict[str, Any]]]]:
        """Submit every group (``pure=False``: nothing cached); yield in finishing order."""
        futures = [
            self._client.submit(run_cell_group, [dict(cell) for cell in group], pure=False)
            for group in groups
        ]
        index_of = {future.key: index for index, future in enumerate(futures)}
        for future in self._as_completed(futures):
            yield index_of[future.key], future.result()

    def close(self) -> None:
        """Close the client (and the LocalCluster it started)."""
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_executor(kind: str, workers: int, scheduler: str | None = None) -> Executor:
    """``local`` (process pool) or ``dask`` (``scheduler`` address or a LocalCluster)."""
    if kind == "local" and scheduler is None:
        return LocalExecutor(workers)
    if kind in ("dask", "local"):
        return DaskExecutor(scheduler, workers)
    raise ConfigError("--executor", f"must be one of local, dask, got {kind!r}")


def run_cells(
    cells: Sequence[Cell],
    executor: Executor,
    store: Path | None,
    progress: TextIO | None = None,
) -> tuple[list[dict[str, Any]], int]:
    """Run ``cells`` (skipping those stored under ``store``), storing each as it finishes.

    A stored cell is reused when its mapping and the code (:func:`code_version`) match.

    Returns:
        (results in the order of ``cells``, number of cells skipped as already done).
    """
    results: list[dict[str, Any] | None] = [None] * len(cells)
    todo: list[int] = []
    code = code_version()
    for index, cell in enumerate(cells):
        done = stored_cell(store, cell, code) if store is not None else None
        if done is not None:
            results[index] = {**done, "ran": False}
        else:
            todo.append(index)
    skipped = len(cells) - len(todo)
    if progress is not None and skipped:
        print(f"resume: {skipped} of {len(cells)} cells already done, skipped", file=progress)
    # cells sharing link tables run in one task (one table build serves them)
    by_key: dict[str, list[int]] = {}
    for index in todo:
        by_key.setdefault(tables_key(cells[index]), []).append(index)
    groups = list(by_key.values())
    start = time.perf_counter()
    finished = 0
    for position, group_results in executor.run([[cells[i] for i in g] for g in groups]):
        for index, result in zip(groups[position], group_results, strict=True):
            if store is not None:
                store_cell(store, cells[index], result, code)
            results[index] = {**result, "ran": True}
            finished += 1
        if progress is not None:
            elapsed = time.perf_counter() - start
            left = elapsed / finished * (len(todo) - finished)
            print(
                f"\r[{finished}/{len(todo)} cells] {elapsed:.0f} s elapsed, ~{left:.0f} s left ",
                end="",
                file=progress,
                flush=True,
            )
    if progress is not None and todo:
        print(file=progress)
    return [result for result in results if result is not None], skipped


@dataclass(frozen=True)
class StoredRun:
    """What :func:`run_stored_cells` returns."""

    results: list[dict[str, Any]]
    """One per cell, in the order of the cells."""
    skipped: int
    """Cells resumed from the store (not run again)."""
    wall: float
    """Wall time from making the executor to closing it [s]."""
    executor: str
    """The executor's name (e.g. ``local pool (2 processes)``)."""
    workers: int
    """Its worker count."""
    prebuild: dict[str, float] = field(default_factory=dict)
    """The tables built up front (:func:`~.table_prebuild.prebuild_cell_tables`)."""


def run_stored_cells(
    cells: Sequence[Cell],
    store: Path,
    kind: str,
    workers: int,
    scheduler: str | None = None,
    progress: TextIO | None = None,
) -> StoredRun:
    """Make the executor (:func:`make_executor`), :func:`run_cells` on it, close it, time it.

    On the local pool, the access tables of the cells to run are first built in
    ``workers`` processes into the table store (:mod:`.table_prebuild`; the same
    results); the wall time includes it.
    """
    executor = make_executor(kind, workers, scheduler)
    start = time.perf_counter()
    try:
        prebuild: dict[str, float] = {}
        if isinstance(executor, LocalExecutor):
            code = code_version()
            todo = [cell for cell in cells if stored_cell(store, cell, code) is None]
            by_key: dict[str, list[Cell]] = {}
            for cell in todo:
                by_key.setdefault(tables_key(cell), []).append(cell)
            prebuild = prebuild_cell_tables(
                list(by_key.values()),
                executor.workers,
                TableStore.from_environment(),
                CalibrationStore.from_environment(code),
            )
            if progress is not None and prebuild["tables_prebuilt"]:
                print(
                    f"access tables: {int(prebuild['tables_prebuilt'])} built up front in "
                    f"{prebuild['prebuild_time']:.1f} s",
                    file=progress,
                )
        results, skipped = run_cells(cells, executor, store, progress)
    finally:
        executor.close()
    wall = time.perf_counter() - start
    return StoredRun(results, skipped, wall, executor.name, executor.workers, prebuild)
