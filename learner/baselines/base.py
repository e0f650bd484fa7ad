"""What the section 7.1 baselines share with HEDGER: bounds, scaling, greedy search, saving.

Section 7.1 swaps HEDGER for other approximators "keeping the same action selection mechanism":
every baseline scales (state, action) to [0, 1] by the declared bounds as Hedger.scale does,
answers ``predict`` with HEDGER's Prediction and Source codes (LWR = 0 "knows", DEFAULT = 2
"does not know"), finds greedy actions with learner.action_search (algorithm 9), and does the
same Q-learning backup, ``q_new = q_old + alpha (r + gamma q_next - q_old)``, with
``q_next = 0`` on a terminal step. A subclass supplies ``_lookup`` (scaled queries to a
Prediction), ``_learn`` (move the value at one scaled query to q_new) and the arrays to save;
its frozen parameters dataclass (``params_type``) carries alpha, gamma, default_q and search.
"""

from __future__ import annotations

import json
from abc import ABC, abstractmethod
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any, ClassVar, Self

import numpy as np

from learner.action_search import (
    BatchGreedy,
    GreedyAction,
    SearchParams,
    greedy_at_scaled_state,
    greedy_at_scaled_states,
)
from learner.hedger import Prediction, Update, _bounds, _rows, check_input_weights
from learner.returns import bootstrap_value
from learner.types import FloatArray


def check_learning_params(alpha: float, gamma: float, default_q: float) -> None:
    """The checks HedgerParams makes of the same three fields."""
    if not 0 < alpha <= 1:
        raise ValueError(f"alpha must be in (0, 1], got {alpha}")
    if not 0 <= gamma < 1:
        raise ValueError(f"gamma must be in [0, 1), got {gamma}")
    if not np.isfinite(default_q):
        raise ValueError(f"default_q must be finite, got {default_q}")


