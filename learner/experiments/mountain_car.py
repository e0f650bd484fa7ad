"""Mountain-car with JAQL: 10 demonstrations, then phase-two runs (Smart 2002, 6.1.1, 7.1)."""

from __future__ import annotations

import argparse
import functools
import pickle
import time
from collections.abc import Callable
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from learner.baselines import (
    Cmac,
    CmacParams,
    LocallyWeightedAverage,
    LwaParams,
    TabularParams,
    TabularQ,
)
from learner.experiments.benches import Bench
from learner.experiments.evaluation import reward_parts, summarize
from learner.experiments.runner import evaluate_greedy, run_learning_episode
from learner.experiments.seeds import add_seed_arguments, seed_range, seeds_label
from learner.experiments.statistics import curve_summary, plot_curves, print_curve
from learner.hedger import Hedger, HedgerParams
from learner.jaql import JaqlAgent, JaqlParams, Phase, ValueFunction, check_explore_hold
from learner.returns import check_trace_decay
from sim.mountain_car import (
    DEMONSTRATION_START,
    EVALUATION_STARTS,
    MountainCarEnv,
    MountainCarParams,
)
from sim.policies.mountain_car import EnergyPumpingDriver


@dataclass(frozen=True)
class MountainCarProtocol:
    """Section 6.1.1's protocol; exploration is ours (the dissertation does not state it)."""

    demonstrations: int = 10  # phase-one runs from rest at the valley bottom
    runs: int = 500  # phase-two training runs, from uniformly random states
    evaluate_every: int = 10  # phase-two runs between evaluations on the 100-start grid
    max_steps: int = 200
    gamma: float = 0.99
    alpha: float = 0.2
    # Exploration is ours (the dissertation does not state it). 4 seeds x 50 runs: epsilon
    # 0.2 / sigma 0.5 ends at 93.8 % success, 64.9 steps; 0.1 / 0.2 at 83.0 %, 76.6 steps;
    # less (0.1 / 0.05, or none) erodes the demonstrated policy to 30-80 %. With the
    # "hedger" learner below, seeds 100-101 x 100 runs: 0.2 / 0.5 ends at 81.0 %, 75.4
    # steps; 0.3 / 1.0 at 86.0 %, 68.7 steps; 0.5 / 1.0 at 84.5 %, 69.2 steps.
    epsilon: float = 0.3  # exploration probability
    sigma: float = 1.0  # [force units] exploration noise on the greedy action
    trace_decay: float = 0.0  # lambda of the reverse cache's lambda-returns (ours; 0 is the
    # dissertation's one-step backups; JaqlParams.trace_decay). Every learner takes it, so a
    # comparison between approximators stays one of the approximators alone
    explore_hold: int = 1  # [steps] an exploratory push lasts this long (ours; 1 is a fresh
    # Gaussian at every exploratory step; JaqlParams.explore_hold)

    def __post_init__(self) -> None:
        check_trace_decay(self.trace_decay, "--trace-decay 0.9")
        check_explore_hold(self.explore_hold, "--explore-hold 5")


def make_hedger(env: MountainCarEnv, protocol: MountainCarProtocol, **overrides: Any) -> Hedger:
    """HEDGER over (x, v, a) with the protocol's alpha and gamma and the n-step bound."""
    params = HedgerParams(
        alpha=protocol.alpha, gamma=protocol.gamma, horizon=protocol.max_steps, **overrides
    )
    space, actions = env.observation_space, env.action_space
    return Hedger(space.low, space.high, actions.low, actions.high, params)


class ActionPenalty(gym.Wrapper):
    """Figure 7.2's action-penalty reward for training: -1 a step, -2 on hitting the left
    wall, 0 on reaching the goal. A gymnasium.Wrapper rather than a RewardWrapper, whose
    reward() hook sees only the reward: a goal reached at full speed pays 0, the same as an
    ordinary step, so the step's terminated flag and info["hit_wall"] are needed."""

    def __init__(
        self, env: gym.Env, step: float = -1.0, wall: float = -2.0, goal: float = 0.0
    ) -> None:
        super().__init__(env)
        self.rewards = (step, wall, goal)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        observation, _, terminated, truncated, info = self.env.step(action)
        step, wall, goal = self.rewards
        reward = goal if terminated else wall if info.get("hit_wall", False) else step
        return observation, reward, terminated, truncated, info


HEDGER_WEIGHTS = (1.0, 2.0, 3.0)  # 4.5.2's distance weights on (x, v, a): the velocity twice,
# the action three times (docs/results-mountain-car.md, "Mountain-car with JAQL")

