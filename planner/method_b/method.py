"""Method B as a planning method (thesis 3.2.4-3.2.6, eq. 3.2.34): road map, straight-line guess, one OCP.

``MethodB.plan`` poses one OCP from the vessel's current state to the dock pose with

- the convex spatial set S_s (``largest_convex_free_set``: the harbor itself when it is convex) on every hull
  vertex (3.2.34e, soft, as in the thesis), and
- one ellipse per known static obstacle on a set of hull points (3.2.34f), hard (no slack).

Warm start (Bitar et al. 2019: the optimisation locks onto the route of its guess). The straight-line guess
through the road map's reduced waypoints (``route.plan_roadmap`` + ``route.initial_guess``) on the first solve
and after every road-map rebuild; the previous plan shifted (``PlanningMethod._warm_start``) after a success.
The road map is rebuilt from the vessel's CURRENT pose whenever ``World.version`` changes (a ``replan`` event), and
after a failed solve or an expired plan, so a guess always starts where the vessel is. When a road-map guess
fails (IPOPT finds the guess's route infeasible), the same call solves again from rest at the current pose
(``hold_guess``), which satisfies every ellipse that does not already hold the vessel.

Road map on what the OCP sees. The road map is built first on the (scaled) ellipses, drawn as circumscribed
48-gons, and kept only if its route clears them by the hull's half-width everywhere; otherwise on the
obstacle polygons with ``margin`` = clearance + the largest ellipse bulge (Hausdorff distance between ellipse
and polygon outlines), which ``plan_roadmap`` steps down in narrow passages. A guess from that fallback may
cross an ellipse, and the OCP then ends in the local optimum of thesis 4.4.3
(``scenarios/limitation_local_optimum.toml``).

Ellipse margin (why the whole hull, not just its vertices, stays clear). 3.2.34f holds at the constrained hull
points at the interval boundaries only. Both gaps are closed with one chord bound: a segment of length L whose
end points lie outside k E (E with semi-axes a >= b, scaled by k) stays outside E if k >= sqrt(1 + (L / 2b)^2)
(in E's unit-circle coordinates the segment is at most L / b long and ends at radius >= k, so its nearest point
to the centre is at least sqrt(k^2 - (L / 2b)^2) away).

1. Between hull points: a hull edge passing over an obstacle shorter than the edge (Clipper: 66 m sides).
   Edges are split (``ocp.hull_points.HullPointEllipseConstraint``: the extra points are affine combinations
   of the vertices)
   until the growth that costs is at most ``MethodBSettings.max_growth`` for the smallest obstacle the
   scenario may show (at most ``max_hull_points`` points); the factor k_h of the longest remaining chord
   covers the rest.
2. Between interval boundaries: after each solve the plan is sampled ``samples_per_interval`` times per
   interval (the collocation polynomials); where the hull points enter k_h E, that obstacle's factor k_s grows
   by the depth of the dip and the OCP is solved again, warm-started from the plan (``max_repairs`` times).
   k_s only grows, so later replans keep it. No blanket sweep margin: measured, it grew the Clipper's
   ellipses by 28 % (bow swinging 46 m per 10 s interval in the guess) and closed passages.

E is ``geometry.ellipses.fit_ellipse(polygon, clearance_m)``: it encloses the obstacle grown by the clearance, the
room for the DP tracking error; fitted once per obstacle and cached, then scaled by k_h k_s per solve. Where the
hull points at the current or the dock pose lie inside a scaled ellipse (a vessel close to an obstacle, a dock
beside one), that ellipse is shrunk for the solve just enough to admit them; ``info['ellipse_warnings']`` says
when it then no longer covers its obstacle.

Soft land rows. The polygon's slack penalty k_s (per metre per second) must beat the objective's gain per
metre of cut corner, or a plan skirting a hard ellipse runs into the wall instead. The pseudo-Huber cost
(3.2.27) gains at most delta per metre; the quadratic cost (3.2.30) 2 q d at distance d, so for the Northern
Clipper the default 1e3 is raised (``_slack_weights``; measured: 13 m into the harbor wall before).

Moving obstacles stay out of the road map and S_s; ``planner.dynamic`` handles them (a hold while waiting for
one to pass, or predicted ellipses on the OCP). Planner code never imports the controller.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon

from ..base import PlanningMethod, PlanOutcome, ocp_settings
from ..dynamic import DynamicPolicy, DynamicSettings, policy_from_scenario
from ..errors import PlanInfeasible, PlannerConfigError
from ..geometry.ellipses import Ellipse, _splits_for, _world_points, chord_factor, fit_ellipse, hull_points
from ..geometry.polygons import coerce_polygon, hull_half_length, hull_half_width
from ..ocp.hull_points import HullPointEllipseConstraint
from ..ocp.models import PlanningModel
from ..ocp.rti import docking_ocp
from ..ocp.problem import (DockingOCP, HalfSpaceConstraint, OCPResult, OCPSettings, guess_from_trajectory,
                           hold_guess, polygon_halfspaces)
from ..world import World
from .route import RoadmapPlan, initial_guess, largest_convex_free_set, plan_roadmap

__all__ = ["MethodB", "MethodBSettings", "ENTITY_ROOT"]

ENTITY_ROOT = "world/method_b"
"""Rerun entity root of method B's geometry."""


