"""Berth's fixed-step master (``plant.system.SystemPlant``, algorithm ``jacobi``) against OSP's own master
(libcosim's fixed-step algorithm, through libcosimpy), on the shipped systems of FMUs (``fmus/systems``).

Each shipped system's ``OspSystemStructure.xml`` (as ``build_systems`` assembles it under
``<fmu_dir>/systems/<name>/``) is run twice with the same start pose and the same time-varying thruster commands:

- in libcosim: ``CosimExecution.from_osp_config_file``, the start pose as initial values (``hull.x0``, ``hull.y0``,
  ``hull.psi0``), the commands through an override manipulator on ``thrusters.<cmd>_cmd`` before each step, the
  hull's η, ν and the thruster outputs read back after each step through a last-value observer;
- in Berth: ``SystemPlant`` on the same file, ports mapping the command roles to ``thrusters.<cmd>_cmd``,
  ``setup({"x0", "y0", "psi0"})``, ``set_inputs`` in ``interface.commands`` order, ``do_step(k·h, h)``.

They agree at every step from step 0 to 1e-9 (measured: η and ν <= 4.3e-14, thruster outputs <= 1.0e-12 at
<= 500 N (milliAmpere) and <= 8.7e-11 at <= 2e5 N (Clipper), i.e. a few ulps; azimuth angles exactly), and **bit
for bit** when Berth is handed libcosim's own (t, h): libcosim keeps time in integer ns and gives the FMUs
t_k = k·Δ/1e9 and h_k = t_{k+1} - t_k, which is 0.1 only to within an ulp (e.g. 0.3 - 0.2 = 0.09999999999999998);
that is the whole difference. Both masters do the same things in the same places: the connected inputs of step k
are the outputs after step k-1 (libcosim transfers them after each step, Berth reads them from its cache before
it), so a connection delays by one step in both, and the override manipulator's commands reach the thrusters in
the step they are set for, as ``set_inputs`` does.

**Initial values through connections** (``test_initial_values_through_connections``): before step 0 libcosim's
fixed-step algorithm runs N rounds (N = the number of FMUs and functions) of set inputs / get outputs in
initialization mode, each followed by a transfer of every output to the inputs it is connected to, then leaves
initialization mode and transfers once more; Berth does the same (one round per component). It matters where an
FMU computes an output in initialization mode from a connected input: in the milliAmpere system the Environment's
wind load (from the connected hull ``psi``, ``u``, ``v``) reaches ``hull.X_ext..N_ext`` in step 0. The pythonfmu
hull (what ``build_systems`` uses where gcc builds no native FMU) reports x0, y0, ψ0 as soon as they are set, so
both masters hand the hull the wind at its true heading in step 0; the native hull reports its outputs' start
values (ψ = 0) until it leaves initialization mode, so both hand it the wind at heading 0. Either way they agree.
Before Berth exchanged values at initialization, the pythonfmu-hull system differed from libcosim in step 0
((-15.45, 0, 0) N against (-12.75, 18.69, 19.28)) and the hulls stayed 3.8e-2 m apart.

(Both hull builds declare x, y, ψ, u, v, r ``initial="exact"`` with start 0 and no InitialUnknowns, yet report
x0, y0, ψ0, u0, v0, r0 after initialization; the native build is true to that declaration only until it leaves
initialization mode, the pythonfmu build not at all once x0.. are set.)

**SSP**: libcosimpy reads SSP (``CosimExecution.from_ssp_file``: an ``.ssp`` archive, a folder holding
``SystemStructure.ssd``, or the ``.ssd`` itself). Its loader requires each end of a connection to be a
``<Connector>`` the component declares ("No connector named: 'f1' in Component 'thrusters'!"), so the shipped
files declare them all (Berth does not require declarations; it checks those that are there). libcosim runs the
shipped SSD – from the folder, the ``.ssd`` and an ``.ssp`` – bit for bit as its OSP run, parameter bindings
included, and Berth's run of the shipped ``.ssp`` is bit for bit its run of the OSP file.

libcosimpy reads FMI 1.0/2.0 only; the systems are FMI 2.0.
"""
from __future__ import annotations