BASELINES: dict[str, tuple[Callable[..., ValueFunction], Callable[..., Any]]] = {
    # name: (approximator, its parameters); both take the protocol's alpha and gamma
    "tabular": (TabularQ, TabularParams),  # 100 buckets per variable (7.1 footnote)
    "cmac": (Cmac, CmacParams),  # figure 7.1
    "cmac-penalty": (Cmac, CmacParams),  # figure 7.2: trained on ActionPenalty rewards
    "lwa": (LocallyWeightedAverage, LwaParams),  # figure 7.3
    # The averager with HEDGER's neighbourhood (the "hedger" learner's k = 30 and distance
    # weights), so that the comparison is only the approximator (docs/results-baselines.md)
    "lwa-weighted": (
        LocallyWeightedAverage,
        functools.partial(LwaParams, k=30, input_weights=HEDGER_WEIGHTS),
    ),
}

TRAINING_REWARDS: dict[str, Callable[[gym.Env], gym.Env]] = {"cmac-penalty": ActionPenalty}
"""Learners trained on another reward; evaluation always scores with the task's own."""


def make_value_function(
    learner: str, env: MountainCarEnv, protocol: MountainCarProtocol
) -> ValueFunction:
    """The approximator a learner name stands for: a HEDGER variant or a baseline (7.1)."""
    if learner in LEARNERS:
        return make_hedger(env, protocol, **LEARNERS[learner])
    if learner not in BASELINES:
        raise ValueError(f"unknown learner {learner!r}; choose one of {sorted(ALL_LEARNERS)}")
    approximator, params = BASELINES[learner]
    space, actions = env.observation_space, env.action_space
    return approximator(
        space.low,
        space.high,
        actions.low,
        actions.high,
        params(alpha=protocol.alpha, gamma=protocol.gamma),
    )


def evaluate(
    value_function: ValueFunction,
    protocol: MountainCarProtocol,
    world: MountainCarParams | None = None,
) -> dict[str, float]:
    """Greedy runs from the 100 grid starts: reward, steps, success %, non-default %, and the
    reward's two parts (reward = goal_reward - wall_hits). ``world`` (default: the task's)
    chooses the reward they are scored with."""
    starts = [{"state": s} for s in EVALUATION_STARTS]
    world = world if world is not None else MountainCarParams()
    found = evaluate_greedy(
        lambda: MountainCarEnv(world, max_steps=protocol.max_steps),
        value_function,
        starts,
        protocol.max_steps,
    )
    summary = summarize(found.result)
    return {
        "reward": summary.mean_reward,
        "steps": summary.mean_steps,
        "success": summary.success_percent,
        "non_default": 100 * found.non_default_share,
        **reward_parts(found.result, world.wall_reward),
    }


DRIVER_SEED_OFFSET = 10_000  # the demonstrator's generator is seeded with seed + this


def demonstrate(env: gym.Env, agent: JaqlAgent, protocol: MountainCarProtocol, seed: int) -> None:
    """Phase one (6.2): the energy-pumping stand-in drives from rest, the agent watches."""
    driver = EnergyPumpingDriver(np.random.default_rng(seed + DRIVER_SEED_OFFSET))
    for _ in range(protocol.demonstrations):
        run_learning_episode(
            env,
            agent,
            Phase.ONE,
            protocol.max_steps,
            demonstrator=driver,
            options={"state": DEMONSTRATION_START},
        )


def demonstrated_agent(
    seed: int, protocol: MountainCarProtocol, learner: str = "hedger"
) -> tuple[gym.Env, JaqlAgent]:
    """A seed's training world and its agent, after phase one (the demonstrations)."""
    rng = np.random.default_rng(seed)
    env = MountainCarEnv(max_steps=protocol.max_steps)
    env.reset(seed=seed)
    value_function = make_value_function(learner, env, protocol)
    training_env = TRAINING_REWARDS.get(learner, lambda plain: plain)(env)
    # Mountain-car's demonstrations were recorded runs: no fallback to the demonstrator.
    agent = JaqlAgent(
        value_function,
        env.action_space.low,
        env.action_space.high,
        rng,
        JaqlParams(
            epsilon=protocol.epsilon,
            sigma=protocol.sigma,
            trace_decay=protocol.trace_decay,
            explore_hold=protocol.explore_hold,
        ),
    )
    demonstrate(training_env, agent, protocol, seed)
    return training_env, agent


