"""Zenoh sessions and typed publish/subscribe for Berth processes.

One place builds every process's Zenoh configuration (``add_zenoh_args`` + ``zenoh_config``), so every
command takes the same ``--connect/--listen/--zenoh-config/--zenoh-mode/--secret-file/--tls-*`` options.
Multicast scouting is off unless a config file turns it on: on loopback it does not work as the machine
comes, and explicit endpoints open a session in milliseconds (FACTS.md). The lease is shortened so that a
frozen process is noticed in about two seconds rather than ten.

A bus opened with the run's secret (every Berth process) logs in to Zenoh as its role, signs everything it
publishes and drops, with a rate-limited log line, every sample whose signature, sender role or event source
does not check out (``messages.auth``).

The lockstep's per-step messages (state, command) are read with an ``Inbox``: a Zenoh ring channel read on the
thread that waits for them, instead of a callback on Zenoh's Python thread handing each message to a
``queue.Queue``. That takes one thread hand-off off each hop of the step's round trip: measured with
``benchmarks.bench_lockstep`` (5 interleaved repeats of 1,000 state -> command round trips, orchestrator router with
the run's login and ACL, controller client in its own process, load 6-7 on 2 cores), 461 against 561 us median and
the orchestrator's CPU 276 against 336 us per round trip. The publishers' settings (express, congestion control
BLOCK or DROP) made no difference measurable there, nor did a Unix socket instead of TCP on loopback.
"""
from __future__ import annotations

import argparse
import json
import logging
import math
import os
import queue
import shutil
import socket
import tempfile
import threading
import time
import weakref
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Generic, TypeVar

import zenoh

from .auth import RunSecret, Signer, access_control, allowed_publishers
from .codec import encode, safe_decode
from .keys import RunKeys
from .logs import RateLimited
from .types import Event

__all__ = [
    "ZenohOptions",
    "add_zenoh_args",
    "zenoh_options_from_args",
    "zenoh_config",
    "free_tcp_endpoint",
    "Bus",
    "Inbox",
    "INBOX_CAPACITY",
    "WAKE_TICK_S",
]

T = TypeVar("T")
_log = logging.getLogger("berth.bus")

DEFAULT_LEASE_MS = 2000
INBOX_CAPACITY = 1024
"""Samples an ``Inbox`` holds before the oldest is dropped. A lockstep participant has at most a few messages of a
key in flight (the awaited one and re-sends), so only a flood fills it; a ring (unlike a FIFO channel) never
blocks Zenoh's receive thread on a slow reader, and a lockstep message lost to a flood comes again (the
orchestrator re-sends an unanswered state every ``orchestrator.run.RESEND_S``, answers are idempotent)."""
WAKE_TICK_S = 0.05
"""How often the waker looks for an ``Inbox.get`` whose timeout has passed: a timeout returns up to this late."""


@dataclass(frozen=True)
class ZenohOptions:
    """How a process reaches the bus."""

    connect: tuple[str, ...] = ()
    """Endpoints to connect to, e.g. tcp/127.0.0.1:7447."""
    listen: tuple[str, ...] = ()
    """Endpoints to listen on."""
    config_file: str | None = None
    """A Zenoh JSON5 config file; applied first, the options above override it."""
    mode: str = "auto"
    """auto | peer | client | router. auto: the orchestrator's session is a router and every participant a
    client of it, so all of a run's traffic passes one session that checks every login (``Bus.open``)."""
    lease_ms: int = DEFAULT_LEASE_MS
    """Transport lease: how long a silent (frozen) peer is tolerated."""
    secret_file: str | None = None
    """The run secret (``--secret-file``); None: from the environment (spawned participants)."""
    tls_ca: str | None = None
    """TLS: the CA certificate (PEM) that signed every session's certificate; with ``tls_cert`` and
    ``tls_key``, mutual TLS on ``tls/`` endpoints."""
    tls_cert: str | None = None
    tls_key: str | None = None


