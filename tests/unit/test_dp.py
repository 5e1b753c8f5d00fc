"""DP controller: control law, gains, anti-windup, state, and closed loops on the vessel models."""
from __future__ import annotations

import math

import numpy as np
import pytest

from controller.dp import ControlModel, DPController, DPGains, control_model, default_gains
from controller.errors import ControllerError
from controller.reference import PoseReference, Reference, TrajectoryReference, rotation
from fmus import milliampere as mam
from fmus.params import load_vessel

DEG = math.pi / 180.0
DT = 0.1


@pytest.fixture(scope="module")
def ma():
    return load_vessel("milliampere")


@pytest.fixture(scope="module")
def nc():
    return load_vessel("northern_clipper")


# -- test plants ---------------------------------------------------------------------------------------------

def _rk4(f, x, h):
    k1 = f(x)
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    return x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def planning_plant(p, disturbance_ned=(0.0, 0.0)):
    """milliAmpere planning model (eq. 3.2.4-3.2.8) driven by tau_achieved, plus a constant NED force (N)."""
    dist = np.array([disturbance_ned[0], disturbance_ned[1], 0.0])

    def advance(x, out, dt):
        def f(s):
            tau = out.tau_achieved + rotation(s[2]).T @ dist
            return np.concatenate([rotation(s[2]) @ s[3:], mam.planning_nu_dot(p, s[3:], tau)])

        for _ in range(2):
            x = _rk4(f, x, dt / 2)
        return x

    return advance


def simulation_plant(p):
    """milliAmpere simulation model (eq. 3.2.1-3.2.3, fmus.milliampere) driven by the thruster commands."""
    model = mam.MilliAmpereModel(p)
    return lambda x, out, dt: model.advance(x, [out.commands[n] for n in p.commands], dt)


def clipper_plant(p):
    """Northern Clipper M nu_dot + D nu = tau (eq. 3.2.11) driven by T(alpha_cmd) f."""
    minv, d = np.linalg.inv(p.M), p.D

    def advance(x, out, dt):
        c = out.commands
        tau = p.T(c["alpha1"], c["alpha2"]) @ np.array([c["f1"], c["f2"], c["f3"]])

        def f(s):
            return np.concatenate([rotation(s[2]) @ s[3:], minv @ (tau - d @ s[3:])])

        for _ in range(2):
            x = _rk4(f, x, dt / 2)
        return x

    return advance


def run(ctrl, plant, x0, source, t_end):
    x = np.array(x0, dtype=float)
    ts, xs, outs = [], [], []
    for k in range(int(round(t_end / DT))):
        out = ctrl.step(x[:3], x[3:], source.at(k * DT))
        x = plant(x, out, DT)
        ts.append((k + 1) * DT)
        xs.append(x.copy())
        outs.append(out)
    return np.array(ts), np.array(xs), outs


def settle_time(t, err, threshold):
    """First time after which err stays below threshold (inf if it does not)."""
    bad = np.nonzero(err >= threshold)[0]
    if len(bad) == 0:
        return 0.0
    return math.inf if bad[-1] + 1 >= len(t) else float(t[bad[-1] + 1])


def errors(xs, goal):
    pos = np.hypot(xs[:, 0] - goal[0], xs[:, 1] - goal[1])
    hdg = np.abs(np.angle(np.exp(1j * (xs[:, 2] - goal[2]))))
    return pos, hdg


# -- control law ---------------------------------------------------------------------------------------------

def test_heading_error_wraps(ma):
    ctrl = DPController(ma, dt=DT)
    out = ctrl.step([0.0, 0.0, 179 * DEG], [0.0, 0.0, 0.0], Reference.hold([0.0, 0.0, -179 * DEG]))
    assert out.eta_error[2] == pytest.approx(-2 * DEG)
    assert abs(out.eta_error[2]) == pytest.approx(2 * DEG)
    assert out.tau_desired[2] > 0.0  # turn the short way, towards -179 = 181 deg


