"""Northern Clipper 3-DOF dynamics with rate- and range-limited azimuth thrusters (thesis 3.2.11-3.2.17).

Notation (Fossen 2011): eta = [x, y, psi] is the pose in the NED frame (m, m, rad), nu = [u, v, r] the body-frame
velocity over ground (m/s, m/s, rad/s), tau = [X, Y, N] the body-frame force and moment (N, N, N m).

Plant state ``[x, y, psi, u, v, r, alpha1, alpha2]``: the pose (psi not wrapped), the velocity and the ACTUAL
angles (rad) of the two stern azimuth thrusters. Command ``[f1, f2, f3, alpha1, alpha2]``: thruster forces (N;
1, 2 azimuths, 3 the bow tunnel thruster) and the COMMANDED azimuth angles (rad).

    eta_dot = R(psi) nu                                   (2.2.1, 2.2.3)
    M nu_dot + D nu_r = tau = T(alpha) sat(f)             (3.2.11, 3.2.15-3.2.16)

with M = m N M_bis N and D = m sqrt(g/L) N D_bis N (two-sided scaling, FACTS.md; computed by ``params``).

Thruster limits (3.2.17): forces are clipped to [f_min, f_max]. Each azimuth angle lives on its legal arc
[alpha_min, alpha_max] ([-80, 260] and [-260, 80] deg: 340 deg wide, not wrapped) and moves toward its
commanded angle at |alpha_dot| <= alpha_rate_max along that arc, never through the illegal sector. A command is
read as a direction: it is mapped to its representative on the arc (so -170 deg commands 190 deg on thruster
1); a command pointing into the illegal sector is clipped to the nearer limit. Within an RK4 substep the angle
trajectory is evaluated exactly (piecewise linear), so tau(t) is exact at every RK4 stage.

External force: ``tau_ext = [X_ext, Y_ext, N_ext]`` (N, N, N m, body frame; wind, waves), held over the step, is
added to the thrust at every RK4 stage: tau = T(alpha) sat(f) + tau_ext.

Ocean current: a constant, irrotational current of speed Vc (m/s) flowing towards the NED direction beta_c
(rad) enters through the relative velocity nu_r = nu - R(psi)^T [Vc cos beta_c, Vc sin beta_c, 0] in the
damping, while M nu_dot keeps the velocity over ground. The approximation neglects M nu_c_dot with
nu_c_dot = [r v_c, -r u_c, 0] (the rotation of the current in the body frame; Fossen 2011, ch. 10.3).

This module imports only numpy, math and its sibling ``_rk4``, and takes the vessel parameters as an argument
(``load_vessel("northern_clipper")``), so it works both as ``fmus.northern_clipper`` and flat inside the FMU.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Sequence

import numpy as np

try:
    from ._rk4 import add_external, check_current, external_tau, finite_floats, substeps
except ImportError:  # flat inside the FMU
    from _rk4 import add_external, check_current, external_tau, finite_floats, substeps

if TYPE_CHECKING:
    from fmus.params import NorthernClipperParams

__all__ = [
    "STATE_NAMES",
    "NorthernClipperModel",
    "legal_angle",
    "move_toward",
    "saturate_thrust",
    "thrust",
    "damping",
]

STATE_NAMES = ("x", "y", "psi", "u", "v", "r", "alpha1", "alpha2")
"""Plant state components, in order."""

_TWO_PI = 2.0 * math.pi


def legal_angle(alpha: float, alpha_min: float, alpha_max: float) -> float:
    """The angle on the legal arc [alpha_min, alpha_max] (rad) for the direction ``alpha`` (rad).

    A direction on the arc maps to its unique representative there (the arc is narrower than a full turn); a
    direction in the illegal sector maps to the nearer limit. NaN stays NaN.
    """
    alpha = float(alpha)
    if not math.isfinite(alpha):
        return math.nan
    if alpha_min <= alpha <= alpha_max:
        return alpha  # exactly, without the round-off of the modulo below
    if alpha_max - alpha_min >= _TWO_PI:
        return min(max(alpha, alpha_min), alpha_max)
    a = alpha_min + (alpha - alpha_min) % _TWO_PI
    if a <= alpha_max:
        return a
    return alpha_max if a - alpha_max <= alpha_min + _TWO_PI - a else alpha_min


def move_toward(alpha: float, target: float, max_change: float) -> float:
    """``alpha`` moved toward ``target`` by at most ``max_change`` (same units), stopping at the target."""
    if alpha < target:
        return min(alpha + max_change, target)
    return max(alpha - max_change, target)


def saturate_thrust(p: NorthernClipperParams, f: Sequence[float]) -> np.ndarray:
    """Forces ``[f1, f2, f3]`` (N) clipped to [f_min, f_max] (eq. 3.2.17a)."""
    return np.clip(np.asarray(f, dtype=float), p.f_min, p.f_max)


def _tau(lx, ly, f1, f2, f3, a1, a2) -> tuple[float, float, float]:
    """tau = T(alpha) f (eq. 3.2.16)."""
    c1, s1, c2, s2 = math.cos(a1), math.sin(a1), math.cos(a2), math.sin(a2)
    return (c1 * f1 + c2 * f2,
            s1 * f1 + s2 * f2 + f3,
            (lx[0] * s1 - ly[0] * c1) * f1 + (lx[1] * s2 - ly[1] * c2) * f2 + lx[2] * f3)


def thrust(p: NorthernClipperParams, f: Sequence[float], alpha: Sequence[float]) -> np.ndarray:
    """tau = T(alpha) sat(f) (N, N, N m) for forces ``f`` (N) at the azimuth angles ``alpha`` (rad)."""
    f1, f2, f3 = (float(c) for c in saturate_thrust(p, f))
    a1, a2 = (float(a) for a in alpha)
    return np.array(_tau(tuple(map(float, p.lx)), tuple(map(float, p.ly)), f1, f2, f3, a1, a2))


def damping(p: NorthernClipperParams, nu: Sequence[float]) -> np.ndarray:
    """D nu (eq. 3.2.11), shape (3,)."""
    return p.D @ np.asarray(nu, dtype=float)


class NorthernClipperModel:
    """The Northern Clipper plant with an ocean current, integrated by fixed-step RK4.

    Args:
        p: vessel parameters (``load_vessel("northern_clipper")``).
        current_speed: current speed Vc (m/s), >= 0.
        current_direction: NED direction beta_c the current flows towards (rad, 0 = north, pi/2 = east).
    """

    __slots__ = ("p", "current_speed", "current_direction", "_rhs", "_lx", "_ly", "_fmin", "_fmax",
                 "_amin", "_amax", "_rate")

    def __init__(self, p: NorthernClipperParams, current_speed: float = 0.0, current_direction: float = 0.0):
        current_speed, current_direction = check_current(current_speed, current_direction)
        self.p = p
        self.current_speed = current_speed
        self.current_direction = current_direction
        self._lx = tuple(float(c) for c in p.lx)
        self._ly = tuple(float(c) for c in p.ly)
        self._fmin = tuple(float(c) for c in p.f_min)
        self._fmax = tuple(float(c) for c in p.f_max)
        self._amin = tuple(float(c) for c in p.alpha_min)
        self._amax = tuple(float(c) for c in p.alpha_max)
        self._rate = float(p.alpha_rate_max)
        self._rhs = _make_rhs(p, current_speed * math.cos(current_direction),
                              current_speed * math.sin(current_direction))

    def initial_angles(self, alpha1: float, alpha2: float) -> tuple[float, float]:
        """Actual azimuth angles (rad) for initial directions ``alpha1``, ``alpha2``, mapped onto the legal arcs."""
        return (legal_angle(alpha1, self._amin[0], self._amax[0]),
                legal_angle(alpha2, self._amin[1], self._amax[1]))

    def _forces(self, cmd: Sequence[float]) -> tuple[float, float, float, float, float]:
        f1, f2, f3, c1, c2 = cmd
        f1 = min(max(f1, self._fmin[0]), self._fmax[0])
        f2 = min(max(f2, self._fmin[1]), self._fmax[1])
        f3 = min(max(f3, self._fmin[2]), self._fmax[2])
        t1 = legal_angle(c1, self._amin[0], self._amax[0])
        t2 = legal_angle(c2, self._amin[1], self._amax[1])
        return f1, f2, f3, t1, t2

    def derivative(self, state: Sequence[float], cmd: Sequence[float],
                   tau_ext: Sequence[float] | None = None) -> np.ndarray:
        """d/dt of the state ``[x, y, psi, u, v, r, alpha1, alpha2]`` for ``cmd = [f1, f2, f3, alpha1, alpha2]``
        and the external body-frame force ``tau_ext = [X_ext, Y_ext, N_ext]`` (N, N, N m; None: none).

        The angle rates are +-alpha_rate_max toward the (legal) commanded angle, 0 once there.
        """
        _, _, psi, u, v, r, a1, a2 = (float(s) for s in state)
        f1, f2, f3, t1, t2 = self._forces([float(c) for c in cmd])
        rate = self._rate
        out = self._rhs(psi, u, v, r, *add_external(_tau(self._lx, self._ly, f1, f2, f3, a1, a2),
                                                    external_tau(tau_ext)))
        return np.array(out + (math.copysign(rate, t1 - a1) if t1 != a1 else 0.0,
                               math.copysign(rate, t2 - a2) if t2 != a2 else 0.0))

    def advance(self, state: Sequence[float], cmd: Sequence[float], t_span: float, h_int: float = 0.01,
                tau_ext: Sequence[float] | None = None) -> np.ndarray:
        """Integrate ``state`` over ``t_span`` seconds with ``cmd`` held constant (zero-order hold).

        Classical RK4 with step ``h_int`` (s) for eta and nu, the azimuth angles exactly; the last substep is
        shortened so the result is the state at exactly ``t_span``. The state's actual angles are first mapped
        onto the legal arcs (a no-op for any state this model produced). ``tau_ext = [X_ext, Y_ext, N_ext]``
        (N, N, N m), held constant too, is added to the thrust at every stage (a zero or None external force
        leaves the result bit-identical to none). Returns the new state.
        """
        n, h_last = substeps(t_span, h_int)
        x, y, psi, u, v, r, a1, a2 = finite_floats(state, 8, "state")
        f1, f2, f3, t1, t2 = self._forces(finite_floats(cmd, 5, "cmd"))
        ext = external_tau(tau_ext)
        a1, a2 = self.initial_angles(a1, a2)
        rhs, lx, ly, rate = self._rhs, self._lx, self._ly, self._rate
        if ext is None:
            thrust_tau = _tau
        else:
            def thrust_tau(*args):
                return add_external(_tau(*args), ext)
        tau_end = thrust_tau(lx, ly, f1, f2, f3, a1, a2)
        for i in range(n):
            h = h_int if i < n - 1 else h_last
            h2 = 0.5 * h
            tau0 = tau_end
            if a1 == t1 and a2 == t2:
                tau_mid = tau0
            else:
                tau_mid = thrust_tau(lx, ly, f1, f2, f3, move_toward(a1, t1, rate * h2),
                                     move_toward(a2, t2, rate * h2))
                a1, a2 = move_toward(a1, t1, rate * h), move_toward(a2, t2, rate * h)
                tau_end = thrust_tau(lx, ly, f1, f2, f3, a1, a2)
            k1 = rhs(psi, u, v, r, *tau0)
            k2 = rhs(psi + h2 * k1[2], u + h2 * k1[3], v + h2 * k1[4], r + h2 * k1[5], *tau_mid)
            k3 = rhs(psi + h2 * k2[2], u + h2 * k2[3], v + h2 * k2[4], r + h2 * k2[5], *tau_mid)
            k4 = rhs(psi + h * k3[2], u + h * k3[3], v + h * k3[4], r + h * k3[5], *tau_end)
            h6 = h / 6.0
            x += h6 * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0])
            y += h6 * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1])
            psi += h6 * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2])
            u += h6 * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3])
            v += h6 * (k1[4] + 2.0 * (k2[4] + k3[4]) + k4[4])
            r += h6 * (k1[5] + 2.0 * (k2[5] + k3[5]) + k4[5])
        return np.array((x, y, psi, u, v, r, a1, a2))


def _make_rhs(p: NorthernClipperParams, vc_north: float, vc_east: float):
    """d/dt [x, y, psi, u, v, r] as a closure over the constants, for the RK4 hot loop."""
    (i11, i12, i13), (i21, i22, i23), (i31, i32, i33) = np.linalg.inv(p.M).tolist()
    (d11, d12, d13), (d21, d22, d23), (d31, d32, d33) = p.D.tolist()
    cos, sin = math.cos, math.sin

    def rhs(psi, u, v, r, X, Y, N):
        c, s = cos(psi), sin(psi)
        ur = u - (c * vc_north + s * vc_east)
        vr = v - (c * vc_east - s * vc_north)
        a1 = X - (d11 * ur + d12 * vr + d13 * r)
        a2 = Y - (d21 * ur + d22 * vr + d23 * r)
        a3 = N - (d31 * ur + d32 * vr + d33 * r)
        return (c * u - s * v, s * u + c * v, r,
                i11 * a1 + i12 * a2 + i13 * a3, i21 * a1 + i22 * a2 + i23 * a3, i31 * a1 + i32 * a2 + i33 * a3)

    return rhs
