"""The line-car, corridor and obstacle experiments (Smart 2002, 7.2-7.4) on small budgets."""

from __future__ import annotations

import json
from argparse import Namespace
from dataclasses import replace
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from learner.experiments.benches import all_benches
from learner.experiments.line_car import LineCarProtocol, run_seed, table_rows
from learner.experiments.robot_tasks import (
    ACTION_WEIGHT,
    HEADING_WEIGHT,
    LEARNERS,
    additions_label,
    corridor_protocol,
    corridor_setup,
    make_agent,
    make_hedger,
    obstacles_protocol,
    obstacles_setup,
    run_experiment,
    summarize_curves,
)
from learner.experiments.runner import evaluate_greedy, run_learning_episode
from learner.experiments.seeds import seeds_label
from learner.hedger import Hedger, HedgerParams
from learner.jaql import Actor, JaqlAgent, JaqlParams, Phase
from server.cli import main
from sim.corridor import CorridorEnv
from sim.obstacles import ObstaclesEnv

STAND_STILL = -10.0  # line-car: a = 0 from p = 1 for 200 steps pays -(1^2) * 0.05 * 200


# ---- line-car (7.2) -------------------------------------------------------------------
@pytest.mark.slow
def test_line_car_learning_keeps_the_car_in_the_box():
    # Over twelve seeds with a low bar, not one seed: this early, learning is noisy, and which
    # seeds stay in the box changes with the last bits of floating point (the same code gave
    # 2 and 3 of seeds 0-3 on two machines). Measured with the bench's settings after 12
    # runs: 9 of seeds 0-11 stay in the box and beat standing still; after 6, 4 of them.
    stayed = 0
    for seed in range(12):
        curve = run_seed(seed, LineCarProtocol(runs=12, evaluate_every=12))
        before, after = curve[0], curve[-1]
        # Greedy on an empty value function drives the car out of the box (the -50 exit).
        assert before["steps"] < 200 and before["reward"] < -50
        if after["steps"] == 200:  # inside for all 200 steps
            assert after["reward"] < -1.4  # never better than the optimum
            stayed += after["reward"] > STAND_STILL  # better than a = 0 from p = 1
    assert stayed >= 4


def test_line_car_bounds_are_three_sample_standard_deviations():
    rows = dict((method, ours) for method, ours, _ in table_rows([-3.0, -4.0, -5.0], -1.42))
    assert rows["JAQL"].split() == ["-4.00", "±", "3.00"]
    assert float(rows["Optimal"]) == pytest.approx(-1.42)


# ---- corridor (7.3) -------------------------------------------------------------------
def test_corridor_phase_two_falls_back_on_the_example_policy_where_hedger_does_not_know():
    protocol = corridor_protocol("policy", demonstrations=1, runs=1, evaluate_every=5)
    result = run_experiment(0, protocol)
    assert result.curve == []  # no evaluation within 1 + 1 runs
    assert len(result.demonstration_steps) == 1
    # One demonstration leaves HEDGER unsure almost everywhere: the example policy acts.
    assert result.actors.get(Actor.FALLBACK.value, 0) > 0
    assert Actor.SUPPLIED.value not in result.actors  # phase two: the learner is in charge


def test_corridor_fallback_gives_the_supplied_action_on_an_empty_value_function():
    protocol = corridor_protocol("policy")
    setup = corridor_setup(0, protocol)
    agent = make_agent(setup, make_hedger(setup, protocol), protocol, seed=0)
    observation, _ = setup.env.reset(options={"evaluation": 1})
    decision = agent.decide(observation)
    assert decision.actor == Actor.FALLBACK
    np.testing.assert_allclose(decision.action, setup.supplied_policy(observation))


def test_joystick_corridor_has_no_fallback_policy():
    setup = corridor_setup(0, corridor_protocol("demo"))
    assert setup.supplied_policy is None
    assert corridor_protocol("demo").demonstrations == 10
    assert corridor_protocol("policy").demonstrations == 30


def test_example_noise_reaches_the_demonstrator_and_the_fallback():
    setup = corridor_setup(0, corridor_protocol("policy", example_noise=0.3))
    assert setup.demonstrator.turn_noise == 0.3
    assert setup.supplied_policy.turn_noise == 0.3
    assert corridor_setup(0, corridor_protocol("policy")).demonstrator.turn_noise == 0.0


