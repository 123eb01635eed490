"""warm_access_tables: every table built up front, and every outcome unchanged."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.schedule import hop_schedulers
from wifi6_link_emulator.table_store import TableStore
from wifi6_link_emulator.warmup import warm_access_tables
from wifi_nmpc_bringup.config.scenario import load_scenario
from wifi_nmpc_bringup.graph.params import node_sections


def _schedulers(store: TableStore | None = None) -> list[object | None]:
    sections = node_sections(load_scenario("S2"))["link_emulator"]
    model = LinkConfig.from_dict(sections["link"], "link")
    changes = sections.get("link_changes", {})
    return list(hop_schedulers(model, changes, 11, 0, ("cmd",), store))


@pytest.mark.parametrize(("workers", "stored"), [(1, False), (2, False), (2, True)])
def test_a_warmed_link_gives_the_same_outcomes_as_a_cold_one(
    workers: int, stored: bool, tmp_path: Path
) -> None:
    store = TableStore(tmp_path / "tables") if stored else None
    cold, warm = _schedulers()[0], _schedulers(store)[0]
    built = warm_access_tables([warm, None], workers)
    assert built > 2  # one per TWT offset bucket and burst state
    arrivals = 1.0 + np.cumsum(0.001 + np.random.default_rng(3).uniform(0, 2e-4, 400))
    for t in arrivals:
        a, b = cold.transmit(float(t)), warm.transmit(float(t))  # type: ignore[union-attr]
        assert a.delivered == b.delivered
        assert a.delay == b.delay or (math.isnan(a.delay) and math.isnan(b.delay))


def test_nothing_to_warm_without_twt() -> None:
    sections = node_sections(load_scenario("S2"))["link_emulator"]
    sections["link"]["twt"] = {**sections["link"].get("twt", {}), "enabled": False}
    model = LinkConfig.from_dict(sections["link"], "link")
    schedulers = hop_schedulers(model, sections.get("link_changes", {}), 11, 0, ("cmd",))
    assert warm_access_tables(list(schedulers)) == 0


def test_a_second_warm_loads_every_table_from_the_store(tmp_path: Path) -> None:
    store = TableStore(tmp_path / "tables")
    first = _schedulers(store)[0]
    built = warm_access_tables([first], 2)
    files = sorted(p.name for p in (tmp_path / "tables").rglob("*") if p.is_file())
    assert len(files) == built > 2  # every table the warm-up asked for, kept
    second = _schedulers(store)[0]
    assert warm_access_tables([second], 2) == built
    assert second.scheduler(0).contention.stats.loaded == built  # type: ignore[union-attr]
    assert sorted(p.name for p in (tmp_path / "tables").rglob("*") if p.is_file()) == files
