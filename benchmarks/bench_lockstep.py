"""The lockstep's per-step path in detail: ``python -m benchmarks.bench_lockstep``.

Two measurements, interleaved so that both sides of a comparison see the same load (the machine is shared):

1. ``roundtrip``: the bus alone. An orchestrator session (a router with the run's login and access control, as
   ``berth run`` opens it) publishes a ``VesselState``; a controller session in its own process (a client, as a
   spawned participant) answers each with a ``ThrusterCommand``; signed, verified, validated as in a run. Both
   ends receive either through a subscriber callback and a ``queue.Queue`` (``queue``: the path before
   ``Bus.inbox``) or from ``Bus.inbox`` (``inbox``: a Zenoh ring channel read on the waiting thread). Per
   variant: the round trip's median and 90th percentile (us) and the orchestrator's CPU time per round trip
   (``time.process_time``, every thread of the process: Zenoh's included).
2. ``run``: station keeping (``scenarios/milliampere_station_keeping.toml``, held ``--minutes`` of sim time),
   the orchestrator in a child process as ``berth run`` starts it, the controller spawned: ms per step (loop wall
   time / steps), the step overhead's median and p95 (summary.json), the orchestrator's CPU time per step. With
   ``--code DIR`` (repeatable) the same run also with the code in DIR (e.g. a checkout of an earlier commit:
   ``git worktree add /tmp/before HEAD~3``), its build/fmus linked from here: before and after side by side.

3. ``floors``: what any two-process lockstep costs here, below Berth: the same 200-byte ping-pong between two Python
   processes through a Unix socketpair (the operating system and interpreter alone), and through Zenoh alone, in
   the run's topology (a router listening on loopback TCP, a client connecting to it; ring-channel receivers, as
   ``Bus.inbox``) without Berth's login, access control, signatures or codec. ``roundtrip`` minus the Zenoh floor is
   what Berth's bus adds. ``benchmarks.perf`` prints them beside its lockstep goals.

Nothing here asserts a time. ``--json PATH`` writes every figure.
"""
from __future__ import annotations

import argparse
import json
import os
import queue
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "milliampere_station_keeping.toml"
MODES = ("queue", "inbox")
FLOORS = ("socketpair", "zenoh")
PING = b"x" * 200
"""The floors' payload: about a signed ``VesselState`` (97 bytes of JSON and a 20-byte signature) and a command."""


# -- 1. the bus round trip ---------------------------------------------------------------------------------------

def _receiver(bus, key: str, cls, mode: str):
    """The ``queue.Queue`` or ``Inbox`` of valid ``cls`` messages on ``key`` (``get(timeout=)`` on both)."""
    return bus.subscribe_queue(key, cls) if mode == "queue" else bus.inbox(key, cls)


def _answer(endpoint: str, run: str, mode: str) -> None:
    """The controller's end of the round trip: a command for every state, until a state with a negative step."""
    from messages.auth import RunSecret
    from messages.bus import Bus, ZenohOptions
    from messages.types import ThrusterCommand, VesselState

    bus = Bus.open(ZenohOptions(connect=(endpoint,)), run, role="controller", secret=RunSecret.from_environment())
    states = _receiver(bus, bus.keys.state, VesselState, mode)
    bus.declare_alive("controller")
    values = {"fx1": 12.5, "fy1": -3.25, "fx2": 11.0, "fy2": 2.5}
    try:
        while True:
            st = states.get(timeout=30)
            if st.step < 0:
                break
            bus.publish(bus.keys.command, ThrusterCommand(step=st.step, t=st.t, values=values, tau=(1.0, 2.0, 3.0)))
        time.sleep(0.1)
    finally:
        bus.close()


