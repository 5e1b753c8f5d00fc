"""The plant library's pure logic (no FMUs): thruster dynamics (``fmus.thruster_dynamics``) and the current and wind
models (``fmus.environment``), against hand-computed values."""
from __future__ import annotations

import math
import random
import struct

import pytest

from fmus import thruster_dynamics as td
from fmus.environment import NEVER, CurrentProfile, WindModel, relative_wind

RHO = 1.226


def bits(x: float) -> bytes:
    return struct.pack("<d", x)


# --- thruster dynamics -------------------------------------------------------------------------------------------

def test_lag_without_time_constant_is_an_assignment():
    target = 0.1 + 0.2  # not representable exactly: any arithmetic on it would show
    assert bits(td.lag(123.0, target, 0.1, 0.0)) == bits(target)
    assert bits(td.lag(5.0, -0.0, 0.1, 0.0)) == bits(-0.0)


def test_lag_is_the_exact_first_order_response():
    T, h = 2.0, 0.1
    s = 0.0
    for _ in range(20):  # one time constant
        s = td.lag(s, 400.0, h, T)
    assert s == pytest.approx(400.0 * (1.0 - math.exp(-1.0)), rel=1e-13)  # ~63.2 %
    # Exact discretization: one step of length T gives the same as 20 steps of T/20.
    assert td.lag(0.0, 400.0, T, T) == pytest.approx(s, rel=1e-13)
    # A zero-length step changes nothing.
    assert td.lag(3.5, 400.0, 0.0, T) == 3.5


def test_magnitude_limit_scales_only_when_it_binds():
    fx, fy = 0.1 + 0.2, -0.7
    out = td.limit_magnitude(fx, fy, 500.0)
    assert tuple(map(bits, out)) == (bits(fx), bits(fy))
    gx, gy = td.limit_magnitude(400.0, 400.0, 500.0)
    assert math.hypot(gx, gy) == pytest.approx(500.0, rel=1e-15)
    assert gx == pytest.approx(gy) and gx > 0
    assert td.limit_magnitude(-600.0, 0.0, 500.0) == (-500.0, 0.0)


def test_rate_limits():
    assert td.rate_limit(0.0, 10.0, 3.0) == 3.0
    assert td.rate_limit(0.0, -10.0, 3.0) == -3.0
    new = 0.1 + 0.2
    assert bits(td.rate_limit(0.0, new, 3.0)) == bits(new)
    x, y = td.rate_limit_vector((1.0, 1.0), (4.0, 5.0), 2.5)  # change (3, 4), length 5 -> half of it
    assert (x, y) == pytest.approx((2.5, 3.0))
    assert td.rate_limit_vector((1.0, 1.0), (2.0, 2.0), 2.5) == (2.0, 2.0)


def test_vector_thruster_rate_limit_ramps_linearly():
    s = (0.0, 0.0)
    for k in range(1, 11):
        s, out = td.step_vector_thruster(s, (300.0, 400.0), 1.0, 0.1, T=0.0, f_max=1e9, f_rate_max=100.0)
        assert math.hypot(*out) == pytest.approx(10.0 * k)
        assert out[0] / out[1] == pytest.approx(0.75)


def test_health_scales_the_delivered_force_and_the_state_keeps_following():
    s = (0.0, 0.0)
    s, out = td.step_vector_thruster(s, (300.0, 0.0), 0.0, 0.1, T=0.0, f_max=500.0, f_rate_max=1e12)
    assert out == (0.0, 0.0) and s == (300.0, 0.0)
    s, out = td.step_vector_thruster(s, (300.0, 0.0), 0.5, 0.1, T=0.0, f_max=500.0, f_rate_max=1e12)
    assert out == (150.0, 0.0)
    for health, factor in ((7.0, 1.0), (-3.0, 0.0)):  # clipped to [0, 1]
        _, out = td.step_vector_thruster(s, (300.0, 0.0), health, 0.1, T=0.0, f_max=500.0, f_rate_max=1e12)
        assert out == (300.0 * factor, 0.0)
    s3, f3 = td.step_scalar_thruster(0.0, 5e4, 0.0, 0.1, T=0.0, f_min=-1e5, f_max=1e5, f_rate_max=1e12)
    assert (s3, f3) == (5e4, 0.0)


