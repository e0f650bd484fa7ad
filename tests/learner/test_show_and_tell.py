"""Show-and-tell (5.5.3) against noise-free scans, corridor geometry and hand-computed steps."""

from __future__ import annotations

import numpy as np
import pytest

from learner.hedger import Hedger, HedgerParams
from learner.jaql import JaqlAgent
from learner.show_and_tell import (
    DEFAULT_STATE_SPREAD_FRACTION,
    MarkedReward,
    mark_observations,
)
from sim.corridor import CorridorEnv
from sim.line_car import LineCarEnv
from sim.mountain_car import MountainCarEnv
from sim.obstacles import ObstaclesEnv
from sim.robot.laser import LaserParams

LENGTH, WIDTH = 10.0, 2.0  # the default corridor [m]
POSE = np.array([5.0, 1.2, 0.1])  # mid-corridor, 0.2 m right of the centre, turned left
TARGET = 20.0  # [m] the bearing's target down the centre line (7.3)
NOISE_TOLERANCE = 0.03  # [m, m, rad] a view's features vs the noise-free ones (sigma 0.02 m)


def noise_free_corridor() -> CorridorEnv:
    return CorridorEnv(laser=LaserParams(noise_sigma=0.0))


def geometric_features(pose: np.ndarray) -> np.ndarray:
    """Observation of a pose from the corridor's geometry: end distance L - x, position from
    the left wall W - y, bearing -theta - atan2(y - W/2, 20) (section 7.3)."""
    x, y, theta = pose
    return np.array([LENGTH - x, WIDTH - y, -theta - np.arctan2(y - WIDTH / 2, TARGET)])


def pose_from_features(features: np.ndarray) -> np.ndarray:
    """The inverse of geometric_features, row-wise: (n, 3) observations -> (n, 3) poses."""
    x = LENGTH - features[:, 0]
    y = WIDTH - features[:, 1]
    theta = -features[:, 2] - np.arctan2(y - WIDTH / 2, TARGET)
    return np.column_stack([x, y, theta])


# ---- views of a robot pose -----------------------------------------------------------------
def test_the_noise_free_pipeline_matches_the_corridor_geometry():
    views = mark_observations(noise_free_corridor, POSE, n_views=3, rng=0)
    assert views.shape == (3, 3)
    assert np.all(views == views[0])  # no noise: every scan sees the same
    np.testing.assert_allclose(views[0], geometric_features(POSE), atol=0.01)


def test_views_of_one_pose_differ_by_the_laser_noise_only():
    clean = mark_observations(noise_free_corridor, POSE, n_views=1, rng=0)[0]
    views = mark_observations(CorridorEnv, POSE, n_views=5, rng=0)
    assert views.shape == (5, 3)
    assert len({tuple(row) for row in views}) == 5  # each scan has its own noise
    assert np.abs(views - clean).max() < NOISE_TOLERANCE
    again = mark_observations(CorridorEnv, POSE, n_views=5, rng=0)
    np.testing.assert_array_equal(again, views)  # a fixed seed gives the same views


def test_nearby_views_differ_more_but_stay_within_the_spread():
    spread = np.array([0.3, 0.2, 0.15])
    views = mark_observations(CorridorEnv, POSE, n_views=4, nearby=8, spread=spread, rng=1)
    assert views.shape == (12, 3)
    clean = geometric_features(POSE)
    exact, nearby = np.abs(views[:4] - clean), np.abs(views[4:] - clean)
    assert exact.max() < NOISE_TOLERANCE
    assert nearby.max(axis=1).min() > exact.max()  # every nearby view is farther off
    # each nearby view is what the geometry gives at some pose inside the jitter box
    offsets = np.abs(pose_from_features(views[4:]) - POSE)
    assert np.all(offsets <= spread + NOISE_TOLERANCE)


def test_nearby_poses_in_a_wall_are_drawn_again():
    near_wall = [5.0, 0.3, 0.0]  # 4 cm from touching the right wall
    views = mark_observations(CorridorEnv, near_wall, n_views=1, nearby=6, rng=2)
    assert views.shape == (7, 3)
    y = WIDTH - views[:, 1]  # of each view's pose, from the position feature
    assert np.all(y >= 0.26 - NOISE_TOLERANCE)  # the robot's radius: no view in the wall


def test_obstacle_views_keep_the_given_layout():
    layout = {"goal": [0.0, 0.0], "obstacles": [[-1.2, 0.05]]}
    views = mark_observations(
        lambda: ObstaclesEnv(n_obstacles=1), [-2.0, 0.0, 0.0], n_views=3, rng=0, options=layout
    )
    # goal 2 m dead ahead (pi/2 in 7.4's convention), from odometry: exact in every view
    np.testing.assert_allclose(views[:, :2], [[2.0, np.pi / 2]] * 3)
    # the obstacle's centre is 0.8 m ahead; its near surface, seen by the laser, 0.75 m
    np.testing.assert_allclose(views[:, 2], 0.8, atol=0.06)
    assert len(set(views[:, 2])) == 3


