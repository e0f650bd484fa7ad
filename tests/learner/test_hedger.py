"""HEDGER prediction and training (algorithms 7-8) against hand computations and lstsq."""

import functools
import json
from dataclasses import replace

import numpy as np
import pytest

from learner.bandwidth import Fallback, select_bandwidth
from learner.hedger import Hedger, HedgerParams, Reason, Source
from learner.lwr import gaussian_kernel

UNIT = ([0.0, 0.0], [1.0, 1.0], [0.0], [1.0])  # 2-D state, 1-D action, all in [0, 1]


def filled(params: HedgerParams, value_of, n_side: int = 9) -> Hedger:
    """A HEDGER whose store holds a regular grid over the unit cube with given values."""
    hedger = Hedger(*UNIT, params)
    axis = np.linspace(0.0, 1.0, n_side)
    grid = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)
    for point in grid:
        hedger.add_point(point[:2], point[2:], value_of(point))
    return hedger


def linear(point):
    return 0.5 + 2.0 * point[0] - 1.0 * point[1] + 0.5 * point[2]


FIXED = HedgerParams(auto_bandwidth=False, bandwidth=0.3, reward_bounds=(-10.0, 10.0), k=8)


def test_empty_store_answers_the_default():
    hedger = Hedger(*UNIT, HedgerParams(default_q=0.0))
    prediction = hedger.predict([[0.5, 0.5]], [[0.5]])
    assert prediction.values.tolist() == [0.0]
    assert prediction.source.tolist() == [Source.DEFAULT]
    assert prediction.reason.tolist() == [Reason.TOO_FEW_POINTS]


def test_lwr_is_exact_on_linear_values_inside_the_data():
    hedger = filled(FIXED, linear)
    rng = np.random.default_rng(0)
    queries = rng.uniform(0.1, 0.9, size=(50, 3))
    prediction = hedger.predict(queries[:, :2], queries[:, 2:])
    confident = prediction.source == Source.LWR
    assert confident.mean() > 0.9
    np.testing.assert_allclose(
        prediction.values[confident], [linear(q) for q in queries[confident]], atol=1e-8
    )
    assert hedger.confident_share == pytest.approx(confident.mean())


def test_far_query_is_unsure_and_lwa_or_default_answers():
    # Data only in the lower corner: a query at the far corner has no k points in radius.
    lwa = Hedger(*UNIT, FIXED)
    default = Hedger(*UNIT, HedgerParams(**{**FIXED.__dict__, "use_lwa": False}))
    for h in (lwa, default):
        for point in np.random.default_rng(1).uniform(0, 0.3, size=(60, 3)):
            h.add_point(point[:2], point[2:], 1.0)
    near_edge = np.array([[0.5, 0.5, 0.5]])
    a = lwa.predict(near_edge[:, :2], near_edge[:, 2:])
    b = default.predict(near_edge[:, :2], near_edge[:, 2:])
    assert a.reason[0] != Reason.CONFIDENT and b.reason[0] == a.reason[0]
    assert b.source[0] == Source.DEFAULT and b.values[0] == 0.0
    if a.source[0] == Source.LWA:
        assert a.values[0] == pytest.approx(1.0)  # an average of ones


def test_outside_hull_is_refused_and_the_switch_turns_the_check_off():
    # Points on a plane (action fixed at 0.5): a query off the plane is outside their hull.
    params = HedgerParams(auto_bandwidth=False, bandwidth=1.0, reward_bounds=(-10, 10), k=8)
    hedger = Hedger(*UNIT, params)
    for s in np.random.default_rng(2).uniform(0.3, 0.7, size=(40, 2)):
        hedger.add_point(s, [0.5], 1.0)
    off_plane = hedger.predict([[0.5, 0.5]], [[0.95]])
    assert off_plane.reason[0] == Reason.OUTSIDE_HULL
    no_hull = Hedger(*UNIT, HedgerParams(**{**params.__dict__, "use_hull": False}))
    no_hull.tree, no_hull.values = hedger.tree, hedger.values
    assert no_hull.predict([[0.5, 0.5]], [[0.95]]).reason[0] != Reason.OUTSIDE_HULL


