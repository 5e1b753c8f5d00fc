"""One co-simulation FMU of FMI 1.0, 2.0 or 3.0 as the plant, stepped through fmpy's low-level API.

``FmuPlant`` is the plant's one surface: ``setup(parameters)``, ``set_inputs(values)``, ``do_step(t, h)``,
``outputs()``, ``close()``, all in SI and by role (``plant.interface``); unit conversions happen here and
nowhere else. The FMI version's own call sequence sits behind a small backend per version:

| FMI | instantiate | parameters | initialization | values |
|---|---|---|---|---|
| 1.0 | ``fmiInstantiateSlave`` | after instantiation | ``fmiInitializeSlave`` | ``fmiSet/GetReal`` |
| 2.0 | ``fmi2Instantiate`` | after ``setupExperiment``, before initialization mode | enter/exit initialization | ``fmi2Set/GetReal`` |
| 3.0 | ``fmi3InstantiateCoSimulation`` | before initialization mode | enter/exit initialization | ``fmi3Set/GetFloat64`` |

Every FMI call goes through ``FmuPlant._call``, which turns a failing status into a ``PlantError`` naming
the FMU, the function, the sim time, the status and the FMU's own last log messages. A model-exchange-only
FMU is refused with a ``PlantConfigError`` saying what it offers.

Loading (``setup``) fails with a ``PlantConfigError`` (exit 2) naming the FMU file and what failed: its shared
library cannot be loaded (missing for this platform, not a library, truncated: checked before the loader maps
it, since mapping a truncated ELF file past its end kills the process with SIGBUS; missing FMI functions), or
the FMU creates no instance (e.g. a pythonfmu FMU whose Python code fails to import). Most FMUs say why an
instantiation failed only with debug logging on, so a silent failure is retried once with it on, and the
FMU's own messages are part of the error.
"""
from __future__ import annotations

import collections
import contextlib
import difflib
import ctypes
import logging
import math
import os
import shutil
import struct
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import NamedTuple

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException

from .errors import PlantConfigError, PlantError
from .events import EventTargets, Target, classify
from .interface import POSE_ROLES, VELOCITY_ROLES, PlantInterface, resolve_interface

__all__ = ["FmuInstance", "FmuPlant", "PlantOutputs", "read_fmu"]

_log = logging.getLogger("berth.plant")
_fmu_log = logging.getLogger("berth.plant.fmu")
_STATUS = ("OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING")


def read_fmu(path: Path):
    """The model description of the FMU at ``path``; PlantConfigError if it cannot be read or stepped."""
    if not path.is_file():
        raise PlantConfigError(f"{path}: no such FMU; build the project's FMUs with `berth build-fmus`")
    try:
        md = read_model_description(str(path))
    except Exception as exc:
        raise PlantConfigError(f"{path}: cannot read modelDescription.xml: {exc}") from None
    if md.fmiVersion not in ("1.0", "2.0", "3.0"):
        raise PlantConfigError(f"{path}: FMI version {md.fmiVersion!r}; Berth steps FMI 1.0, 2.0 and 3.0")
    if md.coSimulation is None:
        offers = [k for k, v in (("model exchange", md.modelExchange),
                                 ("scheduled execution", getattr(md, "scheduledExecution", None))) if v is not None]
        raise PlantConfigError(
            f"{path}: FMI {md.fmiVersion} FMU {md.modelName!r} offers {' and '.join(offers) or 'no interface'} but "
            "not co-simulation; Berth steps co-simulation FMUs. Export the model as a co-simulation FMU (most tools "
            "have the option, e.g. with a fixed-step solver inside), or wrap it, e.g. with "
            "fmu-manipulation-toolbox or OMSimulator")
    return md


class PlantOutputs(NamedTuple):
    """One sample of the plant's outputs, in SI (a NamedTuple: made once per step, it must be cheap)."""

    eta: tuple[float, float, float]
    nu: tuple[float, float, float] | None
    """The plant's body velocity, if it exposes one (for an ``eta`` plant: the truth, not for control)."""
    feedback: dict[str, float]
    """Feedback roles (e.g. ``alpha1_actual``, rad)."""
    extras: dict[str, float]
    """Real outputs no role maps, by variable name (FMU units)."""


