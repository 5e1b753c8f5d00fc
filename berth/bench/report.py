"""The tables and figures of a ``berth bench`` sweep, from its ``results.jsonl``.

Per vessel x method, over all classes and per class: runs, success rate (docked without touching land or an
obstacle), collisions, dock time, path length, minimum clearance, the planner's solve times and failed solves.
Written as ``table.md``, ``table.csv`` and ``table.png``; ``harbors.png`` draws every harbor of the sweep.

How the per-run figures are combined: dock time and path length are medians over the docked runs (path length
over all runs too, in the CSV); minimum clearance is the smallest and the median over the runs; the solve time
columns are the median of the runs' medians, the median of their 95th percentiles and the largest of their
maxima; failed solves and fallbacks are totals.
"""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from .harbors import CLASSES, Harbor, hull_of

__all__ = ["aggregate", "write_report", "draw_harbors", "markdown_table", "COLUMNS"]

RESULTS = "results.jsonl"
COLUMNS = ("vessel", "class", "method", "runs", "success_rate", "docked", "collisions", "dock_time_median_s",
           "path_length_median_m", "min_clearance_min_m", "min_clearance_median_m", "solve_median_s", "solve_p95_s",
           "solve_max_s", "solves", "failed_solves", "fallbacks", "wall_time_median_s", "exit_reasons")


def _values(rows: Iterable[dict], key: str) -> list[float]:
    out = []
    for r in rows:
        v = r.get(key)
        if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
            out.append(float(v))
    return out


def _median(xs: Sequence[float]) -> float | None:
    return float(np.median(xs)) if xs else None


def _group(rows: Sequence[dict], vessel: str, klass: str, method: str) -> dict[str, Any]:
    docked = [r for r in rows if r.get("success")]
    reasons: dict[str, int] = {}
    for r in rows:
        reasons[str(r.get("exit_reason"))] = reasons.get(str(r.get("exit_reason")), 0) + 1
    clear = _values(rows, "min_clearance_m")
    p95 = _values(rows, "solve_time_p95_s")
    mx = _values(rows, "solve_time_max_s")
    return {
        "vessel": vessel, "class": klass, "method": method, "runs": len(rows),
        "success_rate": len(docked) / len(rows) if rows else None,
        "docked": sum(bool(r.get("docked")) for r in rows),
        "collisions": sum(bool(r.get("collided")) for r in rows),
        "dock_time_median_s": _median(_values(docked, "dock_time_s")),
        "path_length_median_m": _median(_values(docked, "path_length_m")),
        "path_length_all_median_m": _median(_values(rows, "path_length_m")),
        "min_clearance_min_m": min(clear) if clear else None,
        "min_clearance_median_m": _median(clear),
        "solve_median_s": _median(_values(rows, "solve_time_median_s")),
        "solve_p95_s": _median(p95),
        "solve_max_s": max(mx) if mx else None,
        "solves": int(sum(_values(rows, "solves"))),
        "failed_solves": int(sum(_values(rows, "failed_solves"))),
        "fallbacks": int(sum(_values(rows, "fallbacks"))),
        "wall_time_median_s": _median(_values(rows, "wall_time_s")),
        "exit_reasons": ", ".join(f"{k} {v}" for k, v in sorted(reasons.items(), key=lambda kv: -kv[1])),
    }


def _order(values: Iterable[str], preferred: Sequence[str]) -> list[str]:
    vs = set(values)
    return [v for v in preferred if v in vs] + sorted(vs - set(preferred))


def aggregate(rows: Sequence[dict]) -> list[dict[str, Any]]:
    """One row per (vessel, class, method), plus class ``all`` per (vessel, method), in a stable order."""
    out = []
    for vessel in sorted({r["vessel"] for r in rows}):
        vrows = [r for r in rows if r["vessel"] == vessel]
        methods = _order((r["method"] for r in vrows), ("direct", "A", "B", "hybrid"))
        classes = _order((r["class"] for r in vrows), CLASSES)
        for klass in ["all"] + classes:
            for m in methods:
                g = [r for r in vrows if r["method"] == m and (klass == "all" or r["class"] == klass)]
                if g:
                    out.append(_group(g, vessel, klass, m))
    return out


