"""FMU wrapper of the Northern Clipper plant (pythonfmu, FMI 2.0 co-simulation); dynamics in ``northern_clipper``.

Model ``NorthernClipper``. Inputs ``f1, f2, f3`` (N; stern azimuths 1, 2 and the bow tunnel thruster 3) and
``alpha1, alpha2`` (commanded azimuth angles, rad); outputs ``x, y, psi`` (m, m, rad, NED; psi not wrapped),
``u, v, r`` (m/s, m/s, rad/s, body frame) and ``alpha1_actual, alpha2_actual`` (rad, on the legal arcs);
parameters ``x0, y0, psi0, u0, v0, r0, alpha1_0, alpha2_0`` (initial state), ``current_speed`` (m/s),
``current_direction`` (rad, NED direction the current flows towards) and ``h_int`` (internal RK4 step, s).

Inside the FMU this file and its helpers are top-level modules in ``resources/`` (see ``_fmu_base``).
"""
from __future__ import annotations

import numpy as np

try:
    from . import northern_clipper as _dynamics
    from ._fmu_base import VesselSlave, hold_module_globals
except ImportError:  # flat inside the FMU
    import northern_clipper as _dynamics
    from _fmu_base import VesselSlave, hold_module_globals

hold_module_globals(globals())  # pythonfmu 0.7 refcount bug, see _fmu_base

__all__ = ["NorthernClipper"]


class NorthernClipper(VesselSlave):
    """Northern Clipper plant: 3.2.11-3.2.17 with rate- and range-limited azimuths and an ocean current."""

    VESSEL = "northern_clipper"
    STATE = (
        ("x", "x0", 0.0, "North position x (m, NED)"),
        ("y", "y0", 0.0, "East position y (m, NED)"),
        ("psi", "psi0", 0.0, "Heading psi (rad, from north, not wrapped)"),
        ("u", "u0", 0.0, "Surge velocity u (m/s, body frame, over ground)"),
        ("v", "v0", 0.0, "Sway velocity v (m/s, body frame, over ground)"),
        ("r", "r0", 0.0, "Yaw rate r (rad/s)"),
        ("alpha1_actual", "alpha1_0", 0.0, "Actual angle of azimuth thruster 1 (rad, in [-80, 260] deg)"),
        ("alpha2_actual", "alpha2_0", 0.0, "Actual angle of azimuth thruster 2 (rad, in [-260, 80] deg)"),
    )
    INPUT_DESCRIPTIONS = {
        "f1": "Azimuth thruster 1 force (N), clipped to [f_min, f_max]",
        "f2": "Azimuth thruster 2 force (N), clipped to [f_min, f_max]",
        "f3": "Bow tunnel thruster force, body y (N), clipped to [f_min, f_max]",
        "alpha1": "Commanded angle of azimuth thruster 1 (rad); reached at <= alpha_rate_max along the legal arc",
        "alpha2": "Commanded angle of azimuth thruster 2 (rad); reached at <= alpha_rate_max along the legal arc",
    }

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = "Northern Clipper 3-DOF plant (Fossen's supply vessel) with azimuth dynamics, Berth"

    def _make_model(self, current_speed: float, current_direction: float):
        return _dynamics.NorthernClipperModel(self._p, current_speed, current_direction)

    def _initial_state(self) -> np.ndarray:
        state = super()._initial_state()
        for j in (0, 1):
            state[6 + j] = _dynamics.legal_angle(state[6 + j], self._p.alpha_min[j], self._p.alpha_max[j])
        return state
