"""FMU wrapper of the milliAmpere plant as an FMI 3.0 co-simulation FMU (pythonfmu3).

Model ``MilliAmpere``, with the variables, units, parameters and dynamics of the FMI 2.0 ``fmu_milliampere``
(table: ``_fmu_vessels.MilliAmpereVessel``). Inside the FMU this file and its helpers are top-level modules in
``resources/`` (see ``_fmu_core``, ``_fmu3_base``).
"""
from __future__ import annotations

from pythonfmu3 import Fmi3Slave

try:
    from ._fmu3_base import VesselSlave3
    from ._fmu_vessels import MilliAmpereVessel
except ImportError:  # flat inside the FMU
    from _fmu3_base import VesselSlave3
    from _fmu_vessels import MilliAmpereVessel

__all__ = ["MilliAmpere"]


class MilliAmpere(MilliAmpereVessel, VesselSlave3, Fmi3Slave):  # Fmi3Slave named for pythonfmu3's loader
    """milliAmpere plant, FMI 3.0."""
