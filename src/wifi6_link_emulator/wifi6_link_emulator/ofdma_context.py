"""Who takes part in an OFDMA episode, and when its rounds start (:mod:`.ofdma`'s context).

The stations with data at the robot's release come from the packet-level BSS
simulation (:mod:`.bss`) through the SU access tables of the same context; UORA
rounds follow the TWT wake windows (or ``link.access.trigger_interval``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.contention import ContentionModel
from wifi6_link_emulator.twt import WINDOW_EDGE_TOLERANCE


def round_period(config: LinkConfig) -> float:
    """Period of the AP's UORA rounds [s]: the TWT wake interval, else ``trigger_interval``."""
    twt = config.twt
    if twt.enabled and twt.wake_duration < twt.wake_interval:
        return twt.wake_interval
    return config.access.trigger_interval


def round_phase(config: LinkConfig) -> float:
    """Start of the first UORA round on the link's clock [s]."""
    twt = config.twt
    return twt.phase if twt.enabled and twt.wake_duration < twt.wake_interval else 0.0


def round_wait(release: NDArray[np.float64], period: float, phase: float) -> NDArray[np.float64]:
    """Wait from ``release`` [s] to the next round start (0 at a start) [s]."""
    offset = np.mod(release - phase, period)
    wait = np.where(offset > WINDOW_EDGE_TOLERANCE, period - offset, 0.0)
    result: NDArray[np.float64] = np.where(wait < WINDOW_EDGE_TOLERANCE, 0.0, wait)
    return result


def stations_with_data(
    contention: ContentionModel,
    law: LinkConfig,
    since: NDArray[np.float64],
    u: NDArray[np.float64],
) -> NDArray[np.int64]:
    """Stations with data when each frame is released, itself included (the ``k`` of an episode).

    Drawn at quantiles ``u`` (independent of the delay draw) from the BSS
    simulation's access table of the packet's context (``law``'s TWT, ``since``
    [s] after an SP start, inf: no TWT): the other stations with a frame queued
    or on the air when the robot's frame arrived (:mod:`.bss`). The BSS runs
    EDCA for everyone, so under OFDMA the others' queues are those of an SU BSS
    with the same load (a simplification: the Triggers drain them faster).
    """
    if since.size and bool((since == since[0]).all()):
        # one context (the control timeline): index the one table's contenders only
        table = contention.access_table(law.twt, float(since[0]))
        contenders = table.contenders
        if contenders is not None:
            idx = (u * contenders.size).astype(np.int64)
            np.minimum(idx, contenders.size - 1, out=idx)
            result: NDArray[np.int64] = contenders[idx]
            return result
    state = np.zeros(since.shape, dtype=np.int64)
    return contention.draw_access(law.twt, since, u, state)[4]


def law_config(config: LinkConfig) -> LinkConfig:
    """The configuration whose BSS access tables give the stations of an episode.

    UORA without TWT: the frames buffered during one ``trigger_interval`` (the
    rounds act as a wake schedule with an instant window).
    """
    access = config.access
    if access.uplink_access != "uora" or round_period(config) != access.trigger_interval:
        return config
    period = access.trigger_interval
    twt = {"enabled": True, "wake_interval": period, "wake_duration": period * 1e-6, "phase": 0.0}
    return config.updated({"twt": twt})
