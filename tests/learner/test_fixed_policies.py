"""Table 7.1's fixed policies and table 7.3's optimum, and the evaluator behind them."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from learner.experiments import mountain_car
from learner.experiments.evaluation import (
    EvaluationResult,
    evaluate_policy,
    reached_goal,
    reward_parts,
    run_from_options,
    steps_to_goal,
    summarize,
)
from learner.experiments.fixed_policies import (
    TABLE_7_1,
    fixed_policy_rows,
    line_car_optimal_reward,
)
from server.cli import main
from sim.mountain_car import EVALUATION_STARTS, MountainCarEnv
from sim.policies.mountain_car import ALWAYS_LEFT, ALWAYS_RIGHT


@pytest.fixture(scope="module")
def rows() -> dict:
    return fixed_policy_rows(seed=0, random_repeats=3)


@pytest.mark.parametrize(
    ("key", "reward", "steps", "success"),
    [
        ("always_left", -1.54, 176.54, 12.0),
        ("do_nothing", -0.77, 153.53, 25.0),
        ("always_right", 0.12, 72.07, 80.0),
    ],
)
def test_deterministic_rows_match_table_7_1(
    rows: dict, key: str, reward: float, steps: float, success: float
) -> None:
    row = rows[key]
    assert row.mean_reward == pytest.approx(reward, abs=0.02)
    assert row.mean_steps == pytest.approx(steps, abs=1.0)
    assert row.success_percent == success
    assert TABLE_7_1[key] == (reward, steps, success)


def test_deterministic_steps_are_reproduced_to_the_printed_digits(rows: dict) -> None:
    # The counting rule of steps_to_goal gives the printed steps exactly, not just within 1.
    for key in ("always_left", "do_nothing", "always_right"):
        assert round(rows[key].mean_steps, 2) == TABLE_7_1[key].mean_steps


def test_random_row_is_near_table_7_1(rows: dict) -> None:
    row = rows["random"]
    assert row.mean_reward == pytest.approx(-0.62, abs=0.1)
    assert row.mean_steps == pytest.approx(152.06, abs=4.0)
    assert row.success_percent == pytest.approx(26.0, abs=4.0)


def test_random_row_depends_on_the_seed_only() -> None:
    a = fixed_policy_rows(seed=4, random_repeats=1)["random"]
    b = fixed_policy_rows(seed=4, random_repeats=1)["random"]
    c = fixed_policy_rows(seed=5, random_repeats=1)["random"]
    assert a == b
    assert a != c


def test_evaluate_policy_against_a_hand_rolled_loop() -> None:
    starts = EVALUATION_STARTS[::7]
    result = evaluate_policy(MountainCarEnv(), ALWAYS_RIGHT, starts, 200)
    for i, (x, v) in enumerate(starts):
        total, step, reached = 0.0, 0, False
        while step < 200 and not reached:
            step += 1
            v = min(max(v + 0.001 - 0.0025 * math.cos(3 * x), -0.07), 0.07)
            x += v
            if x <= -1.2:
                x, v, total = -1.2, 0.0, total - 1.0
            if x >= 0.5:
                total, reached = total + 1.0 - abs(v) / 0.07, True
        assert result.total_reward[i] == pytest.approx(total, abs=1e-12)
        assert (result.steps[i], result.success[i]) == (step, reached)


def test_steps_to_goal_does_not_count_the_arriving_step() -> None:
    result = EvaluationResult(
        total_reward=np.array([0.5, 0.0, -1.0]),
        steps=np.array([1, 200, 200]),
        success=np.array([True, False, False]),
    )
    np.testing.assert_array_equal(steps_to_goal(result), [0, 200, 200])
    summary = summarize(result)
    assert summary.mean_reward == pytest.approx(-0.5 / 3)
    assert summary.mean_steps == pytest.approx(400 / 3)
    assert summary.success_percent == pytest.approx(100 / 3)


def test_evaluate_policy_rejects_bad_starts() -> None:
    with pytest.raises(ValueError, match="starts"):
        evaluate_policy(MountainCarEnv(), ALWAYS_RIGHT, np.zeros(2), 200)
    with pytest.raises(ValueError, match="max_steps"):
        evaluate_policy(MountainCarEnv(), ALWAYS_RIGHT, EVALUATION_STARTS, 0)


def test_line_car_optimal_total_reward() -> None:
    total = line_car_optimal_reward()
    # Hand-integrated value of these dynamics; table 7.3 prints -1.4293 (1 % away).
    assert total == pytest.approx(-1.41513, abs=1e-5)
    assert total == pytest.approx(-1.4293, rel=0.01)


def test_cli_fixed_policies_writes_json(tmp_path, capsys) -> None:
    path = tmp_path / "f.json"
    assert main(["bench", "fixed-policies", "--json", str(path), "--random-repeats", "1"]) == 0
    figures = json.loads(path.read_text())
    assert set(figures["rows"]) == {"random", "always_left", "do_nothing", "always_right"}
    for row in figures["rows"].values():
        assert set(row) == {"reward", "steps", "success"}
    assert figures["rows"]["always_right"]["success"] == 80.0
    out = capsys.readouterr().out
    assert "Always Right" in out and "72.07" in out


def test_cli_line_car_optimal_writes_json(tmp_path) -> None:
    path = tmp_path / "l.json"
    assert main(["bench", "line-car-optimal", "--json", str(path)]) == 0
    assert json.loads(path.read_text())["total_reward"] == pytest.approx(-1.41513, abs=1e-5)


@pytest.mark.parametrize(
    ("terminated", "info", "expected"),
    [
        (True, {}, True),
        (False, {}, False),
        (True, {"reached_goal": False, "collision": True}, False),
        (False, {"reached_goal": True}, True),
        (True, {"is_success": False}, False),
        (True, {"reached_goal": True, "is_success": False}, True),
    ],
)
def test_reached_goal_reads_info_before_termination(
    terminated: bool, info: dict, expected: bool
) -> None:
    assert reached_goal(terminated, info) is expected


def test_run_from_options_stops_at_max_steps() -> None:
    result = run_from_options(MountainCarEnv(), ALWAYS_LEFT, {"state": [-0.5, 0.0]}, 7)
    # Always-left from x = -0.5 at rest needs more than 7 steps to reach the wall.
    assert (result.total_reward, result.steps, result.success) == (0.0, 7, False)


class ConstantGreedy:
    """A value function whose greedy action is always ``action`` (a test double for
    mountain_car.evaluate, which asks only greedy_many and predict)."""

    def __init__(self, action: float) -> None:
        self.action = action

    def greedy_many(self, states):
        actions = np.full((len(states), 1), self.action)
        return SimpleNamespace(actions=actions, values=np.zeros(len(states)))

    def predict(self, states, actions):
        return SimpleNamespace(source=np.zeros(len(states), dtype=np.int64))


def hand_rolled_parts(force: float) -> tuple[float, float]:
    """Mean goal reward and mean wall hits over the grid for a constant force, by hand."""
    goal_total, hits = 0.0, 0
    for x, v in EVALUATION_STARTS:
        for _ in range(200):
            v = min(max(v + 0.001 * force - 0.0025 * math.cos(3 * x), -0.07), 0.07)
            x += v
            if x <= -1.2:
                x, v, hits = -1.2, 0.0, hits + 1
            if x >= 0.5:
                goal_total += 1.0 - abs(v) / 0.07
                break
    n = len(EVALUATION_STARTS)
    return goal_total / n, hits / n


@pytest.mark.parametrize("force", [-1.0, 0.0, 1.0])
def test_mountain_car_evaluation_splits_the_reward_into_goal_and_wall(force: float) -> None:
    figures = mountain_car.evaluate(ConstantGreedy(force), mountain_car.MountainCarProtocol())
    goal, hits = hand_rolled_parts(force)
    assert figures["goal_reward"] == pytest.approx(goal, abs=1e-12)
    assert figures["wall_hits"] == pytest.approx(hits, abs=1e-12)
    assert figures["reward"] == pytest.approx(goal - hits, abs=1e-12)


def test_reward_parts_needs_the_final_rewards() -> None:
    result = EvaluationResult(np.zeros(2), np.ones(2, dtype=np.int64), np.zeros(2, dtype=bool))
    with pytest.raises(ValueError, match="final reward"):
        reward_parts(result, -1.0)


def test_evaluate_policy_keeps_each_runs_final_reward() -> None:
    result = evaluate_policy(MountainCarEnv(), ALWAYS_LEFT, EVALUATION_STARTS, 200)
    goal, hits = hand_rolled_parts(-1.0)
    parts = reward_parts(result, -1.0)
    assert parts["goal_reward"] == pytest.approx(goal, abs=1e-12)
    assert parts["wall_hits"] == pytest.approx(hits, abs=1e-12)
    with pytest.raises(ValueError, match="negative"):
        reward_parts(result, 0.0)
