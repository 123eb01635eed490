"""Characterisation tool: TWT interval x station-count sweep, Table I, Fig. 1, Fig. 2.

``characterise --step-ms 5`` (console script) or ``python scripts/characterise.py``.
Writes ``sweep.csv``, ``sweep.json`` (seed and config included), ``table1.md``
(ours beside the paper's values), ``fig1_latency_cdf.png`` and
``fig2_delta_p99.png`` under ``results/characterisation/`` and prints Table I
and the resonance ratio delta_P99(190 ms) / delta_P99(100 ms). Table I has
the configured TWT schedule (broadcast by default) and, beside it, individual
agreements staggered over ``--individual-offsets`` wake offsets.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import sys
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.contention import ContentionModel
from wifi6_link_emulator.model import LatencyModel
from wifi6_link_emulator.ofdma_density import (
    DENSITY_STATIONS,
    density_markdown,
    parse_access,
    run_density,
    write_density,
)
from wifi6_link_emulator.prebuild import control_requests, prebuild_tables
from wifi6_link_emulator.statistics import LatencyStatistics, latency_statistics
from wifi_nmpc_common import cli
from wifi_nmpc_common.errors import ConfigError, WifiNmpcError
from wifi_nmpc_common.rng import child_rng
from wifi_nmpc_common.validation import require_int, require_range

# The paper's Table I (TGax-D, SNR 20 dB, MCS 7): (SP [ms], STAs, mean, P99, P99_dev [ms]).
PAPER_TABLE_I: tuple[tuple[int, int, float, float, float], ...] = (
    (50, 8, 2.15, 3.04, 1.94),
    (100, 8, 2.14, 3.03, 1.92),
    (190, 8, 92.22, 182.7, 90.73),
    (200, 8, 52.15, 103.0, 51.83),
    (50, 32, 3.66, 5.61, 3.38),
    (100, 32, 3.56, 5.54, 3.29),
    (190, 32, 93.63, 184.5, 91.97),
)
TABLE_I_INTERVALS_MS = (50, 100, 190, 200)
FIG1_INTERVALS_MS = (100, 190, 200)
ALIGNED_MS = 100
MISALIGNED_MS = 190
INDIVIDUAL_OFFSETS = 2  # Table I's individual-TWT columns: wake offsets SP/2 apart


@dataclass(frozen=True)
class SweepPoint:
    """One (wake interval, station count) point of the sweep."""

    wake_interval_ms: int
    n_stations: int
    statistics: LatencyStatistics
    delays: NDArray[np.float64]
    """Per-packet delays [s] (NaN where dropped)."""


@dataclass(frozen=True)
class Characterisation:
    """Result of :func:`characterise`."""

    seed: int
    n_packets: int
    config: LinkConfig
    points: tuple[SweepPoint, ...]
    elapsed: float
    """Wall time of the sweep alone [s]."""

    def point(self, wake_interval_ms: int, n_stations: int) -> SweepPoint:
        """The sweep point at ``wake_interval_ms`` and ``n_stations``."""
        for p in self.points:
            if p.wake_interval_ms == wake_interval_ms and p.n_stations == n_stations:
                return p
        raise KeyError((wake_interval_ms, n_stations))

    def resonance_ratio(self, n_stations: int) -> float:
        """delta_P99(190 ms) / delta_P99(100 ms) at ``n_stations``."""
        bad = self.point(MISALIGNED_MS, n_stations).statistics.delta_p99
        good = self.point(ALIGNED_MS, n_stations).statistics.delta_p99
        return bad / good


def sweep_intervals_ms(low_ms: int, high_ms: int, step_ms: int) -> list[int]:
    """Grid low..high [ms] by step, plus Table I's intervals inside [low, high]."""
    grid = set(range(low_ms, high_ms + 1, step_ms))
    grid.update(sp for sp in TABLE_I_INTERVALS_MS if low_ms <= sp <= high_ms)
    return sorted(grid)


