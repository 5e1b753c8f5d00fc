"""Input checks shared by the controller's modules: 3-vectors on the hot path."""
from __future__ import annotations

import math

import numpy as np

from .errors import ControllerError

__all__ = ["vec3", "floats3"]

_isfinite = math.isfinite
_F64 = np.dtype(np.float64)


def vec3(value, what: str) -> np.ndarray:
    """``value`` as a new float array of shape (3,), all finite; else ControllerError ``"<what>, got <value>"``."""
    if type(value) is np.ndarray and value.dtype is _F64 and value.shape == (3,):
        a = value.copy()  # what np.array(value, dtype=float).reshape(-1) gives, faster
    else:
        a = np.array(value, dtype=float).reshape(-1)
        if a.shape != (3,):
            raise ControllerError(f"{what}, got {value!r}")
    x, y, z = a.tolist()  # three math.isfinite calls cost less than np.all(np.isfinite(a))
    if not (_isfinite(x) and _isfinite(y) and _isfinite(z)):
        raise ControllerError(f"{what}, got {value!r}")
    return a


def floats3(value, what: str) -> list[float]:
    """``vec3(value, what)`` as a list of 3 Python floats (no array made on the fast path)."""
    if type(value) is np.ndarray and value.dtype is _F64 and value.shape == (3,):
        v = value.tolist()
        x, y, z = v
        if _isfinite(x) and _isfinite(y) and _isfinite(z):
            return v
    return vec3(value, what).tolist()
