"""Faults of a running graph: stop signals, a shared domain, forged messages, exposure.

Each test has its own ROS_DOMAIN_ID (conftest) and runs a few seconds of simulated time.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

from wifi_nmpc_bringup.graph.orchestrate import prepare_graph_run
from wifi_nmpc_common.ament import find_executable
from wifi_nmpc_common.dds_domain import process_tree, socket_inodes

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


def _wait_for(predicate, timeout: float, what: str) -> None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.1)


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
    sig: signal.Signals, tmp_path: Path, ros_env: dict[str, str]
) -> None:
    # no --domain-id: the run picks a free domain of its own
    run = _orchestrate(tmp_path, ros_env, "S2", "--duration", "60", "--output", str(tmp_path))
    try:
        _wait_for(lambda: "plant up" in _log(tmp_path), 120.0, "the graph to come up")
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


def test_sigterm_to_experiment_stops_its_workers(tmp_path: Path) -> None:
    run = subprocess.Popen(
        [sys.executable, "-m", "wifi_nmpc_bringup.experiments.run", "--scenarios", "S2",
         "--rollouts", "64", "--workers", "2", "--output", str(tmp_path), "--no-figures",
         "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )  # fmt: skip
    try:
        _wait_for(lambda: len(process_tree([run.pid])) >= 3, 60.0, "the workers")
        workers = process_tree([run.pid]) - {run.pid}
        time.sleep(1.0)  # the workers are busy (calibration, rollouts: 8 took ~1 s alone)
        run.send_signal(signal.SIGTERM)
        _, err = run.communicate(timeout=30.0)
    finally:
        if run.poll() is None:
            os.killpg(run.pid, signal.SIGKILL)
    assert run.returncode == 130, err
    assert "Traceback" not in err
    _wait_for(lambda: not _alive(workers), 10.0, "the workers to end")


def test_a_domain_with_foreign_participants_is_refused(
    processes: ProcessPool, tmp_path: Path, watched_env: dict[str, str], watched_domain: int
) -> None:
    foreign = processes.start(
        "foreign", [sys.executable, "-c", _PUBLISHER, "idle"], ROS_DOMAIN_ID=str(watched_domain)
    )
    _wait_for(lambda: "forger ready" in foreign.log_text(), 30.0, "the foreign participant")
    done = subprocess.run(
        [sys.executable, "-m", "wifi_nmpc_bringup.graph.orchestrate", "S2", "--duration", "2",
         "--output", str(tmp_path), "--domain-id", str(watched_domain)],
        env=watched_env, capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert done.returncode == 2, done.stdout + done.stderr
    assert "foreign participants" in done.stderr
    assert not list(tmp_path.glob("*/logs/*.log"))  # no node was started


def test_a_foreign_participant_joining_fails_the_run(
    processes: ProcessPool, tmp_path: Path, watched_env: dict[str, str], watched_domain: int
) -> None:
    run = _orchestrate(
        tmp_path, watched_env, "S2", "--duration", "60", "--output", str(tmp_path),
        "--domain-id", str(watched_domain),
    )  # fmt: skip
    try:
        _wait_for(lambda: "plant up" in _log(tmp_path), 120.0, "the graph to come up")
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


def test_a_clock_jump_ends_the_link_emulator(processes: ProcessPool, tmp_path: Path) -> None:
    link = processes.start(
        "link", _node_command(tmp_path, "wifi6_link_emulator", "link_emulator_node")
    )
    _wait_for(lambda: "ready;" in link.log_text(), 60.0, "the link emulator")
    processes.python("forger", "-c", _PUBLISHER, "clock")
    _wait_for(lambda: link.returncode is not None, 60.0, "the link emulator to end")
    assert link.returncode == 1, link.log_text()
    assert "/clock jumped" in link.log_text() and "Traceback" not in link.log_text()


def test_forged_records_and_statuses_do_not_crash_the_plant(
    processes: ProcessPool, tmp_path: Path
) -> None:
    plant = processes.start("plant", _node_command(tmp_path, "unicycle_sim", "plant_node"))
    _wait_for(lambda: "ready;" in plant.log_text(), 60.0, "the plant")
    forger = processes.python("forger", "-c", _PUBLISHER, "records")
    _wait_for(lambda: "forger ready" in forger.log_text(), 30.0, "the forger")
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


def test_nodes_bind_only_loopback(processes: ProcessPool) -> None:
    node = processes.python("probe", "-c", _PUBLISHER, "records")
    _wait_for(lambda: "forger ready" in node.log_text(), 30.0, "the node")
    time.sleep(1.0)
    addresses = _udp_addresses(node.popen.pid)
    assert addresses
    # /proc/net/udp: little-endian hex; 0100007F = 127.0.0.1, 010000EF = 239.0.0.1 range
    for address in addresses:
        first_octet = int(address[-2:], 16)
        assert first_octet == 127 or 224 <= first_octet <= 239, addresses
