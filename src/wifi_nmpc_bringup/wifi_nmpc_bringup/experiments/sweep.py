"""``sweep``: a regime map over a grid of scenario keys, per controller, with resume.

::

    sweep --scenarios stress/baseline stress/nmpc stress/tube_paper \\
          --grid link.twt.wake_interval=0.1,0.13,0.16,0.19 \\
          --grid link.contention.n_stations=8,16,32 --rollouts 16 \\
          --output results/sweeps/regime_map [--executor dask [--scheduler ADDRESS]]
    sweep --spec my_sweep.yaml        # the same as a file: scenarios, grid, rollouts, ...

Every scenario (the controller axis; its file stem names it) x every point
of the grid (dotted keys of the scenario files, and the derived
``world.reference.peak_speed``) is one cell of ``rollouts`` rollouts
(:mod:`~wifi_nmpc_bringup.experiments.cells`). Cells already finished under
``<output>/cells`` are skipped (resume). Outputs: ``results.csv`` (tidy: one
row per cell and metric field, mean and 95 % CI), ``rollouts.csv`` (every
rollout), ``summary.json`` (spec, throughput), and heatmaps of the time in
violation and the RMSE per controller and of their difference to the
reference controller (standard NMPC): ``heatmap_violation.png``,
``heatmap_rmse.png``, ``heatmap_violation_diff.png``, ``heatmap_rmse_diff.png``
(over the first two grid keys; further keys give one set per value).

Throughput, printed and stored: rollout-steps per second per worker (the
cells' steps over the time the workers spent on them) against the
solve-bound throughput (the same steps over their solve times alone), and the
steps per CPU-second with the workers' share of a core (on a shared machine
the wall clock includes the time spent waiting for one).

The BSS access tables and the calibrations come from the cache's stores
(:mod:`wifi_nmpc_common.cache`: ``$WIFI_NMPC_CACHE_ROOT``, default
``$XDG_CACHE_HOME/wifi-nmpc``; ``--cache-dir`` / ``--no-cache``) when a run
before built them, bit for bit what a build gives. ``sweep`` prints how much
of the cells' time went on building tables and how much was loaded.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from wifi_nmpc_bringup.config.scenario import PACKAGE
from wifi_nmpc_bringup.experiments.cells import (
    apply_overrides,
    load_raw,
    validate_cell,
    write_rows_csv,
)
from wifi_nmpc_bringup.experiments.executors import run_stored_cells
from wifi_nmpc_bringup.experiments.stats import bootstrap_ci
from wifi_nmpc_bringup.experiments.stress_figures import draw_heatmap
from wifi_nmpc_bringup.experiments.sweep_speed import (
    cache_figures,
    cache_line,
    cache_settings,
    solve_shares,
    target_line,
    throughput,
)
from wifi_nmpc_common.ament import share_directory
from wifi_nmpc_common.errors import EXIT_BAD_INPUT, ConfigError, WifiNmpcError
from wifi_nmpc_common.rng import child_rng

SWEEP_SUBDIRECTORY = "sweeps"
"""Of share/wifi_nmpc_bringup/: the sweep specs shipped with the package (``regime_map``)."""
DEFAULT_OUTPUT = "results/sweeps/sweep"
SPEC_KEYS = ("scenarios", "grid", "rollouts", "steps", "reference", "output")
SUMMARY_FIELDS = (
    "violation_time_share",
    "violation_rate",
    "rmse",
    "min_clearance",
    "penetration_integral",
    "collisions",
    "timeouts",
)


@dataclass(frozen=True)
class SweepSpec:
    """What to sweep: scenario files (controllers), grid of dotted keys, rollouts per cell."""

    scenarios: tuple[str, ...]
    grid: tuple[tuple[str, tuple[Any, ...]], ...]
    rollouts: int
    steps: int | None = None
    reference: str | None = None

    def points(self) -> list[dict[str, Any]]:
        """Every combination of the grid's values, as ``{key: value}``."""
        keys = [key for key, _values in self.grid]
        return [
            dict(zip(keys, combo, strict=True))
            for combo in itertools.product(*(values for _key, values in self.grid))
        ]


