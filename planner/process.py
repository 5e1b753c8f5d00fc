"""The planner participant: ``berth planner --run ID --connect ENDPOINT``.

At every planning instant (every ``planner.period_s`` of sim time) it plans from vessel state k with the
scenario's method and publishes ``plan`` k, carrying the state it was planned from and the solve statistics.
With a pose-only plant (an observer runs in the controller) state k is the controller's ``estimate`` k.
In lockstep the controller waits for plan k before it computes command k, so a run stays deterministic
whatever the solve takes; in realtime the plan applies when it arrives.

A failed solve is never silent: it is published as a ``solve_failed`` event, and the plan sent instead is the
last feasible plan (if it still covers the present) or a stop-and-hold plan; the next instant tries again.
"""
from __future__ import annotations

import logging
import queue
from dataclasses import dataclass

import numpy as np
import rerun as rr

from messages.participant import Participant, ParticipantArgs, serve
from messages.recording import COLORS, ENTITY
from messages.types import Obstacles, Plan, PlanAck, VesselState

from .base import PlanOutcome
from .ocp.models import planning_model
from .ocp.problem import OCPResult
from .registry import make_method
from .world import Obstacle, World, state_vector

__all__ = ["PlannerLoop", "main", "plan_message"]

_log = logging.getLogger("berth.planner")


def plan_message(res: OCPResult, *, step: int, t: float, plan_id: int, method: str, x0: np.ndarray,
                 goal, status: str | None = None, success: bool | None = None, stats: dict | None = None) -> Plan:
    """The ``Plan`` message for an OCP result."""
    return Plan(
        step=step, t=t, plan_id=plan_id, method=method,
        status=status or res.status, success=res.success if success is None else success,
        times=np.asarray(res.t, dtype=float), eta=np.asarray(res.eta, dtype=float),
        nu=np.asarray(res.nu, dtype=float), tau=np.asarray(res.tau, dtype=float),
        commands=np.asarray(res.commands, dtype=float), command_names=tuple(res.command_names),
        eta0=tuple(float(v) for v in x0[:3]), nu0=tuple(float(v) for v in x0[3:6]),
        goal=tuple(float(v) for v in np.asarray(goal)[:3]), stats=stats or {},
    )


@dataclass
class _Decision:
    plan: Plan
    events: list[tuple[str, str, dict]]


