"""Berth's Python API: load a scenario, change it in code, run it, and read what happened.

::

    import berth

    sc = berth.load_scenario("scenarios/milliampere_open_harbor.toml")
    result = berth.run(sc, plant=berth.Plant.from_toml("my_ferry.toml"), method="B",
                       current=(0.2, 90.0), out_dir="runs/ferry-b")
    result.docked, result.dock_time_s, result.min_clearance_m
    result.trajectory.eta            # (n, 3) x, y, psi of the simulated vessel
    result.events[-1].kind           # "run_end"
    result.recording                 # runs/ferry-b/recording.rrd (rerun runs/ferry-b/recording.rrd)

``berth run`` is this module's ``run`` behind an argument parser: same options, same exit codes, same errors.

How a run is executed: ``run`` applies every override here (so bad input raises ``ScenarioError`` before
anything starts), writes the resulting scenario to ``RUN_DIR/scenario.json`` and starts the orchestrator as a
child process on it. The child steps the plant and spawns the participants; this process stands behind it:
a Ctrl-C, a SIGTERM (from the command line) or ``timeout_s`` ends the run as ``interrupted`` with its summary
and recording written, and an orchestrator that dies (a segfault in an in-process plant FMU) still gets its
summary, trajectory and recording from the journal it kept (``orchestrator.run.postmortem``); so does a second
interrupt, which kills the orchestrator at once. Every run has its own run id, loopback endpoint, FMU unpack
folder and run directory, so runs side by side (threads, ``pytest -n``) do not meet: a run locks its directory
(``RUN_DIR/.lock``) and a second run into it fails with ``RunSetupError``; a finished run's directory may be
used again (its old artefacts are removed first).
"""
from __future__ import annotations

import errno
import fcntl
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import tomllib
import uuid
from dataclasses import asdict, dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import IO, Any, Mapping

import numpy as np

from messages.auth import SECRET_ENV, RunSecret, SecretError
from messages.bus import ZenohOptions
from messages.errors import ScenarioError
from messages.keys import validate_run_id
from orchestrator import SUPERVISED_ENV
from messages.types import Event
from messages.scenario import Scenario, load_scenario, scenario_from_dict, scenario_to_dict, with_overrides
from plant.errors import PlantConfigError

__all__ = ["load_scenario", "override", "resolve", "run", "Plant", "RunResult", "RunEvent", "Trajectory", "ScenarioError",
           "PlantConfigError", "RunSetupError", "EXIT_REACHED", "EXIT_NOT_REACHED", "EXIT_BAD_INPUT",
           "EXIT_FAILURE", "SCENARIO_FILE", "ROOT", "shipped_scenarios"]

EXIT_REACHED, EXIT_NOT_REACHED, EXIT_BAD_INPUT, EXIT_FAILURE = 0, 1, 2, 3
"""The exit codes of ``berth run`` (and ``RunResult.exit_code``): docked or reached / time limit / bad input,
nothing run / failure during the run."""
EXIT_CODES = (EXIT_REACHED, EXIT_NOT_REACHED, EXIT_BAD_INPUT, EXIT_FAILURE)
SECRET_FILE = "secret"
"""In the run directory of a run with participants started by hand: the run secret (mode 600), for their
``--secret-file``; removed when the run ends."""
SCENARIO_FILE = "scenario.json"
"""In the run directory: the scenario exactly as run (overrides applied), the orchestrator's input."""
ROOT = Path(__file__).resolve().parents[1]
"""The Berth checkout (holds scenarios/ and, after ``make fmus``, build/fmus)."""
INTERRUPT_GRACE_S = 60.0
"""Wall seconds an interrupted orchestrator gets to write its summary and recording before it is killed (a
second interrupt kills it at once); either way ``run`` then writes the summary from its journal."""
LOCK_FILE = ".lock"
"""In the run directory: locked (flock) by the run that uses it, and naming it (run id, pid, host)."""
STALE_FILES = ("summary.json", "trajectory.csv", "events.jsonl", "recording.rrd", "postmortem.json", SECRET_FILE,
               "run.log", "controller.log", "planner.log", "sensor.log", "plant.log")
STALE_DIRS = ("parts", "fmu")
"""What a previous run left in a run directory that a run of the same id uses again (``make demo`` into
runs/demo with --run-id demo): removed before the new run starts, so that nothing of the old run is merged
into the new recording or read by a post-mortem. A run of another id is refused there (``_remove_stale``)."""


