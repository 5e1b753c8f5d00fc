"""Exceptions of the message contract."""
from __future__ import annotations

__all__ = ["MessageError", "ScenarioError"]


class MessageError(ValueError):
    """A payload that does not decode into the expected message: wrong schema, missing field, bad value."""

    def __init__(self, key: str, reason: str):
        super().__init__(f"{key}: {reason}")
        self.key = key
        self.reason = reason


class ScenarioError(ValueError):
    """A scenario file that cannot be run; the message names the file, the key and the fix."""
