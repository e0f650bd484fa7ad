"""What mountain-car's greedy policy can be read from HEDGER's store: its points given exact
values (value iteration's Q*), against other layouts of as many points (Smart 2002, 4.5-4.6,
7.1 and table 7.2)."""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from learner.experiments.benches import Bench
from learner.experiments.evaluation import summarize
from learner.experiments.fixed_policies import run_on_grid
from learner.experiments.mountain_car import (
    LEARNERS,
    MountainCarProtocol,
    demonstrated_agent,
    evaluate,
    make_hedger,
)
from learner.experiments.mountain_car_regret import check_checkpoints
from learner.experiments.optimal import (
    GreedyPolicy,
    ValueIterationConfig,
    optimal_policy,
    summary_figures,
)
from learner.experiments.runner import run_learning_episode
from learner.experiments.seeds import add_seed_arguments, seed_range, seeds_label
from learner.experiments.statistics import mean_ci, save_figure
from learner.hedger import Hedger
from learner.jaql import Phase
from learner.types import FloatArray
from sim.mountain_car import MountainCarEnv, MountainCarParams

MEASURES = ("reward", "goal_reward", "wall_hits", "steps", "success", "non_default")
"""What each layout's greedy runs report (mountain_car.evaluate)."""

Layout = Callable[[FloatArray, np.random.Generator], FloatArray]
"""(the learned store's (x, v, a) rows, a generator) -> as many (x, v, a) rows, laid out anew."""


def _ends(states: FloatArray) -> FloatArray:
    """Each state twice, once at each end of the force range."""
    pushes = np.repeat([[-1.0], [1.0]], len(states), axis=0)
    return np.column_stack([np.tile(states, (2, 1)), pushes])


