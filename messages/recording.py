"""The one Rerun setup path of every Berth process.

Every process records into the same Rerun recording: application id ``berth``, recording id = run id,
timeline ``sim_time`` driven by the messages' sim time (never the wall clock). A process does not write a
file of its own: its ``Recorder`` cuts the stream into self-contained segments (each a valid .rrd) and hands
them to a sink. The orchestrator's sink writes them into the run directory; a participant's sink publishes
them on ``berth/<run>/rrd/<role>``, where the orchestrator collects them. So a participant on another host
records into the same run with nothing but its Zenoh link, a killed process loses at most its last segment,
and at the end the orchestrator merges all segments into one ``recording.rrd`` (``merge_segments``).

Entity paths are part of the contract between processes and the tests that read recordings back; they are
the ``ENTITY`` constants below.
"""
from __future__ import annotations

import json
import logging
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import rerun as rr

__all__ = [
    "APP_ID",
    "TIMELINE",
    "ENTITY",
    "Recorder",
    "file_sink",
    "bus_sink",
    "segment_attachment",
    "parse_segment_attachment",
    "merge_segments",
    "rerun_cli",
    "default_blueprint",
]

APP_ID = "berth"
TIMELINE = "sim_time"
_log = logging.getLogger("berth.recording")


class ENTITY:
    """Entity paths of the recording."""

    harbor = "world/harbor"
    obstacles = "world/obstacles"
    dock = "world/dock"
    hull = "world/vessel/hull"
    track = "world/vessel/track"
    plan_path = "world/plan/path"
    plan_hulls = "world/plan/hulls"
    eta = "plots/eta"          # /x, /y, /psi
    nu = "plots/nu"            # /u, /v, /r (the plant's, where it has one)
    nu_hat = "plots/nu_hat"    # /u, /v, /r: the observer's estimate (pose-only plants)
    nu_error = "plots/nu_error"  # /u, /v, /r: estimate - plant
    error = "plots/error"      # /position_m, /heading_deg
    tau = "controller/tau"     # /X, /Y, /N (desired) and controller/tau_achieved/...
    tau_achieved = "controller/tau_achieved"
    commands = "controller/commands"
    tracking_error = "controller/tracking_error"  # /x, /y, /psi
    solve = "planner/solve"    # /time_s, /iterations
    events = "events"
    plant = "plant"            # /<component>/<variable>: every output (and command input) of a system's components


