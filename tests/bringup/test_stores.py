"""The sweep's stores of access tables and calibrations: the same records, bit for bit."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import pytest

from wifi_nmpc_bringup.batch.residuals import batch_calibrated
from wifi_nmpc_bringup.config.scenario import scenario_from_dict
from wifi_nmpc_bringup.experiments.calibrations import CalibrationStore, stored_calibrated
from wifi_nmpc_bringup.experiments.cells import (
    TIMING_FIELDS,
    apply_overrides,
    load_raw,
    reproducible,
    run_cell_group,
)
from wifi_nmpc_bringup.experiments.sweep import parse_spec, run_sweep
from wifi_nmpc_bringup.experiments.sweep_speed import cache_figures, cache_line
from wifi_nmpc_common import cache
from wifi_nmpc_common.errors import ConfigError

SMALL = {"steps": 6, "rollouts": 2, "link.contention.n_stations": 8}


def _cell(name: str) -> dict[str, Any]:
    return apply_overrides(load_raw(name), SMALL)


def _records(results: list[dict[str, Any]]) -> list[list[dict[str, Any]]]:
    return [[reproducible(r) for r in result["records"]] for result in results]


def test_cells_from_the_stores_give_the_records_of_a_fresh_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    cells = [_cell("stress/nmpc"), _cell("stress/wireless_aware")]
    monkeypatch.setenv(cache.ENABLED_ENV, "0")
    fresh = run_cell_group(cells)
    monkeypatch.setenv(cache.ENABLED_ENV, "1")
    monkeypatch.setenv(cache.ROOT_ENV, str(tmp_path))
    cold = run_cell_group(cells)
    warm = run_cell_group(cells)
    assert _records(fresh) == _records(cold) == _records(warm)
    assert [r["calibration"] for r in fresh] == [r["calibration"] for r in warm]
    assert sum(r["tables_built"] for r in cold) > 0
    assert sum(r["tables_loaded"] for r in cold) == 0
    assert sum(r["tables_built"] for r in warm) == 0
    # (fewer: a stored calibration runs no calibration rollouts, whose phases are their own)
    assert 0 < sum(r["tables_loaded"] for r in warm) <= sum(r["tables_built"] for r in cold)
    assert [r.get("calibration_stored") for r in cold] == [False, False]
    assert [r.get("calibration_stored") for r in warm] == [False, True]  # nmpc: none to store
    line = cache_line(cache_figures([{**r, "ran": True} for r in warm]))
    assert "0 built" in line and "1 from the store" in line


def test_a_stored_calibration_is_the_calibrated_scenario(tmp_path: Path) -> None:
    raw = _cell("stress/wireless_aware")
    scenario = scenario_from_dict(raw)
    expected, calibration = batch_calibrated(scenario)
    assert calibration is not None
    store = CalibrationStore(tmp_path, code="test")
    first, mapping, stored = stored_calibrated(raw, scenario, None, store)
    assert not stored and first == expected and mapping == calibration.to_dict()
    again, mapping_again, stored_again = stored_calibrated(raw, scenario, None, store)
    assert stored_again and again == expected and mapping_again == mapping
    # another rollout count is the same calibration; another code is not
    more = apply_overrides(raw, {"rollouts": 5})
    assert stored_calibrated(more, scenario_from_dict(more), None, store)[2]
    assert CalibrationStore(tmp_path, code="other").load(raw) is None


def test_a_stored_calibration_error_is_raised_again(tmp_path: Path) -> None:
    raw = _cell("stress/wireless_aware")
    store = CalibrationStore(tmp_path, code="test")
    store.save(raw, {"error": "does not fit (delta_p99)", "field": "controller.calibrate"})
    with pytest.raises(ConfigError, match=r"^controller.calibrate: does not fit \(delta_p99\)$"):
        stored_calibrated(raw, scenario_from_dict(raw), None, store)
    (entry,) = tmp_path.glob("*.json")
    entry.write_text("{ truncated")
    assert store.load(raw) is None


def test_a_sweep_builds_its_tables_up_front_and_gives_the_same_rollouts(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    spec = parse_spec(
        {
            "scenarios": ["stress/nmpc", "stress/tube_paper"],
            "grid": {"link.contention.n_stations": [8], "link.twt.wake_interval": [0.13, 0.19]},
            "rollouts": 2,
            "steps": 6,
        }
    )
    lines: list[str] = []
    plain = run_sweep(
        spec,
        tmp_path / "plain",
        workers=2,
        draw_figures=False,
        progress=None,
        report=lines.append,
        cache=False,
    )
    assert plain["cache"]["store"] == "off" and plain["cache"]["tables_prebuilt"] == 0
    monkeypatch.setenv(cache.ROOT_ENV, str(tmp_path / "unused"))
    ahead = run_sweep(
        spec,
        tmp_path / "ahead",
        workers=2,
        draw_figures=False,
        progress=None,
        report=lines.append,
        cache_dir=tmp_path / "store",
    )
    assert ahead["cache"]["store"] == str(tmp_path / "store")
    assert ahead["cache"]["tables_prebuilt"] > 0
    # the cells built what the list of nominal send instants could not foresee, if anything
    assert ahead["cache"]["tables_built"] < ahead["cache"]["tables_prebuilt"]
    assert not (tmp_path / "unused").exists()
    assert any("built up front in every worker" in line for line in lines)
    assert _rows(tmp_path / "plain") == _rows(tmp_path / "ahead")


def _rows(output: Path) -> list[dict[str, str]]:
    with (output / "rollouts.csv").open(encoding="utf-8") as handle:
        return [
            {k: v for k, v in row.items() if k not in TIMING_FIELDS}
            for row in csv.DictReader(handle)
        ]