def test_all_negative_rewards_keep_true_values_inside_the_bounds():
    # Line-car: every reward is negative, so every true Q is negative; Q_max must be 0.
    params = HedgerParams(auto_bandwidth=False, bandwidth=0.3, k=8, gamma=0.99)
    hedger = filled(params, lambda p: -3.0 - p[0])
    hedger.observe_reward(-0.1)
    hedger.observe_reward(-0.02)
    q_min, q_max = hedger.q_bounds()
    assert q_max == 0.0 and q_min == pytest.approx(-0.1 / (1 - 0.99))
    prediction = hedger.predict([[0.5, 0.5]], [[0.5]])
    assert prediction.reason[0] == Reason.CONFIDENT
    assert prediction.values[0] == pytest.approx(-3.5)


def test_n_step_bound_is_the_finite_geometric_sum():
    hedger = Hedger(*UNIT, HedgerParams(gamma=0.9, horizon=3, reward_bounds=(-1.0, 2.0)))
    total = 1 + 0.9 + 0.81 + 0.729
    assert hedger.q_bounds() == pytest.approx((-1.0 * total, 2.0 * total))


def test_default_outside_declared_bounds_is_refused():
    with pytest.raises(ValueError, match="default_q"):
        Hedger(*UNIT, HedgerParams(reward_bounds=(1.0, 2.0), default_q=-5.0))


def test_first_update_stores_alpha_times_reward_and_terminal_does_not_bootstrap():
    hedger = Hedger(*UNIT, HedgerParams(alpha=0.2, auto_bandwidth=False))
    step = hedger.update([0.5, 0.5], [0.5], 1.0, [0.6, 0.6], terminal=True)
    assert (step.q_old, step.q_next, step.q_new) == (0.0, 0.0, pytest.approx(0.2))
    assert len(hedger) == 1 and hedger.values[0] == pytest.approx(0.2)


def test_update_bootstraps_from_the_greedy_next_value():
    hedger = filled(FIXED, linear)
    step = hedger.update([0.4, 0.4], [0.4], 0.5, [0.5, 0.5], terminal=False)
    best = hedger.greedy([0.5, 0.5])
    # The greedy value of a linear Q increasing in the action is at action 1 (or its LWA).
    assert step.q_next == pytest.approx(best.value, abs=1e-6)
    expected = step.q_old + 0.2 * (0.5 + 0.99 * step.q_next - step.q_old)
    assert step.q_new == pytest.approx(expected)


@pytest.mark.parametrize("from_default", [False, True])
def test_an_unsure_backup_starts_from_lwa_or_with_the_switch_from_the_default(from_default):
    # Three points valued 0.5 near the query: too few for LWR (k = 8), so LWA answers 0.5.
    params = HedgerParams(
        **{**FIXED.__dict__, "unsure_update_from_default": from_default, "smoothing": False}
    )
    hedger = Hedger(*UNIT, params)
    for offset in (0.0, 0.01, 0.02):
        hedger.add_point([0.5 + offset, 0.5], [0.5], 0.5)
    before = hedger.predict([[0.5, 0.5]], [[0.5]])
    assert before.source[0] == Source.LWA and before.values[0] == pytest.approx(0.5)
    step = hedger.update([0.5, 0.5], [0.5], 1.0, [0.6, 0.6], terminal=True)
    start = 0.0 if from_default else 0.5  # the default, or LWA's average
    assert step.q_old == pytest.approx(start)
    assert step.q_new == pytest.approx(start + 0.2 * (1.0 - start))
    assert hedger.values[len(hedger) - 1] == pytest.approx(step.q_new)


def test_a_confident_backup_starts_from_lwr_with_the_switch_on_or_off():
    steps = []
    for from_default in (False, True):
        params = HedgerParams(**{**FIXED.__dict__, "unsure_update_from_default": from_default})
        steps.append(filled(params, linear).update([0.4, 0.4], [0.4], 0.0, [0.4, 0.4], True))
    assert steps[0].q_old == pytest.approx(linear([0.4, 0.4, 0.4]), abs=1e-8)
    assert steps[1] == steps[0]


