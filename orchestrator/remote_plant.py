"""The plant participant (``berth plant``) seen from the orchestrator: the plant's surface over the bus, behind
the step watchdog.

Protocol (one request and one reply per step; ``messages.types.PlantStep`` / ``PlantSample``):

1. After the plant participant is alive, the orchestrator sends ``PlantStep(step=0, advance=False)``; the plant
   answers ``PlantSample`` 0: its outputs at the start and its resolved interface (or ``error``: exit 2). The
   participant opens its FMU after it joined, so sample 0 may take as long as loading the FMU (up to
   ``run.startup_timeout_s``), and a plant process that dies before sample 0 (a crash while loading its FMU) is a
   bad FMU too: exit 2, ``bad_fmu``, naming the FMU and pointing at plant.log.
2. Step k: ``PlantStep(step=k, t, h, inputs)`` on ``plant/step``; the plant sets the inputs, advances from t by
   h and answers ``PlantSample`` k + 1 on ``plant/sample``. An unanswered request is re-sent every second;
   the plant answers a repeated request with the same sample, so a lost message delays a run, never changes it.
3. Watchdog: no answer within ``run.step_timeout_s``, or the plant's liveliness token (process) gone, is a
   ``PlantLost``: the run ends with a ``plant_lost`` event (exit 3), and a hung plant process is killed.

Anything that speaks this protocol (a real-time simulator, a bridge to a vessel) can stand in for the plant.
"""
from __future__ import annotations

import queue
import time
from pathlib import Path

from fmus.params import load_vessel
from messages.types import PlantSample, PlantStep
from plant.errors import PlantConfigError, PlantError
from plant.fmu import PlantOutputs
from plant.interface import PlantInterface, command_roles

from .errors import PlantLost

__all__ = ["RemotePlant"]

RESEND_S = 1.0
POLL_S = 0.05


class _RemoteInterface:
    """What the orchestrator needs of a remote plant's interface: the input roles and the description."""

    def __init__(self, commands: tuple[str, ...], local: PlantInterface | None):
        self.commands = commands
        self.description: dict = local.describe() if local is not None else {}
        self.ports = dict(local.ports) if local is not None else {}
        """The resolved roles where the plant file is readable here (for the record), else empty."""
        self.extra_outputs = dict(local.extra_outputs) if local is not None else {}

    @property
    def has_velocity(self) -> bool:
        ports = self.description.get("ports", {})
        return all(r in ports for r in ("u", "v", "r"))

    def describe(self) -> dict:
        return {**self.description, "process": "plant participant"}


class RemotePlant:
    """The surface of ``plant.fmu.FmuPlant`` (``set_inputs``, ``do_step``, ``outputs``, ``close``) over the bus."""

    def __init__(self, sc, path: Path, local_interface: PlantInterface | None):
        self.sc = sc
        self.path = path
        self.interface = _RemoteInterface(command_roles(load_vessel(sc.vessel.model).commands, sc.vessel.inputs),
                                          local_interface)
        self.timeout_s = sc.run.step_timeout_s
        self.bus = None
        self.supervisor = None
        self._q = None
        """The plant's samples (``messages.bus.Inbox``), from ``attach``."""
        self._inputs: list[float] = [0.0] * len(self.interface.commands)
        self._last: PlantSample | None = None
        self.fmu = None
        """Never an fmpy instance: set_inputs after a loss is a no-op."""

    def attach(self, bus) -> None:
        """Subscribe to the plant's samples (before the participants start)."""
        self.bus = bus
        self._q = bus.inbox(bus.keys.plant_sample, PlantSample)  # the per-step path: read on the waiting thread

    def died_loading(self, supervisor) -> PlantConfigError:
        """The bad-FMU error (exit 2) of a plant participant that died before its first sample: while it loaded
        or instantiated the FMU (seen by the watchdog, or by the supervisor before the participant joined)."""
        hd = supervisor.participants.get("plant")
        log = f"; see {hd.log_path}" if hd is not None and hd.log_path else ""
        return PlantConfigError(
            f"{self.sc.source or '<scenario>'}: FMU {self.path}: the plant participant died while loading or "
            f"instantiating it, before its first sample ({supervisor.why_lost('plant')}): a broken FMU binary?"
            f"{log}")

    def start(self, supervisor) -> None:
        """Ask for sample 0; PlantConfigError (exit 2) if the plant participant could not open its FMU, or died
        before it answered (a crash while loading the FMU)."""
        self.supervisor = supervisor
        try:
            smp = self._request(PlantStep(step=0, t=0.0, h=0.0, inputs={}, advance=False), want=0,
                                timeout_s=max(self.timeout_s, self.sc.run.startup_timeout_s))
        except PlantLost as exc:
            if not getattr(exc, "died", False):
                raise
            raise self.died_loading(supervisor) from None
        if smp.interface:
            self.interface.description = dict(smp.interface)

    def _request(self, req: PlantStep, want: int, timeout_s: float | None = None) -> PlantSample:
        self.bus.publish(self.bus.keys.plant_step, req)
        timeout_s = self.timeout_s if timeout_s is None else timeout_s
        t0 = time.monotonic()
        resend = t0 + RESEND_S
        while True:
            now = time.monotonic()
            if now - t0 > timeout_s:
                self.supervisor.kill("plant")
                which = "run.step_timeout_s" if timeout_s == self.timeout_s else "run.startup_timeout_s"
                doing = "in doStep" if req.advance else "while loading or initialising"
                raise PlantLost("plant", f"the plant did not answer step {req.step} within {timeout_s:g} s "
                                         f"({which}): is the FMU hanging {doing}? The plant process was killed")
            try:
                smp = self._q.get(timeout=POLL_S)
            except queue.Empty:
                hd = self.supervisor.participants.get("plant")
                if hd is not None and (not hd.alive or (hd.process is not None and hd.process.poll() is not None)):
                    lost = PlantLost("plant", f"the plant participant was lost at step {req.step}: "
                                              f"{self.supervisor.why_lost('plant')}")
                    lost.died = True
                    raise lost
                if now >= resend:
                    self.bus.publish(self.bus.keys.plant_step, req)
                    resend = now + RESEND_S
                continue
            if smp.step != want:
                continue
            if smp.error:
                if want == 0:
                    raise PlantConfigError(smp.error)
                raise PlantError(f"plant participant: {smp.error}")
            self._last = smp
            return smp

    def set_inputs(self, values) -> None:
        self._inputs = [float(v) for v in values]

    def do_step(self, t: float, h: float) -> None:
        k = int(round(t / h))
        self._request(PlantStep(step=k, t=t, h=h, inputs=dict(zip(self.interface.commands, self._inputs))),
                      want=k + 1)

    def outputs(self) -> PlantOutputs:
        s = self._last
        return PlantOutputs(tuple(s.eta), tuple(s.nu) if s.nu is not None else None, dict(s.feedback), dict(s.extras))

    def close(self) -> None:
        pass
