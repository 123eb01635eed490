"""``design --from-bag`` without the oracle: the run's sends and the robot's echoes."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from wifi6_link_emulator.scheduler import LinkScheduler
from wifi6_link_emulator.streams import contention_tables, rollout_link_rng
from wifi_nmpc_bringup.bags.bagfile import BagWriter, ros2_typestore
from wifi_nmpc_bringup.bags.commands import feedback_commands, match_echoes
from wifi_nmpc_bringup.config.scenario import load_scenario
from wifi_nmpc_bringup.design import main as design_main
from wifi_nmpc_bringup.twt_advice import advise_from_commands, bag_commands
from wifi_nmpc_common.errors import BagError
from wifi_nmpc_common.wire import NS, ControllerStatus

TWIST = "geometry_msgs/msg/Twist"
STAMPED = "geometry_msgs/msg/TwistStamped"
DIAGNOSTICS = "diagnostic_msgs/msg/DiagnosticArray"
SEND_OFFSET = 0.002
ORIGIN = 100.0  # [s] the node clock at the first tick
SOLVE = 0.001  # [s] the solve time the statuses carry


class _Messages:
    """Serialised messages of the types the bag holds."""

    def __init__(self) -> None:
        self.store = ros2_typestore()
        self.types = self.store.types

    def _stamp(self, seconds: float) -> object:
        ns = round(seconds * NS)
        return self.types["builtin_interfaces/msg/Time"](sec=ns // NS, nanosec=ns % NS)

    def _twist(self, v: float, omega: float) -> object:
        vector = self.types["geometry_msgs/msg/Vector3"]
        return self.types[TWIST](
            linear=vector(x=v, y=0.0, z=0.0), angular=vector(x=0.0, y=0.0, z=omega)
        )

    def twist(self, v: float, omega: float) -> bytes:
        return bytes(self.store.serialize_cdr(self._twist(v, omega), TWIST))

    def echo(self, v: float, omega: float, arrival: float) -> bytes:
        header = self.types["std_msgs/msg/Header"](stamp=self._stamp(arrival), frame_id="")
        message = self.types[STAMPED](header=header, twist=self._twist(v, omega))
        return bytes(self.store.serialize_cdr(message, STAMPED))

    def status(self, k: int, tick: float, send: float, v: float, omega: float) -> bytes:
        pair = self.types["diagnostic_msgs/msg/KeyValue"]
        status = ControllerStatus(
            tick=k, tick_ns=round(tick * NS), send_ns=round(send * NS), odom_ns=round(tick * NS),
            solve_time=SOLVE, success=True, fallback="", cost=0.0, v=v, omega=omega,
        )  # fmt: skip
        values = status.to_values()
        entry = self.types["diagnostic_msgs/msg/DiagnosticStatus"](
            level=0,
            name="controller",
            message="ok",
            hardware_id="",
            values=[pair(key=key, value=text) for key, text in values.items()],
        )
        header = self.types["std_msgs/msg/Header"](stamp=self._stamp(tick), frame_id="")
        message = self.types[DIAGNOSTICS](header=header, status=[entry])
        return bytes(self.store.serialize_cdr(message, DIAGNOSTICS))


def model_run(commands: int = 120) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(ticks, sends, arrivals (NaN: lost), commands) of S2's link with its wake schedule
    40 ms after the ticks (misaligned: the commands wait), on the node clock [s]."""
    link = load_scenario("S2").link.updated({"twt": {"phase": 0.04}})
    scheduler = LinkScheduler(link, rollout_link_rng(2, 0), contention_tables(link, 2))
    ticks = ORIGIN + np.arange(commands) * 0.1
    sends = ticks + SEND_OFFSET + 0.0004 * (np.arange(commands) % 3)  # the solve varies
    arrivals = np.full(commands, math.nan)
    for k, send in enumerate(sends):
        outcome = scheduler.transmit(float(send - ORIGIN))
        if outcome.delivered and k % 17 != 5:  # and some echoes never come back
            arrivals[k] = send + outcome.delay
    values = np.column_stack([0.1 + 0.001 * np.arange(commands), np.full(commands, -0.3)])
    return ticks, sends, arrivals, values