def roundtrip(mode: str, n: int) -> dict:
    """``n`` state -> command round trips through ``mode``'s receive path (see the module docstring)."""
    from messages.auth import SECRET_ENV, RunSecret
    from messages.bus import Bus, ZenohOptions, free_tcp_endpoint
    from messages.types import ThrusterCommand, VesselState

    secret = RunSecret.generate()
    run = f"bench-lockstep-{os.getpid()}-{mode}"
    endpoint = free_tcp_endpoint()
    bus = Bus.open(ZenohOptions(listen=(endpoint,)), run, role="orchestrator", secret=secret)
    alive: queue.Queue = queue.Queue()
    bus.watch_alive(lambda role, up: alive.put((role, up)))
    commands = _receiver(bus, bus.keys.command, ThrusterCommand, mode)
    env = dict(os.environ, **{SECRET_ENV: secret.hex, "PYTHONPATH": str(ROOT)})
    child = subprocess.Popen([sys.executable, "-m", "benchmarks.bench_lockstep", "--answer", endpoint, run, mode],
                             cwd=ROOT, env=env)
    try:
        deadline = time.monotonic() + 60
        while alive.get(timeout=max(deadline - time.monotonic(), 0.1)) != ("controller", True):
            pass
        eta, nu, extras = (12.3456789, -4.5678901, 0.7853981), (0.0123, -0.0045, 0.0012), {}
        times = []
        warm = 20
        for k in range(warm + n):
            st = VesselState(step=k, t=0.1 * k, eta=eta, nu=nu, extras=extras)
            if k == warm:
                cpu0 = time.process_time()
            a = time.perf_counter()
            bus.publish(bus.keys.state, st)
            cmd = commands.get(timeout=10)
            if cmd.step != k:
                raise RuntimeError(f"round trip {k}: a command for step {cmd.step}")
            if k >= warm:
                times.append(time.perf_counter() - a)
        cpu = time.process_time() - cpu0
        bus.publish(bus.keys.state, VesselState(step=-1, t=0.0, eta=eta, nu=None))
        child.wait(timeout=30)
    finally:
        if child.poll() is None:
            child.kill()
        bus.close()
    times.sort()
    return {"mode": mode, "n": n, "median_us": 1e6 * statistics.median(times),
            "p90_us": 1e6 * times[int(0.9 * (len(times) - 1))], "cpu_us": 1e6 * cpu / n}


# -- 3. the transport floors -------------------------------------------------------------------------------------

def _echo_socket(fd: int) -> None:
    """The far end of the socketpair floor: echo every message until the socket closes."""
    import socket

    sock = socket.socket(fileno=fd)
    while True:
        data = sock.recv(4096)
        if not data:
            return
        sock.sendall(data)


def _echo_zenoh(endpoint: str) -> None:
    """The far end of the Zenoh floor: a client that echoes ``floor/ping`` on ``floor/pong`` until an empty one."""
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    with zenoh.open(conf) as session:
        pub = session.declare_publisher("floor/pong", express=True)
        sub = session.declare_subscriber("floor/ping", zenoh.handlers.RingChannel(64))
        session.liveliness().declare_token("floor/echo")
        while True:
            data = sub.recv().payload.to_bytes()
            pub.put(data)
            if not data:
                time.sleep(0.1)
                return


def _timed(trip: Callable[[int], None], n: int, warm: int = 20) -> tuple[list[float], float]:
    """The wall time of each of ``n`` calls ``trip(k)`` after ``warm`` untimed ones, and their CPU time in all."""
    times: list[float] = []
    for k in range(warm + n):
        if k == warm:
            cpu0 = time.process_time()
        a = time.perf_counter()
        trip(k)
        if k >= warm:
            times.append(time.perf_counter() - a)
    return times, time.process_time() - cpu0


def _summary(name: str, times: list[float], cpu: float, n: int) -> dict:
    times.sort()
    return {"mode": name, "n": n, "median_us": 1e6 * statistics.median(times),
            "p90_us": 1e6 * times[int(0.9 * (len(times) - 1))], "cpu_us": 1e6 * cpu / n}


def socket_floor(n: int) -> dict:
    """``n`` round trips of ``PING`` through a Unix socketpair to an echoing child process."""
    import socket

    mine, theirs = socket.socketpair()
    child = subprocess.Popen([sys.executable, "-m", "benchmarks.bench_lockstep", "--echo-socket",
                              str(theirs.fileno())], cwd=ROOT, pass_fds=(theirs.fileno(),),
                             env=dict(os.environ, PYTHONPATH=str(ROOT)))
    theirs.close()

    def trip(k: int) -> None:
        mine.sendall(PING)
        got = b""
        while len(got) < len(PING):
            data = mine.recv(4096)
            if not data:
                raise RuntimeError("the socketpair echo went away")
            got += data
        if got != PING:
            raise RuntimeError(f"round trip {k}: the socketpair echo sent back other bytes")

    try:
        times, cpu = _timed(trip, n)
    finally:
        mine.close()
        child.wait(timeout=30)
    return _summary("socketpair", times, cpu, n)