SMOOTHED = HedgerParams(auto_bandwidth=False, bandwidth=0.3, k=8, reward_bounds=(-5, 5))
SMOOTHED_QUERY = np.array([0.5, 0.5, 0.5])


def smoothed_once(params: HedgerParams, reward: float):
    """A grid store after one terminal backup at the cube's centre: the hedger, its values
    before, the step, the neighbours used, their distances and kernel weights (h = 0.3)."""
    hedger = filled(params, linear, n_side=5)
    before = hedger.values[: len(hedger)].copy()
    near = hedger._neighbourhood(SMOOTHED_QUERY[np.newaxis])
    step = hedger.update(SMOOTHED_QUERY[:2], SMOOTHED_QUERY[2:], reward, [0.5, 0.5], True)
    used = near.indices[0][near.mask[0]]
    distances = np.linalg.norm(hedger.tree.points[used] - SMOOTHED_QUERY, axis=1)
    return hedger, before, step, used, distances, gaussian_kernel(distances, 0.3)


def test_region_smoothing_moves_each_neighbour_by_alpha_times_its_own_weight():
    hedger, before, step, used, _, weights = smoothed_once(SMOOTHED, 0.0)
    expected = before[used] + 0.2 * weights * (step.q_new - before[used])
    np.testing.assert_allclose(hedger.values[used], expected)
    untouched = np.setdiff1d(np.arange(len(before)), used)
    np.testing.assert_array_equal(hedger.values[untouched], before[untouched])
    no_smoothing, before, *_ = smoothed_once(replace(SMOOTHED, smoothing=False), 0.0)
    np.testing.assert_array_equal(no_smoothing.values[: len(before)], before)


def test_shift_smoothing_moves_each_neighbour_by_its_weight_times_the_backups_change():
    shift = replace(SMOOTHED, smoothing_shift=True)
    hedger, before, step, used, distances, weights = smoothed_once(shift, 4.0)
    # By hand: q_old is LWR's exact linear value, q_new = q_old + 0.2 (4 - q_old).
    q_old = linear(SMOOTHED_QUERY)
    assert step.q_old == pytest.approx(q_old, abs=1e-8)
    assert step.q_new == pytest.approx(q_old + 0.2 * (4.0 - q_old), abs=1e-8)
    expected = before[used] + weights * (step.q_new - step.q_old)
    np.testing.assert_allclose(hedger.values[used], expected)
    untouched = np.setdiff1d(np.arange(len(before)), used)
    np.testing.assert_array_equal(hedger.values[untouched], before[untouched])
    # Neighbours of equal weight keep their differences: the region keeps its shape.
    ring = used[np.isclose(weights, weights[distances > 0].max())]
    assert len(ring) >= 2
    np.testing.assert_allclose(np.diff(hedger.values[ring]), np.diff(before[ring]), atol=1e-12)
    assert hedger.highest_value == pytest.approx(max(before.max(), hedger.values[used].max()))


@pytest.mark.parametrize("target", [1.376, 1.124])
def test_a_shift_that_stops_at_the_target_carries_no_neighbour_past_it(target):
    stopping = replace(SMOOTHED, smoothing_shift=True, shift_stops_at_target=True)
    # The centre's LWR value is 1.25 and a terminal backup's target is its reward. Upwards,
    # 1.376 lies just above the grid value 1.375; downwards, 1.124 just below 1.125: that
    # neighbour's shift is cut at the target.
    hedger, before, step, used, _, weights = smoothed_once(stopping, target)
    assert step.q_old == pytest.approx(1.25, abs=1e-8)
    change = step.q_new - step.q_old
    way = np.sign(change)  # +1 up, -1 down
    after, was = hedger.values[used], before[used]
    past = way * was >= way * target  # already past it in the shift's direction: they stay
    np.testing.assert_array_equal(after[past], was[past])
    shifted = was + weights * change
    cut = ~past & (way * shifted > way * target)
    np.testing.assert_allclose(after[cut], target)
    moved = ~past & ~cut
    np.testing.assert_allclose(after[moved], shifted[moved])
    assert past.any() and cut.any() and moved.any()
    assert np.isclose(was[cut], target - way * 0.001).all()  # the grid value next to it
    with pytest.raises(ValueError, match="needs smoothing_shift"):
        HedgerParams(shift_stops_at_target=True)


