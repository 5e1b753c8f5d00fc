"""``berth compare RUN_A RUN_B ... [--out DIR]``: finished runs side by side.

Prints a table of the runs' summary figures (a column per run: scenario, method, exit reason, docked, time to
target, final position and heading error, min clearance, collided, solves, solve time median / p95, failed
solves, real-time factor) and writes it into ``DIR`` as ``compare.md`` (the same table) and ``compare.csv``
(a row per run, numbers unrounded in SI units: s, m, deg), with ``trajectories.png``: the runs' tracks overlaid on
the harbor, north up, a colour per run. Runs on different harbors are said to be so, and each harbor's outline is
drawn in its run's colour. ``DIR`` defaults to ``compare/`` beside the runs (in the folder holding them).

Everything comes from the run directories' ``summary.json``, ``scenario.json`` and ``trajectory.csv``; the
recording is not read. Exit status 0, or 2 for bad input (a missing or malformed run directory, fewer than two).
"""
from __future__ import annotations

import argparse
import csv
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Sequence

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

from .figures import (DOCK, RunData, RunDirError, _en, _patch, _style, draw_harbor, draw_obstacles, hull_outline,
                      load_run, north_up, save)

__all__ = ["main", "rows", "Column", "COLUMNS", "markdown", "text_table", "write_csv", "figure_overlay",
           "same_harbor", "run_names"]


@dataclass(frozen=True)
class Column:
    key: str
    """The CSV column."""
    label: str
    """The table's row label (with its unit)."""
    value: Callable[[dict], Any]
    """From a run's summary.json: the value, None where it has none."""
    digits: int = 2


def _planner(s: dict) -> dict:
    return s.get("planner") or {}


def _solve(s: dict, key: str) -> float | None:
    v = (_planner(s).get("solve_time_s") or {}).get(key)
    return None if v is None else float(v)


COLUMNS: tuple[Column, ...] = (
    Column("scenario", "scenario", lambda s: s.get("scenario")),
    Column("method", "method", lambda s: _planner(s).get("method") or s.get("method")),
    Column("control", "control", lambda s: s.get("control")),
    Column("exit_reason", "exit reason", lambda s: s.get("exit_reason")),
    Column("docked", "docked", lambda s: s.get("docked")),
    Column("time_to_target_s", "time to target (s)", lambda s: s.get("time_to_target_s"), 1),
    Column("final_position_error_m", "final position error (m)", lambda s: s.get("final_position_error_m")),
    Column("final_heading_error_deg", "final heading error (deg)", lambda s: s.get("final_heading_error_deg"), 1),
    Column("min_clearance_m", "min clearance (m)", lambda s: s.get("min_clearance_m")),
    Column("min_clearance_against", "min clearance against", lambda s: s.get("min_clearance_against")),
    Column("collided", "collided", lambda s: s.get("collided")),
    Column("solves", "solves", lambda s: _planner(s).get("solves")),
    Column("solve_median_s", "solve time median (ms)", lambda s: _solve(s, "median"), 0),
    Column("solve_p95_s", "solve time p95 (ms)", lambda s: _solve(s, "p95"), 0),
    Column("failures", "failed solves", lambda s: _planner(s).get("failures")),
    Column("real_time_factor", "real-time factor", lambda s: s.get("real_time_factor"), 1),
    Column("sim_time_s", "sim time (s)", lambda s: s.get("sim_time_s"), 1),
)
_MS = {"solve_median_s", "solve_p95_s"}  # stored in s (CSV), shown in ms (tables)


def run_names(runs: Sequence[RunData]) -> list[str]:
    """A short, distinct name per run: its folder's name, with as many parent folders as it takes to tell two
    apart (``a/run`` and ``b/run``)."""
    parts = [run.path.resolve().parts for run in runs]
    depth = 1
    while depth < max(len(p) for p in parts):
        names = ["/".join(p[-depth:]) for p in parts]
        if len(set(names)) == len(names) or len({str(r.path.resolve()) for r in runs}) < len(runs):
            break
        depth += 1
    return ["/".join(p[-depth:]) for p in parts]