def test_order_limit_lag_rate_health():
    # Command beyond the limit: the lag goes towards the limited command, the rate limit caps the lagged change.
    s, out = td.step_scalar_thruster(0.0, 3e5, 0.5, 1.0, T=1.0, f_min=0.0, f_max=2e5, f_rate_max=1e5)
    lagged = 2e5 * (1.0 - math.exp(-1.0))  # 126 kN > 100 kN allowed in 1 s
    assert lagged > 1e5 and s == 1e5 and out == 0.5e5
    s, out = td.step_scalar_thruster(0.0, 3e5, 1.0, 1.0, T=1.0, f_min=0.0, f_max=2e5, f_rate_max=2e5)
    assert s == pytest.approx(lagged) and out == s
    assert td.step_scalar_thruster(0.0, -5.0, 1.0, 0.1, T=0.0, f_min=0.0, f_max=2e5, f_rate_max=1e12)[1] == 0.0


def test_pass_through_is_bit_identical():
    rng = random.Random(7)
    values = [rng.uniform(-1e6, 1e6) for _ in range(200)] + [-0.0, 0.0, 5e-324, -1e-310, 0.1 + 0.2, 1e8]
    s_vec, s_sc, alpha = (0.0, 0.0), 0.0, 0.0
    for k in range(0, len(values) - 1):
        fx, fy = values[k], values[k + 1]
        s_vec, out = td.step_vector_thruster(s_vec, (fx, fy), 1.0, 0.1, T=0.0, f_max=1e9, f_rate_max=1e12)
        assert (bits(out[0]), bits(out[1])) == (bits(fx), bits(fy))
        s_sc, f = td.step_scalar_thruster(s_sc, fx, 1.0, 0.1, T=0.0, f_min=-1e9, f_max=1e9, f_rate_max=1e12)
        assert bits(f) == bits(fx)
        alpha = td.step_azimuth_angle(alpha, fy * 1e-5, 1.0, 0.1, alpha_rate_max=1e12)
        assert bits(alpha) == bits(fy * 1e-5)
    (sx, sy), out = td.initial_vector((0.1 + 0.2, -0.0), 1.0, f_max=1e9)
    assert tuple(map(bits, out)) == (bits(0.1 + 0.2), bits(-0.0))


def test_azimuth_angle_rate_limit_and_failed_azimuth_holds():
    a = 0.0
    for k in range(1, 6):
        a = td.step_azimuth_angle(a, 1.0, 1.0, 0.1, alpha_rate_max=0.2)
        assert a == pytest.approx(0.02 * k)
    held = td.step_azimuth_angle(a, -2.0, 0.0, 0.1, alpha_rate_max=1e12)
    assert held == a
    assert td.step_azimuth_angle(a, -2.0, 0.01, 0.1, alpha_rate_max=1e12) == -2.0


def test_initial_state_is_the_steady_state_of_the_initial_command():
    s, out = td.initial_vector((400.0, 400.0), 0.5, f_max=500.0)
    assert math.hypot(*s) == pytest.approx(500.0) and out == (0.5 * s[0], 0.5 * s[1])
    assert td.initial_force(-3.0, 1.0, f_min=0.0, f_max=2e5) == (0.0, 0.0)
    assert td.initial_force(3e5, 0.0, f_min=0.0, f_max=2e5) == (2e5, 0.0)


# --- wind ---------------------------------------------------------------------------------------------------------

