#!/usr/bin/env python3
"""The main demo (``make demo``): S2 and S3 through the ROS 2 graph, recorded, reported.

For each scenario: the orchestrator runs the four processes (recorder, link
emulator, controller, plant) in simulated time (lockstep, faster than real
time) and records a rosbag2 MCAP bag; the bag analysis computes the batch
experiments' metrics and figures; the batch loop runs the same scenario with
the same seed (rollout 0) for comparison. The report goes to
``results/demo/report.md`` (metrics table, batch-vs-graph comparison, figure
and bag paths). Exit status 1 when a run failed or the graph and the batch
disagree beyond the tolerance (RMSE 10 %, violation rate 2 percentage points).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

from wifi_nmpc_bringup.bags.analysis import BagAnalysis, analyse_bag, draw_figures, metrics_table
from wifi_nmpc_bringup.batch.loop import RolloutResult, run_rollout
from wifi_nmpc_bringup.config.calibration import calibrated_scenario
from wifi_nmpc_bringup.config.scenario import load_scenario
from wifi_nmpc_bringup.graph.orchestrate import run_graph
from wifi_nmpc_common.errors import WifiNmpcError

SCENARIOS = ("S2", "S3")
RMSE_TOLERANCE = 0.10  # relative
VIOLATION_TOLERANCE = 0.02  # absolute (2 percentage points)
REPO_ROOT = Path(__file__).resolve().parents[1]


def comparison_rows(
    pairs: list[tuple[BagAnalysis, RolloutResult]],
) -> tuple[list[str], bool]:
    """Markdown rows of the batch-vs-graph comparison and whether all agree."""
    rows = [
        "| scenario | seed | RMSE batch [m] | RMSE graph [m] | rel. diff | violation batch [%] "
        "| violation graph [%] | diff [pp] | max state diff [m] | agree |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    agree_all = True
    for graph, batch in pairs:
        rmse_b, rmse_g = batch.metrics.rmse, graph.metrics.rmse
        rel = abs(rmse_g - rmse_b) / rmse_b if rmse_b > 0 else abs(rmse_g)
        vb, vg = batch.metrics.violation_rate, graph.metrics.violation_rate
        n = min(len(graph.states), len(batch.states) - 1)
        state_diff = float(abs(graph.states[:n, :2] - batch.states[1 : n + 1, :2]).max())
        agree = rel <= RMSE_TOLERANCE and abs(vg - vb) <= VIOLATION_TOLERANCE
        agree_all = agree_all and agree
        rows.append(
            f"| {graph.scenario} | {graph.seed} | {rmse_b:.4f} | {rmse_g:.4f} | "
            f"{100 * rel:.2f} % | {100 * vb:.1f} | {100 * vg:.1f} | {100 * (vg - vb):+.1f} | "
            f"{state_diff:.2e} | {'yes' if agree else 'NO'} |"
        )
    return rows, agree_all


def main(argv: list[str] | None = None) -> int:
    """Run the demo; return the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", type=Path, default=REPO_ROOT / "results" / "demo")
    parser.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    args = parser.parse_args(argv)
    output: Path = args.output
    domain_id = int(os.environ.get("ROS_DOMAIN_ID", str(100 + os.getpid() % 100)))
    started = time.monotonic()
    pairs: list[tuple[BagAnalysis, RolloutResult]] = []
    walls: dict[str, float] = {}
    try:
        for name in args.scenarios:
            result = run_graph(name, output / "graph", "sim", domain_id=domain_id)
            if not result.success:
                print(f"demo: {name} failed: {result.failed}; logs in {result.run.directory}")
                return 1
            walls[name] = result.wall_time
            graph = analyse_bag(result.bag_path)
            print(f"demo: {graph.one_line()} (wall {result.wall_time:.1f} s)")
            scenario, _ = calibrated_scenario(load_scenario(name))
            batch = run_rollout(scenario, 0)
            pairs.append((graph, batch))
    except WifiNmpcError as error:
        print(f"demo: {error}", file=sys.stderr)
        return 1
    analyses = [graph for graph, _ in pairs]
    figure_paths = draw_figures(analyses, output / "figures", load_scenario(args.scenarios[0]))
    rows, agree = comparison_rows(pairs)
    lines = [
        "# wifi-nmpc demo: S2 and S3 through the ROS 2 graph",
        "",
        f"Generated {datetime.now(UTC).strftime('%Y-%m-%d %H:%M UTC')} by `make demo` "
        f"(`scripts/demo.py`), total {time.monotonic() - started:.0f} s wall.",
        "",
        "Each scenario ran as four processes (recorder, link emulator, controller, plant) in "
        "simulated time: the plant owns `/clock` and advances it in lockstep with the "
        "controller and the link (docs/graph.md). Metrics come from the recorded bags with "
        "the batch experiments' functions (samples t_1 .. t_steps).",
        "",
        "## Metrics from the bags",
        "",
        metrics_table(analyses),
        "",
        "Solver times are wall times measured inside the controller node; "
        "delays are the emulator's per-packet records on `/wifi/latency`.",
        "",
        "## Batch loop vs graph (same scenario, same seed, rollout 0)",
        "",
        *rows,
        "",
        f"Tolerance: RMSE within {100 * RMSE_TOLERANCE:.0f} %, violation rate within "
        f"{100 * VIOLATION_TOLERANCE:.0f} percentage points: "
        f"{'met' if agree else 'NOT met'}.",
        "",
        "## Recorded delays against the latency model",
        "",
        "| scenario | packets | max abs(recorded - model) [s] | drop mismatches | "
        "recorded mean / P99 [ms] | model mean / P99 [ms] | model at the run's send phase [ms] |",
        "|---|---|---|---|---|---|---|",
    ]
    for graph in analyses:
        check = graph.model_check
        if check is None:
            continue
        model = check.model_statistics
        lines.append(
            f"| {graph.scenario} | {check.packets} | {check.max_abs_diff:.3g} | "
            f"{check.drop_mismatches} | {1e3 * graph.latency.mean:.3f} / "
            f"{1e3 * graph.latency.p99:.3f} | {1e3 * model.mean:.3f} / {1e3 * model.p99:.3f} | "
            f"{1e3 * check.model_statistics_at_phase.mean:.3f} / "
            f"{1e3 * check.model_statistics_at_phase.p99:.3f} (phase {1e3 * check.phase:.1f}) |"
        )
    lines += [
        "",
        "The model columns are the link model's own calibration (2000 packets) on the "
        "batch loop's control timeline and sent at the run's own phase within h; "
        "the first column feeds the recorded arrival times to a fresh scheduler on the "
        "run's random stream (0 = the emulator applied exactly the model's delays).",
        "",
        "## Figures",
        "",
        *[
            f"- `{path.relative_to(output) if path.is_relative_to(output) else path}`"
            for path in figure_paths
        ],
        "",
        "## Bags",
        "",
        *[f"- {g.scenario}: `{g.path}` (wall time {walls[g.scenario]:.1f} s)" for g in analyses],
        "",
        "Analyse again with `analyse <bag> ... --figures <dir>`; replay with `replay <bag>`.",
        "",
    ]
    output.mkdir(parents=True, exist_ok=True)
    report = output / "report.md"
    report.write_text("\n".join(lines))
    print("\n".join(rows))
    print(f"demo: report written to {report}")
    return 0 if agree else 1


if __name__ == "__main__":
    sys.exit(main())
