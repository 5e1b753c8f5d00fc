"""Input limits (issue 12, part 5), each against the real code path: payload size and nesting depth in the codec,
scenario size and count limits, the orchestrator's handling of bad commands, the shared-library check before
an FMU is loaded."""
from __future__ import annotations

import ctypes.util
import json
import logging
import math
import shutil
import struct
import time
from pathlib import Path

import pytest

from messages.codec import (MAX_DEPTH, MAX_MESSAGE_BYTES, MAX_RUN_INFO_BYTES, decode, encode, safe_decode,
                            size_limit)
from messages.errors import MessageError, ScenarioError
from messages.scenario import (MAX_HARBOR_VERTICES, MAX_OBSTACLE_VERTICES, MAX_OBSTACLES, MAX_PATH_POINTS,
                               MAX_SCENARIO_FILE_BYTES, load_scenario, scenario_from_dict, scenario_to_dict)
from messages.types import MESSAGE_TYPES, Event, Plan, RunInfo, ThrusterCommand, VesselState

ROOT = Path(__file__).resolve().parents[2]
HOLD = ROOT / "scenarios" / "milliampere_station_keeping.toml"
KEY = "berth/r1/command"


def _wire(cls, **fields) -> dict:
    return {"schema": 1, "type": cls.TYPE, **fields}


def _nested(depth: int, leaf=1.0, kind: str = "list"):
    v = leaf
    for _ in range(depth):
        v = [v] if kind == "list" else {"a": v}
    return v


# -- A: the codec --------------------------------------------------------------------------------------------

def test_the_size_limits_are_named_and_documented():
    assert MAX_MESSAGE_BYTES == 1 << 20 and MAX_RUN_INFO_BYTES == 32 << 20 and MAX_DEPTH == 64
    assert size_limit(Plan) == size_limit(VesselState) == size_limit(ThrusterCommand) == MAX_MESSAGE_BYTES
    assert size_limit(RunInfo) == MAX_RUN_INFO_BYTES
    import messages.codec as codec

    for name in ("MAX_MESSAGE_BYTES", "MAX_RUN_INFO_BYTES", "MAX_DEPTH", "MAX_SEGMENT_BYTES"):
        assert name in codec.__all__


def test_a_payload_over_the_limit_is_refused_before_it_is_parsed():
    ok = encode(Event(step=0, t=0.0, kind="info", source="x", message="m" * (MAX_MESSAGE_BYTES - 200)))
    assert len(ok) <= MAX_MESSAGE_BYTES and decode(ok, Event, "k").kind == "info"
    big = encode(Event(step=0, t=0.0, kind="info", source="x", message="m" * MAX_MESSAGE_BYTES))
    with pytest.raises(MessageError, match=rf"payload of {len(big)} bytes is over the limit of {MAX_MESSAGE_BYTES} "
                                           r"bytes for 'event' messages"):
        decode(big, Event, "berth/r1/event")
    junk = b"[" * (50 << 20)  # 50 MB: refused by its length, never parsed
    t0 = time.perf_counter()
    with pytest.raises(MessageError, match="over the limit"):
        decode(junk, ThrusterCommand, KEY)
    assert time.perf_counter() - t0 < 0.05


def test_the_scenario_message_has_room_for_a_scenario_at_every_limit():
    big = RunInfo(step=0, t=0.0, run="r1", pace="lockstep",
                  scenario={"pad": "x" * (4 * MAX_MESSAGE_BYTES)})
    payload = encode(big)
    assert MAX_MESSAGE_BYTES < len(payload) < MAX_RUN_INFO_BYTES
    assert decode(payload, RunInfo, "berth/r1/scenario").scenario["pad"] == big.scenario["pad"]
    with pytest.raises(MessageError, match="over the limit"):
        decode(b" " * (MAX_RUN_INFO_BYTES + 1), RunInfo, "berth/r1/scenario")


@pytest.mark.parametrize("kind", ["list", "object"])
@pytest.mark.parametrize("cls", list(MESSAGE_TYPES.values()), ids=lambda c: c.TYPE)
def test_a_200000_deep_payload_is_a_message_error_for_every_type(cls, kind):
    # 200,000 levels of lists (400 kB); of objects 100,000 (600 kB: 200,000 would be over the size limit)
    payload = (b"[" * 200_000 + b"]" * 200_000) if kind == "list" else (b'{"a":' * 100_000 + b"1" + b"}" * 100_000)
    with pytest.raises(MessageError, match=f"nested deeper than {MAX_DEPTH}") as info:
        decode(payload, cls, KEY)
    assert info.value.key == KEY and not isinstance(info.value.__cause__, RecursionError)


