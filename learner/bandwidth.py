"""Bandwidth selection by leave-one-out cross-validation and Brent (Smart 2002, section 4.7.2)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
from scipy.optimize import minimize_scalar

from learner.lwr import gaussian_kernel, lwa_predict, lwr_predict
from learner.types import FloatArray, IntArray

DEFAULT_BOUNDS = (0.01, 2.0)
"""Bandwidth search range [h_min, h_max] in scaled input units (every input in [0, 1])."""

DEFAULT_XATOL = 0.05
"""Brent's tolerance on log h: the bandwidth is found to within about 5 %."""

DEFAULT_K = 10
"""LWR set size k (algorithm 7); use the approximator's own k."""


@dataclass(frozen=True)
class BandwidthParams:
    """How select_bandwidth searches. Bandwidths are in SCALED input units: every input
    dimension is first mapped to [0, 1] by its declared bounds (SEED-NOTES, section 4.5.2), so
    one bandwidth serves all dimensions and h = 2 already weights a whole unit cube evenly.
    """

    bounds: tuple[float, float] = DEFAULT_BOUNDS  # (h_min, h_max), 0 < h_min < h_max, scaled
    xatol: float = DEFAULT_XATOL  # absolute tolerance on ln h for Brent's method, > 0
    k: int = DEFAULT_K  # neighbours per leave-one-out prediction, >= 1

    def __post_init__(self) -> None:
        _check_bounds(self.bounds)
        _check_xatol(self.xatol)
        if not (isinstance(self.k, int | np.integer) and self.k >= 1):
            raise ValueError(f"k must be an integer >= 1, got {self.k!r}")


class LOONeighbours(NamedTuple):
    """Each evaluated point's k nearest other points, fixed across candidate bandwidths."""

    neighbour_x: FloatArray  # (n_eval, k, d)
    neighbour_y: FloatArray  # (n_eval, k)
    queries: FloatArray  # (n_eval, d) the left-out points
    targets: FloatArray  # (n_eval,) their outputs
    excess_distance: FloatArray  # (n_eval, k) sqrt(d_i^2 - d_nearest^2), see _lwr_at
    distance: FloatArray  # (n_eval, k) d_i, for the kappa radius


@dataclass(frozen=True)
class Fallback:
    """How the predictions being cross-validated answer where LWR may not (4.7.1).

    With a kappa, a left-out point is predicted as algorithm 7 with 4.7.1's radius
    h sqrt(-ln kappa) predicts a query: by LWR only if all k neighbours lie inside the radius,
    else by the weighted average of those inside (use_lwa) or the default value. So a
    bandwidth too small for the data's spacing pays for the answers it leaves to the fallback,
    instead of being scored by LWR fits that HEDGER would never make.
    """

    kappa: float  # lowest kernel weight of a neighbour, in (0, 1)
    use_lwa: bool = True  # False: the default value answers
    default: float = 0.0

    def __post_init__(self) -> None:
        if not 0 < self.kappa < 1:
            raise ValueError(f"kappa must be in (0, 1), got {self.kappa}")
        if not math.isfinite(self.default):
            raise ValueError(f"the default value must be finite, got {self.default}")


def loocv_error(
    x: npt.ArrayLike,
    y: npt.ArrayLike,
    bandwidth: float,
    k: int,
    evaluate: npt.ArrayLike | None = None,
    fallback: Fallback | None = None,
) -> float:
    """Mean squared leave-one-out error of LWR (algorithm 2) with bandwidth h.

    x: (n, d) inputs in scaled units; y: (n,) outputs. Each point is predicted from its k
    nearest other points (brute force, vectorised: n is a kd-tree leaf plus its surroundings).
    evaluate: the points whose errors are averaged (indices or an (n,) bool mask; None: all),
    e.g. one leaf's points, while their neighbours come from all of x. fallback: predict as
    algorithm 7 with the kappa radius does (None: LWR on all k neighbours, whatever h).
    """
    _check_bandwidth(bandwidth)
    return _mean_squared_error(loo_neighbours(x, y, k, evaluate), bandwidth, fallback)


def select_bandwidth(
    x: npt.ArrayLike,
    y: npt.ArrayLike,
    k: int = DEFAULT_K,
    bounds: tuple[float, float] = DEFAULT_BOUNDS,
    *,
    xatol: float = DEFAULT_XATOL,
    evaluate: npt.ArrayLike | None = None,
    fallback: Fallback | None = None,
) -> float:
    """The bandwidth in bounds minimising loocv_error, by Brent's method over ln h.

    Uses scipy.optimize.minimize_scalar(method="bounded") (Brent's golden-section and parabolic
    search) on ln h, since the error curve (figure 4.12) is closer to a parabola in ln h and
    scale-free steps suit a range spanning two decades; typically ~10-20 LOOCV runs. Like any
    local search it finds a local minimum if the curve has several. Arguments as for
    loocv_error; call it per kd-tree leaf with that leaf's points (evaluate) and their
    neighbours (the rest of x).
    """
    low, high = _check_bounds(bounds)
    _check_xatol(xatol)
    neighbours = loo_neighbours(x, y, k, evaluate)
    result = minimize_scalar(
        lambda log_h: _mean_squared_error(neighbours, math.exp(log_h), fallback),
        bounds=(math.log(low), math.log(high)),
        method="bounded",
        options={"xatol": xatol},
    )
    return float(math.exp(result.x))