# ---- car worlds ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("make_env", "state"), [(MountainCarEnv, [-0.5, 0.01]), (LineCarEnv, [0.3, -0.2])]
)
def test_a_car_world_observes_the_state_itself(make_env, state):
    views = mark_observations(make_env, state, n_views=3, nearby=5, rng=0)
    assert views.shape == (8, 2)
    np.testing.assert_array_equal(views[:3], [state] * 3)
    box = make_env().observation_space
    half_width = DEFAULT_STATE_SPREAD_FRACTION * (box.high - box.low)
    offsets = np.abs(views[3:] - state)
    assert np.all(offsets <= half_width) and np.all(offsets.max(axis=1) > 0)


def test_nearby_car_states_outside_the_box_are_drawn_again():
    edge = [0.5, 0.07]  # mountain-car's corner: most jittered states leave the box
    views = mark_observations(MountainCarEnv, edge, n_views=1, nearby=5, rng=3)
    assert len(views) == 6
    assert np.all(views[:, 0] <= 0.5) and np.all(views[:, 1] <= 0.07)


# ---- into the learner ------------------------------------------------------------------------
def test_show_and_tell_stores_every_view_with_its_actions_and_widens_the_rewards():
    env = CorridorEnv()
    box, actions = env.observation_space, env.action_space
    hedger = Hedger(box.low, box.high, actions.low, actions.high, HedgerParams())
    hedger.observe_reward(0.0)
    agent = JaqlAgent(hedger, actions.low, actions.high, np.random.default_rng(0))
    views = mark_observations(CorridorEnv, [9.3, 1.0, 0.0], n_views=4, rng=0)
    added = agent.show_and_tell(views, reward=25.0, actions_per_mark=6)
    assert added == len(hedger) == 4 * 6
    np.testing.assert_array_equal(hedger.values[: len(hedger)], 25.0)
    assert hedger.reward_range == (0.0, 25.0)
    stored = hedger.tree.points * hedger.span + hedger.low  # unscaled (state, action) rows
    np.testing.assert_allclose(stored[:, :3], np.repeat(views, 6, axis=0), atol=1e-12)
    assert np.all(np.abs(stored[:, 3]) <= 1.0) and len(set(stored[:, 3])) == 24


# ---- marks in the reward function --------------------------------------------------------------
def test_a_line_car_mark_adds_its_reward_inside_and_not_outside():
    # from (p, v) = (0.5, 0): v' = 0 + 1 * 0.05, p' = 0.5 + 0.05 * 0.05; r = -(0.25 + 1) * 0.05
    arrival, world_reward = [0.5025, 0.05], -0.0625
    env = MarkedReward(LineCarEnv(), [(arrival, -2.0, 0.01), ([0.6, 0.05], 5.0, 0.01)])
    env.reset(options={"state": [0.5, 0.0]})
    _, reward, terminated, truncated, info = env.step([1.0])
    assert reward == pytest.approx(world_reward - 2.0)
    assert info["marks_hit"] == [0] and info["mark_reward"] == -2.0
    assert not terminated and not truncated  # a bad mark never ends the episode


def test_a_positive_mark_ends_the_episode_unless_told_not_to():
    arrival = [0.5025, 0.05]  # as above
    for end, expected in ((True, True), (False, False)):
        env = MarkedReward(LineCarEnv(), [(arrival, 3.0, [0.001, 0.001])], end_at_positive=end)
        env.reset(options={"state": [0.5, 0.0]})
        _, reward, terminated, _, info = env.step([1.0])
        assert reward == pytest.approx(-0.0625 + 3.0)
        assert terminated is expected and info["ended_at_mark"] is expected


def test_a_mountain_car_mark_is_checked_where_the_step_arrives():
    # v' = 0 + 0.001 * 1 - 0.0025 cos(3 * -0.5), x' = -0.5 + v'
    v = 0.001 - 0.0025 * np.cos(-1.5)
    arrival, start = [-0.5 + v, v], [-0.5, 0.0]
    radius = [0.0005, 0.0005]  # [m, m/step]: tighter than one step's travel
    env = MarkedReward(MountainCarEnv(), [(start, 1.0, radius), (arrival, -1.0, radius)])
    env.reset(options={"state": start})
    _, reward, terminated, _, info = env.step([1.0])
    assert info["marks_hit"] == [1] and reward == -1.0 and not terminated


