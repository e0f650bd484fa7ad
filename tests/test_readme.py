"""The result tables of the README and the results record (docs/RESULTS.md and its per-task
files) are the benches' JSON in docs/, formatted (README, issue 4)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from learner.experiments.compare import compare, pool
from learner.experiments.statistics import mean_ci

MEASURES = ("reward", "steps", "success")
ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text(encoding="utf-8")
RECORD_FILES = (
    "RESULTS.md",
    *(
        f"results-{task}.md"
        for task in ("mountain-car", "baselines", "ablation", "line-car", "robots")
    ),
)
RECORD = {name: (ROOT / "docs" / name).read_text(encoding="utf-8") for name in RECORD_FILES}
RESULTS = "\n".join(RECORD.values())  # the full record, in the index's order
RESULTS_FLAT = " ".join(RESULTS.split())  # one line: sentences wrap anywhere
README_FLAT = " ".join(README.split())


def bench(name: str) -> dict:
    return json.loads((ROOT / "docs" / f"{name}.json").read_text(encoding="utf-8"))


def interval(point: dict, key: str, digits: int) -> str:
    return f"{point[key]:.{digits}f} ± {point[f'{key}_ci']:.{digits}f}"


def curve_point(name: str, runs: int) -> dict:
    points = [p for p in bench(name)["curve"] if p["runs"] == runs]
    if len(points) != 1:
        raise LookupError(f"docs/{name}.json has no single evaluation at run {runs}")
    return points[0]


@pytest.mark.parametrize("runs", [0, 10, 20, 50, 100, 200, 300, 400, 500])
@pytest.mark.parametrize(
    "name",
    [
        "mountain-car-hedger",
        "mountain-car-hedger-shift",
        "mountain-car-hedger-shift-target",
        "mountain-car-hedger-shift-target-lambda",
        "mountain-car-hedger-shift-target-lambda-hold",
        "mountain-car-hedger-shift-target-a0.5-lambda-hold",
        "mountain-car-hedger-shift-target-a0.5-lambda-hold-seeds10-19",
        "mountain-car-hedger-lambda",
    ],
)
def test_mountain_car_hedger_table_is_the_json(name: str, runs: int) -> None:
    point = curve_point(name, runs)
    cells = [
        interval(point, "reward", 2),
        interval(point, "goal_reward", 2),
        interval(point, "wall_hits", 2),
        interval(point, "steps", 1),
        f"{interval(point, 'success', 1)} %",
        f"{point['non_default']:.0f} %",
    ]
    assert " | ".join(cells) + " |" in RESULTS


@pytest.mark.parametrize(
    ("name", "runs"),
    [
        ("mountain-car-cmac", 500),
        ("mountain-car-cmac", 1000),
        ("mountain-car-cmac", 3000),
        ("mountain-car-lwa-500", 500),
        ("mountain-car-lwa-weighted-500", 500),
    ],
)
def test_baseline_rows_are_the_json(name: str, runs: int) -> None:
    point = curve_point(name, runs)
    cells = [
        str(runs),
        interval(point, "reward", 2),
        f"{point['goal_reward']:.2f}",
        f"{point['wall_hits']:.2f}",
        interval(point, "steps", 1),
        f"{interval(point, 'success', 1)} %",
    ]
    assert "| " + " | ".join(cells) + " |" in RESULTS


def test_line_car_figure_is_the_json() -> None:
    line_car = bench("line-car")
    figure = f"{line_car['final_mean']:.2f} ± {line_car['final_3sigma']:.2f}"
    assert figure in README  # the at-a-glance row
    assert figure in RESULTS  # the line-car section


def test_speed_table_is_the_json() -> None:
    for case in bench("speed-bench")["cases"]:
        ratio = case["speedup"]
        size = f"1e{len(str(case['n'])) - 1}"
        row = (
            f"| {case['dims']}-D, {size} | {case['predict_per_s']:,.0f} "
            f"({ratio['predict_per_s']:.1f}x naive) | {case['batch_predict_per_s']:,.0f} "
            f"({ratio['batch_predict_per_s']:,.0f}x) | {case['greedy_per_s']:,.0f} "
            f"({ratio['greedy_per_s']:.0f}x) | {case['greedy_interior_per_s']:,.0f} | "
            f"{case['steps_per_s']:,.0f} ({ratio['steps_per_s']:.0f}x) | "
            f"{case['memory_mb']:.1f} MB |"
        )
        assert row in README


@pytest.mark.parametrize(
    ("name", "starts"),
    [
        ("corridor-demo-confident", 5),
        ("corridor-policy-confident", 5),
        ("corridor-policy-confident-noise0.3-lambda", 5),
        ("corridor-policy-confident-noise0.3-lambda-seeds10-19", 5),
        ("corridor-policy-fixed-noise0.3-lambda", 5),
        ("corridor-policy-fixed-noise0.3-lambda-seeds10-19", 5),
        ("homing-confident", 10),
        ("homing-default", 10),
        ("homing-default-k30", 10),
        ("homing-default-k30-held", 10),
        ("homing-default-k30-h5", 10),
        ("homing-default-k30-h5-held", 10),
        ("homing-ranked", 10),
        ("homing-ranked-held", 10),
        ("homing-ranked-15", 10),
        ("homing-ranked-15-held", 10),
        ("homing-default-k30-a3", 10),
        ("homing-default-k30-a3-held", 10),
        ("corridor-demo-confident-lambda", 5),
        ("corridor-demo-confident-seeds5-9", 5),
        ("corridor-demo-confident-lambda-seeds5-9", 5),
        ("obstacles1-confident", 10),
        ("obstacles1-confident-h5", 10),
        ("obstacles1-confident-h5-held", 10),
        ("obstacles1-confident-h5-40", 10),
        ("obstacles1-confident-h5-seeds10-19", 10),
        ("obstacles2-confident", 10),
        ("obstacles2-confident-h5", 10),
        ("obstacles2-confident-h5-40", 10),
    ],
)
def test_robot_task_rows_are_the_json(name: str, starts: int) -> None:
    data = bench(name)
    end_of_phase_one = data["config"]["demonstrations"]
    final = data["curve"][-1]["runs"]
    for runs in (end_of_phase_one, final):
        point = curve_point(name, runs)
        assert f"{interval(point, 'successes', 1)} of {starts}" in RESULTS, (name, runs)


ABLATION_ROWS = {
    "ivh_check": "IVH check",
    "averaging_when_unsure": "averaging when unsure",
    "region_smoothing": "region updating",
    "automatic_bandwidth": "automatic bandwidth",
    "reverse_cache": "reverse cache",
}


def p_value(p: float) -> str:
    """The tables' p: '< 0.001', three places below 0.01, else two."""
    if p < 0.001:
        return "< 0.001"
    return f"{p:.3f}" if p < 0.01 else f"{p:.2f}"


