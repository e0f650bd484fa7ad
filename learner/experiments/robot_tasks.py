"""Corridor-following and obstacle avoidance with JAQL (Smart 2002, sections 7.3 and 7.4).

Both tasks run the two phases of chapter 5 on the simulated robot: phase-one runs driven by
a demonstrator (a coded example policy or a joystick stand-in), then phase-two runs driven
by the learner, with greedy evaluations from the fixed start poses every few runs in both
phases. ``jaql bench corridor`` and ``jaql bench obstacles`` print the learning curve
beside the demonstrations measured in the same run, a true-pose oracle (our stand-in for
the dissertation's hand-driven "optimum") and the dissertation's figures.

``--learner`` picks a HEDGER variant of ``LEARNERS``: ``hedger`` is every feature on, as 7.3
and 7.4 ran it; the others change how HEDGER answers where it is unsure and how it weights
the inputs, and each entry's comment says why it exists. What each measured, and the traces
behind the choices, are in docs/results-robots.md; the figures live there, not here, so that
they are kept in one place.
"""

from __future__ import annotations

import argparse
import time
from collections import Counter
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from learner.experiments.benches import Bench
from learner.experiments.robot_worlds import run_policy
from learner.experiments.runner import evaluate_greedy, run_learning_episode
from learner.experiments.seeds import add_seed_arguments, seed_range, seeds_label
from learner.experiments.statistics import mean_ci, save_figure
from learner.hedger import Hedger, HedgerParams
from learner.jaql import JaqlAgent, JaqlParams, Phase, check_explore_hold
from learner.returns import check_trace_decay
from sim.corridor import EVALUATION_STARTS as CORRIDOR_STARTS
from sim.corridor import CorridorEnv
from sim.obstacles import EVALUATION_STARTS as OBSTACLE_STARTS
from sim.obstacles import ObstaclesEnv
from sim.policies.base import SuppliedPolicy
from sim.policies.corridor import (
    JoystickCorridorDriver,
    OracleCorridorController,
    ProportionalCorridorController,
    check_turn_noise,
)
from sim.policies.homing import HomingDriver, OracleHomingController
from sim.robot.world import RobotEnv

PHASE_ONE_DRIVERS = ("policy", "demo")  # corridor: example policy (7.3.1) or joystick (7.3.2)
CORRIDOR_DEMONSTRATIONS = {"policy": 30, "demo": 10}  # phase-one runs of 7.3.1 and 7.3.2
SEED_STRIDE = 1_000_003  # keeps the generators of different seeds apart
ACTION_WEIGHT = "action_weight"  # a LEARNERS key: 4.5.2's distance weight on the action
HEADING_WEIGHT = "heading_weight"  # a LEARNERS key: the same weight on every heading feature

# The settings the k = 30 homing learners share, and those of the fixed-bandwidth
# hedger-confident learners; LEARNERS' comments say why each exists.
DEFAULT_K30_FIXED: dict[str, Any] = {
    "use_lwa": False,
    "prefer_confident": True,
    "k": 30,
    "auto_bandwidth": False,
}
CONFIDENT_FIXED: dict[str, Any] = {"prefer_confident": True, "auto_bandwidth": False}

