"""The performance picture of issue 15 in one run: ``python -m benchmarks.perf``.

Five sections, each with the issue's goals next to what was measured ("met" or "missed by x"):

1. ``replans``: the milliAmpere closed-loop replan solve times of methods direct, A and B (the hybrid starts
   as A and stays A on this scenario) on ``scenarios/milliampere_obstacles_closed_loop.toml``: each method's
   objects plan every ``period_s`` along the trajectory of its own plans (the state at the next instant is the
   plan sampled there, ``OCPResult.sample``: perfect tracking), as the planner process calls
   ``method.plan(t, x0, world)``. The first plan is the cold solve, the rest are warm replans.
2. ``thesis``: a thesis-like formulation (``benchmarks.thesis_ocp``: Opti, MX, IPOPT defaults) solving the
   same problems as the direct method in the same run (its state, its convex set, the shift of its own
   previous solution as the guess), side by side, with the ratio Berth / thesis-like.
3. ``clipper``: the Northern Clipper's full open-loop plan on ``scenarios/clipper_obstacles_open_loop.toml``:
   method A's segments chained from each segment's end state until the segment whose goal is the dock (as the
   run does with period_s = horizon_s), and method B's first plan (all its solves).
4. ``obstacles``: method B's replans as in 1 on ``scenarios/milliampere_open_harbor.toml`` with no obstacle
   and with 10 small obstacles placed off the route (seeded), and the ratio.
5. ``lockstep``: the per-step wall time of a lockstep station-keeping run with separate processes
   (``berth.api.run``; summary ``loop_wall_time_s / steps``, ``step_overhead_ms``) next to an in-process loop of
   the same FMU and the same DP controller for the same number of steps, the ratio, and the milliAmpere docking
   demo's real-time factor; beside them, what one crossing to another process and back costs here below Berth
   (a Unix socketpair, Zenoh alone) and through Berth's bus (``benchmarks.bench_lockstep``).

Interleaved: every repeat runs every selected section, and within a section the cases take turns solve by
solve (replans) or run by run, so machine noise hits all alike; medians over everything; ratios are computed
from the same run. Solve times are the solver calls' wall time as the planner reports them
(``OCPResult.solve_time_s``, summed over a plan's solves); the time a method spends around them is given as
"plan overhead". Where the time goes comes from IPOPT's statistics: the function evaluations' wall time
against the rest (IPOPT itself: mostly the MUMPS factorisations).

    python -m benchmarks.perf [--repeats R] [--only replans,thesis,clipper,obstacles,lockstep] [--json FILE]
                              [--replans N] [--variants ipopt,ipopt-pd,fatrop,fatrop-pd,fatrop-pd-ipopt,rti]

``--variants``: the solver set-ups run side by side in sections 1, 3 and 4 (``VARIANTS``: the ``[planner]``
keys each sets, ``solver``, ``warm_start`` and ``fallback_solver``; default ``ipopt,ipopt-pd``: the set-up
before issue 15 and the primal-dual warm start, the default for method direct since). The first
variant is the reference: the thesis-like formulation is paired with direct under it.

Nothing here asserts a time; the machine's load average is printed with the results.
"""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import os
import platform
import statistics
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["Goal", "SECTIONS", "verdict", "place_obstacles", "main"]

SECTIONS = ("replans", "thesis", "clipper", "obstacles", "lockstep")
VARIANTS: dict[str, tuple[str, dict[str, str]]] = {
    "ipopt": ("IPOPT", {"solver": "ipopt", "warm_start": "primal", "fallback_solver": "none"}),
    "ipopt-pd": ("IPOPT primal-dual", {"solver": "ipopt", "warm_start": "primal_dual", "fallback_solver": "none"}),
    "fatrop": ("fatrop", {"solver": "fatrop", "warm_start": "primal", "fallback_solver": "none"}),
    "fatrop-pd": ("fatrop primal-dual", {"solver": "fatrop", "warm_start": "primal_dual", "fallback_solver": "none"}),
    "fatrop-pd-ipopt": ("fatrop primal-dual, IPOPT fallback", {"solver": "fatrop", "warm_start": "primal_dual",
                                                               "fallback_solver": "ipopt"}),
    "rti": ("RTI (HPIPM)", {"solver": "rti", "warm_start": "primal", "fallback_solver": "none"}),
}
"""Solver set-ups by name: a label and the ``[planner]`` keys they set (``solver``, ``warm_start``,
``fallback_solver``). ``ipopt`` is the set-up before issue 15; ``rti``: real-time iterations (``planner.ocp.rti``),
every method. The scenarios' default (``planner.solver = "auto"``, ``warm_start = "auto"``) is ``rti`` for every
milliAmpere method, ``ipopt`` for the Clipper's (``messages.scenario.RTI_BY_DEFAULT``)."""
VARIANT_METHODS: dict[str, tuple[str, ...]] = {}
"""The methods a variant is built for (the others are left out of its rows); unlisted: every method."""
DEFAULT_VARIANTS = ("ipopt", "ipopt-pd")
SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"


# -- goals -------------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Goal:
    """One of the issue's goals: ``value <= target`` (or ``>=`` with ``at_least``), in ``unit``."""

    label: str
    target: float
    unit: str = ""
    at_least: bool = False

    def met(self, value: float | None) -> bool | None:
        """Whether ``value`` meets the goal; None when there is no finite value."""
        if value is None or not math.isfinite(value):
            return None
        return value >= self.target if self.at_least else value <= self.target

    def verdict(self, value: float | None) -> str:
        """"met", "missed by F×" (F = how many times too slow/small), or "n/a" without a value."""
        ok = self.met(value)
        if ok is None:
            return "n/a"
        if ok:
            return "met"
        factor = (self.target / value if value > 0 else math.inf) if self.at_least else value / self.target
        return f"missed by {factor:.1f}×"

    def describe(self) -> str:
        return f"{'≥' if self.at_least else '≤'} {_num(self.target)}{self.unit}"


