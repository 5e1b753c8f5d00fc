"""Thesis-style figures of a finished run, drawn with matplotlib from what its run directory holds.

Written by ``berth review RUN_DIR --png`` into ``RUN_DIR/figures/`` (and the overlay of ``berth compare``):

| figure | what a reviewer reads from it |
|---|---|
| ``trajectory.png`` | the harbor north up (x north upwards, y east to the right, metres, equal aspect): water and quay, obstacles by kind (known filled, hidden hatched with the time the sensor saw them, moving with their path and their outline at each snapshot), the dock hull, the route the planner searched (method A's waypoints, method B's road-map path) and its first plan, the simulated track with the hull every few seconds, start and end: where the vessel went, how close it came to what, and whether it ended on the dock |
| ``eta.png`` | position x, y (m) and heading (deg) over sim time against the dock's: how fast and how smoothly the pose converged, overshoot, the time at which the dock condition was met |
| ``nu.png`` | u, v (m/s) and r (deg/s) over sim time: speeds reached, sideways drift, yaw rate; the rest at the end |
| ``tau.png`` | τ = [X, Y, N] commanded by the controller against what the thrusters achieved after allocation and saturation, and each thruster's command (forces in N, azimuths in deg): where the allocation saturates or the thrusters are at their limits |
| ``solves.png`` | the planner's solve time per plan over sim time (failed solves marked) and its iterations: whether replanning keeps up with its period, and where the solver struggled |

Where the data come from: the pose, velocity and applied thruster commands from ``trajectory.csv`` (the run's
journal); the harbor, obstacles, dock and hull from ``scenario.json`` (the scenario exactly as run; the hull from
the vessel's file, as the orchestrator's referee uses it); what only the processes knew (τ commanded and achieved,
each plan's path and solve statistics, method A's route, method B's road-map path) read back from
``recording.rrd`` (``Recording``: rerun's chunk reader, ``rerun.dataframe`` does not exist in rerun-sdk 0.41).
A figure without data in this run (no planner, no recording) is skipped with the reason, never drawn blank.
"""
from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterable, Sequence

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["RunDirError", "RunData", "Recording", "load_run", "write_figures", "FIGURES", "draw_harbor",
           "draw_obstacles", "north_up", "hull_outline", "snapshot_interval", "snapshot_indices", "Skip", "DRAW", "save"]

FIGURES = ("trajectory", "eta", "nu", "tau", "solves")
TRAJECTORY_COLUMNS = ("t", "x", "y", "psi", "u", "v", "r")

# Colours: one per kind of thing, the same in every figure (and in ``berth compare``).
WATER, LAND, QUAY = "#e3f0f9", "#efe9dc", "#8b4513"
KNOWN, HIDDEN, MOVING = "#6e6e6e", "#8e44ad", "#e67e22"
TRACK, HULL, DOCK, PLAN, ROUTE = "#1f4e9c", "#1f77b4", "#2ca02c", "#ff7f0e", "#c9a400"


class RunDirError(ValueError):
    """A run directory that is missing or lacks what a command needs: one line naming the path and the fix."""


# -- the run directory --------------------------------------------------------------------------------------
@dataclass
class RunData:
    """What a finished run directory holds, loaded once for every figure and table."""

    path: Path
    scenario: Any
    """``messages.scenario.Scenario`` as run (from ``scenario.json``)."""
    summary: dict
    t: np.ndarray
    eta: np.ndarray
    """(N, 3): x, y (m), psi (rad)."""
    nu: np.ndarray
    """(N, 3): u, v (m/s), r (rad/s)."""
    commands: dict[str, np.ndarray]
    """Thruster command name -> the command applied from each sample on (NaN where none is known yet)."""
    events: list[dict] = field(default_factory=list)
    _recording: Any = None
    _recording_error: str | None = None

    @property
    def name(self) -> str:
        return self.path.name or str(self.path)

    @property
    def method(self) -> str:
        pl = self.summary.get("planner") or {}
        return str(pl.get("method") or self.summary.get("method") or self.scenario.planner.method)

    @property
    def hull(self) -> np.ndarray:
        from fmus.params import load_vessel

        return np.asarray(load_vessel(self.scenario.vessel.model).hull, dtype=float)

    def command_unit(self, name: str) -> str:
        """The unit of thruster command ``name`` as the plant declared it (summary's plant ports), else ''."""
        port = ((self.summary.get("plant") or {}).get("ports") or {}).get(name) or {}
        return str(port.get("conversion") or port.get("unit") or "")

    @property
    def recording(self) -> "Recording | None":
        """``recording.rrd`` read back (once); None when it is missing or unreadable (``recording_error`` says
        why)."""
        if self._recording is None and self._recording_error is None:
            path = self.path / "recording.rrd"
            if not path.is_file():
                self._recording_error = f"{path}: no recording"
            else:
                try:
                    self._recording = Recording.read(path, keep=figure_entity)
                except Exception as exc:  # a cut or foreign file: the figures from the journal still come
                    self._recording_error = f"{path}: unreadable recording ({type(exc).__name__}: {exc})"
        return self._recording

    @property
    def recording_error(self) -> str | None:
        self.recording
        return self._recording_error


