"""Table 7.1's tabular Q-learning row (experiments/mountain_car_tabular.py)."""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import replace

import numpy as np
import pytest

from learner.experiments.fixed_policies import TABLE_7_1
from learner.experiments.mountain_car_tabular import (
    CellSampler,
    TabularConfig,
    evaluate_both,
    make_table,
    sweep,
    train,
    training_world,
    whole_number,
)
from server.cli import main
from sim.mountain_car import MountainCarParams, step_dynamics

TINY = TabularConfig(experiences=10**6, state_buckets=4, action_buckets=3)


def cell_ids(table) -> None:
    """Give every cell its own value (its flat index) so a lookup names the cell."""
    table.q[:] = np.arange(table.q.size, dtype=float).reshape(table.q.shape)
    table.visited[:] = True


def bucket(value: float, low: float, span: float, n: int) -> int:
    return min(math.floor((value - low) / span * n), n - 1)


def centre_model_q_iteration(config: TabularConfig, sweeps: int) -> np.ndarray:
    """The oracle: synchronous Q-learning on the cell-centre model with scalar dynamics and
    Python loops, Q[x bucket, v bucket, action bucket]."""
    world = training_world(config)
    n, m = config.state_buckets, config.action_buckets
    low = np.array([world.low[0], world.low[1], -world.max_action])
    span = np.array([world.high[0], world.high[1], world.max_action]) - low
    centre = [low[i] + (np.arange(size) + 0.5) * span[i] / size for i, size in enumerate((n, n, m))]
    transitions = {}
    for i in range(n):
        for j in range(n):
            for b in range(m):
                state = np.array([centre[0][i], centre[1][j]])
                step = step_dynamics(world, state, float(centre[2][b]))
                nxt = (
                    bucket(step.state[0], low[0], span[0], n),
                    bucket(step.state[1], low[1], span[1], n),
                )
                transitions[i, j, b] = (step.reward, step.terminated, nxt)
    q = np.zeros((n, n, m))
    for _ in range(sweeps):
        old = q.copy()
        for (i, j, b), (reward, terminated, nxt) in transitions.items():
            bootstrap = 0.0 if terminated else config.gamma * old[nxt].max()
            q[i, j, b] += config.alpha * (reward + bootstrap - old[i, j, b])
    return q


@pytest.mark.parametrize("reward", ["flat", "task"])
@pytest.mark.parametrize("alpha", [1.0, 0.5])
def test_centre_sweeps_equal_q_iteration_by_hand(reward, alpha):
    # 15 buckets: some centre experiences reach the goal and some the wall in one step
    config = replace(TINY, state_buckets=15, reward=reward, alpha=alpha, sampling="centre")
    config = replace(config, experiences=config.experiences_per_sweep)
    world = training_world(config)
    table = make_table(config, world)
    sampler = CellSampler(table, config.sampling)
    rng = np.random.default_rng(0)
    for _ in range(40):
        sweep(table, sampler, world, rng)
    expected = centre_model_q_iteration(config, 40)
    np.testing.assert_allclose(table.q.reshape(expected.shape), expected, rtol=0, atol=1e-12)
    assert expected.max() > 0.05 and expected.min() < -0.5  # the goal's and the wall's


def test_uniform_samples_start_in_their_own_cells():
    config = replace(TINY, state_buckets=7, action_buckets=5)
    table = make_table(config, training_world(config))
    cell_ids(table)
    x, v, a = CellSampler(table, "uniform").sample(np.random.default_rng(3))
    found = table.predict(np.column_stack([x.ravel(), v.ravel()]), a.reshape(-1, 1)).values
    np.testing.assert_array_equal(found, np.arange(table.q.size))
    assert x.std(axis=1).min() > 0 and a.std(axis=0).min() > 0  # spread within the cells


def test_state_cells_are_the_buckets_by_hand():
    config = replace(TINY, state_buckets=9)
    world = training_world(config)
    table = make_table(config, world)
    rng = np.random.default_rng(5)
    x = np.concatenate([rng.uniform(world.low[0], world.high[0], 200), world.low[:1], [0.5]])
    v = np.concatenate([rng.uniform(-0.07, 0.07, 200), [-0.07], [0.07]])
    span = world.high - world.low
    expected = [
        bucket(xi, world.low[0], span[0], 9) * 9 + bucket(vi, world.low[1], span[1], 9)
        for xi, vi in zip(x, v, strict=True)
    ]
    np.testing.assert_array_equal(table.state_cells(np.column_stack([x, v])), expected)


