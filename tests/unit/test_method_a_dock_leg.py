"""Method A's dock leg: the OCP margin gives way where the dock pose needs it (``admit_pose``), nowhere else."""
import numpy as np

from planner.geometry.polygons import hull_at_pose
from planner.method_a.method import admit_pose
from planner.ocp.problem import polygon_halfspaces

HULL = np.array([[2.5, 0.0], [1.5, 1.0], [-2.5, 1.0], [-2.5, -1.0], [1.5, -1.0]])
SQUARE = np.array([[0.0, 0.0], [20.0, 0.0], [20.0, 20.0], [0.0, 20.0]])


def test_rows_the_dock_pose_fits_keep_their_offset_exactly():
    A, b = polygon_halfspaces(SQUARE)
    out = admit_pose(A, b, HULL, [10.0, 10.0, 0.3], margin=0.5)
    assert np.array_equal(out, b)


def test_a_dock_closer_to_an_edge_than_the_margin_gets_exactly_the_room_it_needs():
    A, b = polygon_halfspaces(SQUARE)
    pose = np.array([10.0, 1.4, 0.0])  # the hull's side 0.4 m off the edge y = 0; margin 1 m
    out = admit_pose(A, b, HULL, pose, margin=1.0)
    changed = out != b
    assert changed.sum() == 1
    pts = hull_at_pose(HULL, pose)
    # with the margin applied, the hull at the dock pose just fits, on every row
    assert np.all(A @ pts.T <= (out - 1.0)[:, None] + 1e-12)
    assert np.isclose(np.max(A[changed] @ pts.T), out[changed][0] - 1.0)
    # and the room is only what the pose needs: 0.6 m on that row
    assert np.isclose(out[changed][0] - b[changed][0], 0.6)