def parse_spec(data: Mapping[str, Any]) -> SweepSpec:
    """Validate a sweep spec mapping (from a file or the command line)."""
    unknown = sorted(set(data) - set(SPEC_KEYS))
    if unknown:
        raise ConfigError(f"sweep.{unknown[0]}", f"unknown key (allowed: {', '.join(SPEC_KEYS)})")
    scenarios = data.get("scenarios")
    if not scenarios or isinstance(scenarios, str) or not isinstance(scenarios, Sequence):
        raise ConfigError("sweep.scenarios", "must list at least one scenario file or name")
    grid = data.get("grid")
    if not isinstance(grid, Mapping) or not grid:
        raise ConfigError("sweep.grid", "is empty: give at least one key with values (key=v1,v2)")
    axes = []
    for key, values in grid.items():
        if isinstance(values, (str, bytes)) or not isinstance(values, Sequence) or not values:
            raise ConfigError(f"sweep.grid.{key}", f"must be a non-empty list, got {values!r}")
        axes.append((str(key), tuple(values)))
    rollouts = data.get("rollouts", 16)
    if isinstance(rollouts, bool) or not isinstance(rollouts, int) or rollouts < 1:
        raise ConfigError("sweep.rollouts", f"must be an integer in [1, inf), got {rollouts!r}")
    steps = data.get("steps")
    if steps is not None and (isinstance(steps, bool) or not isinstance(steps, int) or steps < 1):
        raise ConfigError("sweep.steps", f"must be an integer in [1, inf), got {steps!r}")
    reference = data.get("reference")
    return SweepSpec(
        scenarios=tuple(str(s) for s in scenarios),
        grid=tuple(axes),
        rollouts=rollouts,
        steps=steps,
        reference=None if reference is None else str(reference),
    )


def controller_name(scenario: str) -> str:
    """The controller axis label of a scenario file: its stem."""
    return Path(scenario).stem


def sweep_cells(spec: SweepSpec) -> list[tuple[str, dict[str, Any], dict[str, Any]]]:
    """``(controller, point, mapping)`` of every cell, each validated (errors name the key)."""
    cells = []
    for scenario in spec.scenarios:
        raw = load_raw(scenario)
        for point in spec.points():
            extra: dict[str, Any] = {"rollouts": spec.rollouts}
            if spec.steps is not None:
                extra["steps"] = spec.steps
            mapping = apply_overrides(raw, {**point, **extra})
            try:
                validate_cell(mapping)
            except ConfigError as error:
                where = ", ".join(f"{k}={v}" for k, v in point.items())
                raise ConfigError(
                    error.field, f"{str(error).split(': ', 1)[-1]} (at {where})"
                ) from error
            cells.append((controller_name(scenario), point, mapping))
    return cells


def tidy_rows(
    cells: Sequence[tuple[str, Mapping[str, Any], Mapping[str, Any]]],
    results: Sequence[Mapping[str, Any]],
) -> list[dict[str, Any]]:
    """One row per cell and metric: grid point, controller, n, mean, 95 % CI."""
    rows = []
    for (controller, point, raw), result in zip(cells, results, strict=True):
        for field in SUMMARY_FIELDS:
            values = [r[field] for r in result["records"]]
            rng = child_rng(int(raw["seed"]), "sweep", controller, json.dumps(point), field)
            interval = bootstrap_ci(values, rng)
            rows.append(
                {
                    "controller": controller,
                    **point,
                    "metric": field,
                    "n": interval.n,
                    "mean": interval.mean,
                    "low": interval.low,
                    "high": interval.high,
                    "std": interval.std,
                    "error": result.get("error") or "",
                }
            )
    return rows


