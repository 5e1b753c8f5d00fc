"""Test plant FMUs shaped like another tool would export them: FMI 3.0, tau inputs, eta outputs, foreign units.

``build_plant(kind, dest)`` builds one of ``PLANT_KINDS`` into ``dest`` and returns the ``.fmu`` path. Every
kind integrates the milliAmpere simulation model of ``fmus/milliampere.py`` (a copy bundled in the FMU), so its
trajectory can be checked against Berth's own ``MilliAmpere.fmu`` given equivalent inputs; none uses Berth's
FMU wrapper code. Each FMU is self-contained like the ones ``fmus.build`` makes: the slave script, a copy of
the dynamics module (under a per-model name, so an FMU loaded earlier in the process that ships an older
``milliampere`` cannot shadow it; pythonfmu's flat modules are shared per process), ``_rk4.py``, ``params.py``
and ``data/milliampere.toml``; each has its own model name and GUID (instantiation token).

The FMI 2.0 kinds (pythonfmu 0.7, which writes no units) get their ``<UnitDefinitions>`` and ``unit``
attributes written into ``modelDescription.xml`` after the build, as the exporting tool would; the FMI 3.0
kind declares them through pythonfmu3. None of these FMUs supports get/set FMU state.

Conversions inside the FMUs: 1 kN = 1000 N, 1 deg = pi/180 rad, 1 knot = 1852/3600 m/s (the ``factor`` of each
unit's ``BaseUnit``); SI value = factor * value.
"""
from __future__ import annotations

import math
import shutil
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path

__all__ = ["DEG", "KNOT", "PLANT_KINDS", "PlantBuildError", "PlantKind", "START_POSE_NOINIT", "UNIT_DEFINITIONS",
           "build_plant"]

_FMUS = Path(__file__).resolve().parents[2] / "fmus"

KNOT = 1852.0 / 3600.0
"""m/s per knot."""
DEG = math.pi / 180.0
"""rad per degree."""

UNIT_DEFINITIONS: dict[str, tuple[dict[str, int], float]] = {
    "N": ({"kg": 1, "m": 1, "s": -2}, 1.0),
    "N.m": ({"kg": 1, "m": 2, "s": -2}, 1.0),
    "kN": ({"kg": 1, "m": 1, "s": -2}, 1000.0),
    "kN.m": ({"kg": 1, "m": 2, "s": -2}, 1000.0),
    "m": ({"m": 1}, 1.0),
    "rad": ({"rad": 1}, 1.0),
    "deg": ({"rad": 1}, DEG),
    "m/s": ({"m": 1, "s": -1}, 1.0),
    "knot": ({"m": 1, "s": -1}, KNOT),
    "rad/s": ({"rad": 1, "s": -1}, 1.0),
    "deg/s": ({"rad": 1, "s": -1}, DEG),
    "s": ({"s": 1}, 1.0),
}
"""Unit name -> (SI base-unit exponents, factor): SI value = factor * value."""

START_POSE_NOINIT = (80.0, 45.0, 3.14159)
"""(north m, east m, heading rad) where ``tau_body_eta_noinit`` always starts, at rest: the start pose of
``scenarios/milliampere_open_harbor.toml`` (3.14159 rad = 179.99985 deg)."""


@dataclass(frozen=True)
class PlantKind:
    """One kind of test plant."""

    model: str
    """Model name (= model identifier = FMU file name without ``.fmu``)."""
    fmi: int
    """FMI major version."""
    inputs: dict[str, str]
    """Input name -> unit, in value-reference order."""
    outputs: dict[str, str]
    """Output name -> unit."""
    parameters: dict[str, tuple[str, float]]
    """Parameter name -> (unit, default)."""
    force: str
    """``thrusters`` (Berth's fx1, fy1, fx2, fy2, saturated), ``tau_body`` (X, Y, N) or ``tau_ned`` (F_north,
    F_east, N) in the inputs' units."""
    description: str


_SI_STATE_OUT = {"Body.x": "m", "Body.y": "m", "Body.psi": "rad", "Body.u": "m/s", "Body.v": "m/s",
                 "Body.r": "rad/s"}
_ETA_OUT = {"pos.north": "m", "pos.east": "m", "pos.heading": "deg", "vel.surge": "knot", "vel.sway": "knot",
            "vel.yawRate": "deg/s"}