@pytest.mark.parametrize("name", ["ablation-100", "ablation-200"])
@pytest.mark.parametrize("feature", sorted(ABLATION_ROWS))
def test_ablation_row_is_the_json(name: str, feature: str) -> None:
    found = bench(name)["features"][feature]
    metrics = ("reward", "steps", "success")
    verdicts = " ".join(found[m]["verdict"] for m in metrics)
    p_values = ", ".join(p_value(found[m]["p"]) for m in metrics)
    opening = "p " if p_values.startswith("<") else "p = "  # "(p < 0.001, ...)"
    rows = [
        line
        for line in RESULTS.splitlines()
        if line.startswith(f"| {ABLATION_ROWS[feature]} |") and "(p" in line
    ]
    assert len(rows) == 1, rows
    assert f"| {verdicts} ({opening}{p_values}) |" in rows[0]


STORE_BENCHES = ("mountain-car-store-read", "mountain-car-store")
SHIFT = "mountain-car-hedger-shift"


@pytest.mark.parametrize(
    ("name", "opening", "closing"),
    [
        ("mountain-car-store", "## What limits the policy", "What this shows:"),
        ("mountain-car-store-read", "**Read with the action almost out", "- **This corrects"),
    ],
)
def test_mountain_car_store_table_is_the_json(name: str, opening: str, closing: str) -> None:
    found = bench(name)
    section = RESULTS.split(opening, 1)[1].split(closing, 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("| ")]
    for checkpoint in found["checkpoints"]:
        for layout, row in checkpoint["layouts"].items():
            figure = f"| {interval(row, 'reward', 2)} | "
            assert any(figure in line for line in rows), (checkpoint["runs"], layout, figure)


