"""milliAmpere 3-DOF dynamics: simulation model (thesis 3.2.1-3.2.3) and planning model (3.2.4-3.2.8).

Notation (Fossen 2011): eta = [x, y, psi] is the pose in the NED frame (m, m, rad), nu = [u, v, r] the body-frame
velocity over ground (m/s, m/s, rad/s), tau = [X, Y, N] the body-frame force and moment (N, N, N m). The
plant state is ``[x, y, psi, u, v, r]``; psi is not wrapped. The command is ``f = [fx1, fy1, fx2, fy2]`` (N), the
body-frame force of the forward (1) and aft (2) azimuth thruster.

Simulation model (Pedersen 2019, thesis 3.2.1-3.2.3, damping structure and coefficients per FACTS.md):

    eta_dot = R(psi) nu                                   (2.2.1, 2.2.3)
    M nu_dot + C(nu_r) nu_r + D(nu_r) nu_r = tau = B f    (2.2.2, 3.2.9-3.2.10)

Each thruster's force vector (fx_j, fy_j) is saturated in magnitude to ``f_max``, keeping its direction. An
external body-frame force ``tau_ext = [X_ext, Y_ext, N_ext]`` (wind, waves; held over the step) is added to tau
after the saturation: tau = B sat(f) + tau_ext.

Ocean current: a constant, irrotational current of speed Vc (m/s) flowing towards the NED direction beta_c
(rad) gives the relative velocity nu_r = nu - R(psi)^T [Vc cos beta_c, Vc sin beta_c, 0]. The model above
applies nu_r to the Coriolis and damping terms and keeps M nu_dot with the velocity over ground. This is the
usual manoeuvring-model approximation (Fossen 2011, ch. 10.3): it neglects the term M nu_c_dot, where
nu_c_dot = [r v_c, -r u_c, 0] is the rotation of the current in the body frame, and does not split rigid-body
and added-mass Coriolis. With the thrusters off and r = 0 the vessel drifts with the current (nu_r -> 0).

Stability: at rest the model is stable (eigenvalues -0.026, -0.019, -0.012 1/s), but with C(nu) as above the
sway-yaw motion is unstable above u ~ 0.15 m/s (Munk moment (m22 - m11) u v and m11 u r against the small linear
damping; +0.10 1/s at 0.8 m/s, +0.34 1/s at 2.3 m/s): open loop, a surge run with a small yaw disturbance settles
into a turn. Heading must be held by the controller.

This module imports only numpy, math and its sibling ``_rk4``. It takes the vessel parameters as an argument (a
``fmus.params.MilliAmpereParams``, from ``load_vessel("milliampere")``) instead of importing ``params``,
so it works both as ``fmus.milliampere`` and as the flat module ``milliampere`` inside the FMU, where pythonfmu
puts ``resources/`` on ``sys.path`` (hence the relative-then-flat import of ``_rk4``).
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
    from fmus.params import MilliAmpereParams

__all__ = [
    "STATE_NAMES",
    "MilliAmpereModel",
    "saturate_thrust",
    "thrust",
    "coriolis",
    "damping",
    "planning_damping",
    "planning_coriolis",
    "planning_nu_dot",
]

STATE_NAMES = ("x", "y", "psi", "u", "v", "r")
"""Plant state components, in order."""

_DAMPING_KEYS = (
    "X_u", "X_uu", "X_uuu",
    "Y_v", "Y_vv", "Y_vvv", "Y_rv", "Y_r", "Y_vr", "Y_rr",
    "N_v", "N_vv", "N_rv", "N_r", "N_vr", "N_rr", "N_rrr",
)


def _damping_coefficients(p: MilliAmpereParams) -> tuple[float, ...]:
    return tuple(float(p.damping[k]) for k in _DAMPING_KEYS)


def _damping_terms(d: tuple[float, ...], u: float, v: float, r: float) -> tuple[float, float, float]:
    """D(nu) nu of the simulation model (3.2.3, Pedersen's structure per FACTS.md)."""
    X_u, X_uu, X_uuu, Y_v, Y_vv, Y_vvv, Y_rv, Y_r, Y_vr, Y_rr, N_v, N_vv, N_rv, N_r, N_vr, N_rr, N_rrr = d
    au, av, ar = abs(u), abs(v), abs(r)
    d11 = -X_u - X_uu * au - X_uuu * u * u
    d22 = -Y_v - Y_vv * av - Y_rv * ar - Y_vvv * v * v
    d23 = -Y_r - Y_vr * av - Y_rr * ar
    d32 = -N_v - N_vv * av - N_rv * ar
    d33 = -N_r - N_vr * av - N_rr * ar - N_rrr * r * r
    return d11 * u, d22 * v + d23 * r, d32 * v + d33 * r


def _coriolis_terms(m11: float, m22: float, m23: float, u: float, v: float, r: float) -> tuple[float, float, float]:
    """C(nu) nu of the simulation model (3.2.2): c13 = -m22 v - m23 r, c23 = m11 u, c31 = -c13, c32 = -c23."""
    c13 = -m22 * v - m23 * r
    c23 = m11 * u
    return c13 * r, c23 * r, -c13 * u - c23 * v


def _saturated_tau(f_max: float, x1: float, x2: float, f: Sequence[float]) -> tuple[float, float, float]:
    """tau = B sat(f) (3.2.10) with each thruster's force vector scaled to magnitude <= f_max."""
    fx1, fy1, fx2, fy2 = f
    n1 = math.hypot(fx1, fy1)
    if n1 > f_max:
        fx1, fy1 = fx1 * (f_max / n1), fy1 * (f_max / n1)
    n2 = math.hypot(fx2, fy2)
    if n2 > f_max:
        fx2, fy2 = fx2 * (f_max / n2), fy2 * (f_max / n2)
    return fx1 + fx2, fy1 + fy2, x1 * fy1 + x2 * fy2


def saturate_thrust(p: MilliAmpereParams, f: Sequence[float]) -> np.ndarray:
    """The command ``f = [fx1, fy1, fx2, fy2]`` (N) with each thruster's force vector scaled to |f_j| <= f_max."""
    out = np.array(f, dtype=float).reshape(2, 2)
    norms = np.hypot(out[:, 0], out[:, 1])
    over = norms > p.f_max
    out[over] *= (p.f_max / norms[over])[:, None]
    return out.reshape(4)


def thrust(p: MilliAmpereParams, f: Sequence[float]) -> np.ndarray:
    """Generalized force tau = [X, Y, N] (N, N, N m) of the saturated command (eq. 3.2.9-3.2.10)."""
    x1, x2 = (float(x) for x in p.thruster_x)
    return np.array(_saturated_tau(float(p.f_max), x1, x2, [float(c) for c in f]))


def coriolis(p: MilliAmpereParams, nu: Sequence[float]) -> np.ndarray:
    """C(nu) nu of the simulation model (eq. 3.2.2), shape (3,)."""
    u, v, r = (float(c) for c in nu)
    return np.array(_coriolis_terms(p.m11, p.m22, p.m23, u, v, r))


def damping(p: MilliAmpereParams, nu: Sequence[float]) -> np.ndarray:
    """D(nu) nu of the simulation model (eq. 3.2.3), shape (3,)."""
    u, v, r = (float(c) for c in nu)
    return np.array(_damping_terms(_damping_coefficients(p), u, v, r))


def _components(nu) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    nu = np.asarray(nu, dtype=float)
    if nu.shape[:1] != (3,):
        raise ValueError(f"nu must have shape (3,) or (3, n), got {nu.shape}")
    return nu[0], nu[1], nu[2]


def planning_damping(p: MilliAmpereParams, nu) -> np.ndarray:
    """D_p(nu) nu of the planning model (eq. 3.2.8, Table A.0.1), for nu of shape (3,) or (3, n).

    The planning model has no current; pass the velocity relative to the water to include one.

    d11p = -X_u - X_|u|u |u| - X_uuu u^2, d22p = -Y_v - Y_|v|v |v| - Y_vvv v^2, d33p = -N_r - N_|r|r |r|.
    """
    u, v, r = _components(nu)
    d = p.damping
    return np.stack(
        [
            (-d["X_u"] - d["X_uu"] * np.abs(u) - d["X_uuu"] * u * u) * u,
            (-d["Y_v"] - d["Y_vv"] * np.abs(v) - d["Y_vvv"] * v * v) * v,
            (-d["N_r"] - d["N_rr"] * np.abs(r)) * r,
        ]
    )


def planning_coriolis(p: MilliAmpereParams, nu) -> np.ndarray:
    """C_p(nu) nu of the planning model (eq. 3.2.7), for nu of shape (3,) or (3, n)."""
    u, v, r = _components(nu)
    return np.stack([-p.m22 * v * r, p.m11 * u * r, (p.m22 - p.m11) * u * v])


def planning_nu_dot(p: MilliAmpereParams, nu, tau) -> np.ndarray:
    """nu_dot = (S M_p)^-1 (tau - C_p(nu) nu - D_p(nu) nu) of the planning model (eq. 3.2.4-3.2.8).

    ``nu`` and ``tau`` have shape (3,) or (3, n); tau in N, N, N m.
    """
    rhs = np.asarray(tau, dtype=float) - planning_coriolis(p, nu) - planning_damping(p, nu)
    inertia = np.asarray(p.S, dtype=float) * np.array([p.m11, p.m22, p.m33])
    return rhs / inertia.reshape((3,) + (1,) * (rhs.ndim - 1))


class MilliAmpereModel:
    """The simulation model with an ocean current, integrated by fixed-step RK4.

    Args:
        p: vessel parameters (``load_vessel("milliampere")``).
        current_speed: current speed Vc (m/s), >= 0.
        current_direction: NED direction beta_c the current flows towards (rad, 0 = north, pi/2 = east).
    """

    __slots__ = ("p", "current_speed", "current_direction", "_rhs", "_rhs_ned", "_tau_args")

    def __init__(self, p: MilliAmpereParams, current_speed: float = 0.0, current_direction: float = 0.0):
        current_speed, current_direction = check_current(current_speed, current_direction)
        self.p = p
        self.current_speed = current_speed
        self.current_direction = current_direction
        self._tau_args = (float(p.f_max), float(p.thruster_x[0]), float(p.thruster_x[1]))
        self._rhs = _make_rhs(p, current_speed * math.cos(current_direction),
                              current_speed * math.sin(current_direction))
        self._rhs_ned = _ned_force(self._rhs)

    def derivative(self, state: Sequence[float], cmd: Sequence[float],
                   tau_ext: Sequence[float] | None = None) -> np.ndarray:
        """d/dt [x, y, psi, u, v, r] for the command ``cmd = [fx1, fy1, fx2, fy2]`` (N) and the external
        body-frame force ``tau_ext = [X_ext, Y_ext, N_ext]`` (N, N, N m; None: none)."""
        _, _, psi, u, v, r = (float(s) for s in state)
        tau = add_external(_saturated_tau(*self._tau_args, [float(c) for c in cmd]), external_tau(tau_ext))
        return np.array(self._rhs(psi, u, v, r, *tau))

    def advance(self, state: Sequence[float], cmd: Sequence[float], t_span: float, h_int: float = 0.01,
                tau_ext: Sequence[float] | None = None) -> np.ndarray:
        """Integrate ``state`` over ``t_span`` seconds with ``cmd`` held constant (zero-order hold).

        Classical RK4 with step ``h_int`` (s); the last substep is shortened so the result is the state at
        exactly ``t_span``. ``tau_ext = [X_ext, Y_ext, N_ext]`` (N, N, N m), held constant too, is added to the
        saturated thrust (a zero or None external force leaves the result bit-identical to none). Returns the
        new state ``[x, y, psi, u, v, r]``.
        """
        n, h_last = substeps(t_span, h_int)
        state = finite_floats(state, 6, "state")
        tau = add_external(_saturated_tau(*self._tau_args, finite_floats(cmd, 4, "cmd")), external_tau(tau_ext))
        return _rk4(self._rhs, state, tau, n, h_int, h_last)

    def advance_tau(self, state: Sequence[float], tau: Sequence[float], t_span: float,
                    h_int: float = 0.01) -> np.ndarray:
        """Like ``advance``, driven directly by the body-frame tau = [X, Y, N] (N, N, N m), held constant.

        No thruster saturation: tau enters 2.2.2 as given.
        """
        n, h_last = substeps(t_span, h_int)
        state = finite_floats(state, 6, "state")
        return _rk4(self._rhs, state, finite_floats(tau, 3, "tau"), n, h_int, h_last)

    def advance_tau_ned(self, state: Sequence[float], tau_ned: Sequence[float], t_span: float,
                        h_int: float = 0.01) -> np.ndarray:
        """Like ``advance_tau`` with the force given in the NED frame: ``tau_ned = [F_north, F_east, N]``
        (N, N, N m), held constant in NED.

        The force is rotated into the body frame with the heading of each RK4 stage,
        [X, Y] = R(psi)^T [F_north, F_east] (Fossen 2011, 2.2.3), so a turning vessel feels it turn.
        """
        n, h_last = substeps(t_span, h_int)
        state = finite_floats(state, 6, "state")
        return _rk4(self._rhs_ned, state, finite_floats(tau_ned, 3, "tau_ned"), n, h_int, h_last)


def _rk4(rhs, state: list[float], tau: Sequence[float], n: int, h_int: float, h_last: float) -> np.ndarray:
    """Classical RK4 of ``rhs(psi, u, v, r, *tau)`` from ``state`` (six floats): ``n`` substeps of ``h_int``,
    the last one ``h_last``. x and y do not enter the right-hand side, so they are only accumulated."""
    x, y, psi, u, v, r = state
    X, Y, N = tau
    for i in range(n):
        h = h_int if i < n - 1 else h_last
        h2 = 0.5 * h
        k1 = rhs(psi, u, v, r, X, Y, N)
        k2 = rhs(psi + h2 * k1[2], u + h2 * k1[3], v + h2 * k1[4], r + h2 * k1[5], X, Y, N)
        k3 = rhs(psi + h2 * k2[2], u + h2 * k2[3], v + h2 * k2[4], r + h2 * k2[5], X, Y, N)
        k4 = rhs(psi + h * k3[2], u + h * k3[3], v + h * k3[4], r + h * k3[5], X, Y, N)
        h6 = h / 6.0
        x += h6 * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0])
        y += h6 * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1])
        psi += h6 * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2])
        u += h6 * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3])
        v += h6 * (k1[4] + 2.0 * (k2[4] + k3[4]) + k4[4])
        r += h6 * (k1[5] + 2.0 * (k2[5] + k3[5]) + k4[5])
    return np.array((x, y, psi, u, v, r))


