"""Method A's route: region graph, A* route, waypoints over the tangential decomposition (thesis 3.2.3, 3.2.5, 3.2.7).

Graph (thesis "Graph and waypoint generation"). Nodes are the regions S_{k,s} of ``method_a.decomposition``;
two regions are joined when they overlap, O_ij = S_i ∩ S_j (a convex polygon). Each overlap carries the weight
of eq. 3.2.19, ``w = 1 - |3 Â(S_b)^2 / (Â(O_ij) + eps)|`` with areas normalised by the largest overlap. An
overlap is dropped as an edge when ``w < 0`` (the thesis rule: too small for the hull) or when the hull cannot
be placed inside it at any heading (``geometry.polygons.hull_fit_headings``, 5 degree steps). The second test is
the one that matters for large hulls: eq. 3.2.19 compares areas only, and with a large harbor the largest overlap
makes ``Â(S_b)^2`` tiny, so a long 12 m wide strip passes it although an 18 m wide hull cannot enter it
(thesis 4.4.1). The fit test is also exactly what the switching rule below needs: the hull must be inside an
overlap at the moment of switching.

Cost. Eq. 3.2.19 is a goodness in (-inf, 1], not a cost, and A* needs non-negative costs. The route is a
polyline start -> overlap centroids -> dock, and its cost is

    distance_weight * (polyline length)
    + sum over intermediate waypoints of [ waypoint_penalty_m + overlap_penalty_m * (1 - w) ],

all in metres. The length term is what a shortest route means; the per-waypoint term stands for the
stop-and-go each waypoint causes (thesis 4.1.1, 4.2.1; default one hull length); the overlap term prefers
large overlaps as eq. 3.2.19 intends (0 for the largest, up to one hull length for the smallest kept).
``PathCost.hop_count()`` gives the thesis's own criterion, the number of waypoints. Because the length of a
leg depends on where the previous leg ended, A* runs on the line graph whose nodes are the directed
overlaps ("entering S_j from S_i through O_ij"), with virtual start and goal nodes. The heuristic is
``distance_weight * |p - p_dock|``: every leg costs at least its straight length, so it is admissible and
consistent, and the route is optimal over all sequences of overlapping regions.

Waypoints and their regions (eq. 3.2.25, 3.2.33e). For the region path r_0 .. r_m (r_0 holds the start hull,
r_m the dock hull) the waypoints are the centroids of O_{r_0 r_1}, ..., O_{r_{m-1} r_m}, then the dock pose:
m + 1 waypoints. Waypoint j has the heading of the leg to waypoint j + 1 (the dock keeps its own heading).
The OCP towards waypoint j constrains the hull to region r_j, which contains both where the vessel is when it
starts tracking waypoint j (the start, or the overlap O_{r_{j-1} r_j} where it switched) and waypoint j itself
(O_{r_j r_{j+1}} ⊂ r_j, or the dock for j = m). Switching (thesis 3.2.7): the vessel moves on from waypoint j
to j + 1 as soon as it is inside O_{r_j r_{j+1}}, the overlap holding waypoint j. Given the hull (a pose or
world hull vertices) that means the whole hull, so the next OCP starts feasible; given only a position, the
position.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
from shapely.geometry import Point

from ..geometry.polygons import (
    GeometryError,
    _area,
    _clip,
    as_vertices,
    hull_at_pose,
    hull_fit_headings,
    is_convex,
    points_in_halfspaces,
    signed_area,
)
from ..geometry.search import astar
from .decomposition import Decomposition, Region, decompose

__all__ = [
    "Overlap",
    "PathCost",
    "RegionPlan",
    "active_waypoint",
    "overlap_weights",
    "plan_region_path",
    "region_overlaps",
]


@dataclass(frozen=True)
class PathCost:
    """Cost of a waypoint route for A* (see the module docstring). All terms are non-negative."""

    distance_weight: float = 1.0
    """Cost per metre of the start -> waypoints -> dock polyline (dimensionless)."""
    waypoint_penalty_m: float | None = None
    """Cost of each intermediate waypoint, metres; None means the hull length."""
    overlap_penalty_m: float | None = None
    """Cost per unit of (1 - w) of the overlap holding a waypoint (w of eq. 3.2.19), metres; None = hull length."""

    def __post_init__(self) -> None:
        for name in ("distance_weight", "waypoint_penalty_m", "overlap_penalty_m"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"PathCost.{name} must be a finite number >= 0, got {value!r}")

    @classmethod
    def hop_count(cls) -> PathCost:
        """The thesis criterion (4.2.1): fewest waypoints, nothing else."""
        return cls(distance_weight=0.0, waypoint_penalty_m=1.0, overlap_penalty_m=0.0)

    def resolved(self, hull_length: float) -> tuple[float, float, float]:
        """(distance weight, waypoint penalty m, overlap penalty m) with the None defaults filled in."""
        wp = hull_length if self.waypoint_penalty_m is None else self.waypoint_penalty_m
        ov = hull_length if self.overlap_penalty_m is None else self.overlap_penalty_m
        return self.distance_weight, wp, ov


@dataclass(frozen=True, eq=False)
class Overlap:
    """The overlap O_ij = S_i ∩ S_j of two regions (thesis Figure 3.2.5)."""

    regions: tuple[int, int]
    """Indices (i, j), i < j, into the decomposition's regions."""
    vertices: np.ndarray = field(repr=False)
    """Vertices, counter-clockwise, (k, 2), metres."""
    A: np.ndarray = field(repr=False)
    """Unit outward normals, (m, 2): the overlap is ``A p <= b``."""
    b: np.ndarray = field(repr=False)
    """Offsets, (m,), metres."""
    area: float
    """Area, m^2."""
    centroid: np.ndarray = field(repr=False)
    """Area centroid (x, y), metres: the waypoint position if the route passes here."""
    weight: float
    """Eq. 3.2.19 weight (<= 1; negative means too small for the hull)."""
    hull_fits: bool
    """Whether the hull fits inside the overlap at some heading (5 degree steps)."""
    dropped: str
    """Why this overlap is not a graph edge; empty when it is one."""

    @property
    def kept(self) -> bool:
        """True if the overlap is an edge of the region graph."""
        return not self.dropped