_TAU_INIT = {"init.north": ("m", 0.0), "init.east": ("m", 0.0), "init.heading": ("deg", 0.0)}
_TAU_ENV = {"env.current.speed": ("knot", 0.0), "env.current.dir": ("deg", 0.0)}
_TAU_BODY_IN = {"hull.force.surge": "kN", "hull.force.sway": "kN", "hull.moment.yaw": "kN.m"}

PLANT_KINDS: dict[str, PlantKind] = {
    "fmi3_thrusters": PlantKind(
        "ForeignVessel3", 3,
        {"Thruster1.Fx": "N", "Thruster1.Fy": "N", "Thruster2.Fx": "N", "Thruster2.Fy": "N"},
        _SI_STATE_OUT,
        {"Init.x": ("m", 0.0), "Init.y": ("m", 0.0), "Init.psi": ("rad", 0.0), "Init.u": ("m/s", 0.0),
         "Init.v": ("m/s", 0.0), "Init.r": ("rad/s", 0.0), "Current.speed": ("m/s", 0.0),
         "Current.direction": ("rad", 0.0), "Solver.step": ("s", 0.01)},
        "thrusters",
        "FMI 3.0; Berth's milliAmpere interface under foreign dotted names: thruster forces (N, body frame, "
        "thruster 1 forward at x = +1.8 m, saturated), state outputs, initial state, current (flows towards "
        "Current.direction), internal RK4 step.",
    ),
    "tau_body_eta": PlantKind(
        "TauVessel", 2, _TAU_BODY_IN, _ETA_OUT, {**_TAU_INIT, **_TAU_ENV}, "tau_body",
        "FMI 2.0; body-frame generalized force in kN / kN.m (no saturation); pose out (heading in deg, not "
        "wrapped), velocities in knot and deg/s; starts at rest at init.*; current flows towards env.current.dir "
        "(deg); fixed 0.01 s internal RK4 step.",
    ),
    "tau_ned_eta": PlantKind(
        "TauVesselNED", 2, {"force.north": "kN", "force.east": "kN", "moment.yaw": "kN.m"}, _ETA_OUT,
        {**_TAU_INIT, **_TAU_ENV}, "tau_ned",
        "As tau_body_eta, but the force is given in the NED frame and rotated into the body frame with the "
        "plant's own heading at every RK4 stage.",
    ),
    "tau_body_eta_noinit": PlantKind(
        "TauVesselFixedStart", 2, _TAU_BODY_IN, _ETA_OUT, dict(_TAU_ENV), "tau_body",
        "As tau_body_eta without initial-state parameters: always starts at rest at north 80.0 m, east 45.0 m, "
        "heading 3.14159 rad (179.99985 deg).",
    ),
}
"""Kind -> what the FMU looks like. Every kind has the milliAmpere dynamics."""


_COMMON = '''
import math
from pathlib import Path

import params
import {dynamics} as dynamics

KNOT = 1852.0 / 3600.0
DEG = math.pi / 180.0
KIND = {kind!r}


def _vessel(resources):
    return params.load_vessel("milliampere", Path(resources) / "data" / "milliampere.toml")
'''

