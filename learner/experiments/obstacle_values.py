"""What HEDGER learns about one obstacle: action values and greedy turns 2 m from the goal
(Smart 2002, 7.4.3, figures 7.21-7.23).

The robot stands ``GOAL_DISTANCE`` from the goal, facing it. Figure 7.21 is Q against the
action there, with nothing in view and with a cylinder 50 cm straight ahead; figure 7.22 is
the greedy action against the distance of a cylinder straight ahead; figure 7.23 is the
greedy action against the bearing of a cylinder 50 cm away (90 degrees: straight ahead, 0:
on the right). Every probe is a real view: the robot and the cylinder are placed in the
one-obstacle world and the observation comes from its noisy laser and algorithm 10, as the
robot would see it. Each probe averages ``scans`` such views. "Nothing in view" puts the
cylinder behind the robot, outside the laser's forward half-plane, so the obstacle slot holds
the world's no-detection sentinel.

The learner is trained by the obstacle bench's protocol (7.4: joystick stand-in
demonstrations, then phase-two runs); the figures are taken after phase one ("early in
learning", 7.21) and after 15 phase-two runs (7.22 and 7.23), or at the runs ``--at`` names.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from learner.experiments.benches import Bench
from learner.experiments.robot_tasks import (
    LEARNERS,
    RobotProtocol,
    Setup,
    make_agent,
    make_hedger,
    obstacles_protocol,
    obstacles_setup,
)
from learner.experiments.runner import run_learning_episode
from learner.experiments.seeds import add_seed_arguments, seed_range, seeds_label
from learner.experiments.statistics import mean_ci, save_figure
from learner.hedger import Hedger, Source
from learner.jaql import Phase
from learner.show_and_tell import mark_observations
from learner.types import FloatArray
from sim.obstacles import ObstaclesEnv
from sim.policies.homing import OracleHomingController

GOAL_DISTANCE = 2.0
"""[m] Every probe: the robot this far from the goal, pointing straight at it (7.4.3)."""
NEAR_OBSTACLE = 0.5
"""[m] Figure 7.21's blocking cylinder and figure 7.23's, robot centre to cylinder centre."""
ACTIONS = np.linspace(-1.0, 1.0, 41)
"""Figure 7.21's action axis: rotation speed [rad/s], -1 clockwise, +1 counter-clockwise."""
DISTANCES = np.round(np.arange(0.5, 1.81, 0.1), 2)
"""[m] Figure 7.22's axis, robot centre to cylinder centre. Nearer than about 0.41 m the
laser clearance (range - body radius) is under the world's 0.1 m collision limit, so no
experience is ever stored there; from about 1.9 m the laser's 1-degree beams put too few
points on the 10 cm cylinder for algorithm 10 to find it (at 2.0 m it would stand on the
goal)."""
BEARINGS = np.arange(0, 181, 10)
"""[degrees] Figure 7.23's axis, the dissertation's heading convention: 90 straight ahead,
0 on the right, 180 on the left."""
HIDDEN_BEHIND = 1.5
"""[m] "Nothing in view": the cylinder this far behind the robot, outside the laser's view."""
DEFAULT_AT = (0, 15)
"""Phase-two runs after which the figures are taken: 0 is the end of phase one."""
TURN_ACTIONS = 0.5
"""|action| from which figure 7.21's blocked curve counts as turning aside."""


@dataclass(frozen=True)
class Probe:
    """Where the cylinder stands relative to the robot."""

    ahead: float  # [m] along the robot's heading (negative: behind)
    left: float  # [m] to the robot's left


def straight_ahead(distance: float) -> Probe:
    return Probe(distance, 0.0)


def at_bearing(bearing_degrees: float, distance: float = NEAR_OBSTACLE) -> Probe:
    """The cylinder at a bearing of the dissertation's convention (90 ahead, 0 right)."""
    angle = math.radians(bearing_degrees - 90.0)  # from the heading, counter-clockwise
    return Probe(distance * math.cos(angle), distance * math.sin(angle))


NOTHING_IN_VIEW = Probe(-HIDDEN_BEHIND, 0.0)


