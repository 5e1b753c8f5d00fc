"""The DP controller participant: ``berth controller --run ID --connect ENDPOINT``.

On each controller instant (every ``1 / control.rate_hz`` of sim time) it turns vessel state k into thruster
command k. In ``dp`` mode: tau = tau_ff + R^T(psi) tau_PID (thesis 2.3.3-2.3.5), allocated to the vessel's
thrusters, tracking the scenario's target pose (no planner) or the latest plan (interpolated; the plan's
forces as feed-forward). In ``open_loop`` mode it replays the plan's thruster commands (thesis 4.1).

The plant's interface profile (``vessel.inputs``) decides what a command holds: per-thruster commands
(allocated), or the generalized force itself (``X, Y, N`` in the body frame, or ``F_north, F_east, N``),
clipped to the vessel's thruster capacity. For a plant that measures the pose only (``vessel.outputs =
"eta"``) a passive observer (``controller.observer``) estimates ν; the controller uses the estimate and
publishes it on ``estimate`` at every controller instant, before it waits for a plan, and the planner plans
from it.

In lockstep it answers every controller instant exactly once (a re-sent state gets the same command again),
and at the instant a plan takes effect (planning instant + ``planner.latency_steps``) it waits for that plan,
so the run does not depend on how long a solve takes. In realtime it acts on the newest state and plan.
"""
from __future__ import annotations

import logging
import math
import queue
from dataclasses import dataclass, replace

import numpy as np
import rerun as rr

from fmus.params import load_vessel
from plant.interface import command_roles
from messages.participant import Participant, ParticipantArgs, serve
from messages.recording import ENTITY, is_azimuth
from messages.types import Plan, PlanAck, ThrusterCommand, VesselState

from .allocation import TauAllocator
from .errors import ControllerError
from .dp import DPController, control_model, default_gains
from .observer import PassiveObserver, observer_gains
from .reference import PoseReference, TrajectoryReference

__all__ = ["ControllerLoop", "main"]

_log = logging.getLogger("berth.controller")


@dataclass
class _Columns:
    """Per-instant values buffered for Rerun ``send_columns``."""

    names: tuple[str, ...]
    degrees: tuple[int, ...] = ()
    """The columns (indexes) recorded in degrees (the values are radians)."""

    def __post_init__(self):
        self.t: list[float] = []
        self.rows: list[np.ndarray] = []

    def add(self, t: float, row) -> None:
        self.t.append(t)
        self.rows.append(np.asarray(row, dtype=float))


FALLBACK_STATUSES = ("hold", "no_path", "error")


def is_fallback_hold(plan: Plan) -> bool:
    """``plan`` is the planner's stop-and-hold fallback (no feasible plan), not a trajectory to replay."""
    return (plan.stats or {}).get("fallback") == "hold" or plan.status in FALLBACK_STATUSES


