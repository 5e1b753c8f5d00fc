"""Moving obstacles in the planning methods (issue 6; thesis 4.3): prediction, conflict check, two policies.

The planner knows a moving obstacle as the sensor last saw it (``world.Obstacle``: its polygon at time
``t`` and its velocity) and predicts it at constant velocity from there (``predict``). A plan *conflicts* with
it when the planned hull comes within a clearance of the predicted polygon at the SAME time (``crosses_plan``,
sampled every ``sample_s`` along the plan). Only obstacles within sensor range of the vessel's CO count: the
thesis's 20 m sensor, and a prediction from far away is not worth acting on.

Two policies, chosen by the scenario's ``planner.dynamic_obstacles``; both are shared by methods A and B, which
keep moving obstacles out of their decomposition or road map and hand every plan to the policy:

- ``WaitPolicy`` (thesis 4.3, stop-and-wait). While an obstacle in range conflicts with the plan the method
  would follow, the method returns a hold plan at the current pose (status ``"wait"``) instead; the plan it
  would follow (the *candidate*) is solved anew at every call, from the current pose with its guess rebuilt.
  When the candidate no longer conflicts, with ``resume_margin_m`` more clearance than it took to stop (so
  the vessel does not stop again at the obstacle's tail), the candidate is returned: the obstacle has passed.
  Between planning instants ``wants_replan`` asks for a plan when a wait must start (the plan being tracked
  conflicts) or may end (the last candidate, started now instead of when it was solved, is clear). Holding is
  no refuge when the obstacle comes at the vessel where it is (a patrol that reverses after the vessel
  entered its lane; measured on scenarios/milliampere_partial_map.toml, method B, the boat hit the held
  vessel): then that solve takes the predicted ellipses as under ``predict`` and the vessel plans around the
  obstacle in time (an ``evade`` event; ``evasions`` in the summary). So the OCPs carry the moving-ellipse
  piece under ``wait`` too, padded (inactive) otherwise.
- ``PredictPolicy`` (beyond the thesis). The obstacles in range enter the OCP as
  ``ocp.problem.MovingEllipseConstraint``: at boundary k the hull vertices stay outside the obstacle's ellipse
  centred where the obstacle will be at t0 + k h, so the plan passes behind or ahead of it, or slows down,
  whichever costs least. ``wants_replan`` asks for a plan when an obstacle comes into range or the prediction now
  conflicts with the plan (the obstacle turned: a patrol reversing), at half the clearance, as the planned hull
  keeps the full clearance only at the boundaries. A guess that runs into a predicted ellipse (the shifted plan,
  when the obstacle first appears) can end "infeasible"; the methods then solve again from rest at the current
  pose. If that fails too and the plan being tracked meets the obstacle, the policy holds (``fallback_holds``).

Measured (tests/unit/test_dynamic.py, milliAmpere, a 3 m boat crossing the route at 1 m/s): stop-and-wait
stops for 6 s and docks at 225.8 s; predict passes behind it without dropping below 0.5 m/s and docks at
194.8 s (methods A and B alike; 1.5 m least distance between hull and boat, 2.6 m waiting).

Predicted ellipse (``moving_ellipse``). ``geometry.ellipses.fit_ellipse(polygon, clearance_m)`` encloses every
point within the clearance of the obstacle, then grows by the chord bound of ``geometry.ellipses.chord_factor``
twice: for the longest chord between constrained hull points (an edge may pass over the ellipse between them) and for
the sweep between boundaries, the distance the obstacle moves relative to the hull in one interval,
h (|v_obstacle| + v_vessel), v_vessel the largest of ``vessel_speed_m_s``, the current speed and the last
plan's top speed. The constrained points are the hull vertices plus points on the long edges
(``geometry.ellipses.hull_points``, sized as method B sizes them for the smallest moving obstacle of the
scenario): for the milliAmpere's 5 m sides and a 3 m boat that brings the chord growth from 22 % to 3 %. Where the
current hull already lies inside the ellipse (the obstacle came close), it is shrunk for that solve just
enough to admit it, as method B does for static ellipses; otherwise node 1 would be infeasible.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import numpy as np
import shapely

from .base import PlanOutcome
from .errors import PlannerConfigError
from .geometry.ellipses import _splits_for, _world_points, chord_factor, fit_ellipse, hull_points
from .geometry.polygons import hull_at_pose
from .ocp.hull_points import HullPointMovingEllipseConstraint
from .ocp.problem import MovingEllipse, MovingEllipseConstraint, OCPResult, hold_plan
from .world import Obstacle, World

__all__ = ["POLICIES", "DynamicSettings", "Conflict", "is_moving", "predict", "crosses_plan", "distance_to",
           "moving_ellipse", "ellipse_outline", "DynamicPolicy", "WaitPolicy", "PredictPolicy", "make_policy",
           "policy_from_scenario"]

POLICIES = ("wait", "predict")
"""Values of ``planner.dynamic_obstacles`` (and ``--dynamic-obstacles``)."""


@dataclass(frozen=True)
class DynamicSettings:
    """How a method treats moving obstacles."""

    policy: str = "wait"
    """'wait' (thesis 4.3: stop and hold while one crosses the plan) or 'predict' (time-varying OCP constraints)."""
    sensor_range_m: float = 20.0
    """Only moving obstacles within this distance (m) of the vessel's CO count (the sensor's range)."""
    clearance_m: float = 1.0
    """Distance (m) the planned hull keeps from a moving obstacle's predicted polygon (wait: a conflict below it;
    predict: the ellipse encloses the polygon grown by it)."""
    sample_s: float = 1.0
    """Step (s) at which a plan is compared with a prediction."""
    resume_margin_m: float = 1.0
    """Wait: the candidate plan must keep clearance_m + this (m) before the vessel resumes (hysteresis)."""
    vessel_speed_m_s: float = 0.5
    """Predict: least vessel speed (m/s) assumed for the sweep margin between boundaries."""
    max_growth: float = 0.05
    """Predict: hull edges are split until the chord growth is at most this for the smallest moving obstacle."""
    max_hull_points: int = 12
    """Predict: cap on the constrained hull points (each costs one row per obstacle slot and boundary)."""

    def __post_init__(self):
        if self.policy not in POLICIES:
            raise PlannerConfigError(f"planner.dynamic_obstacles must be one of {POLICIES}, got {self.policy!r}")
        if int(self.max_hull_points) != self.max_hull_points or self.max_hull_points < 3:
            raise PlannerConfigError(f"DynamicSettings.max_hull_points must be an integer >= 3, "
                                     f"got {self.max_hull_points!r}")
        for name in ("sensor_range_m", "clearance_m", "sample_s", "resume_margin_m", "vessel_speed_m_s",
                     "max_growth"):
            v = getattr(self, name)
            positive = name in ("sensor_range_m", "sample_s", "max_growth")
            if not (math.isfinite(v) and (v > 0 if positive else v >= 0)):
                raise PlannerConfigError(f"DynamicSettings.{name} must be a finite number "
                                         f"{'> 0' if positive else '>= 0'}, got {v!r}")

    @classmethod
    def from_scenario(cls, scenario, hull) -> DynamicSettings:
        """``planner.dynamic_obstacles`` and ``sensor.range_m`` of a scenario; clearance 20 % of the hull length
        (1 m for the milliAmpere)."""
        policy = getattr(scenario.planner, "dynamic_obstacles", "wait")
        sensor = getattr(scenario, "sensor", None)
        rng = float(getattr(sensor, "range_m", 20.0))
        length = float(np.ptp(np.asarray(hull, dtype=float)[:, 0]))
        return cls(policy=policy, sensor_range_m=rng, clearance_m=0.2 * length)


class Conflict(NamedTuple):
    """Where a plan meets a predicted obstacle: the first sample time (s), the distance there (m), the id."""

    t: float
    distance_m: float
    obstacle: int


def is_moving(obstacle: Obstacle) -> bool:
    """A moving obstacle (``Obstacle.moving``: reported as moving, or with a non-zero velocity)."""
    return obstacle.moving


def predict(obstacle: Obstacle, times) -> np.ndarray:
    """The obstacle's polygon at sim ``times`` (s), constant velocity from ``obstacle.t``: (len(times), n, 2)."""
    ts = np.atleast_1d(np.asarray(times, dtype=float)) - float(obstacle.t)
    poly = np.asarray(obstacle.polygon, dtype=float)
    v = np.asarray(obstacle.velocity, dtype=float)
    return poly[None, :, :] + ts[:, None, None] * v[None, None, :]


