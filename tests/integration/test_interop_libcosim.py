"""Berth's FMI 2.0 plant FMUs in OSP's co-simulation engine (libcosim master, through libcosimpy).

Each FMU is run twice with the same parameters and the same varying thruster commands (and, in the
``environment_inputs`` cases, the current and the external force, which are inputs too): once in libcosim's
fixed-step execution (initial values through ``real_initial_value``, inputs through an override manipulator,
η and ν read back each step through a last-value observer), once through fmpy's low-level API. The two must
agree to 1e-9 at every step, and bit for bit when fmpy is given libcosim's own step sizes. A second test loads
a two-FMU system (two instances of one vessel FMU with one connection) from an ``OspSystemStructure.xml``
written here.

libcosimpy reads FMI 1.0/2.0 only, so Berth's FMI 3.0 builds are not run here.
"""
from __future__ import annotations

import math
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.fmi2 import FMU2Slave

from fmus.build import build_fmus

pytestmark = pytest.mark.integration

try:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave
except (ImportError, OSError) as exc:  # OSError: libcosimc.so present but not loadable
    pytest.skip(f"libcosimpy (OSP's libcosim) cannot be imported: {exc!r}; `pip install libcosimpy` to run "
                "the libcosim interop tests", allow_module_level=True)

DT = 0.1
STEP_NS = 100_000_000
N_STEPS = 600
TOLERANCE = 1e-9
POSE_VEL = ("x", "y", "psi", "u", "v", "r")
INPUTS = {"MilliAmpere": ("fx1", "fy1", "fx2", "fy2"), "NorthernClipper": ("f1", "f2", "f3", "alpha1", "alpha2")}
OUTPUTS = {"MilliAmpere": POSE_VEL, "NorthernClipper": POSE_VEL + ("alpha1_actual", "alpha2_actual")}
PARAMETERS = {
    "MilliAmpere": dict(x0=12.0, y0=-4.0, psi0=0.6, u0=0.4, current_speed=0.3, current_direction=2.0),
    "NorthernClipper": dict(x0=150.0, y0=80.0, psi0=-0.8, u0=1.0, current_speed=0.5, current_direction=-1.0),
}


def ma_command(k: int) -> list[float]:
    """milliAmpere thruster forces (N), varying and beyond the 500 N limit at times."""
    t = k * DT
    return [400.0 * math.sin(0.2 * t) + 300.0, 250.0 * math.cos(0.13 * t), 450.0 * math.cos(0.1 * t),
            -300.0 * math.sin(0.17 * t) + (200.0 if k % 50 < 25 else 0.0)]


