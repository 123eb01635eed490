"""OFDMA latency of the robot's frames: the AP schedules them on resource units.

``link.access.mode: ofdma`` (:mod:`.access`). One episode starts when the
robot's frame is released (after the TWT wait; with UORA at the next round of
Triggers) together with the ``k - 1`` other stations that have data then:
``k`` is drawn from the packet-level BSS simulation of the same context
(:mod:`.bss`: per-station queues, background load, TWT doze buffering; the
``contenders`` of the :meth:`~.contention.ContentionModel.access_table`), see
:func:`stations_with_data`. A station with several frames takes one RU (its
frames in one A-MPDU; the TB PPDU is sized for one frame, a simplification):

* scheduled (uplink with buffer status known to the AP, or downlink): the AP
  wins the medium with EDCA (alone: the stations send only when triggered),
  sends a Trigger to the next ``min(max_users, pending)`` frames in round-robin
  order, they answer SIFS later with HE TB PPDUs on their RUs, the AP closes
  with a multi-STA BlockAck; again until the robot's frame is acknowledged or
  dropped at the retry limit. A failed frame stays in the ring and is served
  again when the round robin comes back to it. The robot's place in the ring
  is uniform among the ``k`` frames (the pointer is not tracked across
  episodes). Downlink: an HE MU PPDU instead of each Trigger + TB PPDUs.
  With TWT the AP sends Triggers only inside wake windows
  (:func:`window_deferral`).
* UORA: every RU of the AP's Triggers is a random-access RU; ``uora_triggers``
  Triggers per round (a round at every TWT wake window, or every
  ``trigger_interval``); the stations count their OBO down per the standard
  (:class:`.mu_scheduler.UoraStation`); a frame left at the end of a round waits
  for the next one.

The fast path (:class:`OfdmaLatencyModel`) draws from tables of the episode's
delay per (k, channel state), built by vectorised simulators of the episode
(:func:`simulate_scheduled`, :func:`simulate_uora`); the event path
(:mod:`.ofdma_events`) steps the same episode Trigger by Trigger for each packet.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wifi6_link_emulator.burst import BurstProcess
from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.contention import EXACT_CONTENDERS, ContentionModel
from wifi6_link_emulator.model import LatencySamples, queue_delays
from wifi6_link_emulator.mu_scheduler import OfdmaAirtime
from wifi6_link_emulator.ofdma_context import (
    law_config,
    round_period,
    round_phase,
    round_wait,
    stations_with_data,
)
from wifi6_link_emulator.twt import twt_wait

MAX_UORA_ROUNDS = 64  # a UORA frame not sent after this many rounds is dropped [1]
ACCESS_SAMPLES = 4096  # samples of the AP's channel-access delay [1]


@dataclass(frozen=True)
class EpisodeRun:
    """Per frame of a simulated episode: delivery [s] from the release, and what it took."""

    service: NDArray[np.float64]
    """Release to the end of the frame's data PPDU (delivery) or of its last attempt (dropped)."""
    dropped: NDArray[np.bool_]
    attempts: NDArray[np.int64]
    phy: NDArray[np.float64]
    """Exchange start to delivery of the serving exchange (Trigger + SIFS + TB PPDU, or MU PPDU)."""
    block_ack: NDArray[np.float64]
    """Delivery to the end of the BlockAck closing the exchange."""
    send: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    """Release to the sending of the serving exchange's Trigger (scheduled mode) [s]."""
    row: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    """The episode (row of ``begins`` / ``sends``) of each frame."""
    trigger: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    """The exchange (column of ``begins`` / ``sends``) that serves the frame last."""
    begins: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 0)))
    """Per episode, release to the start of each exchange (the AP starts contending) [s]."""
    sends: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 0)))
    """Per episode, release to the sending of each exchange's Trigger [s]."""

    def select(self, index: NDArray[np.int64]) -> EpisodeRun:
        """The frames at ``index`` (the episode schedules kept whole)."""
        return EpisodeRun(
            self.service[index],
            self.dropped[index],
            self.attempts[index],
            self.phy[index],
            self.block_ack[index],
            self.send[index] if self.send.size else self.send,
            self.row[index] if self.row.size else self.row,
            self.trigger[index] if self.trigger.size else self.trigger,
            self.begins,
            self.sends,
        )


