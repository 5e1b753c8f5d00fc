"""What a run achieved, computed from the simulated trajectory only.

This is the referee: it shares no code with the planner, so a bug in the planner's constraints cannot hide
a collision here. Clearance is the least distance from the simulated hull polygon to land (outside the
harbor polygon) and to every obstacle, at the same sim time; negative values are penetration depths.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Polygon

__all__ = ["hull_vertices", "clearance", "MinClearance", "ErrorStats", "ContactMonitor", "describe_against",
           "DockMonitor", "wrap_angle", "percentiles", "body_velocity"]


def wrap_angle(a):
    """Wrap to (-pi, pi]."""
    return -((-np.asarray(a) + np.pi) % (2 * np.pi) - np.pi)


def body_velocity(eta0, eta1, h: float) -> tuple[float, float, float]:
    """The body velocity [u, v, r] over one step from pose ``eta0`` to ``eta1`` (backward difference, rotated
    with the heading at ``eta1``): the referee's velocity for a plant that outputs the pose only."""
    dx, dy = (eta1[0] - eta0[0]) / h, (eta1[1] - eta0[1]) / h
    c, s = math.cos(eta1[2]), math.sin(eta1[2])
    return (c * dx + s * dy, -s * dx + c * dy, (eta1[2] - eta0[2]) / h)


def hull_vertices(eta: np.ndarray, hull: np.ndarray) -> np.ndarray:
    """World-frame hull vertices, shape (N, n, 2), for poses eta (N, 3) and body-frame hull (n, 2)."""
    eta = np.atleast_2d(eta)
    c, s = np.cos(eta[:, 2])[:, None], np.sin(eta[:, 2])[:, None]
    bx, by = hull[None, :, 0], hull[None, :, 1]
    return np.stack([eta[:, :1] + c * bx - s * by, eta[:, 1:2] + s * bx + c * by], axis=-1)


def _penetration(a: np.ndarray, b_poly: Polygon) -> float:
    """Depth of polygon vertices ``a`` (n, 2) inside ``b_poly`` (>= 0)."""
    pts = shapely.points(a)
    inside = shapely.contains_xy(b_poly, a[:, 0], a[:, 1])
    if not inside.any():
        return 0.0
    return float(shapely.distance(pts[inside], b_poly.exterior).max())


def clearance(times: np.ndarray, eta: np.ndarray, hull: np.ndarray, harbor: Polygon,
              obstacles=()) -> tuple[np.ndarray, list[str]]:
    """Signed clearance (m) per sample and what it was measured against (``land`` or ``obstacle[i]``).

    ``obstacles``: scenario ``ObstacleConfig``s; a moving one is placed at each sample's sim time (its
    ground truth, ``messages.world``) before the comparison, so hull and obstacle are compared at the same
    instant.
    """
    from messages.world import obstacle_polygon_at
    verts = hull_vertices(eta, hull)
    hulls = shapely.polygons(verts)
    n = len(times)
    best = np.empty(n)
    what = ["land"] * n
    inside = shapely.within(hulls, harbor)
    d_land = shapely.distance(hulls, harbor.exterior)
    for i in range(n):
        if inside[i]:
            best[i] = d_land[i]
        else:
            outside = ~shapely.contains_xy(harbor, verts[i, :, 0], verts[i, :, 1])
            depth = shapely.distance(shapely.points(verts[i][outside]), harbor).max() if outside.any() else 1e-9
            best[i] = -max(float(depth), 1e-9)
    for k, ob in enumerate(obstacles):
        if ob.kind != "moving":
            polys = np.full(n, Polygon(ob.polygon), dtype=object)
        else:
            polys = shapely.polygons(np.stack([obstacle_polygon_at(ob, t) for t in times]))
        d = shapely.distance(hulls, polys)
        hit = shapely.intersects(hulls, polys)
        for i in np.nonzero(hit)[0]:
            depth = max(_penetration(verts[i], polys[i]),
                        _penetration(np.asarray(polys[i].exterior.coords[:-1]), hulls[i]), 1e-9)
            d[i] = -depth
        closer = d < best
        best = np.where(closer, d, best)
        for i in np.nonzero(closer)[0]:
            what[i] = f"obstacle[{k}]"
    return best, what


