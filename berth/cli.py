"""The ``berth`` command: one front door that dispatches to each package's own ``main``.

How ``berth`` leaves: every command's exit status is decided by its ``main``; ``berth`` then flushes
``sys.stdout``, ``sys.stderr`` and the logging handlers and ends the process with ``os._exit(status)``, so no
interpreter teardown runs while a plant FMU's shared library is still mapped (see ``main``).
"""
from __future__ import annotations

import logging
import os
import sys
from collections.abc import Callable
from typing import NoReturn

__all__ = ["main", "run_command", "leave", "COMMANDS"]

COMMANDS = {
    "run": ("orchestrator.__main__", "run one scenario (the orchestrator)"),
    "controller": ("controller.__main__", "the DP controller participant"),
    "planner": ("planner.__main__", "the planner participant"),
    "sensor": ("sensor.__main__", "the obstacle sensor participant (hidden and moving obstacles)"),
    "plant": ("plant.__main__", "the plant participant (steps the plant FMU in its own process)"),
    "build-fmus": ("fmus.build", "build the vessel FMUs into build/fmus"),
    "bench": ("berth.bench.__main__", "planning methods side by side on seeded harbors (run, report, harbors)"),
    "review": ("berth.review", "look at a finished run: the Rerun viewer, --web in a browser, --png figures"),
    "compare": ("berth.compare", "runs side by side: a table of their summaries and their trajectories overlaid"),
}


def _usage() -> str:
    lines = ["usage: berth COMMAND [options]", "", "commands:"]
    lines += [f"  {name:<12} {help_}" for name, (_, help_) in COMMANDS.items()]
    lines += ["", "berth COMMAND --help for the options of one command."]
    return "\n".join(lines)


def run_command(argv: list[str]) -> int:
    """Dispatch ``argv`` (``COMMAND [options]``) to the command's ``main`` and return its exit status.

    ``SystemExit`` from a command (argparse's ``--help`` and usage errors) becomes its status, so it passes
    through the same exit path as a normal return.
    """
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"berth: unknown command {name!r}\n\n{_usage()}", file=sys.stderr)
        return 2
    import importlib

    module = importlib.import_module(COMMANDS[name][0])
    try:
        return int(module.main(rest) or 0)
    except SystemExit as exc:
        if exc.code is None or isinstance(exc.code, int):
            return int(exc.code or 0)
        print(exc.code, file=sys.stderr)
        return 1


def _flush_all() -> None:
    """Write out everything buffered: logging handlers (files, streams), then stdout and stderr."""
    try:
        logging.shutdown()
    except Exception:
        pass
    for stream in (sys.stdout, sys.stderr):
        try:
            if stream is not None:
                stream.flush()
        except Exception:
            pass


def leave(command: Callable[[], int | None]) -> NoReturn:
    """Run ``command()`` and end the process with its status through ``os._exit``, after flushing everything
    buffered: no interpreter teardown (see ``main``). For every process that may have a plant FMU's library
    mapped: ``berth`` itself, the orchestrator process ``berth.api.run`` starts (``python -m orchestrator``) and the
    plant participant (``python -m plant``). ``SystemExit`` gives its code, a KeyboardInterrupt 130, any other
    exception its traceback and 1."""
    try:
        status = command()
        status = int(status or 0)
    except SystemExit as exc:
        if exc.code is None or isinstance(exc.code, int):
            status = int(exc.code or 0)
        else:
            print(exc.code, file=sys.stderr)
            status = 1
    except KeyboardInterrupt:
        status = 130
    except BaseException:
        import traceback

        traceback.print_exc()
        status = 1
    _flush_all()
    os._exit(status & 0xFF if status >= 0 else 1)


def main(argv: list[str] | None = None) -> int:
    """``berth COMMAND [options]``: run the command, flush, and leave with ``os._exit(status)``.

    Why ``os._exit``: a pythonfmu 0.7 FMU is a C++ library that calls back into the host's interpreter, and its
    slave imports numpy, which maps numpy's bundled OpenBLAS/libgfortran. Measured on this machine, in a plain
    C host that loads Berth's pythonfmu MilliAmpere FMU (libpython preloaded), 12 of 12 runs abort after a
    complete, successful run with ``free(): corrupted unsorted chunks`` (exit 134): at ``exit()``, the FMU's
    static ``pythonfmu::PyState`` runs ``Py_Finalize`` from its worker thread, and then libgfortran's own
    destructor (``_gfortrani_close_units``, from ``_dl_fini``) finds the heap corrupted. Ending that host with
    ``_exit`` right after ``fmi2FreeInstance`` gives 0 of 12; the native C FMU never crashes. In a Python host
    (the interpreter is the host's, so pythonfmu does not finalize it) it was not reproduced in 450 runs, but
    the same libraries are mapped and torn down there. So the fault is in process teardown with a pythonfmu
    library mapped, never in the simulation, and the robust sidestep is to run no teardown at all once the work
    is done: the command's ``main`` has already closed the FMU, written the
    summary and recording and stopped its participants, so there is nothing left for atexit handlers,
    finalizers or library destructors to do but risk turning a documented exit status into 134.

    Everything buffered is flushed first (logging handlers, stdout, stderr), so no output is lost.
    ``argv`` given (a call from Python, e.g. a test) means: return the status instead of ending the caller's
    process.
    """
    if argv is not None:
        return run_command(list(argv))
    leave(lambda: run_command(sys.argv[1:]))


if __name__ == "__main__":
    main()
