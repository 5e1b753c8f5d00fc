"""Peak memory of the orchestrator against run length: ``python -m benchmarks.bench_memory``.

Issue 15: the orchestrator streams the trajectory to its journal and the recording as the run goes and keeps
only what it has not flushed yet, so its memory does not grow with the length of the run. This runs the
milliAmpere station keeping (``scenarios/milliampere_station_keeping.toml``) for each ``--minutes`` of
simulated time, its hold time longer than the run so that it ends at the time limit (lockstep, the controller
as its own process, as ``berth run`` does), each orchestrator in a fresh interpreter of its own, and reports its
peak resident set size (``VmHWM`` of /proc/self/status when the run has ended: summary and trajectory written),
its RSS at the end, and the growth in RSS per simulated hour over the second half of the run (sampled every
``--sample-s`` wall seconds). The participants' and the recording merge's memory is not counted: they are
processes of their own. Nothing here asserts a size; the issue's bound is a 6-hour run within 50 MB of a
10-minute one.

    python -m benchmarks.bench_memory [--minutes 10 360] [--out DIR] [--keep] [--json PATH]

A 6-hour run takes about 5 minutes of wall time (and ~600 MB of disk for its recording, removed unless --keep).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "milliampere_station_keeping.toml"
MB = 1024 * 1024


def _status_kb(field: str) -> int:
    """A ``kB`` field of /proc/self/status (VmRSS, VmHWM)."""
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    raise KeyError(field)


def _child(minutes: float, out: Path, sample_s: float) -> int:
    """One run in this process, as the orchestrator child of ``berth run`` (``orchestrator.run.main`` with the
    launcher's environment); prints one JSON line of figures."""
    from messages.auth import SECRET_ENV, RunSecret
    from messages.scenario import load_scenario, with_overrides
    from orchestrator import SUPERVISED_ENV
    from orchestrator.run import RunOptions, main

    os.environ[SUPERVISED_ENV] = "1"
    os.environ[SECRET_ENV] = RunSecret.generate().hex
    max_time = minutes * 60.0
    sc = with_overrides(load_scenario(SCENARIO), run={"max_time_s": max_time}, dock={"hold_s": max_time + 60.0})
    samples: list[tuple[float, int]] = []
    done = threading.Event()

    def sample() -> None:
        while not done.wait(sample_s):
            samples.append((time.monotonic(), _status_kb("VmRSS")))

    threading.Thread(target=sample, name="rss-sampler", daemon=True).start()
    rss_start = _status_kb("VmRSS")
    t0 = time.monotonic()
    code = main(RunOptions(scenario=sc, out_dir=out, run_id=f"bench-memory-{int(minutes)}min"))
    wall = time.monotonic() - t0
    done.set()
    summary = json.loads((out / "summary.json").read_text())
    loop = [(t, kb) for t, kb in samples if t - t0 <= summary["loop_wall_time_s"]]
    half = [(t, kb) for t, kb in loop if t - t0 >= summary["loop_wall_time_s"] / 2]
    growth = None
    if len(half) >= 2 and summary["loop_wall_time_s"] > 0:
        sim_per_wall = summary["sim_time_s"] / summary["loop_wall_time_s"]
        (ta, a), (tb, b) = half[0], half[-1]
        growth = (b - a) / 1024 / ((tb - ta) * sim_per_wall / 3600.0)
    print(json.dumps({
        "minutes": minutes, "exit_code": code, "exit_reason": summary["exit_reason"], "steps": summary["steps"],
        "sim_time_s": summary["sim_time_s"], "wall_s": wall, "real_time_factor": summary["real_time_factor"],
        "rss_start_mb": rss_start / 1024, "rss_end_mb": _status_kb("VmRSS") / 1024,
        "peak_rss_mb": _status_kb("VmHWM") / 1024,
        "ru_maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "loop_growth_mb_per_sim_h": growth, "recording_error": summary["recording"].get("error"),
    }), flush=True)
    return 0


def run_one(minutes: float, out: Path, sample_s: float) -> dict:
    """One run in a fresh interpreter (``--child``), its figures."""
    cmd = [sys.executable, "-m", "benchmarks.bench_memory", "--child", "--minutes", str(minutes), "--out", str(out),
           "--sample-s", str(sample_s)]
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith("{")]
    if res.returncode != 0 or not lines:
        raise RuntimeError(f"the {minutes:g}-minute run failed (exit {res.returncode}):\n{res.stdout[-2000:]}"
                           f"\n{res.stderr[-4000:]}")
    return json.loads(lines[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_memory", description=__doc__.split("\n")[0])
    ap.add_argument("--minutes", type=float, nargs="+", default=[10.0, 360.0],
                    help="simulated minutes of each run (default 10 360: 10 min and 6 h)")
    ap.add_argument("--out", type=Path, default=None, help="folder for the run directories (default: a temporary one)")
    ap.add_argument("--keep", action="store_true", help="keep the run directories")
    ap.add_argument("--sample-s", type=float, default=1.0, help="wall seconds between two RSS samples (default 1)")
    ap.add_argument("--json", metavar="PATH", help="write the figures to PATH")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        return _child(args.minutes[0], args.out, args.sample_s)

    base = args.out or Path(tempfile.mkdtemp(prefix="bench-memory-"))
    results = []
    try:
        for minutes in args.minutes:
            out = base / f"{minutes:g}min"
            shutil.rmtree(out, ignore_errors=True)
            r = run_one(minutes, out, args.sample_s)
            results.append(r)
            print(f"{minutes:7g} min simulated: peak RSS {r['peak_rss_mb']:7.1f} MB, at the end {r['rss_end_mb']:7.1f} MB, "
                  f"{r['steps']} steps in {r['wall_s']:.0f} s ({r['exit_reason']})", flush=True)
    finally:
        if not args.keep:
            for r in args.minutes:
                shutil.rmtree(base / f"{r:g}min", ignore_errors=True)
            if args.out is None:
                shutil.rmtree(base, ignore_errors=True)

    print(f"\npython {platform.python_version()}; orchestrator of {SCENARIO.name}, lockstep")
    head = f"{'simulated':>10s} {'steps':>7s} {'wall s':>7s} {'peak RSS MB':>12s} {'end RSS MB':>11s} " \
           f"{'vs first MB':>12s} {'MB/sim h':>9s}"
    print(head + "\n" + "-" * len(head))
    first = results[0]["peak_rss_mb"]
    for r in results:
        g = r["loop_growth_mb_per_sim_h"]
        print(f"{r['minutes']:8g} m {r['steps']:7d} {r['wall_s']:7.0f} {r['peak_rss_mb']:12.1f} {r['rss_end_mb']:11.1f} "
              f"{r['peak_rss_mb'] - first:+12.1f} {'-' if g is None else f'{g:+.2f}':>9s}")
        if r["recording_error"]:
            print(f"           recording: {r['recording_error']}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"python": platform.python_version(), "scenario": SCENARIO.name, "results": results}, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
