"""CasADi planning models (planner.ocp.models) against hand-written numpy versions of the thesis equations and
against the plant models in fmus/."""
from __future__ import annotations

import math

import numpy as np
import pytest

from fmus.params import load_vessel
from planner.errors import PlannerConfigError, PlannerError
from planner.ocp.models import MilliAmpereModel, NorthernClipperModel, planning_model, rotation_3dof

RNG = np.random.default_rng(20261213)


@pytest.fixture(scope="module")
def ma():
    return MilliAmpereModel()


@pytest.fixture(scope="module")
def nc():
    return NorthernClipperModel()


def _rot(psi):
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ma_xdot_numpy(p, x, u):
    """eq. 3.2.4-3.2.10 written out independently."""
    d = p.damping
    uu, vv, rr = x[3:6]
    tau = np.array([u[0] + u[2], u[1] + u[3], p.thruster_x[0] * u[1] + p.thruster_x[1] * u[3]])
    c = np.array([-p.m22 * vv * rr, p.m11 * uu * rr, p.m22 * vv * uu - p.m11 * uu * vv])
    dn = np.array([(-d["X_u"] - d["X_uu"] * abs(uu) - d["X_uuu"] * uu**2) * uu,
                   (-d["Y_v"] - d["Y_vv"] * abs(vv) - d["Y_vvv"] * vv**2) * vv,
                   (-d["N_r"] - d["N_rr"] * abs(rr)) * rr])
    m = np.asarray(p.S) * np.array([p.m11, p.m22, p.m33])
    return np.concatenate([_rot(x[2]) @ x[3:6], (tau - c - dn) / m])


def _random_ma(n=20):
    for _ in range(n):
        x = np.concatenate([RNG.uniform(-50, 50, 2), RNG.uniform(-4, 4, 1), RNG.uniform(-2, 2, 2),
                            RNG.uniform(-0.3, 0.3, 1)])
        yield x, RNG.uniform(-500, 500, 4)


def _random_nc(p, n=20):
    for _ in range(n):
        x = np.concatenate([RNG.uniform(-200, 200, 2), RNG.uniform(-4, 4, 1), RNG.uniform(-2, 2, 2),
                            RNG.uniform(-0.02, 0.02, 1), RNG.uniform(p.alpha_min, p.alpha_max)])
        u = np.concatenate([RNG.uniform(p.f_min, p.f_max), RNG.uniform(-0.2, 0.2, 2)])
        yield x, u


def test_dimensions_and_bounds(ma, nc):
    assert (ma.nx, ma.nu, ma.ncmd) == (6, 4, 4)
    assert (nc.nx, nc.nu, nc.ncmd) == (8, 5, 5)
    pm, pn = load_vessel("milliampere"), load_vessel("northern_clipper")
    np.testing.assert_allclose(ma.u_ub, pm.f_max)
    np.testing.assert_allclose(ma.u_lb, -pm.f_max)
    np.testing.assert_allclose(nc.x_lb[6:], pn.alpha_min)
    np.testing.assert_allclose(nc.x_ub[6:], pn.alpha_max)
    np.testing.assert_allclose(nc.u_lb, np.concatenate([pn.f_min, [-pn.alpha_rate_max] * 2]))
    np.testing.assert_allclose(nc.u_ub, np.concatenate([pn.f_max, [pn.alpha_rate_max] * 2]))
    np.testing.assert_array_equal(ma.hull, pm.hull)
    np.testing.assert_array_equal(nc.hull, pn.hull)
    for m in (ma, nc):
        for a in (m.x_lb, m.x_ub, m.x_scale):
            assert a.shape == (m.nx,)
        for a in (m.u_lb, m.u_ub, m.u_scale):
            assert a.shape == (m.nu,)
        assert m.ode.size_in(0) == (m.nx, 1) and m.ode.size_out(0) == (m.nx, 1)
    assert ma.command_names == ("fx1", "fy1", "fx2", "fy2")
    assert nc.command_names == ("f1", "f2", "f3", "alpha1", "alpha2")


def test_milliampere_ode_matches_thesis_equations(ma):
    for x, u in _random_ma():
        np.testing.assert_allclose(ma.xdot(x, u), _ma_xdot_numpy(ma.params, x, u), rtol=1e-12, atol=1e-12)