def test_safe_decode_logs_one_line_naming_the_key_and_drops_it(caplog):
    with caplog.at_level(logging.ERROR, logger="berth.messages"):
        assert safe_decode(b"[" * 200_000 + b"]" * 200_000, ThrusterCommand, KEY) is None
    assert len(caplog.records) == 1
    line = caplog.records[0].getMessage()
    assert "\n" not in line and KEY in line and f"nested deeper than {MAX_DEPTH}" in line
    assert caplog.records[0].exc_info is None  # no traceback


_PLAN = dict(step=0, t=0.0, plan_id=1, method="A", status="ok", success=True, times=[0.0, 1.0],
             eta=[[0.0, 0.0, 0.0]] * 2, nu=[[0.0, 0.0, 0.0]] * 2, tau=[[0.0, 0.0, 0.0]], commands=[[0.0]])


@pytest.mark.parametrize("cls, field, extra", [
    (Event, "data", dict(step=0, t=0.0, kind="info", source="x")),
    (Plan, "stats", _PLAN),
    (RunInfo, "scenario", dict(step=0, t=0.0, run="r1", pace="lockstep")),
], ids=["event.data", "plan.stats", "run.scenario"])
def test_free_form_fields_nest_at_most_max_depth_levels(cls, field, extra):
    # the message object is level 1, so its field's value may nest MAX_DEPTH - 1 levels
    ok = json.dumps(_wire(cls, **extra, **{field: _nested(MAX_DEPTH - 1, kind="object")}))
    assert decode(ok, cls, "k") is not None
    for kind in ("object", "list"):
        value = _nested(MAX_DEPTH, kind="object") if kind == "object" else {"a": _nested(MAX_DEPTH - 1)}
        deep = json.dumps(_wire(cls, **extra, **{field: value}))
        with pytest.raises(MessageError, match=f"field '{field}' is nested deeper than {MAX_DEPTH}"):
            decode(deep, cls, "k")
    # deeper still, to just below the parser's own recursion guard
    deeper = json.dumps(_wire(cls, **extra, **{field: {"a": _nested(800)}}))
    with pytest.raises(MessageError, match=f"nested deeper than {MAX_DEPTH}"):
        decode(deeper, cls, "k")


def test_typed_fields_take_no_nesting_beyond_their_type():
    cmd = json.dumps(_wire(ThrusterCommand, step=1, t=0.1, values={"fx1": _nested(500)}))
    with pytest.raises(MessageError, match="'values.fx1' must be a number"):
        decode(cmd, ThrusterCommand, KEY)
    plan = json.dumps(_wire(Plan, **dict(_PLAN, times=_nested(200))))
    with pytest.raises(MessageError, match="'times'"):
        decode(plan, Plan, "k")


def test_the_shipped_messages_still_decode(tmp_path):
    sc = load_scenario(ROOT / "scenarios" / "milliampere_partial_map.toml")
    info = RunInfo(step=0, t=0.0, run="r1", pace="lockstep", scenario=scenario_to_dict(sc))
    assert decode(encode(info), RunInfo, "k") == info
    cmd = ThrusterCommand(step=3, t=0.3, values={"fx1": 1.0, "fy1": -2.5, "fx2": 0.0, "fy2": 1e-300})
    assert decode(encode(cmd), ThrusterCommand, KEY) == cmd


# -- B: the scenario limits ----------------------------------------------------------------------------------

def _circle(n, cx=60.0, cy=35.0, r=1000.0):
    return [[cx + r * math.cos(2 * math.pi * i / n), cy + r * math.sin(2 * math.pi * i / n)] for i in range(n)]


@pytest.fixture(scope="module")
def base() -> dict:
    return scenario_to_dict(load_scenario(HOLD))


