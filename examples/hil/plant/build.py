"""Build the example plant FMUs: ``python examples/hil/plant/build.py [DEST]`` (default examples/hil/build).

Writes ``HarborFerry.fmu`` and ``HarborFerryMiswired.fmu`` (the aft thruster wired in reverse). Each FMU
bundles the slave script, the milliAmpere hull model from Berth's ``fmus`` package (as the vendor's model
code, under its own module name) and the vessel's parameter file. Both pass ``fmpy validate``.
"""
from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
DEFAULT_DEST = HERE.parent / "build"
VARIANTS = {"HarborFerry": 1.0, "HarborFerryMiswired": -1.0}
"""Model name -> AFT_SIGN."""


def build(dest: Path = DEFAULT_DEST) -> dict[str, Path]:
    """Build every variant into ``dest`` (if missing or older than this folder's sources); name -> path."""
    import fmus

    models = Path(fmus.__file__).resolve().parent
    sources = [HERE / "harbor_ferry.py", Path(__file__), models / "milliampere.py", models / "data" / "milliampere.toml"]
    newest = max(p.stat().st_mtime for p in sources)
    dest.mkdir(parents=True, exist_ok=True)
    out = {}
    for model, sign in VARIANTS.items():
        target = dest / f"{model}.fmu"
        out[model] = target
        if target.is_file() and target.stat().st_mtime >= newest:
            continue
        with tempfile.TemporaryDirectory(prefix="harbor_ferry_") as tmp:
            stage = Path(tmp)
            (stage / "data").mkdir()
            script = (HERE / "harbor_ferry.py").read_text()
            script = script.replace("AFT_SIGN = 1.0", f"AFT_SIGN = {sign!r}")
            script = re.sub(r"class HarborFerry\(", f"class {model}(", script)
            (stage / f"{model.lower()}.py").write_text(script)
            shutil.copyfile(models / "milliampere.py", stage / "harbor_ferry_dynamics.py")
            for helper in ("_rk4.py", "params.py"):
                shutil.copyfile(models / helper, stage / helper)
            shutil.copyfile(models / "data" / "milliampere.toml", stage / "data" / "milliampere.toml")
            proc = subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", f"{model.lower()}.py",
                                   "-d", str(stage / "out"), "harbor_ferry_dynamics.py", "_rk4.py", "params.py",
                                   "data"], cwd=stage, capture_output=True, text=True)
            built = stage / "out" / f"{model}.fmu"
            if proc.returncode != 0 or not built.is_file():
                raise RuntimeError(f"pythonfmu could not build {model}:\n{proc.stdout}{proc.stderr}")
            shutil.copyfile(built, target)
    return out


if __name__ == "__main__":
    for name, path in build(Path(sys.argv[1]) if len(sys.argv) > 1 else DEFAULT_DEST).items():
        print(f"{name}: {path}")
