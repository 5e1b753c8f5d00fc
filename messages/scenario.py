"""Scenario files: TOML in, validated frozen dataclasses out.

A scenario is data (``scenarios/*.toml``). ``load_scenario`` reads one and checks everything a run depends
on before any process starts: unknown keys, missing keys, types, polygon validity, poses inside the harbor,
convexity where the method needs it, timing that fits the step. Every error is a ``ScenarioError`` whose
message names the file, the key and the fix, e.g.::

    scenarios/x.toml: harbor.polygon is not convex (reflex vertex 3); method 'direct' needs a convex
    harbor: use method A or B

The validated scenario travels to the participants as plain data (``scenario_to_dict``) on the run's
``scenario`` queryable, so a participant on another host needs only the run id and an endpoint.

Limits (``MAX_*`` below) are checked first, on the raw data, before any conversion or geometry: the file's size
before it is parsed, then the number of harbor vertices, obstacles, vertices per obstacle and path points per
moving obstacle. They are far above anything shipped and keep a scenario's validation (shapely) and every
participant's per-step geometry bounded; ``scenario_from_dict`` applies them too, so a scenario received over
the bus is held to the same limits.

Units: metres, seconds, radians for poses (eta = [x north, y east, psi]), degrees where a key says ``_deg``.
"""
from __future__ import annotations

import difflib
import functools
import math
import tomllib
import types
import typing
from dataclasses import MISSING, asdict, dataclass, field, fields, is_dataclass, replace
from pathlib import Path
from typing import Any

from .errors import ScenarioError

__all__ = [
    "METHODS",
    "SOLVERS",
    "RTI_BY_DEFAULT",
    "solver_for",
    "CONTROL_MODES",
    "TERMINAL_CONDITIONS",
    "VesselConfig",
    "PortConfig",
    "HarborConfig",
    "ObstacleConfig",
    "StartConfig",
    "DockConfig",
    "PlannerConfig",
    "ControlConfig",
    "EnvironmentConfig",
    "SensorConfig",
    "RunConfig",
    "Scenario",
    "load_scenario",
    "scenario_from_dict",
    "MAX_SCENARIO_FILE_BYTES",
    "MAX_HARBOR_VERTICES",
    "MAX_OBSTACLES",
    "MAX_OBSTACLE_VERTICES",
    "MAX_PATH_POINTS",
    "MAX_EVENTS",
    "EventConfig",
    "MasterConfig",
    "is_shipped_system",
    "scenario_to_dict",
    "with_overrides",
]

METHODS = ("none", "direct", "A", "B", "hybrid")
"""Planning methods ('none' = station keeping on the dock pose, no planner; direct = one OCP in the convex
harbor, the baseline; A = tangential decomposition + switched OCP; B = road map + warm-started OCP; hybrid = A and
B, switched on evidence of failure, planner/hybrid.py)."""
CONTROL_MODES = ("dp", "open_loop")
TERMINAL_CONDITIONS = ("auto", "rest", "free")
"""Values of ``planner.terminal``: the condition on a plan's end state (``PlannerConfig.terminal``)."""
VESSEL_MODELS = ("milliampere", "northern_clipper")
PLANT_INPUTS = ("thrusters", "tau_body", "tau_ned")
PLANT_OUTPUTS = ("eta_nu", "eta")
FMI_VERSIONS = ("2.0", "3.0")
IMPLEMENTATIONS = ("auto", "native", "python")
OBSERVERS = ("auto", "none", "passive")
OBSTACLE_KINDS = ("known", "hidden", "moving")
PACES = ("lockstep", "realtime")
PLANT_PLACES = ("auto", "in_process", "process")

EVENT_ACTIONS = ("set", "bias", "reset")
MASTER_ALGORITHMS = ("jacobi", "gauss-seidel")


def is_shipped_system(name: str) -> bool:
    """``vessel.system`` names one of Berth's shipped systems (a bare name) rather than a file."""
    return bool(name) and "/" not in name and "\\" not in name and "." not in name


Point = tuple[float, float]
Pose = tuple[float, float, float]

MAX_SCENARIO_FILE_BYTES = 1 << 20
"""1 MiB: the largest scenario file ``load_scenario`` reads (checked before parsing). The shipped scenarios are
under 4 kB; a file at every count limit below with short numbers fits."""
MAX_HARBOR_VERTICES = 2_000
"""Vertices of ``harbor.polygon`` (shipped: 4; a detailed chart outline of a real harbor: a few hundred)."""
MAX_OBSTACLES = 200
"""Entries of ``[[obstacles]]`` (shipped: at most 4)."""
MAX_OBSTACLE_VERTICES = 64
"""Vertices of one obstacle's (convex) polygon (shipped: 4)."""
MAX_EVENTS = 1_000
"""Entries of ``[[events]]``."""
MAX_PATH_POINTS = 1_000
"""Points of one moving obstacle's ``path`` (shipped: at most 14)."""


@dataclass(frozen=True)
class PortConfig:
    """One entry of ``[vessel.ports]``: a role bound to an FMU variable (a plain string is the variable)."""

    variable: str
    """The FMU variable's name."""
    factor: float | None = None
    """SI = factor * value + offset; overrides the FMU's declared unit (as OSP's linear transformations)."""
    offset: float | None = None


