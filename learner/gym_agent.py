"""JAQL for any Gymnasium env with Box spaces, or from recorded steps (Smart 2002, chapter 5)."""

from __future__ import annotations

import zipfile
from pathlib import Path
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from learner.hedger import Hedger, HedgerParams
from learner.jaql import Experience, JaqlAgent, JaqlParams, Policy
from learner.types import BoolArray, FloatArray

TRANSITION_FIELDS = (
    "observations",
    "actions",
    "rewards",
    "next_observations",
    "terminated",
    "episode_ends",
)
"""The arrays of a transitions log, in Transitions' order and as named in its .npz file."""


class Transitions(NamedTuple):
    """Recorded experience: n steps (o_t, a_t, r_{t+1}, o_{t+1}), row i being step i.

    Episodes follow one another: an episode ends at each row where episode_ends is True
    (it terminated, was truncated, or the recording stopped). Learning treats the end of
    the arrays as the end of an episode too.
    """

    observations: FloatArray  # (n, observation dims)
    actions: FloatArray  # (n, action dims)
    rewards: FloatArray  # (n,)
    next_observations: FloatArray  # (n, observation dims)
    terminated: BoolArray  # (n,) the step ended the episode with no bootstrap (an MDP end)
    episode_ends: BoolArray  # (n,) the last step of an episode (terminated or not)

    @property
    def steps(self) -> int:
        """How many transitions (len() of a NamedTuple counts its fields)."""
        return len(self.rewards)


# ---- spaces and bounds --------------------------------------------------------------------
def box_bounds(space: gym.Space, name: str) -> tuple[FloatArray, FloatArray]:
    """(low, high) of a one-dimensional Box space as float64 vectors."""
    if not isinstance(space, spaces.Box):
        raise ValueError(
            f"the {name} space must be a gymnasium.spaces.Box, got {type(space).__name__} "
            f"({space}); JAQL needs continuous {name}s (for a Discrete space use a tabular "
            f"learner, or give the env a Box {name} space)"
        )
    if len(space.shape) != 1:
        raise ValueError(
            f"the {name} space must be a one-dimensional Box, got shape {space.shape}; "
            f"flatten it (gymnasium.wrappers.FlattenObservation for observations)"
        )
    return np.asarray(space.low, dtype=float), np.asarray(space.high, dtype=float)


def observation_bounds_of(
    env: gym.Env, observation_bounds: tuple[Any, Any] | None = None
) -> tuple[FloatArray, FloatArray]:
    """Finite (low, high) of the observations: the caller's, or else the observation space's."""
    low, high = box_bounds(env.observation_space, "observation")
    if observation_bounds is not None:
        return _given_observation_bounds(observation_bounds, len(low))
    _require_finite(
        low,
        high,
        "observation",
        "HEDGER scales every input by finite bounds, so pass observation_bounds=(low, high) "
        "with finite values covering the observations you expect",
    )
    return low, high


def _require_finite(low: FloatArray, high: FloatArray, name: str, advice: str) -> None:
    """A ValueError naming the first dimension of a Box with an infinite bound, and the fix."""
    for i in range(len(low)):
        if not (np.isfinite(low[i]) and np.isfinite(high[i])):
            raise ValueError(
                f"{name} dimension {i} has infinite bounds [{low[i]}, {high[i]}]; {advice}"
            )


def _given_observation_bounds(bounds: tuple[Any, Any], dims: int) -> tuple[FloatArray, FloatArray]:
    try:
        low, high = (np.asarray(b, dtype=float).reshape(-1) for b in bounds)
    except (TypeError, ValueError) as error:
        raise ValueError(
            f"observation_bounds must be (low, high), two vectors of {dims} numbers, got {bounds!r}"
        ) from error
    if low.shape != (dims,) or high.shape != (dims,):
        raise ValueError(
            f"observation_bounds must be two vectors of {dims} numbers (one per observation "
            f"dimension), got shapes {low.shape} and {high.shape}"
        )
    bad = np.flatnonzero(~(np.isfinite(low) & np.isfinite(high) & (low <= high)))
    if len(bad):
        i = int(bad[0])
        raise ValueError(
            f"observation_bounds dimension {i} is [{low[i]}, {high[i]}]; every dimension "
            f"needs finite bounds with low <= high"
        )
    return low, high


