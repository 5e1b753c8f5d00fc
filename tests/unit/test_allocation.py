"""Thrust allocation: exact when feasible, limits always respected, sensible when infeasible."""
from __future__ import annotations

import math

import numpy as np
import pytest

from controller.allocation import (
    AllocationSettings,
    ClipperAllocator,
    MilliAmpereAllocator,
    legal_angle,
    make_allocator,
)
from controller.errors import ControllerError
from fmus.params import load_vessel

DEG = math.pi / 180.0


@pytest.fixture(scope="module")
def ma():
    return load_vessel("milliampere")


@pytest.fixture(scope="module")
def nc():
    return load_vessel("northern_clipper")


def _ma_forces(cmds):
    return np.array([cmds["fx1"], cmds["fy1"], cmds["fx2"], cmds["fy2"]])


def _check_ma_limits(p, cmds):
    f = _ma_forces(cmds)
    assert math.hypot(f[0], f[1]) <= p.f_max * (1 + 1e-12)
    assert math.hypot(f[2], f[3]) <= p.f_max * (1 + 1e-12)


# -- milliAmpere ---------------------------------------------------------------------------------------------

def test_make_allocator_picks_the_vessel(ma, nc):
    assert isinstance(make_allocator(ma), MilliAmpereAllocator)
    assert isinstance(make_allocator(nc, 0.1), ClipperAllocator)
    with pytest.raises(ControllerError):
        make_allocator(object())


def test_milliampere_reproduces_every_feasible_tau_exactly(ma):
    alloc = make_allocator(ma)
    rng = np.random.default_rng(1)
    for _ in range(1000):
        f = rng.uniform(-1.0, 1.0, 4) * ma.f_max
        for j in (0, 2):
            n = math.hypot(f[j], f[j + 1])
            if n > ma.f_max:
                f[j:j + 2] *= ma.f_max / n * rng.uniform(0.0, 1.0)
        tau = ma.B @ f
        cmds, tau_a, sat = alloc.allocate(tau)
        assert not sat
        np.testing.assert_allclose(tau_a, tau, rtol=0, atol=1e-9)
        np.testing.assert_allclose(ma.B @ _ma_forces(cmds), tau_a, atol=1e-9)
        _check_ma_limits(ma, cmds)


def test_milliampere_commands_in_plant_order(ma):
    cmds, _, _ = make_allocator(ma).allocate([100.0, 50.0, 20.0])
    assert tuple(cmds) == tuple(ma.commands)
    assert all(isinstance(v, float) for v in cmds.values())


def test_milliampere_surge_split_is_even_when_free(ma):
    cmds, _, _ = make_allocator(ma).allocate([300.0, 0.0, 0.0])
    assert cmds["fx1"] == pytest.approx(150.0) and cmds["fx2"] == pytest.approx(150.0)


def test_milliampere_infeasible_keeps_limits_and_signs(ma):
    alloc = make_allocator(ma)
    rng = np.random.default_rng(2)
    n_sat = 0
    for _ in range(500):
        tau = rng.uniform(-3.0, 3.0, 3) * alloc.tau_max
        cmds, tau_a, sat = alloc.allocate(tau)
        _check_ma_limits(ma, cmds)
        np.testing.assert_allclose(ma.B @ _ma_forces(cmds), tau_a, atol=1e-9)
        if sat:
            n_sat += 1
            assert np.all(np.sign(tau_a) == np.sign(tau)), (tau, tau_a)
            assert np.all(np.abs(tau_a) <= np.abs(tau) + 1e-5 * alloc.tau_max)
    assert n_sat > 400


def test_milliampere_priority_yaw_over_surge(ma):
    alloc = make_allocator(ma)
    _, tau_a, sat = alloc.allocate([1000.0, 0.0, 1800.0])  # each alone is feasible, together not
    assert sat
    assert tau_a[2] / 1800.0 > tau_a[0] / 1000.0 > 0.0
    _, tau_a, sat = alloc.allocate([900.0, 0.0, 1200.0])  # slightly infeasible: yaw nearly kept
    assert sat and tau_a[2] > 0.9 * 1200.0


