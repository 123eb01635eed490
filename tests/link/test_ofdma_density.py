"""The characterise --access axis: density sweep, table, figure, CLI."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from wifi6_link_emulator.characterise import main
from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.ofdma_density import (
    TWT_CASES,
    density_markdown,
    mean_ci,
    parse_access,
    run_density,
    write_density,
)
from wifi_nmpc_common.errors import ConfigError


def test_parse_access() -> None:
    assert parse_access("su,ofdma") == ["su", "ofdma"]
    assert parse_access(" ofdma , su,ofdma") == ["ofdma", "su"]
    for bad in ("su,mu", "", ","):
        with pytest.raises(ConfigError, match=r"^--access: "):
            parse_access(bad)


def test_mean_ci() -> None:
    mean, half = mean_ci(np.array([1.0, 2.0, 3.0]))
    assert mean == 2.0
    assert half == pytest.approx(4.302653 * 1.0 / np.sqrt(3), rel=1e-5)


def test_density_points_table_and_figure(tmp_path: Path) -> None:
    points = run_density(LinkConfig.from_dict({}), ["su", "ofdma"], (4, 16), 300, 3, seed=2)
    assert len(points) == len(TWT_CASES) * 2 * 2
    assert all(p.p99.size == 3 and (p.p99 >= p.p50).all() for p in points)
    # the same seeds give the same numbers
    again = run_density(LinkConfig.from_dict({}), ["su"], (4,), 300, 3, seed=2)
    np.testing.assert_array_equal(again[0].p99, points[0].p99)
    paths = write_density(points, tmp_path, 300, 2)
    assert {p.name for p in paths} == {"density.csv", "density.md", "fig_ofdma_density.png"}
    table = density_markdown(points, 300, 2)
    assert table.count("| ofdma |") == 4 and "P99 - SU P99" in table
    assert len((tmp_path / "density.csv").read_text().splitlines()) == 1 + len(points)


def test_cli_access_axis(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["--min-ms", "100", "--max-ms", "100", "--packets", "200", "--stations", "8"]
    out = ["--out", str(tmp_path), "--no-figures"]
    assert main([*argv, "--access", "su,ofdma", "--density-stations", "4", "8", *out]) == 0
    assert "| ofdma |" in capsys.readouterr().out
    assert (tmp_path / "density.md").exists()
    assert main([*argv, "--access", "su,mu", *out]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("characterise: error: --access: ") and "\n" not in err
