"""A run obeys only its own participants: rogue Zenoh peers on the run's endpoint, with and without the run's
Zenoh login, try to steer it; the run's trajectory stays bit-identical to a clean run and every attempt is
logged. Also: the secret file's rules, participants started by hand, and mutual TLS."""
from __future__ import annotations

import json
import os
import subprocess
import threading
import time
from pathlib import Path

import pytest
import zenoh

import berth
from messages.auth import RunSecret, Signer
from messages.bus import ZenohOptions, free_tcp_endpoint, zenoh_config
from messages.codec import encode
from messages.keys import RunKeys
from messages.types import Event, ThrusterCommand

from _berth import ROOT, berth as berth_cli, berth_popen, wait_for_text

pytestmark = [pytest.mark.integration, pytest.mark.serial]

DOCK = ROOT / "scenarios" / "milliampere_open_harbor.toml"
SIM_S = 25.0
"""Sim time of each run: three plans (t = 0, 10, 20 s) and 250 commands."""


def _secret_file(tmp_path: Path) -> tuple[RunSecret, Path]:
    secret = RunSecret.generate()
    return secret, secret.write(tmp_path / "secret")


def _run(tmp_path: Path, name: str, fmu_dir: Path, secret_file: Path, endpoint: str, run_id: str):
    return berth.run(DOCK, max_time_s=SIM_S, run_id=run_id, out_dir=tmp_path / name, fmu_dir=fmu_dir,
                     listen=endpoint, zenoh=ZenohOptions(secret_file=str(secret_file)),
                     stdout=tmp_path / f"{name}.console")


class Rogue:
    """A Zenoh session on the run's endpoint that publishes forgeries until stopped.

    login: None (a stranger), or the Zenoh user/password of one of the run's roles without its message keys
    (an insider on the network: a leaked Zenoh password, or a router that bridges the run to another network).
    signer: a Signer of a role that may not publish what it sends (tests the per-role rules).
    """

    def __init__(self, endpoint: str, run: str, login: tuple[str, str, str] | None, signer: Signer | None = None):
        self.keys = RunKeys(run)
        self.session = zenoh.open(zenoh_config(ZenohOptions(connect=(endpoint,)), login))
        self.signer = signer
        self.heard: list[str] = []
        """Keys of the run's own (signed) samples that reached this session; its own puts are unsigned."""
        self._sub = self.session.declare_subscriber(f"{self.keys.prefix}/**", self._hear)
        self.tokens = [self.session.liveliness().declare_token(self.keys.alive(r)) for r in ("controller", "planner")]
        self.sent = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)

    def _hear(self, sample) -> None:
        att = sample.attachment
        if att is not None and att.to_bytes()[2:2 + 12] in (b"orchestrator", b"controller"):
            self.heard.append(str(sample.key_expr))

    def put(self, key: str, payload: bytes, sign_as: Signer | None = None) -> None:
        signer = sign_as or self.signer
        if signer is None:
            self.session.put(key, payload)
        else:
            self.session.put(key, payload, attachment=signer.sign(key, payload))
        self.sent += 1

    def _loop(self) -> None:
        k = self.keys
        big = 3  # 50 MB payloads: a few are enough
        while not self._stop.is_set():
            for step in range(0, int(SIM_S * 10) + 1, 10):
                if self._stop.is_set():
                    return
                steer = ThrusterCommand(step=step, t=step / 10, values={"fx1": 500.0, "fy1": 500.0, "fx2": 500.0,
                                                                        "fy2": 500.0})
                self.put(k.command, encode(steer))
                self.put(k.command, encode(ThrusterCommand(step=step, t=step / 10, values={"fx1": 1.0})))
                self.put(k.plan, json.dumps({"type": "plan", "v": 1, "id": 999, "step": step}).encode())
                self.put(k.event, encode(Event(step=step, t=step / 10, kind="run_end", source="orchestrator",
                                               message="forged")))
            self.put(k.state, b"[" * 200_000 + b"]" * 200_000)
            if big > 0:
                big -= 1
                self.put(k.plant_sample, b"x" * (50 << 20))
            time.sleep(0.05)

    def __enter__(self) -> "Rogue":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(timeout=10)
        for t in self.tokens:
            t.undeclare()
        self._sub.undeclare()
        self.session.close()


