"""Plant dynamics in plain numpy: parameters, thrust limits, azimuth limits, current, RK4, planning model."""
from __future__ import annotations

import math

import numpy as np
import pytest

from fmus import milliampere as ma
from fmus import northern_clipper as nc
from fmus._rk4 import add_external, substeps
from fmus.params import load_vessel


@pytest.fixture(scope="module")
def mp():
    return load_vessel("milliampere")


@pytest.fixture(scope="module")
def cp():
    return load_vessel("northern_clipper")


def rot(psi):
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


# --- Northern Clipper parameters (FACTS.md numbers, two-sided scaling) ---

def test_clipper_matrices_match_facts(cp):
    M, D = cp.M, cp.D
    expected_M = {(0, 0): 6.7644e6, (1, 1): 1.1341e7, (1, 2): -3.4016e7, (2, 1): -3.4016e7, (2, 2): 4.4524e9}
    expected_D = {(0, 0): 7.7071e4, (1, 1): 2.5468e5, (1, 2): -2.0342e6, (2, 1): -6.7258e5, (2, 2): 3.8501e8}
    for (i, j), value in expected_M.items():
        assert M[i, j] == pytest.approx(value, rel=1e-4)
    for (i, j), value in expected_D.items():
        assert D[i, j] == pytest.approx(value, rel=1e-4)
    assert np.array_equal(M, M.T)
    assert M[0, 0] / D[0, 0] == pytest.approx(87.8, abs=0.1)


# --- milliAmpere simulation model ---

def test_milliampere_rest_eigenvalues_match_facts(mp):
    d = mp.damping
    D0 = np.array([[-d["X_u"], 0, 0], [0, -d["Y_v"], -d["Y_r"]], [0, -d["N_v"], -d["N_r"]]])
    eig = np.sort(np.linalg.eigvals(-np.linalg.solve(mp.M, D0)).real)
    assert eig == pytest.approx([-0.026, -0.019, -0.012], abs=1e-3)


def test_milliampere_free_decay(mp):
    model = ma.MilliAmpereModel(mp)
    state = model.advance([0, 0, 0, 1.0, 0.5, 0.2], [0, 0, 0, 0], 120.0, 0.01)
    assert np.all(np.abs(state[3:]) < 0.03)
    assert np.all(np.isfinite(state))


def test_milliampere_steady_surge_1000N(mp):
    model = ma.MilliAmpereModel(mp)
    state = model.advance(np.zeros(6), [500.0, 0.0, 500.0, 0.0], 600.0, 0.05)
    assert state[3] == pytest.approx(2.53, abs=0.01)
    assert state[4] == 0.0 and state[5] == 0.0 and state[1] == 0.0


def test_milliampere_derivative_is_the_model_equations(mp):
    model = ma.MilliAmpereModel(mp)
    state = np.array([3.0, -2.0, 0.7, 1.1, -0.4, 0.15])
    cmd = [300.0, -120.0, 420.0, 90.0]
    nu = state[3:]
    tau = mp.B @ np.asarray(cmd)
    expected = np.linalg.solve(mp.M, tau - ma.coriolis(mp, nu) - ma.damping(mp, nu))
    out = model.derivative(state, cmd)
    assert out[3:] == pytest.approx(expected, rel=1e-12, abs=1e-15)
    assert out[:3] == pytest.approx(rot(0.7) @ nu, rel=1e-12)


def test_milliampere_damping_and_coriolis_structure(mp):
    d, (u, v, r) = mp.damping, (0.8, -0.3, 0.2)
    d11 = -d["X_u"] - d["X_uu"] * abs(u) - d["X_uuu"] * u**2
    d22 = -d["Y_v"] - d["Y_vv"] * abs(v) - d["Y_rv"] * abs(r) - d["Y_vvv"] * v**2
    d23 = -d["Y_r"] - d["Y_vr"] * abs(v) - d["Y_rr"] * abs(r)
    d32 = -d["N_v"] - d["N_vv"] * abs(v) - d["N_rv"] * abs(r)
    d33 = -d["N_r"] - d["N_vr"] * abs(v) - d["N_rr"] * abs(r) - d["N_rrr"] * r**2
    D = np.array([[d11, 0, 0], [0, d22, d23], [0, d32, d33]])
    c13, c23 = -mp.m22 * v - mp.m23 * r, mp.m11 * u
    C = np.array([[0, 0, c13], [0, 0, c23], [-c13, -c23, 0]])
    nu = np.array([u, v, r])
    assert ma.damping(mp, nu) == pytest.approx(D @ nu, rel=1e-13)
    assert ma.coriolis(mp, nu) == pytest.approx(C @ nu, rel=1e-13)
    assert nu @ ma.coriolis(mp, nu) == pytest.approx(0.0, abs=1e-9)  # skew-symmetric C does no work