LEARNERS: dict[str, dict[str, Any]] = {
    "hedger": {},  # every feature on (7.3, 7.4): LWA answers unsure predictions
    # With LWA the greedy search tends to pick an action just outside the independent
    # variable hull, where LWA repeats the neighbours' values and so ties or beats the
    # confident answers; the robot leaves the demonstrated region and knows nothing (homing,
    # seed 0, after 5 and 10 joystick runs, when it was chosen: 0 of 10 reach the goal, and
    # 10 and 7 with the default value). So these unsure predictions get the default 0:
    "hedger-default": {"use_lwa": False},
    # LWA kept, but every confident value ranks above every unsure one in the greedy search
    # (HedgerParams.prefer_confident): the studio's corridor learner, and the obstacles' base
    "hedger-confident": {"prefer_confident": True},
    # Homing's learner: the constant default, confident values first, and k = 30 (as
    # mountain-car and line-car). Chosen on seeds 0-9, checked on 10-19
    # (docs/results-robots.md); on one obstacle and on the joystick corridor it does worse
    # than hedger-confident.
    # The k = 30 learners keep the fixed bandwidth: until commit b413598 leaves of k points
    # or fewer were never estimated, which with bags of 32 was almost every leaf, so they
    # were chosen with the bandwidth effectively fixed. With per-leaf bandwidths working,
    # hedger-default-k30-h5-ranked fell to 9.0 and 8.6 of 10 on seeds 0-9
    # (docs/results-robots.md).
    "hedger-default-k30": {**DEFAULT_K30_FIXED},
    # The same with the action's distance weighted 3 (as mountain-car weights it): a
    # query's neighbours then come from its own action, not only from the learner's dense
    # phase-two points at the action it keeps taking, whose hull leaves every other action
    # unsure (a lock-in docs/results-robots.md traces). Steadier in homing's phase two,
    # weaker after the demonstrations.
    "hedger-default-k30-a3": {**DEFAULT_K30_FIXED, ACTION_WEIGHT: 3.0},
    # hedger-default-k30 with every heading feature's distance weighted 5: a query's
    # neighbours then face the goal as it does. Each input is scaled by its range (2 pi,
    # 4.5 m), so unweighted 0.4 rad of heading counts as 29 cm of distance, and the fit
    # mixes states the demonstrator turned at differently; greedy runs drift off the goal's
    # bearing and loop. Homing's learner: chosen on seeds 0-9, checked on 10-19
    # (docs/results-robots.md).
    "hedger-default-k30-h5": {**DEFAULT_K30_FIXED, HEADING_WEIGHT: 5.0},
    # hedger-default-k30-h5 where no action is known: the greedy action is the one LWA
    # ranks highest (HedgerParams.lwa_ranks_unknown), not the first of equal defaults, which
    # circles. Acting only; the backups still see the default (docs/results-robots.md).
    "hedger-default-k30-h5-ranked": {
        **DEFAULT_K30_FIXED,
        "lwa_ranks_unknown": True,
        HEADING_WEIGHT: 5.0,
    },
    # hedger-confident with homing's heading weight: the obstacle tasks' learner, and the
    # studio's (docs/results-robots.md). On the joystick corridor the bearing weighted 5
    # did worse (seed 1: 0 of 5 at 7 of its 10 evaluations, against 5 of 5 at 8 without it).
    # The fixed bandwidth too: with per-leaf bandwidths estimated on every leaf (commit
    # b413598) one obstacle fell to 6.8 of 10 after 20 phase-two runs on seeds 0-9, 5.3 with
    # the radius cross-validation, against 7.7 with the fixed bandwidth
    # (docs/results-robots.md).
    "hedger-confident-h5": {**CONFIDENT_FIXED, HEADING_WEIGHT: 5.0},
    # hedger-confident with the fixed bandwidth, for the corridor with the noisy example
    # policy. Along its greedy runs the per-leaf bandwidths sat at both ends of their range
    # (0.02-0.12 beside 0.97) for queries at one state, leaving holes where HEDGER answered
    # the default; with the fixed bandwidth they go, and after 40 phase-two runs 4.5 and 4.7
    # of 5 reach the goal (seeds 0-9, 10-19) in 89.5 and 85.1 steps, against 4.3 and 4.4 in
    # 100.9 and 115.3 (docs/results-robots.md).
    "hedger-confident-fixed": {**CONFIDENT_FIXED},
}
"""HEDGER variants: overrides of HedgerParams, and two distance weights (4.5.2) over the
other inputs' 1: ACTION_WEIGHT on the action and HEADING_WEIGHT on the world's heading
features (``heading_features``: the goal's and obstacles' headings, the corridor's bearing)."""

