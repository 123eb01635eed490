"""Cells of the stress suite and the sweep: a scenario with dotted overrides, run whole.

A *cell* is one condition: a scenario file's mapping with overrides applied
by dotted path (``link.twt.wake_interval: 0.1``), validated, and run for all
its rollouts in one task (:func:`run_cell`): calibrate, build the controller
once, run the rollouts, and reduce each to a flat record of metrics. A cell
depends only on its mapping, so it gives the same records bit for bit on any
worker, in any process, under any executor (timing fields aside:
:data:`TIMING_FIELDS`). Its identity is a hash of the mapping
(:func:`cell_id`), under which a finished cell is stored and skipped on resume.

Override keys are the scenario's own dotted paths, which must exist in the
file (the shipped files are fully explicit), plus two derived keys:
``world.reference.peak_speed`` [m/s] (sets ``world.reference.period`` so that
the reference peaks at that speed) and ``rollouts``/``steps``/``seed`` (top
level). A bad key or value raises :class:`~wifi_nmpc_common.errors.ConfigError`
naming it.
"""

from __future__ import annotations

import copy
import csv
import hashlib
import importlib.util
import json
import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from wifi6_link_emulator.contention import ContentionModel
from wifi6_link_emulator.streams import contention_tables
from wifi6_link_emulator.table_store import TableStore
from wifi_mpc_controller.control_loop import NO_ODOMETRY
from wifi_nmpc_bringup.batch.loop import build_controller, run_rollout
from wifi_nmpc_bringup.batch.workers import single_threaded_blas
from wifi_nmpc_bringup.config.scenario import scenario_from_dict, scenario_path
from wifi_nmpc_bringup.experiments.calibrations import CalibrationStore, stored_calibrated
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.world.reference import Lemniscate, ReferenceConfig

PEAK_SPEED_KEY = "world.reference.peak_speed"
TIMING_FIELDS = ("solve_time_total", "loop_wall_time", "solver_p99", "wall_time")
"""Record fields measured on the wall clock (not reproducible; excluded from comparisons)."""


