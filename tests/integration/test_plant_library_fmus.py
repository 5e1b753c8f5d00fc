"""The plant-library FMUs (``Environment``, ``MilliAmpereThrusters``, ``NorthernClipperThrusters``) through fmpy's
low-level FMI 2.0 API: the variable contract, the model structure, validation and their dynamics."""
from __future__ import annotations

import json
import math
import random

import fmpy
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from fmus.build import DEFAULT_NAMES, build_fmus, validate
from fmus.environment import CurrentProfile, WindModel
from fmus.params import load_vessel

from _fmu_driver import Plant

pytestmark = pytest.mark.integration

NAMES = ("Environment", "MilliAmpereThrusters", "NorthernClipperThrusters")
MA_CMD = ("fx1_cmd", "fy1_cmd", "fx2_cmd", "fy2_cmd")
MA_OUT = ("fx1", "fy1", "fx2", "fy2")
NC_CMD = ("f1_cmd", "f2_cmd", "f3_cmd", "alpha1_cmd", "alpha2_cmd")
NC_OUT = ("f1", "f2", "f3", "alpha1", "alpha2")
ENV_OUT = ("current_speed", "current_direction", "X_wind", "Y_wind", "N_wind")

# The contract: (name, causality, unit, start) in value-reference order (start None: an output, no start value).
CONTRACT = {
    "Environment": [
        ("psi", "input", "rad", 0.0), ("u", "input", "m/s", 0.0), ("v", "input", "m/s", 0.0),
        ("current_speed", "output", "m/s", None), ("current_direction", "output", "rad", None),
        ("X_wind", "output", "N", None), ("Y_wind", "output", "N", None), ("N_wind", "output", "N.m", None),
        ("current_speed_base", "parameter", "m/s", 0.0), ("current_direction_base", "parameter", "rad", 0.0),
        ("current_step_time", "parameter", "s", 1e9), ("current_step_speed", "parameter", "m/s", 0.0),
        ("current_step_direction", "parameter", "rad", 0.0),
        ("current_variation_amplitude", "parameter", "m/s", 0.0),
        ("current_variation_period", "parameter", "s", 600.0),
        ("current_direction_variation", "parameter", "rad", 0.0),
        ("wind_speed", "parameter", "m/s", 0.0), ("wind_direction", "parameter", "rad", 0.0),
        ("rho_air", "parameter", "kg/m3", 1.226), ("A_Fw", "parameter", "m2", 0.0),
        ("A_Lw", "parameter", "m2", 0.0), ("L_oa", "parameter", "m", 0.0),
        ("c_x", "parameter", "1", 0.7), ("c_y", "parameter", "1", 0.8), ("c_n", "parameter", "1", 0.1),
    ],
    "MilliAmpereThrusters": [
        *((n, "input", "N", 0.0) for n in MA_CMD), ("health1", "input", "1", 1.0), ("health2", "input", "1", 1.0),
        *((n, "output", "N", None) for n in MA_OUT),
        ("T_thrust", "parameter", "s", 0.0), ("f_max", "parameter", "N", 500.0),
        ("f_rate_max", "parameter", "N/s", 1e12),
    ],
    "NorthernClipperThrusters": [
        ("f1_cmd", "input", "N", 0.0), ("f2_cmd", "input", "N", 0.0), ("f3_cmd", "input", "N", 0.0),
        ("alpha1_cmd", "input", "rad", 0.0), ("alpha2_cmd", "input", "rad", 0.0),
        *((f"health{j}", "input", "1", 1.0) for j in (1, 2, 3)),
        ("f1", "output", "N", None), ("f2", "output", "N", None), ("f3", "output", "N", None),
        ("alpha1", "output", "rad", None), ("alpha2", "output", "rad", None),
        ("T_thrust", "parameter", "s", 0.0), ("f_rate_max", "parameter", "N/s", 1e12),
        ("f1_min", "parameter", "N", 0.0), ("f1_max", "parameter", "N", 2e5),
        ("f2_min", "parameter", "N", 0.0), ("f2_max", "parameter", "N", 2e5),
        ("f3_min", "parameter", "N", -1e5), ("f3_max", "parameter", "N", 1e5),
        ("alpha_rate_max", "parameter", "rad/s", 1e12),
    ],
}

