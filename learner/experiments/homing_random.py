"""Homing on random actions alone: the time to first reach the goal (Smart 2002, 7.4.2, table 7.4).

Section 7.4.2 asks how long a robot without example trajectories, acting arbitrarily, takes to
first reach the reward of the homing task (7.4 with no obstacles), in simulation: the idealised
dynamics of appendix B, perfect sensors, rotation speeds drawn at random from a Gaussian or a
uniform distribution, the fixed 0.1 m/s of 7.4 and one decision every 1/3 s, starting 1, 2 or 3 m
from the goal and pointing at it. A run succeeds if it comes within 20 cm of the goal within one
simulated week (604,800 s). Table 7.4 gives the share of successful runs; figure 7.18 the mean
time to the goal of the successful runs with its 95 % interval. The figure itself is missing
from our copy of the text, which says: at 1 m the mean is significantly (95 %) above 45 minutes,
at 2 m it is over six hours, and the intervals are very wide (about 8 hours).

``jaql bench homing-random`` simulates the pose only (perfect sensors need no laser), for all
runs of a batch at once in numpy, on the exact arc of sim/robot/kinematics.py, and prints both
beside the dissertation's figures.

Choices where the text is silent or unclear:

- No give-up distance, an open unbounded floor (no walls, no obstacles). ObstaclesEnv ends a run
  beyond 4.5 m from the goal (taken from 7.4.3), but 7.4.2 fails a run only after a week, and
  figure 7.18's mean times of hours cannot come from runs ended at 4.5 m: with that rule every
  run is over within about ten minutes (measured with uniform actions: successful runs take
  17, 39 and 63 s on average from 1, 2 and 3 m, no run of 2000 lasts 11 minutes).
- A fresh action every control period, independent of the last, in ObstaclesEnv's action units
  (turn rate = action * max_turn_rate, 1 rad/s). Uniform: U(-1, 1). Gaussian: N(0, sigma),
  clipped to [-1, 1] as ObstaclesEnv clips its actions; 7.4.2 gives no spread, so sigma is
  1/sqrt(3), the uniform's own standard deviation, so the two differ in shape, not in scale
  (``--sigma`` changes it).
- The goal is tested at the end of each control period with ObstaclesEnv's strict ``<``, as
  ObstaclesEnv.step does: an arc that grazes the goal disc within a period does not count.
- 7.4.2 does not say how many runs it made; ``--runs`` sets ours (100 per cell by default).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from learner.experiments.benches import Bench
from learner.experiments.statistics import mean_ci, save_figure
from sim.obstacles import ObstaclesParams
from sim.types import FloatArray

_TASK = ObstaclesParams(n_obstacles=0)  # the homing task: its robot, speed and goal radius
SECONDS_PER_DAY = 86_400.0
SECONDS_PER_HOUR = 3_600.0
NEVER = -1  # arrival step of a run that did not reach the goal in time
SERIES_TOLERANCE = 1e-18  # first omitted Taylor term: below double rounding of values near 1

DISTRIBUTIONS = ("normal", "uniform")
TABLE_7_4: dict[str, tuple[float, float, float]] = {
    # policy: share of runs [%] reaching the goal within a week from 1, 2 and 3 m
    "normal": (46.2, 25.0, 18.7),
    "uniform": (45.5, 26.8, 28.6),
}
TABLE_7_4_DISTANCES = (1.0, 2.0, 3.0)  # [m] the columns of table 7.4
FIGURE_7_18_TEXT = {
    # what 7.4.2 says of figure 7.18 (mean time to the goal of the successful runs)
    "1 m mean: 95 % lower bound above [hours]": 0.75,
    "2 m mean: above [hours]": 6.0,
    "95 % interval width, about [hours]": 8.0,
}

Draw = Callable[[np.random.Generator, tuple[int, int]], FloatArray]
"""Random actions in [-1, 1] of a given shape (steps, runs), from the given generator."""


@dataclass(frozen=True)
class HomingRandomProtocol:
    """Section 7.4.2's protocol on ObstaclesEnv's robot; the Gaussian's spread is ours."""

    runs: int = 100  # runs per start distance and distribution (7.4.2 gives no count)
    distances: tuple[float, ...] = TABLE_7_4_DISTANCES  # [m] start to goal, facing it (7.4.2)
    max_days: float = 7.0  # simulated days before a run counts as failed (a week, 7.4.2)
    sigma: float = 1.0 / math.sqrt(3.0)  # Gaussian action std (ours: the uniform's std)
    speed: float = _TASK.speed  # [m/s] fixed translation speed (7.4)
    max_turn_rate: float = _TASK.max_turn_rate  # [rad/s] the turn rate of action 1
    goal_radius: float = _TASK.goal_radius  # [m] a run succeeds this close to the goal (7.4)
    period: float = _TASK.kinematics.control_period  # [s] one random action per period (7.4)
    batch_runs: int = 1000  # runs simulated together: bounds the per-run state
    block_elements: int = 1 << 16  # run-steps per numpy block: bounds memory (~1 MB an array)

    def __post_init__(self) -> None:
        if self.runs < 1:
            raise ValueError(f"runs must be >= 1 (per distance and distribution), got {self.runs}")
        if not self.distances or min(self.distances) <= self.goal_radius:
            raise ValueError(
                f"distances must be non-empty and each above the goal radius "
                f"{self.goal_radius} m, got {self.distances}"
            )
        if not self.max_days > 0 or self.max_steps < 1:
            raise ValueError(
                f"max_days must allow at least one {self.period} s step, got {self.max_days}"
            )
        if not (self.sigma > 0 and self.speed > 0 and self.max_turn_rate > 0 and self.period > 0):
            raise ValueError(
                "sigma, speed, max_turn_rate and period must be positive, got "
                f"{self.sigma}, {self.speed}, {self.max_turn_rate} and {self.period}"
            )
        if self.max_turn_rate * self.period > 1.0:  # the Taylor series of arc_steps
            raise ValueError(
                f"max_turn_rate * period must be at most 1 rad a step, got "
                f"{self.max_turn_rate * self.period}: lower max_turn_rate or period"
            )
        if self.batch_runs < 1 or self.block_elements < 1:
            raise ValueError(
                f"batch_runs and block_elements must be >= 1, got {self.batch_runs} "
                f"and {self.block_elements}"
            )

    @property
    def max_steps(self) -> int:
        """Control periods in max_days (a week: 1,814,400)."""
        return round(self.max_days * SECONDS_PER_DAY / self.period)


