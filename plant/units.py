"""Units of plant ports: every value Berth exchanges with a plant is SI inside Berth.

A port's FMU value ``v`` and its SI value relate as ``SI = factor * v + offset``, the FMI 2.0/3.0 ``BaseUnit``
convention. The factor and offset come, in this order of precedence, from:

1. the scenario: ``[vessel.ports] role = { variable = "...", factor = ..., offset = ... }`` (as OSP's linear
   transformations; the declared unit is then not checked);
2. the FMU's own ``UnitDefinitions`` (FMI 2.0/3.0): the variable's ``unit`` (or its ``declaredType``'s) names a
   ``<Unit>`` whose ``<BaseUnit>`` gives the SI exponents, factor and offset;
3. the unit name alone, through ``KNOWN_UNITS`` (FMI 1.0 declares units by name only; an FMI 2.0/3.0 unit
   without a ``BaseUnit`` is read the same way);
4. no unit at all: SI is assumed (and said so in the resolved mapping).

A role has a physical dimension (``DIMENSIONS``); a declared unit of another dimension is an error naming both,
e.g. a heading in metres. Angles are accepted with the ``rad`` exponent 1 or as dimensionless (SI treats the
radian as 1); angular rates likewise.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["DIMENSIONS", "KNOWN_UNITS", "Conversion", "UnitError", "conversion_for", "describe_exponents"]

_BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

DIMENSIONS: dict[str, tuple[dict[str, int], ...]] = {
    "length": ({"m": 1},),
    "angle": ({"rad": 1}, {}),
    "velocity": ({"m": 1, "s": -1},),
    "angular_velocity": ({"rad": 1, "s": -1}, {"s": -1}),
    "force": ({"kg": 1, "m": 1, "s": -2},),
    "moment": ({"kg": 1, "m": 2, "s": -2}, {"kg": 1, "m": 2, "s": -2, "rad": -1}),
    "time": ({"s": 1},),
}
"""Physical dimension -> the SI base-unit exponents a unit of it may have."""

_KNOT = 1852.0 / 3600.0
_DEG = math.pi / 180.0

KNOWN_UNITS: dict[str, tuple[str, float, float]] = {
    "N": ("force", 1.0, 0.0), "kN": ("force", 1e3, 0.0), "MN": ("force", 1e6, 0.0),
    "N.m": ("moment", 1.0, 0.0), "N*m": ("moment", 1.0, 0.0), "Nm": ("moment", 1.0, 0.0),
    "N m": ("moment", 1.0, 0.0), "N.m/rad": ("moment", 1.0, 0.0),
    "kN.m": ("moment", 1e3, 0.0), "kN*m": ("moment", 1e3, 0.0), "kNm": ("moment", 1e3, 0.0),
    "kN m": ("moment", 1e3, 0.0), "MN.m": ("moment", 1e6, 0.0),
    "m": ("length", 1.0, 0.0), "km": ("length", 1e3, 0.0), "cm": ("length", 1e-2, 0.0),
    "mm": ("length", 1e-3, 0.0), "nmi": ("length", 1852.0, 0.0),
    "rad": ("angle", 1.0, 0.0), "deg": ("angle", _DEG, 0.0), "degree": ("angle", _DEG, 0.0),
    "m/s": ("velocity", 1.0, 0.0), "m.s-1": ("velocity", 1.0, 0.0), "km/h": ("velocity", 1e3 / 3600.0, 0.0),
    "knot": ("velocity", _KNOT, 0.0), "knots": ("velocity", _KNOT, 0.0), "kn": ("velocity", _KNOT, 0.0),
    "kt": ("velocity", _KNOT, 0.0), "kts": ("velocity", _KNOT, 0.0),
    "rad/s": ("angular_velocity", 1.0, 0.0), "rad.s-1": ("angular_velocity", 1.0, 0.0),
    "deg/s": ("angular_velocity", _DEG, 0.0), "deg/min": ("angular_velocity", _DEG / 60.0, 0.0),
    "rpm": ("angular_velocity", 2.0 * math.pi / 60.0, 0.0),
    "s": ("time", 1.0, 0.0), "ms": ("time", 1e-3, 0.0), "min": ("time", 60.0, 0.0), "h": ("time", 3600.0, 0.0),
}
"""Unit names Berth reads without a BaseUnit: name -> (dimension, factor, offset), SI = factor * v + offset.
Names are matched exactly (FMI unit names are case-sensitive: "m" is metre, "M" is not a unit here)."""


class UnitError(ValueError):
    """A declared unit cannot be the role's dimension, or cannot be read."""


