"""Mountain-car against hand-computed transitions (Smart 2002, appendix A.1; SEED-NOTES)."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sim  # noqa: F401  (registers the ids)
from sim.mountain_car import (
    DEMONSTRATION_START,
    EVALUATION_STARTS,
    MountainCarEnv,
    MountainCarParams,
)
from sim.policies.mountain_car import (
    ALWAYS_LEFT,
    ALWAYS_RIGHT,
    DO_NOTHING,
    ConstantPolicy,
    EnergyPumpingDriver,
    RandomDiscretePolicy,
)


def hand_step(x: float, v: float, a: float) -> tuple[float, float]:
    """SEED-NOTES' update without the wall and goal rules."""
    v = min(max(v + 0.001 * a - 0.0025 * math.cos(3 * x), -0.07), 0.07)
    return x + v, v


def env_at(x: float, v: float, **kwargs: object) -> MountainCarEnv:
    env = MountainCarEnv(**kwargs)
    env.reset(options={"state": [x, v]})
    return env


def test_check_env_passes_without_warnings() -> None:
    env = gym.make("jaql/MountainCar-v0").unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env)


def test_spaces() -> None:
    env = MountainCarEnv()
    np.testing.assert_array_equal(env.observation_space.low, [-1.2, -0.07])
    np.testing.assert_array_equal(env.observation_space.high, [0.5, 0.07])
    np.testing.assert_array_equal(env.action_space.low, [-1.0])
    np.testing.assert_array_equal(env.action_space.high, [1.0])
    assert env.observation_space.dtype == env.action_space.dtype == np.float64


@pytest.mark.parametrize(
    ("x", "v", "a"), [(-0.5, 0.01, 1.0), (-0.5, 0.01, -1.0), (0.2, -0.03, 0.0), (-0.9, 0.0, 0.4)]
)
def test_interior_transition_matches_hand_formula(x: float, v: float, a: float) -> None:
    env = env_at(x, v)
    obs, reward, terminated, truncated, info = env.step(np.array([a]))
    np.testing.assert_allclose(obs, hand_step(x, v, a), rtol=0, atol=1e-15)
    assert (reward, terminated, truncated, info["hit_wall"]) == (0.0, False, False, False)


def test_first_example_written_out() -> None:
    env = env_at(-0.5, 0.01)
    obs, *_ = env.step(1.0)
    v = 0.01 + 0.001 - 0.0025 * math.cos(-1.5)
    np.testing.assert_allclose(obs, [-0.5 + v, v], rtol=0, atol=1e-15)


@pytest.mark.parametrize(
    ("x", "v", "a", "v_new"), [(-1.0, 0.069, 1.0, 0.07), (0.0, -0.069, -1.0, -0.07)]
)
def test_velocity_is_clipped(x: float, v: float, a: float, v_new: float) -> None:
    env = env_at(x, v)
    obs, *_ = env.step(a)
    assert obs[1] == v_new
    assert obs[0] == pytest.approx(x + v_new, abs=1e-15)


def test_left_wall_stops_the_car_and_episode_goes_on() -> None:
    env = env_at(-1.19, -0.05)
    obs, reward, terminated, truncated, info = env.step(-1.0)
    assert hand_step(-1.19, -0.05, -1.0)[0] < -1.2  # the oracle says the wall is hit
    np.testing.assert_array_equal(obs, [-1.2, 0.0])
    assert reward == -1.0
    assert not terminated and not truncated
    assert info["hit_wall"] is True
    obs, reward, *_ = env.step(1.0)  # and the car drives on from the wall
    np.testing.assert_allclose(obs, hand_step(-1.2, 0.0, 1.0), atol=1e-15)


def test_exactly_on_the_wall_counts_as_a_hit() -> None:
    # From x = -1.2 with v = -0.01, full reverse: v = -0.011 - 0.0025 cos(-3.6) < 0.
    assert hand_step(-1.2, -0.01, -1.0)[0] < -1.2
    env = env_at(-1.2, -0.01)
    obs, reward, *_ = env.step(-1.0)
    np.testing.assert_array_equal(obs, [-1.2, 0.0])
    assert reward == -1.0


def test_slope_pushes_a_car_at_rest_off_the_wall() -> None:
    # At x = -1.2, -0.0025 cos(-3.6) = +0.00224 outweighs the -0.001 of full reverse.
    env = env_at(-1.2, 0.0)
    obs, reward, *_ = env.step(-1.0)
    np.testing.assert_allclose(obs, hand_step(-1.2, 0.0, -1.0), atol=1e-15)
    assert obs[0] > -1.2 and reward == 0.0