OUTPUT_DEPENDENCIES = {
    "Environment": {"current_speed": set(), "current_direction": set(), "X_wind": {"psi", "u", "v"},
                    "Y_wind": {"psi", "u", "v"}, "N_wind": {"psi", "u", "v"}},
    "MilliAmpereThrusters": {"fx1": {"fx1_cmd", "fy1_cmd", "health1"}, "fy1": {"fx1_cmd", "fy1_cmd", "health1"},
                             "fx2": {"fx2_cmd", "fy2_cmd", "health2"}, "fy2": {"fx2_cmd", "fy2_cmd", "health2"}},
    "NorthernClipperThrusters": {"f1": {"f1_cmd", "health1"}, "f2": {"f2_cmd", "health2"},
                                 "f3": {"f3_cmd", "health3"}, "alpha1": {"alpha1_cmd", "health1"},
                                 "alpha2": {"alpha2_cmd", "health2"}},
}


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """name -> path of the three FMUs, built once for this module."""
    return build_fmus(tmp_path_factory.mktemp("plant_library"), NAMES)


@pytest.fixture
def opened(open_plant):
    """``opened(path, **parameters_and_initial_inputs)``: a started ``Plant``, closed after the test (the
    integration suite's ``open_plant``)."""
    return open_plant


def test_built_by_default_and_valid(fmus):
    assert set(NAMES) <= set(DEFAULT_NAMES)
    for name in NAMES:
        assert validate(fmus[name]) == [], name


@pytest.mark.parametrize("name", NAMES)
def test_variable_contract(fmus, name):
    md = fmpy.read_model_description(fmus[name])
    assert md.modelName == name == md.coSimulation.modelIdentifier
    got = [(v.name, v.causality, v.unit, None if v.start is None else float(v.start)) for v in md.modelVariables]
    assert got == CONTRACT[name]
    assert [v.valueReference for v in md.modelVariables] == list(range(len(got)))
    assert all(v.variability == ("fixed" if v.causality == "parameter" else "continuous") for v in md.modelVariables)
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    units = {u.name: u for u in md.unitDefinitions}
    assert set(units) == {unit for _, _, unit, _ in got}
    assert all(float(u.baseUnit.factor) == 1.0 for u in units.values())
    assert all(int(getattr(units["1"].baseUnit, k)) == 0 for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"))
    ex = md.defaultExperiment
    assert (float(ex.startTime), float(ex.stopTime), float(ex.stepSize)) == (0.0, 600.0, 0.1)


@pytest.mark.parametrize("name", NAMES)
def test_dependencies_in_the_model_structure(fmus, name):
    md = fmpy.read_model_description(fmus[name])
    outputs = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}
    assert outputs == OUTPUT_DEPENDENCIES[name]
    initial = {u.variable.name: {d.name for d in u.dependencies} for u in md.initialUnknowns}
    assert set(initial) == set(outputs)
    causality = {v.name: v.causality for v in md.modelVariables}
    for out, deps in initial.items():
        # At initialization an output depends on the same inputs and on parameters only.
        assert {d for d in deps if causality[d] == "input"} <= OUTPUT_DEPENDENCIES[name][out]
        assert all(causality[d] in ("input", "parameter") for d in deps)
    if name == "Environment":
        assert initial["current_speed"] == {n for n, c, _, _ in CONTRACT[name] if n.startswith("current_")
                                            and c == "parameter"}
        assert {"psi", "u", "v", "wind_speed", "wind_direction", "A_Fw", "c_n"} <= initial["X_wind"]
    # The raw XML: 1-based indices, "" for no dependency.
    import xml.etree.ElementTree as ET
    import zipfile

    with zipfile.ZipFile(fmus[name]) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    raw = {int(u.get("index")): u.get("dependencies") for u in root.find("ModelStructure/Outputs")}
    if name == "Environment":
        assert raw == {4: "", 5: "", 6: "1 2 3", 7: "1 2 3", 8: "1 2 3"}
    if name == "MilliAmpereThrusters":
        assert raw == {7: "1 2 5", 8: "1 2 5", 9: "3 4 6", 10: "3 4 6"}