def learned_states_both_ends(points: FloatArray, rng: np.random.Generator) -> FloatArray:
    """Half the learned states, drawn at random, each with a = -1 and a = +1."""
    chosen = rng.choice(len(points), size=len(points) // 2, replace=False)
    return _ends(points[chosen, :2])


def learned_states_two_random_forces(points: FloatArray, rng: np.random.Generator) -> FloatArray:
    """Half the learned states, each with two forces drawn uniformly from [-1, 1]."""
    chosen = rng.choice(len(points), size=len(points) // 2, replace=False)
    states = np.tile(points[chosen, :2], (2, 1))
    return np.column_stack([states, rng.uniform(-1.0, 1.0, len(states))])


def learned_states_one_random_force(points: FloatArray, rng: np.random.Generator) -> FloatArray:
    """Every learned state, its force redrawn uniformly from [-1, 1]."""
    return np.column_stack([points[:, :2], rng.uniform(-1.0, 1.0, len(points))])


def grid_states_both_ends(points: FloatArray, rng: np.random.Generator) -> FloatArray:
    """A square grid over the whole state space, each state with a = -1 and a = +1."""
    world = MountainCarParams()
    side = max(2, math.isqrt(len(points) // 2))
    x, v = np.meshgrid(
        np.linspace(world.min_position, world.goal_position, side),
        np.linspace(-world.max_speed, world.max_speed, side),
        indexing="ij",
    )
    return _ends(np.column_stack([x.ravel(), v.ravel()]))


def uniform_random(points: FloatArray, rng: np.random.Generator) -> FloatArray:
    """(x, v, a) drawn uniformly over the whole input space, one force per state."""
    world = MountainCarParams()
    n = len(points)
    return np.column_stack(
        [
            rng.uniform(world.min_position, world.goal_position, n),
            rng.uniform(-world.max_speed, world.max_speed, n),
            rng.uniform(-1.0, 1.0, n),
        ]
    )


LAYOUTS: dict[str, Layout] = {
    "learned states, a = -1 and +1": learned_states_both_ends,
    "learned states, two random forces each": learned_states_two_random_forces,
    "learned states, one random force each": learned_states_one_random_force,
    "grid states, a = -1 and +1": grid_states_both_ends,
    "uniform random (x, v, a)": uniform_random,
}
"""The other layouts, each of as many points as the learned store and valued by Q*."""

LEARNED = "learned store, learned values"
LEARNED_EXACT = "learned store, Q* values"


def store_with_values(
    points: FloatArray,
    values: FloatArray,
    like: Hedger,
    protocol: MountainCarProtocol,
    learner: str,
    read_weights: tuple[float, ...] | None = None,
) -> Hedger:
    """A HEDGER of the learner's settings holding exactly these points and values, with the
    reward range (so the Q bounds) of ``like``; ``read_weights``, if given, replace the
    learner's distance weights on (x, v, a)."""
    settings = dict(LEARNERS[learner])
    if read_weights is not None:
        settings["input_weights"] = read_weights
    store = make_hedger(MountainCarEnv(), protocol, **settings)
    store.reward_range = like.reward_range
    store.add_points(points, values)
    return store


def exact_values(points: FloatArray, optimum: GreedyPolicy) -> FloatArray:
    """Q*(x, v, a) at each (x, v, a) row."""
    return optimum.action_values(points[:, 0], points[:, 1], points[:, 2:3])[:, 0]


def read_layouts(
    learned: Hedger,
    protocol: MountainCarProtocol,
    optimum: GreedyPolicy,
    learner: str,
    rng: np.random.Generator,
    read_weights: tuple[float, ...] | None = None,
) -> dict[str, dict[str, float]]:
    """Greedy runs from the 100 grid starts for the learned store and each layout, every
    store read with ``read_weights`` if given (else the learner's own)."""
    points, values = learned.stored()

    def read(rows: FloatArray, row_values: FloatArray) -> dict[str, float]:
        store = store_with_values(rows, row_values, learned, protocol, learner, read_weights)
        return evaluate(store, protocol)

    # Read with its own weights, the learned store is the learner itself.
    found = {LEARNED: evaluate(learned, protocol) if read_weights is None else read(points, values)}
    found[LEARNED_EXACT] = read(points, exact_values(points, optimum))
    for name, layout in LAYOUTS.items():
        laid = layout(points, rng)
        found[name] = {**read(laid, exact_values(laid, optimum)), "points": len(laid)}
    found[LEARNED]["points"] = found[LEARNED_EXACT]["points"] = len(points)
    return found


def run_seed(
    seed: int,
    checkpoints: list[int],
    learner: str,
    optimum: GreedyPolicy,
    protocol: MountainCarProtocol,
    read_weights: tuple[float, ...] | None = None,
) -> list[dict[str, Any]]:
    """One seed trained as ``jaql bench mountain-car`` trains it, read at each checkpoint."""
    training_env, agent = demonstrated_agent(seed, protocol, learner)
    rng = np.random.default_rng(seed)
    done, found = 0, []
    for checkpoint in checkpoints:
        while done < checkpoint:
            run_learning_episode(training_env, agent, Phase.TWO, protocol.max_steps)
            done += 1
        layouts = read_layouts(agent.value_function, protocol, optimum, learner, rng, read_weights)
        found.append({"runs": checkpoint, "layouts": layouts})
        print_seed_checkpoint(seed, found[-1])
    return found


def print_seed_checkpoint(seed: int, point: dict[str, Any]) -> None:
    print(f"  seed {seed} after {point['runs']} phase-two runs:", flush=True)
    for name, row in point["layouts"].items():
        print(
            f"    {name:40s} {row['points']:6d} points: reward {row['reward']:5.2f} "
            f"steps {row['steps']:6.1f} success {row['success']:5.1f} %",
            flush=True,
        )


def summarise(per_seed: list[list[dict[str, Any]]]) -> list[dict[str, Any]]:
    """Per checkpoint and layout: each measure's mean and 95 % interval over the seeds."""
    summary = []
    for points in zip(*per_seed, strict=True):
        rows = {}
        for name in points[0]["layouts"]:
            row: dict[str, float] = {}
            for measure in (*MEASURES, "points"):
                mean, half = mean_ci([p["layouts"][name][measure] for p in points])
                row[measure], row[f"{measure}_ci"] = mean, half
            rows[name] = row
        summary.append({"runs": points[0]["runs"], "layouts": rows})
    return summary


def print_summary(summary: list[dict[str, Any]], optimum_row: dict[str, float]) -> None:
    for point in summary:
        print(f"\nafter {point['runs']} phase-two runs, means over the seeds:")
        print(f"  {'store':40s} {'points':>7s} {'reward':>13s} {'steps':>14s} {'success':>15s}")
        for name, row in point["layouts"].items():
            print(
                f"  {name:40s} {row['points']:7.0f} {row['reward']:6.2f} ± {row['reward_ci']:4.2f} "
                f"{row['steps']:6.1f} ± {row['steps_ci']:5.1f} {row['success']:6.1f} ± "
                f"{row['success_ci']:4.1f} %"
            )
    print(
        f"  {'value iteration (the best possible)':40s} {'':7s} {optimum_row['reward']:6.2f}"
        f"        {optimum_row['steps']:6.1f}         {optimum_row['success']:6.1f} %"
    )


def plot_layouts(
    summary: list[dict[str, Any]], optimum_row: dict[str, float], path: str | Path, title: str
) -> None:
    """Reward and success of each store at the last checkpoint, as PNG bars with intervals,
    beside value iteration's (dashed)."""
    import matplotlib

    matplotlib.use("Agg")  # files only: no display on servers and CI
    import matplotlib.pyplot as plt

    rows = summary[-1]["layouts"]
    names = list(rows)
    where = np.arange(len(names))
    figure, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for axis, measure, label in (
        (axes[0], "reward", "reward"),
        (axes[1], "success", "success (%)"),
    ):
        means = [rows[n][measure] for n in names]
        errors = [rows[n][f"{measure}_ci"] for n in names]
        axis.barh(where, means, xerr=errors, color=["tab:gray", "tab:blue"] + ["tab:green"] * 5)
        axis.axvline(optimum_row[measure], color="black", linestyle="--", label="value iteration")
        axis.set_xlabel(f"{label} after {summary[-1]['runs']} phase-two runs")
        axis.invert_yaxis()
    axes[0].set_yticks(where, names, fontsize=8)
    axes[0].legend(fontsize=8, loc="lower right")
    save_figure(figure, path, title)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--learner", choices=sorted(LEARNERS), default="hedger")
    add_seed_arguments(parser, 4, "--first-seed 4 --seeds 4 runs seeds 4-7")
    parser.add_argument(
        "--at",
        type=int,
        nargs="+",
        default=[100],
        help="phase-two runs after which to read the stores (increasing, e.g. --at 100 500)",
    )
    parser.add_argument(
        "--grid", type=int, default=301, help="value iteration's points per state variable"
    )
    parser.add_argument(
        "--read-weights",
        type=float,
        nargs=3,
        metavar=("X", "V", "A"),
        help="read every store with these distance weights on (x, v, a) instead of the "
        "learner's (training keeps the learner's), e.g. --read-weights 1 2 0.03",
    )
    parser.add_argument("--workers", type=int, default=2, help="processes running seeds")
    parser.add_argument("--plot", metavar="PATH", help="write the last checkpoint as PNG")


def run(args: argparse.Namespace) -> dict[str, Any]:
    check_checkpoints(args.at)
    read_weights = None if args.read_weights is None else tuple(args.read_weights)
    if read_weights is not None and not all(math.isfinite(w) and w > 0 for w in read_weights):
        raise ValueError(
            f"--read-weights must be three finite numbers > 0, got {args.read_weights}; "
            "pass e.g. --read-weights 1 2 0.03"
        )
    seeds = seed_range(args)
    if args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    start = time.perf_counter()
    protocol = MountainCarProtocol(runs=args.at[-1])
    print(
        f"mountain-car stores, {args.learner}, {seeds_label(args)}, read after {args.at} "
        "phase-two runs; value iteration for Q* ...",
        flush=True,
    )
    # Solved once here; each worker gets the solution instead of solving it again.
    _, optimum = optimal_policy("velocity_penalty", ValueIterationConfig(grid=args.grid))
    optimum_row = summary_figures(summarize(run_on_grid(optimum)))
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        futures = [
            pool.submit(run_seed, seed, args.at, args.learner, optimum, protocol, read_weights)
            for seed in seeds
        ]
        per_seed = [future.result() for future in futures]
    summary = summarise(per_seed)
    print_summary(summary, optimum_row)
    if args.plot:
        title = f"Mountain-car: greedy policies read from stores valued by Q* ({seeds_label(args)})"
        if read_weights is not None:
            title += f", read with distance weights {read_weights} on (x, v, a)"
        plot_layouts(summary, optimum_row, args.plot, title)
    return {
        "checkpoints": summary,
        "per_seed": per_seed,
        "optimal": optimum_row,
        "seconds": time.perf_counter() - start,
        "config": {
            "learner": args.learner,
            "seeds": list(seeds),
            "at": args.at,
            "read_weights": read_weights,
            "value_iteration": {"grid": args.grid},
            **asdict(protocol),
        },
    }


BENCHES = [
    Bench(
        "mountain-car-store",
        "greedy policies HEDGER reads from stores valued exactly by value iteration's Q*: the "
        "learned store's points against other layouts of as many points (4.5-4.6, 7.1)",
        add_arguments,
        run,
    )
]
