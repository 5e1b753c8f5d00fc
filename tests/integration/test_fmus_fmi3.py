"""The FMI 3.0 builds of the plant FMUs (pythonfmu3) through fmpy's low-level API, side by side with FMI 2.0."""
from __future__ import annotations

import math

import fmpy
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from fmus.build import build_fmus, validate

from test_fmus import (
    DT, ENV_INPUTS, EXPECTED_UNITS, MA_INPUTS, NC_INPUTS, NC_OUTPUTS, POSE_VEL, UNITS, base_units, ma_command,
    ma_environment, nc_command, nc_environment,
)

pytestmark = pytest.mark.integration

VESSELS = {
    "MilliAmpere": (MA_INPUTS, POSE_VEL, ma_command),
    "NorthernClipper": (NC_INPUTS, NC_OUTPUTS, nc_command),
}
ENVIRONMENT = {"MilliAmpere": ma_environment, "NorthernClipper": nc_environment}


@pytest.fixture(scope="module")
def fmi3_fmus(built_fmus) -> dict[str, dict[int, object]]:
    """Model name -> {2: FMI 2.0 path, 3: FMI 3.0 path}, in the session's FMU folder."""
    fmi3 = build_fmus(built_fmus["MilliAmpere"].parent, ["MilliAmpere3", "NorthernClipper3"])
    return {name: {2: built_fmus[name], 3: fmi3[f"{name}3"]} for name in VESSELS}


@pytest.mark.parametrize("name", list(VESSELS))
def test_fmpy_validate_reports_no_problems(fmi3_fmus, name):
    assert fmi3_fmus[name][3].parent.name == "fmi3" and fmi3_fmus[name][3].name == f"{name}.fmu"
    assert validate(fmi3_fmus[name][3]) == []


@pytest.mark.parametrize("name", list(VESSELS))
def test_same_interface_as_fmi2(fmi3_fmus, name):
    md2, md3 = (fmpy.read_model_description(fmi3_fmus[name][v]) for v in (2, 3))
    assert md3.fmiVersion == "3.0" and md3.modelName == md2.modelName == name
    assert md3.coSimulation.modelIdentifier == name
    assert md3.coSimulation.canGetAndSetFMUstate and md3.coSimulation.canSerializeFMUstate

    def table(md):
        return {v.name: (v.causality, v.variability, v.unit, v.valueReference, v.description)
                for v in md.modelVariables if v.causality != "independent"}

    assert table(md3) == table(md2)
    assert {v.name: v.unit for v in md3.modelVariables if v.causality != "independent"} == UNITS[name]
    (time,) = [v for v in md3.modelVariables if v.causality == "independent"]
    assert (time.name, time.unit) == ("time", "s")
    assert {u.name: base_units(u) for u in md3.unitDefinitions} == {
        u: EXPECTED_UNITS[u] for u in set(UNITS[name].values()) | {"s"}}
    ex = md3.defaultExperiment
    assert (float(ex.startTime), float(ex.stopTime), float(ex.stepSize)) == (0.0, 600.0, 0.1)


@pytest.mark.parametrize("environment", [False, True], ids=["constant_current", "environment_inputs"])
@pytest.mark.parametrize("name", list(VESSELS))
def test_fmi2_and_fmi3_step_to_the_same_trajectory(fmi3_fmus, open_plant, name, environment):
    """Also with a varying external force and a current changed mid-run (``environment_inputs``)."""
    inputs, outputs, command = VESSELS[name]
    init = dict(x0=5.0, y0=-3.0, psi0=0.4, u0=0.8, v0=-0.1, r0=0.02, current_speed=0.3, current_direction=2.0)
    fmi2, fmi3 = (open_plant(fmi3_fmus[name][v], **init) for v in (2, 3))
    assert fmi3.version == 3
    worst, first = 0.0, None
    for k in range(3000):
        cmd = dict(zip(inputs, command(k)))
        if environment:
            cmd.update(ENVIRONMENT[name](k))
        fmi2.step(cmd)
        fmi3.step(cmd)
        a, b = fmi2.get(outputs), fmi3.get(outputs)
        worst = max(worst, float(np.max(np.abs(a - b))))
        first = a if first is None else first
    assert worst == 0.0  # the same Python code on the same floats: bit-identical, not merely within 1e-9
    assert np.hypot(*(a[:2] - first[:2])) > 20.0
    assert fmi3.get(["time"])[0] == pytest.approx(300.0)