class _Logger:
    """Collects the FMU's log messages: into Python logging and the last few for error messages."""

    def __init__(self, name: str):
        self.name = name
        self.recent: collections.deque[str] = collections.deque(maxlen=8)

    def __call__(self, status: int, category: bytes | None, message: bytes | None) -> None:
        text = " ".join(line.strip() for line in (message or b"").decode("utf-8", "replace").splitlines()
                        if line.strip())  # one line: it ends up in a one-line error message
        label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
        self.recent.append(f"[{label}] {text}")
        (_fmu_log.warning if status >= 1 else _fmu_log.debug)("%s: [%s] %s", self.name, label, text)

    def tail(self) -> str:
        return ("; the FMU logged: " + " | ".join(self.recent)) if self.recent else ""


class _Backend:
    """The version-specific call sequence of one FMU instance."""

    INSTANTIATE = "fmi2Instantiate"
    """The FMI function that creates an instance (for messages)."""

    def __init__(self, md, unzip: Path, instance_name: str, log: _Logger):
        self.md, self.unzip, self.log = md, unzip, log
        self.instance_name = instance_name

    def library(self) -> Path:
        """The shared library fmpy loads (FMI 1.0 and 2.0 layout; FMI 3.0 overrides)."""
        from fmpy import platform, sharedLibraryExtension

        return self.unzip / "binaries" / platform / (self.md.coSimulation.modelIdentifier + sharedLibraryExtension)

    def load(self) -> None:
        """Load the shared library and its FMI functions (fmpy's FMU object)."""

    def instantiate(self, logging_on: bool = False) -> None: ...
    def enter(self, start_time: float, parameters: list[tuple[int, float]]) -> None:
        """Into initialization mode with the start values set (FMI 1.0: initialized outright)."""

    def exit(self) -> None:
        """Out of initialization mode (FMI 1.0: nothing to do)."""

    def start(self, start_time: float, parameters: list[tuple[int, float]]) -> None:
        self.enter(start_time, parameters)
        self.exit()

    def set(self, vrs: list[int], values: list[float]) -> None: ...
    def get(self, vrs: list[int]) -> list[float]: ...
    def step(self, t: float, h: float) -> None: ...
    def finish(self) -> None: ...

    # The per-step path: the inputs and outputs as ctypes arrays built once (fmpy's setReal/getReal build
    # new ones on every call, ~15 us of a native step), through fmpy's checked fmi*Set/Get functions.
    def bind(self, in_vrs: list[int], out_vrs: list[int]) -> None:
        self._in_vr = (ctypes.c_uint * len(in_vrs))(*in_vrs)
        self._in_val = (ctypes.c_double * len(in_vrs))()
        self._out_vr = (ctypes.c_uint * len(out_vrs))(*out_vrs)
        self._out_val = (ctypes.c_double * len(out_vrs))()

    def set_bound(self, values) -> None:
        self._in_val[:] = values
        self._set_raw(self._in_vr, self._in_val)

    def get_bound(self) -> list[float]:
        self._get_raw(self._out_vr, self._out_val)
        return self._out_val[:]


def _callbacks(module, *, step_finished: bool, log: _Logger):
    """fmpy's callback struct of FMI 1.0 (``fmpy.fmi1``) or 2.0 (``fmpy.fmi2``) with our logger; fmpy's logger
    proxy formats the FMU's printf-style messages before they reach it."""
    from ctypes import byref

    from fmpy import calloc, free

    v = module.__name__.rsplit(".", 1)[-1]  # fmi1 | fmi2
    cb = getattr(module, f"{v}CallbackFunctions")()
    cb.logger = getattr(module, f"{v}CallbackLoggerTYPE")(lambda c, inst, status, cat, msg: log(status, cat, msg))
    cb.allocateMemory = getattr(module, f"{v}CallbackAllocateMemoryTYPE")(calloc)
    cb.freeMemory = getattr(module, f"{v}CallbackFreeMemoryTYPE")(free)
    if step_finished:
        cb.stepFinished = None
    try:
        from fmpy.logging import addLoggerProxy

        addLoggerProxy(byref(cb))
    except Exception:  # pragma: no cover - fmpy without its logging helper
        pass
    return cb


