"""Plants as systems of FMUs (plant.system): SSP and OSP files of one system step bit-identically; thrusters
that pass commands straight through equal the single-FMU plant (Gauss-Seidel) or delay it by one step (Jacobi);
linear transformations and step multiples; scenario events land on their step; bad system files are refused
naming the file, the element and the problem; and whole runs with a system plant (in process and in the plant
participant) record each component and apply their events at the same step."""
from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from _berth import berth, read_recording, scalar_series, trajectory
from fmus.params import load_vessel
from plant.events import EventSchedule, event_step
from plant.fmu import FmuPlant
from plant.system import MasterOptions, SystemFileError, SystemPlant

pytestmark = pytest.mark.integration

MA = load_vessel("milliampere").commands
NC = load_vessel("northern_clipper").commands
START = {"x0": 40.0, "y0": 20.0, "psi0": 0.4, "h_int": 0.01}
SSD_HEAD = ('<?xml version="1.0" encoding="UTF-8"?>\n<ssd:SystemStructureDescription version="1.0" name="t" '
            'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
            'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
            'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues">\n<ssd:System name="t">\n')


def ma_command(k: int) -> list[float]:
    """milliAmpere thruster forces (N), varying, beyond the 500 N limit at times."""
    t = 0.1 * k
    return [450.0 * math.sin(0.3 * t) + 200.0, 300.0 * math.cos(0.2 * t), 500.0 * math.cos(0.15 * t),
            -350.0 * math.sin(0.25 * t) + (250.0 if k % 40 < 20 else 0.0)]


