"""What the batch loop, the link emulator node and the bag analysis must agree on.

A graph run of a scenario reproduces the batch rollout packet by packet only
when both draw from the same streams and build the same contention tables; the
analysis re-runs the model on a bag's arrival times with the same streams. The
names live here, once. (The layout of the per-packet record on ``/wifi/latency``
is part of the wire contract: :class:`wifi_nmpc_common.wire.PacketRecord`.)
"""

from __future__ import annotations

import numpy as np

from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.contention import ContentionModel
from wifi_nmpc_common.rng import child_rng


def contention_tables(config: LinkConfig, seed: int) -> ContentionModel:
    """The scenario's contention delay tables, from ``child_rng(seed, "link", "tables")``.

    Each table comes from its own stream, so one model serves every rollout and
    a rollout's result does not depend on which tables were built before.
    """
    return ContentionModel(config, child_rng(seed, "link", "tables"))


def rollout_link_rng(seed: int, rollout: int, link_name: str = "link") -> np.random.Generator:
    """The per-packet stream of rollout ``rollout``: ``child_rng(seed, "rollout", r, link_name)``.

    ``link_name`` is ``"link"`` for the command link; further links of the
    emulator (e.g. odometry) use their own name.
    """
    return child_rng(seed, "rollout", rollout, link_name)
