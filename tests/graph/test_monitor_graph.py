"""The latency monitor in the graph: the robot's echoes, the status, the TWT renegotiation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from wifi_nmpc_bringup.bags.analysis import read_bag_data
from wifi_nmpc_bringup.batch.loop import run_rollout
from wifi_nmpc_bringup.config.calibration import calibrated_scenario
from wifi_nmpc_bringup.config.scenario import load_scenario
from wifi_nmpc_bringup.graph.orchestrate import run_graph
from wifi_nmpc_common.monitor_wire import MonitorKey
from wifi_nmpc_common.wire import CMD_LINK, CMD_RECEIVED_TOPIC, resolve_topic

pytestmark = pytest.mark.ros

DURATION = 5.0  # [s] simulated


def test_the_advice_renegotiates_a_misaligned_schedule(tmp_path: Path, ros_domain_id: int) -> None:
    scenario = load_scenario("S2advice")
    data = scenario.to_dict()
    data["link"]["twt"]["phase"] = 0.04  # the commands leave 38 ms before the service period
    data["monitor"]["advice_after"] = 1.5
    path = tmp_path / "S2advice_misaligned.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    result = run_graph(
        path, tmp_path, "sim", duration=DURATION, domain_id=ros_domain_id, progress=None
    )
    assert result.success, {n: p.read_text()[-2000:] for n, p in result.log_paths.items()}
    link_log = result.log_paths["link_emulator"].read_text()
    assert "TWT renegotiated" in link_log
    bag = read_bag_data(result.bag_path)
    echoes = bag.topic_counts[resolve_topic(CMD_RECEIVED_TOPIC)]  # "/plant/cmd_received"
    assert echoes >= 40  # the robot echoed the commands
    monitor = [s for s in bag.status if MonitorKey.SOURCE in s]
    assert monitor and {s[MonitorKey.SOURCE] for s in monitor} == {"feedback"}
    assert any(MonitorKey.ADVICE_WAKE_TIME in s for s in monitor)
    records = [r for r in bag.records if r.link_index == CMD_LINK]
    sends = np.array([r.arrival_time for r in records])
    delays = np.array([r.delay for r in records])
    assert np.nanmean(delays[sends < 1.5]) > 0.03
    assert np.nanmax(delays[sends > 2.0]) < 0.005
    # the batch loop follows the same advice at the same time
    resolved, _ = calibrated_scenario(load_scenario(path).replace(steps=round(DURATION / 0.1)))
    batch = run_rollout(resolved, 0)
    (when,) = batch.extra["monitor"]["renegotiations"]
    assert 1.5 <= when < 2.0
    assert np.nanmax(batch.delays[batch.send_times > 2.0]) < 0.005
