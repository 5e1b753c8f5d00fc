"""Method B's road map: CDT of the free space, its medial axis, A* and waypoint reduction (thesis 3.2.4).

Pipeline (all lengths in metres, local harbor frame, x north, y east):

1. Free space F = harbor polygon minus the (convex) obstacles.
2. Constrained Delaunay triangulation of F (thesis 2.1.3, ``shapely.constrained_delaunay_triangles``). Optionally
   the boundary of F is first densified to a maximum segment length ``max_edge`` (see *Refinement* below).
3. Medial axis as the thesis defines it (2.1.4, Fig. 2.1.4): one node per triangle centroid, one edge per pair of
   triangles sharing an edge, cost = Euclidean length. The straight centroid-to-centroid segment of two adjacent
   triangles stays in their union only if it crosses the shared edge; where it does not (a non-convex pair of
   triangles) the edge is routed through the shared edge's midpoint, so every medial-axis edge lies in F.
4. The start and dock positions are joined to their nearest reachable nodes, A* (thesis Algorithm 1,
   ``planner.geometry.search.astar``) finds the shortest route, and thesis Algorithm 3 (Bitar et al. 2019) reduces it.

Hull-aware collision test (our change to the thesis). The thesis's Method B checks the waypoint-reduction
segments against the bare obstacles, so the straight-line initial guess ignores the hull; section 4.4.3 names
this as the reason the optimisation can end in a local optimum beside an obstacle. Here every collision test
(pose connections, the A* graph, Algorithm 3) asks for a clearance of ``inflation`` = hull half-width + margin
to the boundary of F, i.e. the segment must stay out of the obstacles grown by the inflation and inside the
harbor shrunk by it (exact Minkowski distance, no polygonal buffer). A* first runs on the graph restricted to
edges with that clearance, so a gap narrower than the hull is avoided when a wider route exists. If the test
blocks everything (a passage narrower than the hull), the inflation steps down (by default 100, 75, 50, 25,
0 % of the full value) and the value used is reported. Segments that end at the start or dock pose are held
to that pose's own clearance within a radius of the pose (``pose_radius``, default in ``plan_roadmap`` the hull's
half-length + the inflation) and to the full inflation beyond: a vessel moored at a quay sits closer to it than
the full inflation, and may leave or reach it, but not run along it.
The half-width covers the hull's sweep along a straight segment, not its length when turning; the OCP's
hull-vertex constraints (eq. 3.2.23) and ellipses (eq. 3.2.21) remain the safety guarantee.

Refinement (``max_edge``, measured). CDT of a sparse outline makes long, thin triangles (the 100 x 60 m harbor
with three 10 m squares: 20 triangles, smallest angle 3.9 deg). Splitting the boundary edges to at most
``max_edge`` before triangulating rounds them at first (max_edge = diagonal / 4: smallest angle 16 deg; the
Clipper harbor 14 -> 30 deg), but shapely's CDT adds no interior points, so finer splitting builds fans of
slivers again (diagonal / 32: 5 deg). It does not buy a better route: the A* path through more centroids
zig-zags and grows (+9 % at diagonal / 4, +52 % at diagonal / 32 in that harbor; +50 % and +280 % with an
obstacle in front of the quay, whose medial path's least clearance fell from 8.3 to 3.3 m), while the
reduced path's length moved by -0.4 to +12 % (mostly under 5 %). The default is therefore no refinement, as
in the thesis; ``triangle_quality`` reports the shape statistics.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Point, Polygon

from ..errors import PlannerConfigError
from ..geometry.search import astar

__all__ = [
    "DEFAULT_INFLATION_FRACTIONS",
    "MedialAxis",
    "Route",
    "SegmentChecker",
    "medial_axis",
    "reduce_waypoints",
    "route",
    "triangle_quality",
    "triangulate",
]

DEFAULT_INFLATION_FRACTIONS = (1.0, 0.75, 0.5, 0.25, 0.0)
"""Fractions of the full inflation tried in turn when a collision test blocks every option."""


class SegmentChecker:
    """Clearance test of straight segments in a free space F (m), with relaxed rules at given poses.

    A segment a-b is *blocked* at inflation r when it leaves F or comes closer than r to F's boundary (obstacle
    edges and harbor boundary alike), i.e. it meets an obstacle grown by r or leaves the harbor shrunk by r. The
    distance is exact (GEOS ``dwithin`` on the prepared boundary); r = 0 is the plain test (touching allowed).

    ``exempt_points`` (the start and dock positions) may lie closer than r to land (a vessel moored at a quay).
    A segment ending at such a point p of clearance c < r is held to just under c along its whole length and to
    the full r beyond ``exempt_radius`` (m) of p, so a vessel may leave or reach p but not run along the land.
    ``exempt_radius`` None means 2 r.
    """

    def __init__(self, free: Polygon | MultiPolygon, exempt_points: Sequence = (), exempt_radius: float | None = None):
        self.free = free
        self.boundary = free.boundary
        shapely.prepare(self.free)
        shapely.prepare(self.boundary)
        self.exempt = np.asarray(exempt_points, dtype=float).reshape(-1, 2)
        self.exempt_clearance = np.array([self.clearance(p) for p in self.exempt])
        if exempt_radius is not None and not (exempt_radius >= 0 and math.isfinite(exempt_radius)):
            raise PlannerConfigError(f"exempt_radius must be a finite length >= 0 m, got {exempt_radius!r}")
        self.exempt_radius = exempt_radius

    def clearance(self, p) -> float:
        """Distance (m) from point p to land (the boundary of F); 0 outside F."""
        pt = Point(float(p[0]), float(p[1]))
        if not self.free.covers(pt):
            return 0.0
        return float(self.boundary.distance(pt))

    def inside(self, p) -> bool:
        """True when p is in F (boundary included)."""
        return bool(self.free.covers(Point(float(p[0]), float(p[1]))))

    def blocked(self, a, b, inflation) -> np.ndarray:
        """Boolean array: segment a[k]-b[k] is blocked at ``inflation`` (m; scalar or per segment)."""
        a = np.atleast_2d(np.asarray(a, dtype=float))
        b = np.atleast_2d(np.asarray(b, dtype=float))
        a, b = np.broadcast_arrays(a, b)
        r = np.broadcast_to(np.asarray(inflation, dtype=float), (a.shape[0],)).copy()
        cap = r.copy()
        length = np.maximum(np.linalg.norm(b - a, axis=1), 1e-300)
        ta, tb = np.zeros_like(r), np.ones_like(r)
        for e, c in zip(self.exempt, self.exempt_clearance):
            c_in = c * (1.0 - 1e-6)
            rho = 2.0 * r if self.exempt_radius is None else np.full_like(r, self.exempt_radius)
            at_a = np.all(a == e, axis=1) & (c_in < r)
            at_b = np.all(b == e, axis=1) & (c_in < r)
            cap[at_a | at_b] = np.minimum(cap[at_a | at_b], c_in)
            ta[at_a] = np.maximum(ta[at_a], rho[at_a] / length[at_a])
            tb[at_b] = np.minimum(tb[at_b], 1.0 - rho[at_b] / length[at_b])
        segs = shapely.linestrings(np.stack([a, b], axis=1))
        out = ~shapely.covers(self.free, segs)
        check = ~out & (cap > 0.0)
        if np.any(check):
            out[check] = shapely.dwithin(self.boundary, segs[check], cap[check])
        far = ~out & (cap < r) & (ta < tb)
        if np.any(far):
            d = (b - a)[far]
            sub = shapely.linestrings(np.stack([a[far] + ta[far, None] * d, a[far] + tb[far, None] * d], axis=1))
            out[far] = shapely.dwithin(self.boundary, sub, r[far])
        return out


# --------------------------------------------------------------------------------------------------------------
# Triangulation and medial axis
# --------------------------------------------------------------------------------------------------------------


def triangulate(free: Polygon | MultiPolygon, max_edge: float | None = None) -> np.ndarray:
    """Constrained Delaunay triangles of F (thesis 2.1.3), shape (n, 3, 2), metres.

    ``max_edge`` (m): when given, boundary edges are first split to at most this length (``shapely.segmentize``),
    which gives better-shaped triangles and a smoother medial axis at the cost of more triangles.
    """
    if max_edge is not None:
        if not (max_edge > 0 and math.isfinite(max_edge)):
            raise PlannerConfigError(f"max_edge must be a positive length in metres, got {max_edge!r}")
        free = shapely.segmentize(free, max_edge)
    if free.is_empty:
        return np.zeros((0, 3, 2))
    tris = shapely.constrained_delaunay_triangles(free)
    parts = shapely.get_parts(tris)
    if parts.size == 0:
        return np.zeros((0, 3, 2))
    coords = shapely.get_coordinates(shapely.get_exterior_ring(parts))
    return coords.reshape(-1, 4, 2)[:, :3, :].copy()


@dataclass(frozen=True)
class MedialAxis:
    """Medial-axis graph of a triangulation (thesis 2.1.4): centroids joined across shared triangle edges."""

    nodes: np.ndarray = field(repr=False)
    """Triangle centroids, shape (n, 2), m; node k belongs to triangle k."""
    edges: np.ndarray = field(repr=False)
    """Node index pairs (i, j), i < j, shape (m, 2), int."""
    via: np.ndarray = field(repr=False)
    """Per edge: the shared-edge midpoint the edge is routed through, or NaN when it is straight; (m, 2), m."""
    costs: np.ndarray = field(repr=False)
    """Per edge: length of the (possibly routed) edge, shape (m,), m."""

    def polyline(self, k: int, reverse: bool = False) -> np.ndarray:
        """Points of edge k from edges[k, 0] to edges[k, 1] (or back), shape (2 or 3, 2)."""
        i, j = self.edges[k]
        pts = [self.nodes[i]] + ([] if np.isnan(self.via[k, 0]) else [self.via[k]]) + [self.nodes[j]]
        out = np.array(pts)
        return out[::-1] if reverse else out

    def components(self) -> np.ndarray:
        """Connected-component label per node, shape (n,), labels 0..c-1 in order of first node."""
        n = len(self.nodes)
        parent = np.arange(n)

        def find(x: int) -> int:
            while parent[x] != x:
                parent[x] = parent[parent[x]]
                x = parent[x]
            return x

        for i, j in self.edges:
            ri, rj = find(int(i)), find(int(j))
            if ri != rj:
                parent[max(ri, rj)] = min(ri, rj)
        roots = np.array([find(k) for k in range(n)], dtype=int)
        _, labels = np.unique(roots, return_inverse=True)
        return labels.reshape(-1)


def medial_axis(triangles: np.ndarray) -> MedialAxis:
    """The medial-axis graph of ``triangles`` (n, 3, 2): centroid nodes, edges between triangles sharing an edge.

    Adjacency comes from exact vertex identity (CDT output shares vertex coordinates), so it is conforming:
    every interior triangle edge is shared by exactly two triangles.
    """
    tris = np.asarray(triangles, dtype=float).reshape(-1, 3, 2)
    n = tris.shape[0]
    nodes = tris.mean(axis=1)
    if n < 2:
        return MedialAxis(nodes, np.zeros((0, 2), int), np.zeros((0, 2)), np.zeros(0))
    _, vid = np.unique(tris.reshape(-1, 2), axis=0, return_inverse=True)
    vid = vid.reshape(n, 3)
    nv = int(vid.max()) + 1
    a = vid[:, [0, 1, 2]].reshape(-1)
    b = vid[:, [1, 2, 0]].reshape(-1)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    key = lo.astype(np.int64) * nv + hi
    order = np.argsort(key, kind="stable")
    ks = key[order]
    dup = np.nonzero(ks[1:] == ks[:-1])[0]
    e1, e2 = order[dup], order[dup + 1]
    t1, t2 = e1 // 3, e2 // 3
    edges = np.stack([np.minimum(t1, t2), np.maximum(t1, t2)], axis=1)
    # shared edge P-Q, from the first triangle's local edge index
    loc = e1 % 3
    p = tris[t1, loc]
    q = tris[t1, (loc + 1) % 3]
    ca, cb = nodes[edges[:, 0]], nodes[edges[:, 1]]
    # parameter u along P-Q where the centroid segment crosses the line P-Q (2-D cross products)
    d, e = cb - ca, q - p
    den = d[:, 0] * e[:, 1] - d[:, 1] * e[:, 0]
    w = p - ca
    with np.errstate(divide="ignore", invalid="ignore"):
        u = (w[:, 0] * d[:, 1] - w[:, 1] * d[:, 0]) / den
    straight = np.isfinite(u) & (u > 1e-9) & (u < 1.0 - 1e-9)
    via = np.where(straight[:, None], np.nan, 0.5 * (p + q))
    direct = np.linalg.norm(cb - ca, axis=1)
    routed = np.linalg.norm(via - ca, axis=1) + np.linalg.norm(cb - via, axis=1)
    costs = np.where(straight, direct, routed)
    return MedialAxis(nodes, edges.astype(int), via, costs)


def triangle_quality(triangles: np.ndarray) -> dict[str, float]:
    """Shape statistics of a triangulation: count, min/median smallest angle (deg), max aspect ratio.

    Aspect ratio = longest edge / (2 sqrt(3) inradius), 1 for an equilateral triangle.
    """
    t = np.asarray(triangles, dtype=float).reshape(-1, 3, 2)
    if t.shape[0] == 0:
        return {"count": 0, "min_angle_deg": float("nan"), "median_min_angle_deg": float("nan"),
                "max_aspect": float("nan")}
    e = np.stack([np.linalg.norm(t[:, 1] - t[:, 0], axis=1), np.linalg.norm(t[:, 2] - t[:, 1], axis=1),
                  np.linalg.norm(t[:, 0] - t[:, 2], axis=1)], axis=1)
    s = e.sum(axis=1) / 2
    area = 0.5 * np.abs((t[:, 1, 0] - t[:, 0, 0]) * (t[:, 2, 1] - t[:, 0, 1])
                        - (t[:, 1, 1] - t[:, 0, 1]) * (t[:, 2, 0] - t[:, 0, 0]))
    inradius = area / s
    aspect = e.max(axis=1) / (2 * math.sqrt(3) * np.maximum(inradius, 1e-300))
    # smallest angle is opposite the shortest edge (law of cosines)
    ea, eb, ec = np.sort(e, axis=1).T
    cos_min = np.clip((eb**2 + ec**2 - ea**2) / (2 * eb * ec), -1.0, 1.0)
    min_angle = np.degrees(np.arccos(cos_min))
    return {"count": int(t.shape[0]), "min_angle_deg": float(min_angle.min()),
            "median_min_angle_deg": float(np.median(min_angle)), "max_aspect": float(aspect.max())}


# --------------------------------------------------------------------------------------------------------------
# Waypoint reduction (thesis Algorithm 3)
# --------------------------------------------------------------------------------------------------------------


def reduce_waypoints(path: np.ndarray, checker: SegmentChecker, inflation: float) -> np.ndarray | None:
    """Thesis Algorithm 3 (Bitar et al. 2019): from the last point back, jump to the earliest clear point.

    ``path`` (N, 2) runs from the start to the dock; a jump p_i -> p_j (j < i) is allowed when
    ``checker.blocked(p_i, p_j, inflation)`` is False. Returns the reduced points (k, 2) in start-to-dock order,
    with path[0] and path[-1] kept, or None when some point has no clear earlier point at this inflation.
    """
    pts = np.asarray(path, dtype=float).reshape(-1, 2)
    if len(pts) < 2:
        return pts.copy()
    i = len(pts) - 1
    kept = [i]
    while i > 0:
        blocked = checker.blocked(pts[:i], np.broadcast_to(pts[i], (i, 2)), inflation)
        clear = np.flatnonzero(~blocked)
        if clear.size == 0:
            return None
        i = int(clear[0])
        kept.append(i)
    return pts[kept[::-1]]


# --------------------------------------------------------------------------------------------------------------
# Route: connect poses, A*, reduce
# --------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Route:
    """Result of ``route``: the A* path over the medial axis and its reduced waypoints (m)."""

    path: np.ndarray = field(repr=False)
    """A* path from start to dock: start, medial-axis points (routed edges include their midpoint), dock; (p, 2)."""
    path_nodes: tuple[int, ...]
    """Medial-axis node indices along the path (start and dock excluded)."""
    cost: float
    """A* path length (m)."""
    waypoints: np.ndarray = field(repr=False)
    """Reduced waypoints (Algorithm 3) from start to dock, (k, 2)."""
    inflation: float
    """Inflation (m) at which the reduction succeeded."""
    connect_inflation: tuple[float, float]
    """Inflation (m) at which the start and the dock were joined to the graph."""
    hull_aware: bool
    """True when A* ran on the graph restricted to edges with the full inflation's clearance."""
    warnings: tuple[str, ...] = ()


