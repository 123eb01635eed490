"""The link emulator's delay line: arrivals in, records and releases out (no ROS)."""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass

import numpy as np
import pytest

from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.delay_line import (
    DelayLine,
    Hop,
    HopConfig,
    LinkNodeConfig,
    Releaser,
    hop_defaults,
    lateness_report,
)
from wifi6_link_emulator.scheduler import LinkScheduler
from wifi6_link_emulator.streams import contention_tables, rollout_link_rng
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.wire import NS, PacketRecord

MS = NS // 1000


@dataclass(frozen=True)
class _Outcome:
    delivered: bool
    delay: float


class _Script:
    """A scheduler that answers from a list and remembers the arrival times it saw."""

    def __init__(self, outcomes: list[tuple[bool, float]]) -> None:
        self.outcomes = list(outcomes)
        self.arrivals: list[float] = []

    def transmit(self, arrival_time: float) -> _Outcome:
        self.arrivals.append(arrival_time)
        delivered, delay = self.outcomes.pop(0)
        return _Outcome(delivered, delay)


def test_ideal_hop_sends_at_once_with_zero_delay() -> None:
    line = DelayLine([Hop(0, "cmd", None)], max_queue=10)
    arrival = line.arrive(0, b"a", 5 * MS)
    assert arrival.send_now
    assert arrival.record == PacketRecord(0, 0, 0.005, 0.0, False, 0.005, 0.0)
    assert line.in_flight == 0 and line.hops[0].delivered == 1


def test_delayed_packets_leave_in_due_order_and_not_before() -> None:
    script = _Script([(True, 0.030), (True, 0.010), (True, 0.010)])
    line = DelayLine([Hop(0, "cmd", script)], max_queue=10)
    for k in range(3):
        assert not line.arrive(0, bytes([k]), k * MS).send_now
    assert line.next_due_ns() == 11 * MS
    assert line.pop_due(11 * MS - 1) == []
    assert line.pop_due(12 * MS) == [(0, b"\x01", 11 * MS), (0, b"\x02", 12 * MS)]
    assert line.pop_due(100 * MS) == [(0, b"\x00", 30 * MS)]
    assert line.next_due_ns() is None and line.hops[0].delivered == 3


def test_drops_model_non_finite_and_full_queue() -> None:
    script = _Script([(False, math.nan), (True, math.inf), (True, 0.5), (True, 0.5)])
    line = DelayLine([Hop(0, "cmd", script)], max_queue=1)
    records = [line.arrive(0, b"x", k * MS).record for k in range(4)]
    assert [r.dropped for r in records] == [True, True, False, True]
    assert math.isnan(records[0].delay) and math.isnan(records[0].delivery_time)
    assert records[2].delivery_time == pytest.approx(0.502)
    assert line.hops[0].dropped == 3 and line.in_flight == 1
    assert [r.seq for r in records] == [0, 1, 2, 3]


def test_model_timeline_is_the_node_clock_minus_the_origin() -> None:
    script = _Script([(True, 0.002)])
    origin = 1_700_000_000 * NS
    line = DelayLine([Hop(0, "cmd", None), Hop(1, "odom", script)], 10, origin_ns=origin)
    record = line.arrive(1, b"o", origin + 250 * MS).record
    assert script.arrivals == [0.25]
    assert record.link_index == 1 and record.seq == 0
    assert record.clock_origin == 1_700_000_000.0
    assert record.delivery_ns() == origin + 252 * MS
    assert line.summary()[1].startswith("odom: 1 in = 0 delivered + 0 dropped")
    assert line.reconciles()


def test_line_reproduces_the_scheduler_fed_the_same_arrivals() -> None:
    config = LinkConfig.from_dict({"contention": {"n_stations": 8}})
    tables = contention_tables(config, 2)
    line = DelayLine([Hop(0, "cmd", LinkScheduler(config, rollout_link_rng(2, 0), tables))], 100)
    reference = LinkScheduler(config, rollout_link_rng(2, 0), tables)
    arrivals = np.arange(50) * 100 * MS + 2 * MS
    for now in arrivals.tolist():
        record = line.arrive(0, b"c", now).record
        expected = reference.transmit(now / NS)
        assert record.dropped == (not expected.delivered)
        if expected.delivered:
            assert record.delay == expected.delay


def test_releaser_sends_on_the_clock_and_from_its_thread() -> None:
    sent: list[tuple[int, bytes]] = []
    done = threading.Event()

    def send(hop: int, payload: bytes) -> None:
        sent.append((hop, payload))
        if len(sent) == 2:
            done.set()

    clocked = Releaser(DelayLine([Hop(0, "cmd", _Script([(True, 0.01)]))], 10), send)
    clocked.arrive(0, b"p", 0)
    clocked.release(5 * MS)
    assert sent == []
    clocked.release(10 * MS)
    assert sent == [(0, b"p")]
    threaded = Releaser(
        DelayLine([Hop(0, "cmd", _Script([(True, 0.002)]))], 10), send, measure=True
    )
    threaded.start()
    threaded.arrive(0, b"q", time.time_ns())
    assert done.wait(5.0)
    lines = threaded.stop()
    assert sent[-1] == (0, b"q")
    assert (
        lines[0].startswith("delivery lateness")
        and lines[1].startswith("release spin margin")
        and "cmd: 1 in = 1 delivered + 0 dropped" in lines[2]
    )


def test_releaser_warms_the_hop_before_a_release_after_idle_and_sends_nothing_else() -> None:
    events: list[tuple[str, int]] = []
    done = threading.Event()

    def send(hop: int, payload: bytes) -> None:
        events.append(("send", hop))
        done.set()

    hops = [Hop(0, "cmd", _Script([(True, 0.3)])), Hop(1, "odom", _Script([(True, 0.3)]))]
    releaser = Releaser(
        DelayLine(hops, 10), send, measure=True, warm=lambda hop: events.append(("warm", hop))
    )
    releaser.start()
    releaser.arrive(1, b"o", time.time_ns())  # due in 0.3 s, after an idle start
    assert done.wait(5.0)
    lines = releaser.stop()
    assert events == [("warm", 1), ("send", 1)]
    assert releaser.warmups == 1 and "1 warm-ups" in lines[1]
    # a packet due sooner than the warm-up needs: released without one
    done.clear()
    events.clear()
    quick = Releaser(
        DelayLine([Hop(0, "cmd", _Script([(True, 0.0001)]))], 10),
        send,
        warm=lambda hop: events.append(("warm", hop)),
    )
    quick.start()
    quick.arrive(0, b"q", time.time_ns())
    assert done.wait(5.0)
    quick.stop()
    assert events == [("send", 0)]


def test_lateness_report_gives_percentiles_and_trend() -> None:
    text = lateness_report([1 * MS] * 50 + [3 * MS] * 50)
    assert "P50 3.000 ms" in text and "max 3.000 ms" in text and "trend +2.000 ms" in text


def test_node_settings_validate() -> None:
    assert LinkNodeConfig.from_dict({}).links == ("cmd",)
    with pytest.raises(ConfigError, match=r"link_emulator\.links.*at least one"):
        LinkNodeConfig.from_dict({"links": []}, "link_emulator")
    with pytest.raises(ConfigError, match=r"cmd\.reliability.*one of"):
        HopConfig.from_dict({"reliability": "sometimes"}, "cmd")
    assert hop_defaults("cmd")["output_topic"] == "cmd_vel"  # relative names
    assert hop_defaults("x") == {
        "input_topic": "wifi/x_tx",
        "output_topic": "wifi/x_rx",
        "message_type": "",
    }
