"""Opening the plant of a scenario: which FMU, its interface checked against the scenario, initialised at the
start and checked to start there. One place, used by the orchestrator (plant in process) and by the plant
participant (``berth plant``), so both refuse the same plants with the same messages.

Every problem is a ``PlantConfigError`` whose message starts with the scenario file (exit 2).
"""
from __future__ import annotations

import math
import os
from pathlib import Path


from fmus.params import load_vessel

from .errors import PlantConfigError
from .fmu import FmuPlant, PlantOutputs
from .interface import PlantInterface
from .system import MasterOptions, SystemPlant, is_system_file

__all__ = ["FMU_NAMES", "FMU_FOLDERS", "START_SPEED_TOLERANCE", "default_fmu_path", "shipped_system_path",
           "plant_path", "make_plant", "check_interface", "open_plant", "check_start"]

FMU_NAMES = {"milliampere": "MilliAmpere", "northern_clipper": "NorthernClipper"}
FMU_FOLDERS = {("python", "2.0"): "", ("python", "3.0"): "fmi3", ("native", "2.0"): "native",
               ("native", "3.0"): "native3"}
"""Berth's own FMUs by implementation and FMI version, under BERTH_FMU_DIR (default build/fmus)."""
START_SPEED_TOLERANCE = 0.05
"""How far (m/s, rad/s) the plant's first velocity may be from start.velocity."""


def default_fmu_path(model: str, fmi_version: str = "2.0", implementation: str = "auto") -> Path:
    """Berth's own FMU of ``model``: ``auto`` is the native (compiled C) one where it was built, else pythonfmu."""
    base = Path(os.environ.get("BERTH_FMU_DIR", "build/fmus"))
    name = f"{FMU_NAMES[model]}.fmu"
    if implementation == "auto":
        native = base / FMU_FOLDERS["native", fmi_version] / name
        return native if native.is_file() else base / FMU_FOLDERS["python", fmi_version] / name
    return base / FMU_FOLDERS[implementation, fmi_version] / name


def shipped_system_path(name: str) -> Path:
    """Berth's shipped system ``name``, as `berth build-fmus` builds it (an .ssp under BERTH_FMU_DIR/systems)."""
    return Path(os.environ.get("BERTH_FMU_DIR", "build/fmus")) / "systems" / f"{name}.ssp"


def plant_path(sc, override: str | None = None) -> Path:
    """The plant file of scenario ``sc``: an FMU or a system structure (``override`` from the command line wins)."""
    v = sc.vessel
    if override:
        return Path(override)
    if v.system:
        from messages.scenario import is_shipped_system

        return shipped_system_path(v.system) if is_shipped_system(v.system) else Path(v.system)
    return Path(v.fmu or default_fmu_path(v.model, v.fmi_version, v.implementation))


def make_plant(sc, path: Path, unzip_dir: Path | None = None) -> FmuPlant | SystemPlant:
    """The plant object of scenario ``sc`` on ``path`` (one FMU, or a system of FMUs), not yet set up: its
    interface resolved and the scenario's event targets checked; PlantConfigError naming the scenario."""
    commands = load_vessel(sc.vessel.model).commands
    v = sc.vessel
    try:
        if is_system_file(path):
            if not path.is_file() and v.system and path == shipped_system_path(v.system):
                raise PlantConfigError(f"vessel.system = {v.system!r}: no such shipped system ({path}); build them "
                                       "with `berth build-fmus` (make fmus), or name a system file")
            plant = SystemPlant(path, commands, inputs=v.inputs, outputs=v.outputs, ports=v.ports,
                                unzip_dir=unzip_dir, key="vessel.ports", step_s=sc.run.step_s,
                                master=MasterOptions(v.master.algorithm, v.master.order, v.master.step_multiples))
        else:
            plant = FmuPlant(path, commands, inputs=v.inputs, outputs=v.outputs, ports=v.ports, unzip_dir=unzip_dir,
                             key="vessel.ports")
    except PlantConfigError as exc:
        raise _prefixed(sc, exc) from None
    try:
        for i, ev in enumerate(sc.events):
            try:
                plant.check_event_target(ev.target, ev.action)
            except PlantConfigError as exc:
                raise PlantConfigError(str(exc).replace("events: ", f"events[{i}].target: ", 1)) from None
    except PlantConfigError as exc:
        plant.close()
        raise _prefixed(sc, exc) from None
    return plant