class MinClearance:
    """The least ``clearance`` of a trajectory given in chunks (as a run flushes it), when and against what.

    A sample's clearance depends on that sample alone, and the first least one of the chunks is kept, so the
    figures are those of ``clearance`` over the whole trajectory (its first ``argmin``), with no more of the
    trajectory in memory than one chunk."""

    def __init__(self, hull: np.ndarray, harbor: Polygon, obstacles=()):
        self.hull, self.harbor, self.obstacles = hull, harbor, tuple(obstacles)
        self.value: float | None = None
        """Least clearance so far (m); None before the first sample."""
        self.t: float | None = None
        """Sim time of that sample (s)."""
        self.against: str | None = None
        """``land`` or ``obstacle[i]``."""
        self.samples = 0

    def update(self, times, eta) -> None:
        """Feed the samples at ``times`` (N,) with poses ``eta`` (N, 3)."""
        times = np.asarray(times, dtype=float)
        if not len(times):
            return
        clear, what = clearance(times, np.asarray(eta, dtype=float), self.hull, self.harbor, self.obstacles)
        i = int(np.argmin(clear))
        c = float(clear[i])
        # argmin over the whole: the first NaN if there is one, else the first least value
        if self.value is None or c < self.value or (math.isnan(c) and not math.isnan(self.value)):
            self.value, self.t, self.against = c, float(times[i]), what[i]
        self.samples += len(times)


class ErrorStats:
    """Root mean square and largest magnitude per component of errors given in chunks, in constant memory.

    The RMS is from a running sum of squares (per component, each chunk summed as ``np.mean`` sums): equal to
    the RMS over all errors at once for one chunk, and to within rounding (a relative 1e-15 per chunk) over
    several; the largest magnitude is exact."""

    def __init__(self, names=("u", "v", "r")):
        self.names = tuple(names)
        self.count = 0
        self._sumsq = [0.0] * len(self.names)
        self._max = [0.0] * len(self.names)

    def update(self, err) -> None:
        """Feed errors ``err`` (N, len(names))."""
        err = np.asarray(err, dtype=float).reshape(-1, len(self.names))
        if not len(err):
            return
        for j in range(len(self.names)):
            col = err[:, j]
            self._sumsq[j] += np.sum(col ** 2)
            self._max[j] = np.maximum(self._max[j], np.max(np.abs(col)))  # a NaN stays, as in np.max
        self.count += len(err)

    def rms(self) -> dict[str, float] | None:
        if not self.count:
            return None
        return {n: float(np.sqrt(self._sumsq[j] / self.count)) for j, n in enumerate(self.names)}

    def max_abs(self) -> dict[str, float] | None:
        if not self.count:
            return None
        return {n: float(self._max[j]) for j, n in enumerate(self.names)}


def describe_against(what: str | None, obstacles=()) -> str:
    """``land`` / ``obstacle[i]`` (as ``clearance`` labels them) in words: ``land (the harbor boundary)``,
    ``obstacle 'west'``, ``obstacle #2 (moving)``."""
    if what in (None, "land"):
        return "land (the harbor boundary)"
    if what.startswith("obstacle[") and what.endswith("]"):
        k = int(what[len("obstacle["):-1])
        if k < len(obstacles):
            ob = obstacles[k]
            label = f"'{ob.name}'" if ob.name else f"#{k}"
            return f"obstacle {label}" + (f" ({ob.kind})" if ob.kind != "known" else "")
    return what


def _segments(rings) -> np.ndarray:
    """(n, 4) edges ax, ay, bx, by of closed rings given as vertex lists."""
    out = []
    for pts in rings:
        a = np.asarray(pts, dtype=float)
        out.append(np.hstack([a, np.roll(a, -1, axis=0)]))
    return np.vstack(out) if out else np.zeros((0, 4))


