"""Session fixtures for integration tests: the plant FMUs, built once per test session."""
from __future__ import annotations

from pathlib import Path

import pytest

from fmus.build import build_fmus


@pytest.fixture(scope="session")
def built_fmus(tmp_path_factory) -> dict[str, Path]:
    """name -> path of Berth's FMUs (FMI 2.0 MilliAmpere, NorthernClipper, MilliAmpereAlt; FMI 3.0 MilliAmpere3,
    NorthernClipper3 in fmi3/), built into a session tmp dir."""
    return build_fmus(tmp_path_factory.mktemp("fmus"), ["MilliAmpere", "NorthernClipper", "MilliAmpereAlt",
                                                        "MilliAmpere3", "NorthernClipper3", "Environment",
                                                        "MilliAmpereThrusters", "NorthernClipperThrusters"])


@pytest.fixture(scope="session")
def fmu_dir(built_fmus) -> Path:
    """The folder holding the session's FMUs (what BERTH_FMU_DIR points runs at), with the native (compiled C)
    FMUs in native/ and native3/, which runs pick by default, and the shipped systems in systems/, as after
    `make fmus`."""
    from fmus.native.build import build_native_fmus
    from fmus.systems import build_systems

    d = built_fmus["MilliAmpere"].parent
    build_native_fmus(d)
    build_systems(d)
    return d


@pytest.fixture(scope="session")
def berth_fmu_dir(fmu_dir) -> Path:
    """The plugin's ``berth_fmu_dir``, overridden: ``berth_run`` runs use the session's FMUs (``fmu_dir``), as
    BERTH_FMU_DIR does for the command-line helper in _berth.py."""
    return fmu_dir


@pytest.fixture
def open_plant(tmp_path):
    """``open_plant(path, start=True, **parameters)``: a started ``_fmu_driver.Plant``, closed after the test."""
    from fmpy.fmi1 import FMICallException

    from _fmu_driver import Plant

    plants = []

    def _open(path, start=True, **parameters):
        plant = Plant(path, tmp_path / f"fmu{len(plants)}", name=f"plant{len(plants)}")
        plants.append(plant)
        return plant.start(**parameters) if start else plant

    yield _open
    for plant in plants:
        try:
            plant.close()
        except FMICallException:
            pass
