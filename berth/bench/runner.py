"""The ``berth bench`` sweep: methods side by side on seeded harbors, each run through ``berth.api.run``.

Every (vessel, class, seed, method) is one run in its own processes with its own Zenoh router on a free port, so
runs are independent and can go anywhere: a local process pool (``local``), an existing Dask distributed cluster
(``dask``, ``--scheduler``) or a Dask cluster on this machine (``dask-local``). A worker returns the run's record
as a plain dict; this process appends it to ``OUT/results.jsonl`` (one JSON line, flushed and fsynced), so a
sweep that stops (Ctrl-C, a crash, a reboot) goes on where it was: a rerun skips the keys the file holds. Runs
are lockstep, so a key run again gives the same record (bar wall and solve times).

Layout of OUT: ``results.jsonl``, ``harbors/<name>.json`` (each harbor and its scenario, as run),
``runs/<vessel>/<class>-<seed>/<method>/`` (each run's folder: summary, trajectory, recording, logs; with a
remote cluster they stay on the worker that ran them unless ``runs_dir`` is a folder all hosts share), and the
report (``berth.bench.report``).
"""
from __future__ import annotations

import json
import math
import os
import socket
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

from messages.scenario import METHODS

from .errors import BenchError
from .harbors import CLASSES, SPECS, VESSELS, Harbor, harbor_set, scenario_dict

__all__ = ["BenchConfig", "BenchOutcome", "ENGINES", "available_methods", "check_methods", "default_workers",
           "plan_jobs", "run_one", "run_bench", "load_harbor", "read_results", "RESULTS"]

RESULTS = "results.jsonl"
ENGINES = ("local", "dask", "dask-local")
PREFERRED_METHODS = ("direct", "A", "B", "hybrid")
"""The methods a sweep runs by default, those of them that ``messages.scenario.METHODS`` has."""
KEY = ("vessel", "class", "seed", "method")
DEFAULT_TIMEOUT_S = 3600.0
"""Wall-clock limit per run: a run that hangs is interrupted (exit_reason ``interrupted``) and recorded."""


def available_methods() -> tuple[str, ...]:
    """The planning methods this Berth has, of direct, A, B and hybrid."""
    return tuple(m for m in PREFERRED_METHODS if m in METHODS)


def check_methods(methods: Iterable[str]) -> tuple[str, ...]:
    """``methods`` if each is a planning method of ``messages.scenario.METHODS``, else BenchError naming it."""
    have = [m for m in METHODS if m != "none"]
    out = tuple(methods)
    if not out:
        raise BenchError(f"--methods is empty; use some of {','.join(have)}")
    for m in out:
        if m not in have:
            why = "is not available in this Berth" if m == "hybrid" else "is not a planning method"
            raise BenchError(f"method {m!r} {why} (messages.scenario.METHODS has {', '.join(have)}); use --methods "
                             f"{','.join(available_methods())}")
    if len(set(out)) != len(out):
        raise BenchError(f"--methods lists a method twice: {','.join(out)}")
    return out


