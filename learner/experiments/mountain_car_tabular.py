"""Table 7.1's tabular Q-learning row: 100 x 100 states, 100 actions, sampled experiences
(Smart 2002, section 7.1 and its footnote 1)."""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from learner.baselines.tabular import TabularParams, TabularQ
from learner.experiments.benches import Bench
from learner.experiments.mountain_car import MountainCarProtocol, evaluate
from learner.experiments.optimal import TABLE_7_1_Q_LEARNING, step_batch, summary_figures
from learner.experiments.statistics import save_figure
from learner.types import FloatArray
from sim.mountain_car import MountainCarParams

# The footnote's table: "Each state variable was discretized into 100 buckets, for a total of
# 10,000 states. The action variable was also discretized into 100 buckets. The system was
# trained with 10 billion (10^10) monte-carlo experiences (s_t, a_t, r_{t+1}, s_{t+1})." It
# says no more about how the experiences were drawn. We draw them in sweeps: one experience
# per (state cell, action cell) a sweep, its state uniform in the cell and its action uniform
# in the bucket, so after n sweeps every cell has had n experiences. Within a sweep every
# target reads the table as it was before the sweep (synchronous Q-learning); a cell's
# update is the ordinary q <- q + alpha (r + gamma max_b Q(s', b) - q), with no bootstrap on
# reaching the goal.

REWARDS = ("flat", "task")
"""Training rewards: "flat" pays 1 at the goal (7.1's caption: no velocity penalty), "task"
pays A.1's 1 - |v|/0.07. Both hit -1 at the left wall; every evaluation scores both."""

SAMPLINGS = ("uniform", "centre")
"""Where in its cell an experience starts: uniformly random, or at the centre (every sweep
then repeats the same experiences: synchronous value iteration on the cell-centre model)."""

MAX_STEPS = 200  # evaluation runs, section 6.1.1
PROGRESS_LINES = 20  # progress lines over a training run, besides the checkpoints


