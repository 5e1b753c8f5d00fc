"""Polygon helpers shared by the planner's methods (thesis 2.1.1, 3.2.5).

Conventions used throughout:

- Points are ``(x, y)`` in metres in the local harbor frame, x north and y east (the NED plane).
- A polygon is an ``(n, 2)`` vertex array without the closing vertex, in either orientation, or a shapely
  ``Polygon`` (holes allowed where a function says so). "Counter-clockwise" means positive shoelace area in
  the (x, y) plane as written, i.e. the orientation of ``fmus/data/*.toml`` hull vertices.
- A convex polygon in half-space form is ``(A, b)`` with unit outward normals in the rows of ``A`` and
  ``A p <= b`` for the points ``p`` inside (eq. 2.1.1, 3.2.22). Because the normals are unit vectors,
  ``b - A p`` is the distance in metres from ``p`` to each edge line.
- A pose is ``eta = [x, y, psi]`` (m, m, rad); body-frame hull vertices map to the world by
  ``R1(psi) v + [x, y]`` with ``R1`` of eq. 3.2.24.

Nothing here knows about a particular planning method.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon

from ..errors import PlannerConfigError, PlannerError

__all__ = [
    "Clearance",
    "GeometryError",
    "as_polygon",
    "as_vertices",
    "clip_convex",
    "coerce_polygon",
    "convex_pieces",
    "free_space",
    "free_space_polygon",
    "halfspaces",
    "hull_at_pose",
    "hull_fit_headings",
    "hull_half_length",
    "hull_half_width",
    "hull_polygon",
    "is_convex",
    "points_in_halfspaces",
    "points_in_polygon",
    "rotation",
    "signed_area",
    "signed_clearance",
]


class GeometryError(PlannerError, ValueError):
    """A polygon that cannot be used as given (wrong shape, degenerate, not convex where required, invalid).

    A ``ValueError`` (bad input) under the package root ``PlannerError``. It belongs in ``planner/errors.py``
    and lives here only until it is moved there.
    """


def as_vertices(polygon) -> np.ndarray:
    """Vertices of ``polygon`` as a float ``(n, 2)`` array without the closing vertex (metres).

    Accepts an ``(n, 2)`` array-like or a shapely ``Polygon`` (its exterior ring; holes are ignored).
    Raises ``GeometryError`` for fewer than three vertices, a wrong shape or non-finite coordinates.
    """
    if isinstance(polygon, Polygon):
        if polygon.is_empty:
            raise GeometryError("polygon is empty")
        v = np.asarray(polygon.exterior.coords, dtype=float)[:-1]
    else:
        v = np.asarray(polygon, dtype=float)
        if v.ndim != 2 or v.shape[1] != 2:
            raise GeometryError(f"polygon must be an (n, 2) array of [x, y] vertices, got shape {v.shape}")
        if len(v) > 1 and np.array_equal(v[0], v[-1]):
            v = v[:-1]
    if len(v) < 3:
        raise GeometryError(f"polygon needs at least 3 vertices, got {len(v)}")
    if not np.all(np.isfinite(v)):
        raise GeometryError("polygon has non-finite coordinates")
    return v


def as_polygon(polygon) -> Polygon:
    """``polygon`` as a valid shapely ``Polygon`` with positive area (holes kept if given as shapely).

    Raises ``GeometryError`` naming the GEOS reason when the polygon is invalid (self-intersecting, ...).
    """
    poly = polygon if isinstance(polygon, Polygon) else Polygon(as_vertices(polygon))
    if poly.is_empty:
        raise GeometryError("polygon is empty")
    if not poly.is_valid:
        raise GeometryError(f"polygon is invalid: {shapely.is_valid_reason(poly)}")
    if poly.area <= 0.0:
        raise GeometryError("polygon has zero area")
    return poly


def signed_area(polygon) -> float:
    """Shoelace area (m^2) of a simple polygon: positive when counter-clockwise in the (x, y) plane."""
    v = as_vertices(polygon)
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _drop_repeats(v: np.ndarray, eps: float) -> np.ndarray:
    keep = np.linalg.norm(v - np.roll(v, 1, axis=0), axis=1) > eps
    return v[keep] if keep.sum() >= 3 else v


def _turns(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cross and dot products of consecutive edges; entry i is the turn at vertex i."""
    d = np.roll(v, -1, axis=0) - v
    prev = np.roll(d, 1, axis=0)
    cross = prev[:, 0] * d[:, 1] - prev[:, 1] * d[:, 0]
    dot = np.einsum("ij,ij->i", prev, d)
    return cross, dot