def run_sweep(
    base: LinkConfig,
    intervals_ms: Iterable[int],
    station_counts: Iterable[int],
    n_packets: int,
    seed: int,
    twt_changes: dict[str, Any] | None = None,
    workers: int = 1,
) -> Characterisation:
    """Sample ``n_packets`` at every (interval, station count); seeded per point.

    ``twt_changes``: TWT fields set at every point (e.g. individual agreements).
    ``workers`` > 1: the access tables are built first in that many processes
    (:mod:`.prebuild`; the same tables, so the same results bit for bit).
    """
    start = time.perf_counter()
    points: list[SweepPoint] = []
    intervals = list(intervals_ms)
    runs: list[tuple[int, int, LinkConfig, ContentionModel]] = []
    for n in station_counts:
        config_n = base.updated({"contention": {"n_stations": n}})
        tables = ContentionModel(config_n, child_rng(seed, "characterise", "contention", n))
        for sp_ms in intervals:
            interval = sp_ms * 1e-3
            twt = {
                "wake_interval": interval,
                "wake_duration": min(base.twt.wake_duration, interval),
                "phase": math.fmod(base.twt.phase, interval),
                **(twt_changes or {}),
            }
            runs.append((n, sp_ms, config_n.updated({"twt": twt}), tables))
    work = [(tables, control_requests(config, n_packets)) for _, _, config, tables in runs]
    prebuild_tables(work, workers)
    for n, sp_ms, config, tables in runs:
        rng = child_rng(seed, "characterise", "sample", n, sp_ms)
        samples = LatencyModel(config, rng, tables).sample(n_packets)
        stats = latency_statistics(samples.delay, samples.dropped)
        points.append(SweepPoint(sp_ms, n, stats, samples.delay))
    return Characterisation(
        seed, n_packets, base, tuple(points), elapsed=time.perf_counter() - start
    )


def _ms(value: float) -> str:
    return "n/a" if math.isnan(value) else f"{value * 1e3:.2f}"


def table_i_markdown(result: Characterisation, individual: Characterisation | None = None) -> str:
    """Table I as produced, beside the paper's values (labelled as the paper's).

    ``individual``: the same points with individual TWT agreements (columns beside).
    """
    agreement = result.config.twt.agreement
    extra_head = extra_rule = ""
    if individual is not None:
        offsets = individual.config.twt.wake_offsets
        extra_head = (
            f"individual x{offsets} mean (ms) | individual x{offsets} P99 (ms) | "
            f"individual x{offsets} delta_P99 (ms) | "
        )
        extra_rule = "---:|---:|---:|"
    lines = [
        f"Table I as produced (seed {result.seed}, {result.n_packets} packets per point; "
        f"delta_P99 = P99(|d - d_bar|); {agreement} TWT"
        + (
            f"; individual TWT: wake offsets SP/{individual.config.twt.wake_offsets} apart"
            if individual is not None
            else ""
        )
        + "); the paper's values beside ours.",
        "",
        "| SP (ms) | STAs | mean (ms) | P99 (ms) | delta_P99 (ms) | loss | "
        + extra_head
        + "paper mean (ms) | paper P99 (ms) | paper P99_dev (ms) | delta_P99 ours/paper |",
        "|---:|---:|---:|---:|---:|---:|" + extra_rule + "---:|---:|---:|---:|",
    ]
    for sp, n, p_mean, p_p99, p_dev in PAPER_TABLE_I:
        try:
            s = result.point(sp, n).statistics
        except KeyError:
            continue
        extra = ""
        if individual is not None:
            try:
                i = individual.point(sp, n).statistics
                extra = f"{_ms(i.mean)} | {_ms(i.p99)} | {_ms(i.delta_p99)} | "
            except KeyError:
                extra = "n/a | n/a | n/a | "
        lines.append(
            f"| {sp} | {n} | {_ms(s.mean)} | {_ms(s.p99)} | {_ms(s.delta_p99)} | "
            f"{s.loss_rate:.2%} | {extra}{p_mean:.2f} | {p_p99:.2f} | {p_dev:.2f} | "
            f"{s.delta_p99 * 1e3 / p_dev:.2f} |"
        )
    lines.append("")
    for label, sweep in (("", result), ("individual TWT, ", individual)):
        if sweep is None:
            continue
        for n in sorted({p.n_stations for p in sweep.points}):
            try:
                ratio = sweep.resonance_ratio(n)
            except KeyError:
                continue
            lines.append(
                f"Resonance ratio delta_P99(190 ms) / delta_P99(100 ms), {label}{n} STAs: "
                f"{ratio:.1f}x (paper: 47x in Table I, 43x in the text, 8 STAs)"
            )
    return "\n".join(lines) + "\n"


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value


STAT_FIELDS = ("mean", "p50", "p90", "p99", "p999", "max", "delta_p99")


