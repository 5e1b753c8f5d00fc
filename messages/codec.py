"""Encoding and validated decoding of messages.

The wire format is UTF-8 JSON: ``{"schema": 1, "type": "<TYPE>", <fields>}``. JSON keeps the bus readable
with any Zenoh tool and round-trips float64 exactly (Python writes the shortest repr). Decoding checks the
schema version, the type, that every field without a default is present, that no unknown field is present,
the type of every field, that every number is finite, and the shape of every array. Anything else is a
``MessageError`` naming the key: receivers log it and go on (``safe_decode``), they never crash.
"""
from __future__ import annotations

import json
import logging
import math
import types
import typing
from dataclasses import MISSING, fields
from functools import lru_cache
from typing import Any, TypeVar

import numpy as np

from .errors import MessageError
from .types import MESSAGE_TYPES, SCHEMA_VERSION

__all__ = ["encode", "decode", "safe_decode", "to_wire", "from_wire"]

T = TypeVar("T")
_log = logging.getLogger("berth.messages")


def _reject_constant(name: str) -> float:
    raise ValueError(f"non-finite number {name} is not allowed")


def _plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    if isinstance(value, list):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, np.generic):
        return value.item()
    if hasattr(value, "TYPE") and hasattr(value, "__dataclass_fields__"):
        return to_wire(value)
    return value


def to_wire(msg: Any) -> dict[str, Any]:
    """The message as a JSON-ready dict (with schema and type)."""
    out: dict[str, Any] = {"schema": SCHEMA_VERSION, "type": msg.TYPE}
    for f in fields(msg):
        out[f.name] = _plain(getattr(msg, f.name))
    return out


def encode(msg: Any) -> bytes:
    """Encode ``msg``; raises MessageError if it holds NaN or infinity (never put those on the bus)."""
    try:
        return json.dumps(to_wire(msg), allow_nan=False, separators=(",", ":")).encode()
    except ValueError as exc:
        raise MessageError(msg.TYPE, f"cannot encode: {exc} (NaN or infinity in a field?)") from None


@lru_cache(maxsize=None)
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _finite(key: str, name: str, x: Any) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise MessageError(key, f"field {name!r} must be a number, got {type(x).__name__}")
    x = float(x)
    if not math.isfinite(x):
        raise MessageError(key, f"field {name!r} is not finite")
    return x


def _check(key: str, name: str, hint: Any, value: Any, shape: tuple | None) -> Any:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if hint is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _check(key, name, inner, value, shape)
    if hint is np.ndarray:
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise MessageError(key, f"field {name!r} must be a numeric array") from None
        if shape is not None:
            if arr.size == 0 and len(shape) > 1:
                arr = arr.reshape((0,) + tuple(s or 0 for s in shape[1:]))
            if arr.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, arr.shape)):
                want = "(" + ", ".join("K" if s is None else str(s) for s in shape) + ")"
                raise MessageError(key, f"field {name!r} has shape {arr.shape}, expected {want}")
        if not np.all(np.isfinite(arr)):
            raise MessageError(key, f"field {name!r} holds NaN or infinity")
        arr.setflags(write=False)
        return arr
    if hint is float:
        return _finite(key, name, value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise MessageError(key, f"field {name!r} must be an integer, got {value!r}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise MessageError(key, f"field {name!r} must be true or false, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise MessageError(key, f"field {name!r} must be a string, got {type(value).__name__}")
        return value
    if origin is tuple:
        if not isinstance(value, list):
            raise MessageError(key, f"field {name!r} must be a list, got {type(value).__name__}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_check(key, f"{name}[{i}]", args[0], v, None) for i, v in enumerate(value))
        if len(value) != len(args):
            raise MessageError(key, f"field {name!r} must have {len(args)} elements, got {len(value)}")
        return tuple(_check(key, f"{name}[{i}]", a, v, None) for i, (a, v) in enumerate(zip(args, value)))
    if origin is dict:
        if not isinstance(value, dict):
            raise MessageError(key, f"field {name!r} must be an object, got {type(value).__name__}")
        vt = args[1] if args else Any
        return {k: _check(key, f"{name}.{k}", vt, v, None) for k, v in value.items()}
    if isinstance(hint, type) and hasattr(hint, "TYPE"):
        return from_wire(value, hint, key)
    raise MessageError(key, f"field {name!r} has an unsupported type {hint!r}")  # pragma: no cover


def from_wire(data: Any, cls: type[T], key: str) -> T:
    """Build a ``cls`` from decoded JSON data, validating everything (see module docstring)."""
    if not isinstance(data, dict):
        raise MessageError(key, f"expected a JSON object, got {type(data).__name__}")
    if data.get("schema") != SCHEMA_VERSION:
        raise MessageError(key, f"schema version {data.get('schema')!r}, this build speaks {SCHEMA_VERSION}")
    if data.get("type") != cls.TYPE:
        raise MessageError(key, f"message type {data.get('type')!r}, expected {cls.TYPE!r}")
    hints = _hints(cls)
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - known - {"schema", "type"})
    if unknown:
        raise MessageError(key, f"unknown field(s) {', '.join(unknown)} in a {cls.TYPE!r} message")
    kwargs = {}
    for f in fields(cls):
        if f.name not in data:
            if f.default is MISSING and f.default_factory is MISSING:
                raise MessageError(key, f"missing field {f.name!r} in a {cls.TYPE!r} message")
            continue
        kwargs[f.name] = _check(key, f.name, hints[f.name], data[f.name], f.metadata.get("shape"))
    return cls(**kwargs)


def decode(payload: bytes | bytearray | memoryview | str, cls: type[T], key: str) -> T:
    """Decode one message of type ``cls`` received on ``key``; raises MessageError on anything malformed."""
    try:
        text = payload if isinstance(payload, str) else bytes(payload).decode()
        data = json.loads(text, parse_constant=_reject_constant)
    except (UnicodeDecodeError, ValueError) as exc:
        raise MessageError(key, f"not valid JSON: {exc}") from None
    return from_wire(data, cls, key)


def safe_decode(payload: Any, cls: type[T], key: str, log: logging.Logger | None = None) -> T | None:
    """Like ``decode`` but logs the error and returns None, for use in subscriber callbacks."""
    try:
        return decode(payload, cls, key)
    except MessageError as exc:
        (log or _log).error("rejected message: %s", exc)
        return None


def message_type(name: str) -> type:
    """The message class of wire type ``name``."""
    return MESSAGE_TYPES[name]
