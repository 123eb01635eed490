"""Where a lockstep run's wall time goes: the waits per kind, per tick (no ROS)."""

from __future__ import annotations

import pytest

from unicycle_sim.lockstep import Lockstep
from unicycle_sim.plant import PlantConfig, UnicyclePlant
from unicycle_sim.plant_driver import PlantDriver
from unicycle_sim.plant_settings import PlantNodeConfig
from unicycle_sim.wait_profile import WaitProfile
from wifi_nmpc_common.rng import child_rng
from wifi_nmpc_common.wire import NS

MS = NS // 1000


def test_waits_add_up_per_kind_and_per_tick() -> None:
    profile = WaitProfile()
    assert profile.line(10) == "waits per tick [ms]: none"
    profile.begin("status", 1.0)
    profile.end(1.004)
    profile.begin(None, 1.004)  # waiting for nothing: the plant's own steps
    profile.end(1.005)
    profile.begin("status", 2.0)
    profile.end(2.002)
    profile.end(3.0)  # no wait begun: nothing counted
    assert profile.counts == {"status": 2, "step": 1}
    assert profile.totals["status"] == pytest.approx(0.006)
    line = profile.line(2)
    assert line.startswith("waits per tick [ms]: status 3.000 (2), step 0.500 (1)")
    assert line.endswith("sum 3.500")


def test_the_driver_times_each_wait_from_its_start_to_the_event_that_ends_it() -> None:
    settings = PlantNodeConfig.from_dict({"publish_clock": True, "end_time": 1.0})
    lockstep = Lockstep(settings.lockstep_config(100 * MS))
    plant = UnicyclePlant(PlantConfig(), (0.0, 0.0, 0.0), child_rng(0, "test"))
    driver = PlantDriver(plant, settings, lockstep)
    driver.on_lockstep_timer(0.0, lambda: True)  # start: the first status (discovery)
    driver.on_status(0, 2 * MS, 0.5)  # 0.5 s of start, then the send: waits for the record
    driver.on_record(0, 0, None, 0.503)  # dropped: on to tick 1, which waits for its status
    driver.on_status(1, 102 * MS, 0.510)
    assert driver.profile.totals["start"] == pytest.approx(0.5)
    assert driver.profile.totals["record"] == pytest.approx(0.003)
    assert driver.profile.totals["status"] == pytest.approx(0.007)
    assert "waits per tick [ms]: start" in driver.finish_line()
