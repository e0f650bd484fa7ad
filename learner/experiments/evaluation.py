"""Policy evaluation from fixed start states (Smart 2002, section 6.1.1)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
import numpy.typing as npt

Policy = Callable[[Any], Any]
"""A control policy: observation -> action."""

SUCCESS_KEYS = ("reached_goal", "is_success")
"""``info`` keys that report whether a step reached the goal, in order of precedence."""


class EvaluationResult(NamedTuple):
    """One evaluation episode per start state, all arrays of shape (n_starts,)."""

    total_reward: npt.NDArray[np.float64]  # undiscounted return of each run
    steps: npt.NDArray[np.int64]  # transitions taken, including the one that ended the run
    success: npt.NDArray[np.bool_]  # the run reached the goal
    final_reward: npt.NDArray[np.float64] | None = None  # the reward of each run's last step


class EvaluationSummary(NamedTuple):
    """Section 6.1.1's three performance metrics, averaged over the runs."""

    mean_reward: float
    mean_steps: float  # steps to goal as the dissertation counts them; see steps_to_goal
    success_percent: float  # in [0, 100]


class EpisodeResult(NamedTuple):
    """One run."""

    total_reward: float  # undiscounted return
    steps: int  # transitions taken, including the one that ended the run
    success: bool  # the run reached the goal
    final_reward: float = 0.0  # the reward of the run's last step


def check_max_steps(max_steps: int) -> None:
    """ValueError unless max_steps is a positive int."""
    if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1:
        raise ValueError(f"max_steps must be a positive int, got {max_steps!r}; pass e.g. 200")


def reached_goal(terminated: bool, info: Mapping[str, Any]) -> bool:
    """Whether the step that ended a run reached the goal.

    The step's ``info`` decides when it has one of ``SUCCESS_KEYS`` (the worlds of ``sim`` set
    ``reached_goal``; ``is_success`` is the wider Gymnasium convention); otherwise a run
    succeeds exactly when it terminates.
    """
    for key in SUCCESS_KEYS:
        if key in info:
            return bool(info[key])
    return terminated


def run_from_options(
    env: gym.Env, policy: Policy, options: Mapping[str, Any], max_steps: int
) -> EpisodeResult:
    """One run after ``env.reset(options=options)``, for at most ``max_steps`` steps.

    The run ends when the environment terminates or truncates, or after ``max_steps`` steps.
    Policies with per-run state are the caller's business (call their ``begin_episode``).
    """
    check_max_steps(max_steps)
    observation, _ = env.reset(options=dict(options))
    total_reward = 0.0
    for step in range(1, max_steps + 1):
        observation, reward, terminated, truncated, info = env.step(policy(observation))
        total_reward += float(reward)
        if terminated or truncated:
            return EpisodeResult(total_reward, step, reached_goal(terminated, info), float(reward))
    return EpisodeResult(total_reward, max_steps, reached_goal(False, info), float(reward))


def evaluate_policy(
    env: gym.Env, policy: Policy, starts: npt.ArrayLike, max_steps: int
) -> EvaluationResult:
    """Run ``policy`` once from every row of ``starts`` (shape (n_starts, state_dim)).

    The environment must accept ``reset(options={"state": start})``. See ``run_from_options``
    for when a run ends and ``reached_goal`` for what counts as a success. Learning is the caller's
    business: pass a policy that does not learn (section 6.1.1 evaluates greedily).
    """
    starts = np.asarray(starts, dtype=np.float64)
    if starts.ndim != 2 or len(starts) == 0:
        raise ValueError(
            f"starts must be a non-empty 2-d array (n_starts, state_dim), got shape {starts.shape}"
        )
    check_max_steps(max_steps)
    runs = [run_from_options(env, policy, {"state": start}, max_steps) for start in starts]
    rewards, steps, successes, finals = zip(*runs, strict=True)
    return EvaluationResult(
        total_reward=np.array(rewards, dtype=np.float64),
        steps=np.array(steps, dtype=np.int64),
        success=np.array(successes, dtype=np.bool_),
        final_reward=np.array(finals, dtype=np.float64),
    )


def steps_to_goal(result: EvaluationResult) -> npt.NDArray[np.int64]:
    """Each run's length as table 7.1 counts it, shape (n_starts,).

    The dissertation counts the steps taken *before* the goal: the transition that arrives at
    the goal ends the run and is not counted (a zero-based step counter read when the loop
    breaks). A run that never arrives counts all its steps (200 in section 6.1.1). This is the
    count that reproduces table 7.1: the plain transition count exceeds its steps column by
    exactly one per successful run for all three deterministic policies (176.66 vs 176.54 with
    12 successes, 153.78 vs 153.53 with 25, 72.87 vs 72.07 with 80). No rule about the ten
    starts on the goal line alone can explain that: counting each of them as 0 steps instead
    of 1 moves the grid's total by at most 10 steps, but always-right is 80 steps short.
    """
    return result.steps - result.success.astype(np.int64)


def summarize(result: EvaluationResult) -> EvaluationSummary:
    """Mean reward, mean steps to goal (see ``steps_to_goal``) and success percentage."""
    return EvaluationSummary(
        mean_reward=float(np.mean(result.total_reward)),
        mean_steps=float(np.mean(steps_to_goal(result))),
        success_percent=100.0 * float(np.mean(result.success)),
    )


def reward_parts(result: EvaluationResult, wall_reward: float) -> dict[str, float]:
    """A mountain-car run earns its goal reward on arrival and wall_reward per hit of the left
    wall, nothing else (A.1): per start, the mean goal reward (0 for a run that never
    arrives) and the mean number of wall hits. With A.1's wall reward of -1,
    reward = goal_reward - wall_hits."""
    if result.final_reward is None:
        raise ValueError(
            "reward_parts needs each run's final reward (evaluate_policy and evaluate_greedy "
            "record it)"
        )
    if not wall_reward < 0:
        raise ValueError(f"wall_reward must be negative to count wall hits, got {wall_reward}")
    goal = np.where(result.success, result.final_reward, 0.0)
    hits = (result.total_reward - goal) / wall_reward
    return {"goal_reward": float(goal.mean()), "wall_hits": float(hits.mean())}