CORRIDOR_REFERENCE = {
    "policy": "example policy mean 110.12, best 92; joystick 'optimum' 72.1 steps (7.3.1)",
    "demo": "joystick examples mean 189.1, best 154; 'optimum' 105, longer corridor (7.3.2)",
}
OBSTACLES_REFERENCE = {
    0: "all 10 evaluations reach the goal after 5 phase-one runs; at the 'optimum' after 5 "
    "phase-two runs (7.4.1)",
    1: "first successes (2 of 10) after 15 phase-one runs, rising in phase two (7.4.3)",
    2: "tried, never found the goal despite extended training (8.2)",
}


@dataclass(frozen=True)
class RobotProtocol:
    """The two-phase protocol of 7.3 and 7.4; the defaults are 7.3's."""

    task: str = "corridor"  # "corridor" or "obstacles"
    phase_one: str = "policy"  # corridor's demonstrator: "policy" or "demo" (joystick)
    n_obstacles: int = 1  # obstacles only: cylinders between start and goal, 0 to 2
    learner: str = "hedger"  # a key of LEARNERS
    demonstrations: int = 30  # phase-one runs, from random starts
    runs: int = 40  # phase-two runs, from random starts
    evaluate_every: int = 5  # runs between greedy evaluations, in both phases
    gamma: float = 0.99  # 7.3: 0.99; 7.4: 0.9
    alpha: float = 0.2
    epsilon: float = 0.2  # exploration probability (7.3, 7.4)
    sigma: float = 0.03  # [action units] exploration noise: 7.3's variance 0.001, 7.4's 0.03
    trace_decay: float = 0.0  # lambda-returns along the reverse cache (ours; JaqlParams)
    explore_hold: int = 1  # [steps] an exploratory push lasts this long (ours; JaqlParams)
    example_noise: float = 0.0  # corridor: the example policy's turn noise (ours; sigma)

    def __post_init__(self) -> None:
        check_trace_decay(self.trace_decay, "--trace-decay 0.9")
        check_explore_hold(self.explore_hold, "--explore-hold 5")
        check_turn_noise(self.example_noise, "example_noise", "--example-noise 0.3")
        if self.example_noise and (self.task, self.phase_one) != ("corridor", "policy"):
            raise ValueError(
                f"example_noise {self.example_noise} perturbs the corridor's example policy "
                f"only: use it with --phase-one policy, or leave it at 0"
            )
        if self.task not in ("corridor", "obstacles"):
            raise ValueError(f"task must be 'corridor' or 'obstacles', got {self.task!r}")
        if self.phase_one not in PHASE_ONE_DRIVERS:
            raise ValueError(
                f"phase_one must be one of {PHASE_ONE_DRIVERS}, got {self.phase_one!r}"
            )
        if self.learner not in LEARNERS:
            raise ValueError(f"learner must be one of {sorted(LEARNERS)}, got {self.learner!r}")
        if self.n_obstacles not in (0, 1, 2):
            raise ValueError(f"n_obstacles must be 0, 1 or 2, got {self.n_obstacles!r}")
        if self.demonstrations < 0 or self.runs < 0 or self.evaluate_every < 1:
            raise ValueError(
                f"need demonstrations >= 0, runs >= 0 and evaluate_every >= 1, got "
                f"{self.demonstrations}, {self.runs} and {self.evaluate_every}"
            )


def corridor_protocol(phase_one: str = "policy", **overrides: Any) -> RobotProtocol:
    """7.3's protocol: 30 example-policy or 10 joystick runs, gamma 0.99."""
    demonstrations = CORRIDOR_DEMONSTRATIONS.get(phase_one, 0)
    settings = {"demonstrations": demonstrations, "runs": 40, "gamma": 0.99, **overrides}
    return RobotProtocol(task="corridor", phase_one=phase_one, **settings)


def obstacles_protocol(n_obstacles: int = 1, **overrides: Any) -> RobotProtocol:
    """7.4's protocol: joystick demonstrations (15), phase-two runs (20), gamma 0.9."""
    settings = {"demonstrations": 15, "runs": 20, "gamma": 0.9, **overrides}
    return RobotProtocol(task="obstacles", phase_one="demo", n_obstacles=n_obstacles, **settings)


