"""What line-car's greedy run can be read from HEDGER's store: its points valued exactly by
value iteration's Q*, against the same states with both end forces (Smart 2002, 4.5-4.6,
7.2 and table 7.3; appendix A.2)."""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from learner.experiments.benches import Bench
from learner.experiments.line_car import LineCarProtocol, evaluate, make_agent, make_hedger
from learner.experiments.mountain_car_store import learned_states_both_ends
from learner.experiments.runner import run_learning_episode
from learner.experiments.seeds import add_seed_arguments, seed_range, seeds_label
from learner.hedger import Hedger
from learner.jaql import Phase
from learner.types import FloatArray
from sim.line_car import START_STATE, LineCarEnv, LineCarParams

OFF_TRACK = -40.0
"""A total below this left the box: the exit alone pays -50 (A.2)."""


@dataclass(frozen=True)
class LineCarValueIteration:
    """Value iteration for line-car on a (p, v) grid over the box, bilinear between nodes."""

    grid: int = 201  # nodes per state variable, over [-1, 1]
    actions: int = 41  # forces evenly spaced over [-1, 1], ends included
    gamma: float = 0.99
    tolerance: float = 1e-9  # stop when no node's value moves more than this
    max_iterations: int = 20_000

    def __post_init__(self) -> None:
        if self.grid < 2 or self.actions < 2:
            raise ValueError(
                f"grid and actions must be >= 2, got {self.grid} and {self.actions}; "
                "e.g. --grid 201"
            )
        if not 0 < self.gamma < 1:
            raise ValueError(f"gamma must be in (0, 1), got {self.gamma}")


class LineCarOptimum:
    """Q*(p, v, a) = r + gamma V*(p', v') from a converged value function (0 after an exit)."""

    def __init__(self, config: LineCarValueIteration, world: LineCarParams | None = None) -> None:
        self.config, self.world = config, world or LineCarParams()
        self.nodes = np.linspace(-1.0, 1.0, config.grid)
        p, v = np.meshgrid(self.nodes, self.nodes, indexing="ij")
        forces = np.linspace(-1.0, 1.0, config.actions)[:, None, None]
        step = self._step(p[None], v[None], forces)
        self.values = np.zeros((config.grid, config.grid))
        self.iterations = 0
        while self.iterations < config.max_iterations:
            updated = self._backup(*step).max(axis=0)
            moved = float(np.abs(updated - self.values).max())
            self.values, self.iterations = updated, self.iterations + 1
            if moved < config.tolerance:
                break

    def _step(self, p: FloatArray, v: FloatArray, a: FloatArray) -> tuple[FloatArray, ...]:
        """sim.line_car.step_dynamics over arrays: (p', v', reward, left the box)."""
        world = self.world
        new_v = v + a * world.dt
        new_p = p + new_v * world.dt  # semi-implicit, as the simulator
        left = (np.abs(new_p) > world.max_position) | (np.abs(new_v) > world.max_speed)
        reward = np.where(left, world.exit_reward, -(p**2 + a**2) * world.dt)
        return np.clip(new_p, -1.0, 1.0), np.clip(new_v, -1.0, 1.0), reward, left

    def _backup(self, new_p, new_v, reward, left) -> FloatArray:
        following = self.value_at(new_p, new_v)
        return reward + self.config.gamma * np.where(left, 0.0, following)

    def value_at(self, p: FloatArray, v: FloatArray) -> FloatArray:
        """V* at states inside the box, bilinear between the grid's nodes."""
        last = self.config.grid - 1
        fp, fv = (np.asarray(p) + 1.0) / 2.0 * last, (np.asarray(v) + 1.0) / 2.0 * last
        i = np.clip(np.floor(fp).astype(int), 0, last - 1)
        j = np.clip(np.floor(fv).astype(int), 0, last - 1)
        tp, tv = fp - i, fv - j
        grid = self.values
        return (
            grid[i, j] * (1 - tp) * (1 - tv)
            + grid[i + 1, j] * tp * (1 - tv)
            + grid[i, j + 1] * (1 - tp) * tv
            + grid[i + 1, j + 1] * tp * tv
        )

    def action_values(self, points: FloatArray) -> FloatArray:
        """Q* at each (p, v, a) row, forces clipped to the action bounds as the simulator does."""
        forces = np.clip(points[:, 2], -self.world.max_action, self.world.max_action)
        return self._backup(*self._step(points[:, 0], points[:, 1], forces))


def trained_hedger(seed: int, protocol: LineCarProtocol) -> Hedger:
    """One seed's HEDGER after its training runs, trained as ``jaql bench line-car`` trains."""
    env = LineCarEnv(max_steps=protocol.max_steps)
    hedger = make_hedger(env, protocol)
    agent = make_agent(hedger, env, protocol, seed)
    for _ in range(protocol.runs):
        run_learning_episode(
            env, agent, Phase.TWO, protocol.max_steps, options={"state": START_STATE}
        )
    return hedger


