"""Link tables warmed and link outcomes run before the rollouts: results unchanged."""

from __future__ import annotations

import numpy as np
import pytest

from wifi6_link_emulator.streams import contention_tables
from wifi_nmpc_bringup.batch.loop import (
    precomputable_link,
    rollout_link_outcomes,
    run_rollout,
    warm_link_tables,
)
from wifi_nmpc_bringup.config.scenario import load_scenario, scenario_from_dict
from wifi_nmpc_common.errors import ConfigError


def test_warmed_tables_cover_the_rollouts_and_change_nothing() -> None:
    scenario = load_scenario("S3").replace(steps=60, rollouts=2)
    warmed = contention_tables(scenario.link, scenario.seed)
    count = warm_link_tables(scenario, warmed)
    assert count == warmed.table_count > 3  # S3's window-start bursts need many tables
    cold = contention_tables(scenario.link, scenario.seed)
    for rollout in range(scenario.rollouts):
        with_warm = run_rollout(scenario, rollout, contention=warmed)
        assert warmed.table_count == count  # no table built inside the loop
        with_cold = run_rollout(scenario, rollout, contention=cold)
        np.testing.assert_array_equal(with_warm.delays, with_cold.delays)
        np.testing.assert_array_equal(with_warm.states, with_cold.states)
    assert cold.table_count == count  # the same tables, built lazily


def test_ideal_link_needs_no_tables() -> None:
    scenario = load_scenario("S1")
    model = contention_tables(load_scenario("S3").link, 0)
    assert warm_link_tables(scenario, model) == 0


def test_precomputed_link_outcomes_give_the_live_loop_bit_for_bit() -> None:
    scenario = load_scenario("S3").replace(steps=60, rollouts=2)
    tables = contention_tables(scenario.link, scenario.seed)
    for rollout in range(scenario.rollouts):
        outcomes = rollout_link_outcomes(scenario, rollout, tables)
        assert outcomes.rollout == rollout and outcomes.delays.shape == (60,)
        live = run_rollout(
            scenario, rollout, contention=contention_tables(scenario.link, scenario.seed)
        )
        read = run_rollout(scenario, rollout, link_outcomes=outcomes)
        np.testing.assert_array_equal(read.states, live.states)
        np.testing.assert_array_equal(read.delays, live.delays)
        np.testing.assert_array_equal(read.delivered, live.delivered)
        np.testing.assert_array_equal(read.send_times, outcomes.send_times)
        np.testing.assert_array_equal(read.commands, live.commands)


def test_link_outcomes_are_refused_where_they_do_not_fit() -> None:
    scenario = load_scenario("S3").replace(steps=20, rollouts=2)
    tables = contention_tables(scenario.link, scenario.seed)
    outcomes = rollout_link_outcomes(scenario, 0, tables)
    assert precomputable_link(scenario)
    with pytest.raises(ConfigError, match="link_outcomes"):
        run_rollout(scenario, 1, link_outcomes=outcomes)  # another rollout's
    with pytest.raises(ConfigError, match="link_outcomes"):
        run_rollout(scenario.replace(steps=21), 0, link_outcomes=outcomes)
    measured_data = scenario.to_dict()
    measured_data["batch"]["compute_time"] = "measured"
    measured = scenario_from_dict(measured_data)
    assert not precomputable_link(measured)
    with pytest.raises(ConfigError, match=r"batch\.compute_time"):
        rollout_link_outcomes(measured, 0, tables)
    with pytest.raises(ConfigError, match="link_outcomes"):
        run_rollout(measured, 0, link_outcomes=outcomes)
    ideal = load_scenario("S1").replace(steps=20)
    assert not precomputable_link(ideal)
    with pytest.raises(ConfigError, match=r"link\.enabled"):
        rollout_link_outcomes(ideal, 0, tables)
