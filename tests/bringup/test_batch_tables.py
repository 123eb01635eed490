"""Link tables warmed before the rollouts: exactly the ones they use, results unchanged."""

from __future__ import annotations

import numpy as np

from wifi_nmpc_bringup.batch import build_contention_model, run_rollout, warm_link_tables
from wifi_nmpc_bringup.scenario import load_scenario


def test_warmed_tables_cover_the_rollouts_and_change_nothing() -> None:
    scenario = load_scenario("S3").replace(steps=60, rollouts=2)
    warmed = build_contention_model(scenario.link, scenario.seed)
    count = warm_link_tables(scenario, warmed)
    assert count == warmed.table_count > 3  # S3's window-start bursts need many tables
    cold = build_contention_model(scenario.link, scenario.seed)
    for rollout in range(scenario.rollouts):
        with_warm = run_rollout(scenario, rollout, contention=warmed)
        assert warmed.table_count == count  # no table built inside the loop
        with_cold = run_rollout(scenario, rollout, contention=cold)
        np.testing.assert_array_equal(with_warm.delays, with_cold.delays)
        np.testing.assert_array_equal(with_warm.states, with_cold.states)
    assert cold.table_count == count  # the same tables, built lazily


def test_ideal_link_needs_no_tables() -> None:
    scenario = load_scenario("S1")
    model = build_contention_model(load_scenario("S3").link, 0)
    assert warm_link_tables(scenario, model) == 0
