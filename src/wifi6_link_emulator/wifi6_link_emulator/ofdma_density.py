"""SU against OFDMA latency over station density: the ``characterise --access`` axis.

For every access mode, station count and TWT setting, ``replicates``
independent runs of ``n_packets`` control packets (child seeds shared across
access modes: run r of SU and run r of OFDMA use the same seed); per run the
P50 and P99 of the delivered packets; reported as the mean over runs with a
95 % confidence interval (Student t), and the paired OFDMA - SU difference of
the same runs. Writes ``density.csv``, ``density.md`` and
``fig_ofdma_density.png``.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.stats import t as student_t

from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.model import LatencyModel
from wifi6_link_emulator.statistics import latency_statistics
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.rng import child_rng

DENSITY_STATIONS = (8, 16, 32, 64)
# access axis name -> link.access section
ACCESS_MODES: dict[str, dict[str, str]] = {
    "su": {"mode": "su"},
    "ofdma": {"mode": "ofdma"},
    "ofdma_dl": {"mode": "ofdma", "direction": "downlink"},
    "uora": {"mode": "ofdma", "uplink_access": "uora"},
}
# TWT settings of the figure's panels: (label, link.twt section)
TWT_CASES: tuple[tuple[str, dict[str, object]], ...] = (
    ("TWT SP 100 ms (aligned)", {"enabled": True, "wake_interval": 0.1}),
    ("no TWT", {"enabled": False}),
)


def parse_access(text: str) -> list[str]:
    """``"su,ofdma"`` -> ``["su", "ofdma"]``; unknown names raise ConfigError on ``--access``."""
    names = [name.strip() for name in text.split(",") if name.strip()]
    bad = [name for name in names if name not in ACCESS_MODES]
    if not names or bad:
        raise ConfigError("--access", f"must be a comma list of {list(ACCESS_MODES)}, got {text!r}")
    return list(dict.fromkeys(names))


@dataclass(frozen=True)
class DensityPoint:
    """One (TWT case, access, station count): per-run P50/P99 [s] and loss."""

    twt_case: str
    access: str
    n_stations: int
    p50: NDArray[np.float64]
    p99: NDArray[np.float64]
    loss: NDArray[np.float64]


def mean_ci(values: NDArray[np.float64]) -> tuple[float, float]:
    """Mean and the half-width of its 95 % confidence interval (Student t)."""
    n = values.size
    if n < 2:
        return float(values.mean()), math.nan
    half = float(student_t.ppf(0.975, n - 1) * values.std(ddof=1) / math.sqrt(n))
    return float(values.mean()), half


def run_density(
    base: LinkConfig,
    accesses: Sequence[str],
    station_counts: Sequence[int] = DENSITY_STATIONS,
    n_packets: int = 2000,
    replicates: int = 8,
    seed: int = 1,
) -> list[DensityPoint]:
    """Sample every (TWT case, access, station count) ``replicates`` times."""
    points = []
    for label, twt in TWT_CASES:
        for access in accesses:
            for n in station_counts:
                config = base.updated(
                    {"twt": twt, "access": ACCESS_MODES[access], "contention": {"n_stations": n}}
                )
                p50, p99, loss = [], [], []
                for r in range(replicates):
                    rng = child_rng(seed, "characterise", "density", label, n, r)
                    samples = LatencyModel(config, rng).sample(n_packets)
                    stats = latency_statistics(samples.delay, samples.dropped)
                    p50.append(stats.p50)
                    p99.append(stats.p99)
                    loss.append(stats.loss_rate)
                points.append(
                    DensityPoint(label, access, n, np.array(p50), np.array(p99), np.array(loss))
                )
    return points


def _find(points: Sequence[DensityPoint], case: str, access: str, n: int) -> DensityPoint | None:
    for p in points:
        if (p.twt_case, p.access, p.n_stations) == (case, access, n):
            return p
    return None


def density_markdown(points: Sequence[DensityPoint], n_packets: int, seed: int) -> str:
    """The density table: P50 / P99 per access with 95 % CIs, OFDMA - SU paired."""
    replicates = points[0].p50.size if points else 0
    lines = [
        f"Latency against station density (seed {seed}, {replicates} runs x {n_packets} "
        "packets per point; mean over runs +- 95 % CI; times in ms).",
        "",
        "| TWT | STAs | access | P50 (ms) | P99 (ms) | loss | P99 - SU P99 (ms, paired) |",
        "|---|---:|---|---:|---:|---:|---:|",
    ]
    for p in points:
        m50, h50 = mean_ci(p.p50 * 1e3)
        m99, h99 = mean_ci(p.p99 * 1e3)
        su = _find(points, p.twt_case, "su", p.n_stations)
        diff = "-"
        if su is not None and p.access != "su":
            md, hd = mean_ci((p.p99 - su.p99) * 1e3)
            diff = f"{md:+.2f} +- {hd:.2f}"
        lines.append(
            f"| {p.twt_case} | {p.n_stations} | {p.access} | {m50:.2f} +- {h50:.2f} | "
            f"{m99:.2f} +- {h99:.2f} | {p.loss.mean():.2%} | {diff} |"
        )
    return "\n".join(lines) + "\n"


def write_density(
    points: Sequence[DensityPoint], out_dir: Path, n_packets: int, seed: int, figures: bool = True
) -> list[Path]:
    """Write ``density.csv``, ``density.md`` and (optionally) ``fig_ofdma_density.png``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path, md_path = out_dir / "density.csv", out_dir / "density.md"
    with csv_path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(
            [
                "twt",
                "access",
                "n_stations",
                "p50_ms",
                "p50_ci_ms",
                "p99_ms",
                "p99_ci_ms",
                "loss_rate",
            ]
        )
        for p in points:
            m50, h50 = mean_ci(p.p50 * 1e3)
            m99, h99 = mean_ci(p.p99 * 1e3)
            writer.writerow(
                [p.twt_case, p.access, p.n_stations]
                + [f"{v:.6f}" for v in (m50, h50, m99, h99)]
                + [f"{p.loss.mean():.6f}"]
            )
    md_path.write_text(density_markdown(points, n_packets, seed))
    paths = [csv_path, md_path]
    if figures:
        paths.append(_figure(points, out_dir))
    return paths