_FMI2_SCRIPT = '''"""{description} Generated by tests/plants/pythonfmu_plants.py."""
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status
''' + _COMMON + '''
INPUTS = {inputs!r}
PARAMETERS = {parameters!r}
START = {start!r}


class {model}(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = {description!r}
        self._p = _vessel(self.resources)
        self._in = dict.fromkeys(INPUTS, 0.0)
        self._par = dict(PARAMETERS)
        self._model = None
        self._state = [0.0] * 6
        for name in INPUTS:
            self.register_variable(Real(
                name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                getter=lambda n=name: self._in[n], setter=lambda v, n=name: self._in.__setitem__(n, float(v))))
        outputs = {{
            "pos.north": lambda: self._state[0], "pos.east": lambda: self._state[1],
            "pos.heading": lambda: self._state[2] / DEG, "vel.surge": lambda: self._state[3] / KNOT,
            "vel.sway": lambda: self._state[4] / KNOT, "vel.yawRate": lambda: self._state[5] / DEG,
        }}
        for name, getter in outputs.items():
            self.register_variable(Real(
                name, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                initial=Fmi2Initial.exact, getter=getter))
        for name in PARAMETERS:
            self.register_variable(Real(
                name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                initial=Fmi2Initial.exact, getter=lambda n=name: self._par[n],
                setter=lambda v, n=name: self._par.__setitem__(n, float(v))))
        self._reset_state()

    def _reset_state(self):
        if START is None:
            pose = [self._par["init.north"], self._par["init.east"], self._par["init.heading"] * DEG]
        else:
            pose = list(START)
        self._state = pose + [0.0, 0.0, 0.0]

    def exit_initialization_mode(self):
        self._model = dynamics.MilliAmpereModel(
            self._p, self._par["env.current.speed"] * KNOT, self._par["env.current.dir"] * DEG)
        self._reset_state()

    def do_step(self, current_time, step_size):
        values = list(self._in.values())
        if self._model is None or not all(map(math.isfinite, values)):
            self.log(f"{model}: refused step at t = {{current_time}} s: inputs {{values}}", Fmi2Status.error)
            return False
        tau = [1000.0 * f for f in values]
        advance = self._model.advance_tau if KIND == "tau_body" else self._model.advance_tau_ned
        state = advance(self._state, tau, step_size, 0.01).tolist()
        if not all(map(math.isfinite, state)):
            self.log(f"{model}: state became non-finite at t = {{current_time}} s", Fmi2Status.error)
            return False
        self._state = state
        return True
'''

_FMI3_SCRIPT = '''"""{description} Generated by tests/plants/pythonfmu_plants.py."""
from pythonfmu3 import Fmi3Causality, Fmi3Initial, Fmi3Slave, Fmi3Status, Fmi3Variability, Float64, Unit
''' + _COMMON + '''
INPUTS = {inputs!r}
OUTPUTS = {outputs!r}
PARAMETERS = {parameters!r}
UNITS = {units!r}


class {model}(Fmi3Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = {description!r}
        self._p = _vessel(self.resources)
        self._in = dict.fromkeys(INPUTS, 0.0)
        self._par = {{name: default for name, (_, default) in PARAMETERS.items()}}
        self._model = None
        self._time = 0.0
        self._state = [0.0] * 6
        self.register_units([Unit(name, factor=factor, **exponents) for name, (exponents, factor) in UNITS.items()])
        for name, unit in INPUTS.items():
            self.register_variable(Float64(
                name, causality=Fmi3Causality.input, variability=Fmi3Variability.continuous, unit=unit,
                getter=lambda n=name: self._in[n], setter=lambda v, n=name: self._in.__setitem__(n, float(v))))
        for i, (name, unit) in enumerate(OUTPUTS.items()):
            self.register_variable(Float64(
                name, causality=Fmi3Causality.output, variability=Fmi3Variability.continuous,
                initial=Fmi3Initial.exact, unit=unit, getter=lambda i=i: self._state[i]))
        for name, (unit, _) in PARAMETERS.items():
            self.register_variable(Float64(
                name, causality=Fmi3Causality.parameter, variability=Fmi3Variability.fixed,
                initial=Fmi3Initial.exact, unit=unit, getter=lambda n=name: self._par[n],
                setter=lambda v, n=name: self._par.__setitem__(n, float(v))))
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous, unit="s",
                                       getter=lambda: self._time))

    def exit_initialization_mode(self):
        par = self._par
        self._model = dynamics.MilliAmpereModel(self._p, par["Current.speed"], par["Current.direction"])
        self._state = [par["Init.x"], par["Init.y"], par["Init.psi"], par["Init.u"], par["Init.v"], par["Init.r"]]

    def do_step(self, current_time, step_size):
        values = list(self._in.values())
        if self._model is None or not all(map(math.isfinite, values)):
            self.log(f"{model}: refused step at t = {{current_time}} s: inputs {{values}}", Fmi3Status.error)
            return False
        state = self._model.advance(self._state, values, step_size, self._par["Solver.step"]).tolist()
        if not all(map(math.isfinite, state)):
            self.log(f"{model}: state became non-finite at t = {{current_time}} s", Fmi3Status.error)
            return False
        self._state = state
        self._time = current_time + step_size
        return True
'''


