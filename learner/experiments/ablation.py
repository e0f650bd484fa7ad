"""Five-feature ablation of JAQL on mountain-car (Smart 2002, 6.1-6.2, table 6.1; and 6.3)."""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from learner.experiments.benches import Bench
from learner.experiments.mountain_car import (
    LEARNERS,
    MountainCarProtocol,
    demonstrate,
    evaluate,
    make_hedger,
)
from learner.experiments.runner import run_learning_episode
from learner.experiments.statistics import PERCENTAGES, curve_summary, mean_ci, save_figure
from learner.hedger import HedgerParams
from learner.jaql import JaqlAgent, JaqlParams, Phase
from sim.mountain_car import MountainCarEnv

Curve = list[dict[str, float]]
"""One experiment's evaluations: {"runs": n, "reward": ..., "steps": ..., ...} per point."""

METRICS = ("reward", "steps", "success")  # table 6.1's columns, figures 6.1, 6.2 and 6.3
HIGHER_IS_BETTER = {"reward": True, "steps": False, "success": True}  # fewer steps is better
LEVEL = 0.95  # confidence level of the intervals and of the tests (6.2)
POINTS = ("final", "curve")  # a metric at the final evaluation, or averaged over the curve
DISSERTATION_RUNS = 500  # phase-two runs per experiment in 6.1.1
NO_Q_BOUNDS = (-1e9, 1e9)  # declared reward bounds so wide that no Q-value falls outside them
PRINTED_ROWS = 12  # about this many evaluations of a learning curve are printed


@dataclass(frozen=True)
class Feature:
    """One of the five features of 6.1 that table 6.1 judges."""

    key: str  # field of Combination and key in the --json figures
    label: str  # the row of table 6.1
    short: str  # tag in the combination labels
    table_6_1: tuple[str, str, str]  # the dissertation's verdicts: reward, steps, success


FEATURES = (
    Feature("ivh_check", "IVH Check", "IVH", ("+", "+", "+")),
    Feature("averaging_when_unsure", "Averaging When Unsure", "LWA", (".", ".", ".")),
    Feature("region_smoothing", "Region Updating", "RU", ("+", "+", "+")),
    Feature("automatic_bandwidth", "Automatic Bandwidth", "AB", ("+", ".", ".")),
    Feature("reverse_cache", "Reverse Cache", "RC", (".", ".", ".")),
)
COMBINATIONS = 2 ** len(FEATURES)


@dataclass(frozen=True)
class Combination:
    """Which of the five features one experiment uses; the rest is LEARNERS["hedger"]."""

    ivh_check: bool  # hull check and Q-value bounds check (4.6.3, algorithm 7)
    averaging_when_unsure: bool  # unsure predictions answered by LWA, else the default value
    region_smoothing: bool  # neighbours of a new point move towards it (algorithm 8)
    automatic_bandwidth: bool  # per-leaf LOOCV bandwidth, else HedgerParams' fixed one
    reverse_cache: bool  # experiences backed up last-first (5.5.2)

    @classmethod
    def from_index(cls, index: int) -> Combination:
        """Bit j of index switches FEATURES[j] on: 0 uses none, 31 every one."""
        if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < COMBINATIONS:
            raise ValueError(
                f"a combination index is an int from 0 to {COMBINATIONS - 1}, got {index!r}"
            )
        return cls(*(bool(index >> bit & 1) for bit in range(len(FEATURES))))

    @property
    def index(self) -> int:
        return sum(1 << bit for bit, f in enumerate(FEATURES) if self.has(f.key))

    def has(self, key: str) -> bool:
        """Whether the feature named key is on."""
        return bool(getattr(self, key))

    @property
    def label(self) -> str:
        """E.g. "IVH --- RU AB --": the features on, dashes for those off."""
        return " ".join(f.short if self.has(f.key) else "-" * len(f.short) for f in FEATURES)

    def hedger_overrides(self, hull_only: bool = False) -> dict[str, Any]:
        """HedgerParams overrides: LEARNERS["hedger"] with this combination's four switches.

        Section 6.1 counts the Q-value bounds check as part of the IVH check ("without these
        measures, we would simply be using standard locally weighted regression"), so with
        the check off the bounds are declared out of reach too, unless hull_only.
        """
        overrides = {
            **LEARNERS["hedger"],
            "use_hull": self.ivh_check,
            "use_lwa": self.averaging_when_unsure,
            "smoothing": self.region_smoothing,
            "auto_bandwidth": self.automatic_bandwidth,
        }
        if not self.ivh_check and not hull_only:
            overrides["reward_bounds"] = NO_Q_BOUNDS
        return overrides

    def jaql_params(self, protocol: MountainCarProtocol) -> JaqlParams:
        """run_seed's action selection, with this combination's reverse cache switch."""
        return JaqlParams(
            epsilon=protocol.epsilon, sigma=protocol.sigma, reverse_cache=self.reverse_cache
        )


