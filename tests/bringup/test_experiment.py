"""The experiment command: outputs, determinism across workers, CLI errors."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from wifi_nmpc_bringup.experiments.run import experiment, main, prepare_scenarios, run_experiment
from wifi_nmpc_common.errors import ConfigError


def test_small_experiment_writes_tables_and_figures(tmp_path: Path) -> None:
    lines: list[str] = []
    result = experiment(
        names=["S1", "S4"],
        output=tmp_path,
        rollouts=2,
        steps=30,
        workers=1,
        progress=None,
        report=lines.append,
    )
    for name in ("table_md", "table_csv", "summary", "arrays", "fig1", "fig2", "fig3", "fig4"):
        assert result.outputs[name].is_file(), name
    with result.outputs["table_csv"].open() as stream:
        rows = list(csv.DictReader(stream))
    assert [row["scenario"] for row in rows] == ["S1", "S4"]
    assert [row["seed"] for row in rows] == ["1", "4"]
    summary = json.loads(result.outputs["summary"].read_text())
    assert summary["conditions"][1]["calibration"]["delta_p99"] > 0
    assert summary["conditions"][1]["scenario"]["controller"]["delta_p99"] > 0
    table = result.outputs["table_md"].read_text()
    assert "| S4: " in table and "11.1 ± 0.8%" in table  # the paper's value beside ours
    assert any("time outside solver calls" in line for line in lines)
    assert result.rollout_count == 4 and result.step_count == 120


def test_pool_gives_the_same_results_as_one_process() -> None:
    scenarios = prepare_scenarios(["S2", "S4"], rollouts=3, steps=25)
    serial = run_experiment(scenarios, workers=1)
    pooled = run_experiment(scenarios, workers=2)
    for a, b in zip(serial.conditions, pooled.conditions, strict=True):
        assert [r.rollout for r in b.rollouts] == [0, 1, 2]
        for ra, rb in zip(a.rollouts, b.rollouts, strict=True):
            np.testing.assert_array_equal(ra.states, rb.states)
            np.testing.assert_array_equal(ra.delays, rb.delays)


def test_pool_runs_measured_compute_time_with_tables_shipped_once() -> None:
    # measured send times: the link runs in the loops, on tables built in the preparation
    scenarios = prepare_scenarios(["S3"], rollouts=5, steps=15, compute_time="measured")
    result = run_experiment(scenarios, workers=2)
    rollouts = result.conditions[0].rollouts
    assert [r.rollout for r in rollouts] == [0, 1, 2, 3, 4]
    for rollout in rollouts:
        assert rollout.delivered.any()
        assert np.all(np.isfinite(rollout.delays[rollout.delivered]))
        assert np.all(rollout.send_times > rollout.times[:-1])  # sent after each solve
    assert result.calibration_time > 0 and result.shutdown_time >= 0


def test_overrides_are_validated() -> None:
    with pytest.raises(ConfigError, match=r"--rollouts"):
        prepare_scenarios(["S1"], rollouts=0)
    with pytest.raises(ConfigError, match=r"controller\.backend"):
        prepare_scenarios(["S1"], backend="simplex")


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--workers", "0"], "--workers: must be an integer in [1, "),
        (["--scenarios", "S9"], "scenario: no file 'S9'"),
        (["--compute-time", "soon"], "--compute-time: must be 'measured'"),
        (["--steps", "0"], "--steps: must be an integer in [1, inf)"),
    ],
)
def test_cli_errors_are_one_line_exit_2(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    code = main([*argv, "--output", str(tmp_path), "--quiet"])
    captured = capsys.readouterr()
    assert code == 2
    assert message in captured.err
    assert captured.err.count("\n") == 1
    assert "Traceback" not in captured.err
