"""An FMI 1.0 co-simulation milliAmpere shaped like another tool's export: model ``Ferry1``, dotted names,
engineering units (kN, deg, knot), no internal-step parameter. Built from Berth's native C plant
(``fmus.native.build.build_native_fmu``), so its dynamics are exactly the native ``MilliAmpere``'s.

FMI 1.0 declares units by name only; the conversion to SI (``SI = factor * value + offset``) is in ``UNITS``.
"""
from __future__ import annotations

import math
from pathlib import Path

from fmus.native.build import build_native_fmu

__all__ = ["MODEL_NAME", "NAMES", "UNITS", "build_fmi1_plant"]

MODEL_NAME = "Ferry1"

NAMES = {
    "fx1": "propulsion.fwd.fx", "fy1": "propulsion.fwd.fy", "fx2": "propulsion.aft.fx", "fy2": "propulsion.aft.fy",
    "x": "nav.north", "y": "nav.east", "psi": "nav.heading", "u": "nav.surge", "v": "nav.sway", "r": "nav.yawRate",
    "x0": "start.north", "y0": "start.east", "psi0": "start.heading", "u0": "start.surge", "v0": "start.sway",
    "r0": "start.yawRate", "current_speed": "sea.current.speed", "current_direction": "sea.current.direction",
    "h_int": None,  # not exposed: the plant integrates with its fixed 0.01 s
}
"""Berth's canonical variable name -> Ferry1 variable name (None: not in the FMU)."""

_KN = ("kN", 1000.0, 0.0)
_DEG = ("deg", math.pi / 180.0, 0.0)
_KNOT = ("knot", 1852.0 / 3600.0, 0.0)
_DEG_S = ("deg/s", math.pi / 180.0, 0.0)
_M = ("m", 1.0, 0.0)

UNITS = {
    "fx1": _KN, "fy1": _KN, "fx2": _KN, "fy2": _KN,
    "x": _M, "y": _M, "psi": _DEG, "u": _KNOT, "v": _KNOT, "r": _DEG_S,
    "x0": _M, "y0": _M, "psi0": _DEG, "u0": _KNOT, "v0": _KNOT, "r0": _DEG_S,
    "current_speed": _KNOT, "current_direction": _DEG,
}
"""Canonical name -> (unit name, factor, offset) with SI = factor * value + offset."""


def build_fmi1_plant(dest: Path) -> Path:
    """Build ``<dest>/Ferry1.fmu`` (FMI 1.0 co-simulation stand-alone) and return its path; needs gcc."""
    return build_native_fmu("milliampere", 1, Path(dest) / f"{MODEL_NAME}.fmu", model_name=MODEL_NAME,
                            names=NAMES, units=UNITS,
                            description="Ferry1 passenger ferry (milliAmpere), FMI 1.0 co-simulation export")
