"""Cost of one 0.1 s plant step, native C FMU vs pythonfmu FMU: ``python -m benchmarks.bench_fmu``.

One step is what the orchestrator does per communication step: ``setReal`` (the command) + ``doStep`` +
``getReal`` (the state) through fmpy's low-level API. Each step is timed with ``time.perf_counter_ns``; the plants
run in interleaved rounds (``--round`` steps of each in turn, ``--rounds`` times), so a noisy neighbour hits all of
them alike, and the table gives the median (and the 10th percentile) per step in microseconds and the ratio
pythonfmu / native. Varying commands that saturate the thrusters, with a current. Nothing here asserts a time.

The first table times the doStep call alone (the FMU's own step through the same host). Then three hosts, three
tables: Berth's own plant layer (``plant.fmu.FmuPlant``: ``set_inputs`` + ``do_step`` +
``outputs``, what the orchestrator and the plant participant call), fmpy's ``setReal``/``doStep``/``getReal`` methods (which build ctypes arrays on every
call: ~15 µs of the native step is that), and fmpy's ``fmi2SetReal``/``fmi2DoStep``/``fmi2GetReal`` functions
(the same checked calls) with the value-reference and value arrays built once, as a tuned host does. The C
doStep itself costs ~2.4 µs (10 RK4 substeps of 0.01 s).

    python -m benchmarks.bench_fmu [--rounds 12] [--round 250] [--dest DIR] [--fmi3]
"""
from __future__ import annotations

import argparse
import ctypes
import math
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import fmpy
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from fmus.build import build_fmus
from fmus.native.build import build_native_fmus

__all__ = ["Timing", "measure", "main"]

DT = 0.1
_VESSELS = {
    "MilliAmpere": (("fx1", "fy1", "fx2", "fy2"), ("x", "y", "psi", "u", "v", "r")),
    "NorthernClipper": (("f1", "f2", "f3", "alpha1", "alpha2"),
                        ("x", "y", "psi", "u", "v", "r", "alpha1_actual", "alpha2_actual")),
}


