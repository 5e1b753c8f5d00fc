"""The FMI-version-neutral slave logic of Berth's vessel plant FMUs (no pythonfmu import).

A plant FMU holds dynamics only: inputs are the vessel's thruster commands (``params`` ``commands``), the ocean
current (``current_speed``, ``current_direction``) and an external body-frame force (``X_ext``, ``Y_ext``,
``N_ext``: wind, waves), outputs the plant state, parameters the initial state and the RK4 step. Every input is
read at the start of a doStep and held over it; the current may be set in initialization mode (FMI 1.0: before
initialization), as a parameter was, and changed between steps, which rebuilds the plant model (only when a
value changed, so a constant current costs nothing per step). The external force is added to the saturated
thrust only where it is non-zero, so a zero one leaves every trajectory bit-identical to a plant without it.

``VesselCore`` builds the variable table (name, causality, unit, description; ``variables()``), keeps ALL
internal state (integrator state, inputs, parameters, time) in the FMU state for get/set FMU state and their
serialization, and turns a non-finite input or state, or an invalid current, into a failed doStep with a
message, never a NaN output: ``do_step`` logs the reason at error level and returns False, which pythonfmu and
pythonfmu3 report as Discard (fmpy raises ``FMICallException``); the plant stays at the start of the refused
step, so the instance can be restored from a saved FMU state. Every output is a state (none depends directly
on an input): the FMI adapters declare that in the ModelStructure (``dependencies=""``). A vessel mixin
(``_fmu_vessels``) names the vessel, its plant model and its variable table; ``NAMES`` renames any variable
(canonical name -> FMU variable name) without touching the logic.

An FMI adapter (``_fmu_base.VesselSlave`` for FMI 2.0, ``_fmu3_base.VesselSlave3`` for FMI 3.0) puts this class
in front of pythonfmu's slave class and supplies ``_register_real(var, getter, setter)``, ``_log_error`` and
the unit definitions in its model description.

Imports: inside an FMU pythonfmu puts ``resources/`` first on ``sys.path`` and imports the wrapper script
top-level, so sibling modules (``params``, the dynamics) are imported flat there; from the package (tests,
build) they are imported relatively. ``params`` finds the vessel TOML in ``data/`` next to its own file, which
is where the FMU ships it (``resources/data/<vessel>.toml``); the slave reads the copy in its own ``resources``
folder, because flat modules are cached per process and shared by every pythonfmu FMU loaded in it (the first
FMU to import ``params`` or a dynamics module provides it for all, FMI 2 and FMI 3 alike).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, ClassVar, Mapping

import numpy as np

try:
    from . import params as _params
except ImportError:  # flat inside the FMU
    import params as _params

__all__ = ["UNITS", "DEFAULT_EXPERIMENT", "COMMON_VARIABLES", "EXTERNAL_FORCE", "Variable", "VesselCore"]

UNITS: Mapping[str, Mapping[str, int]] = {
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "m": {"m": 1},
    "rad": {"rad": 1},
    "m/s": {"m": 1, "s": -1},
    "rad/s": {"rad": 1, "s": -1},
    "s": {"s": 1},
}
"""Every unit a Berth plant variable may carry -> SI base-unit exponents (factor 1, offset 0)."""

DEFAULT_EXPERIMENT = {"startTime": 0, "stopTime": 600, "stepSize": 0.1}
"""The model description's DefaultExperiment (s): a docking run at the orchestrator's usual 0.1 s step."""

COMMON_VARIABLES = (
    ("current_speed", "input", 0.0, "m/s", "Ocean current speed Vc (m/s); held over each step"),
    ("current_direction", "input", 0.0, "rad",
     "NED direction the current flows towards, beta_c (rad, 0 = north, pi/2 = east); held over each step"),
    ("h_int", "parameter", 0.01, "s", "Internal RK4 step (s), independent of the communication step"),
    ("X_ext", "input", 0.0, "N", "External surge force in the body frame (N), e.g. wind; added to the thrust"),
    ("Y_ext", "input", 0.0, "N", "External sway force in the body frame (N), e.g. wind; added to the thrust"),
    ("N_ext", "input", 0.0, "N.m", "External yaw moment (N.m), e.g. wind; added to the thrust"),
)
"""Every vessel's variables after its initial-state parameters, in value-reference order: (canonical name,
causality, start, unit, description). The current and the external force are inputs; the native FMUs
(``fmus.native.build``) declare the same table."""

EXTERNAL_FORCE = ("X_ext", "Y_ext", "N_ext")
"""Canonical names of the external body-frame force inputs, in the order of tau = [X, Y, N]."""


def _differs(a: float, b: float) -> bool:
    """Whether two floats are not the same value (bitwise for non-NaN: -0.0 differs from 0.0; NaN always
    differs). The native FMUs compare with memcmp, the same for any value a model can hold."""
    return a != b or (a == 0.0 and math.copysign(1.0, a) != math.copysign(1.0, b))


@dataclass(frozen=True)
class Variable:
    """One Real (Float64) FMU variable as the adapters register it."""

    name: str
    """FMU variable name (after ``NAMES``)."""
    causality: str
    """``input``, ``output`` or ``parameter``."""
    unit: str
    """Key of ``UNITS``."""
    description: str
    canonical: str = ""
    """Berth's canonical name (before ``NAMES``)."""