@dataclass(frozen=True)
class TabularConfig:
    """The table, its training budget and where to evaluate it."""

    experiences: int = 10**9  # in whole sweeps of one per (state cell, action cell)
    alpha: float = 0.2  # learning rate (7.1's, for every learner)
    gamma: float = 0.99  # discount factor
    reward: str = "flat"  # the training reward, one of REWARDS
    state_buckets: int = 100  # per state variable (footnote 1)
    action_buckets: int = 100  # footnote 1
    checkpoints: int = 7  # greedy evaluations, log-spaced in sweeps, the last at the end
    sampling: str = "uniform"  # one of SAMPLINGS

    def __post_init__(self) -> None:
        for name, flag in (
            ("state_buckets", "--state-buckets 100"),
            ("action_buckets", "--action-buckets 100"),
            ("checkpoints", "--checkpoints 7"),
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an int >= 1, got {value!r}; pass e.g. {flag}")
        if self.experiences < self.experiences_per_sweep:
            raise ValueError(
                f"experiences must be at least one sweep ({self.experiences_per_sweep:,}: "
                f"{self.state_buckets}^2 state cells x {self.action_buckets} action "
                f"buckets), got {self.experiences:,}; pass e.g. --experiences 1e9"
            )
        if not 0 < self.alpha <= 1:
            raise ValueError(f"alpha must be in (0, 1], got {self.alpha}; pass e.g. --alpha 0.2")
        if not 0 <= self.gamma < 1:
            raise ValueError(f"gamma must be in [0, 1), got {self.gamma}; pass e.g. --gamma 0.99")
        if self.reward not in REWARDS:
            raise ValueError(f"reward must be one of {REWARDS}, got {self.reward!r}")
        if self.sampling not in SAMPLINGS:
            raise ValueError(f"sampling must be one of {SAMPLINGS}, got {self.sampling!r}")

    @property
    def experiences_per_sweep(self) -> int:
        return self.state_buckets**2 * self.action_buckets

    @property
    def sweeps(self) -> int:
        """Whole sweeps within the budget (a partial sweep would favour some cells)."""
        return self.experiences // self.experiences_per_sweep


def make_table(config: TabularConfig, world: MountainCarParams) -> TabularQ:
    """The project's tabular baseline over mountain-car's declared bounds."""
    params = TabularParams(
        state_buckets=config.state_buckets,
        action_buckets=config.action_buckets,
        alpha=config.alpha,
        gamma=config.gamma,
    )
    max_action = np.array([world.max_action])
    return TabularQ(world.low, world.high, -max_action, max_action, params)


class CellSampler:
    """One experience's start (x, v, a) per (state cell, action cell), shaped (states,
    actions): row i is state cell i in the table's order (x bucket major), column j is
    action bucket j."""

    def __init__(self, table: TabularQ, sampling: str) -> None:
        n, m = table.params.state_buckets, table.params.action_buckets
        self.sampling = sampling
        low, span = table.low, table.span  # (x, v, a)
        self.width = span / np.array([n, n, m])
        bx, bv = np.divmod(np.arange(n * n), n)  # the table's C-order state cells
        self.corner_x = (low[0] + bx * self.width[0])[:, None]
        self.corner_v = (low[1] + bv * self.width[1])[:, None]
        self.corner_a = (low[2] + np.arange(m) * self.width[2])[None, :]
        self.shape = (n * n, m)

    def sample(self, rng: np.random.Generator) -> tuple[FloatArray, FloatArray, FloatArray]:
        if self.sampling == "centre":
            u = np.full((3, *self.shape), 0.5)
        else:
            u = rng.random((3, *self.shape))
        x = self.corner_x + u[0] * self.width[0]
        v = self.corner_v + u[1] * self.width[1]
        a = self.corner_a + u[2] * self.width[2]
        return x, v, a


def sweep(
    table: TabularQ, sampler: CellSampler, world: MountainCarParams, rng: np.random.Generator
) -> None:
    """One experience for every cell, and its Q-learning update, all from the table as it was."""
    x, v, a = sampler.sample(rng)
    step = step_batch(world, x, v, a)
    next_states = np.column_stack([step.position.ravel(), step.velocity.ravel()])
    next_cells = table.state_cells(next_states).reshape(step.position.shape)
    best_next = table.q.max(axis=1)[next_cells]
    target = step.reward + table.params.gamma * np.where(step.terminated, 0.0, best_next)
    table.q += table.params.alpha * (target - table.q)
    table.visited[:] = True


def training_world(config: TabularConfig) -> MountainCarParams:
    """Mountain-car paying the configuration's training reward at the goal."""
    return MountainCarParams(flat_goal_reward=config.reward == "flat")


def checkpoint_sweeps(config: TabularConfig) -> list[int]:
    """Log-spaced sweep counts for the evaluations, ending at the last sweep."""
    marks = np.geomspace(1, config.sweeps, config.checkpoints).round().astype(int)
    return sorted({int(s) for s in marks} | {config.sweeps})  # geomspace(1, n, 1) is [1]


def score(table: TabularQ, flat_goal_reward: bool) -> dict[str, float]:
    """The greedy table from the 100 grid starts, rewarded with or without the velocity penalty."""
    protocol = MountainCarProtocol(max_steps=MAX_STEPS)
    return evaluate(table, protocol, MountainCarParams(flat_goal_reward=flat_goal_reward))


def evaluate_both(table: TabularQ) -> dict[str, float]:
    """Scores under the task's reward (table 7.1's column) and the flat goal reward."""
    task, flat = score(table, False), score(table, True)
    task.pop("non_default")  # every cell is trained after one sweep
    return {**task, "flat_reward": flat["reward"]}


class TrainingResult(NamedTuple):
    table: TabularQ
    curve: list[dict[str, float]]  # one row per checkpoint
    seconds: float


def train(
    config: TabularConfig, seed: int, report: Callable[[str], None] = print
) -> TrainingResult:
    """Sweep the table, evaluating at the checkpoints; ``report`` gets progress lines."""
    world = training_world(config)
    table = make_table(config, world)
    sampler = CellSampler(table, config.sampling)
    rng = np.random.default_rng(seed)
    marks = set(checkpoint_sweeps(config))
    progress_every = max(1, config.sweeps // PROGRESS_LINES)
    curve: list[dict[str, float]] = []
    start = time.perf_counter()
    for done in range(1, config.sweeps + 1):
        sweep(table, sampler, world, rng)
        if done in marks:
            figures = evaluate_both(table)
            curve.append(
                {
                    "sweeps": done,
                    "experiences": done * config.experiences_per_sweep,
                    **figures,
                    "seconds": time.perf_counter() - start,
                }
            )
            report(format_row(curve[-1]))
        elif done % progress_every == 0:
            elapsed = time.perf_counter() - start
            report(f"  sweep {done:6d} of {config.sweeps} ({elapsed:6.0f} s)")
    return TrainingResult(table, curve, time.perf_counter() - start)


def format_row(row: dict[str, float]) -> str:
    return (
        f"  {row['experiences']:10.3g} experiences: reward {row['reward']:5.2f} "
        f"(flat {row['flat_reward']:5.2f}), steps {row['steps']:6.2f}, "
        f"success {row['success']:5.1f} %, goal {row['goal_reward']:4.2f}, "
        f"wall hits {row['wall_hits']:4.2f} ({row['seconds']:.0f} s)"
    )


def plot_training(result: TrainingResult, config: TabularConfig, path: str | Path) -> None:
    """Rewards against experiences, and the final greedy force over (x, v)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    experiences = [row["experiences"] for row in result.curve]
    left.plot(experiences, [row["reward"] for row in result.curve], "o-", label="task reward")
    left.plot(experiences, [row["flat_reward"] for row in result.curve], "s-", label="flat")
    left.axhline(TABLE_7_1_Q_LEARNING.mean_reward, color="k", ls="--", label="table 7.1: 0.54")
    left.set_xscale("log")
    left.set_xlabel("experiences")
    left.set_ylabel("mean reward, 100 starts")
    left.legend()
    left.set_title(f"tabular Q-learning, trained on the {config.reward} reward")
    n = config.state_buckets
    best = result.table.action_centres[np.argmax(result.table.q, axis=1), 0].reshape(n, n)
    low, high = result.table.low, result.table.low + result.table.span
    image = right.imshow(
        best.T,
        origin="lower",
        aspect="auto",
        extent=(low[0], high[0], low[1], high[1]),
        cmap="coolwarm",
        vmin=low[2],
        vmax=high[2],
    )
    figure.colorbar(image, ax=right, label="greedy force")
    right.set_xlabel("position x")
    right.set_ylabel("velocity v")
    right.set_title("greedy action of the final table")
    save_figure(figure, path)


def whole_number(text: str) -> int:
    """An integer given as 1000000000 or 1e9."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}; pass e.g. 1e9") from None
    if not math.isfinite(value) or value != int(value):
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}; pass e.g. 1e9")
    return int(value)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    defaults = TabularConfig()
    parser.add_argument(
        "--experiences",
        type=whole_number,
        default=defaults.experiences,
        help="training experiences, in whole sweeps of one per cell (default 1e9, about 3 "
        "minutes; the footnote's 1e10 took 26 on this project's 2-core machine)",
    )
    parser.add_argument("--alpha", type=float, default=defaults.alpha)
    parser.add_argument("--gamma", type=float, default=defaults.gamma)
    parser.add_argument(
        "--reward",
        choices=REWARDS,
        default=defaults.reward,
        help="training reward: flat (7.1: no velocity penalty) or the task's 1 - |v|/0.07",
    )
    parser.add_argument("--state-buckets", type=int, default=defaults.state_buckets)
    parser.add_argument("--action-buckets", type=int, default=defaults.action_buckets)
    parser.add_argument("--checkpoints", type=int, default=defaults.checkpoints)
    parser.add_argument("--seed", type=int, default=0, help="seed of the sampled experiences")
    parser.add_argument("--plot", metavar="PNG", help="write the curve and the final policy")


