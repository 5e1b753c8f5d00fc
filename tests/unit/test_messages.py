"""The message contract: round trips and rejection of malformed payloads."""
from __future__ import annotations

import json
import logging

import numpy as np
import pytest

from messages.codec import decode, encode, safe_decode
from messages.errors import MessageError
from messages.keys import RunKeys, validate_run_id
from messages.types import (Event, ObstacleTrack, Obstacles, ParticipantInfo, Plan, RunInfo, ThrusterCommand,
                            VesselState)

KEY = "berth/test/state"


def _plan(k=4):
    rng = np.random.default_rng(1)
    return Plan(step=100, t=10.0, plan_id=3, method="direct", status="Solve_Succeeded", success=True,
                times=np.linspace(10, 130, k), eta=rng.normal(size=(k, 3)), nu=rng.normal(size=(k, 3)),
                tau=rng.normal(size=(k - 1, 3)), commands=rng.normal(size=(k - 1, 4)),
                command_names=("fx1", "fy1", "fx2", "fy2"), eta0=(1.0, 2.0, 0.5), nu0=(0.1, 0.0, 0.0),
                goal=(5.0, 6.0, 3.1), stats={"solve_time_s": 0.05, "iterations": 12, "linear_solver": "mumps"})


MESSAGES = [
    VesselState(step=7, t=0.7, eta=(1.5, -2.25, 3.0), nu=(0.1, 1e-17, -0.3), extras={"alpha1_actual": 0.2}),
    ThrusterCommand(step=7, t=0.7, values={"fx1": 12.5, "fy1": -3.0, "fx2": 0.0, "fy2": 1e-9}, source="dp",
                    tau=(1.0, 2.0, 3.0)),
    _plan(),
    Event(step=1, t=0.1, kind="solve_failed", source="planner", message="Infeasible", data={"iterations": 30}),
    ParticipantInfo(step=0, t=0.0, role="controller", pid=1234, host="h1"),
    RunInfo(step=0, t=0.0, run="r1", pace="lockstep", scenario={"name": "x", "vessel": {"model": "milliampere"}}),
    Obstacles(step=5, t=0.5, tracks=(ObstacleTrack(step=5, t=0.5, id=2, polygon=np.array([[0, 0], [1, 0], [1, 1.0]]),
                                                   velocity=(1.0, 0.0), kind="moving"),)),
]


@pytest.mark.parametrize("msg", MESSAGES, ids=lambda m: m.TYPE)
def test_round_trip_is_exact(msg):
    back = decode(encode(msg), type(msg), KEY)
    assert back == msg
    assert type(back) is type(msg)


def test_float64_survives_bit_for_bit():
    x = 0.1 + 0.2  # not representable in a short decimal
    st = VesselState(step=1, t=x, eta=(x, np.nextafter(1.0, 2.0), -x), nu=(0.0, 0.0, 0.0))
    back = decode(encode(st), VesselState, KEY)
    assert back.t == x and back.eta[1] == np.nextafter(1.0, 2.0)


def _wire(**changes):
    d = json.loads(encode(MESSAGES[0]))
    d.update(changes)
    return json.dumps(d).encode()


@pytest.mark.parametrize(
    "payload, fragment",
    [
        (_wire(schema=2), "schema version 2"),
        (_wire(type="command"), "message type 'command'"),
        (_wire(extra_field=1), "unknown field(s) extra_field"),
        (_wire(eta=[1.0, 2.0]), "'eta' must have 3 elements"),
        (_wire(step=1.5), "'step' must be an integer"),
        (_wire(step=True), "'step' must be an integer"),
        (_wire(t="0.7"), "'t' must be a number"),
        (b'{"schema":1,"type":"state","step":1,"t":NaN,"eta":[0,0,0],"nu":[0,0,0]}', "non-finite"),
        (b'{"schema":1,"type":"state","step":1,"t":1e999,"eta":[0,0,0],"nu":[0,0,0]}', "not finite"),
        (b'{"schema":1,"type":"state","step":1,"eta":[0,0,0],"nu":[0,0,0]}', "missing field 't'"),
        (b"\xff\xfe", "not valid JSON"),
        (b"[1, 2]", "expected a JSON object"),
    ],
)
def test_bad_state_is_rejected_naming_the_key(payload, fragment):
    with pytest.raises(MessageError) as err:
        decode(payload, VesselState, KEY)
    assert KEY in str(err.value)
    assert fragment in str(err.value)


def test_plan_array_shapes_are_checked():
    d = json.loads(encode(_plan()))
    d["eta"] = [[0.0, 1.0]] * 4
    with pytest.raises(MessageError, match=r"'eta' has shape \(4, 2\), expected \(K, 3\)"):
        decode(json.dumps(d), Plan, "berth/x/plan")
    d = json.loads(encode(_plan()))
    d["nu"][2][1] = "__X__"
    with pytest.raises(MessageError, match="'nu' holds NaN or infinity"):
        decode(json.dumps(d).replace('"__X__"', "1e999"), Plan, "berth/x/plan")


def test_encoding_refuses_nan():
    with pytest.raises(MessageError, match="NaN or infinity"):
        encode(VesselState(step=1, t=float("nan"), eta=(0.0, 0.0, 0.0), nu=(0.0, 0.0, 0.0)))


