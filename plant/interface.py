"""The plant's interface profile: which roles Berth exchanges with a plant, and how they map onto an FMU.

Code refers to roles, never to variable names (as OSP and SSP describe a plant: a port is a component's
variable with a causality, a unit and an optional linear transformation, resolved once when the run loads).

Profiles (``[vessel] inputs`` / ``outputs`` in the scenario):

| profile | roles | meaning |
|---|---|---|
| inputs ``thrusters`` | the vessel's command names (milliAmpere ``fx1 fy1 fx2 fy2``, N; Clipper ``f1 f2 f3`` N and ``alpha1 alpha2`` rad) | per-thruster commands, allocated by the controller |
| inputs ``tau_body`` | ``X Y N`` (N, N, N·m) | generalized force in the body frame, applied directly |
| inputs ``tau_ned`` | ``F_north F_east N`` (N, N, N·m) | forces in the NED frame and the yaw moment |
| outputs ``eta_nu`` | ``x y psi u v r`` (m, m, rad, m/s, m/s, rad/s) | pose and body velocity |
| outputs ``eta`` | ``x y psi``; ``u v r`` optional | pose only: the controller estimates ν with an observer; a ν the FMU still exposes is recorded as the truth, never used for control |

Further optional roles: the initial state ``x0 y0 psi0 u0 v0 r0`` (parameters; without them the plant's first
outputs must match the scenario's start), the azimuth feedback ``alpha1_actual alpha2_actual`` and their
initial values ``alpha1_0 alpha2_0`` (thruster plants of a vessel with azimuths), the ocean current
``current_speed`` (m/s) and ``current_direction`` (rad, the NED direction it flows towards; a parameter, or an
input, which scenario events may change during the run), an external force ``X_ext Y_ext N_ext`` (inputs, body
frame: left at their start value, driven by an Environment component in a system, or set by events), and the
integrator step ``h_int`` (s). A role that is not mapped in ``[vessel.ports]`` is looked up under its own name.

Checks (all before anything runs, each a ``PlantConfigError`` naming the role, the variable and the fix): an
unknown role key (with the nearest valid roles); two roles on one variable; a missing required role (with
the FMU's variables of that causality); a variable of the wrong causality or type; a unit of the wrong
dimension (``plant.units``). An optional role that the FMU seems to have under another name gives a warning.
"""
from __future__ import annotations

import difflib
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from .errors import PlantConfigError
from .units import Conversion, UnitError, conversion_for

__all__ = [
    "INPUT_PROFILES",
    "OUTPUT_PROFILES",
    "TAU_ROLES",
    "POSE_ROLES",
    "VELOCITY_ROLES",
    "Role",
    "ResolvedPort",
    "PlantInterface",
    "roles_for",
    "command_roles",
    "resolve_interface",
]

INPUT_PROFILES = ("thrusters", "tau_body", "tau_ned")
OUTPUT_PROFILES = ("eta_nu", "eta")
TAU_ROLES = {"tau_body": ("X", "Y", "N"), "tau_ned": ("F_north", "F_east", "N")}
"""Input roles of the generalized-force profiles, in order."""
EXTERNAL_FORCE_ROLES = ("X_ext", "Y_ext", "N_ext")
"""Optional inputs of an external generalized force (body frame): left at their start value by Berth, driven by
an environment component in a system, or set by scenario events."""
POSE_ROLES = ("x", "y", "psi")
VELOCITY_ROLES = ("u", "v", "r")
_INITIAL = {"x": "x0", "y": "y0", "psi": "psi0", "u": "u0", "v": "v0", "r": "r0"}
_REAL_TYPES = ("Real", "Float64", "Float32")

