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
import queue
import shutil
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import urlsplit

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
    "SNAPSHOT_EVERY_S",
    "NORTH_UP",
    "COLORS",
    "event_level",
    "log_map_frame",
    "closed",
    "is_azimuth",
    "LiveView",
    "LIVE_VIEW_ENV",
    "LIVE_FLUSH_ENV",
    "LIVE_FLUSH_S",
    "check_viewer_url",
    "live_view_from_env",
]

APP_ID = "berth"
TIMELINE = "sim_time"
_log = logging.getLogger("berth.recording")


class ENTITY:
    """Entity paths of the recording."""

    world = "world"            # the map: the north-up transform (``log_map_frame``) sits here
    harbor = "world/harbor"
    obstacles = "world/obstacles"  # /known/<i>, /hidden/<i> (unseen, then seen), /moving/<i> (ground truth)
    dock = "world/dock"
    hull = "world/vessel/hull"
    snapshots = "world/vessel/snapshots"  # /<t in s>: the hull every SNAPSHOT_EVERY_S, kept on the map
    track = "world/vessel/track"
    plan_path = "world/plan/path"
    plan_hulls = "world/plan/hulls"
    prediction = "world/prediction"  # /<obstacle id>/{ellipses,centres}: what the planner's last solve assumed
    sensor_range = "world/sensor/range"
    position = "plots/eta"     # /x, /y (m)
    eta = "plots/eta"          # /x, /y (m), /psi_deg (deg)
    nu = "plots/nu"            # /u, /v (m/s), /r_deg_s (deg/s) (the plant's, where it has one)
    nu_hat = "plots/nu_hat"    # /u, /v, /r_deg_s: the observer's estimate (pose-only plants)
    nu_error = "plots/nu_error"  # /u, /v, /r_deg_s: estimate - plant
    error = "plots/error"      # /position_m, /heading_deg
    tau = "controller/tau"     # /X, /Y, /N (desired) and controller/tau_achieved/...
    tau_achieved = "controller/tau_achieved"
    commands = "controller/commands"  # /<command>: thruster forces or speeds; azimuths (alpha*) in deg
    tracking_error = "controller/tracking_error"  # /x, /y (m), /psi_deg (deg)
    solve = "planner/solve"    # /time_s, /iterations, /success (1/0), /failures (count so far), /status (text)
    sensor_detected = "sensor/detected"
    events = "events"
    plant = "plant"            # /<component>/<variable>: every output (and command input) of a system's components


SNAPSHOT_EVERY_S = 10.0
"""Sim time between the hull snapshots that stay on the map (``ENTITY.snapshots``), as the thesis's trajectory
figures draw them."""