def test_pid_law_with_given_gains(ma):
    gains = DPGains(kp=(100.0, 200.0, 300.0), kd=(10.0, 20.0, 30.0), ki=(1.0, 2.0, 3.0),
                    integral_limit=(1e9, 1e9, 1e9), band_distance=1e9, band_heading=1e9)
    ctrl = DPController(ma, gains, DT)
    eta, nu = np.array([1.0, 2.0, 0.3]), np.array([0.2, -0.1, 0.05])
    ref = Reference.from_body([0.5, 1.0, 0.25], [0.1, 0.0, 0.0])
    out1 = ctrl.step(eta, nu, ref)
    R = rotation(0.3)
    e = eta - ref.eta_d
    e_dot = R @ nu - ref.eta_dot_d
    kp, kd, ki = np.array(gains.kp), np.array(gains.kd), np.array(gains.ki)
    tau_ff = ctrl.model.feedforward(ref.nu_d, ref.nu_dot_d)
    np.testing.assert_allclose(out1.tau_desired, tau_ff - kp * (R.T @ e) - kd * (R.T @ e_dot), rtol=1e-12)
    np.testing.assert_allclose(out1.integral, e * DT)
    out2 = ctrl.step(eta, nu, ref)
    np.testing.assert_allclose(out2.tau_desired, out1.tau_desired - ki * (R.T @ (e * DT)), rtol=1e-12)


