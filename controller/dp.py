"""Trajectory-tracking DP controller of Bitar et al. (2020), thesis 2.3.3-2.3.5, in discrete time.

Notation (Fossen 2011): eta = [x, y, psi] (m, m, rad; NED), nu = [u, v, r] (m/s, m/s, rad/s; body frame),
tau = [X, Y, N] (N, N, N m; body frame), R(psi) the rotation of eq. 2.2.3.

Control law, evaluated once per sample (fixed sample time dt):

    tau       = tau_ff + tau_PID                                             (2.3.3)
    tau_ff    = M nu_dot_d + C(nu_d) nu_d + D(nu_d) nu_d                     (2.3.4, with Coriolis)
    tau_PID   = -Kp R^T(psi) eta_tilde - Kd R^T(psi) (eta_dot - eta_dot_d) - Ki R^T(psi) z          (2.3.5)
    eta_tilde = eta - eta_d, heading error wrapped to (-pi, pi]              (2.3.1)
    z         = integral of eta_tilde (NED; m s, m s, rad s), forward Euler with anti-windup (below)

* Feed-forward: from the reference, with the controller's ``ControlModel``: for the milliAmpere the planning
  model of eq. 3.2.4-3.2.8 (M = S M_p, C_p, D_p; ``fmus.milliampere``), for the Northern Clipper its linear
  M and D (eq. 3.2.11, no Coriolis). If the reference carries the plan's own body force (``Reference.tau_ff``)
  that is used instead: it is the same model evaluated by the planner on its own grid.
* Frame of the gains: eq. 2.3.3 applies R^T(psi) to a PID on NED errors. With diagonal gains that are equal in
  x and y (the milliAmpere) that is identical to the body-frame form above; with unequal surge and sway gains
  (the Clipper, M11 != M22) the body-frame form keeps each gain on the DOF it was placed for, so the placement
  below holds at every heading. eta_dot = R(psi) nu is computed from the measured nu.
* Gains (``default_gains``), pole placement per DOF on the linearisation M_ii e'' + (D_ii + Kd_i) e' + Kp_i e
  around rest, from the vessel's control defaults (omega_i rad/s, zeta_i, integral_ratio):
      Kp_i = M_ii omega_i^2,  Kd_i = max(0, 2 zeta_i omega_i M_ii - D_ii),  Ki_i = Kp_i omega_i integral_ratio,
  with M and D(0) (the Jacobian of D(nu) nu at rest) of the control model. The damping is subtracted because
  the plant supplies it: it is negligible for the milliAmpere (D_11 / (2 omega M_11) ~ 1 %) but 72 % of the
  yaw derivative action for the Clipper. The integral pole sits near -integral_ratio * omega_i, well inside
  the PD bandwidth. ``DPGains`` overrides any of this.

Anti-windup (four mechanisms; all thresholds are ``DPGains`` fields):
1. Clamp: the integral action is limited to ``integral_limit`` (N, N, N m; default 10 % of the allocator's
   per-DOF capacity ``tau_max``): the horizontal part of z is clamped in norm to
   min(limit_X / Ki_X, limit_Y / Ki_Y), so the clamp does not depend on the heading, the yaw part to
   limit_N / Ki_N.
2. Conditional integration on saturation: if the allocation saturated, a DOF is not integrated when
   integrating would push further in the direction in which the thrust already falls short, i.e. when
   -eta_tilde_i and the shortfall (R(psi) (tau - tau_achieved))_i have the same sign (NED components for x, y;
   yaw as is).
3. Integration band: the horizontal integral integrates only while |(x - x_d, y - y_d)| < ``band_distance``,
   the yaw integral only while |psi - psi_d| < ``band_heading``; by default the error at which the P action
   equals the integral limit (milliAmpere ~0.25 m / 3.3 deg, Clipper ~1.2 m / 6.4 deg). Far from the
   reference the PD part does the work; integrating the large error of an approach would only store an
   overshoot that then decays with the slow integral pole (~1 / (integral_ratio omega): 40 s for the
   milliAmpere, 170 s for the Clipper). A steady force bias below the integral limit leaves a PD offset
   bias / Kp inside the band, so it is integrated out; a larger bias is beyond the clamp anyway.
4. Reference jumps: a new plan that does not continue the previous reference (eta_d moves by more than
   ``reset_distance`` m or ``reset_heading`` rad beyond what eta_dot_d predicts over one sample) resets z to
   zero. The integral was accumulated against the old reference; kept, it would kick the vessel off the new
   one. Small jumps (a replan from the vessel's own state while tracking well) keep z, so the estimate of a
   steady disturbance survives routine replanning.

The controller is a deterministic discrete-time object (no clock, no randomness). Its whole state (integral,
previous reference, allocator memory) is plain data via ``state()`` / ``set_state()``, for fault injection.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from controller.allocation import Allocator, AllocationSettings, make_allocator
from controller._checks import floats3, vec3
from controller.errors import ControllerError
from controller.reference import Reference, _wrap, rotation

__all__ = [
    "ControlModel",
    "control_model",
    "DPGains",
    "default_gains",
    "ControlOutput",
    "DPController",
    "INTEGRAL_FRACTION",
]


# -- the controller's model of the vessel --------------------------------------------------------------------

def _zero(nu: np.ndarray) -> np.ndarray:
    return np.zeros(3)


@dataclass(frozen=True, eq=False)
class ControlModel:
    """The vessel model the controller uses for feed-forward (eq. 2.3.4) and gains."""

    inertia: np.ndarray
    """M (kg, kg m, kg m^2), shape (3, 3)."""
    damping: Callable[[np.ndarray], np.ndarray]
    """nu -> D(nu) nu (N, N, N m), shape (3,)."""
    coriolis: Callable[[np.ndarray], np.ndarray] = _zero
    """nu -> C(nu) nu (N, N, N m), shape (3,)."""
    name: str = ""

    def __post_init__(self):
        m = np.array(self.inertia, dtype=float)
        if m.shape != (3, 3) or not np.all(np.isfinite(m)) or np.any(np.diag(m) <= 0.0):
            raise ControllerError(f"ControlModel.inertia must be a finite 3x3 matrix with positive diagonal, got {m}")
        m.setflags(write=False)
        object.__setattr__(self, "inertia", m)

    def feedforward(self, nu, nu_dot) -> np.ndarray:
        """tau_ff = M nu_dot + C(nu) nu + D(nu) nu (N, N, N m), eq. 2.3.4."""
        nu = np.asarray(nu, dtype=float)
        return (self.inertia @ np.asarray(nu_dot, dtype=float)
                + np.asarray(self.coriolis(nu), dtype=float) + np.asarray(self.damping(nu), dtype=float))

    def linear_damping(self) -> np.ndarray:
        """D(0): the Jacobian of D(nu) nu at rest (central differences), shape (3, 3)."""
        h = 1e-6
        out = np.empty((3, 3))
        for j in range(3):
            e = np.zeros(3)
            e[j] = h
            out[:, j] = (np.asarray(self.damping(e), dtype=float) - np.asarray(self.damping(-e), dtype=float)) / (2 * h)
        return out


def control_model(params) -> ControlModel:
    """The controller's model for the vessel of ``params``.

    milliAmpere: the planning model (eq. 3.2.4-3.2.8), M = S M_p, from ``fmus.milliampere``.
    Northern Clipper: M nu_dot + D nu = tau (eq. 3.2.11) with the two-sided scaled M and D, no Coriolis.
    """
    name = getattr(params, "name", None)
    if name == "milliampere":
        from fmus import milliampere as ma  # only the milliAmpere needs its planning model

        return ControlModel(
            inertia=np.asarray(params.M_planning, dtype=float),
            damping=lambda nu: ma.planning_damping(params, nu),
            coriolis=lambda nu: ma.planning_coriolis(params, nu),
            name="milliampere planning model (S M_p, C_p, D_p)",
        )
    if name == "northern_clipper":
        d = np.asarray(params.D, dtype=float)
        return ControlModel(
            inertia=np.asarray(params.M, dtype=float),
            damping=lambda nu: d @ np.asarray(nu, dtype=float),
            name="northern_clipper linear model (M, D)",
        )
    raise ControllerError(f"no control model for vessel {name!r}; known: milliampere, northern_clipper "
                          f"(or pass model=ControlModel(...))")


# -- gains ---------------------------------------------------------------------------------------------------

def _triple(name: str, value, nonneg: bool = True) -> tuple[float, float, float]:
    try:
        t = tuple(float(v) for v in np.broadcast_to(np.asarray(value, dtype=float), (3,)))
    except (TypeError, ValueError) as exc:
        raise ControllerError(f"DPGains.{name} must be a number or 3 numbers, got {value!r}") from exc
    if not all(math.isfinite(v) and (v >= 0.0 or not nonneg) for v in t):
        raise ControllerError(f"DPGains.{name} must be finite and >= 0, got {value!r}")
    return t


@dataclass(frozen=True)
class DPGains:
    """Tuning of the DP controller, per DOF [surge/x, sway/y, yaw] (see the module docstring)."""

    kp: tuple[float, float, float]
    """Proportional gain (N/m, N/m, N m/rad)."""
    kd: tuple[float, float, float]
    """Derivative gain (N s/m, N s/m, N m s/rad)."""
    ki: tuple[float, float, float]
    """Integral gain (N/(m s), N/(m s), N m/(rad s))."""
    integral_limit: tuple[float, float, float]
    """Largest integral action |Ki z| (N, N, N m)."""
    reset_distance: float = 1.0
    """Reference jump (m) beyond which the integral is reset."""
    reset_heading: float = math.radians(15.0)
    """Reference heading jump (rad) beyond which the integral is reset."""
    band_distance: float | None = None
    """The horizontal integral integrates only while the position error is below this (m); None:
    min(integral_limit_i / kp_i) over x and y, where the P action equals the integral's authority."""
    band_heading: float | None = None
    """The yaw integral integrates only while the heading error is below this (rad); None:
    integral_limit_N / kp_N."""

    def __post_init__(self):
        for name in ("kp", "kd", "ki", "integral_limit"):
            object.__setattr__(self, name, _triple(name, getattr(self, name)))
        kp, lim = self.kp, self.integral_limit
        if self.band_distance is None:
            object.__setattr__(self, "band_distance", min(
                lim[i] / kp[i] if kp[i] > 0.0 else math.inf for i in (0, 1)))
        if self.band_heading is None:
            object.__setattr__(self, "band_heading", lim[2] / kp[2] if kp[2] > 0.0 else math.inf)
        for name in ("reset_distance", "reset_heading", "band_distance", "band_heading"):
            v = float(getattr(self, name))
            if not v > 0.0:
                raise ControllerError(f"DPGains.{name} must be > 0, got {v!r}")
            object.__setattr__(self, name, v)

    @classmethod
    def from_poles(cls, inertia, linear_damping, omega, zeta, integral_ratio, integral_limit,
                   **kwargs) -> DPGains:
        """Per-DOF pole placement (module docstring): omega (rad/s), zeta (-), integral_ratio (-)."""
        m = np.diag(np.asarray(inertia, dtype=float))
        d = np.diag(np.asarray(linear_damping, dtype=float))
        w = np.broadcast_to(np.asarray(omega, dtype=float), (3,))
        z = np.broadcast_to(np.asarray(zeta, dtype=float), (3,))
        ratio = float(integral_ratio)
        if np.any(w <= 0.0) or np.any(z <= 0.0) or ratio < 0.0:
            raise ControllerError(f"pole placement needs omega > 0, zeta > 0, integral_ratio >= 0; got "
                                  f"omega={omega!r}, zeta={zeta!r}, integral_ratio={integral_ratio!r}")
        kp = m * w**2
        return cls(kp=kp, kd=np.maximum(2.0 * z * w * m - d, 0.0), ki=kp * w * ratio,
                   integral_limit=integral_limit, **kwargs)