def verdict(goal: Goal, value: float | None) -> dict[str, Any]:
    """The goal row as data: label, goal, value, met, verdict."""
    return {"label": goal.label, "goal": goal.describe(), "target": goal.target, "unit": goal.unit,
            "at_least": goal.at_least, "value": value, "met": goal.met(value), "verdict": goal.verdict(value)}


def _num(v: float | None, digits: int = 3) -> str:
    if v is None or not math.isfinite(v):
        return "-"
    if isinstance(v, (int, np.integer)) and not isinstance(v, bool):
        return str(int(v))
    if v == 0:
        return "0"
    mag = math.floor(math.log10(abs(v)))
    return f"{v:.{max(0, digits - 1 - mag)}f}" if mag < digits else f"{v:.0f}"


def _ms(seconds: float | None) -> float | None:
    return None if seconds is None else 1e3 * seconds


def _median(v: Sequence[float]) -> float | None:
    return statistics.median(v) if len(v) else None


def _pct(v: Sequence[float], q: float) -> float | None:
    return float(np.percentile(np.asarray(v, dtype=float), q)) if len(v) else None


def _ratio(a: float | None, b: float | None) -> float | None:
    return a / b if a is not None and b not in (None, 0) else None


def _table(head: Sequence[str], rows: Sequence[Sequence[Any]]) -> list[str]:
    cells = [[str(c) for c in head]] + [[c if isinstance(c, str) else _num(c) for c in r] for r in rows]
    width = [max(len(r[i]) for r in cells) for i in range(len(head))]
    out = []
    for j, r in enumerate(cells):
        out.append("  ".join(c.ljust(width[i]) if i == 0 else c.rjust(width[i]) for i, c in enumerate(r)).rstrip())
        if j == 0:
            out.append("-" * len(out[0]))
    return out


def _goal_lines(goals: Sequence[dict[str, Any]]) -> list[str]:
    if not goals:
        return []
    head = ["goal", "target", "measured", "verdict"]
    rows = [[g["label"], g["goal"], "-" if g["value"] is None else f"{_num(g['value'])}{g['unit']}", g["verdict"]]
            for g in goals]
    return _table(head, rows)


@dataclass
class Report:
    """A section's results: printed tables and the same as data."""

    key: str
    title: str
    lines: list[str] = field(default_factory=list)
    goals: list[dict[str, Any]] = field(default_factory=list)
    data: dict[str, Any] = field(default_factory=dict)

    def text(self) -> str:
        return "\n".join([f"== {self.title} ==", *self.lines, *([""] + _goal_lines(self.goals) if self.goals else [])])


# -- solver statistics -----------------------------------------------------------------------------------------

@dataclass
class _SolveStats:
    solves: int = 0
    iterations: int = 0
    eval_s: float = 0.0
    solve_s: float = 0.0
    known: bool = True
    size: tuple[int, int] = (0, 0)
    """The largest NLP solved: (variables, constraint rows)."""

    def add(self, other: "_SolveStats") -> None:
        self.solves += other.solves
        self.iterations += other.iterations
        self.eval_s += other.eval_s
        self.solve_s += other.solve_s
        self.known = self.known and other.known
        self.size = max(self.size, other.size)

    @property
    def size_text(self) -> str:
        return f"{self.size[0]}/{self.size[1]}" if self.size[0] else "-"


def _eval_seconds(stats: dict) -> float | None:
    """Wall time IPOPT spent in CasADi's function evaluations (f, g, their derivatives, the Hessian)."""
    keys = [k for k in stats if k.startswith("t_wall_nlp_")]
    return sum(float(stats[k]) for k in keys) if keys else None


@contextlib.contextmanager
def _solver_tap() -> Iterator[list[_SolveStats]]:
    """Record every ``DockingOCP.solve`` while it lasts (iterations, solve and evaluation time): the methods
    call their OCPs internally, and IPOPT's statistics are per call."""
    from planner.ocp.problem import DockingOCP
    from planner.ocp.rti import RTIDockingOCP

    sink: list[_SolveStats] = []
    originals = {cls: cls.solve for cls in (DockingOCP, RTIDockingOCP)}

    def tap(original):
        return lambda self, *args, **kwargs: record(self, original(self, *args, **kwargs))

    def record(self, res):
        solver = getattr(self, "_last_solver", getattr(self, "_solver", None))  # the instance that ran
        calls = getattr(self, "_solve_stats", None)  # DockingOCP: every call of the solve (a Clipper presolve: 2)
        try:
            if calls:
                evs = [_eval_seconds(st) for st in calls]
                ev = None if None in evs else sum(evs)
            else:
                ev = _eval_seconds(solver.stats()) if solver is not None else None
        except Exception:  # a solver without statistics: the breakdown says "-"
            ev = None
        size = (int(getattr(self, "n_variables", 0) or 0), int(getattr(self, "n_constraints", 0) or 0))
        sink.append(_SolveStats(1, max(0, int(res.iterations)), ev or 0.0, float(res.solve_time_s), ev is not None,
                                size))
        return res

    for cls, original in originals.items():
        cls.solve = tap(original)
    try:
        yield sink
    finally:
        for cls, original in originals.items():
            cls.solve = original


def _drain(sink: list[_SolveStats]) -> _SolveStats:
    total = _SolveStats()
    for s in sink:
        total.add(s)
    sink.clear()
    return total


# -- the world as the planner process builds it ------------------------------------------------------------------

def _world(sc):
    from planner.world import Obstacle, World

    obstacles = tuple(Obstacle(i, np.asarray(o.polygon, dtype=float)) for i, o in enumerate(sc.obstacles)
                      if o.kind == "known")
    return World(harbor=np.asarray(sc.harbor.polygon, dtype=float), dock=np.asarray(sc.dock.pose, dtype=float),
                 obstacles=obstacles)


def _start_state(sc, model) -> np.ndarray:
    x = np.zeros(model.nx)
    x[0:3] = sc.start.pose
    x[3:6] = sc.start.velocity
    return x


