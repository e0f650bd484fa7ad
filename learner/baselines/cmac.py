"""CMAC tile coding over (state, action) (Albus 1975; Smart 2002, section 7.1, figs 7.1-7.2).

The scaled input [0, 1]^d is covered by n_tilings grids of `tiles` tiles per dimension, each
grid shifted by a different fraction of a tile. Tiling t is displaced along dimension i by
(t u_i / n_tilings) mod 1 tiles, u = (1, 3, 5, ...) the odd numbers coprime with n_tilings:
the asymmetric displacements Sutton and Barto (2018, section 9.5.4) recommend over shifting
every dimension alike (coprime, so every dimension gets n_tilings distinct shifts; with 10
tilings u = (1, 3, 7) rather than 5, which would give only two). A shifted grid needs tiles + 1
cells per dimension to cover [0, 1], so the weights are dense, (n_tilings, (tiles + 1)^d). As in
the table, the upper bound belongs to the last tile of an unshifted grid.

The value is the sum of the active tiles' weights (one per tiling) and a backup moves each
active weight by alpha / n_tilings * (target - q), so the value at the trained input moves by
exactly alpha (target - q): the same q_new as HEDGER's backup. Weights start at
default_q / n_tilings. A prediction "knows" (source LWR) when at least one of its active tiles
has been updated, else it answers default_q with source DEFAULT.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from learner.action_search import SearchParams
from learner.baselines.base import Baseline, check_learning_params, check_restored
from learner.hedger import Prediction, Reason, Source
from learner.types import FloatArray, IntArray

MAX_WEIGHTS = 20_000_000  # 160 MB of float64 weights: beyond this ask for fewer tiles
BELOW_ONE = float(np.nextafter(1.0, 0.0))  # the scaled upper bound, kept inside the grid


@dataclass(frozen=True)
class CmacParams:
    """Tile coding layout and Q-learning's rates."""

    n_tilings: int = 10  # offset grids (ours: the dissertation does not give its layout)
    tiles: int = 10  # tiles per dimension per tiling across the declared bounds (ours)
    alpha: float = 0.2  # learning rate of the value at the trained input (7.1: 0.2)
    gamma: float = 0.99  # discount factor (7.1: 0.99)
    default_q: float = 0.0  # the value before any training
    search: SearchParams = field(default_factory=SearchParams)  # greedy search (4.8)

    def __post_init__(self) -> None:
        for name in ("n_tilings", "tiles"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        check_learning_params(self.alpha, self.gamma, self.default_q)


def displacement_vector(n_tilings: int, dims: int) -> IntArray:
    """The first dims odd numbers coprime with n_tilings, shape (dims,)."""
    odd = (u for u in itertools.count(1, 2) if math.gcd(u, n_tilings) == 1)
    return np.array([next(odd) for _ in range(dims)], dtype=np.int64)


def tiling_offsets(n_tilings: int, dims: int) -> FloatArray:
    """Displacement of each tiling along each dimension in tiles, in [0, 1), (n_tilings, dims)."""
    t = np.arange(n_tilings)[:, None]
    u = displacement_vector(n_tilings, dims)[None, :]
    return (t * u % n_tilings) / n_tilings


class Cmac(Baseline):
    """A dense CMAC over (state, action), with HEDGER's interface."""

    params_type = CmacParams

    def __init__(
        self,
        state_low: FloatArray,
        state_high: FloatArray,
        action_low: FloatArray,
        action_high: FloatArray,
        params: CmacParams | None = None,
    ) -> None:
        super().__init__(state_low, state_high, action_low, action_high, params or CmacParams())
        p = self.params
        self.cells_per_dim = p.tiles + 1
        self.tiles_per_tiling = self.cells_per_dim**self.dims
        if p.n_tilings * self.tiles_per_tiling > MAX_WEIGHTS:
            raise ValueError(
                f"{p.n_tilings} tilings of {self.cells_per_dim}^{self.dims} tiles need "
                f"{p.n_tilings * self.tiles_per_tiling} weights, more than {MAX_WEIGHTS}; "
                f"use fewer tiles or tilings"
            )
        self.offsets = tiling_offsets(p.n_tilings, self.dims)
        self.weights = np.full((p.n_tilings, self.tiles_per_tiling), p.default_q / p.n_tilings)
        self.touched = np.zeros((p.n_tilings, self.tiles_per_tiling), dtype=bool)
        # Flattening strides of a tile's per-dimension coordinates, C order.
        self.strides = self.cells_per_dim ** np.arange(self.dims - 1, -1, -1)

    def active_tiles(self, queries: FloatArray) -> IntArray:
        """The active tile of every tiling for each scaled query, shape (m, n_tilings)."""
        x = np.minimum(queries, BELOW_ONE)[:, None, :]  # (m, 1, dims)
        coords = np.floor(x * self.params.tiles + self.offsets[None, :, :])  # (m, T, dims)
        return coords.astype(np.int64) @ self.strides  # (m, T)

    def _lookup(self, queries: FloatArray) -> Prediction:
        tiles = self.active_tiles(queries)  # (m, T)
        tilings = np.arange(self.params.n_tilings)[None, :]
        values = self.weights[tilings, tiles].sum(axis=1)
        known = self.touched[tilings, tiles].any(axis=1)
        values = np.where(known, values, self.params.default_q)
        source = np.where(known, Source.LWR, Source.DEFAULT).astype(np.int64)
        reason = np.where(known, Reason.CONFIDENT, Reason.TOO_FEW_POINTS).astype(np.int64)
        return Prediction(values, source, reason)

    def _learn(self, query: FloatArray, q_old: float, q_new: float) -> None:
        """Gradient step on the active tiles: their sum moves from q_old to q_new."""
        tiles = self.active_tiles(query[None, :])[0]
        tilings = np.arange(self.params.n_tilings)
        self.weights[tilings, tiles] += (q_new - q_old) / self.params.n_tilings
        self.touched[tilings, tiles] = True

    # ---- persistence --------------------------------------------------------------------
    def _state_arrays(self) -> dict[str, np.ndarray]:
        return {"weights": self.weights, "touched": self.touched}

    def _restore_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        shape = self.weights.shape
        self.weights = check_restored("weights", arrays["weights"], shape).astype(float)
        self.touched = check_restored("touched", arrays["touched"], shape).astype(bool)
