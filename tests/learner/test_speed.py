"""jaql bench speed (4.7): the naive baseline answers what HEDGER answers, and the JSON."""

import numpy as np

from learner.experiments.speed import filled_hedger, interior_value, measure_case, naive_predict


def test_the_naive_baseline_predicts_what_hedger_predicts():
    hedger = filled_hedger(3, 800, np.random.default_rng(0))
    queries = np.random.default_rng(1).uniform(0.1, 0.9, size=(40, 3))
    fast = hedger.predict(queries[:, :-1], queries[:, -1:])
    scaled = hedger.scale(queries[:, :-1], queries[:, -1:])
    naive = np.array([naive_predict(hedger, q) for q in scaled])
    confident = fast.source == 0  # the naive way has no LWA fallback
    assert confident.sum() > 20
    np.testing.assert_allclose(fast.values[confident], naive[confident], atol=1e-10)


def test_interior_surface_has_its_best_action_inside_the_range():
    hedger = filled_hedger(3, 3000, np.random.default_rng(2), interior_value)
    for x0 in (0.25, 0.5, 0.75):
        found = hedger.greedy([x0, 0.5])
        assert abs(found.action[0] - (0.2 + 0.6 * x0)) < 0.1


def test_a_case_reports_every_figure_of_the_issue_schema():
    case = measure_case(3, 300, seed=0, budget=0.01)
    for key in ("predict_per_s", "batch_predict_per_s", "greedy_per_s", "steps_per_s"):
        assert case[key] > 0 and case["naive"][key] > 0
        assert case["speedup"][key] == case[key] / case["naive"][key]
    assert case["dims"] == 3 and case["n"] == 300 and case["greedy_interior_per_s"] > 0
    assert 0 < case["memory_mb"] < 1
