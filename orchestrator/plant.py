"""The plant: one FMU stepped through fmpy's low-level API.

Every FMI call goes through ``FmuPlant._call``, which turns a failing status into a ``PlantError`` naming the
FMU, the function, the sim time and the status. The scenario's port map (role -> variable name) is resolved
once against the model description, so an FMU whose variables are named differently is swapped in by
configuration alone; a missing variable is reported with the names the FMU does have.

FMI 2.0 co-simulation is supported. Other FMI versions and out-of-process FMUs attach here, behind the same
``setup / set_inputs / do_step / outputs`` surface.
"""
from __future__ import annotations

import difflib
import logging
import math
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from .errors import PlantError

__all__ = ["PlantPorts", "FmuPlant", "STATE_ROLES", "INITIAL_ROLES", "ENV_ROLES"]

STATE_ROLES = ("x", "y", "psi", "u", "v", "r")
INITIAL_ROLES = ("x0", "y0", "psi0", "u0", "v0", "r0")
ENV_ROLES = ("current_speed", "current_direction", "h_int")

_log = logging.getLogger("berth.plant")


@dataclass(frozen=True)
class PlantPorts:
    """The roles the orchestrator needs from the plant."""

    inputs: tuple[str, ...]
    """Command roles, in the vessel's order (e.g. fx1, fy1, fx2, fy2)."""
    outputs: tuple[str, ...] = STATE_ROLES
    required_parameters: tuple[str, ...] = INITIAL_ROLES
    optional_parameters: tuple[str, ...] = ENV_ROLES


class FmuPlant:
    """One FMU instance as the plant of a run."""

    def __init__(self, path: str | Path, ports: PlantPorts, port_map: Mapping[str, str] | None = None,
                 unzip_dir: str | Path | None = None, instance_name: str = "plant"):
        self.path = Path(path)
        if not self.path.is_file():
            raise PlantError(f"{self.path}: no such FMU; build the project's FMUs with `berth build-fmus`")
        try:
            self.md = read_model_description(str(self.path))
        except Exception as exc:
            raise PlantError(f"{self.path}: cannot read modelDescription.xml: {exc}") from None
        if self.md.fmiVersion != "2.0" or self.md.coSimulation is None:
            raise PlantError(
                f"{self.path}: FMI {self.md.fmiVersion} {'co-simulation' if self.md.coSimulation else 'model-exchange'} "
                "FMU; this build steps FMI 2.0 co-simulation FMUs"
            )
        self.name = self.md.modelName
        self._vars = {v.name: v for v in self.md.modelVariables}
        port_map = dict(port_map or {})
        self.extra_outputs: dict[str, str] = {}

        def resolve(role: str, causality: Sequence[str], required: bool) -> int | None:
            var_name = port_map.get(role, role)
            var = self._vars.get(var_name)
            if var is None or var.causality not in causality or var.type != "Real":
                if not required:
                    return None
                names = [v.name for v in self.md.modelVariables if v.causality in causality and v.type == "Real"]
                close = difflib.get_close_matches(var_name, names, n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                raise PlantError(
                    f"{self.path}: the plant needs a Real {'/'.join(causality)} for role {role!r}, looked for variable "
                    f"{var_name!r}{hint}; the FMU has: {', '.join(names) or 'none'}. Map it in the scenario: "
                    f"[vessel.ports] {role} = \"<variable name>\""
                )
            return var.valueReference

        self.input_vrs = [resolve(r, ("input",), True) for r in ports.inputs]
        self.output_vrs = [resolve(r, ("output",), True) for r in ports.outputs]
        self.param_vrs = {r: resolve(r, ("parameter",), True) for r in ports.required_parameters}
        for r in ports.optional_parameters:
            vr = resolve(r, ("parameter",), False)
            if vr is not None:
                self.param_vrs[r] = vr
        mapped = {port_map.get(r, r) for r in ports.outputs}
        for v in self.md.modelVariables:
            if v.causality == "output" and v.type == "Real" and v.name not in mapped:
                self.extra_outputs[v.name] = v.valueReference
        self.ports = ports
        self._extra_vrs = list(self.extra_outputs.values())
        self._extra_names = list(self.extra_outputs)
        self._all_out = self.output_vrs + self._extra_vrs
        self._unzip = Path(unzip_dir).resolve() if unzip_dir else None  # fmpy needs an absolute path (file URI)
        self._own_unzip = False
        self.fmu: FMU2Slave | None = None
        self._instantiated = False
        self.t = 0.0

    # -- the one checked call ---------------------------------------------------------------------
    def _call(self, fn_name: str, *args):
        try:
            return getattr(self.fmu, fn_name)(*args)
        except FMICallException as exc:
            raise PlantError(f"FMU {self.name!r} ({self.path.name}): {fn_name} failed at t = {self.t:.3f} s: {exc}") from None
        except (OSError, ValueError) as exc:
            raise PlantError(f"FMU {self.name!r} ({self.path.name}): {fn_name} failed at t = {self.t:.3f} s: "
                             f"{type(exc).__name__}: {exc}") from None

    def setup(self, parameters: Mapping[str, float], start_time: float = 0.0) -> None:
        """Extract, instantiate and initialise the FMU with ``parameters`` (by role)."""
        if self._unzip is None:
            import tempfile

            self._unzip = Path(tempfile.mkdtemp(prefix="berth-fmu-"))
            self._own_unzip = True
        extract(str(self.path), unzipdir=str(self._unzip))
        self.fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=str(self._unzip),
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName="plant",
        )
        self.t = start_time
        self._call("instantiate")
        self._instantiated = True
        self._call("setupExperiment", None, start_time)
        self._call("enterInitializationMode")
        unknown = [r for r in parameters if r not in self.param_vrs]
        for r in unknown:
            if r in self.ports.required_parameters:
                raise PlantError(f"FMU {self.name!r}: no parameter for role {r!r}")
        items = [(self.param_vrs[r], float(v)) for r, v in parameters.items() if r in self.param_vrs]
        if items:
            self._call("setReal", [vr for vr, _ in items], [v for _, v in items])
        self._call("exitInitializationMode")

    def set_inputs(self, values: Sequence[float]) -> None:
        """Set the command inputs, in ``ports.inputs`` order."""
        self._call("setReal", self.input_vrs, list(values))

    def do_step(self, t: float, h: float) -> None:
        self.t = t
        self._call("doStep", t, h)
        self.t = t + h

    def outputs(self) -> tuple[list[float], dict[str, float]]:
        """(state outputs in ``ports.outputs`` order, extra outputs by variable name); non-finite -> PlantError."""
        vals = self._call("getReal", self._all_out)
        n = len(self.output_vrs)
        for i, v in enumerate(vals):
            if not math.isfinite(v):
                role = self.ports.outputs[i] if i < n else self._extra_names[i - n]
                raise PlantError(f"FMU {self.name!r}: output {role!r} is {v} at t = {self.t:.3f} s")
        return list(vals[:n]), dict(zip(self._extra_names, vals[n:]))

    def close(self) -> None:
        if self.fmu is not None and self._instantiated:  # freeing an instance that never was crashes the host
            for fn in ("terminate", "freeInstance"):
                try:
                    getattr(self.fmu, fn)()
                except Exception:
                    pass
        self.fmu = None
        self._instantiated = False
        if self._own_unzip and self._unzip is not None:
            shutil.rmtree(self._unzip, ignore_errors=True)
            self._unzip = None
