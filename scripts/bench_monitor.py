"""Benchmark of the latency monitor: raw time per update, before/after in the same run.

    python scripts/bench_monitor.py [--ticks 600] [--before REV] [--repeats 3]

Feeds ``LatencyMonitor`` tick by tick as the control loop does (one send and one
robot report per tick of h = 0.1 s, then ``update``) with delays drawn from the
link model: S2switch's link (8 STAs, TWT 100 ms) for the first half of the ticks
and its 190 ms link after (the switch), so the run includes a change, the refits
after it and the sawtooth. Prints the raw per-update time (median, P99, max) of the
monitor of this tree and, when ``--before`` names a git revision (default
``main``), of that revision's ``monitor.py``/``twt_estimate.py`` loaded from git
in the same process on the same stream, interleaved repeat by repeat, and the ratio
of the medians and P99s. The machine is shared: compare the ratio, not the times.
"""

from __future__ import annotations

import argparse
import importlib
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from wifi6_link_emulator.model import LatencyModel
from wifi6_link_emulator.streams import contention_tables
from wifi_mpc_controller import monitor as monitor_now
from wifi_mpc_controller.monitor_config import MonitorConfig
from wifi_nmpc_bringup.config.scenario import load_scenario
from wifi_nmpc_common.rng import child_rng

H = 0.1
SEND_OFFSET = 0.002
ROOT = Path(__file__).resolve().parent.parent
FILES = ("monitor.py", "twt_estimate.py", "monitor_stats.py")
PACKAGE = "src/wifi_mpc_controller/wifi_mpc_controller"


def stream(ticks: int) -> tuple[np.ndarray, np.ndarray]:
    """Send times and delays (NaN: lost): S2switch's 100 ms link, then its 190 ms one [s]."""
    scenario = load_scenario("S2switch")
    sends = np.arange(ticks) * H + SEND_OFFSET
    half = ticks // 2
    delays = []
    for index, (link, part) in enumerate(
        ((scenario.link, sends[:half]), (scenario.link_schedule.configs[-1], sends[half:]))
    ):
        model = LatencyModel(
            link, child_rng(scenario.seed, "bench_monitor", index), contention_tables(link, 12)
        )
        samples = model.sample(part.size, arrival_times=part)
        delays.append(np.where(samples.dropped, np.nan, samples.delay))
    return sends, np.concatenate(delays)


def load_before(revision: str, directory: Path) -> ModuleType | None:
    """``monitor`` of ``revision`` as the package ``monitor_before`` (None: not found)."""
    package = directory / "monitor_before"
    package.mkdir()
    (package / "__init__.py").write_text("", encoding="utf-8")
    for name in FILES:
        shown = subprocess.run(
            ["git", "-C", str(ROOT), "show", f"{revision}:{PACKAGE}/{name}"],
            capture_output=True,
            text=True,
            check=False,
        )
        if shown.returncode != 0:
            if name == "monitor_stats.py":  # absent before this change
                continue
            print(f"bench_monitor: --before {revision}: {shown.stderr.strip()}", file=sys.stderr)
            return None
        text = shown.stdout
        for module in ("twt_estimate", "monitor_stats"):
            text = text.replace(f"wifi_mpc_controller.{module}", f"monitor_before.{module}")
        (package / name).write_text(text, encoding="utf-8")
    sys.path.insert(0, str(directory))
    return importlib.import_module("monitor_before.monitor")


def run(module: Any, sends: np.ndarray, delays: np.ndarray) -> tuple[np.ndarray, int]:
    """Per-update (wall, thread CPU) times [s], shape (ticks, 2), and the changes found."""
    monitor = module.LatencyMonitor(MonitorConfig(enabled=True), H)
    times = np.empty((sends.size, 2))
    arrivals = sends + delays
    reported = 0
    order = np.argsort(np.where(np.isnan(arrivals), np.inf, arrivals))
    clock, cpu = time.perf_counter, time.thread_time
    for k, send in enumerate(sends):
        tick = send - SEND_OFFSET
        while reported < order.size and arrivals[order[reported]] <= tick:
            monitor.received(int(order[reported]), float(arrivals[order[reported]]))
            reported += 1
        start, start_cpu = clock(), cpu()
        monitor.update(float(tick))
        times[k] = clock() - start, cpu() - start_cpu
        monitor.sent(k, float(send))
    return times, int(monitor.changes)


def main(argv: Sequence[str] | None = None) -> int:
    """Print the figures; exit code 2 on bad arguments."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=600)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--before", default="main", help="git revision to compare ('' : none)")
    args = parser.parse_args(argv)
    if args.ticks < 20 or args.repeats < 1:
        print("bench_monitor: --ticks must be >= 20 and --repeats >= 1", file=sys.stderr)
        return 2
    sends, delays = stream(args.ticks)
    with tempfile.TemporaryDirectory() as directory:
        before = load_before(args.before, Path(directory)) if args.before else None
        modules = {"now": monitor_now} if before is None else {"before": before, "now": monitor_now}
        samples: dict[str, list[np.ndarray]] = {name: [] for name in modules}
        changes: dict[str, int] = {}
        for _ in range(args.repeats):  # interleaved: the same load for both
            for name, module in modules.items():
                times, changes[name] = run(module, sends, delays)
                samples[name].append(times)
    print(
        f"monitor per update, {args.ticks} ticks x {args.repeats} (S2switch stream, "
        f"switch at tick {args.ticks // 2}); shared machine: compare ratios"
    )
    figures = {}
    for name, runs in samples.items():
        raw = np.concatenate(runs) * 1e3
        figures[name] = np.concatenate([np.median(raw, axis=0), np.percentile(raw, 99.0, axis=0)])
        wall_median, cpu_median, wall_p99, cpu_p99 = figures[name]
        print(
            f"  {name:6s}: wall median {wall_median:.3f} ms, P99 {wall_p99:.3f} ms; CPU median "
            f"{cpu_median:.3f} ms, P99 {cpu_p99:.3f} ms; changes found {changes[name]}"
        )
    if "before" in figures:
        ratio = figures["before"] / figures["now"]
        print(
            f"  before/now (same run): wall median x{ratio[0]:.1f}, P99 x{ratio[2]:.1f}; "
            f"CPU median x{ratio[1]:.1f}, P99 x{ratio[3]:.1f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
