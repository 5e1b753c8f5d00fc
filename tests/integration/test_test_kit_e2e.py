"""The test kit end to end: the Python API runs real processes; the example suite (examples/hil) passes under
pytest and under pytest-xdist with its runs isolated; a miswired plant fails with a message that says what and
where, and keeps its run folder."""
from __future__ import annotations

import json
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import berth
from _berth import ROOT, berth as berth_cli

pytestmark = [pytest.mark.integration, pytest.mark.serial]

HIL = ROOT / "examples" / "hil"
SK = ROOT / "scenarios" / "milliampere_station_keeping.toml"


def _pytest(*args, cwd: Path = ROOT, timeout: float = 900) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


def test_api_run_gives_a_typed_result_and_a_folder_that_runs_again(fmu_dir, tmp_path):
    r = berth.run(SK, max_time_s=5.0, out_dir=tmp_path / "a", fmu_dir=fmu_dir, stdout=tmp_path / "a.log")
    assert (r.exit_code, r.exit_reason, r.reached, r.collided) == (1, "time_limit", False, False)
    tr = r.trajectory
    assert len(tr) == 51 and tr.eta.shape == (51, 3) and tr.t[-1] == pytest.approx(5.0)
    assert np.isfinite(tr.u[:-1]).all() and tr.command_names == ("fx1", "fy1", "fx2", "fy2")
    assert [e.kind for e in r.events][0] == "run_started" and r.events[-1].kind == "run_end"
    assert r.recording == tmp_path / "a" / "recording.rrd" and r.recording.stat().st_size > 0
    assert r.summary["scenario_file"] == str(SK) and r.sim_time_s == pytest.approx(5.0)
    assert r.min_clearance_m > 0 and r.figures()["real_time_factor"] > 0
    # the run folder's scenario.json runs the same run again, from the command line, bit for bit
    berth_cli("run", r.run_dir / "scenario.json", "--out", tmp_path / "b", fmu_dir=fmu_dir, check_rc=1)
    assert (tmp_path / "b" / "trajectory.csv").read_bytes() == (tmp_path / "a" / "trajectory.csv").read_bytes()


def test_api_raises_the_named_plant_error_the_command_line_reports(fmu_dir, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(f'[vessel]\nfmu = "{fmu_dir / "MilliAmpere.fmu"}"\n[vessel.ports]\nfx9 = "fx1"\n')
    with pytest.raises(berth.PlantConfigError, match=r"fx9.*fx1") as err:
        berth.run(SK, plant=bad, out_dir=tmp_path / "run", fmu_dir=fmu_dir, stdout=tmp_path / "run.log")
    cli = berth_cli("run", SK, "--fmu", bad, "--out", tmp_path / "cli", fmu_dir=fmu_dir, check_rc=2)
    assert str(err.value) in cli.stdout
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["exit_reason"] == "bad_fmu"


@pytest.mark.slow
def test_example_suite_passes_side_by_side_under_xdist_with_isolated_runs(tmp_path):
    junit = tmp_path / "junit.xml"
    res = _pytest(HIL, "-n", "2", "--berth-keep-runs", "--basetemp", tmp_path / "base", "--junitxml", junit)
    assert res.returncode == 0, res.stdout[-6000:] + res.stderr[-3000:]
    assert re.search(r"\b3 passed\b", res.stdout), res.stdout[-2000:]
    cases = ET.parse(junit).getroot().iter("testcase")
    props = {c.get("name"): {p.get("name"): p.get("value") for p in c.iter("property")} for c in cases}
    assert len(props) == 3
    for name, p in props.items():  # the run's figures land in JUnit XML
        assert p["berth.exit_reason"] == "docked" and float(p["berth.dock_time_s"]) > 100, (name, p)
        assert float(p["berth.min_clearance_m"]) > 0 and float(p["berth.solve_time_median_s"]) > 0
        assert p["berth.plant"] == "harbor_ferry"
    runs = [Path(p["berth.run_dir"]) for p in props.values()]
    summaries = [json.loads((d / "summary.json").read_text()) for d in runs]
    assert len({s["run_id"] for s in summaries}) == 3 and len(set(runs)) == 3
    endpoints = [re.search(r"endpoint (\S+),", (d / "console.log").read_text()).group(1) for d in runs]
    assert len(set(endpoints)) == 3, endpoints
    pids = [p["pid"] for s in summaries for p in s["participants"]]
    assert len(pids) == len(set(pids))
    # two ran at the same time: some pair of [start, end] wall intervals overlaps
    spans = sorted(((d / "scenario.json").stat().st_mtime, (d / "summary.json").stat().st_mtime) for d in runs)
    assert any(b[0] < a[1] for a, b in zip(spans, spans[1:])), spans
    for s in summaries:
        assert s["plant"]["model_name"] == "HarborFerry" and s["docked"] and not s["collided"]


@pytest.mark.slow
def test_miswired_plant_fails_saying_what_and_where_and_keeps_its_run(tmp_path):
    """The example's deliberately failing check, and the same plant swapped in for a whole session."""
    res = _pytest(HIL / "check_miswired_thruster.py", HIL / "test_harbor_ferry.py", "-k",
                  "miswired or default-milliampere_open_harbor", "--berth-plant", HIL / "harbor_ferry_miswired.toml",
                  "--basetemp", tmp_path / "base")
    out = res.stdout
    assert res.returncode == 1, out[-4000:]
    assert re.search(r"\b2 failed\b", out), out[-2000:]
    what = re.findall(r"^E +AssertionError: hull crossed into land \(the harbor boundary\) at t = ([\d.]+) s, "
                      r"vessel at x [\d.-]+ m, y [\d.-]+ m, heading \d+ deg", out, re.M)
    # ashore within two minutes, far inside the scenario's 500 s (the direct method by RTI, its default: 76 s; by
    # IPOPT before 60 s)
    assert len(what) == 2 and all(0 < float(t) < 120 for t in what), out[-4000:]
    kept = re.findall(r"run folder \(kept\): (\S+)", out)
    assert len(kept) == 2
    for d in map(Path, kept):
        s = json.loads((d / "summary.json").read_text())
        assert s["exit_reason"] == "collision" and s["collided"] and s["plant"]["model_name"] == "HarborFerryMiswired"
        assert (d / "recording.rrd").stat().st_size > 0
        assert f"rerun {d / 'recording.rrd'}" in out
    assert "berth: run folders of failed tests" in out
