"""The wireless-aware controller in the batch loop: calibration, plan buffer, held-out coverage."""

from __future__ import annotations

import numpy as np
import pytest

from wifi_nmpc_bringup.batch.loop import run_rollout
from wifi_nmpc_bringup.batch.residuals import (
    CALIBRATION_ROLLOUT_BASE,
    batch_calibrated,
    conformal_quantile,
    prediction_errors,
)
from wifi_nmpc_bringup.config.calibration import calibrated_scenario
from wifi_nmpc_bringup.config.scenario import load_scenario


def test_conformal_quantile_rank() -> None:
    scores = np.arange(1.0, 21.0)  # 20 scores
    assert conformal_quantile(scores, 0.9) == 19.0  # ceil(21 * 0.9) = 19th smallest
    assert conformal_quantile(scores, 0.99) == 20.0  # rank 21 > n: the largest
    assert conformal_quantile(np.array([]), 0.9) == 0.0
    # training-conditional: Binomial(20, 0.9) <= k - 1 with probability >= 0.9 -> k = 20
    assert conformal_quantile(scores, 0.9, confidence=0.9) == 20.0
    many = np.arange(1.0, 401.0)
    assert conformal_quantile(many, 0.95, confidence=0.9) > conformal_quantile(many, 0.95)


def test_calibration_fills_the_link_timing() -> None:
    scenario, calibration = calibrated_scenario(load_scenario("S3w").replace(steps=20))
    assert calibration is not None and calibration.timing is not None
    timing = scenario.controller.timing
    assert timing == calibration.timing
    assert (timing.wake_interval, timing.wake_duration, timing.phase) == (0.19, 0.005, 0.0)
    assert timing.send_offset == 0.002
    assert 0.0 < timing.service_mean < 0.01 and 0.0 < timing.service_spread < 0.01
    assert "timing" in calibration.to_dict()


def test_quantile_tube_covers_held_out_rollouts() -> None:
    base = load_scenario("S3wq").replace(steps=80, rollouts=2)
    scenario, calibration = batch_calibrated(base)
    assert calibration is not None and calibration.residuals is not None
    residuals = calibration.residuals
    count = base.batch.residual_rollouts
    assert residuals.rollouts == tuple(CALIBRATION_ROLLOUT_BASE + i for i in range(count))
    assert scenario.controller.residual_position == residuals.position > 0.0
    level = scenario.controller.coverage
    held_out = []
    for rollout in range(scenario.rollouts):  # none of them is a calibration rollout
        result = run_rollout(scenario, rollout)
        assert result.margins["obstacle"] == pytest.approx(residuals.position)
        position, _ = prediction_errors(result.states, result.extra["predicted_next"])
        held_out.append(position)
    errors = np.concatenate(held_out)
    assert np.mean(errors <= residuals.position) >= level


def test_packetized_rollout_tracks_without_violations() -> None:
    scenario, _ = calibrated_scenario(load_scenario("S3w").replace(steps=60))
    result = run_rollout(scenario, 0)
    assert result.delivered.all()
    assert result.metrics.violation_rate == 0.0
    assert result.timeouts == 0
    # the command recorded is the plan's input of the slot it takes effect in
    effect = result.extra["effect_times"]
    assert np.all(effect >= result.times[:-1])
    position, _ = prediction_errors(result.states, result.extra["predicted_next"])
    assert np.quantile(position, 0.99) < 0.005  # [m], the link's service-time spread
