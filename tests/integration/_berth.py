"""Helpers for tests that run Berth's commands as real processes, and for tests that run scenarios through
``berth.api.run`` (the ``berth_run`` fixture, or ``run_once`` in shared fixtures)."""
from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def env_for(fmu_dir: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["BERTH_FMU_DIR"] = str(fmu_dir)
    env["PYTHONUNBUFFERED"] = "1"
    return env


def berth(*args, fmu_dir: Path, timeout: float = 600, check_rc: int | None = None,
          cwd: Path = ROOT) -> subprocess.CompletedProcess:
    """Run ``berth ARGS`` to completion (in the repository root unless ``cwd``)."""
    res = subprocess.run([sys.executable, "-m", "berth.cli", *map(str, args)], cwd=cwd, env=env_for(fmu_dir),
                         capture_output=True, text=True, timeout=timeout)
    if check_rc is not None and res.returncode != check_rc:
        raise AssertionError(f"berth {' '.join(map(str, args))} exited {res.returncode}, expected {check_rc}\n"
                             f"stdout:\n{res.stdout[-4000:]}\nstderr:\n{res.stderr[-4000:]}")
    return res


def run_once(base: Path, scenario, *, fmu_dir: Path, **changes):
    """``berth.api.run(scenario, **changes)`` into ``base/run``, its console output in ``base/console.log``: for
    module- or session-scoped fixtures that share one run among several tests (``berth_run`` is per test)."""
    from berth.api import run

    return run(scenario, out_dir=base / "run", fmu_dir=fmu_dir, stdout=base / "console.log", **changes)


def explain(result) -> str:
    """A failed assertion's message for a ``RunResult``: its exit, failure and the tail of its console output."""
    lines = [f"exit {result.exit_code} ({result.exit_reason}): {result.failure or 'no failure'}; "
             f"run folder {result.run_dir}"]
    for console in (result.run_dir / "console.log", result.run_dir.parent / "console.log"):
        if console.is_file():
            lines.append(console.read_text(errors="replace")[-4000:])
            break
    return "\n".join(lines)


def berth_popen(*args, fmu_dir: Path, log: Path) -> subprocess.Popen:
    fh = open(log, "w")
    return subprocess.Popen([sys.executable, "-m", "berth.cli", *map(str, args)], cwd=ROOT, env=env_for(fmu_dir),
                            stdout=fh, stderr=subprocess.STDOUT, start_new_session=True)


def summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def trajectory(out: Path) -> list[dict]:
    with open(out / "trajectory.csv") as fh:
        return list(csv.DictReader(fh))


def wait_for_text(path: Path, text: str, timeout: float = 60) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists():
            content = path.read_text()
            if text in content:
                return content
        time.sleep(0.05)
    raise AssertionError(f"{text!r} did not appear in {path} within {timeout} s")


def write_scenario(path: Path, base: Path, edits: dict[str, str] | None = None, append: str = "") -> Path:
    """Copy scenario ``base`` to ``path`` with textual replacements and extra TOML appended."""
    text = base.read_text()
    for old, new in (edits or {}).items():
        if old not in text:
            raise KeyError(f"{old!r} not in {base}")
        text = text.replace(old, new)
    path.write_text(text + "\n" + append)
    return path


def read_recording(path: Path) -> dict[str, list]:
    """entity path -> list of pyarrow record batches, from a .rrd file."""
    from rerun.chunk import RrdReader

    out: dict[str, list] = {}
    for chunk in RrdReader(str(path)).stream().to_chunks():
        out.setdefault(str(chunk.entity_path), []).append(chunk.to_record_batch())
    return out


def scalar_series(rec: dict[str, list], entity: str):
    """(sim times in s, values) of a Scalars entity, sorted by time."""
    import numpy as np

    ts, vs = [], []
    for batch in rec[entity]:
        ts.extend(v.value / 1e9 if hasattr(v, "value") else v.as_py().total_seconds()
                  for v in batch.column("sim_time"))
        vs.extend(x[0] for x in batch.column("Scalars:scalars").to_pylist())
    order = np.argsort(ts, kind="stable")
    return np.asarray(ts)[order], np.asarray(vs)[order]