def _dictionary(tmp_path: Path, secret: RunSecret) -> str:
    path = tmp_path / "rogue-users"
    path.write_text(secret.zenoh_dictionary())
    return str(path)


@pytest.fixture(scope="module")
def clean(fmu_dir, tmp_path_factory):
    """A clean run of the scenario, the reference for every attacked one."""
    tmp = tmp_path_factory.mktemp("clean")
    _, secret_file = _secret_file(tmp)
    r = _run(tmp, "clean", fmu_dir, secret_file, free_tcp_endpoint(), "clean-run")
    assert r.exit_code == 1 and r.exit_reason == "time_limit", r.failure
    return r


@pytest.mark.slow
def test_a_stranger_without_the_secret_can_neither_steer_nor_listen(clean, fmu_dir, tmp_path):
    _, secret_file = _secret_file(tmp_path)
    endpoint = free_tcp_endpoint()
    run_box = {}
    th = threading.Thread(target=lambda: run_box.update(r=_run(tmp_path, "attacked", fmu_dir, secret_file, endpoint,
                                                                "stranger-run")))
    th.start()
    time.sleep(1.0)  # the orchestrator is listening
    with Rogue(endpoint, "stranger-run", login=None) as rogue:
        th.join(timeout=300)
    r = run_box["r"]
    assert (r.run_dir / "trajectory.csv").read_bytes() == (clean.run_dir / "trajectory.csv").read_bytes()
    assert rogue.sent > 100 and rogue.heard == []  # it heard nothing of the run
    assert r.exit_reason == "time_limit" and [e.kind for e in r.events][-1] == "run_end"


def _attacked(tmp_path, fmu_dir, secret_file, run_id, attack):
    """Run the scenario while ``attack(endpoint, thread)`` runs beside it; returns the RunResult."""
    endpoint = free_tcp_endpoint()
    box = {}
    th = threading.Thread(target=lambda: box.update(r=_run(tmp_path, "attacked", fmu_dir, secret_file, endpoint,
                                                            run_id)))
    th.start()
    time.sleep(0.5)  # the orchestrator listens; its participants are not there yet
    attack(endpoint, th)
    th.join(timeout=300)
    return box["r"]


@pytest.mark.slow
def test_an_insider_with_a_zenoh_login_but_no_message_keys_is_refused_and_logged(clean, fmu_dir, tmp_path):
    """A leaked Zenoh password of one role: the router lets that login put only that role's keys (access
    control), and Berth drops and logs those puts for want of a signature."""
    secret, secret_file = _secret_file(tmp_path)
    dictionary = _dictionary(tmp_path, secret)
    seen = {}

    def attack(endpoint, th):
        # an observer login may listen but put nothing; a controller login may put command and event only
        with Rogue(endpoint, "insider-run", login=("observer", secret.zenoh_password("observer"), dictionary)) as o, \
             Rogue(endpoint, "insider-run", login=("controller", secret.zenoh_password("controller"),
                                                  dictionary)) as c:
            th.join(timeout=300)
        seen.update(observer=o, controller=c)

    r = _attacked(tmp_path, fmu_dir, secret_file, "insider-run", attack)
    assert (r.run_dir / "trajectory.csv").read_bytes() == (clean.run_dir / "trajectory.csv").read_bytes()
    assert seen["observer"].sent > 100 and seen["observer"].heard  # it can listen (it has a login)
    run_log = (r.run_dir / "run.log").read_text()
    assert "rejected a sample on berth/insider-run/command: no Berth signature" in run_log
    assert "rejected a sample on berth/insider-run/event: no Berth signature" in run_log
    assert "rejected samples:" in run_log  # the final count of what was not logged one by one
    controller_log = (r.run_dir / "controller.log").read_text()
    assert "rejected a sample on berth/insider-run/event: no Berth signature" in controller_log
    # plans and states under these logins never pass the router: nobody but its owner may put them
    assert "berth/insider-run/plan:" not in controller_log and "berth/insider-run/state:" not in controller_log
    assert r.exit_reason == "time_limit"