def test_store_read_table_sets_each_store_beside_its_own_read() -> None:
    # The last column repeats mountain-car-store.json's reward for the same store and seeds.
    read, own = (bench(name)["checkpoints"][-1]["layouts"] for name in STORE_BENCHES)
    section = RESULTS.split("**Read with the action almost out", 1)[1].split("- **This", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("| ")]
    for layout, row in read.items():
        matching = [line for line in rows if f"| {interval(row, 'reward', 2)} |" in line]
        assert len(matching) == 1, layout
        assert matching[0].endswith(f"| {own[layout]['reward']:.2f} |"), layout


def test_hedger_shift_row_is_the_json() -> None:
    best, last = curve_point(SHIFT, 300), curve_point(SHIFT, 500)
    row = next(line for line in README.splitlines() if "--learner hedger-shift`" in line)
    assert f"reward {interval(best, 'reward', 2)} at run 300" in row
    assert f"{best['success']:.1f} % success and {best['steps']:.1f} steps" in row
    assert f"({last['reward']:.2f} and {last['success']:.1f} % at run 500)" in row


def test_hedger_shift_target_row_is_the_json() -> None:
    last = curve_point(f"{SHIFT}-target", 500)
    row = next(line for line in README.splitlines() if "--learner hedger-shift-target`" in line)
    assert f"reward {interval(last, 'reward', 2)} at run 500" in row
    assert f"{last['success']:.1f} % success and {last['steps']:.1f} steps" in row
    finals = [seed[-1]["reward"] for seed in bench(f"{SHIFT}-target")["seeds"]]
    assert f"every seed {min(finals):.2f}-{max(finals):.2f}" in row


def test_lambda_return_row_is_the_json() -> None:
    name = f"{SHIFT}-target-lambda"
    assert bench(name)["config"]["trace_decay"] == 0.9
    last = curve_point(name, 500)
    row = next(
        line for line in README.splitlines() if "hedger-shift-target --trace-decay 0.9`" in line
    )
    assert f"{last['success']:.1f} % success, reward {interval(last, 'reward', 2)}" in row
    assert f"{last['steps']:.1f} steps at run 500" in row
    finals = [seed[-1]["reward"] for seed in bench(name)["seeds"]]
    assert f"every seed {min(finals):.2f}-{max(finals):.2f}" in row
    assert f"(every seed {min(finals):.2f}-{max(finals):.2f})" in RESULTS


def test_lambda_meets_every_target_at_the_runs_the_readme_names() -> None:
    at = {p["runs"]: p for p in bench(f"{SHIFT}-target-lambda")["curve"]}

    assert runs_meeting_the_targets(f"{SHIFT}-target-lambda") == [100, 130, 140, 150, 180]
    row = next(
        line for line in README.splitlines() if "hedger-shift-target --trace-decay 0.9`" in line
    )
    best = at[150]
    assert "All three of the issue's figures at runs 100, 130-150 and 180" in row
    assert f"{best['success']:.1f} %, {best['steps']:.1f} steps, reward {best['reward']:.2f}" in row


def runs_meeting_the_targets(name: str) -> list[int]:
    """Evaluations meeting issue 4's figure 1: >= 95 % success, <= 71 steps, reward >= 0.46."""
    return [
        p["runs"]
        for p in bench(name)["curve"]
        if p["success"] >= 95 and p["steps"] <= 71 and p["reward"] >= 0.46
    ]


