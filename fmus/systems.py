"""Berth's shipped systems of FMUs (``fmus/systems/<name>/``), assembled with the FMUs they use.

Each system is written twice in the repository, as an SSP system structure (``SystemStructure.ssd``) and as an OSP
``OspSystemStructure.xml``; both name their FMUs ``resources/<Model>.fmu``. ``build_systems(dest)`` (run by
``berth build-fmus`` after the FMUs) makes, for each system:

- ``<dest>/systems/<name>/``: both files and ``resources/`` with the FMUs, a folder any SSP or OSP tool opens
  (libcosim, OMSimulator, ...);
- ``<dest>/systems/<name>.ssp``: the SSP archive (``SystemStructure.ssd`` and ``resources/``), which a scenario names
  with ``[vessel] system = "<name>"``.

An FMU named ``resources/<Model>.fmu`` is taken from ``<dest>/native/`` (the compiled C build, where gcc built it)
or else ``<dest>/`` (pythonfmu), as Berth's own single-FMU plants are. Files are written atomically.
"""
from __future__ import annotations

import os
import re
import shutil
import zipfile
from pathlib import Path

__all__ = ["SYSTEMS_DIR", "system_names", "build_systems"]

SYSTEMS_DIR = Path(__file__).resolve().parent / "systems"
_FILES = ("SystemStructure.ssd", "OspSystemStructure.xml")
_SOURCE = re.compile(r'source="resources/([A-Za-z0-9_]+)\.fmu"')


def system_names() -> list[str]:
    return sorted(p.name for p in SYSTEMS_DIR.iterdir() if (p / "SystemStructure.ssd").is_file())


def _fmu(dest: Path, model: str) -> Path:
    for candidate in (dest / "native" / f"{model}.fmu", dest / f"{model}.fmu"):
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(f"{model}.fmu is not built in {dest} (nor in {dest / 'native'}); build the FMUs first")


def _atomic_copy(src: Path, dst: Path) -> None:
    tmp = dst.with_name(f".{dst.name}.{os.getpid()}.tmp")
    shutil.copyfile(src, tmp)
    os.replace(tmp, dst)


def build_systems(dest: Path = Path("build/fmus")) -> dict[str, Path]:
    """Assemble every shipped system into ``<dest>/systems``; returns name -> the .ssp archive."""
    dest = Path(dest)
    out: dict[str, Path] = {}
    for name in system_names():
        src = SYSTEMS_DIR / name
        folder = dest / "systems" / name
        (folder / "resources").mkdir(parents=True, exist_ok=True)
        models = sorted({m for f in _FILES if (src / f).is_file() for m in _SOURCE.findall((src / f).read_text())})
        for f in _FILES:
            if (src / f).is_file():
                _atomic_copy(src / f, folder / f)
        for model in models:
            _atomic_copy(_fmu(dest, model), folder / "resources" / f"{model}.fmu")
        archive = dest / "systems" / f"{name}.ssp"
        tmp = archive.with_name(f".{archive.name}.{os.getpid()}.tmp")
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_STORED) as z:  # FMUs are zips already
            z.write(folder / "SystemStructure.ssd", "SystemStructure.ssd")
            for model in models:
                z.write(folder / "resources" / f"{model}.fmu", f"resources/{model}.fmu")
        os.replace(tmp, archive)
        out[name] = archive
    return out