def test_feedforward_milliampere_planning_model(ma):
    ctrl = DPController(ma, dt=DT)
    nu_d, nu_dot_d = np.array([0.8, 0.2, 0.05]), np.array([0.05, -0.02, 0.01])
    ref = Reference.from_body([3.0, 4.0, 0.5], nu_d, nu_dot_d)
    out = ctrl.step(ref.eta_d, nu_d, ref)
    expected = ma.M_planning @ nu_dot_d + mam.planning_coriolis(ma, nu_d) + mam.planning_damping(ma, nu_d)
    np.testing.assert_allclose(out.tau_ff, expected, rtol=1e-12)
    np.testing.assert_allclose(out.tau_desired, expected, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(out.eta_error, 0.0, atol=1e-12)


def test_feedforward_clipper_linear_model_and_plan_tau(nc):
    ctrl = DPController(nc, dt=DT)
    nu_d, nu_dot_d = np.array([1.0, 0.1, 0.002]), np.array([0.01, 0.0, 0.0001])
    ref = Reference.from_body([0.0, 0.0, 0.0], nu_d, nu_dot_d)
    out = ctrl.step(ref.eta_d, nu_d, ref)
    np.testing.assert_allclose(out.tau_ff, nc.M @ nu_dot_d + nc.D @ nu_d, rtol=1e-12)
    planned = Reference.from_body([0.0, 0.0, 0.0], nu_d, nu_dot_d, tau_ff=[1e4, 2e3, 3e5])
    out = ctrl.step(planned.eta_d, nu_d, planned)
    np.testing.assert_allclose(out.tau_ff, [1e4, 2e3, 3e5])


def test_injected_model_is_used(ma):
    model = ControlModel(inertia=np.diag([1000.0, 2000.0, 3000.0]), damping=lambda nu: 10.0 * np.asarray(nu))
    ctrl = DPController(ma, dt=DT, model=model)
    ref = Reference.from_body([0, 0, 0], [0.1, 0.0, 0.0], [0.01, 0.0, 0.0])
    out = ctrl.step(ref.eta_d, ref.nu_d, ref)
    np.testing.assert_allclose(out.tau_ff, [1000.0 * 0.01 + 1.0, 0.0, 0.0])
    assert ctrl.gains.kp[0] == pytest.approx(1000.0 * ma.control["omega"][0] ** 2)


@pytest.mark.parametrize("vessel", ["milliampere", "northern_clipper"])
def test_default_gains_pole_placement(vessel):
    p = load_vessel(vessel)
    model = control_model(p)
    g = default_gains(p)
    m, d = np.diag(model.inertia), np.diag(model.linear_damping())
    w, z, ratio = np.array(p.control["omega"]), np.array(p.control["zeta"]), p.control["integral_ratio"]
    np.testing.assert_allclose(g.kp, m * w**2)
    np.testing.assert_allclose(g.kd, 2 * z * w * m - d, rtol=1e-6)
    np.testing.assert_allclose(g.ki, m * w**3 * ratio)
    assert all(k > 0 for k in g.kd)


def test_commands_in_plant_order(ma, nc):
    for p in (ma, nc):
        out = DPController(p, dt=DT).step([1.0, -1.0, 0.1], [0.0, 0.0, 0.0], Reference.hold([0, 0, 0]))
        assert tuple(out.commands) == tuple(p.commands)
        assert all(math.isfinite(v) for v in out.commands.values())


def test_bad_inputs_raise(ma):
    ctrl = DPController(ma, dt=DT)
    with pytest.raises(ControllerError):
        ctrl.step([0.0, math.nan, 0.0], [0.0, 0.0, 0.0], Reference.hold([0, 0, 0]))
    with pytest.raises(ControllerError):
        ctrl.step([0.0, 0.0, 0.0], [0.0, 0.0], Reference.hold([0, 0, 0]))
    with pytest.raises(ControllerError):
        ctrl.step([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], PoseReference([0, 0, 0]))
    with pytest.raises(ControllerError):
        DPController(ma, dt=0.0)
    with pytest.raises(ControllerError):
        DPGains(kp=(1, 1, 1), kd=(1, 1, 1), ki=(-1, 0, 0), integral_limit=(1, 1, 1))
    with pytest.raises(ControllerError):
        ctrl.set_state({"integral": [0.0, 0.0, 0.0], "bogus": 1})


# -- anti-windup ---------------------------------------------------------------------------------------------

def test_integral_bounded_and_frozen_while_saturated(ma):
    """A 1500 N push the 1000 N of thrust cannot hold: the integral stops growing once the thrust saturates."""
    base = default_gains(ma)
    gains = DPGains(base.kp, base.kd, base.ki, base.integral_limit, band_distance=1e9, band_heading=1e9)
    ctrl = DPController(ma, gains, DT)
    _, xs, outs = run(ctrl, planning_plant(ma, (1500.0, 0.0)), [0, 0, 0, 0, 0, 0], PoseReference([0, 0, 0]), 60)
    ki_z = np.array([np.array(gains.ki) * o.integral for o in outs])
    assert np.all(np.abs(ki_z) <= np.array(gains.integral_limit) + 1e-9)
    sat = np.array([o.saturated for o in outs])
    first = int(np.argmax(sat))
    assert sat[first:].all()
    assert xs[-1, 0] > 5.0  # pushed away: the setup really is infeasible
    z_x = np.array([o.integral[0] for o in outs])
    assert np.all(z_x[first:] <= z_x[first] + 1e-12)  # never pushed further into saturation
    assert abs(ki_z[-1, 0]) < gains.integral_limit[0]


def test_integral_only_near_the_reference(ma):
    ctrl = DPController(ma, dt=DT)
    _, xs, outs = run(ctrl, planning_plant(ma), [-50, 0, 0, 0, 0, 0], PoseReference([0, 0, 0]), 60)
    g = ctrl.gains
    for x, o in zip(xs, outs):
        assert np.all(np.abs(np.array(g.ki) * o.integral) <= np.array(g.integral_limit) + 1e-9)
    far = [o for o in outs if math.hypot(*o.eta_error[:2]) >= g.band_distance]
    assert len(far) > 100 and all(o.integral[0] == 0.0 and o.integral[1] == 0.0 for o in far)


def test_reference_jump_resets_the_integral(ma):
    ctrl = DPController(ma, dt=DT)
    ctrl.set_state({"integral": [5.0, -3.0, 0.2]})
    out = ctrl.step([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], Reference.hold([0.0, 0.0, 0.0]))
    assert not out.reference_jump and out.integral[0] == pytest.approx(5.0)
    out = ctrl.step([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], Reference.hold([0.1, 0.0, 0.0]))
    assert not out.reference_jump and out.integral[0] == pytest.approx(5.0 - 0.1 * DT)
    out = ctrl.step([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], Reference.hold([10.0, 0.0, 0.0]))
    assert out.reference_jump
    np.testing.assert_array_equal(out.integral, 0.0)
    ctrl.set_state({"integral": [1.0, 1.0, 0.1]})
    out = ctrl.step([10.0, 0.0, 0.0], [0.0, 0.0, 0.0], Reference.hold([10.0, 0.0, 90 * DEG]))
    assert out.reference_jump and out.integral[0] == 0.0


def test_moving_reference_is_not_a_jump(ma):
    ctrl = DPController(ma, dt=DT)
    t = np.arange(0.0, 30.0, 1.0)
    eta = np.column_stack([2.0 * t, np.zeros_like(t), np.zeros_like(t)])  # 2 m/s: 0.2 m per sample
    nu = np.tile([2.0, 0.0, 0.0], (len(t), 1))
    src = TrajectoryReference(t, eta, nu)
    for k in range(200):
        ref = src.at(k * DT)
        assert not ctrl.step(ref.eta_d, ref.nu_d, ref).reference_jump


# -- state and determinism -----------------------------------------------------------------------------------

@pytest.mark.parametrize("vessel", ["milliampere", "northern_clipper"])
def test_deterministic_and_state_restores(vessel):
    p = load_vessel(vessel)
    plant = planning_plant(p) if vessel == "milliampere" else clipper_plant(p)
    x0 = [-8.0, 3.0, 20 * DEG, 0.0, 0.0, 0.0]
    src = PoseReference([0.0, 0.0, 0.0])
    _, xa, oa = run(DPController(p, dt=DT), plant, x0, src, 20)
    _, xb, ob = run(DPController(p, dt=DT), plant, x0, src, 20)
    np.testing.assert_array_equal(xa, xb)
    assert all(a.commands == b.commands for a, b in zip(oa, ob))

    ctrl = DPController(p, dt=DT)
    x = np.array(x0)
    for k in range(150):
        x = plant(x, ctrl.step(x[:3], x[3:], src.at(k * DT)), DT)
    saved, x_saved = ctrl.state(), x.copy()
    tail = []
    for k in range(150, 250):
        out = ctrl.step(x[:3], x[3:], src.at(k * DT))
        tail.append(out)
        x = plant(x, out, DT)
    other = DPController(p, dt=DT)
    other.set_state(saved)
    x = x_saved
    for k, expected in zip(range(150, 250), tail):
        out = other.step(x[:3], x[3:], src.at(k * DT))
        assert out.commands == expected.commands
        x = plant(x, out, DT)
    other.reset()
    assert other.state()["integral"] == [0.0, 0.0, 0.0] and other.state()["prev_eta_d"] is None


# -- closed loops --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("plant_name", ["planning", "simulation"])
def test_milliampere_station_keeping_converges(ma, plant_name):
    plant = planning_plant(ma) if plant_name == "planning" else simulation_plant(ma)
    goal = (0.0, 0.0, 0.0)
    t, xs, outs = run(DPController(ma, dt=DT), plant, [-10.0, 0.0, 30 * DEG, 0, 0, 0], PoseReference(goal), 120)
    pos, hdg = errors(xs, goal)
    assert settle_time(t, pos, 0.5) < 40.0 and settle_time(t, hdg, 5 * DEG) < 20.0
    assert settle_time(t, pos, 0.1) < 120.0 and settle_time(t, hdg, 1 * DEG) < 120.0
    assert xs[:, 0].max() < 0.3  # overshoot past the goal along the approach
    assert np.abs(xs[:, 1]).max() < 0.5
    assert np.degrees(xs[:, 2]).min() > -3.0


def test_milliampere_offset_start_converges(ma):
    goal = (5.0, -2.0, 100 * DEG)
    x0 = [5.0 + 6.0, -2.0 - 8.0, 70 * DEG, 0.0, 0.0, 0.0]
    t, xs, _ = run(DPController(ma, dt=DT), simulation_plant(ma), x0, PoseReference(goal), 120)
    pos, hdg = errors(xs, goal)
    assert settle_time(t, pos, 0.1) < 120.0 and settle_time(t, hdg, 1 * DEG) < 120.0


def test_milliampere_tracks_a_planned_trajectory(ma):
    """A plan made with the planning model itself (2 s grid, piecewise-constant tau) is tracked closely."""
    h, k_n = 2.0, 61
    ts = np.arange(k_n) * h
    taus = np.array([[300 * math.sin(0.05 * t) + 200, 100 * math.sin(0.08 * t), 150 * math.sin(0.1 * t)]
                     for t in ts[:-1]])
    x = np.array([0.0, 0.0, 0.3, 0.0, 0.0, 0.0])
    states = [x]
    for tau in taus:
        def f(s, tau=tau):
            return np.concatenate([rotation(s[2]) @ s[3:], mam.planning_nu_dot(ma, s[3:], tau)])

        for _ in range(20):
            x = _rk4(f, x, h / 20)
        states.append(x)
    states = np.array(states)
    src = TrajectoryReference(ts, states[:, :3], states[:, 3:], tau_ff=taus)
    _, xs, outs = run(DPController(ma, dt=DT), planning_plant(ma), states[0], src, 118.0)
    err = np.array([[math.hypot(*o.eta_error[:2]), abs(o.eta_error[2])] for o in outs])
    assert err[:, 0].max() < 0.1 and err[:, 1].max() < 0.5 * DEG
    _, xs, outs = run(DPController(ma, dt=DT), simulation_plant(ma), states[0], src, 118.0)
    err = np.array([[math.hypot(*o.eta_error[:2]), abs(o.eta_error[2])] for o in outs])
    assert err[:, 0].max() < 1.5 and err[:, 1].max() < 3 * DEG  # planning model != simulation model


@pytest.fixture(scope="module")
def clipper_run(nc):
    goal = (0.0, 0.0, 0.0)
    ctrl = DPController(nc, dt=DT)
    t, xs, outs = run(ctrl, clipper_plant(nc), [-20.0, 0.0, 30 * DEG, 0, 0, 0], PoseReference(goal), 450)
    return t, xs, outs, goal, ctrl


def test_clipper_station_keeping_converges(clipper_run):
    t, xs, _, goal, _ = clipper_run
    pos, hdg = errors(xs, goal)
    assert settle_time(t, pos, 0.5) < 200.0 and settle_time(t, hdg, 5 * DEG) < 120.0
    assert settle_time(t, pos, 0.1) < 400.0 and settle_time(t, hdg, 1 * DEG) < 200.0
    assert xs[:, 0].max() < 1.0 and np.abs(xs[:, 1]).max() < 1.5
    assert np.degrees(xs[:, 2]).min() > -3.0


def test_clipper_commands_respect_limits_in_closed_loop(clipper_run, nc):
    _, _, outs, _, ctrl = clipper_run
    a = np.array([[o.commands["alpha1"], o.commands["alpha2"]] for o in outs])
    f = np.array([[o.commands["f1"], o.commands["f2"], o.commands["f3"]] for o in outs])
    assert np.all(a >= nc.alpha_min - 1e-12) and np.all(a <= nc.alpha_max + 1e-12)
    assert np.all(np.abs(np.diff(np.vstack([np.zeros(2), a]), axis=0)) <= nc.alpha_rate_max * DT + 1e-12)
    assert np.all(f >= nc.f_min - 1e-9) and np.all(f <= nc.f_max + 1e-9)
    for k in range(0, len(outs), 50):
        np.testing.assert_allclose(nc.T(*a[k]) @ f[k], outs[k].tau_achieved, atol=1e-6)
    g = ctrl.gains
    ki_z = np.array([np.array(g.ki) * o.integral for o in outs])
    assert np.all(np.abs(ki_z) <= np.array(g.integral_limit) + 1e-9)
