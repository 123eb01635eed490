"""The monitor in the batch loop: the switch scenario, a non-intrusive watch, the oracle."""

from __future__ import annotations

import numpy as np
import pytest

from wifi_mpc_controller.monitor_config import MonitorConfig
from wifi_nmpc_bringup.batch.loop import run_rollout
from wifi_nmpc_bringup.config.calibration import calibrated_scenario
from wifi_nmpc_bringup.config.scenario import load_scenario
from wifi_nmpc_bringup.experiments.switch import convergence_times, segment_truth


@pytest.mark.parametrize("source", ["feedback", "oracle"])
def test_after_the_switch_the_estimate_is_within_10_percent_in_2_s(source: str) -> None:
    scenario = load_scenario("S2switch")
    scenario = scenario.replace(
        monitor=MonitorConfig.from_dict({**scenario.monitor.to_dict(), "source": source})
    )
    truths = segment_truth(scenario)
    resolved, _ = calibrated_scenario(scenario)
    result = run_rollout(resolved, 0)
    watch = result.extra["monitor"]
    assert watch["source"] == source
    # the change is placed at the first command sent after the switch at 10 s
    assert watch["change_times"] == [pytest.approx(10.0 + resolved.batch.compute_time)]
    (converged,) = convergence_times(result, resolved, truths)
    assert converged <= 2.0
    # the tube follows: before the switch the first link's figure, after it the new one
    used = np.asarray(watch["trace"]["used_delta_p99"])
    times = np.asarray(watch["trace"]["time"])
    assert np.all(used[times < 10.0] < 0.005)
    assert used[-1] == pytest.approx(truths[1].delta_p99, rel=0.1)
    assert watch["retunes"] >= 1
    assert result.metrics.violation_rate == 0.0
    advice = watch["advice"]
    assert advice["measured_interval"] == pytest.approx(0.19, abs=1e-3)
    assert advice["interval"] == pytest.approx(0.1) and not advice["aligned_now"]


def test_a_watching_monitor_changes_nothing_in_the_run() -> None:
    scenario = load_scenario("S2").replace(steps=60)
    watched = scenario.replace(monitor=MonitorConfig(enabled=True, adapt=False))
    plain = run_rollout(scenario, 1)
    seen = run_rollout(watched, 1)
    assert np.array_equal(plain.states, seen.states)
    assert np.array_equal(plain.delays, seen.delays, equal_nan=True)
    assert "monitor" in seen.extra and "monitor" not in plain.extra