def check_held_row(name: str, learner: str = "hedger-shift-target") -> tuple[str, dict, list[dict]]:
    """The README row of learner with held exploration quotes this bench's run 500 and its
    seeds' spread; returns the row, that point and the seeds' final points."""
    command = f"--learner {learner} --trace-decay 0.9 --explore-hold 10`)"
    row = next(line for line in README.splitlines() if command in line)
    last = curve_point(name, 500)
    expected = f"{last['success']:.1f} % success, {last['steps']:.1f} steps, reward "
    assert expected + f"{interval(last, 'reward', 2)} at run 500" in row
    finals = [seed[-1] for seed in bench(name)["seeds"]]
    rewards, steps = [f["reward"] for f in finals], [f["steps"] for f in finals]
    spread = f"every seed {min(rewards):.2f}-{max(rewards):.2f}, {min(steps):.1f}-{max(steps):.1f}"
    assert spread in row
    return row, last, finals


def test_held_exploration_row_is_the_json() -> None:
    name = f"{SHIFT}-target-lambda-hold"
    config = bench(name)["config"]
    assert (config["trace_decay"], config["explore_hold"]) == (0.9, 10)
    assert (config["epsilon"], config["sigma"], config["seeds"]) == (0.3, 1.0, 10)
    row, _, finals = check_held_row(name)
    assert all(f["success"] == 100.0 for f in finals)
    assert runs_meeting_the_targets(name) == list(range(80, 501, 10))
    assert "every evaluation from run 80 on" in row


def test_held_exploration_on_seeds_10_to_19_is_the_json() -> None:
    name = f"{SHIFT}-target-lambda-hold-seeds10-19"
    config = bench(name)["config"]
    assert (config["first_seed"], config["seeds"], config["explore_hold"]) == (10, 10, 10)
    row, last, _ = check_held_row(name)
    assert runs_meeting_the_targets(name) == list(range(90, 501, 10))
    assert "every figure met from run 90 on" in row
    text = RESULTS_FLAT
    assert f"{interval(last, 'success', 1)} % success, {interval(last, 'steps', 1)} steps" in text


def test_half_action_weight_row_is_the_json() -> None:
    name, learner = f"{SHIFT}-target-a0.5-lambda-hold", "hedger-shift-target-a0.5"
    assert bench(name)["config"]["learner"] == learner
    row, _, _ = check_held_row(name, learner)
    assert runs_meeting_the_targets(name) == list(range(120, 501, 10))
    assert "every evaluation from run 120 on" in row
    held_out = f"{name}-seeds10-19"
    assert bench(held_out)["config"]["first_seed"] == 10
    assert runs_meeting_the_targets(held_out) == list(range(120, 501, 10))
    last = curve_point(held_out, 500)
    expected = f"{last['success']:.1f} % success, {last['steps']:.1f} steps, reward "
    assert (
        expected + f"{interval(last, 'reward', 2)} at run 500, every figure met from run 120" in row
    )


def test_regret_excess_figures_are_the_json() -> None:
    plain = bench("mountain-car-regret-lambda")["checkpoints"][-1]
    held = bench("mountain-car-regret-lambda-hold")["checkpoints"][-1]
    assert plain["runs"] == held["runs"] == 500
    assert bench("mountain-car-regret-lambda-hold")["config"]["explore_hold"] == 10
    text = RESULTS_FLAT
    excess, kept = plain["excess_steps"], held["excess_steps"]
    assert f"the median start takes {excess['quantiles']['50']:.0f} steps more" in text
    assert f"and {excess['extra_swing_share']:.0f} % of the starts take a whole extra swing" in text
    assert f"{excess['extra_swing_steps_per_start']:.1f} of the {excess['mean']:.1f} steps" in text
    assert kept["quantiles"]["50"] == 0.0
    assert f"the 90th percentile is {kept['quantiles']['90']:.0f} over" in text
    assert f"(against {excess['quantiles']['90']:.0f})" in text
    swings = f"{kept['extra_swing_share']:.0f} % of the starts"
    assert f"({swings}, {kept['extra_swing_steps_per_start']:.1f} steps a start)" in text
    regions = {row["region"]: row for row in plain["regions"]}
    top = regions["near the top"]
    assert f"({top['steps']:,} against {top['optimal_steps']:,} over the 100 runs)" in text
    middle = [regions["left slope"], regions["valley"]]
    valley_steps = sum(r["steps"] for r in middle)
    valley_optimal = sum(r["optimal_steps"] for r in middle)
    assert f"({valley_steps:,} against {valley_optimal:,})" in text