class PlannerLoop:
    """The planner's reaction to states; separate from the process so tests can drive it directly."""

    def __init__(self, p: Participant):
        self.p = p
        sc = p.scenario
        self.model = planning_model(sc.vessel.model)
        self.method = make_method(sc, self.model)
        obstacles = tuple(Obstacle(i, np.asarray(o.polygon, dtype=float)) for i, o in enumerate(sc.obstacles)
                          if o.kind == "known")
        self.world = World(harbor=np.asarray(sc.harbor.polygon, dtype=float), dock=np.asarray(sc.dock.pose),
                           obstacles=obstacles)
        self.every = sc.steps_per_plan
        self.sensor_every = sc.steps_per_sensor if sc.has_sensor else 0
        self._static_ids = {o.id for o in obstacles}
        self.plan_id = 0
        self.last: Plan | None = None
        self.last_good: OCPResult | None = None
        self.failures = 0
        """Solves that ran and failed so far (recorded with each plan)."""

    def due(self, st: VesselState) -> bool:
        return st.step % self.every == 0

    def sensor_instant(self, step: int) -> bool:
        return bool(self.sensor_every) and step % self.sensor_every == 0

    def update_world(self, obs: Obstacles) -> list[str]:
        """Merge a sensor message into the world; returns what changed the map (new static obstacles).

        Static detections are kept for good and bump ``World.version``; moving obstacles are replaced by the
        latest sighting (their polygon at the message time and velocity) without a version bump.
        """
        from dataclasses import replace

        static = [o for o in self.world.obstacles if not o.moving]
        changes = []
        moving = []
        for tr in obs.tracks:
            if tr.kind == "moving":
                moving.append(Obstacle(tr.id, np.asarray(tr.polygon, dtype=float), tuple(tr.velocity), tr.t,
                                       kind="moving"))
            elif tr.id not in self._static_ids:
                self._static_ids.add(tr.id)
                static.append(Obstacle(tr.id, np.asarray(tr.polygon, dtype=float)))
                changes.append(f"obstacle {tr.id} ({tr.kind}) detected")
        self.world = replace(self.world, obstacles=tuple(static) + tuple(moving),
                             version=self.world.version + (1 if changes else 0))
        return changes

    def wants_replan(self, st: VesselState) -> bool:
        check = getattr(self.method, "wants_replan", None)
        if check is None:
            return False
        x0 = state_vector(self.model, st.eta, st.nu, st.extras)
        return bool(check(st.t, x0, self.world))

    def on_state(self, st: VesselState, force: bool = False) -> _Decision | None:
        """The plan for ``st`` at a planning instant (or any state when ``force``, in realtime)."""
        if not (force or self.due(st)):
            return None
        if self.last is not None and st.step <= self.last.step:
            return _Decision(self.last, []) if st.step == self.last.step else None
        x0 = state_vector(self.model, st.eta, st.nu, st.extras)
        try:
            out = self.method.plan(st.t, x0, self.world)
        except Exception as exc:  # a planner bug must not leave the vessel without a plan
            _log.exception("method %s failed at t=%.1f", self.method.name, st.t)
            out = PlanOutcome(self.method.hold(st.t, x0, "error"), self.world.dock,
                              [("solve_failed", f"{type(exc).__name__}: {exc}", {})])
        res = out.result
        events = list(out.events)
        stats = {"solve_time_s": res.solve_time_s, "iterations": res.iterations, "linear_solver": res.linear_solver,
                 "solver": res.solver, "objective": res.objective, "slack_max": res.slack_max,
                 "solver_status": res.status, "solve_success": bool(res.success), "fallback": None, **out.info}
        self.plan_id += 1
        if res.success:
            self.last_good = res
            plan = plan_message(res, step=st.step, t=st.t, plan_id=self.plan_id, method=self.method.name, x0=x0,
                                goal=out.goal, stats=stats)
        else:
            solved = res.status not in ("hold", "no_path", "error")
            if solved:
                events.append(("solve_failed", f"{self.method.name}: {res.status} after {res.iterations} iterations "
                               f"({res.solve_time_s:.2f} s)", {"status": res.status, "iterations": res.iterations}))
            keep = self.last_good if (self.last_good is not None and self.last_good.t[-1] > st.t + 1e-9) else None
            if keep is not None and solved:
                stats["fallback"] = "previous"
                plan = plan_message(keep, step=st.step, t=st.t, plan_id=self.plan_id, method=self.method.name,
                                    x0=x0, goal=out.goal, status=f"kept_previous ({res.status})", success=False,
                                    stats=stats)
            else:
                hold = res if res.status in ("hold", "no_path") else self.method.hold(st.t, x0, "hold")
                stats["fallback"] = "hold"
                plan = plan_message(hold, step=st.step, t=st.t, plan_id=self.plan_id, method=self.method.name,
                                    x0=x0, goal=out.goal, status=hold.status, success=False, stats=stats)
        self.last = plan
        self.record(plan)
        return _Decision(plan, events)

    def record(self, plan: Plan) -> None:
        """The plan's path, what it assumed of moving obstacles (``DynamicPolicy.record``), the method's geometry
        and the solver's statistics: solve time, iterations, success (1/0), failed solves so far, and the status
        as a text line (a warning when the solve failed, with the fallback taken)."""
        rec = self.p.recorder
        rec.set_time(plan.t)
        self.method.record(rec, plan.t, self.world)  # methods log their geometry only when it changes
        policy = _policy(self.method)
        if policy is not None:
            policy.record(rec, plan.t)
        rec.set_time(plan.t)
        rec.log(ENTITY.plan_path, rr.LineStrips2D([plan.eta[:, :2]], colors=[COLORS["plan"]]))
        st = plan.stats
        solved = st.get("solver_status") not in ("hold", "no_path", "error")
        if solved and not st.get("solve_success"):
            self.failures += 1
        rec.log(f"{ENTITY.solve}/time_s", rr.Scalars(float(st.get("solve_time_s") or 0.0)))
        rec.log(f"{ENTITY.solve}/iterations", rr.Scalars(float(st.get("iterations") or 0)))
        rec.log(f"{ENTITY.solve}/success", rr.Scalars(1.0 if st.get("solve_success") else 0.0))
        rec.log(f"{ENTITY.solve}/failures", rr.Scalars(float(self.failures)))
        fallback = f", fallback {st['fallback']}" if st.get("fallback") else ""
        time_s = st.get("solve_time_s")
        took = f" in {time_s:.3f} s" if time_s is not None else ""
        text = (f"plan {plan.plan_id}: {st.get('solver_status')} after {st.get('iterations') or 0} iterations{took} "
                f"({st.get('solver') or self.method.name}){fallback}")
        rec.log(f"{ENTITY.solve}/status", rr.TextLog(text, level="INFO" if st.get("solve_success") else "WARN"))
        rec.maybe_flush(plan.t)