class VesselCore:
    """Version-neutral vessel plant slave; a vessel mixin sets the class attributes, an FMI adapter the hooks."""

    VESSEL: ClassVar[str]
    """Vessel name for ``params.load_vessel``."""
    DESCRIPTION: ClassVar[str]
    """The model description's ``description``."""
    STATE: ClassVar[tuple[tuple[str, str, float, str, str], ...]]
    """Per state component: (output name, initial-value parameter name, default, unit, description)."""
    INPUTS: ClassVar[Mapping[str, tuple[str, str]]]
    """Per command input (the vessel's ``commands``): (unit, description)."""
    NAMES: ClassVar[Mapping[str, str]] = {}
    """FMU variable name for a canonical name; canonical names not listed keep their name."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = self.DESCRIPTION
        self._p = _params.load_vessel(self.VESSEL, self._vessel_file())
        self._inputs = tuple(self._p.commands)
        # Every settable variable but the commands, by canonical name: initial state, current, h_int, X_ext...
        self._par: dict[str, float] = {name: default for _, name, default, _, _ in self.STATE}
        self._par.update({name: default for name, _, default, _, _ in COMMON_VARIABLES})
        self._cmd = [0.0] * len(self._inputs)
        self._time = 0.0
        self._initialized = False
        self._model = None  # built for the current it holds; rebuilt by do_step when the current inputs change
        self._state = self._initial_state()
        self._register()

    # --- hooks of the FMI adapter -------------------------------------------------------------------------
    def _register_real(self, var: Variable, getter: Callable[[], float],
                       setter: Callable[[float], None] | None) -> None:
        """Register one Real/Float64 variable with pythonfmu."""
        raise NotImplementedError

    def _log_error(self, message: str) -> None:
        """Log ``message`` at error level."""
        raise NotImplementedError

    # --- hooks of the vessel mixin ------------------------------------------------------------------------
    def _make_model(self, current_speed: float, current_direction: float):
        """The plant model (with ``advance(state, cmd, t_span, h_int, tau_ext)`` and the attributes
        ``current_speed``, ``current_direction``) for this current; ValueError if the current is invalid."""
        raise NotImplementedError

    def _initial_state(self) -> np.ndarray:
        """The plant state given by the initial-value parameters."""
        return np.array([self._par[name] for _, name, _, _, _ in self.STATE], dtype=float)

    # --- the variable table -------------------------------------------------------------------------------
    def _vessel_file(self) -> Path | None:
        """This FMU's own copy of the vessel TOML: flat modules are shared by every pythonfmu FMU in a process,
        so ``params.DATA_DIR`` may point into another (possibly deleted) FMU's resources folder."""
        if self.resources:
            path = Path(self.resources) / "data" / f"{self.VESSEL}.toml"
            if path.is_file():
                return path
        return None

    def _fmu_name(self, canonical: str) -> str:
        return self.NAMES.get(canonical, canonical)

    def variables(self) -> list[Variable]:
        """The FMU's variables in value-reference order: commands (inputs), outputs, initial-state parameters,
        then ``COMMON_VARIABLES`` (current inputs, h_int, external-force inputs)."""
        def var(name, causality, unit, description):
            return Variable(self._fmu_name(name), causality, unit, description, name)

        out = [var(n, "input", *self.INPUTS[n]) for n in self._inputs]
        out += [var(name, "output", unit, description) for name, _, _, unit, description in self.STATE]
        out += [var(name, "parameter", unit, f"Initial {description[0].lower()}{description[1:]}")
                for _, name, _, unit, description in self.STATE]
        out += [var(name, causality, unit, description) for name, causality, _, unit, description in COMMON_VARIABLES]
        return out

    def _register(self) -> None:
        variables = self.variables()
        names = [v.name for v in variables]
        if len(set(names)) != len(names):
            raise ValueError(f"{type(self).__name__}.NAMES maps two variables to one name: {sorted(names)}")
        unknown = sorted({v.unit for v in variables} - set(UNITS))
        if unknown:
            raise ValueError(f"{type(self).__name__}: unit(s) {unknown} not in _fmu_core.UNITS")
        n_in, n_out = len(self._inputs), len(self.STATE)
        for i, var in enumerate(variables[:n_in]):
            self._register_real(var, lambda i=i: self._cmd[i],
                                lambda value, i=i: self._cmd.__setitem__(i, float(value)))
        for i, var in enumerate(variables[n_in:n_in + n_out]):
            self._register_real(var, lambda i=i: self._state[i], None)
        for var in variables[n_in + n_out:]:
            self._register_real(var, lambda name=var.canonical: self._par[name],
                                lambda value, name=var.canonical: self._par.__setitem__(name, float(value)))

    # --- life cycle ---------------------------------------------------------------------------------------
    def _start(self) -> None:
        """Build the plant model and the initial state from the parameters (raises ValueError naming the bad one)."""
        h_int = self._par["h_int"]
        if not (math.isfinite(h_int) and h_int > 0.0):
            raise ValueError(f"{self.modelName}: parameter {self._fmu_name('h_int')} = {h_int!r} must be > 0 s")
        for _, name, _, _, _ in self.STATE:
            if not math.isfinite(self._par[name]):
                raise ValueError(f"{self.modelName}: parameter {self._fmu_name(name)} = {self._par[name]!r} "
                                 f"is not finite")
        try:
            self._model = self._make_model(self._par["current_speed"], self._par["current_direction"])
        except ValueError as exc:
            raise ValueError(f"{self.modelName}: bad current ({self._current_names()}) at initialization: {exc}")
        self._state = self._initial_state()
        self._initialized = True

    def _current_names(self) -> str:
        return f"{self._fmu_name('current_speed')}, {self._fmu_name('current_direction')}"

    def _current_model(self):
        """The plant model for the current inputs as they are now: the last one if they did not change, else a
        new one (ValueError if the current is invalid; the last model is then dropped)."""
        speed, direction = self._par["current_speed"], self._par["current_direction"]
        model = self._model
        if model is None or _differs(speed, model.current_speed) or _differs(direction, model.current_direction):
            self._model = None
            self._model = model = self._make_model(speed, direction)
        return model

    def enter_initialization_mode(self) -> None:
        self._start()

    def exit_initialization_mode(self) -> None:
        # Parameters may still change during initialization mode: the state is set from their final values.
        self._start()

    def do_step(self, current_time: float, step_size: float) -> bool:
        if not self._initialized:
            return self._fail(f"{self.modelName}: doStep at t = {current_time:g} s before initialization")
        par = self._par
        ext = (par["X_ext"], par["Y_ext"], par["N_ext"])
        if not all(map(math.isfinite, self._cmd)) or not all(map(math.isfinite, ext)):
            name, value = next((n, v) for n, v in zip(self._inputs + EXTERNAL_FORCE, [*self._cmd, *ext])
                               if not math.isfinite(v))
            return self._fail(f"{self.modelName}: input {self._fmu_name(name)} = {value!r} at "
                              f"t = {current_time:g} s is not finite; the plant was not advanced")
        try:
            model = self._current_model()
        except ValueError as exc:
            return self._fail(f"{self.modelName}: bad current ({self._current_names()}) at t = {current_time:g} s: "
                              f"{exc}; the plant was not advanced")
        try:
            state = model.advance(self._state, self._cmd, step_size, par["h_int"],
                                  ext if (ext[0] != 0.0 or ext[1] != 0.0 or ext[2] != 0.0) else None)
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
        # Returning False (Discard) instead of raising (Fatal) keeps the instance usable.
        self._log_error(message)
        return False

    def _get_fmu_state(self) -> dict[str, Any]:
        # JSON-compatible, so serializing the FMU state works too.
        return {
            "time": self._time,
            "state": self._state.tolist(),
            "cmd": list(self._cmd),
            "par": dict(self._par),
            "initialized": self._initialized,
        }

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        self._time = float(state["time"])
        self._cmd = [float(c) for c in state["cmd"]]
        self._par = {name: float(value) for name, value in state["par"].items()}
        self._initialized = bool(state["initialized"])
        self._model = None  # rebuilt from the restored current at the next doStep (which refuses an invalid one)
        self._state = np.array(state["state"], dtype=float)
