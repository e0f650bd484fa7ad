"""Line-car with JAQL: 50 training runs from p = 1, v = 0, no phase one (Smart 2002, 7.2).

``jaql bench line-car`` repeats the experiment over seeds and prints the final greedy total
reward as mean ± 3 standard deviations, the bounds of table 7.3, beside the table's rows and
our optimal policy's total measured in the same run.
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from learner.experiments.benches import Bench
from learner.experiments.fixed_policies import TABLE_7_3_OPTIMAL, line_car_optimal_reward
from learner.experiments.runner import evaluate_greedy, run_learning_episode
from learner.experiments.seeds import add_seed_arguments, seed_range, seeds_label
from learner.experiments.statistics import curve_summary, plot_curves
from learner.hedger import Hedger, HedgerParams
from learner.jaql import JaqlAgent, JaqlParams, Phase, check_explore_hold
from sim.line_car import START_STATE, LineCarEnv

TABLE_7_3: dict[str, tuple[float, float]] = {
    # method: (total reward, its 3-sigma bound); JAQL over 50 experiments, the rest over 36
    "CMAC": (-3.51, 0.45),
    "Instance-based": (-3.56, 0.71),
    "Non-uniform": (-2.52, 0.45),
    "JAQL": (-3.08, 0.46),
}
"""Table 7.3's learners after 50 training runs (Santamaria, Sutton and Ram's three, and JAQL)."""

SIGMAS = 3  # table 7.3's error bounds are three standard deviations of the sample
MIN_K = 5  # algorithm 7's least k: the input dimension (p, v, a) plus 2


@dataclass(frozen=True)
class LineCarProtocol:
    """Section 7.2's protocol; the exploration is ours (7.2 does not state it)."""

    runs: int = 50  # training runs, every one from p = 1, v = 0
    evaluate_every: int = 1  # training runs between greedy evaluations from p = 1, v = 0
    max_steps: int = 200  # steps of every run (A.2)
    gamma: float = 0.99
    alpha: float = 0.2
    epsilon: float = 0.1  # exploration probability (ours)
    sigma: float = 0.1  # [m/s^2] std of the noise on an exploratory action (ours)
    k: int = 30  # LWR neighbours (ours: 7.2 does not say; see make_hedger)
    prefer_confident: bool = True  # confident values first in the greedy search (ours)
    explore_hold: int = 1  # [steps] an exploratory push lasts this long (ours; JaqlParams)

    def __post_init__(self) -> None:
        if self.runs < 1 or self.evaluate_every < 1 or self.max_steps < 1:
            raise ValueError(
                f"runs, evaluate_every and max_steps must be >= 1, got {self.runs}, "
                f"{self.evaluate_every} and {self.max_steps}"
            )
        if self.k < MIN_K:
            raise ValueError(f"k must be >= {MIN_K} (the inputs (p, v, a) plus 2), got {self.k}")
        if not 0 <= self.epsilon <= 1:
            raise ValueError(f"epsilon must be in [0, 1], got {self.epsilon}; e.g. --epsilon 0.1")
        if not self.sigma >= 0:
            raise ValueError(f"sigma must be >= 0 [m/s^2], got {self.sigma}; e.g. --sigma 0.1")
        check_explore_hold(self.explore_hold, "--explore-hold 5")


LINE_CAR_HEDGER: dict[str, Any] = {"bandwidth_cv_radius": True}
"""HEDGER settings beyond the protocol's. The per-leaf bandwidth's cross-validation predicts
as algorithm 7 does, with the kappa radius. Plain LOOCV, now that it estimates every leaf
(commit b413598), picked bandwidths at the bottom of the range, and 4 of seeds 0-9 left the
track (docs/results-line-car.md)."""