def _with_method(sc, method: str, variant: str | None = None):
    keys = VARIANTS[variant][1] if variant is not None else {}
    return dataclasses.replace(sc, planner=dataclasses.replace(sc.planner, method=method, **keys))


def _applies(method: str, variant: str) -> bool:
    return method in VARIANT_METHODS.get(variant, (method,))


def _case_label(method: str, variant: str) -> str:
    return f"{method}, {VARIANTS[variant][0]}"


def place_obstacles(sc, count: int, *, size_m: float = 2.5, off_route_m: float = 12.0, seed: int = 15,
                    spacing_m: float = 6.0, wall_m: float = 4.0) -> tuple:
    """``count`` square obstacles of ``size_m`` in the harbor of ``sc``, seeded: each at least ``off_route_m``
    from the straight line start-dock, ``wall_m`` from the harbor's edges and ``spacing_m`` from the others."""
    from shapely.geometry import LineString, Point, Polygon

    from messages.scenario import ObstacleConfig

    rng = np.random.default_rng(seed)
    harbor = Polygon(sc.harbor.polygon)
    inner = harbor.buffer(-(wall_m + size_m))
    route = LineString([sc.start.pose[:2], sc.dock.pose[:2]])
    x0, y0, x1, y1 = inner.bounds
    centres: list[np.ndarray] = []
    for _ in range(20000):
        if len(centres) == count:
            break
        c = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])
        p = Point(c)
        if not inner.contains(p) or route.distance(p) < off_route_m + size_m:
            continue
        if any(np.hypot(*(c - q)) < spacing_m + size_m for q in centres):
            continue
        centres.append(c)
    if len(centres) < count:
        raise ValueError(f"only {len(centres)} of {count} obstacles fit off the route in {sc.source or sc.name}")
    h = size_m / 2
    return tuple(ObstacleConfig(polygon=((c[0] - h, c[1] - h), (c[0] + h, c[1] - h), (c[0] + h, c[1] + h),
                                         (c[0] - h, c[1] + h)), name=f"small {i}") for i, c in enumerate(centres))


# -- replans ------------------------------------------------------------------------------------------------------

class _ReplanCase:
    """One method replanning along the trajectory of its own plans, one plan per ``step``."""

    def __init__(self, label: str, sc, n: int):
        from planner.ocp.models import planning_model

        self.label = label
        self.sc = sc
        self.model = planning_model(sc.vessel.model)
        self.world = _world(sc)
        self.period = float(sc.planner.period_s)
        self.n = n
        self.states: list[np.ndarray] = [_start_state(sc, self.model)]
        """x0 at t = i * period; the first repeat extends it from its own plans, later ones replay it."""
        self.cold: list[float] = []
        self.warm: list[float] = []
        self.warm_cpu: list[float] = []
        self.overhead: list[float] = []
        self.iterations: list[int] = []
        self.failures = 0
        self.stats = _SolveStats()
        self.build_s: list[float] = []
        self.objectives: list[list[float]] = []
        """Per repeat, each plan's objective: a replay reproduces the first repeat's plans."""
        self.method = None
        self._last_good = None

    def fresh(self) -> None:
        from planner.registry import make_method

        t0 = time.perf_counter()
        self.method = make_method(self.sc, self.model)
        self.build_s.append(time.perf_counter() - t0)
        self._last_good = None
        self.objectives.append([])

    def _next_state(self, i: int, res) -> None:
        if i + 1 < len(self.states) or i + 1 >= self.n:
            return
        t_next = (i + 1) * self.period
        if res.success:
            self._last_good = res
        good = self._last_good
        if good is not None and good.t[-1] >= t_next - 1e-9:
            x = good.sample(t_next)[0]
        else:
            x = self.states[i].copy()
            x[3:6] = 0.0
        self.states.append(np.asarray(x, dtype=float))

    def step(self, i: int, sink: list[_SolveStats]) -> Any:
        t = i * self.period
        x0 = self.states[i]
        _drain(sink)
        c0, w0 = time.process_time(), time.perf_counter()
        out = self.method.plan(t, x0, self.world)
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        res = out.result
        self.stats.add(_drain(sink))
        (self.cold if i == 0 else self.warm).append(float(res.solve_time_s))
        if i > 0:
            self.warm_cpu.append(cpu)
        self.overhead.append(max(0.0, wall - float(res.solve_time_s)))
        self.iterations.append(int(res.iterations))
        self.failures += 0 if res.success else 1
        self.objectives[-1].append(float(res.objective))
        self._next_state(i, res)
        return res

    def replay_gap(self) -> float | None:
        """Largest relative difference of a replayed plan's objective from the first repeat's (0: reproduced)."""
        first = self.objectives[0] if self.objectives else []
        gaps = [abs(a - b) / max(1.0, abs(b)) for rep in self.objectives[1:] for a, b in zip(rep, first)
                if math.isfinite(a) and math.isfinite(b)]
        return max(gaps) if gaps else None

    def figures(self) -> dict[str, Any]:
        s = self.stats
        return {"label": self.label, "warm_median_ms": _ms(_median(self.warm)), "warm_p95_ms": _ms(_pct(self.warm, 95)),
                "warm_max_ms": _ms(max(self.warm, default=None)), "warm_cpu_median_ms": _ms(_median(self.warm_cpu)),
                "first_median_ms": _ms(_median(self.cold)),
                "first_max_ms": _ms(max(self.cold, default=None)), "iterations_median": _median(self.iterations),
                "ms_per_iteration": _ms(s.solve_s / s.iterations) if s.iterations else None,
                "eval_ms_per_iteration": _ms(s.eval_s / s.iterations) if s.iterations and s.known else None,
                "eval_share": s.eval_s / s.solve_s if s.solve_s and s.known else None,
                "overhead_median_ms": _ms(_median(self.overhead)), "failures": self.failures,
                "replay_gap": self.replay_gap() if hasattr(self, "replay_gap") else None,
                "solves": s.solves, "plans": len(self.iterations), "build_median_s": _median(self.build_s),
                "nlp_size": s.size_text,
                "warm_ms": [1e3 * v for v in self.warm], "first_ms": [1e3 * v for v in self.cold]}


