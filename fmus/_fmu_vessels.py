"""Berth's vessel plants, FMI-version neutral: each vessel's variable table (unit next to description), its
plant model and its initial state. ``fmu_<vessel>.py`` (FMI 2.0) and ``fmu_<vessel>3.py`` (FMI 3.0) put one of
these mixins in front of their FMI adapter; see ``_fmu_core`` for the slave logic.
"""
from __future__ import annotations

import numpy as np

try:
    from . import milliampere as _milliampere
    from . import northern_clipper as _northern_clipper
except ImportError:  # flat inside the FMU
    import milliampere as _milliampere
    import northern_clipper as _northern_clipper

__all__ = ["MilliAmpereVessel", "NorthernClipperVessel"]

_POSE_VELOCITY = (
    ("x", "x0", 0.0, "m", "North position x (m, NED)"),
    ("y", "y0", 0.0, "m", "East position y (m, NED)"),
    ("psi", "psi0", 0.0, "rad", "Heading psi (rad, from north, not wrapped)"),
    ("u", "u0", 0.0, "m/s", "Surge velocity u (m/s, body frame, over ground)"),
    ("v", "v0", 0.0, "m/s", "Sway velocity v (m/s, body frame, over ground)"),
    ("r", "r0", 0.0, "rad/s", "Yaw rate r (rad/s)"),
)


class MilliAmpereVessel:
    """milliAmpere plant: simulation model 3.2.1-3.2.3 with thrust 3.2.9-3.2.10 and an ocean current."""

    VESSEL = "milliampere"
    DESCRIPTION = "milliAmpere 3-DOF plant (Pedersen 2019 simulation model), Berth"
    STATE = _POSE_VELOCITY
    INPUTS = {
        "fx1": ("N", "Forward thruster force, body x (N); |(fx1, fy1)| saturates at f_max"),
        "fy1": ("N", "Forward thruster force, body y (N)"),
        "fx2": ("N", "Aft thruster force, body x (N); |(fx2, fy2)| saturates at f_max"),
        "fy2": ("N", "Aft thruster force, body y (N)"),
    }

    def _make_model(self, current_speed: float, current_direction: float):
        return _milliampere.MilliAmpereModel(self._p, current_speed, current_direction)


class NorthernClipperVessel:
    """Northern Clipper plant: 3.2.11-3.2.17 with rate- and range-limited azimuths and an ocean current."""

    VESSEL = "northern_clipper"
    DESCRIPTION = "Northern Clipper 3-DOF plant (Fossen's supply vessel) with azimuth dynamics, Berth"
    STATE = _POSE_VELOCITY + (
        ("alpha1_actual", "alpha1_0", 0.0, "rad", "Actual angle of azimuth thruster 1 (rad, in [-80, 260] deg)"),
        ("alpha2_actual", "alpha2_0", 0.0, "rad", "Actual angle of azimuth thruster 2 (rad, in [-260, 80] deg)"),
    )
    INPUTS = {
        "f1": ("N", "Azimuth thruster 1 force (N), clipped to [f_min, f_max]"),
        "f2": ("N", "Azimuth thruster 2 force (N), clipped to [f_min, f_max]"),
        "f3": ("N", "Bow tunnel thruster force, body y (N), clipped to [f_min, f_max]"),
        "alpha1": ("rad", "Commanded angle of azimuth thruster 1 (rad); reached at <= alpha_rate_max along the "
                          "legal arc"),
        "alpha2": ("rad", "Commanded angle of azimuth thruster 2 (rad); reached at <= alpha_rate_max along the "
                          "legal arc"),
    }

    def _make_model(self, current_speed: float, current_direction: float):
        return _northern_clipper.NorthernClipperModel(self._p, current_speed, current_direction)

    def _initial_state(self) -> np.ndarray:
        state = super()._initial_state()
        for j in (0, 1):
            state[6 + j] = _northern_clipper.legal_angle(state[6 + j], self._p.alpha_min[j], self._p.alpha_max[j])
        return state