def default_blueprint(components: tuple[str, ...] = ()):
    """The layout a recording opens with: the harbor map beside the time series of the run; with a system of
    FMUs as the plant, a "Plant" tab with one panel per component (``components``)."""
    import rerun.blueprint as rrb

    plant_tab = ([rrb.Vertical(*[rrb.TimeSeriesView(origin=f"/{ENTITY.plant}/{c}", name=c) for c in components],
                               name="Plant")] if components else [])
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(origin="/world", name="Harbor (x north, y east)"),
            rrb.Tabs(
                rrb.Vertical(
                    rrb.TimeSeriesView(origin=f"/{ENTITY.eta}", name="η = [x, y, ψ]"),
                    rrb.TimeSeriesView(origin=f"/{ENTITY.nu}", name="ν = [u, v, r]"),
                    rrb.TimeSeriesView(origin=f"/{ENTITY.nu_error}", name="ν estimate error"),
                    rrb.TimeSeriesView(origin=f"/{ENTITY.error}", name="error to the dock"),
                    name="Vessel",
                ),
                rrb.Vertical(
                    rrb.TimeSeriesView(origin=f"/{ENTITY.tau}", name="τ desired"),
                    rrb.TimeSeriesView(origin=f"/{ENTITY.commands}", name="thruster commands"),
                    rrb.TimeSeriesView(origin=f"/{ENTITY.tracking_error}", name="tracking error"),
                    name="Controller",
                ),
                rrb.Vertical(
                    rrb.TimeSeriesView(origin=f"/{ENTITY.solve}", name="solves"),
                    rrb.TextLogView(origin=f"/{ENTITY.events}", name="events"),
                    name="Planner & events",
                ),
                *plant_tab,
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


Sink = Callable[[bytes, int, bool], None]
"""sink(segment_bytes, sequence_number, final)"""


@dataclass
class Recorder:
    """A Rerun recording stream for one process whose data leaves in self-contained segments."""

    run: str
    role: str
    sink: Sink
    flush_every_s: float = 10.0
    """Sim time between segments."""

    def __post_init__(self) -> None:
        self.rec = rr.RecordingStream(APP_ID, recording_id=self.run)
        self._stream = self.rec.binary_stream()
        self._seq = 0
        self._last_flush_t = 0.0
        self._closed = False

    def set_time(self, t: float) -> None:
        self.rec.set_time(TIMELINE, duration=float(t))

    def log(self, path: str, *entity, static: bool = False) -> None:
        self.rec.log(path, *entity, static=static)

    def send_columns(self, path: str, indexes, columns) -> None:
        self.rec.send_columns(path, indexes=indexes, columns=columns)

    def time_column(self, times) -> rr.TimeColumn:
        return rr.TimeColumn(TIMELINE, duration=times)

    def maybe_flush(self, t: float) -> None:
        """Emit a segment if ``flush_every_s`` of sim time has passed since the last one."""
        if t - self._last_flush_t >= self.flush_every_s:
            self.flush(t)

    def flush(self, t: float | None = None, final: bool = False) -> None:
        data = self._stream.read(flush=True) or b""
        if t is not None:
            self._last_flush_t = t
        if data or final:
            self.sink(data, self._seq, final)
            self._seq += 1

    def close(self) -> None:
        """Emit the last segment (marked final). Safe to call twice."""
        if self._closed:
            return
        self._closed = True
        try:
            self.rec.flush()
        except Exception:  # pragma: no cover
            pass
        self.flush(final=True)


def file_sink(directory: Path, role: str) -> Sink:
    """Write segments as ``<directory>/<role>-<seq>.rrd``."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)

    def sink(data: bytes, seq: int, final: bool) -> None:
        if data:
            (directory / f"{role}-{seq:05d}.rrd").write_bytes(data)

    return sink


def segment_attachment(role: str, seq: int, final: bool) -> bytes:
    return json.dumps({"schema": 1, "type": "rrd_segment", "role": role, "seq": seq, "final": final}).encode()


def parse_segment_attachment(att: bytes | None) -> tuple[str, int, bool] | None:
    try:
        d = json.loads(att or b"")
        if d.get("type") != "rrd_segment" or d.get("schema") != 1:
            return None
        return str(d["role"]), int(d["seq"]), bool(d["final"])
    except (ValueError, KeyError, TypeError):
        return None


def bus_sink(bus, role: str) -> Sink:
    """Publish segments on ``berth/<run>/rrd/<role>`` (reliable, blocking)."""
    key = bus.keys.rrd(role)

    def sink(data: bytes, seq: int, final: bool) -> None:
        bus.put_bytes(key, data, attachment=segment_attachment(role, seq, final))

    return sink


def rerun_cli() -> list[str]:
    """The command that runs the rerun CLI of this environment."""
    exe = Path(sys.executable).with_name("rerun")
    if exe.exists():
        return [str(exe)]
    found = shutil.which("rerun")
    if found:
        return [found]
    return [sys.executable, "-m", "rerun"]


def _cli_env() -> dict[str, str]:
    env = dict(os.environ)
    return env


def merge_segments(parts: list[Path], out: Path, timeout_s: float = 120.0) -> list[Path]:
    """Merge segment files into ``out``; returns the segments that had to be left out (unreadable).

    A segment that fails ``rerun rrd verify`` (e.g. cut short when its process was killed) is left out
    rather than losing the whole recording.
    """
    parts = [p for p in parts if p.stat().st_size > 0]
    if not parts:
        return []
    cmd = rerun_cli()

    def merge(ps: list[Path]) -> subprocess.CompletedProcess:
        return subprocess.run(
            [*cmd, "rrd", "merge", *map(str, ps), "-o", str(out)],
            capture_output=True, text=True, timeout=timeout_s, env=_cli_env(),
        )

    res = merge(parts)
    if res.returncode == 0:
        return []
    bad = []
    good = []
    for p in parts:
        v = subprocess.run([*cmd, "rrd", "verify", str(p)], capture_output=True, timeout=timeout_s, env=_cli_env())
        (good if v.returncode == 0 else bad).append(p)
    if good:
        res = merge(good)
        if res.returncode != 0:
            raise RuntimeError(f"rerun rrd merge failed: {res.stderr.strip()[-2000:]}")
    return bad
