"""Seeded harbors for ``berth bench``: five classes of docking problem per vessel, each checked passable for the
hull before it is used, each turned into a scenario with a shipped scenario's settings.

Frame: x north, y east (m), as every scenario. The harbor is a rectangle of the vessel's size (its two far
corners cut off at random, so it stays convex and method ``direct`` can run in it); the quay is the edge
x = 0 and the dock lies alongside it (heading east, the shipped scenarios' quay offset); the start lies in the
northern part with a random heading. The classes differ in the obstacles (convex polygons, as the scenario
format requires):

``open``       none;
``blocked``    1-3 obstacles straddling the straight line start -> dock, water around them;
``cluttered``  many small obstacles scattered between start and quay;
``wall``       a wall across the whole harbor (tilted up to 10 deg) with one gap 1.3-2 hull beams wide;
``trap``       a U-shaped obstacle opening north, away from the dock: either the start is inside the U
               (``start_inside``) or the U sits on the line from the start to the dock (``between``).

Reproducible: the harbor of (vessel, class, seed) is drawn with ``numpy.random.default_rng`` seeded by
(vessel index, class index, seed, attempt). Attempt 0 is tried first; a draw that fails a check (an obstacle
out of the harbor, a hull placement the scenario validation refuses, a harbor not passable) is redrawn with the
next attempt, so the same key always gives the same harbor.

Passable (``passability``): the free water, the harbor eroded and the obstacles dilated by the hull's
half-beam plus a margin of a tenth of a beam, must hold the start and dock positions in one connected piece;
the start and dock hull placements themselves are checked by ``messages.scenario`` validation. This is the
necessary condition for a hull moving beam-on through a passage; it does not prove the vessel can turn.
"""
from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon
from shapely.geometry.polygon import orient

from messages.errors import ScenarioError
from messages.scenario import Scenario, scenario_from_dict

from .errors import BenchError

__all__ = ["CLASSES", "VESSELS", "VesselSpec", "SPECS", "Harbor", "generate", "harbor_set", "counts_per_class",
           "passability", "passable", "scenario_dict", "scenario", "hull_of", "MAX_ATTEMPTS"]

ROOT = Path(__file__).resolve().parents[2]
"""The Berth checkout (as ``berth.api.ROOT``): holds scenarios/ and fmus/data/."""
CLASSES = ("open", "blocked", "cluttered", "wall", "trap")
VESSELS = ("milliampere", "northern_clipper")
MAX_ATTEMPTS = 200
"""Draws tried per (vessel, class, seed) before giving up (measured over seeds 0-199 of every class: the
first draw is used for 1,998 of the 2,000 keys, the second for the other two)."""
GAP_BEAMS = (1.3, 2.0)
"""The wall's gap, in hull beams."""
MARGIN_BEAMS = 0.1
"""The passability check's margin on top of the half-beam, in hull beams."""

Point2 = tuple[float, float]
Pose = tuple[float, float, float]


@dataclass(frozen=True)
class VesselSpec:
    """How big the harbors of one vessel are and what goes in them (metres)."""

    model: str
    """messages.scenario vessel model."""
    base_scenario: str
    """The shipped scenario (relative to the checkout) whose settings every harbor of this vessel runs with."""
    length_m: float
    """Harbor extent north (x), m."""
    width_m: float
    """Harbor extent east (y), m."""
    quay_offset_m: float
    """Water between the docked hull's side and the quay, m (the shipped scenario's)."""
    blocked_size_m: tuple[float, float]
    """Diameter range of a ``blocked`` obstacle, m."""
    clutter_size_m: tuple[float, float]
    """Diameter range of a ``cluttered`` obstacle, m."""
    clutter_count: tuple[int, int]
    """Range of the number of ``cluttered`` obstacles."""
    wall_thickness_m: tuple[float, float]
    trap_inner_width_m: tuple[float, float]
    """Inside width of the U (across its opening), m: room for the hull to turn (> its length)."""
    trap_inner_depth_m: tuple[float, float]
    trap_thickness_m: tuple[float, float]