class Setup(NamedTuple):
    """Everything one experiment drives: built inside the worker (it holds closures)."""

    env: RobotEnv  # the training world
    make_env: Callable[[], RobotEnv]  # fresh, seeded worlds for the greedy evaluations
    demonstrator: SuppliedPolicy  # drives phase one
    supplied_policy: SuppliedPolicy | None  # phase two's fallback; None: no coded policy
    evaluation_options: list[dict[str, Any]]  # reset options of the fixed starts
    reward_bounds: tuple[float, float]  # the world's reward range, declared to HEDGER
    max_steps: int


def seeded_factory(
    build: Callable[[], RobotEnv], rng: np.random.Generator
) -> Callable[[], RobotEnv]:
    """A make_env whose worlds draw their noise from seeds taken from rng (reproducible)."""

    def make_env() -> RobotEnv:
        env = build()
        env.reset(seed=int(rng.integers(2**31)))
        return env

    return make_env


def corridor_setup(seed: int, protocol: RobotProtocol) -> Setup:
    """7.3: the example policy also serves as phase two's fallback; the joystick does not."""
    env = CorridorEnv()
    env.reset(seed=seed)
    rng = np.random.default_rng(seed + SEED_STRIDE)
    if protocol.phase_one == "policy":
        noise = protocol.example_noise
        demonstrator: SuppliedPolicy = ProportionalCorridorController(rng, turn_noise=noise)
        supplied: SuppliedPolicy | None = ProportionalCorridorController(rng, turn_noise=noise)
    else:
        demonstrator, supplied = JoystickCorridorDriver(env, rng), None
    return Setup(
        env=env,
        make_env=seeded_factory(CorridorEnv, rng),
        demonstrator=demonstrator,
        supplied_policy=supplied,
        evaluation_options=[{"evaluation": i} for i in range(len(CORRIDOR_STARTS))],
        reward_bounds=(0.0, env.params.goal_reward),
        max_steps=env.params.max_steps,
    )


def obstacles_setup(seed: int, protocol: RobotProtocol) -> Setup:
    """7.4: every demonstration came from the joystick, so phase two has no fallback."""
    n = protocol.n_obstacles
    env = ObstaclesEnv(n_obstacles=n)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed + SEED_STRIDE)
    p = env.params
    return Setup(
        env=env,
        make_env=seeded_factory(lambda: ObstaclesEnv(n_obstacles=n), rng),
        demonstrator=HomingDriver(env, rng),
        supplied_policy=None,
        evaluation_options=[{"evaluation": i} for i in range(len(OBSTACLE_STARTS))],
        reward_bounds=(p.collision_reward, p.goal_reward),
        max_steps=p.max_steps,
    )


SETUPS: dict[str, Callable[[int, RobotProtocol], Setup]] = {
    "corridor": corridor_setup,
    "obstacles": obstacles_setup,
}


def distance_weights(
    env: RobotEnv, action_weight: float, heading_weight: float
) -> tuple[float, ...]:
    """4.5.2's per-input distance weights over (features, action): 1 for every feature but
    the world's headings, which take heading_weight; the action takes action_weight."""
    features = env.observation_space.shape[0]
    weights = np.ones(features + env.action_space.shape[0])
    weights[list(env.heading_features)] = heading_weight
    weights[features:] = action_weight
    return tuple(float(w) for w in weights)


