"""Greedy policies read from stores valued by Q* (experiments/mountain_car_store.py)."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from learner.experiments import mountain_car_store as store
from learner.experiments.mountain_car import MountainCarProtocol, make_hedger
from learner.experiments.optimal import ValueIterationConfig, optimal_policy, solve_and_evaluate
from sim.mountain_car import MountainCarEnv

RNG_SEED = 7


@pytest.fixture(scope="module")
def optimum():
    return optimal_policy("velocity_penalty", ValueIterationConfig(grid=61))[1]


@pytest.fixture
def learned_points():
    """(x, v, a) rows inside mountain-car's input space, as a store would hold them."""
    rng = np.random.default_rng(RNG_SEED)
    return np.column_stack(
        [rng.uniform(-1.2, 0.5, 301), rng.uniform(-0.07, 0.07, 301), rng.uniform(-1, 1, 301)]
    )


def rows_as_set(rows):
    return {tuple(np.round(row, 12)) for row in rows}


def test_both_ends_pairs_learned_states_with_each_end(learned_points):
    laid = store.learned_states_both_ends(learned_points, np.random.default_rng(RNG_SEED))
    assert len(laid) == 2 * (len(learned_points) // 2)
    states = laid[: len(laid) // 2, :2]
    np.testing.assert_array_equal(laid[len(laid) // 2 :, :2], states)  # the same states twice
    np.testing.assert_array_equal(laid[: len(laid) // 2, 2], -1.0)
    np.testing.assert_array_equal(laid[len(laid) // 2 :, 2], 1.0)
    assert rows_as_set(states) <= rows_as_set(learned_points[:, :2])
    assert len(rows_as_set(states)) == len(states)  # drawn without replacement


def test_random_force_layouts_keep_the_learned_states(learned_points):
    rng = np.random.default_rng(RNG_SEED)
    two = store.learned_states_two_random_forces(learned_points, rng)
    half = len(two) // 2
    np.testing.assert_array_equal(two[:half, :2], two[half:, :2])
    assert not np.allclose(two[:half, 2], two[half:, 2])  # two different forces per state
    one = store.learned_states_one_random_force(learned_points, rng)
    np.testing.assert_array_equal(one[:, :2], learned_points[:, :2])
    for laid in (two, one):
        assert np.all(np.abs(laid[:, 2]) <= 1.0)
        assert rows_as_set(laid[:, :2]) <= rows_as_set(learned_points[:, :2])


def test_grid_and_uniform_layouts_cover_the_input_space(learned_points):
    rng = np.random.default_rng(RNG_SEED)
    grid = store.grid_states_both_ends(learned_points, rng)
    side = int(np.sqrt(len(learned_points) // 2))
    assert len(grid) == 2 * side * side
    assert grid[:, 0].min() == -1.2 and grid[:, 0].max() == 0.5
    assert grid[:, 1].min() == -0.07 and grid[:, 1].max() == 0.07
    assert set(grid[:, 2]) == {-1.0, 1.0}
    uniform = store.uniform_random(learned_points, rng)
    assert uniform.shape == learned_points.shape
    low, high = np.array([-1.2, -0.07, -1.0]), np.array([0.5, 0.07, 1.0])
    assert np.all((uniform >= low) & (uniform <= high))


def test_a_store_holds_exactly_the_points_and_values_given(learned_points, optimum):
    protocol = MountainCarProtocol(runs=1)
    like = make_hedger(MountainCarEnv(), protocol)
    like.observe_reward(-1.0)
    like.observe_reward(1.0)
    values = store.exact_values(learned_points, optimum)
    made = store.store_with_values(learned_points, values, like, protocol, "hedger")
    points, stored_values = made.stored()
    np.testing.assert_allclose(points, learned_points, atol=1e-12)
    np.testing.assert_array_equal(stored_values, values)
    assert made.reward_range == like.reward_range


def test_read_weights_change_only_the_distance_weights(learned_points):
    protocol = MountainCarProtocol(runs=1)
    like = make_hedger(MountainCarEnv(), protocol, **store.LEARNERS["hedger"])
    like.observe_reward(-1.0)
    like.observe_reward(1.0)
    values = np.random.default_rng(RNG_SEED).uniform(-1.0, 1.0, len(learned_points))
    like.add_points(learned_points, values)
    own = like.params.input_weights
    same = store.store_with_values(learned_points, values, like, protocol, "hedger", own)
    other = store.store_with_values(
        learned_points, values, like, protocol, "hedger", (1.0, 2.0, 0.03)
    )
    assert other.params.input_weights == (1.0, 2.0, 0.03)
    assert other.params.k == like.params.k
    queries = learned_points[:40] + 0.01
    expected = like.predict(queries[:, :2], queries[:, 2:])
    # The learner's own weights give its own predictions; other weights other neighbours.
    np.testing.assert_array_equal(
        same.predict(queries[:, :2], queries[:, 2:]).values, expected.values
    )
    assert not np.array_equal(other.predict(queries[:, :2], queries[:, 2:]).values, expected.values)


def test_exact_values_are_the_simulators_step_and_value_iterations_values(learned_points, optimum):
    # The oracle steps the simulator itself (MountainCarEnv), not the batched dynamics.
    values = store.exact_values(learned_points[:20], optimum)
    for (x, v, force), value in zip(learned_points[:20], values, strict=True):
        env = MountainCarEnv()
        env.reset(options={"state": (x, v)})
        (x_next, v_next), reward, reached, _, _ = env.step(np.array([force]))
        following = 0.0 if reached else optimum.grid.interpolate(optimum.values, x_next, v_next)
        assert value == pytest.approx(reward + optimum.gamma * float(following), abs=1e-12)


def test_add_points_refuses_rows_that_do_not_fit_the_inputs():
    hedger = make_hedger(MountainCarEnv(), MountainCarProtocol(runs=1))
    with pytest.raises(ValueError, match=r"pass \(n, 3\) rows and n values"):
        hedger.add_points(np.zeros((4, 2)), np.zeros(4))
    with pytest.raises(ValueError, match="do not fit"):
        hedger.add_points(np.zeros((4, 3)), np.zeros(3))
    assert len(hedger) == 0  # nothing stored from a refused call


@pytest.mark.slow
def test_lwr_over_paired_grid_points_valued_by_q_star_reads_a_near_optimal_policy(optimum):
    # The oracle: value iteration's own greedy policy on the 100 starts. HEDGER reading exact
    # values at a grid of states, each with both end forces, should come close to it.
    best = solve_and_evaluate("velocity_penalty", ValueIterationConfig(grid=61)).summary
    protocol = MountainCarProtocol(runs=1)
    like = make_hedger(MountainCarEnv(), protocol)
    like.observe_reward(-1.0)
    like.observe_reward(1.0)
    laid = store.grid_states_both_ends(np.zeros((2 * 30 * 30, 3)), np.random.default_rng(0))
    made = store.store_with_values(
        laid, store.exact_values(laid, optimum), like, protocol, "hedger"
    )
    found = store.evaluate(made, protocol)
    assert found["success"] >= best.success_percent - 5.0
    assert found["reward"] >= best.mean_reward - 0.15


def test_bad_checkpoints_and_workers_are_refused_with_the_fix():
    args = argparse.Namespace(at=[100, 50], seeds=1, first_seed=0, workers=1, read_weights=None)
    with pytest.raises(ValueError, match="--at must be increasing"):
        store.run(args)
    args = argparse.Namespace(at=[100], seeds=1, first_seed=0, workers=0, read_weights=None)
    with pytest.raises(ValueError, match="--workers must be >= 1"):
        store.run(args)
    args = argparse.Namespace(at=[100], seeds=1, first_seed=0, workers=1, read_weights=[1, 2, 0])
    with pytest.raises(ValueError, match=r"pass e\.g\. --read-weights 1 2 0\.03"):
        store.run(args)


def test_the_plot_is_a_png_of_every_store(tmp_path):
    names = [store.LEARNED, store.LEARNED_EXACT, *store.LAYOUTS]
    row = {"reward": 0.3, "reward_ci": 0.1, "success": 90.0, "success_ci": 5.0}
    summary = [{"runs": 500, "layouts": {name: dict(row) for name in names}}]
    path = tmp_path / "stores.png"
    store.plot_layouts(summary, {"reward": 0.73, "success": 100.0}, path, "stores")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert path.stat().st_size > 10_000  # a drawn figure, not an empty canvas
