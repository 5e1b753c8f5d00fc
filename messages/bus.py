"""Zenoh sessions and typed publish/subscribe for Berth processes.

One place builds every process's Zenoh configuration (``add_zenoh_args`` + ``zenoh_config``), so every
command takes the same ``--connect/--listen/--zenoh-config/--zenoh-mode`` options. Multicast scouting is
off unless a config file turns it on: on loopback it does not work as the machine comes, and explicit
endpoints open a session in milliseconds (FACTS.md). The lease is shortened so that a frozen process is
noticed in about two seconds rather than ten.
"""
from __future__ import annotations

import argparse
import json
import logging
import queue
import socket
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import zenoh

from .codec import encode, safe_decode
from .keys import RunKeys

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
    mode: str = "peer"
    """peer | client | router"""
    lease_ms: int = DEFAULT_LEASE_MS
    """Transport lease: how long a silent (frozen) peer is tolerated."""


def add_zenoh_args(parser: argparse.ArgumentParser) -> None:
    """Add the Zenoh options every Berth command takes."""
    g = parser.add_argument_group("zenoh")
    g.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable)")
    g.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable)")
    g.add_argument("--zenoh-config", default=None, metavar="FILE", help="Zenoh JSON5 configuration file")
    g.add_argument("--zenoh-mode", default="peer", choices=("peer", "client", "router"),
                   help="Zenoh session mode (default: peer)")


def zenoh_options_from_args(args: argparse.Namespace) -> ZenohOptions:
    return ZenohOptions(
        connect=tuple(args.connect or ()),
        listen=tuple(args.listen or ()),
        config_file=args.zenoh_config,
        mode=args.zenoh_mode,
    )


def zenoh_config(opts: ZenohOptions) -> zenoh.Config:
    """The zenoh.Config for ``opts``."""
    if opts.config_file:
        path = Path(opts.config_file)
        if not path.is_file():
            raise FileNotFoundError(f"--zenoh-config {path}: no such file")
        conf = zenoh.Config.from_file(str(path))
        scouting_set = "multicast" in path.read_text()
    else:
        conf = zenoh.Config()
        scouting_set = False
    conf.insert_json5("mode", json.dumps(opts.mode))
    if not scouting_set:
        conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("transport/link/tx/lease", str(int(opts.lease_ms)))
    if opts.connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(opts.connect)))
    if opts.listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(opts.listen)))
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

    @classmethod
    def open(cls, opts: ZenohOptions, run: str, log: logging.Logger | None = None) -> "Bus":
        return cls(zenoh.open(zenoh_config(opts)), RunKeys(run), log or _log)

    # -- publishing -------------------------------------------------------------------------------
    def publish(self, key: str, msg: Any) -> None:
        """Publish ``msg`` reliably: congestion control BLOCK (lockstep must never lose a message)."""
        self.put_bytes(key, encode(msg))

    def put_bytes(self, key: str, payload: bytes, attachment: bytes | None = None) -> None:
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
            msg = safe_decode(sample.payload.to_bytes(), cls, str(sample.key_expr), self.log)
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
            att = sample.attachment.to_bytes() if sample.attachment is not None else None
            try:
                callback(str(sample.key_expr), sample.payload.to_bytes(), att)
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
                query.reply(key, encode(produce()))
            except Exception:
                self.log.exception("queryable %s failed", key)

        q = self.session.declare_queryable(key, handler)
        self._keep.append(q)
        return q

    def query(self, selector: str, cls: type[T], timeout_s: float = 2.0) -> list[T]:
        """All valid ``cls`` replies to a query on ``selector`` within ``timeout_s``."""
        out = []
        for reply in self.session.get(selector, timeout=timeout_s):
            if reply.ok is None:
                continue
            msg = safe_decode(reply.ok.payload.to_bytes(), cls, str(reply.ok.key_expr), self.log)
            if msg is not None:
                out.append(msg)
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

    def __enter__(self) -> "Bus":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
