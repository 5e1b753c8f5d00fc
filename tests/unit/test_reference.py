"""Reference signals: station keeping, trajectory interpolation, holding outside the plan."""
from __future__ import annotations

import math

import numpy as np
import pytest

from controller.errors import ControllerError
from controller.reference import PoseReference, Reference, TrajectoryReference, rotation, wrap_angle

DEG = math.pi / 180.0


def test_wrap_angle_range():
    assert wrap_angle(math.pi) == pytest.approx(math.pi)
    assert wrap_angle(-math.pi) == pytest.approx(math.pi)
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(358 * DEG) == pytest.approx(-2 * DEG)
    a = wrap_angle(np.linspace(-20, 20, 1001))
    assert np.all(a > -math.pi) and np.all(a <= math.pi)


def test_pose_reference_is_constant_with_zero_velocity():
    src = PoseReference([3.0, -4.0, 370 * DEG])
    for t in (-5.0, 0.0, 12.3, 1e6):
        ref = src.at(t)
        np.testing.assert_allclose(ref.eta_d, [3.0, -4.0, 10 * DEG])
        np.testing.assert_array_equal(ref.nu_d, 0.0)
        np.testing.assert_array_equal(ref.nu_dot_d, 0.0)
        np.testing.assert_array_equal(ref.eta_dot_d, 0.0)
        assert ref.tau_ff is None


def test_reference_from_body_rotates_velocity_and_is_read_only():
    ref = Reference.from_body([0.0, 0.0, 90 * DEG], [1.0, 0.5, 0.1])
    np.testing.assert_allclose(ref.eta_dot_d, [-0.5, 1.0, 0.1], atol=1e-12)
    with pytest.raises(ValueError):
        ref.eta_d[0] = 1.0
    with pytest.raises(ControllerError):
        Reference.from_body([0.0, math.nan, 0.0])


def _traj(**kw):
    t = [10.0, 12.0, 16.0]
    eta = [[0.0, 0.0, 0.0], [2.0, 1.0, 0.2], [6.0, 1.0, 0.4]]
    nu = [[1.0, 0.0, 0.0], [1.2, 0.2, 0.1], [0.0, 0.0, 0.0]]
    return TrajectoryReference.from_arrays(t, eta, nu, **kw)


def test_trajectory_mid_sample_values():
    ref = _traj().at(11.0)
    np.testing.assert_allclose(ref.eta_d, [1.0, 0.5, 0.1])
    np.testing.assert_allclose(ref.nu_d, [1.1, 0.1, 0.05])
    np.testing.assert_allclose(ref.nu_dot_d, [0.1, 0.1, 0.05])  # (nu_1 - nu_0) / 2 s
    np.testing.assert_allclose(ref.eta_dot_d, rotation(0.1) @ [1.1, 0.1, 0.05])
    ref = _traj().at(15.0)
    np.testing.assert_allclose(ref.eta_d, [5.0, 1.0, 0.35])
    np.testing.assert_allclose(ref.nu_d, [0.3, 0.05, 0.025])
    np.testing.assert_allclose(ref.nu_dot_d, [-0.3, -0.05, -0.025])


def test_trajectory_at_samples_returns_samples():
    tr = _traj()
    for k, t in enumerate(tr.t):
        ref = tr.at(float(t))
        np.testing.assert_allclose(ref.eta_d, tr.eta[k])
        np.testing.assert_allclose(ref.nu_d, tr.nu[k])


def test_heading_interpolates_along_shortest_arc():
    t = [0.0, 1.0]
    eta = [[0.0, 0.0, 170 * DEG], [0.0, 0.0, -170 * DEG]]
    tr = TrajectoryReference(t, eta, np.zeros((2, 3)))
    assert abs(tr.at(0.5).eta_d[2]) == pytest.approx(math.pi)
    assert tr.at(0.25).eta_d[2] == pytest.approx(175 * DEG)
    assert tr.at(0.75).eta_d[2] == pytest.approx(-175 * DEG)
    eta = [[0.0, 0.0, -10 * DEG], [0.0, 0.0, 350 * DEG]]  # the same heading: no turn at all
    tr = TrajectoryReference(t, eta, np.zeros((2, 3)))
    assert tr.at(0.5).eta_d[2] == pytest.approx(-10 * DEG)


