"""HEDGER: safe locally weighted Q-value approximation (Smart 2002, section 4.6, algs. 7-8).

Inputs are (state, action) vectors scaled per dimension to [0, 1] by their declared bounds
(section 4.5.2), so distances, bandwidths and the kappa radius are all in those scaled units.
A prediction is "confident" (LWR answers) only when k stored points lie within the kappa
radius, the query is inside their independent variable hull and the value lies inside the
Q-value bounds; otherwise HEDGER "does not know" and answers with the default value or, by
choice, the locally weighted average (algorithm 7, 4.7.1).
"""

from __future__ import annotations

import json
import math
import numbers
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from enum import IntEnum
from pathlib import Path
from typing import NamedTuple

import numpy as np

from learner.action_search import (
    BatchGreedy,
    GreedyAction,
    SearchParams,
    greedy_at_scaled_state,
    greedy_at_scaled_states,
)
from learner.bandwidth import Fallback, select_bandwidth
from learner.hull import inside_hull
from learner.kdtree import KDTree
from learner.local_fit import hull_and_fit_few, hull_and_fit_one
from learner.lwr import lwa_predict, lwr_predict
from learner.neighbour_pool import PooledNeighbours, PooledSearch
from learner.returns import bootstrap_value
from learner.types import BoolArray, FloatArray, IntArray

FEW_QUERIES = 150  # up to this many confident queries, small LAPACK QRs beat the batched
# code (measured: ~25 us a query against the batched code's ~0.7 ms fixed cost)


class Source(IntEnum):
    """Which path answered a prediction."""

    LWR = 0  # confident: the local linear model
    LWA = 1  # unsure, answered by the locally weighted average
    DEFAULT = 2  # unsure, answered by the default Q-value


class Reason(IntEnum):
    """Why a prediction was or was not confident."""

    CONFIDENT = 0
    TOO_FEW_POINTS = 1  # fewer than k stored points within the kappa radius
    OUTSIDE_HULL = 2  # the query is outside the neighbours' independent variable hull
    OUT_OF_BOUNDS = 3  # LWR's value is outside [Q_min, Q_max]


def check_input_weights(weights: tuple[float, ...] | None, inputs: int | None = None) -> None:
    """4.5.2's per-input distance weights: None, or one finite weight > 0 per input (state
    then action); the error names the value and the fix."""
    if weights is None:
        return
    if not all(isinstance(w, numbers.Real) and math.isfinite(w) and w > 0 for w in weights):
        raise ValueError(
            f"input_weights must be finite numbers > 0, got {weights}; pass None for all 1"
        )
    if inputs is not None and len(weights) != inputs:
        raise ValueError(
            f"input_weights has {len(weights)} entries for {inputs} inputs (state then action); "
            "give one per input"
        )


