"""Thrust allocation with saturation: from a desired body force tau = [X, Y, N] (N, N, N m) to thruster commands.

``make_allocator(params, dt)`` gives an ``Allocator`` whose ``allocate(tau)`` returns
``(commands, tau_achieved, saturated)``: the commands by the plant's input names in the plant's order, the body
force those commands produce (computed from the thrust configuration with the commanded, limited values), and
whether tau could not be reproduced. All allocation is deterministic (fixed iteration limits, no randomness).

Infeasible demands (both vessels)
---------------------------------
When tau cannot be produced, the allocator minimises the weighted error ||B f - tau||_W over the feasible
thruster forces, with W = diag(priority_i / tau_max_i^2): errors are measured relative to each DOF's capacity
``tau_max`` (an upper bound: the sum of the thrusters' limits in that DOF) and weighted by
``AllocationSettings.priority``, by default yaw 4 > sway 2 > surge 1. Heading and sway errors matter most at a
quay (a yawing hull swings its corners into the quay), surge is the slow, forgiving DOF. The weighting is a
compromise, not a strict priority: surge is starved only when yaw and sway take everything.

A least-squares compromise can reverse the sign of a lightly demanded DOF when another DOF is far out of reach
(for the Clipper a large yaw moment comes with sway, because its tunnel and azimuths sit at opposite ends).
A *direction guard* prevents that: the uniformly scaled demand s tau (largest s <= 1 for which the
minimum-norm solution, scaled, is feasible) keeps every DOF's sign. If the least-squares result p gives any
DOF i less than ``sign_floor`` * s |tau_i| in the demanded direction, the forces are moved from p towards the
scaled solution, along the segment between them (feasible: the feasible set of forces is convex), just far
enough that every DOF keeps at least that share. So an infeasible tau gives a tau_achieved with the same sign
as tau in every DOF where tau is non-zero (for the Clipper: once a sign-preserving solution exists at the
commanded angles, i.e. not while an azimuth is still turning towards where it is needed).

milliAmpere (thesis eq. 3.2.9-3.2.10)
-------------------------------------
f = [fx1, fy1, fx2, fy2] (N), body-frame force of the forward (1) and aft (2) thruster, each limited to
|(fx_j, fy_j)| <= f_max. tau = B f = [fx1 + fx2, fy1 + fy2, L1 fy1 + L2 fy2] with L = thruster_x (+-1.8 m).

1. Exact solution when feasible. (Y, N) fix the lateral forces uniquely: fy = [[1, 1], [L1, L2]]^-1 [Y, N]. If
   both |fy_j| <= f_max, each thruster has c_j = sqrt(f_max^2 - fy_j^2) left for surge; if |X| <= c1 + c2 the
   surge is split evenly (the minimum-norm, i.e. weighted pseudo-inverse, split of the redundant surge),
   moving the excess of a thruster over its c_j to the other. This is exact whenever tau is feasible at all.
2. Otherwise the weighted least-squares problem above, a small convex problem (quadratic cost over two discs),
   is solved by accelerated projected gradient (FISTA with restart; projection onto a disc is a scaling),
   started from the scaled minimum-norm solution and stopped after ``max_iterations`` or when the step is
   below ``tolerance`` (in units of f_max); then the direction guard. Every iterate is feasible.

Northern Clipper (thesis eq. 3.2.15-3.2.17)
-------------------------------------------
Two stern azimuths (force f_j in [0, f_max], angle alpha_j in its legal range [-80, 260] resp. [-260, 80] deg,
which is *not* wrapped: an angle is always reached along the legal arc, never through the illegal sector, and
|alpha_dot| <= alpha_rate_max) and a bow tunnel thruster (f3 in [f_min, f_max], lateral). Commands
``f1, f2, f3, alpha1, alpha2``. Two stages per call:

1. Where to point. The extended thrust configuration treats each azimuth as a free force pair (fx_j, fy_j)
   plus the tunnel's f3: 5 unknowns, tau = B_e u. The weighted pseudo-inverse u = W^-1 B_e^T (B_e W^-1
   B_e^T)^-1 tau with W = diag(1 / f_max^2) (use each thruster in proportion to its capacity) gives the
   desired azimuth forces; if it violates |(fx_j, fy_j)| <= f_max or the tunnel limits, the weighted
   least-squares problem over those (convex) limits is solved as for the milliAmpere. The target angle is
   atan2(fy_j, fx_j) of the desired force, low-pass filtered with time constant ``direction_time``, expressed
   in the azimuth's legal range; a direction in the illegal sector is replaced by the nearer legal limit.
   Chattering: at near-zero force the direction of the demand is noise, and a demand that flips sign would
   swing the azimuth back and forth. The filter averages such flips out (the target follows only a demand
   sustained over ~direction_time), and if the filtered desired force of an azimuth is below
   ``deadband`` * f_max its previous angle is kept, as long as the kept angle still produces tau to within
   ``hold_tolerance`` * tau_max in every DOF. Such a deliberate hold is not reported as saturation, so the
   DP integral keeps integrating: if the vessel stays off its setpoint the demand grows past the tolerance
   and the azimuth turns (without this a small demand the kept angles cannot meet would stall the vessel).
2. What is reachable now. The commanded angle moves from the previous commanded angle towards the target by at
   most alpha_rate_max * dt per call (the plant rate-limits too, but the controller must know what it
   commands). With the angles fixed, the forces f = [f1, f2, f3] are the exact solution of T(alpha) f = tau
   if it lies within the force limits, else the bounded weighted least-squares solution over the box of force
   limits (three variables: the 27 patterns of lower bound / upper bound / free are tried, most free first,
   and the first that satisfies the KKT conditions of this convex problem is its exact minimiser), followed
   by the direction guard when a sign-preserving solution exists at these angles. tau_achieved =
   T(alpha_cmd) f. The commanded angles and the filtered desired forces are the allocator's state
   (``state()``, ``set_state()``, ``reset()``); give it the plant's actual angles at start-up.

``saturated`` is True when tau_achieved differs from tau by more than 1e-9 of tau_max in any DOF, which includes
an azimuth still turning towards its target, but not the deliberate hold at near-zero demand described above.
"""
from __future__ import annotations