INTEGRAL_FRACTION = 0.1
"""Default integral limit as a share of the allocator's per-DOF capacity tau_max."""


def default_gains(params, model: ControlModel | None = None, allocator: Allocator | None = None) -> DPGains:
    """Gains from the vessel's control defaults (``params.control``: omega, zeta, integral_ratio).

    Integral limit: ``INTEGRAL_FRACTION`` of ``allocator.tau_max``; reset distance 20 % of the hull length.
    """
    model = model or control_model(params)
    allocator = allocator or make_allocator(params)
    c = params.control
    try:
        omega, zeta, ratio = c["omega"], c["zeta"], c["integral_ratio"]
    except KeyError as exc:
        raise ControllerError(f"vessel {params.name!r}: [control] needs omega, zeta and integral_ratio; "
                              f"missing {exc.args[0]!r} in fmus/data/{params.name}.toml") from exc
    hull = np.asarray(params.hull, dtype=float)
    length = float(hull[:, 0].max() - hull[:, 0].min())
    return DPGains.from_poles(model.inertia, model.linear_damping(), omega, zeta, ratio,
                              integral_limit=INTEGRAL_FRACTION * np.asarray(allocator.tau_max),
                              reset_distance=0.2 * length)


# -- output --------------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class ControlOutput:
    """What one controller step produces."""

    tau_desired: np.ndarray
    """Body force the control law asks for, tau_ff + tau_PID (N, N, N m), shape (3,)."""
    tau_achieved: np.ndarray
    """Body force of the allocated (saturated) commands (N, N, N m), shape (3,)."""
    commands: dict[str, float]
    """Thruster commands by the plant's input names, in the plant's order (N, rad)."""
    eta_error: np.ndarray
    """eta - eta_d (m, m, rad), heading wrapped to (-pi, pi], shape (3,)."""
    saturated: bool
    """True if the allocation could not produce tau_desired."""
    tau_ff: np.ndarray = field(default_factory=lambda: np.zeros(3))
    """The feed-forward part (N, N, N m)."""
    integral: np.ndarray = field(default_factory=lambda: np.zeros(3))
    """Integral state z after this step (m s, m s, rad s; NED)."""
    reference_jump: bool = False
    """True if this step detected a reference jump and reset the integral."""


