"""Berth's test kit: assertions that say what went wrong and where, and helpers to parametrize plants x scenarios.

Used with the pytest plugin (``berth.pytest_plugin``, registered when Berth is installed)::

    from berth.testing import assert_docked, assert_no_collision, plants_x_scenarios

    @plants_x_scenarios(["plants/ferry.toml"], kind="docking")
    def test_docks(berth_run, plant, scenario):
        result = berth_run(scenario, plant=plant)
        assert_no_collision(result)
        assert_docked(result)

Every assertion raises ``AssertionError`` with one sentence a person reads at once, e.g.
``not docked: 3.4 m and 12 deg from the dock at the time limit (600 s); last event solve_failed at 250 s``
or ``hull came within 0.12 m of obstacle 'west' at t = 84.3 s (vessel at x 31.2 m, y 8.0 m, heading 91 deg)``,
followed by the run's folder and the command that opens its recording.

The collision check does not trust the run's own summary or the planner: it recomputes the signed clearance of
every hull vertex from the simulated trajectory (trajectory.csv) against the harbor and every obstacle, moving
ones at the sample's time.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from .api import Plant, RunResult, shipped_scenarios

__all__ = ["Clearance", "assert_docked", "assert_reached", "assert_no_collision", "assert_success",
           "assert_solves", "clearance", "clearances", "plants_x_scenarios", "cases", "DEFAULT_PLANT",
           "SCENARIO_PLANT"]

DEFAULT_PLANT = None
"""In a plant list: the session's plant (``--berth-plant``), else the scenario's own."""
from .pytest_plugin import SCENARIO_PLANT  # noqa: E402  (in a plant list: the scenario's own, even when the
#                                                        session has a plant)

QUIET_EVENTS = {"run_started", "run_end", "participant_joined", "time_limit", "docked", "reached", "info",
                "collision"}
"""Event kinds that say nothing about why a run went wrong."""


# ---------------------------------------------------------------------------------------------------------
# What a reader needs in a message
# ---------------------------------------------------------------------------------------------------------
def _where(result: RunResult) -> str:
    rec = result.recording
    lines = [f"  run folder: {result.run_dir}"]
    if rec is not None:
        lines.append(f"  recording:  {rec}  (open it: {result.open_command})")
    return "\n" + "\n".join(lines)


def _last_telling_event(result: RunResult) -> str:
    telling = [e for e in result.events if e.kind not in QUIET_EVENTS]
    if not telling:
        return ""
    e = telling[-1]
    return f"last event {e.kind} at {e.t:g} s" + (f" ({e.message})" if e.message else "")


def _then(result: RunResult) -> str:
    event = _last_telling_event(result)
    return f"; {event}" if event else ""


def _against(result: RunResult, what: str | None) -> str:
    from orchestrator.metrics import describe_against

    return describe_against(what, result.scenario.obstacles)


def _pose(result: RunResult, i: int) -> str:
    eta = result.trajectory.eta[i]
    return f"vessel at x {eta[0]:.1f} m, y {eta[1]:.1f} m, heading {math.degrees(eta[2]) % 360:.0f} deg"


def _ended(result: RunResult) -> str:
    reason = result.exit_reason
    if reason == "time_limit":
        return f"at the time limit ({result.sim_time_s:g} s)"
    if reason == "no_summary":
        return "in a run that wrote no summary"
    if reason == "collision":
        hit = result.events_of("collision")
        return f"when the run stopped at the first contact: {hit[-1].message if hit else 'a collision'}"
    failure = f": {result.failure}" if result.failure else ""
    return f"when the run ended with {reason} at t = {result.sim_time_s:g} s{failure}"


# ---------------------------------------------------------------------------------------------------------
# Clearance, from the simulated trajectory
# ---------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Clearance:
    """The closest the hull came to land or an obstacle over a run (negative: it crossed in, by that depth)."""

    distance_m: float
    t_s: float
    against: str
    """``land`` or ``obstacle[i]`` (index into the scenario's obstacles)."""
    index: int
    """The trajectory sample."""


def clearances(result: RunResult) -> tuple["np.ndarray", list[str]]:
    """The signed clearance of the hull at every sample of the simulated trajectory, and what against
    (``orchestrator.metrics.clearance``, from trajectory.csv: the planner's constraints play no part)."""
    from shapely.geometry import Polygon

    from fmus.params import load_vessel
    from orchestrator.metrics import clearance as signed_clearance

    tr = result.trajectory
    if len(tr) == 0:
        raise AssertionError(f"the run has an empty trajectory ({_ended(result)}){_where(result)}")
    sc = result.scenario
    return signed_clearance(tr.t, tr.eta, load_vessel(sc.vessel.model).hull, Polygon(sc.harbor.polygon),
                            sc.obstacles)


def clearance(result: RunResult) -> Clearance:
    """The minimum signed clearance of the hull over the simulated trajectory, recomputed here."""
    values, what = clearances(result)
    i = int(values.argmin())
    return Clearance(float(values[i]), float(result.trajectory.t[i]), what[i], i)


# ---------------------------------------------------------------------------------------------------------
# Assertions
# ---------------------------------------------------------------------------------------------------------
def assert_no_collision(result: RunResult, margin_m: float = 0.0) -> Clearance:
    """No hull vertex ever closer than ``margin_m`` to land or an obstacle (0: never inside them). The message
    names the first sample where it was (what, when, where the vessel was) and the worst one."""
    values, what = clearances(result)
    t = result.trajectory.t
    low = np.flatnonzero(values < margin_m)
    worst = int(values.argmin())
    if low.size:
        i = int(low[0])
        against = _against(result, what[i])
        if values[i] < 0:
            head = f"hull crossed into {against} at t = {t[i]:g} s"
        else:
            head = f"hull came within {values[i]:.2f} m of {against} at t = {t[i]:g} s"
        margin = f" (required clearance {margin_m:g} m)" if margin_m > 0 else ""
        deepest = ""
        if worst != i:
            d = values[worst]
            deepest = (f"; worst {(-d):.2f} m into {_against(result, what[worst])} at t = {t[worst]:g} s" if d < 0
                       else f"; closest {d:.2f} m at t = {t[worst]:g} s")
        raise AssertionError(f"{head}{margin}, {_pose(result, i)}{deepest}{_then(result)}{_where(result)}")
    return Clearance(float(values[worst]), float(t[worst]), what[worst], worst)


def assert_docked(result: RunResult, position_m: float | None = None, heading_deg: float | None = None) -> None:
    """Docked (the scenario's dock condition held), and optionally within tighter tolerances at the end."""
    _assert_arrived(result, "docked", result.docked, position_m, heading_deg)


def assert_reached(result: RunResult, position_m: float | None = None, heading_deg: float | None = None) -> None:
    """The target reached (station keeping: within tolerance and at rest), optionally within tighter ones."""
    _assert_arrived(result, "reached the target", result.reached, position_m, heading_deg)


def _assert_arrived(result: RunResult, what: str, ok: bool, position_m: float | None,
                    heading_deg: float | None) -> None:
    pos, head = result.final_position_error_m, result.final_heading_error_deg
    if not ok:
        goal = "the dock" if what == "docked" else "the target"
        off = (f"{pos:.1f} m and {head:.0f} deg from {goal}" if pos is not None and head is not None
               else f"never reached {goal}")
        raise AssertionError(f"not {what}: {off} {_ended(result)}{_then(result)}{_where(result)}")
    if position_m is not None and pos is not None and pos > position_m:
        raise AssertionError(f"{what}, but {pos:.2f} m from the dock at the end (allowed {position_m:g} m)"
                             f"{_where(result)}")
    if heading_deg is not None and head is not None and head > heading_deg:
        raise AssertionError(f"{what}, but {head:.1f} deg off the dock heading at the end (allowed "
                             f"{heading_deg:g} deg){_where(result)}")


def assert_solves(result: RunResult, max_failures: int = 0, median_s: float | None = None) -> None:
    """At most ``max_failures`` failed planner solves (and, optionally, a median solve time under ``median_s``)."""
    p = result.planner
    failures = int(p.get("failures") or 0)
    if failures > max_failures:
        failed = result.events_of("solve_failed")
        first = f"; first at t = {failed[0].t:g} s: {failed[0].message}" if failed else ""
        raise AssertionError(f"{failures} of {p.get('solves')} planner solves failed (allowed {max_failures})"
                             f"{first}{_where(result)}")
    median = (p.get("solve_time_s") or {}).get("median")
    if median_s is not None and median is not None and median > median_s:
        raise AssertionError(f"median solve time {median * 1e3:.0f} ms, allowed {median_s * 1e3:.0f} ms"
                             f"{_where(result)}")


def assert_success(result: RunResult, margin_m: float = 0.0) -> None:
    """The run did what its scenario asks: no collision (from the trajectory), then docked or reached, exit 0."""
    if result.exit_code >= 2:
        raise AssertionError(f"the run failed: {result.exit_reason} at t = {result.sim_time_s:g} s: "
                             f"{result.failure}{_where(result)}")
    assert_no_collision(result, margin_m)
    if result.scenario.planner.method == "none":
        assert_reached(result)
    else:
        assert_docked(result)


# ---------------------------------------------------------------------------------------------------------
# Parametrizing
# ---------------------------------------------------------------------------------------------------------
def cases(plants: Iterable[Plant | str | Path | None] = (DEFAULT_PLANT,),
          scenarios: Iterable[str | Path] | None = None, kind: str = "docking") -> list:
    """``pytest.param(plant, scenario)`` for every plant x scenario, with readable ids (``ferry-open_harbor``).

    plants: ``Plant``s, plant files (.toml), FMUs, ``DEFAULT_PLANT`` (None: the session's ``--berth-plant``,
    else the scenario's own) or ``SCENARIO_PLANT``. scenarios: files; default Berth's shipped scenarios of
    ``kind``.
    """
    import pytest

    scenario_list = [Path(s) for s in scenarios] if scenarios is not None else shipped_scenarios(kind)
    out = []
    for p in plants:
        plant = p if p in (None, SCENARIO_PLANT) else Plant.of(p)
        label = {None: "default", SCENARIO_PLANT: "scenario"}.get(plant) if not isinstance(plant, Plant) else plant.label
        for s in scenario_list:
            out.append(pytest.param(plant, s, id=f"{label}-{s.stem}"))
    return out


def plants_x_scenarios(plants: Sequence[Plant | str | Path | None] = (DEFAULT_PLANT,),
                       scenarios: Iterable[str | Path] | None = None, kind: str = "docking"):
    """A ``pytest.mark.parametrize("plant, scenario", ...)`` over ``cases(plants, scenarios, kind)``."""
    import pytest

    return pytest.mark.parametrize("plant, scenario", cases(plants, scenarios, kind))
