"""Encoding and validated decoding of messages.

The wire format is UTF-8 JSON: ``{"schema": 1, "type": "<TYPE>", <fields>}``. JSON keeps the bus readable
with any Zenoh tool and round-trips float64 exactly (Python writes the shortest repr). Decoding checks the
schema version, the type, that every field without a default is present, that no unknown field is present,
the type of every field, that every number is finite, and the shape of every array. Anything else is a
``MessageError`` naming the key: receivers log it and go on (``safe_decode``), they never crash.

Speed (a state and a command cross the bus every step): each message class is compiled once into a list of
per-field checkers (``_spec``), with fast paths for the common exact types (float, int, str, bool, a list of
3 floats, a dict of floats). A fast path only accepts values the general checker ``_check`` would return
unchanged; anything else, and so every error, goes through ``_check``, so values and messages are the same.
"""
from __future__ import annotations

import json
import logging
import math
import types
import typing
from dataclasses import MISSING, fields
from functools import lru_cache
from typing import Any, Callable, NamedTuple, TypeVar

import numpy as np

from .errors import MessageError
from .types import SCHEMA_VERSION

__all__ = ["encode", "decode", "safe_decode", "to_wire", "from_wire"]

T = TypeVar("T")
_log = logging.getLogger("berth.messages")


def _reject_constant(name: str) -> float:
    raise ValueError(f"non-finite number {name} is not allowed")


# the arguments json.dumps / json.loads were called with, built once (json builds a new coder per call
# whenever an argument differs from its default)
_ENCODER = json.JSONEncoder(allow_nan=False, separators=(",", ":"))
_DECODER = json.JSONDecoder(parse_constant=_reject_constant)

_SCALARS = frozenset({float, int, str, bool, type(None)})
"""Exact types ``_plain`` returns unchanged."""


def _plain(value: Any) -> Any:
    t = type(value)
    if t in _SCALARS:
        return value
    if t is tuple or t is list:
        return [v if type(v) in _SCALARS else _plain(v) for v in value]
    if t is dict:
        return {str(k): v if type(v) in _SCALARS else _plain(v) for k, v in value.items()}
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


@lru_cache(maxsize=None)
def _field_names(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in fields(cls))


def to_wire(msg: Any) -> dict[str, Any]:
    """The message as a JSON-ready dict (with schema and type)."""
    out: dict[str, Any] = {"schema": SCHEMA_VERSION, "type": msg.TYPE}
    for name in _field_names(type(msg)):
        out[name] = _plain(getattr(msg, name))
    return out


def encode(msg: Any) -> bytes:
    """Encode ``msg``; raises MessageError if it holds NaN or infinity (never put those on the bus)."""
    try:
        return _ENCODER.encode(to_wire(msg)).encode()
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
    """The general checker: ``value`` of field ``name`` validated against ``hint`` (and array ``shape``)."""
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
        if not np.isfinite(arr).all():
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


# -- compiled checkers -----------------------------------------------------------------------------------

_MISS = object()
"""What a fast element check returns when the value needs the general checker."""

_isfinite = math.isfinite


def _fast_float(v: Any) -> Any:
    return v if type(v) is float and _isfinite(v) else _MISS


def _fast_exact(tp: type) -> Callable[[Any], Any]:
    def fast(v: Any) -> Any:
        return v if type(v) is tp else _MISS

    return fast


def _identity(v: Any) -> Any:
    return v


def _fast_element(hint: Any) -> Callable[[Any], Any] | None:
    """A check of one element that never raises: the value, or ``_MISS`` (then ``_check`` decides)."""
    if hint is Any:
        return _identity
    if hint is float:
        return _fast_float
    if hint in (int, str, bool):  # an exact int is an int and not a bool; bool and str as isinstance
        return _fast_exact(hint)
    return None


Checker = Callable[[str, Any], Any]


