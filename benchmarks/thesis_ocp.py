"""A thesis-like formulation of the milliAmpere docking OCP, to compare Berth's ``DockingOCP`` against.

Written from Odven (2022) the way the text reads, set up as a CasADi user would: ``casadi.Opti`` with MX
symbols, the planning model and the running cost as MX functions, every bound a constraint row
(``opti.bounded``; Opti does not turn them into variable bounds), IPOPT with its own defaults (MUMPS with its
automatic ordering, monotone barrier, its gradient-based scaling, nothing scaled by hand). Only the
convergence tolerance, the iteration and CPU limits are Berth's, so both stop on the same criterion.

The NLP is the direct-collocation transcription of section 2.4.3 (eq. 2.4.2-2.4.4; Diehl and Gros 2017) of
the OCP 3.2.26 with the milliAmpere objective 3.2.29 and the convex spatial constraint 3.2.23: N intervals of
h = T / N, on each a Lagrange polynomial of degree d through x_k and the collocation states v_k1..v_kd on
Legendre points, controls constant per interval:

    min   sum_k sum_j B_j h l(v_kj, u_k)  +  sum_{k=1..N} h k_s s_k                    (2.4.4a)
          l = c_xy + c_psi_w c_psi + nu' Q nu + f' R f                                  (3.2.27-3.2.29)
    s.t.  x_0 = x0                                                                      (2.4.4b, 3.2.26g)
          sum_r C_rj v_kr = h f(v_kj, u_k),  j = 1..d,  v_k0 = x_k                      (2.4.2, 2.4.4c)
          x_{k+1} = sum_r D_r v_kr                                                      (2.4.3, 2.4.4d)
          -f_max <= u_k <= f_max,  (f_x,j^2 + f_y,j^2) / f_max^2 <= 1                     (3.2.26d)
          A (R1(psi_k) v_i + p_k) <= b - margin + s_k  for every hull vertex v_i        (3.2.23, 3.2.26e)
          s_k >= 0 (and <= s_max)                                                       (3.2.26f)

with f the planning model 3.2.4-3.2.10 (``planner.ocp.models.MilliAmpereModel``, whose parameters it reads)
and the weights of Table A.0.3. Where the thesis leaves a choice open, this takes Berth's, so that both solve
the same problem and land on the same optimum (``tests/unit/test_perf_bench.py`` checks that): one slack per
interval boundary shared by all rows, the spatial rows at the boundaries t_1..t_N (x_0 is fixed), the
polygon's unit-normal rows moved in by ``margin_m``, the goal heading unwrapped to within pi of x0's, and an
optional rest at the end (nu_N = 0, Berth's ``terminal_rest``), and the thrust discs written dimensionless as
Berth's model writes them (as f_x^2 + f_y^2 <= f_max^2, rows with gradients of ~1e3 N, IPOPT's gradient-based
scaling cost it 36 iterations instead of 9 on the bench_ocp case, measured). The polygon, the initial state and
the goal are Opti parameters, so the problem is built once per polygon row count and re-solved, as Berth's is.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from planner.ocp.models import MilliAmpereModel
from planner.ocp.problem import (InitialGuess, OCPResult, PseudoHuberWeights, line_guess, polygon_halfspaces,
                                 wrap_to_pi)

__all__ = ["ThesisSettings", "ThesisDockingOCP"]


@dataclass(frozen=True)
class ThesisSettings:
    """The transcription and the solver limits (Berth's ``OCPSettings`` defaults)."""

    horizon_s: float = 120.0
    """Horizon T (s)."""
    intervals: int = 60
    """Collocation intervals N."""
    degree: int = 3
    """Collocation polynomial degree d (Legendre points)."""
    margin_m: float = 0.0
    """Inward offset of every polygon edge (m)."""
    slack_max: float = math.inf
    """Upper bound on each slack (m)."""
    terminal_rest: bool = False
    """End the horizon at rest (nu_N = 0)."""
    tol: float = 1e-6
    """IPOPT ``tol``."""
    max_iter: int = 1000
    """IPOPT ``max_iter``."""
    max_cpu_time_s: float = 20.0
    """IPOPT ``max_cpu_time`` (s)."""


def _collocation(d: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Legendre points tau (d+1,) with 0 first; C (d+1, d+1) derivative, D (d+1,) end value and B (d+1,)
    quadrature coefficients of the Lagrange basis (Diehl and Gros 2017)."""
    tau = np.append(0.0, ca.collocation_points(d, "legendre"))
    C, D, B = np.zeros((d + 1, d + 1)), np.zeros(d + 1), np.zeros(d + 1)
    for j in range(d + 1):
        p = np.poly1d([1.0])
        for r in range(d + 1):
            if r != j:
                p *= np.poly1d([1.0, -tau[r]]) / (tau[j] - tau[r])
        D[j] = p(1.0)
        dp = np.polyder(p)
        C[j] = [dp(tau[r]) for r in range(d + 1)]
        B[j] = np.polyint(p)(1.0)
    return tau, C, D, B


class ThesisDockingOCP:
    """The thesis-like NLP (module docstring) for one polygon row count ``rows``, built once, solved many times.

    ``model``: the milliAmpere planning model; ``weights``: the objective's (Table A.0.3 by default).
    ``build_time_s`` includes one throwaway solve, so that Opti's lazy solver construction is not charged to
    the first timed solve.
    """

    def __init__(self, model: MilliAmpereModel, rows: int, settings: ThesisSettings | None = None,
                 weights: PseudoHuberWeights | None = None):
        if not isinstance(model, MilliAmpereModel):
            raise TypeError(f"the thesis-like OCP is the milliAmpere one (3.2.29); got {type(model).__name__}")
        t0 = time.perf_counter()
        self.model = model
        self.rows = int(rows)
        self.settings = st = settings or ThesisSettings()
        self.weights = w = weights or PseudoHuberWeights()
        nx, nu, N, d = model.nx, model.nu, st.intervals, st.degree
        self.h = h = st.horizon_s / N
        self.tau, C, D, B = _collocation(d)
        p = model.params
        dmp = p.damping
        m_diag = np.diag(np.asarray(model.M_planning, dtype=float))
        Bmat = np.asarray(model.B, dtype=float)
        f_max = float(model.f_max)

        # f(x, u) (3.2.4-3.2.10) and l(x, u) (3.2.29) as MX functions
        x, u, g = ca.MX.sym("x", nx), ca.MX.sym("u", nu), ca.MX.sym("goal", 3)
        psi, vel = x[2], x[3:6]
        uu, vv, rr = vel[0], vel[1], vel[2]
        tau = ca.mtimes(ca.DM(Bmat), u)
        coriolis = ca.vertcat(-p.m22 * vv * rr, p.m11 * uu * rr, p.m22 * vv * uu - p.m11 * uu * vv)
        damping = ca.vertcat((-dmp["X_u"] - dmp["X_uu"] * ca.fabs(uu) - dmp["X_uuu"] * uu**2) * uu,
                             (-dmp["Y_v"] - dmp["Y_vv"] * ca.fabs(vv) - dmp["Y_vvv"] * vv**2) * vv,
                             (-dmp["N_r"] - dmp["N_rr"] * ca.fabs(rr)) * rr)
        eta_dot = ca.vertcat(ca.cos(psi) * uu - ca.sin(psi) * vv, ca.sin(psi) * uu + ca.cos(psi) * vv, rr)
        xdot = ca.vertcat(eta_dot, (tau - coriolis - damping) / ca.DM(m_diag))
        dx, dy = x[0] - g[0], x[1] - g[1]
        c_xy = w.delta**2 * (ca.sqrt(1 + (dx**2 + dy**2) / w.delta**2) - 1)                   # 3.2.27
        c_psi = (1 - ca.cos(psi - g[2])) / 2 * ca.exp(-(dx**2 + dy**2) / (2 * w.delta**2))   # 3.2.28
        cost = (c_xy + w.heading * c_psi + ca.dot(ca.DM(w.Q) * vel, vel)                      # 3.2.29
                + ca.dot(ca.DM(w.R) * u, u))
        f = ca.Function("f", [x, u], [xdot])
        ell = ca.Function("l", [x, u, g], [cost])

        opti = ca.Opti()
        X = opti.variable(nx, N + 1)
        U = opti.variable(nu, N)
        V = [opti.variable(nx, d) for _ in range(N)]
        S = opti.variable(N)
        x0_p, goal_p = opti.parameter(nx), opti.parameter(3)
        A_p, b_p = opti.parameter(self.rows, 2), opti.parameter(self.rows)
        hull = np.asarray(model.hull, dtype=float)

        J = 0
        opti.subject_to(X[:, 0] == x0_p)                                              # 2.4.4b
        for k in range(N):
            nodes = [X[:, k]] + [V[k][:, j] for j in range(d)]
            for j in range(1, d + 1):
                xp = sum(C[r, j] * nodes[r] for r in range(d + 1))
                opti.subject_to(xp == h * f(nodes[j], U[:, k]))                        # 2.4.2, 2.4.4c
                J += B[j] * h * ell(nodes[j], U[:, k], goal_p)
            opti.subject_to(X[:, k + 1] == sum(D[r] * nodes[r] for r in range(d + 1)))  # 2.4.4d
            opti.subject_to(opti.bounded(-f_max, U[:, k], f_max))                       # 3.2.26d
            opti.subject_to((U[0, k] ** 2 + U[1, k] ** 2) / f_max**2 <= 1)
            opti.subject_to((U[2, k] ** 2 + U[3, k] ** 2) / f_max**2 <= 1)
            xk = X[:, k + 1]
            c, s = ca.cos(xk[2]), ca.sin(xk[2])
            for vx, vy in hull:                                                         # 3.2.23, 3.2.26e
                pt = ca.vertcat(xk[0] + c * vx - s * vy, xk[1] + s * vx + c * vy)
                opti.subject_to(ca.mtimes(A_p, pt) - b_p - S[k] <= 0)
            J += h * w.slack * S[k]
        if math.isfinite(st.slack_max):
            opti.subject_to(opti.bounded(0, S, st.slack_max))                          # 3.2.26f
        else:
            opti.subject_to(S >= 0)
        if st.terminal_rest:
            opti.subject_to(X[3:6, N] == 0)
        opti.minimize(J)
        opti.solver("ipopt", {"print_time": False},
                    {"print_level": 0, "sb": "yes", "tol": float(st.tol), "max_iter": int(st.max_iter),
                     "max_cpu_time": float(st.max_cpu_time_s)})
        self.opti, self.X, self.U, self.V, self.S = opti, X, U, V, S
        self.x0_p, self.goal_p, self.A_p, self.b_p = x0_p, goal_p, A_p, b_p
        # Opti builds its nlpsol on the first solve: do it now, at rest at the goal in the middle of a box
        size = 4.0 * float(np.max(np.abs(hull))) + 1.0
        box = np.array([[-size, -size], [size, -size], [size, size], [-size, size]])
        self._solve(np.zeros(nx), np.zeros(3), polygon_halfspaces(box), None, 0.0, pad=True)
        self.build_time_s = time.perf_counter() - t0
        self.stats: dict = {}
        self.size = (int(opti.nx), int(opti.ng))
        """(variables, constraint rows) of the NLP."""

    @property
    def times(self) -> np.ndarray:
        return np.linspace(0.0, self.settings.horizon_s, self.settings.intervals + 1)

    def solve(self, x0, goal, polygon, warm_start: InitialGuess | OCPResult | None = None, *,
              t0: float = 0.0) -> OCPResult:
        """Plan from ``x0`` (6,) at ``t0`` towards ``goal`` (x, y, psi) with the hull in the convex ``polygon``
        ((A, b) or vertices, at most ``rows`` edges). ``warm_start``: a primal guess on this grid (e.g.
        ``planner.ocp.problem.shift`` of a previous result); None: Berth's ``line_guess``. Returns an
        ``OCPResult`` (times absolute, ``solve_time_s`` the wall time of the solver call); ``self.stats`` holds
        IPOPT's statistics of the solve."""
        A, b = polygon_halfspaces(polygon)
        return self._solve(np.asarray(x0, dtype=float), np.asarray(goal, dtype=float), (A, b), warm_start, t0)

    def _solve(self, x0, goal, hs, warm_start, t0: float, pad: bool = False) -> OCPResult:
        m, st, opti = self.model, self.settings, self.opti
        N, d = st.intervals, st.degree
        A, b = hs
        if len(b) > self.rows and not pad:
            raise ValueError(f"polygon has {len(b)} edges; this OCP was built for {self.rows}")
        Ap, bp = np.zeros((self.rows, 2)), np.ones(self.rows)  # padding rows 0 p <= 1, as Berth's
        n = min(len(b), self.rows)
        Ap[:n], bp[:n] = A[:n], b[:n] - st.margin_m
        goal = goal.copy()
        goal[2] = x0[2] + float(wrap_to_pi(goal[2] - x0[2]))
        if warm_start is None:
            warm_start = line_guess(m, x0, goal, (A, b), self.times)
        gx, gu = np.asarray(warm_start.x, float).copy(), np.asarray(warm_start.u, float)
        gx[0] = x0
        xc = getattr(warm_start, "xc", None)
        if xc is None or np.shape(xc) != (N, d, m.nx):
            frac = self.tau[1:]
            xc = gx[:-1, None, :] + frac[None, :, None] * (gx[1:, None, :] - gx[:-1, None, :])
        f_max = float(m.f_max)
        opti.set_value(self.x0_p, x0)
        opti.set_value(self.goal_p, goal)
        opti.set_value(self.A_p, Ap)
        opti.set_value(self.b_p, bp)
        opti.set_initial(self.X, gx.T)
        opti.set_initial(self.U, np.clip(gu, -f_max, f_max).T)
        for k in range(N):
            opti.set_initial(self.V[k], np.asarray(xc[k], float).T)
        opti.set_initial(self.S, np.zeros(N))
        t_start = time.perf_counter()
        sol = opti.solve_limited()
        elapsed = time.perf_counter() - t_start
        self.stats = stats = dict(opti.stats())
        x = np.asarray(sol.value(self.X), dtype=float).T.reshape(N + 1, m.nx)
        u = np.asarray(sol.value(self.U), dtype=float).T.reshape(N, m.nu)
        xcv = np.stack([np.asarray(sol.value(self.V[k]), dtype=float).T.reshape(d, m.nx) for k in range(N)])
        slack = np.atleast_1d(np.asarray(sol.value(self.S), dtype=float))
        return OCPResult(success=bool(stats.get("success", False)), status=str(stats.get("return_status", "")),
                         t=t0 + self.times, x=x, u=u, tau=m.tau(x, u), commands=m.commands(x, u),
                         command_names=m.command_names, slack_max=float(np.max(slack, initial=0.0)),
                         objective=float(sol.value(opti.f)), solve_time_s=elapsed,
                         iterations=int(stats.get("iter_count", -1)), linear_solver="mumps (IPOPT default ordering)",
                         solver="ipopt (Opti, MX)", goal=goal, xc=xcv, tau_root=self.tau.copy(), w=None)