def make_hedger(setup: Setup, protocol: RobotProtocol) -> Hedger:
    """HEDGER over (features, turn rate) for the protocol's learner variant, with the
    world's declared reward range, the step cap as the n-step horizon and k = max(10,
    inputs + 2).

    The observation bounds hold the worlds' sentinels: the corridor's (0, 0, 0) when it is
    not found, an empty obstacle slot's (detection range, pi/2). The goal heading of the
    obstacle world wraps directly behind the robot (-pi/2 = 3 pi/2): HEDGER sees two far
    ends of one axis there, which only matters for a robot facing away from the goal.
    """
    space, actions = setup.env.observation_space, setup.env.action_space
    dims = space.shape[0] + actions.shape[0]
    settings = {"k": max(10, dims + 2), **LEARNERS[protocol.learner]}  # a variant may set k
    weights = settings.pop(ACTION_WEIGHT, 1.0), settings.pop(HEADING_WEIGHT, 1.0)
    if weights != (1.0, 1.0):
        settings["input_weights"] = distance_weights(setup.env, *weights)
    params = HedgerParams(
        alpha=protocol.alpha,
        gamma=protocol.gamma,
        reward_bounds=setup.reward_bounds,
        horizon=setup.max_steps,
        **settings,
    )
    return Hedger(space.low, space.high, actions.low, actions.high, params)


def make_agent(setup: Setup, hedger: Hedger, protocol: RobotProtocol, seed: int) -> JaqlAgent:
    actions = setup.env.action_space
    return JaqlAgent(
        hedger,
        actions.low,
        actions.high,
        np.random.default_rng(seed),
        JaqlParams(
            epsilon=protocol.epsilon,
            sigma=protocol.sigma,
            trace_decay=protocol.trace_decay,
            explore_hold=protocol.explore_hold,
        ),
        supplied_policy=setup.supplied_policy,
    )


def evaluate(setup: Setup, hedger: Hedger) -> dict[str, Any]:
    """Greedy runs from every fixed start: successes, success %, mean steps of the
    successful runs (None if there were none) and the share of confident greedy values."""
    found = evaluate_greedy(setup.make_env, hedger, setup.evaluation_options, setup.max_steps)
    result = found.result
    good = result.steps[result.success]
    return {
        "successes": int(result.success.sum()),
        "success": 100.0 * float(result.success.mean()),
        "steps": float(good.mean()) if len(good) else None,
        "non_default": 100.0 * found.non_default_share,
    }


class ExperimentResult(NamedTuple):
    """One seed's experiment."""

    curve: list[dict[str, Any]]  # evaluations: runs (total so far), phase, and the figures
    demonstration_steps: list[int]  # steps of every phase-one run
    demonstration_success: list[bool]
    actors: dict[str, int]  # who chose the phase-two actions, summed over the runs


def run_experiment(seed: int, protocol: RobotProtocol, progress: bool = False) -> ExperimentResult:
    """Phase one, then phase two, evaluating greedily every evaluate_every runs in each."""
    setup = SETUPS[protocol.task](seed, protocol)
    hedger = make_hedger(setup, protocol)
    agent = make_agent(setup, hedger, protocol, seed)
    curve: list[dict[str, Any]] = []
    steps, success = [], []
    actors: Counter[str] = Counter()

    def checkpoint(phase: Phase, run: int) -> None:
        if run % protocol.evaluate_every:
            return
        total = run + (protocol.demonstrations if phase == Phase.TWO else 0)
        curve.append({"runs": total, "phase": int(phase), **evaluate(setup, hedger)})
        if progress:
            print_progress(seed, phase, run, curve[-1], len(hedger))

    for run in range(1, protocol.demonstrations + 1):
        episode = run_learning_episode(
            setup.env, agent, Phase.ONE, setup.max_steps, demonstrator=setup.demonstrator
        )
        steps.append(episode.steps)
        success.append(episode.success)
        checkpoint(Phase.ONE, run)
    for run in range(1, protocol.runs + 1):
        episode = run_learning_episode(setup.env, agent, Phase.TWO, setup.max_steps)
        actors.update(episode.actors)
        checkpoint(Phase.TWO, run)
    return ExperimentResult(curve, steps, success, dict(actors))


def print_progress(seed: int, phase: Phase, run: int, point: dict[str, Any], points: int) -> None:
    steps = f"{point['steps']:6.1f}" if point["steps"] is not None else "   n/a"
    print(
        f"  seed {seed} phase {int(phase)} run {run:3d}: {point['successes']:2d} reached the goal, "
        f"steps {steps}, non-default {point['non_default']:5.1f}% ({points} points)",
        flush=True,
    )


