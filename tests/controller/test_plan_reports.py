"""The robot's plan reports as the controller comes to know them
(``wifi_mpc_controller.plan_reports``): ordering, a lost report, a report newer than the
odometry's stamp held back, echoes matched to their plans; the batch loop's adapter and
the control loop's wiring (the graph's path)."""

from __future__ import annotations

import numpy as np
import pytest

from unicycle_sim.plan_buffer import StampedPlan
from unicycle_sim.plant import PlantConfig, UnicyclePlant
from wifi_mpc_controller.config import ControllerConfig
from wifi_mpc_controller.control_loop import ControllerNodeConfig, ControlLoop, SendCommand
from wifi_mpc_controller.controller import ControlResult
from wifi_mpc_controller.plan_reports import PlanReports, plan_reports, uses_reports
from wifi_mpc_controller.wireless import Playback, TickPrediction
from wifi_nmpc_bringup.batch.feedback import PlanReports as BatchPlanReports
from wifi_nmpc_common.wire import NS
from wifi_nmpc_common.world.reference import Lemniscate

DT = 0.1
MS = NS // 1000
SPREAD = 0.003  # [s] the playback's grace before an unreported plan counts as lost


class _Acks:
    """Records every ``acknowledge(receptions, known_until)`` call."""

    def __init__(self) -> None:
        self.calls: list[tuple[list[tuple[int, float]], float]] = []

    def __call__(self, receptions: object, known_until: float) -> None:
        self.calls.append((list(receptions), known_until))  # type: ignore[call-overload]


def test_receptions_pass_once_in_arrival_order_up_to_the_odometry_stamp() -> None:
    acks = _Acks()
    reports = PlanReports(acks)
    for seq in (1, 2, 3):
        reports.sent(seq, (0.1 * seq, 0.0))
    # echoes delivered out of order: plan 2's before plan 1's
    assert reports.echoed(0.2, 0.0, 0.23)
    assert reports.echoed(0.1, 0.0, 0.14)
    assert reports.echoed(0.30000000000000004, 0.0, 0.36)  # 0.1 * 3, bit for bit
    reports.known_until(0.3)
    # plan 3 arrived after the odometry's stamp: held back, not used
    assert acks.calls == [([(1, 0.14), (2, 0.23)], 0.3)]
    reports.known_until(0.32)  # a newer odometry, still before plan 3's arrival
    assert acks.calls[-1] == ([], 0.32)
    reports.known_until(0.4)
    assert acks.calls[-1] == ([(3, 0.36)], 0.4)
    reports.known_until(0.5)  # each reception once
    assert acks.calls[-1] == ([], 0.5)


def test_a_report_at_the_odometry_stamp_counts_and_a_late_report_still_passes() -> None:
    acks = _Acks()
    reports = PlanReports(acks)
    reports.received(4, 0.45)
    reports.known_until(0.45)
    assert acks.calls[-1] == ([(4, 0.45)], 0.45)
    # the report of plan 5 (arrived 0.5 s) comes in after an odometry of 0.55 s was used
    reports.known_until(0.55)
    reports.received(5, 0.5)
    reports.received(5, 0.5)  # a repeat is ignored
    reports.known_until(0.55)
    assert acks.calls[-1] == ([(5, 0.5)], 0.55)


def test_an_echo_belongs_to_the_oldest_unreported_plan_newer_than_the_last_reported() -> None:
    acks = _Acks()
    reports = PlanReports(acks)
    same = (0.8, 2.0)  # both inputs at their bounds: equal first slots
    reports.sent(1, same)
    reports.sent(2, (0.5, 0.0))
    reports.sent(3, same)
    reports.sent(4, same)
    assert reports.echoed(*same, 0.15)  # plan 1
    assert reports.echoed(0.5, 0.0, 0.25)  # plan 2
    assert reports.echoed(*same, 0.45)  # plan 3 or 4 arrived: the older one, 3
    assert not reports.echoed(0.1, 0.1, 0.5)  # no plan sent with that slot
    assert reports.unmatched == 1
    reports.known_until(0.5)
    assert acks.calls[-1] == ([(1, 0.15), (2, 0.25), (3, 0.45)], 0.5)
    assert reports.echoed(*same, 0.55)  # then plan 4
    reports.known_until(0.6)
    assert acks.calls[-1] == ([(4, 0.55)], 0.6)


def _record(playback: Playback, seq: int, effect: float, speed: float) -> None:
    stamp = seq * DT
    prediction = TickPrediction(
        stamp, stamp, effect, np.zeros(3), np.zeros(2), 0, stamp, False, np.zeros(2)
    )
    playback.record(seq, prediction, np.tile([speed, 0.0], (10, 1)))


def _config(playback: str = "acknowledged") -> ControllerConfig:
    return ControllerConfig.from_dict(
        {
            "variant": "wireless_aware",
            "packetized": True,
            "playback": playback,
            "horizon": 10,
            "timing": {"service_spread": SPREAD},
        }
    )