def write_run(
    path: Path, echoes: bool = True, nominal: float | None = None, clock: bool = False
) -> tuple[np.ndarray, ...]:
    """The model run as a bag: statuses (send_time: the send, or tick + ``nominal``),
    the commands on the tx topic (logged late, as a loaded recorder does) and echoes."""
    ticks, sends, arrivals, values = model_run()
    messages = _Messages()
    writer = BagWriter(path)
    writer.add_topic("/controller/status", DIAGNOSTICS)
    writer.add_topic("/wifi/cmd_vel_tx", TWIST)
    if clock:  # a simulated-time run (no message needed: the topic says it)
        writer.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    if echoes:
        writer.add_topic("/plant/cmd_received", STAMPED)
    events = []
    for k, (tick, send, arrival) in enumerate(zip(ticks, sends, arrivals, strict=True)):
        v, omega = (float(x) for x in values[k])
        stated = send if nominal is None else tick + nominal
        events.append((tick, "/controller/status", messages.status(k, tick, stated, v, omega)))
        events.append((send + 0.03, "/wifi/cmd_vel_tx", messages.twist(v, omega)))
        if echoes and math.isfinite(arrival):
            events.append((arrival, "/plant/cmd_received", messages.echo(v, omega, arrival)))
    for time, topic, data in sorted(events, key=lambda e: e[0]):
        writer.write(topic, round(time * NS), data)
    writer.close()
    return ticks, sends, arrivals


def test_the_sends_and_echoes_of_a_bag_give_the_runs_delays(tmp_path: Path) -> None:
    ticks, sends, arrivals = write_run(tmp_path / "bag")
    log = feedback_commands(tmp_path / "bag")
    assert np.allclose(log.sends, sends, atol=1e-9, rtol=0.0)
    assert np.array_equal(np.isnan(log.arrivals), np.isnan(arrivals))
    assert np.allclose(log.arrivals, arrivals, atol=1e-9, rtol=0.0, equal_nan=True)
    assert np.allclose(log.ticks, ticks, atol=1e-9, rtol=0.0)
    # the advice from the bag is the advice from the run's own delays
    scenario = load_scenario("S2")
    from_bag = advise_from_commands(*bag_commands(tmp_path / "bag", "feedback"), scenario)
    truth = advise_from_commands(sends, arrivals, ticks, scenario)
    assert from_bag.advice is not None and truth.advice is not None
    assert from_bag.source == "feedback"
    assert from_bag.advice.wake_offset == pytest.approx(truth.advice.wake_offset, abs=1e-6)
    assert from_bag.estimate.d_bar == pytest.approx(truth.estimate.d_bar, abs=1e-6)
    assert from_bag.estimate.d_bar > 0.03  # the commands waited for the schedule


def test_the_send_is_the_solve_when_later_than_the_nominal_send(tmp_path: Path) -> None:
    """Real time: the status's send_time is the tick; the command leaves after the solve."""
    ticks, _, arrivals = write_run(tmp_path / "real", nominal=0.0)
    log = feedback_commands(tmp_path / "real")
    assert np.allclose(log.sends, ticks + SOLVE, atol=1e-9, rtol=0.0)
    assert np.array_equal(np.isnan(log.arrivals), np.isnan(arrivals))
    # simulated time (the bag has /clock): the nominal send time, whatever the solve took
    ticks, _, _ = write_run(tmp_path / "sim", nominal=0.0, clock=True)
    assert np.allclose(feedback_commands(tmp_path / "sim").sends, ticks, atol=1e-9, rtol=0.0)


def test_a_bag_without_echoes_names_the_oracle(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    write_run(tmp_path / "bag", echoes=False)
    with pytest.raises(BagError, match="--oracle"):
        feedback_commands(tmp_path / "bag")
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text((Path(load_scenario("S2").source)).read_text(), encoding="utf-8")
    assert design_main(["--from-bag", str(tmp_path / "bag"), "--scenario", str(scenario)]) == 2
    error = capsys.readouterr().err.strip()
    assert "--oracle" in error and "\n" not in error


def test_an_echo_belongs_to_the_newest_send_of_its_values() -> None:
    sends = [(0.0, (1.0, 0.0)), (0.1, (1.0, 0.0)), (0.2, (2.0, 0.0))]
    echoes = [(0.15, (1.0, 0.0)), (0.25, (2.0, 0.0)), (0.3, (9.0, 9.0))]
    arrivals = match_echoes(sends, echoes)
    assert math.isnan(arrivals[0]) and arrivals[1] == 0.15 and arrivals[2] == 0.25