def make_hedger(env: LineCarEnv, protocol: LineCarProtocol) -> Hedger:
    """HEDGER over (p, v, a), every feature on.

    The rewards are all negative: the Q bounds always include the terminal value 0, so the
    observed reward range works (no declared bounds), and the horizon gives the n-step
    bound; the -50 exit widens Q_min once it has been seen.

    k = 30 and ``prefer_confident`` are ours, chosen on seeds 0-9 (docs/results-line-car.md).
    Every line-car value is negative, so the default 0 for an unsure action is the best value
    a state can have: as printed, algorithm 9 then picks unsure pushes, and a traced run that
    left the box did so. With k = 10 the confident values near the edge swung between -0.5 and
    -23 across the actions.
    """
    params = HedgerParams(
        k=protocol.k,
        alpha=protocol.alpha,
        gamma=protocol.gamma,
        horizon=protocol.max_steps,
        prefer_confident=protocol.prefer_confident,
        **LINE_CAR_HEDGER,
    )
    space, actions = env.observation_space, env.action_space
    return Hedger(space.low, space.high, actions.low, actions.high, params)


def evaluate(hedger: Hedger, protocol: LineCarProtocol) -> dict[str, float]:
    """One greedy run from p = 1, v = 0: total reward, steps, non-default share (%)."""
    found = evaluate_greedy(
        lambda: LineCarEnv(max_steps=protocol.max_steps),
        hedger,
        [{"state": START_STATE}],
        protocol.max_steps,
    )
    return {
        "reward": float(found.result.total_reward[0]),
        "steps": float(found.result.steps[0]),
        "non_default": 100 * found.non_default_share,
    }


def make_agent(hedger: Hedger, env: LineCarEnv, protocol: LineCarProtocol, seed: int) -> JaqlAgent:
    """A JAQL agent without a supplied policy: 7.2 has no phase one and no fallback."""
    return JaqlAgent(
        hedger,
        env.action_space.low,
        env.action_space.high,
        np.random.default_rng(seed),
        JaqlParams(
            epsilon=protocol.epsilon, sigma=protocol.sigma, explore_hold=protocol.explore_hold
        ),
    )


def run_seed(
    seed: int, protocol: LineCarProtocol, progress: bool = False
) -> list[dict[str, float]]:
    """One experiment: phase-two runs from the start state; the curve of greedy evaluations
    (one before learning, then one every evaluate_every runs)."""
    env = LineCarEnv(max_steps=protocol.max_steps)
    hedger = make_hedger(env, protocol)
    agent = make_agent(hedger, env, protocol, seed)
    start = {"state": START_STATE}
    curve = [{"runs": 0, **evaluate(hedger, protocol)}]
    for run in range(1, protocol.runs + 1):
        run_learning_episode(env, agent, Phase.TWO, protocol.max_steps, options=start)
        if run % protocol.evaluate_every == 0 or run == protocol.runs:
            curve.append({"runs": run, **evaluate(hedger, protocol)})
            if progress:
                point = curve[-1]
                print(
                    f"  seed {seed} run {run:3d}: reward {point['reward']:8.3f} steps "
                    f"{point['steps']:5.0f} non-default {point['non_default']:5.1f}% "
                    f"({len(hedger)} points)",
                    flush=True,
                )
    return curve


def final_rewards(curves: list[list[dict[str, float]]]) -> list[float]:
    """Each experiment's total reward at its last evaluation."""
    return [curve[-1]["reward"] for curve in curves]


def table_rows(finals: list[float], optimal: float) -> list[tuple[str, str, str]]:
    """(method, our figure, table 7.3's figure) rows, bounds as mean ± 3 sigma."""
    mean = float(np.mean(finals))
    spread = SIGMAS * float(np.std(finals, ddof=1)) if len(finals) > 1 else 0.0
    rows = [("Optimal", f"{optimal:8.4f}", f"{TABLE_7_3_OPTIMAL:8.4f}")]
    for method, (reward, bound) in TABLE_7_3.items():
        ours = f"{mean:8.2f} ± {spread:.2f}" if method == "JAQL" else ""
        rows.append((method, ours, f"{reward:8.2f} ± {bound:.2f}"))
    return rows


