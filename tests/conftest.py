"""Shared test set-up: puts tests/ on sys.path, so tests import the third-party-shaped plants as ``plants``; and
ends the test process without interpreter teardown.

The FMU tests load pythonfmu FMUs into this process. Like ``berth`` (see berth/cli.py), the test process leaves
with ``os._exit`` once pytest has written everything (the summary, JUnit XML, the cache), because pythonfmu 0.7
with numpy in the slave can abort the interpreter's teardown (``corrupted double-linked list``, exit 134) after
every test passed. The exit status is pytest's own.
"""
from __future__ import annotations

import os
import sys

import pytest

_EXIT: dict[str, int] = {}


def pytest_sessionfinish(session, exitstatus):
    _EXIT["status"] = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    if "status" in _EXIT:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_EXIT["status"])
