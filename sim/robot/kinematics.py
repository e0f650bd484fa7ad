"""Synchronous-drive kinematics of the B21r and its odometry (Smart 2002, appendix B.1).

The base takes a translation speed v [m/s] and a rotation speed w [rad/s], held for one fixed
control period (B.3: learning fails when the period changes). Within a period the pose follows
the exact arc of the idealised dynamics of B.1.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from sim.robot.geometry import Geometry, clearance
from sim.types import FloatArray


@dataclass(frozen=True)
class KinematicsParams:
    """The base's size, control period and odometry error."""

    radius: float = 0.26  # [m] the B21r is about 0.52 m across
    control_period: float = 1.0 / 3.0  # [s] one control decision per period (B.3)
    collision_substeps: int = 8  # checks of the body against the world per period
    odometry_drift: float = 0.0  # relative std of odometry error per step (0: no drift)

    def __post_init__(self) -> None:
        if self.radius <= 0:
            raise ValueError(f"radius must be positive [m], got {self.radius}")
        if self.control_period <= 0:
            raise ValueError(f"control_period must be positive [s], got {self.control_period}")
        if self.collision_substeps < 1:
            raise ValueError(f"collision_substeps must be >= 1, got {self.collision_substeps}")
        if self.odometry_drift < 0:
            raise ValueError(f"odometry_drift must be >= 0, got {self.odometry_drift}")


class Motion(NamedTuple):
    """Where one control period took the robot."""

    pose: FloatArray  # (x, y, theta) [m, m, rad] at the end of the period
    collided: bool  # the body touched a wall or an obstacle; the robot stopped there


def wrap_angle(angle: float | FloatArray) -> float | FloatArray:
    """Angle(s) wrapped into [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi


def integrate_pose(pose: FloatArray, v: float, w: float, dt: float) -> FloatArray:
    """Pose after holding speeds (v, w) for dt seconds, on the exact arc of B.1."""
    x, y, theta = pose
    if abs(w) < 1e-9:  # straight line: the arc formula divides by w
        return np.array([x + v * dt * np.cos(theta), y + v * dt * np.sin(theta), theta])
    new_theta = theta + w * dt
    radius = v / w
    return np.array(
        [
            x + radius * (np.sin(new_theta) - np.sin(theta)),
            y - radius * (np.cos(new_theta) - np.cos(theta)),
            float(wrap_angle(new_theta)),
        ]
    )


def move(
    pose: FloatArray, v: float, w: float, geometry: Geometry, params: KinematicsParams
) -> Motion:
    """Move for one control period, stopping at the last free sub-step if the body hits."""
    dt = params.control_period / params.collision_substeps
    current = np.asarray(pose, dtype=float)
    for _ in range(params.collision_substeps):
        candidate = integrate_pose(current, v, w, dt)
        if clearance(candidate[:2], geometry) < params.radius:
            return Motion(pose=current, collided=True)
        current = candidate
    return Motion(pose=current, collided=False)


def odometry_update(
    odometry: FloatArray,
    old_pose: FloatArray,
    new_pose: FloatArray,
    params: KinematicsParams,
    rng: np.random.Generator,
) -> FloatArray:
    """Odometry estimate after the true move old_pose -> new_pose.

    The true displacement, expressed in the robot's own frame, is replayed on the odometry
    pose; with drift on, its length and turn are scaled by (1 + noise), as wheel slip does.
    """
    delta_world = new_pose[:2] - old_pose[:2]
    cos_t, sin_t = np.cos(old_pose[2]), np.sin(old_pose[2])
    forward = cos_t * delta_world[0] + sin_t * delta_world[1]
    sideways = -sin_t * delta_world[0] + cos_t * delta_world[1]
    turn = float(wrap_angle(new_pose[2] - old_pose[2]))
    if params.odometry_drift > 0:
        scale_move, scale_turn = 1.0 + rng.normal(0.0, params.odometry_drift, size=2)
        forward, sideways, turn = forward * scale_move, sideways * scale_move, turn * scale_turn
    cos_o, sin_o = np.cos(odometry[2]), np.sin(odometry[2])
    return np.array(
        [
            odometry[0] + cos_o * forward - sin_o * sideways,
            odometry[1] + sin_o * forward + cos_o * sideways,
            float(wrap_angle(odometry[2] + turn)),
        ]
    )