# -- controller ----------------------------------------------------------------------------------------------



def _vec(name: str, value) -> np.ndarray:
    return vec3(value, f"DPController: {name} must be 3 finite numbers")


def _floats(name: str, value) -> list[float]:
    return floats3(value, f"DPController: {name} must be 3 finite numbers")


class DPController:
    """Discrete-time trajectory-tracking DP controller (module docstring).

    Args:
        params: vessel parameters (``fmus.params.load_vessel``).
        gains: tuning; default ``default_gains(params, model, allocator)``.
        dt: fixed sample time (s); ``step`` is called once per sample.
        model: the controller's vessel model; default ``control_model(params)``.
        allocator: thrust allocation; default ``make_allocator(params, dt, allocation)``.
        allocation: allocation tuning for the default allocator.

    ``step`` works on Python floats (numpy's per-call overhead on 3-vectors is most of the cost otherwise), in
    the same order of operations as the vector form in the module docstring, so the results are those of
    that form bit for bit; only products with R(psi) itself are left to numpy (its matrix-vector product
    rounds differently from a plain sum). The model's feed-forward of a ``Reference`` is evaluated once and
    reused while the same (immutable) Reference object is passed again, as ``PoseReference.at`` does.
    """

    def __init__(self, params, gains: DPGains | None = None, dt: float = 0.1, *,
                 model: ControlModel | None = None, allocator: Allocator | None = None,
                 allocation: AllocationSettings | None = None):
        dt = float(dt)
        if not (math.isfinite(dt) and dt > 0.0):
            raise ControllerError(f"DPController: dt must be a finite sample time > 0 s, got {dt!r}")
        self.params = params
        self.dt = dt
        self.model = model or control_model(params)
        self.allocator = allocator or make_allocator(params, dt, allocation)
        self.gains = gains or default_gains(params, self.model, self.allocator)
        g = self.gains
        self._kp, self._kd, self._ki = np.array(g.kp), np.array(g.kd), np.array(g.ki)
        self._gains_f = tuple(tuple(float(v) for v in a) for a in (self._kp, self._kd, self._ki))
        lim = np.array(g.integral_limit)
        with np.errstate(divide="ignore"):
            zmax = np.where(self._ki > 0.0, lim / np.where(self._ki > 0.0, self._ki, 1.0), 0.0)
        self._z_radius = float(min(zmax[0], zmax[1]))
        self._z_yaw = float(zmax[2])
        self._ff_key: tuple | None = None  # (Reference, model) of the cached feed-forward
        self._ff: np.ndarray | None = None
        self.reset()

    # -- state ---------------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Zero the integral, forget the previous reference, reset the allocator."""
        self._z = [0.0, 0.0, 0.0]
        self._prev_eta_d: list[float] | None = None
        self._prev_eta_dot_d: list[float] | None = None
        self.allocator.reset()

    def state(self) -> dict:
        """The controller's internal state as plain data (lists of floats, None)."""
        return {
            "integral": list(self._z),
            "prev_eta_d": None if self._prev_eta_d is None else list(self._prev_eta_d),
            "prev_eta_dot_d": None if self._prev_eta_dot_d is None else list(self._prev_eta_dot_d),
            "allocator": self.allocator.state(),
        }

    def set_state(self, state: dict) -> None:
        """Restore a state from ``state()``; missing keys keep their current value."""
        if not isinstance(state, dict):
            raise ControllerError(f"DPController.set_state needs a dict from state(), got {type(state).__name__}")
        unknown = set(state) - {"integral", "prev_eta_d", "prev_eta_dot_d", "allocator"}
        if unknown:
            raise ControllerError(f"DPController.set_state: unknown keys {sorted(unknown)}; "
                                  f"allowed: integral, prev_eta_d, prev_eta_dot_d, allocator")
        z = _vec("integral", state["integral"]).tolist() if "integral" in state else self._z
        prev = {}
        for key in ("prev_eta_d", "prev_eta_dot_d"):
            current = getattr(self, "_" + key)
            value = state.get(key, current)
            prev[key] = None if value is None else _vec(key, value).tolist()
        if (prev["prev_eta_d"] is None) != (prev["prev_eta_dot_d"] is None):
            raise ControllerError("DPController.set_state: prev_eta_d and prev_eta_dot_d must both be set or None")
        if "allocator" in state:
            self.allocator.set_state(state["allocator"])
        self._z = list(z)
        self._prev_eta_d, self._prev_eta_dot_d = prev["prev_eta_d"], prev["prev_eta_dot_d"]

    @property
    def integral(self) -> np.ndarray:
        """Integral state z (m s, m s, rad s; NED)."""
        return np.array(self._z)

    # -- control -------------------------------------------------------------------------------------------
    def _reference_jumped(self, eta_d: list[float], eta_dot_d: list[float]) -> bool:
        if self._prev_eta_d is None:
            return False
        h = 0.5 * self.dt
        (p0, p1, p2), (q0, q1, q2) = self._prev_eta_d, self._prev_eta_dot_d
        d_pos = math.hypot(eta_d[0] - (p0 + h * (q0 + eta_dot_d[0])), eta_d[1] - (p1 + h * (q1 + eta_dot_d[1])))
        d_psi = abs(_wrap(eta_d[2] - (p2 + h * (q2 + eta_dot_d[2]))))
        return d_pos > self.gains.reset_distance or d_psi > self.gains.reset_heading

    def _feedforward(self, ref: Reference) -> np.ndarray:
        """tau_ff (a new array): the plan's force if the reference has one, else the model's (eq. 2.3.4)."""
        if ref.tau_ff is not None:
            return ref.tau_ff.copy()
        if self._ff_key is None or self._ff_key[0] is not ref or self._ff_key[1] is not self.model:
            self._ff = np.asarray(self.model.feedforward(ref.nu_d, ref.nu_dot_d), dtype=float)
            self._ff_key = (ref, self.model)
        return self._ff.copy()

    def step(self, eta, nu, ref: Reference) -> ControlOutput:
        """One sample: measured pose ``eta`` (m, m, rad), body velocity ``nu``, reference ``ref``."""
        x, y, psi = _floats("eta", eta)
        nu = _vec("nu", nu)
        if not isinstance(ref, Reference):
            raise ControllerError(f"DPController.step: ref must be a controller.reference.Reference, "
                                  f"got {type(ref).__name__} (use source.at(t))")
        eta_d = ref.eta_d.tolist()
        eta_dot_d = ref.eta_dot_d.tolist()
        jump = self._reference_jumped(eta_d, eta_dot_d)
        if jump:
            self._z = [0.0, 0.0, 0.0]

        R = rotation(psi)
        c, s = math.cos(psi), math.sin(psi)  # R's entries
        e0, e1, e2 = x - eta_d[0], y - eta_d[1], _wrap(psi - eta_d[2])
        w0, w1, w2 = R.dot(nu).tolist()  # R @ nu (.dot: the same product, less call overhead)
        d0, d1, d2 = w0 - eta_dot_d[0], w1 - eta_dot_d[1], w2 - eta_dot_d[2]  # eta_dot - eta_dot_d
        z0, z1, z2 = self._z
        (kp0, kp1, kp2), (kd0, kd1, kd2), (ki0, ki1, ki2) = self._gains_f
        # -Kp R^T e - Kd R^T e_dot - Ki R^T z; each R^T v as numpy's product with R.T computes it (from 0.0)
        tau_pid = [
            -kp0 * (0.0 + c * e0 + s * e1 + 0.0 * e2) - kd0 * (0.0 + c * d0 + s * d1 + 0.0 * d2)
            - ki0 * (0.0 + c * z0 + s * z1 + 0.0 * z2),
            -kp1 * (0.0 + -s * e0 + c * e1 + 0.0 * e2) - kd1 * (0.0 + -s * d0 + c * d1 + 0.0 * d2)
            - ki1 * (0.0 + -s * z0 + c * z1 + 0.0 * z2),
            -kp2 * (0.0 + 0.0 * e0 + 0.0 * e1 + 1.0 * e2) - kd2 * (0.0 + 0.0 * d0 + 0.0 * d1 + 1.0 * d2)
            - ki2 * (0.0 + 0.0 * z0 + 0.0 * z1 + 1.0 * z2),
        ]
        tau_ff = self._feedforward(ref)
        if tau_ff.shape == (3,):
            f0, f1, f2 = tau_ff.tolist()
            tau = np.array([f0 + tau_pid[0], f1 + tau_pid[1], f2 + tau_pid[2]])
        else:  # a model whose feed-forward is not a 3-vector: numpy's broadcasting, as ever
            tau = tau_ff + np.array(tau_pid)

        commands, tau_a, saturated = self.allocator.allocate(tau)
        tau_a = np.asarray(tau_a, dtype=float)

        near = math.hypot(e0, e1) < self.gains.band_distance
        g0, g1, g2 = near, near, abs(e2) < self.gains.band_heading
        if saturated:
            s0, s1, s2 = R.dot(tau - tau_a).tolist()  # the shortfall in NED
            g0, g1, g2 = g0 and -e0 * s0 <= 0.0, g1 and -e1 * s1 <= 0.0, g2 and -e2 * s2 <= 0.0
        dt = self.dt
        z0 = z0 + (e0 if g0 else 0.0) * dt
        z1 = z1 + (e1 if g1 else 0.0) * dt
        z2 = z2 + (e2 if g2 else 0.0) * dt
        # anti-windup clamp: the horizontal part in norm, the yaw part in magnitude
        n = math.hypot(z0, z1)
        if n > self._z_radius:
            q = self._z_radius / n
            z0, z1 = z0 * q, z1 * q
        z2 = min(max(z2, -self._z_yaw), self._z_yaw)
        self._z = [z0, z1, z2]
        self._prev_eta_d = eta_d
        self._prev_eta_dot_d = eta_dot_d
        return ControlOutput(
            tau_desired=tau,
            tau_achieved=tau_a,
            commands=dict(commands),
            eta_error=np.array([e0, e1, e2]),
            saturated=bool(saturated),
            tau_ff=tau_ff,
            integral=np.array(self._z),
            reference_jump=jump,
        )
