"""pythonfmu (FMI 2.0 co-simulation) base of Berth's non-vessel plant FMUs (``Environment``, the thruster FMUs).

``ComponentSlave`` registers a class-level variable table (``VARIABLES``: inputs, then outputs, then parameters;
the value reference of a variable is its position, its ModelVariables index that plus 1), keeps every value and
the subclass's internal state in the FMU state (get/set/serialize), and turns a non-finite input or result into
a failed doStep with a logged message (``do_step`` returns False: Discard, as ``_fmu_core.VesselCore.do_step``)
and the outputs of the last good step, never NaN outputs; a bad or non-finite parameter fails
exitInitializationMode (logged; pythonfmu reports it as fatal).

Outputs are ``initial="calculated"``: they are a function of time, the inputs and the parameters, computed by the
subclass's ``_outputs_at_start`` (at initialization: evaluated afresh on every get while in initialization mode,
so they reflect the inputs and parameters set there, and fixed at exitInitializationMode) and ``_step`` (doStep(t,
h) computes them for t + h from the inputs present). ``to_xml`` adds what pythonfmu 0.7 does not write: the units
(``<UnitDefinitions>`` and each ``<Real>``'s ``unit``, as ``_fmu_base``), the output dependencies
(``ModelStructure/Outputs``, ``OUTPUT_DEPENDENCIES``: the inputs each output depends on, FMI 2.0 ``dependencies``
= 1-based ModelVariables indices, ``""`` = none) and ``ModelStructure/InitialUnknowns`` (the same inputs plus the
parameters the output's initial value depends on, ``INITIAL_DEPENDENCIES``).

pythonfmu 0.7 makes every exception a slave raises a fatal status and then mishandles the references of the
freed instance (see ``_hold_for_fatal``): the slave raises only where the FMI call must fail (bad parameters at
exitInitializationMode, a foreign FMU state) and holds those references first; doStep never raises.

This module imports only the standard library and pythonfmu (no numpy, no vessel modules), so an FMU built on it
stages just its own files. Inside an FMU it is a top-level module in ``resources/`` (see FACTS.md).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar, Mapping
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

__all__ = ["UNITS", "DEFAULT_EXPERIMENT", "Var", "ComponentSlave", "hold_module_globals"]

UNITS: Mapping[str, Mapping[str, int]] = {
    "1": {},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N/s": {"kg": 1, "m": 1, "s": -3},
    "m": {"m": 1},
    "m2": {"m": 2},
    "kg/m3": {"kg": 1, "m": -3},
    "rad": {"rad": 1},
    "m/s": {"m": 1, "s": -1},
    "rad/s": {"rad": 1, "s": -1},
    "s": {"s": 1},
}
"""Every unit a component variable may carry -> SI base-unit exponents (factor 1, offset 0); the vessel units
are those of ``_fmu_core.UNITS``, ``1`` is dimensionless."""

DEFAULT_EXPERIMENT = {"startTime": 0, "stopTime": 600, "stepSize": 0.1}
"""As the vessels' (``_fmu_core.DEFAULT_EXPERIMENT``)."""

_HELD_GLOBALS: list[dict] = []
_HELD_AFTER_FATAL: list[tuple] = []


def hold_module_globals(namespace: dict) -> None:
    """The pythonfmu 0.7 refcount work-around of ``_fmu_base.hold_module_globals`` (which this module does not
    import, to stay free of the vessel modules): call as ``hold_module_globals(globals())`` in every slave script."""
    _HELD_GLOBALS.append(namespace)


@dataclass(frozen=True)
class Var:
    """One Real FMU variable."""

    name: str
    causality: str
    """``input``, ``output`` or ``parameter``."""
    unit: str
    """Key of ``UNITS``."""
    start: float
    """Start value (inputs, parameters); the value before initialization (outputs)."""
    description: str


_CAUSALITY = {
    "input": dict(causality=Fmi2Causality.input, variability=Fmi2Variability.continuous),
    "output": dict(causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                   initial=Fmi2Initial.calculated),
    "parameter": dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                      initial=Fmi2Initial.exact),
}


def unit_definitions(units) -> Element:
    """``<UnitDefinitions>`` of ``units`` (names of ``UNITS``), each an SI ``<BaseUnit>``."""
    element = Element("UnitDefinitions")
    for name in units:
        SubElement(SubElement(element, "Unit", name=name), "BaseUnit",
                   {base: str(exponent) for base, exponent in UNITS[name].items()})
    return element


