"""Side-by-side solve times of the docking OCP: IPOPT (MUMPS, AMD) vs fatrop, in one process.

Run ``python -m benchmarks.bench_ocp [--repeats R]``. Solvers are interleaved repeat by repeat so machine noise hits
both alike; the table gives the median wall time of the solver call and the iteration count. Cases:

- milliAmpere (thesis objective 3.2.29), T = 120 s, N = 60, d = 3, 120 x 80 m box, from (60, 40, pi/2) at rest to
  (10, 40, pi): cold start (line guess) with 16 and 4 polygon rows, and a replan from the plan's own state at
  t = 10 s, cold and warm-started with ``shift``;
- Northern Clipper (3.2.32), T = 250 s, N = 25, 400 x 300 m box, from (100, 200, 0) at 1 m/s to (300, 150, 0);
- the hull's worst excursion outside the polygon between the constrained points (a corner turn), with
  constraints at the interval boundaries only and also at the collocation points.
"""
from __future__ import annotations

import argparse
import statistics
from collections.abc import Callable

import numpy as np

from planner.ocp.models import MilliAmpereModel, NorthernClipperModel, PlanningModel
from planner.ocp.problem import DockingOCP, OCPResult, OCPSettings, polygon_halfspaces, shift

__all__ = ["main", "hull_excursion"]

MA_BOX = [[0.0, 0.0], [120.0, 0.0], [120.0, 80.0], [0.0, 80.0]]
NC_BOX = [[0.0, 0.0], [400.0, 0.0], [400.0, 300.0], [0.0, 300.0]]


def hull_excursion(model: PlanningModel, result: OCPResult, polygon, samples_per_interval: int = 50) -> float:
    """Largest A (R1(psi) v_i + p) - b (m) over all hull vertices on a fine resampling of the collocation
    polynomials; <= 0 means the whole sampled plan is inside the polygon."""
    A, b = polygon_halfspaces(polygon)
    n = len(result.t) - 1
    xs = result.sample(np.linspace(result.t[0], result.t[-1], n * samples_per_interval + 1))
    c, s = np.cos(xs[:, 2]), np.sin(xs[:, 2])
    worst = -np.inf
    for vx, vy in model.hull:
        pts = np.vstack([xs[:, 0] + c * vx - s * vy, xs[:, 1] + s * vx + c * vy])
        worst = max(worst, float(np.max(A @ pts - b[:, None])))
    return worst


def _timed(label: str, runs: dict[str, Callable[[], OCPResult]], repeats: int) -> list[str]:
    times: dict[str, list[float]] = {k: [] for k in runs}
    last: dict[str, OCPResult] = {}
    for _ in range(repeats):
        for name, fn in runs.items():
            r = fn()
            times[name].append(r.solve_time_s)
            last[name] = r
    rows = []
    for name, r in last.items():
        rows.append(f"{label:<52} {name:<7} {1e3 * statistics.median(times[name]):9.1f} {r.iterations:6d}  "
                    f"{'ok' if r.success else 'FAILED'} {r.status if not r.success else ''}")
    return rows


def main(repeats: int = 5) -> list[str]:
    """Run the benchmark, print the table and return its rows."""
    rows = [f"{'case':<52} {'solver':<7} {'ms(med)':>9} {'iters':>6}"]
    ma = MilliAmpereModel()
    x0 = np.array([60.0, 40.0, np.pi / 2, 0.0, 0.0, 0.0])
    goal = (10.0, 40.0, np.pi)
    for rows_max in (16, 4):
        ocps = {s: DockingOCP(ma, OCPSettings(max_halfspaces=rows_max, solver=s)) for s in ("ipopt", "fatrop")}
        rows += _timed(f"milliAmpere N=60 T=120 cold, {rows_max} rows",
                       {s: (lambda o=o: o.solve(x0, goal, polygon=MA_BOX)) for s, o in ocps.items()}, repeats)
        base = {s: o.solve(x0, goal, polygon=MA_BOX) for s, o in ocps.items()}
        x10 = {s: b.sample(10.0)[0] for s, b in base.items()}
        rows += _timed(f"  replan at 10 s, cold, {rows_max} rows",
                       {s: (lambda o=o, s=s: o.solve(x10[s], goal, polygon=MA_BOX, t0=10.0))
                        for s, o in ocps.items()}, repeats)
        rows += _timed(f"  replan at 10 s, shift() warm start, {rows_max} rows",
                       {s: (lambda o=o, s=s: o.solve(x10[s], goal, polygon=MA_BOX, t0=10.0,
                                                     warm_start=shift(base[s], 10.0)))
                        for s, o in ocps.items()}, repeats)
    nc = NorthernClipperModel()
    nc_x0 = np.array([100.0, 200.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    nc_ocps = {s: DockingOCP(nc, OCPSettings(horizon_s=250.0, intervals=25, solver=s, max_iter=500))
               for s in ("ipopt", "fatrop")}
    rows += _timed("Northern Clipper N=25 T=250 cold, 16 rows",
                   {s: (lambda o=o: o.solve(nc_x0, (300.0, 150.0, 0.0), polygon=NC_BOX)) for s, o in nc_ocps.items()},
                   max(1, repeats // 2))
    corner_x0, corner_goal = np.array([20.0, 20.0, 0.0, 1.0, 0.0, 0.0]), (3.0, 3.0, 0.75 * np.pi)
    for at_colloc in (False, True):
        ocp = DockingOCP(ma, OCPSettings(max_halfspaces=4, spatial_at_collocation=at_colloc))
        r = ocp.solve(corner_x0, corner_goal, polygon=MA_BOX)
        rows.append(f"corner turn, constraints at {'boundaries+collocation' if at_colloc else 'boundaries only'}: "
                    f"hull excursion between points {1e3 * hull_excursion(ma, r, MA_BOX):+.3f} mm, "
                    f"{1e3 * r.solve_time_s:.0f} ms, {r.iterations} iterations")
    for row in rows:
        print(row)
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="solves per case and solver (default 5)")
    main(ap.parse_args().repeats)