class RunSetupError(ValueError):
    """The run cannot be set up outside the scenario: an unusable run directory or option (exit 2)."""


# ---------------------------------------------------------------------------------------------------------
# Scenarios and plants
# ---------------------------------------------------------------------------------------------------------
def shipped_scenarios(kind: str = "all") -> list[Path]:
    """Berth's shipped scenario files: ``all``, ``docking`` (a planner takes the vessel to the quay) or
    ``station_keeping`` (the DP controller holds a target), sorted by name."""
    if kind not in ("all", "docking", "station_keeping"):
        raise ValueError(f"shipped_scenarios: kind {kind!r}: use all, docking or station_keeping")
    out = []
    for path in sorted((ROOT / "scenarios").glob("*.toml")):
        with open(path, "rb") as fh:
            method = tomllib.load(fh).get("planner", {}).get("method", "none")
        if kind == "all" or (kind == "docking") == (method != "none"):
            out.append(path)
    return out


def override(sc: Scenario, **sections: Mapping[str, Any]) -> Scenario:
    """A copy of ``sc`` with keys of sections replaced and validated again, e.g.
    ``override(sc, planner={"method": "A"}, environment={"current_speed": 0.2})``; a bad value raises
    ``ScenarioError`` naming the key."""
    return with_overrides(sc, **{k: dict(v) for k, v in sections.items()})


@dataclass(frozen=True)
class Plant:
    """A plant FMU (or a system of FMUs: an .ssd, .ssp or OSP .xml in ``fmu``) and how its variables map onto
    Berth's roles: the ``[vessel]`` keys of a scenario that describe the plant (``fmu``, ``inputs``, ``outputs``,
    ``ports``, ...). ``Plant.from_toml`` reads them from
    a plant file (a ``[vessel]`` table, or the keys at top level; ``fmu`` relative to the file)."""

    fmu: str
    inputs: str | None = None
    outputs: str | None = None
    ports: Mapping[str, Any] | None = None
    name: str = ""
    """A short label for test ids and reports (default: the FMU's file name)."""
    extra: Mapping[str, Any] = field(default_factory=dict)
    """Further ``[vessel]`` keys (fmi_version, start_tolerance_m, ...)."""

    @property
    def label(self) -> str:
        return self.name or Path(self.fmu).stem

    def vessel_overrides(self) -> dict[str, Any]:
        path = str(Path(self.fmu).resolve())
        system = Path(path).suffix.lower() in (".ssd", ".ssp", ".xml")  # a system of FMUs (plant.system)
        out: dict[str, Any] = {"system": path, "fmu": ""} if system else {"fmu": path, "system": ""}
        for key in ("inputs", "outputs", "ports"):
            value = getattr(self, key)
            if value is not None:
                out[key] = dict(value) if key == "ports" else value
        out.update(self.extra)
        return out

    @classmethod
    def from_fmu(cls, path: str | Path, name: str = "") -> "Plant":
        return cls(fmu=str(path), name=name)

    @classmethod
    def from_toml(cls, path: str | Path) -> "Plant":
        """Read a plant file; a missing file or bad TOML raises ``ScenarioError`` naming it."""
        path = Path(path)
        try:
            with open(path, "rb") as fh:
                data = tomllib.load(fh)
        except OSError as exc:
            raise ScenarioError(f"{path}: cannot read the plant file: {exc.strerror}") from None
        except tomllib.TOMLDecodeError as exc:
            raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
        name = data.get("name", "")
        table = dict(data.get("vessel", data))
        table.pop("name", None)
        if "fmu" not in table or not isinstance(table["fmu"], str):
            raise ScenarioError(f"{path}: [vessel] fmu: missing; set it to the plant FMU's path (relative to "
                                "this file)")
        fmu = Path(table.pop("fmu"))
        fmu = fmu if fmu.is_absolute() else (path.parent / fmu)
        known = {k: table.pop(k) for k in ("inputs", "outputs", "ports") if k in table}
        if "model" in table:
            raise ScenarioError(f"{path}: [vessel] model: a plant file does not choose the vessel model (the "
                                "scenario does); remove the key")
        return cls(fmu=str(fmu), name=name if isinstance(name, str) else "", extra=table, **known)

    @classmethod
    def of(cls, spec: "Plant | str | Path") -> "Plant":
        """A Plant from a Plant, a plant file (.toml) or an FMU path."""
        if isinstance(spec, Plant):
            return spec
        return cls.from_toml(spec) if str(spec).endswith(".toml") else cls.from_fmu(spec)


