"""The batch loop's feedback path: odometry over its own link flow, TWT phase per rollout."""

from __future__ import annotations

import math

import numpy as np

from unicycle_sim.plant import PlantConfig, UnicyclePlant
from wifi6_link_emulator.scheduler import LinkScheduler
from wifi6_link_emulator.streams import contention_tables, rollout_link_rng
from wifi_nmpc_bringup.batch.feedback import OdometryFeed
from wifi_nmpc_bringup.batch.loop import run_rollout
from wifi_nmpc_bringup.config.calibration import calibrated_scenario
from wifi_nmpc_bringup.config.scenario import Scenario, load_scenario, scenario_from_dict
from wifi_nmpc_bringup.experiments.cells import apply_overrides, load_raw


def _stress(**overrides: object) -> Scenario:
    raw = apply_overrides(load_raw("stress/nmpc"), {"steps": 12, "rollouts": 2, **overrides})
    return scenario_from_dict(raw)


def test_odometry_feed_uses_the_newest_delivered_stamp() -> None:
    scenario = _stress()
    link = scenario.rollout_link(0)
    contention = contention_tables(scenario.link, scenario.seed)
    plant = UnicyclePlant(PlantConfig(command_timeout=None), [0.0, 0.0, 0.0])
    plant.submit(0, 0.0, 0.0, 0.5, 0.0)
    feed = OdometryFeed(plant, link, scenario.seed, 0, 50.0, contention, 0.1, 11)
    # the same flow, replayed by hand: stream "odom", the messages at j / 50 s up to 1.1 s
    replay = LinkScheduler(link, rollout_link_rng(scenario.seed, 0, "odom"), contention)
    arrivals = []
    for j in range(56):
        outcome = replay.transmit(j / 50.0)
        arrivals.append(j / 50.0 + outcome.delay if outcome.delivered else math.inf)
    for k in (1, 3, 5, 7, 10):
        tick = k * 0.1
        measurement = feed.measurement_at(k)
        arrived = [j for j in range(56) if j / 50.0 <= tick + 1e-12 and arrivals[j] <= tick]
        if not arrived:
            assert measurement is None and math.isnan(feed.ages[k])
            continue
        stamp = max(arrived) / 50.0
        assert measurement is not None and feed.held_stamp == stamp
        assert abs(feed.ages[k] - (tick - stamp)) < 1e-12
        # noise-free plant at 0.5 m/s along x: the measurement is the state at its stamp
        assert abs(measurement[0] - 0.5 * stamp) < 1e-12
        assert plant.time == tick
    assert feed.lost == sum(1 for a in arrivals if math.isinf(a))
    feed.publish_rest(11)
    assert plant.time == 11 * 0.1


def test_ideal_link_odometry_is_the_tick_measurement() -> None:
    scenario, _ = calibrated_scenario(load_scenario("stress/baseline").replace(steps=10))
    result = run_rollout(scenario, 0)
    assert max(result.extra["odometry_age"]) < 1e-9
    assert max(result.extra["perception_age"]) == 0.0


def test_odometry_over_the_link_is_older_and_the_loop_is_reproducible() -> None:
    scenario = _stress()
    first = run_rollout(scenario, 1)
    again = run_rollout(scenario, 1)
    assert np.array_equal(first.states, again.states)
    ages = np.array(first.extra["odometry_age"])
    assert np.nanmean(ages) > 0.02  # TWT 190 ms: tens of ms old
    # no tick before the first odometry arrives (as the controller node): nothing sent
    waiting = np.isnan(ages)
    assert waiting[0] and not waiting[-1]
    assert np.all(np.isnan(first.commands[waiting])) and not np.any(first.delivered[waiting])
    assert np.mean(first.extra["perception_age"]) > 0.0


def test_twt_phase_is_drawn_per_rollout_unless_pinned() -> None:
    scenario = _stress()
    phases = {scenario.rollout_link(r).twt.phase for r in range(4)}
    assert len(phases) == 4
    assert all(0.0 <= p < scenario.link.twt.wake_interval for p in phases)
    assert scenario.rollout_link(2).twt.phase == _stress().rollout_link(2).twt.phase
    pinned = _stress(**{"link.twt.phase": 0.05})
    assert {pinned.rollout_link(r).twt.phase for r in range(4)} == {0.05}
    assert load_scenario("S3").twt_phase_pinned
    # the file's 'random' survives a round trip through to_dict
    assert scenario_from_dict(scenario.to_dict()).twt_phase_pinned is False
