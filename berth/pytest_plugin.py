"""Berth's pytest plugin (registered through the ``pytest11`` entry point: installing Berth is enough).

Fixtures:
- ``berth_run``: ``berth_run(scenario, **changes) -> RunResult`` runs a scenario (``berth.api.run``'s
  arguments) into the test's own folder. Every run has its own run id, endpoint and folder, so tests run side
  by side under ``pytest -n``. A passing test's run folders are deleted (``--berth-keep-runs`` keeps them); a
  failing test keeps them and its report shows each run's folder, its recording, the command that opens it and
  the command that runs it again. Each run's figures (dock time, clearance, solve times, real-time factor) are
  attached to the test as properties, so they land in JUnit XML (``--junitxml``).
- ``berth_plant``: the session's plant (``--berth-plant``), or None.
- ``berth_fmu_dir``: where Berth's own FMUs are (``--berth-fmu-dir``), or None for the default; override it in
  a conftest to point runs at FMUs a fixture built.

Options (also as ini keys ``berth_plant``, ``berth_fmu_dir``, ``berth_runs_dir``, ``berth_timeout``):
``--berth-plant FMU|PLANT.toml``, ``--berth-keep-runs``, ``--berth-runs-dir DIR``, ``--berth-fmu-dir DIR``,
``--berth-timeout S``.

This module imports nothing heavy at import time: it is loaded by every pytest session in the environment.
"""
from __future__ import annotations

import re
import shutil
from pathlib import Path
from typing import Any

import pytest

_RUNS = pytest.StashKey[list]()
_CALL_FAILED = pytest.StashKey[bool]()
_UNSET: Any = object()
SCENARIO_PLANT = "scenario"
"""``berth_run(..., plant=SCENARIO_PLANT)``: the scenario's own plant even when the session has one."""


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("berth", "Berth co-simulation runs")
    group.addoption("--berth-plant", default=None, metavar="FMU|PLANT.toml",
                    help="the plant for every berth_run that names none: an FMU, or a plant file (the [vessel] "
                         "fmu, inputs, outputs, ports)")
    group.addoption("--berth-keep-runs", action="store_true", default=False,
                    help="keep the run folders of passing tests too (failing tests always keep theirs)")
    group.addoption("--berth-runs-dir", default=None, metavar="DIR",
                    help="put run folders under DIR/<test> instead of each test's tmp_path")
    group.addoption("--berth-fmu-dir", default=None, metavar="DIR",
                    help="where Berth's own FMUs are (default $BERTH_FMU_DIR or build/fmus)")
    group.addoption("--berth-timeout", default=None, type=float, metavar="S",
                    help="wall-clock limit per run: interrupt it after S seconds")
    parser.addini("berth_plant", "default for --berth-plant")
    parser.addini("berth_fmu_dir", "default for --berth-fmu-dir")
    parser.addini("berth_runs_dir", "default for --berth-runs-dir")
    parser.addini("berth_timeout", "default for --berth-timeout (s)")


def _option(config: pytest.Config, name: str) -> str | None:
    value = config.getoption(f"--berth-{name.replace('_', '-')}")
    if value is None:
        value = config.getini(f"berth_{name}") or None
        if value is not None and name in ("plant", "fmu_dir", "runs_dir"):
            value = str(Path(config.rootpath, value))  # ini paths are relative to the ini file's folder
    return value


@pytest.fixture(scope="session")
def berth_plant(pytestconfig: pytest.Config):
    """The session's plant (``--berth-plant`` / ini ``berth_plant``) as a ``berth.Plant``, or None."""
    spec = _option(pytestconfig, "plant")
    if spec is None:
        return None
    from berth.api import Plant

    return Plant.of(spec)


@pytest.fixture(scope="session")
def berth_fmu_dir(pytestconfig: pytest.Config) -> Path | None:
    """Where Berth's own FMUs are for ``berth_run`` (None: ``$BERTH_FMU_DIR`` or build/fmus)."""
    value = _option(pytestconfig, "fmu_dir")
    return Path(value) if value else None


