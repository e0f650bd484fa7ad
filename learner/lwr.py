"""Locally weighted regression with automatic ridge (Smart 2002, section 4.5, algorithms 1-2)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from learner.types import BoolArray, FloatArray

RIDGE_START = 1e-10
"""First non-zero ridge of algorithm 2 (line 2); the very first attempt uses none (line 3)."""

RIDGE_GROWTH = 10.0
"""Factor by which the ridge grows after each failed factorisation (algorithm 2, line 6)."""

RIDGE_MAX = 1e2
"""Largest ridge tried; past it the local model falls back to the weighted mean.

With inputs scaled to [0, 1] and weights at most 1, every entry of A^T A is at most k, so a ridge
of 1e2 has already shrunk the slopes to almost nothing: the fallback is the end of the ridge path.
"""

SINE_RTOL = 1e-7
"""Smallest accepted |R_jj| / |a_j| in the QR factorisation of A (the "can Z be factored" test).

|R_jj| / |a_j| is the sine of the angle between column j of A and the span of the columns
before it, so the test does not depend on the units of each input. Z = A^T A + rho P = R^T R
"cannot be factored" (algorithm 2, line 4) when some sine is below 1e-7, i.e. its Cholesky
pivot pivot_j / Z_jj = sine^2 is below 1e-14, within ~50 round-offs of singular. QR
(modified Gram-Schmidt on [A b]) loses about epsilon / sine, not epsilon / sine^2 as solving
the normal equations would, so accepted fits are good to about 1e-9 relative.
"""


class LWRResult(NamedTuple):
    """Local linear fits at m queries."""

    prediction: FloatArray  # (m,) the local model at its query (= the intercept, see below)
    ridge: FloatArray  # (m,) ridge used: 0 if none was needed, inf where the mean was returned
    coefficients: FloatArray  # (m, d+1) slopes on (x - x_q), then the intercept


class RidgeQR(NamedTuple):
    """QR of [A; sqrt(rho) P] per query, rho chosen by algorithm 2; batch axis last.

    Z = A^T A + rho P = R^T R. Extra columns (e.g. b) are carried through: r holds Q^T b.
    """

    q: FloatArray  # (p, k, m) rows of Q belonging to A's k rows; 0 where not factored
    r: FloatArray  # (p, c, m) R (first p columns; I where not factored), then Q^T extras
    ridge: FloatArray  # (m,) rho used: 0 if none was needed; inf if none up to RIDGE_MAX worked
    factored: BoolArray  # (m,) False where every rho up to RIDGE_MAX failed


def gaussian_kernel(distances: npt.ArrayLike, bandwidth: npt.ArrayLike) -> FloatArray:
    """Section 4.5.1's kernel exp(-(d/h)^2), same shape as distances.

    distances: (..., k), non-negative (inf allowed: padded slots get weight 0).
    bandwidth: h > 0, a scalar or one per row, shape distances.shape[:-1] (e.g. (m,)).
    """
    d = np.asarray(distances, dtype=float)
    if d.ndim < 1 or np.isnan(d).any() or (d < 0).any():
        raise ValueError(
            f"distances must be a non-negative array of at least one dimension, got {d!r}"
        )
    h = np.asarray(bandwidth, dtype=float)
    if h.ndim > 0:
        if h.shape != d.shape[:-1]:
            raise ValueError(
                f"bandwidth of shape {h.shape} does not match distances {d.shape}; pass a "
                f"scalar or one bandwidth per row, shape {d.shape[:-1]}"
            )
        h = h[..., np.newaxis]
    if not (np.isfinite(h).all() and (h > 0).all()):
        raise ValueError(f"bandwidth must be finite and positive, got {bandwidth!r}")
    return np.exp(-((d / h) ** 2))


def lwr_predict(
    neighbour_x: npt.ArrayLike,
    neighbour_y: npt.ArrayLike,
    queries: npt.ArrayLike,
    weights: npt.ArrayLike,
    mask: npt.ArrayLike | None = None,
) -> LWRResult:
    """Algorithm 2: a weighted local linear fit per query, ridged only where it must be.

    neighbour_x: (m, k, d) the k neighbours of each query; neighbour_y: (m, k) their outputs;
    queries: (m, d); weights: (m, k) kernel weights k_i >= 0 (gaussian_kernel); mask: (m, k)
    bool, True for a real neighbour (None: all real). Padded slots may hold anything, even NaN.

    As in algorithm 1 the rows of A = [x_i - x_q, 1] and b = y_i are multiplied by k_i, so the
    least-squares weights are k_i^2 (section 4.5.3). Inputs are centred on the query, so the
    intercept is the prediction. Weights are divided by each query's largest one: the fit does
    not change, but nothing underflows when squared. A query whose real weights are all zero
    (every kernel value underflowed) counts its real neighbours equally.

    Ridge (section 4.6.1): (A^T A + rho P) beta = A^T b is solved, by QR of [A; sqrt(rho) P]
    rather than by forming A^T A, with rho = 0, 1e-10, 1e-9, ... (only the queries that failed
    are retried) until the factorisation passes SINE_RTOL. Departing from the printed rho I, P
    penalises the slopes only, not the intercept: then the fit does not depend on where the
    origin is (centring changes nothing), a large rho shrinks the model to the weighted mean
    rather than to zero, and identical neighbours predict their own value. Past RIDGE_MAX the
    prediction is that k_i^2-weighted mean, with slopes 0 and ridge inf.
    """
    x, y, q, w, mask_t = _check_lwr_inputs(neighbour_x, neighbour_y, queries, weights, mask)
    d, k, m = x.shape
    columns = np.empty((d + 2, k, m))  # [A b]: rows of [x_i - x_q, 1, y_i] times k_i
    columns[: d + 1] = centred_design(x, q, mask_t)
    columns[d + 1] = y
    columns *= w
    factor = ridge_qr(columns, d + 1)
    beta = solve_upper(factor.r[:, : d + 1], factor.r[:, d + 1])  # (d+1, m)
    failed = ~factor.factored
    if failed.any():  # the rho -> infinity limit: slopes 0, intercept the k_i^2-weighted mean
        beta[:, failed] = 0.0
        beta[-1, failed] = _weighted_mean(y[:, failed], w[:, failed] ** 2)
    return LWRResult(beta[-1].copy(), factor.ridge, np.ascontiguousarray(beta.T))


def lwa_predict(
    neighbour_y: npt.ArrayLike, weights: npt.ArrayLike, mask: npt.ArrayLike | None = None
) -> FloatArray:
    """Locally weighted average sum(k_i y_i) / sum(k_i) over the real neighbours, shape (m,).

    The weights are the kernel weights k_i themselves (not squared), as for LWA and Gordon's
    averagers in the literature: this is HEDGER's "don't know" fallback. neighbour_y, weights
    and mask are (m, k) as for lwr_predict; if a query's real weights are all zero its real
    neighbours count equally.
    """
    y = _as_float_array(neighbour_y, "neighbour_y", 2)
    mask_array = _check_mask(mask, y.shape)
    _check_finite(y, mask_array, "neighbour_y")
    w = _check_weights(weights, mask_array)  # (k, m)
    return _weighted_mean(np.where(mask_array, y, 0.0).T, w)


def ridge_qr(columns: FloatArray, n_coefficients: int) -> RidgeQR:
    """Algorithm 2's loop, batched: QR of [A; sqrt(rho) P] for rho = 0, 1e-10, ... per query.

    columns: (c, k, m), batch axis last; the first n_coefficients are A's columns, the last of
    them the unpenalised intercept; any further columns (b) are carried along. All m queries
    are tried together; only those that fail are retried with the next rho, up to RIDGE_MAX.
    """
    k = columns.shape[1]
    q, r, ok = gram_schmidt(columns, n_coefficients)  # rho = 0 for everyone first
    ridge = np.where(ok, 0.0, np.inf)
    pending = np.flatnonzero(~ok)
    for rho in RIDGE_SCHEDULE[1:]:
        if pending.size == 0:
            break
        augmented = _ridge_rows(columns[:, :, pending], n_coefficients, rho)
        q_try, r_try, ok = gram_schmidt(augmented, n_coefficients)
        done = pending[ok]
        q[:, :, done], r[:, :, done], ridge[done] = q_try[:, :k, ok], r_try[:, :, ok], rho
        pending = pending[~ok]
    diagonal = np.arange(n_coefficients)
    q[:, :, pending] = 0.0
    r[:, :, pending] = 0.0
    r[diagonal, diagonal, pending[:, np.newaxis]] = 1.0  # unfactored: R = I keeps solves finite
    return RidgeQR(q, r, ridge, np.isfinite(ridge))


def gram_schmidt(
    columns: FloatArray, n_coefficients: int
) -> tuple[FloatArray, FloatArray, BoolArray]:
    """Modified Gram-Schmidt QR of the first n_coefficients columns of (c, n, m) stacks.

    Later columns are orthogonalised too, so r[:, j] for j >= n_coefficients is Q^T column_j:
    applied to [A b] this is backward stable for least squares (Bjorck 1967). Loops over
    columns, never over the m matrices. Returns q (p, n, m), r (p, c, m) and, per matrix,
    whether every |R_jj| / |a_j| passed SINE_RTOL; failed matrices' factors are garbage.
    """
    work = columns.copy()
    c, m = work.shape[0], work.shape[2]
    p = n_coefficients
    q = work[:p]  # normalised in place below: (p, n, m)
    r = np.zeros((p, c, m))
    ok = np.ones(m, dtype=bool)
    original = np.sqrt(np.einsum("pnm,pnm->pm", columns[:p], columns[:p]))  # (p, m) = |a_j|
    for j in range(p):
        remaining = np.sqrt(np.einsum("nm,nm->m", work[j], work[j]))  # (m,) = |R_jj|
        ok &= remaining > SINE_RTOL * original[j]  # False for NaN and for zero columns
        r[j, j] = remaining
        work[j] /= np.where(ok, remaining, 1.0)
        for later in range(j + 1, c):
            r[j, later] = np.einsum("nm,nm->m", work[j], work[later])
            work[later] -= r[j, later] * work[j]
    return q, r, ok


def solve_upper(upper: FloatArray, rhs: FloatArray) -> FloatArray:
    """upper^-1 rhs by back substitution; upper (p, p, m), rhs (p, m) -> (p, m)."""
    p = upper.shape[0]
    out = np.empty_like(rhs)
    for j in reversed(range(p)):
        entry = rhs[j].copy()
        for i in range(j + 1, p):
            entry -= upper[j, i] * out[i]
        out[j] = entry / upper[j, j]
    return out


def _ridge_rows(columns: FloatArray, n_coefficients: int, rho: float) -> FloatArray:
    """columns (c, k, m) with sqrt(rho) P appended as rows: one per slope; (c, k + p - 1, m)."""
    if rho == 0.0:
        return columns
    c, m = columns.shape[0], columns.shape[2]
    n_slopes = n_coefficients - 1
    extra = np.zeros((c, n_slopes, m))
    extra[np.arange(n_slopes), np.arange(n_slopes)] = np.sqrt(rho)
    return np.concatenate([columns, extra], axis=1)


def centred_design(x: FloatArray, queries: FloatArray, mask: BoolArray) -> FloatArray:
    """Rows [x_i - x_q, 1] of each query's design, zero on padded slots; batch axis last.

    x: (d, k, m); queries: (d, m); mask: (k, m). Returns (d+1, k, m).
    """
    d, k, m = x.shape
    design = np.empty((d + 1, k, m))
    np.subtract(x, queries[:, np.newaxis, :], out=design[:d])
    design[d] = 1.0
    if not mask.all():
        design *= mask
    return design


def check_neighbourhood(
    neighbour_x: npt.ArrayLike, mask: npt.ArrayLike | None, queries: npt.ArrayLike
) -> tuple[FloatArray, BoolArray, FloatArray]:
    """Validated neighbour_x (m, k, d), mask (m, k) and queries (m, d), transposed batch-last.

    Returns x (d, k, m) with padded slots zeroed, mask (k, m) and queries (d, m), all
    contiguous. Every query needs a real neighbour; real neighbours and queries must be finite.
    """
    x = _as_float_array(neighbour_x, "neighbour_x", 3)
    q = _as_float_array(queries, "queries", 2)
    if q.shape != (x.shape[0], x.shape[2]):
        raise ValueError(
            f"queries of shape {q.shape} do not match neighbour_x {x.shape}; pass one "
            f"query per row, shape {(x.shape[0], x.shape[2])}"
        )
    mask_array = _check_mask(mask, x.shape[:2])
    _check_finite(x, mask_array[:, :, np.newaxis], "neighbour_x")
    _check_finite(q, np.True_, "queries")
    x_t = np.empty(x.shape[::-1])  # (d, k, m)
    np.copyto(x_t, x.transpose(2, 1, 0))
    mask_t = np.ascontiguousarray(mask_array.T)  # (k, m)
    if not mask_t.all():
        x_t = np.where(mask_t, x_t, 0.0)
    return x_t, mask_t, np.ascontiguousarray(q.T)


def _ridge_schedule() -> list[float]:
    """0, then RIDGE_START, RIDGE_START * RIDGE_GROWTH, ... up to RIDGE_MAX."""
    n_steps = round(np.log(RIDGE_MAX / RIDGE_START) / np.log(RIDGE_GROWTH))
    return [0.0] + [RIDGE_START * RIDGE_GROWTH**i for i in range(n_steps + 1)]


RIDGE_SCHEDULE = tuple(_ridge_schedule())
"""Algorithm 2's ridges in the order tried: 0, 1e-10, 1e-9, ..., RIDGE_MAX."""