def nc_command(k: int) -> list[float]:
    t = 0.1 * k
    return [1.5e5 + 1e5 * math.sin(0.05 * t), 2.5e5 * abs(math.cos(0.07 * t)), 1.2e5 * math.sin(0.1 * t),
            [0.3, 3.0, -1.5][(k // 60) % 3], [-0.3, -3.0, 1.5][(k // 70) % 3]]


def ports(commands, component="thrusters"):
    return {c: f"{component}.{c}_cmd" for c in commands}


def run_plant(plant, command, steps: int, schedule: EventSchedule | None = None) -> np.ndarray:
    """Step ``plant`` as the orchestrator does (events due at k, then inputs, then the step); rows of
    [eta, nu, extras sorted by name] for samples 0..steps."""
    plant.setup(START)
    try:
        rows = []
        for k in range(steps + 1):
            out = plant.outputs()
            rows.append([*out.eta, *out.nu, *(out.extras[n] for n in sorted(out.extras))])
            if k == steps:
                break
            for ev in (schedule.due(k) if schedule else []):
                plant.apply_event(ev.target, ev.action, ev.value)
            plant.set_inputs(command(k))
            plant.do_step(0.1 * k, 0.1)
        return np.array(rows)
    finally:
        plant.close()


def ssd(components: str, connections: str) -> str:
    return (f"{SSD_HEAD}<ssd:Elements>\n{components}\n</ssd:Elements>\n<ssd:Connections>\n{connections}\n"
            "</ssd:Connections>\n</ssd:System>\n</ssd:SystemStructureDescription>\n")


def component(name: str, fmu: Path, params: dict[str, float] | None = None, connectors: str = "") -> str:
    body = ""
    if connectors:
        body += f"<ssd:Connectors>{connectors}</ssd:Connectors>"
    if params:
        ps = "".join(f'<ssv:Parameter name="{k}"><ssv:Real value="{v!r}"/></ssv:Parameter>' for k, v in params.items())
        body += ("<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues><ssv:ParameterSet version=\"1.0\" "
                 f"name=\"p\"><ssv:Parameters>{ps}</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues>"
                 "</ssd:ParameterBinding></ssd:ParameterBindings>")
    return f'<ssd:Component name="{name}" source="{fmu}">{body}</ssd:Component>'


def connect(a: str, b: str, transform: str = "") -> str:
    (ae, ac), (be, bc) = a.split("."), b.split(".")
    return (f'<ssd:Connection startElement="{ae}" startConnector="{ac}" endElement="{be}" endConnector="{bc}">'
            f"{transform}</ssd:Connection>")


def chain(fmu_dir: Path, thruster_params=None, transform: str = "") -> str:
    """thrusters -> hull (milliAmpere), the four force connections."""
    comps = component("thrusters", fmu_dir / "MilliAmpereThrusters.fmu", thruster_params) + "\n" + \
        component("hull", fmu_dir / "native" / "MilliAmpere.fmu")
    conns = "\n".join(connect(f"thrusters.{c}", f"hull.{c}", transform) for c in MA)
    return ssd(comps, conns)


@pytest.fixture(scope="module")
def systems(fmu_dir) -> Path:
    return fmu_dir / "systems"


# -- one system, three files -------------------------------------------------------------------------------------

@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_ssp_osp_and_archive_step_bit_identically(systems, algorithm):
    """The shipped milliAmpere system (thrusters, environment, hull) as .ssd, OSP .xml and .ssp archive."""
    name = "milliampere_thrusters_wind"
    runs = {}
    for f in (systems / name / "SystemStructure.ssd", systems / name / "OspSystemStructure.xml",
              systems / f"{name}.ssp"):
        plant = SystemPlant(f, MA, ports=ports(MA), master=MasterOptions(algorithm))
        runs[f.name] = run_plant(plant, ma_command, 300)
    ref = runs["SystemStructure.ssd"]
    assert ref.shape[0] == 301 and np.all(np.isfinite(ref))
    assert np.hypot(*(ref[-1, :2] - ref[0, :2])) > 5.0  # it moved
    for fname, arr in runs.items():
        assert np.array_equal(arr, ref), f"{fname} differs from the .ssd by {np.max(np.abs(arr - ref)):.3e}"
    # the environment acted on the hull: a wind force
    extras = sorted(SystemPlant(systems / f"{name}.ssp", MA, ports=ports(MA)).interface.extra_outputs)
    j = 6 + extras.index("env.Y_wind")
    assert np.max(np.abs(ref[:, j])) > 1.0


# -- pass-through thrusters --------------------------------------------------------------------------------------

def test_pass_through_thrusters_equal_the_single_fmu(fmu_dir, tmp_path):
    """Thrusters with no lag, no rate limit and a magnitude limit that never binds hand the commands on bit for
    bit: Gauss-Seidel (thrusters first) equals the hull alone; Jacobi delays the commands by one step."""
    f = tmp_path / "pass.ssd"
    f.write_text(chain(fmu_dir, {"f_max": 1e9}))
    single = run_plant(FmuPlant(fmu_dir / "native" / "MilliAmpere.fmu", MA), ma_command, 400)
    gs = run_plant(SystemPlant(f, MA, ports=ports(MA), master=MasterOptions("gauss-seidel")), ma_command, 400)
    assert np.array_equal(gs[:, :6], single[:, :6]), f"differs by {np.max(np.abs(gs[:, :6] - single[:, :6])):.3e}"
    delayed = run_plant(FmuPlant(fmu_dir / "native" / "MilliAmpere.fmu", MA),
                        lambda k: [0.0] * 4 if k == 0 else ma_command(k - 1), 400)
    jacobi = run_plant(SystemPlant(f, MA, ports=ports(MA), master=MasterOptions("jacobi")), ma_command, 400)
    assert np.array_equal(jacobi[:, :6], delayed[:, :6])
    assert not np.array_equal(jacobi[:, :6], single[:, :6])


def test_clipper_pass_through_with_its_own_limits(fmu_dir, tmp_path):
    """The Clipper's thruster FMU clips to the hull's own force limits (clipping twice changes nothing) and passes
    azimuth commands through: Gauss-Seidel equals the hull alone."""
    f = tmp_path / "nc.ssd"
    f.write_text(ssd(component("thrusters", fmu_dir / "NorthernClipperThrusters.fmu") + "\n"
                     + component("hull", fmu_dir / "native" / "NorthernClipper.fmu"),
                     "\n".join(connect(f"thrusters.{c}", f"hull.{c}") for c in NC)))
    single = run_plant(FmuPlant(fmu_dir / "native" / "NorthernClipper.fmu", NC), nc_command, 300)
    gs = run_plant(SystemPlant(f, NC, ports=ports(NC), master=MasterOptions("gauss-seidel")), nc_command, 300)
    assert np.array_equal(gs[:, :6], single[:, :6])


def test_linear_transformation_ssp_and_osp(fmu_dir, tmp_path):
    """A connection's linear transformation (SSP LinearTransformation in the connection; OSP a LinearTransformation
    function between two signal connections) scales what arrives: a factor 0.5 on the hull's inputs equals the
    hull alone with half the commands."""
    lt = '<ssc:LinearTransformation factor="0.5" offset="0.0"/>'
    f = tmp_path / "half.ssd"
    f.write_text(chain(fmu_dir, {"f_max": 1e9}, lt))
    osp = tmp_path / "OspSystemStructure.xml"
    funcs = "".join(f'<LinearTransformation name="lt_{c}" factor="0.5" offset="0"/>' for c in MA)
    sigs = "".join(f'<SignalConnection><Variable simulator="thrusters" name="{c}"/><Signal function="lt_{c}" '
                   f'name="in"/></SignalConnection><SignalConnection><Signal function="lt_{c}" name="out"/>'
                   f'<Variable simulator="hull" name="{c}"/></SignalConnection>' for c in MA)
    osp.write_text(
        '<?xml version="1.0"?><OspSystemStructure xmlns="http://opensimulationplatform.com/MSMI/OSPSystemStructure" '
        f'version="0.1"><BaseStepSize>0.1</BaseStepSize><Simulators><Simulator name="thrusters" '
        f'source="{fmu_dir / "MilliAmpereThrusters.fmu"}"><InitialValues><InitialValue variable="f_max"><Real '
        f'value="1e9"/></InitialValue></InitialValues></Simulator><Simulator name="hull" '
        f'source="{fmu_dir / "native" / "MilliAmpere.fmu"}"/></Simulators><Functions>{funcs}</Functions>'
        f"<Connections>{sigs}</Connections></OspSystemStructure>")
    half = run_plant(FmuPlant(fmu_dir / "native" / "MilliAmpere.fmu", MA),
                     lambda k: [0.5 * v for v in ma_command(k)], 200)
    for path in (f, osp):
        got = run_plant(SystemPlant(path, MA, ports=ports(MA), master=MasterOptions("gauss-seidel")), ma_command, 200)
        assert np.array_equal(got[:, :6], half[:, :6]), path.name


def test_step_multiple_holds_a_slow_component(systems):
    """The environment every 10 steps: its outputs change only at multiples of 10 steps."""
    plant = SystemPlant(systems / "milliampere_thrusters_wind.ssp", MA, ports=ports(MA),
                        master=MasterOptions("jacobi", step_multiples={"env": 10}))
    rows = run_plant(plant, ma_command, 60)
    extras = sorted(plant.interface.extra_outputs)
    y = rows[:, 6 + extras.index("env.Y_wind")]
    changes = [k for k in range(1, len(y)) if y[k] != y[k - 1]]
    assert changes and all(k % 10 == 1 for k in changes), changes  # stepped at k = 0, 10, ...: new at k + 1


# -- events --------------------------------------------------------------------------------------------------

class _Ev:
    def __init__(self, t, target, action="set", value=0.0):
        self.t, self.target, self.action, self.value = t, target, action, value


def test_events_land_on_their_step(fmu_dir, tmp_path):
    """A free input (a thruster's health) set to 0, and a driven input (a command) biased then reset: each acts
    from the step at or after its time, and nowhere else."""
    f = tmp_path / "nc.ssd"
    f.write_text(ssd(component("thrusters", fmu_dir / "NorthernClipperThrusters.fmu") + "\n"
                     + component("hull", fmu_dir / "native" / "NorthernClipper.fmu"),
                     "\n".join(connect(f"thrusters.{c}", f"hull.{c}") for c in NC)))
    events = [_Ev(2.0, "thrusters.health2", "set", 0.0), _Ev(0.95, "f1", "bias", 1e4), _Ev(3.0, "f1", "reset")]
    assert [event_step(e.t, 0.1) for e in events] == [20, 10, 30]
    plain = SystemPlant(f, NC, ports=ports(NC), master=MasterOptions("gauss-seidel"))
    base = run_plant(plain, nc_command, 50)
    plant = SystemPlant(f, NC, ports=ports(NC), master=MasterOptions("gauss-seidel"))
    for e in events:
        plant.check_event_target(e.target, e.action)
    rows = run_plant(plant, nc_command, 50, EventSchedule(events, 0.1))
    extras = sorted(plant.interface.extra_outputs)
    f1, f2 = 6 + extras.index("thrusters.f1"), 6 + extras.index("thrusters.f2")
    # sample k holds the thrust delivered over step k - 1
    assert np.array_equal(rows[:11, f1], base[:11, f1])
    assert np.allclose(rows[11:31, f1], base[11:31, f1] + 1e4, rtol=0, atol=1e-6)
    assert np.array_equal(rows[31:, f1], base[31:, f1])
    assert np.all(rows[:21, f2] == base[:21, f2]) and np.all(base[21:, f2] > 0)
    assert np.all(rows[21:, f2] == 0.0)


def test_event_on_a_single_fmu_current(fmu_dir):
    """One FMU: the current (an input of Berth's vessel FMUs) set at 1.0 s changes the motion from step 10 on."""
    cmd = lambda k: [100.0, 0.0, 100.0, 0.0]  # noqa: E731
    base = run_plant(FmuPlant(fmu_dir / "native" / "MilliAmpere.fmu", MA), cmd, 30)
    plant = FmuPlant(fmu_dir / "native" / "MilliAmpere.fmu", MA)
    plant.check_event_target("current_speed", "set")
    rows = run_plant(plant, cmd, 30, EventSchedule([_Ev(1.0, "current_speed", "set", 0.5)], 0.1))
    assert np.array_equal(rows[:11], base[:11])
    assert np.all(np.abs(rows[12:, 1] - base[12:, 1]) > 0)


# -- bad files -----------------------------------------------------------------------------------------------

def _bad_cases(d: Path) -> dict[str, tuple[str, list[str]]]:
    thr, hull = d / "MilliAmpereThrusters.fmu", d / "native" / "MilliAmpere.fmu"
    good = component("thrusters", thr) + component("hull", hull)
    two_thr = component("a", thr) + component("b", thr)
    return {
        "missing_fmu": (ssd(component("thrusters", d / "Nope.fmu") + component("hull", hull),
                            connect("thrusters.fx1", "hull.fx1")), ["no such FMU", "Nope.fmu", "thrusters"]),
        "unknown_component": (ssd(good, connect("thruster.fx1", "hull.fx1")),
                              ["unknown component 'thruster'", "did you mean 'thrusters'", "<Connection"]),
        "unknown_connector": (ssd(good, connect("thrusters.fx1", "hull.fx_1")),
                              ["no connector 'fx_1'", "did you mean 'fx1'", "<Connection"]),
        "type_mismatch": (ssd(component("thrusters", thr, connectors='<ssd:Connector name="fx1" kind="output">'
                                                                     '<ssc:Integer/></ssd:Connector>')
                              + component("hull", hull), connect("thrusters.fx1", "hull.fx1")),
                          ["type mismatch", "fx1", "<Connector"]),
        "output_to_output": (ssd(good, connect("thrusters.fx1", "hull.x")),
                             ["from an output to an input", "hull.x is a output"]),
        "driven_twice": (ssd(good, connect("thrusters.fx1", "hull.fx1") + connect("thrusters.fx2", "hull.fx1")),
                         ["already driven by thrusters.fx1"]),
        "algebraic_loop": (ssd(two_thr, connect("a.fx1", "b.fx1_cmd") + connect("b.fx1", "a.fx1_cmd")),
                           ["algebraic loop", "a.fx1 -> b.fx1_cmd -> b.fx1 -> a.fx1_cmd"]),
        "unknown_parameter": (ssd(component("thrusters", thr, {"T_thrst": 1.0}) + component("hull", hull), ""),
                              ["no variable 'T_thrst'", "did you mean 'T_thrust'", "<Parameter"]),
        "not_xml": ("<ssd:SystemStructureDescription", ["not well-formed XML"]),
        "nested_system": (ssd(good + '<ssd:System name="inner"/>', ""), ["nested systems are not supported"]),
    }


@pytest.mark.parametrize("case", ["missing_fmu", "unknown_component", "unknown_connector", "type_mismatch",
                                  "output_to_output", "driven_twice", "algebraic_loop", "unknown_parameter",
                                  "not_xml", "nested_system"])
def test_bad_system_files_name_file_element_and_problem(fmu_dir, tmp_path, case):
    text, words = _bad_cases(fmu_dir)[case]
    f = tmp_path / f"{case}.ssd"
    f.write_text(text)
    with pytest.raises(SystemFileError) as err:
        SystemPlant(f, MA, ports=ports(MA)).close()
    msg = str(err.value)
    assert msg.startswith(str(f)), msg
    for w in words:
        assert w in msg, f"{w!r} not in: {msg}"


def test_bad_system_file_exits_2_before_anything_starts(fmu_dir, tmp_path):
    f = tmp_path / "bad.ssd"
    f.write_text(_bad_cases(fmu_dir)["unknown_connector"][0])
    res = berth("run", "scenarios/milliampere_station_keeping.toml", "--fmu", f, "--out", tmp_path / "run",
                "--run-id", "badsys", "--max-time", "5", fmu_dir=fmu_dir, timeout=120)
    assert res.returncode == 2, res.stderr[-2000:]
    assert str(f) in res.stderr and "no connector 'fx_1'" in res.stderr and "<Connection" in res.stderr
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert s["exit_reason"] == "bad_fmu"


def test_bad_event_target_exits_2(fmu_dir, tmp_path):
    sc = Path("scenarios/clipper_thruster_failure.toml").read_text().replace('"thrusters.health2"',
                                                                            '"thrusters.helth2"')
    f = tmp_path / "bad_event.toml"
    f.write_text(sc)
    res = berth("run", f, "--out", tmp_path / "run", "--run-id", "badev", fmu_dir=fmu_dir, timeout=120)
    assert res.returncode == 2, res.stderr[-2000:]
    assert "events[0].target" in res.stderr and "did you mean 'health2'" in res.stderr


# -- whole runs ----------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def failure_runs(fmu_dir, tmp_path_factory):
    """clipper_thruster_failure cut to 40 s with the failure at 20 s, in process and in the plant participant."""
    from berth.api import load_scenario, run

    base = tmp_path_factory.mktemp("sysruns")
    text = Path("scenarios/clipper_thruster_failure.toml").read_text().replace("t = 60.0", "t = 20.0")
    f = base / "failure.toml"
    f.write_text(text)
    assert load_scenario(f).events[0].t == 20.0
    out = {}
    for place in ("in_process", "process"):
        out[place] = run(f, max_time_s=40, plant_place=place, out_dir=base / place, run_id=f"sys-{place}".replace("_", "-"),
                         fmu_dir=fmu_dir, stdout=base / f"{place}.log")
    return out


def test_system_run_records_components_and_its_event(failure_runs):
    r = failure_runs["in_process"]
    assert r.exit_reason == "time_limit", r.failure
    ev = [e for e in r.events if e.kind == "scenario_event"]
    assert len(ev) == 1 and ev[0].step == 200 and ev[0].t == pytest.approx(20.0)
    assert "azimuth thruster 2 fails" in ev[0].message and "thrusters.health2" in ev[0].message
    rec = read_recording(r.recording)
    for entity in ("/plant/thrusters/f2", "/plant/thrusters/f2_cmd", "/plant/hull/x", "/plant/thrusters/alpha1"):
        assert entity in rec, sorted(e for e in rec if e.startswith("/plant"))
    t, f2 = scalar_series(rec, "/plant/thrusters/f2")
    tc, cmd = scalar_series(rec, "/plant/thrusters/f2_cmd")
    assert np.all(f2[t > 20.05] == 0.0) and np.any(cmd[tc > 20.05] > 0)  # commanded, not delivered
    assert np.any(f2[(t > 5) & (t < 20)] > 0)
    summary = json.loads((r.run_dir / "summary.json").read_text())
    assert [c["name"] for c in summary["plant"]["system"]["components"]] == ["thrusters", "hull"]


def test_system_in_the_plant_participant_gives_the_same_run(failure_runs):
    """The plant participant opens the same system and applies the event at the same step: trajectories equal."""
    a, b = failure_runs["in_process"], failure_runs["process"]
    assert b.exit_reason == "time_limit", b.failure
    assert (a.run_dir / "trajectory.csv").read_bytes() == (b.run_dir / "trajectory.csv").read_bytes()
    assert [e.step for e in b.events if e.kind == "scenario_event"] == [200]


@pytest.mark.slow
def test_milliampere_docks_through_thrusters_wind_and_a_current_step(berth_run):
    r = berth_run("scenarios/milliampere_thrusters_wind.toml")
    assert r.docked, r.failure
    assert r.min_clearance_m > 0.0


@pytest.mark.slow
def test_clipper_thruster_failure_ends_as_documented(berth_run):
    """scenarios/clipper_thruster_failure.toml: thruster 2 fails at 60 s; the ship still reaches and holds the pose."""
    r = berth_run("scenarios/clipper_thruster_failure.toml")
    assert [e.step for e in r.events if e.kind == "scenario_event"] == [600]
    assert r.reached, r.failure
    assert r.trajectory.t[-1] > 60.0
