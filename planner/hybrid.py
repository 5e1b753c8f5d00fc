"""The hybrid method (the thesis's proposed future work, chapter 5): methods A and B, each covering the other's
failures, switched from the vessel's current state on evidence.

One method is active (``HybridSettings.first``, A by default: on the seeded harbors of issue 14 A failed less
often than B, and its failures, a stalled route in clutter, are the ones B's road map and one OCP recover from).
At each planning instant the active method plans. The hybrid switches to the other method, which plans at once
from the same state, when the active one shows, from evidence:

1. **no path**: its outcome reports ``no_path`` (the route or road map does not connect the vessel to the dock);
2. **repeated failed solves**: ``failed_solves`` consecutive solves that did not converge (2 by default; a hold
   while a moving obstacle passes is a decision, not a failure);
3. **at rest short of the dock**: for ``stall_s`` of sim time the vessel moved less than ``progress_m`` and its
   pose error (distance to the dock plus half a hull length times the heading error) fell by less than
   min(``progress_m``, a fifth of it), outside the dock's tolerances (method A in clutter: converged solves, the
   hull never entering the next overlap, resting metres from the dock and across it; B resting against a wall). A
   detour that leads away from the dock is motion, not a stall;
4. **B's ellipses close the passage**: method B reports that an obstacle ellipse covers part of its road map's
   route (its ``ellipses_block_route`` info), the failure of B in narrow gaps.

A switch is an event (``method_switch``, naming the trigger and the evidence). The newly active method must
prove itself too: it keeps the stall clock of its own, and a switch back needs the same evidence (at most
``max_switches`` in a run, so two failing methods cannot hand the vessel back and forth forever; after that the
active method stays, and its own fallbacks hold the vessel). Method B is built on first use: its first OCP is the
expensive one, and most runs never need it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .base import PlanningMethod, PlanOutcome
from .ocp.models import PlanningModel
from .world import World

__all__ = ["HybridSettings", "HybridMethod"]


@dataclass(frozen=True)
class HybridSettings:
    first: str = "A"
    """The method that starts (A | B)."""
    failed_solves: int = 2
    """Consecutive unconverged solves (or hold plans) that switch."""
    stall_s: float = 60.0
    """Sim time without ``progress_m`` of progress towards the dock pose that switches."""
    progress_m: float = 1.0
    """Progress is measured on the pose error d + (L/2)·|Δψ| (m): the distance to the dock plus the heading error
    as the arc the hull's ends sweep (L = ``hull_length_m``), so a hull parked near the dock but across it stalls."""
    hull_length_m: float = 5.0
    dock_tolerance_m: float = 0.5
    dock_tolerance_deg: float = 5.0
    """Within the dock's tolerances the vessel is holding to dock, not stalling."""
    max_switches: int = 3


