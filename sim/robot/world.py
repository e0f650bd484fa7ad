"""Shared state of the robot worlds: true pose, odometry, laser (Smart 2002, appendix B)."""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from sim.robot.geometry import Geometry, clearance
from sim.robot.kinematics import KinematicsParams, Motion, move, odometry_update, wrap_angle
from sim.robot.laser import LaserParams, LaserScan, scan
from sim.types import FloatArray
from sim.validation import finite_vector


class RobotEnv(gym.Env):
    """Base of the corridor and obstacle worlds: holds the robot, moves it, scans.

    Subclasses own the task: observations, reward, start states and episode end. No drawing
    happens here; the studio and the picture command read ``pose``, ``geometry`` and
    ``last_scan``.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, kinematics: KinematicsParams, laser: LaserParams) -> None:
        self.kinematics = kinematics
        self.laser = laser
        self.geometry = Geometry()
        self.pose = np.zeros(3)  # true (x, y, theta) [m, m, rad]
        self.odometry = np.zeros(3)  # what the base believes; drifts when drift is on
        self.last_scan: LaserScan | None = None
        self.steps = 0

    def place_robot(self, pose: Any) -> None:
        """Put the robot at a pose (x, y, theta); ValueError if it is not free space."""
        pose = finite_vector(pose, 3, "pose [x, y, theta]")
        pose[2] = float(wrap_angle(pose[2]))
        room = clearance(pose[:2], self.geometry)
        if room < self.kinematics.radius:
            raise ValueError(
                f"pose {pose.tolist()} puts the robot (radius {self.kinematics.radius} m) "
                f"into a wall or obstacle ({room:.3f} m of room); choose a free pose"
            )
        self.pose = pose
        self.odometry = pose.copy()
        self.steps = 0

    def drive(self, v: float, w: float) -> Motion:
        """Hold (v [m/s], w [rad/s]) for one control period; update pose and odometry."""
        motion = move(self.pose, v, w, self.geometry, self.kinematics)
        self.odometry = odometry_update(
            self.odometry, self.pose, motion.pose, self.kinematics, self.np_random
        )
        self.pose = motion.pose
        self.steps += 1
        return motion

    def sense(self) -> LaserScan:
        """A fresh noisy laser scan from the true pose."""
        self.last_scan = scan(self.pose, self.geometry, self.laser, self.np_random)
        return self.last_scan

    def scan_from(self, pose: FloatArray) -> LaserScan:
        """A noisy scan taken from another pose, leaving the robot where it is."""
        return scan(np.asarray(pose, dtype=float), self.geometry, self.laser, self.np_random)