@pytest.mark.parametrize(("flat", "expected"), [(False, None), (True, 1.0)])
def test_goal_reward(flat: bool, expected: float | None) -> None:
    x_new, v_new = hand_step(0.45, 0.06, 1.0)
    assert x_new >= 0.5
    env = env_at(0.45, 0.06, flat_goal_reward=flat)
    obs, reward, terminated, truncated, info = env.step(1.0)
    want = 1.0 - abs(v_new) / 0.07 if expected is None else expected
    assert reward == pytest.approx(want, abs=1e-12)
    assert terminated and not truncated and info["reached_goal"]
    np.testing.assert_allclose(obs, [0.5, v_new], atol=1e-15)
    assert obs in env.observation_space


def test_flat_goal_reward_through_params() -> None:
    env = MountainCarEnv(MountainCarParams(flat_goal_reward=True))
    env.reset(options={"state": [0.45, 0.06]})
    assert env.step(1.0)[1] == 1.0


@pytest.mark.parametrize(("outside", "bound"), [(5.0, 1.0), (-3.0, -1.0), (1.0001, 1.0)])
def test_out_of_bounds_action_is_clipped(outside: float, bound: float) -> None:
    clipped = env_at(-0.5, 0.01).step(np.array([outside]))
    at_bound = env_at(-0.5, 0.01).step(np.array([bound]))
    np.testing.assert_array_equal(clipped[0], at_bound[0])
    assert clipped[1:4] == at_bound[1:4]


def test_scalar_and_shape_one_actions_agree() -> None:
    scalar = env_at(-0.3, 0.02).step(0.7)[0]
    vector = env_at(-0.3, 0.02).step(np.array([0.7]))[0]
    numpy_scalar = env_at(-0.3, 0.02).step(np.float32(0.7))[0]
    np.testing.assert_array_equal(scalar, vector)
    np.testing.assert_allclose(scalar, numpy_scalar, atol=1e-9)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_action_raises(bad: float) -> None:
    env = env_at(-0.5, 0.0)
    with pytest.raises(ValueError, match=str(bad)):
        env.step(np.array([bad]))


def test_wrong_action_shape_raises() -> None:
    env = env_at(-0.5, 0.0)
    with pytest.raises(ValueError, match=r"shape \(1,\)"):
        env.step(np.array([0.1, 0.2]))


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"state": [0.1]}, "2 finite numbers"),
        ({"state": [0.1, 0.0, 0.0]}, "2 finite numbers"),
        ({"state": [math.nan, 0.0]}, "2 finite numbers"),
        ({"state": [0.0, math.inf]}, "2 finite numbers"),
        ({"state": [-1.21, 0.0]}, "outside"),
        ({"state": [0.51, 0.0]}, "outside"),
        ({"state": [0.0, 0.071]}, "outside"),
        ({"start": [0.0, 0.0]}, "unknown reset option"),
    ],
)
def test_bad_reset_options_raise(options: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        MountainCarEnv().reset(options=options)


def test_reset_to_a_given_state_is_exact() -> None:
    obs, info = MountainCarEnv().reset(options={"state": (-0.25, -0.03)})
    np.testing.assert_array_equal(obs, [-0.25, -0.03])
    assert info == {}


def test_seeded_reset_is_deterministic_and_uniform_over_the_box() -> None:
    env = MountainCarEnv()
    first = env.reset(seed=7)[0]
    again = MountainCarEnv().reset(seed=7)[0]
    other = env.reset(seed=8)[0]
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other)
    starts = np.array([env.reset()[0] for _ in range(2000)])
    assert np.all(starts >= [-1.2, -0.07]) and np.all(starts <= [0.5, 0.07])
    # Uniform: means near the box centre, spread near (high - low) / sqrt(12).
    assert starts[:, 0].mean() == pytest.approx(-0.35, abs=0.04)
    assert starts[:, 1].mean() == pytest.approx(0.0, abs=0.003)
    np.testing.assert_allclose(starts.std(axis=0), np.array([1.7, 0.14]) / np.sqrt(12), rtol=0.05)


def test_truncation_at_max_steps() -> None:
    env = env_at(*DEMONSTRATION_START, max_steps=5)
    flags = [env.step(0.0)[3] for _ in range(5)]
    assert flags == [False, False, False, False, True]
    assert MountainCarEnv().max_steps == 200


def test_bad_max_steps_raises() -> None:
    with pytest.raises(ValueError, match="max_steps"):
        MountainCarEnv(max_steps=0)


