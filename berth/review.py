"""``berth review RUN_DIR [--web] [--png] [--port P]``: look at a finished run.

- default: open ``RUN_DIR/recording.rrd`` in the Rerun viewer of this environment (``rerun_cli()``); on a
  machine without a display ($DISPLAY / $WAYLAND_DISPLAY unset) it says so and names ``--web`` and ``--png``
  rather than letting the viewer fail with a windowing error.
- ``--web``: serve the web viewer and the recording on ``--bind`` (127.0.0.1 unless asked otherwise: the
  recording is the whole run, there is no authentication) and print the address to open; Ctrl-C stops it
  (the rerun wrapper and the viewer binary it starts, as one process group).
- ``--png``: the thesis-style figures of ``berth.figures`` into ``RUN_DIR/figures/`` (or ``--out``), a line
  per figure (its path, or why it was skipped). With ``--web`` too, the figures are written first.

Exit status: 0 done (or the viewer/server ended normally), 1 the viewer or server could not run (no display,
the rerun CLI failed), 2 bad input (a missing or malformed RUN_DIR, a port in use): one line naming what.
"""
from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import quote

from .figures import RunDirError, load_run, write_figures

__all__ = ["main", "web_url", "has_display", "serve_web"]

DEFAULT_WEB_PORT = 9090
"""The rerun CLI's own default for ``--web-viewer-port``."""
STARTUP_TIMEOUT_S = 30.0
"""How long the rerun CLI may take to listen on both ports (measured here: 0.03 s after the file is read)."""


def has_display(env: dict[str, str] | None = None) -> bool:
    env = os.environ if env is None else env
    return bool(env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"))


def web_url(host: str, web_port: int, grpc_port: int) -> str:
    """The address that opens the web viewer on the served recording (as the rerun CLI prints it)."""
    shown = "localhost" if host in ("127.0.0.1", "0.0.0.0", "::") else host
    proxy = quote(f"rerun+http://{shown}:{grpc_port}/proxy", safe="")
    return f"http://{shown}:{web_port}?url={proxy}"


def _free_port(host: str) -> int:
    with socket.socket() as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def _port_in_use(host: str, port: int) -> bool:
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError:
            return True
    return False


def _listening(host: str, port: int) -> bool:
    try:
        with socket.create_connection(("127.0.0.1" if host in ("0.0.0.0", "::") else host, port), timeout=0.5):
            return True
    except OSError:
        return False


def _stop(proc: subprocess.Popen, grace_s: float = 5.0) -> None:
    """Stop the rerun wrapper and the viewer binary it started: their whole process group (its own session), TERM
    and then KILL, until no process of the group is left. Waiting on the wrapper alone is not enough: it can be gone
    while the binary still serves (found in CI: two viewers left behind, each at half a core, for an hour)."""
    pgid = proc.pid
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(pgid, sig)
        except ProcessLookupError:
            break
        deadline = time.monotonic() + grace_s
        while time.monotonic() < deadline:
            proc.poll()  # reaps the wrapper, so that a zombie does not keep the group alive
            try:
                os.killpg(pgid, 0)
            except ProcessLookupError:
                return
            time.sleep(0.05)
    proc.poll()


def serve_web(rrd: Path, host: str, web_port: int, grpc_port: int, log: Path | None = None,
              out=sys.stdout) -> subprocess.Popen:
    """Start ``rerun --web-viewer`` on ``rrd`` and return once both ports listen (the caller stops it with
    ``stop``). Raises RuntimeError with the CLI's last output if it ends or does not listen in time."""
    from messages.recording import rerun_cli

    cmd = [*rerun_cli(), "--web-viewer", "--bind", host, "--web-viewer-port", str(web_port), "--port",
           str(grpc_port), str(rrd)]
    sink = open(log, "w") if log is not None else subprocess.DEVNULL
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    env.pop("DISPLAY", None)  # the CLI opens a browser when it sees a display; the address is printed instead
    env.pop("WAYLAND_DISPLAY", None)
    env["BROWSER"] = "true"
    proc = subprocess.Popen(cmd, stdout=sink, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                            start_new_session=True, env=env)
    deadline = time.monotonic() + STARTUP_TIMEOUT_S
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            tail = log.read_text(errors="replace")[-1500:] if log is not None and log.is_file() else ""
            raise RuntimeError(f"the rerun CLI ended with status {proc.returncode} before serving {rrd}: {tail}")
        if _listening(host, web_port) and _listening(host, grpc_port):
            return proc
        time.sleep(0.1)
    _stop(proc)
    raise RuntimeError(f"the rerun CLI did not listen on {host}:{web_port} and :{grpc_port} within "
                       f"{STARTUP_TIMEOUT_S:.0f} s")


stop = _stop


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="berth review", description="Look at a finished run: its recording in the "
                                "Rerun viewer (native, or --web in a browser) or its figures (--png).")
    p.add_argument("run_dir", metavar="RUN_DIR", help="a run directory (the --out folder of `berth run`)")
    p.add_argument("--web", action="store_true", help="serve the web viewer with the recording and print the "
                   "address to open (Ctrl-C stops it)")
    p.add_argument("--png", action="store_true", help="write thesis-style figures into RUN_DIR/figures/")
    p.add_argument("--out", metavar="DIR", help="with --png: write the figures here instead of RUN_DIR/figures")
    p.add_argument("--port", type=int, default=DEFAULT_WEB_PORT, metavar="P",
                   help=f"with --web: the web viewer's HTTP port (default {DEFAULT_WEB_PORT})")
    p.add_argument("--grpc-port", type=int, default=0, metavar="G",
                   help="with --web: the port of the recording's gRPC server (default: a free one)")
    p.add_argument("--bind", default="127.0.0.1", metavar="ADDR",
                   help="with --web: the address to listen on (default 127.0.0.1, this machine only)")
    return p