@pytest.mark.parametrize("name", list(VESSELS))
def test_fmu_state_round_trip(fmi3_fmus, open_plant, name):
    inputs, outputs, command = VESSELS[name]
    plant = open_plant(fmi3_fmus[name][3], u0=0.5)
    for k in range(65):
        plant.step(dict(zip(inputs, command(k))))
    saved, t_saved = plant.fmu.getFMUState(), plant.t
    serialized = plant.fmu.serializeFMUState(saved)

    def continuation(p):
        rows = []
        for k in range(65, 105):
            p.step(dict(zip(inputs, command(k))))
            rows.append(p.get(outputs))
        return np.array(rows)

    first = continuation(plant)
    plant.fmu.setFMUState(saved)
    plant.t = t_saved
    assert np.array_equal(continuation(plant), first)

    other = open_plant(fmi3_fmus[name][3])
    other.fmu.setFMUState(other.fmu.deserializeFMUState(serialized))
    other.t = t_saved
    assert np.array_equal(continuation(other), first)
    plant.fmu.freeFMUState(saved)


@pytest.mark.parametrize("bad", [math.nan, math.inf])
@pytest.mark.parametrize("name, port", [("MilliAmpere", "fx1"), ("NorthernClipper", "alpha2")])
def test_non_finite_command_fails_the_step(fmi3_fmus, open_plant, name, port, bad):
    inputs, outputs, _ = VESSELS[name]
    plant = open_plant(fmi3_fmus[name][3], u0=0.5)
    plant.step(dict.fromkeys(inputs, 1.0))
    before = plant.get(outputs)
    with pytest.raises(FMICallException, match="fmi3DoStep"):
        plant.step({port: bad})
    plant.t -= DT
    after = plant.get(outputs)
    assert np.all(np.isfinite(after)) and np.array_equal(after, before)
    # The refused step left the instance usable: a finite command steps on.
    plant.step({port: 1.0})
    assert np.all(np.isfinite(plant.get(outputs))) and not np.array_equal(plant.get(outputs), before)


def test_two_fmi3_instances_and_both_vessels_in_one_process(fmi3_fmus, open_plant):
    a = open_plant(fmi3_fmus["MilliAmpere"][3], u0=0.5)
    b = open_plant(fmi3_fmus["MilliAmpere"][3], u0=0.5)
    c = open_plant(fmi3_fmus["NorthernClipper"][3], u0=1.0)
    for k in range(50):
        a.step(dict(zip(MA_INPUTS, ma_command(k))))
        c.step(dict(zip(NC_INPUTS, nc_command(k))))
    b.step(dict(zip(MA_INPUTS, [0.0] * 4)))
    assert not np.array_equal(a.get(POSE_VEL), b.get(POSE_VEL))
    assert c.get(["u"])[0] != b.get(["u"])[0]


@pytest.mark.parametrize("name", list(VESSELS))
def test_outputs_depend_on_no_input(fmi3_fmus, name):
    """pythonfmu3 writes ``<Output valueReference=".."/>``; the adapter adds ``dependencies=""`` (an empty list,
    valid in the FMI 3.0 schema: depends on no input). The current and the external force are inputs."""
    import xml.etree.ElementTree as ET
    import zipfile

    with zipfile.ZipFile(fmi3_fmus[name][3]) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    outputs = root.findall("ModelStructure/Output")
    assert len(outputs) == len(VESSELS[name][1])
    assert all(o.get("dependencies") == "" for o in outputs)
    md = fmpy.read_model_description(fmi3_fmus[name][3])
    assert [u.dependencies for u in md.outputs] == [[]] * len(outputs)
    causality = {v.name: (v.causality, v.variability) for v in md.modelVariables}
    assert all(causality[n] == ("input", "continuous") for n in ENV_INPUTS)


def test_bad_current_between_steps_fails_the_step(fmi3_fmus, open_plant):
    plant = open_plant(fmi3_fmus["MilliAmpere"][3], u0=0.5, current_speed=0.2)
    plant.step(dict(zip(MA_INPUTS, ma_command(0))))
    before = plant.get(POSE_VEL)
    with pytest.raises(FMICallException, match="fmi3DoStep"):
        plant.step({"current_speed": -0.1})
    plant.t -= DT
    assert np.array_equal(plant.get(POSE_VEL), before)
    plant.step({"current_speed": 0.1, "X_ext": 50.0})
    assert np.all(np.isfinite(plant.get(POSE_VEL))) and not np.array_equal(plant.get(POSE_VEL), before)
