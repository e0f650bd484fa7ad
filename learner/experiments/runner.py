"""Running JAQL episodes and vectorised greedy evaluations (Smart 2002, 5.4, 6.1.1)."""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np

from learner.experiments.evaluation import EvaluationResult
from learner.jaql import Actor, Experience, JaqlAgent, Phase, Policy

SOURCE_LWR = 0  # the prediction source code of a confident (non-default) answer


class EpisodeResult(NamedTuple):
    """One learning episode."""

    steps: int
    total_reward: float
    success: bool
    actors: dict[str, int]  # how many steps each actor chose


def _begin(policy: Policy | None) -> None:
    begin = getattr(policy, "begin_episode", None)
    if callable(begin):
        begin()


def run_learning_episode(
    env: gym.Env,
    agent: JaqlAgent,
    phase: Phase,
    max_steps: int,
    demonstrator: Policy | None = None,
    options: dict[str, Any] | None = None,
    on_step: Callable[[Experience, Actor], None] | None = None,
) -> EpisodeResult:
    """One episode that the agent learns from: the demonstrator drives in phase one, the
    agent in phase two (its supplied policy, if any, as the fallback)."""
    if phase == Phase.ONE and demonstrator is None:
        raise ValueError("phase one needs a demonstrator: pass a supplied policy or a human")
    observation, _ = env.reset(options=options)
    _begin(demonstrator)
    _begin(agent.supplied_policy)
    actors: Counter[str] = Counter()
    total, success, steps = 0.0, False, 0
    for steps in range(1, max_steps + 1):  # noqa: B007 (steps is read after the loop)
        if phase == Phase.ONE:
            action, actor = np.asarray(demonstrator(observation), dtype=float), Actor.SUPPLIED
        else:
            action, actor = agent.decide(observation)
        next_observation, reward, terminated, truncated, info = env.step(action)
        experience = Experience(observation, action, float(reward), next_observation, terminated)
        agent.observe(experience)
        if on_step is not None:
            on_step(experience, actor)
        actors[actor.value] += 1
        total += float(reward)
        observation = next_observation
        if terminated or truncated:
            success = bool(terminated and info.get("reached_goal", True))
            break
    agent.end_episode()
    return EpisodeResult(steps, total, success, dict(actors))


class GreedyEvaluation(NamedTuple):
    """Greedy runs from fixed starts, as section 6.1.1 evaluates."""

    result: EvaluationResult
    non_default_share: float  # share of the greedy actions whose value was a confident answer


class GreedyStep(NamedTuple):
    """One step of a greedy evaluation run, as ``evaluate_greedy`` reports it to an observer."""

    start: int  # which start the run began from
    observation: Any  # before the step
    action: Any
    value: float  # the greedy search's value of the action
    reward: float
    next_observation: Any
    reached_goal: bool  # the step ended the run at the goal


def evaluate_greedy(
    make_env: Callable[[], gym.Env],
    value_function: Any,
    start_options: Sequence[dict[str, Any]],
    max_steps: int,
    on_step: Callable[[GreedyStep], None] | None = None,
) -> GreedyEvaluation:
    """Run the greedy policy from every start at once: one batched greedy search per step
    over all still-running episodes. No exploration, no learning. ``on_step``, if given,
    sees every step, runs in start order within a step."""
    envs = [make_env() for _ in start_options]
    observations = np.array(
        [env.reset(options=o)[0] for env, o in zip(envs, start_options, strict=True)]
    )
    n = len(envs)
    totals, steps, success = np.zeros(n), np.zeros(n, dtype=np.int64), np.zeros(n, dtype=bool)
    running, last_reward = np.ones(n, dtype=bool), np.zeros(n)
    confident = asked = 0
    for _ in range(max_steps):
        active = np.flatnonzero(running)
        if len(active) == 0:
            break
        found = value_function.greedy_many(observations[active])
        sources = value_function.predict(observations[active], found.actions).source
        confident += int(np.sum(sources == SOURCE_LWR))
        asked += len(active)
        for row, i in enumerate(active):
            before = observations[i].copy() if on_step is not None else None
            observation, reward, terminated, truncated, info = envs[i].step(found.actions[row])
            observations[i] = observation
            totals[i] += float(reward)
            last_reward[i] = float(reward)
            steps[i] += 1
            if terminated or truncated:
                running[i] = False
                success[i] = bool(terminated and info.get("reached_goal", True))
            if on_step is not None:
                value = float(found.values[row])
                reached = bool(success[i])
                on_step(
                    GreedyStep(
                        int(i),
                        before,
                        found.actions[row],
                        value,
                        float(reward),
                        observation,
                        reached,
                    )
                )
    result = EvaluationResult(totals, steps, success, last_reward)
    return GreedyEvaluation(result, confident / asked if asked else 0.0)
