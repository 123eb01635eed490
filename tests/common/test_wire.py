"""The wire contract: records, statuses, stamps and poses encode and decode to the same values."""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest

from wifi_nmpc_common.wire import (
    NS,
    ODOM_LINK,
    PACKET_RECORD_FIELDS,
    ControllerStatus,
    PacketRecord,
    StatusKey,
    link_names,
    ns_to_sec_nanosec,
    ns_to_seconds,
    obstacle_names,
    quaternion_of_yaw,
    read_obstacles,
    seconds_to_ns,
    stamp_to_ns,
    status_float,
    status_tick,
    yaw_of,
)


@dataclass
class _Stamp:
    sec: int
    nanosec: int


@dataclass
class _Quaternion:
    x: float
    y: float
    z: float
    w: float


def test_record_field_order_is_the_published_layout() -> None:
    assert PACKET_RECORD_FIELDS == (
        "link_index",
        "seq",
        "arrival_time",
        "delay",
        "dropped",
        "delivery_time",
        "clock_origin",
        "reason",
    )


def test_record_round_trips_through_float_data() -> None:
    record = PacketRecord(1, 7, 0.102, 0.0021, False, 0.1041, 12.5)
    data = record.to_data()
    assert len(data) == len(PACKET_RECORD_FIELDS)
    assert PacketRecord.from_data(data) == record
    assert record.delivered
    assert record.delivery_ns() == round((12.5 + 0.1041) * NS)


def test_dropped_record_has_no_delivery() -> None:
    record = PacketRecord(0, 3, 0.3, math.nan, True, math.nan)
    decoded = PacketRecord.from_data(record.to_data())
    assert decoded is not None and decoded.dropped and not decoded.delivered
    assert decoded.delivery_ns() is None
    assert math.isnan(decoded.delay)


def test_short_data_is_no_record_and_six_fields_read_with_origin_zero() -> None:
    assert PacketRecord.from_data([0.0, 1.0, 2.0]) is None
    old = PacketRecord.from_data([0.0, 1.0, 0.5, 0.01, 0.0, 0.51])
    assert old is not None and old.clock_origin == 0.0
    assert old.delivery_ns() == round(0.51 * NS)


def test_status_values_carry_every_key_and_decode() -> None:
    status = ControllerStatus(
        tick=4,
        tick_ns=400_000_000,
        send_ns=402_000_000,
        odom_ns=400_000_000,
        solve_time=0.0031,
        success=True,
        fallback="",
        cost=1.5,
        v=0.3,
        omega=-0.2,
        margin_obstacle=0.01,
    )
    values = status.to_values()
    assert set(values) == {key.value for key in StatusKey}
    assert all(type(key) is str for key in values)
    assert values["tick_time"] == "0.400000000"
    assert values["success"] == "true"
    assert status_tick(values) == (4, 402_000_000)
    assert status_float(values, StatusKey.SOLVE_TIME) == pytest.approx(0.0031)
    assert math.isnan(status_float({}, StatusKey.SOLVE_TIME))
    assert status_tick({"send_time": "1.0"}) is None
    assert status_tick({"tick": "2"}) == (2, None)


@pytest.mark.parametrize("ns", [0, 1, NS - 1, NS, 12 * NS + 345_678_901])
def test_stamps_round_trip(ns: int) -> None:
    sec, nanosec = ns_to_sec_nanosec(ns)
    assert 0 <= nanosec < NS
    assert stamp_to_ns(_Stamp(sec, nanosec)) == ns
    assert seconds_to_ns(ns_to_seconds(ns)) == ns


@pytest.mark.parametrize("yaw", [0.0, 0.5, -1.2, math.pi - 1e-6, -math.pi + 1e-6])
def test_yaw_round_trips_through_the_quaternion(yaw: float) -> None:
    q = _Quaternion(*quaternion_of_yaw(yaw))
    assert q.x == 0.0 and q.y == 0.0
    assert math.isclose(q.z**2 + q.w**2, 1.0)
    assert yaw_of(q) == pytest.approx(yaw, abs=1e-12)


def test_obstacle_state_layout_is_checked_names_and_lengths() -> None:
    names = obstacle_names(2)
    assert names == ["moving_0", "moving_1"]
    centres, velocities = read_obstacles(names, [(1.0, 2.0), (3, 4)], [(0.1, 0.2), (0.3, 0.4)])
    assert centres == [(1.0, 2.0), (3.0, 4.0)] and velocities == [(0.1, 0.2), (0.3, 0.4)]
    with pytest.raises(ValueError, match=r"moving_0 \.\. moving_M-1"):
        read_obstacles(["disc", "moving_1"], [(0, 0)] * 2, [(0, 0)] * 2)
    with pytest.raises(ValueError, match="2 obstacles, 1 / 2 values"):
        read_obstacles(names, [(0, 0)], [(0, 0)] * 2)


def test_link_names_give_the_record_indices() -> None:
    assert link_names(False, False) == ["cmd"]
    assert link_names(True, False).index("odom") == ODOM_LINK
    assert link_names(False, True) == ["cmd", "obstacles"]
    assert link_names(True, True) == ["cmd", "odom", "obstacles"]


def test_a_skipped_tick_has_no_send_time_or_odometry_stamp() -> None:
    status = ControllerStatus(3, 300, None, None, math.nan, False, "no_odometry", math.nan, 0, 0)
    values = status.to_values()
    assert values[StatusKey.SEND_TIME] == "nan" and values[StatusKey.ODOM_STAMP] == "nan"
    assert status_tick(values) == (3, None)