def boat(**kw) -> WindModel:
    return WindModel(**{"wind_speed": 10.0, "rho_air": RHO, "A_Fw": 2.0, "A_Lw": 10.0, "L_oa": 5.0,
                        "c_x": 0.7, "c_y": 0.8, "c_n": 0.1, **kw})


Q10 = 0.5 * RHO * 10.0 ** 2  # 61.3 Pa


def test_head_wind_pushes_the_craft_astern():
    # Heading north, wind FROM the north = blowing towards the south: wind_direction = pi.
    X, Y, N = boat(wind_direction=math.pi).loads(0.0, 0.0, 0.0)
    assert X == pytest.approx(-Q10 * 0.7 * 2.0) == pytest.approx(-85.82)
    assert Y == pytest.approx(0.0, abs=1e-9) and N == pytest.approx(0.0, abs=1e-9)
    _, _, V_rw, gamma = relative_wind(10.0, math.pi, 0.0, 0.0, 0.0)
    assert V_rw == pytest.approx(10.0) and math.cos(gamma) == pytest.approx(1.0)  # gamma_rw = 0 (mod 2 pi)


def test_following_wind_pushes_the_craft_ahead():
    X, Y, N = boat(wind_direction=0.0).loads(0.0, 0.0, 0.0)
    assert X == pytest.approx(+85.82) and abs(Y) < 1e-9 and abs(N) < 1e-9


def test_beam_wind_from_starboard_pushes_the_craft_to_port():
    # Heading north, wind from the east (starboard) blows towards the west: wind_direction = -pi/2.
    X, Y, N = boat(wind_direction=-math.pi / 2).loads(0.0, 0.0, 0.0)
    assert Y == pytest.approx(-Q10 * 0.8 * 10.0) == pytest.approx(-490.4)
    assert abs(X) < 1e-9 and abs(N) < 1e-9
    assert relative_wind(10.0, -math.pi / 2, 0.0, 0.0, 0.0)[3] == pytest.approx(-math.pi / 2)
    # From port: to starboard.
    assert boat(wind_direction=math.pi / 2).loads(0.0, 0.0, 0.0)[1] == pytest.approx(+490.4)


def test_wind_on_the_starboard_bow_turns_the_bow_to_port():
    # From 45 deg on the starboard bow (from the north-east, towards the south-west: -3 pi / 4): gamma_rw = -pi/4.
    X, Y, N = boat(wind_direction=-3 * math.pi / 4).loads(0.0, 0.0, 0.0)
    c = math.sqrt(0.5)
    assert X == pytest.approx(-Q10 * 0.7 * c * 2.0)
    assert Y == pytest.approx(-Q10 * 0.8 * c * 10.0)
    assert N == pytest.approx(-Q10 * 0.1 * 10.0 * 5.0) == pytest.approx(-306.5)


def test_wind_is_relative_to_the_heading():
    # Rotating heading and wind together changes nothing in the body frame.
    for psi in (0.3, -2.0, 7.5):
        a = boat(wind_direction=1.1).loads(0.0, 0.4, -0.2)
        b = boat(wind_direction=1.1 + psi).loads(psi, 0.4, -0.2)
        assert b == pytest.approx(a, abs=1e-9)
    # Heading east with a north wind (towards the south): the wind comes from port, pushes to starboard.
    assert boat(wind_direction=math.pi).loads(math.pi / 2, 0.0, 0.0)[1] == pytest.approx(+490.4)


def test_own_motion_in_still_air_is_a_head_wind():
    X, Y, N = boat(wind_speed=0.0).loads(1.3, 3.0, 0.0)
    assert X == pytest.approx(-0.5 * RHO * 9.0 * 0.7 * 2.0) and abs(Y) < 1e-12 and abs(N) < 1e-12
    # Moving into a 10 m/s head wind at 3 m/s: 13 m/s apparent.
    assert boat(wind_direction=math.pi).loads(0.0, 3.0, 0.0)[0] == pytest.approx(-0.5 * RHO * 169 * 0.7 * 2.0)