def draw_maps(output: Path, spec: SweepSpec, rows: Sequence[Mapping[str, Any]]) -> dict[str, Path]:
    """Heatmaps per controller and their difference to the reference (module docstring)."""
    keys = [key for key, _v in spec.grid]
    x_key, x_values = spec.grid[0]
    y_key, y_values = spec.grid[1] if len(spec.grid) > 1 else ("-", ("-",))
    rest = spec.grid[2:]
    controllers = list(dict.fromkeys(controller_name(s) for s in spec.scenarios))
    reference = controller_name(spec.reference) if spec.reference else None
    if reference not in controllers:
        reference = "nmpc" if "nmpc" in controllers else None
    lookup = {
        (row["controller"], row["metric"], tuple(row.get(k) for k in keys)): row["mean"]
        for row in rows
    }
    paths: dict[str, Path] = {}
    for combo in itertools.product(*(values for _k, values in rest)) if rest else [()]:
        suffix = "".join(f"_{k.split('.')[-1]}{v}" for (k, _), v in zip(rest, combo, strict=True))

        def grid_of(controller: str, metric: str, combo: tuple[Any, ...] = combo) -> np.ndarray:
            grid = np.full((len(y_values), len(x_values)), math.nan)
            for (i, y), (j, x) in itertools.product(enumerate(y_values), enumerate(x_values)):
                point = (x,) + ((y,) if len(keys) > 1 else ()) + tuple(combo)
                grid[i, j] = lookup.get((controller, metric, point), math.nan)
            return grid

        for metric, name, scale, label in (
            ("violation_time_share", "violation", 100.0, "time in violation [%]"),
            ("rmse", "rmse", 1.0, "RMSE [m]"),
        ):
            panels = [(c, scale * grid_of(c, metric)) for c in controllers]
            path = output / f"heatmap_{name}{suffix}.png"
            paths[f"heatmap_{name}{suffix}"] = draw_heatmap(
                path, panels, x_key, x_values, y_key, y_values, label
            )
            if reference is not None and len(controllers) > 1:
                base = grid_of(reference, metric)
                diffs = [
                    (f"{c} - {reference}", scale * (grid_of(c, metric) - base))
                    for c in controllers
                    if c != reference
                ]
                path = output / f"heatmap_{name}_diff{suffix}.png"
                paths[f"heatmap_{name}_diff{suffix}"] = draw_heatmap(
                    path, diffs, x_key, x_values, y_key, y_values, f"difference, {label}", True
                )
    return paths


def spec_path(name: str) -> Path:
    """A sweep spec file: a path, or a shipped name such as ``regime_map``."""
    path = Path(name)
    if path.is_file():
        return path
    directory = share_directory(PACKAGE) / SWEEP_SUBDIRECTORY
    shipped = directory / f"{name}.yaml"
    if shipped.is_file():
        return shipped
    names = ", ".join(sorted(p.stem for p in directory.glob("*.yaml")))
    raise ConfigError("--spec", f"no file {name!r} and no shipped sweep of that name ({names})")


def _grid_argument(text: str) -> tuple[str, list[Any]]:
    if "=" not in text:
        raise ConfigError("--grid", f"must be KEY=V1,V2,..., got {text!r}")
    key, _, values = text.partition("=")
    items = [item for item in values.split(",") if item.strip()]
    if not key or not items:
        raise ConfigError("--grid", f"must be KEY=V1,V2,... with at least one value, got {text!r}")
    return key.strip(), [yaml.safe_load(item) for item in items]


