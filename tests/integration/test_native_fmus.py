"""The native C plant FMUs (fmus.native): valid FMI 1/2/3, the pythonfmu FMUs' interface, bit-identical
trajectories, complete FMU state, a plain C host without Python, and the FMI 1.0 foreign-shaped plant."""
from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from fmus.build import build_fmus, validate
from fmus.native.build import NativeBuildError, build_native_fmu, build_native_fmus
from fmus.params import load_vessel
from tests.plants.fmi1 import NAMES as FERRY_NAMES
from tests.plants.fmi1 import UNITS as FERRY_UNITS
from tests.plants.fmi1 import build_fmi1_plant

pytestmark = pytest.mark.integration

DT = 0.1
POSE_VEL = ("x", "y", "psi", "u", "v", "r")
VESSELS = {
    "MilliAmpere": (("fx1", "fy1", "fx2", "fy2"), POSE_VEL),
    "NorthernClipper": (("f1", "f2", "f3", "alpha1", "alpha2"), POSE_VEL + ("alpha1_actual", "alpha2_actual")),
}
CURRENT = {"MilliAmpere": dict(current_speed=0.3, current_direction=2.0),
           "NorthernClipper": dict(current_speed=0.4, current_direction=-1.0)}
HOST_SOURCE = Path(__file__).resolve().parents[2] / "fmus" / "native" / "host_test.c"


def ma_command(k: int) -> list[float]:
    """A varying milliAmpere command that often exceeds the 500 N per-thruster magnitude limit."""
    t = k * DT
    return [600.0 * math.sin(0.05 * t) + 200.0, 400.0 * math.cos(0.07 * t), 700.0 * math.cos(0.04 * t),
            -500.0 * math.sin(0.09 * t) + (300.0 if k % 400 < 200 else 0.0)]


