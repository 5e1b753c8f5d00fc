"""Exceptions of the controller package."""
from __future__ import annotations

__all__ = ["ControllerError"]


class ControllerError(RuntimeError):
    """Root of the controller's exceptions: bad reference arrays, wrong state shapes, an unknown vessel.

    The message says what was wrong and how to fix it. Saturated thrust is *not* an error: it is reported in
    ``ControlOutput.saturated``.
    """
