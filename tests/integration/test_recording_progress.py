"""``berth run``'s progress line, end to end: on a terminal (a pty) one line rewritten in place with the sim time of
the limit, the real-time factor, plans and clearance; nothing of it on a pipe; ``--quiet`` silences it."""
from __future__ import annotations

import os
import pty
import select
import subprocess
import sys

import pytest

from _berth import ROOT, berth, env_for

pytestmark = pytest.mark.integration

OPEN = ROOT / "scenarios" / "milliampere_open_harbor.toml"


def on_a_pty(*args, fmu_dir, timeout=300) -> tuple[int, str]:
    master, slave = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "berth.cli", *map(str, args)], cwd=ROOT, env=env_for(fmu_dir),
                            stdin=slave, stdout=slave, stderr=slave, start_new_session=True)
    os.close(slave)
    out = b""
    while True:
        r, _, _ = select.select([master], [], [], 1.0)
        if r:
            try:
                chunk = os.read(master, 65536)
            except OSError:  # EIO: the child closed the terminal
                break
            if not chunk:
                break
            out += chunk
        elif proc.poll() is not None:
            break
    os.close(master)
    return proc.wait(timeout), out.decode(errors="replace")


def test_a_live_line_on_a_terminal_rewritten_in_place(tmp_path, fmu_dir):
    rc, out = on_a_pty("run", OPEN, "--max-time", "40", "--out", tmp_path / "run", fmu_dir=fmu_dir)
    assert rc == 1, out[-3000:]
    lines = [seg for seg in out.split("\r") if seg.startswith("t ") and "real time" in seg]
    assert len(lines) >= 3, out[-3000:]  # redrawn as the run goes
    assert all("/40 s (" in seg and "plans " in seg for seg in lines)
    assert any("min clearance" in seg for seg in lines)
    assert lines[-1].startswith("t 40.0/40 s (100%)")  # the last state stays
    assert out.count("\x1b[K") >= len(lines)  # each draw clears what was left of the one before


def test_no_line_on_a_pipe_and_none_with_quiet(tmp_path, fmu_dir):
    res = berth("run", OPEN, "--max-time", "20", "--out", tmp_path / "piped", fmu_dir=fmu_dir)
    assert res.returncode == 1
    assert "real time" not in res.stdout + res.stderr and "\x1b[K" not in res.stdout + res.stderr
    # `berth run ... | tee log`: stdout a pipe, stderr still the terminal
    master, slave = pty.openpty()
    tee = subprocess.run([sys.executable, "-m", "berth.cli", "run", str(OPEN), "--max-time", "20", "--out",
                          str(tmp_path / "tee")], cwd=ROOT, env=env_for(fmu_dir), stdin=slave, stderr=slave,
                         stdout=subprocess.PIPE, timeout=300)
    os.close(slave)
    err = b""
    while select.select([master], [], [], 0.2)[0]:
        try:
            err += os.read(master, 65536)
        except OSError:
            break
    os.close(master)
    assert tee.returncode == 1 and b"real time" not in err + tee.stdout
    rc, out = on_a_pty("run", OPEN, "--max-time", "20", "--out", tmp_path / "quiet", "--quiet", fmu_dir=fmu_dir)
    assert rc == 1, out[-3000:]
    assert "real time" not in out and "\x1b[K" not in out
    assert "berth run: run id" in out  # the rest of the output as before