def _json(path: Path, what: str) -> Any:
    if not path.is_file():
        raise RunDirError(f"{path.parent}: no {path.name} ({what}); give the --out folder of a finished `berth run`")
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise RunDirError(f"{path}: not valid JSON ({exc}); is {path.parent} a run directory?") from None


def _trajectory(path: Path) -> tuple[list[str], np.ndarray]:
    """Header and rows of trajectory.csv as floats (an empty cell, the last sample's command, is NaN); a row cut
    short (a run that died while writing) ends the table, as the orchestrator's post-mortem reads it."""
    if not path.is_file():
        raise RunDirError(f"{path.parent}: no trajectory.csv (the run's journal); give the --out folder of a "
                          "finished `berth run`")
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader, [])
        missing = [c for c in TRAJECTORY_COLUMNS if c not in header]
        if missing:
            raise RunDirError(f"{path}: no column {', '.join(missing)} in its header {','.join(header)!r}: not a "
                              "Berth trajectory")
        rows = []
        for cells in reader:
            if len(cells) != len(header):
                break
            try:
                rows.append([float(c) if c else math.nan for c in cells])
            except ValueError:
                break
    if not rows:
        raise RunDirError(f"{path}: no samples (the run ended before its first step)")
    return header, np.asarray(rows, dtype=float)


def load_run(path: str | Path) -> RunData:
    """The run directory ``path`` loaded; raises RunDirError naming the path and what is missing."""
    path = Path(path)
    if not path.exists():
        raise RunDirError(f"{path}: no such run directory")
    if not path.is_dir():
        raise RunDirError(f"{path}: not a directory; give a run directory (the --out folder of `berth run`)")
    summary = _json(path / "summary.json", "the run's outcome")
    if not isinstance(summary, dict) or "exit_reason" not in summary:
        raise RunDirError(f"{path / 'summary.json'}: no exit_reason: not the summary of a Berth run")
    scenario_file = path / "scenario.json"
    if not scenario_file.is_file():
        raise RunDirError(f"{path}: no scenario.json (the scenario as run); give the --out folder of a finished "
                          "`berth run`")
    from berth.api import read_resolved
    from messages.errors import ScenarioError

    try:
        scenario = read_resolved(scenario_file)[0]
    except (OSError, ValueError, KeyError, TypeError, ScenarioError) as exc:
        raise RunDirError(f"{scenario_file}: not a run's scenario.json ({exc})") from None
    header, rows = _trajectory(path / "trajectory.csv")
    col = {name: rows[:, i] for i, name in enumerate(header)}
    commands = {name: col[name] for name in header if name not in TRAJECTORY_COLUMNS}
    events = []
    ev_path = path / "events.jsonl"
    if ev_path.is_file():
        for line in ev_path.read_text(errors="replace").splitlines():
            try:
                ev = json.loads(line)
            except ValueError:
                continue
            if isinstance(ev, dict):
                events.append(ev)
    elif isinstance(summary.get("events"), list):
        events = [e for e in summary["events"] if isinstance(e, dict)]
    return RunData(path=path, scenario=scenario, summary=summary, t=col["t"],
                   eta=np.column_stack([col["x"], col["y"], col["psi"]]),
                   nu=np.column_stack([col["u"], col["v"], col["r"]]), commands=commands, events=events)


