"""``python -m orchestrator`` / ``berth run``: a thin launcher and the orchestrator it runs as a child.

The launcher fixes the run id and the run directory, starts the orchestrator (this same command, with
``BERTH_SUPERVISED=1``) and waits for it. SIGINT and SIGTERM to the launcher reach the orchestrator as one
interrupt (it ends the run as ``interrupted``: zero thrust, summary, recording, exit 3). If the orchestrator
process dies instead of exiting (a segmentation fault in a plant FMU it steps in process, or its plant guard
killing it because the FMU hangs in doStep), the launcher writes the run's summary, trajectory and recording
from what the orchestrator journaled as it went (``orchestrator.run.postmortem``) and exits 3 with
``plant_lost``. The exit code is always one of the documented ones.
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tomllib
import uuid
from pathlib import Path

from messages.bus import add_zenoh_args, zenoh_options_from_args

from . import SUPERVISED_ENV

EXIT_CODES = (0, 1, 2, 3)


def parse_pace(text: str) -> tuple[str, float | None]:
    if text == "lockstep":
        return "lockstep", None
    if text == "realtime":
        return "realtime", None
    if text.startswith("realtime:"):
        try:
            factor = float(text.split(":", 1)[1])
        except ValueError:
            factor = -1.0
        if factor > 0:
            return "realtime", factor
    raise argparse.ArgumentTypeError(f"--pace {text!r}: use lockstep, realtime or realtime:FACTOR (FACTOR > 0)")


def build_parser(prog: str = "berth run") -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=prog, description="Run one co-simulation scenario.")
    p.add_argument("scenario", type=Path, help="scenario TOML file")
    p.add_argument("--out", type=Path, default=None, help="run directory (default runs/<run id>)")
    p.add_argument("--run-id", default=None, help="run id (default <scenario>-<random>)")
    p.add_argument("--pace", type=parse_pace, default=None, metavar="lockstep|realtime[:FACTOR]",
                   help="lockstep (deterministic, default) or realtime paced to the wall clock")
    p.add_argument("--no-spawn", action="store_true", help="do not start the participants; wait for them")
    p.add_argument("--method", default=None, help="override planner.method")
    p.add_argument("--fmu", default=None, help="override vessel.fmu (the plant FMU)")
    p.add_argument("--dynamic-obstacles", choices=("wait", "predict"), default=None,
                   help="override planner.dynamic_obstacles (moving obstacles: stop-and-wait or predict)")
    p.add_argument("--plant", choices=("auto", "in_process", "process"), default=None,
                   help="override run.plant: step the FMU in the orchestrator or in its own process (berth plant)")
    p.add_argument("--max-time", type=float, default=None, metavar="S", help="override run.max_time_s")
    add_zenoh_args(p)
    return p


def _options(args):
    from .run import RunOptions

    pace, factor = args.pace if args.pace else (None, None)
    zopts = zenoh_options_from_args(args)
    listen = zopts.listen[0] if zopts.listen else None
    from dataclasses import replace

    return RunOptions(
        scenario=args.scenario, out_dir=args.out, run_id=args.run_id, pace=pace, realtime_factor=factor,
        spawn=not args.no_spawn, listen=listen, zenoh=replace(zopts, listen=zopts.listen[1:]),
        method=args.method, fmu=args.fmu, max_time_s=args.max_time, dynamic_obstacles=args.dynamic_obstacles,
        plant=args.plant,
    )


def _run_child(args) -> int:
    """The orchestrator under the launcher: interrupts come from the launcher as SIGTERM, once."""
    from .run import main as run_main

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C reaches the launcher, which forwards it once

    def interrupt(signum, frame):
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, interrupt)
    return run_main(_options(args))


def _default_run_id(scenario: Path) -> str | None:
    """The run id the orchestrator would pick (``<name>-<random>``), or None if the file cannot be read
    (the orchestrator then reports it)."""
    try:
        with open(scenario, "rb") as fh:
            name = tomllib.load(fh).get("name")
    except (OSError, tomllib.TOMLDecodeError):
        return None
    return f"{name[:40]}-{uuid.uuid4().hex[:8]}" if isinstance(name, str) and name else None


def launch(argv: list[str], args) -> int:
    """Run the orchestrator as a child and stand behind it (module docstring)."""
    run_id = args.run_id or _default_run_id(args.scenario)
    extra = []
    if run_id and not args.run_id:
        extra += ["--run-id", run_id]
    out_dir = args.out or (Path("runs") / run_id if run_id else None)
    if out_dir is not None and not args.out:
        extra += ["--out", str(out_dir)]
    env = dict(os.environ, **{SUPERVISED_ENV: "1"})
    child = subprocess.Popen([sys.executable, "-m", "orchestrator", *argv, *extra], env=env)

    def forward(signum, frame):
        if child.poll() is None:
            child.send_signal(signal.SIGTERM)

    signal.signal(signal.SIGINT, forward)
    signal.signal(signal.SIGTERM, forward)
    rc = child.wait()
    if rc in EXIT_CODES:
        return rc
    if out_dir is None or not Path(out_dir).is_dir():
        print(f"berth run: the orchestrator died (code {rc}) before the run directory existed", flush=True)
        return 3
    from .run import postmortem

    return postmortem(_options(args), run_id, Path(out_dir), rc)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if os.environ.get(SUPERVISED_ENV) == "1":
        return _run_child(args)
    return launch(list(sys.argv[1:] if argv is None else argv), args)


if __name__ == "__main__":
    sys.exit(main())
