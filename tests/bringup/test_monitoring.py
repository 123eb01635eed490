"""The monitor in the batch loop: the switch scenario, a non-intrusive watch, the oracle."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from wifi_mpc_controller.monitor_config import MonitorConfig
from wifi_nmpc_bringup.batch.loop import run_rollout
from wifi_nmpc_bringup.config.calibration import calibrated_scenario
from wifi_nmpc_bringup.config.scenario import load_scenario
from wifi_nmpc_bringup.experiments.switch import convergence_times, segment_truth

SCENARIOS = Path(__file__).resolve().parents[2] / "src" / "wifi_nmpc_bringup" / "scenarios"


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


def test_the_wireless_aware_controller_predicts_with_the_measured_schedule() -> None:
    """S2switch_w: after the switch the controller's timing is the link's 190 ms schedule,
    its effect-time prediction error falls from a whole wait to the service spread."""
    scenario = load_scenario(SCENARIOS / "S2switch_w.yaml").replace(steps=160)
    resolved, _ = calibrated_scenario(scenario)
    result = run_rollout(resolved, 0)
    watch = result.extra["monitor"]
    trace = {name: np.asarray(values) for name, values in watch["trace"].items()}
    before = trace["time"] < 10.0
    assert np.all(trace["used_wake_interval"][before] == pytest.approx(0.1))
    assert trace["used_wake_interval"][-1] == pytest.approx(0.19, abs=5e-4)
    assert watch["timing_refused"] == 0 and watch["retunes"] >= 1
    arrival = result.send_times + result.delays
    error = np.abs(result.extra["effect_times"] - arrival)
    late = (result.send_times >= 12.0) & result.delivered
    assert float(np.max(error[late])) < 0.01  # was a wait of up to 188 ms unretuned
    fixed = resolved.replace(
        monitor=MonitorConfig.from_dict({**resolved.monitor.to_dict(), "adapt": False})
    )
    unretuned = run_rollout(fixed, 0)
    error_fixed = np.abs(unretuned.extra["effect_times"] - unretuned.send_times - unretuned.delays)
    assert float(np.max(error_fixed[late])) > 0.1
    assert result.metrics.violation_rate == 0.0
