"""Independent variable hull (Smart 2002, section 4.6.3)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from learner.lwr import centred_design, check_neighbourhood, ridge_qr
from learner.types import BoolArray, FloatArray

LEVERAGE_RTOL = 1e-9
"""Relative slack on the test x^T (X^T X)^-1 x <= max v_ii.

A query sitting exactly on the neighbour of largest leverage meets the bound with equality;
without the slack round-off would reject it half the time.
"""


class HullResult(NamedTuple):
    """The elliptic hull test at m queries."""

    inside: BoolArray  # (m,) leverage <= max_leverage (False where X^T X could not be factored)
    leverage: FloatArray  # (m,) x_q^T (X^T X)^-1 x_q; inf where X^T X could not be factored
    max_leverage: FloatArray  # (m,) max_i v_ii over the real neighbours (hat matrix diagonal)
    ridge: FloatArray  # (m,) algorithm 2's ridge added to X^T X: 0 if none, inf if none worked


def independent_variable_hull(
    neighbour_x: npt.ArrayLike, mask: npt.ArrayLike | None, queries: npt.ArrayLike
) -> HullResult:
    """Cook's hyper-elliptic hull of each query's real neighbours, and whether the query is in.

    neighbour_x: (m, k, d); mask: (m, k) bool, True for a real neighbour (None: all real);
    queries: (m, d). X has rows [x_i - x_q, 1]: the intercept column makes the test the same
    wherever the origin is, so centring on the query changes nothing, and the query itself
    becomes x = (0, ..., 0, 1), whose leverage is the last diagonal entry of (X^T X)^-1.

    Where X^T X is singular (fewer than d+1 neighbours, or all of them on a line or plane, as
    one demonstrated trajectory with collinear actions gives), algorithm 2's ridge is added to
    the slope entries, as in lwr_predict. The hull then becomes a thin ellipsoid around the
    neighbours' affine span: queries in the span between the neighbours are accepted, queries
    off it by more than about sqrt(ridge * max_leverage) are not. The hull is unweighted: the
    kernel plays no part in it.
    """
    x, mask_t, q = check_neighbourhood(neighbour_x, mask, queries)
    design = centred_design(x, q, mask_t)  # (d+1, k, m); padded rows are zero
    factor = ridge_qr(design, x.shape[0] + 1)  # X^T X + rho P = R^T R, X = Q R (data rows)
    # v_ii = |R^-T X_i|^2 = |Q_i|^2, and x_q^T (R^T R)^-1 x_q = |R^-T e_last|^2 = 1 / R_last^2.
    hat_diagonal = np.einsum("ikm,ikm->km", factor.q, factor.q)  # (k, m); 0 on padded rows
    max_leverage = hat_diagonal.max(axis=0)  # (m,)
    leverage = np.where(factor.factored, 1.0 / factor.r[-1, -1] ** 2, np.inf)
    inside = leverage <= max_leverage * (1.0 + LEVERAGE_RTOL)
    return HullResult(inside, leverage, max_leverage, factor.ridge)


def inside_hull(
    neighbour_x: npt.ArrayLike, mask: npt.ArrayLike | None, queries: npt.ArrayLike
) -> BoolArray:
    """Whether each query lies in the independent variable hull of its neighbours; (m,) bool.

    Same arguments as independent_variable_hull, which also returns the leverages and ridge.
    """
    return independent_variable_hull(neighbour_x, mask, queries).inside