_DESCRIPTIONS = {
    "x": "north position (m)", "y": "east position (m)", "psi": "heading (rad)",
    "u": "surge velocity (m/s)", "v": "sway velocity (m/s)", "r": "yaw rate (rad/s)",
    "X": "body surge force (N)", "Y": "body sway force (N)", "N": "yaw moment (N m)",
    "F_north": "north force (N)", "F_east": "east force (N)",
    "X_ext": "external surge force, body frame (N; wind, waves)", "Y_ext": "external sway force, body frame (N)",
    "N_ext": "external yaw moment (N m)",
    "current_speed": "ocean current speed (m/s)",
    "current_direction": "direction the current flows towards (rad from north)",
    "h_int": "the plant's internal integration step (s)",
}
_DIMENSION = {"x": "length", "y": "length", "psi": "angle", "u": "velocity", "v": "velocity",
              "r": "angular_velocity", "X": "force", "Y": "force", "F_north": "force", "F_east": "force",
              "N": "moment", "X_ext": "force", "Y_ext": "force", "N_ext": "moment", "current_speed": "velocity", "current_direction": "angle", "h_int": "time"}


@dataclass(frozen=True)
class Role:
    """One signal Berth exchanges with the plant."""

    name: str
    causality: str
    """input | output | parameter (as the FMU variable must be)."""
    dimension: str
    """Physical dimension (``plant.units.DIMENSIONS``); values are SI inside Berth."""
    required: bool
    group: str
    """command | pose | velocity | feedback | initial | environment | solver"""
    description: str = ""
    also: tuple[str, ...] = ()
    """Further causalities the variable may have (the current: a parameter, or an input that may change)."""

    def accepts(self, causality: str) -> bool:
        return causality == self.causality or causality in self.also


def command_roles(vessel_commands: Sequence[str], inputs: str) -> tuple[str, ...]:
    """The input roles of profile ``inputs`` for a vessel whose thruster commands are ``vessel_commands``."""
    if inputs == "thrusters":
        return tuple(vessel_commands)
    if inputs in TAU_ROLES:
        return TAU_ROLES[inputs]
    raise PlantConfigError(f"unknown inputs profile {inputs!r}; use one of {', '.join(INPUT_PROFILES)}")


def _command_dimension(name: str) -> str:
    return "angle" if name.startswith("alpha") else ("moment" if name == "N" else "force")


def roles_for(vessel_commands: Sequence[str], inputs: str, outputs: str) -> dict[str, Role]:
    """Every role of the profile (inputs, outputs) for a vessel with thruster commands ``vessel_commands``."""
    if outputs not in OUTPUT_PROFILES:
        raise PlantConfigError(f"unknown outputs profile {outputs!r}; use one of {', '.join(OUTPUT_PROFILES)}")
    roles: dict[str, Role] = {}
    for name in command_roles(vessel_commands, inputs):
        desc = _DESCRIPTIONS.get(name) or ("azimuth angle command (rad)" if name.startswith("alpha")
                                           else "thruster force command (N)")
        roles[name] = Role(name, "input", _command_dimension(name), True, "command", desc)
    for name in POSE_ROLES:
        roles[name] = Role(name, "output", _DIMENSION[name], True, "pose", _DESCRIPTIONS[name])
    for name in VELOCITY_ROLES:
        desc = _DESCRIPTIONS[name] + ("" if outputs == "eta_nu" else "; recorded as the truth, not used for control")
        roles[name] = Role(name, "output", _DIMENSION[name], outputs == "eta_nu", "velocity", desc)
    for name in (*POSE_ROLES, *VELOCITY_ROLES):
        roles[_INITIAL[name]] = Role(_INITIAL[name], "parameter", _DIMENSION[name], False, "initial",
                                     f"initial {_DESCRIPTIONS[name]}")
    if inputs == "thrusters":
        for name in vessel_commands:
            if name.startswith("alpha"):
                roles[f"{name}_actual"] = Role(f"{name}_actual", "output", "angle", False, "feedback",
                                               f"actual angle of azimuth {name[5:]} (rad)")
                roles[f"{name}_0"] = Role(f"{name}_0", "parameter", "angle", False, "initial",
                                          f"initial angle of azimuth {name[5:]} (rad)")
    for name in ("current_speed", "current_direction"):
        roles[name] = Role(name, "parameter", _DIMENSION[name], False, "environment", _DESCRIPTIONS[name],
                           also=("input",))
    for name in EXTERNAL_FORCE_ROLES:
        roles[name] = Role(name, "input", _DIMENSION[name], False, "environment", _DESCRIPTIONS[name])
    roles["h_int"] = Role("h_int", "parameter", "time", False, "solver", _DESCRIPTIONS["h_int"])
    return roles


