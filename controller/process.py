"""The DP controller participant: ``berth controller --run ID --connect ENDPOINT``.

On each controller instant (every ``1 / control.rate_hz`` of sim time) it turns vessel state k into thruster
command k: tau = tau_ff + R^T(psi) tau_PID (thesis 2.3.3-2.3.5), allocated to the vessel's thrusters. The
reference is the scenario's target pose, or the latest plan once a planner publishes plans. In lockstep it
answers every controller instant exactly once (a re-sent state gets the same command again); in realtime it
acts on the newest state it has.
"""
from __future__ import annotations

import logging
import queue
from dataclasses import dataclass, replace

import numpy as np
import rerun as rr

from fmus.params import load_vessel
from messages.participant import Participant, ParticipantArgs, join_run
from messages.recording import ENTITY
from messages.types import ThrusterCommand, VesselState

from .dp import DPController, default_gains
from .reference import PoseReference

__all__ = ["ControllerLoop", "main"]

_log = logging.getLogger("berth.controller")


@dataclass
class _Columns:
    """Per-instant values buffered for Rerun ``send_columns``."""

    names: tuple[str, ...]

    def __post_init__(self):
        self.t: list[float] = []
        self.rows: list[np.ndarray] = []

    def add(self, t: float, row) -> None:
        self.t.append(t)
        self.rows.append(np.asarray(row, dtype=float))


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
        self.dp = DPController(self.params, default_gains(self.params), self.dt)
        self._synced = False
        self.reference = PoseReference(sc.dock.pose)
        self.last: ThrusterCommand | None = None
        cmd_names = tuple(self.params.commands)
        self.cols = {
            ENTITY.tau: _Columns(("X", "Y", "N")),
            ENTITY.tau_achieved: _Columns(("X", "Y", "N")),
            ENTITY.commands: _Columns(cmd_names),
            ENTITY.tracking_error: _Columns(("x", "y", "psi")),
        }
        self._flushed_t = 0.0

    def on_state(self, st: VesselState) -> ThrusterCommand | None:
        """The command for ``st`` (None when ``st`` is not a controller instant or is stale)."""
        if st.step % self.every != 0:
            return None
        if self.last is not None:
            if st.step == self.last.step:
                return self.last
            if st.step < self.last.step:
                return None
        if not self._synced:
            self._sync_actuators(st)
        out = self.dp.step(np.asarray(st.eta), np.asarray(st.nu), self.reference.at(st.t))
        cmd = ThrusterCommand(step=st.step, t=st.t, values={k: float(v) for k, v in out.commands.items()},
                              source="dp", tau=tuple(float(x) for x in out.tau_achieved))
        self.last = cmd
        self.cols[ENTITY.tau].add(st.t, out.tau_desired)
        self.cols[ENTITY.tau_achieved].add(st.t, out.tau_achieved)
        self.cols[ENTITY.commands].add(st.t, [cmd.values[n] for n in self.params.commands])
        self.cols[ENTITY.tracking_error].add(st.t, out.eta_error)
        if st.t - self._flushed_t >= self.p.recorder.flush_every_s:
            self.flush(st.t)
        return cmd

    def _sync_actuators(self, st: VesselState) -> None:
        """Start the allocator from the plant's actual azimuth angles (reported as extra outputs)."""
        self._synced = True
        alpha = [st.extras.get(f"alpha{i}_actual") for i in (1, 2)]
        if all(a is not None for a in alpha):
            state = self.dp.state()
            state["allocator"] = {**state.get("allocator", {}), "alpha": alpha}
            self.dp.set_state(state)

    def flush(self, t: float | None = None) -> None:
        rec = self.p.recorder
        for path, c in self.cols.items():
            if not c.t:
                continue
            tc = [rec.time_column(np.asarray(c.t))]
            data = np.vstack(c.rows)
            for j, name in enumerate(c.names):
                rec.send_columns(f"{path}/{name}", tc, rr.Scalars.columns(scalars=data[:, j]))
            c.t.clear()
            c.rows.clear()
        if t is not None:
            self._flushed_t = t
            rec.flush(t)


def run_participant(p: Participant) -> int:
    loop = ControllerLoop(p)
    states: queue.Queue = p.bus.subscribe_queue(p.bus.keys.state, VesselState)
    p.ready()
    _log.info("controller ready: run %s, pace %s, %g Hz", p.run_info.run, p.run_info.pace, 1 / loop.dt)
    while not p.should_stop():
        try:
            st = states.get(timeout=0.2)
        except queue.Empty:
            continue
        if not p.lockstep:
            while True:
                try:
                    st = states.get_nowait()
                except queue.Empty:
                    break
        cmd = loop.on_state(st)
        if cmd is not None:
            p.bus.publish(p.bus.keys.command, cmd)
    _log.info("controller stopping: %s", p.end_reason)
    loop.flush()
    return 0 if p.ended.is_set() else 3


def main(args: ParticipantArgs) -> int:
    """Join run ``args.run`` as the controller and serve it until the run ends."""
    p = join_run(args, _log)
    try:
        return run_participant(p)
    finally:
        p.close()
