"""berth bench's seeded harbors: reproducible per (vessel, class, seed), valid scenarios, passable for the hull,
the wall's one gap 1.3-2 beams wide; a closed wall and a closed U are caught by the passability check."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from shapely.geometry import LineString, Polygon

from berth.bench import CLASSES, VESSELS, generate, harbor_set, passability, passable, scenario, scenario_dict
from berth.bench.errors import BenchError
from berth.bench.harbors import SPECS, _wall, counts_per_class, hull_of
from messages.scenario import load_scenario

SEEDS = range(6)


def _beam(vessel: str) -> float:
    hull = hull_of(vessel)
    return float(hull[:, 1].max() - hull[:, 1].min())


@pytest.mark.parametrize("vessel", VESSELS)
@pytest.mark.parametrize("klass", CLASSES)
def test_same_seed_same_harbor_other_seed_another(vessel, klass):
    a, b = generate(vessel, klass, 3), generate(vessel, klass, 3)
    assert a == b
    assert scenario_dict(a) == scenario_dict(b)
    others = [generate(vessel, klass, s) for s in (4, 5)]
    for o in others:
        assert (o.start, o.dock, o.obstacles, o.polygon) != (a.start, a.dock, a.obstacles, a.polygon)


@pytest.mark.parametrize("vessel", VESSELS)
@pytest.mark.parametrize("klass", CLASSES)
def test_every_harbor_is_a_valid_passable_scenario(vessel, klass):
    base = load_scenario(SPECS[vessel].base_scenario)
    for seed in SEEDS:
        h = generate(vessel, klass, seed)
        assert passability(h) is None, (h.name, passability(h))
        sc = scenario(h)
        assert sc.name == h.name
        # only harbor, obstacles, start, dock, name (and description) differ from the shipped scenario
        assert (sc.vessel, sc.planner, sc.control, sc.run, sc.environment) == \
               (base.vessel, base.planner, base.control, base.run, base.environment)
        assert dataclasses.replace(sc.dock, pose=base.dock.pose) == base.dock
        harbor = Polygon(h.polygon)
        assert harbor.convex_hull.area == pytest.approx(harbor.area)  # convex: method direct runs there too
        assert (klass == "open") == (len(h.obstacles) == 0)


@pytest.mark.parametrize("vessel", VESSELS)
def test_class_geometry(vessel):
    beam = _beam(vessel)
    for seed in SEEDS:
        blocked = generate(vessel, "blocked", seed)
        line = LineString([blocked.start[:2], blocked.dock[:2]])
        assert all(Polygon(o).intersects(line) for o in blocked.obstacles)

        wall = generate(vessel, "wall", seed)
        assert len(wall.obstacles) == 2
        gap = Polygon(wall.obstacles[0]).distance(Polygon(wall.obstacles[1]))
        assert 1.3 <= gap / beam <= 2.0, gap / beam
        assert gap == pytest.approx(wall.gap_m, abs=1e-3)
        harbor = Polygon(wall.polygon)
        pieces = Polygon(wall.obstacles[0]).union(Polygon(wall.obstacles[1]))
        west, east = sorted(wall.obstacles, key=lambda o: min(p[1] for p in o))
        assert min(p[1] for p in west) == 0.0 and max(p[1] for p in east) == SPECS[vessel].width_m  # wall to wall
        assert harbor.difference(pieces.buffer(gap / 2 + 1e-6)).geom_type == "MultiPolygon"  # the gap is the one way

        trap = generate(vessel, "trap", seed)
        assert trap.variant in ("start_inside", "between") and len(trap.obstacles) == 3
        u = Polygon(trap.obstacles[0]).union(Polygon(trap.obstacles[1])).union(Polygon(trap.obstacles[2]))
        if trap.variant == "start_inside":
            assert u.convex_hull.contains(Polygon(trap.obstacles[0]).centroid)
            assert u.convex_hull.buffer(1e-6).contains(LineString([trap.start[:2], u.centroid.coords[0]]))
        else:
            assert LineString([trap.start[:2], trap.dock[:2]]).intersects(u)
        assert u.centroid.x > trap.dock[0]  # the U opens north, away from the quay at x = 0


def test_closed_wall_and_closed_trap_are_not_passable():
    wall = generate("milliampere", "wall", 0)
    x0, x1 = min(p[0] for o in wall.obstacles for p in o), max(p[0] for o in wall.obstacles for p in o)
    closed = dataclasses.replace(wall, obstacles=(((x0, 0.0), (x1, 0.0), (x1, 60.0), (x0, 60.0)),))
    assert not passable(closed)
    assert "no passage" in passability(closed)

    narrow = _wall(np.random.default_rng(0), SPECS["milliampere"], gap_beams=0.9)  # a gap narrower than the hull
    assert Polygon(narrow.obstacles[0]).distance(Polygon(narrow.obstacles[1])) < _beam("milliampere")
    assert not passable(dataclasses.replace(wall, obstacles=tuple(narrow.obstacles)))

    trap = next(t for t in (generate("milliampere", "trap", s) for s in range(20)) if t.variant == "start_inside")
    axis = np.array(trap.start[:2]) - np.array(Polygon(trap.obstacles[0]).centroid.coords[0])  # bottom -> opening
    tops = [p for arm in trap.obstacles[1:] for p in sorted(arm, key=lambda q: -np.dot(q, axis))[:2]]
    lid = tuple(Polygon(tops).convex_hull.exterior.coords[:-1])  # a bar across the arms' ends closes the U
    boxed = dataclasses.replace(trap, obstacles=trap.obstacles + (lid,))
    assert not passable(boxed)
    assert "no passage" in passability(boxed)  # the start itself is clear: it is boxed in


def test_counts_and_errors():
    assert counts_per_class(CLASSES, total=10) == {c: 2 for c in CLASSES}
    assert counts_per_class(CLASSES, total=7) == {"open": 2, "blocked": 2, "cluttered": 1, "wall": 1, "trap": 1}
    assert counts_per_class(("wall",), per_class=3) == {"wall": 3}
    hs = harbor_set("milliampere", ("open", "trap"), total=3, seed=5)
    assert [(h.klass, h.seed) for h in hs] == [("open", 5), ("open", 6), ("trap", 5)]
    with pytest.raises(BenchError, match="harbor class 'maze'"):
        generate("milliampere", "maze", 0)
    with pytest.raises(BenchError, match="vessel 'ferry'"):
        generate("ferry", "open", 0)
    assert math.isclose(generate("milliampere", "open", 0).dock[2], math.pi / 2, abs_tol=1e-4)
