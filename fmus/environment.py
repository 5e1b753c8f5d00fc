"""Ocean current and wind loads for Berth's ``Environment`` FMU: plain functions, standard library only.

This module is bundled flat into the ``Environment`` FMU (see ``fmu_environment``) and imported from the package
by the tests; it imports nothing but ``math`` and ``dataclasses``, so the FMU is numpy-free.

Conventions (Fossen, *Handbook of Marine Craft Hydrodynamics and Motion Control*, 2nd ed., 2021): NED frame,
angles in radians, ``psi`` the heading (0 = north, pi/2 = east), body frame x forward, y starboard, yaw positive
clockwise seen from above. Both directions below are *towards* directions, the angle of the velocity vector in
NED (0 = moving north, pi/2 = moving east), as Fossen's beta_Vc (current) and beta_Vw (wind):

* ``current_direction`` = beta_Vc: the direction the current flows towards (as the vessel FMUs' input).
* ``wind_direction`` = beta_Vw: the direction the wind blows *towards*. The meteorological wind direction (where
  the wind comes FROM) is beta_Vw - pi: a north wind (from the north, blowing south) is ``wind_direction = pi``.
  This is what Fossen's equations imply: the wind velocity in the body frame is (u_w, v_w) = V_w (cos(beta_Vw -
  psi), sin(beta_Vw - psi)), and at rest the angle of attack gamma_w = psi - beta_Vw - pi is 0 for a head wind
  (coming from straight ahead), for which C_X = -c_x < 0 pushes the craft astern.

Ocean current (``CurrentProfile``), a deterministic function of time t (s)::

    (V0, beta0) = (current_speed_base, current_direction_base)      if t <  current_step_time
                  (current_step_speed, current_step_direction)      if t >= current_step_time
    s(t)        = sin(2 pi t / current_variation_period)
    V_c(t)      = max(0, V0 + current_variation_amplitude * s(t))
    beta_c(t)   = beta0 + current_direction_variation * s(t)          (not wrapped)

Fossen's slowly varying current is a first-order Gauss-Markov process; here a sinusoid of the same period in speed
and direction replaces it, so a run is reproducible without a seed. The step switches both speed and direction,
so set both ``current_step_*`` values.

Wind loads (``WindModel``), Fossen (2021) section 10.1 (wind forces and moments on a moving craft, with the
simple wind coefficients of the Helmholtz-Kirchhoff plate approximation for a craft with fore-aft symmetry)::

    u_w = V_w cos(beta_Vw - psi),   v_w = V_w sin(beta_Vw - psi)     wind velocity, body frame
    u_rw = u - u_w,                 v_rw = v - v_w                   relative (apparent) wind velocity
    V_rw = sqrt(u_rw^2 + v_rw^2),   gamma_rw = -atan2(v_rw, u_rw)    relative wind speed, angle of attack
    C_X = -c_x cos(gamma_rw),   C_Y = c_y sin(gamma_rw),   C_N = c_n sin(2 gamma_rw)
    q = 1/2 rho_a V_rw^2
    X_wind = q C_X A_Fw,   Y_wind = q C_Y A_Lw,   N_wind = q C_N A_Lw L_oa

(u, v) is the vessel's velocity over ground, so the apparent wind includes the craft's own motion. gamma_rw = 0
is a wind from straight ahead, gamma_rw = -pi/2 a wind from starboard (it pushes the craft to port, Y < 0),
gamma_rw = +pi/2 from port. Fossen gives c_x in 0.50-0.90, c_y in 0.70-0.95, c_n in 0.05-0.20. The section's
equation numbers are not quoted here: they were not checked against the printed book.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

__all__ = ["CurrentProfile", "WindModel", "relative_wind"]

NEVER = 1e9
"""Default ``current_step_time`` (s): a step that never happens in a run."""


def _finite(owner: str, **values: float) -> None:
    for name, value in values.items():
        if not math.isfinite(value):
            raise ValueError(f"{owner}: {name} = {value!r} is not finite")


def _non_negative(owner: str, **values: float) -> None:
    for name, value in values.items():
        if not value >= 0.0:
            raise ValueError(f"{owner}: {name} = {value!r} must be >= 0")


@dataclass(frozen=True)
class CurrentProfile:
    """Ocean current speed (m/s) and towards-direction (rad, NED) as a function of time; formulas in the module
    docstring. Raises ValueError for a non-finite value, a negative speed or amplitude, or a period <= 0."""

    current_speed_base: float = 0.0
    current_direction_base: float = 0.0
    current_step_time: float = NEVER
    current_step_speed: float = 0.0
    current_step_direction: float = 0.0
    current_variation_amplitude: float = 0.0
    current_variation_period: float = 600.0
    current_direction_variation: float = 0.0

    def __post_init__(self):
        _finite("current", **{f.name: getattr(self, f.name) for f in fields(self)})
        _non_negative("current", current_speed_base=self.current_speed_base,
                      current_step_speed=self.current_step_speed,
                      current_variation_amplitude=self.current_variation_amplitude)
        if not self.current_variation_period > 0.0:
            raise ValueError(f"current: current_variation_period = {self.current_variation_period!r} must be > 0 s")

    def at(self, t: float) -> tuple[float, float]:
        """(current speed V_c in m/s, towards-direction beta_c in rad) at time ``t`` (s)."""
        if t >= self.current_step_time:
            speed, direction = self.current_step_speed, self.current_step_direction
        else:
            speed, direction = self.current_speed_base, self.current_direction_base
        if self.current_variation_amplitude == 0.0 and self.current_direction_variation == 0.0:
            return speed, direction  # the parameters exactly, no arithmetic
        s = math.sin(2.0 * math.pi * t / self.current_variation_period)
        return max(0.0, speed + self.current_variation_amplitude * s), direction + self.current_direction_variation * s


def relative_wind(wind_speed: float, wind_direction: float, psi: float, u: float, v: float
                  ) -> tuple[float, float, float, float]:
    """(u_rw, v_rw, V_rw, gamma_rw): the relative wind velocity (m/s, body frame), its speed (m/s) and angle of
    attack (rad) for a wind of ``wind_speed`` (m/s) blowing towards ``wind_direction`` (rad, NED) and a craft at
    heading ``psi`` (rad) moving at ``(u, v)`` (m/s, body frame, over ground)."""
    u_w = wind_speed * math.cos(wind_direction - psi)
    v_w = wind_speed * math.sin(wind_direction - psi)
    u_rw, v_rw = u - u_w, v - v_w
    return u_rw, v_rw, math.hypot(u_rw, v_rw), -math.atan2(v_rw, u_rw)


@dataclass(frozen=True)
class WindModel:
    """Wind loads on a craft (Fossen 2021, section 10.1); formulas in the module docstring.

    The default areas are 0, so the default model exerts no load whatever the wind or the craft's motion: give
    the craft's projected areas and length to enable it. Raises ValueError for a non-finite value or a negative
    speed, density, area or length.
    """

    wind_speed: float = 0.0
    """V_w (m/s), over ground."""
    wind_direction: float = 0.0
    """beta_Vw (rad, NED): the direction the wind blows TOWARDS (meteorological 'from' direction + pi)."""
    rho_air: float = 1.226
    """rho_a (kg/m3)."""
    A_Fw: float = 0.0
    """Frontal projected area above the water line (m2)."""
    A_Lw: float = 0.0
    """Lateral projected area above the water line (m2)."""
    L_oa: float = 0.0
    """Length overall (m)."""
    c_x: float = 0.7
    c_y: float = 0.8
    c_n: float = 0.1

    def __post_init__(self):
        _finite("wind", **{f.name: getattr(self, f.name) for f in fields(self)})
        _non_negative("wind", wind_speed=self.wind_speed, rho_air=self.rho_air, A_Fw=self.A_Fw, A_Lw=self.A_Lw,
                      L_oa=self.L_oa)

    def coefficients(self, gamma_rw: float) -> tuple[float, float, float]:
        """(C_X, C_Y, C_N) at the relative wind angle of attack ``gamma_rw`` (rad)."""
        return (-self.c_x * math.cos(gamma_rw), self.c_y * math.sin(gamma_rw), self.c_n * math.sin(2.0 * gamma_rw))

    def loads(self, psi: float, u: float, v: float) -> tuple[float, float, float]:
        """(X_wind, Y_wind, N_wind) in N, N, N.m (body frame) on a craft at heading ``psi`` (rad) moving at
        ``(u, v)`` (m/s, body frame, over ground)."""
        _, _, V_rw, gamma_rw = relative_wind(self.wind_speed, self.wind_direction, psi, u, v)
        q = 0.5 * self.rho_air * V_rw * V_rw
        C_X, C_Y, C_N = self.coefficients(gamma_rw)
        return q * C_X * self.A_Fw, q * C_Y * self.A_Lw, q * C_N * self.A_Lw * self.L_oa
