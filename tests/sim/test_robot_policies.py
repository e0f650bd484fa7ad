"""Supplied controllers and oracles of 7.3 and 7.4: they reach the goal, none is optimal."""

import numpy as np
import pytest

from learner.experiments.robot_worlds import corridor_runs, obstacle_runs
from sim.policies.corridor import ProportionalCorridorController


def test_proportional_controller_draws_its_gain_per_run_and_follows_v_r_equals_alpha_theta():
    policy = ProportionalCorridorController(np.random.default_rng(0))
    gains = []
    for _ in range(50):
        policy.begin_episode()
        gains.append(policy.gain)
        assert policy(np.array([5.0, 1.0, 0.4]))[0] == pytest.approx(policy.gain * 0.4)
    assert 0.1 <= min(gains) < 0.2 and 0.4 < max(gains) <= 0.5


def test_bad_gain_range_is_refused():
    with pytest.raises(ValueError, match="gain_range"):
        ProportionalCorridorController(np.random.default_rng(0), gain_range=(0.5, 0.1))


def test_turn_noise_is_gaussian_about_alpha_theta_and_clipped_to_the_range():
    policy = ProportionalCorridorController(np.random.default_rng(3), turn_noise=0.3)
    policy.begin_episode()
    theta = 0.4
    turns = np.array([policy(np.array([5.0, 1.0, theta]))[0] for _ in range(4000)])
    residuals = turns - policy.gain * theta  # gain * theta <= 0.2: clipping is rare
    assert abs(residuals.mean()) < 3 * 0.3 / np.sqrt(len(turns))
    assert residuals.std() == pytest.approx(0.3, rel=0.1)
    assert turns.min() >= -1.0 and turns.max() <= 1.0
    assert (turns == 1.0).sum() > 0  # P(noise > 0.8) is about 0.4 %: some hit the bound


def test_zero_turn_noise_draws_nothing_so_the_example_runs_are_unchanged():
    plain = ProportionalCorridorController(np.random.default_rng(5))
    quiet = ProportionalCorridorController(np.random.default_rng(5), turn_noise=0.0)
    for policy in (plain, quiet):
        policy.begin_episode()
    observation = np.array([5.0, 1.0, 0.4])
    assert [plain(observation)[0] for _ in range(5)] == [quiet(observation)[0] for _ in range(5)]
    assert plain.rng.random() == quiet.rng.random()


@pytest.mark.parametrize("noise", [-0.1, float("nan"), float("inf")])
def test_bad_turn_noise_is_refused(noise):
    with pytest.raises(ValueError, match="turn_noise must be a finite standard deviation"):
        ProportionalCorridorController(np.random.default_rng(0), turn_noise=noise)


@pytest.mark.slow
def test_corridor_oracle_beats_the_demonstrators_which_still_arrive():
    oracle, example, joystick = (r.row() for r in corridor_runs(seed=1, demonstrations=8))
    assert oracle["success"] == 100.0
    assert example["success"] >= 75.0 and joystick["success"] >= 75.0
    # Neither demonstrator is optimal: both are clearly slower than the true-pose oracle.
    assert example["mean_steps"] > 1.2 * oracle["mean_steps"]
    assert joystick["mean_steps"] > 1.2 * oracle["mean_steps"]


@pytest.mark.parametrize("n_obstacles", [0, 1, 2])
def test_obstacle_oracle_reaches_the_goal_from_every_evaluation_setup(n_obstacles):
    oracle, driver = (r.row() for r in obstacle_runs(1, n_obstacles, demonstrations=5))
    assert oracle["success"] == 100.0
    assert driver["success"] >= 60.0
    # A straight 2 to 3 m at 0.1 m/s needs at least 2 / (0.1 / 3) - 6 = 54 steps.
    assert oracle["best_steps"] >= 50
