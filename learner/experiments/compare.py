"""``jaql bench compare``: is one learner better than another at given runs (Smart 2002, 7.1,
figure 7.7: HEDGER against LWA early in phase two), by a one-sided Welch test over seeds."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from learner.experiments.benches import Bench

HIGHER_IS_BETTER = {"reward": True, "steps": False, "success": True}  # performance, not coverage


def seed_values(figures: dict[str, Any], runs: int, metric: str, name: str) -> list[float]:
    """One value per seed of ``metric`` at the evaluation after ``runs`` phase-two runs."""
    curves = figures["seeds"]
    values = [point[metric] for curve in curves for point in curve if point["runs"] == runs]
    if len(values) != len(curves):
        available = sorted({point["runs"] for point in curves[0]})
        raise ValueError(f"{name} has no evaluation after {runs} runs; it has {available}")
    return values


def one_sided_welch(better: list[float], worse: list[float], higher_is_better: bool) -> float:
    """p-value of Welch's t-test that ``better`` beats ``worse`` (NaN if a side is constant
    and equal to the other)."""
    alternative = "greater" if higher_is_better else "less"
    return float(stats.ttest_ind(better, worse, equal_var=False, alternative=alternative).pvalue)


def compare(
    better: dict[str, Any], worse: dict[str, Any], at: list[int], names: tuple[str, str]
) -> list[dict[str, Any]]:
    """Per run count and metric: both means, their seeds and the one-sided p-value."""
    rows = []
    for figures, name in zip((better, worse), names, strict=True):
        if not figures.get("seeds"):
            raise ValueError(f"{name} has no per-seed curves; pass the --json of a learning bench")
    shared = [
        m for m in HIGHER_IS_BETTER if m in better["seeds"][0][0] and m in worse["seeds"][0][0]
    ]
    for runs in at:
        for metric in shared:
            higher = HIGHER_IS_BETTER[metric]
            a = seed_values(better, runs, metric, names[0])
            b = seed_values(worse, runs, metric, names[1])
            rows.append(
                {
                    "runs": runs,
                    "metric": metric,
                    "better_mean": float(np.mean(a)),
                    "worse_mean": float(np.mean(b)),
                    "seeds": [len(a), len(b)],
                    "p": one_sided_welch(a, b, higher),
                }
            )
    return rows


POOLED_FREELY = ("seeds", "first_seed", "workers", "evaluation_workers", "runs")
"""Config keys that may differ between bench runs pooled on one side: which seeds ran, how
many processes ran them, and how far (an evaluation asked for must be in every run)."""


def seed_numbers(figures: dict[str, Any], name: str) -> range:
    """The seeds a bench run's per-seed curves belong to, from its config."""
    config = figures.get("config", {})
    if not {"seeds", "first_seed"} <= config.keys():
        raise ValueError(
            f"{name} does not say which seeds it ran (config.seeds and config.first_seed); "
            "pool only the --json of learning benches with --first-seed"
        )
    return range(config["first_seed"], config["first_seed"] + config["seeds"])


def pool(runs: list[dict[str, Any]], names: list[str]) -> dict[str, Any]:
    """Several bench runs of one learner as one: their per-seed curves, in the given order.
    ValueError unless they ran the same learner and protocol on seeds that do not overlap."""
    first = runs[0]
    if len(runs) == 1:
        return first
    setting = {k: v for k, v in first.get("config", {}).items() if k not in POOLED_FREELY}
    seen: dict[int, str] = {}
    for figures, name in zip(runs, names, strict=True):
        if not figures.get("seeds"):
            raise ValueError(f"{name} has no per-seed curves; pass the --json of a learning bench")
        other = {k: v for k, v in figures.get("config", {}).items() if k not in POOLED_FREELY}
        if other != setting:
            differ = sorted(
                k for k in setting.keys() | other.keys() if setting.get(k) != other.get(k)
            )
            raise ValueError(
                f"{name} ran another setting than {names[0]} ({', '.join(differ)} differ); "
                "pool only bench runs of one learner and protocol"
            )
        numbers = seed_numbers(figures, name)
        if len(numbers) != len(figures["seeds"]):
            raise ValueError(
                f"{name} has {len(figures['seeds'])} per-seed curves where its config says "
                f"{len(numbers)} seeds; pass the --json as the bench wrote it"
            )
        for seed in numbers:
            if seed in seen:
                raise ValueError(
                    f"seed {seed} is in both {seen[seed]} and {name}; pool runs of different seeds"
                )
            seen[seed] = name
    curves = [curve for figures in runs for curve in figures["seeds"]]
    return {"seeds": curves, "config": {**setting, "seed_numbers": list(seen)}}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("better", type=Path, help="--json of the learner expected to be better")
    parser.add_argument("worse", type=Path, help="--json of the learner it is compared with")
    parser.add_argument(
        "--better-also",
        type=Path,
        nargs="+",
        default=[],
        metavar="JSON",
        help="more bench runs of the better side's learner on other seeds, pooled with it",
    )
    parser.add_argument(
        "--worse-also",
        type=Path,
        nargs="+",
        default=[],
        metavar="JSON",
        help="more bench runs of the worse side's learner on other seeds, pooled with it",
    )
    parser.add_argument("--at", type=int, nargs="+", default=[10, 20], help="phase-two runs")
    parser.add_argument("--alpha", type=float, default=0.05, help="significance level")


def _load(path: Path) -> dict[str, Any]:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise ValueError(f"cannot read {path}: {error}; pass a learning bench's --json") from error


def run(args: argparse.Namespace) -> dict:
    if not 0 < args.alpha < 1:
        raise ValueError(f"--alpha must be in (0, 1), got {args.alpha}")
    sides = [[args.better, *args.better_also], [args.worse, *args.worse_also]]
    better, worse = (pool([_load(p) for p in side], [str(p) for p in side]) for side in sides)
    names = (" + ".join(map(str, sides[0])), " + ".join(map(str, sides[1])))
    rows = compare(better, worse, args.at, names)
    print(f"one-sided Welch tests: {names[0]} better than {names[1]}")
    print(f"{'runs':>5s} {'metric':>12s} {'better':>9s} {'worse':>9s} {'seeds':>7s} {'p':>8s}")
    for row in rows:
        mark = "significant" if row["p"] < args.alpha else ""
        seeds = "/".join(str(n) for n in row["seeds"])
        print(
            f"{row['runs']:5d} {row['metric']:>12s} {row['better_mean']:9.3f} "
            f"{row['worse_mean']:9.3f} {seeds:>7s} {row['p']:8.4f} {mark}"
        )
    return {"tests": rows, "alpha": args.alpha, "better": names[0], "worse": names[1]}


BENCHES = [
    Bench(
        "compare",
        "one-sided Welch tests between two learning benches' --json at given phase-two runs "
        "(figure 7.7: HEDGER against LWA)",
        add_arguments,
        run,
    )
]