def test_start_on_goal_line_is_not_terminal_until_a_step_ends_there() -> None:
    env = MountainCarEnv()
    obs, _ = env.reset(options={"state": [0.5, 0.07]})
    np.testing.assert_array_equal(obs, [0.5, 0.07])
    _, v_new = hand_step(0.5, 0.07, 0.0)
    _, reward, terminated, *_ = env.step(0.0)
    assert terminated and reward == pytest.approx(1 - abs(v_new) / 0.07, abs=1e-12)
    env.reset(options={"state": [0.5, -0.07]})  # rolling back down: the run goes on
    obs, reward, terminated, *_ = env.step(0.0)
    assert not terminated and reward == 0.0
    np.testing.assert_allclose(obs, hand_step(0.5, -0.07, 0.0), atol=1e-15)


def test_params_are_validated() -> None:
    with pytest.raises(ValueError, match="max_speed"):
        MountainCarParams(max_speed=0.0)
    with pytest.raises(ValueError, match="min_position < goal_position"):
        MountainCarParams(min_position=0.6)


def test_evaluation_grid_and_demonstration_start() -> None:
    assert EVALUATION_STARTS.shape == (100, 2)
    np.testing.assert_array_equal(EVALUATION_STARTS[0], [-1.2, -0.07])
    np.testing.assert_array_equal(EVALUATION_STARTS[-1], [0.5, 0.07])
    assert sorted(set(EVALUATION_STARTS[:, 0])) == pytest.approx(np.linspace(-1.2, 0.5, 10))
    assert sorted(set(EVALUATION_STARTS[:, 1])) == pytest.approx(np.linspace(-0.07, 0.07, 10))
    assert DEMONSTRATION_START == (-math.pi / 6, 0.0)


def test_fixed_policies_give_the_table_actions() -> None:
    obs = np.array([-0.5, 0.0])
    assert [p(obs)[0] for p in (ALWAYS_LEFT, DO_NOTHING, ALWAYS_RIGHT)] == [-1.0, 0.0, 1.0]
    with pytest.raises(ValueError, match=r"1\.5"):
        ConstantPolicy(1.5)


def test_random_policy_is_seeded_and_uniform_over_three_actions() -> None:
    first, second = (
        RandomDiscretePolicy(np.random.default_rng(3)),
        RandomDiscretePolicy(np.random.default_rng(3)),
    )
    assert [first(None)[0] for _ in range(50)] == [second(None)[0] for _ in range(50)]
    policy = RandomDiscretePolicy(np.random.default_rng(0))
    actions = np.array([policy(None)[0] for _ in range(3000)])
    values, counts = np.unique(actions, return_counts=True)
    np.testing.assert_array_equal(values, [-1.0, 0.0, 1.0])
    assert np.all(np.abs(counts - 1000) < 100)


def drive(policy: EnergyPumpingDriver, max_steps: int = 200) -> tuple[int, bool]:
    env = MountainCarEnv()
    obs = env.reset(options={"state": DEMONSTRATION_START})[0]
    for step in range(1, max_steps + 1):
        obs, _, terminated, _, _ = env.step(policy(obs))
        if terminated:
            return step, True
    return max_steps, False


def test_energy_pumping_driver_reaches_goal_from_rest_but_not_optimally() -> None:
    driver = EnergyPumpingDriver(np.random.default_rng(0))
    runs = [drive(driver) for _ in range(30)]
    steps = np.array([s for s, _ in runs])
    assert all(reached for _, reached in runs)
    assert steps.mean() < 150
    # Not optimal: the noise makes it slower on average than its own noiseless version, and
    # the demonstrations differ from each other.
    noiseless_steps, _ = drive(EnergyPumpingDriver(np.random.default_rng(0), 0.0, 0.0))
    assert steps.mean() > noiseless_steps
    assert len(set(steps.tolist())) > 3


def test_energy_pumping_driver_actions_are_in_bounds_and_seeded() -> None:
    obs = np.array([-0.4, 0.01])
    a = [EnergyPumpingDriver(np.random.default_rng(5))(obs)[0] for _ in range(2)]
    assert a[0] == a[1]
    driver = EnergyPumpingDriver(np.random.default_rng(1), mistake_probability=0.0, noise_sigma=0.0)
    assert driver(np.array([-0.4, 0.01]))[0] == 1.0
    assert driver(np.array([-0.4, -0.01]))[0] == -1.0
    noisy = EnergyPumpingDriver(np.random.default_rng(2), noise_sigma=2.0)
    actions = np.array([noisy(obs)[0] for _ in range(500)])
    assert np.all(np.abs(actions) <= 1.0)
    with pytest.raises(ValueError, match="mistake_probability"):
        EnergyPumpingDriver(np.random.default_rng(0), mistake_probability=1.5)
