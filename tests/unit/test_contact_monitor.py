"""The in-run collision referee (orchestrator.metrics.ContactMonitor): its fast path never changes the answer
of the exact polygon test, and it stops at the same sample as the after-run clearance."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import Polygon

from fmus.params import load_vessel
from messages.scenario import load_scenario
from orchestrator.metrics import ContactMonitor, clearance

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("name", ["milliampere_obstacles_closed_loop", "milliampere_partial_map",
                                  "clipper_obstacles_open_loop"])
def test_fast_path_agrees_with_the_exact_test_and_the_clearance(name):
    sc = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    hull = load_vessel(sc.vessel.model).hull
    harbor = Polygon(sc.harbor.polygon)
    rng = np.random.default_rng(7)
    (x0, y0), (x1, y1) = np.min(sc.harbor.polygon, axis=0), np.max(sc.harbor.polygon, axis=0)
    for _ in range(12):  # random straight runs that start in open water, some ending in an obstacle or on land
        start = np.array(sc.start.pose)
        end = np.array([rng.uniform(x0 - 10, x1 + 10), rng.uniform(y0 - 10, y1 + 10), rng.uniform(-math.pi, math.pi)])
        n = int(np.hypot(*(end[:2] - start[:2])) / 0.3) + 2  # 0.3 m per sample
        eta = start + np.linspace(0, 1, n)[:, None] * (end - start)
        t = np.arange(n) * 0.1
        mon, exact = ContactMonitor(hull, harbor, sc.obstacles), ContactMonitor(hull, harbor, sc.obstacles)
        first = next((i for i in range(n) if mon.check(t[i], eta[i]) is not None), None)
        want = next((i for i in range(n) if exact._exact(t[i], eta[i]) is not None), None)
        assert first == want
        values, _ = clearance(t, eta, hull, harbor, sc.obstacles)
        touching = np.flatnonzero(values <= 1e-9)
        assert (first is None) == (touching.size == 0)
        if first is not None:
            assert first == touching[0]