SPECS = {
    # scenarios/milliampere_obstacles_closed_loop.toml: 100 x 60 m, 10 m obstacles, dock 1.0 m off the quay
    "milliampere": VesselSpec(
        model="milliampere", base_scenario="scenarios/milliampere_obstacles_closed_loop.toml",
        length_m=100.0, width_m=60.0, quay_offset_m=1.0,
        blocked_size_m=(8.0, 14.0), clutter_size_m=(2.5, 6.0), clutter_count=(12, 20),
        wall_thickness_m=(2.0, 4.0), trap_inner_width_m=(11.0, 16.0), trap_inner_depth_m=(10.0, 15.0),
        trap_thickness_m=(1.5, 3.0)),
    # scenarios/clipper_obstacles_open_loop.toml's settings (it is 450 x 250 m with 40-50 m obstacles, dock 5 m
    # off the quay); 600 x 400 m leaves a 76 m hull room to go round a U and through a wall's gap.
    "northern_clipper": VesselSpec(
        model="northern_clipper", base_scenario="scenarios/clipper_obstacles_open_loop.toml",
        length_m=600.0, width_m=400.0, quay_offset_m=5.0,
        blocked_size_m=(45.0, 80.0), clutter_size_m=(18.0, 40.0), clutter_count=(12, 20),
        wall_thickness_m=(12.0, 24.0), trap_inner_width_m=(115.0, 150.0), trap_inner_depth_m=(110.0, 150.0),
        trap_thickness_m=(12.0, 24.0)),
}


@dataclass(frozen=True)
class Harbor:
    """One generated harbor: the geometry, the poses, and how it was drawn."""

    vessel: str
    klass: str
    """One of CLASSES."""
    seed: int
    attempt: int
    """The draw that passed the checks (0 = the first)."""
    polygon: tuple[Point2, ...]
    """Water area, CCW, m."""
    quay: tuple[int, int]
    """The two polygon vertices bounding the quay (the edge x = 0)."""
    obstacles: tuple[tuple[Point2, ...], ...]
    """Convex obstacle outlines, CCW, m."""
    start: Pose
    dock: Pose
    gap_m: float | None = None
    """``wall``: the gap's width, m (the distance between the two wall pieces)."""
    variant: str = ""
    """``trap``: start_inside | between."""
    notes: tuple[str, ...] = field(default=(), compare=False)

    @property
    def name(self) -> str:
        return f"bench_{self.vessel}_{self.klass}_{self.seed}"

    @property
    def key(self) -> tuple[str, str, int]:
        return (self.vessel, self.klass, self.seed)


class _Redraw(Exception):
    """This draw is unusable: try the next attempt."""


# ---------------------------------------------------------------------------------------------------------
# Geometry helpers
# ---------------------------------------------------------------------------------------------------------
@lru_cache(maxsize=None)
def hull_of(vessel: str) -> np.ndarray:
    """The body-frame hull vertices of ``vessel`` (fmus/data/<vessel>.toml), (n, 2) m."""
    from fmus.params import load_vessel

    hull = np.asarray(load_vessel(vessel).hull, dtype=float)
    hull.setflags(write=False)
    return hull


def _beam(vessel: str) -> float:
    hull = hull_of(vessel)
    return float(hull[:, 1].max() - hull[:, 1].min())


def _hull_polygon(vessel: str, pose: Pose) -> Polygon:
    x, y, psi = pose
    c, s = math.cos(psi), math.sin(psi)
    return Polygon([(x + c * bx - s * by, y + s * bx + c * by) for bx, by in hull_of(vessel)])


