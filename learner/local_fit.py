"""Hull test and LWR fit for a few queries at a time (Smart 2002, 4.5, 4.6.1, 4.6.3).

The same mathematics as ``lwr.lwr_predict`` and ``hull.independent_variable_hull``, for the
case where HEDGER asks about one query (the Brent stage of the greedy search, a learning
step): there the batched code's fixed cost of some hundred numpy calls dominates, while one
LAPACK QR per matrix is cheap. Queries whose neighbourhood needs algorithm 2's ridge are
handed to the batched code, which owns the ridge schedule.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack

from learner.hull import LEVERAGE_RTOL, independent_variable_hull
from learner.lwr import SINE_RTOL, lwr_predict
from learner.types import BoolArray, FloatArray


def _well_posed(design: FloatArray, packed: FloatArray, p: int) -> bool:
    """Every |R_jj| / |a_j| of the first p columns passes SINE_RTOL (as lwr.ridge_qr).

    packed: LAPACK's QR of design, R on and above its diagonal.
    """
    columns = design[:, :p]
    lengths = np.sqrt((columns * columns).sum(axis=0))
    return bool((np.abs(packed.diagonal()[:p]) - SINE_RTOL * lengths).min() > 0)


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
    """
    k, d = neighbour_x.shape
    p = d + 1
    design = np.empty((k, p + 1))
    np.subtract(neighbour_x, query, out=design[:, :d])
    design[:, d] = 1.0
    inside = True
    if use_hull:
        packed, tau = _qr(design[:, :p])
        if not _well_posed(design, packed, p):
            return _batched_one(neighbour_x, neighbour_y, query, weights, use_hull)
        q = lapack.dorgqr(packed, tau)[0]  # (k, p)
        max_leverage = (q * q).sum(axis=1).max()
        inside = bool(1.0 / packed[d, d] ** 2 <= max_leverage * (1.0 + LEVERAGE_RTOL))
        if not inside:
            return False, 0.0
    design[:, p] = neighbour_y
    design *= (weights / weights.max())[:, np.newaxis]  # as lwr_predict: nothing underflows
    packed, _ = _qr(design)
    if not _well_posed(design, packed, p):
        return _batched_one(neighbour_x, neighbour_y, query, weights, use_hull)
    return inside, float(packed[d, p] / packed[d, d])


def _batched_one(
    neighbour_x: FloatArray,
    neighbour_y: FloatArray,
    query: FloatArray,
    weights: FloatArray,
    use_hull: bool,
) -> tuple[bool, float]:
    """The batched code for one ill-posed neighbourhood (it applies the ridge)."""
    x, q = neighbour_x[np.newaxis], query[np.newaxis]
    inside = bool(independent_variable_hull(x, None, q).inside[0]) if use_hull else True
    if not inside:
        return False, 0.0
    return True, float(
        lwr_predict(x, neighbour_y[np.newaxis], q, weights[np.newaxis]).prediction[0]
    )


def hull_and_fit_few(
    neighbour_x: FloatArray,
    neighbour_y: FloatArray,
    queries: FloatArray,
    weights: FloatArray,
    use_hull: bool,
) -> tuple[BoolArray, FloatArray]:
    """hull_and_fit_one over a handful of queries: (inside (m,), predictions (m,))."""
    results = [
        hull_and_fit_one(neighbour_x[i], neighbour_y[i], queries[i], weights[i], use_hull)
        for i in range(len(queries))
    ]
    inside = np.array([r[0] for r in results], dtype=bool)
    return inside, np.array([r[1] for r in results])
