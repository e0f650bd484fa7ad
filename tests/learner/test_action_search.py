"""Greedy action search (section 4.8, algorithm 9) against known maxima."""

import numpy as np
import pytest

from learner.action_search import SearchParams, greedy_action


def counted(function):
    """Wrap a scalar function of the action as a batched value function counting its calls."""
    calls = {"n": 0}

    def value_of(actions):
        calls["n"] += len(actions)
        return np.array([function(a) for a in actions[:, 0]])

    return value_of, calls


def bump(centre, half_width, height=1.0):
    """A smooth peak, zero outside [centre - half_width, centre + half_width]."""
    return lambda a: height * max(0.0, 1 - ((a - centre) / half_width) ** 2)


CASES = [
    # (function, true argmax) on [-1, 1]; the range is 2, so 1e-3 of it is 2e-3.
    (lambda a: -((a - 0.3) ** 2), 0.3),
    (bump(-0.62, 0.1), -0.62),  # a peak a tenth of the range wide (0.2 of 2), flat elsewhere
    (lambda a: max(bump(-0.5, 0.2, 0.6)(a), bump(0.47, 0.1, 1.0)(a)), 0.47),  # bimodal
    (lambda a: a, 1.0),  # maximum at the upper bound (bang-bang)
    (lambda a: -a + 0.1 * np.sin(5 * a), -1.0),  # at the lower bound, with ripples
    (lambda a: np.cos(3 * np.pi * a) + 0.3 * a, 2 / 3),  # three peaks, the right one highest
    (lambda a: -((a - 0.98) ** 2), 0.98),  # just inside the bound: the bound probe must see it
    (lambda a: -((a + 0.995) ** 2), -0.995),  # and at the lower bound
]


@pytest.mark.parametrize(("function", "argmax"), CASES)
def test_finds_the_maximum_within_a_thousandth_of_the_range_in_25_evaluations(function, argmax):
    value_of, calls = counted(function)
    result = greedy_action(value_of, -1.0, 1.0)
    fine = np.linspace(-1, 1, 200001)
    best = fine[np.argmax([function(a) for a in fine])]
    assert abs(result.action[0] - best) <= 2e-3
    assert result.value == pytest.approx(function(result.action[0]))
    assert calls["n"] <= 25 and result.evaluations == calls["n"]
    assert abs(best - argmax) < 0.05  # the oracle agrees with the stated peak


def test_flat_default_plateau_beside_a_peak():
    # A plateau at the default value 0 everywhere except one peak: Brent must not stall on it.
    value_of, calls = counted(lambda a: 0.0 if abs(a - 0.71) > 0.1 else 1 - 100 * (a - 0.71) ** 2)
    result = greedy_action(value_of, -1.0, 1.0)
    assert abs(result.action[0] - 0.71) <= 2e-3
    assert calls["n"] <= 25


def test_two_dimensional_box_finds_the_right_corner():
    def value_of(actions):
        return actions[:, 0] - 2 * actions[:, 1]  # best at (high, low)

    result = greedy_action(value_of, [-1.0, 0.0], [1.0, 0.5])
    np.testing.assert_allclose(result.action, [1.0, 0.0], atol=1e-6)


def test_two_dimensional_interior_peak():
    def value_of(actions):
        return -np.sum((actions - np.array([0.3, -0.2])) ** 2, axis=1)

    result = greedy_action(value_of, [-1.0, -1.0], [1.0, 1.0])
    np.testing.assert_allclose(result.action, [0.3, -0.2], atol=2e-3)


def test_bad_bounds_and_params_raise():
    with pytest.raises(ValueError, match="bounds"):
        greedy_action(lambda a: a[:, 0], 1.0, -1.0)
    with pytest.raises(ValueError, match="bounds"):
        greedy_action(lambda a: a[:, 0], -np.inf, 1.0)
    with pytest.raises(ValueError, match="initial_samples"):
        SearchParams(initial_samples=1)


def test_batched_brent_takes_scipys_steps_on_every_bracket():
    from scipy.optimize import minimize_scalar

    from learner.action_search import brent_bounded_batch

    rng = np.random.default_rng(0)
    centres, widths = rng.uniform(-1, 1, 40), rng.uniform(1, 5, 40)

    def f(i, x):
        return -np.cos(widths[i] * (x[:, 0] - centres[i])) + 0.1 * x[:, 0] ** 3

    x, fx, _ = brent_bounded_batch(f, np.full(40, -1.0), np.full(40, 1.0), 1e-4, 50)
    for i in range(40):
        ref = minimize_scalar(
            lambda a, i=i: f(np.array([i]), np.array([[a]]))[0],
            bounds=(-1, 1),
            method="bounded",
            options={"xatol": 1e-4, "maxiter": 50},
        )
        assert x[i] == pytest.approx(ref.x, abs=1e-8)  # the same steps, up to rounding
        assert fx[i] == pytest.approx(ref.fun, abs=1e-10)


@pytest.mark.parametrize("seed", range(5))
def test_scalar_brent_takes_scipys_steps(seed):
    from scipy.optimize import minimize_scalar

    from learner.action_search import brent_bounded

    rng = np.random.default_rng(seed)
    centre, width = rng.uniform(-1, 1), rng.uniform(1, 8)

    def f(a):
        return -np.cos(width * (a - centre)) + 0.1 * a**3

    for maxiter in (3, 10, 50):
        x, fx, used = brent_bounded(f, -1.0, 1.0, 1e-4, maxiter)
        ref = minimize_scalar(
            f, bounds=(-1, 1), method="bounded", options={"xatol": 1e-4, "maxiter": maxiter}
        )
        assert x == ref.x and fx == ref.fun and used == ref.nfev  # the very same steps


def test_batched_greedy_equals_one_state_at_a_time():
    from learner.action_search import greedy_actions_batch

    shifts = np.linspace(-2, 2, 30)

    def batch(i, a):
        return np.cos(3 * np.pi * a[:, 0] + shifts[i]) + 0.3 * a[:, 0]

    together = greedy_actions_batch(batch, 30, -1.0, 1.0)
    for i in range(30):
        alone = greedy_action(lambda a, i=i: batch(np.full(len(a), i), a), -1.0, 1.0)
        assert together.actions[i, 0] == pytest.approx(alone.action[0], abs=1e-9)
        assert together.values[i] == pytest.approx(alone.value, abs=1e-12)
