"""A system of FMUs as the plant: an SSP system structure (``.ssd``, or an ``.ssp`` archive; SSP 1.0, and 2.0
files of the same elements) or an OSP ``OspSystemStructure.xml``, stepped by Berth's fixed-step master.

What is read (anything else a file uses is refused by name, never ignored):

| | SSP (``SystemStructureDescription``) | OSP (``OspSystemStructure``) |
|---|---|---|
| components | ``Elements/Component`` (``name``, ``source``) | ``Simulators/Simulator`` (``name``, ``source``, ``stepSize``) |
| declared connectors | ``Connectors/Connector`` (``kind``, type, ``unit``): checked against the FMU | – |
| parameter values | ``ParameterBindings/ParameterBinding``: inline ``ParameterValues/ParameterSet`` or an ``.ssv`` ``source``; ``prefix`` | ``InitialValues/InitialValue`` |
| connections | ``Connections/Connection`` (``startElement.startConnector`` -> ``endElement.endConnector``) | ``Connections/VariableConnection`` (the output one to the input one) |
| linear transformations | ``ssc:LinearTransformation`` (``factor``, ``offset``) in a ``Connection`` | ``Functions/LinearTransformation`` between two ``SignalConnection``s (signals ``in``, ``out``) |
| step | – | ``BaseStepSize``; ``Algorithm`` must be ``fixedStep`` |

Sources are paths relative to the system file (an ``.ssp`` is unpacked into a private folder first). Components
may be FMI 1.0, 2.0 or 3.0 co-simulation FMUs (each one is an ``plant.fmu.FmuInstance``).

**The master** (``[vessel.master]`` in the scenario): every component steps at the run's communication step h, or
every ``m`` steps with step m·h (OSP ``stepSize`` / ``step_multiples``). At step k (t = k·h):

- ``jacobi`` (default; libcosim's fixed-step algorithm): every due component gets its connected inputs from the
  outputs *at t* (after the previous step), then all step; a connection delays by one step;
- ``gauss-seidel``: the components step one after the other in ``order`` (default: the file's order), each with
  the newest outputs of those before it (at t + h), so a chain in that order has no delay.

At initialization, connected values are exchanged in initialization mode (one round per component, each reading
every output and setting every connected input), as libcosim does, so a component's first step sees the others'
initial outputs. Before stepping, each component's inputs are written in one call: connected values (``value * factor + offset``,
then a unit conversion where both ends declare units of the same dimension that differ, unless the connection
has a transformation or ``suppressUnitConversion``), the run's commands for the inputs mapped to command roles,
and any scenario event's override (``plant.events``). After its step every output is read once and checked to be
finite. Outputs are those at the end of the step; a value is never recomputed within a step.

**Checks when the file is read** (each a ``SystemFileError``: a PlantConfigError, exit 2, naming the file, the
element as written and the problem): unreadable XML; a missing FMU; duplicate, unknown or misspelt components and
connectors; a connection that does not run from an output to an input, joins variables of different types, or
units of different dimensions; an input driven twice; an unknown parameter; unsupported elements; and an
**algebraic loop**: a cycle of connections through direct feedthrough (an output that the FMU's ModelStructure
says depends on one of its inputs; an FMU that declares no dependencies is taken to depend on all of them, as
the FMI standard says), reported with the cycle, never stepped.

**Roles** (``plant.interface``) are bound to component variables named ``component.variable`` in
``[vessel.ports]``; a role that is not mapped binds to the one variable of its name among all components, if
exactly one has it (``x`` -> ``hull.x``). Connected inputs are not available to roles. Every other real output is
an extra named ``component.variable``, recorded under ``plant/<component>/<variable>``.
"""
from __future__ import annotations

import copy
import difflib
import logging
import math
import shutil
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace

from .errors import PlantConfigError, PlantError
from .events import EventTargets, Target, classify
from .fmu import FmuInstance, PlantOutputs, read_fmu
from .interface import POSE_ROLES, VELOCITY_ROLES, PlantInterface, resolve_interface, roles_for
from .units import DIMENSIONS, KNOWN_UNITS

__all__ = ["ALGORITHMS", "SYSTEM_SUFFIXES", "SystemFileError", "SystemStructure", "SystemPlant", "is_system_file",
           "read_system"]

_log = logging.getLogger("berth.plant")
ALGORITHMS = ("jacobi", "gauss-seidel")
SYSTEM_SUFFIXES = (".ssd", ".ssp", ".xml")
_REAL_TYPES = ("Real", "Float64", "Float32")
_TYPE_CLASS = {"Real": "real", "Float64": "real", "Float32": "real", "Integer": "integer", "Int8": "integer",
               "Int16": "integer", "Int32": "integer", "Int64": "integer", "UInt8": "integer", "UInt16": "integer",
               "UInt32": "integer", "UInt64": "integer", "Enumeration": "integer", "Boolean": "boolean",
               "String": "string", "Binary": "binary", "Clock": "clock"}
_SSP_TYPES = {"Real": "real", "Float64": "real", "Float32": "real", "Integer": "integer", "Int32": "integer",
              "Int64": "integer", "Enumeration": "integer", "Boolean": "boolean", "String": "string",
              "Binary": "binary"}


class SystemFileError(PlantConfigError):
    """A system structure file that Berth cannot run as written (exit 2)."""


def is_system_file(path: str | Path) -> bool:
    """True if ``path`` names a system structure (.ssd, .ssp, or an OSP .xml) rather than an FMU."""
    return Path(path).suffix.lower() in SYSTEM_SUFFIXES


