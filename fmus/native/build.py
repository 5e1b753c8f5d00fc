"""Build Berth's vessel plants as compiled C co-simulation FMUs (FMI 1.0, 2.0 and 3.0) that load in any FMI host.

The dynamics are C (``src/milliampere.c``, ``src/northern_clipper.c``: the algorithms of ``fmus.milliampere`` and
``fmus.northern_clipper`` with the arithmetic in the same order, so the trajectories are the same doubles), behind
one instance (``src/berth_core.c``) and three thin FMI layers (``src/fmi1.c``, ``fmi2.c``, ``fmi3.c``). This module
generates, per FMU, from one variable table per vessel (the names, defaults and descriptions of Berth's pythonfmu
wrappers, ``fmus.fmu_milliampere`` / ``fmus.fmu_northern_clipper``):

- ``berth_config.h``: model identity and the vessel's parameters from ``fmus/data/<vessel>.toml`` through
  ``fmus.params.load_vessel`` (C99 hex literals, so every double is exactly the one the Python model uses);
- ``berth_variables.c``: the value-reference table (kind, index, unit conversion) and the parameter defaults;
- ``modelDescription.xml``;

compiles them with gcc into ``binaries/<platform>/<modelIdentifier>.so`` (no libpython, only libm) and zips the
FMU with its C sources in ``sources/``. Each FMU carries a hash of everything it is built from in
``resources/berth_build.txt``; an FMU that is up to date is not rebuilt. The .fmu is written atomically.

    python -m fmus.native.build [--dest build/fmus] [--names MilliAmpere NorthernClipper] [--force] [--validate]

writes ``<dest>/native/<name>.fmu`` (FMI 2.0) and ``<dest>/native3/<name>.fmu`` (FMI 3.0).
"""
from __future__ import annotations

import argparse
import hashlib
import math
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import uuid
import zipfile
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Iterable, Mapping, Sequence
from xml.sax.saxutils import quoteattr

from .. import params as _params
from .._fmu_core import DEFAULT_EXPERIMENT, UNITS
from ..build import STAMP, read_stamp

__all__ = [
    "FMU_NAMES",
    "FMI_VERSIONS",
    "NativeBuildError",
    "build_native_fmu",
    "build_native_fmus",
    "variable_table",
    "main",
]

_HERE = Path(__file__).resolve().parent
_SRC = _HERE / "src"
_CORE_SOURCES = ("berth_fmu.h", "berth_core.c")
_LAYER = {1: "fmi1.c", 2: "fmi2.c", 3: "fmi3.c"}
_PLATFORM_DIR = {1: "linux64", 2: "linux64", 3: "x86_64-linux"}
_CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-ffp-contract=off", "-fno-fast-math", "-fvisibility=hidden",
           "-Wall", "-Wextra", "-Wl,--no-undefined", "-Wl,-Bsymbolic")
_GENERATOR = "Berth fmus.native.build"

FMI_VERSIONS = (1, 2, 3)
"""FMI versions ``build_native_fmu`` can produce."""


class NativeBuildError(RuntimeError):
    """A native FMU could not be built (no gcc, compiler error, unsupported platform, bad names/units)."""


# -- the variable table ----------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Variable:
    """One plant variable in Berth's canonical naming (the pythonfmu FMU's name), SI units."""

    name: str
    kind: str
    """"input" (a thruster command), "environment" (an input of the environment: the current, the external
    force), "output" or "parameter"."""
    index: int
    """Position in the C instance's cmd, env, state or par array."""
    start: float
    """Start value (SI)."""
    unit: str
    """SI unit name (a key of ``fmus._fmu_core.UNITS``)."""
    description: str


@dataclass(frozen=True)
class _Vessel:
    vessel: str
    """``fmus.params`` vessel name."""
    model_name: str
    source: str
    description: str
    variables: tuple[Variable, ...]


