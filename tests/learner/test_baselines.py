"""Section 7.1's baselines (tabular Q, CMAC, LWA) against hand computations and easy targets."""

import argparse
import dataclasses
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from learner.baselines import (
    Cmac,
    CmacParams,
    LocallyWeightedAverage,
    LwaParams,
    TabularParams,
    TabularQ,
)
from learner.baselines.base import Baseline
from learner.baselines.tabular import bucket_of
from learner.experiments import mountain_car
from learner.experiments.mountain_car import (
    ActionPenalty,
    MountainCarProtocol,
    make_value_function,
)
from learner.hedger import Hedger, Source
from learner.jaql import JaqlAgent
from sim.mountain_car import MountainCarEnv

UNIT_1D = ([0.0], [1.0], [0.0], [1.0])  # 1-D state and action in [0, 1]
UNIT_2D = ([0.0, 0.0], [1.0, 1.0], [0.0], [1.0])  # 2-D state, 1-D action
WIDE = ([-1.0, 10.0], [3.0, 20.0], [-2.0], [2.0])  # unequal spans, scaled to [0, 1]


def all_baselines(bounds=WIDE):
    return [TabularQ(*bounds), Cmac(*bounds), LocallyWeightedAverage(*bounds)]


def random_training(model, rng, n=60):
    low, high = model.state_low, model.state_high
    a_low, a_high = model.action_low, model.action_high
    for _ in range(n):
        s, s2 = rng.uniform(low, high), rng.uniform(low, high)
        model.update(s, rng.uniform(a_low, a_high), rng.normal(), s2, rng.random() < 0.2)


# ---- tabular ----------------------------------------------------------------------------
def test_tabular_update_is_the_hand_computed_q_learning_backup():
    table = TabularQ(*UNIT_1D, TabularParams(state_buckets=2, action_buckets=2, alpha=0.5))
    table.add_point([0.75], [0.25], 1.0)  # Q[s1, a0] = 1
    table.add_point([0.75], [0.75], 3.0)  # Q[s1, a1] = 3, the max at s1
    first = table.update([0.25], [0.25], 1.0, [0.75], terminal=False)
    # target = 1 + 0.99 * 3 = 3.97; q_new = 0 + 0.5 * 3.97
    assert first == pytest.approx((1.985, 0.0, 3.0, 3.97))
    second = table.update([0.1], [0.4], 1.0, [0.9], terminal=False)  # the same cells
    assert second.q_new == pytest.approx(1.985 + 0.5 * (3.97 - 1.985))
    terminal = table.update([0.75], [0.75], -1.0, [0.25], terminal=True)
    assert terminal == pytest.approx((3.0 + 0.5 * (-1.0 - 3.0), 3.0, 0.0, -1.0))
    np.testing.assert_allclose(table.q, [[second.q_new, 0.0], [1.0, terminal.q_new]])
    assert len(table) == 5 and table.visited_cells == 3


def test_tabular_lambda_return_mixes_the_max_with_the_successors_target():
    table = TabularQ(*UNIT_1D, TabularParams(state_buckets=2, action_buckets=2, alpha=0.5))
    table.add_point([0.75], [0.75], 3.0)  # max Q(s1, .) = 3
    mixed = table.update([0.25], [0.25], 1.0, [0.75], False, next_return=-2.0, trace_decay=0.25)
    # target = 1 + 0.99 * (0.75 * 3 + 0.25 * -2) = 1 + 0.99 * 1.75 = 2.7325
    assert mixed == pytest.approx((0.5 * 2.7325, 0.0, 3.0, 2.7325))
    ended = table.update([0.25], [0.75], 1.0, [0.75], True, next_return=-2.0, trace_decay=0.25)
    assert ended.target == 1.0  # a terminal step has no successor to mix in
    with pytest.raises(ValueError, match="trace_decay must be in"):
        table.update([0.25], [0.25], 1.0, [0.75], False, next_return=0.0, trace_decay=1.5)


