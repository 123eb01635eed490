"""The stress suite: controllers x link regimes on identical draws, with CIs and paired tests.

``scenarios/stress/suite.yaml`` names the baseline (standard NMPC over an
ideal link), the reference controller (standard NMPC) and the link regimes
(dotted overrides of the controller files). The controllers are every
``scenarios/stress/<controller>.yaml`` but the baseline (or the suite's
``controllers`` list), so a new controller is one more file. All share one
seed, so rollout ``r`` of every cell saw the same TWT phase, link streams,
noise streams and obstacles: differences are paired per rollout.

Outputs (``write_suite``): ``stress.md`` (the table with 95 % bootstrap CIs
and the paired differences with their significance), ``stress.csv``,
``paired.csv``, ``rollouts.csv`` (every rollout's record), ``summary.json``,
and the figures ``fig_stress_violation.png``, ``fig_stress_rmse.png``,
``fig_stress_clearance.png``.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import yaml

from wifi_nmpc_bringup.config.scenario import scenario_directory
from wifi_nmpc_bringup.experiments.cells import (
    apply_overrides,
    load_raw,
    validate_cell,
    write_rows_csv,
)
from wifi_nmpc_bringup.experiments.executors import run_stored_cells
from wifi_nmpc_bringup.experiments.stats import bootstrap_ci, paired_difference
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.rng import child_rng
from wifi_nmpc_common.validation import reject_unknown_keys, require_int, require_mapping

SUITE_NAME = "stress"
"""The shipped suite: ``share/wifi_nmpc_bringup/scenarios/stress/suite.yaml``."""
SUITE_KEYS = ("name", "baseline", "reference", "controllers", "rollouts", "regimes")
# (record field, column title, scale, digits)
TABLE_METRICS: tuple[tuple[str, str, float, int], ...] = (
    ("rmse", "RMSE [m]", 1.0, 3),
    ("violation_rate", "violation (samples) [%]", 100.0, 2),
    ("violation_time_share", "time in violation [%]", 100.0, 2),
    ("min_clearance", "min clearance (continuous) [mm]", 1000.0, 1),
    ("max_penetration", "max penetration [mm]", 1000.0, 1),
    ("penetration_integral", "penetration integral [mm s]", 1000.0, 2),
    ("collisions", "collisions [-]", 1.0, 2),
    ("timeouts", "command timeouts [-]", 1.0, 2),
)
MARKDOWN_PAIRED = ("violation_rate", "violation_time_share", "rmse", "min_clearance")
PAIRED_METRICS = (
    "violation_rate",
    "violation_time_share",
    "rmse",
    "min_clearance",
    "penetration_integral",
    "collisions",
)


@dataclass(frozen=True)
class Suite:
    """A parsed suite file (see the module docstring)."""

    name: str
    baseline: str
    reference: str
    controllers: tuple[str, ...]
    rollouts: int
    regimes: tuple[tuple[str, dict[str, Any]], ...]


def load_suite(path: Path | None = None) -> Suite:
    """Read and validate a suite file (default: the shipped ``stress`` suite)."""
    if path is None:
        path = suite_path(SUITE_NAME)
    if not path.is_file():
        raise ConfigError("--suite", f"no suite file {str(path)!r}")
    data = require_mapping(str(path), yaml.safe_load(path.read_text(encoding="utf-8")))
    reject_unknown_keys("suite", data, SUITE_KEYS)
    folder = path.parent.name
    baseline = str(data.get("baseline", "baseline"))
    controllers = data.get("controllers")
    if controllers is None:
        names = sorted(p.stem for p in path.parent.glob("*.yaml") if p != path)
        controllers = [n for n in names if n != baseline]
    reference = str(data.get("reference", "nmpc"))
    ordered = [reference] + [c for c in controllers if c != reference]
    regimes = []
    for i, item in enumerate(data.get("regimes", [])):
        entry = require_mapping(f"suite.regimes[{i}]", item)
        reject_unknown_keys(f"suite.regimes[{i}]", entry, ("name", "overrides"))
        regimes.append((str(entry["name"]), dict(entry.get("overrides") or {})))
    if not regimes:
        raise ConfigError("suite.regimes", "must list at least one regime")
    return Suite(
        name=str(data.get("name", path.stem)),
        baseline=f"{folder}/{baseline}",
        reference=f"{folder}/{reference}",
        controllers=tuple(f"{folder}/{name}" for name in ordered),
        rollouts=require_int("suite.rollouts", data.get("rollouts", 16), low=1, high=100_000),
        regimes=tuple(regimes),
    )


def suite_cells(suite: Suite, rollouts: int | None = None) -> list[tuple[str, str, dict[str, Any]]]:
    """``(regime, controller, mapping)`` of every cell; the baseline once, regime ``-``."""
    count = suite.rollouts if rollouts is None else rollouts
    cells = [("-", suite.baseline, apply_overrides(load_raw(suite.baseline), {"rollouts": count}))]
    for regime, overrides in suite.regimes:
        for controller in suite.controllers:
            raw = apply_overrides(load_raw(controller), {**overrides, "rollouts": count})
            cells.append((regime, controller, raw))
    for regime, controller, raw in cells:
        try:
            validate_cell(raw)
        except ConfigError as error:
            raise ConfigError(f"{controller} [{regime}]: {error.field}", str(error)) from error
    return cells


def _label(controller: str) -> str:
    return controller.rsplit("/", maxsplit=1)[-1]


def condition_rows(
    cells: Sequence[tuple[str, str, Mapping[str, Any]]], results: Sequence[Mapping[str, Any]]
) -> list[dict[str, Any]]:
    """One row per cell: every table metric's mean and 95 % bootstrap CI."""
    rows = []
    for (regime, controller, raw), result in zip(cells, results, strict=True):
        records = result["records"]
        row: dict[str, Any] = {
            "regime": regime,
            "controller": _label(controller),
            "seed": raw["seed"],
            "rollouts": len(records),
            "laps": sum(1 for r in records if r["lap_completed"]),
            "error": result.get("error"),
        }
        for field, _title, _scale, _digits in TABLE_METRICS:
            values = [r[field] for r in records]
            rng = child_rng(int(raw["seed"]), "stats", regime, _label(controller), field)
            row[field] = bootstrap_ci(values, rng).to_dict()
        row["rmse_std"] = row["rmse"]["std"]
        rows.append(row)
    return rows


