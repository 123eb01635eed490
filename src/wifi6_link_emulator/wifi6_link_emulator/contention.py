"""EDCA/DCF contention: a vectorised slotted simulator, Bianchi's fixed point, delay tables.

Simulator semantics (one row = one independent contention episode, one column
= one station): every station waits AIFS after the medium goes idle and counts
down its backoff counter (uniform in [0, CW_i], CW_i = min((CWmin+1) 2^i - 1,
CWmax) after i failures); the stations whose counter reaches 0 transmit. One
transmitter: success unless the frame is in error (PER), channel busy for the
exchange (PPDU + SIFS + ACK). Several: a collision, busy for the PPDU + ACK
timeout. A failed station doubles its CW and redraws; after ``retry_limit``
attempts the frame is dropped. Stations that did not transmit freeze and, at
the AIFS slot boundary after the busy medium, decrement once (the EDCA
slot-boundary rule, which is also the slot model of Bianchi's Markov chain).

Modes: *episode* (each station has one frame, all start together: the wake
window start of a shared TWT schedule, or a lone arrival) and *saturated*
(every station always has a frame; used against Bianchi).

A :class:`ContentionModel` keeps, per number of contenders k and channel state,
a table of access delays sorted ascending; samplers index it with a uniform
``u`` (so burst models can correlate the draws).
"""

from __future__ import annotations

import math
from bisect import bisect_left
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from wifi6_link_emulator.analytic import bianchi_fixed_point
from wifi6_link_emulator.channel import packet_error_rate
from wifi6_link_emulator.config import ContentionConfig, LinkConfig, TwtConfig
from wifi6_link_emulator.episodes import simulate_episodes
from wifi6_link_emulator.phy import Airtime, airtime, psdu_bytes
from wifi6_link_emulator.table_store import (
    AccessJob,
    TableStats,
    TableStore,
    build_access_table,
    obtain_table,
)
from wifi6_link_emulator.tables import DelayTable
from wifi_nmpc_common.validation import require_int, require_range

_FINISHED = 2**62  # counter of a station without a frame
EXACT_CONTENDERS = 16  # a table per k up to this; above, a grid k/8 apart (mixed)
SINCE_STEP = 1e-4  # release instants after an SP start share a table on this grid [s]


@dataclass(frozen=True)
class EdcaParameters:
    """Channel-access parameters of one access category (or the custom range)."""

    aifsn: int
    cw_min: int
    cw_max: int
    slot: float
    """[s]"""
    sifs: float
    """[s]"""

    def __post_init__(self) -> None:
        require_int("edca.aifsn", self.aifsn, 1, 15)
        require_int("edca.cw_min", self.cw_min, 0, 32767)
        require_int("edca.cw_max", self.cw_max, self.cw_min, 32767)
        require_range("edca.slot", self.slot, 0.0, 1e-3, low_open=True)
        require_range("edca.sifs", self.sifs, 0.0, 1e-3, low_open=True)

    @property
    def aifs(self) -> float:
        """AIFS = SIFS + AIFSN x slot [s] (AIFSN 2: DIFS)."""
        return self.sifs + self.aifsn * self.slot

    def contention_windows(self, stages: int) -> NDArray[np.int64]:
        """CW of backoff stage 0..stages-1: min((CWmin + 1) 2^i - 1, CWmax)."""
        i = np.minimum(np.arange(stages), 30)
        windows: NDArray[np.int64] = np.minimum((self.cw_min + 1) * 2**i - 1, self.cw_max)
        return windows.astype(np.int64)

    @classmethod
    def from_config(cls, contention: ContentionConfig, air: Airtime) -> EdcaParameters:
        """Parameters of ``contention`` with the PHY's slot and SIFS."""
        return cls(contention.aifsn, contention.cw_min, contention.cw_max, air.slot, air.sifs)