def window_deferral(
    run: EpisodeRun, since: NDArray[np.float64], duration: float, interval: float
) -> NDArray[np.float64]:
    """Extra wait [s] of each frame because the AP sends Triggers only inside wake windows.

    Exchange by exchange up to the one serving the frame (released ``since``
    [s] after a window start): an exchange whose Trigger would be sent at or
    after the end of the current window waits, with every exchange after it,
    for the next window start (the same rule as the event path). Scheduled
    episodes only.
    """
    out = np.zeros(since.shape)
    if not run.sends.size:
        return out
    # Triggers are sent in order: none is late if the frame's own is not
    late = np.isfinite(since) & (since + run.send >= duration)
    if late.any():
        s = since[late]
        rows, last = run.row[late], run.trigger[late]
        begins, sends = run.begins[rows], run.sends[rows]
        shift = np.zeros(s.size)
        for j in range(int(last.max()) + 1):
            position = np.mod(s + begins[:, j] + shift, interval)
            wait = (j <= last) & (position + sends[:, j] - begins[:, j] >= duration)
            shift += np.where(wait, interval - position, 0.0)
        out[late] = shift
    return out


@dataclass(frozen=True)
class OfdmaSamples(LatencySamples):
    """:class:`~.model.LatencySamples` plus the sender's view of each packet."""

    block_ack: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    """Delivery to the end of the BlockAck acknowledging it [s] (NaN where dropped)."""


def per_frame_time(air: OfdmaAirtime, mean_access: float) -> float:
    """Channel time per frame of a full Trigger exchange [s] (the burst's drain rate)."""
    full = air.exchange(air.config.access.max_users)
    return (mean_access + full.exchange) / full.n_users


def simulate_scheduled(
    k: int,
    air: OfdmaAirtime,
    access_delays: NDArray[np.float64],
    per: float,
    retry_limit: int,
    rng: np.random.Generator,
    n_rows: int,
) -> EpisodeRun:
    """``n_rows`` scheduled episodes of ``k`` frames (vectorised); every frame is a sample.

    Round robin with retries is a FIFO in which a failed frame rejoins at the
    back: the service order is pass 1 (all frames in ring order), pass 2 (those
    whose first attempt failed), ... Each frame's attempt count is drawn first
    (Geometric(1 - PER), capped at the retry limit), so the order of all
    attempts (tickets) is known; Trigger j takes the next min(max_users, L_j)
    tickets, L_j = k - frames finished before it = k + (tickets served with a
    successor) - (tickets served).
    """
    M = air.config.access.max_users
    R, L = n_rows, retry_limit
    u = 1.0 - rng.random((R, k))
    if per <= 0.0:
        raw = np.ones((R, k), dtype=np.int64)
    elif per >= 1.0:
        raw = np.full((R, k), L + 1, dtype=np.int64)
    else:
        raw = np.floor(np.log(u) / math.log(per)).astype(np.int64) + 1
    dropped = raw > L
    attempts = np.minimum(raw, L)
    passes = np.arange(L)[None, :, None]
    valid = (passes < attempts[:, None, :]).reshape(R, L * k)
    has_next = (passes < attempts[:, None, :] - 1).reshape(R, L * k)
    vcum = np.cumsum(valid, axis=1)
    hcum = np.cumsum(has_next, axis=1)
    total = attempts.sum(axis=1)
    last = (attempts - 1) * k + np.arange(k)[None, :]
    ticket = np.take_along_axis(vcum, last, axis=1) - 1  # position of each frame's last ticket
    deliveries = np.array([0.0] + [air.exchange(m).delivery for m in range(1, M + 1)])
    exchanges = np.array([0.0] + [air.exchange(m).exchange for m in range(1, M + 1)])
    served = np.zeros(R, dtype=np.int64)
    starts, sizes, accesses = [], [], []
    while (served < total).any():
        index = (vcum < served[:, None]).sum(axis=1)
        with_next = np.where(
            served > 0, np.take_along_axis(hcum, np.minimum(index, L * k - 1)[:, None], 1)[:, 0], 0
        )
        pending = k + with_next - served
        m = np.where(served < total, np.minimum(M, pending), 0)
        starts.append(served.copy())
        sizes.append(m)
        accesses.append(access_delays[rng.integers(0, access_delays.size, R)])
        served = served + m
    start = np.stack(starts, axis=1)
    size = np.stack(sizes, axis=1)
    access = np.where(size > 0, np.stack(accesses, axis=1), 0.0)
    busy = access + exchanges[size]
    before = np.cumsum(busy, axis=1) - busy
    trigger = (start[:, None, :] <= ticket[:, :, None]).sum(axis=2) - 1
    m_of = np.take_along_axis(size, trigger, axis=1)
    begin = np.take_along_axis(before + access, trigger, axis=1)
    phy = deliveries[m_of]
    block_ack = exchanges[m_of] - phy
    service = begin + np.where(dropped, exchanges[m_of], phy)
    return EpisodeRun(
        service.ravel(),
        dropped.ravel(),
        attempts.ravel(),
        phy.ravel(),
        block_ack.ravel(),
        begin.ravel(),
        np.repeat(np.arange(R), k),
        trigger.ravel(),
        before,
        before + access,
    )