# --- thrusters ----------------------------------------------------------------------------------------------------

def test_lag_reaches_63_percent_after_one_time_constant(fmus, opened):
    ma = opened(fmus["MilliAmpereThrusters"], T_thrust=2.0)
    nc = opened(fmus["NorthernClipperThrusters"], T_thrust=2.0)
    assert ma.get(MA_OUT).tolist() == [0.0] * 4
    for _ in range(20):
        ma.step({"fx1_cmd": 300.0, "fy1_cmd": -200.0, "fx2_cmd": -100.0})
        nc.step({"f1_cmd": 1e5, "f3_cmd": -5e4, "alpha1_cmd": 1.0})
    k = 1.0 - math.exp(-1.0)
    assert ma.get(MA_OUT) == pytest.approx([300.0 * k, -200.0 * k, -100.0 * k, 0.0], rel=1e-12)
    assert nc.get(NC_OUT) == pytest.approx([1e5 * k, 0.0, -5e4 * k, 1.0, 0.0], rel=1e-12)  # angles pass through


def test_rate_limit(fmus, opened):
    ma = opened(fmus["MilliAmpereThrusters"], f_rate_max=100.0)
    nc = opened(fmus["NorthernClipperThrusters"], f_rate_max=2e4, alpha_rate_max=0.1)
    for k in range(1, 31):
        ma.step({"fx1_cmd": 240.0, "fy1_cmd": 320.0, "fx2_cmd": -150.0})
        nc.step({"f1_cmd": 5e4, "f3_cmd": -1e4, "alpha2_cmd": -0.2})
        fx1, fy1, fx2, fy2 = ma.get(MA_OUT)
        assert math.hypot(fx1, fy1) == pytest.approx(min(10.0 * k, 400.0))  # 100 N/s along the change
        assert fx2 == pytest.approx(max(-10.0 * k, -150.0))
        f1, f2, f3, a1, a2 = nc.get(NC_OUT)
        assert f1 == pytest.approx(min(2e3 * k, 5e4)) and f3 == pytest.approx(max(-2e3 * k, -1e4))
        assert a2 == pytest.approx(max(-0.01 * k, -0.2))


def test_magnitude_limits_default_to_the_vessels(fmus, opened):
    ma = opened(fmus["MilliAmpereThrusters"])
    ma.step({"fx1_cmd": 400.0, "fy1_cmd": 400.0, "fx2_cmd": -800.0})
    fx1, fy1, fx2, fy2 = ma.get(MA_OUT)
    f_max = load_vessel("milliampere").f_max
    assert math.hypot(fx1, fy1) == pytest.approx(f_max) and fx1 == pytest.approx(fy1)
    assert (fx2, fy2) == (-f_max, 0.0)
    nc = opened(fmus["NorthernClipperThrusters"])
    nc.step({"f1_cmd": 3e5, "f2_cmd": -1.0, "f3_cmd": -2e5})
    assert nc.get(("f1", "f2", "f3")).tolist() == [2e5, 0.0, -1e5]