# ---- random actions -----------------------------------------------------------------------
def draw_uniform(rng: np.random.Generator, shape: tuple[int, int]) -> FloatArray:
    """Actions uniform on [-1, 1]."""
    return rng.uniform(-1.0, 1.0, size=shape)


def gaussian_draw(sigma: float) -> Draw:
    """Actions N(0, sigma), clipped to [-1, 1] as ObstaclesEnv clips out-of-range actions."""

    def draw(rng: np.random.Generator, shape: tuple[int, int]) -> FloatArray:
        actions = rng.standard_normal(size=shape)
        actions *= sigma
        return np.clip(actions, -1.0, 1.0, out=actions)

    return draw


def action_draw(distribution: str, sigma: float) -> Draw:
    """The action distribution of a row of table 7.4 by name."""
    if distribution == "uniform":
        return draw_uniform
    if distribution == "normal":
        return gaussian_draw(sigma)
    raise ValueError(f"distribution must be one of {DISTRIBUTIONS}, got {distribution!r}")


# ---- kinematics, many runs at once --------------------------------------------------------
def series_terms(max_angle: float) -> int:
    """Taylor terms of sin(x)/x and (1 - cos x)/x exact to rounding for |x| <= max_angle."""
    terms = 1
    # Alternating series with shrinking terms: the error is below the first omitted term.
    while max_angle ** (2 * terms) / math.factorial(2 * terms + 1) > SERIES_TOLERANCE:
        terms += 1
    return terms


