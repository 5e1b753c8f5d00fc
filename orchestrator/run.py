"""``berth run``: one co-simulation run, from scenario file to summary and recording.

The orchestrator is the only one that touches the FMU and the only clock. Lockstep (default): at every step
k it publishes state k, waits for command k on the controller's instants, applies it and steps the FMU; no
decision reads the wall clock, so a scenario gives the same trajectory bit for bit. Realtime: steps are paced
to the wall clock (times a factor) and the latest command is applied; this is the hardware-in-the-loop mode.

Failure semantics: a lost or stalled participant, an FMU error or a non-finite output stops the run with zero
thrust, an event, the summary (``exit_reason``) and the recording, and a non-zero exit code:

| code | meaning                                                             |
|------|---------------------------------------------------------------------|
| 0    | reached the target / docked                                         |
| 1    | ran to the time limit without reaching it                           |
| 2    | bad input (scenario, FMU, options): nothing was run                 |
| 3    | failure during the run (participant lost/stalled, plant error, ...) |
"""
from __future__ import annotations

import errno
import json
import logging
import math
import os
import platform
import signal
import queue
import shutil
import socket
import tempfile
import threading
import time
import uuid
from array import array
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import rerun as rr
import zenoh
from shapely.geometry import Polygon

from fmus.params import load_vessel
from messages.auth import RunSecret, SecretError
from messages.bus import Bus, Inbox, ZenohOptions, free_tcp_endpoint, zenoh_args
from messages.codec import MAX_SEGMENT_BYTES
from messages.errors import ScenarioError
from messages.keys import validate_run_id
from messages.recording import (COLORS, ENTITY, SNAPSHOT_EVERY_S, Recorder, default_blueprint, event_level,
                                file_sink, live_view_from_env, log_map_frame, merge_segments,
                                parse_segment_attachment)
from messages.scenario import Scenario, load_scenario, scenario_to_dict, with_overrides
from messages.types import Event, ParticipantInfo, Plan, RunInfo, ThrusterCommand, VesselState
from messages.world import obstacle_polygon_at

from plant.errors import PlantConfigError, PlantError
from plant.fmu import FmuPlant
from plant.interface import POSE_ROLES, VELOCITY_ROLES, command_roles
from plant.events import EventSchedule
from plant.setup import check_interface, open_plant, plant_path
from plant.system import SystemPlant, is_system_file

from . import SUPERVISED_ENV
from .errors import CoSimError, PlantCrashedStarting, ParticipantLost, ParticipantStalled, PlantLost
from .remote_plant import RemotePlant
from .metrics import (ContactMonitor, DockMonitor, ErrorStats, MinClearance, body_velocity, describe_against,
                      hull_vertices, percentiles)
from .supervisor import Supervisor, signal_name

__all__ = ["RunOptions", "main", "EXIT_REACHED", "EXIT_NOT_REACHED", "EXIT_BAD_INPUT", "EXIT_FAILURE"]

EXIT_REACHED, EXIT_NOT_REACHED, EXIT_BAD_INPUT, EXIT_FAILURE = 0, 1, 2, 3
RESEND_S = 1.0
"""Wall seconds between re-sends of an unanswered state (participants answer duplicates idempotently)."""
IGNORED_LOG_FIRST = 3
"""Ignored commands logged in full per reason (then one line every IGNORED_LOG_EVERY, and a count at the end)."""
IGNORED_LOG_EVERY = 100
RUN_ID_QUERY_S = 0.3
"""Wall seconds a starting orchestrator asks the network it joined for another live orchestrator of its run id."""
DISK_FULL = (errno.ENOSPC, errno.EDQUOT)
RESERVE_BYTES = 64 * 1024
"""Disk space a run keeps aside in its run directory (``.reserve``) so that a full disk still gets a summary."""
KEPT_STEPS = 100
"""Steps of the series kept at least behind the newest sample once flushed: the commands a late repeat is
compared with (``_Run._accept``), the velocities a late observer estimate is paired with (``_Run.account``)."""
REPLAY_CHUNK = 1000
"""Rows of a dead orchestrator's journal that the post-mortem reads between two counts into the summary."""

_log = logging.getLogger("berth.orchestrator")


@dataclass(frozen=True)
class RunOptions:
    """Options of one ``berth run``."""

    scenario: Path | Scenario
    """A scenario file, or the Scenario itself (as ``berth.api.run`` hands it over, overrides applied)."""
    out_dir: Path | None = None
    """Run directory (default runs/<run id>)."""
    run_id: str | None = None
    pace: str | None = None
    """lockstep | realtime; None = the scenario's."""
    realtime_factor: float | None = None
    spawn: bool = True
    """Start the participants as child processes; False = wait for them to be started by hand."""
    listen: str | None = None
    """Endpoint to listen on (default: a free loopback port)."""
    zenoh: ZenohOptions = field(default_factory=ZenohOptions)
    method: str | None = None
    """Override planner.method."""
    fmu: str | None = None
    """Override vessel.fmu."""
    max_time_s: float | None = None
    dynamic_obstacles: str | None = None
    """Override planner.dynamic_obstacles (wait | predict)."""
    plant: str | None = None
    """Override run.plant (auto | in_process | process)."""


# ---------------------------------------------------------------------------------------------------------
class _Collector:
    """Receives the participants' recording segments and writes them into the run's parts folder."""

    def __init__(self, parts_dir: Path):
        self.parts_dir = parts_dir
        self.disk_full = False
        self.final: set[str] = set()
        self.cond = threading.Condition()
        self.forward = None
        """Called with each segment file written (the live view, ``messages.recording.LiveView.forward``)."""

    def on_segment(self, key: str, payload: bytes, attachment: bytes | None) -> None:
        meta = parse_segment_attachment(attachment)
        if meta is None:
            _log.error("rejected recording segment on %s: bad attachment", key)
            return
        role, seq, final = meta
        if len(payload) > MAX_SEGMENT_BYTES:
            _log.error("rejected recording segment %d of %s on %s: %d bytes, over the limit of %d bytes "
                       "(messages.codec.MAX_SEGMENT_BYTES)", seq, role, key, len(payload), MAX_SEGMENT_BYTES)
        elif payload and not self.disk_full:
            path = self.parts_dir / f"{role}-{seq:05d}.rrd"
            try:
                path.write_bytes(payload)
            except OSError as exc:
                if exc.errno not in DISK_FULL:
                    raise
                path.unlink(missing_ok=True)  # cut short
                self.disk_full = True  # the segments written stay; no more are kept
                _log.error("disk full: recording segment %d of %s not written (%s); no further segments are kept",
                           seq, role, self.parts_dir)
            else:
                if self.forward is not None:
                    self.forward(path)
        if final:
            with self.cond:
                self.final.add(role)
                self.cond.notify_all()

    def wait_final(self, roles, timeout_s: float) -> list[str]:
        deadline = time.monotonic() + timeout_s
        with self.cond:
            while not set(roles) <= self.final and time.monotonic() < deadline:
                self.cond.wait(0.05)
            return sorted(set(roles) - self.final)


class _Ignored:
    """Commands the orchestrator ignores (incomplete, unknown roles, non-finite, for another step), by reason:
    the first IGNORED_LOG_FIRST of a reason are logged in full, then one line every IGNORED_LOG_EVERY with the
    count; ``final`` logs the counts at the end of the run. The first of each reason is also a run event
    (``bad_message``), whose ``data.count`` ``final`` brings up to date for the summary."""

    def __init__(self):
        self.counts: dict[str, int] = {}
        self.events: dict[str, dict] = {}
        """Reason -> its recorded event (a dict of the run's ``events``)."""

    def note(self, reason: str, detail: str) -> bool:
        """Count and log one ignored command; True for the first of its reason."""
        n = self.counts[reason] = self.counts.get(reason, 0) + 1
        if n <= IGNORED_LOG_FIRST:
            _log.warning("ignored a command (%s): %s%s", reason, detail,
                         f"; further ones are counted (a line every {IGNORED_LOG_EVERY})" if n == IGNORED_LOG_FIRST
                         else "")
        elif n % IGNORED_LOG_EVERY == 0:
            _log.warning("ignored %d commands (%s) so far; the latest: %s", n, reason, detail)
        return n == 1

    def final(self) -> None:
        if not self.counts:
            return
        _log.warning("ignored commands during the run: %s",
                     ", ".join(f"{n} {reason}" for reason, n in sorted(self.counts.items())))
        for reason, ev in self.events.items():
            ev.setdefault("data", {})["count"] = self.counts[reason]


class _Tail:
    """A per-step list indexed by step, of which only the steps from ``base`` on are kept: ``len`` is the number
    of steps appended, an index or slice below ``base`` raises IndexError."""

    __slots__ = ("base", "items")

    def __init__(self):
        self.base = 0
        self.items: list = []

    def __len__(self) -> int:
        return self.base + len(self.items)

    def append(self, value) -> None:
        self.items.append(value)

    def __getitem__(self, i):
        if isinstance(i, slice):
            lo, hi, step = i.indices(len(self))
            if step != 1 or (lo < self.base and lo < hi):
                raise IndexError(f"steps {lo}..{hi} of a tail kept from step {self.base}")
            return self.items[lo - self.base:hi - self.base] if lo < hi else []
        if i < 0:
            i += len(self)
        if not self.base <= i < len(self):
            raise IndexError(f"step {i} of a tail kept from step {self.base} to {len(self) - 1}")
        return self.items[i - self.base]

    def drop_before(self, step: int) -> None:
        n = min(step - self.base, len(self.items))
        if n > 0:
            del self.items[:n]
            self.base += n