def test_clipper_ode_matches_thesis_equations(nc):
    p = nc.params
    for x, u in _random_nc(p):
        tau = p.T(x[6], x[7]) @ u[0:3]
        nu_dot = np.linalg.solve(p.M, tau - p.D @ x[3:6])
        want = np.concatenate([_rot(x[2]) @ x[3:6], nu_dot, u[3:5]])
        np.testing.assert_allclose(nc.xdot(x, u), want, rtol=1e-10, atol=1e-14)


def test_rotation_is_fossen_body_to_ned():
    np.testing.assert_allclose(np.array(rotation_3dof(0.3)), _rot(0.3))


def test_tau_and_commands_mapping(ma, nc):
    x = np.zeros((3, 6))
    u = np.array([[100.0, 10.0, 50.0, -20.0], [0.0, 0.0, 0.0, 0.0]])
    tau = ma.tau(x, u)
    np.testing.assert_allclose(tau, (ma.params.B @ u.T).T)
    np.testing.assert_allclose(ma.commands(x, u), u)
    xc = np.zeros((3, 8))
    xc[:, 6] = [0.0, 0.2, 0.4]
    xc[:, 7] = [0.0, -0.2, -0.4]
    uc = np.array([[1e5, 1e5, 1e4, 0.02, -0.02], [1e5, 0.0, 0.0, 0.02, -0.02]])
    cmd = nc.commands(xc, uc)
    np.testing.assert_allclose(cmd[:, 0:3], uc[:, 0:3])
    np.testing.assert_allclose(cmd[:, 3:5], xc[1:, 6:8])  # angles at the end of each interval
    tau = nc.tau(xc, uc)
    np.testing.assert_allclose(tau[0], nc.params.T(0.1, -0.1) @ uc[0, 0:3], rtol=1e-12)
    np.testing.assert_allclose(tau[1], nc.params.T(0.3, -0.3) @ uc[1, 0:3], rtol=1e-12)


def test_thrust_disc_constraint(ma):
    g, lb, ub = ma.control_constraints(np.array([300.0, 400.0, 500.0, 0.0]))
    np.testing.assert_allclose(np.array(g).ravel(), [0.0, 0.0], atol=1e-12)
    g, _, _ = ma.control_constraints(np.array([500.0, 500.0, 0.0, 0.0]))
    assert np.array(g).ravel()[0] > 0
    assert np.all(np.isinf(lb)) and np.all(ub == 0)


def test_factory_and_errors():
    assert isinstance(planning_model("milliampere"), MilliAmpereModel)
    assert isinstance(planning_model(load_vessel("northern_clipper")), NorthernClipperModel)
    with pytest.raises(PlannerConfigError, match="NorthernClipperModel"):
        MilliAmpereModel(load_vessel("northern_clipper"))
    with pytest.raises(PlannerError, match="nu_max"):
        MilliAmpereModel(nu_max=(1.0, 2.0))
    with pytest.raises(ValueError, match="known models"):
        planning_model("titanic")
    m = MilliAmpereModel(nu_max=(3.0, 1.0, 0.5))
    np.testing.assert_allclose(m.x_ub[3:], [3.0, 1.0, 0.5])


def test_cross_check_milliampere_fmu_planning_model(ma):
    """The OCP's CasADi planning model equals the numpy one the plant package ships (fmus.milliampere)."""
    fm = pytest.importorskip("fmus.milliampere")
    if not hasattr(fm, "planning_nu_dot"):
        pytest.skip("fmus.milliampere has no planning_nu_dot yet")
    for x, u in _random_ma():
        tau = ma.params.B @ u
        np.testing.assert_allclose(ma.xdot(x, u)[3:6], fm.planning_nu_dot(ma.params, x[3:6], tau),
                                   rtol=1e-12, atol=1e-12)


def test_cross_check_clipper_fmu_model(nc):
    """With the azimuths held (commanded to their current angles), the plant's eta/nu derivative equals the
    OCP model's (fmus.northern_clipper, no current)."""
    fm = pytest.importorskip("fmus.northern_clipper")
    if not hasattr(fm, "NorthernClipperModel"):
        pytest.skip("fmus.northern_clipper has no NorthernClipperModel yet")
    plant = fm.NorthernClipperModel(nc.params)
    for x, u in _random_nc(nc.params):
        cmd = np.concatenate([u[0:3], x[6:8]])
        want = plant.derivative(x, cmd)
        got = nc.xdot(x, np.concatenate([u[0:3], [0.0, 0.0]]))
        np.testing.assert_allclose(got[0:6], want[0:6], rtol=1e-9, atol=1e-12)
