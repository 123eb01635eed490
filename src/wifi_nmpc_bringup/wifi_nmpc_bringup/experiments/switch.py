"""The link-switch experiment: the monitor's estimate against the truth, and what it buys.

    python -m wifi_nmpc_bringup.experiments.switch S2switch --rollouts 8 --out results/switch

A scenario with ``link_changes`` and a ``monitor`` section (``S2switch``: TWT wake
interval 100 -> 190 ms at 10 s) is run in the batch loop under five conditions on
the same draws (paired, rollout ``r`` of each shares every random stream):

* ``adaptive``: the scenario as written (tube calibrated on the first link, retuned
  online from the monitor);
* ``adaptive_advice``: the same, and the link follows the monitor's TWT advice
  (``monitor.apply_advice``: the station renegotiates its schedule);
* ``fixed``: the same tube, not retuned (the monitor only watches);
* ``worst_case``: the tube calibrated on the worst segment's link throughout;
* ``baseline``: the no-delay baseline (ideal link, the standard NMPC; S1's setting).

The truth of each segment is the link model's statistics of that segment's link
on the control timeline (``calibrate``'s packets). Reported: per condition the mean
violation rate and RMSE with 95 % confidence intervals over rollouts, paired
differences to the baseline, and per rollout the time after each change until the
monitor's predicted delta_P99 is within 10 % of the truth and stays there.
The figure: estimate (window, predicted, used by the controller) against the truth
over time, with the per-command delays, for rollout 0.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np

from wifi6_link_emulator.config import LinkConfig
from wifi_mpc_controller.config import ControllerConfig
from wifi_nmpc_bringup.batch.loop import RolloutResult, build_controller, run_rollout
from wifi_nmpc_bringup.config.calibration import Calibration, calibrate, calibrated_scenario
from wifi_nmpc_bringup.config.scenario import Scenario, load_scenario
from wifi_nmpc_common.errors import WifiNmpcError

TOLERANCE = 0.10
"""Relative distance of the estimate to the truth that counts as converged."""

CONDITIONS = ("adaptive", "adaptive_advice", "fixed", "worst_case", "baseline")


def segment_truth(scenario: Scenario) -> list[Calibration]:
    """The link model's statistics of every segment's link on the control timeline."""
    return [calibrate(scenario.replace(link=config)) for config in scenario.link_schedule.configs]


BASELINE_FIELDS = (
    "packetized",
    "tube",
    "tightening",
    "delay_prediction",
    "slew_limit",
    "coverage",
    "residual_position",
    "residual_heading",
    "reference_lead_min",
    "timing",
    "detour_margin",
)
"""Controller fields the no-delay baseline takes at their defaults (S1's values): a
wireless-aware scenario's baseline is the standard NMPC of S1, not a packetized one."""


def _worst(scenario: Scenario, truths: Sequence[Calibration]) -> Scenario:
    worst = max(range(len(truths)), key=lambda i: truths[i].delta_p99)
    figures = truths[worst]
    controller = scenario.controller.with_latency(
        figures.nominal_delay, figures.delta_p99, figures.tau_max
    )
    if figures.timing is not None:  # wireless-aware: the worst segment's schedule throughout
        timing = figures.timing
        controller = controller.with_timing(timing)
    return scenario.replace(controller=controller, monitor=_watch_only(scenario))


def _baseline_controller(config: ControllerConfig) -> ControllerConfig:
    defaults = ControllerConfig().to_dict()
    data = {**config.to_dict(), **{name: defaults[name] for name in BASELINE_FIELDS}}
    return ControllerConfig.from_dict({**data, "variant": "nmpc"}).with_latency(0.0, 0.0, 0.0)


def _watch_only(scenario: Scenario) -> Any:
    return type(scenario.monitor).from_dict({**scenario.monitor.to_dict(), "adapt": False})


def conditions(scenario: Scenario, truths: Sequence[Calibration]) -> dict[str, Scenario]:
    """The five resolved scenarios of the experiment (module docstring)."""
    adaptive, _ = calibrated_scenario(scenario)
    baseline_link = LinkConfig.from_dict({"enabled": False})
    baseline = adaptive.replace(
        link=baseline_link,
        link_changes=(),
        controller=_baseline_controller(adaptive.controller),
        monitor=type(scenario.monitor)(),
    )
    advised = type(scenario.monitor).from_dict({**adaptive.monitor.to_dict(), "apply_advice": True})
    return {
        "adaptive": adaptive,
        "adaptive_advice": adaptive.replace(monitor=advised),
        "fixed": adaptive.replace(monitor=_watch_only(adaptive)),
        "worst_case": _worst(adaptive, truths),
        "baseline": baseline,
    }


def convergence_times(
    result: RolloutResult,
    scenario: Scenario,
    truths: Sequence[Calibration],
    field: str = "predicted_delta_p99",
) -> list[float]:
    """Per change: seconds until the estimate ``field`` is within 10 % for good (NaN: never)."""
    trace = result.extra["monitor"]["trace"]
    times = np.asarray(trace["time"], dtype=float)
    estimate = np.asarray(trace[field], dtype=float)
    valid = np.asarray(trace["valid"], dtype=bool)
    bounds = [change.at for change in scenario.link_changes] + [math.inf]
    found = []
    for index, change in enumerate(scenario.link_changes, start=1):
        truth = truths[index].delta_p99
        inside = (times >= change.at) & (times < bounds[index])
        good = valid & (np.abs(estimate - truth) <= TOLERANCE * truth)
        window = np.flatnonzero(inside)
        converged = math.nan
        for position in window:
            if np.all(good[position : window[-1] + 1]):
                converged = float(times[position] - change.at)
                break
        found.append(converged)
    return found


def _effect_error(result: RolloutResult, since: float) -> float:
    """P99 of |predicted effect time - arrival| of the plans sent from ``since`` [s] on
    (the wireless-aware controller's prediction error; NaN for the others)."""
    predicted = result.extra.get("effect_times")
    if predicted is None:
        return math.nan
    arrival = result.send_times + result.delays
    chosen = (result.send_times >= since) & result.delivered & np.isfinite(predicted)
    if not np.any(chosen):
        return math.nan
    return float(np.percentile(np.abs(np.asarray(predicted)[chosen] - arrival[chosen]), 99.0))


def _estimate_error(
    result: RolloutResult, scenario: Scenario, truths: Sequence[Calibration], since: float
) -> float:
    """Mean relative error of the TWT-structured delta_P99 after ``since`` [s] (last segment)."""
    trace = result.extra["monitor"]["trace"]
    times = np.asarray(trace["time"], dtype=float)
    estimate = np.asarray(trace["predicted_delta_p99"], dtype=float)
    truth = truths[-1].delta_p99
    chosen = times >= max(since, scenario.link_changes[-1].at)
    return float(np.nanmean(np.abs(estimate[chosen] - truth) / truth))


def _interval(values: Sequence[float]) -> tuple[float, float]:
    data = np.asarray(values, dtype=float)
    if data.size < 2:
        return float(data.mean()), math.nan
    return float(data.mean()), float(1.96 * data.std(ddof=1) / math.sqrt(data.size))


def run_switch(scenario: Scenario, rollouts: int, out: Path) -> dict[str, Any]:
    """Run the experiment, write ``switch.json`` and ``switch_estimate.png`` to ``out``."""
    truths = segment_truth(scenario)
    runs = conditions(scenario, truths)
    results: dict[str, list[RolloutResult]] = {}
    for name, condition in runs.items():
        controller = build_controller(condition)
        results[name] = [run_rollout(condition, r, controller) for r in range(rollouts)]
    summary: dict[str, Any] = {
        "scenario": scenario.name,
        "seed": scenario.seed,
        "rollouts": rollouts,
        "machine_note": "batch loop, fixed compute time: deterministic; timing not used",
        "truth": [
            {"from": 0.0 if i == 0 else scenario.link_changes[i - 1].at, **t.to_dict()}
            for i, t in enumerate(truths)
        ],
        "conditions": {},
    }
    base = results["baseline"]
    for name, rows in results.items():
        violation = [r.metrics.violation_rate for r in rows]
        rmse = [r.metrics.rmse for r in rows]
        entry: dict[str, Any] = {
            "violation_rate": _interval(violation),
            "rmse": _interval(rmse),
            "rmse_ratio_to_baseline": _interval(
                [r.metrics.rmse / b.metrics.rmse for r, b in zip(rows, base, strict=True)]
            ),
            "violation_minus_baseline": _interval(
                [
                    r.metrics.violation_rate - b.metrics.violation_rate
                    for r, b in zip(rows, base, strict=True)
                ]
            ),
        }
        first = scenario.link_changes[0].at
        late = [float(np.nanmean(r.delays[r.send_times >= first + 2.0])) for r in rows]
        entry["mean_delay_from_change_plus_2s"] = _interval(late)
        effect = [_effect_error(r, first + 2.0) for r in rows]
        if all(math.isfinite(e) for e in effect):
            entry["effect_error_p99_from_change_plus_2s"] = _interval(effect)
        if rows[0].extra.get("monitor"):
            entry["delta_p99_error_from_change_plus_2s"] = _interval(
                [_estimate_error(r, scenario, truths, first + 2.0) for r in rows]
            )
            entry["convergence_s"] = [convergence_times(r, runs[name], truths) for r in rows]
            entry["convergence_window_s"] = [
                convergence_times(r, runs[name], truths, "delta_p99") for r in rows
            ]
            entry["renegotiations"] = [r.extra["monitor"]["renegotiations"] for r in rows]
            entry["change_times"] = [r.extra["monitor"]["change_times"] for r in rows]
            entry["advice"] = rows[0].extra["monitor"]["advice"]
        summary["conditions"][name] = entry
    out.mkdir(parents=True, exist_ok=True)
    (out / "switch.json").write_text(json.dumps(summary, indent=2, default=str), encoding="utf-8")
    figure = out / "switch_estimate.png"
    estimate_figure(figure, results["adaptive"][0], runs["adaptive"], truths)
    summary["figure"] = str(figure)
    return summary


def estimate_figure(
    path: Path, result: RolloutResult, scenario: Scenario, truths: Sequence[Calibration]
) -> Path:
    """delta_P99 and d_bar: the monitor's estimates against the model's truth over time."""
    trace = result.extra["monitor"]["trace"]
    times = np.asarray(trace["time"], dtype=float)
    starts = [0.0] + [c.at for c in scenario.link_changes]
    ends = [*starts[1:], float(result.times[-1])]
    timed = bool(np.any(np.isfinite(np.asarray(trace.get("used_wake_interval", [math.nan])))))
    rows = 3 if timed else 2
    figure, axes_list = plt.subplots(rows, 1, figsize=(8.0, 3.0 * rows), sharex=True)
    upper, lower = axes_list[0], axes_list[1]
    ms = 1e3
    for start, end, truth in zip(starts, ends, truths, strict=True):
        upper.hlines(ms * truth.delta_p99, start, end, colors="k", linewidth=2.0)
        upper.fill_between(
            [start, end],
            ms * (1 - TOLERANCE) * truth.delta_p99,
            ms * (1 + TOLERANCE) * truth.delta_p99,
            color="0.85",
        )
        lower.hlines(ms * truth.nominal_delay, start, end, colors="k", linewidth=2.0)
    upper.plot(times, ms * np.asarray(trace["delta_p99"]), "C0", label="window estimate")
    upper.plot(times, ms * np.asarray(trace["predicted_delta_p99"]), "C1", label="TWT-structured")
    if not timed:
        used = ms * np.asarray(trace["used_delta_p99"])
        upper.plot(times, used, "C2--", label="used by the tube")
    upper.plot([], [], "k", linewidth=2.0, label="link model (truth), +-10 % band")
    upper.set_ylabel("delta_P99 [ms]")
    upper.legend(fontsize=7, loc="upper left")
    lower.plot(result.send_times, ms * result.delays, ".", color="0.6", ms=3, label="delays")
    lower.plot(times, ms * np.asarray(trace["d_bar"]), "C0", label="window d_bar")
    lower.plot(times, ms * np.asarray(trace["predicted_d_bar"]), "C1", label="predicted d_bar")
    lower.set_ylabel("delay [ms]")
    axes_list[-1].set_xlabel("time [s]")
    lower.legend(fontsize=7, loc="upper left")
    if timed:
        _timing_panel(axes_list[2], trace, starts, ends, truths)
    for start in starts[1:]:
        for axes in axes_list:
            axes.axvline(start, color="r", linestyle=":")
    upper.set_title(
        f"{scenario.name}: monitor ({scenario.monitor.source}) vs link model, rollout "
        f"{result.rollout}, seed {scenario.seed}",
        fontsize=10,
    )
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=130)
    plt.close(figure)
    return path