@pytest.mark.slow
def test_a_signed_role_may_publish_only_its_own_keys_and_events_only_as_itself(clean, fmu_dir, tmp_path):
    """A process holding the secret that signs as the wrong role (a bug, or a tool run as `observer`)."""
    secret, secret_file = _secret_file(tmp_path)
    dictionary = _dictionary(tmp_path, secret)
    forged_end = encode(Event(step=0, t=0.0, kind="run_end", source="orchestrator", message="forged"))

    def attack(endpoint, th):
        with Rogue(endpoint, "signed-run", login=("planner", secret.zenoh_password("planner"), dictionary),
                   signer=Signer(secret, "observer")) as rogue:
            sensor = Signer(secret, "sensor")
            deadline = time.monotonic() + 300
            while th.is_alive() and time.monotonic() < deadline:  # all through the run
                rogue.put(rogue.keys.event, forged_end, sign_as=sensor)
                time.sleep(0.1)

    r = _attacked(tmp_path, fmu_dir, secret_file, "signed-run", attack)
    assert (r.run_dir / "trajectory.csv").read_bytes() == (clean.run_dir / "trajectory.csv").read_bytes()
    controller_log = (r.run_dir / "controller.log").read_text()
    assert "rejected a sample on berth/signed-run/plan: role 'observer' may not publish it" in controller_log
    assert "source 'orchestrator' sent by role 'sensor'" in controller_log
    assert "source 'orchestrator' sent by role 'sensor'" in (r.run_dir / "run.log").read_text()


def test_secret_files_must_be_private_and_well_formed(tmp_path, fmu_dir):
    secret = RunSecret.generate()
    path = secret.write(tmp_path / "s")
    assert (path.stat().st_mode & 0o777) == 0o600 and RunSecret.from_file(path).raw == secret.raw
    os.chmod(path, 0o644)
    res = berth_cli("run", DOCK, "--secret-file", path, "--out", tmp_path / "run", fmu_dir=fmu_dir, check_rc=2)
    assert "readable by others" in res.stdout and "chmod 600" in res.stdout
    (tmp_path / "bad").write_text("not hex\n")
    os.chmod(tmp_path / "bad", 0o600)
    res = berth_cli("controller", "--run", "x", "--connect", "tcp/127.0.0.1:9", "--secret-file", tmp_path / "bad",
                    fmu_dir=fmu_dir, check_rc=2)
    assert "not a run secret" in res.stderr
    env_free = berth_cli("planner", "--run", "x", "--connect", "tcp/127.0.0.1:9", fmu_dir=fmu_dir, check_rc=2)
    assert "--secret-file" in env_free.stderr
    assert "RunSecret(<hidden>)" == repr(secret)


@pytest.mark.slow
def test_hand_started_participants_join_with_the_secret_file_the_run_names(fmu_dir, tmp_path):
    endpoint = free_tcp_endpoint()
    out = tmp_path / "run"
    orch = berth_popen("run", ROOT / "scenarios" / "milliampere_station_keeping.toml", "--out", out, "--run-id",
                       "by-hand-secret", "--no-spawn", "--listen", endpoint, "--max-time", "3", fmu_dir=fmu_dir,
                       log=tmp_path / "o.log")
    try:
        deadline = time.monotonic() + 30
        while not (out / "secret").exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert (out / "secret").stat().st_mode & 0o777 == 0o600
        wait_for_text(tmp_path / "o.log", f"--secret-file {(out / 'secret').resolve()}")
        # without the secret file a participant cannot log in: it never joins
        stray = berth_popen("controller", "--run", "by-hand-secret", "--connect", endpoint, "--startup-timeout", "3",
                            fmu_dir=fmu_dir, log=tmp_path / "stray.log")
        assert stray.wait(timeout=30) == 2
        ctrl = berth_popen("controller", "--run", "by-hand-secret", "--connect", endpoint, "--secret-file",
                           out / "secret", fmu_dir=fmu_dir, log=tmp_path / "c.log")
        assert orch.wait(timeout=120) == 1
        ctrl.wait(timeout=30)
    finally:
        for p in (orch,):
            if p.poll() is None:
                p.kill()
    s = json.loads((out / "summary.json").read_text())
    assert s["exit_reason"] == "time_limit" and s["steps"] == 30
    assert not (out / "secret").exists()  # removed when the run ended