def nc_command(k: int) -> list[float]:
    """A varying Northern Clipper command: forces beyond their limits, angle steps beyond the rate limit, angle
    commands off the legal arcs (wrapped and in the illegal sector)."""
    t = k * DT
    alpha1 = [0.3, 3.0, -1.5, 4.4, -2.9][(k // 300) % 5]
    alpha2 = [-0.3, -3.0, 1.5, -4.4, 2.9][(k // 350) % 5]
    return [1.5e5 + 1e5 * math.sin(0.05 * t), 2.5e5 * abs(math.cos(0.07 * t)), 1.2e5 * math.sin(0.1 * t),
            alpha1, alpha2]


COMMANDS = {"MilliAmpere": ma_command, "NorthernClipper": nc_command}
ENV_INPUTS = ("current_speed", "current_direction", "X_ext", "Y_ext", "N_ext")


def environment(name: str, k: int) -> dict[str, float]:
    """Varying environment inputs: an external force and moment (zero, -0.0 or non-zero over stretches) and a
    current that changes every 250 steps (sometimes to the same value, sometimes to no current)."""
    t = k * DT
    scale = (1.0, 1.0, 1.0) if name == "MilliAmpere" else (500.0, 500.0, 3e4)
    on = k % 170 >= 40
    return {"X_ext": scale[0] * 90.0 * math.sin(0.3 * t) if on else 0.0,
            "Y_ext": scale[1] * 50.0 * math.cos(0.11 * t) if k % 230 >= 60 else -0.0,
            "N_ext": scale[2] * 30.0 * math.sin(0.07 * t) if on else -0.0,
            "current_speed": [0.3, 0.3, 0.6, 0.0, 0.15][(k // 250) % 5],
            "current_direction": [2.0, -1.0, -1.0, 0.4][(k // 300) % 4]}


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, Path]:
    """native/<name>, native3/<name> (FMI 2, 3), ref/<name> (pythonfmu FMI 2) and Ferry1 (FMI 1.0) -> path."""
    root = tmp_path_factory.mktemp("native_fmus")
    built = dict(build_native_fmus(root / "fmus"))
    built.update({f"ref/{n}": p for n, p in build_fmus(root / "ref", ["MilliAmpere", "NorthernClipper"]).items()})
    built["Ferry1"] = build_fmi1_plant(root / "plants")
    return built


@pytest.mark.parametrize("key", ["native/MilliAmpere", "native/NorthernClipper", "native3/MilliAmpere",
                                 "native3/NorthernClipper", "Ferry1"])
def test_fmpy_validate_reports_no_problems(fmus, key):
    assert validate(fmus[key]) == []


@pytest.mark.parametrize("name", list(VESSELS))
@pytest.mark.parametrize("folder", ["native", "native3"])
def test_same_interface_as_the_pythonfmu_fmu(fmus, name, folder):
    ref = fmpy.read_model_description(str(fmus[f"ref/{name}"]))
    md = fmpy.read_model_description(str(fmus[f"{folder}/{name}"]))
    assert md.modelName == ref.modelName == name
    assert md.coSimulation.modelIdentifier == name
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate

    def table(m):
        return [(v.name, v.valueReference, v.causality, v.variability, v.initial, float(v.start), v.unit)
                for v in m.modelVariables if v.causality != "independent"]

    assert table(md) == table(ref)
    units = {u.name: u.baseUnit for u in md.unitDefinitions}
    assert {v.unit for v in md.modelVariables} <= set(units)
    assert units["N"].kg == 1 and units["N"].m == 1 and units["N"].s == -2 and units["rad/s"].rad == 1
    ex = md.defaultExperiment
    assert (float(ex.startTime), float(ex.stopTime), float(ex.stepSize)) == (0.0, 600.0, 0.1)
    if folder == "native3":
        (time,) = [v for v in md.modelVariables if v.causality == "independent"]
        assert time.name == "time" and time.unit == "s"


def _saturates(name: str, steps: int) -> bool:
    """Whether the command sequence drives some thruster beyond its limit."""
    p = load_vessel(name.lower() if name == "MilliAmpere" else "northern_clipper")
    cmds = np.array([COMMANDS[name](k) for k in range(steps)])
    if name == "MilliAmpere":
        return bool((np.hypot(cmds[:, 0], cmds[:, 1]) > p.f_max).mean() > 0.1)
    return bool((cmds[:, :3] > p.f_max).any(axis=1).mean() > 0.1)


@pytest.mark.parametrize("env", [False, True], ids=["constant_current", "environment_inputs"])
@pytest.mark.parametrize("name", list(VESSELS))
@pytest.mark.parametrize("folder", ["native", "native3"])
def test_trajectory_equals_the_pythonfmu_fmu(fmus, open_plant, name, folder, env):
    """The same doubles as the pythonfmu FMU; ``environment_inputs``: also with a varying external force and a
    current changed mid-run (set between steps, as a connected Environment FMU does)."""
    inputs, outputs = VESSELS[name]
    init = dict(x0=5.0, y0=-3.0, psi0=0.4, u0=0.8, v0=-0.1, r0=0.02)
    native = open_plant(fmus[f"{folder}/{name}"], **init, **CURRENT[name])
    ref = open_plant(fmus[f"ref/{name}"], **init, **CURRENT[name])
    assert _saturates(name, 3000)
    worst = 0.0
    for k in range(3000):
        cmd = dict(zip(inputs, COMMANDS[name](k)))
        if env:
            cmd.update(environment(name, k))
        native.step(cmd)
        ref.step(cmd)
        worst = max(worst, float(np.max(np.abs(native.get(outputs) - ref.get(outputs)))))
    assert worst == 0.0
    final = ref.get(outputs)
    assert np.hypot(final[0] - 5.0, final[1] + 3.0) > 20.0  # the vessel went somewhere


@pytest.mark.parametrize("name", list(VESSELS))
@pytest.mark.parametrize("folder", ["native", "native3"])
def test_fmu_state_round_trip(fmus, open_plant, name, folder):
    inputs, outputs = VESSELS[name]
    command = COMMANDS[name]
    plant = open_plant(fmus[f"{folder}/{name}"], u0=0.5, **CURRENT[name])
    for k in range(1000):
        plant.step({**dict(zip(inputs, command(k))), **environment(name, k)})
    assert plant.t == pytest.approx(100.0)
    held = environment(name, 999)
    saved, t_saved = plant.get_state(), plant.t
    blob = plant.serialize(saved)

    def continuation(p):
        rows = []
        for k in range(1000, 1200):
            p.step(dict(zip(inputs, command(k))))
            rows.append(p.get(outputs))
        return np.array(rows)

    first = continuation(plant)
    # Another current (the model is rebuilt for it) and force, then back to the save point: restoring brings
    # back the saved environment inputs, and the model for the saved current.
    plant.step({"current_speed": 0.9, "current_direction": 0.1, "X_ext": 1.0})
    plant.set_state(saved)
    plant.t = t_saved
    assert plant.get(list(ENV_INPUTS)).tolist() == [held[n] for n in ENV_INPUTS]
    assert np.array_equal(continuation(plant), first)

    # A fresh instance given the serialized state continues identically: no internal state is lost.
    other = open_plant(fmus[f"{folder}/{name}"])
    other.set_state(other.deserialize(blob))
    other.t = t_saved
    assert np.array_equal(continuation(other), first)
    if name == "NorthernClipper":
        # Mid-slew at the save point (command step at k = 900): the actual angles are part of the state.
        assert abs(first[0, 6] - command(1000)[3]) > 0.5


@pytest.fixture(scope="module")
def c_host(tmp_path_factory) -> Path:
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc is not installed")
    exe = tmp_path_factory.mktemp("host") / "host_test"
    inc = Path(fmpy.__file__).resolve().parent / "c-code"
    subprocess.run([gcc, "-std=c99", "-O2", "-Wall", f"-I{inc}", "-o", str(exe), str(HOST_SOURCE), "-ldl", "-lm"],
                   check=True, capture_output=True, text=True)
    return exe


@pytest.mark.parametrize("name", list(VESSELS))
def test_plain_c_host_runs_the_fmu_without_python(fmus, c_host, tmp_path, name):
    path = fmus[f"native/{name}"]
    md = fmpy.read_model_description(str(path))
    with zipfile.ZipFile(path) as z:
        z.extractall(tmp_path)
    lib = tmp_path / "binaries" / "linux64" / f"{name}.so"
    inputs, outputs = VESSELS[name]
    proc = subprocess.run([str(c_host), str(lib), md.guid, (tmp_path / "resources").as_uri(), str(len(inputs)),
                           str(len(outputs))], env={"PATH": "/usr/bin:/bin"}, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert "is not finite" in proc.stderr  # the logger callback received the refused step's message
    match = re.search(r"t=(\S+) state=(.*)", proc.stdout)
    assert match, proc.stdout
    assert float(match.group(1)) == pytest.approx(100.0)
    state = [float(s) for s in match.group(2).split()]
    assert len(state) == len(outputs) and all(map(math.isfinite, state))
    assert abs(state[0]) + abs(state[1]) > 1.0


def test_shared_library_needs_only_libc_and_libm(fmus, tmp_path):
    with zipfile.ZipFile(fmus["native/MilliAmpere"]) as z:
        z.extractall(tmp_path)
    ldd = subprocess.run(["ldd", str(tmp_path / "binaries/linux64/MilliAmpere.so")], capture_output=True, text=True)
    needed = {line.split()[0] for line in ldd.stdout.splitlines() if "=>" in line}
    assert needed <= {"libm.so.6", "libc.so.6"}, ldd.stdout
    assert {"sources/milliampere.c", "sources/berth_config.h", "sources/fmi2.c"} <= set(z.namelist())


def _si(canonical: str, value: float) -> float:
    _, factor, offset = FERRY_UNITS.get(canonical, ("", 1.0, 0.0))
    return factor * value + offset


def test_fmi1_foreign_plant_equals_the_native_fmi2_plant(fmus, open_plant):
    md = fmpy.read_model_description(str(fmus["Ferry1"]))
    assert md.fmiVersion == "1.0" and md.modelName == "Ferry1"
    units = {v.name: v.unit for v in md.modelVariables}
    assert units["propulsion.fwd.fx"] == "kN" and units["nav.heading"] == "deg" and units["nav.surge"] == "knot"
    assert units["nav.yawRate"] == "deg/s" and units["sea.current.direction"] == "deg"
    assert not any("h_int" in n or "step" in n for n in units)

    # Parameters in the plant's units; the native FMU gets the same values converted to SI, so both get the
    # same doubles (the FMU converts with the same SI = factor * v + offset).
    ferry_par = {"x0": 5.0, "y0": -3.0, "psi0": 20.0, "u0": 1.5, "v0": -0.2, "r0": 1.0,
                 "current_speed": 0.6, "current_direction": 115.0}
    ferry = open_plant(fmus["Ferry1"], **{FERRY_NAMES[k]: v for k, v in ferry_par.items()})
    native = open_plant(fmus["native/MilliAmpere"], **{k: _si(k, v) for k, v in ferry_par.items()})
    inputs, outputs = VESSELS["MilliAmpere"]
    worst = 0.0
    for k in range(3000):
        cmd_kn = [c / 1000.0 for c in ma_command(k)]
        # The current (knots, deg) changes between steps, the external force (canonical names, N) too.
        env = {"current_speed": [1.2, 0.0, 0.4][(k // 700) % 3], "current_direction": [115.0, -30.0][(k // 900) % 2],
               "X_ext": 40.0 * math.sin(0.01 * k), "Y_ext": 0.0, "N_ext": -25.0 if k % 500 < 250 else 0.0}
        ferry.step({**{FERRY_NAMES[n]: c for n, c in zip(inputs, cmd_kn)},
                    **{FERRY_NAMES.get(n, n): v for n, v in env.items()}})
        native.step({**{n: _si(n, c) for n, c in zip(inputs, cmd_kn)}, **{n: _si(n, v) for n, v in env.items()}})
        got = [_si(n, v) for n, v in zip(outputs, ferry.get([FERRY_NAMES[n] for n in outputs]))]
        worst = max(worst, float(np.max(np.abs(np.array(got) - native.get(outputs)))))
    assert worst <= 1e-9
    assert native.get(["x"])[0] != 5.0


@pytest.mark.parametrize("bad", [math.nan, math.inf])
@pytest.mark.parametrize("key, port", [("native/MilliAmpere", "fx1"), ("native3/NorthernClipper", "alpha2"),
                                       ("Ferry1", "propulsion.aft.fy")])
def test_non_finite_input_fails_the_step_and_keeps_the_state(fmus, open_plant, key, port, bad):
    plant = open_plant(fmus[key])
    outputs = [v.name for v in plant.md.modelVariables if v.causality == "output"]
    inputs = [v.name for v in plant.md.modelVariables if v.causality == "input"]
    plant.step(dict.fromkeys(inputs, 0.1))
    before = plant.get(outputs)
    with pytest.raises(FMICallException, match="DoStep"):
        plant.step({port: bad})
    after = plant.get(outputs)
    assert np.all(np.isfinite(after)) and np.array_equal(after, before)
    # The instance is still usable once the input is finite again.
    plant.t -= DT
    plant.step({port: 0.1})
    assert not np.array_equal(plant.get(outputs), before)


@pytest.mark.parametrize("key", ["native/MilliAmpere", "native3/NorthernClipper", "Ferry1"])
def test_bad_parameter_fails_initialization(fmus, open_plant, key):
    plant = open_plant(fmus[key], start=False)
    name = "sea.current.speed" if key == "Ferry1" else "current_speed"
    with pytest.raises(FMICallException):
        plant.start(**{name: -1.0})


def _structure(path: Path):
    import xml.etree.ElementTree as ET

    with zipfile.ZipFile(path) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


@pytest.mark.parametrize("name", list(VESSELS))
def test_outputs_depend_on_no_input_in_every_fmi_version(fmus, tmp_path, name):
    """FMI 2.0 ``<Unknown dependencies=""/>``, FMI 3.0 ``<Output dependencies=""/>``, FMI 1.0 an empty
    ``<DirectDependency/>`` per output (without it an FMI 1.0 output depends on all inputs); the current and the
    external force are inputs everywhere."""
    _, outputs = VESSELS[name]
    fmi1 = build_native_fmu(name.lower() if name == "MilliAmpere" else "northern_clipper", 1, tmp_path / "v1.fmu")
    assert validate(fmi1) == []
    md2, md3 = _structure(fmus[f"native/{name}"]), _structure(fmus[f"native3/{name}"])
    unknowns = md2.findall("ModelStructure/Outputs/Unknown")
    assert len(unknowns) == len(outputs) and all(u.get("dependencies") == "" for u in unknowns)
    out3 = md3.findall("ModelStructure/Output")
    assert len(out3) == len(outputs) and all(o.get("dependencies") == "" for o in out3)
    md1 = _structure(fmi1)
    for sv in md1.iter("ScalarVariable"):
        dependency = sv.find("DirectDependency")
        if sv.get("causality") == "output":
            assert dependency is not None and len(dependency) == 0, sv.get("name")
        else:
            assert dependency is None
    for md in (md1, md2):
        causality = {sv.get("name"): (sv.get("causality"), sv.get("variability")) for sv in md.iter("ScalarVariable")}
        assert all(causality[n] == ("input", "continuous") for n in ENV_INPUTS)
    assert all(v.get("causality") == "input" for v in md3.iter("Float64") if v.get("name") in ENV_INPUTS)


@pytest.mark.parametrize("bad", [dict(current_speed=-0.5), dict(current_direction=math.nan),
                                 dict(X_ext=math.inf), dict(N_ext=math.nan)])
@pytest.mark.parametrize("key", ["native/MilliAmpere", "native3/NorthernClipper", "Ferry1"])
def test_bad_environment_input_fails_the_step_and_keeps_the_state(fmus, open_plant, key, bad):
    plant = open_plant(fmus[key])
    names = FERRY_NAMES if key == "Ferry1" else {}  # Ferry1: the current in knots and deg, X_ext... in N
    commands = [names.get(n, n) for n in VESSELS["NorthernClipper" if "Clipper" in key else "MilliAmpere"][0]]
    outputs = [v.name for v in plant.md.modelVariables if v.causality == "output"]
    plant.step({**dict.fromkeys(commands, 0.1), names.get("current_speed", "current_speed"): 0.2})
    before = plant.get(outputs)
    with pytest.raises(FMICallException, match="DoStep"):
        plant.step({names.get(n, n): v for n, v in bad.items()})
    assert np.array_equal(plant.get(outputs), before)
    plant.t -= DT
    plant.step({names.get(n, n): (0.1 if n == "current_speed" else 0.0) for n in bad})
    assert np.all(np.isfinite(plant.get(outputs))) and not np.array_equal(plant.get(outputs), before)


def test_error_message_reaches_the_fmi2_logger(fmus, tmp_path):
    md = fmpy.read_model_description(str(fmus["native/MilliAmpere"]))
    fmpy.extract(str(fmus["native/MilliAmpere"]), unzipdir=tmp_path)
    messages = []
    from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2CallbackAllocateMemoryTYPE
    from fmpy.fmi2 import fmi2CallbackFreeMemoryTYPE, calloc, free

    def log(env, instance, status, category, message):
        messages.append((status, category.decode(), message.decode()))

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(log)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(tmp_path), modelIdentifier="MilliAmpere")
    fmu.instantiate(callbacks=cb)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.setReal([0], [math.nan])
    with pytest.raises(FMICallException):
        fmu.doStep(0.0, DT)
    assert messages and messages[-1][0] == 3 and messages[-1][1] == "logStatusError"
    assert "input fx1 = nan" in messages[-1][2] and "not advanced" in messages[-1][2]
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu.setReal([0, vr["current_speed"]], [0.0, -0.25])
    with pytest.raises(FMICallException):
        fmu.doStep(0.0, DT)
    assert "bad current (current_speed, current_direction) at t = 0 s: current_speed must be a finite speed >= 0" \
        in messages[-1][2] and "-0.25" in messages[-1][2] and "not advanced" in messages[-1][2]
    fmu.terminate()
    fmu.freeInstance()


def test_rebuild_is_skipped_when_up_to_date(fmus):
    dest = fmus["native/MilliAmpere"].parent.parent
    before = {k: fmus[k].stat().st_mtime_ns for k in ("native/MilliAmpere", "native3/NorthernClipper")}
    again = build_native_fmus(dest)
    assert {k: again[k].stat().st_mtime_ns for k in before} == before
    assert not list(dest.rglob("*.tmp"))
    with pytest.raises(ValueError, match="MilliAmpere"):
        build_native_fmus(dest, ["Milliampere"])


def test_generator_rejects_bad_names_and_units(tmp_path):
    with pytest.raises(NativeBuildError, match="unknown variable"):
        build_native_fmu("milliampere", 2, tmp_path / "a.fmu", names={"fx9": "a"})
    with pytest.raises(NativeBuildError, match="only parameters"):
        build_native_fmu("milliampere", 2, tmp_path / "a.fmu", names={"x": None})
    with pytest.raises(NativeBuildError, match="two variables"):
        build_native_fmu("milliampere", 2, tmp_path / "a.fmu", names={"x": "y"})
    with pytest.raises(NativeBuildError, match="factor"):
        build_native_fmu("milliampere", 2, tmp_path / "a.fmu", units={"x": ("km", 0.0, 0.0)})


def test_missing_compiler_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", str(tmp_path / "no-such-gcc"))
    with pytest.raises(NativeBuildError, match="C compiler"):
        build_native_fmu("milliampere", 2, tmp_path / "a.fmu")
    monkeypatch.delenv("CC")
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(NativeBuildError, match="no C compiler found"):
        build_native_fmu("milliampere", 2, tmp_path / "b.fmu")
    assert not os.path.exists(tmp_path / "a.fmu")
