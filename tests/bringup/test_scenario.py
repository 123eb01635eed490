"""Scenario files: the shipped conditions load, bad files fail with clear errors."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml

from unicycle_sim.plant import PlantConfig
from wifi_nmpc_bringup.config.scenario import (
    PAPER_CONDITIONS,
    load_scenario,
    scenario_from_dict,
    shipped_scenarios,
)
from wifi_nmpc_bringup.graph.params import node_sections
from wifi_nmpc_common.errors import ConfigError


def test_the_five_conditions_ship_and_load() -> None:
    assert set(PAPER_CONDITIONS) <= set(shipped_scenarios())
    scenarios = {name: load_scenario(name) for name in PAPER_CONDITIONS}
    assert not scenarios["S1"].link.enabled
    assert scenarios["S2"].link.twt.wake_interval == pytest.approx(0.1)
    assert scenarios["S3"].link.twt.wake_interval == pytest.approx(0.19)
    assert scenarios["S4"].controller.variant == "tube" and scenarios["S4"].calibrate
    assert scenarios["S4d"].link.contention.n_stations == 32
    for scenario in scenarios.values():
        assert scenario.steps == 200 and scenario.dt == pytest.approx(0.1)
        assert scenario.rollouts == 8
        assert len(scenario.world.obstacles) == 3
    assert len({s.seed for s in scenarios.values()}) == 5


def test_dense_tube_and_the_paired_tube_condition() -> None:
    # S4d: 32 STAs at SP = 190 ms (the paper's IV-C design example); S3t: the link of S3
    dense = load_scenario("S4d")
    assert dense.link.contention.n_stations == 32
    assert dense.link.twt.wake_interval == pytest.approx(0.19)
    standard, tube = load_scenario("S3"), load_scenario("S3t")
    assert tube.controller.variant == "tube" and tube.calibrate
    assert tube.link.to_dict() == standard.link.to_dict() and tube.seed == standard.seed


def test_shipped_scenarios_use_near_hard_obstacles_with_the_detour() -> None:
    for name in shipped_scenarios():
        controller = load_scenario(name).controller
        assert controller.obstacle_slack_weight >= 1000.0
        assert controller.reference_detour


@pytest.mark.parametrize("name", PAPER_CONDITIONS)
def test_round_trip(name: str) -> None:
    scenario = load_scenario(name)
    again = scenario_from_dict(scenario.to_dict())
    assert again.to_dict() == scenario.to_dict()


def _base() -> dict[str, Any]:
    data: dict[str, Any] = load_scenario("S2").to_dict()
    return data


def _write(tmp_path: Path, data: object) -> Path:
    path = tmp_path / "scenario.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


@pytest.mark.parametrize(
    ("change", "pattern"),
    [
        (lambda d: d.pop("seed"), r"seed: is required"),
        (lambda d: d.update(seed=-1), r"seed: must be an integer in \[0, 4294967295\]"),
        (lambda d: d.update(steps=0), r"steps: must be an integer in \[1, "),
        (lambda d: d.update(dt=0.0), r"dt: must be in \(0, inf\)"),
        (lambda d: d.update(colour="red"), r"colour: unknown key"),
        (lambda d: d.update(name="a b"), r"name: must be a non-empty string"),
        (lambda d: d["link"]["twt"].update(wake_interval=-0.1), r"link\.twt\.wake_interval"),
        (lambda d: d["controller"].update(variant="magic"), r"controller\.variant: must be one of"),
        (
            lambda d: d["controller"].update(dt=0.05),
            r"controller\.dt: must equal the scenario's dt",
        ),
        (lambda d: d["controller"].update(calibrate="yes"), r"controller\.calibrate: must be true"),
        (lambda d: d["plant"].update(command_timeout=-1), r"plant\.command_timeout"),
        (lambda d: d["world"]["obstacles"][2].update(radius=0), r"world\.obstacles\[2\]\.radius"),
        (lambda d: d["world"]["reference"].update(period=5.0), r"world\.reference\.period: the"),
        (lambda d: d["batch"].update(compute_time="fast"), r"batch\.compute_time: must be"),
        (lambda d: d.update(graph=[1, 2]), r"graph: must be a mapping"),
    ],
)
def test_validation_errors_name_the_field(tmp_path: Path, change: Any, pattern: str) -> None:
    data = _base()
    change(data)
    with pytest.raises(ConfigError, match=pattern):
        load_scenario(_write(tmp_path, data))


def test_error_names_the_file(tmp_path: Path) -> None:
    data = _base()
    data["steps"] = "many"
    with pytest.raises(ConfigError, match=r"scenario\.yaml: steps: must be an integer"):
        load_scenario(_write(tmp_path, data))


def test_not_yaml_and_not_a_mapping(tmp_path: Path) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text("name: [unclosed", encoding="utf-8")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_scenario(path)
    with pytest.raises(ConfigError, match="must hold a mapping"):
        load_scenario(_write(tmp_path, [1, 2, 3]))


def test_unknown_scenario_name() -> None:
    with pytest.raises(ConfigError, match=r"scenario: no file 'S9'.*S1, S2"):
        load_scenario("S9")


def test_graph_section_is_passed_through(tmp_path: Path) -> None:
    data = _base()
    data["graph"] = {}
    scenario = load_scenario(_write(tmp_path, data))
    assert scenario.graph is not None


def test_with_controller_revalidates() -> None:
    scenario = load_scenario("S4")
    assert scenario.with_controller(delta_p99=0.003).controller.delta_p99 == 0.003
    with pytest.raises(ConfigError, match="delta_p99"):
        scenario.with_controller(delta_p99=-0.5)


def test_link_changes_apply_to_each_rollouts_drawn_twt_phase() -> None:
    data = load_scenario("S2switch").to_dict()
    data["link"]["twt"]["phase"] = "random"
    scenario = scenario_from_dict(data)
    assert not scenario.twt_phase_pinned
    phases = set()
    for rollout in range(3):
        base, switched = scenario.rollout_link_schedule(rollout).configs
        assert base == scenario.rollout_link(rollout)
        assert switched.twt.wake_interval == 0.19
        assert switched.twt.phase == base.twt.phase  # the change keeps the rollout's phase
        phases.add(base.twt.phase)
    assert len(phases) == 3


def test_stress_plans_play_to_run_out_and_the_plant_node_gets_the_rule() -> None:
    # the stress suite's plant rule (docs/experiments.md): plans are played until they run
    # out; every file has the same plant section (paired draws); the plant node's config
    # file carries it, and the paper conditions keep the default (command_timeout)
    names = ("baseline", "nmpc", "tube_paper", "delay_comp", "tube_state", "wireless_aware")
    plants = {load_scenario(f"stress/{name}").plant for name in names}
    assert len(plants) == 1
    (plant,) = plants
    assert plant.plan_timeout == "run_out" and plant.command_timeout == 0.5
    assert plant.plan_command_timeout is None
    node_plant = node_sections(load_scenario("stress/nmpc"))["plant"]["plant"]
    assert node_plant["plan_timeout"] == "run_out"
    assert PlantConfig.from_dict(node_plant, "plant") == plant
    s3 = load_scenario("S3").plant
    assert s3.plan_timeout == "command_timeout" and s3.plan_command_timeout == 0.5
