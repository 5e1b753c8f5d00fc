"""Reference signals for the DP controller: a fixed pose (station keeping) and a time-stamped trajectory.

A reference source is anything with ``at(t) -> Reference``. ``DPController.step`` takes the ``Reference``
value, so switching to a new plan is just evaluating a new ``TrajectoryReference``.

Notation (Fossen 2011): eta = [x, y, psi] (m, m, rad; NED), nu = [u, v, r] (m/s, m/s, rad/s; body frame),
eta_dot = R(psi) nu (thesis eq. 2.2.1, 2.2.3).

Interpolation of a trajectory at sim time t, with samples t_0 < ... < t_{K-1}:

* eta: linear in x and y; the heading is interpolated along the shortest arc between two samples and returned
  wrapped to (-pi, pi].
* nu: linear.
* nu_dot: the trajectory's own derivative: linear interpolation of the given samples (shape (K, 3)), the given
  value of the interval (shape (K-1, 3), zero-order hold), or, if not given, the finite difference
  (nu_{k+1} - nu_k) / (t_{k+1} - t_k) of the interval, which is the exact derivative of the linear nu.
* tau_ff (optional planned body force): linear for shape (K, 3), zero-order hold per interval for shape
  (K-1, 3) (the planner's piecewise-constant controls).
* Before t_0 and after t_{K-1} the reference holds the end pose (the first, resp. last, sample) with zero
  velocity and acceleration and no planned force: the vessel holds position if the plan runs out.
  At t = t_0 and t = t_{K-1} exactly, the sample itself is returned.
"""
from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from controller._checks import vec3
from controller.errors import ControllerError

__all__ = [
    "Reference",
    "ReferenceSource",
    "PoseReference",
    "TrajectoryReference",
    "wrap_angle",
    "rotation",
]


def wrap_angle(a):
    """Wrap an angle (rad, scalar or array) to (-pi, pi]."""
    return math.pi - np.mod(math.pi - np.asarray(a, dtype=float), 2.0 * math.pi)


_TWO_PI = 2.0 * math.pi


def _wrap(a: float) -> float:
    """``float(wrap_angle(a))`` for a Python float, bit for bit (float % is numpy's mod), without numpy."""
    return math.pi - (math.pi - a) % _TWO_PI


def rotation(psi: float) -> np.ndarray:
    """Rotation matrix R(psi) from body to NED (thesis eq. 2.2.3), shape (3, 3)."""
    c, s = math.cos(psi), math.sin(psi)
    return np.array((c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)).reshape(3, 3)  # flat: faster than nested lists




def _vec3(name: str, value, wrap: bool = False) -> np.ndarray:
    """``value`` as a read-only copy of shape (3,), all finite (else ControllerError); ``wrap``: element 2
    wrapped to (-pi, pi]."""
    a = vec3(value, f"Reference.{name} must be 3 finite numbers")
    z = float(a[2])
    if wrap:
        a[2] = _wrap(z)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Reference:
    """The desired motion at one instant, as ``DPController.step`` takes it."""

    eta_d: np.ndarray
    """Desired pose [x, y, psi] (m, m, rad), NED; psi in (-pi, pi]."""
    nu_d: np.ndarray
    """Desired body velocity [u, v, r] (m/s, m/s, rad/s)."""
    nu_dot_d: np.ndarray
    """Desired body acceleration (m/s^2, m/s^2, rad/s^2)."""
    eta_dot_d: np.ndarray
    """Desired NED velocity R(psi_d) nu_d (m/s, m/s, rad/s)."""
    tau_ff: np.ndarray | None = None
    """Planned body force [X, Y, N] (N, N, N m) to use as feed-forward, or None to compute it from the model."""

    def __post_init__(self):
        for name in ("eta_d", "nu_d", "nu_dot_d", "eta_dot_d"):
            object.__setattr__(self, name, _vec3(name, getattr(self, name), wrap=name == "eta_d"))
        if self.tau_ff is not None:
            object.__setattr__(self, "tau_ff", _vec3("tau_ff", self.tau_ff))

    @classmethod
    def from_body(cls, eta_d, nu_d=(0.0, 0.0, 0.0), nu_dot_d=(0.0, 0.0, 0.0), tau_ff=None) -> Reference:
        """A reference from pose and body velocity; eta_dot_d = R(psi_d) nu_d (eq. 2.2.1)."""
        eta_d = np.asarray(eta_d, dtype=float)
        nu_d = np.asarray(nu_d, dtype=float)
        if eta_d.shape != (3,) or nu_d.shape != (3,):
            raise ControllerError(f"eta_d and nu_d must have shape (3,), got {eta_d.shape} and {nu_d.shape}")
        R = rotation(float(eta_d[2]))
        # R.dot(v) is R @ v for a contiguous v (the same BLAS product), with less call overhead
        return cls(eta_d, nu_d, nu_dot_d, R.dot(nu_d) if nu_d.flags.c_contiguous else R @ nu_d, tau_ff)

    @classmethod
    def hold(cls, eta_d) -> Reference:
        """Hold pose ``eta_d`` with zero velocity and acceleration."""
        return cls.from_body(eta_d)


class ReferenceSource(Protocol):
    """Anything that gives the reference at sim time t (s)."""

    def at(self, t: float) -> Reference: ...