def test_health_zero_gives_zero_thrust_and_a_failed_azimuth_holds_its_angle(fmus, opened):
    ma = opened(fmus["MilliAmpereThrusters"])
    ma.step({"fx1_cmd": 300.0, "fy1_cmd": 100.0, "fx2_cmd": 200.0, "fy2_cmd": -50.0, "health1": 0.0})
    assert ma.get(MA_OUT).tolist() == [0.0, 0.0, 200.0, -50.0]
    ma.step({"health1": 0.5, "health2": 2.0})  # clipped to 1
    assert ma.get(MA_OUT).tolist() == [150.0, 50.0, 200.0, -50.0]

    nc = opened(fmus["NorthernClipperThrusters"])
    nc.step({"f1_cmd": 1e5, "f2_cmd": 1e5, "f3_cmd": 5e4, "alpha1_cmd": 0.5, "alpha2_cmd": -0.5})
    nc.step({"health1": 0.0, "health3": 0.0, "alpha1_cmd": 2.0, "alpha2_cmd": -1.0})
    assert nc.get(NC_OUT).tolist() == [0.0, 1e5, 0.0, 0.5, -1.0]
    nc.step({"health1": 1.0})
    assert nc.get(NC_OUT).tolist() == [1e5, 1e5, 0.0, 2.0, -1.0]
    # Failed at initialization: zero thrust at t = 0.
    failed = opened(fmus["NorthernClipperThrusters"], f1_cmd=1e5, health1=0.0)
    assert failed.get(("f1",)).tolist() == [0.0]


def _bits(a) -> np.ndarray:
    return np.asarray(a, dtype=np.float64).view(np.uint64)


def test_pass_through_is_bit_identical(fmus, opened):
    rng = random.Random(3)
    ma = opened(fmus["MilliAmpereThrusters"], f_max=1e9)
    nc = opened(fmus["NorthernClipperThrusters"], **{f"f{j}_{b}": s * 1e9 for j in (1, 2, 3)
                                                     for b, s in (("min", -1), ("max", 1))})
    specials = [-0.0, 0.1 + 0.2, 5e-324, -1e-310, 123456.789e3, 1.0 / 3.0]
    for k in range(100):
        cmd = [rng.uniform(-2e5, 2e5) for _ in range(4)] if k % 10 else specials[:4]
        ma.step(dict(zip(MA_CMD, cmd)))
        assert np.array_equal(_bits(ma.get(MA_OUT)), _bits(cmd))
        ncmd = [rng.uniform(-3e5, 3e5) for _ in range(3)] + [rng.uniform(-4.5, 4.5) for _ in range(2)]
        if k % 10 == 0:
            ncmd = specials[1:6]
        nc.step(dict(zip(NC_CMD, ncmd)))
        assert np.array_equal(_bits(nc.get(NC_OUT)), _bits(ncmd))
    # And at t = 0, from the initial inputs.
    first = opened(fmus["MilliAmpereThrusters"], f_max=1e9, **dict(zip(MA_CMD, specials[2:6])))
    assert np.array_equal(_bits(first.get(MA_OUT)), _bits(specials[2:6]))


def test_thruster_state_round_trip(fmus, opened):
    ma = opened(fmus["MilliAmpereThrusters"], T_thrust=1.5, f_rate_max=300.0)
    cmd = lambda k: {"fx1_cmd": 400.0 * math.sin(0.3 * k), "fy1_cmd": 100.0, "fx2_cmd": -300.0 * (k % 7 < 3)}
    for k in range(15):
        ma.step(cmd(k))
    saved, t_saved = ma.fmu.getFMUstate(), ma.t
    blob = bytes(ma.fmu.serializeFMUstate(saved))

    def run(p):
        rows = []
        for k in range(15, 40):
            p.step(cmd(k))
            rows.append(p.get(MA_OUT))
        return np.array(rows)

    first = run(ma)
    ma.fmu.setFMUstate(saved)
    ma.t = t_saved
    assert np.array_equal(run(ma), first)
    other = opened(fmus["MilliAmpereThrusters"])  # default parameters: all come from the state
    other.fmu.setFMUstate(other.fmu.deSerializeFMUstate(blob))
    other.t = t_saved
    assert np.array_equal(run(other), first)
    state = json.loads(blob[blob.index(b"{"):blob.rindex(b"}") + 1])
    assert state["time"] == pytest.approx(1.5) and len(state["internal"]["s"]) == 2
    ma.fmu.freeFMUstate(saved)


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_input_fails_the_step(fmus, opened, bad):
    ma = opened(fmus["MilliAmpereThrusters"], T_thrust=1.0)
    ma.step({"fx1_cmd": 100.0})
    before = ma.get(MA_OUT)
    with pytest.raises(FMICallException, match="fmi2DoStep"):
        ma.step({"health2": bad})
    assert np.array_equal(ma.get(MA_OUT), before)
    env = opened(fmus["Environment"], wind_speed=5.0, A_Fw=1.0)
    before = env.get(ENV_OUT)
    with pytest.raises(FMICallException, match="fmi2DoStep"):
        env.step({"u": bad})
    after = env.get(ENV_OUT)
    assert np.all(np.isfinite(after)) and np.array_equal(after, before)
    env.step({"u": 0.0})  # the instance stays usable