def test_save_and_load_predict_exactly_the_same(tmp_path):
    hedger = filled(HedgerParams(reward_bounds=(-5, 5), bandwidth_every=50, k=8), linear, 6)
    hedger.refresh_bandwidths()
    path = tmp_path / "hedger.npz"
    hedger.save(path)
    loaded = Hedger.load(path)
    queries = np.random.default_rng(3).uniform(0, 1, size=(200, 3))
    a = hedger.predict(queries[:, :2], queries[:, 2:])
    b = loaded.predict(queries[:, :2], queries[:, 2:])
    np.testing.assert_array_equal(a.values, b.values)
    np.testing.assert_array_equal(a.source, b.source)
    assert loaded.leaf_bandwidth == hedger.leaf_bandwidth


def test_a_file_saved_before_the_later_switches_loads_with_them_off(tmp_path):
    params = HedgerParams(
        prefer_confident=True, unsure_update_from_default=True, reward_bounds=(-5, 5)
    )
    hedger = filled(params, linear, 4)
    path = tmp_path / "hedger.npz"
    hedger.save(path)
    with np.load(path, allow_pickle=False) as data:
        arrays = {name: data[name] for name in data.files}
    meta = json.loads(str(arrays["meta"]))
    for switch in ("prefer_confident", "unsure_update_from_default"):
        del meta["params"][switch]  # as an older version wrote it
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(path, **arrays)
    loaded = Hedger.load(path).params
    assert not loaded.prefer_confident and not loaded.unsure_update_from_default
    assert loaded.k == hedger.params.k


def test_automatic_bandwidths_are_per_leaf_and_inside_the_search_range():
    hedger = filled(HedgerParams(reward_bounds=(-5, 5), bag_size=16, k=8), linear, 7)
    hedger.refresh_bandwidths()
    assert len(hedger.leaf_bandwidth) >= 2
    low, high = hedger.params.bandwidth_range
    assert all(low <= h <= high for h in hedger.leaf_bandwidth.values())


def test_every_leaf_gets_a_bandwidth_when_k_is_near_the_bag_size():
    # A leaf's points are predicted from their k nearest points anywhere in the store, so a
    # leaf needs no more than k points of its own: with k = 30 and bags of 32 (the benches'
    # settings) leaves hold 16-32 points and almost none would be estimated otherwise.
    hedger = filled(HedgerParams(reward_bounds=(-5, 5), bag_size=32, k=30), linear, 7)
    hedger.refresh_bandwidths()
    leaves = hedger.tree.leaf_ids()
    assert all(len(hedger.tree.leaf_points(leaf)) <= 32 for leaf in leaves)
    assert set(hedger.leaf_bandwidth) == {int(leaf) for leaf in leaves}


@pytest.mark.parametrize("cv_radius", [True, False])
def test_a_leaf_bandwidth_cross_validates_as_bandwidth_cv_radius_says(cv_radius):
    # With the switch, the leave-one-out predictions use HEDGER's kappa radius and its
    # fallback (4.7.1): the chosen bandwidth minimises the errors of the predictions HEDGER
    # would make. Without it, LWR on all k neighbours whatever the bandwidth.
    params = HedgerParams(
        reward_bounds=(-5, 5),
        bag_size=16,
        k=8,
        use_lwa=False,
        default_q=0.5,
        bandwidth_every=10**6,
        bandwidth_cv_radius=cv_radius,
    )
    hedger = Hedger(*UNIT, params)
    points = np.random.default_rng(5).random((150, 3))  # no ties among the distances
    for point in points:
        hedger.add_point(point[:2], point[2:], np.sin(6 * point[0]) * np.cos(5 * point[1]))
    hedger.refresh_bandwidths()
    stored = hedger.tree.points[: len(hedger)], hedger.values[: len(hedger)]
    with_radius = Fallback(params.kappa, use_lwa=False, default=0.5)
    differ = 0
    for leaf in hedger.tree.leaf_ids().tolist():
        chosen = functools.partial(
            select_bandwidth,
            *stored,
            params.k,
            params.bandwidth_range,
            evaluate=hedger.tree.leaf_points(leaf),
        )
        expected, other = chosen(fallback=with_radius), chosen()
        if not cv_radius:
            expected, other = other, expected
        assert hedger.leaf_bandwidth[leaf] == pytest.approx(expected, rel=1e-9)
        differ += not 0.9 < other / expected < 1.1
    assert differ > 0  # the two cross-validations choose differently on some leaves