def _even_series(u: FloatArray, coefficients: list[float]) -> FloatArray:
    """sum_n coefficients[n] * u**n by Horner's rule, in place on one array."""
    total = np.full_like(u, coefficients[-1])
    for coefficient in reversed(coefficients[:-1]):
        total *= u
        total += coefficient
    return total


def arc_steps(
    position: np.ndarray, heading: np.ndarray, turn_rates: FloatArray, speed: float, period: float
) -> tuple[np.ndarray, np.ndarray]:
    """Positions and headings after each of T control periods, for m runs at once.

    position: (m,) complex x + iy [m]; heading: (m,) complex unit e^(i theta);
    turn_rates: (T, m) rotation speeds [rad/s], each held for one period at ``speed``.
    Returns the (T, m) positions and headings at the end of every period.

    The exact arc of appendix B.1 (as kinematics.integrate_pose): turning by phi = w * period,
    the robot moves by speed * period * e^(i theta) * (sin(phi)/phi + i (1 - cos(phi))/phi).
    Both fractions come from their Taylor series: smooth at phi = 0 (no straight-line special
    case), exact to rounding in 7 terms at this robot's 1/3 rad a step, and cheaper than numpy's
    sin and cos (the whole simulation runs about twice as fast as with them).
    """
    phi = turn_rates * period
    u = phi * phi
    terms = series_terms(float(np.max(np.abs(phi), initial=0.0)))
    sin_over = _even_series(u, [(-1) ** n / math.factorial(2 * n + 1) for n in range(terms)])
    versin_over = _even_series(u, [(-1) ** n / math.factorial(2 * n + 2) for n in range(terms)])
    versin_over *= phi  # (1 - cos phi) / phi
    turn = np.empty(phi.shape, dtype=complex)  # e^(i phi) = cos phi + i sin phi
    turn.real = 1.0 - phi * versin_over
    turn.imag = phi * sin_over
    headings = np.multiply.accumulate(turn, axis=0)
    headings *= heading
    # Each period's move in the frame of the heading it started with.
    chord = np.empty(phi.shape, dtype=complex)
    chord.real = sin_over
    chord.imag = versin_over
    chord *= speed * period
    chord[0] *= heading
    chord[1:] *= headings[:-1]
    positions = np.cumsum(chord, axis=0, out=chord)
    positions += position
    return positions, headings


# ---- first arrivals -----------------------------------------------------------------------
@dataclass
class _Progress:
    """Throttled progress lines on stderr for one cell of the table."""

    label: str
    runs: int
    steps_per_day: float
    interval: float = 10.0  # [s] of wall time between lines
    last: float = 0.0

    def update(self, done: int, wandering: int) -> None:
        now = time.perf_counter()
        if now - self.last >= self.interval:
            self.last = now
            day = done / self.steps_per_day
            print(
                f"  {self.label}: day {day:4.1f}, {wandering} of {self.runs} runs still wandering",
                file=sys.stderr,
                flush=True,
            )


