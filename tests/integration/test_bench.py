"""berth bench end to end, kept short: two open milliAmpere harbors, method direct, 5 s of sim time per run.

The local engine writes one record per run to results.jsonl and a rerun skips them; the report's table.md,
table.csv and PNGs are written and not blank; a Dask LocalCluster (one worker) runs a key again with the same
record (the runs are lockstep); ``berth bench harbors`` draws the harbors.
"""
from __future__ import annotations

import csv
import json
import time

import numpy as np
import pytest

from berth.bench.__main__ import main
from berth.bench.runner import read_results

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.serial]

DETERMINISTIC = ("success", "docked", "collided", "exit_reason", "exit_code", "dock_time_s", "sim_time_s",
                 "path_length_m", "min_clearance_m", "min_clearance_against", "final_position_error_m",
                 "final_heading_error_deg", "solves", "failed_solves", "fallbacks", "attempt")


def _args(out, fmu_dir, *extra):
    return ["run", "--vessel", "milliampere", "--harbors", "2", "--classes", "open", "--methods", "direct",
            "--max-time", "5", "--fmu-dir", str(fmu_dir), "--out", str(out), *extra]


def _not_blank(path) -> None:
    from matplotlib.image import imread

    img = imread(path)
    assert img.shape[0] > 100 and img.shape[1] > 100
    assert float(np.var(img[..., :3])) > 1e-3, f"{path} looks blank"


@pytest.fixture(scope="module")
def sweep(tmp_path_factory, fmu_dir):
    out = tmp_path_factory.mktemp("bench") / "local"
    t0 = time.monotonic()
    assert main(_args(out, fmu_dir, "--workers", "2")) == 0
    return out, time.monotonic() - t0


def test_local_sweep_records_every_run_and_resumes(sweep, fmu_dir, capsys):
    out, _ = sweep
    rows = read_results(out)
    assert sorted((r["vessel"], r["class"], r["seed"], r["method"]) for r in rows) == \
        [("milliampere", "open", 0, "direct"), ("milliampere", "open", 1, "direct")]
    for r in rows:
        assert r["exit_reason"] == "time_limit" and r["sim_time_s"] == pytest.approx(5.0)
        assert not r["success"] and not r["collided"]
        assert r["path_length_m"] > 0.1 and r["min_clearance_m"] > 0
        assert r["min_clearance_m"] == pytest.approx(r["min_clearance_summary_m"], abs=1e-6)
        assert r["solves"] >= 1 and r["failed_solves"] == 0 and r["solve_time_median_s"] > 0
        assert r["wall_time_s"] > 0 and (out / "runs" / "milliampere" / f"open-{r['seed']}" / "direct" /
                                         "summary.json").is_file()
    lines = (out / "results.jsonl").read_text().splitlines()
    capsys.readouterr()
    t0 = time.monotonic()
    assert main(_args(out, fmu_dir, "--no-report")) == 0
    assert time.monotonic() - t0 < 10  # nothing ran
    assert "0 runs done, 2 already" in capsys.readouterr().out
    assert (out / "results.jsonl").read_text().splitlines() == lines


def test_report_tables_and_figures(sweep):
    out, _ = sweep
    md = (out / "table.md").read_text()
    assert "| milliampere | all | direct | 2 | 0 % (0/2) | 0 |" in md and "## open" in md
    with open(out / "table.csv") as fh:
        table = list(csv.DictReader(fh))
    assert [(t["class"], t["method"], t["runs"]) for t in table] == [("all", "direct", "2"), ("open", "direct", "2")]
    assert table[0]["exit_reasons"] == "time_limit 2" and float(table[0]["solve_median_s"]) > 0
    for name in ("table.png", "harbors.png"):
        _not_blank(out / name)


def test_dask_local_cluster_gives_the_same_records(sweep, fmu_dir, tmp_path):
    out, _ = sweep
    local = {r["seed"]: r for r in read_results(out)}
    dask_out = tmp_path / "dask"
    dask_out.mkdir()
    first = (out / "results.jsonl").read_text().splitlines()[0]
    (dask_out / "results.jsonl").write_text(first + "\n")  # one key done: the cluster runs the other
    assert main(_args(dask_out, fmu_dir, "--engine", "dask-local", "--workers", "1", "--no-report")) == 0
    rows = read_results(dask_out)
    assert len(rows) == 2
    new = rows[1]
    assert new["seed"] != json.loads(first)["seed"]
    assert {k: new.get(k) for k in DETERMINISTIC} == {k: local[new["seed"]].get(k) for k in DETERMINISTIC}


def test_harbors_command_draws_every_class(tmp_path):
    png = tmp_path / "harbors.png"
    assert main(["harbors", "--vessel", "northern_clipper", "--harbors", "5", "--out", str(png)]) == 0
    _not_blank(png)