def all_combinations() -> list[Combination]:
    """The 32 combinations of the five features, by index."""
    return [Combination.from_index(index) for index in range(COMBINATIONS)]


# ---- one experiment -----------------------------------------------------------------------
def point_text(point: dict[str, float]) -> str:
    """One evaluation's three metrics on one line."""
    return (
        f"reward {point['reward']:5.2f} steps {point['steps']:6.1f} "
        f"success {point['success']:5.1f}%"
    )


def run_experiment(
    combination: Combination,
    seed: int,
    protocol: MountainCarProtocol,
    hull_only: bool = False,
    progress: str | None = None,
) -> Curve:
    """mountain_car.run_seed's experiment with one combination's features (every feature on
    reproduces run_seed); the curve also ends with an evaluation after the last run.
    progress: a prefix for a line printed at every evaluation, None for silence."""
    env = MountainCarEnv(max_steps=protocol.max_steps)
    env.reset(seed=seed)
    hedger = make_hedger(env, protocol, **combination.hedger_overrides(hull_only))
    actions = env.action_space
    rng = np.random.default_rng(seed)
    agent = JaqlAgent(hedger, actions.low, actions.high, rng, combination.jaql_params(protocol))
    demonstrate(env, agent, protocol, seed)
    curve: Curve = []
    for run in range(protocol.runs + 1):
        if run > 0:
            run_learning_episode(env, agent, Phase.TWO, protocol.max_steps)
        if run % protocol.evaluate_every == 0 or run == protocol.runs:
            curve.append({"runs": run, **evaluate(hedger, protocol)})
            if progress is not None:
                print(f"{progress} seed {seed} run {run:4d}: {point_text(curve[-1])}", flush=True)
    return curve


# ---- statistics -------------------------------------------------------------------------
def welch_p(with_values: list[float], without_values: list[float]) -> float | None:
    """Two-sided Welch t-test p-value; None when a side has fewer than two values. Two
    constant samples give 1 when equal and 0 when not (scipy answers nan for both)."""
    a, b = np.asarray(with_values, dtype=float), np.asarray(without_values, dtype=float)
    if len(a) < 2 or len(b) < 2:
        return None
    if np.ptp(a) == 0 and np.ptp(b) == 0:
        return 1.0 if a[0] == b[0] else 0.0
    return float(stats.ttest_ind(a, b, equal_var=False).pvalue)


def verdict(with_mean: float, without_mean: float, p: float | None, metric: str) -> str:
    """Table 6.1's entry: "+" significantly better with the feature, "-" worse, "." neither."""
    if p is None or p >= 1 - LEVEL or with_mean == without_mean:
        return "."
    better = (with_mean > without_mean) == HIGHER_IS_BETTER[metric]
    return "+" if better else "-"


def compare(with_values: list[float], without_values: list[float], metric: str) -> dict:
    """Means, 95 % intervals, Welch's p and the verdict of one metric, with vs without."""
    with_mean, with_ci = mean_ci(with_values, LEVEL)
    without_mean, without_ci = mean_ci(without_values, LEVEL)
    p = welch_p(with_values, without_values)
    return {
        "with": with_mean,
        "with_ci": with_ci,
        "without": without_mean,
        "without_ci": without_ci,
        "p": p,
        "verdict": verdict(with_mean, without_mean, p, metric),
        "n_with": len(with_values),
        "n_without": len(without_values),
    }


