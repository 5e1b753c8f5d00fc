"""Method B's route (thesis 3.2.4, 3.2.5): road map, straight-line initial guess and the convex spatial set.

``plan_roadmap`` runs the geometry of ``planner.method_b.roadmap`` (CDT, medial axis, A*, hull-aware waypoint
reduction) for one harbor and returns a ``RoadmapPlan``. ``initial_guess`` spreads the reduced waypoints over the
OCP horizon. ``planner.geometry.ellipses`` (``fit_ellipse``, ``ellipse_constraint_value``) gives the obstacle
constraints (eq. 3.2.20-3.2.21), and ``largest_convex_free_set`` the spatial set S_s of eq. 3.2.23, which for
method B only has to exclude land.

Units: metres, seconds, radians; eta = [x north, y east, psi], nu = [u, v, r] in the body frame (Fossen 2011).
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import MultiPoint, Polygon
from shapely.ops import nearest_points

from ..errors import PlannerConfigError, PlanInfeasible
from ..geometry.polygons import coerce_polygon, free_space_polygon, hull_half_length, hull_half_width
from .roadmap import DEFAULT_INFLATION_FRACTIONS, Route, medial_axis, route, triangulate

__all__ = [
    "RoadmapPlan",
    "initial_guess",
    "largest_convex_free_set",
    "plan_roadmap",
]


def _pose(p, what: str) -> np.ndarray:
    a = np.asarray(p, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise PlannerConfigError(f"{what}: expected a finite pose [x, y, psi] (m, m, rad), got {p!r}")
    return a


def _wrap(a: float | np.ndarray) -> float | np.ndarray:
    """Angle wrapped to [-pi, pi)."""
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


# --------------------------------------------------------------------------------------------------------------
# Road map
# --------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RoadmapPlan:
    """Method B's road map for one harbor (thesis 3.2.4, Fig. 3.2.10), metres in the local harbor frame."""

    triangles: tuple[np.ndarray, ...] = field(repr=False)
    """CDT of the free water, one (3, 2) vertex array per triangle."""
    nodes: np.ndarray = field(repr=False)
    """Medial-axis nodes (triangle centroids), shape (n, 2)."""
    edges: np.ndarray = field(repr=False)
    """Medial-axis edges as node index pairs, shape (m, 2), int."""
    path: np.ndarray = field(repr=False)
    """A* path from the start to the dock position (start, medial-axis points, dock), shape (p, 2); (0, 2) if none."""
    waypoints: np.ndarray = field(repr=False)
    """Reduced waypoints (thesis Algorithm 3) from start to dock, shape (k, 2); (0, 2) if no path."""
    path_cost: float
    """Length of the A* path (m); inf if no path."""
    inflation: float
    """Clearance (m) the reduced waypoints keep from land: ``full_inflation`` unless a narrow passage forced less."""
    full_inflation: float
    """Asked clearance (m): hull half-width + margin."""
    pose_radius: float
    """Within this distance (m) of the start or dock a segment needs only that pose's own clearance."""
    connect_inflation: tuple[float, float]
    """Clearance (m) at which the start and the dock were joined to the medial axis."""
    hull_aware: bool
    """True when A* found a route whose every edge keeps ``full_inflation``."""
    no_path: bool
    """True when no route joins the start and the dock; path and waypoints are then empty."""
    reason: str = ""
    """Why there is no path ("" when there is one)."""
    warnings: tuple[str, ...] = ()
    """Fallbacks taken (reduced inflation, whole-graph A*), in words."""