@dataclass(frozen=True)
class MasterConfig:
    """``[vessel.master]``: how a system of FMUs (``vessel.system``) is stepped (``plant.system``)."""

    algorithm: str = "jacobi"
    """jacobi (every component from the outputs at t, as libcosim's fixed-step algorithm) | gauss-seidel (one
    after the other in ``order``, each with the newest outputs of those before it)."""
    order: tuple[str, ...] = ()
    """Gauss-Seidel order: every component once (default: the system file's order)."""
    step_multiples: dict[str, int] = field(default_factory=dict)
    """Component -> m: it steps every m communication steps with step m·h (default: OSP's stepSize, else 1)."""


@dataclass(frozen=True)
class VesselConfig:
    model: str
    """Vessel model: parameters and hull from fmus/data/<model>.toml (milliampere | northern_clipper)."""
    fmu: str = ""
    """The plant FMU; empty = Berth's own FMU of the model (see ``fmi_version``), from `berth build-fmus`."""
    system: str = ""
    """A system of FMUs as the plant instead of one FMU: an SSP file (.ssd, or an .ssp archive) or an OSP
    OspSystemStructure.xml; a bare name (no folder, no suffix) is one of Berth's shipped systems, built by
    `berth build-fmus` into <fmu dir>/systems/<name>.ssp. Roles map to component.variable (``plant.system``)."""
    master: MasterConfig = field(default_factory=MasterConfig)
    fmi_version: str = "2.0"
    """Which of Berth's own FMUs when ``fmu`` is empty: "2.0" (build/fmus/<Model>.fmu) or "3.0"
    (build/fmus/fmi3/<Model>.fmu). A given ``fmu`` may be FMI 1.0, 2.0 or 3.0 co-simulation."""
    implementation: str = "auto"
    """Which of Berth's own FMUs when ``fmu`` is empty: native (compiled C, fmus/native) | python (pythonfmu,
    the readable reference) | auto (native where it was built, else python)."""
    inputs: str = "thrusters"
    """The plant's inputs: thrusters (the vessel's per-thruster commands) | tau_body (X, Y, N in the body
    frame) | tau_ned (F_north, F_east, N)."""
    outputs: str = "eta_nu"
    """The plant's outputs: eta_nu (pose and body velocity) | eta (pose only; the controller runs an observer)."""
    ports: dict[str, PortConfig] = field(default_factory=dict)
    """Role -> FMU variable (a name, or {variable, factor, offset}); roles not listed are looked up under their
    own name. Roles: see plant/interface.py and the README's "Swap in your own plant"."""
    start_tolerance_m: float = 0.05
    """How far the plant's first position may be from start.pose (m)."""
    start_tolerance_deg: float = 0.5
    """How far the plant's first heading may be from start.pose (deg)."""


@dataclass(frozen=True)
class HarborConfig:
    polygon: tuple[Point, ...]
    """Water area boundary, metres, local frame (x north, y east)."""
    quay: tuple[int, int] | None = None
    """Indices of the two polygon vertices bounding the quay edge."""


@dataclass(frozen=True)
class ObstacleConfig:
    polygon: tuple[Point, ...]
    """Convex obstacle outline, metres (at t = 0 for moving obstacles)."""
    kind: str = "known"
    """known (on the map from the start) | hidden (revealed by the sensor) | moving."""
    velocity: Point = (0.0, 0.0)
    """Constant velocity of a moving obstacle, m/s, NED (from ``polygon`` at t = 0)."""
    path: tuple[tuple[float, float, float], ...] = ()
    """Or a piecewise-linear path of a moving obstacle: [t (s), dx (m), dy (m)] offsets of ``polygon`` at sim
    times, increasing in t; held before the first and after the last."""
    name: str = ""


@dataclass(frozen=True)
class StartConfig:
    pose: Pose
    """Initial eta = [x, y, psi] (m, m, rad)."""
    velocity: Pose = (0.0, 0.0, 0.0)
    """Initial nu = [u, v, r] (m/s, m/s, rad/s)."""


@dataclass(frozen=True)
class DockConfig:
    pose: Pose
    """Dock (or station-keeping target) eta_d = [x, y, psi] (m, m, rad)."""
    position_tolerance_m: float = 0.5
    heading_tolerance_deg: float = 5.0
    speed_tolerance: float = 0.1
    """Largest |(u, v)| in m/s (and |r| in rad/s times the hull half-length) that counts as at rest."""
    hold_s: float = 5.0
    """How long the dock condition must hold before the run counts as docked."""