def test_bad_tau_raises(ma, nc):
    for alloc in (make_allocator(ma), make_allocator(nc, 0.1)):
        with pytest.raises(ControllerError):
            alloc.allocate([1.0, math.nan, 0.0])
        with pytest.raises(ControllerError):
            alloc.allocate([1.0, 2.0])


def test_settings_are_validated():
    with pytest.raises(ControllerError):
        AllocationSettings(priority=(1.0, 0.0, 1.0))
    with pytest.raises(ControllerError):
        AllocationSettings(sign_floor=1.5)


# -- Northern Clipper ----------------------------------------------------------------------------------------

def test_legal_angle_maps_into_the_unwrapped_range():
    lo, hi = -80 * DEG, 260 * DEG
    assert legal_angle(250 * DEG, lo, hi) == (pytest.approx(250 * DEG), False)
    assert legal_angle(-100 * DEG + 2 * math.pi, lo, hi)[0] == pytest.approx(260 * DEG)
    assert legal_angle(-150 * DEG, lo, hi) == (pytest.approx(210 * DEG), False)
    assert legal_angle(-85 * DEG, lo, hi) == (pytest.approx(-80 * DEG), True)
    assert legal_angle(-95 * DEG, lo, hi) == (pytest.approx(260 * DEG), True)
    lo, hi = -260 * DEG, 80 * DEG
    assert legal_angle(150 * DEG, lo, hi) == (pytest.approx(-210 * DEG), False)
    assert legal_angle(85 * DEG, lo, hi) == (pytest.approx(80 * DEG), True)
    assert legal_angle(95 * DEG, lo, hi) == (pytest.approx(-260 * DEG), True)


def _extended_pinv(p, tau):
    """Weighted pseudo-inverse of the extended thrust configuration (the allocator's stage 1), in the test."""
    lx, ly = p.lx, p.ly
    b = np.array([[1, 0, 1, 0, 0], [0, 1, 0, 1, 1], [-ly[0], lx[0], -ly[1], lx[1], lx[2]]], dtype=float)
    fa = p.f_max
    winv = np.diag([fa[0] ** 2, fa[0] ** 2, fa[1] ** 2, fa[1] ** 2, fa[2] ** 2])
    return winv @ b.T @ np.linalg.solve(b @ winv @ b.T, tau)


def _check_clipper_limits(p, cmds, prev_alpha, dt):
    f = np.array([cmds["f1"], cmds["f2"], cmds["f3"]])
    a = np.array([cmds["alpha1"], cmds["alpha2"]])
    assert np.all(f >= p.f_min - 1e-9) and np.all(f <= p.f_max + 1e-9), f
    assert np.all(a >= p.alpha_min - 1e-12) and np.all(a <= p.alpha_max + 1e-12), np.degrees(a)
    assert np.all(np.abs(a - prev_alpha) <= p.alpha_rate_max * dt + 1e-12)
    return a


def test_clipper_reproduces_feasible_tau_once_the_azimuths_have_turned(nc):
    dt = 0.1
    alloc = make_allocator(nc, dt)
    rng = np.random.default_rng(3)
    tested = 0
    while tested < 30:
        tau = rng.uniform(-1.0, 1.0, 3) * alloc.tau_max * [0.5, 0.3, 0.3]
        u = _extended_pinv(nc, tau)
        ok = nc.f_min[2] * 0.9 < u[4] < nc.f_max[2] * 0.9
        for j, (lo, hi) in enumerate(zip(nc.alpha_min, nc.alpha_max)):
            mag = math.hypot(u[2 * j], u[2 * j + 1])
            _, illegal = legal_angle(math.atan2(u[2 * j + 1], u[2 * j]) + 2 * DEG, lo, hi)
            _, illegal2 = legal_angle(math.atan2(u[2 * j + 1], u[2 * j]) - 2 * DEG, lo, hi)
            ok = ok and 0.05 * nc.f_max[j] < mag < 0.9 * nc.f_max[j] and not illegal and not illegal2
        if not ok:
            continue
        tested += 1
        alloc.reset()
        for _ in range(250):  # 25 s: a half turn takes 15 s
            cmds, tau_a, sat = alloc.allocate(tau)
        assert not sat
        np.testing.assert_allclose(tau_a, tau, rtol=1e-9, atol=1e-6)
        f = np.array([cmds["f1"], cmds["f2"], cmds["f3"]])
        np.testing.assert_allclose(nc.T(cmds["alpha1"], cmds["alpha2"]) @ f, tau_a, atol=1e-6)