# ---- summaries across seeds -----------------------------------------------------------
def summarize_curves(curves: list[list[dict[str, Any]]]) -> list[dict[str, Any]]:
    """Per evaluation point: mean and 95 % interval of every figure across the seeds; the
    steps over the seeds that had a successful run (their count in ``steps_seeds``)."""
    summary = []
    for points in zip(*curves, strict=True):
        row: dict[str, Any] = {"runs": points[0]["runs"], "phase": points[0]["phase"]}
        for metric in ("successes", "success", "non_default"):
            row[metric], row[f"{metric}_ci"] = mean_ci([p[metric] for p in points])
        finite = [p["steps"] for p in points if p["steps"] is not None]
        row["steps"], row["steps_ci"] = mean_ci(finite) if finite else (None, None)
        row["steps_seeds"] = len(finite)
        summary.append(row)
    return summary


def policy_figures(steps: list[int], success: list[bool]) -> dict[str, Any]:
    """Runs, success %, mean and best steps of the successful runs."""
    good = [s for s, ok in zip(steps, success, strict=True) if ok]
    return {
        "runs": len(steps),
        "success": 100.0 * float(np.mean(success)) if success else 0.0,
        "mean_steps": float(np.mean(good)) if good else None,
        "best_steps": int(min(good)) if good else None,
    }


def oracle_figures(protocol: RobotProtocol, seed: int = 0) -> dict[str, Any]:
    """The true-pose oracle from the fixed starts: our stand-in for the hand-driven optimum."""
    setup = SETUPS[protocol.task](seed, protocol)
    env = setup.env
    oracle = OracleCorridorController(env) if protocol.task == "corridor" else None
    oracle = oracle or OracleHomingController(env)
    steps, success = run_policy(env, oracle, setup.evaluation_options, setup.max_steps)
    return policy_figures(steps, success)


def _cell(value: float | None, half: float | None, width: int = 6) -> str:
    if value is None:
        return f"{'n/a':>{width + 7}s}"
    return f"{value:{width}.1f} ±{half:5.1f}"


def print_summary(summary: list[dict[str, Any]], n_starts: int) -> None:
    print(
        f"\n{'phase':>5s} {'runs':>5s} {'reached goal (of ' + str(n_starts) + ')':>22s} "
        f"{'steps (successful)':>20s} {'non-default %':>15s}"
    )
    for row in summary:
        steps = _cell(row["steps"], row["steps_ci"])
        seeds = f" [{row['steps_seeds']}]" if row["steps"] is not None else "    "
        successes = _cell(row["successes"], row["successes_ci"])
        print(
            f"{row['phase']:5d} {row['runs']:5d} {successes:>22s} {steps + seeds:>20s} "
            f"{_cell(row['non_default'], row['non_default_ci']):>15s}"
        )
    print("(± 95 % interval across seeds; [n] seeds with a successful run behind the steps)")


def print_references(references: dict[str, dict[str, Any]], quoted: str) -> None:
    print(
        f"\n  {'reference (steps of successful runs)':40s} {'runs':>5s} {'success':>8s} "
        f"{'mean':>7s} {'best':>5s}"
    )
    for label, figures in references.items():
        mean = f"{figures['mean_steps']:7.1f}" if figures["mean_steps"] is not None else "    n/a"
        best = f"{figures['best_steps']:5d}" if figures["best_steps"] is not None else "  n/a"
        print(f"  {label:40s} {figures['runs']:5d} {figures['success']:7.0f}% {mean} {best}")
    print(f"dissertation: {quoted}")


