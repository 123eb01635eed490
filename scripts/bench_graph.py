#!/usr/bin/env python3
"""The simulated-time graph against the batch loop, same run (``make bench``).

Runs ``orchestrate <scenario> --time-mode sim`` (the console script, a child
process, as a user starts it), samples the CPU time of orchestrate and of each
node process from ``/proc`` every 0.25 s while the robot runs, then, in this
process right after, the batch loop of the same scenario and rollout (the same
controller on the same states: graph == batch). Prints:

* the controller's solve time inside the graph (``solve_time`` of
  ``/controller/status``, read from the bag) against the same calls in the
  batch loop (standalone, back to back): median and P99 of each and the ratios
  graph / standalone; target: both ratios <= 1.2. Also the batch loop paced
  (sleeping the graph's mean wall time per tick before each solve): the same
  idle-then-solve rhythm without the graph's other processes;
* robot time / wall time of the graph (wall time from the plant's start, t0,
  to its finish, from its log lines); target >= 10x. Also with discovery:
  orchestrate's wall time, from the plant's launch;
* graph == batch: largest |state difference| between the bag and the batch loop
  (target < 1e-6 m, as tests/graph asserts);
* each process's CPU share of one core while the robot runs [%];
* the load average before and after (the machine is shared).

    python scripts/bench_graph.py                      # S2, 20 s of robot time
    python scripts/bench_graph.py --quick              # S2, 2 s (the test suite's mode)
    python scripts/bench_graph.py --scenario S3 --duration 5
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from wifi_nmpc_bringup.bags.analysis import analyse_bag
from wifi_nmpc_bringup.batch.loop import build_controller, run_rollout
from wifi_nmpc_bringup.config.calibration import calibrated_scenario
from wifi_nmpc_bringup.config.scenario import load_scenario

SPEED_TARGET = 10.0  # [-] robot time / wall time
SOLVE_RATIO_TARGET = 1.2  # [-] graph / standalone, median and P99
EXACT_TARGET = 1e-6  # [m]
NODES = ("recorder_node", "link_emulator_node", "controller_node", "plant_node", "graph_nodes")
MODES = {"separate": "separate processes", "one": "one process (orchestrate --one-process)"}
_TICK = os.sysconf("SC_CLK_TCK")


@dataclass
class CpuSampler:
    """CPU seconds of a process tree, sampled from /proc while a flag is set."""

    root: int
    period: float = 0.25
    # name -> (first cpu [s], first wall [s], last cpu [s], last wall [s])
    figures: dict[str, tuple[float, float, float, float]] = field(default_factory=dict)
    active: threading.Event = field(default_factory=threading.Event)
    done: threading.Event = field(default_factory=threading.Event)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def _tree(self) -> dict[int, tuple[int, str, float]]:
        """pid -> (ppid, name, cpu seconds) of every process."""
        table: dict[int, tuple[int, str, float]] = {}
        for entry in os.listdir("/proc"):
            if not entry.isdigit():
                continue
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
                cmdline = Path(f"/proc/{entry}/cmdline").read_bytes().split(b"\0")
            except OSError:
                continue
            rest = stat[stat.rindex(")") + 2 :].split()
            cpu = (int(rest[11]) + int(rest[12])) / _TICK  # utime + stime
            words = [w.decode(errors="replace") for w in cmdline[:3]]
            name = next((n for n in NODES for w in words if w.endswith(n)), "")
            table[int(entry)] = (int(rest[1]), name, cpu)
        return table

    def sample(self) -> None:
        """One sample now (also taken at the window's edges: a short run gets two)."""
        with self.lock:
            self._sample()

    def _sample(self) -> None:
        table = self._tree()
        now = time.monotonic()
        members = {self.root}
        grew = True
        while grew:
            grew = False
            for pid, (ppid, _name, _cpu) in table.items():
                if ppid in members and pid not in members:
                    members.add(pid)
                    grew = True
        totals: dict[str, float] = {}
        for pid in members:
            if pid not in table:
                continue
            _ppid, name, cpu = table[pid]
            key = "orchestrate" if pid == self.root else (name or "other")
            totals[key] = totals.get(key, 0.0) + cpu
        for key, cpu in totals.items():
            first = self.figures.get(key)
            if first is None:
                self.figures[key] = (cpu, now, cpu, now)
            else:
                self.figures[key] = (first[0], first[1], cpu, now)

    def run(self) -> None:
        """Sample while ``active`` is set, until ``done``."""
        while not self.done.is_set():
            if self.active.is_set():
                self.sample()
            time.sleep(self.period)

    def shares(self) -> dict[str, float]:
        """CPU share of one core [%] of each process over the sampled window."""
        return {
            key: 100.0 * (cpu1 - cpu0) / (wall1 - wall0)
            for key, (cpu0, wall0, cpu1, wall1) in self.figures.items()
            if wall1 > wall0
        }


@dataclass
class GraphFigures:
    """What one benchmark run measured."""

    robot_time: float  # [s]
    wall_time: float  # [s] orchestrate's: from the plant's launch (discovery included)
    run_wall: float  # [s] from the plant's start (t0) to its finish
    graph_solve: np.ndarray  # [s]
    batch_solve: np.ndarray  # [s]
    paced_solve: np.ndarray  # [s] the batch loop, sleeping the graph's wall time per tick
    state_diff: float  # [m]
    cpu: dict[str, float]  # [%]
    load: tuple[float, float]  # 1-min load average before, after
    waits: str  # the plant's "waits per tick [ms]: ..." (where the wall time goes)
    bag_states: int = 0  # tick states in the bag (a recorder that lost messages: fewer)
    steps: int = 0  # ticks of the run

    @property
    def speed(self) -> float:
        """Robot time / wall time of the run (start to finish) [-]."""
        return self.robot_time / self.run_wall

    def solve_figures(self) -> dict[str, tuple[float, float, float]]:
        """'median' / 'P99': (graph, standalone back to back, standalone paced) [s]."""
        arrays = (self.graph_solve, self.batch_solve, self.paced_solve)
        g, b, p = (a[np.isfinite(a)] for a in arrays)
        return {
            "median": (float(np.median(g)), float(np.median(b)), float(np.median(p))),
            "P99": tuple(float(np.percentile(a, 99)) for a in (g, b, p)),  # type: ignore[dict-item]
        }


def _mark(ok: bool) -> str:
    return "meets" if ok else "MISSES"


def run_once(
    scenario_name: str, duration: float, output: Path, timeout: float, one_process: bool = False
) -> GraphFigures:
    """One graph run and the batch loop after it (see the module docstring)."""
    load_before = os.getloadavg()[0]
    command = [
        sys.executable,
        "-m",
        "wifi_nmpc_bringup.graph.orchestrate",
        scenario_name,
        "--time-mode",
        "sim",
        "--duration",
        f"{duration:g}",
        "--output",
        str(output),
        *(["--one-process"] if one_process else []),
    ]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    sampler = CpuSampler(process.pid)
    thread = threading.Thread(target=sampler.run, daemon=True)
    thread.start()
    lines: list[str] = []
    plant_log: Path | None = None
    assert process.stdout is not None
    for line in process.stdout:
        lines.append(line.rstrip())
        found = re.search(r"run directory (\S+)", line)
        if found:
            name = "nodes" if one_process else "plant"
            plant_log = Path(found.group(1)) / "logs" / f"{name}.log"
        if re.search(r"\] (plant|nodes) up", line) and plant_log is not None:
            _watch_start(plant_log, sampler, process)
    code = process.wait(timeout=timeout)
    sampler.done.set()
    thread.join()
    text = "\n".join(lines)
    bag = re.search(r"^bag: (\S+)", text, re.MULTILINE)
    wall = re.search(r"\(wall ([0-9.]+) s\)", text)
    if code != 0 or bag is None or wall is None:
        raise SystemExit(f"bench_graph: orchestrate failed (exit {code}):\n{text[-3000:]}")
    assert plant_log is not None
    plant_text = plant_log.read_text(errors="replace")
    run_wall = _run_wall(plant_text)
    waits = re.search(r"waits per tick \[ms\]: .*$", plant_text, re.MULTILINE)
    analysis = analyse_bag(Path(bag.group(1)))
    scenario = load_scenario(scenario_name)
    steps = round(duration / scenario.dt)
    calibrated, _ = calibrated_scenario(scenario.replace(steps=steps))
    batch = run_rollout(calibrated, 0)
    pacer = PacedController(build_controller(calibrated), run_wall / steps)
    paced = run_rollout(calibrated, 0, pacer)  # type: ignore[arg-type]
    count = min(len(analysis.states), len(batch.states) - 1)
    diff = float(np.max(np.abs(analysis.states[:count] - batch.states[1 : count + 1])))
    return GraphFigures(
        robot_time=duration,
        wall_time=float(wall.group(1)),
        run_wall=run_wall,
        graph_solve=np.asarray(analysis.solve_times, dtype=float),
        batch_solve=np.asarray(batch.solve_times, dtype=float),
        paced_solve=np.asarray(paced.solve_times, dtype=float),
        state_diff=diff,
        cpu=sampler.shares(),
        load=(load_before, os.getloadavg()[0]),
        waits=waits.group(0) if waits else "waits per tick [ms]: (not in the log)",
        bag_states=len(analysis.states),
        steps=steps,
    )


class PacedController:
    """A controller that sleeps ``pause`` [s] before each solve (outside its timed call).

    The batch loop at the graph's pace: the solver then runs after an idle period,
    as in the graph, but without the graph's other processes.
    """

    def __init__(self, inner: Any, pause: float) -> None:
        self.inner, self.pause = inner, pause

    def solve(self, *args: Any, **kwargs: Any) -> Any:
        """Sleep, then the inner controller's solve."""
        time.sleep(self.pause)
        return self.inner.solve(*args, **kwargs)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


def _run_wall(plant_log: str) -> float:
    """Wall time [s] between the plant's ``started`` and ``finished`` log lines."""
    stamps = {}
    for line in plant_log.splitlines():
        found = re.match(r"\[INFO\] \[([0-9.]+)\] \[plant\]: (started|finished)", line)
        if found:
            stamps[found.group(2)] = float(found.group(1))
    if len(stamps) != 2:
        raise SystemExit(f"bench_graph: no start/finish lines in the plant's log:\n{plant_log}")
    return stamps["finished"] - stamps["started"]


def _watch_start(plant_log: Path, sampler: CpuSampler, process: subprocess.Popen[str]) -> None:
    """Sample from the plant's start to its finish (a thread: stdout keeps flowing)."""

    def watch() -> None:
        while process.poll() is None:
            text = plant_log.read_text(errors="replace") if plant_log.exists() else ""
            if "finished at plant time" in text:
                sampler.sample()  # the window ends with the robot's run
                sampler.active.clear()
                return
            if "started: t0" in text and not sampler.active.is_set():
                sampler.sample()  # and starts with it, whatever the sampling period
                sampler.active.set()
            time.sleep(0.05)

    threading.Thread(target=watch, daemon=True).start()


def report(figures: GraphFigures, label: str) -> str:
    """The printed table of one run: each figure against its target, ratios from this run."""
    rows = [f"[{label}] load average {figures.load[0]:.2f} -> {figures.load[1]:.2f}"]
    for name, (graph, alone, paced) in figures.solve_figures().items():
        ratio = graph / alone
        rows.append(
            f"solve {name:6s}: graph {graph * 1e3:7.3f} ms, standalone {alone * 1e3:7.3f} ms, "
            f"ratio {ratio:5.2f} (target <= {SOLVE_RATIO_TARGET:g}: {_mark(ratio <= 1.2)}); "
            f"standalone paced {paced * 1e3:7.3f} ms, graph / paced {graph / paced:5.2f}"
        )
    rows.append(
        f"speed       : {figures.robot_time:g} s robot time in {figures.run_wall:.2f} s wall "
        f"(start to finish), {figures.speed:.2f}x real time (target >= {SPEED_TARGET:g}x: "
        f"{_mark(figures.speed >= SPEED_TARGET)}); with discovery (orchestrate's wall) "
        f"{figures.wall_time:.2f} s, {figures.robot_time / figures.wall_time:.2f}x"
    )
    complete = figures.bag_states >= figures.steps
    rows.append(
        f"graph==batch: max |state diff| {figures.state_diff:.2e} m (target < {EXACT_TARGET:g}: "
        f"{_mark(figures.state_diff < EXACT_TARGET)}); bag {figures.bag_states} of "
        f"{figures.steps} tick states{'' if complete else ' (INCOMPLETE: the diff is by index)'}"
    )
    rows.append(figures.waits)
    cpu = figures.cpu
    order = ["plant_node", "controller_node", "link_emulator_node", "graph_nodes"]
    order += ["recorder_node", "orchestrate"]
    shares = ", ".join(f"{k} {cpu[k]:.0f} %" for k in order if k in cpu)
    total = sum(cpu.values())
    rows.append(f"CPU (% of one core while the robot runs): {shares}; sum {total:.0f} %")
    return "\n".join(rows)


def compare(base: GraphFigures, new: GraphFigures) -> str:
    """One process against separate processes, same run: the ratios of the headline figures."""
    (bm, _, _), (nm, _, _) = base.solve_figures()["median"], new.solve_figures()["median"]
    (bp, _, _), (np99, _, _) = base.solve_figures()["P99"], new.solve_figures()["P99"]
    return (
        f"one process / separate processes (same run): speed {new.speed / base.speed:.2f}x, "
        f"solve median {nm / bm:.2f}, solve P99 {np99 / bp:.2f}, "
        f"CPU sum {sum(new.cpu.values()) / max(sum(base.cpu.values()), 1e-9):.2f}"
    )


def headline(runs: dict[str, GraphFigures]) -> str:
    """The real-time factor of each mode of this run against the target, in one line."""
    parts = [
        f"{name} {runs[mode].speed:.2f}x ({_mark(runs[mode].speed >= SPEED_TARGET)}, "
        f"exact: {_mark(runs[mode].state_diff < EXACT_TARGET)})"
        for mode, name in (("separate", "four processes"), ("one", "one process"))
        if mode in runs
    ]
    load = max(f.load[1] for f in runs.values())
    return (
        f"real-time factor (target >= {SPEED_TARGET:g}x, same run, load <= {load:.1f}): "
        + "; ".join(parts)
    )


def main(argv: list[str] | None = None) -> int:
    """Parse the command line, run, print."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="S2", help="scenario file or shipped name")
    parser.add_argument("--duration", type=float, default=None, help="robot time [s]")
    parser.add_argument("--quick", action="store_true", help="2 s of robot time")
    parser.add_argument("--output", type=Path, default=None, help="run directory parent")
    parser.add_argument(
        "--mode",
        choices=("both", *MODES),
        default="both",
        help="separate processes, one process, or both in this run (default)",
    )
    args = parser.parse_args(argv)
    duration = args.duration if args.duration is not None else (2.0 if args.quick else None)
    if duration is None:
        scenario = load_scenario(args.scenario)
        duration = scenario.steps * scenario.dt
    if not duration > 0.0:
        print(f"bench_graph: --duration must be in (0, inf) s, got {duration}", file=sys.stderr)
        return 2
    modes = list(MODES) if args.mode == "both" else [args.mode]
    runs: dict[str, GraphFigures] = {}
    with tempfile.TemporaryDirectory(prefix="bench_graph_") as scratch:
        output = args.output or Path(scratch)
        for mode in modes:
            timeout = 60.0 + 20.0 * duration
            runs[mode] = run_once(args.scenario, duration, output, timeout, mode == "one")
    print(f"scenario {args.scenario}, {duration:g} s robot time")
    for mode, figures in runs.items():
        print(report(figures, MODES[mode]))
    if len(runs) == 2:
        print(compare(runs["separate"], runs["one"]))
    print(headline(runs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
