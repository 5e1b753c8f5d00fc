"""Starting, watching and stopping the participant processes of a run.

A participant is known by its role. The supervisor spawns it (or, with ``spawn=False``, waits for it to be
started by hand, e.g. on another host), waits for its ``alive/<role>`` liveliness token, asks its
``info/<role>`` for pid and host, and from then on reports a lost token or an exited process as
``("lost", role, reason)`` on the run's inbox. It never decides what to do about it: the run loop does.
"""
from __future__ import annotations

import logging
import os
import queue
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from messages.bus import Bus
from messages.participant import ORCHESTRATOR_PID_ENV
from messages.types import ParticipantInfo

from .errors import PlantCrashedStarting, StartupError

__all__ = ["Supervisor", "ParticipantHandle"]

_log = logging.getLogger("berth.supervisor")


@dataclass
class ParticipantHandle:
    role: str
    process: subprocess.Popen | None = None
    log_path: Path | None = None
    info: ParticipantInfo | None = None
    alive: bool = False
    lost_reason: str = ""


@dataclass
class Supervisor:
    bus: Bus
    roles: tuple[str, ...]
    inbox: "queue.Queue"
    """Where ("lost", role, reason) notifications go."""
    out_dir: Path
    spawn: bool = True
    connect: str = ""
    """The endpoint spawned participants connect to."""
    child_args: tuple[str, ...] = ()
    """Zenoh options every participant needs besides the endpoint (``messages.bus.zenoh_args``: the Zenoh
    config file, TLS); the run secret reaches spawned ones in their environment."""
    participants: dict[str, ParticipantHandle] = field(default_factory=dict)
    _running: bool = False
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _alive_changed: threading.Condition = field(default_factory=threading.Condition)

    def __post_init__(self) -> None:
        self.participants = {r: ParticipantHandle(r) for r in self.roles}
        self.bus.watch_alive(self._on_alive)

    # -- liveliness -------------------------------------------------------------------------------
    def _on_alive(self, role: str, alive: bool) -> None:
        h = self.participants.get(role)
        if h is None:
            return
        with self._alive_changed:
            was = h.alive
            h.alive = alive
            self._alive_changed.notify_all()
        if was and not alive and self._running:
            h.lost_reason = h.lost_reason or "liveliness token lost"
            self.inbox.put(("lost", role, self._why_lost(h)))

    def _why_lost(self, h: ParticipantHandle) -> str:
        if h.process is not None:
            try:
                rc = h.process.wait(timeout=0.5)
                return f"process {h.process.pid} exited with code {rc}" + (
                    f" (killed by signal {-rc})" if rc < 0 else "")
            except subprocess.TimeoutExpired:
                return f"liveliness token lost; process {h.process.pid} still running (frozen or link broken)"
        return "liveliness token lost (process died, froze or its link broke)"

    # -- start ------------------------------------------------------------------------------------
    def start(self, run: str, timeout_s: float, extra_args: dict[str, list[str]] | None = None) -> None:
        """Spawn (if asked) and wait until every role is alive; raises StartupError naming who is missing."""
        if self.spawn:
            for role in self.roles:
                self._spawn(role, run, (extra_args or {}).get(role, []))
        else:
            _log.info("waiting for participants started by hand: %s; start each with:\n%s", ", ".join(self.roles),
                      "\n".join(f"  berth {r} {self.join_hint(run)}" for r in self.roles))
        deadline = time.monotonic() + timeout_s
        while True:
            with self._alive_changed:
                missing = [r for r, h in self.participants.items() if not h.alive]
                if missing:
                    self._alive_changed.wait(0.2)
            for r in missing:
                p = self.participants[r].process
                if p is not None and p.poll() is not None:
                    if r == "plant" and p.returncode < 0:  # the plant process opens the FMU as it starts
                        raise PlantCrashedStarting(f"the plant participant crashed ({signal_name(p.returncode)}) "
                                                   "while starting")
                    raise StartupError(
                        f"participant {r!r} exited with code {p.returncode} before joining the run; "
                        f"see {self.participants[r].log_path}")
            # a token alone is not a participant: it must also answer info/<role>, signed as that role
            unsigned = []
            for role, h in self.participants.items():
                if h.alive and h.info is None:
                    infos = self.bus.query(self.bus.keys.info(role), ParticipantInfo, timeout_s=1.0)
                    h.info = next((i for i in infos if i.role == role), None)
                    if h.info is None:
                        unsigned.append(role)
            if not missing and not unsigned:
                break
            if time.monotonic() > deadline:
                what = [f"{r} (no liveliness token on berth/{run}/alive/{r})" for r in missing]
                what += [f"{r} (a token, but no signed answer on berth/{run}/info/{r}: not one of this run's "
                         "participants)" for r in unsigned]
                raise StartupError(
                    f"participant(s) did not join run {run!r} within {timeout_s:.0f} s: {'; '.join(what)}"
                    + ("" if self.spawn else f"; start them with: berth <role> {self.join_hint(run)}"))
        self._running = True

    def join_hint(self, run: str) -> str:
        """The options a participant started by hand needs to join run ``run``."""
        return " ".join(["--run", run, "--connect", self.connect, *self.child_args])

    def _spawn(self, role: str, run: str, extra: list[str]) -> None:
        log_path = self.out_dir / f"{role}.log"
        cmd = [sys.executable, "-m", role, "--run", run, "--connect", self.connect, *self.child_args, *extra]
        env = dict(os.environ)
        env.setdefault("PYTHONUNBUFFERED", "1")
        env[ORCHESTRATOR_PID_ENV] = str(os.getpid())
        fh = open(log_path, "ab")
        proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env,
                                start_new_session=True)
        fh.close()
        h = self.participants[role]
        h.process, h.log_path = proc, log_path
        _log.info("spawned %s (pid %d): %s", role, proc.pid, " ".join(cmd))

    # -- running ----------------------------------------------------------------------------------
    def check_processes(self) -> None:
        """Report spawned processes that exited (in case their token loss is slower than the exit)."""
        for role, h in self.participants.items():
            if self._running and h.process is not None and h.alive and h.process.poll() is not None:
                with self._alive_changed:
                    h.alive = False
                self.inbox.put(("lost", role, f"process {h.process.pid} exited with code {h.process.returncode}"))

    def kill(self, role: str) -> None:
        """Kill a spawned participant now (a hung plant, a frozen or stalled participant): it will send nothing
        more, so the end of the run does not wait for it."""
        h = self.participants.get(role)
        if h is None:
            return
        with self._alive_changed:
            h.alive = False
            self._alive_changed.notify_all()
        if h.process is not None and h.process.poll() is None:
            _log.warning("killing %s (pid %d)", role, h.process.pid)
            h.process.kill()
            try:
                h.process.wait(timeout=2)
                self._remove_private(h.process.pid)
            except subprocess.TimeoutExpired:
                pass

    @staticmethod
    def _remove_private(pid: int) -> None:
        """The private temporary folders of a participant process that was killed (``berth-plant-<pid>-*``: the
        plant's FMU unpack folder); one that exits by itself removes its own."""
        for path in Path(tempfile.gettempdir()).glob(f"berth-plant-{pid}-*"):
            shutil.rmtree(path, ignore_errors=True)

    def why_lost(self, role: str) -> str:
        return self._why_lost(self.participants[role])

    def stop(self, grace_s: float = 10.0, quick: tuple[str, ...] = (), quick_grace_s: float = 0.5) -> None:
        """Wait for spawned participants to exit by themselves (after run_end), then kill (SIGKILL: a frozen
        process ignores anything gentler) what has not exited. A participant gets ``grace_s``; one that never
        joined, or is named in ``quick`` (lost, stalled, hung: no final recording segment), ``quick_grace_s``."""
        self._running = False
        start = time.monotonic()
        for h in self.participants.values():
            p = h.process
            if p is None:
                continue
            fast = h.role in quick or h.info is None
            deadline = start + (quick_grace_s if fast else grace_s)
            try:
                p.wait(timeout=max(0.05, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                _log.warning("%s (pid %d) did not exit %s; killing it", h.role, p.pid,
                             "after run_end" if not fast else "(it never joined, was lost or sent no final segment)")
                p.kill()
                try:
                    p.wait(timeout=2)
                except subprocess.TimeoutExpired:  # pragma: no cover: SIGKILL is not refused
                    _log.error("%s (pid %d) did not die on SIGKILL", h.role, p.pid)
            if p.returncode is not None and p.returncode < 0:  # killed (by us or by a signal)
                self._remove_private(p.pid)

    def wait_alive_gone(self, role: str, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        with self._alive_changed:
            while self.participants[role].alive and time.monotonic() < deadline:
                self._alive_changed.wait(0.05)
        return not self.participants[role].alive


def signal_name(returncode: int) -> str:
    """``SIGSEGV`` for a process that a signal ended (returncode -11); ``signal N`` for one Python cannot name."""
    import signal

    try:
        return signal.Signals(-returncode).name
    except ValueError:
        return f"signal {-returncode}"
