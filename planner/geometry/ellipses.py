"""Ellipses around obstacles, and the hull points kept outside them (thesis eq. 3.2.20-3.2.21, 3.2.34f).

``fit_ellipse`` encloses an obstacle (grown by a clearance) in a small ellipse, ``ellipse_constraint_value`` is
the left side of eq. 3.2.21; ``hull_points`` puts extra points on long hull edges, ``chord_factor`` the growth
that keeps a whole chord between two points outside an ellipse. Method B constrains static obstacles this way
(``planner.method_b.method``), ``planner.dynamic`` the predicted moving ones; the OCP pieces that ride these
hull points are ``planner.ocp.hull_points``.

Chord bound: a segment of length L whose end points lie outside k E (E with semi-axes a >= b, scaled by k)
stays outside E if k >= sqrt(1 + (L / 2b)^2) (in E's unit-circle coordinates the segment is at most L / b long
and ends at radius >= k, so its nearest point to the centre is at least sqrt(k^2 - (L / 2b)^2) away).

Units: metres, radians; the local harbor frame, x north, y east.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely

from ..errors import PlannerConfigError
from .polygons import coerce_polygon

__all__ = ["Ellipse", "chord_factor", "ellipse_constraint_value", "fit_ellipse", "hull_points", "obstacle_ellipse"]


# --------------------------------------------------------------------------------------------------------------
# Elliptic obstacle constraints (eq. 3.2.20-3.2.21)
# --------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Ellipse:
    """An ellipse in the local harbor frame: ((x'/a)^2 + (y'/b)^2 <= 1 inside, x', y' along its axes)."""

    center: np.ndarray
    """Centre (o_x, o_y), shape (2,), m."""
    semi_axes: np.ndarray
    """Semi-axes (a, b), shape (2,), m; a along ``angle``, a >= b."""
    angle: float
    """Direction of the first axis, rad from north (x) towards east (y); 0 gives the thesis's axis-aligned case."""

    def level(self, points) -> np.ndarray:
        """(x'/a)^2 + (y'/b)^2 for points (k, 2) (m): < 1 inside, 1 on, > 1 outside; shape (k,)."""
        p = np.atleast_2d(np.asarray(points, dtype=float)) - self.center
        c, s = math.cos(self.angle), math.sin(self.angle)
        xl = c * p[:, 0] + s * p[:, 1]
        yl = -s * p[:, 0] + c * p[:, 1]
        return (xl / self.semi_axes[0]) ** 2 + (yl / self.semi_axes[1]) ** 2


def ellipse_constraint_value(ellipse: Ellipse, points, eps: float = 1e-6) -> np.ndarray:
    """Left side of eq. 3.2.21, -log(level + eps) + log(1 + eps), per point (k, 2): <= 0 on or outside the ellipse.

    The thesis writes it for an axis-aligned ellipse; ``level`` uses the ellipse's own axes. eps > 0 keeps the
    log finite at the centre.
    """
    if not (eps > 0 and math.isfinite(eps)):
        raise PlannerConfigError(f"eps must be a small positive number, got {eps!r}")
    return -np.log(ellipse.level(points) + eps) + math.log(1.0 + eps)


def _axis_angle(a: float) -> float:
    """Direction of an undirected axis, in (-pi/2, pi/2]."""
    a = math.remainder(a, math.pi)
    return a + math.pi if a <= -math.pi / 2 else a


_BUFFER_QUAD_SEGS = 8