def plan_roadmap(
    harbor,
    obstacles: Iterable,
    start_pose,
    dock_pose,
    hull,
    *,
    margin: float = 0.0,
    max_edge: float | None = None,
    k_connect: int = 3,
    inflation_fractions: Sequence[float] = DEFAULT_INFLATION_FRACTIONS,
    hull_aware: bool = True,
    pose_radius: float | None = None,
) -> RoadmapPlan:
    """Method B's road map from ``start_pose`` to ``dock_pose`` (thesis 3.2.4, Fig. 3.2.10).

    ``harbor`` and each obstacle: shapely Polygon, (n, 2) vertices (m) or an object with ``.polygon``.
    ``hull``: body-frame hull vertices (n, 2) (m) or a vessel parameter object with ``.hull``. Every collision
    test asks for a clearance of hull half-width + ``margin`` (m) from land; see ``planner.method_b.roadmap`` for the
    fallbacks. ``max_edge`` (m) densifies the free-space boundary before triangulating (default: no
    refinement, as in the thesis). ``k_connect``: how many nearest reachable medial-axis nodes each pose is
    joined to. ``pose_radius`` (m, default hull half-length + inflation): within this distance of the start or
    dock a segment needs only that pose's own clearance (a moored vessel lies closer to the quay than the
    inflation). ``hull_aware`` False gives the thesis's hull-blind A* (the reduction still checks the hull). A
    failure to find a path is reported (``no_path`` and ``reason``), not raised.
    """
    eta0 = _pose(start_pose, "start_pose")
    etad = _pose(dock_pose, "dock_pose")
    if not (margin >= 0 and math.isfinite(margin)):
        raise PlannerConfigError(f"margin must be a finite length >= 0 m, got {margin!r}")
    half_width = hull_half_width(hull)
    full = half_width + float(margin)
    if pose_radius is None:
        pose_radius = hull_half_length(hull) + full
    free = free_space_polygon(harbor, obstacles)
    tris = triangulate(free, max_edge)
    axis = medial_axis(tris)
    common = dict(triangles=tuple(t for t in tris), nodes=axis.nodes, edges=axis.edges, full_inflation=full,
                  pose_radius=float(pose_radius))
    if free.is_empty:
        res: Route | str = "the obstacles cover the whole harbor"
    else:
        res = route(free, axis, eta0[:2], etad[:2], full, k_connect=k_connect, fractions=inflation_fractions,
                    hull_aware=hull_aware, pose_radius=pose_radius)
    if not isinstance(res, Route):
        empty = np.zeros((0, 2))
        return RoadmapPlan(**common, path=empty, waypoints=empty, path_cost=math.inf, inflation=0.0,
                           connect_inflation=(0.0, 0.0), hull_aware=False, no_path=True, reason=res)
    return RoadmapPlan(**common, path=res.path, waypoints=res.waypoints, path_cost=res.cost,
                       inflation=res.inflation, connect_inflation=res.connect_inflation, hull_aware=res.hull_aware,
                       no_path=False, warnings=res.warnings)


# --------------------------------------------------------------------------------------------------------------
# Straight-line initial guess
# --------------------------------------------------------------------------------------------------------------

_START_BLEND = 0.4
"""Share of the first segment over which the heading turns from the start heading to the segment's course."""
_END_BLEND = 0.4
"""Share of the last segment over which the heading turns from its course to the dock heading."""
_CORNER_BLEND = 0.25
"""Share of the shorter adjacent segment, each side of a waypoint, over which the heading turns at a corner."""