@pytest.mark.parametrize("name, bad", [("MilliAmpereThrusters", {"T_thrust": -1.0}),
                                       ("NorthernClipperThrusters", {"f3_min": 2e5}),
                                       ("Environment", {"current_variation_period": 0.0}),
                                       ("Environment", {"A_Lw": -3.0})])
def test_bad_parameter_fails_initialization(fmus, tmp_path, name, bad):
    plant = Plant(fmus[name], tmp_path / "bad")
    try:
        with pytest.raises(FMICallException):
            plant.start(**bad)
    finally:
        plant.fmu.freeInstance()


# --- environment --------------------------------------------------------------------------------------------------

WIND = dict(wind_speed=8.0, wind_direction=-2.0, rho_air=1.2, A_Fw=3.0, A_Lw=9.0, L_oa=5.0, c_x=0.6, c_y=0.9,
            c_n=0.12)
CURRENT = dict(current_speed_base=0.3, current_direction_base=2.0, current_step_time=1.05, current_step_speed=0.6,
               current_step_direction=-1.0, current_variation_amplitude=0.05, current_variation_period=4.0,
               current_direction_variation=0.1)


def test_environment_defaults_are_calm(fmus, opened):
    env = opened(fmus["Environment"], psi=0.3, u=2.0, v=-0.5)
    assert env.get(ENV_OUT).tolist() == [0.0] * 5
    env.step({"u": 3.0})
    assert env.get(ENV_OUT).tolist() == [0.0] * 5


def test_environment_outputs_at_time_zero(fmus, opened):
    env = opened(fmus["Environment"], psi=0.4, u=1.5, v=-0.3, **WIND, **CURRENT)
    expected = CurrentProfile(**CURRENT).at(0.0) + WindModel(**WIND).loads(0.4, 1.5, -0.3)
    assert env.get(ENV_OUT).tolist() == pytest.approx(list(expected), rel=1e-15)
    assert env.get(["current_speed", "current_direction"]).tolist() == [0.3, 2.0]
    # Initialization mode: the outputs follow the inputs and parameters set there.
    late = opened(fmus["Environment"], start=False)
    late.fmu.setupExperiment(startTime=0.0)
    late.fmu.enterInitializationMode()
    late.set(**WIND)
    late.set(psi=0.4, u=1.5, v=-0.3)
    assert late.get(ENV_OUT)[2:].tolist() == pytest.approx(list(expected[2:]), rel=1e-15)
    late.set(u=0.0)
    assert late.get(["X_wind"])[0] == pytest.approx(WindModel(**WIND).loads(0.4, 0.0, -0.3)[0], rel=1e-15)
    late.fmu.exitInitializationMode()


