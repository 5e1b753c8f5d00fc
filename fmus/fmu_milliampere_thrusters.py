"""FMU wrapper of milliAmpere's thruster dynamics (pythonfmu, FMI 2.0 co-simulation); see ``_fmu_thrusters`` and
``thruster_dynamics``.

Model ``MilliAmpereThrusters``. Value references (= ModelVariables index - 1):
inputs 0-3 ``fx1_cmd fy1_cmd fx2_cmd fy2_cmd`` (N, body frame, start 0), 4-5 ``health1 health2`` (1, start 1,
clipped to [0, 1]); outputs 6-9 ``fx1 fy1 fx2 fy2`` (N, delivered); parameters 10 ``T_thrust`` (s, 0 = no lag),
11 ``f_max`` (N, limit of |(fx, fy)| per thruster, default 500 from ``data/milliampere.toml``), 12 ``f_rate_max``
(N/s, default 1e12 = unlimited). Output ``fxj``/``fyj`` depends on ``fxj_cmd fyj_cmd healthj``.

Inside the FMU this file and its helpers are top-level modules in ``resources/``.
"""
from __future__ import annotations

try:
    from ._fmu_component import ComponentSlave, hold_module_globals
    from ._fmu_thrusters import MilliAmpereThrusterBank
except ImportError:  # flat inside the FMU
    from _fmu_component import ComponentSlave, hold_module_globals
    from _fmu_thrusters import MilliAmpereThrusterBank

hold_module_globals(globals())  # pythonfmu 0.7 refcount bug, see _fmu_component

__all__ = ["MilliAmpereThrusters"]


class MilliAmpereThrusters(MilliAmpereThrusterBank, ComponentSlave):
    """milliAmpere thruster dynamics, FMI 2.0."""