def _aligned_min_area_ellipse(pts: np.ndarray, semi0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-area axis-aligned ellipse holding ``pts`` (k, 2): (centre, semi-axes), by a log-barrier Newton method.

    Convex form: the ellipse {x : ||P x + b|| <= 1} with P = diag(p1, p2) > 0 has centre -b / p and semi-axes
    1 / p; minimise -log p1 - log p2 subject to g_i = (p1 x_i + b1)^2 + (p2 y_i + b2)^2 <= 1, jointly convex in
    z = (p1, p2, b1, b2). Barrier path t = 1, 50, 2500, ... to a duality gap n / t < 1e-6 (log-area within 1e-6
    of the least); Newton steps with backtracking, floored at the damped step that self-concordance makes safe.
    ``semi0``: semi-axes of an axis-aligned ellipse centred at the origin that holds the points (start point).
    """
    scale = float(np.max(np.abs(pts)))
    n = len(pts)
    amat = np.zeros((n, 4))
    bmat = np.zeros((n, 4))
    amat[:, 0], amat[:, 2] = pts[:, 0] / scale, 1.0
    bmat[:, 1], bmat[:, 3] = pts[:, 1] / scale, 1.0
    z = np.array([scale / (1.2 * semi0[0]), scale / (1.2 * semi0[1]), 0.0, 0.0])

    def merit(z: np.ndarray, t: float) -> float:
        u, w = amat @ z, bmat @ z
        slack = 1.0 - u * u - w * w
        if z[0] <= 0 or z[1] <= 0 or slack.min() <= 0:
            return math.inf
        return -t * math.log(z[0] * z[1]) - float(np.log(slack).sum())

    t = 1.0
    while True:
        for _ in range(60):
            u, w = amat @ z, bmat @ z
            inv = 1.0 / (1.0 - u * u - w * w)
            gg = 2.0 * (u[:, None] * amat + w[:, None] * bmat)
            grad = gg.T @ inv
            grad[:2] -= t / z[:2]
            hess = 2.0 * ((amat.T * inv) @ amat + (bmat.T * inv) @ bmat) + (gg.T * inv * inv) @ gg
            hess[0, 0] += t / z[0] ** 2
            hess[1, 1] += t / z[1] ** 2
            step = -np.linalg.solve(hess, grad)
            dec = float(-grad @ step)
            if dec < 1e-10:
                break
            # largest step keeping every g_i < 1 and p > 0 (g_i is quadratic along the step)
            du, dw = amat @ step, bmat @ step
            qa = du * du + dw * dw
            qb = 2.0 * (u * du + w * dw)
            qc = u * u + w * w - 1.0
            # positive root of qa a^2 + qb a + qc (qc < 0, qa >= 0) in the cancellation-free form -2 qc / (qb + D)
            den = 0.5 * (qb + np.sqrt(qb * qb - 4 * qa * qc))
            roots = np.where(den > 0, -qc / np.maximum(den, 1e-300), np.inf)
            amax = min(float(roots.min()), *(-z[k] / step[k] for k in (0, 1) if step[k] < 0), math.inf)
            lam = math.sqrt(dec)
            a = min(1.0, 0.99 * amax)
            if lam >= 0.25:
                # backtrack, but never below the damped step 1 / (1 + lambda) that self-concordance guarantees
                f0, floor = merit(z, t), 1.0 / (1.0 + lam)
                while a > floor and merit(z + a * step, t) > f0 - 0.25 * a * dec:
                    a *= 0.5
                a = max(a, min(floor, 0.99 * amax))
            z = z + a * step
        if n / t < 1e-6:
            break
        t *= 50.0
    p, b = z[:2], z[2:]
    return -b / p * scale, scale / p


def fit_ellipse(obstacle_polygon, hull_margin: float = 0.0) -> Ellipse:
    """A small ellipse enclosing the obstacle (grown by ``hull_margin`` m), aligned with its minimum rotated rectangle.

    The thesis fits axis-aligned ellipses; we align the axes with the obstacle's minimum rotated rectangle and
    take, among ellipses with those axes, the one of least area that contains the obstacle (a small convex
    programme, see ``_aligned_min_area_ellipse``). For a rectangle with half-sides (p, q) that is semi-axes
    (sqrt 2 p, sqrt 2 q) through its corners, used in closed form; a square of side a gets the circumscribed
    circle r = a / sqrt 2.

    With ``hull_margin`` > 0 the ellipse encloses every point within that distance of the obstacle: it is fitted
    to a round buffer whose radius is enlarged so the buffer's chords lie outside the true offset curve. The
    result is finally scaled up, if rounding requires, so that every fitted vertex has level <= 1.
    """
    poly = coerce_polygon(obstacle_polygon, "obstacle")
    if not (hull_margin >= 0 and math.isfinite(hull_margin)):
        raise PlannerConfigError(f"hull_margin must be a finite length >= 0 m, got {hull_margin!r}")
    rect = shapely.oriented_envelope(poly)
    rc = np.asarray(rect.exterior.coords)[:4]
    e0, e1 = rc[1] - rc[0], rc[2] - rc[1]
    major = e0 if np.linalg.norm(e0) >= np.linalg.norm(e1) else e1
    angle = _axis_angle(math.atan2(major[1], major[0]))
    c, s = math.cos(angle), math.sin(angle)
    axes = np.array([[c, -s], [s, c]])
    half = 0.5 * np.array([max(np.linalg.norm(e0), np.linalg.norm(e1)), min(np.linalg.norm(e0), np.linalg.norm(e1))])
    center0 = rc.mean(axis=0)

    if hull_margin == 0.0 and abs(poly.area - rect.area) <= 1e-9 * rect.area:
        ell = Ellipse(center0, math.sqrt(2.0) * half, angle)
        pts = rc
    else:
        grown = poly
        if hull_margin > 0:
            radius = hull_margin / math.cos(math.pi / (4 * _BUFFER_QUAD_SEGS))
            grown = poly.buffer(radius, quad_segs=_BUFFER_QUAD_SEGS)
            half = half + radius
        pts = np.asarray(grown.exterior.coords)[:-1]
        ctr_local, semi = _aligned_min_area_ellipse((pts - center0) @ axes, math.sqrt(2.0) * half)
        ell = Ellipse(center0 + axes @ ctr_local, semi, angle)
        if semi[1] > semi[0]:
            ell = Ellipse(ell.center, semi[::-1].copy(), _axis_angle(angle + math.pi / 2))
    worst = float(np.max(ell.level(pts)))
    if worst > 1.0:
        ell = Ellipse(ell.center, ell.semi_axes * math.sqrt(worst) * (1 + 1e-12), ell.angle)
    return ell


# --------------------------------------------------------------------------------------------------------------
# Hull points and ellipse growth
# --------------------------------------------------------------------------------------------------------------


def hull_points(hull: np.ndarray, splits: Sequence[int]) -> np.ndarray:
    """Body-frame hull vertices with ``splits[i]`` equally spaced points inserted on edge i (v_i -> v_i+1), (p, 2).

    The order is v_0, edge-0 points, v_1, edge-1 points, ...; the same affine combinations of the world
    vertices give the world points (``planner.ocp.hull_points.HullPointEllipseConstraint``).
    """
    v = np.asarray(hull, dtype=float)
    out = []
    for i in range(len(v)):
        a, b = v[i], v[(i + 1) % len(v)]
        out.append(a)
        m = int(splits[i])
        out += [a + (j / (m + 1)) * (b - a) for j in range(1, m + 1)]
    return np.array(out)


def _splits_for(hull: np.ndarray, target_chord: float, max_points: int) -> tuple[int, ...]:
    """Points to insert per hull edge so no chord exceeds ``target_chord`` (m), within ``max_points`` in all."""
    v = np.asarray(hull, dtype=float)
    lens = np.linalg.norm(np.roll(v, -1, axis=0) - v, axis=1)
    splits = np.maximum(np.ceil(lens / max(target_chord, 1e-9)).astype(int) - 1, 0)
    budget = max(0, int(max_points) - len(v))
    while splits.sum() > budget:
        # drop a point where it costs least: on the edge whose chords stay shortest without it
        chord_if_less = np.where(splits > 0, lens / np.maximum(splits, 1), np.inf)
        splits[int(np.argmin(chord_if_less))] -= 1
    return tuple(int(s) for s in splits)


def chord_factor(chord: float, minor: float) -> float:
    """k = sqrt(1 + (chord / 2 b)^2): a segment of length ``chord`` (m) with both ends outside k E misses E (b =
    ``minor``, E's smaller semi-axis, m). See the module docstring."""
    return math.sqrt(1.0 + (0.5 * chord / minor) ** 2)


def obstacle_ellipse(polygon, clearance_m: float, chord_m: float = 0.0, sweep_m: float = 0.0) -> Ellipse:
    """The ellipse method B constrains hull points against (thesis 3.2.34f), for a direct use elsewhere.

    ``fit_ellipse(polygon, clearance_m)`` (encloses every point within ``clearance_m`` of the obstacle), scaled
    by ``chord_factor(chord_m, b) * chord_factor(sweep_m, b)`` so that hull edges up to ``chord_m`` between
    constrained points and point motions up to ``sweep_m`` per interval stay outside the grown ellipse.
    """
    base = fit_ellipse(polygon, clearance_m)
    k = chord_factor(chord_m, base.semi_axes[1]) * chord_factor(sweep_m, base.semi_axes[1])
    return Ellipse(base.center, base.semi_axes * k, base.angle)


def _world_points(points: np.ndarray, eta: np.ndarray) -> np.ndarray:
    """Body-frame points (p, 2) at poses eta (m, 3) -> (m, p, 2)."""
    eta = np.atleast_2d(eta)
    c, s = np.cos(eta[:, 2])[:, None], np.sin(eta[:, 2])[:, None]
    x = c * points[None, :, 0] - s * points[None, :, 1] + eta[:, 0:1]
    y = s * points[None, :, 0] + c * points[None, :, 1] + eta[:, 1:2]
    return np.stack([x, y], axis=-1)