def store_with_values(
    points: FloatArray, values: FloatArray, like: Hedger, protocol: LineCarProtocol
) -> Hedger:
    """A line-car HEDGER holding exactly these points and values, with like's reward range."""
    store = make_hedger(LineCarEnv(), protocol)
    store.reward_range = like.reward_range
    store.add_points(points, values)
    return store


def run_seed(seed: int, protocol: LineCarProtocol, optimum: LineCarOptimum) -> dict:
    """The three greedy runs of one seed: learned values, Q* values, both ends with Q*."""
    learned = trained_hedger(seed, protocol)
    points, values = learned.stored()
    exact = store_with_values(points, optimum.action_values(points), learned, protocol)
    ends = learned_states_both_ends(points, np.random.default_rng(seed))
    paired = store_with_values(ends, optimum.action_values(ends), learned, protocol)
    found = {
        "seed": seed,
        "points": len(points),
        "stored_minus_q_star": float(np.mean(values - optimum.action_values(points))),
        "learned": evaluate(learned, protocol)["reward"],
        "q_star": evaluate(exact, protocol)["reward"],
        "both_ends_q_star": evaluate(paired, protocol)["reward"],
    }
    print(
        f"  seed {seed}: learned {found['learned']:7.2f}, Q* values {found['q_star']:7.2f}, "
        f"both ends with Q* {found['both_ends_q_star']:7.2f} ({len(points)} points)",
        flush=True,
    )
    return found


STORES = {"learned": "learned values", "q_star": "Q* values", "both_ends_q_star": "both ends, Q*"}


def summarise(rows: list[dict]) -> dict[str, dict[str, float]]:
    """Per store: the mean total, how many stay on the track, and their mean."""
    summary = {}
    for key in STORES:
        totals = np.array([row[key] for row in rows])
        on = totals[totals > OFF_TRACK]
        summary[key] = {
            "mean": float(totals.mean()),
            "on_track": len(on),
            "on_track_mean": float(on.mean()) if len(on) else None,
        }
    both = [r for r in rows if r["learned"] > OFF_TRACK and r["q_star"] > OFF_TRACK]
    summary["both_on_track"] = {
        "seeds": len(both),
        "learned_mean": float(np.mean([r["learned"] for r in both])) if both else None,
        "q_star_mean": float(np.mean([r["q_star"] for r in both])) if both else None,
    }
    return summary


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_seed_arguments(parser, 8, "--first-seed 8 --seeds 8 runs seeds 8-15")
    parser.add_argument(
        "--grid", type=int, default=201, help="value iteration's points per state variable"
    )
    parser.add_argument("--workers", type=int, default=2, help="processes running seeds")


def run(args: argparse.Namespace) -> dict[str, Any]:
    seeds = seed_range(args)
    if args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    config = LineCarValueIteration(grid=args.grid)
    protocol = LineCarProtocol()
    start = time.perf_counter()
    print(f"line-car stores, {seeds_label(args)}, after {protocol.runs} runs", flush=True)
    optimum = LineCarOptimum(config)  # solved once; each worker gets the solution
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        rows = list(pool.map(run_seed, seeds, [protocol] * len(seeds), [optimum] * len(seeds)))
    summary = summarise(rows)
    start_value = float(optimum.value_at(START_STATE[0], START_STATE[1]))
    print(f"\nV*(1, 0) = {start_value:.3f} (discounted, gamma {config.gamma})")
    for key, label in STORES.items():
        row = summary[key]
        on_mean = "-" if row["on_track_mean"] is None else f"{row['on_track_mean']:.2f}"
        print(
            f"  {label:16s} mean {row['mean']:7.2f}; {row['on_track']} of {len(rows)} on the "
            f"track, averaging {on_mean}"
        )
    both = summary["both_on_track"]
    if both["seeds"]:
        print(
            f"  the {both['seeds']} seeds on the track with both: learned "
            f"{both['learned_mean']:.2f}, Q* {both['q_star_mean']:.2f} (table 7.3's JAQL: -3.08)"
        )
    return {
        "seeds": rows,
        "summary": summary,
        "start_value": start_value,
        "value_iteration": {**asdict(config), "iterations": optimum.iterations},
        "seconds": time.perf_counter() - start,
        "config": {"seeds": list(seeds), **asdict(protocol)},
    }


BENCHES = [
    Bench(
        "line-car-store",
        "line-car's greedy run read from HEDGER's store valued exactly by value iteration's "
        "Q*, against its learned values and against both end forces (4.5-4.6, 7.2)",
        add_arguments,
        run,
    )
]
