"""Channel times of the BSS simulation's frames (:mod:`.bss`): exchanges and EIFS [s]."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.phy import ACK_BYTES, airtime, non_ht_duration


@dataclass(frozen=True)
class FrameTimes:
    """Channel times of frame sizes (index 0: the robot's frame) [s]."""

    ppdu: NDArray[np.float64]
    success: NDArray[np.float64]
    """PPDU + SIFS + ACK."""
    failure: NDArray[np.float64]
    """PPDU + ACK timeout."""
    mix: NDArray[np.float64]
    """Probabilities of the other stations' sizes (indices 1..)."""


def eifs_slots(config: LinkConfig, slot: float) -> int:
    """EIFS beyond the transmitters' deferral after a collision, in whole slots.

    EIFS = SIFS + ACK at the lowest rate (6 Mb/s) + AIFS from the end of the
    frame heard in error (IEEE 802.11-2020 10.3.2.3.7); the colliding
    stations defer AIFS after their ACK timeout (SIFS + slot + 20 us) instead.
    The difference (15 us at 5 GHz) is rounded up to slots.
    """
    robot = airtime(config.phy)
    ack_low = non_ht_duration(ACK_BYTES, 6.0)
    extra = robot.sifs + ack_low - (robot.failed_exchange - robot.ppdu)
    return max(0, math.ceil(extra / slot - 1e-9))


def frame_times(config: LinkConfig) -> FrameTimes:
    """Channel times of the robot's frame and of the other stations' frame mix."""
    robot = airtime(config.phy)
    sizes, weights = config.contention.other_frame_mix(config.phy.payload_bytes)
    others = [airtime(dataclasses.replace(config.phy, payload_bytes=b)) for b in sizes]
    every = [robot, *others]
    return FrameTimes(
        ppdu=np.array([a.ppdu for a in every]),
        success=np.array([a.exchange for a in every]),
        failure=np.array([a.failed_exchange for a in every]),
        mix=np.array(weights),
    )


__all__ = ["FrameTimes", "eifs_slots", "frame_times"]
