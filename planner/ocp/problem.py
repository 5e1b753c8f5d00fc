"""The docking optimal control problem (Odven 2022, eq. 3.2.26-3.2.34), built once and re-solved.

``DockingOCP(model, settings)`` transcribes

    min  integral of l(x, u, s) dt                                     (3.2.26a)
    s.t. x_dot = f(x, u), x(t0) = x0                                   (3.2.26b, g)
         x_min <= x <= x_max, u_min <= u <= u_max                      (3.2.26c-d)
         A (R1(psi) v_i + p) <= b + s,  s >= 0   for every hull vertex (3.2.23/3.2.25, 3.2.26e-f)
         -log(q_e(v_i) + eps) + log(1 + eps) <= s_e  for every vertex, ellipse  (3.2.21/3.2.34f)
                                                 (s_e fixed at 0 unless OCPSettings.ellipse_slack)

by direct collocation (section 2.4.3): N intervals of length h = T/N, a Lagrange polynomial of degree d on
Legendre (or Radau) points per interval, piecewise-constant controls, the running cost by the collocation
quadrature. The pieces are pluggable: the dynamics model (``planner.ocp.models``), the objective
(``PseudoHuberObjective`` eq. 3.2.27-3.2.29, ``QuadraticRankObjective`` eq. 3.2.30-3.2.32), the spatial
constraints (``HalfSpaceConstraint``, ``EllipseConstraint``, and ``MovingEllipseConstraint`` for predicted
moving obstacles: an ellipse whose centre is a parameter at every interval boundary, so node k sees the
obstacle where it will be at t0 + k h) and the initial guess (``line_guess``, ``hold_guess``,
``initial_guess_from_path``, ``shift``).

A Northern Clipper solve from a guess is first presolved without the rank penalty (``OCPSettings.rank_presolve``:
IPOPT needs ~3x fewer iterations in all).

Everything that changes between replans is a parameter of one compiled NLP: the initial state (through the
variable bounds), the goal pose, the weights, the polygon (padded to ``max_halfspaces`` rows, padding rows
0 p <= 1) and the ellipses (padded to ``max_ellipses``, padding inactive). Half-space rows are normalised to
unit normals, so the slack is in metres. Padding is not free: with IPOPT a row costs the same whether it is
real or padding, so size ``max_halfspaces`` to the polygons you use.

The goal heading is passed unwrapped to within pi of x0's heading, so the Clipper's quadratic heading error
(3.2.30) turns the short way; the milliAmpere's 1 - cos penalty (3.2.28) is wrap-safe anyway.

Where the spatial constraints hold: at the interval boundaries t_1..t_N (t_0 is fixed by x0, so a constraint
there could only make a replan from a slightly-outside state infeasible), and, if
``OCPSettings.spatial_at_collocation`` is set, also at the collocation points. Boundaries only is the default:
it is cheaper by a factor d + 1 in spatial rows and, measured, keeps the collocation polynomial inside the
polygon to about a millimetre (1.3 mm turning in a corner; 0.19 mm with collocation points too, at ~3x the
solve time; see ``benchmarks/bench_ocp.py``). ``OCPSettings.margin_m`` shrinks the polygon if that matters.

Variable order per stage k is [x_k, u_k, x_k1..x_kd, s_k] with the continuity constraint
x_{k+1} - p_k(t_{k+1}) = 0 first, so fatrop's structure detection sees an OCP. States and controls are scaled by
the model's ``x_scale``/``u_scale`` inside the NLP; every public array is in physical units.
"""
from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, NamedTuple, Protocol

import casadi as ca
import numpy as np

from ..errors import PlannerConfigError
from .models import MilliAmpereModel, NorthernClipperModel, PlanningModel

__all__ = [
    "OCPSettings",
    "PseudoHuberWeights",
    "QuadraticWeights",
    "PseudoHuberObjective",
    "QuadraticRankObjective",
    "Objective",
    "HalfSpaceConstraint",
    "EllipseConstraint",
    "Ellipse",
    "MovingEllipseConstraint",
    "MovingEllipse",
    "InitialGuess",
    "OCPResult",
    "DockingOCP",
    "default_objective",
    "pseudo_huber",
    "heading_penalty",
    "rank_penalty",
    "polygon_halfspaces",
    "wrap_to_pi",
    "line_guess",
    "hold_guess",
    "initial_guess_from_path",
    "guess_from_trajectory",
    "shift",
    "hold_plan",
]

SOLVERS = ("ipopt", "fatrop", "rti")
QP_SOLVERS = ("hpipm", "osqp", "qpoases", "daqp", "proxqp", "qrqp")
WARM_STARTS = ("primal", "primal_dual")
FALLBACKS = ("none", "ipopt")
IPOPT_LINEAR_SOLVER = "mumps"
"""IPOPT's linear solver (``ipopt.linear_solver``) unless ``OCPSettings.solver_options`` says otherwise."""
PRESOLVE_PUSH = 0.5
"""How far into its range a variable at a bound of the guess starts the presolve (``OCPSettings.rank_presolve``):
the azimuth thrusts, 0 in every guess, start at half their range (the azimuth angles of a thruster without
thrust are a flat direction of the NLP). Measured on 16 cold Clipper solves (method A's segments and B's first
plans from four start poses, the open harbor's first plan), presolve and final solve together, with IPOPT's own
``bound_push`` = ``bound_frac`` at 0.01 (its default) 1,457 iterations in all, 0.05 1,123, 0.1 929, 0.2 1,031,
0.3 1,048, 0.4 877, 0.5 773; this push at 0.5 (the same rule on the guess) 905. The counts of single solves move
by tens of iterations with the initial point's last digits (nonconvex), so only the trend counts."""
SCHEMES = ("legendre", "radau")