def test_tabular_bucket_edges():
    n = 100
    assert bucket_of(np.array([0.0, 1.0, 0.5, 0.0099, 0.01, 0.9999]), n).tolist() == [
        0,
        99,
        50,
        0,
        1,
        99,
    ]
    table = TabularQ(*WIDE)
    table.add_point([-1.0, 10.0], [-2.0], 1.0)  # the low corner: cell (0, 0, 0)
    table.add_point([3.0, 20.0], [2.0], 2.0)  # the high corner: the last cell
    assert table.q[0, 0] == 1.0 and table.q[-1, -1] == 2.0
    # Just inside the last bucket on every axis reads the same cell; one bucket lower does not.
    inside = table.predict([[3.0 - 0.039, 20.0 - 0.099]], [[2.0 - 0.039]])
    below = table.predict([[3.0 - 0.041, 20.0]], [[2.0]])
    assert inside.values.tolist() == [2.0] and inside.source.tolist() == [Source.LWR]
    assert below.values.tolist() == [0.0] and below.source.tolist() == [Source.DEFAULT]


def test_tabular_greedy_returns_the_best_bucket_centre():
    table = TabularQ(*UNIT_1D, TabularParams(state_buckets=4, action_buckets=5))
    for a in (0.1, 0.3, 0.5, 0.7, 0.9):
        table.add_point([0.6], [a], -abs(a - 0.3))
    found = table.greedy([0.6])
    assert found.action.tolist() == pytest.approx([0.3]) and found.value == 0.0
    many = table.greedy_many([[0.6], [0.1]])  # the second row is all default: lowest bucket
    np.testing.assert_allclose(many.actions, [[0.3], [0.1]])


# ---- CMAC -------------------------------------------------------------------------------
def test_cmac_with_one_tiling_is_a_table():
    one = CmacParams(n_tilings=1, tiles=2, alpha=0.5)
    cmac = Cmac(*UNIT_1D, one)
    cmac.update([0.2], [0.2], 1.0, [0.2], terminal=True)  # tile (0, 0) -> 0.5
    cmac.update([0.3], [0.4], 1.0, [0.2], terminal=True)  # the same tile -> 0.75
    cmac.update([0.8], [0.1], -2.0, [0.2], terminal=True)  # tile (1, 0) -> -1
    queries = np.array([[0.0, 0.0], [0.49, 0.49], [0.6, 0.3], [1.0, 0.0], [0.2, 0.6]])
    prediction = cmac.predict(queries[:, :1], queries[:, 1:])
    assert prediction.values.tolist() == pytest.approx([0.75, 0.75, -1.0, -1.0, 0.0])
    assert prediction.source.tolist() == [0, 0, 0, 0, Source.DEFAULT]


def test_cmac_with_one_tiling_learns_what_the_table_learns():
    rng = np.random.default_rng(3)
    cmac = Cmac(*UNIT_2D, CmacParams(n_tilings=1, tiles=4, alpha=0.3, gamma=0.9))
    table = TabularQ(
        *UNIT_2D, TabularParams(state_buckets=4, action_buckets=4, alpha=0.3, gamma=0.9)
    )
    for _ in range(300):
        s, a, s2 = rng.random(2), rng.random(1), rng.random(2)
        r, end = rng.normal(), bool(rng.random() < 0.3)
        # The search's samples hit every one of the 4 action tiles: the same max as the table.
        assert cmac.update(s, a, r, s2, end) == pytest.approx(table.update(s, a, r, s2, end))
    queries = rng.random((200, 3))
    np.testing.assert_allclose(
        cmac.predict(queries[:, :2], queries[:, 2:]).values,
        table.predict(queries[:, :2], queries[:, 2:]).values,
    )


def test_cmac_generalises_to_inputs_sharing_tiles_only():
    cmac = Cmac(*UNIT_2D)  # 10 tilings of 10 tiles: tiles 0.1 wide, shifts 0.01 apart
    cmac.update([0.5, 0.5], [0.5], 1.0, [0.5, 0.5], terminal=True)
    states = np.array([[0.5, 0.5], [0.525, 0.5], [0.5, 0.5], [0.62, 0.5], [0.9, 0.1]])
    actions = np.array([[0.5], [0.5], [0.4], [0.5], [0.9]])
    prediction = cmac.predict(states, actions)
    # At 0.25 of a tile along one axis, 8 of the 10 tilings still share the trained tile.
    assert prediction.values.tolist() == pytest.approx([0.2, 0.16, 0.0, 0.0, 0.0])
    assert prediction.source.tolist() == [0, 0, Source.DEFAULT, Source.DEFAULT, Source.DEFAULT]


