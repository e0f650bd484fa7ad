"""Supplied policies and reference optima on the robot tasks (Smart 2002, sections 7.3, 7.4).

``jaql bench robot-policies`` runs the demonstrator stand-ins and the true-pose oracles on the
simulated corridor and obstacle worlds and prints their run lengths beside the dissertation's
figures for the real robot; ``--plot`` also draws each world with its laser scan.
"""

from __future__ import annotations

import argparse
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np

from learner.experiments.benches import Bench
from learner.experiments.evaluation import run_from_options
from sim.corridor import EVALUATION_STARTS as CORRIDOR_STARTS
from sim.corridor import CorridorEnv
from sim.obstacles import EVALUATION_STARTS as OBSTACLE_STARTS
from sim.obstacles import ObstaclesEnv
from sim.policies.base import SuppliedPolicy
from sim.policies.corridor import (
    JoystickCorridorDriver,
    OracleCorridorController,
    ProportionalCorridorController,
)
from sim.policies.homing import HomingDriver, OracleHomingController


class PolicyRuns(NamedTuple):
    """Run lengths of one policy on one task."""

    label: str
    steps: list[int]  # steps of every run, successful or not
    success: list[bool]
    dissertation: str  # the figure the dissertation gives for the real robot

    def row(self) -> dict[str, Any]:
        good = [s for s, ok in zip(self.steps, self.success, strict=True) if ok]
        return {
            "runs": len(self.steps),
            "success": 100.0 * float(np.mean(self.success)),
            "mean_steps": float(np.mean(good)) if good else None,
            "best_steps": int(min(good)) if good else None,
        }


def run_policy(
    env: gym.Env, policy: SuppliedPolicy, option_list: list[dict], max_steps: int
) -> tuple[list[int], list[bool]]:
    """One run of the policy for each set of reset options."""
    steps, success = [], []
    for options in option_list:
        policy.begin_episode()
        result = run_from_options(env, policy, options, max_steps)
        steps.append(result[1])
        success.append(result[2])
    return steps, success


def corridor_runs(seed: int, demonstrations: int) -> list[PolicyRuns]:
    """Oracle from the five evaluation poses; the two demonstrators from random starts."""
    env = CorridorEnv()
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    evaluation = [{"evaluation": i} for i in range(len(CORRIDOR_STARTS))]
    random_starts: list[dict] = [{} for _ in range(demonstrations)]
    cap = env.params.max_steps
    rows = []
    table: list[tuple[str, SuppliedPolicy, list[dict], str]] = [
        (
            "oracle (true pose), 5 evaluation poses",
            OracleCorridorController(env),
            evaluation,
            "joystick 'optimal' 72.1 steps (7.3.1)",
        ),
        (
            "example policy v_r = alpha*theta",
            ProportionalCorridorController(rng),
            random_starts,
            "mean 110.12, best 92 (7.3.1)",
        ),
        (
            "joystick stand-in with wiggles",
            JoystickCorridorDriver(env, rng),
            random_starts,
            "mean 189.1, best 154, optimum 105, longer corridor (7.3.2)",
        ),
    ]
    for label, policy, options, quoted in table:
        steps, success = run_policy(env, policy, options, cap)
        rows.append(PolicyRuns(label, steps, success, quoted))
    return rows


def obstacle_runs(seed: int, n_obstacles: int, demonstrations: int) -> list[PolicyRuns]:
    """Oracle from the ten evaluation set-ups; the demonstrator from random starts."""
    env = ObstaclesEnv(n_obstacles=n_obstacles)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    evaluation = [{"evaluation": i} for i in range(len(OBSTACLE_STARTS))]
    driver = HomingDriver(env, rng)
    cap = env.params.max_steps
    rows = []
    for label, policy, options in (
        ("oracle (true pose), 10 evaluation set-ups", OracleHomingController(env), evaluation),
        ("joystick stand-in with wiggles", driver, [{} for _ in range(demonstrations)]),
    ):
        steps, success = run_policy(env, policy, options, cap)
        rows.append(PolicyRuns(label, steps, success, "joystick runs (7.4)"))
    return rows


def print_rows(title: str, rows: list[PolicyRuns]) -> None:
    print(f"\n{title}")
    print(f"  {'policy':44s} {'runs':>4s} {'success':>8s} {'mean':>7s} {'best':>5s}  dissertation")
    for runs in rows:
        r = runs.row()
        mean = f"{r['mean_steps']:7.1f}" if r["mean_steps"] is not None else "    n/a"
        best = f"{r['best_steps']:5d}" if r["best_steps"] is not None else "  n/a"
        print(
            f"  {runs.label:44s} {r['runs']:4d} {r['success']:7.0f}% {mean} {best}  "
            f"{runs.dissertation}"
        )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seed", type=int, default=0, help="seed of starts and demonstrators")
    parser.add_argument("--runs", type=int, default=30, help="demonstration runs per policy")
    parser.add_argument("--plot", metavar="PATH", help="write a top-down PNG of both worlds")


def run(args: argparse.Namespace) -> dict:
    if args.runs < 1:
        raise ValueError(f"--runs must be at least 1, got {args.runs}")
    figures: dict[str, Any] = {}
    corridor = corridor_runs(args.seed, args.runs)
    print_rows("Corridor (7.3): steps to the goal region, 10 m x 2 m corridor", corridor)
    figures["corridor"] = {r.label: r.row() for r in corridor}
    for n in (0, 1, 2):
        rows = obstacle_runs(args.seed, n, args.runs)
        print_rows(f"Obstacles (7.4), {n} obstacle(s): steps to the goal", rows)
        figures[f"obstacles_{n}"] = {r.label: r.row() for r in rows}
    if args.plot:
        from learner.experiments.pictures import draw_robot_worlds

        draw_robot_worlds(args.plot, seed=args.seed)
    return figures


BENCHES: list[Bench] = [
    Bench(
        name="robot-policies",
        help="demonstrators and true-pose oracles on the corridor and obstacle worlds (7.3, 7.4)",
        add_arguments=add_arguments,
        run=run,
    )
]