def _scale(v: np.ndarray) -> float:
    return max(float(np.ptp(v[:, 0])), float(np.ptp(v[:, 1])), 1e-300)


def _reflex_vertex(v: np.ndarray, tol: float) -> int | None:
    """Index of a vertex that breaks convexity, or None if the polygon is convex (collinear vertices allowed)."""
    eps = tol * _scale(v)
    v = np.asarray(v, dtype=float)
    keep = np.linalg.norm(v - np.roll(v, 1, axis=0), axis=1) > eps
    idx = np.flatnonzero(keep)
    if len(idx) < 3:
        return 0
    w = v[idx]
    cross, dot = _turns(w)
    c_eps = tol * _scale(w) ** 2
    area = 0.5 * float(np.dot(w[:, 0], np.roll(w[:, 1], -1)) - np.dot(w[:, 1], np.roll(w[:, 0], -1)))
    if abs(area) <= c_eps:
        return 0
    sign = 1.0 if area > 0 else -1.0
    bad = np.flatnonzero(sign * cross < -c_eps)
    if len(bad):
        return int(idx[bad[0]])
    # No turn against the orientation; a non-simple (star-like) ring still winds more than once.
    total = float(np.sum(np.arctan2(cross, dot)))
    if abs(abs(total) - 2.0 * math.pi) > 1e-6:
        return int(idx[int(np.argmin(dot))])
    return None


def is_convex(polygon, tol: float = 1e-9) -> bool:
    """True if ``polygon`` is a simple convex polygon (collinear vertices allowed).

    ``tol`` is relative: turns with ``|cross| <= tol * extent^2`` count as straight.
    """
    return _reflex_vertex(as_vertices(polygon), tol) is None


