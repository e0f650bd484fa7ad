"""Corridor controllers: the example policy and joystick stand-in of 7.3, and an oracle."""

from __future__ import annotations

import numpy as np

from sim.policies.base import SuppliedPolicy
from sim.robot.kinematics import wrap_angle
from sim.types import FloatArray

BEARING = 2  # index of the bearing feature in the corridor observation


class ProportionalCorridorController(SuppliedPolicy):
    """The example policy of 7.3.1: v_r = alpha * theta, alpha drawn in [0.1, 0.5] per run.

    A fresh gain each run spreads the actions taken in any one state, which HEDGER needs to
    generalise over actions (7.3.1).
    """

    def __init__(self, rng: np.random.Generator, gain_range: tuple[float, float] = (0.1, 0.5)):
        low, high = gain_range
        if not 0 < low <= high:
            raise ValueError(f"gain_range must satisfy 0 < low <= high, got {gain_range}")
        self.rng = rng
        self.gain_range = gain_range
        self.gain = low

    def begin_episode(self) -> None:
        self.gain = float(self.rng.uniform(*self.gain_range))

    def __call__(self, observation: FloatArray) -> FloatArray:
        return np.clip([self.gain * float(observation[BEARING])], -1.0, 1.0)


class JoystickCorridorDriver(SuppliedPolicy):
    """Stand-in for the joystick runs of 7.3.2 (figure 7.13): roughly towards the goal, with
    wiggles and deliberately "wrong" turns, to show the learner much of the state space.

    A steady steering gain on the bearing, plus a slow sinusoidal wiggle of random phase and
    period, plus bursts of a few steps turning the wrong way.
    """

    def __init__(
        self,
        rng: np.random.Generator,
        gain: float = 1.2,
        wiggle: float = 0.35,
        wrong_turn_probability: float = 0.04,
        wrong_turn_steps: tuple[int, int] = (3, 8),
    ):
        self.rng = rng
        self.gain = gain
        self.wiggle = wiggle
        self.wrong_turn_probability = wrong_turn_probability
        self.wrong_turn_steps = wrong_turn_steps
        self.begin_episode()

    def begin_episode(self) -> None:
        self.step_count = 0
        self.phase = float(self.rng.uniform(0, 2 * np.pi))
        self.period = float(self.rng.uniform(15, 30))  # steps per wiggle
        self.wrong_left = 0
        self.wrong_sign = 1.0

    def __call__(self, observation: FloatArray) -> FloatArray:
        self.step_count += 1
        steer = self.gain * float(observation[BEARING])
        steer += self.wiggle * np.sin(2 * np.pi * self.step_count / self.period + self.phase)
        if self.wrong_left == 0 and self.rng.random() < self.wrong_turn_probability:
            self.wrong_left = int(self.rng.integers(*self.wrong_turn_steps, endpoint=True))
            self.wrong_sign = float(self.rng.choice([-1.0, 1.0]))
        if self.wrong_left > 0:
            self.wrong_left -= 1
            steer = 0.6 * self.wrong_sign
        return np.clip([steer], -1.0, 1.0)


class OracleCorridorController(SuppliedPolicy):
    """Reference "optimum" standing in for the dissertation's joystick runs from the
    evaluation poses: it reads the true pose, which no learner ever sees.

    Steers onto the centre line, aiming at a point ``lookahead`` metres down the corridor.
    """

    def __init__(self, env, lookahead: float = 1.2, gain: float = 2.5):
        self.env = env.unwrapped
        self.lookahead = lookahead
        self.gain = gain

    def __call__(self, observation: FloatArray) -> FloatArray:
        _, y, heading = self.env.pose
        centre = self.env.params.width / 2
        desired = np.arctan2(centre - y, self.lookahead)
        return np.clip([self.gain * float(wrap_angle(desired - heading))], -1.0, 1.0)
