"""unicycle_sim.plan_buffer and the plant's packetized mode: the buffer's semantics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from unicycle_sim.plan_buffer import PlanBuffer, PlanError, StampedPlan
from unicycle_sim.plant import PlantConfig, PlantError, UnicyclePlant
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.world.dynamics import arc_step

DT = 0.1


def plan(seq: int, stamp: float, inputs: list[list[float]]) -> StampedPlan:
    return StampedPlan.of(seq, stamp, DT, inputs, send_time=stamp)


def test_plays_the_slot_of_the_stamp_grid() -> None:
    buffer = PlanBuffer(command_timeout=None)
    assert buffer.input_at(0.0) == (0.0, 0.0)  # nothing yet
    assert buffer.accept(plan(0, 1.0, [[0.1, 0.0], [0.2, 0.5], [0.3, -0.5]]), 1.05)
    assert buffer.input_at(0.9) == (0.1, 0.0)  # before the stamp: slot 0
    assert buffer.input_at(1.05) == (0.1, 0.0)
    assert buffer.input_at(1.1) == (0.2, 0.5)  # 1.0 + 1 * 0.1 (float boundary) is slot 1
    assert buffer.input_at(1.25) == (0.3, -0.5)
    assert buffer.next_change(1.05) == pytest.approx(1.1)
    assert buffer.next_change(1.15) == pytest.approx(1.2)


def test_newest_plan_wins_and_an_older_one_is_stale() -> None:
    buffer = PlanBuffer(command_timeout=None)
    assert buffer.accept(plan(5, 0.5, [[0.5, 0.0], [0.5, 0.0]]), 0.55)
    assert not buffer.accept(plan(4, 0.4, [[0.4, 0.0], [0.4, 0.0]]), 0.56)  # late, older
    assert buffer.seq == 5 and buffer.discarded == [4]
    assert not buffer.accept(plan(5, 0.5, [[9.0, 9.0]]), 0.57)  # a duplicate is stale too
    assert buffer.accept(plan(6, 0.6, [[0.6, 0.1]]), 0.62)
    assert buffer.input_at(0.62) == (0.6, 0.1)


def test_plays_through_a_lost_plan_then_brakes_at_run_out() -> None:
    buffer = PlanBuffer(command_timeout=None)
    buffer.accept(plan(0, 0.0, [[0.1, 0.0], [0.2, 0.0], [0.3, 0.0]]), 0.01)
    # plan 1 is lost: the buffer plays plan 0's later slots through the gap
    assert buffer.input_at(0.15) == (0.2, 0.0)
    assert buffer.input_at(0.25) == (0.3, 0.0)
    assert buffer.brake_reason(0.25) == ""
    assert buffer.input_at(0.3) == (0.0, 0.0)  # 3 slots of 0.1 s: run out at 0.3
    assert buffer.brake_reason(0.3) == "run_out"
    assert buffer.next_change(0.3) == math.inf


def test_timeout_brakes_before_the_plan_runs_out() -> None:
    buffer = PlanBuffer(command_timeout=0.25)
    buffer.accept(plan(0, 0.0, [[0.4, 0.2]] * 10), 0.02)
    assert buffer.input_at(0.26) == (0.4, 0.2)
    assert buffer.next_change(0.26) == pytest.approx(0.27)  # the timeout, before slot 3
    assert buffer.brake_reason(0.27) == "timeout"
    assert buffer.input_at(0.5) == (0.0, 0.0)
    buffer.accept(plan(1, 0.5, [[0.1, 0.0]]), 0.51)  # the next plan ends the braking
    assert buffer.input_at(0.52) == (0.1, 0.0)


@pytest.mark.parametrize(
    ("inputs", "dt"), [([], 0.1), ([[0.1, math.nan]], 0.1), ([[0.1, 0.0]], 0.0)]
)
def test_bad_plans_are_rejected(inputs: list[list[float]], dt: float) -> None:
    with pytest.raises(PlanError):
        StampedPlan.of(0, 0.0, dt, inputs)


def test_plant_integrates_the_played_plans_exactly() -> None:
    plant = UnicyclePlant(PlantConfig(command_timeout=0.5), [0.0, 0.0, 0.0])
    plant.submit_plan(plan(0, 0.0, [[0.5, 0.0], [0.5, 1.0], [0.2, -1.0]]), 0.03)
    plant.submit_plan(plan(1, 0.1, [[0.4, 0.5], [0.3, 0.0]]), 0.16)  # takes over at 0.16
    plant.submit_plan(plan(0, 0.0, [[9.0, 9.0]]), 0.17)  # duplicate, arrives late: stale
    plant.advance_to(0.35)
    expected = (0.0, 0.0, 0.0)
    for start, end, v, omega in [
        (0.0, 0.03, 0.0, 0.0),  # nothing yet
        (0.03, 0.1, 0.5, 0.0),  # plan 0 slot 0
        (0.1, 0.16, 0.5, 1.0),  # plan 0 slot 1
        (0.16, 0.2, 0.4, 0.5),  # plan 1 slot 0
        (0.2, 0.3, 0.3, 0.0),  # plan 1 slot 1
        (0.3, 0.35, 0.0, 0.0),  # plan 1 ran out
    ]:
        expected = arc_step(*expected, v, omega, end - start)
    np.testing.assert_allclose(plant.state, expected, atol=1e-12)
    assert plant.discarded == [0]
    assert plant.applied_seq == 1


def test_plant_timeout_in_packetized_mode_and_no_mixing() -> None:
    plant = UnicyclePlant(PlantConfig(command_timeout=0.2), [0.0, 0.0, 0.0])
    plant.submit_plan(plan(0, 0.0, [[0.3, 0.0]] * 10), 0.0)
    plant.advance_to(0.5)
    assert plant.timeouts == [pytest.approx(0.2)]
    np.testing.assert_allclose(plant.state, [0.06, 0.0, 0.0], atol=1e-12)
    assert plant.apply_plan_now(plan(1, 0.5, [[0.1, 0.0]]))
    np.testing.assert_allclose(plant.applied_input, [0.1, 0.0])
    with pytest.raises(PlantError):
        plant.submit(2, 0.5, 0.6, 0.1, 0.0)  # single commands after plans
    single = UnicyclePlant(PlantConfig(), [0.0, 0.0, 0.0])
    single.submit(0, 0.0, 0.01, 0.1, 0.0)
    with pytest.raises(PlantError):
        single.submit_plan(plan(1, 0.0, [[0.1, 0.0]]), 0.02)


def test_plan_from_wire_point_times() -> None:
    # header stamp (the tick) 2.0 s, points at 0.1, 0.2, 0.3 s after it: slot 0 at 2.1 s
    plan = StampedPlan.from_points(7, 2.0, [0.1, 0.2, 0.3], [[0.1, 0.0], [0.2, 0.0], [0.3, 0.0]])
    assert plan.stamp == pytest.approx(2.1) and plan.dt == pytest.approx(0.1)
    assert plan.slots == 3 and plan.seq == 7
    with pytest.raises(PlanError):
        StampedPlan.from_points(7, 2.0, [0.0, 0.1, 0.25], [[0.1, 0.0]] * 3)  # not uniform
    with pytest.raises(PlanError):
        StampedPlan.from_points(7, 2.0, [0.0], [[0.1, 0.0]])  # no slot length


def test_plan_timeout_run_out_plays_through_a_long_gap_and_brakes_at_run_out() -> None:
    # plant.plan_timeout: run_out: a plan is played to its end (N h) through a gap far
    # longer than command_timeout; the braking comes at the run-out, not the timeout
    config = PlantConfig.from_dict({"command_timeout": 0.5, "plan_timeout": "run_out"})
    assert config.plan_command_timeout is None
    plant = UnicyclePlant(config, [0.0, 0.0, 0.0])
    plant.submit_plan(plan(0, 0.0, [[0.3, 0.0]] * 20), 0.0)  # 2 s of plan, then nothing
    plant.advance_to(1.5)  # 1.5 s without a plan: three command timeouts long
    assert plant.timeouts == [] and not plant.braked
    np.testing.assert_allclose(plant.applied_input, [0.3, 0.0])
    plant.advance_to(3.0)
    assert plant.braked and plant.timeouts == []
    assert plant.plan_buffer is not None and plant.plan_buffer.run_outs == [pytest.approx(2.0)]
    np.testing.assert_allclose(plant.state, [0.6, 0.0, 0.0], atol=1e-12)  # 0.3 m/s for 2 s


def test_plan_timeout_default_is_the_command_timeout() -> None:
    # the default keeps every earlier result: a plan brakes command_timeout after it arrived
    config = PlantConfig()
    assert config.plan_timeout == "command_timeout"
    assert config.plan_command_timeout == config.command_timeout == 0.5
    plant = UnicyclePlant(config, [0.0, 0.0, 0.0])
    plant.submit_plan(plan(0, 0.0, [[0.3, 0.0]] * 20), 0.1)
    plant.advance_to(3.0)
    assert plant.timeouts == [pytest.approx(0.6)]
    np.testing.assert_allclose(plant.state, [0.15, 0.0, 0.0], atol=1e-12)
    assert PlantConfig.from_dict({"command_timeout": None}).plan_command_timeout is None


def test_plan_timeout_leaves_single_commands_alone_and_rejects_other_values() -> None:
    config = PlantConfig.from_dict({"command_timeout": 0.5, "plan_timeout": "run_out"})
    plant = UnicyclePlant(config, [0.0, 0.0, 0.0])
    plant.submit(0, 0.0, 0.0, 0.2, 0.0)
    plant.advance_to(2.0)
    assert plant.timeouts == [pytest.approx(0.5)]  # a Twist keeps command_timeout
    with pytest.raises(ConfigError, match=r"plant\.plan_timeout: .*command_timeout.*run_out"):
        PlantConfig.from_dict({"plan_timeout": "never"}, "plant")