def test_a_plan_whose_report_never_comes_is_lost_past_its_time_but_not_before() -> None:
    """Plans 0, 1, 2 (0.5, 1.0, 0.7 m/s) due at 0.05, 0.15, 0.25 s; plan 1's report is lost,
    plan 2's (arrived 0.27 s) is in. Known up to 0.2 s: plan 1 is lost (due more than the
    service spread before), plan 2 is in flight (plays from its predicted 0.25 s). Up to
    0.26 s: the report of 0.27 s is not used yet, so plan 2 counts as lost as well. Up to
    0.3 s: plan 2 plays from its reported arrival."""
    playback = Playback(_config())
    reports = PlanReports(playback.acknowledge)
    for seq, effect, speed in ((0, 0.05, 0.5), (1, 0.15, 1.0), (2, 0.25, 0.7)):
        _record(playback, seq, effect, speed)
        reports.sent(seq, (speed, 0.0))
    reports.echoed(0.5, 0.0, 0.05)
    reports.echoed(0.7, 0.0, 0.27)  # plan 2 arrived 20 ms late
    reports.known_until(0.2)
    x = float(playback.integrate(np.zeros(3), 0.05, 0.4)[0])
    assert x == pytest.approx(0.5 * 0.2 + 0.7 * 0.15)  # plan 1 lost; plan 2 as predicted
    reports.known_until(0.26)  # the report of 0.27 s is not known yet: plan 2 lost too
    x = float(playback.integrate(np.zeros(3), 0.05, 0.4)[0])
    assert x == pytest.approx(0.5 * 0.35)
    reports.known_until(0.3)
    x = float(playback.integrate(np.zeros(3), 0.05, 0.4)[0])
    assert x == pytest.approx(0.5 * 0.22 + 0.7 * 0.13)  # plan 2 from its arrival


def test_only_a_packetized_acknowledged_controller_uses_reports() -> None:
    assert uses_reports(_config()) and plan_reports(_config(), print) is not None
    assert not uses_reports(_config("predicted"))
    assert plan_reports(ControllerConfig(), print) is None


def test_the_batch_loop_passes_the_plants_receptions_by_the_same_rule() -> None:
    plant = UnicyclePlant(PlantConfig(), np.zeros(3))
    acks = _Acks()

    class _Controller:
        acknowledge = acks

    reports = BatchPlanReports(plant, _Controller())  # type: ignore[arg-type]
    plant.submit_plan(StampedPlan.of(3, 0.3, DT, [[0.5, 0.0]] * 10), 0.35)
    plant.submit_plan(StampedPlan.of(2, 0.2, DT, [[0.5, 0.0]] * 10), 0.4)  # stale
    plant.submit_plan(StampedPlan.of(4, 0.4, DT, [[0.5, 0.0]] * 10), 0.47)
    plant.advance_to(0.5)
    reports.known_until(0.42)
    assert acks.calls == [([(3, 0.35), (2, 0.4)], 0.42)]
    reports.known_until(0.5)
    assert acks.calls[-1] == ([(4, 0.47)], 0.5)


class _PlanController:
    """Sends a one-slot plan of (state x, 0.1); remembers the acknowledgements in order."""

    def __init__(self) -> None:
        self.events: list[object] = []

    def reset(self) -> None:
        pass

    def acknowledge(self, receptions: object, known_until: float) -> None:
        self.events.append(("ack", list(receptions), known_until))  # type: ignore[call-overload]

    def solve(  # type: ignore[no-untyped-def]
        self,
        state,
        reference_states,
        reference_inputs,
        u_prev,
        moving_centres=None,
        now=None,
        measured_at=None,
    ) -> ControlResult:
        self.events.append(("solve", now, measured_at))
        u = np.array([float(state[0]), 0.1])
        return ControlResult(
            u=u,
            success=True,
            status="ok",
            fallback="",
            cost=1.0,
            solve_time=0.001,
            predicted_states=np.zeros((11, 3)),
            predicted_inputs=np.tile(u, (10, 1)),
            margins={},
            plan_stamp=float(now or 0.0),
        )


def test_the_control_loop_notes_each_plan_matches_echoes_and_acknowledges_before_solving() -> None:
    """The graph's path: the node passes each echo (node time [ns]) to the loop, which
    credits it to its plan and, at the next solve, acknowledges what arrived by the
    odometry's stamp (times on the control clock, t0 = 1 s here)."""
    controller, now = _PlanController(), [0]
    t0 = 1000 * MS
    loop = ControlLoop(
        controller,
        Lemniscate(),
        DT,
        10,
        ControllerNodeConfig(),
        clock=lambda: now[0],
        wall=lambda: 0.0,
        reports=PlanReports(controller.acknowledge),
    )
    loop.on_path(t0, True)
    now[0] = t0
    actions = loop.on_odometry(t0, np.array([0.25, 0.0, 0.0]), True)  # tick 0
    command = next(a for a in actions if isinstance(a, SendCommand))
    assert command.plan[0] == (0.25, 0.1)
    loop.on_echo(0.25, 0.1, t0 + 130 * MS)  # plan 0 reached the robot at t = 0.13 s
    loop.on_odometry(t0 + 100 * MS, np.array([0.5, 0.0, 0.0]), True)
    now[0] = t0 + 100 * MS
    loop.on_timer(True)  # tick 1 on the odometry of 0.1 s: the echo is newer
    loop.on_odometry(t0 + 200 * MS, np.array([0.75, 0.0, 0.0]), True)
    now[0] = t0 + 200 * MS
    loop.on_timer(True)  # tick 2: known up to 0.2 s
    assert controller.events == [
        ("ack", [], 0.0),
        ("solve", 0.0, 0.0),
        ("ack", [], pytest.approx(0.1)),
        ("solve", pytest.approx(0.1), pytest.approx(0.1)),
        ("ack", [(0, pytest.approx(0.13))], pytest.approx(0.2)),
        ("solve", pytest.approx(0.2), pytest.approx(0.2)),
    ]