class _RealBackend(_Backend):
    """FMI 1.0 and 2.0: Real values through set/getReal, the same doStep, terminate and free."""

    def _slave(self, cls):
        return cls(guid=self.md.guid, unzipDirectory=str(self.unzip),
                   modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=self.instance_name)

    def set(self, vrs, values):
        self.fmu.setReal(vrs, values)

    def get(self, vrs):
        return self.fmu.getReal(vrs)

    def step(self, t, h):
        self.fmu.doStep(t, h)

    def finish(self):
        self.fmu.terminate()
        self.fmu.freeInstance()

    def _set_raw(self, vr, val):
        self._fmi_set(self.fmu.component, vr, len(vr), val)

    def _get_raw(self, vr, val):
        self._fmi_get(self.fmu.component, vr, len(vr), val)


_FMI1_STATUS_FUNCTIONS = ("fmi1DoStep", "fmi1InitializeSlave", "fmi1CancelStep", "fmi1SetRealInputDerivatives",
                          "fmi1GetRealOutputDerivatives", "fmi1GetStatus", "fmi1GetRealStatus",
                          "fmi1GetIntegerStatus", "fmi1GetBooleanStatus", "fmi1GetStringStatus")
"""fmpy 0.3.32 declares these FMI 1.0 functions as returning a string, so any status but OK (a refused step)
crashes the host when ctypes reads it: they return fmiStatus, an int."""


class _Fmi1(_RealBackend):
    INSTANTIATE = "fmiInstantiateSlave"

    def load(self) -> None:
        from fmpy import fmi1

        self.fmu = self._slave(fmi1.FMU1Slave)
        self._fmi_set, self._fmi_get = self.fmu.fmi1SetReal, self.fmu.fmi1GetReal
        for fn in _FMI1_STATUS_FUNCTIONS:
            f = self.fmu._functions.get(fn)
            if f is not None:
                f.restype = ctypes.c_int

    def instantiate(self, logging_on: bool = False) -> None:
        from fmpy import fmi1

        self._callbacks = _callbacks(fmi1, step_finished=True, log=self.log)
        self.fmu.instantiate(functions=self._callbacks, loggingOn=logging_on)
        if not self.fmu.component:
            raise FMICallException(function="fmiInstantiateSlave", status=3)

    def enter(self, start_time, parameters):
        if parameters:
            self.fmu.setReal([vr for vr, _ in parameters], [v for _, v in parameters])
        self.fmu.initialize(tStart=start_time)


class _Fmi2(_RealBackend):
    def load(self) -> None:
        from fmpy import fmi2

        self.fmu = self._slave(fmi2.FMU2Slave)
        self._fmi_set, self._fmi_get = self.fmu.fmi2SetReal, self.fmu.fmi2GetReal

    def instantiate(self, logging_on: bool = False) -> None:
        from fmpy import fmi2

        self._callbacks = _callbacks(fmi2, step_finished=False, log=self.log)
        self.fmu.instantiate(callbacks=self._callbacks, loggingOn=logging_on)

    def enter(self, start_time, parameters):
        # start values before initialization mode, as fmpy's simulate_fmu and libcosim set them (FMI 2.0 allows
        # it for variables with initial exact or approx): an FMU that computes its initial outputs on entering
        # initialization mode then reports them from the start values given
        self.fmu.setupExperiment(None, start_time)
        if parameters:
            self.fmu.setReal([vr for vr, _ in parameters], [v for _, v in parameters])
        self.fmu.enterInitializationMode()

    def exit(self):
        self.fmu.exitInitializationMode()


