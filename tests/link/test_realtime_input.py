"""The link emulator's real-time input (ros_realtime): off the executor, with message info.

A sender's packets lost before the link took them are counted as input overflow on
either executor (rclpy 7.1.5's EventsExecutor cannot pass message info; the input
thread takes it itself). The loss is made certain, not timed: the link is stopped
(SIGSTOP) while the sender publishes far more than its writer's history keeps.
"""

from __future__ import annotations

import json
import signal
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

from wifi_nmpc_common.ament import find_executable
from wifi_nmpc_common.processes import stop_process

if TYPE_CHECKING:
    from conftest import ProcessPool

_SENDER = r"""
import json, os, sys, time, rclpy
from geometry_msgs.msg import Twist
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray
rclpy.init()
node = rclpy.create_node("sender")
count, go = int(sys.argv[1]), sys.argv[2]
records = []
sub = node.create_subscription(
    Float64MultiArray, "/wifi/latency", lambda m: records.append(list(m.data)),
    QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE))
pub = node.create_publisher(Twist, "/wifi/cmd_vel_tx", 10)  # the writer keeps 10
while pub.get_subscription_count() < 1 or sub.get_publisher_count() < 1:
    rclpy.spin_once(node, timeout_sec=0.05)
pub.publish(Twist())  # one packet first: the link has the sender's sequence base
while not records:
    rclpy.spin_once(node, timeout_sec=0.1)
print("base taken", flush=True)
while not os.path.exists(go):  # the test has stopped the link
    time.sleep(0.01)
for _ in range(count - 1):
    pub.publish(Twist())
print("sent", flush=True)
deadline = time.monotonic() + 30.0
while time.monotonic() < deadline and (not records or records[-1][1] + 1 < count):
    rclpy.spin_once(node, timeout_sec=0.1)
reasons = {}
for r in records:
    reasons[int(r[7])] = reasons.get(int(r[7]), 0) + 1
print("sender done", json.dumps({"records": len(records), "seqs": len({r[1] for r in records}),
      "reasons": reasons}), flush=True)
while rclpy.ok():
    rclpy.spin_once(node, timeout_sec=0.1)
"""


@pytest.mark.parametrize("executor", ["single", "events"])
def test_real_time_input_overflow_is_counted_on_either_executor(
    processes: ProcessPool,
    tmp_path: Path,
    executor: str,
    wait_for: Callable[[Callable[[], object], float, str], None],
    cmd_link_counters: Callable[[str], tuple[int, ...]],
) -> None:
    count = 500
    link = processes.start(
        "link",
        [str(find_executable("wifi6_link_emulator", "link_emulator_node")), "--ros-args",
         "-p", "cmd.depth:=1", "-p", f"executor:={executor}"],
    )  # fmt: skip
    wait_for(lambda: "ready;" in link.log_text(), 60.0, "the link emulator")
    assert "input overflow not counted" not in link.log_text()
    go = tmp_path / "go"
    sender = processes.python("sender", "-c", _SENDER, str(count), str(go))
    wait_for(lambda: "base taken" in sender.log_text(), 60.0, "the first packet")
    link.popen.send_signal(signal.SIGSTOP)
    try:
        go.touch()
        wait_for(lambda: "sent" in sender.log_text(), 30.0, "the burst")
        time.sleep(0.5)
    finally:
        link.popen.send_signal(signal.SIGCONT)
    wait_for(lambda: "sender done" in sender.log_text(), 60.0, "the records")
    seen = json.loads(sender.log_text().split("sender done", 1)[1].splitlines()[0])
    assert stop_process(link) == 0
    taken_in, delivered, dropped, model, cap, overflow, flight = cmd_link_counters(link.log_text())
    # every packet sent is in: taken (at most the writer's 10 after the stop) or overflow
    assert taken_in == count == delivered + dropped + flight
    assert overflow >= count - 1 - 10 and dropped == model + cap + overflow
    assert seen["records"] == seen["seqs"] == count, seen
    assert seen["reasons"].get("3") == overflow, seen
