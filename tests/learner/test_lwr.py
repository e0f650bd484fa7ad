"""LWR with automatic ridge (algorithms 1-2) against numpy.linalg.lstsq and hand computations."""

from __future__ import annotations

import numpy as np
import pytest

from learner import lwr
from learner.lwr import LWRResult, gaussian_kernel, lwa_predict, lwr_predict


def random_problem(rng: np.random.Generator, m: int = 40, k: int = 12, d: int = 3):
    """Random neighbourhoods: x (m, k, d) in the unit cube, y (m, k), queries (m, d)."""
    x = rng.random((m, k, d))
    y = rng.normal(size=(m, k))
    queries = rng.random((m, d))
    return x, y, queries


def lstsq_fit(x: np.ndarray, y: np.ndarray, query: np.ndarray, row_weights: np.ndarray):
    """Algorithm 1 for one query by numpy.linalg.lstsq: rows of A = [x, 1] and b times k_i."""
    design = np.column_stack([x, np.ones(len(x))]) * row_weights[:, None]
    coefficients = np.linalg.lstsq(design, y * row_weights, rcond=None)[0]
    return coefficients[:-1] @ query + coefficients[-1], coefficients[:-1]


def test_huge_bandwidth_is_global_least_squares_on_the_neighbours() -> None:
    x, y, queries = random_problem(np.random.default_rng(0))
    distances = np.linalg.norm(x - queries[:, None, :], axis=2)
    weights = gaussian_kernel(distances, 1e8)  # every weight 1 to within 1e-16
    fit = lwr_predict(x, y, queries, weights)
    for i in range(len(queries)):
        expected, slopes = lstsq_fit(x[i], y[i], queries[i], np.ones(x.shape[1]))
        assert fit.prediction[i] == pytest.approx(expected, abs=1e-10)
        np.testing.assert_allclose(fit.coefficients[i, :-1], slopes, atol=1e-10)
    np.testing.assert_array_equal(fit.ridge, 0.0)  # well-posed: algorithm 2 adds no ridge


def test_kernel_weights_scale_the_rows_as_in_algorithm_1() -> None:
    x, y, queries = random_problem(np.random.default_rng(1))
    distances = np.linalg.norm(x - queries[:, None, :], axis=2)
    weights = gaussian_kernel(distances, 0.4)
    fit = lwr_predict(x, y, queries, weights)
    expected = [lstsq_fit(x[i], y[i], queries[i], weights[i])[0] for i in range(len(queries))]
    np.testing.assert_allclose(fit.prediction, expected, atol=1e-10)


@pytest.mark.parametrize("bandwidth", [0.05, 0.2, 1e3])
def test_exact_on_linear_data(bandwidth: float) -> None:
    # Neighbourhoods as a kd-tree returns them: k points within ~0.1 of the query.
    rng = np.random.default_rng(2)
    queries = rng.random((40, 3))
    x = queries[:, None, :] + 0.1 * rng.normal(size=(40, 12, 3))
    slope, offset = np.array([1.5, -2.0, 0.25]), 0.7
    y = x @ slope + offset
    weights = gaussian_kernel(np.linalg.norm(x - queries[:, None, :], axis=2), bandwidth)
    fit = lwr_predict(x, y, queries, weights)
    np.testing.assert_allclose(fit.prediction, queries @ slope + offset, atol=1e-8)
    np.testing.assert_allclose(fit.coefficients[:, :-1], np.tile(slope, (len(x), 1)), atol=1e-7)


class TestSection453Example:
    """Five points (1,2), (4,4), (5,4), (6,4), (9,2) and figure 4.6's fitted lines."""

    x = np.array([1.0, 4.0, 5.0, 6.0, 9.0])[None, :, None]  # (1, 5, 1)
    y = np.array([[2.0, 4.0, 4.0, 4.0, 2.0]])
    query = np.array([[0.0]])  # at x = 0 the prediction is the line's intercept

    def test_equal_weights_give_y_equals_3_2(self) -> None:
        fit = lwr_predict(self.x, self.y, self.query, np.ones((1, 5)))
        assert fit.prediction[0] == pytest.approx(3.2)
        assert fit.coefficients[0, 0] == pytest.approx(0.0, abs=1e-12)  # a flat line

    def test_half_row_weight_on_the_end_points_gives_3_714286(self) -> None:
        row_weights = np.array([[0.5, 1.0, 1.0, 1.0, 0.5]])
        fit = lwr_predict(self.x, self.y, self.query, row_weights)
        assert fit.prediction[0] == pytest.approx(3.714286, abs=1e-6)
        # Rows scaled by 0.5 weigh their squared errors by 0.25: the flat line is then the
        # 0.25-weighted mean 13/3.5. Squared-error weights of 0.5 would give 14/4 = 3.5.
        assert np.average(self.y[0], weights=row_weights[0] ** 2) == pytest.approx(13 / 3.5)
        assert np.average(self.y[0], weights=row_weights[0]) == pytest.approx(3.5)
        assert 13 / 3.5 == pytest.approx(3.714286, abs=1e-6)