def rows(runs: Sequence[RunData]) -> list[dict[str, Any]]:
    """One dict per run: ``run`` (its name), ``path`` and every column's value as in its summary."""
    out = []
    for name, run in zip(run_names(runs), runs):
        row: dict[str, Any] = {"run": name, "path": str(run.path)}
        for c in COLUMNS:
            row[c.key] = c.value(run.summary)
        out.append(row)
    return out


def _cell(col: Column, v: Any) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, float)) and col.key in _MS:
        return f"{float(v) * 1e3:.{col.digits}f}"
    if isinstance(v, float):
        return f"{v:.{col.digits}f}"
    if isinstance(v, list):
        return ", ".join(map(str, v))
    return str(v)


def _grid(table: Sequence[dict]) -> tuple[list[str], list[list[str]]]:
    head = ["", *[r["run"] for r in table]]
    body = [[c.label, *[_cell(c, r[c.key]) for r in table]] for c in COLUMNS]
    return head, body


def text_table(table: Sequence[dict]) -> str:
    """The table for a terminal: a row per figure, a column per run."""
    head, body = _grid(table)
    widths = [max(len(line[i]) for line in [head, *body]) for i in range(len(head))]
    fmt = lambda line: "  ".join(cell.ljust(w) if i == 0 else cell.rjust(w)  # noqa: E731
                                 for i, (cell, w) in enumerate(zip(line, widths))).rstrip()
    return "\n".join([fmt(head), "  ".join("-" * w for w in widths), *map(fmt, body)])


def markdown(table: Sequence[dict], notes: Sequence[str] = ()) -> str:
    head, body = _grid(table)
    lines = ["# berth compare", "", "| " + " | ".join(head) + " |", "|---|" + "---:|" * (len(head) - 1)]
    lines += ["| " + " | ".join(line) + " |" for line in body]
    lines += ["", *[f"- {r['run']}: `{r['path']}`" for r in table]]
    if notes:
        lines += ["", *notes]
    return "\n".join(lines) + "\n"


def write_csv(table: Sequence[dict], path: Path) -> Path:
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["run", "path", *[c.key for c in COLUMNS]])
        w.writeheader()
        for r in table:
            w.writerow({k: ("" if v is None else v) for k, v in r.items()})
    return path


def _harbor_key(run: RunData) -> tuple:
    sc = run.scenario
    obstacles = tuple((tuple(map(tuple, o.polygon)), o.kind, tuple(o.velocity), tuple(map(tuple, o.path)))
                      for o in sc.obstacles)
    return tuple(map(tuple, sc.harbor.polygon)), sc.harbor.quay, obstacles


def same_harbor(runs: Sequence[RunData]) -> bool:
    """Whether every run had the same water, quay and obstacles."""
    return len({_harbor_key(r) for r in runs}) == 1


