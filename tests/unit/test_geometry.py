"""planner.geometry.polygons: polygon helpers, hull placement, hull fit and signed clearance."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest
import shapely
from shapely.geometry import MultiPolygon, Polygon, box

from fmus.params import load_vessel
from planner.errors import PlannerError
from planner.geometry.polygons import (
    Clearance,
    GeometryError,
    as_polygon,
    as_vertices,
    clip_convex,
    convex_pieces,
    free_space,
    halfspaces,
    hull_at_pose,
    hull_fit_headings,
    hull_polygon,
    is_convex,
    points_in_halfspaces,
    points_in_polygon,
    rotation,
    signed_area,
    signed_clearance,
)

MILLIAMPERE = load_vessel("milliampere").hull
CLIPPER = load_vessel("northern_clipper").hull
SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])


def square(cx, cy, side, angle=0.0):
    h = side / 2
    v = np.array([[-h, -h], [h, -h], [h, h], [-h, h]])
    return v @ rotation(angle).T + [cx, cy]


def blocked_set(harbor, obstacles):
    """Land and obstacles as one shapely geometry, for reference distances."""
    free = free_space(harbor, obstacles)
    return box(-1e4, -1e4, 1e4, 1e4).difference(free)


# --- polygons -----------------------------------------------------------------------------------------------


def test_as_vertices_drops_closing_vertex_and_reads_shapely():
    closed = np.vstack([SQUARE, SQUARE[:1]])
    assert as_vertices(closed).shape == (4, 2)
    assert as_vertices(Polygon(SQUARE)).shape == (4, 2)


@pytest.mark.parametrize("bad", [np.zeros((2, 2)), np.zeros((4, 3)), [[0, 0], [1, np.nan], [1, 1]]])
def test_as_vertices_rejects_bad_input(bad):
    with pytest.raises(GeometryError):
        as_vertices(bad)


def test_geometry_error_is_a_value_error_under_the_planner_root():
    assert issubclass(GeometryError, ValueError) and issubclass(GeometryError, PlannerError)


def test_as_polygon_rejects_self_intersection_with_reason():
    with pytest.raises(GeometryError, match="invalid"):
        as_polygon([[0, 0], [1, 1], [1, 0], [0, 1]])


def test_signed_area_orientation():
    assert signed_area(SQUARE) == pytest.approx(1.0)
    assert signed_area(SQUARE[::-1]) == pytest.approx(-1.0)


@pytest.mark.parametrize(
    "poly, convex",
    [
        (SQUARE, True),
        (SQUARE[::-1], True),
        ([[0, 0], [1, 0], [2, 0], [2, 1], [0, 1]], True),  # collinear vertex
        ([[0, 0], [2, 0], [1, 0.5], [2, 2], [0, 2]], False),  # reflex vertex
        ([(math.cos(4 * math.pi * k / 5), math.sin(4 * math.pi * k / 5)) for k in range(5)], False),  # star
        ([[0, 0], [1, 0], [2, 0]], False),  # no area
    ],
)
def test_is_convex(poly, convex):
    assert is_convex(poly) is convex


@pytest.mark.parametrize("poly", [SQUARE, SQUARE[::-1], MILLIAMPERE, CLIPPER, CLIPPER[::-1]])
def test_halfspaces_unit_outward_normals_either_orientation(poly):
    A, b = halfspaces(poly)
    assert A.shape == (len(poly), 2) and b.shape == (len(poly),)
    np.testing.assert_allclose(np.linalg.norm(A, axis=1), 1.0)
    v = as_vertices(poly)
    assert np.all(v @ A.T <= b + 1e-12)  # every vertex inside every half-plane
    # each edge line passes through two vertices
    assert np.all(np.sum(np.isclose(v @ A.T, b, atol=1e-9), axis=0) >= 2)
    centre = v.mean(axis=0)
    assert np.all(A @ centre < b)  # outward: the centroid is strictly inside
    ccw = halfspaces(v if signed_area(v) > 0 else v[::-1])
    rows = {tuple(np.round(r, 12)) for r in np.column_stack((A, b))}
    assert {tuple(np.round(r, 12)) for r in np.column_stack(ccw)} == rows


def test_halfspaces_merges_collinear_edges():
    A, b = halfspaces([[0, 0], [1, 0], [2, 0], [2, 1], [0, 1]])
    assert len(A) == 4


def test_halfspaces_names_the_reflex_vertex():
    with pytest.raises(GeometryError, match="vertex 2"):
        halfspaces([[0, 0], [2, 0], [1, 0.5], [2, 2], [0, 2]])


def test_points_in_halfspaces_and_polygon():
    A, b = halfspaces(SQUARE)
    pts = np.array([[0.5, 0.5], [1.0, 0.5], [1.5, 0.5]])
    np.testing.assert_array_equal(points_in_halfspaces(A, b, pts), [True, True, False])
    assert points_in_halfspaces(A, b, [0.2, 0.2]) is True
    ring = Polygon([[0, 0], [4, 0], [4, 4], [0, 4]], holes=[[[1, 1], [3, 1], [3, 3], [1, 3]]])
    np.testing.assert_array_equal(points_in_polygon(ring, [[0.5, 0.5], [2, 2], [4, 2]]), [True, False, True])
    np.testing.assert_array_equal(points_in_polygon(ring, [[4, 2]], boundary=False), [False])


# --- poses --------------------------------------------------------------------------------------------------


def test_rotation_is_eq_3_2_24():
    # Heading east (psi = pi/2): body x (forward) points along NED y (east).
    np.testing.assert_allclose(rotation(math.pi / 2) @ [1.0, 0.0], [0.0, 1.0], atol=1e-15)
    r = rotation(np.array([0.1, 0.2]))
    assert r.shape == (2, 2, 2)
    np.testing.assert_allclose(r[1], [[math.cos(0.2), -math.sin(0.2)], [math.sin(0.2), math.cos(0.2)]])


def test_hull_at_pose_single_and_batch_agree():
    etas = np.array([[10.0, 5.0, 0.3], [-2.0, 7.0, -2.0], [0.0, 0.0, math.pi]])
    batch = hull_at_pose(MILLIAMPERE, etas)
    assert batch.shape == (3, 4, 2)
    for k, eta in enumerate(etas):
        np.testing.assert_allclose(batch[k], hull_at_pose(MILLIAMPERE, eta))
        np.testing.assert_allclose(batch[k], MILLIAMPERE @ rotation(eta[2]).T + eta[:2])
    bow = hull_at_pose(CLIPPER, [100.0, 50.0, math.pi / 2])[0]
    np.testing.assert_allclose(bow, [100.0, 88.1], atol=1e-12)  # the bow points east
    assert hull_polygon(MILLIAMPERE, [0, 0, 1.0]).area == pytest.approx(5 * 2.8)


def test_hull_at_pose_rejects_bad_eta():
    with pytest.raises(GeometryError):
        hull_at_pose(MILLIAMPERE, [1.0, 2.0])


# --- sets ---------------------------------------------------------------------------------------------------


def test_free_space_area_and_split():
    harbor = [[0, 0], [100, 0], [100, 60], [0, 60]]
    obs = [square(50, 20, 10), square(20, 40, 6, 0.4)]
    free = free_space(harbor, obs)
    assert isinstance(free, Polygon)
    assert free.area == pytest.approx(6000 - 100 - 36)
    wall = [np.array([[40, -5], [50, -5], [50, 65], [40, 65]])]
    split = free_space(harbor, wall)
    assert isinstance(split, MultiPolygon) and len(split.geoms) == 2


def test_clip_convex_matches_shapely():
    rng = np.random.default_rng(3)
    base = square(0, 0, 10, 0.3)
    for _ in range(20):
        A = rng.normal(size=(3, 2))
        A /= np.linalg.norm(A, axis=1, keepdims=True)
        b = rng.uniform(-2, 4, size=3)
        out = clip_convex(base, A, b)
        ref = Polygon(base)
        for a, c in zip(A, b):
            n = a * 100
            t = np.array([-a[1], a[0]]) * 100
            p = a * c
            ref = ref.intersection(Polygon([p + t, p - t, p - t - n, p + t - n]))
        assert (Polygon(out).area if len(out) else 0.0) == pytest.approx(ref.area, abs=1e-9)


def test_convex_pieces_tile_a_non_convex_polygon_with_a_hole():
    poly = Polygon([[0, 0], [10, 0], [10, 3], [3, 3], [3, 10], [0, 10]], holes=[[[1, 1], [2, 1], [2, 2], [1, 2]]])
    pieces = convex_pieces(poly)
    assert all(is_convex(p) and signed_area(p) > 0 for p in pieces)
    polys = [Polygon(p) for p in pieces]
    assert sum(p.area for p in polys) == pytest.approx(poly.area)
    assert shapely.union_all(polys).symmetric_difference(poly).area < 1e-9
    assert len(pieces) <= 8  # merged, not left as triangles
    assert len(convex_pieces(square(0, 0, 2))) == 1


# --- hull fit -----------------------------------------------------------------------------------------------


def test_hull_fit_headings_corridor():
    A, b = halfspaces([[0, 0], [40, 0], [40, 4], [0, 4]])  # 40 m long, 4 m wide corridor along x
    fits = hull_fit_headings(MILLIAMPERE, A, b, [0.0, math.pi / 2, math.pi, 0.1, 0.3])
    # 5 x 2.8 m fits along; across, or 0.3 rad off (needs 5 sin + 2.8 cos = 4.15 m), it does not
    np.testing.assert_array_equal(fits, [True, False, True, True, False])
    assert not hull_fit_headings(MILLIAMPERE, *halfspaces([[0, 0], [40, 0], [40, 2.5], [0, 2.5]])).any()
    assert hull_fit_headings(MILLIAMPERE, *halfspaces(square(0, 0, 6))).all()  # 6 m square > 5.74 m diagonal
    assert not hull_fit_headings(CLIPPER, *halfspaces([[0, 0], [400, 0], [400, 12], [0, 12]])).any()


# --- clearance ----------------------------------------------------------------------------------------------


def _random_poses(rng, n, lo, hi):
    x, y = rng.uniform(lo[0], hi[0], n), rng.uniform(lo[1], hi[1], n)
    return np.column_stack([x, y, rng.uniform(-math.pi, math.pi, n)])


@pytest.mark.parametrize(
    "harbor, obstacles",
    [
        (
            [[0, 0], [100, 0], [100, 60], [0, 60]],
            [square(50, 12, 10), square(42, 30, 10, 0.4), [[70, 40], [80, 45], [72, 52]]],
        ),
        (
            Polygon(
                [[0, 0], [100, 0], [100, 60], [0, 60], [0, 32], [30, 32], [30, 28], [0, 28]],
                holes=[[[70, 10], [75, 10], [75, 14], [70, 14]]],
            ),
            [square(50, 45, 8, 0.7)],
        ),
    ],
    ids=["convex-harbor", "pier-and-island"],
)
def test_clearance_matches_shapely(harbor, obstacles):
    rng = np.random.default_rng(0)
    etas = _random_poses(rng, 3000, (-5, -5), (105, 65))
    got = Clearance.from_map(harbor, obstacles)(MILLIAMPERE, etas)
    polys = np.array([hull_polygon(MILLIAMPERE, e) for e in etas])
    land = blocked_set(harbor, obstacles)
    ref = shapely.distance(polys, land)
    overlap = shapely.area(shapely.intersection(polys, land))
    clear = got > 1e-9
    np.testing.assert_allclose(got[clear], ref[clear], atol=1e-9)
    np.testing.assert_array_equal(got < -1e-9, overlap > 1e-9)
    assert (got < 0).sum() > 100 and clear.sum() > 100


def test_clearance_penetration_depth_and_contact():
    harbor = [[0, 0], [100, 0], [100, 60], [0, 60]]
    clear = Clearance.from_map(harbor, [[[40, 20], [50, 20], [50, 30], [40, 30]]])
    assert clear(MILLIAMPERE, [45, 15, 0]) == pytest.approx(20 - 16.4)  # 3.6 m south of the obstacle
    assert clear(MILLIAMPERE, [45, 25, 0]) == pytest.approx(-6.4)  # inside: shortest way out is 6.4 m
    assert clear(MILLIAMPERE, [45, 18.6, 0]) == pytest.approx(0.0, abs=1e-12)  # touching
    assert clear(MILLIAMPERE, [1.0, 30.0, math.pi / 2]) == pytest.approx(-0.4)  # 0.4 m past the quay line
    block = [[[40, 20], [50, 20], [50, 30], [40, 30]]]
    assert signed_clearance(MILLIAMPERE, [45, 15, 0], harbor, block) == pytest.approx(3.6)


def test_clearance_handles_thousands_of_poses_at_once():
    rng = np.random.default_rng(1)
    harbor = [[0, 0], [200, 0], [200, 150], [0, 150]]
    centres = zip(rng.uniform(10, 190, 10), rng.uniform(10, 140, 10), rng.uniform(0, 3, 10))
    obstacles = [square(x, y, 8, a) for x, y, a in centres]
    clear = Clearance.from_map(harbor, obstacles)
    etas = _random_poses(rng, 5000, (0, 0), (200, 150))
    out = clear(MILLIAMPERE, etas)
    assert out.shape == (5000,)
    np.testing.assert_allclose(out[:50], [clear(MILLIAMPERE, e) for e in etas[:50]], atol=1e-9)
