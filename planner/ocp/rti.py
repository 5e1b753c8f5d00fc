"""Real-time iterations (SQP-RTI, in the style of acados) on an RK4 multiple-shooting transcription of the docking OCP.

``RTIDockingOCP(model, settings)`` (``OCPSettings.solver = "rti"``, scenario key ``[planner] solver = "rti"``, every
method) plans the same problem as ``DockingOCP``: the same planning model, objective, spatial pieces (hull vertices in
the polygon with slack; method B's obstacle ellipses on hull points, hard, linearised in the QP like any row; a slot
left empty is the constant row -1 <= 0, so B's active-ellipse pruning needs no new OCP until more ellipses are in a
solve than it has slots, as for IPOPT) and parameters, but transcribed by
multiple shooting: the states x_k at the N + 1 interval boundaries and the piecewise-constant controls u_k are the
variables, and x_{k+1} = F(x_k, u_k) is ``OCPSettings.rk4_steps`` (2) steps of explicit RK4 over h = T/N. The running
cost is h l(x_k, u_k) at the interval starts plus h l(x_N, 0) at the end (a rectangle rule on the shooting grid),
the slack cost h k_s s_k. Its optimum is not the collocation NLP's (milliAmpere open harbor, first plan: objective
48 503 against 47 796, the boundary states within 9 mm), but the plans dock alike (below).

The QP, at an iterate z: min 1/2 dz' H dz + grad J' dz subject to the rows and bounds linearised at z. H is CONVEX:
the objective's Hessian alone, without the constraints' curvature (dynamics, thrust discs, hull rotation), each
stage's block made positive definite (``rti_convexify``: negative eigenvalues mirrored, then every eigenvalue at
least ``rti_hessian_floor`` = 1, a proximal term); the heading penalty 3.2.28 and the Clipper's rank penalty 3.2.31
are not convex. So the QP is convex whatever the iterate, and HPIPM never sees the indefinite Hessian that made
casadi's SQP creep and qrqp report an unbounded QP on the collocation NLP (issue 15, round 1). Each QP also moves
no planned heading by more than ``rti_heading_step`` = 0.2 rad (a trust region on the one strongly nonlinear state,
the rotation R(psi)). Both were measured: without the trust region closed-loop replans on the open harbor left
violations of 0.03-0.3 after two QPs (11 of 22 failed); with the floor at 1e-6 a full-step SQP from the line guess
cycled (violation 3.5e-2 after 12 QPs), at 1 it settles. HPIPM's stage layout (round 1's): stage k's variables are
[x_k, u_k, s_k], the hull rows of the last node are written through F(x_{N-1}, u_{N-1}) in stage N-1 with s_N one of
its controls, since HPIPM has no controls at stage N.

How a plan is made:

- **A replan** from ``shift(previous, dt)`` of this OCP's own plan makes one QP at the shifted plan (a second if the
  first leaves the violation above ``rti_tol``; ``rti_iterations`` = 2 at most), with the measured state as x_0's
  bounds (the initial value embedding), and takes its full step. The shifted plan's new end stages are rolled out
  with the thrust off, so the start is dynamically consistent; the QP's multipliers are shifted with it.
- **A first plan** (no plan of this OCP to continue: the first, or a new leg of method A) runs up to
  ``rti_first_iterations`` = 10 such SQP iterations from its guess and is taken once the objective settles
  (relative change < 1e-4) within ``rti_tol``; else IPOPT solves the collocation NLP from the same guess (the plan
  ``solver = "ipopt"`` makes, from the OCP ``collocation`` built on first use; ``rti_first_fallback = "shooting"``:
  this OCP's own shooting NLP), and the next replan starts the real-time iterations again from that plan shifted,
  as a first plan. On seeded cluttered harbor 7 (method B, 18 obstacles) the shooting NLP from the road-map guess
  was infeasible for IPOPT (749 iterations, 18-49 s a plan, the vessel held at its start for good) where the
  collocation NLP, from the same guess, is solved: where SQP does not settle, RTI's first plan is IPOPT's. Its heading
  trust region widens (``FIRST_TRUST_GROWTH``) while the violation does not grow: at 0.2 rad throughout, method B's
  first plan from its road-map guess (a dock heading far from the guess's) moved 0.2 rad in every QP and fell to
  IPOPT after 10 (330 ms, milliAmpere obstacles harbor); widening, it settles in 10 QPs (93-113 ms, objective 1e-5
  above IPOPT's). A new leg of method A from the previous plan shifted instead of its line guess was measured and
  left out: a leg's plan then took 5 QPs as from the guess (the plan changes a lot at a switch; 2 instead of 5 on
  the last leg), and the lockstep docking took 280.4 s against 245.7 s.
- **A moving obstacle new to the plan** (a time-varying piece's data has one more item than the last solve's:
  method B's predicted boat coming into range, or an evasion while holding) makes the replan a first plan solved at
  once by IPOPT on the collocation NLP (``rti_first_fallback = "collocation"``), the next replans real-time iterations
  again. From the shifted plan the iterations keep to its side of the obstacle: on the crossing of
  ``tests/unit/test_dynamic.py`` they slowed behind the boat to 0.10 m/s and docked at 229.2 s, where IPOPT passes
  ahead (194.8 s); with the restart 186.3 s.
- **Failing safe**: a QP the solver does not solve, or a step that leaves the NLP's constraint violation (dynamics
  gaps, thrust discs, spatial rows with their slack; scaled units) above ``rti_tol``, is a failed solve
  (``success=False``, the status says which), exactly as a failed IPOPT solve, so the planner keeps its last
  feasible plan or holds. ``OCPSettings.fallback = "ipopt"`` instead re-solves such a replan by IPOPT on the same
  shooting NLP from the same guess.

``iterate(..., iterations=k)`` runs k full-step SQP iterations with this Hessian: with a convex Hessian that ignores
the constraints' curvature SQP converges linearly to the NLP's KKT point, which is how the tests check that the
real-time iterations aim at IPOPT's optimum (``solve_ipopt``).

Measured (milliAmpere, N = 60, 667 variables, 1440 rows; one QP ~10 ms of CPU: the QP data 2.1 ms, the Hessian's
projection 1.5 ms, HPIPM 4 ms in ~8 iterations): see ``benchmarks.perf --variants ipopt-pd,rti``. Functions are
casadi SX, not compiled: evaluations are ~a third of a QP.
"""
from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping

