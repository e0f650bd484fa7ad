"""Corridor controllers: the example policy and joystick stand-in of 7.3, and an oracle."""

from __future__ import annotations

import numpy as np

from sim.policies.base import SuppliedPolicy
from sim.robot.kinematics import wrap_angle
from sim.types import FloatArray

BEARING = 2  # index of the bearing feature in the corridor observation


def check_turn_noise(value: float, name: str = "turn_noise", example: str = "turn_noise=0.3"):
    """ValueError naming the value and the fix unless it is a finite standard deviation >= 0."""
    if not (np.isfinite(value) and value >= 0):
        raise ValueError(
            f"{name} must be a finite standard deviation >= 0, got {value}; e.g. {example}, "
            "or 0 for 7.3.1's example policy without noise"
        )


class ProportionalCorridorController(SuppliedPolicy):
    """The example policy of 7.3.1: v_r = alpha * theta, alpha drawn in [0.1, 0.5] per run.

    A program on the robot, so it sees only the extracted features (theta is 0 when the
    corridor is not found). A fresh gain each run spreads the actions taken in any one state,
    which HEDGER needs to generalise over actions (7.3.1).

    ``turn_noise`` (ours; 0 is 7.3.1's policy) adds Gaussian noise of that standard
    deviation [action units] to every turn, clipped to the range. In our simulation a run's
    turns are an exact line in theta, so the stored points lie on a thin slab and nearly
    every query falls outside the independent variable hull (docs/results-robots.md).
    """

    def __init__(
        self,
        rng: np.random.Generator,
        gain_range: tuple[float, float] = (0.1, 0.5),
        turn_noise: float = 0.0,
    ):
        low, high = gain_range
        if not 0 < low <= high:
            raise ValueError(f"gain_range must satisfy 0 < low <= high, got {gain_range}")
        check_turn_noise(turn_noise)
        self.rng = rng
        self.gain_range = gain_range
        self.turn_noise = float(turn_noise)
        self.gain = low

    def begin_episode(self) -> None:
        self.gain = float(self.rng.uniform(*self.gain_range))

    def __call__(self, observation: FloatArray) -> FloatArray:
        turn = np.clip([self.gain * float(observation[BEARING])], -1.0, 1.0)
        if self.turn_noise == 0:  # no draw: the generator's stream stays 7.3.1's
            return turn
        return np.clip(turn + self.rng.normal(0.0, self.turn_noise, size=1), -1.0, 1.0)


def centre_line_steering(env, lookahead: float, gain: float, lateral_offset: float = 0.0):
    """Turn rate [action units] aiming at a point ``lookahead`` m ahead on the centre line
    (shifted ``lateral_offset`` m to the left), from the true pose."""
    _, y, heading = env.pose
    target_y = env.params.width / 2 + lateral_offset
    desired = np.arctan2(target_y - y, lookahead)
    return gain * float(wrap_angle(desired - heading))


class OracleCorridorController(SuppliedPolicy):
    """Reference "optimum" standing in for the dissertation's joystick runs from the
    evaluation poses: it reads the true pose, which no learner ever sees."""

    def __init__(self, env, lookahead: float = 1.2, gain: float = 2.5):
        self.env = env.unwrapped
        self.lookahead = lookahead
        self.gain = gain

    def __call__(self, observation: FloatArray) -> FloatArray:
        return np.clip([centre_line_steering(self.env, self.lookahead, self.gain)], -1.0, 1.0)


class JoystickCorridorDriver(SuppliedPolicy):
    """Stand-in for the joystick runs of 7.3.2 (figure 7.13): a person watching the robot
    steers it roughly down the corridor, weaving across it and now and then turning the
    "wrong" way, to show the learner much of the state space.

    Like a person it sees the robot itself (the true pose), not the laser features. The
    weave is a slow sinusoid of the aim point across the corridor with random amplitude,
    period and phase per run; wrong turns are bursts of a few steps at a fixed turn rate.
    """

    def __init__(
        self,
        env,
        rng: np.random.Generator,
        weave: tuple[float, float] = (0.4, 0.6),
        wrong_turn_probability: float = 0.05,
        wrong_turn_steps: tuple[int, int] = (4, 10),
    ):
        self.env = env.unwrapped
        self.rng = rng
        self.weave = weave
        self.wrong_turn_probability = wrong_turn_probability
        self.wrong_turn_steps = wrong_turn_steps
        self.begin_episode()

    def begin_episode(self) -> None:
        self.step_count = 0
        self.amplitude = float(self.rng.uniform(*self.weave))  # [m] across the corridor
        self.period = float(self.rng.uniform(25, 45))  # steps per weave
        self.phase = float(self.rng.uniform(0, 2 * np.pi))
        self.wrong_left = 0
        self.wrong_sign = 1.0

    def __call__(self, observation: FloatArray) -> FloatArray:
        self.step_count += 1
        if self.wrong_left == 0 and self.rng.random() < self.wrong_turn_probability:
            self.wrong_left = int(self.rng.integers(*self.wrong_turn_steps, endpoint=True))
            self.wrong_sign = float(self.rng.choice([-1.0, 1.0]))
        if self.wrong_left > 0:
            self.wrong_left -= 1
            return np.array([0.5 * self.wrong_sign])
        offset = self.amplitude * np.sin(2 * np.pi * self.step_count / self.period + self.phase)
        steer = centre_line_steering(self.env, 1.0, 1.5, lateral_offset=offset)
        return np.clip([steer + self.rng.normal(0, 0.05)], -1.0, 1.0)
