"""Hull test and LWR fit for a few queries at a time (Smart 2002, 4.5, 4.6.1, 4.6.3).

The same mathematics as ``lwr.lwr_predict`` and ``hull.independent_variable_hull``, for the
case where HEDGER asks about one query (the Brent stage of the greedy search, a learning
step): there the batched code's fixed cost of some hundred numpy calls dominates, while one
LAPACK QR per matrix is cheap. Queries whose neighbourhood needs algorithm 2's ridge are
handed to the batched code, which owns the ridge schedule.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.linalg import lapack

from learner.hull import LEVERAGE_RTOL
from learner.lwr import RIDGE_SCHEDULE, SINE_RTOL
from learner.types import BoolArray, FloatArray

try:  # numpy's own stacked-QR kernels, which np.linalg.qr wraps
    from numpy.linalg import _umath_linalg
except ImportError:  # a numpy that moved them: np.linalg.qr, the same LAPACK calls
    _umath_linalg = None

SINE_RTOL_SQUARED = SINE_RTOL * SINE_RTOL

LOOP_QUERIES = 4
"""Up to this many queries one LAPACK QR each; beyond, numpy's stacked QR is cheaper."""


def _well_posed(packed: FloatArray, p: int) -> bool:
    """Every |R_jj| / |a_j| of the first p columns passes SINE_RTOL (as lwr.ridge_qr).

    packed: LAPACK's QR of a matrix A, R on and above its diagonal. Q is orthonormal, so
    |a_j|^2 is the squared length of R's column j: the test needs no pass over A, and is done
    in Python floats because a few numpy calls on a 4 x 4 block cost more than the QR.
    """
    rows = packed[:p, :p].tolist()
    for j in range(p):
        length_squared = 0.0
        for i in range(j + 1):
            length_squared += rows[i][j] * rows[i][j]
        if not rows[j][j] * rows[j][j] > SINE_RTOL_SQUARED * length_squared:
            return False
    return True


def _qr(matrix: FloatArray) -> tuple[FloatArray, FloatArray]:
    """LAPACK's Householder QR without numpy.linalg's per-call overhead: (packed, tau)."""
    packed, tau, _, info = lapack.dgeqrf(matrix)
    if info != 0:
        raise ValueError(f"QR failed (LAPACK info {info}) on a matrix of shape {matrix.shape}")
    return packed, tau


def hull_and_fit_one(
    neighbour_x: FloatArray,
    neighbour_y: FloatArray,
    query: FloatArray,
    weights: FloatArray,
    use_hull: bool,
) -> tuple[bool, float]:
    """(inside the hull, LWR prediction) for one query whose k neighbours are all real.

    neighbour_x: (k, d); neighbour_y, weights: (k,); query: (d,). The hull uses the
    unweighted design [x_i - x_q, 1]: the query is then e_last, its leverage 1 / R_pp^2, and
    the neighbours' leverages the squared row norms of Q. LWR weights the rows of [A b] by
    k_i; the intercept (the prediction) is the last coefficient, R_{p-1,p} / R_{p-1,p-1}.
    Where a factorisation fails the sine test, algorithm 2's ridge schedule is tried, as the
    batched code does (hull.independent_variable_hull, lwr.lwr_predict).
    """
    k, d = neighbour_x.shape
    p = d + 1
    design = np.empty((k, p + 1))
    np.subtract(neighbour_x, query, out=design[:, :d])
    design[:, d] = 1.0
    inside = True
    if use_hull:
        inside = _inside_hull_one(design[:, :p], d)
        if not inside:
            return False, 0.0
    design[:, p] = neighbour_y
    # Rows weighted by k_i, which here lie in [kappa, 1] (every neighbour is within the kappa
    # radius): without a ridge the scale changes nothing, so lwr_predict's division by the
    # largest weight is left to the ridged case, where the ridge's size depends on it.
    weighted = design * weights[:, np.newaxis]
    packed, _ = _qr(weighted)
    if _well_posed(packed, p):
        return inside, float(packed[d, p] / packed[d, d])
    return inside, _ridged_fit(design * (weights / weights.max())[:, np.newaxis], d)


def _inside_hull_one(hull: FloatArray, d: int) -> bool:
    """The independent variable hull test for one design [x_i - x_q, 1], shape (k, d+1)."""
    p, k = d + 1, len(hull)
    for rho in RIDGE_SCHEDULE:
        packed, tau = _qr(hull if rho == 0.0 else _with_ridge_rows(hull, d, rho))
        if _well_posed(packed, p):
            q = lapack.dorgqr(packed, tau)[0][:k]  # the data rows of Q
            max_leverage = float(np.maximum.reduce(np.add.reduce(q * q, axis=1)))
            return 1.0 / float(packed[d, d]) ** 2 <= max_leverage * (1.0 + LEVERAGE_RTOL)
    return False  # X^T X could not be factored even with the largest ridge