def initial_guess(
    waypoints,
    start_pose,
    dock_pose,
    horizon_s: float,
    intervals: int,
    speed: float | None = None,
    *,
    travel_fraction: float = 0.8,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Straight-line initial guess through the reduced waypoints (thesis 3.2.4, Fig. 3.2.10c), at constant speed.

    The polyline start -> waypoints -> dock (start and dock positions are added unless they already are the
    first / last waypoint) is travelled at one constant speed V and the vessel then holds the dock pose at rest:
    with ``speed`` None, V = path length / (``travel_fraction`` * ``horizon_s``), so the last
    1 - ``travel_fraction`` of the horizon is spent stopped at the dock (the thesis spreads the guess uniformly
    over the whole horizon; the hold makes the guess arrive and stop, as the docking objective wants). With
    ``speed`` (m/s) given, the travel time is length / speed and the rest of the horizon is the hold.

    Heading: along each segment's course; it turns from the start heading to the first course over the first
    40 % of the first segment, at each corner over 25 % of the shorter adjacent segment on either side, and
    from the last course to the dock heading over the last 40 % of the last segment. Every turn is the
    shortest one, so the heading is continuous (unwrapped) and starts at exactly ``start_pose[2]``; it ends at
    the dock heading modulo 2 pi (wrap the OCP's heading target to ``eta[-1, 2]``). Start and dock at one
    position: the heading turns in place over the travel time.

    Returns t (N+1,) in s on a uniform grid, eta (N+1, 3) and nu (N+1, 3) with nu = [u, v, r] the body-frame
    velocity of that motion (R(psi)^T times the NED velocity, r = dpsi/dt; one-sided at corners, zero when
    holding). nu[0] is the cruise velocity, not the vessel's measured one: the OCP pins the initial state.
    """
    eta0 = _pose(start_pose, "start_pose")
    etad = _pose(dock_pose, "dock_pose")
    if not (horizon_s > 0 and math.isfinite(horizon_s)):
        raise PlannerConfigError(f"horizon_s must be a positive number of seconds, got {horizon_s!r}")
    if int(intervals) != intervals or intervals < 1:
        raise PlannerConfigError(f"intervals must be an integer >= 1, got {intervals!r}")
    if not (0 < travel_fraction <= 1):
        raise PlannerConfigError(f"travel_fraction must lie in (0, 1], got {travel_fraction!r}")
    n_int = int(intervals)
    w = np.asarray(waypoints, dtype=float).reshape(-1, 2) if np.size(waypoints) else np.zeros((0, 2))
    if not np.all(np.isfinite(w)):
        raise PlannerConfigError("waypoints must be finite (k, 2) positions in metres")
    pts = np.vstack([eta0[:2], w, etad[:2]])
    scale = max(1.0, float(np.max(np.abs(pts))))
    keep = np.ones(len(pts), bool)
    keep[1:] = np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9 * scale
    pts = pts[keep]
    if len(pts) >= 2 and np.linalg.norm(pts[-1] - etad[:2]) > 0:
        pts[-1] = etad[:2]
    seg = np.diff(pts, axis=0)
    lens = np.linalg.norm(seg, axis=1)
    length = float(lens.sum())

    if speed is None:
        t_travel = travel_fraction * horizon_s
        v = length / t_travel
    else:
        if not (speed > 0 and math.isfinite(speed)):
            raise PlannerConfigError(f"speed must be a positive number of m/s, got {speed!r}")
        v = float(speed)
        t_travel = length / v if length > 0 else travel_fraction * horizon_s
        if t_travel > horizon_s * (1 + 1e-12):
            raise PlannerConfigError(f"speed {v:.3g} m/s covers the {length:.1f} m path in {t_travel:.1f} s, longer "
                                     f"than the {horizon_s:.1f} s horizon; use speed >= {length / horizon_s:.3g} m/s")
    t = np.linspace(0.0, horizon_s, n_int + 1)
    eta = np.zeros((n_int + 1, 3))
    nu = np.zeros((n_int + 1, 3))

    if len(seg) == 0:
        psi_end = eta0[2] + _wrap(etad[2] - eta0[2])
        frac = np.clip(t / t_travel, 0.0, 1.0)
        eta[:, :2] = etad[:2]
        eta[:, 2] = eta0[2] + frac * (psi_end - eta0[2])
        nu[t < t_travel, 2] = (psi_end - eta0[2]) / t_travel
        return t, eta, nu

    course = np.arctan2(seg[:, 1], seg[:, 0])
    chi = np.empty_like(course)
    chi[0] = eta0[2] + _wrap(course[0] - eta0[2])
    for k in range(1, len(course)):
        chi[k] = chi[k - 1] + _wrap(course[k] - chi[k - 1])
    psi_end = chi[-1] + _wrap(etad[2] - chi[-1])
    cum = np.concatenate([[0.0], np.cumsum(lens)])
    ks = [0.0, _START_BLEND * lens[0]]
    kp = [eta0[2], chi[0]]
    for k in range(1, len(lens)):
        d = _CORNER_BLEND * min(lens[k - 1], lens[k])
        ks += [cum[k] - d, cum[k] + d]
        kp += [chi[k - 1], chi[k]]
    ks += [length - _END_BLEND * lens[-1], length]
    kp += [chi[-1], psi_end]
    ks, kp = np.array(ks), np.array(kp)

    s = np.minimum(v * t, length)
    moving = v * t < length
    i_seg = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(lens) - 1)
    unit = seg / lens[:, None]
    eta[:, :2] = pts[i_seg] + (s - cum[i_seg])[:, None] * unit[i_seg]
    eta[:, 2] = np.interp(s, ks, kp)
    eta[~moving, :2] = etad[:2]
    eta[~moving, 2] = psi_end
    i_knot = np.clip(np.searchsorted(ks, s, side="right") - 1, 0, len(ks) - 2)
    dks = np.diff(ks)
    slope = np.where(dks[i_knot] > 0, np.diff(kp)[i_knot] / np.where(dks[i_knot] > 0, dks[i_knot], 1.0), 0.0)
    rel = chi[i_seg] - eta[:, 2]
    nu[:, 0] = v * np.cos(rel)
    nu[:, 1] = v * np.sin(rel)
    nu[:, 2] = v * slope
    nu[~moving] = 0.0
    return t, eta, nu


# --------------------------------------------------------------------------------------------------------------
# Convex spatial set S_s (eq. 3.2.22-3.2.23)
# --------------------------------------------------------------------------------------------------------------


def _half_plane(point: np.ndarray, normal: np.ndarray, size: float) -> Polygon:
    """The half-plane {x : (x - point) . normal >= 0} clipped to a square of half-side ``size``."""
    n = normal / np.linalg.norm(normal)
    t = np.array([-n[1], n[0]])
    return Polygon([point + size * t, point + size * t + 2 * size * n, point - size * t + 2 * size * n,
                    point - size * t])


def largest_convex_free_set(harbor, keep, *, max_cuts: int | None = None) -> Polygon:
    """Method B's S_s (thesis 3.2.5): a large convex subset of the harbor, without land, holding ``keep``.

    ``keep``: points (k, 2) (m) the set must contain, e.g. the start and dock positions (or hull vertices at those
    poses). A convex harbor is returned as it is. Otherwise, starting from the harbor's convex hull, the land
    still inside the set is cut away one half-plane at a time: take the land point q nearest to conv(keep) and
    cut with the candidate line through q that leaves the largest area while keeping conv(keep) on the water
    side. The candidates are the line perpendicular to q's nearest-point direction (always valid: no land near q
    lies on its water side, or it would be nearer) and the supporting lines of the harbor edges at q (the edge
    q lies on, or both edges when q is a reflex vertex); should the same q come back, only the first is used.
    Each cut passes (within 1e-9 of the harbor's size) through a point of the harbor boundary, so the set touches
    land without covering it. This greedy set is maximal for its cuts, not the maximum-area convex
    subset (an O(n^7)-type problem).

    The obstacles are not land: method B keeps clear of them with ellipses (eq. 3.2.21).

    Raises PlannerConfigError for bad input and PlanInfeasible when no convex subset of the harbor holds all of
    ``keep`` (land between the points: method B's single S_s cannot serve that scenario; use method A).
    """
    h = coerce_polygon(harbor, "harbor")
    if len(h.interiors):
        raise PlannerConfigError("harbor: give the outline without holes; islands and piers inside the water are "
                                 "obstacles")
    pts = np.asarray(keep, dtype=float).reshape(-1, 2) if np.size(keep) else np.zeros((0, 2))
    if not np.all(np.isfinite(pts)):
        raise PlannerConfigError("keep: expected finite (k, 2) positions in metres")
    outside = [i for i, p in enumerate(pts) if not h.covers(shapely.Point(p))]
    if outside:
        raise PlannerConfigError(f"keep: point(s) {outside} lie outside the harbor polygon")
    hull = h.convex_hull
    if hull.area - h.area <= 1e-9 * h.area:
        return h
    if len(pts) == 0:
        raise PlannerConfigError("keep: a non-convex harbor needs the points S_s must contain (start and dock)")
    kh = MultiPoint(pts).convex_hull
    scale = math.hypot(h.bounds[2] - h.bounds[0], h.bounds[3] - h.bounds[1])
    tol = 1e-9 * scale
    if not h.buffer(tol).covers(kh):
        raise PlanInfeasible("no convex part of the harbor holds all the points to keep: land lies between them (e.g. "
                             "the start and the dock), so method B's single convex spatial set cannot serve; use "
                             "method A")
    hv = np.asarray(h.exterior.coords)[:-1]
    nv = len(hv)
    cuts = max_cuts if max_cuts is not None else 4 * nv + 16
    c_set: Polygon = hull
    h_grown = h.buffer(tol, join_style="mitre")
    q_prev = None
    for _ in range(cuts):
        land = c_set.difference(h_grown)
        if land.is_empty or land.area <= 1e-12 * h.area:
            break
        q_pt, k_pt = nearest_points(land, kh)
        q = np.asarray(q_pt.coords[0])
        k = np.asarray(k_pt.coords[0])
        d = k - q
        if np.linalg.norm(d) <= tol:
            raise PlanInfeasible("a point to keep lies on the harbor boundary next to land that must be cut away; "
                                 "move the start or dock pose off the boundary")
        normals = [d]
        repeat = q_prev is not None and np.linalg.norm(q - q_prev) <= 1e3 * tol
        q_prev = q
        dv = np.linalg.norm(hv - q, axis=1)
        iv = int(np.argmin(dv))
        if dv[iv] <= 1e3 * tol:
            e_in, e_out = hv[iv] - hv[iv - 1], hv[(iv + 1) % nv] - hv[iv]
            reflex = e_in[0] * e_out[1] - e_in[1] * e_out[0] < 0
            # at a convex vertex the land lies beyond either edge, so no single edge line removes it
            edge_ids = [(iv - 1) % nv, iv] if reflex else []
        else:
            a, b = hv, np.roll(hv, -1, axis=0)
            ab = b - a
            tpar = np.clip(np.einsum("ij,ij->i", q - a, ab) / np.einsum("ij,ij->i", ab, ab), 0, 1)
            edge_ids = [int(np.argmin(np.linalg.norm(a + tpar[:, None] * ab - q, axis=1)))]
        for e in edge_ids if not repeat else ():
            ed = hv[(e + 1) % nv] - hv[e]
            normals.append(np.array([-ed[1], ed[0]]))
        best: Polygon | None = None
        # edge normals point into the water (CCW outline): their half-plane drops the land along that edge, and at
        # a reflex vertex the whole land wedge, which lies on the land side of both edges
        for n in normals:
            n = n / np.linalg.norm(n)
            if not np.all((pts - q) @ n > tol):
                continue
            cand = c_set.intersection(_half_plane(q + tol * n, n, 4 * scale))
            if cand.geom_type == "Polygon" and (best is None or cand.area > best.area):
                best = cand
        if best is None:
            raise PlanInfeasible("no cut separates the land from the poses to keep; use method A")
        c_set = shapely.orient_polygons(best.convex_hull)
    else:
        if not h_grown.covers(c_set):
            raise PlanInfeasible(f"S_s still holds land after {cuts} cuts; use method A")
    if not h.buffer(10 * tol).covers(c_set):
        raise PlanInfeasible("internal check failed: the convex set S_s leaves the harbor")
    return c_set