import casadi as ca
import numpy as np

from ..errors import PlannerConfigError
from .models import PlanningModel
from .problem import (IPOPT_LINEAR_SOLVER, DockingOCP, EllipseConstraint, InitialGuess, MovingEllipseConstraint,
                      OCPResult, OCPSettings, _check_pose, _check_x0, polygon_halfspaces, wrap_to_pi)

__all__ = ["RTIDockingOCP", "docking_ocp", "rk4"]

FIRST_TRUST_GROWTH = 2.0
FIRST_TRUST_MAX = 0.8
"""A first plan's heading trust region (rad): from ``rti_heading_step``, grown by FIRST_TRUST_GROWTH after a QP that
did not raise the violation (or left it within ``rti_tol``), at most FIRST_TRUST_MAX, back to ``rti_heading_step``
after one that raised it (halving instead oscillated: method A's partial-map leg, 0.4-0.8 rad, violation 0.1-0.2).
Measured on the first plans of the milliAmpere scenarios against 0.2 rad fixed: B 330 -> 93 ms (obstacles), 108 ->
52 (open harbor), 477 -> 83 (partial map); direct 10 -> 6 QPs (open harbor); A unchanged (4 QPs; its partial-map
leg falls to IPOPT either way). Replans keep ``rti_heading_step``."""


def rk4(model: PlanningModel, h: float, steps: int) -> ca.Function:
    """F(x, u): ``steps`` explicit RK4 steps of the model's ODE over ``h`` seconds, physical units, SX."""
    x = ca.SX.sym("x", model.nx)
    u = ca.SX.sym("u", model.nu)
    dt = h / steps
    xk = x
    for _ in range(steps):
        k1 = model.ode(xk, u)
        k2 = model.ode(xk + dt / 2 * k1, u)
        k3 = model.ode(xk + dt / 2 * k2, u)
        k4 = model.ode(xk + dt * k3, u)
        xk = xk + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("F", [x, u], [xk], ["x", "u"], ["xf"])


def docking_ocp(model: PlanningModel, settings: OCPSettings | None = None, **kwargs) -> DockingOCP:
    """The OCP ``settings.solver`` asks for: ``RTIDockingOCP`` for 'rti', ``DockingOCP`` otherwise (same arguments)."""
    if settings is not None and settings.solver == "rti":
        return RTIDockingOCP(model, settings, **kwargs)
    return DockingOCP(model, settings, **kwargs)


