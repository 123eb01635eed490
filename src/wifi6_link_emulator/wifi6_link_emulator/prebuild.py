"""Access tables of many link configurations built ahead, in worker processes.

A sweep's time goes into building access tables (:mod:`.bss`, one per TWT
interval and release instant). Each table is a function of its key and its own
stream (:func:`~.contention.build_access_table`), so building them in other
processes gives the same tables, bit for bit, as building them lazily one after
the other: :func:`prebuild_tables` only changes when they are built. What it
cannot foresee (jittered send times, the burst model's bad state) is still built
on first use. :func:`prebuild_into_store` builds into a table store instead
(:mod:`.table_store`), for models in other processes (the sweep's cells,
:mod:`wifi_nmpc_bringup.experiments.table_prebuild`).
"""

from __future__ import annotations

import math
import multiprocessing
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from wifi6_link_emulator.config import LinkConfig, TwtConfig
from wifi6_link_emulator.contention import ContentionModel, build_access_table
from wifi6_link_emulator.table_store import AccessJob, TableStore
from wifi6_link_emulator.twt import twt_wait
from wifi_nmpc_common.validation import require_int

Request = tuple[TwtConfig, float, int]
"""(twt, since, channel state) of :meth:`ContentionModel.access_table`."""


def control_requests(config: LinkConfig, n_packets: int) -> list[Request]:
    """The (twt, since, state 0) tables ``n_packets`` on ``config``'s control timeline use.

    Empty when the send times are jittered (they come from the model's generator).
    """
    traffic = config.traffic
    if traffic.compute_jitter > 0.0:
        return []
    arrival = np.arange(n_packets, dtype=np.float64) * traffic.control_period
    return release_requests(config, arrival + traffic.compute_time)


def release_requests(config: LinkConfig, arrivals: ArrayLike) -> list[Request]:
    """The (twt, since, state 0) tables of frames handed to ``config``'s link at ``arrivals``.

    Those released at once (an empty queue); a frame queued behind another is
    released later, at an instant not foreseen here (its table is built on first use).
    Empty for a disabled link and for OFDMA with Trigger-only access (its own tables).
    """
    if not config.enabled or config.access.scheduled_triggers:
        return []
    since = twt_wait(np.asarray(arrivals, dtype=np.float64), config.twt).since_start
    finite = np.unique(since[np.isfinite(since)])
    values = [float(v) for v in finite] + ([math.inf] if not np.isfinite(since).all() else [])
    return [(config.twt, v, 0) for v in values]


def prebuild_tables(
    work: Sequence[tuple[ContentionModel, Sequence[tuple[TwtConfig, float, int]]]],
    workers: int,
) -> int:
    """Build the missing tables of every (model, requests) in ``workers`` processes.

    ``workers`` 1 builds nothing here (the tables are then built on first use).
    Returns the number of tables built.
    """
    workers = require_int("workers", workers, 1, 64)
    jobs = [(m, key) for m, requests in work for key in m.missing_access_keys(requests)]
    if workers == 1 or len(jobs) < 2:
        return 0
    # the tables released after the SP start are the slow ones (no pooled first frames)
    jobs.sort(key=lambda job: job[1][0] == "window" and float(job[1][4]) > 0.0, reverse=True)  # type: ignore[arg-type]
    with ProcessPoolExecutor(max_workers=min(workers, len(jobs))) as pool:
        futures = [pool.submit(build_access_table, *m.access_job(key)) for m, key in jobs]
        for (m, key), future in zip(jobs, futures, strict=True):
            m.adopt_access_table(key, future.result())
    return len(jobs)


def _build_and_store(job: AccessJob, config_key: tuple[object, ...], directory: str) -> float:
    """Build the table of ``job`` and keep it in the store at ``directory``; its wall time [s]."""
    start = time.perf_counter()
    table = build_access_table(*job)
    TableStore(Path(directory)).save((config_key, *job[1:]), table)
    return time.perf_counter() - start


def prebuild_into_store(
    work: Sequence[tuple[ContentionModel, Sequence[Request]]],
    workers: int,
    store: TableStore,
) -> tuple[int, float]:
    """Build, in ``workers`` forked processes, the tables of ``work`` that ``store`` lacks.

    Each goes into ``store`` (not into the models: whoever needs one loads it from
    there, bit for bit the table a build gives). Returns (tables built, their
    build time summed over the processes [s]).
    """
    workers = require_int("workers", workers, 1, 64)
    jobs: dict[str, tuple[AccessJob, tuple[object, ...]]] = {}
    for model, requests in work:
        config_key = model.key_of(model.config)
        for key in model.missing_access_keys(requests):
            job = model.access_job(key)
            digest = store.digest((config_key, *job[1:]))
            if digest not in jobs and not store.path_of(digest).is_file():
                jobs[digest] = (job, config_key)
    if not jobs:
        return 0, 0.0
    # the tables released after the SP start are the slow ones (no pooled first frames)
    order = sorted(jobs.values(), key=lambda item: _slow(item[0][-1]), reverse=True)
    context = multiprocessing.get_context("fork")
    with ProcessPoolExecutor(max_workers=min(workers, len(order)), mp_context=context) as pool:
        futures = [
            pool.submit(_build_and_store, job, config_key, str(store.directory))
            for job, config_key in order
        ]
        seconds = sum(future.result() for future in futures)
    return len(order), seconds


def _slow(key: tuple[object, ...]) -> bool:
    return key[0] == "window" and float(key[4]) > 0.0  # type: ignore[arg-type]