def test_duplicated_neighbours_need_a_ridge_and_predict_their_value() -> None:
    x = np.full((1, 6, 2), [0.9, 0.1])  # six copies of one point: A^T A has rank 1
    y = np.full((1, 6), 2.5)
    query = np.array([[0.1, 0.9]])
    fit = lwr_predict(x, y, query, np.ones((1, 6)))
    assert np.isfinite(fit.coefficients).all()
    assert fit.prediction[0] == pytest.approx(2.5, abs=1e-7)
    assert lwr.RIDGE_START <= fit.ridge[0] < lwr.RIDGE_MAX  # rho = 0 failed: a ridge was needed


def test_tiny_bandwidth_tends_to_the_nearest_neighbour() -> None:
    # Section 4.5.1: small bandwidths tend towards nearest-neighbour predictions. Here the
    # neighbours are 0.1, 0.2, ... from the query and h = 0.005, so relative to the nearest the
    # others weigh exp(-1200) or less: only the nearest is left in A, and the ridge flattens
    # the slopes it cannot determine. Such fits are not exact even on linear data.
    rng = np.random.default_rng(5)
    directions = rng.normal(size=(10, 6, 2))
    directions /= np.linalg.norm(directions, axis=2, keepdims=True)
    radii = 0.1 * np.arange(1, 7)  # (6,)
    queries = rng.random((10, 2))
    x = queries[:, None, :] + radii[None, :, None] * directions  # (10, 6, 2)
    y = x @ np.array([1.5, -2.0])
    fit = lwr_predict(x, y, queries, gaussian_kernel(np.broadcast_to(radii, (10, 6)), 0.005))
    np.testing.assert_allclose(fit.prediction, y[:, 0], atol=1e-6)
    assert (fit.ridge > 0).all()


def test_collinear_neighbours_fit_the_line_they_lie_on() -> None:
    t = np.linspace(0.0, 1.0, 8)
    x = np.column_stack([t, 2.0 * t + 0.1])[None]  # (1, 8, 2) on one line: rank-deficient
    y = (3.0 * t - 1.0)[None]  # linear along the line
    query = np.array([[0.4, 0.9]])  # on the line at t = 0.4
    fit = lwr_predict(x, y, query, np.ones((1, 8)))
    assert fit.ridge[0] > 0.0
    assert fit.prediction[0] == pytest.approx(3.0 * 0.4 - 1.0, abs=1e-6)


def test_past_the_ridge_cap_the_prediction_is_the_squared_weight_mean(monkeypatch) -> None:
    monkeypatch.setattr(lwr, "SINE_RTOL", 2.0)  # a sine never exceeds 1: every rho fails
    x, _, queries = random_problem(np.random.default_rng(6), m=3, k=4)
    y = np.array([[1.0, 2.0, 3.0, 6.0]] * 3)
    weights = np.array([[1.0, 0.5, 0.5, 0.25]] * 3)
    fit = lwr_predict(x, y, queries, weights)
    np.testing.assert_array_equal(fit.ridge, np.inf)
    np.testing.assert_allclose(fit.prediction, np.average(y[0], weights=weights[0] ** 2))
    np.testing.assert_array_equal(fit.coefficients[:, :-1], 0.0)


def test_padded_slots_are_ignored() -> None:
    rng = np.random.default_rng(3)
    x, y, queries = random_problem(rng, m=30, k=8)
    weights = gaussian_kernel(np.linalg.norm(x - queries[:, None, :], axis=2), 0.5)
    unpadded = lwr_predict(x, y, queries, weights)
    n_real = rng.integers(4, 9, size=30)  # (m,) real neighbours of each query, padded to 12
    padded_x = np.full((30, 12, 3), np.nan)
    padded_y = rng.normal(size=(30, 12)) * 1e6
    padded_w = np.ones((30, 12))
    mask = np.arange(12)[None, :] < n_real[:, None]
    for i, n in enumerate(n_real):
        padded_x[i, :n], padded_y[i, :n], padded_w[i, :n] = x[i, :n], y[i, :n], weights[i, :n]
    fit = lwr_predict(padded_x, padded_y, queries, padded_w, mask)
    for i, n in enumerate(n_real):
        alone = lwr_predict(
            x[i : i + 1, :n], y[i : i + 1, :n], queries[i : i + 1], weights[i : i + 1, :n]
        )
        assert fit.prediction[i] == pytest.approx(alone.prediction[0], abs=1e-10)
    full = n_real == 8
    np.testing.assert_allclose(fit.prediction[full], unpadded.prediction[full], atol=1e-10)


