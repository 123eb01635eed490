"""The measured residuals of the wireless-aware controller's ``quantile`` tube.

The link's timing figures come with the link calibration
(:func:`wifi_nmpc_bringup.config.calibration.link_timing`). The ``quantile``
tube (:mod:`wifi_mpc_controller.margins`) is sized from the one-step prediction
error measured on calibration rollouts run with the tube's
margins at zero: rollout indices from :data:`CALIBRATION_ROLLOUT_BASE` on, whose
streams (``child_rng(seed, "rollout", r, ...)``) no evaluated rollout uses
(those are < 100 000), so every evaluated rollout is held out.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray
from scipy import stats

from wifi6_link_emulator.contention import ContentionModel
from wifi6_link_emulator.streams import contention_tables
from wifi_mpc_controller.config import ControllerConfig
from wifi_mpc_controller.controller import Controller
from wifi_nmpc_bringup.batch.loop import build_controller, run_rollout
from wifi_nmpc_bringup.config.calibration import (
    Calibration,
    ResidualCalibration,
    calibrated_scenario,
)
from wifi_nmpc_bringup.config.scenario import Scenario

FloatArray = NDArray[np.float64]

CALIBRATION_ROLLOUT_BASE = 1_000_000
"""First rollout index of the residual calibration (evaluated rollouts are below 100 000)."""


CONFIDENCE = 0.9
"""Probability that the calibrated quantile covers at least ``coverage`` of new scores."""


def conformal_quantile(
    scores: FloatArray, coverage: float, confidence: float | None = None
) -> float:
    """The k-th smallest of n scores: k = ceil((n + 1) coverage) (split conformal), or,
    with ``confidence``, the smallest k with P(Binomial(n, coverage) <= k - 1) >=
    confidence (training-conditional: the quantile covers at least ``coverage`` of
    new exchangeable scores with probability >= ``confidence``). The largest score
    if k > n.
    """
    values = np.sort(np.asarray(scores, dtype=float).ravel())
    values = values[np.isfinite(values)]
    if values.size == 0:
        return 0.0
    if confidence is None:
        rank = math.ceil((values.size + 1) * coverage)
    else:
        rank = int(stats.binom.ppf(confidence, values.size, coverage)) + 1
    return float(values[min(rank, values.size) - 1])


def prediction_errors(
    states: FloatArray, predicted_next: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """One-step errors of a rollout: |p(t_{k+1}) - p_hat| [m] and |theta - theta_hat| [rad].

    Args:
        states: (steps+1, 3) true states at the ticks.
        predicted_next: (steps, 3) the state predicted at tick k for tick k+1 (NaN: none).
    """
    position = np.linalg.norm(states[1:, :2] - predicted_next[:, :2], axis=1)
    heading = np.abs((states[1:, 2] - predicted_next[:, 2] + math.pi) % (2.0 * math.pi) - math.pi)
    return position, heading


RolloutRunner = Callable[[int, ControllerConfig], tuple[FloatArray, FloatArray]]
"""(rollout index, controller config) -> (states (steps+1, 3), predicted_next (steps, 3))."""


def calibrate_residuals(
    controller: ControllerConfig, rollouts: int, run: RolloutRunner
) -> ResidualCalibration:
    """Run ``rollouts`` calibration rollouts with zero margins and take the quantiles."""
    untubed = ControllerConfig.from_dict({**controller.to_dict(), "tube": False})
    indices = tuple(CALIBRATION_ROLLOUT_BASE + i for i in range(rollouts))
    positions, headings = [], []
    for index in indices:
        states, predicted = run(index, untubed)
        position, heading = prediction_errors(states, predicted)
        positions.append(position)
        headings.append(heading)
    pooled_position = np.concatenate(positions)
    pooled_heading = np.concatenate(headings)
    return ResidualCalibration(
        position=conformal_quantile(pooled_position, controller.coverage, CONFIDENCE),
        heading=conformal_quantile(pooled_heading, controller.coverage, CONFIDENCE),
        coverage=controller.coverage,
        scores=int(np.sum(np.isfinite(pooled_position))),
        rollouts=indices,
    )


def needs_residuals(scenario: Scenario) -> bool:
    """Whether the scenario's tube is the measured ``quantile`` one."""
    controller = scenario.controller
    return controller.tube_on and controller.tightening == "quantile"


def batch_calibrated(
    scenario: Scenario, contention: ContentionModel | None = None
) -> tuple[Scenario, Calibration | None]:
    """:func:`~wifi_nmpc_bringup.config.calibration.calibrated_scenario`, then, for the
    ``quantile`` tube, its calibration rollouts (the batch experiment's preparation).

    Raises:
        ConfigError: as ``calibrated_scenario``.
    """
    calibrated, calibration = calibrated_scenario(scenario, contention)
    if calibration is None or not needs_residuals(calibrated):
        return calibrated, calibration
    tables = contention or contention_tables(calibrated.link, calibrated.seed)
    # one controller per config for every calibration rollout (reset by run_rollout,
    # as the evaluated rollouts share theirs): one build and compile, not one per rollout
    controllers: dict[ControllerConfig, Controller] = {}

    def run(index: int, config: ControllerConfig) -> tuple[FloatArray, FloatArray]:
        scenario = calibrated.replace(controller=config)
        if config not in controllers:
            controllers[config] = build_controller(scenario)
        result = run_rollout(scenario, index, controllers[config], contention=tables)
        return result.states, result.extra["predicted_next"]

    residuals = calibrate_residuals(calibrated.controller, calibrated.batch.residual_rollouts, run)
    controller = calibrated.controller.with_residuals(residuals.position, residuals.heading)
    return calibrated.replace(controller=controller), calibration.with_residuals(residuals)