def _clean(pts: Iterable[Point2], snap: dict[int, float] | None = None) -> tuple[Point2, ...]:
    """A convex CCW outline, rounded to the millimetre, without (nearly) collinear vertices; ``snap`` sets a
    coordinate (0 = x, 1 = y) that lies on a harbor edge exactly, so the outline stays inside the harbor."""
    hull = orient(Polygon(list(pts)).convex_hull, sign=1.0)
    if hull.geom_type != "Polygon" or hull.area <= 0:
        raise _Redraw("degenerate obstacle")
    coords = [(round(x, 3), round(y, 3)) for x, y in hull.exterior.coords[:-1]]
    out = []
    for p in coords:
        q = list(p)
        for axis, value in (snap or {}).items():
            if abs(q[axis] - value) < 1e-3:
                q[axis] = value
        out.append((q[0], q[1]))
    changed = True
    while changed and len(out) > 3:
        changed = False
        for i in range(len(out)):
            (x0, y0), (x1, y1), (x2, y2) = out[i - 1], out[i], out[(i + 1) % len(out)]
            a, b = math.hypot(x1 - x0, y1 - y0), math.hypot(x2 - x1, y2 - y1)
            cross = (x1 - x0) * (y2 - y1) - (y1 - y0) * (x2 - x1)
            if a < 1e-3 or b < 1e-3 or cross / (a * b) < 1e-3:  # a turn of under ~0.06 deg
                del out[i]
                changed = True
                break
    if len(out) < 3:
        raise _Redraw("degenerate obstacle")
    for i in range(len(out)):
        (x0, y0), (x1, y1), (x2, y2) = out[i - 1], out[i], out[(i + 1) % len(out)]
        if (x1 - x0) * (y2 - y1) - (y1 - y0) * (x2 - x1) <= 1e-9:
            raise _Redraw("obstacle not strictly convex after rounding")
    return tuple(out)


def _blob(rng: np.random.Generator, centre: Point2, diameter: float) -> tuple[Point2, ...]:
    """A random convex polygon of 4-7 vertices about ``centre``, about ``diameter`` across."""
    k = int(rng.integers(4, 8))
    phase = rng.uniform(0.0, 2 * math.pi)
    angles = phase + 2 * math.pi * (np.arange(k) + rng.uniform(-0.3, 0.3, k)) / k
    radii = 0.5 * diameter * rng.uniform(0.75, 1.0, k)
    return _clean((centre[0] + r * math.cos(a), centre[1] + r * math.sin(a)) for a, r in zip(angles, radii))


def _rotated_box(x0: float, x1: float, y0: float, y1: float, angle: float, origin: Point2) -> list[Point2]:
    c, s = math.cos(angle), math.sin(angle)
    return [(origin[0] + c * x - s * y, origin[1] + s * x + c * y) for x, y in ((x0, y0), (x1, y0), (x1, y1), (x0, y1))]


def _harbor_outline(rng: np.random.Generator, spec: VesselSpec) -> tuple[tuple[Point2, ...], tuple[int, int]]:
    """The spec's rectangle with each far corner cut off with probability 1/2 (legs 5-20 % of the width)."""
    L, W = spec.length_m, spec.width_m
    pts: list[Point2] = [(0.0, 0.0)]
    if rng.random() < 0.5:
        a, b = (float(v) for v in rng.uniform(0.05, 0.2, 2) * W)
        pts += [(round(L - a, 3), 0.0), (L, round(b, 3))]
    else:
        pts.append((L, 0.0))
    if rng.random() < 0.5:
        a, b = (float(v) for v in rng.uniform(0.05, 0.2, 2) * W)
        pts += [(L, round(W - b, 3)), (round(L - a, 3), W)]
    else:
        pts.append((L, W))
    pts.append((0.0, W))
    return tuple(pts), (len(pts) - 1, 0)


def _dock_pose(rng: np.random.Generator, spec: VesselSpec) -> Pose:
    half_beam = 0.5 * _beam(spec.model)
    return (round(spec.quay_offset_m + half_beam, 3), round(float(rng.uniform(0.15, 0.85)) * spec.width_m, 3),
            round(math.pi / 2, 5))


def _start_pose(rng: np.random.Generator, spec: VesselSpec) -> Pose:
    return (round(float(rng.uniform(0.78, 0.9)) * spec.length_m, 3),
            round(float(rng.uniform(0.2, 0.8)) * spec.width_m, 3), round(float(rng.uniform(-math.pi, math.pi)), 5))


# ---------------------------------------------------------------------------------------------------------
# The classes
# ---------------------------------------------------------------------------------------------------------
@dataclass
class _Draw:
    polygon: tuple[Point2, ...]
    quay: tuple[int, int]
    start: Pose
    dock: Pose
    obstacles: list[tuple[Point2, ...]] = field(default_factory=list)
    gap_m: float | None = None
    variant: str = ""


def _open(rng: np.random.Generator, spec: VesselSpec) -> _Draw:
    polygon, quay = _harbor_outline(rng, spec)
    return _Draw(polygon, quay, _start_pose(rng, spec), _dock_pose(rng, spec))


