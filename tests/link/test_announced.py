"""Simulated time: packets stamped at the lockstep's announced send instants (no ROS)."""

from __future__ import annotations

import pytest

from wifi6_link_emulator.announced import AnnouncedArrivals, Stamped
from wifi6_link_emulator.delay_line import LinkNodeConfig
from wifi_nmpc_common import send_instants as sends
from wifi_nmpc_common.errors import ClockJumpError, ConfigError
from wifi_nmpc_common.send_instants import SendInstant


def test_wire_format_round_trips_triples_and_refuses_a_broken_message() -> None:
    instants = [SendInstant(0, 3, 2_000_000), SendInstant(1, 0, 0)]
    assert sends.to_data(instants) == [0, 3, 2_000_000, 1, 0, 0]
    assert sends.from_data(sends.to_data(instants)) == instants
    with pytest.raises(ValueError, match="not triples"):
        sends.from_data([0, 1])
    with pytest.raises(ValueError, match=">= 0"):
        sends.from_data([0, -1, 5])


def test_a_packet_waits_for_its_announcement_and_the_announcement_for_its_packet() -> None:
    line = AnnouncedArrivals([0])
    assert line.on_packet(0, b"a", 7) == []  # no instant yet: held, not stamped at a clock
    assert line.held == 1
    assert line.on_announcement(SendInstant(0, 0, 2_000_000)) == [Stamped(0, b"a", 7, 2_000_000)]
    # the other order: the instant first
    assert line.on_announcement(SendInstant(0, 1, 102_000_000)) == []
    assert line.waiting == 1
    assert line.on_packet(0, b"b", 8) == [Stamped(0, b"b", 8, 102_000_000)]
    assert (line.held, line.waiting) == (0, 0)


def test_packets_are_stamped_in_their_order_whatever_order_the_announcements_come_in() -> None:
    line = AnnouncedArrivals([0, 1])
    line.on_packet(1, b"x", None)
    line.on_packet(1, b"y", None)
    assert line.on_announcement(SendInstant(1, 1, 40)) == []  # packet 0 has no instant yet
    ready = line.on_announcement(SendInstant(1, 0, 20))
    assert [(s.payload, s.time_ns) for s in ready] == [(b"x", 20), (b"y", 40)]
    assert line.on_packet(0, b"c", None) == []  # the links are paired apart
    assert "2 packets stamped" in line.summary() and "1 held" in line.summary()


def test_unannounced_links_and_stale_announcements_are_not_held_or_used() -> None:
    line = AnnouncedArrivals([0])
    assert not line.announced(1) and line.announced(0)
    assert line.on_announcement(SendInstant(1, 0, 5)) == []  # not one of ours
    line.on_packet(0, b"a", None)
    line.on_announcement(SendInstant(0, 0, 5))
    assert line.on_announcement(SendInstant(0, 0, 9)) == []  # packet 0 is stamped already
    assert line.ignored == 2


def test_a_send_instant_before_the_previous_packets_ends_the_run() -> None:
    line = AnnouncedArrivals([0])
    line.on_packet(0, b"a", None)
    line.on_announcement(SendInstant(0, 0, 100))
    line.on_packet(0, b"b", None)
    with pytest.raises(ClockJumpError, match="before the previous packet's"):
        line.on_announcement(SendInstant(0, 1, 99))


def test_announced_links_must_be_among_the_links() -> None:
    with pytest.raises(ConfigError, match=r"link_emulator\.lockstep_links"):
        LinkNodeConfig.from_dict({"links": ["cmd"], "lockstep_links": ["odom"]}, "link_emulator")
    config = LinkNodeConfig.from_dict(
        {"links": ["cmd", "odom"], "lockstep_links": ["odom"]}, "link_emulator"
    )
    assert config.lockstep_links == ("odom",)
