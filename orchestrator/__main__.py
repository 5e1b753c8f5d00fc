"""``python -m orchestrator`` / ``berth run``."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from messages.bus import add_zenoh_args, zenoh_options_from_args

from .run import RunOptions, main as run_main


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


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    pace, factor = args.pace if args.pace else (None, None)
    zopts = zenoh_options_from_args(args)
    listen = zopts.listen[0] if zopts.listen else None
    from dataclasses import replace

    opts = RunOptions(
        scenario=args.scenario, out_dir=args.out, run_id=args.run_id, pace=pace, realtime_factor=factor,
        spawn=not args.no_spawn, listen=listen, zenoh=replace(zopts, listen=zopts.listen[1:]),
        method=args.method, fmu=args.fmu, max_time_s=args.max_time, dynamic_obstacles=args.dynamic_obstacles,
        plant=args.plant,
    )
    return run_main(opts)


if __name__ == "__main__":
    sys.exit(main())