import itertools
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from operator import mul, sub
from typing import Callable, NamedTuple

import numpy as np

from controller._checks import floats3, vec3
from controller.errors import ControllerError

__all__ = [
    "AllocationSettings",
    "AllocationResult",
    "Allocator",
    "MilliAmpereAllocator",
    "ClipperAllocator",
    "TauAllocator",
    "make_allocator",
    "legal_angle",
]

_SAT_TOL = 1e-9

# Speed: the hot paths work on Python floats (numpy's per-call overhead on 3- to 5-vectors is most of the cost
# otherwise), with the results of the numpy form bit for bit. A matrix-vector product is written out only where
# numpy's own order of summation for that shape and memory layout is a plain one (checked bit for bit: the
# milliAmpere's B, its lateral inverse, both A_rhs); the others (T(alpha), the Clipper's pseudo-inverse and B_e,
# whose BLAS kernel rounds differently) and the solves stay numpy.


@dataclass(frozen=True)
class AllocationSettings:
    """Tuning of the thrust allocation (see the module docstring)."""

    priority: tuple[float, float, float] = (1.0, 2.0, 4.0)
    """Weights of the surge, sway and yaw errors (each relative to tau_max) when tau is infeasible; > 0."""
    sign_floor: float = 0.5
    """Share of the uniformly scaled demand s |tau_i| every DOF keeps in the demanded direction; in [0, 1]."""
    deadband: float = 0.01
    """Clipper: desired azimuth force below deadband * f_max keeps the previous angle; in [0, 1)."""
    hold_tolerance: float = 1e-3
    """Clipper: a kept angle is accepted while the force error it causes is below hold_tolerance * tau_max in
    every DOF; such a deliberate hold is not reported as saturation; in [0, 1)."""
    direction_time: float = 5.0
    """Clipper: time constant (s) of the low-pass filter on each azimuth's desired force vector, whose
    direction sets the target angle; 0 = unfiltered; >= 0."""
    max_iterations: int = 300
    """Iteration limit of the projected-gradient solver; >= 1."""
    tolerance: float = 1e-7
    """Stop when the projected-gradient step is below this (units of f_max); > 0."""

    def __post_init__(self):
        p = tuple(float(w) for w in self.priority)
        if len(p) != 3 or not all(math.isfinite(w) and w > 0.0 for w in p):
            raise ControllerError(f"AllocationSettings.priority must be 3 positive weights, got {self.priority!r}")
        object.__setattr__(self, "priority", p)
        if not 0.0 <= self.sign_floor <= 1.0:
            raise ControllerError(f"AllocationSettings.sign_floor must be in [0, 1], got {self.sign_floor!r}")
        if not 0.0 <= self.deadband < 1.0:
            raise ControllerError(f"AllocationSettings.deadband must be in [0, 1), got {self.deadband!r}")
        if not 0.0 <= self.hold_tolerance < 1.0:
            raise ControllerError(f"AllocationSettings.hold_tolerance must be in [0, 1), got {self.hold_tolerance!r}")
        if not (math.isfinite(self.direction_time) and self.direction_time >= 0.0):
            raise ControllerError(f"AllocationSettings.direction_time must be >= 0 s, got {self.direction_time!r}")
        if int(self.max_iterations) < 1:
            raise ControllerError(f"AllocationSettings.max_iterations must be >= 1, got {self.max_iterations!r}")
        if not self.tolerance > 0.0:
            raise ControllerError(f"AllocationSettings.tolerance must be > 0, got {self.tolerance!r}")


