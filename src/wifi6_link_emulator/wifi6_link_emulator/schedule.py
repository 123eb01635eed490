"""Link changes mid-run: a schedule of link configurations and a link that follows it.

Scenario key ``link_changes`` (a list, in increasing time)::

    link_changes:
      - {at: 10.0, link: {twt: {wake_interval: 0.19}}}        # [s] on the link's clock
      - {at: 15.0, link: {contention: {n_stations: 32}}}

Each entry's ``link`` holds overrides merged into the configuration in force before
it (:meth:`LinkConfig.updated`), validated as a whole. :class:`ScheduledLink` sends
each packet with the configuration in force at its arrival: segment 0 (before the
first change) is exactly :class:`LinkScheduler` on the rollout's stream, so a
schedule without changes gives the same outcomes bit for bit; segment ``i >= 1``
has its own scheduler on ``child_rng(seed, "rollout", r, link_name, "segment", i)``
and the contention tables of its configuration. At a change the new segment starts
with an empty MAC queue and a fresh burst state (the old segment's frame in
service, if any, is not carried over; with control traffic it is at most one frame).

:meth:`ScheduledLink.renegotiate` adds a change during the run: the TWT schedule a
station asks for when it renegotiates its agreement (the controller's TWT advice,
``monitor.apply_advice``), taking effect at the given time.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.contention import ContentionModel
from wifi6_link_emulator.scheduler import LinkScheduler, PacketOutcome
from wifi6_link_emulator.streams import contention_tables, rollout_link_rng
from wifi6_link_emulator.table_store import TableStore
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.monitor_wire import MONITOR_STATUS_NAME, monitor_advice
from wifi_nmpc_common.rng import child_rng
from wifi_nmpc_common.validation import reject_unknown_keys, require_mapping, require_range
from wifi_nmpc_common.wire import NS


@dataclass(frozen=True)
class LinkChange:
    """From ``at`` [s] on, the link runs ``config`` (``overrides`` as written)."""

    at: float
    overrides: Mapping[str, Any]
    config: LinkConfig

    def to_dict(self) -> dict[str, Any]:
        """The scenario entry ``{at, link}``."""
        return {"at": self.at, "link": dict(self.overrides)}


@dataclass(frozen=True)
class LinkSchedule:
    """The base configuration and its changes, in time order."""

    base: LinkConfig
    changes: tuple[LinkChange, ...] = ()

    @classmethod
    def from_list(
        cls, base: LinkConfig, data: Sequence[Any] | None, field: str = "link_changes"
    ) -> LinkSchedule:
        """Validate the ``link_changes`` entries against ``base``.

        Raises:
            ConfigError: an entry is malformed, its time is not after the previous one
                (or negative), or its overrides give an invalid link (names the entry).
        """
        if data is None:
            return cls(base)
        if isinstance(data, (str, bytes, Mapping)) or not isinstance(data, Sequence):
            raise ConfigError(field, "must be a list of {at: [s], link: {...}} entries")
        changes: list[LinkChange] = []
        current, previous = base, -1.0
        for index, entry in enumerate(data):
            where = f"{field}[{index}]"
            mapping = require_mapping(where, entry)
            reject_unknown_keys(where, mapping, ("at", "link"))
            if "at" not in mapping or "link" not in mapping:
                raise ConfigError(where, "needs 'at' [s] and 'link' (overrides)")
            at = require_range(f"{where}.at", mapping["at"], 0.0)
            if at <= previous:
                raise ConfigError(
                    f"{where}.at", f"must be in ({previous:g}, inf) (after the previous change)"
                )
            overrides = require_mapping(f"{where}.link", mapping["link"])
            try:
                current = current.updated(overrides)
            except ConfigError as error:
                field_name = error.field.removeprefix("link.")
                raise ConfigError(f"{where}.link.{field_name}", str(error)) from error
            changes.append(LinkChange(at, dict(overrides), current))
            previous = at
        return cls(base, tuple(changes))

    def to_list(self) -> list[dict[str, Any]]:
        """The ``link_changes`` entries."""
        return [change.to_dict() for change in self.changes]

    @property
    def configs(self) -> tuple[LinkConfig, ...]:
        """The configuration of every segment, segment 0 first."""
        return (self.base, *(change.config for change in self.changes))

    @property
    def enabled(self) -> bool:
        """Some segment is a real (not ideal) link."""
        return any(config.enabled for config in self.configs)

    def segment(self, time: float) -> int:
        """Index of the segment in force at ``time`` [s]."""
        index = 0
        for i, change in enumerate(self.changes, start=1):
            if time >= change.at:
                index = i
        return index

    def config_at(self, time: float) -> LinkConfig:
        """The configuration in force at ``time`` [s]."""
        return self.configs[self.segment(time)]


class ScheduledLink:
    """A :class:`LinkScheduler` per segment; each packet goes through its arrival's segment.

    Args:
        schedule: configurations and change times.
        seed: the scenario seed; rollout: the rollout index; link_name: the stream name.
        contention: the base configuration's tables (built if None); the other
            segments build theirs from :func:`contention_tables`.
    """

    def __init__(
        self,
        schedule: LinkSchedule,
        seed: int,
        rollout: int,
        contention: ContentionModel | None = None,
        link_name: str = "link",
    ) -> None:
        self.schedule = schedule
        self._seed = seed
        self._rollout = rollout
        self._link_name = link_name
        base_tables = contention or contention_tables(schedule.base, seed)
        self._schedulers: dict[int, LinkScheduler] = {
            0: LinkScheduler(schedule.base, rollout_link_rng(seed, rollout, link_name), base_tables)
        }
        # tables by PHY/contention/channel: a change of the TWT schedule keeps them
        self._tables = {ContentionModel.key_of(schedule.base): base_tables}
        self.renegotiations: list[LinkChange] = []
        """Changes made in the run (:meth:`renegotiate`), after the schedule's own."""

    def segment(self, time: float) -> int:
        """Index of the segment in force at ``time`` [s] (the renegotiated ones count too)."""
        index = self.schedule.segment(time)
        for i, change in enumerate(self.renegotiations, start=len(self.schedule.changes) + 1):
            if time >= change.at:
                index = i
        return index

    def config_at(self, time: float) -> LinkConfig:
        """The configuration in force at ``time`` [s]."""
        configs = self.schedule.configs + tuple(c.config for c in self.renegotiations)
        return configs[self.segment(time)]

    def scheduler(self, segment: int) -> LinkScheduler:
        """The scheduler of ``segment`` (built on first use)."""
        if segment not in self._schedulers:
            configs = self.schedule.configs + tuple(c.config for c in self.renegotiations)
            config = configs[segment]
            rng = child_rng(
                self._seed, "rollout", self._rollout, self._link_name, "segment", segment
            )
            key = ContentionModel.key_of(config)
            if key not in self._tables:
                self._tables[key] = contention_tables(config, self._seed)
            self._schedulers[segment] = LinkScheduler(config, rng, self._tables[key])
        return self._schedulers[segment]

    def renegotiate(
        self, at: float, interval: float, wake_time: float, duration: float, tolerance: float
    ) -> bool:
        """From ``at`` [s] on, the TWT schedule the station asked for (a renegotiated agreement).

        Args:
            at: when the new agreement takes effect (not before the last change) [s].
            interval: wake interval [s]; wake_time: a wake start [s] (the link's clock);
            duration: wake duration [s].
            tolerance: nothing changes when the schedule in force has this interval, its
                wake starts are within this of ``wake_time`` and its duration within this
                (or a quarter) of ``duration`` [s].

        Returns:
            Whether the schedule changed.
        """
        current = self.config_at(at).twt
        phase = wake_time % interval
        apart = abs((current.phase - phase + interval / 2.0) % interval - interval / 2.0)
        same = (
            current.enabled
            and abs(current.wake_interval - interval) <= 1e-9
            and abs(current.wake_duration - duration) <= max(tolerance, 0.25 * duration)
            and apart <= tolerance
        )
        last = max([c.at for c in self.schedule.changes + tuple(self.renegotiations)] + [0.0])
        if same or at < last:
            return False
        overrides = {"twt": {"enabled": True, "wake_interval": interval, "phase": phase,
                             "wake_duration": duration}}  # fmt: skip
        config = self.config_at(at).updated(overrides)
        self.renegotiations.append(LinkChange(at, overrides, config))
        self.scheduler(len(self.schedule.changes) + len(self.renegotiations))  # built now
        return True

    def transmit(self, arrival_time: float) -> PacketOutcome:
        """Send a packet handed to the MAC at ``arrival_time`` [s] (the link's clock)."""
        return self.scheduler(self.segment(arrival_time)).transmit(arrival_time)

    def transmit_times(self, arrival_times: Sequence[float]) -> tuple[list[float], list[bool]]:
        """:meth:`transmit` of every packet in turn: ``(delays [s], delivered)``.

        Each run of packets in one segment goes to its scheduler's
        :meth:`LinkScheduler.transmit_times` (the same outcomes bit for bit).
        """
        delays: list[float] = []
        delivered: list[bool] = []
        start = 0
        arrivals = list(arrival_times)
        while start < len(arrivals):
            segment = self.segment(arrivals[start])
            end = start + 1
            while end < len(arrivals) and self.segment(arrivals[end]) == segment:
                end += 1
            chunk = self.scheduler(segment).transmit_times(arrivals[start:end])
            delays += chunk[0]
            delivered += chunk[1]
            start = end
        return delays, delivered