class _ThesisCase:
    """The thesis-like OCP on the direct method's problems: its state, its convex set, its own shifted guess."""

    label = "thesis-like (Opti, MX)"

    def __init__(self, direct: _ReplanCase):
        from benchmarks.thesis_ocp import ThesisDockingOCP, ThesisSettings
        from planner.base import ocp_settings
        from planner.direct import obstacle_free_convex_set

        self.direct = direct
        sc, pc = direct.sc, direct.sc.planner
        self.region = obstacle_free_convex_set(direct.world.harbor, [o.polygon for o in direct.world.obstacles],
                                               direct.states[0][:2])
        rows = len(sc.harbor.polygon) + len(direct.world.obstacles)  # as registry.make_method sizes direct's
        o = ocp_settings(pc, rows)  # the scenario's OCP settings, read where the planner reads them
        st = ThesisSettings(horizon_s=o.horizon_s, intervals=o.intervals, degree=o.degree, margin_m=o.margin_m,
                            slack_max=o.slack_max, terminal_rest=o.terminal_rest, max_iter=o.max_iter,
                            max_cpu_time_s=o.max_cpu_time_s)
        self.ocp = ThesisDockingOCP(direct.model, max(3, rows), st)
        self.build_s = [self.ocp.build_time_s]
        self.cold: list[float] = []
        self.warm: list[float] = []
        self.warm_cpu: list[float] = []
        self.iterations: list[int] = []
        self.failures = 0
        self.stats = _SolveStats()
        self.objective_gap: list[float] = []
        self.paired: list[float] = []
        self._previous = None

    def fresh(self) -> None:
        self._previous = None

    def step(self, i: int, berth_result) -> None:
        from planner.ocp.problem import shift

        t = i * self.direct.period
        x0 = self.direct.states[i]
        warm = None
        if self._previous is not None and self._previous.success:
            dt = t - float(self._previous.t[0])
            if 0 < dt < float(self._previous.t[-1] - self._previous.t[0]):
                warm = shift(self._previous, dt)
        c0 = time.process_time()
        res = self.ocp.solve(x0, self.direct.world.dock, self.region, warm_start=warm, t0=t)
        if i > 0:
            self.warm_cpu.append(time.process_time() - c0)
        ev = _eval_seconds(self.ocp.stats)
        self.stats.add(_SolveStats(1, max(0, res.iterations), ev or 0.0, res.solve_time_s, ev is not None,
                                   self.ocp.size))
        (self.cold if i == 0 else self.warm).append(res.solve_time_s)
        self.iterations.append(res.iterations)
        self.failures += 0 if res.success else 1
        if res.success:
            self._previous = res
        if berth_result is not None and res.success and berth_result.success:
            ref = berth_result.objective
            self.objective_gap.append(abs(res.objective - ref) / max(1.0, abs(ref)))
            self.paired.append(berth_result.solve_time_s / res.solve_time_s)

    figures = _ReplanCase.figures

    @property
    def overhead(self) -> list[float]:
        return []


class ReplanBench:
    """Sections 1 (methods direct, A, B) and 2 (the thesis-like formulation on direct's problems)."""

    def __init__(self, methods: Sequence[str], thesis: bool, n: int, scenario: Path | None = None,
                 variants: Sequence[str] = DEFAULT_VARIANTS):
        from messages.scenario import load_scenario

        sc = load_scenario(scenario or SCENARIOS / "milliampere_obstacles_closed_loop.toml")
        self.sc = sc
        self.n = n
        names = list(methods)
        if thesis and "direct" not in names:
            names.insert(0, "direct")
        self.cases = [_ReplanCase(_case_label(m, v), _with_method(sc, m, v), n) for m in names for v in variants
                      if (m in methods or v == variants[0]) and _applies(m, v)]
        self.show = [_case_label(m, v) for m in methods for v in variants if _applies(m, v)]
        self.thesis = _ThesisCase(self.cases[0]) if thesis else None

    def repeat(self, r: int) -> None:
        with _solver_tap() as sink:
            for c in self.cases:
                c.fresh()
            if self.thesis is not None:
                self.thesis.fresh()
            for i in range(self.n):
                for c in self.cases:
                    res = c.step(i, sink)
                    if self.thesis is not None and c is self.thesis.direct:
                        self.thesis.step(i, res)

    def reports(self) -> list[Report]:
        out = []
        sc = self.sc
        where = f"{Path(sc.source).name if sc.source else sc.name}; {self.n} plans every {sc.planner.period_s:g} s, " \
                f"T = {sc.planner.horizon_s:g} s, N = {sc.planner.intervals}"
        head = ["method", "warm med ms", "p95", "max", "cpu med", "first ms", "iters", "ms/iter", "eval ms/iter",
                "eval %", "plan overhead ms", "fails", "NLP vars/rows"]

        def row(f):
            return [f["label"], f["warm_median_ms"], f["warm_p95_ms"], f["warm_max_ms"], f["warm_cpu_median_ms"],
                    f["first_median_ms"],
                    f["iterations_median"], f["ms_per_iteration"], f["eval_ms_per_iteration"],
                    None if f["eval_share"] is None else 100 * f["eval_share"],
                    f["overhead_median_ms"] if f["plans"] and f["overhead_median_ms"] is not None else "-",
                    f"{f['failures']}/{f['plans']}", f["nlp_size"]]

        if self.show:
            figs = [c.figures() for c in self.cases if c.label in self.show]
            rep = Report("replans", f"1. Replans, milliAmpere closed loop ({where})")
            rep.lines = _table(head, [row(f) for f in figs])
            rep.lines += ["warm: every plan after the first (medians over plans and repeats); first: the cold first "
                          "solve of a new method object;",
                          "solve = solver wall time, summed over a plan's solves; cpu: the process CPU time of a warm "
                          "plan (wall / cpu: how much the machine's load stretched it); A = the hybrid here"]
            gaps = [f["replay_gap"] for f in figs if f["replay_gap"] is not None]
            if gaps:
                rep.lines.append(f"replayed repeats reproduce the first one's plans: largest relative objective "
                                 f"difference {max(gaps):.1e}")
            for f in figs:
                m = f["label"]
                rep.goals += [verdict(Goal(f"{m}: warm replan median", 15.0, " ms"), f["warm_median_ms"]),
                              verdict(Goal(f"{m}: warm replan p95", 30.0, " ms"), f["warm_p95_ms"]),
                              verdict(Goal(f"{m}: first solve", 100.0, " ms"), f["first_median_ms"])]
            rep.data = {"scenario": str(sc.source), "plans_per_repeat": self.n, "methods": figs}
            out.append(rep)
        if self.thesis is not None:
            d, t = self.cases[0].figures(), self.thesis.figures()
            d["label"] = f"Berth {d['label']}"
            rep = Report("thesis", f"2. Berth's direct OCP against a thesis-like formulation, same problems ({where})")
            rep.lines = _table(head, [row(d), row(t)])
            ratio = _ratio(d["warm_median_ms"], t["warm_median_ms"])
            ratio_first = _ratio(d["first_median_ms"], t["first_median_ms"])
            paired = _median(self.thesis.paired)
            gap = max(self.thesis.objective_gap, default=None)
            rep.lines += ["", f"Berth / thesis-like, warm median: {_num(ratio)}×; first solve: {_num(ratio_first)}×; "
                              f"median of the per-problem ratios: {_num(paired)}×",
                          f"same optimum: largest relative objective difference over the paired solves "
                          f"{'-' if gap is None else f'{gap:.1e}'}"]
            rep.data = {"berth": d, "thesis_like": t, "ratio_warm_median": ratio, "ratio_first": ratio_first,
                        "ratio_paired_median": paired, "objective_gap_max": gap,
                        "thesis_build_s": self.thesis.build_s}
            out.append(rep)
        return out