# -- the recording, read back -------------------------------------------------------------------------------
class Recording:
    """A recording.rrd's chunks by entity path, with the few read-backs the figures need.

    Entities are named as ``messages.recording.ENTITY`` (the contract between the processes and what reads
    their recordings); the method-specific geometry (``world/method_a/route``, ``world/method_b/route``,
    ``.../waypoints``) is found by its last path element, so a method added later is drawn too.
    """

    def __init__(self, batches: dict[str, list]):
        self.batches = batches

    @classmethod
    def read(cls, path: str | Path, keep: Callable[[str], bool] | None = None) -> "Recording":
        """Every chunk of ``path`` whose entity ``keep`` accepts (default: all), as pyarrow record batches."""
        from rerun.chunk import RrdReader

        out: dict[str, list] = {}
        for chunk in RrdReader(str(path)).stream().to_chunks():
            entity = str(chunk.entity_path).lstrip("/")
            if keep is None or keep(entity):
                out.setdefault(entity, []).append(chunk.to_record_batch())
        return cls(out)

    def entities(self) -> list[str]:
        return sorted(self.batches)

    def has(self, entity: str) -> bool:
        return entity.strip("/") in self.batches

    def _rows(self, entity: str, component: str) -> list[tuple[float | None, Any]]:
        """(sim time in s or None for static data, the component's value) per row holding ``component``."""
        rows = []
        for batch in self.batches.get(entity.strip("/"), []):
            names = batch.schema.names
            if component not in names:
                continue
            values = batch.column(component).to_pylist()
            if "sim_time" in names:
                import pyarrow as pa

                times = [None if v is None else v / 1e9 for v in batch.column("sim_time").cast(pa.int64()).to_pylist()]
            else:
                times = [None] * len(values)
            rows.extend((t, v) for t, v in zip(times, values) if v is not None)
        rows.sort(key=lambda tv: -math.inf if tv[0] is None else tv[0])
        return rows

    def scalars(self, entity: str) -> tuple[np.ndarray, np.ndarray] | None:
        """(sim times in s, values) of a Scalars entity, sorted by time; None when it holds none."""
        rows = [(t, v[0]) for t, v in self._rows(entity, "Scalars:scalars") if t is not None and v]
        if not rows:
            return None
        t, v = zip(*rows)
        return np.asarray(t, dtype=float), np.asarray([math.nan if x is None else x for x in v], dtype=float)

    def strips(self, entity: str) -> list[tuple[float | None, list[np.ndarray]]]:
        """(sim time or None, the LineStrips2D's strips as (n, 2) arrays) per row."""
        return [(t, [np.asarray(s, dtype=float).reshape(-1, 2) for s in v if s])
                for t, v in self._rows(entity, "LineStrips2D:strips")]

    def points(self, entity: str) -> list[tuple[float | None, np.ndarray]]:
        """(sim time or None, (n, 2) positions) per row of a Points2D (positions) or Arrows2D (origins)."""
        rows = self._rows(entity, "Points2D:positions") or self._rows(entity, "Arrows2D:origins")
        return [(t, np.asarray(v, dtype=float).reshape(-1, 2)) for t, v in rows]

    def find(self, suffix: str, under: str = "world") -> list[str]:
        """The entities under ``under`` whose last path element is ``suffix``."""
        return [e for e in self.entities() if e.startswith(under + "/") and e.rsplit("/", 1)[-1] == suffix]


def _entity():
    from messages.recording import ENTITY

    return ENTITY


GEOMETRY = ("route", "astar_path", "waypoints")
"""The last path element of the method geometry the trajectory figure draws (``_routes``, ``_waypoints``)."""


def figure_entity(entity: str) -> bool:
    """Whether the figures read ``entity``: τ, the solve statistics, the plans, each method's route and
    waypoints. The rest (the hull at every step, the panels the journal holds too) is never converted: the
    4.2 MB recording of the 683 s Clipper run past obstacles reads in 0.07 s of CPU so, 0.55 s whole (measured
    here, one process); a 6-hour run's holds ~30 times as much."""
    E = _entity()
    if entity.startswith((E.tau + "/", E.tau_achieved + "/", E.solve + "/")) or entity == E.plan_path:
        return True
    return entity.startswith("world/") and entity.rsplit("/", 1)[-1] in GEOMETRY


# -- drawing helpers, shared with berth compare ------------------------------------------------------------
def north_up(ax, xy: np.ndarray, pad: float = 0.04) -> None:
    """x north upwards, y east to the right, equal aspect, limits around ``xy`` ((n, 2) harbor points)."""
    xy = np.asarray(xy, dtype=float)
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    span = float(max(hi - lo)) or 1.0
    ax.set_xlim(lo[1] - pad * span, hi[1] + pad * span)
    ax.set_ylim(lo[0] - pad * span, hi[0] + pad * span)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("y, east (m)")
    ax.set_ylabel("x, north (m)")


def _en(pts) -> tuple[np.ndarray, np.ndarray]:
    """(east, north) of (n, 2) harbor points (x north, y east): what matplotlib draws as (horizontal, vertical)."""
    a = np.asarray(pts, dtype=float).reshape(-1, 2)
    return a[:, 1], a[:, 0]


