"""Means, confidence intervals and learning-curve plots over seeds (Smart 2002, chapter 6)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

METRICS = ("reward", "steps", "success", "non_default")
PERCENTAGES = ("success", "non_default")
PARTS = ("goal_reward", "wall_hits")  # mountain-car's reward split (reward = goal - walls)
"""Averaged and printed where an evaluation reports them; the plots keep to METRICS."""


def mean_ci(values: list[float], level: float = 0.95) -> tuple[float, float]:
    """Mean and the half-width of its Student-t confidence interval (0 for one value)."""
    array = np.asarray(values, dtype=float)
    if len(array) < 2:
        return float(array.mean()), 0.0
    half = stats.t.ppf(0.5 + level / 2, len(array) - 1) * array.std(ddof=1) / np.sqrt(len(array))
    return float(array.mean()), float(half)


def curve_summary(curves: list[list[dict[str, float]]]) -> list[dict[str, Any]]:
    """Per evaluation point: every metric's mean and 95 % interval across the seeds."""
    summary = []
    for points in zip(*curves, strict=True):
        row: dict[str, Any] = {"runs": points[0]["runs"]}
        for metric in METRICS + PARTS:
            if metric in points[0]:
                mean, half = mean_ci([p[metric] for p in points])
                row[metric], row[f"{metric}_ci"] = mean, half
        summary.append(row)
    return summary


def print_curve(summary: list[dict[str, Any]], reference: str) -> None:
    """The curve as a table, every few points, and the last point."""
    shown = [m for m in METRICS + PARTS if m in summary[0]]
    titles = {"success": "success %", "non_default": "non-default %"}
    print("\n runs " + " ".join(f"{titles.get(m, m).replace('_', ' '):>15s}" for m in shown))
    step = max(1, len(summary) // 12)
    for row in summary[::step] + ([summary[-1]] if (len(summary) - 1) % step else []):
        cells = [f"{row[m]:7.2f} ±{row[m + '_ci']:5.2f}" for m in shown]
        print(f"{row['runs']:5d} " + " ".join(f"{c:>15s}" for c in cells))
    print(f"dissertation: {reference}")


def save_figure(figure: Any, path: str | Path, title: str | None = None) -> None:
    """Title the figure, lay it out, write it as PNG (making the folder) and free it."""
    import matplotlib.pyplot as plt

    if title is not None:
        figure.suptitle(title)
    figure.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=100)
    plt.close(figure)


def plot_curves(summary: list[dict[str, Any]], path: str | Path, title: str) -> None:
    """One panel per metric, mean with its 95 % band, as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = np.array([row["runs"] for row in summary])
    present = [m for m in METRICS if m in summary[0]]
    figure, axes = plt.subplots(1, len(present), figsize=(4 * len(present), 3.4))
    for ax, metric in zip(np.atleast_1d(axes), present, strict=True):
        mean = np.array([row[metric] for row in summary])
        half = np.array([row[f"{metric}_ci"] for row in summary])
        ax.plot(runs, mean, color="tab:blue")
        low, high = mean - half, mean + half
        if metric in PERCENTAGES:  # a t-interval can pass 0 or 100 %: the band stops there
            low, high = np.clip(low, 0, 100), np.clip(high, 0, 100)
        ax.fill_between(runs, low, high, color="tab:blue", alpha=0.25)
        ax.set_xlabel("phase-two training runs")
        ax.set_title(metric.replace("_", "-"))
    save_figure(figure, path, title)