def variable_table(vessel: str) -> tuple[Variable, ...]:
    """The variables of vessel ``vessel`` exactly as Berth's pythonfmu FMUs declare them (``_fmu_vessels``,
    ``_fmu_core``), in their value-reference order: commands, outputs, initial-state parameters, then
    ``_fmu_core.COMMON_VARIABLES`` (current, h_int, external force). The inputs of ``COMMON_VARIABLES`` go to the
    C instance's env array, in the order of berth_fmu.h's BERTH_E_* indices."""
    from .._fmu_core import COMMON_VARIABLES
    from .._fmu_vessels import MilliAmpereVessel, NorthernClipperVessel

    table = {"milliampere": MilliAmpereVessel, "northern_clipper": NorthernClipperVessel}[vessel]
    commands = _params.load_vessel(vessel).commands
    out = [Variable(n, "input", i, 0.0, *table.INPUTS[n]) for i, n in enumerate(commands)]
    out += [Variable(o, "output", i, float(d), unit, desc) for i, (o, _, d, unit, desc) in enumerate(table.STATE)]
    out += [Variable(p, "parameter", i, float(d), unit, f"Initial {desc[0].lower()}{desc[1:]}")
            for i, (_, p, d, unit, desc) in enumerate(table.STATE)]
    count = {"parameter": len(table.STATE), "environment": 0}
    for name, causality, d, unit, desc in COMMON_VARIABLES:
        kind = "environment" if causality == "input" else causality
        out.append(Variable(name, kind, count[kind], float(d), unit, desc))
        count[kind] += 1
    env = [v.name for v in out if v.kind == "environment"]
    if env != list(_ENVIRONMENT):
        raise NativeBuildError(f"the environment inputs {env} do not match berth_fmu.h's BERTH_E_* {_ENVIRONMENT}")
    return tuple(out)


_ENVIRONMENT = ("current_speed", "current_direction", "X_ext", "Y_ext", "N_ext")
"""The C instance's env array (berth_fmu.h BERTH_E_CURRENT_SPEED, BERTH_E_CURRENT_DIRECTION, BERTH_E_X_EXT...)."""


_VESSELS = {"milliampere": ("MilliAmpere", "milliampere.c"), "northern_clipper": ("NorthernClipper", "northern_clipper.c")}

FMU_NAMES = tuple(model for model, _ in _VESSELS.values())
"""Model names ``build_native_fmus`` builds (the same as Berth's pythonfmu FMUs)."""
_BY_MODEL = {model: vessel for vessel, (model, _) in _VESSELS.items()}


def _vessel(vessel: str) -> _Vessel:
    if vessel not in _VESSELS:
        raise ValueError(f"unknown vessel {vessel!r}; known: {', '.join(_VESSELS)}")
    from .._fmu_vessels import MilliAmpereVessel, NorthernClipperVessel

    model, source = _VESSELS[vessel]
    wrapper = {"milliampere": MilliAmpereVessel, "northern_clipper": NorthernClipperVessel}[vessel]
    return _Vessel(vessel, model, source, f"{wrapper.DESCRIPTION}, native C", variable_table(vessel))


# -- generated C -----------------------------------------------------------------------------------------------

def _c(x: float) -> str:
    """A C99 hex literal for exactly the double ``x``."""
    x = float(x)
    if not math.isfinite(x):
        raise NativeBuildError(f"parameter value {x!r} is not finite")
    return f"({x.hex()})"


