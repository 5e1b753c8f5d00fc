"""Vessel parameters, read from the TOML files in ``fmus/data``.

One source of truth for the plant FMUs, the planner's OCP and the DP controller. This module imports only the
standard library and numpy, because it is also bundled flat into the FMUs (pythonfmu puts ``resources/`` on
``sys.path`` and imports modules top-level; see FACTS.md).

Notation follows Fossen (2011): eta = [x, y, psi] (NED), nu = [u, v, r], tau = [X, Y, N].
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = [
    "DATA_DIR",
    "VESSELS",
    "MilliAmpereParams",
    "NorthernClipperParams",
    "load_vessel",
    "vessel_file",
]

DATA_DIR = Path(__file__).resolve().parent / "data"
VESSELS = ("milliampere", "northern_clipper")


@dataclass(frozen=True)
class MilliAmpereParams:
    """milliAmpere (thesis 3.2.1-3.2.10, Table A.0.1 with the FACTS.md corrections)."""

    name: str
    hull: np.ndarray = field(repr=False)
    """Hull vertices in the body frame, shape (n, 2), metres."""
    m11: float
    m22: float
    m23: float
    m32: float
    m33: float
    damping: dict = field(repr=False)
    """Hydrodynamic coefficients by name (X_u, X_uu for X_|u|u, ...), SI units."""
    S: np.ndarray = field(repr=False)
    """Planning-model inertia scaling (eq. 3.2.5), shape (3,)."""
    thruster_x: np.ndarray = field(repr=False)
    """Thruster longitudinal positions L_x,j (m), shape (2,)."""
    f_max: float
    """Force magnitude limit per thruster (N)."""
    commands: tuple[str, ...]
    """Names of the plant's command inputs, in order."""
    control: dict = field(repr=False)
    """DP controller defaults: omega (rad/s), zeta, integral_ratio."""

    @property
    def M(self) -> np.ndarray:
        """Simulation-model inertia matrix (eq. 3.2.1)."""
        return np.array([[self.m11, 0.0, 0.0], [0.0, self.m22, self.m23], [0.0, self.m32, self.m33]])

    @property
    def M_planning(self) -> np.ndarray:
        """Planning-model inertia S M_p (eq. 3.2.4-3.2.6)."""
        return np.diag(self.S * np.array([self.m11, self.m22, self.m33]))

    @property
    def B(self) -> np.ndarray:
        """Thrust configuration (eq. 3.2.10): tau = B @ [fx1, fy1, fx2, fy2]."""
        x1, x2 = self.thruster_x
        return np.array([[1.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 1.0], [0.0, x1, 0.0, x2]])


@dataclass(frozen=True)
class NorthernClipperParams:
    """Northern Clipper (thesis 3.2.11-3.2.17, Table A.0.2, two-sided scaling per FACTS.md)."""

    name: str
    hull: np.ndarray = field(repr=False)
    """Hull vertices in the body frame, shape (n, 2), metres."""
    m: float
    """Mass (kg)."""
    L: float
    """Length between perpendiculars (m)."""
    g: float
    """Gravitational acceleration (m/s^2)."""
    M_bis: np.ndarray = field(repr=False)
    D_bis: np.ndarray = field(repr=False)
    lx: np.ndarray = field(repr=False)
    """Thruster x positions (m), shape (3,)."""
    ly: np.ndarray = field(repr=False)
    """Thruster y positions (m), shape (3,)."""
    f_min: np.ndarray = field(repr=False)
    """Force lower limits (N), shape (3,)."""
    f_max: np.ndarray = field(repr=False)
    """Force upper limits (N), shape (3,)."""
    alpha_min: np.ndarray = field(repr=False)
    """Azimuth angle lower limits (rad), shape (2,)."""
    alpha_max: np.ndarray = field(repr=False)
    """Azimuth angle upper limits (rad), shape (2,)."""
    alpha_rate_max: float
    """Azimuth rate limit (rad/s)."""
    commands: tuple[str, ...]
    """Names of the plant's command inputs, in order."""
    control: dict = field(repr=False)
    """DP controller defaults: omega (rad/s), zeta, integral_ratio."""

    @property
    def Nmat(self) -> np.ndarray:
        return np.diag([1.0, 1.0, self.L])

    @property
    def M(self) -> np.ndarray:
        """Inertia M = m N M_bis N (kg, kg m, kg m^2)."""
        n = self.Nmat
        return self.m * n @ self.M_bis @ n

    @property
    def D(self) -> np.ndarray:
        """Linear damping D = m sqrt(g/L) N D_bis N."""
        n = self.Nmat
        return self.m * math.sqrt(self.g / self.L) * n @ self.D_bis @ n

    def T(self, alpha1: float, alpha2: float) -> np.ndarray:
        """Thrust configuration T(alpha) (eq. 3.2.16): tau = T @ [f1, f2, f3]."""
        lx, ly = self.lx, self.ly
        c1, s1, c2, s2 = math.cos(alpha1), math.sin(alpha1), math.cos(alpha2), math.sin(alpha2)
        return np.array(
            [
                [c1, c2, 0.0],
                [s1, s2, 1.0],
                [lx[0] * s1 - ly[0] * c1, lx[1] * s2 - ly[1] * c2, lx[2]],
            ]
        )


def vessel_file(name: str) -> Path:
    """The parameter file of vessel ``name``; raises ValueError naming the known vessels."""
    if name not in VESSELS:
        raise ValueError(f"unknown vessel model {name!r}; known models: {', '.join(VESSELS)}")
    return DATA_DIR / f"{name}.toml"


def load_vessel(name: str, path: Path | None = None):
    """Load the parameters of vessel ``name`` (from ``path`` if given, else ``fmus/data/<name>.toml``)."""
    path = Path(path) if path is not None else vessel_file(name)
    with open(path, "rb") as fh:
        d = tomllib.load(fh)
    hull = np.asarray(d["hull"]["vertices"], dtype=float)
    if d["name"] == "milliampere":
        mass, th = d["mass"], d["thrusters"]
        return MilliAmpereParams(
            name=d["name"],
            hull=hull,
            m11=mass["m11"], m22=mass["m22"], m23=mass["m23"], m32=mass["m32"], m33=mass["m33"],
            damping=dict(d["damping"]),
            S=np.asarray(d["planning"]["S"], dtype=float),
            thruster_x=np.asarray(th["x"], dtype=float),
            f_max=float(th["f_max"]),
            commands=tuple(th["commands"]),
            control=dict(d["control"]),
        )
    if d["name"] == "northern_clipper":
        rb, th = d["rigid"], d["thrusters"]
        return NorthernClipperParams(
            name=d["name"],
            hull=hull,
            m=float(rb["m"]), L=float(rb["L"]), g=float(rb["g"]),
            M_bis=np.asarray(rb["M_bis"], dtype=float),
            D_bis=np.asarray(rb["D_bis"], dtype=float),
            lx=np.asarray(th["lx"], dtype=float),
            ly=np.asarray(th["ly"], dtype=float),
            f_min=np.asarray(th["f_min"], dtype=float),
            f_max=np.asarray(th["f_max"], dtype=float),
            alpha_min=np.radians(np.asarray(th["alpha_min_deg"], dtype=float)),
            alpha_max=np.radians(np.asarray(th["alpha_max_deg"], dtype=float)),
            alpha_rate_max=float(th["alpha_rate_max"]),
            commands=tuple(th["commands"]),
            control=dict(d["control"]),
        )
    raise ValueError(f"{path}: unknown vessel name {d['name']!r}; known models: {', '.join(VESSELS)}")
