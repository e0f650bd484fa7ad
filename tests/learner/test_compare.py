"""jaql bench compare: one-sided Welch tests between learners (figure 7.7)."""

import json

import numpy as np
import pytest
from scipy import stats

from learner.experiments.compare import compare, one_sided_welch, pool
from server.cli import main


def figures(values_at_10, values_at_20):
    """A learning bench's --json with one curve per seed."""
    return {
        "seeds": [
            [
                {"runs": 0, "reward": 0.0, "steps": 100.0},
                {"runs": 10, "reward": a, "steps": 100 - 10 * a},
                {"runs": 20, "reward": b, "steps": 100 - 10 * b},
            ]
            for a, b in zip(values_at_10, values_at_20, strict=True)
        ]
    }


def test_one_sided_welch_is_the_hand_computed_test():
    a, b = [3.1, 2.9, 3.4, 3.0, 3.3], [2.5, 2.8, 2.2, 2.9]
    va, vb = np.var(a, ddof=1) / len(a), np.var(b, ddof=1) / len(b)
    t = (np.mean(a) - np.mean(b)) / np.sqrt(va + vb)
    df = (va + vb) ** 2 / (va**2 / (len(a) - 1) + vb**2 / (len(b) - 1))
    assert one_sided_welch(a, b, True) == pytest.approx(stats.t.sf(t, df), rel=1e-12)
    assert one_sided_welch(a, b, False) == pytest.approx(stats.t.cdf(t, df), rel=1e-12)


def test_compare_reads_each_seed_at_the_asked_runs_and_knows_fewer_steps_is_better():
    rng = np.random.default_rng(0)
    better = figures(rng.normal(1.0, 0.1, 10), rng.normal(1.0, 0.1, 10))
    worse = figures(rng.normal(0.5, 0.1, 10), rng.normal(0.9, 0.1, 10))
    rows = {(r["runs"], r["metric"]): r for r in compare(better, worse, [10, 20], ("a", "b"))}
    assert rows[10, "reward"]["p"] < 1e-6 and rows[10, "steps"]["p"] < 1e-6
    assert rows[10, "reward"]["seeds"] == [10, 10]
    assert rows[20, "reward"]["p"] > rows[10, "reward"]["p"]
    # The same samples swapped: the test turns round.
    swapped = {(r["runs"], r["metric"]): r for r in compare(worse, better, [10], ("b", "a"))}
    assert swapped[10, "reward"]["p"] > 1 - 1e-6


def test_missing_evaluations_are_named(tmp_path):
    with pytest.raises(ValueError, match=r"no evaluation after 15 runs; it has \[0, 10, 20\]"):
        compare(figures([1], [1]), figures([1], [1]), [15], ("a", "b"))
    with pytest.raises(ValueError, match="no per-seed curves"):
        compare({"curve": []}, figures([1], [1]), [10], ("a", "b"))


def test_the_command_line_writes_the_tests(tmp_path):
    a, b, out = tmp_path / "a.json", tmp_path / "b.json", tmp_path / "out.json"
    a.write_text(json.dumps(figures([1.0, 1.2, 0.9], [1.0, 1.1, 1.2])))
    b.write_text(json.dumps(figures([0.1, 0.3, 0.2], [0.2, 0.1, 0.0])))
    main(["bench", "compare", str(a), str(b), "--at", "10", "20", "--json", str(out)])
    written = json.loads(out.read_text())
    assert {row["runs"] for row in written["tests"]} == {10, 20}
    assert all(row["p"] < 0.05 for row in written["tests"])


def bench_run(values_at_10, first_seed, learner="hedger", runs=20):
    """figures() as a bench writes them: with the config naming the learner and the seeds."""
    found = figures(values_at_10, values_at_10)
    config = {"learner": learner, "trace_decay": 0.9, "seeds": len(values_at_10), "runs": runs}
    return {**found, "config": {**config, "first_seed": first_seed, "workers": 2}}


def test_pooled_runs_are_tested_as_one_sample():
    rng = np.random.default_rng(1)
    a, b, c = (rng.normal(mean, 0.3, 6) for mean in (1.0, 1.1, 0.8))
    pooled = pool([bench_run(a, 0), bench_run(b, 6, runs=500)], ["a", "b"])
    assert pooled["config"]["seed_numbers"] == list(range(12))
    row = compare(pooled, bench_run(c, 0, "lwa"), [10], ("ab", "c"))[0]
    assert row["seeds"] == [12, 6]
    expected = stats.ttest_ind(np.r_[a, b], c, equal_var=False, alternative="greater").pvalue
    assert row["p"] == pytest.approx(expected, rel=1e-12)


def test_pooling_refuses_overlapping_seeds_other_settings_and_unnamed_seeds():
    with pytest.raises(ValueError, match="seed 3 is in both a and b"):
        pool([bench_run([1, 2, 3, 4], 0), bench_run([1, 2], 3)], ["a", "b"])
    with pytest.raises(ValueError, match=r"b ran another setting than a \(learner differ\)"):
        pool([bench_run([1, 2], 0), bench_run([1, 2], 2, "lwa")], ["a", "b"])
    short = bench_run([1, 2], 2)
    short["seeds"].pop()
    with pytest.raises(ValueError, match="b has 1 per-seed curves where its config says 2"):
        pool([bench_run([1, 2], 0), short], ["a", "b"])
    with pytest.raises(ValueError, match="does not say which seeds it ran"):
        pool([figures([1], [1]), figures([2], [2])], ["a", "b"])


def test_the_command_line_pools_each_side(tmp_path):
    paths = [tmp_path / f"{name}.json" for name in ("a", "a2", "b", "b2")]
    sides = [bench_run([1.0, 1.2], 0), bench_run([0.9, 1.1], 2)]
    sides += [bench_run([0.1, 0.3], 0, "lwa"), bench_run([0.2, 0.0], 2, "lwa")]
    for path, found in zip(paths, sides, strict=True):
        path.write_text(json.dumps(found))
    out = tmp_path / "out.json"
    a, a2, b, b2 = map(str, paths)
    main(["bench", "compare", a, b, "--better-also", a2, "--worse-also", b2, "--json", str(out)])
    written = json.loads(out.read_text())
    assert all(row["seeds"] == [4, 4] for row in written["tests"])
    assert written["better"] == f"{a} + {a2}"
