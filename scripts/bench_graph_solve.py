#!/usr/bin/env python3
"""The controller's solve inside the graph against the same controller standalone, and why.

    python scripts/bench_graph_solve.py [--scenario S2] [--duration 20] [--quick]
    python scripts/bench_graph_solve.py --cpu-placement auto   # + the graph runs placed

Runs, in one run: ``orchestrate SCENARIO --time-mode sim`` in four processes and
with ``--one-process``, then in this process the batch loop of the same scenario
and rollout (the same controller config on the same states, graph == batch) back
to back, and paced (sleeping the graph's median wall time between two solves
before each one: the graph's idle-then-solve rhythm without its other processes).

Every ``Controller.solve`` of every one of them is probed the same way (in the
graph's processes through a ``sitecustomize`` on ``PYTHONPATH`` that wraps it when
``WIFI_NMPC_SOLVE_PROBE`` names a directory): its ``solve_time`` (the figure the
status carries; the bag's are checked against it), its thread CPU time, the garbage
collections inside it, its voluntary (waits: the GIL, a lock) and involuntary
(preemption) context switches, and the idle wall time since the previous solve.
Printed per run: median and P99 of the solve time and of its CPU time, the share of
solves that were preempted, that waited, that ran a collection; then the graph /
standalone ratios of the median and the P99 (target <= 1.2 each) and the
CPU-time ratios (cold caches show there; preemption and waits show only in the wall
time). The machine is shared: read the ratios, and the load average printed.

With ``--cpu-placement SPEC`` (``orchestrate --cpu-placement``), the four-process and
one-process graphs also run placed, after the unplaced ones, in the same run. Each
graph run's ratios are printed against both references, each against the 1.2
target: the back-to-back loop (the issue's headline) and the paced loop.

Last, the compiled RTI tick alone (one call of the compiled Function on a fixed input,
no Python around it) after idles of 0, 0.5, 3 and 20 ms slept and 3 ms spun: what an
idle costs a computation whose code and data do not change (on this VM ~3x after 3 ms).
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

PROBE_ENV = "WIFI_NMPC_SOLVE_PROBE"
SOLVE_RATIO_TARGET = 1.2  # graph / standalone, median and P99
COLUMNS = ("solve", "wall", "cpu", "gc", "gc_ns", "involuntary", "voluntary", "gap")

# The probe (written to a temporary directory put first on PYTHONPATH): it wraps
# Controller.solve when wifi_mpc_controller.controller is imported and appends one
# line per call, written after the call, to <probe dir>/<program>.<pid>.txt.
SITECUSTOMIZE = """
import os

if os.environ.get("WIFI_NMPC_SOLVE_PROBE"):
    import gc
    import importlib.abc
    import importlib.util
    import resource
    import sys
    import time

    def _patch(module):
        directory = os.environ["WIFI_NMPC_SOLVE_PROBE"]
        solve = module.Controller.solve
        state = {"inside": False, "count": 0, "ns": 0, "start": 0, "last": 0}
        program = os.path.basename(sys.argv[0] if sys.argv and sys.argv[0] else "python")
        out = open(os.path.join(directory, f"{program}.{os.getpid()}.txt"), "a", buffering=1)

        def collected(phase, info):
            if state["inside"]:
                if phase == "start":
                    state["start"] = time.perf_counter_ns()
                else:
                    state["count"] += 1
                    state["ns"] += time.perf_counter_ns() - state["start"]

        gc.callbacks.append(collected)
        usage = resource.getrusage
        thread = resource.RUSAGE_THREAD

        def probed(self, *args, **kwargs):
            before = usage(thread)
            state["inside"], state["count"], state["ns"] = True, 0, 0
            cpu0, wall0 = time.thread_time_ns(), time.perf_counter_ns()
            result = solve(self, *args, **kwargs)
            wall1, cpu1 = time.perf_counter_ns(), time.thread_time_ns()
            state["inside"] = False
            after = usage(thread)
            gap = wall0 - state["last"] if state["last"] else -1
            state["last"] = wall1
            out.write(
                f"{result.solve_time!r} {wall1 - wall0} {cpu1 - cpu0} {state['count']} "
                f"{state['ns']} {after.ru_nivcsw - before.ru_nivcsw} "
                f"{after.ru_nvcsw - before.ru_nvcsw} {gap}\\n"
            )
            return result

        probed.probed = True
        module.Controller.solve = probed

    class _Finder(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path, target=None):
            if name != "wifi_mpc_controller.controller":
                return None
            sys.meta_path.remove(self)
            spec = importlib.util.find_spec(name)
            run = spec.loader.exec_module

            def exec_module(module):
                run(module)
                _patch(module)

            spec.loader.exec_module = exec_module
            return spec

    sys.meta_path.insert(0, _Finder())
