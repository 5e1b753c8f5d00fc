"""CasADi planning models for the docking OCP (Odven 2022, section 3.2.2).

Each model gives the OCP builder (``planner.ocp.problem.DockingOCP``) what it needs and nothing else:

- ``nx``, ``nu``: state and control dimensions; ``ode``: ``casadi.Function('ode', [x, u], [xdot])`` on SX;
- ``x_lb``/``x_ub``, ``u_lb``/``u_ub``: variable bounds (eq. 3.2.26c-d) in physical units;
- ``x_scale``/``u_scale``: nominal magnitudes; the NLP works on ``x / x_scale`` so that forces of 1e5 N and
  speeds of 1 m/s are both O(1) for the solver;
- ``control_constraints(u)``: nonlinear constraints on one interval's control (milliAmpere thrust circles);
- ``thrust_matrix(x)``: the thrust configuration (B or T(alpha)) for the rank penalty (eq. 3.2.31);
- ``forces(u)``: the thruster forces f penalised by the objective;
- ``tau(x, u)`` and ``commands(x, u)``: map a solution to body forces and to the plant's command inputs.

Notation (Fossen 2011): eta = [x, y, psi] in NED (m, m, rad), nu = [u, v, r] in the body frame
(m/s, m/s, rad/s), tau = [X, Y, N] (N, N, N m). Vessel parameters come from ``fmus.params`` only.
"""
from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

from fmus.params import MilliAmpereParams, NorthernClipperParams, load_vessel
from ..errors import PlannerConfigError

__all__ = [
    "PlanningModel",
    "MilliAmpereModel",
    "NorthernClipperModel",
    "planning_model",
    "rotation_3dof",
]


def rotation_3dof(psi):
    """R(psi), body to NED for eta_dot = R(psi) nu (Fossen 2011, eq. 2.29); SX or float."""
    c, s = ca.cos(psi), ca.sin(psi)
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


class PlanningModel:
    """Common interface of the CasADi planning models; see the module docstring.

    Subclasses set the attributes in ``__init__`` and implement ``_xdot``, ``_tau``, ``thrust_matrix``,
    ``forces`` and ``commands``. Instances are immutable by convention (the OCP captures them when it builds).
    """

    name: str
    params: object
    nx: int
    nu: int
    state_names: tuple[str, ...]
    control_names: tuple[str, ...]
    command_names: tuple[str, ...]
    hull: np.ndarray
    """Hull vertices in the body frame, shape (n, 2), metres (from ``fmus/data/<vessel>.toml``)."""
    x_lb: np.ndarray
    x_ub: np.ndarray
    u_lb: np.ndarray
    u_ub: np.ndarray
    x_scale: np.ndarray
    u_scale: np.ndarray

    def __init__(self) -> None:
        x = ca.SX.sym("x", self.nx)
        u = ca.SX.sym("u", self.nu)
        self.ode = ca.Function("ode", [x, u], [self._xdot(x, u)], ["x", "u"], ["xdot"])
        self.tau_fn = ca.Function("tau", [x, u], [self._tau(x, u)], ["x", "u"], ["tau"])

    @property
    def ncmd(self) -> int:
        return len(self.command_names)

    def _xdot(self, x, u):
        raise NotImplementedError

    def _tau(self, x, u):
        raise NotImplementedError

    def thrust_matrix(self, x):
        """Thrust configuration matrix (3 x n_f) at state ``x`` (SX)."""
        raise NotImplementedError

    def forces(self, u):
        """Thruster forces f (N) contained in control ``u`` (SX)."""
        raise NotImplementedError

    def control_constraints(self, u) -> tuple[ca.SX, np.ndarray, np.ndarray]:
        """Nonlinear constraints ``lb <= g(u) <= ub`` on one interval's control; empty by default."""
        return ca.SX(0, 1), np.zeros(0), np.zeros(0)

    def tau(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Body forces tau (N, N, N m) on each interval, shape (N, 3), from the boundary states x (N+1, nx)
        and the controls u (N, nu), evaluated at the interval midpoint state (x_k + x_{k+1}) / 2."""
        x, u = np.atleast_2d(np.asarray(x, float)), np.atleast_2d(np.asarray(u, float))
        mid = 0.5 * (x[: len(u)] + x[1 : len(u) + 1])
        return np.array(self.tau_fn.map(len(u))(mid.T, u.T)).T.reshape(len(u), 3)

    def commands(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The plant's command inputs (``command_names``) on each interval, shape (N, ncmd), from the boundary
        states x (N+1, nx) and the controls u (N, nu)."""
        raise NotImplementedError

    def xdot(self, x, u) -> np.ndarray:
        """Evaluate the ODE numerically: x (nx,), u (nu,) -> xdot (nx,)."""
        return np.array(self.ode(np.asarray(x, float), np.asarray(u, float))).ravel()

    def hold_state(self, x0: np.ndarray) -> np.ndarray:
        """The state at rest at the pose of ``x0`` (velocities zero, actuator states kept)."""
        x = np.array(x0, dtype=float)
        x[3:6] = 0.0
        return x

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.params.name!r}, nx={self.nx}, nu={self.nu})"


