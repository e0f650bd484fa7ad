"""Corridor and obstacle features from laser contact points (Smart 2002, appendix C, section 7.3).

Everything works in the robot frame of ``LaserScan.points()``: x ahead, y to the left, angles
counter-clockwise positive. (The dissertation's robot points up its y axis; only the axis names
differ.) Features come from the scan alone, never from the true pose.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.spatial.distance import cdist

from sim.robot.laser import LaserScan
from sim.types import FloatArray

# ----------------------------------------------------------------------------------------------
# Corridor features (appendix C.1)
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CorridorFeatureParams:
    """Settings of the Hough-plus-regression corridor detector of appendix C.1."""

    # [rad] spacing of the accumulator's line angles; coarse on purpose (C.1): 3 degrees.
    hough_angle_step: float = np.deg2rad(3.0)
    # [m] width of an accumulator cell in line offset; peaks are found over 3 neighbouring
    # cells (30 cm), so a wall whose offset falls on a cell edge does not split its votes.
    hough_offset_step: float = 0.1
    inlier_distance: float = 0.3  # [m] points this close to the Hough line are regressed (C.1)
    # [m] band of the refinement fits (beyond C.1): end-wall points near a corner fall inside
    # the 30 cm band and would tilt the regression; about 5 sigma of the range noise.
    refit_distance: float = 0.1
    refit_iterations: int = 2  # refinement fits after the first regression (0 turns them off)
    # [m] points this close to an accepted wall are removed before the next Hough search, so
    # the next line is another wall; narrower than 30 cm to leave the next wall its corner.
    claim_distance: float = 0.1
    # [m] largest RMS residual of a wall's regression (beyond C.1). A coarse Hough cell can
    # cut across two walls near the robot; the points it gathers scatter over the whole band
    # (about 0.06 m RMS) where a wall's scatter is the range noise (0.02 m).
    max_wall_rms: float = 0.04
    min_wall_points: int = 10  # fewer contact points than this on a wall: corridor not found
    max_candidates: int = 4  # walls taken from the Hough transform before pairing side walls
    max_hough_peaks: int = 12  # Hough peaks tried in all, accepted walls and rejected strips
    parallel_tolerance: float = np.deg2rad(10.0)  # [rad] largest angle between the side walls
    # [m] accepted corridor widths; a wall ahead farther than max_width (the end wall seen from
    # afar) can never be a side wall, because the robot stands between its side walls.
    min_width: float = 0.5
    max_width: float = 5.0
    target_distance: float = 20.0  # [m] the bearing target sits this far down the centre line
    # [m] slack of the end checks: how far the farthest contact point may stray outside the
    # side walls, and how far past the end an unanswered beam must reach to mean "no end wall".
    end_tolerance: float = 0.3

    def __post_init__(self) -> None:
        if not 0 < self.hough_angle_step <= np.pi / 4:
            raise ValueError(
                f"hough_angle_step must be in (0, pi/4] rad, got {self.hough_angle_step}"
            )
        for name in (
            "hough_offset_step",
            "inlier_distance",
            "refit_distance",
            "claim_distance",
            "max_wall_rms",
            "target_distance",
        ):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive [m], got {getattr(self, name)}")
        if self.refit_iterations < 0:
            raise ValueError(f"refit_iterations must be >= 0, got {self.refit_iterations}")
        if self.min_wall_points < 2:
            raise ValueError(f"min_wall_points must be at least 2, got {self.min_wall_points}")
        if not 2 <= self.max_candidates <= self.max_hough_peaks:
            raise ValueError(
                "need 2 <= max_candidates <= max_hough_peaks, got "
                f"{self.max_candidates} and {self.max_hough_peaks}"
            )
        if not 0 < self.parallel_tolerance < np.pi / 2:
            raise ValueError(
                f"parallel_tolerance must be in (0, pi/2) rad, got {self.parallel_tolerance}"
            )
        if not 0 < self.min_width < self.max_width:
            raise ValueError(
                f"need 0 < min_width < max_width [m], got {self.min_width} and {self.max_width}"
            )
        if self.end_tolerance < 0:
            raise ValueError(f"end_tolerance must be >= 0 [m], got {self.end_tolerance}")


class WallLine(NamedTuple):
    """A fitted wall in the robot frame: the line ``x cos(a) + y sin(a) = offset``."""

    normal_angle: float  # [rad] a: direction of the unit normal, from the robot towards the wall
    offset: float  # [m] perpendicular distance from the robot's axis to the line, >= 0
    start: FloatArray  # [m] (2,) first end of the wall's points projected onto the line
    end: FloatArray  # [m] (2,) last end of the same
    n_points: int  # contact points in the final regression
    rms: float  # [m] root-mean-square distance of those points from the line


def no_wall() -> WallLine:
    """The sentinel wall of a corridor that was not found: all zeros, no points."""
    return WallLine(0.0, 0.0, np.zeros(2), np.zeros(2), 0, 0.0)


class CorridorFeatures(NamedTuple):
    """The corridor as seen from one scan. When ``found`` is False every number is 0.0, both
    walls are ``no_wall()`` and ``reason`` says why; when found, ``reason`` is ""."""

    found: bool
    reason: str
    position: float  # [m] across the corridor, measured from the left-hand wall (figure 7.9)
    angle: float  # [rad] phi: corridor axis (the forward direction) in the robot frame, CCW
    centre_offset: float  # [m] d: signed distance to the centre line, positive left of it
    bearing: float  # [rad] theta: bearing of the target on the centre line (section 7.3)
    width: float  # [m] distance between the side walls, measured at the robot
    end_distance: float  # [m] along the corridor axis to the end wall (see end_distance())
    left_wall: WallLine
    right_wall: WallLine


def _not_found(reason: str) -> CorridorFeatures:
    return CorridorFeatures(False, reason, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, no_wall(), no_wall())


def _unit(angle: float) -> FloatArray:
    return np.array([math.cos(angle), math.sin(angle)])


def hough_accumulate(
    points: FloatArray, angles: FloatArray, offset_step: float, max_offset: float
) -> np.ndarray:
    """Hough votes of points (n, 2) for the lines ``x cos(a) + y sin(a) = rho``.

    angles: normal angles a [rad], shape (n_angles,). Offsets rho run from -max_offset in steps
    of offset_step; cell j holds rho = -max_offset + j * offset_step (nearest cell, clipped).
    Returns integer votes, shape (n_angles, n_offsets), each point voting once per angle.
    """
    n_offsets = int(np.ceil(2 * max_offset / offset_step - 1e-9)) + 1
    rho = points @ np.stack([np.cos(angles), np.sin(angles)])  # (n, n_angles)
    cells = np.clip(np.rint((rho + max_offset) / offset_step).astype(np.int64), 0, n_offsets - 1)
    flat = np.arange(len(angles))[None, :] * n_offsets + cells  # (n, n_angles) into the raveled
    votes = np.bincount(flat.ravel(), minlength=len(angles) * n_offsets)
    return votes.reshape(len(angles), n_offsets)


def line_votes(
    points: FloatArray, params: CorridorFeatureParams
) -> tuple[np.ndarray, FloatArray, FloatArray]:
    """Coarse Hough votes of points (n >= 1, 2), each cell summed with its two offset neighbours
    (a 30 cm strip), so a wall whose offset falls on a cell edge keeps all its votes.

    Returns votes (n_angles, 2 m + 1), the cells' normal angles [rad] in [0, pi), (n_angles,),
    and their offsets [m], symmetric about 0, (2 m + 1,).
    """
    n_angles = round(np.pi / params.hough_angle_step)
    angles = np.arange(n_angles) * (np.pi / n_angles)  # each line once, with rho signed
    step = params.hough_offset_step
    half = int(np.ceil(np.max(np.linalg.norm(points, axis=1)) / step)) + 1
    votes = hough_accumulate(points, angles, step, half * step)  # (n_angles, 2 half + 1)
    padded = np.pad(votes, ((0, 0), (1, 1)))
    summed = padded[:, :-2] + padded[:, 1:-1] + padded[:, 2:]
    return summed, angles, (np.arange(2 * half + 1) - half) * step


def suppress_peak(votes: np.ndarray, i: int, j: int) -> None:
    """Zero, in place, the cells within one angle and two offset cells of cell (i, j).

    Across the angle wrap the line (a, rho) is (a - pi, -rho), so there the offsets mirror.
    """
    n_angles, n_offsets = votes.shape
    for di in (-1, 0, 1):
        row, centre = i + di, j
        if not 0 <= row < n_angles:
            row, centre = row % n_angles, n_offsets - 1 - j
        votes[row, max(centre - 2, 0) : centre + 3] = 0


def point_line_distances(points: FloatArray, normal_angle: float, offset: float) -> FloatArray:
    """Signed distance [m] of points (n, 2) from the line ``x cos(a) + y sin(a) = offset``,
    positive on the side the normal points to; shape (n,)."""
    return points @ _unit(normal_angle) - offset


def fit_line(points: FloatArray, normal_angle: float) -> tuple[float, float]:
    """Least-squares line through points (n >= 2, 2) near a line of the given normal angle.

    Regresses v on u in the frame rotated to that line (u along it, v along its normal), so a
    line at any angle, vertical ones included, is an ordinary small-slope regression. Returns
    (normal angle [rad], offset [m]) with offset >= 0, the normal pointing away from the origin.
    """
    normal, along = _unit(normal_angle), _unit(normal_angle + np.pi / 2)
    u, v = points @ along, points @ normal  # (n,), (n,)
    u_mean, v_mean = float(u.sum()) / len(u), float(v.sum()) / len(v)  # .mean() is slower
    u_centred = u - u_mean
    spread = float(u_centred @ u_centred)
    slope = float(u_centred @ v) / spread if spread > 1e-12 else 0.0  # u_centred sums to 0
    intercept = v_mean - slope * u_mean
    # v = intercept + slope * u  <=>  (normal - slope * along) . p = intercept
    scale = np.hypot(1.0, slope)
    fitted_normal = (normal - slope * along) / scale
    offset = intercept / scale
    if offset < 0:  # the normal should point from the robot towards the wall
        fitted_normal, offset = -fitted_normal, -offset
    return float(np.arctan2(fitted_normal[1], fitted_normal[0])), float(offset)


def _wall_from_inliers(points: FloatArray, normal_angle: float, offset: float) -> WallLine:
    """The wall line with its extent (the extreme inliers projected onto it) and residual."""
    normal, along = _unit(normal_angle), _unit(normal_angle + np.pi / 2)
    u = points @ along  # (n,)
    foot = offset * normal
    residuals = point_line_distances(points, normal_angle, offset)  # (n,)
    rms = math.sqrt(float(residuals @ residuals) / len(points))
    start, end = foot + u.min() * along, foot + u.max() * along
    return WallLine(normal_angle, offset, start, end, len(points), rms)


def fit_wall(
    points: FloatArray, normal_angle: float, offset: float, params: CorridorFeatureParams
) -> tuple[WallLine, np.ndarray]:
    """Regress the points within inlier_distance of a Hough line, then refine the fit.

    Returns the wall (n_points 0 if too few points lie near the line) and the points it claims,
    a bool mask (n,) of those within claim_distance of the final line.
    """
    near = np.abs(point_line_distances(points, normal_angle, offset)) <= params.inlier_distance
    if near.sum() < 2:
        return no_wall(), near
    normal_angle, offset = fit_line(points[near], normal_angle)
    for _ in range(params.refit_iterations):
        band = np.abs(point_line_distances(points, normal_angle, offset)) <= params.refit_distance
        if band.sum() < 2:
            break
        near = band
        normal_angle, offset = fit_line(points[near], normal_angle)
    claimed = np.abs(point_line_distances(points, normal_angle, offset)) <= params.claim_distance
    return _wall_from_inliers(points[near], normal_angle, offset), claimed


def candidate_walls(points: FloatArray, params: CorridorFeatureParams) -> list[WallLine]:
    """Walls in order of strength, at most max_candidates of them.

    The strongest Hough cell is regressed; a good wall (min_wall_points, max_wall_rms) is kept
    and its points removed, so the next peak is a different wall; a bad fit (a strip cutting
    across walls) only has its cells suppressed. Stops when no cell has min_wall_points votes.
    """
    walls: list[WallLine] = []
    remaining, votes = points, None
    for _ in range(params.max_hough_peaks):
        if len(walls) == params.max_candidates or len(remaining) < params.min_wall_points:
            break
        if votes is None:
            votes, angles, offsets = line_votes(remaining, params)
        i, j = np.unravel_index(int(np.argmax(votes)), votes.shape)
        if votes[i, j] < params.min_wall_points:
            break
        wall, claimed = fit_wall(remaining, angles[i], offsets[j], params)
        if wall.n_points < params.min_wall_points or wall.rms > params.max_wall_rms:
            suppress_peak(votes, i, j)
            continue
        walls.append(wall)
        remaining, votes = remaining[~claimed], None
    return walls


def refine_walls(
    points: FloatArray, walls: list[WallLine], params: CorridorFeatureParams
) -> list[WallLine]:
    """Refit every wall on the points nearer to it than to any other candidate line and within
    refit_distance of it, refit_iterations times (beyond C.1). Corner points lie on both lines'
    bands, and at the far end of a wall they tilt its regression; here they go to the wall they
    sit on. Walls left with fewer than min_wall_points points are dropped."""
    for _ in range(params.refit_iterations):
        if len(walls) < 2:
            break
        distances = np.abs(
            np.stack([point_line_distances(points, w.normal_angle, w.offset) for w in walls])
        )  # (n_walls, n)
        owner = np.argmin(distances, axis=0)  # (n,)
        refitted = []
        for i, wall in enumerate(walls):
            mine = (owner == i) & (distances[i] <= params.refit_distance)
            if mine.sum() >= params.min_wall_points:
                fitted = fit_line(points[mine], wall.normal_angle)
                refitted.append(_wall_from_inliers(points[mine], *fitted))
        walls = refitted
    return walls


def pair_check(first: WallLine, second: WallLine, params: CorridorFeatureParams) -> tuple[int, str]:
    """How far two walls get through the side-wall checks, and why they stop: (0, "") if they
    can be the two sides of a corridor around the robot, else (1) slopes disagree, (2) same
    side or (3) width out of range; a higher number is a pair that came closer."""
    apart = abs((first.normal_angle - second.normal_angle + np.pi) % (2 * np.pi) - np.pi)
    misalignment = min(apart, np.pi - apart)  # angle between the lines, [0, pi/2]
    if misalignment > params.parallel_tolerance:
        return 1, (
            f"slopes disagree: walls {np.rad2deg(misalignment):.1f} deg apart, "
            f"tolerance {np.rad2deg(params.parallel_tolerance):.1f} deg"
        )
    if apart < np.pi / 2:  # both normals point the same way from the robot
        return 2, "walls on the same side of the robot"
    width = first.offset + second.offset
    if not params.min_width <= width <= params.max_width:
        return 3, (
            f"corridor width {width:.2f} m outside [{params.min_width}, {params.max_width}] m "
            "(a far wall, such as the end wall, is not a side wall)"
        )
    return 0, ""


def side_wall_problem(first: WallLine, second: WallLine, params: CorridorFeatureParams) -> str:
    """Why two walls cannot be the two sides of a corridor around the robot ("" if they can)."""
    return pair_check(first, second, params)[1]


def choose_side_walls(
    walls: list[WallLine], params: CorridorFeatureParams
) -> tuple[WallLine, WallLine] | str:
    """The pair of candidate walls with the most points that can be the side walls, or why no
    pair can: the problem of the pair that came closest (the strongest such pair)."""
    if len(walls) < 2:
        found = "no" if not walls else "one"
        return f"fewer than {params.min_wall_points} points on a wall ({found} wall found)"
    pairs = [(a, b) for i, a in enumerate(walls) for b in walls[i + 1 :]]
    pairs.sort(key=lambda pair: pair[0].n_points + pair[1].n_points, reverse=True)
    checks = [pair_check(first, second, params) for first, second in pairs]
    for pair, (stage, _) in zip(pairs, checks, strict=True):
        if stage == 0:
            return pair
    return max(checks, key=lambda check: check[0])[1]  # max keeps the first (strongest) of ties


def _corridor_frame(first: WallLine, second: WallLine) -> tuple[FloatArray, FloatArray]:
    """Unit axis (pointing forward, x >= 0) and unit left normal of the centre line, (2,) each."""
    between = _unit(first.normal_angle) - _unit(second.normal_angle)  # normals roughly opposite
    between /= np.linalg.norm(between)
    axis = np.array([between[1], -between[0]])
    if axis[0] < 0:
        axis = -axis
    return axis, np.array([-axis[1], axis[0]])


def farthest_along(points: FloatArray, axis: FloatArray, band: float) -> tuple[FloatArray, float]:
    """The contact point farthest along the axis (2,) and the mean axial distance [m] of the
    points within ``band`` of it (the end wall's points, averaged against range noise)."""
    along = points @ axis  # (n,)
    i = int(np.argmax(along))
    return points[i], float(np.mean(along[along >= along[i] - band]))


def open_end_beams(
    scan: LaserScan, axis: FloatArray, left: FloatArray, room: tuple[float, float], reach: float
) -> int:
    """How many unanswered (inf) beams head down the corridor past ``reach`` [m] along the axis
    before they could meet a side-wall line; room is (to left wall, to right wall) [m]."""
    directions = np.column_stack(
        [np.cos(scan.angles[~scan.valid]), np.sin(scan.angles[~scan.valid])]
    )  # (n_missing, 2)
    ahead, across = directions @ axis, directions @ left  # (n_missing,) each
    to_wall = np.where(across > 0, room[0], room[1])
    with np.errstate(divide="ignore"):
        crossing = np.where(np.abs(across) > 1e-12, to_wall * ahead / np.abs(across), np.inf)
    return int(np.sum((ahead > 0) & (crossing > reach)))


def end_distance(
    scan: LaserScan,
    frame: tuple[FloatArray, FloatArray],
    room: tuple[float, float],
    params: CorridorFeatureParams,
) -> tuple[float, str]:
    """Distance [m] to the end wall along the corridor axis, with the reason it cannot be
    trusted ("" if it can); frame is (axis, left normal), room (to left, to right wall) [m].

    C.1 takes the longest beam. Its contact point projected on the axis is the distance when
    the robot faces down the corridor; turned near the end, the longest beam can run back
    along a side wall, so the point farthest along the axis is taken instead (the same point
    in the usual case) and the end wall's points near it are averaged (beyond C.1).
    """
    axis, left = frame
    point, distance = farthest_along(scan.points(), axis, params.refit_distance)
    across, slack = float(point @ left), params.end_tolerance
    if distance <= 0:
        return distance, "no end wall: no contact point lies ahead along the corridor"
    if not -room[1] - slack <= across <= room[0] + slack:
        return distance, "no end wall: the farthest contact point lies outside the corridor"
    escaping = open_end_beams(scan, axis, left, room, distance + slack)
    if escaping:
        return distance, f"no end wall: {escaping} beams down the corridor hit nothing"
    return distance, ""


def extract_corridor_features(
    scan: LaserScan, params: CorridorFeatureParams = CorridorFeatureParams()
) -> CorridorFeatures:
    """Position, angle, bearing and end distance of the corridor from one scan (appendix C.1).

    The two side walls are the strongest pair of mutually parallel Hough-plus-regression lines
    on opposite sides of the robot; their average is the centre line. The end distance is
    measured along the axis to the farthest contact point (see ``end_distance``). The bearing is
    theta = psi + phi - pi/2 with psi = atan2(target_distance, d) (section 7.3).
    """
    if scan.ranges.ndim != 1:
        raise ValueError(f"scan.ranges must be 1-D, got shape {scan.ranges.shape}")
    points = scan.points()  # (n, 2)
    if len(points) < 2 * params.min_wall_points:
        return _not_found(
            f"fewer than {params.min_wall_points} points on a wall "
            f"(only {len(points)} contact points in the scan)"
        )
    walls = refine_walls(points, candidate_walls(points, params), params)
    pair = choose_side_walls(walls, params)
    if isinstance(pair, str):
        return _not_found(pair)
    axis, left = _corridor_frame(*pair)
    left_wall, right_wall = pair if _unit(pair[0].normal_angle) @ left > 0 else pair[::-1]
    room = (left_wall.offset, right_wall.offset)
    distance, problem = end_distance(scan, (axis, left), room, params)
    if problem:
        return _not_found(problem)
    centre_offset = 0.5 * (right_wall.offset - left_wall.offset)
    angle = float(np.arctan2(axis[1], axis[0]))
    bearing = angle - float(np.arctan2(centre_offset, params.target_distance))
    return CorridorFeatures(
        found=True,
        reason="",
        position=left_wall.offset,
        angle=angle,
        centre_offset=centre_offset,
        bearing=bearing,
        width=left_wall.offset + right_wall.offset,
        end_distance=distance,
        left_wall=left_wall,
        right_wall=right_wall,
    )


# ----------------------------------------------------------------------------------------------
# Obstacle features (appendix C.2, algorithm 10)
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ObstacleDetectorParams:
    """Settings of the EM obstacle detector of algorithm 10 (appendix C.2)."""

    # [m] d: a point farther than this from every obstacle centre joins the background class c0.
    background_distance: float = 0.2
    obstacle_radius: float = 0.05  # [m] known radius of the cylinders (about 10 cm across)
    min_points: int = 3  # an obstacle needs n_i > 2 contact points (C.2)
    # [m] largest standard deviation of a cluster along its principal axis (beyond C.2). A
    # cylinder's visible arc gives about radius/sqrt(3) plus noise (0.03 m here); a wall caught
    # in the EM's window of +-d gives about 2d/sqrt(12) (0.12 m): a wall is not an obstacle.
    max_spread: float = 0.05
    max_iterations: int = 50  # cap on the EM loop (lines 2-11) in case labels cycle
    # Labellings tried (beyond C.2): the first is algorithm 10's uniform random labelling, the
    # rest start from contact points used as seeds; the one with most obstacle points is kept.
    n_restarts: int = 8

    def __post_init__(self) -> None:
        for name in ("background_distance", "obstacle_radius", "max_spread"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive [m], got {getattr(self, name)}")
        if self.min_points < 1:
            raise ValueError(f"min_points must be at least 1, got {self.min_points}")
        if self.max_iterations < 1:
            raise ValueError(f"max_iterations must be at least 1, got {self.max_iterations}")
        if self.n_restarts < 1:
            raise ValueError(f"n_restarts must be at least 1, got {self.n_restarts}")


class ObstacleDetections(NamedTuple):
    """Obstacles found in one scan, nearest first; unused slots are zeros with found False."""

    centres: FloatArray  # [m] (max_obstacles, 2) cylinder centres in the robot frame
    counts: np.ndarray  # (max_obstacles,) int: contact points on each obstacle
    found: np.ndarray  # (max_obstacles,) bool: which slots hold an obstacle
    n_background: int  # n_0: contact points left in the background class


class ObstacleFeatures(NamedTuple):
    """Obstacle features in the dissertation's convention, one slot per detection slot.

    Slots without an obstacle read distance +inf (like a beam that hits nothing) and heading 0.
    """

    distances: FloatArray  # [m] (max_obstacles,) from the robot's axis to each centre
    headings: FloatArray  # [rad] (max_obstacles,) pi/2 straight ahead, 0 on the right


def class_means(points: FloatArray, labels: np.ndarray, k: int) -> tuple[FloatArray, np.ndarray]:
    """Mean (k, 2) and size (k,) of obstacle classes 1..k (lines 3-5); empty classes mean 0."""
    counts = np.bincount(labels, minlength=k + 1)[1:]  # (k,)
    sums = np.column_stack(
        [np.bincount(labels, weights=points[:, axis], minlength=k + 1)[1:] for axis in (0, 1)]
    )  # (k, 2)
    return sums / np.maximum(counts, 1)[:, None], counts


def assign_classes(
    points: FloatArray, centres: FloatArray, occupied: np.ndarray, background_distance: float
) -> np.ndarray:
    """Nearest occupied centre for each point (line 7, arg min per SEED-NOTES), or the
    background class 0 when even that is farther than d (lines 8-9); labels (n,) in 0..k."""
    diff = points[:, None, :] - centres[None, :, :]  # (n, k, 2)
    squared = diff[..., 0] ** 2 + diff[..., 1] ** 2  # (n, k); squared: no sqrt needed to rank
    squared[:, ~occupied] = np.inf
    nearest = np.argmin(squared, axis=1)  # (n,)
    near_enough = squared[np.arange(len(points)), nearest] <= background_distance**2
    return np.where(near_enough, nearest + 1, 0)


def em_classify(
    points: FloatArray, labels: np.ndarray, k: int, params: ObstacleDetectorParams
) -> np.ndarray:
    """Algorithm 10 lines 2-11 from an initial labelling (n,) in 0..k: alternate class means
    and reassignment until the labels stop changing (or max_iterations). Returns labels (n,)."""
    for _ in range(params.max_iterations):
        centres, counts = class_means(points, labels, k)
        new = assign_classes(points, centres, counts > 0, params.background_distance)
        if np.array_equal(new, labels):
            break
        labels = new
    return labels


def principal_spread(points: FloatArray) -> float:
    """Standard deviation [m] of points (n, 2) along their principal axis."""
    centred = points - points.sum(axis=0) / len(points)
    xx, yy = centred[:, 0] @ centred[:, 0], centred[:, 1] @ centred[:, 1]
    xy = centred[:, 0] @ centred[:, 1]
    # largest eigenvalue of the 2 x 2 scatter matrix, in closed form
    half_trace, half_gap = 0.5 * (xx + yy), 0.5 * (xx - yy)
    return math.sqrt(max(half_trace + math.hypot(half_gap, xy), 0.0) / len(points))


def accepted_classes(
    points: FloatArray, labels: np.ndarray, k: int, params: ObstacleDetectorParams
) -> np.ndarray:
    """Which classes 1..k are obstacles, bool (k,): n_i > 2 and no wider than a cylinder."""
    counts = np.bincount(labels, minlength=k + 1)[1:]
    ok = counts >= params.min_points
    for i in np.flatnonzero(ok):
        ok[i] = principal_spread(points[labels == i + 1]) <= params.max_spread
    return ok


def _labelling_score(
    points: FloatArray, labels: np.ndarray, k: int, params: ObstacleDetectorParams
) -> tuple[int, int]:
    """More points in accepted obstacles is better; then fewer obstacles (no split cylinders)."""
    ok = accepted_classes(points, labels, k, params)
    counts = np.bincount(labels, minlength=k + 1)[1:]
    return int(counts[ok].sum()), -int(ok.sum())


def seeded_labels(
    pairwise: FloatArray, order: np.ndarray, k: int, background_distance: float
) -> np.ndarray:
    """Initial labels (n,) from up to k seed points taken in ``order``, each farther than d
    from the seeds before it; each point joins its nearest seed within d, else background."""
    free = np.ones(len(pairwise), dtype=bool)  # points farther than d from every seed so far
    seeds: list[int] = []
    for _ in range(k):
        candidates = order[free[order]]
        if len(candidates) == 0:
            break
        seeds.append(int(candidates[0]))
        free &= pairwise[seeds[-1]] > background_distance
    to_seeds = pairwise[:, seeds]  # (n, n_seeds)
    nearest = np.argmin(to_seeds, axis=1)
    near_enough = to_seeds[np.arange(len(pairwise)), nearest] <= background_distance
    return np.where(near_enough, nearest + 1, 0)


def compact_first(pairwise: FloatArray, params: ObstacleDetectorParams) -> np.ndarray:
    """Point indices, most cylinder-like first: points with more than 2 neighbours within d
    come first, ordered by how tightly those neighbours gather (RMS distance from them)."""
    near = pairwise <= params.background_distance  # (n, n), includes the point itself
    n_near = near.sum(axis=1)
    rms = np.sqrt(np.sum(np.where(near, pairwise**2, 0.0), axis=1) / n_near)  # (n,)
    return np.lexsort((rms, n_near < params.min_points))


def initial_labellings(
    points: FloatArray, k: int, params: ObstacleDetectorParams, rng: np.random.Generator
) -> Iterator[np.ndarray]:
    """Algorithm 10 line 1's random labelling, then (beyond C.2) seeded restarts: one from the
    most compact points, the rest from seeds in random order. Yields n_restarts labellings."""
    yield rng.integers(0, k + 1, size=len(points))
    pairwise = cdist(points, points)  # (n, n)
    orders = [compact_first(pairwise, params)]
    orders += [rng.permutation(len(points)) for _ in range(params.n_restarts - 2)]
    for order in orders[: params.n_restarts - 1]:
        yield seeded_labels(pairwise, order, k, params.background_distance)


def cylinder_centre(contact_mean: FloatArray, radius: float) -> FloatArray:
    """Centre [m] of a cylinder from the mean of its contact points, shape (2,).

    For near-parallel beams spread evenly across the visible half, the points' mean depth in
    front of the centre is the mean of sqrt(r^2 - l^2) over l in [-r, r], pi r / 4, so the
    centre lies that much farther along the bearing. Close up the beams fan out and the
    visible arc is a little less than half: with dense beams the error is 1.6 mm at 0.5 m and
    2.6 mm at 0.3 m; 1-degree beams sample the arc unevenly and add a few millimetres.
    """
    distance = max(float(np.linalg.norm(contact_mean)), 1e-12)
    return contact_mean * (1.0 + 0.25 * np.pi * radius / distance)


def _validated_points(points: FloatArray) -> FloatArray:
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != 2:
        raise ValueError(f"points must have shape (n, 2), got {points.shape}")
    if not np.all(np.isfinite(points)):
        raise ValueError("points must be finite; pass LaserScan.points(), which drops inf beams")
    return points


def _detections(
    points: FloatArray, labels: np.ndarray, k: int, params: ObstacleDetectorParams
) -> ObstacleDetections:
    """Corrected centres of the accepted classes, nearest first, padded to k slots."""
    means, counts = class_means(points, labels, k)
    ok = accepted_classes(points, labels, k, params)
    centres = np.array([cylinder_centre(m, params.obstacle_radius) for m in means[ok]])
    centres = centres.reshape(-1, 2)  # (n_found, 2) even when nothing was found
    order = np.argsort(np.linalg.norm(centres, axis=1))
    n_found = len(centres)
    out_centres, out_counts = np.zeros((k, 2)), np.zeros(k, dtype=np.int64)
    out_centres[:n_found], out_counts[:n_found] = centres[order], counts[ok][order]
    found = np.arange(k) < n_found
    n_background = len(points) - int(out_counts.sum())
    return ObstacleDetections(out_centres, out_counts, found, n_background)


def detect_obstacles(
    points: FloatArray,
    max_obstacles: int,
    params: ObstacleDetectorParams,
    rng: np.random.Generator,
) -> ObstacleDetections:
    """Cylinders among contact points (n, 2) in the robot frame (algorithm 10, appendix C.2).

    EM with a background class at fixed distance d, from several initial labellings (the best,
    by points in accepted obstacles, is kept). A class is an obstacle when it has n_i > 2
    points and is no wider than a cylinder; its centre is corrected by the known radius.
    """
    points = _validated_points(points)
    if isinstance(max_obstacles, bool) or int(max_obstacles) != max_obstacles or max_obstacles < 0:
        raise ValueError(f"max_obstacles must be a non-negative integer, got {max_obstacles!r}")
    k = int(max_obstacles)
    if k == 0 or len(points) == 0:
        return ObstacleDetections(
            np.zeros((k, 2)), np.zeros(k, dtype=np.int64), np.zeros(k, bool), len(points)
        )
    best_labels, best_score = None, (-1, 0)
    tried: set[bytes] = set()
    for labels in initial_labellings(points, k, params, rng):
        if labels.tobytes() in tried:  # EM is deterministic: the same start, the same result
            continue
        tried.add(labels.tobytes())
        labels = em_classify(points, labels, k, params)
        score = _labelling_score(points, labels, k, params)
        if score > best_score:
            best_labels, best_score = labels, score
    return _detections(points, best_labels, k, params)


def obstacle_features(detections: ObstacleDetections) -> ObstacleFeatures:
    """Distance [m] and heading [rad] of each detection: heading = bearing + pi/2, so pi/2 is
    straight ahead and 0 is on the robot's right (the dissertation's convention)."""
    x, y = detections.centres[:, 0], detections.centres[:, 1]
    distances = np.where(detections.found, np.hypot(x, y), np.inf)
    headings = np.where(detections.found, np.arctan2(y, x) + 0.5 * np.pi, 0.0)
    return ObstacleFeatures(distances, headings)
