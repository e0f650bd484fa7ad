"""Tests of the corridor and obstacle features (Smart 2002, appendix C; section 7.3)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from sim.robot.features import (
    CorridorFeatureParams,
    CorridorFeatures,
    ObstacleDetections,
    ObstacleDetectorParams,
    WallLine,
    candidate_walls,
    cylinder_centre,
    detect_obstacles,
    em_classify,
    extract_corridor_features,
    fit_line,
    hough_accumulate,
    obstacle_features,
    point_line_distances,
    side_wall_problem,
    suppress_peak,
)
from sim.robot.geometry import Geometry, point_segment_distance
from sim.robot.laser import LaserParams, LaserScan, scan, true_ranges
from sim.types import FloatArray

LENGTH, WIDTH = 10.0, 2.0  # [m] the test corridor runs along +x from x=0, y=0 (right) to y=W
LASER = LaserParams()
EXACT = replace(LASER, noise_sigma=0.0)
OBSTACLE_PARAMS = ObstacleDetectorParams()
RADIUS = 0.05  # [m] the cylinders of the obstacle task


# --- corridor helpers ---------------------------------------------------------------------------


def corridor_walls(length: float = LENGTH, width: float = WIDTH) -> FloatArray:
    """Right, left, end and near walls of the test corridor, shape (4, 2, 2)."""
    return np.array(
        [
            ((0, 0), (length, 0)),
            ((0, width), (length, width)),
            ((length, 0), (length, width)),
            ((0, 0), (0, width)),
        ],
        dtype=float,
    )


def corridor(length: float = LENGTH, width: float = WIDTH, drop: tuple[int, ...] = ()) -> Geometry:
    walls = corridor_walls(length, width)
    return Geometry(walls=np.delete(walls, list(drop), axis=0))


def beams_per_wall(pose: FloatArray, geometry: Geometry) -> np.ndarray:
    """Noise-free beams ending on each wall of the geometry, shape (n_walls,)."""
    ranges = true_ranges(pose, geometry, LASER)
    hit = np.isfinite(ranges)
    bearings = pose[2] + LASER.angles[hit]
    ends = pose[:2] + ranges[hit, None] * np.column_stack([np.cos(bearings), np.sin(bearings)])
    return np.sum(point_segment_distance(ends, geometry.walls) < 1e-6, axis=0)


def acceptance_poses(n: int, rng: np.random.Generator) -> list[FloatArray]:
    """Poses 0.3 m or more from the side walls, heading within 45 degrees of the axis, with
    at least 20 beams on each side wall (noise-free), rejecting the rest."""
    geometry, poses = corridor(), []
    while len(poses) < n:
        pose = np.array(
            [
                rng.uniform(0.5, LENGTH - 0.5),
                rng.uniform(0.3, WIDTH - 0.3),
                rng.uniform(-np.pi / 4, np.pi / 4),
            ]
        )
        if beams_per_wall(pose, geometry)[:2].min() >= 20:
            poses.append(pose)
    return poses


def angle_error(a: float, b: float) -> float:
    """|a - b| wrapped to [0, pi] [rad]."""
    return abs((a - b + np.pi) % (2 * np.pi) - np.pi)


def assert_not_found(features: CorridorFeatures, reason_part: str = "") -> None:
    assert not features.found
    assert reason_part in features.reason, features.reason
    assert features.reason
    numbers = features[2:8]
    assert all(value == 0.0 for value in numbers), numbers
    assert features.left_wall.n_points == 0 and features.right_wall.n_points == 0


# --- corridor: acceptance -------------------------------------------------------------------------


def test_corridor_features_meet_the_accuracy_targets_on_random_poses() -> None:
    rng = np.random.default_rng(2002)
    geometry = corridor()
    errors = []  # (position [m], angle [deg], end distance [m]) per pose
    for pose in acceptance_poses(200, rng):
        features = extract_corridor_features(scan(pose, geometry, LASER, rng))
        if not features.found:
            errors.append((np.inf, np.inf, np.inf))
            continue
        errors.append(
            (
                abs(features.position - (WIDTH - pose[1])),
                np.rad2deg(angle_error(features.angle, -pose[2])),
                abs(features.end_distance - (LENGTH - pose[0])),
            )
        )
    position, angle, end = np.array(errors).T
    assert np.mean(position <= 0.05) >= 0.95, np.percentile(position, [50, 95])
    assert np.mean(angle <= 2.0) >= 0.95, np.percentile(angle, [50, 95])
    assert np.mean(end <= 0.10) >= 0.95, np.percentile(end, [50, 95])


# --- corridor: geometry and conventions -----------------------------------------------------------


def test_noise_free_scan_gives_the_exact_features() -> None:
    x, y, heading = 3.0, 0.7, 0.2
    features = extract_corridor_features(
        scan(np.array([x, y, heading]), corridor(), EXACT, np.random.default_rng(0))
    )
    assert features.found, features.reason
    d = y - WIDTH / 2
    np.testing.assert_allclose(
        [features.position, features.angle, features.centre_offset, features.width],
        [WIDTH - y, -heading, d, WIDTH],
        atol=1e-6,
    )
    assert features.end_distance == pytest.approx(LENGTH - x, abs=1e-6)
    # section 7.3: psi = atan(20 / d), theta = psi + phi - pi/2
    psi = np.arctan2(20.0, d)
    assert features.bearing == pytest.approx(psi + features.angle - np.pi / 2, abs=1e-9)


@pytest.mark.parametrize("y", [0.4, 1.6])
def test_offset_and_bearing_signs_follow_the_left_wall(y: float) -> None:
    """Left of the centre line (y > W/2 when heading down +x) d > 0 and the target lies to
    the right, so theta < 0; the left wall is the one at y = W."""
    features = extract_corridor_features(
        scan(np.array([4.0, y, 0.0]), corridor(), EXACT, np.random.default_rng(0))
    )
    assert features.found, features.reason
    assert np.sign(features.centre_offset) == np.sign(y - WIDTH / 2)
    assert np.sign(features.bearing) == -np.sign(y - WIDTH / 2)
    assert features.left_wall.offset == pytest.approx(WIDTH - y, abs=1e-6)
    assert features.right_wall.offset == pytest.approx(y, abs=1e-6)
    assert np.sin(features.left_wall.normal_angle) > 0  # heading 0: the left wall is at +y


def test_slanted_heading_still_gives_the_distance_along_the_axis() -> None:
    rng = np.random.default_rng(1)
    pose = np.array([4.0, 1.2, np.deg2rad(40.0)])
    features = extract_corridor_features(scan(pose, corridor(), LASER, rng))
    assert features.found, features.reason
    assert features.end_distance == pytest.approx(LENGTH - pose[0], abs=0.05)


def test_end_wall_strongest_near_the_end_is_not_taken_for_a_side_wall() -> None:
    rng = np.random.default_rng(3)
    pose = np.array([LENGTH - 0.6, 1.1, 0.1])
    points = scan(pose, corridor(), LASER, rng)
    strongest = candidate_walls(points.points(), CorridorFeatureParams())[0]
    assert angle_error(strongest.normal_angle, -pose[2]) < np.deg2rad(5)  # it is the end wall
    features = extract_corridor_features(points)
    assert features.found, features.reason
    assert features.position == pytest.approx(WIDTH - pose[1], abs=0.05)
    assert features.end_distance == pytest.approx(0.6, abs=0.05)


def test_turned_near_the_end_the_distance_is_to_the_end_wall() -> None:
    """Turned 45 degrees near the end, the longest beam runs back along a side wall."""
    rng = np.random.default_rng(4)
    pose = np.array([LENGTH - 1.2, 1.65, -np.deg2rad(44.0)])
    features = extract_corridor_features(scan(pose, corridor(), LASER, rng))
    assert features.found, features.reason
    assert features.end_distance == pytest.approx(1.2, abs=0.05)


# --- corridor: says "not found" instead of guessing -----------------------------------------------


def test_empty_scan_is_not_a_corridor() -> None:
    empty = scan(np.zeros(3), Geometry(), LASER, np.random.default_rng(0))
    assert not np.any(empty.valid)
    assert_not_found(extract_corridor_features(empty), "fewer than 10 points")


@pytest.mark.parametrize("missing", [0, 1])
def test_corridor_with_one_side_wall_is_not_found(missing: int) -> None:
    rng = np.random.default_rng(5)
    geometry = corridor(drop=(missing,))
    for pose in ([2.0, 1.0, 0.0], [5.0, 0.6, 0.3], [8.5, 1.4, -0.2]):
        assert_not_found(extract_corridor_features(scan(np.array(pose), geometry, LASER, rng)))


def test_facing_a_wall_at_right_angles_in_the_open_is_not_a_corridor() -> None:
    wall = Geometry(walls=[((1.5, -6.0), (1.5, 6.0))])
    features = extract_corridor_features(scan(np.zeros(3), wall, LASER, np.random.default_rng(6)))
    assert_not_found(features, "one wall found")


def test_facing_the_far_wall_of_a_wide_room_is_not_a_corridor() -> None:
    room = Geometry(walls=[((-1, -5), (8, -5)), ((-1, 5), (8, 5)), ((8, -5), (8, 5))])
    features = extract_corridor_features(scan(np.zeros(3), room, LASER, np.random.default_rng(7)))
    assert_not_found(features, "corridor width")


def test_open_ended_corridor_has_no_end_wall() -> None:
    """80 m of corridor without an end wall: the beams down the axis exceed range_max."""
    geometry = corridor(length=80.0, drop=(2,))
    features = extract_corridor_features(
        scan(np.array([5.0, 1.0, 0.05]), geometry, LASER, np.random.default_rng(8))
    )
    assert_not_found(features, "no end wall")


def test_diverging_walls_disagree_in_slope() -> None:
    funnel = Geometry(walls=[((0, -1), (10, -3)), ((0, 1), (10, 3)), ((10, -3), (10, 3))])
    features = extract_corridor_features(
        scan(np.array([1.0, 0.0, 0.0]), funnel, LASER, np.random.default_rng(9))
    )
    assert_not_found(features, "slopes disagree")


def test_too_few_points_on_a_wall_is_not_found() -> None:
    params = CorridorFeatureParams(min_wall_points=100)
    points = scan(np.array([5.0, 1.0, 0.0]), corridor(), LASER, np.random.default_rng(10))
    assert extract_corridor_features(points).found
    assert_not_found(extract_corridor_features(points, params), "fewer than 100 points")


def wall(normal_deg: float, offset: float) -> WallLine:
    return WallLine(np.deg2rad(normal_deg), offset, np.zeros(2), np.zeros(2), 20, 0.01)


def test_side_wall_pairing_rules() -> None:
    params = CorridorFeatureParams()
    assert side_wall_problem(wall(90, 1.0), wall(-90, 1.0), params) == ""
    assert side_wall_problem(wall(95, 1.0), wall(-87, 1.0), params) == ""  # 8 degrees apart
    assert "slopes disagree" in side_wall_problem(wall(90, 1.0), wall(-70, 1.0), params)
    assert "same side" in side_wall_problem(wall(-90, 0.5), wall(-92, 1.5), params)
    assert "corridor width" in side_wall_problem(wall(0, 9.0), wall(180, 0.5), params)


# --- corridor: helpers ----------------------------------------------------------------------------


def test_hough_accumulate_puts_every_point_of_a_line_in_one_cell() -> None:
    points = np.column_stack([np.full(25, 2.0), np.linspace(-1.0, 1.0, 25)])  # the line x = 2
    angles = np.deg2rad(np.arange(0.0, 180.0, 3.0))
    votes = hough_accumulate(points, angles, 0.1, 3.0)
    assert votes.shape == (60, 61)
    assert votes.sum() == 25 * 60  # one vote per point per angle
    assert votes[0, round((2.0 + 3.0) / 0.1)] == 25
    assert votes.max() == 25


def test_fit_line_matches_lstsq() -> None:
    rng = np.random.default_rng(11)
    x = rng.uniform(-2, 3, 40)
    y = 0.8 + 0.3 * x + rng.normal(0, 0.02, 40)
    # with the normal at +90 degrees the rotated frame is (u, v) = (-x, y): a y-on-x regression
    (intercept, slope), *_ = np.linalg.lstsq(np.column_stack([np.ones(40), x]), y, rcond=None)
    normal_angle, offset = fit_line(np.column_stack([x, y]), np.pi / 2)
    normal = np.array([-slope, 1.0]) / np.hypot(1.0, slope)
    assert normal_angle == pytest.approx(np.arctan2(normal[1], normal[0]), abs=1e-12)
    assert offset == pytest.approx(intercept / np.hypot(1.0, slope), abs=1e-12)


@pytest.mark.parametrize("guess_deg", [-4.0, 0.0, 2.5])
def test_fit_line_handles_vertical_lines(guess_deg: float) -> None:
    points = np.column_stack([np.full(20, -3.0), np.linspace(-2.0, 2.0, 20)])  # x = -3
    normal_angle, offset = fit_line(points, np.deg2rad(guess_deg))
    assert offset == pytest.approx(3.0, abs=1e-12)
    assert angle_error(normal_angle, np.pi) < 1e-12  # normal points from the robot to the line


def test_point_line_distances_are_signed() -> None:
    points = np.array([[0.0, 0.0], [1.0, 1.0], [3.0, -2.0]])
    np.testing.assert_allclose(point_line_distances(points, 0.0, 2.0), [-2.0, -1.0, 1.0])


def test_suppress_peak_mirrors_offsets_across_the_angle_wrap() -> None:
    votes = np.ones((4, 9), dtype=int)
    suppress_peak(votes, 0, 6)
    assert np.all(votes[0, 4:] == 0) and np.all(votes[1, 4:] == 0)
    assert np.all(votes[3, 0:5] == 0) and np.all(votes[3, 5:] == 1)  # rho -> -rho at a - pi
    assert np.all(votes[2] == 1)


@pytest.mark.parametrize(
    "field, value",
    [
        ("hough_angle_step", 0.0),
        ("inlier_distance", -0.3),
        ("min_wall_points", 1),
        ("max_candidates", 1),
        ("parallel_tolerance", 2.0),
        ("min_width", 6.0),
    ],
)
def test_corridor_params_reject_bad_values(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        CorridorFeatureParams(**{field: value})


def test_corridor_features_reject_a_2d_ranges_array() -> None:
    good = scan(np.array([3.0, 1.0, 0.0]), corridor(), LASER, np.random.default_rng(0))
    bad = LaserScan(**{**good.__dict__, "ranges": good.ranges.reshape(2, -1)})
    with pytest.raises(ValueError, match="1-D"):
        extract_corridor_features(bad)


# --- obstacles ------------------------------------------------------------------------------------


def robot_frame_scan(geometry: Geometry, rng: np.random.Generator) -> FloatArray:
    """Contact points (n, 2) from the robot at the world origin, heading +x."""
    return scan(np.zeros(3), geometry, LASER, rng).points()


def test_lone_cylinder_centre_within_3_cm() -> None:
    rng = np.random.default_rng(2002)
    errors = []  # [m] over scans where 5 or more beams hit the cylinder
    for _ in range(500):
        distance, bearing = rng.uniform(0.5, 2.5), rng.uniform(-np.pi / 3, np.pi / 3)
        centre = distance * np.array([np.cos(bearing), np.sin(bearing)])
        geometry = Geometry(circles=[[*centre, RADIUS]])
        if np.isfinite(true_ranges(np.zeros(3), geometry, LASER)).sum() < 5:
            continue
        found = detect_obstacles(robot_frame_scan(geometry, rng), 1, OBSTACLE_PARAMS, rng)
        errors.append(np.linalg.norm(found.centres[0] - centre) if found.found[0] else np.inf)
    assert len(errors) >= 100
    assert np.mean(np.array(errors) <= 0.03) >= 0.95, np.percentile(errors, [50, 95])


def test_two_separated_cylinders_are_both_found_nearest_first() -> None:
    rng = np.random.default_rng(12)
    centres = np.array([[1.4, -0.5], [0.9, 0.4]])
    geometry = Geometry(circles=np.column_stack([centres, [RADIUS, RADIUS]]))
    for _ in range(20):
        found = detect_obstacles(robot_frame_scan(geometry, rng), 3, OBSTACLE_PARAMS, rng)
        np.testing.assert_array_equal(found.found, [True, True, False])
        np.testing.assert_allclose(found.centres[:2], centres[::-1], atol=0.03)
        assert np.all(found.counts[:2] > 2) and found.counts[2] == 0
        np.testing.assert_array_equal(found.centres[2], [0.0, 0.0])


def test_nothing_in_range_finds_nothing() -> None:
    rng = np.random.default_rng(13)
    points = robot_frame_scan(Geometry(), rng)
    assert points.shape == (0, 2)
    found = detect_obstacles(points, 2, OBSTACLE_PARAMS, rng)
    assert found.centres.shape == (2, 2) and found.counts.shape == (2,)
    assert not np.any(found.found) and np.all(found.counts == 0) and found.n_background == 0
    distances, headings = obstacle_features(found)
    assert np.all(np.isinf(distances)) and np.all(headings == 0.0)


def test_cylinder_hit_by_two_beams_or_fewer_is_not_reported() -> None:
    rng = np.random.default_rng(14)
    geometry = Geometry(circles=[[3.2, 0.4, RADIUS]])
    assert 1 <= np.isfinite(true_ranges(np.zeros(3), geometry, LASER)).sum() <= 2
    for _ in range(20):
        found = detect_obstacles(robot_frame_scan(geometry, rng), 2, OBSTACLE_PARAMS, rng)
        assert not np.any(found.found)


@pytest.mark.parametrize("segment", [((1.5, -1.0), (1.5, 1.0)), ((0.5, -1.0), (3.0, 0.6))])
def test_a_wall_segment_is_not_an_obstacle(segment: tuple) -> None:
    rng = np.random.default_rng(15)
    geometry = Geometry(walls=[segment])
    for _ in range(10):
        found = detect_obstacles(robot_frame_scan(geometry, rng), 2, OBSTACLE_PARAMS, rng)
        assert not np.any(found.found), found


def test_cylinder_between_walls_is_found_and_the_walls_are_not() -> None:
    rng = np.random.default_rng(16)
    walls = [((0, -1), (6, -1)), ((0, 1), (6, 1)), ((6, -1), (6, 1))]
    geometry = Geometry(walls=walls, circles=[[1.2, 0.3, RADIUS]])
    for _ in range(10):
        found = detect_obstacles(robot_frame_scan(geometry, rng), 2, OBSTACLE_PARAMS, rng)
        np.testing.assert_array_equal(found.found, [True, False])
        np.testing.assert_allclose(found.centres[0], [1.2, 0.3], atol=0.03)


def test_em_reassigns_to_the_nearest_centre_and_leaves_stragglers_in_the_background() -> None:
    a = np.array([[1.0, 0.0], [1.02, 0.01], [0.99, -0.02]])
    b = np.array([[0.0, 1.0], [0.01, 1.03], [-0.02, 0.98]])
    straggler = np.array([[1.0, 0.6]])  # 0.6 m from a's centre
    points = np.vstack([a, b, straggler])
    wide = replace(OBSTACLE_PARAMS, background_distance=1.0)
    # mixed start: each class holds points of both clusters; arg max would swap them
    start = np.array([1, 1, 2, 2, 2, 1, 1])
    np.testing.assert_array_equal(em_classify(points, start, 2, wide), [1, 1, 1, 2, 2, 2, 1])
    narrow = replace(OBSTACLE_PARAMS, background_distance=0.2)
    np.testing.assert_array_equal(em_classify(points, start, 2, narrow), [0] * 7)
    tidy = np.array([1, 1, 1, 2, 2, 2, 1])
    np.testing.assert_array_equal(em_classify(points, tidy, 2, narrow), [1, 1, 1, 2, 2, 2, 0])


def test_cylinder_centre_correction_is_exact_for_parallel_beams() -> None:
    lateral = np.linspace(-RADIUS, RADIUS, 20001)
    depth = np.sqrt(RADIUS**2 - lateral**2)  # contact points on the arc facing the robot
    centre = np.array([30.0, 0.0])
    arc = centre + np.column_stack([-depth, lateral])
    np.testing.assert_allclose(cylinder_centre(arc.mean(axis=0), RADIUS), centre, atol=1e-5)


def test_obstacle_features_use_the_dissertation_heading_convention() -> None:
    detections = ObstacleDetections(
        centres=np.array([[1.0, 0.0], [0.0, -2.0], [0.0, 0.0]]),
        counts=np.array([5, 4, 0]),
        found=np.array([True, True, False]),
        n_background=0,
    )
    distances, headings = obstacle_features(detections)
    np.testing.assert_allclose(distances[:2], [1.0, 2.0])
    np.testing.assert_allclose(headings[:2], [np.pi / 2, 0.0], atol=1e-12)  # ahead, right
    assert distances[2] == np.inf and headings[2] == 0.0


def test_detection_is_reproducible_with_the_same_generator_seed() -> None:
    geometry = Geometry(walls=[((2, -1), (2, 1))], circles=[[1.0, 0.3, RADIUS]])
    points = robot_frame_scan(geometry, np.random.default_rng(17))
    first = detect_obstacles(points, 2, OBSTACLE_PARAMS, np.random.default_rng(5))
    second = detect_obstacles(points, 2, OBSTACLE_PARAMS, np.random.default_rng(5))
    for x, y in zip(first, second, strict=True):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize(
    "points, k, match",
    [
        (np.zeros((5, 3)), 1, "shape"),
        (np.array([[np.nan, 1.0]]), 1, "finite"),
        (np.zeros((5, 2)), -1, "max_obstacles"),
        (np.zeros((5, 2)), 1.5, "max_obstacles"),
    ],
)
def test_detect_obstacles_rejects_bad_input(points: FloatArray, k: float, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        detect_obstacles(points, k, OBSTACLE_PARAMS, np.random.default_rng(0))


@pytest.mark.parametrize(
    "field, value", [("background_distance", 0.0), ("min_points", 0), ("n_restarts", 0)]
)
def test_obstacle_params_reject_bad_values(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        ObstacleDetectorParams(**{field: value})
