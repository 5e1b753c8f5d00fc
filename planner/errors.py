"""Exceptions of the planner package.

An infeasible or unconverged optimal control problem is *not* an exception: ``DockingOCP.solve`` returns an
``OCPResult`` with ``success=False`` and the solver's status. These exceptions are for errors a caller can fix:
wrong shapes, a polygon with more half-spaces than the built problem holds, bad settings.
"""
from __future__ import annotations

__all__ = ["PlannerError", "PlanInfeasible", "PlannerConfigError"]


class PlannerError(RuntimeError):
    """Root of the planner's exceptions."""


class PlanInfeasible(PlannerError):
    """No plan can be made (e.g. no path through the harbor); raised by methods that cannot fall back."""


class PlannerConfigError(PlannerError):
    """A programming or configuration error: the message says what was wrong and how to fix it."""