# -------------------------------------------------------------------------------------------------------------
# The structure, as read
# -------------------------------------------------------------------------------------------------------------
@dataclass
class ComponentSpec:
    name: str
    source: Path
    element: str
    """The element as written (for messages)."""
    parameters: dict[str, tuple[float, str]] = field(default_factory=dict)
    """variable -> (value, the element that gives it)."""
    step_size: float | None = None
    connectors: dict[str, tuple[str, str | None, str | None, str]] = field(default_factory=dict)
    """SSP declared connectors: name -> (kind, type class or None, unit or None, element)."""
    md: object = None


@dataclass
class ConnectionSpec:
    src: tuple[str, str]
    dst: tuple[str, str]
    element: str
    factor: float = 1.0
    offset: float = 0.0
    transformed: bool = False
    suppress_units: bool = False


@dataclass
class SystemStructure:
    path: Path
    kind: str
    """``SSP 1.0`` | ``SSP 2.0`` | ``OSP``."""
    name: str
    components: list[ComponentSpec]
    connections: list[ConnectionSpec]
    base_step: float | None = None
    warnings: list[str] = field(default_factory=list)
    root: Path | None = None
    """Where sources resolve (the file's folder, or the unpacked .ssp)."""
    unpacked: Path | None = None
    """The private folder an .ssp was unpacked into (removed by ``close``)."""

    def component(self, name: str) -> ComponentSpec:
        return next(c for c in self.components if c.name == name)

    def close(self) -> None:
        if self.unpacked is not None:
            shutil.rmtree(self.unpacked, ignore_errors=True)
            self.unpacked = None


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _children(el: ET.Element, name: str) -> list[ET.Element]:
    return [c for c in el if _local(c.tag) == name]


def _child(el: ET.Element, name: str) -> ET.Element | None:
    found = _children(el, name)
    return found[0] if found else None


def _show(el: ET.Element) -> str:
    """The element's start tag as written (without namespaces), for messages."""
    attrs = " ".join(f'{k.rsplit("}", 1)[-1]}="{v}"' for k, v in el.attrib.items())
    return f"<{_local(el.tag)}{' ' + attrs if attrs else ''}>"


class _File:
    """Error messages of one system file."""

    def __init__(self, path: Path):
        self.path = path

    def error(self, el: ET.Element | str | None, problem: str) -> SystemFileError:
        where = "" if el is None else f" {el if isinstance(el, str) else _show(el)}:"
        return SystemFileError(f"{self.path}:{where} {problem}")

    def number(self, el: ET.Element, attr: str, default: float | None = None) -> float:
        raw = el.get(attr)
        if raw is None:
            if default is None:
                raise self.error(el, f"attribute {attr!r} is missing")
            return default
        try:
            value = float(raw)
        except ValueError:
            raise self.error(el, f"{attr} = {raw!r} is not a number") from None
        if not math.isfinite(value):
            raise self.error(el, f"{attr} = {raw!r} is not finite")
        return value

    def attr(self, el: ET.Element, attr: str) -> str:
        value = el.get(attr)
        if not value:
            raise self.error(el, f"attribute {attr!r} is missing")
        return value


def _parse_xml(f: _File, data: bytes | None = None) -> ET.Element:
    try:
        return ET.fromstring(data) if data is not None else ET.parse(f.path).getroot()
    except ET.ParseError as exc:
        raise f.error(None, f"not well-formed XML: {exc}") from None
    except OSError as exc:
        raise f.error(None, f"cannot read it: {exc.strerror or exc}") from None


def _source(f: _File, root: Path, el: ET.Element, raw: str) -> Path:
    text = raw[5:] if raw.startswith("file:") else raw
    if "://" in text:
        raise f.error(el, f"source {raw!r}: Berth loads FMU files; a URI scheme is not supported")
    return (root / text).resolve() if not Path(text).is_absolute() else Path(text)


def _value(f: _File, holder: ET.Element, what: str) -> tuple[float, str]:
    """The (Real) value of a parameter or initial value element."""
    for child in holder:
        kind = _local(child.tag)
        if kind in ("Real", "Float64", "Float32"):
            return f.number(child, "value"), kind
        if kind in ("Integer", "Int32", "Boolean", "String", "Enumeration"):
            raise f.error(holder, f"{what} is {kind}: Berth sets real-valued parameters only")
    raise f.error(holder, f"{what} has no value element (e.g. <Real value=\"1.0\"/>)")


def read_system(path: str | Path) -> SystemStructure:
    """Read a system structure file (.ssd, .ssp or OSP .xml); SystemFileError naming the file and element."""
    path = Path(path)
    if not path.is_file():
        raise SystemFileError(f"{path}: no such system structure file")
    suffix = path.suffix.lower()
    if suffix == ".ssp":
        return _read_ssp_archive(path)
    f = _File(path)
    root_el = _parse_xml(f)
    kind = _local(root_el.tag)
    if kind == "SystemStructureDescription":
        return _read_ssd(f, root_el, path.parent)
    if kind == "OspSystemStructure":
        return _read_osp(f, root_el, path.parent)
    raise f.error(root_el, "not a system structure: the root element must be <SystemStructureDescription> (SSP) "
                           "or <OspSystemStructure> (OSP)")


