"""Velocity estimation for plants that measure the pose only: Fossen's nonlinear passive observer.

Fossen (2011), Handbook of Marine Craft Hydrodynamics and Motion Control, ch. 11.4.1, eq. 11.112-11.116,
without the wave filter (Berth's plants have no first-order wave motion):

    y_tilde  = y - eta_hat                              (heading error wrapped to (-pi, pi])
    eta_hat' = R(psi_y) nu_hat + K1 y_tilde
    nu_hat'  = M^-1 (tau - D nu_hat + R^T(psi_y) b_hat + R^T(psi_y) K2 y_tilde)
    b_hat'   = -T^-1 b_hat + K3 y_tilde

y is the measured pose, tau the body force the last command produced (the allocator's tau_achieved), M and D
the controller's model (``controller.dp.ControlModel``: its inertia and D(0)); b_hat (N, N, N m; NED) collects
what the model leaves out: nonlinear damping, the current, thrust errors. R(psi_y) uses the measured heading,
which makes the error dynamics independent of the rotation (Fossen's passivity argument).

Gains per DOF i from a bandwidth omega_i and damping zeta: with M_ii the diagonal of M, the error dynamics of
one DOF (D neglected, T large) are s^3 + K1 s^2 + (K2/M_ii) s + K3/M_ii; placing them at
(s + omega)(s^2 + 2 zeta omega s + omega^2) gives

    K1 = (2 zeta + 1) omega,   K2 = M_ii (2 zeta + 1) omega^2,   K3 = M_ii omega^3.

The bandwidth must sit well above the DP controller's (the vessel files use 4-5x: milliAmpere 1.0 rad/s
against 0.25-0.35, Clipper 0.3 against 0.06). The observer is integrated with fixed RK4 substeps between
samples, the measurement and tau held, so it is deterministic and stable for omega * dt up to ~1.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._checks import floats3

__all__ = ["ObserverGains", "PassiveObserver", "observer_gains"]


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class ObserverGains:
    """Gains of the passive observer (module docstring)."""

    k1: tuple[float, float, float]
    """1/s"""
    k2: tuple[float, float, float]
    """N/m, N/m, N m/rad"""
    k3: tuple[float, float, float]
    """N/(m s), N/(m s), N m/(rad s)"""
    bias_time_s: float = 1000.0
    """Time constant T of the bias model (s)."""


def observer_gains(inertia, omega, zeta: float = 1.0, bias_time_s: float = 1000.0) -> ObserverGains:
    """Pole placement of the observer's error dynamics per DOF at bandwidth ``omega`` (rad/s, 3 values)."""
    m = np.diag(np.asarray(inertia, dtype=float))
    w = np.asarray(floats3(omega, "observer omega must be 3 finite numbers (rad/s)"), dtype=float)
    if np.any(w <= 0) or not (zeta > 0 and bias_time_s > 0):
        raise ValueError("observer: omega, zeta and bias_time_s must be positive")
    k1 = (2 * zeta + 1) * w
    k2 = m * (2 * zeta + 1) * w**2
    k3 = m * w**3
    return ObserverGains(tuple(k1.tolist()), tuple(k2.tolist()), tuple(k3.tolist()), float(bias_time_s))


class PassiveObserver:
    """The nonlinear passive observer of the module docstring, sampled every ``dt`` seconds.

    Args:
        inertia: M, shape (3, 3).
        linear_damping: D, shape (3, 3).
        gains: ``observer_gains(...)``.
        dt: sample time (s).
        substeps: RK4 steps per sample.
    """

    def __init__(self, inertia, linear_damping, gains: ObserverGains, dt: float, substeps: int = 5):
        self.minv = np.linalg.inv(np.asarray(inertia, dtype=float))
        self.d = np.asarray(linear_damping, dtype=float)
        self.g = gains
        self.dt = float(dt)
        self.n = int(substeps)
        self.eta_hat: np.ndarray | None = None
        self.nu_hat = np.zeros(3)
        self.b_hat = np.zeros(3)

    def reset(self, eta, nu=(0.0, 0.0, 0.0)) -> None:
        self.eta_hat = np.asarray(eta, dtype=float).copy()
        self.nu_hat = np.asarray(nu, dtype=float).copy()
        self.b_hat = np.zeros(3)

    def _rhs(self, eta_hat, nu_hat, b_hat, y, c, s, tau):
        g = self.g
        e = y - eta_hat
        e[2] = _wrap(e[2])
        eta_dot = np.array([c * nu_hat[0] - s * nu_hat[1], s * nu_hat[0] + c * nu_hat[1], nu_hat[2]]) + np.multiply(g.k1, e)
        f = np.multiply(g.k2, e) + b_hat  # NED
        f_body = np.array([c * f[0] + s * f[1], -s * f[0] + c * f[1], f[2]])
        nu_dot = self.minv @ (tau - self.d @ nu_hat + f_body)
        b_dot = -b_hat / g.bias_time_s + np.multiply(g.k3, e)
        return eta_dot, nu_dot, b_dot

    def update(self, y, tau) -> tuple[np.ndarray, np.ndarray]:
        """Advance one sample with measured pose ``y`` (m, m, rad) and the body force ``tau`` applied over the
        sample (N, N, N m); returns (eta_hat, nu_hat). The first call initialises at ``y``, at rest."""
        y = np.asarray(y, dtype=float)
        tau = np.asarray(tau, dtype=float)
        if self.eta_hat is None:
            self.reset(y)
            return self.eta_hat.copy(), self.nu_hat.copy()
        y = y.copy()
        # keep the measured heading on the estimate's branch (psi is not wrapped by the plant)
        y[2] = self.eta_hat[2] + _wrap(y[2] - self.eta_hat[2])
        c, s = math.cos(y[2]), math.sin(y[2])
        h = self.dt / self.n
        x, v, b = self.eta_hat, self.nu_hat, self.b_hat
        for _ in range(self.n):
            k1 = self._rhs(x, v, b, y, c, s, tau)
            k2 = self._rhs(x + 0.5 * h * k1[0], v + 0.5 * h * k1[1], b + 0.5 * h * k1[2], y, c, s, tau)
            k3 = self._rhs(x + 0.5 * h * k2[0], v + 0.5 * h * k2[1], b + 0.5 * h * k2[2], y, c, s, tau)
            k4 = self._rhs(x + h * k3[0], v + h * k3[1], b + h * k3[2], y, c, s, tau)
            x = x + h / 6.0 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            v = v + h / 6.0 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
            b = b + h / 6.0 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
        self.eta_hat, self.nu_hat, self.b_hat = x, v, b
        return x.copy(), v.copy()