def experiment_value(curve: Curve, metric: str, point: str) -> float:
    """A metric of one experiment: at its final evaluation, or averaged over its curve."""
    if point not in POINTS:
        raise ValueError(f"point must be one of {POINTS}, got {point!r}")
    if point == "final":
        return float(curve[-1][metric])
    return float(np.mean([row[metric] for row in curve]))


Results = list[tuple[Combination, list[Curve]]]
"""Every combination run, with one curve per seed."""


def side_values(results: Results, key: str, on: bool, metric: str, point: str) -> list[float]:
    """One value per experiment (combination x seed) with the feature on, or off."""
    values = [
        experiment_value(curve, metric, point)
        for combination, curves in results
        if combination.has(key) == on
        for curve in curves
    ]
    if not values:
        raise ValueError(
            f"feature {key!r} is {'on' if on else 'off'} in none of the combinations run; "
            f"include combinations with and without it, e.g. --combinations 0,31"
        )
    return values


def feature_effects(results: Results, point: str = "final") -> dict[str, dict[str, dict]]:
    """Per feature and metric: all combinations with the feature against all without (6.2)."""
    return {
        f.key: {
            metric: compare(
                side_values(results, f.key, True, metric, point),
                side_values(results, f.key, False, metric, point),
                metric,
            )
            for metric in METRICS
        }
        for f in FEATURES
    }


BASE_6_3 = Combination(
    ivh_check=True,
    averaging_when_unsure=False,
    region_smoothing=True,
    automatic_bandwidth=True,
    reverse_cache=False,
)
"""6.3: IVH check, region updating and automatic bandwidth, each figure adding one more."""

COMPARISONS_6_3 = {"figure 6.4": "averaging_when_unsure", "figure 6.5": "reverse_cache"}


def multiple_feature_comparisons(results: Results) -> dict[str, dict]:
    """Figures 6.4 and 6.5: BASE_6_3's learning curves with and without one more feature;
    a figure whose two combinations were not both run is left out."""
    by_index = {combination.index: curves for combination, curves in results}
    found = {}
    for name, key in COMPARISONS_6_3.items():
        with_index = replace(BASE_6_3, **{key: True}).index
        if with_index not in by_index or BASE_6_3.index not in by_index:
            continue
        on, off = by_index[with_index], by_index[BASE_6_3.index]
        found[name] = {
            "feature": key,
            "with_combination": with_index,
            "without_combination": BASE_6_3.index,
            "final": {
                m: compare([c[-1][m] for c in on], [c[-1][m] for c in off], m) for m in METRICS
            },
            "curve_with": curve_summary(on),
            "curve_without": curve_summary(off),
        }
    return found