def simulate_uora(
    k: int,
    air: OfdmaAirtime,
    access_delays: NDArray[np.float64],
    per: float,
    retry_limit: int,
    period: float,
    rng: np.random.Generator,
    n_rows: int,
    window: float = math.inf,
) -> EpisodeRun:
    """``n_rows`` UORA episodes of ``k`` stations starting at a round start (vectorised).

    Rounds start every ``period`` [s]; a round ends after ``uora_triggers``
    Triggers or when the next Trigger would be sent ``window`` [s] (the TWT
    wake duration) or later after the round's start.
    """
    access = air.config.access
    n_ra = access.max_users
    ex = air.random_access
    R = n_rows
    ocw = np.full((R, k), access.ocw_min, dtype=np.int64)
    obo = rng.integers(0, ocw + 1)
    pending = np.ones((R, k), dtype=bool)
    attempts = np.zeros((R, k), dtype=np.int64)
    service = np.full((R, k), np.nan)
    dropped = np.zeros((R, k), dtype=bool)
    t = np.zeros(R)
    round_start = np.zeros(R)
    in_round = np.zeros(R, dtype=np.int64)
    rows = np.arange(R)[:, None]
    for _ in range(MAX_UORA_ROUNDS * access.uora_triggers):
        if not pending.any():
            break
        delay = access_delays[rng.integers(0, access_delays.size, R)]
        later = (in_round >= access.uora_triggers) | (t + delay - round_start >= window)
        if later.any():  # the next round: the first round start after t
            skip = np.maximum(1.0, np.ceil((t - round_start) / period - 1e-9))
            round_start = np.where(later, round_start + skip * period, round_start)
            t = np.where(later, round_start, t)
            in_round = np.where(later, 0, in_round)
        in_round += 1
        start = t + delay
        tx = pending & (obo <= n_ra)
        obo = np.where(pending & ~tx, obo - n_ra, obo)
        ru = rng.integers(0, n_ra, size=(R, k))
        key = np.where(tx, rows * n_ra + ru, R * n_ra)
        count = np.bincount(key.ravel(), minlength=R * n_ra + 1)
        ok = tx & (count[key] == 1) & (rng.random((R, k)) >= per)
        attempts += tx
        failed = tx & ~ok
        drop = failed & (attempts >= retry_limit)
        service = np.where(ok, (start + ex.delivery)[:, None], service)
        service = np.where(drop, (start + ex.exchange)[:, None], service)
        dropped |= drop
        ocw = np.where(failed, np.minimum(2 * ocw + 1, access.ocw_max), ocw)
        redraw = rng.integers(0, ocw + 1)
        obo = np.where(failed & ~drop, redraw, np.where(tx, 0, obo))
        pending &= ~(ok | drop)
        t = start + ex.exchange
    # never sent within MAX_UORA_ROUNDS rounds: dropped at the last one's end
    service = np.where(pending, t[:, None], service)
    dropped |= pending
    phy = np.full((R, k), ex.delivery)
    block_ack = np.full((R, k), ex.exchange - ex.delivery)
    return EpisodeRun(
        service.ravel(), dropped.ravel(), attempts.ravel(), phy.ravel(), block_ack.ravel()
    )


