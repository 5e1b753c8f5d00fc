"""Per-step hot path of a lockstep run, measured piece by piece: ``python -m benchmarks.bench_step``.

Every lockstep step the orchestrator encodes a ``VesselState`` and publishes it, the controller decodes it,
runs ``DPController.step`` (reference, control law, thrust allocation) and encodes a ``ThrusterCommand``, which
the orchestrator decodes. This measures those pieces side by side in one process, with
``time.perf_counter`` over many repetitions: each case is called in batches of ``n`` calls (``n`` chosen so a
batch takes about ``--batch-ms``), ``--batches`` batches are timed, and the table gives the median (and the
minimum) of the per-call time over the batches, in microseconds. Medians, because the machine is shared.

``--json PATH`` writes the figures; ``--baseline PATH`` (such a file from an earlier run, e.g. before a change)
adds the baseline's median and the ratio to the table. Nothing here asserts a time.
"""
from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from controller.allocation import make_allocator
from controller.dp import DPController, default_gains
from controller.reference import PoseReference, Reference, TrajectoryReference
from fmus.params import load_vessel
from messages.codec import decode, encode
from messages.types import Plan, ThrusterCommand, VesselState

__all__ = ["Case", "Timing", "cases", "measure", "main"]

KEY = "berth/bench/state"


@dataclass(frozen=True)
class Case:
    group: str
    name: str
    fn: Callable[[], object]
    note: str = ""


@dataclass(frozen=True)
class Timing:
    group: str
    name: str
    median_us: float
    min_us: float
    calls_per_batch: int
    batches: int
    note: str = ""


def measure(fn: Callable[[], object], batches: int = 25, batch_s: float = 0.005) -> tuple[float, float, int]:
    """(median, min) seconds per call of ``fn`` over ``batches`` batches of n calls, and n."""
    for _ in range(3):  # warm caches and lazy imports
        fn()
    n = 1
    while True:
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        elapsed = time.perf_counter() - t0
        if elapsed >= batch_s or n >= 1 << 20:
            break
        n = max(2 * n, int(n * batch_s / max(elapsed, 1e-9) * 1.1))
    per_call = []
    for _ in range(batches):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        per_call.append((time.perf_counter() - t0) / n)
    return statistics.median(per_call), min(per_call), n


# -- the messages of one step --------------------------------------------------------------------------------

def _state() -> VesselState:
    return VesselState(step=1234, t=123.4, eta=(50.01234567891234, 27.98765432198765, 0.012345678912345678),
                       nu=(0.0123456789123456, -0.00456789123456789, 0.000789123456789123))


def _state_extras() -> VesselState:
    return VesselState(step=1234, t=123.4, eta=(50.01234567891234, 27.98765432198765, 0.012345678912345678),
                       nu=(0.0123456789123456, -0.00456789123456789, 0.000789123456789123),
                       extras={"alpha1_actual": 1.2345678912345678, "alpha2_actual": -0.9876543219876543})


def _command() -> ThrusterCommand:
    return ThrusterCommand(step=1234, t=123.4,
                           values={"fx1": 123.45678912345678, "fy1": -45.678912345678912,
                                   "fx2": 120.98765432198765, "fy2": 44.321987654321987},
                           source="dp", tau=(244.44444444444443, -1.3569248269, 162.12345678912345))


def _plan(k: int = 61) -> Plan:
    rng = np.random.default_rng(7)
    return Plan(step=300, t=30.0, plan_id=4, method="direct", status="Solve_Succeeded", success=True,
                times=np.linspace(30.0, 150.0, k), eta=rng.normal(size=(k, 3)), nu=rng.normal(size=(k, 3)),
                tau=rng.normal(size=(k - 1, 3)) * 100.0, commands=rng.normal(size=(k - 1, 4)) * 100.0,
                command_names=("fx1", "fy1", "fx2", "fy2"), eta0=(1.0, 2.0, 0.5), nu0=(0.1, 0.0, 0.0),
                goal=(5.0, 6.0, 3.1), stats={"solve_time_s": 0.05, "iterations": 12, "linear_solver": "mumps"})


def _codec_cases() -> list[Case]:
    out = []
    for name, msg in (("VesselState", _state()), ("VesselState+extras", _state_extras()),
                      ("ThrusterCommand", _command()), ("Plan K=61", _plan())):
        payload = encode(msg)
        cls = type(msg)
        out.append(Case("codec", f"encode {name}", lambda m=msg: encode(m), f"{len(payload)} B"))
        out.append(Case("codec", f"decode {name}", lambda p=payload, c=cls: decode(p, c, KEY)))
        out.append(Case("codec", f"round trip {name}", lambda m=msg, c=cls: decode(encode(m), c, KEY)))
    return out


