"""Line-car against hand-computed transitions (Smart 2002, appendix A.2; SEED-NOTES)."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sim  # noqa: F401  (registers the ids)
from sim.line_car import LineCarEnv, LineCarParams
from sim.policies.line_car import optimal_line_car_action

DT = 0.05


def env_at(p: float, v: float, **kwargs: object) -> LineCarEnv:
    env = LineCarEnv(**kwargs)
    env.reset(options={"state": [p, v]})
    return env


def test_check_env_passes_without_warnings() -> None:
    env = gym.make("jaql/LineCar-v0").unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env)


def test_default_start_and_spaces() -> None:
    env = LineCarEnv()
    obs, _ = env.reset(seed=1)
    np.testing.assert_array_equal(obs, [1.0, 0.0])
    np.testing.assert_array_equal(env.observation_space.low, [-1.0, -1.0])
    np.testing.assert_array_equal(env.observation_space.high, [1.0, 1.0])
    np.testing.assert_array_equal(env.action_space.low, [-1.0])
    np.testing.assert_array_equal(env.action_space.high, [1.0])


@pytest.mark.parametrize(("p", "v", "a"), [(1.0, 0.0, -1.0), (0.3, -0.2, 0.5), (-0.6, 0.4, 0.0)])
def test_transition_and_reward_match_hand_formulas(p: float, v: float, a: float) -> None:
    obs, reward, terminated, truncated, info = env_at(p, v).step(np.array([a]))
    v_new = v + a * DT
    np.testing.assert_allclose(obs, [p + v_new * DT, v_new], rtol=0, atol=1e-15)
    assert reward == pytest.approx(-(p**2 + a**2) * DT, abs=1e-15)  # p before the step
    assert not terminated and not truncated
    np.testing.assert_array_equal(info["state"], obs)


def test_reward_uses_the_clipped_action() -> None:
    obs, reward, *_ = env_at(0.5, 0.0).step(np.array([3.0]))
    assert reward == pytest.approx(-(0.25 + 1.0) * DT, abs=1e-15)
    np.testing.assert_allclose(obs, [0.5 + 1.0 * DT * DT, DT], atol=1e-15)
    clipped = env_at(0.5, 0.0).step(-7.0)
    at_bound = env_at(0.5, 0.0).step(-1.0)
    np.testing.assert_array_equal(clipped[0], at_bound[0])
    assert clipped[1] == at_bound[1]


@pytest.mark.parametrize(
    ("p", "v", "a", "true_state"),
    [
        (0.999, 0.5, 1.0, (0.999 + 0.55 * DT, 0.55)),  # |p| > 1
        (0.0, -0.99, -1.0, (-1.04 * DT, -1.04)),  # |v| > 1
    ],
)
def test_leaving_the_box_gives_minus_50_and_terminates(
    p: float, v: float, a: float, true_state: tuple[float, float]
) -> None:
    env = env_at(p, v)
    obs, reward, terminated, truncated, info = env.step(a)
    assert reward == -50.0
    assert terminated and not truncated
    np.testing.assert_allclose(info["state"], true_state, atol=1e-15)
    np.testing.assert_allclose(obs, np.clip(true_state, -1.0, 1.0), atol=1e-15)
    assert obs in env.observation_space


def test_on_the_boundary_is_still_inside() -> None:
    # From p = 1, v = 0 with a = 0 the car stays at p = 1 exactly: |p| > 1 is strict.
    _, reward, terminated, *_ = env_at(1.0, 0.0).step(0.0)
    assert not terminated and reward == pytest.approx(-DT)


def test_truncation_after_200_steps() -> None:
    env = LineCarEnv()
    env.reset(options={"state": [0.0, 0.0]})
    flags = [env.step(0.0)[2:4] for _ in range(200)]
    assert flags[:-1] == [(False, False)] * 199
    assert flags[-1] == (False, True)


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_action_raises(bad: float) -> None:
    with pytest.raises(ValueError, match=str(bad)):
        env_at(0.0, 0.0).step(bad)


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"state": [0.0]}, "2 finite numbers"),
        ({"state": [math.nan, 0.0]}, "2 finite numbers"),
        ({"state": [1.01, 0.0]}, "outside"),
        ({"state": [0.0, -1.5]}, "outside"),
        ({"speed": 0.0}, "unknown reset option"),
    ],
)
def test_bad_reset_options_raise(options: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        LineCarEnv().reset(options=options)


def test_params_are_validated() -> None:
    with pytest.raises(ValueError, match="dt"):
        LineCarParams(dt=-0.05)


@pytest.mark.parametrize(
    ("obs", "expected"),
    [((1.0, 0.0), -1.0), ((0.2, -0.1), -(math.sqrt(2) * -0.1 + 0.2)), ((-0.9, -0.5), 1.0)],
)
def test_optimal_action_formula_and_clip(obs: tuple[float, float], expected: float) -> None:
    action = optimal_line_car_action(np.array(obs))
    assert action.shape == (1,)
    assert action[0] == pytest.approx(expected, abs=1e-15)


def hand_rolled_optimal_total() -> float:
    """The optimal policy's 200-step return, written out without the environment."""
    p, v, total = 1.0, 0.0, 0.0
    for _ in range(200):
        a = min(max(-(math.sqrt(2) * v + p), -1.0), 1.0)
        total -= (p * p + a * a) * DT
        v += a * DT
        p += v * DT
    return total


def test_optimal_policy_total_reward() -> None:
    env = LineCarEnv()
    obs, _ = env.reset()
    total = 0.0
    for _ in range(200):
        obs, reward, terminated, truncated, _ = env.step(optimal_line_car_action(obs))
        total += reward
        assert not terminated
    assert truncated
    assert total == pytest.approx(hand_rolled_optimal_total(), abs=1e-12)
    # Table 7.3 prints -1.4293; these dynamics give -1.4151, within 1 %.
    assert total == pytest.approx(-1.4293, rel=0.01)