def _params_header(vessel: str) -> str:
    """#defines of the vessel parameters, as the Python model sees them (load_vessel; numpy for M^-1 and D)."""
    import numpy as np

    p = _params.load_vessel(vessel)
    rows: list[tuple[str, float]] = []
    if vessel == "milliampere":
        rows += [(f"MA_{k.upper()}", getattr(p, k)) for k in ("m11", "m22", "m23", "m32", "m33")]
        from ..milliampere import _DAMPING_KEYS

        rows += [(f"MA_{k}", float(p.damping[k])) for k in _DAMPING_KEYS]
        rows += [("MA_F_MAX", float(p.f_max)), ("MA_X1", float(p.thruster_x[0])), ("MA_X2", float(p.thruster_x[1]))]
    else:
        minv = np.linalg.inv(p.M).tolist()  # as NorthernClipperModel's _make_rhs
        d = p.D.tolist()
        rows += [(f"NC_I{i + 1}{j + 1}", minv[i][j]) for i in range(3) for j in range(3)]
        rows += [(f"NC_D{i + 1}{j + 1}", d[i][j]) for i in range(3) for j in range(3)]
        for name, values in (("LX", p.lx), ("LY", p.ly), ("FMIN", p.f_min), ("FMAX", p.f_max),
                             ("AMIN", p.alpha_min), ("AMAX", p.alpha_max)):
            rows += [(f"NC_{name}{i}", float(v)) for i, v in enumerate(values)]
        rows += [("NC_RATE", float(p.alpha_rate_max)), ("NC_TWO_PI", 2.0 * math.pi)]
    return "".join(f"#define {name} {_c(value)} /* {float(value)!r} */\n" for name, value in rows)


@dataclass(frozen=True)
class _Exposed:
    """A variable as one FMU exposes it."""

    var: Variable
    name: str
    vr: int
    unit: str
    factor: float
    offset: float

    def to_fmu(self, si: float) -> float:
        return si if (self.factor == 1.0 and self.offset == 0.0) else (si - self.offset) / self.factor


def _expose(vessel: _Vessel, names: Mapping[str, str | None], units: Mapping[str, tuple[str, float, float]],
            fmi_version: int) -> list[_Exposed]:
    canonical = {v.name for v in vessel.variables}
    unknown = sorted((set(names) | set(units)) - canonical)
    if unknown:
        raise NativeBuildError(f"{vessel.model_name}: unknown variable(s) {', '.join(unknown)} in names/units; "
                               f"known: {', '.join(v.name for v in vessel.variables)}")
    out: list[_Exposed] = []
    for v in vessel.variables:
        name = names.get(v.name, v.name)
        if name is None:
            if v.kind != "parameter":
                raise NativeBuildError(f"{vessel.model_name}: only parameters can be hidden, not {v.kind} {v.name}")
            continue
        unit, factor, offset = units.get(v.name, (v.unit, 1.0, 0.0))
        factor, offset = float(factor), float(offset)
        if not (math.isfinite(factor) and factor != 0.0 and math.isfinite(offset)):
            raise NativeBuildError(f"{vessel.model_name}: unit {unit!r} of {v.name}: factor must be finite and "
                                   f"non-zero, offset finite (got {factor!r}, {offset!r})")
        if (unit, factor, offset) != (v.unit, 1.0, 0.0):
            v = replace(v, description=f"{v.description}; in {unit} here (SI = {factor!r} * value + {offset!r})")
        out.append(_Exposed(v, name, len(out), unit, factor, offset))
    fmu_names = [e.name for e in out]
    if len(set(fmu_names)) != len(fmu_names) or (fmi_version == 3 and "time" in fmu_names):
        raise NativeBuildError(f"{vessel.model_name}: names map two variables to one name (or to 'time' in FMI 3): "
                               f"{sorted(fmu_names)}")
    return out


