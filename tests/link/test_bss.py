"""The packet-level BSS simulation: EDCA access semantics against hand-computed timelines."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from wifi6_link_emulator.bss import FrameTimes, Traffic, frame_times, robot_access, simulate_bss
from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.contention import ContentionModel, EdcaParameters
from wifi6_link_emulator.model import LatencyModel
from wifi6_link_emulator.phy import airtime

AIFS, SLOT = 43e-6, 9e-6
# robot: PPDU 50 us; the other stations' frames: PPDU 100 us (success = PPDU + 44 us)
TIMES = FrameTimes(
    ppdu=np.array([50e-6, 100e-6]),
    success=np.array([94e-6, 144e-6]),
    failure=np.array([95e-6, 145e-6]),
    mix=np.array([1.0]),
)
CW0 = np.array([1])  # CW 0 at every stage: every backoff draw is 0 (deterministic)
NONE = Traffic("periodic", 0.0)


def window_run(since: float, buffered: float, retry_limit: int = 7) -> object:
    """One other station with ``buffered`` frames at an SP start, no new arrivals."""
    return simulate_bss(
        CW0,
        AIFS,
        SLOT,
        TIMES,
        0.0,
        retry_limit,
        Traffic("periodic", buffered / 0.1),
        1,
        NONE,
        np.random.default_rng(0),
        4,
        doze=0.1,
        wake_duration=1e-9,
        since=since,
    )


def test_immediate_access_on_an_idle_medium_is_the_airtime_without_aifs() -> None:
    config = LinkConfig.from_dict(
        {
            "contention": {"n_stations": 1, "access_category": "BE"},
            "channel": {"per_model": "none", "agc_settling_us": 0.0},
            "twt": {"enabled": False},
        }
    )
    samples = LatencyModel(config, np.random.default_rng(1)).sample(5000)
    ppdu = airtime(config.phy).ppdu
    assert not samples.dropped.any() and np.all(samples.attempts == 1)
    # no AIFS, no backoff: the PPDU, started at the next slot boundary (EDCA acts on them)
    assert np.all(samples.delay >= ppdu - 1e-12) and np.all(samples.delay < ppdu + SLOT)
    assert abs(samples.delay.mean() - (ppdu + SLOT / 2)) < 0.3e-6
    assert np.allclose(samples.ack, airtime(config.phy).exchange - ppdu)
    assert np.allclose(samples.sender_delay, samples.delay + samples.ack)


def test_a_frame_arriving_during_a_transmission_waits_residual_busy_and_aifs() -> None:
    # the other station sends its one frame at AIFS (busy 144 us); the robot arrives
    # 60 us into it, waits for the end, AIFS, its backoff (0) and sends alone
    since = AIFS + 60e-6
    run = window_run(since, buffered=1.0)
    expected = (AIFS + 144e-6 + AIFS + 50e-6) - since
    assert np.allclose(run.delay, expected) and not run.dropped.any()  # type: ignore[attr-defined]
    assert np.all(run.backlog == 1)  # type: ignore[attr-defined]


def test_the_second_stations_queued_frame_contends_with_its_own_single_backoff() -> None:
    # two frames queued at the other station: after the first, its post-backoff (0)
    # sends the second at the next AIFS, exactly when the robot's backoff (0) ends:
    # one collision; with a retry limit of 1 the robot's frame is dropped there
    since = AIFS + 60e-6
    run = window_run(since, buffered=2.0, retry_limit=1)
    assert run.dropped.all() and np.all(run.attempts == 1)  # type: ignore[attr-defined]
    collision_end = AIFS + 144e-6 + AIFS + 95e-6  # the robot's own ACK timeout
    assert np.allclose(run.sender, collision_end - since)  # type: ignore[attr-defined]


def test_an_arrival_in_an_idle_gap_goes_out_at_the_next_slot_boundary() -> None:
    # the other station's exchange ends at AIFS + 144 us; the robot comes 100.5 slots
    # after AIFS more: it sends at the 101st slot boundary, without backoff
    end = AIFS + 144e-6
    since = end + AIFS + 100.5 * SLOT
    run = window_run(since, buffered=1.0)
    start = end + AIFS + 101 * SLOT
    assert np.allclose(run.delay, start + 50e-6 - since)  # type: ignore[attr-defined]


def test_pooled_first_frames_have_the_robots_law() -> None:
    config = LinkConfig.from_dict(
        {"contention": {"n_stations": 16}, "twt": {"wake_interval": 0.19}}
    )
    model = ContentionModel(config, np.random.default_rng(2))
    args = (config, model.edca, model.per[0])
    pooled = robot_access(*args, np.random.default_rng(3), 4096, 0.185, 16, 0.005, 0.0)
    windows = model.edca.contention_windows(7) + 1
    alone = simulate_bss(
        windows,
        model.edca.aifs,
        model.edca.slot,
        frame_times(config),
        model.per[0],
        7,
        Traffic("periodic", 10.0),
        15,
        NONE,
        np.random.default_rng(4),
        3000,
        doze=0.185,
        wake_duration=0.005,
    )
    assert pooled.delay.size >= 4096
    assert stats.ks_2samp(pooled.delay, alone.delay).pvalue > 1e-3


def test_overload_is_the_saturated_state_and_the_tail_is_long() -> None:
    base = {"access_category": "BE", "n_stations": 8, "other_frame_bytes": [1036]}
    edca = EdcaParameters(3, 15, 1023, SLOT, 16e-6)
    over = LinkConfig.from_dict({"contention": base | {"other_load_mbps": 40.0}})
    sat = LinkConfig.from_dict({"contention": base | {"other_traffic": "saturated"}})
    a = robot_access(over, edca, 0.0, np.random.default_rng(5), 3000, None, 8)
    b = robot_access(sat, edca, 0.0, np.random.default_rng(6), 3000, None, 8)
    assert stats.ks_2samp(a.delay, b.delay).pvalue > 1e-3
    # seven saturated BE stations: the robot's P99 is tens of ms, some frames dropped
    assert np.percentile(b.delay, 99) > 5e-3


@pytest.mark.parametrize("load", [0.5, 2.0])
def test_light_background_leaves_the_median_at_the_airtime(load: float) -> None:
    config = LinkConfig.from_dict(
        {
            "contention": {
                "access_category": "BE",
                "other_load_mbps": load,
                "other_frame_bytes": [1036],
            },
            "channel": {"per_model": "none", "agc_settling_us": 0.0},
            "twt": {"enabled": False},
        }
    )
    s = LatencyModel(config, np.random.default_rng(7)).sample(4000)
    ppdu = airtime(config.phy).ppdu
    # most frames find the medium idle (immediate access); a few wait a busy period
    assert np.median(s.delay) < ppdu + SLOT
    assert np.percentile(s.delay, 99) > ppdu + 150e-6
    assert math.isclose(float(s.contenders.min()), 1.0)


def test_a_collider_with_the_shorter_frame_resumes_when_the_longer_one_ends() -> None:
    # the robot (50 us PPDU) and the other station (100 us) collide at AIFS; each
    # waits its ACK timeout (45 us) from the end of its own PPDU: the robot's ends
    # while the other frame is on the air, so it resumes AIFS after that frame's end
    # (100 us), 5 slots before the other station (145 us): its retry goes out alone
    run = window_run(since=0.0, buffered=1.0, retry_limit=3)
    assert np.allclose(run.delay, AIFS + 100e-6 + AIFS + 50e-6)
    assert np.all(run.attempts == 2) and not run.dropped.any()


def test_after_a_collision_the_other_stations_defer_eifs() -> None:
    # two other stations collide at AIFS (busy: longest PPDU + ACK timeout, 145 us);
    # the robot, arriving during it, heard the collision: its grid starts EIFS later,
    # 2 slots after the colliders' AIFS (retry limit 1: the colliders drop and stop)
    since = AIFS + 60e-6
    run = simulate_bss(
        CW0,
        AIFS,
        SLOT,
        TIMES,
        0.0,
        1,
        Traffic("periodic", 10.0),
        2,
        NONE,
        np.random.default_rng(0),
        4,
        doze=0.1,
        wake_duration=1e-9,
        since=since,
        eifs_slots=2,
    )
    start = AIFS + 145e-6 + AIFS + 2 * SLOT
    assert np.allclose(run.delay, start + 50e-6 - since) and not run.dropped.any()
    assert np.all(run.backlog == 2)
    config = LinkConfig.from_dict({})
    # EIFS - (ACK timeout + AIFS) = 16 + 44 - 45 = 15 us: 2 slots
    from wifi6_link_emulator.bss import eifs_slots

    assert eifs_slots(config, SLOT) == 2