class HybridMethod(PlanningMethod):
    """Methods A and B behind one planning method (module docstring)."""

    name = "hybrid"

    def __init__(self, model: PlanningModel, factories: dict[str, Any], options: HybridSettings | None = None):
        """``factories``: method name (A, B) -> a callable that builds it; the first is built now, the other on
        first use."""
        self.options = options or HybridSettings()
        if self.options.first not in factories or len(factories) != 2:
            raise ValueError(f"hybrid: two methods and a first among them, got {sorted(factories)} and "
                             f"{self.options.first!r}")
        self._factories = factories
        self._methods: dict[str, PlanningMethod] = {self.options.first: factories[self.options.first]()}
        super().__init__(model, self._methods[self.options.first].settings)
        self.active = self.options.first
        self.switches: list[dict[str, Any]] = []
        self._failed = 0
        self._best_d = math.inf
        self._best_t: float | None = None
        self._anchor: np.ndarray | None = None
        self._time_in = {name: 0.0 for name in factories}
        self._last_t: float | None = None

    def method(self, name: str) -> PlanningMethod:
        """Method ``name``, built on first use."""
        if name not in self._methods:
            self._methods[name] = self._factories[name]()
        return self._methods[name]

    @property
    def other(self) -> str:
        return next(n for n in self._factories if n != self.active)

    # -- planning --------------------------------------------------------------------------------------------
    def plan(self, t: float, x0: np.ndarray, world: World) -> PlanOutcome:
        x0 = np.asarray(x0, dtype=float)
        if self._last_t is not None:
            self._time_in[self.active] += t - self._last_t
        self._last_t = t
        out = self._plan_active(t, x0, world)
        reason = self._trigger(t, x0, world, out)
        if reason is not None and len(self.switches) < self.options.max_switches:
            old = self.active
            self.active = self.other
            self._reset_evidence(t, x0, world)
            switch = {"at_s": t, "from": old, "to": self.active, "reason": reason[0], "evidence": reason[1]}
            self.switches.append(switch)
            new = self._plan_active(t, x0, world)
            new.events[:0] = [*out.events, ("method_switch", f"hybrid: {old} -> {self.active}: {reason[1]}", switch)]
            out = new
        out.info = {**out.info, "hybrid_active": self.active, "hybrid_switches": len(self.switches)}
        return out

    def _plan_active(self, t: float, x0: np.ndarray, world: World) -> PlanOutcome:
        out = self.method(self.active).plan(t, x0, world)
        res = out.result
        if res.success:
            self._failed = 0
        else:
            self._failed += 1
        return out

    def _errors(self, x0: np.ndarray, world: World) -> tuple[float, float]:
        """(distance to the dock, heading error in rad)."""
        dock = np.asarray(world.dock, dtype=float)
        d = float(np.hypot(*(x0[:2] - dock[:2])))
        return d, abs(math.remainder(float(x0[2] - dock[2]), 2 * math.pi))

    def _distance(self, x0: np.ndarray, world: World) -> float:
        """The pose error (m) progress is measured on (``HybridSettings.progress_m``)."""
        d, dpsi = self._errors(x0, world)
        return d + 0.5 * self.options.hull_length_m * dpsi

    def _reset_evidence(self, t: float, x0: np.ndarray, world: World) -> None:
        self._failed = 0
        self._best_d = self._distance(x0, world)
        self._best_t = t
        self._anchor = x0[:2].copy()

    def _trigger(self, t: float, x0: np.ndarray, world: World, out: PlanOutcome) -> tuple[str, str] | None:
        """(trigger, evidence) if the active method failed by the module docstring's rules, else None."""
        o = self.options
        kinds = [e[0] for e in out.events]
        res = out.result
        d = self._distance(x0, world)
        # the stall window restarts whenever the vessel moves (a detour is not a stall) or gets closer to the
        # dock pose (by progress_m, or a fifth of the error left: the final approach is slow)
        moved = self._anchor is None or float(np.hypot(*(x0[:2] - self._anchor))) >= o.progress_m
        closer = d < self._best_d - min(o.progress_m, 0.2 * self._best_d)
        if self._best_t is None or moved or closer:
            self._best_d, self._best_t, self._anchor = d, t, x0[:2].copy()
        if "no_path" in kinds or res.status == "no_path":
            return "no_path", f"{self.active} found no path to the dock"
        if out.info.get("ellipses_block_route"):
            return "ellipses", f"{self.active}: obstacle ellipses close the passage its road map uses"
        if self._failed >= o.failed_solves:
            return "failed_solves", (f"{self.active}: {self._failed} consecutive solves failed "
                                     f"(last status {res.status})")
        dist, dpsi = self._errors(x0, world)
        docking = dist <= o.dock_tolerance_m and math.degrees(dpsi) <= o.dock_tolerance_deg
        if not docking and t - self._best_t >= o.stall_s:
            return "stall", (f"{self.active}: at rest short of the dock pose for {t - self._best_t:.0f} s "
                             f"({dist:.1f} m and {math.degrees(dpsi):.0f} deg off; pose error {d:.1f} m)")
        return None

    def wants_replan(self, t: float, x0: np.ndarray, world: World) -> bool:
        check = getattr(self.method(self.active), "wants_replan", None)
        return bool(check(t, x0, world)) if check is not None else False

    def hold(self, t: float, x0: np.ndarray, status: str):
        return self.method(self.active).hold(t, x0, status)

    # -- reporting -------------------------------------------------------------------------------------------
    def summary(self) -> dict[str, Any]:
        return {"hybrid": {"first": self.options.first, "active": self.active, "switches": list(self.switches),
                           "time_in_s": dict(self._time_in)},
                **{f"method_{n}": m.summary() for n, m in self._methods.items()}}

    def record(self, recorder, t: float, world: World) -> None:
        self.method(self.active).record(recorder, t, world)

    @property
    def previous(self):
        m = self._methods.get(self.active)
        return m.previous if m is not None else None

    @previous.setter
    def previous(self, value) -> None:  # the base class sets it in __init__; the methods keep their own
        pass
