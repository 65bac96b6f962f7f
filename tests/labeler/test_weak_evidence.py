"""Weak evidence never becomes a wrong name (labeler.neighbours through labeler.search).

A fitted scene of three groups: ``A`` (4 markers, the root, fixed), ``B`` and
``C`` (3 markers each, children of ``A``) swinging about hinges over the
fitting trial, so their distance ranges to ``A`` are wide, as across a knee.
"""
import numpy as np
import pytest

from labeler.markerset import markerset_from_trajectories
from labeler.search import STATUS_OBSERVED, Labeler

A = np.array([[0.0, 0, 0], [150, 0, 0], [30, 110, 0], [60, 40, 90]])
B = np.array([[300.0, 0, 0], [300, 0, -80], [300, 120, -200]])  # hinge: the vertical line through b1, b2
X = np.array([300 + 120 * np.sin(np.radians(40)), 120 * np.cos(np.radians(40)), -200])  # b3 swung 40 degrees
C = X + np.array([[0.0, 0, 0], [0, 0, -130], [60, -20, -250]])  # hinge: the x axis through c1
NAMES = ["a1", "a2", "a3", "a4", "b1", "b2", "b3", "c1", "c2", "c3"]
GROUPS = {"A": NAMES[:4], "B": NAMES[4:7], "C": NAMES[7:]}
PARENTS = {"B": "A", "C": "A"}


def _rot_z(p, centre, angle):
    c, s = np.cos(angle), np.sin(angle)
    q = p - centre
    return np.stack([c * q[:, 0] - s * q[:, 1], s * q[:, 0] + c * q[:, 1], q[:, 2]], axis=1) + centre


def _rot_x(p, centre, angle):
    c, s = np.cos(angle), np.sin(angle)
    q = p - centre
    return np.stack([q[:, 0], c * q[:, 1] - s * q[:, 2], s * q[:, 1] + c * q[:, 2]], axis=1) + centre


def _pose(theta_b, theta_c):
    return np.concatenate([A, _rot_z(B, B[0], theta_b), _rot_x(C, C[0], theta_c)])


@pytest.fixture(scope="module")
def labeler():
    rng = np.random.default_rng(0)
    angles = rng.uniform(-np.radians(60), np.radians(60), size=(300, 2))
    traj = np.stack([_pose(tb, tc) for tb, tc in angles]) + rng.normal(0, 0.3, (300, 10, 3))
    ms = markerset_from_trajectories(traj, NAMES, GROUPS, parents=PARENTS)
    return Labeler(ms)


def test_the_scene_is_labeled_when_fully_seen(labeler):
    pts = _pose(0.0, 0.0)
    r = labeler.label_frame(pts)
    assert r.labels.tolist() == list(range(10))
    assert np.all(r.status == STATUS_OBSERVED)


def test_a_triangle_of_two_markers_and_a_neighbour_is_not_taken(labeler):
    # b3 hidden; c1 sits where b3 was at 40 degrees, so (b1, b2, c1) is congruent to B's triangle; but
    # c1 and c2 are at C's own distance and inside C's ranges: a second explanation, so B is not named
    # from that triangle (before the contest check c1 was labeled b3 and c2 left over)
    pts = _pose(0.0, 0.0)[[0, 1, 2, 3, 4, 5, 7, 8]]
    truth = np.array([0, 1, 2, 3, 4, 5, 7, 8])
    r = labeler.label_frame(pts)
    named = r.labels >= 0
    assert np.all(r.labels[named] == truth[named])
    assert r.labels[:4].tolist() == [0, 1, 2, 3]


def test_a_lone_point_in_a_rigid_groups_ranges_is_left_unlabeled(labeler):
    # B wholly hidden; a ghost where b3 would be at 30 degrees fits b3's wide ranges to A, and alone it
    # proves nothing: it stays a ghost (before, it was named b3)
    ghost = _rot_z(B, B[0], np.radians(30))[2]
    pts = np.concatenate([_pose(0.0, 0.0)[[0, 1, 2, 3, 7, 8, 9]], ghost[None]])
    r = labeler.label_frame(pts)
    assert r.labels.tolist() == [0, 1, 2, 3, 7, 8, 9, -1]
    assert r.status[6] != STATUS_OBSERVED


def test_two_points_of_a_rigid_group_are_still_found_from_their_ranges(labeler):
    # B seen by b1 and b3 only (no triangle): found from the ranges to A, the pair at its own distance
    pts = _pose(np.radians(20), 0.0)[[0, 1, 2, 3, 4, 6, 7, 8, 9]]
    r = labeler.label_frame(pts)
    assert r.labels.tolist() == [0, 1, 2, 3, 4, 6, 7, 8, 9]


# ----------------------------------------------------------------------------- confirmation of further vertices
from labeler.markerset import markerset_from_positions  # noqa: E402

QUAD = np.array([[0.0, 0, 0], [140, 0, 0], [40, 95, 0], [70, 30, 80]])
WIDE = np.array([[0.0, 0, 0], [210, 0, 0], [0, 170, 0], [40, 60, 140], [160, 110, 60], [90, 200, 110],
                 [230, 150, 170]])


def _with_distances(model, target, start):
    """A point whose distances to model[:3] are ``target`` (near ``start``)."""
    from scipy.optimize import least_squares

    return least_squares(lambda p: np.linalg.norm(model[:3] - p, axis=1) - target, start).x


@pytest.mark.parametrize("error_tol, confirmed", [(1.2, True), (2.2, False)])
def test_a_vertex_a_little_out_on_one_distance_is_still_confirmed(error_tol, confirmed):
    # tolerance 5 mm (floor); the 4th marker drifted so that one of its 3 distances is off by error_tol
    # tolerances, the others exact: confirmed up to 1.5 tolerances (sum of squares up to 3), not beyond
    ms = markerset_from_positions(list("abcd"), {"g": list("abcd")}, QUAD, spread_mm=1.0)
    lab = Labeler(ms)
    d = np.linalg.norm(QUAD[:3] - QUAD[3], axis=1)
    moved = _with_distances(QUAD, d + [5.0 * error_tol, 0, 0], QUAD[3])
    pts = np.concatenate([QUAD[:3], moved[None]]) + [300.0, -200, 900]
    r = lab.label_frame(pts)
    if confirmed:
        assert r.labels.tolist() == [0, 1, 2, 3]
    else:  # (a, b, c) and (b, c, d) fit equally: nothing is named rather than a guess
        assert r.labels[3] == -1
        assert np.all((r.labels == np.arange(4)) | (r.labels == -1))


def test_a_large_group_is_not_named_from_a_triangle_alone():
    # 7 markers: a group seen by 3 of them only is more likely 3 other points that happen to fit one of
    # its 35 triangles than a group with 4 markers hidden; 4 seen are enough
    ms = markerset_from_positions([f"m{i}" for i in range(7)], {"big": [f"m{i}" for i in range(7)]}, WIDE,
                                  spread_mm=1.0)
    lab = Labeler(ms)
    assert np.all(lab.label_frame(WIDE[[0, 1, 3]] + 500.0).labels == -1)  # before: named m0, m1, m3
    assert lab.label_frame(WIDE[:4] + 500.0).labels.tolist() == [0, 1, 2, 3]
    r = lab.label_frame(WIDE[[0, 2, 4, 6]] + 500.0)
    assert r.labels.tolist() == [0, 2, 4, 6]
    assert np.all(r.status[[1, 3, 5]] == 1)  # estimated from the 4 seen
