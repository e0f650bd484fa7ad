"""Bandwidth selection by LOOCV and Brent (section 4.7.2), on Schaal and Atkeson's function."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from learner.bandwidth import (
    DEFAULT_BOUNDS,
    BandwidthParams,
    Fallback,
    loocv_error,
    select_bandwidth,
)
from learner.hull import inside_hull
from learner.lwr import gaussian_kernel, lwa_predict, lwr_predict

K = 40  # neighbours per prediction, the same for every bandwidth compared


def schaal_atkeson(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Section 4.5.1's test function: two ridges and a bump, on [-1, 1]^2."""
    return np.maximum.reduce(
        [np.exp(-10 * x**2), np.exp(-50 * y**2), 1.25 * np.exp(-5 * (x**2 + y**2))]
    )


def to_unit_square(points: np.ndarray) -> np.ndarray:
    """[-1, 1]^2 -> [0, 1]^2: bandwidths are in scaled input units."""
    return (points + 1.0) / 2.0


def k_nearest(data: np.ndarray, queries: np.ndarray, k: int):
    """Brute-force k nearest data points of each query: indices (m, k), distances (m, k)."""
    squared = ((queries[:, None, :] - data[None, :, :]) ** 2).sum(axis=2)
    index = np.argsort(squared, axis=1)[:, :k]
    return index, np.sqrt(np.take_along_axis(squared, index, axis=1))


class SchaalAtkeson:
    """500 uniform training points with noise, predictions on a 50 x 50 grid over [-1, 1]^2.

    The dissertation does not say whether its 500 points were noisy. We add N(0, 0.1^2) noise,
    which makes the bandwidth a real bias-variance trade-off; without noise LOOCV favours too
    small a bandwidth on about half the seeds we tried (see the LWR issue's report). The test
    error is measured against the noise-free function.
    """

    def __init__(self, seed: int = 0, noise: float = 0.1) -> None:
        rng = np.random.default_rng(seed)
        raw = rng.uniform(-1.0, 1.0, size=(500, 2))
        self.x = to_unit_square(raw)
        self.y = schaal_atkeson(raw[:, 0], raw[:, 1]) + noise * rng.standard_normal(500)
        axis = np.linspace(-1.0, 1.0, 50)
        grid = np.stack(np.meshgrid(axis, axis), axis=-1).reshape(-1, 2)  # (2500, 2)
        self.truth = schaal_atkeson(grid[:, 0], grid[:, 1])
        self.queries = to_unit_square(grid)
        index, self.distances = k_nearest(self.x, self.queries, K)
        self.neighbour_x, self.neighbour_y = self.x[index], self.y[index]
        self.inside = inside_hull(self.neighbour_x, None, self.queries)

    def mse_on_grid(self, bandwidth: float, fallback: bool) -> float:
        """Grid MSE of LWR; with fallback, LWA outside the hull as HEDGER does (algorithm 7)."""
        weights = gaussian_kernel(self.distances, bandwidth)
        fit = lwr_predict(self.neighbour_x, self.neighbour_y, self.queries, weights)
        prediction = fit.prediction
        if fallback:
            prediction = np.where(self.inside, prediction, lwa_predict(self.neighbour_y, weights))
        return float(np.mean((prediction - self.truth) ** 2))


@pytest.fixture(scope="module")
def problem() -> SchaalAtkeson:
    return SchaalAtkeson()


def test_selected_bandwidth_is_close_to_the_best_in_hindsight(problem: SchaalAtkeson) -> None:
    chosen = select_bandwidth(problem.x, problem.y, K, bounds=(0.01, 2.0))
    candidates = np.geomspace(0.01, 2.0, 30)
    for fallback in (True, False):
        grid_mse = np.array([problem.mse_on_grid(h, fallback) for h in candidates])
        auto = problem.mse_on_grid(chosen, fallback)
        assert auto < problem.mse_on_grid(chosen / 10, fallback)
        assert auto < problem.mse_on_grid(chosen * 10, fallback)
        if fallback:  # the pipeline HEDGER uses: LWR inside the hull, LWA outside
            assert auto <= 1.1 * grid_mse.min()


def test_brent_finds_the_loocv_minimum(problem: SchaalAtkeson) -> None:
    chosen = select_bandwidth(problem.x, problem.y, K, bounds=(0.01, 2.0))
    candidates = np.geomspace(0.01, 2.0, 30)
    errors = [loocv_error(problem.x, problem.y, h, K) for h in candidates]
    assert loocv_error(problem.x, problem.y, chosen, K) <= min(errors) * 1.001
    assert candidates[np.argmin(errors) - 1] < chosen < candidates[np.argmin(errors) + 1]