@dataclass(frozen=True, eq=False)
class RegionPlan:
    """Method A's route: regions, overlaps, the graph, the region path and the waypoints."""

    decomposition: Decomposition = field(repr=False)
    """The tangential decomposition the plan was made on."""
    hull: np.ndarray = field(repr=False)
    """Body-frame hull vertices, (n, 2), metres."""
    eta0: np.ndarray = field(repr=False)
    """Initial pose [x, y, psi] (m, m, rad)."""
    eta_d: np.ndarray = field(repr=False)
    """Dock pose [x, y, psi] (m, m, rad)."""
    overlaps: tuple[Overlap, ...] = field(repr=False)
    """Every overlap of positive area, kept or dropped."""
    no_path: bool
    """True when no route exists; ``reason`` says why. Path and waypoints are then empty."""
    reason: str
    """Why there is no path; with a path, notes such as "the start hull is inside no single region" (or empty)."""
    path: tuple[int, ...]
    """Region indices r_0 .. r_m from the start region to the dock region."""
    path_overlaps: tuple[int, ...]
    """Indices into ``overlaps`` of O_{r_j r_{j+1}}, one per intermediate waypoint (length m)."""
    waypoints: np.ndarray = field(repr=False)
    """Waypoint poses [x, y, psi], (m + 1, 3): overlap centroids with the heading of travel, then the dock."""
    cost: float
    """A* cost of the route (PathCost units: metres)."""
    start_regions: tuple[int, ...]
    """Regions holding the start hull (or the start position if none holds the hull)."""
    goal_regions: tuple[int, ...]
    """Regions holding the dock hull (or the dock position if none holds the hull)."""
    cost_model: PathCost = field(repr=False)
    """The cost the route minimises."""

    @property
    def regions(self) -> tuple[Region, ...]:
        """The decomposition's regions (graph nodes)."""
        return self.decomposition.regions

    @property
    def waypoint_regions(self) -> tuple[int, ...]:
        """Region constraining the OCP towards each waypoint (eq. 3.2.25): region ``path[j]`` for waypoint j."""
        return self.path

    @property
    def waypoint_halfspaces(self) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
        """(A, b) of the region constraining each waypoint's OCP, ``A (R1(psi) v + p) <= b`` (eq. 3.2.33e)."""
        return tuple((self.regions[r].A, self.regions[r].b) for r in self.path)

    @property
    def waypoint_polygons(self) -> tuple[np.ndarray, ...]:
        """Vertices of the region constraining each waypoint's OCP, (k, 2) each."""
        return tuple(self.regions[r].vertices for r in self.path)

    @property
    def edges(self) -> np.ndarray:
        """Graph edges as region index pairs, (E, 2) int (kept overlaps only)."""
        e = [o.regions for o in self.overlaps if o.kept]
        return np.asarray(e, dtype=int).reshape(-1, 2)

    @property
    def edge_weights(self) -> np.ndarray:
        """Eq. 3.2.19 weight of each graph edge, (E,), aligned with ``edges``."""
        return np.asarray([o.weight for o in self.overlaps if o.kept], dtype=float)

    @property
    def region_vertex_lists(self) -> list[np.ndarray]:
        """Vertices of every region, (k, 2) each, metres (for recording)."""
        return [r.vertices for r in self.regions]

    @property
    def overlap_vertex_lists(self) -> list[np.ndarray]:
        """Vertices of every kept overlap (graph edge), (k, 2) each, aligned with ``edges``."""
        return [o.vertices for o in self.overlaps if o.kept]

    @property
    def edge_segments(self) -> np.ndarray:
        """Segments between centroids of kept overlaps sharing a region, (K, 2, 2): the graph A* searched."""
        by_region: dict[int, list[int]] = {}
        for k, o in enumerate(self.overlaps):
            if o.kept:
                for r in o.regions:
                    by_region.setdefault(r, []).append(k)
        segs = []
        for ks in by_region.values():
            for a in range(len(ks)):
                for b in range(a + 1, len(ks)):
                    segs.append((self.overlaps[ks[a]].centroid, self.overlaps[ks[b]].centroid))
        return np.asarray(segs, dtype=float).reshape(-1, 2, 2)

    @property
    def route_points(self) -> np.ndarray:
        """Start position followed by the waypoint positions, (m + 2, 2), metres (empty without a path)."""
        if self.no_path:
            return np.zeros((0, 2))
        return np.vstack([self.eta0[:2], self.waypoints[:, :2]])