def test_environment_current_step_and_wind_from_the_inputs_present(fmus, opened):
    env = opened(fmus["Environment"], **WIND, **CURRENT)
    profile, wind = CurrentProfile(**CURRENT), WindModel(**WIND)
    rng = random.Random(5)
    for k in range(30):
        psi, u, v = rng.uniform(-4, 4), rng.uniform(-2, 3), rng.uniform(-1, 1)
        t = env.t
        env.step({"psi": psi, "u": u, "v": v})  # doStep(t, h): outputs for t + h from the inputs present
        speed, direction = profile.at(t + 0.1)
        assert env.get(ENV_OUT).tolist() == pytest.approx([speed, direction, *wind.loads(psi, u, v)], rel=1e-14)
        if t + 0.1 < 1.05:
            assert speed == pytest.approx(0.3 + 0.05 * math.sin(2 * math.pi * (t + 0.1) / 4.0))
        else:
            assert speed == pytest.approx(0.6 + 0.05 * math.sin(2 * math.pi * (t + 0.1) / 4.0))
            assert direction == pytest.approx(-1.0 + 0.1 * math.sin(2 * math.pi * (t + 0.1) / 4.0))


def test_environment_step_without_variation_gives_the_parameters_exactly(fmus, opened):
    env = opened(fmus["Environment"], current_speed_base=0.25, current_direction_base=1.2,
                 current_step_time=0.55, current_step_speed=0.5, current_step_direction=-0.7)
    seen = []
    for _ in range(10):
        env.step({})
        seen.append(tuple(env.get(["current_speed", "current_direction"]).tolist()))
    assert seen == [(0.25, 1.2)] * 5 + [(0.5, -0.7)] * 5


def test_environment_head_wind_on_a_moving_craft(fmus, opened):
    # Heading east into an east wind (from the east, towards the west: wind_direction = -pi/2) at 2 m/s.
    env = opened(fmus["Environment"], wind_speed=10.0, wind_direction=-math.pi / 2, A_Fw=2.0, A_Lw=10.0, L_oa=5.0,
                 psi=math.pi / 2, u=2.0)
    X, Y, N = env.get(("X_wind", "Y_wind", "N_wind"))
    assert X == pytest.approx(-0.5 * 1.226 * 12.0 ** 2 * 0.7 * 2.0) and abs(Y) < 1e-9 and abs(N) < 1e-9


def test_environment_state_round_trip(fmus, opened):
    env = opened(fmus["Environment"], **WIND, **CURRENT)
    for k in range(5):
        env.step({"psi": 0.1 * k, "u": 1.0})
    saved, t_saved = env.fmu.getFMUstate(), env.t
    blob = bytes(env.fmu.serializeFMUstate(saved))
    rows = []
    for k in range(5, 15):
        env.step({"psi": 0.1 * k, "u": 1.0})
        rows.append(env.get(ENV_OUT))
    other = opened(fmus["Environment"])
    other.fmu.setFMUstate(other.fmu.deSerializeFMUstate(blob))
    other.t = t_saved
    again = []
    for k in range(5, 15):
        other.step({"psi": 0.1 * k, "u": 1.0})
        again.append(other.get(ENV_OUT))
    assert np.array_equal(np.array(again), np.array(rows))
    env.fmu.freeFMUstate(saved)


def test_pass_through_thrusters_leave_the_hull_trajectory_bit_identical(fmus, opened, tmp_path_factory):
    """A milliAmpere hull fed through the thruster FMU (pass-through, stepped first) follows the hull fed directly
    bit for bit; in one process the FMUs share their flat modules (params) and stay independent."""
    hull = build_fmus(tmp_path_factory.mktemp("hull"), ["MilliAmpere"])["MilliAmpere"]
    pose = ("x", "y", "psi", "u", "v", "r")
    direct = opened(hull, u0=0.5)
    chained = opened(hull, u0=0.5)
    thrusters = opened(fmus["MilliAmpereThrusters"], f_max=1e9)
    for k in range(100):
        cmd = (300 * math.sin(0.1 * k), 50.0, 700.0 * (k % 20 < 10), -40 * math.cos(k))
        direct.step(dict(zip(MA_OUT, cmd)))
        thrusters.step(dict(zip(MA_CMD, cmd)))
        chained.step(dict(zip(MA_OUT, thrusters.get(MA_OUT))))
        assert np.array_equal(_bits(chained.get(pose)), _bits(direct.get(pose)))
    assert direct.get(["x"])[0] > 1.0