def write_outputs(
    result: Characterisation,
    out_dir: Path,
    figures: bool = True,
    individual: Characterisation | None = None,
) -> list[Path]:
    """Write CSV, JSON, Table I markdown and (optionally) the two figures; return paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / "sweep.csv", out_dir / "sweep.json", out_dir / "table1.md"]
    with paths[0].open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(
            ["wake_interval_ms", "n_stations", *(f"{f}_ms" for f in STAT_FIELDS), "loss_rate"]
        )
        for p in result.points:
            s = p.statistics.to_dict()
            writer.writerow(
                [p.wake_interval_ms, p.n_stations]
                + [f"{float(s[f]) * 1e3:.6f}" for f in STAT_FIELDS]
                + [f"{p.statistics.loss_rate:.6f}"]
            )
    ratios: dict[str, float] = {}
    for n in sorted({p.n_stations for p in result.points}):
        try:
            ratios[str(n)] = result.resonance_ratio(n)
        except KeyError:
            continue
    document = {
        "seed": result.seed,
        "n_packets": result.n_packets,
        "config": result.config.to_dict(),
        "units": "seconds",
        "resonance_ratio_190_over_100": ratios,
        "points": [
            {"wake_interval": p.wake_interval_ms * 1e-3, "n_stations": p.n_stations}
            | p.statistics.to_dict()
            for p in result.points
        ],
        "paper_table_i_ms": [
            {"wake_interval_ms": sp, "n_stations": n, "mean": m, "p99": p99, "p99_dev": dev}
            for sp, n, m, p99, dev in PAPER_TABLE_I
        ],
    }
    if individual is not None:
        document["individual_twt"] = {
            "wake_offsets": individual.config.twt.wake_offsets,
            "points": [
                {"wake_interval": p.wake_interval_ms * 1e-3, "n_stations": p.n_stations}
                | p.statistics.to_dict()
                for p in individual.points
            ],
        }
    paths[1].write_text(json.dumps(_json_safe(document), indent=2) + "\n")
    paths[2].write_text(table_i_markdown(result, individual))
    if figures:
        paths.extend(_figures(result, out_dir))
    return paths


def _figures(result: Characterisation, out_dir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    counts = sorted({p.n_stations for p in result.points})
    fig, axes = plt.subplots(1, len(counts), figsize=(5.5 * len(counts), 4), squeeze=False)
    for ax, n in zip(axes[0], counts, strict=True):
        for sp in FIG1_INTERVALS_MS:
            try:
                d = result.point(sp, n).delays
            except KeyError:
                continue
            d = np.sort(d[~np.isnan(d)]) * 1e3
            ax.plot(d, np.arange(1, d.size + 1) / d.size, label=f"SP = {sp} ms")
        ax.set_xscale("symlog", linthresh=1.0)
        ax.set_xlabel("per-packet latency (ms)")
        ax.set_ylabel("CDF")
        ax.set_title(f"{n} STAs")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    fig.suptitle("Fig. 1: latency CDF (HE-MCS7, 20 MHz, SNR 20 dB, h = 100 ms)")
    fig.tight_layout()
    fig1 = out_dir / "fig1_latency_cdf.png"
    fig.savefig(fig1, dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for n in counts:
        pts = sorted(
            (p for p in result.points if p.n_stations == n), key=lambda p: p.wake_interval_ms
        )
        ax.plot(
            [p.wake_interval_ms for p in pts],
            [p.statistics.delta_p99 * 1e3 for p in pts],
            marker=".",
            label=f"model, {n} STAs",
        )
        paper = [(sp, dev) for sp, m, _, _, dev in PAPER_TABLE_I if m == n]
        ax.scatter(
            [sp for sp, _ in paper],
            [dev for _, dev in paper],
            marker="x",
            s=60,
            label=f"paper Table I, {n} STAs",
        )
    ax.set_yscale("log")
    ax.set_xlabel("TWT wake interval SP (ms)")
    ax.set_ylabel("delta_P99 = P99(|d - d_bar|) (ms)")
    ax.set_title("Fig. 2: TWT resonance (control period h = 100 ms)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig2 = out_dir / "fig2_delta_p99.png"
    fig.savefig(fig2, dpi=120)
    plt.close(fig)
    return [fig1, fig2]


def load_link_config(path: Path | None) -> LinkConfig:
    """The ``link`` section of a YAML file (a scenario or a bare link section)."""
    if path is None:
        return LinkConfig.from_dict({})
    from wifi_nmpc_common.yaml_files import load_yaml_file

    try:
        data = load_yaml_file(path)
    except ConfigError as error:
        raise ConfigError("--config", str(error)) from None
    if isinstance(data, dict) and "link" in data:
        data = data["link"]
    return LinkConfig.from_dict(data if data is not None else {})


def characterise(
    base: LinkConfig,
    out_dir: Path,
    seed: int = 1,
    n_packets: int = 2000,
    low_ms: int = 50,
    high_ms: int = 200,
    step_ms: int = 5,
    station_counts: Sequence[int] = (8, 32),
    figures: bool = True,
    individual_offsets: int = INDIVIDUAL_OFFSETS,
    workers: int = 1,
) -> tuple[Characterisation, list[Path]]:
    """Run the sweep and write every output; the typed function behind the CLI.

    ``individual_offsets`` > 0 adds Table I's points with individual TWT
    agreements over that many wake offsets (0: none); ``workers``: processes
    building the sweep's access tables (the same results).
    """
    intervals = sweep_intervals_ms(low_ms, high_ms, step_ms)
    result = run_sweep(base, intervals, station_counts, n_packets, seed, workers=workers)
    individual = None
    if individual_offsets > 0:
        table = [sp for sp in TABLE_I_INTERVALS_MS if sp in intervals]
        changes = {"agreement": "individual", "wake_offsets": individual_offsets}
        individual = run_sweep(base, table, station_counts, n_packets, seed, changes, workers)
        individual = dataclasses.replace(individual, config=base.updated({"twt": changes}))
    return result, write_outputs(result, out_dir, figures, individual)


def _parser() -> cli.ArgumentParser:
    parser = cli.ArgumentParser(
        prog="characterise",
        description="Characterise the 802.11ax latency model (Table I, Figs 1-2).",
    )
    parser.add_argument("--seed", type=int, default=1, help="seed of every draw (default 1)")
    parser.add_argument(
        "--packets", type=int, default=2000, help="packets per point (default 2000)"
    )
    parser.add_argument("--min-ms", type=int, default=50, help="smallest TWT interval [ms]")
    parser.add_argument("--max-ms", type=int, default=200, help="largest TWT interval [ms]")
    parser.add_argument("--step-ms", type=int, default=5, help="sweep step [ms] (default 5)")
    parser.add_argument("--stations", type=int, nargs="+", default=[8, 32], help="STA counts")
    parser.add_argument("--config", type=Path, default=None, help="YAML with a link section")
    parser.add_argument("--out", type=Path, default=Path("results/characterisation"))
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument(
        "--individual-offsets",
        type=int,
        default=INDIVIDUAL_OFFSETS,
        help="Table I with individual TWT over this many wake offsets (0: skip)",
    )
    parser.add_argument(
        "--access",
        default="su",
        help="access modes, comma list of su,ofdma,ofdma_dl,uora (default su); with more than su: "
        "the density sweep, density.md and fig_ofdma_density.png",
    )
    parser.add_argument("--density-stations", type=int, nargs="+", default=list(DENSITY_STATIONS))
    parser.add_argument(
        "--workers", type=int, default=1, help="processes building the access tables (1-64)"
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point; bad input: one line naming the parameter, exit code 2."""
    args = _parser().parse_args(argv)
    try:
        require_int("--packets", args.packets, 1, 10_000_000)
        require_int("--step-ms", args.step_ms, 1, 10_000)
        low = int(require_range("--min-ms", args.min_ms, 1, 3_600_000))
        require_range("--max-ms", args.max_ms, low, 3_600_000)
        for n in args.stations:
            require_int("--stations", n, 1, 1024)
        require_int("--individual-offsets", args.individual_offsets, 0, 1024)
        require_int("--workers", args.workers, 1, 64)
        accesses = parse_access(args.access)
        for n in args.density_stations:
            require_int("--density-stations", n, 1, 1024)
        base = load_link_config(args.config)
        cli.check_output_directory("--out", args.out)
        result, paths = characterise(
            base,
            args.out,
            seed=args.seed,
            n_packets=args.packets,
            low_ms=args.min_ms,
            high_ms=args.max_ms,
            step_ms=args.step_ms,
            station_counts=args.stations,
            figures=not args.no_figures,
            individual_offsets=args.individual_offsets,
            workers=args.workers,
        )
        density = None
        if accesses != ["su"]:
            density = run_density(
                base, accesses, args.density_stations, args.packets, seed=args.seed
            )
            paths += write_density(density, args.out, args.packets, args.seed, not args.no_figures)
    except WifiNmpcError as error:
        print(f"characterise: error: {error}", file=sys.stderr)
        return 2
    print(Path(paths[2]).read_text())
    if density is not None:
        print(density_markdown(density, args.packets, args.seed))
    print(
        f"sweep: {len(result.points)} points x {result.n_packets} packets in "
        f"{result.elapsed:.3f} s (seed {result.seed})"
    )
    for path in paths:
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
