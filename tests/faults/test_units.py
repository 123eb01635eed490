"""Faults checked without a graph: forged messages, drop reasons, clock jumps, bags, domains."""

from __future__ import annotations

import math
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from wifi6_link_emulator.delay_line import DelayLine, Hop
from wifi_mpc_controller.control_loop import (
    ControllerNodeConfig,
    ControlLoop,
    Level,
    PublishStatus,
    tick_level,
)
from wifi_mpc_controller.controller import ControlResult, Fallback
from wifi_mpc_controller.resources import check_build_fits, estimated_build_memory
from wifi_nmpc_bringup.bags.analysis import scenario_for_bag
from wifi_nmpc_bringup.bags.bagfile import BagWriter, read_raw, recover_bag
from wifi_nmpc_bringup.batch.loop import run_rollout
from wifi_nmpc_bringup.config.scenario import Scenario, load_scenario, scenario_path
from wifi_nmpc_bringup.experiments import cells
from wifi_nmpc_common.clock_guard import ClockGuard
from wifi_nmpc_common.dds_domain import (
    DOMAIN_MAX,
    DomainError,
    domain_ports,
    domain_sockets,
    ephemeral_range,
    owned_domain,
    watchable,
)
from wifi_nmpc_common.errors import BagError, ClockJumpError, ConfigError
from wifi_nmpc_common.wire import (
    IN_OBSTACLE,
    DropReason,
    PacketRecord,
    StatusKey,
    status_float,
    status_tick,
)
from wifi_nmpc_common.world.world import World, WorldConfig
from wifi_nmpc_common.yaml_files import load_yaml_text

MS = 1_000_000


class _Always:
    """A scheduler delivering every packet after ``delay`` [s]."""

    def __init__(self, delivered: bool, delay: float) -> None:
        self.delivered, self.delay = delivered, delay

    def transmit(self, arrival_time: float) -> _Always:
        return self


@pytest.mark.parametrize(
    "data",
    [
        [math.nan, 0, 0.1, 0.0, 0, 0.1, 0.0],
        [0, math.inf, 0.1, 0.0, 0, 0.1, 0.0],
        [-1, 0, 0.1, 0.0, 0, 0.1, 0.0],
        [0, 1e300, 0.1, 0.0, 0, 0.1, 0.0],
        [0.5, 0, 0.1, 0.0, 0, 0.1, 0.0],
        [0, 0, math.nan, 0.0, 0, 0.1, 0.0],
        [0, 0, 0.1, 0.0, 1, math.nan, math.inf],
        [0, 0, 0.1, 0.0, 1, math.nan, 0.0, 9.0],
        [0, 0, 0.1, 0.0, 1, math.nan, 0.0, math.nan],
        [0, 0],
    ],
)
def test_forged_latency_record_is_no_record(data: list[float]) -> None:
    assert PacketRecord.from_data(data) is None


@pytest.mark.parametrize(
    "values",
    [
        {StatusKey.TICK: "abc"},
        {StatusKey.TICK: "1e999"},
        {StatusKey.TICK: "-3"},
        {StatusKey.TICK: ""},
        {},
    ],
)
def test_forged_status_has_no_tick(values: dict[str, str]) -> None:
    assert status_tick(values) is None


def test_forged_status_send_time_and_floats_read_as_absent() -> None:
    assert status_tick({StatusKey.TICK: "4", StatusKey.SEND_TIME: "nan"}) == (4, None)
    assert math.isnan(status_float({StatusKey.SOLVE_TIME: "fast"}, StatusKey.SOLVE_TIME))


def test_drop_reasons_are_recorded_and_counters_reconcile() -> None:
    line = DelayLine([Hop(0, "cmd", _Always(True, 0.05)), Hop(1, "odom", _Always(False, 0.0))], 1)
    first = line.arrive(0, b"a", 0).record
    capped = line.arrive(0, b"b", 1 * MS).record  # one in flight: the cap of 1 is reached
    lost = line.arrive(1, b"c", 2 * MS).record
    assert first.reason == DropReason.NONE and not first.dropped
    assert capped.dropped and capped.reason == DropReason.QUEUE_CAP
    assert lost.dropped and lost.reason == DropReason.MODEL
    decoded = PacketRecord.from_data(capped.to_data())
    assert decoded is not None and decoded.reason == DropReason.QUEUE_CAP
    assert line.reconciles()
    assert "1 queue_cap" in line.summary()[0] and "1 in flight" in line.summary()[0]
    line.pop_due(100 * MS)
    assert line.reconciles() and line.hops[0].delivered == 1


