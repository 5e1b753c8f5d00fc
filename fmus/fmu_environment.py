"""FMU wrapper of the ocean current and wind (pythonfmu, FMI 2.0 co-simulation); the models are in ``environment``.

Model ``Environment``. Value references (= ModelVariables index - 1) in order:

==  ==========================  ======  =========  =====================================================
vr  name                        unit    causality  default / meaning
==  ==========================  ======  =========  =====================================================
0   psi                         rad     input      0; vessel heading (NED)
1   u                           m/s     input      0; vessel surge velocity over ground (body frame)
2   v                           m/s     input      0; vessel sway velocity over ground (body frame)
3   current_speed               m/s     output     V_c(t)
4   current_direction           rad     output     beta_c(t), NED direction the current flows TOWARDS
5   X_wind                      N       output     wind force, body x
6   Y_wind                      N       output     wind force, body y
7   N_wind                      N.m     output     wind moment, yaw
8   current_speed_base          m/s     parameter  0
9   current_direction_base      rad     parameter  0
10  current_step_time           s       parameter  1e9 (never)
11  current_step_speed          m/s     parameter  0
12  current_step_direction      rad     parameter  0
13  current_variation_amplitude m/s     parameter  0
14  current_variation_period    s       parameter  600
15  current_direction_variation rad     parameter  0
16  wind_speed                  m/s     parameter  0
17  wind_direction              rad     parameter  0; NED direction the wind blows TOWARDS (Fossen's beta_Vw)
18  rho_air                     kg/m3   parameter  1.226
19  A_Fw                        m2      parameter  0 (no wind load until the craft's areas are given)
20  A_Lw                        m2      parameter  0
21  L_oa                        m       parameter  0
22  c_x                         1       parameter  0.7
23  c_y                         1       parameter  0.8
24  c_n                         1       parameter  0.1
==  ==========================  ======  =========  =====================================================

The formulas and conventions are in ``environment``'s docstring. Outputs at time t are computed from the inputs
present: at initialization for the start time, and by doStep(t, h) for t + h. ModelStructure: the wind outputs
depend on ``psi u v``, the current outputs on no input (``dependencies=""``); their initial values also on the
wind resp. current parameters. Inside the FMU this file and its helpers are top-level modules in ``resources/``.
"""
from __future__ import annotations

try:
    from ._fmu_component import ComponentSlave, Var, hold_module_globals
    from .environment import NEVER, CurrentProfile, WindModel
except ImportError:  # flat inside the FMU
    from _fmu_component import ComponentSlave, Var, hold_module_globals
    from environment import NEVER, CurrentProfile, WindModel

hold_module_globals(globals())  # pythonfmu 0.7 refcount bug, see _fmu_component

__all__ = ["Environment", "CURRENT_PARAMETERS", "WIND_PARAMETERS"]

CURRENT_PARAMETERS = (
    Var("current_speed_base", "parameter", "m/s", 0.0, "Current speed before the step (m/s)"),
    Var("current_direction_base", "parameter", "rad", 0.0,
        "Current direction before the step (rad, NED direction the current flows towards)"),
    Var("current_step_time", "parameter", "s", NEVER,
        "Time of the current step (s); from this time on the step values hold (default 1e9: never)"),
    Var("current_step_speed", "parameter", "m/s", 0.0, "Current speed from current_step_time on (m/s)"),
    Var("current_step_direction", "parameter", "rad", 0.0,
        "Current direction from current_step_time on (rad, towards, NED)"),
    Var("current_variation_amplitude", "parameter", "m/s", 0.0,
        "Amplitude of the sinusoidal current speed variation (m/s); speed = max(0, V0 + A sin(2 pi t / P))"),
    Var("current_variation_period", "parameter", "s", 600.0,
        "Period P of the sinusoidal current speed and direction variation (s, > 0)"),
    Var("current_direction_variation", "parameter", "rad", 0.0,
        "Amplitude of the sinusoidal current direction variation (rad); direction = beta0 + a sin(2 pi t / P)"),
)
WIND_PARAMETERS = (
    Var("wind_speed", "parameter", "m/s", 0.0, "Wind speed V_w over ground (m/s)"),
    Var("wind_direction", "parameter", "rad", 0.0,
        "Wind direction beta_Vw (rad, NED): the direction the wind blows TOWARDS (Fossen 2021 ch. 10.1); "
        "the meteorological 'from' direction is wind_direction - pi"),
    Var("rho_air", "parameter", "kg/m3", 1.226, "Air density (kg/m3)"),
    Var("A_Fw", "parameter", "m2", 0.0, "Frontal projected area above water (m2); 0: no surge wind force"),
    Var("A_Lw", "parameter", "m2", 0.0, "Lateral projected area above water (m2); 0: no sway wind force or moment"),
    Var("L_oa", "parameter", "m", 0.0, "Length overall (m)"),
    Var("c_x", "parameter", "1", 0.7, "Surge wind coefficient c_x: C_X = -c_x cos(gamma_rw) (Fossen: 0.50-0.90)"),
    Var("c_y", "parameter", "1", 0.8, "Sway wind coefficient c_y: C_Y = c_y sin(gamma_rw) (Fossen: 0.70-0.95)"),
    Var("c_n", "parameter", "1", 0.1, "Yaw wind coefficient c_n: C_N = c_n sin(2 gamma_rw) (Fossen: 0.05-0.20)"),
)

