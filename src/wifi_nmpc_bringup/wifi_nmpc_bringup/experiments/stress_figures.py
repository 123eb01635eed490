"""Figures of the stress suite and of the sweep's regime map (matplotlib, Agg)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np


def _bars(
    path: Path,
    rows: Sequence[Mapping[str, Any]],
    field: str,
    scale: float,
    ylabel: str,
    title: str,
) -> Path:
    regimes = [r for r in dict.fromkeys(row["regime"] for row in rows)]
    controllers = list(dict.fromkeys(row["controller"] for row in rows if row["regime"] != "-"))
    baseline = next((row for row in rows if row["regime"] == "-"), None)
    figure, axis = plt.subplots(figsize=(9, 4.2))
    width = 0.8 / max(len(controllers), 1)
    positions = np.arange(len([r for r in regimes if r != "-"]))
    for i, controller in enumerate(controllers):
        chosen = [row for row in rows if row["controller"] == controller and row["regime"] != "-"]
        means = np.array([row[field]["mean"] for row in chosen]) * scale
        low = means - np.array([row[field]["low"] for row in chosen]) * scale
        high = np.array([row[field]["high"] for row in chosen]) * scale - means
        axis.bar(
            positions + (i - 0.5 * (len(controllers) - 1)) * width,
            means,
            width,
            yerr=np.vstack([low, high]),
            capsize=3,
            label=controller,
        )
    if baseline is not None:
        axis.axhline(baseline[field]["mean"] * scale, color="k", ls="--", lw=1, label="baseline")
    axis.set_xticks(positions, [r for r in regimes if r != "-"])
    axis.set_ylabel(ylabel)
    axis.set_title(title)
    axis.legend(fontsize=8, ncols=3)
    axis.grid(axis="y", alpha=0.3)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
    return path


def draw_suite_figures(
    output: Path, rows: Sequence[Mapping[str, Any]], records: Sequence[Mapping[str, Any]]
) -> dict[str, Path]:
    """Violation share and RMSE bars with 95 % CIs, and per-rollout minimum clearances."""
    paths = {
        "fig_violation": _bars(
            output / "fig_stress_violation.png",
            rows,
            "violation_time_share",
            100.0,
            "time in violation [%]",
            "Stress suite: time in violation (continuous), mean and 95% CI",
        ),
        "fig_rmse": _bars(
            output / "fig_stress_rmse.png",
            rows,
            "rmse",
            1.0,
            "RMSE [m]",
            "Stress suite: tracking RMSE, mean and 95% CI",
        ),
    }
    figure, axis = plt.subplots(figsize=(9, 4.2))
    labels = list(dict.fromkeys((r["regime"], r["controller"]) for r in records))
    for i, (regime, controller) in enumerate(labels):
        values = [
            1000 * r["min_clearance"]
            for r in records
            if r["regime"] == regime and r["controller"] == controller
        ]
        axis.scatter(np.full(len(values), i), values, s=10, alpha=0.7)
    axis.axhline(0.0, color="r", lw=1)
    axis.set_xticks(range(len(labels)), [f"{c}\n{r}" for r, c in labels], fontsize=6, rotation=90)
    axis.set_ylabel("min clearance along the path [mm]")
    axis.set_title("Stress suite: each rollout's minimum clearance (continuous time)")
    figure.tight_layout()
    paths["fig_clearance"] = output / "fig_stress_clearance.png"
    figure.savefig(paths["fig_clearance"], dpi=120)
    plt.close(figure)
    return paths


def draw_heatmap(
    path: Path,
    panels: Sequence[tuple[str, np.ndarray]],
    x_key: str,
    x_values: Sequence[Any],
    y_key: str,
    y_values: Sequence[Any],
    label: str,
    diverging: bool = False,
) -> Path:
    """One heatmap panel per ``(title, (len(y), len(x)) array)``, values written in cells."""
    count = len(panels)
    figure, axes = plt.subplots(1, count, figsize=(3.6 * count + 1, 3.4), squeeze=False)
    finite = np.concatenate([np.ravel(p[1][np.isfinite(p[1])]) for p in panels] or [np.zeros(1)])
    bound = float(np.max(np.abs(finite))) if finite.size else 1.0
    bound = bound if bound > 0 else 1.0
    for axis, (title, grid) in zip(axes[0], panels, strict=True):
        if diverging:
            image = axis.imshow(
                grid, origin="lower", cmap="RdBu_r", vmin=-bound, vmax=bound, aspect="auto"
            )
        else:
            image = axis.imshow(
                grid,
                origin="lower",
                cmap="viridis",
                vmin=0.0,
                vmax=float(np.max(finite)) if finite.size else 1.0,
                aspect="auto",
            )
        for (row, column), value in np.ndenumerate(grid):
            axis.text(
                column,
                row,
                "n/a" if not np.isfinite(value) else f"{value:.3g}",
                ha="center",
                va="center",
                fontsize=7,
                color="w" if not diverging else "k",
            )
        axis.set_xticks(range(len(x_values)), [str(v) for v in x_values], fontsize=7)
        axis.set_yticks(range(len(y_values)), [str(v) for v in y_values], fontsize=7)
        axis.set_xlabel(x_key, fontsize=8)
        axis.set_ylabel(y_key, fontsize=8)
        axis.set_title(title, fontsize=9)
        figure.colorbar(image, ax=axis, shrink=0.8, label=label)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
    return path