def test_milliampere_thruster_saturation_keeps_direction(mp):
    f = np.array([600.0, 800.0, 100.0, -200.0])
    sat = ma.saturate_thrust(mp, f)
    assert np.hypot(sat[0], sat[1]) == pytest.approx(mp.f_max)
    assert sat[:2] == pytest.approx(f[:2] * mp.f_max / 1000.0)
    assert np.array_equal(sat[2:], f[2:])
    assert ma.thrust(mp, f) == pytest.approx(mp.B @ sat, rel=1e-14)
    model = ma.MilliAmpereModel(mp)
    assert np.array_equal(model.derivative(np.zeros(6), f), model.derivative(np.zeros(6), sat))


def test_milliampere_current_is_relative_velocity(mp):
    speed, direction, psi = 0.4, 2.2, -0.6
    model = ma.MilliAmpereModel(mp, speed, direction)
    nu_c = rot(psi).T @ [speed * math.cos(direction), speed * math.sin(direction), 0.0]
    state = np.concatenate([[5.0, 1.0, psi], nu_c])
    out = model.derivative(state, [0, 0, 0, 0])
    assert out[3:] == pytest.approx(np.zeros(3), abs=1e-15)  # drifting with the water: no hydrodynamic force
    assert out[:2] == pytest.approx([speed * math.cos(direction), speed * math.sin(direction)], rel=1e-12)
    still = ma.MilliAmpereModel(mp).derivative(state, [0, 0, 0, 0])
    assert np.all(np.abs(still[3:5]) > 0)


# --- Northern Clipper ---

def test_clipper_thrust_and_force_limits(cp):
    f = [3e5, -5e4, -2e5]
    clipped = nc.saturate_thrust(cp, f)
    assert clipped.tolist() == [cp.f_max[0], 0.0, cp.f_min[2]]
    assert nc.thrust(cp, f, [0.4, -2.0]) == pytest.approx(cp.T(0.4, -2.0) @ clipped, rel=1e-13)
    model = nc.NorthernClipperModel(cp)
    state = np.array([0, 0, 0.3, 1.0, 0.2, 0.01, 0.4, -2.0])
    out = model.derivative(state, f + [0.4, -2.0])
    expected = np.linalg.solve(cp.M, cp.T(0.4, -2.0) @ clipped - cp.D @ state[3:6])
    assert out[3:6] == pytest.approx(expected, rel=1e-12)
    assert out[6:].tolist() == [0.0, 0.0]


@pytest.mark.parametrize("command_deg, legal_deg", [(0, 0), (190, 190), (-170, 190), (300, -60), (260, 260),
                                                    (265, 260), (275, -80), (-85, -80), (-80, -80), (620, 260)])
def test_legal_angle_thruster1(cp, command_deg, legal_deg):
    a = nc.legal_angle(math.radians(command_deg), cp.alpha_min[0], cp.alpha_max[0])
    assert math.degrees(a) == pytest.approx(legal_deg, abs=1e-9)


def test_legal_angle_thruster2_and_nan(cp):
    lo, hi = cp.alpha_min[1], cp.alpha_max[1]
    assert math.degrees(nc.legal_angle(math.radians(170), lo, hi)) == pytest.approx(-190)
    assert math.degrees(nc.legal_angle(math.radians(85), lo, hi)) == pytest.approx(80)
    assert math.degrees(nc.legal_angle(math.radians(95), lo, hi)) == pytest.approx(-260)
    assert math.isnan(nc.legal_angle(math.nan, lo, hi))