def _scenario(scenario: Scenario | str | Path) -> Scenario:
    """A Scenario, a scenario file (.toml), or a run directory's scenario.json (to run a run again)."""
    if isinstance(scenario, Scenario):
        return scenario
    if str(scenario).endswith(".json"):
        try:
            return read_resolved(Path(scenario))[0]
        except OSError as exc:
            raise ScenarioError(f"{scenario}: cannot read: {exc.strerror}") from None
        except (ValueError, KeyError) as exc:
            raise ScenarioError(f"{scenario}: not a run's scenario.json ({exc}); give a scenario .toml file") from None
    return load_scenario(scenario)


def resolve(scenario: Scenario | str | Path, *, plant: "Plant | str | Path | None" = None,
            method: str | None = None, current: tuple[float, float] | None = None,
            max_time_s: float | None = None, pace: str | None = None, realtime_factor: float | None = None,
            plant_place: str | None = None, dynamic_obstacles: str | None = None,
            overrides: Mapping[str, Mapping[str, Any]] | None = None) -> Scenario:
    """The scenario as ``run`` will run it: the file (or Scenario) with every override applied, validated."""
    sc = _scenario(scenario)
    sections: dict[str, dict[str, Any]] = {k: dict(v) for k, v in (overrides or {}).items()}

    def put(section: str, key: str, value: Any) -> None:
        if value is not None:
            sections.setdefault(section, {})[key] = value

    if plant is not None:
        sections.setdefault("vessel", {}).update(Plant.of(plant).vessel_overrides())
    put("planner", "method", method)
    put("planner", "dynamic_obstacles", dynamic_obstacles)
    if current is not None:
        speed, direction = current
        put("environment", "current_speed", float(speed))
        put("environment", "current_direction_deg", float(direction))
    put("run", "max_time_s", max_time_s)
    put("run", "pace", pace)
    put("run", "realtime_factor", realtime_factor)
    put("run", "plant", plant_place)
    return with_overrides(sc, **sections) if sections else sc


# ---------------------------------------------------------------------------------------------------------
# Results
# ---------------------------------------------------------------------------------------------------------
RunEvent = Event
"""One entry of the run's event log (``summary.json`` ``events``): step, t, kind, source, message, data."""


@dataclass(frozen=True)
class Trajectory:
    """The simulated trajectory (trajectory.csv) as arrays: one row per communication step."""

    t: np.ndarray
    """(n,) sim time, s."""
    eta: np.ndarray
    """(n, 3) x (north, m), y (east, m), psi (rad)."""
    nu: np.ndarray
    """(n, 3) u, v (m/s), r (rad/s) in the body frame."""
    u: np.ndarray
    """(n, m) the command applied from each sample to the next (NaN on the last row)."""
    command_names: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.t)

    @classmethod
    def read(cls, path: Path) -> "Trajectory":
        from orchestrator.run import trajectory_rows

        header, rows = trajectory_rows(path)
        a = np.array([[math.nan if v is None else v for v in row] for row in rows], dtype=float)
        a = a.reshape(len(rows), len(header))
        return cls(t=a[:, 0], eta=a[:, 1:4], nu=a[:, 4:7], u=a[:, 7:], command_names=tuple(header[7:]))


