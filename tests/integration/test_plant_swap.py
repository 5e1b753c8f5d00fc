"""Plants Berth did not shape, swapped in by scenario configuration alone: FMI 1.0 and 3.0, tau inputs in the
body and the NED frame, pose-only outputs with an observer, dotted foreign names in kN, deg and knots.

Each plant holds station and docks in ``milliampere_open_harbor``; each bad port map is refused (``berth_run``
raises ``PlantConfigError``, ``berth run`` exits 2) with a message naming the file, the role and the fix."""
from __future__ import annotations

import re

import numpy as np
import pytest

from berth.testing import assert_docked, assert_no_collision, assert_reached
from plant.errors import PlantConfigError
from _berth import ROOT, berth, explain, read_recording, run_once, write_scenario

pytestmark = pytest.mark.integration

DOCK = ROOT / "scenarios" / "milliampere_open_harbor.toml"
HOLD = ROOT / "scenarios" / "milliampere_station_keeping.toml"

TAU_ETA_PORTS = {
    "x": "pos.north", "y": "pos.east", "psi": "pos.heading", "u": "vel.surge", "v": "vel.sway", "r": "vel.yawRate",
    "current_speed": "env.current.speed", "current_direction": "env.current.dir",
}
PLANTS = {
    # kind: (builder, [vessel] TOML lines)
    "berth_fmi3": (None, 'fmi_version = "3.0"'),
    "fmi3_thrusters": ("pythonfmu", {
        "fx1": "Thruster1.Fx", "fy1": "Thruster1.Fy", "fx2": "Thruster2.Fx", "fy2": "Thruster2.Fy",
        "x": "Body.x", "y": "Body.y", "psi": "Body.psi", "u": "Body.u", "v": "Body.v", "r": "Body.r",
        "x0": "Init.x", "y0": "Init.y", "psi0": "Init.psi", "u0": "Init.u", "v0": "Init.v", "r0": "Init.r",
        "current_speed": "Current.speed", "current_direction": "Current.direction", "h_int": "Solver.step"}),
    "tau_body_eta": ("pythonfmu", {"X": "hull.force.surge", "Y": "hull.force.sway", "N": "hull.moment.yaw",
                                   "x0": "init.north", "y0": "init.east", "psi0": "init.heading", **TAU_ETA_PORTS}),
    "tau_ned_eta": ("pythonfmu", {"F_north": "force.north", "F_east": "force.east", "N": "moment.yaw",
                                  "x0": "init.north", "y0": "init.east", "psi0": "init.heading", **TAU_ETA_PORTS}),
    "fmi1": ("fmi1", {
        "fx1": "propulsion.fwd.fx", "fy1": "propulsion.fwd.fy", "fx2": "propulsion.aft.fx", "fy2": "propulsion.aft.fy",
        "x": "nav.north", "y": "nav.east", "psi": "nav.heading", "u": "nav.surge", "v": "nav.sway", "r": "nav.yawRate",
        "x0": "start.north", "y0": "start.east", "psi0": "start.heading", "u0": "start.surge", "v0": "start.sway",
        "r0": "start.yawRate", "current_speed": "sea.current.speed", "current_direction": "sea.current.direction"}),
}
PROFILE = {"tau_body_eta": ("tau_body", "eta"), "tau_ned_eta": ("tau_ned", "eta")}


@pytest.fixture(scope="module")
def plants(tmp_path_factory) -> dict:
    dest = tmp_path_factory.mktemp("foreign")
    out = {}
    from plants.fmi1 import build_fmi1_plant
    from plants.pythonfmu_plants import build_plant

    for kind in ("fmi3_thrusters", "tau_body_eta", "tau_ned_eta", "tau_body_eta_noinit"):
        out[kind] = build_plant(kind, dest / kind)
    out["fmi1"] = build_fmi1_plant(dest / "fmi1")
    return out


def vessel_toml(kind: str, plants: dict, ports: dict | None = None, fmu_kind: str | None = None) -> str:
    """The [vessel] lines that swap in plant ``kind`` (``ports`` replaces its port map)."""
    builder, spec = PLANTS.get(kind, (None, None))
    if builder is None and kind == "berth_fmi3":
        return spec + "\n"
    inputs, outputs = PROFILE.get(kind, ("thrusters", "eta_nu"))
    lines = [f'fmu = "{plants[fmu_kind or kind]}"', f'inputs = "{inputs}"', f'outputs = "{outputs}"', "[vessel.ports]"]
    lines += [f'{role} = "{var}"' for role, var in (spec if ports is None else ports).items()]
    return "\n".join(lines) + "\n"