class ControllerLoop:
    """The controller's reaction to states; separated from the process so tests can drive it directly."""

    def __init__(self, p: Participant):
        self.p = p
        sc = p.scenario
        params = load_vessel(sc.vessel.model)
        tuning = {k: v for k, v in (("omega", sc.control.omega), ("zeta", sc.control.zeta),
                                    ("integral_ratio", sc.control.integral_ratio)) if v is not None}
        self.params = replace(params, control={**params.control, **tuning}) if tuning else params
        self.dt = 1.0 / sc.control.rate_hz
        self.every = sc.steps_per_control
        self.inputs = sc.vessel.inputs
        self.command_names = command_roles(params.commands, self.inputs)
        model = control_model(self.params)
        allocator = TauAllocator(self.params, self.dt) if self.inputs != "thrusters" else None
        self.dp = DPController(self.params, default_gains(self.params, model, allocator), self.dt, model=model,
                               allocator=allocator)
        self.observer: PassiveObserver | None = None
        if sc.estimates_velocity:
            c = self.params.control
            omega = (sc.control.observer_bandwidth,) * 3 if sc.control.observer_bandwidth else c["observer_omega"]
            gains = observer_gains(model.inertia, omega, float(c.get("observer_zeta", 1.0)),
                                   float(c.get("observer_bias_time_s", 1000.0)))
            self.observer = PassiveObserver(model.inertia, model.linear_damping(), gains, self.dt)
        self._estimate: VesselState | None = None
        self._synced = False
        self.planned = "planner" in sc.roles
        self.open_loop = sc.control.mode == "open_loop"
        self.plan_every = sc.steps_per_plan if self.planned else 0
        self.sensor_every = sc.steps_per_sensor if sc.has_sensor else 0
        self.latency = sc.planner.latency_steps if self.planned else 0
        self.reference = None if self.planned else PoseReference(sc.dock.pose)
        self.plan: Plan | None = None
        self.plans_applied = 0
        self.holding = False
        """Open loop on a fallback plan (a failed solve): the DP controller brakes and holds the plan's pose instead
        of replaying zero thrust, which would leave the vessel coasting (issue 14); the next successful plan is
        replayed again."""
        self.fallback_holds = 0
        self._alpha0: np.ndarray | None = None
        # commands that keep their last value when a replayed plan has run out (azimuth angles)
        self._held = [i for i, n in enumerate(params.commands) if n.startswith("alpha")] if self.inputs == "thrusters" else []
        self.last: ThrusterCommand | None = None
        self.cols = {
            ENTITY.tau: _Columns(("X", "Y", "N")),
            ENTITY.tau_achieved: _Columns(("X", "Y", "N")),
            ENTITY.commands: _Columns(self.command_names, tuple(i for i, n in enumerate(self.command_names)
                                                                if is_azimuth(n))),
            ENTITY.tracking_error: _Columns(("x", "y", "psi_deg"), (2,)),
        }
        if self.observer is not None:
            self.cols[ENTITY.nu_hat] = _Columns(("u", "v", "r_deg_s"), (2,))
        self._flushed_t = 0.0
        self._styled: set[str] = set()

    def plan_needed(self, step: int) -> int | None:
        """The step of the plan that must be applied before answering ``step`` (lockstep), or None."""
        if not self.planned:
            return None
        j = step - self.latency
        if j < 0:
            return None
        if j % self.plan_every == 0 or (self.sensor_every and j % self.sensor_every == 0):
            return j
        return None

    def is_duplicate(self, st: VesselState) -> bool:
        return self.last is not None and st.step <= self.last.step

    def apply_plan(self, plan: Plan | PlanAck) -> None:
        """Track ``plan`` from now on (a PlanAck keeps the current plan)."""
        if isinstance(plan, PlanAck):
            return
        if self.plan is not None and (plan.step < self.plan.step or plan.plan_id == self.plan.plan_id):
            return
        self.plan = plan
        self.plans_applied += 1
        self._alpha0 = None  # the azimuth angles when this plan starts, from the next state
        was = self.holding
        self.holding = self.open_loop and is_fallback_hold(plan)
        if self.holding and not was:
            self.fallback_holds += 1
            _log.warning("open loop: plan %d is a fallback (%s): the DP controller brakes and holds the pose",
                         plan.plan_id, plan.status)
        elif was and not self.holding:
            _log.info("open loop: plan %d succeeded: replaying its thrust again", plan.plan_id)
        if not self.open_loop or self.holding:
            self.reference = TrajectoryReference.from_arrays(plan.times, plan.eta, plan.nu, tau_ff=plan.tau)

    def _replay(self, t: float) -> tuple[dict[str, float], tuple[float, float, float]]:
        if self.inputs != "thrusters":  # a tau plant replays the planned body force
            p = self.plan
            i = -1 if p is None else int(np.searchsorted(p.times, t + 1e-9, side="right")) - 1
            tau = p.tau[i] if p is not None and 0 <= i < len(p.tau) else np.zeros(3)
            values, tau_a, _ = self.dp.allocator.allocate(tau)
            return values, tuple(float(x) for x in tau_a)
        names = self.params.commands
        p = self.plan
        if p is None or len(p.commands) == 0:
            return {n: 0.0 for n in names}, (0.0, 0.0, 0.0)
        i = int(np.searchsorted(p.times, t + 1e-9, side="right")) - 1
        if 0 <= i < len(p.commands):
            row, tau = p.commands[i].copy(), p.tau[i]
            if self._held:
                # the plan's azimuth angles are linear within an interval (their rate is the control) and the
                # commands hold the angle at the interval's end: command the angle the plan has at t, so the
                # rate-limited plant follows the plan instead of racing ahead to the end angle
                start = p.commands[i - 1][self._held] if i > 0 else self._alpha0
                if start is not None:
                    s = (t - p.times[i]) / (p.times[i + 1] - p.times[i])
                    row[self._held] = start + s * (row[self._held] - start)
        else:
            row = np.zeros(len(names))
            last = p.commands[-1 if i >= 0 else 0]
            row[self._held] = last[self._held]
            tau = np.zeros(3)
        by_name = dict(zip(p.command_names, row))
        return {n: float(by_name.get(n, 0.0)) for n in names}, tuple(float(x) for x in tau)

    def estimate(self, st: VesselState) -> VesselState | None:
        """The observer's estimate for controller instant ``st`` (None without an observer, off an instant, or
        for a stale state); a repeated state gets the same estimate. Call before ``on_state``."""
        if self.observer is None or st.step % self.every != 0:
            return None
        if self._estimate is not None and st.step <= self._estimate.step:
            return self._estimate if st.step == self._estimate.step else None
        tau = self.last.tau if self.last is not None else (0.0, 0.0, 0.0)
        _, nu_hat = self.observer.update(st.eta, tau)
        self._estimate = VesselState(step=st.step, t=st.t, eta=st.eta, nu=tuple(float(v) for v in nu_hat),
                                     extras=st.extras)
        self.cols[ENTITY.nu_hat].add(st.t, nu_hat)
        return self._estimate

    def _wire(self, values: dict[str, float], psi: float) -> dict[str, float]:
        """Body-frame tau commands as the plant takes them (tau_ned: rotated into NED with the measured heading)."""
        if self.inputs != "tau_ned":
            return values
        c, s = math.cos(psi), math.sin(psi)
        X, Y = values["X"], values["Y"]
        return {"F_north": float(c * X - s * Y), "F_east": float(s * X + c * Y), "N": values["N"]}

    def on_state(self, st: VesselState) -> ThrusterCommand | None:
        """The command for ``st`` (None when ``st`` is not a controller instant or is stale)."""
        if st.step % self.every != 0:
            return None
        if self.last is not None:
            if st.step == self.last.step:
                return self.last
            if st.step < self.last.step:
                return None
        if self.observer is not None:
            est = self.estimate(st)
            st = est if est is not None else st
        if st.nu is None:
            raise ControllerError("the plant reports no velocity and no observer runs: set control.observer = 'passive'")
        if not self._synced:
            self._sync_actuators(st)
        if self.reference is None:
            self.reference = PoseReference(st.eta)  # no plan yet: hold where we are
        if self.open_loop and not self.holding:
            if self._alpha0 is None and self._held:
                alpha = [st.extras.get(f"{self.params.commands[i]}_actual") for i in self._held]
                self._alpha0 = np.asarray(alpha, dtype=float) if None not in alpha else None
            values, tau = self._replay(st.t)
            values = self._wire(values, st.eta[2])
            cmd = ThrusterCommand(step=st.step, t=st.t, values=values, source="open_loop", tau=tau)
            self.last = cmd
            self.cols[ENTITY.commands].add(st.t, [values[n] for n in self.command_names])
            self.cols[ENTITY.tau_achieved].add(st.t, tau)
            return cmd
        out = self.dp.step(np.asarray(st.eta), np.asarray(st.nu), self.reference.at(st.t))
        values = self._wire({k: float(v) for k, v in out.commands.items()}, st.eta[2])
        cmd = ThrusterCommand(step=st.step, t=st.t, values=values, source="dp",
                              tau=tuple(float(x) for x in out.tau_achieved))
        self.last = cmd
        self.cols[ENTITY.tau].add(st.t, out.tau_desired)
        self.cols[ENTITY.tau_achieved].add(st.t, out.tau_achieved)
        self.cols[ENTITY.commands].add(st.t, [cmd.values[n] for n in self.command_names])
        self.cols[ENTITY.tracking_error].add(st.t, out.eta_error)
        return cmd

    def maybe_flush(self, t: float) -> None:
        """Send the buffered columns and a recording segment once ``flush_every_s`` of sim time has passed. The
        process calls it after publishing the instant's command, so the ~10 ms a flush takes (measured, station
        keeping: 10 ms every 100 steps) overlap the orchestrator's step instead of delaying the command."""
        if self._flush_due(t):
            self.flush(t)

    def _sync_actuators(self, st: VesselState) -> None:
        """Start the allocator from the plant's actual azimuth angles (reported as extra outputs)."""
        self._synced = True
        if not self._held:
            return
        alpha = [st.extras.get(f"{self.params.commands[i]}_actual") for i in self._held]
        if any(a is None for a in alpha):
            _log.warning("the plant reports no azimuth angles (roles %s): the allocator starts from 0 rad and "
                         "assumes the azimuths follow their commands; map them in [vessel.ports]",
                         ", ".join(f"{self.params.commands[i]}_actual" for i in self._held))
        if all(a is not None for a in alpha):
            state = self.dp.state()
            state["allocator"] = {**state.get("allocator", {}), "alpha": alpha}
            self.dp.set_state(state)

    def _flush_due(self, t: float) -> bool:
        """``flush_every_s`` of sim time since the last segment, or a live view's wall-clock cut
        (``Recorder.wall_due``)."""
        rec = self.p.recorder
        return t - self._flushed_t >= rec.flush_every_s or bool(getattr(rec, "wall_due", lambda: False)())

    _SERIES = {ENTITY.tau: ("desired", 2.0), ENTITY.tau_achieved: ("achieved", 1.0)}
    """Series names that tell desired from achieved τ in their shared panel, and line widths."""

    def _style(self, path: str, names: tuple[str, ...]) -> None:
        """The series names of ``path`` (static, once, with its first data: open loop records no desired τ)."""
        self._styled.add(path)
        if path in self._SERIES:
            what, width = self._SERIES[path]
            for axis in names:
                self.p.recorder.log(f"{path}/{axis}", rr.SeriesLines(names=f"{axis} {what}", widths=width), static=True)

    def flush(self, t: float | None = None) -> None:
        rec = self.p.recorder
        for path, c in self.cols.items():
            if not c.t:
                continue
            if path not in self._styled:
                self._style(path, c.names)
            tc = [rec.time_column(np.asarray(c.t))]
            data = np.vstack(c.rows)
            if c.degrees:
                data[:, list(c.degrees)] = np.degrees(data[:, list(c.degrees)])
            for j, name in enumerate(c.names):
                rec.send_columns(f"{path}/{name}", tc, rr.Scalars.columns(scalars=data[:, j]))
            c.t.clear()
            c.rows.clear()
        if t is not None:
            self._flushed_t = t
            rec.flush(t)