def _variables_c(vessel: _Vessel, exposed: list[_Exposed], fmi_version: int) -> str:
    kinds = {"input": "BERTH_INPUT", "output": "BERTH_OUTPUT", "parameter": "BERTH_PARAMETER",
             "environment": "BERTH_ENVIRONMENT"}
    rows = [f'    {{"{e.name}", {kinds[e.var.kind]}, {e.var.index}, {_c(e.factor)}, {_c(e.offset)}}},'
            for e in exposed]
    if fmi_version == 3:
        rows.append('    {"time", BERTH_TIME, 0, (0x1p+0), (0x0p+0)},')
    defaults = [_c(v.start) for v in vessel.variables if v.kind == "parameter"]
    env = [_c(v.start) for v in vessel.variables if v.kind == "environment"]
    return ("/* Generated by fmus/native/build.py: the value-reference table (value reference = row). */\n"
            '#include "berth_fmu.h"\n\n'
            "const BerthVariable BERTH_VARIABLES[BERTH_N_VARIABLES] = {\n" + "\n".join(rows) + "\n};\n\n"
            "const double BERTH_PARAMETER_DEFAULTS[BERTH_N_PARAMETERS] = {" + ", ".join(defaults) + "};\n"
            "const double BERTH_ENVIRONMENT_DEFAULTS[BERTH_N_ENVIRONMENT] = {" + ", ".join(env) + "};\n")


def _config_h(vessel: _Vessel, model_name: str, guid: str, n_variables: int) -> str:
    counts = {k: sum(v.kind == k for v in vessel.variables) for k in ("input", "output", "parameter")}
    return ("/* Generated by fmus/native/build.py from fmus/data/%s.toml (fmus.params.load_vessel). */\n"
            "#ifndef BERTH_CONFIG_H\n#define BERTH_CONFIG_H\n\n"
            f"#define BERTH_MODEL_IDENTIFIER {model_name}\n"
            f'#define BERTH_MODEL_NAME "{model_name}"\n'
            f'#define BERTH_GUID "{guid}"\n'
            f"#define BERTH_N_INPUTS {counts['input']}\n"
            f"#define BERTH_N_STATES {counts['output']}\n"
            f"#define BERTH_N_PARAMETERS {counts['parameter']}\n"
            f"#define BERTH_N_VARIABLES {n_variables}\n\n"
            "%s\n#endif\n") % (vessel.vessel, _params_header(vessel.vessel))


# -- modelDescription.xml --------------------------------------------------------------------------------------

def _num(x: float) -> str:
    return repr(float(x))


def _unit_defs(exposed: list[_Exposed], model_name: str) -> dict[str, tuple[dict, float, float]]:
    """unit name -> (SI exponents, factor, offset); one definition per name."""
    defs: dict[str, tuple[dict, float, float]] = {}
    for e in exposed:
        d = (UNITS[e.var.unit], e.factor, e.offset)
        if defs.setdefault(e.unit, d) != d:
            raise NativeBuildError(f"{model_name}: unit {e.unit!r} is used with two different definitions")
    return defs


def _base_unit(exponents: dict, factor: float, offset: float) -> str:
    attrs = " ".join(f'{k}="{v}"' for k, v in exponents.items())
    if factor != 1.0:
        attrs += f' factor="{_num(factor)}"'
    if offset != 0.0:
        attrs += f' offset="{_num(offset)}"'
    return f"<BaseUnit {attrs}/>"


def _naming(exposed: list[_Exposed]) -> str:
    return "structured" if any("." in e.name for e in exposed) else "flat"


_CAUSALITY2 = {"input": ("input", "continuous", None), "output": ("output", "continuous", "exact"),
               "parameter": ("parameter", "fixed", "exact"), "environment": ("input", "continuous", None)}