def distance_to(obstacle: Obstacle, t: float, point) -> float:
    """Distance (m) from ``point`` (x, y) to the obstacle's predicted polygon at time ``t`` (0 inside)."""
    poly = shapely.Polygon(predict(obstacle, [t])[0])
    return float(poly.distance(shapely.Point(np.asarray(point, dtype=float)[:2])))


def _plan_samples(plan: OCPResult, since: float | None, step_s: float) -> np.ndarray:
    t0 = float(plan.t[0]) if since is None else max(float(plan.t[0]), float(since))
    t1 = float(plan.t[-1])
    if t1 <= t0:
        return np.array([t0])
    n = max(1, int(math.ceil((t1 - t0) / step_s - 1e-9)))
    return np.linspace(t0, t1, n + 1)


def crosses_plan(obstacle: Obstacle, plan: OCPResult, hull, clearance_m: float, *, since: float | None = None,
                 step_s: float = 1.0) -> Conflict | None:
    """The first conflict between ``plan`` and the obstacle's prediction, or None.

    The plan (its collocation polynomials) is sampled every ``step_s`` from ``since`` (default its start) to
    its end; at each sample the planned hull (body-frame ``hull`` vertices at the planned pose) is compared with
    the obstacle's polygon predicted to the same time. A conflict is a distance below ``clearance_m`` (m).
    """
    ts = _plan_samples(plan, since, step_s)
    hulls = shapely.polygons(hull_at_pose(hull, plan.sample(ts)[:, :3]))
    obs = shapely.polygons(predict(obstacle, ts))
    d = shapely.distance(hulls, obs)
    hit = np.flatnonzero(d < clearance_m)
    if not hit.size:
        return None
    i = int(hit[0])
    return Conflict(float(ts[i]), float(d[i]), int(obstacle.id))


