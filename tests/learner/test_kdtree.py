"""Tests for the incremental kd-tree with leaf bags (Smart 2002, section 4.6.2, algorithms 4-6)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from learner.kdtree import KDTree, KDTreeConfig, Neighbours

KS = (1, 7, 16)


def brute_force(points: np.ndarray, queries: np.ndarray, k: int, radius: float = math.inf):
    """Oracle: np.linalg.norm to every stored point, sorted by (distance, index), first k."""
    indices = np.full((len(queries), k), -1, dtype=np.int64)
    distances = np.full((len(queries), k), np.inf)
    for row, q in enumerate(queries):
        dist = np.linalg.norm(points - q, axis=1)
        order = np.lexsort((np.arange(len(points)), dist))
        order = order[dist[order] <= radius][:k]
        indices[row, : len(order)] = order
        distances[row, : len(order)] = dist[order]
    return Neighbours(indices, distances)


def assert_same(got: Neighbours, want: Neighbours) -> None:
    """Same indices and bit-identical distances, in the documented dtypes."""
    assert got.indices.dtype == np.int64
    assert got.distances.dtype == np.float64
    np.testing.assert_array_equal(got.indices, want.indices)
    np.testing.assert_array_equal(got.distances, want.distances)


def check_all_paths(tree: KDTree, queries: np.ndarray, k: int, radius: float = math.inf):
    """query (batch and one row at a time) and query_tree all equal brute force."""
    want = brute_force(tree.points, queries, k, radius)
    assert_same(tree.query(queries, k, radius), want)
    assert_same(tree.query(queries[:1], k, radius), Neighbours(*(a[:1] for a in want)))
    assert_same(tree.query_tree(queries, k, radius), want)


def check_bookkeeping(tree: KDTree) -> None:
    """Every point in exactly one leaf, leaf_of consistent, bags bounded unless identical."""
    bag_size = tree.config.bag_size
    leaves = tree.leaf_ids()
    assert len(leaves) == tree.n_leaves
    owned = []
    for leaf in leaves:
        members = tree.leaf_points(int(leaf))
        assert np.all(np.diff(members) > 0), "bags keep insertion order"
        np.testing.assert_array_equal(tree.leaf_of(members), leaf)
        if len(members) > bag_size:
            coords = tree.points[members]
            assert np.all(coords == coords[0]), "only a bag of identical points may overflow"
        owned.append(members)
    everything = np.sort(np.concatenate(owned)) if owned else np.empty(0, dtype=np.int64)
    np.testing.assert_array_equal(everything, np.arange(len(tree)))
    np.testing.assert_array_equal(tree.leaf_of(np.arange(len(tree))), tree.leaf_of_point)


# ----- exactness against brute force ---------------------------------------------------------


@pytest.mark.parametrize("dims", [1, 3, 5])
def test_interleaved_inserts_and_queries_match_brute_force(dims):
    rng = np.random.default_rng(dims)
    tree = KDTree(dims, bag_size=8)
    snapshot_sizes, tails = set(), set()
    for step in range(2500):
        assert tree.insert(rng.normal(size=dims)) == step
        if step % 50 == 7:
            queries = rng.normal(size=(int(rng.integers(2, 30)), dims))
            for k in KS:
                want = brute_force(tree.points, queries, k)
                assert_same(tree.query(queries, k), want)
                assert_same(tree.query(queries[:1], k), Neighbours(*(a[:1] for a in want)))
                tails.add(len(tree) - tree.snapshot_size)
                snapshot_sizes.add(tree.snapshot_size)
            radius = float(rng.uniform(0.1, 1.0))
            assert_same(
                tree.query(queries, 5, radius), brute_force(tree.points, queries, 5, radius)
            )
    assert len(snapshot_sizes) > 3, "the snapshot should have been rebuilt several times"
    assert 0 in tails and max(tails) > 0, "both the snapshot-only and the tail paths should run"
    check_bookkeeping(tree)


@pytest.mark.parametrize("dims", [1, 3, 5])
def test_query_tree_matches_brute_force(dims):
    rng = np.random.default_rng(10 + dims)
    tree = KDTree(dims, bag_size=6)
    tree.insert_many(rng.uniform(-1, 1, size=(700, dims)))
    queries = rng.uniform(-1.5, 1.5, size=(25, dims))
    for k in KS:
        assert_same(tree.query_tree(queries, k), brute_force(tree.points, queries, k))
    assert_same(tree.query_tree(queries, 4, 0.3), brute_force(tree.points, queries, 4, 0.3))


def test_many_dimensions_and_large_candidate_sets_match_brute_force():
    # Nine dimensions sum pairwise like numpy, k = 300 takes the column-by-column route.
    rng = np.random.default_rng(3)
    for dims, k in [(9, 5), (9, 300), (3, 300)]:
        tree = KDTree(dims, bag_size=16)
        tree.insert_many(rng.normal(size=(900, dims)))
        queries = rng.normal(size=(4, dims))
        check_all_paths(tree, queries, k)
        tree.rebuild()
        tree.insert_many(rng.normal(size=(50, dims)))  # a tail beside the snapshot
        assert_same(tree.query(queries, k), brute_force(tree.points, queries, k))


def test_far_queries_match_brute_force():
    rng = np.random.default_rng(4)
    tree = KDTree(3)
    tree.insert_many(rng.random((2000, 3)))
    tree.rebuild()
    queries = rng.normal(scale=50.0, size=(6, 3))  # far outside the data
    check_all_paths(tree, queries, 12)


# ----- adversarial data ------------------------------------------------------------------------


def test_duplicates_grow_one_bag_and_earliest_copies_win():
    rng = np.random.default_rng(5)
    tree = KDTree(2, bag_size=4)
    copy = np.array([0.25, -0.5])
    points = [copy if i % 3 else rng.normal(size=2) for i in range(300)]
    tree.insert_many(np.array(points))
    bag = tree.leaf_points(int(tree.leaf_of(1)))
    assert len(bag) > 4 * 4, "identical points pile into one oversized bag"
    queries = np.vstack([copy, copy + 1e-9, rng.normal(size=(3, 2))])
    for k in (1, 5, 40, 250):
        check_all_paths(tree, queries, k)
    # The nearest ten to the copy are its ten earliest insertions.
    copies = [i for i in range(300) if i % 3]
    np.testing.assert_array_equal(tree.query(copy[None, :], 10).indices[0], copies[:10])
    check_bookkeeping(tree)


def test_one_constant_dimension():
    rng = np.random.default_rng(6)
    points = rng.normal(size=(800, 3))
    points[:, 1] = 7.0
    tree = KDTree(3, bag_size=8)
    tree.insert_many(points)
    queries = rng.normal(size=(10, 3))
    queries[:5, 1] = 7.0
    for k in KS:
        check_all_paths(tree, queries, k)
    check_bookkeeping(tree)


def test_integer_grid_ties_go_to_earliest_insertion():
    rng = np.random.default_rng(7)
    grid = np.stack(np.meshgrid(*[np.arange(6.0)] * 3, indexing="ij"), axis=-1).reshape(-1, 3)
    grid = grid[rng.permutation(len(grid))]
    tree = KDTree(3, bag_size=5)
    # Grid points and half-integer points see whole shells of equal distances.
    queries = np.vstack([grid[:20], grid[:20] + 0.5, [[2.5, 2.5, 2.5]]])
    for start in range(0, len(grid), 36):
        tree.insert_many(grid[start : start + 36])
        for k in (1, 3, 7, 9, 27):  # boundaries cut through shells of ties
            check_all_paths(tree, queries, k)
    for radius in (0.0, 1.0, math.sqrt(2.0), 1.5):  # radii exactly on shells included
        check_all_paths(tree, queries, 30, radius)
    check_bookkeeping(tree)


def test_duplicate_grid_with_snapshot_and_tail_ties():
    # Copies of grid points inserted after a rebuild tie exactly with snapshot points.
    grid = np.stack(np.meshgrid(np.arange(8.0), np.arange(8.0), indexing="ij"), -1).reshape(-1, 2)
    tree = KDTree(2, bag_size=4)
    tree.insert_many(grid)
    tree.rebuild()
    tree.insert_many(grid[::-1])
    queries = np.vstack([grid[::5], grid[::7] + 0.5])
    for k in (1, 2, 4, 6, 10):
        check_all_paths(tree, queries, k)


@pytest.mark.parametrize("dense_pairs", [0, 1 << 20])
def test_both_tail_merges_match_brute_force_with_ties(monkeypatch, dense_pairs):
    # Every query through the sparse merge (hits gathered first), then through the dense one
    # (every tail point in each row's sort); the grid's copies in the tail tie exactly with
    # snapshot points, and random points sit in the tail beside them.
    import learner.kdtree as kdtree_module

    monkeypatch.setattr(kdtree_module, "DENSE_TAIL_PAIRS", dense_pairs)
    rng = np.random.default_rng(12)
    grid = np.stack(np.meshgrid(*[np.arange(5.0)] * 3, indexing="ij"), -1).reshape(-1, 3)
    tree = KDTree(3, bag_size=4)
    tree.insert_many(grid)
    tree.rebuild()
    tree.insert_many(np.vstack([grid[::-3], rng.uniform(0, 4, size=(40, 3))]))
    assert len(tree) > tree.snapshot_size
    queries = np.vstack([grid[::4], grid[::9] + 0.5, rng.uniform(-1, 5, size=(10, 3))])
    for k in (1, 4, 7, 20):
        check_all_paths(tree, queries, k)
    check_all_paths(tree, queries, 30, radius=1.5)


def test_k_larger_than_store_pads_unused_slots():
    rng = np.random.default_rng(8)
    tree = KDTree(3)
    tree.insert_many(rng.random((5, 3)))
    queries = rng.random((3, 3))
    for _ in range(2):  # tail only, then snapshot only
        got = tree.query(queries, 9)
        assert got.indices.shape == got.distances.shape == (3, 9)
        assert np.all(got.indices[:, 5:] == -1) and np.all(np.isinf(got.distances[:, 5:]))
        check_all_paths(tree, queries, 9)
        tree.rebuild()


def test_radius_limits_match_brute_force():
    rng = np.random.default_rng(9)
    tree = KDTree(3, bag_size=8)
    tree.insert_many(rng.random((1500, 3)))
    tree.rebuild()
    tree.insert_many(rng.random((100, 3)))
    queries = rng.random((20, 3))
    for radius in (0.0, 0.02, 0.08, 0.3, 5.0):
        for k in (1, 10, 60):
            check_all_paths(tree, queries, k, radius)
    # Radius zero finds exact copies only.
    got = tree.query(tree.points[[3, 1510]], 2, 0.0)
    np.testing.assert_array_equal(got.indices, [[3, -1], [1510, -1]])


def test_empty_tree():
    tree = KDTree(4)
    assert len(tree) == 0 and tree.n_leaves == 1 and tree.points.shape == (0, 4)
    np.testing.assert_array_equal(tree.leaf_ids(), [0])
    for method in (tree.query, tree.query_tree):
        got = method(np.zeros((3, 4)), 2)
        np.testing.assert_array_equal(got.indices, np.full((3, 2), -1))
        assert np.all(np.isinf(got.distances))
        assert method(np.zeros((0, 4)), 5).indices.shape == (0, 5)
    assert tree.touched_leaves().size == 0


# ----- structure (algorithms 4 and 5) ----------------------------------------------------------


def test_full_bag_splits_at_mean_of_widest_dimension():
    tree = KDTree(2, bag_size=4)
    points = np.array([[0.0, 0.0], [10.0, 0.5], [1.0, 1.0], [6.0, 0.2], [2.0, 0.9]])
    tree.insert_many(points[:4])
    assert tree.n_leaves == 1
    tree.insert(points[4])  # the fifth point overfills the bag: x spans 10, y only 1
    saved = tree.to_arrays()
    assert saved["split_dim"][0] == 0
    assert saved["split_value"][0] == pytest.approx(np.mean(points[:, 0]))  # 3.8
    left, right = saved["first_child"][0], saved["first_child"][0] + 1
    np.testing.assert_array_equal(tree.leaf_points(int(left)), [0, 2, 4])  # x < 3.8
    np.testing.assert_array_equal(tree.leaf_points(int(right)), [1, 3])
    # A later point goes down by the same test (algorithm 4, line 6).
    assert tree.leaf_of(tree.insert([3.9, 5.0])) == right


def test_split_chooses_the_widest_dimension_by_range():
    tree = KDTree(3, bag_size=3)
    tree.insert_many([[0.0, 0.0, 0.0], [0.1, -4.0, 1.0], [0.2, 4.0, 2.0], [0.3, 0.5, 3.0]])
    saved = tree.to_arrays()
    assert saved["split_dim"][0] == 1  # y spans 8, z 3, x 0.3
    assert saved["split_value"][0] == pytest.approx(0.125)


def test_split_survives_a_mean_that_rounds_onto_the_minimum():
    # The mean of (1, 1, 1 + ulp) rounds to 1.0, so "x < mean" would leave the left side empty.
    tree = KDTree(1, bag_size=2)
    above = np.nextafter(1.0, 2.0)
    tree.insert_many([[1.0], [1.0], [above]])
    assert tree.n_leaves == 2
    check_bookkeeping(tree)
    check_all_paths(tree, np.array([[1.0], [above]]), 2)


def test_touched_and_retired_leaves_track_changes():
    tree = KDTree(1, bag_size=2)
    tree.insert([0.0])
    np.testing.assert_array_equal(tree.touched_leaves(), [0])
    assert tree.touched_leaves().size == 0, "the record clears on reading"
    tree.insert([1.0])
    np.testing.assert_array_equal(tree.touched_leaves(), [0])
    tree.insert([2.0])  # root splits into leaves 1 and 2
    np.testing.assert_array_equal(tree.touched_leaves(), [1, 2])
    np.testing.assert_array_equal(tree.retired_leaves(), [0])
    assert tree.retired_leaves().size == 0
    np.testing.assert_array_equal(tree.leaf_ids(), [1, 2])
    with pytest.raises(ValueError, match="0 is not a current leaf"):
        tree.leaf_points(0)
    left = int(tree.leaf_of(0))  # holds 0.0 alone: the split value is the mean, 1.0
    tree.insert([-1.0])
    np.testing.assert_array_equal(tree.touched_leaves(), [left])
    assert tree.retired_leaves().size == 0


# ----- saving ----------------------------------------------------------------------------------


def test_npz_round_trip_restores_leaves_and_answers(tmp_path):
    rng = np.random.default_rng(11)
    tree = KDTree(3, bag_size=8)
    tree.insert_many(rng.random((1000, 3)))
    tree.insert_many(np.repeat(rng.random((1, 3)), 20, axis=0))  # an oversized bag
    tree.rebuild()
    tree.insert_many(rng.random((40, 3)))  # a tail and pending touched leaves
    path = tmp_path / "tree.npz"
    np.savez(path, **tree.to_arrays())
    with np.load(path, allow_pickle=False) as saved:
        restored = KDTree.from_arrays(saved)
    for key, value in tree.to_arrays().items():
        np.testing.assert_array_equal(restored.to_arrays()[key], value, err_msg=key)
    queries = rng.random((15, 3))
    for k in (1, 9):
        assert_same(restored.query(queries, k), tree.query(queries, k))
        assert_same(restored.query_tree(queries, k), tree.query_tree(queries, k))
    np.testing.assert_array_equal(restored.touched_leaves(), tree.touched_leaves())
    more = rng.random((30, 3))
    tree.insert_many(more)
    restored.insert_many(more)
    np.testing.assert_array_equal(restored.leaf_of_point, tree.leaf_of_point)
    check_bookkeeping(restored)


def test_from_arrays_rejects_incomplete_or_inconsistent_arrays():
    tree = KDTree(2, bag_size=2)
    tree.insert_many([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    arrays = tree.to_arrays()
    with pytest.raises(ValueError, match="lack"):
        KDTree.from_arrays({k: v for k, v in arrays.items() if k != "split_value"})
    broken = dict(arrays, first_child=np.array([2, -1, -1]))
    with pytest.raises(ValueError, match="inconsistent"):
        KDTree.from_arrays(broken)


# ----- storage ---------------------------------------------------------------------------------


def test_points_is_a_read_only_view_and_memory_is_modest():
    rng = np.random.default_rng(12)
    tree = KDTree(5)
    data = rng.random((3000, 5))
    tree.insert_many(data)
    np.testing.assert_array_equal(tree.points, data)
    with pytest.raises(ValueError):
        tree.points[0, 0] = 1.0
    tree.rebuild()
    # Points (120 kB) plus spare capacity, leaf map, bags, nodes and the snapshot.
    assert data.nbytes < tree.nbytes() < 6 * data.nbytes


# ----- validation ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda t: t.insert([1.0, 2.0]), r"shape \(3,\), got \(2,\)"),
        (lambda t: t.insert([1.0, math.nan, 2.0]), "nan"),
        (lambda t: t.insert([1.0, 2.0, math.inf]), "inf"),
        (lambda t: t.insert([1.0, 2.0, 1e200]), "1e\\+200"),
        (lambda t: t.query(np.zeros(3), 2), r"shape \(m, 3\), got \(3,\)"),
        (lambda t: t.query(np.zeros((2, 4)), 2), r"got \(2, 4\)"),
        (lambda t: t.query([[0.0, math.inf, 0.0]], 2), "inf"),
        (lambda t: t.query_tree([[0.0, math.nan, 0.0]], 2), "nan"),
        (lambda t: t.query(np.zeros((1, 3)), 0), "k must be >= 1, got 0"),
        (lambda t: t.query(np.zeros((1, 3)), 2.5), "k must be an integer, got 2.5"),
        (lambda t: t.query(np.zeros((1, 3)), 2, -1.0), "radius must be a non-negative number"),
        (lambda t: t.query(np.zeros((1, 3)), 2, math.nan), "got nan"),
        (lambda t: t.leaf_of([5]), r"\[0, 1\), got range \[5, 5\]"),
        (lambda t: t.leaf_of([0.5]), "integers"),
        (lambda t: t.leaf_points(7), "7 is not a current leaf"),
        (lambda t: t.insert(["a", "b", "c"]), "numeric"),
    ],
)
def test_bad_input_raises_value_error_naming_the_value(call, message):
    tree = KDTree(3)
    tree.insert([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=message):
        call(tree)


@pytest.mark.parametrize(("dims", "bag_size"), [(0, 4), (3, 0), (2.0, 4), (True, 4)])
def test_bad_config_raises(dims, bag_size):
    with pytest.raises(ValueError, match="must be"):
        KDTreeConfig(dims, bag_size)
    with pytest.raises(ValueError, match="must be"):
        KDTree(dims, bag_size)