_PARAMETERS = CURRENT_PARAMETERS + WIND_PARAMETERS
_INPUTS = ("psi", "u", "v")
_CURRENT_OUT = ("current_speed", "current_direction")
_WIND_OUT = ("X_wind", "Y_wind", "N_wind")


class Environment(ComponentSlave):
    """Ocean current (a function of time) and wind loads (of time and the vessel's heading and velocity)."""

    DESCRIPTION = "Ocean current profile and Fossen wind loads for a 3-DOF vessel plant, Berth"
    VARIABLES = (
        Var("psi", "input", "rad", 0.0, "Vessel heading psi (rad, NED, from north)"),
        Var("u", "input", "m/s", 0.0, "Vessel surge velocity u over ground (m/s, body frame)"),
        Var("v", "input", "m/s", 0.0, "Vessel sway velocity v over ground (m/s, body frame)"),
        Var("current_speed", "output", "m/s", 0.0, "Ocean current speed V_c (m/s)"),
        Var("current_direction", "output", "rad", 0.0,
            "Ocean current direction beta_c (rad, NED direction the current flows towards, not wrapped)"),
        Var("X_wind", "output", "N", 0.0, "Wind force, body x (N)"),
        Var("Y_wind", "output", "N", 0.0, "Wind force, body y (N)"),
        Var("N_wind", "output", "N.m", 0.0, "Wind moment about the body z axis (N.m)"),
    ) + CURRENT_PARAMETERS + WIND_PARAMETERS
    OUTPUT_DEPENDENCIES = {**dict.fromkeys(_CURRENT_OUT, ()), **dict.fromkeys(_WIND_OUT, _INPUTS)}
    INITIAL_DEPENDENCIES = {
        **dict.fromkeys(_CURRENT_OUT, tuple(p.name for p in CURRENT_PARAMETERS)),
        **dict.fromkeys(_WIND_OUT, _INPUTS + tuple(p.name for p in WIND_PARAMETERS)),
    }

    def _models(self) -> tuple[CurrentProfile, WindModel]:
        # Built once per parameter set (the parameters are fixed after initialization), checked on each use.
        v = self._v
        key = tuple(v[p.name] for p in _PARAMETERS)
        if key != getattr(self, "_models_key", None):
            self._models_cache = (CurrentProfile(**{p.name: v[p.name] for p in CURRENT_PARAMETERS}),
                                  WindModel(**{p.name: v[p.name] for p in WIND_PARAMETERS}))
            self._models_key = key
        return self._models_cache

    def _outputs(self, t: float) -> tuple[dict[str, float], dict]:
        v = self._v
        current, wind = self._models()
        speed, direction = current.at(t)
        X, Y, N = wind.loads(v["psi"], v["u"], v["v"])
        return {"current_speed": speed, "current_direction": direction, "X_wind": X, "Y_wind": Y, "N_wind": N}, {}

    def _outputs_at_start(self, t: float) -> tuple[dict[str, float], dict]:
        return self._outputs(t)

    def _step(self, t: float, h: float) -> tuple[dict[str, float], dict]:
        return self._outputs(t + h)
