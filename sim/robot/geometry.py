"""World geometry for the simulated B21r: wall segments and cylinders (Smart 2002, appendix B)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim.types import FloatArray


@dataclass(frozen=True)
class Geometry:
    """Everything a laser beam or the robot's body can hit.

    walls: wall segments [m], shape (n_walls, 2, 2) as ((x0, y0), (x1, y1)).
    circles: cylindrical obstacles [m], shape (n_circles, 3) as (x, y, radius).
    """

    walls: FloatArray = field(default_factory=lambda: np.zeros((0, 2, 2)))
    circles: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))

    def __post_init__(self) -> None:
        walls = np.asarray(self.walls, dtype=float).reshape(-1, 2, 2)
        circles = np.asarray(self.circles, dtype=float).reshape(-1, 3)
        if not (np.all(np.isfinite(walls)) and np.all(np.isfinite(circles))):
            raise ValueError("geometry must be finite; got NaN or infinite coordinates")
        if np.any(circles[:, 2] <= 0):
            raise ValueError(f"circle radii must be positive, got {circles[:, 2].tolist()}")
        object.__setattr__(self, "walls", walls)
        object.__setattr__(self, "circles", circles)

    def with_circles(self, circles: FloatArray) -> Geometry:
        """The same walls with another set of cylinders."""
        return Geometry(walls=self.walls, circles=circles)


def point_segment_distance(points: FloatArray, walls: FloatArray) -> FloatArray:
    """Distance [m] from each point, shape (n, 2), to each segment, shape (m, 2, 2): (n, m)."""
    start = walls[None, :, 0, :]  # (1, m, 2)
    along = walls[None, :, 1, :] - start  # (1, m, 2)
    rel = points[:, None, :] - start  # (n, m, 2)
    length2 = np.maximum(np.sum(along**2, axis=-1), 1e-18)  # (1, m)
    t = np.clip(np.sum(rel * along, axis=-1) / length2, 0.0, 1.0)  # (n, m)
    nearest = start + t[..., None] * along
    return np.linalg.norm(points[:, None, :] - nearest, axis=-1)


def clearance(position: FloatArray, geometry: Geometry) -> float:
    """Distance [m] from a point to the nearest wall or cylinder surface (inf if none)."""
    point = np.asarray(position, dtype=float).reshape(1, 2)
    best = np.inf
    if len(geometry.walls):
        best = min(best, float(point_segment_distance(point, geometry.walls).min()))
    if len(geometry.circles):
        centre_dist = np.linalg.norm(geometry.circles[:, :2] - point, axis=1)
        best = min(best, float((centre_dist - geometry.circles[:, 2]).min()))
    return best