def action_bounds_of(env: gym.Env) -> tuple[FloatArray, FloatArray]:
    """Finite (low, high) of the action space."""
    low, high = box_bounds(env.action_space, "action")
    _require_finite(
        low,
        high,
        "action",
        "JAQL searches and clips actions within finite bounds, so give the env a bounded Box "
        "action space (an ActionWrapper that declares one)",
    )
    return low, high


def reward_bounds_of(env: gym.Env) -> tuple[float, float] | None:
    """The env's declared (r_min, r_max), if it declares a finite one, else None.

    Gymnasium 1.0 dropped Env.reward_range; older environments and some of one's own still
    declare it. With None, HEDGER widens its reward bounds from the rewards it sees (4.6.4).
    """
    declared = getattr(env, "reward_range", None) or getattr(env.unwrapped, "reward_range", None)
    if declared is None:
        return None
    try:
        r_min, r_max = (float(r) for r in declared)
    except (TypeError, ValueError) as error:
        raise ValueError(
            f"the env's reward_range must be (r_min, r_max), got {declared!r}"
        ) from error
    if not (np.isfinite(r_min) and np.isfinite(r_max) and r_min <= r_max):
        return None
    return r_min, r_max


def episode_limit(env: gym.Env) -> int | None:
    """Most steps in an episode, if known: the TimeLimit of env.spec, or a max_steps the
    environment (or its params) declares, as this project's worlds do."""
    spec = getattr(env, "spec", None)
    if spec is not None and spec.max_episode_steps is not None:
        return int(spec.max_episode_steps)
    base = env.unwrapped
    steps = getattr(base, "max_steps", None) or getattr(
        getattr(base, "params", None), "max_steps", None
    )
    return int(steps) if isinstance(steps, int | np.integer) and steps >= 1 else None


# ---- HEDGER and the agent -----------------------------------------------------------------
def default_hedger_params(env: gym.Env, observation_dims: int, action_dims: int) -> HedgerParams:
    """HEDGER's defaults fitted to the env: k large enough for its inputs (4.7.1), the episode
    limit as the n-step bound and the declared reward range, where known (4.6.4)."""
    k = max(HedgerParams().k, observation_dims + action_dims + 2)
    return HedgerParams(k=k, horizon=episode_limit(env), reward_bounds=reward_bounds_of(env))


def hedger_for_env(
    env: gym.Env,
    params: HedgerParams | None = None,
    observation_bounds: tuple[Any, Any] | None = None,
) -> Hedger:
    """A HEDGER over the env's (observation, action) inputs, scaled by the spaces' bounds.

    observation_bounds: (low, high) replacing the observation space's bounds, needed where
    those are infinite. params: HEDGER's settings; None gives default_hedger_params.
    """
    state_low, state_high = observation_bounds_of(env, observation_bounds)
    action_low, action_high = action_bounds_of(env)
    if params is None:
        params = default_hedger_params(env, len(state_low), len(action_low))
    return Hedger(state_low, state_high, action_low, action_high, params)


def make_agent(
    env: gym.Env,
    rng: np.random.Generator,
    params: JaqlParams | None = None,
    hedger_params: HedgerParams | None = None,
    supplied_policy: Policy | None = None,
    observation_bounds: tuple[Any, Any] | None = None,
) -> JaqlAgent:
    """A JAQL agent for the env: a HEDGER from hedger_for_env, acting within the action box.

    supplied_policy, if given, acts in phase two where the learner does not know (5.4.2).
    """
    hedger = hedger_for_env(env, hedger_params, observation_bounds)
    return JaqlAgent(
        hedger,
        hedger.action_low,
        hedger.action_high,
        rng,
        params or JaqlParams(),
        supplied_policy=supplied_policy,
    )


def greedy_policy(agent: JaqlAgent) -> Policy:
    """The agent's greedy policy: no exploration, no fallback, no learning."""
    return lambda observation: agent.greedy(np.asarray(observation, dtype=float))[0]


# ---- transitions: checking, learning, files -----------------------------------------------
def check_transitions(transitions: Transitions) -> Transitions:
    """The transitions as float64 and bool arrays, after checking their shapes and values."""
    observations = _float_rows(transitions.observations, "observations")
    n, dims = observations.shape
    actions = _float_rows(transitions.actions, "actions", n)
    next_observations = _float_rows(transitions.next_observations, "next_observations", n)
    if next_observations.shape[1] != dims:
        raise ValueError(
            f"next_observations has {next_observations.shape[1]} columns but observations "
            f"has {dims}; both hold one observation per row"
        )
    rewards = _float_column(transitions.rewards, "rewards", n)
    terminated = _flags(transitions.terminated, "terminated", n)
    episode_ends = _flags(transitions.episode_ends, "episode_ends", n)
    loose = np.flatnonzero(terminated & ~episode_ends)
    if len(loose):
        raise ValueError(
            f"episode_ends is False at row {int(loose[0])} where terminated is True; a "
            f"terminated step ends its episode, so set episode_ends there too"
        )
    return Transitions(observations, actions, rewards, next_observations, terminated, episode_ends)


