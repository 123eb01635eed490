"""The BSS access tables of a sweep's cells, built up front in every worker into the store.

Without this, the first cell of each link configuration builds its tables in
its rollouts, one after the other in one worker. Here the tables the cells'
links will look up at their nominal send instants (every rollout's TWT phase:
commands, odometry, perception; the calibration's packets and rollouts; the
bad channel state too under the Gilbert-Elliott model) are listed first
(:func:`cell_requests`) and built by ``workers`` processes into the table store
(:func:`~wifi6_link_emulator.prebuild.prebuild_into_store`); the cells then
load them. A table is a function of its key and its own stream, so this changes
when tables are built, never what they hold: the cells' records are the same
bit for bit. What cannot be foreseen (frames queued behind another, released
at a later instant) is built on first use.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from wifi6_link_emulator.contention import ContentionModel
from wifi6_link_emulator.prebuild import Request, prebuild_into_store, release_requests
from wifi6_link_emulator.streams import contention_tables
from wifi6_link_emulator.table_store import TableStore
from wifi_nmpc_bringup.batch.feedback import odometry_instants, odometry_settings
from wifi_nmpc_bringup.batch.link_outcomes import nominal_command_sends
from wifi_nmpc_bringup.batch.residuals import CALIBRATION_ROLLOUT_BASE, needs_residuals
from wifi_nmpc_bringup.config.calibration import nominal_compute_time
from wifi_nmpc_bringup.config.scenario import Scenario, scenario_from_dict
from wifi_nmpc_bringup.experiments.calibrations import CalibrationStore


def cell_requests(scenario: Scenario, calibration_stored: bool = False) -> list[Request]:
    """The (twt, since, state) tables a cell's links look up at their nominal send instants.

    ``calibration_stored``: the calibration comes from the store (no calibration
    packets or rollouts are run).
    """
    if not scenario.link.enabled:
        return []
    compute = nominal_compute_time(scenario)
    sends = [nominal_command_sends(scenario)]  # the commands (batch/link_outcomes.py)
    link_odom, rate = odometry_settings(scenario.graph)
    if link_odom:  # the odometry flow's instants (batch/feedback.py)
        stamps, _ticks = odometry_instants(rate, scenario.dt, scenario.steps)
        sends.append(np.asarray(stamps, dtype=np.float64))
    if scenario.world.moving_obstacles and scenario.world.perception_link:
        sends.append(np.arange(scenario.steps + 1, dtype=np.float64) * scenario.dt)
    instants = np.concatenate(sends)
    rollouts: list[int | str] = list(range(scenario.rollouts))
    requests: list[Request] = []
    if scenario.calibrate and not calibration_stored:
        packets = np.arange(scenario.batch.calibration_packets, dtype=np.float64)
        requests += release_requests(
            scenario.rollout_link("calibration"), packets * scenario.dt + compute
        )
        if needs_residuals(scenario):
            rollouts += [
                CALIBRATION_ROLLOUT_BASE + i for i in range(scenario.batch.residual_rollouts)
            ]
    for rollout in rollouts:
        requests += release_requests(scenario.rollout_link(rollout), instants)
    if scenario.link.burst.model == "gilbert_elliott":  # the bad state's tables too
        requests += [(twt, since, 1) for twt, since, _state in requests]
    return requests


def prebuild_cell_tables(
    groups: Sequence[Sequence[Mapping[str, Any]]],
    workers: int,
    store: TableStore | None,
    calibrations: CalibrationStore | None = None,
) -> dict[str, float]:
    """Build the tables of every group of cells (one link configuration each) into ``store``.

    Returns ``{"tables_prebuilt", "prebuild_time" (wall [s]), "prebuild_build_time"
    (summed over the processes [s])}``; nothing is built without a store or with
    one worker (the cells then build on first use).
    """
    figures = {"tables_prebuilt": 0.0, "prebuild_time": 0.0, "prebuild_build_time": 0.0}
    if store is None or workers < 2:
        return figures
    start = time.perf_counter()
    work: list[tuple[ContentionModel, list[Request]]] = []
    for group in groups:
        scenarios = [(raw, scenario_from_dict(raw)) for raw in group]
        linked = [(raw, s) for raw, s in scenarios if s.link.enabled]
        if not linked:
            continue
        first = linked[0][1]
        model = contention_tables(first.link, first.seed, store)
        requests: list[Request] = []
        for raw, scenario in linked:
            stored = calibrations is not None and calibrations.load(raw) is not None
            requests += cell_requests(scenario, stored)
        work.append((model, requests))
    built, seconds = prebuild_into_store(work, workers, store)
    figures["tables_prebuilt"] = float(built)
    figures["prebuild_build_time"] = seconds
    figures["prebuild_time"] = time.perf_counter() - start
    return figures


__all__ = ["cell_requests", "prebuild_cell_tables"]
