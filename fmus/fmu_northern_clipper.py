"""FMU wrapper of the Northern Clipper plant (pythonfmu, FMI 2.0 co-simulation); dynamics in ``northern_clipper``.

Model ``NorthernClipper``. Inputs ``f1, f2, f3`` (N; stern azimuths 1, 2 and the bow tunnel thruster 3),
``alpha1, alpha2`` (commanded azimuth angles, rad), ``current_speed`` (m/s), ``current_direction`` (rad, NED
direction the current flows towards) and ``X_ext, Y_ext, N_ext`` (N, N, N.m: external body-frame force and
moment, added to the thrust); outputs ``x, y, psi`` (m, m, rad, NED; psi not wrapped), ``u, v, r`` (m/s, m/s,
rad/s, body frame) and ``alpha1_actual, alpha2_actual`` (rad, on the legal arcs), none depending directly on an
input; parameters ``x0, y0, psi0, u0, v0, r0, alpha1_0, alpha2_0`` (initial state) and ``h_int`` (internal RK4
step, s). The
variable table with units is ``_fmu_vessels.NorthernClipperVessel``; ``fmu_northern_clipper3`` is the same
plant as an FMI 3.0 FMU.

Inside the FMU this file and its helpers are top-level modules in ``resources/`` (see ``_fmu_core``).
"""
from __future__ import annotations

try:
    from ._fmu_base import VesselSlave, hold_module_globals
    from ._fmu_vessels import NorthernClipperVessel
except ImportError:  # flat inside the FMU
    from _fmu_base import VesselSlave, hold_module_globals
    from _fmu_vessels import NorthernClipperVessel

hold_module_globals(globals())  # pythonfmu 0.7 refcount bug, see _fmu_base

__all__ = ["NorthernClipper"]


class NorthernClipper(NorthernClipperVessel, VesselSlave):
    """Northern Clipper plant, FMI 2.0."""
