"""The wireless-aware controller's headline table: paired rollouts on one link's draws.

    wireless_report                         # S1 S3 S3tp S3t S3dc S3w S3wq S3wa, seed 3, 16 rollouts
    wireless_report --rollouts 4 --output results/experiments/wireless_quick
    wireless_report --twt-phase random      # each rollout's TWT phase drawn from seed 3

Every condition runs with the same seed (S3's, 3), so rollout ``r`` of each one
sees the same link draws (``child_rng(3, "rollout", r, ...)``): differences are
paired. The scenario files pin the TWT phase (0, as Table II); ``--twt-phase random``
draws it per rollout instead (the stress suite's rule, ``child_rng(3, "rollout", r,
"twt_phase")``: rollout r has the same phase in every condition, still paired; the
wireless-aware controller's timing gets that phase). Per condition: the violation rate
and RMSE as mean with a 95 % confidence interval over rollouts (Student t), the
one-step prediction error and the held-out coverage of the residual tube (wireless-aware
conditions), the P99 solve time; per other condition, the paired difference to the new
controller with its 95 % interval. The paper's Table II rows (S1, S3, S4: its tube)
are printed beside. Writes ``headline.md`` and ``headline.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from wifi_nmpc_bringup.batch.residuals import prediction_errors
from wifi_nmpc_bringup.config.scenario import Scenario, load_scenario
from wifi_nmpc_bringup.experiments.paper import PAPER_TABLE_II
from wifi_nmpc_bringup.experiments.results import ConditionResult
from wifi_nmpc_bringup.experiments.run import run_experiment
from wifi_nmpc_common.errors import WifiNmpcError

DEFAULT_CONDITIONS = ("S1", "S3", "S3tp", "S3t", "S3dc", "S3w", "S3wq", "S3wa")
"""Baseline (no delay), standard, paper tube, our state-rule tube, delay-comp, new (x2)."""

PAIRED_SEED = 3
"""S3's seed: every condition runs on S3's link draws."""

EXIT_BAD_INPUT = 2


@dataclass(frozen=True)
class Interval:
    """A mean with its 95 % confidence interval [low, high] over rollouts."""

    mean: float
    low: float
    high: float

    def format(self, scale: float = 1.0, digits: int = 3, unit: str = "") -> str:
        """``mean [low, high]unit`` scaled."""
        m, lo, hi = (scale * v for v in (self.mean, self.low, self.high))
        return f"{m:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]{unit}"

    def to_dict(self) -> dict[str, float]:
        """Plain mapping."""
        return {"mean": self.mean, "low": self.low, "high": self.high}


def interval(values: Sequence[float] | np.ndarray) -> Interval:
    """Mean and Student-t 95 % interval of ``values`` (degenerate with one value or no spread)."""
    data = np.asarray(values, dtype=float)
    mean = float(np.mean(data))
    if data.size < 2 or float(np.std(data)) == 0.0:
        return Interval(mean, mean, mean)
    half = float(stats.t.ppf(0.975, data.size - 1) * np.std(data, ddof=1) / math.sqrt(data.size))
    return Interval(mean, mean - half, mean + half)


def condition_row(condition: ConditionResult) -> dict[str, Any]:
    """The figures of one condition (see the module docstring)."""
    rollouts = condition.rollouts
    violation = [r.metrics.violation_rate for r in rollouts]
    rmse = [r.metrics.rmse for r in rollouts]
    solve = np.concatenate([r.solve_times for r in rollouts])
    row: dict[str, Any] = {
        "name": condition.scenario.name,
        "description": condition.scenario.description,
        "seed": condition.scenario.seed,
        "rollouts": len(rollouts),
        "violation": interval(violation),
        "rmse": interval(rmse),
        "violation_per_rollout": violation,
        "rmse_per_rollout": rmse,
        "solve_p99": float(np.percentile(solve, 99)),
        "solve_median": float(np.median(solve)),
        "margin": float(rollouts[0].margins.get("obstacle", 0.0)) if rollouts else 0.0,
    }
    if rollouts and "predicted_next" in rollouts[0].extra:
        errors = np.concatenate(
            [prediction_errors(r.states, r.extra["predicted_next"])[0] for r in rollouts]
        )
        row["prediction_error_p99"] = float(np.quantile(errors, 0.99))
        row["prediction_error_max"] = float(np.max(errors))
        row["tube_coverage"] = float(np.mean(errors <= row["margin"]))
        row["stated_coverage"] = condition.scenario.controller.coverage
        row["tightening"] = condition.scenario.controller.tightening
    return row


def paired(new: ConditionResult, other: ConditionResult, metric: str) -> Interval:
    """Paired difference other - new of ``metric`` over rollouts r (same draws)."""
    a = {r.rollout: getattr(r.metrics, metric) for r in new.rollouts}
    b = {r.rollout: getattr(r.metrics, metric) for r in other.rollouts}
    common = sorted(set(a) & set(b))
    return interval([b[r] - a[r] for r in common])


def headline(conditions: Sequence[ConditionResult], new: str) -> dict[str, Any]:
    """The rows, the paired differences against condition ``new`` and the verdicts."""
    by_name = {c.scenario.name: c for c in conditions}
    if new not in by_name:
        raise WifiNmpcError(f"the new controller's condition {new!r} did not run")
    rows = [condition_row(c) for c in conditions]
    differences = {
        c.scenario.name: {
            "violation": paired(by_name[new], c, "violation_rate"),
            "rmse": paired(by_name[new], c, "rmse"),
        }
        for c in conditions
        if c.scenario.name != new
    }
    verdicts: dict[str, str] = {}
    row = next(r for r in rows if r["name"] == new)
    if "S1" in by_name:
        base = next(r for r in rows if r["name"] == "S1")
        ok_v = row["violation"].mean <= base["violation"].high + 1e-12
        ok_r = row["rmse"].mean <= 1.05 * base["rmse"].mean
        verdicts["baseline"] = (
            f"violation {100 * row['violation'].mean:.2f} % <= baseline's CI high "
            f"{100 * base['violation'].high:.2f} %: {'yes' if ok_v else 'NO'}; RMSE "
            f"{row['rmse'].mean:.4f} <= 1.05 x {base['rmse'].mean:.4f}: {'yes' if ok_r else 'NO'}"
        )
    if "S3tp" in by_name:
        paper = next(r for r in rows if r["name"] == "S3tp")
        ok_v = row["violation"].mean < paper["violation"].mean
        ok_r = row["rmse"].mean < paper["rmse"].mean
        verdicts["paper_tube"] = (
            f"vs paper tube (S3tp, same draws): violation {100 * row['violation'].mean:.2f} < "
            f"{100 * paper['violation'].mean:.2f} %: {'yes' if ok_v else 'NO'}; RMSE "
            f"{row['rmse'].mean:.4f} < {paper['rmse'].mean:.4f}: {'yes' if ok_r else 'NO'}"
        )
    return {"new": new, "rows": rows, "differences": differences, "verdicts": verdicts}


def format_headline(table: dict[str, Any]) -> str:
    """Markdown: the headline table, the paired differences, the paper's rows, verdicts."""
    lines = [
        f"| condition | seed | rollouts | violation % [95 % CI] | RMSE m [95 % CI] | "
        f"Δviol vs {table['new']} [pp] | ΔRMSE vs {table['new']} [m] | tube margin mm | "
        "one-step err P99 mm | tube coverage (stated) | solve P99 ms |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in table["rows"]:
        diff = table["differences"].get(row["name"])
        dv = diff["violation"].format(100.0, 2) if diff else "-"
        dr = diff["rmse"].format(1.0, 4) if diff else "-"
        err = f"{1e3 * row['prediction_error_p99']:.3f}" if "prediction_error_p99" in row else "-"
        cov = (
            f"{100 * row['tube_coverage']:.1f} % ({100 * row['stated_coverage']:.0f} %, "
            f"{row['tightening']})"
            if "tube_coverage" in row
            else "-"
        )
        lines.append(
            f"| {row['name']}: {row['description']} | {row['seed']} | {row['rollouts']} | "
            f"{row['violation'].format(100.0, 2)} | {row['rmse'].format(1.0, 4)} | {dv} | {dr} | "
            f"{1e3 * row['margin']:.2f} | {err} | {cov} | {1e3 * row['solve_p99']:.2f} |"
        )
    lines += ["", "The paper's Table II (its numbers, its setup):", ""]
    lines += ["| paper row | violation % | RMSE m |", "|---|---|---|"]
    for name, label in (("S1", "no delay"), ("S3", "std NMPC, SP 190 ms"), ("S4", "its tube")):
        paper = PAPER_TABLE_II[name]
        lines.append(
            f"| {name} ({label}) | {100 * paper['violation_rate']:.1f} | {paper['rmse']} |"
        )
    lines += [""] + [f"- {verdict}" for verdict in table["verdicts"].values()]
    return "\n".join(lines)


def _jsonable(value: Any) -> Any:
    if isinstance(value, Interval):
        return value.to_dict()
    if isinstance(value, dict):
        return {key: _jsonable(item) for key, item in value.items()}
    if isinstance(value, list):
        return [_jsonable(item) for item in value]
    return value


def paired_scenarios(
    names: Sequence[str], rollouts: int | None, random_phase: bool = False
) -> list[Scenario]:
    """The named scenarios on S3's seed (and ``rollouts`` each, if given; with
    ``random_phase`` the TWT phase drawn per rollout)."""
    scenarios = []
    for name in names:
        scenario = load_scenario(name).replace(seed=PAIRED_SEED)
        if random_phase:
            scenario = scenario.replace(twt_phase_pinned=False)
        if rollouts is not None:
            scenario = scenario.replace(rollouts=rollouts)
        scenarios.append(scenario)
    return scenarios


def main(argv: list[str] | None = None) -> int:
    """Run the paired conditions and write the headline table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", nargs="+", default=list(DEFAULT_CONDITIONS))
    parser.add_argument(
        "--new", default="S3wa", help="the new controller's condition (S3wa: the stress design)"
    )
    parser.add_argument("--rollouts", type=int, default=16, help="rollouts per condition")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--output", default="results/experiments/wireless")
    parser.add_argument(
        "--twt-phase",
        default="pinned",
        help="pinned (the files' phase, 0) or random (drawn per rollout from the seed)",
    )
    args = parser.parse_args(argv)
    if args.twt_phase not in ("pinned", "random"):
        print("wireless_report: --twt-phase must be pinned or random", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.rollouts < 1:
        print("wireless_report: --rollouts must be an integer in [1, inf)", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        scenarios = paired_scenarios(args.scenarios, args.rollouts, args.twt_phase == "random")
        result = run_experiment(scenarios, workers=args.workers, progress=sys.stderr)
        table = headline(result.conditions, args.new)
    except WifiNmpcError as error:
        print(f"wireless_report: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    output = Path(args.output)
    output.mkdir(parents=True, exist_ok=True)
    text = format_headline(table)
    (output / "headline.md").write_text(text + "\n", encoding="utf-8")
    calibrations = {
        c.scenario.name: c.calibration.to_dict() if c.calibration else None
        for c in result.conditions
    }
    (output / "headline.json").write_text(
        json.dumps({**_jsonable(table), "calibrations": calibrations}, indent=1, default=str),
        encoding="utf-8",
    )
    print(text)
    print(f"wall time {result.wall_time:.1f} s on {args.workers} workers; written to {output}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