def _fits(candidate: Polygon, placed: Sequence[Polygon], clearance: float) -> bool:
    return all(candidate.distance(p) >= clearance for p in placed)


def _blocked(rng: np.random.Generator, spec: VesselSpec) -> _Draw:
    d = _open(rng, spec)
    beam = _beam(spec.model)
    start, dock = np.array(d.start[:2]), np.array(d.dock[:2])
    line = LineString([tuple(start), tuple(dock)])
    along = (dock - start) / np.linalg.norm(dock - start)
    across = np.array([-along[1], along[0]])
    k = int(rng.integers(1, 4))
    placed: list[Polygon] = []
    for i in range(k):
        t = 0.3 + 0.4 * (i + rng.uniform(0.2, 0.8)) / k
        size = float(rng.uniform(*spec.blocked_size_m))
        centre = start + t * (dock - start) + across * rng.uniform(-0.2, 0.2) * size
        pts = _blob(rng, (float(centre[0]), float(centre[1])), size)
        poly = Polygon(pts)
        if poly.intersects(line) and _fits(poly, placed, 1.5 * beam):
            placed.append(poly)
            d.obstacles.append(pts)
    if not d.obstacles:
        raise _Redraw("no obstacle on the line")
    return d


def _cluttered(rng: np.random.Generator, spec: VesselSpec) -> _Draw:
    d = _open(rng, spec)
    beam = _beam(spec.model)
    L, W = spec.length_m, spec.width_m
    n = int(rng.integers(spec.clutter_count[0], spec.clutter_count[1] + 1))
    keep_clear = [_hull_polygon(spec.model, d.start).buffer(beam), _hull_polygon(spec.model, d.dock).buffer(beam)]
    placed: list[Polygon] = []
    for _ in range(30 * n):
        if len(placed) == n:
            break
        size = float(rng.uniform(*spec.clutter_size_m))
        centre = (float(rng.uniform(0.15, 0.75)) * L, float(rng.uniform(0.05, 0.95)) * W)
        pts = _blob(rng, centre, size)
        poly = Polygon(pts)
        if _fits(poly, placed, 0.5 * beam) and not any(poly.intersects(k) for k in keep_clear):
            placed.append(poly)
            d.obstacles.append(pts)
    if len(placed) < spec.clutter_count[0]:
        raise _Redraw("too few obstacles placed")
    return d


def _wall(rng: np.random.Generator, spec: VesselSpec, gap_beams: float | None = None) -> _Draw:
    d = _open(rng, spec)
    beam = _beam(spec.model)
    L, W = spec.length_m, spec.width_m
    gap = (float(rng.uniform(*GAP_BEAMS)) if gap_beams is None else gap_beams) * beam
    thick = float(rng.uniform(*spec.wall_thickness_m))
    tilt = math.radians(float(rng.uniform(-10.0, 10.0)))
    centre = np.array([float(rng.uniform(0.4, 0.6)) * L, float(rng.uniform(0.15 * W + gap / 2, 0.85 * W - gap / 2))])
    along = np.array([math.sin(tilt), math.cos(tilt)])  # runs east, tilted
    normal = np.array([math.cos(tilt), -math.sin(tilt)])
    pieces = []
    for side, edge_y in ((-1.0, 0.0), (1.0, W)):
        pts = []
        for a in (-thick / 2, thick / 2):
            base = centre + a * normal
            s_edge = (edge_y - base[1]) / along[1]
            end = base + s_edge * along
            pts += [tuple(base + side * gap / 2 * along), (float(end[0]), edge_y)]
        pieces.append(_clean(pts, snap={1: edge_y}))
    d.obstacles += pieces
    if gap > 0:
        d.gap_m = round(Polygon(pieces[0]).distance(Polygon(pieces[1])), 4)
        if gap_beams is None and not GAP_BEAMS[0] <= d.gap_m / beam <= GAP_BEAMS[1]:
            raise _Redraw("gap out of range after rounding")
    return d