def _patch(pts, **kw):
    from matplotlib.patches import Polygon as Patch

    a = np.asarray(pts, dtype=float).reshape(-1, 2)
    return Patch(a[:, ::-1], closed=True, **kw)


def hull_outline(hull: np.ndarray, pose) -> np.ndarray:
    """World-frame hull vertices (n, 2) at ``pose`` = (x, y, psi)."""
    x, y, psi = (float(v) for v in pose[:3])
    c, s = math.cos(psi), math.sin(psi)
    return np.column_stack([x + c * hull[:, 0] - s * hull[:, 1], y + s * hull[:, 0] + c * hull[:, 1]])


def draw_harbor(ax, scenario, colour: str = "black", fill: bool = True, label: str | None = "harbor (water)",
                linestyle: str = "-") -> None:
    """The water polygon (filled on land-coloured axes) and the quay edge."""
    poly = np.asarray(scenario.harbor.polygon, dtype=float)
    if fill:
        ax.set_facecolor(LAND)
    ax.add_patch(_patch(poly, facecolor=WATER if fill else "none", edgecolor=colour, lw=1.2, ls=linestyle,
                        label=label, zorder=0))
    if scenario.harbor.quay is not None:
        i, j = scenario.harbor.quay
        e, n = _en(poly[[i, j]])
        ax.plot(e, n, color=QUAY, lw=4, solid_capstyle="butt", label="quay" if label else None, zorder=1)


def _detections(events: Iterable[dict]) -> dict[int, float]:
    """Obstacle index -> sim time the sensor first reported it (its ``detection`` events)."""
    seen: dict[int, float] = {}
    for ev in events:
        if ev.get("kind") == "detection":
            i = (ev.get("data") or {}).get("obstacle")
            if isinstance(i, int) and i not in seen:
                seen[i] = float(ev.get("t") or 0.0)
    return seen


def draw_obstacles(ax, scenario, times: Sequence[float] = (), t_end: float = 0.0,
                   events: Iterable[dict] = (), labels: bool = True) -> None:
    """Obstacles by kind: known filled grey; hidden hatched purple, named with when the sensor saw them (never:
    said so); moving orange, their path over [0, t_end] dotted, their outline at each of ``times`` faint and at
    ``t_end`` solid."""
    from messages.world import obstacle_polygon_at

    seen = _detections(events)
    legend = set()

    def once(kind: str, text: str) -> str | None:
        if not labels or kind in legend:
            return None
        legend.add(kind)
        return text

    for i, ob in enumerate(scenario.obstacles):
        name = ob.name or f"obstacle {i}"
        if ob.kind == "known":
            ax.add_patch(_patch(ob.polygon, facecolor=KNOWN, edgecolor="black", lw=0.6, zorder=2,
                                label=once("known", "obstacle (known)")))
        elif ob.kind == "hidden":
            ax.add_patch(_patch(ob.polygon, facecolor="none", edgecolor=HIDDEN, hatch="///", lw=1.0, zorder=2,
                                label=once("hidden", "obstacle (hidden until seen)")))
            c = np.asarray(ob.polygon, dtype=float).mean(axis=0)
            when = f"seen at {seen[i]:.0f} s" if i in seen else "never seen"
            ax.annotate(f"{name}\n{when}", (c[1], c[0]), fontsize=7, color=HIDDEN, ha="center", va="center",
                        zorder=6)
        else:
            ts = np.linspace(0.0, max(t_end, 0.0), 200)
            centres = np.array([obstacle_polygon_at(ob, t).mean(axis=0) for t in ts])
            e, n = _en(centres)
            ax.plot(e, n, ls=":", color=MOVING, lw=1.2, zorder=2, label=once("moving path", "moving obstacle's path"))
            for t in times:
                ax.add_patch(_patch(obstacle_polygon_at(ob, t), facecolor="none", edgecolor=MOVING, lw=0.5,
                                    alpha=0.45, zorder=2))
            ax.add_patch(_patch(obstacle_polygon_at(ob, t_end), facecolor=MOVING, edgecolor="black", lw=0.6,
                                alpha=0.85, zorder=3, label=once("moving", f"moving obstacle (at {t_end:.0f} s)")))
            s = obstacle_polygon_at(ob, 0.0).mean(axis=0)
            ax.annotate(name, (s[1], s[0]), fontsize=7, color=MOVING, ha="center", va="bottom", zorder=6)


