"""The pythonfmu (FMI 2.0 co-simulation) adapter of Berth's vessel plant FMUs; the logic is in ``_fmu_core``.

``VesselSlave`` puts ``VesselCore`` in front of ``pythonfmu.Fmi2Slave``: it registers the core's variables as
``Real``s and logs through pythonfmu. pythonfmu 0.7 writes no units and no dependencies, so ``to_xml`` adds them
to the model description it builds: a ``<UnitDefinitions>`` element (after ``<CoSimulation>``, as the FMI 2.0
schema orders ``fmiModelDescription``'s children) with one ``<Unit>`` per unit used, the ``unit`` attribute of
each ``<Real>``, and ``dependencies=""`` on every output ``<Unknown>`` of ``<ModelStructure>``: every output is
a state, depending on no input directly (without the attribute a host must assume it depends on all of them,
an algebraic loop in any system that feeds an output back). The DefaultExperiment is pythonfmu's own.
"""
from __future__ import annotations

from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

try:
    from ._fmu_core import DEFAULT_EXPERIMENT, UNITS, Variable, VesselCore
except ImportError:  # flat inside the FMU
    from _fmu_core import DEFAULT_EXPERIMENT, UNITS, Variable, VesselCore

__all__ = ["VesselSlave", "hold_module_globals"]

_HELD_GLOBALS: list[dict] = []


def hold_module_globals(namespace: dict) -> None:
    """Work around a pythonfmu 0.7 refcount bug; call as ``hold_module_globals(globals())`` at the top level of
    every FMU slave script.

    At each instantiation the pythonfmu binary (``findClass``) re-executes the slave script with the module's
    dict as globals and then ``Py_DECREF``s that *borrowed* dict. Functions leaked by its class search usually
    keep the dict alive by accident, but a script whose classes define no functions (the generated
    ``MilliAmpereAlt``) loses its globals after one instance and the next instantiation segfaults. The
    re-execution runs this call too, so one reference is held per stolen one. (pythonfmu3 imports the script
    once with ``PyImport_ImportModule`` and needs no such call.)
    """
    _HELD_GLOBALS.append(namespace)


_CAUSALITY = {
    "input": dict(causality=Fmi2Causality.input, variability=Fmi2Variability.continuous),
    "output": dict(causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                   initial=Fmi2Initial.exact),
    "parameter": dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                      initial=Fmi2Initial.exact),
}


def unit_definitions(units) -> Element:
    """``<UnitDefinitions>`` of ``units`` (names of ``_fmu_core.UNITS``), each an SI ``<BaseUnit>``."""
    element = Element("UnitDefinitions")
    for name in units:
        SubElement(SubElement(element, "Unit", name=name), "BaseUnit",
                   {base: str(exponent) for base, exponent in UNITS[name].items()})
    return element


class VesselSlave(VesselCore, Fmi2Slave):
    """FMI 2.0 vessel plant slave; a vessel mixin (``_fmu_vessels``) goes in front of it."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.default_experiment = DefaultExperiment(**{
            "start_time": DEFAULT_EXPERIMENT["startTime"], "stop_time": DEFAULT_EXPERIMENT["stopTime"],
            "step_size": DEFAULT_EXPERIMENT["stepSize"]})

    def _register_real(self, var: Variable, getter, setter) -> None:
        self.register_variable(Real(var.name, description=var.description, getter=getter, setter=setter,
                                    **_CAUSALITY[var.causality]))

    def _log_error(self, message: str) -> None:
        self.log(message, Fmi2Status.error)

    def setup_experiment(self, start_time: float, stop_time: float | None, tolerance: float | None) -> None:
        self._time = float(start_time)

    def to_xml(self, model_options: dict[str, str] | None = None) -> Element:
        root = super().to_xml({} if model_options is None else model_options)
        variables = self.variables()
        units = {v.name: v.unit for v in variables}
        for scalar in root.find("ModelVariables"):
            scalar.find("Real").set("unit", units[scalar.get("name")])
        children = list(root)
        root.insert(children.index(root.find("CoSimulation")) + 1,
                    unit_definitions(dict.fromkeys(v.unit for v in variables)))
        for unknown in root.findall("ModelStructure/Outputs/Unknown"):
            unknown.set("dependencies", "")
        return root
