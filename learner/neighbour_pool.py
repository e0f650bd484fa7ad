"""Exact k-nearest answers from a pool of stored points during one greedy search (Smart
2002, 4.7.4 and 4.8: every value the search asks for is a neighbourhood query near the last).

A greedy search at one state asks for some 25 values along one line of the input space. The
first batch (the initial samples) asks the kd-tree for K = POOL_FACTOR times k neighbours of
each sample, which become centres. A later query q is answered from the K points of its
nearest centre c when that is provably exact: every other point lies at least ``reach`` (c's
K-th distance) from c, hence at least ``reach - |q - c|`` from q, so if q's k-th nearest
candidate is strictly closer, the candidates hold q's true k nearest. Queries it cannot
answer go to the tree and become centres themselves.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import NamedTuple

import numpy as np

from learner.kdtree import KDTree, Neighbours
from learner.types import FloatArray, IntArray

POOL_FACTOR = 4
"""A centre's pool share: this many times k nearest points (measured: 3-6 answer alike at
1e4-1e5 points; fewer re-centre often, more make every pooled answer cost more)."""

BOUND_SLACK = 1e-9
"""Relative margin on the triangle-inequality bound, whose terms are rounded separately."""


class PooledNeighbours(NamedTuple):
    """Neighbours as the tree gives them, with their points (m, k, d) from the pool."""

    indices: IntArray
    distances: FloatArray
    points: FloatArray


class NeighbourPool:
    """The K nearest stored points of each of a growing set of centres."""

    def __init__(self, tree: KDTree, size: int) -> None:
        self.tree = tree
        self.size = size
        self.centres = np.zeros((0, tree.dims))
        self.reach = np.zeros(0)
        self.members = np.zeros((0, size), dtype=np.int64)  # per centre, ascending indices
        self.member_points: list[FloatArray] = []  # per centre, its members' points (K, d)

    def add_centres(self, queries: FloatArray) -> Neighbours:
        """Ask the tree for the K nearest of each query and pool them; returns the answer.

        Only complete answers (the store holds more than K points) become centres."""
        found = self.tree.query(queries, self.size)
        complete = (found.indices >= 0).all(axis=1)
        self.centres = np.vstack([self.centres, queries[complete]])
        self.reach = np.concatenate([self.reach, found.distances[complete, -1]])
        # Sorted by index, a stable sort by distance breaks ties by insertion order.
        members = np.sort(found.indices[complete], axis=1)
        self.members = np.vstack([self.members, members])
        self.member_points.extend(self.tree.points[members])
        return found

    def query_one(self, query: FloatArray, k: int) -> Neighbours | None:
        """``query`` for a single query (d,), in a third of the numpy calls; None unless
        provably exact."""
        offsets = self.centres - query
        gaps = np.add.reduce(offsets * offsets, axis=1)
        centre = int(gaps.argmin())
        candidates = self.members[centre]
        # The tree's own formula, (p - q)^2 summed left to right, so distances are equal.
        differences = self.member_points[centre] - query
        differences *= differences
        distances = np.sqrt(np.add.reduce(differences, axis=1))
        order = distances.argsort(kind="stable")[:k]
        nearest = distances[order]
        bound = float(self.reach[centre]) - float(gaps[centre]) ** 0.5 * (1 + BOUND_SLACK)
        if not float(nearest[-1]) * (1 + BOUND_SLACK) < bound:
            return None
        return PooledNeighbours(
            candidates[order][None, :], nearest[None, :], self.member_points[centre][order][None]
        )


class PooledSearch:
    """The k-nearest search of an approximator: inside ``session()`` (one greedy search)
    queries are answered from a NeighbourPool, re-centred where it cannot be exact; outside a
    session, and for stores too small to pool, the tree answers."""

    def __init__(self) -> None:
        self.depth = 0  # sessions open; they nest (a learning step's greedy search)
        self.pool: NeighbourPool | None = None
        self.prefetch: FloatArray | None = None  # queries the session will ask later

    @property
    def active(self) -> bool:
        return self.depth > 0

    @contextmanager
    def session(self, prefetch: FloatArray | None = None) -> Iterator[None]:
        """Pool the queries made inside the block; the store must not change inside it.

        ``prefetch``: queries (p, d) the block will ask later (a learning step's own (s, a),
        asked after the greedy search at s'). The pool's first tree call makes them centres
        too, so each is answered from the pool at distance 0 instead of re-centring in a tree
        call of its own."""
        self.depth += 1
        if prefetch is not None and self.pool is None:
            self.prefetch = prefetch
        try:
            yield
        finally:
            self.depth -= 1
            if self.depth == 0:
                self.pool, self.prefetch = None, None

    def query(self, tree: KDTree, queries: FloatArray, k: int) -> Neighbours:
        size = POOL_FACTOR * k
        if not self.active or len(tree) <= size:
            return tree.query(queries, k)
        if self.pool is None or len(self.pool.centres) == 0:
            self.pool = NeighbourPool(tree, size)
            return _first(self._centres_with_prefetch(queries), k)
        if len(queries) == 1:
            return self._one(queries, k)
        # A few queries at a time inside a search (bisection midpoints): one by one.
        rows = [self._one(queries[i : i + 1], k) for i in range(len(queries))]
        return Neighbours(
            np.vstack([row.indices for row in rows]), np.vstack([row.distances for row in rows])
        )

    def _centres_with_prefetch(self, queries: FloatArray) -> Neighbours:
        """add_centres for the queries and the session's prefetch in one tree call; returns
        the queries' answer."""
        prefetch, self.prefetch = self.prefetch, None
        if prefetch is None:
            return self.pool.add_centres(queries)
        found = self.pool.add_centres(np.vstack([queries, prefetch]))
        return Neighbours(found.indices[: len(queries)], found.distances[: len(queries)])

    def _one(self, query: FloatArray, k: int) -> Neighbours | PooledNeighbours:
        """One query (1, d) from the pool if provably exact, else from the tree (re-centring)."""
        found = self.pool.query_one(query[0], k)
        return found if found is not None else _first(self.pool.add_centres(query), k)


def _first(found: Neighbours, k: int) -> Neighbours:
    """The k nearest of a longer exact answer: its first k columns, ties already ordered."""
    indices: IntArray = found.indices[:, :k].copy()
    return Neighbours(indices, found.distances[:, :k].copy())
