"""The ``berth`` command: one front door that dispatches to each package's own ``main``."""
from __future__ import annotations

import sys

__all__ = ["main"]

COMMANDS = {
    "run": ("orchestrator.__main__", "run one scenario (the orchestrator)"),
    "controller": ("controller.__main__", "the DP controller participant"),
    "planner": ("planner.__main__", "the planner participant"),
    "sensor": ("sensor.__main__", "the obstacle sensor participant (hidden and moving obstacles)"),
    "build-fmus": ("fmus.build", "build the vessel FMUs into build/fmus"),
}


def _usage() -> str:
    lines = ["usage: berth COMMAND [options]", "", "commands:"]
    lines += [f"  {name:<12} {help_}" for name, (_, help_) in COMMANDS.items()]
    lines += ["", "berth COMMAND --help for the options of one command."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"berth: unknown command {name!r}\n\n{_usage()}", file=sys.stderr)
        return 2
    import importlib

    module = importlib.import_module(COMMANDS[name][0])
    return int(module.main(rest) or 0)


if __name__ == "__main__":
    sys.exit(main())