"""


def _read_probe(directory: Path, pattern: str = "*.txt") -> np.ndarray:
    """The probed calls (rows: COLUMNS; times [s], counts) of the processes in ``directory``
    whose file matches ``pattern``."""
    rows = []
    for path in sorted(directory.glob(pattern)):
        for line in path.read_text().splitlines():
            values = [float(v) for v in line.split()]
            if len(values) == len(COLUMNS):
                rows.append(values)
    table = np.array(rows, dtype=float).reshape(-1, len(COLUMNS))
    for column in ("wall", "cpu", "gc_ns", "gap"):
        index = COLUMNS.index(column)
        table[:, index] = np.where(table[:, index] >= 0, table[:, index] * 1e-9, np.nan)
    return table


def run_graph(
    scenario: str, duration: float, scratch: Path, one_process: bool, placement: str = "off"
) -> dict[str, Any]:
    """One ``orchestrate`` run with the probe; its probed calls and the bag's solve times."""
    from wifi_nmpc_bringup.bags.analysis import analyse_bag

    label = ("one" if one_process else "four") + ("" if placement == "off" else "_placed")
    program = "graph_nodes" if one_process else "controller_node"
    probe_dir = scratch / f"probe_{label}"
    probe_dir.mkdir()
    env = dict(os.environ)
    env[PROBE_ENV] = str(probe_dir)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(scratch), env.get("PYTHONPATH", "")]))
    command = [
        sys.executable,
        "-m",
        "wifi_nmpc_bringup.graph.orchestrate",
        scenario,
        "--time-mode",
        "sim",
        "--duration",
        f"{duration:g}",
        "--output",
        str(scratch / f"runs_{label}"),
        *(["--one-process"] if one_process else []),
        *(["--cpu-placement", placement] if placement != "off" else []),
    ]
    load = os.getloadavg()[0]
    completed = subprocess.run(
        command,
        env=env,
        capture_output=True,
        text=True,
        timeout=120 + 30 * duration,
        check=False,
    )
    text = completed.stdout + completed.stderr
    bag = re.search(r"^bag: (\S+)", text, re.MULTILINE)
    if completed.returncode != 0 or bag is None:
        raise SystemExit(f"bench_graph_solve: orchestrate failed:\n{text[-3000:]}")
    analysis = analyse_bag(Path(bag.group(1)))
    return {
        "probe": _read_probe(probe_dir, f"{program}.*.txt"),
        "status": np.asarray(analysis.solve_times, dtype=float),
        "load": (load, os.getloadavg()[0]),
    }


def run_standalone(
    scenario_name: str, duration: float, probe_dir: Path, pause: float
) -> tuple[np.ndarray, Any]:
    """The batch loop of the same scenario and rollout in this process, probed (``pause`` [s]
    slept before each solve, outside it; 0: back to back); and its controller."""
    import importlib

    from wifi_nmpc_bringup.batch.loop import build_controller, run_rollout
    from wifi_nmpc_bringup.config.calibration import calibrated_scenario
    from wifi_nmpc_bringup.config.scenario import load_scenario

    probe = importlib.import_module("sitecustomize")  # the probe, from the scratch directory
    module = importlib.import_module("wifi_mpc_controller.controller")
    if not getattr(module.Controller.solve, "probed", False):  # imported before the probe
        probe._patch(module)
    done = len(_read_probe(probe_dir))
    scenario = load_scenario(scenario_name)
    steps = round(duration / scenario.dt)
    calibrated, _ = calibrated_scenario(scenario.replace(steps=steps))
    controller = build_controller(calibrated)
    if pause > 0.0:
        solve = controller.solve

        def paced(*args: Any, **kwargs: Any) -> Any:
            time.sleep(pause)
            return solve(*args, **kwargs)

        controller.solve = paced  # type: ignore[method-assign]
    run_rollout(calibrated, 0, controller)
    return _read_probe(probe_dir)[done:], controller


