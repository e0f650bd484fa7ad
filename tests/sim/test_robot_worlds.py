"""The corridor and obstacle worlds (sections 7.3, 7.4): API, rules and hand-checked moves."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sim  # noqa: F401  (registers the ids)
from sim.corridor import CorridorEnv, speed_for_wall_distance
from sim.obstacles import ObstaclesEnv, heading_convention
from sim.robot.laser import LaserParams


@pytest.mark.parametrize(
    ("env_id", "kwargs"),
    [
        ("jaql/Corridor-v0", {}),
        ("jaql/Obstacles-v0", {"n_obstacles": 0}),
        ("jaql/Obstacles-v0", {"n_obstacles": 1}),
        ("jaql/Obstacles-v0", {"n_obstacles": 2}),
    ],
)
def test_registered_worlds_pass_the_gymnasium_checker(env_id, kwargs):
    env = gym.make(env_id, **kwargs)
    check_env(env.unwrapped, skip_render_check=True)
    space = env.observation_space
    assert np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high))
    assert np.all(np.isfinite(env.action_space.low)) and np.all(np.isfinite(env.action_space.high))


@pytest.mark.parametrize(
    ("distance", "speed"),
    [
        (0.0, 0.0),
        (0.29, 0.0),
        (0.3, 0.1),
        (0.49, 0.1),
        (0.5, 0.2),
        (0.7, 0.3),
        (0.9, 0.4),
        (5.0, 0.4),
    ],
)
def test_speed_table_of_section_7_3(distance, speed):
    assert speed_for_wall_distance(distance) == speed


def test_corridor_step_moves_at_the_table_speed_with_the_commanded_turn():
    env = CorridorEnv()
    env.reset(seed=0, options={"pose": [2.0, 1.0, 0.0]})  # centre: nearest wall 1 m away
    nearest = float(np.min(env.last_scan.ranges))
    _, reward, terminated, truncated, info = env.step([0.0])
    assert info["speed"] == speed_for_wall_distance(nearest) == 0.4
    np.testing.assert_allclose(env.pose, [2.0 + 0.4 / 3, 1.0, 0.0], atol=1e-12)
    assert (reward, terminated, truncated) == (0.0, False, False)
    env.step([1.0])  # one third of a second at 1 rad/s
    assert env.pose[2] == pytest.approx(1.0 / 3)


def test_corridor_goal_region_pays_ten_and_ends_the_run():
    env = CorridorEnv()
    env.reset(seed=0, options={"pose": [env.goal_x - 0.05, 1.0, 0.0]})
    _, reward, terminated, _, info = env.step([0.0])
    assert (reward, terminated, info["reached_goal"]) == (10.0, True, True)


def test_corridor_speed_rule_stops_the_robot_before_a_side_wall():
    # Heading 60 degrees into the right wall at full speed: the table slows it, then stops it
    # at under 0.3 m, so the body (radius 0.26 m) never touches the wall.
    env = CorridorEnv(laser=LaserParams(noise_sigma=0.0))
    env.reset(seed=0, options={"pose": [3.0, 1.0, -np.pi / 3]})
    speeds = []
    for _ in range(30):
        _, _, terminated, _, info = env.step([0.0])
        speeds.append(info["speed"])
        assert not info["collision"] and not terminated
    assert speeds[0] == 0.4 and speeds[-1] == 0.0
    assert env.pose[1] > env.params.kinematics.radius


def test_corridor_step_cap_truncates():
    env = CorridorEnv(max_steps=3)
    env.reset(seed=0, options={"pose": [1.0, 1.0, 0.0]})
    flags = [env.step([0.0])[3] for _ in range(3)]
    assert flags == [False, False, True]


def test_corridor_observation_comes_from_the_scan_and_is_seeded():
    env = CorridorEnv()
    first, _ = env.reset(seed=3)
    again, _ = env.reset(seed=3)
    np.testing.assert_array_equal(first, again)
    obs, info = env.reset(seed=1, options={"pose": [2.0, 0.7, 0.1]})
    assert info["features_found"]
    assert obs[0] == pytest.approx(8.0, abs=0.1)  # distance to the end along the axis
    assert obs[1] == pytest.approx(1.3, abs=0.05)  # from the left-hand wall (y = 2)


def test_corridor_says_when_it_cannot_see_the_corridor():
    env = CorridorEnv()
    # Facing a side wall: one wall fills the scan, there is no pair of side walls to fit.
    # (Facing the near end would look exactly like facing the far end: a scan cannot tell.)
    obs, info = env.reset(seed=0, options={"pose": [5.0, 1.0, np.pi / 2]})
    assert not info["features_found"] and info["features_reason"]
    np.testing.assert_array_equal(obs, np.zeros(3))
    assert env.observation_space.contains(obs)


@pytest.mark.parametrize("bad", [[np.nan], [np.inf], [-np.inf]])
@pytest.mark.parametrize("make", [CorridorEnv, lambda: ObstaclesEnv(n_obstacles=1)])
def test_non_finite_actions_raise(make, bad):
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="not finite"):
        env.step(bad)


def test_out_of_bounds_actions_are_clipped():
    wide, clipped = CorridorEnv(), CorridorEnv()
    wide.reset(seed=0, options={"pose": [2.0, 1.0, 0.0]})
    clipped.reset(seed=0, options={"pose": [2.0, 1.0, 0.0]})
    wide.step([7.0])
    clipped.step([1.0])
    np.testing.assert_array_equal(wide.pose, clipped.pose)


@pytest.mark.parametrize(
    "options",
    [
        {"pose": [1.0, 1.0]},
        {"pose": [np.nan, 1.0, 0.0]},
        {"pose": [1.0, 0.1, 0.0]},
        {"spot": 1},
        {"evaluation": 9},
    ],
)
def test_bad_corridor_reset_options_raise(options):
    with pytest.raises(ValueError):
        CorridorEnv().reset(seed=0, options=options)


def test_bad_parameters_raise():
    with pytest.raises(ValueError, match="width"):
        CorridorEnv(width=0.2)
    with pytest.raises(ValueError, match="n_obstacles"):
        ObstaclesEnv(n_obstacles=3)


def test_heading_convention_is_ninety_degrees_straight_ahead():
    np.testing.assert_allclose(
        heading_convention(np.array([0.0, -np.pi / 2, np.pi / 2, np.pi - 1e-9])),
        [np.pi / 2, 0.0, np.pi, 1.5 * np.pi - 1e-9],
    )


def test_goal_features_from_odometry():
    env = ObstaclesEnv(n_obstacles=0)
    obs, _ = env.reset(seed=0, options={"pose": [-2.0, 0.0, 0.0], "goal": [0.0, 0.0]})
    np.testing.assert_allclose(obs, [2.0, np.pi / 2])
    obs, _ = env.reset(seed=0, options={"pose": [0.0, -1.5, 0.0], "goal": [0.0, 0.0]})
    np.testing.assert_allclose(obs, [1.5, np.pi])  # goal on the left


def test_homing_reaches_the_goal_and_pays_one():
    env = ObstaclesEnv(n_obstacles=0)
    env.reset(seed=0, options={"pose": [-0.22, 0.0, 0.0], "goal": [0.0, 0.0]})
    _, reward, terminated, _, info = env.step([0.0])  # 3.3 cm closer: inside 20 cm
    assert (reward, terminated, info["reached_goal"]) == (1.0, True, True)


def test_obstacle_too_close_costs_one_and_ends_the_run():
    env = ObstaclesEnv(n_obstacles=1, laser=LaserParams(noise_sigma=0.0))
    env.reset(
        seed=0, options={"pose": [0.0, 0.0, 0.0], "goal": [3.0, 0.0], "obstacles": [[0.45, 0.0]]}
    )
    # The cylinder's surface is 0.40 m ahead: clearance 0.40 - 0.26 = 0.14; 3.3 cm later 0.107,
    # then 0.073 < 0.1.
    rewards = [env.step([0.0])[1] for _ in range(2)]
    assert rewards == [0.0, -1.0]


def test_wandering_off_truncates():
    env = ObstaclesEnv(n_obstacles=0, give_up_distance=2.1, start_distance=(2.0, 2.09))
    env.reset(seed=0, options={"pose": [-2.08, 0.0, np.pi], "goal": [0.0, 0.0]})
    _, _, terminated, truncated, info = env.step([0.0])
    assert (terminated, truncated, info["lost"]) == (False, True, True)


def test_obstacle_features_see_a_cylinder_ahead():
    env = ObstaclesEnv(n_obstacles=1)
    obs, info = env.reset(
        seed=0, options={"pose": [0.0, 0.0, 0.0], "goal": [3.0, 0.0], "obstacles": [[1.0, 0.0]]}
    )
    assert info["obstacles_detected"].tolist() == [True]
    assert obs[2] == pytest.approx(1.0, abs=0.03)
    assert obs[3] == pytest.approx(np.pi / 2, abs=0.03)


def test_undetected_obstacle_slot_holds_the_documented_sentinel():
    env = ObstaclesEnv(n_obstacles=1)
    obs, info = env.reset(
        seed=0, options={"pose": [0.0, 0.0, 0.0], "goal": [3.0, 0.0], "obstacles": [[-1.0, 0.0]]}
    )  # behind the robot
    assert info["obstacles_detected"].tolist() == [False]
    np.testing.assert_allclose(obs[2:], [env.params.detection_range, np.pi / 2])


@pytest.mark.parametrize(
    "options",
    [
        {"obstacles": []},
        {"obstacles": [[0.0, np.nan]]},
        {"goal": [1.0]},
        {"evaluation": 2, "goal": [0.0, 0.0]},
        {"color": "red"},
    ],
)
def test_bad_obstacle_reset_options_raise(options):
    with pytest.raises(ValueError):
        ObstaclesEnv(n_obstacles=1).reset(seed=0, options=options)


def test_evaluation_setups_are_fixed_and_free():
    for n in (0, 1, 2):
        env = ObstaclesEnv(n_obstacles=n)
        for i in range(10):
            _a, _ = env.reset(seed=i, options={"evaluation": i})
            pose_a = env.pose.copy()
            env.reset(seed=100 + i, options={"evaluation": i})
            np.testing.assert_array_equal(pose_a, env.pose)
            assert len(env.geometry.circles) == n
    corridor = CorridorEnv()
    for i in range(5):
        corridor.reset(seed=0, options={"evaluation": i})
        np.testing.assert_allclose(corridor.pose, corridor.evaluation_pose(i), atol=1e-12)