@dataclass(frozen=True)
class HedgerParams:
    """HEDGER's settings; every switch exists for the ablations of chapter 6."""

    k: int = 10  # neighbours per prediction; at least the input dimension + 2 (4.7.1)
    kappa: float = 0.01  # lowest kernel weight used: radius h * sqrt(-ln kappa) (4.7.1)
    bag_size: int = 32  # points per kd-tree leaf before it splits (4.6.2)
    alpha: float = 0.2  # learning rate (7.1: 0.2)
    gamma: float = 0.99  # discount factor (7.1: 0.99)
    default_q: float = 0.0  # the "don't know" value; must lie inside the Q bounds
    bandwidth: float = 0.15  # [scaled units] fixed h when auto_bandwidth is off and before
    # a leaf's first estimate (the dissertation's 1.0 for mountain-car was in raw units)
    bandwidth_range: tuple[float, float] = (0.02, 1.0)  # [scaled units] Brent's search range
    bandwidth_every: int = 100  # re-estimate touched leaves after this many insertions
    use_hull: bool = True  # independent variable hull check (4.6.3)
    use_lwa: bool = True  # unsure predictions answered by LWA instead of default_q
    smoothing: bool = True  # region smoothing of the neighbours (algorithm 8 lines 7-8)
    smoothing_shift: bool = False  # True: smoothing moves each neighbour by kappa_i *
    # (q_new - q_t), the backup's own change weighted by its kernel, so the region keeps its
    # shape (ours; False is algorithm 8 line 8, towards q_new, which pulls a neighbourhood
    # spanning several actions to one value and erases how Q depends on the action)
    shift_stops_at_target: bool = False  # True (with smoothing_shift): no neighbour is
    # shifted past the backup's target r + gamma max Q(s', a') (ours). The shift keeps the
    # differences between forces, so backing up the force taken also lifts the greedy force
    # next to it: at a state that leads to itself (mountain-car just short of the goal) the
    # two climb together to gamma d / (1 - gamma) for a difference d, and the car stops short
    # of the goal for good (docs/results-mountain-car.md, "What the collapse is")
    auto_bandwidth: bool = True  # per-leaf LOOCV bandwidth (4.7.2)
    bandwidth_cv_radius: bool = False  # True: the LOOCV predicts each left-out point as
    # algorithm 7 would, LWR only where all k neighbours lie inside the kappa radius, else
    # the fallback (ours; False fits LWR on all k whatever h, which favours bandwidths too
    # small for the radius to hold k points: see bandwidth.Fallback)
    prefer_confident: bool = False  # True: the greedy search ranks every confident value
    # above every unsure one (ours; False is algorithm 9 as printed, where an unsure LWA or
    # default value can win the max over actions whose values HEDGER knows)
    lwa_ranks_unknown: bool = False  # True (with prefer_confident): at a state where no
    # action's value is confident, the greedy action is the one LWA ranks highest, though its
    # value stays the unsure answer (ours; False takes the first of equal defaults, -1 in
    # the robot worlds, which circles). Acting only: backups still see the default
    unsure_update_from_default: bool = False  # True: a backup at an (s, a) where HEDGER is
    # unsure starts from default_q, as algorithm 7's prediction would, even with use_lwa
    # (ours; False is algorithm 8 with LWA's average as q_t). In a reverse-cache sweep LWA's
    # q_t is the average of the points just stored one step nearer the reward, so each new
    # point keeps 1 - alpha (1 - gamma) of their value instead of gamma: with gamma 0.9
    # the homing values fall 2 % a step where they should fall 10 %. No learner uses it:
    # homing and mountain-car both did worse with it (docs/results-robots.md,
    # docs/results-mountain-car.md)
    reward_bounds: tuple[float, float] | None = None  # declared (r_min, r_max), else observed
    input_weights: tuple[float, ...] | None = None  # distance weight per input after scaling
    # to [0, 1] (4.5.2); None: all 1
    horizon: int | None = None  # most steps in an episode: the n-step bound of 4.6.4
    search: SearchParams = field(default_factory=SearchParams)

    def __post_init__(self) -> None:
        checks = [
            (self.k >= 2, f"k must be >= 2, got {self.k}"),
            (0 < self.kappa < 1, f"kappa must be in (0, 1), got {self.kappa}"),
            (self.bag_size >= 2, f"bag_size must be >= 2, got {self.bag_size}"),
            (0 < self.alpha <= 1, f"alpha must be in (0, 1], got {self.alpha}"),
            (0 <= self.gamma < 1, f"gamma must be in [0, 1), got {self.gamma}"),
            (self.bandwidth > 0, f"bandwidth must be > 0, got {self.bandwidth}"),
            (
                0 < self.bandwidth_range[0] < self.bandwidth_range[1],
                f"bandwidth_range must be 0 < low < high, got {self.bandwidth_range}",
            ),
            (
                self.bandwidth_every >= 1,
                f"bandwidth_every must be >= 1, got {self.bandwidth_every}",
            ),
            (
                self.horizon is None or self.horizon >= 1,
                f"horizon must be >= 1, got {self.horizon}",
            ),
            (
                self.smoothing_shift or not self.shift_stops_at_target,
                "shift_stops_at_target needs smoothing_shift (it limits the shift): turn "
                "smoothing_shift on, or shift_stops_at_target off",
            ),
            (
                self.prefer_confident or not self.lwa_ranks_unknown,
                "lwa_ranks_unknown needs prefer_confident (it tells unsure values apart by "
                "their rank): turn prefer_confident on, or lwa_ranks_unknown off",
            ),
        ]
        for ok, message in checks:
            if not ok:
                raise ValueError(message)
        check_input_weights(self.input_weights)
        if self.reward_bounds is not None and not self.reward_bounds[0] <= self.reward_bounds[1]:
            raise ValueError(f"reward_bounds must be (r_min, r_max), got {self.reward_bounds}")


class Prediction(NamedTuple):
    """Batched predictions, every field shaped (m,)."""

    values: FloatArray
    source: IntArray  # Source codes
    reason: IntArray  # Reason codes


class Neighbourhood(NamedTuple):
    """What one batch of queries found in the store."""

    indices: IntArray  # (m, k) stored point indices, -1 where missing
    weights: FloatArray  # (m, k) kernel weights, 0 where masked
    mask: BoolArray  # (m, k) within the kappa radius
    bandwidth: FloatArray  # (m,)


