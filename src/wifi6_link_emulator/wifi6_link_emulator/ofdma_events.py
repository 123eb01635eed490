"""Event-driven OFDMA link: each packet's episode stepped Trigger by Trigger (real arrival times).

The same process as :mod:`.ofdma` (which draws it from tables built by
vectorised simulators); here every Trigger of the episode is an event: the
AP's channel access, the :class:`~.mu_scheduler.RoundRobinScheduler`'s
allocation (or the stations' :class:`~.mu_scheduler.UoraStation` backoff on
the random-access RUs), each station's attempt on its RU, the BlockAck. State
kept between calls as :class:`~.scheduler.LinkScheduler`: the station's own
queue (``busy_until``, until the BlockAck of its previous frame) and the burst
model. With the Geometric(p) burst model a packet inside a burst (same
quantile ``u``) and with the same number of frames replays the previous
packet's episode (the table path reuses the quantile instead).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from wifi6_link_emulator.burst import BurstProcess
from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.contention import SINCE_STEP, ContentionModel
from wifi6_link_emulator.draws import UniformBlocks
from wifi6_link_emulator.model import COMPONENTS
from wifi6_link_emulator.mu_scheduler import OfdmaAirtime, RoundRobinScheduler, UoraStation
from wifi6_link_emulator.ofdma import (
    MAX_UORA_ROUNDS,
    OfdmaTables,
    law_config,
    round_phase,
)
from wifi6_link_emulator.scheduler import PacketOutcome
from wifi6_link_emulator.tables import DelayTable
from wifi6_link_emulator.twt import WINDOW_EDGE_TOLERANCE, twt_wait_scalar


@dataclass(frozen=True)
class Episode:
    """The robot's frame in one episode, times from its release [s]."""

    service: float
    """To delivery (end of its data PPDU), or to the end of its last attempt if dropped."""
    dropped: bool
    attempts: int
    phy: float
    """Exchange start to delivery of the serving exchange."""
    block_ack: float
    """Delivery to the end of the BlockAck."""
    deferral: float = 0.0
    """Part of ``service`` spent waiting for the next wake window (Triggers only inside one)."""


@dataclass(frozen=True)
class OfdmaOutcome(PacketOutcome):
    """:class:`~.scheduler.PacketOutcome` plus the sender's view (``ack`` is the BlockAck's)."""

    block_ack: float = math.nan
    """Delivery to the end of the BlockAck acknowledging the frame [s] (NaN if dropped)."""


def scheduled_episode(
    k: int,
    robot: int,
    air: OfdmaAirtime,
    access: list[float],
    per: float,
    retry_limit: int,
    uniform: Callable[[], float],
    since: float = math.inf,
    window: tuple[float, float] | None = None,
) -> Episode:
    """The robot's frame (ring position ``robot``) among ``k`` frames served by round robin.

    ``window`` = (wake duration, wake interval) [s]: the AP sends a Trigger only
    inside a wake window; the frames were released ``since`` [s] after a
    window's start (inf: no TWT).
    """
    scheduler = RoundRobinScheduler(k, air.config.access.max_users, air.config.access.ru_tones)
    pending = set(range(k))
    attempts = [0] * k
    t = 0.0
    deferral = 0.0
    n_access = len(access)
    windowed = window is not None and math.isfinite(since)
    duration, interval = window if window is not None else (math.inf, math.inf)
    while True:
        allocation = scheduler.next_trigger(pending)
        assert allocation is not None  # the robot's frame is pending
        ex = air.exchange(len(allocation.stations))
        delay = access[min(int(uniform() * n_access), n_access - 1)]
        if windowed:
            position = math.fmod(since + t, interval)
            if position + delay >= duration:  # after the window: wait for the next one
                deferral += interval - position
                t += interval - position
        start = t + delay
        for station in allocation.stations:
            attempts[station] += 1
            ok = uniform() >= per
            if ok or attempts[station] >= retry_limit:
                pending.discard(station)
            if station == robot:
                if ok:
                    gap = ex.exchange - ex.delivery
                    return Episode(
                        start + ex.delivery, False, attempts[station], ex.delivery, gap, deferral
                    )
                if attempts[station] >= retry_limit:
                    end = start + ex.exchange
                    return Episode(end, True, attempts[station], ex.delivery, 0.0, deferral)
        t = start + ex.exchange


def uora_episode(
    k: int,
    robot: int,
    air: OfdmaAirtime,
    access: list[float],
    per: float,
    retry_limit: int,
    period: float,
    uniform: Callable[[], float],
    window: float = math.inf,
) -> Episode:
    """The robot's frame (station ``robot``) among ``k`` stations on random-access RUs.

    Rounds every ``period`` [s] of at most ``uora_triggers`` Triggers, each sent
    less than ``window`` [s] after the round's start.
    """
    cfg = air.config.access
    n_ra, per_round = cfg.max_users, cfg.uora_triggers
    ex = air.random_access
    stations = [UoraStation(cfg.ocw_min, cfg.ocw_max, uniform) for _ in range(k)]
    pending = set(range(k))
    attempts = [0] * k
    n_access = len(access)
    t = 0.0
    round_start = 0.0
    in_round = 0
    for _ in range(MAX_UORA_ROUNDS * per_round):
        delay = access[min(int(uniform() * n_access), n_access - 1)]
        if in_round >= per_round or t + delay - round_start >= window:  # the next round
            round_start += max(1.0, math.ceil((t - round_start) / period - 1e-9)) * period
            t = round_start
            in_round = 0
        in_round += 1
        start = t + delay
        chosen: dict[int, int] = {}
        for station in sorted(pending):
            ru = stations[station].on_trigger(n_ra)
            if ru is not None:
                chosen[station] = ru
        users: dict[int, int] = {}
        for ru in chosen.values():
            users[ru] = users.get(ru, 0) + 1
        for station, ru in chosen.items():
            attempts[station] += 1
            ok = users[ru] == 1 and uniform() >= per
            if ok:
                pending.discard(station)
                stations[station].on_success()
            elif attempts[station] >= retry_limit:
                pending.discard(station)
            else:
                stations[station].on_failure()
            if station == robot and station not in pending:
                end = ex.delivery if ok else ex.exchange
                gap = ex.exchange - ex.delivery
                return Episode(start + end, not ok, attempts[station], ex.delivery, gap)
        t = start + ex.exchange
    return Episode(t, True, attempts[robot], ex.delivery, 0.0)


