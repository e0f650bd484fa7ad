"""The ablation bench: combinations, with/without statistics on hand-computed samples, runs."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import pytest
from scipy import stats

from learner.experiments.ablation import (
    BASE_6_3,
    COMBINATIONS,
    FEATURES,
    NO_Q_BOUNDS,
    AblationConfig,
    Combination,
    all_combinations,
    compare,
    curves_path,
    experiment_value,
    feature_effects,
    multiple_feature_comparisons,
    parse_combinations,
    run_experiment,
    verdict,
    welch_p,
)
from learner.experiments.benches import all_benches
from learner.experiments.mountain_car import (
    LEARNERS,
    MountainCarProtocol,
    make_hedger,
    run_seed,
)
from learner.hedger import HedgerParams
from server.cli import main
from sim.mountain_car import MountainCarEnv

KEYS = [f.key for f in FEATURES]
TINY = MountainCarProtocol(demonstrations=1, runs=2, evaluate_every=1, max_steps=10)


# ---- the combinations ---------------------------------------------------------------------
def test_the_32_combinations_are_distinct_and_each_feature_is_on_in_16():
    combinations = all_combinations()
    assert COMBINATIONS == 32
    assert len(set(combinations)) == 32
    assert [c.index for c in combinations] == list(range(32))
    for key in KEYS:
        assert sum(c.has(key) for c in combinations) == 16
    assert not any(combinations[0].has(k) for k in KEYS)
    assert all(combinations[31].has(k) for k in KEYS)
    assert combinations[31].label == "IVH LWA RU AB RC"
    assert combinations[0].label == "--- --- -- -- --"


def test_every_feature_reaches_its_switch_and_the_rest_is_the_mountain_car_hedger():
    env = MountainCarEnv()
    switches = ("use_hull", "use_lwa", "smoothing", "auto_bandwidth")
    for key, switch in zip(KEYS[:4], switches, strict=True):
        for on in (False, True):
            combination = Combination(**{k: (k == key) == on for k in KEYS})
            params = make_hedger(env, TINY, **combination.hedger_overrides()).params
            assert getattr(params, switch) is on
            assert params.k == LEARNERS["hedger"]["k"]
            assert params.input_weights == LEARNERS["hedger"].get("input_weights")
            assert params.bandwidth == HedgerParams().bandwidth  # the fixed one when off
    everything = Combination.from_index(31)
    # The mountain-car bench's HEDGER is every feature but the per-leaf bandwidth.
    as_the_bench = replace(everything, automatic_bandwidth=False)
    assert (
        make_hedger(env, TINY, **as_the_bench.hedger_overrides()).params
        == make_hedger(env, TINY, **LEARNERS["hedger"]).params
    )
    assert everything.jaql_params(TINY).reverse_cache
    assert not Combination.from_index(15).jaql_params(TINY).reverse_cache
    assert Combination.from_index(15).jaql_params(TINY).sigma == TINY.sigma


def test_the_ivh_check_off_drops_the_q_bounds_too_unless_hull_only():
    no_ivh = Combination.from_index(30)  # everything but the IVH check
    assert no_ivh.hedger_overrides()["reward_bounds"] == NO_Q_BOUNDS
    assert "reward_bounds" not in no_ivh.hedger_overrides(hull_only=True)
    assert "reward_bounds" not in Combination.from_index(31).hedger_overrides()


def test_a_combination_index_outside_0_to_31_is_refused():
    for bad in (-1, 32, 1.5, True):
        with pytest.raises(ValueError, match="from 0 to 31"):
            Combination.from_index(bad)


# ---- statistics -------------------------------------------------------------------------
def test_welch_p_is_the_hand_computed_two_sided_test():
    low, high = [1.0, 2.0, 3.0, 4.0], [3.0, 4.0, 5.0, 6.0]
    # means 2.5 and 4.5, variances 5/3: se^2 = 2 * (5/3) / 4, t = -2 / sqrt(5/6), df = 6
    t, df = -2 / math.sqrt(5 / 6), 6.0
    assert welch_p(low, high) == pytest.approx(2 * stats.t.sf(abs(t), df))
    assert 0.05 < welch_p(low, high) < 0.1  # p = 0.071: not significant at 95 %
    shifted = [x + 9 for x in low]  # t = 9 / sqrt(5/6) = 9.86
    assert welch_p(shifted, low) == pytest.approx(2 * stats.t.sf(9 / math.sqrt(5 / 6), df))


def test_welch_p_on_constant_identical_and_too_small_samples():
    assert welch_p([1.0, 2.0, 4.0], [1.0, 2.0, 4.0]) == pytest.approx(1.0)
    assert welch_p([3.0, 3.0], [3.0, 3.0]) == 1.0
    assert welch_p([3.0, 3.0], [5.0, 5.0]) == 0.0
    assert welch_p([3.0], [1.0, 2.0]) is None


def test_verdicts_read_like_table_6_1():
    significant = welch_p([10.0, 11.0, 12.0, 13.0], [1.0, 2.0, 3.0, 4.0])
    assert verdict(11.5, 2.5, significant, "reward") == "+"
    assert verdict(11.5, 2.5, significant, "success") == "+"
    assert verdict(11.5, 2.5, significant, "steps") == "-"  # more steps with it: worse
    assert verdict(2.5, 11.5, significant, "steps") == "+"
    assert verdict(2.5, 11.5, significant, "reward") == "-"
    assert verdict(2.5, 4.5, 0.071, "reward") == "."
    assert verdict(2.5, 2.5, 1.0, "reward") == "."
    assert verdict(2.5, 3.5, None, "reward") == "."


def test_compare_gives_means_student_intervals_p_and_verdict():
    found = compare([10.0, 11.0, 12.0, 13.0], [1.0, 2.0, 3.0, 4.0], "steps")
    half = stats.t.ppf(0.975, 3) * math.sqrt(5 / 3) / 2  # t * s / sqrt(n), n = 4
    assert found["with"] == 11.5 and found["without"] == 2.5
    assert found["with_ci"] == pytest.approx(half) and found["without_ci"] == pytest.approx(half)
    assert found["p"] < 0.001
    assert found["verdict"] == "-"
    assert (found["n_with"], found["n_without"]) == (4, 4)
    same = compare([1.0, 2.0, 4.0], [1.0, 2.0, 4.0], "reward")
    assert same["p"] == pytest.approx(1.0) and same["verdict"] == "."


def fake_curve(c: Combination, seed: int) -> list[dict[str, float]]:
    """Reward grows with the IVH check, steps fall with region updating, success falls with
    the reverse cache; every other feature changes nothing. The first evaluation is flat."""
    final = {
        "reward": 0.5 * c.ivh_check + 0.1 * seed,
        "steps": 100.0 - 20 * c.region_smoothing + 2 * seed,
        "success": 50.0 - 10 * c.reverse_cache + seed,
    }
    return [{"runs": 0, "reward": 0.0, "steps": 200.0, "success": 0.0}, {"runs": 10, **final}]


FAKE = [(c, [fake_curve(c, seed) for seed in (0, 1)]) for c in all_combinations()]


def test_feature_effects_average_all_combinations_with_against_without():
    effects = feature_effects(FAKE, "final")
    ivh = effects["ivh_check"]["reward"]
    assert ivh["with"] == pytest.approx(0.55) and ivh["without"] == pytest.approx(0.05)
    assert (ivh["n_with"], ivh["n_without"]) == (32, 32)  # 16 combinations x 2 seeds
    # 16 values 0.5 and 16 values 0.6: s = 0.05 * sqrt(32 / 31)
    half = stats.t.ppf(0.975, 31) * 0.05 * math.sqrt(32 / 31) / math.sqrt(32)
    assert ivh["with_ci"] == pytest.approx(half)
    assert ivh["verdict"] == "+"
    region = effects["region_smoothing"]["steps"]
    assert (region["with"], region["without"]) == (pytest.approx(81.0), pytest.approx(101.0))
    assert region["verdict"] == "+"  # fewer steps
    cache = effects["reverse_cache"]["success"]
    assert (cache["with"], cache["without"]) == (pytest.approx(40.5), pytest.approx(50.5))
    assert cache["verdict"] == "-"
    unchanged = effects["averaging_when_unsure"]["reward"]  # the same 32 values each side
    assert unchanged["with"] == pytest.approx(unchanged["without"])
    assert unchanged["p"] == pytest.approx(1.0) and unchanged["verdict"] == "."
    bandwidth = effects["automatic_bandwidth"]  # changes nothing in the fake results
    assert "".join(bandwidth[m]["verdict"] for m in ("reward", "steps", "success")) == "..."


def test_the_curve_mean_averages_every_evaluation_of_an_experiment():
    curve = fake_curve(Combination.from_index(31), 1)  # final reward 0.6, first 0.0
    assert experiment_value(curve, "reward", "final") == pytest.approx(0.6)
    assert experiment_value(curve, "reward", "curve") == pytest.approx(0.3)
    effects = feature_effects(FAKE, "curve")
    assert effects["ivh_check"]["reward"]["with"] == pytest.approx(0.275)
    assert effects["region_smoothing"]["steps"]["with"] == pytest.approx((200 + 81) / 2)
    with pytest.raises(ValueError, match="'middle'"):
        experiment_value(curve, "reward", "middle")


def test_a_feature_never_off_cannot_be_judged():
    with pytest.raises(ValueError, match="'ivh_check' is off in none"):
        feature_effects([FAKE[31]], "final")


def test_figures_6_4_and_6_5_add_one_feature_to_ivh_region_and_bandwidth():
    comparisons = multiple_feature_comparisons(FAKE)
    assert BASE_6_3.index == 13  # IVH (1) + region updating (4) + automatic bandwidth (8)
    lwa, cache = comparisons["figure 6.4"], comparisons["figure 6.5"]
    assert (lwa["with_combination"], lwa["without_combination"]) == (15, 13)
    assert (cache["with_combination"], cache["without_combination"]) == (29, 13)
    assert cache["final"]["success"]["with"] == pytest.approx(40.5)
    assert cache["final"]["success"]["without"] == pytest.approx(50.5)
    assert [p["runs"] for p in cache["curve_with"]] == [0, 10]
    assert multiple_feature_comparisons([FAKE[0], FAKE[31]]) == {}


# ---- arguments --------------------------------------------------------------------------
def test_bad_arguments_name_the_value_and_the_fix():
    with pytest.raises(ValueError, match=r"--runs must be .* got 0; pass e.g. --runs 50"):
        AblationConfig(runs=0)
    with pytest.raises(ValueError, match=r"--evaluate-every .* got -3"):
        AblationConfig(evaluate_every=-3)
    with pytest.raises(ValueError, match=r"got 'a,b'; pass e.g. --combinations 0,31"):
        parse_combinations("a,b")
    with pytest.raises(ValueError, match="got 40"):
        AblationConfig(combinations=parse_combinations("0,40"))
    with pytest.raises(ValueError, match="twice"):
        AblationConfig(combinations=(0, 31, 0))
    with pytest.raises(ValueError, match="'Reverse Cache' on and off"):
        AblationConfig(combinations=(0, 15))
    assert parse_combinations(None) == tuple(range(32))
    assert curves_path("docs/ablation.png").name == "ablation-curves.png"


def test_a_bad_option_exits_with_the_message(capsys):
    assert main(["bench", "ablation", "--seeds", "0"]) == 2
    assert "--seeds must be an int of at least 1, got 0" in capsys.readouterr().err


# ---- runs -------------------------------------------------------------------------------
def test_every_feature_on_reproduces_the_mountain_car_experiment():
    assert run_experiment(Combination.from_index(31), 0, TINY) == run_seed(0, TINY)


def test_the_curve_ends_with_an_evaluation_after_the_last_run():
    protocol = MountainCarProtocol(demonstrations=1, runs=3, evaluate_every=2, max_steps=10)
    curve = run_experiment(Combination.from_index(0), 1, protocol)
    assert [point["runs"] for point in curve] == [0, 2, 3]


def test_the_bench_is_registered_and_writes_its_figures(tmp_path, capsys):
    assert "ablation" in {bench.name for bench in all_benches()}
    path, png = tmp_path / "ablation.json", tmp_path / "ablation.png"
    arguments = ["--runs", "1", "--seeds", "1", "--workers", "1", "--evaluate-every", "1"]
    arguments += ["--combinations", "0,13,15,29,31", "--demonstrations", "1", "--max-steps", "8"]
    code = main(["bench", "ablation", *arguments, "--json", str(path), "--plot", str(png)])
    assert code == 0
    figures = json.loads(path.read_text())
    assert set(figures["features"]) == set(KEYS)
    for effects in (figures["features"], figures["features_curve_mean"]):
        for per_metric in effects.values():
            assert set(per_metric) == {"reward", "steps", "success"}
            for found in per_metric.values():
                assert {"with", "with_ci", "without", "without_ci", "p", "verdict"} <= set(found)
                assert found["verdict"] in {"+", "-", "."}
    assert figures["table_6_1"]["ivh_check"] == {"reward": "+", "steps": "+", "success": "+"}
    assert [c["index"] for c in figures["combinations"]] == [0, 13, 15, 29, 31]
    assert [p["runs"] for p in figures["combinations"][0]["curve"]] == [0, 1]
    assert set(figures["comparisons"]) == {"figure 6.4", "figure 6.5"}
    assert figures["seconds"] > 0
    assert figures["config"]["runs"] == 1 and figures["config"]["dissertation_runs"] == 500
    for image in (png, curves_path(png)):
        assert image.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    out = capsys.readouterr().out
    assert "the dissertation used 500 runs" in out
    assert "finished 5 of 5" in out
