"""Mountain-car with a continuous action (Smart 2002, appendix A.1; dynamics per SEED-NOTES)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sim.types import FloatArray
from sim.validation import check_option_keys, clip_action, finite_vector, positive_int

_GRID_SIZE = 10  # evaluation grid points per state variable (section 6.1.1: 100 starts)

EVALUATION_STARTS: FloatArray = np.array(
    [
        (x, v)
        for x in np.linspace(-1.2, 0.5, _GRID_SIZE)
        for v in np.linspace(-0.07, 0.07, _GRID_SIZE)
    ]
)
"""The 100 evaluation starts of section 6.1.1, rows (x [m], v [m/step]), shape (100, 2).

A 10 x 10 grid, bounds included, ordered position-major. The last ten rows sit on the goal line.
"""
EVALUATION_STARTS.setflags(write=False)

DEMONSTRATION_START: tuple[float, float] = (-math.pi / 6, 0.0)
"""Phase-one demonstrations start at rest at the valley bottom (section 6.2, SEED-NOTES)."""


@dataclass(frozen=True)
class MountainCarParams:
    """Constants of the Singh and Sutton mountain-car that reproduce table 7.1."""

    min_position: float = -1.2  # [m] left wall; also the lower observation bound
    goal_position: float = 0.5  # [m] reaching x >= this ends the episode; upper bound of x
    max_speed: float = 0.07  # [m/step] |v| is clipped to this
    force: float = 0.001  # [m/step^2] velocity change per unit of action
    gravity: float = 0.0025  # [m/step^2] amplitude of the slope term
    hill_frequency: float = 3.0  # [1/m] the hill is y = sin(hill_frequency * x)
    max_action: float = 1.0  # actions are clipped to [-max_action, max_action]
    wall_reward: float = -1.0  # reward on the step that hits the left wall
    flat_goal_reward: bool = False  # True: goal reward 1; False: 1 - |v| / max_speed

    def __post_init__(self) -> None:
        if not self.min_position < self.goal_position:
            raise ValueError(
                f"need min_position < goal_position, got {self.min_position} and "
                f"{self.goal_position}; swap them or widen the track"
            )
        for name in ("max_speed", "force", "max_action"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value}")
        if not (math.isfinite(self.gravity) and self.gravity >= 0):
            raise ValueError(f"gravity must be >= 0 and finite, got {self.gravity}")

    @property
    def low(self) -> FloatArray:
        """Lower state bound (x, v), shape (2,)."""
        return np.array([self.min_position, -self.max_speed])

    @property
    def high(self) -> FloatArray:
        """Upper state bound (x, v), shape (2,)."""
        return np.array([self.goal_position, self.max_speed])


class Transition(NamedTuple):
    """One step of the dynamics."""

    state: FloatArray  # (x, v) after the step, shape (2,), inside the state bounds
    reward: float
    terminated: bool  # the car reached the goal
    hit_wall: bool  # the car hit the left wall on this step


def goal_reward(params: MountainCarParams, velocity: float) -> float:
    """Reward for arriving at the goal with the given velocity (A.1's two reward functions)."""
    if params.flat_goal_reward:
        return 1.0
    return 1.0 - abs(velocity) / params.max_speed


def step_dynamics(params: MountainCarParams, state: FloatArray, action: float) -> Transition:
    """Advance (x, v) by one step under an action already clipped to the action bounds.

    The reported position is held within [min_position, goal_position]: the wall stops the car,
    and a car past the goal line is reported on it (the episode ends there anyway).
    """
    x, v = float(state[0]), float(state[1])
    v = v + params.force * action - params.gravity * math.cos(params.hill_frequency * x)
    v = min(max(v, -params.max_speed), params.max_speed)
    x = x + v  # semi-implicit: the new velocity moves the car
    if x <= params.min_position:
        return Transition(np.array([params.min_position, 0.0]), params.wall_reward, False, True)
    if x >= params.goal_position:
        reward = goal_reward(params, v)
        return Transition(np.array([params.goal_position, v]), reward, True, False)
    return Transition(np.array([x, v]), 0.0, False, False)


def validate_state(params: MountainCarParams, state: Any) -> FloatArray:
    """A start state (x, v) as an array of shape (2,); ValueError if it is outside the bounds."""
    array = finite_vector(state, 2, 'reset option "state" [x, v]')
    if np.any(array < params.low) or np.any(array > params.high):
        raise ValueError(
            f'reset option "state" {state!r} is outside the state bounds; need '
            f"{params.min_position} <= x <= {params.goal_position} and "
            f"|v| <= {params.max_speed}"
        )
    return array


class MountainCarEnv(gym.Env[FloatArray, FloatArray]):
    """Drive an under-powered car out of a valley to the top of the right-hand hill.

    ## Description
    Smart 2002, appendix A.1, after Singh and Sutton: the car must first reverse up the left
    hill to gather momentum. The dynamics are those of SEED-NOTES, which reproduce table 7.1
    (the printed ``g = 9.8`` update cannot be right).

    ## Observation
    ``ndarray`` of shape (2,), float64:

    | index | observation | min   | max  | unit   |
    |-------|-------------|-------|------|--------|
    | 0     | position x  | -1.2  | 0.5  | m      |
    | 1     | velocity v  | -0.07 | 0.07 | m/step |

    ## Actions
    ``Box(-1, 1, (1,), float64)``: the engine's push, -1 full reverse, 1 full forward. Scalars
    are accepted too. Actions outside [-1, 1] are clipped to the nearest bound; a NaN or
    infinite action raises ``ValueError``. Discrete policies use -1, 0 and 1.

    ## Dynamics
    ``v <- clip(v + 0.001 a - 0.0025 cos(3 x), -0.07, 0.07)``, then ``x <- x + v`` (new v).
    If then ``x <= -1.2`` the car hits the wall: ``x = -1.2, v = 0``. If ``x >= 0.5`` the car
    is at the goal; its position is reported as 0.5 so that observations stay in bounds.

    ## Reward
    -1 on a step that hits the left wall (the episode goes on); on the step that reaches the
    goal ``1 - |v| / 0.07`` (A.1's second reward function, used by tables 7.1 and 7.2), or 1
    with ``flat_goal_reward=True``; 0 on every other step.

    ## Starting state
    Uniformly random over the whole state box (phase-two training runs), or exactly
    ``options={"state": [x, v]}``, which must lie inside the box. A start on the goal line
    (``x = 0.5``) is not terminal: Gymnasium's ``reset`` cannot end an episode, so the first
    step moves the car as usual and ends the episode only if the car is still at ``x >= 0.5``.
    This is the counting that reproduces table 7.1's rewards (SEED-NOTES).

    ## Episode end
    Terminated when the car reaches ``x >= 0.5``. Truncated after ``max_steps`` steps.

    ## Arguments
    ``MountainCarEnv(params=None, *, flat_goal_reward=None, max_steps=200)``: ``params`` a
    ``MountainCarParams``; ``flat_goal_reward`` overrides ``params.flat_goal_reward``;
    ``max_steps`` the step limit (section 6.1.1 uses 200). ``info`` holds ``hit_wall`` and
    ``reached_goal`` (the car reached the goal on this step).
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 (Gymnasium's API)

    def __init__(
        self,
        params: MountainCarParams | None = None,
        *,
        flat_goal_reward: bool | None = None,
        max_steps: int = 200,
    ) -> None:
        params = params if params is not None else MountainCarParams()
        if flat_goal_reward is not None:
            params = replace(params, flat_goal_reward=bool(flat_goal_reward))
        max_steps = positive_int(max_steps, "max_steps")
        self.params = params
        self.max_steps = max_steps
        self.observation_space = spaces.Box(params.low, params.high, dtype=np.float64)
        max_action = np.array([params.max_action])
        self.action_space = spaces.Box(-max_action, max_action, dtype=np.float64)
        self._state: FloatArray = np.array(DEMONSTRATION_START)
        self._steps = 0

    def reset(
        self, *, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[FloatArray, dict[str, Any]]:
        """Start an episode at ``options["state"]`` or at a uniformly random state."""
        super().reset(seed=seed)
        options = check_option_keys(options, ("state",))
        if "state" in options:
            self._state = validate_state(self.params, options["state"])
        else:
            self._state = self.np_random.uniform(self.params.low, self.params.high)
        self._steps = 0
        return self._state.copy(), {}

    def step(self, action: Any) -> tuple[FloatArray, float, bool, bool, dict[str, Any]]:
        """Apply one (clipped) action; see the class docstring for the MDP."""
        clipped = float(clip_action(action, self.action_space)[0])
        result = step_dynamics(self.params, self._state, clipped)
        self._state = result.state
        self._steps += 1
        truncated = not result.terminated and self._steps >= self.max_steps
        info = {"hit_wall": result.hit_wall, "reached_goal": result.terminated}
        return self._state.copy(), float(result.reward), result.terminated, truncated, info