def _md2(model_name: str, description: str, guid: str, exposed: list[_Exposed], sources: list[str]) -> str:
    units = _unit_defs(exposed, model_name)
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<fmiModelDescription fmiVersion="2.0" modelName={quoteattr(model_name)} guid="{guid}" '
             f'description={quoteattr(description)} generationTool="{_GENERATOR}" '
             f'variableNamingConvention="{_naming(exposed)}" numberOfEventIndicators="0">',
             f'  <CoSimulation modelIdentifier="{model_name}" canHandleVariableCommunicationStepSize="true" '
             'canGetAndSetFMUstate="true" canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="true" '
             'providesDirectionalDerivative="false">',
             "    <SourceFiles>", *[f'      <File name="{s}"/>' for s in sources if s.endswith(".c")],
             "    </SourceFiles>", "  </CoSimulation>", "  <UnitDefinitions>"]
    lines += [f'    <Unit name={quoteattr(u)}>{_base_unit(*d)}</Unit>' for u, d in units.items()]
    lines += ["  </UnitDefinitions>", "  <LogCategories>",
              '    <Category name="logStatusError" description="Refused steps and bad parameters"/>',
              '    <Category name="logStatusWarning"/>', "  </LogCategories>",
              f'  <DefaultExperiment startTime="{DEFAULT_EXPERIMENT["startTime"]}" stopTime="{DEFAULT_EXPERIMENT["stopTime"]}" '
              f'stepSize="{DEFAULT_EXPERIMENT["stepSize"]}"/>', "  <ModelVariables>"]
    for e in exposed:
        causality, variability, initial = _CAUSALITY2[e.var.kind]
        init = f' initial="{initial}"' if initial else ""
        lines.append(f'    <ScalarVariable name={quoteattr(e.name)} valueReference="{e.vr}" '
                     f'description={quoteattr(e.var.description)} causality="{causality}" '
                     f'variability="{variability}"{init}>')
        lines.append(f'      <Real start="{_num(e.to_fmu(e.var.start))}" unit={quoteattr(e.unit)}/>')
        lines.append("    </ScalarVariable>")
    lines += ["  </ModelVariables>", "  <ModelStructure>", "    <Outputs>"]
    lines += [f'      <Unknown index="{e.vr + 1}" dependencies=""/>' for e in exposed if e.var.kind == "output"]
    lines += ["    </Outputs>", "  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def _md3(model_name: str, description: str, guid: str, exposed: list[_Exposed]) -> str:
    units = _unit_defs(exposed, model_name)
    units.setdefault("s", (UNITS["s"], 1.0, 0.0))
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<fmiModelDescription fmiVersion="3.0" modelName={quoteattr(model_name)} instantiationToken="{guid}" '
             f'description={quoteattr(description)} generationTool="{_GENERATOR}" '
             f'variableNamingConvention="{_naming(exposed)}">',
             f'  <CoSimulation modelIdentifier="{model_name}" canHandleVariableCommunicationStepSize="true" '
             'canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="false" '
             'hasEventMode="false" canReturnEarlyAfterIntermediateUpdate="false"/>', "  <UnitDefinitions>"]
    lines += [f'    <Unit name={quoteattr(u)}>{_base_unit(*d)}</Unit>' for u, d in units.items()]
    lines += ["  </UnitDefinitions>", "  <LogCategories>",
              '    <Category name="logStatusError" description="Refused steps and bad parameters"/>',
              '    <Category name="logStatusWarning"/>', "  </LogCategories>",
              f'  <DefaultExperiment startTime="{DEFAULT_EXPERIMENT["startTime"]}" stopTime="{DEFAULT_EXPERIMENT["stopTime"]}" '
              f'stepSize="{DEFAULT_EXPERIMENT["stepSize"]}"/>', "  <ModelVariables>",
              f'    <Float64 name="time" valueReference="{len(exposed)}" causality="independent" '
              'variability="continuous" unit="s" description="Simulation time"/>']
    for e in exposed:
        causality, variability, initial = _CAUSALITY2[e.var.kind]
        init = f' initial="{initial}"' if initial else ""
        lines.append(f'    <Float64 name={quoteattr(e.name)} valueReference="{e.vr}" '
                     f'description={quoteattr(e.var.description)} causality="{causality}" '
                     f'variability="{variability}"{init} start="{_num(e.to_fmu(e.var.start))}" '
                     f'unit={quoteattr(e.unit)}/>')
    lines += ["  </ModelVariables>", "  <ModelStructure>"]
    lines += [f'    <Output valueReference="{e.vr}" dependencies=""/>' for e in exposed if e.var.kind == "output"]
    lines += ["  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def _build_description3(model_name: str, sources: list[str]) -> str:
    files = "\n".join(f'      <SourceFile name="{s}"/>' for s in sources if s.endswith(".c"))
    return ('<?xml version="1.0" encoding="UTF-8"?>\n<fmiBuildDescription fmiVersion="3.0">\n'
            f'  <BuildConfiguration modelIdentifier="{model_name}">\n'
            f'    <SourceFileSet language="C99">\n{files}\n    </SourceFileSet>\n'
            "    <Library name=\"m\"/>\n  </BuildConfiguration>\n</fmiBuildDescription>\n")


_CAUSALITY1 = {"input": ('causality="input" variability="continuous"', True),
               "output": ('causality="output" variability="continuous"', False),
               "parameter": ('causality="internal" variability="parameter"', True),
               "environment": ('causality="input" variability="continuous"', True)}


def _md1(model_name: str, description: str, guid: str, exposed: list[_Exposed]) -> str:
    # FMI 1.0 declares units by name only (BaseUnit unit="..."): no conversion to SI is part of the standard.
    units = list(dict.fromkeys(e.unit for e in exposed))
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<fmiModelDescription fmiVersion="1.0" modelName={quoteattr(model_name)} '
             f'modelIdentifier="{model_name}" guid="{guid}" description={quoteattr(description)} '
             f'generationTool="{_GENERATOR}" variableNamingConvention="{_naming(exposed)}" '
             'numberOfContinuousStates="0" numberOfEventIndicators="0">',
             "  <UnitDefinitions>", *[f"    <BaseUnit unit={quoteattr(u)}/>" for u in units], "  </UnitDefinitions>",
             f'  <DefaultExperiment startTime="{DEFAULT_EXPERIMENT["startTime"]}" stopTime="{DEFAULT_EXPERIMENT["stopTime"]}"/>', "  <ModelVariables>"]
    for e in exposed:
        attrs, has_start = _CAUSALITY1[e.var.kind]
        start = f' start="{_num(e.to_fmu(e.var.start))}"' if has_start else ""
        lines.append(f'    <ScalarVariable name={quoteattr(e.name)} valueReference="{e.vr}" '
                     f'description={quoteattr(e.var.description)} {attrs}>')
        lines.append(f"      <Real{start} unit={quoteattr(e.unit)}/>")
        if e.var.kind == "output":
            # An empty DirectDependency: the output depends on no input (without it: on all of them).
            lines.append("      <DirectDependency/>")
        lines.append("    </ScalarVariable>")
    lines += ["  </ModelVariables>", "  <Implementation>", "    <CoSimulation_StandAlone>",
              '      <Capabilities canHandleVariableCommunicationStepSize="true" canHandleEvents="true" '
              'canRejectSteps="false" canInterpolateInputs="false" maxOutputDerivativeOrder="0" '
              'canRunAsynchronuously="false" canSignalEvents="false" canBeInstantiatedOnlyOncePerProcess="false" '
              'canNotUseMemoryManagementFunctions="true"/>',
              "    </CoSimulation_StandAlone>", "  </Implementation>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


# -- building --------------------------------------------------------------------------------------------------

def _gcc() -> str:
    gcc = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if not gcc:
        raise NativeBuildError("no C compiler found: install gcc (e.g. `apt-get install gcc`) or set CC to one; "
                               "the native FMUs are compiled at build time")
    return gcc


def _fmi_include_dir() -> Path:
    import fmpy

    inc = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (inc / "fmi2Functions.h").is_file():
        raise NativeBuildError(f"FMI headers not found in {inc} (they ship with fmpy)")
    return inc


def _check_platform() -> None:
    if sys.platform != "linux" or platform.machine() not in ("x86_64", "AMD64"):
        raise NativeBuildError(f"native FMUs are built for linux x86_64 only, not {sys.platform} {platform.machine()}")


def build_native_fmu(
    vessel: str,
    fmi_version: int,
    dest_path: Path,
    *,
    model_name: str | None = None,
    names: Mapping[str, str | None] | None = None,
    units: Mapping[str, tuple[str, float, float]] | None = None,
    description: str | None = None,
    force: bool = False,
) -> Path:
    """Build one native co-simulation FMU of ``vessel`` (``"milliampere"`` or ``"northern_clipper"``) at ``dest_path``.

    Args:
        fmi_version: 1, 2 or 3.
        model_name: model name and identifier (default Berth's: ``MilliAmpere`` / ``NorthernClipper``).
        names: Berth's canonical variable name -> FMU variable name; ``None`` hides a parameter (it keeps its
            default). Unlisted variables keep their canonical name.
        units: canonical name -> ``(unit_name, factor, offset)``: the FMU's value v relates to SI by
            ``SI = factor * v + offset`` (the C layer converts at set/get). Unlisted variables are in SI.
        force: rebuild even if the FMU at ``dest_path`` is up to date.

    Returns ``dest_path``. Raises NativeBuildError (no gcc, compile error, bad names or units).
    """
    if fmi_version not in FMI_VERSIONS:
        raise ValueError(f"fmi_version must be one of {FMI_VERSIONS}, got {fmi_version!r}")
    _check_platform()
    spec = _vessel(vessel)
    model_name = model_name or spec.model_name
    if not model_name.isidentifier():
        raise NativeBuildError(f"model name {model_name!r} must be a C identifier (it names the shared library)")
    description = description or spec.description
    exposed = _expose(spec, dict(names or {}), dict(units or {}), fmi_version)
    n_variables = len(exposed) + (1 if fmi_version == 3 else 0)
    sources = list(_CORE_SOURCES) + [spec.source, _LAYER[fmi_version]]

    variables_c = _variables_c(spec, exposed, fmi_version)
    h = hashlib.sha256()
    h.update(f"{model_name}\0fmi{fmi_version}\0{description}\0".encode())
    h.update(_config_h(spec, model_name, "", n_variables).encode() + variables_c.encode())
    h.update(repr([(e.name, e.unit, e.factor, e.offset) for e in exposed]).encode())
    for f in sources:
        h.update(f.encode() + b"\0" + (_SRC / f).read_bytes())
    h.update(Path(__file__).read_bytes())
    h.update(" ".join(_CFLAGS).encode())
    stamp = h.hexdigest()
    guid = "{" + str(uuid.UUID(stamp[:32])) + "}"

    dest_path = Path(dest_path)
    if not force and read_stamp(dest_path) == stamp:
        return dest_path

    generated = {"berth_config.h": _config_h(spec, model_name, guid, n_variables), "berth_variables.c": variables_c}
    all_sources = sources + list(generated)
    if fmi_version == 1:
        md = _md1(model_name, description, guid, exposed)
    elif fmi_version == 2:
        md = _md2(model_name, description, guid, exposed, all_sources)
    else:
        md = _md3(model_name, description, guid, exposed)

    gcc = _gcc()
    with tempfile.TemporaryDirectory(prefix="berth_native_") as tmp:
        tmp = Path(tmp)
        src = tmp / "sources"
        src.mkdir()
        for f in sources:
            shutil.copyfile(_SRC / f, src / f)
        for f, text in generated.items():
            (src / f).write_text(text)
        lib = tmp / f"{model_name}.so"
        cmd = [gcc, *_CFLAGS, f"-I{src}", f"-I{_fmi_include_dir()}", "-o", str(lib),
               *[str(src / f) for f in all_sources if f.endswith(".c")], "-lm"]
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True)
        except OSError as exc:
            raise NativeBuildError(f"could not run the C compiler {gcc!r}: {exc}") from exc
        if proc.returncode != 0 or not lib.is_file():
            raise NativeBuildError(f"gcc failed to build {model_name} (FMI {fmi_version}, exit {proc.returncode}):\n"
                                   f"{' '.join(cmd)}\n{proc.stdout}{proc.stderr}".rstrip())
        partial = tmp / "partial.fmu"
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("modelDescription.xml", md)
            z.write(lib, f"binaries/{_PLATFORM_DIR[fmi_version]}/{model_name}.so")
            for f in all_sources:
                z.write(src / f, f"sources/{f}")
            if fmi_version == 3:
                z.writestr("sources/buildDescription.xml", _build_description3(model_name, all_sources))
            z.writestr(STAMP, stamp)
        dest_path.parent.mkdir(parents=True, exist_ok=True)
        # Atomic, so a process loading the old FMU never reads a half-written file.
        tmp_target = dest_path.with_name(f".{dest_path.name}.{os.getpid()}.tmp")
        shutil.copyfile(partial, tmp_target)
        os.replace(tmp_target, dest_path)
    return dest_path


