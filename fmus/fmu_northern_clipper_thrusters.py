"""FMU wrapper of Northern Clipper's thruster dynamics (pythonfmu, FMI 2.0 co-simulation); see ``_fmu_thrusters``
and ``thruster_dynamics``.

Model ``NorthernClipperThrusters``. Value references (= ModelVariables index - 1):
inputs 0-2 ``f1_cmd f2_cmd f3_cmd`` (N), 3-4 ``alpha1_cmd alpha2_cmd`` (rad), 5-7 ``health1 health2 health3``
(1, start 1, clipped to [0, 1]); outputs 8-10 ``f1 f2 f3`` (N, delivered), 11-12 ``alpha1 alpha2`` (rad);
parameters 13 ``T_thrust`` (s, 0 = no lag), 14 ``f_rate_max`` (N/s, 1e12 = unlimited), 15-20 ``f1_min f1_max
f2_min f2_max f3_min f3_max`` (N, defaults from ``data/northern_clipper.toml``: 0/2e5, 0/2e5, -1e5/1e5), 21
``alpha_rate_max`` (rad/s, 1e12 = pass through). A failed azimuth (health 0) delivers no force and holds its angle.

Inside the FMU this file and its helpers are top-level modules in ``resources/``.
"""
from __future__ import annotations

try:
    from ._fmu_component import ComponentSlave, hold_module_globals
    from ._fmu_thrusters import NorthernClipperThrusterBank
except ImportError:  # flat inside the FMU
    from _fmu_component import ComponentSlave, hold_module_globals
    from _fmu_thrusters import NorthernClipperThrusterBank

hold_module_globals(globals())  # pythonfmu 0.7 refcount bug, see _fmu_component

__all__ = ["NorthernClipperThrusters"]


class NorthernClipperThrusters(NorthernClipperThrusterBank, ComponentSlave):
    """Northern Clipper thruster dynamics, FMI 2.0."""