@dataclass(frozen=True)
class RunResult:
    """What one run left: its exit code, the summary's figures, and where its files are."""

    exit_code: int
    run_id: str
    run_dir: Path
    scenario: Scenario
    summary: Mapping[str, Any]
    """summary.json as written (empty if the run wrote none, see ``failure``)."""

    # -- the summary's figures, typed ---------------------------------------------------------------
    @property
    def success(self) -> bool:
        """Docked (or reached the target) and never touched land or an obstacle."""
        return bool(self.summary.get("success"))

    @property
    def docked(self) -> bool:
        return bool(self.summary.get("docked"))

    @property
    def reached(self) -> bool:
        return bool(self.summary.get("reached"))

    @property
    def collided(self) -> bool:
        return bool(self.summary.get("collided"))

    @property
    def exit_reason(self) -> str:
        """docked | reached | time_limit | collision | participant_lost | participant_stalled | startup_failed |
        plant_error | plant_lost | bad_fmu | bad_input | interrupted | disk_full | internal_error | no_summary."""
        return str(self.summary.get("exit_reason", "no_summary"))

    @property
    def failure(self) -> str | None:
        if not self.summary:
            return f"the run wrote no summary.json in {self.run_dir} (exit code {self.exit_code})"
        return self.summary.get("failure")

    @property
    def dock_time_s(self) -> float | None:
        return self.summary.get("dock_time_s")

    @property
    def time_to_target_s(self) -> float | None:
        return self.summary.get("time_to_target_s")

    @property
    def final_position_error_m(self) -> float | None:
        return self.summary.get("final_position_error_m")

    @property
    def final_heading_error_deg(self) -> float | None:
        return self.summary.get("final_heading_error_deg")

    @property
    def min_clearance_m(self) -> float | None:
        return self.summary.get("min_clearance_m")

    @property
    def sim_time_s(self) -> float:
        return float(self.summary.get("sim_time_s") or 0.0)

    @property
    def real_time_factor(self) -> float | None:
        return self.summary.get("real_time_factor")

    @property
    def planner(self) -> Mapping[str, Any]:
        """The planner's figures: solves, failures, solve_time_s {median, p95, max}, iterations, ..."""
        return self.summary.get("planner") or {}

    @cached_property
    def events(self) -> tuple[RunEvent, ...]:
        return tuple(RunEvent(**{k: e.get(k, d) for k, d in (("step", 0), ("t", 0.0), ("kind", ""),
                                                                 ("source", ""), ("message", ""), ("data", {}))})
                     for e in self.summary.get("events", ()))

    def events_of(self, *kinds: str) -> list[RunEvent]:
        return [e for e in self.events if e.kind in kinds]

    @cached_property
    def trajectory(self) -> Trajectory:
        """The simulated trajectory; raises FileNotFoundError if the run wrote none."""
        return Trajectory.read(self.run_dir / "trajectory.csv")

    # -- files --------------------------------------------------------------------------------------
    @property
    def recording(self) -> Path | None:
        path = self.run_dir / "recording.rrd"
        return path if path.is_file() else None

    @property
    def summary_path(self) -> Path:
        return self.run_dir / "summary.json"

    @property
    def log_path(self) -> Path:
        return self.run_dir / "run.log"

    @property
    def open_command(self) -> str:
        """The shell command that opens the recording in the Rerun viewer."""
        return f"rerun {self.recording or self.run_dir / 'recording.rrd'}"

    def figures(self) -> dict[str, float | str | None]:
        """The run's headline figures, flat (for test reports and tables)."""
        solve = self.planner.get("solve_time_s") or {}
        return {"exit_reason": self.exit_reason, "dock_time_s": self.dock_time_s,
                "time_to_target_s": self.time_to_target_s,
                "final_position_error_m": self.final_position_error_m,
                "final_heading_error_deg": self.final_heading_error_deg,
                "min_clearance_m": self.min_clearance_m,
                "min_clearance_against": self.summary.get("min_clearance_against"),
                "solves": self.planner.get("solves"), "failed_solves": self.planner.get("failures"),
                "solve_time_median_s": solve.get("median"), "solve_time_p95_s": solve.get("p95"),
                "solve_time_max_s": solve.get("max"), "sim_time_s": self.sim_time_s,
                "real_time_factor": self.real_time_factor}

    def __repr__(self) -> str:
        return (f"RunResult(run_id={self.run_id!r}, exit_code={self.exit_code}, exit_reason={self.exit_reason!r}, "
                f"run_dir={str(self.run_dir)!r})")


# ---------------------------------------------------------------------------------------------------------
# Running
# ---------------------------------------------------------------------------------------------------------
def default_run_id(sc: Scenario) -> str:
    return f"{sc.name[:40]}-{uuid.uuid4().hex[:8]}"


def _write_resolved(run_dir: Path, sc: Scenario, options: dict[str, Any]) -> Path:
    path = run_dir / SCENARIO_FILE
    path.write_text(json.dumps({"source": sc.source, "scenario": scenario_to_dict(sc), "options": options},
                               indent=1) + "\n")
    return path