def zenoh_floor(n: int) -> dict:
    """``n`` round trips of ``PING`` through Zenoh alone: this process a router listening on loopback TCP (as the
    orchestrator's session), the echo a client (as a spawned participant)."""
    import zenoh

    from messages.bus import free_tcp_endpoint

    endpoint = free_tcp_endpoint()
    conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("listen/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    with zenoh.open(conf) as session:
        up: queue.Queue = queue.Queue()
        watch = session.liveliness().declare_subscriber("floor/echo", lambda s: up.put(s.kind))
        pub = session.declare_publisher("floor/ping", express=True)
        sub = session.declare_subscriber("floor/pong", zenoh.handlers.RingChannel(64))
        child = subprocess.Popen([sys.executable, "-m", "benchmarks.bench_lockstep", "--echo-zenoh", endpoint],
                                 cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)))
        try:
            up.get(timeout=60)

            def trip(k: int) -> None:
                pub.put(PING)
                if sub.recv().payload.to_bytes() != PING:
                    raise RuntimeError(f"round trip {k}: the Zenoh echo sent back other bytes")

            times, cpu = _timed(trip, n)
            pub.put(b"")
            child.wait(timeout=30)
        finally:
            if child.poll() is None:
                child.kill()
            watch.undeclare()
    return _summary("zenoh", times, cpu, n)


def floor(name: str, n: int) -> dict:
    return socket_floor(n) if name == "socketpair" else zenoh_floor(n)


# -- 2. a station-keeping run ------------------------------------------------------------------------------------

def _run_child(out: str, minutes: float) -> None:
    """One station-keeping run in this process, as the orchestrator child of ``berth run``; one JSON line."""
    from messages.auth import SECRET_ENV, RunSecret
    from messages.scenario import load_scenario, with_overrides
    from orchestrator import SUPERVISED_ENV
    from orchestrator.run import RunOptions, main

    os.environ[SUPERVISED_ENV] = "1"
    os.environ[SECRET_ENV] = RunSecret.generate().hex
    max_time = 60.0 * minutes
    sc = with_overrides(load_scenario(SCENARIO), run={"max_time_s": max_time}, dock={"hold_s": max_time + 60.0})
    cpu0 = time.process_time()
    code = main(RunOptions(scenario=sc, out_dir=Path(out), run_id=f"bench-lockstep-{os.getpid()}"))
    cpu = time.process_time() - cpu0
    s = json.loads((Path(out) / "summary.json").read_text())
    steps = s["steps"]
    print(json.dumps({"exit_code": code, "exit_reason": s["exit_reason"], "steps": steps,
                      "ms_per_step": 1e3 * s["loop_wall_time_s"] / steps,
                      "overhead_median_ms": s["step_overhead_ms"]["median"],
                      "overhead_p95_ms": s["step_overhead_ms"]["p95"],
                      "orchestrator_cpu_ms_per_step": 1e3 * cpu / steps,
                      "real_time_factor": s["real_time_factor"]}), flush=True)


def station_keeping(code: Path, minutes: float, workdir: Path, tag: str) -> dict:
    """One run with the code in ``code`` (its ``build/fmus`` linked from this checkout when it has none)."""
    fmus = code / "build" / "fmus"
    if code != ROOT and not fmus.exists():
        fmus.parent.mkdir(parents=True, exist_ok=True)
        fmus.symlink_to((ROOT / "build" / "fmus").resolve())
    out = workdir / tag
    env = dict(os.environ, PYTHONPATH=str(code))
    # this file as a script: ``code`` need not have it; everything it imports comes from ``code``
    res = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--run-child", str(out),
                          "--minutes", str(minutes)], cwd=code, env=env, capture_output=True, text=True)
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith("{")]
    if res.returncode != 0 or not lines:
        raise RuntimeError(f"the run with {code} failed (exit {res.returncode}):\n{res.stdout[-2000:]}\n"
                           f"{res.stderr[-3000:]}")
    return json.loads(lines[-1])


def _med(rows: list[dict], key: str) -> float:
    return statistics.median(r[key] for r in rows)