def test_holds_end_pose_with_zero_velocity_outside_the_plan():
    tr = _traj(tau_ff=[[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    for t, k in ((15.999999, None), (16.0 + 1e-9, 2), (100.0, 2), (10.0 - 1e-9, 0), (-50.0, 0)):
        ref = tr.at(t)
        if k is None:
            assert np.any(ref.nu_d != 0.0)
            continue
        np.testing.assert_allclose(ref.eta_d, tr.eta[k])
        np.testing.assert_array_equal(ref.nu_d, 0.0)
        np.testing.assert_array_equal(ref.nu_dot_d, 0.0)
        np.testing.assert_array_equal(ref.eta_dot_d, 0.0)
        assert ref.tau_ff is None


def test_given_nu_dot_and_tau_per_sample_or_per_interval():
    per_sample = [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [4.0, 0.0, 0.0]]
    ref = _traj(nu_dot=per_sample).at(11.0)
    np.testing.assert_allclose(ref.nu_dot_d, [1.0, 0.0, 0.0])
    ref = _traj(nu_dot=[[7.0, 0.0, 0.0], [8.0, 0.0, 0.0]]).at(11.5)
    np.testing.assert_allclose(ref.nu_dot_d, [7.0, 0.0, 0.0])
    tr = _traj(tau_ff=[[100.0, 0.0, 0.0], [200.0, 10.0, 0.0]])
    np.testing.assert_allclose(tr.at(11.9).tau_ff, [100.0, 0.0, 0.0])
    np.testing.assert_allclose(tr.at(12.1).tau_ff, [200.0, 10.0, 0.0])
    tr = _traj(tau_ff=per_sample)
    np.testing.assert_allclose(tr.at(14.0).tau_ff, [3.0, 0.0, 0.0])


def test_single_sample_holds_that_pose():
    tr = TrajectoryReference([5.0], [[1.0, 2.0, 0.5]], [[1.0, 0.0, 0.0]])
    for t in (0.0, 5.0, 9.0):
        ref = tr.at(t)
        np.testing.assert_allclose(ref.eta_d, [1.0, 2.0, 0.5])
        np.testing.assert_array_equal(ref.nu_d, 0.0)


def test_from_arrays_copies_its_inputs():
    t = np.array([0.0, 1.0])
    eta = np.zeros((2, 3))
    nu = np.zeros((2, 3))
    tr = TrajectoryReference.from_arrays(t, eta, nu)
    eta[1, 0] = 99.0
    assert tr.at(1.0).eta_d[0] == 0.0


@pytest.mark.parametrize(
    "t, eta, nu, kw",
    [
        ([0.0, 0.0], np.zeros((2, 3)), np.zeros((2, 3)), {}),
        ([1.0, 0.0], np.zeros((2, 3)), np.zeros((2, 3)), {}),
        ([], np.zeros((0, 3)), np.zeros((0, 3)), {}),
        ([0.0, 1.0], np.zeros((3, 3)), np.zeros((2, 3)), {}),
        ([0.0, 1.0], np.zeros((2, 2)), np.zeros((2, 3)), {}),
        ([0.0, 1.0], [[0, 0, 0], [0, math.nan, 0]], np.zeros((2, 3)), {}),
        ([0.0, 1.0], np.zeros((2, 3)), np.zeros((2, 3)), {"tau_ff": np.zeros((5, 3))}),
        ([0.0, 1.0], np.zeros((2, 3)), np.zeros((2, 3)), {"nu_dot": np.zeros((2, 2))}),
    ],
)
def test_bad_arrays_raise_controller_error(t, eta, nu, kw):
    with pytest.raises(ControllerError):
        TrajectoryReference(t, eta, nu, **kw)