def _weighted_mean(y: FloatArray, w: FloatArray) -> FloatArray:
    """sum(w y) / sum(w) over the neighbour axis 0 of (k, m) arrays; (m,)."""
    return np.einsum("km,km->m", w, y) / w.sum(axis=0)


def _check_lwr_inputs(
    neighbour_x: npt.ArrayLike,
    neighbour_y: npt.ArrayLike,
    queries: npt.ArrayLike,
    weights: npt.ArrayLike,
    mask: npt.ArrayLike | None,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, BoolArray]:
    """Validated, batch-last x (d, k, m), y (k, m), q (d, m), w (k, m) and mask (k, m)."""
    x, mask_t, q = check_neighbourhood(neighbour_x, mask, queries)
    y = _as_float_array(neighbour_y, "neighbour_y", 2)
    if y.shape != x.shape[:0:-1]:
        raise ValueError(
            f"neighbour_y of shape {y.shape} does not match neighbour_x "
            f"{x.shape[::-1]}; pass one output per neighbour, shape {x.shape[:0:-1]}"
        )
    _check_finite(y, mask_t.T, "neighbour_y")
    w = _check_weights(weights, mask_t.T)
    y_t = np.ascontiguousarray(y.T)
    if not mask_t.all():
        y_t = np.where(mask_t, y_t, 0.0)
    return x, y_t, q, w, mask_t


