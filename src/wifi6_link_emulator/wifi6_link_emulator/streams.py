"""What the batch loop, the link emulator node and the bag analysis must agree on.

A graph run of a scenario reproduces the batch rollout packet by packet only
when both draw from the same streams and build the same contention tables; the
analysis re-runs the model on a bag's arrival times with the same streams. The
names live here, once. (The layout of the per-packet record on ``/wifi/latency``
is part of the wire contract: :class:`wifi_nmpc_common.wire.PacketRecord`.)
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np

from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.contention import ContentionModel
from wifi6_link_emulator.table_store import TableStore
from wifi_nmpc_common.rng import child_rng


def contention_tables(
    config: LinkConfig, seed: int, store: TableStore | None = None
) -> ContentionModel:
    """The scenario's contention delay tables, from ``child_rng(seed, "link", "tables")``.

    Each table comes from its own stream, so one model serves every rollout and
    a rollout's result does not depend on which tables were built before.
    ``store``: access tables are loaded from it and kept in it
    (:mod:`.table_store`; the same tables bit for bit).
    """
    return ContentionModel(config, child_rng(seed, "link", "tables"), store=store)


def rollout_link_rng(seed: int, rollout: int, link_name: str = "link") -> np.random.Generator:
    """The per-packet stream of rollout ``rollout``: ``child_rng(seed, "rollout", r, link_name)``.

    ``link_name`` is ``"link"`` for the command link; further links of the
    emulator (e.g. odometry) use their own name.
    """
    return child_rng(seed, "rollout", rollout, link_name)


TWT_PHASE_RANDOM = "random"
"""``link.twt.phase: random`` (or no ``phase``): the phase is drawn per rollout."""


def split_twt_phase(link_data: Mapping[str, Any]) -> tuple[dict[str, Any], bool]:
    """``(link section for LinkConfig.from_dict, pinned)`` of a scenario's raw ``link``.

    The TWT phase (offset of the wake schedule to the control timeline) is
    pinned when ``link.twt.phase`` is a number; when it is ``random`` or
    missing it is drawn per rollout (:func:`rollout_twt_phase`), and the
    section returned holds phase 0 in its place.
    """
    data = dict(link_data)
    twt = data.get("twt")
    if not isinstance(twt, Mapping):
        return data, False
    twt = dict(twt)
    phase = twt.get("phase", TWT_PHASE_RANDOM)
    if isinstance(phase, str) and phase == TWT_PHASE_RANDOM:
        twt.pop("phase", None)
        data["twt"] = twt
        return data, False
    return data, True


def rollout_twt_phase(config: LinkConfig, seed: int, rollout: int | str) -> float:
    """Rollout ``rollout``'s TWT phase [s]: uniform on ``[0, wake_interval)``.

    From ``child_rng(seed, "rollout", rollout, "twt_phase")`` (the calibration
    uses ``rollout = "calibration"``), independent of every other stream.
    """
    interval = config.twt.wake_interval
    phase = float(child_rng(seed, "rollout", rollout, "twt_phase").uniform(0.0, interval))
    return phase if phase < interval else 0.0


def rollout_link_config(
    config: LinkConfig, pinned: bool, seed: int, rollout: int | str
) -> LinkConfig:
    """``config`` with rollout ``rollout``'s TWT phase (unchanged when pinned)."""
    if pinned or not config.twt.enabled:
        return config
    twt = dataclasses.replace(config.twt, phase=rollout_twt_phase(config, seed, rollout))
    return dataclasses.replace(config, twt=twt)