def _fmt(v: Any, digits: int = 1) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def markdown_table(groups: Sequence[dict], klass: str | None = "all") -> str:
    """The markdown table of ``groups`` (those of one class, or all of them with ``klass=None``)."""
    head = ("vessel", "class", "method", "runs", "success", "collisions", "dock time (s)", "path (m)",
            "min clearance (m) min / median", "solve (s) median / p95 / max", "failed solves", "fallbacks",
            "exit reasons")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for g in groups:
        if klass is not None and g["class"] != klass:
            continue
        ok = round((g["success_rate"] or 0.0) * g["runs"])
        rate = "–" if g["success_rate"] is None else f"{100 * g['success_rate']:.0f} % ({ok}/{g['runs']})"
        cells = (g["vessel"], g["class"], g["method"], str(g["runs"]), rate, str(g["collisions"]),
                 _fmt(g["dock_time_median_s"]), _fmt(g["path_length_median_m"]),
                 f"{_fmt(g['min_clearance_min_m'], 2)} / {_fmt(g['min_clearance_median_m'], 2)}",
                 f"{_fmt(g['solve_median_s'], 3)} / {_fmt(g['solve_p95_s'], 3)} / {_fmt(g['solve_max_s'], 3)}",
                 str(g["failed_solves"]), str(g["fallbacks"]), g["exit_reasons"])
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def read_rows(out: Path) -> list[dict]:
    """The records of ``out/results.jsonl`` (an unreadable line, e.g. one cut short by a crash, is skipped)."""
    rows = []
    path = Path(out) / RESULTS
    if not path.is_file():
        return rows
    for line in path.read_text().splitlines():
        try:
            row = json.loads(line)
        except ValueError:
            continue
        if isinstance(row, dict) and {"vessel", "class", "seed", "method"} <= row.keys():
            rows.append(row)
    return rows


