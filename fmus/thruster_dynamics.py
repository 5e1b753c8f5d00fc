"""Thruster dynamics for Berth's thruster FMUs (``MilliAmpereThrusters``, ``NorthernClipperThrusters``): plain
functions, standard library only, bundled flat into those FMUs and imported from the package by the tests.

A thruster keeps an internal force ``s`` (N: a body-frame vector (s_x, s_y) for a milliAmpere thruster, a scalar
for a Northern Clipper thruster). One communication step of length h (s) does, in this order:

1. magnitude limit of the command: milliAmpere |(f_x, f_y)| <= f_max (the vector is scaled down to f_max when it
   is longer, unchanged otherwise); Northern Clipper f clipped to [f_min, f_max];
2. first-order lag towards that target, discretized exactly (zero-order hold on the target):
   ``s += (1 - exp(-h / T)) (target - s)``; with T = 0 the lag is an assignment, ``s = target``;
3. rate limit: the change of ``s`` in the step is at most ``f_rate_max * h`` (N/s times s; for a vector, the
   length of the change; a change within the limit is kept as is);
4. health: the delivered force is ``health * s`` with health clipped to [0, 1] (0 = failed, 1 = healthy). Health
   acts at once, unlagged and unlimited in rate, and ``s`` keeps following the command while a thruster is
   failed, so a thruster that recovers delivers ``s`` again at once.

A Northern Clipper azimuth angle (rad) follows its command at most ``alpha_rate_max * h`` per step (no lag, no
range limit: the hull FMU keeps the angles on their legal arcs and models its own azimuth rate), and is held
while the thruster's health is 0 (a failed azimuth delivers no force and keeps its angle).

Pass-through: with T = 0, rate limits that do not bind, health 1 and a magnitude limit that does not bind, every
step is assignments and a multiplication by 1.0, so the delivered values are bit-identical to the commands.

At initialization the thrusters start in steady state for the initial command: ``s`` = the limited command and
each angle = its command (``initial_force``, ``initial_vector``).
"""
from __future__ import annotations

import math

__all__ = ["clip", "health_factor", "limit_magnitude", "lag", "rate_limit", "rate_limit_vector",
           "step_scalar_thruster", "step_vector_thruster", "step_azimuth_angle", "initial_force",
           "initial_vector"]


def clip(x: float, lo: float, hi: float) -> float:
    """``x`` clipped to [lo, hi]; ``x`` itself (the same float) when inside."""
    if x < lo:
        return lo
    if x > hi:
        return hi
    return x


def health_factor(health: float) -> float:
    """Health clipped to [0, 1]."""
    return clip(health, 0.0, 1.0)


def limit_magnitude(fx: float, fy: float, f_max: float) -> tuple[float, float]:
    """(fx, fy) scaled to length ``f_max`` if longer, else unchanged (no arithmetic on the values)."""
    norm = math.hypot(fx, fy)
    if norm > f_max:
        scale = f_max / norm
        return fx * scale, fy * scale
    return fx, fy


def lag(s: float, target: float, h: float, T: float) -> float:
    """One exact step of the first-order lag T s' = target - s over ``h`` (s) with the target held; ``T`` = 0 gives
    ``target`` itself."""
    if T == 0.0:
        return target
    return s + (-math.expm1(-h / T)) * (target - s)


def rate_limit(prev: float, new: float, max_change: float) -> float:
    """``new``, or ``prev`` moved by ``max_change`` towards it when it is farther than that."""
    change = new - prev
    if change > max_change:
        return prev + max_change
    if change < -max_change:
        return prev - max_change
    return new


def rate_limit_vector(prev: tuple[float, float], new: tuple[float, float], max_change: float
                      ) -> tuple[float, float]:
    """``new``, or ``prev`` moved by length ``max_change`` towards it when it is farther than that."""
    dx, dy = new[0] - prev[0], new[1] - prev[1]
    length = math.hypot(dx, dy)
    if length > max_change:
        scale = max_change / length
        return prev[0] + dx * scale, prev[1] + dy * scale
    return new


def step_vector_thruster(s: tuple[float, float], cmd: tuple[float, float], health: float, h: float, *,
                         T: float, f_max: float, f_rate_max: float
                         ) -> tuple[tuple[float, float], tuple[float, float]]:
    """One step of a milliAmpere thruster: (new internal force s, delivered force), both (N, N) body frame."""
    target = limit_magnitude(cmd[0], cmd[1], f_max)
    lagged = (lag(s[0], target[0], h, T), lag(s[1], target[1], h, T))
    s_new = rate_limit_vector(s, lagged, f_rate_max * h)
    k = health_factor(health)
    return s_new, (k * s_new[0], k * s_new[1])


def step_scalar_thruster(s: float, cmd: float, health: float, h: float, *,
                         T: float, f_min: float, f_max: float, f_rate_max: float) -> tuple[float, float]:
    """One step of a Northern Clipper thruster: (new internal force s, delivered force), N."""
    s_new = rate_limit(s, lag(s, clip(cmd, f_min, f_max), h, T), f_rate_max * h)
    return s_new, health_factor(health) * s_new


def step_azimuth_angle(alpha: float, alpha_cmd: float, health: float, h: float, *, alpha_rate_max: float) -> float:
    """One step of an azimuth angle (rad): rate-limited towards the command, held while health <= 0."""
    if health_factor(health) == 0.0:
        return alpha
    return rate_limit(alpha, alpha_cmd, alpha_rate_max * h)


def initial_vector(cmd: tuple[float, float], health: float, *, f_max: float
                   ) -> tuple[tuple[float, float], tuple[float, float]]:
    """Steady state for a milliAmpere thruster command: (internal force, delivered force)."""
    s = limit_magnitude(cmd[0], cmd[1], f_max)
    k = health_factor(health)
    return s, (k * s[0], k * s[1])


def initial_force(cmd: float, health: float, *, f_min: float, f_max: float) -> tuple[float, float]:
    """Steady state for a Northern Clipper thruster command: (internal force, delivered force)."""
    s = clip(cmd, f_min, f_max)
    return s, health_factor(health) * s