def test_cmac_learns_a_linear_function():
    rng = np.random.default_rng(0)
    cmac = Cmac([0.0], [1.0], [0.0], [0.0], CmacParams(gamma=0.0))  # alpha 0.2
    for x in rng.random(2000):
        cmac.update([x], [0.0], 2 * x + 1, [x], terminal=True)
    grid = np.linspace(0, 1, 201)[:, None]
    errors = cmac.predict(grid, np.zeros_like(grid)).values - (2 * grid[:, 0] + 1)
    # Within 0.05 in RMS (0.022 here). The worst error (0.10, at x = 1) is at the edges,
    # where shifted tilings end in slivers 0.01 wide that few samples reach.
    assert np.sqrt(np.mean(errors**2)) < 0.05
    assert np.max(np.abs(errors)) < 0.15


# ---- LWA --------------------------------------------------------------------------------
def test_lwa_prediction_is_the_hand_computed_weighted_average():
    params = LwaParams(k=3, bandwidth=0.2, kappa=0.01)  # radius 0.2 * sqrt(ln 100) = 0.429
    lwa = LocallyWeightedAverage(*WIDE, params)
    # Scaled points: the query sits at (0.5, 0.5, 0.5).
    stored = {
        (0.5, 0.5, 0.6): 1.0,
        (0.5, 0.7, 0.5): 3.0,
        (0.8, 0.5, 0.5): -2.0,
        (0.5, 0.5, 0.0): 9.0,
    }
    for scaled, value in stored.items():
        raw = lwa.low + np.array(scaled) * lwa.span
        lwa.add_point(raw[:2], raw[2:], value)
    distances = np.array([0.1, 0.2, 0.3])  # the fourth, at 0.5, is beyond the radius
    weights = np.exp(-((distances / 0.2) ** 2))
    expected = weights @ [1.0, 3.0, -2.0] / weights.sum()
    middle = lwa.low + 0.5 * lwa.span
    prediction = lwa.predict(middle[None, :2], middle[None, 2:])
    assert prediction.values[0] == pytest.approx(expected)
    assert prediction.source[0] == Source.LWR
    far = lwa.low + np.array([0.0, 0.0, 1.0]) * lwa.span  # nothing within the radius
    alone = lwa.predict(far[None, :2], far[None, 2:])
    assert alone.values.tolist() == [0.0] and alone.source.tolist() == [Source.DEFAULT]


def test_lwa_input_weights_stretch_distances_as_a_brute_force_search_does():
    """4.5.2's weights: the k nearest by weighted distance, averaged with weighted kernels."""
    weights = np.array([1.0, 2.0, 4.0])
    params = LwaParams(k=5, bandwidth=0.3, input_weights=tuple(weights))
    lwa = LocallyWeightedAverage(*WIDE, params)
    low, high = np.array([-1.0, 10.0, -2.0]), np.array([3.0, 20.0, 2.0])
    rng = np.random.default_rng(11)
    raw = rng.uniform(low, high, size=(300, 3))
    values = rng.normal(size=300)
    for point, value in zip(raw, values, strict=True):
        lwa.add_point(point[:2], point[2:], value)
    radius = 0.3 * np.sqrt(-np.log(params.kappa))
    for query in rng.uniform(low, high, size=(20, 3)):
        gaps = (raw - query) / (high - low) * weights
        distances = np.linalg.norm(gaps, axis=1)
        nearest = np.argsort(distances)[:5]
        inside = nearest[distances[nearest] <= radius]
        kernel = np.exp(-((distances[inside] / 0.3) ** 2))
        expected = kernel @ values[inside] / kernel.sum() if len(inside) else 0.0
        found = lwa.predict(query[None, :2], query[None, 2:])
        assert found.values[0] == pytest.approx(expected)
    with pytest.raises(ValueError, match="input_weights has 2 entries for 3 inputs"):
        LocallyWeightedAverage(*WIDE, LwaParams(input_weights=(1.0, 2.0)))
    with pytest.raises(ValueError, match="input_weights must be finite numbers > 0"):
        LwaParams(input_weights=(1.0, 0.0, 1.0))


