"""Memory flat in run length (issue 15): the orchestrator's summary figures, counted chunk by chunk as the run
flushes, are those of the whole trajectory; its per-step stores hold no more than the flush window; the
trajectory.csv it finishes from its journal, and the one a post-mortem finishes from a dead orchestrator's
journal, are the whole trajectory."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import Polygon

from fmus.params import load_vessel
from messages.scenario import ObstacleConfig, load_scenario
from messages.types import ThrusterCommand, VesselState
from orchestrator.metrics import ErrorStats, MinClearance, clearance

ROOT = Path(__file__).resolve().parents[2]
HOLD = ROOT / "scenarios" / "milliampere_station_keeping.toml"
HULL = load_vessel("milliampere").hull
HARBOR = Polygon([(0, 0), (100, 0), (100, 60), (0, 60)])


def _whole(times, eta, obstacles):
    """What the summary took before issue 15: ``clearance`` over the whole trajectory, its first minimum."""
    values, what = clearance(times, eta, HULL, HARBOR, obstacles)
    i = int(np.argmin(values))
    return float(values[i]), float(times[i]), what[i], i


def _chunked(times, eta, obstacles, bounds):
    acc = MinClearance(HULL, HARBOR, obstacles)
    for lo, hi in zip(bounds[:-1], bounds[1:]):
        acc.update(times[lo:hi], eta[lo:hi])
    assert acc.samples == len(times)
    return acc.value, acc.t, acc.against


def _splits(n: int, rng) -> list[list[int]]:
    """Chunk boundaries: one sample a chunk, 7, 100 (a run's 10 s at 0.1 s), random, and one chunk."""
    fixed = [list(range(0, n, size)) + [n] for size in (1, 7, 100)]
    cuts = sorted(set(rng.integers(1, n, size=25).tolist()))
    return fixed + [[0, *cuts, n], [0, n]]


def _there_and_back(n: int) -> np.ndarray:
    """At rest at (50, 30), then out towards the east shore past an obstacle, back, and out again on the very same
    poses: the least clearance is reached at the same pose three times, the first past the first 100 samples."""
    leg = np.linspace(0, 1, (n - 150) // 3)
    s = np.concatenate([np.zeros(n - 3 * len(leg)), leg, leg[::-1], leg])
    return np.column_stack([50.0 + 4.0 * s, 30.0 + 27.0 * s, 0.3 + 1.2 * s])


def test_the_least_clearance_in_chunks_is_the_first_least_of_the_whole_trajectory():
    """Static obstacles, the least clearance reached twice at the same pose: every chunking gives the value, the
    time of the first of the two (not the second) and what it was against, as the whole does."""
    obstacles = (ObstacleConfig(polygon=((55, 40), (60, 40), (60, 45), (55, 45))),
                 ObstacleConfig(polygon=((20, 5), (25, 5), (25, 10), (20, 10))))
    n = 800
    eta = _there_and_back(n)
    times = np.arange(n) * 0.1
    value, t, against, i = _whole(times, eta, obstacles)
    values, _ = clearance(times, eta, HULL, HARBOR, obstacles)
    assert np.count_nonzero(values == value) >= 3 and i > 100  # ties, past the first chunk of 100
    for bounds in _splits(n, np.random.default_rng(3)):
        assert _chunked(times, eta, obstacles, bounds) == (value, t, against), bounds


def test_the_least_clearance_against_a_moving_obstacle_in_chunks_is_that_of_the_whole():
    """A moving obstacle crossing the path (placed at each sample's own time) and the hull touching it: negative
    clearance mid-run, the same from every chunking."""
    mover = ObstacleConfig(polygon=((60, 0), (64, 0), (64, 4), (60, 4)), kind="moving", velocity=(-0.2, 0.5))
    n = 1200
    times = np.arange(n) * 0.1
    eta = np.column_stack([np.full(n, 55.0), 5.0 + 40.0 * np.arange(n) / n, np.full(n, 1.57)])
    value, t, against, i = _whole(times, eta, (mover,))
    assert value < 0 and against == "obstacle[0]" and 100 < i < n - 100
    for bounds in _splits(n, np.random.default_rng(5)):
        assert _chunked(times, eta, (mover,), bounds) == (value, t, against), bounds


def test_error_statistics_in_chunks_equal_those_of_all_errors():
    """The observer's RMS per component to within rounding (exactly for one chunk), its largest magnitude exactly."""
    rng = np.random.default_rng(11)
    err = rng.normal(scale=[0.05, 0.02, 0.004], size=(5000, 3))
    err[3217, 1] = -0.9  # the largest magnitude, negative, in a late chunk
    rms = {n: float(np.sqrt(np.mean(err[:, j] ** 2))) for j, n in enumerate("uvr")}
    big = {n: float(np.max(np.abs(err[:, j]))) for j, n in enumerate("uvr")}
    for bounds in _splits(len(err), rng):
        stats = ErrorStats(("u", "v", "r"))
        for lo, hi in zip(bounds[:-1], bounds[1:]):
            stats.update(err[lo:hi])
        assert stats.count == len(err)
        assert stats.max_abs() == big
        got = stats.rms()
        if len(bounds) == 2:
            assert got == rms
        assert got == pytest.approx(rms, rel=1e-13, abs=0)
    assert ErrorStats().rms() is None and ErrorStats().max_abs() is None


# ---------------------------------------------------------------------------------------------------------
# The run's series, fed as the loop feeds them
# ---------------------------------------------------------------------------------------------------------
def _trajectory(n: int, h: float = 0.1):
    """A synthetic station-keeping run: t, eta (n, 3), nu (n, 3), commands (n - 1, 4); it swings towards the
    south shore in its middle (the least clearance there, far from the first and the last chunk)."""
    t = np.arange(n) * h
    s = np.sin(np.pi * np.arange(n) / (n - 1)) ** 4
    eta = np.column_stack([50.0 - 44.0 * s + 0.3 * np.sin(0.05 * t), 28.0 + 2.0 * np.cos(0.02 * t),
                           0.4 * np.sin(0.01 * t)])
    nu = np.column_stack([0.1 * np.cos(0.05 * t), 0.05 * np.sin(0.03 * t), 0.01 * np.cos(0.07 * t)])
    u = np.column_stack([100 * np.sin(0.1 * t), 50 * np.cos(0.1 * t), -100 * np.sin(0.2 * t), 20 * np.cos(t)])[:-1]
    return t, eta, nu, u


def _make_run(tmp_path: Path, postmortem: bool = False):
    from orchestrator.remote_plant import RemotePlant
    from orchestrator.run import RunOptions, _Run

    sc = load_scenario(HOLD)
    r = _Run(sc, RunOptions(scenario=sc), "unit-stream", tmp_path, postmortem=postmortem)
    r.plant = RemotePlant(sc, tmp_path / "plant.fmu", None)
    return r


def _step(r, k: int, t, eta, nu, u=None) -> None:
    """One step of ``_Run.loop``'s bookkeeping: state k recorded, then (if the run goes on) its command applied
    and journaled."""
    r.record_state(VesselState(step=k, t=float(t[k]), eta=tuple(map(float, eta[k])), nu=None),
                   tuple(map(float, nu[k])))
    if u is not None:
        r.series.u.append([float(v) for v in u[k]])
        r.journal.row(r.series, k)
        r.k = k + 1


def _csv(t, eta, nu, u) -> str:
    """trajectory.csv as ``write_trajectory`` wrote it from memory before issue 15."""
    lines = ["t,x,y,psi,u,v,r,fx1,fy1,fx2,fy2\n"]
    for k in range(len(t)):
        cmd = ",".join(repr(float(v)) for v in u[k]) if k < len(u) else ",,,"
        lines.append(",".join(repr(float(x)) for x in (t[k], *eta[k], *nu[k])) + "," + cmd + "\n")
    return "".join(lines)


@pytest.fixture
def run(tmp_path):
    r = _make_run(tmp_path)
    yield r
    r.journal.close()
    r.recorder.close()


def test_a_long_run_keeps_the_flush_window_only_and_its_summary_is_that_of_the_whole(run, tmp_path):
    """5000 steps (50 flushes): the series, the commands and the estimates never hold more than two flush windows
    and KEPT_STEPS; the summary's least clearance, final errors and observer figures are those of the whole
    trajectory; trajectory.csv, finished from the journal, is the one written from memory before."""
    from orchestrator.run import KEPT_STEPS

    n = 5000
    t, eta, nu, u = _trajectory(n)
    rng = np.random.default_rng(1)
    est = nu + rng.normal(scale=0.01, size=nu.shape)
    window = int(round(run.recorder.flush_every_s / run.h))
    bound = 2 * window + KEPT_STEPS
    kept = []
    for k in range(n):
        _step(run, k, t, eta, nu, u if k < n - 1 else None)
        if k >= 3:  # estimates come late, three steps after their state
            run.estimates[k - 3] = tuple(est[k - 3])
        s = run.series
        kept.append(max(len(s.t.items), len(s.eta.items), len(s.nu.items), len(s.u.items), len(run.estimates)))
        assert len(s.t) == k + 1 and len(s.u) == min(k + 1, n - 1)
    for k in range(n - 3, n):
        run.estimates[k] = tuple(est[k])
    assert max(kept) <= bound < n // 10, max(kept)
    assert run.series.t.base > n - bound  # dropped as it went
    with pytest.raises(IndexError):
        run.series.eta[0]

    run.flush_series()
    summary = run.summary(1.0)
    value, tmin, against, i = _whole(t, eta, ())
    assert 0.3 * n < i < 0.7 * n
    assert (summary["min_clearance_m"], summary["min_clearance_t_s"], summary["min_clearance_against"]) == (
        value, tmin, against)
    assert summary["final_position_error_m"] == math.hypot(eta[-1, 0] - 50.0, eta[-1, 1] - 28.0)
    assert summary["final_heading_error_deg"] == abs(math.degrees((eta[-1, 2] + math.pi) % (2 * math.pi) - math.pi))
    assert summary["final_speed_m_s"] == math.hypot(nu[-1, 0], nu[-1, 1])
    assert summary["steps"] == n - 1 and not summary["collided"]
    err = est - nu
    assert run.observer.count == n and run.late_estimates == 0 and not run.estimates
    assert run.observer.max_abs() == {c: float(np.max(np.abs(err[:, j]))) for j, c in enumerate("uvr")}
    assert run.observer.rms() == pytest.approx({c: float(np.sqrt(np.mean(err[:, j] ** 2)))
                                                for j, c in enumerate("uvr")}, rel=1e-13, abs=0)

    run.journal.finish(run.series)
    run.journal.close()
    assert (tmp_path / "trajectory.csv").read_text() == _csv(t, eta, nu, u)
    assert run.journal.rows == n


def _cmd(step, values):
    return ThrusterCommand(step=step, t=step * 0.1, values=dict(zip(("fx1", "fy1", "fx2", "fy2"), map(float, values))))


def test_a_repeat_or_an_estimate_kept_steps_late_still_finds_its_step(run):
    """With a flush window (2 s, 20 steps) shorter than KEPT_STEPS: a repeat of any of the last KEPT_STEPS
    commands is silent and an estimate that comes 60 steps late is paired; a command for a step too long ago to
    compare is ignored as a wrong step, saying so."""
    from orchestrator.run import KEPT_STEPS

    run.recorder.flush_every_s = 2.0
    n, late = 1000, 60
    t, eta, nu, u = _trajectory(n)
    for k in range(n - 1):
        _step(run, k, t, eta, nu, u)
        if k >= late:
            run.estimates[k - late] = tuple(nu[k - late] + 0.01)
        assert len(run.series.u) - run.series.u.base >= min(k + 1, KEPT_STEPS)
    base = run.series.u.base
    assert 0 < base <= n - 1 - KEPT_STEPS
    assert run.observer.count > n - 2 * late and run.late_estimates == 0
    assert run._handle(("command", _cmd(n - 1 - KEPT_STEPS, u[n - 1 - KEPT_STEPS])), awaited=n - 1) is None
    assert run._handle(("command", _cmd(base, u[base])), awaited=n - 1) is None
    assert not run.ignored.counts
    assert run._handle(("command", _cmd(base - 1, u[base - 1])), awaited=n - 1) is None
    assert run.ignored.counts == {"wrong_step": 1}
    (ev,) = [e for e in run.events if e["kind"] == "bad_message"]
    assert f"step {base - 1} was applied {n - base} steps ago (too long ago to compare)" in ev["message"]


def _dead_orchestrator(tmp_path: Path, rows: int) -> tuple[np.ndarray, ...]:
    """The journal of an orchestrator killed while it wrote row ``rows`` (cut short), with its recording segments
    and RECORDED as it left them; returns the rows it completed (each with its command)."""
    r = _make_run(tmp_path)
    t, eta, nu, u = _trajectory(rows + 2)
    for k in range(rows):
        _step(r, k, t, eta, nu, u)
    r.journal.close()
    with open(tmp_path / "trajectory.csv", "a") as fh:
        fh.write("123.4,5")  # the row it was writing
    return t[:rows], eta[:rows], nu[:rows], u[:rows]


def test_the_post_mortem_reads_a_journal_row_by_row_and_finishes_it(tmp_path):
    """A post-mortem's replay of 4000 rows keeps a bounded tail of them, counts them all into the summary, and
    leaves trajectory.csv with the complete rows only."""
    from orchestrator.run import KEPT_STEPS, RECORDED, REPLAY_CHUNK

    t, eta, nu, u = _dead_orchestrator(tmp_path, 4090)
    recorded = int((tmp_path / "parts" / RECORDED).read_text())
    assert 0 < recorded <= len(t) - 20  # rows to record from the journal
    r = _make_run(tmp_path, postmortem=True)
    s = r.series
    kept = []
    add = s.add

    def counting_add(*sample):
        add(*sample)
        kept.append(len(s.t.items))

    s.add = counting_add
    try:
        r.replay(tmp_path / "trajectory.csv", recorded)
        assert len(s.t) == len(t) and s.sent == recorded and s.t.base > 0
        window = int(round(r.recorder.flush_every_s / r.h))
        assert max(kept) <= REPLAY_CHUNK + KEPT_STEPS + 2 * window < len(t) // 2, max(kept)
        r.flush_series()
        summary = r.summary(1.0)
        value, tmin, against, _ = _whole(t, eta, ())
        assert (summary["min_clearance_m"], summary["min_clearance_t_s"], summary["min_clearance_against"]) == (
            value, tmin, against)
        r.journal.finish(s)
        assert (tmp_path / "trajectory.csv").read_text() == _csv(t, eta, nu, u)
    finally:
        r.journal.close()
        r.recorder.close()


def test_postmortem_writes_the_summary_and_trajectory_of_a_dead_orchestrator(tmp_path):
    """``postmortem`` end to end (the launcher's path after a segfault): the summary's figures are those of every
    complete row, trajectory.csv holds them, the recording holds what the dead one had not recorded."""
    from orchestrator.run import RunOptions, postmortem

    t, eta, nu, u = _dead_orchestrator(tmp_path, 2500)
    assert postmortem(RunOptions(scenario=load_scenario(HOLD)), "unit-stream", tmp_path, returncode=-11) == 3
    s = json.loads((tmp_path / "summary.json").read_text())
    value, tmin, against, _ = _whole(t, eta, ())
    assert (s["min_clearance_m"], s["min_clearance_t_s"], s["min_clearance_against"]) == (value, tmin, against)
    assert s["steps"] == len(t) - 1 and s["exit_reason"] == "plant_lost"
    assert s["final_position_error_m"] == math.hypot(eta[-1, 0] - 50.0, eta[-1, 1] - 28.0)
    assert (tmp_path / "trajectory.csv").read_text() == _csv(t, eta, nu, u)
    assert s["recording"]["path"] and not s["recording"]["unreadable_segments"]