def _print_us(groups: dict[str, list[dict]], name: str, cpu: str) -> None:
    """One round-trip table: per case the medians over the repeats of its median, p90 and CPU time (us)."""
    w = len(cpu) + 2
    print(f"   {name:<14}{'median us':>11}{'p90 us':>9}{cpu:>{w}}")
    for case, rows in groups.items():
        print(f"   {case:<14}{_med(rows, 'median_us'):>11.0f}{_med(rows, 'p90_us'):>9.0f}{_med(rows, 'cpu_us'):>{w}.0f}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_lockstep", description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3, help="interleaved repeats of every case (default 3)")
    ap.add_argument("--roundtrips", type=int, default=1500, help="round trips per roundtrip case (default 1500)")
    ap.add_argument("--minutes", type=float, default=2.0, help="sim minutes of each station-keeping run (default 2)")
    ap.add_argument("--code", action="append", default=[], type=Path, metavar="DIR",
                    help="also run station keeping with the code in DIR (repeatable)")
    ap.add_argument("--only", choices=("roundtrip", "floors", "run"), default=None)
    ap.add_argument("--json", type=Path, default=None, metavar="PATH", help="write every figure to PATH")
    ap.add_argument("--answer", nargs=3, help=argparse.SUPPRESS)
    ap.add_argument("--run-child", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--echo-socket", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--echo-zenoh", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.echo_socket is not None:
        _echo_socket(args.echo_socket)
        return 0
    if args.echo_zenoh:
        _echo_zenoh(args.echo_zenoh)
        return 0
    if args.answer:
        _answer(*args.answer)
        return 0
    if args.run_child:
        _run_child(args.run_child, args.minutes)
        return 0
    trips: dict[str, list[dict]] = {m: [] for m in MODES}
    floors: dict[str, list[dict]] = {m: [] for m in FLOORS}
    codes = [ROOT, *[c.resolve() for c in args.code]]
    runs: dict[str, list[dict]] = {str(c): [] for c in codes}
    with tempfile.TemporaryDirectory(prefix="bench-lockstep-") as tmp:
        for r in range(args.repeats):
            if args.only in (None, "roundtrip"):
                for mode in (MODES if r % 2 == 0 else MODES[::-1]):
                    trips[mode].append(roundtrip(mode, args.roundtrips))
            if args.only in (None, "roundtrip", "floors"):
                for name in (FLOORS if r % 2 == 0 else FLOORS[::-1]):
                    floors[name].append(floor(name, args.roundtrips))
            if args.only in (None, "run"):
                for i, code in enumerate(codes if r % 2 == 0 else codes[::-1]):
                    runs[str(code)].append(station_keeping(code, args.minutes, Path(tmp), f"run-{r}-{i}"))
    print(f"lockstep per-step path ({args.repeats} interleaved repeats; medians of the repeats)")
    if any(trips.values()):
        print(f"\n1. round trip state -> command through the bus, {args.roundtrips} per repeat")
        _print_us(trips, "receive path", "orchestrator CPU us")
        q, b = _med(trips["queue"], "median_us"), _med(trips["inbox"], "median_us")
        print(f"   inbox / queue: {b / q:.2f}")
    if any(runs.values()):
        print(f"\n2. station keeping, {args.minutes:g} sim min per run (orchestrator + controller processes)")
        print(f"   {'code':<40}{'ms/step':>9}{'overhead med ms':>17}{'p95':>7}{'orch CPU ms/step':>18}{'RTF':>7}")
        for code, rows in runs.items():
            print(f"   {code[-40:]:<40}{_med(rows, 'ms_per_step'):>9.3f}{_med(rows, 'overhead_median_ms'):>17.3f}"
                  f"{_med(rows, 'overhead_p95_ms'):>7.2f}{_med(rows, 'orchestrator_cpu_ms_per_step'):>18.3f}"
                  f"{_med(rows, 'real_time_factor'):>7.0f}")
    if any(floors.values()):
        print(f"\n3. the floors: {len(PING)} bytes there and back between two processes, {args.roundtrips} per repeat")
        _print_us(floors, "through", "this side CPU us")
    if args.json:
        args.json.write_text(json.dumps({"roundtrip": trips, "floors": floors, "runs": runs, "repeats": args.repeats,
                                         "minutes": args.minutes}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
