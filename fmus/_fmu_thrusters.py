"""Berth's thruster FMUs, FMI-version neutral: each vessel's thruster variable table and its step; the dynamics are
in ``thruster_dynamics`` (order of the operations, pass-through, initialization), the pythonfmu slave in
``_fmu_component``. ``fmu_milliampere_thrusters.py`` and ``fmu_northern_clipper_thrusters.py`` put one of these
mixins in front of ``ComponentSlave``.

The default force limits are the vessel's, read with ``params`` from the vessel TOML this FMU ships in its own
``resources/data`` (as ``_fmu_core.VesselCore`` does; flat modules are shared by every pythonfmu FMU in a process).
"""
from __future__ import annotations

from pathlib import Path

try:
    from . import params as _params
    from . import thruster_dynamics as _td
    from ._fmu_component import Var
except ImportError:  # flat inside the FMU
    import params as _params
    import thruster_dynamics as _td
    from _fmu_component import Var

__all__ = ["MilliAmpereThrusterBank", "NorthernClipperThrusterBank", "UNLIMITED_RATE"]

UNLIMITED_RATE = 1e12
"""Default rate limits (N/s, rad/s): large enough never to bind."""


def _health(j: int) -> Var:
    return Var(f"health{j}", "input", "1", 1.0,
               f"Health of thruster {j} (1 = healthy, 0 = failed; clipped to [0, 1]): delivered force = health * force")


_COMMON_PARAMETERS = (
    Var("T_thrust", "parameter", "s", 0.0,
        "Time constant of the first-order thrust lag (s, >= 0; 0 = no lag, the target is assigned)"),
    Var("f_rate_max", "parameter", "N/s", UNLIMITED_RATE,
        "Limit on the rate of change of each thruster's force (N/s, > 0; default 1e12: unlimited)"),
)


class _ThrusterBank:
    """Shared parts of the thruster mixins."""

    VESSEL: str

    def _vessel_params(self):
        path = None
        if self.resources:
            candidate = Path(self.resources) / "data" / f"{self.VESSEL}.toml"
            if candidate.is_file():
                path = candidate
        return _params.load_vessel(self.VESSEL, path)

    def _check(self, non_negative=(), positive=()) -> None:
        for name in non_negative:
            if not self._v[name] >= 0.0:
                raise ValueError(f"parameter {name} = {self._v[name]!r} must be >= 0")
        for name in positive:
            if not self._v[name] > 0.0:
                raise ValueError(f"parameter {name} = {self._v[name]!r} must be > 0")


class MilliAmpereThrusterBank(_ThrusterBank):
    """milliAmpere's two azimuth thrusters as body-frame force vectors (fx, fy), |(fx, fy)| <= f_max."""

    VESSEL = "milliampere"
    DESCRIPTION = "milliAmpere thruster dynamics (magnitude limit, first-order lag, rate limit, health), Berth"
    OUTPUT_DEPENDENCIES = {
        "fx1": ("fx1_cmd", "fy1_cmd", "health1"), "fy1": ("fx1_cmd", "fy1_cmd", "health1"),
        "fx2": ("fx2_cmd", "fy2_cmd", "health2"), "fy2": ("fx2_cmd", "fy2_cmd", "health2"),
    }
    INITIAL_DEPENDENCIES = {name: deps + ("f_max",) for name, deps in OUTPUT_DEPENDENCIES.items()}

    def _variables(self):
        f_max = float(self._vessel_params().f_max)
        return (
            Var("fx1_cmd", "input", "N", 0.0, "Commanded force of thruster 1 (forward), body x (N)"),
            Var("fy1_cmd", "input", "N", 0.0, "Commanded force of thruster 1 (forward), body y (N)"),
            Var("fx2_cmd", "input", "N", 0.0, "Commanded force of thruster 2 (aft), body x (N)"),
            Var("fy2_cmd", "input", "N", 0.0, "Commanded force of thruster 2 (aft), body y (N)"),
            _health(1), _health(2),
            Var("fx1", "output", "N", 0.0, "Delivered force of thruster 1, body x (N)"),
            Var("fy1", "output", "N", 0.0, "Delivered force of thruster 1, body y (N)"),
            Var("fx2", "output", "N", 0.0, "Delivered force of thruster 2, body x (N)"),
            Var("fy2", "output", "N", 0.0, "Delivered force of thruster 2, body y (N)"),
            _COMMON_PARAMETERS[0],
            Var("f_max", "parameter", "N", f_max,
                f"Magnitude limit of each thruster's force vector |(fx, fy)| (N; default the vessel's, {f_max:g})"),
            _COMMON_PARAMETERS[1],
        )

    def _outputs_at_start(self, t):
        self._check(non_negative=("T_thrust", "f_max"), positive=("f_rate_max",))
        v, out, s = self._v, {}, []
        for j in (1, 2):
            s_j, d_j = _td.initial_vector((v[f"fx{j}_cmd"], v[f"fy{j}_cmd"]), v[f"health{j}"], f_max=v["f_max"])
            s.append(list(s_j))
            out[f"fx{j}"], out[f"fy{j}"] = d_j
        return out, {"s": s}

    def _step(self, t, h):
        v, out, s = self._v, {}, []
        for j in (1, 2):
            s_j, d_j = _td.step_vector_thruster(
                tuple(self._internal["s"][j - 1]), (v[f"fx{j}_cmd"], v[f"fy{j}_cmd"]), v[f"health{j}"], h,
                T=v["T_thrust"], f_max=v["f_max"], f_rate_max=v["f_rate_max"])
            s.append(list(s_j))
            out[f"fx{j}"], out[f"fy{j}"] = d_j
        return out, {"s": s}


