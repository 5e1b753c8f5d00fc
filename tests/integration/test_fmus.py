"""The plant FMUs through fmpy's low-level FMI 2.0 API, against direct integration of the same equations."""
from __future__ import annotations

import json
import math

import fmpy
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from fmus.build import DEFAULT_NAMES, FMU_NAMES, build_fmus, validate
from fmus.fmu_milliampere import ALT_NAMES
from fmus.milliampere import MilliAmpereModel
from fmus.northern_clipper import NorthernClipperModel
from fmus.params import load_vessel

from _fmu_driver import Plant

pytestmark = pytest.mark.integration

DT = 0.1
MA_INPUTS = ("fx1", "fy1", "fx2", "fy2")
NC_INPUTS = ("f1", "f2", "f3", "alpha1", "alpha2")
POSE_VEL = ("x", "y", "psi", "u", "v", "r")
NC_OUTPUTS = POSE_VEL + ("alpha1_actual", "alpha2_actual")
CURRENT_INPUTS = ("current_speed", "current_direction")
EXT_INPUTS = ("X_ext", "Y_ext", "N_ext")
ENV_INPUTS = CURRENT_INPUTS + EXT_INPUTS
"""Inputs of every vessel FMU besides its commands: the ocean current and the external body-frame force."""


def ma_command(k: int) -> list[float]:
    """A varying milliAmpere command sequence that also exceeds the 500 N per-thruster limit."""
    t = k * DT
    return [400.0 * math.sin(0.2 * t) + 300.0, 250.0 * math.cos(0.13 * t), 450.0 * math.cos(0.1 * t),
            -300.0 * math.sin(0.17 * t) + (200.0 if k % 50 < 25 else 0.0)]