def moving_ellipse(obstacle: Obstacle, times, clearance_m: float, chord_m: float = 0.0,
                   sweep_m: float = 0.0, *, admit=None) -> MovingEllipse:
    """The predicted ellipse of a moving obstacle at the boundary ``times`` (s) for ``MovingEllipseConstraint``.

    ``fit_ellipse(polygon, clearance_m)`` grown by ``chord_factor(chord_m, b) * chord_factor(sweep_m, b)`` (see the
    module docstring); ``admit``: world points (k, 2) that must lie outside it at ``times[0]`` (the current
    hull), else it is shrunk to just admit them.
    """
    ts = np.asarray(times, dtype=float).ravel()
    poly = np.asarray(obstacle.polygon, dtype=float)
    e = fit_ellipse(poly, clearance_m)
    b = float(e.semi_axes[1])
    k = chord_factor(chord_m, b) * chord_factor(sweep_m, b)
    v = np.asarray(obstacle.velocity, dtype=float)
    out = MovingEllipse.constant_velocity(e.center, v, ts - float(obstacle.t), k * e.semi_axes[0], k * b, e.angle)
    if admit is not None:
        q = float(np.min(out.level(admit, 0)))
        if q < 1.0:
            s = math.sqrt(max(q, 1e-6)) * (1.0 - 1e-3)
            out = MovingEllipse(out.centers, out.a * s, out.b * s, out.angle)
    return out


def ellipse_outline(e: MovingEllipse, k: int, n: int = 48) -> np.ndarray:
    """The closed outline (n + 1, 2) of moving ellipse ``e`` at boundary ``k`` (m)."""
    th = np.linspace(0.0, 2 * math.pi, n + 1)
    c, s = math.cos(e.angle), math.sin(e.angle)
    lx, ly = e.a * np.cos(th), e.b * np.sin(th)
    cx, cy = e.centers[k]
    return np.column_stack([cx + c * lx - s * ly, cy + s * lx + c * ly])


