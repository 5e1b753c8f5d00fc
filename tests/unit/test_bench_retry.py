"""berth bench: a run lost to its own infrastructure (a participant's lease, a stall, a failed start) is run again
in a fresh folder, the lost one kept beside it; a planning outcome is never run again."""
from __future__ import annotations

from pathlib import Path

import pytest

from berth.bench import runner


def _script(monkeypatch, outcomes: list[str]):
    calls = []

    def fake(job):
        reason = outcomes[len(calls)]
        calls.append(reason)
        Path(job["run_dir"]).mkdir(parents=True, exist_ok=True)
        (Path(job["run_dir"]) / "summary.json").write_text(reason)
        return {"exit_reason": reason, "error": f"{reason} in call {len(calls)}"}

    monkeypatch.setattr(runner, "_run_once", fake)
    return calls


def test_a_lost_run_is_run_again_and_the_lost_folder_kept(monkeypatch, tmp_path):
    calls = _script(monkeypatch, ["participant_lost", "participant_stalled", "docked"])
    rec = runner.run_one({"run_dir": str(tmp_path / "A")})
    assert rec["exit_reason"] == "docked" and rec["retries"] == 2
    assert rec["retried_for"] == ["participant_lost in call 1", "participant_stalled in call 2"]
    assert len(calls) == 3
    assert (tmp_path / "A.lost-1" / "summary.json").read_text() == "participant_lost"
    assert (tmp_path / "A.lost-2" / "summary.json").read_text() == "participant_stalled"
    assert (tmp_path / "A" / "summary.json").read_text() == "docked"


def test_a_run_lost_every_time_is_recorded_lost(monkeypatch, tmp_path):
    calls = _script(monkeypatch, ["startup_failed"] * 5)
    rec = runner.run_one({"run_dir": str(tmp_path / "B")})
    assert rec["exit_reason"] == "startup_failed"
    assert len(calls) == runner.INFRASTRUCTURE_RETRIES + 1 and rec["retries"] == runner.INFRASTRUCTURE_RETRIES


@pytest.mark.parametrize("reason", ["time_limit", "collision", "docked", "bad_input"])
def test_a_planning_outcome_is_not_run_again(monkeypatch, tmp_path, reason):
    calls = _script(monkeypatch, [reason, "docked"])
    rec = runner.run_one({"run_dir": str(tmp_path / "C")})
    assert rec["exit_reason"] == reason and rec["retries"] == 0 and len(calls) == 1


def test_lost_folders_of_an_earlier_sweep_are_not_overwritten(monkeypatch, tmp_path):
    (tmp_path / "D.lost-1").mkdir()
    _script(monkeypatch, ["participant_lost", "docked"])
    runner.run_one({"run_dir": str(tmp_path / "D")})
    assert (tmp_path / "D.lost-2" / "summary.json").read_text() == "participant_lost"
