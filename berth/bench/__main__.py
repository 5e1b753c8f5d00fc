"""``berth bench``: planning methods side by side on seeded harbors.

::

    berth bench run --vessel milliampere --harbors 10 [--classes open,wall] [--seed 0] [--methods direct,A,B]
                    [--out runs/bench] [--engine local|dask|dask-local] [--scheduler tcp://host:8786]
                    [--workers K] [--max-time S]
    berth bench report runs/bench
    berth bench harbors --vessel milliampere --harbors 10 --out harbors.png

Exit status: 0 the sweep ran (whatever the runs' outcomes: they are its results), 2 bad options (nothing run),
3 some runs were interrupted by a signal from outside and are not recorded, 130 interrupted (the finished runs
are in results.jsonl; the same command resumes, and runs what is missing).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .errors import BenchError
from .harbors import CLASSES, VESSELS

__all__ = ["main"]


def _list(text: str) -> tuple[str, ...]:
    return tuple(s.strip() for s in text.split(",") if s.strip())


def _parser() -> argparse.ArgumentParser:
    from .runner import ENGINES, available_methods, default_workers

    p = argparse.ArgumentParser(prog="berth bench", description="Planning methods side by side on seeded harbors.")
    sub = p.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a sweep (resumes one in the same --out)")
    run.add_argument("--vessel", required=True, choices=VESSELS)
    count = run.add_mutually_exclusive_group(required=True)
    count.add_argument("--harbors", type=int, metavar="N", help="harbors in total, spread over the classes")
    count.add_argument("--per-class", type=int, metavar="N", help="harbors of each class")
    run.add_argument("--classes", type=_list, default=CLASSES, metavar="C,...",
                     help=f"harbor classes (default {','.join(CLASSES)})")
    run.add_argument("--seed", type=int, default=0, help="first seed of each class (default 0)")
    run.add_argument("--methods", type=_list, default=available_methods(), metavar="M,...",
                     help=f"planning methods (default {','.join(available_methods())}; hybrid when Berth has it)")
    run.add_argument("--out", type=Path, default=Path("runs/bench"), help="the sweep's folder (default runs/bench)")
    run.add_argument("--engine", choices=ENGINES, default="local",
                     help="local: a process pool; dask: the cluster at --scheduler; dask-local: a Dask cluster here")
    run.add_argument("--scheduler", metavar="ADDR", help="engine dask: the scheduler, e.g. tcp://host:8786")
    run.add_argument("--workers", type=int, metavar="K",
                     help=f"local, dask-local: runs at once (default {default_workers()}: half the cores, rounded up)")
    run.add_argument("--max-time", type=float, metavar="S", help="sim seconds per run (default the scenario's)")
    run.add_argument("--timeout", type=float, default=None, metavar="S", help="wall seconds per run (default 3600)")
    run.add_argument("--runs-dir", type=Path, metavar="DIR",
                     help="where the run folders go (default OUT/runs); with a remote cluster, a shared folder")
    run.add_argument("--fmu-dir", type=Path, metavar="DIR",
                     help="Berth's FMUs (default $BERTH_FMU_DIR, else build/fmus of the checkout on each worker)")
    run.add_argument("--no-report", action="store_true", help="do not write the report at the end")
    rep = sub.add_parser("report", help="write table.md, table.csv, table.png and harbors.png of a sweep")
    rep.add_argument("dir", type=Path)
    har = sub.add_parser("harbors", help="draw the harbors of a sweep into one PNG (no runs)")
    har.add_argument("--vessel", required=True, choices=VESSELS)
    hc = har.add_mutually_exclusive_group(required=True)
    hc.add_argument("--harbors", type=int, metavar="N")
    hc.add_argument("--per-class", type=int, metavar="N")
    har.add_argument("--classes", type=_list, default=CLASSES, metavar="C,...")
    har.add_argument("--seed", type=int, default=0)
    har.add_argument("--out", type=Path, required=True, metavar="FILE.png")
    return p


def _report(out: Path) -> int:
    from .report import aggregate, markdown_table, read_rows, write_report

    paths = write_report(out)
    print(markdown_table(aggregate(read_rows(out))))
    print("written: " + ", ".join(str(p) for p in paths.values()))
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "harbors":
            from .harbors import harbor_set
            from .report import draw_harbors

            hs = harbor_set(args.vessel, args.classes, total=args.harbors, per_class=args.per_class, seed=args.seed)
            draw_harbors(hs, args.out)
            print(f"{len(hs)} harbors drawn into {args.out}")
            return 0
        if args.command == "report":
            try:
                return _report(args.dir)
            except FileNotFoundError as exc:
                print(f"berth bench report: {exc}", file=sys.stderr)
                return 2
        from .runner import DEFAULT_TIMEOUT_S, BenchConfig, run_bench

        cfg = BenchConfig(vessel=args.vessel, out=args.out, harbors=args.harbors, per_class=args.per_class,
                          classes=args.classes, seed=args.seed, methods=args.methods, engine=args.engine,
                          scheduler=args.scheduler, workers=args.workers, max_time_s=args.max_time,
                          timeout_s=args.timeout or DEFAULT_TIMEOUT_S, runs_dir=args.runs_dir, fmu_dir=args.fmu_dir)
        outcome = run_bench(cfg)
    except BenchError as exc:
        print(f"berth bench: {exc}", file=sys.stderr)
        return 2
    ok = sum(bool(r.get("success")) for r in outcome.rows)
    print(f"{outcome.ran} runs done, {outcome.skipped} already in {args.out / 'results.jsonl'} (of {outcome.total}); "
          f"{ok} of {len(outcome.rows)} recorded runs docked")
    if outcome.incomplete:
        print(f"{len(outcome.incomplete)} runs were interrupted from outside (a signal, not --timeout) and are not "
              f"recorded: run the same command again to run them again ({', '.join(outcome.incomplete[:3])})",
              file=sys.stderr)
    if outcome.interrupted:
        print("interrupted: run the same command again to resume", file=sys.stderr)
        return 130
    if not args.no_report and outcome.rows:
        _report(args.out)
    return 3 if outcome.incomplete else 0


if __name__ == "__main__":
    sys.exit(main())