def snapshot_interval(duration_s: float, most: int = 30) -> float:
    """The hull-snapshot interval: the smallest of 5, 10, 20, 30, 60, 120, 300 s that gives at most ``most``
    snapshots over ``duration_s`` (a 200 s milliAmpere docking: 10 s; a 700 s Clipper crossing: 30 s)."""
    for dt in (5.0, 10.0, 20.0, 30.0, 60.0, 120.0, 300.0):
        if duration_s / dt <= most:
            return dt
    return 600.0


def snapshot_indices(t: np.ndarray, dt: float) -> list[int]:
    """The samples nearest to t0, t0 + dt, t0 + 2 dt, ... before the last one (drawn as the end)."""
    marks = np.arange(float(t[0]), float(t[-1]) - 1e-9, dt)
    idx = np.clip(np.searchsorted(t, marks - 1e-9), 0, len(t) - 1)
    return sorted(set(int(i) for i in idx) - {len(t) - 1})


def _style():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt, {"font.size": 9, "axes.titlesize": 10, "axes.grid": True, "grid.alpha": 0.3,
                 "legend.fontsize": 7.5, "legend.framealpha": 0.85, "savefig.dpi": 130}


class Skip(Exception):
    """A figure this run has no data for: the reason, printed instead of a blank figure."""


def save(fig, path: Path) -> Path:
    """Lay out, write (at the figures' resolution) and close ``fig``."""
    plt, style = _style()
    with plt.rc_context(style):
        fig.tight_layout()
        fig.savefig(path)
    plt.close(fig)
    return path


def _title(run: RunData) -> str:
    s = run.summary
    tail = f"{s.get('exit_reason')}"
    if s.get("time_to_target_s") is not None:
        tail += f" at {s['time_to_target_s']:.1f} s"
    how = (f"{run.method}, {run.scenario.control.mode}" if "planner" in run.scenario.roles
           else f"{run.scenario.control.mode}, station keeping")
    return f"{s.get('scenario', run.scenario.name)} ({how}): {tail}"


# -- the figures --------------------------------------------------------------------------------------------
def _routes(rec: Recording) -> list[tuple[float | None, np.ndarray, str]]:
    """Every route the planner searched (method A's route through its waypoints, method B's road-map path):
    (when, points, which)."""
    out = []
    for suffix, what in (("route", "route"), ("astar_path", "road-map path")):  # in GEOMETRY
        for entity in rec.find(suffix):
            method = entity.split("/")[1]
            # B's route is its road-map path (``astar_path`` in recordings before issue 16)
            label = "road-map path" if method == "method_b" else what
            method = f"method {method[7:].upper()}" if method.startswith("method_") else method.replace("_", " ")
            for t, strips in rec.strips(entity):
                for s in strips:
                    if len(s) >= 2:
                        out.append((t, s, f"{label} ({method})"))
    return out


def _waypoints(rec: Recording) -> list[tuple[float | None, np.ndarray]]:
    return [row for entity in rec.find("waypoints") for row in rec.points(entity) if len(row[1])]