def default_workers() -> int:
    """Half the cores this process may use, rounded up: each run is itself three busy processes."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:
        cores = os.cpu_count() or 1
    return max(1, math.ceil(cores / 2))


@dataclass(frozen=True)
class BenchConfig:
    """One sweep."""

    vessel: str
    """milliampere | northern_clipper."""
    out: Path
    """The sweep's folder (results.jsonl, harbors/, runs/, the report)."""
    harbors: int | None = None
    """Harbors in total, spread over ``classes`` (or ``per_class``)."""
    per_class: int | None = None
    """Harbors per class."""
    classes: tuple[str, ...] = CLASSES
    seed: int = 0
    """The first seed of every class (its harbors are seeds seed, seed + 1, ...)."""
    methods: tuple[str, ...] = field(default_factory=available_methods)
    engine: str = "local"
    """local | dask | dask-local."""
    scheduler: str | None = None
    """engine dask: the scheduler's address, e.g. tcp://host:8786."""
    workers: int | None = None
    """local / dask-local: parallel runs (default ``default_workers()``)."""
    max_time_s: float | None = None
    """Override run.max_time_s (sim s) of every run; None keeps the shipped scenario's."""
    timeout_s: float = DEFAULT_TIMEOUT_S
    """Wall-clock limit per run, s."""
    runs_dir: Path | None = None
    """Where the run folders go (default OUT/runs); with a remote cluster, a folder every host sees."""
    fmu_dir: Path | None = None
    """Berth's FMUs (default $BERTH_FMU_DIR, else build/fmus of the checkout that runs the job)."""

    def validated(self) -> "BenchConfig":
        if self.vessel not in SPECS:
            raise BenchError(f"--vessel {self.vessel!r}: use one of {', '.join(VESSELS)}")
        for c in self.classes:
            if c not in CLASSES:
                raise BenchError(f"--classes: {c!r} is not a harbor class; use some of {','.join(CLASSES)}")
        if not self.classes:
            raise BenchError(f"--classes is empty; use some of {','.join(CLASSES)}")
        check_methods(self.methods)
        if self.engine not in ENGINES:
            raise BenchError(f"--engine {self.engine!r}: use one of {', '.join(ENGINES)}")
        if self.engine == "dask" and not self.scheduler:
            raise BenchError("--engine dask needs --scheduler ADDRESS (e.g. tcp://host:8786); or use --engine "
                             "dask-local for a cluster on this machine")
        if self.workers is not None and self.workers < 1:
            raise BenchError(f"--workers {self.workers}: use at least 1")
        if self.max_time_s is not None and not self.max_time_s > 0:
            raise BenchError(f"--max-time {self.max_time_s}: use a positive number of sim seconds")
        if not self.timeout_s > 0:
            raise BenchError(f"--timeout {self.timeout_s}: use a positive number of wall seconds")
        if self.seed < 0:
            raise BenchError(f"--seed {self.seed}: use a whole number >= 0")
        return self


@dataclass
class BenchOutcome:
    """What a sweep did."""

    rows: list[dict[str, Any]]
    """Every record of results.jsonl after the sweep (earlier ones included)."""
    ran: int
    skipped: int
    total: int
    interrupted: bool = False
    """The sweep itself was interrupted (KeyboardInterrupt)."""
    incomplete: list[str] = field(default_factory=list)
    """Run folders of runs that a signal from outside interrupted (not their ``timeout_s``): not recorded, so
    the next run of the sweep runs them again."""


# ---------------------------------------------------------------------------------------------------------
# Harbors and jobs
# ---------------------------------------------------------------------------------------------------------
def _harbor_file(out: Path, h: Harbor) -> Path:
    return out / "harbors" / f"{h.name}.json"


def _save_harbor(out: Path, h: Harbor) -> None:
    path = _harbor_file(out, h)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = {"harbor": asdict(h), "scenario": scenario_dict(h)}
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    os.replace(tmp, path)


def load_harbor(path: str | Path) -> Harbor:
    """A harbor saved by a sweep (``OUT/harbors/<name>.json``)."""
    d = json.loads(Path(path).read_text())["harbor"]

    def pts(v):
        return tuple((float(x), float(y)) for x, y in v)

    return Harbor(vessel=d["vessel"], klass=d["klass"], seed=int(d["seed"]), attempt=int(d["attempt"]),
                  polygon=pts(d["polygon"]), quay=tuple(d["quay"]), obstacles=tuple(pts(o) for o in d["obstacles"]),
                  start=tuple(d["start"]), dock=tuple(d["dock"]), gap_m=d.get("gap_m"), variant=d.get("variant", ""))


def _key(row: dict) -> tuple:
    return (row["vessel"], row["class"], int(row["seed"]), row["method"])