def _policy(method):
    """The moving-obstacle policy of ``method`` (the active one of a hybrid), or None."""
    active = getattr(method, "active", None)
    if isinstance(active, str) and callable(getattr(method, "method", None)):
        method = method.method(active)
    return getattr(method, "dynamic", None)


def run_participant(p: Participant) -> int:
    loop = PlannerLoop(p)
    # a pose-only plant: plan from the controller's estimate (same steps, nu from its observer)
    source = p.bus.keys.estimate if p.scenario.estimates_velocity else p.bus.keys.state
    states: queue.Queue = p.bus.subscribe_queue(source, VesselState)
    sightings: queue.Queue = p.bus.subscribe_queue(p.bus.keys.obstacles, Obstacles)
    p.ready()
    _log.info("planner ready: run %s, method %s, every %d steps", p.run_info.run, loop.method.name, loop.every)
    next_step = 0
    answered: tuple[int, object] | None = None  # (step, Plan | PlanAck): the answer to re-send for a re-sent state
    early: dict[int, Obstacles] = {}

    def sighting_for(step: int) -> Obstacles | None:
        """Lockstep: block until the sensor's message of ``step``; realtime: the newest one, if any."""
        newest = None
        while True:
            if p.lockstep and step in early:
                return early.pop(step)
            try:
                msg = sightings.get(timeout=0.2) if p.lockstep else sightings.get_nowait()
            except queue.Empty:
                if not p.lockstep:
                    return newest
                if p.should_stop():
                    return None
                continue
            if p.lockstep:
                early[msg.step] = msg
            elif newest is None or msg.step > newest.step:
                newest = msg

    for st in p.incoming(states):
        if p.lockstep and not (loop.due(st) or loop.sensor_instant(st.step)):
            continue  # in lockstep the planner answers exactly the instants the controller waits for
        if answered is not None and st.step <= answered[0]:
            if p.lockstep and st.step == answered[0]:
                msg = answered[1]
                p.bus.publish(p.bus.keys.plan if isinstance(msg, Plan) else p.bus.keys.plan_ack, msg)
            continue
        sensor_now = loop.sensor_instant(st.step) if p.lockstep else bool(loop.sensor_every)
        changes: list[str] = []
        if sensor_now:
            obs = sighting_for(st.step)
            if obs is None and p.lockstep:
                break
            if obs is not None:
                changes = loop.update_world(obs)
        periodic = loop.due(st) if p.lockstep else st.step >= next_step
        dynamic = not periodic and sensor_now and loop.wants_replan(st)
        if periodic or changes or dynamic:
            decision = loop.on_state(st, force=True)
            events = list(decision.events)
            reason = "detection" if changes else ("dynamic_obstacle" if dynamic else None)
            if reason is not None:
                why = "; ".join(changes) if changes else "moving obstacle"
                mine = [i for i, e in enumerate(events) if e[0] == "replan"]
                if mine:  # the method explained its replan: tag it rather than count it twice
                    kind, message, data = events[mine[0]]
                    events[mine[0]] = (kind, f"{why}: {message}", {**data, "reason": reason})
                else:
                    events.insert(0, ("replan", why, {"reason": reason}))
            for kind, message, data in events:
                p.event(st.step, st.t, kind, message, **data)
            p.bus.publish(p.bus.keys.plan, decision.plan)
            answered = (st.step, decision.plan)
            next_step = (decision.plan.step // loop.every + 1) * loop.every
        elif sensor_now and p.lockstep:
            ack = PlanAck(step=st.step, t=st.t, plan_id=loop.plan_id)
            p.bus.publish(p.bus.keys.plan_ack, ack)
            answered = (st.step, ack)
    _log.info("planner stopping: %s", p.end_reason)
    summary = {"method": loop.method.name, "plans": loop.plan_id, **loop.method.summary()}
    p.event(loop.last.step if loop.last else 0, loop.last.t if loop.last else 0.0, "info", "planner summary",
            planner_summary=summary)
    return 0 if p.ended.is_set() else 3


def main(args: ParticipantArgs) -> int:
    """Join run ``args.run`` as the planner and serve it until the run ends."""
    return serve(args, run_participant, _log)