def _trap(rng: np.random.Generator, spec: VesselSpec) -> _Draw:
    d = _open(rng, spec)
    L, W = spec.length_m, spec.width_m
    w_in = float(rng.uniform(*spec.trap_inner_width_m))
    d_in = float(rng.uniform(*spec.trap_inner_depth_m))
    t = float(rng.uniform(*spec.trap_thickness_m))
    turn = math.radians(float(rng.uniform(-15.0, 15.0)))
    inside = rng.random() < 0.5
    if inside:
        d.variant = "start_inside"
        bottom = (float(rng.uniform(0.35, 0.55)) * L, float(rng.uniform(0.3, 0.7)) * W)
    else:
        d.variant = "between"
        x_bottom = float(rng.uniform(0.28, 0.4)) * L
        (sx, sy), (dx, dy) = d.start[:2], d.dock[:2]
        x_mid = x_bottom + t + d_in / 2
        y_line = dy + (sy - dy) * (x_mid - dx) / (sx - dx)
        bottom = (x_bottom, y_line + float(rng.uniform(-0.15, 0.15)) * w_in)
    half = w_in / 2
    for box in ((0.0, t, -half - t, half + t), (0.0, t + d_in, -half - t, -half), (0.0, t + d_in, half, half + t)):
        d.obstacles.append(_clean(_rotated_box(*box, turn, bottom)))
    c, s = math.cos(turn), math.sin(turn)
    mx, my = t + d_in / 2, 0.0
    inner = (bottom[0] + c * mx - s * my, bottom[1] + s * mx + c * my)
    if inside:
        d.start = (round(inner[0], 3), round(inner[1], 3), d.start[2])
    else:
        u = Polygon(d.obstacles[0]).union(Polygon(d.obstacles[1])).union(Polygon(d.obstacles[2]))
        if not LineString([d.start[:2], d.dock[:2]]).intersects(u) or d.start[0] < u.bounds[2] + hull_of(
                spec.model)[:, 0].max():
            raise _Redraw("the U is not between start and dock")
    return d


_DRAW = {"open": _open, "blocked": _blocked, "cluttered": _cluttered, "wall": _wall, "trap": _trap}


# ---------------------------------------------------------------------------------------------------------
# Checks
# ---------------------------------------------------------------------------------------------------------
def passability(h: Harbor) -> str | None:
    """Why the hull cannot get from the start to the dock of ``h`` (None: it can, by this check).

    The free water is the harbor eroded, and every obstacle dilated, by the half-beam plus MARGIN_BEAMS beams:
    the positions the hull's centre can take beam-on. Start and dock must lie in one connected piece of it.
    """
    beam = _beam(h.vessel)
    r = 0.5 * beam + MARGIN_BEAMS * beam
    water = Polygon(h.polygon).buffer(-r)
    if h.obstacles:
        water = water.difference(shapely.union_all([Polygon(o) for o in h.obstacles]).buffer(r))
    pieces = list(getattr(water, "geoms", [water]))
    start, dock = Point(h.start[:2]), Point(h.dock[:2])
    home = [p for p in pieces if p.covers(start)]
    if not home:
        return (f"the start ({h.start[0]:g}, {h.start[1]:g}) is within {r:.2f} m (half-beam + margin) of land or an "
                "obstacle")
    if not home[0].covers(dock):
        if not any(p.covers(dock) for p in pieces):
            return f"the dock ({h.dock[0]:g}, {h.dock[1]:g}) is within {r:.2f} m of land or an obstacle"
        return (f"no passage at least {2 * r:.2f} m wide (beam + 2 x margin) joins the start and the dock: the "
                "obstacles close the way")
    return None


def passable(h: Harbor) -> bool:
    """The hull can get from start to dock by ``passability``'s check."""
    return passability(h) is None


# ---------------------------------------------------------------------------------------------------------
# Scenarios
# ---------------------------------------------------------------------------------------------------------
@lru_cache(maxsize=None)
def _base(vessel: str) -> dict[str, Any]:
    path = ROOT / SPECS[vessel].base_scenario
    with open(path, "rb") as fh:
        return tomllib.load(fh)


def scenario_dict(h: Harbor) -> dict[str, Any]:
    """The scenario of ``h`` as plain data: the vessel's shipped scenario (``VesselSpec.base_scenario``) with
    only name, description, harbor, obstacles, start and dock replaced."""
    d = copy.deepcopy(_base(h.vessel))
    variant = f" ({h.variant})" if h.variant else ""
    d["name"] = h.name
    d["description"] = (f"berth bench: {h.klass}{variant} harbor, seed {h.seed}, for the {h.vessel}; settings of "
                        f"{SPECS[h.vessel].base_scenario}")
    d["harbor"] = {"polygon": [list(p) for p in h.polygon], "quay": list(h.quay)}
    d["obstacles"] = [{"name": f"{h.klass}{i}", "polygon": [list(p) for p in ob]} for i, ob in enumerate(h.obstacles)]
    d["start"] = dict(d.get("start", {}), pose=list(h.start))
    d["dock"] = dict(d.get("dock", {}), pose=list(h.dock))
    return d


