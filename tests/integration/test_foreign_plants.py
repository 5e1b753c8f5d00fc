"""The third-party-shaped test plants (tests/plants/pythonfmu_plants.py) against Berth's MilliAmpere.fmu."""
from __future__ import annotations

import math

import fmpy
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from fmus.build import build_fmus, validate
from fmus.milliampere import MilliAmpereModel
from fmus.params import load_vessel
from test_fmus import MA_INPUTS, POSE_VEL, ma_command
from tests.plants.pythonfmu_plants import DEG, KNOT, PLANT_KINDS, START_POSE_NOINIT, UNIT_DEFINITIONS, build_plant

pytestmark = pytest.mark.integration

DT = 0.1
STEPS = 3000
ETA_OUT = ("pos.north", "pos.east", "pos.heading", "vel.surge", "vel.sway", "vel.yawRate")
ETA_TO_SI = np.array([1.0, 1.0, DEG, KNOT, KNOT, DEG])
"""Factor of each ``ETA_OUT`` to Berth's x, y, psi, u, v, r."""


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, object]:
    """kind -> FMU path for every test plant, plus ``"berth"`` -> Berth's MilliAmpere.fmu, built once."""
    dest = tmp_path_factory.mktemp("foreign_plants")
    paths = {kind: build_plant(kind, dest / "plants") for kind in PLANT_KINDS}
    paths["berth"] = build_fmus(dest / "berth", ["MilliAmpere"])["MilliAmpere"]
    return paths


def gentle_command(k: int) -> list[float]:
    """A varying milliAmpere command whose thruster forces stay below f_max = 500 N (no saturation)."""
    t = k * DT
    return [150.0 * math.sin(0.02 * t) + 120.0, 90.0 * math.cos(0.013 * t), 140.0 * math.cos(0.01 * t),
            -80.0 * math.sin(0.017 * t) + (40.0 if k % 500 < 250 else 0.0)]


def body_tau_kn(p, f) -> list[float]:
    """tau = B f (3.2.10) of an unsaturated command, in kN, kN, kN m."""
    x1, x2 = (float(x) for x in p.thruster_x)
    fx1, fy1, fx2, fy2 = f
    return [(fx1 + fx2) / 1000.0, (fy1 + fy2) / 1000.0, (x1 * fy1 + x2 * fy2) / 1000.0]


def test_unknown_kind_is_refused(tmp_path):
    with pytest.raises(ValueError, match="tau_body_eta"):
        build_plant("tau_body", tmp_path)


@pytest.mark.parametrize("kind", list(PLANT_KINDS))
def test_builds_validates_and_declares_its_units(fmus, kind):
    spec = PLANT_KINDS[kind]
    assert fmus[kind].name == f"{spec.model}.fmu"
    assert validate(fmus[kind]) == []
    md = fmpy.read_model_description(fmus[kind])
    assert md.modelName == spec.model and md.fmiVersion == f"{spec.fmi}.0"
    by_causality = {c: {v.name: v.unit for v in md.modelVariables if v.causality == c}
                    for c in ("input", "output", "parameter")}
    assert by_causality == {"input": spec.inputs, "output": spec.outputs,
                            "parameter": {n: u for n, (u, _) in spec.parameters.items()}}
    declared = {}
    for unit in md.unitDefinitions:
        bu = unit.baseUnit
        exponents = {k: int(getattr(bu, k)) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
                     if int(getattr(bu, k))}
        declared[unit.name] = (exponents, float(bu.factor))
        assert float(bu.offset) == 0.0
    used = {v.unit for v in md.modelVariables}
    assert declared == {u: UNIT_DEFINITIONS[u] for u in used}


def test_guids_differ(fmus):
    tokens = {str(fmpy.read_model_description(path).guid or fmpy.read_model_description(path).instantiationToken)
              for path in fmus.values()}
    assert len(tokens) == len(fmus)


def test_fmi3_thrusters_reproduces_berth(fmus, open_plant):
    init = dict(x0=5.0, y0=-3.0, psi0=0.4, u0=0.8, v0=-0.1, r0=0.02)
    berth = open_plant(fmus["berth"], current_speed=0.3, current_direction=2.0, **init)
    foreign = open_plant(fmus["fmi3_thrusters"], **{"Current.speed": 0.3, "Current.direction": 2.0},
                         **{f"Init.{n}": v for n, v in zip(POSE_VEL, init.values())})
    inputs = list(PLANT_KINDS["fmi3_thrusters"].inputs)
    outputs = list(PLANT_KINDS["fmi3_thrusters"].outputs)
    worst = 0.0
    for k in range(STEPS):
        cmd = ma_command(k)  # beyond saturation too: the same thruster model
        berth.step(dict(zip(MA_INPUTS, cmd)))
        foreign.step(dict(zip(inputs, cmd)))
        worst = max(worst, float(np.max(np.abs(foreign.get(outputs) - berth.get(POSE_VEL)))))
    assert worst <= 1e-9


