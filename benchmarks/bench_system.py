"""Cost of one plant step, one FMU against a system of FMUs: ``python -m benchmarks.bench_system``.

One step is what the orchestrator calls per communication step on its plant: ``set_inputs`` + ``do_step`` +
``outputs``. The plants, stepped side by side in interleaved rounds (``--round`` steps of each in turn,
``--rounds`` times, so a noisy neighbour hits all alike), each step timed with ``time.perf_counter_ns``:

- the milliAmpere hull alone (``plant.fmu.FmuPlant``): the compiled C FMU, and the pythonfmu one;
- the shipped system ``milliampere_thrusters_wind`` (``plant.system.SystemPlant``: thrusters and environment
  are pythonfmu FMUs, the hull the compiled one), Gauss-Seidel and Jacobi;
- the same system with a pass-through thruster FMU only (2 components), Gauss-Seidel.

The table gives the median and 10th percentile per step (µs) and the ratio to the C hull alone. Nothing here
asserts a time.

    python -m benchmarks.bench_system [--rounds 10] [--round 200] [--fmu-dir build/fmus]
"""
from __future__ import annotations

import argparse
import math
import statistics
import tempfile
import time
from pathlib import Path

from fmus.params import load_vessel
from plant.fmu import FmuPlant
from plant.system import MasterOptions, SystemPlant

COMMANDS = load_vessel("milliampere").commands


def command(k: int) -> list[float]:
    t = 0.1 * k
    return [450.0 * math.sin(0.3 * t) + 200.0, 300.0 * math.cos(0.2 * t), 500.0 * math.cos(0.15 * t),
            -350.0 * math.sin(0.25 * t)]


def _two_component(fmu_dir: Path, folder: Path) -> Path:
    ns = ('xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
          'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"')
    conns = "".join(f'<ssd:Connection startElement="thrusters" startConnector="{c}" endElement="hull" '
                    f'endConnector="{c}"/>' for c in COMMANDS)
    path = folder / "pass_through.ssd"
    path.write_text(
        f'<?xml version="1.0"?><ssd:SystemStructureDescription version="1.0" name="p" {ns}><ssd:System name="p">'
        f'<ssd:Elements><ssd:Component name="thrusters" source="{fmu_dir / "MilliAmpereThrusters.fmu"}"/>'
        f'<ssd:Component name="hull" source="{fmu_dir / "native" / "MilliAmpere.fmu"}"/></ssd:Elements>'
        f"<ssd:Connections>{conns}</ssd:Connections></ssd:System></ssd:SystemStructureDescription>")
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=10)
    ap.add_argument("--round", type=int, default=200)
    ap.add_argument("--fmu-dir", type=Path, default=Path("build/fmus"))
    args = ap.parse_args(argv)
    d = args.fmu_dir
    ports = {**{c: f"thrusters.{c}_cmd" for c in COMMANDS}, "current_speed": "env.current_speed_base",
             "current_direction": "env.current_direction_base"}
    system = d / "systems" / "milliampere_thrusters_wind.ssp"
    with tempfile.TemporaryDirectory() as tmp:
        two = _two_component(d, Path(tmp))
        plants = {
            "hull alone, C FMU": FmuPlant(d / "native" / "MilliAmpere.fmu", COMMANDS),
            "hull alone, pythonfmu": FmuPlant(d / "MilliAmpere.fmu", COMMANDS),
            "thrusters + hull (2 FMUs), Gauss-Seidel": SystemPlant(two, COMMANDS, ports=ports,
                                                                  master=MasterOptions("gauss-seidel")),
            "thrusters + env + hull (3 FMUs), Gauss-Seidel": SystemPlant(system, COMMANDS, ports=ports,
                                                                        master=MasterOptions("gauss-seidel")),
            "thrusters + env + hull (3 FMUs), Jacobi": SystemPlant(system, COMMANDS, ports=ports,
                                                                  master=MasterOptions("jacobi")),
        }
        times: dict[str, list[int]] = {name: [] for name in plants}
        steps = dict.fromkeys(plants, 0)
        try:
            for p in plants.values():
                p.setup({"x0": 40.0, "y0": 20.0, "psi0": 0.4})
            for _ in range(args.rounds):
                for name, p in plants.items():
                    for _ in range(args.round):
                        k = steps[name]
                        u = command(k)
                        t0 = time.perf_counter_ns()
                        p.set_inputs(u)
                        p.do_step(0.1 * k, 0.1)
                        p.outputs()
                        times[name].append(time.perf_counter_ns() - t0)
                        steps[name] = k + 1
        finally:
            for p in plants.values():
                p.close()
    base = statistics.median(times["hull alone, C FMU"])
    print(f"{'plant':48s} {'median µs':>10s} {'p10 µs':>8s} {'× C hull':>9s}")
    for name, ts in times.items():
        med = statistics.median(ts)
        p10 = sorted(ts)[len(ts) // 10]
        print(f"{name:48s} {med / 1e3:10.1f} {p10 / 1e3:8.1f} {med / base:9.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