def run_seed(
    seed: int,
    protocol: MountainCarProtocol,
    learner: str = "hedger",
    progress: bool = False,
    evaluator: Executor | None = None,
) -> list[dict[str, float]]:
    """One learning experiment; the curve: one evaluation every evaluate_every runs.

    With an evaluator (a process pool), each evaluation runs there on a snapshot of the value
    function taken at its point in training, while training goes on: the same curve, with
    the evaluations on another core."""
    training_env, agent = demonstrated_agent(seed, protocol, learner)
    value_function = agent.value_function
    evaluations = [(0, _evaluation(value_function, protocol, evaluator))]
    curve: list[dict[str, float]] = []
    for run in range(1, protocol.runs + 1):
        run_learning_episode(training_env, agent, Phase.TWO, protocol.max_steps)
        if run % protocol.evaluate_every == 0:
            evaluations.append((run, _evaluation(value_function, protocol, evaluator)))
        _collect(evaluations, curve, seed, progress, wait=False)
    _collect(evaluations, curve, seed, progress, wait=True)
    return curve


def _evaluation(
    value_function: ValueFunction, protocol: MountainCarProtocol, evaluator: Executor | None
) -> Future:
    """evaluate() now, or on the evaluator with a snapshot taken now (training mutates the
    value function, and a pool pickles its arguments later, in another thread)."""
    if evaluator is None:
        done: Future = Future()
        done.set_result(evaluate(value_function, protocol))
        return done
    return evaluator.submit(evaluate_snapshot, pickle.dumps(value_function), protocol)


def evaluate_snapshot(snapshot: bytes, protocol: MountainCarProtocol) -> dict[str, float]:
    """evaluate() on a value function pickled in this process tree (never read from disk)."""
    return evaluate(pickle.loads(snapshot), protocol)


def _collect(
    evaluations: list[tuple[int, Future]],
    curve: list[dict[str, float]],
    seed: int,
    progress: bool,
    wait: bool,
) -> None:
    """Move finished evaluations, in order, from evaluations to the curve."""
    while evaluations and (wait or evaluations[0][1].done()):
        runs, future = evaluations.pop(0)
        curve.append({"runs": runs, **future.result()})
        if progress and runs > 0:
            point = curve[-1]
            print(
                f"  seed {seed} run {runs:4d}: reward {point['reward']:5.2f} steps "
                f"{point['steps']:6.1f} success {point['success']:5.1f}% "
                f"non-default {point['non_default']:5.1f}%",
                flush=True,
            )