@pytest.mark.parametrize("kind", ["tau_body_eta", "tau_body_eta_noinit"])
def test_tau_body_reproduces_berth(fmus, open_plant, kind):
    p = load_vessel("milliampere")
    if kind == "tau_body_eta":
        north, east, heading_deg = 12.0, -4.0, 30.0
        pose = {"init.north": north, "init.east": east, "init.heading": heading_deg}
        psi0 = heading_deg * DEG
    else:
        north, east, psi0 = START_POSE_NOINIT
        pose = {}
    current = {"env.current.speed": 0.5, "env.current.dir": 135.0}
    berth = open_plant(fmus["berth"], x0=north, y0=east, psi0=psi0, current_speed=0.5 * KNOT,
                       current_direction=135.0 * DEG)
    foreign = open_plant(fmus[kind], **pose, **current)
    assert np.allclose(foreign.get(ETA_OUT) * ETA_TO_SI, [north, east, psi0, 0.0, 0.0, 0.0], rtol=0, atol=1e-12)
    inputs = list(PLANT_KINDS[kind].inputs)
    worst = 0.0
    for k in range(STEPS):
        cmd = gentle_command(k)
        berth.step(dict(zip(MA_INPUTS, cmd)))
        foreign.step(dict(zip(inputs, body_tau_kn(p, cmd))))
        worst = max(worst, float(np.max(np.abs(foreign.get(ETA_OUT) * ETA_TO_SI - berth.get(POSE_VEL)))))
    assert worst <= 1e-9
    x, y = berth.get(["x", "y"])
    assert math.hypot(x - north, y - east) > 30.0


def test_tau_ned_matches_direct_integration(fmus, open_plant):
    p = load_vessel("milliampere")
    model = MilliAmpereModel(p, 0.5 * KNOT, 135.0 * DEG)
    plant = open_plant(fmus["tau_ned_eta"], **{"init.north": 12.0, "init.east": -4.0, "init.heading": 30.0,
                                               "env.current.speed": 0.5, "env.current.dir": 135.0})
    state = np.array([12.0, -4.0, 30.0 * DEG, 0.0, 0.0, 0.0])
    worst = 0.0
    for k in range(STEPS):
        tau_kn = [0.2 * math.cos(0.01 * k * DT), 0.15 * math.sin(0.013 * k * DT), 0.05 * math.sin(0.02 * k * DT)]
        plant.step(dict(zip(PLANT_KINDS["tau_ned_eta"].inputs, tau_kn)))
        state = model.advance_tau_ned(state, [1000.0 * f for f in tau_kn], DT, 0.01)
        worst = max(worst, float(np.max(np.abs(plant.get(ETA_OUT) * ETA_TO_SI - state))))
    assert worst <= 1e-9


def test_tau_ned_is_close_to_tau_body_when_turning_slowly(fmus, open_plant):
    """Fed R(psi) tau_body with the heading at the start of each step, the NED plant follows the body plant
    up to the heading change within a step (r <= 0.05 rad/s here, so <= 5e-3 rad per step)."""
    p = load_vessel("milliampere")
    start = {"init.north": 0.0, "init.east": 0.0, "init.heading": 10.0}
    body = open_plant(fmus["tau_body_eta"], **start)
    ned = open_plant(fmus["tau_ned_eta"], **start)
    steps = 300
    for k in range(steps):
        X, Y, N = body_tau_kn(p, [100.0, 0.5, 100.0, -0.5])
        psi = ned.get(["pos.heading"])[0] * DEG
        c, s = math.cos(psi), math.sin(psi)
        body.step(dict(zip(PLANT_KINDS["tau_body_eta"].inputs, (X, Y, N))))
        ned.step(dict(zip(PLANT_KINDS["tau_ned_eta"].inputs, (c * X - s * Y, s * X + c * Y, N))))
    a, b = body.get(ETA_OUT) * ETA_TO_SI, ned.get(ETA_OUT) * ETA_TO_SI
    travelled = math.hypot(a[0], a[1])
    assert travelled > 15.0
    assert abs(a[2] - 10.0 * DEG) > 0.1  # it did turn
    assert math.hypot(*(a[:2] - b[:2])) < 1e-3 * travelled
    assert abs(a[2] - b[2]) < 0.01


@pytest.mark.parametrize("kind, port", [("fmi3_thrusters", "Thruster2.Fy"), ("tau_body_eta", "hull.moment.yaw"),
                                        ("tau_ned_eta", "force.east")])
def test_non_finite_input_fails_the_step(fmus, open_plant, kind, port):
    spec = PLANT_KINDS[kind]
    plant = open_plant(fmus[kind])
    plant.step(dict.fromkeys(spec.inputs, 0.1))
    before = plant.get(list(spec.outputs))
    with pytest.raises(FMICallException, match="DoStep"):
        plant.step({port: math.nan})
    assert np.array_equal(plant.get(list(spec.outputs)), before)