def test_lwa_update_stores_the_backup_and_smooths_the_neighbour():
    lwa = LocallyWeightedAverage(*UNIT_1D, LwaParams(bandwidth=0.2, alpha=0.5))
    lwa.add_point([0.5], [0.5], 2.0)
    found = lwa.update([0.6], [0.5], 4.0, [0.6], terminal=True)
    q_old = 2.0  # the average of the one stored point
    q_new = q_old + 0.5 * (4.0 - q_old)
    assert found == pytest.approx((q_new, q_old, 0.0, 4.0))
    weight = np.exp(-((0.1 / 0.2) ** 2))
    np.testing.assert_allclose(lwa.values[:2], [2.0 + 0.5 * weight * (q_new - 2.0), q_new])
    assert len(lwa) == 2


def test_lwa_pooled_greedy_equals_the_plain_search():
    rng = np.random.default_rng(4)
    lwa = LocallyWeightedAverage(*WIDE)
    for _ in range(800):
        s = rng.uniform(lwa.state_low, lwa.state_high)
        lwa.add_point(s, rng.uniform(-2.0, 2.0, 1), rng.normal())
    for state in rng.uniform(lwa.state_low, lwa.state_high, size=(30, 2)):
        pooled, plain = lwa.greedy(state), Baseline.greedy(lwa, state)
        assert pooled.action.tolist() == plain.action.tolist() and pooled.value == plain.value


# ---- shared behaviour -------------------------------------------------------------------
def increasing_in_action(model, per_axis=9):
    """Store Q(s, a) = a on a grid: the greedy action is the upper action bound."""
    s = np.linspace(0.0, 1.0, per_axis)
    grid = np.stack(np.meshgrid(s, s, s, indexing="ij"), -1).reshape(-1, 3)
    raw = model.low + grid * model.span
    for _ in range(3):  # CMAC's supervised steps need a few passes to settle
        for point, g in zip(raw, grid, strict=True):
            model.add_point(point[:2], point[2:], g[2])
    return model


@pytest.mark.parametrize("model", all_baselines(), ids=lambda m: type(m).__name__)
def test_greedy_finds_the_upper_action_bound(model):
    increasing_in_action(model)
    states = np.array([[0.0, 12.5], [1.0, 15.0], [2.5, 17.5]])  # on the grid, for the table
    found = model.greedy_many(states)
    top = model.action_high[0] - 0.1 * model.span[-1]  # inside the top bucket or tile
    assert np.all(found.actions[:, 0] >= top)
    for state, action, value in zip(states, found.actions, found.values, strict=True):
        one = model.greedy(state)
        assert one.action[0] >= top
        assert one.value == pytest.approx(value, abs=1e-9)
        assert model.predict(state[None, :], action[None, :]).values[0] == pytest.approx(value)


WEIGHTED_LWA = LocallyWeightedAverage(*WIDE, LwaParams(input_weights=(1.0, 2.0, 3.0)))