# --------------------------------------------------------------------------------------------------------------
# Settings
# --------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MethodBSettings:
    """Method B's own knobs (the OCP's are ``OCPSettings``)."""

    clearance_m: float | None = None
    """Distance (m) the planned hull keeps from each obstacle outline, inside the ellipse: room for the DP
    tracking error. None: 10 % of the hull's length (0.5 m milliAmpere, 7.6 m Northern Clipper).
    ``from_scenario`` takes the scenario's ``planner.margin_m`` when it is set (> 0)."""
    max_growth: float = 0.05
    """Largest relative ellipse growth k_h - 1 wanted from the hull chords; hull edges are split to reach it."""
    max_hull_points: int = 12
    """Cap on the constrained hull points (vertices + inserted points); each costs one row per ellipse."""
    roadmap_margin_m: float | None = None
    """Extra clearance (m) beyond the hull half-width asked of the road map. None: clearance + ellipse bulge."""
    travel_fraction: float = 0.8
    """Share of the horizon the straight-line guess spends travelling (``initial_guess``); the rest at the dock."""
    samples_per_interval: int = 8
    """Samples per OCP interval at which a plan is checked against the clearance ellipses."""
    max_repairs: int = 2
    """Re-solves per plan with the ellipses grown where the plan dips into them between constrained instants."""
    active_ellipses: bool = True
    """Give the OCP only the ellipses that can bind (issue 15): those the solve's guess brings a hull point within
    ``near_level`` of (level q < near_level, q = 1 on the ellipse), plus any a solved plan enters at the checked
    samples (``samples_per_interval``), re-solved from that plan until it enters none. The plan then keeps
    outside every ellipse as with all of them in the OCP, whose size follows the ellipses that bind (a padding
    row costs IPOPT as much as a real one). False: every known obstacle's ellipse in every solve. With
    ``solver = "rti"`` the same holds (milliAmpere open harbor, 10 seeded obstacles off the route, warm replans:
    5.4 ms pruned, 24.4 ms with all 10 in the QP, 18.1 ms with 10 empty slots; IPOPT-pd 64 and 552 ms), and the
    OCP keeps the slots it grew to, so a replan stays a real-time iteration of the same OCP."""
    near_level: float = 4.0
    """The level below which a guess's hull point puts an ellipse in the solve (4: within twice its semi-axes)."""

    def __post_init__(self):
        for name in ("clearance_m", "roadmap_margin_m"):
            v = getattr(self, name)
            if v is not None and not (v >= 0 and math.isfinite(v)):
                raise PlannerConfigError(f"MethodBSettings.{name} must be a length >= 0 m or None, got {v!r}")
        if not (self.max_growth > 0 and math.isfinite(self.max_growth)):
            raise PlannerConfigError(f"MethodBSettings.max_growth must be > 0, got {self.max_growth!r}")
        if int(self.max_hull_points) != self.max_hull_points or self.max_hull_points < 3:
            raise PlannerConfigError(f"MethodBSettings.max_hull_points must be an integer >= 3, "
                                     f"got {self.max_hull_points!r}")
        for name in ("samples_per_interval", "max_repairs"):
            v = getattr(self, name)
            if int(v) != v or v < (1 if name == "samples_per_interval" else 0):
                raise PlannerConfigError(f"MethodBSettings.{name} must be a whole number >= "
                                         f"{1 if name == 'samples_per_interval' else 0}, got {v!r}")
        if not (self.near_level > 1 and math.isfinite(self.near_level)):
            raise PlannerConfigError(f"MethodBSettings.near_level must be a number > 1, got {self.near_level!r}")
        if not (0 < self.travel_fraction <= 1):
            raise PlannerConfigError(f"MethodBSettings.travel_fraction must lie in (0, 1], "
                                     f"got {self.travel_fraction!r}")


# --------------------------------------------------------------------------------------------------------------
# The method
# --------------------------------------------------------------------------------------------------------------


def _poly_key(poly: np.ndarray) -> bytes:
    return np.ascontiguousarray(poly, dtype=float).tobytes()