# --------------------------------------------------------------------------------------------------------------
# Policies
# --------------------------------------------------------------------------------------------------------------

HoldFn = Callable[[str], OCPResult]
"""``hold(status)``: the method's hold plan at the current pose and time."""


class DynamicPolicy:
    """What a method does about moving obstacles; the base ignores them (no moving obstacle in the scenario).

    ``hull``: body-frame hull vertices (n, 2) (m); ``settings``: ``DynamicSettings``; ``max_count``: predicted
    ellipse slots in the OCP (the moving obstacles of the scenario; 0: none); ``expected``: the moving
    obstacles' polygons (any position), to size the hull-point split (none: the vertices only).
    """

    name = "none"

    def __init__(self, hull, settings: DynamicSettings, max_count: int = 0, expected: Sequence = ()):
        self.hull = np.asarray(hull, dtype=float)
        self.settings = settings
        self.max_count = int(max_count)
        minors = [fit_ellipse(np.asarray(p, dtype=float), settings.clearance_m).semi_axes[1] for p in expected]
        if minors:
            target = 2.0 * min(minors) * math.sqrt((1.0 + settings.max_growth) ** 2 - 1.0)
            self.splits = _splits_for(self.hull, target, settings.max_hull_points)
        else:
            self.splits = (0,) * len(self.hull)
        self.points = hull_points(self.hull, self.splits)
        """Body-frame points the predicted ellipses are constrained on (vertices and edge points), (p, 2)."""
        chords = np.roll(self.points, -1, axis=0) - self.points
        self.hull_chord = float(np.max(np.hypot(chords[:, 0], chords[:, 1])))
        self.current: OCPResult | None = None
        """The last successful plan handed out (what the vessel tracks)."""
        self.included: list[int] = []
        """Ids constrained in the last solve."""
        self.ellipses: list[MovingEllipse] = []
        """The predicted ellipses of the last solve."""
        self.predicted: list[tuple[int, np.ndarray]] = []
        """(id, its predicted polygons at the boundaries (N+1, n, 2)) of each of ``ellipses``, for the recording."""
        self._recorded: set[int] = set()

    @property
    def waiting(self) -> bool:
        return False

    def in_range(self, t: float, x0, world: World) -> list[Obstacle]:
        """Moving obstacles of ``world`` within sensor range of the CO at ``t``, nearest first."""
        found = []
        for ob in world.obstacles:
            if is_moving(ob):
                d = distance_to(ob, t, x0[:2])
                if d <= self.settings.sensor_range_m:
                    found.append((d, ob.id, ob))
        return [ob for _, _, ob in sorted(found, key=lambda f: (f[0], f[1]))]

    def conflict(self, t: float, obstacles: Sequence[Obstacle], plan: OCPResult | None,
                 clearance_m: float) -> Conflict | None:
        """The earliest conflict of ``plan`` (from ``t`` on) with any of ``obstacles``."""
        if plan is None or not plan.success:
            return None
        hits = [c for ob in obstacles
                if (c := crosses_plan(ob, plan, self.hull, clearance_m, since=t, step_s=self.settings.sample_s))]
        return min(hits, default=None, key=lambda c: c.t)

    def pieces(self, eps: float) -> list:
        """Spatial pieces to add to every OCP the method builds."""
        if self.max_count <= 0:
            return []
        if any(self.splits):
            return [HullPointMovingEllipseConstraint(self.max_count, eps, self.splits)]
        return [MovingEllipseConstraint(self.max_count, eps)]

    def spatial(self, t: float, x0, world: World, times, previous: OCPResult | None = None) -> dict[str, Any]:
        """Data for those pieces for one solve at ``t`` on the boundary ``times`` (absolute, s)."""
        self.ellipses, self.included = [], []
        return {"moving_ellipses": []} if self.max_count > 0 else {}

    def _predicted(self, t: float, x0, movers: Sequence[Obstacle], times,
                   previous: OCPResult | None) -> dict[str, Any]:
        """The predicted ellipses of the nearest ``movers`` (module docstring) as solve data."""
        st = self.settings
        ts = np.asarray(times, dtype=float)
        h = float(ts[1] - ts[0]) if len(ts) > 1 else 0.0
        x0 = np.asarray(x0, dtype=float)
        v_own = max(st.vessel_speed_m_s, float(np.hypot(x0[3], x0[4])))
        if previous is not None and previous.success:
            v_own = max(v_own, float(np.max(np.hypot(previous.x[:, 3], previous.x[:, 4]))))
        admit = _world_points(self.points, x0[:3])[0]
        self.ellipses, self.included, self.predicted = [], [], []
        for ob in movers[: self.max_count]:
            sweep = h * (float(np.hypot(*np.asarray(ob.velocity, dtype=float))) + v_own)
            self.ellipses.append(moving_ellipse(ob, ts, st.clearance_m, self.hull_chord, sweep, admit=admit))
            self.included.append(int(ob.id))
            self.predicted.append((int(ob.id), predict(ob, ts)))
        return {"moving_ellipses": self.ellipses}

    RECORDED_BOUNDARIES = 7
    """Boundaries of the horizon drawn per predicted obstacle (first, last and evenly between)."""

    def record(self, recorder, t: float) -> None:
        """Log what the last solve assumed of each moving obstacle, at ``t`` under ``world/prediction/<id>``: its
        predicted polygons and ellipses at ``RECORDED_BOUNDARIES`` boundaries of the horizon and the path of the
        ellipse centres; an obstacle no longer constrained is cleared. Nothing for a scenario without moving
        obstacles."""
        if self.max_count <= 0:
            return
        import rerun as rr

        from messages.recording import COLORS, ENTITY, closed

        recorder.set_time(t)
        shown: set[int] = set()
        if len(self.predicted) == len(self.ellipses):
            for (oid, polys), e in zip(self.predicted, self.ellipses):
                n = len(e.centers)
                ks = sorted(set(np.linspace(0, n - 1, min(self.RECORDED_BOUNDARIES, n)).round().astype(int)))
                root = f"{ENTITY.prediction}/{oid}"
                recorder.log(f"{root}/ellipses", rr.LineStrips2D([ellipse_outline(e, k) for k in ks],
                                                                 colors=[COLORS["predicted"]], radii=[0.06]))
                recorder.log(f"{root}/polygons", rr.LineStrips2D([closed(polys[k]) for k in ks],
                                                                 colors=[COLORS["predicted"]], radii=[0.03]))
                recorder.log(f"{root}/centres", rr.LineStrips2D([e.centers], colors=[COLORS["predicted"]], radii=[0.1],
                                                                labels=[f"obstacle {oid} predicted"]))
                shown.add(oid)
        for oid in sorted(self._recorded - shown):
            recorder.log(f"{ENTITY.prediction}/{oid}", rr.Clear(recursive=True))
        self._recorded = shown

    def apply(self, t: float, x0, world: World, outcome: PlanOutcome, hold: HoldFn) -> PlanOutcome:
        """The outcome to return, given the method's own ``outcome`` for this call."""
        if outcome.result.success:
            self.current = outcome.result
        return outcome

    def wants_replan(self, t: float, x0, world: World) -> bool:
        return False

    def summary(self) -> dict[str, Any]:
        return {"waits": 0, "wait_time_s": 0.0, "dynamic_policy": self.settings.policy}


