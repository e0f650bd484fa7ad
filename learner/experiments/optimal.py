"""Table 7.1's "optimal" mountain-car row by value iteration on a fine grid (Smart 2002, 7.1)."""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from learner.experiments.benches import Bench
from learner.experiments.evaluation import EvaluationSummary, reward_parts, summarize
from learner.experiments.fixed_policies import MAX_STEPS, TABLE_7_1, run_on_grid
from learner.experiments.statistics import save_figure
from learner.types import BoolArray, FloatArray, IntArray
from sim.mountain_car import MountainCarParams

# Section 7.1 trains tabular Q-learning on 100 x 100 states and 100 actions with 10^10
# experiences. We solve the same kind of fine discretisation by value iteration instead:
# the dynamics are known and deterministic, so sweeping the grid is exact where sampling is not.

TABLE_7_1_Q_LEARNING = EvaluationSummary(0.54, 52.00, 100.0)
"""Table 7.1's tabular Q-learning row: (reward, steps, success %)."""

SEED_NOTES_OPTIMAL: dict[str, EvaluationSummary] = {
    "velocity_penalty": EvaluationSummary(0.73, 65.0, 100.0),
    "time_optimal": EvaluationSummary(0.26, 47.7, 100.0),
}
"""SEED-NOTES's value-iteration figures (301 x 301 grid, 5 actions, gamma 0.99)."""

REWARDS: dict[str, bool] = {"velocity_penalty": False, "time_optimal": True}
"""The two goal rewards optimised, as ``MountainCarParams.flat_goal_reward``."""

ROW_LABELS = {
    "velocity_penalty": "VI, 1 - |v|/0.07 goal",
    "time_optimal": "VI, flat goal (time)",
}
REFERENCE_LABELS = {
    "velocity_penalty": "SEED-NOTES 1 - |v|/0.07",
    "time_optimal": "SEED-NOTES flat goal",
}
LABEL_WIDTH = 24  # characters of the policy column

REPORT_EVERY = 100  # iterations between progress lines
CORNERS = 4  # bilinear interpolation reads the four corners of a cell
_HAT_AT_ZERO = np.array([1.0, 0.0])  # 1-d linear weights (1 - w, w) = _HAT_AT_ZERO + w * _HAT_SLOPE
_HAT_SLOPE = np.array([-1.0, 1.0])


@dataclass(frozen=True)
class ValueIterationConfig:
    """Grid, action set and stopping rule of the value iteration."""

    grid: int = 301  # grid points per state variable (x and v), bounds included; >= 2
    actions: int = 5  # forces evenly spaced over [-max_action, max_action], bounds included; >= 2
    gamma: float = 0.99  # discount factor, in (0, 1)
    tolerance: float = 1e-6  # stop once the Bellman residual max |T V - V| is below this; > 0
    max_iterations: int = 10_000  # give up (reported as not converged) after this many sweeps

    def __post_init__(self) -> None:
        _check_int(self.grid, "grid", 2, "--grid 301")
        _check_int(self.actions, "actions", 2, "--actions 5")
        _check_int(self.max_iterations, "max_iterations", 1, "--max-iterations 10000")
        if not (isinstance(self.gamma, int | float) and 0.0 < self.gamma < 1.0):
            raise ValueError(
                f"gamma must be a number strictly between 0 and 1, got {self.gamma!r}; "
                "pass e.g. --gamma 0.99"
            )
        if not (
            isinstance(self.tolerance, int | float)
            and math.isfinite(self.tolerance)
            and self.tolerance > 0
        ):
            raise ValueError(
                f"tolerance must be a positive finite number, got {self.tolerance!r}; "
                "pass e.g. --tolerance 1e-6"
            )