def overlap_weights(overlap_areas, hull_area: float, eps: float = 1e-6) -> np.ndarray:
    """Eq. 3.2.19: ``1 - |3 Â(S_b)^2 / (Â(O_ij) + eps)|``, areas normalised by the largest overlap area.

    ``overlap_areas`` in m^2, ``hull_area`` in m^2; ``eps > 0`` avoids division by zero. Returns one weight
    per overlap (<= 1; negative means the overlap is too small for the hull).
    """
    a = np.asarray(overlap_areas, dtype=float)
    if a.size == 0:
        return a.copy()
    amax = float(a.max())
    if amax <= 0.0:
        return np.full(a.shape, -np.inf)
    return 1.0 - np.abs(3.0 * (hull_area / amax) ** 2 / (a / amax + eps))


def region_overlaps(
    regions: Sequence[Region],
    hull,
    *,
    eps: float = 1e-6,
    headings=None,
    area_tol: float = 1e-6,
    margin: float = 0.0,
) -> tuple[Overlap, ...]:
    """All overlaps of positive area (> ``area_tol`` m^2) between ``regions``, with weights and drop reasons.

    ``hull``: body-frame vertices (n, 2), metres. ``eps``: the constant of eq. 3.2.19. ``headings``: the
    headings (rad) tried by the fit test, default every 5 degrees. ``margin`` (m): the fit test asks the hull to
    fit with this much to spare on every edge (method A asks for its switching margin: in a tighter overlap no
    goal pose exists at which the switching rule fires).
    """
    v = as_vertices(hull)
    hull_area = abs(signed_area(v))
    r_out = float(np.max(np.linalg.norm(v, axis=1)))
    w_min = _min_width([tuple(p) for p in (v if signed_area(v) > 0 else v[::-1])])
    boxes = [(*r.vertices.min(axis=0).tolist(), *r.vertices.max(axis=0).tolist()) for r in regions]
    rows = [list(zip(r.A[:, 0].tolist(), r.A[:, 1].tolist(), r.b.tolist())) for r in regions]
    raw = []
    for i in range(len(regions)):
        ax0, ay0, ax1, ay1 = boxes[i]
        base = [tuple(p) for p in regions[i].vertices.tolist()]
        for j in range(i + 1, len(regions)):
            bx0, by0, bx1, by1 = boxes[j]
            if ax0 >= bx1 or bx0 >= ax1 or ay0 >= by1 or by0 >= ay1:
                continue
            poly = base
            for nx, ny, c in rows[j]:
                poly = _clip(poly, nx, ny, c, 1e-12)
                if len(poly) < 3:
                    break
            if len(poly) >= 3 and _area(poly) > area_tol:
                raw.append(((i, j), poly))
    weights = overlap_weights([_area(p) for _, p in raw], hull_area, eps)
    out = []
    for ((i, j), poly), w in zip(raw, weights):
        verts = np.asarray(poly, dtype=float)
        A, b = _halfspaces_ccw(poly)
        cx, cy, area = _centroid(poly)
        fits = _hull_fits(v, poly, A, b - margin, (cx, cy), r_out, w_min + 2.0 * margin, headings)
        if w < 0.0:
            why = f"eq. 3.2.19 weight {w:.3g} < 0: overlap of {area:.3g} m^2 too small for a {hull_area:.3g} m^2 hull"
        elif not fits:
            why = "the hull does not fit inside the overlap at any heading" + (
                f" with {margin:.2f} m to spare" if margin > 0 else "")
        else:
            why = ""
        out.append(Overlap((i, j), verts, A, b, area, np.array([cx, cy]), float(w), bool(fits), why))
    return tuple(out)


