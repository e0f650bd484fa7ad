"""Line-car, the double integrator (Smart 2002, appendix A.2; reward per SEED-NOTES)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sim.types import FloatArray
from sim.validation import check_option_keys, clip_action, finite_vector, positive_int

START_STATE: tuple[float, float] = (1.0, 0.0)
"""A.2's start state (p [m], v [m/s]): at rest at the right-hand end of the line."""


@dataclass(frozen=True)
class LineCarParams:
    """Constants of the line-car of table 7.3."""

    dt: float = 0.05  # [s] time step
    max_position: float = 1.0  # [m] leaving |p| > this ends the episode
    max_speed: float = 1.0  # [m/s] leaving |v| > this ends the episode
    max_action: float = 1.0  # [m/s^2] actions are clipped to [-max_action, max_action]
    exit_reward: float = -50.0  # reward on the step that leaves the state box

    def __post_init__(self) -> None:
        for name in ("dt", "max_position", "max_speed", "max_action"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value}")
        if not math.isfinite(self.exit_reward):
            raise ValueError(f"exit_reward must be finite, got {self.exit_reward}")

    @property
    def high(self) -> FloatArray:
        """Upper state bound (p, v), shape (2,); the lower bound is its negative."""
        return np.array([self.max_position, self.max_speed])


class Transition(NamedTuple):
    """One step of the dynamics."""

    state: FloatArray  # (p, v) after the step, shape (2,); may lie outside the box
    reward: float
    terminated: bool  # the car left the state box


def step_reward(params: LineCarParams, position: float, action: float) -> float:
    """A.2's running reward ``-(p_t^2 + a_t^2) dt`` for the position before the step."""
    return -(position**2 + action**2) * params.dt


def step_dynamics(params: LineCarParams, state: FloatArray, action: float) -> Transition:
    """Advance (p, v) by one step under an action already clipped to the action bounds."""
    p, v = float(state[0]), float(state[1])
    new_v = v + action * params.dt
    new_p = p + new_v * params.dt  # semi-implicit: the new velocity moves the car
    left_box = abs(new_p) > params.max_position or abs(new_v) > params.max_speed
    reward = params.exit_reward if left_box else step_reward(params, p, action)
    return Transition(np.array([new_p, new_v]), reward, left_box)


def validate_state(params: LineCarParams, state: Any) -> FloatArray:
    """A start state (p, v) as an array of shape (2,); ValueError if it is outside the box."""
    array = finite_vector(state, 2, 'reset option "state" [p, v]')
    if np.any(np.abs(array) > params.high):
        raise ValueError(
            f'reset option "state" {state!r} is outside the state box; need '
            f"|p| <= {params.max_position} and |v| <= {params.max_speed}"
        )
    return array


class LineCarEnv(gym.Env[FloatArray, FloatArray]):
    """Bring a car on a line to rest at the origin with bounded acceleration.

    ## Description
    Smart 2002, appendix A.2 (Santamaria, Sutton and Ram's double integrator). The car starts
    at rest at ``p = 1`` and should reach ``p = 0, v = 0`` cheaply. The closed-form controller
    ``a = -(sqrt(2) v + p)`` is ``sim.policies.line_car.optimal_line_car_action``.

    ## Observation
    ``ndarray`` of shape (2,), float64:

    | index | observation | min | max | unit |
    |-------|-------------|-----|-----|------|
    | 0     | position p  | -1  | 1   | m    |
    | 1     | velocity v  | -1  | 1   | m/s  |

    On the step that leaves the box the observation is the state clipped to the box; the true
    state is in ``info["state"]``.

    ## Actions
    ``Box(-1, 1, (1,), float64)``: the acceleration [m/s^2]. Scalars are accepted too. Actions
    outside [-1, 1] are clipped to the nearest bound; a NaN or infinite action raises
    ``ValueError``.

    ## Dynamics
    ``v <- v + a dt``, then ``p <- p + v dt`` (new v), ``dt = 0.05 s``.

    ## Reward
    ``-(p_t^2 + a_t^2) dt`` per step, with ``p_t`` the position before the step and ``a_t``
    the clipped action; A.2 prints it without the ``dt``, but only the scaled reward fits
    table 7.3's optimum of -1.4293 (SEED-NOTES). The step that leaves ``|p| <= 1, |v| <= 1``
    gets -50 instead.

    ## Starting state
    ``p = 1, v = 0``, or exactly ``options={"state": [p, v]}``, which must lie in the box.

    ## Episode end
    Terminated when ``|p| > 1`` or ``|v| > 1``. Truncated after ``max_steps`` steps.

    ## Arguments
    ``LineCarEnv(params=None, *, max_steps=200)``: ``params`` a ``LineCarParams``;
    ``max_steps`` the step limit (A.2 uses 200). ``info`` holds ``state``, the unclipped
    state after the step, and ``reached_goal``, always False (the task has no goal event).
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 (Gymnasium's API)

    def __init__(self, params: LineCarParams | None = None, *, max_steps: int = 200) -> None:
        params = params if params is not None else LineCarParams()
        max_steps = positive_int(max_steps, "max_steps")
        self.params = params
        self.max_steps = max_steps
        self.observation_space = spaces.Box(-params.high, params.high, dtype=np.float64)
        max_action = np.array([params.max_action])
        self.action_space = spaces.Box(-max_action, max_action, dtype=np.float64)
        self._state: FloatArray = np.array(START_STATE)
        self._steps = 0

    def reset(
        self, *, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[FloatArray, dict[str, Any]]:
        """Start an episode at ``options["state"]`` or at A.2's start state."""
        super().reset(seed=seed)
        options = check_option_keys(options, ("state",))
        state = options.get("state", START_STATE)
        self._state = validate_state(self.params, state)
        self._steps = 0
        return self._state.copy(), {}

    def step(self, action: Any) -> tuple[FloatArray, float, bool, bool, dict[str, Any]]:
        """Apply one (clipped) action; see the class docstring for the MDP."""
        clipped = float(clip_action(action, self.action_space)[0])
        result = step_dynamics(self.params, self._state, clipped)
        self._state = result.state
        self._steps += 1
        truncated = not result.terminated and self._steps >= self.max_steps
        observation = np.clip(self._state, -self.params.high, self.params.high)
        info = {"state": self._state.copy(), "reached_goal": False}
        return observation, float(result.reward), result.terminated, truncated, info