def test_bad_example_noise_is_refused_with_the_fix():
    with pytest.raises(ValueError, match=r"got -0\.2"):
        corridor_protocol("policy", example_noise=-0.2)
    with pytest.raises(ValueError, match="use it with --phase-one policy"):
        corridor_protocol("demo", example_noise=0.3)
    with pytest.raises(ValueError, match="use it with --phase-one policy"):
        obstacles_protocol(1, example_noise=0.3)


def test_plot_titles_name_our_additions_and_only_those_switched_on():
    assert additions_label(corridor_protocol("policy")) == ""
    noisy = corridor_protocol("policy", example_noise=0.3, trace_decay=0.9)
    assert additions_label(noisy) == ", turn noise 0.3, lambda 0.9"
    assert additions_label(obstacles_protocol(0, explore_hold=10)) == (
        ", exploration held 10 steps"
    )


def test_example_noise_option_reaches_the_json(tmp_path):
    path = tmp_path / "corridor.json"
    argv = ["bench", "corridor", "--phase-one", "policy", "--seeds", "1", "--workers", "1"]
    small = ["--demonstrations", "1", "--runs", "0", "--evaluate-every", "1"]
    assert main([*argv, *small, "--example-noise", "0.25", "--json", str(path)]) == 0
    assert json.loads(path.read_text())["config"]["example_noise"] == 0.25


# ---- obstacles (7.4) ------------------------------------------------------------------
@pytest.mark.parametrize(
    ("learner", "lwa", "confident_first", "k"),
    [
        ("hedger", True, False, 10),
        ("hedger-default", False, False, 10),
        ("hedger-confident", True, True, 10),
        ("hedger-default-k30", False, True, 30),
    ],
)
def test_robot_learner_variants_set_their_switches(learner, lwa, confident_first, k):
    protocol = obstacles_protocol(0, learner=learner)
    hedger = make_hedger(obstacles_setup(0, protocol), protocol)
    params = hedger.params
    assert (params.use_lwa, params.prefer_confident, params.k) == (lwa, confident_first, k)


def test_fixed_bandwidth_variant_is_hedger_confident_but_for_the_bandwidth():
    protocols = [
        corridor_protocol("policy", learner=name)
        for name in ("hedger-confident", "hedger-confident-fixed")
    ]
    confident, fixed = (make_hedger(corridor_setup(0, p), p).params for p in protocols)
    assert confident.auto_bandwidth and not fixed.auto_bandwidth
    assert replace(fixed, auto_bandwidth=True) == confident


@pytest.mark.parametrize("n_obstacles", [0, 1])
def test_action_weight_variant_stretches_only_the_action_axis(n_obstacles):
    """hedger-default-k30-a3 is hedger-default-k30 with the action's distance counted 3 times."""
    plain, weighted = (
        make_hedger(obstacles_setup(0, p), p)
        for p in (
            obstacles_protocol(n_obstacles, learner=name)
            for name in ("hedger-default-k30", "hedger-default-k30-a3")
        )
    )
    dims = 2 + 2 * n_obstacles
    assert weighted.params.input_weights == (1.0,) * dims + (3.0,)
    assert plain.params.input_weights is None
    assert LEARNERS["hedger-default-k30-a3"][ACTION_WEIGHT] == 3.0  # not consumed by a build
    state = (plain.state_low + plain.state_high) / 2
    actions = np.array([[-0.5], [0.3]])
    states = np.tile(state, (2, 1))
    a, b = plain.scale(states, actions), weighted.scale(states, actions)
    np.testing.assert_allclose(b[:, :dims], a[:, :dims])
    np.testing.assert_allclose(np.diff(b[:, dims]), 3 * np.diff(a[:, dims]))