NORTH_UP = [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
"""The map's one transform, logged on ``world`` (``log_map_frame``): Rerun's 2D view draws its x to the right and
its y down (image convention), so harbor coordinates (x north, y east) are rotated by -90 degrees about z:
view = (y, -x), north up and east to the right as on a chart. A rotation (determinant +1), not a mirror: headings
keep their sense (clockwise from north, seen from above)."""

COLORS = {
    "harbor": [40, 120, 200],
    "known": [200, 60, 40],           # obstacles known from the start
    "hidden": [150, 150, 150],        # hidden, not yet seen by the sensor
    "seen": [150, 60, 150],           # hidden, once the sensor reported it
    "moving": [230, 130, 20],         # a moving obstacle (ground truth)
    "predicted": [250, 190, 90],      # its predicted positions and ellipses in the planner's last solve
    "dock": [60, 180, 60],
    "hull": [20, 20, 20],
    "snapshot": [110, 110, 110],
    "track": [120, 120, 120],
    "plan": [250, 120, 30],
    "region": [120, 160, 200],        # convex regions (method A's, direct's)
    "active": [230, 60, 60],          # method A's active region and goal
    "overlap": [90, 200, 120],
    "graph": [170, 170, 170],         # method A's region graph, method B's triangulation
    "medial_axis": [60, 160, 220],
    "route": [240, 200, 40],          # the route through the waypoints (A) / the A* path (B)
    "waypoints": [240, 200, 40],
    "guess": [160, 60, 220],
    "ellipses": [220, 40, 40],        # method B's static obstacle ellipses
    "sensor": [120, 160, 255],
}
"""One palette for every process's map entities."""

_EVENT_LEVELS = {
    "collision": "ERROR", "participant_lost": "ERROR", "plant_lost": "ERROR", "plant_error": "ERROR",
    "disk_full": "ERROR", "internal_error": "ERROR",
    "participant_stalled": "WARN", "solve_failed": "WARN", "bad_message": "WARN", "time_limit": "WARN",
    "wait": "WARN", "evade": "WARN", "interrupted": "WARN", "bad_input": "WARN",
}


def event_level(kind: str) -> str:
    """The TextLog level of a run event: ERROR for what ends a run badly, WARN for failures it lives with (a failed
    solve, an ignored message, a stop for a moving obstacle), INFO for the rest."""
    if kind in _EVENT_LEVELS:
        return _EVENT_LEVELS[kind]
    if kind.endswith(("lost", "error")):
        return "ERROR"
    if kind.endswith(("stalled", "failed", "failure")):
        return "WARN"
    return "INFO"


def log_map_frame(rec) -> None:
    """The north-up transform of everything under ``world/`` (static, once per recording; ``NORTH_UP``)."""
    rec.log(ENTITY.world, rr.Transform3D(mat3x3=NORTH_UP), static=True)


def closed(points):
    """A polygon's vertices (n, 2) as a closed line strip (n + 1, 2): Rerun has no polygon archetype."""
    import numpy as np

    a = np.asarray(points, dtype=float)
    return np.vstack([a, a[:1]])


def is_azimuth(command: str) -> bool:
    """An azimuth angle command (``alpha1``...): recorded in degrees, in its own panel."""
    return command.startswith("alpha")


def default_blueprint(components: tuple[str, ...] = (), commands: tuple[str, ...] = ()):
    """The layout a recording opens with, defined here only: the north-up harbor map over the events' text log,
    beside tabs of time series, one quantity (and unit) per panel: position (m), heading (deg), surge and sway
    (m/s), yaw rate (deg/s), the error to the dock; per axis τ desired against achieved; thrusts and azimuths
    (``commands``: the vessel's command names); the planner's solve time, iterations, success and failures; with a
    system of FMUs as the plant, a "Plant" tab with one panel per component (``components``)."""
    import rerun.blueprint as rrb

    def series(name: str, *paths: str) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(origin="/", contents=[f"+ /{p}" for p in paths], name=name)

    plant_tab = ([rrb.Vertical(*[rrb.TimeSeriesView(origin=f"/{ENTITY.plant}/{c}", name=c) for c in components],
                               name="Plant")] if components else [])
    thrusts = [f"{ENTITY.commands}/{c}" for c in commands if not is_azimuth(c)] or [f"{ENTITY.commands}/**"]
    azimuths = [f"{ENTITY.commands}/{c}" for c in commands if is_azimuth(c)]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial2DView(origin="/", contents=[f"+ /{ENTITY.world}/**"], name="Harbor (north up)"),
                rrb.TextLogView(origin=f"/{ENTITY.events}", name="events"),
                row_shares=[4, 1],
            ),
            rrb.Tabs(
                rrb.Vertical(
                    series("position (m)", f"{ENTITY.eta}/x", f"{ENTITY.eta}/y"),
                    series("heading (deg)", f"{ENTITY.eta}/psi_deg"),
                    series("surge u, sway v (m/s)", *(f"{e}/{c}" for e in (ENTITY.nu, ENTITY.nu_hat) for c in "uv")),
                    series("yaw rate r (deg/s)", f"{ENTITY.nu}/r_deg_s", f"{ENTITY.nu_hat}/r_deg_s"),
                    series("error to the dock (m, deg)", f"{ENTITY.error}/**"),
                    name="Vessel",
                ),
                rrb.Vertical(
                    *(series(f"τ {axis} ({unit}): desired, achieved", f"{ENTITY.tau}/{axis}",
                             f"{ENTITY.tau_achieved}/{axis}")
                      for axis, unit in (("X", "N"), ("Y", "N"), ("N", "N·m"))),
                    series("thruster commands", *thrusts),
                    *([series("azimuths (deg)", *azimuths)] if azimuths else []),
                    series("tracking error (m, deg)", f"{ENTITY.tracking_error}/**"),
                    name="Controller",
                ),
                rrb.Vertical(
                    series("solve time (s)", f"{ENTITY.solve}/time_s"),
                    series("iterations", f"{ENTITY.solve}/iterations"),
                    series("success (1) and failures so far", f"{ENTITY.solve}/success", f"{ENTITY.solve}/failures"),
                    rrb.TextLogView(origin=f"/{ENTITY.solve}/status", name="solver status"),
                    name="Planner",
                ),
                rrb.Vertical(
                    series("ν estimate error (m/s, deg/s)", f"{ENTITY.nu_error}/**"),
                    series("obstacles in sensor range", ENTITY.sensor_detected),
                    name="Observer & sensor",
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
    flush_wall_s: float | None = field(default_factory=lambda: live_flush_wall_s())
    """Wall time after which a segment is cut even before ``flush_every_s`` of sim time passed (None: never): set
    while a live view watches the run (``LIVE_FLUSH_ENV``), so a slow or realtime run still reaches the viewer
    about once a second. It changes where the stream is cut, never what is recorded or how the run goes."""

    def __post_init__(self) -> None:
        self.rec = rr.RecordingStream(APP_ID, recording_id=self.run)
        self._stream = self.rec.binary_stream()
        self._seq = 0
        self._last_flush_t = 0.0
        self._last_flush_wall = time.monotonic()
        self._closed = False

    def wall_due(self) -> bool:
        """A live view is watching and ``flush_wall_s`` of wall time passed since the last segment."""
        return self.flush_wall_s is not None and time.monotonic() - self._last_flush_wall >= self.flush_wall_s

    def due(self, t: float) -> bool:
        """A segment is due at sim time ``t``: ``flush_every_s`` of sim time, or (live view) ``flush_wall_s``
        of wall time, since the last one."""
        return t - self._last_flush_t >= self.flush_every_s or self.wall_due()

    def set_time(self, t: float) -> None:
        self.rec.set_time(TIMELINE, duration=float(t))

    def log(self, path: str, *entity, static: bool = False) -> None:
        self.rec.log(path, *entity, static=static)

    def send_columns(self, path: str, indexes, columns) -> None:
        self.rec.send_columns(path, indexes=indexes, columns=columns)

    def time_column(self, times) -> rr.TimeColumn:
        return rr.TimeColumn(TIMELINE, duration=times)

    def maybe_flush(self, t: float) -> None:
        """Emit a segment if one is ``due`` at sim time ``t``."""
        if self.due(t):
            self.flush(t)

    def flush(self, t: float | None = None, final: bool = False) -> None:
        data = self._stream.read(flush=True) or b""
        if t is not None:
            self._last_flush_t = t
        self._last_flush_wall = time.monotonic()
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


# -- live view ---------------------------------------------------------------------------------------------
LIVE_VIEW_ENV = "BERTH_VIEW"
"""``berth run --view`` / ``--view-connect URL`` reach the orchestrator as this variable: ``spawn`` or the URL."""
LIVE_FLUSH_ENV = "BERTH_LIVE_FLUSH_S"
"""Set (in the orchestrator's environment, so its spawned participants inherit it) while a live view watches:
the wall time (s) after which every ``Recorder`` cuts a segment (``Recorder.flush_wall_s``)."""
LIVE_FLUSH_S = 1.0
"""Segments at least once a wall second while a live view watches: in lockstep at 30x real time the sim-time
cut (``flush_every_s``, 10 s) comes every 0.3 s anyway; in a realtime run it would come every 10 s."""
_GRPC_SCHEMES = ("rerun", "rerun+http", "rerun+https")


def live_flush_wall_s() -> float | None:
    """``Recorder.flush_wall_s`` from ``LIVE_FLUSH_ENV`` (None when unset or not a positive number)."""
    try:
        v = float(os.environ.get(LIVE_FLUSH_ENV, ""))
    except ValueError:
        return None
    return v if v > 0 else None


def check_viewer_url(url: str) -> str:
    """``url`` if it names a Rerun viewer's gRPC endpoint (``rerun+http://HOST:PORT/proxy``), else ValueError
    naming what is wrong and the form expected."""
    parts = urlsplit(url)
    if parts.scheme not in _GRPC_SCHEMES or not parts.hostname or parts.path.rstrip("/") != "/proxy":
        raise ValueError(f"--view-connect {url!r}: not a Rerun viewer address; expected "
                         "rerun+http://HOST:PORT/proxy (the address `rerun` prints when it starts)")
    try:
        parts.port
    except ValueError:
        raise ValueError(f"--view-connect {url!r}: the port is not a number") from None
    return url


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class LiveView:
    """Streams a run's recording to a Rerun viewer while the run goes (``berth run --view``/``--view-connect``).

    The orchestrator hands it every segment file as it lands in ``parts/`` (its own and those the participants
    send over the bus), so a participant on another host needs nothing but its Zenoh link for its data to be
    watched. A worker thread reads each segment's chunks and sends them on one gRPC stream of the run's
    recording (application ``berth``, recording id = run id) with the default blueprint; the run never waits
    for it. A viewer that cannot be reached, or goes away, stops the live view with one warning: the run and its
    recording.rrd go on as without it. ``target``: ``"spawn"`` (start a native viewer on a free local port) or
    a viewer's URL."""

    PROBE_EVERY_S = 2.0
    """How often (wall s, at most) the worker checks that the viewer still listens, before a segment."""
    START_TIMEOUT_S = 15.0
    """How long a spawned viewer may take to listen."""

    def __init__(self, run: str, target: str, blueprint=None, log: logging.Logger = _log,
                 viewer_log: Path | None = None):
        self.log = log
        self.viewer_log = viewer_log
        """Where a spawned viewer's output goes (None: nowhere)."""
        self.viewer: subprocess.Popen | None = None
        self.stopped: str | None = None
        """Why the live view stopped (None while it streams)."""
        self.sent = 0
        self.lags_s: list[float] = []
        """Per segment forwarded: wall time from being handed over to its chunks being sent."""
        self._q: queue.Queue = queue.Queue()
        self._probed = 0.0
        self._connected = False
        """Connected on the first segment, once the viewer listens: a viewer that never does costs nothing."""
        self._thread: threading.Thread | None = None
        if target == "spawn":
            if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                         or os.environ.get("WAYLAND_DISPLAY")):
                self.url = None
                self._stop("no display to open a viewer on (DISPLAY is not set): run `rerun` where there is one "
                           "and pass its address with --view-connect, or open the recording when the run ends")
                return
            port = _free_port()
            self.url = f"rerun+http://127.0.0.1:{port}/proxy"
            out = open(viewer_log, "wb") if viewer_log is not None else subprocess.DEVNULL
            try:
                self.viewer = subprocess.Popen(  # its own session: a Ctrl-C ends the run, not the viewer
                    [*rerun_cli(), "--bind", "127.0.0.1", "--port", str(port), "--expect-data-soon"],
                    stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT, start_new_session=True,
                    env=_cli_env())
            finally:
                if viewer_log is not None:
                    out.close()
            self._deadline = time.monotonic() + self.START_TIMEOUT_S
        else:
            self.url = check_viewer_url(target)
            self._deadline = time.monotonic()
        parts = urlsplit(self.url)
        self._addr = (parts.hostname, parts.port or (443 if parts.scheme == "rerun+https" else 9876))
        self.rec = rr.RecordingStream(APP_ID, recording_id=run)
        self._blueprint = blueprint
        self._thread = threading.Thread(target=self._work, name="berth-live-view", daemon=True)
        self._thread.start()
        log.info("live view: streaming run %s to the Rerun viewer at %s", run, self.url)

    def _stop(self, why: str) -> None:
        if self.stopped is None:
            self.stopped = why
            self.log.warning("live view stopped: %s; the run goes on and its recording is written as usual", why)
            if self._connected and threading.current_thread() is self._thread:
                self._disconnect()  # here, not at the end: the SDK waits up to 5 s for a viewer that went away

    def _disconnect(self) -> None:
        self._connected = False
        try:
            self.rec.disconnect()
        except Exception:
            pass

    def sink(self, inner: Sink, directory: Path, role: str) -> Sink:
        """``inner`` (a ``file_sink`` into ``directory``) that also hands each segment written to the viewer."""

        def sink(data: bytes, seq: int, final: bool) -> None:
            inner(data, seq, final)
            if data:
                self.forward(Path(directory) / f"{role}-{seq:05d}.rrd")

        return sink

    def forward(self, path: Path) -> None:
        """Queue a segment file for the viewer (never blocks)."""
        if self.stopped is None:
            self._q.put((Path(path), time.monotonic()))

    def _reachable(self) -> bool:
        now = time.monotonic()
        if now - self._probed < self.PROBE_EVERY_S:
            return True
        while True:
            if self.viewer is not None and self.viewer.poll() is not None:
                where = f"; its output is in {self.viewer_log}" if self.viewer_log is not None else ""
                self._stop(f"the viewer this run started exited (code {self.viewer.returncode}{where})")
                return False
            try:
                with socket.create_connection(self._addr, timeout=1.0):
                    self._probed = time.monotonic()
                    return True
            except OSError as exc:
                if time.monotonic() >= self._deadline:
                    self._stop(f"the viewer at {self.url} cannot be reached ({exc.strerror or exc})")
                    return False
                time.sleep(0.2)

    def _work(self) -> None:
        from rerun.chunk import RrdReader

        from rerun._send_chunks import send_chunks

        while True:
            item = self._q.get()
            if item is None:
                return
            if self.stopped is not None or not self._reachable():
                continue
            path, queued = item
            try:
                if not self._connected:
                    self.rec.connect_grpc(self.url, default_blueprint=self._blueprint)
                    self._connected = True
                send_chunks(RrdReader(str(path)).stream(), recording=self.rec)
                self.rec.flush(timeout_sec=0.0)
            except Exception as exc:  # a segment cut short or a stream gone: the run's own recording is unaffected
                self._stop(f"could not send {path.name}: {exc}")
                continue
            self.sent += 1
            self.lags_s.append(time.monotonic() - queued)

    def close(self, timeout_s: float = 5.0) -> None:
        """Send what is queued (waiting at most ``timeout_s``) and end the stream; the viewer stays open."""
        if self.url is None:
            return
        self._q.put(None)
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            self._stop(f"the viewer took more than {timeout_s:g} s to take the last segments")
        if self._connected:
            try:
                self.rec.flush(timeout_sec=2.0)
            except Exception:
                pass
            self._disconnect()
        if self.lags_s:
            lags = sorted(self.lags_s)
            self.log.info("live view: %d segments sent to %s, forwarding lag median %.0f ms, max %.0f ms", self.sent,
                          self.url, 1e3 * lags[len(lags) // 2], 1e3 * lags[-1])


def live_view_from_env(run: str, blueprint=None, log: logging.Logger = _log,
                       viewer_log: Path | None = None) -> LiveView | None:
    """The live view ``berth run --view``/``--view-connect`` asked for (``LIVE_VIEW_ENV``), or None; sets
    ``LIVE_FLUSH_ENV`` for the participants this process spawns. A viewer that cannot be reached is a warning."""
    target = os.environ.get(LIVE_VIEW_ENV, "").strip()
    if not target:
        return None
    try:
        view = LiveView(run, target, blueprint, log, viewer_log)
    except (ValueError, OSError) as exc:
        log.warning("live view not started: %s; the run goes on and its recording is written as usual", exc)
        return None
    if view.stopped is not None:
        return None
    os.environ[LIVE_FLUSH_ENV] = str(LIVE_FLUSH_S)
    return view
