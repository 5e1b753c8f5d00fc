"""The pythonfmu (FMI 2.0 co-simulation) wrapper shared by Berth's vessel plant FMUs.

A plant FMU holds dynamics only: inputs are the vessel's thruster commands (``params`` ``commands``), outputs the
plant state, parameters the initial state, the ocean current and the RK4 step. ``VesselSlave`` registers the
variables, keeps ALL internal state (integrator state, inputs, parameters, time) in the FMU state for
``fmi2GetFMUstate``/``fmi2SetFMUstate`` and their serialization, and turns a non-finite input or state into a
failed ``fmi2DoStep`` with a message, never a NaN output: ``do_step`` logs the reason at error level and returns
False, which pythonfmu reports as ``fmi2Discard`` (fmpy raises ``FMICallException``); the plant stays at the
start of the refused step, so the instance can be restored from a saved FMU state. A subclass names the vessel,
its plant model and its state; ``NAMES`` renames any variable (canonical name -> FMU variable name) without
touching the logic.

Imports: inside an FMU pythonfmu puts ``resources/`` first on ``sys.path`` and imports the wrapper script
top-level, so sibling modules (``params``, ``_fmu_base``, the dynamics) are imported flat there; from the
package (tests, build) they are imported relatively. ``params`` finds the vessel TOML in ``data/`` next to its
own file, which is where the FMU ships it (``resources/data/<vessel>.toml``); the slave reads the copy in its
own ``resources`` folder, because flat modules are cached per process and shared by every pythonfmu FMU loaded
in it (the first FMU to import ``params`` or a dynamics module provides it for all).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, ClassVar, Mapping

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status

try:
    from . import params as _params
except ImportError:  # flat inside the FMU
    import params as _params

__all__ = ["VesselSlave", "hold_module_globals"]

_HELD_GLOBALS: list[dict] = []


def hold_module_globals(namespace: dict) -> None:
    """Work around a pythonfmu 0.7 refcount bug; call as ``hold_module_globals(globals())`` at the top level of
    every FMU slave script.

    At each instantiation the pythonfmu binary (``findClass``) re-executes the slave script with the module's
    dict as globals and then ``Py_DECREF``s that *borrowed* dict. Functions leaked by its class search usually
    keep the dict alive by accident, but a script whose classes define no functions (the generated
    ``MilliAmpereAlt``) loses its globals after one instance and the next instantiation segfaults. The
    re-execution runs this call too, so one reference is held per stolen one.
    """
    _HELD_GLOBALS.append(namespace)


_COMMON_PARAMETERS = (
    ("current_speed", 0.0, "Ocean current speed Vc (m/s)"),
    ("current_direction", 0.0, "NED direction the current flows towards, beta_c (rad, 0 = north, pi/2 = east)"),
    ("h_int", 0.01, "Internal RK4 step (s), independent of the communication step"),
)


class VesselSlave(Fmi2Slave):
    """Base FMU slave of a vessel plant; subclasses set the class attributes below and ``_make_model``."""

    VESSEL: ClassVar[str]
    """Vessel name for ``params.load_vessel``."""
    STATE: ClassVar[tuple[tuple[str, str, float, str], ...]]
    """Per state component: (output name, initial-value parameter name, default, description with unit)."""
    INPUT_DESCRIPTIONS: ClassVar[Mapping[str, str]]
    """Description with unit of each command input (the vessel's ``commands``)."""
    NAMES: ClassVar[Mapping[str, str]] = {}
    """FMU variable name for a canonical name; canonical names not listed keep their name."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._p = _params.load_vessel(self.VESSEL, self._vessel_file())
        self._inputs = tuple(self._p.commands)
        self._par: dict[str, float] = {name: default for _, name, default, _ in self.STATE}
        self._par.update({name: default for name, default, _ in _COMMON_PARAMETERS})
        self._cmd = [0.0] * len(self._inputs)
        self._time = 0.0
        self._model = None
        self._state = self._initial_state()
        self._register()

    def _vessel_file(self) -> Path | None:
        """This FMU's own copy of the vessel TOML: flat modules are shared by every pythonfmu FMU in a process,
        so ``params.DATA_DIR`` may point into another (possibly deleted) FMU's resources folder."""
        if self.resources:
            path = Path(self.resources) / "data" / f"{self.VESSEL}.toml"
            if path.is_file():
                return path
        return None

    def _make_model(self, current_speed: float, current_direction: float):
        """The plant model (with ``advance(state, cmd, t_span, h_int)``) for the current parameters."""
        raise NotImplementedError

    def _initial_state(self) -> np.ndarray:
        """The plant state given by the initial-value parameters."""
        return np.array([self._par[name] for _, name, _, _ in self.STATE], dtype=float)

    def _fmu_name(self, canonical: str) -> str:
        return self.NAMES.get(canonical, canonical)

    def _register(self) -> None:
        names = [self._fmu_name(n) for n in self._inputs]
        names += [self._fmu_name(out) for out, _, _, _ in self.STATE]
        names += [self._fmu_name(n) for n in self._par]
        if len(set(names)) != len(names):
            raise ValueError(f"{type(self).__name__}.NAMES maps two variables to one name: {sorted(names)}")

        for i, name in enumerate(self._inputs):
            self.register_variable(Real(
                self._fmu_name(name), causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                description=self.INPUT_DESCRIPTIONS[name],
                getter=lambda i=i: self._cmd[i], setter=lambda value, i=i: self._cmd.__setitem__(i, float(value)),
            ))
        for i, (out, _, _, description) in enumerate(self.STATE):
            self.register_variable(Real(
                self._fmu_name(out), causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                initial=Fmi2Initial.exact, description=description, getter=lambda i=i: self._state[i],
            ))
        descriptions = {name: f"Initial {description[0].lower()}{description[1:]}"
                        for _, name, _, description in self.STATE}
        descriptions.update({name: description for name, _, description in _COMMON_PARAMETERS})
        for name in self._par:
            self.register_variable(Real(
                self._fmu_name(name), causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                initial=Fmi2Initial.exact, description=descriptions[name],
                getter=lambda name=name: self._par[name],
                setter=lambda value, name=name: self._par.__setitem__(name, float(value)),
            ))

    def _start(self) -> None:
        """Build the plant model and the initial state from the parameters (raises ValueError naming the bad one)."""
        h_int = self._par["h_int"]
        if not (math.isfinite(h_int) and h_int > 0.0):
            raise ValueError(f"{self.modelName}: parameter {self._fmu_name('h_int')} = {h_int!r} must be > 0 s")
        for _, name, _, _ in self.STATE:
            if not math.isfinite(self._par[name]):
                raise ValueError(f"{self.modelName}: parameter {self._fmu_name(name)} = {self._par[name]!r} "
                                 f"is not finite")
        try:
            self._model = self._make_model(self._par["current_speed"], self._par["current_direction"])
        except ValueError as exc:
            raise ValueError(f"{self.modelName}: bad current parameters "
                             f"({self._fmu_name('current_speed')}, {self._fmu_name('current_direction')}): {exc}")
        self._state = self._initial_state()

    def setup_experiment(self, start_time: float, stop_time: float | None, tolerance: float | None) -> None:
        self._time = float(start_time)

    def enter_initialization_mode(self) -> None:
        self._start()

    def exit_initialization_mode(self) -> None:
        # Parameters may still change during initialization mode: the state is set from their final values.
        self._start()

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._model is None:
            return self._fail(f"{self.modelName}: doStep at t = {current_time:g} s before initialization")
        for name, value in zip(self._inputs, self._cmd):
            if not math.isfinite(value):
                return self._fail(f"{self.modelName}: input {self._fmu_name(name)} = {value!r} at "
                                  f"t = {current_time:g} s is not finite; the plant was not advanced")
        try:
            state = self._model.advance(self._state, self._cmd, step_size, self._par["h_int"])
        except ValueError as exc:
            return self._fail(f"{self.modelName}: doStep at t = {current_time:g} s, step {step_size!r} s: {exc}")
        if not all(map(math.isfinite, state.tolist())):
            return self._fail(f"{self.modelName}: the state became non-finite in the step from t = "
                              f"{current_time:g} s ({state.tolist()}); reduce {self._fmu_name('h_int')} or "
                              f"check the inputs")
        self._state = state
        self._time = current_time + step_size
        return True

    def _fail(self, message: str) -> bool:
        # Returning False (fmi2Discard) instead of raising (fmi2Fatal) keeps the instance usable.
        self.log(message, Fmi2Status.error)
        return False

    def _get_fmu_state(self) -> dict[str, Any]:
        # JSON-compatible, so fmi2SerializeFMUstate works too.
        return {
            "time": self._time,
            "state": self._state.tolist(),
            "cmd": list(self._cmd),
            "par": dict(self._par),
            "initialized": self._model is not None,
        }

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        self._time = float(state["time"])
        self._cmd = [float(c) for c in state["cmd"]]
        self._par = {name: float(value) for name, value in state["par"].items()}
        self._model = (self._make_model(self._par["current_speed"], self._par["current_direction"])
                       if state["initialized"] else None)
        self._state = np.array(state["state"], dtype=float)