@pytest.mark.parametrize("n_obstacles", [0, 1, 2])
def test_heading_weight_variant_stretches_only_the_heading_axes(n_obstacles):
    """hedger-default-k30-h5 is hedger-default-k30 with every heading's distance counted 5
    times: the goal heading (feature 1) and each obstacle slot's (features 3 and 5)."""
    protocols = [
        obstacles_protocol(n_obstacles, learner=name)
        for name in ("hedger-default-k30", "hedger-default-k30-h5")
    ]
    plain, weighted = (make_hedger(obstacles_setup(0, p), p) for p in protocols)
    assert LEARNERS["hedger-default-k30-h5"][HEADING_WEIGHT] == 5.0  # not consumed by a build
    headings = [1, 3, 5][: 1 + n_obstacles]
    rng = np.random.default_rng(0)
    states = rng.uniform(plain.state_low, plain.state_high, size=(2, plain.state_low.size))
    actions = np.array([[-0.5], [0.3]])
    a, b = plain.scale(states, actions), weighted.scale(states, actions)
    ratio = np.diff(b, axis=0)[0] / np.diff(a, axis=0)[0]
    expected = np.ones(a.shape[1])
    expected[headings] = 5.0
    np.testing.assert_allclose(ratio, expected)


def test_heading_features_are_the_angles_of_each_world():
    """The indices a heading weight applies to are the observation's angles: the corridor's
    bearing in [-pi/2, pi/2], the goal heading in [-pi/2, 3 pi/2), obstacle headings in
    [0, pi]; every other feature is a distance, from 0."""
    worlds = [CorridorEnv(), *(ObstaclesEnv(n_obstacles=n) for n in (0, 1, 2))]
    for env in worlds:
        space = env.observation_space
        angles = set(env.heading_features)
        for i in range(space.shape[0]):
            span = (space.low[i], space.high[i])
            is_angle = span in {(-np.pi / 2, np.pi / 2), (-np.pi / 2, 1.5 * np.pi), (0, np.pi)}
            assert (i in angles) == is_angle, (type(env).__name__, i, span)


@pytest.mark.parametrize("n_obstacles", [0, 1, 2])
def test_obstacle_hedger_covers_the_sentinels_and_has_enough_neighbours(n_obstacles):
    protocol = obstacles_protocol(n_obstacles)
    setup = obstacles_setup(0, protocol)
    hedger = make_hedger(setup, protocol)
    dims = 2 + 2 * n_obstacles + 1
    assert hedger.params.k == max(10, dims + 2)
    assert hedger.params.gamma == 0.9 and setup.supplied_policy is None
    # An empty obstacle slot holds (detection range, pi/2); the goal heading spans
    # [-pi/2, 3 pi/2), wrapping behind the robot.
    sentinel = np.tile([setup.env.params.detection_range, np.pi / 2], n_obstacles)
    assert np.all(hedger.state_low[2:] <= sentinel) and np.all(sentinel <= hedger.state_high[2:])
    assert hedger.state_low[1] == pytest.approx(-np.pi / 2)
    assert hedger.state_high[1] == pytest.approx(1.5 * np.pi)


def test_curve_summary_skips_seeds_without_a_successful_run():
    curves = [
        [{"runs": 5, "phase": 1, "successes": 0, "success": 0.0, "steps": None, "non_default": 1}],
        [{"runs": 5, "phase": 1, "successes": 2, "success": 20.0, "steps": 80.0, "non_default": 3}],
        [{"runs": 5, "phase": 1, "successes": 4, "success": 40.0, "steps": 90.0, "non_default": 5}],
    ]
    (row,) = summarize_curves(curves)
    assert row["successes"] == pytest.approx(2.0) and row["success"] == pytest.approx(20.0)
    assert row["steps"] == pytest.approx(85.0) and row["steps_seeds"] == 2


