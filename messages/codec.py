"""Encoding and validated decoding of messages.

The wire format is UTF-8 JSON: ``{"schema": 1, "type": "<TYPE>", <fields>}``. JSON keeps the bus readable
with any Zenoh tool and round-trips float64 exactly (Python writes the shortest repr). Decoding checks the
schema version, the type, that every field without a default is present, that no unknown field is present,
the type of every field, that every number is finite, and the shape of every array. Anything else is a
``MessageError`` naming the key: receivers log it and go on (``safe_decode``), they never crash.

Input limits. The payload's size is checked before any JSON is parsed (``MAX_MESSAGE_BYTES`` for every message
type, ``MAX_RUN_INFO_BYTES`` for the scenario a participant fetches), so a huge payload costs a length check.
Nesting is bounded at ``MAX_DEPTH`` without a scan of every payload (which would cost a normal state or command
~5% of its decode): the C parser's own recursion guard turns a payload nested hundreds of levels deep into a
``MessageError`` (a 200,000-deep list used to raise RecursionError in every receiver); below that, a typed
field only takes values of its declared shape, and the free-form fields (``Any``: event data, plan stats, the
scenario, the plant's interface) are checked to nest at most ``MAX_DEPTH`` levels. Recording segments
(``rrd/<role>``, bytes, not JSON) have their own bound, ``MAX_SEGMENT_BYTES``.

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

__all__ = ["encode", "decode", "safe_decode", "to_wire", "from_wire", "size_limit", "MAX_MESSAGE_BYTES", "MAX_RUN_INFO_BYTES", "MAX_DEPTH", "MAX_SEGMENT_BYTES"]

T = TypeVar("T")
_log = logging.getLogger("berth.messages")


def _reject_constant(name: str) -> float:
    raise ValueError(f"non-finite number {name} is not allowed")


# the arguments json.dumps / json.loads were called with, built once (json builds a new coder per call
# whenever an argument differs from its default)
_ENCODER = json.JSONEncoder(allow_nan=False, separators=(",", ":"))
_DECODER = json.JSONDecoder(parse_constant=_reject_constant)

MAX_MESSAGE_BYTES = 1 << 20
"""1 MiB: the largest payload ``decode`` accepts for any message type but ``RunInfo``, plans included.
Measured on every shipped scenario (each message of a run, before decoding): the largest plan is 18,657 B
(``limitation_local_optimum``, milliAmpere, method B, 61 samples; ``clipper_open_harbor``'s are 9,227 B),
states and commands are under 300 B, events under 1 kB, an ``Obstacles`` message 533 B. Ten times the largest
plan (187 kB) is below 1 MiB, so a plan needs no limit of its own: 1 MiB holds a plan of ~3,400 samples
(``planner.intervals`` up to ~3,400) and an ``Obstacles`` message at the scenario limits (200 obstacles of 64
vertices, ~0.7 MB)."""
MAX_RUN_INFO_BYTES = 32 << 20
"""32 MiB: ``RunInfo``, the validated scenario a participant fetches. A scenario file is at most 1 MiB
(``messages.scenario.MAX_SCENARIO_FILE_BYTES``; its JSON is at most ~3x that: ``1`` becomes ``1.0``), and a
scenario at every count limit of ``messages.scenario`` (2,000 harbor vertices, 200 obstacles of 64 vertices
with 1,000 path points each) is at most ~16 MB of JSON with every number at full length, so every scenario
that validates can be served."""
MAX_DEPTH = 64
"""Arrays and objects nested deeper than this are refused. The deepest message Berth sends is a ``RunInfo``
(run -> scenario -> obstacles -> obstacle -> path -> point: 6 levels); 64 is ten times that and far below
Python's recursion limit (1000), which the JSON parser, the encoder and every later walk of a value share."""
MAX_SEGMENT_BYTES = 256 << 20
"""256 MiB: the largest recording segment (``rrd/<role>``, raw bytes) the orchestrator stores. A segment is
10 s of sim time of one process's Rerun stream (measured on the shipped scenarios: at most ~60 kB; a
participant that logs images or point clouds makes several MB), so this only stops a runaway or hostile
sender from filling the run's disk one message at a time; Zenoh has already reassembled the message in
memory when it arrives, so the memory bound is Zenoh's own ``transport/link/rx/max_message_size``."""

_SIZE_LIMITS = {"run": MAX_RUN_INFO_BYTES}
"""Message TYPE -> payload limit where it is not ``MAX_MESSAGE_BYTES``."""


def size_limit(cls: type) -> int:
    """The largest payload (bytes) ``decode`` accepts for message class ``cls``."""
    return _SIZE_LIMITS.get(cls.TYPE, MAX_MESSAGE_BYTES)


def _deeper_than(value: Any, limit: int) -> bool:
    """Whether decoded JSON ``value`` (a list or dict) nests more than ``limit`` levels (iterative: no recursion,
    stops at the first level past the limit)."""
    stack = [(value, 1)]
    while stack:
        v, depth = stack.pop()
        if depth > limit:
            return True
        for child in (v.values() if type(v) is dict else v):
            t = type(child)
            if t is dict or t is list:
                stack.append((child, depth + 1))
    return False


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


def _free_form(hint: Any) -> bool:
    """Whether values of ``hint`` may nest freely (it is or holds ``Any``)."""
    return hint is Any or any(_free_form(a) for a in typing.get_args(hint))


def _compile(name: str, hint: Any, shape: tuple | None) -> Checker:
    """``(key, value) -> value`` with the result and the errors of ``_check(key, name, hint, value, shape)``;
    a free-form field's value (``Any`` inside) must nest at most MAX_DEPTH levels, the message's own level
    included."""
    check = _compile_typed(name, hint, shape)
    if not _free_form(hint):
        return check

    def bounded(key: str, value: Any) -> Any:
        out = check(key, value)
        if out and (type(out) is dict or type(out) is list) and _deeper_than(out, MAX_DEPTH - 1):
            raise MessageError(key, f"field {name!r} is nested deeper than {MAX_DEPTH}")
        return out

    return bounded


def _compile_typed(name: str, hint: Any, shape: tuple | None) -> Checker:
    """``_compile`` without the depth bound of free-form values."""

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
        check_inner = _compile_typed(name, inner[0], shape)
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
    """Decode one message of type ``cls`` received on ``key``; raises MessageError on anything malformed, on a
    payload over the type's size limit (``size_limit``, checked before parsing) and on one nested deeper than
    MAX_DEPTH."""
    n = len(payload)
    limit = _SIZE_LIMITS.get(cls.TYPE, MAX_MESSAGE_BYTES)
    if n > limit:
        raise MessageError(key, f"payload of {n} bytes is over the limit of {limit} bytes for {cls.TYPE!r} "
                                "messages")
    try:
        text = payload if isinstance(payload, str) else bytes(payload).decode()
        if text.startswith("\ufeff"):  # as json.loads does
            raise json.JSONDecodeError("Unexpected UTF-8 BOM (decode using utf-8-sig)", text, 0)
        data = _DECODER.decode(text)
    except (UnicodeDecodeError, ValueError) as exc:
        raise MessageError(key, f"not valid JSON: {exc}") from None
    except RecursionError:  # the parser's guard: hundreds of levels deep, far past MAX_DEPTH
        raise MessageError(key, f"nested deeper than {MAX_DEPTH}") from None
    return from_wire(data, cls, key)


def safe_decode(payload: Any, cls: type[T], key: str, log: logging.Logger | None = None,
                limiter: Any = None) -> T | None:
    """Like ``decode`` but logs the error and returns None, for use in subscriber callbacks. ``limiter``: a
    ``messages.logs.RateLimited`` that logs a flood of bad messages as a count after the first few."""
    try:
        return decode(payload, cls, key)
    except MessageError as exc:
        if limiter is not None:
            limiter.warn((key, "malformed"), "rejected message: %s", exc)
        else:
            (log or _log).error("rejected message: %s", exc)
        return None