def _check_int(value: Any, name: str, minimum: int, example: str) -> None:
    """ValueError unless value is an int (not a bool) of at least ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}, got {value!r}; pass e.g. {example}")


# ---- vectorised dynamics ------------------------------------------------------------------
class BatchTransition(NamedTuple):
    """One step of the dynamics for many states at once; all arrays share one shape."""

    position: FloatArray  # x after the step [m], in [min_position, goal_position]
    velocity: FloatArray  # v after the step [m/step]
    reward: FloatArray
    terminated: BoolArray  # the car reached the goal


def step_batch(
    params: MountainCarParams, position: npt.ArrayLike, velocity: npt.ArrayLike, action: Any
) -> BatchTransition:
    """``sim.mountain_car.step_dynamics`` over broadcast arrays of states and actions.

    Actions are clipped to the action bounds as ``MountainCarEnv.step`` does. The wall
    (x <= min_position: x = min_position, v = 0, wall reward) is checked before the goal, as
    there; a car past the goal line is reported on it.
    """
    x = np.asarray(position, dtype=np.float64)
    v = np.asarray(velocity, dtype=np.float64)
    a = _clamp(np.asarray(action, dtype=np.float64), params.max_action)
    v = _clamp(
        v + params.force * a - params.gravity * np.cos(params.hill_frequency * x), params.max_speed
    )
    x = x + v  # semi-implicit: the new velocity moves the car
    wall = x <= params.min_position
    goal = ~wall & (x >= params.goal_position)
    if params.flat_goal_reward:
        arrival = np.ones_like(v)
    else:
        arrival = 1.0 - np.abs(v) / params.max_speed
    reward = np.where(wall, params.wall_reward, np.where(goal, arrival, 0.0))
    x = np.where(wall, params.min_position, np.minimum(x, params.goal_position))
    v = np.where(wall, 0.0, v)
    return BatchTransition(x, v, reward, goal)


def _clamp(value: FloatArray, bound: float) -> FloatArray:
    """``value`` clipped to [-bound, bound]."""
    # Not np.clip: on the few-element arrays of a policy step its wrapper costs more than this.
    return np.minimum(np.maximum(value, -bound), bound)


# ---- the grid and its interpolation -------------------------------------------------------
@dataclass(frozen=True)
class StateGrid:
    """A regular grid over mountain-car's state box, bounds included."""

    positions: FloatArray  # [m], shape (n,), from min_position to goal_position
    velocities: FloatArray  # [m/step], shape (n,), from -max_speed to max_speed

    @classmethod
    def over(cls, params: MountainCarParams, points: int) -> StateGrid:
        """``points`` x ``points`` grid over the state box of ``params``."""
        _check_int(points, "grid", 2, "--grid 301")
        return cls(
            np.linspace(params.min_position, params.goal_position, points),
            np.linspace(-params.max_speed, params.max_speed, points),
        )

    @property
    def shape(self) -> tuple[int, int]:
        """(positions, velocities)."""
        return (len(self.positions), len(self.velocities))

    def nodes(self) -> tuple[FloatArray, FloatArray]:
        """Position and velocity of every node, each shape (n_x, n_v) (``ij`` indexing)."""
        x, v = np.meshgrid(self.positions, self.velocities, indexing="ij")
        return x, v

    def stencil(self, x: npt.ArrayLike, v: npt.ArrayLike) -> tuple[IntArray, FloatArray]:
        """Bilinear interpolation of node values at states (x, v) of any shape S.

        Returns flat node indices and weights, each of shape S + (4,); the weights are
        non-negative and sum to 1, so interpolation never extrapolates. States outside the box
        are clamped onto it.
        """
        i, wx = _cell(self.positions, np.asarray(x, dtype=np.float64))
        j, wv = _cell(self.velocities, np.asarray(v, dtype=np.float64))
        n_v = len(self.velocities)
        # Corners (i, j), (i, j + 1), (i + 1, j), (i + 1, j + 1) of the flattened grid.
        indices = (i * n_v + j)[..., np.newaxis] + np.array([0, 1, n_v, n_v + 1])
        # Outer product of the 1-d hat weights, in the same corner order: shape S + (2, 2).
        weights = _hat(wx)[..., :, np.newaxis] * _hat(wv)[..., np.newaxis, :]
        return indices, weights.reshape(indices.shape)

    def interpolate(self, values: FloatArray, x: npt.ArrayLike, v: npt.ArrayLike) -> FloatArray:
        """Bilinear interpolation of node ``values`` (shape (n_x, n_v)) at states of shape S."""
        indices, weights = self.stencil(x, v)
        return np.sum(weights * values.reshape(-1)[indices], axis=-1)


def _cell(axis: FloatArray, value: FloatArray) -> tuple[IntArray, FloatArray]:
    """Lower index (in [0, n - 2]) of the grid cell holding each value and its weight in [0, 1]."""
    spacing = (axis[-1] - axis[0]) / (len(axis) - 1)
    t = (value - axis[0]) / spacing
    # minimum/maximum rather than np.clip, as in _clamp: this runs on every policy step.
    index = np.minimum(np.maximum(np.floor(t), 0.0), len(axis) - 2).astype(np.int64)
    return index, np.minimum(np.maximum(t - index, 0.0), 1.0)


def _hat(weight: FloatArray) -> FloatArray:
    """Weights (1 - w, w) of a cell's lower and upper node, shape S + (2,)."""
    return _HAT_AT_ZERO + weight[..., np.newaxis] * _HAT_SLOPE