def plot_summary(
    summary: list[dict[str, Any]],
    references: dict[str, dict[str, Any]],
    switch: int,
    path: str | Path,
    title: str,
) -> None:
    """Steps and successes against training runs, the phase switch dashed, references as
    horizontal lines (as figures 7.11, 7.12, 7.16, 7.19 and 7.20 draw them)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = np.array([row["runs"] for row in summary])
    figure, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    for ax, metric in zip(axes, ("steps", "successes"), strict=True):
        mean = np.array([np.nan if row[metric] is None else row[metric] for row in summary])
        half = np.array([np.nan if row[metric] is None else row[f"{metric}_ci"] for row in summary])
        ax.errorbar(runs, mean, yerr=half, color="tab:blue", marker="o", capsize=3)
        ax.axvline(switch + 0.5, color="grey", linestyle="--", linewidth=1)
        ax.set_xlim(0, runs.max() + 1)
        ax.set_xlabel("training runs (phase one, then phase two)")
        ax.set_title(metric if metric == "successes" else "steps to the goal (successful runs)")
    colours = ("tab:orange", "tab:green", "tab:red")
    for (label, figures), colour in zip(references.items(), colours, strict=False):
        if figures["mean_steps"] is not None:
            axes[0].axhline(figures["mean_steps"], color=colour, linewidth=1, label=label)
    axes[0].legend(fontsize=7)
    save_figure(figure, path, title)


# ---- the benches ----------------------------------------------------------------------
def add_common_arguments(parser: argparse.ArgumentParser, runs: int) -> None:
    parser.add_argument("--learner", choices=sorted(LEARNERS), default="hedger")
    parser.add_argument(
        "--demonstrations", type=int, default=None, help="phase-one runs (default: the protocol's)"
    )
    parser.add_argument("--runs", type=int, default=runs, help="phase-two runs")
    parser.add_argument(
        "--evaluate-every", type=int, default=5, help="runs between evaluations, in both phases"
    )
    add_seed_arguments(
        parser, 5, "--first-seed 10 --seeds 10 runs seeds 10-19, held out from the default run"
    )
    parser.add_argument("--workers", type=int, default=2, help="processes running seeds")
    parser.add_argument("--plot", metavar="PATH", help="write the learning curve as PNG")
    parser.add_argument(
        "--trace-decay",
        type=float,
        default=RobotProtocol.trace_decay,
        help="lambda of the reverse cache's lambda-returns (ours; 0 backs up one step)",
    )
    parser.add_argument(
        "--explore-hold",
        type=int,
        default=RobotProtocol.explore_hold,
        help="steps an exploratory push lasts (ours; 1 draws a fresh one at every "
        "exploratory step, as the dissertation does)",
    )


def add_corridor_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--phase-one",
        choices=PHASE_ONE_DRIVERS,
        default="policy",
        help="example policy v_r = alpha*theta (7.3.1) or joystick stand-in (7.3.2)",
    )
    parser.add_argument(
        "--example-noise",
        type=float,
        default=RobotProtocol.example_noise,
        help="standard deviation of Gaussian noise on the example policy's every turn "
        "(ours; 0 is 7.3.1's policy, which leaves HEDGER outside its hull)",
    )
    add_common_arguments(parser, runs=40)


def add_obstacles_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--obstacles", type=int, choices=(0, 1, 2), default=1)
    add_common_arguments(parser, runs=20)


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    seed_range(args)  # a ValueError for a bad --seeds or --first-seed
    if args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    overrides = {
        "runs": args.runs,
        "evaluate_every": args.evaluate_every,
        "learner": args.learner,
        "trace_decay": args.trace_decay,
        "explore_hold": args.explore_hold,
    }
    if args.demonstrations is not None:
        overrides["demonstrations"] = args.demonstrations
    return overrides


def run_seeds(protocol: RobotProtocol, seeds: range, workers: int) -> list[ExperimentResult]:
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(run_experiment, seed, protocol, True) for seed in seeds]
        return [future.result() for future in futures]


def report(
    protocol: RobotProtocol,
    results: list[ExperimentResult],
    demonstrator: str,
    quoted: str,
    plot: str | None,
    title: str,
) -> dict[str, Any]:
    """Print the curve and the references; returns the figures for --json."""
    n_starts = len(CORRIDOR_STARTS if protocol.task == "corridor" else OBSTACLE_STARTS)
    summary = summarize_curves([r.curve for r in results]) if results[0].curve else []
    steps = [s for r in results for s in r.demonstration_steps]
    success = [ok for r in results for ok in r.demonstration_success]
    references = {
        f"demonstrations: {demonstrator}": policy_figures(steps, success),
        f"oracle (true pose), {n_starts} evaluation starts": oracle_figures(protocol),
    }
    actors: Counter[str] = Counter()
    for r in results:
        actors.update(r.actors)
    if summary:
        print_summary(summary, n_starts)
    print_references(references, quoted)
    if actors:
        shares = ", ".join(f"{k} {100 * v / sum(actors.values()):.1f}%" for k, v in actors.items())
        print(f"phase-two actions: {shares}")
    if plot and summary:
        plot_summary(summary, references, protocol.demonstrations, plot, title)
    return {"curve": summary, "references": references, "phase_two_actors": dict(actors)}


def additions_label(protocol: RobotProtocol) -> str:
    """Our additions to the dissertation's protocol that a run switched on, for plot titles:
    "" when none, else e.g. ", turn noise 0.3, lambda 0.9"."""
    parts = []
    if protocol.example_noise:
        parts.append(f"turn noise {protocol.example_noise:g}")
    if protocol.trace_decay:
        parts.append(f"lambda {protocol.trace_decay:g}")
    if protocol.explore_hold > 1:
        parts.append(f"exploration held {protocol.explore_hold} steps")
    return "".join(f", {part}" for part in parts)


def run_corridor(args: argparse.Namespace) -> dict[str, Any]:
    protocol = corridor_protocol(
        args.phase_one, example_noise=args.example_noise, **_overrides(args)
    )
    start = time.perf_counter()
    driver = {"policy": "example policy", "demo": "joystick stand-in"}[args.phase_one]
    print(
        f"corridor, {driver}, {args.learner}: {args.seeds} seed(s) x "
        f"({protocol.demonstrations} phase-one + {protocol.runs} phase-two runs)",
        flush=True,
    )
    results = run_seeds(protocol, seed_range(args), args.workers)
    title = f"Corridor, {driver}, {args.learner}{additions_label(protocol)} ({seeds_label(args)})"
    figures = report(
        protocol, results, driver, CORRIDOR_REFERENCE[args.phase_one], args.plot, title
    )
    seconds = time.perf_counter() - start
    print(f"{seconds:.0f} s")
    return {
        **figures,
        "seconds": seconds,
        "config": {"seeds": args.seeds, "first_seed": args.first_seed, **asdict(protocol)},
    }


def run_obstacles(args: argparse.Namespace) -> dict[str, Any]:
    protocol = obstacles_protocol(args.obstacles, **_overrides(args))
    start = time.perf_counter()
    print(
        f"obstacles ({args.obstacles}), {args.learner}: {args.seeds} seed(s) x "
        f"({protocol.demonstrations} phase-one + {protocol.runs} phase-two runs)",
        flush=True,
    )
    results = run_seeds(protocol, seed_range(args), args.workers)
    title = (
        f"Obstacles ({args.obstacles}), joystick stand-in, {args.learner}"
        f"{additions_label(protocol)} ({seeds_label(args)})"
    )
    quoted = OBSTACLES_REFERENCE[args.obstacles]
    figures = report(protocol, results, "joystick stand-in", quoted, args.plot, title)
    seconds = time.perf_counter() - start
    print(f"{seconds:.0f} s")
    return {
        **figures,
        "seconds": seconds,
        "config": {"seeds": args.seeds, "first_seed": args.first_seed, **asdict(protocol)},
    }


BENCHES = [
    Bench(
        "corridor",
        "JAQL on the corridor: example-policy or joystick phase one, phase-two runs, "
        "evaluations from the 5 fixed poses (7.3, figures 7.11-7.12)",
        add_corridor_arguments,
        run_corridor,
    ),
    Bench(
        "obstacles",
        "JAQL on homing and obstacle avoidance: joystick phase one, phase-two runs, "
        "evaluations from the 10 fixed set-ups (7.4, figures 7.16, 7.19-7.20)",
        add_obstacles_arguments,
        run_obstacles,
    ),
]
