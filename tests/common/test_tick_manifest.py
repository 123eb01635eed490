"""The lockstep's tick manifest on the wire (std_msgs/Int64MultiArray data)."""

from __future__ import annotations

import pytest

from wifi_nmpc_common import tick_manifest as manifests
from wifi_nmpc_common.tick_manifest import TickManifest


@pytest.mark.parametrize(
    "manifest",
    [
        TickManifest(100_000_000, 80_000_000, 0, 3),
        TickManifest(0, None, None, 0),  # nothing delivered yet, no discs
        TickManifest(200_000_000, 200_000_000, None, 1),  # delivered at the tick itself
    ],
)
def test_manifest_round_trips(manifest: TickManifest) -> None:
    data = manifests.to_data(manifest)
    assert len(data) == 4 and all(isinstance(v, int) for v in data)
    assert manifests.from_data(data) == manifest


def test_nothing_to_hold_is_minus_one_on_the_wire() -> None:
    assert manifests.to_data(TickManifest(0, None, None, 0)) == [0, -1, -1, 0]


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ([0, 1, 2], "3 values, expected 4"),
        ([0, 1, 2, 3, 4], "5 values, expected 4"),
        ([0, -2, -1, 0], "stamps must be >= 0 or -1"),
        ([-1, 0, 0, 0], "must be >= 0"),
        ([0, 0, 0, -1], "must be >= 0"),
    ],
)
def test_bad_data_is_refused_with_the_reason(data: list[int], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        manifests.from_data(data)
