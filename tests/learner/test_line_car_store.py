"""Line-car's value iteration and stores valued by Q* (experiments/line_car_store.py)."""

from __future__ import annotations

import numpy as np
import pytest

from learner.experiments import line_car_store as store
from learner.experiments.line_car import LineCarProtocol, make_hedger
from sim.line_car import LineCarEnv, LineCarParams, step_dynamics

GAMMA = 0.99


@pytest.fixture(scope="module")
def optimum():
    return store.LineCarOptimum(store.LineCarValueIteration(grid=81, actions=21))


def discounted_return_of_linear_policy(steps: int = 2000) -> float:
    """The near-optimal a = -(sqrt(2) v + p) (SEED-NOTES), clipped, from p = 1, v = 0."""
    world, state, total = LineCarParams(), np.array([1.0, 0.0]), 0.0
    for t in range(steps):
        force = float(np.clip(-(np.sqrt(2.0) * state[1] + state[0]), -1.0, 1.0))
        moved = step_dynamics(world, state, force)
        total += GAMMA**t * moved.reward
        if moved.terminated:
            break
        state = moved.state
    return total


def test_value_iteration_is_a_fixed_point_of_its_own_backup(optimum):
    nodes = optimum.nodes
    p, v = np.meshgrid(nodes, nodes, indexing="ij")
    forces = np.linspace(-1.0, 1.0, optimum.config.actions)
    best = np.full(p.shape, -np.inf)
    for force in forces:
        rows = np.column_stack([p.ravel(), v.ravel(), np.full(p.size, force)])
        best = np.maximum(best, optimum.action_values(rows).reshape(p.shape))
    np.testing.assert_allclose(best, optimum.values, atol=1e-6)
    assert optimum.iterations < optimum.config.max_iterations  # it converged


def test_the_start_value_is_close_to_the_linear_policys_discounted_return(optimum):
    # The linear policy is near-optimal; V* may beat it a little, and the grid's
    # interpolation costs a little. Both within 0.1 of -1.2.
    linear = discounted_return_of_linear_policy()
    start = float(optimum.value_at(1.0, 0.0))
    assert start == pytest.approx(linear, abs=0.1)
    assert -1.5 < start < -1.0


def test_q_star_pays_the_exit_and_nothing_after_it(optimum):
    rows = np.array([[0.999, 0.99, 1.0], [0.0, 0.0, 0.0]])
    q = optimum.action_values(rows)
    assert q[0] == LineCarParams().exit_reward  # leaves the box: -50 and no bootstrap
    expected = 0.0 + GAMMA * float(optimum.value_at(0.0, 0.0))  # at rest at 0: no cost
    assert q[1] == pytest.approx(expected, abs=1e-12)


def test_the_batched_dynamics_are_the_simulators(optimum):
    rng = np.random.default_rng(11)
    rows = np.column_stack(
        [rng.uniform(-1, 1, 200), rng.uniform(-1, 1, 200), rng.uniform(-1, 1, 200)]
    )
    new_p, new_v, reward, left = optimum._step(rows[:, 0], rows[:, 1], rows[:, 2])
    world = LineCarParams()
    for i, (p, v, a) in enumerate(rows):
        moved = step_dynamics(world, np.array([p, v]), float(a))
        assert reward[i] == pytest.approx(moved.reward, abs=1e-15)
        assert left[i] == moved.terminated
        if not moved.terminated:  # a state that left the box is clipped to it
            np.testing.assert_allclose([new_p[i], new_v[i]], moved.state, atol=1e-15)
    assert left.any() and not left.all()  # both kinds of step were checked


def test_a_store_holds_the_points_and_values_given(optimum):
    protocol = LineCarProtocol()
    like = make_hedger(LineCarEnv(), protocol)
    like.observe_reward(-50.0)
    rng = np.random.default_rng(5)
    points = np.column_stack(
        [rng.uniform(-1, 1, 60), rng.uniform(-1, 1, 60), rng.uniform(-1, 1, 60)]
    )
    values = optimum.action_values(points)
    made = store.store_with_values(points, values, like, protocol)
    stored_points, stored_values = made.stored()
    np.testing.assert_allclose(stored_points, points, atol=1e-12)
    np.testing.assert_array_equal(stored_values, values)


def test_summary_counts_the_runs_on_the_track():
    rows = [
        {"learned": -3.0, "q_star": -2.0, "both_ends_q_star": -51.0},
        {"learned": -52.0, "q_star": -2.5, "both_ends_q_star": -51.5},
        {"learned": -4.0, "q_star": -53.0, "both_ends_q_star": -10.0},
    ]
    found = store.summarise(rows)
    assert found["learned"]["on_track"] == 2 and found["learned"]["on_track_mean"] == -3.5
    assert found["q_star"]["on_track"] == 2 and found["both_ends_q_star"]["on_track"] == 1
    assert found["both_on_track"] == {"seeds": 1, "learned_mean": -3.0, "q_star_mean": -2.0}


def test_bad_value_iteration_settings_are_refused_with_the_fix():
    with pytest.raises(ValueError, match="grid and actions must be >= 2"):
        store.LineCarValueIteration(grid=1)
    with pytest.raises(ValueError, match="gamma must be in"):
        store.LineCarValueIteration(gamma=1.0)