def test_underflowed_weights_count_the_neighbours_equally() -> None:
    x, y, queries = random_problem(np.random.default_rng(4), m=5)
    zero = lwr_predict(x, y, queries, np.zeros((5, 12)))
    equal = lwr_predict(x, y, queries, np.ones((5, 12)))
    np.testing.assert_allclose(zero.prediction, equal.prediction)


def test_result_shapes_do_not_depend_on_values() -> None:
    fit = lwr_predict(np.zeros((1, 1, 3)), np.ones((1, 1)), np.zeros((1, 3)), np.ones((1, 1)))
    assert isinstance(fit, LWRResult)
    assert fit.prediction.shape == (1,) and fit.ridge.shape == (1,)
    assert fit.coefficients.shape == (1, 4)
    assert fit.prediction[0] == pytest.approx(1.0)


@pytest.mark.parametrize(
    ("change", "name"),
    [
        ({"neighbour_x": np.zeros((4, 5))}, "neighbour_x"),
        ({"queries": np.zeros((4, 2))}, "queries"),
        ({"neighbour_y": np.zeros((4, 6))}, "neighbour_y"),
        ({"weights": np.ones((4, 6))}, "weights"),
        ({"mask": np.ones((4, 5))}, "mask"),
        ({"mask": np.zeros((4, 5), dtype=bool)}, "no real neighbour"),
        ({"weights": -np.ones((4, 5))}, "weights"),
    ],
)
def test_bad_shapes_and_values_raise_naming_the_argument(change: dict, name: str) -> None:
    arguments = {
        "neighbour_x": np.zeros((4, 5, 3)),
        "neighbour_y": np.zeros((4, 5)),
        "queries": np.zeros((4, 3)),
        "weights": np.ones((4, 5)),
        "mask": np.ones((4, 5), dtype=bool),
    }
    arguments.update(change)
    with pytest.raises(ValueError, match=name):
        lwr_predict(**arguments)


@pytest.mark.parametrize("name", ["neighbour_x", "neighbour_y", "queries", "weights"])
def test_nan_in_a_real_slot_raises_naming_it(name: str) -> None:
    arguments = {
        "neighbour_x": np.zeros((4, 5, 3)),
        "neighbour_y": np.zeros((4, 5)),
        "queries": np.zeros((4, 3)),
        "weights": np.ones((4, 5)),
    }
    arguments[name][(1,) * arguments[name].ndim] = np.nan
    with pytest.raises(ValueError, match=f"{name} has a non-finite value"):
        lwr_predict(**arguments)


def test_lwa_is_the_kernel_weighted_mean() -> None:
    y = np.array([[1.0, 2.0, 4.0, 100.0], [3.0, 5.0, 0.0, 0.0]])
    weights = np.array([[1.0, 0.5, 0.25, 7.0], [0.2, 0.2, 9.0, 9.0]])
    mask = np.array([[True, True, True, False], [True, True, False, False]])
    average = lwa_predict(y, weights, mask)
    by_hand = [(1.0 * 1 + 0.5 * 2 + 0.25 * 4) / (1 + 0.5 + 0.25), (0.2 * 3 + 0.2 * 5) / 0.4]
    np.testing.assert_allclose(average, by_hand)
    assert average.shape == (2,)


def test_gaussian_kernel_values_and_per_query_bandwidth() -> None:
    distances = np.array([[0.0, 1.0, 2.0], [0.0, 1.0, np.inf]])
    weights = gaussian_kernel(distances, np.array([1.0, 2.0]))
    np.testing.assert_allclose(weights, [[1.0, np.exp(-1), np.exp(-4)], [1.0, np.exp(-0.25), 0.0]])
    np.testing.assert_allclose(gaussian_kernel(distances[:1], 2.0)[0, 2], np.exp(-1))


@pytest.mark.parametrize("bandwidth", [0.0, -1.0, np.nan, np.array([1.0, 2.0, 3.0])])
def test_gaussian_kernel_refuses_bad_bandwidths(bandwidth) -> None:
    with pytest.raises(ValueError, match="bandwidth"):
        gaussian_kernel(np.ones((2, 3)), bandwidth)