def follow_advice(
    link: object,
    statuses: Mapping[str, Mapping[str, str]],
    now_ns: int,
    origin_ns: int,
    tolerance: float,
) -> tuple[float, float, float] | None:
    """Renegotiate ``link`` (a :class:`ScheduledLink`) to the TWT advice of the controller.

    Args:
        statuses: name -> key/values of a ``/controller/status`` message; the advice is
            in ``latency_monitor`` (``wifi_nmpc_common.monitor_wire.MonitorKey``).
        now_ns: the node clock [ns]; origin_ns: its model timeline's 0 [ns].
        tolerance: see :meth:`ScheduledLink.renegotiate` [s].

    Returns:
        ``(interval, phase, duration)`` [s] of the new schedule, or None (no advice, or
        the schedule in force already is it).
    """
    advice = monitor_advice(statuses.get(MONITOR_STATUS_NAME, {}))
    if advice is None or not isinstance(link, ScheduledLink):
        return None
    interval, wake_time, duration = advice
    now = (now_ns - origin_ns) / NS
    wake = wake_time - origin_ns / NS
    if not link.renegotiate(now, interval, wake, duration, tolerance):
        return None
    return interval, wake % interval, duration


def hop_schedulers(
    model: LinkConfig,
    changes: Mapping[str, Any],
    seed: int,
    rollout: int,
    names: Sequence[str],
    store: TableStore | None = None,
) -> list[ScheduledLink | LinkScheduler | None]:
    """The link emulator's model of each hop (None: an ideal hop).

    The first hop (the command link) follows ``changes`` (section ``link_changes``:
    ``{"changes": [...]}``) as a :class:`ScheduledLink`; the others are plain
    schedulers on their own streams (``rollout_link_rng(seed, rollout, name)``).
    ``store``: the access tables of the configuration in force at the start are loaded
    from it and kept in it (bit for bit the built ones).
    """
    schedule = LinkSchedule.from_list(model, changes.get("changes"), "link_changes.changes")
    tables = contention_tables(model, seed, store)
    hops: list[ScheduledLink | LinkScheduler | None] = []
    for index, name in enumerate(names):
        if index == 0 and schedule.enabled:
            hops.append(ScheduledLink(schedule, seed, rollout, tables))
        elif model.enabled:
            hops.append(LinkScheduler(model, rollout_link_rng(seed, rollout, name), tables))
        else:
            hops.append(None)
    return hops