class AllocationResult(NamedTuple):
    """What ``Allocator.allocate`` returns; unpacks as ``commands, tau_achieved, saturated``."""

    commands: dict[str, float]
    """Thruster commands by the plant's input names, in the plant's order (N, rad)."""
    tau_achieved: np.ndarray
    """Body force [X, Y, N] (N, N, N m) the commands produce, shape (3,)."""
    saturated: bool
    """True if tau_achieved differs from the demanded tau."""


class Allocator(ABC):
    """Maps a desired body force to thruster commands; see the module docstring."""

    command_names: tuple[str, ...]
    """The plant's command inputs, in order."""
    tau_max: np.ndarray
    """Per-DOF capacity bound [X, Y, N] (N, N, N m): the sum of the thruster limits in that DOF."""

    @abstractmethod
    def allocate(self, tau) -> AllocationResult:
        """Commands for the body force ``tau`` = [X, Y, N] (N, N, N m)."""

    def state(self) -> dict:
        """The allocator's internal state as plain data (empty if stateless)."""
        return {}

    def set_state(self, state: dict) -> None:
        """Restore a state from ``state()``."""

    def reset(self) -> None:
        """Back to the initial state."""




_TAU = "allocate: tau must be 3 finite numbers [X, Y, N]"


def _check_tau(tau) -> np.ndarray:
    return vec3(tau, _TAU)


def _tau_floats(tau) -> list[float]:
    return floats3(tau, _TAU)


def _clip(v: float, lo: float, hi: float) -> float:
    """``np.clip`` of one element (array bounds), bit for bit: NaN stays, ties go to the bound."""
    if v != v:
        return v
    m = v if v > lo else lo
    return m if m < hi else hi


def _scaled_hessian(H: np.ndarray, lip: float) -> list:
    """H / lip as lists of floats, for ``_fista_lists``."""
    return [[float(v) / lip for v in row] for row in H]


def _fista_lists(Hl: list, gl: list, project: Callable[[list], list], x0: list, iterations: int,
                 tol: float) -> list:
    """``_fista`` on lists of floats, with H and g already divided by lip; returns a list."""
    x = project([float(v) for v in x0])
    y = list(x)
    t = 1.0
    tol2 = tol * tol
    for _ in range(iterations):
        # sum(map(mul, ...)) adds the same products in the same order as sum(a * b for ...), only faster
        z = [yi - (sum(map(mul, row, y)) - gi) for yi, row, gi in zip(y, Hl, gl)]
        x_new = project(z)
        step = list(map(sub, x_new, x))
        if sum(map(mul, step, step)) < tol2:
            return x_new
        if sum(map(mul, map(sub, y, x_new), step)) > 0.0:  # gradient restart (O'Donoghue, Candes 2015)
            t = 1.0
            y = list(x_new)
        else:
            t_new = 0.5 * (1.0 + math.sqrt(1.0 + 4.0 * t * t))
            c = (t - 1.0) / t_new
            y = [a + c * b for a, b in zip(x_new, step)]
            t = t_new
        x = x_new
    return x


def _fista(H: np.ndarray, g: np.ndarray, lip: float, project: Callable[[list], list],
           x0: np.ndarray, iterations: int, tol: float) -> np.ndarray:
    """min 0.5 x^T H x - g^T x over a convex set, by accelerated projected gradient with adaptive restart.

    ``project`` is the Euclidean projection onto the set (on a list of floats); ``lip`` >= the largest
    eigenvalue of H. Plain floats: the problems have 4-5 variables and numpy's per-call overhead dominates.
    """
    return np.array(_fista_lists(_scaled_hessian(H, lip), [float(v) / lip for v in g], project,
                                 [float(v) for v in x0], iterations, tol))


def _unit_discs(x: list) -> list:
    """Project pairs (x0, x1), (x2, x3) onto the unit disc; further entries unchanged."""
    out = list(x)
    for j in (0, 2):
        n = math.hypot(out[j], out[j + 1])
        if n > 1.0:
            out[j] /= n
            out[j + 1] /= n
    return out


def _guard_mix(tau: np.ndarray, tau_p: np.ndarray, tau_s: np.ndarray, floor: float) -> float:
    """Smallest mu in [0, 1] so that tau_p + mu (tau_s - tau_p) keeps floor * |tau_s_i| in every demanded DOF.

    ``tau_s`` is a sign-preserving achievable force (s tau with 0 < s <= 1).
    """
    mu = 0.0
    for i in range(3):
        if tau[i] == 0.0:
            continue
        sgn = 1.0 if tau[i] > 0.0 else -1.0
        a, b = sgn * tau_p[i], sgn * tau_s[i]
        c = floor * b
        if a < c and b > a:
            mu = max(mu, (c - a) / (b - a))
    return min(mu, 1.0)