def _auth_cases() -> list[Case]:
    """Signing and checking a sample (messages/auth.py): what every publish and every receipt adds."""
    from messages.auth import RunSecret, Signer

    secret = RunSecret.generate()
    orch, ctrl = Signer(secret, "orchestrator"), Signer(secret, "controller")
    out = []
    for name, msg in (("VesselState", _state()), ("Plan K=61", _plan())):
        payload = encode(msg)
        att = orch.sign(KEY, payload)
        out.append(Case("auth", f"sign {name}", lambda p=payload: orch.sign(KEY, p), f"{len(payload)} B"))
        out.append(Case("auth", f"verify {name}", lambda p=payload, a=att: ctrl.verify(KEY, p, a)))
    return out


# -- controller ----------------------------------------------------------------------------------------------

def _settled(ctrl: DPController, eta, nu, ref: Reference, steps: int = 600) -> None:
    """Run the same step until the controller's state (integral, azimuths) no longer changes."""
    for _ in range(steps):
        ctrl.step(eta, nu, ref)


def _trajectory(k: int = 61) -> TrajectoryReference:
    t = np.linspace(0.0, 60.0, k)
    eta = np.column_stack([40.0 + 0.15 * t, 22.0 + 0.08 * t, 0.52 - 0.008 * t])
    nu = np.tile([0.17, 0.0, -0.008], (k, 1))
    tau = np.tile([40.0, 0.0, -1.0], (k - 1, 1))
    return TrajectoryReference(t, eta, nu, tau_ff=tau)


def _dp_cases() -> list[Case]:
    ma, nc = load_vessel("milliampere"), load_vessel("northern_clipper")
    out = []

    def dp_case(name, params, eta, nu, ref_source, t=10.0):
        ctrl = DPController(params, default_gains(params), 0.1)
        eta, nu = np.asarray(eta, dtype=float), np.asarray(nu, dtype=float)
        ref = ref_source.at(t)
        _settled(ctrl, eta, nu, ref)
        sat = ctrl.step(eta, nu, ref).saturated
        out.append(Case("dp", f"DPController.step {name}", lambda: ctrl.step(eta, nu, ref),
                        "saturated" if sat else "unsaturated"))
        out.append(Case("dp", f"ref.at + step {name}", lambda: ctrl.step(eta, nu, ref_source.at(t))))

    target = PoseReference([50.0, 28.0, 0.0])
    dp_case("milliAmpere near target", ma, [50.05, 27.97, 0.01], [0.01, -0.005, 0.001], target)
    dp_case("milliAmpere 11 m off", ma, [40.0, 22.0, 0.52], [0.0, 0.0, 0.0], target)
    traj = _trajectory()
    dp_case("milliAmpere on a trajectory", ma, [43.05, 23.58, 0.44], [0.17, 0.01, -0.008], traj, t=20.05)
    origin = PoseReference([0.0, 0.0, 0.0])
    dp_case("Clipper near target", nc, [0.3, -0.2, 0.01], [0.0, 0.0, 0.0], origin)
    dp_case("Clipper 30 m off", nc, [-30.0, 10.0, 0.6], [0.0, 0.0, 0.0], origin)
    return out


def _allocation_cases() -> list[Case]:
    ma, nc = load_vessel("milliampere"), load_vessel("northern_clipper")
    out = []

    def alloc_case(name, params, tau):
        alloc = make_allocator(params, 0.1)
        tau = np.asarray(tau, dtype=float)
        for _ in range(600):  # azimuths settled
            alloc.allocate(tau)
        sat = alloc.allocate(tau).saturated
        out.append(Case("allocation", f"allocate {name}", lambda: alloc.allocate(tau),
                        "saturated" if sat else "unsaturated"))

    alloc_case("milliAmpere feasible", ma, [300.0, 100.0, 150.0])
    alloc_case("milliAmpere infeasible", ma, [1500.0, 900.0, 1500.0])
    t_max = np.asarray(make_allocator(nc, 0.1).tau_max)
    alloc_case("Clipper feasible", nc, 0.1 * t_max * np.array([1.0, 0.3, -0.2]))
    alloc_case("Clipper infeasible", nc, 1.5 * t_max * np.array([0.2, 1.0, -1.0]))
    return out