class NorthernClipperThrusterBank(_ThrusterBank):
    """Northern Clipper's two azimuth thrusters (force f1, f2 along angle alpha1, alpha2) and bow tunnel thruster
    (force f3), each force clipped to [f_min, f_max]."""

    VESSEL = "northern_clipper"
    DESCRIPTION = ("Northern Clipper thruster dynamics (force limits, first-order lag, rate limits, health; a failed "
                   "azimuth holds its angle), Berth")
    OUTPUT_DEPENDENCIES = {
        "f1": ("f1_cmd", "health1"), "f2": ("f2_cmd", "health2"), "f3": ("f3_cmd", "health3"),
        "alpha1": ("alpha1_cmd", "health1"), "alpha2": ("alpha2_cmd", "health2"),
    }
    INITIAL_DEPENDENCIES = {
        "f1": ("f1_cmd", "health1", "f1_min", "f1_max"), "f2": ("f2_cmd", "health2", "f2_min", "f2_max"),
        "f3": ("f3_cmd", "health3", "f3_min", "f3_max"), "alpha1": ("alpha1_cmd",), "alpha2": ("alpha2_cmd",),
    }

    def _variables(self):
        p = self._vessel_params()
        names = ("azimuth thruster 1 (stern)", "azimuth thruster 2 (stern)", "tunnel thruster 3 (bow, body y)")
        limits = []
        for j in (1, 2, 3):
            lo, hi = float(p.f_min[j - 1]), float(p.f_max[j - 1])
            limits += [Var(f"f{j}_min", "parameter", "N", lo, f"Lower force limit of {names[j - 1]} (N; default the "
                                                               f"vessel's, {lo:g})"),
                       Var(f"f{j}_max", "parameter", "N", hi, f"Upper force limit of {names[j - 1]} (N; default the "
                                                               f"vessel's, {hi:g})")]
        return (
            *(Var(f"f{j}_cmd", "input", "N", 0.0, f"Commanded force of {names[j - 1]} (N)") for j in (1, 2, 3)),
            *(Var(f"alpha{j}_cmd", "input", "rad", 0.0, f"Commanded angle of azimuth thruster {j} (rad)")
              for j in (1, 2)),
            _health(1), _health(2), _health(3),
            *(Var(f"f{j}", "output", "N", 0.0, f"Delivered force of {names[j - 1]} (N)") for j in (1, 2, 3)),
            *(Var(f"alpha{j}", "output", "rad", 0.0,
                  f"Angle of azimuth thruster {j} (rad): rate-limited command, held while health{j} = 0")
              for j in (1, 2)),
            *_COMMON_PARAMETERS,
            *limits,
            Var("alpha_rate_max", "parameter", "rad/s", UNLIMITED_RATE,
                "Azimuth angle rate limit (rad/s, > 0; default 1e12: pass the command through, the hull FMU models "
                "its own azimuth rate)"),
        )

    def _outputs_at_start(self, t):
        self._check(non_negative=("T_thrust",), positive=("f_rate_max", "alpha_rate_max"))
        v, out, s = self._v, {}, []
        for j in (1, 2, 3):
            if not v[f"f{j}_min"] <= v[f"f{j}_max"]:
                raise ValueError(f"parameters f{j}_min = {v[f'f{j}_min']!r} > f{j}_max = {v[f'f{j}_max']!r}")
            s_j, out[f"f{j}"] = _td.initial_force(v[f"f{j}_cmd"], v[f"health{j}"], f_min=v[f"f{j}_min"],
                                                  f_max=v[f"f{j}_max"])
            s.append(s_j)
        for j in (1, 2):
            out[f"alpha{j}"] = v[f"alpha{j}_cmd"]
        return out, {"s": s}

    def _step(self, t, h):
        v, out, s = self._v, {}, []
        for j in (1, 2, 3):
            s_j, out[f"f{j}"] = _td.step_scalar_thruster(
                self._internal["s"][j - 1], v[f"f{j}_cmd"], v[f"health{j}"], h, T=v["T_thrust"],
                f_min=v[f"f{j}_min"], f_max=v[f"f{j}_max"], f_rate_max=v["f_rate_max"])
            s.append(s_j)
        for j in (1, 2):
            out[f"alpha{j}"] = _td.step_azimuth_angle(v[f"alpha{j}"], v[f"alpha{j}_cmd"], v[f"health{j}"], h,
                                                      alpha_rate_max=v["alpha_rate_max"])
        return out, {"s": s}

