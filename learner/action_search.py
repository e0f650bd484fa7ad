"""Greedy action search: samples, pairwise bisection, Brent (Smart 2002, section 4.8, alg. 9).

Algorithm 9 prints "minimum point" but returns the maximum (SEED-NOTES.md): these functions
maximise. ``value_of`` is always batched: it takes actions shaped (n, action_dims) and returns
their values shaped (n,), so the sampling stages cost one call each.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.optimize import minimize_scalar

from learner.types import FloatArray

ValueFunction = Callable[[FloatArray], FloatArray]
"""Values of a batch of actions, shape (n, action_dims) -> (n,), at one fixed state."""


@dataclass(frozen=True)
class SearchParams:
    """Budget and resolution of the greedy search."""

    initial_samples: int = 11  # evenly spaced, ends included: a peak 1/10 of the range wide
    # always holds a sample
    bisection_peaks: int = 2  # local maxima of the samples whose intervals are halved
    brent_evaluations: int = 10  # most evaluations Brent's method may spend in the bracket
    tolerance: float = 2e-4  # Brent's x tolerance, as a fraction of the action range
    samples_per_dimension: int = 5  # grid per axis for multi-dimensional action boxes

    def __post_init__(self) -> None:
        if self.initial_samples < 3:
            raise ValueError(f"initial_samples must be >= 3, got {self.initial_samples}")
        if self.brent_evaluations < 1:
            raise ValueError(f"brent_evaluations must be >= 1, got {self.brent_evaluations}")
        if not 0 < self.tolerance < 0.1:
            raise ValueError(f"tolerance must be in (0, 0.1) of the range, got {self.tolerance}")
        if self.samples_per_dimension < 2:
            raise ValueError(
                f"samples_per_dimension must be >= 2, got {self.samples_per_dimension}"
            )


class GreedyAction(NamedTuple):
    """The best action found and its value."""

    action: FloatArray  # shape (action_dims,)
    value: float
    evaluations: int  # calls' worth of single-action values spent


def local_maxima(values: FloatArray, count: int) -> list[int]:
    """Indices of up to ``count`` samples that beat both neighbours, highest first."""
    padded = np.concatenate([[-np.inf], values, [-np.inf]])
    peaks = np.flatnonzero((padded[1:-1] >= padded[:-2]) & (padded[1:-1] >= padded[2:]))
    return [int(i) for i in peaks[np.argsort(-values[peaks], kind="stable")][:count]]


def pairwise_bisection_bracket(
    actions: FloatArray, values: FloatArray, value_of: ValueFunction, peaks: int
) -> tuple[float, float, FloatArray, FloatArray]:
    """One pass of pairwise bisection: halve the intervals either side of the best few
    local maxima of the samples (so a peak whose centre fell between samples still
    shows), then bracket the overall best between its neighbours.

    actions: sorted 1-D sample positions, shape (n,); values: theirs. Returns (low, high) of
    the bracket and all positions and values seen, sorted.
    """
    neighbours = {
        (min(i, j), max(i, j))
        for i in local_maxima(values, peaks)
        for j in (i - 1, i + 1)
        if 0 <= j < len(actions)
    }
    midpoints = np.array([0.5 * (actions[i] + actions[j]) for i, j in sorted(neighbours)])
    mid_values = value_of(midpoints[:, None]) if len(midpoints) else np.zeros(0)
    seen_actions = np.concatenate([actions, midpoints])
    seen_values = np.concatenate([values, mid_values])
    order = np.argsort(seen_actions, kind="stable")
    seen_actions, seen_values = seen_actions[order], seen_values[order]
    best = int(np.argmax(seen_values))
    low = seen_actions[max(best - 1, 0)]
    high = seen_actions[min(best + 1, len(seen_actions) - 1)]
    return float(low), float(high), seen_actions, seen_values


def greedy_action_1d(
    value_of: ValueFunction, low: float, high: float, params: SearchParams = SearchParams()
) -> GreedyAction:
    """Algorithm 9 on [low, high]: samples, one pass of pairwise bisection, Brent in the
    bracket. The best point seen anywhere wins, so maxima at the bounds (bang-bang) and
    flat plateaus are handled: Brent only ever improves on the samples."""
    actions = np.linspace(low, high, params.initial_samples)
    values = value_of(actions[:, None])
    bracket_low, bracket_high, seen_a, seen_v = pairwise_bisection_bracket(
        actions, values, value_of, params.bisection_peaks
    )
    evaluations = len(seen_a)
    best_action, best_value = float(seen_a[np.argmax(seen_v)]), float(np.max(seen_v))
    if bracket_high > bracket_low:
        result = minimize_scalar(
            lambda a: -float(value_of(np.array([[a]]))[0]),
            bounds=(bracket_low, bracket_high),
            method="bounded",
            options={"xatol": params.tolerance * (high - low), "maxiter": params.brent_evaluations},
        )
        evaluations += int(result.nfev)
        if -result.fun > best_value:
            best_action, best_value = float(result.x), float(-result.fun)
    return GreedyAction(np.array([best_action]), best_value, evaluations)


def coordinate_brent(
    value_of: ValueFunction,
    start: FloatArray,
    low: FloatArray,
    high: FloatArray,
    spacing: FloatArray,
    params: SearchParams,
) -> tuple[FloatArray, float, int]:
    """Brent's method along one axis at a time, within a grid spacing of the start, two
    sweeps: algorithm 9's last stage applied per coordinate."""
    point, evaluations = start.copy(), 0
    best = float(value_of(point[None, :])[0])
    for _sweep in range(2):
        for axis in range(len(point)):
            lo = max(low[axis], point[axis] - spacing[axis])
            hi = min(high[axis], point[axis] + spacing[axis])

            def along(a: float, axis: int = axis) -> float:
                trial = point.copy()
                trial[axis] = a
                return -float(value_of(trial[None, :])[0])

            result = minimize_scalar(
                along,
                bounds=(lo, hi),
                method="bounded",
                options={
                    "xatol": params.tolerance * (high[axis] - low[axis]),
                    "maxiter": params.brent_evaluations,
                },
            )
            evaluations += int(result.nfev)
            if -result.fun > best:
                point[axis], best = float(result.x), float(-result.fun)
    return point, best, evaluations + 1