class BerthRunner:
    """The ``berth_run`` fixture's value: call it to run a scenario; ``results`` holds this test's runs."""

    def __init__(self, node: pytest.Item, base: Path, plant, fmu_dir: Path | None, timeout_s: float | None):
        self.node, self.base, self.plant, self.fmu_dir, self.timeout_s = node, base, plant, fmu_dir, timeout_s
        self.results: list = []
        self.run_dirs: list[Path] = []

    def __call__(self, scenario, *, plant=_UNSET, run_id: str | None = None, **changes):
        """Run ``scenario`` with ``berth.api.run``'s changes (method, current, overrides, pace, ...); ``plant``
        (a ``Plant``, plant file or FMU) defaults to the session's ``--berth-plant``, else the scenario's own;
        ``SCENARIO_PLANT`` asks for the scenario's own. Returns the ``RunResult``."""
        from berth.api import default_run_id, resolve, run

        if plant is None or plant is _UNSET:
            plant = self.plant
        elif plant == SCENARIO_PLANT:
            plant = None
        if run_id is None:
            run_id = default_run_id(resolve(scenario))
        out_dir = self.base / run_id
        if out_dir in self.run_dirs:
            raise ValueError(f"berth_run: run id {run_id!r} was already used in this test; give each run its own")
        self.run_dirs.append(out_dir)
        changes.setdefault("fmu_dir", self.fmu_dir)
        changes.setdefault("timeout_s", self.timeout_s)
        out_dir.mkdir(parents=True, exist_ok=True)
        result = run(scenario, plant=plant, run_id=run_id, out_dir=out_dir, stdout=out_dir / "console.log",
                     **changes)
        self.results.append(result)
        self._properties(result, plant)
        return result

    def _properties(self, result, plant) -> None:
        prefix = "berth" if len(self.results) == 1 else f"berth{len(self.results)}"
        label = getattr(plant, "label", None) or (Path(str(plant)).stem if plant else "own")
        props = {"run_id": result.run_id, "scenario": result.scenario.name, "plant": label,
                 "run_dir": str(result.run_dir), **result.figures()}
        for key, value in props.items():
            if value is not None:
                self.node.user_properties.append((f"{prefix}.{key}", value))


def _runs_base(request: pytest.FixtureRequest, tmp_path: Path) -> Path:
    root = _option(request.config, "runs_dir")
    if root is None:
        return tmp_path
    name = re.sub(r"[^A-Za-z0-9_.-]+", "_", request.node.nodeid)[-120:]
    return Path(root) / name


@pytest.fixture
def berth_run(request: pytest.FixtureRequest, tmp_path: Path, berth_plant, berth_fmu_dir):
    """``berth_run(scenario, **changes) -> berth.RunResult``: run a scenario into this test's folder (see the
    module docstring)."""
    timeout = _option(request.config, "timeout")
    runner = BerthRunner(request.node, _runs_base(request, tmp_path), berth_plant, berth_fmu_dir,
                         float(timeout) if timeout is not None else None)
    request.node.stash[_RUNS] = runner.results
    yield runner
    failed = request.node.stash.get(_CALL_FAILED, True)
    if not failed and not request.config.getoption("--berth-keep-runs"):
        for d in runner.run_dirs:
            shutil.rmtree(d, ignore_errors=True)


def _describe(result) -> str:
    fig = result.figures()
    head = (f"run {result.run_id}: {result.scenario.name} ({result.scenario.source}), exit {result.exit_code} "
            f"({result.exit_reason})")
    figures = ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in fig.items()
                        if v is not None and k != "exit_reason")
    lines = [head, f"  {figures}"]
    if result.failure:
        lines.append(f"  failure: {result.failure}")
    lines.append(f"  run folder (kept): {result.run_dir}")
    if result.recording is not None:
        lines.append(f"  recording: {result.recording}")
        lines.append(f"  open it:   {result.open_command}")
    lines.append(f"  run again: berth run {result.run_dir / 'scenario.json'}")
    console = result.run_dir / "console.log"
    if console.is_file():
        tail = console.read_text(errors="replace").splitlines()[-12:]
        lines.append("  last lines of console.log:")
        lines += [f"    {line}" for line in tail]
    return "\n".join(lines)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call):
    outcome = yield
    rep = outcome.get_result()
    if rep.when == "call":
        item.stash[_CALL_FAILED] = rep.failed
    if rep.failed and rep.when in ("call", "setup"):
        runs = item.stash.get(_RUNS, [])
        if runs:
            rep.sections.append(("berth runs", "\n\n".join(_describe(r) for r in runs)))


def pytest_terminal_summary(terminalreporter, exitstatus, config) -> None:
    kept = []
    for rep in terminalreporter.stats.get("failed", []):
        for key, value in getattr(rep, "user_properties", ()):
            if key.endswith(".run_dir") and key.startswith("berth"):
                kept.append((rep.nodeid, value))
    if kept:
        terminalreporter.section("berth: run folders of failed tests")
        for nodeid, run_dir in dict.fromkeys(kept):
            rec = Path(run_dir) / "recording.rrd"
            terminalreporter.write_line(f"{nodeid}: {run_dir}" + (f"  (rerun {rec})" if rec.is_file() else ""))
