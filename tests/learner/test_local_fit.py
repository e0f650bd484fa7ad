"""The few-query hull test and LWR fit against the batched code, lstsq and np.linalg.qr."""

import numpy as np
import pytest

import learner.local_fit as local_fit
from learner.hull import inside_hull
from learner.local_fit import hull_and_fit_few, hull_and_fit_one
from learner.lwr import lwr_predict


def neighbourhoods(seed: int, m: int, k: int, d: int, collinear: bool = False):
    """m random neighbourhoods of k points in d dimensions, queries half inside, half far."""
    rng = np.random.default_rng(seed)
    x = rng.random((m, k, d))
    if collinear:  # one demonstration's actions: the last input a function of the first
        x[:, :, -1] = 2.0 * x[:, :, 0]
    y = rng.random((m, k))
    queries = np.where(np.arange(m)[:, None] % 2 == 0, x.mean(axis=1), x.mean(axis=1) + 3.0)
    weights = rng.uniform(0.05, 1.0, size=(m, k))
    return x, y, queries, weights


@pytest.mark.parametrize("m", [3, 11, 40])  # the per-query loop, and numpy's stacked QR
@pytest.mark.parametrize("collinear", [False, True])
def test_few_queries_match_the_batched_hull_and_fit(m, collinear):
    x, y, queries, weights = neighbourhoods(m, m, 10, 3, collinear)
    inside, fitted = hull_and_fit_few(x, y, queries, weights, use_hull=True)
    np.testing.assert_array_equal(inside, inside_hull(x, None, queries))
    assert inside.any() and not inside.all()
    reference = lwr_predict(x, y, queries, weights).prediction
    np.testing.assert_allclose(fitted[inside], reference[inside], rtol=1e-9, atol=1e-12)
    assert np.all(fitted[~inside] == 0.0)
    _, unhulled = hull_and_fit_few(x, y, queries, weights, use_hull=False)
    # Far outside collinear data the ridge of 1e-10 leaves a condition number near 1e10:
    # the two codes' different (equally valid) QR orders then agree to about 1e-5.
    far_and_ridged = ~inside & collinear
    np.testing.assert_allclose(unhulled[~far_and_ridged], reference[~far_and_ridged], rtol=1e-9)
    np.testing.assert_allclose(unhulled[far_and_ridged], reference[far_and_ridged], rtol=1e-4)


def test_a_well_posed_fit_is_weighted_least_squares():
    # Algorithm 1: rows of [x_i - x_q, 1] and y_i times k_i; the intercept is the prediction.
    x, y, queries, weights = neighbourhoods(5, 11, 12, 4)
    _, fitted = hull_and_fit_few(x, y, queries, weights, use_hull=False)
    for i in range(len(x)):
        design = np.column_stack([x[i] - queries[i], np.ones(12)]) * weights[i][:, None]
        coefficients = np.linalg.lstsq(design, y[i] * weights[i], rcond=None)[0]
        assert fitted[i] == pytest.approx(coefficients[-1], rel=1e-9, abs=1e-12)
        assert hull_and_fit_one(x[i], y[i], queries[i], weights[i], False)[1] == pytest.approx(
            coefficients[-1], rel=1e-9, abs=1e-12
        )


def test_stacked_qr_is_numpys_qr_to_the_bit():
    rng = np.random.default_rng(3)
    matrices = rng.random((11, 10, 4))
    q, packed = local_fit._stacked_qr(matrices, with_q=True)
    want_q, want_r = np.linalg.qr(matrices)
    np.testing.assert_array_equal(q, want_q)
    np.testing.assert_array_equal(np.triu(packed), want_r)
    _, packed_r = local_fit._stacked_qr(matrices, with_q=False)
    np.testing.assert_array_equal(np.triu(packed_r), np.linalg.qr(matrices, mode="r"))
    assert np.array_equal(matrices, np.random.default_rng(3).random((11, 10, 4)))  # untouched


def test_without_numpys_kernels_the_answers_are_the_same(monkeypatch):
    x, y, queries, weights = neighbourhoods(7, 11, 10, 3, collinear=True)
    fast = hull_and_fit_few(x, y, queries, weights, use_hull=True)
    monkeypatch.setattr(local_fit, "_umath_linalg", None)
    slow = hull_and_fit_few(x, y, queries, weights, use_hull=True)
    np.testing.assert_array_equal(fast[0], slow[0])
    np.testing.assert_array_equal(fast[1], slow[1])