def _figures(run_dir: Path, out: str | None) -> int:
    run = load_run(run_dir)
    wrote = 0
    for name, path, why in write_figures(run, out):
        if path is not None:
            print(f"{name}: {path}")
            wrote += 1
        else:
            print(f"{name}: skipped: {why}")
    if wrote == 0:  # pragma: no cover - the trajectory, eta and nu figures need only the journal
        print(f"berth review: no figure written for {run_dir}", file=sys.stderr)
        return 1
    return 0


def _rrd(run_dir: Path) -> Path:
    load_run(run_dir)  # the same checks as --png: a folder that is not a finished run says so first
    rrd = run_dir / "recording.rrd"
    if not rrd.is_file():
        raise RunDirError(f"{run_dir}: no recording.rrd (the run's Rerun recording); `berth review {run_dir} --png` "
                          "draws the figures from its journal")
    return rrd


def _web(run_dir: Path, args) -> int:
    rrd = _rrd(run_dir)
    if not 0 < args.port < 65536 or not 0 <= args.grpc_port < 65536:
        print(f"berth review: --port {args.port} / --grpc-port {args.grpc_port}: ports are 1-65535", file=sys.stderr)
        return 2
    if _port_in_use(args.bind, args.port):
        print(f"berth review: port {args.port} on {args.bind} is in use (another viewer?); give another with "
              "--port P", file=sys.stderr)
        return 2
    grpc = args.grpc_port or _free_port(args.bind)
    if grpc == args.port or _port_in_use(args.bind, grpc):
        print(f"berth review: gRPC port {grpc} on {args.bind} is in use; give another with --grpc-port G",
              file=sys.stderr)
        return 2
    log = run_dir / "review-web.log"
    try:
        log.touch()
    except OSError:  # a read-only run directory (an archive, another user's): the log goes to a temp folder
        import tempfile

        log = Path(tempfile.mkdtemp(prefix="berth-review-")) / "review-web.log"
    try:
        proc = serve_web(rrd, args.bind, args.port, grpc, log=log)
    except RuntimeError as exc:
        print(f"berth review: {exc}", file=sys.stderr)
        return 1
    def _terminate(signum, frame):  # SIGINT, SIGTERM, SIGHUP: stop, the viewer's process group with us
        raise KeyboardInterrupt

    # SIGINT too: a process started with SIGINT ignored (from a pytest-xdist worker, from `nohup`) gets no
    # KeyboardInterrupt from Python's default handler, and its Ctrl-C did nothing (CI: 60 s without stopping)
    previous = {sig: signal.signal(sig, _terminate) for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    try:  # from the moment the viewer runs, any interrupt stops it (even one that comes before the wait)
        print(f"berth review: serving {rrd} with the Rerun web viewer (log {log})")
        print(f"open {web_url(args.bind, args.port, grpc)}")
        if args.bind not in ("127.0.0.1", "localhost", "::1"):
            print(f"berth review: listening on {args.bind}: anyone who reaches this host can read the recording")
        print("Ctrl-C stops it.", flush=True)
        status = proc.wait()
    except KeyboardInterrupt:
        _stop(proc)
        print("\nberth review: stopped", flush=True)
        return 0
    finally:
        _stop(proc)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    print(f"berth review: the rerun CLI ended with status {status} (see {log})", file=sys.stderr)
    return 1


def _viewer(run_dir: Path) -> int:
    rrd = _rrd(run_dir)
    if not has_display():
        print(f"berth review: no display here ($DISPLAY and $WAYLAND_DISPLAY are unset), so the Rerun viewer cannot "
              f"open a window; use `berth review {run_dir} --web` (then open the address it prints in a browser, "
              f"e.g. through `ssh -L {DEFAULT_WEB_PORT}:localhost:{DEFAULT_WEB_PORT}`) or "
              f"`berth review {run_dir} --png` (figures into {run_dir / 'figures'})", file=sys.stderr)
        return 1
    from messages.recording import rerun_cli

    proc = subprocess.Popen([*rerun_cli(), str(rrd)], start_new_session=True)
    try:
        return 0 if proc.wait() == 0 else 1
    except KeyboardInterrupt:
        _stop(proc)
        return 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    run_dir = Path(args.run_dir)
    try:
        if args.png:
            status = _figures(run_dir, args.out)
            if status or not args.web:
                return status
        elif args.out:
            print("berth review: --out goes with --png", file=sys.stderr)
            return 2
        return _web(run_dir, args) if args.web else _viewer(run_dir)
    except RunDirError as exc:
        print(f"berth review: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