# ---- value iteration ----------------------------------------------------------------------
class GridModel:
    """Every grid node's deterministic transition under every action, ready for backups."""

    def __init__(self, params: MountainCarParams, grid: StateGrid, actions: FloatArray) -> None:
        x, v = grid.nodes()  # (n_x, n_v) each
        a = actions.reshape(-1, 1, 1)  # (A, 1, 1): broadcast to (A, n_x, n_v)
        step = step_batch(params, x, v, a)
        n_actions, n_states = len(actions), x.size
        self.reward = step.reward.reshape(n_actions, n_states)  # (A, N)
        indices, weights = grid.stencil(step.position, step.velocity)  # (A, n_x, n_v, 4)
        self.indices = indices.reshape(n_actions, n_states, CORNERS)
        # A transition into the goal ends the episode: nothing follows it.
        continues = ~step.terminated.reshape(n_actions, n_states, 1)
        self.weights = weights.reshape(n_actions, n_states, CORNERS) * continues

    def q_values(self, values: FloatArray, gamma: float) -> FloatArray:
        """``r + gamma V(s')`` for every action and node, shape (A, N); values shape (N,)."""
        following = np.sum(self.weights * values[self.indices], axis=-1)  # (A, N)
        return self.reward + gamma * following


class ValueIterationResult(NamedTuple):
    """A solved grid."""

    values: FloatArray  # V at the grid nodes, shape (n_x, n_v)
    policy: IntArray  # greedy action index at each node, shape (n_x, n_v)
    iterations: int  # sweeps done
    residual: float  # Bellman residual max |T V - V| at ``values``
    converged: bool  # residual < tolerance


ProgressCallback = Callable[[int, float], None]
"""Called with (iterations done, Bellman residual) now and then during value iteration."""


def value_iteration(
    params: MountainCarParams,
    config: ValueIterationConfig,
    progress: ProgressCallback | None = None,
) -> ValueIterationResult:
    """Solve mountain-car on ``config``'s grid by synchronous value iteration from V = 0.

    Each sweep computes T V and its residual max |T V - V|; the sweep whose residual is below
    ``config.tolerance`` stops the loop and V (whose residual that is) is returned. T is a
    gamma-contraction (bilinear weights are convex), so the loop converges.
    """
    grid = StateGrid.over(params, config.grid)
    model = GridModel(params, grid, action_set(params, config.actions))
    values = np.zeros(grid.shape[0] * grid.shape[1])  # (N,)
    residual = math.inf
    iterations = 0
    while iterations < config.max_iterations:
        backed_up = model.q_values(values, config.gamma).max(axis=0)  # (N,)
        residual = float(np.max(np.abs(backed_up - values)))
        if residual < config.tolerance:
            break
        values = backed_up
        iterations += 1
        if progress is not None and iterations % REPORT_EVERY == 0:
            progress(iterations, residual)
    if progress is not None:
        progress(iterations, residual)
    policy = np.argmax(model.q_values(values, config.gamma), axis=0)  # (N,)
    return ValueIterationResult(
        values.reshape(grid.shape),
        policy.reshape(grid.shape),
        iterations,
        residual,
        residual < config.tolerance,
    )


def action_set(params: MountainCarParams, count: int) -> FloatArray:
    """``count`` forces evenly spaced over the action bounds, bounds included, shape (count,)."""
    _check_int(count, "actions", 2, "--actions 5")
    return np.linspace(-params.max_action, params.max_action, count)


@dataclass(frozen=True)
class GreedyPolicy:
    """Greedy in a one-step look-ahead through the real dynamics and the interpolated V.

    For an observed state it tries every action of the set with ``step_batch``, scores each
    by ``r + gamma V(s')`` (V bilinear between nodes, 0 after the goal) and takes the best;
    ties go to the first (leftmost) action.
    """

    params: MountainCarParams  # the dynamics and the reward V was computed for
    grid: StateGrid
    values: FloatArray  # V at the nodes, shape (n_x, n_v)
    actions: FloatArray  # the action set, shape (A,)
    gamma: float

    def __call__(self, observation: npt.ArrayLike) -> FloatArray:
        """The greedy action for one observation (x, v), shape (1,)."""
        x, v = np.asarray(observation, dtype=np.float64)
        return np.array([self.actions[int(np.argmax(self.action_values(x, v)))]])

    def action_values(
        self,
        positions: npt.ArrayLike,
        velocities: npt.ArrayLike,
        actions: npt.ArrayLike | None = None,
    ) -> FloatArray:
        """Q*(s, a) = ``r + gamma V(s')`` of states of shape S: shape S + (A,) for the action
        set (or for ``actions``, any shape that broadcasts with S + (1,))."""
        actions = self.actions if actions is None else np.asarray(actions, dtype=np.float64)
        x = np.asarray(positions, dtype=np.float64)[..., np.newaxis]
        v = np.asarray(velocities, dtype=np.float64)[..., np.newaxis]
        step = step_batch(self.params, x, v, actions)
        following = self.grid.interpolate(self.values, step.position, step.velocity)
        return step.reward + self.gamma * np.where(step.terminated, 0.0, following)