@dataclass(frozen=True)
class ResolvedPort:
    """A role bound to one FMU variable."""

    role: str
    variable: str
    value_reference: int
    causality: str
    conversion: Conversion

    def describe(self) -> dict:
        return {"variable": self.variable, "causality": self.causality, "unit": self.conversion.unit or None,
                "conversion": self.conversion.describe(), "factor": self.conversion.factor,
                "offset": self.conversion.offset}


@dataclass
class PlantInterface:
    """The plant's interface resolved against its model description (``resolve_interface``)."""

    fmi_version: str
    model_name: str
    inputs: str
    outputs: str
    commands: tuple[str, ...]
    """Input roles, in the order ``set_inputs`` takes them."""
    ports: dict[str, ResolvedPort]
    """Every resolved role."""
    extra_outputs: dict[str, int] = field(default_factory=dict)
    """Real outputs no role maps, by variable name -> value reference (recorded, passed on as extras)."""
    unmapped_inputs: tuple[str, ...] = ()
    warnings: list[str] = field(default_factory=list)

    @property
    def has_velocity(self) -> bool:
        return all(r in self.ports for r in VELOCITY_ROLES)

    @property
    def has_initial_pose(self) -> bool:
        return all(_INITIAL[r] in self.ports for r in POSE_ROLES)

    def feedback_roles(self) -> tuple[str, ...]:
        return tuple(r for r, p in self.ports.items() if r.endswith("_actual"))

    def describe(self) -> dict:
        """The resolved mapping as plain data (logged, and written to summary.json)."""
        return {
            "fmi_version": self.fmi_version,
            "model_name": self.model_name,
            "inputs": self.inputs,
            "outputs": self.outputs,
            "ports": {r: p.describe() for r, p in self.ports.items()},
            "extra_outputs": sorted(self.extra_outputs),
            "unmapped_inputs": list(self.unmapped_inputs),
            "warnings": list(self.warnings),
        }


def _norm(name: str) -> str:
    return re.sub(r"[^a-z0-9]", "", name.lower())


def _port_fields(spec) -> tuple[str, float | None, float | None]:
    """(variable, factor, offset) of a port map entry: a variable name or an object/table with those keys."""
    if isinstance(spec, str):
        return spec, None, None
    if isinstance(spec, Mapping):
        return spec.get("variable", ""), spec.get("factor"), spec.get("offset")
    return spec.variable, getattr(spec, "factor", None), getattr(spec, "offset", None)


