"""The run's progress as one live line on a terminal: ``berth run``'s sim time of the limit, real-time factor,
plans and replans, least clearance so far, rewritten in place at most ``Progress.EVERY_S`` apart.

Only on a terminal: with stderr or stdout not a tty (tests, CI, ``make demo | tee``) nothing is written, and
``berth run --quiet`` (``PROGRESS_ENV`` = 0) turns it off. Log lines that reach the terminal while the line shows clear it
first (``_Clearing``), so they never land on top of it; the line is drawn again at the next update. The hook in
the step loop costs one clock read per step."""
from __future__ import annotations

import logging
import math
import os
import sys
import time
from typing import TextIO

__all__ = ["PROGRESS_ENV", "Progress", "progress_for", "format_line"]

PROGRESS_ENV = "BERTH_PROGRESS"
"""0: no progress line (``berth run --quiet``)."""


def format_line(t: float, t_max: float, rtf: float | None, plans: int, replans: int,
                clearance: float | None) -> str:
    """The line's text, e.g. ``t 42.0/700 s (6%)  31.2x real time  plans 5, replans 1  min clearance 3.21 m``."""
    pct = f" ({100.0 * t / t_max:.0f}%)" if t_max > 0 else ""
    parts = [f"t {t:.1f}/{t_max:g} s{pct}", f"{rtf:.1f}x real time" if rtf else "-x real time"]
    parts.append(f"plans {plans}, replans {replans}")
    if clearance is not None and math.isfinite(clearance):
        parts.append(f"min clearance {clearance:.2f} m")
    return "  ".join(parts)


class _Clearing(logging.Filter):
    """On a stream handler writing to the progress line's terminal: clears the line before a record is shown."""

    def __init__(self, progress: Progress):
        super().__init__()
        self.progress = progress

    def filter(self, record: logging.LogRecord) -> bool:
        self.progress.clear()
        return True


class Progress:
    """One line on ``stream`` (a terminal), updated from the step loop (``update``), ended by ``close``."""

    EVERY_S = 0.25
    """At most four redraws a second."""

    def __init__(self, stream: TextIO, t_max: float):
        self.stream = stream
        self.t_max = t_max
        self.wall0 = time.monotonic()
        self._next = 0.0
        self._shown = False
        self._last = ""
        self._handlers: list[tuple[logging.Handler, logging.Filter]] = []
        for h in logging.getLogger().handlers:
            if isinstance(h, logging.StreamHandler) and not isinstance(h, logging.FileHandler) \
                    and getattr(h, "stream", None) in (stream, sys.stderr, sys.stdout):
                f = _Clearing(self)
                h.addFilter(f)
                self._handlers.append((h, f))

    def update(self, run) -> None:
        """Redraw from the orchestrator's ``_Run`` if ``EVERY_S`` passed: its step, plans, events, clearance."""
        now = time.monotonic()
        if now < self._next:
            return
        self._next = now + self.EVERY_S
        self.draw(self.line(run, now))

    def line(self, run, now: float | None = None) -> str:
        t = run.k * run.h
        wall = (now or time.monotonic()) - self.wall0
        plans = len({s["plan_id"] for s in run.plan_stats})
        replans = sum(1 for e in run.events if e["kind"] == "replan")
        clearance = run.clearance.value if run.series.counted else None
        return format_line(t, self.t_max, t / wall if wall > 0 and t > 0 else None, plans, replans, clearance)

    def draw(self, text: str) -> None:
        self._last = text
        try:
            self.stream.write("\r" + text + "\x1b[K")
            self.stream.flush()
        except (OSError, ValueError):
            return
        self._shown = True

    def clear(self) -> None:
        if self._shown:
            try:
                self.stream.write("\r\x1b[K")
                self.stream.flush()
            except (OSError, ValueError):
                pass
            self._shown = False
            self._next = 0.0  # drawn again at the next step

    def close(self, run=None) -> None:
        """Leave the last state on its own line and stop clearing log lines."""
        if run is not None:
            self.draw(self.line(run))
        if self._shown:
            try:
                self.stream.write("\n")
                self.stream.flush()
            except (OSError, ValueError):
                pass
            self._shown = False
        for h, f in self._handlers:
            h.removeFilter(f)
        self._handlers.clear()


def _tty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


def progress_for(t_max: float, stream: TextIO | None = None) -> Progress | None:
    """A progress line on ``stream`` (default stderr) if it and stdout are terminals and it is not switched off,
    else None: ``make demo | tee log`` leaves stderr on the terminal, but its output is going somewhere else."""
    if os.environ.get(PROGRESS_ENV, "1") == "0":
        return None
    if stream is None:
        stream = sys.stderr
        if not _tty(sys.stdout):
            return None
    return Progress(stream, t_max) if _tty(stream) else None