# ---- the bench ----------------------------------------------------------------------------
class OptimalRow(NamedTuple):
    """One reward's solution and its evaluation on table 7.1's grid of starts."""

    key: str  # a key of REWARDS
    solution: ValueIterationResult
    summary: EvaluationSummary  # scored with the task's own reward, 1 - |v|/0.07 at the goal
    seconds: float  # value iteration and evaluation
    parts: dict[str, float]  # the reward's split: goal_reward and wall_hits (reward_parts)


def summary_figures(summary: EvaluationSummary) -> dict[str, float]:
    """The JSON form of a summary, keyed as the other benches key theirs."""
    return {
        "reward": summary.mean_reward,
        "steps": summary.mean_steps,
        "success": summary.success_percent,
    }


def row_figures(row: OptimalRow) -> dict[str, Any]:
    """The JSON form of a row."""
    return {
        **summary_figures(row.summary),
        **row.parts,
        "iterations": row.solution.iterations,
        "residual": row.solution.residual,
        "converged": row.solution.converged,
        "seconds": row.seconds,
    }


def optimal_policy(
    key: str, config: ValueIterationConfig, progress: ProgressCallback | None = None
) -> tuple[ValueIterationResult, GreedyPolicy]:
    """Value iteration for one reward of ``REWARDS`` and the greedy policy on its values."""
    if key not in REWARDS:
        raise ValueError(f"unknown reward {key!r}; choose one of {sorted(REWARDS)}")
    params = MountainCarParams(flat_goal_reward=REWARDS[key])
    solution = value_iteration(params, config, progress)
    policy = GreedyPolicy(
        params,
        StateGrid.over(params, config.grid),
        solution.values,
        action_set(params, config.actions),
        config.gamma,
    )
    return solution, policy


def solve_and_evaluate(
    key: str, config: ValueIterationConfig, progress: ProgressCallback | None = None
) -> OptimalRow:
    """Value iteration for one reward of ``REWARDS``, then its greedy policy on the 100 starts.

    Whatever reward the policy was optimised for, the evaluation scores it with the task's own
    (velocity-penalised) reward and counts steps as table 7.1 does (``evaluation.summarize``).
    """
    start = time.perf_counter()
    solution, policy = optimal_policy(key, config, progress)
    result = run_on_grid(policy)
    parts = reward_parts(result, MountainCarParams().wall_reward)
    return OptimalRow(key, solution, summarize(result), time.perf_counter() - start, parts)


def _cells(summary: EvaluationSummary) -> str:
    """Reward, steps and success of a summary as table columns."""
    return (
        f"{summary.mean_reward:>7.2f} {summary.mean_steps:>7.2f} {summary.success_percent:>7.0f}%"
    )


def format_table(rows: list[OptimalRow]) -> str:
    """The measured rows beside table 7.1's tabular row and SEED-NOTES's figures."""
    header = f"{'policy':<{LABEL_WIDTH}} {'reward':>7} {'steps':>7} {'success':>8}"
    lines = [f"{header}  {'sweeps':>6} residual {'goal':>6} {'walls':>6}"]
    for row in rows:
        solution = row.solution
        lines.append(
            f"{ROW_LABELS[row.key]:<{LABEL_WIDTH}} {_cells(row.summary)}  "
            f"{solution.iterations:>6d} {solution.residual:.1e}  "
            f"{row.parts['goal_reward']:>6.3f} {row.parts['wall_hits']:>6.2f}"
            + ("" if solution.converged else " NOT CONVERGED")
        )
    references = [
        ("table 7.1 Q-learning", TABLE_7_1_Q_LEARNING),
        ("table 7.1 Always Right", TABLE_7_1["always_right"]),
        *((REFERENCE_LABELS[key], summary) for key, summary in SEED_NOTES_OPTIMAL.items()),
    ]
    lines.extend(f"{label:<{LABEL_WIDTH}} {_cells(summary)}" for label, summary in references)
    return "\n".join(lines)