def scenario_for(tmp_path, base, kind, plants, **kw):
    text = vessel_toml(kind, plants, **kw)
    head, vessel_lines = text.split("[vessel.ports]", 1) if "[vessel.ports]" in text else (text, None)
    path = write_scenario(tmp_path / f"{kind}.toml", base, {"[vessel]\n": "[vessel]\n" + head})
    if vessel_lines is not None:
        path.write_text(path.read_text() + "\n[vessel.ports]" + vessel_lines)
    return path


@pytest.mark.slow
@pytest.mark.parametrize("kind", list(PLANTS))
def test_foreign_plant_holds_station(kind, plants, berth_run, tmp_path):
    sc = scenario_for(tmp_path, HOLD, kind, plants)
    r = berth_run(sc, run_id=f"hold-{kind.replace('_', '-')}")
    assert r.exit_code == 0, explain(r)
    assert_no_collision(r)
    assert_reached(r)
    s = r.summary
    assert s["reached"] and not s["collided"]
    assert s["plant"]["inputs"] == PROFILE.get(kind, ("thrusters",))[0]


@pytest.fixture(scope="module")
def berth_dock(fmu_dir, tmp_path_factory):
    """The docking run with Berth's own FMI 2.0 milliAmpere FMU, for comparison."""
    r = run_once(tmp_path_factory.mktemp("own"), DOCK, fmu_dir=fmu_dir, run_id="dock-own")
    assert r.exit_code == 0, explain(r)
    return r


def _max_diff(a, b) -> float:
    """The largest distance between the positions of two runs' trajectories at the same step."""
    n = min(len(a.trajectory), len(b.trajectory))
    xa, xb = a.trajectory.eta[:n, :2], b.trajectory.eta[:n, :2]
    return float(np.max(np.hypot(*(xa - xb).T)))


@pytest.mark.slow
@pytest.mark.parametrize("kind", list(PLANTS))
def test_foreign_plant_docks(kind, plants, berth_run, tmp_path, berth_dock, record_property):
    sc = scenario_for(tmp_path, DOCK, kind, plants)
    r = berth_run(sc, run_id=f"dock-{kind.replace('_', '-')}")
    assert r.exit_code == 0, explain(r)
    assert_no_collision(r)
    assert_docked(r, position_m=0.5)
    s = r.summary
    assert s["docked"] and not s["collided"] and s["min_clearance_m"] > 0
    assert s["final_position_error_m"] < 0.5
    own = berth_dock.summary
    diff = _max_diff(r, berth_dock)
    record_property("dock_time_s", s["dock_time_s"])
    record_property("own_dock_time_s", own["dock_time_s"])
    record_property("max_position_difference_m", diff)
    if kind in ("berth_fmi3", "fmi3_thrusters", "fmi1"):
        # the same model with thruster inputs: the same closed loop up to the FMUs' rounding
        assert diff < 1e-3, diff
        assert abs(s["dock_time_s"] - own["dock_time_s"]) < 0.5
    if kind in PROFILE:
        obs = s["observer"]
        record_property("observer_nu_rms", obs["nu_rms"])
        assert obs["truth"] == "plant" and obs["estimates"] > 1000
        assert obs["nu_rms"]["u"] < 0.05 and obs["nu_rms"]["v"] < 0.05 and obs["nu_rms"]["r"] < 0.01
        rec = read_recording(r.recording)
        for entity in ("/plots/nu_hat/u", "/plots/nu_error/u", "/plots/nu/u"):
            assert entity in rec, f"{entity} missing"
        ports = s["plant"]["ports"]
        assert ports["psi"]["unit"] == "deg" and ports["X" if "X" in ports else "F_north"]["unit"] == "kN"


def _bad(tmp_path, berth_run, plants, ports, kind="tau_body_eta", base=HOLD, fmu_kind=None, extra_edit=None):
    """The message of the ``PlantConfigError`` a run with this port map raises (naming the scenario file)."""
    sc = scenario_for(tmp_path, base, kind, plants, ports=ports, fmu_kind=fmu_kind)
    if extra_edit:
        sc.write_text(sc.read_text().replace(*extra_edit))
    with pytest.raises(PlantConfigError, match=re.escape(str(sc))) as err:
        berth_run(sc, run_id="bad-map")
    return str(err.value)


GOOD = dict(PLANTS["tau_body_eta"][1])


def test_misspelt_role_exits_2_naming_it_with_the_fix(tmp_path, fmu_dir, plants):
    """The command line's side of a bad port map (the other port-map tests raise from berth_run): exit 2 and
    the message, naming the scenario file, on the console."""
    ports = {**{k: v for k, v in GOOD.items() if k != "current_direction"}, "current_directoin": "env.current.dir"}
    sc = scenario_for(tmp_path, HOLD, "tau_body_eta", plants, ports=ports)
    res = berth("run", sc, "--out", tmp_path / "run", "--run-id", "bad-map", fmu_dir=fmu_dir)
    assert res.returncode == 2, res.stdout + res.stderr
    msg = res.stdout + res.stderr
    assert str(sc) in msg
    assert "current_directoin" in msg and "did you mean 'current_direction'" in msg