class WaitPolicy(DynamicPolicy):
    """Stop and wait (thesis 4.3), with a way out when holding would be hit; see the module docstring."""

    name = "wait"

    def __init__(self, hull, settings: DynamicSettings, max_count: int = 0, expected: Sequence = ()):
        super().__init__(hull, settings, max_count, expected)
        self._wait_start: float | None = None
        self._obstacle: int | None = None
        self._evade: Conflict | None = None
        self.candidate: OCPResult | None = None
        """The plan the method would follow, from the last call during a wait."""
        self.waits = 0
        self.wait_time_s = 0.0
        """Total time (s) of the waits that have ended."""
        self.evasions = 0
        """Times the vessel started to plan around a moving obstacle because holding still would have been hit."""
        self._evading = False
        self._t_last = 0.0

    @property
    def waiting(self) -> bool:
        return self._wait_start is not None

    def _hold_hit(self, t: float, x0, movers, times) -> Conflict | None:
        ts = np.asarray(times, dtype=float)
        still = hold_plan(np.asarray(x0, dtype=float), float(ts[-1] - ts[0]), len(ts) - 1, t0=float(ts[0]))
        return self.conflict(t, movers, still, self.settings.clearance_m)

    def spatial(self, t: float, x0, world: World, times, previous: OCPResult | None = None) -> dict[str, Any]:
        """No predicted ellipses, unless an obstacle would hit the vessel holding where it is: then this solve
        avoids it in time, as under ``predict`` (a vessel that stops in a patrol's lane must get out of it)."""
        self.ellipses, self.included, self._evade = [], [], None
        if self.max_count <= 0:
            return {}
        movers = self.in_range(t, x0, world)
        self._evade = self._hold_hit(t, x0, movers, times) if movers else None
        return self._predicted(t, x0, movers, times, previous) if self._evade else {"moving_ellipses": []}

    def apply(self, t: float, x0, world: World, outcome: PlanOutcome, hold: HoldFn) -> PlanOutcome:
        st = self.settings
        self._t_last = t
        movers = self.in_range(t, x0, world)
        res = outcome.result
        events = list(outcome.events)
        evade, self._evade = self._evade, None
        if evade is not None and res.success:
            if self.waiting:
                events.append(self._resume(t, "it would hit the vessel holding here"))
            if not self._evading:
                self.evasions += 1
                events.append(("evade", f"moving obstacle {evade.obstacle} would come within "
                               f"{evade.distance_m:.1f} m of the vessel holding here at t={evade.t:.0f} s: planning "
                               "around it in time", {"obstacle": int(evade.obstacle), "t_conflict": float(evade.t)}))
            self._evading = True
            self.current = res
            return PlanOutcome(res, outcome.goal, events, {**outcome.info, "evade": True,
                                                           "moving_obstacles": list(self.included)})
        self._evading = False
        need = st.clearance_m + (st.resume_margin_m if self.waiting else 0.0)
        # a failed solve leaves the vessel on the plan it tracks, so that is the one to check
        c = self.conflict(t, movers, res if res.success else self.current, need)
        if c is None and self.waiting and not res.success:
            c = Conflict(t, math.nan, self._obstacle)  # no candidate to resume with: keep holding
        if c is not None:
            if res.success:
                self.candidate = res
            if not self.waiting:
                self._wait_start, self._obstacle = t, c.obstacle
                self.waits += 1
                ob = next(o for o in movers if o.id == c.obstacle)
                speed = float(np.hypot(*np.asarray(ob.velocity, dtype=float)))
                events.append(("wait", f"moving obstacle {c.obstacle} ({speed:.1f} m/s) comes within "
                               f"{c.distance_m:.1f} m of the plan at t={c.t:.0f} s: stopping to let it pass",
                               {"obstacle": int(c.obstacle), "t_conflict": float(c.t),
                                "distance_m": float(c.distance_m)}))
            held = hold("wait")
            self.current = held
            info = {**outcome.info, "wait": True, "wait_obstacle": int(self._obstacle),
                    "candidate_status": res.status}
            return PlanOutcome(held, outcome.goal, events, info)
        if self.waiting:
            events.append(self._resume(t, "it has passed"))
        if res.success:
            self.current = res
        return PlanOutcome(res, outcome.goal, events, outcome.info)

    def _resume(self, t: float, why: str) -> tuple[str, str, dict]:
        waited = t - self._wait_start
        self.wait_time_s += waited
        event = ("resume", f"moving obstacle {self._obstacle}: {why}; resuming after {waited:.0f} s",
                 {"obstacle": int(self._obstacle), "waited_s": float(waited)})
        self._wait_start, self._obstacle, self.candidate = None, None, None
        return event

    def wants_replan(self, t: float, x0, world: World) -> bool:
        st = self.settings
        self._t_last = t
        movers = self.in_range(t, x0, world)
        if self.waiting:
            if self.candidate is None or self.conflict(t, movers, self.current, st.clearance_m) is not None:
                return True  # nothing to resume with, or the obstacle comes at the vessel holding here
            # the vessel holds, so the candidate started now is what it would do now
            later = replace(self.candidate, t=self.candidate.t + (t - float(self.candidate.t[0])))
            return self.conflict(t, movers, later, st.clearance_m + st.resume_margin_m) is None
        return self.conflict(t, movers, self.current, st.clearance_m) is not None

    def summary(self) -> dict[str, Any]:
        """Waits started, their total time (s; a wait still going on counts up to the last call), evasions and
        whether the run ends waiting."""
        total = self.wait_time_s + (self._t_last - self._wait_start if self.waiting else 0.0)
        return {"waits": self.waits, "wait_time_s": round(float(total), 3), "dynamic_policy": "wait",
                "waiting": self.waiting, "evasions": self.evasions}


