"""Rate-limited logging: the first occurrences of each kind of problem in full, then one line per many.

A rogue peer or a misbehaving participant can send thousands of bad messages a second; each must leave a
trace, but the log must not drown the run. ``RateLimited.warn(kind, fmt, *args)`` logs the first ``first``
occurrences of ``kind`` in full and then every ``every``-th with its count; ``summary()`` logs the totals.
"""
from __future__ import annotations

import logging
import threading
from collections import Counter
from typing import Hashable

__all__ = ["RateLimited"]


class RateLimited:
    def __init__(self, log: logging.Logger, first: int = 5, every: int = 1000):
        self.log, self.first, self.every = log, first, every
        self.counts: Counter = Counter()
        self._lock = threading.Lock()

    def warn(self, kind: Hashable, fmt: str, *args) -> int:
        """Count one occurrence of ``kind``; log it if it is among the first or an ``every``-th. Returns the count."""
        with self._lock:
            self.counts[kind] += 1
            n = self.counts[kind]
        if n <= self.first:
            self.log.warning(fmt, *args)
        elif n % self.every == 0:
            self.log.warning(fmt + " (%d times so far)", *args, n)
        return n

    def summary(self, what: str) -> None:
        """Log the total per kind, if any occurred more often than was logged."""
        for kind, n in self.counts.items():
            if n > self.first:
                self.log.warning("%s: %d x %s", what, n, kind)

    def total(self) -> int:
        return sum(self.counts.values())