def _as_array(values: Any, name: str, dtype: type) -> np.ndarray:
    try:
        return np.asarray(values, dtype=dtype)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be an array of numbers, got {values!r:.80}") from error


def _float_rows(values: Any, name: str, rows: int | None = None) -> FloatArray:
    """A finite (rows, dims) float array."""
    array = _as_array(values, name, float)
    if array.ndim != 2:
        raise ValueError(
            f"{name} must be 2-D, one row per transition, got shape {array.shape}; "
            f"reshape a single-dimensional quantity to (n, 1)"
        )
    if rows is not None and len(array) != rows:
        raise ValueError(
            f"{name} has {len(array)} rows but observations has {rows}; every field needs "
            f"one row per transition"
        )
    _check_finite(array, name)
    return array


def _float_column(values: Any, name: str, rows: int) -> FloatArray:
    """A finite (rows,) float array."""
    array = _as_array(values, name, float)
    if array.shape != (rows,):
        raise ValueError(
            f"{name} must have shape ({rows},), one value per transition, got {array.shape}"
        )
    _check_finite(array, name)
    return array


def _check_finite(array: np.ndarray, name: str) -> None:
    finite_rows = np.isfinite(array).all(axis=tuple(range(1, array.ndim)))  # (n,)
    bad = np.flatnonzero(~finite_rows)
    if len(bad):
        row = int(bad[0])
        raise ValueError(
            f"{name} holds NaN or infinity at row {row} ({array[row]}) and {len(bad) - 1} more "
            f"row(s); drop or repair those transitions"
        )


def _flags(values: Any, name: str, rows: int) -> BoolArray:
    """A (rows,) bool array from bools or 0/1 numbers."""
    array = np.asarray(values)
    if array.shape != (rows,):
        raise ValueError(
            f"{name} must have shape ({rows},), one flag per transition, got {array.shape}"
        )
    if array.dtype != bool:
        if array.dtype.kind not in "iuf" or not np.isin(array, (0, 1)).all():
            raise ValueError(f"{name} must hold booleans (or 0 and 1), got {array[:8]}...")
        array = array.astype(bool)
    return array


def learn_from_transitions(agent: JaqlAgent, transitions: Transitions) -> int:
    """Learn from recorded steps as phase-one experience, with no environment (5.4.1).

    Each step goes through the agent's own observe() and each episode end through
    end_episode(), so the reverse experience cache orders the backups exactly as it would
    have live. Returns the number of backups done (one per transition).
    """
    t = check_transitions(transitions)
    _check_against_agent(agent, t)
    done = 0
    for i in range(t.steps):
        experience = Experience(
            t.observations[i],
            t.actions[i],
            float(t.rewards[i]),
            t.next_observations[i],
            bool(t.terminated[i]),
        )
        done += agent.observe(experience)
        if t.episode_ends[i]:
            done += agent.end_episode()
    return done + agent.end_episode()  # a log that stops mid-episode ends there


def _check_against_agent(agent: JaqlAgent, t: Transitions) -> None:
    """The transitions fit the agent: action width and box, observation width."""
    if t.actions.shape[1] != len(agent.action_low):
        raise ValueError(
            f"actions has {t.actions.shape[1]} columns but the agent acts in "
            f"{len(agent.action_low)} dimensions; record the same environment's actions"
        )
    outside = np.flatnonzero(
        ((t.actions < agent.action_low) | (t.actions > agent.action_high)).any(axis=1)
    )
    if len(outside):
        row = int(outside[0])
        raise ValueError(
            f"actions at row {row} ({t.actions[row]}) lie outside the agent's action box "
            f"[{agent.action_low}, {agent.action_high}]; clip them to the box (the actions "
            f"the environment actually applied)"
        )
    state_low = getattr(agent.value_function, "state_low", None)
    if state_low is not None and t.observations.shape[1] != len(state_low):
        raise ValueError(
            f"observations has {t.observations.shape[1]} columns but the agent's value "
            f"function takes {len(state_low)}; record the same environment's observations"
        )


