"""The planner: geometry, the docking OCP and the planning methods (direct, A, B); a process (``python -m planner``).

Layout, one place per thing (a file named after what it holds)::

    __main__.py                 ``python -m planner`` / ``berth planner``: argparse, then process.main
    process.py                  the planner participant: messages in, a method's plan out (Zenoh, Rerun)
    errors.py                   PlannerError, PlanInfeasible, PlannerConfigError
    world.py                    what the planner knows: World, Obstacle; state_vector (a state message -> x)
    base.py                     what every method shares: PlanningMethod, PlanOutcome, ocp_settings
    registry.py                 the methods there are (METHOD_NAMES) and make_method(scenario, model)
    direct.py                   the direct method: one OCP in one obstacle-free convex set (DirectMethod)
    dynamic.py                  moving obstacles, shared by methods A and B: prediction, wait / predict policies
    hybrid.py                   the hybrid method: A and B, switching from one to the other on evidence (chapter 5)
    geometry/polygons.py        polygons, half-spaces, hull placement and fit, clearance, free space
    geometry/search.py          A* (thesis Algorithm 1), for method A's region graph and method B's road map
    geometry/ellipses.py        obstacle ellipses (fit_ellipse), hull points on long edges, the chord factor
    ocp/models.py               the planning models (CasADi): milliAmpere, Northern Clipper
    ocp/problem.py              DockingOCP, OCPSettings, objectives, spatial constraints, guesses, shift, hold_plan
    ocp/hull_points.py          ellipse constraints on the hull vertices plus points on the hull edges
    ocp/rti.py                  real-time iterations on RK4 multiple shooting (RTIDockingOCP, docking_ocp)
    method_a/decomposition.py   method A: the tangential decomposition into convex regions (thesis 3.2.3)
    method_a/route.py           method A: region graph, A* route, waypoints, the switching rule (3.2.5, 3.2.7)
    method_a/method.py          method A as a planning method: the switched OCP (MethodA, 3.2.33)
    method_b/roadmap.py         method B: CDT, medial axis, A*, hull-aware waypoint reduction (3.2.4)
    method_b/route.py           method B: plan_roadmap, the straight-line guess, the convex spatial set S_s
    method_b/method.py          method B as a planning method: one OCP with ellipses, warm-started (MethodB, 3.2.34)

``benchmarks/bench_ocp.py`` (``python -m benchmarks.bench_ocp``) times the OCP.

Dependency order, bottom to top; a module imports only from its own line or the lines above, so there is no
import circle (``tests/unit/test_planner_layout.py`` parses every module and checks this)::

    errors
    geometry/           polygons <- ellipses; search
    ocp/                models <- problem <- hull_points
    world
    base
    dynamic
    direct, method_a/, method_b/, hybrid     never each other; only the registry imports them
    registry
    process
    __main__

Package ``__init__`` files hold a docstring only, so importing one module loads no other.

Where this differs from the layout first proposed (issue 14), and why:

- ``world.py`` and ``base.py`` are two files: the world is data the process builds from messages; the base is
  what a method must implement. Someone looking for either finds it by its name.
- ``registry.py``, not ``methods.py``: beside ``method_a/`` and ``method_b/`` a ``methods.py`` would again not say
  what it holds, which is only the list of methods.
- ``method_a/method.py``, not ``planner.py``: ``planner.method_a.planner`` repeats the package's name, and the
  file holds the method (the ``PlanningMethod`` subclass).
- The hull-point ellipse constraints (subclasses of the OCP's constraints, CasADi expressions) are in
  ``ocp/hull_points.py``, not ``geometry/ellipses.py``: there they would make the geometry import the OCP.
  ``geometry/ellipses.py`` keeps the numpy half that method B and ``dynamic`` share (hull points, splits,
  chord factor, ``fit_ellipse``).
- ``geometry/polygons.py`` also holds ``coerce_polygon``, ``free_space_polygon`` and ``hull_half_width`` /
  ``hull_half_length`` from the road map, which ``fit_ellipse`` and method B need below the road map.
"""