class OfdmaTables:
    """The AP's access delays and the episode delay tables of a configuration (lazy, cached)."""

    def __init__(
        self,
        config: LinkConfig,
        contention: ContentionModel,
        rng: np.random.Generator,
        samples: int = 4096,
    ) -> None:
        self.config = config
        self.contention = contention
        self.airtime = OfdmaAirtime(config)
        self.per = contention.per
        # the AP alone on the medium: AIFS + uniform backoff, one exchange per access
        edca = contention.edca
        backoff = rng.integers(0, edca.cw_min + 1, ACCESS_SAMPLES)
        self.access_delays = np.sort(edca.aifs + backoff * edca.slot)
        self.mean_access = float(self.access_delays.mean())
        self.period = round_period(config)
        twt = config.twt
        windowed = twt.enabled and twt.wake_duration < twt.wake_interval
        self.window = twt.wake_duration if windowed else math.inf
        """Triggers are sent only this long after a wake window's start [s] (inf: no TWT)."""
        self._samples = samples
        self._entropy = int(rng.integers(0, 2**63 - 1))
        self._tables: dict[tuple[int, int], EpisodeRun] = {}

    def table(self, k: int, state: int = 0) -> EpisodeRun:
        """Episode outcomes of a frame among ``k`` (sorted by delay, dropped last)."""
        cached = self._tables.get((k, state))
        if cached is not None:
            return cached
        rng = np.random.default_rng(np.random.SeedSequence([self._entropy, k, state]))
        rows = math.ceil(self._samples / k)
        retry = self.config.contention.retry_limit
        if self.config.access.uplink_access == "uora":
            run = simulate_uora(
                k,
                self.airtime,
                self.access_delays,
                self.per[state],
                retry,
                self.period,
                rng,
                rows,
                self.window,
            )
        else:
            run = simulate_scheduled(
                k, self.airtime, self.access_delays, self.per[state], retry, rng, rows
            )
        table = run.select(np.lexsort((run.service, run.dropped)))
        self._tables[(k, state)] = table
        return table

    def draw(
        self,
        k: NDArray[np.int64],
        u: NDArray[np.float64],
        state: NDArray[np.int64],
        since: NDArray[np.float64],
    ) -> tuple[EpisodeRun, NDArray[np.float64]]:
        """Vectorised draw at quantiles ``u`` of each packet's (k, state) table.

        Returns the draws and each packet's wait for the next wake window when
        its Trigger would fall after the end of the current one
        (:func:`window_deferral`; ``since``: release after the window start [s]).
        """
        out = EpisodeRun(
            np.empty(k.shape),
            np.empty(k.shape, bool),
            np.empty(k.shape, np.int64),
            np.empty(k.shape),
            np.empty(k.shape),
        )
        deferral = np.zeros(k.shape)
        windowed = math.isfinite(self.window)
        combo = k * 2 + state
        # one sort, then contiguous groups: index arrays per (k, state), no full-size masks
        order = np.argsort(combo, kind="stable")
        grouped = combo[order]
        cuts = np.flatnonzero(grouped[1:] != grouped[:-1]) + 1
        for sel in np.split(order, cuts) if k.size else []:
            value = int(combo[sel[0]])
            table = self.table(value // 2, value % 2)
            idx = np.minimum((u[sel] * table.service.size).astype(np.int64), table.service.size - 1)
            drawn = table.select(idx)
            out.service[sel] = drawn.service
            out.dropped[sel] = drawn.dropped
            out.attempts[sel] = drawn.attempts
            out.phy[sel] = drawn.phy
            out.block_ack[sel] = drawn.block_ack
            if windowed:
                interval = self.config.twt.wake_interval
                deferral[sel] = window_deferral(drawn, since[sel], self.window, interval)
        return out, deferral


class OfdmaLatencyModel:
    """Vectorised sampler of the robot's latency under OFDMA (``access.mode: ofdma``)."""

    def __init__(
        self,
        config: LinkConfig,
        rng: np.random.Generator,
        contention: ContentionModel | None = None,
        table_samples: int = 4096,
    ) -> None:
        """``table_samples``: episode samples per (k, state) table (their noise ~ 1/sqrt)."""
        if config.access.mode != "ofdma":
            raise ValueError("OfdmaLatencyModel needs link.access.mode 'ofdma'")
        self.config = config
        self._rng = rng
        self.contention = ContentionModel.shared_or_new(config, rng, contention)
        self.tables = OfdmaTables(config, self.contention, rng, table_samples)
        self._burst = BurstProcess(config.burst, rng)
        self._law = law_config(config)
        self.frame_time = per_frame_time(self.tables.airtime, self.tables.mean_access)

    def sample_at(self, arrival_times: ArrayLike) -> OfdmaSamples:
        """Latency of packets handed to the MAC at ``arrival_times`` [s].

        (:meth:`.model.LatencyModel.sample` calls this in OFDMA mode, with its
        control timeline when no arrival times are given.)
        """
        config = self.config
        arrival = np.asarray(arrival_times, dtype=np.float64).ravel()
        n = arrival.size
        # the control timeline is in order: no sort and no inverse permutation then
        in_order = bool(np.all(arrival[1:] >= arrival[:-1]))
        order = np.arange(n) if in_order else np.argsort(arrival, kind="stable")
        sorted_arrival = arrival if in_order else arrival[order]
        wait = twt_wait(sorted_arrival, config.twt)
        since = wait.since_start
        extra = np.zeros(n)
        if config.access.uplink_access == "uora":
            extra = round_wait(sorted_arrival + wait.wait, self.tables.period, round_phase(config))
            since = np.zeros(n)
        k = stations_with_data(self.contention, self._law, since, self._rng.random(n))
        u, state = self._burst.sample(n)
        pick = self._rng.random(n)  # drawn either way: the stream does not depend on k
        exact = not n or int(k.max()) <= EXACT_CONTENDERS
        tabulated = k if exact else self.contention.tabulated_contenders(k, pick)
        # deferral: the Trigger would fall after the wake window (UORA: rounds are the windows)
        run, deferral = self.tables.draw(tabulated, u, state, since)
        release = sorted_arrival + wait.wait + extra
        # the station's MAC is busy until the BlockAck (or the failed exchange's end)
        busy = deferral + np.where(run.dropped, run.service, run.service + run.block_ack)
        queue = queue_delays(release, busy)
        imp = run.attempts * (config.channel.agc_settling_us * 1e-6)
        delay = queue + wait.wait + deferral + extra + run.service + imp
        parts = {
            "queue": queue,
            "twt": wait.wait + deferral,
            "backoff": extra + run.service - run.phy,
            "phy": run.phy,
            "impairment": imp,
        }
        inverse = None
        if not in_order:
            inverse = np.empty_like(order)
            inverse[order] = np.arange(n)
        d = run.dropped
        any_dropped = bool(d.any())

        def back(values: NDArray[Any]) -> NDArray[Any]:
            return values if inverse is None else values[inverse]

        def nan_where_dropped(values: NDArray[np.floating[Any]]) -> NDArray[np.float64]:
            result: NDArray[np.float64] = back(
                np.where(d, np.nan, values) if any_dropped else values
            )
            return result

        block_ack = nan_where_dropped(run.block_ack)
        return OfdmaSamples(
            arrival,
            nan_where_dropped(delay),
            back(d),
            {name: nan_where_dropped(value) for name, value in parts.items()},
            back(k),
            back(run.attempts),
            block_ack,
            block_ack=block_ack,
        )


__all__ = [
    "EpisodeRun",
    "OfdmaLatencyModel",
    "OfdmaSamples",
    "OfdmaTables",
    "law_config",
    "per_frame_time",
    "round_period",
    "round_phase",
    "round_wait",
    "simulate_scheduled",
    "simulate_uora",
    "stations_with_data",
    "window_deferral",
]