def test_sender_sequence_gaps_are_input_overflow_records_and_counters_reconcile() -> None:
    line = DelayLine([Hop(0, "cmd", None), Hop(1, "odom", None)], 100)
    sent = [3, 4, 7, 8, 12]  # the sender's publication sequence numbers the link saw
    arrivals = [line.arrive(0, b"x", k * MS, seq) for k, seq in enumerate(sent)]
    overflow = [r for a in arrivals for r in a.overflow]
    assert [len(a.overflow) for a in arrivals] == [0, 0, 2, 0, 3]
    assert all(r.dropped and r.reason == DropReason.INPUT_OVERFLOW for r in overflow)
    records = sorted([a.record for a in arrivals] + overflow, key=lambda r: r.seq)
    assert [r.seq for r in records] == list(range(10))  # one record per packet, no gap
    assert overflow[0].arrival_time == 0.002  # when the gap was seen
    hop = line.hops[0]
    # sent after the first arrival = taken in + input overflow; 2 before it, apart
    assert sent[-1] - sent[0] + 1 == hop.delivered + hop.dropped_by[DropReason.INPUT_OVERFLOW]
    assert hop.leading == 2 and line.reconciles()
    assert "5 input_overflow" in line.summary()[0] and "2 sent before" in line.summary()[0]
    decoded = PacketRecord.from_data(overflow[0].to_data())
    assert decoded is not None and decoded.reason == DropReason.INPUT_OVERFLOW


@pytest.mark.parametrize("unknown", [None, 0, 2**64 - 1])
def test_an_unknown_sender_sequence_counts_no_overflow(unknown: int | None) -> None:
    line = DelayLine([Hop(0, "cmd", None)], 100)
    assert line.arrive(0, b"x", 0, 5).overflow == ()
    assert line.arrive(0, b"x", 1, unknown).overflow == ()
    assert line.arrive(0, b"x", 2, 6).overflow == ()  # 5 -> 6: no gap


def test_a_second_sender_makes_the_sequence_ambiguous_not_overflow() -> None:
    line = DelayLine([Hop(0, "cmd", None)], 100)
    for seq in (10, 11, 1, 12, 2, 40):  # two writers interleaved
        assert line.arrive(0, b"x", 0, seq).overflow == ()
    assert line.hops[0].ambiguous and "ambiguous" in line.summary()[0]
    assert line.hops[0].dropped == 0 and line.reconciles()


def test_old_records_without_reason_read_drops_as_model() -> None:
    old = PacketRecord.from_data([0.0, 3.0, 0.3, math.nan, 1.0, math.nan, 0.0])
    assert old is not None and old.dropped and old.reason == DropReason.MODEL
    kept = PacketRecord.from_data([0.0, 3.0, 0.3, 0.01, 0.0, 0.31, 0.0])
    assert kept is not None and kept.reason == DropReason.NONE


def test_clock_guard_refuses_jumps_both_ways() -> None:
    guard = ClockGuard(max_step_ns=1_000 * MS)
    guard.observe(0)
    guard.observe(20 * MS)
    guard.observe(20 * MS)  # the same instant twice is no jump
    with pytest.raises(ClockJumpError, match="forwards"):
        guard.observe(10**6 * 1_000 * MS)
    with pytest.raises(ClockJumpError, match="backwards"):
        guard.observe(10 * MS)


def test_duplicate_yaml_keys_are_refused() -> None:
    with pytest.raises(ConfigError, match="duplicate key 'seed'"):
        load_yaml_text("seed: 1\nname: a\nseed: 2\n", "s.yaml")
    with pytest.raises(ConfigError, match="duplicate key 'x'"):
        load_yaml_text("a:\n  x: 1\n  x: 2\n", "s.yaml")


def test_horizon_memory_estimate_refuses_what_cannot_fit() -> None:
    assert estimated_build_memory("rti", 500) > 50e9  # grows like N^3 (measured)
    assert estimated_build_memory("ipopt", 500) < 1e9
    check_build_fits("controller.horizon", "rti", 10, available=4e9)
    with pytest.raises(ConfigError, match="largest horizon that fits is"):
        check_build_fits("controller.horizon", "rti", 500, available=24e9)


