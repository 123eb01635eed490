#!/usr/bin/env python3
"""Every controller result of this tree against a git revision's, bit for bit.

    python scripts/compare_controller.py [--before main] [--steps 200]

Runs the same closed loops twice, each in a fresh Python process: once on the
packages of ``--before`` (exported with ``git archive`` and put first on
``PYTHONPATH``) and once on this tree, records every field of every
:class:`~wifi_mpc_controller.controller.ControlResult` but ``solve_time`` (command,
flags, status, fallback, cost, predicted plan, margins, stamps) and, for the batch
rollouts, the plant's states; then compares them for exact equality (NaN equal to
NaN) and prints one line per loop: calls, identical or the first difference, and
the median solve time of each side (the two sides run one after the other: a
secondary figure on a shared machine).

The loops: the batch rollout 0 of each scenario in ``SCENARIOS`` (calibrated as
the experiments do: standard, delay-compensated, tube, wireless-aware at N = 10 and
20, moving discs), and on the reference closed loop: IPOPT, the hpipm QP at N = 10,
no reference detour (the stalled warm start is re-seeded), and a non-finite state in
the middle of the run (the brake, then a cold restart).

Exit code 0 when every loop is identical, 1 when one differs, 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import math
import os
import pickle
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from revision_compare import exactly_equal, revision_environment, run_worker

SCENARIOS = (
    "S1",
    "S2",
    "S3dc",
    "S3t",
    "S3w",
    "S3wa",
    "S3wq",
    "S4d",
    "stress/nmpc",
    "stress/wireless_aware",
)
Record = dict[str, Any]
Loop = tuple[list[Record], np.ndarray, dict[str, int]]  # calls, plant states, counters


def _recording(controller: Any, calls: list[Record]) -> None:
    """Wrap ``controller.solve`` to append every result's fields (but the time)."""
    solve = controller.solve

    def recorded(*args: Any, **kwargs: Any) -> Any:
        result = solve(*args, **kwargs)
        calls.append(
            {
                "u": np.array(result.u),
                "success": bool(result.success),
                "status": str(result.status),
                "fallback": str(result.fallback),
                "cost": float(result.cost),
                "predicted_states": np.array(result.predicted_states),
                "predicted_inputs": np.array(result.predicted_inputs),
                "margins": dict(result.margins),
                "plan_stamp": float(result.plan_stamp),
                "effect_time": float(result.effect_time),
                "solve_time": float(result.solve_time),
            }
        )
        return result

    controller.solve = recorded


def _counters(controller: Any) -> dict[str, int]:
    return {"reseeds": controller.reseeds, "reseeds_taken": controller.reseeds_taken}


def _rollout(name: str, steps: int) -> Loop:
    from wifi_nmpc_bringup.batch.loop import build_controller, run_rollout
    from wifi_nmpc_bringup.config.calibration import calibrated_scenario
    from wifi_nmpc_bringup.config.scenario import load_scenario

    scenario = load_scenario(name)
    scenario, _ = calibrated_scenario(scenario.replace(steps=min(steps, scenario.steps)))
    controller = build_controller(scenario)
    calls: list[Record] = []
    _recording(controller, calls)
    result = run_rollout(scenario, 0, controller)
    return calls, np.asarray(result.states), _counters(controller)


def _reference_loop(overrides: dict[str, object], steps: int, corrupt_at: int = -1) -> Loop:
    from wifi_mpc_controller.config import ControllerConfig
    from wifi_mpc_controller.controller import make_controller
    from wifi_nmpc_common.world.dynamics import integrate_arc
    from wifi_nmpc_common.world.world import World

    world = World()
    reference = world.reference
    config = ControllerConfig.from_dict(overrides)
    controller = make_controller(
        config, obstacles=world.obstacle_tuples(), robot_radius=world.robot_radius
    )
    calls: list[Record] = []
    _recording(controller, calls)
    state = reference.state(0.0)
    u_prev = np.zeros(2)
    states = [state]
    n = config.horizon
    for k in range(steps):
        times = (k + np.arange(n + 1, dtype=float)) * config.dt
        measured = np.full(3, np.nan) if k == corrupt_at else state
        result = controller.solve(
            measured, reference.states(times), reference.inputs(times[:n]), u_prev
        )
        state = np.asarray(integrate_arc(state, result.u[0], result.u[1], config.dt), dtype=float)
        u_prev = result.u
        states.append(state)
    return calls, np.array(states), _counters(controller)