def load_raw(name_or_path: str) -> dict[str, Any]:
    """The mapping of a scenario file (a path or a shipped name like ``stress/nmpc``)."""
    path = scenario_path(name_or_path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as error:
        raise ConfigError(str(path), f"is not valid YAML: {error}") from error
    if not isinstance(data, dict):
        raise ConfigError(str(path), "must hold a mapping of scenario keys at top level")
    return data


def apply_overrides(raw: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """A copy of ``raw`` with each dotted ``key: value`` of ``overrides`` set.

    Raises:
        ConfigError: a key is not in the scenario (the message lists the keys
            that are at that level).
    """
    data = copy.deepcopy(dict(raw))
    for key, value in overrides.items():
        if key == PEAK_SPEED_KEY:
            _set_peak_speed(data, value)
            continue
        parts = key.split(".")
        node: Any = data
        for depth, part in enumerate(parts):
            if not isinstance(node, dict) or part not in node:
                where = ".".join(parts[:depth]) or "top level"
                known = ", ".join(sorted(node)) if isinstance(node, dict) else "none"
                raise ConfigError(key, f"is not a key of the scenario ({where} has: {known})")
            if depth == len(parts) - 1:
                node[part] = value
            else:
                node = node[part]
    return data


def _set_peak_speed(data: dict[str, Any], value: object) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
        raise ConfigError(PEAK_SPEED_KEY, f"must be a speed in (0, inf) [m/s], got {value!r}")
    reference = data.get("world", {}).get("reference")
    if not isinstance(reference, dict) or "period" not in reference:
        raise ConfigError(PEAK_SPEED_KEY, "needs world.reference.period in the scenario")
    peak = Lemniscate(ReferenceConfig.from_dict(reference, "world.reference")).peak_speed()
    # the lemniscate's speed scales with 1 / period
    reference["period"] = float(reference["period"]) * peak / float(value)


def validate_cell(raw: Mapping[str, Any]) -> None:
    """Raise :class:`ConfigError` if ``raw`` is not a valid scenario."""
    scenario_from_dict(raw)


def cell_id(raw: Mapping[str, Any]) -> str:
    """Stable identity of a cell: SHA-256 of its canonical JSON, 16 hex digits."""
    text = json.dumps(raw, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def _mean(values: list[float]) -> float:
    finite = [value for value in values if math.isfinite(value)]
    return float(np.mean(finite)) if finite else math.nan


def tables_key(raw: Mapping[str, Any]) -> str:
    """Cells with equal keys use the same link delay tables (one build serves them all)."""
    scenario = scenario_from_dict(raw)
    if not scenario.link.enabled:
        return f"ideal:{cell_id(raw)}"
    key = (ContentionModel.key_of(scenario.link), scenario.seed)
    return hashlib.sha256(repr(key).encode("utf-8")).hexdigest()[:16]


def run_cell_group(cells: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Run cells of one :func:`tables_key` in turn, sharing the link's delay tables.

    The tables' content does not depend on which cell built them first, so each
    cell's result is the one :func:`run_cell` gives it alone. The stores of
    access tables and calibrations are the cache root's
    (:mod:`wifi_nmpc_common.cache`; none with ``WIFI_NMPC_CACHE=0``).
    """
    shared: ContentionModel | None = None
    tables = TableStore.from_environment()
    calibrations = CalibrationStore.from_environment(code_version())
    results = []
    for raw in cells:
        scenario = scenario_from_dict(raw)
        if scenario.link.enabled and shared is None:
            shared = contention_tables(scenario.link, scenario.seed, tables)
        results.append(run_cell(raw, shared if scenario.link.enabled else None, calibrations))
    return results


def run_cell(
    raw: Mapping[str, Any],
    contention: ContentionModel | None = None,
    calibrations: CalibrationStore | None = None,
) -> dict[str, Any]:
    """Run every rollout of the cell ``raw`` (a scenario mapping) and reduce them to records.

    ``contention``: the link's delay tables, shared with other cells of the same
    :func:`tables_key` (built here if None, without a store). ``calibrations``:
    the calibration is taken from there when it holds this cell's (and kept there).

    Returns:
        ``{"id", "name", "records": [per-rollout dict], "calibration", "error",
        "build_time", "wall_time", "cpu_time" (the worker's CPU time [s]; on a
        shared machine the wall time includes waiting for a core), "steps",
        "solve_time", "calibration_time", "calibration_stored", "tables_built",
        "table_build_time", "tables_loaded", "table_load_time"}`` (the tables the
        cell's rollouts and calibration built or loaded, and the wall time it
        took: part of ``wall_time``); ``error`` is the
        calibration's message when the controller cannot be calibrated on this
        link (then there are no records).
    """
    start = time.perf_counter()
    cpu_start = time.process_time()
    scenario = scenario_from_dict(raw)
    before = contention.stats.as_dict() if contention is not None else None
    result: dict[str, Any] = {
        "id": cell_id(raw),
        "name": scenario.name,
        "records": [],
        "calibration": None,
        "error": None,
        "build_time": 0.0,
        "steps": 0,
        "solve_time": 0.0,
    }
    with single_threaded_blas():
        if scenario.link.enabled and contention is None:
            contention = contention_tables(scenario.link, scenario.seed)
            before = contention.stats.as_dict()
        try:
            scenario, calibration, stored = stored_calibrated(
                raw, scenario, contention, calibrations
            )
        except ConfigError as error:
            result["error"] = str(error)
            _finish(result, start, cpu_start, contention, before)
            return result
        result["calibration"] = calibration
        result["calibration_stored"] = stored
        built = time.perf_counter()
        result["calibration_time"] = built - start
        controller = build_controller(scenario)
        # one set of delay tables for every rollout and flow (their content does not
        # depend on the order they are built in: the same results as fresh ones)
        result["build_time"] = time.perf_counter() - built
        for rollout in range(scenario.rollouts):
            outcome = run_rollout(scenario, rollout, controller, contention)
            result["records"].append(rollout_record(outcome))
            result["steps"] += scenario.steps
            result["solve_time"] += outcome.solver_time_total
    _finish(result, start, cpu_start, contention, before)
    return result


def _finish(
    result: dict[str, Any],
    start: float,
    cpu_start: float,
    contention: ContentionModel | None,
    before: Mapping[str, float] | None,
) -> None:
    """The cell's wall and CPU time, and what its tables cost (``before``: the stats then)."""
    if contention is not None and before is not None:
        now = contention.stats.as_dict()
        result.update({key: now[key] - before[key] for key in now})
    result["wall_time"] = time.perf_counter() - start
    result["cpu_time"] = time.process_time() - cpu_start


def rollout_record(outcome: Any) -> dict[str, Any]:
    """One rollout as a flat record (see docs/experiments.md#stress-suite for the fields)."""
    metrics = outcome.metrics
    safety = outcome.extra["safety"]
    delivered = np.asarray(outcome.delivered, dtype=bool)
    delays = np.asarray(outcome.delays, dtype=float)[delivered]
    duration = float(safety["duration"])
    return {
        "rollout": int(outcome.rollout),
        "seed": int(outcome.seed),
        "twt_phase": float(outcome.extra["twt_phase"]),
        "rmse": float(metrics.rmse),
        "violation_rate": float(metrics.violation_rate),
        "collision_rate": float(metrics.collision_rate),
        "min_clearance": float(safety["min_clearance"]),
        "max_penetration": float(safety["max_penetration"]),
        "penetration_integral": float(safety["penetration_integral"]),
        "time_in_violation": float(safety["time_in_violation"]),
        "violation_time_share": float(safety["time_in_violation"]) / duration
        if duration > 0
        else math.nan,
        "violation_episodes": int(safety["violation_episodes"]),
        "collisions": int(safety["collisions"]),
        "collision_time": float(safety["collision_time"]),
        "timeouts": int(outcome.timeouts),
        "discarded": int(outcome.discarded),
        "lap_completed": bool(metrics.lap_completed),
        "command_loss": float(1.0 - delivered.mean()) if delivered.size else math.nan,
        "command_delay_mean": _mean(delays.tolist()),
        "odometry_age_mean": _mean(outcome.extra["odometry_age"]),
        "perception_age_mean": _mean(outcome.extra["perception_age"]),
        "odometry_lost": int(outcome.extra["odometry_lost"]),
        "ticks_without_odometry": sum(1 for name in outcome.fallback if name == NO_ODOMETRY),
        "ticks_in_obstacle": int(outcome.extra.get("in_obstacle_ticks", 0)),
        "steps": int(outcome.commands.shape[0]),
        "solve_time_total": float(outcome.solver_time_total),
        "solver_p99": float(metrics.solver_p99),
        "loop_wall_time": float(outcome.loop_wall_time),
    }


def reproducible(record: Mapping[str, Any]) -> dict[str, Any]:
    """``record`` without its wall-clock fields (:data:`TIMING_FIELDS`)."""
    return {key: value for key, value in record.items() if key not in TIMING_FIELDS}


CODE_PACKAGES = (
    "wifi_nmpc_common",
    "wifi6_link_emulator",
    "unicycle_sim",
    "wifi_mpc_controller",
    "wifi_nmpc_bringup",
)


def code_version() -> str:
    """SHA-256 (16 hex digits) of the packages' Python sources.

    A stored cell is reused only when the code that ran it is the code that
    would run it now.
    """
    digest = hashlib.sha256()
    for package in CODE_PACKAGES:
        spec = importlib.util.find_spec(package)
        roots = list(spec.submodule_search_locations or []) if spec is not None else []
        for root in roots:
            for path in sorted(Path(root).rglob("*.py")):
                digest.update(str(path.relative_to(root)).encode("utf-8"))
                digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def store_cell(
    directory: Path, raw: Mapping[str, Any], result: Mapping[str, Any], code: str = ""
) -> Path:
    """Write a finished cell as ``<directory>/<id>.json`` (atomically: temp file, rename)."""
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"{cell_id(raw)}.json"
    temporary = path.with_suffix(".json.tmp")
    record = {"raw": raw, "code": code, "result": result}
    temporary.write_text(json.dumps(record, default=str), encoding="utf-8")
    temporary.replace(path)
    return path


def stored_cell(directory: Path, raw: Mapping[str, Any], code: str = "") -> dict[str, Any] | None:
    """The stored result of cell ``raw`` (None if absent, for another mapping or other code)."""
    path = directory / f"{cell_id(raw)}.json"
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None
    if cell_id(data.get("raw", {})) != cell_id(raw) or data.get("code", "") != code:
        return None
    result: dict[str, Any] = data["result"]
    return result


def write_rows_csv(
    path: Path, rows: Sequence[Mapping[str, Any]], float_format: str | None = None
) -> None:
    """Tidy rows as CSV: the columns are every key in order of first appearance.

    ``float_format`` (e.g. ``.6g``) formats the float values; None writes them as they are.
    """
    fields: list[str] = []
    for row in rows:
        fields += [key for key in row if key not in fields]
    if float_format is not None:
        rows = [{k: _formatted(v, float_format) for k, v in row.items()} for row in rows]
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)


def _formatted(value: Any, float_format: str) -> Any:
    return format(value, float_format) if isinstance(value, float) else value