# -- the Clipper's full open-loop plan ---------------------------------------------------------------------------

class ClipperBench:
    """Section 3: method A's chained segments to the dock and method B's first plan, Northern Clipper."""

    max_segments = 10

    def __init__(self, scenario: Path | None = None, variants: Sequence[str] = DEFAULT_VARIANTS):
        from messages.scenario import load_scenario
        from planner.ocp.models import planning_model

        self.sc = load_scenario(scenario or SCENARIOS / "clipper_obstacles_open_loop.toml")
        self.model = planning_model(self.sc.vessel.model)
        self.world = _world(self.sc)
        self.variants = list(variants)
        self.runs: dict[tuple[str, str], list[dict[str, Any]]] = {(m, v): [] for m in ("A", "B") for v in variants
                                                                  if _applies(m, v)}

    def _plan(self, name: str, variant: str, sink) -> dict[str, Any]:
        from planner.registry import make_method

        sc = _with_method(self.sc, name, variant)
        method = make_method(sc, self.model)
        dock = np.asarray(self.world.dock, dtype=float)
        x, t = _start_state(sc, self.model), 0.0
        total, segments, statuses = _SolveStats(), 0, []
        _drain(sink)
        c0 = time.process_time()
        for _ in range(self.max_segments if name == "A" else 1):
            out = method.plan(t, x, self.world)
            res = out.result
            st = _drain(sink)
            st.solve_s = float(res.solve_time_s)  # the plan's own count (B sums its re-solves into it)
            total.add(st)
            segments += 1
            statuses.append(res.status)
            x, t = np.asarray(res.x[-1], dtype=float), float(res.t[-1])
            if np.allclose(np.asarray(out.goal, dtype=float), dock):
                break
        cpu = time.process_time() - c0
        err = float(np.hypot(*(x[:2] - dock[:2])))
        err_deg = abs(math.degrees((x[2] - dock[2] + math.pi) % (2 * math.pi) - math.pi))
        return {"solve_s": total.solve_s, "cpu_s": cpu, "nlp_size": total.size_text, "segments": segments, "solves": total.solves,
                "iterations": total.iterations, "eval_s": total.eval_s if total.known else None,
                "end_error_m": err, "end_error_deg": err_deg, "statuses": statuses}

    def repeat(self, r: int) -> None:
        keys = list(self.runs)
        with _solver_tap() as sink:
            for name, variant in (keys if r % 2 == 0 else keys[::-1]):
                self.runs[(name, variant)].append(self._plan(name, variant, sink))

    def reports(self) -> list[Report]:
        rep = Report("clipper", f"3. Northern Clipper, one full open-loop plan "
                                f"({Path(self.sc.source).name}; T = {self.sc.planner.horizon_s:g} s, "
                                f"N = {self.sc.planner.intervals} per segment)")
        head = ["method", "total solve s", "min", "max", "cpu s", "segments", "solves", "iterations", "ms/iter",
                "eval %", "end off dock m", "deg", "NLP vars/rows"]
        rows, data = [], {}
        for (name, variant), runs in self.runs.items():
            if not runs:
                continue
            label = _case_label(name, variant)
            tot = [r["solve_s"] for r in runs]
            last = runs[-1]
            ev = [r["eval_s"] for r in runs if r["eval_s"] is not None]
            share = 100 * sum(ev) / sum(tot) if len(ev) == len(runs) and sum(tot) else None
            it = last["iterations"]
            rows.append([f"{label}: {'segments chained to the dock' if name == 'A' else 'first plan'}",
                         _median(tot), min(tot), max(tot), _median([r["cpu_s"] for r in runs]), last["segments"],
                         last["solves"], it,
                         1e3 * last["solve_s"] / it if it else None, share, last["end_error_m"], last["end_error_deg"],
                         last["nlp_size"]])
            data[label] = {"total_solve_s": tot, "median_s": _median(tot), "eval_share": share, **last}
            rep.goals.append(verdict(Goal(f"{label}: full plan, all solves", 0.5, " s"), _median(tot)))
        rep.lines = _table(head, rows)
        rep.lines.append("cpu: process CPU time of all the plan() calls; end off dock: where the last plan ends, "
                         "against the dock pose (B's first plan is not required to end there)")
        rep.data = data
        return [rep]