def _read_ssp_archive(path: Path) -> SystemStructure:
    f = _File(path)
    try:
        with zipfile.ZipFile(path) as z:
            names = z.namelist()
            if "SystemStructure.ssd" not in names:
                raise f.error(None, "an .ssp archive must hold SystemStructure.ssd at its root; it holds: "
                                    + ", ".join(names[:10]))
            unpacked = Path(tempfile.mkdtemp(prefix="berth-ssp-"))
            for name in names:
                target = (unpacked / name).resolve()
                if not target.is_relative_to(unpacked.resolve()):
                    shutil.rmtree(unpacked, ignore_errors=True)
                    raise f.error(None, f"archive member {name!r} points outside the archive")
            z.extractall(unpacked)
    except zipfile.BadZipFile as exc:
        raise f.error(None, f"not a zip archive: {exc}") from None
    try:
        inner = _parse_xml(_File(path), (unpacked / "SystemStructure.ssd").read_bytes())
        if _local(inner.tag) != "SystemStructureDescription":
            raise f.error(inner, "SystemStructure.ssd is not an SSP system structure description")
        structure = _read_ssd(_File(path), inner, unpacked)
    except Exception:
        shutil.rmtree(unpacked, ignore_errors=True)
        raise
    structure.unpacked = unpacked
    return structure


def _read_ssd(f: _File, root_el: ET.Element, root: Path) -> SystemStructure:
    version = root_el.get("version", "1.0")
    if version not in ("1.0", "2.0"):
        raise f.error(root_el, f"SSP version {version!r}; Berth reads SSP 1.0 and 2.0")
    system = _child(root_el, "System")
    if system is None:
        raise f.error(root_el, "no <System> element")
    components: list[ComponentSpec] = []
    elements = _child(system, "Elements")
    for el in list(elements) if elements is not None else []:
        tag = _local(el.tag)
        if tag == "System":
            raise f.error(el, "nested systems are not supported; flatten the system into one <System>")
        if tag == "SignalDictionaryReference":
            raise f.error(el, "signal dictionaries are not supported; connect the connectors directly")
        if tag != "Component":
            continue
        name = f.attr(el, "name")
        ctype = el.get("type", "application/x-fmu-sharedlibrary")
        if ctype != "application/x-fmu-sharedlibrary":
            raise f.error(el, f"component type {ctype!r}: Berth runs FMU components "
                              "(application/x-fmu-sharedlibrary)")
        comp = ComponentSpec(name, _source(f, root, el, f.attr(el, "source")), _show(el))
        connectors = _child(el, "Connectors")
        for c in _children(connectors, "Connector") if connectors is not None else []:
            cname, ckind = f.attr(c, "name"), c.get("kind", "")
            type_el = next((t for t in c if _local(t.tag) in _SSP_TYPES), None)
            tclass = _SSP_TYPES[_local(type_el.tag)] if type_el is not None else None
            unit = type_el.get("unit") if type_el is not None else None
            comp.connectors[cname] = (ckind, tclass, unit, _show(c))
        for binding in _bindings(f, el, root):
            for pname, value in binding.items():
                comp.parameters[pname] = value
        components.append(comp)
    # system-level bindings: names component.variable
    for binding in _bindings(f, system, root):
        for pname, (value, where) in binding.items():
            cname, _, var = pname.partition(".")
            comp = next((c for c in components if c.name == cname), None)
            if comp is None or not var:
                raise f.error(where, f"system parameter {pname!r} does not name a component's variable "
                                     f"(component.variable; components: {', '.join(c.name for c in components)})")
            comp.parameters[var] = (value, where)
    connections: list[ConnectionSpec] = []
    conns = _child(system, "Connections")
    for c in _children(conns, "Connection") if conns is not None else []:
        start_el, end_el = c.get("startElement"), c.get("endElement")
        if not start_el or not end_el:
            raise f.error(c, "a connection to a connector of the system itself: Berth binds the run's signals to "
                             "component connectors through roles ([vessel.ports]); connect components directly")
        spec = ConnectionSpec((start_el, f.attr(c, "startConnector")), (end_el, f.attr(c, "endConnector")), _show(c),
                              suppress_units=c.get("suppressUnitConversion", "false") == "true")
        for t in c:
            tt = _local(t.tag)
            if tt == "LinearTransformation":
                spec.factor, spec.offset = f.number(t, "factor", 1.0), f.number(t, "offset", 0.0)
                spec.transformed = True
            elif tt in ("BooleanMappingTransformation", "IntegerMappingTransformation",
                        "EnumerationMappingTransformation"):
                raise f.error(c, f"{tt} is not supported (Berth connects real-valued variables)")
        connections.append(spec)
    return SystemStructure(f.path, f"SSP {version}", system.get("name", f.path.stem), components, connections,
                           root=root)


def _bindings(f: _File, owner: ET.Element, root: Path) -> list[dict[str, tuple[float, str]]]:
    """The parameter values of ``owner``'s ParameterBindings: name -> (value, element), prefix removed."""
    out = []
    holder = _child(owner, "ParameterBindings")
    for b in _children(holder, "ParameterBinding") if holder is not None else []:
        if _child(b, "ParameterMapping") is not None:
            raise f.error(b, "parameter mappings are not supported; name the parameters as the FMU does")
        source = b.get("source")
        if source:
            ssv_path = _source(f, root, b, source)
            if not ssv_path.is_file():
                raise f.error(b, f"parameter file {source!r} not found (looked for {ssv_path})")
            sets = [_parse_xml(_File(ssv_path))]
        else:
            values = _child(b, "ParameterValues")
            sets = _children(values, "ParameterSet") if values is not None else []
        prefix = b.get("prefix", "")
        values_of: dict[str, tuple[float, str]] = {}
        for pset in sets:
            params = _child(pset, "Parameters")
            for p in _children(params, "Parameter") if params is not None else []:
                name = f.attr(p, "name")
                if prefix:
                    if not name.startswith(prefix):
                        continue
                    name = name[len(prefix):]
                values_of[name] = (_value(f, p, f"parameter {name!r}")[0], _show(p))
        out.append(values_of)
    return out