def _ridged_fit(weighted: FloatArray, d: int) -> float:
    """Algorithm 2 for one weighted [A b] (k, d+2) that needs a ridge; past RIDGE_MAX the
    k_i^2-weighted mean of b, as lwr_predict (the intercept column holds the k_i)."""
    p = d + 1
    for rho in RIDGE_SCHEDULE[1:]:
        packed, _ = _qr(_with_ridge_rows(weighted, d, rho))
        if _well_posed(packed, p):
            return float(packed[d, p] / packed[d, d])
    weights = weighted[:, d]
    return float(weights @ weighted[:, p] / (weights @ weights))


def _with_ridge_rows(matrix: FloatArray, d: int, rho: float) -> FloatArray:
    """matrix with sqrt(rho) P appended as rows, P penalising the d slopes only (as
    lwr._ridge_rows)."""
    extra = np.zeros((d, matrix.shape[1]))
    extra[np.arange(d), np.arange(d)] = np.sqrt(rho)
    return np.vstack([matrix, extra])


def hull_and_fit_few(
    neighbour_x: FloatArray,
    neighbour_y: FloatArray,
    queries: FloatArray,
    weights: FloatArray,
    use_hull: bool,
) -> tuple[BoolArray, FloatArray]:
    """hull_and_fit_one over a handful of queries: (inside (m,), predictions (m,)).

    Up to LOOP_QUERIES queries one LAPACK call each; more in numpy's stacked QR, one call for
    all hulls and one for all fits (the same factorisation, so the same answers to rounding).
    """
    m, k, d = neighbour_x.shape
    if m <= LOOP_QUERIES:
        results = [
            hull_and_fit_one(neighbour_x[i], neighbour_y[i], queries[i], weights[i], use_hull)
            for i in range(m)
        ]
        inside = np.array([r[0] for r in results], dtype=bool)
        return inside, np.array([r[1] for r in results])
    p = d + 1
    design = np.empty((m, k, p + 1))
    np.subtract(neighbour_x, queries[:, np.newaxis, :], out=design[:, :, :d])
    design[:, :, d] = 1.0
    inside = np.ones(m, dtype=bool)
    ill_posed = np.zeros(m, dtype=bool)
    if use_hull:
        q, r = _stacked_qr(design[:, :, :p], with_q=True)
        ill_posed |= ~_well_posed_stack(r, p)
        max_leverage = (q * q).sum(axis=2).max(axis=1)
        with np.errstate(divide="ignore"):
            inside = 1.0 / r[:, d, d] ** 2 <= max_leverage * (1.0 + LEVERAGE_RTOL)
    design[:, :, p] = neighbour_y
    design *= (weights / weights.max(axis=1, keepdims=True))[:, :, np.newaxis]
    _, r = _stacked_qr(design, with_q=False)
    ill_posed |= ~_well_posed_stack(r, p)
    with np.errstate(divide="ignore", invalid="ignore"):
        fitted = r[:, d, p] / r[:, d, d]
    for i in np.flatnonzero(ill_posed):
        inside[i], fitted[i] = hull_and_fit_one(
            neighbour_x[i], neighbour_y[i], queries[i], weights[i], use_hull
        )
    fitted[~inside] = 0.0
    return inside, fitted


def _stacked_qr(matrices: FloatArray, with_q: bool) -> tuple[FloatArray | None, FloatArray]:
    """np.linalg.qr of stacked (m, k, c) matrices, k >= c: (Q or None, packed R (m, c, c)).

    The same kernels as np.linalg.qr, so the same numbers, without its per-call checks,
    error-state contexts and triu (half a greedy search's numpy time at 11 queries). R comes
    packed: the Householder vectors lie below its diagonal, which _well_posed_stack and the
    callers never read."""
    if _umath_linalg is None:
        if with_q:
            return np.linalg.qr(matrices)
        return None, np.linalg.qr(matrices, mode="r")
    packed = np.array(matrices, dtype=float, order="C")  # overwritten in place
    columns = packed.shape[2]
    tau = _umath_linalg.qr_r_raw(packed, signature="d->d")
    q = _umath_linalg.qr_reduced(packed, tau, signature="dd->d") if with_q else None
    return q, packed[:, :columns, :]


def _well_posed_stack(r: FloatArray, p: int) -> BoolArray:
    """_well_posed for stacked R factors (m, c, c): every first-p column's sine test. Only
    the upper triangle is read, so R may come packed (_stacked_qr)."""
    block = r[:, :p, :p] * _upper_triangle(p)
    lengths_squared = (block * block).sum(axis=1)
    diagonal = np.diagonal(block, axis1=1, axis2=2)
    return (diagonal * diagonal > SINE_RTOL_SQUARED * lengths_squared).all(axis=1)


@functools.lru_cache(maxsize=8)
def _upper_triangle(p: int) -> FloatArray:
    """1.0 on and above the diagonal of a p x p block, 0.0 below (read-only)."""
    mask = np.triu(np.ones((p, p)))
    mask.flags.writeable = False
    return mask