def run_participant(p: Participant) -> int:
    loop = ControllerLoop(p)
    states = p.bus.inbox(p.bus.keys.state, VesselState)  # the per-step path: read here, no callback thread
    plans: queue.Queue = p.bus.subscribe_queue(p.bus.keys.plan, Plan)
    p.bus.subscribe(p.bus.keys.plan_ack, PlanAck, plans.put)
    pending: dict[int, Plan | PlanAck] = {}
    p.ready()
    _log.info("controller ready: run %s, pace %s, %g Hz, mode %s", p.run_info.run, p.run_info.pace, 1 / loop.dt,
              p.scenario.control.mode)

    def take_plans(block_for: int | None) -> bool:
        """Move received plans to ``pending``; with ``block_for``, wait until that step's plan is there."""
        while True:
            try:
                plan = plans.get(timeout=0.2) if block_for is not None and block_for not in pending else plans.get_nowait()
            except queue.Empty:
                if block_for is None or block_for in pending:
                    return True
                if p.should_stop():
                    return False
                continue
            pending[plan.step] = plan

    for st in p.incoming(states):
        est = loop.estimate(st)
        if est is not None:
            p.bus.publish(p.bus.keys.estimate, est)
        if not p.lockstep:
            take_plans(None)
            newest = [m for m in pending.values() if isinstance(m, Plan)]
            if newest:
                loop.apply_plan(max(newest, key=lambda m: m.step))
            pending.clear()
        elif st.step % loop.every == 0 and not loop.is_duplicate(st):
            need = loop.plan_needed(st.step)
            if need is not None:
                if not take_plans(need):
                    break
                loop.apply_plan(pending.pop(need))
                for old in [k for k in pending if k < need]:
                    del pending[old]
        cmd = loop.on_state(st)
        if cmd is not None:
            p.bus.publish(p.bus.keys.command, cmd)
            loop.maybe_flush(st.t)
    _log.info("controller stopping: %s", p.end_reason)
    loop.flush()
    return 0 if p.ended.is_set() else 3


def main(args: ParticipantArgs) -> int:
    """Join run ``args.run`` as the controller and serve it until the run ends."""
    return serve(args, run_participant, _log)
