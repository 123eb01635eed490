"""TWT advice with the link model: the monitor on a recorded run, and the model's sweep.

``design --from-bag BAG`` runs the latency monitor offline over a bag's commands,
fits the TWT schedule relative to the control timeline (t0 = the header stamp of
``/reference_path``, ticks every h), and advises the wake interval and the wake
offset after the tick. The offset is the best point (least P99 delay) of the link model's sweep
(:func:`twt_sweep`: the scenario's link with each candidate interval and offset,
sent at the run's own send offsets after the tick, the calibration's packets and
statistics) over one interval of offsets; the expected figures are the model's
at the advised point and at the measured schedule.

Sources: ``feedback`` (the default) what the controller side observes
(:mod:`wifi_nmpc_bringup.bags.commands`: its own sends on ``wifi/cmd_vel_tx`` and the
robot's echoes on ``plant/cmd_received``, matched by value); ``oracle``
(``design --from-bag BAG --oracle``) the emulator's ``/wifi/latency`` records of the
command link (what the run's link did; labelled so in the report).

All times [s].
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.contention import ContentionModel
from wifi6_link_emulator.model import LatencyModel
from wifi6_link_emulator.statistics import latency_statistics
from wifi6_link_emulator.streams import contention_tables
from wifi_mpc_controller.advice import TwtAdvice, twt_advice
from wifi_mpc_controller.monitor import LatencyEstimate, LatencyMonitor
from wifi_mpc_controller.monitor_config import MonitorConfig
from wifi_nmpc_bringup.bags.analysis import read_bag_data, scenario_for_bag
from wifi_nmpc_bringup.bags.commands import feedback_commands
from wifi_nmpc_bringup.config.scenario import Scenario
from wifi_nmpc_common.errors import BagError
from wifi_nmpc_common.rng import child_rng
from wifi_nmpc_common.wire import CMD_LINK, StatusKey

FloatArray = NDArray[np.float64]

SWEEP_STEP = 0.0005
"""Spacing of the wake offsets of the model's sweep [s]."""


@dataclass(frozen=True)
class SweepPoint:
    """The link model's figures with the wake schedule at ``interval``, ``wake_offset`` [s]."""

    interval: float
    wake_offset: float
    d_bar: float
    delta_p99: float
    p99: float


def model_point(
    link: LinkConfig,
    dt: float,
    send_offsets: FloatArray,
    interval: float,
    wake_offset: float,
    packets: int,
    seed: int,
    contention: ContentionModel | None = None,
) -> SweepPoint:
    """The model's statistics of commands sent ``send_offsets`` after the ticks ``k h``.

    The control timeline's t0 is the link's 0, so ``wake_offset`` is the TWT phase.
    The packets' random stream is ``child_rng(seed, "advice", "link")`` at every point
    (paired: the points differ only in the schedule).
    """
    duration = min(link.twt.wake_duration, interval)
    config = link.updated(
        {"twt": {"enabled": True, "wake_interval": interval, "wake_duration": duration,
                 "phase": wake_offset % interval}}
    )  # fmt: skip
    offsets = np.resize(np.asarray(send_offsets, dtype=float), packets)
    arrivals = np.arange(packets, dtype=float) * dt + offsets
    tables = contention if contention is not None else contention_tables(config, seed)
    model = LatencyModel(config, child_rng(seed, "advice", "link"), tables)
    samples = model.sample(packets, arrival_times=arrivals)
    stats = latency_statistics(samples.delay, samples.dropped)
    return SweepPoint(interval, wake_offset % interval, stats.d_bar, stats.delta_p99, stats.p99)


def twt_sweep(
    link: LinkConfig,
    dt: float,
    send_offsets: FloatArray,
    intervals: Sequence[float],
    packets: int = 1000,
    seed: int = 1,
    step: float = SWEEP_STEP,
) -> list[SweepPoint]:
    """:func:`model_point` for every interval and every wake offset in ``[0, interval)``."""
    points = []
    for interval in intervals:
        tables = contention_tables(link, seed)  # the tables do not depend on the schedule
        for offset in np.arange(0.0, interval - 1e-12, step):
            points.append(
                model_point(link, dt, send_offsets, interval, float(offset), packets, seed, tables)
            )
    return points


def best_point(points: Sequence[SweepPoint]) -> SweepPoint:
    """The point of least P99 delay, then least delta_P99.

    The P99 (``tau_max``) counts the wait and the spread together: least delta_P99 alone
    would favour a schedule every command waits for equally long.
    """
    return min(points, key=lambda p: (round(p.p99, 6), round(p.delta_p99, 6)))


@dataclass(frozen=True)
class BagAdvice:
    """What ``design --from-bag`` prints."""

    source: str
    commands: int
    estimate: LatencyEstimate
    advice: TwtAdvice | None
    send_offsets: FloatArray
    current: SweepPoint | None
    advised: SweepPoint | None


def monitor_from_records(
    sends: FloatArray, arrivals: FloatArray, config: MonitorConfig, dt: float
) -> LatencyEstimate:
    """Run the monitor over commands in send order (arrival NaN: lost), tick by tick."""
    monitor = LatencyMonitor(config, dt)
    estimate = monitor.update(float(sends[0]) if sends.size else 0.0)
    for seq, (send, arrival) in enumerate(zip(sends.tolist(), arrivals.tolist(), strict=True)):
        monitor.observe(seq, send, None if math.isnan(arrival) else arrival)
        estimate = monitor.update(send)
    return estimate


