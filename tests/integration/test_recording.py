"""The recording of a run, read back (rerun.chunk.RrdReader): the north-up map, hull snapshots at the interval,
obstacles by kind (known, hidden until seen, moving) with the planner's predictions, the panels' units, the
solver statistics and the events' levels. One run of the partial-map harbor from 40 m off the quay, where the
patrol boat is in sensor range at once (method A, moving obstacles predicted), 30 s of sim time."""
from __future__ import annotations

import math

import numpy as np
import pytest

from _berth import ROOT, explain, read_recording, run_once, trajectory, write_scenario

pytestmark = pytest.mark.integration

PARTIAL = ROOT / "scenarios" / "milliampere_partial_map.toml"


@pytest.fixture(scope="module")
def run(tmp_path_factory, fmu_dir):
    base = tmp_path_factory.mktemp("recording")
    sc = write_scenario(base / "near.toml", PARTIAL, {"pose = [110.0, 35.0, 3.14159]": "pose = [40.0, 35.0, 3.14159]"})
    r = run_once(base, sc, fmu_dir=fmu_dir, dynamic_obstacles="predict", max_time_s=30.0)
    assert r.exit_code == 1 and r.exit_reason == "time_limit", explain(r)
    return r, read_recording(r.recording), trajectory(r.run_dir)


def rows(rec, entity: str, column: str) -> list[tuple[float | None, object]]:
    """(sim time in s, or None for static data; the cell) of every row of ``entity`` with ``column``."""
    out = []
    for b in rec[entity]:
        if column not in b.schema.names:
            continue
        ts = (b.column("sim_time").cast("int64").to_pylist() if "sim_time" in b.schema.names
              else [None] * b.num_rows)
        for t, v in zip(ts, b.column(column).to_pylist()):
            if v is not None:
                out.append((None if t is None else t / 1e9, v))
    return sorted(out, key=lambda r: (-1 if r[0] is None else r[0]))


def rgba(color) -> int:
    return int.from_bytes(bytes([*color, 255]), "big")


def test_the_map_is_north_up_through_one_transform_on_world(run):
    from messages.recording import NORTH_UP

    _, rec, _ = run
    (t, flat), = rows(rec, "/world", "Transform3D:mat3x3")
    assert t is None  # static: once for the whole run
    m = np.asarray(flat[0]).reshape(3, 3, order="F")  # Rerun stores the matrix by columns
    assert m == pytest.approx(np.asarray(NORTH_UP))
    assert m @ [1, 0, 0] == pytest.approx([0, -1, 0]) and m @ [0, 1, 0] == pytest.approx([1, 0, 0])
    spatial = [k for k in rec if any(c.startswith(("LineStrips2D:", "Points2D:", "Arrows2D:"))
                                     for b in rec[k] for c in b.schema.names)]
    assert spatial and all(k.startswith("/world/") for k in spatial)  # everything on the map is under the transform


def test_hull_snapshots_every_10_s_stay_on_the_map(run):
    from fmus.params import load_vessel
    from orchestrator.metrics import hull_vertices

    r, rec, traj = run
    snaps = sorted(k for k in rec if k.startswith("/world/vessel/snapshots/"))
    assert [k.rsplit("/", 1)[1] for k in snaps] == ["000000", "000010", "000020", "000030"]
    hull = load_vessel("milliampere").hull
    for k in snaps:
        (t, strip), = rows(rec, k, "LineStrips2D:strips")
        row = next(x for x in traj if abs(float(x["t"]) - t) < 1e-9)
        want = hull_vertices(np.array([[float(row["x"]), float(row["y"]), float(row["psi"])]]), hull)[0]
        assert np.asarray(strip[0])[:-1] == pytest.approx(want, abs=1e-3)  # the hull at that instant, closed


