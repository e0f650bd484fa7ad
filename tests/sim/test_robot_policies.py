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
