"""S4d rollout 7 (32 STAs, SP = 190 ms, the tube): the stall rule's regression case.

With the stalled warm start's answer kept after one RTI step, this rollout parked on the
crossing disc's tube-tightened boundary from step 142 to 190 and missed its lap (RMSE
0.742 m, max error 1.97 m). The answer kept from a stalled warm start now gets the
re-seed's iterations (``controller.RESEED_ITERATIONS``); the rollout completes its lap.
"""

from __future__ import annotations

from wifi_nmpc_bringup.batch.loop import run_rollout
from wifi_nmpc_bringup.config.calibration import calibrated_scenario
from wifi_nmpc_bringup.config.scenario import load_scenario


def test_s4d_rollout_7_does_not_park_at_the_crossing_obstacle() -> None:
    scenario, _ = calibrated_scenario(load_scenario("S4d"))
    metrics = run_rollout(scenario, 7).metrics
    assert metrics.lap_completed
    assert metrics.max_error < 0.8  # the other rollouts: 0.55-0.68 m; parked: 1.97 m
    assert metrics.violation_rate == 0.0 and metrics.collision_rate == 0.0