def _connections(checker: SegmentChecker, pose_xy: np.ndarray, nodes: np.ndarray, levels: Sequence[float],
                 k_connect: int) -> tuple[list[tuple[int, float]], float | None]:
    """Up to k nearest nodes clear from the pose at the first inflation level that allows any; (node, length)."""
    if len(nodes) == 0:
        return [], None
    dist = np.linalg.norm(nodes - pose_xy, axis=1)
    order = np.argsort(dist, kind="stable")
    for r in levels:
        found: list[tuple[int, float]] = []
        for start in range(0, len(order), 64):
            idx = order[start:start + 64]
            ok = ~checker.blocked(np.broadcast_to(pose_xy, (len(idx), 2)), nodes[idx], r)
            found.extend((int(k), float(dist[k])) for k in idx[ok][: k_connect - len(found)])
            if len(found) >= k_connect:
                break
        if found:
            return found, float(r)
    return [], None


def route(free: Polygon | MultiPolygon, axis: MedialAxis, start_xy, dock_xy, inflation: float, *,
          k_connect: int = 3, fractions: Sequence[float] = DEFAULT_INFLATION_FRACTIONS,
          hull_aware: bool = True, pose_radius: float | None = None) -> Route | str:
    """Shortest medial-axis route from ``start_xy`` to ``dock_xy`` and its reduced waypoints, or a reason string.

    ``inflation`` (m) is the full clearance asked of every segment (hull half-width + margin); ``fractions`` are
    the steps tried when it blocks everything. ``pose_radius`` (m): within this distance of the start or dock a
    segment needs only that pose's own clearance (``SegmentChecker``'s ``exempt_radius``; None = 2 inflation).
    A* uses a Euclidean heuristic, admissible because every edge costs at least the straight distance between
    its ends. Returns a str explaining why no route exists when a pose is outside F, cannot be joined to the
    graph, or the two poses lie in different parts of F.
    """
    s = np.asarray(start_xy, dtype=float).reshape(2)
    g = np.asarray(dock_xy, dtype=float).reshape(2)
    if inflation < 0 or not math.isfinite(inflation):
        raise PlannerConfigError(f"inflation must be a finite length >= 0 m, got {inflation!r}")
    if any(not (0.0 <= float(f) <= 1.0) for f in fractions):
        raise PlannerConfigError(f"inflation fractions must lie in [0, 1], got {tuple(fractions)!r}")
    if k_connect < 1:
        raise PlannerConfigError(f"k_connect must be >= 1, got {k_connect!r}")
    levels = sorted({float(inflation), 0.0} | {float(f) * inflation for f in fractions}, reverse=True)
    checker = SegmentChecker(free, exempt_points=(s, g), exempt_radius=pose_radius)
    for name, p in (("start", s), ("dock", g)):
        if not checker.inside(p):
            return (f"the {name} position ({p[0]:.2f}, {p[1]:.2f}) m is not in free water (inside an obstacle "
                    "or outside the harbor)")
    warnings: list[str] = []
    links, used = {}, {}
    for name, p in (("start", s), ("dock", g)):
        links[name], used[name] = _connections(checker, p, axis.nodes, levels, k_connect)
        if used[name] is not None and used[name] < inflation:
            warnings.append(f"the {name} pose reaches the medial axis only with inflation {used[name]:.3g} m "
                            f"(asked {inflation:.3g} m)")
    direct = ~checker.blocked(np.tile(s, (len(levels), 1)), np.tile(g, (len(levels), 1)), levels)
    direct_level = next((r for r, ok in zip(levels, direct) if ok), None)
    if (not links["start"] or not links["dock"]) and direct_level is None:
        missing = "start" if not links["start"] else "dock"
        return f"the {missing} pose cannot be joined to the medial axis by a collision-free segment"

    n = len(axis.nodes)
    START, DOCK = n, n + 1
    pos = np.vstack([axis.nodes, s, g]) if n else np.vstack([s, g])
    edge_ok = np.ones(len(axis.edges), bool)
    if hull_aware and inflation > 0 and len(axis.edges):
        ca, cb = axis.nodes[axis.edges[:, 0]], axis.nodes[axis.edges[:, 1]]
        routed = ~np.isnan(axis.via[:, 0])
        mid = np.where(routed[:, None], axis.via, cb)
        edge_ok = ~checker.blocked(ca, mid, inflation)
        if np.any(routed):
            edge_ok[routed] &= ~checker.blocked(axis.via[routed], cb[routed], inflation)

    def graph(mask: np.ndarray, full_links_only: bool) -> dict[int, list[tuple[int, float]]]:
        adj: dict[int, list[tuple[int, float]]] = {k: [] for k in range(n + 2)}
        for k in np.flatnonzero(mask):
            i, j = (int(v) for v in axis.edges[k])
            adj[i].append((j, float(axis.costs[k])))
            adj[j].append((i, float(axis.costs[k])))
        for name, node in (("start", START), ("dock", DOCK)):
            if full_links_only and used[name] is not None and used[name] < inflation:
                continue
            for m, d in links[name]:
                adj[node].append((m, d))
                adj[m].append((node, d))
        if direct_level is not None and (not full_links_only or direct_level >= inflation):
            d = float(np.linalg.norm(g - s))
            adj[START].append((DOCK, d))
            adj[DOCK].append((START, d))
        return adj

    def h(node: int) -> float:
        return float(math.hypot(*(pos[node] - g)))

    found, aware = None, False
    if hull_aware and inflation > 0:
        found = astar(graph(edge_ok, True), START, DOCK, h)
        aware = found is not None
    if found is None:
        found = astar(graph(np.ones(len(axis.edges), bool), False), START, DOCK, h)
    if found is None:
        return "start and dock are in different parts of the free water (a wall or obstacles split the harbor)"
    if hull_aware and inflation > 0 and not aware:
        warnings.append("no route keeps the full inflation everywhere; A* ran on the whole medial axis")
    nodes_path, cost = found

    edge_index = {(int(i), int(j)): k for k, (i, j) in enumerate(axis.edges)}
    pts = [pos[nodes_path[0]]]
    for u, v in zip(nodes_path[:-1], nodes_path[1:]):
        if u < n and v < n:
            k = edge_index[(min(u, v), max(u, v))]
            pl = axis.polyline(k, reverse=u > v)
            pts.extend(pl[1:])
        else:
            pts.append(pos[v])
    path = np.array(pts)

    reduced = None
    for r in levels:
        reduced = reduce_waypoints(path, checker, r)
        if reduced is not None:
            break
    if reduced is None:
        # unreachable in exact arithmetic: every A* edge lies in F, so r = 0 always succeeds
        reduced, r = path.copy(), 0.0
        warnings.append("waypoint reduction failed even without inflation; the A* path is used unreduced")
    if r < inflation:
        warnings.append(f"narrow passage: waypoint reduction used inflation {r:.3g} m instead of {inflation:.3g} m")
    return Route(path=path, path_nodes=tuple(int(v) for v in nodes_path[1:-1]), cost=float(cost),
                 waypoints=reduced, inflation=float(r),
                 connect_inflation=(float(used["start"] if used["start"] is not None else direct_level),
                                    float(used["dock"] if used["dock"] is not None else direct_level)),
                 hull_aware=aware, warnings=tuple(warnings))