def _read_osp(f: _File, root_el: ET.Element, root: Path) -> SystemStructure:
    algorithm = _child(root_el, "Algorithm")
    if algorithm is not None and (algorithm.text or "").strip() not in ("", "fixedStep"):
        raise f.error(algorithm, f"algorithm {algorithm.text.strip()!r}: Berth's master is fixed-step (fixedStep)")
    base = _child(root_el, "BaseStepSize")
    base_step = None
    if base is not None:
        try:
            base_step = float((base.text or "").strip())
        except ValueError:
            raise f.error(base, f"BaseStepSize {base.text!r} is not a number") from None
    components: list[ComponentSpec] = []
    sims = _child(root_el, "Simulators")
    for el in _children(sims, "Simulator") if sims is not None else []:
        comp = ComponentSpec(f.attr(el, "name"), _source(f, root, el, f.attr(el, "source")), _show(el))
        if el.get("stepSize") is not None:
            comp.step_size = f.number(el, "stepSize")
        ivs = _child(el, "InitialValues")
        for iv in _children(ivs, "InitialValue") if ivs is not None else []:
            var = f.attr(iv, "variable")
            comp.parameters[var] = (_value(f, iv, f"initial value of {var!r}")[0], _show(iv))
        components.append(comp)
    functions: dict[str, tuple[float, float, str]] = {}
    funcs = _child(root_el, "Functions")
    for fn in list(funcs) if funcs is not None else []:
        tag = _local(fn.tag)
        if tag != "LinearTransformation":
            raise f.error(fn, f"function {tag!r} is not supported (Berth supports LinearTransformation)")
        functions[f.attr(fn, "name")] = (f.number(fn, "factor", 1.0), f.number(fn, "offset", 0.0), _show(fn))
    connections: list[ConnectionSpec] = []
    signal_in: dict[str, tuple[tuple[str, str], str]] = {}
    signal_out: dict[str, list[tuple[tuple[str, str], str]]] = {}
    conns = _child(root_el, "Connections")
    for c in list(conns) if conns is not None else []:
        tag = _local(c.tag)
        if tag == "VariableConnection":
            ends = _children(c, "Variable")
            if len(ends) != 2:
                raise f.error(c, "a VariableConnection needs two <Variable simulator=\"...\" name=\"...\"/>")
            a, b = ((f.attr(v, "simulator"), f.attr(v, "name")) for v in ends)
            connections.append(ConnectionSpec(a, b, _show(c)))  # direction fixed by causality when checked
        elif tag == "SignalConnection":
            var, sig = _child(c, "Variable"), _child(c, "Signal")
            if var is None or sig is None:
                raise f.error(c, "a SignalConnection needs a <Variable> and a <Signal>")
            fname, sname = f.attr(sig, "function"), f.attr(sig, "name")
            if fname not in functions:
                raise f.error(sig, f"no function {fname!r} in <Functions> (functions: "
                                   f"{', '.join(functions) or 'none'})")
            end = (f.attr(var, "simulator"), f.attr(var, "name"))
            if sname == "in":
                signal_in[fname] = (end, _show(c))
            elif sname == "out":
                signal_out.setdefault(fname, []).append((end, _show(c)))
            else:
                raise f.error(sig, f"signal {sname!r}: a LinearTransformation has the signals 'in' and 'out'")
        else:
            raise f.error(c, f"{tag} is not supported; connect the variables one by one (VariableConnection)")
    for fname, (factor, offset, where) in functions.items():
        if fname not in signal_in or fname not in signal_out:
            raise f.error(where, "a LinearTransformation needs a SignalConnection to its 'in' and to its 'out'")
        src, _ = signal_in[fname]
        for dst, shown in signal_out[fname]:
            connections.append(ConnectionSpec(src, dst, f"{where} ({shown})", factor, offset, transformed=True))
    name = root_el.get("name") or f.path.parent.name or f.path.stem
    return SystemStructure(f.path, "OSP", name, components, connections, base_step=base_step, root=root)