LEARNERS: dict[str, dict[str, Any]] = {
    # Every feature on, LWA for unsure predictions (7.1), k = 30 and prefer_confident (unsure
    # LWA values never win the greedy search). Seeds 100-101 x 100 runs, epsilon 0.2 and
    # sigma 0.5: k = 15 ends at 71.5 % success, k = 30 at 86.0 %, k = 50 with
    # prefer_confident at 78.5 %, prefer_confident with k = 15 at 80.0 %. Distances along the
    # action count three times (4.5.2's per-dimension weights). On seeds 100-101 x 100 runs
    # no weight looked better (94.0 % against 86.0 %), but on seeds 0-5 it was not: 85.2 %
    # against 87.2 % at run 100, and at run 500 (seeds 0-3) 54 % against 69 %, two of the
    # four seeds collapsing to 30-32 %. Two seeds are too few to choose by. Velocity
    # weighted 2 (seeds 100-103 x 100 runs): 96.5 % success and 56.6 steps, against 86.0 %
    # and 68.7 steps on seeds 100-101 unweighted; weighted 3: 91.3 %, one seed falling to
    # 70 % at run 100; weighted 2, seeds 100-101 x 300 runs: 91.5-95.0 % from run 60 on.
    # Greedy runs that fail sit in the valley pushing against the slope: narrower
    # neighbourhoods along v keep the cars moving left apart from those moving right.
    # The fixed bandwidth (0.15, scaled), not per-leaf LOOCV: until commit b413598 leaves of
    # k points or fewer were never estimated, which with k = 30 and bags of 32 was almost
    # every leaf, so every setting above was measured with the bandwidth effectively fixed.
    # With the per-leaf bandwidth working (and its LOOCV predicting as algorithm 7 does),
    # seeds 0-3 x 500 runs collapsed to 25-31 % success by run 300-400
    # (docs/results-mountain-car.md).
    "hedger": {
        "input_weights": HEDGER_WEIGHTS,
        "k": 30,
        "prefer_confident": True,
        "auto_bandwidth": False,
    },
    # Neighbourhoods of nearby states and a smoothing that keeps their shape (ours; docs/
    # results-mountain-car.md, "Read with the action almost out of the distance"). With the action
    # weighted 3, the neighbours of (s, -1) and (s, +1) are mostly different points from a
    # wide spread of states, and the difference of their two fits is Q's curvature across
    # those states more than the force's effect: stores valued exactly by value iteration
    # read 0.31 (seeds 0-3, 500 runs). Weighted 0.03 they read 0.54. Learning with a small
    # action weight needs the shift smoothing: algorithm 8's pulls a neighbourhood that
    # spans the forces to one value and erases the force's effect (seeds 100-103 x 200 runs:
    # action weight 0.1 without the shift collapsed to 37.5 % success; with it 90.0 % and
    # reward 0.46, against 96.2 % and 0.04 for "hedger"). The velocity weighted 4 (6 gave
    # 91.0 % and 0.41; 2 collapsed to 51.0 %). Early phase two is worse: 34 % success at
    # run 20 on those seeds, against 100 %. On seeds 0-9 x 500 runs it earns 0.50 at run
    # 300, then 8 of the 10 seeds collapse: the greedy cars stop just short of the goal,
    # where the values have climbed past any possible return (hedger-shift-target). So
    # it is not the bench's default.
    "hedger-shift": {
        "input_weights": (1.0, 4.0, 0.1),
        "k": 30,
        "prefer_confident": True,
        "auto_bandwidth": False,
        "smoothing_shift": True,
    },
    # hedger-shift whose shift stops at each backup's target (ours;
    # docs/results-mountain-car.md, "What the collapse is"). hedger-shift's collapse is a car
    # stopping just short of the goal, where a state that leads to itself lifts its values
    # past any return: on seeds 100-103 x 500 runs this holds every seed (82 % success and
    # reward 0.42 at run 500), where hedger-shift lost seed 100 by run 400. On seeds 0-9 no
    # seed collapses either (0.39 and 78.3 % at run 500, still climbing; 0.52 and 88.5 % at
    # run 1000 on seeds 0-5), but it learns more slowly than hedger-shift.
    "hedger-shift-target": {
        "input_weights": (1.0, 4.0, 0.1),
        "k": 30,
        "prefer_confident": True,
        "auto_bandwidth": False,
        "smoothing_shift": True,
        "shift_stops_at_target": True,
    },
    # hedger-shift-target with the action weighted 0.5 instead of 0.1 (ours;
    # docs/results-mountain-car.md, "Figure 7.7 with the action weighted 0.5"). Weighted 0.1,
    # a neighbourhood spans every force, and phase two's first runs move the demonstrated
    # values of all of them at once: with lambda-returns and held exploration success dips
    # from 91.6 % after the demonstrations to 70.9 % at run 10. Chosen on seeds 100-103 x 20
    # runs (those additions on, against LWA with the same): at runs 10 and 20 the action
    # weighted 0.1 gave 73 % and 89 % success, 0.3 gave 90 % and 90 %, 0.5 gave 94 % and 92 %
    # with rewards 0.16 and 0.29, 1.0 gave 99 % but reward 0.01 at run 10, and 3.0 hit the
    # wall on half the starts (reward -0.14). On seeds 0-9 only its reward beats LWA's early
    # (87.4 % success at run 10, against LWA's 90.8 %); on fresh seeds 20-39, a test fixed
    # before it ran, all three do at runs 10 and 20. It meets table 7.2 from run 120.
    "hedger-shift-target-a0.5": {
        "input_weights": (1.0, 4.0, 0.5),
        "k": 30,
        "prefer_confident": True,
        "auto_bandwidth": False,
        "smoothing_shift": True,
        "shift_stops_at_target": True,
    },
    # An earlier stop's ablation (jaql bench ablation, 20 runs, then k = 15) found automatic
    # bandwidth worse; rerun on the learner above it finds no difference. This variant keeps
    # that stop's HEDGER (k = 15, the action weighted 3) with the fixed bandwidth (0.15 in
    # scaled units) instead; docs/results-mountain-car.md gives its figures.
    "hedger-fixed-bandwidth": {"input_weights": (1.0, 1.0, 3.0), "k": 15, "auto_bandwidth": False},
}
"""HEDGER variants: overrides of HedgerParams."""