def test_two_roles_on_one_variable_exit_2(tmp_path, berth_run, plants):
    msg = _bad(tmp_path, berth_run, plants, {**GOOD, "y": "pos.north"})
    assert "'x' and 'y' are both mapped onto variable 'pos.north'" in msg


def test_heading_mapped_to_a_speed_exit_2_naming_both(tmp_path, berth_run, plants):
    msg = _bad(tmp_path, berth_run, plants, {**{k: v for k, v in GOOD.items() if k != "u"}, "psi": "vel.surge"})
    assert "vel.surge" in msg and "knot" in msg and "angle" in msg


def test_thruster_profile_on_a_tau_plant_exit_2(tmp_path, berth_run, plants):
    ports = {k: v for k, v in GOOD.items() if k not in ("X", "Y", "N")}
    ports.update({"fx1": "hull.force.surge", "fy1": "hull.force.sway", "fx2": "hull.moment.yaw"})
    sc = scenario_for(tmp_path, HOLD, "tau_body_eta", plants, ports=ports)
    sc.write_text(sc.read_text().replace('inputs = "tau_body"', 'inputs = "thrusters"'))
    with pytest.raises(PlantConfigError) as err:
        berth_run(sc, run_id="bad-profile")
    assert "kN.m" in str(err.value) and "force" in str(err.value)


def test_plant_without_initial_state_must_start_at_the_scenario_start(tmp_path, berth_run, plants):
    ports = {k: v for k, v in GOOD.items() if k not in ("x0", "y0", "psi0")}
    # milliampere_open_harbor starts where the FMU does: it docks (see below); station keeping starts elsewhere
    msg = _bad(tmp_path, berth_run, plants, ports, fmu_kind="tau_body_eta_noinit")
    assert "starts at pose [80.000, 45.000, 3.14159]" in msg and "start.pose is [40, 22, 0.52]" in msg
    assert "no initial-pose parameters" in msg


@pytest.mark.slow
def test_plant_without_initial_state_docks_from_its_own_start(tmp_path, berth_run, plants):
    ports = {k: v for k, v in GOOD.items() if k not in ("x0", "y0", "psi0")}
    sc = scenario_for(tmp_path, DOCK, "tau_body_eta", plants, ports=ports, fmu_kind="tau_body_eta_noinit")
    r = berth_run(sc, run_id="dock-noinit")
    assert r.exit_code == 0, explain(r)
    assert_no_collision(r)
    assert_docked(r)
    s = r.summary
    assert s["docked"] and not s["collided"]
    assert "x0" not in s["plant"]["ports"]


def test_current_on_a_plant_without_current_inputs_exit_2(tmp_path, berth_run, plants):
    ports = {k: v for k, v in GOOD.items() if not k.startswith("current")}
    msg = _bad(tmp_path, berth_run, plants, ports, extra_edit=("[run]", "[environment]\ncurrent_speed = 0.2\n[run]"))
    assert "current_speed" in msg and "no parameter" in msg


def test_missing_required_output_lists_the_fmu_outputs(tmp_path, berth_run, plants):
    ports = {k: v for k, v in GOOD.items() if k != "psi"}
    msg = _bad(tmp_path, berth_run, plants, ports)
    assert "required role 'psi'" in msg and "pos.heading" in msg


def test_scenario_factor_overrides_the_declared_unit(tmp_path, berth_run, plants):
    """An explicit factor wins over the FMU's unit: a heading read as radians starts 57x off, exit 2."""
    sc = scenario_for(tmp_path, HOLD, "tau_body_eta", plants)
    sc.write_text(sc.read_text().replace('psi = "pos.heading"', 'psi = { variable = "pos.heading", factor = 1.0 }'))
    with pytest.raises(PlantConfigError, match=r"start\.pose"):
        berth_run(sc, run_id="bad-factor")


def test_model_exchange_only_fmu_is_refused_saying_what_it_offers(tmp_path, berth_run, built_fmus):
    """A model-exchange export (the same FMU with its CoSimulation element turned into ModelExchange)."""
    import re
    import zipfile

    src, me = built_fmus["MilliAmpere"], tmp_path / "OnlyME.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(me, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = re.sub(rb"<CoSimulation\b[^>]*?(/?)>", rb'<ModelExchange modelIdentifier="MilliAmpere"\1>', data)
                data = data.replace(b"</CoSimulation>", b"</ModelExchange>")
            zout.writestr(item, data)
    sc = write_scenario(tmp_path / "me.toml", HOLD, {"[vessel]\n": f'[vessel]\nfmu = "{me}"\n'})
    with pytest.raises(PlantConfigError, match="offers model exchange but not co-simulation"):
        berth_run(sc, run_id="me-only")