class PredictPolicy(DynamicPolicy):
    """Predicted positions as time-varying OCP constraints; see the module docstring."""

    name = "predict"

    def __init__(self, hull, settings: DynamicSettings, max_count: int, expected: Sequence = ()):
        super().__init__(hull, settings, max_count, expected)
        self._seen: set[int] = set()
        """Ids in range at the last plan."""
        self.fallback_holds = 0
        """Plans replaced by a hold: the solve failed and the tracked plan met a predicted obstacle."""

    def spatial(self, t: float, x0, world: World, times, previous: OCPResult | None = None) -> dict[str, Any]:
        if self.max_count <= 0:
            return {}
        movers = self.in_range(t, x0, world)
        self._seen = {o.id for o in movers}
        return self._predicted(t, x0, movers, times, previous)

    def apply(self, t: float, x0, world: World, outcome: PlanOutcome, hold: HoldFn) -> PlanOutcome:
        movers = self.in_range(t, x0, world)
        self._seen = {o.id for o in movers}  # also when the method returned before solving
        included, self.included = self.included, []
        info = {**outcome.info, "moving_obstacles": included} if included else outcome.info
        if outcome.result.success:
            self.current = outcome.result
            return replace(outcome, info=info)
        c = self.conflict(t, movers, self.current, 0.5 * self.settings.clearance_m)
        if c is None:
            return replace(outcome, info=info)
        # no plan keeps clear and the one being tracked runs into the obstacle: stop rather than keep it
        self.fallback_holds += 1
        held = hold("hold")
        self.current = held
        events = [*outcome.events, ("info", f"predict: no plan keeps clear of moving obstacle {c.obstacle} "
                                    f"({outcome.result.status}) and the current one meets it at t={c.t:.0f} s; "
                                    "holding", {"obstacle": int(c.obstacle)})]
        return PlanOutcome(held, outcome.goal, events, {**info, "fallback_hold": True})

    def wants_replan(self, t: float, x0, world: World) -> bool:
        movers = self.in_range(t, x0, world)
        if any(o.id not in self._seen for o in movers):
            return True
        return self.conflict(t, movers, self.current, 0.5 * self.settings.clearance_m) is not None

    def summary(self) -> dict[str, Any]:
        return {**super().summary(), "fallback_holds": self.fallback_holds}


def make_policy(settings: DynamicSettings, hull, max_count: int, expected: Sequence = ()) -> DynamicPolicy:
    """The policy for ``settings.policy``; with no moving obstacle in the scenario (``max_count`` 0) the base,
    which leaves every plan as it is. ``expected``: the moving obstacles' polygons (``PredictPolicy``)."""
    if max_count <= 0:
        return DynamicPolicy(hull, settings)
    if settings.policy == "wait":
        return WaitPolicy(hull, settings, max_count, expected)
    return PredictPolicy(hull, settings, max_count, expected)


def policy_from_scenario(scenario, hull) -> DynamicPolicy:
    """The policy a scenario asks for (``DynamicSettings.from_scenario``), one slot per moving obstacle."""
    moving = [np.asarray(o.polygon, dtype=float) for o in scenario.obstacles if o.kind == "moving"]
    return make_policy(DynamicSettings.from_scenario(scenario, hull), hull, len(moving), moving)
