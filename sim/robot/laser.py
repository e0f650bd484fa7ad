"""Simulated SICK laser rangefinder of the B21r (Smart 2002, appendix B.2).

Ranges are cast from the robot's axis against wall segments and cylinders, all beams at once.
Scans follow ROS ``sensor_msgs/LaserScan``: beam ``i`` points at ``angle_min + i *
angle_increment`` radians in the robot frame (x forward, y to the left, counter-clockwise
positive), and a beam that hits nothing within ``range_max`` reads ``+inf`` (ROS REP 117).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.robot.geometry import Geometry
from sim.types import FloatArray

_NO_HIT = np.inf


@dataclass(frozen=True)
class LaserParams:
    """The rangefinder's fixed characteristics."""

    n_beams: int = 180  # readings per scan; 1 degree apart over the forward half-plane
    angle_increment: float = np.deg2rad(1.0)  # [rad] between neighbouring beams
    range_min: float = 0.02  # [m] shortest reading the device reports
    range_max: float = 50.0  # [m] beyond this a beam reads +inf
    noise_sigma: float = 0.02  # [m] std of the Gaussian range noise (B.2 quotes +-5 cm)
    scan_time: float = 1.0 / 2.3  # [s] between scans (B.2: about 2.3 Hz)

    def __post_init__(self) -> None:
        if self.n_beams < 1:
            raise ValueError(f"n_beams must be at least 1, got {self.n_beams}")
        if not 0 < self.range_min < self.range_max:
            raise ValueError(
                f"need 0 < range_min < range_max, got {self.range_min} and {self.range_max}"
            )
        if self.noise_sigma < 0:
            raise ValueError(f"noise_sigma must be >= 0 [m], got {self.noise_sigma}")

    @property
    def angle_min(self) -> float:
        """Bearing [rad] of the first (rightmost) beam; the fan is symmetric about the heading."""
        return -0.5 * (self.n_beams - 1) * self.angle_increment

    @property
    def angles(self) -> FloatArray:
        """Bearing [rad] of every beam in the robot frame, shape (n_beams,)."""
        return self.angle_min + self.angle_increment * np.arange(self.n_beams)


@dataclass(frozen=True)
class LaserScan:
    """One scan, with the field names of ROS ``sensor_msgs/LaserScan``.

    ranges: measured distances [m], shape (n_beams,); +inf where nothing was hit.
    """

    angle_min: float
    angle_max: float
    angle_increment: float
    time_increment: float
    scan_time: float
    range_min: float
    range_max: float
    ranges: FloatArray
    intensities: FloatArray

    @property
    def angles(self) -> FloatArray:
        """Bearing [rad] of every beam in the robot frame, shape (n_beams,)."""
        return self.angle_min + self.angle_increment * np.arange(len(self.ranges))

    @property
    def valid(self) -> np.ndarray:
        """Which beams returned a reading, shape (n_beams,) of bool."""
        return np.isfinite(self.ranges)

    def points(self) -> FloatArray:
        """Contact points [m] of the valid beams in the robot frame (x ahead), shape (n, 2)."""
        angles, ranges = self.angles[self.valid], self.ranges[self.valid]
        return np.column_stack([ranges * np.cos(angles), ranges * np.sin(angles)])


def ray_segment_distances(
    origin: FloatArray, directions: FloatArray, walls: FloatArray
) -> FloatArray:
    """Distance along each ray to each segment, inf where it misses: shape (n_rays, n_walls).

    origin: (2,); directions: unit vectors, shape (n_rays, 2); walls: shape (n_walls, 2, 2).
    Solves origin + t * direction = p0 + s * (p1 - p0) for t >= 0 and 0 <= s <= 1.
    """
    p0 = walls[:, 0, :]  # (m, 2)
    edge = walls[:, 1, :] - p0  # (m, 2)
    rel = p0 - origin  # (m, 2)
    # 2-D cross products; denom == 0 means the ray is parallel to the wall.
    denom = directions[:, None, 0] * edge[None, :, 1] - directions[:, None, 1] * edge[None, :, 0]
    t_num = rel[None, :, 0] * edge[None, :, 1] - rel[None, :, 1] * edge[None, :, 0]
    s_num = rel[None, :, 0] * directions[:, None, 1] - rel[None, :, 1] * directions[:, None, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = t_num / denom
        s = s_num / denom
    hit = (np.abs(denom) > 1e-12) & (t >= 0) & (s >= 0) & (s <= 1)
    return np.where(hit, t, _NO_HIT)


def ray_circle_distances(
    origin: FloatArray, directions: FloatArray, circles: FloatArray
) -> FloatArray:
    """Distance along each ray to each circle's near surface, inf where it misses: (n_rays, n).

    A ray starting inside a circle hits its far side (the beam leaves the obstacle).
    """
    centre_rel = circles[None, :, :2] - origin  # (1, n, 2)
    along = np.sum(directions[:, None, :] * centre_rel, axis=-1)  # (r, n) projection on ray
    off2 = np.sum(centre_rel**2, axis=-1) - along**2  # squared perpendicular distance
    half_chord2 = circles[None, :, 2] ** 2 - off2
    half_chord = np.sqrt(np.maximum(half_chord2, 0.0))
    near, far = along - half_chord, along + half_chord
    t = np.where(near >= 0, near, far)
    return np.where((half_chord2 >= 0) & (t >= 0), t, _NO_HIT)


def true_ranges(pose: FloatArray, geometry: Geometry, params: LaserParams) -> FloatArray:
    """Noise-free range [m] of every beam from a pose (x, y, theta), inf beyond range_max."""
    x, y, theta = (float(v) for v in pose)
    bearings = theta + params.angles
    directions = np.column_stack([np.cos(bearings), np.sin(bearings)])  # (n_beams, 2)
    origin = np.array([x, y])
    best = np.full(params.n_beams, _NO_HIT)
    if len(geometry.walls):
        best = np.minimum(best, ray_segment_distances(origin, directions, geometry.walls).min(1))
    if len(geometry.circles):
        best = np.minimum(best, ray_circle_distances(origin, directions, geometry.circles).min(1))
    return np.where(best <= params.range_max, best, _NO_HIT)


def scan(
    pose: FloatArray, geometry: Geometry, params: LaserParams, rng: np.random.Generator
) -> LaserScan:
    """A noisy scan from a pose: true ranges plus Gaussian noise, clipped to range_min."""
    ranges = true_ranges(pose, geometry, params)
    hit = np.isfinite(ranges)
    noise = rng.normal(0.0, params.noise_sigma, size=ranges.shape)
    ranges = np.where(hit, np.maximum(ranges + noise, params.range_min), _NO_HIT)
    return LaserScan(
        angle_min=params.angle_min,
        angle_max=params.angle_min + (params.n_beams - 1) * params.angle_increment,
        angle_increment=params.angle_increment,
        time_increment=params.scan_time / params.n_beams,
        scan_time=params.scan_time,
        range_min=params.range_min,
        range_max=params.range_max,
        ranges=ranges,
        intensities=np.where(hit, 1.0, 0.0),
    )