class OneAnswer(NamedTuple):
    """Algorithm 7's answer at one query, and the neighbourhood a learning step smooths."""

    value: float
    source: Source
    reason: Reason
    indices: IntArray  # (k,) stored point indices, -1 where missing
    weights: FloatArray  # (k,) kernel weights, 0 outside the kappa radius
    mask: BoolArray  # (k,) within the kappa radius
    bandwidth: float


class SearchObjective(NamedTuple):
    """What the greedy search maximises: Q-values, except that with prefer_confident each
    unsure value is lowered by offset, below q_min, where no confident value lies."""

    batched: Callable[[FloatArray], FloatArray]  # values at scaled queries (m, dims)
    single: Callable[[FloatArray], float]  # the value at one scaled query (dims,)
    q_min: float = -np.inf  # maxima below this were lowered...
    offset: float = 0.0  # ...by this much (exact without prefer_confident, within rounding
    # of the offset with it)

    def restore(self, values: FloatArray) -> FloatArray:
        """The Q-values of maxima the search found."""
        return np.where(values < self.q_min, values + self.offset, values)

    def restore_one(self, value: float) -> float:
        """restore() for one maximum, in Python floats (a greedy search is on the step)."""
        return value + self.offset if value < self.q_min else value


class Update(NamedTuple):
    """One training step of algorithm 8."""

    q_new: float  # the value stored with the new point
    q_old: float  # the value the update started from: the prediction at (s_t, a_t)
    q_next: float  # the best next-state value (0 if terminal)
    target: float  # r + gamma q_next, or the lambda-return (bootstrap_value)