def save_transitions(path: str | Path, transitions: Transitions) -> None:
    """Write the transitions to one .npz file (plain arrays, no pickle)."""
    t = check_transitions(transitions)
    np.savez(path, **dict(zip(TRANSITION_FIELDS, t, strict=True)))


def load_transitions(path: str | Path) -> Transitions:
    """Read transitions written by save_transitions (or any .npz holding the six arrays)."""
    try:
        data = np.load(path, allow_pickle=False)
    except zipfile.BadZipFile as error:
        raise ValueError(f"{path} is not a readable .npz file ({error})") from error
    except ValueError as error:  # neither .npy nor .npz: numpy would try pickle
        raise ValueError(f"{path} is not an .npz file of transitions ({error})") from error
    if not isinstance(data, np.lib.npyio.NpzFile):
        raise ValueError(f"{path} holds one array, not an .npz of {list(TRANSITION_FIELDS)}")
    with data:
        arrays = [_npz_array(data, name, path) for name in TRANSITION_FIELDS]
    return check_transitions(Transitions(*arrays))


def _npz_array(data: Any, name: str, path: str | Path) -> np.ndarray:
    if name not in data.files:
        raise ValueError(
            f"{path} has no '{name}' array (it holds {sorted(data.files)}); a transitions "
            f"file holds {list(TRANSITION_FIELDS)}"
        )
    try:
        return data[name]
    except ValueError as error:  # an object array, which only pickle could read
        raise ValueError(
            f"{path}: '{name}' cannot be read without pickle ({error}); save it as a plain "
            f"numeric array"
        ) from error


# ---- recording ----------------------------------------------------------------------------
def record_transitions(
    env: gym.Env,
    policy: Policy,
    episodes: int,
    max_steps: int | None = None,
    seed: int | None = None,
    options: dict[str, Any] | None = None,
) -> Transitions:
    """Run the policy for some episodes and record every step.

    The policy's action, clipped to the action box as JaqlAgent clips its own, is what the
    env gets and what is recorded. seed seeds the first reset only (Gymnasium's convention),
    options go to every reset; max_steps caps each episode (default: episode_limit(env)).
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    limit = max_steps if max_steps is not None else episode_limit(env)
    if limit is None or limit < 1:
        raise ValueError(
            f"max_steps must be >= 1, got {max_steps}; pass it when the env has no time limit"
        )
    low, high = action_bounds_of(env)
    rows: list[tuple] = []
    for episode in range(episodes):
        reset_seed = seed if episode == 0 else None
        rows.extend(_record_episode(env, policy, (low, high), limit, reset_seed, options))
    columns = [np.array(column) for column in zip(*rows, strict=True)]
    return check_transitions(Transitions(*columns))


def _record_episode(
    env: gym.Env,
    policy: Policy,
    box: tuple[FloatArray, FloatArray],
    limit: int,
    seed: int | None,
    options: dict[str, Any] | None,
) -> list[tuple]:
    """One episode's rows, each in Transitions' field order."""
    observation, _ = env.reset(seed=seed, options=options)
    begin = getattr(policy, "begin_episode", None)
    if callable(begin):
        begin()
    rows = []
    for step in range(1, limit + 1):
        action = _policy_action(policy, observation, box)
        next_observation, reward, terminated, truncated, _ = env.step(action)
        end = bool(terminated or truncated or step == limit)
        rows.append(
            (
                np.asarray(observation, dtype=float),
                action,
                float(reward),
                np.asarray(next_observation, dtype=float),
                bool(terminated),
                end,
            )
        )
        if end:
            break
        observation = next_observation
    return rows


def _policy_action(
    policy: Policy, observation: Any, box: tuple[FloatArray, FloatArray]
) -> FloatArray:
    low, high = box
    action = np.asarray(policy(observation), dtype=float).reshape(-1)
    if action.shape != low.shape or not np.all(np.isfinite(action)):
        raise ValueError(f"the policy must return {len(low)} finite action value(s), got {action}")
    return np.clip(action, low, high)


def episode_returns(transitions: Transitions) -> FloatArray:
    """Total reward of each recorded episode, shape (episodes,)."""
    t = check_transitions(transitions)
    if t.steps == 0:
        return np.zeros(0)
    ends = t.episode_ends.copy()
    ends[-1] = True  # a recording that stops mid-episode ends there
    episode = np.concatenate([[0], np.cumsum(ends)[:-1]])  # (n,) episode index of each row
    return np.bincount(episode, weights=t.rewards, minlength=int(ends.sum()))