def test_azimuth_rate_limit(cp):
    model = nc.NorthernClipperModel(cp)
    state = np.zeros(8)
    out = model.advance(state, [0, 0, 0, 2.0, -2.0], 5.0, 0.01)
    assert out[6:] == pytest.approx([5 * cp.alpha_rate_max, -5 * cp.alpha_rate_max], rel=1e-12)
    out = model.advance(out, [0, 0, 0, 2.0, -2.0], 10.0, 0.01)
    assert out[6:].tolist() == [2.0, -2.0]


def test_azimuth_moves_along_the_legal_arc(cp):
    model = nc.NorthernClipperModel(cp)
    state = np.zeros(8)
    state[6] = math.radians(250.0)
    angles = []
    for _ in range(40):
        state = model.advance(state, [1e5, 0, 0, math.radians(-70.0), 0.0], 1.0, 0.05)
        angles.append(state[6])
    angles = np.degrees(angles)
    assert np.all(np.diff(angles) <= 0)  # down through 180 and 0, never up through the illegal 260..280
    assert angles[0] == pytest.approx(250.0 - math.degrees(cp.alpha_rate_max), abs=1e-9)
    assert angles[-1] == pytest.approx(-70.0)
    # A command into the illegal sector stops at the nearer limit.
    state = model.advance(state, [0, 0, 0, math.radians(275.0), math.radians(-95.0)], 60.0, 0.1)
    assert np.degrees(state[6:]) == pytest.approx([-80.0, -95.0])
    state = model.advance(state, [0, 0, 0, math.radians(265.0), math.radians(85.0)], 60.0, 0.1)
    assert np.degrees(state[6:]) == pytest.approx([260.0, 80.0])


def test_clipper_current_is_relative_velocity(cp):
    model = nc.NorthernClipperModel(cp, 0.5, math.pi / 2)
    psi = 0.9
    nu_c = rot(psi).T @ [0.0, 0.5, 0.0]
    out = model.derivative(np.concatenate([[0, 0, psi], nu_c, [0, 0]]), [0, 0, 0, 0, 0])
    assert out[3:6] == pytest.approx(np.zeros(3), abs=1e-15)
    assert out[:2] == pytest.approx([0.0, 0.5], abs=1e-15)


# --- RK4 integrator ---

def test_substeps_end_exactly_on_the_span():
    assert substeps(0.1, 0.01)[0] == 10
    assert substeps(0.105, 0.01) == (11, pytest.approx(0.005))
    assert substeps(0.004, 0.01) == (1, 0.004)
    assert substeps(0.0, 0.01) == (0, 0.0)
    for t_span, h_int in [(0.1, 0.0), (0.1, -1.0), (-0.1, 0.01), (math.nan, 0.01), (0.1, math.inf)]:
        with pytest.raises(ValueError):
            substeps(t_span, h_int)


def test_advance_splits_a_span_into_h_int_steps_and_one_short_step(mp):
    model = ma.MilliAmpereModel(mp, 0.2, 1.0)
    state, cmd = np.array([0, 0, 0.2, 1.0, 0.1, 0.05]), [300, 50, 300, -50]
    whole = model.advance(state, cmd, 0.1, 0.03)
    parts = state
    for h in (0.03, 0.03, 0.03, 0.1 - 3 * 0.03):
        parts = model.advance(parts, cmd, h, 1.0)
    assert np.array_equal(whole, parts)
    assert np.array_equal(model.advance(state, cmd, 0.0, 0.01), state)


def _convergence_ratio(advance, state, cmd, t_end, h):
    results = [advance(state, cmd, t_end, h / 2**k) for k in range(3)]
    return np.max(np.abs(results[0] - results[1])) / np.max(np.abs(results[1] - results[2]))


def test_rk4_fourth_order_milliampere(mp):
    # A run where no relative velocity component changes sign: |u|, |v|, |r| in D(nu) are not smooth at 0.
    model = ma.MilliAmpereModel(mp, 0.3, math.pi)
    ratio = _convergence_ratio(model.advance, np.array([0, 0, 0, 1.0, -0.3, 0.1]), [400, 0, 400, 0], 20.0, 0.4)
    assert 13.0 < ratio < 19.0


def test_rk4_fourth_order_clipper_while_slewing(cp):
    model = nc.NorthernClipperModel(cp, 0.3, 0.5)
    state = np.array([0, 0, 0, 2.0, 0.1, 0.005, 0.0, 0.0])
    ratio = _convergence_ratio(model.advance, state, [1.5e5, 1.5e5, 5e4, 3.0, -3.0], 12.0, 0.8)
    assert 13.0 < ratio < 19.0