def run_sweep(
    spec: SweepSpec,
    output: Path,
    executor_kind: str = "local",
    workers: int = 2,
    scheduler: str | None = None,
    draw_figures: bool = True,
    progress: Any = sys.stderr,
    report: Any = print,
    cache_dir: Path | None = None,
    cache: bool = True,
) -> dict[str, Any]:
    """Validate every cell, run those not done yet, write the table and maps, report.

    ``cache_dir``: the stores' root for this sweep (None: the environment's);
    ``cache`` False: no table or calibration store.
    """
    cells = sweep_cells(spec)
    with cache_settings(cache_dir, cache) as store:
        run = run_stored_cells(
            [raw for _c, _p, raw in cells],
            output / "cells",
            executor_kind,
            workers,
            scheduler,
            progress,
        )
    results, skipped, wall = run.results, run.skipped, run.wall
    output.mkdir(parents=True, exist_ok=True)
    rows = tidy_rows(cells, results)
    write_rows_csv(output / "results.csv", rows)
    write_rows_csv(
        output / "rollouts.csv",
        [
            {"controller": c, **point, **record}
            for (c, point, _raw), result in zip(cells, results, strict=True)
            for record in result["records"]
        ],
    )
    figures = draw_maps(output, spec, rows) if draw_figures else {}
    speed = throughput(results, run.workers, wall, run.prebuild.get("prebuild_time", 0.0))
    shares = solve_shares(results)
    cached = {**cache_figures(results), **run.prebuild}
    errors = {str(r["id"]): str(r["error"]) for r in results if r.get("error")}
    summary = {
        "spec": {
            "scenarios": spec.scenarios,
            "grid": dict(spec.grid),
            "rollouts": spec.rollouts,
            "steps": spec.steps,
        },
        "cells": len(cells),
        "skipped": skipped,
        "executor": run.executor,
        "throughput": speed,
        "solve_shares": shares,
        "cache": {"store": store, **cached},
        "errors": errors,
    }
    (output / "summary.json").write_text(json.dumps(summary, indent=1, default=str))
    report(
        f"{len(cells)} cells ({skipped} skipped as done), {int(speed['rollouts_run'])} rollouts "
        f"run in {wall:.1f} s on {run.executor}"
    )
    if speed["rollout_steps"]:
        report(
            f"throughput: {speed['steps_per_second_per_worker']:.0f} rollout-steps/s per worker; "
            f"solve-bound {speed['solve_bound_steps_per_second']:.0f} steps/s "
            f"({100 * speed['ratio_to_solve_bound']:.0f}% of it); "
            f"{speed['rollouts_per_minute']:.0f} rollouts/min wall; "
            f"{speed['steps_per_cpu_second']:.0f} steps per CPU-second (the workers had "
            f"{100 * speed['cpu_share_of_wall']:.0f}% of a core: shared machine)"
        )
        report(target_line(speed))
        listed = ", ".join(f"{name} {100 * share:.0f}%" for name, share in shares.items())
        report(f"solve share of the cells' wall time: {listed}")
        report(f"{cache_line(cached)}; store: {store}")
    for error_id, message in errors.items():
        report(f"cell {error_id}: not run: {message}")
    for name, path in {"results": output / "results.csv", **figures}.items():
        report(f"{name}: {path}")
    return summary


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``sweep`` (see ``--help``)."""
    parser = argparse.ArgumentParser(prog="sweep", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--spec", type=Path, help="sweep spec YAML or shipped name (regime_map): scenarios, grid"
    )
    parser.add_argument("--scenarios", nargs="+", help="scenario files/names: the controllers")
    parser.add_argument("--grid", action="append", default=[], help="KEY=V1,V2,... (repeat)")
    parser.add_argument("--rollouts", type=int, help="rollouts per cell [default: 16]")
    parser.add_argument("--steps", type=int, help="steps per rollout [default: the files']")
    parser.add_argument("--reference", help="controller the difference maps are taken to")
    parser.add_argument(
        "--output",
        type=Path,
        help="output directory [default: the spec's, else results/sweeps/sweep]",
    )
    parser.add_argument("--executor", default="local", help="local (process pool) or dask")
    parser.add_argument("--scheduler", help="Dask scheduler address (implies --executor dask)")
    parser.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    parser.add_argument(
        "--cache-dir",
        type=Path,
        help="root of the table, calibration and codegen stores "
        "[default: $WIFI_NMPC_CACHE_ROOT, else $XDG_CACHE_HOME/wifi-nmpc]",
    )
    parser.add_argument(
        "--no-cache",
        action="store_true",
        help="build every access table and calibration anew, store nothing (compiled ticks stay "
        "cached)",
    )
    parser.add_argument("--no-figures", action="store_true")
    parser.add_argument("--quiet", action="store_true", help="no progress line")
    args = parser.parse_args(argv)
    try:
        data: dict[str, Any] = {}
        if args.spec is not None:
            spec_file = spec_path(str(args.spec))
            loaded = yaml.safe_load(spec_file.read_text(encoding="utf-8"))
            if not isinstance(loaded, Mapping):
                raise ConfigError("--spec", "must hold a mapping (scenarios, grid, rollouts)")
            data.update(loaded)
        spec_output = Path(data.pop("output", DEFAULT_OUTPUT))
        output = args.output if args.output is not None else spec_output  # explicit wins
        if args.scenarios:
            data["scenarios"] = args.scenarios
        if args.grid:
            data["grid"] = dict(_grid_argument(item) for item in args.grid)
        for key in ("rollouts", "steps", "reference"):
            if getattr(args, key) is not None:
                data[key] = getattr(args, key)
        kind = "dask" if args.scheduler else args.executor
        run_sweep(
            parse_spec(data),
            output,
            kind,
            args.workers,
            args.scheduler,
            not args.no_figures,
            None if args.quiet else sys.stderr,
            cache_dir=args.cache_dir,
            cache=not args.no_cache,
        )
    except WifiNmpcError as error:
        print(f"sweep: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return 0


if __name__ == "__main__":
    sys.exit(main())