def loo_neighbours(
    x: npt.ArrayLike, y: npt.ArrayLike, k: int, evaluate: npt.ArrayLike | None = None
) -> LOONeighbours:
    """The k nearest other points of each evaluated point, by brute force over all of x."""
    points, values = _check_data(x, y)
    n = points.shape[0]
    if not (isinstance(k, int | np.integer) and 1 <= k <= n - 1):
        raise ValueError(f"k must be an integer in [1, n - 1] = [1, {n - 1}], got {k!r}")
    rows = _evaluated_rows(evaluate, n)  # (n_eval,)
    squared = ((points[rows, np.newaxis, :] - points[np.newaxis, :, :]) ** 2).sum(axis=2)
    squared[np.arange(rows.size), rows] = np.inf  # leave each point out of its own fit
    nearest = np.argpartition(squared, k - 1, axis=1)[:, :k]  # (n_eval, k), unordered
    chosen = np.take_along_axis(squared, nearest, axis=1)  # (n_eval, k)
    excess = np.sqrt(chosen - chosen.min(axis=1, keepdims=True))
    return LOONeighbours(
        points[nearest], values[nearest], points[rows], values[rows], excess, np.sqrt(chosen)
    )


def _mean_squared_error(
    neighbours: LOONeighbours, bandwidth: float, fallback: Fallback | None = None
) -> float:
    """Mean squared error of the leave-one-out predictions at this bandwidth."""
    if fallback is None:
        prediction = _lwr_at(neighbours, bandwidth, slice(None))
    else:
        prediction = _predict_with_radius(neighbours, bandwidth, fallback)
    return float(np.mean((prediction - neighbours.targets) ** 2))


def _lwr_at(neighbours: LOONeighbours, bandwidth: float, rows: slice | IntArray) -> FloatArray:
    """LWR predictions of the chosen rows' left-out points.

    Weighted by exp(-(d_i^2 - d_1^2) / h^2) = k_i / k_1: LWR does not change when all of a
    query's weights are scaled together, and these never all underflow, however small h is.
    """
    return lwr_predict(
        neighbours.neighbour_x[rows],
        neighbours.neighbour_y[rows],
        neighbours.queries[rows],
        gaussian_kernel(neighbours.excess_distance[rows], bandwidth),
    ).prediction


def _predict_with_radius(
    neighbours: LOONeighbours, bandwidth: float, fallback: Fallback
) -> FloatArray:
    """Algorithm 7's answers with 4.7.1's radius (hull aside): LWR where all k neighbours lie
    inside it, else the fallback's."""
    weights = gaussian_kernel(neighbours.distance, bandwidth)
    inside = weights >= fallback.kappa
    prediction = np.full(len(neighbours.targets), fallback.default)
    if fallback.use_lwa:
        some = inside.any(axis=1)
        prediction[some] = lwa_predict(neighbours.neighbour_y[some], weights[some], inside[some])
    enough = np.flatnonzero(inside.all(axis=1))
    if enough.size:
        prediction[enough] = _lwr_at(neighbours, bandwidth, enough)
    return prediction


def _evaluated_rows(evaluate: npt.ArrayLike | None, n: int) -> IntArray:
    """Indices of the points to evaluate, from None, indices or an (n,) bool mask."""
    if evaluate is None:
        return np.arange(n)
    chosen = np.asarray(evaluate)
    if chosen.dtype == np.bool_:
        if chosen.shape != (n,):
            raise ValueError(f"evaluate mask must have shape ({n},), got {chosen.shape}")
        chosen = np.flatnonzero(chosen)
    if chosen.ndim != 1 or chosen.size == 0 or not np.issubdtype(chosen.dtype, np.integer):
        raise ValueError(f"evaluate must be a non-empty index list or bool mask, got {evaluate!r}")
    if chosen.min() < -n or chosen.max() >= n:
        raise ValueError(f"evaluate indices must lie in [0, {n}), got {chosen.tolist()}")
    return (chosen % n).astype(np.int64)


def _check_data(x: npt.ArrayLike, y: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """x (n, d) and y (n,) as finite float arrays, or a ValueError naming the bad one."""
    points = np.asarray(x, dtype=float)
    values = np.asarray(y, dtype=float)
    if points.ndim != 2 or values.shape != points.shape[:1]:
        raise ValueError(
            f"x must be (n, d) and y (n,), got shapes {points.shape} and {values.shape}"
        )
    for name, array in (("x", points), ("y", values)):
        if not np.isfinite(array).all():
            raise ValueError(f"{name} holds non-finite values; remove or repair those points")
    return points, values


def _check_bounds(bounds: tuple[float, float]) -> tuple[float, float]:
    """(h_min, h_max) with 0 < h_min < h_max, both finite."""
    try:
        low, high = (float(b) for b in bounds)
    except (TypeError, ValueError) as error:
        raise ValueError(f"bounds must be two numbers (h_min, h_max), got {bounds!r}") from error
    if not (0 < low < high < math.inf):
        raise ValueError(f"bounds must satisfy 0 < h_min < h_max < inf, got {bounds!r}")
    return low, high


def _check_xatol(xatol: float) -> None:
    """A positive, finite tolerance on ln h."""
    if not (isinstance(xatol, int | float) and 0 < xatol < math.inf):
        raise ValueError(f"xatol must be a positive tolerance on ln h, e.g. 0.05, got {xatol!r}")


def _check_bandwidth(bandwidth: float) -> None:
    """A positive, finite bandwidth."""
    if not (isinstance(bandwidth, int | float | np.floating) and 0 < bandwidth < math.inf):
        raise ValueError(f"bandwidth must be a positive number, got {bandwidth!r}")