def add_zenoh_args(parser: argparse.ArgumentParser) -> None:
    """Add the Zenoh options every Berth command takes."""
    g = parser.add_argument_group("zenoh")
    g.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable)")
    g.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable)")
    g.add_argument("--zenoh-config", default=None, metavar="FILE", help="Zenoh JSON5 configuration file")
    g.add_argument("--zenoh-mode", default="auto", choices=("auto", "peer", "client", "router"),
                   help="Zenoh session mode (default auto: the orchestrator a router, participants its clients)")
    g.add_argument("--secret-file", default=None, metavar="FILE",
                   help="the run secret (a file only you can read): `berth run` writes one for participants "
                        "started by hand, or takes yours")
    g.add_argument("--tls-ca", default=None, metavar="PEM", help="mutual TLS: the CA certificate")
    g.add_argument("--tls-cert", default=None, metavar="PEM", help="mutual TLS: this host's certificate")
    g.add_argument("--tls-key", default=None, metavar="PEM", help="mutual TLS: this host's private key")


def zenoh_options_from_args(args: argparse.Namespace) -> ZenohOptions:
    return ZenohOptions(
        connect=tuple(args.connect or ()),
        listen=tuple(args.listen or ()),
        config_file=args.zenoh_config,
        mode=args.zenoh_mode,
        secret_file=args.secret_file,
        tls_ca=args.tls_ca,
        tls_cert=args.tls_cert,
        tls_key=args.tls_key,
    )


def zenoh_args(opts: ZenohOptions) -> list[str]:
    """The command-line options that give a spawned process the same Zenoh configuration (not the
    endpoints, which the spawner sets): ``--zenoh-config``, ``--zenoh-mode``, ``--secret-file``, ``--tls-*``."""
    out: list[str] = []
    if opts.mode != "auto":
        out += ["--zenoh-mode", opts.mode]
    for flag, value in (("--zenoh-config", opts.config_file), ("--secret-file", opts.secret_file),
                        ("--tls-ca", opts.tls_ca), ("--tls-cert", opts.tls_cert), ("--tls-key", opts.tls_key)):
        if value:
            out += [flag, str(Path(value).resolve())]
    return out


def zenoh_config(opts: ZenohOptions, login: tuple[str, str, str] | None = None,
                 acl: dict | None = None) -> zenoh.Config:
    """The zenoh.Config for ``opts``; ``login``: (user, password, dictionary file) for user/password
    authentication; ``acl``: Zenoh's access_control section."""
    if opts.config_file:
        path = Path(opts.config_file)
        if not path.is_file():
            raise FileNotFoundError(f"--zenoh-config {path}: no such file")
        conf = zenoh.Config.from_file(str(path))
        scouting_set = "multicast" in path.read_text()
    else:
        conf = zenoh.Config()
        scouting_set = False
    conf.insert_json5("mode", json.dumps("peer" if opts.mode == "auto" else opts.mode))
    if not scouting_set:
        conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("transport/link/tx/lease", str(int(opts.lease_ms)))
    if opts.connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(opts.connect)))
    if opts.listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(opts.listen)))
    if login is not None:
        user, password, dictionary = login
        conf.insert_json5("transport/auth/usrpwd", json.dumps(
            {"user": user, "password": password, "dictionary_file": dictionary}))
    if acl is not None:
        conf.insert_json5("access_control", json.dumps(acl))
    tls = [opts.tls_ca, opts.tls_cert, opts.tls_key]
    if any(tls):
        if not all(tls):
            raise ValueError("mutual TLS needs all three of --tls-ca, --tls-cert and --tls-key")
        for path in tls:
            if not Path(path).is_file():
                raise FileNotFoundError(f"TLS: {path}: no such file")
        ca, cert, key = (str(Path(p).resolve()) for p in tls)
        conf.insert_json5("transport/link/tls", json.dumps({
            "root_ca_certificate": ca, "enable_mtls": True, "listen_certificate": cert,
            "listen_private_key": key, "connect_certificate": cert, "connect_private_key": key}))
    return conf


