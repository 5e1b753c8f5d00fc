"""Who may speak in a run: the run secret, Zenoh authentication, and per-role message authentication.

Every run has a secret of 32 random bytes, made by ``berth run`` (or read from ``--secret-file``). From it:

- **Zenoh user/password authentication**: every session of the run logs in as its role, with a password
  derived from the secret (``zenoh_password``); a peer without it cannot open a transport to any of the
  run's sessions, so it can neither publish nor listen.
- **Message authentication**: every message a session publishes (and every query reply) carries an
  attachment with the sender's role and a MAC, HMAC-SHA256 over the key expression, the payload and the
  caller's own attachment, keyed by the role's key (``role_key``). A receiver drops (and logs) a sample whose
  MAC does not verify, whose sender role may not publish that key (``PUBLISHERS``), or, on ``event``, whose
  ``source`` is not the sender's role. So a session that reaches the run's keys some other way (a Zenoh
  router joined by configuration, a leaked Zenoh password) still cannot steer the run without the secret.

The trust boundary is the secret: every process that holds it (the run's own participants) can derive every
role's key. What a stranger can and cannot do is the README's threat model.

Spawned participants receive the secret in their environment (``BERTH_SECRET``, hex; readable only by the
same user); participants started by hand read it from ``--secret-file`` (a file only its owner can read).
"""
from __future__ import annotations

import hmac
import os
import secrets
import stat
from dataclasses import dataclass
from pathlib import Path

__all__ = ["SECRET_ENV", "ROLES", "PUBLISHERS", "RunSecret", "SecretError", "allowed_publishers",
           "access_control", "MAC_BYTES"]

SECRET_ENV = "BERTH_SECRET"
"""Environment variable that hands the run secret (hex) to spawned participants."""
ROLES = ("orchestrator", "controller", "planner", "sensor", "plant", "observer")
"""Every role a session of a run can log in as (``observer``: a read-only tool, e.g. a live viewer)."""
MAC_BYTES = 16
"""HMAC-SHA256 truncated to 128 bits."""
_VERSION = 1

PUBLISHERS: dict[str, frozenset[str]] = {
    "scenario": frozenset({"orchestrator"}),
    "state": frozenset({"orchestrator"}),
    "plant/step": frozenset({"orchestrator"}),
    "command": frozenset({"controller"}),
    "estimate": frozenset({"controller"}),
    "plan": frozenset({"planner"}),
    "plan_ack": frozenset({"planner"}),
    "obstacles": frozenset({"sensor"}),
    "plant/sample": frozenset({"plant"}),
    "event": frozenset({"orchestrator", "controller", "planner", "sensor", "plant"}),
}
"""Key (under ``berth/<run>/``) -> the roles that may publish on it. ``rrd/<role>`` and ``info/<role>`` belong
to ``<role>``; ``event`` is open to every participant, but an event's ``source`` must be its sender's role."""


def allowed_publishers(name: str) -> frozenset[str]:
    """The roles that may publish on key ``name`` (relative to the run's prefix); empty: nobody."""
    if name in PUBLISHERS:
        return PUBLISHERS[name]
    head, _, role = name.rpartition("/")
    if head in ("rrd", "info") and role in ROLES:
        return frozenset({role})
    return frozenset()


