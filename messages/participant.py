"""Joining a run as a participant process (controller, planner, sensor, ...): one helper for all of them.

``join_run`` opens the Zenoh session, fetches the run (scenario, pace) from the orchestrator's ``scenario``
queryable, serves ``info/<role>`` (pid, host) and watches the orchestrator's liveliness and the run's events.
The participant then declares its subscriptions and only after that calls ``ready()``, which declares its
``alive/<role>`` token: the orchestrator waits for the tokens, so a token means "subscribed and able to
answer", and no state published after it can be missed.
"""
from __future__ import annotations

import argparse
import logging
import os
import queue
import socket
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

ORCHESTRATOR_PID_ENV = "BERTH_ORCHESTRATOR_PID"
"""Set by the orchestrator for the participants it spawns: when it is no longer their parent, they leave."""
ORPHAN_GRACE_S = 1.0
"""Wall seconds a spawned participant whose orchestrator is gone gets to leave by itself before it exits."""


def orphaned() -> bool:
    """A spawned participant whose orchestrator is gone (killed, crashed): its parent process changed."""
    pid = os.environ.get(ORCHESTRATOR_PID_ENV)
    return bool(pid) and os.getppid() != int(pid)


def _leave_when_orphaned() -> None:
    """A spawned participant leaves within about ORPHAN_GRACE_S of losing its orchestrator in any phase: still
    importing, joining, or stuck in work that does not look at ``should_stop`` (a long solve)."""
    since = None
    while True:
        time.sleep(0.1)
        if orphaned():
            since = since or time.monotonic()
            if time.monotonic() - since >= ORPHAN_GRACE_S:
                os.write(2, f"berth participant (pid {os.getpid()}): the orchestrator that started it is gone; "
                            "leaving\n".encode())
                os._exit(3)


if os.environ.get(ORCHESTRATOR_PID_ENV):  # here, before the imports below, which take a second
    threading.Thread(target=_leave_when_orphaned, name="orphan-watch", daemon=True).start()

from .auth import RunSecret, SecretError
from .bus import Bus, ZenohOptions, add_zenoh_args, zenoh_options_from_args
from .keys import validate_run_id
from .recording import Recorder, bus_sink
from .scenario import Scenario, scenario_from_dict
from .types import Event, ParticipantInfo, RunInfo

__all__ = ["ORCHESTRATOR_PID_ENV", "orphaned", "ParticipantArgs", "add_participant_args", "participant_args", "Participant", "join_run", "setup_logging",
           "participant_main", "serve"]


@dataclass(frozen=True)
class ParticipantArgs:
    role: str
    run: str
    zenoh: ZenohOptions
    startup_timeout_s: float = 60.0
    """How long to wait for the orchestrator's run information."""
    log_file: str | None = None


def add_participant_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--run", required=True, help="run id to join (the orchestrator prints it)")
    parser.add_argument("--startup-timeout", type=float, default=60.0, metavar="S",
                        help="seconds to wait for the orchestrator (default 60)")
    parser.add_argument("--log-file", default=None, help="also write the log to this file")
    add_zenoh_args(parser)


def participant_args(role: str, args: argparse.Namespace) -> ParticipantArgs:
    return ParticipantArgs(
        role=role,
        run=validate_run_id(args.run),
        zenoh=zenoh_options_from_args(args),
        startup_timeout_s=args.startup_timeout,
        log_file=args.log_file,
    )


def setup_logging(role: str, log_file: str | None = None, level: int = logging.INFO) -> logging.Logger:
    fmt = logging.Formatter(f"%(asctime)s {role} %(levelname)s %(name)s: %(message)s")
    root = logging.getLogger()
    root.setLevel(level)
    for h in list(root.handlers):
        root.removeHandler(h)
    sh = logging.StreamHandler()
    sh.setFormatter(fmt)
    root.addHandler(sh)
    if log_file:
        Path(log_file).parent.mkdir(parents=True, exist_ok=True)
        fh = logging.FileHandler(log_file)
        fh.setFormatter(fmt)
        root.addHandler(fh)
    return logging.getLogger(f"berth.{role}")


