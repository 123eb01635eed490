"""The rosbag2 MCAP writer, readers and the recovery of a killed recorder's bag."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from mcap.reader import make_reader

from wifi_nmpc_bringup.bags.bagfile import (
    BagWriter,
    default_qos_profile,
    read_messages,
    read_raw,
    recover_bag,
    ros2_typestore,
)
from wifi_nmpc_bringup.bags.recovery import main as recover_main
from wifi_nmpc_common.errors import BagError

TWIST = "geometry_msgs/msg/Twist"


def _twist_bytes(x: float) -> bytes:
    store = ros2_typestore()
    vector = store.types["geometry_msgs/msg/Vector3"]
    message = store.types[TWIST](
        linear=vector(x=x, y=0.0, z=0.0), angular=vector(x=0.0, y=0.0, z=-x)
    )
    return bytes(store.serialize_cdr(message, TWIST))


def _write(path: Path, count: int, close: bool = True) -> BagWriter:
    writer = BagWriter(path, flush_period=1e-3)
    writer.add_topic("/cmd_vel", TWIST, [default_qos_profile("best_effort", 1)])
    for i in range(count):
        writer.write("/cmd_vel", 1_000_000_000 + i * 100_000_000, _twist_bytes(float(i)))
    if close:
        writer.close()
    return writer


def test_bag_is_read_by_anyreader_and_mcap(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    _write(bag, 50)
    assert (bag / "metadata.yaml").is_file()
    messages = list(read_messages(bag))
    assert [m.message.linear.x for m in messages] == [float(i) for i in range(50)]
    assert all(m.msgtype == TWIST for m in messages)
    with open(bag / "bag_0.mcap", "rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == 50
        schema = next(iter(summary.schemas.values()))
        assert schema.encoding == "ros2msg" and schema.name == TWIST
        channel = next(iter(summary.channels.values()))
        assert channel.message_encoding == "cdr"
        assert "best_effort" in channel.metadata["offered_qos_profiles"]
    topics, raw = read_raw(bag)
    assert topics[0].offered_qos_profiles[0]["reliability"] == "best_effort"
    assert len(raw) == 50


def test_existing_directory_is_refused(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="exists already"):
        BagWriter(tmp_path)


def test_unknown_type_is_refused(tmp_path: Path) -> None:
    writer = BagWriter(tmp_path / "bag")
    with pytest.raises(BagError, match="unknown message type"):
        writer.add_topic("/x", "no_pkg/msg/Nothing")
    writer.close()


def test_killed_bag_is_recovered_but_for_the_unflushed_tail(tmp_path: Path) -> None:
    bag = tmp_path / "killed"
    writer = _write(bag, 40, close=False)
    writer.flush()
    # the file as a SIGKILL leaves it: flushed chunks, no summary, half a record at the end
    snapshot = tmp_path / "snapshot"
    shutil.copytree(bag, snapshot)
    writer.close()
    damaged = snapshot / "killed_0.mcap"
    damaged.write_bytes(damaged.read_bytes() + b"\x05\x40\x00")  # a torn record header
    with pytest.raises(BagError):
        list(read_messages(snapshot))
    result = recover_bag(snapshot)
    assert result.truncated
    assert result.messages == 40
    assert [m.message.linear.x for m in read_messages(snapshot)] == [float(i) for i in range(40)]
    assert (snapshot / "killed_0.mcap.damaged").is_file()


def test_recover_cli_reports_and_rejects_missing_bag(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert recover_main([str(tmp_path / "absent")]) == 2
    assert "not a directory" in capsys.readouterr().err
    bag = tmp_path / "ok"
    _write(bag, 3)
    assert recover_main([str(bag), "--output", str(tmp_path / "copy")]) == 0
    assert "3 messages" in capsys.readouterr().out
    assert len(list(read_messages(tmp_path / "copy"))) == 3


@pytest.mark.ros
def test_channels_carry_rosbag2s_topic_type_hash(tmp_path: Path, ros_domain_id: int) -> None:
    """Each channel has rosbag2's ``topic_type_hash`` entry: the hash rmw reports."""
    import rclpy
    from geometry_msgs.msg import Twist
    from rclpy.context import Context
    from rclpy.node import Node

    bag = tmp_path / "bag"
    _write(bag, 3)
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    try:
        node = Node("hash_probe", context=context)
        node.create_publisher(Twist, "/probe_twist", 1)
        (info,) = node.get_publishers_info_by_topic("/probe_twist")
        offered_hash = str(info.topic_type_hash)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    assert offered_hash.startswith("RIHS01_")
    with open(bag / "bag_0.mcap", "rb") as stream:
        summary = make_reader(stream).get_summary()
        assert summary is not None
        (channel,) = summary.channels.values()
    assert channel.metadata["topic_type_hash"] == offered_hash
    # metadata.yaml says the same, and a recovered bag keeps it
    topics, _ = read_raw(bag)
    assert topics[0].type_hash == offered_hash
    result = recover_bag(bag, tmp_path / "copy")
    with open(result.path / "copy_0.mcap", "rb") as stream:
        summary = make_reader(stream).get_summary()
        assert summary is not None
        (channel,) = summary.channels.values()
    assert channel.metadata["topic_type_hash"] == offered_hash


def test_reading_an_absent_topic_yields_nothing(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    _write(bag, 3)
    assert list(read_messages(bag, ["/not_recorded"])) == []
    assert len(list(read_messages(bag, ["/cmd_vel"]))) == 3