def access_control(run: str) -> dict:
    """Zenoh's access-control configuration of a run's session, from ``PUBLISHERS``: default deny; every role
    may declare subscribers, queryables and liveliness tokens, query and reply under ``berth/<run>/``; a
    ``put`` is let in only from the role that owns the key (by the login's user name); a session may send
    anything of the run (it only sends what it publishes). Zenoh drops the rest before Berth sees it."""
    prefix = f"berth/{run}"
    talkers = [r for r in ROLES if r != "observer"]
    rules = [
        {"id": "meta", "messages": ["declare_subscriber", "declare_queryable", "query", "reply", "liveliness_token",
                                    "declare_liveliness_subscriber", "liveliness_query"],
         "flows": ["ingress", "egress"], "permission": "allow", "key_exprs": [f"{prefix}/**"]},
        {"id": "send", "messages": ["put", "delete"], "flows": ["egress"], "permission": "allow",
         "key_exprs": [f"{prefix}/**"]},
    ]
    policies = [{"rules": ["meta", "send"], "subjects": list(ROLES)}]
    for role in talkers:
        keys = [f"{prefix}/{name}" for name, who in PUBLISHERS.items() if role in who]
        keys += [f"{prefix}/rrd/{role}", f"{prefix}/info/{role}"]
        rules.append({"id": f"put-{role}", "messages": ["put"], "flows": ["ingress"], "permission": "allow",
                      "key_exprs": keys})
        policies.append({"rules": [f"put-{role}"], "subjects": [role]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": [{"id": r, "usernames": [r]} for r in ROLES], "policies": policies}


class SecretError(ValueError):
    """No usable run secret: the message says where one comes from."""


@dataclass(frozen=True)
class RunSecret:
    """The run's secret and everything derived from it."""

    raw: bytes

    def __post_init__(self) -> None:
        if len(self.raw) < 16:
            raise SecretError("a run secret has at least 16 bytes (32 hex digits)")

    def __repr__(self) -> str:  # never print the secret
        return "RunSecret(<hidden>)"

    @classmethod
    def generate(cls) -> "RunSecret":
        return cls(secrets.token_bytes(32))

    @property
    def hex(self) -> str:
        return self.raw.hex()

    @classmethod
    def from_hex(cls, text: str, where: str = SECRET_ENV) -> "RunSecret":
        try:
            return cls(bytes.fromhex(text.strip()))
        except ValueError:
            raise SecretError(f"{where}: not a run secret (hex digits, as `berth run` writes them)") from None

    @classmethod
    def from_file(cls, path: str | Path) -> "RunSecret":
        """Read a secret file; refused if others than its owner can read or write it."""
        path = Path(path)
        try:
            mode = path.stat().st_mode
            text = path.read_text()
        except OSError as exc:
            raise SecretError(f"--secret-file {path}: {exc.strerror}") from None
        if mode & (stat.S_IRWXG | stat.S_IRWXO):
            raise SecretError(f"--secret-file {path}: readable by others (mode {stat.filemode(mode)}); "
                              f"chmod 600 {path}")
        return cls.from_hex(text, f"--secret-file {path}")

    @classmethod
    def from_environment(cls, secret_file: str | Path | None = None) -> "RunSecret":
        """The secret of a participant: ``--secret-file`` if given, else ``BERTH_SECRET``."""
        if secret_file:
            return cls.from_file(secret_file)
        text = os.environ.get(SECRET_ENV)
        if not text:
            raise SecretError("no run secret: a participant started by hand needs --secret-file FILE (the file "
                              "`berth run --no-spawn` writes and names, or the one given to it with "
                              "--secret-file); spawned participants get it from the orchestrator")
        return cls.from_hex(text)

    def write(self, path: str | Path) -> Path:
        """Write the secret to ``path``, readable and writable by its owner only."""
        path = Path(path)
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        try:
            os.fchmod(fd, 0o600)
            os.write(fd, (self.hex + "\n").encode())
        finally:
            os.close(fd)
        return path

    # -- derived ----------------------------------------------------------------------------------
    def _derive(self, *parts: str) -> bytes:
        return hmac.digest(self.raw, "\x00".join(("berth", *parts)).encode(), "sha256")

    def zenoh_password(self, role: str) -> str:
        return self._derive("zenoh", role).hex()

    def role_key(self, role: str) -> bytes:
        return self._derive("role", role)

    def zenoh_dictionary(self) -> str:
        """The ``user:password`` lines of every role, for Zenoh's ``dictionary_file``."""
        return "".join(f"{role}:{self.zenoh_password(role)}\n" for role in ROLES)


class Signer:
    """Signs what one role publishes and checks what it receives (``messages.bus`` uses it)."""

    def __init__(self, secret: RunSecret, role: str):
        if role not in ROLES:
            raise SecretError(f"unknown role {role!r}; roles: {', '.join(ROLES)}")
        self.role = role
        self._own = secret.role_key(role)
        self._keys = {r: secret.role_key(r) for r in ROLES}
        self._tag = bytes([_VERSION, len(role)]) + role.encode()

    def sign(self, key: str, payload: bytes, attachment: bytes | None = None) -> bytes:
        """The attachment to send with ``payload`` on ``key``: version, role, MAC, then ``attachment``."""
        extra = attachment or b""
        mac = hmac.digest(self._own, key.encode() + b"\x00" + payload + b"\x00" + extra, "sha256")[:MAC_BYTES]
        return self._tag + mac + extra

    def verify(self, key: str, payload: bytes, attachment: bytes | None) -> tuple[str | None, bytes | None, str]:
        """(sender role, the caller's attachment, "") for a sample whose MAC verifies; (None, None, reason)
        otherwise."""
        if not attachment or len(attachment) < 2 or attachment[0] != _VERSION:
            return None, None, "no Berth signature"
        n = attachment[1]
        role = attachment[2:2 + n].decode("ascii", "replace")
        key_r = self._keys.get(role)
        if key_r is None:
            return None, None, f"unknown sender role {role!r}"
        mac = attachment[2 + n:2 + n + MAC_BYTES]
        extra = attachment[2 + n + MAC_BYTES:]
        want = hmac.digest(key_r, key.encode() + b"\x00" + payload + b"\x00" + extra, "sha256")[:MAC_BYTES]
        if not hmac.compare_digest(mac, want):
            return None, None, f"bad signature (claims to be {role!r})"
        return role, (extra or None), ""