# ---- bad demonstrations ---------------------------------------------------------------
class Walk(gym.Env):
    """A point on [0, 1] moved 0.05 a per step; +1 and the end on reaching x >= 0.95."""

    def __init__(self) -> None:
        self.observation_space = spaces.Box(0.0, 1.0, (1,), dtype=np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float64)
        self.x, self.t = 0.5, 0

    def reset(self, *, seed=None, options=None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.x, self.t = float((options or {}).get("state", 0.5)), 0
        return np.array([self.x]), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        push = float(np.clip(np.asarray(action, dtype=float).reshape(-1)[0], -1, 1))
        self.x = float(np.clip(self.x + 0.05 * push, 0.0, 1.0))
        self.t += 1
        done = self.x >= 0.95
        info = {"reached_goal": done}
        return np.array([self.x]), float(done), done, (not done) and self.t >= 200, info


class WrongWayFirst:
    """Drives slowly the wrong way to the far wall, then to the goal: most steps are wrong."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.begin_episode()

    def begin_episode(self) -> None:
        self.backwards = True
        self.slow, self.fast = self.rng.uniform(0.2, 0.4), self.rng.uniform(0.5, 1.0)

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        if observation[0] <= 0.05:
            self.backwards = False
        push = -self.slow if self.backwards else self.fast
        return np.clip([push + self.rng.normal(0.0, 0.05)], -1.0, 1.0)


def test_bad_demonstrations_still_teach_a_policy_better_than_the_demonstrator():
    params = HedgerParams(gamma=0.9, reward_bounds=(0.0, 1.0), horizon=200, **LEARNERS["hedger"])
    hedger = Hedger([0.0], [1.0], [-1.0], [1.0], params)
    agent = JaqlAgent(hedger, [-1.0], [1.0], np.random.default_rng(0), JaqlParams())
    demonstrator, env, start = WrongWayFirst(np.random.default_rng(1)), Walk(), {"state": 0.5}
    shown = [
        run_learning_episode(env, agent, Phase.ONE, 200, demonstrator=demonstrator, options=start)
        for _ in range(5)
    ]
    assert all(run.success for run in shown)
    wrong = sum(run.steps for run in shown)
    learned = evaluate_greedy(Walk, hedger, [start], 200).result
    assert learned.success[0]
    # The demonstrator needs 47 to 74 steps from x = 0.5; going straight needs 9.
    assert learned.steps[0] < min(run.steps for run in shown) < wrong / len(shown)


# ---- the benches ----------------------------------------------------------------------
SHORT_HOMING_BENCH = ["bench", "obstacles", "--obstacles", "0", "--learner", "hedger-default"]
SHORT_HOMING_BENCH += ["--demonstrations", "2", "--runs", "0", "--evaluate-every", "2"]
"""Two joystick runs and one evaluation: seconds, not minutes."""


def test_the_task_benches_are_registered():
    names = {bench.name for bench in all_benches()}
    assert {"line-car", "corridor", "obstacles"} <= names


@pytest.mark.slow
def test_obstacles_bench_runs_and_writes_its_figures(tmp_path, capsys):
    path = tmp_path / "homing.json"
    code = main([*SHORT_HOMING_BENCH, "--seeds", "1", "--workers", "1", "--json", str(path)])
    assert code == 0
    figures = json.loads(path.read_text())
    (point,) = figures["curve"]
    assert point["runs"] == 2 and point["phase"] == 1
    oracle = figures["references"]["oracle (true pose), 10 evaluation starts"]
    assert oracle["success"] == 100.0
    assert "reached goal" in capsys.readouterr().out


@pytest.mark.slow
def test_first_seed_runs_the_later_seeds(tmp_path):
    # --first-seed 3 --seeds 1 is seed 3 of a longer run: the same curve as run_experiment(3).
    path = tmp_path / "homing.json"
    code = main([*SHORT_HOMING_BENCH, "--seeds", "1", "--first-seed", "3", "--json", str(path)])
    assert code == 0
    figures = json.loads(path.read_text())
    assert figures["config"]["first_seed"] == 3
    protocol = obstacles_protocol(
        0, learner="hedger-default", demonstrations=2, runs=0, evaluate_every=2
    )
    direct = run_experiment(3, protocol)
    (point,) = direct.curve
    (summary,) = figures["curve"]
    # Seed 0 differs on every figure checked here (7 of 10 against seed 3's 8; its two
    # demonstrations take 83 and 76 steps against 78 and 85), so ignoring --first-seed fails.
    assert summary["successes"] == point["successes"] and summary["steps"] == point["steps"]
    demonstrations = figures["references"]["demonstrations: joystick stand-in"]
    assert demonstrations["best_steps"] == min(direct.demonstration_steps)


def test_negative_first_seed_is_refused(capsys):
    code = main(["bench", "obstacles", "--first-seed", "-1"])
    assert code == 2
    assert "--first-seed must be >= 0, got -1" in capsys.readouterr().err


def test_line_car_k_below_the_inputs_plus_two_is_refused():
    with pytest.raises(ValueError, match="k must be >= 5"):
        LineCarProtocol(k=4)


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"epsilon": 1.5}, "epsilon must be in \\[0, 1\\], got 1.5; e.g. --epsilon 0.1"),
        ({"epsilon": -0.1}, "epsilon must be in \\[0, 1\\], got -0.1"),
        ({"sigma": -1.0}, "sigma must be >= 0 \\[m/s\\^2\\], got -1.0; e.g. --sigma 0.1"),
        ({"sigma": float("nan")}, "sigma must be >= 0"),
        ({"explore_hold": 0}, "explore_hold must be a whole number .* --explore-hold 5"),
    ],
)
def test_line_car_bad_exploration_is_refused(settings, message):
    with pytest.raises(ValueError, match=message):
        LineCarProtocol(**settings)


def test_line_car_exploration_options_reach_the_protocol(tmp_path):
    # The JSON's config is the protocol the seeds ran, and its final reward is run_seed's
    # under that protocol: a bench that dropped the options would run epsilon 0.1.
    path = tmp_path / "line.json"
    argv = ["bench", "line-car", "--runs", "2", "--evaluate-every", "2", "--seeds", "1"]
    options = ["--epsilon", "0.6", "--sigma", "0.7", "--explore-hold", "3", "--workers", "1"]
    assert main([*argv, *options, "--json", str(path)]) == 0
    figures = json.loads(path.read_text())
    config = figures["config"]
    assert (config["epsilon"], config["sigma"], config["explore_hold"]) == (0.6, 0.7, 3)
    explored = LineCarProtocol(runs=2, evaluate_every=2, epsilon=0.6, sigma=0.7, explore_hold=3)
    assert figures["final_rewards"] == [run_seed(0, explored)[-1]["reward"]]


def test_held_out_seeds_are_named_in_plot_titles():
    assert seeds_label(Namespace(seeds=5, first_seed=0)) == "5 seeds"
    assert seeds_label(Namespace(seeds=10, first_seed=10)) == "seeds 10-19"
    assert seeds_label(Namespace(seeds=1, first_seed=8)) == "seed 8"
    assert seeds_label(Namespace(seeds=1, first_seed=0)) == "1 seed"


def test_line_car_first_seed_runs_that_seed_alone(tmp_path):
    # --first-seed 2 --seeds 1 is seed 2 of a longer run: run_seed(2) itself, whose total
    # differs from seed 0's (so ignoring --first-seed fails).
    path = tmp_path / "line.json"
    argv = ["bench", "line-car", "--runs", "3", "--evaluate-every", "3", "--seeds", "1"]
    assert main([*argv, "--first-seed", "2", "--workers", "1", "--json", str(path)]) == 0
    figures = json.loads(path.read_text())
    assert figures["config"]["first_seed"] == 2
    protocol = LineCarProtocol(runs=3, evaluate_every=3)
    assert figures["final_rewards"] == [run_seed(2, protocol)[-1]["reward"]]
    assert figures["final_rewards"] != [run_seed(0, protocol)[-1]["reward"]]


def test_trace_decay_reaches_the_robot_agent_and_bad_values_are_refused():
    protocol = obstacles_protocol(0, trace_decay=0.9)
    setup = obstacles_setup(0, protocol)
    agent = make_agent(setup, make_hedger(setup, protocol), protocol, 0)
    assert agent.params.trace_decay == 0.9
    with pytest.raises(ValueError, match=r"trace_decay must be in \[0, 1\], got 1\.5"):
        obstacles_protocol(0, trace_decay=1.5)


def test_explore_hold_reaches_the_robot_agent_and_bad_values_name_the_option(capsys):
    protocol = obstacles_protocol(0, explore_hold=4)
    setup = obstacles_setup(0, protocol)
    assert make_agent(setup, make_hedger(setup, protocol), protocol, 0).params.explore_hold == 4
    argv = ["bench", "obstacles", "--obstacles", "0", "--seeds", "1", "--workers", "1"]
    assert main([*argv, "--explore-hold", "0"]) == 2
    assert "got 0; e.g. --explore-hold 5" in capsys.readouterr().err


def test_mountain_car_trace_decay_reaches_the_json_and_bad_values_name_the_option(tmp_path, capsys):
    path = tmp_path / "car.json"
    argv = ["bench", "mountain-car", "--runs", "1", "--seeds", "1", "--workers", "1"]
    assert main([*argv, "--trace-decay", "0.5", "--json", str(path)]) == 0
    assert json.loads(path.read_text())["config"]["trace_decay"] == 0.5
    assert main([*argv, "--trace-decay", "-0.1"]) == 2
    assert (
        "trace_decay must be in [0, 1], got -0.1; e.g. --trace-decay 0.9" in capsys.readouterr().err
    )