def _timing_panel(
    axes: Any,
    trace: dict[str, Any],
    starts: Sequence[float],
    ends: Sequence[float],
    truths: Sequence[Calibration],
) -> None:
    """The wireless-aware controller's timing: TWT interval and service spread in use."""
    ms = 1e3
    times = np.asarray(trace["time"], dtype=float)
    spread_axes = axes.twinx()
    for start, end, truth in zip(starts, ends, truths, strict=True):
        if truth.timing is not None:
            axes.hlines(ms * truth.timing.wake_interval, start, end, colors="k", linewidth=2.0)
            spread_axes.hlines(
                ms * truth.timing.service_spread, start, end, colors="0.5", linestyles=":"
            )
    axes.plot(times, ms * np.asarray(trace["twt_interval"]), "C1", label="fitted interval")
    axes.plot(times, ms * np.asarray(trace["used_wake_interval"]), "C2--", label="used interval")
    axes.plot([], [], "k", linewidth=2.0, label="configured interval (truth)")
    spread_axes.plot(
        times, ms * np.asarray(trace["used_service_spread"]), "C3", label="used service spread"
    )
    spread_axes.plot([], [], color="0.5", linestyle=":", label="calibrated spread (model)")
    axes.set_ylabel("TWT interval [ms]")
    spread_axes.set_ylabel("service spread [ms]")
    axes.legend(fontsize=7, loc="upper left")
    spread_axes.legend(fontsize=7, loc="lower right")


def main(argv: Sequence[str] | None = None) -> int:
    """Parse, run, print the numbers; bad input: one line, exit code 2."""
    parser = argparse.ArgumentParser(prog="switch", description=__doc__.splitlines()[0])
    parser.add_argument("scenario", help="scenario file or shipped name (with link_changes)")
    parser.add_argument("--rollouts", type=int, default=8)
    parser.add_argument("--out", type=Path, default=Path("results/switch"))
    args = parser.parse_args(argv)
    try:
        scenario = load_scenario(args.scenario)
        if not scenario.link_changes or not scenario.monitor.enabled:
            raise WifiNmpcError(f"{scenario.name}: needs link_changes and monitor.enabled")
        if args.rollouts < 1:
            raise WifiNmpcError(f"--rollouts: must be an integer in [1, inf), got {args.rollouts}")
        summary = run_switch(scenario, args.rollouts, args.out)
    except WifiNmpcError as error:
        print(f"switch: {error}", file=sys.stderr)
        return 2
    print(json.dumps({k: v for k, v in summary.items() if k != "truth"}, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