def test_clipper_limits_hold_for_any_demand_sequence(nc):
    dt = 0.1
    alloc = make_allocator(nc, dt)
    rng = np.random.default_rng(4)
    prev = alloc.alpha
    tau = np.zeros(3)
    for k in range(1000):
        if k % 37 == 0:  # a new random demand, often far beyond capacity
            tau = rng.uniform(-2.0, 2.0, 3) * alloc.tau_max
        cmds, tau_a, _ = alloc.allocate(tau + rng.normal(0.0, 0.01, 3) * alloc.tau_max)
        prev = _check_clipper_limits(nc, cmds, prev, dt)
        f = np.array([cmds["f1"], cmds["f2"], cmds["f3"]])
        np.testing.assert_allclose(nc.T(cmds["alpha1"], cmds["alpha2"]) @ f, tau_a, atol=1e-6)
        assert tuple(cmds) == tuple(nc.commands)


def test_clipper_turns_along_the_legal_arc(nc):
    dt = 0.1
    alloc = ClipperAllocator(nc, dt, alpha0=(250 * DEG, -250 * DEG))
    prev = alloc.alpha
    a1, a2 = [prev[0]], [prev[1]]
    for _ in range(300):
        cmds, _, _ = alloc.allocate([3e5, 0.0, 0.0])  # straight ahead: both azimuths to 0 deg
        prev = _check_clipper_limits(nc, cmds, prev, dt)
        a1.append(prev[0])
        a2.append(prev[1])
    # The short way (250 -> 360 deg, -250 -> -360 deg) crosses the illegal sectors: must go the long way.
    assert np.all(np.diff(a1) <= 1e-12) and np.all(np.diff(a2) >= -1e-12)
    assert a1[-1] == pytest.approx(0.0, abs=1e-6) and a2[-1] == pytest.approx(0.0, abs=1e-6)
    _, tau_a, sat = alloc.allocate([3e5, 0.0, 0.0])
    assert not sat and tau_a[0] == pytest.approx(3e5)


def test_clipper_infeasible_keeps_signs_in_steady_state(nc):
    alloc = make_allocator(nc, 0.1)
    rng = np.random.default_rng(5)
    for _ in range(8):
        tau = rng.uniform(-1.0, 1.0, 3)
        tau = tau / np.max(np.abs(tau)) * alloc.tau_max * 1.5
        alloc.reset()
        for _ in range(200):  # 20 s: a half turn takes 15 s
            _, tau_a, sat = alloc.allocate(tau)
        assert sat
        assert np.all(np.sign(tau_a) == np.sign(tau)), (tau, tau_a)


def test_clipper_does_not_chatter_at_near_zero_demand(nc):
    alloc = make_allocator(nc, 0.1)
    for _ in range(300):
        alloc.allocate([0.0, 5e4, 1e6])
    start = alloc.alpha
    travel = 0.0
    prev = start
    for k in range(300):
        alloc.allocate(np.array([1.0, 0.0, 0.0]) * (-1) ** k * 50.0)  # 50 N flipping sign every sample
        travel += float(np.abs(alloc.alpha - prev).sum())
        prev = alloc.alpha
    assert travel < 1 * DEG


def test_clipper_state_roundtrip_and_validation(nc):
    alloc = make_allocator(nc, 0.1)
    for _ in range(50):
        alloc.allocate([-1e5, 2e4, 3e5])
    saved = alloc.state()
    outs = [alloc.allocate([5e4, -3e4, -2e5]) for _ in range(20)]
    alloc.reset()
    np.testing.assert_array_equal(alloc.alpha, [0.0, 0.0])
    alloc.set_state(saved)
    again = [alloc.allocate([5e4, -3e4, -2e5]) for _ in range(20)]
    for a, b in zip(outs, again):
        assert a.commands == b.commands
    with pytest.raises(ControllerError):
        alloc.set_state({"alpha": [270 * DEG, 0.0]})  # in azimuth 1's illegal sector
    with pytest.raises(ControllerError):
        alloc.set_state({"alpha": [0.0]})