@dataclass(frozen=True)
class PlannerConfig:
    method: str = "none"
    """none | direct | A | B (see METHODS)."""
    period_s: float = 10.0
    """Replanning period (sim time)."""
    horizon_s: float = 120.0
    intervals: int = 60
    degree: int = 3
    """Legendre collocation degree."""
    solver: str = "auto"
    """auto | ipopt | fatrop | rti (real-time iterations, every method: one or two structured QPs per replan on an
    RK4 multiple-shooting transcription, a first plan by SQP until it settles, else IPOPT; see planner.ocp.rti).
    auto: rti where it was measured to dock as IPOPT does (``RTI_BY_DEFAULT``), ipopt elsewhere (``solver_for``)."""
    fallback_solver: str = "none"
    """none | ipopt: a solve the solver (fatrop) fails, or leaves unconverged after 100 iterations, is made again by
    IPOPT from the same guess (see OCPSettings.fallback)."""
    warm_start: str = "auto"
    """What a replan takes from the previous plan: primal (its shifted states and controls) | primal_dual (also
    its shifted multipliers, the solver in warm-start mode; see OCPSettings) | auto (primal_dual for method direct,
    where it halves IPOPT's iterations, primal for A and B, where it did not pay: issue 15)."""
    latency_steps: int = 0
    """In lockstep: a plan made from step k takes effect at step k + latency_steps."""
    dynamic_obstacles: str = "wait"
    """Moving obstacles: wait (stop and hold while one crosses the plan, thesis 4.3) | predict (its predicted
    positions enter the OCP as time-varying constraints)."""
    max_iterations: int = 1000
    """Solver iteration limit per plan; a plan that hits it counts as a failed solve."""
    max_solve_time_s: float = 20.0
    """Solver CPU-time limit per plan (s)."""
    max_slack_m: float | None = None
    """Largest violation (m) the slack variables may buy on a spatial constraint; unset = the thesis's soft
    constraints. A finite value stops a far-away goal from pulling a plan through an obstacle."""
    margin_m: float = 0.0
    """Safety margin (m): the planner keeps the hull this far inside its spatial constraints."""
    constrain_collocation_points: bool = False
    """Also apply the spatial constraints at the collocation points, not only at the interval boundaries
    (tighter between samples for long intervals, about 2-3x the solve time)."""
    terminal: str = "auto"
    """The plan's end state: rest (the vessel at rest at the end of the horizon, so the part of a plan that is
    executed always ends in a state the next plan can start from inside free water) | free (no condition) |
    auto (rest when period_s >= horizon_s, i.e. when every plan is executed to its end, else free)."""


@dataclass(frozen=True)
class ControlConfig:
    mode: str = "dp"
    """dp (DP controller tracks the reference) | open_loop (replay the planned thrust)."""
    rate_hz: float = 10.0
    omega: tuple[float, float, float] | None = None
    """DP closed-loop natural frequencies per DOF (rad/s); default from the vessel file."""
    zeta: tuple[float, float, float] | None = None
    integral_ratio: float | None = None
    observer: str = "auto"
    """State estimation: auto (the passive observer when vessel.outputs = "eta", none otherwise) | passive
    (Fossen's nonlinear passive observer, tuned in fmus/data/<model>.toml [observer]) | none."""
    observer_bandwidth: float | None = None
    """Observer bandwidth (rad/s); default from the vessel file."""


@dataclass(frozen=True)
class EnvironmentConfig:
    current_speed: float = 0.0
    """Constant ocean current speed (m/s)."""
    current_direction_deg: float = 0.0
    """Direction the current flows towards (deg from north)."""


@dataclass(frozen=True)
class EventConfig:
    """One ``[[events]]`` entry: at sim time ``t``, act on one plant variable (``plant.events``)."""

    t: float
    """Sim time (s); applied at the first communication step at or after it."""
    target: str
    """A role (``current_speed``), a variable of the plant FMU, or ``component.variable`` of a system."""
    action: str = "set"
    """set (replace the value) | bias (add ``value``) | reset (back to the driven or original value)."""
    value: float = 0.0
    """SI for a role target, else in the variable's unit; not used by reset."""
    note: str = ""
    """What it means (\"thruster 2 fails\"), for the record."""


@dataclass(frozen=True)
class SensorConfig:
    range_m: float = 20.0
    rate_hz: float = 1.0


@dataclass(frozen=True)
class RunConfig:
    step_s: float = 0.1
    """Communication step of the co-simulation (s)."""
    max_time_s: float = 600.0
    pace: str = "lockstep"
    """lockstep | realtime (overridable with --pace)."""
    realtime_factor: float = 1.0
    startup_timeout_s: float = 60.0
    """Wall time allowed for every participant to appear."""
    step_timeout_s: float = 30.0
    """Wall time a participant may take to answer one step before it counts as stalled."""
    fmu_internal_step_s: float = 0.01
    """The plant's fixed RK4 step (the FMU's h_int parameter)."""
    stop_on_collision: bool = True
    """End the run at the first sample where the simulated hull leaves the water or touches an obstacle
    (event ``collision``, exit_reason ``collision``, exit 1); false runs on to the time limit."""
    plant: str = "auto"
    """Where the plant FMU runs: in_process (stepped by the orchestrator) | process (the plant participant,
    `berth plant`, behind the step watchdog: a crash or hang of the FMU ends the run cleanly) | auto (Berth's
    own FMUs in process, any other FMU (vessel.fmu set) in its own process)."""