def _bound_vector(values: Sequence[float] | None, n: int, what: str) -> np.ndarray:
    if values is None:
        return np.full(n, np.inf)
    v = np.asarray(values, dtype=float).ravel()
    if v.shape != (n,) or np.any(v <= 0):
        raise PlannerConfigError(f"{what} must be {n} positive numbers (or None for unbounded), got {values!r}")
    return v


class MilliAmpereModel(PlanningModel):
    """milliAmpere planning model (eq. 3.2.4-3.2.8) with the thrust configuration of eq. 3.2.9-3.2.10.

    State x = [x, y, psi, u, v, r], control u = [fx1, fy1, fx2, fy2] (N, body frame, per thruster),
    tau = B u. Dynamics: eta_dot = R(psi) nu; S M_p nu_dot = tau - C_p(nu) nu - D_p(nu) nu with
    C_p of eq. 3.2.7 (unscaled m11, m22) and D_p = diag(d11p, d22p, d33p),
    d11p = -X_u - X_|u|u |u| - X_uuu u^2, d22p = -Y_v - Y_|v|v |v| - Y_vvv v^2, d33p = -N_r - N_|r|r |r|.
    Each thruster's force is limited to a disc fx^2 + fy^2 <= f_max^2 (a nonlinear constraint) inside the box
    |fx|, |fy| <= f_max (variable bounds).

    ``nu_max``: optional speed bounds (|u|, |v|, |r|) in m/s, m/s, rad/s; unbounded by default.
    """

    def __init__(self, params: MilliAmpereParams | None = None, *, nu_max: Sequence[float] | None = None):
        p = params if params is not None else load_vessel("milliampere")
        if not isinstance(p, MilliAmpereParams):
            raise PlannerConfigError(f"MilliAmpereModel needs MilliAmpereParams, got {type(p).__name__}; "
                                     "use NorthernClipperModel for the Northern Clipper")
        self.params = p
        self.name = p.name
        self.nx, self.nu = 6, 4
        self.state_names = ("x", "y", "psi", "u", "v", "r")
        self.control_names = ("fx1", "fy1", "fx2", "fy2")
        self.command_names = tuple(p.commands)
        self.hull = np.asarray(p.hull, dtype=float)
        self.f_max = float(p.f_max)
        self.B = np.asarray(p.B, dtype=float)
        self.M_planning = np.asarray(p.M_planning, dtype=float)
        nmax = _bound_vector(nu_max, 3, "MilliAmpereModel nu_max")
        self.x_lb = np.concatenate([np.full(3, -np.inf), -nmax])
        self.x_ub = np.concatenate([np.full(3, np.inf), nmax])
        self.u_lb = np.full(4, -self.f_max)
        self.u_ub = np.full(4, self.f_max)
        self.x_scale = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 0.1])
        self.u_scale = np.full(4, self.f_max)
        super().__init__()

    def nu_dot(self, nu, tau):
        """Planning-model acceleration (eq. 3.2.4): (S M_p)^-1 (tau - C_p(nu) nu - D_p(nu) nu); SX."""
        p, d = self.params, self.params.damping
        u, v, r = nu[0], nu[1], nu[2]
        c_nu = ca.vertcat(-p.m22 * v * r, p.m11 * u * r, p.m22 * v * u - p.m11 * u * v)
        d11 = -d["X_u"] - d["X_uu"] * ca.fabs(u) - d["X_uuu"] * u**2
        d22 = -d["Y_v"] - d["Y_vv"] * ca.fabs(v) - d["Y_vvv"] * v**2
        d33 = -d["N_r"] - d["N_rr"] * ca.fabs(r)
        d_nu = ca.vertcat(d11 * u, d22 * v, d33 * r)
        return (tau - c_nu - d_nu) / np.diag(self.M_planning)

    def _tau(self, x, u):
        return ca.mtimes(ca.DM(self.B), u)

    def _xdot(self, x, u):
        eta_dot = ca.mtimes(rotation_3dof(x[2]), x[3:6])
        return ca.vertcat(eta_dot, self.nu_dot(x[3:6], self._tau(x, u)))

    def thrust_matrix(self, x):
        return ca.DM(self.B)

    def forces(self, u):
        return u

    def control_constraints(self, u):
        """Thrust discs (3.2.26d): (fx_j^2 + fy_j^2) / f_max^2 - 1 <= 0 for j = 1, 2 (dimensionless)."""
        g = ca.vertcat(u[0] ** 2 + u[1] ** 2, u[2] ** 2 + u[3] ** 2) / self.f_max**2 - 1.0
        return g, np.full(2, -np.inf), np.zeros(2)

    def commands(self, x, u):
        """Plant commands [fx1, fy1, fx2, fy2] (N): the planned controls themselves."""
        return np.array(np.atleast_2d(u), dtype=float).reshape(-1, 4)