# ---- the bench ----------------------------------------------------------------------------
@dataclass(frozen=True)
class AblationConfig:
    """What one ``jaql bench ablation`` runs."""

    seeds: int = 2  # experiments per combination
    runs: int = 50  # phase-two runs per experiment (the dissertation: 500)
    workers: int = 2  # processes running experiments
    evaluate_every: int = 10  # phase-two runs between evaluations (6.1.1: 10)
    combinations: tuple[int, ...] = tuple(range(COMBINATIONS))  # indices, see from_index
    demonstrations: int = 10  # phase-one runs (6.2: 10)
    max_steps: int = 200  # steps per run and per evaluation (6.1.1: 200)
    hull_only: bool = False  # the IVH check off keeps the Q-value bounds check

    def __post_init__(self) -> None:
        for name, example in (
            ("seeds", 2),
            ("runs", 50),
            ("workers", 2),
            ("evaluate_every", 10),
            ("demonstrations", 10),
            ("max_steps", 200),
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                option = "--" + name.replace("_", "-")
                raise ValueError(
                    f"{option} must be an int of at least 1, got {value!r}; "
                    f"pass e.g. {option} {example}"
                )
        self._check_combinations()

    def _check_combinations(self) -> None:
        chosen = [Combination.from_index(index) for index in self.combinations]
        if len(set(self.combinations)) != len(self.combinations):
            raise ValueError(
                f"--combinations lists an index twice: {list(self.combinations)}; give each once"
            )
        for f in FEATURES:
            if len({c.has(f.key) for c in chosen}) < 2:
                raise ValueError(
                    f"--combinations {list(self.combinations)} never compare {f.label!r} on "
                    f"and off; include combinations with and without it, e.g. 0 and 31"
                )

    def protocol(self) -> MountainCarProtocol:
        """Section 6.1.1's protocol with this run's lengths."""
        return replace(
            MountainCarProtocol(),
            runs=self.runs,
            evaluate_every=self.evaluate_every,
            demonstrations=self.demonstrations,
            max_steps=self.max_steps,
        )


def parse_combinations(text: str | None) -> tuple[int, ...]:
    """The indices of a comma-separated list such as "0,31"; None means all 32."""
    if text is None:
        return tuple(range(COMBINATIONS))
    try:
        return tuple(int(part) for part in text.split(","))
    except ValueError:
        raise ValueError(
            f"--combinations takes comma-separated indices from 0 to {COMBINATIONS - 1}, "
            f"got {text!r}; pass e.g. --combinations 0,31"
        ) from None


def run_all(config: AblationConfig) -> Results:
    """Every chosen combination over every seed, in worker processes, with progress."""
    protocol = config.protocol()
    chosen = [Combination.from_index(index) for index in config.combinations]
    start, curves = time.perf_counter(), {}
    with ProcessPoolExecutor(max_workers=config.workers) as pool:
        futures = {}
        for number, combination in enumerate(chosen, 1):
            tag = f"combination {number:2d} of {len(chosen)} [{combination.label}]"
            for seed in range(config.seeds):
                job = (run_experiment, combination, seed, protocol, config.hull_only, tag)
                futures[pool.submit(*job)] = (number, combination.index, seed)
        for done, future in enumerate(as_completed(futures), 1):
            number, index, seed = futures[future]
            curves[index, seed] = future.result()
            elapsed = time.perf_counter() - start
            print(
                f"finished {done} of {len(futures)} (combination {number}, seed {seed}): "
                f"{elapsed:.0f} s so far, about {elapsed / done * (len(futures) - done):.0f} s "
                f"to go",
                flush=True,
            )
    return [(c, [curves[c.index, seed] for seed in range(config.seeds)]) for c in chosen]


def print_effects(effects: dict[str, dict[str, dict]], title: str) -> None:
    """With/without means and intervals, Welch's p and our verdict beside table 6.1's."""
    print(f"\n{title}")
    print(f"{'feature':23s} {'metric':7s} {'with':>15s} {'without':>15s} {'p':>7s}  ours  6.1")
    for f in FEATURES:
        for column, metric in enumerate(METRICS):
            e = effects[f.key][metric]
            p = "n/a" if e["p"] is None else f"{e['p']:.3f}"
            print(
                f"{f.label if column == 0 else '':23s} {metric:7s} "
                f"{e['with']:7.2f} ±{e['with_ci']:6.2f} {e['without']:7.2f} ±{e['without_ci']:6.2f}"
                f" {p:>7s}  {e['verdict']:^4s}  {f.table_6_1[column]:^3s}"
            )


def print_verdicts(final: dict[str, dict[str, dict]], curve: dict[str, dict[str, dict]]) -> None:
    """Table 6.1 three ways: ours at the final evaluation, ours over the curve, the book's."""
    print(f"\n{'table 6.1 (reward steps success)':32s} {'final':>7s} {'curve':>7s} {'6.1':>7s}")
    for f in FEATURES:
        ours = [
            " ".join(effects[f.key][m]["verdict"] for m in METRICS) for effects in (final, curve)
        ]
        print(f"{f.label:32s} {ours[0]:>7s} {ours[1]:>7s} {' '.join(f.table_6_1):>7s}")
    print("'+' better with the feature, '-' worse, '.' no significant difference (95 %)")


def print_comparisons(comparisons: dict[str, dict]) -> None:
    """Figures 6.4 and 6.5 as tables: every evaluation, with and without the feature."""
    for name, comparison in comparisons.items():
        print(f"\n{name}: IVH + RU + AB with and without {comparison['feature']}")
        print(f"{'runs':>5s}  {'with':>36s}   {'without':>36s}")
        rows = list(zip(comparison["curve_with"], comparison["curve_without"], strict=True))
        step = max(1, len(rows) // PRINTED_ROWS)  # every few evaluations, and the last
        for on, off in rows[::step] + ([rows[-1]] if (len(rows) - 1) % step else []):
            print(f"{on['runs']:5d}  {point_text(on):>36s}   {point_text(off):>36s}")
        final = comparison["final"]
        print(
            "final verdicts (reward steps success): "
            + " ".join(final[m]["verdict"] for m in METRICS)
        )


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_effects(effects: dict[str, dict[str, dict]], path: str | Path, title: str) -> None:
    """Figures 6.1-6.3: per feature, bars with and without it and their 95 % intervals."""
    plt = _pyplot()
    figure, axes = plt.subplots(1, len(METRICS), figsize=(4.6 * len(METRICS), 3.8))
    x, width = np.arange(len(FEATURES)), 0.38
    for column, (ax, metric) in enumerate(zip(axes, METRICS, strict=True)):
        for offset, side, colour in ((-0.5, "with", "tab:blue"), (0.5, "without", "tab:orange")):
            means = [effects[f.key][metric][side] for f in FEATURES]
            halves = [effects[f.key][metric][f"{side}_ci"] for f in FEATURES]
            ax.bar(x + offset * width, means, width, yerr=halves, capsize=3, color=colour)
            ax.bar(0, 0, 0, color=colour, label=f"{side} the feature")  # legend entry only
        ticks = [
            f"{f.short}\n{effects[f.key][metric]['verdict']} (6.1: {f.table_6_1[column]})"
            for f in FEATURES
        ]
        ax.set_xticks(x, ticks)
        ax.set_title(metric + (" %" if metric in PERCENTAGES else ""))
    axes[0].legend(fontsize="small")
    save_figure(figure, path, title)


def plot_comparisons(comparisons: dict[str, dict], path: str | Path, title: str) -> None:
    """Figures 6.4 and 6.5: learning curves with and without the feature, 95 % bands."""
    plt = _pyplot()
    rows = len(comparisons)
    figure, axes = plt.subplots(rows, len(METRICS), figsize=(13, 3.4 * rows), squeeze=False)
    labels = {f.key: f.label for f in FEATURES}
    for row, (name, comparison) in enumerate(comparisons.items()):
        feature = labels[comparison["feature"]]
        for ax, metric in zip(axes[row], METRICS, strict=True):
            for side, colour in (("with", "tab:blue"), ("without", "tab:orange")):
                summary = comparison[f"curve_{side}"]
                runs = [point["runs"] for point in summary]
                mean = np.array([point[metric] for point in summary])
                half = np.array([point[f"{metric}_ci"] for point in summary])
                low, high = mean - half, mean + half
                if metric in PERCENTAGES:  # a t-interval can pass 0 or 100 %
                    low, high = np.clip(low, 0, 100), np.clip(high, 0, 100)
                ax.plot(runs, mean, color=colour, label=f"{side} {feature}")
                ax.fill_between(runs, low, high, color=colour, alpha=0.2)
            ax.set_title(f"{name}: {metric}" + (" %" if metric in PERCENTAGES else ""))
            ax.set_xlabel("phase-two training runs")
        axes[row][0].legend(fontsize="small")
    save_figure(figure, path, title)


def curves_path(path: str | Path) -> Path:
    """Where --plot PATH puts figures 6.4-6.5: beside PATH, "-curves" added to its stem."""
    path = Path(path)
    return path.with_name(f"{path.stem}-curves{path.suffix or '.png'}")


def combination_figures(
    combination: Combination, curves: list[Curve], hull_only: bool
) -> dict[str, Any]:
    """One combination's figures: its HEDGER settings, curve and final evaluations."""
    summary = curve_summary(curves)
    return {
        "index": combination.index,
        "label": combination.label,
        "features": {f.key: combination.has(f.key) for f in FEATURES},
        "hedger": combination.hedger_overrides(hull_only),
        "final": summary[-1],  # means and 95 % intervals over the seeds
        "curve": summary,
        "seeds": [curve[-1] for curve in curves],  # every seed's final evaluation
    }


def config_figures(config: AblationConfig) -> dict[str, Any]:
    """What was run, and how it was judged, for the --json figures."""
    return {
        **asdict(config),
        "combinations": list(config.combinations),
        "protocol": asdict(config.protocol()),
        "dissertation_runs": DISSERTATION_RUNS,
        "base_hedger": LEARNERS["hedger"],
        "fixed_bandwidth": HedgerParams().bandwidth,
        "no_q_bounds": None if config.hull_only else list(NO_Q_BOUNDS),
        "metric_point": "features: final evaluation after the last phase-two run; "
        "features_curve_mean: each experiment's mean over every evaluation from run 0",
        "level": LEVEL,
        "test": "two-sided Welch t-test, one sample value per experiment (combination x seed)",
    }


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The bench's options; the hidden ones shorten it for tests and partial runs."""
    defaults = AblationConfig()
    parser.add_argument(
        "--runs", type=int, default=defaults.runs, help="phase-two runs (500 in 6.1.1)"
    )
    parser.add_argument(
        "--seeds", type=int, default=defaults.seeds, help="experiments per combination"
    )
    parser.add_argument("--workers", type=int, default=defaults.workers, help="processes")
    parser.add_argument(
        "--evaluate-every",
        type=int,
        default=defaults.evaluate_every,
        help="runs between evaluations",
    )
    parser.add_argument(
        "--hull-only",
        action="store_true",
        help="with the IVH check off keep the Q-value bounds check (6.1 counts it as IVH)",
    )
    parser.add_argument(
        "--plot", metavar="PATH", help="figures 6.1-6.3 as PNG (6.4-6.5 beside it, -curves.png)"
    )
    parser.add_argument("--combinations", help=argparse.SUPPRESS)
    parser.add_argument(
        "--demonstrations", type=int, default=defaults.demonstrations, help=argparse.SUPPRESS
    )
    parser.add_argument("--max-steps", type=int, default=defaults.max_steps, help=argparse.SUPPRESS)


def config_from(args: argparse.Namespace) -> AblationConfig:
    """The parsed options as a validated AblationConfig."""
    names = {f.name for f in fields(AblationConfig)} - {"combinations"}
    return AblationConfig(
        combinations=parse_combinations(args.combinations),
        **{name: getattr(args, name) for name in names},
    )


def report(results: Results, config: AblationConfig, plot: str | None) -> dict[str, Any]:
    """Judge every feature, print the tables, draw the figures; the statistics' figures."""
    final, curve = feature_effects(results, "final"), feature_effects(results, "curve")
    comparisons = multiple_feature_comparisons(results)
    print(
        "\nsamples: one value per experiment (combination x seed), the combinations with the "
        "feature against those without; two-sided Welch t-tests at 95 %"
    )
    print_effects(final, f"final evaluation after run {config.runs}, means ± 95 % intervals")
    print_effects(curve, f"averaged over each experiment's curve (runs 0 to {config.runs})")
    print_verdicts(final, curve)
    print_comparisons(comparisons)
    if plot:
        title = f"Mountain-car feature ablation, {config.seeds} seed(s) x {config.runs} runs"
        plot_effects(final, plot, title + ", final evaluation")
        if comparisons:
            plot_comparisons(comparisons, curves_path(plot), title)
    return {
        "features": final,
        "features_curve_mean": curve,
        "table_6_1": {f.key: dict(zip(METRICS, f.table_6_1, strict=True)) for f in FEATURES},
        "comparisons": comparisons,
    }


def run(args: argparse.Namespace) -> dict:
    """``jaql bench ablation``: run every combination, print table 6.1 beside ours."""
    config = config_from(args)
    start = time.perf_counter()
    print(
        f"ablation on mountain-car: {len(config.combinations)} combinations x {config.seeds} "
        f"seed(s) = {len(config.combinations) * config.seeds} experiments, "
        f"{config.demonstrations} demonstrations and {config.runs} phase-two runs each (the "
        f"dissertation used {DISSERTATION_RUNS} runs), {config.workers} worker(s)",
        flush=True,
    )
    results = run_all(config)
    return {
        **report(results, config, args.plot),
        "combinations": [combination_figures(c, curves, config.hull_only) for c, curves in results],
        "seconds": time.perf_counter() - start,
        "config": config_figures(config),
    }


BENCHES = [
    Bench(
        "ablation",
        "the 32 combinations of HEDGER's and JAQL's first five features on mountain-car, "
        "with vs without each (table 6.1, figures 6.1-6.5)",
        add_arguments,
        run,
    )
]