def test_no_bandwidth_is_estimated_before_the_store_holds_more_than_k_points():
    hedger = filled(HedgerParams(reward_bounds=(-5, 5), bag_size=32, k=30), linear, 3)
    assert len(hedger) == 27
    assert hedger.refresh_bandwidths() == 0
    assert hedger.leaf_bandwidth == {}


@pytest.mark.parametrize(
    ("states", "actions"),
    [
        ([[0.5, np.nan]], [[0.5]]),
        ([[0.5, 0.5, 0.5]], [[0.5]]),
        ([[0.5, 0.5]], [[0.5, 0.1]]),
        ([[0.5, 0.5], [0.1, 0.1]], [[0.5]]),
    ],
)
def test_bad_queries_raise(states, actions):
    with pytest.raises(ValueError):
        Hedger(*UNIT).predict(states, actions)


def test_bad_parameters_raise():
    with pytest.raises(ValueError, match="kappa"):
        HedgerParams(kappa=1.5)
    with pytest.raises(ValueError, match="k = 3"):
        Hedger(*UNIT, HedgerParams(k=3))
    for weights in [(1.0, 0.0, 1.0), (1.0, -2.0, 1.0), (1.0, float("inf"), 1.0), ("2", 1, 1)]:
        with pytest.raises(ValueError, match="input_weights must be finite numbers > 0"):
            HedgerParams(input_weights=weights)


def test_few_query_path_agrees_with_the_batched_code():
    # HEDGER answers up to FEW_QUERIES queries with one LAPACK QR each, more in one batch.
    from learner.hedger import FEW_QUERIES

    hedger = filled(FIXED, lambda p: np.sin(3 * p[0]) + p[1] * p[2], n_side=8)
    queries = np.random.default_rng(5).uniform(0.05, 0.95, size=(4 * FEW_QUERIES, 3))
    together = hedger.predict(queries[:, :2], queries[:, 2:])
    one_by_one = [hedger.predict(q[None, :2], q[None, 2:]) for q in queries]
    np.testing.assert_allclose(together.values, [p.values[0] for p in one_by_one], atol=1e-10)
    np.testing.assert_array_equal(together.reason, [p.reason[0] for p in one_by_one])
    assert (together.source == Source.LWR).sum() > len(queries) // 2


def test_greedy_search_pool_answers_exactly_what_the_tree_answers(monkeypatch):
    import learner.hedger as hedger_module
    from learner.neighbour_pool import NeighbourPool

    hedger = filled(FIXED, lambda p: np.sin(3 * p[0]) - (p[2] - 0.4 * p[1]) ** 2, n_side=9)
    states = np.random.default_rng(6).uniform(0, 1, size=(25, 2))
    pooled = [hedger.greedy(s) for s in states]
    with monkeypatch.context() as patch:  # a pool that never answers: the tree does
        patch.setattr(
            hedger_module.PooledSearch, "query", lambda self, tree, q, k: tree.query(q, k)
        )
        direct = [hedger.greedy(s) for s in states]
    for a, b in zip(pooled, direct, strict=True):
        assert a.action[0] == b.action[0] and a.value == b.value
    pool = NeighbourPool(hedger.tree, 40)
    pool.add_centres(np.array([[0.5, 0.5, 0.5], [0.2, 0.7, 0.4]]))
    queries = pool.centres[:1] + np.random.default_rng(7).uniform(-0.15, 0.15, size=(50, 3))
    truth = hedger.tree.query(queries, 8)
    answered = 0
    for row, q in enumerate(queries):
        found = pool.query_one(q, 8)
        if found is not None:
            answered += 1
            np.testing.assert_array_equal(found.indices, truth.indices[row : row + 1])
            np.testing.assert_array_equal(found.distances, truth.distances[row : row + 1])
    assert 0 < answered < len(queries)  # both outcomes happen, so both are checked


