"""The mountain-car comparison with value iteration's Q* (experiments/mountain_car_regret.py)."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from learner.experiments import mountain_car as mc
from learner.experiments.evaluation import steps_to_goal
from learner.experiments.fixed_policies import run_on_grid
from learner.experiments.mountain_car_regret import (
    COMPARED_ACTIONS,
    EXTRA_SWING,
    REGIONS,
    check_checkpoints,
    compare_with_optimum,
    discounted_returns,
    run_optimum,
    trace_greedy,
)
from learner.experiments.optimal import ValueIterationConfig, optimal_policy, step_batch
from server.cli import main
from sim.mountain_car import EVALUATION_STARTS, MountainCarEnv, MountainCarParams

FORCES = np.linspace(-1.0, 1.0, COMPARED_ACTIONS)


@pytest.fixture(scope="module")
def optimum():
    return optimal_policy("velocity_penalty", ValueIterationConfig(grid=61))[1]


@pytest.fixture(scope="module")
def optimum_runs(optimum):
    return run_optimum(optimum, mc.MountainCarProtocol().max_steps)


class Acting:
    """A value function whose greedy action is ``choose(states)`` and whose values are Q*:
    the optimum itself, or a fixed policy scored by Q*."""

    def __init__(self, optimum, choose):
        self.optimum, self.choose = optimum, choose

    def greedy_many(self, states):
        actions = self.choose(states)
        return SimpleNamespace(actions=actions[:, None], values=self.q(states, actions))

    def predict(self, states, actions):
        values = self.q(states, np.asarray(actions)[:, 0])
        return SimpleNamespace(values=values, source=np.zeros(len(values), dtype=np.int64))

    def q(self, states, actions):
        return self.optimum.action_values(states[:, 0], states[:, 1], actions[:, None])[:, 0]


def best_of_forces(optimum):
    def choose(states):
        q = optimum.action_values(states[:, 0], states[:, 1], FORCES)
        return FORCES[np.argmax(q, axis=1)]

    return choose


def test_the_optimum_has_no_regret_and_its_values_are_v_star(optimum, optimum_runs):
    acting = Acting(optimum, best_of_forces(optimum))
    trace = trace_greedy(acting, mc.MountainCarProtocol())
    found = compare_with_optimum(trace, acting, optimum, optimum_runs)
    assert found["regret_per_start"] == 0.0
    regions = found["regions"]
    assert sum(row["steps"] for row in regions) == trace.steps.sum() == len(trace.actions)
    for row in regions:
        if row["steps"]:
            assert row["regret_per_start"] == 0.0
            assert row["value"] == pytest.approx(row["optimal_value"], abs=1e-12)
    top = found["near_top"]
    assert top["steps"] > 0 and top["share_wrong_way"] == 0.0
    assert top["braking_gain_learned"] == pytest.approx(top["braking_gain_optimal"], abs=1e-12)
    example = top["example"]
    np.testing.assert_allclose(example["q_learned"], example["q_optimal"], atol=1e-12)


def test_always_right_scores_table_7_1_and_loses_value_to_braking(optimum, optimum_runs):
    # Table 7.1: always right earns 0.12 with 80 % success (the same 100 starts and dynamics).
    acting = Acting(optimum, lambda states: np.ones(len(states)))
    trace = trace_greedy(acting, mc.MountainCarProtocol())
    found = compare_with_optimum(trace, acting, optimum, optimum_runs)
    assert round(found["reward"], 2) == 0.12 and found["success"] == 80.0
    assert found["regret_per_start"] > 0
    top = found["near_top"]
    assert top["braking_gain_optimal"] > 0 and top["mean_action"] == 1.0
    # Its values are Q*(s, +1): below V* wherever braking or another force is better.
    for row in found["regions"]:
        if row["steps"]:
            assert row["value"] <= row["optimal_value"] + 1e-12


def test_the_optimums_batch_runs_are_its_runs_through_the_environment(optimum, optimum_runs):
    # Oracle: the same policy stepped one start at a time by MountainCarEnv (table 7.1's
    # evaluation), counted by steps_to_goal.
    np.testing.assert_array_equal(optimum_runs.steps, steps_to_goal(run_on_grid(optimum)))
    through_env = run_on_grid(optimum)
    assert len(optimum_runs.positions) == through_env.steps.sum()


def test_the_optimum_acting_has_no_excess_steps(optimum, optimum_runs):
    def its_own_choice(states):
        q = optimum.action_values(states[:, 0], states[:, 1])
        return optimum.actions[np.argmax(q, axis=1)]

    acting = Acting(optimum, its_own_choice)
    found = compare_with_optimum(
        trace_greedy(acting, mc.MountainCarProtocol()), acting, optimum, optimum_runs
    )
    excess = found["excess_steps"]
    assert excess["mean"] == 0.0 and set(excess["quantiles"].values()) == {0.0}
    assert excess["extra_swing_share"] == 0.0
    for row in found["regions"]:
        assert row["steps"] == row["optimal_steps"]


def test_always_left_takes_extra_swings_where_it_fails(optimum, optimum_runs):
    # Always left reaches the goal from 12 starts (table 7.1); every other start counts 200
    # steps, mostly far over the optimum's (on this coarse 61-point grid the optimum itself
    # takes up to 184 steps from one start).
    acting = Acting(optimum, lambda states: -np.ones(len(states)))
    trace = trace_greedy(acting, mc.MountainCarProtocol())
    excess = compare_with_optimum(trace, acting, optimum, optimum_runs)["excess_steps"]
    counted = np.where(trace.success > 0, trace.steps - 1, trace.steps)
    assert excess["mean"] == pytest.approx(np.mean(counted - optimum_runs.steps))
    over = counted - optimum_runs.steps
    assert excess["extra_swing_share"] == pytest.approx(100 * np.mean(over > EXTRA_SWING))
    assert excess["extra_swing_share"] >= 80.0
    assert excess["extra_swing_steps_per_start"] == pytest.approx(
        np.where(over > EXTRA_SWING, over, 0).mean()
    )
    assert [row["excess"] for row in excess["worst"]] == sorted(over, reverse=True)[:5]


def test_the_trace_records_every_step_of_the_grid_evaluation():
    protocol = mc.MountainCarProtocol(demonstrations=2)
    env = MountainCarEnv(max_steps=protocol.max_steps)
    tabular = mc.make_value_function("tabular", env, protocol)
    agent = mc.JaqlAgent(
        tabular, env.action_space.low, env.action_space.high, np.random.default_rng(3)
    )
    mc.demonstrate(env, agent, protocol, seed=3)
    trace = trace_greedy(tabular, protocol)
    evaluated = mc.evaluate(tabular, protocol)
    assert trace.totals.mean() == pytest.approx(evaluated["reward"], abs=1e-12)
    assert 100 * trace.success.mean() == evaluated["success"]
    starts = len(EVALUATION_STARTS)
    np.testing.assert_array_equal(np.bincount(trace.start, minlength=starts), trace.steps)
    per_run = np.bincount(trace.start, weights=trace.rewards, minlength=starts)
    np.testing.assert_allclose(per_run, trace.totals, atol=1e-12)
    for run in range(starts):  # each run's steps chain: one step's end is the next's start
        states = trace.states[trace.start == run]
        x, v = states[:-1].T
        step = step_batch(MountainCarParams(), x, v, trace.actions[trace.start == run][:-1])
        np.testing.assert_allclose(np.column_stack([step.position, step.velocity]), states[1:])
        rewards = trace.rewards[trace.start == run]
        expected = sum(r * protocol.gamma**t for t, r in enumerate(rewards))
        assert trace.own_returns[trace.start == run][0] == pytest.approx(expected, abs=1e-12)
    # A.1's arrival reward is 1 - |v| / 0.07, so each arrival speed follows from its reward.
    finals = np.array([trace.rewards[trace.start == run][-1] for run in range(starts)])
    speeds = (1.0 - finals[trace.success == 1.0]) * MountainCarParams().max_speed
    np.testing.assert_allclose(np.sort(trace.arrival_speeds), np.sort(speeds), atol=1e-12)


def test_discounted_returns_by_hand():
    start = np.array([0, 1, 0, 1, 0])
    rewards = np.array([0.0, -1.0, 0.0, 0.5, 1.0])
    gamma = 0.9
    expected = [0.9**2 * 1.0, -1.0 + 0.9 * 0.5, 0.9 * 1.0, 0.5, 1.0]
    np.testing.assert_allclose(discounted_returns(start, rewards, gamma), expected)


def test_q_star_one_step_from_the_goal_is_the_arrival_reward(optimum):
    params = MountainCarParams()
    x, v = 0.49, 0.03
    forces = np.array([-1.0, 0.0, 1.0])
    arrival = v + params.force * forces - params.gravity * np.cos(params.hill_frequency * x)
    assert np.all(x + arrival >= params.goal_position)  # every force arrives: nothing follows
    np.testing.assert_allclose(
        optimum.action_values(x, v, forces), 1.0 - np.abs(arrival) / params.max_speed
    )


@pytest.mark.parametrize("at", [[], [5, 3], [2, 2], [-1, 4]])
def test_checkpoints_must_increase(at):
    with pytest.raises(ValueError, match="--at must be increasing"):
        check_checkpoints(at)


def test_cli_writes_json_and_plot(tmp_path, capsys):
    figures_path, plot_path = tmp_path / "regret.json", tmp_path / "regret.png"
    argv = ["bench", "mountain-car-regret", "--learner", "tabular", "--at", "0", "1"]
    argv += ["--grid", "31", "--json", str(figures_path), "--plot", str(plot_path)]
    argv += ["--trace-decay", "0.5", "--explore-hold", "3"]
    assert main(argv) == 0
    figures = json.loads(figures_path.read_text())
    assert [point["runs"] for point in figures["checkpoints"]] == [0, 1]
    for point in figures["checkpoints"]:
        assert [row["region"] for row in point["regions"]] == [name for name, _, _ in REGIONS]
        assert sum(row["steps"] for row in point["regions"]) > 0
        assert 0.0 <= point["success"] <= 100.0
    assert figures["config"]["learner"] == "tabular" and figures["config"]["at"] == [0, 1]
    assert figures["config"]["trace_decay"] == 0.5 and figures["config"]["explore_hold"] == 3
    for point in figures["checkpoints"]:
        assert len(point["excess_steps"]["worst"]) == 5
    assert "Infinity" not in figures_path.read_text()  # strict JSON: unbounded ends are null
    assert plot_path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    printed = capsys.readouterr().out
    assert "near the top" in printed and "extra swing" in printed


def test_cli_refuses_a_trace_decay_out_of_range(capsys):
    argv = ["bench", "mountain-car-regret", "--learner", "tabular", "--trace-decay", "1.5"]
    assert main(argv) == 2
    refused = capsys.readouterr()
    assert "got 1.5" in refused.err and "--trace-decay 0.9" in refused.err
    assert "value iteration" not in refused.out  # refused before the long work