def _command(vessel: str, k: int) -> list[float]:
    t = k * DT
    if vessel == "MilliAmpere":
        return [600.0 * math.sin(0.05 * t) + 200.0, 400.0 * math.cos(0.07 * t), 700.0 * math.cos(0.04 * t),
                -500.0 * math.sin(0.09 * t)]
    return [1.5e5 + 1e5 * math.sin(0.05 * t), 2.5e5 * abs(math.cos(0.07 * t)), 1.2e5 * math.sin(0.1 * t),
            [0.3, 3.0, -1.5][(k // 300) % 3], [-0.3, -3.0, 1.5][(k // 350) % 3]]


class _Plant:
    """One FMU instance stepped through fmpy's low-level API."""

    def __init__(self, path: Path, unzipdir: Path, vessel: str):
        md = fmpy.read_model_description(str(path))
        self.version = int(md.fmiVersion[0])
        vr = {v.name: v.valueReference for v in md.modelVariables}
        inputs, outputs = _VESSELS[vessel]
        self.inputs, self.outputs = [vr[n] for n in inputs], [vr[n] for n in outputs]
        fmpy.extract(str(path), unzipdir=str(unzipdir))
        cls = FMU2Slave if self.version == 2 else FMU3Slave
        token = md.guid if self.version == 2 else md.instantiationToken
        self.fmu = cls(guid=token, unzipDirectory=str(unzipdir), modelIdentifier=md.coSimulation.modelIdentifier,
                       instanceName=unzipdir.name)
        self.fmu.instantiate()
        if self.version == 2:
            self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        set_ = self.fmu.setReal if self.version == 2 else self.fmu.setFloat64
        set_([vr["u0"], vr["current_speed"], vr["current_direction"]], [0.5, 0.3, 2.0])
        self.fmu.exitInitializationMode()
        self.set = set_
        self.get = self.fmu.getReal if self.version == 2 else self.fmu.getFloat64
        self.t = 0.0
        self.k = 0
        self.vessel = vessel
        # For the "arrays built once" host: value references and value buffers as ctypes arrays.
        self._in_vr = (ctypes.c_uint * len(self.inputs))(*self.inputs)
        self._in_val = (ctypes.c_double * len(self.inputs))()
        self._out_vr = (ctypes.c_uint * len(self.outputs))(*self.outputs)
        self._out_val = (ctypes.c_double * len(self.outputs))()
        self._flags = [ctypes.c_bool() for _ in range(3)]
        self._last = ctypes.c_double()

    def run(self, steps: int, prebuilt: bool = False, only_step: bool = False) -> list[float]:
        """Time ``steps`` steps; per-step seconds. ``prebuilt``: call fmpy's fmi2*/fmi3* functions with ctypes
        arrays built once instead of its ``setReal``/``getReal`` methods, which build them on every call.
        ``only_step``: time the doStep call alone (the FMU's own cost through the same host)."""
        out = []
        clock = time.perf_counter_ns
        fmu, c = self.fmu, self.fmu.component
        n_in, n_out = len(self.inputs), len(self.outputs)
        in_vr, in_val, out_vr, out_val = self._in_vr, self._in_val, self._out_vr, self._out_val
        for _ in range(steps):
            cmd = _command(self.vessel, self.k)
            if only_step:
                self.set(self.inputs, cmd)
                t0 = clock()
                fmu.doStep(self.t, DT)
                out.append((clock() - t0) * 1e-9)
                self.t += DT
                self.k += 1
                continue
            t0 = clock()
            if not prebuilt:
                self.set(self.inputs, cmd)
                fmu.doStep(self.t, DT)
                self.get(self.outputs)
            elif self.version == 2:
                in_val[:] = cmd
                fmu.fmi2SetReal(c, in_vr, n_in, in_val)
                fmu.fmi2DoStep(c, self.t, DT, True)
                fmu.fmi2GetReal(c, out_vr, n_out, out_val)
                out_val[:]
            else:
                in_val[:] = cmd
                fmu.fmi3SetFloat64(c, in_vr, n_in, in_val, n_in)
                fmu.fmi3DoStep(c, self.t, DT, True, *map(ctypes.byref, self._flags), ctypes.byref(self._last))
                fmu.fmi3GetFloat64(c, out_vr, n_out, out_val, n_out)
                out_val[:]
            out.append((clock() - t0) * 1e-9)
            self.t += DT
            self.k += 1
        return out

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


class _BerthPlant:
    """One FMU through Berth's plant layer, as the orchestrator steps it."""

    def __init__(self, path: Path, unzipdir: Path, vessel: str):
        from fmus.params import load_vessel
        from plant.fmu import FmuPlant

        name = {"MilliAmpere": "milliampere", "NorthernClipper": "northern_clipper"}[vessel]
        self.plant = FmuPlant(path, load_vessel(name).commands, unzip_dir=unzipdir)
        self.plant.setup({"u0": 0.5, "current_speed": 0.3, "current_direction": 2.0})
        self.vessel, self.t, self.k = vessel, 0.0, 0

    def run(self, steps: int, prebuilt: bool = False) -> list[float]:
        out = []
        clock = time.perf_counter_ns
        plant = self.plant
        for _ in range(steps):
            cmd = _command(self.vessel, self.k)
            t0 = clock()
            plant.set_inputs(cmd)
            plant.do_step(self.t, DT)
            plant.outputs()
            out.append((clock() - t0) * 1e-9)
            self.t += DT
            self.k += 1
        return out

    def close(self) -> None:
        self.plant.close()


@dataclass(frozen=True)
class Timing:
    vessel: str
    kind: str
    median_us: float
    p10_us: float
    steps: int


def measure(paths: dict[tuple[str, str], Path], workdir: Path, rounds: int = 12, round_steps: int = 250,
            prebuilt: bool = False, berth: bool = False, only_step: bool = False) -> list[Timing]:
    """Per-step timings of the FMUs ``(vessel, kind) -> path``, in interleaved rounds (see ``_Plant.run``);
    ``berth``: through Berth's plant layer instead of fmpy directly."""
    # Plain folder names: pythonfmu does not decode a percent-escaped resource URI.
    cls = _BerthPlant if berth else _Plant
    plants = {key: cls(path, workdir / f"plant{i}", key[0]) for i, (key, path) in enumerate(paths.items())}
    samples: dict[tuple[str, str], list[float]] = {key: [] for key in plants}
    try:
        for plant in plants.values():
            plant.run(20)  # warm up
        for _ in range(rounds):
            for key, plant in plants.items():
                samples[key] += plant.run(round_steps, prebuilt, only_step) if not berth else plant.run(round_steps)
    finally:
        for plant in plants.values():
            plant.close()
    out = []
    for (vessel, kind), s in samples.items():
        q = statistics.quantiles(s, n=10)
        out.append(Timing(vessel, kind, statistics.median(s) * 1e6, q[0] * 1e6, len(s)))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.bench_fmu", description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=12, help="interleaved rounds (12)")
    parser.add_argument("--round", type=int, default=250, help="steps per plant per round (250)")
    parser.add_argument("--dest", type=Path, help="FMU build folder (default: a temporary folder)")
    parser.add_argument("--fmi3", action="store_true", help="also time the native FMI 3.0 FMUs")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="berth_bench_fmu_") as tmp:
        tmp = Path(tmp)
        dest = args.dest or tmp / "fmus"
        versions = (2, 3) if args.fmi3 else (2,)
        native = build_native_fmus(dest, fmi_versions=versions)
        ref = build_fmus(dest / "pythonfmu", list(_VESSELS))
        paths: dict[tuple[str, str], Path] = {}
        for vessel in _VESSELS:
            paths[(vessel, "native C (FMI 2)")] = native[f"native/{vessel}"]
            if args.fmi3:
                paths[(vessel, "native C (FMI 3)")] = native[f"native3/{vessel}"]
            paths[(vessel, "pythonfmu (FMI 2)")] = ref[vessel]
        tables = {}
        hosts = {"dostep": "fmpy doStep alone (the FMU's own step, set and get not timed)",
                 "berth": "Berth's plant layer (plant.fmu.FmuPlant)",
                 "methods": "fmpy setReal/doStep/getReal methods",
                 "prebuilt": "fmpy fmi2*/fmi3* functions, ctypes arrays built once"}
        for host in hosts:
            (tmp / f"run-{host}").mkdir()
            tables[host] = measure(paths, tmp / f"run-{host}", args.rounds, args.round, host == "prebuilt",
                                   host == "berth", host == "dostep")
    for key, timings in tables.items():
        host = hosts[key]
        by = {(t.vessel, t.kind): t for t in timings}
        what = "doStep" if key == "dostep" else "set + doStep + get"
        print(f"\n{what} per {DT} s step through {host}: median (p10) over "
              f"{timings[0].steps} steps in {args.rounds} interleaved rounds")
        print(f"{'vessel':<16} {'FMU':<20} {'median µs':>10} {'p10 µs':>8} {'pythonfmu / this':>17}")
        for t in timings:
            ratio = by[(t.vessel, "pythonfmu (FMI 2)")].median_us / t.median_us
            print(f"{t.vessel:<16} {t.kind:<20} {t.median_us:>10.1f} {t.p10_us:>8.1f} {ratio:>16.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