def test_explore_less_row_is_the_json() -> None:
    name = f"{SHIFT}-target-lambda-explore-less"
    config = bench(name)["config"]
    assert (config["epsilon"], config["sigma"], config["trace_decay"]) == (0.1, 0.5, 0.9)
    last = curve_point(name, 500)
    row = next(line for line in README.splitlines() if "--epsilon 0.1 --sigma 0.5`" in line)
    expected = f"{last['success']:.1f} % success, {last['steps']:.1f} steps, reward "
    assert expected + f"{interval(last, 'reward', 2)} at run 500" in row
    assert runs_meeting_the_targets(name) == [130, *range(180, 261, 10), 300]
    assert "hold at runs 130, 180-260 and 300" in RESULTS_FLAT


def test_plain_hedger_lambda_row_is_the_json() -> None:
    last = curve_point("mountain-car-hedger-lambda", 500)
    first = curve_point("mountain-car-hedger-lambda", 0)
    row = next(line for line in README.splitlines() if "--learner hedger --trace-decay" in line)
    assert f"{last['success']:.1f} % success, {last['steps']:.1f} steps" in row
    assert f"reward {interval(last, 'reward', 2)} at run 500" in row
    assert f"({first['success']:.1f} % and {first['steps']:.1f} steps already" in row


def test_lambda_figure_7_7_is_the_compare_of_the_two_jsons() -> None:
    rows = compare(
        bench("mountain-car-hedger-lambda"), bench("mountain-car-lwa-lambda"), [10, 20], ("h", "l")
    )
    p = {(r["runs"], r["metric"]): r["p"] for r in rows}
    assert max(p[(runs, m)] for runs in (10, 20) for m in ("steps", "success")) <= 0.025
    assert min(p[(10, "reward")], p[(20, "reward")]) > 0.05  # not better in reward
    text = RESULTS_FLAT
    assert f"steps (p = {p[(10, 'steps')]:.4f} and {p[(20, 'steps')]:.4f})" in text
    assert f"success (p = {p[(10, 'success')]:.3f} and {p[(20, 'success')]:.3f})" in text


def test_held_figure_7_7_is_the_compare_of_the_two_jsons() -> None:
    held, lwa = bench(f"{SHIFT}-target-lambda-hold"), bench("mountain-car-lwa-lambda-hold")
    assert (lwa["config"]["trace_decay"], lwa["config"]["explore_hold"]) == (0.9, 10)
    rows = compare(held, lwa, [10, 20], ("h", "l"))
    found = {(r["runs"], r["metric"]): r for r in rows}
    text = RESULTS_FLAT
    reward = found[(20, "reward")]
    both = f"{reward['better_mean']:.2f} against {reward['worse_mean']:.2f}"
    assert f"({both}, p = {reward['p']:.3f})" in text
    assert reward["p"] < 0.05 and found[(10, "reward")]["p"] > 0.05
    steps, success = found[(10, "steps")], found[(10, "success")]
    assert steps["p"] > 0.5 and success["p"] > 0.5  # worse, not better
    lwa_at_10 = f"{steps['worse_mean']:.1f} and {success['worse_mean']:.1f} %"
    ours_at_10 = f"{steps['better_mean']:.1f} steps and {success['better_mean']:.1f} %"
    assert f"({ours_at_10} against LWA's {lwa_at_10})" in text
    late = f"(p = {found[(20, 'steps')]['p']:.2f} and {found[(20, 'success')]['p']:.2f})"
    assert late in text
    assert f"(p = {reward['p']:.3f})" in README