def test_safe_decode_logs_and_returns_none(caplog):
    with caplog.at_level(logging.ERROR):
        assert safe_decode(b"garbage", VesselState, KEY) is None
    assert KEY in caplog.text


def test_decoded_arrays_are_read_only():
    back = decode(encode(_plan()), Plan, KEY)
    with pytest.raises(ValueError):
        back.eta[0, 0] = 1.0


def test_keys_are_namespaced_by_run():
    k = RunKeys("run-1")
    assert k.state == "berth/run-1/state"
    assert k.alive("controller") == "berth/run-1/alive/controller"
    assert RunKeys.last_chunk(k.rrd("planner")) == "planner"
    for bad in ("a/b", "", "x*", "a b", "x" * 65):
        with pytest.raises(ValueError, match="run id"):
            validate_run_id(bad)


# -- Bus.inbox: the per-step receive path ---------------------------------------------------------------------

@pytest.fixture()
def run_buses():
    """An orchestrator session (router, with the run's login and access control) and a controller client of it,
    as ``berth run`` opens them."""
    from messages.auth import RunSecret
    from messages.bus import Bus, ZenohOptions, free_tcp_endpoint

    secret, endpoint = RunSecret.generate(), free_tcp_endpoint()
    orch = Bus.open(ZenohOptions(listen=(endpoint,)), "inbox-test", role="orchestrator", secret=secret)
    ctrl = Bus.open(ZenohOptions(connect=(endpoint,)), "inbox-test", role="controller", secret=secret)
    try:
        yield orch, ctrl
    finally:
        ctrl.close()
        orch.close()


def _get_within(box, seconds: float = 10.0):
    """The next message of ``box``, looping over wake-ups (as every caller does) for at most ``seconds``."""
    import queue
    import time

    end = time.monotonic() + seconds
    while time.monotonic() < end:
        try:
            return box.get(timeout=0.5)
        except queue.Empty:
            continue
    raise AssertionError(f"nothing arrived on {box.key} within {seconds} s")


def test_inbox_takes_signed_valid_messages_only_and_logs_the_rest(run_buses, caplog):
    import queue

    from messages.codec import encode as enc

    orch, ctrl = run_buses
    box = orch.inbox(orch.keys.command, ThrusterCommand)
    cmd = MESSAGES[1]
    import time
    time.sleep(0.3)  # the subscription reaches the client
    with caplog.at_level(logging.WARNING):
        ctrl.session.put(ctrl.keys.command, enc(cmd))  # unsigned
        ctrl.session.put(ctrl.keys.command, enc(cmd), attachment=b"\x01\x0acontroller" + b"\x00" * 16)  # bad MAC
        ctrl.put_bytes(ctrl.keys.command, b'{"schema": 1, "type": "command", "step": "seven"}')  # signed, malformed
        ctrl.publish(ctrl.keys.command, cmd)
        assert _get_within(box) == cmd
    with pytest.raises(queue.Empty):
        box.get_nowait()
    assert "no Berth signature" in caplog.text
    assert "bad signature (claims to be 'controller')" in caplog.text
    assert "field 'step' must be an integer" in caplog.text


def test_inbox_keeps_order_and_reads_like_a_queue(run_buses):
    import queue

    orch, ctrl = run_buses
    box = ctrl.inbox(ctrl.keys.state, VesselState)
    import time
    time.sleep(0.3)
    sent = [VesselState(step=k, t=0.1 * k, eta=(float(k), 0.0, 0.0), nu=(0.0, 0.0, 0.0)) for k in range(50)]
    for st in sent:
        orch.publish(orch.keys.state, st)
    got = [_get_within(box) for _ in sent]
    assert got == sent
    with pytest.raises(queue.Empty):
        box.get(block=False)


def _empty_within(get, seconds: float) -> float:
    """Call ``get`` on a thread; assert it raised ``queue.Empty`` within ``seconds`` (a wait that is never ended
    fails here instead of hanging the suite); the seconds it took."""
    import queue
    import threading
    import time

    out: dict = {}

    def call() -> None:
        t0 = time.monotonic()
        try:
            get()
            out["result"] = "returned a message"
        except queue.Empty:
            out["result"] = "empty"
        out["s"] = time.monotonic() - t0

    th = threading.Thread(target=call, daemon=True)
    th.start()
    th.join(seconds)
    assert out.get("result") == "empty", f"the wait did not end with queue.Empty within {seconds} s: {out}"
    return out["s"]


@pytest.mark.serial
def test_inbox_timeouts_wake_ups_and_close_end_a_wait(run_buses):
    import threading

    from messages.bus import WAKE_TICK_S

    orch, _ = run_buses
    box = orch.inbox(orch.keys.command, ThrusterCommand)
    waited = _empty_within(lambda: box.get(timeout=0.3), 5.0)  # recv has no timeout: the waker ends it
    assert 0.3 <= waited < 0.3 + WAKE_TICK_S + 1.0, waited
    threading.Timer(0.2, box.wake).start()  # e.g. a loss in the orchestrator's mail
    _empty_within(lambda: box.get(timeout=60), 5.0)
    threading.Timer(0.2, box.undeclare).start()  # the bus closing under a reader that waits for ever
    _empty_within(box.get, 5.0)
    _empty_within(lambda: box.get(timeout=0.1), 5.0)  # and after
