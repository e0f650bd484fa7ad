"""Homing with random actions (Smart 2002, 7.4.2, table 7.4): kinematics, arrivals, statistics."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from learner.experiments.homing_random import (
    NEVER,
    HomingRandomProtocol,
    action_draw,
    arc_steps,
    first_arrivals,
    gaussian_draw,
    run,
    run_cells,
    summarise,
)
from server.cli import main
from sim.robot.geometry import Geometry
from sim.robot.kinematics import KinematicsParams, move, wrap_angle

SPEED, PERIOD = 0.1, 1.0 / 3.0  # 7.4's robot: 0.1 m/s, one decision every 1/3 s


def stand_still(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    """Zero rotation: the robot drives straight at the goal."""
    return np.zeros(shape)


# ---- kinematics ---------------------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_arc_steps_match_the_per_robot_move(seed):
    # Oracle: the repo's own per-robot exact-arc move (8 sub-steps, no walls to hit).
    rng = np.random.default_rng(seed)
    steps, runs = 120, 4
    rates = rng.uniform(-1.0, 1.0, size=(steps, runs))
    rates[3] = 0.0  # a straight step, the special case of integrate_pose
    rates[4] = 1e-12  # and a nearly straight one
    position = rng.normal(size=runs) + 1j * rng.normal(size=runs)
    theta = rng.uniform(-np.pi, np.pi, size=runs)
    positions, headings = arc_steps(position, np.exp(1j * theta), rates, SPEED, PERIOD)
    for run_index in range(runs):
        pose = np.array([position[run_index].real, position[run_index].imag, theta[run_index]])
        for step in range(steps):
            motion = move(pose, SPEED, rates[step, run_index], Geometry(), KinematicsParams())
            assert not motion.collided
            pose = motion.pose
            ours = positions[step, run_index]
            assert abs(pose[0] - ours.real) < 1e-9 and abs(pose[1] - ours.imag) < 1e-9
            turn = wrap_angle(pose[2] - np.angle(headings[step, run_index]))
            assert abs(float(turn)) < 1e-9


def test_arc_steps_turn_in_place_of_a_full_circle():
    # 2 pi / (1 rad/s * 1/3 s) is not whole; 18 steps of 1/3 rad turn 6 rad: heading e^(6i).
    rates = np.ones((18, 1))
    _, headings = arc_steps(
        np.zeros(1, dtype=complex), np.ones(1, dtype=complex), rates, 0.1, PERIOD
    )
    assert abs(headings[-1, 0] - np.exp(6j)) < 1e-12


# ---- first arrivals -----------------------------------------------------------------------
@pytest.mark.parametrize(
    ("distance", "steps"),
    # ceil((d - 0.2) / (0.1 * 1/3)), worked by hand: 0.81 m / (1/30 m) = 24.3 -> 25,
    # 2.31 * 30 = 69.3 -> 70, 2.87 * 30 = 86.1 -> 87 (off the exact boundary of the strict <).
    [(1.01, 25), (2.51, 70), (3.07, 87)],
)
def test_straight_run_reaches_the_goal_in_the_hand_computed_steps(distance, steps):
    protocol = HomingRandomProtocol(runs=3, max_days=0.01, block_elements=5)  # blocks of 1 step
    arrivals = first_arrivals(distance, stand_still, protocol, np.random.default_rng(0))
    assert arrivals.tolist() == [steps] * 3


def test_a_run_out_of_time_never_arrives():
    # 0.001 days is 259 steps; from 10 m the straight run needs 294.
    protocol = HomingRandomProtocol(runs=2, distances=(10.0,), max_days=0.001)
    assert protocol.max_steps == 259
    arrivals = first_arrivals(10.0, stand_still, protocol, np.random.default_rng(0))
    assert arrivals.tolist() == [NEVER, NEVER]


def test_random_runs_arrive_no_sooner_than_the_straight_line():
    # A period moves the robot at most 1/30 m: from 1 m, 0.8 m takes at least 24 periods.
    protocol = HomingRandomProtocol(runs=200, max_days=0.02, block_elements=997)
    arrivals = first_arrivals(1.0, action_draw("uniform", 0.5), protocol, np.random.default_rng(1))
    reached = arrivals[arrivals != NEVER]
    assert 0 < len(reached) < 200
    assert reached.min() >= 24 and reached.max() <= protocol.max_steps


def test_gaussian_actions_are_clipped_to_the_action_range():
    actions = gaussian_draw(0.8)(np.random.default_rng(0), (20_000, 1))
    assert actions.min() == -1.0 and actions.max() == 1.0
    assert 0.6 < actions.std() < 0.7  # the N(0, 0.8) std, shrunk by the clipping


# ---- statistics ---------------------------------------------------------------------------
def test_summarise_a_tiny_run_by_hand():
    # 10,800 periods of 1/3 s are one hour. Two of four reach the goal, after 1 h and 2 h.
    summary = summarise(np.array([NEVER, 10_800, 21_600, NEVER]), PERIOD)
    assert summary["runs"] == 4 and summary["reached"] == 2 and summary["share"] == 50.0
    # Wilson: (0.5 +- 1.96 sqrt(1/16 + 1.96^2/64)) / (1 + 1.96^2/4) = 0.5 +- 0.350
    assert summary["share_low"] == pytest.approx(15.0, abs=0.05)
    assert summary["share_high"] == pytest.approx(85.0, abs=0.05)
    assert summary["mean_hours"] == pytest.approx(1.5)
    # t(0.975, 1) = 12.706, std([1, 2]) / sqrt(2) = 0.5
    assert summary["mean_hours_ci"] == pytest.approx(6.353, abs=1e-3)
    assert summary["median_hours"] == pytest.approx(1.5)
    assert summary["max_hours"] == pytest.approx(2.0)


def test_summarise_without_a_success_has_no_times():
    summary = summarise(np.array([NEVER, NEVER]), PERIOD)
    assert summary["reached"] == 0 and summary["share"] == 0.0 and summary["share_low"] == 0.0
    assert summary["mean_hours"] is None and summary["median_hours"] is None


def test_cells_of_a_tiny_run_are_consistent_and_reproducible():
    protocol = HomingRandomProtocol(runs=30, max_days=0.01)
    cells = run_cells(protocol, seed=4)
    assert [(c["distribution"], c["distance"]) for c in cells] == [
        (d, x) for d in ("normal", "uniform") for x in (1.0, 2.0, 3.0)
    ]
    for cell in cells:
        assert cell["share"] == pytest.approx(100 * cell["reached"] / 30)
        assert cell["share_low"] <= cell["share"] <= cell["share_high"]
    assert run_cells(protocol, seed=4) == cells


# ---- the bench ----------------------------------------------------------------------------
def test_bench_run_returns_the_figures(tmp_path, capsys):
    png = tmp_path / "figure_7_18.png"
    args = argparse.Namespace(runs=4, seed=0, max_days=0.002, sigma=0.5, plot=str(png))
    figures = run(args)
    assert set(figures) == {"cells", "table_7_4", "figure_7_18_text", "seconds", "config"}
    assert len(figures["cells"]) == 6
    assert {
        "share",
        "share_low",
        "share_high",
        "mean_hours",
        "mean_hours_ci",
        "median_hours",
    } <= set(figures["cells"][0])
    assert figures["table_7_4"]["normal"] == (46.2, 25.0, 18.7)
    assert figures["config"]["max_steps"] == 518 and figures["config"]["sigma"] == 0.5
    assert png.stat().st_size > 0
    assert "table 7.4" in capsys.readouterr().out


def test_cli_writes_json(tmp_path):
    path = tmp_path / "homing.json"
    assert (
        main(["bench", "homing-random", "--runs", "2", "--max-days", "0.001", "--json", str(path)])
        == 0
    )
    figures = json.loads(path.read_text())
    assert figures["config"]["runs"] == 2 and len(figures["cells"]) == 6


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"runs": 0}, "got 0"),
        ({"max_days": -1.0}, "got -1.0"),
        ({"distances": (0.1,)}, "above the goal radius"),
        ({"max_turn_rate": 4.0}, "lower max_turn_rate"),
    ],
)
def test_bad_protocols_say_what_is_wrong(overrides, message):
    with pytest.raises(ValueError, match=message):
        HomingRandomProtocol(**overrides)


def test_cli_reports_a_bad_run_count(capsys):
    assert main(["bench", "homing-random", "--runs", "0"]) == 2
    assert "runs must be >= 1" in capsys.readouterr().err