def test_obstacles_by_kind_hidden_drawn_otherwise_until_seen(run):
    from messages.recording import COLORS

    r, rec, traj = run
    for i in (0, 1):
        (t, _), = rows(rec, f"/world/obstacles/known/{i}", "LineStrips2D:strips")
        assert t is None
    colors = rows(rec, "/world/obstacles/hidden/2", "LineStrips2D:colors")
    seen = [e for e in r.events_of("detection") if e.data["obstacle"] == 2]
    assert len(seen) == 1
    assert [(t, c) for t, c in colors] == [(0.0, [rgba(COLORS["hidden"])]), (seen[0].t, [rgba(COLORS["seen"])])]
    moving = rows(rec, "/world/obstacles/moving/3", "LineStrips2D:strips")
    assert len([t for t, _ in moving if t is not None]) == len(traj)  # its ground truth at every step
    assert "/world/obstacles/3" not in rec


def test_the_planner_s_predicted_ellipses_of_the_moving_boat(run):
    r, rec, _ = run
    plan_times = {t for t, _ in rows(rec, "/planner/solve/time_s", "Scalars:scalars")}
    ellipses = rows(rec, "/world/prediction/3/ellipses", "LineStrips2D:strips")
    assert ellipses and all(t in plan_times for t, _ in ellipses)
    t0, strips = ellipses[0]
    assert len(strips) >= 2  # outlines along the horizon
    centres = rows(rec, "/world/prediction/3/centres", "LineStrips2D:strips")
    assert [t for t, _ in centres] == [t for t, _ in ellipses]
    path = np.asarray(centres[0][1][0])
    assert abs(path[-1, 1] - path[0, 1]) > 1.0 and path[-1, 0] == pytest.approx(path[0, 0], abs=1e-3)  # east-west


def test_solver_statistics_and_status(run):
    r, rec, _ = run
    plans = len(rows(rec, "/planner/solve/time_s", "Scalars:scalars"))
    assert plans >= 3
    for name in ("iterations", "success", "failures"):
        assert len(rows(rec, f"/planner/solve/{name}", "Scalars:scalars")) == plans
    status = rows(rec, "/planner/solve/status", "TextLog:text")
    levels = rows(rec, "/planner/solve/status", "TextLog:level")
    assert len(status) == plans and all(s[0].startswith("plan ") for _, s in status)
    success = [v[0] for _, v in rows(rec, "/planner/solve/success", "Scalars:scalars")]
    assert [lv[0] == "INFO" for _, lv in levels] == [s == 1.0 for s in success]  # a failed solve is a warning
    failures = [v[0] for _, v in rows(rec, "/planner/solve/failures", "Scalars:scalars")]
    assert failures[-1] == r.summary["planner"]["failures"]


def test_panels_in_one_unit_each_heading_deg_and_yaw_rate_deg_s(run):
    _, rec, traj = run
    psi = dict((t, v[0]) for t, v in rows(rec, "/plots/eta/psi_deg", "Scalars:scalars"))
    r = dict((t, v[0]) for t, v in rows(rec, "/plots/nu/r_deg_s", "Scalars:scalars"))
    assert len(psi) == len(r) == len(traj)
    for row in traj[::50]:
        t = float(row["t"])
        assert psi[t] == pytest.approx(math.degrees(float(row["psi"])), abs=1e-9)
        assert r[t] == pytest.approx(math.degrees(float(row["r"])), abs=1e-9)
    assert "/plots/eta/psi" not in rec and "/plots/nu/r" not in rec
    for axis in ("X", "Y", "N"):  # τ desired and achieved, named apart for their shared panel
        names = {v[0] for _, v in rows(rec, f"/controller/tau/{axis}", "SeriesLines:names")}
        assert names == {f"{axis} desired"}
        achieved = {v[0] for _, v in rows(rec, f"/controller/tau_achieved/{axis}", "SeriesLines:names")}
        assert achieved == {f"{axis} achieved"}


def test_events_with_levels(run):
    r, rec, _ = run
    batches = rec["/events"]
    texts = [s for b in batches for s in b.column("TextLog:text").to_pylist()]
    levels = [lv for b in batches for lv in b.column("TextLog:level").to_pylist()]
    by_kind = {s[0].split("] ", 1)[1].split(":", 1)[0]: lv[0] for s, lv in zip(texts, levels)}
    assert by_kind["time_limit"] == "WARN" and by_kind["detection"] == "INFO" and by_kind["run_started"] == "INFO"
    assert len(texts) == len(r.summary["events"])