def loops(steps: int) -> dict[str, Callable[[], Loop]]:
    """Every compared loop by name."""
    table: dict[str, Callable[[], Loop]] = {
        f"rollout {name}": (lambda name=name: _rollout(name, steps)) for name in SCENARIOS
    }
    table["reference ipopt"] = lambda: _reference_loop({"backend": "ipopt"}, min(steps, 60))
    table["reference rti hpipm N=10"] = lambda: _reference_loop({"rti_qp_solver": "hpipm"}, steps)
    table["reference rti no detour"] = lambda: _reference_loop({"reference_detour": False}, steps)
    table["reference rti non-finite state"] = lambda: _reference_loop({}, steps, steps // 2)
    return table


def dump(path: Path, steps: int) -> None:
    """Run every loop in this process and pickle the records to ``path``."""
    import wifi_mpc_controller

    out: dict[str, Any] = {"origin": str(Path(wifi_mpc_controller.__file__).resolve())}
    for name, run in loops(steps).items():
        out[name] = run()
    path.write_bytes(pickle.dumps(out))


def first_difference(before: Loop, now: Loop) -> str:
    """ "" when identical (but the times), else where they first differ."""
    calls_before, states_before, counters_before = before
    calls_now, states_now, counters_now = now
    if len(calls_before) != len(calls_now):
        return f"{len(calls_before)} calls before, {len(calls_now)} now"
    for index, (old, new) in enumerate(zip(calls_before, calls_now, strict=True)):
        for key in old:
            if key != "solve_time" and not exactly_equal(old[key], new[key]):
                return f"call {index}: {key} differs ({old[key]!r} -> {new[key]!r})"
    if not exactly_equal(states_before, states_now):
        return "plant states differ"
    if counters_before != counters_now:
        return f"counters differ ({counters_before} -> {counters_now})"
    return ""


def _run_worker(env: dict[str, str], path: Path, steps: int) -> dict[str, Any]:
    run_worker(__file__, ["--dump", str(path), "--steps", str(steps)], env)
    loaded: dict[str, Any] = pickle.loads(path.read_bytes())
    return loaded


def _median_ms(calls: list[Record]) -> float:
    return 1e3 * float(np.median([call["solve_time"] for call in calls])) if calls else math.nan


def main(argv: list[str] | None = None) -> int:
    """Parse the arguments, run both sides, print the comparison."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", default="main", help="git revision to compare with")
    parser.add_argument("--steps", type=int, default=200, help="steps per loop, >= 2")
    parser.add_argument("--dump", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.steps < 2:
        print("compare_controller: --steps must be an integer in [2, inf)", file=sys.stderr)
        return 2
    if args.dump:
        dump(Path(args.dump), args.steps)
        return 0
    with tempfile.TemporaryDirectory() as scratch:
        directory = Path(scratch)
        try:
            env_before = revision_environment(args.before, directory)
        except subprocess.CalledProcessError:
            print(
                f"compare_controller: --before {args.before}: not a git revision", file=sys.stderr
            )
            return 2
        start = time.perf_counter()
        before = _run_worker(env_before, directory / "before.pickle", args.steps)
        now = _run_worker(dict(os.environ), directory / "now.pickle", args.steps)
        wall = time.perf_counter() - start
    print(
        f"controller results, {args.before} ({before.pop('origin')}) against this tree "
        f"({now.pop('origin')}), {args.steps} steps per loop, {wall:.0f} s, load average "
        f"{os.getloadavg()[0]:.1f}"
    )
    print(
        f"{'loop':<34} {'calls':>6} {'re-seeds':>8} {'identical':>9} {'median ms before':>17} "
        f"{'now':>7}"
    )
    different = 0
    for name, result in now.items():
        difference = first_difference(before[name], result)
        different += bool(difference)
        print(
            f"{name:<34} {len(result[0]):>6d} {result[2]['reseeds']:>8d} "
            f"{'yes' if not difference else 'NO':>9} "
            f"{_median_ms(before[name][0]):>17.3f} {_median_ms(result[0]):>7.3f}"
            + (f"  {difference}" if difference else "")
        )
    total = sum(len(result[0]) for result in now.values())
    print(
        f"every result of {total} calls identical to {args.before}'s: "
        + ("yes" if not different else f"NO ({different} loops differ)")
    )
    return 1 if different else 0


if __name__ == "__main__":
    sys.exit(main())