def _certificates(d: Path) -> tuple[Path, Path, Path]:
    """A CA and one certificate for 127.0.0.1 signed by it (openssl)."""
    def ssl(*args):
        subprocess.run(["openssl", *args], cwd=d, check=True, capture_output=True)

    ssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "ca.key", "-out", "ca.pem", "-days", "2",
        "-subj", "/CN=berth-test-ca")
    ssl("req", "-newkey", "rsa:2048", "-nodes", "-keyout", "host.key", "-out", "host.csr", "-subj", "/CN=localhost")
    (d / "ext.cnf").write_text("subjectAltName = IP:127.0.0.1, DNS:localhost\n")
    ssl("x509", "-req", "-in", "host.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial", "-out",
        "host.pem", "-days", "2", "-extfile", "ext.cnf")
    return d / "ca.pem", d / "host.pem", d / "host.key"


@pytest.mark.slow
def test_mutual_tls_is_three_flags_and_the_run_is_unchanged(fmu_dir, tmp_path):
    if subprocess.run(["which", "openssl"], capture_output=True).returncode != 0:
        pytest.skip("openssl is not installed: cannot make test certificates")
    ca, cert, key = _certificates(tmp_path)
    port = free_tcp_endpoint().rsplit(":", 1)[1]
    sk = ROOT / "scenarios" / "milliampere_station_keeping.toml"
    plain = berth.run(sk, max_time_s=5.0, out_dir=tmp_path / "plain", fmu_dir=fmu_dir, stdout=tmp_path / "p.log")
    res = berth_cli("run", sk, "--max-time", "5", "--out", tmp_path / "tls", "--listen", f"tls/127.0.0.1:{port}",
                    "--tls-ca", ca, "--tls-cert", cert, "--tls-key", key, fmu_dir=fmu_dir, check_rc=1)
    run_log = (tmp_path / "tls" / "run.log").read_text()
    assert f"--connect tls/127.0.0.1:{port} --tls-ca {ca}" in run_log, res.stdout[-2000:]
    assert (tmp_path / "tls" / "trajectory.csv").read_bytes() == (plain.run_dir / "trajectory.csv").read_bytes()
    # half a TLS configuration is bad input
    res = berth_cli("run", sk, "--max-time", "1", "--out", tmp_path / "half", "--tls-ca", ca, fmu_dir=fmu_dir,
                    check_rc=2)
    assert "needs all three of --tls-ca, --tls-cert and --tls-key" in res.stdout


def test_zenoh_config_reaches_the_spawned_participants(fmu_dir, tmp_path):
    """A user's Zenoh configuration file applies to every session of the run, not only the orchestrator's (a
    TLS or transport setting there would otherwise lock its own participants out)."""
    conf = tmp_path / "zenoh.json5"
    conf.write_text('{ transport: { unicast: { max_links: 1, open_timeout: 10000 } } }\n')
    sk = ROOT / "scenarios" / "milliampere_station_keeping.toml"
    berth_cli("run", sk, "--max-time", "2", "--out", tmp_path / "run", "--zenoh-config", conf, fmu_dir=fmu_dir,
              check_rc=1)
    spawned = [line for line in (tmp_path / "run" / "run.log").read_text().splitlines() if "spawned" in line]
    assert spawned and all(f"--zenoh-config {conf.resolve()}" in line for line in spawned), spawned
