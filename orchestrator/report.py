"""``python -m orchestrator.report RUN_DIR ...``: one line per run from its summary.json."""
from __future__ import annotations

import json
import sys
from pathlib import Path


def line(run_dir: Path) -> str:
    path = Path(run_dir) / "summary.json"
    if not path.is_file():
        return f"{run_dir}: no summary.json"
    s = json.loads(path.read_text())
    parts = [f"{s['scenario']}: {s['exit_reason']}"]
    if s.get("time_to_target_s") is not None:
        parts.append(f"at {s['time_to_target_s']:.1f} s")
    if s.get("final_position_error_m") is not None:
        parts.append(f"error {s['final_position_error_m']:.2f} m / {s['final_heading_error_deg']:.1f} deg")
    if s.get("min_clearance_m") is not None:
        parts.append(f"min clearance {s['min_clearance_m']:.2f} m" + (" COLLIDED" if s.get("collided") else ""))
    if s.get("real_time_factor"):
        parts.append(f"x{s['real_time_factor']:.0f} real time")
    pl = s.get("planner")
    if pl and pl.get("solve_time_s", {}).get("median") is not None:
        parts.append(f"{pl['method']}: {pl['solves']} solves, median {pl['solve_time_s']['median'] * 1e3:.0f} ms, "
                     f"p95 {pl['solve_time_s']['p95'] * 1e3:.0f} ms, {pl['failures']} failed")
    return ", ".join(parts) + f"  [{run_dir}]"


def main(argv: list[str] | None = None) -> int:
    for d in (sys.argv[1:] if argv is None else argv):
        print(line(Path(d)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
