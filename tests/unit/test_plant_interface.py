"""Interface profiles, port maps and units, resolved against fmpy model descriptions built in the test."""
from __future__ import annotations

import math

import pytest
from fmpy.model_description import BaseUnit, CoSimulation, ModelDescription, ModelVariable, Unit

from plant.errors import PlantConfigError
from plant.interface import TAU_ROLES, resolve_interface, roles_for
from plant.units import KNOWN_UNITS, UnitError, conversion_for

MA = ("fx1", "fy1", "fx2", "fy2")
NC = ("f1", "f2", "f3", "alpha1", "alpha2")


def _unit(name, factor=1.0, offset=0.0, **exps):
    b = BaseUnit()
    for k, v in exps.items():
        setattr(b, k, v)
    b.factor, b.offset = factor, offset
    return Unit(name=name, baseUnit=b)


UNITS = [_unit("kN", 1000.0, kg=1, m=1, s=-2), _unit("kN.m", 1000.0, kg=1, m=2, s=-2), _unit("m", m=1),
         _unit("deg", math.pi / 180, rad=1), _unit("knot", 1852 / 3600, m=1, s=-1),
         _unit("deg/s", math.pi / 180, rad=1, s=-1), _unit("N", kg=1, m=1, s=-2)]


def _md(variables, version="2.0", units=UNITS):
    md = ModelDescription()
    md.fmiVersion, md.modelName, md.guid = version, "Foreign", "{0}"
    md.coSimulation = CoSimulation(modelIdentifier="Foreign")
    md.unitDefinitions = list(units)
    for i, (name, causality, unit) in enumerate(variables):
        v = ModelVariable(name=name, valueReference=i, type="Float64" if version == "3.0" else "Real")
        v.causality, v.unit = causality, unit
        md.modelVariables.append(v)
    return md


BERTH = [(n, "input", None) for n in MA] + [(n, "output", None) for n in ("x", "y", "psi", "u", "v", "r")] + \
        [(n, "parameter", None) for n in ("x0", "y0", "psi0", "u0", "v0", "r0", "current_speed",
                                          "current_direction", "h_int")]
FOREIGN_TAU = [("hull.force.surge", "input", "kN"), ("hull.force.sway", "input", "kN"),
               ("hull.moment.yaw", "input", "kN.m"), ("pos.north", "output", "m"), ("pos.east", "output", "m"),
               ("pos.heading", "output", "deg"), ("vel.surge", "output", "knot"), ("vel.sway", "output", "knot"),
               ("vel.yawRate", "output", "deg/s"), ("env.current.speed", "parameter", "knot"),
               ("env.current.dir", "parameter", "deg")]
TAU_PORTS = {"X": "hull.force.surge", "Y": "hull.force.sway", "N": "hull.moment.yaw", "x": "pos.north",
             "y": "pos.east", "psi": "pos.heading", "u": "vel.surge", "v": "vel.sway", "r": "vel.yawRate",
             "current_speed": "env.current.speed", "current_direction": "env.current.dir"}


def test_berth_shaped_fmu_resolves_by_role_names():
    itf = resolve_interface(_md(BERTH), vessel_commands=MA)
    assert itf.commands == MA
    assert itf.has_velocity and itf.has_initial_pose
    assert all(p.conversion.identity and p.conversion.source == "none" for p in itf.ports.values())
    assert itf.warnings == []


def test_tau_eta_plant_in_foreign_units_converts_to_si():
    itf = resolve_interface(_md(FOREIGN_TAU), vessel_commands=MA, inputs="tau_body", outputs="eta", ports=TAU_PORTS)
    assert itf.commands == TAU_ROLES["tau_body"]
    p = itf.ports
    assert p["X"].conversion.from_si(500.0) == pytest.approx(0.5)
    assert p["N"].conversion.from_si(1800.0) == pytest.approx(1.8)
    assert p["psi"].conversion.to_si(180.0) == pytest.approx(math.pi)
    assert p["u"].conversion.to_si(1.0) == pytest.approx(0.514444, rel=1e-5)
    assert p["r"].conversion.to_si(1.0) == pytest.approx(math.pi / 180)
    assert p["current_direction"].conversion.to_si(90.0) == pytest.approx(math.pi / 2)
    assert not itf.has_initial_pose
    d = itf.describe()
    assert d["ports"]["X"]["unit"] == "kN" and d["inputs"] == "tau_body" and d["outputs"] == "eta"


def test_unknown_role_names_the_nearest():
    with pytest.raises(PlantConfigError, match=r"current_directoin.*did you mean 'current_direction'"):
        resolve_interface(_md(BERTH), vessel_commands=MA, ports={"current_directoin": "current_direction"})