class OfdmaScheduler:
    """Stateful per-packet OFDMA link driven by real arrival times [s] (``access.mode: ofdma``)."""

    def __init__(
        self,
        config: LinkConfig,
        rng: np.random.Generator,
        contention: ContentionModel | None = None,
    ) -> None:
        if config.access.mode != "ofdma":
            raise ValueError("OfdmaScheduler needs link.access.mode 'ofdma'")
        self.config = config
        self.contention = ContentionModel.shared_or_new(config, rng, contention)
        self.tables = OfdmaTables(config, self.contention, rng)
        self._access = self.tables.access_delays.tolist()
        self._burst = BurstProcess(config.burst, rng)
        self._uniform = UniformBlocks(rng).next
        self._law = law_config(config).twt
        self._k_tables: dict[float, DelayTable] = {}
        self._busy_until = -math.inf
        self._agc = config.channel.agc_settling_us * 1e-6
        self._uora = config.access.uplink_access == "uora"
        self._phase = round_phase(config)
        self._last: tuple[float, int, int, float, Episode] | None = None

    @property
    def busy_until(self) -> float:
        """Time at which the station's MAC is free again [s]."""
        return float(self._busy_until)

    def reset(self) -> None:
        """Forget the queue (a new run on a new clock)."""
        self._busy_until = -math.inf
        self._last = None

    def _stations_with_data(self, since: float, u: float) -> int:
        """Scalar :func:`.ofdma.stations_with_data`: from the BSS access table of ``since``."""
        key = round(since / SINCE_STEP) if math.isfinite(since) else -1.0
        table = self._k_tables.get(key)
        if table is None:
            table = self.contention.access_table(self._law, since, 0)
            self._k_tables[key] = table
        return table.at_access(u)[4]

    def _episode(self, k: int, u: float, state: int, since: float) -> Episode:
        last = self._last
        if (
            self.config.burst.model == "geometric"
            and last is not None
            and last[:4]
            == (
                u,
                k,
                state,
                since,
            )
        ):
            return last[4]
        tables, uniform = self.tables, self._uniform
        robot = min(int(uniform() * k), k - 1)
        retry = self.config.contention.retry_limit
        per = tables.per[state]
        air, access = tables.airtime, self._access
        if self._uora:
            episode = uora_episode(
                k, robot, air, access, per, retry, tables.period, uniform, tables.window
            )
        else:
            window = (tables.window, self.config.twt.wake_interval)
            episode = scheduled_episode(
                k,
                robot,
                air,
                access,
                per,
                retry,
                uniform,
                since,
                window if math.isfinite(tables.window) else None,
            )
        self._last = (u, k, state, since, episode)
        return episode

    def transmit(self, arrival_time: float) -> OfdmaOutcome:
        """Send a packet handed to the MAC at ``arrival_time`` [s] (the link's clock)."""
        if not self.config.enabled:
            return OfdmaOutcome(True, 0.0, dict.fromkeys(COMPONENTS, 0.0), 1, 0, 0.0, 0.0)
        arrival = float(arrival_time)
        twt, since = twt_wait_scalar(arrival, self.config.twt)
        extra = 0.0
        if self._uora:
            period = self.tables.period
            offset = math.fmod(arrival + twt - self._phase, period) % period
            extra = period - offset if offset > WINDOW_EDGE_TOLERANCE else 0.0
            extra = 0.0 if extra < WINDOW_EDGE_TOLERANCE else extra
            since = 0.0
        release = arrival + twt + extra
        queue = max(0.0, self._busy_until - release)
        uniform = self._uniform
        k = self._stations_with_data(since, uniform())
        u, state = self._burst.step(uniform)
        ep = self._episode(k, u, state, since)
        self._busy_until = release + queue + ep.service + (0.0 if ep.dropped else ep.block_ack)
        if ep.dropped:
            nan = math.nan
            return OfdmaOutcome(
                False, nan, dict.fromkeys(COMPONENTS, nan), k, ep.attempts, nan, nan
            )
        imp = ep.attempts * self._agc
        parts = {
            "queue": queue,
            "twt": twt + ep.deferral,
            "backoff": extra + ep.service - ep.deferral - ep.phy,
            "phy": ep.phy,
            "impairment": imp,
        }
        delay = queue + twt + extra + ep.service + imp
        return OfdmaOutcome(True, delay, parts, k, ep.attempts, ep.block_ack, ep.block_ack)