def _figure(groups: Sequence[dict], rows: Sequence[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    vessels = sorted({g["vessel"] for g in groups})
    fig, axes = plt.subplots(len(vessels), 3, figsize=(15, 4.2 * len(vessels)), squeeze=False)
    for vi, vessel in enumerate(vessels):
        vg = [g for g in groups if g["vessel"] == vessel]
        methods = _order((g["method"] for g in vg), ("direct", "A", "B", "hybrid"))
        classes = _order((g["class"] for g in vg if g["class"] != "all"), CLASSES) + ["all"]
        width = 0.8 / max(len(methods), 1)
        x = np.arange(len(classes))
        for col, (key, label) in enumerate((("success_rate", "success rate"), ("collisions", "collisions (runs)"))):
            ax = axes[vi][col]
            for mi, m in enumerate(methods):
                vals = []
                for c in classes:
                    g = next((g for g in vg if g["class"] == c and g["method"] == m), None)
                    vals.append(0.0 if g is None or g[key] is None else float(g[key]))
                ax.bar(x + (mi - (len(methods) - 1) / 2) * width, vals, width, label=m)
            ax.set_xticks(x, classes)
            ax.set_title(f"{vessel}: {label}")
            if key == "success_rate":
                ax.set_ylim(0, 1.05)
            else:  # whole runs, from 0 (a sweep without a collision keeps a readable axis)
                ax.set_ylim(0, max([1.0] + [float(g[key] or 0) for g in vg]) * 1.1)
                ax.yaxis.get_major_locator().set_params(integer=True)
            ax.legend(title="method", fontsize=8)
            ax.grid(axis="y", alpha=0.3)
        ax = axes[vi][2]
        data = [[v for v in _values([r for r in rows if r["vessel"] == vessel and r["method"] == m],
                                    "solve_time_median_s")] for m in methods]
        if any(data):
            ax.boxplot([d if d else [math.nan] for d in data], tick_labels=methods)
        ax.set_title(f"{vessel}: solve time, run medians (s)")
        ax.set_yscale("log")
        ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write_report(out: str | Path) -> dict[str, Path]:
    """Write table.md, table.csv, table.png (and harbors.png, from ``out/harbors/``) into ``out``; return the
    paths. Raises FileNotFoundError when ``out`` holds no results."""
    out = Path(out)
    rows = read_rows(out)
    if not rows:
        raise FileNotFoundError(f"{out / RESULTS}: no results; run `berth bench run --out {out}` first")
    groups = aggregate(rows)
    paths = {"md": out / "table.md", "csv": out / "table.csv", "png": out / "table.png"}
    classes = _order((g["class"] for g in groups if g["class"] != "all"), CLASSES)
    md = [f"# berth bench: {out}", "", f"{len(rows)} runs.", "", "## All classes", "", markdown_table(groups), ""]
    for c in classes:
        md += [f"## {c}", "", markdown_table(groups, c), ""]
    md += ["Success: docked without touching land or an obstacle. Dock time and path length: medians over the "
           "successful runs. Min clearance: recomputed from each trajectory (`berth.testing.clearance`), smallest / "
           "median over the runs. Solve time: median of the runs' medians / median of their p95 / largest "
           "maximum. Failed solves and fallbacks: totals.", ""]
    paths["md"].write_text("\n".join(md))
    with open(paths["csv"], "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(COLUMNS) + ["path_length_all_median_m"])
        w.writeheader()
        for g in groups:
            w.writerow({k: ("" if v is None else v) for k, v in g.items()})
    _figure(groups, rows, paths["png"])
    harbors = _saved_harbors(out)
    if harbors:
        paths["harbors"] = out / "harbors.png"
        draw_harbors(harbors, paths["harbors"])
    return paths


def _saved_harbors(out: Path) -> list[Harbor]:
    from .runner import load_harbor

    found = []
    for p in sorted((out / "harbors").glob("*.json")):
        try:
            found.append(load_harbor(p))
        except (OSError, ValueError, KeyError, TypeError):
            continue
    order = {c: i for i, c in enumerate(CLASSES)}
    return sorted(found, key=lambda h: (h.vessel, order.get(h.klass, 99), h.seed))


def _hull_xy(vessel: str, pose) -> np.ndarray:
    x, y, psi = pose
    c, s = math.cos(psi), math.sin(psi)
    hull = hull_of(vessel)
    return np.array([(x + c * bx - s * by, y + s * bx + c * by) for bx, by in hull])


def draw_harbors(harbors: Sequence[Harbor], path: str | Path) -> Path:
    """All ``harbors`` in one grid (a column per class, a row per seed; east to the right, north up): the water
    outline with the quay thick, the obstacles filled, the start hull blue, the dock hull green."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon as Patch

    path = Path(path)
    if not harbors:
        raise ValueError("no harbors to draw")
    cols = _order({h.klass for h in harbors}, CLASSES)
    grid: dict[tuple[str, str], list[Harbor]] = {}
    for h in harbors:
        grid.setdefault((h.vessel, h.klass), []).append(h)
    vessels = sorted({h.vessel for h in harbors})
    rows_per_vessel = {v: max(len(grid.get((v, c), [])) for c in cols) for v in vessels}
    nrows = sum(rows_per_vessel.values())
    fig, axes = plt.subplots(nrows, len(cols), figsize=(2.6 * len(cols), 3.6 * nrows), squeeze=False)
    r0 = 0
    for v in vessels:
        for ci, c in enumerate(cols):
            cell = grid.get((v, c), [])
            for ri in range(rows_per_vessel[v]):
                ax = axes[r0 + ri][ci]
                if ri >= len(cell):
                    ax.axis("off")
                    continue
                h = cell[ri]
                poly = np.array(h.polygon)
                ax.add_patch(Patch(poly[:, ::-1], closed=True, facecolor="#dcecf7", edgecolor="black", lw=1))
                i, j = h.quay
                ax.plot([poly[i, 1], poly[j, 1]], [poly[i, 0], poly[j, 0]], color="saddlebrown", lw=4)
                for ob in h.obstacles:
                    ob = np.array(ob)
                    ax.add_patch(Patch(ob[:, ::-1], closed=True, facecolor="dimgray", edgecolor="black", lw=0.5))
                for pose, colour in ((h.start, "tab:blue"), (h.dock, "tab:green")):
                    hull = _hull_xy(h.vessel, pose)
                    ax.add_patch(Patch(hull[:, ::-1], closed=True, facecolor=colour, edgecolor="black", lw=0.5))
                title = f"{c} / seed {h.seed}" + (f"\n{h.variant}" if h.variant else "")
                if h.gap_m is not None:
                    title += f"\ngap {h.gap_m:.1f} m"
                ax.set_title(title if len(vessels) == 1 else f"{v}\n{title}", fontsize=9)
                ax.set_xlim(poly[:, 1].min() - 2, poly[:, 1].max() + 2)
                ax.set_ylim(poly[:, 0].min() - 2, poly[:, 0].max() + 2)
                ax.set_aspect("equal")
                ax.tick_params(labelsize=7)
        r0 += rows_per_vessel[v]
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