def test_a_robot_mark_is_a_disc_on_the_floor_unless_the_heading_is_bounded():
    # at (5, 1, 0) the side walls are 1 m away: 0.4 m/s for 1/3 s, straight on (action 0)
    arrival = np.array([5.0 + 0.4 / 3, 1.0, 0.0])
    marks = [
        ([*arrival[:2], np.pi], 1.0, 0.05),  # facing back, but a disc ignores the heading
        ([*arrival[:2], 2 * np.pi - 0.01], 2.0, [0.05, 0.05, 0.1]),  # heading wraps round
        ([*arrival[:2], np.pi], 4.0, [0.05, 0.05, 0.1]),  # the heading is 180 degrees off
        ([arrival[0] + 0.06, arrival[1], 0.0], 8.0, 0.05),  # 6 cm ahead of the arrival
    ]
    env = MarkedReward(CorridorEnv(), marks, end_at_positive=False)
    env.reset(seed=0, options={"pose": [5.0, 1.0, 0.0]})
    _, reward, _, _, info = env.step([0.0])
    np.testing.assert_allclose(info["pose"], arrival, atol=1e-12)
    assert info["marks_hit"] == [0, 1] and reward == 3.0


def test_marks_are_kept_as_place_reward_radius():
    env = MarkedReward(LineCarEnv(), [([0.1, 0.2], 1.5, 0.3)])
    ((place, reward, radius),) = env.marks
    np.testing.assert_array_equal(place, [0.1, 0.2])
    assert reward == 1.5 and radius.tolist() == [0.3, 0.3]
    robot = MarkedReward(CorridorEnv(), [([5.0, 1.0, 0.0], 1.0, 0.3)])
    assert robot.marks[0].radius.tolist() == [0.3, 0.3, np.inf]


# ---- refusals ------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("place", "shown", "fix"),
    [
        ([5.0, 1.0], "[5.0, 1.0]", "has 3: x [m], y [m], theta [rad]"),
        ([5.0, np.nan, 0.0], "[5.0, nan, 0.0]", "give 3 finite numbers"),
        ("here", "'here'", "give x [m], y [m], theta [rad]"),
        ([5.0, 0.05, 0.0], "[5.0, 0.05, 0.0]", "into a wall or obstacle"),
        ([-5.0, 1.0, 0.0], "[-5.0, 1.0, 0.0]", "outside the world: x must lie in [0, 10] m"),
        ([5.0, 2.5, 0.0], "[5.0, 2.5, 0.0]", "y in [0, 2] m, inside the walls"),
        ([5.0, 1.0, np.pi / 2], "[5.0, 1.0, 1.57", "mark another pose"),  # facing a side wall
    ],
)
def test_bad_robot_places_are_refused_with_the_value_and_the_fix(place, shown, fix):
    with pytest.raises(ValueError) as error:
        mark_observations(CorridorEnv, place, n_views=2, rng=0)
    assert shown in str(error.value) and fix in str(error.value)


def test_a_pose_beyond_the_obstacle_world_give_up_distance_is_refused():
    layout = {"goal": [0.0, 0.0], "obstacles": []}
    with pytest.raises(ValueError, match=r"\[-6\.0, 0\.0, 0\.0\].*give-up distance of 4\.5 m"):
        mark_observations(lambda: ObstaclesEnv(n_obstacles=0), [-6, 0, 0], options=layout)


@pytest.mark.parametrize(
    ("arguments", "words"),
    [
        ({"n_views": 0}, "n_views must be an int >= 1"),
        ({"n_views": True}, "n_views must be an int"),
        ({"nearby": -1}, "nearby must be an int >= 0"),
        ({"nearby": 2, "spread": [0.1, 0.1]}, "spread"),
        ({"nearby": 2, "spread": [0.1, -0.1, 0.1]}, ">= 0"),
        ({"options": {"pose": [1, 1, 0]}}, "not as reset option"),
    ],
)
def test_bad_view_settings_are_refused(arguments, words):
    with pytest.raises(ValueError) as error:
        mark_observations(CorridorEnv, POSE, **arguments)
    assert words in str(error.value)


def test_a_car_state_outside_the_box_is_refused():
    with pytest.raises(ValueError, match="outside the state bounds"):
        mark_observations(MountainCarEnv, [0.7, 0.0])


@pytest.mark.parametrize(
    ("mark", "words"),
    [
        (([0.1], 1.0, 0.1), "has 1 numbers"),
        (([0.1, 0.2], float("nan"), 0.1), "finite number"),
        (([0.1, 0.2], "a lot", 0.1), "finite number"),
        (([0.1, 0.2], 1.0, 0.0), "each > 0"),
        (([0.1, 0.2], 1.0, [0.1, np.nan]), "each > 0"),
        (([0.1, 0.2], 1.0, [0.1, 0.1, 0.1]), "one number or 2"),
        (([0.1, 0.2], 1.0, np.inf), "infinite everywhere"),
    ],
)
def test_bad_marks_are_refused(mark, words):
    with pytest.raises(ValueError) as error:
        MarkedReward(LineCarEnv(), [mark])
    assert words in str(error.value)