def _reference_cases() -> list[Case]:
    traj = _trajectory()
    pose = PoseReference([50.0, 28.0, 0.0])
    return [
        Case("reference", "PoseReference.at", lambda: pose.at(10.0)),
        Case("reference", "TrajectoryReference.at K=61", lambda: traj.at(20.05)),
        Case("reference", "Reference.from_body", lambda: Reference.from_body([1.0, 2.0, 0.3], [0.2, 0.0, 0.01])),
    ]


def _step_cases() -> list[Case]:
    """One whole lockstep step minus Zenoh: orchestrator and controller sides as in the processes."""
    ma = load_vessel("milliampere")
    ctrl = DPController(ma, default_gains(ma), 0.1)
    ref_source = PoseReference([50.0, 28.0, 0.0])
    st = _state()
    _settled(ctrl, np.asarray(st.eta), np.asarray(st.nu), ref_source.at(st.t))
    state_bytes = encode(st)

    def controller_side() -> bytes:  # controller.process.ControllerLoop.on_state, without recording
        s = decode(state_bytes, VesselState, KEY)
        o = ctrl.step(np.asarray(s.eta), np.asarray(s.nu), ref_source.at(s.t))
        cmd = ThrusterCommand(step=s.step, t=s.t, values={k: float(v) for k, v in o.commands.items()},
                              source="dp", tau=tuple(float(x) for x in o.tau_achieved))
        return encode(cmd)

    cmd_bytes = controller_side()

    def orchestrator_side() -> None:
        encode(st)
        decode(cmd_bytes, ThrusterCommand, KEY)

    return [
        Case("step", "controller: decode + step + encode", controller_side, "milliAmpere near target"),
        Case("step", "orchestrator: encode + decode", orchestrator_side),
        Case("step", "both sides", lambda: (orchestrator_side(), controller_side())),
    ]


def cases() -> list[Case]:
    return _codec_cases() + _auth_cases() + _dp_cases() + _allocation_cases() + _reference_cases() + _step_cases()


# -- report --------------------------------------------------------------------------------------------------

def _table(timings: list[Timing], baseline: dict[str, float] | None) -> str:
    head = ["case", "median us", "min us", "calls"]
    if baseline is not None:
        head += ["baseline us", "speed-up"]
    head.append("note")
    rows = []
    group = None
    for r in timings:
        if r.group != group:
            rows.append(None)
            group = r.group
        row = [f"[{r.group}] {r.name}", f"{r.median_us:.1f}", f"{r.min_us:.1f}", str(r.calls_per_batch)]
        if baseline is not None:
            b = baseline.get(f"{r.group}/{r.name}")
            row += ["-", "-"] if b is None else [f"{b:.1f}", f"{b / r.median_us:.2f}x"]
        row.append(r.note)
        rows.append(row)
    width = [max(len(head[i]), *(len(r[i]) for r in rows if r)) for i in range(len(head))]

    def fmt(row):
        return "  ".join(c.ljust(w) if i in (0, len(row) - 1) else c.rjust(w) for i, (c, w) in enumerate(zip(row, width)))

    lines = [fmt(head)]
    for r in rows:
        lines.append("-" * len(lines[0]) if r is None else fmt(r))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_step", description=__doc__.split("\n")[0])
    ap.add_argument("--batches", type=int, default=25, help="timed batches per case (default 25)")
    ap.add_argument("--batch-ms", type=float, default=5.0, help="target wall time of one batch (default 5 ms)")
    ap.add_argument("--only", default="", help="run only the cases whose name contains this text")
    ap.add_argument("--json", metavar="PATH", help="write the figures to PATH")
    ap.add_argument("--baseline", metavar="PATH", help="compare with the figures of an earlier --json run")
    args = ap.parse_args(argv)

    baseline = None
    if args.baseline:
        with open(args.baseline) as fh:
            baseline = {f"{r['group']}/{r['name']}": r["median_us"] for r in json.load(fh)["results"]}
    timings = []
    for c in cases():
        if args.only and args.only.lower() not in f"{c.group}/{c.name}".lower():
            continue
        med, lo, n = measure(c.fn, args.batches, args.batch_ms / 1e3)
        timings.append(Timing(c.group, c.name, med * 1e6, lo * 1e6, n, args.batches, c.note))
    print(f"python {platform.python_version()}, numpy {np.__version__}; per call, median (min) over "
          f"{args.batches} batches of ~{args.batch_ms:g} ms")
    print(_table(timings, baseline))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"python": platform.python_version(), "numpy": np.__version__,
                       "results": [t.__dict__ for t in timings]}, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
