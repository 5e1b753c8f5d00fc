"""``python -m controller`` / ``berth controller``."""
from __future__ import annotations

import sys

from messages.participant import participant_main


def _run():
    from .process import main

    return main


def main(argv: list[str] | None = None) -> int:
    return participant_main("controller", "The DP controller participant of a Berth run.", _run, argv)


if __name__ == "__main__":
    sys.exit(main())
