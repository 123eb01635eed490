"""Episode mode of the EDCA simulator by attempt clocks (see :func:`simulate_episodes`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from wifi6_link_emulator.contention import ContentionRun, EdcaParameters


def _mark_equal_neighbours(
    sorted_key: NDArray[np.int64], index: NDArray[np.int64], flags: NDArray[np.bool_]
) -> None:
    """Set ``flags[index[i]]`` where ``sorted_key[i]`` equals a neighbour's (a shared clock)."""
    same = sorted_key[1:] == sorted_key[:-1]
    flags[index[1:][same]] = True
    flags[index[:-1][same]] = True


def simulate_episodes(
    n_stations: int,
    edca: EdcaParameters,
    success_time: float,
    failure_time: float,
    per: float,
    retry_limit: int,
    rng: np.random.Generator,
    n_rows: int,
) -> ContentionRun:
    """Episode mode by attempt clocks: the same process as the round stepper, in a few passes.

    Count time in *slot units*: a station's counter falls by one per idle slot
    and by one more at the AIFS boundary after each busy medium (the EDCA rule
    of :func:`simulate_contention`), so its attempts happen at fixed clock
    values: A_0 = b_0, A_{j+1} = A_j + 1 + b_{j+1} (b_j its backoff draw of
    stage j), whatever the other stations do. Two attempts of a row collide
    exactly when their clocks are equal. An attempt exists when the previous one
    failed (collision or frame error), and failures only grow as attempts are
    added, so starting from the stage-0 attempts and adding the successor of
    every failed attempt until none is missing reaches the process's own set of
    attempts (each added one is justified by a failure that stays). Real time
    then follows from the events (distinct clocks) in order: the e-th event of a
    row (e = 0, 1, ...) at clock A starts at (e + 1) AIFS + (A - e) slots plus
    the busy times of the events before it.
    """
    R, K = n_rows, n_stations
    windows = edca.contention_windows(min(max(retry_limit, 1), 32)) + 1
    last_stage = windows.size - 1
    # a row's clocks stay below retry_limit x (CW_max + 1): one integer key per (row, clock)
    span = int(retry_limit) * (int(windows.max()) + 1) + 1
    # the attempts so far, in the order they were added (stage 0 of every station first)
    key = np.arange(R, dtype=np.int64).repeat(K) * span + rng.integers(0, windows[0], size=R * K)
    stage = np.zeros(R * K, dtype=np.int64)
    failed = rng.random(R * K) < per  # frame errors now; collisions are added below
    has_next = np.zeros(R * K, dtype=bool)
    # the attempts in key order (sorted keys and their attempt indices), kept sorted
    order = np.argsort(key)
    sorted_key = key[order]
    collided = np.zeros(R * K, dtype=bool)
    _mark_equal_neighbours(sorted_key, order, collided)
    failed |= collided
    changed = np.arange(R * K)  # attempts whose failure may have to be followed up
    while True:
        grow = changed[failed[changed] & ~has_next[changed] & (stage[changed] < retry_limit - 1)]
        if not grow.size:
            break
        has_next[grow] = True
        # the successors: A_{j+1} = A_j + 1 + b_{j+1}
        new_stage = stage[grow] + 1
        new_key = key[grow] + 1 + rng.integers(0, windows[np.minimum(new_stage, last_stage)])
        first_new = key.size
        new_index = np.arange(first_new, first_new + grow.size)
        key = np.concatenate([key, new_key])
        stage = np.concatenate([stage, new_stage])
        failed = np.concatenate([failed, rng.random(grow.size) < per])
        has_next = np.concatenate([has_next, np.zeros(grow.size, dtype=bool)])
        collided = np.concatenate([collided, np.zeros(grow.size, dtype=bool)])
        # collisions of the new attempts: with each other, and with attempts so far
        new_order = np.argsort(new_key)
        new_sorted = new_key[new_order]
        new_index = new_index[new_order]
        _mark_equal_neighbours(new_sorted, new_index, collided)
        at = np.searchsorted(sorted_key, new_sorted)
        hit = np.append(sorted_key, -1)[at] == new_sorted
        collided[new_index[hit]] = True
        # an earlier attempt at that clock (any others there have collided already);
        # two new attempts may strike the same one: once each
        struck = np.unique(order[at[hit]])
        newly_struck = struck[~collided[struck]]
        collided[struck] = True
        failed[new_index] |= collided[new_index]
        failed[newly_struck] = True
        order = np.insert(order, at, new_index)
        sorted_key = np.insert(sorted_key, at, new_sorted)
        changed = np.concatenate([new_index, newly_struck])
    same = sorted_key[1:] == sorted_key[:-1]
    # events (distinct keys) in (row, clock) order: busy time, index in the row, time before
    first = np.ones(sorted_key.size, dtype=bool)
    first[1:] = ~same
    event_of = np.cumsum(first) - 1  # event number of each sorted attempt
    event_first = np.flatnonzero(first)
    event_row, event_clock = np.divmod(sorted_key[event_first], span)
    event_ok = ~failed[order[event_first]]  # a lone attempt without a frame error
    busy = np.where(event_ok, success_time, failure_time)
    busy_before = np.cumsum(busy) - busy
    row_start = np.ones(event_row.size, dtype=bool)
    row_start[1:] = event_row[1:] != event_row[:-1]
    start_index = np.flatnonzero(row_start)
    events_before = np.repeat(start_index, np.diff(np.append(start_index, event_row.size)))
    index_in_row = np.arange(event_row.size) - events_before
    busy_before = busy_before - busy_before[events_before]
    idle_slots = event_clock - index_in_row
    event_end = busy_before + (index_in_row + 1) * edca.aifs + idle_slots * edca.slot + busy
    end = np.empty(key.size)
    end[order] = event_end[event_of]
    last = ~has_next  # each frame's final attempt: delivered, or dropped at the retry limit
    from wifi6_link_emulator.contention import ContentionRun

    return ContentionRun(
        service=end[last],
        dropped=failed[last],
        attempts=stage[last] + 1,
        n_attempts=int(key.size),
        n_collided=int(collided.sum()),
    )