@dataclass(frozen=True)
class ContentionRun:
    """Outcome of :func:`simulate_contention`."""

    service: NDArray[np.float64]
    """Per frame: time from contention start (head of line) to the end of its last attempt [s]."""
    dropped: NDArray[np.bool_]
    attempts: NDArray[np.int64]
    n_attempts: int
    """Transmission attempts counted (saturated: after the warm-up)."""
    n_collided: int
    """Attempts that collided with another station's."""

    @property
    def collision_probability(self) -> float:
        """Conditional collision probability of an attempt (Bianchi's p)."""
        return self.n_collided / self.n_attempts if self.n_attempts else float("nan")


def simulate_contention(
    n_stations: int,
    edca: EdcaParameters,
    success_time: float,
    failure_time: float,
    per: float,
    retry_limit: int,
    rng: np.random.Generator,
    n_rows: int,
    saturated: bool = False,
    n_rounds: int = 0,
    warm_up_rounds: int = 0,
    round_stepper: bool = False,
) -> ContentionRun:
    """Simulate ``n_rows`` independent contention episodes of ``n_stations`` (vectorised).

    ``success_time``/``failure_time``: busy time of a successful / failed attempt [s].
    Saturated mode runs ``n_rounds`` transmission events per row and records
    frames finishing after ``warm_up_rounds``.

    Episodes are simulated by attempt clocks (:func:`_simulate_episodes`, a
    few vectorised passes); the saturated mode, and episodes with
    ``round_stepper``, step through the transmission events one round at a
    time (below). Both give the same process (tested against each other);
    their random draws differ.
    """
    require_int("n_stations", n_stations, 1, 4096)
    require_range("success_time", success_time, 0.0, 1.0, low_open=True)
    require_range("failure_time", failure_time, 0.0, 1.0, low_open=True)
    require_range("per", per, 0.0, 1.0)
    require_int("retry_limit", retry_limit, 1, 1_000_000)
    require_int("n_rows", n_rows, 1, 10_000_000)
    if saturated:
        require_int("n_rounds", n_rounds, 1, 100_000_000)
        require_int("warm_up_rounds", warm_up_rounds, 0, n_rounds - 1)
    if not saturated and not round_stepper:
        return simulate_episodes(
            n_stations, edca, success_time, failure_time, per, retry_limit, rng, n_rows
        )
    # the round stepper: one vectorised step per transmission event of every row
    R, K = n_rows, n_stations
    # number of backoff values per stage (beyond 30 doublings every CW is capped)
    windows = edca.contention_windows(min(max(retry_limit, 1), 32)) + 1
    last_stage = windows.size - 1
    stage = np.zeros((R, K), dtype=np.int64)
    # a finished station's counter is the sentinel: it never reaches 0 again
    counter = rng.integers(0, windows[0], size=(R, K))
    hol = np.zeros((R, K))
    attempts = np.zeros((R, K), dtype=np.int64)
    t = np.zeros(R)
    services: list[NDArray[np.float64]] = []
    drops: list[NDArray[np.bool_]] = []
    tries: list[NDArray[np.int64]] = []
    n_attempts = 0
    n_collided = 0
    rounds = 0
    # saturated: frames reaching the head of the line during the counted rounds are
    # followed to their end, however long they take (no truncated tail or drops)
    counted = np.zeros((R, K), dtype=bool)
    while t.size and (not saturated or rounds < n_rounds or counted.any()):
        idle_slots = counter.min(axis=1)
        if not saturated:
            live = idle_slots < _FINISHED // 2
            if not live.all():  # drop the rows whose episode is over
                if not live.any():
                    break
                # (hol is only read in saturated mode)
                counter, stage, attempts = counter[live], stage[live], attempts[live]
                t, idle_slots = t[live], idle_slots[live]
        t += edca.aifs + idle_slots * edca.slot
        # count down to the first transmission, and the frozen stations' decrement at
        # the AIFS slot boundary after the busy medium, at once: the transmitters
        # (at -1 now) are all redrawn or finished below
        counter -= idle_slots[:, None] + 1
        tx = counter == -1
        n_tx = tx.sum(axis=1)
        ok = (n_tx == 1) & (rng.random(t.size) >= per)
        t_end = t + np.where(ok, success_time, failure_time)
        attempts += tx
        counting = warm_up_rounds <= rounds < n_rounds if saturated else True
        if counting:
            n_attempts += int(n_tx.sum())
            n_collided += int(n_tx[n_tx > 1].sum())
        failed = tx & ~ok[:, None]
        finished = tx & (ok[:, None] | (attempts >= retry_limit))
        stage += failed
        any_finished = bool(finished.any())
        record = finished & counted if saturated else finished
        if record.any():
            flat = np.flatnonzero(record)  # row-major, as np.nonzero
            rows = flat // finished.shape[1]
            services.append(t_end[rows] - hol.ravel()[flat] if saturated else t_end[rows])
            drops.append(failed.ravel()[flat])
            tries.append(attempts.ravel()[flat])
        if any_finished and saturated:
            counted[finished] = rounds + 1 < n_rounds and rounds >= warm_up_rounds
            hol[finished] = np.broadcast_to(t_end[:, None], finished.shape)[finished]
            stage[finished] = 0
            attempts[finished] = 0
        redraw = tx if saturated else tx & ~finished
        if saturated or redraw.any():
            high = windows[np.minimum(stage[redraw], last_stage)]
            counter[redraw] = rng.integers(0, high)
        if any_finished and not saturated:
            counter[finished] = _FINISHED
        t = t_end
        rounds += 1
    if services:
        service = np.concatenate(services)
        dropped = np.concatenate(drops)
        attempt_counts = np.concatenate(tries)
    else:
        service, dropped, attempt_counts = np.zeros(0), np.zeros(0, bool), np.zeros(0, np.int64)
    return ContentionRun(service, dropped, attempt_counts, n_attempts, n_collided)