def test_a_scenario_file_over_1_mib_is_refused_before_it_is_parsed(tmp_path):
    f = tmp_path / "huge.toml"
    text = HOLD.read_text()
    f.write_text(text + "#" * (MAX_SCENARIO_FILE_BYTES - len(text.encode()) + 1) + "\n")
    t0 = time.perf_counter()
    with pytest.raises(ScenarioError) as info:
        load_scenario(f)
    assert time.perf_counter() - t0 < 0.5
    msg = str(info.value)
    assert msg.startswith(f"{f}: the scenario file is {f.stat().st_size:,} bytes")
    assert "1,048,576" in msg and "MAX_SCENARIO_FILE_BYTES" in msg
    f.write_text(text + "#" * (MAX_SCENARIO_FILE_BYTES - len(text.encode()) - 1) + "\n")  # exactly at the limit
    assert f.stat().st_size == MAX_SCENARIO_FILE_BYTES and load_scenario(f).name == load_scenario(HOLD).name


@pytest.mark.parametrize("where, limit, name", [
    ("harbor.polygon", MAX_HARBOR_VERTICES, "MAX_HARBOR_VERTICES"),
    ("obstacles", MAX_OBSTACLES, "MAX_OBSTACLES"),
    ("obstacles[0].polygon", MAX_OBSTACLE_VERTICES, "MAX_OBSTACLE_VERTICES"),
    ("obstacles[0].path", MAX_PATH_POINTS, "MAX_PATH_POINTS"),
])
def test_count_limits_name_the_file_the_key_and_the_limit(base, where, limit, name):
    d = dict(base)
    ob = {"polygon": [[5, 5], [6, 5], [6, 6]], "kind": "moving", "velocity": [0.1, 0.0]}
    if where == "harbor.polygon":
        d["harbor"] = {"polygon": _circle(limit + 1)}
    elif where == "obstacles":
        d["obstacles"] = [ob] * (limit + 1)
    elif where == "obstacles[0].polygon":
        d["obstacles"] = [dict(ob, polygon=_circle(limit + 1, 5, 5, 1))]
    else:
        d["obstacles"] = [dict(ob, velocity=[0, 0], path=[[float(t), 0.0, 0.0] for t in range(limit + 1)])]
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(d, "x.toml")
    assert str(info.value).startswith(f"x.toml: {where} has {limit + 1:,} ")
    assert f"the limit is {limit:,} (messages.scenario.{name})" in str(info.value)


def test_a_million_vertex_harbor_is_refused_at_once(base):
    d = dict(base, harbor={"polygon": [[float(i), 0.0] for i in range(10**6)]})
    t0 = time.perf_counter()
    with pytest.raises(ScenarioError, match=r"harbor.polygon has 1,000,000 vertices; the limit is 2,000"):
        scenario_from_dict(d, "big.toml")
    assert time.perf_counter() - t0 < 0.1  # counted, not converted or validated (it took 100 s and 805 MB)


