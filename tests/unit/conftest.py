"""Session fixtures for unit tests that read a real run's folder."""
from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def review_run(tmp_path_factory, berth_fmu_dir) -> Path:
    """A real run's folder for ``berth review`` and ``berth compare``: ``berth run
    scenarios/milliampere_partial_map.toml --max-time 45 --run-id review-fixture`` (method A, the hidden obstacle
    seen at 29 s, the moving boat, the time limit at 45 s), made once per test process (lockstep: the same run every
    time, about 7 s) with the FMUs ``make fmus`` built. Tests copy it before they change it."""
    from berth.api import run

    out = tmp_path_factory.mktemp("review") / "run"
    result = run(ROOT / "scenarios" / "milliampere_partial_map.toml", max_time_s=45, run_id="review-fixture",
                 out_dir=out, fmu_dir=berth_fmu_dir, stdout=out.parent / "console.log", progress=False)
    assert result.exit_reason == "time_limit", (out.parent / "console.log").read_text()[-3000:]
    return out
