"""FMU wrapper of the milliAmpere plant (pythonfmu, FMI 2.0 co-simulation); dynamics in ``milliampere``.

Model ``MilliAmpere``. Inputs ``fx1, fy1, fx2, fy2`` (N, body frame; thruster 1 forward at x = +1.8 m,
thruster 2 aft); outputs ``x, y, psi`` (m, m, rad, NED; psi not wrapped) and ``u, v, r`` (m/s, m/s, rad/s, body
frame); parameters ``x0, y0, psi0, u0, v0, r0`` (initial state), ``current_speed`` (m/s), ``current_direction``
(rad, NED direction the current flows towards) and ``h_int`` (internal RK4 step, s).

``MilliAmpereAlt`` (built by ``fmus.build`` from a two-line subclass) is the same plant with every variable
renamed by ``ALT_NAMES``; it exists to test that a scenario swaps FMUs through its port mapping alone.

Inside the FMU this file and its helpers are top-level modules in ``resources/`` (see ``_fmu_base``).
"""
from __future__ import annotations

try:
    from . import milliampere as _dynamics
    from ._fmu_base import VesselSlave, hold_module_globals
except ImportError:  # flat inside the FMU
    import milliampere as _dynamics
    from _fmu_base import VesselSlave, hold_module_globals

hold_module_globals(globals())  # pythonfmu 0.7 refcount bug, see _fmu_base

__all__ = ["ALT_NAMES", "MilliAmpere"]

ALT_NAMES = {
    "fx1": "thrust_fwd_x", "fy1": "thrust_fwd_y", "fx2": "thrust_aft_x", "fy2": "thrust_aft_y",
    "x": "north", "y": "east", "psi": "heading", "u": "surge", "v": "sway", "r": "yaw_rate",
    "x0": "north0", "y0": "east0", "psi0": "heading0", "u0": "surge0", "v0": "sway0", "r0": "yaw_rate0",
    "current_speed": "stream_speed", "current_direction": "stream_direction", "h_int": "internal_step",
}
"""Canonical variable name -> variable name in the ``MilliAmpereAlt`` FMU."""


class MilliAmpere(VesselSlave):
    """milliAmpere plant: simulation model 3.2.1-3.2.3 with thrust 3.2.9-3.2.10 and an ocean current."""

    VESSEL = "milliampere"
    STATE = (
        ("x", "x0", 0.0, "North position x (m, NED)"),
        ("y", "y0", 0.0, "East position y (m, NED)"),
        ("psi", "psi0", 0.0, "Heading psi (rad, from north, not wrapped)"),
        ("u", "u0", 0.0, "Surge velocity u (m/s, body frame, over ground)"),
        ("v", "v0", 0.0, "Sway velocity v (m/s, body frame, over ground)"),
        ("r", "r0", 0.0, "Yaw rate r (rad/s)"),
    )
    INPUT_DESCRIPTIONS = {
        "fx1": "Forward thruster force, body x (N); |(fx1, fy1)| saturates at f_max",
        "fy1": "Forward thruster force, body y (N)",
        "fx2": "Aft thruster force, body x (N); |(fx2, fy2)| saturates at f_max",
        "fy2": "Aft thruster force, body y (N)",
    }

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = "milliAmpere 3-DOF plant (Pedersen 2019 simulation model), Berth"

    def _make_model(self, current_speed: float, current_direction: float):
        return _dynamics.MilliAmpereModel(self._p, current_speed, current_direction)