def _small_solve(A: list, b: list, eps: float) -> list:
    """Solve A x = b for a symmetric positive semi-definite A of size 1-3 (plain floats).

    A (near-)singular A gets the minimum-norm least-squares solution (numpy lstsq).
    """
    n = len(b)
    if n == 1:
        return [b[0] / A[0][0]] if abs(A[0][0]) > eps else [0.0]
    if n == 2:
        det = A[0][0] * A[1][1] - A[0][1] * A[1][0]
        if abs(det) > eps * (abs(A[0][0]) + abs(A[1][1])):
            return [(b[0] * A[1][1] - A[0][1] * b[1]) / det, (A[0][0] * b[1] - A[1][0] * b[0]) / det]
    return np.linalg.lstsq(np.array(A), np.array(b), rcond=1e-12)[0].tolist()


class MilliAmpereAllocator(Allocator):
    """milliAmpere: two thrusters with free body-frame force pairs, |(fx_j, fy_j)| <= f_max (module docstring).

    Args:
        params: ``fmus.params.MilliAmpereParams``.
        settings: allocation tuning.
    """

    _NAMES = ("fx1", "fy1", "fx2", "fy2")
    """Order of the force vector f (columns of params.B)."""

    def __init__(self, params, settings: AllocationSettings | None = None):
        self.settings = settings or AllocationSettings()
        self.command_names = tuple(params.commands)
        if set(self.command_names) != set(self._NAMES) or len(self.command_names) != 4:
            raise ControllerError(
                f"milliAmpere allocation needs the commands fx1, fy1, fx2, fy2; params give {self.command_names}"
            )
        self.f_max = float(params.f_max)
        l1, l2 = (float(x) for x in params.thruster_x)
        if not self.f_max > 0.0 or l1 == l2:
            raise ControllerError("milliAmpere parameters: need f_max > 0 and two distinct thruster_x positions")
        self.B = np.asarray(params.B, dtype=float)
        self._lat = np.linalg.inv(np.array([[1.0, 1.0], [l1, l2]]))
        self.tau_max = np.array([2.0 * self.f_max, 2.0 * self.f_max, self.f_max * (abs(l1) + abs(l2))])
        w = np.asarray(self.settings.priority) / self.tau_max**2
        a = np.sqrt(w)[:, None] * self.B * self.f_max
        self._H = a.T @ a + 1e-9 * np.eye(4)  # tiny ridge: picks the even surge split among equal optima
        self._A_rhs = a.T * np.sqrt(w)[None, :]
        self._lip = float(np.linalg.eigvalsh(self._H)[-1])
        # private constants as Python floats, for the hot path
        self._Hl = _scaled_hessian(self._H, self._lip)
        self._lat_l = self._lat.tolist()
        self._A_rhs_l = self._A_rhs.tolist()

    def _B_times(self, f: list) -> list:
        """B @ f as numpy computes it for a (3, 4) C-ordered B: even and odd columns summed apart, from 0."""
        return [(0.0 + b[0] * f[0] + b[2] * f[2]) + (0.0 + b[1] * f[1] + b[3] * f[3]) for b in self.B.tolist()]

    def _result(self, f: list, tau: list) -> AllocationResult:
        """``f``: [fx1, fy1, fx2, fy2] (N), ``tau``: the demand, as lists of floats."""
        values = dict(zip(self._NAMES, f))
        tau_a = self._B_times(f)
        tm = self.tau_max.tolist()
        saturated = (abs(tau_a[0] - tau[0]) > _SAT_TOL * tm[0] or abs(tau_a[1] - tau[1]) > _SAT_TOL * tm[1]
                     or abs(tau_a[2] - tau[2]) > _SAT_TOL * tm[2])
        return AllocationResult({name: values[name] for name in self.command_names}, np.array(tau_a), saturated)

    def allocate(self, tau) -> AllocationResult:
        tau = _tau_floats(tau)
        X, Y, N = tau
        fmax = self.f_max
        (l00, l01), (l10, l11) = self._lat_l
        fy1, fy2 = 0.0 + l00 * Y + l01 * N, 0.0 + l10 * Y + l11 * N  # self._lat @ [Y, N]
        lim = fmax * (1.0 + 1e-12)
        if abs(fy1) <= lim and abs(fy2) <= lim:
            fy1, fy2 = min(max(fy1, -fmax), fmax), min(max(fy2, -fmax), fmax)
            c1 = math.sqrt(max(fmax * fmax - fy1 * fy1, 0.0))
            c2 = math.sqrt(max(fmax * fmax - fy2 * fy2, 0.0))
            if abs(X) <= (c1 + c2) * (1.0 + 1e-12):
                fx1 = fx2 = 0.5 * X
                if abs(fx1) > c1:
                    fx1 = math.copysign(c1, X)
                    fx2 = X - fx1
                elif abs(fx2) > c2:
                    fx2 = math.copysign(c2, X)
                    fx1 = X - fx2
                return self._result([fx1, fy1, fx2, fy2], tau)
        u0 = [0.5 * X, fy1, 0.5 * X, fy2]
        n0 = max(math.hypot(u0[0], u0[1]), math.hypot(u0[2], u0[3]))
        s = min(1.0, fmax / n0) if n0 > 0.0 else 1.0
        x_s = [s * u / fmax for u in u0]
        lip = self._lip
        gl = [float(0.0 + a[0] * X + a[1] * Y + a[2] * N) / lip for a in self._A_rhs_l]  # (A_rhs @ tau) / lip
        st = self.settings
        x_p = _fista_lists(self._Hl, gl, _unit_discs, x_s, int(st.max_iterations), st.tolerance)
        tau_p = self._B_times([fmax * v for v in x_p])
        mu = _guard_mix(tau, tau_p, [s * v for v in tau], st.sign_floor)
        return self._result([fmax * v for v in _unit_discs([p + mu * (q - p) for p, q in zip(x_p, x_s)])], tau)