def test_a_scenario_at_every_limit_validates_and_travels_in_one_message(base):
    d = dict(base, harbor={"polygon": _circle(MAX_HARBOR_VERTICES)})
    obstacles = []
    for i in range(MAX_OBSTACLES):
        ob = {"polygon": _circle(MAX_OBSTACLE_VERTICES, 200 + 30 * (i % 20), -300 + 30 * (i // 20), 5),
              "kind": "known" if i % 2 else "moving"}
        if ob["kind"] == "moving":
            ob["path"] = [[0.1 * k + 0.123456789, 0.0012345678 * k, -0.00123456789 * k] for k in range(MAX_PATH_POINTS)]
        obstacles.append(ob)
    d["obstacles"] = obstacles
    t0 = time.perf_counter()
    sc = scenario_from_dict(d, "limits.toml")
    assert time.perf_counter() - t0 < 5.0
    payload = encode(RunInfo(step=0, t=0.0, run="r1", pace="lockstep", scenario=scenario_to_dict(sc)))
    assert len(payload) < MAX_RUN_INFO_BYTES
    assert scenario_from_dict(decode(payload, RunInfo, "k").scenario, "limits.toml") == sc


def test_unreadable_toml_is_a_scenario_error_not_a_traceback(tmp_path):
    f = tmp_path / "latin1.toml"
    f.write_bytes(HOLD.read_bytes().replace(b'name = "', b'name = "\xe6'))
    with pytest.raises(ScenarioError, match=r"not valid TOML: not UTF-8"):
        load_scenario(f)
    f = tmp_path / "deep.toml"
    f.write_text(HOLD.read_text() + "\n[extra]\nx = " + "[" * 100_000 + "]" * 100_000 + "\n")
    with pytest.raises(ScenarioError, match="nested too deeply"):
        load_scenario(f)
    f = tmp_path / "huge_int.toml"
    f.write_text(HOLD.read_text().replace("step_s = 0.1", "step_s = 1" + "0" * 400))
    with pytest.raises(ScenarioError, match="run.step_s must be a finite number"):
        load_scenario(f)


# -- C: bad commands, in the orchestrator's real run object --------------------------------------------------

@pytest.fixture
def run(tmp_path):
    """The orchestrator's run of the station-keeping scenario with a plant participant that never started
    (``RemotePlant``: the input roles fx1 fy1 fx2 fy2, no process, no bus)."""
    from orchestrator.remote_plant import RemotePlant
    from orchestrator.run import RunOptions, _Run

    sc = load_scenario(HOLD)
    r = _Run(sc, RunOptions(scenario=sc), "unit-run", tmp_path)
    r.plant = RemotePlant(sc, tmp_path / "plant.fmu", None)
    yield r
    r.journal.close()
    r.recorder.close()


def _cmd(step, **values):
    full = {"fx1": 10.0, "fy1": 0.0, "fx2": -10.0, "fy2": 0.0}
    return ThrusterCommand(step=step, t=step * 0.1, values={**full, **values})


def _bad_events(r):
    return [e for e in r.events if e["kind"] == "bad_message"]


def test_a_command_to_apply_is_returned(run):
    assert run._handle(("command", _cmd(5)), awaited=5) == _cmd(5)
    assert not _bad_events(run) and not run.ignored.counts


@pytest.mark.parametrize("cmd, reason, text", [
    (ThrusterCommand(step=5, t=0.5, values={"fx1": 1.0, "fy1": 0.0, "fx2": 0.0}), "incomplete",
     "the command for step 5 lacks fy2"),
    (_cmd(5, fx9=1.0), "unknown_roles", "has unknown role(s) fx9 (the plant's inputs: fx1, fy1, fx2, fy2)"),
    (_cmd(5, fx2=float("nan")), "non_finite", "is not finite in fx2"),
    (_cmd(7), "wrong_step", "a command for step 7: the awaited step is 5"),
    (_cmd(10**6), "wrong_step", "a command for step 1000000: the awaited step is 5"),
], ids=["incomplete", "unknown_roles", "non_finite", "future_step", "far_future_step"])
def test_a_bad_command_is_ignored_logged_and_recorded_once(run, caplog, cmd, reason, text):
    with caplog.at_level(logging.WARNING, logger="berth.orchestrator"):
        assert run._handle(("command", cmd), awaited=5) is None
        assert run._handle(("command", cmd), awaited=5) is None
    lines = [r.getMessage() for r in caplog.records if "ignored a command" in r.getMessage()]
    assert len(lines) == 2 and all(line.startswith(f"ignored a command ({reason}): ") and text in line
                                   for line in lines), lines
    (ev,) = _bad_events(run)
    assert ev["data"]["reason"] == reason and ev["data"]["key"] == "command" and text in ev["message"]
    assert run.ignored.counts == {reason: 2}


def test_a_repeat_of_an_applied_command_is_silent_and_a_different_one_is_not(run, caplog):
    first = _cmd(0)
    assert run._handle(("command", first), awaited=0) is first
    run.series.u.append(run.command_vector(first))  # as the loop does when it applies it
    with caplog.at_level(logging.WARNING, logger="berth.orchestrator"):
        # the controller answers the re-sent state 0 again, while the orchestrator waits for step 1
        assert run._handle(("command", _cmd(0)), awaited=1) is None
        assert run._handle(("command", _cmd(0))) is None  # between control instants: nothing awaited
        assert not caplog.records and not _bad_events(run)
        assert run._handle(("command", _cmd(0, fx1=999.0)), awaited=1) is None
    assert run.ignored.counts == {"wrong_step": 1}
    assert "step 0 was applied with other values" in _bad_events(run)[0]["message"]


def test_realtime_takes_any_present_or_past_step_and_ignores_the_future(tmp_path):
    from orchestrator.remote_plant import RemotePlant
    from orchestrator.run import RunOptions, _Run

    sc = load_scenario(HOLD)
    r = _Run(sc, RunOptions(scenario=sc, pace="realtime"), "unit-rt", tmp_path)
    r.plant = RemotePlant(sc, tmp_path / "plant.fmu", None)
    try:
        r.k = 8
        assert r._handle(("command", _cmd(8)), awaited=8) is not None
        assert r._handle(("command", _cmd(3)), awaited=8) is not None  # stale: the loop keeps the newest
        assert r._handle(("command", _cmd(9)), awaited=8) is None
        assert r.ignored.counts == {"wrong_step": 1}
        assert "the run is at step 8" in _bad_events(r)[0]["message"]
    finally:
        r.journal.close()
        r.recorder.close()


def test_ignored_commands_are_logged_with_a_rate_limit_and_counted_at_the_end(run, caplog):
    from orchestrator.run import IGNORED_LOG_EVERY, IGNORED_LOG_FIRST

    incomplete = ThrusterCommand(step=2, t=0.2, values={"fx1": 1.0})
    with caplog.at_level(logging.WARNING, logger="berth.orchestrator"):
        for _ in range(250):
            assert run._handle(("command", incomplete), awaited=2) is None
        run._handle(("command", _cmd(40)), awaited=2)
        run.ignored.final()
    lines = [r.getMessage() for r in caplog.records]
    full = [line for line in lines if line.startswith("ignored a command (incomplete)")]
    counts = [line for line in lines if line.startswith("ignored ") and "commands (incomplete) so far" in line]
    assert len(full) == IGNORED_LOG_FIRST and "further ones are counted" in full[-1]
    assert [line.split()[1] for line in counts] == [str(n) for n in range(IGNORED_LOG_EVERY, 251, IGNORED_LOG_EVERY)]
    assert lines[-1] == "ignored commands during the run: 250 incomplete, 1 wrong_step"
    events = _bad_events(run)
    assert [e["data"]["reason"] for e in events] == ["incomplete", "wrong_step"]
    assert [e["data"]["count"] for e in events] == [250, 1]  # brought up to date for the summary
    journal = [json.loads(line) for line in (run.out / "events.jsonl").read_text().splitlines()]
    assert [e["kind"] for e in journal] == ["bad_message", "bad_message"]


# -- D: the shared library is checked before it is loaded ----------------------------------------------------

@pytest.fixture(scope="module")
def elf() -> Path:
    path = ctypes.util.find_library("m")
    for d in ("/lib/x86_64-linux-gnu", "/usr/lib/x86_64-linux-gnu", "/lib64", "/usr/lib64", "/lib", "/usr/lib"):
        if path and (Path(d) / path).is_file():
            return Path(d) / path
    pytest.skip("no libm shared library to copy")


def test_a_sound_library_passes_and_broken_ones_say_why(elf, tmp_path):
    from plant.fmu import library_problem

    good = tmp_path / "good.so"
    shutil.copy(elf, good)
    assert library_problem(good) is None
    data = good.read_bytes()
    cut = tmp_path / "cut.so"
    cut.write_bytes(data[: len(data) // 2])
    assert library_problem(cut).startswith("truncated: ")
    cut.write_bytes(data[:100])
    assert "truncated: its program headers end at byte" in library_problem(cut)
    cut.write_bytes(data[:20])
    assert "not a valid ELF file (20 bytes" in library_problem(cut)
    # a library without section headers (as `sstrip` leaves it), cut inside a loaded segment
    raw = bytearray(data)
    struct.pack_into("<Q", raw, 40, 0)  # e_shoff
    struct.pack_into("<H", raw, 60, 0)  # e_shnum
    cut.write_bytes(bytes(raw[: len(raw) // 2]))
    assert "truncated: segment" in library_problem(cut) and f"the file has {len(raw) // 2}" in library_problem(cut)
    garbage = tmp_path / "garbage.so"
    garbage.write_bytes(b"not a library")
    assert library_problem(garbage) is None  # not ELF: the loader's own message says what it is


def test_a_missing_library_lists_the_platforms_the_fmu_has(tmp_path):
    from plant.fmu import library_problem

    (tmp_path / "binaries" / "win64").mkdir(parents=True)
    (tmp_path / "binaries" / "darwin64").mkdir()
    problem = library_problem(tmp_path / "binaries" / "linux64" / "Vessel.so", tmp_path)
    assert problem == ("the FMU has no binary for this platform (no linux64/Vessel.so; it has binaries for: "
                       "darwin64, win64)")

