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
