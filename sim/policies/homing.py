"""Homing and obstacle-avoiding demonstrators of 7.4, and an oracle that sees the true world."""

from __future__ import annotations

import numpy as np

from sim.policies.base import SuppliedPolicy
from sim.robot.kinematics import wrap_angle
from sim.types import FloatArray

GOAL_HEADING = 1  # observation index of the goal heading (pi/2 straight ahead)


def goal_bearing(observation: FloatArray) -> float:
    """Bearing [rad, CCW +, 0 ahead] of the goal from the dissertation's heading feature."""
    return float(observation[GOAL_HEADING]) - np.pi / 2


def obstacle_slots(observation: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Distances [m] and bearings [rad, 0 ahead] of the obstacle slots of an observation."""
    slots = np.asarray(observation[2:], dtype=float).reshape(-1, 2)
    return slots[:, 0], slots[:, 1] - np.pi / 2


def repulsion(distances: FloatArray, bearings: FloatArray, reach: float, strength: float):
    """Turn rate [rad/s] away from obstacles ahead: stronger the nearer and the more central."""
    ahead = (distances < reach) & (np.abs(bearings) < np.deg2rad(70))
    if not np.any(ahead):
        return 0.0
    closeness = (reach - distances[ahead]) / reach  # 0 at reach, 1 at contact
    centrality = np.cos(bearings[ahead])
    # Turn away from the side the obstacle is on; dead ahead counts as slightly left.
    side = np.where(bearings[ahead] >= 0, -1.0, 1.0)
    return float(np.sum(strength * closeness * centrality * side))


class HomingDriver(SuppliedPolicy):
    """Joystick stand-in for homing (7.4.1): turns towards the goal with wiggles and noise."""

    def __init__(self, rng: np.random.Generator, gain: float = 1.0, wiggle: float = 0.3):
        self.rng = rng
        self.gain = gain
        self.wiggle = wiggle
        self.begin_episode()

    def begin_episode(self) -> None:
        self.step_count = 0
        self.phase = float(self.rng.uniform(0, 2 * np.pi))
        self.period = float(self.rng.uniform(10, 25))

    def steer_to_goal(self, observation: FloatArray) -> float:
        self.step_count += 1
        wiggle = self.wiggle * np.sin(2 * np.pi * self.step_count / self.period + self.phase)
        return self.gain * goal_bearing(observation) + wiggle + self.rng.normal(0, 0.1)

    def __call__(self, observation: FloatArray) -> FloatArray:
        return np.clip([self.steer_to_goal(observation)], -1.0, 1.0)


class ObstacleAvoidingDriver(HomingDriver):
    """Joystick stand-in for 7.4.3: homing plus a potential-field push round obstacles."""

    def __init__(self, rng: np.random.Generator, reach: float = 1.0, strength: float = 2.0):
        super().__init__(rng, gain=0.8, wiggle=0.15)
        self.reach = reach
        self.strength = strength

    def __call__(self, observation: FloatArray) -> FloatArray:
        distances, bearings = obstacle_slots(observation)
        push = repulsion(distances, bearings, self.reach, self.strength)
        return np.clip([self.steer_to_goal(observation) + push], -1.0, 1.0)


class OracleHomingController(SuppliedPolicy):
    """Reference "optimum" for 7.4 (the dissertation drove these by hand): reads the true
    pose, goal and cylinders, steers at the goal and round the cylinders with margin."""

    def __init__(self, env, gain: float = 2.0, reach: float = 0.9, strength: float = 3.0):
        self.env = env.unwrapped
        self.gain = gain
        self.reach = reach
        self.strength = strength

    def __call__(self, observation: FloatArray) -> FloatArray:
        x, y, heading = self.env.pose
        to_goal = self.env.goal - np.array([x, y])
        steer = self.gain * float(wrap_angle(np.arctan2(to_goal[1], to_goal[0]) - heading))
        circles = self.env.geometry.circles
        if len(circles):
            offsets = circles[:, :2] - np.array([x, y])
            distances = np.linalg.norm(offsets, axis=1) - circles[:, 2]
            bearings = wrap_angle(np.arctan2(offsets[:, 1], offsets[:, 0]) - heading)
            steer += repulsion(distances, np.asarray(bearings), self.reach, self.strength)
        return np.clip([steer], -1.0, 1.0)