def early_rewards_are_better_as_stated(rows: list[dict]) -> dict[tuple[int, str], dict]:
    """compare()'s rows by (runs, metric), once RESULTS is found to state each early reward
    test as "<ours> against <LWA's> at run r (p = ...)" and each is significant."""
    found = {(r["runs"], r["metric"]): r for r in rows}
    text = RESULTS_FLAT
    for runs in (10, 20):
        reward = found[(runs, "reward")]
        both = f"{reward['better_mean']:.2f} against {reward['worse_mean']:.2f}"
        assert f"{both} at run {runs} (p = {reward['p']:.2g})" in text
        assert reward["p"] < 0.05
    return found


def test_half_action_weight_figure_7_7_is_the_compare_of_the_two_jsons() -> None:
    half, lwa = bench(f"{SHIFT}-target-a0.5-lambda-hold"), bench("mountain-car-lwa-lambda-hold")
    assert half["config"]["learner"] == "hedger-shift-target-a0.5"
    for config in (half["config"], lwa["config"]):
        assert (config["trace_decay"], config["explore_hold"]) == (0.9, 10)
    found = early_rewards_are_better_as_stated(compare(half, lwa, [10, 20], ("h", "l")))
    for runs in (10, 20):
        assert found[(runs, "steps")]["p"] > 0.05 and found[(runs, "success")]["p"] > 0.05
    p = f"(p = {found[(10, 'reward')]['p']:.2g} and {found[(20, 'reward')]['p']:.2g})"
    assert p in README_FLAT


def test_half_action_weight_figure_7_7_pooled_over_20_seeds_is_the_compare() -> None:
    half = [f"{SHIFT}-target-a0.5-lambda-hold", f"{SHIFT}-target-a0.5-lambda-hold-seeds10-19"]
    lwa = ["mountain-car-lwa-lambda-hold", "mountain-car-lwa-lambda-hold-seeds10-19"]
    sides = [pool([bench(name) for name in side], side) for side in (half, lwa)]
    rows = compare(*sides, [10, 20], ("h", "l"))
    assert all(row["seeds"] == [20, 20] for row in rows)
    found = early_rewards_are_better_as_stated(rows)
    text = RESULTS_FLAT
    steps = [found[(runs, "steps")] for runs in (10, 20)]
    success = [found[(runs, "success")] for runs in (10, 20)]
    assert all(0.05 < row["p"] < 0.5 for row in steps + success)  # ahead, not significant
    cells = [
        f"Steps: {steps[0]['better_mean']:.1f} against {steps[0]['worse_mean']:.1f} "
        f"(p = {steps[0]['p']:.2g}) and {steps[1]['better_mean']:.1f} against "
        f"{steps[1]['worse_mean']:.1f} (p = {steps[1]['p']:.2g})",
        f"Success: {success[0]['better_mean']:.1f} % against {success[0]['worse_mean']:.1f} % "
        f"(p = {success[0]['p']:.2g}) and {success[1]['better_mean']:.1f} % against "
        f"{success[1]['worse_mean']:.1f} % (p = {success[1]['p']:.2g})",
    ]
    for cell in cells:
        assert cell in text


def test_the_confirmatory_figure_7_7_run_is_the_compare_of_its_two_jsons() -> None:
    half = bench(f"{SHIFT}-target-a0.5-lambda-hold-20-runs-seeds20-39")
    lwa = bench("mountain-car-lwa-lambda-hold-seeds20-39")
    for found in (half, lwa):
        assert (found["config"]["first_seed"], found["config"]["seeds"]) == (20, 20)
    rows = {(r["runs"], r["metric"]): r for r in compare(half, lwa, [10, 20], ("h", "l"))}
    text = RESULTS_FLAT
    for metric, digits, unit in (("reward", 2, ""), ("steps", 1, ""), ("success", 1, " %")):
        early, late = (rows[(runs, metric)] for runs in (10, 20))
        assert early["p"] < 0.05 and late["p"] < 0.05
        said = " and ".join(
            f"{r['better_mean']:.{digits}f}{unit} against {r['worse_mean']:.{digits}f}{unit} "
            f"(p = {r['p']:.2g})"
            for r in (early, late)
        )
        assert f"{metric} {said}" in text