def paired_rows(
    cells: Sequence[tuple[str, str, Mapping[str, Any]]],
    results: Sequence[Mapping[str, Any]],
    suite: Suite,
) -> list[dict[str, Any]]:
    """Paired differences of every controller against the baseline and the reference."""
    by_key = {
        (regime, controller): result
        for (regime, controller, _raw), result in zip(cells, results, strict=True)
    }
    baseline = by_key[("-", suite.baseline)]
    rows = []
    for regime, _overrides in suite.regimes:
        for controller in suite.controllers:
            result = by_key[(regime, controller)]
            against = [("baseline", baseline)]
            if controller != suite.reference:
                against.append((_label(suite.reference), by_key[(regime, suite.reference)]))
            for name, other in against:
                if result["error"] or other["error"]:
                    continue
                for field in PAIRED_METRICS:
                    a = _aligned(other["records"], result["records"], field)
                    seed = int(result["records"][0]["seed"]) if result["records"] else 0
                    rng = child_rng(seed, "paired", regime, _label(controller), name, field)
                    diff = paired_difference(a[0], a[1], rng)
                    rows.append(
                        {
                            "regime": regime,
                            "controller": _label(controller),
                            "against": name,
                            "metric": field,
                            **diff.to_dict(),
                            "statement": diff.statement(),
                        }
                    )
    return rows


def _aligned(
    first: Sequence[Mapping[str, Any]], second: Sequence[Mapping[str, Any]], field: str
) -> tuple[list[float], list[float]]:
    """Values of ``field`` over the rollouts both have, by rollout index (the pairing)."""
    a = {r["rollout"]: float(r[field]) for r in first}
    b = {r["rollout"]: float(r[field]) for r in second}
    common = sorted(set(a) & set(b))
    return [a[k] for k in common], [b[k] for k in common]