@dataclass
class Participant:
    """A joined participant: its bus, the run, the scenario and its recorder."""

    role: str
    bus: Bus
    run_info: RunInfo
    scenario: Scenario
    recorder: Recorder
    log: logging.Logger
    ended: threading.Event = field(default_factory=threading.Event)
    """Set when the orchestrator announces run_end."""
    orchestrator_lost: threading.Event = field(default_factory=threading.Event)
    end_reason: str = ""

    @property
    def lockstep(self) -> bool:
        return self.run_info.pace == "lockstep"

    def ready(self) -> None:
        """Declare the liveliness token: call after every subscription is in place."""
        self.bus.declare_alive(self.role)

    def should_stop(self) -> bool:
        if orphaned() and not self.orchestrator_lost.is_set():
            self.end_reason = self.end_reason or "orchestrator_lost"
            self.orchestrator_lost.set()
        return self.ended.is_set() or self.orchestrator_lost.is_set()

    def incoming(self, q):
        """Messages from ``q`` (a ``queue.Queue`` or a ``messages.bus.Inbox``) until the run ends: every one in
        lockstep, the newest one in realtime."""
        while not self.should_stop():
            try:
                msg = q.get(timeout=0.2)
            except queue.Empty:
                continue
            if not self.lockstep:
                while True:
                    try:
                        msg = q.get_nowait()
                    except queue.Empty:
                        break
            yield msg

    def event(self, step: int, t: float, kind: str, message: str = "", **data) -> None:
        self.bus.publish(self.bus.keys.event, Event(step=step, t=t, kind=kind, source=self.role, message=message, data=data))

    def close(self) -> None:
        try:
            self.recorder.close()
        finally:
            time.sleep(0.05)  # let the last segment leave before the session closes
            self.bus.close()


def join_run(args: ParticipantArgs, log: logging.Logger | None = None) -> Participant:
    """Connect, fetch the run, and return a Participant (not yet ``ready()``).

    Raises TimeoutError naming the run and the endpoints when no orchestrator answers in time.
    """
    log = log or logging.getLogger(f"berth.{args.role}")
    secret = RunSecret.from_environment(args.zenoh.secret_file)
    bus = Bus.open(args.zenoh, args.run, log, role=args.role, secret=secret)
    deadline = time.monotonic() + args.startup_timeout_s
    info = None
    while info is None:
        if orphaned():
            bus.close()
            raise TimeoutError(f"{args.role}: the orchestrator that started this participant is gone")
        replies = bus.query(bus.keys.scenario, RunInfo, timeout_s=1.0)
        if replies:
            info = replies[0]
        elif time.monotonic() > deadline:
            bus.close()
            raise TimeoutError(
                f"{args.role}: no orchestrator answered on {bus.keys.scenario} within {args.startup_timeout_s:.0f} s "
                f"(connect: {', '.join(args.zenoh.connect) or 'none'}); is `berth run` running with this run id?"
            )
        else:
            time.sleep(0.1)
    scenario = scenario_from_dict(info.scenario, info.scenario_path or "<from orchestrator>")
    recorder = Recorder(args.run, args.role, bus_sink(bus, args.role))
    p = Participant(args.role, bus, info, scenario, recorder, log)
    host = socket.gethostname()
    bus.serve(bus.keys.info(args.role),
              lambda: ParticipantInfo(step=0, t=0.0, role=args.role, pid=os.getpid(), host=host))

    def on_alive(role: str, alive: bool) -> None:
        if role == "orchestrator" and not alive:
            p.end_reason = p.end_reason or "orchestrator_lost"
            p.orchestrator_lost.set()

    def on_event(ev: Event) -> None:
        if ev.kind == "run_end" and ev.source == "orchestrator":
            p.end_reason = p.end_reason or ev.message or "run_end"
            p.ended.set()

    bus.watch_alive(on_alive, "orchestrator")
    bus.subscribe(bus.keys.event, Event, on_event)
    return p


def serve(args: ParticipantArgs, run, log: logging.Logger | None = None) -> int:
    """Join the run, hand the Participant to ``run`` until the run ends, then leave cleanly (the last
    recording segment is sent and the session closed, whatever ``run`` did)."""
    p = join_run(args, log)
    try:
        return run(p)
    finally:
        p.close()


def participant_main(role: str, description: str, run, argv: list[str] | None = None) -> int:
    """The ``main`` of a participant command: parse the shared options, set up logging, ``run(args)``.

    ``run`` is imported lazily by the caller's module so that ``--help`` stays fast.
    """
    import sys

    parser = argparse.ArgumentParser(prog=f"berth {role}", description=description)
    add_participant_args(parser)
    pargs = participant_args(role, parser.parse_args(argv))
    setup_logging(role, pargs.log_file)
    try:
        return run()(pargs)
    except SecretError as exc:
        print(f"berth {role}: {exc}", file=sys.stderr)
        return 2
    except TimeoutError as exc:
        print(f"berth {role}: {exc}", file=sys.stderr)
        return 3
