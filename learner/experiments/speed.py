"""``jaql bench speed``: HEDGER's speed against the naive way, in one run (Smart 2002, 4.7)."""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from learner.action_search import greedy_action
from learner.experiments.benches import Bench
from learner.hedger import Hedger, HedgerParams
from learner.hull import inside_hull
from learner.lwr import gaussian_kernel, lwr_predict
from learner.types import FloatArray

BATCH = 2000  # queries per batched prediction


def smooth_value(points: FloatArray) -> FloatArray:
    """A smooth Q-like surface over the unit cube, shape (n,)."""
    return np.sin(3 * points[:, 0]) * np.cos(2 * points[:, 1]) + 0.5 * points[:, -1]


def interior_value(points: FloatArray) -> FloatArray:
    """A surface whose best action lies inside the range, at 0.2 + 0.6 x_0, shape (n,)."""
    best = 0.2 + 0.6 * points[:, 0]
    return np.sin(3 * points[:, 0]) * np.cos(2 * points[:, 1]) - 2 * (points[:, -1] - best) ** 2


def filled_hedger(
    dims: int,
    n: int,
    rng: np.random.Generator,
    surface: Callable[[FloatArray], FloatArray] = smooth_value,
) -> Hedger:
    """A HEDGER with n points on a smooth surface; one action dimension, dims - 1 state.
    The default surface's best action is on the upper bound at every state."""
    params = HedgerParams(
        auto_bandwidth=False, bandwidth=0.15, reward_bounds=(-2.0, 2.0), k=max(10, dims + 2)
    )
    zeros, ones = np.zeros(dims - 1), np.ones(dims - 1)
    hedger = Hedger(zeros, ones, [0.0], [1.0], params)
    points = rng.random((n, dims))
    values = surface(points) * (1 - hedger.params.gamma)
    for point, value in zip(points, values, strict=True):
        hedger.add_point(point[:-1], point[-1:], float(value))
    return hedger


def rate(work: Callable[[], Any], count: int, budget: float = 1.0) -> float:
    """Operations per second: repeat ``work`` (``count`` operations) for about ``budget`` s."""
    work()  # warm caches and any lazy rebuild
    done, start = 0, time.perf_counter()
    while True:
        work()
        done += count
        elapsed = time.perf_counter() - start
        if elapsed >= budget:
            return done / elapsed


def naive_predict(hedger: Hedger, query: FloatArray) -> float:
    """One prediction the naive way: brute-force neighbours, one query at a time."""
    points = hedger.tree.points
    distances = np.linalg.norm(points - query, axis=1)
    order = np.lexsort((np.arange(len(points)), distances))[: hedger.params.k]
    x, y = points[order][None], hedger.values[order][None]
    weights = gaussian_kernel(distances[order][None], hedger.params.bandwidth)
    if not inside_hull(x, None, query[None])[0]:
        return hedger.params.default_q
    return float(lwr_predict(x, y, query[None], weights).prediction[0])


def measure_case(dims: int, n: int, seed: int, budget: float) -> dict[str, Any]:
    """Every operation, fast and naive, for one (dims, n)."""
    rng = np.random.default_rng(seed)
    hedger = filled_hedger(dims, n, rng)
    queries = rng.random((BATCH, dims))
    single = queries[:1]
    states = queries[:, :-1]

    def step() -> None:
        s = rng.random(dims - 1)
        hedger.update(s, rng.random(1), 0.0, np.clip(s + 0.01, 0, 1), terminal=False)

    fast = {
        "predict_per_s": rate(lambda: hedger.predict(single[:, :-1], single[:, -1:]), 1, budget),
        "batch_predict_per_s": rate(
            lambda: hedger.predict(queries[:, :-1], queries[:, -1:]), BATCH, budget
        ),
        "greedy_per_s": rate(lambda: hedger.greedy(states[0]), 1, budget),
        "steps_per_s": rate(step, 1, budget),
    }
    inside = filled_hedger(dims, n, np.random.default_rng(seed + 1), interior_value)
    fast["greedy_interior_per_s"] = rate(lambda: inside.greedy(states[0]), 1, budget)
    scaled = hedger.scale(queries[:, :-1], queries[:, -1:])

    def naive_greedy() -> None:
        state = scaled[0, :-1]
        greedy_action(
            lambda acts: np.array([naive_predict(hedger, np.append(state, a)) for a in acts]),
            np.zeros(1),
            np.ones(1),
        )

    naive = {
        "predict_per_s": rate(lambda: naive_predict(hedger, scaled[0]), 1, budget / 2),
        "batch_predict_per_s": rate(
            lambda: [naive_predict(hedger, q) for q in scaled[:50]], 50, budget / 2
        ),
        "greedy_per_s": rate(naive_greedy, 1, budget / 2),
    }
    # A naive learning step is one greedy search plus one prediction, at least.
    naive["steps_per_s"] = 1 / (1 / naive["greedy_per_s"] + 1 / naive["predict_per_s"])
    speedup = {key: fast[key] / naive[key] for key in naive}
    memory = hedger.tree.nbytes() + hedger.values.nbytes
    return {
        "dims": dims,
        "n": n,
        **fast,
        "naive": naive,
        "speedup": speedup,
        "memory_mb": memory / 2**20,
    }


def print_case(case: dict[str, Any]) -> None:
    print(f"\n{case['dims']}-D inputs, N = {case['n']:,} points, {case['memory_mb']:.1f} MB")
    print(f"  {'operation':22s} {'HEDGER /s':>12s} {'naive /s':>10s} {'ratio':>8s}")
    for key, label in (
        ("predict_per_s", "single prediction"),
        ("batch_predict_per_s", f"batched ({BATCH})"),
        ("greedy_per_s", "greedy action"),
        ("greedy_interior_per_s", "greedy, inside"),
        ("steps_per_s", "learning step"),
    ):
        if key in case["naive"]:
            naive = f"{case['naive'][key]:10,.0f} {case['speedup'][key]:7.1f}x"
        else:  # the naive way's greedy search costs the same wherever the maximum is
            naive = f"{'':10s} {'':8s}"
        print(f"  {label:22s} {case[key]:12,.0f} {naive}")


TARGETS = (
    "targets (2-core machine): steps >= 800/s at 1e4 and >= 700/s at 1e5 for 3-D "
    "(>= 650, >= 550 for 5-D); batched >= 150,000/s for 3-D; greedy <= 1.2 ms at 1e5; "
    "1e5 5-D points under 50 MB"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--budget", type=float, default=1.0, help="seconds per measurement")
    parser.add_argument("--sizes", type=int, nargs="+", default=[10_000, 100_000])
    parser.add_argument("--dims", type=int, nargs="+", default=[3, 5])


def run(args: argparse.Namespace) -> dict:
    if args.budget <= 0:
        raise ValueError(f"--budget must be positive seconds, got {args.budget}")
    if any(d < 2 for d in args.dims) or any(n < 100 for n in args.sizes):
        raise ValueError("--dims must be >= 2 and --sizes >= 100")
    cases = []
    for dims in args.dims:
        for n in args.sizes:
            print(f"filling {n:,} points in {dims}-D ...", flush=True)
            case = measure_case(dims, n, args.seed, args.budget)
            print_case(case)
            cases.append(case)
    print(f"\n{TARGETS}")
    return {"cases": cases}


BENCHES = [
    Bench(
        "speed",
        "HEDGER predictions, greedy actions and learning steps per second "
        "against brute force, N = 1e4 and 1e5, 3-D and 5-D (4.7)",
        add_arguments,
        run,
    )
]