# -- B's obstacle scaling ----------------------------------------------------------------------------------------

class ObstacleBench:
    """Section 4: method B's replans with no obstacle and with ``count`` small obstacles off the route."""

    def __init__(self, n: int, count: int = 10, scenario: Path | None = None,
                 variants: Sequence[str] = DEFAULT_VARIANTS):
        from messages.scenario import load_scenario

        sc = load_scenario(scenario or SCENARIOS / "milliampere_open_harbor.toml")
        self.sc = _with_method(sc, "B")
        self.count = count
        self.obstacles = place_obstacles(sc, count)
        self.cases = []
        for v in (v for v in variants if _applies("B", v)):
            b = _with_method(sc, "B", v)
            self.cases += [_ReplanCase(f"{_case_label('B', v)}, no obstacle", dataclasses.replace(b, obstacles=()), n),
                           _ReplanCase(f"{_case_label('B', v)}, {count} obstacles",
                                       dataclasses.replace(b, obstacles=self.obstacles), n)]
        self.n = n

    def repeat(self, r: int) -> None:
        with _solver_tap() as sink:
            for c in self.cases:
                c.fresh()
            for i in range(self.n):
                for c in (self.cases if r % 2 == 0 else self.cases[::-1]):
                    c.step(i, sink)

    def reports(self) -> list[Report]:
        figs = [c.figures() for c in self.cases]
        rep = Report("obstacles", f"4. Method B's obstacle scaling ({Path(self.sc.source).name}, {self.count} "
                                  f"seeded squares of 2.5 m off the route; {self.n} plans "
                                  f"every {self.sc.planner.period_s:g} s)")
        head = ["case", "warm med ms", "p95", "max", "cpu med", "first ms", "iters", "ms/iter", "eval %", "fails",
                "NLP vars/rows"]
        rep.lines = _table(head, [[f["label"], f["warm_median_ms"], f["warm_p95_ms"], f["warm_max_ms"],
                                   f["warm_cpu_median_ms"], f["first_median_ms"], f["iterations_median"],
                                   f["ms_per_iteration"],
                                   None if f["eval_share"] is None else 100 * f["eval_share"],
                                   f"{f['failures']}/{f['plans']}", f["nlp_size"]] for f in figs])
        ratios = {}
        for none, many in zip(figs[0::2], figs[1::2]):
            which = none["label"].rsplit(", ", 1)[0]
            ratio = _ratio(many["warm_median_ms"], none["warm_median_ms"])
            ratio_first = _ratio(many["first_median_ms"], none["first_median_ms"])
            ratio_it = _ratio(many["ms_per_iteration"], none["ms_per_iteration"])
            rep.lines.append(f"{which}: {self.count} obstacles / none: warm median {_num(ratio)}×, first solve "
                             f"{_num(ratio_first)}×, cost per iteration {_num(ratio_it)}×")
            rep.goals.append(verdict(Goal(f"{which}: warm median, {self.count} obstacles / none", 1.5, "×"), ratio))
            ratios[which] = {"ratio_warm_median": ratio, "ratio_first": ratio_first, "ratio_per_iteration": ratio_it}
        first = next(iter(ratios.values()))
        rep.data = {"cases": figs, **first, "by_variant": ratios,
                    "obstacles": [list(map(list, o.polygon)) for o in self.obstacles]}
        return [rep]


# -- lockstep against an in-process loop ------------------------------------------------------------------------