def figure_trajectory(run: RunData) -> "Figure":
    """Figure (a): the run on the harbor, north up."""
    plt, style = _style()
    sc, t, eta, hull = run.scenario, run.t, run.eta, run.hull
    with plt.rc_context(style):
        poly = np.asarray(sc.harbor.polygon, dtype=float)
        span = np.ptp(poly, axis=0)
        width = 6.0  # the map's; the legend goes to its right
        height = min(10.0, max(4.0, width * float(span[0]) / max(float(span[1]), 1e-9) * 0.9 + 1.0))
        fig, ax = plt.subplots(figsize=(width + 2.6, height))
        ax.grid(False)
        draw_harbor(ax, sc)
        dt = snapshot_interval(float(t[-1] - t[0]))
        snaps = snapshot_indices(t, dt)
        draw_obstacles(ax, sc, times=[t[i] for i in snaps], t_end=float(t[-1]), events=run.events)
        target = "dock" if "planner" in sc.roles else "station-keeping target"
        ax.add_patch(_patch(hull_outline(hull, sc.dock.pose), facecolor=DOCK, edgecolor="black", lw=0.6, alpha=0.6,
                            zorder=3, label=target))
        rec = run.recording
        if rec is not None:
            routes = _routes(rec)
            for k, (when, pts, what) in enumerate(routes):
                last = k == len(routes) - 1
                e, n = _en(pts)
                ax.plot(e, n, ls="--", color=ROUTE, lw=1.4 if last else 0.8, alpha=1.0 if last else 0.5, zorder=3,
                        label=(what + (f", from {when:.0f} s" if when else "")) if last else
                        (f"earlier {what}" if k == 0 else None))
            wps = _waypoints(rec)
            if wps:
                e, n = _en(wps[-1][1])
                ax.plot(e, n, ls="none", marker="D", ms=4, color=ROUTE, markeredgecolor="black", mew=0.5, zorder=5,
                        label="waypoints")
            plans = rec.strips(_entity().plan_path)
            if plans and plans[0][1]:
                e, n = _en(plans[0][1][0])
                ax.plot(e, n, ls="-.", color=PLAN, lw=1.0, zorder=3,
                        label=f"first plan (t = {plans[0][0] or 0.0:.0f} s)")
        _draw_vessel(ax, t, eta, hull, snaps, dt, labels=True)
        north_up(ax, np.vstack([poly, eta[:, :2]]))
        ax.set_title(_title(run))
        ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
        # a run that keeps to a corner of a large harbor (station keeping: the Clipper within 40 m in 600 m) gets
        # a zoomed inset of where it went, the same drawing at a readable scale
        near = np.vstack([eta[:, :2], hull_outline(hull, sc.dock.pose)]
                         + [hull_outline(hull, eta[i]) for i in (*snaps, len(eta) - 1)])
        lo, hi = near.min(axis=0), near.max(axis=0)
        if float(max(hi - lo)) < 0.2 * float(max(span)):
            mid = (lo + hi) / 2  # the inset in the corner of the axes farthest from what it zooms into
            centre = poly.min(axis=0) + span / 2
            inset = ax.inset_axes([0.02 if mid[1] > centre[1] else 0.52, 0.52 if mid[0] < centre[0] else 0.02,
                                   0.46, 0.46])
            inset.set_facecolor(WATER)
            inset.grid(False)
            inset.add_patch(_patch(hull_outline(hull, sc.dock.pose), facecolor=DOCK, edgecolor="black", lw=0.6,
                                   alpha=0.6, zorder=3))
            _draw_vessel(inset, t, eta, hull, snaps, dt, labels=False)
            north_up(inset, np.vstack([lo, hi]), pad=0.12)
            inset.set_xlabel("")
            inset.set_ylabel("")
            inset.tick_params(labelsize=6)
            inset.set_title("zoomed", fontsize=7, pad=2)
            ax.indicate_inset_zoom(inset, edgecolor="black", alpha=0.6)
    return fig


def _draw_vessel(ax, t, eta, hull, snaps, dt, labels: bool) -> None:
    """The hull at each snapshot, the track, the end hull, start and end marks."""
    for k, i in enumerate(snaps):
        ax.add_patch(_patch(hull_outline(hull, eta[i]), facecolor="none", edgecolor=HULL, lw=0.6, alpha=0.8,
                            zorder=4, label=f"hull every {dt:.0f} s" if k == 0 and labels else None))
    e, n = _en(eta[:, :2])
    ax.plot(e, n, color=TRACK, lw=1.3, zorder=4, label="simulated track" if labels else None)
    ax.add_patch(_patch(hull_outline(hull, eta[-1]), facecolor="#d62728", edgecolor="black", lw=0.6, alpha=0.7,
                        zorder=5, label=f"end ({t[-1]:.1f} s)" if labels else None))
    ax.plot([eta[0, 1]], [eta[0, 0]], marker="o", ms=6, color="white", markeredgecolor="black", zorder=6,
            label="start" if labels else None)
    ax.plot([eta[-1, 1]], [eta[-1, 0]], marker="X", ms=7, color="#d62728", markeredgecolor="black", zorder=6)


def _dock_lines(ax, t, values, labels, colours):
    for v, lab, c in zip(values, labels, colours):
        ax.axhline(v, ls="--", lw=0.9, color=c, alpha=0.8, label=lab)


def _reached(ax, run: RunData) -> None:
    t = run.summary.get("time_to_target_s")
    if t is not None:
        ax.axvline(float(t), color=DOCK, lw=0.9, ls=":", label=f"dock reached ({float(t):.1f} s)")


def figure_eta(run: RunData) -> "Figure":
    """Figure (b): position (m) and heading (deg) over sim time."""
    plt, style = _style()
    t, eta, dock = run.t, run.eta, run.scenario.dock.pose
    with plt.rc_context(style):
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(7.5, 5.5), sharex=True)
        a1.plot(t, eta[:, 0], color="tab:blue", label="x (north)")
        a1.plot(t, eta[:, 1], color="tab:orange", label="y (east)")
        _dock_lines(a1, t, dock[:2], ("dock x", "dock y"), ("tab:blue", "tab:orange"))
        _reached(a1, run)
        a1.set_ylabel("position (m)")
        a1.set_title(f"η: pose over time ({_title(run)})")
        a1.legend(loc="best", ncol=2)
        psi = np.degrees(np.unwrap(eta[:, 2]))
        target = math.degrees(dock[2])
        target += 360.0 * round((psi[-1] - target) / 360.0)  # the dock heading on the branch the vessel ends on
        a2.plot(t, psi, color="tab:green", label="ψ (heading, unwrapped)")
        a2.axhline(target, ls="--", lw=0.9, color="tab:green", alpha=0.8, label="dock ψ")
        _reached(a2, run)
        a2.set_ylabel("heading (deg)")
        a2.set_xlabel("sim time (s)")
        a2.legend(loc="best")
    return fig