def _ned_force(rhs):
    """``rhs`` taking the force in the NED frame: [X, Y] = R(psi)^T [F_north, F_east] at the stage's heading."""
    cos, sin = math.cos, math.sin

    def rhs_ned(psi, u, v, r, Fn, Fe, N):
        c, s = cos(psi), sin(psi)
        return rhs(psi, u, v, r, c * Fn + s * Fe, c * Fe - s * Fn, N)

    return rhs_ned


def _make_rhs(p: MilliAmpereParams, vc_north: float, vc_east: float):
    """The state derivative as a closure over the constants, for the RK4 hot loop."""
    m11, m22, m23, m32, m33 = (float(m) for m in (p.m11, p.m22, p.m23, p.m32, p.m33))
    det = m22 * m33 - m23 * m32
    i22, i23, i32, i33 = m33 / det, -m23 / det, -m32 / det, m22 / det
    d = _damping_coefficients(p)
    cos, sin = math.cos, math.sin

    def rhs(psi, u, v, r, X, Y, N):
        c, s = cos(psi), sin(psi)
        ur = u - (c * vc_north + s * vc_east)
        vr = v - (c * vc_east - s * vc_north)
        cx, cy, cn = _coriolis_terms(m11, m22, m23, ur, vr, r)
        dx, dy, dn = _damping_terms(d, ur, vr, r)
        a2, a3 = Y - cy - dy, N - cn - dn
        return (c * u - s * v, s * u + c * v, r,
                (X - cx - dx) / m11, i22 * a2 + i23 * a3, i32 * a2 + i33 * a3)

    return rhs

