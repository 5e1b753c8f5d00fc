"""``berth compare``: the table of the runs' summaries (terminal, markdown, CSV) and the overlay of their tracks.

From the cached real runs of tests/unit/data (see test_figures.py for how they were made): the partial-map run
(method A, 45 s) and the open-harbor run (direct, 20 s), which are on different harbors, and copies of one run
under two names (the same harbor).
"""
from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from berth import compare
from berth.figures import load_run

DATA = Path(__file__).parent / "data"


@pytest.fixture
def runs(tmp_path, review_run) -> tuple[Path, Path]:
    a, b = tmp_path / "runs" / "partial", tmp_path / "runs" / "open"
    shutil.copytree(review_run, a)
    shutil.copytree(DATA / "review_run_open", b)
    return a, b


def _summary(d: Path) -> dict:
    return json.loads((d / "summary.json").read_text())


def test_table_csv_and_markdown_hold_the_runs_values(runs, tmp_path, capsys):
    a, b = runs
    out = tmp_path / "cmp"
    assert compare.main([str(a), str(b), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    sa, sb = _summary(a), _summary(b)
    with open(out / "compare.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["run"] for r in rows] == ["partial", "open"]
    for row, s in zip(rows, (sa, sb)):
        assert row["scenario"] == s["scenario"] and row["exit_reason"] == s["exit_reason"]
        assert row["method"] == s["planner"]["method"]
        assert float(row["min_clearance_m"]) == s["min_clearance_m"]
        assert float(row["real_time_factor"]) == s["real_time_factor"]
        assert float(row["solve_median_s"]) == s["planner"]["solve_time_s"]["median"]
        assert float(row["solve_p95_s"]) == s["planner"]["solve_time_s"]["p95"]
        assert int(row["solves"]) == s["planner"]["solves"] and int(row["failures"]) == s["planner"]["failures"]
        assert row["docked"] == str(s["docked"]) and row["collided"] == str(s["collided"])
        assert row["time_to_target_s"] == ("" if s["time_to_target_s"] is None else str(s["time_to_target_s"]))
        assert float(row["final_position_error_m"]) == s["final_position_error_m"]
    md = (out / "compare.md").read_text()
    # side by side: a row per figure, a column per run, the same cells on the terminal and in markdown
    for label, cells in (("min clearance (m)", [f"{sa['min_clearance_m']:.2f}", f"{sb['min_clearance_m']:.2f}"]),
                         ("solve time median (ms)", [f"{sa['planner']['solve_time_s']['median'] * 1e3:.0f}",
                                                     f"{sb['planner']['solve_time_s']['median'] * 1e3:.0f}"]),
                         ("exit reason", [sa["exit_reason"], sb["exit_reason"]]),
                         ("method", ["A", "direct"])):
        md_row = next(line for line in md.splitlines() if line.startswith(f"| {label} |"))
        assert md_row == f"| {label} | " + " | ".join(cells) + " |"
        term_row = next(line for line in printed.splitlines() if line.startswith(label))
        assert term_row.split()[-2:] == cells
    for name in ("compare.md", "compare.csv", "trajectories.png"):
        assert f"{name}: {out / name}" in printed


def test_different_harbors_are_said_and_each_outline_drawn(runs, tmp_path, capsys):
    a, b = runs
    out = tmp_path / "cmp"
    assert compare.main([str(a), str(b), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "different harbors" in printed and "partial; open" in printed
    assert "different harbors" in (out / "compare.md").read_text()
    ra, rb = load_run(a), load_run(b)
    import matplotlib.pyplot as plt

    fig = compare.figure_overlay([ra, rb], ["partial", "open"])
    ax = fig.axes[0]
    labels = {h.get_label() for h in ax.get_legend().legend_handles}
    assert {"harbor of partial", "harbor of open"} <= labels
    assert "DIFFERENT harbors" in ax.get_title()
    # both harbors inside the limits, north up
    both = np.vstack([ra.scenario.harbor.polygon, rb.scenario.harbor.polygon])
    assert ax.get_xlim()[0] <= both[:, 1].min() and ax.get_xlim()[1] >= both[:, 1].max()
    assert ax.get_ylim()[0] <= both[:, 0].min() and ax.get_ylim()[1] >= both[:, 0].max()
    tracks = [line for line in ax.get_lines() if line.get_label().startswith(("partial (A)", "open (direct)"))]
    assert len(tracks) == 2
    np.testing.assert_allclose(tracks[0].get_xdata(), ra.eta[:, 1])
    np.testing.assert_allclose(tracks[0].get_ydata(), ra.eta[:, 0])
    assert len({t.get_color() for t in tracks}) == 2  # a colour per run
    plt.close(fig)
    from test_figures import assert_not_blank

    assert_not_blank(out / "trajectories.png")


def test_the_same_harbor_once_and_runs_told_apart_by_their_folders(tmp_path, capsys, review_run):
    a, b = tmp_path / "x" / "run", tmp_path / "y" / "run"
    shutil.copytree(review_run, a)
    shutil.copytree(review_run, b)
    assert compare.main([str(a), str(b)]) == 0  # default --out: compare/ beside the runs
    printed = capsys.readouterr().out
    assert "different harbors" not in printed
    out = tmp_path / "compare"
    assert (out / "compare.csv").is_file() and (out / "trajectories.png").is_file()
    with open(out / "compare.csv") as fh:
        assert [r["run"] for r in csv.DictReader(fh)] == ["x/run", "y/run"]
    fig = compare.figure_overlay([load_run(a), load_run(b)], ["x/run", "y/run"])
    labels = {h.get_label() for h in fig.axes[0].get_legend().legend_handles}
    assert "harbor (water)" in labels and "obstacle (known)" in labels and not any("harbor of" in x for x in labels)


def test_bad_input_exits_2_naming_it(runs, tmp_path, capsys):
    a, b = runs
    assert compare.main([str(a)]) == 2
    assert "two or more run directories" in capsys.readouterr().err
    missing = tmp_path / "nowhere"
    assert compare.main([str(a), str(missing)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"berth compare: {missing}: no such run directory"
    (b / "trajectory.csv").unlink()
    assert compare.main([str(a), str(b)]) == 2
    assert f"{b}: no trajectory.csv" in capsys.readouterr().err
    blocker = tmp_path / "file"
    blocker.write_text("")
    shutil.copytree(DATA / "review_run_open", b, dirs_exist_ok=True)
    assert compare.main([str(a), str(b), "--out", str(blocker / "sub")]) == 2
    assert "cannot create" in capsys.readouterr().err


def test_missing_values_are_dashes_in_the_table():
    row = {c.key: None for c in compare.COLUMNS} | {"run": "r", "path": "p"}
    lines = compare.text_table([row]).splitlines()
    assert lines[0].split() == ["r"] and len(lines) == 2 + len(compare.COLUMNS)
    assert all(line.endswith("  –") for line in lines[2:])
