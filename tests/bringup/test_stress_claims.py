"""The stress suite's claims at 8 STAs / TWT 190 ms, 16 paired rollouts (slow: about a minute)."""

from __future__ import annotations

import numpy as np
import pytest

from wifi_nmpc_bringup.experiments.cells import apply_overrides, load_raw, run_cell_group
from wifi_nmpc_bringup.experiments.stats import paired_difference
from wifi_nmpc_common.rng import child_rng

pytestmark = pytest.mark.slow

REGIME = {"link.contention.n_stations": 8, "link.twt.wake_interval": 0.19, "rollouts": 16}


def test_standard_nmpc_at_190_ms_is_told_apart_from_the_baseline() -> None:
    names = ("baseline", "nmpc", "tube_paper", "delay_comp")
    raws = [apply_overrides(load_raw(f"stress/{name}"), REGIME) for name in names]
    baseline = run_cell_group(raws[:1])[0]
    others = run_cell_group(raws[1:])
    nmpc = others[0]
    rng = child_rng(10, "test", "claims")

    def values(result: dict[str, object], field: str) -> list[float]:
        return [float(r[field]) for r in result["records"]]  # type: ignore[attr-defined]

    violation = paired_difference(
        values(baseline, "violation_rate"), values(nmpc, "violation_rate"), rng
    )
    assert violation.sigmas >= 3.0 and violation.significant
    rmse = paired_difference(values(baseline, "rmse"), values(nmpc, "rmse"), rng)
    assert rmse.relative >= 0.20 and rmse.significant
    assert np.std(values(nmpc, "rmse")) > 0.0 and np.std(values(baseline, "rmse")) > 0.0
    # the paper's tube and the delay-compensated NMPC ran on the same draws
    phases = [values(result, "twt_phase") for result in (baseline, *others)]
    assert all(p == phases[0] for p in phases)
    assert values(others[1], "timeouts") == values(nmpc, "timeouts")