@dataclass(frozen=True)
class Scenario:
    name: str
    vessel: VesselConfig
    harbor: HarborConfig
    start: StartConfig
    dock: DockConfig
    description: str = ""
    obstacles: tuple[ObstacleConfig, ...] = ()
    events: tuple[EventConfig, ...] = ()
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    environment: EnvironmentConfig = field(default_factory=EnvironmentConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    run: RunConfig = field(default_factory=RunConfig)
    source: str = ""
    """The file it was read from (set by the loader)."""

    @property
    def steps_per_control(self) -> int:
        return int(round(1.0 / (self.control.rate_hz * self.run.step_s)))

    @property
    def steps_per_plan(self) -> int:
        return int(round(self.planner.period_s / self.run.step_s))

    @property
    def max_steps(self) -> int:
        return int(math.floor(self.run.max_time_s / self.run.step_s + 1e-9))

    @property
    def steps_per_sensor(self) -> int:
        return int(round(1.0 / (self.sensor.rate_hz * self.run.step_s)))

    @property
    def has_sensor(self) -> bool:
        """A sensor participant reveals hidden and moving obstacles."""
        return self.planner.method != "none" and any(o.kind != "known" for o in self.obstacles)

    @property
    def estimates_velocity(self) -> bool:
        """The controller runs the observer and publishes ``estimate``; the planner plans from it."""
        return self.control.observer == "passive" or (self.control.observer == "auto" and self.vessel.outputs == "eta")

    @property
    def plant_in_process(self) -> bool:
        """The orchestrator steps the FMU itself (else the plant participant does)."""
        v = self.vessel
        own = not v.fmu and (not v.system or is_shipped_system(v.system))
        return self.run.plant == "in_process" or (self.run.plant == "auto" and own)

    @property
    def roles(self) -> tuple[str, ...]:
        """The participant processes this scenario needs."""
        roles = [] if self.plant_in_process else ["plant"]
        roles.append("controller")
        if self.planner.method != "none":
            roles.append("planner")
        if self.has_sensor:
            roles.append("sensor")
        return tuple(roles)


# ---------------------------------------------------------------------------------------------------------
# Generic typed construction
# ---------------------------------------------------------------------------------------------------------
def _type_name(hint: Any) -> str:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is float:
        return "a number"
    if hint is int:
        return "an integer"
    if hint is str:
        return "a string"
    if hint is bool:
        return "true or false"
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in args if a is not type(None))
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_type_name(args[0]).removeprefix('a ').removeprefix('an ')}s"
        return f"a list of {len(args)} numbers" if all(a is float for a in args) else f"a list of {len(args)}"
    if origin is dict:
        return "a table of strings" if args and args[1] is str else "a table"
    if hint is PortConfig:
        return "a variable name or a table {variable, factor, offset}"
    if is_dataclass(hint):
        return "a table"
    return str(hint)


