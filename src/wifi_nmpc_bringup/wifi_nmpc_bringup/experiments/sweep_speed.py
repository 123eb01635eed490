"""The throughput of a sweep against issue 10's targets, and what its cells spent on tables.

``sweep`` prints and stores these (:mod:`.sweep`): rollout-steps per second per
worker against the solve-bound throughput, the solve share per scenario, and
the access tables and calibrations built or loaded from the stores
(:mod:`wifi_nmpc_common.cache`), whose directory :func:`cache_settings` hands
to the workers it starts.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from wifi_nmpc_common.cache import ENABLED_ENV, ROOT_ENV, cache_root, caching_enabled


def throughput(
    results: Sequence[Mapping[str, Any]], workers: int, wall: float, prebuild: float = 0.0
) -> dict[str, float]:
    """Rollout-steps per second per worker, solve-bound, their ratio, and wall figures.

    ``prebuild``: wall time [s] of the tables built up front, while every worker
    was building (counted as ``workers`` times that in the workers' busy time).
    """
    ran = [r for r in results if r.get("ran")]
    steps = float(sum(r["steps"] for r in ran))
    busy = float(sum(r["wall_time"] for r in ran)) + workers * prebuild
    solve = float(sum(r["solve_time"] for r in ran))
    cpu = float(sum(r.get("cpu_time", math.nan) for r in ran))
    per_worker = steps / busy if busy > 0 else math.nan
    bound = steps / solve if solve > 0 else math.nan
    rollouts = float(sum(len(r["records"]) for r in ran))
    return {
        "rollouts_run": rollouts,
        "rollout_steps": steps,
        "wall_time": wall,
        "workers": float(workers),
        "steps_per_second_per_worker": per_worker,
        "steps_per_cpu_second": steps / cpu if cpu > 0 else math.nan,
        "cpu_share_of_wall": cpu / busy if busy > 0 else math.nan,
        "solve_bound_steps_per_second": bound,
        "ratio_to_solve_bound": per_worker / bound if bound > 0 else math.nan,
        "rollouts_per_minute": 60.0 * rollouts / wall if wall > 0 else math.nan,
    }


CODEGEN_DIR_ENV = "WIFI_NMPC_CACHE_DIR"
"""The compiled ticks' directory (:data:`wifi_mpc_controller.codegen.CACHE_ENV`)."""
SOLVE_BOUND_TARGET = 0.8  # issue 10: throughput >= 80 % of the solve-bound throughput
ROLLOUTS_TARGET = (1000, 10.0)  # issue 10: 1000 rollouts under 10 minutes [-, min]


def solve_shares(results: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    """Per scenario name: its cells' solve time over their wall time (the solve-bound
    ratio of those cells alone; what is not solving: link tables built on first use,
    calibration rollouts, controller builds, waiting for a core)."""
    busy: dict[str, list[float]] = {}
    for r in results:
        if r.get("ran") and r["wall_time"] > 0:
            entry = busy.setdefault(str(r["name"]), [0.0, 0.0])
            entry[0] += float(r["solve_time"])
            entry[1] += float(r["wall_time"])
    return {name: solve / wall for name, (solve, wall) in busy.items()}


def target_line(speed: Mapping[str, float]) -> str:
    """The throughput against the issue's two targets, as ``sweep`` prints it."""
    ratio, per_minute = speed["ratio_to_solve_bound"], speed["rollouts_per_minute"]
    rollouts, limit = ROLLOUTS_TARGET
    minutes = rollouts / per_minute if per_minute > 0 else math.inf
    return (
        f"targets: {100 * ratio:.0f}% of the solve bound (target >= "
        f"{100 * SOLVE_BOUND_TARGET:.0f}%: {'met' if ratio >= SOLVE_BOUND_TARGET else 'NOT met'}); "
        f"{rollouts} rollouts in {minutes:.1f} min at this rate (target < {limit:g} min: "
        f"{'met' if minutes < limit else 'NOT met'})"
    )


def cache_figures(results: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    """What the cells run spent on access tables and calibrations, built or from the store."""
    ran = [r for r in results if r.get("ran")]
    total = {
        key: float(sum(r.get(key, 0.0) for r in ran))
        for key in (
            "tables_built",
            "table_build_time",
            "tables_loaded",
            "table_load_time",
            "calibration_time",
            "build_time",
            "wall_time",
        )
    }
    total["calibrations_stored"] = float(sum(bool(r.get("calibration_stored")) for r in ran))
    total["calibrations_run"] = float(
        sum(r.get("calibration") is not None and not r.get("calibration_stored") for r in ran)
    )
    return total


def cache_line(figures: Mapping[str, float]) -> str:
    """The tables' and calibrations' share of the cells' wall time, as ``sweep`` prints it."""
    wall = figures["wall_time"]

    def share(key: str) -> str:
        return f"{100 * figures[key] / wall:.0f}%" if wall > 0 else "n/a"

    ahead = ""
    if figures.get("tables_prebuilt"):
        ahead = (
            f"{int(figures['tables_prebuilt'])} built up front in every worker in "
            f"{figures['prebuild_time']:.1f} s wall, "
        )
    return (
        f"access tables: {ahead}{int(figures['tables_built'])} built in the cells in "
        f"{figures['table_build_time']:.1f} s ({share('table_build_time')} of the cells' "
        f"wall time), {int(figures['tables_loaded'])} from the store in "
        f"{figures['table_load_time']:.1f} s; calibrations: "
        f"{int(figures['calibrations_run'])} run, {int(figures['calibrations_stored'])} from "
        f"the store ({figures['calibration_time']:.1f} s, {share('calibration_time')}); "
        f"controller builds {figures['build_time']:.1f} s ({share('build_time')})"
    )


@contextlib.contextmanager
def cache_settings(cache_dir: Path | None, enabled: bool) -> Iterator[str]:
    """The stores' directory and switch for the workers started inside (environment)."""
    saved = {name: os.environ.get(name) for name in (ROOT_ENV, ENABLED_ENV, CODEGEN_DIR_ENV)}
    try:
        if cache_dir is not None:
            os.environ[ROOT_ENV] = str(cache_dir)
            os.environ[CODEGEN_DIR_ENV] = str(cache_dir / "codegen")
        if not enabled:
            os.environ[ENABLED_ENV] = "0"
        yield str(cache_root()) if caching_enabled() else "off"
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