class _RunLock:
    """The exclusive lock of one run on its run directory (``fcntl.flock`` on ``RUN_DIR/.lock``, taken without
    waiting): a second run into a directory in use fails at once with ``RunSetupError`` naming the run that
    holds it. The orchestrator child inherits the lock (the same open file), so the directory stays locked
    while it runs even if this process is killed."""

    def __init__(self, run_dir: Path, run_id: str):
        self.path = run_dir / LOCK_FILE
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)  # OSError: the directory is not writable
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = self._holder(fd)
            os.close(fd)
            raise RunSetupError(
                f"run directory {run_dir} is in use by run {holder.get('run_id', '?')} (pid {holder.get('pid', '?')} "
                f"on host {holder.get('host', '?')}): wait for it to end, or choose another with --out / out_dir"
            ) from None
        except OSError:
            os.close(fd)
            raise
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, (json.dumps({"run_id": run_id, "pid": os.getpid(), "host": socket.gethostname()})
                           + "\n").encode(), 0)
        except OSError:
            os.close(fd)
            raise
        self.fd = fd

    @staticmethod
    def _holder(fd: int) -> dict[str, Any]:
        try:
            data = json.loads(os.pread(fd, 4096, 0) or b"{}")
            return data if isinstance(data, dict) else {}
        except (OSError, ValueError):
            return {}

    def release(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


def _previous_run(run_dir: Path) -> str | None:
    """The run id of a run that already ran in ``run_dir`` (its scenario.json or summary.json), if any."""
    for name in ("summary.json", "events.jsonl", "trajectory.csv"):
        if (run_dir / name).exists():
            break
    else:
        return None
    try:
        return str(json.loads((run_dir / "summary.json").read_text())["run_id"])
    except (OSError, ValueError, KeyError, TypeError):
        return "an unknown run"


def _remove_stale(run_dir: Path, run_id: str) -> None:
    """Remove what a previous run of the same id left in ``run_dir`` (STALE_FILES, STALE_DIRS); the caller
    holds its lock. A folder that holds another run's results is refused: nothing of a run is lost by accident."""
    previous = _previous_run(run_dir)
    if previous is not None and previous != run_id:
        raise RunSetupError(f"run directory {run_dir} holds run {previous}: remove it, choose another --out / "
                            f"out_dir, or run it again in place with --run-id {previous}")
    for name in STALE_FILES:
        (run_dir / name).unlink(missing_ok=True)
    for name in STALE_DIRS:
        if (run_dir / name).is_dir():
            shutil.rmtree(run_dir / name)
    for tmp in run_dir.glob(".*.tmp"):  # an atomic write cut short
        tmp.unlink(missing_ok=True)


def _remove_fmu_folders(pid: int) -> None:
    """The private FMU unpack folders of orchestrator ``pid`` (``orchestrator.run.fmu_folder``), left behind when
    it was killed."""
    for path in Path(tempfile.gettempdir()).glob(f"berth-fmu-{pid}-*"):
        shutil.rmtree(path, ignore_errors=True)


def read_resolved(path: Path) -> tuple[Scenario, dict[str, Any]]:
    """The scenario and orchestrator options that ``run`` wrote into a run directory."""
    data = json.loads(Path(path).read_text())
    return scenario_from_dict(data["scenario"], data.get("source") or str(path)), data.get("options", {})


def run(scenario: Scenario | str | Path, *, plant: Plant | str | Path | None = None, method: str | None = None,
        current: tuple[float, float] | None = None, max_time_s: float | None = None,
        overrides: Mapping[str, Mapping[str, Any]] | None = None, pace: str | None = None,
        realtime_factor: float | None = None, spawn: bool = True, plant_place: str | None = None,
        dynamic_obstacles: str | None = None, run_id: str | None = None, out_dir: str | Path | None = None,
        listen: str | None = None, zenoh: ZenohOptions | None = None, fmu_dir: str | Path | None = None,
        timeout_s: float | None = None, stdout: IO | str | Path | None = None,
        raise_bad_input: bool = True, forward_signals: bool = False, view: str | None = None,
        progress: bool | None = None) -> RunResult:
    """Run one scenario and return its ``RunResult``.

    scenario: a file or a ``Scenario``. Changes, applied in this order and validated together:
      plant (a ``Plant``, a plant file .toml or an .fmu: the ``[vessel]`` plant keys), method (planner.method),
      current ((speed m/s, direction deg)), max_time_s, pace (lockstep | realtime), realtime_factor,
      plant_place (run.plant: auto | in_process | process), dynamic_obstacles, then ``overrides``
      ({section: {key: value}}, any scenario key, e.g. {"planner": {"max_solve_time_s": 5.0}}).
    spawn: start the participants (False: wait for them to be started by hand, ``--no-spawn``).
    run_id / out_dir: default ``<name>-<random>`` and ``runs/<run id>``.
    listen / zenoh: the orchestrator's endpoint (default a free loopback port) and Zenoh options.
    fmu_dir: where Berth's own FMUs are (BERTH_FMU_DIR; default build/fmus).
    timeout_s: wall-clock limit; on expiry the run is interrupted (exit_reason ``interrupted``, exit 3).
    stdout: where the orchestrator's console output goes: inherited (None), an open file, or a path.
    raise_bad_input: an FMU or map the orchestrator refuses (exit 2) raises ``PlantConfigError`` with its
      message, as the command line reports it; False returns the result (``berth run`` does).
    forward_signals: SIGINT/SIGTERM to this process end the run (as ``berth run``); needs the main thread.
    view: stream the run to a Rerun viewer while it goes: ``"spawn"`` starts one (``berth run --view``), or a
      viewer's ``rerun+http://HOST:PORT/proxy`` address (``--view-connect``); the recording file is written as
      without. Default: the ``BERTH_VIEW`` environment variable, else none.
    progress: the live progress line (shown only when stdout and stderr are terminals); False is ``--quiet``.
      Default: the ``BERTH_PROGRESS`` environment variable, else on.

    Raises ``ScenarioError`` (bad scenario or override), ``RunSetupError`` (a run directory that is not
    writable or in use by a live run, a run id another orchestrator on the network has, a bad option),
    ``PlantConfigError``; a KeyboardInterrupt interrupts the run, waits for its summary (a second one stops
    waiting), and is raised again.
    """
    sc = resolve(scenario, plant=plant, method=method, current=current, max_time_s=max_time_s, pace=pace,
                 realtime_factor=realtime_factor, plant_place=plant_place, dynamic_obstacles=dynamic_obstacles,
                 overrides=overrides)
    try:
        run_id = validate_run_id(run_id or default_run_id(sc))
    except ValueError as exc:
        raise RunSetupError(str(exc)) from None
    run_dir = Path(out_dir) if out_dir is not None else Path("runs") / run_id
    zenoh = zenoh or ZenohOptions()
    env = dict(os.environ, **{SUPERVISED_ENV: "1"})
    env.setdefault("PYTHONUNBUFFERED", "1")
    if view is not None:
        from messages.recording import LIVE_VIEW_ENV, check_viewer_url

        try:
            env[LIVE_VIEW_ENV] = view if view == "spawn" else check_viewer_url(view)
        except ValueError as exc:
            raise RunSetupError(f"view={view!r}: {exc}") from None
    if progress is not None:
        from orchestrator.progress import PROGRESS_ENV

        env[PROGRESS_ENV] = "1" if progress else "0"
    env.pop(SECRET_ENV, None)
    secret_written = None
    lock = None
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        lock = _RunLock(run_dir, run_id)  # also the check that the directory is writable
        _remove_stale(run_dir, run_id)
        if zenoh.secret_file:
            RunSecret.from_file(zenoh.secret_file)  # refuse a missing or world-readable file before anything runs
        else:
            secret = RunSecret.generate()
            if spawn:
                env[SECRET_ENV] = secret.hex
            else:  # participants started by hand read it from this file (named in the join hint)
                secret_written = secret.write(run_dir / SECRET_FILE)
                zenoh = replace(zenoh, secret_file=str(secret_written.resolve()))
        options = {"spawn": spawn, "listen": listen, "zenoh": asdict(zenoh)}
        resolved = _write_resolved(run_dir, sc, options)
    except BaseException as exc:
        if lock is not None:
            lock.release()
        if isinstance(exc, SecretError):
            raise RunSetupError(str(exc)) from None
        if isinstance(exc, OSError):
            what = "not writable: " if exc.errno in (errno.EROFS, errno.EACCES, errno.EPERM) else ""
            raise RunSetupError(f"run directory {run_dir}: {what}{exc.strerror or exc} (choose another with --out / "
                                "out_dir)") from None
        raise
    if fmu_dir is not None:
        env["BERTH_FMU_DIR"] = str(Path(fmu_dir).resolve())
    cmd = [sys.executable, "-m", "orchestrator", "--resolved", str(resolved), "--run-id", run_id,
           "--out", str(run_dir)]
    close = None
    try:
        if isinstance(stdout, (str, Path)):
            stdout = close = open(stdout, "w")
        try:
            child = subprocess.Popen(cmd, env=env, stdout=stdout, stderr=subprocess.STDOUT if stdout else None,
                                     pass_fds=(lock.fd,))
            rc, interrupted, forced = _supervise(child, timeout_s, forward_signals)
        finally:
            if close is not None:
                close.close()
            if secret_written is not None:  # the run is over: its secret opens nothing any more
                secret_written.unlink(missing_ok=True)
        if rc not in EXIT_CODES:  # the orchestrator died or was killed: its summary from its journal
            from orchestrator.run import RunOptions, postmortem

            rc = postmortem(RunOptions(scenario=sc, out_dir=run_dir, run_id=run_id, spawn=spawn), run_id, run_dir, rc,
                            forced=forced)
            _remove_fmu_folders(child.pid)
    finally:
        lock.release()
    result = RunResult(exit_code=int(rc), run_id=run_id, run_dir=run_dir, scenario=sc, summary=_read_summary(run_dir))
    if interrupted:
        raise KeyboardInterrupt
    if rc == EXIT_BAD_INPUT and raise_bad_input:
        message = result.failure or f"{sc.source}: the orchestrator refused the run (exit 2)"
        if result.exit_reason == "bad_input":  # the run id or a Zenoh option, not the plant
            raise RunSetupError(message)
        raise PlantConfigError(message)
    return result


def _read_summary(run_dir: Path) -> dict[str, Any]:
    try:
        return json.loads((run_dir / "summary.json").read_text())
    except (OSError, ValueError):
        return {}


def _supervise(child: subprocess.Popen, timeout_s: float | None,
               forward_signals: bool) -> tuple[int, bool, bool]:
    """Wait for the orchestrator; returns (its exit status, whether a KeyboardInterrupt arrived, whether it was
    killed by a second interrupt).

    An interrupt (a forwarded SIGINT or SIGTERM, a KeyboardInterrupt, the timeout) reaches it as one SIGTERM,
    which ends the run with its summary and recording. A second interrupt kills it at once, and so does
    INTERRUPT_GRACE_S passing; ``run`` then writes the summary from its journal."""
    stop_at: float | None = None
    forced = False

    def interrupt() -> None:
        nonlocal stop_at, forced
        if child.poll() is not None:
            return
        if stop_at is None:
            child.send_signal(signal.SIGTERM)
            stop_at = time.monotonic() + INTERRUPT_GRACE_S
        else:  # the second one: no more waiting
            forced = True
            child.kill()

    previous = {}
    if forward_signals:
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, lambda signum, frame: interrupt())
    deadline = None if timeout_s is None else time.monotonic() + timeout_s
    keyboard = False
    try:
        while True:
            # never a wait without a timeout: a signal handler's kill must be seen (a blocking wait resumes)
            limits = [x for x in (deadline if stop_at is None else None, stop_at) if x is not None]
            wait = min(max(min(limits) - time.monotonic(), 0.0), 0.2) if limits else 0.2
            try:
                return child.wait(timeout=wait), keyboard, forced
            except subprocess.TimeoutExpired:
                now = time.monotonic()
                if stop_at is not None and now >= stop_at:
                    child.kill()
                elif stop_at is None and deadline is not None and now >= deadline:
                    interrupt()
            except KeyboardInterrupt:
                keyboard = True
                interrupt()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def parse_pace(text: str) -> tuple[str, float | None]:
    """``lockstep`` | ``realtime`` | ``realtime:FACTOR`` -> (pace, factor)."""
    if text in ("lockstep", "realtime"):
        return text, None
    if text.startswith("realtime:"):
        try:
            factor = float(text.split(":", 1)[1])
        except ValueError:
            factor = -1.0
        if factor > 0:
            return "realtime", factor
    raise ValueError(f"pace {text!r}: use lockstep, realtime or realtime:FACTOR (FACTOR > 0)")
