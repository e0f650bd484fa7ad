"""What the page and the 3-D view draw of a world: layout, place and the robot's sight (ch. 7)."""

from __future__ import annotations

import numpy as np

from server.catalog import hill_profile
from server.schemas import Scene, Sight
from sim.corridor import CorridorEnv
from sim.obstacles import ObstaclesEnv
from sim.robot.world import RobotEnv

CAR_BOUNDS = {"mountain-car": [-1.2, 0.5, -1.1, 1.1], "line-car": [-1.0, 1.0, -0.5, 0.5]}


def _env_state(env) -> np.ndarray:
    return np.asarray(env.unwrapped._state, dtype=float)


def place_of(env) -> list[float]:
    """The car worlds' true state (x, v), or the robot's true pose (x, y, theta)."""
    base = env.unwrapped
    if isinstance(base, RobotEnv):
        return [float(v) for v in base.pose]
    return [float(v) for v in _env_state(env)]


def _robot_to_world(pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points (n, 2) in the robot frame (x ahead) to world coordinates."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    rotation = np.array([[c, -s], [s, c]])
    return points @ rotation.T + pose[:2]


def _segment(pose: np.ndarray, start: np.ndarray, end: np.ndarray) -> list[list[float]]:
    return _robot_to_world(pose, np.array([start, end])).round(4).tolist()


def scene_of(world: str, env) -> Scene:
    """The static layout: walls, obstacles, goal, hill."""
    base = env.unwrapped
    if world in CAR_BOUNDS:
        goal = [0.5] if world == "mountain-car" else [0.0]
        hill = hill_profile() if world == "mountain-car" else []
        return Scene(
            type="scene",
            world=world,
            bounds=CAR_BOUNDS[world],
            walls=[],
            circles=[],
            goal=goal,
            hill=hill,
            robot_radius=0.05,
        )
    walls = base.geometry.walls.round(4).tolist() if len(base.geometry.walls) else []
    circles = base.geometry.circles.round(4).tolist() if len(base.geometry.circles) else []
    if isinstance(base, CorridorEnv):
        p = base.params
        bounds = [-0.5, p.length + 0.5, -0.5, p.width + 0.5]
        goal = [base.goal_x, p.length]
    else:
        goal = [*base.goal.tolist(), base.params.goal_radius]
        reach = base.params.give_up_distance  # past this the episode ends: the arena
        gx, gy = base.goal
        bounds = [gx - reach, gx + reach, gy - reach, gy + reach]
    return Scene(
        type="scene",
        world=world,
        bounds=[float(b) for b in bounds],
        walls=walls,
        circles=circles,
        goal=[float(g) for g in goal],
        hill=[],
        robot_radius=float(base.kinematics.radius),
    )


def sight_of(env) -> Sight | None:
    """The laser points and the features extracted from them, in world coordinates."""
    base = env.unwrapped
    if not isinstance(base, RobotEnv) or base.last_scan is None:
        return None
    pose = base.pose
    points = _robot_to_world(pose, base.last_scan.points()).round(3).tolist()
    walls: list[list[list[float]]] = []
    centre = None
    obstacles: list[list[float]] = []
    found = True
    if isinstance(base, CorridorEnv) and base.last_features is not None:
        features = base.last_features
        found = bool(features.found)
        if found:
            walls = [
                _segment(pose, w.start, w.end) for w in (features.left_wall, features.right_wall)
            ]
            centre = _centre_line(pose, features)
    if isinstance(base, ObstaclesEnv) and base.last_detections is not None:
        d = base.last_detections
        if d.found.any():
            obstacles = _robot_to_world(pose, d.centres[d.found]).round(3).tolist()
    return Sight(points=points, walls=walls, centre=centre, obstacles=obstacles, found=found)


def _centre_line(pose: np.ndarray, features) -> list[list[float]]:
    """The fitted centre line: from the robot's foot on it, 2 m along the corridor axis."""
    axis = np.array([np.cos(features.angle), np.sin(features.angle)])
    left = np.array([-axis[1], axis[0]])
    foot = -features.centre_offset * left  # the robot is centre_offset left of the line
    return _segment(pose, foot - 0.5 * axis, foot + 2.0 * axis)