def figure_overlay(runs: Sequence[RunData], names: Sequence[str]) -> "Figure":
    """The runs' tracks on the harbor, north up, a colour per run (start o, end hull filled in the colour)."""
    plt, style = _style()
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    one = same_harbor(runs)
    with plt.rc_context(style):
        pts = np.vstack([np.asarray(r.scenario.harbor.polygon, dtype=float) for r in runs]
                        + [r.eta[:, :2] for r in runs])
        span = np.ptp(pts, axis=0)
        height = min(10.0, max(4.0, 6.0 * float(span[0]) / max(float(span[1]), 1e-9) * 0.9 + 1.0))
        fig, ax = plt.subplots(figsize=(8.8, height))
        ax.grid(False)
        if one:
            sc = runs[0].scenario
            draw_harbor(ax, sc)
            draw_obstacles(ax, sc, t_end=max(float(r.t[-1]) for r in runs), events=())
        else:
            for k, run in enumerate(runs):
                c = colours[k % len(colours)]
                draw_harbor(ax, run.scenario, colour=c, fill=False, linestyle="--",
                            label=f"harbor of {names[k]}")
                for ob in run.scenario.obstacles:
                    ax.add_patch(_patch(ob.polygon, facecolor="none", edgecolor=c, hatch="//", lw=0.8, zorder=2))
        docks = {tuple(r.scenario.dock.pose) for r in runs}
        for k, run in enumerate(runs):
            c = colours[k % len(colours)]
            if k == 0 or len(docks) > 1:
                ax.add_patch(_patch(hull_outline(run.hull, run.scenario.dock.pose), facecolor=DOCK, alpha=0.45,
                                    edgecolor="black", lw=0.5, zorder=3,
                                    label="dock" if len(docks) == 1 else f"dock of {names[k]}"))
            s = run.summary
            e, n = _en(run.eta[:, :2])
            tail = f"{s.get('exit_reason')}" + (f" at {s['time_to_target_s']:.1f} s"
                                                if s.get("time_to_target_s") is not None else "")
            ax.plot(e, n, color=c, lw=1.4, zorder=4, label=f"{names[k]} ({run.method}): {tail}")
            ax.plot([e[0]], [n[0]], "o", color=c, markeredgecolor="black", ms=5, zorder=5)
            ax.add_patch(_patch(hull_outline(run.hull, run.eta[-1]), facecolor=c, edgecolor="black", lw=0.5,
                                alpha=0.7, zorder=5))
        north_up(ax, pts)
        title = "trajectories (o start, filled hull: end)"
        if not one:
            title += ": the runs are on DIFFERENT harbors"
        ax.set_title(title)
        handles, labels = ax.get_legend_handles_labels()
        unique = dict(zip(labels, handles))  # one "quay" entry, however many harbors
        ax.legend(unique.values(), unique.keys(), loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    return fig


def _default_out(run_dirs: Sequence[Path]) -> Path:
    parents = [str(p.resolve().parent) for p in run_dirs]
    try:
        common = Path(os.path.commonpath(parents))
    except ValueError:
        common = Path.cwd()
    if common == Path(common.anchor):
        common = Path.cwd()
    return common / "compare"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="berth compare", description="Finished runs side by side: a table of their "
                                "summaries (printed, and as compare.md and compare.csv) and their trajectories "
                                "overlaid on the harbor (trajectories.png).")
    p.add_argument("run_dirs", nargs="+", metavar="RUN_DIR", help="two or more run directories")
    p.add_argument("--out", metavar="DIR", help="where to write compare.md, compare.csv and trajectories.png "
                   "(default: compare/ in the folder holding the runs)")
    args = p.parse_args(argv)
    dirs = [Path(d) for d in args.run_dirs]
    if len(dirs) < 2:
        print(f"berth compare: give two or more run directories (got {dirs[0]}); "
              f"`berth review {dirs[0]} --png` draws one run", file=sys.stderr)
        return 2
    try:
        runs = [load_run(d) for d in dirs]
    except RunDirError as exc:
        print(f"berth compare: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else _default_out(dirs)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"berth compare: cannot create {out}: {exc.strerror or exc}; give another with --out DIR",
              file=sys.stderr)
        return 2
    table = rows(runs)
    notes = []
    if not same_harbor(runs):
        by = {}
        for r, run in zip(table, runs):
            by.setdefault(_harbor_key(run), []).append(r["run"])
        groups = "; ".join(", ".join(g) for g in by.values())
        notes.append(f"The runs are on different harbors (water, quay or obstacles differ): {groups}. "
                     "trajectories.png draws each harbor's outline in its run's colour.")
    print(text_table(table))
    for n in notes:
        print(f"\nNote: {n}")
    (out / "compare.md").write_text(markdown(table, notes))
    write_csv(table, out / "compare.csv")
    save(figure_overlay(runs, [r["run"] for r in table]), out / "trajectories.png")
    print()
    for name in ("compare.md", "compare.csv", "trajectories.png"):
        print(f"{name}: {out / name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