LONG_TARGET = ("seeds-0-1", "seeds-2-5")  # hedger-shift-target to 1000 runs, two bench runs


def test_hedger_shift_target_at_1000_runs_is_the_json() -> None:
    finals = []
    for part in LONG_TARGET:
        found = bench(f"{SHIFT}-target-1000-{part}")
        for offset, curve in enumerate(found["seeds"]):
            at = {point["runs"]: point for point in curve}
            half, last = at[500], at[1000]
            seed = found["config"]["first_seed"] + offset
            cells = [
                str(seed),
                f"{half['reward']:.2f}, {half['success']:.0f} %",
                f"{last['reward']:.2f}",
                f"{last['steps']:.1f}",
                f"{last['success']:.0f} % |",
            ]
            assert "| " + " | ".join(cells) in RESULTS, seed
            finals.append(last)
    reward, steps, success = (mean_ci([p[key] for p in finals]) for key in MEASURES)
    summary = (
        f"reward {reward[0]:.2f} ± {reward[1]:.2f}, {steps[0]:.1f} ± {steps[1]:.1f} steps, "
        f"{success[0]:.1f} ± {success[1]:.1f} %"
    )
    assert summary in RESULTS_FLAT
    assert f"reward {reward[0]:.2f} ± {reward[1]:.2f} at run 1000" in README


def test_line_car_store_figures_are_the_json() -> None:
    both = bench("line-car-store")["summary"]["both_on_track"]
    readme, results = README_FLAT, RESULTS_FLAT  # across line breaks
    figure = f"total {both['q_star_mean']:.2f}"
    assert figure in readme and figure in results
    assert f"{both['learned_mean']:.2f} with their learned values" in results


def github_anchor(heading: str) -> str:
    """The anchor GitHub gives a heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def anchors(text: str) -> set[str]:
    """Every heading's anchor and every explicit <a id> of a markdown file."""
    targets = {github_anchor(h) for h in re.findall(r"^#+\s+(.*)$", text, re.MULTILINE)}
    return targets | set(re.findall(r'<a id="([^"]+)"></a>', text))


def test_the_record_files_are_the_ones_the_index_lists():
    listed = set(re.findall(r"\]\((results-[\w-]+\.md)\)", RECORD["RESULTS.md"]))
    on_disk = {path.name for path in (ROOT / "docs").glob("results-*.md")}
    assert listed == on_disk == set(RECORD_FILES[1:])


def test_every_link_into_the_results_record_lands_on_a_file_and_a_heading():
    links = re.findall(r"docs/(RESULTS|results-[\w-]+)\.md(?:#([\w-]+))?\)", README)
    assert len(links) >= 10  # the README's "more" links, one per finding
    missing = [
        (name, anchor)
        for name, anchor in links
        if f"{name}.md" not in RECORD or (anchor and anchor not in anchors(RECORD[f"{name}.md"]))
    ]
    assert not missing, f"README links to no file or heading of the results record: {missing}"


def test_links_between_the_record_files_land_on_a_file_and_a_heading():
    links = [
        (source, name, anchor)
        for source, text in RECORD.items()
        for name, anchor in re.findall(
            r"\]\(((?:RESULTS|results-[\w-]+)\.md)(?:#([\w-]+))?\)", text
        )
    ]
    assert len(links) >= 5
    missing = [
        link
        for link in links
        if link[1] not in RECORD or (link[2] and link[2] not in anchors(RECORD[link[1]]))
    ]
    assert not missing, f"record links to no file or heading: {missing}"