def test_pool_answers_between_two_centres_exactly():
    # Bisection midpoints and Brent's steps fall between two sample centres, where neither
    # pool alone proves an answer; the union of both, with Stewart's bound, often does.
    from learner.neighbour_pool import NeighbourPool

    hedger = filled(FIXED, linear, n_side=11)
    pool = NeighbourPool(hedger.tree, 16)
    ends = np.array([[0.42, 0.57, 0.3], [0.42, 0.57, 0.45]])  # one state, two actions
    pool.add_centres(ends)
    fractions = np.linspace(0.02, 0.98, 49)
    wobble = np.random.default_rng(8).normal(0, 1e-3, size=(49, 3))  # a little off the line
    queries = ends[0] + fractions[:, None] * (ends[1] - ends[0]) + wobble
    queries[::5, 0] += 0.2  # far off the line: neither bound holds
    truth = hedger.tree.query(queries, 8)
    by_one_centre, answered = 0, 0
    for row, q in enumerate(queries):
        gaps = np.linalg.norm(pool.centres - q, axis=1)
        nearest = int(gaps.argmin())
        one_bound = pool.reach[nearest] - gaps[nearest]
        by_one_centre += truth.distances[row, -1] < one_bound
        found = pool.query_one(q, 8)
        if found is not None:
            answered += 1
            np.testing.assert_array_equal(found.indices, truth.indices[row : row + 1])
            np.testing.assert_array_equal(found.distances, truth.distances[row : row + 1])
            np.testing.assert_array_equal(found.points[0], hedger.tree.points[found.indices[0]])
    # The pair answers queries no single centre can prove, and still declines some.
    assert by_one_centre < answered < len(queries)


def schaal_atkeson(x, y):
    """Section 4.5.1's test function: two ridges and a bump."""
    return np.maximum.reduce(
        [np.exp(-10 * x**2), np.exp(-50 * y**2), 1.25 * np.exp(-5 * (x**2 + y**2))]
    )


def grid_error(params: HedgerParams, points, values, refresh: bool) -> float:
    """Test MSE on the 50 x 50 grid of a HEDGER holding the points (x as state, y as action)."""
    hedger = Hedger([-1.0], [1.0], [-1.0], [1.0], params)
    for point, value in zip(points, values, strict=True):
        hedger.add_point(point[:1], point[1:], float(value))
    if refresh:
        hedger.refresh_bandwidths()
    axis = np.linspace(-1, 1, 50)
    grid = np.array([[a, b] for a in axis for b in axis])
    predicted = hedger.predict(grid[:, :1], grid[:, 1:]).values
    return float(np.mean((predicted - schaal_atkeson(grid[:, 0], grid[:, 1])) ** 2))


@pytest.mark.slow
def test_per_leaf_bandwidths_match_the_best_single_bandwidth_in_hindsight():
    # 500 uniform points with noise (sigma 0.1); the per-leaf LOOCV bandwidths of 4.7.2 against
    # 24 fixed bandwidths chosen in hindsight, over four seeds (the mean ratio is the claim;
    # single seeds range 0.98 to 1.11).
    base = dict(k=20, kappa=1e-2, reward_bounds=(-0.02, 0.02), bag_size=64)
    ratios = []
    for seed in range(4):
        rng = np.random.default_rng(seed)
        points = rng.uniform(-1, 1, size=(500, 2))
        values = schaal_atkeson(points[:, 0], points[:, 1]) + rng.normal(0, 0.1, 500)
        auto = grid_error(HedgerParams(**base, bandwidth_range=(0.01, 2.0)), points, values, True)
        fixed = {
            h: grid_error(
                HedgerParams(**base, auto_bandwidth=False, bandwidth=h), points, values, False
            )
            for h in np.geomspace(0.01, 2.0, 24)
        }
        best = min(fixed, key=fixed.get)
        ratios.append(auto / fixed[best])
        for wrong in (best / 10, best * 10):
            off = HedgerParams(**base, auto_bandwidth=False, bandwidth=wrong)
            assert auto < grid_error(off, points, values, False)
    assert np.mean(ratios) <= 1.1 and max(ratios) < 1.25