def test_advance_rejects_bad_input(mp, cp):
    with pytest.raises(ValueError, match=r"cmd\[1\]"):
        ma.MilliAmpereModel(mp).advance(np.zeros(6), [0, math.nan, 0, 0], 0.1)
    with pytest.raises(ValueError, match="state must have 8"):
        nc.NorthernClipperModel(cp).advance(np.zeros(6), [0] * 5, 0.1)
    with pytest.raises(ValueError, match="current_speed"):
        ma.MilliAmpereModel(mp, -1.0)


# --- external force (X_ext, Y_ext, N_ext) ---

def test_external_force_is_added_to_the_thrust(mp, cp):
    ext = [120.0, -40.0, 25.0]
    state = np.array([0, 0, 0.3, 0.5, 0.1, 0.02])
    model = ma.MilliAmpereModel(mp, 0.2, 1.0)
    f = [900.0, 0.0, 100.0, 50.0]  # thruster 1 beyond f_max: the external force is added after saturation
    with_ext = model.derivative(state, f, ext)
    tau = ma.thrust(mp, f) + ext
    assert with_ext[3:] == pytest.approx(model.derivative(state, [0, 0, 0, 0])[3:] + np.linalg.solve(mp.M, tau),
                                         rel=1e-12, abs=1e-15)
    clipper = nc.NorthernClipperModel(cp)
    cstate = np.array([0, 0, 0.3, 1.0, 0.2, 0.01, 0.4, -2.0])
    cmd = [1e5, 5e4, 2e4, 0.4, -2.0]
    ext = [3e4, -2e4, 1e6]
    out = clipper.derivative(cstate, cmd, ext)
    expected = np.linalg.solve(cp.M, cp.T(0.4, -2.0) @ nc.saturate_thrust(cp, cmd[:3]) + ext - cp.D @ cstate[3:6])
    assert out[3:6] == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("vessel", ["milliampere", "northern_clipper"])
def test_constant_surge_force_from_rest_accelerates_at_x_over_m11(mp, cp, vessel):
    if vessel == "milliampere":
        model, m11, X, zero_state, zero_cmd = ma.MilliAmpereModel(mp), mp.m11, 200.0, np.zeros(6), [0.0] * 4
    else:
        model, m11, X, zero_state, zero_cmd = nc.NorthernClipperModel(cp), cp.M[0, 0], 5e4, np.zeros(8), [0.0] * 5
    out = model.advance(zero_state, zero_cmd, 1.0, 0.01, tau_ext=[X, 0.0, 0.0])
    assert out[3] == pytest.approx(X / m11 * 1.0, rel=2e-2)  # u = X/m11 t: damping is small over 1 s
    assert out[0] == pytest.approx(0.5 * X / m11, rel=2e-2)
    assert out[1] == 0.0 and out[2] == 0.0 and out[4] == 0.0 and out[5] == 0.0
    if vessel == "milliampere":  # the same as a thrust of X straight ahead, split over the two thrusters
        assert np.array_equal(out, model.advance(zero_state, [X / 2, 0.0, X / 2, 0.0], 1.0, 0.01))


@pytest.mark.parametrize("zero", [None, (0.0, 0.0, 0.0), (-0.0, -0.0, -0.0), (0.0, -0.0, 0.0)])
def test_zero_external_force_leaves_the_trajectory_bit_identical(mp, cp, zero):
    # Commands with signed zeros in tau: -0.0 + 0.0 would be +0.0, so a zero external force is not added.
    ma_model, nc_model = ma.MilliAmpereModel(mp, 0.3, 2.0), nc.NorthernClipperModel(cp, 0.4, -1.0)
    ma_state, nc_state = np.array([1.0, 2.0, 0.3, 0.0, -0.0, 0.0]), np.array([0, 0, 0.2, -0.0, 0.0, 0.0, 0.3, -0.3])
    ma_cmd, nc_cmd = [-0.0, 0.0, -0.0, -0.0], [0.0, -0.0, -0.0, 0.3, -2.0]
    assert np.array_equal(ma_model.advance(ma_state, ma_cmd, 0.1, 0.01, zero), ma_model.advance(ma_state, ma_cmd, 0.1))
    assert np.array_equal(nc_model.advance(nc_state, nc_cmd, 0.1, 0.01, zero), nc_model.advance(nc_state, nc_cmd, 0.1))
    if zero is not None:
        tau = add_external((-0.0, 1.0, -0.0), zero)
        assert tau == (-0.0, 1.0, -0.0) and [math.copysign(1.0, c) for c in tau] == [-1.0, 1.0, -1.0]