def nc_command(k: int) -> list[float]:
    """A varying Northern Clipper command: forces beyond the limits, angle steps beyond the rate limit and
    commands off the legal arcs (wrapped and in the illegal sector)."""
    t = k * DT
    alpha1 = [0.3, 3.0, -1.5, 4.4, -2.9][(k // 60) % 5]
    alpha2 = [-0.3, -3.0, 1.5, -4.4, 2.9][(k // 70) % 5]
    return [1.5e5 + 1e5 * math.sin(0.05 * t), 2.5e5 * abs(math.cos(0.07 * t)), 1.2e5 * math.sin(0.1 * t),
            alpha1, alpha2]


def ma_environment(k: int) -> dict[str, float]:
    """A varying environment for the milliAmpere: an external force and moment (zero at times, and -0.0) and a
    current that changes every 100 steps."""
    t = k * DT
    gust = 0.0 if k % 70 < 20 else 1.0
    return {"X_ext": gust * 80.0 * math.sin(0.3 * t), "Y_ext": -0.0 if k % 90 < 30 else 60.0 * math.cos(0.2 * t),
            "N_ext": gust * 40.0 * math.cos(0.25 * t),
            "current_speed": [0.0, 0.3, 0.5, 0.3][(k // 100) % 4], "current_direction": [0.0, 2.0, -1.0][(k // 130) % 3]}


def nc_environment(k: int) -> dict[str, float]:
    """The Northern Clipper's environment, scaled to its size."""
    env = ma_environment(k)
    return {**{n: env[n] * 500.0 for n in ("X_ext", "Y_ext")}, "N_ext": env["N_ext"] * 3e4,
            **{n: env[n] for n in CURRENT_INPUTS}}


def test_build_is_idempotent_and_skips_up_to_date_fmus(built_fmus):
    dest = built_fmus["MilliAmpere"].parent
    before = {name: path.stat().st_mtime_ns for name, path in built_fmus.items()}
    again = build_fmus(dest, list(built_fmus))
    assert again == built_fmus
    assert {name: path.stat().st_mtime_ns for name, path in again.items()} == before
    with pytest.raises(ValueError, match="MilliAmpere"):
        build_fmus(dest, ["Milliampere"])
    assert set(DEFAULT_NAMES) <= set(FMU_NAMES)
    assert {"MilliAmpere", "NorthernClipper", "MilliAmpere3", "NorthernClipper3"} <= set(DEFAULT_NAMES)


@pytest.mark.parametrize("name", ["MilliAmpere", "NorthernClipper", "MilliAmpereAlt"])
def test_fmpy_validate_reports_no_problems(built_fmus, name):
    assert validate(built_fmus[name]) == []


EXPECTED_UNITS = {
    "N": {"kg": 1, "m": 1, "s": -2}, "N.m": {"kg": 1, "m": 2, "s": -2}, "m": {"m": 1}, "rad": {"rad": 1},
    "m/s": {"m": 1, "s": -1},
    "rad/s": {"rad": 1, "s": -1}, "s": {"s": 1},
}
POSE_VEL_UNITS = dict(zip(POSE_VEL, ("m", "m", "rad", "m/s", "m/s", "rad/s")))
COMMON_UNITS = {"current_speed": "m/s", "current_direction": "rad", "h_int": "s", "X_ext": "N", "Y_ext": "N",
                "N_ext": "N.m"}
UNITS = {
    "MilliAmpere": {**dict.fromkeys(MA_INPUTS, "N"), **POSE_VEL_UNITS,
                    **{n + "0": u for n, u in POSE_VEL_UNITS.items()}, **COMMON_UNITS},
    "NorthernClipper": {**dict.fromkeys(("f1", "f2", "f3"), "N"), "alpha1": "rad", "alpha2": "rad",
                        **POSE_VEL_UNITS, "alpha1_actual": "rad", "alpha2_actual": "rad",
                        **{n + "0": u for n, u in POSE_VEL_UNITS.items()}, "alpha1_0": "rad", "alpha2_0": "rad",
                        **COMMON_UNITS},
}
UNITS["MilliAmpereAlt"] = {ALT_NAMES[n]: u for n, u in UNITS["MilliAmpere"].items()}


def base_units(unit) -> dict[str, int]:
    """The non-zero SI exponents of an fmpy ``Unit``'s ``BaseUnit``, asserting factor 1 and offset 0."""
    bu = unit.baseUnit
    assert float(bu.factor) == 1.0 and float(bu.offset) == 0.0
    return {k: int(getattr(bu, k)) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad") if int(getattr(bu, k))}


@pytest.mark.parametrize("name", ["MilliAmpere", "NorthernClipper", "MilliAmpereAlt"])
def test_units_and_default_experiment_are_declared(built_fmus, name):
    md = fmpy.read_model_description(built_fmus[name])
    declared = {u.name: base_units(u) for u in md.unitDefinitions}
    used = {v.name: v.unit for v in md.modelVariables}
    assert used == UNITS[name]
    assert declared == {u: EXPECTED_UNITS[u] for u in set(used.values())}
    assert all(v.declaredType is None for v in md.modelVariables)
    ex = md.defaultExperiment
    assert (float(ex.startTime), float(ex.stopTime), float(ex.stepSize)) == (0.0, 600.0, 0.1)


def test_unit_definitions_follow_the_fmi2_schema_order(built_fmus):
    import xml.etree.ElementTree as ET
    import zipfile

    with zipfile.ZipFile(built_fmus["MilliAmpere"]) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    order = ["CoSimulation", "UnitDefinitions", "TypeDefinitions", "LogCategories", "DefaultExperiment",
             "VendorAnnotations", "ModelVariables", "ModelStructure"]
    tags = [child.tag for child in root]
    assert "UnitDefinitions" in tags and "DefaultExperiment" in tags
    assert tags == sorted(tags, key=order.index)


def _variables(path):
    md = fmpy.read_model_description(path)
    by = {"input": set(), "output": set(), "parameter": set()}
    for v in md.modelVariables:
        by[v.causality].add(v.name)
    return by, md


def test_variable_names(built_fmus):
    ma, md = _variables(built_fmus["MilliAmpere"])
    assert md.modelName == "MilliAmpere"
    assert ma == {"input": set(MA_INPUTS) | set(ENV_INPUTS), "output": set(POSE_VEL),
                  "parameter": {n + "0" for n in POSE_VEL} | {"h_int"}}
    nc, md = _variables(built_fmus["NorthernClipper"])
    assert md.modelName == "NorthernClipper"
    assert nc == {"input": set(NC_INPUTS) | set(ENV_INPUTS), "output": set(NC_OUTPUTS),
                  "parameter": {n + "0" for n in POSE_VEL} | {"alpha1_0", "alpha2_0", "h_int"}}
    alt, md = _variables(built_fmus["MilliAmpereAlt"])
    assert md.modelName == "MilliAmpereAlt"
    assert alt == {k: {ALT_NAMES[n] for n in names} for k, names in ma.items()}
    assert not set().union(*alt.values()) & set().union(*ma.values())


def test_milliampere_matches_direct_integration(built_fmus, open_plant):
    p = load_vessel("milliampere")
    init = dict(x0=5.0, y0=-3.0, psi0=0.4, u0=0.8, v0=-0.1, r0=0.02)
    plant = open_plant(built_fmus["MilliAmpere"], current_speed=0.3, current_direction=2.0, **init)
    model = MilliAmpereModel(p, 0.3, 2.0)
    state = np.array(list(init.values()))
    worst = 0.0
    for k in range(300):
        cmd = ma_command(k)
        plant.step(dict(zip(MA_INPUTS, cmd)))
        state = model.advance(state, cmd, DT, 0.01)
        worst = max(worst, float(np.max(np.abs(plant.get(POSE_VEL) - state))))
    assert worst <= 1e-12
    assert np.hypot(state[0] - 5.0, state[1] + 3.0) > 10.0


def test_northern_clipper_matches_direct_integration(built_fmus, open_plant):
    p = load_vessel("northern_clipper")
    plant = open_plant(built_fmus["NorthernClipper"], u0=1.0, psi0=-0.5, alpha1_0=0.2, alpha2_0=-0.2, h_int=0.05)
    model = NorthernClipperModel(p)
    state = np.array([0.0, 0.0, -0.5, 1.0, 0.0, 0.0, 0.2, -0.2])
    worst = 0.0
    alphas = []
    for k in range(300):
        cmd = nc_command(k)
        plant.step(dict(zip(NC_INPUTS, cmd)))
        state = model.advance(state, cmd, DT, 0.05)
        out = plant.get(NC_OUTPUTS)
        worst = max(worst, float(np.max(np.abs(out - state) / np.maximum(1.0, np.abs(state)))))
        alphas.append(out[6:])
    assert worst <= 1e-12
    alphas = np.array(alphas)
    assert np.all(alphas >= p.alpha_min - 1e-12) and np.all(alphas <= p.alpha_max + 1e-12)
    rates = np.abs(np.diff(alphas, axis=0)) / DT
    assert rates.max() <= p.alpha_rate_max * (1 + 1e-9)
    assert rates.max() >= p.alpha_rate_max * 0.99


def test_initial_state_parameters_are_outputs_after_initialization(built_fmus, open_plant):
    init = dict(x0=12.0, y0=-7.5, psi0=1.2, u0=0.6, v0=-0.2, r0=0.03)
    plant = open_plant(built_fmus["MilliAmpere"], **init)
    assert plant.get(POSE_VEL).tolist() == list(init.values())
    plant = open_plant(built_fmus["NorthernClipper"], **init, alpha1_0=2.0, alpha2_0=-1.0)
    assert plant.get(NC_OUTPUTS).tolist() == list(init.values()) + [2.0, -1.0]
    plant = open_plant(built_fmus["MilliAmpereAlt"], **{ALT_NAMES[k]: v for k, v in init.items()})
    assert plant.get([ALT_NAMES[n] for n in POSE_VEL]).tolist() == list(init.values())


@pytest.mark.parametrize("name", ["MilliAmpere", "NorthernClipper"])
def test_fmu_state_round_trip(built_fmus, open_plant, name):
    inputs, outputs, command = ((MA_INPUTS, POSE_VEL, ma_command) if name == "MilliAmpere"
                                else (NC_INPUTS, NC_OUTPUTS, nc_command))
    plant = open_plant(built_fmus[name], u0=0.5)
    for k in range(65):
        plant.step(dict(zip(inputs, command(k))))
    saved, t_saved = plant.fmu.getFMUstate(), plant.t
    serialized = plant.fmu.serializeFMUstate(saved)

    def continuation(p):
        rows = []
        for k in range(65, 105):
            p.step(dict(zip(inputs, command(k))))
            rows.append(p.get(outputs))
        return np.array(rows)

    first = continuation(plant)
    plant.fmu.setFMUstate(saved)
    plant.t = t_saved
    assert np.array_equal(continuation(plant), first)

    # A fresh instance given the serialized state continues identically: no internal state is lost.
    other = open_plant(built_fmus[name])
    other.fmu.setFMUstate(other.fmu.deSerializeFMUstate(serialized))
    other.t = t_saved
    assert np.array_equal(continuation(other), first)
    plant.fmu.freeFMUstate(saved)

    if name == "NorthernClipper":
        # The save point is mid-slew (command step at k = 60), so the actual angles are part of the state.
        assert abs(first[0, 6] - command(65)[3]) > 1.0


def test_serialized_state_holds_time_and_integrator_state(built_fmus, open_plant):
    plant = open_plant(built_fmus["NorthernClipper"])
    for k in range(12):
        plant.step(dict(zip(NC_INPUTS, nc_command(k))))
    blob = bytes(plant.fmu.serializeFMUstate(plant.fmu.getFMUstate()))
    start = blob.index(b"{")
    state = json.loads(blob[start:blob.rindex(b"}") + 1])
    assert state["time"] == pytest.approx(1.2)
    assert state["state"] == plant.get(NC_OUTPUTS).tolist()


def test_current_makes_the_vessel_drift(built_fmus, open_plant):
    still = open_plant(built_fmus["MilliAmpere"])
    east = open_plant(built_fmus["MilliAmpere"], current_speed=0.5, current_direction=math.pi / 2)
    north = open_plant(built_fmus["MilliAmpere"], current_speed=0.5, current_direction=0.0)
    zero = dict(zip(MA_INPUTS, [0.0] * 4))
    for _ in range(1200):
        for plant in (still, east, north):
            plant.step(zero)
    assert np.array_equal(still.get(POSE_VEL), np.zeros(6))
    # After 120 s the unpowered hull moves with the water: NED velocity R(psi)[u, v] near the current's.
    for plant, current in ((east, (0.0, 0.5)), (north, (0.5, 0.0))):
        x, y, psi, u, v, r = plant.get(POSE_VEL)
        ned_velocity = (math.cos(psi) * u - math.sin(psi) * v, math.sin(psi) * u + math.cos(psi) * v)
        assert ned_velocity == pytest.approx(current, abs=0.06)
        assert np.dot((x, y), current) / 0.5 > 35.0
    assert north.get(["y", "psi"]).tolist() == [0.0, 0.0]  # no sway or yaw from a head-on current

    clipper = open_plant(built_fmus["NorthernClipper"], current_speed=0.4, current_direction=math.pi)
    for _ in range(600):
        clipper.step(dict(zip(NC_INPUTS, [0.0] * 5)), dt=1.0)
    x, y, psi, u, v, r, _, _ = clipper.get(NC_OUTPUTS)
    assert x < -150.0 and u == pytest.approx(-0.4, abs=0.01) and abs(y) < 1e-9


def test_alt_variant_gives_the_same_trajectory_under_its_names(built_fmus, open_plant):
    init = dict(x0=1.0, psi0=-0.3, u0=0.4)
    plant = open_plant(built_fmus["MilliAmpere"], current_speed=0.2, **init)
    alt = open_plant(built_fmus["MilliAmpereAlt"], stream_speed=0.2, **{ALT_NAMES[k]: v for k, v in init.items()})
    alt_outputs = [ALT_NAMES[n] for n in POSE_VEL]
    for k in range(200):
        cmd = dict(zip(MA_INPUTS, ma_command(k)))
        plant.step(cmd)
        alt.step({ALT_NAMES[n]: value for n, value in cmd.items()})
        assert np.array_equal(alt.get(alt_outputs), plant.get(POSE_VEL))


@pytest.mark.parametrize("bad", [math.nan, math.inf])
@pytest.mark.parametrize("name, inputs, port", [("MilliAmpere", MA_INPUTS, "fx1"),
                                                ("NorthernClipper", NC_INPUTS, "alpha2")])
def test_non_finite_command_fails_the_step(built_fmus, open_plant, name, inputs, port, bad):
    outputs = POSE_VEL if name == "MilliAmpere" else NC_OUTPUTS
    plant = open_plant(built_fmus[name], u0=0.5)
    plant.step(dict.fromkeys(inputs, 1.0))
    before = plant.get(outputs)
    with pytest.raises(FMICallException, match="fmi2DoStep"):
        plant.step({port: bad})
    after = plant.get(outputs)
    assert np.all(np.isfinite(after)) and np.array_equal(after, before)


def test_bad_internal_step_fails_initialization(built_fmus, tmp_path):
    plant = Plant(built_fmus["MilliAmpere"], tmp_path / "bad")
    try:
        with pytest.raises(FMICallException):
            plant.start(h_int=0.0)
    finally:
        plant.fmu.freeInstance()


# -- the environment inputs: external force, current, dependencies ------------------------------------------

def test_environment_inputs_and_value_references(built_fmus):
    """The current and the external force are continuous inputs with start 0, after the parameters (the value
    references of the variables that existed before stay where they were); the outputs depend on no input."""
    import xml.etree.ElementTree as ET
    import zipfile

    for name, n_cmd, n_state in (("MilliAmpere", 4, 6), ("NorthernClipper", 5, 8), ("MilliAmpereAlt", 4, 6)):
        md = fmpy.read_model_description(built_fmus[name])
        names = {n: ALT_NAMES.get(n, n) if name == "MilliAmpereAlt" else n for n in ENV_INPUTS + ("h_int",)}
        by = {v.name: v for v in md.modelVariables}
        first = n_cmd + 2 * n_state
        expected = {"current_speed": first, "current_direction": first + 1, "h_int": first + 2,
                    "X_ext": first + 3, "Y_ext": first + 4, "N_ext": first + 5}
        assert {n: by[names[n]].valueReference for n in expected} == expected
        for n in ENV_INPUTS:
            v = by[names[n]]
            assert (v.causality, v.variability, float(v.start)) == ("input", "continuous", 0.0), n
        assert by[names["h_int"]].causality == "parameter"
        with zipfile.ZipFile(built_fmus[name]) as z:
            root = ET.fromstring(z.read("modelDescription.xml"))
        unknowns = root.findall("ModelStructure/Outputs/Unknown")
        assert len(unknowns) == n_state
        assert all(u.get("dependencies") == "" for u in unknowns)
        # fmpy reads an empty list (no input), not None (which would mean: all inputs)
        assert [u.dependencies for u in md.outputs] == [[]] * n_state


@pytest.mark.parametrize("name", ["MilliAmpere", "NorthernClipper"])
def test_constant_external_force_accelerates_the_vessel(built_fmus, open_plant, name):
    """From rest with zero thrust, a constant X_ext gives u ~ X_ext / m11 * t (damping is small over 2 s); Y_ext
    and N_ext turn it; the trajectory is the direct integration's with tau_ext."""
    inputs, outputs, p, X, Y, N = ((MA_INPUTS, POSE_VEL, load_vessel("milliampere"), 150.0, 60.0, 30.0)
                                   if name == "MilliAmpere" else
                                   (NC_INPUTS, NC_OUTPUTS, load_vessel("northern_clipper"), 5e4, 2e4, 1e6))
    m11 = p.m11 if name == "MilliAmpere" else p.M[0, 0]
    surge = open_plant(built_fmus[name])
    for _ in range(20):
        surge.step({**dict.fromkeys(inputs, 0.0), "X_ext": X})
    state = surge.get(outputs)
    assert state[3] == pytest.approx(X / m11 * 2.0, rel=2e-2)
    assert state[0] == pytest.approx(0.5 * X / m11 * 2.0 ** 2, rel=2e-2)
    assert state[[1, 2, 4, 5]].tolist() == [0.0, 0.0, 0.0, 0.0]

    model = (MilliAmpereModel(p) if name == "MilliAmpere" else NorthernClipperModel(p))
    turning = open_plant(built_fmus[name])
    ref = np.zeros(len(outputs))
    for k in range(50):
        cmd = [0.0] * len(inputs)
        turning.step({**dict(zip(inputs, cmd)), "X_ext": X, "Y_ext": Y, "N_ext": N})
        ref = model.advance(ref, cmd, DT, 0.01, tau_ext=[X, Y, N])
        assert np.array_equal(turning.get(outputs), ref)
    assert ref[5] > 0.0 and ref[4] != 0.0


@pytest.mark.parametrize("name", ["MilliAmpere", "NorthernClipper"])
def test_zero_external_force_is_bit_identical_to_none(built_fmus, open_plant, name):
    inputs, outputs, command = ((MA_INPUTS, POSE_VEL, ma_command) if name == "MilliAmpere"
                                else (NC_INPUTS, NC_OUTPUTS, nc_command))
    plain = open_plant(built_fmus[name], u0=0.5, current_speed=0.3, current_direction=2.0)
    zeros = open_plant(built_fmus[name], u0=0.5, current_speed=0.3, current_direction=2.0)
    for k in range(200):
        cmd = dict(zip(inputs, command(k)))
        plain.step(cmd)
        zeros.step({**cmd, "X_ext": 0.0 if k % 2 else -0.0, "Y_ext": -0.0, "N_ext": 0.0})
        assert np.array_equal(zeros.get(outputs), plain.get(outputs))


@pytest.mark.parametrize("name", ["MilliAmpere", "NorthernClipper"])
def test_current_changed_between_steps_takes_effect_at_that_step(built_fmus, open_plant, name):
    """The current set at initialization holds until it is changed; a change before step k applies from step k
    on (a model rebuilt then): the trajectory is the direct integration's with the current switched at k."""
    inputs, outputs, command, model_of = (
        (MA_INPUTS, POSE_VEL, ma_command, MilliAmpereModel) if name == "MilliAmpere"
        else (NC_INPUTS, NC_OUTPUTS, nc_command, NorthernClipperModel))
    p = load_vessel("milliampere" if name == "MilliAmpere" else "northern_clipper")
    plant = open_plant(built_fmus[name], u0=0.5, current_speed=0.2, current_direction=1.0)
    steady = open_plant(built_fmus[name], u0=0.5, current_speed=0.2, current_direction=1.0)
    currents = {0: (0.2, 1.0), 40: (0.6, -2.0), 41: (0.6, -2.0), 90: (0.0, -2.0), 120: (0.3, 0.5)}
    model = model_of(p, 0.2, 1.0)
    ref = plant.get(outputs)
    for k in range(150):
        if k in currents:
            speed, direction = currents[k]
            plant.set(current_speed=speed, current_direction=direction)
            model = model_of(p, speed, direction)
        cmd = command(k)
        plant.step(dict(zip(inputs, cmd)))
        steady.step(dict(zip(inputs, cmd)))
        ref = model.advance(ref, cmd, DT, 0.01)
        assert np.array_equal(plant.get(outputs), ref), k
        if k == 40:  # the change acted in this very step
            assert not np.array_equal(plant.get(outputs), steady.get(outputs))


@pytest.mark.parametrize("bad", [dict(current_speed=-0.5), dict(current_speed=math.nan),
                                 dict(current_direction=math.inf), dict(X_ext=math.nan), dict(N_ext=-math.inf)])
def test_bad_environment_input_fails_the_step_and_keeps_the_state(built_fmus, open_plant, bad):
    plant = open_plant(built_fmus["MilliAmpere"], u0=0.5, current_speed=0.2)
    plant.step(dict(zip(MA_INPUTS, ma_command(0))))
    before = plant.get(POSE_VEL)
    with pytest.raises(FMICallException, match="fmi2DoStep"):
        plant.step(bad)
    plant.t -= DT
    after = plant.get(POSE_VEL)
    assert np.all(np.isfinite(after)) and np.array_equal(after, before)
    # A valid value again: the instance steps on.
    plant.step({n: (0.1 if n == "current_speed" else 0.0) for n in bad})
    assert np.all(np.isfinite(plant.get(POSE_VEL))) and not np.array_equal(plant.get(POSE_VEL), before)


def test_bad_current_at_initialization_fails_it(built_fmus, tmp_path):
    plant = Plant(built_fmus["MilliAmpere"], tmp_path / "bad")
    try:
        with pytest.raises(FMICallException):
            plant.start(current_speed=-1.0)
    finally:
        plant.fmu.freeInstance()


@pytest.mark.parametrize("name", ["MilliAmpere", "NorthernClipper"])
def test_fmu_state_holds_the_environment_inputs(built_fmus, open_plant, name):
    """The saved state holds the current and the external force: a fresh instance given it continues with them,
    and a current changed (and stepped with) after the save point is undone by restoring."""
    inputs, outputs, command, environment = (
        (MA_INPUTS, POSE_VEL, ma_command, ma_environment) if name == "MilliAmpere"
        else (NC_INPUTS, NC_OUTPUTS, nc_command, nc_environment))
    plant = open_plant(built_fmus[name], u0=0.5)
    for k in range(150):
        plant.step({**dict(zip(inputs, command(k))), **environment(k)})
    saved, t_saved = plant.fmu.getFMUstate(), plant.t
    serialized = plant.fmu.serializeFMUstate(saved)

    def continuation(p):  # commands only: the environment stays as saved
        rows = []
        for k in range(150, 190):
            p.step(dict(zip(inputs, command(k))))
            rows.append(p.get(outputs))
        return np.array(rows)

    first = continuation(plant)
    plant.step({"current_speed": 0.9, "current_direction": 0.1, "X_ext": 1.0})  # a model for another current
    plant.fmu.setFMUstate(saved)
    plant.t = t_saved
    assert np.array_equal(continuation(plant), first)
    other = open_plant(built_fmus[name])
    other.fmu.setFMUstate(other.fmu.deSerializeFMUstate(serialized))
    other.t = t_saved
    assert np.array_equal(continuation(other), first)
    assert other.get(list(ENV_INPUTS)).tolist() == [environment(149)[n] for n in ENV_INPUTS]
    plant.fmu.freeFMUstate(saved)
