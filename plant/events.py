"""Scenario events on the plant: at sim time t, set, bias or reset one variable (OSP's scenario actions
*override*, *bias* and *reset*, on any plant: one FMU or a system of FMUs).

A scenario lists them as ``[[events]]`` (``messages.scenario.EventConfig``)::

    [[events]]
    t = 120.0                      # s; applied at the first communication point at or after t
    target = "thrusters.health2"   # a role, a variable (one FMU) or component.variable (a system)
    action = "set"                 # set | bias | reset
    value = 0.0

What a target is decides what an action does:

- a **driven input**, one Berth or the system writes every step (a thruster command, the input end of a
  connection): ``set`` replaces the driven value from that step on, ``bias`` adds ``value`` to it, ``reset``
  gives it back to whoever drives it;
- a **free input** (nobody drives it: a thruster's health, the current of a single vessel FMU) or a *tunable*
  parameter: ``set`` writes ``value``, ``bias`` writes the present value + ``value``, ``reset`` writes the value
  it had before its first event.

``value`` is SI when the target is a role name (``current_speed``), else in the variable's own unit. Outputs,
fixed parameters and non-real variables are refused when the plant opens (a ``PlantConfigError``, exit 2), so a
run never starts with an event that cannot happen. ``EventSchedule`` turns the times into steps; the orchestrator
records each as event ``scenario_event`` at the step it is applied, in process and with the plant in its own
process alike (both apply the same schedule), so lockstep runs stay deterministic.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from .errors import PlantConfigError
from .units import Conversion

__all__ = ["ACTIONS", "EventSchedule", "Target", "EventTargets", "event_step"]

ACTIONS = ("set", "bias", "reset")
_REAL_TYPES = ("Real", "Float64", "Float32")


def event_step(t: float, h: float) -> int:
    """The step at whose start an event at time ``t`` is applied: the first communication point k·h ≥ t."""
    return max(0, math.ceil(t / h - 1e-9))


class EventSchedule:
    """The scenario's events by step (stable in file order for events of one step)."""

    def __init__(self, events: Sequence, h: float):
        self.by_step: dict[int, list] = {}
        for ev in events:
            self.by_step.setdefault(event_step(ev.t, h), []).append(ev)

    def due(self, k: int) -> list:
        return self.by_step.get(k, [])

    def __bool__(self) -> bool:
        return bool(self.by_step)


@dataclass
class Target:
    """Where an event lands."""

    label: str
    """For messages and the record, e.g. ``thrusters.health2``."""
    kind: str
    """``driven`` (an input written every step: ``slot`` keys the override) | ``free`` (set on the instance)."""
    slot: object = None
    instance: object = None
    """The ``FmuInstance`` of a free target."""
    value_reference: int = 0
    conversion: Conversion | None = None
    """SI -> FMU value, for a role target."""


def classify(var, where: str, target: str) -> str:
    """``input`` or ``parameter`` if events may act on model variable ``var``; else PlantConfigError."""
    if var.type not in _REAL_TYPES:
        raise PlantConfigError(f"events: target {target!r} is the {var.type} variable {var.name!r} of {where}; "
                               "events act on real-valued variables")
    if var.causality == "input":
        return "input"
    if var.causality == "parameter" and var.variability == "tunable":
        return "parameter"
    if var.causality == "parameter":
        raise PlantConfigError(
            f"events: target {target!r} is the {var.variability or 'fixed'} parameter {var.name!r} of {where}: it "
            "cannot change during a run; give it its value in the plant's parameters, or target an input")
    raise PlantConfigError(f"events: target {target!r} is the {var.causality} {var.name!r} of {where}: events set "
                           "inputs and tunable parameters; target the input it drives instead")


class EventTargets:
    """The events' effect on one plant: overrides of driven inputs, and the originals of free ones.

    ``lookup(target)`` returns the ``Target`` or raises PlantConfigError naming it and the fix.
    """

    def __init__(self, lookup):
        self._lookup = lookup
        self._resolved: dict[str, Target] = {}
        self.overrides: dict[object, tuple[str, float]] = {}
        """slot -> (set | bias, value) of the driven inputs under an event."""
        self._originals: dict[str, float] = {}

    def resolve(self, target: str, action: str) -> Target:
        if action not in ACTIONS:
            raise PlantConfigError(f"events: action {action!r} is not one of {', '.join(ACTIONS)}")
        if target not in self._resolved:
            self._resolved[target] = self._lookup(target)
        return self._resolved[target]

    def apply(self, target: str, action: str, value: float) -> str:
        """Apply an event now; returns what it did (for the record)."""
        tg = self.resolve(target, action)
        raw = tg.conversion.from_si(value) if tg.conversion is not None and action != "reset" else value
        if tg.kind == "driven":
            if action == "reset":
                self.overrides.pop(tg.slot, None)
                return f"{tg.label} driven again"
            self.overrides[tg.slot] = (action, raw)
            return f"{tg.label} {'=' if action == 'set' else '+='} {raw:g}"
        inst, vr = tg.instance, tg.value_reference
        now = inst.get([vr])[0]
        if tg.label not in self._originals:
            self._originals[tg.label] = now
        new = self._originals[tg.label] if action == "reset" else (raw if action == "set" else now + raw)
        inst.set([vr], [new])
        return f"{tg.label}: {now:g} -> {new:g}"

    def override(self, values: Sequence[float], slots: Sequence[object] | None = None) -> list[float]:
        """``values`` with the overrides of their slots (slot = index when ``slots`` is None)."""
        out = list(values)
        for i, v in enumerate(out):
            o = self.overrides.get(i if slots is None else slots[i])
            if o is not None:
                out[i] = o[1] if o[0] == "set" else v + o[1]
        return out
