"""Access tables of many link configurations built ahead, in worker processes.

A sweep's time goes into building access tables (:mod:`.bss`, one per TWT
interval and release instant). Each table is a function of its key and its own
stream (:func:`~.contention.build_access_table`), so building them in other
processes gives the same tables, bit for bit, as building them lazily one after
the other: :func:`prebuild_tables` only changes when they are built. What it
cannot foresee (jittered send times, the burst model's bad state) is still built
on first use.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from wifi6_link_emulator.config import LinkConfig, TwtConfig
from wifi6_link_emulator.contention import ContentionModel, build_access_table
from wifi6_link_emulator.twt import twt_wait
from wifi_nmpc_common.validation import require_int


def control_requests(config: LinkConfig, n_packets: int) -> list[tuple[TwtConfig, float, int]]:
    """The (twt, since, state 0) tables ``n_packets`` on ``config``'s control timeline use.

    Empty when the send times are jittered (they come from the model's generator).
    """
    traffic = config.traffic
    if traffic.compute_jitter > 0.0 or not config.enabled or config.access.scheduled_triggers:
        return []
    arrival = np.arange(n_packets, dtype=np.float64) * traffic.control_period
    arrival = np.asarray(arrival + traffic.compute_time, dtype=np.float64)
    since = twt_wait(arrival, config.twt).since_start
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
