"""The docking optimal control problem: ``models`` (the planning models), ``problem`` (``DockingOCP`` and its
pluggable pieces), ``hull_points`` (ellipse constraints on points along the hull edges). See ``planner``."""
