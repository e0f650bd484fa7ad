"""jaql bench compare: one-sided Welch tests between learners (figure 7.7)."""

import json

import numpy as np
import pytest
from scipy import stats

from learner.experiments.compare import compare, one_sided_welch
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
