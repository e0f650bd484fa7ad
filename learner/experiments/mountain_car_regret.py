"""Where mountain-car's greedy policy loses value: every greedy step against value
iteration's Q* (Smart 2002, 7.1 and table 7.2; appendix A.1's reward)."""

from __future__ import annotations

import argparse
import itertools
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from learner.experiments.benches import Bench
from learner.experiments.evaluation import EvaluationResult, steps_to_goal
from learner.experiments.mountain_car import (
    ALL_LEARNERS,
    MountainCarProtocol,
    demonstrated_agent,
)
from learner.experiments.optimal import (
    GreedyPolicy,
    ValueIterationConfig,
    optimal_policy,
    step_batch,
)
from learner.experiments.runner import GreedyStep, evaluate_greedy, run_learning_episode
from learner.experiments.statistics import save_figure
from learner.jaql import Phase, ValueFunction
from learner.types import FloatArray, IntArray
from sim.mountain_car import EVALUATION_STARTS, MountainCarEnv

REGIONS: tuple[tuple[str, float, float], ...] = (
    ("wall", -math.inf, -0.9),
    ("left slope", -0.9, -0.5),
    ("valley", -0.5, 0.0),
    ("right slope", 0.0, 0.3),
    ("near the top", 0.3, math.inf),
)
"""Bands of position x [m] the steps are grouped by: (name, low, high), low <= x < high."""

TOP = REGIONS[-1][1]
"""[m] The last region's start: there, states moving right are where braking can lower the
arrival speed."""

COMPARED_ACTIONS = 9
"""Forces, evenly spaced over [-1, 1], at which Q* and the learned Q are compared."""

EXTRA_SWING = 30
"""[steps] More than this over the optimum's run from the same start counts as an extra
swing: half a period of the car's oscillation in the valley is about 30-40 steps."""

WORST_STARTS = 5
"""Starts listed by how far their greedy run exceeds the optimum's."""


@dataclass(frozen=True)
class OptimumRuns:
    """Value iteration's greedy runs from the 100 grid starts."""

    positions: FloatArray  # (n,) x before every step of every run
    steps: IntArray  # (100,) steps counted as table 7.1 counts them (steps_to_goal)


def run_optimum(optimum: GreedyPolicy, max_steps: int) -> OptimumRuns:
    """The optimum's runs from the grid starts, all at once through ``step_batch``: the same
    dynamics and action set it was solved on, acting as ``GreedyPolicy.__call__`` does."""
    x, v = (np.array(column, dtype=float) for column in np.asarray(EVALUATION_STARTS).T)
    running = np.ones(len(x), dtype=bool)
    steps = np.zeros(len(x), dtype=np.int64)
    positions: list[FloatArray] = []
    for _ in range(max_steps):
        if not running.any():
            break
        rows = np.flatnonzero(running)
        positions.append(x[rows].copy())
        chosen = optimum.actions[np.argmax(optimum.action_values(x[rows], v[rows]), axis=1)]
        step = step_batch(optimum.params, x[rows], v[rows], chosen)
        x[rows], v[rows] = step.position, step.velocity
        arrived = step.terminated
        steps[rows[~arrived]] += 1  # the arriving step is not counted (steps_to_goal)
        running[rows[arrived]] = False
    return OptimumRuns(np.concatenate(positions), steps)


@dataclass(frozen=True)
class GreedyTrace:
    """Every step of the greedy runs from the 100 grid starts, in the order taken: the runs
    interleave, and each run's own steps are in order."""

    start: IntArray  # (n,) which start each step belongs to
    states: FloatArray  # (n, 2) (x, v) before the step
    actions: FloatArray  # (n,) the greedy action taken
    learned_values: FloatArray  # (n,) the learner's value of that action (its greedy value)
    rewards: FloatArray  # (n,)
    own_returns: FloatArray  # (n,) discounted return of the greedy run from this step on
    totals: FloatArray  # (100,) each run's total reward
    steps: IntArray  # (100,) steps each run took
    success: FloatArray  # (100,) 1.0 where the run reached the goal
    arrival_speeds: FloatArray  # (successes,) |v| on arrival