def test_external_force_is_checked(mp, cp):
    with pytest.raises(ValueError, match=r"tau_ext\[2\]"):
        ma.MilliAmpereModel(mp).advance(np.zeros(6), [0] * 4, 0.1, 0.01, [0.0, 1.0, math.nan])
    with pytest.raises(ValueError, match="tau_ext must have 3"):
        nc.NorthernClipperModel(cp).advance(np.zeros(8), [0] * 5, 0.1, 0.01, [1.0, 2.0])


# --- planning model (3.2.4-3.2.8) ---

def test_planning_model_terms(mp):
    d, (u, v, r) = mp.damping, (1.2, -0.4, 0.3)
    nu = np.array([u, v, r])
    Dp = np.diag([-d["X_u"] - d["X_uu"] * abs(u) - d["X_uuu"] * u**2,
                  -d["Y_v"] - d["Y_vv"] * abs(v) - d["Y_vvv"] * v**2,
                  -d["N_r"] - d["N_rr"] * abs(r)])
    Cp = np.array([[0, 0, -mp.m22 * v], [0, 0, mp.m11 * u], [mp.m22 * v, -mp.m11 * u, 0]])
    assert ma.planning_damping(mp, nu) == pytest.approx(Dp @ nu, rel=1e-13)
    assert ma.planning_coriolis(mp, nu) == pytest.approx(Cp @ nu, rel=1e-13)
    tau = np.array([500.0, -100.0, 80.0])
    nu_dot = ma.planning_nu_dot(mp, nu, tau)
    assert mp.M_planning @ nu_dot + Cp @ nu + Dp @ nu == pytest.approx(tau, rel=1e-12)


def test_planning_model_is_vectorised(mp):
    rng = np.random.default_rng(3)
    nu, tau = rng.normal(size=(3, 7)), rng.normal(scale=300, size=(3, 7))
    batch = ma.planning_nu_dot(mp, nu, tau)
    assert batch.shape == (3, 7)
    for k in range(7):
        assert batch[:, k] == pytest.approx(ma.planning_nu_dot(mp, nu[:, k], tau[:, k]), rel=1e-14)
    with pytest.raises(ValueError):
        ma.planning_damping(mp, np.zeros(4))


def test_planning_and_simulation_agree_in_pure_surge(mp):
    nu = np.array([1.7, 0.0, 0.0])
    assert ma.planning_damping(mp, nu) == pytest.approx(ma.damping(mp, nu), rel=1e-14)
    assert np.array_equal(ma.planning_coriolis(mp, nu), np.zeros(3))
    steady = np.array([2.52933062, 0.0, 0.0])
    assert ma.planning_damping(mp, steady)[0] == pytest.approx(1000.0, rel=1e-6)


def test_milliampere_is_directionally_unstable_in_transit(mp):
    """A property of the specified model, recorded so a change to it is noticed: with C(nu) of 3.2.2 the sway-yaw
    motion is unstable at speed (Munk moment (m22 - m11) u v and m11 u r against small linear damping), so an
    open-loop surge run with a small sway/yaw disturbance settles into a turn. The DP controller must hold yaw."""
    model = ma.MilliAmpereModel(mp)
    cmd = [200.0, 0.0, 200.0, 0.0]
    steady = model.advance(np.zeros(6), cmd, 800.0, 0.05)
    eps = 1e-6
    jac = np.column_stack([(model.derivative(steady + e, cmd) - model.derivative(steady - e, cmd))[3:] / (2 * eps)
                           for e in np.eye(6)[3:] * eps])
    assert steady[3] == pytest.approx(1.63, abs=0.01)
    assert np.max(np.linalg.eigvals(jac).real) > 0.1
    disturbed = model.advance(steady + [0, 0, 0, 0, 0.0, 1e-3], cmd, 120.0, 0.05)
    assert abs(disturbed[5]) > 0.1
