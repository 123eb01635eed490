"""Faults of a running graph: stop signals, a shared domain, forged messages, exposure.

Each test has its own ROS_DOMAIN_ID (conftest) and runs a few seconds of simulated time.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

from wifi_nmpc_bringup.bags.analysis import analyse_bag, read_bag_data
from wifi_nmpc_bringup.graph.orchestrate import prepare_graph_run
from wifi_nmpc_common.ament import find_executable
from wifi_nmpc_common.dds_domain import owned_domain, process_tree, socket_inodes
from wifi_nmpc_common.processes import stop_process
from wifi_nmpc_common.wire import IN_OBSTACLE, StatusKey, status_float

if TYPE_CHECKING:
    from conftest import ProcessPool

pytestmark = pytest.mark.ros

# a participant that publishes whatever it is told on a topic until it is stopped
_PUBLISHER = r"""
import math, sys, time, rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray
rclpy.init()
node = rclpy.create_node("forger")
what = sys.argv[1]
if what == "clock":
    pub = node.create_publisher(Clock, "/clock", 10)
elif what == "records":
    pub = node.create_publisher(Float64MultiArray, "/wifi/latency", 10)
    status = node.create_publisher(DiagnosticArray, "/controller/status", 10)
print("forger ready", flush=True)
step = 0
while rclpy.ok():
    step += 1
    if what == "clock":
        msg = Clock()
        # every 20th message a jump far into the future: whenever the subscriber
        # matched, it sees a normal step and then a jump (or the jump, then back)
        seconds = 1.0e6 if step % 20 == 0 else 0.1 * step
        msg.clock.sec, msg.clock.nanosec = int(seconds), int((seconds % 1) * 1e9)
        pub.publish(msg)
    elif what == "records":
        pub.publish(Float64MultiArray(data=[math.nan, math.inf, -1.0, 1e300]))
        pub.publish(Float64MultiArray(data=[0.0, 1e300, 0.1, 0.0, 0.0, 0.1, 0.0, 7.0]))
        kv = [KeyValue(key="tick", value="abc"), KeyValue(key="send_time", value="x")]
        status.publish(DiagnosticArray(status=[DiagnosticStatus(name="controller", values=kv)]))
    rclpy.spin_once(node, timeout_sec=0.05)
"""


# a sender that bursts Twists at 1 kHz into the link's input and counts the link's records
_BURST = r"""
import json, sys, time, rclpy
from geometry_msgs.msg import Twist
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray
rclpy.init()
node = rclpy.create_node("burst")
count = int(sys.argv[1])
records = []
sub = node.create_subscription(
    Float64MultiArray, "/wifi/latency", lambda m: records.append(list(m.data)),
    QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE))
pub = node.create_publisher(Twist, "/wifi/cmd_vel_tx", 10)
while pub.get_subscription_count() < 1 or sub.get_publisher_count() < 1:
    rclpy.spin_once(node, timeout_sec=0.05)
pub.publish(Twist())  # one packet first: the link has the sender's sequence base
while not records:
    rclpy.spin_once(node, timeout_sec=0.1)
for _ in range(count - 1):  # 1 kHz: far above what the link takes in (sim_settle)
    pub.publish(Twist())
    time.sleep(0.001)
deadline = time.monotonic() + 20.0
while time.monotonic() < deadline and records[-1][1] + 1 < count:
    rclpy.spin_once(node, timeout_sec=0.1)
reasons = {}
for r in records:
    reasons[int(r[7])] = reasons.get(int(r[7]), 0) + 1
print("burst done", json.dumps({"records": len(records), "seqs": len({r[1] for r in records}),
      "last_seq": records[-1][1], "reasons": reasons}), flush=True)
while rclpy.ok():
    rclpy.spin_once(node, timeout_sec=0.1)
