"""The monitor, the adaptation and the advice of one control loop, together (pure).

Used by the batch loop (``wifi_nmpc_bringup.batch.monitoring``) and the controller
node: observations in (:meth:`OnlineMonitor.sent`, :meth:`~OnlineMonitor.received`,
:meth:`~OnlineMonitor.observe`), one :meth:`~OnlineMonitor.tick` per control tick
(estimate, retune through the :class:`~wifi_mpc_controller.adaptation.LatencyRetunable`,
advice), and the monitor's status key/values (``wifi_nmpc_common.monitor_wire.MonitorKey``).
The advice is given once ``advice_after`` seconds have passed since the first tick.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from wifi_mpc_controller.adaptation import DelayFigures, LatencyAdapter, LatencyRetunable
from wifi_mpc_controller.advice import TwtAdvice, twt_advice
from wifi_mpc_controller.controller import Controller
from wifi_mpc_controller.monitor import LatencyEstimate, LatencyMonitor
from wifi_mpc_controller.monitor_config import MonitorConfig
from wifi_mpc_controller.timing_adaptation import (
    TimingAdapter,
    TimingRetunable,
    retuner_for,
)
from wifi_nmpc_common.monitor_wire import MonitorKey, monitor_values
from wifi_nmpc_common.wire import CMD_LINK, PacketRecord

SEND_HISTORY = 200
"""Send offsets after the tick kept for the advice."""


class OnlineMonitor:
    """See the module docstring.

    Args:
        config: section ``monitor``.
        control_period: h [s].
        initial: the delay figures the controller starts with [s].
        retunable: the controller's retuning interface (None: estimate only); one that
            is also a :class:`~wifi_mpc_controller.timing_adaptation.TimingRetunable`
            (the wireless-aware controller) has its link timing retuned too.
    """

    def __init__(
        self,
        config: MonitorConfig,
        control_period: float,
        initial: DelayFigures,
        retunable: LatencyRetunable | None = None,
    ) -> None:
        self.config = config
        self.dt = control_period
        self.monitor = LatencyMonitor(config, control_period)
        self.adapter = LatencyAdapter(config, initial)
        self.retunable = retunable if config.adapt else None
        if self.retunable is not None and self.retunable.current() != initial:
            self.retunable.retune_latency(initial)
        self.timed: TimingRetunable | None = None
        self.timing_adapter: TimingAdapter | None = None
        if isinstance(self.retunable, TimingRetunable):
            self.timed = self.retunable
            self.timing_adapter = TimingAdapter(config, self.retunable.current_timing())
        self._offsets: deque[float] = deque(maxlen=SEND_HISTORY)
        self._by_command: dict[tuple[float, float], int] = {}
        self._first_tick = math.nan
        self._origin = math.nan  # the first tick: the timeline the send offsets refer to
        self.estimate: LatencyEstimate | None = None
        self.advice: TwtAdvice | None = None
        self.retunes = 0

    # -- observations ----------------------------------------------------------------
    def _send_offset(self, send_time: float) -> None:
        # after the first tick, not the last: a tick's own jitter stays out of the advice
        if math.isfinite(self._origin):
            self._offsets.append((send_time - self._origin) % self.dt)

    def sent(self, seq: int, send_time: float, command: tuple[float, float] | None = None) -> None:
        """Command ``seq`` (``(v, omega)``) left at ``send_time`` [s] (its report comes later).

        Nothing when the monitor is disabled (the node calls it for every command).
        """
        if not self.config.enabled:
            return
        self._send_offset(send_time)
        if self.config.source == "feedback":
            self.monitor.sent(seq, send_time)
            if command is not None:
                self._by_command[command] = seq
                while len(self._by_command) > SEND_HISTORY:
                    del self._by_command[next(iter(self._by_command))]

    def echoed(self, v: float, omega: float, arrival_time: float) -> None:
        """The robot echoes the command ``(v, omega)`` it received at ``arrival_time`` [s].

        The command is known by its values (floats arrive bit for bit); of two equal
        commands in flight the older one counts as lost.
        """
        seq = self._by_command.pop((v, omega), None)
        if seq is not None:
            self.monitor.received(seq, arrival_time)

    def received(self, seq: int, arrival_time: float) -> None:
        """The robot reports command ``seq`` arrived at ``arrival_time`` [s]."""
        self.monitor.received(seq, arrival_time)

    def observe(self, seq: int, send_time: float, arrival_time: float | None) -> None:
        """A resolved command (oracle records): sent, and arrived (None: lost) [s]."""
        self.monitor.observe(seq, send_time, arrival_time)

    def record(self, data: Sequence[float]) -> None:
        """A ``/wifi/latency`` record (``PacketRecord.to_data``); the command link's count."""
        record = PacketRecord.from_data(data)
        if record is None or record.link_index != CMD_LINK:
            return
        arrival = record.clock_origin + record.delivery_time if record.delivered else None
        self.observe(record.seq, record.clock_origin + record.arrival_time, arrival)

    # -- per tick --------------------------------------------------------------------
    def tick(self, now: float) -> LatencyEstimate:
        """Estimate at the tick ``now`` [s], retune the controller, renew the advice."""
        if math.isnan(self._first_tick):
            self._first_tick = now
        if math.isnan(self._origin):
            self._origin = now
        estimate = self.monitor.update(now)
        figures = self.adapter.step(now, estimate)
        if figures is not None and self.retunable is not None:
            self.retunable.retune_latency(figures)
            self.retunes += 1
        self._retime(now, estimate)
        self.estimate = estimate
        if now - self._first_tick >= self.config.advice_after and estimate.valid:
            offsets = np.array(self._offsets, dtype=float)
            margin = self.config.advice_margin
            tolerance = self.config.advice_tolerance
            self.advice = twt_advice(estimate, self.dt, offsets, margin, self._origin, tolerance)
        return estimate

    def _retime(self, now: float, estimate: LatencyEstimate) -> None:
        """The wireless-aware controller's timing from the estimate (schedule and service)."""
        if self.timing_adapter is None or self.timed is None:
            return
        last = self.monitor.last_send
        count = max(1, round(self.config.window / self.dt))
        steps = np.arange(1, count + 1, dtype=np.float64)
        sends = (last if math.isfinite(last) else now) + self.dt * steps
        timing = self.timing_adapter.step(now, estimate, sends)
        if timing is None:
            return
        if not self.timed.retune_timing(timing):  # the schedule needs a longer lead
            in_use = self.timing_adapter.timing
            service = (timing.service_mean, timing.service_spread)
            if service == (in_use.service_mean, in_use.service_spread):
                return
            timing = dataclasses.replace(in_use, service_mean=service[0], service_spread=service[1])
            if not self.timed.retune_timing(timing):
                return
        self.timing_adapter.adopted(timing)
        self.retunes += 1

    def tick_status(self, now: float) -> dict[str, str] | None:
        """The node's tick: :meth:`tick` at ``now`` [s], then the status as wire strings
        (``wifi_nmpc_common.monitor_wire.monitor_values``); None when the monitor is disabled."""
        if not self.config.enabled:
            return None
        self.tick(now)
        return monitor_values(self.status_values())

    def renegotiated(self, time: float) -> None:
        """The link's schedule changed at ``time`` [s] (the advice was applied): start over.

        A wireless-aware controller predicts with the advised schedule at once (the
        station asked for it), until the restarted monitor measures it.
        """
        self.monitor.restart(time)
        self._first_tick = time
        advice, self.advice = self.advice, None
        if advice is None or self.timing_adapter is None or self.timed is None:
            return
        timing = dataclasses.replace(
            self.timing_adapter.timing,
            wake_interval=advice.interval,
            wake_duration=advice.duration,
            phase=max(0.0, advice.wake_time),
        )
        if self.timed.retune_timing(timing):
            self.timing_adapter.adopted(timing)
            self.retunes += 1

    @property
    def figures(self) -> DelayFigures:
        """The delay figures in use [s]."""
        return self.adapter.figures

    def status_values(self) -> dict[MonitorKey, float | int | bool | str]:
        """The monitor's status (``wifi_nmpc_common.monitor_wire.monitor_values`` formats it)."""
        e, used = self.estimate, self.figures
        values: dict[MonitorKey, float | int | bool | str] = {
            MonitorKey.SOURCE: self.config.source,
            MonitorKey.USED_NOMINAL_DELAY: used.nominal_delay,
            MonitorKey.USED_DELTA_P99: used.delta_p99,
            MonitorKey.USED_TAU_MAX: used.tau_max,
        }
        if self.timing_adapter is not None:
            timing = self.timing_adapter.timing
            values.update(
                {
                    MonitorKey.USED_WAKE_INTERVAL: timing.wake_interval,
                    MonitorKey.USED_WAKE_PHASE: timing.phase,
                    MonitorKey.USED_WAKE_DURATION: timing.wake_duration,
                    MonitorKey.USED_SERVICE_MEAN: timing.service_mean,
                    MonitorKey.USED_SERVICE_SPREAD: timing.service_spread,
                }
            )
        if e is not None:
            values.update(
                {
                    MonitorKey.VALID: e.valid,
                    MonitorKey.SAMPLES: e.samples,
                    MonitorKey.D_BAR: e.d_bar,
                    MonitorKey.DELTA_P99: e.delta_p99,
                    MonitorKey.DELTA_P99_HIGH: e.delta_p99_high,
                    MonitorKey.P99: e.p99,
                    MonitorKey.LOSS_RATE: e.loss_rate,
                    MonitorKey.BURST_P: e.burst_p,
                    MonitorKey.TWT_INTERVAL: e.twt_interval,
                    MonitorKey.TWT_WAKE_START: e.twt_wake_start,
                    MonitorKey.PREDICTED_DELTA_P99: e.predicted_delta_p99,
                    MonitorKey.CHANGES: e.changes,
                }
            )
        if self.advice is not None:
            a = self.advice
            values.update(
                {
                    MonitorKey.ADVICE_INTERVAL: a.interval,
                    MonitorKey.ADVICE_WAKE_OFFSET: a.wake_offset,
                    MonitorKey.ADVICE_WAKE_TIME: a.wake_time,
                    MonitorKey.ADVICE_DURATION: a.duration,
                    MonitorKey.ADVICE_DELTA_P99: a.advised_delta_p99,
                    MonitorKey.ADVICE_NEEDED: not a.aligned_now,
                }
            )
        return values


def node_monitor(section: Mapping[str, Any], controller: Controller) -> OnlineMonitor:
    """The controller node's monitor from its section ``monitor`` (``config.enabled`` says
    whether the node feeds and publishes it).

    ``feedback``: the plant's echo of each command it received
    (``wifi_nmpc_common.wire.CMD_RECEIVED_TOPIC``), matched by value to the sends;
    ``oracle``: the emulator's ``/wifi/latency`` records.

    Raises:
        ConfigError: the section is invalid.
    """
    config = MonitorConfig.from_dict(section, "monitor")
    settings = controller.config
    initial = DelayFigures(settings.nominal_delay, settings.delta_p99, settings.tau_max)
    retunable = retuner_for(controller) if config.adapt and config.enabled else None
    return OnlineMonitor(config, settings.dt, initial, retunable)