def halfspaces(polygon, tol: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """Half-space form ``(A, b)`` of a convex polygon: unit outward normals, ``A p <= b`` inside (eq. 2.1.1).

    Works for clockwise and counter-clockwise input. Zero-length edges are dropped and collinear
    consecutive edges merged, so every row is a distinct edge line. Raises ``GeometryError`` naming the
    offending vertex when the polygon is not convex.
    """
    v = as_vertices(polygon)
    bad = _reflex_vertex(v, tol)
    if bad is not None:
        raise GeometryError(
            f"polygon is not convex (vertex {bad} at {v[bad].tolist()}); split it into convex pieces "
            "(planner.geometry.polygons.convex_pieces) or use its convex hull"
        )
    v = _drop_repeats(v, tol * _scale(v))
    if signed_area(v) < 0:
        v = v[::-1]
    d = np.roll(v, -1, axis=0) - v
    length = np.linalg.norm(d, axis=1)
    ok = length > tol * _scale(v)
    n = np.stack([d[ok, 1], -d[ok, 0]], axis=1) / length[ok, None]
    b = np.einsum("ij,ij->i", n, v[ok])
    same = np.einsum("ij,ij->i", n, np.roll(n, 1, axis=0)) > 1.0 - 1e-12
    if same.all():
        same[:] = False
    return n[~same].copy(), b[~same].copy()


def points_in_halfspaces(A: np.ndarray, b: np.ndarray, points, tol: float = 1e-9) -> np.ndarray | bool:
    """Whether each point satisfies ``A p <= b + tol`` (``tol`` in metres for unit normals).

    ``points`` is ``(2,)`` (returns a bool) or ``(..., 2)`` (returns a bool array of shape ``(...)``).
    """
    p = np.asarray(points, dtype=float)
    inside = np.all(p @ np.asarray(A, float).T <= np.asarray(b, float) + tol, axis=-1)
    return bool(inside) if p.ndim == 1 else inside


def points_in_polygon(polygon, points, *, boundary: bool = True) -> np.ndarray | bool:
    """Whether each point lies in a general polygon (non-convex, holes allowed), vectorised by shapely.

    ``boundary=True`` counts points on the boundary as inside. ``points`` is ``(2,)`` or ``(m, 2)``.
    """
    geom = polygon if isinstance(polygon, (Polygon, MultiPolygon)) else Polygon(as_vertices(polygon))
    p = np.asarray(points, dtype=float)
    flat = p.reshape(-1, 2)
    fn = shapely.intersects_xy if boundary else shapely.contains_xy
    inside = fn(geom, flat[:, 0], flat[:, 1])
    return bool(inside[0]) if p.ndim == 1 else inside.reshape(p.shape[:-1])


def rotation(psi) -> np.ndarray:
    """Body-to-NED rotation R1(psi) of eq. 3.2.24: ``(2, 2)`` for a scalar, ``(m, 2, 2)`` for ``(m,)`` angles."""
    psi = np.asarray(psi, dtype=float)
    c, s = np.cos(psi), np.sin(psi)
    return np.stack([np.stack([c, -s], axis=-1), np.stack([s, c], axis=-1)], axis=-2)


def hull_at_pose(hull, eta) -> np.ndarray:
    """World vertices ``R1(psi) v + [x, y]`` of body-frame hull vertices at pose(s) ``eta`` (eq. 3.2.23).

    ``hull`` is ``(n, 2)`` in the body frame (x forward, y starboard, metres). ``eta`` is ``[x, y, psi]``
    (returns ``(n, 2)``) or ``(m, 3)`` (returns ``(m, n, 2)``).
    """
    v = as_vertices(hull)
    eta = np.asarray(eta, dtype=float)
    if eta.shape == (3,):
        return v @ rotation(eta[2]).T + eta[:2]
    if eta.ndim != 2 or eta.shape[1] != 3:
        raise GeometryError(f"eta must be [x, y, psi] or an (m, 3) array, got shape {eta.shape}")
    c = np.cos(eta[:, 2])[:, None]
    s = np.sin(eta[:, 2])[:, None]
    x = c * v[None, :, 0] - s * v[None, :, 1] + eta[:, 0:1]
    y = s * v[None, :, 0] + c * v[None, :, 1] + eta[:, 1:2]
    return np.stack([x, y], axis=-1)


def hull_polygon(hull, eta) -> Polygon:
    """The hull at pose ``eta = [x, y, psi]`` as a shapely ``Polygon`` (metres)."""
    return Polygon(hull_at_pose(hull, eta))


def free_space(harbor, obstacles: Iterable = ()) -> Polygon | MultiPolygon:
    """Water the vessel may use: ``harbor`` minus the union of ``obstacles`` (shapely geometry, metres).

    ``harbor`` may be non-convex and have holes (islands). The result is a ``Polygon``, or a
    ``MultiPolygon`` when the obstacles cut the harbor into disconnected pieces (a wall across it), or an
    empty ``Polygon`` when nothing is left.
    """
    h = as_polygon(harbor)
    obs = [as_polygon(o) for o in obstacles]
    if not obs:
        return h
    free = h.difference(shapely.union_all(obs))
    if isinstance(free, (Polygon, MultiPolygon)):
        return free
    parts = [g for g in getattr(free, "geoms", []) if isinstance(g, Polygon) and g.area > 0]
    if not parts:
        return Polygon()
    return parts[0] if len(parts) == 1 else MultiPolygon(parts)


def clip_convex(vertices, A: np.ndarray, b: np.ndarray, tol: float = 1e-12) -> np.ndarray:
    """Convex polygon ``vertices`` intersected with the half-planes ``A p <= b`` (Sutherland-Hodgman).

    Returns the clipped vertices ``(k, 2)`` in the input orientation, ``(0, 2)`` when nothing is left.
    ``tol`` (metres) snaps points that lie within it of a clip line onto the kept side.
    """
    poly = [tuple(p) for p in as_vertices(vertices)]
    for (ax, ay), bb in zip(np.asarray(A, float), np.asarray(b, float)):
        poly = _clip(poly, float(ax), float(ay), float(bb), tol)
        if len(poly) < 3:
            return np.zeros((0, 2))
    return np.asarray(poly, dtype=float)


def _clip(poly: list, ax: float, ay: float, b: float, tol: float) -> list:
    """One Sutherland-Hodgman step on a vertex list: keep ``ax x + ay y <= b``. Pure Python (small polygons)."""
    out = []
    if not poly:
        return out
    px, py = poly[-1]
    sp = ax * px + ay * py - b
    if -tol <= sp <= tol:
        sp = 0.0
    for qx, qy in poly:
        sq = ax * qx + ay * qy - b
        if -tol <= sq <= tol:
            sq = 0.0
        if sq <= 0.0:
            if sp > 0.0 and sq < 0.0:
                t = sp / (sp - sq)
                out.append((px + t * (qx - px), py + t * (qy - py)))
            out.append((qx, qy))
        elif sp < 0.0:
            t = sp / (sp - sq)
            out.append((px + t * (qx - px), py + t * (qy - py)))
        px, py, sp = qx, qy, sq
    return out


def _area(poly: list) -> float:
    """Unsigned shoelace area of a vertex list (pure Python)."""
    s = 0.0
    px, py = poly[-1]
    for qx, qy in poly:
        s += px * qy - py * qx
        px, py = qx, qy
    return abs(0.5 * s)


def convex_pieces(polygon, tol: float = 1e-9) -> list[np.ndarray]:
    """Split a polygon (non-convex, holes allowed, or a MultiPolygon) into convex pieces, CCW ``(k, 2)`` each.

    Constrained Delaunay triangulation (thesis 2.1.3) followed by Hertel-Mehlhorn merging: adjacent pieces
    are joined across a shared diagonal, longest diagonal first, whenever the union stays convex. The
    pieces tile the polygon (disjoint interiors). A convex polygon is returned as one piece.
    """
    geom = polygon if isinstance(polygon, (Polygon, MultiPolygon)) else Polygon(as_vertices(polygon))
    parts = list(geom.geoms) if isinstance(geom, MultiPolygon) else [geom]
    out: list[np.ndarray] = []
    for part in parts:
        if part.is_empty or part.area <= 0:
            continue
        if not part.interiors and is_convex(part, tol):
            v = as_vertices(part)
            out.append(v if signed_area(v) > 0 else v[::-1])
            continue
        tris = shapely.constrained_delaunay_triangles(part)
        pieces = []
        for t in tris.geoms:
            if t.area <= tol * part.area:
                continue
            c = [tuple(p) for p in np.asarray(t.exterior.coords)[:-1]]
            if signed_area(np.asarray(c)) < 0:
                c = c[::-1]
            pieces.append(c)
        out.extend(np.asarray(_strip_collinear(p, tol), dtype=float) for p in _merge_convex(pieces, tol))
    return out


def _merge_convex(pieces: list[list[tuple]], tol: float) -> list[list[tuple]]:
    """Hertel-Mehlhorn: greedily merge CCW convex pieces across shared edges while the union stays convex."""
    pieces = [list(p) for p in pieces]
    alive = [True] * len(pieces)
    merged = True
    while merged:
        merged = False
        owner: dict[frozenset, list[int]] = {}
        for k, p in enumerate(pieces):
            if not alive[k]:
                continue
            for a, b in zip(p, p[1:] + p[:1]):
                owner.setdefault(frozenset((a, b)), []).append(k)
        shared = [(e, ks) for e, ks in owner.items() if len(ks) == 2 and len(e) == 2]
        shared.sort(key=lambda item: -math.dist(*tuple(item[0])))
        for e, (k1, k2) in shared:
            a, b = tuple(e)
            p, q = pieces[k1], pieces[k2]
            i = p.index(a)
            if p[(i + 1) % len(p)] != b:
                a, b = b, a
                i = p.index(a)
            # p has edge a->b, q has b->a: walk p from b round to a, then q strictly between a and b.
            j = q.index(a)
            rot_p = p[(i + 1) % len(p):] + p[: (i + 1) % len(p)]
            rot_q = q[j:] + q[:j]
            cand = rot_p + rot_q[1:-1]
            if _reflex_vertex(np.asarray(cand), tol) is None:
                pieces[k1] = cand
                alive[k2] = False
                merged = True
                break
    return [p for k, p in enumerate(pieces) if alive[k]]


def _strip_collinear(poly: list[tuple], tol: float) -> list[tuple]:
    v = np.asarray(poly, dtype=float)
    cross, _ = _turns(v)
    keep = np.abs(cross) > tol * _scale(v) ** 2
    return [poly[i] for i in np.flatnonzero(keep)] if keep.sum() >= 3 else poly


def hull_fit_headings(hull, A: np.ndarray, b: np.ndarray, headings=None, tol: float = 1e-9) -> np.ndarray:
    """For each heading psi (rad), whether the hull fits inside the convex polygon ``A p <= b`` at some position.

    At a fixed heading the feasible positions of the CO are the polygon eroded by the rotated hull,
    ``{p : A p <= b - max_i A R1(psi) v_i}`` (the Minkowski difference; eq. 3.2.23 read as a condition on
    ``p``). It is non-empty iff some intersection of two of its edge lines satisfies every constraint
    (within ``tol`` metres), which is tested for all headings at once. Default headings: 72 (every 5 deg).
    Returns a bool array with one entry per heading.
    """
    v = as_vertices(hull)
    A = np.asarray(A, dtype=float)
    b = np.asarray(b, dtype=float)
    psi = np.linspace(0.0, 2.0 * math.pi, 72, endpoint=False) if headings is None else np.atleast_1d(headings)
    world = np.einsum("gij,nj->gni", rotation(np.asarray(psi, float)), v)  # (G, n, 2)
    shrunk = b[None, :] - np.max(np.einsum("kd,gnd->gkn", A, world), axis=2)  # (G, m)
    m = len(A)
    i, j = np.triu_indices(m, k=1)
    det = A[i, 0] * A[j, 1] - A[i, 1] * A[j, 0]
    ok = np.abs(det) > 1e-12
    i, j, det = i[ok], j[ok], det[ok]
    if len(i) == 0:
        return np.zeros(len(psi), dtype=bool)
    bi, bj = shrunk[:, i], shrunk[:, j]  # (G, P)
    px = (bi * A[j, 1] - bj * A[i, 1]) / det
    py = (A[i, 0] * bj - A[j, 0] * bi) / det
    slack = shrunk[:, None, :] - (px[..., None] * A[None, None, :, 0] + py[..., None] * A[None, None, :, 1])
    return np.any(np.all(slack >= -tol, axis=2), axis=1)


@dataclass(frozen=True, eq=False)
class Clearance:
    """Signed clearance of a convex hull against land and obstacles, prepared once for many poses.

    The blocked set (land and obstacles) is held as the outer half-planes of the harbor's convex hull plus
    convex pieces: land pockets and islands inside that convex hull (``convex_pieces``) and the obstacles
    (split into convex pieces when they are not convex). The clearance of a hull is the minimum over those
    parts of its signed distance to each:

    - hull clear of the part: the Euclidean distance between the two polygons (metres, exact);
    - hull overlapping a convex piece: minus the penetration depth, the shortest translation that separates
      the two (exact for convex pairs, from the separating-axis test);
    - hull beyond an outer harbor edge: minus the distance of its farthest vertex past that edge line.

    So the value is exact when positive, zero at contact, and a penetration depth into the worst part when
    negative (a lower bound on the translation that would free the hull from all parts at once).
    """

    outer_A: np.ndarray = field(repr=False)
    """Unit outward normals of the harbor's convex hull, (K, 2)."""
    outer_b: np.ndarray = field(repr=False)
    """Offsets of the harbor's convex hull edges, (K,), metres."""
    pieces: tuple[np.ndarray, ...] = field(repr=False)
    """Convex blocked pieces (land pockets, islands, obstacles), each CCW (k, 2), metres."""

    @classmethod
    def from_map(cls, harbor, obstacles: Iterable = ()) -> Clearance:
        """Prepare the blocked set of ``harbor`` (may be non-convex, holes = islands) and ``obstacles``."""
        h = as_polygon(harbor)
        hull = h.convex_hull
        outer_A, outer_b = halfspaces(hull)
        pieces = []
        pockets = hull.difference(h)
        if not pockets.is_empty and pockets.area > 1e-12 * hull.area:
            pieces += convex_pieces(pockets)
        for o in obstacles:
            pieces += convex_pieces(as_polygon(o))
        return cls(outer_A, outer_b, tuple(pieces))

    def __post_init__(self) -> None:
        object.__setattr__(self, "_packed", _pack_pieces(self.pieces))

    def __call__(self, hull, eta, chunk: int = 4096) -> np.ndarray | float:
        """Signed clearance (metres) of the convex body-frame ``hull`` at pose(s) ``eta``.

        ``eta`` is ``[x, y, psi]`` (returns a float) or ``(m, 3)`` (returns ``(m,)``). Vectorised over poses
        (the pose axis is innermost); poses are processed in chunks of ``chunk`` to bound memory.
        """
        v = as_vertices(hull)
        hn_body, _ = halfspaces(v)
        eta = np.asarray(eta, dtype=float)
        single = eta.shape == (3,)
        etas = eta[None, :] if single else eta
        if etas.ndim != 2 or etas.shape[1] != 3:
            raise GeometryError(f"eta must be [x, y, psi] or an (m, 3) array, got shape {eta.shape}")
        out = np.empty(len(etas))
        for s in range(0, len(etas), chunk):
            out[s : s + chunk] = self._chunk(v, hn_body, etas[s : s + chunk])
        return float(out[0]) if single else out

    def _chunk(self, v: np.ndarray, hn_body: np.ndarray, etas: np.ndarray) -> np.ndarray:
        # Layout: the pose axis m is last everywhere, so reductions over the small polygon axes are cheap.
        c, s = np.cos(etas[:, 2]), np.sin(etas[:, 2])
        wx = c * v[:, 0:1] - s * v[:, 1:2] + etas[:, 0]  # (n, m) world hull vertices
        wy = s * v[:, 0:1] + c * v[:, 1:2] + etas[:, 1]
        A, b = self.outer_A, self.outer_b
        proj = A[:, 0, None, None] * wx + A[:, 1, None, None] * wy  # (K, n, m)
        best = np.min(b[:, None] - proj.max(axis=1), axis=0)
        if self._packed is None:
            return best
        pvx, pvy, pnx, pny, pb = self._packed  # (q, p, 1) each
        m = len(etas)
        # Separating axes. Piece normals: how far the hull lies beyond each piece edge.
        on_pn = pnx[None] * wx[:, None, None, :] + pny[None] * wy[:, None, None, :]  # (n, q, p, m)
        gap_p = np.max(on_pn.min(axis=0) - pb, axis=1)  # (q, m)
        # Hull normals: how far the piece lies beyond each hull edge.
        hnx = c * hn_body[:, 0:1] - s * hn_body[:, 1:2]  # (n, m)
        hny = s * hn_body[:, 0:1] + c * hn_body[:, 1:2]
        hc = hnx * wx + hny * wy
        on_hn = pvx[None] * hnx[:, None, None, :] + pvy[None] * hny[:, None, None, :]  # (n, q, p, m)
        gap_h = np.max(on_hn.min(axis=2) - hc[:, None, :], axis=0)  # (q, m)
        sep = np.maximum(gap_p, gap_h)  # < 0: overlap and -sep is the penetration depth; else <= distance
        # The gap bounds the distance from below: the exact distance is needed only for the piece with the
        # smallest gap and for the pieces whose gap is below the clearance found so far.
        cols = np.arange(m)
        first = np.argmin(sep, axis=0)
        s_first = sep[first, cols]
        d_first = np.where(s_first < 0.0, s_first, self._distance(wx, wy, first, cols))
        out = np.minimum(best, d_first)
        mask = sep < out[None, :]
        mask[first, cols] = False
        k, i = np.nonzero(mask)
        if len(i):
            sel = sep[k, i]
            d = np.where(sel < 0.0, sel, self._distance(wx, wy, k, i))
            np.minimum.at(out, i, d)
        return out

    def _distance(self, wx, wy, piece: np.ndarray, pose: np.ndarray) -> np.ndarray:
        """Distance between hull ``pose`` and convex piece ``piece`` (paired index arrays), closest vertex-edge."""
        pvx, pvy = self._packed[0][piece, :, 0].T, self._packed[1][piece, :, 0].T  # (p, P)
        ax, ay = wx[:, pose], wy[:, pose]  # (n, P)
        d1 = _point_segment_distance(ax[:, None], ay[:, None], pvx[None], pvy[None],
                                     np.roll(pvx, -1, axis=0)[None], np.roll(pvy, -1, axis=0)[None])
        d2 = _point_segment_distance(pvx[:, None], pvy[:, None], ax[None], ay[None],
                                     np.roll(ax, -1, axis=0)[None], np.roll(ay, -1, axis=0)[None])
        return np.minimum(d1.min(axis=(0, 1)), d2.min(axis=(0, 1)))


def _pack_pieces(pieces: Sequence[np.ndarray]):
    """Stack convex pieces into padded (q, p, 1) arrays of vertex x, y, normal x, y and offsets.

    Padding repeats the last vertex (a zero-length edge) and the last edge line, neither of which changes a
    minimum or maximum over the piece.
    """
    if not pieces:
        return None
    forms = [halfspaces(p) for p in pieces]
    verts = [p if signed_area(p) > 0 else p[::-1] for p in pieces]
    k = max(max(len(v) for v in verts), max(len(a) for a, _ in forms))
    pv = np.stack([np.concatenate([v, np.repeat(v[-1:], k - len(v), axis=0)]) for v in verts])
    pn = np.stack([np.concatenate([a, np.repeat(a[-1:], k - len(a), axis=0)]) for a, _ in forms])
    pb = np.stack([np.concatenate([bb, np.repeat(bb[-1:], k - len(bb))]) for _, bb in forms])
    return pv[..., 0:1], pv[..., 1:2], pn[..., 0:1], pn[..., 1:2], pb[..., None]


def _point_segment_distance(px, py, ax, ay, bx, by) -> np.ndarray:
    """Distance from points ``(px, py)`` to segments ``a``-``b``, component arrays broadcast together."""
    dx, dy = bx - ax, by - ay
    dd = dx * dx + dy * dy
    t = ((px - ax) * dx + (py - ay) * dy) / np.where(dd > 0.0, dd, 1.0)
    t = np.clip(t, 0.0, 1.0)
    rx, ry = px - ax - t * dx, py - ay - t * dy
    return np.sqrt(rx * rx + ry * ry)


def signed_clearance(hull, eta, harbor, obstacles: Iterable = ()) -> np.ndarray | float:
    """Signed clearance (m) of ``hull`` at pose(s) ``eta`` against land and obstacles; negative = penetration.

    Convenience wrapper around ``Clearance.from_map(harbor, obstacles)(hull, eta)``; build a ``Clearance``
    once when evaluating many trajectories on the same map.
    """
    return Clearance.from_map(harbor, obstacles)(hull, eta)


# --------------------------------------------------------------------------------------------------------------
# Polygon and hull helpers of method B's road map and ellipses (they name the input in their messages)
# --------------------------------------------------------------------------------------------------------------


def coerce_polygon(obj, what: str = "polygon") -> Polygon:
    """A valid, counter-clockwise shapely Polygon from a Polygon, (n, 2) vertices (m), or an object with ``.polygon``.

    (Overlaps ``as_polygon``; kept apart, with the caller's name for the input in the message and
    scenario ``ObstacleConfig``-like objects accepted, until the two are merged.)

    Raises PlannerConfigError naming ``what`` when the outline has fewer than 3 vertices, non-finite
    coordinates, zero area, or self-intersects.
    """
    if hasattr(obj, "polygon") and not isinstance(obj, Polygon):
        obj = obj.polygon
    if isinstance(obj, Polygon):
        poly = obj
    else:
        try:
            pts = np.asarray(obj, dtype=float)
        except (TypeError, ValueError) as exc:
            raise PlannerConfigError(f"{what}: expected an (n, 2) array of vertices in metres ({exc})") from None
        if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 3:
            raise PlannerConfigError(f"{what}: expected an (n, 2) array of n >= 3 vertices, got shape {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise PlannerConfigError(f"{what}: vertices must be finite numbers")
        poly = Polygon(pts)
    if poly.is_empty or not poly.is_valid or poly.area <= 0.0:
        reason = shapely.is_valid_reason(poly) if not poly.is_empty else "empty"
        raise PlannerConfigError(f"{what}: not a valid polygon with positive area ({reason}); list the vertices "
                                 "in order around the outline without crossing edges")
    return shapely.orient_polygons(poly)


def free_space_polygon(harbor, obstacles: Iterable = ()) -> Polygon | MultiPolygon:
    """Free water F = harbor minus the union of the obstacles (m). A MultiPolygon when the obstacles split it.

    (Same as ``free_space`` apart from the error messages, which name the harbor or obstacle i.)
    """
    h = coerce_polygon(harbor, "harbor")
    obs = [coerce_polygon(o, f"obstacle {i}") for i, o in enumerate(obstacles)]
    free = h.difference(shapely.union_all(obs)) if obs else h
    if free.is_empty:
        return MultiPolygon()
    if free.geom_type == "GeometryCollection":
        free = MultiPolygon([g for g in free.geoms if g.geom_type == "Polygon" and g.area > 0])
    return free


def _hull_vertices(hull) -> np.ndarray:
    v = np.asarray(getattr(hull, "hull", hull), dtype=float)
    if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 3 or not np.all(np.isfinite(v)):
        raise PlannerConfigError(f"hull: expected an (n, 2) array of n >= 3 finite body-frame vertices (m), "
                                 f"got shape {v.shape}")
    return v


def hull_half_width(hull) -> float:
    """Half-width of the hull (m): max |y| over the body-frame vertices (x forward, y starboard).

    ``hull`` is an (n, 2) vertex array or an object with a ``.hull`` array (the vessel parameter classes). The
    largest |y| rather than half the y-span keeps the value safe for a hull asymmetric about its centreline.
    """
    return float(np.max(np.abs(_hull_vertices(hull)[:, 1])))


def hull_half_length(hull) -> float:
    """Half-length of the hull (m): max |x| over the body-frame vertices (same input as ``hull_half_width``)."""
    return float(np.max(np.abs(_hull_vertices(hull)[:, 0])))