@dataclass(frozen=True)
class Conversion:
    """How one port's FMU values convert to SI: ``si = factor * fmu + offset``."""

    factor: float = 1.0
    offset: float = 0.0
    unit: str = ""
    """The FMU's unit name ('' if none was declared)."""
    source: str = "none"
    """Where factor and offset came from: scenario | base_unit | unit_name | none (SI assumed)."""

    @property
    def identity(self) -> bool:
        return self.factor == 1.0 and self.offset == 0.0

    def to_si(self, value: float) -> float:
        return self.factor * value + self.offset

    def from_si(self, value: float) -> float:
        return (value - self.offset) / self.factor

    def describe(self) -> str:
        unit = self.unit or "no unit"
        if self.source == "scenario":
            return f"{unit}; scenario factor {self.factor:g}, offset {self.offset:g}"
        if self.source == "none":
            return "no unit declared, SI assumed"
        return unit if self.identity else f"{unit} (SI = {self.factor:.10g} * value{self._offset_text()})"

    def _offset_text(self) -> str:
        return "" if self.offset == 0.0 else f" + {self.offset:g}"


def _a(dimension: str) -> str:
    words = dimension.replace("_", " ")
    return ("an " if words[0] in "aeiou" else "a ") + words


def describe_exponents(exps: dict[str, int]) -> str:
    parts = [f"{k}^{v}" if v != 1 else k for k, v in exps.items() if v]
    return "·".join(parts) or "dimensionless"


def _exponents(base_unit) -> dict[str, int]:
    return {k: int(getattr(base_unit, k, 0) or 0) for k in _BASE if int(getattr(base_unit, k, 0) or 0)}


def _fits(exps: dict[str, int], dimension: str) -> bool:
    return any(exps == allowed for allowed in DIMENSIONS[dimension])


def conversion_for(variable, unit_definitions, dimension: str, *, factor: float | None = None,
                   offset: float | None = None) -> Conversion:
    """The SI conversion of ``variable`` (an fmpy ModelVariable) for a role of ``dimension``.

    ``unit_definitions`` is the model description's ``unitDefinitions``; ``factor``/``offset`` from the
    scenario override the declared unit. Raises UnitError naming the variable, its unit and the dimension.
    """
    if dimension not in DIMENSIONS:
        raise ValueError(f"unknown dimension {dimension!r}")  # pragma: no cover - a programming error
    unit = variable.unit or (variable.declaredType.unit if variable.declaredType is not None else None) or ""
    if factor is not None or offset is not None:
        f = 1.0 if factor is None else float(factor)
        if f == 0.0:
            raise UnitError(f"variable {variable.name!r}: factor must not be 0")
        return Conversion(f, 0.0 if offset is None else float(offset), unit, "scenario")
    if not unit:
        return Conversion(1.0, 0.0, "", "none")
    definition = next((u for u in unit_definitions if u.name == unit), None)
    if definition is not None and definition.baseUnit is not None:
        exps = _exponents(definition.baseUnit)
        if not _fits(exps, dimension):
            raise UnitError(
                f"variable {variable.name!r} has unit {unit!r} ({describe_exponents(exps)}), which cannot be "
                f"{_a(dimension)} ({' or '.join(describe_exponents(e) for e in DIMENSIONS[dimension])})")
        f = float(definition.baseUnit.factor)
        if f == 0.0 or not math.isfinite(f):
            raise UnitError(f"variable {variable.name!r}: unit {unit!r} has BaseUnit factor {f!r}")
        return Conversion(f, float(definition.baseUnit.offset), unit, "base_unit")
    known = KNOWN_UNITS.get(unit)
    if known is None:
        raise UnitError(
            f"variable {variable.name!r} has unit {unit!r}, which has no BaseUnit in the FMU and is not one Berth "
            f"knows ({', '.join(sorted(KNOWN_UNITS))}); give the conversion to SI in the scenario: "
            f"{{ variable = {variable.name!r}, factor = ..., offset = ... }} (SI = factor * value + offset)")
    dim, f, o = known
    if dim != dimension:
        raise UnitError(f"variable {variable.name!r} has unit {unit!r} ({_a(dim)}), which cannot be "
                        f"{_a(dimension)}")
    return Conversion(f, o, unit, "unit_name")