def run(args: argparse.Namespace) -> dict[str, Any]:
    if args.seed < 0:
        raise ValueError(f"--seed must be >= 0, got {args.seed}")
    config = TabularConfig(
        experiences=args.experiences,
        alpha=args.alpha,
        gamma=args.gamma,
        reward=args.reward,
        state_buckets=args.state_buckets,
        action_buckets=args.action_buckets,
        checkpoints=args.checkpoints,
    )
    print(
        f"mountain-car tabular Q-learning: {config.state_buckets}^2 states x "
        f"{config.action_buckets} actions, {config.sweeps} sweeps "
        f"({config.sweeps * config.experiences_per_sweep:.3g} experiences), "
        f"alpha {config.alpha:g}, gamma {config.gamma:g}, trained on the {config.reward} "
        f"reward, seed {args.seed}; greedy runs from the 100 starts, {MAX_STEPS} steps",
        flush=True,
    )
    result = train(config, args.seed, lambda line: print(line, flush=True))
    reference = TABLE_7_1_Q_LEARNING
    print(
        f"table 7.1's Q-learning: reward {reference.mean_reward:.2f}, steps "
        f"{reference.mean_steps:.2f}, success {reference.success_percent:.0f} %"
    )
    if args.plot:
        plot_training(result, config, args.plot)
    return {
        "curve": result.curve,
        "final": result.curve[-1],
        "reference": {"table_7_1_q_learning": summary_figures(reference)},
        "seconds": result.seconds,
        "config": {**asdict(config), "seed": args.seed, "max_steps": MAX_STEPS},
    }


BENCHES = [
    Bench(
        "mountain-car-tabular",
        "table 7.1's tabular Q-learning row: a 100 x 100 x 100 table trained on sampled "
        "experiences without the velocity penalty, greedy runs scored under both rewards",
        add_arguments,
        run,
    )
]