def _ellipse_outline(e: Ellipse, n: int = 64, *, circumscribe: bool = False) -> np.ndarray:
    """Closed outline (n + 1, 2) through n points of the ellipse, or (``circumscribe``) of an n-gon holding it."""
    th = np.linspace(0.0, 2 * math.pi, n + 1)
    c, s = math.cos(e.angle), math.sin(e.angle)
    grow = 1.0 / math.cos(math.pi / n) if circumscribe else 1.0
    lx, ly = grow * e.semi_axes[0] * np.cos(th), grow * e.semi_axes[1] * np.sin(th)
    return np.column_stack([e.center[0] + c * lx - s * ly, e.center[1] + s * lx + c * ly])


class MethodB(PlanningMethod):
    """Method B (thesis 3.2.34): one OCP to the dock, S_s plus obstacle ellipses, warm-started (module docstring).

    ``settings``: the OCP's (``max_ellipses`` = the obstacles known at the start; the OCP is rebuilt with more
    slots, ~3 s, if more appear); ``harbor``: water polygon (n, 2) (m); ``start``, ``dock``: poses (m, m, rad)
    used to size the half-space rows of S_s; ``expected_obstacles``: every static obstacle polygon the run may
    show (known and hidden), for the hull-point split; ``method_settings``: ``MethodBSettings``; ``dynamic``: what
    to do about moving obstacles (``planner.dynamic``; default: nothing). The hull is the model's.
    """

    name = "B"

    def __init__(self, model: PlanningModel, settings: OCPSettings, harbor, *, dock=None,
                 expected_obstacles: Sequence[np.ndarray] = (), start=None,
                 method_settings: MethodBSettings | None = None, dynamic=None):
        super().__init__(model, settings)
        self.dynamic = dynamic if dynamic is not None else DynamicPolicy(model.hull, DynamicSettings())
        self.harbor = np.asarray(coerce_polygon(harbor, "harbor").exterior.coords)[:-1]
        self.hull = np.asarray(model.hull, dtype=float)
        self.opts = method_settings or MethodBSettings()
        length = 2.0 * hull_half_length(self.hull)
        self.clearance = self.opts.clearance_m if self.opts.clearance_m is not None else 0.1 * length
        self.half_width = hull_half_width(self.hull)
        # hull-point split sized for the smallest obstacle the run may show
        minors = [fit_ellipse(p, self.clearance).semi_axes[1] for p in expected_obstacles]
        b_min = min(minors) if minors else math.inf
        target = 2.0 * b_min * math.sqrt((1.0 + self.opts.max_growth) ** 2 - 1.0)
        self.splits = _splits_for(self.hull, target, self.opts.max_hull_points)
        self.points = hull_points(self.hull, self.splits)
        self.hull_chord = float(np.max(np.linalg.norm(np.roll(self.points, -1, axis=0) - self.points, axis=1)))
        self._sweep_k: dict[int, float] = {}
        """Per obstacle id: the factor k_s that keeps the plan outside between the constrained instants."""
        n_rows = settings.max_halfspaces
        if dock is not None and start is not None:
            try:
                s_set = self._spatial_set(np.asarray(start, dtype=float), np.asarray(dock, dtype=float))
                n_rows = max(n_rows, len(polygon_halfspaces(s_set)[1]))
            except PlanInfeasible:
                pass
        self._ocp: DockingOCP | None = None
        self._ocp_shape = (0, 0)
        self._want_shape = (max(3, n_rows), 0 if self.opts.active_ellipses else int(settings.max_ellipses))
        self._base_ellipses: dict[int, tuple[bytes, Ellipse]] = {}
        self.roadmap: RoadmapPlan | None = None
        self.roadmap_on = ""
        """What the road map's free space excludes: "ellipses" (the OCP's obstacles) or "obstacles" (fallback)."""
        self.map_version: int | None = None
        self.s_set: Polygon | None = None
        self.s_set_error = ""
        self.guess: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        """The latest straight-line guess: t (N+1,) s, eta (N+1, 3), nu (N+1, 3)."""
        self.ellipses: list[Ellipse] = []
        self._recorded_serial = -1
        self._map_serial = 0
        self._need_guess = True
        self._last_ok = True
        self._no_path_reported = -1
        self.counts = {"plans": 0, "solves": 0, "solve_failures": 0, "roadmap_builds": 0, "guess_builds": 0,
                       "no_path_holds": 0, "repairs": 0}
        self.solve_times: list[float] = []
        self.last_info: dict[str, Any] = {}
        self._scales: dict[int, float] = {}
        """Per obstacle id: the factor applied to its clearance ellipse in the latest solve."""

    # ----------------------------------------------------------------------------------------------------------
    @classmethod
    def from_scenario(cls, scenario, model: PlanningModel) -> MethodB:
        pc = scenario.planner
        statics = [np.asarray(o.polygon, dtype=float) for o in scenario.obstacles if o.kind != "moving"]
        known = sum(1 for o in scenario.obstacles if o.kind == "known")
        settings = replace(ocp_settings(pc, len(scenario.harbor.polygon), vessel=scenario.vessel.model), max_ellipses=known)
        # Land is hard: the slack may buy off the margin, never the water's edge. B's ellipses are hard and its
        # harbor rows soft, so with unbounded slack a plan skirting an ellipse ran 14.9 m into land and the
        # vessel, tracking it, touched the shore (issue 14, milliAmpere, a wall's gap); bounded, that plan is
        # infeasible, counts as a failed solve and the vessel holds.
        settings = replace(settings, slack_max=min(settings.slack_max, settings.margin_m))
        opts = MethodBSettings(clearance_m=pc.margin_m if pc.margin_m > 0 else None)
        dynamic = policy_from_scenario(scenario, model.hull)
        return cls(model, settings, np.asarray(scenario.harbor.polygon, dtype=float), dock=scenario.dock.pose,
                   start=scenario.start.pose, expected_obstacles=statics, method_settings=opts, dynamic=dynamic)

    # ----------------------------------------------------------------------------------------------------------
    def _get_ocp(self, n_rows: int, n_ellipses: int) -> DockingOCP:
        want = (max(self._want_shape[0], n_rows), max(self._want_shape[1], n_ellipses))
        if self._ocp is None or want[0] > self._ocp_shape[0] or want[1] > self._ocp_shape[1]:
            st = replace(self.settings, max_halfspaces=want[0], max_ellipses=want[1])
            spatial = [HalfSpaceConstraint(st.max_halfspaces, st.margin_m)]
            if want[1] > 0:
                spatial.append(HullPointEllipseConstraint(want[1], st.ellipse_eps, self.splits))
            spatial += self.dynamic.pieces(st.ellipse_eps)
            self._ocp = docking_ocp(self.model, st, spatial=spatial)
            self._ocp_shape = want
            self._want_shape = want
        return self._ocp

    @property
    def ocp(self) -> DockingOCP:
        return self._get_ocp(0, 0)

    def _spatial_set(self, eta0: np.ndarray, dock: np.ndarray) -> Polygon:
        h = Polygon(self.harbor)
        keep = [eta0[:2], dock[:2]]
        keep += list(_world_points(self.hull, dock)[0]) + list(_world_points(self.hull, eta0)[0])
        keep = [p for p in keep if h.covers(shapely.Point(p))]
        return largest_convex_free_set(self.harbor, np.array(keep))

    def _statics(self, world: World) -> list:
        return [o for o in world.obstacles if not o.moving]

    def _base_ellipse(self, ob) -> Ellipse:
        poly = np.asarray(ob.polygon, dtype=float)
        key = _poly_key(poly)
        hit = self._base_ellipses.get(ob.id)
        if hit is None or hit[0] != key:
            hit = (key, fit_ellipse(poly, self.clearance))
            self._base_ellipses[ob.id] = hit
        return hit[1]

    def _roadmap_margin(self, statics) -> float:
        if self.opts.roadmap_margin_m is not None:
            return self.opts.roadmap_margin_m
        bulge = 0.0
        for ob in statics:
            e = self._base_ellipse(ob)
            k = chord_factor(self.hull_chord, e.semi_axes[1])
            ring = shapely.LinearRing(_ellipse_outline(Ellipse(e.center, e.semi_axes * k, e.angle), 96))
            bulge = max(bulge, shapely.hausdorff_distance(ring, coerce_polygon(ob.polygon, "obstacle").exterior))
        # the Hausdorff distance of the outlines bounds how far the ellipse reaches beyond the polygon
        return bulge

    def _build_roadmap(self, x0: np.ndarray, world: World) -> None:
        statics = self._statics(world)
        eta0 = np.asarray(x0[:3], dtype=float)
        dock = np.asarray(world.dock, dtype=float)
        self.roadmap_on = "ellipses"
        rm = None
        if statics:
            ellipses, _ = self._scaled_ellipses(statics, eta0, dock)
            # only a route that keeps the whole hull width clear of the ellipses counts: a narrower one is a guess
            # the OCP cannot follow (with soft land rows it squeezes the hull into the harbor wall, measured 2 m)
            rm = plan_roadmap(self.harbor, [_ellipse_outline(e, 48, circumscribe=True)[:-1] for e in ellipses],
                              eta0, dock, self.hull, inflation_fractions=(1.0,))
        if rm is None or rm.no_path or rm.inflation < (1.0 - 1e-9) * rm.full_inflation:
            self.roadmap_on = "obstacles"
            rm = plan_roadmap(self.harbor, [o.polygon for o in statics], eta0, dock, self.hull,
                              margin=self._roadmap_margin(statics))
        self.roadmap = rm
        self.counts["roadmap_builds"] += 1
        try:
            self.s_set, self.s_set_error = self._spatial_set(eta0, dock), ""
        except (PlanInfeasible, PlannerConfigError) as exc:
            self.s_set, self.s_set_error = None, str(exc)
        self._map_serial += 1

    def _make_guess(self, t: float, x0: np.ndarray, dock: np.ndarray):
        rm = self.roadmap
        st = self.settings
        tg, eta, nu = initial_guess(rm.waypoints, x0[:3], dock, st.horizon_s, st.intervals,
                                    travel_fraction=self.opts.travel_fraction)
        self.guess = (tg + t, eta, nu)
        self.counts["guess_builds"] += 1
        self._map_serial += 1
        return guess_from_trajectory(self.model, tg + t, eta, nu, x0=x0)

    def _hold_guess(self, t: float, x0: np.ndarray, dock: np.ndarray):
        return hold_guess(self.model, x0, dock, None,
                          t + np.linspace(0.0, self.settings.horizon_s, self.settings.intervals + 1))

    def _hull_factor(self, e: Ellipse) -> float:
        return chord_factor(self.hull_chord, float(e.semi_axes[1]))

    def _near(self, ellipses: Sequence[Ellipse], guess) -> set[int]:
        """Indices of the ellipses a hull point of the guess's poses comes within ``near_level`` of."""
        if guess is None or not ellipses:
            return set(range(len(ellipses))) if guess is None else set()
        pts = _world_points(self.points, np.asarray(guess.x, dtype=float)[:, :3]).reshape(-1, 2)
        return {i for i, e in enumerate(ellipses) if float(np.min(e.level(pts))) < self.opts.near_level}

    def _entered(self, res: OCPResult, ellipses: Sequence[Ellipse], active: set[int]) -> set[int]:
        """Indices of the ellipses not in the solve that the plan's hull points enter (level < 1) at the boundary
        instants or at ``samples_per_interval`` samples per interval."""
        rest = [i for i in range(len(ellipses)) if i not in active]
        if not rest:
            return set()
        m = self.opts.samples_per_interval
        ts = np.linspace(res.t[0], res.t[-1], m * (len(res.t) - 1) + 1)
        pts = _world_points(self.points, res.sample(ts)[:, :3]).reshape(-1, 2)
        return {i for i in rest if float(np.min(ellipses[i].level(pts))) < 1.0}

    def _dips(self, res: OCPResult, statics, skip: set[int]) -> dict[int, float]:
        """Obstacles whose clearance ellipse (times the hull-chord factor) the planned hull points enter between
        the constrained instants: id -> least level (< 1), from ``samples_per_interval`` samples per interval."""
        m = self.opts.samples_per_interval
        ts = np.linspace(res.t[0], res.t[-1], m * (len(res.t) - 1) + 1)
        pts = _world_points(self.points, res.sample(ts)[:, :3]).reshape(-1, 2)
        out = {}
        for ob in statics:
            if ob.id in skip:
                continue
            e = self._base_ellipse(ob)
            q = float(np.min(e.level(pts))) / self._hull_factor(e) ** 2
            if q < 1.0 - 1e-6:
                out[ob.id] = q
        return out

    def _slack_weights(self, ocp: DockingOCP, x0: np.ndarray, dock: np.ndarray):
        """Objective weights whose slack weight beats the first-order gain of cutting into land, or None.

        The polygon constraint (3.2.34e) is soft with a linear penalty k_s per metre per second; cutting a
        corner by s metres saves at most the objective's marginal cost of position times s. For the pseudo-Huber
        cost (3.2.27) that is bounded by delta; for the quadratic cost (3.2.30) it is 2 q d, d the distance to the
        dock, so the default k_s = 1e3 is far too low for the Northern Clipper 400 m out (measured: the plan ran
        13 m into the harbor wall to skirt a hard ellipse). k_s is raised to ten times the bound."""
        w = ocp.objective.weights
        if hasattr(w, "Q_eta"):
            d = max(1.0, math.hypot(x0[0] - dock[0], x0[1] - dock[1]))
            need = 10.0 * 2.0 * max(w.Q_eta[0], w.Q_eta[1]) * d
        elif hasattr(w, "delta"):
            need = 10.0 * w.delta
        else:
            return None
        return None if w.slack >= need else replace(w, slack=need)

    def _scaled_ellipses(self, statics, x0: np.ndarray, dock: np.ndarray) -> tuple[list[Ellipse], list[str]]:
        out, warnings = [], []
        self._shrunk: set[int] = set()
        must = np.vstack([_world_points(self.points, x0[:3])[0], _world_points(self.points, dock)[0]])
        for ob in statics:
            e = self._base_ellipse(ob)
            b = e.semi_axes[1]
            k = self._hull_factor(e) * self._sweep_k.setdefault(ob.id, 1.0)
            q = float(np.min(e.level(must)))  # level w.r.t. the clearance ellipse; k E holds a point if q < k^2
            if q < k * k:
                k = math.sqrt(q) * (1.0 - 1e-3)
                shrunk = Ellipse(e.center, e.semi_axes * k, e.angle)
                if float(np.max(shrunk.level(np.asarray(ob.polygon, dtype=float)))) > 1.0:
                    warnings.append(f"obstacle {ob.id}: the current or dock hull lies inside its enclosing ellipse; "
                                    f"the ellipse no longer covers the whole obstacle")
                self._shrunk.add(ob.id)
            out.append(Ellipse(e.center, e.semi_axes * k, e.angle))
            self._scales[ob.id] = float(k)
        return out, warnings

    def _ellipses_on_route(self, waypoints, x0: np.ndarray, ellipses, statics) -> list[int]:
        """The obstacles whose (scaled) ellipses overlap across the road map's route ahead of the vessel: the route
        runs through free water between them, but the OCP keeps the hull points outside every ellipse, so a stretch
        covered by two ellipses at once (two wall pieces' ellipses closing a gap the hull fits through) is closed to
        it (issue 14). One ellipse over the route is not evidence: the OCP can swing around it."""
        pts = np.asarray(waypoints, dtype=float)
        if len(pts) < 2 or not ellipses:
            return []
        # from the waypoint nearest the vessel on, sampled every quarter of the hull's width
        i0 = int(np.argmin(np.hypot(*(pts - x0[:2]).T)))
        pts = np.vstack([x0[:2], pts[i0 + 1:]]) if i0 + 1 < len(pts) else pts[-2:]
        step = max(0.05, 0.5 * self.half_width)
        samples = [pts[0]]
        for a, b in zip(pts[:-1], pts[1:]):
            n = max(1, int(math.ceil(float(np.hypot(*(b - a))) / step)))
            samples.extend(a + (b - a) * (j / n) for j in range(1, n + 1))
        samples = np.asarray(samples)
        inside = np.array([e.level(samples) < 1.0 for e in ellipses])  # (ellipses, samples)
        closed = inside.sum(axis=0) >= 2  # a sample inside two ellipses: they overlap across the route
        return sorted(int(ob.id) for ob, row in zip(statics, inside) if np.any(row & closed))

    def _guess_kind(self, t: float) -> str:
        """The warm start of this solve: "roadmap" (the straight-line guess: first solve, after a map change, after
        a failed solve or an expired plan) or "shifted" (the previous plan moved on, after a success). A failed
        road-map solve is retried in the same call from "hold" (at rest where the vessel is)."""
        if self._need_guess or not self._last_ok:
            return "roadmap"
        return "shifted" if self._warm_start(t) is not None else "roadmap"

    def _no_path(self, t, x0, dock, why: str, version: int, events: list, info: dict) -> PlanOutcome:
        """Hold where the vessel is; the ``no_path`` event once per map version."""
        self.counts["no_path_holds"] += 1
        self._need_guess = True
        if self._no_path_reported != version:
            self._no_path_reported = version
            events.append(("no_path", f"method B: {why}; holding position", {}))
        info["no_path"] = True
        self.last_info = info
        return PlanOutcome(self.hold(t, x0, "no_path"), dock, events, info)

    def _blocked(self) -> str:
        if self.roadmap.no_path:
            return self.roadmap.reason
        return f"no convex spatial set: {self.s_set_error}" if self.s_set is None else ""

    # ----------------------------------------------------------------------------------------------------------
    def plan(self, t: float, x0: np.ndarray, world: World) -> PlanOutcome:
        """The plan at ``t`` (module docstring), then the moving-obstacle policy (a hold while waiting for one to
        pass; ``planner.dynamic``)."""
        x0 = np.asarray(x0, dtype=float)
        if self.dynamic.waiting:
            self._need_guess = True  # the plan to resume with starts from the current pose, road-map guess
        out = self._plan(t, x0, world)
        return self.dynamic.apply(t, x0, world, out, lambda status: self.hold(t, x0, status))

    def wants_replan(self, t: float, x0: np.ndarray, world: World) -> bool:
        """Between planning instants: does a moving obstacle call for a plan now (``planner.dynamic``)?"""
        return self.dynamic.wants_replan(t, np.asarray(x0, dtype=float), world)

    def _plan(self, t: float, x0: np.ndarray, world: World) -> PlanOutcome:
        dock = np.asarray(world.dock, dtype=float)
        events: list[tuple[str, str, dict]] = []
        self.counts["plans"] += 1
        statics = self._statics(world)
        fresh = self.roadmap is None or world.version != self.map_version
        if fresh:
            old = self.map_version
            self._build_roadmap(x0, world)
            self.map_version = world.version
            self._need_guess = True
            if old is not None:
                events.append(("replan", f"map changed (version {old} -> {world.version}): road map rebuilt from "
                               f"the current pose ({x0[0]:.1f}, {x0[1]:.1f})",
                               {"map_version": int(world.version), "obstacles": len(statics),
                                "roadmap_nodes": len(self.roadmap.nodes),
                                "waypoints": len(self.roadmap.waypoints), "no_path": bool(self.roadmap.no_path)}))
        kind = "roadmap" if fresh else self._guess_kind(t)
        if kind == "roadmap" and not fresh:
            self._build_roadmap(x0, world)  # a fresh route from where the vessel is now
        rm = self.roadmap
        info: dict[str, Any] = {"map_version": int(world.version), "roadmap_nodes": len(rm.nodes),
                                "waypoints": len(rm.waypoints), "inflation_m": float(rm.inflation),
                                "roadmap_on": self.roadmap_on}
        if self._blocked():
            return self._no_path(t, x0, dock, self._blocked(), world.version, events, info)
        if kind == "roadmap":
            warm = self._make_guess(t, x0, dock)
        else:
            warm = self._warm_start(t)
        info["guess"] = kind
        self._need_guess = False

        ellipses, warnings = self._scaled_ellipses(statics, x0, dock)
        closing = self._ellipses_on_route(rm.waypoints, x0, ellipses, statics)
        if closing:  # evidence for the hybrid method: the road map's passage is closed to the OCP
            info["ellipses_block_route"] = closing
        n_rows = len(polygon_halfspaces(self.s_set)[1])
        active = self._near(ellipses, warm) if self.opts.active_ellipses else set(range(len(ellipses)))

        def subset():
            return [ellipses[i] for i in sorted(active)] or None

        ocp = self._get_ocp(n_rows, len(active))
        weights = self._slack_weights(ocp, x0, dock)
        moving = self.dynamic.spatial(t, x0, world, t + ocp.times, self.previous) or None
        guess_kind, spent, iters = kind, 0.0, 0

        def solve_from_guess():
            """The solve from the guess, and from rest where the vessel is if the guess fails: (result, kind)."""
            nonlocal spent, iters
            res = ocp.solve(x0, dock, polygon=self.s_set, ellipses=subset(), warm_start=warm, weights=weights,
                            t0=t, spatial=moving)
            spent, iters = spent + res.solve_time_s, iters + max(res.iterations, 0)
            if not res.success and (guess_kind == "roadmap" or (moving and moving.get("moving_ellipses"))):
                # the straight-line guess (or, with predicted moving obstacles, the shifted plan) crosses what the
                # constraints forbid (IPOPT: "infeasible"): start again at rest where the vessel is, which every
                # ellipse that does not hold the vessel admits
                again = ocp.solve(x0, dock, polygon=self.s_set, ellipses=subset(),
                                  warm_start=self._hold_guess(t, x0, dock), weights=weights, t0=t, spatial=moving)
                spent, iters = spent + again.solve_time_s, iters + max(again.iterations, 0)
                info["guess_failed"] = f"{guess_kind}: {res.status}"
                info["guess"] = "hold"
                return replace(again, solve_time_s=spent, iterations=iters), "hold"
            return res, guess_kind

        res, kind = solve_from_guess()
        # the ellipses left out that the plan enters: into the solve, and solve again from the plan
        added = 0
        while res.success and self.opts.active_ellipses:
            entered = self._entered(res, ellipses, active)
            if not entered:
                break
            active |= entered
            added += len(entered)
            ocp = self._get_ocp(n_rows, len(active))
            again = ocp.solve(x0, dock, polygon=self.s_set, ellipses=subset(), warm_start=res, weights=weights,
                              t0=t, spatial=moving)
            spent, iters = spent + again.solve_time_s, iters + max(again.iterations, 0)
            res = replace(again, solve_time_s=spent, iterations=iters)
        if not res.success and len(active) < len(ellipses):
            # with part of the ellipses the solve failed: solve as without the pruning, every ellipse from the
            # same guess. IPOPT's infeasibility is local: measured on a cluttered seeded harbor (milliAmpere,
            # cluttered 7), B with the 5 ellipses near the road map's guess was "infeasible" at every plan and the
            # vessel never left the start, where with all 18 the same guess solved in 33 iterations (docked at
            # 203.9 s)
            info["subset_failed"] = f"{len(active)} of {len(ellipses)} ellipses: {res.status}"
            info.pop("guess_failed", None)
            info["guess"] = guess_kind
            active = set(range(len(ellipses)))
            ocp = self._get_ocp(n_rows, len(active))
            res, kind = solve_from_guess()
        # repair: grow the ellipses the plan dips into between the constrained instants and solve again
        repairs = 0
        index = {ob.id: i for i, ob in enumerate(statics)}
        while res.success and repairs < self.opts.max_repairs:
            dips = self._dips(res, statics, self._shrunk)
            if not dips:
                break
            for i, q in dips.items():
                self._sweep_k[i] *= (1.0 + 1e-2) / math.sqrt(max(q, 0.25))
                active.add(index[i])
            ellipses, warnings = self._scaled_ellipses(statics, x0, dock)
            ocp = self._get_ocp(n_rows, len(active))
            again = ocp.solve(x0, dock, polygon=self.s_set, ellipses=subset(), warm_start=res,
                              weights=weights, t0=t, spatial=moving)
            spent, iters, repairs = spent + again.solve_time_s, iters + max(again.iterations, 0), repairs + 1
            if not again.success:
                warnings.append(f"repair solve failed ({again.status}); kept the plan that dips between samples")
                break
            res = again
        if repairs or "guess_failed" in info or "subset_failed" in info:
            res = replace(res, solve_time_s=spent, iterations=iters)
            if res.success and self._dips(res, statics, self._shrunk):
                warnings.append("the plan still dips into a clearance ellipse between the constrained instants")
        self.ellipses = ellipses
        self.counts["solves"] += 1
        self.counts["repairs"] += repairs
        self.solve_times.append(float(res.solve_time_s))
        self._last_ok = bool(res.success)
        if res.success:
            self.previous = res
        else:
            self.counts["solve_failures"] += 1
        if self.opts.active_ellipses:
            info["ellipses_in_solve"] = len(active)
            info["ellipses_added"] = added
        info.update({"ellipse_scale": [self._scales[o.id] for o in statics],
                     "hull_points": len(self.points), "repairs": repairs, "slack_max_m": float(res.slack_max)})
        if warnings:
            info["ellipse_warnings"] = warnings
        self.last_info = info
        return PlanOutcome(res, dock, events, info)

    # ----------------------------------------------------------------------------------------------------------
    def summary(self) -> dict[str, Any]:
        rm = self.roadmap
        times = np.array(self.solve_times) if self.solve_times else np.zeros(0)
        return {
            "roadmap_nodes": 0 if rm is None else len(rm.nodes),
            "waypoints": 0 if rm is None else len(rm.waypoints),
            "inflation_m": None if rm is None else float(rm.inflation),
            "roadmap_on": self.roadmap_on,
            "no_path": bool(rm is not None and rm.no_path) or self.s_set_error != "",
            "clearance_m": float(self.clearance),
            "hull_points": len(self.points),
            "ellipses": len(self.ellipses),
            "ellipse_scale_max": max(self._scales.values(), default=None),
            "solve_time_first_s": float(times[0]) if times.size else None,
            "solve_time_median_s": float(np.median(times)) if times.size else None,
            "solve_time_max_s": float(times.max()) if times.size else None,
            **self.counts,
            **self.dynamic.summary(),
        }

    def record(self, recorder, t: float, world: World) -> None:
        """Log the road map when it is built or re-built (triangles, medial axis, the A* route, waypoints, the initial
        guess, the obstacle ellipses), on the timeline at ``t`` as method A logs its route, so a re-build after a
        detection shows when it happened."""
        if self.roadmap is None or self._recorded_serial == self._map_serial:
            return
        import rerun as rr

        from messages.recording import COLORS

        self._recorded_serial = self._map_serial
        rm = self.roadmap
        root = ENTITY_ROOT
        recorder.set_time(t)
        recorder.log(f"{root}/triangles", rr.LineStrips2D([np.vstack([tr, tr[:1]]) for tr in rm.triangles],
                                                          colors=[COLORS["graph"]], radii=0.05)
                     if len(rm.triangles) else rr.Clear(recursive=False))
        recorder.log(f"{root}/medial_axis", rr.LineStrips2D([rm.nodes[list(e)] for e in rm.edges],
                                                            colors=[COLORS["medial_axis"]], radii=0.08)
                     if len(rm.edges) else rr.Clear(recursive=False))
        recorder.log(f"{root}/route", rr.LineStrips2D([rm.path] if len(rm.path) else [],
                                                      colors=[COLORS["route"]], radii=0.15))
        recorder.log(f"{root}/waypoints", rr.Points2D(rm.waypoints, colors=[COLORS["waypoints"]], radii=0.6,
                                                      labels=[f"w{k + 1}" for k in range(len(rm.waypoints))]))
        recorder.log(f"{root}/initial_guess", rr.LineStrips2D([self.guess[1][:, :2]], colors=[COLORS["guess"]],
                                                              radii=0.12)
                     if self.guess is not None else rr.Clear(recursive=False))
        recorder.log(f"{root}/ellipses", rr.LineStrips2D([_ellipse_outline(e) for e in self.ellipses],
                                                         colors=[COLORS["ellipses"]], radii=0.1))
