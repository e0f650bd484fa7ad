"""Synchronous-drive kinematics and odometry against the closed forms of appendix B.1."""

import numpy as np
import pytest

from sim.robot.geometry import Geometry
from sim.robot.kinematics import KinematicsParams, integrate_pose, move, odometry_update

PARAMS = KinematicsParams()


def test_straight_line():
    pose = integrate_pose(np.array([1.0, 2.0, np.pi / 2]), v=0.3, w=0.0, dt=1 / 3)
    np.testing.assert_allclose(pose, [1.0, 2.1, np.pi / 2], atol=1e-12)


def test_turn_in_place():
    pose = integrate_pose(np.array([1.0, 2.0, 0.0]), v=0.0, w=1.0, dt=0.5)
    np.testing.assert_allclose(pose, [1.0, 2.0, 0.5], atol=1e-12)


def test_arc_is_a_circle_of_radius_v_over_w():
    # Quarter circle: v = 0.5, w = pi/2 for 1 s from the origin facing +x, radius 1/pi.
    pose = integrate_pose(np.zeros(3), v=0.5, w=np.pi / 2, dt=1.0)
    r = 0.5 / (np.pi / 2)
    np.testing.assert_allclose(pose, [r, r, np.pi / 2], atol=1e-12)


def test_arc_matches_fine_euler_integration():
    pose = np.array([0.3, -0.2, 0.4])
    fine = pose.copy()
    for _ in range(100000):
        fine = fine + 1e-5 * np.array([0.4 * np.cos(fine[2]), 0.4 * np.sin(fine[2]), -0.7])
    np.testing.assert_allclose(integrate_pose(pose, 0.4, -0.7, 1.0), fine, atol=1e-5)


def test_collision_stops_the_robot_before_the_wall():
    wall = Geometry(walls=[[[1.0, -5.0], [1.0, 5.0]]])
    pose = np.array([1.0 - PARAMS.radius - 0.05, 0.0, 0.0])
    motion = move(pose, v=0.4, w=0.0, geometry=wall, params=PARAMS)
    assert motion.collided
    assert motion.pose[0] <= 1.0 - PARAMS.radius
    free = move(np.array([0.0, 0.0, 0.0]), v=0.4, w=0.0, geometry=wall, params=PARAMS)
    assert not free.collided
    assert free.pose[0] == pytest.approx(0.4 / 3)


def test_collision_with_a_cylinder():
    cylinder = Geometry(circles=[[0.4, 0.0, 0.05]])
    motion = move(np.zeros(3), v=0.4, w=0.0, geometry=cylinder, params=PARAMS)
    assert motion.collided


def test_odometry_without_drift_follows_the_truth():
    old, new = np.array([0.0, 0.0, 0.3]), integrate_pose(np.array([0.0, 0.0, 0.3]), 0.3, 0.5, 1 / 3)
    odometry = odometry_update(old.copy(), old, new, PARAMS, np.random.default_rng(0))
    np.testing.assert_allclose(odometry, new, atol=1e-12)


def test_odometry_drift_accumulates_when_switched_on():
    drifting = KinematicsParams(odometry_drift=0.05)
    rng = np.random.default_rng(0)
    truth = odometry = np.zeros(3)
    for _ in range(200):
        new = integrate_pose(truth, 0.3, 0.2, 1 / 3)
        odometry = odometry_update(odometry, truth, new, drifting, rng)
        truth = new
    assert np.linalg.norm(odometry[:2] - truth[:2]) > 0.01


def test_bad_params_are_refused():
    with pytest.raises(ValueError, match="radius"):
        KinematicsParams(radius=0.0)
    with pytest.raises(ValueError, match="control_period"):
        KinematicsParams(control_period=-1.0)