def test_flat_score_pays_one_an_arrival_less_the_wall_hits():
    config = replace(TINY, state_buckets=30, action_buckets=5, experiences=30 * 30 * 5 * 40)
    found = train(config, seed=0, report=lambda line: None).curve[-1]
    assert found["flat_reward"] == pytest.approx(found["success"] / 100 - found["wall_hits"])


def test_an_untrained_table_drives_left_as_table_7_1s_always_left():
    config = TabularConfig()
    table = make_table(config, training_world(config))
    table.visited[:] = True  # every value 0: ties go to the lowest bucket, full left
    found = evaluate_both(table)
    always_left = TABLE_7_1["always_left"]
    assert found["success"] == always_left.success_percent
    assert found["reward"] == pytest.approx(always_left.mean_reward, abs=0.005)


@pytest.mark.parametrize("seed", [0, 1])
def test_sampled_experiences_learn_to_climb(seed):
    """A coarser table (50 x 50 states, 11 actions, 300 sweeps) beats always-right."""
    config = TabularConfig(
        experiences=300 * 50 * 50 * 11, state_buckets=50, action_buckets=11, checkpoints=1
    )
    found = train(config, seed, report=lambda line: None).curve[-1]
    always_right = TABLE_7_1["always_right"]
    assert found["success"] >= 95.0
    assert found["steps"] < always_right.mean_steps - 5
    assert found["reward"] > always_right.mean_reward + 0.1


def test_checkpoints_are_log_spaced_and_end_at_the_last_sweep():
    config = replace(TINY, experiences=TINY.experiences_per_sweep * 1000, checkpoints=4)
    lines = []
    result = train(config, seed=0, report=lines.append)
    assert [row["sweeps"] for row in result.curve] == [1, 10, 100, 1000]
    assert [row["experiences"] for row in result.curve] == [48, 480, 4800, 48000]
    assert sum("sweep" in line and "of 1000" in line for line in lines) >= 15  # progress


@pytest.mark.parametrize(
    ("field", "value", "named"),
    [
        ("experiences", 99, "--experiences"),
        ("alpha", 0.0, "--alpha"),
        ("gamma", 1.0, "--gamma"),
        ("state_buckets", 0, "--state-buckets"),
        ("reward", "sparse", "reward"),
        ("sampling", "corner", "sampling"),
    ],
)
def test_bad_configuration_names_the_value_and_the_fix(field, value, named):
    with pytest.raises(ValueError, match=named):
        replace(TabularConfig(), **{field: value})


@pytest.mark.parametrize("text", ["many", "1.5e3x", "2.5", "inf"])
def test_experiences_must_be_a_whole_number(text):
    with pytest.raises(argparse.ArgumentTypeError, match="1e9"):
        whole_number(text)


def test_cli_writes_json_and_plot(tmp_path, capsys):
    figures_path, plot_path = tmp_path / "tabular.json", tmp_path / "tabular.png"
    argv = ["bench", "mountain-car-tabular", "--state-buckets", "20", "--action-buckets", "3"]
    argv += ["--experiences", "1.2e5", "--checkpoints", "3", "--reward", "task"]
    argv += ["--json", str(figures_path), "--plot", str(plot_path)]
    assert main(argv) == 0
    figures = json.loads(figures_path.read_text())
    assert [row["sweeps"] for row in figures["curve"]] == [1, 10, 100]
    assert figures["final"] == figures["curve"][-1]
    assert figures["config"]["reward"] == "task" and figures["config"]["state_buckets"] == 20
    assert figures["reference"]["table_7_1_q_learning"]["reward"] == 0.54
    assert plot_path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    out = capsys.readouterr().out
    assert "table 7.1's Q-learning" in out
    # the command line says where both files went, once each
    assert out.count(f"plot written to {plot_path}") == 1
    assert out.count(f"figures written to {figures_path}") == 1


def test_cli_too_few_experiences_exits_2_naming_the_fix(capsys):
    assert main(["bench", "mountain-car-tabular", "--experiences", "1000"]) == 2
    assert "--experiences 1e9" in capsys.readouterr().err


def test_the_wall_and_goal_rewards_are_the_tasks():
    assert training_world(replace(TINY, reward="flat")) == MountainCarParams(flat_goal_reward=True)
    assert training_world(replace(TINY, reward="task")) == MountainCarParams()