class Hedger:
    """The HEDGER Q-value approximator over Box states and actions."""

    def __init__(
        self,
        state_low: FloatArray,
        state_high: FloatArray,
        action_low: FloatArray,
        action_high: FloatArray,
        params: HedgerParams | None = None,
    ) -> None:
        self.params = params or HedgerParams()
        self.state_low, self.state_high = _bounds(state_low, state_high, "state")
        self.action_low, self.action_high = _bounds(action_low, action_high, "action")
        self.low = np.concatenate([self.state_low, self.action_low])
        self.span = np.concatenate([self.state_high, self.action_high]) - self.low
        self.span[self.span == 0] = 1.0  # a fixed dimension adds no distance
        if self.params.input_weights is not None:  # 4.5.2's per-dimension weights w_i
            check_input_weights(self.params.input_weights, len(self.span))
            self.span = self.span / np.asarray(self.params.input_weights, dtype=float)
        self.dims = len(self.low)
        if self.params.k < self.dims + 2:
            raise ValueError(
                f"k = {self.params.k} is too small for {self.dims} inputs; use k >= {self.dims + 2}"
            )
        self.tree = KDTree(self.dims, self.params.bag_size)
        self.values = np.zeros(1024)
        self.leaf_bandwidth: dict[int, float] = {}
        self.reward_range = self.params.reward_bounds
        self.insertions_since_bandwidth = 0
        self.highest_value = -np.inf  # the highest value ever stored
        self.predictions = 0
        self.confident = 0
        self._search = PooledSearch()
        self._kappa_reach = float(np.sqrt(-np.log(self.params.kappa)))  # radius / bandwidth
        self._check_default_inside_bounds()

    # ---- sizes and counters -------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.tree)

    @property
    def n_leaves(self) -> int:
        return self.tree.n_leaves

    @property
    def confident_share(self) -> float:
        """Share of predictions answered by LWR so far (figure 7.5); 0 before any."""
        return self.confident / self.predictions if self.predictions else 0.0

    def reset_counters(self) -> None:
        self.predictions = self.confident = 0

    def stored(self) -> tuple[FloatArray, FloatArray]:
        """The stored points in insertion order, unscaled: (state and action rows (n, dims),
        their values (n,)); copies."""
        points = self.tree.points * self.span + self.low
        return points, self.values[: len(self.tree)].copy()

    # ---- Q-value bounds (4.6.4) ---------------------------------------------------------
    def q_bounds(self) -> tuple[float, float]:
        """(Q_min, Q_max) from the reward range, including the terminal value 0."""
        if self.reward_range is None:
            return 0.0, 0.0
        gamma, n = self.params.gamma, self.params.horizon
        total = 1 / (1 - gamma) if n is None else (1 - gamma ** (n + 1)) / (1 - gamma)
        r_min, r_max = self.reward_range
        return min(r_min, 0.0) * total, max(r_max, 0.0) * total

    def observe_reward(self, reward: float) -> None:
        """Widen the observed reward range (algorithm 8 line 1)."""
        if self.reward_range is None:
            self.reward_range = (reward, reward)
        else:
            self.reward_range = (
                min(self.reward_range[0], reward),
                max(self.reward_range[1], reward),
            )

    def _check_default_inside_bounds(self) -> None:
        q_min, q_max = self.q_bounds()
        if self.params.reward_bounds is not None and not q_min <= self.params.default_q <= q_max:
            raise ValueError(
                f"default_q {self.params.default_q} lies outside the Q bounds [{q_min}, {q_max}] "
                f"implied by reward_bounds; choose a default inside them"
            )

    # ---- inputs -------------------------------------------------------------------------
    def scale(self, states: FloatArray, actions: FloatArray) -> FloatArray:
        """(state, action) rows scaled to [0, 1] per dimension, shape (m, dims)."""
        states = _rows(states, len(self.state_low), "states")
        actions = _rows(actions, len(self.action_low), "actions")
        if len(states) != len(actions):
            raise ValueError(f"{len(states)} states but {len(actions)} actions; pass one each")
        return (np.hstack([states, actions]) - self.low) / self.span

    # ---- prediction (algorithm 7) -------------------------------------------------------
    def predict(self, states: FloatArray, actions: FloatArray) -> Prediction:
        """Q-values of (state, action) pairs, batched: states (m, ds), actions (m, da)."""
        prediction, _ = self._predict_scaled(self.scale(states, actions))
        return prediction

    def _neighbourhood(self, queries: FloatArray) -> Neighbourhood:
        found = self._search.query(self.tree, queries, self.params.k)
        bandwidth = self._bandwidth_for(found.indices[:, 0])
        radius = bandwidth * self._kappa_reach
        mask = (found.indices >= 0) & (found.distances <= radius[:, None])
        # The Gaussian kernel (4.5.1), zero outside the kappa radius.
        weights = np.where(mask, np.exp(-((found.distances / bandwidth[:, None]) ** 2)), 0.0)
        return Neighbourhood(found.indices, weights, mask, bandwidth)

    def _bandwidth_for(self, nearest: IntArray) -> FloatArray:
        """Bandwidth of the leaf owning each query's nearest point (4.7.2)."""
        fixed = np.full(len(nearest), self.params.bandwidth)
        if not self.params.auto_bandwidth or not self.leaf_bandwidth or len(self.tree) == 0:
            return fixed
        has = nearest >= 0
        leaves = self.tree.leaf_of(nearest[has])
        fixed[has] = [self.leaf_bandwidth.get(int(leaf), self.params.bandwidth) for leaf in leaves]
        return fixed

    def _predict_one(
        self, query: FloatArray, use_lwa: bool | None = None
    ) -> tuple[Prediction, Neighbourhood]:
        """_predict_scaled for a single query (d,)."""
        one = self._answer_one(query, use_lwa)
        prediction = Prediction(
            np.array([one.value]), np.array([one.source]), np.array([one.reason])
        )
        near = Neighbourhood(
            one.indices[np.newaxis],
            one.weights[np.newaxis],
            one.mask[np.newaxis],
            np.array([one.bandwidth]),
        )
        return prediction, near

    def _value_one(self, query: FloatArray) -> float:
        """The value at one scaled query (d,): what the greedy search's Brent stage asks."""
        return self._answer_one(query).value

    def _answer_one(self, query: FloatArray, use_lwa: bool | None = None) -> OneAnswer:
        """Algorithm 7 for one query in Python floats, where numpy's per-call cost would
        dominate. use_lwa overrides the parameter of that name (None: as set)."""
        p = self.params
        if use_lwa is None:
            use_lwa = p.use_lwa
        found = self._search.query(self.tree, query[np.newaxis], p.k)
        indices, distances = found.indices[0], found.distances[0]
        bandwidth = self._bandwidth_of(int(indices[0]))
        radius = bandwidth * self._kappa_reach
        mask = distances <= radius  # a missing neighbour's distance is inf: never within
        scaled = distances / bandwidth
        weights = np.exp(-(scaled * scaled)) * mask  # the Gaussian kernel (4.5.1)
        value, source, reason = p.default_q, Source.DEFAULT, Reason.TOO_FEW_POINTS
        # Distances are sorted and unused slots come last: all within iff the last is.
        if indices[-1] >= 0 and float(distances[-1]) <= radius:
            points = found.points if isinstance(found, PooledNeighbours) else None
            inside, fitted = hull_and_fit_one(
                self.tree.points[indices] if points is None else points[0],
                self.values[indices],
                query,
                weights,
                p.use_hull,
            )
            q_min, q_max = self.q_bounds()
            if not inside:
                reason = Reason.OUTSIDE_HULL
            elif not q_min <= fitted <= q_max:
                reason = Reason.OUT_OF_BOUNDS
            else:
                value, source, reason = fitted, Source.LWR, Reason.CONFIDENT
        if source != Source.LWR and use_lwa and mask[0]:
            used = weights[mask]
            value = float(used @ self.values[indices[mask]] / used.sum())
            source = Source.LWA
        self.predictions += 1
        self.confident += source == Source.LWR
        return OneAnswer(value, source, reason, indices, weights, mask, bandwidth)

    def _bandwidth_of(self, nearest: int) -> float:
        """_bandwidth_for one query's nearest point, as a Python float."""
        if nearest < 0 or not self.params.auto_bandwidth or not self.leaf_bandwidth:
            return self.params.bandwidth
        leaf = int(self.tree.leaf_of_point[nearest])
        return self.leaf_bandwidth.get(leaf, self.params.bandwidth)

    def _predict_scaled(
        self, queries: FloatArray, use_lwa: bool | None = None
    ) -> tuple[Prediction, Neighbourhood]:
        """Algorithm 7 at scaled queries; use_lwa overrides the parameter (None: as set)."""
        m, p = len(queries), self.params
        if use_lwa is None:
            use_lwa = p.use_lwa
        if m == 1 and len(self.tree) > 0:
            return self._predict_one(queries[0], use_lwa)
        values = np.full(m, p.default_q)
        # Plain ints: np.full reads an IntEnum several times more slowly.
        source = np.full(m, int(Source.DEFAULT), dtype=np.int64)
        reason = np.full(m, int(Reason.TOO_FEW_POINTS), dtype=np.int64)
        if len(self.tree) == 0:
            self.predictions += m
            empty = np.zeros((m, p.k))
            return Prediction(values, source, reason), Neighbourhood(
                np.full((m, p.k), -1), empty, empty.astype(bool), np.full(m, p.bandwidth)
            )
        near = self._neighbourhood(queries)
        safe_indices = np.maximum(near.indices, 0)
        neighbour_x = self.tree.points[safe_indices]  # (m, k, dims)
        neighbour_y = self.values[safe_indices]  # (m, k)
        enough = near.mask.all(axis=1)
        confident = self._confident_lwr(
            queries, near, neighbour_x, neighbour_y, enough, values, reason
        )
        source[confident] = Source.LWR
        unsure = ~confident & near.mask.any(axis=1)
        if use_lwa and unsure.any():
            values[unsure] = lwa_predict(
                neighbour_y[unsure], near.weights[unsure], near.mask[unsure]
            )
            source[unsure] = Source.LWA
        self.predictions += m
        self.confident += int(confident.sum())
        return Prediction(values, source, reason), near

    def _confident_lwr(self, queries, near, neighbour_x, neighbour_y, enough, values, reason):
        """Fill values and reasons where LWR may answer; returns the confident mask."""
        confident = enough.copy()
        rows = np.flatnonzero(enough)
        if len(rows) == 0:
            return confident
        if len(rows) <= FEW_QUERIES:
            every = len(rows) == len(queries)  # then no copies of the neighbourhoods
            inside, fitted = hull_and_fit_few(
                neighbour_x if every else neighbour_x[rows],
                neighbour_y if every else neighbour_y[rows],
                queries if every else queries[rows],
                near.weights if every else near.weights[rows],
                self.params.use_hull,
            )
            reason[rows[~inside]] = Reason.OUTSIDE_HULL
            confident[rows[~inside]] = False
            return self._accept_in_bounds(rows[inside], fitted[inside], confident, values, reason)
        if self.params.use_hull:
            inside = inside_hull(neighbour_x[rows], near.mask[rows], queries[rows])
            reason[rows[~inside]] = Reason.OUTSIDE_HULL
            confident[rows[~inside]] = False
            rows = rows[inside]
        if len(rows) == 0:
            return confident
        fit = lwr_predict(neighbour_x[rows], neighbour_y[rows], queries[rows], near.weights[rows])
        return self._accept_in_bounds(rows, fit.prediction, confident, values, reason)

    def _accept_in_bounds(self, rows, fitted, confident, values, reason):
        """Algorithm 7 lines 11-12: LWR values outside [Q_min, Q_max] are not trusted."""
        q_min, q_max = self.q_bounds()
        in_bounds = (fitted >= q_min) & (fitted <= q_max)
        reason[rows[~in_bounds]] = Reason.OUT_OF_BOUNDS
        confident[rows[~in_bounds]] = False
        values[rows[in_bounds]] = fitted[in_bounds]
        reason[rows[in_bounds]] = Reason.CONFIDENT
        return confident

    # ---- greedy action (4.8) ------------------------------------------------------------
    def greedy(self, state: FloatArray) -> GreedyAction:
        """The action of highest predicted value at one state, and that value."""
        state = _rows(state, len(self.state_low), "state")[0]
        objective = self._search_objective()
        found = self._greedy_searching(state, objective)
        if self._knows_nothing(found.value, objective):
            found = found._replace(action=self._lwa_ranked_action(state))
        return found._replace(value=objective.restore_one(found.value))

    def _knows_nothing(self, best: float, objective: SearchObjective) -> bool:
        """Whether lwa_ranks_unknown applies: the search's best value, every confident one
        ranking above every unsure one, is itself unsure."""
        return self.params.lwa_ranks_unknown and best < objective.q_min and len(self.tree) > 0

    def _lwa_ranked_action(self, state: FloatArray) -> FloatArray:
        """The greedy action at one state with LWA answering the unsure values."""
        return self._greedy_searching(state, self._search_objective(use_lwa=True)).action

    def _greedy_searching(self, state: FloatArray, objective: SearchObjective) -> GreedyAction:
        """Algorithm 9 at one state over the search objective's values (not restored)."""
        ds = len(self.state_low)
        with self._search.session():  # Brent's single queries stay near each other
            return greedy_at_scaled_state(
                objective.batched,
                (state - self.state_low) / self.span[:ds],
                self.action_low,
                self.action_high,
                self.span[ds:],
                self.params.search,
                answer_one=objective.single if len(self.tree) else None,
            )

    def greedy_many(self, states: FloatArray) -> BatchGreedy:
        """Greedy actions at many states at once (one-dimensional actions: algorithm 9 with
        every stage batched across the states; otherwise one state at a time)."""
        states = _rows(states, len(self.state_low), "states")
        ds = len(self.state_low)
        objective = self._search_objective()
        found = greedy_at_scaled_states(
            objective.batched,
            (states - self.state_low) / self.span[:ds],
            self.action_low,
            self.action_high,
            self.span[ds:],
            self.params.search,
            one_state=lambda i: self._greedy_searching(states[i], objective),
        )
        unknown = [i for i, v in enumerate(found.values) if self._knows_nothing(v, objective)]
        if unknown:
            actions = found.actions.copy()
            for i in unknown:
                actions[i] = self._lwa_ranked_action(states[i])
            found = found._replace(actions=actions)
        return found._replace(values=objective.restore(found.values))

    def _answer(self, scaled_queries: FloatArray) -> FloatArray:
        """Values at scaled queries; the searches only propose finite in-bound actions."""
        return self._predict_scaled(scaled_queries)[0].values

    def _search_objective(self, use_lwa: bool | None = None) -> SearchObjective:
        """What the greedy search maximises: the values themselves, or with
        prefer_confident every unsure value lowered below every confident one. use_lwa
        overrides the parameter of that name (None: as set)."""
        if not self.params.prefer_confident:
            return SearchObjective(self._answer, self._value_one)
        q_min, q_max = self.q_bounds()
        # Confident values lie in [q_min, q_max]; an unsure one is the default (inside the
        # bounds) or an average of stored values, none above highest_value: lowered by this
        # much, every unsure value falls below q_min, which is how restore() tells them.
        offset = (q_max - q_min) + 1.0 + max(0.0, self.highest_value - q_max)

        def batched(scaled_queries: FloatArray) -> FloatArray:
            found = self._predict_scaled(scaled_queries, use_lwa)[0]
            return np.where(found.source == Source.LWR, found.values, found.values - offset)

        def single(query: FloatArray) -> float:
            one = self._answer_one(query, use_lwa)
            return one.value if one.source == Source.LWR else one.value - offset

        return SearchObjective(batched, single, q_min, offset)

    # ---- training (algorithm 8) ---------------------------------------------------------
    def update(
        self,
        state: FloatArray,
        action: FloatArray,
        reward: float,
        next_state: FloatArray,
        terminal: bool,
        next_return: float | None = None,
        trace_decay: float = 0.0,
    ) -> Update:
        """One Q-learning backup: store (s, a) with q_new and smooth its neighbours. With
        next_return (the successor's target) the target is a lambda-return (bootstrap_value)."""
        if not np.isfinite(reward):
            raise ValueError(f"reward must be finite, got {reward}")
        self.observe_reward(float(reward))
        query = self.scale(state, action)
        # s' and s are near: the search's pool serves both, and its first tree call also
        # fetches (s, a)'s neighbours, which the pool's centres alone seldom prove exact.
        with self._search.session(prefetch=query):
            q_next = 0.0 if terminal else self.greedy(next_state).value
            prediction, near = self._predict_scaled(query)
        q_old = float(prediction.values[0])
        if self.params.unsure_update_from_default and prediction.source[0] != Source.LWR:
            q_old = self.params.default_q
        bootstrap = bootstrap_value(q_next, terminal, next_return, trace_decay)
        target = reward + self.params.gamma * bootstrap
        q_new = q_old + self.params.alpha * (target - q_old)
        if self.params.smoothing:
            self._smooth(near, q_new, q_old, target)
        self._insert(query[0], q_new)
        return Update(q_new, q_old, q_next, target)

    def add_point(self, state: FloatArray, action: FloatArray, value: float) -> None:
        """Store a point with a given value (show-and-tell marks, loaded experience)."""
        if not np.isfinite(value):
            raise ValueError(f"value must be finite, got {value}")
        self._insert(self.scale(state, action)[0], float(value))

    def add_points(self, points: FloatArray, values: FloatArray) -> None:
        """Store unscaled (state, action) rows, shape (n, dims), with their values, shape (n,),
        in order: the inverse of ``stored()``."""
        rows, given = np.asarray(points, dtype=float), np.asarray(values, dtype=float)
        if rows.ndim != 2 or rows.shape[1] != self.dims or given.shape != (len(rows),):
            raise ValueError(
                f"points of shape {rows.shape} and values of shape {given.shape} do not fit "
                f"{self.dims} inputs; pass (n, {self.dims}) rows and n values"
            )
        states = len(self.state_low)
        for row, value in zip(rows, given, strict=True):
            self.add_point(row[:states], row[states:], float(value))

    def _smooth(self, near: Neighbourhood, q_new: float, q_old: float, target: float) -> None:
        """Algorithm 8 lines 7-8: q_i += alpha * kappa_i * (q_new - q_i), own LWR weights;
        with ``smoothing_shift``, q_i += kappa_i * (q_new - q_old) instead, and with
        ``shift_stops_at_target`` never past the target from where q_i was."""
        used = near.mask[0]
        indices = near.indices[0][used]
        if self.params.smoothing_shift:
            old = self.values[indices]
            shifted = old + near.weights[0][used] * (q_new - q_old)
            if self.params.shift_stops_at_target:
                shifted = np.clip(shifted, np.minimum(old, target), np.maximum(old, target))
            self.values[indices] = shifted
            if len(shifted):  # a shift can carry a value past every value stored so far
                self.highest_value = max(self.highest_value, float(shifted.max()))
            return
        step = self.params.alpha * near.weights[0][used]
        self.values[indices] += step * (q_new - self.values[indices])

    def _insert(self, scaled_point: FloatArray, value: float) -> None:
        index = self.tree.insert(scaled_point)
        if index >= len(self.values):
            self.values = np.concatenate([self.values, np.zeros(len(self.values))])
        self.values[index] = value
        # Smoothing towards q_new never carries a value past this; a shift updates it itself.
        self.highest_value = max(self.highest_value, value)
        self.insertions_since_bandwidth += 1
        if (
            self.params.auto_bandwidth
            and self.insertions_since_bandwidth >= self.params.bandwidth_every
        ):
            self.refresh_bandwidths()

    # ---- automatic bandwidth (4.7.2) ----------------------------------------------------
    def refresh_bandwidths(self) -> int:
        """Re-estimate the bandwidth of every leaf touched since the last estimate; returns
        how many leaves were estimated."""
        self.insertions_since_bandwidth = 0
        for leaf in self.tree.retired_leaves():  # split leaves: their points moved on
            self.leaf_bandwidth.pop(int(leaf), None)
        estimated = 0
        touched = self.tree.touched_leaves()
        if len(self.tree) <= self.params.k:
            return 0  # no point has k others to be predicted from yet
        for leaf in touched:
            members = np.asarray(self.tree.leaf_points(leaf))
            self.leaf_bandwidth[int(leaf)] = self._leaf_bandwidth(members)
            estimated += 1
        return estimated

    def _leaf_bandwidth(self, members: IntArray) -> float:
        """LOOCV bandwidth for one leaf's points, predicted from their neighbourhoods."""
        points = self.tree.points
        around = self.tree.query(points[members], self.params.k + 1).indices
        pool = np.unique(np.concatenate([members, around[around >= 0]]))
        evaluate = np.isin(pool, members)
        return select_bandwidth(
            points[pool],
            self.values[pool],
            self.params.k,
            self.params.bandwidth_range,
            evaluate=evaluate,
            fallback=self._cv_fallback(),
        )

    def _cv_fallback(self) -> Fallback | None:
        """How the bandwidth's cross-validation predicts (bandwidth_cv_radius)."""
        if not self.params.bandwidth_cv_radius:
            return None
        return Fallback(self.params.kappa, self.params.use_lwa, self.params.default_q)

    # ---- persistence --------------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        """Write the whole approximator to one .npz (no pickle)."""
        arrays = {f"tree_{name}": value for name, value in self.tree.to_arrays().items()}
        leaves = np.array(sorted(self.leaf_bandwidth), dtype=np.int64)
        meta = {
            "params": {**asdict(self.params), "search": asdict(self.params.search)},
            "reward_range": self.reward_range,
            "insertions_since_bandwidth": self.insertions_since_bandwidth,
            "highest_value": self.highest_value if len(self.tree) else None,
            "predictions": self.predictions,
            "confident": self.confident,
        }
        np.savez(
            path,
            meta=np.array(json.dumps(meta)),
            values=self.values[: len(self.tree)],
            bounds=np.stack(
                [
                    np.concatenate([self.state_low, self.action_low]),
                    np.concatenate([self.state_high, self.action_high]),
                ]
            ),
            state_dims=np.array(len(self.state_low)),
            leaf_ids=leaves,
            leaf_bandwidths=np.array([self.leaf_bandwidth[int(i)] for i in leaves]),
            **arrays,
        )

    @classmethod
    def load(cls, path: str | Path) -> Hedger:
        """Read an approximator written by save; it predicts exactly what the saved one did."""
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            params_dict = meta["params"]
            params_dict["search"] = SearchParams(**params_dict["search"])
            # A file saved before a later switch existed lacks it: HedgerParams' default
            # (off) then applies, which is how such a file's HEDGER ran.
            for key in ("bandwidth_range", "reward_bounds", "input_weights"):
                if params_dict[key] is not None:
                    params_dict[key] = tuple(params_dict[key])
            ds = int(data["state_dims"])
            low, high = data["bounds"]
            hedger = cls(low[:ds], high[:ds], low[ds:], high[ds:], HedgerParams(**params_dict))
            tree_arrays = {k[5:]: data[k] for k in data.files if k.startswith("tree_")}
            hedger.tree = KDTree.from_arrays(tree_arrays)
            values = data["values"]
            hedger.values = np.zeros(max(1024, 2 * len(values)))
            hedger.values[: len(values)] = values
            hedger.leaf_bandwidth = dict(
                zip(data["leaf_ids"].tolist(), data["leaf_bandwidths"].tolist(), strict=True)
            )
        rr = meta["reward_range"]
        hedger.reward_range = None if rr is None else tuple(rr)
        hedger.insertions_since_bandwidth = meta["insertions_since_bandwidth"]
        highest = meta.get("highest_value", float(values.max()) if len(values) else None)
        hedger.highest_value = -np.inf if highest is None else highest
        hedger.predictions, hedger.confident = meta["predictions"], meta["confident"]
        return hedger


def _bounds(low: FloatArray, high: FloatArray, name: str) -> tuple[FloatArray, FloatArray]:
    low = np.atleast_1d(np.asarray(low, dtype=float))
    high = np.atleast_1d(np.asarray(high, dtype=float))
    if low.shape != high.shape or low.ndim != 1:
        raise ValueError(f"{name} bounds must be two equal-length vectors, got {low} and {high}")
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(low <= high)):
        raise ValueError(f"{name} bounds must be finite with low <= high, got {low} and {high}")
    return low, high


def _rows(values: FloatArray, width: int, name: str) -> FloatArray:
    """Values as a finite (m, width) float array, a single vector becoming one row."""
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be numbers, got {values!r}") from error
    if array.ndim <= 1:
        array = array.reshape(1, -1)
    if array.ndim != 2 or array.shape[1] != width:
        raise ValueError(f"{name} must have {width} columns, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite, got {array.tolist()}")
    return array
