"""Obstacle-avoidance and homing task of the real robot (Smart 2002, section 7.4, appendix C.2)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from gymnasium import spaces

from sim.robot.features import (
    ObstacleDetections,
    ObstacleDetectorParams,
    detect_obstacles,
    obstacle_features,
)
from sim.robot.geometry import Geometry
from sim.robot.kinematics import KinematicsParams, wrap_angle
from sim.robot.laser import LaserParams, LaserScan
from sim.robot.world import RobotEnv
from sim.types import FloatArray
from sim.validation import check_option_keys, clip_action, finite_vector

MAX_OBSTACLES = 2

# The ten fixed evaluation starts of 7.4: (distance to the goal [m], heading offset [rad] from
# facing the goal, CCW +). The robot stands west of the goal; the floor has no walls, so where
# around the goal it stands changes nothing.
EVALUATION_STARTS: tuple[tuple[float, float], ...] = (
    (2.0, 0.0),
    (2.5, 0.0),
    (3.0, 0.0),
    (2.0, 0.6),
    (2.0, -0.6),
    (2.5, 1.0),
    (2.5, -1.0),
    (3.0, 0.4),
    (3.0, -0.4),
    (2.2, 1.4),
)
# Obstacles of the evaluation runs: (distance from the start along the line to the goal [m],
# offset to the left of that line [m]) for the first and the second obstacle.
EVALUATION_OBSTACLES: tuple[tuple[float, float], ...] = ((0.8, 0.05), (1.4, -0.1))


def heading_convention(bearing: float | FloatArray) -> float | FloatArray:
    """The dissertation's heading: pi/2 straight ahead, 0 on the right, in [-pi/2, 3pi/2)."""
    return wrap_angle(bearing) + np.pi / 2


@dataclass(frozen=True)
class ObstaclesParams:
    """Layout and episode rules of the obstacle world (7.4)."""

    n_obstacles: int = 1  # cylinders between start and goal, 0 to 2 (0: the homing task)
    obstacle_radius: float = 0.05  # [m] the cylinders were about 10 cm across (C.2)
    speed: float = 0.1  # [m/s] fixed translation speed (7.4)
    max_turn_rate: float = 1.0  # [rad/s] the action [-1, 1] is scaled by this
    goal_radius: float = 0.2  # [m] +1 on coming this close to the goal
    goal_reward: float = 1.0
    collision_clearance: float = 0.1  # [m] -1 when laser range minus body radius is under this
    collision_reward: float = -1.0
    start_distance: tuple[float, float] = (2.0, 3.0)  # [m] random starts: from the goal
    start_heading: float = np.pi / 3  # [rad] random starts: |offset from facing the goal|
    obstacle_distance: tuple[float, float] = (
        0.6,
        1.5,
    )  # [m] from the start (farther: too few beams)
    obstacle_offset: float = 0.15  # [m] obstacles lie within this of the start-goal line
    give_up_distance: float = 4.5  # [m] so far from the goal it will not come back (7.4.3)
    max_steps: int = 600  # step cap (200 s at 1/3 s a step)
    detection_range: float = 3.0  # [m] obstacle features are capped here; also the sentinel
    kinematics: KinematicsParams = field(default_factory=KinematicsParams)
    laser: LaserParams = field(default_factory=LaserParams)
    detector: ObstacleDetectorParams = field(default_factory=ObstacleDetectorParams)

    def __post_init__(self) -> None:
        if self.n_obstacles not in range(MAX_OBSTACLES + 1):
            raise ValueError(f"n_obstacles must be 0, 1 or 2, got {self.n_obstacles!r}")
        if self.obstacle_radius <= 0 or self.speed <= 0 or self.goal_radius <= 0:
            raise ValueError("obstacle_radius, speed and goal_radius must be positive")
        low, high = self.start_distance
        if not self.goal_radius < low <= high < self.give_up_distance:
            raise ValueError(
                f"start_distance {self.start_distance} must lie between goal_radius "
                f"{self.goal_radius} and give_up_distance {self.give_up_distance}"
            )
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {self.max_steps}")