class ContactMonitor:
    """The referee during a run: does the simulated hull at one sample leave the water or touch an obstacle
    (moving ones where they are at that sim time)?

    Fast path: the hull lies within ``radius`` of the vessel's origin, so while that point is farther than
    ``radius`` from every edge of the harbor and of the fixed obstacles it cannot touch them (it moves less
    than ``radius`` per step, so it cannot jump an edge between two samples either); one vectorized
    point-to-segment distance, a few microseconds. Within ``radius`` of an edge, and for moving obstacles at
    every sample, the exact test: the hull polygon within the harbor and clear of each obstacle."""

    def __init__(self, hull: np.ndarray, harbor: Polygon, obstacles=()):
        self.hull = np.asarray(hull, dtype=float)
        self.radius = float(np.max(np.hypot(self.hull[:, 0], self.hull[:, 1])))
        self.harbor = harbor
        shapely.prepare(self.harbor)
        self.obstacles = tuple(obstacles)
        self._static = {k: Polygon(ob.polygon) for k, ob in enumerate(self.obstacles) if ob.kind != "moving"}
        for poly in self._static.values():
            shapely.prepare(poly)
        self._moving = [k for k, ob in enumerate(self.obstacles) if ob.kind == "moving"]
        seg = _segments([list(harbor.exterior.coords)[:-1], *(self.obstacles[k].polygon for k in self._static)])
        self._edges = [(ax, ay, bx - ax, by - ay, max((bx - ax) ** 2 + (by - ay) ** 2, 1e-300))
                       for ax, ay, bx, by in seg.tolist()]
        self._r2 = self.radius * self.radius
        self._checked = False
        """The exact test has run once (the fast path is only valid from a known clear sample on)."""

    def _near(self, x: float, y: float) -> bool:
        """Within ``radius`` of an edge (plain floats: for a few dozen edges faster than numpy)."""
        r2 = self._r2
        for ax, ay, dx, dy, d2 in self._edges:
            px, py = x - ax, y - ay
            u = (px * dx + py * dy) / d2
            u = 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)
            ex, ey = px - u * dx, py - u * dy
            if ex * ex + ey * ey <= r2:
                return True
        return False

    def check(self, t: float, eta) -> str | None:
        """``land``, ``obstacle[i]``, or None when the hull is clear."""
        if self._checked and not self._moving and not self._near(eta[0], eta[1]):
            return None
        hit = self._exact(t, eta)
        self._checked = hit is None
        return hit

    def _exact(self, t: float, eta) -> str | None:
        from messages.world import obstacle_polygon_at

        hull = Polygon(hull_vertices(np.asarray(eta, dtype=float)[None, :], self.hull)[0])
        if not self.harbor.contains(hull):
            return "land"
        for k, ob in enumerate(self.obstacles):
            poly = self._static.get(k)
            if poly is None:
                poly = Polygon(obstacle_polygon_at(ob, t))
            if poly.intersects(hull):
                return f"obstacle[{k}]"
        return None


@dataclass
class DockMonitor:
    """The dock (or target) condition: position and heading within tolerance and at rest, held for hold_s."""

    pose: tuple[float, float, float]
    position_tol_m: float
    heading_tol_rad: float
    speed_tol: float
    hold_s: float
    rest_arm_m: float = 1.0
    """Lever arm that turns yaw rate into a speed for the at-rest test (half the hull length)."""
    since: float | None = None

    def errors(self, eta, nu) -> tuple[float, float, float]:
        ex, ey = eta[0] - self.pose[0], eta[1] - self.pose[1]
        pos = math.hypot(ex, ey)
        head = abs(float(wrap_angle(eta[2] - self.pose[2])))
        speed = max(math.hypot(nu[0], nu[1]), abs(nu[2]) * self.rest_arm_m)
        return pos, head, speed

    def update(self, t: float, eta, nu) -> bool:
        """Feed one sample; True once the condition has held for hold_s."""
        pos, head, speed = self.errors(eta, nu)
        ok = pos < self.position_tol_m and head < self.heading_tol_rad and speed < self.speed_tol
        if not ok:
            self.since = None
            return False
        if self.since is None:
            self.since = t
        return t - self.since >= self.hold_s - 1e-9


def percentiles(values, qs=(50, 95)) -> dict[str, float | None]:
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return {**{("median" if q == 50 else f"p{q}"): None for q in qs}, "max": None}
    out = {("median" if q == 50 else f"p{q}"): float(np.percentile(v, q)) for q in qs}
    out["max"] = float(v.max())
    return out