class _Fmi3(_Backend):
    INSTANTIATE = "fmi3InstantiateCoSimulation"

    def library(self) -> Path:
        from fmpy import platform_tuple, sharedLibraryExtension

        return (self.unzip / "binaries" / platform_tuple
                / (self.md.coSimulation.modelIdentifier + sharedLibraryExtension))

    def load(self) -> None:
        from fmpy.fmi3 import FMU3Slave

        self.fmu = FMU3Slave(guid=self.md.guid, unzipDirectory=str(self.unzip),
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=self.instance_name)

    def instantiate(self, logging_on: bool = False) -> None:
        self.fmu.instantiate(loggingOn=logging_on, logMessage=lambda env, status, cat, msg: self.log(status, cat, msg))

    def enter(self, start_time, parameters):
        if parameters:  # in the Instantiated state, as for FMI 2.0
            self.fmu.setFloat64([vr for vr, _ in parameters], [v for _, v in parameters])
        self.fmu.enterInitializationMode(startTime=start_time)

    def exit(self):
        self.fmu.exitInitializationMode()

    def set(self, vrs, values):
        self.fmu.setFloat64(vrs, values)

    def get(self, vrs):
        return self.fmu.getFloat64(vrs)

    def step(self, t, h):
        _, terminate, _, _ = self.fmu.doStep(t, h)
        if terminate:
            raise PlantError(f"the FMU asked to terminate the simulation at t = {t + h:.3f} s")

    def finish(self):
        self.fmu.terminate()
        self.fmu.freeInstance()

    def _set_raw(self, vr, val):
        self.fmu.fmi3SetFloat64(self.fmu.component, vr, len(vr), val, len(val))

    def _get_raw(self, vr, val):
        self.fmu.fmi3GetFloat64(self.fmu.component, vr, len(vr), val, len(val))


_BACKENDS = {"1.0": _Fmi1, "2.0": _Fmi2, "3.0": _Fmi3}


def library_problem(lib: Path, unzip: Path | None = None) -> str | None:
    """Why the shared library ``lib`` of an unpacked FMU cannot be loaded, or None if the loader may try it.
    Checks that it exists (else lists the platforms the FMU has binaries for) and, for an ELF file, that its
    headers and every segment the loader maps lie inside the file: a truncated library would be mapped past its
    end and the first touch of the missing pages kills the process (SIGBUS) instead of raising."""
    if not lib.is_file():
        binaries = (unzip or lib.parent.parent.parent) / "binaries"
        have = sorted(p.name for p in binaries.iterdir() if p.is_dir()) if binaries.is_dir() else []
        return (f"the FMU has no binary for this platform (no {lib.parent.name}/{lib.name}; it has binaries for: "
                f"{', '.join(have) or 'none'})")
    try:
        size = lib.stat().st_size
        with open(lib, "rb") as fh:
            head = fh.read(64)
            if head[:4] != b"\x7fELF":
                return None  # not ELF (or another platform's format): the loader says what it is
            if len(head) < 52 or head[4] not in (1, 2) or head[5] not in (1, 2):
                return f"not a valid ELF file ({size} bytes; header truncated or corrupt)"
            end = "<" if head[5] == 1 else ">"
            if head[4] == 2:  # 64-bit
                if len(head) < 64:
                    return f"not a valid ELF file ({size} bytes; header truncated)"
                phoff, shoff = struct.unpack_from(end + "QQ", head, 32)
                phentsize, phnum, shentsize, shnum = struct.unpack_from(end + "HHHH", head, 54)
                ph_fmt, ph_offset_at = end + "IIQQQQQQ", (2, 5)  # p_type, p_flags, p_offset, ..., p_filesz
            else:
                phoff, shoff = struct.unpack_from(end + "II", head, 28)
                phentsize, phnum, shentsize, shnum = struct.unpack_from(end + "HHHH", head, 42)
                ph_fmt, ph_offset_at = end + "IIIIIIII", (1, 4)  # p_type, p_offset, ..., p_filesz
            if phoff + phnum * phentsize > size:
                return f"truncated: its program headers end at byte {phoff + phnum * phentsize}, the file has {size}"
            if shoff and shoff + shnum * shentsize > size:
                return f"truncated: its section headers end at byte {shoff + shnum * shentsize}, the file has {size}"
            need = struct.calcsize(ph_fmt)
            for i in range(phnum):
                fh.seek(phoff + i * phentsize)
                raw = fh.read(need)
                if len(raw) < need:
                    return f"truncated: program header {i} is cut off"
                fields_ = struct.unpack(ph_fmt, raw)
                offset, filesz = fields_[ph_offset_at[0]], fields_[ph_offset_at[1]]
                if offset + filesz > size:
                    return f"truncated: segment {i} ends at byte {offset + filesz}, the file has {size}"
    except (OSError, struct.error) as exc:
        return f"cannot read it: {exc}"
    return None


def _load_reason(exc: Exception, lib: Path) -> str:
    """The loader's reason without fmpy's wrapping and the temporary path."""
    text = str(exc.__context__) if isinstance(exc.__context__, OSError) else f"{exc}"
    return text.replace(f"{lib}: ", "").replace(str(lib), lib.name) or type(exc).__name__


