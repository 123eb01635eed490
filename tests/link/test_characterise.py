"""The characterisation tool: outputs, seed reproducibility, CLI errors."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from wifi6_link_emulator.characterise import (
    characterise,
    main,
    run_sweep,
    sweep_intervals_ms,
    table_i_markdown,
)
from wifi6_link_emulator.config import LinkConfig


def test_grid_includes_table_i_intervals() -> None:
    assert sweep_intervals_ms(50, 200, 40) == [50, 90, 100, 130, 170, 190, 200]


def test_outputs_and_resonance(tmp_path: Path) -> None:
    result, paths = characterise(
        LinkConfig.from_dict({}), tmp_path, seed=3, n_packets=2000, step_ms=50
    )
    names = {p.name for p in paths}
    assert names == {
        "sweep.csv",
        "sweep.json",
        "table1.md",
        "fig1_latency_cdf.png",
        "fig2_delta_p99.png",
    }
    assert all(p.stat().st_size > 0 for p in paths)
    rows = list(csv.DictReader((tmp_path / "sweep.csv").open()))
    assert len(rows) == 2 * len(sweep_intervals_ms(50, 200, 50))
    document = json.loads((tmp_path / "sweep.json").read_text())
    assert document["seed"] == 3 and LinkConfig.from_dict(document["config"]) == result.config
    assert result.resonance_ratio(8) >= 20
    assert 80e-3 < result.point(190, 8).statistics.delta_p99 < 100e-3
    assert result.point(100, 32).statistics.mean > result.point(100, 8).statistics.mean
    table = (tmp_path / "table1.md").read_text()
    assert "paper P99_dev" in table and "| 190 | 8 |" in table
    # individual TWT beside the broadcast rows: fewer stations per SP, less contention
    assert "individual x2 delta_P99" in table
    individual = {
        (p["wake_interval"], p["n_stations"]): p for p in document["individual_twt"]["points"]
    }
    broadcast = {(p["wake_interval"], p["n_stations"]): p for p in document["points"]}
    assert individual[(0.1, 32)]["mean"] < broadcast[(0.1, 32)]["mean"]
    assert "individual TWT, 8 STAs" in table  # its resonance ratio


def test_same_seed_same_numbers() -> None:
    base = LinkConfig.from_dict({})
    a = run_sweep(base, [100, 190], [8], 500, 11)
    b = run_sweep(base, [100, 190], [8], 500, 11)
    assert table_i_markdown(a) == table_i_markdown(b)


@pytest.mark.parametrize(
    ("argv", "parameter"),
    [
        (["--step-ms", "0"], "--step-ms"),
        (["--packets", "0"], "--packets"),
        (["--min-ms", "0"], "--min-ms"),
        (["--min-ms", "100", "--max-ms", "50"], "--max-ms"),
        (["--stations", "0"], "--stations"),
        (["--workers", "0"], "--workers"),
    ],
)
def test_cli_bad_input_exits_2_with_one_line(
    argv: list[str], parameter: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([*argv, "--out", str(tmp_path), "--no-figures"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and parameter in err[0] and "must be" in err[0]


def test_cli_bad_config_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    config = tmp_path / "link.yaml"
    config.write_text("link:\n  twt:\n    wake_interval: -0.1\n")
    assert main(["--config", str(config), "--out", str(tmp_path), "--no-figures"]) == 2
    assert "link.twt.wake_interval" in capsys.readouterr().err


def test_cli_runs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert (
        main(["--step-ms", "50", "--packets", "300", "--out", str(tmp_path), "--no-figures"]) == 0
    )
    out = capsys.readouterr().out
    assert "Resonance ratio" in out and "wrote" in out


def test_tables_built_in_worker_processes_give_the_same_sweep() -> None:
    from wifi6_link_emulator.contention import ContentionModel
    from wifi6_link_emulator.prebuild import control_requests, prebuild_tables
    from wifi_nmpc_common.rng import child_rng

    base = LinkConfig.from_dict({})
    serial = run_sweep(base, [95, 100], [8], 300, 3)
    parallel = run_sweep(base, [95, 100], [8], 300, 3, workers=2)
    for a, b in zip(serial.points, parallel.points, strict=True):
        assert a.delays.tobytes() == b.delays.tobytes()
    # SP 95 ms, sent 2 ms after the tick: of the 19 phases the 10 Hz packets meet, only
    # 2 ms after the SP start is inside the wake window (7 ms and more: after it), so
    # the tables are the SP start's (the others wait for it) and 2 ms's (a few floats
    # apart by rounding, one table)
    config = base.updated({"twt": {"wake_interval": 0.095}, "traffic": {"compute_time": 0.002}})
    requests = control_requests(config, 300)
    assert sorted({round(since, 6) for _, since, _ in requests}) == [0.0, 0.002]
    model = ContentionModel(config, child_rng(3, "t"))
    assert prebuild_tables([(model, requests)], 1) == 0  # one process: built on first use
    assert prebuild_tables([(model, requests)], 2) == 2
    assert model.missing_access_keys(requests) == []


def test_prebuild_rejects_a_bad_worker_count() -> None:
    from wifi6_link_emulator.prebuild import prebuild_tables
    from wifi_nmpc_common.errors import ConfigError

    with pytest.raises(ConfigError, match="workers"):
        prebuild_tables([], 0)