class ContentionModel:
    """Access-delay distributions of a link configuration, built lazily and cached.

    ``table(k, state)`` is the delay of a frame contending with ``k - 1`` other
    stations that all start together (or, with saturated other traffic, the
    saturated service time of ``n_stations``); ``state`` 1 is the bad state of
    the Gilbert-Elliott channel. Sharing one model between configurations that
    differ only in TWT/traffic settings reuses the tables. ``store``: access
    tables are looked up there first and kept there (:mod:`.table_store`).
    """

    def __init__(
        self,
        config: LinkConfig,
        rng: np.random.Generator,
        samples_per_table: int = 4096,
        store: TableStore | None = None,
    ) -> None:
        self.config, self.store, self.stats = config, store, TableStats()
        self.airtime = airtime(config.phy)
        self.edca = EdcaParameters.from_config(config.contention, self.airtime)
        self._samples = samples_per_table
        frame = psdu_bytes(config.phy.payload_bytes, config.phy.mac_header_bytes)
        per_good = packet_error_rate(config.channel, config.phy, frame, rng)
        per_bad = per_good
        if config.burst.model == "gilbert_elliott":
            per_bad = packet_error_rate(
                config.channel, config.phy, frame, rng, snr_offset_db=config.burst.bad_snr_drop_db
            )
        self.per = (per_good, per_bad)
        # each table draws from its own stream derived from (entropy, k, state), so
        # a table's content never depends on which tables were built before it
        self._table_entropy = int(rng.integers(0, 2**63 - 1))
        self._tables: dict[tuple[int, int], DelayTable] = {}
        self._access: dict[tuple[object, ...], DelayTable] = {}
        grid = [EXACT_CONTENDERS]
        while grid[-1] < 8 * config.contention.n_stations:
            grid.append(grid[-1] + max(2, round(grid[-1] / 8)))
        self._grid = np.array(grid, dtype=np.int64)
        self._grid_list = grid

    @staticmethod
    def key_of(config: LinkConfig) -> tuple[object, ...]:
        """What the tables depend on (configs with equal keys may share a model)."""
        c = config
        # the AP's TXOPs as MU exchanges (``access.trigger: txop``) change the BSS itself
        mu = c.access if c.access.txop_triggers else None
        return (c.phy, c.contention, c.channel, c.burst.model, c.burst.bad_snr_drop_db, mu)

    @classmethod
    def shared_or_new(
        cls, config: LinkConfig, rng: np.random.Generator, shared: ContentionModel | None
    ) -> ContentionModel:
        """``shared`` if it was built for ``config``'s tables, else a new model from ``rng``."""
        if shared is None:
            return cls(config, rng)
        if cls.key_of(shared.config) != cls.key_of(config):
            raise ValueError("contention model was built for another PHY/contention/channel")
        return shared

    def single_access_time(self) -> float:
        """Mean access delay of a lone frame without errors: AIFS + CWmin/2 slots + exchange [s]."""
        return self.edca.aifs + 0.5 * self.edca.cw_min * self.edca.slot + self.airtime.exchange

    @property
    def table_count(self) -> int:
        """Tables built so far."""
        return len(self._tables) + len(self._access)

    def access_key(self, twt: TwtConfig, since: float, state: int) -> tuple[object, ...]:
        """Cache key of :meth:`access_table`: what the robot's access law depends on."""
        if not math.isfinite(since):
            return ("steady", state)
        stations = twt.stations_per_sp(self.config.contention.n_stations)
        doze = round(twt.wake_interval - twt.wake_duration, 9)
        step = round(since / SINCE_STEP) * SINCE_STEP
        return ("window", stations, doze, round(twt.wake_duration, 9), round(step, 9), state)

    def access_table(self, twt: TwtConfig, since: float, state: int = 0) -> DelayTable:
        """Access law of the robot's frame, from the packet-level BSS simulation (:mod:`.bss`).

        ``since`` inf: no TWT, the frame arrives at a random instant of the
        stationary BSS; finite: released ``since`` [s] after the start of an SP
        of ``twt`` (0: buffered during the doze; rounded to ``SINCE_STEP``).
        Built on first use, from its own stream (the cache key's), or loaded from ``store``.
        """
        key = self.access_key(twt, since, state)
        cached = self._access.get(key)
        if cached is None:
            job = self.access_job(key)
            cached = obtain_table(job, self.key_of(self.config), self.store, self.stats)
            self._access[key] = cached
        return cached

    def access_job(self, key: tuple[object, ...]) -> AccessJob:
        """The arguments of :func:`build_access_table` for the table of ``key``."""
        state = int(key[-1])  # type: ignore[call-overload]
        return (self.config, self.edca, self.per[state], self._samples, self._table_entropy, key)

    def missing_access_keys(
        self, requests: Iterable[tuple[TwtConfig, float, int]]
    ) -> list[tuple[object, ...]]:
        """Keys of the (twt, since, state) ``requests`` whose tables are not built yet."""
        keys = dict.fromkeys(self.access_key(*request) for request in requests)
        return [key for key in keys if key not in self._access]

    def adopt_access_table(self, key: tuple[object, ...], table: DelayTable) -> None:
        """Keep ``table``, built elsewhere by :func:`build_access_table` for ``key``."""
        self._access[key] = table

    def draw_access(
        self,
        twt: TwtConfig,
        since: NDArray[np.float64],
        u: NDArray[np.float64],
        state: NDArray[np.int64],
    ) -> tuple[
        NDArray[np.float64],
        NDArray[np.float64],
        NDArray[np.bool_],
        NDArray[np.int64],
        NDArray[np.int64],
    ]:
        """Vectorised (service, sender, dropped, attempts, contenders) of each packet."""
        n = since.shape[0]
        finite = np.isfinite(since)
        if finite.all():
            step = np.rint(since * (1.0 / SINCE_STEP)).astype(np.int64)
        else:
            step = np.where(finite, np.rint(np.where(finite, since, 0.0) / SINCE_STEP), -1.0)
            step = step.astype(np.int64)
        combo = step * 2 + state
        if n and combo.min() == combo.max():  # one context (the usual case): no selection
            return self.access_table(twt, float(since[0]), int(state[0])).lookup_access(u)
        service, sender = np.empty(n), np.empty(n)
        dropped = np.empty(n, dtype=bool)
        attempts, contenders = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
        for value in np.unique(combo):
            sel = combo == value
            first = int(np.argmax(sel))
            table = self.access_table(twt, float(since[first]), int(state[first]))
            out = table.lookup_access(u[sel])
            service[sel], sender[sel], dropped[sel], attempts[sel], contenders[sel] = out
        return service, sender, dropped, attempts, contenders

    def table(self, k: int, state: int = 0) -> DelayTable:
        """Delay table for ``k`` contenders in channel ``state`` (built on first use)."""
        saturated = self.config.contention.other_traffic == "saturated"
        if saturated:
            k = self.config.contention.n_stations
        key = (k, state)
        cached = self._tables.get(key)
        if cached is not None:
            return cached
        air = self.airtime
        rng = np.random.default_rng(np.random.SeedSequence([self._table_entropy, k, state]))
        # saturated: 64 long rows of transmission events after a warm-up;
        # episodes: every station of a row gives one sample
        warm_up = 4 * k if saturated else 0
        rows = 64 if saturated else math.ceil(self._samples / k)
        run = simulate_contention(
            k,
            self.edca,
            air.exchange,
            air.failed_exchange,
            self.per[state],
            self.config.contention.retry_limit,
            rng,
            rows,
            saturated=saturated,
            n_rounds=math.ceil(self._samples / rows) + warm_up,
            warm_up_rounds=warm_up,
        )
        order = np.lexsort((run.service, run.dropped))
        table = DelayTable(run.service[order], run.dropped[order], run.attempts[order])
        self._tables[key] = table
        return table

    def tabulated_contenders(
        self, k: NDArray[np.int64], pick: NDArray[np.float64]
    ) -> NDArray[np.int64]:
        """The table each frame is drawn from: ``k`` itself up to ``EXACT_CONTENDERS``.

        Above, tables exist on a grid spaced about k/8 apart; a frame with k
        between grid points a < k < b uses b with probability (k - a)/(b - a)
        (``pick`` uniform in [0, 1)), so the mean number of contenders is kept
        while far fewer tables are built.
        """
        grid = self._grid
        hi = np.minimum(np.searchsorted(grid, k), grid.size - 1)
        lo = np.maximum(hi - 1, 0)
        span = np.maximum(grid[hi] - grid[lo], 1)
        weight = np.where(grid[hi] == k, 1.0, (k - grid[lo]) / span)
        chosen = np.where(pick < weight, grid[hi], grid[lo])
        return np.where(k <= EXACT_CONTENDERS, k, chosen).astype(np.int64)

    def tabulated_contender(self, k: int, pick: Callable[[], float]) -> int:
        """Scalar :meth:`tabulated_contenders` for one frame (the scheduler's path).

        ``pick`` gives a uniform on [0, 1); it is called only where the choice
        between two grid tables is random.
        """
        if k <= EXACT_CONTENDERS:
            return k
        grid = self._grid_list
        hi = min(bisect_left(grid, k), len(grid) - 1)
        if grid[hi] == k:
            return k
        lo = max(hi - 1, 0)
        span = max(grid[hi] - grid[lo], 1)
        return grid[hi] if pick() < (k - grid[lo]) / span else grid[lo]

    def draw(
        self,
        k: NDArray[np.int64],
        u: NDArray[np.float64],
        state: NDArray[np.int64],
        pick: NDArray[np.float64] | None = None,
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.int64]]:
        """Vectorised draw of (service [s], dropped, attempts) for each packet.

        ``u``: quantile in the table; ``pick``: uniforms for
        :meth:`tabulated_contenders` (None: exact tables for every k).
        """
        if pick is not None:
            k = self.tabulated_contenders(k, pick)
        service = np.empty(k.shape)
        dropped = np.empty(k.shape, dtype=bool)
        attempts = np.empty(k.shape, dtype=np.int64)
        combo = k * 2 + state
        for value in np.unique(combo):
            sel = combo == value
            s, d, a = self.table(int(value) // 2, int(value) % 2).lookup(u[sel])
            service[sel], dropped[sel], attempts[sel] = s, d, a
        return service, dropped, attempts


__all__ = [
    "ContentionModel",
    "ContentionRun",
    "DelayTable",
    "EdcaParameters",
    "bianchi_fixed_point",
    "build_access_table",
    "simulate_contention",
]