class FmuInstance:
    """One instance of one co-simulation FMU: loading, the FMI calls (each checked by ``_call``), closing.

    ``FmuPlant`` (the plant of a run: one FMU) and ``plant.system.SystemPlant`` (a system of FMUs: one instance
    per component) are both built on it; it knows value references, not roles or units.

    Args:
        path: the ``.fmu`` file.
        md: its model description (read from ``path`` if None).
        instance_name: the FMI instance name.
        label: how messages name it (default ``FMU 'Model' (file.fmu)``).
    """

    def __init__(self, path: str | Path, md=None, *, instance_name: str = "plant", label: str | None = None):
        self.path = Path(path)
        self.md = md if md is not None else read_fmu(self.path)
        self.name = self.md.modelName
        self.instance_name = instance_name
        self.label = label or f"FMU {self.name!r} ({self.path.name})"
        self._unzip: Path | None = None
        self._own_unzip = False
        self._log = _Logger(self.name)
        self._backend: _Backend | None = None
        self._instantiated = False
        self.t = 0.0

    # -- the one checked call ---------------------------------------------------------------------
    def _call(self, fn_name: str, *args):
        try:
            return getattr(self._backend, fn_name)(*args)
        except PlantError as exc:
            raise PlantError(f"{self.label}: {exc}{self._log.tail()}") from None
        except FMICallException as exc:
            raise PlantError(f"{self.label}: {fn_name} failed at t = {self.t:.3f} s: "
                             f"{exc}{self._log.tail()}") from None
        except (OSError, ValueError, TypeError, AttributeError) as exc:
            raise PlantError(f"{self.label}: {fn_name} failed at t = {self.t:.3f} s: "
                             f"{type(exc).__name__}: {exc}{self._log.tail()}") from None

    def _where(self) -> str:
        return f"{self.label[:-len(self.path.name) - 3]} ({self.path})" if self.label.endswith(f"({self.path.name})") \
            else f"{self.label} ({self.path})"

    def _load(self) -> None:
        """Load the FMU's shared library; PlantConfigError naming the FMU file, the library and why not."""
        where = self._where()
        lib = self._backend.library()
        shown = lib.relative_to(self._unzip) if lib.is_relative_to(self._unzip) else lib
        problem = library_problem(lib, self._unzip)
        if problem is not None:
            raise PlantConfigError(f"{where}: cannot load its shared library {shown}: {problem}")
        cwd = os.getcwd()
        try:
            self._backend.load()
        except Exception as exc:
            raise PlantConfigError(f"{where}: cannot load its shared library {shown}: "
                                   f"{_load_reason(exc, lib)}{self._log.tail()}") from None
        finally:  # fmpy changes into the library's folder to load it, and stays there when that fails
            with contextlib.suppress(OSError):
                os.chdir(cwd)

    def _instantiate_failure(self, exc: Exception) -> str:
        """The message of a failed instantiation, with the FMU's own log messages: if it logged none, it is
        asked once more with debug logging on (most FMUs only then say why; the attempt's instance, if any, is
        freed)."""
        fn = self._backend.INSTANTIATE
        why = "" if str(exc).startswith("Failed to instantiate") else f" ({type(exc).__name__}: {exc})"
        retried = ""
        if not self._log.recent:
            try:
                self._backend.instantiate(logging_on=True)
                if getattr(self._backend.fmu, "component", None):
                    retried = "; a second attempt with debug logging on did create one"
                    with contextlib.suppress(Exception):
                        self._backend.fmu.freeInstance()
            except Exception:
                pass
        tail = self._log.tail() or "; the FMU logged nothing, with debug logging on too"
        return f"{self._where()}: cannot instantiate it: {fn} returned no instance{why}{retried}{tail}"

    @property
    def fmu(self):
        """The fmpy instance (None before ``open`` and after ``close``)."""
        return getattr(self._backend, "fmu", None) if self._instantiated else None

    def open(self, unzip_dir: str | Path | None = None) -> None:
        """Extract (into ``unzip_dir``, default a private temporary folder removed by ``close``), load and
        instantiate; PlantConfigError naming the FMU and what failed."""
        if unzip_dir is not None:
            self._unzip = Path(unzip_dir).resolve()  # fmpy needs an absolute path (file URI)
        else:
            self._unzip = Path(tempfile.mkdtemp(prefix="berth-fmu-"))
            self._own_unzip = True
        try:
            extract(str(self.path), unzipdir=str(self._unzip))
        except Exception as exc:
            raise PlantConfigError(f"{self.path}: cannot unpack the FMU: {exc}") from None
        self._backend = _BACKENDS[self.md.fmiVersion](self.md, self._unzip, self.instance_name, self._log)
        self._load()
        try:
            self._backend.instantiate()
        except Exception as exc:
            raise PlantConfigError(self._instantiate_failure(exc)) from None
        self._instantiated = True

    def start(self, start_time: float, items: list[tuple[int, float]]) -> None:
        """Set the start values ``items`` (value reference, value) and initialise at ``start_time``."""
        self.t = start_time
        try:
            self._call("start", start_time, items)
        except PlantError as exc:
            raise PlantConfigError(f"{exc} (while initializing)") from None

    def enter(self, start_time: float, items: list[tuple[int, float]]) -> None:
        """Into initialization mode with the start values ``items`` set (``start`` = ``enter`` + ``exit``; a
        system of FMUs exchanges connected values in between)."""
        self.t = start_time
        try:
            self._call("enter", start_time, items)
        except PlantError as exc:
            raise PlantConfigError(f"{exc} (while initializing)") from None

    def exit(self) -> None:
        try:
            self._call("exit")
        except PlantError as exc:
            raise PlantConfigError(f"{exc} (while leaving initialization)") from None

    def bind(self, in_vrs: list[int], out_vrs: list[int]) -> None:
        """The per-step inputs and outputs (``set_bound``, ``get_bound``)."""
        self._backend.bind(in_vrs, out_vrs)

    def set_bound(self, values) -> None:
        self._call("set_bound", values)

    def get_bound(self) -> list[float]:
        return self._call("get_bound")

    def set(self, vrs: list[int], values: list[float]) -> None:
        self._call("set", vrs, values)

    def get(self, vrs: list[int]) -> list[float]:
        return self._call("get", vrs)

    def step(self, t: float, h: float) -> None:
        self.t = t
        self._call("step", t, h)
        self.t = t + h

    def tail(self) -> str:
        """The FMU's last log messages, for an error message."""
        return self._log.tail()

    def close(self) -> None:
        if self._backend is not None and self._instantiated:  # freeing an instance that never was crashes
            try:
                self._backend.finish()
            except Exception:
                pass
        self._backend = None
        self._instantiated = False
        if self._own_unzip and self._unzip is not None:
            shutil.rmtree(self._unzip, ignore_errors=True)
            self._unzip = None