def trace_greedy(value_function: ValueFunction, protocol: MountainCarProtocol) -> GreedyTrace:
    """The greedy runs of ``mountain_car.evaluate`` (``runner.evaluate_greedy`` from the 100
    grid starts), recording every step."""
    seen: list[GreedyStep] = []
    found = evaluate_greedy(
        lambda: MountainCarEnv(max_steps=protocol.max_steps),
        value_function,
        [{"state": s} for s in EVALUATION_STARTS],
        protocol.max_steps,
        on_step=seen.append,
    ).result
    # The steps arrive interleaved across the runs; each run's own steps stay in order.
    start = np.array([step.start for step in seen], dtype=np.int64)
    rewards = np.array([step.reward for step in seen])
    arrivals = [abs(float(step.next_observation[1])) for step in seen if step.reached_goal]
    return GreedyTrace(
        start,
        np.array([step.observation for step in seen], dtype=float).reshape(-1, 2),
        np.array([float(np.asarray(step.action).reshape(-1)[0]) for step in seen]),
        np.array([step.value for step in seen]),
        rewards,
        discounted_returns(start, rewards, protocol.gamma),
        found.total_reward,
        found.steps,
        found.success.astype(float),
        np.array(arrivals),
    )


def discounted_returns(start: IntArray, rewards: FloatArray, gamma: float) -> FloatArray:
    """Each step's discounted return to the end of its own run (steps of a run in order)."""
    returns = np.zeros(len(rewards))
    following: dict[int, float] = {}
    for i in range(len(rewards) - 1, -1, -1):
        run = int(start[i])
        following[run] = rewards[i] + gamma * following.get(run, 0.0)
        returns[i] = following[run]
    return returns


def compare_with_optimum(
    trace: GreedyTrace,
    value_function: ValueFunction,
    optimum: GreedyPolicy,
    optimum_runs: OptimumRuns,
) -> dict[str, Any]:
    """Regret against Q* by region, values against V* and the run's own return, steps against
    the optimum's own runs, and the action preference near the top."""
    x, v = trace.states[:, 0], trace.states[:, 1]
    forces = np.linspace(-1.0, 1.0, COMPARED_ACTIONS)
    q_star = optimum.action_values(x, v, forces)  # (n, A)
    q_taken = optimum.action_values(x, v, trace.actions[:, None])[:, 0]
    v_star = np.maximum(q_star.max(axis=1), q_taken)  # the learner's own action may beat all A
    regret = v_star - q_taken
    starts = len(trace.totals)
    regions = []
    for name, low, high in REGIONS:
        band = (x >= low) & (x < high)
        regions.append(
            {
                "region": name,
                "x_low": low if math.isfinite(low) else None,  # JSON has no infinity
                "x_high": high if math.isfinite(high) else None,
                "steps": int(band.sum()),
                "optimal_steps": int(
                    ((optimum_runs.positions >= low) & (optimum_runs.positions < high)).sum()
                ),
                "regret_per_start": float(regret[band].sum() / starts),
                "value": _mean(trace.learned_values[band]),
                "optimal_value": _mean(v_star[band]),
                "own_return": _mean(trace.own_returns[band]),
            }
        )
    return {
        "reward": float(trace.totals.mean()),
        "transitions": float(trace.steps.mean()),  # per run, the arrival included
        "success": 100.0 * float(trace.success.mean()),
        "arrival_speed": _mean(trace.arrival_speeds),
        "regret_per_start": float(regret.sum() / starts),
        "excess_steps": excess_steps(trace, optimum_runs),
        "regions": regions,
        "near_top": near_top(trace, value_function, q_star, forces),
    }


def excess_steps(trace: GreedyTrace, optimum_runs: OptimumRuns) -> dict[str, Any]:
    """Each start's counted steps (a failure counts all 200) over the optimum's from the same
    start: their quantiles, the share of starts with an extra swing, and the worst starts."""
    evaluated = EvaluationResult(trace.totals, trace.steps, trace.success > 0)
    excess = steps_to_goal(evaluated) - optimum_runs.steps
    worst = np.argsort(-excess, kind="stable")[:WORST_STARTS]
    return {
        "mean": float(excess.mean()),
        "quantiles": {str(q): float(np.percentile(excess, q)) for q in (10, 25, 50, 75, 90)},
        "extra_swing_share": 100.0 * float(np.mean(excess > EXTRA_SWING)),
        "extra_swing_steps_per_start": float(np.where(excess > EXTRA_SWING, excess, 0).mean()),
        "worst": [
            {"start": np.asarray(EVALUATION_STARTS[i]).tolist(), "excess": int(excess[i])}
            for i in worst
        ],
    }