def build_native_fmus(
    dest: Path = Path("build/fmus"),
    names: Iterable[str] | None = None,
    *,
    force: bool = False,
    fmi_versions: Sequence[int] = (2, 3),
) -> dict[str, Path]:
    """Build Berth's native plant FMUs ``names`` (default ``FMU_NAMES``) with Berth's names, units in SI.

    FMI 2.0 goes to ``<dest>/native/<name>.fmu``, FMI 3.0 to ``<dest>/native3/<name>.fmu``. Returns
    ``"native/<name>"`` / ``"native3/<name>"`` -> path. Up-to-date FMUs are not rebuilt unless ``force``.
    """
    names = tuple(FMU_NAMES if names is None else names)
    unknown = [n for n in names if n not in _BY_MODEL]
    if unknown:
        raise ValueError(f"unknown native FMU name(s) {', '.join(map(repr, unknown))}; known: {', '.join(FMU_NAMES)}")
    folders = {2: "native", 3: "native3"}
    bad = [v for v in fmi_versions if v not in folders]
    if bad:
        raise ValueError(f"build_native_fmus builds FMI 2 and 3 (got {bad}); use build_native_fmu for FMI 1")
    dest = Path(dest)
    built: dict[str, Path] = {}
    for version in fmi_versions:
        for name in dict.fromkeys(names):
            key = f"{folders[version]}/{name}"
            built[key] = build_native_fmu(_BY_MODEL[name], version, dest / folders[version] / f"{name}.fmu",
                                          force=force)
    return built


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m fmus.native.build``: build the native FMUs and report where they are."""
    parser = argparse.ArgumentParser(prog="python -m fmus.native.build",
                                     description="Build Berth's plant FMUs as compiled C (FMI 2.0 and 3.0).")
    parser.add_argument("--dest", type=Path, default=Path("build/fmus"), help="output folder (build/fmus)")
    parser.add_argument("--names", nargs="+", choices=FMU_NAMES, default=list(FMU_NAMES),
                        help=f"FMUs to build (default: {' '.join(FMU_NAMES)})")
    parser.add_argument("--force", action="store_true", help="rebuild even if up to date")
    parser.add_argument("--validate", action="store_true", help="run fmpy validation on the results")
    args = parser.parse_args(argv)
    try:
        paths = build_native_fmus(args.dest, args.names, force=args.force)
    except NativeBuildError as exc:
        print(exc, file=sys.stderr)
        return 1
    status = 0
    for key, path in paths.items():
        print(f"{key}: {path}")
        if args.validate:
            from fmpy.validation import validate_fmu

            for problem in validate_fmu(str(path)):
                print(f"{path}: {problem}", file=sys.stderr)
                status = 1
    return status


if __name__ == "__main__":
    sys.exit(main())
