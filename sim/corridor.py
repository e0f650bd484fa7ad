"""Corridor-following task of the real robot (Smart 2002, section 7.3, appendix C.1)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from gymnasium import spaces

from sim.robot.features import CorridorFeatureParams, CorridorFeatures, extract_corridor_features
from sim.robot.geometry import Geometry
from sim.robot.kinematics import KinematicsParams
from sim.robot.laser import LaserParams, LaserScan
from sim.robot.world import RobotEnv
from sim.types import FloatArray
from sim.validation import check_option_keys, clip_action

# Translation speed from the distance to the nearest wall (section 7.3): (lower edge [m], v [m/s]).
SPEED_TABLE: tuple[tuple[float, float], ...] = ((0.9, 0.4), (0.7, 0.3), (0.5, 0.2), (0.3, 0.1))

# The five fixed evaluation starts of 7.3, as (x from the near end [m], offset to the left of the
# centre line [m], heading [rad] relative to the corridor axis). They fit corridors >= 1.5 m wide.
EVALUATION_STARTS: tuple[tuple[float, float, float], ...] = (
    (0.75, 0.0, 0.0),
    (0.75, 0.3, -0.35),
    (0.75, -0.3, 0.35),
    (0.75, 0.25, 0.3),
    (0.75, -0.25, -0.3),
)


def speed_for_wall_distance(distance: float) -> float:
    """Translation speed [m/s] of the table in 7.3 for the distance [m] to the nearest wall."""
    for lower_edge, speed in SPEED_TABLE:
        if distance >= lower_edge:
            return speed
    return 0.0


@dataclass(frozen=True)
class CorridorParams:
    """Layout and episode rules of the corridor world."""

    length: float = 10.0  # [m] from the near end wall to the far end wall
    width: float = 2.0  # [m] between the side walls (7.3: about two metres)
    goal_depth: float = 1.0  # [m] the goal region is the last goal_depth before the end wall
    goal_reward: float = 10.0  # reward on entering the goal region; 0 everywhere else
    max_steps: int = 500  # step cap: the speed table stops the robot near a wall
    start_x: tuple[float, float] = (0.5, 1.0)  # [m] random starts: distance from the near end
    start_margin: float = 0.45  # [m] random starts keep this far from the side walls
    start_heading: float = np.pi / 6  # [rad] random starts: |heading| at most this
    max_turn_rate: float = 1.0  # [rad/s] the action [-1, 1] is scaled by this
    kinematics: KinematicsParams = field(default_factory=KinematicsParams)
    laser: LaserParams = field(default_factory=LaserParams)
    features: CorridorFeatureParams = field(default_factory=CorridorFeatureParams)

    def __post_init__(self) -> None:
        if not 1.0 <= self.width <= 10.0:
            raise ValueError(f"width must be in [1, 10] m, got {self.width}")
        if not 3.0 <= self.length <= self.laser.range_max * 0.9:
            raise ValueError(
                f"length must be in [3, {self.laser.range_max * 0.9:.0f}] m so the end wall "
                f"stays visible to the laser (C.1), got {self.length}"
            )
        if not 0 < self.goal_depth < self.length - 1.5:
            raise ValueError(f"goal_depth must be in (0, length - 1.5) m, got {self.goal_depth}")
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {self.max_steps}")
        if not self.kinematics.radius < self.start_margin < self.width / 2:
            raise ValueError(
                f"start_margin must lie between the robot radius and half the width, got "
                f"{self.start_margin}"
            )


def corridor_geometry(params: CorridorParams) -> Geometry:
    """Four walls: the corridor runs along +x from x = 0 to length, y = 0 (right) to width."""
    length, width = params.length, params.width
    return Geometry(
        walls=[
            [[0.0, 0.0], [length, 0.0]],
            [[0.0, width], [length, width]],
            [[length, 0.0], [length, width]],
            [[0.0, 0.0], [0.0, width]],
        ]
    )


class CorridorEnv(RobotEnv):
    """Follow a corridor to the goal region at its far end (section 7.3).

    ## Description
    A simulated B21r drives down a corridor. Its translation speed is set by a fixed rule from
    the distance to the nearest wall; the learner controls the rotation speed. The reward is
    sparse: nothing until the goal region at the far end.

    ## Observation (extracted from the laser scan, appendix C.1; never the true pose)
    | index | feature | unit | range |
    |---|---|---|---|
    | 0 | distance to the end of the corridor, along its axis | m | [0, length + width] |
    | 1 | position across the corridor, from the left-hand wall | m | [0, width] |
    | 2 | bearing of a point 20 m ahead on the centre line (CCW +) | rad | [-pi/2, pi/2] |
    When the corridor cannot be found in the scan the observation is the sentinel (0, 0, 0),
    a place the robot's body can never be (against the end and the left wall at once), and
    ``info["features_found"]`` is False with ``info["features_reason"]`` saying why.

    ## Actions
    Box([-1], [1]): rotation speed as a fraction of ``max_turn_rate`` (1 rad/s), CCW positive.
    Out-of-bounds actions are clipped; NaN or infinite ones raise ValueError.

    ## Dynamics
    Synchronous drive (appendix B.1) over a control period of 1/3 s. Translation speed v from
    the nearest laser range d_w: 0 if d_w < 0.3, 0.1 if < 0.5, 0.2 if < 0.7, 0.3 if < 0.9,
    else 0.4 m/s (the table of 7.3). The laser has 180 beams, 1 degree apart, sigma 0.02 m.

    ## Reward
    ``goal_reward`` (10) on entering the goal region, the last ``goal_depth`` (1 m) of the
    corridor; 0 otherwise, collisions included (7.3 gives no penalty).

    ## Starting state
    x uniform in ``start_x`` from the near end, y at least ``start_margin`` from each side
    wall, heading uniform in +-``start_heading``. ``reset(options={"pose": [x, y, theta]})``
    starts from a given pose; ``options={"evaluation": i}`` from the i-th of the five fixed
    evaluation poses (``evaluation_pose(i)``).

    ## Episode end
    Terminated on reaching the goal region or on a collision; truncated after ``max_steps``.

    ## Arguments
    ``CorridorEnv(params=CorridorParams(...))`` or keywords ``length``, ``width``,
    ``max_steps`` and any other field of ``CorridorParams``.
    """

    heading_features: tuple[int, ...] = (2,)  # the observation's one heading: the bearing

    def __init__(self, params: CorridorParams | None = None, **overrides: Any) -> None:
        params = params or CorridorParams()
        if overrides:
            params = replace(params, **overrides)
        super().__init__(params.kinematics, params.laser)
        self.params = params
        self.geometry = corridor_geometry(params)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float64)
        self.observation_space = spaces.Box(
            low=np.array([0.0, 0.0, -np.pi / 2]),
            high=np.array([params.length + params.width, params.width, np.pi / 2]),
            dtype=np.float64,
        )
        self.last_features: CorridorFeatures | None = None

    @property
    def goal_x(self) -> float:
        """x [m] where the goal region begins."""
        return self.params.length - self.params.goal_depth

    def evaluation_pose(self, index: int) -> FloatArray:
        """The index-th fixed evaluation pose (x, y, theta) in this corridor's coordinates."""
        if not 0 <= index < len(EVALUATION_STARTS):
            raise ValueError(f"evaluation index must be 0..{len(EVALUATION_STARTS) - 1}")
        x, offset, heading = EVALUATION_STARTS[index]
        return np.array([x, self.params.width / 2 + offset, heading])

    def random_pose(self) -> FloatArray:
        """A random start pose at the near end."""
        p, rng = self.params, self.np_random
        x = rng.uniform(*p.start_x)
        y = rng.uniform(p.start_margin, p.width - p.start_margin)
        return np.array([x, y, rng.uniform(-p.start_heading, p.start_heading)])

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[FloatArray, dict]:
        super().reset(seed=seed)
        options = check_option_keys(options, ("pose", "evaluation"))
        if "pose" in options and "evaluation" in options:
            raise ValueError("give either reset option 'pose' or 'evaluation', not both")
        if "evaluation" in options:
            pose = self.evaluation_pose(int(options["evaluation"]))
        elif "pose" in options:
            pose = options["pose"]
        else:
            pose = self.random_pose()
        self.place_robot(pose)
        observation, info = self._observe()
        return observation, info

    def step(self, action: Any) -> tuple[FloatArray, float, bool, bool, dict]:
        turn = float(clip_action(action, self.action_space)[0]) * self.params.max_turn_rate
        speed = speed_for_wall_distance(self._nearest_range())
        motion = self.drive(speed, turn)
        observation, info = self._observe()
        reached = bool(self.pose[0] >= self.goal_x)
        reward = self.params.goal_reward if reached else 0.0
        terminated = reached or motion.collided
        truncated = (not terminated) and self.steps >= self.params.max_steps
        info.update(collision=motion.collided, reached_goal=reached, speed=speed, turn=turn)
        return observation, reward, terminated, truncated, info

    def _nearest_range(self) -> float:
        """Distance [m] to the nearest wall as the laser sees it (inf if it sees nothing)."""
        ranges = self.last_scan.ranges if self.last_scan is not None else np.array([np.inf])
        return float(np.min(ranges))

    def features_of(self, scan: LaserScan) -> tuple[FloatArray, CorridorFeatures]:
        """The observation a scan gives, and the full feature extraction behind it."""
        features = extract_corridor_features(scan, self.params.features)
        if not features.found:
            return np.zeros(3), features
        raw = np.array([features.end_distance, features.position, features.bearing])
        return np.clip(raw, self.observation_space.low, self.observation_space.high), features

    def _observe(self) -> tuple[FloatArray, dict]:
        observation, features = self.features_of(self.sense())
        self.last_features = features
        info = {
            "pose": self.pose.copy(),
            "features_found": features.found,
            "features_reason": features.reason,
        }
        return observation, info