def legal_angle(direction: float, alpha_min: float, alpha_max: float) -> tuple[float, bool]:
    """The angle (rad) in the unwrapped legal range [alpha_min, alpha_max] that points along ``direction``.

    The range must be shorter than 2 pi, so a legal direction has exactly one such angle. A direction in the
    illegal sector is replaced by the nearer limit; the flag says whether that happened.
    """
    a = alpha_min + math.fmod(direction - alpha_min, 2.0 * math.pi)
    if a < alpha_min:
        a += 2.0 * math.pi
    if a <= alpha_max:
        return a, False
    if a - alpha_max <= alpha_min + 2.0 * math.pi - a:
        return alpha_max, True
    return alpha_min, True


class ClipperAllocator(Allocator):
    """Northern Clipper: two azimuths and a tunnel thruster, with angle range and rate limits (module docstring).

    Args:
        params: ``fmus.params.NorthernClipperParams``.
        dt: controller sample time (s): the angle may change by alpha_rate_max * dt per ``allocate`` call.
        settings: allocation tuning.
        alpha0: commanded azimuth angles (rad) at construction and after ``reset()``; default 0 (thrust ahead).
    """

    def __init__(self, params, dt: float, settings: AllocationSettings | None = None, alpha0=(0.0, 0.0)):
        self.settings = settings or AllocationSettings()
        self.params = params
        self.command_names = tuple(params.commands)
        if set(self.command_names) != {"f1", "f2", "f3", "alpha1", "alpha2"}:
            raise ControllerError(
                f"Northern Clipper allocation needs commands f1, f2, f3, alpha1, alpha2; params give "
                f"{self.command_names}"
            )
        if not (math.isfinite(dt) and dt > 0.0):
            raise ControllerError(f"ClipperAllocator: dt must be a finite sample time > 0 s, got {dt!r}")
        self.dt = float(dt)
        self.lx = np.asarray(params.lx, dtype=float)
        self.ly = np.asarray(params.ly, dtype=float)
        self.f_min = np.asarray(params.f_min, dtype=float)
        self.f_max = np.asarray(params.f_max, dtype=float)
        self.alpha_min = np.asarray(params.alpha_min, dtype=float)
        self.alpha_max = np.asarray(params.alpha_max, dtype=float)
        if np.any(self.f_min[:2] != 0.0) or not (self.f_min[2] < 0.0 < self.f_max[2]) or np.any(self.f_max <= 0):
            raise ControllerError(
                "Northern Clipper parameters: azimuth f_min must be 0, tunnel f_min < 0 < f_max, all f_max > 0"
            )
        if np.any(self.alpha_max - self.alpha_min >= 2.0 * math.pi) or np.any(self.alpha_max <= self.alpha_min):
            raise ControllerError("Northern Clipper parameters: each azimuth range must be non-empty and < 360 deg")
        self.dalpha = float(params.alpha_rate_max) * self.dt
        fa = self.f_max[:2]
        self.tau_max = np.array([
            fa.sum(),
            fa.sum() + max(-self.f_min[2], self.f_max[2]),
            float(np.hypot(self.lx[:2], self.ly[:2]) @ fa + abs(self.lx[2]) * max(-self.f_min[2], self.f_max[2])),
        ])
        lx, ly = self.lx, self.ly
        self.B_e = np.array([
            [1.0, 0.0, 1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 1.0, 1.0],
            [-ly[0], lx[0], -ly[1], lx[1], lx[2]],
        ])
        self._scale = np.array([fa[0], fa[0], fa[1], fa[1], self.f_max[2]])
        winv = np.diag(self._scale**2)
        self._pinv = winv @ self.B_e.T @ np.linalg.inv(self.B_e @ winv @ self.B_e.T)
        self._w = np.asarray(self.settings.priority) / self.tau_max**2
        sw = np.sqrt(self._w)
        a = sw[:, None] * self.B_e * self._scale[None, :]
        self._H = a.T @ a + 1e-9 * np.eye(5)
        self._A_rhs = a.T * sw[None, :]
        self._lip = float(np.linalg.eigvalsh(self._H)[-1])
        self._tunnel_lo = self.f_min[2] / self.f_max[2]
        self._box_lo = np.array([0.0, 0.0, self.f_min[2]])
        self._box_hi = self.f_max.copy()
        self._patterns = sorted(itertools.product((0, 1, 2), repeat=3), key=lambda p: -p.count(2))
        self._gain = self.dt / (self.settings.direction_time + self.dt)
        # private constants as Python floats, for the hot path
        self._Hl = _scaled_hessian(self._H, self._lip)
        self._A_rhs_l = self._A_rhs.tolist()
        self._sw = np.sqrt(self._w)
        self._box_lo_l, self._box_hi_l = self._box_lo.tolist(), self._box_hi.tolist()
        self._exact_lo = (self._box_lo - 1e-9 * self._box_hi).tolist()  # bounds accepted for an exact solution
        self._exact_hi = (self._box_hi * (1.0 + 1e-12)).tolist()
        self._alpha0 = self._check_alpha(alpha0)
        self.reset()

    # -- state ---------------------------------------------------------------------------------------------
    def _check_alpha(self, alpha) -> np.ndarray:
        a = np.array(alpha, dtype=float).reshape(-1)
        if a.shape != (2,) or not np.all(np.isfinite(a)):
            raise ControllerError(f"azimuth angles must be 2 finite numbers (rad), got {alpha!r}")
        tol = 1e-9
        if np.any(a < self.alpha_min - tol) or np.any(a > self.alpha_max + tol):
            raise ControllerError(
                f"azimuth angles {np.degrees(a).tolist()} deg outside the legal ranges "
                f"[{np.degrees(self.alpha_min).tolist()}, {np.degrees(self.alpha_max).tolist()}] deg; give the "
                f"angle in the unwrapped legal range (e.g. 250 deg, not -110 deg, for azimuth 1)"
            )
        return np.clip(a, self.alpha_min, self.alpha_max)

    @property
    def alpha(self) -> np.ndarray:
        """The last commanded azimuth angles (rad), shape (2,)."""
        return np.array(self._alpha)

    def state(self) -> dict:
        """``alpha``: commanded angles (rad); ``direction``: filtered desired forces [fx1, fy1, fx2, fy2] (N)."""
        return {"alpha": [float(a) for a in self._alpha], "direction": [float(d) for d in self._dir]}

    def set_state(self, state: dict) -> None:
        """Restore ``state()``; ``alpha`` is required (e.g. the plant's actual angles), ``direction`` optional."""
        if not isinstance(state, dict) or "alpha" not in state:
            raise ControllerError(f"ClipperAllocator.set_state needs a dict with key 'alpha', got {state!r}")
        alpha = self._check_alpha(state["alpha"])
        if "direction" in state:
            d = np.array(state["direction"], dtype=float).reshape(-1)
            if d.shape != (4,) or not np.all(np.isfinite(d)):
                raise ControllerError(f"ClipperAllocator.set_state: direction must be 4 finite numbers (N), "
                                      f"got {state['direction']!r}")
            self._dir = d.tolist()
        self._alpha = alpha.tolist()

    def reset(self) -> None:
        # the commanded angles and the filtered desired forces, as lists of floats
        self._alpha = self._alpha0.tolist()
        self._dir = [0.0, 0.0, 0.0, 0.0]

    # -- allocation ----------------------------------------------------------------------------------------
    def _project_relaxed(self, x: list) -> list:
        out = _unit_discs(x)
        out[4] = min(max(out[4], self._tunnel_lo), 1.0)
        return out

    def _relaxed_feasible(self, u: np.ndarray) -> bool:
        tol = 1.0 + 1e-12
        u0, u1, u2, u3, u4 = u.tolist()
        fmax0, fmax1, fmax2 = self.f_max.tolist()
        return (math.hypot(u0, u1) <= fmax0 * tol and math.hypot(u2, u3) <= fmax1 * tol
                and float(self.f_min[2]) * tol <= u4 <= fmax2 * tol)

    def _desired_forces(self, tau: np.ndarray) -> np.ndarray:
        """Stage 1: desired extended forces [fx1, fy1, fx2, fy2, f3] (N) within the relaxed (convex) limits."""
        u0 = self._pinv @ tau
        if self._relaxed_feasible(u0):
            return u0
        x0 = (u0 / self._scale).tolist()
        s = 1.0
        for j in (0, 2):
            n = math.hypot(x0[j], x0[j + 1])
            if n > 1.0:
                s = min(s, 1.0 / n)
        if x0[4] > 1.0:
            s = min(s, 1.0 / x0[4])
        elif x0[4] < self._tunnel_lo:
            s = min(s, self._tunnel_lo / x0[4])
        st = self.settings
        x_s = [s * v for v in x0]
        X, Y, N = tau.tolist()
        lip = self._lip
        gl = [float(0.0 + a[0] * X + a[1] * Y + a[2] * N) / lip for a in self._A_rhs_l]  # (A_rhs @ tau) / lip
        x_p = _fista_lists(self._Hl, gl, self._project_relaxed, x_s, int(st.max_iterations), st.tolerance)
        mu = _guard_mix(tau, self.B_e @ (np.array(x_p) * self._scale), s * tau, st.sign_floor)
        return np.array(self._project_relaxed([p + mu * (q - p) for p, q in zip(x_p, x_s)])) * self._scale

    def _box_lsq(self, T: np.ndarray, tau: np.ndarray, f_unc: np.ndarray | None) -> np.ndarray:
        """Stage 2: min ||T f - tau||_W over lo <= f <= hi (N), exact.

        The bound patterns (each force at its lower bound, upper bound or free) are tried, most free first,
        after the pattern of the clipped unconstrained solution ``f_unc`` (the usual answer); the first
        candidate that satisfies the KKT conditions of this convex problem is its minimiser. Plain floats:
        the problem is 3 x 3 and numpy's per-call overhead would dominate.
        """
        sw = self._sw
        scale = self._box_hi
        a = sw[:, None] * T * scale[None, :]
        H = (a.T @ a).tolist()
        g = (a.T @ (sw * tau)).tolist()
        lo = (self._box_lo / scale).tolist()
        hi = (self._box_hi / scale).tolist()
        hmax = max(abs(h) for row in H for h in row)
        gtol = 1e-9 * (max(abs(c) for c in g) + hmax)
        eps = 1e-12 * hmax
        best, best_cost = None, math.inf
        patterns = self._patterns
        if f_unc is not None:
            guess = tuple(0 if f_unc[i] < self._box_lo[i] else 1 if f_unc[i] > self._box_hi[i] else 2
                          for i in range(3))
            patterns = [guess] + patterns
        for pat in patterns:
            x = [lo[i] if pat[i] == 0 else hi[i] for i in range(3)]
            free = [i for i in range(3) if pat[i] == 2]
            if free:
                rhs = [g[i] - sum(H[i][j] * x[j] for j in range(3) if pat[j] != 2) for i in free]
                sol = _small_solve([[H[i][j] for j in free] for i in free], rhs, eps)
                if any(sol[k] < lo[i] - 1e-12 or sol[k] > hi[i] + 1e-12 for k, i in enumerate(free)):
                    continue
                for k, i in enumerate(free):
                    x[i] = min(max(sol[k], lo[i]), hi[i])
            grad = [sum(H[i][j] * x[j] for j in range(3)) - g[i] for i in range(3)]
            if all((pat[i] != 0 or grad[i] >= -gtol) and (pat[i] != 1 or grad[i] <= gtol) for i in range(3)):
                return np.array(x) * scale
            cost = sum(0.5 * x[i] * grad[i] - 0.5 * g[i] * x[i] for i in range(3))
            if cost < best_cost:
                best, best_cost = x, cost
        return np.array(best) * scale

    def _forces(self, T: np.ndarray, tau: np.ndarray, alpha: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Stage 2: forces (N) for the fixed angles ``alpha``; exact if possible, else bounded least squares
        plus the direction guard. ``u`` are the stage-1 desired forces."""
        lo, hi = self._box_lo, self._box_hi
        f = None
        if abs(np.linalg.det(T)) > 1e-9 * abs(self.lx[2]):
            f = np.linalg.solve(T, tau)
            f0, f1, f2 = f.tolist()
            (a0, a1, a2), (b0, b1, b2) = self._exact_lo, self._exact_hi
            if a0 <= f0 <= b0 and a1 <= f1 <= b1 and a2 <= f2 <= b2:
                (l0, l1, l2), (h0, h1, h2) = self._box_lo_l, self._box_hi_l
                return np.array([_clip(f0, l0, h0), _clip(f1, l1, h1), _clip(f2, l2, h2)])
        f_p = self._box_lsq(T, tau, f)
        anchor = self._sign_anchor(T, tau, alpha, u)
        if anchor is None:
            return f_p
        mu = _guard_mix(tau, T @ f_p, T @ anchor, self.settings.sign_floor)
        return np.clip(f_p + mu * (anchor - f_p), lo, hi)

    def _sign_anchor(self, T: np.ndarray, tau: np.ndarray, alpha: np.ndarray, u: np.ndarray) -> np.ndarray | None:
        """Feasible forces at these angles whose tau has the demanded sign in every demanded DOF, or None.

        First choice: s f_dir with T f_dir = tau (the uniformly scaled demand), if the azimuth forces are >= 0.
        Else the stage-1 forces (sign-preserving by their own guard) projected onto the commanded directions,
        which is valid once the azimuths point where stage 1 wants them.
        """
        lo, hi = self._box_lo, self._box_hi
        f_dir = np.linalg.lstsq(T, tau, rcond=1e-12)[0]
        if (np.allclose(T @ f_dir, tau, rtol=0.0, atol=1e-9 * float(np.max(self.tau_max)))
                and f_dir[0] >= 0.0 and f_dir[1] >= 0.0):
            s = 1.0
            for i in range(3):
                if f_dir[i] > hi[i]:
                    s = min(s, hi[i] / f_dir[i])
                elif f_dir[i] < lo[i]:
                    s = min(s, lo[i] / f_dir[i])
            return s * f_dir
        f_g = np.array([u[0] * math.cos(alpha[0]) + u[1] * math.sin(alpha[0]),
                        u[2] * math.cos(alpha[1]) + u[3] * math.sin(alpha[1]), u[4]])
        f_g = np.clip(f_g, lo, hi)
        t_g = T @ f_g
        if all(tau[i] == 0.0 or tau[i] * t_g[i] > 0.0 for i in range(3)):
            return f_g
        return None

    def allocate(self, tau) -> AllocationResult:
        tau = _check_tau(tau)
        u = self._desired_forces(tau)
        gain, d = self._gain, self._dir
        ul = u.tolist()
        d = self._dir = [d[i] + gain * (ul[i] - d[i]) for i in range(4)]
        prev = self._alpha
        f_max = self.f_max.tolist()
        a_min, a_max = self.alpha_min.tolist(), self.alpha_max.tolist()
        deadband, dalpha = self.settings.deadband, self.dalpha
        moving, small = [], []
        for j in range(2):
            fx, fy = d[2 * j], d[2 * j + 1]
            small.append(math.hypot(fx, fy) < deadband * f_max[j])
            target, _ = legal_angle(math.atan2(fy, fx), a_min[j], a_max[j])
            moving.append(_clip(prev[j] + min(max(target - prev[j], -dalpha), dalpha), a_min[j], a_max[j]))
        tau_l = tau.tolist()
        tau_max = self.tau_max.tolist()
        if small[0] or small[1]:
            hold = [prev[j] if small[j] else moving[j] for j in range(2)]
            T = self.params.T(hold[0], hold[1])
            f = self._forces(T, tau, hold, u)
            tau_a = T @ f
            tol = self.settings.hold_tolerance
            if all(abs(x - y) <= tol * m for x, y, m in zip(tau_a.tolist(), tau_l, tau_max)):
                return self._result(f, hold, tau_a, False)
        T = self.params.T(moving[0], moving[1])
        f = self._forces(T, tau, moving, u)
        tau_a = T @ f
        return self._result(f, moving, tau_a,
                            any(abs(x - y) > _SAT_TOL * m for x, y, m in zip(tau_a.tolist(), tau_l, tau_max)))

    def _result(self, f: np.ndarray, alpha: list, tau_a: np.ndarray, saturated: bool) -> AllocationResult:
        self._alpha = alpha
        f0, f1, f2 = f.tolist()
        values = {"f1": f0, "f2": f1, "f3": f2, "alpha1": float(alpha[0]), "alpha2": float(alpha[1])}
        return AllocationResult({name: values[name] for name in self.command_names}, tau_a, saturated)


class TauAllocator(Allocator):
    """A plant that takes the generalized force itself (``vessel.inputs = "tau_body"``): the commands are
    ``X, Y, N``, the demanded tau clipped per DOF to the vessel's capacity ``tau_max`` (that of its thrusters,
    from the vessel's own allocator), so a tau plant gets no more force than the vessel has."""

    command_names = ("X", "Y", "N")

    def __init__(self, params, dt: float = 0.1, settings: AllocationSettings | None = None):
        self.tau_max = np.array(make_allocator(params, dt, settings).tau_max, dtype=float)
        self._tm = self.tau_max.tolist()

    def allocate(self, tau) -> AllocationResult:
        X, Y, N = _tau_floats(tau)
        tx, ty, tn = self._tm
        a = [_clip(X, -tx, tx), _clip(Y, -ty, ty), _clip(N, -tn, tn)]
        return AllocationResult({"X": a[0], "Y": a[1], "N": a[2]}, np.array(a), a != [X, Y, N])


def make_allocator(params, dt: float = 0.1, settings: AllocationSettings | None = None, **kwargs) -> Allocator:
    """The allocator for the vessel of ``params`` (``fmus.params.load_vessel``); ``dt`` (s) is the sample time.

    Extra keyword arguments go to the vessel's allocator (``alpha0`` for the Clipper).
    """
    name = getattr(params, "name", None)
    if name == "milliampere":
        return MilliAmpereAllocator(params, settings, **kwargs)
    if name == "northern_clipper":
        return ClipperAllocator(params, dt, settings, **kwargs)
    raise ControllerError(f"no thrust allocation for vessel {name!r}; known: milliampere, northern_clipper")