def _check_weights(weights: npt.ArrayLike, mask: BoolArray) -> FloatArray:
    """Weights (m, k) finite and >= 0 on real slots; returned (k, m), 0 on padded slots and
    divided by each query's largest. A query whose real weights are all zero gets 1 on each.
    """
    w = _as_float_array(weights, "weights", 2)
    if w.shape != mask.shape:
        raise ValueError(
            f"weights of shape {w.shape} do not match the neighbours {mask.shape}; pass one "
            f"kernel weight per neighbour"
        )
    _check_finite(w, mask, "weights")
    w_t = np.ascontiguousarray(w.T)  # (k, m)
    mask_t = mask.T
    if not mask_t.all():
        w_t = np.where(mask_t, w_t, 0.0)
    if (w_t < 0).any():
        raise ValueError(f"weights must be >= 0, got minimum {w_t.min()}; use gaussian_kernel")
    top = w_t.max(axis=0)  # (m,)
    if (top > 0).all():
        return w_t / top  # not in place: w_t may be a view of the caller's array
    return np.where(top > 0, w_t / np.where(top > 0, top, 1.0), mask_t).astype(float)


def _check_mask(mask: npt.ArrayLike | None, shape: tuple[int, ...]) -> BoolArray:
    """The (m, k) boolean mask (all True for None); every row needs a True."""
    if mask is None:
        return np.ones(shape, dtype=bool)
    mask_array = np.asarray(mask)
    if mask_array.dtype != np.bool_ or mask_array.shape != shape:
        raise ValueError(
            f"mask must be a boolean array of shape {shape}, got dtype {mask_array.dtype} "
            f"shape {mask_array.shape}; True marks a real neighbour"
        )
    if shape[1] > 0 and mask_array[:, 0].all():
        return mask_array  # the usual case: slot 0 holds the nearest neighbour
    empty = np.flatnonzero(~mask_array.any(axis=1))
    if empty.size:
        raise ValueError(
            f"queries {empty[:10].tolist()} have no real neighbour (mask all False); give them "
            f"the default value instead of asking for a fit (algorithm 7, line 3)"
        )
    return mask_array


def _as_float_array(value: npt.ArrayLike, name: str, ndim: int) -> FloatArray:
    """value as a float array of ndim dimensions, or a ValueError naming it."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} cannot be read as a float array: {error}") from error
    if array.ndim != ndim:
        raise ValueError(f"{name} must have {ndim} dimensions, got shape {array.shape}")
    return array


def _check_finite(array: FloatArray, where: BoolArray | np.bool_, name: str) -> None:
    """ValueError naming the array if any entry selected by where (broadcast) is not finite."""
    if np.isfinite(array.sum()):
        return  # fast path: a finite sum means every entry is finite
    bad = ~np.isfinite(array) & where
    if bad.any():
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(
            f"{name} has a non-finite value {array[index]} at index {index}; pass finite "
            f"numbers (padded slots may hold anything if masked out)"
        )