def plot_solutions(rows: list[OptimalRow], config: ValueIterationConfig, path: str | Path) -> None:
    """V and the greedy action over the grid, one column per reward, as PNG."""
    import matplotlib

    matplotlib.use("Agg")  # files only: no display on servers and CI
    import matplotlib.pyplot as plt

    params = MountainCarParams()
    extent = (params.min_position, params.goal_position, -params.max_speed, params.max_speed)
    actions = action_set(params, config.actions)
    figure, axes = plt.subplots(2, len(rows), figsize=(5.5 * len(rows), 8), squeeze=False)
    for column, row in enumerate(rows):
        value_ax, policy_ax = axes[0, column], axes[1, column]
        shown = value_ax.imshow(
            row.solution.values.T, origin="lower", extent=extent, aspect="auto", cmap="viridis"
        )
        figure.colorbar(shown, ax=value_ax, label="V")
        value_ax.set_title(f"{ROW_LABELS[row.key]}: value")
        forces = actions[row.solution.policy]  # (n_x, n_v)
        shown = policy_ax.imshow(
            forces.T, origin="lower", extent=extent, aspect="auto", cmap="coolwarm", vmin=-1, vmax=1
        )
        figure.colorbar(shown, ax=policy_ax, label="greedy force")
        policy_ax.set_title(f"{ROW_LABELS[row.key]}: policy")
        for ax in (value_ax, policy_ax):
            ax.set_xlabel("position x [m]")
            ax.set_ylabel("velocity v [m/step]")
    figure.suptitle(
        f"Mountain-car value iteration: {config.grid} x {config.grid} grid, "
        f"{config.actions} actions, gamma {config.gamma:g}, bilinear interpolation"
    )
    save_figure(figure, path)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``jaql bench mountain-car-optimal``."""
    defaults = ValueIterationConfig()
    parser.add_argument(
        "--grid",
        type=int,
        default=defaults.grid,
        metavar="N",
        help=f"grid points per state variable (default {defaults.grid})",
    )
    parser.add_argument(
        "--actions",
        type=int,
        default=defaults.actions,
        metavar="K",
        help=f"forces evenly spaced over [-1, 1] (default {defaults.actions})",
    )
    parser.add_argument(
        "--gamma", type=float, default=defaults.gamma, help=f"discount (default {defaults.gamma})"
    )
    parser.add_argument(
        "--tolerance",
        type=float,
        default=defaults.tolerance,
        help=f"stop at this Bellman residual (default {defaults.tolerance:g})",
    )
    parser.add_argument(
        "--max-iterations",
        type=int,
        default=defaults.max_iterations,
        metavar="N",
        help=f"sweeps before giving up (default {defaults.max_iterations})",
    )
    parser.add_argument("--plot", metavar="PNG", help="write V and the policy over the grid")


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Solve both rewards, print the table, optionally plot; return the figures for JSON."""
    config = ValueIterationConfig(
        grid=args.grid,
        actions=args.actions,
        gamma=args.gamma,
        tolerance=args.tolerance,
        max_iterations=args.max_iterations,
    )
    start = time.perf_counter()
    print(
        f"mountain-car optimal: value iteration (in place of 7.1's tabular Q-learning) on a "
        f"{config.grid} x {config.grid} grid (bilinear), {config.actions} actions, "
        f"gamma {config.gamma:g}, tolerance {config.tolerance:g}; "
        f"greedy policies scored on the 100 starts, {MAX_STEPS} steps",
        flush=True,
    )
    rows = []
    for key in REWARDS:

        def report(iterations: int, residual: float, key: str = key) -> None:
            print(f"  {key}: iteration {iterations:5d}, residual {residual:.2e}", flush=True)

        rows.append(solve_and_evaluate(key, config, report))
    print(format_table(rows))
    if args.plot:
        plot_solutions(rows, config, args.plot)
    return {
        "rows": {row.key: row_figures(row) for row in rows},
        "references": {
            "table_7_1_q_learning": summary_figures(TABLE_7_1_Q_LEARNING),
            "seed_notes": {key: summary_figures(s) for key, s in SEED_NOTES_OPTIMAL.items()},
        },
        "seconds": time.perf_counter() - start,
        "config": {**asdict(config), "interpolation": "bilinear", "max_steps": MAX_STEPS},
    }


BENCHES = [
    Bench(
        name="mountain-car-optimal",
        help="table 7.1's 'optimal' row: value iteration on a fine grid for the velocity-"
        "penalised and the flat (time-optimal) goal reward, greedy policies on the 100 starts",
        add_arguments=add_arguments,
        run=run,
    )
]