def figure_nu(run: RunData) -> "Figure":
    """Figure (c): body velocities over sim time."""
    plt, style = _style()
    t, nu = run.t, run.nu
    with plt.rc_context(style):
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(7.5, 5.0), sharex=True)
        a1.plot(t, nu[:, 0], label="u (surge)")
        a1.plot(t, nu[:, 1], label="v (sway)")
        a1.set_ylabel("velocity (m/s)")
        a1.set_title(f"ν: body velocities ({_title(run)})")
        a1.legend(loc="best")
        a2.plot(t, np.degrees(nu[:, 2]), color="tab:green", label="r (yaw rate)")
        a2.set_ylabel("yaw rate (deg/s)")
        a2.set_xlabel("sim time (s)")
        a2.legend(loc="best")
    return fig


def _is_angle(run: RunData, name: str) -> bool:
    unit = run.command_unit(name)
    return unit in ("rad", "deg") or (not unit and name.lower().startswith(("alpha", "azimuth", "angle")))


def figure_tau(run: RunData) -> "Figure":
    """Figure (d): τ commanded against achieved (from the recording) and the thruster commands applied (from the
    journal; azimuths in deg). Skipped only when there is neither."""
    plt, style = _style()
    E = _entity()
    rec = run.recording
    tau = {}
    if rec is not None:
        for axis in ("X", "Y", "N"):
            tau[axis] = (rec.scalars(f"{E.tau}/{axis}"), rec.scalars(f"{E.tau_achieved}/{axis}"))
    has_tau = any(a is not None or b is not None for a, b in tau.values())
    forces = [n for n in run.commands if not _is_angle(run, n) and np.isfinite(run.commands[n]).any()]
    angles = [n for n in run.commands if _is_angle(run, n) and np.isfinite(run.commands[n]).any()]
    if not has_tau and not forces and not angles:
        why = run.recording_error or "the recording holds no controller/tau"
        raise Skip(f"no τ in the recording ({why}) and no thruster commands in trajectory.csv")
    panels = (["X", "Y", "N"] if has_tau else []) + (["forces"] if forces else []) + (["angles"] if angles else [])
    with plt.rc_context(style):
        fig, axes = plt.subplots(len(panels), 1, figsize=(7.5, 1.9 * len(panels) + 0.8), sharex=True, squeeze=False)
        axes = axes[:, 0]
        for ax, what in zip(axes, panels):
            if what in ("X", "Y", "N"):
                desired, achieved = tau[what]
                unit = "N·m" if what == "N" else "N"
                if desired is not None:
                    ax.plot(*desired, color="tab:blue", lw=1.0, label=f"{what} commanded")
                if achieved is not None:
                    ax.plot(*achieved, color="tab:red", lw=1.0, ls="--", label=f"{what} achieved")
                ax.set_ylabel(f"{what} ({unit})")
                ax.legend(loc="best", ncol=2)
            elif what == "forces":
                for n in forces:
                    ax.step(run.t, run.commands[n], where="post", lw=0.9, label=n)
                units = sorted({run.command_unit(n) or "?" for n in forces})
                ax.set_ylabel(f"thrust ({', '.join(units)})")
                ax.legend(loc="best", ncol=min(len(forces), 4))
            else:
                for n in angles:
                    v = run.commands[n]
                    v = v if run.command_unit(n) == "deg" else np.degrees(v)
                    ax.step(run.t, v, where="post", lw=0.9, label=n)
                ax.set_ylabel("azimuth (deg)")
                ax.legend(loc="best", ncol=min(len(angles), 4))
        title = "τ commanded vs achieved, thruster commands" if has_tau else "thruster commands"
        if has_tau and all(d is None for d, _ in tau.values()):
            title = ("τ achieved (open loop: the plan's thrust replayed, nothing commanded)"
                     if run.scenario.control.mode == "open_loop" else "τ achieved (no τ commanded recorded)")
            title += ", thruster commands"
        if not has_tau:
            title += f" (no τ: {run.recording_error or 'none recorded'})"
        axes[0].set_title(f"{title}\n{_title(run)}")
        axes[-1].set_xlabel("sim time (s)")
    return fig