def nc_command(k: int) -> list[float]:
    """Northern Clipper forces (N) and azimuth angles (rad): angle steps beyond the rate limit."""
    t = k * DT
    return [1.5e5 + 1e5 * math.sin(0.05 * t), 2.5e5 * abs(math.cos(0.07 * t)), 1.2e5 * math.sin(0.1 * t),
            [0.3, 3.0, -1.5, 4.4, -2.9][(k // 60) % 5], [-0.3, -3.0, 1.5, -4.4, 2.9][(k // 70) % 5]]


COMMANDS = {"MilliAmpere": ma_command, "NorthernClipper": nc_command}
ENV_INPUTS = ("current_speed", "current_direction", "X_ext", "Y_ext", "N_ext")
ENV_SCALE = {"MilliAmpere": (1.0, 1.0, 1.0), "NorthernClipper": (500.0, 500.0, 3e4)}


def environment(model: str, k: int) -> list[float]:
    """The environment inputs (``ENV_INPUTS``) at step k: the current of ``PARAMETERS`` until step 200, then
    others, and a varying external force and moment, zero over stretches (and before step 50)."""
    t = k * DT
    sx, sy, sn = ENV_SCALE[model]
    on = k % 150 >= 50
    speed = [PARAMETERS[model]["current_speed"], 0.6, 0.1][k // 200]
    direction = [PARAMETERS[model]["current_direction"], -1.0, 0.5][k // 200]
    return [speed, direction, sx * 80.0 * math.sin(0.2 * t) if on else 0.0,
            sy * 40.0 * math.cos(0.1 * t) if on else -0.0, sn * 20.0 * math.sin(0.15 * t) if on else 0.0]


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, Path]:
    """"MilliAmpere", "NorthernClipper" (pythonfmu) and, where gcc builds them, "native/MilliAmpere",
    "native/NorthernClipper" (compiled C) -> FMI 2.0 FMU path."""
    dest = tmp_path_factory.mktemp("libcosim_fmus")
    built = dict(build_fmus(dest, ["MilliAmpere", "NorthernClipper"]))
    try:
        from fmus.native.build import NativeBuildError, build_native_fmus
    except ImportError:
        return built
    try:
        built.update(build_native_fmus(dest, fmi_versions=(2,)))
    except NativeBuildError:
        pass
    return built


def _fmu(fmus: dict[str, Path], key: str) -> Path:
    if key not in fmus:
        pytest.skip(f"{key}.fmu was not built (the native FMUs need gcc)")
    return fmus[key]


def model_of(key: str) -> str:
    return key.split("/")[-1]


# -- the two hosts ------------------------------------------------------------------------------------------

def libcosim_step(k: int) -> tuple[float, float]:
    """(t, h) of libcosim's step k: it keeps time in integer ns and hands the FMU t_k = k·Δ/1e9 and
    h = t_{k+1} - t_k in doubles, which is 0.1 only to within an ulp (e.g. 0.3 - 0.2 = 0.09999999999999998)."""
    t0, t1 = k * STEP_NS / 1e9, (k + 1) * STEP_NS / 1e9
    return t0, t1 - t0


def nominal_step(k: int) -> tuple[float, float]:
    return k * DT, DT


def run_fmpy(path: Path, unzipdir: Path, parameters: dict[str, float], inputs: tuple[str, ...],
             outputs: tuple[str, ...], commands: list[list[float]], steps=nominal_step) -> np.ndarray:
    """Step ``path`` with fmpy's low-level FMI 2.0 API: parameters before initialization, then per step k
    set inputs, doStep(*steps(k)), get outputs. Returns the outputs after each step, shape (steps, outputs)."""
    md = fmpy.read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmpy.extract(str(path), unzipdir=str(unzipdir))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(unzipdir), modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="reference")
    fmu.instantiate()
    try:
        fmu.setReal([vr[n] for n in parameters], list(parameters.values()))
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        in_vrs, out_vrs = [vr[n] for n in inputs], [vr[n] for n in outputs]
        rows = []
        for k, cmd in enumerate(commands):
            fmu.setReal(in_vrs, cmd)
            t, h = steps(k)
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            rows.append(fmu.getReal(out_vrs))
        fmu.terminate()
    finally:
        fmu.freeInstance()
    return np.array(rows)


def slave_references(execution: CosimExecution, index: int) -> dict[str, int]:
    return {v.name.decode(): v.reference for v in execution.slave_variables(index)}


def run_libcosim(path: Path, parameters: dict[str, float], inputs: tuple[str, ...], outputs: tuple[str, ...],
                 commands: list[list[float]]) -> tuple[np.ndarray, int]:
    """Step ``path`` in a libcosim fixed-step execution: parameters as initial values, commands through an
    override manipulator before each step, outputs from a last-value observer after it. Returns the outputs
    after each step (steps, outputs) and the execution's final time in ns."""
    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_step_size(STEP_NS)
    slave = CosimLocalSlave(fmu_path=str(path), instance_name="vessel")
    index = execution.add_local_slave(slave)
    assert index >= 0, f"libcosim could not load {path}"
    refs = slave_references(execution, index)
    observer = CosimObserver.create_last_value()
    manipulator = CosimManipulator.create_override()
    assert execution.add_observer(observer) and execution.add_manipulator(manipulator)
    for name, value in parameters.items():
        assert execution.real_initial_value(index, refs[name], value), name
    in_refs, out_refs = [refs[n] for n in inputs], [refs[n] for n in outputs]
    rows = []
    for k, cmd in enumerate(commands):
        assert manipulator.slave_real_values(index, in_refs, cmd), f"override at step {k}"
        assert execution.step(), f"libcosim step {k} failed"
        rows.append(observer.last_real_values(index, out_refs))
    return np.array(rows), execution.status().current_time


# -- tests --------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("env", [False, True], ids=["commands", "environment_inputs"])
@pytest.mark.parametrize("key", ["MilliAmpere", "NorthernClipper", "native/MilliAmpere", "native/NorthernClipper"])
def test_libcosim_steps_the_fmu_as_fmpy_does(fmus, tmp_path, key, env):
    """Within 1e-9 of fmpy with h = 0.1 (measured: ~1e-13, from libcosim's step sizes), and bit-identical
    to fmpy given libcosim's own (t, h). ``environment_inputs``: the current and the external force are inputs
    set through the override manipulator each step too, the current changed mid-run."""
    path = _fmu(fmus, key)
    model = model_of(key)
    inputs, outputs, parameters = INPUTS[model], OUTPUTS[model], PARAMETERS[model]
    commands = [COMMANDS[model](k) for k in range(N_STEPS)]
    if env:
        inputs = inputs + ENV_INPUTS
        commands = [cmd + environment(model, k) for k, cmd in enumerate(commands)]

    cosim, t_end = run_libcosim(path, parameters, inputs, outputs, commands)
    ref = run_fmpy(path, tmp_path / "fmpy", parameters, inputs, outputs, commands)

    assert t_end == N_STEPS * STEP_NS
    assert cosim.shape == ref.shape == (N_STEPS, len(outputs))
    assert np.all(np.isfinite(cosim))
    worst = float(np.max(np.abs(cosim - ref)))
    assert worst <= TOLERANCE, f"{key}: libcosim and fmpy differ by up to {worst:.3e}"
    same_steps = run_fmpy(path, tmp_path / "fmpy_ns", parameters, inputs, outputs, commands, steps=libcosim_step)
    assert np.array_equal(cosim, same_steps), \
        f"{key}: not bit-identical with libcosim's step sizes ({float(np.max(np.abs(cosim - same_steps))):.3e})"
    # The initial state and the commands reached the FMU: a trajectory that left its start
    eta0 = np.array([parameters["x0"], parameters["y0"]])
    assert np.hypot(*(ref[0, :2] - eta0)) < 1.0
    assert np.hypot(*(ref[-1, :2] - eta0)) > 10.0
    assert np.ptp(ref[:, 5]) > 1e-3
    if env:  # the environment inputs reached the FMU
        plain = run_fmpy(path, tmp_path / "plain", parameters, INPUTS[model], outputs,
                         [COMMANDS[model](k) for k in range(N_STEPS)])
        assert np.array_equal(plain[:50], ref[:50])  # the same current, no external force yet
        assert float(np.max(np.abs(plain[-1, :2] - ref[-1, :2]))) > 0.1


OSP_XML = """<?xml version="1.0" encoding="utf-8"?>
<OspSystemStructure xmlns="http://opensimulationplatform.com/MSMI/OSPSystemStructure" version="0.1">
  <StartTime>0.0</StartTime>
  <BaseStepSize>{dt}</BaseStepSize>
  <Algorithm>fixedStep</Algorithm>
  <Simulators>
    <Simulator name="lead" source="{fmu}" stepSize="{dt}">
      <InitialValues>
{lead}
      </InitialValues>
    </Simulator>
    <Simulator name="follower" source="{fmu}" stepSize="{dt}">
      <InitialValues>
{follower}
      </InitialValues>
    </Simulator>
  </Simulators>
  <Connections>
    <VariableConnection>
      <Variable simulator="lead" name="u"/>
      <Variable simulator="follower" name="fx1"/>
    </VariableConnection>
  </Connections>
</OspSystemStructure>
"""
LEAD = dict(x0=5.0, y0=-3.0, psi0=0.4, u0=1.5, current_speed=0.3, current_direction=2.0, fx1=400.0, fx2=350.0)
FOLLOWER = dict(x0=20.0, y0=10.0, psi0=-0.3, u0=0.2, current_speed=0.3, current_direction=2.0, fy2=50.0)


def _initial_values(values: dict[str, float]) -> str:
    return "\n".join(f'        <InitialValue variable="{n}"><Real value="{v!r}"/></InitialValue>'
                     for n, v in values.items())


def test_osp_system_structure_with_two_instances_and_a_connection(fmus, tmp_path):
    """Two MilliAmpere instances from an OspSystemStructure.xml: the lead with constant thrust from its initial
    values, the follower's fx1 connected to the lead's surge speed u. libcosim's fixed-step algorithm hands
    the lead's u at the start of each step to the follower, so the follower must reproduce, bit for bit, an
    fmpy run fed with the lead's u(t_k) (the lead's initial u0 at step 0), and the lead an fmpy run with
    constant thrust (both with libcosim's step sizes)."""
    fmu = _fmu(fmus, "MilliAmpere")
    system = tmp_path / "system"
    system.mkdir()
    (system / "MilliAmpere.fmu").symlink_to(fmu)
    xml = system / "OspSystemStructure.xml"
    xml.write_text(OSP_XML.format(dt=DT, fmu="MilliAmpere.fmu", lead=_initial_values(LEAD),
                                  follower=_initial_values(FOLLOWER)))

    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_osp_config_file(str(xml))
    assert execution.num_slaves() == 2
    lead = execution.slave_index_from_instance_name("lead")
    follower = execution.slave_index_from_instance_name("follower")
    assert {lead, follower} == {0, 1}
    refs = slave_references(execution, lead)
    observer = CosimObserver.create_last_value()
    assert execution.add_observer(observer)
    out_refs = [refs[n] for n in POSE_VEL]
    n = 300
    lead_rows, follower_rows = [], []
    for k in range(n):
        assert execution.step(), f"libcosim step {k} failed"
        lead_rows.append(observer.last_real_values(lead, out_refs))
        follower_rows.append(observer.last_real_values(follower, out_refs))
    lead_rows, follower_rows = np.array(lead_rows), np.array(follower_rows)
    assert execution.status().current_time == n * STEP_NS

    inputs = INPUTS["MilliAmpere"]
    lead_params = {k: v for k, v in LEAD.items() if k not in inputs}
    lead_cmd = [LEAD.get(name, 0.0) for name in inputs]
    lead_ref = run_fmpy(fmu, tmp_path / "lead", lead_params, inputs, POSE_VEL, [lead_cmd] * n,
                        steps=libcosim_step)
    assert np.array_equal(lead_rows, lead_ref), float(np.max(np.abs(lead_rows - lead_ref)))

    follower_params = {k: v for k, v in FOLLOWER.items() if k not in inputs}
    u_at_start = [LEAD["u0"], *lead_ref[:-1, 3]]
    follower_cmd = [[u, 0.0, 0.0, FOLLOWER["fy2"]] for u in u_at_start]
    follower_ref = run_fmpy(fmu, tmp_path / "follower", follower_params, inputs, POSE_VEL, follower_cmd,
                            steps=libcosim_step)
    worst = float(np.max(np.abs(follower_rows - follower_ref)))
    assert worst == 0.0, f"follower differs from the fmpy run fed with the lead's u by {worst:.3e}"
    # The connection carried something: without it the follower ends elsewhere
    unconnected = run_fmpy(fmu, tmp_path / "alone", follower_params, inputs, POSE_VEL,
                           [[0.0, 0.0, 0.0, FOLLOWER["fy2"]]] * n, steps=libcosim_step)
    assert float(np.max(np.abs(unconnected[-1, :2] - follower_rows[-1, :2]))) > 1e-3
