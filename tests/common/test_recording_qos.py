"""The recorder's QoS request follows rosbag2's adapt_request_to_offers rule."""

from __future__ import annotations

from wifi_nmpc_common.wire import QosSpec, recording_qos

RELIABLE = QosSpec("reliable", 10, "volatile")
BEST_EFFORT = QosSpec("best_effort", 10, "volatile")
LATCHED = QosSpec("reliable", 1, "transient_local")


def test_no_publisher_yet_falls_back_to_reliable_volatile() -> None:
    assert recording_qos([]) == QosSpec("reliable", 100, "volatile")


def test_all_reliable_is_reliable_and_any_best_effort_is_best_effort() -> None:
    assert recording_qos([RELIABLE, RELIABLE]).reliability == "reliable"
    assert recording_qos([BEST_EFFORT]).reliability == "best_effort"
    assert recording_qos([RELIABLE, BEST_EFFORT]).reliability == "best_effort"


def test_transient_local_only_when_every_publisher_offers_it() -> None:
    assert recording_qos([LATCHED]) == QosSpec("reliable", 100, "transient_local")
    assert recording_qos([LATCHED, RELIABLE]).durability == "volatile"
    assert recording_qos([LATCHED], depth=7).depth == 7


def test_request_offer_compatibility() -> None:
    from wifi_nmpc_common.wire import qos_compatible

    assert qos_compatible(RELIABLE, BEST_EFFORT)
    assert not qos_compatible(BEST_EFFORT, RELIABLE)
    assert qos_compatible(LATCHED, RELIABLE)
    assert not qos_compatible(RELIABLE, QosSpec("reliable", 1, "transient_local"))
    # the recorder's request always suits the offers it was made for
    for offers in ([RELIABLE], [BEST_EFFORT], [LATCHED], [LATCHED, BEST_EFFORT]):
        assert all(qos_compatible(o, recording_qos(offers)) for o in offers)