def _batch_arrivals(
    distance: float,
    runs: int,
    draw: Draw,
    protocol: HomingRandomProtocol,
    rng: np.random.Generator,
    progress: _Progress | None,
) -> np.ndarray:
    """First arrival steps of one batch; runs leave the batch as they reach the goal."""
    arrivals = np.full(runs, NEVER, dtype=np.int64)
    alive = np.arange(runs)
    position = np.full(runs, complex(-distance, 0.0))  # the goal is the origin, due east
    heading = np.ones(runs, dtype=complex)  # pointing at the goal (7.4.2)
    done = 0
    while done < protocol.max_steps and alive.size:
        steps = min(max(1, protocol.block_elements // alive.size), protocol.max_steps - done)
        rates = draw(rng, (steps, alive.size)) * protocol.max_turn_rate
        positions, headings = arc_steps(position, heading, rates, protocol.speed, protocol.period)
        inside = positions.real**2 + positions.imag**2 < protocol.goal_radius**2
        reached = inside.any(axis=0)
        arrivals[alive[reached]] = done + 1 + np.argmax(inside[:, reached], axis=0)
        position, heading = positions[-1, ~reached], headings[-1, ~reached]
        heading /= np.abs(heading)  # the product of many unit turns drifts off the unit circle
        alive = alive[~reached]
        done += steps
        if progress is not None:
            progress.update(done, alive.size)
    return arrivals


def first_arrivals(
    distance: float,
    draw: Draw,
    protocol: HomingRandomProtocol,
    rng: np.random.Generator,
    progress: _Progress | None = None,
) -> np.ndarray:
    """Control period at whose end each of protocol.runs runs first came within the goal
    radius, starting ``distance`` m from the goal and facing it; NEVER if not in max_steps."""
    arrivals = np.full(protocol.runs, NEVER, dtype=np.int64)
    for start in range(0, protocol.runs, protocol.batch_runs):
        stop = min(protocol.runs, start + protocol.batch_runs)
        arrivals[start:stop] = _batch_arrivals(
            distance, stop - start, draw, protocol, rng, progress
        )
    return arrivals


# ---- statistics ---------------------------------------------------------------------------
def summarise(arrivals: np.ndarray, period: float) -> dict[str, Any]:
    """Share reaching the goal (Wilson 95 % interval) and the time of the successful runs.

    Times are in hours: mean with its Student-t 95 % half-width (figure 7.18), median, and
    the longest; None where no run succeeded (and the half-width with a single success).
    """
    hours = arrivals[arrivals != NEVER] * period / SECONDS_PER_HOUR
    reached = len(hours)
    interval = stats.binomtest(reached, len(arrivals)).proportion_ci(method="wilson")
    summary: dict[str, Any] = {
        "runs": len(arrivals),
        "reached": reached,
        "share": 100.0 * reached / len(arrivals),
        "share_low": 100.0 * float(interval.low),
        "share_high": 100.0 * float(interval.high),
        "mean_hours": None,
        "mean_hours_ci": None,
        "median_hours": None,
        "max_hours": None,
    }
    if reached:
        mean, half = mean_ci(hours.tolist())
        summary.update(
            mean_hours=mean,
            mean_hours_ci=half if reached > 1 else None,
            median_hours=float(np.median(hours)),
            max_hours=float(hours.max()),
        )
    return summary


def run_cells(
    protocol: HomingRandomProtocol, seed: int, progress: bool = False
) -> list[dict[str, Any]]:
    """Every (distribution, distance) cell of table 7.4: its summary, in table order."""
    rng = np.random.default_rng(seed)
    steps_per_day = SECONDS_PER_DAY / protocol.period
    cells = []
    for distribution in DISTRIBUTIONS:
        draw = action_draw(distribution, protocol.sigma)
        for distance in protocol.distances:
            label = f"{distribution} {distance:g} m"
            start = time.perf_counter()
            meter = _Progress(label, protocol.runs, steps_per_day, last=start) if progress else None
            arrivals = first_arrivals(distance, draw, protocol, rng, meter)
            cell = {"distribution": distribution, "distance": distance}
            cell.update(summarise(arrivals, protocol.period))
            cells.append(cell)
            if progress:
                print(
                    f"  {label}: {cell['reached']} of {protocol.runs} reached the goal "
                    f"({time.perf_counter() - start:.1f} s)",
                    file=sys.stderr,
                    flush=True,
                )
    return cells


# ---- report -------------------------------------------------------------------------------
def paper_share(distribution: str, distance: float) -> float | None:
    """Table 7.4's share [%] for this cell, None for a distance it has no column for."""
    if distance not in TABLE_7_4_DISTANCES:
        return None
    return TABLE_7_4[distribution][TABLE_7_4_DISTANCES.index(distance)]


def _hours(value: float | None, width: int = 6, decimals: int = 2) -> str:
    return f"{value:{width}.{decimals}f}" if value is not None else " " * (width - 1) + "-"


def print_table(cells: list[dict[str, Any]], protocol: HomingRandomProtocol) -> None:
    days = f"{protocol.max_days:g} simulated day(s)"
    print(
        f"\nhoming with random actions: {protocol.runs} runs per cell, up to {days} "
        f"({protocol.max_steps:,} periods of {protocol.period:.3g} s); open floor, no obstacles, "
        "no give-up distance"
    )
    print("\ntable 7.4: runs reaching the goal [%]")
    print(f"  {'policy':<8s} {'start':>5s} {'ours':>6s} {'95 % interval':>15s} {'table 7.4':>10s}")
    for cell in cells:
        paper = paper_share(cell["distribution"], cell["distance"])
        interval = f"[{cell['share_low']:5.1f}, {cell['share_high']:5.1f}]"
        inside = paper is not None and cell["share_low"] <= paper <= cell["share_high"]
        mark = "" if paper is None else ("  inside" if inside else "  outside")
        print(
            f"  {cell['distribution'].capitalize():<8s} {cell['distance']:4g}m "
            f"{cell['share']:6.1f} {interval:>15s} {'' if paper is None else f'{paper:10.1f}'}"
            f"{mark}"
        )
    print("\nfigure 7.18: time to the goal of the successful runs [hours]")
    print(
        f"  {'policy':<8s} {'start':>5s} {'reached':>8s} {'mean ± 95 %':>16s} {'median':>7s} "
        f"{'longest':>8s}"
    )
    for cell in cells:
        half = cell["mean_hours_ci"]
        mean = f"{_hours(cell['mean_hours'])} ± {_hours(half, 5)}"
        print(
            f"  {cell['distribution'].capitalize():<8s} {cell['distance']:4g}m "
            f"{cell['reached']:8d} {mean:>16s} {_hours(cell['median_hours'], 7, 3)} "
            f"{_hours(cell['max_hours'], 8)}"
        )
    print(
        "  dissertation (7.4.2's text; the figure is missing from our copy): at 1 m the mean is"
        "\n  significantly above 45 min (0.75 h), at 2 m over 6 h; the 95 % intervals are very"
        "\n  wide, about 8 h."
    )


COLOURS = {"normal": "tab:blue", "uniform": "tab:orange"}
OFFSETS = {"normal": -0.04, "uniform": 0.04}  # [m] side by side, so the error bars do not hide


def _plot_times(ax: Any, cells: list[dict[str, Any]]) -> None:
    """Figure 7.18: the mean time of the successful runs with its 95 % interval."""
    for distribution in DISTRIBUTIONS:
        rows = [
            c for c in cells if c["distribution"] == distribution and c["mean_hours"] is not None
        ]
        x = np.array([c["distance"] for c in rows]) + OFFSETS[distribution]
        mean = np.array([c["mean_hours"] for c in rows])
        half = np.array([c["mean_hours_ci"] or 0.0 for c in rows])
        colour = COLOURS[distribution]
        ax.errorbar(x, mean, yerr=half, marker="o", capsize=4, color=colour, label=distribution)
    # The figure is missing from our text: what 7.4.2 says of it, as markers.
    ax.axhline(0.75, color="grey", linestyle=":", label="7.4.2: 1 m mean significantly > 45 min")
    ax.plot([2.0], [6.0], "k^", label="7.4.2: 2 m mean > 6 h")
    ax.set_ylim(bottom=0.0)  # a t-interval of skewed times can pass 0; times cannot
    ax.set_ylabel("time to the goal [hours]")
    ax.set_title("Successful runs: mean time, 95 % interval (fig. 7.18)")


def _plot_shares(ax: Any, cells: list[dict[str, Any]]) -> None:
    """Table 7.4: the share reaching the goal, ours with its Wilson 95 % interval."""
    for distribution in DISTRIBUTIONS:
        rows = [c for c in cells if c["distribution"] == distribution]
        x = np.array([c["distance"] for c in rows]) + OFFSETS[distribution]
        share = np.array([c["share"] for c in rows])
        low = share - np.array([c["share_low"] for c in rows])
        high = np.array([c["share_high"] for c in rows]) - share
        colour = COLOURS[distribution]
        ax.errorbar(
            x,
            share,
            yerr=[low, high],
            marker="o",
            capsize=4,
            color=colour,
            label=f"{distribution} (ours)",
        )
        ax.plot(
            TABLE_7_4_DISTANCES,
            TABLE_7_4[distribution],
            "x--",
            color=colour,
            label=f"{distribution} (table 7.4)",
        )
    ax.set_ylim(0.0, 100.0)
    ax.set_ylabel("runs reaching the goal [%]")
    ax.set_title("Reached the goal in time (table 7.4)")


def plot_figure(
    cells: list[dict[str, Any]], path: str | Path, protocol: HomingRandomProtocol
) -> None:
    """Figure 7.18 beside table 7.4, as PNG."""
    import matplotlib

    matplotlib.use("Agg")  # files only: no display on servers and CI
    import matplotlib.pyplot as plt

    figure, (times, shares) = plt.subplots(1, 2, figsize=(10, 4))
    _plot_times(times, cells)
    _plot_shares(shares, cells)
    for ax in (times, shares):
        ax.set_xticks(protocol.distances)
        ax.set_xlabel("start distance from the goal, facing it [m]")
        ax.legend(fontsize=8)
    figure.suptitle(
        f"Homing with random actions: {protocol.runs} runs per point, "
        f"up to {protocol.max_days:g} simulated days"
    )
    save_figure(figure, path)


# ---- the bench ----------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--runs",
        type=int,
        default=HomingRandomProtocol.runs,
        help="runs per start distance and distribution (7.4.2 does not give its count)",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the random actions")
    parser.add_argument(
        "--max-days",
        type=float,
        default=HomingRandomProtocol.max_days,
        help="simulated days before a run fails (7.4.2: one week)",
    )
    parser.add_argument(
        "--sigma",
        type=float,
        default=HomingRandomProtocol.sigma,
        help="std of the Gaussian actions in [-1, 1] (ours: the uniform's, 1/sqrt(3))",
    )
    parser.add_argument("--plot", metavar="PNG", help="write figure 7.18 and table 7.4 as PNG")


def run(args: argparse.Namespace) -> dict[str, Any]:
    protocol = HomingRandomProtocol(runs=args.runs, max_days=args.max_days, sigma=args.sigma)
    start = time.perf_counter()
    print(
        f"homing-random: {len(DISTRIBUTIONS)} distributions x {len(protocol.distances)} "
        f"distances x {protocol.runs} runs, up to {protocol.max_days:g} days each",
        file=sys.stderr,
        flush=True,
    )
    cells = run_cells(protocol, args.seed, progress=True)
    print_table(cells, protocol)
    if args.plot:
        plot_figure(cells, args.plot, protocol)
    return {
        "cells": cells,
        "table_7_4": {"distances": list(TABLE_7_4_DISTANCES), **TABLE_7_4},
        "figure_7_18_text": FIGURE_7_18_TEXT,
        "seconds": time.perf_counter() - start,
        "config": {"seed": args.seed, "max_steps": protocol.max_steps, **asdict(protocol)},
    }


BENCHES = [
    Bench(
        name="homing-random",
        help="homing with random rotation speeds only: share of runs reaching the goal within "
        "a simulated week from 1, 2, 3 m and their mean time (7.4.2, table 7.4, figure 7.18)",
        add_arguments=add_arguments,
        run=run,
    )
]
