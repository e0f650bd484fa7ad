"""Tabular Q-learning on a bucketed state-action grid (Smart 2002, section 7.1, footnote 1).

Every state variable and every action variable is cut into equal buckets over its declared
bounds (the footnote's 100 each: 10^4 states by 100 actions for mountain-car). Bucket j of a
variable scaled to [0, 1] holds [j/n, (j+1)/n); the upper bound itself belongs to the last
bucket. A cell never updated holds default_q and answers with source DEFAULT ("does not
know"); a visited cell answers with source LWR ("knows"). The greedy action is the centre of
the best action bucket, ties going to the lowest bucket.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from learner.action_search import BatchGreedy, GreedyAction, SearchParams
from learner.baselines.base import Baseline, check_learning_params, check_restored
from learner.hedger import Prediction, Reason, Source
from learner.types import FloatArray, IntArray

MAX_CELLS = 50_000_000  # 400 MB of float64 Q-values: beyond this ask for fewer buckets


@dataclass(frozen=True)
class TabularParams:
    """The table's resolution and Q-learning's rates."""

    state_buckets: int = 100  # buckets per state variable (7.1 footnote: 100)
    action_buckets: int = 100  # buckets per action variable (7.1 footnote: 100)
    alpha: float = 0.2  # learning rate
    gamma: float = 0.99  # discount factor
    default_q: float = 0.0  # the value of a cell never updated
    search: SearchParams = field(default_factory=SearchParams)  # unused: greedy is exact

    def __post_init__(self) -> None:
        for name in ("state_buckets", "action_buckets"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        check_learning_params(self.alpha, self.gamma, self.default_q)


def bucket_of(scaled: FloatArray, n: int) -> IntArray:
    """Bucket indices of values scaled to [0, 1]: floor(x n), the upper bound in bucket n - 1."""
    return np.minimum(np.floor(scaled * n).astype(np.int64), n - 1)


class TabularQ(Baseline):
    """A Q table over bucketed (state, action), with HEDGER's interface."""

    params_type = TabularParams

    def __init__(
        self,
        state_low: FloatArray,
        state_high: FloatArray,
        action_low: FloatArray,
        action_high: FloatArray,
        params: TabularParams | None = None,
    ) -> None:
        super().__init__(state_low, state_high, action_low, action_high, params or TabularParams())
        p = self.params
        self.da = self.dims - self.ds
        self.shape = (p.state_buckets,) * self.ds + (p.action_buckets,) * self.da
        cells = int(np.prod(self.shape, dtype=np.float64))
        if cells > MAX_CELLS:
            raise ValueError(
                f"a table of shape {self.shape} has {cells} cells, more than {MAX_CELLS}; "
                f"use fewer state_buckets or action_buckets"
            )
        self.n_states = p.state_buckets**self.ds
        self.n_actions = p.action_buckets**self.da
        # Q[state cell, action cell]: the grid flattened to two axes, C order.
        self.q = np.full((self.n_states, self.n_actions), p.default_q)
        self.visited = np.zeros((self.n_states, self.n_actions), dtype=bool)
        self.action_centres = self._action_centres()  # (n_actions, da)

    def _action_centres(self) -> FloatArray:
        """Each action cell's centre in action units, in flattened cell order."""
        n = self.params.action_buckets
        centre_scaled = (np.arange(n) + 0.5) / n
        axes = [
            self.action_low[i] + centre_scaled * (self.action_high[i] - self.action_low[i])
            for i in range(self.da)
        ]
        grid = np.meshgrid(*axes, indexing="ij")
        return np.stack([g.reshape(-1) for g in grid], axis=1)

    @property
    def visited_cells(self) -> int:
        return int(self.visited.sum())

    # ---- cells --------------------------------------------------------------------------
    def _state_cells(self, scaled_states: FloatArray) -> IntArray:
        """Flattened state cell of each scaled state row, shape (m,)."""
        buckets = bucket_of(scaled_states, self.params.state_buckets)  # (m, ds)
        return np.ravel_multi_index(tuple(buckets.T), self.shape[: self.ds])

    def state_cells(self, states: FloatArray) -> IntArray:
        """Flattened state cell of each state row (m, ds) in state units, shape (m,)."""
        return self._state_cells(self._scaled_states(states))

    def _action_cells(self, scaled_actions: FloatArray) -> IntArray:
        buckets = bucket_of(scaled_actions, self.params.action_buckets)  # (m, da)
        return np.ravel_multi_index(tuple(buckets.T), self.shape[self.ds :])

    def _cells(self, queries: FloatArray) -> tuple[IntArray, IntArray]:
        return self._state_cells(queries[:, : self.ds]), self._action_cells(queries[:, self.ds :])

    # ---- prediction and greedy ----------------------------------------------------------
    def _lookup(self, queries: FloatArray) -> Prediction:
        s, a = self._cells(queries)
        known = self.visited[s, a]
        source = np.where(known, Source.LWR, Source.DEFAULT).astype(np.int64)
        reason = np.where(known, Reason.CONFIDENT, Reason.TOO_FEW_POINTS).astype(np.int64)
        return Prediction(self.q[s, a].copy(), source, reason)

    def greedy(self, state: FloatArray) -> GreedyAction:
        """The centre of the best action bucket at one state and its value (exact max)."""
        found = self.greedy_many(state)
        return GreedyAction(found.actions[0], float(found.values[0]), self.n_actions)

    def greedy_many(self, states: FloatArray) -> BatchGreedy:
        """Exact greedy actions: the best action bucket of each state's row of the table."""
        cells = self.state_cells(states)
        rows = self.q[cells]  # (m, n_actions)
        best = np.argmax(rows, axis=1)  # ties: the lowest action bucket
        return BatchGreedy(self.action_centres[best].copy(), rows[np.arange(len(cells)), best], 1)

    # ---- training -----------------------------------------------------------------------
    def _learn(self, query: FloatArray, q_old: float, q_new: float) -> None:
        """Q[s, a] <- q_new: the table cell is the whole stored value."""
        s, a = self._cells(query[None, :])
        self.q[s[0], a[0]] = q_new
        self.visited[s[0], a[0]] = True

    # ---- persistence --------------------------------------------------------------------
    def _state_arrays(self) -> dict[str, np.ndarray]:
        return {"q": self.q, "visited": self.visited}

    def _restore_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        shape = self.q.shape
        self.q = check_restored("q", arrays["q"], shape).astype(float)
        self.visited = check_restored("visited", arrays["visited"], shape).astype(bool)