class _Series:
    """The per-step series of a run, by step, as far as they are still needed: the samples not yet flushed to the
    recording, counted into the summary (``_Run.account``) or journaled, and KEPT_STEPS behind the newest (each
    a ``_Tail``; ``_Run.flush_series`` drops the rest). Sent to Rerun in columns."""

    def __init__(self):
        self.t = _Tail()
        self.eta = _Tail()
        self.nu = _Tail()
        self.u = _Tail()
        """Command applied from each sample to the next."""
        self.plant = _Tail()
        """Per sample: the values of ``_Run.plant_channels`` (a system's component outputs)."""
        self.sent = 0
        self.sent_u = 0
        self.counted = 0
        """The first ``counted`` samples are in the summary's running figures."""

    def add(self, t, eta, nu):
        self.t.append(t)
        self.eta.append(tuple(eta))
        self.nu.append(tuple(nu))

    def drop_before(self, step: int) -> None:
        for tail in (self.t, self.eta, self.nu, self.u, self.plant):
            tail.drop_before(step)


RECORDED = ".orchestrator-recorded"
"""In parts/: how many samples the orchestrator's recording segments hold."""
POSTMORTEM = "postmortem.json"
"""Written by the plant guard before it kills a hung orchestrator; read by the launcher."""


class DiskFull(CoSimError):
    """The run directory's disk is full: the run ends there (exit 3), with what was written kept."""

    exit_reason = "disk_full"


def disk_full_message(name: str, out_dir: Path, what: str = "") -> str:
    return (f"disk full while writing {name} in {out_dir}{what}: the run's journal events.jsonl/trajectory.csv hold "
            "what was written, the recording's segments are in parts/")