class LockstepBench:
    """Section 5: lockstep station keeping (processes) vs the same FMU and DP controller in one loop; the
    docking demo's real-time factor."""

    def __init__(self, workdir: Path):
        from messages.scenario import load_scenario

        self.workdir = workdir
        self.keep = load_scenario(SCENARIOS / "milliampere_station_keeping.toml")
        self.demo = load_scenario(SCENARIOS / "milliampere_open_harbor.toml")
        self.keep_runs: list[dict[str, Any]] = []
        self.demo_runs: list[dict[str, Any]] = []
        self.loop_ms: list[float] = []
        self.loop_plant_ms: list[float] = []
        self.loop_ctrl_ms: list[float] = []
        self.inner = 5
        """In-process loops per repeat (each from the start, as the run)."""
        self.trips: dict[str, list[float]] = {"socketpair": [], "zenoh": [], "bus": []}
        """Round-trip medians (us) per repeat: the floors below Berth and Berth's bus (``benchmarks.bench_lockstep``)."""
        self.trip_n = 1000
        self.steps: int | None = None
        self.fmu = ""

    def _run(self, sc, tag: str, r: int) -> dict[str, Any]:
        from berth.api import run

        out = self.workdir / f"{tag}-{r}"
        log = self.workdir / f"{tag}-{r}.out"
        res = run(sc, out_dir=out, run_id=f"perf-{tag}-{r}-{os.getpid()}", stdout=log)
        s = res.summary
        steps = s.get("steps") or 0
        over = s.get("step_overhead_ms") or {}
        return {"exit_code": res.exit_code, "exit_reason": res.exit_reason, "steps": steps,
                "loop_wall_s": s.get("loop_wall_time_s"), "real_time_factor": s.get("real_time_factor"),
                "step_ms": 1e3 * s["loop_wall_time_s"] / steps if steps and s.get("loop_wall_time_s") else None,
                "overhead_median_ms": over.get("median"), "overhead_p95_ms": over.get("p95"),
                "fmu": s.get("fmu") or "", "sim_time_s": s.get("sim_time_s"),
                "solves": (s.get("planner") or {}).get("solves"),
                "solve_median_s": ((s.get("planner") or {}).get("solve_time_s") or {}).get("median")}

    def _in_process(self, steps: int) -> tuple[float, float, float]:
        """Seconds per step of the station-keeping loop in one process (total, in the plant, in the controller):
        the scenario's FMU opened as the orchestrator opens it, stepped with the controller participant's DP
        controller on the target pose (``controller.process.ControllerLoop`` without the bus and recording)."""
        from dataclasses import replace

        from controller.dp import DPController, control_model, default_gains
        from controller.reference import PoseReference
        from fmus.params import load_vessel
        from plant.setup import open_plant, plant_path

        sc = self.keep
        params = load_vessel(sc.vessel.model)
        tuning = {k: v for k, v in (("omega", sc.control.omega), ("zeta", sc.control.zeta),
                                    ("integral_ratio", sc.control.integral_ratio)) if v is not None}
        params = replace(params, control={**params.control, **tuning}) if tuning else params
        dt = 1.0 / sc.control.rate_hz
        every = sc.steps_per_control
        model = control_model(params)
        ctrl = DPController(params, default_gains(params, model, None), dt, model=model)
        ref = PoseReference(sc.dock.pose)
        path = plant_path(sc)
        self.fmu = str(path)
        clock = time.perf_counter
        with tempfile.TemporaryDirectory(dir=self.workdir) as unzip:
            plant = open_plant(sc, path, Path(unzip))
            try:
                names = plant.interface.commands
                h = sc.run.step_s
                u = [0.0] * len(names)
                t_plant = t_ctrl = 0.0
                t0 = clock()
                for k in range(steps):
                    a = clock()
                    out = plant.outputs()
                    b = clock()
                    if k % every == 0:
                        o = ctrl.step(np.asarray(out.eta), np.asarray(out.nu), ref.at(k * h))
                        u = [float(o.commands[n]) for n in names]
                    c = clock()
                    plant.set_inputs(u)
                    plant.do_step(k * h, h)
                    t_plant += (b - a) + (clock() - c)
                    t_ctrl += c - b
                total = clock() - t0
            finally:
                plant.close()
        return total / steps, t_plant / steps, t_ctrl / steps

    def repeat(self, r: int) -> None:
        keep = self._run(self.keep, "keep", r)
        self.keep_runs.append(keep)
        self.steps = self.steps or keep["steps"] or 3000
        for _ in range(self.inner):
            total, in_plant, in_ctrl = self._in_process(self.steps)
            self.loop_ms.append(1e3 * total)
            self.loop_plant_ms.append(1e3 * in_plant)
            self.loop_ctrl_ms.append(1e3 * in_ctrl)
        self.demo_runs.append(self._run(self.demo, "demo", r))
        from benchmarks import bench_lockstep

        order = ("socketpair", "zenoh", "bus") if r % 2 == 0 else ("bus", "zenoh", "socketpair")
        for name in order:
            res = (bench_lockstep.roundtrip("inbox", self.trip_n) if name == "bus"
                   else bench_lockstep.floor(name, self.trip_n))
            self.trips[name].append(res["median_us"])

    def reports(self) -> list[Report]:
        keep_ms = [k["step_ms"] for k in self.keep_runs if k["step_ms"] is not None]
        over = [k["overhead_median_ms"] for k in self.keep_runs if k["overhead_median_ms"] is not None]
        over95 = [k["overhead_p95_ms"] for k in self.keep_runs if k["overhead_p95_ms"] is not None]
        rtf = [d["real_time_factor"] for d in self.demo_runs if d["real_time_factor"] is not None]
        demo_over = [d["overhead_median_ms"] for d in self.demo_runs if d["overhead_median_ms"] is not None]
        demo_ms = [d["step_ms"] for d in self.demo_runs if d["step_ms"] is not None]
        keep_rtf = [k["real_time_factor"] for k in self.keep_runs if k["real_time_factor"] is not None]
        ratio = _ratio(_median(keep_ms), _median(self.loop_ms))
        fmu = Path(self.fmu or (self.keep_runs[0]["fmu"] if self.keep_runs else "")).as_posix()
        rep = Report("lockstep", f"5. Lockstep with separate processes against one in-process loop (FMU {fmu})")
        head = ["case", "ms/step (med)", "min", "step overhead ms", "p95", "real-time factor", "steps", "outcome"]
        rows = [["station keeping, lockstep (berth.api.run)", _median(keep_ms), min(keep_ms, default=None),
                 _median(over), _median(over95), _median(keep_rtf), self.steps,
                 ",".join(sorted({k["exit_reason"] for k in self.keep_runs}))],
                ["station keeping, in-process loop (FMU + DPController)", _median(self.loop_ms),
                 min(self.loop_ms, default=None), "-", "-",
                 _ratio(0.1, 1e-3 * _median(self.loop_ms)) if self.loop_ms else None, self.steps, "-"],
                ["docking demo, lockstep (milliampere_open_harbor)", _median(demo_ms), min(demo_ms, default=None),
                 _median(demo_over), "-", _median(rtf), _median([d["steps"] for d in self.demo_runs]),
                 ",".join(sorted({d["exit_reason"] for d in self.demo_runs}))]]
        rep.lines = _table(head, rows)
        rep.lines.append(f"lockstep / in-process per step: {_num(ratio)}×  (ms/step = loop_wall_time_s / steps of the "
                         "run; the demo's includes waiting for the planner)")
        rep.lines.append(f"in-process step: plant (outputs + set_inputs + do_step) "
                         f"{_num(_median(self.loop_plant_ms))} ms, "
                         f"DPController.step {_num(_median(self.loop_ctrl_ms))} ms")
        plan = [d for d in self.demo_runs if d.get("solves")]
        if plan:
            share = _median([d["solves"] * d["solve_median_s"] / d["loop_wall_s"] for d in plan
                             if d.get("solve_median_s") and d.get("loop_wall_s")])
            med = _ms(_median([d["solve_median_s"] for d in plan]))
            rep.lines.append(f"docking demo: {plan[-1]['solves']} solves, median {_num(med)} "
                             f"ms; solves x median / loop wall time = {_num(None if share is None else 100 * share)} % "
                             "of the run waiting for the planner (approximate)")
        from benchmarks.bench_lockstep import PING

        sock, zen, bus = (_median(self.trips[k]) for k in ("socketpair", "zenoh", "bus"))
        if bus is not None:
            loop_us = 1e3 * _median(self.loop_ms) if self.loop_ms else None
            rep.lines.append(f"round trip between two processes, {len(PING)} bytes each way (medians, "
                             f"us): a Unix socketpair {_num(sock)}, Zenoh alone {_num(zen)} (router and client on "
                             f"loopback TCP), Berth's bus {_num(bus)} (state -> command: login, access control, "
                             "signatures, codec)")
            if loop_us:
                rep.lines.append(f"the 2× goal leaves {_num(loop_us)} us a step for crossing to the controller and "
                                 f"back: Zenoh alone takes {_num(_ratio(zen, loop_us))}× that, the socketpair "
                                 f"{_num(_ratio(sock, loop_us))}×")
        rep.goals = [verdict(Goal("station keeping: lockstep / in-process", 2.0, "×"), ratio),
                     verdict(Goal("station keeping: step overhead median", 0.3, " ms"), _median(over)),
                     verdict(Goal("docking demo: real-time factor", 200.0, "×", at_least=True), _median(rtf))]
        rep.data = {"station_keeping_runs": self.keep_runs, "in_process_ms_per_step": self.loop_ms,
                    "in_process_plant_ms_per_step": self.loop_plant_ms,
                    "in_process_controller_ms_per_step": self.loop_ctrl_ms,
                    "demo_runs": self.demo_runs, "ratio": ratio, "fmu": fmu,
                    "round_trip_us": self.trips}
        return [rep]