def test_default_wind_model_has_no_load():
    assert WindModel().loads(0.4, 2.0, -1.0) == (0.0, 0.0, 0.0)
    assert WindModel(wind_speed=20.0, wind_direction=1.0).loads(0.0, 0.0, 0.0) == (0.0, 0.0, 0.0)
    assert (WindModel().rho_air, WindModel().A_Fw, WindModel().A_Lw) == (1.226, 0.0, 0.0)
    assert boat(wind_speed=0.0).loads(0.7, 0.0, 0.0) == (0.0, 0.0, 0.0)


def test_wind_coefficients():
    m = boat()
    assert m.coefficients(0.0) == pytest.approx((-0.7, 0.0, 0.0))
    assert m.coefficients(math.pi / 2) == pytest.approx((0.0, 0.8, 0.0), abs=1e-15)
    assert m.coefficients(math.pi) == pytest.approx((0.7, 0.0, 0.0), abs=1e-15)
    assert m.coefficients(math.pi / 4)[2] == pytest.approx(0.1)


@pytest.mark.parametrize("bad", [dict(wind_speed=-1.0), dict(A_Lw=-2.0), dict(rho_air=math.nan),
                                 dict(c_n=math.inf)])
def test_bad_wind_parameters_are_refused(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        WindModel(**bad)


# --- current ------------------------------------------------------------------------------------------------------

def test_default_current_is_none_and_never_steps():
    c = CurrentProfile()
    assert c.at(0.0) == (0.0, 0.0) and c.at(1e6) == (0.0, 0.0)
    assert c.current_step_time == NEVER == 1e9


def test_current_step():
    c = CurrentProfile(current_speed_base=0.3, current_direction_base=2.0, current_step_time=50.0,
                       current_step_speed=0.6, current_step_direction=-1.0)
    assert c.at(0.0) == (0.3, 2.0) and c.at(49.999) == (0.3, 2.0)
    assert c.at(50.0) == (0.6, -1.0) and c.at(500.0) == (0.6, -1.0)


def test_current_sinusoidal_variation():
    c = CurrentProfile(current_speed_base=0.5, current_direction_base=1.0, current_variation_amplitude=0.2,
                       current_variation_period=100.0, current_direction_variation=0.1)
    assert c.at(0.0) == pytest.approx((0.5, 1.0))
    assert c.at(25.0) == pytest.approx((0.7, 1.1))
    assert c.at(75.0) == pytest.approx((0.3, 0.9))
    assert c.at(125.0) == pytest.approx((0.7, 1.1))
    # The speed never goes negative.
    weak = CurrentProfile(current_speed_base=0.1, current_variation_amplitude=0.3, current_variation_period=100.0)
    assert weak.at(75.0) == (0.0, 0.0)
    assert min(weak.at(t)[0] for t in range(0, 200)) == 0.0


@pytest.mark.parametrize("bad", [dict(current_speed_base=-0.1), dict(current_variation_period=0.0),
                                 dict(current_step_speed=-1.0), dict(current_direction_base=math.nan)])
def test_bad_current_parameters_are_refused(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        CurrentProfile(**bad)


# --- the component units ------------------------------------------------------------------------------------------

def test_component_units_agree_with_the_vessel_units():
    from fmus._fmu_component import DEFAULT_EXPERIMENT, UNITS
    from fmus._fmu_core import DEFAULT_EXPERIMENT as VESSEL_EXPERIMENT
    from fmus._fmu_core import UNITS as VESSEL_UNITS

    assert {k: UNITS[k] for k in VESSEL_UNITS} == dict(VESSEL_UNITS)
    assert UNITS["1"] == {} and UNITS["N/s"] == {"kg": 1, "m": 1, "s": -3}
    assert UNITS["kg/m3"] == {"kg": 1, "m": -3} and UNITS["m2"] == {"m": 2}
    assert DEFAULT_EXPERIMENT == VESSEL_EXPERIMENT