ROBOT_POSE = (-GOAL_DISTANCE, 0.0, 0.0)
"""Every probe's pose: 2 m west of the goal (at the origin), facing it."""


def layout(probe: Probe) -> dict[str, Any]:
    """Reset options of the one-obstacle world for a probe, beyond the robot's pose."""
    cylinder = [ROBOT_POSE[0] + probe.ahead, ROBOT_POSE[1] + probe.left]
    return {"goal": [0.0, 0.0], "obstacles": [cylinder]}


def probe_views(probe: Probe, scans: int, rng: np.random.Generator) -> FloatArray:
    """``scans`` observations, shape (scans, 4), of the probe's layout through the world's
    own laser and algorithm 10 (show-and-tell's views of a place, 5.5.3)."""
    return mark_observations(
        lambda: ObstaclesEnv(n_obstacles=1), ROBOT_POSE, scans, rng=rng, options=layout(probe)
    )


def action_values(hedger: Hedger, views: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Q at every action of ACTIONS, averaged over the views, and the share of confident
    (LWR) answers per action."""
    n, m = len(views), len(ACTIONS)
    states = np.repeat(views, m, axis=0)
    actions = np.tile(ACTIONS, n)[:, None]
    found = hedger.predict(states, actions)
    values = np.asarray(found.values).reshape(n, m)
    confident = (np.asarray(found.source) == Source.LWR).reshape(n, m)
    return values.mean(axis=0), confident.mean(axis=0)


def greedy_turns(hedger: Hedger, views: FloatArray) -> FloatArray:
    """The greedy action at each view, shape (views,)."""
    return hedger.greedy_many(views).actions[:, 0]


def greedy_turn(hedger: Hedger, views: FloatArray) -> float:
    """The greedy action, averaged over the views."""
    return float(np.mean(greedy_turns(hedger, views)))


def turn_size(hedger: Hedger, views: FloatArray) -> float:
    """The greedy action's magnitude, averaged over the views: figure 7.22's axis, since a
    cylinder straight ahead can be passed on either side."""
    return float(np.mean(np.abs(greedy_turns(hedger, views))))


def figures(hedger: Hedger, scans: int, rng: np.random.Generator) -> dict[str, Any]:
    """Figures 7.21-7.23 for one learner: Q curves clear and blocked, the greedy action
    against distance (and with nothing in view) and against bearing."""
    clear_views = probe_views(NOTHING_IN_VIEW, scans, rng)
    clear, clear_confident = action_values(hedger, clear_views)
    blocked_views = probe_views(straight_ahead(NEAR_OBSTACLE), scans, rng)
    blocked, blocked_confident = action_values(hedger, blocked_views)
    clear_turns = greedy_turns(hedger, clear_views)
    return {
        "clear": clear.tolist(),
        "clear_confident": clear_confident.tolist(),
        "blocked": blocked.tolist(),
        "blocked_confident": blocked_confident.tolist(),
        "blocked_features": blocked_views.mean(axis=0).tolist(),
        "greedy_clear": float(np.mean(clear_turns)),
        "turn_by_distance": [
            turn_size(hedger, probe_views(straight_ahead(float(d)), scans, rng)) for d in DISTANCES
        ],
        "turn_clear": float(np.mean(np.abs(clear_turns))),
        "greedy_by_bearing": [
            greedy_turn(hedger, probe_views(at_bearing(float(b)), scans, rng)) for b in BEARINGS
        ],
    }


def oracle_figures() -> dict[str, Any]:
    """The true-pose oracle's turn at every probe (it reads the world, not the views): the
    reference the learner's greedy turns are drawn against."""
    env = ObstaclesEnv(n_obstacles=1)
    oracle = OracleHomingController(env)

    def turn(probe: Probe) -> float:
        observation, _ = env.reset(seed=0, options={"pose": list(ROBOT_POSE), **layout(probe)})
        return float(oracle(observation)[0])

    return {
        "turn_clear": abs(turn(NOTHING_IN_VIEW)),
        "turn_by_distance": [abs(turn(straight_ahead(float(d)))) for d in DISTANCES],
        "greedy_by_bearing": [turn(at_bearing(float(b))) for b in BEARINGS],
    }


def train_and_probe(
    seed: int, protocol: RobotProtocol, at: Sequence[int], scans: int, progress: bool = False
) -> list[dict[str, Any]]:
    """One seed: phase one, then phase-two runs, with the figures at every run count of at."""
    setup: Setup = obstacles_setup(seed, protocol)
    hedger = make_hedger(setup, protocol)
    agent = make_agent(setup, hedger, protocol, seed)
    probe_rng = np.random.default_rng(seed + 1)
    for _ in range(protocol.demonstrations):
        run_learning_episode(
            setup.env, agent, Phase.ONE, setup.max_steps, demonstrator=setup.demonstrator
        )
    points = []
    for run in range(max(at) + 1):
        if run > 0:
            run_learning_episode(setup.env, agent, Phase.TWO, setup.max_steps)
        if run in at:
            points.append({"runs": run, "points": len(hedger), **figures(hedger, scans, probe_rng)})
            if progress:
                print(
                    f"  seed {seed}: figures after {run} phase-two runs ({len(hedger)} points)",
                    flush=True,
                )
    return points


def _mean_curve(curves: list[list[float]]) -> tuple[list[float], list[float]]:
    """Pointwise mean and 95 % half-width across seeds."""
    pairs = [mean_ci(list(column)) for column in zip(*curves, strict=True)]
    return [p[0] for p in pairs], [p[1] for p in pairs]


def summarize(per_seed: list[list[dict[str, Any]]]) -> list[dict[str, Any]]:
    """Per checkpoint: every curve's mean and 95 % interval across the seeds, and the
    checks the dissertation's text makes of its figures."""
    summary = []
    for points in zip(*per_seed, strict=True):
        row: dict[str, Any] = {"runs": points[0]["runs"]}
        for key in (
            "clear",
            "blocked",
            "clear_confident",
            "blocked_confident",
            "turn_by_distance",
            "greedy_by_bearing",
        ):
            row[key], row[f"{key}_ci"] = _mean_curve([p[key] for p in points])
        for key in ("greedy_clear", "turn_clear"):
            row[key], row[f"{key}_ci"] = mean_ci([p[key] for p in points])
        row["checks"] = checks(points)
        summary.append(row)
    return summary


def checks(points: list[dict[str, Any]]) -> dict[str, float]:
    """What 7.4.3 says of figures 7.21-7.23, measured per seed and averaged:
    - best_clear_action: the best action with nothing in view ("close to 0");
    - blocked_turn_gain: the best value at |a| >= 0.5 minus the value straight ahead with
      the cylinder 50 cm ahead (positive: "turning to either side is much better");
    - near_far_turn: |greedy| at the nearest distance minus at the farthest ("the closer
      the obstacle, the more aggressive the turn"), and clear_turn: |greedy| with nothing in
      view ("close to zero");
    - side_turn, ahead_turn: mean |greedy| with the cylinder at 0 and 180 degrees, and within
      20 degrees of straight ahead;
    - right_of_ahead, left_of_ahead: the mean greedy action with the cylinder 30-80 and
      100-150 degrees (the dissertation: from a radical right turn, negative, to a radical
      left turn as the obstacle crosses from left to right).
    """
    turning = np.abs(ACTIONS) >= TURN_ACTIONS
    middle = int(np.argmin(np.abs(ACTIONS)))
    bearings = BEARINGS.astype(float)
    per_seed = []
    for p in points:
        blocked, by_bearing = np.asarray(p["blocked"]), np.asarray(p["greedy_by_bearing"])
        per_seed.append(
            {
                "best_clear_action": float(ACTIONS[int(np.argmax(p["clear"]))]),
                "blocked_turn_gain": float(blocked[turning].max() - blocked[middle]),
                "near_far_turn": float(p["turn_by_distance"][0] - p["turn_by_distance"][-1]),
                "clear_turn": float(p["turn_clear"]),
                "side_turn": float(np.abs(by_bearing[[0, -1]]).mean()),
                "ahead_turn": float(np.abs(by_bearing[np.abs(bearings - 90) <= 20]).mean()),
                "right_of_ahead": float(by_bearing[(bearings >= 30) & (bearings <= 80)].mean()),
                "left_of_ahead": float(by_bearing[(bearings >= 100) & (bearings <= 150)].mean()),
            }
        )
    return {key: float(np.mean([s[key] for s in per_seed])) for key in per_seed[0]}


def checkpoint_name(runs: int) -> str:
    return "after phase one" if runs == 0 else f"after {runs} phase-two runs"


def print_summary(summary: list[dict[str, Any]], learner: str) -> None:
    for row in summary:
        c = row["checks"]
        print(f"\n{checkpoint_name(row['runs'])} ({learner}):")
        print(
            f"  7.21 clear: best action {c['best_clear_action']:+.2f} (the text: close to 0); "
            f"confident {100 * np.mean(row['clear_confident']):.0f} % of the curve"
        )
        print(
            f"  7.21 blocked 50 cm ahead: best turn (|a| >= {TURN_ACTIONS}) beats straight by "
            f"{c['blocked_turn_gain']:+.3f} (the text: turning is much better); confident "
            f"{100 * np.mean(row['blocked_confident']):.0f} %"
        )
        distances = " ".join(
            f"{d:.1f}:{g:.2f}"
            for d, g in zip(DISTANCES, row["turn_by_distance"], strict=True)
            if round(d * 10) % 3 == 2
        )
        print(
            f"  7.22 |greedy| by distance [m]: {distances}; nothing in view {row['turn_clear']:.2f}"
        )
        print(
            f"       |turn| nearest minus farthest {c['near_far_turn']:+.2f} (the text: "
            "closer, more aggressive)"
        )
        bearings = " ".join(
            f"{b}:{g:+.2f}"
            for b, g in zip(BEARINGS, row["greedy_by_bearing"], strict=True)
            if b % 30 == 0
        )
        print(f"  7.23 greedy by bearing [deg]: {bearings}")
        print(
            f"       |turn| at the sides {c['side_turn']:.2f}, within 20 deg of ahead "
            f"{c['ahead_turn']:.2f}; mean turn at 30-80 deg {c['right_of_ahead']:+.2f}, "
            f"at 100-150 deg {c['left_of_ahead']:+.2f}"
        )


def print_oracle(oracle: dict[str, Any]) -> None:
    distances = " ".join(
        f"{d:.1f}:{g:.2f}"
        for d, g in zip(DISTANCES, oracle["turn_by_distance"], strict=True)
        if round(d * 10) % 3 == 2
    )
    bearings = " ".join(
        f"{b}:{g:+.2f}"
        for b, g in zip(BEARINGS, oracle["greedy_by_bearing"], strict=True)
        if b % 30 == 0
    )
    print("\nthe true-pose oracle at the same probes:")
    print(f"  7.22 |turn| by distance [m]: {distances}; nothing in view {oracle['turn_clear']:.2f}")
    print(f"  7.23 turn by bearing [deg]: {bearings}")


def plot_figures(
    summary: list[dict[str, Any]],
    path: str | Path,
    title: str,
    oracle: dict[str, Any] | None = None,
) -> None:
    """Figures 7.21 (clear, blocked), 7.22 and 7.23, one line per checkpoint (and the
    oracle's turns, dashed), as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, 4, figsize=(17, 3.8))
    panels = (
        (axes[0], ACTIONS, "clear", "action [rad/s]", "Q", "7.21: goal ahead, clear"),
        (axes[1], ACTIONS, "blocked", "action [rad/s]", "Q", "7.21: cylinder 50 cm ahead"),
        (
            axes[2],
            DISTANCES,
            "turn_by_distance",
            "cylinder straight ahead [m]",
            "|greedy action|",
            "7.22: size of the greedy turn against distance",
        ),
        (
            axes[3],
            BEARINGS,
            "greedy_by_bearing",
            "cylinder bearing [deg] (90 ahead, 0 right)",
            "greedy action",
            "7.23: greedy turn against bearing (50 cm)",
        ),
    )
    for axis, x, key, xlabel, ylabel, name in panels:
        for row in summary:
            mean, half = np.asarray(row[key]), np.asarray(row[f"{key}_ci"])
            axis.plot(x, mean, label=checkpoint_name(row["runs"]))
            axis.fill_between(x, mean - half, mean + half, alpha=0.2)
        if oracle is not None and key in oracle:
            axis.plot(x, oracle[key], "k--", lw=1, label="true-pose oracle")
        axis.set_xlabel(xlabel)
        axis.set_ylabel(ylabel)
        axis.set_title(name, fontsize=9)
        axis.grid(alpha=0.3)
    axes[3].axhline(0.0, color="grey", lw=0.8)
    axes[0].legend(fontsize=8)
    axes[3].legend(fontsize=8)
    save_figure(figure, path, title)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--learner", choices=sorted(LEARNERS), default="hedger-confident")
    parser.add_argument("--demonstrations", type=int, default=15, help="phase-one runs (7.4.3: 15)")
    parser.add_argument(
        "--at",
        type=int,
        nargs="+",
        default=list(DEFAULT_AT),
        help="phase-two runs after which to take the figures (0: the end of phase one)",
    )
    parser.add_argument("--scans", type=int, default=5, help="noisy views averaged per probe")
    add_seed_arguments(parser, 5, "--first-seed 5 --seeds 5 runs seeds 5-9, held out")
    parser.add_argument("--workers", type=int, default=2, help="processes running seeds")
    parser.add_argument("--plot", metavar="PATH", help="write figures 7.21-7.23 as PNG")


def check_arguments(args: argparse.Namespace) -> None:
    seed_range(args)  # a ValueError for a bad --seeds or --first-seed
    if args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    if args.scans < 1:
        raise ValueError(f"--scans must be >= 1, got {args.scans}")
    if args.demonstrations < 1:
        raise ValueError(
            f"--demonstrations must be >= 1, got {args.demonstrations}: the probes need "
            "something learned"
        )
    if min(args.at) < 0 or len(set(args.at)) != len(args.at):
        raise ValueError(f"--at needs distinct run counts >= 0, got {args.at}")


def run(args: argparse.Namespace) -> dict[str, Any]:
    check_arguments(args)
    at = sorted(args.at)
    protocol = obstacles_protocol(
        1, learner=args.learner, demonstrations=args.demonstrations, runs=max(at)
    )
    start = time.perf_counter()
    print(
        f"obstacle values, {args.learner}: {args.seeds} seed(s) x ({protocol.demonstrations} "
        f"phase-one + {max(at)} phase-two runs), figures after {at} phase-two runs",
        flush=True,
    )
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        futures = [
            pool.submit(train_and_probe, seed, protocol, at, args.scans, True)
            for seed in seed_range(args)
        ]
        per_seed = [future.result() for future in futures]
    summary = summarize(per_seed)
    oracle = oracle_figures()
    print_summary(summary, args.learner)
    print_oracle(oracle)
    if args.plot:
        title = (
            f"One obstacle, {args.learner}, 2 m from the goal facing it ({seeds_label(args)}, "
            "95 % bands)"
        )
        plot_figures(summary, args.plot, title, oracle)
    seconds = time.perf_counter() - start
    print(f"{seconds:.0f} s")
    return {
        "axes": {
            "actions": ACTIONS.tolist(),
            "distances": DISTANCES.tolist(),
            "bearings_degrees": BEARINGS.tolist(),
        },
        "checkpoints": summary,
        "oracle": oracle,
        "per_seed": per_seed,
        "seconds": seconds,
        "config": {
            "seeds": args.seeds,
            "first_seed": args.first_seed,
            "scans": args.scans,
            "at": at,
            **asdict(protocol),
        },
    }


BENCHES = [
    Bench(
        "obstacle-values",
        "What HEDGER learned about one obstacle, 2 m from the goal facing it: Q against the "
        "action clear and blocked, the greedy turn against obstacle distance and bearing "
        "(7.4.3, figures 7.21-7.23)",
        add_arguments,
        run,
    ),
]