ALL_LEARNERS = {**LEARNERS, **BASELINES}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--learner", choices=sorted(ALL_LEARNERS), default="hedger")
    parser.add_argument("--runs", type=int, default=500, help="phase-two training runs")
    add_seed_arguments(
        parser, 10, "--first-seed 8 --seeds 1 repeats seed 8 of the default run alone"
    )
    parser.add_argument("--workers", type=int, default=2, help="processes running seeds")
    parser.add_argument("--plot", metavar="PATH", help="write the learning curves as PNG")
    defaults = MountainCarProtocol()
    parser.add_argument(
        "--epsilon", type=float, default=defaults.epsilon, help="exploration probability"
    )
    parser.add_argument(
        "--sigma", type=float, default=defaults.sigma, help="exploration noise [force units]"
    )
    parser.add_argument(
        "--trace-decay",
        type=float,
        default=defaults.trace_decay,
        help="lambda of the reverse cache's lambda-returns (ours; 0, the default, backs up "
        "one step at a time as the dissertation does)",
    )
    parser.add_argument(
        "--explore-hold",
        type=int,
        default=defaults.explore_hold,
        help="steps an exploratory push lasts (ours; 1, the default, draws a fresh one at "
        "every exploratory step as the dissertation does; a burst starts with probability "
        "epsilon / hold)",
    )
    parser.add_argument(
        "--evaluation-workers",
        type=int,
        default=0,
        help="run the seeds one after another here and their evaluations in this many other "
        "processes (one seed on two cores: --seeds 1 --workers 1 --evaluation-workers 1)",
    )


def timed_seed(
    seed: int,
    protocol: MountainCarProtocol,
    learner: str,
    progress: bool,
    evaluator: Executor | None = None,
) -> tuple[list[dict[str, float]], float]:
    """run_seed and how many seconds it took (the demonstrations and evaluations included)."""
    start = time.perf_counter()
    curve = run_seed(seed, protocol, learner, progress, evaluator)
    return curve, time.perf_counter() - start


def run_all_seeds(
    args: argparse.Namespace, protocol: MountainCarProtocol
) -> list[tuple[list[dict[str, float]], float]]:
    """Every seed's (curve, seconds): seeds in --workers processes, or one after another
    here with their evaluations in --evaluation-workers processes."""
    seeds = seed_range(args)
    if args.evaluation_workers > 0:
        with ProcessPoolExecutor(max_workers=args.evaluation_workers) as evaluator:
            return [timed_seed(seed, protocol, args.learner, True, evaluator) for seed in seeds]
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        futures = [pool.submit(timed_seed, seed, protocol, args.learner, True) for seed in seeds]
        return [future.result() for future in futures]


def run(args: argparse.Namespace) -> dict:
    seed_range(args)  # a ValueError for a bad --seeds or --first-seed
    if args.runs < 1 or args.workers < 1:
        raise ValueError(f"--runs and --workers must be >= 1, got {args.runs}, {args.workers}")
    if args.evaluation_workers < 0 or (args.evaluation_workers and args.workers > 1):
        raise ValueError(
            f"--evaluation-workers {args.evaluation_workers} with --workers {args.workers}: "
            "give --evaluation-workers >= 0, and with it --workers 1 (the seeds then run "
            "one after another in this process)"
        )
    protocol = MountainCarProtocol(
        runs=args.runs,
        epsilon=args.epsilon,
        sigma=args.sigma,
        trace_decay=args.trace_decay,
        explore_hold=args.explore_hold,
    )
    start = time.perf_counter()
    print(
        f"mountain-car, {args.learner}, {args.seeds} seed(s) x {args.runs} phase-two runs, "
        f"trace decay {protocol.trace_decay}, exploration held {protocol.explore_hold} "
        "step(s)",
        flush=True,
    )
    results = run_all_seeds(args, protocol)
    curves = [curve for curve, _ in results]
    seed_seconds = [seconds for _, seconds in results]
    print(f"seconds per seed: {', '.join(f'{s:.0f}' for s in seed_seconds)}")
    summary = curve_summary(curves)
    print_curve(summary, "table 7.2 JAQL after 500 runs: reward 0.46, steps 70.87, 95.33 %")
    if args.plot:
        traced = f", lambda {protocol.trace_decay:g}" if protocol.trace_decay else ""
        if protocol.explore_hold > 1:
            traced += f", exploration held {protocol.explore_hold}"
        title = f"Mountain-car, {args.learner}{traced} ({seeds_label(args)})"
        plot_curves(summary, args.plot, title)
    return {
        "curve": summary,
        "final": summary[-1],
        "seeds": curves,  # every seed's own curve, for tests between learners
        "seconds": time.perf_counter() - start,
        "seed_seconds": seed_seconds,
        "config": {
            "learner": args.learner,
            "seeds": args.seeds,
            "first_seed": args.first_seed,
            "workers": args.workers,
            "evaluation_workers": args.evaluation_workers,
            **asdict(protocol),
        },
    }


BENCHES = [
    Bench(
        "mountain-car",
        "JAQL on mountain-car: 10 demonstrations, phase-two runs, "
        "evaluations on the 100-start grid (table 7.2, figures 7.4-7.7)",
        add_arguments,
        run,
    )
]
