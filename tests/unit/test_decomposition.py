"""planner.method_a.decomposition: the tangential decomposition of method A (thesis 3.2.3, eq. 3.2.18, Algorithm 2)."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest
from shapely.geometry import Polygon

from planner.geometry.polygons import GeometryError, is_convex, points_in_halfspaces, rotation, signed_area
from planner.method_a.decomposition import Decomposition, coverage, decompose, verify_region


def square(cx, cy, side, angle=0.0):
    h = side / 2
    v = np.array([[-h, -h], [h, -h], [h, h], [-h, h]])
    return v @ rotation(angle).T + [cx, cy]


def regular(cx, cy, r, n, angle=0.0):
    t = angle + 2 * math.pi * np.arange(n) / n
    return np.column_stack([cx + r * np.cos(t), cy + r * np.sin(t)])


def random_obstacles(seed, n, width, height, side=(6.0, 16.0), gap=1.0):
    """``n`` squares at random positions and angles, at least ``gap`` metres apart (deterministic)."""
    rng = np.random.default_rng(seed)
    obs: list[np.ndarray] = []
    while len(obs) < n:
        o = square(rng.uniform(5, width - 5), rng.uniform(5, height - 5), rng.uniform(*side), rng.uniform(0, math.pi))
        if all(Polygon(o).distance(Polygon(q)) > gap for q in obs):
            obs.append(o)
    return obs


MA_HARBOR = [[0, 0], [100, 0], [100, 60], [0, 60]]  # thesis 4.2: ~100 m north x 60 m east, quay at x = 0
PIER_HARBOR = Polygon(
    [[0, 0], [100, 0], [100, 60], [0, 60], [0, 32], [30, 32], [30, 28], [0, 28]],
    holes=[[[70, 10], [75, 10], [75, 14], [70, 14]]],
)
CLIPPER_HARBOR = [[0, 0], [450, 0], [450, 250], [0, 250]]  # thesis 4.1: ~400 m transit

SCENARIOS = {
    "thesis-4.2-three-squares": (MA_HARBOR, [square(50, 12, 10), square(42, 30, 10), square(55, 47, 10)]),
    "squares-at-angles": (MA_HARBOR, [square(50, 12, 10, 0.5), square(42, 30, 10, 0.2), square(55, 47, 10, -0.7)]),
    "convex-polygons": (MA_HARBOR, [regular(30, 15, 6, 3, 0.2), regular(60, 40, 7, 6), [[70, 8], [85, 12], [80, 20]]]),
    "stacked-fig-3.2.6": (MA_HARBOR, [square(30, 30, 10), square(55, 25, 8), square(75, 36, 8)]),
    "pier-and-island": (PIER_HARBOR, [square(50, 12, 10), square(60, 45, 8, 0.4)]),
    "clipper-4.1": (CLIPPER_HARBOR, [square(220, 125, 40), square(150, 50, 40), square(300, 200, 40, 0.3)]),
    "ten-random": ([[0, 0], [200, 0], [200, 150], [0, 150]], random_obstacles(1, 10, 200, 150)),
}


@pytest.fixture(scope="module", params=sorted(SCENARIOS))
def scenario(request) -> tuple[object, list, Decomposition]:
    harbor, obstacles = SCENARIOS[request.param]
    return harbor, obstacles, decompose(harbor, obstacles)


def test_regions_are_convex_obstacle_free_and_inside_the_harbor(scenario):
    harbor, obstacles, dec = scenario
    h = Polygon(harbor) if not isinstance(harbor, Polygon) else harbor
    assert dec.regions and dec.n_rejected == 0
    for r in dec.regions:
        assert is_convex(r.vertices) and signed_area(r.vertices) > 0
        assert verify_region(r.vertices, harbor, obstacles) is None
        poly = r.polygon
        assert poly.difference(h).area < 1e-6
        assert max(poly.intersection(Polygon(o)).area for o in obstacles) < 1e-6
        np.testing.assert_allclose(np.linalg.norm(r.A, axis=1), 1.0)
        assert np.all(points_in_halfspaces(r.A, r.b, r.vertices, 1e-9))


def test_no_region_is_contained_in_another(scenario):
    _, _, dec = scenario
    for i, a in enumerate(dec.regions):
        for j, b in enumerate(dec.regions):
            if i != j:
                assert not np.all(points_in_halfspaces(b.A, b.b, a.vertices, 1e-7)), (i, j)


def test_tangent_regions_alone_cover_the_free_space(scenario):
    harbor, obstacles, _ = scenario
    dec = decompose(harbor, obstacles, fill_gaps=False)
    assert dec.n_fill == 0
    assert coverage(dec, margin=0.5) > 0.95
    assert decompose(harbor, obstacles).coverage(0.5) >= coverage(dec, margin=0.5)


def test_every_region_overlaps_another(scenario):
    _, _, dec = scenario
    polys = [r.polygon for r in dec.regions]
    for i, p in enumerate(polys):
        assert max(p.intersection(q).area for j, q in enumerate(polys) if j != i) > 1.0


def test_gap_fill_completes_coverage_in_dense_scenarios():
    harbor = [[0, 0], [100, 0], [100, 100], [0, 100]]
    fills = 0
    for seed in range(8):
        obstacles = random_obstacles(100 + seed, 12, 100, 100)
        dec = decompose(harbor, obstacles)
        fills += dec.n_fill
        assert dec.coverage(0.5) > 0.999
        assert dec.coverage(0.5) >= decompose(harbor, obstacles, fill_gaps=False).coverage(0.5)
        assert all(verify_region(r.vertices, harbor, obstacles) is None for r in dec.regions)
        assert all(r.source[0] == -1 for r in dec.regions[len(dec.regions) - dec.n_fill :])
        for i, a in enumerate(dec.regions):
            others = [b for j, b in enumerate(dec.regions) if j != i]
            assert not any(np.all(points_in_halfspaces(b.A, b.b, a.vertices, 1e-7)) for b in others)
    assert fills > 0  # these layouts leave diagonal gaps that no tangent region covers


def test_single_obstacle_gives_the_four_half_planes_of_eq_3_2_18():
    obstacle = square(50, 30, 10)
    dec = decompose(MA_HARBOR, [obstacle])
    areas = sorted(round(r.area, 6) for r in dec.regions)
    # beyond each edge line: x > 55, x < 45 (100 m x 60 m harbor); y > 35, y < 25
    assert areas == sorted([45 * 60.0, 45 * 60.0, 25 * 100.0, 25 * 100.0])
    assert dec.n_candidates == 4 and all(r.source[2] == 0 for r in dec.regions)


def test_algorithm_2_makes_the_strip_bounded_by_the_opposite_side_tangent():
    # Obstacle 1 north of obstacle 0 (Fig. 3.2.6): beyond obstacle 0's north edge (x = 35) the strip up to
    # obstacle 1's south edge (x = 60) must be a region, bounded by the opposite-side tangent.
    harbor, obstacles = MA_HARBOR, [square(30, 30, 10), square(65, 28, 10)]
    dec = decompose(harbor, obstacles)
    strip = Polygon([[35, 0], [60, 0], [60, 60], [35, 60]])
    assert any(r.polygon.symmetric_difference(strip).area < 1e-6 for r in dec.regions)
    # each tangent makes at most n_o + 1 candidates
    assert max(r.source[2] for r in dec.regions) <= len(obstacles) - 1


def test_rotated_obstacle_tangents_follow_the_edges():
    angle = 0.4
    obstacle = square(50, 30, 10, angle)
    dec = decompose(MA_HARBOR, [obstacle])
    normals = {round(math.atan2(n[1], n[0]) % (math.pi / 2), 9) for r in dec.regions for n in r.A}
    assert round(angle % (math.pi / 2), 9) in normals


def test_no_obstacles_gives_the_harbor():
    dec = decompose(MA_HARBOR)
    assert len(dec.regions) == 1 and dec.regions[0].area == pytest.approx(6000.0)
    pier = decompose(PIER_HARBOR)  # land inside the convex hull is treated as obstacles
    assert pier.coverage(0.5) > 0.99 and all(verify_region(r.vertices, PIER_HARBOR) is None for r in pier.regions)
    assert any(label.startswith("land") for label in pier.blocker_labels)


def test_overlapping_obstacles_and_a_wall_stay_valid():
    wall = [np.array([[40, -5], [50, -5], [50, 35], [40, 35]]), np.array([[38, 30], [52, 30], [52, 65], [38, 65]])]
    dec = decompose(MA_HARBOR, wall)
    assert all(verify_region(r.vertices, MA_HARBOR, wall) is None for r in dec.regions)
    north, south = Polygon([[50, 0], [100, 0], [100, 60], [50, 60]]), Polygon([[0, 0], [40, 0], [40, 60], [0, 60]])
    for r in dec.regions:  # no region reaches across the wall
        assert r.polygon.intersection(north).area < 1e-6 or r.polygon.intersection(south).area < 1e-6
    assert dec.coverage(0.5) > 0.99


def test_non_convex_obstacle_is_split():
    ell = [[40, 20], [60, 20], [60, 25], [45, 25], [45, 40], [40, 40]]
    dec = decompose(MA_HARBOR, [ell])
    assert len([lab for lab in dec.blocker_labels if lab.startswith("obstacle 0")]) == 2
    assert all(verify_region(r.vertices, MA_HARBOR, [ell]) is None for r in dec.regions)
    assert dec.coverage(0.5) > 0.99


def test_invalid_harbor_raises_geometry_error():
    with pytest.raises(GeometryError, match="invalid"):
        decompose([[0, 0], [10, 10], [10, 0], [0, 10]], [])


def test_verify_region_reports_the_reason():
    assert "obstacle 0" in verify_region([[40, 0], [60, 0], [60, 60], [40, 60]], MA_HARBOR, [square(50, 30, 10)])
    assert "leaves the harbor" in verify_region([[90, 0], [110, 0], [110, 10], [90, 10]], MA_HARBOR)
    assert "convex" in verify_region([[0, 0], [20, 0], [10, 5], [20, 20], [0, 20]], MA_HARBOR)


def test_recorder_arrays():
    dec = decompose(*SCENARIOS["thesis-4.2-three-squares"])
    verts = dec.region_vertices()
    assert len(verts) == len(dec.regions) and all(v.ndim == 2 and v.shape[1] == 2 for v in verts)


def test_ten_obstacles_decompose_deterministically():
    harbor = [[0, 0], [200, 0], [200, 150], [0, 150]]
    obstacles = random_obstacles(7, 10, 200, 150)
    a, b = decompose(harbor, obstacles), decompose(harbor, obstacles)
    assert len(a.regions) == len(b.regions) > 10
    for ra, rb in zip(a.regions, b.regions):
        np.testing.assert_array_equal(ra.vertices, rb.vertices)