def near_top(
    trace: GreedyTrace, value_function: ValueFunction, q_star: FloatArray, forces: FloatArray
) -> dict[str, Any]:
    """At visited states beyond TOP moving right: how much braking (-1) beats pushing (+1)
    by Q* and by the learner, and Q against the action where braking gains most by Q*."""
    x, v = trace.states[:, 0], trace.states[:, 1]
    rows = np.flatnonzero((x >= TOP) & (v > 0))
    if len(rows) == 0:
        return {"steps": 0}
    states = trace.states[rows]
    ends = np.array([[-1.0], [1.0]])
    brake = value_function.predict(states, np.repeat(ends[:1], len(rows), axis=0)).values
    push = value_function.predict(states, np.repeat(ends[1:], len(rows), axis=0)).values
    star_gain = q_star[rows, 0] - q_star[rows, -1]
    learned_gain = np.asarray(brake) - np.asarray(push)
    example = int(rows[np.argmax(star_gain)])  # where braking matters most
    learned = value_function.predict(
        np.repeat(trace.states[example : example + 1], len(forces), axis=0), forces[:, None]
    ).values
    return {
        "steps": len(rows),
        "braking_gain_optimal": float(star_gain.mean()),
        "braking_gain_learned": float(learned_gain.mean()),
        "share_wrong_way": 100.0 * float(np.mean((star_gain > 0) & (learned_gain < 0))),
        "mean_action": float(trace.actions[rows].mean()),
        "example": {
            "state": trace.states[example].tolist(),
            "actions": forces.tolist(),
            "q_optimal": q_star[example].tolist(),
            "q_learned": np.asarray(learned, dtype=float).tolist(),
        },
    }


def _mean(values: FloatArray) -> float | None:
    return float(np.mean(values)) if len(values) else None


def train_and_compare(
    learner: str,
    seed: int,
    checkpoints: list[int],
    protocol: MountainCarProtocol,
    optimum: GreedyPolicy,
) -> list[dict[str, Any]]:
    """One seed of the mountain-car bench's training, compared with Q* at each checkpoint
    (phase-two runs done)."""
    optimum_runs = run_optimum(optimum, protocol.max_steps)
    training_env, agent = demonstrated_agent(seed, protocol, learner)
    value_function = agent.value_function
    done, found = 0, []
    for checkpoint in checkpoints:
        while done < checkpoint:
            run_learning_episode(training_env, agent, Phase.TWO, protocol.max_steps)
            done += 1
        trace = trace_greedy(value_function, protocol)
        compared = compare_with_optimum(trace, value_function, optimum, optimum_runs)
        found.append({"runs": checkpoint, **compared})
        print_checkpoint(found[-1])
    return found


def print_checkpoint(point: dict[str, Any]) -> None:
    speed = point["arrival_speed"]
    print(
        f"after {point['runs']} phase-two runs: reward {point['reward']:.3f}, "
        f"{point['success']:.0f} % success, arrival speed "
        f"{'-' if speed is None else f'{speed:.4f}'}, regret {point['regret_per_start']:.3f}"
        " a start",
        flush=True,
    )
    header = ("steps", "VI's", "regret", "value", "V*", "own")
    print(f"  {'region':14s} " + " ".join(f"{name:>7s}" for name in header))
    for row in point["regions"]:
        cells = [row[k] for k in ("value", "optimal_value", "own_return")]
        shown = " ".join("      -" if c is None else f"{c:7.3f}" for c in cells)
        counts = f"{row['steps']:7d} {row['optimal_steps']:7d}"
        print(f"  {row['region']:14s} {counts} {row['regret_per_start']:7.3f} {shown}")
    excess = point["excess_steps"]
    quantiles = ", ".join(f"{q}th {value:+.0f}" for q, value in excess["quantiles"].items())
    print(
        f"  steps over value iteration's from the same start: mean {excess['mean']:+.1f} "
        f"({quantiles}); {excess['extra_swing_share']:.0f} % of starts take an extra swing "
        f"(> {EXTRA_SWING} over), {excess['extra_swing_steps_per_start']:.1f} steps a start",
        flush=True,
    )
    top = point["near_top"]
    if top["steps"]:
        print(
            f"  near the top, moving right ({top['steps']} steps): Q*(-1) - Q*(+1) "
            f"{top['braking_gain_optimal']:+.3f}, learned {top['braking_gain_learned']:+.3f}; "
            f"learned prefers pushing where Q* brakes at {top['share_wrong_way']:.0f} %",
            flush=True,
        )