class PoseReference:
    """Station keeping: the fixed pose ``eta`` = [x, y, psi] (m, m, rad) at all times, zero velocity."""

    def __init__(self, eta):
        self._ref = Reference.hold(eta)

    @property
    def eta(self) -> np.ndarray:
        return self._ref.eta_d

    def at(self, t: float) -> Reference:
        return self._ref

    def __repr__(self) -> str:
        return f"PoseReference(eta={self._ref.eta_d.tolist()})"


def _interval_array(name: str, a, k: int) -> np.ndarray | None:
    if a is None:
        return None
    a = np.array(a, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] not in (k, k - 1) or a.shape[0] == 0:
        raise ControllerError(
            f"TrajectoryReference: {name} must have shape ({k}, 3) (per sample) or ({k - 1}, 3) "
            f"(per interval), got {a.shape}"
        )
    if not np.isfinite(a).all():
        raise ControllerError(f"TrajectoryReference: {name} contains NaN or inf")
    a.setflags(write=False)
    return a


class TrajectoryReference:
    """A time-stamped trajectory interpolated at sim time t (see the module docstring for the rules).

    t: sample times (s), shape (K,), strictly increasing, K >= 1 (K = 1 holds that pose at all times).
    eta: poses (m, m, rad), shape (K, 3). nu: body velocities, shape (K, 3).
    nu_dot: optional body accelerations, shape (K, 3) or (K-1, 3).
    tau_ff: optional planned body forces (N, N, N m), shape (K, 3) or (K-1, 3).
    """

    def __init__(self, t, eta, nu, nu_dot=None, tau_ff=None):
        t = np.array(t, dtype=float).reshape(-1)
        k = t.shape[0]
        if k == 0 or not np.all(np.isfinite(t)):
            raise ControllerError("TrajectoryReference: t must hold at least one finite sample time")
        if k > 1 and not np.all(np.diff(t) > 0.0):
            raise ControllerError("TrajectoryReference: t must be strictly increasing")
        eta = np.array(eta, dtype=float)
        nu = np.array(nu, dtype=float)
        for name, a in (("eta", eta), ("nu", nu)):
            if a.shape != (k, 3):
                raise ControllerError(f"TrajectoryReference: {name} must have shape ({k}, 3), got {a.shape}")
            if not np.all(np.isfinite(a)):
                raise ControllerError(f"TrajectoryReference: {name} contains NaN or inf")
        for a in (t, eta, nu):
            a.setflags(write=False)
        self._t, self._eta, self._nu = t, eta, nu
        self._nu_dot = _interval_array("nu_dot", nu_dot, k) if k > 1 else None
        self._tau = _interval_array("tau_ff", tau_ff, k) if k > 1 else None
        self._start = Reference.hold(eta[0])
        self._end = Reference.hold(eta[-1])
        # ``at`` interpolates on Python floats: the same arithmetic as on the arrays, without numpy's
        # per-call overhead on 3-vectors
        self._tl, self._etal, self._nul = t.tolist(), eta.tolist(), nu.tolist()
        self._nu_dotl = None if self._nu_dot is None else self._nu_dot.tolist()
        self._taul = None if self._tau is None else self._tau.tolist()

    @classmethod
    def from_arrays(cls, t, eta, nu, nu_dot=None, tau_ff=None) -> TrajectoryReference:
        """Build from array-likes (copied); same arguments as the constructor."""
        return cls(t, eta, nu, nu_dot=nu_dot, tau_ff=tau_ff)

    @property
    def t(self) -> np.ndarray:
        return self._t

    @property
    def eta(self) -> np.ndarray:
        return self._eta

    @property
    def nu(self) -> np.ndarray:
        return self._nu

    @property
    def t_start(self) -> float:
        return float(self._t[0])

    @property
    def t_end(self) -> float:
        return float(self._t[-1])

    def __len__(self) -> int:
        return self._t.shape[0]

    def __repr__(self) -> str:
        return f"TrajectoryReference(K={len(self)}, t=[{self.t_start}, {self.t_end}])"


    def at(self, t: float) -> Reference:
        """The reference at sim time ``t`` (s)."""
        t = float(t)
        ts = self._tl
        n = len(ts)
        if n == 1 or t < ts[0]:
            return self._start
        if t > ts[-1]:
            return self._end
        k = min(bisect_right(ts, t) - 1, n - 2)  # = np.searchsorted(ts, t, side="right") - 1
        dt = ts[k + 1] - ts[k]
        s = (t - ts[k]) / dt
        r = 1.0 - s
        e0, e1 = self._etal[k], self._etal[k + 1]
        eta = [r * e0[0] + s * e1[0], r * e0[1] + s * e1[1], e0[2] + s * _wrap(e1[2] - e0[2])]
        v0, v1 = self._nul[k], self._nul[k + 1]
        nu = [r * v0[i] + s * v1[i] for i in range(3)]
        if self._nu_dotl is None:
            nu_dot = [(v1[i] - v0[i]) / dt for i in range(3)]
        else:
            nu_dot = self._interp(self._nu_dotl, n, k, s)
        tau = None if self._taul is None else self._interp(self._taul, n, k, s)
        return Reference.from_body(eta, nu, nu_dot, tau)

    @staticmethod
    def _interp(a: list, n: int, k: int, s: float) -> list:
        """Row k of ``a`` (per interval), or linear between rows k and k+1 (per sample); lists of floats."""
        if len(a) == n:
            r = 1.0 - s
            a0, a1 = a[k], a[k + 1]
            return [r * a0[i] + s * a1[i] for i in range(3)]
        return a[k]