def plan_region_path(
    harbor,
    obstacles: Iterable,
    hull,
    eta0,
    eta_d,
    *,
    cost: PathCost = PathCost(),
    decomposition: Decomposition | None = None,
    eps: float = 1e-6,
    headings=None,
    tol: float = 1e-6,
    fit_margin: float = 0.0,
) -> RegionPlan:
    """Method A's route from ``eta0`` to the dock pose ``eta_d`` (thesis 3.2.3): regions, graph, A*, waypoints.

    ``harbor``/``obstacles``: polygons, metres (ignored when ``decomposition`` is given, e.g. to replan on
    the same map). ``hull``: body-frame vertices (n, 2). ``eta0``, ``eta_d``: [x, y, psi] (m, m, rad).
    ``cost``: see ``PathCost``. ``eps``: eq. 3.2.19 constant. ``headings``: fit-test headings (rad).
    ``tol``: containment tolerance, metres. ``fit_margin``: an overlap is a graph edge only if the hull fits in
    it with this much to spare (``region_overlaps``). A blocked harbor is not an error: the result has
    ``no_path=True`` and a ``reason``.
    """
    v = as_vertices(hull)
    if not is_convex(v):
        raise GeometryError("hull must be a convex polygon (the set S_b of thesis 3.2.5); use its convex hull")
    eta0 = _pose(eta0, "eta0")
    eta_d = _pose(eta_d, "eta_d")
    dec = decompose(harbor, obstacles) if decomposition is None else decomposition
    regions = dec.regions
    overlaps = region_overlaps(regions, v, eps=eps, headings=headings, margin=fit_margin)
    hull_length = float(np.ptp(v[:, 0]))
    dw, wp_pen, ov_pen = cost.resolved(hull_length)

    def fail(reason: str, starts=(), goals=()) -> RegionPlan:
        return RegionPlan(dec, v, eta0, eta_d, overlaps, True, reason, (), (), np.zeros((0, 3)), math.inf,
                          tuple(starts), tuple(goals), cost)

    starts, start_note = _holding(regions, v, eta0, tol, "start")
    goals, goal_note = _holding(regions, v, eta_d, tol, "dock")
    if not starts:
        return fail(f"the start pose {eta0.tolist()} is in no obstacle-free region (inside an obstacle or outside "
                    "the harbor)", starts, goals)
    if not goals:
        return fail(f"the dock pose {eta_d.tolist()} is in no obstacle-free region (inside an obstacle or outside "
                    "the harbor)", starts, goals)

    adj: dict[int, list[tuple[int, int]]] = {}
    for k, o in enumerate(overlaps):
        if o.kept:
            i, j = o.regions
            adj.setdefault(i, []).append((k, j))
            adj.setdefault(j, []).append((k, i))
    goal_set, p0, pd = set(goals), eta0[:2], eta_d[:2]
    # Plain floats in the search loop: numpy scalars cost microseconds per arc here.
    xy = [tuple(map(float, o.centroid)) for o in overlaps]
    x0, y0, xd, yd = float(p0[0]), float(p0[1]), float(pd[0]), float(pd[1])
    penalty = [wp_pen + ov_pen * (1.0 - o.weight) for o in overlaps]
    START, GOAL = ("start",), ("goal",)
    hypot = math.hypot

    def heuristic(node) -> float:
        if node == GOAL:
            return 0.0
        x, y = (x0, y0) if node == START else xy[node[0]]
        return dw * hypot(x - xd, y - yd)

    def neighbours(node):
        if node == START:
            (x, y), frm, regs = (x0, y0), None, starts
        else:
            k, j = node
            (x, y), frm, regs = xy[k], k, (j,)
        for r in regs:
            if r in goal_set:
                yield GOAL, dw * hypot(xd - x, yd - y)
            for k2, nxt in adj.get(r, ()):
                if k2 != frm:
                    cx, cy = xy[k2]
                    yield (k2, nxt), dw * hypot(cx - x, cy - y) + penalty[k2]

    found = astar(neighbours, START, GOAL, heuristic)
    if found is None:
        return fail(_no_route_reason(dec, overlaps, p0, pd), starts, goals)
    nodes, total = found
    legs = nodes[1:-1]
    if legs:
        first = legs[0]
        i, j = overlaps[first[0]].regions
        path = [i if first[1] == j else j] + [nxt for _, nxt in legs]
    else:
        path = [next(r for r in starts if r in goal_set)]
    pts = [p0] + [overlaps[k].centroid for k, _ in legs] + [pd]
    waypoints = []
    for n in range(1, len(pts) - 1):
        d = pts[n + 1] - pts[n]
        if np.hypot(*d) <= tol:
            d = pts[n] - pts[n - 1]
        psi = math.atan2(d[1], d[0]) if np.hypot(*d) > tol else float(eta_d[2])
        waypoints.append([pts[n][0], pts[n][1], psi])
    waypoints.append(eta_d.tolist())
    notes = "; ".join(n for n in (start_note, goal_note) if n)
    return RegionPlan(dec, v, eta0, eta_d, overlaps, False, notes, tuple(path), tuple(k for k, _ in legs),
                      np.asarray(waypoints, dtype=float), float(total), tuple(starts), tuple(goals), cost)


