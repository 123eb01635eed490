"""The access-table store: content-addressed, atomic, corrupt entries rebuilt, bit-identical."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.contention import ContentionModel
from wifi6_link_emulator.table_store import TableStore
from wifi6_link_emulator.tables import DelayTable
from wifi_nmpc_common import cache

CONFIG = LinkConfig.from_dict({"contention": {"n_stations": 4}})
RELEASES = (0.0, 0.002, float("inf"))  # buffered, released inside the SP, no TWT


def _model(seed: int, store: TableStore | None) -> ContentionModel:
    return ContentionModel(CONFIG, np.random.default_rng(seed), samples_per_table=256, store=store)


def _tables(model: ContentionModel) -> list[DelayTable]:
    return [model.access_table(CONFIG.twt, since) for since in RELEASES]


def _assert_identical(a: DelayTable, b: DelayTable) -> None:
    for name in ("service", "dropped", "attempts", "sender", "contenders"):
        left, right = getattr(a, name), getattr(b, name)
        assert left.dtype == right.dtype and left.shape == right.shape, name
        assert left.tobytes() == right.tobytes(), name


def _entries(root: Path) -> list[Path]:
    return sorted(root.rglob("*.npz"))


def test_a_stored_table_is_the_built_one_bit_for_bit(tmp_path: Path) -> None:
    store = TableStore(tmp_path)
    fresh = _tables(_model(3, None))
    first = _model(3, store)
    built = _tables(first)
    assert (first.stats.built, first.stats.loaded) == (3, 0)
    assert len(_entries(tmp_path)) == 3
    second = _model(3, TableStore(tmp_path))
    loaded = _tables(second)
    assert (second.stats.built, second.stats.loaded) == (0, 3)
    for a, b, c in zip(fresh, built, loaded, strict=True):
        _assert_identical(a, b)
        _assert_identical(a, c)


def test_another_seed_or_configuration_is_another_entry(tmp_path: Path) -> None:
    store = TableStore(tmp_path)
    _tables(_model(3, store))
    other_seed = _model(4, store)
    _tables(other_seed)
    assert other_seed.stats.built == 3
    other_config = ContentionModel(
        LinkConfig.from_dict({"contention": {"n_stations": 5}}),
        np.random.default_rng(3),
        samples_per_table=256,
        store=store,
    )
    other_config.access_table(CONFIG.twt, 0.0)
    assert other_config.stats.built == 1
    assert len(_entries(tmp_path)) == 7


@pytest.mark.parametrize("damage", ["truncate", "flip", "garbage", "empty"])
def test_a_corrupt_entry_is_detected_and_rebuilt(tmp_path: Path, damage: str) -> None:
    store = TableStore(tmp_path)
    reference = _model(3, store).access_table(CONFIG.twt, 0.002)
    (entry,) = _entries(tmp_path)
    data = entry.read_bytes()
    if damage == "truncate":
        entry.write_bytes(data[: len(data) // 2])
    elif damage == "flip":  # one byte of the service array's data, far from the headers
        index = data.index(reference.service.tobytes()[:16]) + 8
        entry.write_bytes(data[:index] + bytes([data[index] ^ 0xFF]) + data[index + 1 :])
    elif damage == "garbage":
        entry.write_bytes(b"not an npz at all")
    else:
        entry.write_bytes(b"")
    again = _model(3, TableStore(tmp_path))
    table = again.access_table(CONFIG.twt, 0.002)
    assert (again.stats.built, again.stats.loaded, again.stats.missed) == (1, 0, 1)
    _assert_identical(reference, table)
    third = _model(3, TableStore(tmp_path))  # the rebuild replaced the damaged entry
    _assert_identical(reference, third.access_table(CONFIG.twt, 0.002))
    assert third.stats.loaded == 1


def test_an_unwritable_store_builds_and_still_answers(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    model = _model(3, TableStore(blocker / "store"))
    _assert_identical(_tables(_model(3, None))[0], _tables(model)[0])
    assert model.stats.built == 3


def test_the_store_lives_in_the_cache_root_and_can_be_switched_off(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv(cache.ROOT_ENV, str(tmp_path / "root"))
    monkeypatch.delenv(cache.ENABLED_ENV, raising=False)
    store = TableStore.from_environment()
    assert store is not None and store.directory == tmp_path / "root" / "access_tables"
    monkeypatch.delenv(cache.ROOT_ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.cache_root() == tmp_path / "xdg" / "wifi-nmpc"
    monkeypatch.setenv(cache.ENABLED_ENV, "0")
    assert TableStore.from_environment() is None
