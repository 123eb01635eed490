#!/usr/bin/env python3
"""Every field of the batch rollouts of this tree against a git revision's, bit for bit.

    python scripts/compare_rollouts.py [--before 83816cd] [--rollouts 2] [--steps 0]
                                       [--scenarios S1 S2switch ...]

Runs the same batch rollouts twice, each in a fresh Python process: once on the
packages of ``--before`` (exported with ``git archive`` and put first on
``PYTHONPATH``, as ``scripts/compare_controller.py`` does) and once on this tree.
Each scenario of ``SCENARIOS`` is calibrated as the experiments do
(:func:`~wifi_nmpc_bringup.batch.residuals.batch_calibrated`); its rollouts run on
one controller and one set of contention tables (the sweep's cells), and, where the
link's outcomes can be run before the rollouts, also with them (the experiment
workers' path). Every field of every :class:`~wifi_nmpc_bringup.batch.loop.RolloutResult`
is recorded but the wall-clock ones (``solve_times``, ``loop_wall_time``,
``solver_call_time``, the metrics' solver-time figures): states, measurements,
commands, applied inputs, send times, delays, flags, fallbacks, margins, counters,
the metrics, and every ``extra`` entry (continuous-time safety, levels, odometry and
perception ages, the TWT phase, predictions). The sweep's per-rollout record
(:func:`~wifi_nmpc_bringup.experiments.cells.rollout_record`, the tables' rows) is
compared too. Exact equality (NaN equal to NaN).

Prints one line per scenario and exits 0 when everything is identical, 1 when a
field differs, 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from revision_compare import exactly_equal, revision_environment, run_worker

SCENARIOS = (
    "S1",
    "S2",
    "S3",
    "S4d",
    "S3w",
    "stress/baseline",
    "stress/nmpc",
    "stress/tube_paper",
    "stress/tube_state",
    "stress/wireless_aware",
)
TIMING = {"solve_times", "loop_wall_time", "solver_call_time"}
TIMING_METRICS = {"solver_median", "solver_p99", "solver_max"}
TIMING_RECORD = {"solve_time_total", "solver_p99", "loop_wall_time"}


def _fields(result: Any) -> dict[str, Any]:
    """Every reproducible field of a rollout result."""
    out: dict[str, Any] = {}
    for item in dataclasses.fields(result):
        if item.name in TIMING:
            continue
        value = getattr(result, item.name)
        if item.name == "metrics":
            value = {
                key: entry
                for key, entry in dataclasses.asdict(value).items()
                if key not in TIMING_METRICS and not key.startswith("solver")
            }
        out[item.name] = value
    return out


def _record(result: Any) -> dict[str, Any]:
    from wifi_nmpc_bringup.experiments.cells import rollout_record

    return {k: v for k, v in rollout_record(result).items() if k not in TIMING_RECORD}


def _scenario_runs(name: str, rollouts: int, steps: int) -> dict[str, Any]:
    from wifi6_link_emulator.streams import contention_tables
    from wifi_nmpc_bringup.batch import loop
    from wifi_nmpc_bringup.batch.residuals import batch_calibrated
    from wifi_nmpc_bringup.config.scenario import load_scenario

    scenario = load_scenario(name)
    if steps:
        scenario = scenario.replace(steps=min(steps, scenario.steps))
    contention = contention_tables(scenario.link, scenario.seed) if scenario.link.enabled else None
    scenario, _ = batch_calibrated(scenario, contention)
    controller = loop.build_controller(scenario)
    runs: dict[str, Any] = {}
    for rollout in range(rollouts):
        result = loop.run_rollout(scenario, rollout, controller, contention)
        runs[f"rollout {rollout}"] = (_fields(result), _record(result))
        if loop.precomputable_link(scenario) and contention is not None:
            outcomes = loop.rollout_link_outcomes(scenario, rollout, contention)
            again = loop.run_rollout(scenario, rollout, controller, link_outcomes=outcomes)
            runs[f"rollout {rollout} precomputed link"] = (_fields(again), _record(again))
    return runs


def dump(path: Path, rollouts: int, steps: int, scenarios: list[str]) -> None:
    """Run every scenario in this process and pickle the records to ``path``."""
    import wifi_nmpc_bringup

    out: dict[str, Any] = {"origin": str(Path(wifi_nmpc_bringup.__file__).resolve())}
    for name in scenarios:
        start = time.perf_counter()
        out[name] = (_scenario_runs(name, rollouts, steps), time.perf_counter() - start)
    path.write_bytes(pickle.dumps(out))


def first_difference(before: dict[str, Any], now: dict[str, Any]) -> str:
    """ "" when every run is identical, else the first field that differs."""
    if before.keys() != now.keys():
        return f"runs {sorted(before)} before, {sorted(now)} now"
    for run, (fields_before, record_before) in before.items():
        fields_now, record_now = now[run]
        for part, old, new in (
            ("", fields_before, fields_now),
            ("record.", record_before, record_now),
        ):
            if old.keys() != new.keys():
                return f"{run}: {part}fields {sorted(old)} -> {sorted(new)}"
            for key in old:
                if not exactly_equal(old[key], new[key]):
                    return f"{run}: {part}{key} differs"
    return ""


def _run_worker(
    env: dict[str, str], path: Path, rollouts: int, steps: int, scenarios: list[str]
) -> dict[str, Any]:
    arguments = ["--dump", str(path), "--rollouts", str(rollouts), "--steps", str(steps)]
    run_worker(__file__, [*arguments, "--scenarios", *scenarios], env)
    loaded: dict[str, Any] = pickle.loads(path.read_bytes())
    return loaded


def main(argv: list[str] | None = None) -> int:
    """Parse the arguments, run both sides, print the comparison."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", default="main", help="git revision to compare with")
    parser.add_argument("--rollouts", type=int, default=2, help="rollouts per scenario, >= 1")
    parser.add_argument("--steps", type=int, default=0, help="steps per rollout (0: the file's)")
    parser.add_argument(
        "--scenarios", nargs="+", default=list(SCENARIOS), help="shipped names or paths"
    )
    parser.add_argument("--dump", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.rollouts < 1 or args.steps < 0:
        print(
            "compare_rollouts: --rollouts must be in [1, inf), --steps in [0, inf)",
            file=sys.stderr,
        )
        return 2
    if args.dump:
        dump(Path(args.dump), args.rollouts, args.steps, args.scenarios)
        return 0
    with tempfile.TemporaryDirectory() as scratch:
        directory = Path(scratch)
        try:
            env_before = revision_environment(args.before, directory)
        except subprocess.CalledProcessError:
            print(f"compare_rollouts: --before {args.before}: not a git revision", file=sys.stderr)
            return 2
        start = time.perf_counter()
        sides = (args.rollouts, args.steps, args.scenarios)
        before = _run_worker(env_before, directory / "before.pickle", *sides)
        now = _run_worker(dict(os.environ), directory / "now.pickle", *sides)
        wall = time.perf_counter() - start
    print(
        f"batch rollouts, {args.before} ({before.pop('origin')}) against this tree "
        f"({now.pop('origin')}), {args.rollouts} rollouts per scenario, {wall:.0f} s, "
        f"load average {os.getloadavg()[0]:.1f}"
    )
    print(f"{'scenario':<24} {'runs':>5} {'identical':>9} {'s before':>9} {'s now':>7}")
    different = 0
    for name, (runs, seconds) in now.items():
        old_runs, old_seconds = before[name]
        difference = first_difference(old_runs, runs)
        different += bool(difference)
        print(
            f"{name:<24} {len(runs):>5d} {'yes' if not difference else 'NO':>9} "
            f"{old_seconds:>9.1f} {seconds:>7.1f}" + (f"  {difference}" if difference else "")
        )
    print(
        f"every field of every rollout identical to {args.before}'s: "
        + ("yes" if not different else f"NO ({different} scenarios differ)")
    )
    return 1 if different else 0


if __name__ == "__main__":
    sys.exit(main())
