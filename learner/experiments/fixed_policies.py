"""Fixed-policy benches: table 7.1's simple policies, table 7.3's optimum (Smart 2002, 7.1, 7.2)."""

from __future__ import annotations

import argparse

import numpy as np

from learner.experiments.benches import Bench
from learner.experiments.evaluation import (
    EvaluationResult,
    EvaluationSummary,
    Policy,
    evaluate_policy,
    summarize,
)
from sim.line_car import START_STATE, LineCarEnv
from sim.mountain_car import EVALUATION_STARTS, MountainCarEnv
from sim.policies.line_car import optimal_line_car_action
from sim.policies.mountain_car import (
    ALWAYS_LEFT,
    ALWAYS_RIGHT,
    DO_NOTHING,
    RandomDiscretePolicy,
)

MAX_STEPS = 200  # section 6.1.1 and appendix A.2
RANDOM_REPEATS = 10  # evaluations of the random policy averaged into its row

TABLE_7_1: dict[str, EvaluationSummary] = {
    "random": EvaluationSummary(-0.62, 152.06, 26.0),
    "always_left": EvaluationSummary(-1.54, 176.54, 12.0),
    "do_nothing": EvaluationSummary(-0.77, 153.53, 25.0),
    "always_right": EvaluationSummary(0.12, 72.07, 80.0),
}
"""Table 7.1's fixed-policy rows: (reward, steps, success %)."""

ROW_LABELS = {
    "random": "Random",
    "always_left": "Always Left",
    "do_nothing": "Do Nothing",
    "always_right": "Always Right",
}

TABLE_7_3_OPTIMAL = -1.4293
"""Table 7.3's total reward of the optimal line-car policy."""


def run_on_grid(policy: Policy) -> EvaluationResult:
    """Table 7.1's protocol: one run from each of the 100 grid starts, at most 200 steps."""
    env = MountainCarEnv(max_steps=MAX_STEPS)
    return evaluate_policy(env, policy, EVALUATION_STARTS, MAX_STEPS)


def evaluate_on_grid(policy: Policy) -> EvaluationSummary:
    """run_on_grid's three figures (reward, steps, success)."""
    return summarize(run_on_grid(policy))


def mean_summary(summaries: list[EvaluationSummary]) -> EvaluationSummary:
    """Field-by-field mean of several summaries."""
    return EvaluationSummary(*np.mean(np.array(summaries), axis=0).tolist())


def fixed_policy_rows(
    seed: int = 0, random_repeats: int = RANDOM_REPEATS
) -> dict[str, EvaluationSummary]:
    """Table 7.1's fixed-policy rows, keyed as in ``TABLE_7_1``.

    The random row is the mean of ``random_repeats`` evaluations over the grid, all drawing
    their actions from one generator seeded with ``seed``; the other rows are deterministic.
    Steps are counted as the dissertation does (``evaluation.steps_to_goal``).
    """
    if random_repeats < 1:
        raise ValueError(f"random_repeats must be at least 1, got {random_repeats}")
    random_policy = RandomDiscretePolicy(np.random.default_rng(seed))
    return {
        "random": mean_summary([evaluate_on_grid(random_policy) for _ in range(random_repeats)]),
        "always_left": evaluate_on_grid(ALWAYS_LEFT),
        "do_nothing": evaluate_on_grid(DO_NOTHING),
        "always_right": evaluate_on_grid(ALWAYS_RIGHT),
    }


def format_rows(rows: dict[str, EvaluationSummary]) -> str:
    """A table of the measured rows beside table 7.1's."""
    lines = [
        f"{'policy':<13} {'reward':>7} {'steps':>7} {'success':>8}   "
        f"{'(7.1 reward':>11} {'steps':>7} {'success)':>8}"
    ]
    for key, row in rows.items():
        paper = TABLE_7_1[key]
        lines.append(
            f"{ROW_LABELS[key]:<13} {row.mean_reward:>7.2f} {row.mean_steps:>7.2f} "
            f"{row.success_percent:>7.0f}%   {paper.mean_reward:>11.2f} "
            f"{paper.mean_steps:>7.2f} {paper.success_percent:>7.0f}%"
        )
    return "\n".join(lines)


def add_fixed_policy_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``jaql bench fixed-policies``."""
    parser.add_argument("--seed", type=int, default=0, help="seed of the random policy")
    parser.add_argument(
        "--random-repeats",
        type=int,
        default=RANDOM_REPEATS,
        metavar="K",
        help=f"grid evaluations averaged into the random row (default {RANDOM_REPEATS})",
    )


def run_fixed_policies(args: argparse.Namespace) -> dict:
    """Print table 7.1's fixed-policy rows beside the dissertation's; return them for JSON."""
    rows = fixed_policy_rows(seed=args.seed, random_repeats=args.random_repeats)
    print(
        "Mountain-car fixed policies, 100 grid starts, 200 steps "
        f"(random: mean of {args.random_repeats} evaluations, seed {args.seed})"
    )
    print(format_rows(rows))
    return {
        "rows": {
            key: {
                "reward": row.mean_reward,
                "steps": row.mean_steps,
                "success": row.success_percent,
            }
            for key, row in rows.items()
        }
    }


def line_car_optimal_reward(max_steps: int = MAX_STEPS) -> float:
    """Total reward of ``a = -(sqrt(2) v + p)`` from A.2's start over ``max_steps`` steps."""
    env = LineCarEnv(max_steps=max_steps)
    result = evaluate_policy(env, optimal_line_car_action, np.array([START_STATE]), max_steps)
    return float(result.total_reward[0])


def run_line_car_optimal(args: argparse.Namespace) -> dict:
    """Print the optimal line-car policy's total reward beside table 7.3's; return it."""
    total = line_car_optimal_reward()
    print("Line-car, optimal policy a = -(sqrt(2) v + p), from p = 1, v = 0, 200 steps")
    print(f"{'total reward':<13} {total:>8.4f}   (table 7.3: {TABLE_7_3_OPTIMAL:.4f})")
    return {"total_reward": total}


BENCHES = [
    Bench(
        name="fixed-policies",
        help="table 7.1: random, always-left, do-nothing and always-right on mountain-car",
        add_arguments=add_fixed_policy_arguments,
        run=run_fixed_policies,
    ),
    Bench(
        name="line-car-optimal",
        help="table 7.3: total reward of the closed-form optimal line-car policy",
        add_arguments=lambda parser: None,
        run=run_line_car_optimal,
    ),
]
