"""The wireless-aware controller's playback model with the robot's reports and the
actuator's timeout (``wifi_mpc_controller.wireless.Playback``): closed forms on
straight-line plans, and the plant's side of the reports."""

from __future__ import annotations

import math

import numpy as np
import pytest

from unicycle_sim.plan_buffer import StampedPlan
from unicycle_sim.plant import PlantConfig, UnicyclePlant
from wifi_mpc_controller.config import ControllerConfig
from wifi_mpc_controller.wireless import Playback, TickPrediction

DT = 0.1
SPREAD = 0.003  # [s] service spread: the grace before an unreported plan counts as lost


def config(timeout: float = 0.0, playback: str = "acknowledged") -> ControllerConfig:
    return ControllerConfig.from_dict(
        {
            "variant": "wireless_aware",
            "packetized": True,
            "playback": playback,
            "horizon": 10,
            "timing": {"service_spread": SPREAD, "actuator_timeout": timeout},
        }
    )


def sent(playback: Playback, seq: int, effect: float, speed: float) -> None:
    """Record plan ``seq`` (stamp seq * dt, constant ``speed`` straight ahead)."""
    stamp = seq * DT
    prediction = TickPrediction(
        stamp, stamp, effect, np.zeros(3), np.zeros(2), 0, stamp, False, np.zeros(2)
    )
    playback.record(seq, prediction, np.tile([speed, 0.0], (10, 1)))


def distance(playback: Playback, start: float, end: float) -> float:
    return float(playback.integrate(np.zeros(3), start, end)[0])


def test_reported_plan_plays_from_its_arrival() -> None:
    playback = Playback(config())
    sent(playback, 0, 0.05, 0.5)
    sent(playback, 1, 0.15, 1.0)
    # plan 1 reported 20 ms after its predicted effect: 0.5 m/s until 0.17, then 1 m/s
    playback.acknowledge([(0, 0.05), (1, 0.17)], known_until=0.2)
    assert distance(playback, 0.05, 0.3) == pytest.approx(0.5 * 0.12 + 1.0 * 0.13)


def test_unreported_plan_past_its_time_is_lost() -> None:
    playback = Playback(config())
    sent(playback, 0, 0.05, 0.5)
    sent(playback, 1, 0.15, 1.0)
    # reports complete up to 0.2 s name plan 0 only: plan 1 (due 0.15 s) was lost
    playback.acknowledge([(0, 0.05)], known_until=0.2)
    assert distance(playback, 0.05, 0.3) == pytest.approx(0.5 * 0.25)
    # still within the service spread of its time: in flight, it plays as predicted
    early = Playback(config())
    sent(early, 0, 0.05, 0.5)
    sent(early, 1, 0.15, 1.0)
    early.acknowledge([(0, 0.05)], known_until=0.15 + SPREAD / 2)
    assert distance(early, 0.05, 0.3) == pytest.approx(0.5 * 0.1 + 1.0 * 0.15)


def test_predicted_playback_ignores_reports_by_default() -> None:
    """``playback: predicted`` is what the controller does without reports; the
    controller passes reports on only when ``acknowledged`` (tested below)."""
    playback = Playback(config(playback="predicted"))
    sent(playback, 0, 0.05, 0.5)
    sent(playback, 1, 0.15, 1.0)
    assert distance(playback, 0.05, 0.3) == pytest.approx(0.5 * 0.1 + 1.0 * 0.15)


@pytest.mark.parametrize("timeout", [0.2, 0.5])
def test_actuator_timeout_brakes_the_prediction(timeout: float) -> None:
    """Plan 0 accepted at 0.05 s and nothing after: the buffer plays it for ``timeout``
    then brakes; the prediction moves v * timeout and stops, and the input is zero."""
    playback = Playback(config(timeout=timeout))
    sent(playback, 0, 0.05, 0.8)
    playback.acknowledge([(0, 0.05)], known_until=0.3)
    assert distance(playback, 0.05, 0.95) == pytest.approx(0.8 * timeout)
    assert np.all(playback.input_at(0.05 + timeout + 1e-6) == 0.0)
    assert playback.input_at(0.05 + timeout - 1e-6)[0] == pytest.approx(0.8)
    # without a timeout the plan plays to its end (10 slots from stamp 0)
    endless = Playback(config(timeout=0.0))
    sent(endless, 0, 0.05, 0.8)
    assert distance(endless, 0.05, 1.5) == pytest.approx(0.8 * 0.95)


def test_controller_numbers_plans_by_the_tick_and_passes_reports() -> None:
    """The plan's seq is the control step of ``now`` (as the loop's and the robot's),
    so a report matches its plan also when ticks were skipped."""
    from wifi_mpc_controller.controller import make_controller

    controller = make_controller(config(timeout=0.5))
    reference = np.zeros((controller.config.reference_rows, 3))
    reference[:, 0] = np.arange(reference.shape[0]) * 0.05
    inputs = np.tile([0.5, 0.0], (reference.shape[0] - 1, 1))
    controller.solve(np.zeros(3), reference, inputs, np.zeros(2), now=0.7)
    playback = controller._playback
    assert playback is not None and [plan.seq for plan in playback._plans] == [7]
    controller.acknowledge([(7, 0.75)], known_until=0.8)
    assert playback._in_effect(0.76) is not None and playback._in_effect(0.76).effect == 0.75
    ignoring = make_controller(config(timeout=0.5, playback="predicted"))
    ignoring.solve(np.zeros(3), reference, inputs, np.zeros(2), now=0.7)
    ignoring.acknowledge([(7, 0.75)], known_until=0.8)
    assert ignoring._playback is not None and not ignoring._playback._arrivals


def test_plant_reports_every_plan_it_received() -> None:
    plant = UnicyclePlant(PlantConfig(), np.zeros(3))
    plant.submit_plan(StampedPlan.of(3, 0.3, DT, [[0.5, 0.0]] * 10), 0.35)
    plant.submit_plan(StampedPlan.of(2, 0.2, DT, [[0.5, 0.0]] * 10), 0.4)  # stale
    plant.advance_to(0.5)
    assert [(r.seq, r.arrival_time) for r in plant.received] == [(3, 0.35), (2, 0.4)]
    assert math.isclose(plant.state[0], 0.5 * 0.15)
