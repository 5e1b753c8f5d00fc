"""``python -m plant`` / ``berth plant``: the plant participant."""
from __future__ import annotations

import argparse
import sys

from messages.participant import add_participant_args, participant_args, serve, setup_logging


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="berth plant", description="The plant participant of a Berth run: steps "
                                     "the scenario's plant FMU in its own process.")
    add_participant_args(parser)
    parser.add_argument("--fmu", default=None, help="the plant FMU on this host (default: the scenario's)")
    args = parser.parse_args(argv)
    pargs = participant_args("plant", args)
    log = setup_logging("plant", pargs.log_file)
    from .process import run_participant

    from messages.auth import SecretError

    try:
        return serve(pargs, lambda p: run_participant(p, args.fmu), log)
    except SecretError as exc:
        print(f"berth plant: {exc}", file=sys.stderr)
        return 2
    except TimeoutError as exc:
        print(f"berth plant: {exc}", file=sys.stderr)
        return 3


if __name__ == "__main__":
    # leave without interpreter teardown, as `berth` does (berth.cli.leave): a pythonfmu plant loaded here must
    # not get the chance to crash at exit after the run's work is done
    from berth.cli import leave

    leave(main)
