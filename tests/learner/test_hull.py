"""Independent variable hull (section 4.6.3) on hand-made point sets and against the formula."""

from __future__ import annotations

import numpy as np
import pytest

from learner.hull import HullResult, independent_variable_hull, inside_hull


def hull_of(points: np.ndarray, queries: np.ndarray, mask: np.ndarray | None = None) -> HullResult:
    """The hull of one point set (k, d) tested at several queries (m, d)."""
    m = len(queries)
    neighbours = np.broadcast_to(points, (m, *points.shape))
    full_mask = None if mask is None else np.broadcast_to(mask, (m, len(points)))
    return independent_variable_hull(neighbours, full_mask, queries)


def test_agrees_with_the_hat_matrix_formula_in_raw_coordinates() -> None:
    rng = np.random.default_rng(0)
    x = rng.random((25, 10, 3))
    queries = rng.random((25, 3)) * 1.4 - 0.2
    result = independent_variable_hull(x, None, queries)
    for i in range(25):
        design = np.column_stack([x[i], np.ones(10)])  # X as printed: uncentred rows [x, 1]
        inverse = np.linalg.inv(design.T @ design)
        hat_diagonal = np.einsum("ki,ij,kj->k", design, inverse, design)  # v_ii of V
        query = np.append(queries[i], 1.0)
        assert result.leverage[i] == pytest.approx(query @ inverse @ query, rel=1e-9)
        assert result.max_leverage[i] == pytest.approx(hat_diagonal.max(), rel=1e-9)
        assert result.inside[i] == (query @ inverse @ query <= hat_diagonal.max())
    np.testing.assert_array_equal(result.ridge, 0.0)
    assert 0 < result.inside.sum() < 25  # the check exercised both answers


def test_square_corners_give_the_circle_through_them() -> None:
    corners = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    queries = np.array([[0.5, 0.5], [1.2, 0.5], [1.25, 0.5], [3.0, 3.0]])
    result = hull_of(corners, queries)
    # Four corners: leverage = 1/4 + |x - centre|^2, every v_ii = 3/4, so the hull is the disc
    # of radius sqrt(1/2) through the corners; it bulges past the square's sides.
    expected = 0.25 + ((queries - 0.5) ** 2).sum(axis=1)
    np.testing.assert_allclose(result.leverage, expected)
    np.testing.assert_allclose(result.max_leverage, 0.75)
    np.testing.assert_array_equal(result.inside, [True, True, False, False])


def test_a_segment_in_one_dimension_is_its_own_hull() -> None:
    points = np.linspace(0.0, 1.0, 5)[:, None]
    queries = np.array([[0.0], [0.3], [0.5], [1.0], [-0.05], [1.05], [4.0]])
    assert inside_hull(*_broadcast(points, queries)).tolist() == [
        True,
        True,
        True,
        True,  # the end points themselves are on the boundary and accepted
        False,
        False,
        False,
    ]


def test_collinear_points_in_two_dimensions_use_the_ridge() -> None:
    t = np.linspace(0.0, 1.0, 6)
    points = np.column_stack([t, 2.0 * t + 1.0])  # one line: X^T X is singular
    queries = np.array(
        [
            [0.5, 2.0],  # on the line, inside the span
            [0.1, 1.2],  # on the line, inside the span
            [1.5, 4.0],  # on the line, beyond its end
            [0.5, 2.01],  # just off the line
            [0.5, 5.0],  # far off the line
        ]
    )
    result = hull_of(points, queries)
    assert (result.ridge > 0).all() and np.isfinite(result.ridge).all()
    np.testing.assert_array_equal(result.inside, [True, True, False, False, False])


def test_the_c_shape_accepts_its_empty_mouth() -> None:
    # Figure 4.11: data on a "C" (a band of radii 0.8 to 1, open to the right between
    # angles -45 and 45 degrees). The elliptic hull covers the empty inside and mouth of the C;
    # this is the known weakness of section 4.6.3, asserted here so that it stays documented.
    angles = np.linspace(np.pi / 4, 7 * np.pi / 4, 20)
    radii = np.array([0.8, 1.0])
    points = (radii[:, None, None] * np.stack([np.cos(angles), np.sin(angles)], axis=-1)).reshape(
        -1, 2
    )
    mouth, hollow, far = [0.7, 0.0], [0.0, 0.0], [3.0, 0.0]
    result = hull_of(points, np.array([mouth, hollow, far]))
    nearest = np.linalg.norm(points[None] - np.array([mouth, hollow])[:, None], axis=2).min(1)
    assert (nearest > 0.5).all()  # no data anywhere near the mouth or the hollow
    np.testing.assert_array_equal(result.inside, [True, True, False])


def test_padded_slots_do_not_count() -> None:
    rng = np.random.default_rng(1)
    points = rng.random((6, 2))
    queries = rng.random((8, 2)) * 2 - 0.5
    padded = np.vstack([points, [[np.nan, np.nan], [100.0, 100.0]]])  # garbage in two slots
    mask = np.array([True] * 6 + [False, False])
    plain = hull_of(points, queries)
    masked = hull_of(padded, queries, mask)
    np.testing.assert_allclose(masked.leverage, plain.leverage)
    np.testing.assert_allclose(masked.max_leverage, plain.max_leverage)
    np.testing.assert_array_equal(masked.inside, plain.inside)


def test_shapes_and_bad_input() -> None:
    result = independent_variable_hull(np.zeros((1, 1, 3)), None, np.zeros((1, 3)))
    assert result.inside.shape == result.leverage.shape == result.ridge.shape == (1,)
    assert result.inside[0]  # a query on its only neighbour
    with pytest.raises(ValueError, match="queries"):
        inside_hull(np.zeros((2, 4, 3)), None, np.zeros((2, 2)))
    with pytest.raises(ValueError, match="neighbour_x has a non-finite value"):
        inside_hull(np.full((2, 4, 3), np.nan), None, np.zeros((2, 3)))
    with pytest.raises(ValueError, match="no real neighbour"):
        inside_hull(np.zeros((2, 4, 3)), np.zeros((2, 4), dtype=bool), np.zeros((2, 3)))


def _broadcast(points: np.ndarray, queries: np.ndarray):
    """(neighbour_x, mask, queries) for one point set shared by every query."""
    return np.broadcast_to(points, (len(queries), *points.shape)), None, queries