def resolve_interface(md, *, vessel_commands: Sequence[str], inputs: str = "thrusters", outputs: str = "eta_nu",
                      ports: Mapping[str, object] | None = None, where: str = "the FMU",
                      key: str = "vessel.ports") -> PlantInterface:
    """Bind every role of the profile to a variable of the model description ``md`` (an fmpy
    ``ModelDescription``); raises PlantConfigError naming ``where`` (the FMU), the role and the fix.

    ``ports`` maps roles to a variable name or to {variable, factor, offset}; ``key`` is where they come
    from in the scenario, for messages."""
    ports = dict(ports or {})
    roles = roles_for(vessel_commands, inputs, outputs)
    unknown = [r for r in ports if r not in roles]
    if unknown:
        r = unknown[0]
        close = difflib.get_close_matches(r, list(roles), n=3, cutoff=0.5)
        hint = f"; did you mean {' or '.join(map(repr, close))}?" if close else ""
        raise PlantConfigError(
            f"{key}.{r}: unknown role {r!r}{hint} (roles of inputs = {inputs!r}, outputs = {outputs!r}: "
            f"{', '.join(roles)})")
    variables = {v.name: v for v in md.modelVariables}
    by_variable: dict[str, str] = {}
    resolved: dict[str, ResolvedPort] = {}
    warnings: list[str] = []

    def candidates(causality: str) -> list[str]:
        return [v.name for v in md.modelVariables if v.causality == causality and v.type in _REAL_TYPES]

    def candidates_of(role: Role) -> list[str]:
        return [n for c in (role.causality, *role.also) for n in candidates(c)]

    for name, role in roles.items():
        mapped = name in ports
        var_name, factor, offset = _port_fields(ports[name]) if mapped else (name, None, None)
        var = variables.get(var_name)
        if var is None:
            if mapped or role.required:
                names = candidates_of(role)
                close = difflib.get_close_matches(var_name, names, n=1) if names else []
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                what = f"{key}.{name} = {var_name!r}: {where} has no variable {var_name!r}" if mapped else \
                    f"{where} has no {role.causality} {var_name!r} for the required role {name!r} ({role.description})"
                raise PlantConfigError(
                    f"{what}{hint}; its {role.causality}s: {', '.join(names) or 'none'}. Map it in the scenario: "
                    f"[{key}] {name} = \"<variable name>\"")
            continue
        if not role.accepts(var.causality) or var.type not in _REAL_TYPES:
            if not mapped and not role.required:
                continue  # a same-named variable of another kind is not this role
            raise PlantConfigError(
                f"{key}.{name}: variable {var_name!r} of {where} is a {var.type} {var.causality}, but role "
                f"{name!r} ({role.description}) needs a real-valued {role.causality}")
        if var_name in by_variable:
            raise PlantConfigError(
                f"{key}: roles {by_variable[var_name]!r} and {name!r} are both mapped onto variable {var_name!r}; "
                "each role needs its own variable")
        try:
            conv = conversion_for(var, md.unitDefinitions, role.dimension, factor=factor, offset=offset)
        except UnitError as exc:
            raise PlantConfigError(f"{key}.{name} ({role.description}): {exc}") from None
        by_variable[var_name] = name
        resolved[name] = ResolvedPort(name, var_name, var.valueReference, var.causality, conv)

    # optional roles the FMU seems to have under another name
    taken = set(by_variable)
    for name, role in roles.items():
        if name in resolved or role.group == "velocity" and outputs == "eta_nu":
            continue
        pool = [n for n in candidates_of(role) if n not in taken]
        key_n = _norm(name)
        looks = [n for n in pool if len(key_n) > 3 and (key_n in _norm(n) or _norm(n).endswith(key_n))]
        looks += difflib.get_close_matches(name, [n for n in pool if n not in looks], n=1, cutoff=0.8)
        if looks:
            warnings.append(f"optional role {name!r} ({role.description}) is not mapped, but {where} has "
                            f"{role.causality} {looks[0]!r}: if that is it, map it: [{key}] {name} = {looks[0]!r}")

    partial = [r for r in ("x0", "y0", "psi0") if r in resolved]
    if partial and len(partial) < 3:
        missing = [r for r in ("x0", "y0", "psi0") if r not in resolved]
        raise PlantConfigError(f"{where} has initial-pose parameters for {', '.join(partial)} but not for "
                               f"{', '.join(missing)}; map all three in [{key}] or none")
    vel = [r for r in VELOCITY_ROLES if r in resolved]
    if outputs == "eta" and vel and len(vel) < 3:
        warnings.append(f"{where} exposes only {', '.join(vel)} of u, v, r: the true velocity is not recorded")
        for r in vel:
            taken.discard(resolved.pop(r).variable)

    commands = command_roles(vessel_commands, inputs)
    mapped_vars = {p.variable for p in resolved.values()}
    extra = {v.name: v.valueReference for v in md.modelVariables
             if v.causality == "output" and v.type in _REAL_TYPES and v.name not in mapped_vars}
    unmapped_inputs = tuple(v.name for v in md.modelVariables if v.causality == "input" and v.name not in mapped_vars)
    for n in unmapped_inputs:
        warnings.append(f"input {n!r} of {where} is not mapped to a role: it keeps its start value")
    return PlantInterface(fmi_version=md.fmiVersion, model_name=md.modelName, inputs=inputs, outputs=outputs,
                          commands=commands, ports=resolved, extra_outputs=extra, unmapped_inputs=unmapped_inputs,
                          warnings=warnings)
