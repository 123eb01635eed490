"""Build a link's access tables before its first packet (pure; the real-time link emulator).

The single-user scheduler (:class:`~wifi6_link_emulator.scheduler.LinkScheduler`) takes
each packet's access delay from a table of its TWT offset bucket (the release instant
after a service-period start, on ``SINCE_STEP``) and burst state, built from the
packet-level BSS simulation on first use: ~0.1 s each here. With TWT there is one
table per 0.1 ms of the wake duration and state (S2: 51 x 2), so a real-time stream
whose arrivals fall at new offsets (any jittered 1 kHz stream) stalls ~0.1 s at each
until all exist: 48 builds, 6 s, in the first 3 s of such a stream, the node seconds
behind. At 10 Hz the same happens a few times a run (a 0.3 ms jitter of the sender hits
9 new buckets in 300 packets): each such packet leaves ~0.1 s late, and the release
thread waits for the GIL meanwhile, so packets already in flight can be late too.
:func:`warm_access_tables` builds them all up front instead, in ``workers`` processes
(:func:`~wifi6_link_emulator.prebuild.prebuild_tables`: the same tables, bit for bit);
a link whose contention model has a table store (:mod:`.table_store`) builds only what
the store lacks, into it, and loads the rest, so a second run warms in a fraction of
a second.

The draws are unchanged: a table is built from its own stream, seeded by its cache key
(``ContentionModel.access_table``), so the order tables are built in does not matter
(``tests/link/test_warmup.py`` compares every outcome of a warmed link with a cold one).
Only segment 0 of a scheduled link (the configuration in force at the start) is warmed;
OFDMA links (their own tables) and links without TWT (one table) are left as they are.
"""

from __future__ import annotations

from collections.abc import Sequence

from wifi6_link_emulator.config import TwtConfig
from wifi6_link_emulator.contention import SINCE_STEP, ContentionModel
from wifi6_link_emulator.prebuild import prebuild_into_store, prebuild_tables
from wifi6_link_emulator.schedule import ScheduledLink
from wifi6_link_emulator.scheduler import LinkScheduler

WARM_WORKERS = 2  # processes the real-time node builds its tables in (this machine: 2 cores)


def warm_access_tables(schedulers: Sequence[object | None], workers: int = 1) -> int:
    """Build every access table the hops' schedulers can ask for at the start; how many.

    ``workers`` > 1: built in that many processes, the rest (none) here.
    """
    work: list[tuple[ContentionModel, list[tuple[TwtConfig, float, int]]]] = []
    for scheduler in schedulers:
        link = scheduler.scheduler(0) if isinstance(scheduler, ScheduledLink) else scheduler
        if not isinstance(link, LinkScheduler) or link.config.access.scheduled_triggers:
            continue  # OFDMA: its own tables
        twt = link.config.twt
        if not link.config.enabled or not twt.enabled or twt.wake_duration >= twt.wake_interval:
            continue
        buckets = round(twt.wake_duration / SINCE_STEP) + 1
        states = range(len(link.contention.per))
        work.append(
            (link.contention, [(twt, k * SINCE_STEP, j) for j in states for k in range(buckets)])
        )
    for contention, requests in work:  # with a store: built into it, loaded from it below
        if contention.store is not None:
            prebuild_into_store([(contention, requests)], workers, contention.store)
    prebuild_tables([(c, requests) for c, requests in work if c.store is None], workers)
    built = 0
    for contention, requests in work:  # what the workers did not build, here
        for request in requests:
            contention.access_table(*request)
            built += 1
    return built