def active_waypoint(plan: RegionPlan, position_or_hull, current_index: int, tol: float = 1e-6) -> int:
    """Index of the waypoint to track after the switching rule of thesis 3.2.7.

    While the vessel is inside the overlap holding the current waypoint, move on to the next; the dock
    (last waypoint) is never left. ``position_or_hull`` is a position ``[x, y]`` (the point must be inside),
    a pose ``[x, y, psi]`` (the plan's hull at that pose must be inside), or world hull vertices ``(n, 2)``,
    n >= 3 (all inside). ``tol`` in metres. Returns ``current_index`` unchanged for a plan without a path.
    """
    if current_index < 0:
        raise ValueError(f"current_index must be >= 0, got {current_index}")
    if plan.no_path:
        return current_index
    q = np.asarray(position_or_hull, dtype=float)
    if q.shape == (2,):
        pts = q[None, :]
    elif q.shape == (3,):
        pts = hull_at_pose(plan.hull, q)
    elif q.ndim == 2 and q.shape[1] == 2 and len(q) >= 3:
        pts = q
    else:
        raise ValueError(f"position_or_hull must be [x, y], [x, y, psi] or (n, 2) hull vertices, got shape {q.shape}")
    idx = min(current_index, len(plan.waypoints) - 1)
    while idx < len(plan.path_overlaps):
        o = plan.overlaps[plan.path_overlaps[idx]]
        if not np.all(points_in_halfspaces(o.A, o.b, pts, tol)):
            break
        idx += 1
    return idx