import math
import shutil
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest

from fmus.params import load_vessel
from plant.system import MasterOptions, SystemPlant

pytestmark = pytest.mark.integration

try:
    from libcosimpy._internal import get_last_error_message
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
except (ImportError, OSError) as exc:  # OSError: libcosimc.so present but not loadable
    pytest.skip(f"libcosimpy (OSP's libcosim) cannot be imported: {exc!r}; `pip install libcosimpy` to run "
                "the libcosim system tests", allow_module_level=True)

DT = 0.1
STEP_NS = 100_000_000
TOLERANCE = 1e-9
HULL = ("x", "y", "psi", "u", "v", "r")
EXT = ("X_ext", "Y_ext", "N_ext")
WIND = ("X_wind", "Y_wind", "N_wind")


def ma_command(k: int) -> list[float]:
    """milliAmpere thruster force commands (N): varying, beyond the 500 N limit and the rate limit at times."""
    t = k * DT
    return [400.0 * math.sin(0.2 * t) + 300.0, 250.0 * math.cos(0.13 * t), 450.0 * math.cos(0.1 * t),
            -300.0 * math.sin(0.17 * t) + (200.0 if k % 50 < 25 else 0.0)]


def nc_command(k: int) -> list[float]:
    """Northern Clipper forces (N, beyond f_max and the rate limit) and azimuth angles (rad, in steps)."""
    t = k * DT
    return [1.5e5 + 1e5 * math.sin(0.05 * t), 2.5e5 * abs(math.cos(0.07 * t)), 1.2e5 * math.sin(0.1 * t),
            [0.3, 3.0, -1.5, 4.4, -2.9][(k // 60) % 5], [-0.3, -3.0, 1.5, -4.4, 2.9][(k // 70) % 5]]


# name -> (vessel, start pose (x0, y0, psi0), commands, steps). The milliAmpere system runs 70 s, past the
# Environment's current step at 60 s (an event at a time the two masters reach with different round-off).
SYSTEMS = {
    "clipper_thrusters": ("northern_clipper", (150.0, 80.0, -0.8), nc_command, 300),
    "milliampere_thrusters_wind": ("milliampere", (12.0, -4.0, 0.6), ma_command, 700),
}


def commands_of(vessel: str) -> tuple[str, ...]:
    return tuple(load_vessel(vessel).commands)


def nominal_step(k: int) -> tuple[float, float]:
    return k * DT, DT


def libcosim_step(k: int) -> tuple[float, float]:
    """libcosim's (t, h) of step k: integer ns, handed to the FMUs as doubles."""
    t0, t1 = k * STEP_NS / 1e9, (k + 1) * STEP_NS / 1e9
    return t0, t1 - t0


# -- the two masters ------------------------------------------------------------------------------------------

def run_libcosim(execution: CosimExecution, commands: tuple[str, ...], pose, command, n: int,
                 read: dict[str, tuple[str, ...]]) -> dict[str, np.ndarray]:
    """Step ``execution`` n times: the start pose as hull initial values, ``command(k)`` through an override
    manipulator on ``thrusters.<cmd>_cmd`` before step k, ``read`` (component -> variables) from a last-value
    observer after it. Returns component -> array (n, variables)."""
    index = {s.name.decode(): s.index for s in execution.slave_infos()}
    refs = {c: {v.name.decode(): v.reference for v in execution.slave_variables(i)} for c, i in index.items()}
    observer = CosimObserver.create_last_value()
    manipulator = CosimManipulator.create_override()
    assert execution.add_observer(observer) and execution.add_manipulator(manipulator)
    for var, value in zip(("x0", "y0", "psi0"), pose):
        assert execution.real_initial_value(index["hull"], refs["hull"][var], value), var
    cmd_refs = [refs["thrusters"][f"{c}_cmd"] for c in commands]
    read_refs = {c: [refs[c][v] for v in names] for c, names in read.items()}
    rows: dict[str, list] = {c: [] for c in read}
    for k in range(n):
        assert manipulator.slave_real_values(index["thrusters"], cmd_refs, command(k)), f"override at step {k}"
        assert execution.step(), f"libcosim step {k} failed"
        for c in read:
            rows[c].append(observer.last_real_values(index[c], read_refs[c]))
    assert execution.status().current_time == n * STEP_NS
    return {c: np.array(r) for c, r in rows.items()}


def run_berth(path: Path, commands: tuple[str, ...], pose, command, n: int, extras: tuple[str, ...],
              steps=nominal_step) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
    """Step Berth's SystemPlant (Jacobi) on ``path`` n times: η ν (n, 6), the extra outputs ``extras``
    (component.variable) (n, len(extras)), and the extras after setup (before step 0)."""
    plant = SystemPlant(path, commands, ports={c: f"thrusters.{c}_cmd" for c in commands},
                        master=MasterOptions("jacobi"))
    try:
        assert plant.interface.commands == commands
        plant.setup(dict(zip(("x0", "y0", "psi0"), pose)))
        initial = dict(plant.outputs().extras)
        eta_nu, extra = [], []
        for k in range(n):
            plant.set_inputs(command(k))
            plant.do_step(*steps(k))
            out = plant.outputs()
            eta_nu.append([*out.eta, *out.nu])
            extra.append([out.extras[e] for e in extras])
    finally:
        plant.close()
    return np.array(eta_nu), np.array(extra), initial


def worst(a: np.ndarray, b: np.ndarray) -> float:
    assert a.shape == b.shape
    return float(np.max(np.abs(a - b)))


def first_difference(a: np.ndarray, b: np.ndarray, names: tuple[str, ...]) -> str:
    bad = np.argwhere(np.abs(a - b) > TOLERANCE)
    if not len(bad):
        return "none"
    k, j = bad[0]
    return f"step {k}, {names[j]}: libcosim {a[k, j]!r}, Berth {b[k, j]!r}"


# -- fixtures -------------------------------------------------------------------------------------------------

@pytest.fixture(scope="module", autouse=True)
def quiet_libcosim():
    log_output_level(CosimLogLevel.ERROR)


@pytest.fixture(scope="module")
def systems(fmu_dir) -> Path:
    return fmu_dir / "systems"


def native_hull(folder: Path) -> bool:
    """True if the system's hull FMU is the compiled C build (its model description says which tool)."""
    md = fmpy.read_model_description(str(folder / "resources" / "MilliAmpere.fmu"))
    return "pythonfmu" not in (md.generationTool or "").lower()


# -- 1. Berth's Jacobi master = libcosim's fixed-step algorithm, on the OSP files -------------------------------

@pytest.mark.parametrize("name", list(SYSTEMS))
def test_berth_jacobi_master_agrees_with_libcosim(systems, name):
    """η, ν and the thruster outputs within 1e-9 of libcosim at every step from step 0 (measured <= 4.3e-14 for
    η and ν, <= 8.7e-11 for the Clipper's 2e5 N forces), and bit-identical with libcosim's step sizes. The connections
    carried the thrusters' outputs to the hull with libcosim's one-step delay, and the trajectory left its start."""
    vessel, pose, command, n = SYSTEMS[name]
    commands = commands_of(vessel)
    folder = systems / name
    osp = folder / "OspSystemStructure.xml"
    thrust = tuple(f"thrusters.{c}" for c in commands)
    lc = run_libcosim(CosimExecution.from_osp_config_file(str(osp)), commands, pose, command, n,
                      {"hull": HULL + commands, "thrusters": commands})
    eta_nu, thrusters, _ = run_berth(osp, commands, pose, command, n, thrust)

    assert lc["hull"].shape == (n, len(HULL) + len(commands)) and np.all(np.isfinite(lc["hull"]))
    d_hull, d_thr = worst(lc["hull"][:, :6], eta_nu), worst(lc["thrusters"], thrusters)
    assert d_hull <= TOLERANCE, f"{name}: η ν differ by up to {d_hull:.3e}; first: " \
                                f"{first_difference(lc['hull'][:, :6], eta_nu, HULL)}"
    assert d_thr <= TOLERANCE, f"{name}: thruster outputs differ by up to {d_thr:.3e}; first: " \
                               f"{first_difference(lc['thrusters'], thrusters, thrust)}"

    eta_nu_ns, thrusters_ns, _ = run_berth(osp, commands, pose, command, n, thrust, steps=libcosim_step)
    assert np.array_equal(lc["hull"][:, :6], eta_nu_ns), \
        f"{name}: not bit-identical with libcosim's step sizes ({worst(lc['hull'][:, :6], eta_nu_ns):.3e})"
    assert np.array_equal(lc["thrusters"], thrusters_ns), \
        f"{name}: thruster outputs not bit-identical ({worst(lc['thrusters'], thrusters_ns):.3e})"

    # libcosim's hull inputs in step k are the thruster outputs after step k-1 (their start values in step 0)
    hull_in = lc["hull"][:, 6:]
    assert np.array_equal(hull_in[0], np.zeros(len(commands)))
    assert np.array_equal(hull_in[1:], lc["thrusters"][:-1])
    # the commands reached the thrusters and the hull moved
    assert np.all(np.ptp(thrusters, axis=0) > 0.1)
    assert np.hypot(*(eta_nu[0, :2] - pose[:2])) < 0.1
    assert np.hypot(*(eta_nu[-1, :2] - pose[:2])) > 1.0
    assert np.ptp(eta_nu[:, 5]) > 1e-4


def test_the_current_step_reaches_the_hull_in_both(systems):
    """The milliAmpere system's Environment steps the current at 60 s (0 -> 0.15 m/s): libcosim's hull sees it
    from the same step on as Berth's (the two masters' times differ in the last bits, 600·0.1 vs 60e9 ns)."""
    name = "milliampere_thrusters_wind"
    vessel, pose, command, n = SYSTEMS[name]
    commands = commands_of(vessel)
    osp = systems / name / "OspSystemStructure.xml"
    lc = run_libcosim(CosimExecution.from_osp_config_file(str(osp)), commands, pose, command, n,
                      {"hull": ("current_speed",), "env": ("current_speed",)})
    _, berth_env, _ = run_berth(osp, commands, pose, command, n, ("env.current_speed",))
    assert np.array_equal(lc["env"], berth_env)
    k_env = int(np.argmax(lc["env"][:, 0] > 0.0))  # the step after which the Environment gives the new current
    assert lc["env"][k_env, 0] == 0.15 and abs(libcosim_step(k_env + 1)[0] - 60.0) < 1e-9
    k_hull = int(np.argmax(lc["hull"][:, 0] > 0.0))
    assert k_hull == k_env + 1  # the hull steps with it in the next step (the connection's delay)


# -- 2. Initial values through connections ----------------------------------------------------------------------

@pytest.fixture(scope="module")
def pythonfmu_hull_system(fmu_dir, tmp_path_factory) -> Path:
    """milliampere_thrusters_wind with the pythonfmu hull (``<fmu_dir>/MilliAmpere.fmu``), the FMU the shipped
    system holds where no native build exists."""
    folder = tmp_path_factory.mktemp("pythonfmu_hull") / "milliampere_thrusters_wind"
    shutil.copytree(fmu_dir / "systems" / "milliampere_thrusters_wind", folder)
    shutil.copyfile(fmu_dir / "MilliAmpere.fmu", folder / "resources" / "MilliAmpere.fmu")
    assert not native_hull(folder)
    return folder / "OspSystemStructure.xml"


def test_initial_values_through_connections(systems, pythonfmu_hull_system):
    """Berth exchanges connected values in initialization mode as libcosim does: with the pythonfmu hull, which
    reports its initial heading ψ0 already in initialization mode, ψ0 reaches the Environment through hull.psi ->
    env.psi before step 0, so the wind the hull gets in step 0 is the wind at ψ0 in both masters, and the runs agree
    from step 0 (before Berth did this, its hull got the wind at ψ = 0 in step 0: (-15.45, 0, 0) N against
    libcosim's (-12.75, 18.69, 19.28), and the trajectories stayed 3.8e-2 m apart)."""
    name = "milliampere_thrusters_wind"
    vessel, pose, command, n = SYSTEMS[name]
    commands = commands_of(vessel)
    env_wind = tuple(f"env.{w}" for w in WIND)
    read = {"hull": HULL + EXT, "env": ("psi",) + WIND}
    for label, osp in (("pythonfmu", pythonfmu_hull_system), ("native", systems / name / "OspSystemStructure.xml")):
        if label == "native" and not native_hull(osp.parent):
            continue
        lc = run_libcosim(CosimExecution.from_osp_config_file(str(osp)), commands, pose, command, n, read)
        eta_nu, wind, initial = run_berth(osp, commands, pose, command, n, env_wind)
        berth_step0 = np.array([initial[w] for w in env_wind])  # what Berth's hull gets in step 0
        lc_step0 = lc["hull"][0, 6:]  # what libcosim's hull got in step 0 (its inputs, read after the step)
        assert np.array_equal(lc_step0, berth_step0), f"{label}: step-0 wind {berth_step0} vs libcosim {lc_step0}"
        if label == "pythonfmu":
            assert abs(berth_step0[1]) > 1.0  # the wind at ψ0 = 0.6 has a sway force; at ψ = 0 it has none
        d = worst(lc["hull"][:, :6], eta_nu)
        assert d <= TOLERANCE, f"{label}: {d:.3e}; first: {first_difference(lc['hull'][:, :6], eta_nu, HULL)}"


# -- 3. The SSP form in libcosim --------------------------------------------------------------------------------

SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"


def ssp_archive(folder: Path, archive: Path) -> Path:
    with zipfile.ZipFile(archive, "w", zipfile.ZIP_STORED) as z:
        z.write(folder / "SystemStructure.ssd", "SystemStructure.ssd")
        for fmu in sorted((folder / "resources").glob("*.fmu")):
            z.write(fmu, f"resources/{fmu.name}")
    return archive


def from_ssp(path: Path) -> CosimExecution:
    try:
        return CosimExecution.from_ssp_file(str(path), STEP_NS)
    except AssertionError:
        raise AssertionError(f"libcosim cannot load {path}: {get_last_error_message()}") from None


@pytest.mark.parametrize("name", list(SYSTEMS))
def test_libcosim_runs_the_ssd_as_its_osp_file(systems, tmp_path, name):
    """The shipped SSD (it declares every connection end as a component <Connector>, which libcosim's SSP loader
    requires; Berth checks the declarations that are there), loaded by libcosim from the folder, the .ssd file and an .ssp
    archive, steps bit for bit as libcosim's run of the OspSystemStructure.xml (the parameter bindings reach the
    FMUs as the OSP initial values do); and Berth's run of the shipped .ssp is bit for bit its run of the OSP
    file."""
    vessel, pose, command, n = SYSTEMS[name]
    commands = commands_of(vessel)
    read = {"hull": HULL, "thrusters": commands}
    folder = systems / name
    osp = run_libcosim(CosimExecution.from_osp_config_file(str(systems / name / "OspSystemStructure.xml")),
                       commands, pose, command, n, read)
    archive = ssp_archive(folder, tmp_path / f"{name}.ssp")
    for path in (folder, folder / "SystemStructure.ssd", archive):
        ssp = run_libcosim(from_ssp(path), commands, pose, command, n, read)
        for c in read:
            assert np.array_equal(ssp[c], osp[c]), f"{path}: {c} differs from the OSP run by {worst(ssp[c], osp[c])}"

    thrust = tuple(f"thrusters.{c}" for c in commands)
    osp_b = run_berth(systems / name / "OspSystemStructure.xml", commands, pose, command, n, thrust)
    ssp_b = run_berth(systems / f"{name}.ssp", commands, pose, command, n, thrust)
    assert np.array_equal(osp_b[0], ssp_b[0]) and np.array_equal(osp_b[1], ssp_b[1])
