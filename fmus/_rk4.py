"""Helpers shared by the plant integrators (``milliampere``, ``northern_clipper``): substep split, input checks,
the external force.

Standard library only; bundled flat into the FMUs next to the dynamics modules.
"""
from __future__ import annotations

import math
from typing import Sequence

__all__ = ["substeps", "finite_floats", "check_current", "external_tau", "add_external"]


def substeps(t_span: float, h_int: float) -> tuple[int, float]:
    """Number of RK4 substeps of ``h_int`` (s) over ``t_span`` (s) and the length of the last, shortened one.

    The substeps sum to exactly ``t_span``, so a plant's state is exact at every communication point whatever
    the communication step. ``t_span == 0`` gives no substep.
    """
    if not (math.isfinite(h_int) and h_int > 0.0):
        raise ValueError(f"h_int must be a finite step > 0 s, got {h_int!r}")
    if not (math.isfinite(t_span) and t_span >= 0.0):
        raise ValueError(f"t_span must be a finite duration >= 0 s, got {t_span!r}")
    if t_span == 0.0:
        return 0, 0.0
    # The tolerance absorbs round-off in the ratio (0.1 / 0.01 = 10.000000000000002 is 10 substeps, not 11).
    n = max(1, math.ceil(t_span / h_int - 1e-9))
    return n, t_span - (n - 1) * h_int


def finite_floats(values: Sequence[float], size: int, what: str) -> list[float]:
    """``values`` as a list of ``size`` Python floats; ValueError naming ``what`` if the size or a value is wrong."""
    # ndarray.tolist() is much faster than iterating over numpy scalars.
    out = [float(c) for c in (values.tolist() if hasattr(values, "tolist") else values)]
    if len(out) != size:
        raise ValueError(f"{what} must have {size} components, got {len(out)}")
    if not all(map(math.isfinite, out)):
        i = next(i for i, c in enumerate(out) if not math.isfinite(c))
        raise ValueError(f"{what}[{i}] = {out[i]!r} is not finite")
    return out


def check_current(speed: float, direction: float) -> tuple[float, float]:
    """A constant ocean current (speed m/s >= 0, direction rad it flows towards) as floats; ValueError if bad."""
    speed, direction = float(speed), float(direction)
    if not (math.isfinite(speed) and speed >= 0.0):
        raise ValueError(f"current_speed must be a finite speed >= 0 m/s, got {speed!r}")
    if not math.isfinite(direction):
        raise ValueError(f"current_direction must be a finite angle in rad, got {direction!r}")
    return speed, direction


def external_tau(tau_ext: Sequence[float] | None) -> tuple[float, float, float] | None:
    """An external body-frame force ``[X_ext, Y_ext, N_ext]`` (N, N, N m) as three finite floats, or None if it is
    None or all zero (then the thrust is used as it is); ValueError if the size or a value is wrong."""
    if tau_ext is None:
        return None
    X, Y, N = finite_floats(tau_ext, 3, "tau_ext")
    return (X, Y, N) if (X != 0.0 or Y != 0.0 or N != 0.0) else None


def add_external(tau: Sequence[float], ext: tuple[float, float, float] | None) -> tuple[float, float, float]:
    """``tau + ext``, each component added only where ``ext`` is non-zero: adding 0.0 is not bitwise neutral
    (-0.0 + 0.0 = +0.0), and a zero external force must leave the trajectory bit-identical. The native FMUs
    (``berth_add_external`` in fmus/native/src/berth_core.c) add the same way."""
    X, Y, N = tau
    if ext is None:
        return X, Y, N
    Xe, Ye, Ne = ext
    return (X + Xe if Xe != 0.0 else X, Y + Ye if Ye != 0.0 else Y, N + Ne if Ne != 0.0 else N)
