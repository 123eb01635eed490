"""RTI horizon scaling on the reference closed loop: time and memory against N (``make bench``).

Each N (``--horizons``, default 10,20,40,80) runs the RTI backend on the closed loop of
``scripts/bench_controller.py`` (``--steps`` per N, default 100) in a fresh Python
process and reports its raw median/P99 per call [ms], the backend's own median wall
and CPU time, and the process's peak resident set (``ru_maxrss`` = VmHWM) [MB], with
the ratios to the first (smallest) N against the targets (P99 at the largest N within
10x of the smallest, memory within 2x). Printed twice: with the config as given
(short horizons condensed) and, unless ``--condensing-horizon`` is set, with the
stage-structured (hpipm) QP at every N (``rti_condensing_horizon: 0``).

    python scripts/bench_horizon.py [--horizons 10,20,40,80] [--steps 100] [--integrator rk4]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import resource
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from types import ModuleType

from wifi_nmpc_common.errors import WifiNmpcError

HORIZON_TIME_RATIO_TARGET = 10.0  # raw P99 at the largest N / at the smallest N
HORIZON_MEMORY_RATIO_TARGET = 2.0  # peak RSS at the largest N / at the smallest N


def _bench() -> ModuleType:
    """``scripts/bench_controller.py`` beside this file: the closed loop it times."""
    name = "bench_controller"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(
            name, Path(__file__).resolve().with_name("bench_controller.py")
        )
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module  # dataclasses look their module up there
        spec.loader.exec_module(module)
    return sys.modules[name]


@dataclass(frozen=True)
class HorizonFigures:
    """RTI figures at one horizon, from a fresh process (times [s], memory [MB])."""

    horizon: int
    median: float  # raw
    p99: float  # raw
    peak_rss_mb: float  # the process's peak resident set (VmHWM)
    rmse: float
    failures: int
    solver: str = ""
    backend_median: float = float("nan")  # raw, of the backend's solve calls alone
    backend_cpu_median: float = float("nan")  # CPU (thread) time of those calls


def horizon_point(horizon: int, steps: int, overrides: dict[str, object]) -> HorizonFigures:
    """RTI on the reference closed loop at ``horizon``, once; peak RSS of this process."""
    figures = _bench().benchmark(
        ["rti"], steps, repeats=1, overrides={**overrides, "horizon": horizon}
    )[0]
    peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # [KiB] on Linux
    return HorizonFigures(
        horizon=horizon,
        median=figures.median,
        p99=figures.p99,
        peak_rss_mb=peak_kb / 1024.0,
        rmse=figures.rmse,
        failures=figures.failures,
        solver=figures.solver,
        backend_median=figures.backend_median,
        backend_cpu_median=figures.backend_cpu_median,
    )


def horizon_scaling(
    horizons: Sequence[int], steps: int, overrides: dict[str, object]
) -> list[HorizonFigures]:
    """:func:`horizon_point` for each N, each in a fresh Python process."""
    results = []
    for horizon in horizons:
        command = [
            sys.executable,
            __file__,
            "--worker",
            str(horizon),
            "--steps",
            str(steps),
            "--overrides",
            json.dumps(overrides),
        ]
        completed = subprocess.run(command, capture_output=True, text=True, check=False)
        if completed.returncode != 0:
            last = (completed.stderr.strip().splitlines() or ["no output"])[-1]
            raise WifiNmpcError(f"horizon {horizon}: worker failed: {last}")
        results.append(HorizonFigures(**json.loads(completed.stdout.strip().splitlines()[-1])))
    return results


def format_horizons(points: Sequence[HorizonFigures]) -> str:
    """The horizon table with the ratios to the smallest N and the verdict."""
    first = points[0]
    lines = [
        f"{'N':>4} {'raw med ms':>10} {'raw P99 ms':>10} {'P99 / N0':>9} "
        f"{'peak RSS MB':>12} {'RSS / N0':>9} {'RMSE m':>8} {'fails':>6} {'solver med ms':>14} "
        f"{'solver CPU ms':>14}  solver"
    ]
    for p in points:
        lines.append(
            f"{p.horizon:>4d} {1e3 * p.median:>10.3f} {1e3 * p.p99:>10.3f} "
            f"{p.p99 / first.p99:>9.2f} {p.peak_rss_mb:>12.1f} "
            f"{p.peak_rss_mb / first.peak_rss_mb:>9.2f} {p.rmse:>8.4f} {p.failures:>6d} "
            f"{1e3 * p.backend_median:>14.3f} {1e3 * p.backend_cpu_median:>14.3f}  {p.solver}"
        )
    last = points[-1]
    time_ratio = last.p99 / first.p99
    memory_ratio = last.peak_rss_mb / first.peak_rss_mb
    lines.append(
        f"target, N = {last.horizon} against N = {first.horizon}: raw P99 ratio "
        f"{time_ratio:.2f} <= 10: {_bench().mark(time_ratio <= HORIZON_TIME_RATIO_TARGET)}; "
        f"peak RSS ratio {memory_ratio:.2f} <= 2: "
        f"{_bench().mark(memory_ratio <= HORIZON_MEMORY_RATIO_TARGET)} "
        f"(median ratio {last.median / first.median:.2f}, solver CPU-time ratio "
        f"{last.backend_cpu_median / first.backend_cpu_median:.2f})"
    )
    return "\n".join(lines)


def _parse_horizons(text: str) -> list[int] | None:
    try:
        values = [int(item) for item in text.split(",") if item.strip()]
    except ValueError:
        return None
    if not values or any(not 1 <= value <= 500 for value in values):
        return None
    return sorted(values)


def main(argv: list[str] | None = None) -> int:
    """Parse arguments, run each horizon in its own process, print the tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--horizons",
        default="10,20,40,80",
        help="comma-separated horizons N in [1, 500], each in a fresh process",
    )
    parser.add_argument("--steps", type=int, default=100, help="closed-loop steps per N (>= 1)")
    parser.add_argument("--integrator", help="euler | rk4 (default: the config's)")
    parser.add_argument(
        "--condensing-horizon", type=int, help="rti_condensing_horizon (default: the config's)"
    )
    parser.add_argument("--worker", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--overrides", default="{}", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker is not None:  # internal: one horizon point, JSON on stdout
        point = horizon_point(args.worker, args.steps, json.loads(args.overrides))
        print(json.dumps(asdict(point)))
        return 0
    if args.steps < 1:
        print("bench_horizon: --steps must be an integer in [1, inf)", file=sys.stderr)
        return 2
    horizons = _parse_horizons(args.horizons)
    if horizons is None:
        print(
            "bench_horizon: --horizons must be comma-separated integers in [1, 500]",
            file=sys.stderr,
        )
        return 2
    overrides: dict[str, object] = {}
    if args.integrator is not None:
        overrides["integrator"] = args.integrator
    if args.condensing_horizon is not None:
        overrides["rti_condensing_horizon"] = args.condensing_horizon
    series = [overrides]
    if args.condensing_horizon is None:  # and the stage-structured QP at every N
        series.append({**overrides, "rti_condensing_horizon": 0})
    try:
        for settings in series:
            points = horizon_scaling(horizons, args.steps, settings)
            print(
                f"horizon scaling, rti, {args.steps} steps per N, each N in a fresh process "
                f"{settings or '(default config)'}:"
            )
            print(format_horizons(points))
    except WifiNmpcError as error:
        print(f"bench_horizon: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