def _figure(points: Sequence[DensityPoint], out_dir: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = list(dict.fromkeys(p.twt_case for p in points))
    accesses = list(dict.fromkeys(p.access for p in points))
    fig, axes = plt.subplots(1, len(cases), figsize=(6 * len(cases), 4.5), squeeze=False)
    for ax, case in zip(axes[0], cases, strict=True):
        for colour, access in enumerate(accesses):
            pts = sorted(
                (p for p in points if p.twt_case == case and p.access == access),
                key=lambda p: p.n_stations,
            )
            n = [p.n_stations for p in pts]
            for stat, style in (("p50", "--"), ("p99", "-")):
                values = [mean_ci(getattr(p, stat) * 1e3) for p in pts]
                ax.errorbar(
                    n,
                    [v for v, _ in values],
                    yerr=[0.0 if math.isnan(h) else h for _, h in values],
                    linestyle=style,
                    color=f"C{colour}",
                    marker="o" if stat == "p99" else "s",
                    capsize=3,
                    label=f"{access} {stat.upper()}",
                )
        ax.set_xscale("log", base=2)
        ax.set_xticks(list(DENSITY_STATIONS), [str(n) for n in DENSITY_STATIONS])
        ax.set_yscale("log")
        ax.set_xlabel("stations in the BSS")
        ax.set_ylabel("robot frame latency (ms)")
        ax.set_title(case)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("SU EDCA vs OFDMA (HE-MCS7, 20 MHz, h = 100 ms, others 10 Hz): P50 and P99")
    fig.tight_layout()
    path = out_dir / "fig_ofdma_density.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
