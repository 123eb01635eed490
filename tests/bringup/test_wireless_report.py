"""experiments/wireless.py: paired conditions on one seed, intervals, the headline table."""

from __future__ import annotations

import numpy as np
import pytest

from wifi_nmpc_bringup.experiments.run import run_experiment
from wifi_nmpc_bringup.experiments.wireless import (
    PAIRED_SEED,
    format_headline,
    headline,
    interval,
    main,
    paired_scenarios,
)


def test_interval_is_a_student_t_interval() -> None:
    values = np.array([1.0, 2.0, 3.0, 4.0])
    got = interval(values)
    half = 3.182446305284263 * np.std(values, ddof=1) / 2.0  # t(0.975, 3)
    assert got.mean == 2.5
    assert got.low == pytest.approx(2.5 - half) and got.high == pytest.approx(2.5 + half)
    assert interval([0.2, 0.2]).low == interval([0.2, 0.2]).high == 0.2


def test_headline_pairs_conditions_on_one_seed() -> None:
    scenarios = [s.replace(steps=20) for s in paired_scenarios(["S1", "S3", "S3w"], 2)]
    assert {s.seed for s in scenarios} == {PAIRED_SEED}
    result = run_experiment(scenarios, workers=1)
    table = headline(result.conditions, "S3w")
    rows = {row["name"]: row for row in table["rows"]}
    assert rows["S3w"]["rollouts"] == 2 and "tube_coverage" in rows["S3w"]
    assert "tube_coverage" not in rows["S3"]
    difference = table["differences"]["S3"]["rmse"]
    expected = np.mean(rows["S3"]["rmse_per_rollout"]) - np.mean(rows["S3w"]["rmse_per_rollout"])
    assert difference.mean == pytest.approx(expected)
    text = format_headline(table)
    assert "S3w" in text and "paper row" in text and "baseline" in table["verdicts"]


def test_bad_arguments_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--rollouts", "0"]) == 2
    assert capsys.readouterr().err.strip().startswith("wireless_report: --rollouts")
    argv = ["--scenarios", "S1", "--new", "S3w", "--rollouts", "1", "--workers", "1"]
    assert main(argv) == 2  # the new controller's condition did not run
    assert capsys.readouterr().err.strip().splitlines()[-1].startswith("wireless_report:")


def test_random_phase_draws_per_rollout_and_reaches_the_controller() -> None:
    from wifi_nmpc_bringup.config.calibration import calibrated_scenario, rollout_controller

    (pinned,) = paired_scenarios(["S3w"], 2)
    (drawn,) = paired_scenarios(["S3w"], 2, random_phase=True)
    assert pinned.twt_phase_pinned and not drawn.twt_phase_pinned
    resolved, _ = calibrated_scenario(drawn)
    phases = [resolved.rollout_link(r).twt.phase for r in range(2)]
    assert phases[0] != phases[1]
    for r, phase in enumerate(phases):  # the controller's timing has the rollout's phase
        assert rollout_controller(resolved, r).timing.phase == phase
    resolved_pinned, _ = calibrated_scenario(pinned)
    assert rollout_controller(resolved_pinned, 1) is resolved_pinned.controller