def test_analyse_refuses_a_scenario_other_than_the_bags(tmp_path: Path) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "scenario.yaml").write_text(scenario_path("S3").read_text())
    with pytest.raises(BagError, match="recorded with scenario S3"):
        scenario_for_bag(run / "bag", "S2")
    assert scenario_for_bag(run / "bag", "S3").name == "S3"


def _bag_with_chunks(path: Path, messages: int) -> Path:
    writer = BagWriter(path, flush_period=3600.0)
    writer.add_topic("/t", "std_msgs/msg/Float64MultiArray")
    payload = os.urandom(200)
    for index in range(messages):
        writer.write("/t", index * MS, payload)
        if index % 50 == 49:
            writer.flush()  # one chunk per 50 messages, as the recorder's flush period makes
    writer.close()
    return path


def test_recover_keeps_every_intact_chunk_after_mid_file_corruption(tmp_path: Path) -> None:
    bag = _bag_with_chunks(tmp_path / "bag", 4000)
    mcap = next(bag.glob("*.mcap"))
    data = bytearray(mcap.read_bytes())
    middle = len(data) // 2
    data[middle : middle + 100_000] = os.urandom(100_000)
    mcap.write_bytes(bytes(data[: len(data) - 5000]))  # and cut the tail (no footer)
    (bag / "metadata.yaml").unlink()
    result = recover_bag(bag)
    # 100 kB holds ~450 messages of ~230 B; their chunks (and those they touch) are lost
    assert 3000 <= result.messages < 4000
    assert result.damaged_regions == 1 and result.lost_bytes >= 100_000
    _, messages = read_raw(bag)
    assert len(messages) == result.messages


