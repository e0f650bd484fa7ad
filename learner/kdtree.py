"""Incremental kd-tree with leaf bags (Smart 2002, section 4.6.2, algorithms 4-6)."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

FloatArray = npt.NDArray[np.float64]
IndexArray = npt.NDArray[np.int64]

INITIAL_CAPACITY = 1024
"""Point rows allocated before the store first doubles."""

MAX_ABS_COORDINATE = 1e100
"""Largest accepted |coordinate|; keeps every squared distance finite (scale dimensions first)."""

REL_SLACK = 1e-9
"""Relative margin wherever a bound computed one way guards distances computed another way:
cKDTree's own rounding, and the incremental cell bounds of algorithm 6's walk."""

ABS_SLACK = 1e-150
"""Absolute margin so that radius 0 still admits exact duplicates; its square is a normal float."""

TIE_MARGIN = 1
"""Neighbours asked of the snapshot beyond k, to see whether a point ties with the k-th."""

TIE_GROWTH = 4
"""Factor by which rows whose k-th place may be tied ask the snapshot for more neighbours."""

MAX_TAIL = 512
"""Most points left outside the snapshot; every query compares against each tail point."""

REBUILD_COST_PER_NLOGN = 1.0
"""Price of a snapshot rebuild per n log2 n, in tail (query, point) comparisons (measured:
building 1e5 points takes ~18 ms, a tail comparison ~10 ns)."""

REBUILD_FIXED_COST = 8192.0
"""Fixed price of building a cKDTree, in tail comparisons."""

TAIL_CALL_COST = 2048.0
"""Fixed rent of merging a tail into one query call (~20 us of numpy calls), in comparisons."""

SNAPSHOT_LEAFSIZE = 32
"""cKDTree leaf size; 32 answered fastest at 1e5 points in 3-D and 5-D."""

PARALLEL_MIN_QUERIES = 256
"""Batches at least this large use every core; smaller ones do not repay starting threads."""

SEQUENTIAL_SUM_MAX_DIMS = 7
"""Up to this many dimensions numpy sums a row of squares left to right, so summing columns
in order reproduces np.linalg.norm bit for bit; beyond it numpy sums pairwise and so do we."""

SMALL_GATHER = 256
"""Distances to at most this many points use one reduction (fewer numpy calls); larger sets sum
column by column (faster per point). Both add left to right, so the results are identical."""

SMALL_CHECK = 16
"""Arrays of at most this many values are checked for finiteness in plain Python."""

TAIL_BLOCK_PAIRS = 1 << 16
"""(query, tail point) distances computed per block, bounding scratch memory (0.5 MB)."""

DENSE_TAIL_PAIRS = 1 << 13
"""Up to this many (query, tail point) pairs the tail is merged densely: every tail point
joins every affected row's sort, in a handful of numpy calls (a greedy search's dozen
queries against a tail of hundreds), instead of gathering the hits first."""

_NO_POINT = np.iinfo(np.int64).max
"""Index of an unused slot while sorting: it follows every real index."""

_NO_BAG = np.empty(0, dtype=np.int64)
"""Bag of an internal node: its points live in the leaves below."""

_ARRAY_OVERHEAD = 112
"""Approximate bytes of a numpy array object apart from its data."""

_LIST_ENTRY = 8 + 28
"""Approximate bytes per Python list entry: the slot and a boxed int or float."""

_CKDTREE_NODE = 72
"""Bytes per cKDTree node (nine 8-byte fields)."""

_SAVED_KEYS = (
    "dims",
    "bag_size",
    "points",
    "leaf_of_point",
    "first_child",
    "split_dim",
    "split_value",
    "touched",
    "retired",
    "snapshot_size",
    "tail_work",
)


@dataclass(frozen=True)
class KDTreeConfig:
    """Shape of an incremental kd-tree (section 4.6.2)."""

    dims: int  # coordinates per stored point, >= 1
    bag_size: int = 32  # points a leaf holds before it splits (algorithm 4, line 3), >= 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "dims", _check_int("dims", self.dims, 1))
        object.__setattr__(self, "bag_size", _check_int("bag_size", self.bag_size, 1))


class Neighbours(NamedTuple):
    """Nearest stored points per query: nearest first, equal distances by insertion order."""

    indices: IndexArray  # insertion indices, shape (m, k); -1 marks an unused slot
    distances: FloatArray  # Euclidean distances, shape (m, k); inf marks an unused slot


class KDTree:
    """Incremental kd-tree whose leaves hold bags of points, with exact k-nearest search.

    Structure follows section 4.6.2. `insert` walks to the owning leaf and adds the point to its
    bag (algorithm 4); a bag of more than `bag_size` points splits at the mean of its widest
    dimension (algorithm 5), except that a bag of identical points grows instead. Leaf ids are
    node ids: a leaf keeps its id until it splits, when its points move to two new leaves and the
    old id is retired for good. `touched_leaves` and `retired_leaves` tell a per-leaf cache (the
    bandwidths of section 4.7.2) what to refresh and what to drop.

    `query` is exact. It asks a scipy.spatial.cKDTree snapshot of the first `snapshot_size`
    points for k + 1 neighbours (the extra one shows whether a point not offered could tie the
    k-th; rows where one might ask again for more), recomputes their distances itself, and
    compares each query with every newer point directly: this tail plays section 4.7.4's
    temporary tree. The snapshot is rebuilt by ski rental, once the tail comparisons paid
    since the last rebuild reach the estimated price of a rebuild (or the tail passes
    MAX_TAIL points), so rebuilds cost about what the tail does and together they stay
    within twice the best rebuild schedule in hindsight. A single query takes a leaner route
    through the same steps. Every path computes final distances with the same arithmetic from
    the stored coordinates, so they equal np.linalg.norm(points - q, axis=1) bit for bit, and
    ties (at the k-th place too) go to the earliest-inserted point. `query_tree` is
    algorithm 6 with its k-nearest extension on the bag tree itself, one query at a time in
    Python: the slow reference the fast path must agree with.

    Example (timing, not a test):
        >>> import time
        >>> rng = np.random.default_rng(0)
        >>> tree = KDTree(3)
        >>> for p in rng.random((100_000, 3)):
        ...     _ = tree.insert(p)
        >>> q = rng.random((2000, 3))
        >>> start = time.perf_counter(); _ = tree.query(q, k=10)
        >>> rate = 2000 / (time.perf_counter() - start)  # queries per second
    """

    def __init__(self, dims: int, bag_size: int = 32) -> None:
        self.config = KDTreeConfig(dims, bag_size)
        self._dims = self.config.dims
        self._bag_size = self.config.bag_size
        self._n = 0
        # Zero-filled, so that gathers of an unused row (masked afterwards) read harmless values.
        self._points = np.zeros((INITIAL_CAPACITY, self._dims))
        self._leaf_of_point = np.zeros(INITIAL_CAPACITY, dtype=np.int64)
        # Nodes, by id. A leaf has first_child -1; an internal node's children are first_child
        # (points with x[split_dim] < split_value) and first_child + 1 (the rest).
        self._first_child: list[int] = []
        self._split_dim: list[int] = []
        self._split_value: list[float] = []
        self._count: list[int] = []  # points in a leaf's bag; 0 for internal nodes
        self._bags: list[IndexArray] = []  # a leaf's point indices, insertion order
        self._n_leaves = 0
        self._touched: set[int] = set()
        self._retired: set[int] = set()
        self._snapshot: cKDTree | None = None
        self._snapshot_size = 0
        self._tail_work = 0.0
        self._new_leaf(np.empty(0, dtype=np.int64))
        self._touched.clear()  # the empty root holds nothing a cache could want

    # ----- storage -----------------------------------------------------------------------

    def __len__(self) -> int:
        return self._n

    @property
    def points(self) -> FloatArray:
        """Stored points in insertion order, shape (n, dims); a read-only view."""
        view = self._points[: self._n]
        view.flags.writeable = False
        return view

    @property
    def leaf_of_point(self) -> IndexArray:
        """Leaf id owning each point, shape (n,); a read-only view."""
        view = self._leaf_of_point[: self._n]
        view.flags.writeable = False
        return view

    @property
    def dims(self) -> int:
        """Coordinates per point."""
        return self._dims

    def distances(self, rows: npt.ArrayLike, indices: IndexArray) -> FloatArray:
        """Distances from rows (r, dims) to stored points ``indices`` (r, c), by the formula
        every query uses, so they equal the distances a query returns bit for bit."""
        return self._distances(np.asarray(rows, dtype=float), np.asarray(indices))

    @property
    def n_leaves(self) -> int:
        """Number of leaves; an empty tree has one empty leaf, id 0."""
        return self._n_leaves

    @property
    def snapshot_size(self) -> int:
        """Points covered by the cKDTree snapshot; the rest form the brute-forced tail."""
        return self._snapshot_size

    def insert(self, point: npt.ArrayLike) -> int:
        """Store one point, shape (dims,), and return its index (algorithm 4)."""
        coords = self._check_point(point)
        index = self._n
        self._reserve(index + 1)
        self._points[index] = coords
        self._n = index + 1
        leaf = self._leaf_containing(coords.tolist())
        self._count[leaf] += 1
        self._append_to_bag(leaf, index)
        if self._count[leaf] > self._bag_size:
            self._split_full_leaf(leaf, coords)
        return index

    def insert_many(self, points: npt.ArrayLike) -> IndexArray:
        """Insert points, shape (m, dims), one at a time in order; returns their indices."""
        rows = self._check_rows(points, "points")
        return np.array([self.insert(row) for row in rows], dtype=np.int64)

    def leaf_of(self, indices: npt.ArrayLike) -> IndexArray:
        """Leaf ids owning the given point indices (any shape)."""
        idx = np.asarray(indices)
        if idx.dtype.kind not in "iu":
            raise ValueError(f"indices must be integers, got dtype {idx.dtype}; pass point indices")
        if idx.size and (idx.min() < 0 or idx.max() >= self._n):
            raise ValueError(
                f"indices must lie in [0, {self._n}), got range [{idx.min()}, {idx.max()}]; "
                "pass indices returned by insert"
            )
        return self._leaf_of_point[idx]

    def leaf_ids(self) -> IndexArray:
        """Ids of the current leaves, ascending."""
        return _flatnonzero(np.asarray(self._first_child) < 0).astype(np.int64)

    def leaf_points(self, leaf_id: int) -> IndexArray:
        """Indices of the points in a leaf's bag, in insertion order (a copy)."""
        leaf = _check_int("leaf_id", leaf_id, 0)
        if leaf >= len(self._first_child) or self._first_child[leaf] >= 0:
            raise ValueError(
                f"{leaf} is not a current leaf id; take ids from leaf_ids() or leaf_of(), "
                "a leaf that split is retired"
            )
        return self._bag_members(leaf).copy()

    def touched_leaves(self) -> IndexArray:
        """Leaves that received points or were created since the last call (ascending); clears.

        A per-leaf cache refreshes these ids and forgets those from `retired_leaves`.
        """
        touched = np.array(sorted(self._touched), dtype=np.int64)
        self._touched.clear()
        return touched

    def retired_leaves(self) -> IndexArray:
        """Leaves that split since the last call (ascending); their ids never return. Clears."""
        retired = np.array(sorted(self._retired), dtype=np.int64)
        self._retired.clear()
        return retired

    def rebuild(self) -> None:
        """Snapshot every stored point now, e.g. while idle (section 4.7.4's rebalancing)."""
        self._build_snapshot(self._n)

    def nbytes(self) -> int:
        """Approximate bytes held: point store, leaf map, bags, node lists and the snapshot."""
        bags = [bag for bag in self._bags if bag is not _NO_BAG]
        total = self._points.nbytes + self._leaf_of_point.nbytes
        total += sum(bag.nbytes + _ARRAY_OVERHEAD for bag in bags)
        total += 4 * _LIST_ENTRY * len(self._first_child)
        snapshot = self._snapshot
        if snapshot is not None:
            total += snapshot.indices.nbytes + _CKDTREE_NODE * snapshot.size
            if not np.shares_memory(snapshot.data, self._points):
                total += snapshot.data.nbytes  # the store has since moved; the old one lives on
        return int(total)

    # ----- queries -----------------------------------------------------------------------

    def query(self, queries: npt.ArrayLike, k: int, radius: float = math.inf) -> Neighbours:
        """Exact k nearest stored points within radius of each query row, shape (m, dims)."""
        rows, k, radius = self._check_query(queries, k, radius)
        if len(rows) == 0 or self._n == 0:
            return _unused(len(rows), k)
        self._maybe_rebuild(len(rows))
        if len(rows) == 1 and radius == math.inf:
            found = self._nearest_one(rows, k)
            if found is not None:
                return found
        idx, dist = self._nearest_rows(rows, k, radius, TIE_MARGIN)
        if dist[:, -1].max() == math.inf:  # unused slots sit at the ends of rows
            idx[idx == _NO_POINT] = -1
        return Neighbours(np.ascontiguousarray(idx), np.ascontiguousarray(dist))

    def query_tree(self, queries: npt.ArrayLike, k: int, radius: float = math.inf) -> Neighbours:
        """Exact k nearest by algorithm 6 with its k-nearest extension, query by query.

        A Python walk of the bag tree (about a millisecond a query); `query` is the fast path.
        """
        rows, k, radius = self._check_query(queries, k, radius)
        out = _unused(len(rows), k)
        for row, q in enumerate(rows):
            idx, dist = self._walk(q, k, radius)
            out.indices[row, : len(idx)] = idx
            out.distances[row, : len(idx)] = dist
        return out

    # ----- saving ------------------------------------------------------------------------

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Everything needed to restore the tree exactly, as arrays for np.savez (no pickle)."""
        return {
            "dims": np.array(self._dims),
            "bag_size": np.array(self._bag_size),
            "points": self.points.copy(),
            "leaf_of_point": self.leaf_of_point.copy(),
            "first_child": np.array(self._first_child, dtype=np.int64),
            "split_dim": np.array(self._split_dim, dtype=np.int64),
            "split_value": np.array(self._split_value, dtype=np.float64),
            "touched": np.array(sorted(self._touched), dtype=np.int64),
            "retired": np.array(sorted(self._retired), dtype=np.int64),
            "snapshot_size": np.array(self._snapshot_size),
            "tail_work": np.array(self._tail_work),
        }

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray]) -> KDTree:
        """Restore a tree saved by `to_arrays` (e.g. from np.load of an .npz)."""
        missing = [key for key in _SAVED_KEYS if key not in arrays]
        if missing:
            raise ValueError(f"arrays lack {missing}; pass the dict made by KDTree.to_arrays()")
        tree = cls(int(arrays["dims"]), int(arrays["bag_size"]))
        points = tree._check_rows(arrays["points"], "points")
        n = len(points)
        leaf_of = np.asarray(arrays["leaf_of_point"], dtype=np.int64)
        nodes = _saved_nodes(arrays, points, leaf_of)
        tree._reserve(n)
        tree._points[:n] = points
        tree._leaf_of_point[:n] = leaf_of
        tree._n = n
        tree._restore_nodes(nodes, leaf_of)
        tree._touched = set(np.asarray(arrays["touched"], dtype=np.int64).tolist())
        tree._retired = set(np.asarray(arrays["retired"], dtype=np.int64).tolist())
        snapshot_size = int(arrays["snapshot_size"])
        if not 0 <= snapshot_size <= n:
            raise ValueError(f"snapshot_size {snapshot_size} outside [0, {n}]; save it again")
        tree._build_snapshot(snapshot_size)
        tree._tail_work = float(arrays["tail_work"])
        return tree

    # ----- validation --------------------------------------------------------------------

    def _check_point(self, point: npt.ArrayLike) -> FloatArray:
        coords = _as_float(point, "point")
        if coords.shape != (self._dims,):
            raise ValueError(
                f"point must have shape ({self._dims},), got {coords.shape}; "
                f"pass one point of {self._dims} coordinates"
            )
        _check_finite(coords, "point")
        return coords

    def _check_rows(self, values: npt.ArrayLike, name: str) -> FloatArray:
        rows = _as_float(values, name)
        if rows.ndim != 2 or rows.shape[1] != self._dims:
            raise ValueError(
                f"{name} must have shape (m, {self._dims}), got {rows.shape}; "
                f"pass a 2-D array (use x[None, :] for one point)"
            )
        _check_finite(rows, name)
        return np.ascontiguousarray(rows)

    def _check_query(
        self, queries: npt.ArrayLike, k: int, radius: float
    ) -> tuple[FloatArray, int, float]:
        rows = self._check_rows(queries, "queries")
        return rows, _check_int("k", k, 1), _check_radius(radius)

    # ----- insertion (algorithms 4 and 5) ------------------------------------------------

    def _reserve(self, rows: int) -> None:
        capacity = len(self._points)
        if rows <= capacity:
            return
        while capacity < rows:
            capacity *= 2
        points = np.zeros((capacity, self._dims))
        points[: self._n] = self._points[: self._n]
        leaf_of = np.zeros(capacity, dtype=np.int64)
        leaf_of[: self._n] = self._leaf_of_point[: self._n]
        self._points, self._leaf_of_point = points, leaf_of

    def _leaf_containing(self, coords: list[float]) -> int:
        """The leaf whose cell holds coords (algorithm 4, lines 5-9)."""
        first, dim, value = self._first_child, self._split_dim, self._split_value
        node = 0
        while first[node] >= 0:
            child = first[node]
            node = child if coords[dim[node]] < value[node] else child + 1
        return node

    def _append_to_bag(self, leaf: int, index: int) -> None:
        bag = self._bags[leaf]
        size = self._count[leaf]
        if size > len(bag):
            # Only a bag of identical points outgrows its room (section 4.6.2); double it.
            grown = np.empty(2 * len(bag), dtype=np.int64)
            grown[: len(bag)] = bag
            self._bags[leaf] = bag = grown
        bag[size - 1] = index
        self._leaf_of_point[index] = leaf
        self._touched.add(leaf)

    def _split_full_leaf(self, leaf: int, coords: FloatArray) -> None:
        """Split an over-full leaf (algorithm 5) unless all its points are identical."""
        bag = self._bags[leaf]
        if (
            self._count[leaf] > self._bag_size + 1
            and coords.tolist() == self._points[bag[0]].tolist()
        ):
            return  # an over-full bag holds copies of one point; another copy just joins it
        pending = [leaf]
        while pending:
            node = pending.pop()
            if self._count[node] <= self._bag_size:
                continue
            members = self._bag_members(node)
            points = self._points[members]
            widths = points.max(axis=0) - points.min(axis=0)
            if not widths.any():
                continue  # no plane separates identical points: the bag grows (section 4.6.2)
            pending.extend(self._split(node, members, points, widths))

    def _split(
        self, node: int, members: IndexArray, points: FloatArray, widths: FloatArray
    ) -> tuple[int, int]:
        """Algorithm 5: split at the mean of the widest dimension; returns the two new leaves."""
        dim = int(np.argmax(widths))
        column = points[:, dim]
        value = float(column.mean())
        goes_left = column < value
        n_left = int(np.count_nonzero(goes_left))
        if n_left in (0, len(column)):
            # Rounding put the mean on an end value; splitting just above the minimum keeps
            # both sides non-empty, so the bag cannot split forever.
            value = float(column[column > column.min()].min())
            goes_left = column < value
        left = self._new_leaf(members[goes_left])
        right = self._new_leaf(members[~goes_left])
        self._first_child[node] = left
        self._split_dim[node] = dim
        self._split_value[node] = value
        self._count[node] = 0
        self._bags[node] = _NO_BAG
        self._n_leaves -= 1
        self._touched.discard(node)
        self._retired.add(node)
        return left, right

    def _new_leaf(self, members: IndexArray) -> int:
        node = len(self._first_child)
        self._first_child.append(-1)
        self._split_dim.append(-1)
        self._split_value.append(0.0)
        self._count.append(len(members))
        # Room for one point past bag_size: the point that makes the bag split.
        bag = np.empty(max(self._bag_size + 1, len(members)), dtype=np.int64)
        bag[: len(members)] = members
        self._bags.append(bag)
        self._n_leaves += 1
        self._leaf_of_point[members] = node
        self._touched.add(node)
        return node

    def _bag_members(self, leaf: int) -> IndexArray:
        return self._bags[leaf][: self._count[leaf]]

    # ----- tree walks (algorithm 6) ------------------------------------------------------

    def _leaves_near(self, coords: list[float], bound: list[float]) -> Iterator[int]:
        """Leaves whose cells may hold a point within bound[0] of coords, nearer side first.

        This is algorithm 6's depth-first walk. bound[0] is read each time a node leaves the
        stack, so the caller may shrink it between leaves; a cell is skipped only when its
        distance exceeds the bound, so cells at exactly the bound (possible ties) are visited.
        A cell's squared distance is kept incrementally from per-dimension offsets.
        """
        first, dim, value = self._first_child, self._split_dim, self._split_value
        stack: list[tuple[int, float, list[float]]] = [(0, 0.0, [0.0] * self._dims)]
        while stack:
            node, cell_d2, offsets = stack.pop()
            limit = bound[0]
            if cell_d2 > limit * limit * (1.0 + REL_SLACK) + ABS_SLACK * ABS_SLACK:
                continue  # "no possible closer points" in this cell
            child = first[node]
            if child < 0:
                yield node
                continue
            s = dim[node]
            gap = coords[s] - value[node]
            near, far = (child, child + 1) if gap < 0.0 else (child + 1, child)
            far_offsets = offsets.copy()
            far_offsets[s] = gap
            stack.append((far, cell_d2 - offsets[s] * offsets[s] + gap * gap, far_offsets))
            stack.append((near, cell_d2, offsets))

    def _walk(self, q: FloatArray, k: int, radius: float) -> tuple[IndexArray, FloatArray]:
        """Algorithm 6 for the k nearest: the bound shrinks to the k-th distance found so far."""
        best_idx = np.empty(0, dtype=np.int64)
        best_dist = np.empty(0)
        bound = [radius]
        for leaf in self._leaves_near(q.tolist(), bound):
            members = self._bag_members(leaf)
            if len(members) == 0:
                continue
            dist = self._distances(q[None, :], members[None, :])[0]
            best_idx, best_dist = _nearest(
                np.concatenate([best_idx, members]), np.concatenate([best_dist, dist]), k, radius
            )
            if len(best_idx) == k:
                bound[0] = float(best_dist[-1])
        return best_idx, best_dist

    # ----- snapshot and tail (section 4.7.4) ---------------------------------------------

    def _build_snapshot(self, size: int) -> None:
        if size == 0:
            self._snapshot = None
        else:
            # A view of the store, not a copy: rows below size never change.
            self._snapshot = cKDTree(
                self._points[:size],
                leafsize=SNAPSHOT_LEAFSIZE,
                balanced_tree=False,
                compact_nodes=False,
            )
        self._snapshot_size = size
        self._tail_work = 0.0

    def _maybe_rebuild(self, n_queries: int) -> None:
        """Ski rental: rebuild once the tail comparisons paid reach the price of a rebuild.

        The rent this call would pay counts too, so a big batch never brute-forces a tail that
        costs more than rebuilding. Rebuilds then cost no more than the tail work, which stays
        within twice what the best rebuild schedule in hindsight would pay.
        """
        tail = self._n - self._snapshot_size
        if tail == 0:
            return
        price = REBUILD_COST_PER_NLOGN * self._n * math.log2(self._n + 1) + REBUILD_FIXED_COST
        rent = n_queries * tail + TAIL_CALL_COST
        if tail > MAX_TAIL or self._tail_work + rent >= price:
            self._build_snapshot(self._n)

    def _nearest_one(self, row: FloatArray, k: int) -> Neighbours | None:
        """`_nearest_rows` for one row without a radius, in as few numpy calls as possible.

        Returns None, leaving the row to `_nearest_rows`, when the snapshot holds too few
        points or a point not offered might tie the k-th (the general path asks for more).
        """
        snapshot, size = self._snapshot, self._snapshot_size
        width = k + TIE_MARGIN
        if snapshot is None or width > size:
            return None
        tree_dist, idx = snapshot.query(row, k=width)  # (1, width): width >= 2, no squeeze
        dist = self._distances(row, idx)
        if not (dist[0, 1:] > dist[0, :-1]).all():
            _sort_rows(idx, dist)
        if self._n > size:
            tail = np.arange(size, self._n)
            tail_dist = self._distances(row, tail[None, :])[0]
            hits = (tail_dist <= dist[0, -1]).nonzero()[0]
            self._tail_work += len(tail) + TAIL_CALL_COST
            if hits.size:
                # As _merge_tail_dense: the row's answer is sorted by (distance, index) and
                # every tail index exceeds it, so a stable sort by distance keeps the tie order.
                idx = np.concatenate([idx[0], hits + size])[None, :]
                dist = np.concatenate([dist[0], tail_dist[hits]])[None, :]
                order = dist[0].argsort(kind="stable")
                idx, dist = idx[:, order], dist[:, order]
        if tree_dist[0, -1] * (1.0 - REL_SLACK) <= dist[0, k - 1]:
            return None
        return Neighbours(idx[:, :k].astype(np.int64), dist[:, :k].copy())

    def _nearest_rows(
        self, rows: FloatArray, k: int, radius: float, margin: int
    ) -> tuple[IndexArray, FloatArray]:
        """k nearest from snapshot plus tail, (m, k) each, unused slots _NO_POINT and inf."""
        m, size = len(rows), self._snapshot_size
        asked = k + margin
        last: FloatArray | None = None
        if self._snapshot is None:
            idx, dist = np.full((m, k), _NO_POINT), np.full((m, k), np.inf)
        else:
            width = min(asked, size)
            idx, dist, last = self._snapshot_candidates(self._snapshot, rows, width, radius)
            if width < asked:
                last = None  # every snapshot point was offered, so none can be missing
            idx, dist = _fit_columns(idx, dist, k)
        if self._n > size:
            self._merge_tail(rows, idx, dist, radius)
        if last is not None:
            self._settle_ties(rows, idx, dist, last, radius, asked)
        return idx, dist

    def _settle_ties(
        self,
        rows: FloatArray,
        idx: IndexArray,
        dist: FloatArray,
        last: FloatArray,
        radius: float,
        asked: int,
    ) -> None:
        """Re-ask rows whose k-th place a snapshot point not offered might tie or beat.

        Such a point is at least `last` (cKDTree's distance to the last offered) away by
        cKDTree's rounding; only if that comes within REL_SLACK of the k-th distance can it
        matter, and then the row asks for TIE_GROWTH times as many neighbours.
        """
        k = idx.shape[1]
        reach = dist[:, k - 1] if radius == math.inf else np.minimum(dist[:, k - 1], radius)
        unsure = _flatnonzero(last * (1.0 - REL_SLACK) <= reach)
        if unsure.size:
            unsure = unsure[np.isfinite(last[unsure])]  # inf: the snapshot ran out of points
        if unsure.size:
            more_idx, more_dist = self._nearest_rows(
                rows[unsure], k, radius, asked * TIE_GROWTH - k
            )
            idx[unsure], dist[unsure] = more_idx, more_dist

    def _snapshot_candidates(
        self, snapshot: cKDTree, rows: FloatArray, width: int, radius: float
    ) -> tuple[IndexArray, FloatArray, FloatArray]:
        """cKDTree's `width` nearest, sorted by exact (distance, index); cKDTree's last distance."""
        m, size = len(rows), self._snapshot_size
        upper = radius * (1.0 + REL_SLACK) + ABS_SLACK if radius < math.inf else math.inf
        workers = -1 if m >= PARALLEL_MIN_QUERIES else 1
        tree_dist, tree_idx = snapshot.query(
            rows, k=width, distance_upper_bound=upper, workers=workers
        )
        tree_dist = tree_dist.reshape(m, width)  # scipy squeezes k == 1
        idx = tree_idx.reshape(m, width).astype(np.int64, copy=False)
        dist = self._distances(rows, idx)
        # cKDTree marks a missing neighbour with index size and puts it last in its row.
        if radius < math.inf or idx[:, -1].max() >= size:
            found = idx < size
            if radius < math.inf:
                found &= dist <= radius
            dist[~found] = np.inf
            idx = np.where(found, idx, _NO_POINT)
        _sort_rows(idx, dist)
        return idx, dist, tree_dist[:, -1]

    def _merge_tail(
        self, rows: FloatArray, idx: IndexArray, dist: FloatArray, radius: float
    ) -> None:
        """Fold tail points that beat or tie a row's k-th into its sorted (m, k) answer."""
        reach = dist[:, -1] if radius == math.inf else np.minimum(dist[:, -1], radius)
        if len(rows) * (self._n - self._snapshot_size) <= DENSE_TAIL_PAIRS:
            self._merge_tail_dense(rows, idx, dist, reach)
            return
        hit_rows, hit_idx, hit_dist = self._tail_candidates(rows, reach)
        if hit_rows.size == 0:
            return
        affected, start, counts = np.unique(hit_rows, return_index=True, return_counts=True)
        slot = np.repeat(np.arange(len(affected)), counts)
        rank = np.arange(len(hit_rows)) - np.repeat(start, counts)
        extra_idx = np.full((len(affected), int(counts.max())), _NO_POINT)
        extra_dist = np.full(extra_idx.shape, np.inf)
        extra_idx[slot, rank] = hit_idx
        extra_dist[slot, rank] = hit_dist
        both_idx = np.hstack([idx[affected], extra_idx])
        both_dist = np.hstack([dist[affected], extra_dist])
        order = np.lexsort((both_idx, both_dist), axis=-1)[:, : idx.shape[1]]
        idx[affected] = np.take_along_axis(both_idx, order, axis=1)
        dist[affected] = np.take_along_axis(both_dist, order, axis=1)

    def _merge_tail_dense(
        self, rows: FloatArray, idx: IndexArray, dist: FloatArray, reach: FloatArray
    ) -> None:
        """_merge_tail for few (query, tail point) pairs: the tail points out of reach become
        unused slots (inf, _NO_POINT), so one sort of each affected row by (distance, index)
        merges the rest, with the tree's tie order."""
        size, n = self._snapshot_size, self._n
        tail_dist = self._tail_distances(rows)  # (m, t)
        hit = tail_dist <= reach[:, None]
        self._tail_work += len(rows) * (n - size) + TAIL_CALL_COST
        affected = _flatnonzero(hit.any(axis=1))
        if affected.size == 0:
            return
        hit = hit[affected]
        tail_idx = np.where(hit, np.arange(size, n), _NO_POINT)
        tail_dist = np.where(hit, tail_dist[affected], np.inf)
        both_idx = np.concatenate([idx[affected], tail_idx], axis=1)
        both_dist = np.concatenate([dist[affected], tail_dist], axis=1)
        # A stable sort by distance alone breaks ties by index here: each row's answer comes
        # first, sorted by (distance, index), and every tail index exceeds every snapshot one.
        order = both_dist.argsort(axis=1, kind="stable")[:, : idx.shape[1]]
        picked = np.arange(len(affected))[:, np.newaxis], order
        idx[affected] = both_idx[picked]
        dist[affected] = both_dist[picked]

    def _tail_candidates(
        self, rows: FloatArray, reach: FloatArray
    ) -> tuple[IndexArray, IndexArray, FloatArray]:
        """Tail points within reach of each row: (row, index, exact distance), row-sorted.

        Every (row, tail point) pair is compared, in blocks that bound scratch memory; the
        comparisons are charged as rent towards the next rebuild.
        """
        size, n = self._snapshot_size, self._n
        block = max(1, TAIL_BLOCK_PAIRS // (n - size))
        found: list[tuple[IndexArray, IndexArray, FloatArray]] = []
        for begin in range(0, len(rows), block):
            dist = self._tail_distances(rows[begin : begin + block])  # (b, t)
            hit_rows, hit_cols = np.nonzero(dist <= reach[begin : begin + block, None])
            found.append((hit_rows + begin, hit_cols + size, dist[hit_rows, hit_cols]))
        self._tail_work += len(rows) * (n - size) + TAIL_CALL_COST
        if len(found) == 1:
            return found[0]
        hit_rows, hit_idx, hit_dist = zip(*found, strict=True)
        return np.concatenate(hit_rows), np.concatenate(hit_idx), np.concatenate(hit_dist)

    def _tail_distances(self, rows: FloatArray) -> FloatArray:
        """`_distances` from rows (b, dims) to every tail point: shape (b, t)."""
        size, n = self._snapshot_size, self._n
        if self._dims > SEQUENTIAL_SUM_MAX_DIMS:
            every = np.broadcast_to(np.arange(size, n), (len(rows), n - size))
            return self._distances(rows, every)
        # Broadcasting the tail's columns avoids gathering the tail once per row.
        columns = self._points[size:n].T  # (dims, t)
        total = _column_sum(lambda j: np.subtract(columns[j], rows[:, j, None]), self._dims)
        return np.sqrt(total, out=total)

    # ----- distances ---------------------------------------------------------------------

    def _distances(self, rows: FloatArray, indices: IndexArray) -> FloatArray:
        """Distances from rows (r, dims) to the points indices (r, c): shape (r, c).

        The one formula every path uses: sqrt of the sum of squared differences, summed in
        numpy's order for a row, so results equal np.linalg.norm(points - q, axis=1) exactly.
        """
        squared = self._squared_distances(rows, indices)
        return np.sqrt(squared, out=squared)

    def _squared_distances(self, rows: FloatArray, indices: IndexArray) -> FloatArray:
        gathered = self._points.take(indices, axis=0, mode="clip")  # (r, c, dims)
        if self._dims > SEQUENTIAL_SUM_MAX_DIMS or indices.size <= SMALL_GATHER:
            gathered -= rows[:, None, :]
            gathered *= gathered
            return np.add.reduce(gathered, axis=-1)
        return _column_sum(lambda j: np.subtract(gathered[..., j], rows[:, j, None]), self._dims)

    # ----- restoring ---------------------------------------------------------------------

    def _restore_nodes(self, nodes: dict[str, np.ndarray], leaf_of: IndexArray) -> None:
        first_child = nodes["first_child"]
        n_nodes = len(first_child)
        leaves = _flatnonzero(first_child < 0)
        leaf_counts = np.bincount(leaf_of, minlength=n_nodes)
        order = np.argsort(leaf_of, kind="stable")  # bags keep insertion order
        ends = np.cumsum(leaf_counts)
        self._first_child = first_child.tolist()
        self._split_dim = nodes["split_dim"].tolist()
        self._split_value = nodes["split_value"].tolist()
        self._count = leaf_counts.tolist()
        self._bags = [_NO_BAG] * n_nodes
        for leaf in leaves.tolist():
            members = order[ends[leaf] - leaf_counts[leaf] : ends[leaf]]
            bag = np.empty(max(self._bag_size + 1, len(members)), dtype=np.int64)
            bag[: len(members)] = members
            self._bags[leaf] = bag
        self._n_leaves = len(leaves)


# ----- module helpers ------------------------------------------------------------------------


def _check_int(name: str, value: object, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ValueError(f"{name} must be an integer, got {value!r}; pass e.g. {name}={minimum}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}; pass {name} >= {minimum}")
    return int(value)


def _check_radius(radius: float) -> float:
    try:
        value = float(radius)
    except (TypeError, ValueError):
        value = math.nan
    if not value >= 0.0:  # also catches NaN
        raise ValueError(
            f"radius must be a non-negative number, got {radius!r}; pass math.inf for no limit"
        )
    return value


def _as_float(values: npt.ArrayLike, name: str) -> FloatArray:
    try:
        return np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(
            f"{name} must be numeric, got {values!r}; pass an array of floats"
        ) from error


def _check_finite(values: FloatArray, name: str) -> None:
    if values.size <= SMALL_CHECK:
        # Python is quicker than two numpy calls here; NaN fails the comparison.
        if all(abs(v) <= MAX_ABS_COORDINATE for v in values.ravel().tolist()):
            return
    elif np.abs(values).max() <= MAX_ABS_COORDINATE:
        return
    bad = _flatnonzero(~(np.abs(values) <= MAX_ABS_COORDINATE).ravel())[0]
    position = np.unravel_index(bad, values.shape)
    raise ValueError(
        f"{name} must be finite with |value| <= {MAX_ABS_COORDINATE:g}, got "
        f"{values[position]!r} at {tuple(int(i) for i in position)}; "
        "drop or repair non-finite values and scale large dimensions"
    )


def _unused(m: int, k: int) -> Neighbours:
    return Neighbours(np.full((m, k), -1, dtype=np.int64), np.full((m, k), np.inf))


def _nearest(
    idx: IndexArray, dist: FloatArray, k: int, radius: float
) -> tuple[IndexArray, FloatArray]:
    """The k smallest by (distance, index) among candidates within radius."""
    if radius < math.inf:
        keep = dist <= radius
        idx, dist = idx[keep], dist[keep]
    order = np.lexsort((idx, dist))[:k]
    return idx[order], dist[order]


def _column_sum(difference: Callable[[int], FloatArray], dims: int) -> FloatArray:
    """Sum of squared differences over dimensions 0, 1, ... in turn: numpy's order for a row.

    difference(j) returns a fresh array of point-minus-query differences in dimension j.
    """
    total = difference(0)
    total *= total
    for j in range(1, dims):
        diff = difference(j)
        diff *= diff
        total += diff
    return total


def _flatnonzero(mask: npt.NDArray[np.bool_]) -> IndexArray:
    """np.flatnonzero without its Python wrapper (a few microseconds per call)."""
    return mask.ravel().nonzero()[0]


def _sort_rows(idx: IndexArray, dist: FloatArray) -> None:
    """Sort each row by (distance, index) in place; strictly increasing rows are left alone."""
    if idx.shape[1] < 2:
        return
    rising = dist[:, 1:] > dist[:, :-1]
    if rising.all():
        return
    unsorted = _flatnonzero(~rising.all(axis=1))
    sub_idx, sub_dist = idx[unsorted], dist[unsorted]
    order = np.lexsort((sub_idx, sub_dist), axis=-1)
    idx[unsorted] = np.take_along_axis(sub_idx, order, axis=1)
    dist[unsorted] = np.take_along_axis(sub_dist, order, axis=1)


def _fit_columns(idx: IndexArray, dist: FloatArray, k: int) -> tuple[IndexArray, FloatArray]:
    """Exactly k columns: the first k (views), or all padded with unused slots."""
    m, width = idx.shape
    if width >= k:
        return idx[:, :k], dist[:, :k]
    pad_idx = np.full((m, k - width), _NO_POINT)
    pad_dist = np.full((m, k - width), np.inf)
    return np.hstack([idx, pad_idx]), np.hstack([dist, pad_dist])


def _saved_nodes(
    arrays: Mapping[str, np.ndarray], points: FloatArray, leaf_of: IndexArray
) -> dict[str, np.ndarray]:
    """Node arrays from a saved tree, checked for the shapes and links the tree relies on."""
    nodes = {
        "first_child": np.asarray(arrays["first_child"], dtype=np.int64),
        "split_dim": np.asarray(arrays["split_dim"], dtype=np.int64),
        "split_value": np.asarray(arrays["split_value"], dtype=np.float64),
    }
    first = nodes["first_child"]
    n_nodes = len(first)
    if n_nodes == 0 or any(a.shape != (n_nodes,) for a in nodes.values()):
        raise ValueError("node arrays must be 1-D of one length >= 1; save with to_arrays()")
    n, dims = points.shape
    if leaf_of.shape != (n,):
        raise ValueError(f"leaf_of_point must have shape ({n},), got {leaf_of.shape}")
    # Every node but the root must be the child of exactly one earlier node.
    internal = _flatnonzero(first >= 0)
    children = np.concatenate([first[internal], first[internal] + 1])
    if np.any(children >= n_nodes) or np.any(children <= np.tile(internal, 2)):
        raise ValueError("node links are inconsistent; save the tree again with to_arrays()")
    parents = np.bincount(children, minlength=n_nodes)
    if parents[0] != 0 or np.any(parents[1:] != 1):
        raise ValueError("node links are inconsistent; save the tree again with to_arrays()")
    split_dim = nodes["split_dim"][internal]
    if np.any((split_dim < 0) | (split_dim >= dims)):
        raise ValueError(f"split_dim must lie in [0, {dims}); save the tree again with to_arrays()")
    if n and (leaf_of.min() < 0 or leaf_of.max() >= n_nodes or np.any(first[leaf_of] >= 0)):
        raise ValueError("leaf_of_point names non-leaves; save the tree again with to_arrays()")
    return nodes


__all__ = ["KDTree", "KDTreeConfig", "Neighbours"]
