"""Exact k-nearest answers from a pool of stored points during one greedy search (Smart
2002, 4.7.4 and 4.8: every value the search asks for is a neighbourhood query near the last).

A greedy search at one state asks for some 25 values along one line of the input space. The
first batch (the initial samples) asks the kd-tree for K = POOL_FACTOR times k neighbours of
each sample, which become centres. A later query q is answered from the K points of its
nearest centre c when that is provably exact: every other point lies at least ``reach`` (c's
K-th distance) from c, hence at least ``reach - |q - c|`` from q, so if q's k-th nearest
candidate is strictly closer, the candidates hold q's true k nearest. A query between two
centres (a bisection midpoint, a Brent step inside the bracket) that neither proves alone is
tried against both pools together, with the sharper bound of Stewart's theorem. Queries it
cannot answer go to the tree and become centres themselves.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import NamedTuple

import numpy as np

from learner.kdtree import KDTree, Neighbours
from learner.types import FloatArray, IntArray

POOL_FACTOR = 3
"""A centre's pool share: this many times k nearest points (measured with the two-centre
bound: 3 took 2-5 % more learning steps a second than 4 at 1e5 points and the same at 1e4;
fewer re-centre often, more make every pooled answer cost more)."""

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
        self.member_points = np.zeros((0, size, tree.dims))  # per centre, its members' points

    def add_centres(self, queries: FloatArray) -> Neighbours:
        """Ask the tree for the K nearest of each query and pool them; returns the answer.

        Only complete answers (the store holds more than K points) become centres."""
        found = self.tree.query(queries, self.size)
        complete = (found.indices >= 0).all(axis=1)
        centres, reach = queries[complete], found.distances[complete, -1]
        # Sorted by index, a stable sort by distance breaks ties by insertion order.
        members = np.sort(found.indices[complete], axis=1)
        points = self.tree.points[members]
        if len(self.centres):
            centres = np.concatenate([self.centres, centres])
            reach = np.concatenate([self.reach, reach])
            members = np.concatenate([self.members, members])
            points = np.concatenate([self.member_points, points])
        self.centres, self.reach, self.members, self.member_points = centres, reach, members, points
        return found

    def query_one(self, query: FloatArray, k: int) -> Neighbours | None:
        """``query`` for a single query (d,), in a third of the numpy calls; None unless
        provably exact."""
        offsets = self.centres - query
        gaps = np.add.reduce(offsets * offsets, axis=1)
        centre = int(gaps.argmin())
        bound = float(self.reach[centre]) - float(gaps[centre]) ** 0.5 * (1 + BOUND_SLACK)
        found = _nearest_if_within(
            self.members[centre], self.member_points[centre], query, k, bound
        )
        if found is None and len(self.centres) > 1:
            gaps[centre] = np.inf
            found = self._query_between(query, k, centre, int(gaps.argmin()))
        return found

    def _query_between(
        self, query: FloatArray, k: int, first: int, second: int
    ) -> PooledNeighbours | None:
        """query_one from the union of two centres' pools.

        A point in neither pool lies at least r1 from c1 and r2 from c2. Let f be the point
        of the segment c1-c2 nearest the query, f = (1 - t) c1 + t c2. By Stewart's theorem
        |p - f|^2 = (1 - t) |p - c1|^2 + t |p - c2|^2 - t (1 - t) |c2 - c1|^2, so such a
        point lies at least sqrt((1 - t) r1^2 + t r2^2 - t (1 - t) |c2 - c1|^2) - |q - f|
        from q: midway between two centres 0.1 apart with reaches 0.1, 0.087 where either
        centre alone proves only 0.05."""
        c1, c2 = self.centres[first], self.centres[second]
        r1, r2 = float(self.reach[first]), float(self.reach[second])
        axis = c2 - c1
        length2 = float(axis @ axis)
        if length2 == 0.0:
            return None
        t = min(1.0, max(0.0, float((query - c1) @ axis) / length2))
        off_foot = query - (c1 + t * axis)
        off = float(off_foot @ off_foot) ** 0.5
        spread = (1 - t) * r1 * r1 + t * r2 * r2 - t * (1 - t) * length2
        # Each term is rounded on its own: take the slack from their sizes, not the result.
        spread -= BOUND_SLACK * (r1 * r1 + r2 * r2 + length2)
        if spread <= 0.0:
            return None
        bound = spread**0.5 * (1 - BOUND_SLACK) - off * (1 + BOUND_SLACK)
        if bound <= 0.0:
            return None
        candidates = np.union1d(self.members[first], self.members[second])
        return _nearest_if_within(candidates, self.tree.points[candidates], query, k, bound)


def _nearest_if_within(
    candidates: IntArray, points: FloatArray, query: FloatArray, k: int, bound: float
) -> PooledNeighbours | None:
    """The k nearest of candidates (ascending indices, their points (K, d)) to the query, or
    None unless the k-th is strictly closer than ``bound``, within which no point outside
    the candidates lies."""
    if bound <= 0.0:  # the query lies beyond the pool's reach: nothing can be proved
        return None
    # The tree's own formula, (p - q)^2 summed left to right, so distances are equal.
    differences = points - query
    differences *= differences
    distances = np.sqrt(np.add.reduce(differences, axis=1))
    order = distances.argsort(kind="stable")[:k]  # stable on ascending indices: ties by age
    nearest = distances[order]
    if not float(nearest[-1]) * (1 + BOUND_SLACK) < bound:
        return None
    return PooledNeighbours(candidates[order][None, :], nearest[None, :], points[order][None])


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