def test_two_roles_on_one_variable():
    with pytest.raises(PlantConfigError, match=r"'x' and 'y' are both mapped onto variable 'x'"):
        resolve_interface(_md(BERTH), vessel_commands=MA, ports={"y": "x"})


def test_thruster_roles_on_a_tau_plant_fail_on_the_moment_unit():
    """The silent failure of the issue: fx1..fy2 mapped onto a tau plant's inputs."""
    ports = {**{k: v for k, v in TAU_PORTS.items() if k not in ("X", "Y", "N")},
             "fx1": "hull.force.surge", "fy1": "hull.force.sway", "fx2": "hull.moment.yaw", "fy2": "vel.surge"}
    with pytest.raises(PlantConfigError, match=r"fx2.*'kN.m'.*cannot be a force"):
        resolve_interface(_md(FOREIGN_TAU), vessel_commands=MA, outputs="eta", ports=ports)


def test_wrong_dimension_names_both():
    vars_ = [(n, c, ("m" if n == "psi" else u)) for n, c, u in BERTH]
    with pytest.raises(PlantConfigError, match=r"psi.*unit 'm'.*cannot be an angle"):
        resolve_interface(_md(vars_), vessel_commands=MA)


def test_required_role_missing_lists_what_the_fmu_has():
    vars_ = [v for v in BERTH if v[0] != "r"]
    with pytest.raises(PlantConfigError, match=r"required role 'r'.*outputs: x, y, psi, u, v"):
        resolve_interface(_md(vars_), vessel_commands=MA)


def test_eta_profile_makes_velocity_optional_and_partial_pose_init_is_refused():
    vars_ = [v for v in BERTH if v[0] not in ("u", "v", "r")]
    itf = resolve_interface(_md(vars_), vessel_commands=MA, outputs="eta")
    assert not itf.has_velocity
    vars_ = [v for v in BERTH if v[0] != "psi0"]
    with pytest.raises(PlantConfigError, match="psi0"):
        resolve_interface(_md(vars_), vessel_commands=MA)


def test_optional_role_under_another_name_warns():
    vars_ = [v for v in BERTH if v[0] != "current_speed"] + [("env.current_speed", "parameter", None)]
    itf = resolve_interface(_md(vars_), vessel_commands=MA)
    assert "current_speed" not in itf.ports
    assert any("'current_speed'" in w and "env.current_speed" in w for w in itf.warnings)


def test_azimuth_feedback_is_a_role_of_thruster_plants_only():
    assert "alpha1_actual" in roles_for(NC, "thrusters", "eta_nu")
    assert "alpha1_actual" not in roles_for(NC, "tau_body", "eta_nu")
    vars_ = [(n, "input", None) for n in NC] + [(n, "output", None) for n in ("x", "y", "psi", "u", "v", "r")] + \
            [("az.port.angle", "output", "deg"), ("az.stbd.angle", "output", "deg")]
    itf = resolve_interface(_md(vars_), vessel_commands=NC,
                            ports={"alpha1_actual": "az.port.angle", "alpha2_actual": "az.stbd.angle"})
    assert itf.feedback_roles() == ("alpha1_actual", "alpha2_actual")
    assert itf.ports["alpha1_actual"].conversion.to_si(90.0) == pytest.approx(math.pi / 2)


def test_wrong_causality_is_refused():
    with pytest.raises(PlantConfigError, match=r"'x0' .* parameter, but role 'x'"):
        resolve_interface(_md(BERTH), vessel_commands=MA, ports={"x": "x0"})


def test_fmi1_unit_names_and_scenario_overrides():
    v = ModelVariable(name="nav.heading", valueReference=0, type="Real")
    v.unit = "deg"
    c = conversion_for(v, [], "angle")
    assert c.source == "unit_name" and c.factor == pytest.approx(math.pi / 180)
    c = conversion_for(v, [], "angle", factor=2.0, offset=1.0)
    assert c.source == "scenario" and c.to_si(1.0) == 3.0 and c.from_si(3.0) == 1.0
    v.unit = "furlong"
    with pytest.raises(UnitError, match="furlong.*factor"):
        conversion_for(v, [], "length")
    v.unit = "knot"
    with pytest.raises(UnitError, match="a velocity.*cannot be an angle"):
        conversion_for(v, [], "angle")
    for name in ("N", "kN", "N.m", "kN.m", "m", "rad", "deg", "m/s", "knot", "rad/s", "deg/s"):
        assert name in KNOWN_UNITS
