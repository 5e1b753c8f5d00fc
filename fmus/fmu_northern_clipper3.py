"""FMU wrapper of the Northern Clipper plant as an FMI 3.0 co-simulation FMU (pythonfmu3).

Model ``NorthernClipper``, with the variables, units, parameters and dynamics of the FMI 2.0
``fmu_northern_clipper`` (table: ``_fmu_vessels.NorthernClipperVessel``). Inside the FMU this file and its
helpers are top-level modules in ``resources/`` (see ``_fmu_core``, ``_fmu3_base``).
"""
from __future__ import annotations

from pythonfmu3 import Fmi3Slave

try:
    from ._fmu3_base import VesselSlave3
    from ._fmu_vessels import NorthernClipperVessel
except ImportError:  # flat inside the FMU
    from _fmu3_base import VesselSlave3
    from _fmu_vessels import NorthernClipperVessel

__all__ = ["NorthernClipper"]


class NorthernClipper(NorthernClipperVessel, VesselSlave3, Fmi3Slave):  # Fmi3Slave named for pythonfmu3's loader
    """Northern Clipper plant, FMI 3.0."""