# -------------------------------------------------------------------------------------------------------------
# Checks against the FMUs
# -------------------------------------------------------------------------------------------------------------
def _unit_of(var, md) -> tuple[tuple, float, float, str] | None:
    """(SI exponents, factor, offset, unit name) of ``var``'s declared unit, or None if unknown."""
    unit = var.unit or (var.declaredType.unit if getattr(var, "declaredType", None) is not None else None)
    if not unit:
        return None
    definition = next((u for u in (md.unitDefinitions or []) if u.name == unit), None)
    if definition is not None and definition.baseUnit is not None:
        bu = definition.baseUnit
        exps = tuple(int(getattr(bu, k, 0) or 0) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"))
        return exps, float(bu.factor), float(bu.offset), unit
    known = KNOWN_UNITS.get(unit)
    if known is None:
        return None
    d = DIMENSIONS[known[0]][0]
    exps = tuple(d.get(k, 0) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"))
    return exps, known[1], known[2], unit


def _depends_on(md) -> dict[str, set[str] | None]:
    """Output name -> the input names it depends on directly (None: not declared, i.e. all of them)."""
    out: dict[str, set[str] | None] = {}
    for u in md.outputs or []:
        deps = u.dependencies
        out[u.variable.name] = None if deps is None else {d.name for d in deps if d.causality == "input"}
    return out


def check_structure(s: SystemStructure) -> None:
    """Load every component's model description and check the structure against them."""
    f = _File(s.path)
    seen: set[str] = set()
    for c in s.components:
        if c.name in seen:
            raise f.error(c.element, f"two components are named {c.name!r}; names must be unique")
        if "." in c.name:
            raise f.error(c.element, f"component name {c.name!r} contains '.', which Berth uses to join component "
                                     "and variable (component.variable); rename it")
        seen.add(c.name)
        if not c.source.is_file():
            raise f.error(c.element, f"component {c.name!r}: no such FMU: {c.source}")
        try:
            c.md = read_fmu(c.source)
        except PlantConfigError as exc:
            raise f.error(c.element, f"component {c.name!r}: {exc}") from None
        variables = {v.name: v for v in c.md.modelVariables}
        for var, (value, where) in c.parameters.items():
            v = variables.get(var)
            if v is None:
                close = difflib.get_close_matches(var, list(variables), n=1)
                raise f.error(where, f"component {c.name!r} ({c.source.name}) has no variable {var!r}"
                                     + (f" (did you mean {close[0]!r}?)" if close else ""))
            if v.causality not in ("parameter", "input"):
                raise f.error(where, f"{c.name}.{var} is a {v.causality}: only parameters and inputs take a value")
            if _TYPE_CLASS.get(v.type) != "real":
                raise f.error(where, f"{c.name}.{var} is {v.type}: Berth sets real-valued parameters only")
        for cname, (kind, tclass, unit, where) in c.connectors.items():
            v = variables.get(cname)
            if v is None:
                close = difflib.get_close_matches(cname, list(variables), n=1)
                raise f.error(where, f"connector {cname!r}: component {c.name!r} ({c.source.name}) has no variable "
                                     f"of that name" + (f" (did you mean {close[0]!r}?)" if close else ""))
            if kind and kind not in ("inout",) and kind != v.causality and not (
                    kind == "calculatedParameter" and v.causality == "calculatedParameter"):
                raise f.error(where, f"connector {cname!r} is declared {kind!r}, but {c.name}.{cname} is a "
                                     f"{v.causality}")
            if tclass is not None and _TYPE_CLASS.get(v.type) != tclass:
                raise f.error(where, f"type mismatch: connector {cname!r} is declared {tclass}, but "
                                     f"{c.name}.{cname} is {v.type}")
    names = [c.name for c in s.components]
    driven: dict[tuple[str, str], str] = {}
    for conn in s.connections:
        ends = []
        for comp_name, var_name in (conn.src, conn.dst):
            if comp_name not in names:
                close = difflib.get_close_matches(comp_name, names, n=1)
                raise f.error(conn.element, f"unknown component {comp_name!r}"
                                            + (f" (did you mean {close[0]!r}?)" if close else "")
                                            + f"; components: {', '.join(names)}")
            comp = s.component(comp_name)
            variables = {v.name: v for v in comp.md.modelVariables}
            v = variables.get(var_name)
            if v is None:
                close = difflib.get_close_matches(var_name, list(variables), n=1)
                raise f.error(conn.element, f"component {comp_name!r} ({comp.source.name}) has no connector "
                                            f"{var_name!r}" + (f" (did you mean {close[0]!r}?)" if close else ""))
            ends.append(v)
        a, b = ends
        if s.kind == "OSP" and not conn.transformed and a.causality == "input" and b.causality == "output":
            conn.src, conn.dst = conn.dst, conn.src  # OSP names the two ends in any order
            a, b = b, a
        if a.causality != "output" or b.causality != "input":
            raise f.error(conn.element, f"a connection runs from an output to an input; "
                                        f"{conn.src[0]}.{conn.src[1]} is a {a.causality} and "
                                        f"{conn.dst[0]}.{conn.dst[1]} is a {b.causality}")
        ta, tb = _TYPE_CLASS.get(a.type, a.type), _TYPE_CLASS.get(b.type, b.type)
        if ta != tb:
            raise f.error(conn.element, f"type mismatch: {conn.src[0]}.{conn.src[1]} is {a.type}, "
                                        f"{conn.dst[0]}.{conn.dst[1]} is {b.type}")
        if ta != "real":
            raise f.error(conn.element, f"{conn.src[0]}.{conn.src[1]} and {conn.dst[0]}.{conn.dst[1]} are {a.type}: "
                                        "Berth's master exchanges real-valued variables only")
        if conn.dst in driven:
            raise f.error(conn.element, f"{conn.dst[0]}.{conn.dst[1]} is already driven by {driven[conn.dst]}; an "
                                        "input takes one connection")
        driven[conn.dst] = f"{conn.src[0]}.{conn.src[1]}"
        ua, ub = _unit_of(a, s.component(conn.src[0]).md), _unit_of(b, s.component(conn.dst[0]).md)
        if ua is not None and ub is not None and not conn.transformed and not conn.suppress_units:
            if ua[0] != ub[0]:
                raise f.error(conn.element, f"unit mismatch: {conn.src[0]}.{conn.src[1]} is in {ua[3]!r} and "
                                            f"{conn.dst[0]}.{conn.dst[1]} in {ub[3]!r}, of different dimensions")
            if (ua[1], ua[2]) != (ub[1], ub[2]):  # same dimension, other scale: convert through SI
                conn.factor, conn.offset = ua[1] / ub[1], (ua[2] - ub[2]) / ub[1]
                s.warnings.append(f"{conn.src[0]}.{conn.src[1]} ({ua[3]}) -> {conn.dst[0]}.{conn.dst[1]} ({ub[3]}): "
                                  f"converted, x {conn.factor:g} + {conn.offset:g}")
    _check_loops(s, f)


def _check_loops(s: SystemStructure, f: _File) -> None:
    """A cycle of connections through direct feedthrough is an algebraic loop: SystemFileError naming it."""
    edges: dict[tuple[str, str], list[tuple[str, str]]] = {}
    for conn in s.connections:
        edges.setdefault(conn.src, []).append(conn.dst)
    connected_inputs: dict[str, list[str]] = {}
    for conn in s.connections:
        connected_inputs.setdefault(conn.dst[0], []).append(conn.dst[1])
    for c in s.components:
        deps = _depends_on(c.md)
        for out_name, on in deps.items():
            for inp in connected_inputs.get(c.name, []):
                if on is None or inp in on:
                    edges.setdefault((c.name, inp), []).append((c.name, out_name))
    state: dict[tuple[str, str], int] = {}
    stack: list[tuple[str, str]] = []

    def visit(node) -> list | None:
        state[node] = 1
        stack.append(node)
        for nxt in edges.get(node, []):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if state.get(nxt) is None:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in list(edges):
        if state.get(node) is None:
            cycle = visit(node)
            if cycle:
                path = " -> ".join(f"{a}.{b}" for a, b in cycle)
                undeclared = sorted({a for a, _ in cycle if any(v is None for v in _depends_on(s.component(a).md).values())})
                note = (f"; {', '.join(undeclared)} declare(s) no output dependencies, which FMI reads as 'depends on "
                        "every input'" if undeclared else "")
                raise f.error(None, f"algebraic loop: {path} (each output depends directly on the input before it)"
                                    f"{note}. Break it: a component with state between, or declare the FMU's "
                                    "ModelStructure dependencies")


# -------------------------------------------------------------------------------------------------------------
# The plant
# -------------------------------------------------------------------------------------------------------------
class _Comp:
    """One component at run time."""

    def __init__(self, spec: ComponentSpec, multiple: int, index: int):
        self.spec, self.name, self.multiple, self.index = spec, spec.name, multiple, index
        self.inst = FmuInstance(spec.source, spec.md, instance_name=spec.name,
                                label=f"component {spec.name!r} (FMU {spec.md.modelName!r}, {spec.source.name})")
        self.vars = {v.name: v for v in spec.md.modelVariables}
        self.in_names: list[str] = []
        self.in_vrs: list[int] = []
        self.src: list[int] = []
        """Per connected input: index into the output cache."""
        self.lin: list[tuple[float, float] | None] = []
        self.ext: list[int] = []
        """Per command input: index into the command vector."""
        self.out_names: list[str] = []
        self.out_vrs: list[int] = []
        self.out0 = 0
        """Where this component's outputs start in the cache."""


@dataclass
class MasterOptions:
    algorithm: str = "jacobi"
    order: Sequence[str] = ()
    step_multiples: Mapping[str, int] = field(default_factory=dict)


class SystemPlant:
    """A system of FMUs as the plant, with the surface of ``plant.fmu.FmuPlant``."""

    def __init__(self, path: str | Path, vessel_commands: Sequence[str], *, inputs: str = "thrusters",
                 outputs: str = "eta_nu", ports: Mapping[str, object] | None = None,
                 unzip_dir: str | Path | None = None, key: str = "vessel.ports", step_s: float = 0.1,
                 master: MasterOptions | None = None, master_key: str = "vessel.master"):
        self.path = Path(path)
        self.structure = read_system(self.path)
        try:
            self._init(vessel_commands, inputs, outputs, ports, unzip_dir, key, step_s, master or MasterOptions(),
                       master_key)
        except Exception:
            self.structure.close()
            raise

    def _init(self, vessel_commands, inputs, outputs, ports, unzip_dir, key, step_s, master, master_key):
        s = self.structure
        check_structure(s)
        self.name = s.name
        self.h = step_s
        f = _File(self.path)
        if master.algorithm not in ALGORITHMS:
            raise SystemFileError(f"{master_key}.algorithm = {master.algorithm!r} is not one of "
                                  f"{', '.join(map(repr, ALGORITHMS))}")
        self.algorithm = master.algorithm
        names = [c.name for c in s.components]
        for what, given in (("order", list(master.order)), ("step_multiples", list(master.step_multiples))):
            bad = [n for n in given if n not in names]
            if bad:
                raise SystemFileError(f"{master_key}.{what}: {self.path} has no component {bad[0]!r} "
                                      f"(components: {', '.join(names)})")
        if master.order and sorted(master.order) != sorted(names):
            missing = [n for n in names if n not in master.order]
            raise SystemFileError(f"{master_key}.order must list every component once: "
                                  + (f"missing {', '.join(missing)}" if missing else "a component is listed twice"))
        if s.base_step is not None and abs(s.base_step - step_s) > 1e-12:
            s.warnings.append(f"{self.path}: BaseStepSize {s.base_step:g} s differs from the run's step "
                              f"{step_s:g} s: the run's step is used")
        multiples: dict[str, int] = {}
        for c in s.components:
            m = master.step_multiples.get(c.name)
            if m is None and c.step_size is not None:
                ratio = c.step_size / step_s
                m = round(ratio)
                if m < 1 or abs(ratio - m) > 1e-9 * max(1.0, ratio):
                    raise f.error(c.element, f"stepSize {c.step_size:g} s is not a whole multiple of the run's step "
                                             f"{step_s:g} s")
            m = 1 if m is None else int(m)
            if m < 1:
                raise SystemFileError(f"{master_key}.step_multiples.{c.name} = {m}: must be a whole number >= 1")
            multiples[c.name] = m
        order = list(master.order) or names
        self.comps = [_Comp(s.component(n), multiples[n], i) for i, n in enumerate(order)]
        # the output cache: every real output of every component, in order
        n = 0
        for c in self.comps:
            c.out_names = [v.name for v in c.spec.md.modelVariables
                           if v.causality == "output" and v.type in _REAL_TYPES]
            c.out_vrs = [c.vars[o].valueReference for o in c.out_names]
            c.out0 = n
            n += len(c.out_names)
        self._cache = [0.0] * n
        self._slot = {(c.name, o): c.out0 + i for c in self.comps for i, o in enumerate(c.out_names)}
        connected = {conn.dst: conn for conn in s.connections}
        # the interface: roles on the exposed variables (component.variable), through a synthetic description
        exposed = []
        self._var_at: list[tuple[_Comp, object]] = []
        for c in self.comps:
            for v in c.spec.md.modelVariables:
                if (c.name, v.name) in connected:
                    continue
                sv = copy.copy(v)
                sv.name = f"{c.name}.{v.name}"
                sv.valueReference = len(self._var_at)
                self._var_at.append((c, v))
                exposed.append(sv)
        units = []
        for c in self.comps:
            units += [u for u in (c.spec.md.unitDefinitions or []) if u.name not in {x.name for x in units}]
        self.md = SimpleNamespace(fmiVersion=s.kind, modelName=s.name, modelVariables=exposed, unitDefinitions=units,
                                  guid="", coSimulation=True)
        ports = dict(ports or {})
        roles = roles_for(vessel_commands, inputs, outputs)
        for role_name, role in roles.items():
            if role_name in ports:
                continue
            hits = [sv.name for sv in exposed if sv.name.split(".", 1)[1] == role_name and role.accepts(sv.causality)
                    and sv.type in _REAL_TYPES]
            if len(hits) == 1:
                ports[role_name] = hits[0]
        where = f"system {self.path.name} ({s.kind}, {len(self.comps)} components)"
        self.interface: PlantInterface = resolve_interface(self.md, vessel_commands=vessel_commands, inputs=inputs,
                                                           outputs=outputs, ports=ports, where=where, key=key)
        itf = self.interface
        # a component's free inputs (a thruster's health) are there for scenario events: said once, not warned
        free = [w for w in itf.warnings if "is not mapped to a role" in w]
        itf.warnings[:] = list(s.warnings) + [w for w in itf.warnings if w not in free]
        if free:
            _log.info("%s: inputs no role drives (they keep their start values unless an event sets them): %s",
                      self.path.name, ", ".join(itf.unmapped_inputs))
        # per component: connected inputs, then command inputs
        for c in self.comps:
            for conn in s.connections:
                if conn.dst[0] == c.name:
                    c.in_names.append(conn.dst[1])
                    c.in_vrs.append(c.vars[conn.dst[1]].valueReference)
                    c.src.append(self._slot[conn.src])
                    c.lin.append(None if (conn.factor, conn.offset) == (1.0, 0.0) else (conn.factor, conn.offset))
        self._cmd_conv = []
        for j, role in enumerate(itf.commands):
            c, v = self._var_at[itf.ports[role].value_reference]
            c.in_names.append(v.name)
            c.in_vrs.append(v.valueReference)
            c.ext.append(j)
            self._cmd_conv.append(itf.ports[role].conversion)
        self._cmd_identity = all(conv.identity for conv in self._cmd_conv)
        self._cmd: list[float] = [0.0] * len(itf.commands)
        for c in self.comps:
            c.n_conn = len(c.src)
            c.slots = [(c.index, nm) for nm in c.in_names]
            c.any_lin = any(x is not None for x in c.lin)
        # the roles' outputs: cache slots and conversions
        out_roles = list(POSE_ROLES) + ([*VELOCITY_ROLES] if itf.has_velocity else [])
        self._fb_roles = list(itf.feedback_roles())
        self._out_roles = out_roles + self._fb_roles
        self._has_nu = itf.has_velocity
        self._out_slots = []
        for r in self._out_roles:
            c, v = self._var_at[itf.ports[r].value_reference]
            self._out_slots.append(self._slot[(c.name, v.name)])
        self._out_conv = [itf.ports[r].conversion for r in self._out_roles]
        self._extra_names = list(itf.extra_outputs)
        self._extra_slots = []
        for name in self._extra_names:
            c, v = self._var_at[itf.extra_outputs[name]]
            self._extra_slots.append(self._slot[(c.name, v.name)])
        self._unzip = Path(unzip_dir) if unzip_dir else None
        self._own_unzip = False
        self._k = 0
        self._open = False
        self._targets = EventTargets(self._event_target)
        for w in itf.warnings:
            _log.warning("%s", w)

    # -- what it is ----------------------------------------------------------------------------------------
    @property
    def fmu(self):
        """Truthy while the components are instantiated (as ``FmuPlant.fmu``)."""
        return self if self._open else None

    @property
    def t(self) -> float:
        return self._k * self.h

    def describe(self) -> dict:
        """The system as plain data (for summary.json)."""
        return {"file": str(self.path), "kind": self.structure.kind, "algorithm": self.algorithm,
                "components": [{"name": c.name, "fmu": str(c.spec.source), "model": c.spec.md.modelName,
                                "fmi_version": c.spec.md.fmiVersion, "step_multiple": c.multiple}
                               for c in self.comps],
                "connections": [{"from": ".".join(x.src), "to": ".".join(x.dst),
                                 **({"factor": x.factor, "offset": x.offset} if (x.factor, x.offset) != (1.0, 0.0)
                                    else {})} for x in self.structure.connections]}

    # -- events --------------------------------------------------------------------------------------------
    def _event_target(self, target: str) -> Target:
        where = f"system {self.path.name}"
        port = self.interface.ports.get(target)
        if port is not None:
            c, v = self._var_at[port.value_reference]
            conv = port.conversion
        else:
            cname, _, vname = target.partition(".")
            c = next((x for x in self.comps if x.name == cname), None)
            if c is None or not vname:
                close = difflib.get_close_matches(target, [f"{x.name}.{n}" for x in self.comps for n in x.vars], n=1)
                raise PlantConfigError(
                    f"events: target {target!r}: {where} has no role or component variable of that name (a system's "
                    f"variables are component.variable; components: {', '.join(x.name for x in self.comps)})"
                    + (f"; did you mean {close[0]!r}?" if close else ""))
            v = c.vars.get(vname)
            if v is None:
                close = difflib.get_close_matches(vname, list(c.vars), n=1)
                raise PlantConfigError(f"events: target {target!r}: component {c.name!r} ({c.spec.source.name}) has "
                                       f"no variable {vname!r}" + (f" (did you mean {close[0]!r}?)" if close else ""))
            conv = None
        classify(v, f"component {c.name!r} of {where}", target)
        label = f"{c.name}.{v.name}"
        if v.causality == "input" and v.name in c.in_names:
            return Target(label, "driven", slot=(c.index, v.name), conversion=conv)
        return Target(label, "free", instance=c.inst, value_reference=v.valueReference, conversion=conv)

    def check_event_target(self, target: str, action: str) -> None:
        self._targets.resolve(target, action)

    def apply_event(self, target: str, action: str, value: float) -> str:
        return self._targets.apply(target, action, value)

    # -- life cycle ----------------------------------------------------------------------------------------
    def setup(self, parameters: Mapping[str, float], start_time: float = 0.0) -> None:
        """Open every component (in order), set the file's parameter values and the roles' (``parameters``, SI;
        the scenario wins over the file), initialise at ``start_time`` and read the first outputs."""
        if self._unzip is None:
            self._unzip = Path(tempfile.mkdtemp(prefix="berth-system-"))
            self._own_unzip = True
        by_comp: dict[str, dict[int, float]] = {c.name: {} for c in self.comps}
        for c in self.comps:
            for var, (value, _) in c.spec.parameters.items():
                by_comp[c.name][c.vars[var].valueReference] = value
        for role, value in parameters.items():
            port = self.interface.ports.get(role)
            if port is not None:
                c, v = self._var_at[port.value_reference]
                by_comp[c.name][v.valueReference] = port.conversion.from_si(float(value))
        self._open = True
        for c in self.comps:
            c.inst.open(self._unzip / c.name)
            c.inst.bind(c.in_vrs, c.out_vrs)
            c.inst.enter(start_time, list(by_comp[c.name].items()))
        # connected values through initialization, as libcosim does: one round per component (enough for a chain
        # through all of them), each reading every output and setting every connected input
        if self.structure.connections:
            for _ in range(len(self.comps)):
                for c in self.comps:
                    self._cache[c.out0:c.out0 + len(c.out_vrs)] = c.inst.get_bound()
                for c in self.comps:
                    if c.n_conn:
                        c.inst.set(c.in_vrs[:c.n_conn], self._inputs_of(c)[:c.n_conn])
        for c in self.comps:
            c.inst.exit()
        self._k = int(round(start_time / self.h))
        for c in self.comps:
            self._read(c)

    def _read(self, c: _Comp) -> None:
        vals = c.inst.get_bound()
        if not all(map(math.isfinite, vals)):
            i = next(i for i, v in enumerate(vals) if not math.isfinite(v))
            raise PlantError(f"component {c.name!r} (FMU {c.spec.md.modelName!r}): output {c.out_names[i]!r} is "
                             f"{vals[i]} at t = {c.inst.t:.3f} s{c.inst.tail()}")
        self._cache[c.out0:c.out0 + len(vals)] = vals

    def _inputs_of(self, c: _Comp) -> list[float]:
        cache = self._cache
        vals = [cache[i] for i in c.src]
        if c.any_lin:
            vals = [v if lin is None else v * lin[0] + lin[1] for v, lin in zip(vals, c.lin)]
        if c.ext:
            cmd = self._cmd
            vals += [cmd[j] for j in c.ext]
        if self._targets.overrides:
            vals = self._targets.override(vals, c.slots)
        return vals

    def set_inputs(self, values: Sequence[float]) -> None:
        """The command inputs (SI, ``interface.commands`` order), written to their components at the next step."""
        self._cmd = list(values) if self._cmd_identity else [conv.from_si(float(v))
                                                              for conv, v in zip(self._cmd_conv, values)]

    def do_step(self, t: float, h: float) -> None:
        k = self._k
        due = [c for c in self.comps if k % c.multiple == 0]
        if self.algorithm == "jacobi":
            inputs = [self._inputs_of(c) for c in due]
            for c, vals in zip(due, inputs):
                c.inst.set_bound(vals)
                c.inst.step(t, h * c.multiple)
            for c in due:
                self._read(c)
        else:
            for c in due:
                c.inst.set_bound(self._inputs_of(c))
                c.inst.step(t, h * c.multiple)
                self._read(c)
        self._k = k + 1

    def outputs(self) -> PlantOutputs:
        cache = self._cache
        si = [conv.to_si(cache[i]) for conv, i in zip(self._out_conv, self._out_slots)]
        eta = (si[0], si[1], si[2])
        k, nu = 3, None
        if self._has_nu:
            nu, k = (si[3], si[4], si[5]), 6
        return PlantOutputs(eta, nu, dict(zip(self._fb_roles, si[k:])),
                            {n: cache[i] for n, i in zip(self._extra_names, self._extra_slots)})

    def close(self) -> None:
        for c in getattr(self, "comps", []):
            c.inst.close()
        self._open = False
        if self._own_unzip and self._unzip is not None:
            shutil.rmtree(self._unzip, ignore_errors=True)
            self._unzip = None
        self.structure.close()

