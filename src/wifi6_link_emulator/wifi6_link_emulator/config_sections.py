"""The link config sections ``traffic`` and ``burst`` (:mod:`wifi_nmpc_common.schema` sections).

Re-exported by :mod:`wifi6_link_emulator.config` (import them from there).
"""

from __future__ import annotations

from dataclasses import dataclass

from wifi_nmpc_common.schema import Section, setting


@dataclass(frozen=True)
class TrafficConfig(Section):
    """The robot's own control traffic as the vectorised sampler generates it.

    Packet k arrives at ``k * control_period + compute_time`` (+ Gaussian jitter).
    The event-driven scheduler takes real arrival times instead.
    """

    FIELD = "link.traffic"

    control_period: float = setting(
        0.1, "control period h", "s", low=0.0, high=3600.0, low_open=True
    )
    compute_time: float = setting(
        0.0,
        "offset of the send instant after the control tick (solve time)",
        "s",
        low=0.0,
        high=3600.0,
    )
    compute_jitter: float = setting(
        0.0, "standard deviation of the send instant", "s", low=0.0, high=3600.0
    )


@dataclass(frozen=True)
class BurstConfig(Section):
    """Temporal correlation of the per-packet channel/contention outcome."""

    FIELD = "link.burst"

    model: str = setting(
        "none",
        "none, geometric (the paper's Geometric(p)) or gilbert_elliott",
        choices=("none", "geometric", "gilbert_elliott"),
    )
    p: float = setting(
        0.128,
        "Geometric(p): probability that a burst ends after each packet",
        low=0.0,
        high=1.0,
        low_open=True,
    )
    p_good_to_bad: float = setting(
        0.02,
        "Gilbert-Elliott: per-packet probability good -> bad",
        low=0.0,
        high=1.0,
        low_open=True,
    )
    p_bad_to_good: float = setting(
        0.128,
        "Gilbert-Elliott: per-packet probability bad -> good",
        low=0.0,
        high=1.0,
        low_open=True,
    )
    bad_snr_drop_db: float = setting(
        10.0, "Gilbert-Elliott: SNR loss in the bad state", "dB", low=0.0, high=60.0
    )