class ComponentSlave(Fmi2Slave):
    """FMI 2.0 co-simulation slave with a fixed table of Real variables; subclasses set the class attributes and
    implement ``_outputs_at_start``, ``_step`` and, if they keep any, ``_reset_internal``."""

    DESCRIPTION: ClassVar[str]
    VARIABLES: ClassVar[tuple[Var, ...]]
    """Inputs, then outputs, then parameters (``_variables`` may compute the table per instance instead)."""
    OUTPUT_DEPENDENCIES: ClassVar[Mapping[str, tuple[str, ...]]]
    """Output name -> the inputs it depends on (ModelStructure/Outputs)."""
    INITIAL_DEPENDENCIES: ClassVar[Mapping[str, tuple[str, ...]]]
    """Output name -> the inputs and parameters its initial value depends on (ModelStructure/InitialUnknowns)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = self.DESCRIPTION
        self.default_experiment = DefaultExperiment(
            start_time=DEFAULT_EXPERIMENT["startTime"], stop_time=DEFAULT_EXPERIMENT["stopTime"],
            step_size=DEFAULT_EXPERIMENT["stepSize"])
        self._table = tuple(self._variables())
        self._check_table()
        self._inputs, self._parameters = self._names("input"), self._names("parameter")
        self._v: dict[str, float] = {var.name: float(var.start) for var in self._table}
        self._time = 0.0
        self._mode = "instantiated"  # -> "initialization" -> "step"
        self._internal: dict[str, Any] = {}
        for var in self._table:
            getter = ((lambda name=var.name: self._get_output(name)) if var.causality == "output"
                      else (lambda name=var.name: self._v[name]))
            setter = None if var.causality == "output" else (
                lambda value, name=var.name: self._v.__setitem__(name, float(value)))
            self.register_variable(Real(var.name, description=var.description, getter=getter, setter=setter,
                                        **_CAUSALITY[var.causality]))
        try:  # outputs before initialization: those of the default inputs and parameters
            self._commit(*self._outputs_at_start(self._time))
        except ValueError:
            pass

    # --- hooks of the subclass ----------------------------------------------------------------------------
    def _variables(self) -> tuple[Var, ...]:
        """The variable table (default ``VARIABLES``); called once the pythonfmu slave (``resources``) is set up."""
        return self.VARIABLES

    def _outputs_at_start(self, t: float) -> tuple[dict[str, float], dict[str, Any]]:
        """(outputs, internal state) at the start time ``t`` from the present inputs and parameters; raises
        ValueError naming a bad parameter."""
        raise NotImplementedError

    def _step(self, t: float, h: float) -> tuple[dict[str, float], dict[str, Any]]:
        """(outputs, internal state) at ``t + h`` from the internal state, inputs and parameters at ``t``; must not
        change ``self``; raises ValueError to refuse the step."""
        raise NotImplementedError

    # --- helpers --------------------------------------------------------------------------------------------
    def _names(self, causality: str) -> tuple[str, ...]:
        return tuple(v.name for v in self._table if v.causality == causality)

    def _check_table(self) -> None:
        names = [v.name for v in self._table]
        order = [v.causality for v in self._table]
        if len(set(names)) != len(names) or order != sorted(order, key=("input", "output", "parameter").index):
            raise ValueError(f"{type(self).__name__}.VARIABLES: names must be unique, inputs before outputs before "
                             f"parameters")
        unknown = sorted({v.unit for v in self._table} - set(UNITS))
        if unknown:
            raise ValueError(f"{type(self).__name__}: unit(s) {unknown} not in _fmu_component.UNITS")
        outputs = set(self._names("output"))
        for table, allowed in ((self.OUTPUT_DEPENDENCIES, set(self._names("input"))),
                               (self.INITIAL_DEPENDENCIES, set(self._names("input")) | set(self._names("parameter")))):
            if set(table) != outputs or not all(set(deps) <= allowed for deps in table.values()):
                raise ValueError(f"{type(self).__name__}: bad dependency table {dict(table)}")

    def _get_output(self, name: str) -> float:
        if self._mode == "initialization":
            # Inputs and parameters may still change: the outputs at the start time follow them.
            try:
                self._commit(*self._outputs_at_start(self._time))
            except Exception:  # never an exception into pythonfmu (see _hold_for_fatal)
                pass  # reported at exitInitializationMode
        return self._v[name]

    def _commit(self, outputs: Mapping[str, float], internal: Mapping[str, Any]) -> None:
        self._v.update(outputs)
        self._internal = dict(internal)

    def _fail(self, message: str) -> bool:
        self.log(message, Fmi2Status.error)
        return False

    def _hold_for_fatal(self) -> None:
        # pythonfmu 0.7 turns an exception into status fatal and releases its references to the slave class,
        # the instance and its log queue, then releases them a second time at fmi2FreeInstance (its
        # handle_py_exception and destructor both call cleanPyObject): without one extra reference each, freeing
        # the failed instance corrupts the interpreter and the next instantiation segfaults. Leaks one instance.
        _HELD_AFTER_FATAL.append((type(self), self, self.log_queue))

    # --- life cycle ---------------------------------------------------------------------------------------
    def setup_experiment(self, start_time: float, stop_time: float | None, tolerance: float | None) -> None:
        self._time = float(start_time)

    def enter_initialization_mode(self) -> None:
        self._mode = "initialization"

    def exit_initialization_mode(self) -> None:
        try:
            for name in self._inputs + self._parameters:
                if not math.isfinite(self._v[name]):
                    raise ValueError(f"{self.modelName}: {name} = {self._v[name]!r} is not finite")
            outputs, internal = self._outputs_at_start(self._time)
            self._check_outputs(outputs, f"at initialization (t = {self._time:g} s)")
        except ValueError as exc:  # initialization fails; the log says why
            self._fail(f"{self.modelName}: initialization failed: {exc}")
            self._hold_for_fatal()
            raise
        self._commit(outputs, internal)
        self._mode = "step"

    def _check_outputs(self, outputs: Mapping[str, float], when: str) -> None:
        bad = {name: value for name, value in outputs.items() if not math.isfinite(value)}
        if bad:
            raise ValueError(f"{self.modelName}: non-finite output(s) {bad} {when}")

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._mode != "step":
            return self._fail(f"{self.modelName}: doStep at t = {current_time:g} s before initialization")
        for name in self._inputs:
            value = self._v[name]
            if not math.isfinite(value):
                return self._fail(f"{self.modelName}: input {name} = {value!r} at t = {current_time:g} s is not "
                                  f"finite; the step was refused and the outputs kept")
        if not (math.isfinite(step_size) and step_size >= 0.0):
            return self._fail(f"{self.modelName}: doStep at t = {current_time:g} s with step size {step_size!r}")
        try:
            outputs, internal = self._step(float(current_time), float(step_size))
            self._check_outputs(outputs, f"in the step from t = {current_time:g} s")
        except Exception as exc:  # never an exception into pythonfmu (see _hold_for_fatal): Discard instead
            return self._fail(f"{self.modelName}: doStep at t = {current_time:g} s refused: {exc}")
        self._commit(outputs, internal)
        self._time = float(current_time) + float(step_size)
        return True

    # --- FMU state ----------------------------------------------------------------------------------------
    def _get_fmu_state(self) -> dict[str, Any]:
        # JSON-compatible, so serializing the FMU state works too.
        return {"time": self._time, "mode": self._mode, "values": dict(self._v), "internal": dict(self._internal)}

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        try:
            values = {name: float(state["values"][name]) for name in self._v}
            time, mode, internal = float(state["time"]), str(state["mode"]), dict(state["internal"])
        except Exception as exc:  # not a state of this FMU: fatal, as pythonfmu makes every exception
            self._fail(f"{self.modelName}: setFMUstate: not a state of this FMU ({exc!r})")
            self._hold_for_fatal()
            raise
        self._time, self._mode, self._v, self._internal = time, mode, values, internal

    # --- model description --------------------------------------------------------------------------------
    def to_xml(self, model_options: dict[str, str] | None = None) -> Element:
        root = super().to_xml({} if model_options is None else model_options)
        index = {var.name: i + 1 for i, var in enumerate(self._table)}
        units = {var.name: var.unit for var in self._table}
        for scalar in root.find("ModelVariables"):
            scalar.find("Real").set("unit", units[scalar.get("name")])
        root.insert(list(root).index(root.find("CoSimulation")) + 1,
                    unit_definitions(dict.fromkeys(var.unit for var in self._table)))

        def deps(names) -> str:
            return " ".join(str(i) for i in sorted(index[n] for n in names))

        structure = root.find("ModelStructure")
        outputs = structure.find("Outputs")
        by_index = {var_index: name for name, var_index in index.items()}
        for unknown in outputs:
            unknown.set("dependencies", deps(self.OUTPUT_DEPENDENCIES[by_index[int(unknown.get("index"))]]))
        initial = SubElement(structure, "InitialUnknowns")
        for name in sorted(self._names("output"), key=index.get):
            SubElement(initial, "Unknown", index=str(index[name]), dependencies=deps(self.INITIAL_DEPENDENCIES[name]))
        return root