@pytest.mark.parametrize(
    "model",
    [*all_baselines(), WEIGHTED_LWA],
    ids=lambda m: type(m).__name__ + (" weighted" if m is WEIGHTED_LWA else ""),
)
def test_save_and_load_round_trip(model, tmp_path):
    random_training(model, np.random.default_rng(5))
    path = tmp_path / "model.npz"
    model.save(path)
    loaded = type(model).load(path)
    rng = np.random.default_rng(6)
    states = rng.uniform(model.state_low, model.state_high, size=(50, 2))
    actions = rng.uniform(model.action_low, model.action_high, size=(50, 1))
    before, after = model.predict(states, actions), loaded.predict(states, actions)
    for a, b in zip(before, after, strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(
        model.greedy_many(states).actions, loaded.greedy_many(states).actions
    )
    assert len(loaded) == len(model) and loaded.params == model.params
    assert loaded.reward_range == model.reward_range


def test_loading_another_kind_is_refused(tmp_path):
    path = tmp_path / "cmac.npz"
    Cmac(*WIDE).save(path)
    with pytest.raises(ValueError, match="holds a Cmac"):
        TabularQ.load(path)


@pytest.mark.parametrize("model", all_baselines(), ids=lambda m: type(m).__name__)
def test_jaql_agent_knows_only_after_training(model):
    agent = JaqlAgent(model, model.action_low, model.action_high, np.random.default_rng(0))
    state = np.array([1.0, 15.0])
    action, knows = agent.greedy(state)
    assert not knows and model.confident_share == 0.0
    model.update(state, action, 1.0, state, terminal=True)
    _, knows = agent.greedy(state)
    assert knows and model.confident_share > 0.0


@pytest.mark.parametrize(
    "make",
    [
        lambda: TabularParams(state_buckets=0),
        lambda: TabularParams(action_buckets=2.5),
        lambda: TabularParams(alpha=0.0),
        lambda: CmacParams(n_tilings=0),
        lambda: CmacParams(gamma=1.0),
        lambda: CmacParams(default_q=float("nan")),
        lambda: LwaParams(kappa=1.0),
        lambda: LwaParams(bandwidth=0.0),
        lambda: LwaParams(k=0),
        lambda: TabularQ([1.0], [0.0], [0.0], [1.0]),
        lambda: Cmac([0.0], [np.inf], [0.0], [1.0]),
        lambda: TabularQ([0.0] * 4, [1.0] * 4, [0.0], [1.0]),  # 10^10 cells
        lambda: Cmac([0.0] * 6, [1.0] * 6, [0.0], [1.0], CmacParams(tiles=20)),
    ],
)
def test_bad_parameters_raise_value_error(make):
    with pytest.raises(ValueError):
        make()


@pytest.mark.parametrize("model", all_baselines(), ids=lambda m: type(m).__name__)
def test_bad_input_raises_value_error(model):
    good_s, good_a = np.array([1.0, 15.0]), np.array([0.0])
    with pytest.raises(ValueError, match="columns"):
        model.predict([[1.0, 15.0, 0.0]], [[0.0]])
    with pytest.raises(ValueError, match="finite"):
        model.predict([[np.nan, 15.0]], [[0.0]])
    with pytest.raises(ValueError, match="2 states but 1 actions"):
        model.predict([good_s, good_s], [good_a])
    with pytest.raises(ValueError, match="reward"):
        model.update(good_s, good_a, np.inf, good_s, False)
    with pytest.raises(ValueError, match="value"):
        model.add_point(good_s, good_a, np.nan)
    with pytest.raises(ValueError, match="columns"):
        model.greedy([1.0])


# ---- the mountain-car experiment's factory and penalty reward ---------------------------
@pytest.mark.parametrize(
    ("name", "kind"),
    [
        ("hedger", Hedger),
        ("tabular", TabularQ),
        ("cmac", Cmac),
        ("cmac-penalty", Cmac),
        ("lwa", LocallyWeightedAverage),
    ],
)
def test_make_value_function_builds_each_learner(name, kind):
    protocol = MountainCarProtocol(alpha=0.3, gamma=0.95)
    model = make_value_function(name, MountainCarEnv(), protocol)
    assert isinstance(model, kind)
    assert (model.params.alpha, model.params.gamma) == (0.3, 0.95)
    np.testing.assert_allclose(model.state_low, [-1.2, -0.07])


def test_the_half_action_weight_variant_is_shift_target_but_for_the_action_weight():
    # Figure 7.7's learner must differ from the one its comparison rows start from only in
    # the weight chosen for it (docs/results-mountain-car.md).
    protocol = MountainCarProtocol()
    half = make_value_function("hedger-shift-target-a0.5", MountainCarEnv(), protocol).params
    base = make_value_function("hedger-shift-target", MountainCarEnv(), protocol).params
    assert half.input_weights == (1.0, 4.0, 0.5)
    assert dataclasses.replace(half, input_weights=base.input_weights) == base


def test_make_value_function_refuses_an_unknown_name():
    with pytest.raises(ValueError, match="unknown learner 'sarsa'"):
        make_value_function("sarsa", MountainCarEnv(), MountainCarProtocol())


def test_action_penalty_rewards_step_wall_and_goal():
    env = ActionPenalty(MountainCarEnv())
    env.reset(options={"state": [-0.5, 0.0]})
    assert env.step(np.array([0.0]))[1] == -1.0
    env.reset(options={"state": [-1.19, -0.07]})
    _, reward, terminated, _, info = env.step(np.array([-1.0]))
    assert (reward, terminated, info["hit_wall"]) == (-2.0, False, True)
    env.reset(options={"state": [0.49, 0.07]})  # at full speed the task's own reward is 0
    _, reward, terminated, _, _ = env.step(np.array([1.0]))
    assert (reward, terminated) == (0.0, True)
    plain = MountainCarEnv()
    plain.reset(options={"state": [0.45, 0.03]})
    wrapped = ActionPenalty(MountainCarEnv())
    wrapped.reset(options={"state": [0.45, 0.03]})
    # The wrapper changes only the reward.
    a, b = plain.step(np.array([1.0])), wrapped.step(np.array([1.0]))
    np.testing.assert_array_equal(a[0], b[0])
    assert a[2:] == b[2:]


def test_mountain_car_bench_takes_the_exploration_and_times_each_seed():
    parser = argparse.ArgumentParser()
    mountain_car.add_arguments(parser)
    args = parser.parse_args(
        ["--runs", "1", "--seeds", "1", "--workers", "1", "--epsilon", "0.05", "--sigma", "0.1"]
    )
    found = mountain_car.run(args)
    assert (found["config"]["epsilon"], found["config"]["sigma"]) == (0.05, 0.1)
    assert len(found["seed_seconds"]) == 1 and 0 < found["seed_seconds"][0] <= found["seconds"]
    assert [point["runs"] for point in found["curve"]] == [0]  # evaluated before any run


@pytest.mark.parametrize("learner", ["hedger", "lwa"])
def test_evaluations_in_another_process_give_the_same_curve(learner):
    protocol = MountainCarProtocol(demonstrations=2, runs=4, evaluate_every=2, max_steps=60)
    inline = mountain_car.run_seed(3, protocol, learner)
    with ProcessPoolExecutor(max_workers=1) as evaluator:
        aside = mountain_car.run_seed(3, protocol, learner, evaluator=evaluator)
    assert [point["runs"] for point in inline] == [0, 2, 4]
    assert aside == inline  # each snapshot was taken at its point in training


def test_mountain_car_bench_can_start_at_a_later_seed():
    parser = argparse.ArgumentParser()
    mountain_car.add_arguments(parser)
    args = parser.parse_args(["--runs", "1", "--seeds", "1", "--workers", "1", "--first-seed", "3"])
    found = mountain_car.run(args)
    assert found["config"]["first_seed"] == 3
    protocol = MountainCarProtocol(runs=1)
    assert found["seeds"] == [mountain_car.run_seed(3, protocol)]
    assert found["seeds"] != [mountain_car.run_seed(0, protocol)]
    with pytest.raises(ValueError, match="--first-seed must be >= 0, got -1"):
        mountain_car.run(parser.parse_args(["--first-seed", "-1"]))


def test_evaluation_workers_need_the_seeds_in_this_process():
    parser = argparse.ArgumentParser()
    mountain_car.add_arguments(parser)
    args = parser.parse_args(["--workers", "2", "--evaluation-workers", "1"])
    with pytest.raises(ValueError, match="--evaluation-workers 1 with --workers 2"):
        mountain_car.run(args)


def test_weighted_lwa_baseline_shares_the_hedger_learners_neighbourhood():
    protocol = MountainCarProtocol()
    lwa = make_value_function("lwa-weighted", MountainCarEnv(), protocol)
    hedger = make_value_function("hedger", MountainCarEnv(), protocol)
    assert isinstance(lwa, LocallyWeightedAverage)
    assert (lwa.params.k, lwa.params.input_weights) == (
        hedger.params.k,
        hedger.params.input_weights,
    )
    np.testing.assert_allclose(lwa.span, hedger.span)  # the same stretched inputs
