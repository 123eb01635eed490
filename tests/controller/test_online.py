"""OnlineMonitor: the robot's echoes matched to the sends, the emulator's records, the status."""

from __future__ import annotations

import math

import pytest

from wifi_mpc_controller.adaptation import DelayFigures
from wifi_mpc_controller.config import ControllerConfig
from wifi_mpc_controller.controller import make_controller
from wifi_mpc_controller.monitor_config import MonitorConfig
from wifi_mpc_controller.online import OnlineMonitor, node_monitor
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.monitor_wire import MonitorKey, monitor_values
from wifi_nmpc_common.wire import CMD_LINK, PacketRecord

START = DelayFigures(0.0, 0.0, 0.0)


def test_echoes_are_matched_to_the_sends_by_value() -> None:
    online = OnlineMonitor(MonitorConfig(enabled=True, source="feedback"), 0.1, START)
    for k in range(30):
        tick = 0.1 * k
        online.tick(tick)
        command = (0.1 + 0.01 * k, -0.2 + 0.003 * k)
        online.sent(k, tick + 0.002, command)
        if k % 10 != 9:  # every tenth command is lost
            online.echoed(*command, tick + 0.002 + 0.004)
    estimate = online.tick(3.0)
    assert estimate.samples == 27 and estimate.lost == 2  # the last loss is not due yet
    assert estimate.d_bar == pytest.approx(0.004)
    # an echo of a command never sent (or already matched) is ignored
    online.echoed(9.0, 9.0, 3.05)
    online.echoed(0.1, -0.2, 3.05)
    assert online.tick(3.1).samples == 27


def test_records_of_the_command_link_feed_the_oracle() -> None:
    online = OnlineMonitor(MonitorConfig(enabled=True, source="oracle"), 0.1, START)
    for k in range(12):
        online.tick(0.1 * k)
        send = 0.1 * k + 0.002
        delivered = k != 5
        delay = 0.003 if delivered else math.nan
        online.record(
            PacketRecord(
                CMD_LINK, k, send - 1.0, delay, not delivered, send - 1.0 + delay, 1.0
            ).to_data()
        )
        online.record(PacketRecord(1, k, send, 0.05, False, send + 0.05).to_data())  # odometry
    estimate = online.tick(1.2)
    assert estimate.source == "oracle" and estimate.samples == 11 and estimate.lost == 1
    assert estimate.d_bar == pytest.approx(0.003)
    values = monitor_values(online.status_values())
    assert values[MonitorKey.SOURCE] == "oracle" and float(values[MonitorKey.D_BAR]) > 0.0


def test_the_node_monitor_follows_the_section() -> None:
    controller = make_controller(ControllerConfig.from_dict({"variant": "tube"}))
    assert not node_monitor({}, controller).config.enabled
    assert node_monitor({}, controller).retunable is None
    online = node_monitor({"enabled": True, "source": "feedback"}, controller)
    assert online.retunable is not None
    with pytest.raises(ConfigError, match=r"^monitor\.window"):
        node_monitor({"enabled": True, "window": -1.0}, controller)
