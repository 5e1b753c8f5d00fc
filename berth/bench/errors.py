"""The one exception root of ``berth bench``."""
from __future__ import annotations

__all__ = ["BenchError"]


class BenchError(ValueError):
    """A benchmark that cannot be set up: a bad option, an unknown vessel, class or method, a results folder
    that holds another sweep (``berth bench`` exit 2). The message names the option and the values allowed."""