@functools.lru_cache(maxsize=None)
def _shape(hint: Any) -> tuple[Any, tuple, bool]:
    """typing's origin and args of ``hint`` (computed once per hint), and whether it is a tuple of floats."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    return origin, args, origin is tuple and bool(args) and all(a is float for a in args)


def _number(value: Any) -> float | None:
    """``value`` as a finite float if it is a plain int or float, else None."""
    t = type(value)
    if t is float:
        return value if math.isfinite(value) else None
    if t is int:
        try:
            return float(value)
        except OverflowError:
            return None
    return None


def _convert(src: str, key: str, hint: Any, value: Any) -> Any:
    if hint is float:
        x = _number(value)
        if x is not None:
            return x
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(f"{src}: {key} must be {_type_name(hint)}, got {value!r}")
        raise ScenarioError(f"{src}: {key} must be a finite number, got {value!r}")
    origin, args, floats = _shape(hint)

    def bad() -> ScenarioError:  # built only when raised: conversion is per vertex
        return ScenarioError(f"{src}: {key} must be {_type_name(hint)}, got {value!r}")

    if origin in (typing.Union, types.UnionType):
        inner = [a for a in args if a is not type(None)][0]
        return _convert(src, key, inner, value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad()
        return value
    if hint is str:
        if not isinstance(value, str):
            raise bad()
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise bad()
        return value
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise bad()
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(src, f"{key}[{i}]", args[0], v) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ScenarioError(f"{src}: {key} must have {len(args)} elements, got {len(value)}: {value!r}")
        if floats:  # a point or a pose, the common case: no call per number
            xs = [_number(v) for v in value]
            if None not in xs:
                return tuple(xs)
        return tuple(_convert(src, f"{key}[{i}]", a, v) for i, (a, v) in enumerate(zip(args, value)))
    if origin is dict:
        if not isinstance(value, dict):
            raise bad()
        return {str(k): _convert(src, f"{key}.{k}", args[1], v) for k, v in value.items()}
    if hint is PortConfig and isinstance(value, str):
        return PortConfig(variable=value)
    if is_dataclass(hint):
        return _build(src, key, hint, value)
    raise ScenarioError(f"{src}: {key}: unsupported type {hint!r}")  # pragma: no cover


def _build(src: str, prefix: str, cls: type, data: Any) -> Any:
    where = prefix or "the top level"
    if not isinstance(data, dict):
        raise ScenarioError(f"{src}: {where} must be a table, got {data!r}")
    hints = typing.get_type_hints(cls)
    names = [f.name for f in fields(cls) if f.name != "source"]
    unknown = [k for k in data if k not in names]
    if unknown:
        k = unknown[0]
        close = difflib.get_close_matches(k, names, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ScenarioError(
            f"{src}: unknown key {(prefix + '.' if prefix else '') + k!r}{hint} (allowed in {where}: {', '.join(names)})"
        )
    kwargs = {}
    for f in fields(cls):
        if f.name == "source":
            continue
        key = f"{prefix}.{f.name}" if prefix else f.name
        if f.name not in data:
            if f.default is MISSING and f.default_factory is MISSING:
                raise ScenarioError(f"{src}: missing key {key!r} ({_type_name(hints[f.name])}); add it")
            continue
        kwargs[f.name] = _convert(src, key, hints[f.name], data[f.name])
    return cls(**kwargs)


# ---------------------------------------------------------------------------------------------------------
# Semantic checks
# ---------------------------------------------------------------------------------------------------------
def _choice(src: str, key: str, value: str, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ScenarioError(f"{src}: {key} = {value!r} is not one of {', '.join(map(repr, allowed))}")


def _polygon(src: str, key: str, pts: tuple[Point, ...]):
    import shapely
    from shapely.geometry import Polygon

    if len(pts) < 3:
        raise ScenarioError(f"{src}: {key} needs at least 3 vertices, got {len(pts)}")
    poly = Polygon(pts)
    if not poly.is_valid:
        raise ScenarioError(
            f"{src}: {key} is not a simple polygon ({shapely.is_valid_reason(poly)}); list the vertices in "
            "order around the boundary without self-intersections"
        )
    if poly.area <= 0:
        raise ScenarioError(f"{src}: {key} has zero area")
    return poly


def _reflex_vertex(pts: tuple[Point, ...]) -> int | None:
    n = len(pts)
    signs = []
    for i in range(n):
        (x0, y0), (x1, y1), (x2, y2) = pts[i - 1], pts[i], pts[(i + 1) % n]
        cross = (x1 - x0) * (y2 - y1) - (y1 - y0) * (x2 - x1)
        signs.append(cross)
    orient = 1.0 if sum(signs) > 0 else -1.0
    for i, c in enumerate(signs):
        if c * orient < -1e-9:
            return i
    return None


SOLVERS = ("auto", "ipopt", "fatrop", "rti")
"""``planner.solver``'s values."""
RTI_BY_DEFAULT: dict[str, frozenset[str]] = {"milliampere": frozenset({"direct", "A", "B", "hybrid"})}
"""Per vessel model, the planning methods whose OCPs ``planner.solver = "auto"`` solves by real-time iterations
(IPOPT otherwise). Measured (issue 15; lockstep runs, RTI against IPOPT):

- milliAmpere, direct: replans 9.7 ms median against 90 ms; the shipped scenarios dock alike (open harbor 202.6 s
  against 203.1 s, thrusters and wind 213.6 s against 214.7 s, clearances equal).
- milliAmpere, B: on the 40 seeded harbors of ``berth bench`` (open, blocked, cluttered, trap; 10 a class) RTI docks
  on all 40 with no collision, as IPOPT does (least clearance 0.162 m against 0.169 m, both on cluttered 3),
  replanning in 11.6 ms median against 228 ms (the two sweeps side by side); harbor by harbor it docks at most
  3.8 s later and up to 72.5 s sooner (median 213.4 s against 218.5 s). ``milliampere_partial_map`` with B: wait
  272.1 s (IPOPT 272.1 s), predict 263.9 s (317.8 s). Two of its rules made that: first plans that SQP does not
  settle are IPOPT's on the collocation NLP (``OCPSettings.rti_first_fallback``; before it, on cluttered 7 every
  plan failed and the vessel held at its start), and a plan a moving obstacle newly enters is too (before it, on
  the crossing of ``tests/unit/test_dynamic.py`` RTI kept to the plan that slows behind the boat and docked at
  229.2 s, after waiting's 225.6 s; now 186.3 s, IPOPT 194.8 s).
- milliAmpere, A: on the 50 seeded harbors (open, blocked, cluttered, wall, trap; 10 a class) RTI docks on all 50
  with no collision, as IPOPT does (least clearance 0.18 m against 0.23 m, both on cluttered 0), replanning in
  9.8 ms median against 82 ms; harbor by harbor at most 8.4 s later and up to 3.1 s sooner (median 291.1 s
  against 289.3 s). ``milliampere_obstacles_closed_loop``: 245.7 s (245.5 s), clearance 0.308 m both;
  ``milliampere_partial_map``: wait 348.3 s (348.3 s), predict 332.7 s (332.6 s). (Before the route kept room
  about its goals, ``MethodA.fit_margin``, the partial map's route took a 3 m gap, and there RTI turned in place
  for 360 s against IPOPT's 140 s and ran into the time limit.)
- milliAmpere, hybrid (its A and B both RTI): on the same 50 harbors as A's, 50/50 docked, 0 collisions, as IPOPT,
  harbor by harbor as A's (it needed no switch), replans 6.4 ms median against 58 ms; on
  ``limitation_local_optimum`` RTI's A docks at 175.8 s where IPOPT's stalled 0.7 m and 49 deg off the dock and
  the hybrid switched to B (docked 257.7 s); with switches forced (a patched stall rule: A -> B -> A -> B at 20,
  40, 60 s, under way) on ``milliampere_partial_map`` 271.7 s against 311.3 s, no failed solve.
- Not the Northern Clipper: its RTI replans are untuned (2 of 5 refused on ``clipper_open_harbor``), and its first
  plans do not settle by SQP (the open-loop plan 0.81 / 0.87 s with RTI for A / B against 0.71 / 0.63 s, ``benchmarks.perf``)."""


def solver_for(planner_cfg: PlannerConfig, vessel: str) -> str:
    """The solver ``planner_cfg.solver`` means for the scenario's method (the hybrid's A and B are the hybrid's) on
    vessel model ``vessel``: ``auto`` resolved by ``RTI_BY_DEFAULT``, any other value as it is."""
    if planner_cfg.solver != "auto":
        return planner_cfg.solver
    return "rti" if planner_cfg.method in RTI_BY_DEFAULT.get(vessel, frozenset()) else "ipopt"


def _hull_at(vertices, pose: Pose):
    from shapely.geometry import Polygon

    x, y, psi = pose
    c, s = math.cos(psi), math.sin(psi)
    return Polygon([(x + c * bx - s * by, y + s * bx + c * by) for bx, by in vertices])