"""


def _alive(pids: set[int]) -> set[int]:
    alive = set()
    for pid in pids:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            alive.add(pid)
    return alive


def _orchestrate(tmp_path: Path, env: dict[str, str], *args: str) -> subprocess.Popen[str]:
    log = open(tmp_path / "orchestrate.log", "w")  # noqa: SIM115 - the child holds it
    return subprocess.Popen(
        [sys.executable, "-m", "wifi_nmpc_bringup.graph.orchestrate", *args],
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )


def _log(tmp_path: Path) -> str:
    return (tmp_path / "orchestrate.log").read_text()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_stop_signal_to_orchestrate_stops_every_child_and_closes_the_bag(
    sig: signal.Signals,
    tmp_path: Path,
    ros_env: dict[str, str],
    wait_for: Callable[[Callable[[], object], float, str], None],
) -> None:
    # no --domain-id: the run picks a free domain of its own
    run = _orchestrate(tmp_path, ros_env, "S2", "--duration", "60", "--output", str(tmp_path))
    try:
        wait_for(lambda: "plant up" in _log(tmp_path), 120.0, "the graph to come up")
        children = process_tree([run.pid]) - {run.pid}
        assert len(children) >= 4  # recorder, link, controller, plant
        run.send_signal(sig)
        assert run.wait(timeout=60.0) == 1
    finally:
        if run.poll() is None:
            os.killpg(run.pid, signal.SIGKILL)
    assert _alive(children) == set(), _log(tmp_path)
    assert "interrupted" in _log(tmp_path)
    bags = list(tmp_path.glob("S2_*/bag"))
    assert len(bags) == 1 and (bags[0] / "metadata.yaml").is_file()  # closed as by Ctrl-C


def test_sigterm_to_experiment_stops_its_workers(
    tmp_path: Path, wait_for: Callable[[Callable[[], object], float, str], None]
) -> None:
    run = subprocess.Popen(
        # long enough (about 10^5 solves) that the signal always finds it running
        [sys.executable, "-m", "wifi_nmpc_bringup.experiments.run", "--scenarios", "S2",
         "--rollouts", "64", "--steps", "2000", "--workers", "2", "--output", str(tmp_path),
         "--no-figures", "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )  # fmt: skip
    try:
        wait_for(lambda: len(process_tree([run.pid])) >= 3, 60.0, "the workers")
        workers = process_tree([run.pid]) - {run.pid}
        time.sleep(1.0)  # the workers are busy (calibration, rollouts)
        run.send_signal(signal.SIGTERM)
        _, err = run.communicate(timeout=30.0)
    finally:
        if run.poll() is None:
            os.killpg(run.pid, signal.SIGKILL)
    assert run.returncode == 130, err
    assert "Traceback" not in err
    wait_for(lambda: not _alive(workers), 10.0, "the workers to end")


def test_a_domain_with_foreign_participants_is_refused(
    processes: ProcessPool,
    tmp_path: Path,
    watched_env: dict[str, str],
    watched_domain: int,
    wait_for: Callable[[Callable[[], object], float, str], None],
) -> None:
    foreign = processes.start(
        "foreign", [sys.executable, "-c", _PUBLISHER, "idle"], ROS_DOMAIN_ID=str(watched_domain)
    )
    wait_for(lambda: "forger ready" in foreign.log_text(), 30.0, "the foreign participant")
    done = subprocess.run(
        [sys.executable, "-m", "wifi_nmpc_bringup.graph.orchestrate", "S2", "--duration", "2",
         "--output", str(tmp_path), "--domain-id", str(watched_domain)],
        env=watched_env, capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert done.returncode == 2, done.stdout + done.stderr
    assert "foreign participants" in done.stderr
    assert not list(tmp_path.glob("*/logs/*.log"))  # no node was started


@pytest.mark.parametrize(("low", "high"), [(101, 214), (215, 232)])
def test_a_foreign_participant_on_a_domain_above_100_is_refused(
    low: int,
    high: int,
    processes: ProcessPool,
    tmp_path: Path,
    ros_env: dict[str, str],
    wait_for: Callable[[Callable[[], object], float, str], None],
) -> None:
    # 101..214: ports among the ephemeral ones (the participant's unicast pair counts)
    with owned_domain(None, low, high) as domain:
        pass
    foreign = processes.start(
        "foreign", [sys.executable, "-c", _PUBLISHER, "idle"], ROS_DOMAIN_ID=str(domain)
    )
    wait_for(lambda: "forger ready" in foreign.log_text(), 30.0, "the foreign participant")
    done = subprocess.run(
        [sys.executable, "-m", "wifi_nmpc_bringup.graph.orchestrate", "S2", "--duration", "2",
         "--output", str(tmp_path), "--domain-id", str(domain)],
        env={**ros_env, "ROS_DOMAIN_ID": str(domain)}, capture_output=True, text=True,
        timeout=120, check=False,
    )  # fmt: skip
    assert done.returncode == 2, done.stdout + done.stderr
    assert f"ROS domain {domain} has foreign participants" in done.stderr


def test_a_foreign_participant_joining_fails_the_run(
    processes: ProcessPool,
    tmp_path: Path,
    watched_env: dict[str, str],
    watched_domain: int,
    wait_for: Callable[[Callable[[], object], float, str], None],
) -> None:
    run = _orchestrate(
        tmp_path, watched_env, "S2", "--duration", "60", "--output", str(tmp_path),
        "--domain-id", str(watched_domain),
    )  # fmt: skip
    try:
        wait_for(lambda: "plant up" in _log(tmp_path), 120.0, "the graph to come up")
        processes.start(
            "foreign", [sys.executable, "-c", _PUBLISHER, "idle"], ROS_DOMAIN_ID=str(watched_domain)
        )
        assert run.wait(timeout=60.0) == 1
    finally:
        if run.poll() is None:
            os.killpg(run.pid, signal.SIGKILL)
    assert "joined ROS domain" in _log(tmp_path)


def _node_command(tmp_path: Path, package: str, executable: str) -> list[str]:
    run = prepare_graph_run("S2", tmp_path, "sim", 2.0)
    return [str(find_executable(package, executable)), "--ros-args", "--params-file",
            str(run.params_file)]  # fmt: skip


def test_a_clock_jump_ends_the_link_emulator(
    processes: ProcessPool,
    tmp_path: Path,
    wait_for: Callable[[Callable[[], object], float, str], None],
) -> None:
    link = processes.start(
        "link", _node_command(tmp_path, "wifi6_link_emulator", "link_emulator_node")
    )
    wait_for(lambda: "ready;" in link.log_text(), 60.0, "the link emulator")
    processes.python("forger", "-c", _PUBLISHER, "clock")
    wait_for(lambda: link.returncode is not None, 60.0, "the link emulator to end")
    assert link.returncode == 1, link.log_text()
    assert "/clock jumped" in link.log_text() and "Traceback" not in link.log_text()


def test_forged_records_and_statuses_do_not_crash_the_plant(
    processes: ProcessPool,
    tmp_path: Path,
    wait_for: Callable[[Callable[[], object], float, str], None],
) -> None:
    plant = processes.start("plant", _node_command(tmp_path, "unicycle_sim", "plant_node"))
    wait_for(lambda: "ready;" in plant.log_text(), 60.0, "the plant")
    forger = processes.python("forger", "-c", _PUBLISHER, "records")
    wait_for(lambda: "forger ready" in forger.log_text(), 30.0, "the forger")
    time.sleep(3.0)  # ~60 forged records and statuses
    assert plant.returncode is None, plant.log_text()
    assert "Traceback" not in plant.log_text()


def _udp_addresses(pid: int) -> set[str]:
    inodes = socket_inodes(process_tree([pid]))
    found = set()
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            if int(fields[9]) in inodes:
                found.add(fields[1].rsplit(":", 1)[0])
    return found


def test_nodes_bind_only_loopback(
    processes: ProcessPool, wait_for: Callable[[Callable[[], object], float, str], None]
) -> None:
    node = processes.python("probe", "-c", _PUBLISHER, "records")
    wait_for(lambda: "forger ready" in node.log_text(), 30.0, "the node")
    time.sleep(1.0)
    addresses = _udp_addresses(node.popen.pid)
    assert addresses
    # /proc/net/udp: little-endian hex; 0100007F = 127.0.0.1, 010000EF = 239.0.0.1 range
    for address in addresses:
        first_octet = int(address[-2:], 16)
        assert first_octet == 127 or 224 <= first_octet <= 239, addresses


def test_input_overflow_is_recorded_and_the_counters_reconcile(
    processes: ProcessPool,
    wait_for: Callable[[Callable[[], object], float, str], None],
    cmd_link_counters: Callable[[str], tuple[int, ...]],
) -> None:
    count = 3000
    # in simulated time each arrival waits sim_settle: the link takes in at most 200 per s
    link = processes.start(
        "link",
        [str(find_executable("wifi6_link_emulator", "link_emulator_node")), "--ros-args",
         "-p", "cmd.depth:=1", "-p", "use_sim_time:=true", "-p", "sim_settle:=0.005"],
    )  # fmt: skip
    wait_for(lambda: "ready;" in link.log_text(), 60.0, "the link emulator")
    burst = processes.python("burst", "-c", _BURST, str(count))
    wait_for(lambda: "burst done" in burst.log_text(), 90.0, "the burst")
    seen = json.loads(burst.log_text().split("burst done", 1)[1].splitlines()[0])
    assert stop_process(link) == 0
    # the link's own counters: every packet sent is in, as taken in or as input overflow
    taken_in, delivered, dropped, model, cap, overflow, flight = cmd_link_counters(link.log_text())
    assert taken_in == count == delivered + dropped + flight  # (no /clock: delayed ones wait)
    assert dropped == model + cap + overflow and cap == 0
    assert overflow > count // 2, "the burst did not overflow the input (depth 1)"
    # one record per packet, the overflow ones with reason INPUT_OVERFLOW
    assert seen["records"] == seen["seqs"] == count and seen["last_seq"] == count - 1, seen
    expected = {"0": delivered + flight, "1": model, "3": overflow}
    assert seen["reasons"] == {k: v for k, v in expected.items() if v}, seen


def test_a_robot_driven_into_an_obstacle_reports_error_and_the_counters_reconcile(
    tmp_path: Path, ros_env: dict[str, str], crossing_file: Path
) -> None:
    # a disc crossing the path at 4 m/s, too fast to avoid (the batch controller, which
    # is told of it, still enters it), about 1.4 s in
    scenario = crossing_file
    done = subprocess.run(
        [sys.executable, "-m", "wifi_nmpc_bringup.graph.orchestrate", str(scenario),
         "--time-mode", "sim", "--duration", "3", "--output", str(tmp_path)],
        env=ros_env, capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr
    assert "ticks IN OBSTACLE" in done.stdout
    bag = next(tmp_path.glob("S1crossing_*/bag"))
    statuses = read_bag_data(bag).status
    inside = [s for s in statuses if status_float(s, StatusKey.CLEARANCE) < 0.0]
    assert inside, "the robot never entered the disc"
    assert all(s["level"] == "2" and s["message"].startswith(IN_OBSTACLE) for s in inside)
    outside = [s for s in statuses if status_float(s, StatusKey.CLEARANCE) >= 0.0]
    assert all(not s["message"].startswith(IN_OBSTACLE) for s in outside)
    analysis = analyse_bag(bag)
    assert analysis.in_obstacle_ticks == len(inside)
    # every command the controller sent was numbered by the link, none overflowed
    assert analysis.ticks == analysis.link_in == len(statuses) and analysis.not_counted == 0
    assert analysis.input_overflow == 0 and analysis.missing_records == 0
