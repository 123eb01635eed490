"""The paper's closed-loop figures, drawn from plain arrays (batch runs and bags alike).

- :func:`trajectory_overlay`: trajectories (e.g. S1 vs S4) over the reference
  and the obstacles (paper Fig. 1 caption / section VI-B);
- :func:`error_cdf`: tracking-error CDF per condition (paper Fig. 2);
- :func:`violation_bars`: violation rate per condition with +-1 sigma bars,
  optionally beside the paper's values (paper Fig. 3);
- :func:`solver_time_distribution`: solve-time histograms with the real-time
  budget (paper Fig. 4).

Every function takes a ``note`` printed under the title: put the scenario
names and seeds there, so every PNG says where it came from. Matplotlib runs
headless (Agg); each function writes one PNG and returns its path.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Circle
from numpy.typing import ArrayLike

_DPI = 130


def _finish(figure: plt.Figure, axes: plt.Axes, title: str, note: str, path: Path) -> Path:
    axes.set_title(title, fontsize=11)
    if note:
        figure.text(0.5, 0.005, note, ha="center", va="bottom", fontsize=7, color="0.3", wrap=True)
    figure.tight_layout(rect=(0.0, 0.04 if note else 0.0, 1.0, 1.0))
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=_DPI)
    plt.close(figure)
    return path


def trajectory_overlay(
    path: Path,
    trajectories: Mapping[str, ArrayLike],
    reference: ArrayLike,
    obstacles: ArrayLike,
    robot_radius: float,
    title: str = "Trajectories over the lemniscate reference",
    note: str = "",
) -> Path:
    """Plot robot paths over the reference (dashed) and obstacles (red discs).

    Args:
        path: PNG to write.
        trajectories: label -> (n, >=2) positions [m].
        reference: (m, >=2) reference positions [m].
        obstacles: (k, 3) rows ``(x, y, radius)`` [m]; the robot-radius
            inflation is drawn as a dotted ring.
        robot_radius: [m].
    """
    figure, axes = plt.subplots(figsize=(7.5, 4.2))
    reference_array = np.asarray(reference, dtype=float)
    axes.plot(reference_array[:, 0], reference_array[:, 1], "k--", lw=1.0, label="reference")
    for x, y, radius in np.asarray(obstacles, dtype=float).reshape(-1, 3):
        axes.add_patch(Circle((x, y), radius, color="tab:red", alpha=0.45, lw=0))
        axes.add_patch(
            Circle((x, y), radius + robot_radius, fill=False, ec="tab:red", ls=":", lw=0.8)
        )
    for label, states in trajectories.items():
        array = np.asarray(states, dtype=float)
        axes.plot(array[:, 0], array[:, 1], lw=1.4, label=label)
    axes.set_aspect("equal")
    axes.set_xlabel("x [m]")
    axes.set_ylabel("y [m]")
    axes.grid(alpha=0.3)
    axes.legend(loc="upper center", fontsize=8, ncol=3)
    return _finish(figure, axes, title, note, path)


def error_cdf(
    path: Path,
    errors: Mapping[str, ArrayLike],
    title: str = "Tracking error CDF",
    note: str = "",
) -> Path:
    """Empirical CDF of the position error [m] per condition (all rollouts pooled)."""
    figure, axes = plt.subplots(figsize=(6.4, 4.2))
    for label, values in errors.items():
        array = np.sort(np.asarray(values, dtype=float).ravel())
        array = array[np.isfinite(array)]
        if array.size == 0:
            continue
        probability = np.arange(1, array.size + 1) / array.size
        axes.step(array, probability, where="post", label=label)
    axes.set_xlabel("position error [m]")
    axes.set_ylabel("P(error <= x)")
    axes.set_ylim(0.0, 1.0)
    axes.grid(alpha=0.3)
    axes.legend(fontsize=8)
    return _finish(figure, axes, title, note, path)


def violation_bars(
    path: Path,
    labels: Sequence[str],
    means: ArrayLike,
    stds: ArrayLike,
    paper: Mapping[str, float] | None = None,
    title: str = "Constraint violation rate",
    note: str = "",
) -> Path:
    """Violation rate [%] per condition, mean with +-1 sigma bars; paper's values beside."""
    figure, axes = plt.subplots(figsize=(6.4, 4.2))
    positions = np.arange(len(labels))
    width = 0.38 if paper else 0.6
    axes.bar(
        positions,
        100.0 * np.asarray(means, dtype=float),
        width,
        yerr=100.0 * np.asarray(stds, dtype=float),
        capsize=4,
        label="this run (mean ± 1σ)",
        color="tab:blue",
    )
    if paper:
        values = [100.0 * paper.get(label, np.nan) for label in labels]
        axes.bar(positions + width, values, width, label="paper, Table II", color="0.7")
        axes.set_xticks(positions + width / 2)
    else:
        axes.set_xticks(positions)
    axes.set_xticklabels(labels)
    axes.set_ylabel("violation rate [% of steps]")
    axes.grid(axis="y", alpha=0.3)
    axes.legend(fontsize=8)
    return _finish(figure, axes, title, note, path)


def solver_time_distribution(
    path: Path,
    solve_times: Mapping[str, ArrayLike],
    budget: float | None = 0.1,
    title: str = "Solver time distribution",
    note: str = "",
) -> Path:
    """Histograms of solve times [ms] per condition, with the real-time budget line."""
    figure, axes = plt.subplots(figsize=(6.4, 4.2))
    pooled = [np.asarray(v, dtype=float).ravel() for v in solve_times.values()]
    finite = np.concatenate([p[np.isfinite(p) & (p > 0)] for p in pooled] + [np.zeros(0)])
    low = float(np.min(finite)) * 1e3 if finite.size else 0.01
    high = float(np.max(finite)) * 1e3 if finite.size else 1.0
    if budget is not None:
        high = max(high, 1e3 * budget)
    # log-spaced bins: sub-millisecond solves and the 100 ms budget on one axis
    bins = np.geomspace(low * 0.9, high * 1.1, 70)
    for label, values in solve_times.items():
        array = 1e3 * np.asarray(values, dtype=float).ravel()
        p99 = float(np.percentile(array, 99)) if array.size else float("nan")
        axes.hist(array, bins=bins, alpha=0.55, label=f"{label} (P99 {p99:.2f} ms)")
    if budget is not None:
        axes.axvline(1e3 * budget, color="tab:red", ls="--", lw=1.0, label="budget h")
    axes.set_xlabel("solve time [ms]")
    axes.set_ylabel("solves")
    axes.set_xscale("log")
    axes.grid(alpha=0.3)
    axes.legend(fontsize=8)
    return _finish(figure, axes, title, note, path)