def _validate(sc: Scenario) -> Scenario:
    src = sc.source or "<scenario>"
    _choice(src, "vessel.model", sc.vessel.model, VESSEL_MODELS)
    _choice(src, "vessel.inputs", sc.vessel.inputs, PLANT_INPUTS)
    _choice(src, "vessel.outputs", sc.vessel.outputs, PLANT_OUTPUTS)
    _choice(src, "vessel.fmi_version", sc.vessel.fmi_version, FMI_VERSIONS)
    _choice(src, "vessel.implementation", sc.vessel.implementation, IMPLEMENTATIONS)
    _choice(src, "control.observer", sc.control.observer, OBSERVERS)
    if sc.vessel.outputs == "eta" and sc.control.observer == "none":
        raise ScenarioError(f"{src}: vessel.outputs = 'eta' gives the controller no velocity; control.observer "
                            "must be 'auto' or 'passive'")
    if sc.control.observer_bandwidth is not None and sc.control.observer_bandwidth <= 0:
        raise ScenarioError(f"{src}: control.observer_bandwidth must be positive (rad/s)")
    if sc.vessel.start_tolerance_m <= 0 or sc.vessel.start_tolerance_deg <= 0:
        raise ScenarioError(f"{src}: vessel.start_tolerance_m and start_tolerance_deg must be positive")
    if sc.vessel.fmu and sc.vessel.system:
        raise ScenarioError(f"{src}: vessel.fmu and vessel.system are both set; the plant is one FMU or one system: "
                            "remove one")
    if sc.vessel.system and not is_shipped_system(sc.vessel.system) and \
            Path(sc.vessel.system).suffix.lower() not in (".ssd", ".ssp", ".xml"):
        raise ScenarioError(f"{src}: vessel.system = {sc.vessel.system!r} is not a system structure file (.ssd, "
                            ".ssp or an OSP .xml) nor the name of a shipped system; an .fmu goes in vessel.fmu")
    m = sc.vessel.master
    _choice(src, "vessel.master.algorithm", m.algorithm, MASTER_ALGORITHMS)
    if len(set(m.order)) != len(m.order):
        raise ScenarioError(f"{src}: vessel.master.order lists a component twice: {list(m.order)}")
    for name, mult in m.step_multiples.items():
        if mult < 1:
            raise ScenarioError(f"{src}: vessel.master.step_multiples.{name} = {mult}: must be a whole number >= 1")
    if (m.order or m.step_multiples or m.algorithm != "jacobi") and not sc.vessel.system:
        raise ScenarioError(f"{src}: [vessel.master] is set but the plant is one FMU; it steps a system "
                            "(vessel.system)")
    for i, ev in enumerate(sc.events):
        key = f"events[{i}]"
        _choice(src, f"{key}.action", ev.action, EVENT_ACTIONS)
        if not math.isfinite(ev.t) or ev.t < 0:
            raise ScenarioError(f"{src}: {key}.t = {ev.t!r}: must be a time >= 0 (s)")
        if not math.isfinite(ev.value):
            raise ScenarioError(f"{src}: {key}.value = {ev.value!r} is not finite")
        if not ev.target.strip():
            raise ScenarioError(f"{src}: {key}.target is empty; name a role, a variable, or component.variable")
    for role, port in sc.vessel.ports.items():
        if not port.variable:
            raise ScenarioError(f"{src}: vessel.ports.{role}: the variable name is empty")
        if port.factor is not None and port.factor == 0:
            raise ScenarioError(f"{src}: vessel.ports.{role}.factor must not be 0 (SI = factor * value + offset)")
    _choice(src, "planner.method", sc.planner.method, METHODS)
    _choice(src, "planner.solver", sc.planner.solver, SOLVERS)
    _choice(src, "planner.warm_start", sc.planner.warm_start, ("auto", "primal", "primal_dual"))
    _choice(src, "planner.fallback_solver", sc.planner.fallback_solver, ("none", "ipopt"))
    if sc.planner.fallback_solver == "ipopt" and solver_for(sc.planner, sc.vessel.model) == "ipopt":
        given = "" if sc.planner.solver == "ipopt" else \
            f" (what 'auto' means for method {sc.planner.method!r} on the {sc.vessel.model})"
        raise ScenarioError(f"{src}: planner.fallback_solver = 'ipopt' follows a faster solver that failed; with "
                            f"planner.solver = 'ipopt'{given} it would repeat the same solve: set planner.solver = "
                            "'fatrop' or 'rti', or drop fallback_solver")
    _choice(src, "control.mode", sc.control.mode, CONTROL_MODES)
    _choice(src, "run.pace", sc.run.pace, PACES)
    _choice(src, "run.plant", sc.run.plant, PLANT_PLACES)
    _choice(src, "planner.dynamic_obstacles", sc.planner.dynamic_obstacles, ("wait", "predict"))
    _choice(src, "planner.terminal", sc.planner.terminal, TERMINAL_CONDITIONS)
    for key, value in (
        ("run.step_s", sc.run.step_s),
        ("run.max_time_s", sc.run.max_time_s),
        ("run.realtime_factor", sc.run.realtime_factor),
        ("run.startup_timeout_s", sc.run.startup_timeout_s),
        ("run.step_timeout_s", sc.run.step_timeout_s),
        ("run.fmu_internal_step_s", sc.run.fmu_internal_step_s),
        ("control.rate_hz", sc.control.rate_hz),
        ("planner.period_s", sc.planner.period_s),
        ("planner.horizon_s", sc.planner.horizon_s),
        ("dock.position_tolerance_m", sc.dock.position_tolerance_m),
        ("dock.heading_tolerance_deg", sc.dock.heading_tolerance_deg),
        ("dock.speed_tolerance", sc.dock.speed_tolerance),
        ("sensor.range_m", sc.sensor.range_m),
        ("sensor.rate_hz", sc.sensor.rate_hz),
    ):
        if value <= 0:
            raise ScenarioError(f"{src}: {key} must be positive, got {value}")
    if sc.dock.hold_s < 0:
        raise ScenarioError(f"{src}: dock.hold_s must not be negative, got {sc.dock.hold_s}")
    if sc.environment.current_speed < 0:
        raise ScenarioError(f"{src}: environment.current_speed must not be negative; use current_direction_deg")
    if sc.planner.intervals < 2:
        raise ScenarioError(f"{src}: planner.intervals must be at least 2, got {sc.planner.intervals}")
    if not 1 <= sc.planner.degree <= 9:
        raise ScenarioError(f"{src}: planner.degree must be 1..9, got {sc.planner.degree}")
    if sc.planner.max_iterations < 1:
        raise ScenarioError(f"{src}: planner.max_iterations must be at least 1")
    if sc.planner.max_solve_time_s <= 0:
        raise ScenarioError(f"{src}: planner.max_solve_time_s must be positive")
    if sc.planner.max_slack_m is not None and sc.planner.max_slack_m < 0:
        raise ScenarioError(f"{src}: planner.max_slack_m must not be negative")
    if sc.planner.margin_m < 0:
        raise ScenarioError(f"{src}: planner.margin_m must not be negative")
    if sc.planner.latency_steps < 0:
        raise ScenarioError(f"{src}: planner.latency_steps must not be negative")
    if sc.run.fmu_internal_step_s > sc.run.step_s:
        raise ScenarioError(f"{src}: run.fmu_internal_step_s must not exceed run.step_s ({sc.run.step_s})")
    ratio = 1.0 / (sc.control.rate_hz * sc.run.step_s)
    if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
        raise ScenarioError(
            f"{src}: control.rate_hz = {sc.control.rate_hz} does not fit run.step_s = {sc.run.step_s}: the "
            "control period must be a whole number of steps (e.g. rate_hz = 10 with step_s = 0.1)"
        )
    if sc.planner.method != "none":
        r = sc.planner.period_s / sc.run.step_s
        if abs(r - round(r)) > 1e-6:
            raise ScenarioError(f"{src}: planner.period_s must be a whole number of run.step_s ({sc.run.step_s})")
        if round(r) % int(round(ratio)) != 0:
            raise ScenarioError(f"{src}: planner.period_s = {sc.planner.period_s} must be a whole number of control "
                                f"periods (1 / control.rate_hz = {1 / sc.control.rate_hz:g} s)")
    if sc.has_sensor:
        rs = 1.0 / (sc.sensor.rate_hz * sc.run.step_s)
        if abs(rs - round(rs)) > 1e-6 or round(rs) % int(round(ratio)) != 0:
            raise ScenarioError(f"{src}: sensor.rate_hz = {sc.sensor.rate_hz} must give a period that is a whole "
                                f"number of control periods (1 / control.rate_hz)")
        if round(sc.planner.period_s / sc.run.step_s) % round(rs) != 0:
            raise ScenarioError(f"{src}: planner.period_s must be a whole number of sensor periods "
                                f"(1 / sensor.rate_hz = {1 / sc.sensor.rate_hz:g} s)")
    if sc.control.mode == "open_loop" and sc.planner.method == "none":
        raise ScenarioError(
            f"{src}: control.mode = 'open_loop' replays a plan, but planner.method = 'none'; set a method"
        )
    for key, value in (("control.omega", sc.control.omega), ("control.zeta", sc.control.zeta)):
        if value is not None and min(value) <= 0:
            raise ScenarioError(f"{src}: {key} must be positive in every DOF, got {value}")

    harbor = _polygon(src, "harbor.polygon", sc.harbor.polygon)
    if sc.harbor.quay is not None:
        n = len(sc.harbor.polygon)
        i, j = sc.harbor.quay
        if not (0 <= i < n and 0 <= j < n) or (abs(i - j) != 1 and {i, j} != {0, n - 1}):
            raise ScenarioError(
                f"{src}: harbor.quay = [{i}, {j}] must name two neighbouring vertices of harbor.polygon (0..{n - 1})"
            )
    if sc.planner.method == "direct":
        reflex = _reflex_vertex(sc.harbor.polygon)
        if reflex is not None:
            raise ScenarioError(
                f"{src}: harbor.polygon is not convex (reflex vertex {reflex}); method 'direct' needs a convex "
                "harbor: make the polygon convex or use method A or B"
            )
    obstacles = []
    for k, ob in enumerate(sc.obstacles):
        key = f"obstacles[{k}]"
        _choice(src, f"{key}.kind", ob.kind, OBSTACLE_KINDS)
        poly = _polygon(src, f"{key}.polygon", ob.polygon)
        if _reflex_vertex(ob.polygon) is not None:
            raise ScenarioError(f"{src}: {key}.polygon must be convex; split a non-convex obstacle into convex parts")
        if ob.kind != "moving" and not harbor.contains(poly):
            raise ScenarioError(f"{src}: {key}.polygon is not inside harbor.polygon; move it or enlarge the harbor")
        if ob.kind == "moving" and ob.velocity == (0.0, 0.0) and not ob.path:
            raise ScenarioError(f"{src}: {key} is 'moving' but has no velocity or path; set velocity = [vx, vy] "
                                "(m/s) or path = [[t, dx, dy], ...]")
        if ob.kind != "moving" and (ob.velocity != (0.0, 0.0) or ob.path):
            raise ScenarioError(f"{src}: {key} has a velocity or path but kind = {ob.kind!r}; use kind = 'moving'")
        if ob.path and ob.velocity != (0.0, 0.0):
            raise ScenarioError(f"{src}: {key} has both velocity and path; give one")
        if any(b[0] <= a[0] for a, b in zip(ob.path, ob.path[1:])):
            raise ScenarioError(f"{src}: {key}.path times must increase")
        obstacles.append((key, ob, poly))

    from fmus.params import load_vessel

    hull = load_vessel(sc.vessel.model).hull
    for key, pose in (("start.pose", sc.start.pose), ("dock.pose", sc.dock.pose)):
        body = _hull_at(hull, pose)
        if not harbor.buffer(1e-9).contains(body):
            where = "outside" if not harbor.contains(body.centroid) else "partly outside"
            raise ScenarioError(
                f"{src}: {key} = {list(pose)} puts the {sc.vessel.model} hull {where} harbor.polygon; "
                "move the pose into the water area (x north, y east, psi in rad)"
            )
        for okey, ob, poly in obstacles:
            if ob.kind != "moving" and body.intersects(poly):
                raise ScenarioError(f"{src}: {key} = {list(pose)} puts the hull on {okey}; move the pose or the obstacle")
    return sc