def _compile(name: str, hint: Any, shape: tuple | None) -> Checker:
    """``(key, value) -> value`` with the result and the errors of ``_check(key, name, hint, value, shape)``."""

    def general(key: str, value: Any) -> Any:
        return _check(key, name, hint, value, shape)

    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if hint is Any:
        return lambda key, value: value
    if origin in (typing.Union, types.UnionType):
        inner = [a for a in args if a is not type(None)]
        if type(None) not in args or len(inner) != 1:
            return general
        check_inner = _compile(name, inner[0], shape)
        return lambda key, value: None if value is None else check_inner(key, value)
    fast = _fast_element(hint)
    if fast is not None:
        def scalar(key: str, value: Any) -> Any:
            v = fast(value)
            return general(key, value) if v is _MISS else v

        return scalar
    if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
        elem = _fast_element(args[0])
        if elem is None:
            return general
        item = args[0]

        def variadic(key: str, value: Any) -> Any:
            if type(value) is not list:
                return general(key, value)
            out = []
            for i, v in enumerate(value):
                r = elem(v)
                out.append(_check(key, f"{name}[{i}]", item, v, None) if r is _MISS else r)
            return tuple(out)

        return variadic
    if origin is tuple:
        elems = [_fast_element(a) for a in args]
        if any(e is None for e in elems):
            return general
        n = len(args)
        if n == 3 and all(a is float for a in args):
            def float3(key: str, value: Any) -> Any:
                if type(value) is list and len(value) == 3:
                    a, b, c = value
                    if (type(a) is float and type(b) is float and type(c) is float
                            and _isfinite(a) and _isfinite(b) and _isfinite(c)):
                        return (a, b, c)
                return general(key, value)

            return float3

        def fixed(key: str, value: Any) -> Any:
            if type(value) is not list or len(value) != n:
                return general(key, value)
            out = []
            for i, (e, v) in enumerate(zip(elems, value)):
                r = e(v)
                out.append(_check(key, f"{name}[{i}]", args[i], v, None) if r is _MISS else r)
            return tuple(out)

        return fixed
    if origin is dict:
        vt = args[1] if args else Any
        elem = _fast_element(vt)
        if elem is None:
            return general

        def mapping(key: str, value: Any) -> Any:
            if type(value) is not dict:
                return general(key, value)
            out = {}
            for k, v in value.items():
                r = elem(v)
                out[k] = _check(key, f"{name}.{k}", vt, v, None) if r is _MISS else r
            return out

        return mapping
    return general


class _Spec(NamedTuple):
    """A message class compiled for ``from_wire``."""

    known: frozenset
    allowed: frozenset
    """Field names plus schema and type."""
    fields: tuple
    """(name, required, checker) in field order."""


@lru_cache(maxsize=None)
def _spec(cls: type) -> _Spec:
    hints = _hints(cls)
    fs = fields(cls)
    known = frozenset(f.name for f in fs)
    return _Spec(known, known | {"schema", "type"}, tuple(
        (f.name, f.default is MISSING and f.default_factory is MISSING,
         _compile(f.name, hints[f.name], f.metadata.get("shape")))
        for f in fs))


def from_wire(data: Any, cls: type[T], key: str) -> T:
    """Build a ``cls`` from decoded JSON data, validating everything (see module docstring)."""
    if not isinstance(data, dict):
        raise MessageError(key, f"expected a JSON object, got {type(data).__name__}")
    if data.get("schema") != SCHEMA_VERSION:
        raise MessageError(key, f"schema version {data.get('schema')!r}, this build speaks {SCHEMA_VERSION}")
    if data.get("type") != cls.TYPE:
        raise MessageError(key, f"message type {data.get('type')!r}, expected {cls.TYPE!r}")
    spec = _spec(cls)
    if not data.keys() <= spec.allowed:
        unknown = sorted(set(data) - spec.known - {"schema", "type"})
        if unknown:
            raise MessageError(key, f"unknown field(s) {', '.join(unknown)} in a {cls.TYPE!r} message")
    kwargs = {}
    for name, required, check in spec.fields:
        if name not in data:
            if required:
                raise MessageError(key, f"missing field {name!r} in a {cls.TYPE!r} message")
            continue
        kwargs[name] = check(key, data[name])
    return cls(**kwargs)


def decode(payload: bytes | bytearray | memoryview | str, cls: type[T], key: str) -> T:
    """Decode one message of type ``cls`` received on ``key``; raises MessageError on anything malformed."""
    try:
        text = payload if isinstance(payload, str) else bytes(payload).decode()
        if text.startswith("\ufeff"):  # as json.loads does
            raise json.JSONDecodeError("Unexpected UTF-8 BOM (decode using utf-8-sig)", text, 0)
        data = _DECODER.decode(text)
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