class PlantBuildError(RuntimeError):
    """The builder (pythonfmu or pythonfmu3) failed; the message carries its output."""


def _script(spec: PlantKind, dynamics: str) -> str:
    if spec.fmi == 3:
        units = {u: UNIT_DEFINITIONS[u] for u in dict.fromkeys(
            [*spec.inputs.values(), *spec.outputs.values(), *(u for u, _ in spec.parameters.values()), "s"])}
        return _FMI3_SCRIPT.format(description=spec.description, dynamics=dynamics, kind=spec.force,
                                   inputs=spec.inputs, outputs=spec.outputs, parameters=spec.parameters,
                                   units=units, model=spec.model)
    start = START_POSE_NOINIT if "init.north" not in spec.parameters else None
    return _FMI2_SCRIPT.format(description=spec.description, dynamics=dynamics, kind=spec.force,
                               inputs=list(spec.inputs), model=spec.model, start=start,
                               parameters={name: default for name, (_, default) in spec.parameters.items()})


def _declare_units_fmi2(xml: bytes, spec: PlantKind) -> bytes:
    """``modelDescription.xml`` with ``<UnitDefinitions>`` after ``<CoSimulation>`` (FMI 2.0 schema order) and
    the ``unit`` of every ``<Real>``."""
    root = ET.fromstring(xml)
    units = {**spec.inputs, **spec.outputs, **{n: u for n, (u, _) in spec.parameters.items()}}
    for scalar in root.find("ModelVariables"):
        scalar.find("Real").set("unit", units[scalar.get("name")])
    definitions = ET.Element("UnitDefinitions")
    for name in dict.fromkeys(units.values()):
        exponents, factor = UNIT_DEFINITIONS[name]
        attrib = {base: str(e) for base, e in exponents.items()}
        if factor != 1.0:
            attrib["factor"] = repr(factor)
        ET.SubElement(ET.SubElement(definitions, "Unit", name=name), "BaseUnit", attrib)
    root.insert(list(root).index(root.find("CoSimulation")) + 1, definitions)
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def build_plant(kind: str, dest: Path) -> Path:
    """Build the test plant ``kind`` (a key of ``PLANT_KINDS``) into ``dest``; returns ``<dest>/<model>.fmu``.

    Raises ValueError for an unknown kind and PlantBuildError if the builder fails.
    """
    if kind not in PLANT_KINDS:
        raise ValueError(f"unknown plant kind {kind!r}; known: {', '.join(PLANT_KINDS)}")
    spec = PLANT_KINDS[kind]
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    stem = spec.model.lower()
    dynamics = f"{stem}_milliampere"
    with tempfile.TemporaryDirectory(prefix="berth_plant_") as tmp:
        stage = Path(tmp) / "src"
        (stage / "data").mkdir(parents=True)
        (stage / f"{stem}.py").write_text(_script(spec, dynamics))
        shutil.copyfile(_FMUS / "milliampere.py", stage / f"{dynamics}.py")
        for helper in ("_rk4.py", "params.py"):
            shutil.copyfile(_FMUS / helper, stage / helper)
        shutil.copyfile(_FMUS / "data" / "milliampere.toml", stage / "data" / "milliampere.toml")
        out = Path(tmp) / "out"
        builder = "pythonfmu" if spec.fmi == 2 else "pythonfmu3"
        cmd = [sys.executable, "-m", builder, "build", "-f", f"{stem}.py", "-d", str(out),
               f"{dynamics}.py", "_rk4.py", "params.py", "data"]
        proc = subprocess.run(cmd, cwd=stage, capture_output=True, text=True)
        built = out / f"{spec.model}.fmu"
        if proc.returncode != 0 or not built.is_file():
            raise PlantBuildError(f"{builder} failed to build {kind} ({spec.model}), exit {proc.returncode}:\n"
                                  f"{proc.stdout}{proc.stderr}".rstrip())
        target = dest / f"{spec.model}.fmu"
        if spec.fmi == 2:
            with zipfile.ZipFile(built) as src, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as dst:
                for item in src.infolist():
                    data = src.read(item)
                    if item.filename == "modelDescription.xml":
                        data = _declare_units_fmi2(data, spec)
                    dst.writestr(item, data)
        else:
            shutil.copyfile(built, target)
    return target