# ---------------------------------------------------------------------------------------------------------
# Limits (on the raw data, before anything else)
# ---------------------------------------------------------------------------------------------------------
def _count_limit(src: str, key: str, what: str, value: Any, limit: int, name: str, fix: str) -> None:
    if isinstance(value, (list, tuple)) and len(value) > limit:
        raise ScenarioError(f"{src}: {key} has {len(value):,} {what}; the limit is {limit:,} "
                            f"(messages.scenario.{name}): {fix}")


def _check_limits(src: str, data: dict[str, Any]) -> None:
    """The count limits on plain data; malformed data is left to ``_build`` (it says what is wrong)."""
    harbor = data.get("harbor")
    if isinstance(harbor, dict):
        _count_limit(src, "harbor.polygon", "vertices", harbor.get("polygon"), MAX_HARBOR_VERTICES,
                     "MAX_HARBOR_VERTICES", "simplify the outline (vertices closer than the hull's size add nothing)")
    _count_limit(src, "events", "entries", data.get("events"), MAX_EVENTS, "MAX_EVENTS",
                 "merge events of one step into one")
    obstacles = data.get("obstacles")
    _count_limit(src, "obstacles", "entries", obstacles, MAX_OBSTACLES, "MAX_OBSTACLES",
                 "merge neighbouring obstacles")
    if isinstance(obstacles, (list, tuple)):
        for k, ob in enumerate(obstacles):
            if not isinstance(ob, dict):
                continue
            _count_limit(src, f"obstacles[{k}].polygon", "vertices", ob.get("polygon"), MAX_OBSTACLE_VERTICES,
                         "MAX_OBSTACLE_VERTICES", "simplify it, or split it into several convex obstacles")
            _count_limit(src, f"obstacles[{k}].path", "points", ob.get("path"), MAX_PATH_POINTS,
                         "MAX_PATH_POINTS", "sample the path more coarsely (it is interpolated linearly)")


