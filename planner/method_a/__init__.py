"""Method A (thesis 3.2.3, 3.2.5-3.2.7): ``decomposition`` (tangential decomposition into convex regions),
``route`` (region graph, A* route, waypoints, switching rule), ``method`` (``MethodA``: the switched OCP)."""