def test_recover_refuses_what_is_not_a_bag_and_leaves_it(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    bag.mkdir()
    junk = os.urandom(50_000)
    (bag / "bag_0.mcap").write_bytes(junk)
    with pytest.raises(BagError, match="not an MCAP file"):
        recover_bag(bag)
    assert sorted(p.name for p in bag.iterdir()) == ["bag_0.mcap"]
    assert (bag / "bag_0.mcap").read_bytes() == junk


def test_a_run_owns_its_domain() -> None:
    with owned_domain(None) as first, owned_domain(None) as second:
        assert first != second
        with pytest.raises(DomainError, match="another run holds it"), owned_domain(first):
            pass


def _free_domain(low: int, high: int) -> int:
    with owned_domain(None, low, high) as domain:
        return domain


def _bound(port: int) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    return sock


def test_every_valid_domain_is_watched() -> None:
    low, high = ephemeral_range()
    assert DOMAIN_MAX == 232 and domain_ports(232).stop == 65536  # 7400 + 250 * 232 + 11 fits
    assert domain_ports(232).start + 11 <= 65535 < domain_ports(233).start + 11
    # Linux's default 32768-60999: 0..100 and 215..232 lie outside, 101..214 overlap
    watched = [d for d in range(DOMAIN_MAX + 1) if watchable(d)]
    assert all(domain_ports(d).stop <= low or domain_ports(d).start > high for d in watched)
    if (low, high) == (32768, 60999):
        assert watched == [*range(101), *range(215, 233)]


def test_a_participant_in_the_ephemeral_range_is_seen_by_its_unicast_pair() -> None:
    domain = _free_domain(101, 214)
    assert not watchable(domain)
    base = domain_ports(domain).start
    with _bound(base + 12) as meta:  # one socket: any process's sender could sit there
        assert domain_sockets(domain) == []
        with _bound(base + 13):  # the pair of participant 1, in one process
            assert domain_sockets(domain) == [base + 12, base + 13]
            assert domain_sockets(domain, exclude_pids=[os.getpid()]) == []
        other = subprocess.Popen(  # the pair's second port held by another process
            [sys.executable, "-c", f"import socket, sys; s = socket.socket(socket.AF_INET, "
             f"socket.SOCK_DGRAM); s.bind(('127.0.0.1', {base + 13})); print(1, flush=True); "
             "sys.stdin.read()"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
        )  # fmt: skip
        try:
            assert other.stdout is not None and other.stdout.readline().strip() == "1"
            assert domain_sockets(domain) == []
        finally:
            other.kill()
            other.wait()
        assert meta.getsockname()[1] == base + 12


def test_any_socket_counts_on_a_domain_above_the_ephemeral_range() -> None:
    domain = _free_domain(215, DOMAIN_MAX)
    assert watchable(domain)
    with _bound(domain_ports(domain).start + 100):
        assert domain_sockets(domain) == [domain_ports(domain).start + 100]


def test_start_inside_an_obstacle_is_refused(tmp_path: Path) -> None:
    data = yaml.safe_load(scenario_path("S1").read_text())
    data["plant"]["initial_state"] = [0.05, 0.0, 0.0]  # the crossing's obstacle is at (0, 0)
    path = tmp_path / "inside.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=r"world.obstacles\[0\]"):
        load_scenario(path)


class _Solver:
    """Solves every tick with the solver status ``QP_Solved`` (a fake controller)."""

    def reset(self) -> None:
        """Nothing to forget."""

    def solve(self, state, *args, **kwargs) -> ControlResult:  # type: ignore[no-untyped-def]
        return ControlResult(
            u=np.zeros(2), success=True, status="QP_Solved", fallback=Fallback.NONE, cost=0.0,
            solve_time=0.0, predicted_states=np.zeros((11, 3)), predicted_inputs=np.zeros((10, 2)),
        )  # fmt: skip


def test_a_tick_with_the_robot_in_an_obstacle_is_an_error_naming_it() -> None:
    # one static disc at (2, 0), one moving disc from (0, 3) down at 1 m/s (at y = 0: t = 3 s)
    config = WorldConfig.from_dict(
        {
            "obstacles": [{"x": 2.0, "y": 0.0, "radius": 0.2}],
            "moving_obstacles": [{"radius": 0.2, "start": [0.0, 3.0], "velocity": [0.0, -1.0]}],
        }
    )
    world = World(config)
    now = [0]
    loop = ControlLoop(
        _Solver(), world.reference, 0.1, 10, ControllerNodeConfig(),
        clock=lambda: now[0], wall=lambda: 0.0, clearance=world.clearance_at,
    )  # fmt: skip
    loop.on_path(0, True)

    def tick(t: float, x: float, y: float) -> PublishStatus:
        now[0] = round(t * 1e9)
        actions = loop.on_odometry(now[0], np.array([x, y, 0.0]), True)  # tick 0: at t0
        actions += loop.on_timer(True) if t > 0 else []
        return next(a for a in actions if isinstance(a, PublishStatus))

    far = tick(0.0, 0.0, 0.0)  # at t = 0 the moving disc is 3 m away
    assert far.level == Level.OK and far.message == "QP_Solved"
    static = tick(1.0, 2.05, 0.0)  # robot disc (r 0.1) 0.25 m into the static disc
    assert static.level == Level.ERROR and static.message.startswith(f"{IN_OBSTACLE}: ")
    assert "QP_Solved" in static.message and static.status.clearance == pytest.approx(-0.25)
    moving = tick(3.0, 0.0, 0.1)  # the moving disc is at (0, 0) at 3 s
    assert moving.level == Level.ERROR and moving.status.clearance == pytest.approx(-0.2)
    assert status_float(moving.status.to_values(), StatusKey.CLEARANCE) == pytest.approx(-0.2)
    assert tick(3.1, 1.0, 1.0).level == Level.OK  # out again
    assert tick_level("brake", "x", 1.0) == (Level.ERROR, "x")  # the brake stays ERROR


def test_the_batch_rollout_reports_the_ticks_in_an_obstacle(crossing: Scenario) -> None:
    result = run_rollout(crossing.replace(steps=20), 0)
    world = World(crossing.world)
    gaps = [world.clearance_at(m, k * crossing.dt) for k, m in enumerate(result.measurements)]
    inside = [k for k, gap in enumerate(gaps) if gap < 0.0]
    assert inside and min(inside) > 5  # entered mid-run, not at the start
    assert result.extra["in_obstacle_ticks"] == len(inside)
    levels = result.extra["levels"].tolist()
    assert [k for k, level in enumerate(levels) if level == Level.ERROR] == inside
    assert all(not f for f in result.fallback)  # the solver itself said nothing
    assert cells.rollout_record(result)["ticks_in_obstacle"] == len(inside)