def table_markdown(rows: Sequence[Mapping[str, Any]], paired: Sequence[Mapping[str, Any]]) -> str:
    """The stress table and the paired differences as Markdown."""
    titles = [title for _f, title, _s, _d in TABLE_METRICS]
    lines = [
        "| regime | controller | n | laps | " + " | ".join(titles) + " |",
        "|" + "---|" * (4 + len(titles)),
    ]
    for row in rows:
        if row["error"]:
            cells = [f"n/a ({row['error']})"] + [""] * (len(titles) - 1)
        else:
            cells = [
                _interval_text(row[field], scale, digits)
                for field, _t, scale, digits in TABLE_METRICS
            ]
        lines.append(
            f"| {row['regime']} | {row['controller']} | {row['rollouts']} | {row['laps']} | "
            + " | ".join(cells)
            + " |"
        )
    lines += [
        "",
        "Mean over rollouts [95 % bootstrap CI]. Paired differences (controller - against, "
        "same seeds; sigma = mean / standard error; p: exact sign-flip test):",
        "",
        "| regime | controller | against | metric | difference [95 % CI] | relative | sigma | p |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in paired:
        if row["metric"] not in MARKDOWN_PAIRED:
            continue
        d = row["difference"]
        lines.append(
            f"| {row['regime']} | {row['controller']} | {row['against']} | {row['metric']} | "
            f"{d['mean']:.4g} [{d['low']:.4g}, {d['high']:.4g}] | {100 * row['relative']:+.0f}% | "
            f"{row['sigmas']:.1f} | {row['p_value']:.2g}{' *' if row['significant'] else ''} |"
        )
    return "\n".join(lines) + "\n"


def _interval_text(interval: Mapping[str, float], scale: float, digits: int) -> str:
    return (
        f"{interval['mean'] * scale:.{digits}f} "
        f"[{interval['low'] * scale:.{digits}f}, {interval['high'] * scale:.{digits}f}]"
    )


def write_suite(
    output: Path,
    suite: Suite,
    cells: Sequence[tuple[str, str, Mapping[str, Any]]],
    results: Sequence[Mapping[str, Any]],
    draw_figures: bool = True,
) -> dict[str, Path]:
    """Write the suite's table, CSVs, JSON and figures; return their paths."""
    output.mkdir(parents=True, exist_ok=True)
    rows = condition_rows(cells, results)
    paired = paired_rows(cells, results, suite)
    paths = {
        "table_md": output / "stress.md",
        "table_csv": output / "stress.csv",
        "paired_csv": output / "paired.csv",
        "rollouts_csv": output / "rollouts.csv",
        "summary": output / "summary.json",
    }
    paths["table_md"].write_text(table_markdown(rows, paired), encoding="utf-8")
    write_rows_csv(paths["table_csv"], [_flat(row) for row in rows], ".6g")
    write_rows_csv(paths["paired_csv"], [_flat(row) for row in paired], ".6g")
    records = [
        {"regime": regime, "controller": _label(controller), **record}
        for (regime, controller, _raw), result in zip(cells, results, strict=True)
        for record in result["records"]
    ]
    write_rows_csv(paths["rollouts_csv"], records, ".6g")
    summary = {
        "suite": suite.name,
        "conditions": rows,
        "paired": paired,
        "cells": [
            {
                "regime": r,
                "controller": _label(c),
                "scenario": raw,
                "calibration": res["calibration"],
            }
            for (r, c, raw), res in zip(cells, results, strict=True)
        ],
    }
    paths["summary"].write_text(json.dumps(summary, indent=1, default=str), encoding="utf-8")
    if draw_figures:
        from wifi_nmpc_bringup.experiments.stress_figures import draw_suite_figures

        paths.update(draw_suite_figures(output, rows, records))
    return paths


def _flat(row: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in row.items():
        if isinstance(value, Mapping):
            flat.update(_flat(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def headline(rows: Sequence[Mapping[str, Any]], paired: Sequence[Mapping[str, Any]]) -> list[str]:
    """The suite's claims, checked: standard NMPC vs the baseline in each regime."""
    lines = []
    for row in paired:
        if (
            row["controller"] == "nmpc"
            and row["against"] == "baseline"
            and row["metric"]
            in (
                "violation_rate",
                "violation_time_share",
                "rmse",
            )
        ):
            lines.append(f"{row['regime']}: nmpc - baseline, {row['metric']}: {row['statement']}")
    spreads = [row["rmse_std"] for row in rows if not row["error"]]
    if spreads:
        lines.append(f"RMSE spread over rollouts: smallest std {float(np.min(spreads)):.4f} m")
    return lines


def suite_path(name: str) -> Path:
    """``stress`` (a shipped suite folder) or a path to a suite file."""
    path = Path(name)
    if path.is_file():
        return path
    shipped = scenario_directory() / name / "suite.yaml"
    if shipped.is_file():
        return shipped
    raise ConfigError("--suite", f"no suite file {name!r} and no shipped suite of that name")


def run_suite(
    name: str,
    output: Path,
    rollouts: int | None = None,
    workers: int = 2,
    executor_kind: str = "local",
    scheduler: str | None = None,
    draw_figures: bool = True,
    progress: TextIO | None = None,
    report: Callable[[str], None] = print,
) -> dict[str, Path]:
    """``experiment --suite``: run (resuming finished cells), write and report the suite."""
    suite = load_suite(suite_path(name))
    cells = suite_cells(suite, rollouts)
    run = run_stored_cells(
        [raw for _r, _c, raw in cells],
        output / "cells",
        executor_kind,
        workers,
        scheduler,
        progress,
    )
    results = run.results
    paths = write_suite(output, suite, cells, results, draw_figures)
    rows = condition_rows(cells, results)
    paired = paired_rows(cells, results, suite)
    report(table_markdown(rows, paired))
    for line in headline(rows, paired):
        report(line)
    steps = sum(r["steps"] for r in results)
    report(
        f"{len(cells)} cells ({run.skipped} resumed), {steps} rollout-steps in {run.wall:.1f} s "
        f"wall on {run.executor}"
    )
    for key, path in paths.items():
        report(f"{key}: {path}")
    return paths
