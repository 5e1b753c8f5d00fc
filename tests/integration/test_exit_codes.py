"""``berth run`` leaves with the documented exit status, every time, with the pythonfmu plant in process.

pythonfmu 0.7 FMUs whose slave imports numpy can abort a host at process teardown (``free(): corrupted ...``,
exit 134) after a complete run; ``berth.cli.main`` therefore flushes and leaves with ``os._exit`` (see its
docstring). This test runs 20 short runs, two at a time, of two station-keeping scenarios written into
``tmp_path``: one that cannot reach its target within ``run.max_time_s`` = 3 s (exit 1, "time limit") and one
that starts on the target (exit 0, "reached"). Exit codes: the table in ``orchestrator/run.py``.
"""
from __future__ import annotations

import json
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from orchestrator.run import EXIT_NOT_REACHED, EXIT_REACHED

from _berth import ROOT, berth, write_scenario

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.serial]

RUNS = 20
PARALLEL = 2
BASE = ROOT / "scenarios" / "milliampere_station_keeping.toml"
PYTHONFMU = {'model = "milliampere"': 'model = "milliampere"\nimplementation = "python"'}
TEARDOWN_CRASH = ("corrupted", "Aborted", "double free", "Segmentation fault", "core dumped", "Fatal Python error")


@pytest.fixture(scope="module")
def scenarios(tmp_path_factory) -> dict[str, tuple[Path, int, str]]:
    """name -> (scenario file, expected exit code, expected summary exit_reason)."""
    d = tmp_path_factory.mktemp("exit_scenarios")
    time_limit = write_scenario(d / "time_limit.toml", BASE, {**PYTHONFMU, "max_time_s = 300": "max_time_s = 3"})
    reached = write_scenario(d / "reached.toml", BASE, {
        **PYTHONFMU, "pose = [40.0, 22.0, 0.52]": "pose = [50.0, 28.0, 0.0]", "hold_s = 5.0": "hold_s = 1.0",
        "max_time_s = 300": "max_time_s = 20"})
    return {"time_limit": (time_limit, EXIT_NOT_REACHED, "time_limit"),
            "reached": (reached, EXIT_REACHED, "reached")}


def test_twenty_runs_exit_with_the_documented_code_and_no_teardown_crash(fmu_dir, scenarios, tmp_path):
    plan = [(i, ("time_limit", "reached")[i % 2]) for i in range(RUNS)]

    def one(job):
        i, name = job
        scenario = scenarios[name][0]
        out = tmp_path / f"run{i:02d}-{name}"
        return i, name, out, berth("run", scenario, "--out", out, fmu_dir=fmu_dir, timeout=300)

    with ThreadPoolExecutor(max_workers=PARALLEL) as pool:
        results = list(pool.map(one, plan))

    problems = []
    for i, name, out, res in results:
        _, code, reason = scenarios[name]
        crash = [s for s in TEARDOWN_CRASH if s in res.stderr or s in res.stdout]
        summary_file = out / "summary.json"
        summary = json.loads(summary_file.read_text()) if summary_file.is_file() else {}
        if res.returncode != code or crash or summary.get("exit_reason") != reason:
            problems.append(f"run {i} ({name}): exit {res.returncode} (expected {code}), exit_reason "
                            f"{summary.get('exit_reason')!r} (expected {reason!r}), crash markers {crash}\n"
                            f"stderr tail:\n{res.stderr[-1500:]}")
    assert not problems, f"{len(problems)} of {RUNS} runs went wrong:\n" + "\n".join(problems[:5])
    # The runs stepped the pythonfmu FMU inside the berth process, the case that can crash at teardown
    for _, _, out, _ in results[:2]:
        summary = json.loads((out / "summary.json").read_text())
        assert Path(summary["plant"]["path"]) == fmu_dir / "MilliAmpere.fmu"
        assert f"plant {fmu_dir / 'MilliAmpere.fmu'} (in process)" in (out / "run.log").read_text()
