"""Locally weighted averaging, Gordon's averager (Smart 2002, sections 4.3 and 7.1, fig. 7.3).

HEDGER without its local linear models: the same store (every backup a new point in the
kd-tree over inputs scaled to [0, 1], each stretched by its distance weight if given, as
HEDGER's input_weights), the same Gaussian kernel exp(-(d / h)^2) and kappa
radius h sqrt(-ln kappa) (SEED-NOTES), the same backup and region smoothing (algorithm 8), but
the prediction is always the kernel-weighted average of the k nearest stored values inside
the radius, which is what makes it a safe averager. It is written out rather than as a
subclass of Hedger: the shared part is small and HEDGER's prediction path is mostly the LWR,
hull and bounds machinery this baseline removes. The bandwidth is fixed (no section 4.7.2
estimate) and no Q-value bounds apply, since an average never leaves the range of its data.
A query with no stored point inside the radius answers default_q with source DEFAULT; any
other query "knows" and answers with source LWR.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from learner.action_search import GreedyAction, SearchParams
from learner.baselines.base import Baseline, check_learning_params
from learner.hedger import Prediction, Reason, Source, check_input_weights
from learner.kdtree import KDTree
from learner.neighbour_pool import PooledSearch
from learner.types import BoolArray, FloatArray, IntArray


@dataclass(frozen=True)
class LwaParams:
    """The averager's neighbourhood and Q-learning's rates."""

    k: int = 10  # most neighbours averaged per prediction (as HEDGER's k)
    kappa: float = 0.01  # lowest kernel weight used: radius h sqrt(-ln kappa) (4.7.1)
    bandwidth: float = 0.15  # [scaled units] fixed h (HEDGER's fixed default)
    bag_size: int = 32  # points per kd-tree leaf before it splits (4.6.2)
    alpha: float = 0.2  # learning rate (7.1: 0.2)
    gamma: float = 0.99  # discount factor (7.1: 0.99)
    default_q: float = 0.0  # the value where no stored point is inside the radius
    smoothing: bool = True  # region smoothing of the neighbours (algorithm 8 lines 7-8)
    input_weights: tuple[float, ...] | None = None  # distance weight per input after scaling
    # to [0, 1] (4.5.2), as HedgerParams'; None: all 1
    search: SearchParams = field(default_factory=SearchParams)  # greedy search (4.8)

    def __post_init__(self) -> None:
        if not isinstance(self.k, int) or self.k < 1:
            raise ValueError(f"k must be an integer >= 1, got {self.k!r}")
        if not 0 < self.kappa < 1:
            raise ValueError(f"kappa must be in (0, 1), got {self.kappa}")
        if not (np.isfinite(self.bandwidth) and self.bandwidth > 0):
            raise ValueError(f"bandwidth must be > 0 (scaled units), got {self.bandwidth}")
        if not isinstance(self.bag_size, int) or self.bag_size < 2:
            raise ValueError(f"bag_size must be an integer >= 2, got {self.bag_size!r}")
        check_learning_params(self.alpha, self.gamma, self.default_q)
        check_input_weights(self.input_weights)

    @property
    def radius(self) -> float:
        """[scaled units] distance beyond which a kernel weight falls below kappa."""
        return self.bandwidth * float(np.sqrt(-np.log(self.kappa)))


class Neighbourhood(NamedTuple):
    """The stored points that count for each query."""

    indices: IntArray  # (m, k) stored point indices, -1 where missing
    weights: FloatArray  # (m, k) kernel weights, 0 outside the radius
    mask: BoolArray  # (m, k) inside the kappa radius


class LocallyWeightedAverage(Baseline):
    """Gordon's averager over stored (state, action) points, with HEDGER's interface."""

    params_type = LwaParams

    def __init__(
        self,
        state_low: FloatArray,
        state_high: FloatArray,
        action_low: FloatArray,
        action_high: FloatArray,
        params: LwaParams | None = None,
    ) -> None:
        super().__init__(state_low, state_high, action_low, action_high, params or LwaParams())
        self.tree = KDTree(self.dims, self.params.bag_size)
        self.values = np.zeros(1024)  # values[i] belongs to the tree's point i
        self._search = PooledSearch()

    def greedy(self, state: FloatArray) -> GreedyAction:
        """As Baseline.greedy, with Brent's single queries answered from a pool of nearby
        points, as HEDGER does (exact: the pool re-centres when it cannot be sure)."""
        with self._search.session():
            return super().greedy(state)

    def neighbourhood(self, queries: FloatArray) -> Neighbourhood:
        """The k nearest stored points of each scaled query and their kernel weights."""
        p = self.params
        found = self._search.query(self.tree, queries, p.k)
        mask = (found.indices >= 0) & (found.distances <= p.radius)
        weights = np.where(mask, np.exp(-((found.distances / p.bandwidth) ** 2)), 0.0)
        return Neighbourhood(found.indices, weights, mask)

    def _lookup(self, queries: FloatArray) -> Prediction:
        m = len(queries)
        values = np.full(m, self.params.default_q)
        known = np.zeros(m, dtype=bool)
        if len(self.tree):
            near = self.neighbourhood(queries)
            known = near.mask.any(axis=1)
            stored = self.values[np.maximum(near.indices, 0)]  # (m, k); masked rows weigh 0
            total = near.weights.sum(axis=1)
            averaged = (near.weights * stored).sum(axis=1) / np.where(known, total, 1.0)
            values = np.where(known, averaged, values)
        source = np.where(known, Source.LWR, Source.DEFAULT).astype(np.int64)
        reason = np.where(known, Reason.CONFIDENT, Reason.TOO_FEW_POINTS).astype(np.int64)
        return Prediction(values, source, reason)

    # ---- training (algorithm 8 without the LWR) -----------------------------------------
    def _learn(self, query: FloatArray, q_old: float, q_new: float) -> None:
        """Smooth the neighbours towards q_new, then store the query with q_new."""
        if self.params.smoothing and len(self.tree):
            near = self.neighbourhood(query[None, :])
            used = near.mask[0]
            indices = near.indices[0][used]
            step = self.params.alpha * near.weights[0][used]
            self.values[indices] += step * (q_new - self.values[indices])
        self._insert(query, q_new)

    def add_point(self, state: FloatArray, action: FloatArray, value: float) -> None:
        """Store a point with a given value, no smoothing (as Hedger.add_point)."""
        if not np.isfinite(value):
            raise ValueError(f"value must be finite, got {value}")
        self._insert(self.scale(state, action)[0], float(value))
        self.stored += 1

    def _insert(self, scaled_point: FloatArray, value: float) -> None:
        index = self.tree.insert(scaled_point)
        if index >= len(self.values):
            self.values = np.concatenate([self.values, np.zeros(len(self.values))])
        self.values[index] = value

    # ---- persistence --------------------------------------------------------------------
    def _state_arrays(self) -> dict[str, np.ndarray]:
        tree = {f"tree_{name}": value for name, value in self.tree.to_arrays().items()}
        return {"values": self.values[: len(self.tree)], **tree}

    def _restore_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        self.tree = KDTree.from_arrays(
            {k[5:]: v for k, v in arrays.items() if k.startswith("tree_")}
        )
        values = np.asarray(arrays["values"], dtype=float)
        if len(values) != len(self.tree):
            raise ValueError(
                f"saved values hold {len(values)} entries for {len(self.tree)} points; "
                f"the file is damaged"
            )
        self.values = np.zeros(max(1024, 2 * len(values)))
        self.values[: len(values)] = values
