"""Method A's planner: the switched OCP over the waypoints of the region route (thesis 3.2.6 eq. 3.2.33, 3.2.7).

``planner.method_a.route`` gives the route: regions r_0 .. r_m of the tangential decomposition, the waypoints
eta_w,1 .. eta_w,m (overlap centroids, heading along the route) and the dock pose eta_w,m+1. This module turns
the route into plans. At every planning instant it

1. searches the route on the first call and again whenever ``World.version`` changes (the map changed) or
   the vessel's CO has left the region it should be in, always from the vessel's pose now (``replan`` event);
   no route gives a stop-and-hold plan and a ``no_path`` event, never an exception;
2. applies the switching rule of 3.2.7: waypoint j is left for j + 1 as soon as the whole hull is inside the
   overlap O_{r_j r_j+1} that holds waypoint j (``route.active_waypoint``; a ``waypoint_switch`` event);
3. solves ONE OCP (3.2.33) towards the active waypoint's goal pose with every hull vertex inside region r_j
   (3.2.33e), warm-started from the previous plan shifted when the goal is unchanged, else the line guess;
4. hands the plan to the moving-obstacle policy (``planner.dynamic``): under ``wait`` a hold at the current
   pose while a moving obstacle in range crosses it, under ``predict`` the obstacles' predicted ellipses are
   constraints of that OCP. Moving obstacles never enter the decomposition.

Closed loop (DP, milliAmpere, thesis 4.2.1) the planner runs every ``period_s``, so a switch happens at the
first planning instant with the hull in the overlap. Open loop (the Clipper, thesis 4.1.1) the scenario sets
``period_s = horizon_s``: every call is one segment of length T, planned from the state where the previous
segment ended, and the same rule decides at T whether the next segment aims at the next waypoint. Unlike the
thesis, which switches at T unconditionally, a segment that ends with the hull not yet in the overlap (the
replayed plant drifted from the plan) is followed by another segment to the same waypoint, since the next
region could not hold the hull; after the last segment planning continues towards the dock until the run
ends. So the segments always chain. (A shorter ``period_s`` open loop works too: replanning from the
measured state then corrects the replay drift, and switching happens as in closed loop.)

Goal poses (what the OCP aims at). The dock is the dock. An intermediate goal lies inside its overlap with
the hull at least ``margin_m + switch_margin_m`` inside it, at the route heading if the hull fits so, else at
the nearest heading (5 degree steps) where it does: at a goal where the hull does not fit the switching rule
could never fire and the vessel would stay there. Its position (``MethodASettings.goal_point``):

- ``centroid`` (thesis 3.2.3): the overlap centroid, or the centroid of the positions where the hull fits.
  Used open loop, where the vessel really stops at the goal: deep inside the overlap, a segment that drifts
  still ends inside it.
- ``exit``: the position nearest the next goal, heading along the leg to it (goals are made from the dock
  backwards). Used closed loop, where the vessel never gets there: the switch fires when it enters the
  overlap, and a goal at the far side of the overlap keeps the plan at speed until then instead of braking
  for the centroid. This is the "do not stop at intermediate waypoints" of 3.2.7 carried into the plan; on
  the thesis 4.2 geometry (scenarios/milliampere_obstacles_closed_loop.toml) it docks ~12 % sooner than the
  centroid: 245 s vs 278 s.

Margin. Planned hulls touch the region edges, which are obstacle edges extended, and a DP controller tracks
a plan made with a simpler model than the plant's (milliAmpere: diagonal planning model vs the coupled
simulation model) to within a few decimetres; an open-loop replay drifts metres (``default_margin``).
``margin_m`` (``OCPSettings.margin_m``, the scenario's ``planner.margin_m``) moves every region edge inward by
that much so these errors do not become collisions. It also applies at the quay, so it must stay below the
dock's clearance to the quay.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..base import PlanOutcome, PlanningMethod, ocp_settings
from ..dynamic import DynamicPolicy, DynamicSettings, policy_from_scenario
from ..errors import PlannerConfigError
from ..geometry.polygons import clip_convex, hull_at_pose, points_in_halfspaces, rotation
from ..ocp.models import PlanningModel
from ..ocp.problem import DockingOCP, HalfSpaceConstraint, OCPResult, OCPSettings, hold_guess
from ..ocp.rti import docking_ocp
from ..world import World
from .route import PathCost, RegionPlan, active_waypoint, plan_region_path

__all__ = ["GOAL_POINTS", "MethodA", "MethodASettings", "default_margin", "waypoint_goals"]

_ENTITY = "world/method_a"
GOAL_POINTS = ("exit", "centroid")
"""Where an intermediate goal lies in its overlap (``MethodASettings.goal_point``)."""


@dataclass(frozen=True)
class MethodASettings:
    """Method A's own settings (the OCP's are ``OCPSettings``)."""

    open_loop: bool = False
    """True when the planned thrust is replayed into the plant (control.mode = 'open_loop', thesis 4.1.1)."""
    cost: PathCost = PathCost()
    """Cost of a route for A* (``route.PathCost``)."""
    switch_tol_m: float = 0.05
    """Containment tolerance of the switching rule (m): the hull may stick out of the overlap by this much."""
    switch_margin_m: float = 0.1
    """Clearance (m) the hull keeps inside the overlap at an intermediate goal pose, so the switch can fire,
    on top of the OCP's ``margin_m``."""
    route_room_m: float = 0.05
    """What an overlap on the route must hold the hull with beyond ``switch_margin_m`` (m; ``MethodA.fit_margin``):
    room for the goal pose, which is otherwise a single pose the tracked hull must hit to the switching
    tolerance."""
    leave_tol_m: float = 0.5
    """The route is searched again when the CO is this far (m) outside the region it should be in."""
    goal_point: str = "auto"
    """Where in its overlap an intermediate goal lies: 'exit' (nearest the next goal), 'centroid' (thesis
    3.2.3) or 'auto': exit in closed loop, centroid open loop (see the module docstring)."""

    def __post_init__(self):
        for name in ("switch_tol_m", "switch_margin_m", "route_room_m", "leave_tol_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise PlannerConfigError(f"MethodASettings.{name} must be a finite number >= 0 m, got {v!r}")
        if self.goal_point not in (*GOAL_POINTS, "auto"):
            raise PlannerConfigError(f"MethodASettings.goal_point must be 'auto' or one of {GOAL_POINTS}, got "
                                     f"{self.goal_point!r}")

    @property
    def resolved_goal_point(self) -> str:
        """``goal_point`` with 'auto' resolved for the control mode."""
        if self.goal_point != "auto":
            return self.goal_point
        return "centroid" if self.open_loop else "exit"


def default_margin(model: PlanningModel, open_loop: bool) -> float:
    """Inward margin (m) of the regions when the scenario sets none: 10 % of the beam in closed loop
    (milliAmpere 0.28 m; DP tracking errors of the FMU stay below that), 15 % open loop (Clipper 2.7 m: a
    250 s segment replayed into the plant, whose azimuths turn at full rate to the commanded angle while the
    plan turns them gradually, drifts 1-7 m from the plan, measured)."""
    beam = float(np.ptp(model.hull[:, 1]))
    return (0.15 if open_loop else 0.1) * beam


def waypoint_goals(route: RegionPlan, margin: float = 0.1, goal_point: str = "exit",
                   step_deg: float = 5.0, floor: float | None = None) -> list[np.ndarray]:
    """The goal pose [x, y, psi] of the OCP towards each waypoint of ``route`` (see the module docstring).

    The last is the dock pose. An intermediate goal lies in its overlap, at a heading at which the hull fits
    inside the overlap shrunk by ``margin`` (m): the route heading if possible, else the nearest one in
    ``step_deg`` steps. Its position: ``goal_point = "centroid"`` the waypoint of thesis 3.2.3 (the overlap
    centroid) when the hull fits there, else the centroid of the positions where it fits; ``"exit"`` the
    position nearest the next goal, with the heading of the leg to it. Goals are made from the dock backwards,
    so each ``exit`` goal knows the next one. With ``floor`` given, an overlap the hull fits nowhere with
    ``margin`` to spare is fitted with the largest margin, down to ``floor``, that fits: the hull as far inside as
    the overlap allows, so both regions' OCPs (whose margins are soft) can hold it there, and the switching rule
    fires (the route keeps only overlaps that hold it with ``floor``, ``MethodA.fit_margin``). If the hull fits
    nowhere even so, the plain waypoint.
    """
    if goal_point not in GOAL_POINTS:
        raise PlannerConfigError(f"goal_point must be one of {GOAL_POINTS}, got {goal_point!r}")
    m = len(route.path_overlaps)
    goals: list[np.ndarray] = [np.asarray(route.waypoints[m], dtype=float).copy()]
    for j in range(m - 1, -1, -1):
        wp = np.asarray(route.waypoints[j], dtype=float)
        o = route.overlaps[route.path_overlaps[j]]
        nxt = goals[0]
        goal = wp.copy()
        margins = (margin, margin if floor is None else min(margin, floor))
        if goal_point == "centroid":
            found = _fit_first(route.hull, o, wp[2], margins, step_deg)
            if found is not None:
                psi, feasible, shrunk = found
                inside = np.all(o.A @ wp[:2] <= shrunk + 1e-9)
                goal = np.array([*(wp[:2] if inside else _centroid(feasible)), psi])
        else:
            psi_route = wp[2]
            for _ in range(3):  # the heading depends on the point and the feasible set on the heading
                found = _fit_first(route.hull, o, psi_route, margins, step_deg)
                if found is None:
                    break
                psi, feasible, _ = found
                point = _nearest_in_polygon(feasible, nxt[:2])
                goal = np.array([point[0], point[1], psi])
                d = nxt[:2] - point
                if math.hypot(*d) < 1e-6:
                    break
                new = math.atan2(d[1], d[0])
                if abs(math.remainder(new - psi_route, 2 * math.pi)) < 1e-3:
                    break
                psi_route = new
        goals.insert(0, goal)
    return goals


def admit_pose(A: np.ndarray, b: np.ndarray, hull: np.ndarray, pose, margin: float) -> np.ndarray:
    """Offsets ``b`` of a region's half-spaces ``A p <= b``, each moved out just enough that the hull at ``pose``
    fits with ``margin`` (m) to spare; rows it fits already keep their value exactly, and so do rows the hull at
    ``pose`` crosses (a pose outside the region gives no licence to leave it).

    A leg's OCP keeps the hull ``margin_m`` inside its region, softly, but the pose the leg must reach may lie
    closer: the dock (5 m off the quay, an obstacle's tangent passing 1.1 m from the hull there; the Clipper came
    to rest 2.1 m short, 1000 s until the time limit), or a goal in an overlap too narrow for the full margin (a
    1.3-beam gap, fitted with at least what the slack cannot buy, ``MethodA.fit_margin``: reached only with all
    the slack there is, every solve was infeasible). So on each leg the margin gives way on the rows the leg's
    goal needs, by what it needs. Only for the goal, and only for a goal inside the region: a relaxed row is
    relaxed along the whole leg (relaxed for the pose a leg starts from, and for a plain-waypoint goal outside
    its region, the margin came off a narrow corridor's walls and the milliAmpere touched an obstacle by 6 um in
    the partial map)."""
    reach = np.max(A @ hull_at_pose(hull, pose).T, axis=1)
    need = reach + margin
    return np.where((need > b) & (reach <= b), need, b)


def _fit_first(hull: np.ndarray, o, psi0: float, margins: tuple[float, float], step_deg: float,
               tol: float = 0.01):
    """``_fit`` with ``margins[0]``, else with the largest margin in [margins[1], margins[0]] at which the hull fits
    (bisection to ``tol`` m); None if it fits nowhere with ``margins[1]``, even at 1 degree steps (the route's
    fit test tries headings on another grid, so a tight overlap it keeps may fit only between this one's)."""
    hi, lo = margins
    found = _fit(hull, o, psi0, hi, step_deg)
    if found is not None or lo >= hi:
        return found
    best = _fit(hull, o, psi0, lo, step_deg)
    if best is None and step_deg > 1.0:
        step_deg = 1.0
        best = _fit(hull, o, psi0, lo, step_deg)
    if best is None:
        return None
    while hi - lo > tol:
        mid = 0.5 * (hi + lo)
        f = _fit(hull, o, psi0, mid, step_deg)
        if f is None:
            hi = mid
        else:
            lo, best = mid, f
    return best


def _fit(hull: np.ndarray, o, psi0: float, margin: float, step_deg: float):
    """(heading, feasible CO positions, shrunk offsets) at the heading nearest ``psi0`` where the hull fits
    inside overlap ``o`` with ``margin`` to spare; None if it fits at none."""
    n = int(round(180.0 / step_deg))
    for k in [0] + [s * i for i in range(1, n + 1) for s in (1, -1)]:
        psi = float(psi0 + math.radians(step_deg) * k)
        shrunk = o.b - np.max(o.A @ (rotation(psi) @ hull.T), axis=1) - margin
        feasible = clip_convex(o.vertices, o.A, shrunk)
        if len(feasible) >= 3:
            return psi, feasible, shrunk
    return None


def _nearest_in_polygon(v: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The point of the convex polygon ``v`` (k, 2) nearest ``p``."""
    a, b = v, np.roll(v, -1, axis=0)
    d = b - a
    cross = d[:, 0] * (p[1] - a[:, 1]) - d[:, 1] * (p[0] - a[:, 0])
    if np.all(cross >= 0) or np.all(cross <= 0):
        return np.asarray(p, dtype=float).copy()
    dd = np.einsum("ij,ij->i", d, d)
    s = np.clip(np.einsum("ij,ij->i", p - a, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    q = a + s[:, None] * d
    return q[np.argmin(np.hypot(*(q - p).T))]


def _centroid(v: np.ndarray) -> np.ndarray:
    x, y = v[:, 0], v[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    a = cross.sum() / 2.0
    if abs(a) < 1e-12:
        return v.mean(axis=0)
    return np.array([((x + xn) * cross).sum(), ((y + yn) * cross).sum()]) / (6.0 * a)


@dataclass
class _Leg:
    """Bookkeeping of one waypoint of one route, for the summary."""

    route: int
    waypoint: int
    t_start: float
    t_switch: float | None = None
    solves: int = 0
    failures: int = 0
    solve_time_s: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        return {"route": self.route, "waypoint": self.waypoint, "t_start": self.t_start, "t_switch": self.t_switch,
                "solves": self.solves, "failures": self.failures, "solve_time_s": round(self.solve_time_s, 4)}


class MethodA(PlanningMethod):
    """Method A: tangential decomposition, A* over overlapping regions, switched OCP (module docstring).

    ``model``: the planning model; ``settings``: the OCP settings (``max_halfspaces`` is only the size of the
    first OCP built: one compiled OCP is kept per region row count, since padding rows cost as much as real
    ones); ``harbor``: the harbor polygon (m); ``options``: ``MethodASettings``; ``dynamic``: what to do about
    moving obstacles (``planner.dynamic``; default: nothing, for a scenario without them).
    """

    name = "A"

    def __init__(self, model: PlanningModel, settings: OCPSettings, harbor, options: MethodASettings | None = None,
                 dynamic: DynamicPolicy | None = None):
        super().__init__(model, settings)
        self.dynamic = dynamic if dynamic is not None else DynamicPolicy(model.hull, DynamicSettings())
        self.harbor = np.asarray(harbor, dtype=float)
        self.options = options if options is not None else MethodASettings()
        self._ocps: dict[int, DockingOCP] = {}
        self.route: RegionPlan | None = None
        self._route_id = 0
        self._version: int | None = None
        self._j = 0
        self._goals: list[np.ndarray] = []
        self._goal_key: tuple[int, int] | None = None
        self._no_path_reported = False
        self._recorded_route = -1
        self.legs: list[_Leg] = []
        self.switches = 0
        self.searches = 0
        self.solve_failures = 0

    @classmethod
    def from_scenario(cls, scenario, model: PlanningModel) -> MethodA:
        """Method A for a scenario: the OCP from [planner] (``planner.margin_m``, or ``default_margin`` when it is
        0), open loop when ``control.mode = 'open_loop'``, the moving-obstacle policy from
        ``planner.dynamic_obstacles`` (one predicted-ellipse slot per moving obstacle of the scenario). The OCPs
        the route from the start over the known obstacles needs are built here, before the run starts, not at the
        first planning instant."""
        open_loop = scenario.control.mode == "open_loop"
        harbor = np.asarray(scenario.harbor.polygon, dtype=float)
        settings = ocp_settings(scenario.planner, 4, vessel=scenario.vessel.model)
        if settings.margin_m <= 0.0:
            settings = replace(settings, margin_m=default_margin(model, open_loop))
        dynamic = policy_from_scenario(scenario, model.hull)
        method = cls(model, settings, harbor, MethodASettings(open_loop=open_loop), dynamic)
        known = [np.asarray(o.polygon, dtype=float) for o in scenario.obstacles if o.kind == "known"]
        route = plan_region_path(harbor, known, model.hull, scenario.start.pose, scenario.dock.pose,
                                 cost=method.options.cost, fit_margin=method.fit_margin)
        if not route.no_path:
            for A, _ in route.waypoint_halfspaces:
                method._ocp(len(A))
        return method

    @property
    def fit_margin(self) -> float:
        """What an overlap must hold the hull with to be on a route (m): the part of the OCP's margin that its slack
        cannot buy off (margin_m - max_slack_m; the margin absorbs the open-loop replay's drift, measured 1-7 m
        for the Clipper), and at least the switching margin plus ``route_room_m``, so that goal poses inside it
        exist at which the switching rule fires (``waypoint_goals``), with room about them for the tracking
        error. Measured without the switching margin: milliAmpere in clutter, an overlap that held the hull with
        0.02 m to spare, the vessel at rest 0.7 m short of it for 500 s; the Clipper led through an overlap that
        held it with 0.1 m, against an obstacle. Without the room: on ``milliampere_partial_map`` the route took
        the 3 m gap between two blocks, which holds the 2.8 m hull with exactly the switching margin at one heading
        and one lateral position, so the goal there had no room and fell back to the overlap's centroid, 25 m
        north of the gap's mouth; the vessel looped round to it, aligned for 140 s before the switch fired, passed
        the blocks 0.09 m off and docked at 500.6 s. With it the route goes round the west block, as the scenario
        intends, 0.42 m off the blocks. The Clipper still passes a 1.3-beam gap (23.4 m for its
        18 m beam: 2.7 m a side against 3.5 - 1.0)."""
        return max(self.options.switch_margin_m + self.options.route_room_m,
                   self.settings.margin_m - self.settings.slack_max)

    # -- the OCPs ------------------------------------------------------------------------------------------------
    def _ocp(self, rows: int) -> DockingOCP:
        rows = max(3, int(rows))
        ocp = self._ocps.get(rows)
        if ocp is None:
            st = replace(self.settings, max_halfspaces=rows)
            extra = self.dynamic.pieces(st.ellipse_eps)
            spatial = [HalfSpaceConstraint(rows, st.margin_m), *extra] if extra else None
            ocp = docking_ocp(self.model, st, spatial=spatial)
            self._ocps[rows] = ocp
        return ocp

    # -- the route -----------------------------------------------------------------------------------------------
    def _search(self, t: float, pose: np.ndarray, world: World) -> None:
        self.route = plan_region_path(world.harbor, _static_obstacles(world), self.model.hull, pose, world.dock,
                                      cost=self.options.cost, fit_margin=self.fit_margin)
        self._route_id += 1
        self.searches += 1
        self._version = world.version
        self._j = 0
        self._goal_key = None
        self._no_path_reported = False
        if self.route.no_path:
            self._goals = []
            return
        self._goals = waypoint_goals(self.route, self.settings.margin_m + self.options.switch_margin_m,
                                     self.options.resolved_goal_point, floor=self.fit_margin)
        self.legs.append(_Leg(self._route_id, 0, t))

    def _outside_active_region(self, pose: np.ndarray) -> bool:
        r = self.route.regions[self.route.path[self._j]]
        return not bool(points_in_halfspaces(r.A, r.b, pose[:2], self.options.leave_tol_m))

    # -- planning ------------------------------------------------------------------------------------------------
    def plan(self, t: float, x0: np.ndarray, world: World) -> PlanOutcome:
        """The plan at ``t``: the route's OCP (module docstring), then the moving-obstacle policy (a hold while
        waiting for one to pass; ``planner.dynamic``)."""
        x0 = np.asarray(x0, dtype=float)
        if self.dynamic.waiting:
            self._goal_key = None  # the plan to resume with starts from the current pose, line guess
        out = self._plan(t, x0, world)
        return self.dynamic.apply(t, x0, world, out, lambda status: self.hold(t, x0, status))

    def wants_replan(self, t: float, x0: np.ndarray, world: World) -> bool:
        """Between planning instants: does a moving obstacle call for a plan now (``planner.dynamic``)?"""
        return self.dynamic.wants_replan(t, np.asarray(x0, dtype=float), world)

    def _plan(self, t: float, x0: np.ndarray, world: World) -> PlanOutcome:
        pose = x0[:3]
        events: list[tuple[str, str, dict]] = []
        if self.route is None:
            self._search(t, pose, world)
        elif world.version != self._version:
            old = self._version
            self._search(t, pose, world)
            events.append(("replan", f"map changed: version {old} -> {world.version}, "
                           f"{sum(not o.moving for o in world.obstacles)} static obstacles; route searched again "
                           "from the vessel's pose", self._route_data()))
        elif not self.route.no_path and self._outside_active_region(pose):
            region = self.route.path[self._j]
            self._search(t, pose, world)
            events.append(("replan", f"the vessel left region {region} of waypoint {self._j}; route searched "
                           "again from its pose", self._route_data()))

        route = self.route
        if route.no_path:
            if not self._no_path_reported:
                self._no_path_reported = True
                events.append(("no_path", f"method A: {route.reason}", {}))
            return PlanOutcome(self.hold(t, x0, "no_path"), np.asarray(world.dock, dtype=float), events,
                               {"no_path": True, "route": self._route_id})

        j = active_waypoint(route, pose, self._j, self.options.switch_tol_m)
        if j != self._j:
            for k in range(self._j + 1, j + 1):
                self.switches += 1
                self.legs[-1].t_switch = t
                self.legs.append(_Leg(self._route_id, k, t))
                goal_k = self._goals[k]
                events.append(("waypoint_switch", f"hull inside overlap {k - 1}: tracking waypoint {k} of "
                               f"{len(route.waypoints) - 1} ({'dock' if k == len(route.waypoints) - 1 else 'overlap'}"
                               f" at {goal_k[0]:.1f}, {goal_k[1]:.1f})",
                               {"index": k, "region": int(route.path[k]), "route": self._route_id}))
            self._j = j

        goal = self._goals[j]
        A, b = route.waypoint_halfspaces[j]
        b = admit_pose(A, b, self.model.hull, goal, self.settings.margin_m)
        key = (self._route_id, j)
        warm = self._warm_start(t) if key == self._goal_key else None
        self._goal_key = key
        ocp = self._ocp(len(A))
        moving = self.dynamic.spatial(t, x0, world, t + ocp.times, self.previous)
        res: OCPResult = ocp.solve(x0, goal, polygon=(A, b), warm_start=warm, t0=t, spatial=moving or None)
        if not res.success and moving.get("moving_ellipses"):
            # a guess that runs into a predicted obstacle can end "infeasible": start again at rest where the
            # vessel is, which every predicted ellipse that does not reach the vessel at once admits
            again = ocp.solve(x0, goal, polygon=(A, b), warm_start=hold_guess(self.model, x0, goal, None,
                                                                             t + ocp.times), t0=t, spatial=moving)
            res = replace(again, solve_time_s=res.solve_time_s + again.solve_time_s,
                          iterations=max(res.iterations, 0) + max(again.iterations, 0))
        leg = self.legs[-1]
        leg.solves += 1
        leg.solve_time_s += res.solve_time_s
        if res.success:
            self.previous = res
        else:
            leg.failures += 1
            self.solve_failures += 1
        info = {"waypoint": int(j), "waypoints": int(len(route.waypoints)), "region": int(route.path[j]),
                "route": self._route_id, "goal_is_dock": bool(j == len(route.waypoints) - 1),
                "warm_start": warm is not None}
        return PlanOutcome(res, goal, events, info)

    def _route_data(self) -> dict[str, Any]:
        r = self.route
        if r.no_path:
            return {"route": self._route_id, "no_path": True}
        return {"route": self._route_id, "waypoints": int(len(r.waypoints)), "regions": [int(k) for k in r.path]}

    # -- reporting -----------------------------------------------------------------------------------------------
    def summary(self) -> dict[str, Any]:
        r = self.route
        have = r is not None and not r.no_path
        return {
            "mode": "open_loop" if self.options.open_loop else "closed_loop",
            "waypoints": int(len(r.waypoints)) if have else 0,
            "regions": int(len(r.regions)) if r is not None else 0,
            "overlaps_kept": int(sum(o.kept for o in r.overlaps)) if r is not None else 0,
            "route_regions": [int(k) for k in r.path] if have else [],
            "active_waypoint": int(self._j),
            "no_path": bool(r.no_path) if r is not None else False,
            "no_path_reason": r.reason if (r is not None and r.no_path) else "",
            "switches": self.switches,
            "searches": self.searches,
            "solve_failures": self.solve_failures,
            "margin_m": self.settings.margin_m,
            "goal_point": self.options.resolved_goal_point,
            "legs": [leg.as_dict() for leg in self.legs],
            **self.dynamic.summary(),
        }

    def record(self, recorder, t: float, world: World) -> None:
        """Log the route geometry when it changes (regions, kept overlaps, graph edges, the route through the
        goal poses, the goals), on the timeline at ``t`` so a re-search shows when it happened, and the active
        region and goal at ``t`` (cheap: call it at every plan)."""
        import rerun as rr

        from messages.recording import COLORS

        r = self.route
        if r is None:
            return
        scale = float(np.max(np.ptp(self.harbor, axis=0))) / 100.0  # line widths in metres: 0.1 % of the harbor
        recorder.set_time(t)
        if self._recorded_route != self._route_id:
            self._recorded_route = self._route_id
            recorder.log(f"{_ENTITY}/regions", rr.LineStrips2D([_closed(v) for v in r.region_vertex_lists],
                                                               colors=[COLORS["region"]], radii=[0.05 * scale]))
            kept = r.overlap_vertex_lists
            recorder.log(f"{_ENTITY}/overlaps", rr.LineStrips2D([_closed(v) for v in kept], colors=[COLORS["overlap"]],
                                                                radii=[0.08 * scale])
                         if kept else rr.Clear(recursive=False))
            segs = r.edge_segments
            recorder.log(f"{_ENTITY}/edges", rr.LineStrips2D(list(segs), colors=[COLORS["graph"]], radii=[0.04 * scale])
                         if len(segs) else rr.Clear(recursive=False))
            if r.no_path:
                for path in ("route", "waypoints"):
                    recorder.log(f"{_ENTITY}/{path}", rr.Clear(recursive=False))
            else:
                g = np.asarray(self._goals)
                recorder.log(f"{_ENTITY}/route", rr.LineStrips2D([np.vstack([r.eta0[:2], g[:, :2]])],
                                                                 colors=[COLORS["route"]], radii=[0.12 * scale]))
                recorder.log(f"{_ENTITY}/waypoints", rr.Arrows2D(
                    origins=g[:, :2], vectors=np.column_stack([np.cos(g[:, 2]), np.sin(g[:, 2])]) * 3.0 * scale,
                    labels=[f"w{k + 1}" for k in range(len(g))], colors=[COLORS["waypoints"]]))
        if r.no_path:
            for path in ("active_region", "active_goal"):
                recorder.log(f"{_ENTITY}/{path}", rr.Clear(recursive=False))
            return
        region = r.regions[r.path[self._j]]
        recorder.log(f"{_ENTITY}/active_region", rr.LineStrips2D([_closed(region.vertices)], colors=[COLORS["active"]],
                                                                 radii=[0.15 * scale], labels=[f"S{r.path[self._j]}"]))
        recorder.log(f"{_ENTITY}/active_goal", rr.Points2D([self._goals[self._j][:2]], colors=[COLORS["active"]],
                                                           radii=[0.4 * scale], labels=[f"w{self._j + 1}"]))


def _closed(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return np.vstack([v, v[:1]])


def _static_obstacles(world: World) -> list[np.ndarray]:
    return [np.asarray(o.polygon, dtype=float) for o in world.obstacles if not o.moving]