def bag_commands(path: Path, source: str) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(send times, arrival times or NaN, tick times) of a bag's commands, node clock [s].

    ``feedback``: :func:`~wifi_nmpc_bringup.bags.commands.feedback_commands`;
    ``oracle``: the ``/wifi/latency`` records. The ticks are the controller's status
    ``tick_time`` (in real time its timer, not ``t0 + k h``).

    Raises:
        BagError: the bag lacks what the source needs, or ``source`` is unknown.
    """
    if source == "feedback":
        log = feedback_commands(path)
        return log.sends, log.arrivals, log.ticks
    if source != "oracle":
        raise BagError(f"{path}: monitor source must be 'feedback' or 'oracle', got {source!r}")
    data = read_bag_data(path)
    records = sorted((r for r in data.records if r.link_index == CMD_LINK), key=lambda r: r.seq)
    ticks = np.array(
        sorted(float(s[StatusKey.TICK_TIME]) for s in data.status if StatusKey.TICK_TIME in s)
    )
    if not records or ticks.size == 0:
        raise BagError(f"{path}: needs /wifi/latency records of the command link and statuses")
    sends = np.array([r.clock_origin + r.arrival_time for r in records])
    arrivals = np.array(
        [math.nan if not r.delivered else r.clock_origin + r.delivery_time for r in records]
    )
    return sends, arrivals, ticks


def advise_from_commands(
    sends: FloatArray,
    arrivals: FloatArray,
    ticks: FloatArray,
    scenario: Scenario,
    source: str = "feedback",
    packets: int = 1000,
) -> BagAdvice:
    """The monitor's estimate, its advice and the model's figures for a run's commands.

    Args:
        sends: send times [s]; arrivals: arrival times [s] (NaN: lost); ticks: the
            controller's tick times [s], all on one clock.
        scenario: the run's scenario (its link is the model; its monitor the settings).
    """
    config = MonitorConfig.from_dict({**scenario.monitor.to_dict(), "source": source})
    dt = scenario.dt
    estimate = monitor_from_records(sends, arrivals, config, dt)
    # each send after the latest tick at or before it
    index = np.clip(np.searchsorted(ticks, sends, side="right") - 1, 0, ticks.size - 1)
    offsets = np.mod(sends - ticks[index], dt)
    window = offsets[-round(config.window / dt) :]
    margin, tolerance = config.advice_margin, config.advice_tolerance
    advice = twt_advice(estimate, dt, window, margin, float(ticks[-1]), tolerance)
    current = advised = None
    if advice is not None and scenario.link.enabled:
        link = scenario.link.updated({"twt": {"wake_duration": advice.duration}})
        current = model_point(
            scenario.link, dt, offsets, advice.measured_interval, advice.measured_offset,
            packets, 1,
        )  # fmt: skip
        advised = best_point(twt_sweep(link, dt, offsets, [advice.interval], packets))
    return BagAdvice(source, int(sends.size), estimate, advice, offsets, current, advised)


def advise_from_bag(
    path: Path,
    scenario: Scenario | str | Path | None = None,
    source: str = "feedback",
    packets: int = 1000,
) -> BagAdvice:
    """:func:`advise_from_commands` for a recorded run (its scenario beside the bag)."""
    sends, arrivals, ticks = bag_commands(path, source)
    return advise_from_commands(
        sends, arrivals, ticks, scenario_for_bag(path, scenario), source, packets
    )


def format_bag_advice(report: BagAdvice) -> str:
    """The report as text."""
    e, ms = report.estimate, 1e3
    offsets = report.send_offsets
    label = (
        "oracle: the emulator's /wifi/latency records"
        if report.source == "oracle"
        else "feedback: the controller's sends and the robot's echoes"
    )
    lines = [
        f"== latency monitor ({label}): {report.commands} commands, last window "
        f"{e.samples} delivered, {e.lost} lost",
        f"delay: d_bar = {ms * e.d_bar:.2f} ms [{ms * e.d_bar_low:.2f}, {ms * e.d_bar_high:.2f}], "
        f"P99 = {ms * e.p99:.2f} ms, delta_P99 = {ms * e.delta_p99:.2f} ms "
        f"[{ms * e.delta_p99_low:.2f}, {ms * e.delta_p99_high:.2f}], "
        f"loss {100 * e.loss_rate:.1f} %, burst p = {e.burst_p:.3f}, changes {e.changes}",
        f"sends after the tick: P5 {ms * np.percentile(offsets, 5):.2f} ms, median "
        f"{ms * np.median(offsets):.2f} ms, P95 {ms * np.percentile(offsets, 95):.2f} ms",
    ]
    if report.advice is None:
        lines.append("TWT: no wake schedule fits the deliveries (no advice)")
        return "\n".join(lines)
    lines.append(report.advice.describe())
    if report.current is not None and report.advised is not None:
        c, a = report.current, report.advised
        lines.append(
            f"link model: measured schedule d_bar {ms * c.d_bar:.2f} ms, delta_P99 "
            f"{ms * c.delta_p99:.2f} ms; best wake offset of the model's sweep "
            f"{ms * a.wake_offset:.2f} ms after the tick (interval {ms * a.interval:.1f} ms): "
            f"d_bar {ms * a.d_bar:.2f} ms, delta_P99 {ms * a.delta_p99:.2f} ms"
        )
        lines.append(
            f"apply: in the run, monitor.apply_advice: true (the link renegotiates its "
            f"schedule to the controller's advice); the model's best point for a schedule "
            f"fixed to the ticks: wake_interval {a.interval:g}, phase {a.wake_offset:.4f}, "
            f"wake_duration {report.advice.duration:.4f}"
        )
    return "\n".join(lines)