def test_greedy_search_uses_the_pool(monkeypatch):
    import learner.hedger as hedger_module

    hedger = filled(FIXED, lambda p: np.sin(3 * p[0]) - (p[2] - 0.4 * p[1]) ** 2, n_side=6)
    tree_queries = []
    original = hedger_module.KDTree.query

    def counting(self, queries, k, radius=np.inf):
        tree_queries.append(len(queries))
        return original(self, queries, k, radius)

    monkeypatch.setattr(hedger_module.KDTree, "query", counting)
    result = hedger.greedy([0.5, 0.5])
    # The samples and midpoints are two batched look-ups; Brent's ten or so single ones come
    # from the pool, which re-centres (one more tree look-up) only now and then.
    assert result.evaluations >= 15 and len(tree_queries) <= 4


def test_a_learning_step_fetches_its_own_neighbours_with_the_search(monkeypatch):
    import learner.hedger as hedger_module

    def surface(p):
        return np.sin(3 * p[0]) - (p[2] - 0.4 * p[1]) ** 2

    pooled, direct = (filled(FIXED, surface, n_side=9) for _ in range(2))
    rng = np.random.default_rng(11)
    steps = [(rng.uniform(0, 1, 2), rng.uniform(0, 1, 1), rng.uniform(0, 1, 2)) for _ in range(30)]
    tree_rows = []
    original = hedger_module.KDTree.query

    def counting(self, queries, k, radius=np.inf):
        tree_rows.append(len(queries))
        return original(self, queries, k, radius)

    with monkeypatch.context() as patch:
        patch.setattr(hedger_module.KDTree, "query", counting)
        state, action, next_state = steps[0]
        pooled.greedy(next_state)
        alone = list(tree_rows)
        tree_rows.clear()
        pooled.update(state, action, -0.01, next_state, terminal=False)
        # (s, a) rides in the search's first tree call: one more row, no call of its own.
        assert tree_rows == [alone[0] + 1, *alone[1:]]
    with monkeypatch.context() as patch:  # the tree answers everything: the reference
        patch.setattr(
            hedger_module.PooledSearch, "query", lambda self, tree, q, k: tree.query(q, k)
        )
        direct.update(state, action, -0.01, next_state, terminal=False)
        answers = [direct.update(s, a, -0.01, s2, terminal=False) for s, a, s2 in steps[1:]]
    assert answers == [pooled.update(s, a, -0.01, s2, terminal=False) for s, a, s2 in steps[1:]]
    np.testing.assert_array_equal(pooled.values, direct.values)


def known_lower_half(prefer_confident: bool) -> Hedger:
    """Values known (all -1) only for actions in [0, 0.5]; the default 0 lies above them,
    as in a task whose rewards are all negative (line-car)."""
    params = HedgerParams(
        auto_bandwidth=False,
        bandwidth=0.3,
        reward_bounds=(-1.0, 0.0),
        k=8,
        use_lwa=False,
        prefer_confident=prefer_confident,
    )
    hedger = Hedger(*UNIT, params)
    axis = np.linspace(0.0, 1.0, 9)
    for x, y, a in np.stack(np.meshgrid(axis, axis, axis / 2, indexing="ij"), -1).reshape(-1, 3):
        hedger.add_point([x, y], [a], -1.0 - 0.2 * (a - 0.3) ** 2)
    return hedger


def greedy_at(hedger: Hedger, state: np.ndarray, batched: bool) -> tuple[np.ndarray, float]:
    """The greedy action and value at one state, by the single or the batched search."""
    if batched:
        found = hedger.greedy_many(state[None])
        return found.actions[0], found.values[0]
    found = hedger.greedy(state)
    return found.action, found.value


