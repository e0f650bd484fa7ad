"""JAQL: two-phase learning from demonstrations and reinforcement (Smart 2002, chapter 5).

Phase one: a supplied policy or a person drives and the learner only watches (5.4.1). Phase
two: the learner drives greedily with epsilon-greedy Gaussian exploration; where its value
function "does not know" the current state, the supplied policy acts instead (5.4.2). The
reverse experience cache (5.5.2) stacks experiences and backs them up last-first from every
non-zero reward and at the end of each episode, optionally with lambda-returns along the
stack (ours); show-and-tell marks (5.5.3) put rewarded points into the value function before
learning.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import IntEnum, StrEnum
from typing import Any, NamedTuple, Protocol

import numpy as np

from learner.returns import check_trace_decay
from learner.types import FloatArray


class ValueFunction(Protocol):
    """What JAQL needs of an approximator: HEDGER and the baselines all provide it."""

    def predict(self, states: FloatArray, actions: FloatArray) -> Any: ...

    def greedy_many(self, states: FloatArray) -> Any: ...

    def update(
        self,
        state: FloatArray,
        action: FloatArray,
        reward: float,
        next_state: FloatArray,
        terminal: bool,
        next_return: float | None = None,
        trace_decay: float = 0.0,
    ) -> Any: ...  # with trace_decay > 0 the result needs .target (learner.hedger.Update)

    def add_point(self, state: FloatArray, action: FloatArray, value: float) -> None: ...

    def observe_reward(self, reward: float) -> None: ...


class Actor(StrEnum):
    """Who chose an action (every step records it)."""

    HUMAN = "human"
    SUPPLIED = "supplied policy"
    LEARNER = "learner"
    EXPLORATION = "exploration"
    FALLBACK = "fallback"  # the supplied policy, because the learner did not know


def check_explore_hold(hold: Any, example: str = "explore_hold=5") -> None:
    """ValueError naming the value and the fix unless hold is a whole number >= 1."""
    if isinstance(hold, bool) or not isinstance(hold, int | np.integer) or hold < 1:
        raise ValueError(
            f"explore_hold must be a whole number of steps >= 1, got {hold!r}; e.g. {example} "
            "to hold each exploratory push for 5 steps, or 1 for a fresh one at every step "
            "(the dissertation's)"
        )


def burst_probability(epsilon: float, hold: int) -> float:
    """The chance that a step not exploring starts a burst of ``hold`` exploring steps, such
    that a share epsilon of all steps explore: a renewal of g greedy steps (geometric, mean
    (1 - p) / p) and then hold exploring ones explores hold p / (hold p + 1 - p) of the time.
    epsilon itself for hold 1; 1 for epsilon 1."""
    return epsilon / (hold * (1.0 - epsilon) + epsilon)


class Phase(IntEnum):
    ONE = 1  # the demonstrator drives, the learner watches
    TWO = 2  # the learner drives


@dataclass(frozen=True)
class JaqlParams:
    """Action selection and the learning extras of chapter 5."""

    epsilon: float = 0.2  # probability of an exploratory action in phase two (7.3, 7.4)
    sigma: float = 0.03  # [action units] std of the Gaussian added to the greedy action
    reverse_cache: bool = True  # back up experiences last-first (5.5.2)
    fallback: bool = True  # the supplied policy acts where the learner does not know (5.4.2)
    trace_decay: float = 0.0  # lambda of the reverse cache's lambda-returns (ours; 0 is the
    # dissertation's one-step backup). Backing up a stack last-first, the experience after
    # this one has just been backed up, so its target G' is at hand and the target can be
    # r + gamma ((1 - lambda) max_a Q(s', a) + lambda G') (Peng and Williams' Q(lambda)).
    # One-step targets take the max over a fitted Q, and at gamma 0.99 an upward error of
    # 0.01 in that max is worth as much as a whole return along a run: the mountain-car
    # collapse (docs/results-mountain-car.md, "What the collapse is") and line-car's values
    # near 0. In a lambda-return the max weighs 1 - lambda, and the error settles at
    # gamma (1 - lambda) b / (1 - gamma) instead of gamma b / (1 - gamma): a tenth for
    # lambda 0.9.
    explore_hold: int = 1  # [steps] how long one exploratory perturbation lasts (ours; 1 is
    # the dissertation's fresh Gaussian at every exploratory step). With hold H a step that
    # is not exploring starts a burst with probability epsilon / (H (1 - epsilon) + epsilon),
    # and the burst adds one Gaussian draw to the greedy action for H steps, so that epsilon
    # stays the share of steps that explore. One step's push seldom changes where a car or
    # robot goes; H in a row can, and that is what a flat Q cannot tell the greedy search
    # (docs/results-mountain-car.md, "Held exploration").

    def __post_init__(self) -> None:
        if not 0 <= self.epsilon <= 1:
            raise ValueError(f"epsilon must be in [0, 1], got {self.epsilon}")
        if not self.sigma >= 0:  # written so that NaN fails too
            raise ValueError(f"sigma must be a number >= 0 (action units), got {self.sigma}")
        check_trace_decay(self.trace_decay)
        check_explore_hold(self.explore_hold)
        if self.trace_decay > 0 and not self.reverse_cache:
            raise ValueError(
                f"trace_decay {self.trace_decay} needs the reverse cache (the lambda-return "
                "of a step is built from the steps after it): turn reverse_cache on, or set "
                "trace_decay to 0"
            )


class Experience(NamedTuple):
    """One step, (o_t, a_t, r_{t+1}, o_{t+1}), and whether it ended the episode."""

    observation: FloatArray
    action: FloatArray
    reward: float
    next_observation: FloatArray
    terminal: bool  # the episode terminated (no bootstrap); truncation is not terminal


class Due(NamedTuple):
    """An experience waiting for its backup."""

    experience: Experience
    follows: bool  # the experience backed up just before it is its successor in the episode


class Decision(NamedTuple):
    action: FloatArray
    actor: Actor


Policy = Callable[[FloatArray], FloatArray]


@dataclass
class JaqlAgent:
    """Learns a value function from watched and own experience, and acts with it."""

    value_function: ValueFunction
    action_low: FloatArray
    action_high: FloatArray
    rng: np.random.Generator
    params: JaqlParams = field(default_factory=JaqlParams)
    supplied_policy: Policy | None = None  # consulted in phase two where the learner is unsure
    cache: list[Experience] = field(default_factory=list)  # the reverse cache's stack
    backlog: deque[Due] = field(default_factory=deque)  # due for backup, in order
    backups: int = 0  # experiences learned from so far
    last_target: float | None = None  # the last backup's target: G' for its predecessor
    last_greedy: tuple[FloatArray, FloatArray, float] | None = None  # (state, action, value)
    held_noise: FloatArray | None = None  # the exploratory burst's Gaussian (explore_hold)
    hold_left: int = 0  # the burst's steps still to come, this one included

    def __post_init__(self) -> None:
        self.action_low = np.atleast_1d(np.asarray(self.action_low, dtype=float))
        self.action_high = np.atleast_1d(np.asarray(self.action_high, dtype=float))

    # ---- acting -------------------------------------------------------------------------
    def greedy(self, observation: FloatArray) -> tuple[FloatArray, bool]:
        """The greedy action and whether the learner knows its value (a confident answer)."""
        observation = np.asarray(observation, dtype=float)
        found = self.value_function.greedy_many(observation[None, :])
        action = found.actions[0]
        self.last_greedy = (observation.copy(), action.copy(), float(found.values[0]))
        prediction = self.value_function.predict(observation[None, :], action[None, :])
        return action, bool(prediction.source[0] == 0)  # Source.LWR: a confident prediction

    def decide(self, observation: FloatArray) -> Decision:
        """Phase two's choice: fallback where unsure, else epsilon-greedy with noise."""
        action, knows = self.greedy(observation)
        if not knows and self.params.fallback and self.supplied_policy is not None:
            return Decision(self._clip(self.supplied_policy(observation)), Actor.FALLBACK)
        noise = self._exploration_noise(action.shape)
        if noise is not None:
            return Decision(self._clip(action + noise), Actor.EXPLORATION)
        return Decision(action, Actor.LEARNER)

    def _exploration_noise(self, shape: tuple[int, ...]) -> FloatArray | None:
        """This step's exploratory perturbation, or None to act greedily: a burst goes on,
        or one starts with burst_probability (epsilon with no hold)."""
        hold = self.params.explore_hold
        if self.hold_left <= 0 and self.rng.random() < burst_probability(self.params.epsilon, hold):
            self.held_noise = self.rng.normal(0.0, self.params.sigma, size=shape)
            self.hold_left = hold
        if self.hold_left <= 0 or self.held_noise is None:
            return None
        self.hold_left -= 1
        return self.held_noise

    def _clip(self, action: FloatArray) -> FloatArray:
        return np.clip(
            np.asarray(action, dtype=float).reshape(-1), self.action_low, self.action_high
        )

    # ---- learning -----------------------------------------------------------------------
    def observe(self, experience: Experience) -> int:
        """Learn from one step; with the reverse cache, stack it and back up the stack from
        a non-zero reward. Returns how many backups were done now."""
        self.queue(experience)
        return self.work()

    def end_episode(self) -> int:
        """Back up whatever the cache still holds (the episode is over)."""
        self.queue_episode_end()
        return self.work()

    def flush(self) -> int:
        """Back up the stacked experiences, newest first, and empty the stack."""
        return self.end_episode()

    # Real-time control cannot stop for a whole episode's backups at once: queue() and
    # queue_episode_end() only decide what is due and in which order (exactly as observe()
    # and end_episode() would), and work() does the backups as time allows. The value
    # function therefore goes through the same updates in the same order either way.
    def queue(self, experience: Experience) -> None:
        """Stack one step (or, without the reverse cache, make it due at once)."""
        if not self.params.reverse_cache:
            self.backlog.append(Due(experience, follows=False))
            return
        self.cache.append(experience)
        if experience.reward != 0:
            self._release()

    def queue_episode_end(self) -> None:
        """The episode is over: everything on the stack becomes due, newest first. An
        exploratory burst ends with it."""
        self.hold_left = 0
        self._release()

    def _release(self) -> None:
        # The stack holds consecutive steps of one episode: newest first, each one after the
        # first follows the one backed up before it.
        newest_first = reversed(self.cache)
        self.backlog.extend(Due(e, follows=i > 0) for i, e in enumerate(newest_first))
        self.cache.clear()

    def work(self, deadline: float | None = None) -> int:
        """Do due backups, oldest due first, until none are left or time.monotonic() passes
        deadline (at least one is done); returns how many were done."""
        done = 0
        while self.backlog and (deadline is None or done == 0 or time.monotonic() < deadline):
            self._backup(self.backlog.popleft())
            done += 1
        return done

    @property
    def pending(self) -> int:
        """Experiences not yet learned from: on the stack or due."""
        return len(self.cache) + len(self.backlog)

    def _backup(self, due: Due) -> None:
        e = due.experience
        tracing = self.params.trace_decay > 0
        # Empty: the dissertation's one-step backup, which every value function takes.
        chain: dict[str, float] = {}
        if tracing and due.follows and self.last_target is not None:
            chain = {"next_return": self.last_target, "trace_decay": self.params.trace_decay}
        update = self.value_function.update(
            e.observation, e.action, e.reward, e.next_observation, e.terminal, **chain
        )
        # Kept only while tracing: a target left from before trace_decay was turned off and
        # on again must not be chained to.
        self.last_target = float(update.target) if tracing else None
        self.backups += 1

    # ---- show-and-tell (5.5.3) ----------------------------------------------------------
    def show_and_tell(self, observations: FloatArray, reward: float, actions_per_mark: int) -> int:
        """Put marked observations, each with random actions and the given reward, into the
        value function as terminal experiences; returns the points added."""
        if actions_per_mark < 1:
            raise ValueError(f"actions_per_mark must be >= 1, got {actions_per_mark}")
        if not np.isfinite(reward):
            raise ValueError(f"a mark's reward must be finite, got {reward}")
        self.value_function.observe_reward(reward)  # marks widen the reward bounds
        added = 0
        for observation in np.atleast_2d(np.asarray(observations, dtype=float)):
            for _ in range(actions_per_mark):
                action = self.rng.uniform(self.action_low, self.action_high)
                # A terminal experience's target is its reward: store that, not alpha * r.
                self.value_function.add_point(observation, action, reward)
                added += 1
        return added