def free_tcp_endpoint(host: str = "127.0.0.1") -> str:
    """A tcp endpoint on a port that is free right now (for spawning a run without a fixed port)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return f"tcp/{host}:{s.getsockname()[1]}"


@dataclass
class Bus:
    """A Zenoh session bound to one run: typed, validated publish/subscribe, liveliness and queries."""

    session: zenoh.Session
    keys: RunKeys
    log: logging.Logger = field(default_factory=lambda: _log)
    _publishers: dict[str, Any] = field(default_factory=dict)
    _keep: list[Any] = field(default_factory=list)
    _lock: threading.Lock = field(default_factory=threading.Lock)
    signer: Signer | None = None
    """Signs what this session publishes and checks what it receives; None only for tests of the bus itself."""
    rejected: RateLimited = field(default_factory=lambda: RateLimited(_log))

    @classmethod
    def open(cls, opts: ZenohOptions, run: str, log: logging.Logger | None = None, *, role: str | None = None,
             secret: RunSecret | None = None) -> "Bus":
        """Open a session of run ``run``; with ``secret`` (every Berth process), log in and sign as ``role``."""
        log = log or _log
        if secret is None:
            return cls(zenoh.open(zenoh_config(opts)), RunKeys(run), log, rejected=RateLimited(log))
        signer = Signer(secret, role or "")
        if opts.mode == "auto":
            opts = replace(opts, mode="router" if signer.role == "orchestrator" else "client")
        private = tempfile.mkdtemp(prefix="berth-zenoh-")
        try:  # Zenoh reads the password dictionary when the session opens: the file lives only that long
            dictionary = Path(private) / "users"
            fd = os.open(dictionary, os.O_WRONLY | os.O_CREAT, 0o600)
            with os.fdopen(fd, "w") as fh:
                fh.write(secret.zenoh_dictionary())
            # Zenoh knows a remote's login only on the side that accepted its connection (measured with
            # 1.10: an ACL on a connecting session blocks everything), so the ACL goes on listen-only sessions:
            # the orchestrator's, which every participant connects to (and, in the default mode, through
            # which all of the run's traffic passes)
            acl = access_control(run) if opts.listen and not opts.connect else None
            session = zenoh.open(zenoh_config(opts, (signer.role, secret.zenoh_password(signer.role),
                                                     str(dictionary)), acl))
        finally:
            shutil.rmtree(private, ignore_errors=True)
        return cls(session, RunKeys(run), log, signer=signer, rejected=RateLimited(log))

    # -- authentication ---------------------------------------------------------------------------
    def _sign(self, key: str, payload: bytes, attachment: bytes | None) -> bytes | None:
        return attachment if self.signer is None else self.signer.sign(key, payload, attachment)

    def _check(self, key: str, payload: bytes, attachment: bytes | None) -> tuple[bool, str | None, bytes | None]:
        """(accepted, sender role, the sender's own attachment) of a received sample; a rejected one is
        logged (rate-limited, per key and reason)."""
        if self.signer is None:
            return True, None, attachment
        role, extra, reason = self.signer.verify(key, payload, attachment)
        if role is not None:
            name = key[len(self.keys.prefix) + 1:] if key.startswith(self.keys.prefix + "/") else key
            if role in allowed_publishers(name):
                return True, role, extra
            reason = f"role {role!r} may not publish it"
        self.rejected.warn((key, reason), "rejected a sample on %s: %s", key, reason)
        return False, None, None

    # -- publishing -------------------------------------------------------------------------------
    def publish(self, key: str, msg: Any) -> None:
        """Publish ``msg`` reliably: congestion control BLOCK (lockstep must never lose a message)."""
        self.put_bytes(key, encode(msg))

    def put_bytes(self, key: str, payload: bytes, attachment: bytes | None = None) -> None:
        attachment = self._sign(key, payload, attachment)
        with self._lock:
            pub = self._publishers.get(key)
            if pub is None:
                pub = self.session.declare_publisher(
                    key,
                    congestion_control=zenoh.CongestionControl.BLOCK,
                    reliability=zenoh.Reliability.RELIABLE,
                    express=True,
                )
                self._publishers[key] = pub
        if attachment is None:
            pub.put(payload)
        else:
            pub.put(payload, attachment=attachment)

    # -- subscribing ------------------------------------------------------------------------------
    def receive(self, sample: zenoh.Sample, cls: type[T]) -> T | None:
        """The valid ``cls`` message in ``sample``: signature and sender checked (``_check``), decoded and validated
        (``codec``), an event's source its sender's role; None (logged, rate-limited) for anything else."""
        payload, key_s = sample.payload.to_bytes(), str(sample.key_expr)
        ok, role, _ = self._check(key_s, payload, _attachment(sample))
        if not ok:
            return None
        msg = safe_decode(payload, cls, key_s, self.log, self.rejected)
        if msg is not None and role is not None and cls is Event and msg.source != role:
            self.rejected.warn((key_s, "source"), "rejected a sample on %s: source %r sent by role %r",
                               key_s, getattr(msg, "source", None), role)
            return None
        return msg

    def subscribe(self, key: str, cls: type[T], callback: Callable[[T], None]) -> Any:
        """Call ``callback(msg)`` for every valid ``cls`` message on ``key``; malformed ones are logged."""

        def handler(sample: zenoh.Sample) -> None:
            msg = self.receive(sample, cls)
            if msg is not None:
                try:
                    callback(msg)
                except Exception:  # a receiver's bug must not kill the Zenoh thread silently
                    self.log.exception("handler for %s failed", key)

        sub = self.session.declare_subscriber(key, handler)
        self._keep.append(sub)
        return sub

    def subscribe_queue(self, key: str, cls: type[T]) -> "queue.Queue[T]":
        """A queue that receives every valid ``cls`` message on ``key``."""
        q: queue.Queue = queue.Queue()
        self.subscribe(key, cls, q.put)
        return q

    def inbox(self, key: str, cls: type[T], capacity: int = INBOX_CAPACITY) -> "Inbox[T]":
        """Every valid ``cls`` message on ``key``, read on the waiting thread (``Inbox``): the per-step path."""
        box = Inbox(self, key, cls, capacity)
        self._keep.append(box)
        return box

    def subscribe_raw(self, key: str, callback: Callable[[str, bytes, bytes | None], None]) -> Any:
        """Raw bytes (and attachment) of every sample on ``key``, for binary payloads."""

        def handler(sample: zenoh.Sample) -> None:
            payload, key_s = sample.payload.to_bytes(), str(sample.key_expr)
            ok, _, att = self._check(key_s, payload, _attachment(sample))
            if not ok:
                return
            try:
                callback(key_s, payload, att)
            except Exception:
                self.log.exception("raw handler for %s failed", key)

        sub = self.session.declare_subscriber(key, handler)
        self._keep.append(sub)
        return sub

    # -- liveliness -------------------------------------------------------------------------------
    def declare_alive(self, role: str) -> Any:
        token = self.session.liveliness().declare_token(self.keys.alive(role))
        self._keep.append(token)
        return token

    def watch_alive(self, callback: Callable[[str, bool], None], role: str = "*") -> Any:
        """``callback(role, alive)`` on every liveliness change of ``alive/<role>``, history included."""

        def handler(sample: zenoh.Sample) -> None:
            callback(RunKeys.last_chunk(str(sample.key_expr)), sample.kind == zenoh.SampleKind.PUT)

        sub = self.session.liveliness().declare_subscriber(self.keys.alive(role), handler, history=True)
        self._keep.append(sub)
        return sub

    # -- queries ----------------------------------------------------------------------------------
    def serve(self, key: str, produce: Callable[[], Any]) -> Any:
        """Answer queries on ``key`` with the encoded message ``produce()`` returns."""

        def handler(query: zenoh.Query) -> None:
            try:
                payload = encode(produce())
                att = self._sign(key, payload, None)
                if att is None:
                    query.reply(key, payload)
                else:
                    query.reply(key, payload, attachment=att)
            except Exception:
                self.log.exception("queryable %s failed", key)

        q = self.session.declare_queryable(key, handler)
        self._keep.append(q)
        return q

    def query(self, selector: str, cls: type[T], timeout_s: float = 2.0) -> list[T]:
        """All valid ``cls`` replies to a query on ``selector`` within ``timeout_s``."""
        return [msg for _, msg in self.query_replies(selector, cls, timeout_s)]

    def query_replies(self, selector: str, cls: type[T], timeout_s: float = 2.0,
                      remote_only: bool = False) -> list[tuple[str, T]]:
        """(the replier's Zenoh id, message) of every valid ``cls`` reply to a query on ``selector`` within
        ``timeout_s``; ``remote_only``: ask only other sessions, not this one's own queryables."""
        where = {"allowed_destination": zenoh.Locality.REMOTE} if remote_only else {}
        out = []
        for reply in self.session.get(selector, timeout=timeout_s, **where):
            if reply.ok is None:
                continue
            payload, key_s = reply.ok.payload.to_bytes(), str(reply.ok.key_expr)
            if not self._check(key_s, payload, _attachment(reply.ok))[0]:
                continue
            msg = safe_decode(payload, cls, key_s, self.log, self.rejected)
            if msg is not None:
                out.append((str(reply.replier_id.zid) if reply.replier_id is not None else "?", msg))
        return out

    def close(self) -> None:
        for obj in reversed(self._keep):
            try:
                obj.undeclare()
            except Exception:
                pass
        self._keep.clear()
        for pub in self._publishers.values():
            try:
                pub.undeclare()
            except Exception:
                pass
        self._publishers.clear()
        try:
            self.session.close()
        except Exception:
            pass
        self.rejected.summary("rejected samples")

    def __enter__(self) -> "Bus":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Inbox(Generic[T]):
    """The valid ``cls`` messages of one key, received on the thread that reads them.

    A Zenoh ring channel (``INBOX_CAPACITY``) read with ``recv``, which waits without the GIL: Zenoh's receive
    thread hands the sample straight to the waiting thread, where a subscriber callback would go through
    zenoh-python's callback thread and a ``queue.Queue`` first (two hand-offs per message instead of one). Every
    sample is checked as ``Bus.subscribe`` checks it (signature, sender's role, schema), on the reading thread.

    One thread reads an inbox (zenoh-python's subscriber takes one ``recv`` at a time); any thread may ``wake`` or
    ``undeclare`` it. It reads like a ``queue.Queue``: ``get(timeout=)`` and ``get_nowait()`` raise ``queue.Empty``, so
    ``Participant.incoming`` and the orchestrator's waits take either. ``recv`` has no timeout in zenoh-python 1.x:
    a blocked ``get`` whose timeout has passed is woken by the module's waker thread (every ``WAKE_TICK_S``), which
    puts an empty sample on the key for this session only (``Locality.SESSION_LOCAL``; no other session sees it),
    and ``wake()`` does the same at once (the orchestrator calls it when a loss or an event arrives on its other
    inbox); ``get`` then raises ``queue.Empty``. An empty unsigned sample is only ever a wake-up: it is never a message, and a peer that sent one
    (it would have to pass the run's Zenoh login) could only make a waiting reader look at its clock."""

    def __init__(self, bus: Bus, key: str, cls: type[T], capacity: int = INBOX_CAPACITY):
        self.bus, self.key, self.cls = bus, key, cls
        self._sub = bus.session.declare_subscriber(key, zenoh.handlers.RingChannel(capacity))
        self._deadline: float | None = None
        """Monotonic time at which a ``get`` blocked in ``recv`` wants to be woken; None when none is blocked."""
        self._closed = False
        self._undeclared = False
        self._lock = threading.Lock()
        """Orders ``undeclare`` against a reader going into or out of ``recv`` (zenoh-python's subscriber cannot be
        undeclared while a thread is blocked in its ``recv``: "Already borrowed"; the reader undeclares it then)."""

    def get(self, block: bool = True, timeout: float | None = None) -> T:
        """The next valid message; ``queue.Empty`` once ``timeout`` seconds have passed without one (or at once
        with ``block=False``), when ``wake()`` was called (maybe before the timeout: callers loop, as they do on a
        ``queue.Queue``), or when the inbox is closed."""
        deadline = None if timeout is None else time.monotonic() + timeout
        sub = self._sub
        while True:
            if self._closed:
                self._undeclare_subscriber()
                raise queue.Empty
            sample = sub.try_recv()
            if sample is None:
                if not block or (deadline is not None and time.monotonic() >= deadline):
                    raise queue.Empty
                with self._lock:
                    if self._closed:
                        continue
                    self._deadline = deadline if deadline is not None else math.inf
                _waker.watch(self)
                try:
                    sample = sub.recv()
                except zenoh.ZError:  # the subscriber or the session went away while waiting
                    self._closed = True
                    raise queue.Empty from None
                finally:
                    with self._lock:
                        self._deadline = None
            if not sample.payload.to_bytes() and sample.attachment is None:
                if not block:
                    continue  # a stale wake-up: what follows it is what a non-blocking caller wants
                raise queue.Empty  # a wake-up: the caller looks at its clock and its other sources
            msg = self.bus.receive(sample, self.cls)
            if msg is not None:
                return msg

    def get_nowait(self) -> T:
        return self.get(block=False)

    def wake(self) -> None:
        """Wake a ``get`` blocked on this inbox, so that it looks at its timeout (and its caller at its other
        sources) now."""
        if self._deadline is not None and not self._closed:
            self._post_wake()

    def _post_wake(self) -> None:
        try:
            self.bus.session.put(self.key, b"", allowed_destination=zenoh.Locality.SESSION_LOCAL)
        except Exception:  # the session is closing
            pass

    def undeclare(self) -> None:
        """Close the inbox: a blocked ``get`` is woken and raises ``queue.Empty`` (it undeclares the subscriber on
        its way out), as does every later one."""
        with self._lock:
            self._closed = True
            reading = self._deadline is not None
        if reading:
            self._post_wake()
        else:
            self._undeclare_subscriber()

    def _undeclare_subscriber(self) -> None:
        if self._undeclared:
            return
        self._undeclared = True
        try:
            self._sub.undeclare()
        except Exception:  # the session closed first
            pass


class _Waker:
    """One daemon thread for every ``Inbox`` of the process: every ``WAKE_TICK_S`` it wakes the blocked ``get``
    calls whose timeout has passed. It sleeps a fixed tick rather than being told each deadline, so a ``get`` costs
    no thread hand-off; it only runs while some inbox exists."""

    def __init__(self) -> None:
        self._boxes: "weakref.WeakSet[Inbox]" = weakref.WeakSet()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None

    def watch(self, box: Inbox) -> None:
        if box in self._boxes and self._thread is not None:
            return
        with self._lock:
            self._boxes.add(box)
            if self._thread is None or not self._thread.is_alive():
                self._thread = threading.Thread(target=self._run, name="berth-inbox-waker", daemon=True)
                self._thread.start()

    def _run(self) -> None:
        while True:
            time.sleep(WAKE_TICK_S)
            now = time.monotonic()
            with self._lock:
                boxes = list(self._boxes)
            for box in boxes:
                d = box._deadline
                if d is not None and d <= now:
                    box.wake()


_waker = _Waker()


def _attachment(sample: Any) -> bytes | None:
    att = sample.attachment
    return att.to_bytes() if att is not None else None
