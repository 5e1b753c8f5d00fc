"""Geometry below the OCP and the methods (numpy and shapely, no CasADi): ``polygons`` (polygons, half-spaces,
hull placement, clearance), ``search`` (A*), ``ellipses`` (obstacle ellipses, hull points). See ``planner``."""
