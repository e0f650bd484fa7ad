"""Value iteration for table 7.1's "optimal" mountain-car row, against the real environment."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

from learner.experiments.evaluation import EvaluationSummary
from learner.experiments.fixed_policies import evaluate_on_grid
from learner.experiments.optimal import (
    REWARDS,
    OptimalRow,
    StateGrid,
    ValueIterationConfig,
    action_set,
    solve_and_evaluate,
    step_batch,
    value_iteration,
)
from server.cli import main
from sim.mountain_car import EVALUATION_STARTS, MountainCarEnv, MountainCarParams
from sim.policies.mountain_car import ALWAYS_RIGHT

SMALL = ValueIterationConfig(grid=21, actions=5)

# (x, v, action): ordinary steps, the wall, the goal, a start on the goal line rolling back,
# the speed clip and an out-of-range action (clipped by the environment).
HAND_PICKED = [
    (-0.52, 0.0, 0.0),
    (0.2, -0.01, 0.5),
    (-1.19, -0.07, -1.0),
    (-1.2, 0.0, -1.0),
    (0.49, 0.05, 1.0),
    (0.5, -0.07, 0.0),
    (0.5, 0.03, -1.0),
    (-0.5, 0.0699, 1.0),
    (-0.9, -0.02, 1.7),
]


def env_step(flat: bool, x: float, v: float, action: float) -> tuple:
    """The oracle: one MountainCarEnv.step from (x, v)."""
    env = MountainCarEnv(flat_goal_reward=flat)
    env.reset(options={"state": [x, v]})
    state, reward, terminated, _, info = env.step(np.array([action]))
    return state, reward, terminated, info["hit_wall"]


@pytest.mark.parametrize("flat", [False, True])
def test_step_batch_matches_the_environment(flat: bool) -> None:
    params = MountainCarParams(flat_goal_reward=flat)
    xs, vs, actions = (np.array(column) for column in zip(*HAND_PICKED, strict=True))
    batch = step_batch(params, xs, vs, actions)  # all hand-picked states in one call
    walls = goals = 0
    for k, (x, v, action) in enumerate(HAND_PICKED):
        state, reward, terminated, hit_wall = env_step(flat, x, v, action)
        np.testing.assert_allclose(
            [batch.position[k], batch.velocity[k]], state, rtol=0, atol=1e-12
        )
        assert batch.reward[k] == pytest.approx(reward, abs=1e-12)
        assert bool(batch.terminated[k]) is terminated
        walls += hit_wall
        goals += terminated
    # The hand-picked states must exercise the wall and the goal, or the test proves little.
    assert walls >= 1 and goals >= 2


def test_step_batch_broadcasts_states_against_actions() -> None:
    params = MountainCarParams()
    actions = action_set(params, 5)
    batch = step_batch(params, -0.3, 0.01, actions.reshape(-1, 1))  # (5, 1)
    assert batch.position.shape == (5, 1)
    for k, action in enumerate(actions):
        state, reward, _, _ = env_step(False, -0.3, 0.01, action)
        np.testing.assert_allclose([batch.position[k, 0], batch.velocity[k, 0]], state, atol=1e-12)
        assert batch.reward[k, 0] == pytest.approx(reward, abs=1e-12)


def test_bilinear_interpolation_is_exact_for_bilinear_functions() -> None:
    params = MountainCarParams()
    grid = StateGrid.over(params, 7)
    x, v = grid.nodes()

    def f(x, v):
        return 2.0 * x - 30.0 * v + 100.0 * x * v + 0.5

    rng = np.random.default_rng(3)
    points = rng.uniform(params.low, params.high, size=(200, 2))
    points = np.vstack([points, params.low, params.high])  # both corners of the box
    interpolated = grid.interpolate(f(x, v), points[:, 0], points[:, 1])
    np.testing.assert_allclose(interpolated, f(points[:, 0], points[:, 1]), atol=1e-12)
    _, weights = grid.stencil(points[:, 0], points[:, 1])
    assert np.all(weights >= 0)
    np.testing.assert_allclose(weights.sum(axis=-1), 1.0)


@pytest.fixture(scope="module")
def small_rows() -> dict[str, OptimalRow]:
    return {key: solve_and_evaluate(key, SMALL) for key in REWARDS}


@pytest.fixture(scope="module")
def always_right() -> EvaluationSummary:
    return evaluate_on_grid(ALWAYS_RIGHT)


@pytest.mark.parametrize("key", sorted(REWARDS))
def test_value_iteration_policy_beats_always_right(
    small_rows: dict[str, OptimalRow], always_right: EvaluationSummary, key: str
) -> None:
    row = small_rows[key]
    assert row.solution.converged
    assert row.summary.success_percent > always_right.success_percent


@pytest.mark.parametrize("key", sorted(REWARDS))
def test_bellman_residual_at_the_returned_values(
    small_rows: dict[str, OptimalRow], key: str
) -> None:
    # Recompute T V independently: the environment's own step and scipy's bilinear
    # interpolation of V, at every node and for every action.
    params = MountainCarParams(flat_goal_reward=REWARDS[key])
    grid = StateGrid.over(params, SMALL.grid)
    values = small_rows[key].solution.values
    actions = action_set(params, SMALL.actions)
    shape = (*values.shape, len(actions))
    next_states, rewards, ended = np.empty((*shape, 2)), np.empty(shape), np.empty(shape, bool)
    for i, x in enumerate(grid.positions):
        for j, v in enumerate(grid.velocities):
            for k, action in enumerate(actions):
                next_states[i, j, k], rewards[i, j, k], ended[i, j, k], _ = env_step(
                    REWARDS[key], x, v, action
                )
    interpolate = RegularGridInterpolator((grid.positions, grid.velocities), values)
    following = np.where(ended, 0.0, interpolate(next_states))
    backed_up = np.max(rewards + SMALL.gamma * following, axis=-1)
    residual = float(np.max(np.abs(backed_up - values)))
    assert residual < SMALL.tolerance
    assert residual == pytest.approx(small_rows[key].solution.residual, abs=1e-9)


def test_value_iteration_reports_when_it_stops_early() -> None:
    calls: list[tuple[int, float]] = []
    config = ValueIterationConfig(grid=9, max_iterations=3)
    result = value_iteration(MountainCarParams(), config, lambda n, r: calls.append((n, r)))
    assert (result.iterations, result.converged) == (3, False)
    assert result.residual >= config.tolerance
    assert calls[-1] == (result.iterations, result.residual)
    assert result.values.shape == result.policy.shape == (9, 9)


@pytest.mark.parametrize(
    ("field", "value", "hint"),
    [
        ("grid", 1, "--grid"),
        ("grid", 2.5, "--grid"),
        ("grid", True, "--grid"),
        ("actions", 1, "--actions"),
        ("gamma", 1.0, "--gamma"),
        ("gamma", 0.0, "--gamma"),
        ("tolerance", 0.0, "--tolerance"),
        ("tolerance", math.nan, "--tolerance"),
        ("max_iterations", 0, "--max-iterations"),
    ],
)
def test_bad_configuration_names_the_value_and_the_fix(field: str, value, hint: str) -> None:
    with pytest.raises(ValueError, match=field) as error:
        ValueIterationConfig(**{field: value})
    assert repr(value) in str(error.value) and hint in str(error.value)


def test_unknown_reward_is_rejected() -> None:
    with pytest.raises(ValueError, match="velocity_penalty"):
        solve_and_evaluate("penalty", SMALL)


def test_cli_rejects_a_bad_grid(capsys) -> None:
    assert main(["bench", "mountain-car-optimal", "--grid", "1"]) == 2
    assert "grid must be an int >= 2" in capsys.readouterr().err


def starts_that_must_hit_the_wall() -> int:
    """Grid starts moving left so fast that a full push right still hits the wall (by hand)."""
    count = 0
    for x, v in EVALUATION_STARTS:
        while v < 0:
            v = min(max(v + 0.001 - 0.0025 * math.cos(3 * x), -0.07), 0.07)
            x += v
            if x <= -1.2:
                count += 1
                break
    return count


def test_cli_writes_json_and_plot(tmp_path, capsys) -> None:
    figures_path, plot_path = tmp_path / "optimal.json", tmp_path / "optimal.png"
    argv = ["bench", "mountain-car-optimal", "--grid", "21", "--actions", "3"]
    assert main([*argv, "--json", str(figures_path), "--plot", str(plot_path)]) == 0
    figures = json.loads(figures_path.read_text())
    assert set(figures["rows"]) == set(REWARDS)
    for row in figures["rows"].values():
        assert {"reward", "steps", "success", "iterations", "residual", "converged"} <= set(row)
        assert 0.0 <= row["success"] <= 100.0
        # reward_parts derives the hits from the reward, so check them against the dynamics:
        # a whole number of hits, and never fewer than the starts no push can save
        hits = row["wall_hits"] * len(EVALUATION_STARTS)
        assert hits == pytest.approx(round(hits), abs=1e-9)
        assert round(hits) >= starts_that_must_hit_the_wall()
    assert figures["config"]["grid"] == 21 and figures["config"]["actions"] == 3
    assert plot_path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    out = capsys.readouterr().out
    assert "residual" in out and "table 7.1 Q-learning" in out
