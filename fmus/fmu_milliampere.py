"""FMU wrapper of the milliAmpere plant (pythonfmu, FMI 2.0 co-simulation); dynamics in ``milliampere``.

Model ``MilliAmpere``. Inputs ``fx1, fy1, fx2, fy2`` (N, body frame; thruster 1 forward at x = +1.8 m,
thruster 2 aft), ``current_speed`` (m/s), ``current_direction`` (rad, NED direction the current flows towards)
and ``X_ext, Y_ext, N_ext`` (N, N, N.m: external body-frame force and moment, added to the thrust); outputs
``x, y, psi`` (m, m, rad, NED; psi not wrapped) and ``u, v, r`` (m/s, m/s, rad/s, body frame), none depending
directly on an input; parameters ``x0, y0, psi0, u0, v0, r0`` (initial state) and ``h_int`` (internal RK4
step, s). The variable table with
units is ``_fmu_vessels.MilliAmpereVessel``; ``fmu_milliampere3`` is the same plant as an FMI 3.0 FMU.

``MilliAmpereAlt`` (built by ``fmus.build`` from a two-line subclass) is the same plant with every variable
renamed by ``ALT_NAMES``; it exists to test that a scenario swaps FMUs through its port mapping alone.

Inside the FMU this file and its helpers are top-level modules in ``resources/`` (see ``_fmu_core``).
"""
from __future__ import annotations

try:
    from ._fmu_base import VesselSlave, hold_module_globals
    from ._fmu_vessels import MilliAmpereVessel
except ImportError:  # flat inside the FMU
    from _fmu_base import VesselSlave, hold_module_globals
    from _fmu_vessels import MilliAmpereVessel

hold_module_globals(globals())  # pythonfmu 0.7 refcount bug, see _fmu_base

__all__ = ["ALT_NAMES", "MilliAmpere"]

ALT_NAMES = {
    "fx1": "thrust_fwd_x", "fy1": "thrust_fwd_y", "fx2": "thrust_aft_x", "fy2": "thrust_aft_y",
    "x": "north", "y": "east", "psi": "heading", "u": "surge", "v": "sway", "r": "yaw_rate",
    "x0": "north0", "y0": "east0", "psi0": "heading0", "u0": "surge0", "v0": "sway0", "r0": "yaw_rate0",
    "current_speed": "stream_speed", "current_direction": "stream_direction", "h_int": "internal_step",
    "X_ext": "ext_surge_force", "Y_ext": "ext_sway_force", "N_ext": "ext_yaw_moment",
}
"""Canonical variable name -> variable name in the ``MilliAmpereAlt`` FMU."""


class MilliAmpere(MilliAmpereVessel, VesselSlave):
    """milliAmpere plant, FMI 2.0."""