def plan_jobs(cfg: BenchConfig) -> tuple[list[Harbor], list[dict[str, Any]]]:
    """The sweep's harbors and one job (a plain dict, what ``run_one`` takes) per (harbor, method)."""
    harbors = harbor_set(cfg.vessel, cfg.classes, total=cfg.harbors, per_class=cfg.per_class, seed=cfg.seed)
    runs_dir = Path(cfg.runs_dir) if cfg.runs_dir is not None else Path(cfg.out) / "runs"
    jobs = []
    for h in harbors:
        for m in cfg.methods:
            jobs.append({
                "vessel": h.vessel, "class": h.klass, "seed": h.seed, "method": m, "attempt": h.attempt,
                "variant": h.variant, "gap_m": h.gap_m, "name": h.name, "scenario": scenario_dict(h),
                "run_id": f"bench-{h.vessel}-{h.klass}-{h.seed}-{m}",
                "run_dir": str((runs_dir / h.vessel / f"{h.klass}-{h.seed}" / m).resolve()),
                "max_time_s": cfg.max_time_s, "timeout_s": cfg.timeout_s,
                "fmu_dir": None if cfg.fmu_dir is None else str(Path(cfg.fmu_dir).resolve()),
            })
    return harbors, jobs


# ---------------------------------------------------------------------------------------------------------
# One run (on a worker)
# ---------------------------------------------------------------------------------------------------------
def _finite(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


STEP_TIMEOUT_S = 300.0
"""The step watchdog of a bench run (s of wall time per step; the scenarios' own is 30 s)."""
INFRASTRUCTURE = ("participant_lost", "participant_stalled", "startup_failed")
"""Exit reasons that say nothing about the planning method: a process of the run's own infrastructure lost (its
2 s Zenoh lease ran out on a machine loaded far past its cores, measured: three runs in a row at a load of 9 on 2
cores), stalled or not started. Such a run is run again, up to ``INFRASTRUCTURE_RETRIES`` times."""
INFRASTRUCTURE_RETRIES = 2


def run_one(job: dict[str, Any]) -> dict[str, Any]:
    """``_run_once``, again (up to ``INFRASTRUCTURE_RETRIES`` times, each in a fresh folder, the lost run's kept
    beside it as ``<run_dir>.lost-<n>``) while the run ends for a reason of ``INFRASTRUCTURE``. The record says how
    many times it was run again and why (``retries``, ``retried_for``); a run lost every time is recorded as lost."""
    lost: list[str] = []
    while True:
        rec = _run_once(job)
        if rec.get("exit_reason") not in INFRASTRUCTURE or len(lost) >= INFRASTRUCTURE_RETRIES:
            break
        lost.append(str(rec.get("error") or rec["exit_reason"]))
        run_dir = Path(job["run_dir"])
        if run_dir.exists():
            n = len(lost)
            while run_dir.with_name(f"{run_dir.name}.lost-{n}").exists():  # kept from an earlier sweep
                n += 1
            run_dir.rename(run_dir.with_name(f"{run_dir.name}.lost-{n}"))
    rec.update(retries=len(lost), retried_for=lost)
    return rec


def _run_once(job: dict[str, Any]) -> dict[str, Any]:
    """Run one job with ``berth.api.run`` and return its record (plain data). Runs wherever it is called: in a
    pool process, on a Dask worker. A run that cannot start (a scenario or plant the run refuses) is a record
    with ``exit_reason`` ``bad_input`` and the message in ``error``. A run interrupted by a signal from outside
    (before its ``timeout_s``) comes back with ``final`` False, and is not recorded; a KeyboardInterrupt here
    escapes. Either way the sweep runs that key again when resumed."""
    import numpy as np

    from berth import api
    from berth.testing import clearance
    from messages.errors import ScenarioError
    from messages.scenario import scenario_from_dict

    t0 = time.monotonic()
    rec: dict[str, Any] = {k: job[k] for k in KEY}
    rec.update(attempt=job.get("attempt"), variant=job.get("variant", ""), gap_m=job.get("gap_m"),
               max_time_s=job.get("max_time_s"), host=socket.gethostname(), run_dir=job["run_dir"])
    fmu_dir = job.get("fmu_dir") or os.environ.get("BERTH_FMU_DIR") or str(api.ROOT / "build" / "fmus")
    run_dir = Path(job["run_dir"])
    try:
        sc = scenario_from_dict(job["scenario"], f"bench:{job['name']}")
        run_dir.mkdir(parents=True, exist_ok=True)
        # a lockstep run's outcome does not depend on wall time: the step watchdog only has to tell a hung solve
        # from a slow one on a loaded machine (several runs at once, a method's expensive first solve)
        r = api.run(sc, method=job["method"], max_time_s=job.get("max_time_s"), out_dir=run_dir,
                    run_id=job["run_id"], stdout=run_dir / "console.log", timeout_s=job.get("timeout_s"),
                    fmu_dir=fmu_dir, overrides={"run": {"step_timeout_s": max(sc.run.step_timeout_s,
                                                                               STEP_TIMEOUT_S)}})
    except (ScenarioError, api.RunSetupError, api.PlantConfigError, OSError) as exc:
        rec.update(success=False, docked=False, collided=False, exit_code=api.EXIT_BAD_INPUT,
                   exit_reason="bad_input", error=str(exc), wall_time_s=time.monotonic() - t0)
        return rec
    planner = r.planner
    solve = planner.get("solve_time_s") or {}
    fallbacks = planner.get("fallbacks") or {}
    rec.update(success=r.success, docked=r.docked, collided=r.collided, exit_code=r.exit_code,
               exit_reason=r.exit_reason, error=r.failure, dock_time_s=r.dock_time_s, sim_time_s=r.sim_time_s,
               final_position_error_m=r.final_position_error_m,
               final_heading_error_deg=r.final_heading_error_deg,
               min_clearance_summary_m=r.min_clearance_m,
               solves=planner.get("solves"), failed_solves=planner.get("failures"),
               fallbacks=sum(int(v) for v in fallbacks.values()) if isinstance(fallbacks, dict) else None,
               solve_time_median_s=solve.get("median"), solve_time_p95_s=solve.get("p95"),
               solve_time_max_s=solve.get("max"), real_time_factor=r.real_time_factor)
    try:
        tr = r.trajectory
        steps = np.diff(tr.eta[:, :2], axis=0)
        rec["path_length_m"] = float(np.hypot(steps[:, 0], steps[:, 1]).sum()) if len(tr) > 1 else 0.0
        c = clearance(r)
        rec.update(min_clearance_m=c.distance_m, min_clearance_t_s=c.t_s, min_clearance_against=c.against)
    except (FileNotFoundError, AssertionError, ValueError) as exc:  # no (or an empty) trajectory
        rec.update(path_length_m=None, min_clearance_m=None, trajectory_error=str(exc).splitlines()[0])
    rec["wall_time_s"] = time.monotonic() - t0
    timeout = job.get("timeout_s")
    if r.exit_reason == "interrupted" and (timeout is None or rec["wall_time_s"] < timeout):
        rec["final"] = False  # a signal from outside, not the run's own time limit: not a result, run it again
    return {k: _finite(v) for k, v in rec.items()}


# ---------------------------------------------------------------------------------------------------------
# The results file
# ---------------------------------------------------------------------------------------------------------
def read_results(out: str | Path) -> list[dict[str, Any]]:
    """The records in ``out/results.jsonl`` (a line cut short by a crash is skipped)."""
    from .report import read_rows

    return read_rows(Path(out))


class _Sink:
    """Appends records to results.jsonl, one line each, flushed and fsynced (so a crash loses at most the line
    being written, which ``read_results`` then skips)."""

    def __init__(self, path: Path):
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.is_file() and path.stat().st_size:
            with open(path, "rb") as fh:  # a line cut short by a crash: end it, so the next one stays whole
                fh.seek(-1, os.SEEK_END)
                torn = fh.read(1) != b"\n"
            if torn:
                with open(path, "a") as fh:
                    fh.write("\n")
        self.fh = open(path, "a")

    def write(self, row: dict[str, Any]) -> None:
        self.fh.write(json.dumps(row, sort_keys=True) + "\n")
        self.fh.flush()
        os.fsync(self.fh.fileno())

    def close(self) -> None:
        self.fh.close()


# ---------------------------------------------------------------------------------------------------------
# Progress
# ---------------------------------------------------------------------------------------------------------
class _Progress:
    """One live line on a terminal (tqdm): runs done/total, successes, collisions, elapsed, ETA; nothing when
    stdout is not a terminal."""

    def __init__(self, total: int, done_rows: Sequence[dict], stream=None):
        stream = stream if stream is not None else sys.stdout
        self.ok = sum(bool(r.get("success")) for r in done_rows)
        self.hit = sum(bool(r.get("collided")) for r in done_rows)
        self.bar = None
        if stream.isatty():
            import shutil

            from tqdm import tqdm

            size = shutil.get_terminal_size((100, 24))  # a terminal that reports no size (0 x 0): 100 x 24
            self.bar = tqdm(total=total, initial=len(done_rows), file=stream, ncols=size.columns, nrows=size.lines,
                            unit="run",
                            bar_format="bench {n_fmt}/{total_fmt} runs |{bar:20}| {desc} "
                                       "[{elapsed} elapsed, ETA {remaining}]")
            self._postfix()

    def _postfix(self) -> None:
        self.bar.set_description_str(f"{self.ok} docked, {self.hit} collided", refresh=True)

    def update(self, row: dict) -> None:
        self.ok += bool(row.get("success"))
        self.hit += bool(row.get("collided"))
        if self.bar is not None:
            self.bar.update(1)
            self._postfix()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


# ---------------------------------------------------------------------------------------------------------
# Engines
# ---------------------------------------------------------------------------------------------------------
def _local(jobs: list[dict], workers: int, done: Callable[[dict], None]) -> None:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # spawn: a clean interpreter per worker (this one may hold threads: tqdm's monitor, a Dask client)
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))
    try:
        futures = [pool.submit(run_one, job) for job in jobs]
        for fut in as_completed(futures):
            done(fut.result())
    except BaseException:
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def _dask(jobs: list[dict], client, done: Callable[[dict], None]) -> None:
    from distributed import as_completed

    futures = [client.submit(run_one, job, key=f"{job['run_id']}-{time.time_ns()}", pure=False, retries=0)
               for job in jobs]
    try:
        for fut in as_completed(futures):
            done(fut.result())
    except BaseException:
        client.cancel(futures)
        raise


