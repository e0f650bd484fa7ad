"""Top-down pictures of the robot worlds and what the laser sees (Smart 2002, 7.3, 7.4, C)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display on servers and CI
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.patches import Circle, Rectangle

from sim.corridor import CorridorEnv
from sim.obstacles import ObstaclesEnv
from sim.policies.corridor import OracleCorridorController
from sim.policies.homing import OracleHomingController
from sim.robot.world import RobotEnv
from sim.types import FloatArray


def to_world(points: FloatArray, pose: FloatArray) -> FloatArray:
    """Robot-frame points (x ahead, y left), shape (n, 2), in world coordinates."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    rotation = np.array([[c, -s], [s, c]])
    return points @ rotation.T + pose[:2]


def draw_geometry(ax: Axes, env: RobotEnv) -> None:
    """Walls as thick lines, cylinders as filled circles."""
    for (x0, y0), (x1, y1) in env.geometry.walls:
        ax.plot([x0, x1], [y0, y1], color="0.2", linewidth=3)
    for x, y, r in env.geometry.circles:
        ax.add_patch(Circle((x, y), r, color="tab:red"))


def draw_robot(ax: Axes, env: RobotEnv) -> None:
    """The robot's body and heading, its laser beams and their contact points."""
    pose = env.pose
    ax.add_patch(Circle(pose[:2], env.kinematics.radius, fill=False, color="tab:blue", lw=2))
    tip = pose[:2] + env.kinematics.radius * np.array([np.cos(pose[2]), np.sin(pose[2])])
    ax.plot([pose[0], tip[0]], [pose[1], tip[1]], color="tab:blue", lw=2)
    scan = env.last_scan
    if scan is None:
        return
    points = to_world(scan.points(), pose)
    for px, py in points[::3]:  # every third beam keeps the fan readable
        ax.plot([pose[0], px], [pose[1], py], color="tab:orange", lw=0.3, alpha=0.6)
    ax.scatter(points[:, 0], points[:, 1], s=4, color="tab:orange", zorder=3, label="laser hits")


def draw_trail(ax: Axes, trail: list[FloatArray]) -> None:
    path = np.array(trail)
    ax.plot(path[:, 0], path[:, 1], color="tab:green", lw=1, label="oracle's path")


def drive_oracle(env: RobotEnv, policy, options: dict, steps: int) -> list[FloatArray]:
    """Reset with options and drive the oracle for a few steps; the poses visited."""
    observation, _ = env.reset(options=options)
    trail = [env.pose.copy()]
    for _ in range(steps):
        observation, _, terminated, truncated, _ = env.step(policy(observation))
        trail.append(env.pose.copy())
        if terminated or truncated:
            break
    return trail


def draw_corridor(ax: Axes, seed: int) -> None:
    env = CorridorEnv()
    env.reset(seed=seed)
    trail = drive_oracle(env, OracleCorridorController(env), {"evaluation": 1}, 20)
    p = env.params
    ax.add_patch(Rectangle((env.goal_x, 0), p.goal_depth, p.width, color="gold", alpha=0.4))
    draw_geometry(ax, env)
    draw_trail(ax, trail)
    draw_robot(ax, env)
    draw_corridor_features(ax, env)
    ax.set_title("Corridor (7.3): laser scan, fitted walls and centre line; goal region gold")


def draw_corridor_features(ax: Axes, env: CorridorEnv) -> None:
    """The walls and centre line the feature extractor fitted, in the world frame."""
    features = env.last_features
    if features is None or not features.found:
        return
    left, right = features.left_wall, features.right_wall
    for wall in (left, right):
        ends = to_world(np.array([wall.start, wall.end]), env.pose)
        ax.plot(ends[:, 0], ends[:, 1], color="m", lw=1.5)
    # The centre line runs along the axis angle phi, d to the right of the robot.
    axis = np.array([np.cos(features.angle), np.sin(features.angle)])
    start = features.centre_offset * np.array([axis[1], -axis[0]])
    centre = to_world(np.array([start, start + features.end_distance * axis]), env.pose)
    ax.plot(centre[:, 0], centre[:, 1], "m--", lw=1.2, label="fitted walls, centre line")


def draw_obstacles(ax: Axes, seed: int, n_obstacles: int) -> None:
    env = ObstaclesEnv(n_obstacles=n_obstacles)
    env.reset(seed=seed)
    trail = drive_oracle(env, OracleHomingController(env), {"evaluation": 3}, 12)
    ax.add_patch(Circle(env.goal, env.params.goal_radius, color="gold", alpha=0.5))
    draw_geometry(ax, env)
    draw_trail(ax, trail)
    draw_robot(ax, env)
    detections = env.last_detections
    if detections is not None:
        centres = to_world(np.asarray(detections.centres)[np.asarray(detections.found)], env.pose)
        ax.scatter(
            centres[:, 0],
            centres[:, 1],
            marker="x",
            s=60,
            color="k",
            zorder=4,
            label="detected centre",
        )
    ax.set_xlim(env.goal[0] - 2.4, env.goal[0] + 0.5)
    ax.set_ylim(env.goal[1] - 0.8, env.goal[1] + 0.8)
    ax.set_title(f"Obstacles (7.4), {n_obstacles} obstacle(s): goal gold, detections x")


def draw_robot_worlds(path: str | Path, seed: int = 0) -> None:
    """Write one PNG with the corridor world and the two-obstacle world."""
    figure, (top, bottom) = plt.subplots(2, 1, figsize=(11, 9))
    draw_corridor(top, seed)
    draw_obstacles(bottom, seed, 2)
    for ax in (top, bottom):
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.legend(loc="upper right", fontsize=8)
    figure.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    plt.close(figure)