class ObstaclesEnv(RobotEnv):
    """Drive to a goal point at a fixed speed, avoiding cylinders on the way (section 7.4).

    ## Description
    The robot is "shown" a goal point, recorded by odometry, then drives at 0.1 m/s while the
    learner steers. Between start and goal stand 0, 1 or 2 thin cylinders, 0.6 to 1.5 m from
    the start. The floor is open (no walls), so every laser return is an obstacle. With
    ``n_obstacles=0`` this is the homing task of 7.4.1 and 7.4.2.

    ## Observation (odometry and the laser scan, appendix C.2; never the true pose)
    | index | feature | unit | range |
    |---|---|---|---|
    | 0 | distance to the goal, from odometry | m | [0, give_up_distance] |
    | 1 | heading of the goal: pi/2 straight ahead, 0 on the right | rad | [-pi/2, 3pi/2) |
    | 2 + 2i | distance to the i-th detected obstacle, nearest first | m | [0, detection_range] |
    | 3 + 2i | heading of the i-th detected obstacle, same convention | rad | [0, pi] |
    Obstacles come from algorithm 10 (EM clustering with a background class). An obstacle
    slot with nothing detected holds the sentinel (detection_range, pi/2): "far away, dead
    ahead", what no detection means to a driver; ``info["obstacles_detected"]`` is a bool
    per slot.

    ## Actions
    Box([-1], [1]): rotation speed as a fraction of ``max_turn_rate`` (1 rad/s), CCW positive.
    Out-of-bounds actions are clipped; NaN or infinite ones raise ValueError.

    ## Dynamics
    Synchronous drive (appendix B.1), 0.1 m/s, control period 1/3 s; optional odometry drift.

    ## Reward
    +1 on coming within ``goal_radius`` (0.2 m) of the goal (by odometry, C.2 takes odometry
    as the ground truth); -1 when the laser clearance to an obstacle (range minus the body
    radius) is under 0.1 m, or when the body touches one; 0 otherwise.

    ## Starting state
    2 to 3 m from the goal, heading within +-60 degrees of facing it; obstacles near the
    start-goal line. ``reset(options=...)`` takes ``pose`` [x, y, theta], ``goal`` [x, y],
    ``obstacles`` [[x, y], ...] (exactly n_obstacles) or ``evaluation`` i for the i-th of the
    ten fixed evaluation set-ups.

    ## Episode end
    Terminated at the goal or on a collision; truncated when farther than
    ``give_up_distance`` from the goal (it will not come back, 7.4.3) or after ``max_steps``.

    ## Arguments
    ``ObstaclesEnv(n_obstacles=1)``, or ``params=ObstaclesParams(...)`` plus any field of it.
    """

    def __init__(self, params: ObstaclesParams | None = None, **overrides: Any) -> None:
        params = params or ObstaclesParams()
        if overrides:
            params = replace(params, **overrides)
        super().__init__(params.kinematics, params.laser)
        self.params = params
        self.goal = np.zeros(2)  # true goal position [m]
        self.odometry_goal = np.zeros(2)  # the goal as odometry recorded it
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float64)
        n = params.n_obstacles
        low = [0.0, -np.pi / 2] + [0.0, 0.0] * n
        high = [params.give_up_distance, 1.5 * np.pi] + [params.detection_range, np.pi] * n
        self.observation_space = spaces.Box(np.array(low), np.array(high), dtype=np.float64)
        self.last_detections: ObstacleDetections | None = None

    @property
    def heading_features(self) -> tuple[int, ...]:
        """Indices of the observation's headings: the goal's, then each obstacle slot's."""
        return (1, *range(3, 2 + 2 * self.params.n_obstacles, 2))

    def evaluation_setup(self, index: int) -> dict[str, Any]:
        """Reset options of the index-th fixed evaluation run (pose, goal, obstacles)."""
        if not 0 <= index < len(EVALUATION_STARTS):
            raise ValueError(f"evaluation index must be 0..{len(EVALUATION_STARTS) - 1}")
        distance, heading = EVALUATION_STARTS[index]
        start = np.array([-distance, 0.0])
        obstacles = [[start[0] + along, offset] for along, offset in EVALUATION_OBSTACLES]
        return {
            "pose": [start[0], start[1], heading],
            "goal": [0.0, 0.0],
            "obstacles": obstacles[: self.params.n_obstacles],
        }

    def _random_setup(self) -> dict[str, Any]:
        p, rng = self.params, self.np_random
        distance = rng.uniform(*p.start_distance)
        around = rng.uniform(-np.pi, np.pi)  # where around the goal the robot starts
        start = distance * np.array([np.cos(around), np.sin(around)])
        facing = around + np.pi  # from the start, the goal lies this way
        heading = facing + rng.uniform(-p.start_heading, p.start_heading)
        return {
            "pose": [start[0], start[1], float(wrap_angle(heading))],
            "goal": [0.0, 0.0],
            "obstacles": self._random_obstacles(start, facing),
        }

    def _random_obstacles(self, start: FloatArray, facing: float) -> list[list[float]]:
        """Cylinders near the start-goal line, at least 0.4 m apart along it."""
        p, rng = self.params, self.np_random
        low, high = p.obstacle_distance
        if p.n_obstacles == 2:
            middle = 0.5 * (low + high)
            alongs = [rng.uniform(low, middle - 0.2), rng.uniform(middle + 0.2, high)]
        else:
            alongs = [rng.uniform(low, high)][: p.n_obstacles]
        forward = np.array([np.cos(facing), np.sin(facing)])
        left = np.array([-forward[1], forward[0]])
        offsets = rng.uniform(-p.obstacle_offset, p.obstacle_offset, size=len(alongs))
        pairs = zip(alongs, offsets, strict=True)
        return [(start + a * forward + o * left).tolist() for a, o in pairs]

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[FloatArray, dict]:
        super().reset(seed=seed)
        options = check_option_keys(options, ("pose", "goal", "obstacles", "evaluation"))
        if "evaluation" in options:
            if len(options) > 1:
                raise ValueError("reset option 'evaluation' cannot be combined with others")
            options = self.evaluation_setup(int(options["evaluation"]))
        setup = {**self._random_setup(), **options}
        self._set_obstacles(setup["obstacles"])
        self.goal = finite_vector(setup["goal"], 2, "goal [x, y]")
        self.place_robot(setup["pose"])
        self.odometry_goal = self.goal.copy()
        return self._observe()

    def _set_obstacles(self, obstacles: Any) -> None:
        n = self.params.n_obstacles
        try:
            centres = np.asarray(obstacles, dtype=float).reshape(-1, 2)
        except (TypeError, ValueError) as error:
            raise ValueError(f"obstacles must be {n} [x, y] pairs, got {obstacles!r}") from error
        if len(centres) != n or not np.all(np.isfinite(centres)):
            raise ValueError(f"obstacles must be {n} finite [x, y] pairs, got {obstacles!r}")
        radii = np.full((n, 1), self.params.obstacle_radius)
        self.geometry = Geometry(circles=np.hstack([centres, radii]))

    def step(self, action: Any) -> tuple[FloatArray, float, bool, bool, dict]:
        turn = float(clip_action(action, self.action_space)[0]) * self.params.max_turn_rate
        motion = self.drive(self.params.speed, turn)
        observation, info = self._observe()
        goal_distance = float(np.linalg.norm(self.odometry_goal - self.odometry[:2]))
        reached = goal_distance < self.params.goal_radius
        too_close = self._laser_clearance() < self.params.collision_clearance
        collided = motion.collided or too_close
        reward = self._reward(reached, collided)
        terminated = reached or collided
        lost = goal_distance > self.params.give_up_distance
        truncated = (not terminated) and (lost or self.steps >= self.params.max_steps)
        info.update(reached_goal=reached, collision=collided, lost=lost, turn=turn)
        return observation, reward, terminated, truncated, info

    def _reward(self, reached: bool, collided: bool) -> float:
        if collided:
            return self.params.collision_reward
        return self.params.goal_reward if reached else 0.0

    def _laser_clearance(self) -> float:
        """Nearest laser range minus the body radius [m]; every return here is an obstacle."""
        ranges = self.last_scan.ranges if self.last_scan is not None else np.array([np.inf])
        return float(np.min(ranges)) - self.params.kinematics.radius

    def goal_features(self) -> FloatArray:
        """Distance [m] and heading [rad, pi/2 ahead] of the goal, from odometry (C.2)."""
        offset = self.odometry_goal - self.odometry[:2]
        bearing = np.arctan2(offset[1], offset[0]) - self.odometry[2]
        distance = min(float(np.linalg.norm(offset)), self.params.give_up_distance)
        return np.array([distance, float(heading_convention(bearing))])

    def features_of(self, scan: LaserScan) -> tuple[FloatArray, ObstacleDetections]:
        """The observation with this scan's obstacles, and the detections behind it."""
        p = self.params
        detections = detect_obstacles(
            scan.points(), max(p.n_obstacles, 1), p.detector, self.np_random
        )
        distances, headings = obstacle_features(detections)
        slots = np.tile([p.detection_range, np.pi / 2], (p.n_obstacles, 1))
        found = np.asarray(detections.found[: p.n_obstacles], dtype=bool)
        slots[found, 0] = np.minimum(
            np.asarray(distances)[: p.n_obstacles][found], p.detection_range
        )
        slots[found, 1] = np.clip(np.asarray(headings)[: p.n_obstacles][found], 0.0, np.pi)
        observation = np.concatenate([self.goal_features(), slots.reshape(-1)])
        return observation, detections

    def _observe(self) -> tuple[FloatArray, dict]:
        observation, detections = self.features_of(self.sense())
        self.last_detections = detections
        info = {
            "pose": self.pose.copy(),
            "odometry": self.odometry.copy(),
            "obstacles_detected": np.asarray(
                detections.found[: self.params.n_obstacles], dtype=bool
            ),
        }
        return observation, info