def greedy_action_box(
    value_of: ValueFunction,
    low: FloatArray,
    high: FloatArray,
    params: SearchParams = SearchParams(),
) -> GreedyAction:
    """Beyond the dissertation: the best action in a multi-dimensional box. A grid of
    samples (ends included, so corners are tried), then coordinate-wise Brent from the best."""
    low, high = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
    n = params.samples_per_dimension
    axes = [np.linspace(lo, hi, n) for lo, hi in zip(low, high, strict=True)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(low))
    values = value_of(grid)
    best = int(np.argmax(values))
    spacing = (high - low) / (n - 1)
    point, value, used = coordinate_brent(value_of, grid[best], low, high, spacing, params)
    if value > float(values[best]):
        return GreedyAction(point, value, len(grid) + used)
    return GreedyAction(grid[best].copy(), float(values[best]), len(grid) + used)


def greedy_action(
    value_of: ValueFunction,
    low: FloatArray,
    high: FloatArray,
    params: SearchParams = SearchParams(),
) -> GreedyAction:
    """The greedy action in the Box [low, high]: algorithm 9 in one dimension, else the box
    search. A degenerate box (low == high) has one action."""
    low, high = (
        np.atleast_1d(np.asarray(low, dtype=float)),
        np.atleast_1d(np.asarray(high, dtype=float)),
    )
    if low.shape != high.shape or np.any(high < low) or not np.all(np.isfinite([low, high])):
        raise ValueError(f"action bounds must be finite with low <= high, got {low} and {high}")
    if np.all(high == low):
        return GreedyAction(low.copy(), float(value_of(low[None, :])[0]), 1)
    if len(low) == 1:
        return greedy_action_1d(value_of, float(low[0]), float(high[0]), params)
    return greedy_action_box(value_of, low, high, params)