def _no_route_reason(dec: Decomposition, overlaps: Sequence[Overlap], p0: np.ndarray, pd: np.ndarray) -> str:
    free = dec.free
    parts = list(getattr(free, "geoms", [free]))
    if len(parts) > 1:
        where = [next((k for k, g in enumerate(parts) if g.intersects(Point(p))), None) for p in (p0, pd)]
        if where[0] != where[1]:
            return (f"the obstacles cut the harbor into {len(parts)} separate pieces of water and the start and "
                    "the dock are in different ones")
    n_drop = sum(not o.kept for o in overlaps)
    return (f"no chain of overlapping regions joins the start to the dock: {n_drop} of {len(overlaps)} overlaps "
            "were dropped as too small for the hull (eq. 3.2.19 weight < 0, or the hull fits at no heading)")


def _pose(eta, name: str) -> np.ndarray:
    e = np.asarray(eta, dtype=float)
    if e.shape != (3,) or not np.all(np.isfinite(e)):
        raise GeometryError(f"{name} must be a finite pose [x, y, psi], got {eta!r}")
    return e


def _holding(regions: Sequence[Region], hull: np.ndarray, eta: np.ndarray, tol: float, what: str):
    """Regions containing the hull at ``eta``; failing that, those containing the position (with a note)."""
    world = hull_at_pose(hull, eta)
    full = [k for k, r in enumerate(regions) if np.all(points_in_halfspaces(r.A, r.b, world, tol))]
    if full:
        return full, ""
    loose = [k for k, r in enumerate(regions) if points_in_halfspaces(r.A, r.b, eta[:2], tol)]
    note = f"the {what} hull is inside no single region; used the regions holding the {what} position" if loose else ""
    return loose, note


def _halfspaces_ccw(poly: list) -> tuple[np.ndarray, np.ndarray]:
    rows, offs = [], []
    for (ax, ay), (bx, by) in zip(poly, poly[1:] + poly[:1]):
        dx, dy = bx - ax, by - ay
        length = math.hypot(dx, dy)
        if length <= 1e-12:
            continue
        rows.append((dy / length, -dx / length))
        offs.append((dy * ax - dx * ay) / length)
    return np.asarray(rows, dtype=float), np.asarray(offs, dtype=float)


def _centroid(poly: list) -> tuple[float, float, float]:
    """Area centroid and area of a CCW vertex list."""
    a = cx = cy = 0.0
    x0, y0 = poly[0]
    for (x1, y1), (x2, y2) in zip(poly[1:-1], poly[2:]):
        t = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
        a += t
        cx += t * (x0 + x1 + x2)
        cy += t * (y0 + y1 + y2)
    if abs(a) <= 0.0:
        xs, ys = zip(*poly)
        return sum(xs) / len(xs), sum(ys) / len(ys), 0.0
    return cx / (3.0 * a), cy / (3.0 * a), abs(0.5 * a)


def _min_width(poly: list) -> float:
    """Minimum width of a CCW convex polygon (attained with an edge flush to a supporting line)."""
    best = math.inf
    for (ax, ay), (bx, by) in zip(poly, poly[1:] + poly[:1]):
        dx, dy = bx - ax, by - ay
        length = math.hypot(dx, dy)
        if length <= 1e-12:
            continue
        best = min(best, max(abs(dy * (x - ax) - dx * (y - ay)) for x, y in poly) / length)
    return best


def _hull_fits(hull, poly, A, b, centre, r_out, w_min, headings) -> bool:
    """Whether the hull fits in the overlap at some heading; cheap accept and reject before the sweep."""
    cx, cy = centre
    if min(c - nx * cx - ny * cy for (nx, ny), c in zip(A.tolist(), b.tolist())) >= r_out:
        return True  # the hull's circumscribed disk about the CO fits at the centroid: any heading works
    if _min_width(poly) < w_min - 1e-9:
        return False  # a hull inside the overlap would need every width of the overlap to be at least its own
    rows = list(zip(A.tolist(), b.tolist()))
    (ax, ay), (bx, by) = max(zip(poly, poly[1:] + poly[:1]), key=lambda e: math.dist(*e))
    psi = math.atan2(by - ay, bx - ax)
    for heading in (psi, psi + math.pi):  # along the longest edge, at the centroid: the common strip case
        c, s = math.cos(heading), math.sin(heading)
        world = [(cx + c * u - s * w, cy + s * u + c * w) for u, w in hull.tolist()]
        if all(nx * x + ny * y <= off + 1e-9 for (nx, ny), off in rows for x, y in world):
            return True
    return bool(np.any(hull_fit_headings(hull, A, b, headings)))