def wrap_to_pi(angle):
    """Angle(s) wrapped to [-pi, pi) (rad)."""
    return (np.asarray(angle, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


# --------------------------------------------------------------------------------------------------------------
# Objective pieces
# --------------------------------------------------------------------------------------------------------------


def pseudo_huber(dx, dy, delta):
    """Pseudo-Huber position cost (eq. 3.2.27): delta^2 (sqrt(1 + (dx^2 + dy^2)/delta^2) - 1), in m^2.

    Quadratic (~(dx^2 + dy^2)/2) near the goal, linear (~delta |d|) far from it. SX or numbers.
    """
    return delta**2 * (ca.sqrt(1 + (dx**2 + dy**2) / delta**2) - 1)


def heading_penalty(dpsi, dx, dy, delta):
    """Heading cost (eq. 3.2.28): (1 - cos(dpsi))/2 * exp(-(dx^2 + dy^2)/(2 delta^2)); wrap-safe, in [0, 1]."""
    return (1 - ca.cos(dpsi)) / 2 * ca.exp(-(dx**2 + dy**2) / (2 * delta**2))


def rank_penalty(T, W_diag, rho, eps):
    """Rank-deficiency penalty (eq. 3.2.31): rho / (eps + det(T W^-1 T^T)); W = diag(W_diag)."""
    w_inv = ca.diag(1 / ca.vertcat(*[W_diag[i] for i in range(T.shape[1])]))
    return rho / (eps + ca.det(ca.mtimes([T, w_inv, T.T])))


def _positive_tuple(name: str, value, n: int, allow_zero: bool = True) -> tuple[float, ...]:
    v = tuple(float(a) for a in np.ravel(np.asarray(value, dtype=float)))
    bad = any((a < 0 if allow_zero else a <= 0) or not math.isfinite(a) for a in v)
    if len(v) != n or bad:
        raise PlannerConfigError(f"{name} must be {n} finite {'non-negative' if allow_zero else 'positive'} "
                                 f"numbers (the diagonal), got {value!r}")
    return v


@dataclass(frozen=True)
class PseudoHuberWeights:
    """Weights of the milliAmpere objective l_MAM (eq. 3.2.29, Table A.0.3)."""

    delta: float = 10.0
    """Pseudo-Huber transition distance delta (m)."""
    heading: float = 20.0
    """Weight of the heading penalty c_psi (m^2)."""
    Q: tuple[float, float, float] = (0.0, 200.0, 100.0)
    """Diagonal of Q on nu = [u, v, r] (m^2 per (m/s)^2, per (rad/s)^2)."""
    R: tuple[float, float, float, float] = (1e-2, 1e-2, 1e-2, 1e-2)
    """Diagonal of R on u = [fx1, fy1, fx2, fy2] (m^2/N^2)."""
    slack: float = 1e3
    """Linear slack weight k_s (m^2 per m of violation, per second)."""

    def __post_init__(self):
        object.__setattr__(self, "Q", _positive_tuple("PseudoHuberWeights.Q", self.Q, 3))
        object.__setattr__(self, "R", _positive_tuple("PseudoHuberWeights.R", self.R, 4))
        _positive_tuple("PseudoHuberWeights.delta", self.delta, 1, allow_zero=False)
        _positive_tuple("PseudoHuberWeights.heading/slack", (self.heading, self.slack), 2)

    def vector(self) -> np.ndarray:
        return np.array([self.delta, self.heading, *self.Q, *self.R, self.slack])


@dataclass(frozen=True)
class QuadraticWeights:
    """Weights of the Northern Clipper objective l_NC (eq. 3.2.30-3.2.32, Table A.0.3)."""

    Q_eta: tuple[float, float, float] = (10.0, 10.0, 1000.0)
    """Diagonal of Q_eta on eta - eta_d (per m^2, m^2, rad^2)."""
    Q_nu: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Diagonal of Q_nu on nu."""
    R_f: tuple[float, float, float] = (1e-7, 1e-7, 1e-7)
    """Diagonal of R_f on the thruster forces f (per N^2)."""
    slack: float = 1e3
    """Linear slack weight k_c (per m of violation, per second)."""
    rho: float = 1.0
    """Manoeuvrability constant rho of the rank penalty (3.2.31)."""
    eps: float = 1e-3
    """Regularisation epsilon of the rank penalty (3.2.31)."""
    W: tuple[float, float, float] = (1.0, 1.0, 1.0)
    """Diagonal thrust weight matrix W of the rank penalty (3.2.31)."""

    def __post_init__(self):
        for name, n in (("Q_eta", 3), ("Q_nu", 3), ("R_f", 3)):
            object.__setattr__(self, name, _positive_tuple(f"QuadraticWeights.{name}", getattr(self, name), n))
        object.__setattr__(self, "W", _positive_tuple("QuadraticWeights.W", self.W, 3, allow_zero=False))
        _positive_tuple("QuadraticWeights.slack/rho", (self.slack, self.rho), 2)
        _positive_tuple("QuadraticWeights.eps", self.eps, 1, allow_zero=False)

    def vector(self) -> np.ndarray:
        return np.array([*self.Q_eta, *self.Q_nu, *self.R_f, self.slack, self.rho, self.eps, *self.W])


class Objective(Protocol):
    """A running cost l(x, u) plus a linear slack weight; weights enter as NLP parameters."""

    weights: Any
    n_weights: int

    def pack(self, weights: Any | None) -> np.ndarray:
        """The numeric weight vector (``weights`` overrides the objective's own)."""

    def stage_cost(self, model: PlanningModel, x: ca.SX, u: ca.SX, goal: ca.SX, w: ca.SX) -> ca.SX:
        """l(x, u) without the slack term, on physical x (nx,), u (nu,), goal (3,), weights w (n_weights,)."""

    def slack_weight(self, w: ca.SX) -> ca.SX:
        """k_s, the cost per metre of slack per second."""

    # Optional: ``presolve_weights(weights) -> weights | None``, the weights of a first, easier solve from a guess
    # (``OCPSettings.rank_presolve``); None: no such solve.


class _WeightedObjective:
    weights_type: type = object

    def __init__(self, weights=None):
        self.weights = weights if weights is not None else self.weights_type()
        if not isinstance(self.weights, self.weights_type):
            raise PlannerConfigError(f"{type(self).__name__} takes {self.weights_type.__name__}, "
                                     f"got {type(self.weights).__name__}")
        self.n_weights = len(self.weights.vector())

    def pack(self, weights=None) -> np.ndarray:
        w = self.weights if weights is None else weights
        if not isinstance(w, self.weights_type):
            raise PlannerConfigError(f"weights for {type(self).__name__} must be {self.weights_type.__name__}, "
                                     f"got {type(w).__name__}")
        return w.vector()

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.weights!r})"


class PseudoHuberObjective(_WeightedObjective):
    """milliAmpere objective (eq. 3.2.29): c_xy + k_psi c_psi + nu^T Q nu + u^T R u (+ k_s s).

    c_xy is the pseudo-Huber cost (3.2.27) and c_psi the heading penalty (3.2.28), which is wrap-safe.
    """

    weights_type = PseudoHuberWeights

    def stage_cost(self, model, x, u, goal, w):
        delta, k_psi, q, r = w[0], w[1], w[2:5], w[5:9]
        dx, dy = x[0] - goal[0], x[1] - goal[1]
        nu = x[3:6]
        f = model.forces(u)
        return (pseudo_huber(dx, dy, delta) + k_psi * heading_penalty(x[2] - goal[2], dx, dy, delta)
                + ca.dot(q * nu, nu) + ca.dot(r * f, f))

    def slack_weight(self, w):
        return w[9]


class QuadraticRankObjective(_WeightedObjective):
    """Northern Clipper objective (eq. 3.2.32): ||eta - eta_d||^2_Q_eta + ||nu||^2_Q_nu + ||f||^2_R_f
    + rho / (eps + det(T(alpha) W^-1 T(alpha)^T)) (+ k_c s).

    The heading error psi - psi_d is not wrap-safe by itself: ``DockingOCP.solve`` passes the goal heading
    unwrapped to within pi of the initial heading, so the error is the short way round at t0.
    """

    weights_type = QuadraticWeights

    def stage_cost(self, model, x, u, goal, w):
        q_eta, q_nu, r_f = w[0:3], w[3:6], w[6:9]
        rho, eps, w_diag = w[10], w[11], w[12:15]
        e = x[0:3] - goal
        nu = x[3:6]
        f = model.forces(u)
        return (ca.dot(q_eta * e, e) + ca.dot(q_nu * nu, nu) + ca.dot(r_f * f, f)
                + rank_penalty(model.thrust_matrix(x), w_diag, rho, eps))

    def slack_weight(self, w):
        return w[9]

    def presolve_weights(self, weights: QuadraticWeights | None = None) -> QuadraticWeights | None:
        """The weights without the rank penalty (rho = 0), for the presolve of ``OCPSettings.rank_presolve``; None
        when rho is 0 already (nothing to take out)."""
        w = self.weights if weights is None else weights
        return dataclasses.replace(w, rho=0.0) if w.rho > 0 else None


def default_objective(model: PlanningModel) -> Objective:
    """The thesis objective for ``model``: pseudo-Huber for milliAmpere, quadratic + rank for the Clipper."""
    if isinstance(model, MilliAmpereModel):
        return PseudoHuberObjective()
    if isinstance(model, NorthernClipperModel):
        return QuadraticRankObjective()
    raise PlannerConfigError(f"no default objective for {type(model).__name__}: pass objective=... to "
                             "DockingOCP")


# --------------------------------------------------------------------------------------------------------------
# Spatial constraints
# --------------------------------------------------------------------------------------------------------------


def polygon_halfspaces(polygon, *, tol: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """Half-spaces (A, b), A (s, 2) with unit rows, of a convex polygon: A p <= b inside (eq. 3.2.22).

    ``polygon`` is (A, b), a shapely Polygon, or a vertex list (n, 2) in either orientation (metres, local NED
    x-y). Raises PlannerConfigError for a non-convex polygon, holes, or zero rows.
    """
    if isinstance(polygon, tuple) and len(polygon) == 2 and np.ndim(polygon[1]) == 1:
        A = np.asarray(polygon[0], dtype=float)
        b = np.asarray(polygon[1], dtype=float).ravel()
        if A.ndim != 2 or A.shape[1] != 2 or A.shape[0] != b.shape[0]:
            raise PlannerConfigError(f"polygon (A, b) must have A (s, 2) and b (s,), got {A.shape} and {b.shape}")
        norm = np.linalg.norm(A, axis=1)
        if np.any(norm < tol):
            raise PlannerConfigError(f"polygon (A, b) has zero rows {np.flatnonzero(norm < tol).tolist()}; "
                                     "drop them")
        return A / norm[:, None], b / norm
    if hasattr(polygon, "exterior"):
        if len(polygon.interiors):
            raise PlannerConfigError("polygon has holes; the OCP needs a convex region (method A decomposes "
                                     "the harbor, method B models obstacles as ellipses)")
        verts = np.asarray(polygon.exterior.coords, dtype=float)[:-1]
    else:
        verts = np.asarray(polygon, dtype=float)
    if verts.ndim != 2 or verts.shape[1] != 2 or len(verts) < 3:
        raise PlannerConfigError(f"polygon vertices must be an (n >= 3, 2) array, got shape {verts.shape}")
    if np.allclose(verts[0], verts[-1]):
        verts = verts[:-1]
    area2 = np.sum(verts[:, 0] * np.roll(verts[:, 1], -1) - np.roll(verts[:, 0], -1) * verts[:, 1])
    if abs(area2) < tol:
        raise PlannerConfigError("polygon has zero area")
    if area2 < 0:
        verts = verts[::-1]
    edges = np.roll(verts, -1, axis=0) - verts
    lengths = np.linalg.norm(edges, axis=1)
    keep = lengths > tol
    verts, edges, lengths = verts[keep], edges[keep], lengths[keep]
    nxt, nxt_len = np.roll(edges, -1, axis=0), np.roll(lengths, -1)
    turn = (edges[:, 0] * nxt[:, 1] - edges[:, 1] * nxt[:, 0]) / (lengths * nxt_len)  # sin of the turn angle
    if np.any(turn < -1e-9):
        bad = (int(np.flatnonzero(turn < -1e-9)[0]) + 1) % len(verts)
        raise PlannerConfigError(f"polygon is not convex (at vertex {bad} of the counter-clockwise vertex "
                                 "list); the OCP needs a convex region: use method A (convex decomposition) or "
                                 "the largest convex subset")
    # An edge collinear with the one before it repeats that row; drop it so it does not use a slot.
    dup = np.roll(np.abs(turn) <= 1e-9, 1)
    normals = np.column_stack([edges[:, 1], -edges[:, 0]]) / lengths[:, None]
    A, pts = normals[~dup], verts[~dup]
    return A, np.einsum("ij,ij->i", A, pts)


@dataclass(frozen=True)
class Ellipse:
    """An elliptic obstacle (eq. 3.2.20-3.2.21): centre (m), semi-axes x_a, y_a (m), rotation (rad, from the
    NED x axis to the ellipse's x_a axis)."""

    x: float
    y: float
    a: float
    b: float
    angle: float = 0.0

    def __post_init__(self):
        if not (self.a > 0 and self.b > 0):
            raise PlannerConfigError(f"Ellipse semi-axes must be positive, got a={self.a}, b={self.b}")


class HalfSpaceConstraint:
    """Hull vertices inside a convex polygon (eq. 3.2.23/3.2.25): A (R1(psi) v_i + p) - b - s <= 0.

    Parameters: ``max_rows`` unit-normal rows [a_x, a_y, b]; unused rows are 0 p <= 1, i.e. -1 - s <= 0,
    strictly inactive. ``margin`` (m) moves every real edge inward (b - margin). Keyword in
    ``DockingOCP.solve``: ``polygon``. ``None`` means no polygon (all rows padding).
    """

    key = "polygon"

    def __init__(self, max_rows: int = 16, margin: float = 0.0):
        if int(max_rows) < 1:
            raise PlannerConfigError(f"HalfSpaceConstraint.max_rows must be >= 1, got {max_rows}")
        if not (margin >= 0 and math.isfinite(margin)):
            raise PlannerConfigError(f"HalfSpaceConstraint.margin must be >= 0 m, got {margin}")
        self.max_rows = int(max_rows)
        self.margin = float(margin)
        self.n_params = 3 * self.max_rows

    def pack(self, polygon) -> np.ndarray:
        A = np.zeros((self.max_rows, 2))
        b = np.ones(self.max_rows)
        if polygon is not None:
            Ap, bp = polygon_halfspaces(polygon)
            if len(bp) > self.max_rows:
                raise PlannerConfigError(f"polygon has {len(bp)} half-spaces but the OCP was built for "
                                         f"{self.max_rows}; build it with OCPSettings(max_halfspaces="
                                         f"{len(bp)}) or simplify the polygon")
            A[: len(bp)], b[: len(bp)] = Ap, bp - self.margin
        return np.concatenate([A[:, 0], A[:, 1], b])

    def expr(self, points: ca.SX, p: ca.SX, s: ca.SX) -> ca.SX:
        """Rows (<= 0) for world points (2, n_vertices)."""
        m = self.max_rows
        A = ca.horzcat(p[0:m], p[m : 2 * m])
        b = p[2 * m : 3 * m]
        g = ca.mtimes(A, points) - ca.repmat(b, 1, points.shape[1]) - s
        return ca.vec(g)

    def __repr__(self) -> str:
        return f"HalfSpaceConstraint(max_rows={self.max_rows}, margin={self.margin})"


class EllipseConstraint:
    """Hull vertices outside elliptic obstacles (eq. 3.2.21/3.2.34f), optionally rotated:
    -log(((d_x)/x_a)^2 + ((d_y)/y_a)^2 + eps) + log(1 + eps) - s <= 0, d = R(-angle)(v_i - o_e).

    Parameters per ellipse: [o_x, o_y, x_a, y_a, angle, active]; unused slots have active = 0 and give the
    strictly inactive row -1 - s <= 0. The left side is dimensionless (log scale), so this slack is not in
    metres and saturates inside the ellipse (at -log(eps)): a linear penalty cannot make a deep violation
    expensive, which is why ``OCPSettings.ellipse_slack`` is off (s fixed at 0) by default.
    Keyword in ``DockingOCP.solve``: ``ellipses`` (a sequence of ``Ellipse``, ``planner.geometry.ellipses.Ellipse`` or
    (x, y, a, b[, angle])).
    """

    key = "ellipses"

    def __init__(self, max_count: int = 4, eps: float = 1e-3):
        if int(max_count) < 1:
            raise PlannerConfigError(f"EllipseConstraint.max_count must be >= 1, got {max_count}")
        if not eps > 0:
            raise PlannerConfigError(f"EllipseConstraint.eps must be > 0, got {eps}")
        self.max_count = int(max_count)
        self.eps = float(eps)
        self.n_params = 6 * self.max_count

    def pack(self, ellipses) -> np.ndarray:
        out = np.tile([0.0, 0.0, 1.0, 1.0, 0.0, 0.0], (self.max_count, 1))
        items = [] if ellipses is None else list(ellipses)
        if len(items) > self.max_count:
            raise PlannerConfigError(f"{len(items)} ellipses but the OCP was built for {self.max_count}; build "
                                     f"it with OCPSettings(max_ellipses={len(items)})")
        for i, e in enumerate(items):
            if hasattr(e, "center") and hasattr(e, "semi_axes"):  # planner.geometry.ellipses.Ellipse
                e = Ellipse(float(e.center[0]), float(e.center[1]), float(e.semi_axes[0]),
                            float(e.semi_axes[1]), float(getattr(e, "angle", 0.0)))
            elif not isinstance(e, Ellipse):
                try:
                    e = Ellipse(*[float(v) for v in e])
                except (TypeError, ValueError) as exc:
                    raise PlannerConfigError(f"ellipse {i} must be an Ellipse, a planner.geometry.ellipses.Ellipse or "
                                             f"(x, y, a, b[, angle]), got {e!r}") from exc
            out[i] = [e.x, e.y, e.a, e.b, e.angle, 1.0]
        return out.T.ravel()

    def expr(self, points: ca.SX, p: ca.SX, s: ca.SX) -> ca.SX:
        n = self.max_count
        ox, oy, xa, ya, ang, act = (p[i * n : (i + 1) * n] for i in range(6))
        rows = []
        for e in range(n):
            c, sn = ca.cos(ang[e]), ca.sin(ang[e])
            for i in range(points.shape[1]):
                dx, dy = points[0, i] - ox[e], points[1, i] - oy[e]
                ex, ey = (c * dx + sn * dy) / xa[e], (-sn * dx + c * dy) / ya[e]
                # Padding (active = 0) gives -1 - s <= 0: strictly inactive, so it never duplicates s >= 0.
                h_e = -ca.log(ex**2 + ey**2 + self.eps) + math.log(1 + self.eps)
                rows.append(act[e] * h_e - (1 - act[e]) - s)
        return ca.vertcat(*rows)

    def __repr__(self) -> str:
        return f"EllipseConstraint(max_count={self.max_count}, eps={self.eps})"


@dataclass(frozen=True, eq=False)
class MovingEllipse:
    """An elliptic obstacle that moves over the horizon: its centre at every interval boundary t0 + k h
    (k = 0..N), shape (N+1, 2) (m), fixed semi-axes x_a, y_a (m) and rotation (rad, as ``Ellipse``)."""

    centers: np.ndarray
    a: float
    b: float
    angle: float = 0.0

    def __post_init__(self):
        c = np.asarray(self.centers, dtype=float)
        if c.ndim != 2 or c.shape[1] != 2 or not np.all(np.isfinite(c)):
            raise PlannerConfigError(f"MovingEllipse.centers must be finite (N+1, 2) metres, got shape {c.shape}")
        object.__setattr__(self, "centers", c)
        if not (self.a > 0 and self.b > 0):
            raise PlannerConfigError(f"MovingEllipse semi-axes must be positive, got a={self.a}, b={self.b}")

    @classmethod
    def constant_velocity(cls, center, velocity, times, a: float, b: float, angle: float = 0.0) -> MovingEllipse:
        """Centres ``center + velocity * times`` for ``times`` (s) after the instant ``center`` holds."""
        ts = np.asarray(times, dtype=float).ravel()
        c = np.asarray(center, dtype=float)[None, :2] + ts[:, None] * np.asarray(velocity, dtype=float)[None, :2]
        return cls(c, float(a), float(b), float(angle))

    def level(self, points, k: int) -> np.ndarray:
        """(x'/x_a)^2 + (y'/y_a)^2 of world points (m, 2) against the ellipse at boundary k: < 1 inside."""
        d = np.atleast_2d(np.asarray(points, dtype=float)) - self.centers[k]
        c, s = math.cos(self.angle), math.sin(self.angle)
        return ((c * d[:, 0] + s * d[:, 1]) / self.a) ** 2 + ((-s * d[:, 0] + c * d[:, 1]) / self.b) ** 2


class MovingEllipseConstraint:
    """Hull vertices outside elliptic obstacles whose centres move over the horizon (eq. 3.2.21 with a time-varying
    centre): at the point of interval k + tau (tau in [0, 1], a boundary or a collocation point)
    -log(q(v_i - o_e(t0 + (k + tau) h)) + eps) + log(1 + eps) - s <= 0, the centre linear between boundaries
    (exact for a constant-velocity prediction).

    Parameters per slot: [x_a, y_a, angle, active] and the centre at each of the N+1 boundaries; unused slots
    have active = 0 and give the strictly inactive row -1 - s <= 0. Hard (slack fixed at 0) unless
    ``OCPSettings.ellipse_slack``, as ``EllipseConstraint``. ``intervals``: N; None binds it to the OCP's N when
    a ``DockingOCP`` is built with this piece. Keyword in ``DockingOCP.solve``:
    ``spatial={"moving_ellipses": [MovingEllipse, ...]}``.
    """

    key = "moving_ellipses"
    time_varying = True
    """``DockingOCP`` calls ``expr_at(points, p, s, node)`` with the node's position k + tau in intervals."""

    def __init__(self, max_count: int = 1, eps: float = 1e-3, intervals: int | None = None):
        if int(max_count) < 1:
            raise PlannerConfigError(f"MovingEllipseConstraint.max_count must be >= 1, got {max_count}")
        if not eps > 0:
            raise PlannerConfigError(f"MovingEllipseConstraint.eps must be > 0, got {eps}")
        self.max_count = int(max_count)
        self.eps = float(eps)
        self.intervals: int | None = None
        if intervals is not None:
            self.bind(intervals)

    def bind(self, intervals: int) -> None:
        """Fix N (the OCP's interval count); a piece serves one OCP grid."""
        n = int(intervals)
        if n != intervals or n < 1:
            raise PlannerConfigError(f"MovingEllipseConstraint.intervals must be an integer >= 1, got {intervals!r}")
        if self.intervals is not None and self.intervals != n:
            raise PlannerConfigError(f"this MovingEllipseConstraint is bound to N={self.intervals}, not N={n}; make "
                                     "one piece per OCP")
        self.intervals = n

    @property
    def n_params(self) -> int:
        if self.intervals is None:
            raise PlannerConfigError("MovingEllipseConstraint has no interval count yet; pass intervals= or build a "
                                     "DockingOCP with it")
        return self.max_count * (4 + 2 * (self.intervals + 1))

    def pack(self, items) -> np.ndarray:
        n, nb = self.max_count, self.n_params // self.max_count // 2 - 2
        shape = np.tile([1.0, 1.0, 0.0, 0.0], (n, 1))
        cx, cy = np.zeros((n, nb)), np.zeros((n, nb))
        items = [] if items is None else list(items)
        if len(items) > n:
            raise PlannerConfigError(f"{len(items)} moving ellipses but the OCP was built for {n}; build it with "
                                     f"MovingEllipseConstraint(max_count={len(items)})")
        for i, e in enumerate(items):
            if not isinstance(e, MovingEllipse):
                raise PlannerConfigError(f"moving ellipse {i} must be a planner.ocp.problem.MovingEllipse, got {e!r}")
            if e.centers.shape != (nb, 2):
                raise PlannerConfigError(f"moving ellipse {i} has {len(e.centers)} centres; this OCP needs one per "
                                         f"interval boundary, {nb}")
            shape[i] = [e.a, e.b, e.angle, 1.0]
            cx[i], cy[i] = e.centers[:, 0], e.centers[:, 1]
        return np.concatenate([shape.T.ravel(), cx.ravel(), cy.ravel()])

    def expr(self, points: ca.SX, p: ca.SX, s: ca.SX) -> ca.SX:
        raise PlannerConfigError("MovingEllipseConstraint is time-varying: the OCP calls expr_at with the node")

    def expr_at(self, points: ca.SX, p: ca.SX, s: ca.SX, node: float) -> ca.SX:
        """Rows (<= 0) for world points (2, n_vertices) at ``node`` = k + tau intervals from t0."""
        n, nb = self.max_count, self.intervals + 1
        xa, ya, ang, act = (p[i * n : (i + 1) * n] for i in range(4))
        cx, cy = p[4 * n : 4 * n + n * nb], p[4 * n + n * nb : 4 * n + 2 * n * nb]
        k = min(int(math.floor(node)), nb - 2)
        tau = float(node) - k
        rows = []
        for e in range(n):
            ox = (1 - tau) * cx[e * nb + k] + tau * cx[e * nb + k + 1]
            oy = (1 - tau) * cy[e * nb + k] + tau * cy[e * nb + k + 1]
            c, sn = ca.cos(ang[e]), ca.sin(ang[e])
            for i in range(points.shape[1]):
                dx, dy = points[0, i] - ox, points[1, i] - oy
                ex, ey = (c * dx + sn * dy) / xa[e], (-sn * dx + c * dy) / ya[e]
                h_e = -ca.log(ex**2 + ey**2 + self.eps) + math.log(1 + self.eps)
                rows.append(act[e] * h_e - (1 - act[e]) - s)
        return ca.vertcat(*rows)

    def __repr__(self) -> str:
        return f"MovingEllipseConstraint(max_count={self.max_count}, eps={self.eps}, intervals={self.intervals})"


# --------------------------------------------------------------------------------------------------------------
# Settings and results
# --------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class OCPSettings:
    """How the OCP is transcribed and solved (fixed when a ``DockingOCP`` is built)."""

    horizon_s: float = 120.0
    """Horizon T (s)."""
    intervals: int = 60
    """Number of collocation intervals N (h = T/N)."""
    degree: int = 3
    """Collocation polynomial degree d."""
    scheme: str = "legendre"
    """Collocation points: 'legendre' or 'radau'."""
    max_halfspaces: int = 16
    """Rows of the polygon parameter; a polygon with more edges raises PlannerConfigError. Padding rows cost
    as much as real ones (IPOPT, milliAmpere N=60: ~2.5x the solve time at 16 rows vs 4)."""
    margin_m: float = 0.0
    """Inward offset of every polygon edge (m), e.g. to absorb the hull's excursion between the constrained
    points (measured up to ~1.3 mm when turning in a corner)."""
    max_ellipses: int = 0
    """Ellipse slots (0: no ellipse constraint in the NLP; method B sets this)."""
    ellipse_eps: float = 1e-3
    """epsilon of eq. 3.2.21."""
    spatial_at_collocation: bool = False
    """Also enforce the spatial constraints at the collocation points (d times more rows)."""
    slack: bool = True
    """Soft polygon constraints (slack >= 0 in metres, penalised linearly, eq. 3.2.26e-f). False makes them
    hard (slack fixed at 0)."""
    ellipse_slack: bool = False
    """Soft ellipse constraints (slack on the log-scale left side of eq. 3.2.21/3.2.34f). Hard by default:
    the log saturates inside an ellipse, so with a guess through an obstacle a soft plan can "succeed" through
    it (measured: slack 1.7, vertices well inside); hard, such a problem converges around it or fails."""
    slack_max: float = math.inf
    """Upper bound on each slack (m)."""
    terminal_rest: bool = False
    """End the horizon at rest (nu_N = 0). When every plan is executed to its end (open loop, period = horizon),
    this makes each plan end in a state the next one can start from inside free water: a plan that ends at
    speed towards the quay leaves the next one no feasible way to stop (measured: Clipper, method B, a replan
    3.6 m off the quay at 3.4 m/s infeasible, the ship ashore 1.2 s later)."""
    solver: str = "ipopt"
    """'ipopt' (MUMPS, AMD ordering; the default: converges on every case tried, detects infeasibility),
    'fatrop' (~2x faster on milliAmpere with 16 rows, but failed every Northern Clipper case tried (as the
    ``rank_presolve`` too: 9 of 16 cold solves stopped at 300 iterations) and needs
    100+ iterations on some milliAmpere ones; see ``benchmarks/bench_ocp.py``) or 'rti' (real-time iterations
    on an RK4 multiple-shooting transcription, ``planner.ocp.rti.RTIDockingOCP``; build it with
    ``planner.ocp.rti.docking_ocp``)."""
    max_iter: int = 1000
    """Iteration limit. milliAmpere needs ~10-60 iterations; the Northern Clipper 26-120 from a guess with the
    ``rank_presolve`` (46-370 without; nonconvex thrust allocation T(alpha) f)."""
    max_cpu_time_s: float = 20.0
    """IPOPT CPU-time limit (s); fatrop has none and stops at ``max_iter``."""
    tol: float = 1e-6
    """Convergence tolerance (IPOPT ``tol``, fatrop ``tol``)."""
    mu_strategy: str = "adaptive"
    """IPOPT barrier strategy: 'adaptive' or 'monotone'."""
    warm_start: str = "primal"
    """What a replan takes from the previous plan: 'primal' (the shifted states and controls; the solver starts
    its multipliers and barrier afresh) or 'primal_dual' (also the row multipliers, shifted with the plan, see
    ``DockingOCP._dual_guess``, and a second solver instance in warm-start mode: IPOPT ``warm_start_init_point``
    with ``mu_init`` ``warm_mu_init`` and bound pushes 1e-6, fatrop ``mu_init``). Measured on the milliAmpere
    direct replans (issue 15): IPOPT 16 -> 9-11 iterations, CPU 158 -> 107 ms a replan, fatrop 15 -> 12-13,
    the same optima to 3e-9; on method A's and B's replans it did not pay (as many iterations or more). A solve
    without a previous plan of this OCP, or shifted by a fraction of an interval, runs the cold solver."""
    warm_mu_init: float = 1e-4
    """The barrier parameter a 'primal_dual' warm start begins with (IPOPT and fatrop ``mu_init``)."""
    rank_presolve: bool = True
    """IPOPT only, objectives with a rank penalty (the Northern Clipper's, eq. 3.2.31, rho > 0): a solve from a
    guess (no previous plan of this OCP to start from: an open-loop segment, a first plan) is made in two: a
    presolve without the penalty (rho = 0) from the guess with the variables at a bound pushed into their range
    (``PRESOLVE_PUSH``), then the solve with it from that optimum, primal-dual (IPOPT ``warm_start_init_point``,
    the solver of 'primal_dual'). The penalty rho / (eps + det(T W^-1 T^T)) is tiny (~5e-3 per second at rest
    against an objective of ~1e6) but a barrier-like, strongly nonconvex function of the azimuth angles; and a
    guess's zero azimuth thrusts sit on their bound, where the azimuth angles do nothing. Measured (issue 15) on 16
    cold Clipper solves (see ``PRESOLVE_PUSH``): 2,993 iterations in all -> 1,457 with the presolve, 905 with the
    push too (CPU 19.5 -> 3.7 s; each solve 26-120 iterations, before 46-372); the final solve takes 3-29 of
    them. The optima found are other local optima of the same problem (objectives within -0.5 % to +0.8 % on
    method A's segments). If either stage fails, the plain solve from the guess follows (all the time and
    iterations count). False: the plain solve only."""
    fallback: str = "none"
    """'ipopt': when the solver (fatrop) fails or stops at ``fallback_after`` iterations, the same solve is
    made again by IPOPT (MUMPS) from the same guess, cold, and its result is the plan ('none': the failure is
    the result). fatrop is ~2x cheaper per iteration (milliAmpere, N = 60) but needs 100+ iterations on some
    milliAmpere problems and fails the Northern Clipper's; the fallback bounds what that costs."""
    fallback_after: int = 100
    """The fast solver's iteration limit when a fallback follows (``max_iter`` still limits the fallback)."""
    solver_options: Mapping[str, Any] = field(default_factory=dict)
    """Extra options for nlpsol, e.g. {'ipopt.print_level': 5}; they override the defaults ('rti': the key 'qp'
    holds options for the QP solver)."""
    rk4_steps: int = 2
    """'rti' only: explicit RK4 steps per shooting interval (``planner.ocp.rti``)."""
    rti_iterations: int = 2
    """'rti' only: the most QPs a replan makes; it stops at the first whose step leaves the violation within
    ``rti_tol``."""
    rti_first_iterations: int = 10
    """'rti' only: a plan with no previous plan of this OCP (the first, a new leg of method A) first tries this many
    full-step SQP iterations from its guess and takes them once the objective settles; else (or with 0) IPOPT
    solves it (``rti_first_fallback``). Measured (milliAmpere, N = 60, CPU): the open harbor's first plan settles in 10 QPs,
    103 ms against IPOPT's 252 ms (objective 2.8e-4 above IPOPT's), the obstacles harbor's in 6, 80-125 ms against
    639 ms."""
    rti_first_fallback: str = "collocation"
    """'rti' only: what solves a first plan whose SQP iterations do not settle: 'collocation' (IPOPT on the
    collocation NLP, the OCP that ``solver = "ipopt"`` solves, built on first use; the next replan then starts the
    real-time iterations from that plan shifted) or 'shooting' (IPOPT on the RTI's own multiple-shooting NLP).
    Measured: seeded cluttered harbor 7 (milliAmpere, method B, 18 obstacles), the first plan from the road map:
    shooting infeasible (749 IPOPT iterations) where collocation solves it."""
    rti_tol: float = 1e-2
    """'rti' only: the largest constraint violation (scaled NLP rows: dynamics gaps in m, m, rad, m/s, m/s,
    0.1 rad/s; thrust discs relative) a real-time iteration may leave; above it the replan is a failed solve."""
    rti_qp_solver: str = "hpipm"
    """'rti' only: casadi's conic plugin for the QPs ('hpipm' uses the OCP's stage structure)."""
    rti_heading_step: float = 0.2
    """'rti' only: the largest change of a planned angle (the heading; the Clipper's azimuth angles too) one QP may
    make (rad), a trust region on the strongly nonlinear states (the rotation R(psi), T(alpha) f); inf: none.
    Measured, milliAmpere open harbor closed loop: without it 11 of 22 replans left violations of 0.03-0.3 after two
    QPs (failed solves); with 0.2 none. Clipper open harbor (direct, 50 s between replans): with the heading only, 3
    of 5 replans refused (violations up to 7.2), with the azimuths too 2 of 5 (0.024, 0.056; a third QP does not
    lower them)."""
    rti_rollout: bool = True
    """'rti' only: the new stages at the end of a shifted plan are rolled out with the thrust off (True) or held
    at rest at the old plan's last pose (False, as ``shift``)."""
    rti_convexify: str = "mirror"
    """'rti' only: how each stage block of the objective's Hessian is made positive semidefinite: 'mirror' (its
    negative eigenvalues by their magnitude) or 'clip' (by ``rti_hessian_floor``)."""
    rti_hessian_floor: float = 1.0
    """'rti' only: the smallest eigenvalue left in each stage block of the objective's Hessian (scaled variables): a
    proximal term that damps the steps in the objective's flat directions (the pseudo-Huber cost far from the goal).
    Measured: at 1e-6 a full-step SQP from the open harbor's line guess cycles (violation 3.5e-2 after 12 QPs); at 1
    it settles in 10; at 10 it is slower."""

    def __post_init__(self):
        object.__setattr__(self, "solver_options", MappingProxyType(dict(self.solver_options)))
        if not (self.horizon_s > 0 and math.isfinite(self.horizon_s)):
            raise PlannerConfigError(f"OCPSettings.horizon_s must be a positive number of seconds, "
                                     f"got {self.horizon_s}")
        for name, lo in (("intervals", 1), ("degree", 1), ("max_halfspaces", 1), ("max_ellipses", 0),
                         ("max_iter", 1)):
            v = getattr(self, name)
            if int(v) != v or v < lo:
                raise PlannerConfigError(f"OCPSettings.{name} must be an integer >= {lo}, got {v!r}")
        if self.scheme not in SCHEMES:
            raise PlannerConfigError(f"OCPSettings.scheme must be one of {SCHEMES}, got {self.scheme!r}")
        if self.solver not in SOLVERS:
            raise PlannerConfigError(f"OCPSettings.solver must be one of {SOLVERS}, got {self.solver!r}")
        if self.fallback not in FALLBACKS:
            raise PlannerConfigError(f"OCPSettings.fallback must be one of {FALLBACKS}, got {self.fallback!r}")
        if int(self.rk4_steps) != self.rk4_steps or self.rk4_steps < 1 or int(self.rti_iterations) != \
                self.rti_iterations or self.rti_iterations < 1 or int(self.rti_first_iterations) != \
                self.rti_first_iterations or self.rti_first_iterations < 0:
            raise PlannerConfigError(f"OCPSettings.rk4_steps and rti_iterations must be integers >= 1 and "
                                     f"rti_first_iterations >= 0, got {self.rk4_steps!r}, {self.rti_iterations!r} and "
                                     f"{self.rti_first_iterations!r}")
        if not (self.rti_tol > 0 and self.rti_hessian_floor > 0 and self.rti_heading_step > 0):
            raise PlannerConfigError(f"OCPSettings.rti_tol, rti_hessian_floor and rti_heading_step must be > 0, got "
                                     f"{self.rti_tol}, {self.rti_hessian_floor} and {self.rti_heading_step}")
        if self.rti_convexify not in ("mirror", "clip"):
            raise PlannerConfigError(f"OCPSettings.rti_convexify must be 'mirror' or 'clip', got {self.rti_convexify!r}")
        if self.rti_first_fallback not in ("collocation", "shooting"):
            raise PlannerConfigError(f"OCPSettings.rti_first_fallback must be 'collocation' or 'shooting', got "
                                     f"{self.rti_first_fallback!r}")
        if self.rti_qp_solver not in QP_SOLVERS:
            raise PlannerConfigError(f"OCPSettings.rti_qp_solver must be one of {QP_SOLVERS}, got "
                                     f"{self.rti_qp_solver!r}")
        if self.fallback == "ipopt" and self.solver == "ipopt":
            raise PlannerConfigError("OCPSettings.fallback = 'ipopt' needs another solver first (solver = 'fatrop'); "
                                     "IPOPT after IPOPT would repeat the same solve")
        if int(self.fallback_after) != self.fallback_after or self.fallback_after < 1:
            raise PlannerConfigError(f"OCPSettings.fallback_after must be an integer >= 1, got {self.fallback_after!r}")
        if self.warm_start not in WARM_STARTS:
            raise PlannerConfigError(f"OCPSettings.warm_start must be one of {WARM_STARTS}, got {self.warm_start!r}")
        if not (self.warm_mu_init > 0 and math.isfinite(self.warm_mu_init)):
            raise PlannerConfigError(f"OCPSettings.warm_mu_init must be a positive number, got {self.warm_mu_init}")
        if self.mu_strategy not in ("adaptive", "monotone"):
            raise PlannerConfigError(f"OCPSettings.mu_strategy must be 'adaptive' or 'monotone', "
                                     f"got {self.mu_strategy!r}")
        if not self.slack_max >= 0:
            raise PlannerConfigError(f"OCPSettings.slack_max must be >= 0 (m), got {self.slack_max}")
        if not (self.tol > 0 and self.max_cpu_time_s > 0 and self.ellipse_eps > 0):
            raise PlannerConfigError("OCPSettings.tol, max_cpu_time_s and ellipse_eps must be > 0")
        if not (self.margin_m >= 0 and math.isfinite(self.margin_m)):
            raise PlannerConfigError(f"OCPSettings.margin_m must be >= 0 m, got {self.margin_m}")


@dataclass(frozen=True)
class InitialGuess:
    """A primal guess on the OCP grid: t (N+1,) s, x (N+1, nx), u (N, nu), optionally the collocation
    states xc (N, d, nx); without xc the OCP interpolates x linearly at the collocation times."""

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    xc: np.ndarray | None = None
    source: "OCPResult | None" = field(default=None, repr=False)
    """The plan this guess was shifted from (``shift``), whose multipliers a 'primal_dual' warm start shifts too."""
    shift_s: float = 0.0
    """How far (s) ``source`` was shifted."""


@dataclass(frozen=True, eq=False)
class OCPResult:
    """A solved (or failed) plan. Times are absolute (s); arrays in physical units.

    On failure (``success=False``) the arrays hold the solver's last iterate, which is not a safe plan.
    """

    success: bool
    """The solver reported convergence (``stats()['success']``)."""
    status: str
    """Solver return status (IPOPT's return_status, e.g. 'Solve_Succeeded', 'Infeasible_Problem_Detected'),
    or 'hold' for ``hold_plan``."""
    t: np.ndarray
    """Interval boundary times t0 + k h, shape (N+1,)."""
    x: np.ndarray
    """States at the boundaries, shape (N+1, nx)."""
    u: np.ndarray
    """Piecewise-constant controls, shape (N, nu)."""
    tau: np.ndarray
    """Body forces [X, Y, N] on each interval (N, N, N m), shape (N, 3) (Clipper: T(alpha) f_k at the interval
    midpoint, where alpha is exactly linear in time)."""
    commands: np.ndarray
    """Plant commands (``command_names``) on each interval, shape (N, ncmd) (Clipper: f_k and the planned
    azimuth angles at t_{k+1}; see ``NorthernClipperModel.commands``)."""
    command_names: tuple[str, ...]
    slack_max: float
    """Largest slack (m): how far the plan violates a spatial constraint at the constrained points."""
    objective: float
    solve_time_s: float
    """Wall time of the solver call (s)."""
    iterations: int
    linear_solver: str
    solver: str
    goal: np.ndarray = field(repr=False)
    """The goal pose passed to the solver (heading unwrapped near x0's), shape (3,)."""
    xc: np.ndarray | None = field(default=None, repr=False)
    """Collocation states, shape (N, d, nx)."""
    tau_root: np.ndarray | None = field(default=None, repr=False)
    """Collocation points in [0, 1], with 0 first, shape (d+1,)."""
    w: np.ndarray | None = field(default=None, repr=False)
    """Raw NLP primal vector (scaled), for an exact warm start of the same DockingOCP."""
    lam_x: np.ndarray | None = field(default=None, repr=False)
    """The solver's multipliers of the variable bounds (scaled NLP), for a 'primal_dual' warm start."""
    lam_g: np.ndarray | None = field(default=None, repr=False)
    """The solver's multipliers of the constraint rows, for a 'primal_dual' warm start."""
    warm: str = "cold"
    """How the solve was started: 'cold' (a guess), 'primal' or 'primal_dual' (from a previous plan)."""

    @property
    def eta(self) -> np.ndarray:
        return self.x[:, 0:3]

    @property
    def nu(self) -> np.ndarray:
        return self.x[:, 3:6]

    def sample(self, times) -> np.ndarray:
        """States at ``times`` (s) from the collocation polynomials (eq. 2.4.2), shape (len(times), nx).

        Times outside [t_0, t_N] are clamped. Without collocation data the boundary states are interpolated.
        """
        ts = np.atleast_1d(np.asarray(times, dtype=float))
        ts = np.clip(ts, self.t[0], self.t[-1])
        if self.xc is None or self.tau_root is None:
            return np.column_stack([np.interp(ts, self.t, self.x[:, i]) for i in range(self.x.shape[1])])
        n = len(self.t) - 1
        h = (self.t[-1] - self.t[0]) / n
        k = np.clip(np.floor((ts - self.t[0]) / h).astype(int), 0, n - 1)
        tau = (ts - self.t[k]) / h
        basis = _lagrange_basis(self.tau_root, tau)  # (len, d+1)
        nodes = np.concatenate([self.x[:-1, None, :], self.xc], axis=1)  # (N, d+1, nx)
        return np.einsum("ij,ijk->ik", basis, nodes[k])


class _SolverCall(NamedTuple):
    """What one call of an NLP solver gave (``DockingOCP._call``)."""

    w: np.ndarray
    lam_x: np.ndarray | None
    lam_g: np.ndarray | None
    f: float
    success: bool
    status: str
    elapsed: float
    """Wall time of the call (s)."""
    iterations: int
    stats: dict


def _push_from_bounds(w: np.ndarray, lb: np.ndarray, ub: np.ndarray, k: float) -> np.ndarray:
    """``w`` moved into [lb + p_l, ub - p_u], p_l = min(k max(1, |lb|), k (ub - lb)) (p_u alike): IPOPT's push of
    the initial point (``bound_push`` = ``bound_frac`` = k; Waechter and Biegler 2006, sec. 3.6) with a larger k
    than IPOPT's 0.01, for one solve, without another solver instance. Fixed variables (lb = ub) stay."""
    lo_f, hi_f = np.isfinite(lb), np.isfinite(ub)
    width = np.where(lo_f & hi_f, ub - lb, np.inf)
    with np.errstate(invalid="ignore"):  # inf - inf where a side is unbounded; np.where drops those
        lo = np.where(lo_f, lb + np.minimum(k * np.maximum(1.0, np.abs(lb)), k * width), -np.inf)
        hi = np.where(hi_f, ub - np.minimum(k * np.maximum(1.0, np.abs(ub)), k * width), np.inf)
    return np.where(width > 0, np.clip(w, lo, np.maximum(lo, hi)), w)


def _lagrange_basis(roots: np.ndarray, tau: np.ndarray) -> np.ndarray:
    out = np.ones((len(tau), len(roots)))
    for j, rj in enumerate(roots):
        for r, rr in enumerate(roots):
            if r != j:
                out[:, j] *= (tau - rr) / (rj - rr)
    return out


def _collocation_coefficients(d: int, scheme: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """tau_root (d+1,), C (d+1, d+1) derivative, D (d+1,) continuity, B (d+1,) quadrature coefficients."""
    tau_root = np.append(0.0, ca.collocation_points(d, scheme))
    C = np.zeros((d + 1, d + 1))
    D = np.zeros(d + 1)
    B = np.zeros(d + 1)
    for j in range(d + 1):
        p = np.poly1d([1.0])
        for r in range(d + 1):
            if r != j:
                p *= np.poly1d([1.0, -tau_root[r]]) / (tau_root[j] - tau_root[r])
        D[j] = p(1.0)
        dp = np.polyder(p)
        C[j] = [dp(tau_root[r]) for r in range(d + 1)]
        B[j] = np.polyint(p)(1.0)
    return tau_root, C, D, B


# --------------------------------------------------------------------------------------------------------------
# Initial guesses
# --------------------------------------------------------------------------------------------------------------


def _check_x0(model: PlanningModel, x0) -> np.ndarray:
    x = np.asarray(x0, dtype=float).ravel()
    if x.shape != (model.nx,) or not np.all(np.isfinite(x)):
        raise PlannerConfigError(f"x0 must be the full {model.name} state {model.state_names} ({model.nx} finite "
                                 f"numbers), got {x0!r}")
    return x


def _check_pose(goal) -> np.ndarray:
    g = np.asarray(goal, dtype=float).ravel()
    if g.shape != (3,) or not np.all(np.isfinite(g)):
        raise PlannerConfigError(f"goal must be a pose (x, y, psi) in m, m, rad, got {goal!r}")
    return g


def _pose_trajectory_guess(model, x0, times, pos, psi, speed_body) -> InitialGuess:
    """States along a pose trajectory: eta from pos/psi, nu from the world velocity rotated to the body."""
    n = len(times) - 1
    x = np.tile(model.hold_state(x0), (n + 1, 1))
    x[:, 0:2], x[:, 2] = pos, psi
    x[:, 3:6] = speed_body
    x[0] = x0
    return InitialGuess(t=np.asarray(times, float), x=x, u=np.zeros((n, model.nu)))


def hold_guess(model: PlanningModel, x0, goal, halfspaces, times) -> InitialGuess:
    """Stay at the pose of x0 at rest with zero control (dynamically feasible at rest)."""
    x0 = _check_x0(model, x0)
    n = len(times) - 1
    x = np.tile(model.hold_state(x0), (n + 1, 1))
    x[0] = x0
    return InitialGuess(t=np.asarray(times, float), x=x, u=np.zeros((n, model.nu)))


def line_guess(model: PlanningModel, x0, goal, halfspaces, times) -> InitialGuess:
    """Straight line from x0 to the goal at constant speed over the horizon, the heading turning linearly to
    the goal heading (unwrapped the short way). The line is clipped where it leaves the convex polygon
    ``halfspaces`` = (A, b) (it never does when both ends are inside). Controls zero."""
    x0, goal = _check_x0(model, x0), _check_pose(goal)
    p0, p1 = x0[0:2], goal[0:2].copy()
    if halfspaces is not None:
        A, b = halfspaces
        dvec = p1 - p0
        num, den = b - A @ p0, A @ dvec
        with np.errstate(divide="ignore", invalid="ignore"):
            lim = np.where(den > 1e-12, num / den, np.inf)
        s_max = float(np.clip(np.min(lim, initial=1.0), 0.0, 1.0))
        p1 = p0 + s_max * dvec
    ts = np.asarray(times, float)
    T = ts[-1] - ts[0]
    s = (ts - ts[0]) / T
    pos = p0 + s[:, None] * (p1 - p0)
    psi1 = x0[2] + float(wrap_to_pi(goal[2] - x0[2]))
    psi = x0[2] + s * (psi1 - x0[2])
    vw = (p1 - p0) / T
    c, sn = np.cos(psi), np.sin(psi)
    body = np.column_stack([c * vw[0] + sn * vw[1], -sn * vw[0] + c * vw[1], np.full_like(psi, (psi1 - x0[2]) / T)])
    return _pose_trajectory_guess(model, x0, ts, pos, psi, body)


def initial_guess_from_path(model: PlanningModel, waypoints, horizon_s: float, intervals: int, *,
                            x0=None, speed: float | None = None, t0: float = 0.0) -> InitialGuess:
    """Method B's straight-line guess (section 3.2.4): the waypoint path at constant speed over the horizon.

    ``waypoints`` (m, 2) in metres, first = start position, last = dock position. The vessel moves at the
    constant speed ``speed`` (m/s; default: path length / horizon, "uniformly distributed over the horizon")
    and holds at the last waypoint if it gets there early. Heading along each segment (unwrapped,
    continuous), surge = speed, sway and yaw rate zero; ``x0`` (full state) fixes node 0 and the non-pose
    states (e.g. the Clipper's azimuth angles), default at rest.
    """
    wp = np.asarray(waypoints, dtype=float)
    if wp.ndim != 2 or wp.shape[1] != 2 or len(wp) < 2:
        raise PlannerConfigError(f"waypoints must be an (m >= 2, 2) array, got shape {wp.shape}")
    if int(intervals) != intervals or intervals < 1 or not horizon_s > 0:
        raise PlannerConfigError("initial_guess_from_path needs intervals >= 1 and horizon_s > 0")
    seg = np.diff(wp, axis=0)
    seg_len = np.linalg.norm(seg, axis=1)
    keep = seg_len > 1e-9
    wp = np.vstack([wp[0], wp[1:][keep]])
    seg, seg_len = seg[keep], seg_len[keep]
    if x0 is None:
        psi_start = math.atan2(seg[0, 1], seg[0, 0]) if len(seg) else 0.0
        x0 = np.zeros(model.nx)
        x0[0:3] = [wp[0, 0], wp[0, 1], psi_start]
        x0 = np.clip(x0, model.x_lb, model.x_ub)
    x0 = _check_x0(model, x0)
    times = t0 + np.linspace(0.0, horizon_s, int(intervals) + 1)
    if len(seg) == 0:
        return hold_guess(model, x0, x0[0:3], None, times)
    total = float(np.sum(seg_len))
    v = total / horizon_s if speed is None else float(speed)
    if not v > 0:
        raise PlannerConfigError(f"speed must be > 0 m/s, got {speed}")
    seg_psi = np.unwrap(np.concatenate([[x0[2]], np.arctan2(seg[:, 1], seg[:, 0])]))[1:]
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    dist = np.minimum(v * (times - t0), total)
    j = np.clip(np.searchsorted(cum, dist, side="right") - 1, 0, len(seg) - 1)
    pos = wp[j] + ((dist - cum[j]) / seg_len[j])[:, None] * seg[j]
    psi = seg_psi[j]
    moving = v * (times - t0) < total - 1e-9
    body = np.zeros((len(times), 3))
    body[:, 0] = np.where(moving, v, 0.0)
    return _pose_trajectory_guess(model, x0, times, pos, psi, body)


def guess_from_trajectory(model: PlanningModel, t, eta, nu, *, x0=None) -> InitialGuess:
    """An ``InitialGuess`` from a pose/velocity trajectory on the OCP grid, e.g. method B's ``route.initial_guess``.

    ``t`` (N+1,) s, ``eta`` (N+1, 3), ``nu`` (N+1, 3) body-frame velocities; the other states (the Clipper's
    azimuth angles) are held at ``x0``'s (default zero), node 0 is ``x0`` if given, controls are zero.
    """
    t, eta, nu = np.asarray(t, float).ravel(), np.asarray(eta, float), np.asarray(nu, float)
    n = len(t) - 1
    if n < 1 or eta.shape != (n + 1, 3) or nu.shape != (n + 1, 3):
        raise PlannerConfigError(f"guess_from_trajectory needs t (N+1,), eta (N+1, 3) and nu (N+1, 3), got "
                                 f"{t.shape}, {eta.shape}, {nu.shape}")
    base = np.zeros(model.nx) if x0 is None else _check_x0(model, x0)
    x = np.tile(base, (n + 1, 1))
    x[:, 0:3], x[:, 3:6] = eta, nu
    if x0 is not None:
        x[0] = base
    return InitialGuess(t=t, x=x, u=np.zeros((n, model.nu)))


def shift(result: OCPResult, dt: float) -> InitialGuess:
    """Move a plan forward by ``dt`` seconds to warm-start the next replan (same grid).

    Inside the old horizon the states come from the collocation polynomials and the controls from the old
    piecewise-constant controls; beyond it the last pose is held at rest (velocities zero, actuator states
    kept) with zero control.
    """
    if not dt >= 0:
        raise PlannerConfigError(f"shift needs dt >= 0 s, got {dt}")
    n = len(result.t) - 1
    h = (result.t[-1] - result.t[0]) / n
    t_end = result.t[-1]
    times = result.t + dt
    hold = result.x[-1].copy()
    hold[3:6] = 0.0

    def states(ts):
        xs = result.sample(ts)
        xs[ts > t_end + 1e-9] = hold
        return xs

    x = states(times)
    k_old = np.floor((times[:-1] - result.t[0]) / h + 1e-9).astype(int)
    u = np.where((k_old < n)[:, None], result.u[np.clip(k_old, 0, n - 1)], 0.0)
    xc = None
    if result.tau_root is not None:
        tc = times[:-1, None] + h * result.tau_root[None, 1:]
        xc = states(tc.ravel()).reshape(n, len(result.tau_root) - 1, -1)
    return InitialGuess(t=times, x=x, u=u, xc=xc, source=result, shift_s=float(dt))


def hold_plan(x0, horizon: float, N: int, model: PlanningModel | None = None, *, t0: float = 0.0,
              status: str = "hold") -> OCPResult:
    """A stop-and-hold plan: zero speed at the pose of x0 over [t0, t0 + horizon], zero thrust.

    Use it when no feasible plan exists (the DP controller then brakes and holds the pose). Without ``model``
    the vessel is inferred from len(x0): 6 milliAmpere, 8 Northern Clipper (azimuth angles held).
    """
    x0 = np.asarray(x0, dtype=float).ravel()
    if model is not None:
        x0 = _check_x0(model, x0)
    elif x0.size not in (6, 8):
        raise PlannerConfigError(f"hold_plan cannot tell the vessel from a state of length {x0.size}; pass "
                                 "model=...")
    if int(N) != N or N < 1 or not horizon > 0:
        raise PlannerConfigError(f"hold_plan needs N >= 1 and horizon > 0, got N={N}, horizon={horizon}")
    n = int(N)
    x = np.tile(x0, (n + 1, 1))
    x[:, 3:6] = 0.0
    if model is not None:
        names, u = model.command_names, np.zeros((n, model.nu))
        cmd, tau = model.commands(x, u), model.tau(x, u)
    else:
        names = ("fx1", "fy1", "fx2", "fy2") if x0.size == 6 else ("f1", "f2", "f3", "alpha1", "alpha2")
        u = np.zeros((n, 4 if x0.size == 6 else 5))
        cmd, tau = np.zeros((n, len(names))), np.zeros((n, 3))
        if x0.size == 8:
            cmd[:, 3:5] = x0[6:8]
    return OCPResult(success=True, status=status, t=t0 + np.linspace(0.0, horizon, n + 1), x=x, u=u,
                     tau=tau, commands=cmd, command_names=tuple(names), slack_max=0.0,
                     objective=0.0, solve_time_s=0.0, iterations=0, linear_solver="none", solver="hold",
                     goal=x0[0:3].copy())


# --------------------------------------------------------------------------------------------------------------
# The builder
# --------------------------------------------------------------------------------------------------------------

GuessFn = Callable[[PlanningModel, np.ndarray, np.ndarray, Any, np.ndarray], InitialGuess]


class DockingOCP:
    """The docking OCP for one model, built (and compiled) once, solved many times.

    ``model``: a ``planner.ocp.models.PlanningModel``; ``settings``: ``OCPSettings``; ``objective``: default
    ``default_objective(model)``; ``spatial``: constraint pieces, default a ``HalfSpaceConstraint``
    (``max_halfspaces`` rows) plus an ``EllipseConstraint`` if ``max_ellipses > 0``; ``guess``: the initial
    guess when ``solve`` gets no ``warm_start`` (default ``line_guess``).
    """

    def __init__(self, model: PlanningModel, settings: OCPSettings | None = None, *,
                 objective: Objective | None = None, spatial: Sequence[Any] | None = None,
                 guess: GuessFn | None = None):
        if not isinstance(model, PlanningModel):
            raise PlannerConfigError(f"model must be a planner.ocp.models.PlanningModel, got {type(model).__name__}")
        self.model = model
        self.settings = settings if settings is not None else OCPSettings()
        if self.settings.solver == "rti" and type(self) is DockingOCP:
            raise PlannerConfigError("OCPSettings.solver = 'rti' is the multiple-shooting OCP of planner.ocp.rti: build "
                                     "it with planner.ocp.rti.docking_ocp(model, settings) or RTIDockingOCP")
        self.objective = objective if objective is not None else default_objective(model)
        if spatial is None:
            spatial = [HalfSpaceConstraint(self.settings.max_halfspaces, self.settings.margin_m)]
            if self.settings.max_ellipses > 0:
                spatial.append(EllipseConstraint(self.settings.max_ellipses, self.settings.ellipse_eps))
        self.spatial = tuple(spatial)
        for c in self.spatial:
            if hasattr(c, "bind"):  # pieces with per-boundary parameters take the grid size
                c.bind(self.settings.intervals)
        keys = [c.key for c in self.spatial]
        if len(set(keys)) != len(keys):
            raise PlannerConfigError(f"spatial constraint keys must be unique, got {keys}")
        self.guess = guess if guess is not None else line_guess
        t0 = time.perf_counter()
        self._build()
        self.build_time_s = time.perf_counter() - t0

    # ----------------------------------------------------------------------------------------------------------
    def _build(self) -> None:
        m, st = self.model, self.settings
        nx, nu, N, d = m.nx, m.nu, st.intervals, st.degree
        self.h = st.horizon_s / N
        self.tau_root, C, D, B = _collocation_coefficients(d, st.scheme)
        xs, us = ca.DM(m.x_scale), ca.DM(m.u_scale)
        ns = len(self.spatial)

        goal = ca.SX.sym("goal", 3)
        wts = ca.SX.sym("w", self.objective.n_weights)
        sp_params = [ca.SX.sym(f"p_{c.key}", c.n_params) for c in self.spatial]
        p = ca.vertcat(goal, wts, *sp_params)

        hull = ca.DM(m.hull.T)

        def vertices(x):
            R = ca.vertcat(ca.horzcat(ca.cos(x[2]), -ca.sin(x[2])), ca.horzcat(ca.sin(x[2]), ca.cos(x[2])))
            return ca.mtimes(R, hull) + ca.repmat(x[0:2], 1, hull.shape[1])

        def spatial_rows(x, s, node):
            # node: the point's position k + tau in intervals, for time-varying pieces
            pts = vertices(x)
            return [c.expr_at(pts, sp_params[i], s[i], node) if getattr(c, "time_varying", False)
                    else c.expr(pts, sp_params[i], s[i]) for i, c in enumerate(self.spatial)]

        w, lbw, ubw = [], [], []
        g, lbg, ubg, eq = [], [], [], []
        J = 0
        k_s = self.objective.slack_weight(wts)
        offset = 0

        def add_var(sym, lb, ub):
            nonlocal offset
            w.append(sym)
            lbw.append(np.asarray(lb, float))
            ubw.append(np.asarray(ub, float))
            idx = np.arange(offset, offset + sym.shape[0])
            offset += sym.shape[0]
            return idx

        rows = [0]  # the next row's index

        def add_con(expr, lb, ub):
            n = expr.shape[0]
            if n == 0:
                return np.zeros(0, dtype=int)
            idx = np.arange(rows[0], rows[0] + n)
            rows[0] += n
            g.append(expr)
            lbg.append(np.broadcast_to(np.asarray(lb, float), (n,)))
            ubg.append(np.broadcast_to(np.asarray(ub, float), (n,)))
            eq.extend(bool(a == b) for a, b in zip(lbg[-1], ubg[-1]))
            return idx

        x_lb_s, x_ub_s = m.x_lb / m.x_scale, m.x_ub / m.x_scale
        u_lb_s, u_ub_s = m.u_lb / m.u_scale, m.u_ub / m.u_scale
        ix, iu, ixc, islack = [], [], [], []
        row_dyn, row_sp = [], [[] for _ in range(N + 1)]  # rows per stage, for shifting multipliers
        Xk = ca.SX.sym("x_0", nx)
        ix.append(add_var(Xk, x_lb_s, x_ub_s))
        for k in range(N):
            Uk = ca.SX.sym(f"u_{k}", nu)
            iu.append(add_var(Uk, u_lb_s, u_ub_s))
            Xc = [ca.SX.sym(f"xc_{k}_{j}", nx) for j in range(1, d + 1)]
            ixc.append(np.stack([add_var(xc, x_lb_s, x_ub_s) for xc in Xc]))
            Sk = None
            if k > 0 or st.spatial_at_collocation:
                Sk = ca.SX.sym(f"s_{k}", ns)
                islack.append(add_var(Sk, np.zeros(ns), np.full(ns, np.inf)))
            Xn = ca.SX.sym(f"x_{k + 1}", nx)
            nodes = [Xk, *Xc]
            # Continuity (2.4.4d) first: fatrop needs x_{k+1} - F(x_k, u_k) with unit coefficient.
            x_end = sum(D[r] * nodes[r] for r in range(d + 1))
            dyn = [add_con(Xn - x_end, 0.0, 0.0)]
            u_phys = Uk * us
            for j in range(1, d + 1):
                xj = nodes[j] * xs
                xp = sum(C[r, j] * nodes[r] for r in range(d + 1))
                dyn.append(add_con(xp - self.h * m.ode(xj, u_phys) / xs, 0.0, 0.0))  # collocation equations (2.4.2)
                J += B[j] * self.h * self.objective.stage_cost(m, xj, u_phys, goal, wts)
            gu, gu_lb, gu_ub = m.control_constraints(u_phys)
            dyn.append(add_con(gu, gu_lb, gu_ub))
            row_dyn.append(np.concatenate(dyn))
            if Sk is not None:
                pts = ([(Xk * xs, float(k))] if k > 0 else []) + \
                    ([(nd * xs, k + float(self.tau_root[j + 1])) for j, nd in enumerate(Xc)]
                     if st.spatial_at_collocation else [])
                for xpt, node in pts:
                    for row in spatial_rows(xpt, [Sk[i] for i in range(ns)], node):
                        row_sp[k].append(add_con(row, -np.inf, 0.0))
                J += self.h * k_s * ca.sum1(Sk)
            Xk = Xn
            ix.append(add_var(Xn, x_lb_s, x_ub_s))
        if st.terminal_rest:
            add_con(Xk[3:6], 0.0, 0.0)
        SN = ca.SX.sym(f"s_{N}", ns)
        islack.append(add_var(SN, np.zeros(ns), np.full(ns, np.inf)))
        for row in spatial_rows(Xk * xs, [SN[i] for i in range(ns)], float(N)):
            row_sp[N].append(add_con(row, -np.inf, 0.0))
        J += self.h * k_s * ca.sum1(SN)

        self._ix, self._iu = np.stack(ix), np.stack(iu)
        self._ixc = np.stack(ixc)  # (N, d, nx)
        self._islack = np.stack(islack)  # (stages with slack, pieces)
        self._lbw, self._ubw = np.concatenate(lbw), np.concatenate(ubw)
        self._lbg, self._ubg = np.concatenate(lbg), np.concatenate(ubg)
        self.n_variables, self.n_constraints = offset, len(self._lbg)
        self.n_parameters = p.shape[0]
        self._row_dyn = np.stack(row_dyn)  # (N, rows): continuity, collocation, control rows of interval k
        self._row_sp = [np.concatenate(r) if r else np.zeros(0, dtype=int) for r in row_sp]  # spatial rows of stage k

        nlp = {"x": ca.vertcat(*w), "p": p, "f": J, "g": ca.vertcat(*g)}
        self._solver, self.linear_solver = self._make_solver(nlp, eq)
        self._warm_solver = self._make_solver(nlp, eq, warm=True)[0] if st.warm_start == "primal_dual" else None
        self._presolve_solver = None
        """The solver of a presolved solve's second stage (``OCPSettings.rank_presolve``), or None: no presolve."""
        if st.rank_presolve and st.solver == "ipopt" and hasattr(self.objective, "presolve_weights") \
                and self.objective.presolve_weights() is not None:
            self._presolve_solver = self._warm_solver or self._make_solver(nlp, eq, warm=True)[0]
        self._fallback = None
        if st.fallback == "ipopt":
            self._fallback, self.fallback_linear_solver = self._make_solver(nlp, eq, kind="ipopt")
        self._last_solver = self._solver
        """The solver instance of the last ``solve`` (its ``stats()``)."""

    def _make_solver(self, nlp, eq, warm: bool = False, kind: str | None = None):
        st = self.settings
        kind = kind or st.solver
        if kind == "ipopt":
            opts = {
                "print_time": False,
                "error_on_fail": False,
                "ipopt.print_level": 0,
                "ipopt.sb": "yes",
                "ipopt.linear_solver": IPOPT_LINEAR_SOLVER,
                "ipopt.mumps_pivot_order": 0,  # AMD: ~2x faster per iteration than the automatic choice (FACTS)
                "ipopt.max_iter": int(st.max_iter),
                "ipopt.max_cpu_time": float(st.max_cpu_time_s),
                "ipopt.tol": float(st.tol),
                "ipopt.mu_strategy": st.mu_strategy,
            }
            if warm:  # start near the previous optimum: small barrier, iterates and multipliers barely pushed
                opts.update({"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": float(st.warm_mu_init),
                             "ipopt.warm_start_bound_push": 1e-6, "ipopt.warm_start_bound_frac": 1e-6,
                             "ipopt.warm_start_slack_bound_push": 1e-6, "ipopt.warm_start_slack_bound_frac": 1e-6,
                             "ipopt.warm_start_mult_bound_push": 1e-6})
            if kind == st.solver:
                opts.update(st.solver_options)
            return ca.nlpsol("docking_ocp", "ipopt", nlp, opts), str(opts["ipopt.linear_solver"])
        opts = {
            "print_time": False,
            "error_on_fail": False,
            "structure_detection": "auto",
            "equality": eq,
            "fatrop": {"print_level": 0, "tol": float(st.tol),
                       "max_iter": int(min(st.max_iter, st.fallback_after) if st.fallback != "none" else st.max_iter)},
        }
        if warm:
            opts["fatrop"]["mu_init"] = float(st.warm_mu_init)
        extra = dict(st.solver_options)
        if "fatrop" in extra:
            opts["fatrop"] = {**opts["fatrop"], **extra.pop("fatrop")}
        opts.update(extra)
        return ca.nlpsol("docking_ocp", "fatrop", nlp, opts), "fatrop (structured Riccati)"

    # ----------------------------------------------------------------------------------------------------------
    @property
    def times(self) -> np.ndarray:
        """Boundary times relative to the plan start, shape (N+1,) (s)."""
        return np.linspace(0.0, self.settings.horizon_s, self.settings.intervals + 1)

    def parameters(self, goal, weights=None, **spatial) -> np.ndarray:
        """The NLP parameter vector for a goal pose, weights and spatial data (keyword per constraint key)."""
        unknown = set(spatial) - {c.key for c in self.spatial}
        if unknown:
            raise PlannerConfigError(f"unknown spatial data {sorted(unknown)}; this OCP takes "
                                     f"{[c.key for c in self.spatial]} (set OCPSettings.max_ellipses > 0 for "
                                     "ellipses)")
        parts = [_check_pose(goal), self.objective.pack(weights)]
        parts += [c.pack(spatial.get(c.key)) for c in self.spatial]
        return np.concatenate(parts)

    def _guess_vector(self, guess: InitialGuess | OCPResult, x0) -> np.ndarray:
        m, N, d = self.model, self.settings.intervals, self.settings.degree
        if isinstance(guess, OCPResult) and guess.w is not None and guess.w.shape == (self.n_variables,) \
                and guess.x.shape == (N + 1, m.nx):
            return guess.w.copy()
        gx, gu = np.asarray(guess.x, float), np.asarray(guess.u, float)
        if gx.shape != (N + 1, m.nx) or gu.shape != (N, m.nu):
            raise PlannerConfigError(f"initial guess must have x ({N + 1}, {m.nx}) and u ({N}, {m.nu}) for this "
                                     f"OCP (N={N}), got x {gx.shape} and u {gu.shape}; build it on the same grid")
        xc = getattr(guess, "xc", None)
        if xc is None or np.shape(xc) != (N, d, m.nx):
            frac = self.tau_root[1:]
            xc = gx[:-1, None, :] + frac[None, :, None] * (gx[1:, None, :] - gx[:-1, None, :])
        w0 = np.zeros(self.n_variables)
        w0[self._ix] = gx / m.x_scale
        w0[self._iu] = gu / m.u_scale
        w0[self._ixc] = np.asarray(xc, float) / m.x_scale
        w0[self._ix[0]] = np.asarray(x0) / m.x_scale
        return w0

    def _owns(self, res) -> bool:
        """Whether ``res`` is a result of an OCP with this one's layout (so its multipliers fit)."""
        return (isinstance(res, OCPResult) and res.lam_x is not None and res.lam_g is not None
                and res.lam_x.shape == (self.n_variables,) and res.lam_g.shape == (self.n_constraints,)
                and res.x.shape == (self.settings.intervals + 1, self.model.nx))

    def _dual_guess(self, guess) -> tuple[np.ndarray, np.ndarray] | None:
        """The multipliers for a 'primal_dual' warm start from ``guess``, or None (then the solve starts cold).

        An ``OCPResult`` of this OCP gives its own; a ``shift`` of one by a whole number m of intervals gives
        its row multipliers shifted by m stages (stage k's continuity, collocation, control and spatial rows take
        stage k + m's), zero on the m stages new at the end, where the previous plan has nothing to say. The
        bound multipliers start at zero: measured on the milliAmpere direct replans (issue 15), shifting them
        too took IPOPT 17-21 iterations, more than no dual warm start at all (14-20), zero took 7-14. A shift
        by a fraction of an interval gives None: the multipliers belong to the old grid's points.
        """
        if self._owns(guess):
            return guess.lam_x.copy(), guess.lam_g.copy()
        src = getattr(guess, "source", None)
        if not isinstance(guess, InitialGuess) or not self._owns(src):
            return None
        N = self.settings.intervals
        steps = guess.shift_s / self.h
        m = int(round(steps))
        if abs(steps - m) > 1e-6 or not 0 <= m < N:
            return None
        old = src.lam_g
        lam_g = np.zeros_like(old)
        keep = N - m  # new stages 0..keep take old stages m..N
        lam_g[self._row_dyn[:keep]] = old[self._row_dyn[m:]]
        for k in range(keep + 1):
            if len(self._row_sp[k]) and len(self._row_sp[k]) == len(self._row_sp[k + m]):
                lam_g[self._row_sp[k]] = old[self._row_sp[k + m]]
        staged = np.concatenate([self._row_dyn.ravel(), *self._row_sp])
        rest = np.setdiff1d(np.arange(len(old)), staged)
        lam_g[rest] = old[rest]  # rows of no stage (the terminal rest): the same row as before
        return np.zeros(self.n_variables), lam_g

    def solve(self, x0, goal, polygon=None, ellipses=None, warm_start: OCPResult | InitialGuess | None = None,
              *, weights=None, t0: float = 0.0, spatial: Mapping[str, Any] | None = None) -> OCPResult:
        """Plan from state ``x0`` (nx,) at time ``t0`` (s) towards ``goal`` = (x, y, psi) (m, m, rad).

        ``polygon``: the convex region the hull must stay in, as (A, b), a shapely Polygon or a vertex list;
        ``ellipses``: obstacles (``Ellipse`` or (x, y, a, b[, angle])), needs ``max_ellipses > 0``;
        ``warm_start``: a previous ``OCPResult`` of this OCP (exact primal restart), an ``InitialGuess``
        (e.g. ``shift(prev, dt)`` or ``initial_guess_from_path(...)``), or None for ``self.guess``;
        ``weights``: override the objective's weights for this solve;
        ``spatial``: data for further pieces by key, e.g. ``{"moving_ellipses": [MovingEllipse, ...]}``.

        Never raises for an infeasible or unconverged problem: check ``result.success``/``result.status``.
        Raises PlannerConfigError for wrong shapes or data that do not fit the built problem.
        """
        m, st = self.model, self.settings
        x0 = _check_x0(m, x0)
        goal = _check_pose(goal).copy()
        goal[2] = x0[2] + float(wrap_to_pi(goal[2] - x0[2]))
        extra = dict(spatial) if spatial is not None else {}
        spatial = {}
        if polygon is not None:
            spatial["polygon"] = polygon
        if ellipses is not None and len(ellipses):
            spatial["ellipses"] = ellipses
        for key, value in extra.items():
            if key in spatial:
                raise PlannerConfigError(f"spatial data {key!r} given twice (keyword and spatial=)")
            spatial[key] = value
        p = self.parameters(goal, weights, **spatial)
        lbw, ubw = self._lbw.copy(), self._ubw.copy()
        lbw[self._ix[0]] = ubw[self._ix[0]] = x0 / m.x_scale
        for i, piece in enumerate(self.spatial):
            soft = st.ellipse_slack if isinstance(piece, (EllipseConstraint, MovingEllipseConstraint)) else st.slack
            ubw[self._islack[:, i]] = st.slack_max if soft else 0.0
        from_plan = isinstance(warm_start, OCPResult) or getattr(warm_start, "source", None) is not None
        warm = "primal" if from_plan else "cold"
        if warm_start is None:
            hs = None
            if "polygon" in spatial:
                hs = polygon_halfspaces(polygon)
            warm_start = self.guess(m, x0, goal, hs, self.times)
        w0 = np.clip(self._guess_vector(warm_start, x0), lbw, ubw)
        args = {"x0": w0, "p": p, "lbx": lbw, "ubx": ubw, "lbg": self._lbg, "ubg": self._ubg}
        solver = self._solver
        duals = self._dual_guess(warm_start) if self._warm_solver is not None else None
        if duals is not None:
            solver, warm = self._warm_solver, "primal_dual"
            args["lam_x0"], args["lam_g0"] = duals
        self._last_solver = solver

        spent, spent_iters, note = 0.0, 0, ""
        self._solve_stats: list[dict] = []
        """The statistics of every solver call of the last solve (a presolved one makes two or three)."""
        pre_w = self.objective.presolve_weights(weights) if self._presolve_solver is not None and warm == "cold" \
            else None
        if pre_w is not None:
            first = self._call(solver, {**args, "x0": _push_from_bounds(w0, lbw, ubw, PRESOLVE_PUSH),
                                        "p": self.parameters(goal, pre_w, **spatial)}, w0)
            spent, spent_iters = first.elapsed, first.iterations
            if first.success:
                self._last_solver = self._presolve_solver
                second = self._call(self._presolve_solver, {**args, "x0": first.w, "lam_x0": first.lam_x,
                                                            "lam_g0": first.lam_g}, w0)
                spent, spent_iters = spent + second.elapsed, spent_iters + second.iterations
                if second.success:
                    res = self._result(second.w, second.f, True, second.status, second.stats, spent, goal, t0)
                    return dataclasses.replace(res, lam_x=second.lam_x, lam_g=second.lam_g, warm=warm,
                                               iterations=spent_iters)
                note = f" (after a failed presolve: {second.status} with the rank penalty)"
            else:
                note = f" (after a failed presolve: {first.status} without the rank penalty)"
            self._last_solver = solver
        c = self._call(solver, args, w0)
        res = self._result(c.w, c.f, c.success, c.status + note, c.stats, spent + c.elapsed, goal, t0)
        res = dataclasses.replace(res, lam_x=c.lam_x, lam_g=c.lam_g, warm=warm)
        if pre_w is not None:
            res = dataclasses.replace(res, iterations=spent_iters + c.iterations)
        if not c.success and self._fallback is not None:
            res = self._solve_fallback(res, args, goal, t0)
        return res

    def _call(self, solver, args: dict, w0: np.ndarray,
              status_of: Callable[[dict], str] | None = None) -> _SolverCall:
        """One solver call (its statistics appended to ``_solve_stats``); an evaluation error inside the solver is
        reported like any failure, with ``w0`` as the iterate. ``status_of``: the status from the statistics
        (default ``_status``, the configured solver's)."""
        t_start = time.perf_counter()
        lam_x = lam_g = None
        try:
            sol = solver(**args)
            stats = solver.stats()
            # IPOPT may end a hair outside the bounds (bound_relax_factor); the plan must honour them.
            wopt = np.clip(np.array(sol["x"]).ravel(), args["lbx"], args["ubx"])
            lam_x, lam_g = np.array(sol["lam_x"]).ravel(), np.array(sol["lam_g"]).ravel()
            f = float(sol["f"])
            success, status = bool(stats.get("success", False)), (status_of or self._status)(stats)
        except RuntimeError as exc:
            stats, wopt, f = {}, w0, math.nan
            success, status = False, f"solver_exception: {exc}"
        elapsed = time.perf_counter() - t_start
        self._solve_stats.append(stats)
        return _SolverCall(wopt, lam_x, lam_g, f, success, status, elapsed,
                           max(0, int(stats.get("iter_count", -1))), stats)

    def _solve_fallback(self, first: OCPResult, args: dict, goal, t0: float) -> OCPResult:
        """IPOPT, cold, from the guess the failed solve started from; the time and iterations of both count."""
        args = {k: v for k, v in args.items() if k not in ("lam_x0", "lam_g0")}
        self._last_solver = self._fallback
        c = self._call(self._fallback, args, args["x0"], status_of=lambda st: str(st.get("return_status", "unknown")))
        res = self._result(c.w, c.f, c.success, f"{c.status} (ipopt after {self.settings.solver}: {first.status})",
                           c.stats, first.solve_time_s + c.elapsed, goal, t0)
        return dataclasses.replace(res, lam_x=c.lam_x, lam_g=c.lam_g, warm=first.warm,
                                   iterations=max(0, first.iterations) + res.iterations,
                                   linear_solver=self.fallback_linear_solver,
                                   solver=f"{self.settings.solver}, then ipopt")

    def _status(self, stats: dict) -> str:
        if self.settings.solver == "ipopt":
            return str(stats.get("return_status", "unknown"))
        if stats.get("success", False):
            return "Solve_Succeeded"
        return f"{stats.get('unified_return_status', 'unknown')} (fatrop return flag {stats.get('return_status')})"

    def _result(self, wopt, f, success, status, stats, elapsed, goal, t0) -> OCPResult:
        m = self.model
        x = wopt[self._ix] * m.x_scale
        u = wopt[self._iu] * m.u_scale
        xc = wopt[self._ixc] * m.x_scale
        slack = wopt[self._islack]
        return OCPResult(
            success=success,
            status=status,
            t=t0 + self.times,
            x=x,
            u=u,
            tau=m.tau(x, u),
            commands=m.commands(x, u),
            command_names=m.command_names,
            slack_max=float(np.max(slack, initial=0.0)),
            objective=f,
            solve_time_s=elapsed,
            iterations=int(stats.get("iter_count", -1)),
            linear_solver=self.linear_solver,
            solver=self.settings.solver,
            goal=goal,
            xc=xc,
            tau_root=self.tau_root.copy(),
            w=wopt,
        )

    def hold_plan(self, x0, *, t0: float = 0.0) -> OCPResult:
        """``hold_plan`` on this OCP's horizon and grid."""
        return hold_plan(x0, self.settings.horizon_s, self.settings.intervals, self.model, t0=t0)

    def __repr__(self) -> str:
        return (f"DockingOCP({self.model!r}, N={self.settings.intervals}, T={self.settings.horizon_s}, "
                f"d={self.settings.degree}, solver={self.settings.solver!r}, vars={self.n_variables}, "
                f"cons={self.n_constraints})")
