"""Figures 7.21-7.23 probes (learner/experiments/obstacle_values.py) against hand geometry and
HEDGERs filled from known Q surfaces."""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
import pytest

from learner.experiments.obstacle_values import (
    ACTIONS,
    BEARINGS,
    DISTANCES,
    NOTHING_IN_VIEW,
    at_bearing,
    check_arguments,
    checks,
    greedy_turn,
    oracle_figures,
    probe_views,
    straight_ahead,
    train_and_probe,
)
from learner.experiments.robot_tasks import obstacles_protocol
from learner.hedger import Hedger, HedgerParams
from server.cli import main
from sim.obstacles import ObstaclesEnv


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(3)


@pytest.mark.parametrize(
    ("bearing", "ahead", "left"),
    [
        (90, 0.5, 0.0),
        (0, 0.0, -0.5),
        (180, 0.0, 0.5),
        (45, 0.5 / math.sqrt(2), -0.5 / math.sqrt(2)),
    ],
)
def test_bearings_follow_the_dissertations_convention(bearing, ahead, left):
    probe = at_bearing(bearing)
    assert probe.ahead == pytest.approx(ahead, abs=1e-12)
    assert probe.left == pytest.approx(left, abs=1e-12)


def test_views_see_the_goal_two_metres_straight_ahead(rng):
    views = probe_views(straight_ahead(0.8), 3, rng)
    assert views.shape == (3, 4)
    np.testing.assert_allclose(views[:, 0], 2.0, atol=1e-12)  # odometry: the pose itself
    np.testing.assert_allclose(views[:, 1], math.pi / 2, atol=1e-12)


@pytest.mark.parametrize("distance", [0.5, 1.0, 1.5])
def test_the_laser_finds_a_cylinder_straight_ahead_where_it_was_put(rng, distance):
    views = probe_views(straight_ahead(distance), 4, rng)
    np.testing.assert_allclose(views[:, 2], distance, atol=0.05)
    np.testing.assert_allclose(views[:, 3], math.pi / 2, atol=0.06)


@pytest.mark.parametrize("bearing", [20, 60, 120, 160])
def test_the_laser_finds_a_cylinder_at_its_bearing(rng, bearing):
    views = probe_views(at_bearing(bearing), 4, rng)
    np.testing.assert_allclose(views[:, 2], 0.5, atol=0.05)
    np.testing.assert_allclose(np.degrees(views[:, 3]), bearing, atol=6.0)


def test_nothing_in_view_is_the_worlds_no_detection_sentinel(rng):
    views = probe_views(NOTHING_IN_VIEW, 3, rng)
    sentinel = [ObstaclesEnv().params.detection_range, math.pi / 2]
    np.testing.assert_array_equal(views[:, 2:], np.tile(sentinel, (3, 1)))


def filled_hedger(best_turn, rng: np.random.Generator, distance_range) -> Hedger:
    """A HEDGER holding Q = -(a - best_turn(d, h))^2 around the probes' robot pose, with d and
    h the obstacle's distance and heading: its greedy turn should be best_turn."""
    env = ObstaclesEnv(n_obstacles=1)
    space = env.observation_space
    params = HedgerParams(k=12, auto_bandwidth=False, bandwidth=0.3, reward_bounds=(-1.0, 1.0))
    hedger = Hedger(space.low, space.high, [-1.0], [1.0], params)
    n = 6000
    goal = np.column_stack([rng.uniform(1.9, 2.1, n), rng.uniform(1.45, 1.7, n)])
    distance = rng.uniform(*distance_range, n)
    heading = rng.uniform(0.0, math.pi, n)
    action = rng.uniform(-1.0, 1.0, n)
    values = -((action - best_turn(distance, heading)) ** 2) * 0.05
    for state, a, value in zip(
        np.column_stack([goal, distance, heading]), action, values, strict=True
    ):
        hedger.add_point(state, [a], float(value))
    return hedger


def test_the_greedy_turn_against_bearing_recovers_a_known_surface(rng):
    def best_turn(distance, heading):
        return 0.8 * np.cos(heading)

    hedger = filled_hedger(best_turn, np.random.default_rng(0), (0.35, 0.65))
    for bearing in (10, 50, 90, 130, 170):
        views = probe_views(at_bearing(bearing), 3, rng)
        expected = float(np.mean(best_turn(views[:, 2], views[:, 3])))
        assert greedy_turn(hedger, views) == pytest.approx(expected, abs=0.12), bearing


def test_the_greedy_turn_against_distance_recovers_a_known_surface(rng):
    def best_turn(distance, heading):
        return 1.1 - distance / 2

    hedger = filled_hedger(best_turn, np.random.default_rng(1), (0.3, 2.0))
    for distance in (0.5, 1.0, 1.4, 1.8):
        views = probe_views(straight_ahead(distance), 3, rng)
        expected = float(np.mean(best_turn(views[:, 2], views[:, 3])))
        assert greedy_turn(hedger, views) == pytest.approx(expected, abs=0.12), distance