class Baseline(ABC):
    """Common machinery of the baselines; not an approximator by itself."""

    params_type: ClassVar[type]  # the subclass's frozen parameters dataclass

    def __init__(
        self,
        state_low: FloatArray,
        state_high: FloatArray,
        action_low: FloatArray,
        action_high: FloatArray,
        params: Any,
    ) -> None:
        self.params = params
        self.state_low, self.state_high = _bounds(state_low, state_high, "state")
        self.action_low, self.action_high = _bounds(action_low, action_high, "action")
        self.low = np.concatenate([self.state_low, self.action_low])
        self.span = np.concatenate([self.state_high, self.action_high]) - self.low
        self.span[self.span == 0] = 1.0  # a fixed dimension scales to 0 everywhere
        self.dims = len(self.low)
        self.ds = len(self.state_low)
        self.scaled_high = np.ones(self.dims)  # an input at its upper bound scales to this
        weights = getattr(params, "input_weights", None)  # only some baselines take them
        if weights is not None:
            self._weigh_inputs(weights)
        self.reward_range: tuple[float, float] | None = None
        self.stored = 0  # updates and add_point calls so far: what __len__ reports
        self.predictions = 0
        self.confident = 0

    # ---- sizes and counters -------------------------------------------------------------
    def __len__(self) -> int:
        return self.stored

    @property
    def confident_share(self) -> float:
        """Share of predictions answered with source LWR ("knows") so far; 0 before any."""
        return self.confident / self.predictions if self.predictions else 0.0

    def reset_counters(self) -> None:
        self.predictions = self.confident = 0

    def observe_reward(self, reward: float) -> None:
        """Widen the observed reward range (kept for the interface; no baseline bounds Q)."""
        reward = float(reward)
        low, high = self.reward_range or (reward, reward)
        self.reward_range = (min(low, reward), max(high, reward))

    # ---- inputs -------------------------------------------------------------------------
    def _weigh_inputs(self, weights: tuple[float, ...]) -> None:
        """Stretch each scaled input by its weight (4.5.2), so that distances count it that
        much more, as HEDGER's input_weights do: an input then scales to [0, weight]."""
        check_input_weights(weights, self.dims)
        self.scaled_high = np.asarray(weights, dtype=float)
        self.span = self.span / self.scaled_high

    def scale(self, states: FloatArray, actions: FloatArray) -> FloatArray:
        """(state, action) rows scaled to [0, 1] per dimension (times its weight, if
        weighed), shape (m, dims); inputs outside the declared bounds are clipped onto them."""
        states = _rows(states, self.ds, "states")
        actions = _rows(actions, len(self.action_low), "actions")
        if len(states) != len(actions):
            raise ValueError(f"{len(states)} states but {len(actions)} actions; pass one each")
        return np.clip((np.hstack([states, actions]) - self.low) / self.span, 0.0, self.scaled_high)

    def _scaled_states(self, states: FloatArray) -> FloatArray:
        """States scaled like the first ds columns of scale, shape (m, ds)."""
        states = _rows(states, self.ds, "states")
        return np.clip(
            (states - self.state_low) / self.span[: self.ds], 0.0, self.scaled_high[: self.ds]
        )

    # ---- prediction ---------------------------------------------------------------------
    def predict(self, states: FloatArray, actions: FloatArray) -> Prediction:
        """Q-values of (state, action) pairs, batched: states (m, ds), actions (m, da)."""
        return self._answer(self.scale(states, actions))

    def _answer(self, queries: FloatArray) -> Prediction:
        """_lookup with the confident-share counters kept."""
        prediction = self._lookup(queries)
        self.predictions += len(queries)
        self.confident += int(np.sum(prediction.source == 0))
        return prediction

    @abstractmethod
    def _lookup(self, queries: FloatArray) -> Prediction:
        """Each subclass's prediction for scaled queries, without the counters."""

    # ---- greedy action (4.8, algorithm 9) -----------------------------------------------
    def greedy(self, state: FloatArray) -> GreedyAction:
        """The action of highest predicted value at one state (HEDGER's search)."""
        return greedy_at_scaled_state(
            lambda queries: self._answer(queries).values,
            self._scaled_states(state)[0],
            self.action_low,
            self.action_high,
            self.span[self.ds :],
            self.params.search,
        )

    def greedy_many(self, states: FloatArray) -> BatchGreedy:
        """Greedy actions at many states: algorithm 9 batched across states for a 1-D
        action, else one state at a time (as Hedger.greedy_many)."""
        states = _rows(states, self.ds, "states")
        return greedy_at_scaled_states(
            lambda queries: self._answer(queries).values,
            self._scaled_states(states),
            self.action_low,
            self.action_high,
            self.span[self.ds :],
            self.params.search,
            one_state=lambda i: self.greedy(states[i]),
        )

    # ---- training -----------------------------------------------------------------------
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
        """One Q-learning backup at (state, action); no bootstrap on a terminal step, and a
        lambda-return with next_return (as Hedger.update)."""
        if not np.isfinite(reward):
            raise ValueError(f"reward must be finite, got {reward}")
        self.observe_reward(float(reward))
        q_next = 0.0 if terminal else float(self.greedy(next_state).value)
        query = self.scale(state, action)[0]
        q_old = float(self._answer(query[None, :]).values[0])
        bootstrap = bootstrap_value(q_next, terminal, next_return, trace_decay)
        target = float(reward) + self.params.gamma * bootstrap
        q_new = q_old + self.params.alpha * (target - q_old)
        self._learn(query, q_old, q_new)
        self.stored += 1
        return Update(q_new, q_old, q_next, target)

    def add_point(self, state: FloatArray, action: FloatArray, value: float) -> None:
        """Make the value at (state, action) the given one (show-and-tell marks)."""
        if not np.isfinite(value):
            raise ValueError(f"value must be finite, got {value}")
        query = self.scale(state, action)[0]
        q_old = float(self._lookup(query[None, :]).values[0])
        self._learn(query, q_old, float(value))
        self.stored += 1

    @abstractmethod
    def _learn(self, query: FloatArray, q_old: float, q_new: float) -> None:
        """Move the stored value at one scaled query from q_old to q_new."""

    # ---- persistence --------------------------------------------------------------------
    @abstractmethod
    def _state_arrays(self) -> dict[str, np.ndarray]:
        """The subclass's learned arrays, by name, for np.savez."""

    @abstractmethod
    def _restore_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        """Put back the arrays _state_arrays saved."""

    def save(self, path: str | Path) -> None:
        """Write the whole approximator to one .npz (no pickle)."""
        meta = {
            "kind": type(self).__name__,
            "params": {**asdict(self.params), "search": asdict(self.params.search)},
            "reward_range": self.reward_range,
            "stored": self.stored,
            "predictions": self.predictions,
            "confident": self.confident,
        }
        bounds = np.stack(
            [
                np.concatenate([self.state_low, self.action_low]),
                np.concatenate([self.state_high, self.action_high]),
            ]
        )
        arrays = {f"state_{name}": value for name, value in self._state_arrays().items()}
        np.savez(
            path,
            meta=np.array(json.dumps(meta)),
            bounds=bounds,
            state_dims=np.array(self.ds),
            **arrays,
        )

    @classmethod
    def load(cls, path: str | Path) -> Self:
        """Read an approximator written by save; it predicts exactly what the saved one did."""
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            if meta.get("kind") != cls.__name__:
                raise ValueError(
                    f"{path} holds a {meta.get('kind')}, not a {cls.__name__}; "
                    f"load it with {meta.get('kind')}.load"
                )
            ds = int(data["state_dims"])
            low, high = data["bounds"]
            arrays = {k[6:]: data[k] for k in data.files if k.startswith("state_")}
        model = cls(low[:ds], high[:ds], low[ds:], high[ds:], _params_from(cls, meta["params"]))
        model._restore_arrays(arrays)
        rr = meta["reward_range"]
        model.reward_range = None if rr is None else (float(rr[0]), float(rr[1]))
        model.stored, model.predictions = meta["stored"], meta["predictions"]
        model.confident = meta["confident"]
        return model


def _params_from(cls: type[Baseline], saved: dict[str, Any]) -> Any:
    """Rebuild a parameters dataclass from its JSON form (lists back to tuples)."""
    params_type = cls.params_type
    values = {}
    for f in fields(params_type):
        if f.name not in saved:  # a field added since the file was written: its default
            continue
        value = saved[f.name]
        if f.name == "search":
            value = SearchParams(**value)
        elif isinstance(value, list):
            value = tuple(value)
        values[f.name] = value
    return params_type(**values)


def check_restored(name: str, array: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """A loaded array, if it has the shape the parameters imply."""
    if array.shape != shape:
        raise ValueError(
            f"saved {name} has shape {array.shape}, the parameters imply {shape}; "
            f"the file is damaged or from another version"
        )
    return array
