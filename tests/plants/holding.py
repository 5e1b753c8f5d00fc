"""A minimal pythonfmu plant with Berth's milliAmpere interface that holds its initial pose, and optionally
misbehaves from t = 1 s on: for tests of how a run survives a bad plant (crash, hang, broken FMU)."""
from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

__all__ = ["build_holding_plant"]

_SLAVE = '''
import ctypes
import time

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


class {name}(Fmi2Slave):
    """A plant that holds its initial pose, then {what} at t >= 1 s."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x = self.y = self.psi = self.u = self.v = self.r = 0.0
        self.x0, self.y0, self.psi0 = 40.0, 22.0, 0.52
        self.fx1 = self.fy1 = self.fx2 = self.fy2 = 0.0
        for n in ("fx1", "fy1", "fx2", "fy2"):
            self.register_variable(Real(n, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous))
        for n in ("x", "y", "psi", "u", "v", "r"):
            self.register_variable(Real(n, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                                        initial=Fmi2Initial.exact))
        for n in ("x0", "y0", "psi0"):
            self.register_variable(Real(n, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))

    def exit_initialization_mode(self):
        self.x, self.y, self.psi = self.x0, self.y0, self.psi0

    def do_step(self, t, h):
        if t >= 1.0:
            {action}
        return True
'''


def build_holding_plant(dest: Path, name: str, what: str = "keeps holding", action: str = "pass") -> Path:
    """Build ``<dest>/<name>.fmu`` (model ``name``; from t = 1 s it runs the statement ``action``)."""
    dest.mkdir(parents=True, exist_ok=True)
    script = dest / f"{name.lower()}.py"
    script.write_text(textwrap.dedent(_SLAVE.format(name=name, what=what, action=action)))
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", script.name, "-d", str(dest)], cwd=dest,
                   check=True, capture_output=True)
    return dest / f"{name}.fmu"