def print_table(
    curves: list[list[dict[str, float]]], optimal: float, protocol: LineCarProtocol
) -> None:
    finals = final_rewards(curves)
    steps = [curve[-1]["steps"] for curve in curves]
    print(
        f"\nline-car after {protocol.runs} training runs, {len(curves)} experiment(s), "
        "bounds ± 3 sigma"
    )
    print(f"  {'method':<15s} {'ours':>18s} {'table 7.3':>18s}")
    for method, ours, paper in table_rows(finals, optimal):
        print(f"  {method:<15s} {ours:>18s} {paper:>18s}")
    inside = sum(s == protocol.max_steps for s in steps)
    print(
        f"  final greedy runs that stayed in the box for all {protocol.max_steps} steps: "
        f"{inside} of {len(steps)}"
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--runs", type=int, default=50, help="training runs per experiment")
    add_seed_arguments(parser, 50, "--first-seed 10 --seeds 40 runs seeds 10-49 alone")
    parser.add_argument("--workers", type=int, default=2, help="processes running seeds")
    parser.add_argument(
        "--evaluate-every", type=int, default=1, help="training runs between evaluations"
    )
    parser.add_argument("--k", type=int, default=LineCarProtocol.k, help="LWR neighbours")
    parser.add_argument(
        "--epsilon",
        type=float,
        default=LineCarProtocol.epsilon,
        help="exploration probability (ours: 7.2 does not state it)",
    )
    parser.add_argument(
        "--sigma",
        type=float,
        default=LineCarProtocol.sigma,
        help="exploration noise on the greedy action [m/s^2]",
    )
    parser.add_argument(
        "--explore-hold",
        type=int,
        default=LineCarProtocol.explore_hold,
        help="steps an exploratory push lasts (ours; 1 draws a fresh one at every "
        "exploratory step, as the dissertation does)",
    )
    parser.add_argument(
        "--prefer-confident",
        action=argparse.BooleanOptionalAction,
        default=LineCarProtocol.prefer_confident,
        help="rank confident values above unsure ones in the greedy search (off: algorithm 9 "
        "as printed)",
    )
    parser.add_argument("--plot", metavar="PATH", help="write the learning curves as PNG")


def run(args: argparse.Namespace) -> dict[str, Any]:
    seeds = seed_range(args)
    if args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    protocol = LineCarProtocol(
        runs=args.runs,
        evaluate_every=args.evaluate_every,
        k=args.k,
        prefer_confident=args.prefer_confident,
        epsilon=args.epsilon,
        sigma=args.sigma,
        explore_hold=args.explore_hold,
    )
    start = time.perf_counter()
    print(
        f"line-car, {args.seeds} seed(s) x {args.runs} training runs, k = {protocol.k}, "
        f"prefer_confident {protocol.prefer_confident}, epsilon {protocol.epsilon}, "
        f"sigma {protocol.sigma}, exploration held {protocol.explore_hold} step(s)",
        flush=True,
    )
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        futures = [pool.submit(run_seed, seed, protocol, True) for seed in seeds]
        curves = [future.result() for future in futures]
    optimal = line_car_optimal_reward(protocol.max_steps)
    print_table(curves, optimal, protocol)
    summary = curve_summary(curves)
    if args.plot:
        plot_curves(summary, args.plot, f"Line-car, JAQL ({seeds_label(args)})")
    finals = final_rewards(curves)
    return {
        "curve": summary,
        "final_rewards": finals,
        "final_mean": float(np.mean(finals)),
        "final_3sigma": SIGMAS * float(np.std(finals, ddof=1)) if len(finals) > 1 else 0.0,
        "optimal": optimal,
        "table_7_3": {"Optimal": TABLE_7_3_OPTIMAL, **TABLE_7_3},
        "seconds": time.perf_counter() - start,
        "config": {"seeds": args.seeds, "first_seed": args.first_seed, **asdict(protocol)},
    }


BENCHES = [
    Bench(
        "line-car",
        "JAQL on line-car: 50 training runs from p = 1, v = 0, no phase one; final total "
        "reward beside table 7.3 (7.2, figure 7.8)",
        add_arguments,
        run,
    )
]