# ---------------------------------------------------------------------------------------------------------
# Public entry points
# ---------------------------------------------------------------------------------------------------------
def scenario_from_dict(data: dict[str, Any], source: str = "<scenario>") -> Scenario:
    """Build and validate a Scenario from plain data (as read from TOML or received over the bus); the limits
    (``MAX_*``) are checked first."""
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: a scenario must be a table, got {type(data).__name__}")
    data = dict(data)
    data.pop("source", None)
    _check_limits(source, data)
    try:
        sc = _build(source, "", Scenario, data)
    except RecursionError:
        raise ScenarioError(f"{source}: a value is nested too deeply to be a scenario key") from None
    return _validate(replace(sc, source=source))


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file; raises ScenarioError naming the file, the key and the fix."""
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"{path}: no such scenario file")
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_SCENARIO_FILE_BYTES + 1)  # never more than the limit, whatever the file does
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read the scenario file: {exc.strerror or exc}") from None
    if len(raw) > MAX_SCENARIO_FILE_BYTES:
        size = max(path.stat().st_size, len(raw))
        raise ScenarioError(f"{path}: the scenario file is {size:,} bytes; the limit is {MAX_SCENARIO_FILE_BYTES:,} "
                            "bytes (1 MiB, messages.scenario.MAX_SCENARIO_FILE_BYTES): is it a scenario?")
    try:
        data = tomllib.loads(raw.decode())
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    except RecursionError:
        raise ScenarioError(f"{path}: not valid TOML for a scenario: arrays or tables nested too deeply") from None
    return scenario_from_dict(data, str(path))


def scenario_to_dict(sc: Scenario) -> dict[str, Any]:
    """The scenario as plain data (round-trips through ``scenario_from_dict``)."""

    def plain(v: Any) -> Any:
        if isinstance(v, tuple):
            return [plain(x) for x in v]
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items() if x is not None}
        return v

    d = {k: plain(v) for k, v in asdict(sc).items() if v is not None}
    for section in d.values():
        if isinstance(section, dict):
            for k in [k for k, v in section.items() if v is None]:
                del section[k]
    d.pop("source", None)
    return d


def with_overrides(sc: Scenario, **sections: dict[str, Any]) -> Scenario:
    """A copy of ``sc`` with fields of sections replaced, re-validated (for command-line overrides)."""
    d = scenario_to_dict(sc)
    for name, values in sections.items():
        d.setdefault(name, {}).update(values)
    return scenario_from_dict(d, sc.source)