def _src(sc) -> str:
    return sc.source or "<scenario>"


def _prefixed(sc, exc: Exception) -> PlantConfigError:
    src = _src(sc)
    return PlantConfigError(str(exc) if str(exc).startswith(src) else f"{src}: {exc}")


def _check_against_scenario(sc, itf: PlantInterface, where: str) -> None:
    src = _src(sc)
    if sc.environment.current_speed > 0:
        missing = [r for r in ("current_speed", "current_direction") if r not in itf.ports]
        if missing:
            raise PlantConfigError(
                f"{src}: environment.current_speed = {sc.environment.current_speed} m/s, but {where} has no "
                f"parameter for role(s) {', '.join(missing)}; map them in [vessel.ports] or set no current")
    if any(sc.start.velocity) and not all(r in itf.ports for r in ("u0", "v0", "r0")):
        raise PlantConfigError(f"{src}: start.velocity = {list(sc.start.velocity)}, but {where} has no "
                               "initial-velocity parameters (roles u0, v0, r0): it starts at rest; set "
                               "start.velocity = [0, 0, 0] or map them in [vessel.ports]")


def check_interface(sc, path: Path) -> PlantInterface:
    """The plant's interface resolved against scenario ``sc`` from its model description alone (no load)."""
    plant = make_plant(sc, path)
    plant.close()
    itf = plant.interface
    _check_against_scenario(sc, itf, f"the plant {path.name} (model {itf.model_name!r})")
    return itf


def open_plant(sc, path: Path, unzip_dir: Path | None = None) -> FmuPlant:
    """Load, check, initialise (start pose, velocity, current, internal step) and start-check the plant."""
    plant = make_plant(sc, path, unzip_dir)
    where = f"the plant {path.name} (model {plant.interface.model_name!r})"
    try:
        _check_against_scenario(sc, plant.interface, where)
        x, y, psi = sc.start.pose
        u, v, r = sc.start.velocity
        plant.setup({
            "x0": x, "y0": y, "psi0": psi, "u0": u, "v0": v, "r0": r,
            "current_speed": sc.environment.current_speed,
            "current_direction": math.radians(sc.environment.current_direction_deg),
            "h_int": sc.run.fmu_internal_step_s,
        })
        check_start(sc, plant.interface, plant.outputs(), where)
    except PlantConfigError as exc:
        plant.close()
        raise _prefixed(sc, exc) from None
    except Exception:
        plant.close()
        raise
    return plant


def check_start(sc, itf: PlantInterface, out: PlantOutputs, where: str) -> None:
    """The plant's first outputs must be the scenario's start (catches FMUs without initial-state parameters
    that start elsewhere, and initial-state parameters in the wrong unit)."""
    src = _src(sc)
    x, y, psi = sc.start.pose
    d_pos = math.hypot(out.eta[0] - x, out.eta[1] - y)
    d_psi = abs(math.degrees((out.eta[2] - psi + math.pi) % (2 * math.pi) - math.pi))
    if d_pos > sc.vessel.start_tolerance_m or d_psi > sc.vessel.start_tolerance_deg:
        how = ("it has no initial-pose parameters (roles x0, y0, psi0): set start.pose to where the FMU "
               "starts, or map its initial-state parameters in [vessel.ports]") if not itf.has_initial_pose else \
              ("check the initial-state ports and their units: "
               + ", ".join(f"{r} -> {itf.ports[r].variable} ({itf.ports[r].conversion.describe()})"
                           for r in ("x0", "y0", "psi0")))
        raise PlantConfigError(
            f"{src}: {where} starts at pose [{out.eta[0]:.3f}, {out.eta[1]:.3f}, {out.eta[2]:.5f}] but start.pose "
            f"is [{x:g}, {y:g}, {psi:g}] (off by {d_pos:.3f} m and {d_psi:.2f} deg; tolerance "
            f"vessel.start_tolerance_m = {sc.vessel.start_tolerance_m:g}, start_tolerance_deg = "
            f"{sc.vessel.start_tolerance_deg:g}); {how}")
    if out.nu is not None:
        dv = max(abs(a - b) for a, b in zip(out.nu, sc.start.velocity))
        if dv > START_SPEED_TOLERANCE:
            raise PlantConfigError(f"{src}: {where} starts with velocity {list(out.nu)} but start.velocity is "
                                   f"{list(sc.start.velocity)}; check the ports u0, v0, r0 and their units")
