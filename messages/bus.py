"""Zenoh sessions and typed publish/subscribe for Berth processes.

One place builds every process's Zenoh configuration (``add_zenoh_args`` + ``zenoh_config``), so every
command takes the same ``--connect/--listen/--zenoh-config/--zenoh-mode/--secret-file/--tls-*`` options.
Multicast scouting is off unless a config file turns it on: on loopback it does not work as the machine
comes, and explicit endpoints open a session in milliseconds (FACTS.md). The lease is shortened so that a
frozen process is noticed in about two seconds rather than ten.

A bus opened with the run's secret (every Berth process) logs in to Zenoh as its role, signs everything it
publishes and drops, with a rate-limited log line, every sample whose signature, sender role or event source
does not check out (``messages.auth``).
"""
from __future__ import annotations

import argparse
import json
import logging
import os
import queue
import shutil
import socket
import tempfile
import threading
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, TypeVar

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
]

T = TypeVar("T")
_log = logging.getLogger("berth.bus")

DEFAULT_LEASE_MS = 2000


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
    def subscribe(self, key: str, cls: type[T], callback: Callable[[T], None]) -> Any:
        """Call ``callback(msg)`` for every valid ``cls`` message on ``key``; malformed ones are logged."""

        def handler(sample: zenoh.Sample) -> None:
            payload, key_s = sample.payload.to_bytes(), str(sample.key_expr)
            ok, role, _ = self._check(key_s, payload, _attachment(sample))
            if not ok:
                return
            msg = safe_decode(payload, cls, key_s, self.log, self.rejected)
            if msg is not None and role is not None and cls is Event and msg.source != role:
                self.rejected.warn((key_s, "source"), "rejected a sample on %s: source %r sent by role %r",
                                   key_s, getattr(msg, "source", None), role)
                return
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


def _attachment(sample: Any) -> bytes | None:
    att = sample.attachment
    return att.to_bytes() if att is not None else None