def test_loocv_error_against_a_loop() -> None:
    rng = np.random.default_rng(1)
    x = rng.random((15, 2))
    y = np.sin(3 * x[:, 0]) + x[:, 1] ** 2
    k, bandwidth = 6, 0.3
    squared_errors = []
    for i in range(15):
        others = np.delete(np.arange(15), i)
        distances = np.linalg.norm(x[others] - x[i], axis=1)
        nearest = others[np.argsort(distances)[:k]]
        weights = gaussian_kernel(np.sort(distances)[:k][None], bandwidth)
        fit = lwr_predict(x[nearest][None], y[nearest][None], x[i][None], weights)
        squared_errors.append((fit.prediction[0] - y[i]) ** 2)
    assert loocv_error(x, y, bandwidth, k) == pytest.approx(np.mean(squared_errors))
    leaf = np.array([2, 5, 11])  # one leaf's points, their neighbours drawn from all 15
    assert loocv_error(x, y, bandwidth, k, evaluate=leaf) == pytest.approx(
        np.mean(np.array(squared_errors)[leaf])
    )
    as_mask = np.isin(np.arange(15), leaf)
    assert loocv_error(x, y, bandwidth, k, evaluate=as_mask) == pytest.approx(
        loocv_error(x, y, bandwidth, k, evaluate=leaf)
    )


@pytest.mark.parametrize("use_lwa", [True, False])
def test_loocv_with_the_kappa_radius_predicts_as_algorithm_7_does(use_lwa) -> None:
    # A loop oracle: LWR where all k neighbours lie inside h sqrt(-ln kappa) (4.7.1), else the
    # kernel-weighted mean of those inside (or the default), else the default.
    rng = np.random.default_rng(4)
    x = np.concatenate([rng.random((12, 2)) * 0.2, 0.6 + rng.random((8, 2)) * 0.4, [[0.95, 0.05]]])
    y = np.cos(4 * x[:, 0]) - x[:, 1]
    k, bandwidth, kappa, default = 5, 0.08, 0.01, -0.25
    radius = bandwidth * np.sqrt(-np.log(kappa))
    squared_errors, answers = [], set()
    for i in range(len(x)):
        others = np.delete(np.arange(len(x)), i)
        distances = np.linalg.norm(x[others] - x[i], axis=1)
        order = np.argsort(distances)[:k]
        nearest, near_distances = others[order], distances[order]
        weights = gaussian_kernel(near_distances, bandwidth)
        inside = near_distances <= radius
        if inside.all():
            fit = lwr_predict(x[nearest][None], y[nearest][None], x[i][None], weights[None])
            prediction, answer = fit.prediction[0], "lwr"
        elif inside.any() and use_lwa:
            prediction = lwa_predict(y[nearest][None], weights[None], inside[None])[0]
            answer = "lwa"
        else:
            prediction, answer = default, "default"
        answers.add(answer)
        squared_errors.append((prediction - y[i]) ** 2)
    fallback = Fallback(kappa, use_lwa, default)
    assert loocv_error(x, y, bandwidth, k, fallback=fallback) == pytest.approx(
        np.mean(squared_errors)
    )
    assert answers == ({"lwr", "lwa", "default"} if use_lwa else {"lwr", "default"})
    assert loocv_error(x, y, bandwidth, k) != pytest.approx(np.mean(squared_errors))


def test_a_fallback_needs_kappa_in_the_open_unit_interval_and_a_finite_default() -> None:
    for bad in ({"kappa": 0.0}, {"kappa": 1.0}, {"kappa": 0.01, "default": np.nan}):
        with pytest.raises(ValueError, match=r"kappa|default"):
            Fallback(**bad)


def test_selection_stays_in_bounds_and_per_leaf_calls_work() -> None:
    rng = np.random.default_rng(2)
    x = rng.random((60, 3))
    y = x @ np.array([1.0, -1.0, 0.5]) + 0.05 * rng.standard_normal(60)
    params = BandwidthParams(bounds=(0.05, 0.5), k=12)
    chosen = select_bandwidth(
        x, y, params.k, params.bounds, xatol=params.xatol, evaluate=np.arange(10)
    )
    assert 0.05 <= chosen <= 0.5
    assert isinstance(chosen, float)


def test_params_defaults_and_validation() -> None:
    params = BandwidthParams()
    assert params.bounds == DEFAULT_BOUNDS == (0.01, 2.0)
    assert replace(params, k=30).k == 30
    for bad in ({"bounds": (0.5, 0.1)}, {"bounds": (0.0, 1.0)}, {"xatol": 0.0}, {"k": 0}):
        with pytest.raises(ValueError):
            BandwidthParams(**bad)


def test_bad_input_raises() -> None:
    x, y = np.random.default_rng(3).random((10, 2)), np.zeros(10)
    with pytest.raises(ValueError, match="k must be"):
        loocv_error(x, y, 0.1, 10)  # only 9 other points
    with pytest.raises(ValueError, match="bandwidth"):
        loocv_error(x, y, -0.1, 3)
    with pytest.raises(ValueError, match="x must be"):
        loocv_error(x, np.zeros(9), 0.1, 3)
    with pytest.raises(ValueError, match="non-finite"):
        loocv_error(np.full((10, 2), np.nan), y, 0.1, 3)
    with pytest.raises(ValueError, match="bounds"):
        select_bandwidth(x, y, 3, bounds=(1.0, 0.5))
    with pytest.raises(ValueError, match="evaluate"):
        loocv_error(x, y, 0.1, 3, evaluate=[12])