class FmuPlant:
    """One FMU instance as the plant of a run.

    Args:
        path: the ``.fmu`` file.
        vessel_commands: the vessel's thruster command names (the ``thrusters`` profile's input roles).
        inputs, outputs: the interface profile (``plant.interface``).
        ports: the scenario's port map, role -> variable name or {variable, factor, offset}.
        unzip_dir: where to unpack the FMU (default: a private temporary folder, removed by ``close``).
    """

    def __init__(self, path: str | Path, vessel_commands: Sequence[str], *, inputs: str = "thrusters",
                 outputs: str = "eta_nu", ports: Mapping[str, object] | None = None,
                 unzip_dir: str | Path | None = None, instance_name: str = "plant", key: str = "vessel.ports"):
        self.path = Path(path)
        self.md = read_fmu(self.path)
        self.name = self.md.modelName
        self.interface: PlantInterface = resolve_interface(
            self.md, vessel_commands=vessel_commands, inputs=inputs, outputs=outputs, ports=ports,
            where=f"FMU {self.path.name} (model {self.name!r}, FMI {self.md.fmiVersion})", key=key)
        itf = self.interface
        p = itf.ports
        self._in = [p[r] for r in itf.commands]
        self._in_vrs = [q.value_reference for q in self._in]
        self._in_conv = None if all(q.conversion.identity for q in self._in) else [q.conversion for q in self._in]
        out_roles = list(POSE_ROLES) + ([*VELOCITY_ROLES] if itf.has_velocity else [])
        self._fb_roles = list(itf.feedback_roles())
        self._out_roles = out_roles + self._fb_roles
        self._has_nu = itf.has_velocity
        self._out = [p[r] for r in self._out_roles]
        self._extra_names = list(itf.extra_outputs)
        self._all_vrs = [q.value_reference for q in self._out] + list(itf.extra_outputs.values())
        self._out_conv = [q.conversion for q in self._out]
        self._out_identity = all(c.identity for c in self._out_conv)
        self._unzip = unzip_dir
        self._inst = FmuInstance(self.path, self.md, instance_name=instance_name)
        self._targets = EventTargets(self._event_target)
        for w in itf.warnings:
            _log.warning("%s", w)

    @property
    def t(self) -> float:
        return self._inst.t

    @property
    def fmu(self):
        """The fmpy instance (None before ``setup`` and after ``close``)."""
        return self._inst.fmu

    def setup(self, parameters: Mapping[str, float], start_time: float = 0.0) -> None:
        """Extract, instantiate and initialise the FMU with ``parameters`` (by role, SI); roles the plant
        does not have are skipped (the caller checks what it needs through ``interface``)."""
        self._inst.open(self._unzip)
        self._inst.bind(self._in_vrs, self._all_vrs)
        items = []
        for role, value in parameters.items():
            port = self.interface.ports.get(role)
            if port is not None:
                items.append((port.value_reference, port.conversion.from_si(float(value))))
        self._inst.start(start_time, items)

    def _event_target(self, target: str) -> Target:
        """A role or a variable of this FMU as a scenario event's target (``plant.events``)."""
        where = f"FMU {self.path.name} (model {self.name!r})"
        variables = {v.name: v for v in self.md.modelVariables}
        port = self.interface.ports.get(target)
        if port is not None:
            var, conv = variables[port.variable], port.conversion
        elif target in variables:
            var, conv = variables[target], None
        else:
            names = [v.name for v in self.md.modelVariables if v.causality in ("input", "parameter")]
            close = difflib.get_close_matches(target, names + list(self.interface.ports), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise PlantConfigError(f"events: target {target!r}: {where} has no role or variable of that name{hint}; "
                                   f"its inputs and parameters: {', '.join(names)}")
        classify(var, where, target)
        label = target if port is None else f"{target} ({var.name})"
        command_vars = [q.variable for q in self._in]
        if var.name in command_vars:
            return Target(label, "driven", slot=command_vars.index(var.name), conversion=conv)
        return Target(label, "free", instance=self._inst, value_reference=var.valueReference, conversion=conv)

    def check_event_target(self, target: str, action: str) -> None:
        """PlantConfigError if scenario events cannot act on ``target`` (a role or a variable name)."""
        self._targets.resolve(target, action)

    def apply_event(self, target: str, action: str, value: float) -> str:
        """Apply one scenario event now (before the next step); returns what was done, for the record."""
        return self._targets.apply(target, action, value)

    def set_inputs(self, values: Sequence[float]) -> None:
        """Set the command inputs (SI), in ``interface.commands`` order."""
        if self._in_conv is not None:
            values = [c.from_si(float(v)) for c, v in zip(self._in_conv, values)]
        if self._targets.overrides:
            values = self._targets.override(values)
        self._inst.set_bound(values)

    def do_step(self, t: float, h: float) -> None:
        self._inst.step(t, h)

    def outputs(self) -> PlantOutputs:
        """The outputs at the present time, in SI; a non-finite value is a PlantError."""
        vals = self._inst.get_bound()
        n = len(self._out)
        if not all(map(math.isfinite, vals)):
            i = next(i for i, v in enumerate(vals) if not math.isfinite(v))
            role = self._out_roles[i] if i < n else self._extra_names[i - n]
            raise PlantError(f"FMU {self.name!r}: output {role!r} is {vals[i]} at t = {self.t:.3f} s{self._inst.tail()}")
        si = vals[:n] if self._out_identity else [c.to_si(v) for c, v in zip(self._out_conv, vals[:n])]
        eta = (si[0], si[1], si[2])
        k = 3
        nu = None
        if self._has_nu:
            nu = (si[3], si[4], si[5])
            k = 6
        feedback = dict(zip(self._fb_roles, si[k:n]))
        return PlantOutputs(eta, nu, feedback, dict(zip(self._extra_names, vals[n:])))

    def close(self) -> None:
        self._inst.close()
