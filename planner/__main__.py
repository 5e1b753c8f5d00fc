"""``python -m planner`` / ``berth planner``."""
from __future__ import annotations

import argparse
import sys

from messages.participant import add_participant_args, participant_args, setup_logging


def build_parser(prog: str = "berth planner") -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=prog, description="The planner participant of a Berth run.")
    add_participant_args(p)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    pargs = participant_args("planner", args)
    setup_logging("planner", pargs.log_file)
    from .process import main as run

    try:
        return run(pargs)
    except TimeoutError as exc:
        print(f"berth planner: {exc}", file=sys.stderr)
        return 3


if __name__ == "__main__":
    sys.exit(main())
