"""Fixtures of the fault suite: a ROS domain whose participants orchestrate can watch."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from wifi_nmpc_bringup.config.scenario import Scenario, load_scenario
from wifi_nmpc_common.dds_domain import owned_domain
from wifi_nmpc_common.world.world import World, WorldConfig


@pytest.fixture
def watched_domain() -> int:
    """A free ROS domain below the ephemeral port range (foreign participants detectable).

    Picked (and its lock released) now; the test's orchestrate takes it again.
    """
    with owned_domain(None) as domain:
        return domain


@pytest.fixture
def watched_env(ros_env: dict[str, str], watched_domain: int) -> dict[str, str]:
    """``ros_env`` on :func:`watched_domain`."""
    return {**ros_env, "ROS_DOMAIN_ID": str(watched_domain)}


@pytest.fixture
def crossing() -> Scenario:
    """S1 with a disc (r 0.6 m) crossing the path at 4 m/s where the robot is at 1.5 s."""
    base = load_scenario("S1")
    at = World(base.world).reference.states([1.5])[0]
    world = base.world.to_dict()
    disc = {"radius": 0.6, "start": [float(at[0]) + 6.0, float(at[1])], "velocity": [-4.0, 0.0]}
    world["moving_obstacles"] = [disc]
    return base.replace(world=WorldConfig.from_dict(world, "world"), name="S1crossing")


@pytest.fixture
def crossing_file(crossing: Scenario, tmp_path: Path) -> Path:
    """:func:`crossing` as a scenario file for orchestrate."""
    path = tmp_path / "S1crossing.yaml"
    path.write_text(yaml.safe_dump(crossing.to_dict(), sort_keys=False))
    return path
