"""Build the example's plant FMUs once per session (under a lock, so `pytest -n 2` workers build them once)."""
from __future__ import annotations

import fcntl
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "plant"))

from build import DEFAULT_DEST, build  # noqa: E402  (plant/build.py)


@pytest.fixture(scope="session", autouse=True)
def harbor_ferry_fmus() -> dict[str, Path]:
    """HarborFerry.fmu and HarborFerryMiswired.fmu in build/, built if missing or stale."""
    DEFAULT_DEST.mkdir(parents=True, exist_ok=True)
    with open(DEFAULT_DEST / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        return build(DEFAULT_DEST)
