"""Mountain-car demonstrator stand-in and table 7.1's fixed policies (Smart 2002, 6.2, 7.1.1)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from sim.types import FloatArray

MAX_ACTION = 1.0  # the mountain-car's action bound
DISCRETE_ACTIONS: tuple[float, ...] = (-1.0, 0.0, 1.0)  # A.1: full reverse, coast, full forward
_AT_REST = 1e-9  # [m/step] below this |v| the driver treats the car as standing still


def _as_action(value: float) -> FloatArray:
    """A mountain-car action of shape (1,), clipped to the action bounds."""
    return np.array([min(max(value, -MAX_ACTION), MAX_ACTION)])


@dataclass(frozen=True)
class ConstantPolicy:
    """Always the same action, whatever the state (table 7.1's always left / nothing / right)."""

    action: float  # in [-1, 1]

    def __post_init__(self) -> None:
        if not (math.isfinite(self.action) and abs(self.action) <= MAX_ACTION):
            raise ValueError(f"action must be a finite number in [-1, 1], got {self.action}")

    def __call__(self, observation: npt.ArrayLike) -> FloatArray:
        """The constant action, shape (1,)."""
        return _as_action(self.action)


ALWAYS_LEFT = ConstantPolicy(-1.0)
DO_NOTHING = ConstantPolicy(0.0)
ALWAYS_RIGHT = ConstantPolicy(1.0)


@dataclass(frozen=True)
class RandomDiscretePolicy:
    """Table 7.1's random policy: -1, 0 or 1 with equal probability on every step."""

    rng: np.random.Generator

    def __call__(self, observation: npt.ArrayLike) -> FloatArray:
        """One uniformly drawn discrete action, shape (1,)."""
        return _as_action(DISCRETE_ACTIONS[self.rng.integers(len(DISCRETE_ACTIONS))])


@dataclass(frozen=True)
class EnergyPumpingDriver:
    """A noisy, imperfect driver standing in for the ten human demonstrations of section 6.2.

    It pushes in the direction the car is moving, which pumps energy into the oscillation
    until the car crests the right-hand hill; from rest it pushes forward first. On each step,
    with probability ``mistake_probability`` it instead takes a uniformly random action (often
    a "wrong" one), and otherwise adds Gaussian noise to its push. Actions are clipped to
    [-1, 1]. It is deliberately not optimal: it never coasts to lower the arrival speed, and it
    wastes pushes. From rest at the valley bottom it reaches the goal in 118-160 steps (mean
    about 127 with the defaults; the noiseless driver takes 119).
    """

    rng: np.random.Generator
    mistake_probability: float = 0.1  # chance per step of a uniformly random action, in [0, 1]
    noise_sigma: float = 0.2  # standard deviation of the Gaussian noise on the push, >= 0

    def __post_init__(self) -> None:
        if not 0.0 <= self.mistake_probability <= 1.0:
            raise ValueError(
                f"mistake_probability must be in [0, 1], got {self.mistake_probability}"
            )
        if not (math.isfinite(self.noise_sigma) and self.noise_sigma >= 0.0):
            raise ValueError(f"noise_sigma must be finite and >= 0, got {self.noise_sigma}")

    def begin_episode(self) -> None:
        """Prepare for a new run (the supplied-policy protocol); the driver keeps no memory."""

    def __call__(self, observation: npt.ArrayLike) -> FloatArray:
        """The driver's action for observation (x, v), shape (1,)."""
        velocity = float(np.asarray(observation, dtype=np.float64)[1])
        if self.rng.random() < self.mistake_probability:
            return _as_action(self.rng.uniform(-MAX_ACTION, MAX_ACTION))
        push = math.copysign(MAX_ACTION, velocity) if abs(velocity) > _AT_REST else MAX_ACTION
        return _as_action(push + self.rng.normal(0.0, self.noise_sigma))