def run_bench(cfg: BenchConfig, stream=None) -> BenchOutcome:
    """Run the sweep ``cfg`` (skipping the keys ``cfg.out/results.jsonl`` already holds) and return what it did.
    A KeyboardInterrupt stops it: the finished runs are in results.jsonl, and ``outcome.interrupted`` is set."""
    cfg = cfg.validated()
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    harbors, jobs = plan_jobs(cfg)
    for h in harbors:
        _save_harbor(out, h)
    keys = {_key(j) for j in jobs}
    done_rows = [r for r in read_results(out) if _key(r) in keys]
    for r in done_rows:
        if r.get("max_time_s") != cfg.max_time_s:
            raise BenchError(f"{out / RESULTS} holds runs with max_time_s = {r.get('max_time_s')} (this sweep: "
                             f"{cfg.max_time_s}); resume with the same --max-time, or use another --out")
    have = {_key(r) for r in done_rows}
    todo = [j for j in jobs if _key(j) not in have]
    sink = _Sink(out / RESULTS)
    progress = _Progress(len(jobs), done_rows, stream)
    new: list[dict] = []

    incomplete: list[dict] = []

    def done(row: dict) -> None:
        if row.get("final") is False:
            incomplete.append(row)
            return
        sink.write(row)
        new.append(row)
        progress.update(row)

    interrupted = False
    try:
        if todo:
            workers = cfg.workers or default_workers()
            if cfg.engine == "local":
                _local(todo, min(workers, len(todo)), done)
            else:
                import logging

                from distributed import Client, LocalCluster

                if cfg.engine == "dask-local":
                    with LocalCluster(n_workers=min(workers, len(todo)), threads_per_worker=1, processes=True,
                                      dashboard_address=None, silence_logs=logging.ERROR) as cluster, \
                            Client(cluster) as client:
                        _dask(todo, client, done)
                else:
                    try:
                        client = Client(cfg.scheduler, timeout="30s")
                    except (OSError, TimeoutError) as exc:
                        raise BenchError(f"--scheduler {cfg.scheduler}: no Dask scheduler answers ({exc}); start one "
                                         "with `dask scheduler` and workers with `dask worker ADDRESS`") from None
                    with client:
                        _dask(todo, client, done)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        progress.close()
        sink.close()
    return BenchOutcome(rows=read_results(out), ran=len(new), skipped=len(jobs) - len(todo), total=len(jobs),
                        interrupted=interrupted, incomplete=[r["run_dir"] for r in incomplete])