def scenario(h: Harbor) -> Scenario:
    """The validated scenario of ``h`` (``messages.scenario.scenario_from_dict``)."""
    return scenario_from_dict(scenario_dict(h), f"bench:{h.name}")


# ---------------------------------------------------------------------------------------------------------
# Generation
# ---------------------------------------------------------------------------------------------------------
def _check_key(vessel: str, klass: str, seed: int) -> None:
    if vessel not in SPECS:
        raise BenchError(f"vessel {vessel!r}: use one of {', '.join(VESSELS)}")
    if klass not in _DRAW:
        raise BenchError(f"harbor class {klass!r}: use one of {', '.join(CLASSES)}")
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise BenchError(f"seed {seed!r}: use a whole number >= 0")


def _attempt(vessel: str, klass: str, seed: int, attempt: int, **options: Any) -> Harbor | str:
    """Draw ``attempt`` of (vessel, klass, seed): the Harbor, or why it was refused."""
    rng = np.random.default_rng([VESSELS.index(vessel), CLASSES.index(klass), int(seed), attempt])
    spec = SPECS[vessel]
    try:
        d = _DRAW[klass](rng, spec, **options)
    except _Redraw as exc:
        return str(exc)
    def plain(pts):
        return tuple((float(x), float(y)) for x, y in pts)

    h = Harbor(vessel=vessel, klass=klass, seed=int(seed), attempt=attempt, polygon=plain(d.polygon), quay=d.quay,
               obstacles=tuple(plain(o) for o in d.obstacles), start=tuple(map(float, d.start)),
               dock=tuple(map(float, d.dock)), gap_m=d.gap_m, variant=d.variant)
    try:
        scenario(h)
    except ScenarioError as exc:
        return str(exc)
    return passability(h) or h


def generate(vessel: str, klass: str, seed: int) -> Harbor:
    """The harbor of (vessel, class, seed): the first attempt that validates as a scenario and is passable."""
    _check_key(vessel, klass, seed)
    reasons: dict[str, int] = {}
    for attempt in range(MAX_ATTEMPTS):
        out = _attempt(vessel, klass, seed, attempt)
        if isinstance(out, Harbor):
            return out
        why = out.split(": ", 1)[-1][:80]
        reasons[why] = reasons.get(why, 0) + 1
    refused = "; ".join(f"{n} x {why}" for why, n in list(reasons.items())[:3])
    raise BenchError(f"no usable {klass} harbor for the {vessel} with seed {seed} in {MAX_ATTEMPTS} attempts "
                     f"(refused: {refused}); try another seed")


def counts_per_class(classes: Sequence[str], total: int | None = None, per_class: int | None = None) -> dict[str, int]:
    """How many harbors of each class: ``per_class`` each, or ``total`` spread over the classes (the first ones
    get one more when it does not divide)."""
    if (total is None) == (per_class is None):
        raise BenchError("give either a total number of harbors or a number per class")
    if per_class is not None:
        if per_class < 1:
            raise BenchError(f"harbors per class = {per_class}: use at least 1")
        return {c: per_class for c in classes}
    if total < 1:
        raise BenchError(f"harbors = {total}: use at least 1")
    q, r = divmod(total, len(classes))
    return {c: q + (i < r) for i, c in enumerate(classes) if q + (i < r) > 0}


def harbor_set(vessel: str, classes: Sequence[str] = CLASSES, total: int | None = None, per_class: int | None = None,
               seed: int = 0) -> list[Harbor]:
    """The harbors of a sweep: for each class its count (``counts_per_class``) of seeds seed, seed + 1, ..."""
    for c in classes:
        _check_key(vessel, c, seed)
    counts = counts_per_class(classes, total, per_class)
    return [generate(vessel, c, seed + i) for c in classes for i in range(counts.get(c, 0))]
