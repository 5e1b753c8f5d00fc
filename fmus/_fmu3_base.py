"""The pythonfmu3 (FMI 3.0 co-simulation) adapter of Berth's vessel plant FMUs; the logic is in ``_fmu_core``.

``VesselSlave3`` puts ``VesselCore`` in front of ``pythonfmu3.Fmi3Slave``: the core's variables become
``Float64``s with their ``unit`` (plus the independent variable ``time``, s, that FMI 3.0 requires), the units go to pythonfmu3's ``<UnitDefinitions>``, the DefaultExperiment is
pythonfmu3's own. The same variable names, causalities, units, parameters, dynamics and failure behaviour as
the FMI 2.0 FMUs, so the two step to the same floating-point trajectories. pythonfmu3 writes each output's
``<Output valueReference=".."/>`` without dependencies; ``to_xml`` adds ``dependencies=""`` (an empty list, which
the FMI 3.0 schema allows: the output depends on no input; every output is a state).

pythonfmu3's loader finds the slave class with a regular expression over the script's source: the class
statement itself must name ``Fmi3Slave`` among its bases (``class MilliAmpere(MilliAmpereVessel, VesselSlave3,
Fmi3Slave):``). It imports the script once per process (``PyImport_ImportModule``), so two FMUs must not share
a script name, and pythonfmu 0.7's refcount workaround (``hold_module_globals``) is not needed. pythonfmu3 and
pythonfmu are separate packages (``pythonfmu3``, ``pythonfmu``) and load side by side in one process.
"""
from __future__ import annotations

from pythonfmu3 import Fmi3Causality, Fmi3Initial, Fmi3Slave, Fmi3Status, Fmi3Variability, Float64
from pythonfmu3.default_experiment import DefaultExperiment
from pythonfmu3.unit import Unit

try:
    from ._fmu_core import DEFAULT_EXPERIMENT, UNITS, Variable, VesselCore
except ImportError:  # flat inside the FMU
    from _fmu_core import DEFAULT_EXPERIMENT, UNITS, Variable, VesselCore

__all__ = ["VesselSlave3"]

_CAUSALITY = {
    "input": dict(causality=Fmi3Causality.input, variability=Fmi3Variability.continuous),
    "output": dict(causality=Fmi3Causality.output, variability=Fmi3Variability.continuous,
                   initial=Fmi3Initial.exact),
    "parameter": dict(causality=Fmi3Causality.parameter, variability=Fmi3Variability.fixed,
                      initial=Fmi3Initial.exact),
}


class VesselSlave3(VesselCore, Fmi3Slave):
    """FMI 3.0 vessel plant slave; a vessel mixin (``_fmu_vessels``) goes in front of it."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        # FMI 3.0 requires exactly one independent variable; last, so the other value references are FMI 2's.
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous, unit="s",
                                       description="Simulation time (s)", getter=lambda: self._time))
        units = dict.fromkeys([v.unit for v in self.variables()] + ["s"])
        self.register_units([Unit(name, **UNITS[name]) for name in units])
        self.default_experiment = DefaultExperiment(
            start_time=DEFAULT_EXPERIMENT["startTime"], stop_time=DEFAULT_EXPERIMENT["stopTime"],
            step_size=DEFAULT_EXPERIMENT["stepSize"])

    def _register_real(self, var: Variable, getter, setter) -> None:
        self.register_variable(Float64(var.name, description=var.description, unit=var.unit, getter=getter,
                                       setter=setter, **_CAUSALITY[var.causality]))

    def _log_error(self, message: str) -> None:
        self.log(message, Fmi3Status.error)

    def to_xml(self, model_options: dict[str, str] | None = None):
        root = super().to_xml({} if model_options is None else model_options)
        for output in root.findall("ModelStructure/Output"):
            output.set("dependencies", "")
        return root
