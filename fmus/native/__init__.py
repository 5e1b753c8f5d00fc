"""Berth's vessel plants as compiled C co-simulation FMUs (FMI 1.0, 2.0, 3.0), built by ``fmus.native.build``.

Same model names, variable names, causalities, start values, units and parameters as the pythonfmu FMUs of
``fmus``, with the dynamics in C (``src/``), trajectories equal to the Python models', and no Python needed at
run time.
"""
from __future__ import annotations

__all__ = ["FMU_NAMES", "NativeBuildError", "build_native_fmu", "build_native_fmus"]


def __getattr__(name: str):
    # Lazy, so ``python -m fmus.native.build`` does not import its own module twice.
    if name in __all__:
        from . import build

        return getattr(build, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