class _Journal:
    """The trajectory and the events written as the run goes (one flushed line each), so that the launcher can
    write the summary of a run whose orchestrator died (a segfault in an in-process FMU). At the end of the run
    ``finish`` adds the samples not journaled yet (the last one, without a command): trajectory.csv is never
    written again from memory.

    A full disk (ENOSPC, EDQUOT) while journaling raises ``DiskFull``, which ends the run: the journal keeps
    its complete lines (a cut-off last line is cut, a file with nothing in it removed) and writes nothing more.
    The journal also keeps RESERVE_BYTES aside (``.reserve``), released for the summary when the disk is full."""

    def __init__(self, out_dir: Path, command_names, keep: bool = False):
        self.traj_path = out_dir / "trajectory.csv"
        self.command_names = tuple(command_names)
        self.full: str | None = None
        """The file the disk filled up on (None: not full)."""
        self._traj = None
        self._events = None
        self.rows = 0
        """Rows of trajectory.csv written (complete lines)."""
        self._cut: int | None = None
        """A dead orchestrator's trajectory.csv is cut after this many bytes (its complete rows) by ``finish``."""
        self._reserve = out_dir / ".reserve"
        # keep: the launcher's post-mortem reads the journal of a dead orchestrator and writes no new one (it
        # uses the dead one's reserve)
        if not keep:
            self._events = open(out_dir / "events.jsonl", "w")
            self._make_reserve()

    def _make_reserve(self) -> None:
        try:
            fd = os.open(self._reserve, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
            try:
                os.posix_fallocate(fd, 0, RESERVE_BYTES)
            finally:
                os.close(fd)
        except OSError:  # already full: the run ends at its first journal line
            self._reserve.unlink(missing_ok=True)

    def release_reserve(self) -> None:
        self._reserve.unlink(missing_ok=True)

    def row(self, s: _Series, i: int) -> None:
        if self.full:
            return
        try:
            if self._traj is None:
                self._traj = open(self.traj_path, "w")
                self._traj.write(",".join(["t", "x", "y", "psi", "u", "v", "r", *self.command_names]) + "\n")
            self._traj.write(_csv_row(s, i))
            self._traj.flush()
        except OSError as exc:
            self._failed(exc, self.traj_path.name, f" at t = {s.t[i]:.1f} s")
        self.rows += 1

    def resume(self, rows: int, end: int) -> None:
        """The post-mortem: trajectory.csv holds ``rows`` complete rows in its first ``end`` bytes (what follows,
        a line cut short, ``finish`` cuts)."""
        self.rows, self._cut = rows, end

    def finish(self, s: _Series) -> None:
        """End trajectory.csv: the samples from ``rows`` on (their command, where not known, empty), flushed to
        disk. A file never started gets its header; on a full disk the complete lines stay (``DiskFull``)."""
        if self.full:
            return
        try:
            if self._traj is None:
                if self.rows and self._cut is not None:
                    os.truncate(self.traj_path, self._cut)
                self._traj = open(self.traj_path, "a" if self.rows else "w")
                if not self.rows:
                    self._traj.write(",".join(["t", "x", "y", "psi", "u", "v", "r", *self.command_names]) + "\n")
            for i in range(self.rows, len(s.t)):
                self._traj.write(_csv_row(s, i, len(self.command_names)))
            self._traj.flush()
            os.fsync(self._traj.fileno())
        except OSError as exc:
            self._failed(exc, self.traj_path.name)
        self.rows = len(s.t)

    def recorded(self, steps: int) -> None:
        """The first ``steps`` samples are in the recording's segments (for the post-mortem)."""
        if self._events is not None and not self.full:
            try:
                (self.traj_path.parent / "parts" / RECORDED).write_text(str(steps))
            except OSError as exc:
                self._failed(exc, f"parts/{RECORDED}")

    def event(self, ev: dict) -> None:
        if self._events is not None and not self.full:
            try:
                self._events.write(json.dumps(ev) + "\n")
                self._events.flush()
            except OSError as exc:
                self._failed(exc, "events.jsonl")

    def note_full(self, name: str) -> None:
        """The disk is full (found here or elsewhere): write nothing more, keep the complete lines."""
        if self.full:
            return
        self.full = name
        for path, fh in ((self.traj_path, self._traj), (self.traj_path.parent / "events.jsonl", self._events)):
            if fh is None:
                continue
            try:
                fh.close()  # a failed flush keeps its bytes: closing tries once more, then closes the file
            except OSError:
                pass
            _keep_complete_lines(path)
        self._traj = self._events = None

    def _failed(self, exc: OSError, name: str, where: str = "") -> None:
        if exc.errno not in DISK_FULL:
            raise exc
        self.note_full(name)
        raise DiskFull(disk_full_message(name, self.traj_path.parent, where)) from None

    def close(self) -> None:
        for fh in (self._traj, self._events):
            if fh is not None:
                try:
                    fh.close()
                except OSError as exc:
                    if exc.errno not in DISK_FULL:
                        raise
        self._traj = self._events = None


def _keep_complete_lines(path: Path) -> None:
    """Cut a journal file after its last complete line; remove it if that leaves nothing."""
    try:
        with open(path, "rb+") as fh:
            data = fh.read()
            end = data.rfind(b"\n") + 1
            if end < len(data):
                fh.truncate(end)
        if end == 0:
            path.unlink()
    except OSError:
        pass


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically: a temporary file in the same folder, flushed and fsynced, then
    renamed over ``path``. On failure (a full disk) the temporary file is removed and ``path`` is as it was:
    never a cut-off or empty file."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "w") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    try:  # the rename itself, on disk
        fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError:
        pass


def fmu_folder() -> Path:
    """A private folder to unpack this process's FMU into (removed at the end of the run; a killed
    orchestrator's is removed by the launcher, which knows its pid)."""
    return Path(tempfile.mkdtemp(prefix=f"berth-fmu-{os.getpid()}-"))


class _PlantGuard:
    """Watchdog of an in-process plant: if one FMI call does not return within ``timeout_s`` (a hang in
    doStep), write the post-mortem marker and kill this process; the launcher then ends the run like a lost
    plant participant. Armed only under the launcher (SUPERVISED_ENV), which writes the summary."""

    def __init__(self, out_dir: Path, timeout_s: float):
        self.out_dir, self.timeout_s = out_dir, timeout_s
        self._since: float | None = None
        self._step = 0
        threading.Thread(target=self._watch, name="plant-guard", daemon=True).start()

    def enter(self, step: int) -> None:
        self._step = step
        self._since = time.monotonic()

    def leave(self) -> None:
        self._since = None

    def _watch(self) -> None:
        while True:
            time.sleep(0.1)
            since = self._since
            if since is not None and time.monotonic() - since > self.timeout_s:
                marker = {"kind": "plant_lost", "step": self._step,
                          "message": f"the in-process plant FMU did not return within {self.timeout_s:g} s "
                                     f"(run.step_timeout_s) at step {self._step}: is it hanging in doStep? "
                                     "(--plant process runs it behind the participant watchdog)"}
                (self.out_dir / POSTMORTEM).write_text(json.dumps(marker))
                _log.error("%s", marker["message"])
                logging.shutdown()
                os.kill(os.getpid(), signal.SIGKILL)


class _RunLogHandler(logging.FileHandler):
    """run.log; a full disk drops lines (the console still has them) instead of printing a traceback each."""

    def handleError(self, record: logging.LogRecord) -> None:
        import sys

        exc = sys.exc_info()[1]
        if isinstance(exc, OSError) and exc.errno in DISK_FULL:
            return
        super().handleError(record)


def _setup_logging(out_dir: Path) -> logging.Handler:
    fh = _RunLogHandler(out_dir / "run.log")
    fh.setFormatter(logging.Formatter("%(asctime)s orchestrator %(levelname)s %(name)s: %(message)s"))
    root = logging.getLogger()
    root.addHandler(fh)
    if not any(isinstance(h, logging.StreamHandler) and not isinstance(h, logging.FileHandler) for h in root.handlers):
        sh = logging.StreamHandler()
        sh.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
        root.addHandler(sh)
    root.setLevel(logging.INFO)
    return fh


class _Mail(queue.Queue):
    """The run's inbox of events and losses (``("event", ev)``, ``("lost", role, reason)``): every put wakes the
    lockstep wait, which blocks on the command inbox (``messages.bus.Inbox``), so that a loss ends the wait at once."""

    def __init__(self) -> None:
        super().__init__()
        self.wake: Callable[[], None] = lambda: None

    def put(self, item, block: bool = True, timeout: float | None = None) -> None:
        super().put(item, block, timeout)
        self.wake()


class _Run:
    def __init__(self, sc: Scenario, opts: RunOptions, run_id: str, out_dir: Path, postmortem: bool = False):
        self.sc, self.opts, self.run_id, self.out = sc, opts, run_id, out_dir
        self.pace = opts.pace or sc.run.pace
        self.factor = opts.realtime_factor or sc.run.realtime_factor
        self.params = load_vessel(sc.vessel.model)
        self.h = sc.run.step_s
        self.inbox = _Mail()
        """Events and losses; commands come on ``commands`` (from ``setup_bus``)."""
        self.commands: Inbox | None = None
        """The controller's commands, read on the loop's thread (``messages.bus.Inbox``)."""
        self.events: list[dict] = []
        self.series = _Series()
        self.overheads = array("d")
        """Per step: the orchestrator's own wall time (s), for the summary's exact percentiles (8 bytes a step)."""
        self.clearance = MinClearance(self.params.hull, Polygon(sc.harbor.polygon), sc.obstacles)
        """The least clearance of the samples counted so far (``account``)."""
        self.observer = ErrorStats(("u", "v", "r"))
        """The observer's velocity error of the estimates paired so far (``account``)."""
        self.late_estimates = 0
        """Estimates that came after their step's velocity was dropped (not in the observer's figures)."""
        self.k = 0
        self.exit_reason = "running"
        self.failure: str | None = None
        self.reached_at: float | None = None
        self.parts = out_dir / "parts"
        self.parts.mkdir(parents=True, exist_ok=True)
        role = "postmortem" if postmortem else "orchestrator"
        self.recorder = Recorder(run_id, role, file_sink(self.parts, role))
        self.commands = command_roles(self.params.commands, sc.vessel.inputs)
        """The plant's input roles, in order (as every plant of this scenario resolves them)."""
        self.journal = _Journal(out_dir, self.commands, keep=postmortem)
        self.guard: _PlantGuard | None = None
        self.plant: FmuPlant | None = None
        self.bus: Bus | None = None
        self.supervisor: Supervisor | None = None
        self.collector = _Collector(self.parts)
        self.plan_stats: list[dict] = []
        self.estimates: dict[int, tuple[float, float, float]] = {}
        """Step -> the controller's velocity estimate (pose-only plants), until ``account`` pairs it."""
        self.nu_source = "plant"
        self._prev_eta: tuple | None = None
        self.planner_summary: dict = {}
        self.started_wall = time.monotonic()
        self.sim_wall = 0.0
        self.track_from = 0
        self.ignored = _Ignored()
        self._inputs: frozenset[str] | None = None
        """The plant's input roles as a set (once the plant is open)."""
        self.fmu_dir: Path | None = None
        """The private folder the in-process FMU is unpacked into."""
        self.failed_role: str | None = None
        """The participant that was lost or stalled: the end of the run does not wait for it."""
        self.schedule = EventSchedule(sc.events, self.h)
        """The scenario's events by step (``plant.events``)."""
        self.plant_channels: list[tuple[str, str, int]] | None = None
        """What is recorded under plant/<component>/<variable>: (entity, PlantOutputs field, index or name), the
        field eta | nu (index) or feedback | extras (name); set from the first sample."""
        self.command_entities: list[str] = []
        """plant/<component>/<input> of each command role, for a system (the command as the component gets it)."""
        self.progress = None
        """The terminal's progress line (``orchestrator.progress``), or None."""
        self.live = None
        """The live view (``messages.recording.LiveView``), or None."""

    # -- events -----------------------------------------------------------------------------------
    def event(self, kind: str, message: str = "", source: str = "orchestrator", publish: bool = True, **data):
        t = self.k * self.h
        ev = Event(step=self.k, t=t, kind=kind, source=source, message=message, data=data)
        self._record_event(ev)
        if publish and self.bus is not None:
            try:
                self.bus.publish(self.bus.keys.event, ev)
            except Exception:
                _log.exception("could not publish event %s", kind)
        log = (_log.warning if kind in ("participant_lost", "participant_stalled", "plant_error", "plant_lost", "collision")
               else _log.info)
        log("event %s at t=%.1f s: %s", kind, t, message)

    def _record_event(self, ev: Event) -> None:
        self.events.append({"step": ev.step, "t": ev.t, "kind": ev.kind, "source": ev.source,
                            "message": ev.message, **({"data": ev.data} if ev.data else {})})
        self.journal.event(self.events[-1])
        self.recorder.set_time(ev.t)
        self.recorder.log(ENTITY.events, rr.TextLog(f"[{ev.source}] {ev.kind}: {ev.message}",
                                                    level=event_level(ev.kind)))
        i = ev.data.get("obstacle") if ev.kind == "detection" else None
        if isinstance(i, int) and 0 <= i < len(self.sc.obstacles) and self.sc.obstacles[i].kind == "hidden":
            self.recorder.log(f"{ENTITY.obstacles}/hidden/{i}", rr.LineStrips2D(
                [_closed(self.sc.obstacles[i].polygon)], colors=[COLORS["seen"]], radii=[0.15],
                labels=[f"{self.sc.obstacles[i].name or i} (seen)"]))

    # -- setup ------------------------------------------------------------------------------------
    def setup_plant(self) -> None:
        """In process: load the plant, resolve its interface, initialise it at the start and check it starts
        there (``plant.setup.open_plant``; every problem a PlantConfigError naming the scenario, exit 2). Out of
        process: the same check on the model description where the FMU is readable here, so a bad map still
        exits 2 before anything starts; the plant participant opens it."""
        sc = self.sc
        path = plant_path(sc, self.opts.fmu)
        if sc.plant_in_process:
            self.fmu_dir = fmu_folder()  # private: two runs sharing an unpack folder crash each other
            self.plant = open_plant(sc, path, self.fmu_dir)
            itf = self.plant.interface
            _log.info("plant %s (in process): %s", path, json.dumps(itf.describe()))
        else:
            itf = check_interface(sc, path) if path.is_file() else None
            self.plant = RemotePlant(sc, path, itf)
            _log.info("plant %s: in its own process (berth plant)", path)
        if isinstance(self.plant, SystemPlant):
            _log.info("system %s: %s", path, json.dumps(self.plant.describe()))
        if sc.vessel.outputs == "eta" and (itf is None or not itf.has_velocity):
            self.nu_source = "finite_difference"
        if sc.plant_in_process and os.environ.get(SUPERVISED_ENV) == "1":
            self.guard = _PlantGuard(self.out, sc.run.step_timeout_s)

    def setup_bus(self) -> str:
        listen = self.opts.listen or free_tcp_endpoint()
        zopts = replace(self.opts.zenoh, listen=tuple(self.opts.zenoh.listen) + (listen,))
        secret = RunSecret.from_environment(self.opts.zenoh.secret_file)
        self.bus = Bus.open(zopts, self.run_id, logging.getLogger("berth.bus"), role="orchestrator", secret=secret)
        info = RunInfo(step=0, t=0.0, run=self.run_id, pace=self.pace, scenario=scenario_to_dict(self.sc),
                       scenario_path=str(self.sc.source))
        self.bus.serve(self.bus.keys.scenario, lambda: info)
        self.commands = self.bus.inbox(self.bus.keys.command, ThrusterCommand)
        self.inbox.wake = self.commands.wake
        self.bus.subscribe(self.bus.keys.event, Event, self._on_event)
        self.bus.subscribe(self.bus.keys.plan, Plan, self._on_plan)
        if isinstance(self.plant, RemotePlant):
            self.plant.attach(self.bus)
        if self.sc.estimates_velocity:
            self.bus.subscribe(self.bus.keys.estimate, VesselState, self._on_estimate)
        self.bus.subscribe_raw(self.bus.keys.rrd("*"), self.collector.on_segment)
        self.bus.declare_alive("orchestrator")
        return listen

    def _on_event(self, ev: Event) -> None:
        if ev.source != "orchestrator":
            if ev.kind == "info" and "planner_summary" in ev.data:
                self.planner_summary = dict(ev.data["planner_summary"])
                return
            self.inbox.put(("event", ev))

    def _on_estimate(self, est: VesselState) -> None:
        if est.nu is not None:
            self.estimates[est.step] = est.nu

    def _on_plan(self, plan: Plan) -> None:
        self.plan_stats.append({"step": plan.step, "plan_id": plan.plan_id, "status": plan.status, **plan.stats})

    def log_static(self) -> None:
        """The blueprint, the north-up map frame, the harbor, the dock and the obstacles by kind: known ones static;
        hidden ones at t = 0 in the unseen style (grey, thin), drawn again in the seen style when the sensor's
        ``detection`` event comes (``_record_event``); moving ones at every step (``flush_series``)."""
        rec, sc = self.recorder, self.sc
        rec.rec.send_blueprint(default_blueprint(self.components(), tuple(self.params.commands)))
        log_map_frame(rec)
        rec.log(ENTITY.harbor, rr.LineStrips2D([_closed(sc.harbor.polygon)], colors=[COLORS["harbor"]]), static=True)
        for i, ob in enumerate(sc.obstacles):
            label = [ob.name or str(i)]
            if ob.kind == "known":
                rec.log(f"{ENTITY.obstacles}/known/{i}", rr.LineStrips2D(
                    [_closed(ob.polygon)], colors=[COLORS["known"]], labels=label), static=True)
            elif ob.kind == "hidden":
                rec.set_time(0.0)
                rec.log(f"{ENTITY.obstacles}/hidden/{i}", rr.LineStrips2D(
                    [_closed(ob.polygon)], colors=[COLORS["hidden"]], radii=[0.05], labels=[f"{label[0]} (hidden)"]))
        dock = hull_vertices(np.array([sc.dock.pose]), self.params.hull)[0]
        rec.log(ENTITY.dock, rr.LineStrips2D([_closed(dock)], colors=[COLORS["dock"]], labels=["dock"]), static=True)

    def components(self) -> tuple[str, ...]:
        """The components of a system plant (from its interface: component.variable names), else ()."""
        if self.plant is None or self.plant.interface is None or not is_system_file(self.plant.path):
            return ()
        names = [p.variable.split(".", 1)[0] for p in self.plant.interface.ports.values()]
        names += [n.split(".", 1)[0] for n in self.plant.interface.extra_outputs]
        return tuple(dict.fromkeys(names))

    def _plant_channels(self, out) -> list[tuple[str, str, int]]:
        """A system's component outputs to record: the roles' outputs (SI) under their component variable and
        every extra output; nothing for a single FMU but its extras."""
        itf = self.plant.interface
        system = bool(self.components())
        chans: list[tuple[str, str, int]] = []
        if system:
            for j, role in enumerate(POSE_ROLES):
                chans.append((f"{ENTITY.plant}/{itf.ports[role].variable.replace('.', '/')}", "eta", j))
            if out.nu is not None and all(r in itf.ports for r in VELOCITY_ROLES):
                for j, role in enumerate(VELOCITY_ROLES):
                    chans.append((f"{ENTITY.plant}/{itf.ports[role].variable.replace('.', '/')}", "nu", j))
            for role in out.feedback:
                chans.append((f"{ENTITY.plant}/{itf.ports[role].variable.replace('.', '/')}", "feedback", role))
            self.command_entities = [f"{ENTITY.plant}/{itf.ports[r].variable.replace('.', '/')}"
                                     for r in itf.commands]
        for name in out.extras:
            chans.append((f"{ENTITY.plant}/{name.replace('.', '/')}", "extras", name))
        return chans

    def _plant_row(self, out) -> list[float]:
        """One sample of ``plant_channels``: (entity, PlantOutputs field, index or name)."""
        return [getattr(out, src)[key] if src in ("eta", "nu") else getattr(out, src).get(key, math.nan)
                for _, src, key in self.plant_channels]

    def apply_events(self) -> None:
        """The scenario's events due at this step, applied before the plant steps from it and recorded."""
        for ev in self.schedule.due(self.k):
            if isinstance(self.plant, RemotePlant):
                done = f"{ev.target} {ev.action} {ev.value:g} (by the plant participant)"
            else:
                done = self.plant.apply_event(ev.target, ev.action, ev.value)
            what = f"{ev.note}: " if ev.note else ""
            self.event("scenario_event", f"{what}{done}", target=ev.target, action=ev.action, value=ev.value,
                       requested_t=ev.t, **({"note": ev.note} if ev.note else {}))

    # -- per step ---------------------------------------------------------------------------------
    def read_state(self) -> tuple[VesselState, tuple[float, float, float]]:
        """State k as the participants get it, and the plant's true velocity for the record and the referee
        (for a pose-only plant that does not expose one: backward differences of its pose)."""
        out = self.plant.outputs()
        if self.plant_channels is None:
            self.plant_channels = self._plant_channels(out)
        if self.plant_channels:
            self.series.plant.append(self._plant_row(out))
        extras = {**out.extras, **out.feedback} if out.feedback else out.extras
        measured = out.nu if self.sc.vessel.outputs == "eta_nu" else None
        truth = out.nu
        if truth is None:
            truth = tuple(self.sc.start.velocity) if self._prev_eta is None else body_velocity(self._prev_eta, out.eta, self.h)
        self._prev_eta = out.eta
        return VesselState(step=self.k, t=self.k * self.h, eta=out.eta, nu=measured, extras=extras), truth

    def record_state(self, st: VesselState, nu) -> None:
        self.series.add(st.t, st.eta, nu)
        self.maybe_flush()

    def record_sample(self, st: VesselState, nu) -> None:
        """``record_state`` without the flush: the loop flushes after publishing the state (``maybe_flush``)."""
        self.series.add(st.t, st.eta, nu)

    def maybe_flush(self) -> None:
        """``flush_series`` once ``flush_every_s`` of sim time has gathered, or a wall second with a live view
        (``Recorder.wall_due``). The loop calls it right after publishing a state, so that its ~10 ms (every 100
        steps, measured on station keeping) overlap the controller's answer instead of delaying the state."""
        if self.series.t[-1] - self.series.t[self.series.sent] >= self.recorder.flush_every_s \
                or self.recorder.wall_due():
            self.flush_series()

    def flush_series(self) -> None:
        s = self.series
        lo, hi = s.sent, len(s.t)
        if hi <= lo:
            return
        t = np.asarray(s.t[lo:hi])
        eta = np.asarray(s.eta[lo:hi])
        nu = np.asarray(s.nu[lo:hi])
        tc = [self.recorder.time_column(t)]
        hulls = hull_vertices(eta, self.params.hull)
        hulls = np.concatenate([hulls, hulls[:, :1]], axis=1)
        self.recorder.send_columns(ENTITY.hull, tc, rr.LineStrips2D.columns(strips=list(hulls),
                                                                          colors=[COLORS["hull"]] * len(hulls)))
        every = max(int(round(SNAPSHOT_EVERY_S / self.h)), 1)
        for k in range(-(-lo // every) * every, hi, every):  # the hull every SNAPSHOT_EVERY_S, kept on the map
            self.recorder.set_time(t[k - lo])
            self.recorder.log(f"{ENTITY.snapshots}/{int(round(t[k - lo])):06d}", rr.LineStrips2D(
                [hulls[k - lo]], colors=[COLORS["snapshot"]], labels=[f"{t[k - lo]:.0f} s"]))
        for j, name in enumerate(("x", "y")):
            self.recorder.send_columns(f"{ENTITY.eta}/{name}", tc, rr.Scalars.columns(scalars=eta[:, j]))
        self.recorder.send_columns(f"{ENTITY.eta}/psi_deg", tc, rr.Scalars.columns(scalars=np.degrees(eta[:, 2])))
        for j, name in enumerate(("u", "v", "r_deg_s")):
            self.recorder.send_columns(f"{ENTITY.nu}/{name}", tc,
                                       rr.Scalars.columns(scalars=np.degrees(nu[:, j]) if j == 2 else nu[:, j]))
        dx = eta[:, 0] - self.sc.dock.pose[0]
        dy = eta[:, 1] - self.sc.dock.pose[1]
        dpsi = np.degrees(np.abs((eta[:, 2] - self.sc.dock.pose[2] + np.pi) % (2 * np.pi) - np.pi))
        self.recorder.send_columns(f"{ENTITY.error}/position_m", tc, rr.Scalars.columns(scalars=np.hypot(dx, dy)))
        self.recorder.send_columns(f"{ENTITY.error}/heading_deg", tc, rr.Scalars.columns(scalars=dpsi))
        est = [(k, self.estimates[k]) for k in range(lo, hi) if k in self.estimates]
        if est:
            te = self.recorder.time_column(np.array([k * self.h for k, _ in est]))
            err = np.array([e for _, e in est]) - nu[[k - lo for k, _ in est]]
            err[:, 2] = np.degrees(err[:, 2])
            for j, name in enumerate(("u", "v", "r_deg_s")):
                self.recorder.send_columns(f"{ENTITY.nu_error}/{name}", [te], rr.Scalars.columns(scalars=err[:, j]))
        if self.plant_channels and len(s.plant) >= hi:
            values = np.asarray(s.plant[lo:hi], dtype=float)
            for j, (entity, _, _) in enumerate(self.plant_channels):
                self.recorder.send_columns(entity, tc, rr.Scalars.columns(scalars=values[:, j]))
        hu = min(hi, len(s.u))
        if self.command_entities and hu > s.sent_u:  # u[k] is known once step k is taken: its own counter
            u = np.asarray(s.u[s.sent_u:hu], dtype=float)
            tu = [self.recorder.time_column(np.asarray(s.t[s.sent_u:hu]))]
            for j, entity in enumerate(self.command_entities):
                self.recorder.send_columns(entity, tu, rr.Scalars.columns(scalars=u[:, j]))
            s.sent_u = hu
        for i, ob in enumerate(self.sc.obstacles):
            if ob.kind == "moving":  # ground truth, at every step
                strips = [_closed(obstacle_polygon_at(ob, ti)) for ti in t]
                self.recorder.send_columns(f"{ENTITY.obstacles}/moving/{i}", tc, rr.LineStrips2D.columns(
                    strips=strips, colors=[COLORS["moving"]] * len(strips)))
                if lo == 0:
                    self.recorder.log(f"{ENTITY.obstacles}/moving/{i}", rr.LineStrips2D.from_fields(
                        labels=[ob.name or str(i)]), static=True)
        start = max(lo - 1, 0)
        track = np.asarray(s.eta[start:hi])[:, :2]
        self.recorder.set_time(t[-1])
        self.recorder.log(f"{ENTITY.track}/{lo:07d}", rr.LineStrips2D([track], colors=[COLORS["track"]]))
        s.sent = hi
        self.recorder.flush(t[-1])
        self.journal.recorded(hi)
        self.account()
        self._drop(lo)

    def account(self) -> None:
        """Count the samples from ``series.counted`` on into the summary's running figures (least clearance) and
        pair the estimates that have their step's velocity (the observer's error). Idempotent; the summary's
        figures are those of the whole trajectory."""
        s = self.series
        lo, hi = s.counted, len(s.t)
        if hi > lo:
            self.clearance.update(np.asarray(s.t[lo:hi]), np.asarray(s.eta[lo:hi]))
            s.counted = hi
        if self.estimates:
            nu, n = s.nu, len(s.nu)
            pairs = []
            for k in sorted(k for k in list(self.estimates) if k < n):
                est = self.estimates.pop(k)
                if k >= nu.base:
                    pairs.append((est, nu[k]))
                else:
                    self.late_estimates += 1
            if pairs:
                self.observer.update(np.array([e for e, _ in pairs]) - np.array([v for _, v in pairs]))

    def _drop(self, lo: int) -> None:
        """Drop the samples no longer needed after the flush of samples ``lo`` on: kept are the chunk flushed
        (estimates of its steps may still come) and the sample before it (the track starts there), at least
        KEPT_STEPS, and whatever is not yet counted, journaled or recorded."""
        s = self.series
        keep = min(lo - 1, len(s.t) - KEPT_STEPS, s.counted, self.journal.rows)
        if self.command_entities:  # the commands not yet recorded
            keep = min(keep, s.sent_u)
        s.drop_before(max(keep, 0))

    def replay(self, path: Path, recorded: int) -> None:
        """The post-mortem's pass over a dead orchestrator's trajectory.csv, row by row: every complete row into the
        series and the summary's figures, the rows past the ``recorded`` ones its segments hold into the recording,
        a chunk every ``flush_every_s`` of sim time, as the run would have; the journal goes on after the last
        complete row."""
        s = self.series
        for row, end in _rows(path):
            if any(v is None for v in row[:7]):
                break
            s.add(row[0], row[1:4], row[4:7])
            if all(v is not None for v in row[7:]):
                s.u.append(row[7:])
            n = len(s.t)
            self.journal.resume(n, end)
            if n <= recorded:  # in the segments already: counted into the summary only
                s.sent = n
                if n - s.counted >= REPLAY_CHUNK:
                    self.account()
                    self._drop(n)
            elif row[0] - s.t[s.sent] >= self.recorder.flush_every_s:
                self.flush_series()

    def wait_command(self, st: VesselState) -> ThrusterCommand:
        """Lockstep: block until a valid command for ``st.step`` arrives; re-send the state every RESEND_S while
        waiting. Wall-clock deadlines: other messages (events, ignored commands) delay neither the re-send nor
        the stall."""
        start = time.monotonic()
        resend, deadline = start + RESEND_S, start + self.sc.run.step_timeout_s
        while True:
            now = time.monotonic()
            if now >= resend:
                self.supervisor.check_processes()
                if now >= deadline:
                    waiting_plan = "planner" in self.sc.roles and st.step % self.sc.steps_per_plan == 0
                    raise ParticipantStalled(
                        "planner" if waiting_plan else "controller",
                        f"controller sent no command for step {st.step} within {self.sc.run.step_timeout_s:.0f} s "
                        "(run.step_timeout_s)"
                        + ("; it waits for the planner's plan of this step: is a solve hanging?" if waiting_plan else ""))
                self.bus.publish(self.bus.keys.state, st)
                resend = now + RESEND_S
                continue
            cmd = self._take_mail(awaited=st.step)
            if cmd is not None:
                return cmd
            try:  # on this thread, straight from Zenoh; a loss or an event in the mail wakes it
                cmd = self.commands.get(timeout=resend - now)
            except queue.Empty:
                continue
            cmd = self._accept(cmd, st.step)
            if cmd is not None:
                return cmd

    def _take_mail(self, awaited: int | None = None) -> ThrusterCommand | None:
        """Handle what is in the mail now (events recorded, losses raised); a command there (put by a test or a
        tool, not by the bus) is returned as ``_handle`` returns it."""
        while True:
            try:
                item = self.inbox.get_nowait()
            except queue.Empty:
                return None
            cmd = self._handle(item, awaited)
            if cmd is not None:
                return cmd

    def _handle(self, item, awaited: int | None = None) -> ThrusterCommand | None:
        """One inbox item: an event is recorded, a loss raised, a command returned if it is one to apply now
        (``_accept``; ``awaited``: the step a lockstep wait is for, or in realtime the present step)."""
        kind = item[0]
        if kind == "command":
            return self._accept(item[1], awaited)
        if kind == "lost":
            _, role, reason = item
            if role == "plant":
                raise PlantLost(role, f"the plant participant was lost: {reason}")
            raise ParticipantLost(role, f"participant {role!r} lost: {reason}")
        if kind == "event":
            ev: Event = item[1]
            self._record_event(ev)
        return None

    def _accept(self, cmd: ThrusterCommand, awaited: int | None) -> ThrusterCommand | None:
        """``cmd`` if it is to be applied: every input role of the plant and no other, finite values, and the
        awaited step (lockstep) or not a future one (realtime). Anything else is ignored, never fatal: logged
        with a rate limit and recorded once per reason (``_Ignored``). A repeat of a command already applied
        (the controller answers a re-sent state again) is expected and ignored silently."""
        if self._inputs is None:
            self._inputs = frozenset(self.plant.interface.commands)
        values = cmd.values
        if values.keys() != self._inputs:
            names = self.plant.interface.commands
            missing = [n for n in names if n not in values]
            if missing:
                return self._ignore("incomplete", f"the command for step {cmd.step} lacks {', '.join(missing)}")
            return self._ignore("unknown_roles", f"the command for step {cmd.step} has unknown role(s) "
                                f"{', '.join(sorted(set(values) - self._inputs))} (the plant's inputs: "
                                f"{', '.join(names)})")
        if not all(map(math.isfinite, values.values())):
            bad = sorted(n for n, v in values.items() if not math.isfinite(v))
            return self._ignore("non_finite", f"the command for step {cmd.step} is not finite in {', '.join(bad)}")
        realtime = self.pace != "lockstep"
        if awaited is not None and (cmd.step <= awaited if realtime else cmd.step == awaited):
            return cmd
        u = self.series.u
        applied = 0 <= cmd.step < len(u)
        kept = applied and cmd.step >= u.base
        if kept and u[cmd.step] == self.command_vector(cmd):
            return None  # a repeat of what was applied at that step
        if awaited is None:
            want = f"no command is awaited at step {self.k} (between control instants)"
        elif realtime:
            want = f"the run is at step {awaited}"
        else:
            want = f"the awaited step is {awaited}"
        if kept:
            want += f"; step {cmd.step} was applied with other values"
        elif applied:
            want += f"; step {cmd.step} was applied {len(u) - cmd.step} steps ago (too long ago to compare)"
        return self._ignore("wrong_step", f"a command for step {cmd.step}: {want}")

    def _ignore(self, reason: str, detail: str) -> None:
        if self.ignored.note(reason, detail):
            key = self.bus.keys.command if self.bus is not None else "command"
            self.event("bad_message", f"ignored a command on {key}: {detail} (the count is in run.log)",
                       publish=False, reason=reason, key=key)
            self.ignored.events[reason] = self.events[-1]
        return None

    def drain(self) -> ThrusterCommand | None:
        """Realtime: the newest command received (events recorded, losses raised, bad commands ignored)."""
        latest = None
        while True:
            try:
                item = self.inbox.get_nowait()
            except queue.Empty:
                break
            cmd = self._handle(item, awaited=self.k)
            if cmd is not None and (latest is None or cmd.step >= latest.step):
                latest = cmd
        while True:
            try:
                cmd = self._accept(self.commands.get_nowait(), self.k)
            except queue.Empty:
                return latest
            if cmd is not None and (latest is None or cmd.step >= latest.step):
                latest = cmd

    def command_vector(self, cmd: ThrusterCommand) -> list[float]:
        """The plant's inputs in order from an accepted command (``_accept`` checked it has every role)."""
        values = cmd.values
        return [float(values[n]) for n in self.plant.interface.commands]

    # -- the loop ---------------------------------------------------------------------------------
    def loop(self) -> None:
        sc, h = self.sc, self.h
        spc = sc.steps_per_control
        monitor = DockMonitor(sc.dock.pose, sc.dock.position_tolerance_m, math.radians(sc.dock.heading_tolerance_deg),
                              sc.dock.speed_tolerance, sc.dock.hold_s,
                              rest_arm_m=float(np.max(np.abs(self.params.hull[:, 0]))))
        contact = (ContactMonitor(self.params.hull, Polygon(sc.harbor.polygon), sc.obstacles)
                   if sc.run.stop_on_collision else None)
        zero = [0.0] * len(self.plant.interface.commands)
        u = zero
        latest: ThrusterCommand | None = None
        last_cmd_wall = time.monotonic()
        wall0 = time.monotonic()
        max_steps = self.max_steps()
        while True:
            t_step0 = time.perf_counter()
            if self.guard is not None:
                self.guard.enter(self.k)
            st, nu_true = self.read_state()
            if self.guard is not None:
                self.guard.leave()
            t_fmu = time.perf_counter() - t_step0
            self.record_sample(st, nu_true)
            hit = contact.check(st.t, st.eta) if contact is not None else None
            if hit is not None:
                self.exit_reason = "collision"
                self.event("collision", f"the hull touched {describe_against(hit, sc.obstacles)} at t = {st.t:.1f} s "
                           f"(vessel at x {st.eta[0]:.1f} m, y {st.eta[1]:.1f} m, heading "
                           f"{math.degrees(st.eta[2]) % 360:.0f} deg)", against=hit, eta=list(st.eta))
                break
            if monitor.update(st.t, st.eta, nu_true):
                self.reached_at = monitor.since
                self.exit_reason = "reached" if sc.planner.method == "none" else "docked"
                self.event(self.exit_reason, f"within {sc.dock.position_tolerance_m} m and "
                           f"{sc.dock.heading_tolerance_deg} deg, at rest, for {sc.dock.hold_s} s",
                           reached_at_s=monitor.since)
                break
            if self.k >= max_steps:
                self.exit_reason = "time_limit"
                self.event("time_limit", f"not reached within {self.k * h:.1f} s")
                break
            if self.pace == "realtime":
                target = wall0 + st.t / self.factor
                delay = target - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            self.bus.publish(self.bus.keys.state, st)
            self.maybe_flush()
            if self.pace == "lockstep":
                if self.k % spc == 0:
                    u = self.command_vector(self.wait_command(st))
                else:
                    self.drain_events_only()
            else:
                cmd = self.drain()
                self.supervisor.check_processes()
                if cmd is not None and (latest is None or cmd.step > latest.step):
                    latest, last_cmd_wall = cmd, time.monotonic()
                    u = self.command_vector(cmd)
                elif time.monotonic() - last_cmd_wall > sc.run.step_timeout_s:
                    raise ParticipantStalled("controller", f"no command for {sc.run.step_timeout_s:.0f} s (realtime)")
            self.series.u.append(u)
            self.journal.row(self.series, self.k)
            if self.schedule:
                self.apply_events()
            t1 = time.perf_counter()
            if self.guard is not None:
                self.guard.enter(self.k)
            self.plant.set_inputs(u)
            self.plant.do_step(self.k * h, h)
            if self.guard is not None:
                self.guard.leave()
            t_fmu += time.perf_counter() - t1
            self.k += 1
            self.overheads.append(time.perf_counter() - t_step0 - t_fmu)
            if self.progress is not None:
                self.progress.update(self)
        self.sim_wall = time.monotonic() - wall0
        try:
            self.plant.set_inputs(zero)
        except PlantError:
            pass

    def max_steps(self) -> int:
        return self.sc.max_steps if self.opts.max_time_s is None else int(self.opts.max_time_s / self.h + 1e-9)

    def drain_events_only(self) -> None:
        """Lockstep between control instants: the mail, and any command (none is awaited: a repeat is dropped, any
        other ignored)."""
        while True:
            try:
                item = self.inbox.get_nowait()
            except queue.Empty:
                break
            self._handle(item)
        while True:
            try:
                self._accept(self.commands.get_nowait(), None)
            except queue.Empty:
                return

    # -- summary ----------------------------------------------------------------------------------
    def obstacle_block(self) -> dict:
        """Detections, replans and waits, from the run's events (issue 6)."""
        ev = self.events
        reasons: dict[str, int] = {}
        for e in ev:
            if e["kind"] == "replan":
                r = (e.get("data") or {}).get("reason", "other")
                reasons[r] = reasons.get(r, 0) + 1
        waits = [e for e in ev if e["kind"] == "wait"]
        resumes = [e for e in ev if e["kind"] == "resume"]
        wait_time = sum(float((e.get("data") or {}).get("waited_s", 0.0)) for e in resumes)
        if len(waits) > len(resumes):  # still waiting at the end
            wait_time += self.k * self.h - waits[-1]["t"]
        return {
            "detections": sum(1 for e in ev if e["kind"] == "detection"),
            "replans": {"count": sum(reasons.values()), "reasons": reasons},
            "waits": {"count": len(waits), "total_s": wait_time},
        }

    def planner_block(self) -> dict | None:
        if "planner" not in self.sc.roles:
            return None
        stats = sorted({s["plan_id"]: s for s in self.plan_stats}.values(), key=lambda s: s["plan_id"])
        solved = [s for s in stats if s.get("solver_status") not in ("hold", "no_path", "error")]
        times = [s["solve_time_s"] for s in solved if s.get("solve_time_s") is not None]
        iters = [s["iterations"] for s in solved if s.get("iterations") is not None]
        linear = sorted({s["linear_solver"] for s in solved if s.get("linear_solver")})
        return {
            "method": self.sc.planner.method,
            "solves": len(solved),
            "failures": sum(1 for s in solved if not s.get("solve_success")),
            "fallbacks": {k: sum(1 for s in stats if s.get("fallback") == k) for k in ("previous", "hold")},
            "no_path_plans": sum(1 for s in stats if s.get("solver_status") == "no_path"),
            "solve_time_s": percentiles(times),
            "iterations": {"median": float(np.median(iters)) if iters else None, "max": max(iters) if iters else None},
            "linear_solver": linear[0] if len(linear) == 1 else (linear or None),
            "solver": sorted({s["solver"] for s in solved if s.get("solver")}) or None,
            **self.planner_summary,
        }

    def observer_block(self) -> dict | None:
        """The observer's velocity error against the plant's velocity (pose-only plants)."""
        if not self.sc.estimates_velocity:
            return None
        self.account()
        if self.late_estimates:
            _log.warning("%d observer estimates came after their step's velocity was dropped: not in the observer's "
                         "figures", self.late_estimates)
        out: dict = {"estimates": self.observer.count, "truth": self.nu_source}
        if self.observer.count:
            out["nu_rms"] = self.observer.rms()
            out["nu_max_abs"] = self.observer.max_abs()
        return out

    def summary(self, wall_total: float) -> dict:
        sc = self.sc
        s = self.series
        self.account()
        eta = np.asarray(s.eta[-1:]) if s.eta else np.zeros((0, 3))  # the last sample
        nu = np.asarray(s.nu[-1:]) if s.nu else np.zeros((0, 3))
        if len(eta):
            min_clear, min_what, min_t = self.clearance.value, self.clearance.against, self.clearance.t
            pos_err = float(math.hypot(eta[-1, 0] - sc.dock.pose[0], eta[-1, 1] - sc.dock.pose[1]))
            head_err = float(abs(math.degrees((eta[-1, 2] - sc.dock.pose[2] + math.pi) % (2 * math.pi) - math.pi)))
        else:
            min_clear, min_what, min_t, pos_err, head_err = None, None, None, None, None
        sim_time = self.k * self.h
        participants = [{"role": "orchestrator", "pid": os.getpid(), "host": socket.gethostname()}]
        if self.supervisor is not None:
            for role, hd in self.supervisor.participants.items():
                participants.append({
                    "role": role,
                    "pid": hd.info.pid if hd.info else (hd.process.pid if hd.process else None),
                    "host": hd.info.host if hd.info else None,
                })
        reached = self.exit_reason in ("reached", "docked")
        collided = bool(min_clear is not None and min_clear < 0) or self.exit_reason == "collision"
        return {
            "success": reached and not collided,
            "scenario": sc.name,
            "scenario_file": str(sc.source),
            "run_id": self.run_id,
            "vessel": sc.vessel.model,
            "fmu": str(self.plant.path) if self.plant else None,
            "plant": {"path": str(self.plant.path), **(self.plant.interface.describe() if self.plant.interface else {}),
                      "velocity_source": self.nu_source,
                      **({"system": self.plant.describe()} if isinstance(self.plant, SystemPlant) else {})}
            if self.plant else None,
            "observer": self.observer_block(),
            "method": None if sc.planner.method == "none" else sc.planner.method,
            "control": sc.control.mode,
            "pace": self.pace if self.pace == "lockstep" else f"realtime:{self.factor:g}",
            "reached": reached,
            "docked": reached and sc.planner.method != "none",
            "time_to_target_s": self.reached_at if reached else None,
            "dock_time_s": self.reached_at if reached and sc.planner.method != "none" else None,
            "final_position_error_m": pos_err,
            "final_heading_error_deg": head_err,
            "final_speed_m_s": float(math.hypot(nu[-1, 0], nu[-1, 1])) if len(nu) else None,
            "min_clearance_m": min_clear,
            "min_clearance_against": min_what,
            "min_clearance_t_s": min_t,
            "collided": collided,
            "sim_time_s": sim_time,
            "wall_time_s": wall_total,
            "loop_wall_time_s": self.sim_wall,
            "real_time_factor": sim_time / self.sim_wall if self.sim_wall > 0 else None,
            "steps": self.k,
            "step_overhead_ms": {k: (v * 1e3 if v is not None else None)
                                 for k, v in percentiles(self.overheads).items()},
            "participants": participants,
            "planner": self.planner_block(),
            **self.obstacle_block(),
            "events": self.events,
            "exit_reason": self.exit_reason,
            "failure": self.failure,
            "host": {"python": platform.python_version(), "machine": platform.machine()},
        }


def _csv_row(s: _Series, i: int, n_commands: int = 0) -> str:
    u = s.u[i] if i < len(s.u) else [""] * n_commands
    return (",".join(repr(float(x)) for x in (s.t[i], *s.eta[i], *s.nu[i])) + ","
            + ",".join("" if v == "" else repr(float(v)) for v in u) + "\n")


def _rows(path: Path) -> Iterator[tuple[list[float | None], int]]:
    """Every complete row of a (possibly cut-off) trajectory.csv, one at a time, each with the byte offset of
    its end; an empty cell (the command of the last sample) is None."""
    with open(path, "rb") as fh:
        header = fh.readline()
        cols = len(header.rstrip(b"\n").split(b","))
        end = len(header)
        for line in fh:
            if not line.endswith(b"\n"):
                break
            cells = line.rstrip(b"\n").split(b",")
            if len(cells) != cols:
                break
            try:
                row = [float(c) if c else None for c in cells]
            except ValueError:
                break
            end += len(line)
            yield row, end


def trajectory_rows(path: Path) -> tuple[list[str], list[list[float | None]]]:
    """The header and every complete row of a (possibly cut-off) trajectory.csv; an empty cell (the command
    of the last sample) is None."""
    with open(path) as fh:
        header = fh.readline().rstrip("\n").split(",")
    return header, [row for row, _ in _rows(path)]


def _closed(pts) -> np.ndarray:
    a = np.asarray(pts, dtype=float)
    return np.vstack([a, a[:1]])


# ---------------------------------------------------------------------------------------------------------
def prepare(opts: RunOptions) -> tuple[Scenario, str, Path]:
    """The scenario with the command line's overrides, the run id and the run directory; raises ScenarioError
    or ValueError for bad input."""
    sc = opts.scenario if isinstance(opts.scenario, Scenario) else load_scenario(opts.scenario)
    overrides = {}
    if opts.method:
        overrides["planner"] = {"method": opts.method}
    if opts.dynamic_obstacles:
        overrides.setdefault("planner", {})["dynamic_obstacles"] = opts.dynamic_obstacles
    if opts.pace:
        overrides.setdefault("run", {})["pace"] = opts.pace
    if opts.plant:
        overrides.setdefault("run", {})["plant"] = opts.plant
    if opts.fmu:  # in the scenario, so a plant participant opens the same FMU (or system of FMUs)
        path = str(Path(opts.fmu).resolve())
        overrides["vessel"] = {"system": path, "fmu": ""} if is_system_file(path) else {"fmu": path, "system": ""}
    if overrides:
        sc = with_overrides(sc, **overrides)
    run_id = validate_run_id(opts.run_id or f"{sc.name[:40]}-{uuid.uuid4().hex[:8]}")
    return sc, run_id, Path(opts.out_dir or Path("runs") / run_id)


def _start_live_view(run: _Run) -> None:
    """``berth run --view``/``--view-connect``: every segment written into parts/ (the orchestrator's and the
    participants') also goes to the viewer, and segments come at least once a wall second."""
    run.live = live_view_from_env(run.run_id, default_blueprint(commands=tuple(run.params.commands)), _log,
                                  viewer_log=run.out / "viewer.log")
    if run.live is not None:
        run.recorder.flush_wall_s = run.recorder.flush_wall_s or 1.0
        run.recorder.sink = run.live.sink(run.recorder.sink, run.parts, run.recorder.role)
        run.collector.forward = run.live.forward


def _guard_sink(run: _Run) -> None:
    """The orchestrator's recording segments: a full disk while writing one ends the run (``DiskFull``, naming the
    segment; the segment cut short is removed)."""
    sink = run.recorder.sink

    def guarded(data: bytes, seq: int, final: bool) -> None:
        try:
            sink(data, seq, final)
        except OSError as exc:
            if exc.errno not in DISK_FULL:
                raise
            name = f"parts/{run.recorder.role}-{seq:05d}.rrd"  # messages.recording.file_sink's name
            (run.out / name).unlink(missing_ok=True)
            run.journal.note_full(name)
            raise DiskFull(disk_full_message(name, run.out, f" at t = {run.k * run.h:.1f} s")) from None

    run.recorder.sink = guarded


def other_orchestrator(run: _Run) -> str | None:
    """Another live orchestrator of this run's id on the network this one joined, as one line naming the run id
    and who answered, or None. Two orchestrators of one run id would take each other's participants (silent
    cross-talk), so the second refuses (exit 2) before it spawns anything.

    Each orchestrator serves ``info/orchestrator`` (pid, host) from here on; the check asks the other sessions
    (not this one) for it and for the ``scenario`` every orchestrator serves, for RUN_ID_QUERY_S (their
    declarations may still be on their way). Nobody connected and no endpoint to connect to: nobody to ask."""
    bus = run.bus
    me = ParticipantInfo(step=0, t=0.0, role="orchestrator", pid=os.getpid(), host=socket.gethostname())
    bus.serve(bus.keys.info("orchestrator"), lambda: me)
    info = bus.session.info
    zopts = run.opts.zenoh
    if not (info.peers_zid() or info.routers_zid() or zopts.connect or zopts.config_file):
        return None
    deadline = time.monotonic() + RUN_ID_QUERY_S
    while True:
        answers: dict[str, tuple[str, object]] = {}
        for key, cls in ((bus.keys.info("orchestrator"), ParticipantInfo), (bus.keys.scenario, RunInfo)):
            for zid, msg in bus.query_replies(key, cls, timeout_s=max(deadline - time.monotonic(), 0.05),
                                              remote_only=True):
                if zid not in answers or isinstance(msg, ParticipantInfo):  # pid and host say most
                    answers[zid] = (key, msg)
        if answers:
            zid, (key, msg) = next(iter(answers.items()))
            who = (f"pid {msg.pid} on host {msg.host}" if isinstance(msg, ParticipantInfo)
                   else f"running {msg.scenario_path or 'a scenario'}")
            return (f"run id {run.run_id!r} is in use: another orchestrator of this run answered on {key} ({who}, "
                    f"Zenoh id {zid}); both would steer the same participants: choose another --run-id")
        if time.monotonic() >= deadline:
            return None
        time.sleep(0.05)


def main(opts: RunOptions) -> int:
    """Run one scenario; returns the exit code (see the module docstring)."""
    wall_start = time.monotonic()
    try:
        sc, run_id, out_dir = prepare(opts)
    except (ScenarioError, ValueError) as exc:
        _log.error("%s", exc)
        print(f"berth run: {exc}", flush=True)
        return EXIT_BAD_INPUT
    out_dir.mkdir(parents=True, exist_ok=True)
    handler = _setup_logging(out_dir)
    run = _Run(sc, opts, run_id, out_dir)
    _start_live_view(run)
    _guard_sink(run)
    code = EXIT_FAILURE
    try:
        _log.info("run %s: scenario %s, pace %s, out %s", run_id, sc.source, run.pace, out_dir)
        try:
            run.setup_plant()
        except PlantConfigError as exc:
            code = _bad_plant(run, exc)
            return code
        run.log_static()
        try:
            endpoint = run.setup_bus()
        except (SecretError, ValueError, OSError, zenoh.ZError) as exc:
            run.exit_reason, run.failure = "bad_input", f"cannot open the run's Zenoh session: {exc}"
            _log.error("%s", run.failure)
            print(f"berth run: {run.failure}", flush=True)
            code = EXIT_BAD_INPUT
            return code
        other = other_orchestrator(run)
        if other is not None:
            run.exit_reason, run.failure = "bad_input", other
            _log.error("%s", other)
            print(f"berth run: {other}", flush=True)
            run.bus.close()
            run.bus = None  # nothing more on the other run's network: no run_end for its participants
            code = EXIT_BAD_INPUT
            return code
        run.supervisor = Supervisor(run.bus, sc.roles, run.inbox, out_dir, spawn=opts.spawn, connect=endpoint,
                                    child_args=tuple(zenoh_args(opts.zenoh)))
        print(f"berth run: run id {run_id}, endpoint {endpoint}, out {out_dir}", flush=True)
        try:
            run.supervisor.start(run_id, sc.run.startup_timeout_s)
        except PlantCrashedStarting:
            if not isinstance(run.plant, RemotePlant):
                raise
            code = _bad_plant(run, run.plant.died_loading(run.supervisor))
            return code
        if isinstance(run.plant, RemotePlant):
            try:
                run.plant.start(run.supervisor)
            except PlantConfigError as exc:
                code = _bad_plant(run, exc)
                return code
        run.event("run_started", f"pace {run.pace}", participants=list(sc.roles))
        from .progress import progress_for

        run.progress = progress_for(run.max_steps() * run.h)
        run.loop()
        code = EXIT_REACHED if run.exit_reason in ("reached", "docked") else EXIT_NOT_REACHED
    except (CoSimError, PlantError) as exc:
        run.exit_reason = exc.exit_reason
        run.failure = str(exc)
        kind = {"participant_lost": "participant_lost", "participant_stalled": "participant_stalled",
                "plant_error": "plant_error", "plant_lost": "plant_lost",
                "disk_full": "disk_full"}.get(exc.exit_reason, "info")
        extra = {"role": exc.role} if hasattr(exc, "role") else {}
        run.failed_role = getattr(exc, "role", None)
        run.event(kind, str(exc), **extra)
        if run.plant is not None and run.plant.fmu is not None:
            try:
                run.plant.set_inputs([0.0] * len(run.plant.interface.commands))
            except PlantError:
                pass
        _log.error("run failed: %s", exc)
        code = EXIT_FAILURE
    except KeyboardInterrupt:
        run.exit_reason, run.failure = "interrupted", "interrupted by the user"
        code = EXIT_FAILURE
    except Exception as exc:
        if isinstance(exc, OSError) and exc.errno in DISK_FULL:  # e.g. a recording segment: the run ends here
            name = Path(exc.filename).name if getattr(exc, "filename", None) else "files"
            if name.endswith(".rrd") and Path(exc.filename).parent == run.parts:
                Path(exc.filename).unlink(missing_ok=True)  # a segment cut short
                name = f"parts/{name}"
            run.journal.note_full(name)
            run.exit_reason = "disk_full"
            run.failure = disk_full_message(name, out_dir, f" at t = {run.k * run.h:.1f} s")
            _log.error("%s", run.failure)
            run.event("disk_full", run.failure)
        else:  # a bug: still write what we have
            _log.exception("orchestrator error")
            run.exit_reason, run.failure = "internal_error", f"{type(exc).__name__}: {exc}"
        code = EXIT_FAILURE
    finally:
        if run.progress is not None:
            run.progress.close(run)
        summary = _finish(run, wall_start)
        if run.live is not None:
            run.live.close()
        if summary.get("exit_reason") == "disk_full" and code != EXIT_BAD_INPUT:
            code = EXIT_FAILURE
        if code == EXIT_REACHED and summary.get("collided"):
            _log.error("the target was reached but the hull touched land or an obstacle (min clearance %.3f m)",
                       summary["min_clearance_m"])
            code = EXIT_NOT_REACHED
        logging.getLogger().removeHandler(handler)
        handler.close()
    return code


def postmortem(opts: RunOptions, run_id: str, out_dir: Path, returncode: int, forced: bool = False) -> int:
    """The launcher's end of a run whose orchestrator process died (a segfault in an in-process plant FMU, or
    the plant guard's kill of a hung one) or was killed by a second interrupt (``forced``): the summary,
    trajectory and recording from what the orchestrator journaled as it went (trajectory.csv and events.jsonl,
    one flushed line each; the recording segments in parts/). Returns EXIT_FAILURE."""
    wall_start = time.monotonic()
    sc, _, _ = prepare(replace(opts, run_id=run_id, out_dir=out_dir))
    handler = _setup_logging(out_dir)
    try:
        run = _Run(sc, opts, run_id, out_dir, postmortem=True)
        try:
            with open(out_dir / "events.jsonl") as fh:
                run.events = [json.loads(line) for line in fh if line.endswith("\n")]
        except (OSError, ValueError):
            pass
        try:  # what the dead orchestrator's segments already hold; the rest is recorded from the journal
            recorded = int((out_dir / "parts" / RECORDED).read_text())
        except (OSError, ValueError):
            recorded = 0
        if recorded <= 0:
            run.log_static()
        if (out_dir / "trajectory.csv").is_file():
            run.replay(out_dir / "trajectory.csv", recorded)
        if recorded > 0 and run.series.sent == 0:
            run.log_static()
        run.k = max(len(run.series.t) - 1, 0)
        try:
            marker = json.loads((out_dir / POSTMORTEM).read_text())
        except (OSError, ValueError):
            marker = {}
        if forced:
            kind = "interrupted"
            message = (f"interrupted twice: a forced exit, the orchestrator was killed at step {run.k} without ending "
                       "the run itself; the summary, trajectory and recording were written from its journal")
        elif marker:
            kind, message = marker["kind"], marker["message"]
        else:
            name = signal_name(returncode) if returncode < 0 else f"exit code {returncode}"
            message = f"the orchestrator process died ({name}) at step {run.k}"
            if sc.plant_in_process:
                kind = "plant_lost"
                message += ("; the plant FMU runs in it (run.plant = in_process), the likely cause: --plant process "
                            "runs it behind the participant watchdog")
            else:
                kind = "internal_error"
        run.exit_reason, run.failure = kind, message
        run.event(kind, message, publish=False)
        run.event("run_end", kind, publish=False)
        _finish(run, wall_start)
        print(f"berth run: {message}", flush=True)
    finally:
        logging.getLogger().removeHandler(handler)
        handler.close()
    return EXIT_FAILURE


def _bad_plant(run: _Run, exc: PlantConfigError) -> int:
    """A plant that cannot be used as configured: bad input (exit 2), said on the terminal and in the summary."""
    run.exit_reason, run.failure = "bad_fmu", str(exc)
    _log.error("%s", exc)
    print(f"berth run: {exc}", flush=True)
    return EXIT_BAD_INPUT


def _finish(run: _Run, wall_start: float) -> dict:
    """End the run: tell the participants, collect their recordings, merge, write the summary and trajectory.

    A participant that was lost or stalled is killed at once and not waited for. On a full disk (found while
    journaling or here) nothing more is written but the summary, for which the journal's reserve is released:
    the journal's trajectory.csv and events.jsonl keep their complete lines, parts/ keeps the segments written,
    and the summary says ``disk_full`` (or, if even it does not fit, the console says so and names the journal)."""
    try:
        if run.bus is not None:
            run.event("run_end", run.exit_reason)
            if run.supervisor is not None:
                if run.failed_role is not None:  # frozen, hung or gone: nothing more will come from it
                    run.supervisor.kill(run.failed_role)
                alive = [r for r, hd in run.supervisor.participants.items() if hd.alive and r != run.failed_role]
                missing = run.collector.wait_final(alive, timeout_s=15.0)
                if missing:
                    _log.warning("no final recording segment from %s", ", ".join(missing))
                while True:  # events the participants sent while the run ended
                    try:
                        item = run.inbox.get_nowait()
                    except queue.Empty:
                        break
                    if item[0] == "event":
                        run._record_event(item[1])
                # who sent no final segment (lost, stalled, never joined, hung) is not waited for
                run.supervisor.stop(quick=tuple(r for r in run.supervisor.participants
                                                if r not in run.collector.final))
    except Exception:
        _log.exception("error while stopping participants")
    if run.plant is not None and run.k > 0 and len(run.series.t) == run.k:
        try:  # interrupted between a step and reading its state: the trajectory ends at the state it reached
            run.record_state(*run.read_state())
        except Exception:
            _log.warning("could not read the plant's state after the last step")
    full = run.journal.full or ("a recording segment (parts/)" if run.collector.disk_full else None)

    def disk_full(exc: BaseException, name: str) -> bool:
        nonlocal full
        if isinstance(exc, DiskFull) or (isinstance(exc, OSError) and exc.errno in DISK_FULL):
            run.journal.note_full(name)
            full = full or run.journal.full
            return True
        return False

    if full:
        run.recorder.sink = lambda data, seq, final: None  # the segments written stay, nothing more is written
    try:
        run.flush_series()
    except Exception as exc:
        if not disk_full(exc, "a recording segment (parts/)"):
            _log.exception("error while flushing the recording")
    run.ignored.final()  # the counts of ignored commands, into run.log and the bad_message events
    try:
        run.recorder.close()
    except Exception as exc:
        if not disk_full(exc, "a recording segment (parts/)"):
            _log.exception("error while closing the recording")
    if run.plant is not None:
        run.plant.close()
    if run.fmu_dir is not None:
        shutil.rmtree(run.fmu_dir, ignore_errors=True)
    if run.bus is not None:
        run.bus.close()
    parts = sorted(run.parts.glob("*.rrd"))
    recording: dict = {"path": None, "segments": len(parts)}
    if full:
        recording["error"] = (f"disk full: not merged; the {len(parts)} segments written are in {run.parts} "
                              f"(rerun rrd merge {run.parts}/*.rrd -o recording.rrd)")
    else:
        tmp = run.out / f".recording.{os.getpid()}.tmp.rrd"
        try:
            bad = merge_segments(parts, tmp)
            if tmp.is_file():
                os.replace(tmp, run.out / "recording.rrd")
            recording.update(path=str(run.out / "recording.rrd"), unreadable_segments=[p.name for p in bad])
        except Exception as exc:
            tmp.unlink(missing_ok=True)
            if disk_full(exc, "recording.rrd") or "No space left" in str(exc):
                full = full or "recording.rrd"
                recording["error"] = f"disk full while merging: the segments written are in {run.parts}"
                _log.error("%s", recording["error"])
            else:
                _log.exception("could not merge the recording")
                recording["error"] = str(exc)
    try:  # the journal's last rows; if the disk is too full for them, its complete lines stay
        try:
            run.journal.finish(run.series)
        finally:
            run.journal.close()
    except Exception as exc:
        if not disk_full(exc, "trajectory.csv"):
            _log.exception("could not write the trajectory")
    if full and run.exit_reason != "disk_full":  # the run ended otherwise, but its files could not be written
        ended = run.failure or run.exit_reason
        run.exit_reason = "disk_full"
        run.failure = disk_full_message(full, run.out) + f" (the run had ended: {ended})"
        run.events.append({"step": run.k, "t": run.k * run.h, "kind": "disk_full", "source": "orchestrator",
                           "message": run.failure})  # the recording is closed, the journal full
    summary = run.summary(time.monotonic() - wall_start)
    summary["recording"] = recording
    if full:
        run.journal.release_reserve()
    written = None
    for text in (json.dumps(summary, indent=2) + "\n",  # if even that does not fit: without the events
                 json.dumps({**summary, "events": "in events.jsonl (disk full)"}, indent=2) + "\n"):
        try:
            write_atomic(run.out / "summary.json", text)
            written = run.out / "summary.json"
            break
        except OSError as exc:
            if not disk_full(exc, "summary.json"):
                raise
    run.journal.release_reserve()
    if written is None:
        message = disk_full_message("summary.json", run.out)
        _log.error("%s", message)
        print(f"berth run: {message}", flush=True)
        summary["exit_reason"] = "disk_full"
    elif full:
        print(f"berth run: {run.failure}", flush=True)
    _log.info("run %s ended: %s; summary %s", run.run_id, summary["exit_reason"], written or "not written")
    return summary
