"""Method B (thesis 3.2.4-3.2.6): ``roadmap`` (CDT, medial axis, A*, waypoint reduction), ``route``
(``plan_roadmap``, straight-line guess, convex spatial set), ``method`` (``MethodB``: one OCP with ellipses)."""
