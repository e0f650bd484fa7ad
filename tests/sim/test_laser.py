"""Laser ranges in known geometry, against hand-computed distances (appendix B.2)."""

import numpy as np
import pytest

from sim.robot.geometry import Geometry, clearance, point_segment_distance
from sim.robot.laser import LaserParams, scan, true_ranges

PARAMS = LaserParams()


def beam_index(bearing_deg: float) -> int:
    """The beam closest to a bearing [deg] in the robot frame."""
    return int(np.argmin(np.abs(PARAMS.angles - np.deg2rad(bearing_deg))))


def test_beam_layout_is_180_beams_one_degree_apart_over_the_forward_half_plane():
    angles = PARAMS.angles
    assert len(angles) == 180
    np.testing.assert_allclose(np.diff(angles), np.deg2rad(1.0))
    assert np.rad2deg(angles[0]) == pytest.approx(-89.5)
    assert np.rad2deg(angles[-1]) == pytest.approx(89.5)


def test_facing_a_wall_at_one_metre():
    wall = Geometry(walls=[[[1.0, -10.0], [1.0, 10.0]]])
    ranges = true_ranges(np.array([0.0, 0.0, 0.0]), wall, PARAMS)
    # Every forward beam hits the infinite-looking wall at 1 / cos(bearing).
    np.testing.assert_allclose(
        ranges[np.abs(PARAMS.angles) < np.deg2rad(80)],
        1.0 / np.cos(PARAMS.angles[np.abs(PARAMS.angles) < np.deg2rad(80)]),
    )
    assert ranges[beam_index(0.5)] == pytest.approx(1.0 / np.cos(np.deg2rad(0.5)))


def test_wall_behind_the_robot_is_not_seen():
    wall = Geometry(walls=[[[-1.0, -10.0], [-1.0, 10.0]]])
    assert np.all(np.isinf(true_ranges(np.array([0.0, 0.0, 0.0]), wall, PARAMS)))


def test_pose_rotation_and_translation_move_the_scan():
    wall = Geometry(walls=[[[-10.0, 3.0], [10.0, 3.0]]])  # a wall along y = 3
    ranges = true_ranges(np.array([2.0, 1.0, np.pi / 2]), wall, PARAMS)  # facing +y from y = 1
    assert ranges[beam_index(0.5)] == pytest.approx(2.0 / np.cos(np.deg2rad(0.5)))


def test_corner_nearest_surface_wins():
    corner = Geometry(walls=[[[2.0, -5.0], [2.0, 5.0]], [[-5.0, 1.0], [5.0, 1.0]]])
    ranges = true_ranges(np.array([0.0, 0.0, 0.0]), corner, PARAMS)
    for bearing in (-60.5, -10.5, 10.5, 26.5, 45.5, 80.5):
        b = np.deg2rad(bearing)
        to_front = 2.0 / np.cos(b)
        to_side = 1.0 / np.sin(b) if b > 0 else np.inf
        assert ranges[beam_index(bearing)] == pytest.approx(min(to_front, to_side))


def test_nothing_in_range_reads_inf():
    far = Geometry(walls=[[[60.0, -100.0], [60.0, 100.0]]])
    assert np.all(np.isinf(true_ranges(np.zeros(3), far, PARAMS)))
    assert np.all(np.isinf(true_ranges(np.zeros(3), Geometry(), PARAMS)))


def test_circle_range_is_distance_to_its_near_surface():
    cylinder = Geometry(circles=[[1.5, 0.0, 0.05]])
    ranges = true_ranges(np.zeros(3), cylinder, PARAMS)
    # The beam at 0.5 degrees passes 1.5 * sin(0.5 deg) = 1.3 cm off the centre.
    b = np.deg2rad(0.5)
    off = 1.5 * np.sin(b)
    expected = 1.5 * np.cos(b) - np.sqrt(0.05**2 - off**2)
    assert ranges[beam_index(0.5)] == pytest.approx(expected)
    hits = np.isfinite(ranges)
    # A 10 cm cylinder at 1.5 m spans atan(0.05 / 1.5) = 1.9 degrees either side: 4 beams.
    assert hits.sum() == 4


def test_noise_is_gaussian_with_the_configured_sigma_and_seeded():
    wall = Geometry(walls=[[[1.0, -10.0], [1.0, 10.0]]])
    pose = np.zeros(3)
    exact = true_ranges(pose, wall, PARAMS)
    hit = np.isfinite(exact)
    errors = np.concatenate(
        [
            scan(pose, wall, PARAMS, np.random.default_rng(s)).ranges[hit] - exact[hit]
            for s in range(30)
        ]
    )
    assert abs(errors.mean()) < 0.002
    assert errors.std() == pytest.approx(0.02, rel=0.05)
    first = scan(pose, wall, PARAMS, np.random.default_rng(7)).ranges
    again = scan(pose, wall, PARAMS, np.random.default_rng(7)).ranges
    np.testing.assert_array_equal(first, again)


def test_scan_carries_ros_laserscan_fields():
    s = scan(
        np.zeros(3), Geometry(walls=[[[1.0, -1.0], [1.0, 1.0]]]), PARAMS, np.random.default_rng(0)
    )
    for name in (
        "angle_min",
        "angle_max",
        "angle_increment",
        "time_increment",
        "scan_time",
        "range_min",
        "range_max",
        "ranges",
        "intensities",
    ):
        assert hasattr(s, name)
    assert s.angle_max == pytest.approx(s.angle_min + 179 * s.angle_increment)
    points = s.points()
    assert points.shape == (int(np.isfinite(s.ranges).sum()), 2)
    np.testing.assert_allclose(points[:, 0], 1.0, atol=0.1)  # all contacts on the wall x = 1


def test_point_segment_distance_matches_hand_values():
    walls = np.array([[[0.0, 0.0], [2.0, 0.0]]])
    points = np.array([[1.0, 1.0], [3.0, 0.0], [-1.0, -1.0]])
    np.testing.assert_allclose(
        point_segment_distance(points, walls)[:, 0], [1.0, 1.0, np.sqrt(2.0)]
    )
    g = Geometry(walls=walls, circles=[[5.0, 0.0, 0.5]])
    assert clearance(np.array([4.0, 0.0]), g) == pytest.approx(0.5)


def test_bad_geometry_and_params_are_refused():
    with pytest.raises(ValueError, match="finite"):
        Geometry(walls=[[[0.0, np.nan], [1.0, 1.0]]])
    with pytest.raises(ValueError, match="radii"):
        Geometry(circles=[[0.0, 0.0, -1.0]])
    with pytest.raises(ValueError, match="noise_sigma"):
        LaserParams(noise_sigma=-0.1)
