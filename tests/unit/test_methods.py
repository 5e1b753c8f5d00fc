"""Planning methods' own geometry: the direct method's obstacle-free convex set."""
from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import Point, Polygon

from planner.errors import PlannerConfigError
from planner.direct import obstacle_free_convex_set
from planner.geometry.polygons import is_convex


def square(cx, cy, a=5.0, angle=0.0):
    c, s = np.cos(angle), np.sin(angle)
    pts = np.array([[-a, -a], [a, -a], [a, a], [-a, a]])
    return pts @ np.array([[c, s], [-s, c]]) + [cx, cy]


HARBOR = np.array([[0, 0], [100, 0], [100, 60], [0, 60]], float)


@pytest.mark.parametrize("seed", range(20))
def test_convex_set_is_obstacle_free_and_holds_the_point(seed):
    rng = np.random.default_rng(seed)
    obstacles = [square(*rng.uniform([10, 10], [90, 50]), rng.uniform(2, 6), rng.uniform(0, 1.5)) for _ in range(4)]
    polys = [Polygon(o) for o in obstacles]
    while True:
        p = rng.uniform([1, 1], [99, 59])
        if not any(q.buffer(0.5).contains(Point(p)) for q in polys):
            break
    region = obstacle_free_convex_set(HARBOR, obstacles, p)
    r = Polygon(region)
    assert is_convex(region)
    assert r.buffer(1e-9).contains(Point(p))
    assert Polygon(HARBOR).buffer(1e-9).contains(r)
    for q in polys:
        assert r.intersection(q).area < 1e-6


def test_no_obstacles_gives_the_harbor():
    np.testing.assert_allclose(obstacle_free_convex_set(HARBOR, [], (10, 10)), HARBOR)


def test_point_inside_an_obstacle_is_an_error():
    with pytest.raises(PlannerConfigError, match="inside an obstacle"):
        obstacle_free_convex_set(HARBOR, [square(50, 30)], (50, 30))
