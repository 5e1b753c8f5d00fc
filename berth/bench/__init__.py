"""``berth bench``: planning methods side by side on seeded harbors (issue 14).

``harbors`` draws the harbors (five classes per vessel, each checked passable for the hull), ``runner`` runs
the sweep on a process pool or a Dask cluster into a resumable ``results.jsonl``, ``report`` writes the tables
and figures; ``python -m berth.bench`` / ``berth bench`` is the command line.
"""
from __future__ import annotations

from .errors import BenchError
from .harbors import CLASSES, VESSELS, Harbor, generate, harbor_set, passability, passable, scenario, scenario_dict

__all__ = ["BenchError", "CLASSES", "VESSELS", "Harbor", "generate", "harbor_set", "passability", "passable",
           "scenario", "scenario_dict"]