class RTIDockingOCP(DockingOCP):
    """The docking OCP by RK4 multiple shooting, replanned by real-time iterations (see the module docstring).

    Same constructor and ``solve`` as ``DockingOCP``; its results have no collocation states (``xc`` holds the RK4
    midpoint and end of each interval, ``tau_root`` = [0, 0.5, 1], so ``OCPResult.sample`` interpolates a
    quadratic through them).
    """

    # ----------------------------------------------------------------------------------------------------------
    def _build(self) -> None:
        m, st = self.model, self.settings
        nx, nu, N = m.nx, m.nu, st.intervals
        self.h = h = st.horizon_s / N
        self.tau_root = np.array([0.0, 0.5, 1.0])
        xs, us = ca.DM(m.x_scale), ca.DM(m.u_scale)
        ns = len(self.spatial)
        self._F = F = rk4(m, h, st.rk4_steps)
        # The angles the trust region limits: the heading, and the Clipper's azimuth angles (T(alpha) f)
        self._angles = [i for i, n in enumerate(m.state_names) if n == "psi" or n.startswith("alpha")]
        self._F_half = rk4(m, h / 2, max(1, st.rk4_steps // 2))

        goal = ca.SX.sym("goal", 3)
        wts = ca.SX.sym("w", self.objective.n_weights)
        sp_params = [ca.SX.sym(f"p_{c.key}", c.n_params) for c in self.spatial]
        p = ca.vertcat(goal, wts, *sp_params)
        hull = ca.DM(m.hull.T)
        k_s = self.objective.slack_weight(wts)

        def spatial_rows(x, s, node):
            R = ca.vertcat(ca.horzcat(ca.cos(x[2]), -ca.sin(x[2])), ca.horzcat(ca.sin(x[2]), ca.cos(x[2])))
            pts = ca.mtimes(R, hull) + ca.repmat(x[0:2], 1, hull.shape[1])
            rows = [c.expr_at(pts, sp_params[i], s[i], node) if getattr(c, "time_varying", False)
                    else c.expr(pts, sp_params[i], s[i]) for i, c in enumerate(self.spatial)]
            return ca.vertcat(*rows)

        x_lb_s, x_ub_s = m.x_lb / m.x_scale, m.x_ub / m.x_scale
        u_lb_s, u_ub_s = m.u_lb / m.u_scale, m.u_ub / m.u_scale
        X = [ca.SX.sym(f"x_{k}", nx) for k in range(N + 1)]
        U = [ca.SX.sym(f"u_{k}", nu) for k in range(N)]
        S = [ca.SX.sym(f"s_{k}", ns) for k in range(N + 1)]  # s_0 is fixed at 0 (x_0 is fixed)
        w, lbw, ubw, stage_of_var = [], [], [], []
        g, lbg, ubg = [], [], []
        nx_list, nu_list, ng_list = [], [], []
        row_stage: list[np.ndarray] = []
        J = 0
        rows = 0
        ix, iu, islack = np.zeros((N + 1, nx), int), np.zeros((N, nu), int), np.zeros((N + 1, ns), int)
        off = 0

        def var(sym, lb, ub):
            nonlocal off
            w.append(sym)
            lbw.append(np.broadcast_to(np.asarray(lb, float), (sym.shape[0],)))
            ubw.append(np.broadcast_to(np.asarray(ub, float), (sym.shape[0],)))
            idx = np.arange(off, off + sym.shape[0])
            off += sym.shape[0]
            return idx

        def con(expr, lb, ub):
            nonlocal rows
            n = expr.shape[0]
            g.append(expr)
            lbg.append(np.broadcast_to(np.asarray(lb, float), (n,)))
            ubg.append(np.broadcast_to(np.asarray(ub, float), (n,)))
            idx = np.arange(rows, rows + n)
            rows += n
            return idx

        for k in range(N):
            ix[k] = var(X[k], x_lb_s, x_ub_s)
            iu[k] = var(U[k], u_lb_s, u_ub_s)
            islack[k] = var(S[k], 0.0, np.inf)
            n_ctrl = nu + ns
            if k == N - 1:
                islack[N] = var(S[N], 0.0, np.inf)
                n_ctrl += ns
            nx_list.append(nx)
            nu_list.append(n_ctrl)
            xk, uk = X[k] * xs, U[k] * us
            xn = F(xk, uk)
            start = rows
            # The gap row in HPIPM's form A x_k + B u_k - x_{k+1} = 0.
            con(xn / xs - X[k + 1], 0.0, 0.0)
            gu, gu_lb, gu_ub = m.control_constraints(uk)
            n_g = 0
            if gu.shape[0]:
                con(gu, gu_lb, gu_ub)
                n_g += gu.shape[0]
            if k >= 1:
                r = spatial_rows(xk, [S[k][i] for i in range(ns)], float(k))
                con(r, -np.inf, 0.0)
                n_g += r.shape[0]
            if k == N - 1:
                r = spatial_rows(xn, [S[N][i] for i in range(ns)], float(N))
                con(r, -np.inf, 0.0)
                n_g += r.shape[0]
            ng_list.append(n_g)
            row_stage.append(np.arange(start, rows))
            J += h * self.objective.stage_cost(m, xk, uk, goal, wts)
            J += h * k_s * ca.sum1(S[k])
        ix[N] = var(X[N], x_lb_s, x_ub_s)
        nx_list.append(nx)
        J += h * self.objective.stage_cost(m, X[N] * xs, ca.DM.zeros(nu), goal, wts) + h * k_s * ca.sum1(S[N])
        start = rows
        if st.terminal_rest:
            con(X[N][3:6], 0.0, 0.0)
            ng_list.append(3)
        else:
            ng_list.append(0)
        row_stage.append(np.arange(start, rows))

        z, gg = ca.vertcat(*w), ca.vertcat(*g)
        self._ix, self._iu, self._islack = ix, iu, islack
        self._lbw, self._ubw = np.concatenate(lbw), np.concatenate(ubw)
        self._lbg, self._ubg = np.concatenate(lbg), np.concatenate(ubg)
        self._row_stage = row_stage
        self.n_variables, self.n_constraints = off, rows
        self.n_parameters = p.shape[0]
        self._nx_list, self._nu_list, self._ng_list = nx_list, nu_list, ng_list
        eq = [bool(a == b) for a, b in zip(self._lbg, self._ubg)]

        # The QP data at an iterate: constraint values and Jacobian, the objective and its gradient.
        Jg = ca.jacobian(gg, z)
        self._qp_data = ca.Function("rti_qp_data", [z, p], [gg, Jg, J, ca.gradient(J, z)])
        # The objective's Hessian, one dense block per stage on [x_k, u_k] (slack enters linearly).
        xk_s, uk_s = ca.SX.sym("xk", nx), ca.SX.sym("uk", nu)
        zk = ca.vertcat(xk_s, uk_s)
        lk = h * self.objective.stage_cost(m, xk_s * xs, uk_s * us, goal, wts)
        self._hess_stage = ca.Function("rti_hess", [xk_s, uk_s, p], [ca.hessian(lk, zk)[0]]).map(N)
        lN = h * self.objective.stage_cost(m, xk_s * xs, ca.DM.zeros(nu), goal, wts)
        self._hess_end = ca.Function("rti_hess_N", [xk_s, p], [ca.hessian(lN, xk_s)[0]])
        self._J = ca.Function("rti_J", [z, p], [J])
        self._g = ca.Function("rti_g", [z, p], [gg])

        # The Hessian's sparsity: the dense stage blocks; values are written by a fixed permutation.
        nz = nx + nu
        rr, cc = [], []
        for k in range(N):
            idx = np.concatenate([ix[k], iu[k]])
            rr.append(np.repeat(idx, nz))
            cc.append(np.tile(idx, nz))
        rr.append(np.repeat(ix[N], nx))
        cc.append(np.tile(ix[N], nx))
        rr, cc = np.concatenate(rr), np.concatenate(cc)
        probe = ca.DM.triplet(rr.tolist(), cc.tolist(), ca.DM(np.arange(1, len(rr) + 1, dtype=float)), off, off)
        self._H_sp = probe.sparsity()
        self._H_perm = np.array(probe.nonzeros(), dtype=int) - 1
        self._A_sp = Jg.sparsity()

        qp_opts = {"error_on_fail": False, "print_time": False}
        if st.rti_qp_solver == "hpipm":
            qp_opts.update({"N": N, "nx": nx_list, "nu": nu_list + [0], "ng": ng_list,
                            "hpipm": {"iter_max": 100, "mode": "robust", "res_g_max": 1e-6, "res_b_max": 1e-6,
                                      "res_d_max": 1e-6, "res_m_max": 1e-6, "warm_start": 0}})
        elif st.rti_qp_solver == "osqp":
            qp_opts.update({"osqp": {"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7, "max_iter": 20000,
                                     "polish": True}, "warm_start_primal": True, "warm_start_dual": True})
        qp_opts.update(dict(st.solver_options).get("qp", {}))
        self._qp = ca.conic("rti_qp", st.rti_qp_solver, {"h": self._H_sp, "a": self._A_sp}, qp_opts)
        self.linear_solver = f"{st.rti_qp_solver} (QP)"

        # IPOPT on the shooting NLP is built on first use (``_solver``): it is about 60 % of this build (1.1 of 1.9 s
        # of CPU, milliAmpere N = 60), and a run whose first plans settle by SQP never needs it
        self._ipopt_nlp = ({"x": z, "p": p, "f": J, "g": gg}, eq)
        self._ipopt_solver = None
        self.ipopt_linear_solver = self.fallback_linear_solver = IPOPT_LINEAR_SOLVER
        self._warm_solver = None
        self._last_solver = self._qp
        self._colloc: DockingOCP | None = None
        self._movers = 0
        """Moving obstacles (time-varying pieces' items) in the last solve's data: one more in a solve restarts it."""

    @property
    def collocation(self) -> DockingOCP:
        """The collocation OCP of the same problem (same model, settings but the solver, objective, spatial pieces and
        guess: what ``solver = "ipopt"`` builds), for first plans whose SQP does not settle
        (``rti_first_fallback = "collocation"``); built the first time it is needed."""
        if self._colloc is None:
            st = dataclasses.replace(self.settings, solver="ipopt", fallback="none")
            self._colloc = DockingOCP(self.model, st, objective=self.objective, spatial=self.spatial,
                                      guess=self.guess)
        return self._colloc

    @property
    def _solver(self):
        """IPOPT on the shooting NLP (first plans that do not settle by SQP, ``fallback = "ipopt"``, ``solve_ipopt``),
        built the first time it is needed."""
        if self._ipopt_solver is None:
            nlp, eq = self._ipopt_nlp
            self._ipopt_solver, self.ipopt_linear_solver = self._make_solver(nlp, eq, kind="ipopt")
            self.fallback_linear_solver = self.ipopt_linear_solver
        return self._ipopt_solver

    # ----------------------------------------------------------------------------------------------------------
    def _hessian(self, z: np.ndarray, p: np.ndarray) -> ca.DM:
        """The objective's Hessian with every stage block projected onto the PSD cone (eigenvalues clipped)."""
        m, N = self.model, self.settings.intervals
        nx, nu = m.nx, m.nu
        xk = z[self._ix[:N]].T
        uk = z[self._iu].T
        blocks = np.array(self._hess_stage(xk, uk, p)).reshape(nx + nu, N, nx + nu).transpose(1, 0, 2)
        end = np.array(self._hess_end(z[self._ix[N]], p))
        floor = self.settings.rti_hessian_floor

        def psd(b):
            b = 0.5 * (b + np.swapaxes(b, -1, -2))
            lam, vec = np.linalg.eigh(b)
            lam = np.maximum(np.abs(lam) if self.settings.rti_convexify == "mirror" else lam, floor)
            return (vec * lam[..., None, :]) @ np.swapaxes(vec, -1, -2)

        vals = np.concatenate([psd(blocks).reshape(-1), psd(end).reshape(-1)])
        return ca.DM(self._H_sp, vals[self._H_perm])

    def _widen(self, trust: float, viol: float, v_prev: float) -> float:
        """The next QP's heading trust region (``FIRST_TRUST_GROWTH``): wider after a QP that did not raise the
        violation (or left it within ``rti_tol``), back to ``rti_heading_step`` after one that did."""
        st = self.settings
        if not math.isfinite(trust):
            return trust
        if viol <= max(v_prev, st.rti_tol):
            return max(trust, min(trust * FIRST_TRUST_GROWTH, FIRST_TRUST_MAX))
        return st.rti_heading_step

    def _violation(self, g: np.ndarray) -> float:
        """The largest violation of the NLP's rows (scaled units): dynamics gaps, thrust discs, spatial rows."""
        return float(np.max(np.maximum(self._lbg - g, 0.0) + np.maximum(g - self._ubg, 0.0), initial=0.0))

    def _qp_step(self, z, p, lbw, ubw, lam_x=None, lam_g=None, trust: float | None = None):
        """One SQP step at ``z``: the QP's full step, the angles moved by at most ``trust`` (default
        ``rti_heading_step``). Returns (z_new, lam_x, lam_g, ok, status)."""
        gv, A, _, grad = self._qp_data(z, p)
        gv = np.array(gv).ravel()
        H = self._hessian(z, p)
        lo, hi = lbw - z, ubw - z
        trust = self.settings.rti_heading_step if trust is None else trust
        if math.isfinite(trust):
            ia = self._ix[1:, self._angles].ravel()
            lo[ia], hi[ia] = np.maximum(lo[ia], -trust), np.minimum(hi[ia], trust)
        args = {"h": H, "g": grad, "a": A, "lba": self._lbg - gv, "uba": self._ubg - gv, "lbx": lo, "ubx": hi}
        if lam_x is not None and lam_g is not None:
            args["lam_x0"], args["lam_a0"] = lam_x, lam_g
        try:
            sol = self._qp(**args)
        except RuntimeError as exc:
            return z, lam_x, lam_g, False, f"qp_exception: {exc}"
        stats = self._qp.stats()
        dz = np.array(sol["x"]).ravel()
        ok = bool(stats.get("success", False)) and bool(np.all(np.isfinite(dz)))
        status = str(stats.get("return_status", "unknown"))
        if not ok:
            return z, lam_x, lam_g, False, f"qp_failed: {status}"
        return (np.clip(z + dz, lbw, ubw), np.array(sol["lam_x"]).ravel(), np.array(sol["lam_a"]).ravel(),
                True, status)

    # ----------------------------------------------------------------------------------------------------------
    def _problem(self, x0, goal, polygon, ellipses, weights, spatial):
        m, st = self.model, self.settings
        x0 = _check_x0(m, x0)
        goal = _check_pose(goal).copy()
        goal[2] = x0[2] + float(wrap_to_pi(goal[2] - x0[2]))
        extra = dict(spatial) if spatial is not None else {}
        data = {}
        if polygon is not None:
            data["polygon"] = polygon
        if ellipses is not None and len(ellipses):
            data["ellipses"] = ellipses
        for key, value in extra.items():
            if key in data:
                raise PlannerConfigError(f"spatial data {key!r} given twice (keyword and spatial=)")
            data[key] = value
        p = self.parameters(goal, weights, **data)
        lbw, ubw = self._lbw.copy(), self._ubw.copy()
        lbw[self._ix[0]] = ubw[self._ix[0]] = x0 / m.x_scale
        for i, piece in enumerate(self.spatial):
            soft = st.ellipse_slack if isinstance(piece, (EllipseConstraint, MovingEllipseConstraint)) else st.slack
            ubw[self._islack[1:, i]] = st.slack_max if soft else 0.0
        ubw[self._islack[0]] = 0.0
        return x0, goal, data, p, lbw, ubw

    def _start(self, warm_start, x0, goal, data):
        """The primal start (scaled), the duals to warm-start the QP with, and whether it continues a plan of this OCP
        shifted by whole intervals (else it is a first plan: method A starts each leg from its guess)."""
        m, N = self.model, self.settings.intervals
        if warm_start is None:
            hs = polygon_halfspaces(data["polygon"]) if "polygon" in data else None
            warm_start = self.guess(m, x0, goal, hs, self.times)
        src = warm_start if isinstance(warm_start, OCPResult) else getattr(warm_start, "source", None)
        mine = self._owns(src) and src.w is not None and src.w.shape == (self.n_variables,)
        gx, gu = np.asarray(warm_start.x, float), np.asarray(warm_start.u, float)
        if gx.shape != (N + 1, m.nx) or gu.shape != (N, m.nu):
            raise PlannerConfigError(f"initial guess must have x ({N + 1}, {m.nx}) and u ({N}, {m.nu}) for this "
                                     f"OCP (N={N}), got x {gx.shape} and u {gu.shape}; build it on the same grid")
        z = np.zeros(self.n_variables)
        z[self._ix] = gx / m.x_scale
        z[self._iu] = gu / m.u_scale
        lam = None
        if not mine:
            return z, lam, False
        shift_s = 0.0 if isinstance(warm_start, OCPResult) else float(getattr(warm_start, "shift_s", 0.0))
        steps = shift_s / self.h
        k = int(round(steps))
        if abs(steps - k) <= 1e-6 and 0 <= k < N:
            z[self._islack[1: N + 1 - k]] = src.w[self._islack[1 + k:]]
            lam = self._shift_duals(src, k)
            # The k new stages at the end: rolled out from the old plan's end with the thrust off, so the start is
            # dynamically consistent there (``shift`` holds the last pose at rest: a gap of the end speed). With the
            # heading trust region, measured alike on the open harbor's replans (violations 1e-3 to 6e-3 either way).
            xk = src.x[-1]
            zero = np.zeros(m.nu)
            for j in range(N - k, N if self.settings.rti_rollout else N - k):
                z[self._iu[j]] = 0.0
                xk = np.array(self._F(xk, zero)).ravel()
                z[self._ix[j + 1]] = xk / m.x_scale
        return z, lam, lam is not None

    def _shift_duals(self, src: OCPResult, k: int):
        """The previous plan's multipliers moved k stages earlier (zero for the k new stages at the end)."""
        N = self.settings.intervals
        lam_g = np.zeros(self.n_constraints)
        for j in range(N + 1 - k):
            a, b = self._row_stage[j], self._row_stage[j + k]
            if len(a) == len(b):
                lam_g[a] = src.lam_g[b]
        lam_x = np.zeros(self.n_variables)
        return lam_x, lam_g

    def solve(self, x0, goal, polygon=None, ellipses=None, warm_start: OCPResult | InitialGuess | None = None,
              *, weights=None, t0: float = 0.0, spatial: Mapping | None = None) -> OCPResult:
        """As ``DockingOCP.solve``: a replan from this OCP's plan shifted by whole intervals is a real-time iteration
        (one or two QPs; failing, a failed solve), unless a moving obstacle is new to it (then IPOPT on the
        collocation NLP); any other start is a first plan (SQP until it settles, else IPOPT)."""
        x0, goal, data, p, lbw, ubw = self._problem(x0, goal, polygon, ellipses, weights, spatial)
        z0, lam, from_plan = self._start(warm_start, x0, goal, data)
        z0 = np.clip(z0, lbw, ubw)
        movers = sum(len(data.get(c.key) or ()) for c in self.spatial if getattr(c, "time_varying", False))
        arrived, self._movers = movers > self._movers, movers

        def collocation():
            return self.collocation.solve(x0, goal, polygon, ellipses, warm_start, weights=weights, t0=t0,
                                          spatial=spatial)
        if from_plan and arrived and self.settings.rti_first_fallback == "collocation":
            # a moving obstacle new to the plan: a new problem the shifted plan knows nothing of (module docstring)
            res = collocation()
            self._last_solver = self.collocation._last_solver
            return dataclasses.replace(res, status=f"{res.status} (a moving obstacle entered the plan)")
        if not from_plan:
            return self._first(z0, p, lbw, ubw, goal, t0, warm_start, collocation)
        return self._rti(z0, lam, p, lbw, ubw, goal, t0)

    def _rti(self, z0, lam, p, lbw, ubw, goal, t0) -> OCPResult:
        st = self.settings
        self._last_solver = self._qp  # its statistics (the QP solver's) for whoever asks after the solve
        t_start = time.perf_counter()
        z, lam_x, lam_g = z0, *(lam if lam is not None else (None, None))
        ok, status, it, viol = False, "", 0, math.inf
        for it in range(1, min(st.rti_iterations, st.max_iter) + 1):
            z, lam_x, lam_g, ok, status = self._qp_step(z, p, lbw, ubw, lam_x, lam_g)
            if not ok:
                break
            viol = self._violation(np.array(self._g(z, p)).ravel())
            if viol <= st.rti_tol:
                break
        if ok and viol > st.rti_tol:
            ok, status = False, f"rti_infeasible: constraint violation {viol:.3g} > rti_tol {st.rti_tol:g}"
        elapsed = time.perf_counter() - t_start
        if ok:
            status = "RTI_Step"
        res = self._result(z, float(self._J(z, p)), ok, status, {"iter_count": it}, elapsed, goal, t0)
        res = dataclasses.replace(res, lam_x=lam_x, lam_g=lam_g, warm="primal_dual")
        if not ok and st.fallback == "ipopt":
            fb = self._ipopt(z0, p, lbw, ubw, goal, t0, warm="primal")
            return dataclasses.replace(fb, status=f"{fb.status} (ipopt after rti: {status})",
                                       solve_time_s=elapsed + fb.solve_time_s, iterations=it + fb.iterations,
                                       solver="rti, then ipopt")
        return res

    def _first(self, z0, p, lbw, ubw, goal, t0, warm_start, collocation) -> OCPResult:
        """A plan with no previous plan of this OCP to continue: up to ``rti_first_iterations`` full-step SQP
        iterations from the guess (never more than ``max_iter``, the scenario's ``planner.max_iterations``), taken
        when the objective has settled (relative change < 1e-4) with the violation within ``rti_tol``; otherwise
        IPOPT from the same guess, to convergence or its own ``max_iter`` (both times counted): on the collocation
        NLP (``collocation()``, ``rti_first_fallback = "collocation"``) or on this shooting NLP."""
        st = self.settings
        warm = "primal" if isinstance(warm_start, OCPResult) or getattr(warm_start, "source", None) is not None \
            else "cold"
        t_start = time.perf_counter()
        z, lam_x, lam_g, f_prev, it = z0, None, None, math.inf, 0
        status = "no SQP iterations (rti_first_iterations = 0)"
        self._last_solver = self._qp
        trust, v_prev = st.rti_heading_step, math.inf
        for it in range(1, min(st.rti_first_iterations, st.max_iter) + 1):
            z, lam_x, lam_g, ok, status = self._qp_step(z, p, lbw, ubw, lam_x, lam_g, trust)
            if not ok:
                break
            f = float(self._J(z, p))
            viol = self._violation(np.array(self._g(z, p)).ravel())
            trust, v_prev = self._widen(trust, viol, v_prev), viol
            if viol <= st.rti_tol and abs(f - f_prev) <= 1e-4 * max(1.0, abs(f)):
                res = self._result(z, f, True, "SQP_Converged", {"iter_count": it}, time.perf_counter() - t_start,
                                   goal, t0)
                return dataclasses.replace(res, lam_x=lam_x, lam_g=lam_g, warm=warm)
            f_prev = f
            status = f"SQP unsettled after {it} QPs (violation {viol:.2g})"
        spent = time.perf_counter() - t_start
        if st.rti_first_fallback == "collocation":
            res = collocation()
            self._last_solver = self.collocation._last_solver
        else:
            res = self._ipopt(z0, p, lbw, ubw, goal, t0, warm=warm)
        return dataclasses.replace(res, solve_time_s=spent + res.solve_time_s, iterations=it + res.iterations,
                                   status=f"{res.status} (after {status})" if st.rti_first_iterations else res.status)

    def iterate(self, x0, goal, polygon=None, warm_start=None, *, iterations: int = 50, tol: float = 1e-8,
                t0: float = 0.0, spatial: Mapping | None = None) -> OCPResult:
        """Full-step SQP with the RTI's convex Hessian from ``warm_start`` (or the OCP's guess) until the step is
        below ``tol`` (scaled, max norm) or ``iterations``; for checking where the real-time iterations lead."""
        x0, goal, data, p, lbw, ubw = self._problem(x0, goal, polygon, None, None, spatial)
        z, lam, _ = self._start(warm_start, x0, goal, data)
        z = np.clip(z, lbw, ubw)
        lam_x, lam_g = lam if lam is not None else (None, None)
        t_start = time.perf_counter()
        ok, status, it = False, "", 0
        for it in range(1, iterations + 1):
            z_new, lam_x, lam_g, ok, status = self._qp_step(z, p, lbw, ubw, lam_x, lam_g)
            step = float(np.max(np.abs(z_new - z), initial=0.0))
            z = z_new
            if not ok or step < tol:
                break
        viol = self._violation(np.array(self._g(z, p)).ravel())
        ok = ok and step < tol and viol <= self.settings.rti_tol
        res = self._result(z, float(self._J(z, p)), ok, status if not ok else "SQP_Converged", {"iter_count": it},
                           time.perf_counter() - t_start, goal, t0)
        return dataclasses.replace(res, lam_x=lam_x, lam_g=lam_g, warm="primal_dual")

    def solve_ipopt(self, x0, goal, polygon=None, warm_start=None, *, t0: float = 0.0,
                    spatial: Mapping | None = None) -> OCPResult:
        """IPOPT on this shooting NLP to convergence from ``warm_start`` (or the guess): the reference optimum."""
        x0, goal, data, p, lbw, ubw = self._problem(x0, goal, polygon, None, None, spatial)
        z, _, _ = self._start(warm_start, x0, goal, data)
        return self._ipopt(np.clip(z, lbw, ubw), p, lbw, ubw, goal, t0, warm="cold")

    def _ipopt(self, z0, p, lbw, ubw, goal, t0, warm: str) -> OCPResult:
        self._last_solver = self._solver
        t_start = time.perf_counter()
        lam_x = lam_g = None
        try:
            sol = self._solver(x0=z0, p=p, lbx=lbw, ubx=ubw, lbg=self._lbg, ubg=self._ubg)
            stats = self._solver.stats()
            z = np.clip(np.array(sol["x"]).ravel(), lbw, ubw)
            lam_x, lam_g = np.array(sol["lam_x"]).ravel(), np.array(sol["lam_g"]).ravel()
            f = float(sol["f"])
            success, status = bool(stats.get("success", False)), str(stats.get("return_status", "unknown"))
        except RuntimeError as exc:
            stats, z, f = {}, z0, math.nan
            success, status = False, f"solver_exception: {exc}"
        elapsed = time.perf_counter() - t_start
        res = self._result(z, f, success, status, stats, elapsed, goal, t0)
        return dataclasses.replace(res, lam_x=lam_x, lam_g=lam_g, warm=warm, solver="ipopt (shooting)",
                                   linear_solver=self.ipopt_linear_solver)

    def _result(self, wopt, f, success, status, stats, elapsed, goal, t0) -> OCPResult:
        m = self.model
        x = wopt[self._ix] * m.x_scale
        u = wopt[self._iu] * m.u_scale
        mid = np.array(self._F_half.map(len(u))(x[:-1].T, u.T)).T
        xc = np.stack([mid, x[1:]], axis=1)
        slack = wopt[self._islack[1:]]
        return OCPResult(success=success, status=status, t=t0 + self.times, x=x, u=u, tau=m.tau(x, u),
                         commands=m.commands(x, u), command_names=m.command_names,
                         slack_max=float(np.max(slack, initial=0.0)), objective=f, solve_time_s=elapsed,
                         iterations=int(stats.get("iter_count", -1)), linear_solver=self.linear_solver,
                         solver="rti", goal=goal, xc=xc, tau_root=self.tau_root.copy(), w=wopt)

    def __repr__(self) -> str:
        st = self.settings
        return (f"RTIDockingOCP({self.model!r}, N={st.intervals}, T={st.horizon_s}, rk4_steps={st.rk4_steps}, "
                f"qp={st.rti_qp_solver!r}, vars={self.n_variables}, cons={self.n_constraints})")
