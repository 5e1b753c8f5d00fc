"""HarborFerry: a vessel FMU as another team might export it, for Berth's "test your own plant" example.

FMI 2.0 co-simulation, built with pythonfmu. Its interface is its own, not Berth's:
- inputs: the forces of two azimuth thrusters in kN, body frame (``azimuth_fwd.force_x`` ... ``azimuth_aft.force_y``);
- outputs: ``nav.north`` and ``nav.east`` (m), ``nav.heading`` (deg), ``nav.surge_speed`` and ``nav.sway_speed``
  (m/s), ``nav.yaw_rate`` (deg/s);
- parameters: ``init.north``, ``init.east`` (m), ``init.heading`` (deg); ``env.current_speed`` (m/s) and
  ``env.current_direction`` (deg, the direction it flows towards).

The hull dynamics are the milliAmpere's (the model module bundled into the FMU by ``build.py``), so the
vessel Berth plans and controls for ("milliampere") is the vessel this FMU simulates. ``AFT_SIGN`` is the
wiring of the aft thruster: ``build.py --miswired`` builds ``HarborFerryMiswired`` with it reversed, the kind
of fault a hardware-in-the-loop test exists to catch.
"""
import math
from pathlib import Path

import params
import harbor_ferry_dynamics as dynamics
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status

AFT_SIGN = 1.0
DEG = math.pi / 180.0
INPUTS = ("azimuth_fwd.force_x", "azimuth_fwd.force_y", "azimuth_aft.force_x", "azimuth_aft.force_y")
PARAMETERS = {"init.north": 0.0, "init.east": 0.0, "init.heading": 0.0, "env.current_speed": 0.0,
              "env.current_direction": 0.0}


class HarborFerry(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = "A harbor ferry with two azimuth thrusters (kN in, degrees out)"
        self._vessel = params.load_vessel("milliampere", Path(self.resources) / "data" / "milliampere.toml")
        self._in = dict.fromkeys(INPUTS, 0.0)
        self._par = dict(PARAMETERS)
        self._model = None
        self._state = [0.0] * 6
        for name in INPUTS:
            self.register_variable(Real(
                name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                getter=lambda n=name: self._in[n], setter=lambda v, n=name: self._in.__setitem__(n, float(v))))
        outputs = {
            "nav.north": lambda: self._state[0], "nav.east": lambda: self._state[1],
            "nav.heading": lambda: self._state[2] / DEG, "nav.surge_speed": lambda: self._state[3],
            "nav.sway_speed": lambda: self._state[4], "nav.yaw_rate": lambda: self._state[5] / DEG,
        }
        for name, getter in outputs.items():
            self.register_variable(Real(
                name, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                initial=Fmi2Initial.exact, getter=getter))
        for name in PARAMETERS:
            self.register_variable(Real(
                name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                initial=Fmi2Initial.exact, getter=lambda n=name: self._par[n],
                setter=lambda v, n=name: self._par.__setitem__(n, float(v))))

    def exit_initialization_mode(self):
        p = self._par
        self._model = dynamics.MilliAmpereModel(self._vessel, p["env.current_speed"], p["env.current_direction"] * DEG)
        self._state = [p["init.north"], p["init.east"], p["init.heading"] * DEG, 0.0, 0.0, 0.0]

    def do_step(self, current_time, step_size):
        f = [1000.0 * self._in[name] for name in INPUTS]  # kN -> N
        if self._model is None or not all(map(math.isfinite, f)):
            self.log(f"HarborFerry: refused step at t = {current_time} s: inputs {f}", Fmi2Status.error)
            return False
        f[2], f[3] = AFT_SIGN * f[2], AFT_SIGN * f[3]
        self._state = self._model.advance(self._state, f, step_size, 0.01).tolist()
        return True