@pytest.mark.parametrize("batched", [False, True])
def test_prefer_confident_keeps_unsure_defaults_from_winning_the_greedy_search(batched):
    state = np.array([0.5, 0.5])
    greedy = functools.partial(greedy_at, state=state, batched=batched)

    plain_action, plain_value = greedy(known_lower_half(False))
    assert plain_value == 0.0 and plain_action[0] > 0.5  # the unknown default wins
    hedger = known_lower_half(True)
    action, value = greedy(hedger)
    assert action[0] == pytest.approx(0.3, abs=0.02)  # the best known action
    prediction = hedger.predict(state[None], action[None])
    assert prediction.source[0] == Source.LWR
    assert value == pytest.approx(prediction.values[0], abs=1e-12)


def test_prefer_confident_changes_nothing_where_nothing_is_known():
    state = np.array([0.5, 0.5])
    answers = []
    for prefer in (False, True):
        hedger = Hedger(*UNIT, HedgerParams(reward_bounds=(-1.0, 1.0), prefer_confident=prefer))
        for point in np.random.default_rng(2).uniform(0, 1, size=(5, 3)):
            hedger.add_point(point[:2], point[2:], float(point.sum()))  # too few for LWR
        found = hedger.greedy(state)
        answers.append((found.action[0], found.value))
    assert answers[0][0] == answers[1][0]
    assert answers[1][1] == pytest.approx(answers[0][1], abs=1e-12)


def test_prefer_confident_reports_true_values_even_above_the_q_bounds(tmp_path):
    # Too few points for LWR, with values far above Q_max: the search still reports the
    # LWA value itself (the offset that lowers unsure values grows with the highest stored value).
    hedger = Hedger(*UNIT, HedgerParams(reward_bounds=(-1.0, 0.0), prefer_confident=True))
    for point in np.random.default_rng(3).uniform(0, 1, size=(5, 3)):
        hedger.add_point(point[:2], point[2:], 500.0 + point[2])
    state = np.array([0.5, 0.5])
    found = hedger.greedy(state)
    prediction = hedger.predict(state[None], found.action[None])
    assert prediction.source[0] == Source.LWA and prediction.values[0] > 500
    assert found.value == pytest.approx(prediction.values[0], abs=1e-9)
    hedger.save(tmp_path / "q.npz")
    loaded = Hedger.load(tmp_path / "q.npz")
    assert loaded.greedy(state) == found


def five_points(**switches) -> Hedger:
    """Too few points for LWR anywhere, their values rising with the action."""
    params = HedgerParams(reward_bounds=(-1.0, 1.0), use_lwa=False, **switches)
    hedger = Hedger(*UNIT, params)
    for point in np.random.default_rng(4).uniform(0, 1, size=(5, 3)):
        hedger.add_point(point[:2], point[2:], float(point[2]) - 0.5)
    return hedger


@pytest.mark.parametrize("batched", [False, True])
def test_lwa_ranks_the_actions_where_no_value_is_confident(batched):
    state = np.array([0.5, 0.5])
    greedy = functools.partial(greedy_at, state=state, batched=batched)

    plain_action, plain_value = greedy(five_points(prefer_confident=True))
    assert plain_action[0] == 0.0 and plain_value == 0.0  # the first of equal defaults
    # The oracle: the greedy action of the same points with LWA answering unsure values.
    lwa = five_points(prefer_confident=True)
    lwa.params = replace(lwa.params, use_lwa=True)
    lwa_action, lwa_value = greedy(lwa)
    assert lwa_action[0] > 0.0 and lwa_value != 0.0
    ranked = five_points(prefer_confident=True, lwa_ranks_unknown=True)
    action, value = greedy(ranked)
    assert action[0] == pytest.approx(lwa_action[0], abs=1e-9)
    assert value == 0.0  # the value stays the unsure answer: backups see the default
    assert ranked.params.use_lwa is False  # restored after the ranking


def test_lwa_ranks_unknown_needs_prefer_confident():
    with pytest.raises(ValueError, match="lwa_ranks_unknown needs prefer_confident"):
        HedgerParams(lwa_ranks_unknown=True)