def test_checks_by_hand():
    clear = -((ACTIONS - 0.2) ** 2)  # peaks at 0.2
    blocked = np.where(np.abs(ACTIONS) < 0.3, -1.0, -0.25)
    blocked[ACTIONS == -0.5] = -0.1  # the best turn: 0.9 above straight ahead
    by_distance = np.linspace(0.9, 0.1, len(DISTANCES))
    by_bearing = np.zeros(len(BEARINGS))
    by_bearing[BEARINGS == 0], by_bearing[BEARINGS == 180] = 0.1, -0.3
    by_bearing[(BEARINGS >= 30) & (BEARINGS <= 80)] = -0.6
    by_bearing[(BEARINGS >= 100) & (BEARINGS <= 150)] = 0.4
    by_bearing[BEARINGS == 90] = 1.0
    point = {
        "clear": clear.tolist(),
        "blocked": blocked.tolist(),
        "turn_by_distance": by_distance.tolist(),
        "turn_clear": 0.05,
        "greedy_by_bearing": by_bearing.tolist(),
    }
    found = checks([point])
    assert found["best_clear_action"] == pytest.approx(0.2)
    assert found["blocked_turn_gain"] == pytest.approx(0.9)
    assert found["near_far_turn"] == pytest.approx(0.8)
    assert found["clear_turn"] == pytest.approx(0.05)
    assert found["side_turn"] == pytest.approx(0.2)
    ahead = (BEARINGS >= 70) & (BEARINGS <= 110)  # 70, 80: -0.6; 90: 1.0; 100, 110: 0.4
    assert found["ahead_turn"] == pytest.approx(np.abs(by_bearing[ahead]).mean())
    assert found["right_of_ahead"] == pytest.approx(-0.6)
    assert found["left_of_ahead"] == pytest.approx(0.4)


def _args(**changes) -> argparse.Namespace:
    settings = {
        "seeds": 1,
        "first_seed": 0,
        "workers": 1,
        "scans": 1,
        "demonstrations": 1,
        "at": [0, 5],
    }
    return argparse.Namespace(**{**settings, **changes})


@pytest.mark.parametrize(
    ("change", "named"),
    [
        ({"seeds": 0}, "--seeds"),
        ({"first_seed": -1}, "--first-seed"),
        ({"scans": 0}, "--scans"),
        ({"demonstrations": 0}, "--demonstrations"),
        ({"at": [0, -1]}, "--at"),
        ({"at": [5, 5]}, "--at"),
    ],
)
def test_bad_arguments_name_the_value_and_the_fix(change, named):
    with pytest.raises(ValueError, match=named):
        check_arguments(_args(**change))


def test_cli_writes_the_three_figures(tmp_path, capsys):
    figures_path, plot_path = tmp_path / "values.json", tmp_path / "values.png"
    argv = ["bench", "obstacle-values", "--seeds", "1", "--workers", "1", "--scans", "1"]
    argv += ["--demonstrations", "2", "--at", "1", "0"]
    argv += ["--json", str(figures_path), "--plot", str(plot_path)]
    assert main(argv) == 0
    figures = json.loads(figures_path.read_text())
    assert [row["runs"] for row in figures["checkpoints"]] == [0, 1]
    for row in figures["checkpoints"]:
        assert len(row["clear"]) == len(row["blocked"]) == len(ACTIONS)
        assert len(row["turn_by_distance"]) == len(DISTANCES)
        assert all(0.0 <= a <= 1.0 for a in row["turn_by_distance"])
        assert len(row["greedy_by_bearing"]) == len(BEARINGS)
        assert all(-1.0 <= a <= 1.0 for a in row["greedy_by_bearing"])
    assert len(figures["oracle"]["greedy_by_bearing"]) == len(BEARINGS)
    seed = figures["per_seed"][0]
    assert figures["checkpoints"][0]["clear"] == seed[0]["clear"]  # one seed: the mean is it
    assert figures["config"]["demonstrations"] == 2 and figures["config"]["n_obstacles"] == 1
    assert plot_path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "7.23 greedy by bearing" in capsys.readouterr().out


def test_cli_bad_scans_exits_2(capsys):
    assert main(["bench", "obstacle-values", "--scans", "0"]) == 2
    assert "--scans" in capsys.readouterr().err


def test_the_oracle_reference_follows_its_tangent_rule():
    oracle = oracle_figures()
    assert oracle["turn_clear"] == 0.0  # nothing to avoid: it faces the goal already
    by_distance = dict(zip(DISTANCES.tolist(), oracle["turn_by_distance"], strict=True))
    # 50 cm ahead the safe tangent lies arcsin(safe / 0.5) off the goal: times gain 2, > 1
    assert by_distance[0.5] == 1.0
    # beyond 1.5 m the rule ignores the cylinder
    assert by_distance[1.6] == by_distance[1.8] == 0.0
    by_bearing = dict(zip(BEARINGS.tolist(), oracle["greedy_by_bearing"], strict=True))
    assert by_bearing[80] == 1.0 and by_bearing[100] == -1.0  # away from the cylinder's side
    assert by_bearing[0] == pytest.approx(0.0, abs=1e-9)  # beside the robot: no turn


def test_first_seed_runs_that_seed_alone(tmp_path):
    # --first-seed 2 --seeds 1 is seed 2 of a longer run: train_and_probe(2) itself, which
    # differs from seed 0's (so ignoring --first-seed fails).
    path = tmp_path / "values.json"
    argv = ["bench", "obstacle-values", "--seeds", "1", "--first-seed", "2", "--workers", "1"]
    argv += ["--scans", "1", "--demonstrations", "2", "--at", "0", "--json", str(path)]
    assert main(argv) == 0
    figures = json.loads(path.read_text())
    assert figures["config"]["first_seed"] == 2
    protocol = obstacles_protocol(1, learner="hedger-confident", demonstrations=2, runs=0)
    seed_two = json.loads(json.dumps(train_and_probe(2, protocol, [0], 1)))
    assert figures["per_seed"][0] == seed_two
    assert seed_two != json.loads(json.dumps(train_and_probe(0, protocol, [0], 1)))
