"""``python -m orchestrator`` / ``berth run``: the command line over ``berth.api.run``, and the orchestrator
process that ``berth.api.run`` starts.

``berth run`` parses its options into a call of ``berth.api.run``, which applies the overrides, writes the
run's ``scenario.json`` and starts this same module as its child with ``--resolved`` (and
``BERTH_SUPERVISED=1``): the orchestrator proper. SIGINT and SIGTERM to ``berth run`` reach the orchestrator
as one interrupt (it ends the run as ``interrupted``: zero thrust, summary, recording, exit 3); a second one
kills it, and ``berth.api.run`` writes the summary from its journal (``interrupted``, forced). If the
orchestrator process dies instead of exiting (a segmentation fault in a plant FMU it steps in process, or its
plant guard killing it because the FMU hangs in doStep), ``berth.api.run`` writes the run's summary,
trajectory and recording from what the orchestrator journaled as it went (``orchestrator.run.postmortem``)
and the exit code is 3 with ``plant_lost``. The exit code is always one of the documented ones.
"""
from __future__ import annotations

import argparse
import os
import signal
from dataclasses import replace
from pathlib import Path

from messages.bus import add_zenoh_args, zenoh_options_from_args

from . import SUPERVISED_ENV


def parse_pace(text: str) -> tuple[str, float | None]:
    from berth.api import parse_pace as parse

    try:
        return parse(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"--pace {exc}") from None


def _viewer_url(text: str) -> str:
    from messages.recording import check_viewer_url

    try:
        return check_viewer_url(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def build_parser(prog: str = "berth run") -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=prog, description="Run one co-simulation scenario.")
    p.add_argument("scenario", type=Path, nargs="?",
                   help="scenario TOML file (or a run directory's scenario.json, to run that run again)")
    p.add_argument("--out", type=Path, default=None, help="run directory (default runs/<run id>)")
    p.add_argument("--run-id", default=None, help="run id (default <scenario>-<random>)")
    p.add_argument("--pace", type=parse_pace, default=None, metavar="lockstep|realtime[:FACTOR]",
                   help="lockstep (deterministic, default) or realtime paced to the wall clock")
    p.add_argument("--no-spawn", action="store_true", help="do not start the participants; wait for them")
    p.add_argument("--method", default=None, help="override planner.method")
    p.add_argument("--fmu", default=None,
                   help="override the plant: an FMU, or a plant file (.toml: the [vessel] fmu, inputs, outputs, ports)")
    p.add_argument("--dynamic-obstacles", choices=("wait", "predict"), default=None,
                   help="override planner.dynamic_obstacles (moving obstacles: stop-and-wait or predict)")
    p.add_argument("--plant", choices=("auto", "in_process", "process"), default=None,
                   help="override run.plant: step the FMU in the orchestrator or in its own process (berth plant)")
    p.add_argument("--max-time", type=float, default=None, metavar="S", help="override run.max_time_s")
    p.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="wall-clock limit: interrupt the run after S seconds (summary and recording written)")
    view = p.add_mutually_exclusive_group()
    view.add_argument("--view", action="store_true",
                      help="open a Rerun viewer and stream every process's data to it while the run goes")
    view.add_argument("--view-connect", type=_viewer_url, default=None, metavar="URL",
                      help="stream the run to a Rerun viewer already running (the rerun+http://HOST:PORT/proxy "
                           "address `rerun` prints)")
    p.add_argument("--quiet", action="store_true", help="no progress line on the terminal")
    p.add_argument("--resolved", type=Path, default=None, help=argparse.SUPPRESS)
    """The orchestrator child's input: the run's scenario.json, written by berth.api.run."""
    add_zenoh_args(p)
    return p


def _run_child(args) -> int:
    """The orchestrator under ``berth.api.run``: interrupts come from it as SIGTERM, once."""
    from berth.api import read_resolved
    from messages.bus import ZenohOptions

    from .run import RunOptions, main as run_main

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C reaches the launcher, which forwards it once

    def interrupt(signum, frame):
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, interrupt)
    sc, options = read_resolved(args.resolved)
    zenoh = options.get("zenoh")
    zopts = ZenohOptions(**{k: tuple(v) if isinstance(v, list) else v for k, v in zenoh.items()}) if zenoh else ZenohOptions()
    return run_main(RunOptions(scenario=sc, out_dir=args.out, run_id=args.run_id, spawn=options.get("spawn", True),
                               listen=options.get("listen"), zenoh=zopts))


def _run(args) -> int:
    """``berth run``: the options as one ``berth.api.run`` call; bad input is one line and exit 2."""
    from berth.api import EXIT_BAD_INPUT, RunSetupError, run
    from messages.errors import ScenarioError
    from plant.errors import PlantConfigError

    if args.scenario is None:
        build_parser().error("the scenario file is required")
    pace, factor = args.pace if args.pace else (None, None)
    zopts = zenoh_options_from_args(args)
    try:
        result = run(args.scenario, plant=args.fmu, method=args.method, max_time_s=args.max_time, pace=pace,
                     realtime_factor=factor, spawn=not args.no_spawn, plant_place=args.plant,
                     dynamic_obstacles=args.dynamic_obstacles, run_id=args.run_id, out_dir=args.out,
                     listen=zopts.listen[0] if zopts.listen else None,
                     zenoh=replace(zopts, listen=zopts.listen[1:]), timeout_s=args.timeout,
                     raise_bad_input=False, forward_signals=True,
                     view=args.view_connect or ("spawn" if args.view else None), progress=False if args.quiet else None)
    except (ScenarioError, RunSetupError, PlantConfigError) as exc:
        print(f"berth run: {exc}", flush=True)
        return EXIT_BAD_INPUT
    return result.exit_code


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if os.environ.get(SUPERVISED_ENV) == "1" and args.resolved is not None:
        return _run_child(args)
    return _run(args)


if __name__ == "__main__":
    # this process may step a pythonfmu plant: it leaves without interpreter teardown, as `berth` does
    # (berth.cli.leave). Measured: 1 of 20 in-process pythonfmu runs aborted at exit ("corrupted double-linked
    # list") after writing its summary, which turned exit 1 into plant_lost
    from berth.cli import leave

    leave(main)
