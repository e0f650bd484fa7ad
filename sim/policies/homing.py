"""Homing and obstacle-avoiding demonstrators of 7.4, and an oracle that sees the true world."""

from __future__ import annotations

import numpy as np

from sim.policies.base import SuppliedPolicy
from sim.robot.kinematics import wrap_angle
from sim.types import FloatArray

SAFETY_MARGIN = 0.12  # [m] beyond the -1 clearance (0.1 m), so noise does not trip it


def goal_bearing(env) -> float:
    """Bearing [rad, CCW +, 0 ahead] of the goal from the robot's true pose."""
    x, y, heading = env.pose
    return float(wrap_angle(np.arctan2(env.goal[1] - y, env.goal[0] - x) - heading))


def cylinders_ahead(env) -> tuple[FloatArray, FloatArray]:
    """Centre distances [m] and bearings [rad] of the true cylinders, nearest first."""
    circles = env.geometry.circles
    offsets = circles[:, :2] - env.pose[:2]
    distances = np.linalg.norm(offsets, axis=1)
    bearings = np.asarray(wrap_angle(np.arctan2(offsets[:, 1], offsets[:, 0]) - env.pose[2]))
    order = np.argsort(distances)
    return distances[order], bearings[order]


def avoiding_bearing(goal: float, distances: FloatArray, bearings: FloatArray, safe: float):
    """The bearing to steer along: the goal's, unless a cylinder blocks it within 1.5 m;
    then the tangent of a circle of radius ``safe`` round that cylinder, on the side nearer
    the goal direction (a tangent-bug step)."""
    desired = goal
    for distance, bearing in zip(distances, bearings, strict=False):
        if distance > 1.5 or abs(wrap_angle(bearing - desired)) > np.pi / 2:
            continue
        half_width = np.arcsin(min(1.0, safe / max(distance, 1e-6)))
        gap = float(wrap_angle(desired - bearing))
        if abs(gap) < half_width:
            desired = bearing + np.copysign(half_width, gap if gap != 0 else 1.0)
    return float(wrap_angle(desired))


class OracleHomingController(SuppliedPolicy):
    """Reference "optimum" for 7.4 (the dissertation drove these by hand): reads the true
    pose, goal and cylinders, and steers at the goal along safe tangents."""

    def __init__(self, env, gain: float = 2.0):
        self.env = env.unwrapped
        self.gain = gain

    def safe_radius(self) -> float:
        p = self.env.params
        return p.kinematics.radius + p.collision_clearance + p.obstacle_radius + SAFETY_MARGIN

    def steer(self) -> float:
        distances, bearings = cylinders_ahead(self.env)
        bearing = avoiding_bearing(goal_bearing(self.env), distances, bearings, self.safe_radius())
        return self.gain * bearing

    def __call__(self, observation: FloatArray) -> FloatArray:
        return np.clip([self.steer()], -1.0, 1.0)


class HomingDriver(OracleHomingController):
    """Joystick stand-in for 7.4 (homing, and round obstacles when there are any): a person
    watching the robot steers at the goal along safe tangents, with a slow wiggle and noise.

    Like a person it sees the world itself, not the features the learner gets.
    """

    def __init__(self, env, rng: np.random.Generator, wiggle: float = 0.35):
        super().__init__(env, gain=1.2)
        self.rng = rng
        self.wiggle = wiggle
        self.begin_episode()

    def begin_episode(self) -> None:
        self.step_count = 0
        self.phase = float(self.rng.uniform(0, 2 * np.pi))
        self.period = float(self.rng.uniform(12, 25))

    def __call__(self, observation: FloatArray) -> FloatArray:
        self.step_count += 1
        wiggle = self.wiggle * np.sin(2 * np.pi * self.step_count / self.period + self.phase)
        return np.clip([self.steer() + wiggle + self.rng.normal(0, 0.1)], -1.0, 1.0)