TICK_IDLES = ((0.0, False), (0.0005, False), (0.003, False), (0.003, True), (0.02, False))
"""(idle [s], spun) before each call of the compiled tick alone (:func:`tick_after_idle`)."""


def tick_after_idle(controller: Any, calls: int) -> list[tuple[float, bool, float]]:
    """The RTI tick alone (one call of the compiled Function on the last packed input of
    ``controller``'s backend: no Python around it) after each idle of :data:`TICK_IDLES`,
    slept or spun: (idle [s], spun, median wall time [s]). What an idle costs the code
    and data of a computation that does not change."""
    backend = controller.backend
    if not hasattr(backend, "tick"):  # not the RTI backend
        return []
    packed = backend._packed.copy()  # the last tick's input (a benchmark may look inside)
    results = []
    for idle, spun in TICK_IDLES:
        times = []
        for _ in range(calls if idle < 0.01 else max(calls // 4, 5)):
            end = time.perf_counter() + idle
            while spun and time.perf_counter() < end:
                pass
            if idle > 0.0 and not spun:
                time.sleep(idle)
            start = time.perf_counter()
            backend.tick(packed)
            times.append(time.perf_counter() - start)
        results.append((idle, spun, float(np.median(times))))
    return results


def _figures(table: np.ndarray) -> dict[str, float]:
    column = {name: table[:, i] for i, name in enumerate(COLUMNS)}
    solve, cpu = column["solve"], column["cpu"]
    return {
        "calls": float(len(solve)),
        "median": float(np.median(solve)),
        "p99": float(np.percentile(solve, 99)),
        "cpu_median": float(np.median(cpu)),
        "cpu_p99": float(np.percentile(cpu, 99)),
        "preempted": float(np.mean(column["involuntary"] > 0)),
        "waited": float(np.mean(column["voluntary"] > 0)),
        "collected": float(np.mean(column["gc"] > 0)),
        "gc_ms": float(1e3 * np.sum(column["gc_ns"])),
        "gap": float(np.nanmedian(column["gap"])) if np.isfinite(column["gap"]).any() else 0.0,
        "wall_minus_cpu_p99": float(np.percentile(solve - cpu, 99)),
    }


def _row(label: str, f: dict[str, float]) -> str:
    return (
        f"{label:<22} {f['calls']:>5.0f} {1e3 * f['median']:>8.3f} {1e3 * f['p99']:>8.3f} "
        f"{1e3 * f['cpu_median']:>8.3f} {1e3 * f['cpu_p99']:>8.3f} "
        f"{1e3 * f['wall_minus_cpu_p99']:>9.3f} {100 * f['preempted']:>6.1f} "
        f"{100 * f['waited']:>6.1f} {100 * f['collected']:>5.1f} {f['gc_ms']:>7.2f} "
        f"{1e3 * f['gap']:>8.2f}"
    )


def _mark(ok: bool) -> str:
    return "meets" if ok else "MISSES"


def main(argv: list[str] | None = None) -> int:
    """Parse the command line, run everything, print the table and the ratios."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="S2", help="scenario file or shipped name")
    parser.add_argument("--duration", type=float, default=20.0, help="robot time [s], > 0")
    parser.add_argument("--quick", action="store_true", help="2 s of robot time")
    parser.add_argument(
        "--cpu-placement",
        default="off",
        metavar="SPEC",
        help="also run both graphs with orchestrate --cpu-placement SPEC (auto, 1:0)",
    )
    args = parser.parse_args(argv)
    duration = 2.0 if args.quick else args.duration
    if not duration > 0.0:
        print("bench_graph_solve: --duration must be in (0, inf) [s]", file=sys.stderr)
        return 2
    from wifi_nmpc_bringup.graph.placement import parse_placement
    from wifi_nmpc_common.errors import ConfigError

    try:
        placement = parse_placement(args.cpu_placement, field="--cpu-placement")
    except ConfigError as error:
        print(f"bench_graph_solve: {error}", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="bench_graph_solve_") as name:
        scratch = Path(name)
        (scratch / "sitecustomize.py").write_text(SITECUSTOMIZE)
        graphs = {
            "graph, four processes": run_graph(args.scenario, duration, scratch, False),
            "graph, one process": run_graph(args.scenario, duration, scratch, True),
        }
        if placement is not None:
            spec = placement.spec()
            graphs[f"four processes, {spec}"] = run_graph(
                args.scenario, duration, scratch, False, spec
            )
            graphs[f"one process, {spec}"] = run_graph(args.scenario, duration, scratch, True, spec)
        sys.path.insert(0, str(scratch))
        probe_dir = scratch / "probe_standalone"
        probe_dir.mkdir()
        os.environ[PROBE_ENV] = str(probe_dir)
        alone, controller = run_standalone(args.scenario, duration, probe_dir, 0.0)
        gaps = graphs["graph, four processes"]["probe"][:, COLUMNS.index("gap")]
        paced, _ = run_standalone(args.scenario, duration, probe_dir, float(np.nanmedian(gaps)))
        ticks = tick_after_idle(controller, 40 if args.quick else 400)
    tables = {label: run["probe"] for label, run in graphs.items()}
    tables["standalone, back to back"] = alone
    tables["standalone, paced"] = paced
    figures = {label: _figures(table) for label, table in tables.items()}
    loads = ", ".join(f"{run['load'][0]:.1f} -> {run['load'][1]:.1f}" for run in graphs.values())
    print(
        f"scenario {args.scenario}, {duration:g} s robot time, simulated time; load average "
        f"during the graph runs {loads}, after {os.getloadavg()[0]:.1f} (shared machine)"
    )
    print(
        f"{'run':<22} {'calls':>5} {'med ms':>8} {'P99 ms':>8} {'CPU med':>8} {'CPU P99':>8} "
        f"{'wall-CPU':>9} {'preem%':>6} {'wait%':>6} {'gc%':>5} {'gc ms':>7} {'gap ms':>8}"
    )
    for label, f in figures.items():
        print(_row(label, f))
    for label, run in graphs.items():
        probe_solve = run["probe"][:, 0]
        same = len(run["status"]) == len(probe_solve) and np.allclose(
            np.sort(run["status"]), np.sort(probe_solve), rtol=1e-6, atol=1e-9
        )
        print(
            f"{label}: /controller/status solve_time in the bag {len(run['status'])} ticks, "
            f"median {1e3 * float(np.median(run['status'])):.3f} ms; the probe's values: "
            + ("equal" if same else "DIFFER")
        )
    references = {"standalone": "standalone, back to back", "paced": "standalone, paced"}
    for label in graphs:
        f = figures[label]
        for name, reference in references.items():
            base = figures[reference]
            ratios = [f["median"] / base["median"], f["p99"] / base["p99"]]
            cpu = [f["cpu_median"] / base["cpu_median"], f["cpu_p99"] / base["cpu_p99"]]
            headline = "target" if name == "standalone" else "        against the paced loop"
            print(
                f"{headline}, {label} / {name}: median {ratios[0]:.2f}, P99 {ratios[1]:.2f} "
                f"(<= {SOLVE_RATIO_TARGET:g}: {_mark(max(ratios) <= SOLVE_RATIO_TARGET)}); "
                f"CPU time median {cpu[0]:.2f}, P99 {cpu[1]:.2f}"
            )
    if ticks:
        hot = ticks[0][2]
        print(
            "the compiled RTI tick alone (same input, no Python around it), median after an "
            "idle of: "
            + "; ".join(
                f"{1e3 * idle:g} ms {'spun' if spun else 'slept'} {1e6 * t:.1f} us ({t / hot:.2f}x)"
                for idle, spun, t in ticks
            )
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