def plot_comparison(points: list[dict[str, Any]], path: str | Path, title: str) -> None:
    """Values against V* by region at each checkpoint, and Q against the action at the state
    near the top where braking gains most by Q* (the last checkpoint), as PNG."""
    import matplotlib

    matplotlib.use("Agg")  # files only: no display on servers and CI
    import matplotlib.pyplot as plt

    figure, (left, right) = plt.subplots(1, 2, figsize=(10, 3.8))
    names = [name for name, _, _ in REGIONS]
    where = np.arange(len(names))
    width = 0.8 / (len(points) + 1)
    optimal = [row["optimal_value"] for row in points[-1]["regions"]]
    left.bar(where, [np.nan if o is None else o for o in optimal], width, label="V* (last)")
    for i, point in enumerate(points, start=1):
        values = [np.nan if r["value"] is None else r["value"] for r in point["regions"]]
        left.bar(where + i * width, values, width, label=f"learned, {point['runs']} runs")
    left.set_xticks(where + 0.4 - width / 2, names, rotation=20)
    left.set_ylabel("value along the greedy runs")
    left.legend(fontsize=7, loc="upper left")
    example = points[-1]["near_top"].get("example")
    if example is not None:
        actions = np.array(example["actions"])
        for key, label in (("q_optimal", "Q*"), ("q_learned", "learned Q")):
            q = np.array(example[key])
            right.plot(actions, q - q.max(), marker="o", label=label)
        x, v = example["state"]
        right.set_title(f"Q against the action at x = {x:.2f}, v = {v:.3f}", fontsize=9)
        right.set_xlabel("force")
        right.set_ylabel("Q minus its maximum")
        right.legend(fontsize=8)
    save_figure(figure, path, title)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--learner", choices=sorted(ALL_LEARNERS), default="hedger")
    parser.add_argument("--seed", type=int, default=0, help="the training seed")
    parser.add_argument(
        "--at",
        type=int,
        nargs="+",
        default=[50, 100, 200],
        help="phase-two runs after which to compare (increasing, e.g. --at 50 100 200)",
    )
    parser.add_argument(
        "--grid", type=int, default=301, help="value iteration's points per state variable"
    )
    defaults = MountainCarProtocol()
    parser.add_argument("--epsilon", type=float, default=defaults.epsilon)
    parser.add_argument("--sigma", type=float, default=defaults.sigma)
    parser.add_argument(
        "--trace-decay",
        type=float,
        default=defaults.trace_decay,
        help="lambda of the reverse cache's lambda-returns, as in jaql bench mountain-car "
        "(ours; 0, the default, is the dissertation's one-step backups)",
    )
    parser.add_argument(
        "--explore-hold",
        type=int,
        default=defaults.explore_hold,
        help="steps an exploratory push lasts, as in jaql bench mountain-car (ours; 1, the "
        "default, is a fresh one at every exploratory step)",
    )
    parser.add_argument("--plot", metavar="PATH", help="write the comparison as PNG")


def check_checkpoints(checkpoints: list[int]) -> None:
    if (
        not checkpoints
        or checkpoints[0] < 0
        or any(b <= a for a, b in itertools.pairwise(checkpoints))
    ):
        raise ValueError(
            f"--at must be increasing phase-two run counts >= 0, got {checkpoints}; "
            "pass e.g. --at 50 100 200"
        )


def run(args: argparse.Namespace) -> dict[str, Any]:
    check_checkpoints(args.at)
    if args.seed < 0:
        raise ValueError(f"--seed must be >= 0, got {args.seed}")
    start = time.perf_counter()
    config = ValueIterationConfig(grid=args.grid)
    protocol = MountainCarProtocol(
        runs=args.at[-1],
        epsilon=args.epsilon,
        sigma=args.sigma,
        trace_decay=args.trace_decay,
        explore_hold=args.explore_hold,
    )
    print(f"value iteration on a {args.grid} x {args.grid} grid ...", flush=True)
    _, optimum = optimal_policy("velocity_penalty", config)
    print(f"mountain-car, {args.learner}, seed {args.seed}, compared after {args.at} runs")
    points = train_and_compare(args.learner, args.seed, args.at, protocol, optimum)
    if args.plot:
        title = f"Mountain-car, {args.learner} (seed {args.seed}) against value iteration"
        plot_comparison(points, args.plot, title)
    return {
        "checkpoints": points,
        "seconds": time.perf_counter() - start,
        "config": {
            "learner": args.learner,
            "seed": args.seed,
            "at": args.at,
            "value_iteration": asdict(config),
            **asdict(protocol),
        },
    }


BENCHES = [
    Bench(
        "mountain-car-regret",
        "one mountain-car seed's greedy runs, step by step against value iteration's Q*: "
        "regret and values by region, the action preference near the top (7.1, table 7.2)",
        add_arguments,
        run,
    )
]
