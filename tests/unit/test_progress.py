"""orchestrator.progress: the live line on a terminal only, rate-limited, cleared before log lines, off with
--quiet (BERTH_PROGRESS=0)."""
from __future__ import annotations

import io
import logging
import os
from types import SimpleNamespace

import pytest

from orchestrator.progress import PROGRESS_ENV, Progress, format_line, progress_for


def fake_run(k=420, h=0.1, plans=5, replans=1, clearance=3.214):
    return SimpleNamespace(k=k, h=h, plan_stats=[{"plan_id": i} for i in range(plans)],
                           events=[{"kind": "replan"}] * replans + [{"kind": "detection"}],
                           clearance=SimpleNamespace(value=clearance), series=SimpleNamespace(counted=k))


def test_the_line_says_sim_time_of_max_rtf_replans_and_clearance():
    line = format_line(42.0, 700.0, 31.25, 5, 1, 3.214)
    assert line == "t 42.0/700 s (6%)  31.2x real time  plans 5, replans 1  min clearance 3.21 m"
    assert "clearance" not in format_line(0.0, 700.0, None, 0, 0, None)


@pytest.fixture
def tty():
    master, slave = os.openpty()
    stream = open(slave, "w", buffering=1, closefd=True)
    yield stream, master
    stream.close()
    os.close(master)


def read_all(master) -> str:
    import select

    out = b""
    while select.select([master], [], [], 0.1)[0]:
        out += os.read(master, 65536)
    return out.decode()


def test_only_on_a_terminal_and_not_when_quiet(tty, monkeypatch):
    stream, _ = tty
    assert progress_for(700.0, io.StringIO()) is None  # a pipe or file: nothing
    monkeypatch.setenv(PROGRESS_ENV, "0")
    assert progress_for(700.0, stream) is None  # berth run --quiet
    monkeypatch.delenv(PROGRESS_ENV)
    p = progress_for(700.0, stream)
    assert isinstance(p, Progress)
    p.close()


def test_redrawn_in_place_at_most_every_quarter_second(tty):
    stream, master = tty
    p = Progress(stream, 700.0)
    run = fake_run()
    for _ in range(1000):
        p.update(run)
    out = read_all(master)
    assert out.count("\r") == 1 and "t 42.0/700 s" in out and "\n" not in out  # one draw, no new line
    p._next = 0.0
    run.k = 430
    p.update(run)
    assert read_all(master).startswith("\rt 43.0/700 s")
    p.close(run)
    assert read_all(master).endswith("\n")  # the last state stays on its own line


def test_a_log_line_clears_the_progress_line_first(tty):
    stream, master = tty
    handler = logging.StreamHandler(stream)
    handler.setFormatter(logging.Formatter("%(levelname)s %(message)s"))
    root = logging.getLogger()
    root.addHandler(handler)
    try:
        p = Progress(stream, 700.0)
        p.update(fake_run())
        logging.getLogger("berth.test").warning("something happened")
        out = read_all(master)
        assert "\r\x1b[K" + "WARNING something happened" in out.replace("\r\n", "\n")
        p.update(fake_run(k=421))  # drawn again at once, below the log line
        assert "t 42.1/700 s" in read_all(master)
        p.close()
        logging.getLogger("berth.test").warning("after")
        assert "\x1b[K" not in read_all(master)  # no longer clearing
    finally:
        root.removeHandler(handler)