# -- the run -----------------------------------------------------------------------------------------------------

def _machine() -> dict[str, Any]:
    import casadi

    info = {"python": platform.python_version(), "casadi": casadi.__version__, "cpus": os.cpu_count(),
            "machine": platform.machine()}
    try:
        info["loadavg"] = os.getloadavg()
    except OSError:
        info["loadavg"] = None
    return info


def _parse_only(text: str | None) -> list[str]:
    if not text:
        return list(SECTIONS)
    keys = [k.strip() for k in text.split(",") if k.strip()]
    bad = [k for k in keys if k not in SECTIONS]
    if bad:
        raise SystemExit(f"--only: unknown section(s) {', '.join(bad)}; choose from {', '.join(SECTIONS)}")
    return [k for k in SECTIONS if k in keys]


def run(only: Sequence[str], repeats: int, replans: int, progress: Callable[[str], None] | None = None,
        workdir: Path | None = None, variants: Sequence[str] = DEFAULT_VARIANTS) -> tuple[list[Report], dict[str, Any]]:
    """Run the selected sections interleaved for ``repeats`` rounds; the reports and the machine's state."""
    say = progress or (lambda s: None)
    before = _machine()
    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="berth_perf_", dir=workdir) as tmp:
        benches = []
        methods = [m for m in ("direct", "A", "B") if "replans" in only]
        if methods or "thesis" in only:
            say("building the replan cases ...")
            benches.append(("replans/thesis", ReplanBench(methods, "thesis" in only, replans, variants=variants)))
        if "clipper" in only:
            benches.append(("clipper", ClipperBench(variants=variants)))
        if "obstacles" in only:
            benches.append(("obstacles", ObstacleBench(replans, variants=variants)))
        if "lockstep" in only:
            benches.append(("lockstep", LockstepBench(Path(tmp))))
        for r in range(repeats):
            for name, bench in benches:
                t0 = time.perf_counter()
                bench.repeat(r)
                say(f"repeat {r + 1}/{repeats}: {name} {time.perf_counter() - t0:.0f} s")
        reports = [rep for _, bench in benches for rep in bench.reports()]
    after = _machine()
    meta = {"repeats": repeats, "replans": replans, "sections": list(only), "variants": list(variants), "wall_s": time.perf_counter() - t_start,
            "machine": before, "loadavg_after": after.get("loadavg")}
    return reports, meta


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.perf", description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="interleaved rounds over all sections (default 5)")
    ap.add_argument("--only", metavar="SECTION[,..]", help=f"sections to run: {', '.join(SECTIONS)} (default all)")
    ap.add_argument("--json", metavar="FILE", help="write the results as JSON to FILE")
    ap.add_argument("--replans", type=int, default=12, help="plans per replan sequence (default 12: 120 s of sim)")
    ap.add_argument("--variants", metavar="NAME[,..]", default=",".join(DEFAULT_VARIANTS),
                    help=f"solver set-ups side by side: {', '.join(VARIANTS)} (default {','.join(DEFAULT_VARIANTS)})")
    args = ap.parse_args(argv)
    if args.repeats < 1 or args.replans < 2:
        ap.error("--repeats must be >= 1 and --replans >= 2")
    only = _parse_only(args.only)
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    bad = [v for v in variants if v not in VARIANTS]
    if bad or not variants:
        ap.error(f"--variants: unknown {', '.join(bad) or '(none given)'}; choose from {', '.join(VARIANTS)}")
    reports, meta = run(only, args.repeats, args.replans, progress=lambda s: print(s, file=sys.stderr, flush=True),
                        variants=variants)
    m = meta["machine"]
    load = m.get("loadavg")
    load_after = meta.get("loadavg_after")
    print(f"Berth performance (issue 15): python {m['python']}, casadi {m['casadi']}, {m['cpus']} CPUs; "
          f"{args.repeats} interleaved repeats; solver variants {', '.join(variants)}; {meta['wall_s']:.0f} s; load average "
          f"{'-' if load is None else ' '.join(f'{v:.2f}' for v in load)} before, "
          f"{'-' if load_after is None else ' '.join(f'{v:.2f}' for v in load_after)} after")
    for rep in reports:
        print()
        print(rep.text())
    if args.json:
        doc = {"meta": meta, "sections": {rep.key: {"title": rep.title, "goals": rep.goals, "data": rep.data}
                                          for rep in reports}}
        Path(args.json).write_text(json.dumps(doc, indent=1, default=_json_default))
    return 0


if __name__ == "__main__":
    sys.exit(main())
