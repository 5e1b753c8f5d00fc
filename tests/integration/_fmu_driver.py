"""One co-simulation FMU instance of FMI 1.0, 2.0 or 3.0 driven through fmpy's low-level API, addressed by
variable name: the test-side reference host the FMU tests compare Berth's FMUs against (no Berth code)."""
from __future__ import annotations

import ctypes

import fmpy
import numpy as np
from fmpy.fmi1 import FMU1Slave
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

__all__ = ["DT", "Plant", "FMI1_STATUS_FUNCTIONS"]

DT = 0.1
FMI1_STATUS_FUNCTIONS = ("fmi1InitializeSlave", "fmi1SetRealInputDerivatives", "fmi1GetRealOutputDerivatives",
                         "fmi1CancelStep", "fmi1DoStep", "fmi1GetStatus", "fmi1GetRealStatus", "fmi1GetIntegerStatus",
                         "fmi1GetBooleanStatus", "fmi1GetStringStatus")
"""fmpy 0.3.32 declares these as returning a string: a non-OK status becomes a pointer that ctypes dereferences
(segfault), and errors are never raised. They return fmiStatus."""


class Plant:
    """One FMU instance; ``start(**parameters)`` sets parameters (before initialization in FMI 1.0, in
    initialization mode in FMI 2.0/3.0) and initializes."""

    def __init__(self, path, unzipdir, name="plant"):
        md = fmpy.read_model_description(path)
        self.md = md
        self.version = int(md.fmiVersion[0])
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        fmpy.extract(path, unzipdir=unzipdir)
        kwargs = dict(guid=md.guid, unzipDirectory=str(unzipdir), instanceName=name,
                      modelIdentifier=md.coSimulation.modelIdentifier)
        if self.version == 1:
            self.fmu = FMU1Slave(**kwargs)
            for fname in FMI1_STATUS_FUNCTIONS:
                self.fmu._functions[fname].restype = ctypes.c_int
        elif self.version == 2:
            self.fmu = FMU2Slave(**kwargs)
        else:
            kwargs["guid"] = md.instantiationToken
            self.fmu = FMU3Slave(**kwargs)
        self.fmu.instantiate()
        self.t = 0.0

    def start(self, **parameters):
        if self.version == 1:
            self.set(**parameters)
            self.fmu.initialize(tStart=0.0)
            return self
        if self.version == 2:
            self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.set(**parameters)
        self.fmu.exitInitializationMode()
        return self

    def set(self, **values):
        if values:
            vrs, vals = [self.vr[n] for n in values], [float(v) for v in values.values()]
            (self.fmu.setFloat64 if self.version == 3 else self.fmu.setReal)(vrs, vals)

    def get(self, names):
        vrs = [self.vr[n] for n in names]
        return np.array((self.fmu.getFloat64 if self.version == 3 else self.fmu.getReal)(vrs))

    def step(self, inputs, dt=DT):
        self.set(**inputs)
        self.fmu.doStep(self.t, dt)
        self.t += dt

    def get_state(self):
        return self.fmu.getFMUState() if self.version == 3 else self.fmu.getFMUstate()

    def set_state(self, state):
        (self.fmu.setFMUState if self.version == 3 else self.fmu.setFMUstate)(state)

    def serialize(self, state) -> bytes:
        return bytes((self.fmu.serializeFMUState if self.version == 3 else self.fmu.serializeFMUstate)(state))

    def deserialize(self, blob: bytes):
        return (self.fmu.deserializeFMUState if self.version == 3 else self.fmu.deSerializeFMUstate)(blob)

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()