def figure_solves(run: RunData) -> "Figure":
    """Figure (e): each plan's solve time over sim time (failed ones marked) and its iterations."""
    if "planner" not in run.scenario.roles:
        raise Skip("no planner in this run (control only)")
    rec = run.recording
    if rec is None:
        raise Skip(f"the solve times are only in the recording: {run.recording_error}")
    E = _entity()
    times = rec.scalars(f"{E.solve}/time_s")
    if times is None:
        raise Skip(f"{run.path / 'recording.rrd'} holds no {E.solve}/time_s")
    iters = rec.scalars(f"{E.solve}/iterations")
    success = rec.scalars(f"{E.solve}/success")
    plt, style = _style()
    t, s = times
    ok = np.ones(len(t), dtype=bool)
    if success is not None and len(success[0]) == len(t):
        ok = success[1] > 0.5
    solved = s > 0  # a hold or no-path plan is published with no solve behind it (time 0)
    ok &= solved
    failed = solved & ~ok
    if not solved.any():
        raise Skip(f"no plan of this run was solved ({len(t)} plans, all holds or no path)")
    period = run.scenario.planner.period_s
    with plt.rc_context(style):
        fig, axes = plt.subplots(2 if iters is not None else 1, 1, figsize=(7.5, 4.8 if iters is not None else 3.0),
                                 sharex=True, squeeze=False)
        a1 = axes[0, 0]
        a1.plot(t[ok], s[ok] * 1e3, "o", ms=3.5, color="tab:blue", label=f"solved ({int(ok.sum())})")
        if failed.any():
            a1.plot(t[failed], s[failed] * 1e3, "x", ms=6, color="tab:red", label=f"failed ({int(failed.sum())})")
        med = float(np.median(s[solved])) * 1e3
        a1.axhline(med, ls="--", lw=0.8, color="gray", label=f"median {med:.0f} ms")
        if period < 3 * float(np.max(s)):
            a1.axhline(period * 1e3, ls=":", lw=0.9, color="black", label=f"replan period {period:g} s")
        a1.set_yscale("log")
        from matplotlib.ticker import ScalarFormatter

        a1.yaxis.set_major_formatter(ScalarFormatter())
        a1.set_ylabel("solve time (ms)")
        pl = run.summary.get("planner") or {}
        names = [str(pl.get("method", run.method))]
        for key in ("solver", "linear_solver"):
            v = pl.get(key)
            v = [x for x in (v if isinstance(v, list) else [v]) if x and x not in ("hold", "none")]
            names += [", ".join(map(str, v))] if v else []
        held = f", {int((~solved).sum())} without a solve (hold, no path)" if (~solved).any() else ""
        a1.set_title(f"planner solves: {int(solved.sum())} of {len(t)} plans{held}; {', '.join(names)}\n{_title(run)}")
        a1.legend(loc="best")
        if iters is not None:
            a2 = axes[1, 0]
            keep = np.isin(iters[0], t[solved]) if len(iters[0]) == len(t) else np.ones(len(iters[0]), dtype=bool)
            a2.plot(iters[0][keep], iters[1][keep], "s", ms=3, color="tab:purple", label="iterations")
            a2.set_ylabel("iterations")
            a2.legend(loc="best")
        axes[-1, 0].set_xlabel("sim time (s)")
    return fig


DRAW = {"trajectory": figure_trajectory, "eta": figure_eta, "nu": figure_nu, "tau": figure_tau,
        "solves": figure_solves}
"""Figure name -> the function drawing it (a matplotlib Figure, or ``Skip`` with the reason)."""


def write_figures(run: RunData, out_dir: str | Path | None = None) -> list[tuple[str, Path | None, str]]:
    """Every figure of ``run`` into ``out_dir`` (default ``RUN_DIR/figures``): (name, path or None, why skipped)."""
    out = Path(out_dir) if out_dir is not None else run.path / "figures"
    out.mkdir(parents=True, exist_ok=True)
    done: list[tuple[str, Path | None, str]] = []
    for name, draw in DRAW.items():
        target = out / f"{name}.png"
        try:
            fig = draw(run)
        except Skip as why:
            if target.exists():
                target.unlink()  # a figure of an earlier run into the same folder would pass for this one's
            done.append((name, None, str(why)))
            continue
        done.append((name, save(fig, target), ""))
    return done
