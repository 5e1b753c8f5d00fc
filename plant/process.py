"""The plant participant: ``berth plant --run ID --connect ENDPOINT [--fmu PATH]``.

It opens the scenario's plant FMU (``plant.setup.open_plant``: the same checks as in process) in its own
process and steps it on request, one ``PlantSample`` for each ``PlantStep`` (protocol in
``orchestrator.remote_plant``). A crash or hang here cannot take the orchestrator with it: the orchestrator's
watchdog ends the run with ``plant_lost`` and writes the summary and recording. Started by hand on another host
(``berth run --no-spawn``), ``--fmu`` names the FMU file on that host.

It joins the run (declares its token) before it opens the FMU, so a failure to open it is the orchestrator's to
report whatever form it takes: an error (a PlantConfigError naming the FMU, e.g. a library that does not load or
an FMU whose code fails to import) comes back as the error of sample 0, and a crash while loading (a native
library that kills the process) is a plant lost before its first sample; both end the run with exit 2,
``bad_fmu``. ``faulthandler`` writes the Python stack of such a crash into plant.log.
"""
from __future__ import annotations

import faulthandler
import logging
import os
import shutil
import tempfile
from pathlib import Path

from messages.participant import Participant
from messages.types import PlantSample, PlantStep

from .errors import PlantError
from .events import EventSchedule
from .setup import open_plant, plant_path

__all__ = ["run_participant"]

_log = logging.getLogger("berth.plant")


def run_participant(p: Participant, fmu: str | None = None) -> int:
    sc = p.scenario
    path = plant_path(sc, fmu)
    requests = p.bus.inbox(p.bus.keys.plant_step, PlantStep)  # the per-step path: read here, no callback thread
    # private to this process; named by its pid, so that the orchestrator removes it if it has to kill it
    unzip = Path(tempfile.mkdtemp(prefix=f"berth-plant-{os.getpid()}-"))
    faulthandler.enable()  # a crash in the FMU's native code leaves its Python stack in plant.log
    p.ready()  # before opening the FMU: requests wait in the queue; see the module docstring
    plant, error = None, ""
    try:
        plant = open_plant(sc, path, unzip)
        _log.info("plant %s open: %s, model %s", path, plant.md.fmiVersion, plant.name)
    except (PlantError, OSError) as exc:
        error = str(exc)
        _log.error("%s", exc)
    except Exception as exc:  # anything else while opening is a plant that cannot be used: say why, exit 2
        _log.exception("opening the plant FMU %s failed", path)
        error = f"{sc.source or '<scenario>'}: FMU {path}: cannot open it: {type(exc).__name__}: {exc}"
    last: PlantSample | None = None
    schedule = EventSchedule(sc.events, sc.run.step_s)  # the orchestrator records them at the same steps
    try:
        for req in p.incoming(requests):
            want = req.step + 1 if req.advance else req.step
            if last is not None and want <= last.step:
                if want == last.step:
                    p.bus.publish(p.bus.keys.plant_sample, last)  # a re-sent request: the same answer
                continue
            t = req.t + req.h if req.advance else req.t
            if error:
                last = PlantSample(step=want, t=t, eta=(0.0, 0.0, 0.0), error=error)
            else:
                try:
                    if req.advance:
                        for ev in schedule.due(req.step):
                            _log.info("step %d: event %s", req.step, plant.apply_event(ev.target, ev.action, ev.value))
                        plant.set_inputs([req.inputs[r] for r in plant.interface.commands])
                        plant.do_step(req.t, req.h)
                    out = plant.outputs()
                    last = PlantSample(step=want, t=t, eta=out.eta, nu=out.nu, feedback=out.feedback,
                                       extras=out.extras,
                                       interface=plant.interface.describe() if want == 0 else {})
                except KeyError as exc:
                    error = f"step {req.step}: the request lacks input {exc.args[0]!r}"
                    last = PlantSample(step=want, t=t, eta=(0.0, 0.0, 0.0), error=error)
                except PlantError as exc:
                    error = str(exc)
                    _log.error("%s", exc)
                    last = PlantSample(step=want, t=t, eta=(0.0, 0.0, 0.0), error=error)
            p.bus.publish(p.bus.keys.plant_sample, last)
    finally:
        if plant is not None:
            plant.close()
        shutil.rmtree(unzip, ignore_errors=True)
    _log.info("plant stopping: %s", p.end_reason)
    return 0 if p.ended.is_set() else 3
