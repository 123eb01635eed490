"""The sweep: bad specs, resume, executors bit for bit, the tidy table and maps."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from wifi_nmpc_bringup.experiments.cells import (
    apply_overrides,
    cell_id,
    load_raw,
    reproducible,
    run_cell,
    run_cell_group,
    tables_key,
)
from wifi_nmpc_bringup.experiments.executors import DaskExecutor, LocalExecutor, run_cells
from wifi_nmpc_bringup.experiments.sweep import (
    main,
    parse_spec,
    run_sweep,
    solve_shares,
    target_line,
)
from wifi_nmpc_common.errors import ConfigError

SMALL = {"steps": 6, "rollouts": 2}


def _cell(**overrides: object) -> dict[str, object]:
    return apply_overrides(load_raw("stress/nmpc"), {**SMALL, **overrides})


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--scenarios", "stress/nmpc", "--grid", "link.twt.nonsense=1"], "link.twt.nonsense"),
        (["--scenarios", "stress/nmpc"], "sweep.grid: is empty"),
        (["--scenarios", "stress/nmpc", "--grid", "link.twt.wake_interval="], "--grid"),
        (
            ["--scenarios", "stress/nmpc", "--grid", "link.twt.wake_interval=fast"],
            "must be a number",
        ),
        (["--scenarios", "stress/nmpc", "--grid", "link.contention.n_stations=2.5"], "n_stations"),
        (["--scenarios", "no_such_file", "--grid", "seed=1"], "no file"),
        (["--scenarios", "stress/nmpc", "--grid", "seed=1", "--rollouts", "0"], "rollouts"),
    ],
)
def test_bad_sweep_specs_give_a_one_line_error(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([*argv, "--output", str(tmp_path), "--quiet"]) == 2
    error = capsys.readouterr().err
    assert error.startswith("sweep: error: ") and message in error
    assert error.count("\n") == 1 and "Traceback" not in error
    assert not (tmp_path / "cells").exists()  # nothing ran


def test_parse_spec_rejects_unknown_keys_and_empty_values() -> None:
    with pytest.raises(ConfigError, match=r"sweep\.colour"):
        parse_spec({"scenarios": ["stress/nmpc"], "grid": {"seed": [1]}, "colour": 1})
    with pytest.raises(ConfigError, match=r"sweep\.grid\.seed"):
        parse_spec({"scenarios": ["stress/nmpc"], "grid": {"seed": []}})


def test_overrides_by_dotted_path_and_peak_speed() -> None:
    raw = _cell(**{"link.twt.wake_interval": 0.1, "world.reference.peak_speed": 0.6})
    assert raw["link"]["twt"]["wake_interval"] == 0.1
    assert raw["world"]["reference"]["period"] == pytest.approx(12.5 * 0.7539822368615504 / 0.6)
    assert cell_id(raw) != cell_id(_cell())
    assert cell_id(raw) == cell_id(json.loads(json.dumps(raw)))


def test_resume_skips_finished_cells(tmp_path: Path) -> None:
    cells = [_cell(), _cell(**{"link.twt.wake_interval": 0.1})]
    executor = LocalExecutor(1)
    try:
        first, skipped = run_cells(cells, executor, tmp_path, None)
        assert skipped == 0 and all(r["ran"] for r in first)
        again, skipped = run_cells(cells, executor, tmp_path, None)
    finally:
        executor.close()
    assert skipped == 2 and not any(r["ran"] for r in again)
    # the stored records are the ones run (NaN fields compare through their JSON text)
    assert json.dumps([r["records"] for r in again]) == json.dumps([r["records"] for r in first])
    assert sorted(p.stem for p in tmp_path.glob("*.json")) == sorted(cell_id(c) for c in cells)


def test_local_pool_and_dask_local_cluster_agree_bit_for_bit() -> None:
    cells = [_cell(), _cell(**{"link.contention.n_stations": 32})]
    direct = [run_cell(cell) for cell in cells]
    results = {}
    for executor in (LocalExecutor(2), DaskExecutor(None, workers=2, processes=False)):
        try:
            by_group = dict(executor.run([[cell] for cell in cells]))
            results[executor.name] = {i: group[0] for i, group in by_group.items()}
        finally:
            executor.close()
    for by_index in results.values():
        for index, expected in enumerate(direct):
            got = by_index[index]["records"]
            assert json.dumps([reproducible(r) for r in got]) == json.dumps(
                [reproducible(r) for r in expected["records"]]
            )


def test_sweep_writes_the_tidy_table_and_heatmaps(tmp_path: Path) -> None:
    spec = parse_spec(
        {
            "scenarios": ["stress/baseline", "stress/nmpc"],
            "grid": {"link.twt.wake_interval": [0.1, 0.19]},
            **SMALL,
        }
    )
    lines: list[str] = []
    summary = run_sweep(spec, tmp_path, workers=1, progress=None, report=lines.append)
    assert summary["cells"] == 4 and summary["skipped"] == 0
    with (tmp_path / "results.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert {row["controller"] for row in rows} == {"baseline", "nmpc"}
    assert {row["link.twt.wake_interval"] for row in rows} == {"0.1", "0.19"}
    for name in ("violation", "rmse", "violation_diff", "rmse_diff"):
        assert (tmp_path / f"heatmap_{name}.png").stat().st_size > 0
    assert any("rollout-steps/s per worker" in line for line in lines)
    resumed = run_sweep(
        spec, tmp_path, workers=1, progress=None, report=lines.append, draw_figures=False
    )
    assert resumed["skipped"] == 4


def test_cells_sharing_link_tables_give_the_results_they_give_alone() -> None:
    tube = apply_overrides(load_raw("stress/tube_state"), SMALL)
    cells = [_cell(), tube]
    assert tables_key(cells[0]) == tables_key(cells[1])
    together = run_cell_group(cells)
    for cell, result in zip(cells, together, strict=True):
        alone = run_cell(cell)
        assert json.dumps([reproducible(r) for r in result["records"]]) == json.dumps(
            [reproducible(r) for r in alone["records"]]
        )
        assert result["calibration"] == alone["calibration"]


def test_throughput_against_the_targets_and_the_solve_share_per_scenario() -> None:
    speed = {"ratio_to_solve_bound": 0.26, "rollouts_per_minute": 282.0}
    assert target_line(speed) == (
        "targets: 26% of the solve bound (target >= 80%: NOT met); 1000 rollouts in 3.5 min "
        "at this rate (target < 10 min: met)"
    )
    fast = {"ratio_to_solve_bound": 0.85, "rollouts_per_minute": 50.0}
    assert "(target >= 80%: met)" in target_line(fast) and "20.0 min" in target_line(fast)
    results = [
        {"name": "a", "ran": True, "solve_time": 1.0, "wall_time": 4.0},
        {"name": "a", "ran": True, "solve_time": 3.0, "wall_time": 4.0},
        {"name": "b", "ran": True, "solve_time": 1.0, "wall_time": 10.0},
        {"name": "c", "ran": False, "solve_time": 1.0, "wall_time": 1.0},  # resumed: not timed
    ]
    assert solve_shares(results) == {"a": 0.5, "b": 0.1}


def test_explicit_output_wins_over_the_spec_output(tmp_path: Path) -> None:
    spec = tmp_path / "spec.yaml"
    spec_output = tmp_path / "from_spec"
    spec.write_text(
        "scenarios: [stress/nmpc]\n"
        "grid: {link.twt.wake_interval: [0.1]}\n"
        f"rollouts: 1\nsteps: 3\noutput: {spec_output}\n",
        encoding="utf-8",
    )
    explicit = tmp_path / "explicit"
    argv = ["--spec", str(spec), "--workers", "1", "--no-figures", "--quiet"]
    assert main([*argv, "--output", str(explicit)]) == 0
    assert (explicit / "results.csv").is_file() and not spec_output.exists()
    assert main(argv) == 0
    assert (spec_output / "results.csv").is_file()