class NorthernClipperModel(PlanningModel):
    """Northern Clipper model (eq. 3.2.11-3.2.17): M nu_dot + D nu = T(alpha) f.

    State x = [x, y, psi, u, v, r, alpha1, alpha2] (azimuth angles in rad are states so their rate can be
    bounded, eq. 3.2.17c), control u = [f1, f2, f3, alpha_dot1, alpha_dot2] (N, N, N, rad/s, rad/s).
    Bounds: f_min <= f <= f_max (3.2.17a), alpha_min <= alpha <= alpha_max (3.2.17b),
    |alpha_dot| <= alpha_rate_max (3.2.17c). M and D use the two-sided scaling of ``fmus.params``.
    """

    def __init__(self, params: NorthernClipperParams | None = None, *, nu_max: Sequence[float] | None = None):
        p = params if params is not None else load_vessel("northern_clipper")
        if not isinstance(p, NorthernClipperParams):
            raise PlannerConfigError(f"NorthernClipperModel needs NorthernClipperParams, got {type(p).__name__}; "
                                     "use MilliAmpereModel for milliAmpere")
        self.params = p
        self.name = p.name
        self.nx, self.nu = 8, 5
        self.state_names = ("x", "y", "psi", "u", "v", "r", "alpha1", "alpha2")
        self.control_names = ("f1", "f2", "f3", "alpha_dot1", "alpha_dot2")
        self.command_names = tuple(p.commands)
        self.hull = np.asarray(p.hull, dtype=float)
        self.M = np.asarray(p.M, dtype=float)
        self.D = np.asarray(p.D, dtype=float)
        self._M_inv = np.linalg.inv(self.M)
        nmax = _bound_vector(nu_max, 3, "NorthernClipperModel nu_max")
        rate = float(p.alpha_rate_max)
        self.x_lb = np.concatenate([np.full(3, -np.inf), -nmax, p.alpha_min])
        self.x_ub = np.concatenate([np.full(3, np.inf), nmax, p.alpha_max])
        self.u_lb = np.concatenate([p.f_min, [-rate, -rate]])
        self.u_ub = np.concatenate([p.f_max, [rate, rate]])
        self.x_scale = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 0.01, 1.0, 1.0])
        f_scale = np.maximum(np.abs(p.f_min), np.abs(p.f_max))
        self.u_scale = np.concatenate([f_scale, [rate, rate]])
        super().__init__()

    def thrust_matrix(self, x):
        """T(alpha) of eq. 3.2.16 with alpha = x[6:8] (SX or numbers)."""
        lx, ly = self.params.lx, self.params.ly
        a1, a2 = x[6], x[7]
        c1, s1, c2, s2 = ca.cos(a1), ca.sin(a1), ca.cos(a2), ca.sin(a2)
        return ca.vertcat(
            ca.horzcat(c1, c2, 0),
            ca.horzcat(s1, s2, 1),
            ca.horzcat(lx[0] * s1 - ly[0] * c1, lx[1] * s2 - ly[1] * c2, lx[2]),
        )

    def forces(self, u):
        return u[0:3]

    def _tau(self, x, u):
        return ca.mtimes(self.thrust_matrix(x), u[0:3])

    def _xdot(self, x, u):
        eta_dot = ca.mtimes(rotation_3dof(x[2]), x[3:6])
        nu_dot = ca.mtimes(ca.DM(self._M_inv), self._tau(x, u) - ca.mtimes(ca.DM(self.D), x[3:6]))
        return ca.vertcat(eta_dot, nu_dot, u[3:5])

    def commands(self, x, u):
        """Plant commands [f1, f2, f3, alpha1, alpha2]: the planned forces (N) of interval k and the planned
        azimuth angle states (rad) at its end, t_{k+1}.

        The plant turns its azimuths toward the commanded angle at up to alpha_rate_max, and the plan moves
        them at |alpha_dot| <= alpha_rate_max, so commanding the end angle gets there within the interval;
        commanding alpha(t_k) would lag the plan by one interval (10 s for the thesis's Clipper grid).
        """
        x, u = np.atleast_2d(np.asarray(x, float)), np.atleast_2d(np.asarray(u, float))
        return np.hstack([u[:, 0:3], x[1 : len(u) + 1, 6:8]])


def planning_model(vessel: str | MilliAmpereParams | NorthernClipperParams, **kwargs) -> PlanningModel:
    """The planning model for a vessel name (``fmus.params.VESSELS``) or a loaded parameter set."""
    p = load_vessel(vessel) if isinstance(vessel, str) else vessel
    if isinstance(p, MilliAmpereParams):
        return MilliAmpereModel(p, **kwargs)
    if isinstance(p, NorthernClipperParams):
        return NorthernClipperModel(p, **kwargs)
    raise PlannerConfigError(f"no planning model for {type(p).__name__}; known vessels: milliampere, "
                             "northern_clipper")
