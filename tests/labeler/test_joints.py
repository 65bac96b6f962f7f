"""Joint centres learned between groups (functional method) and the labeler's skeleton check."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from labeler.markerset import MarkerSetError, markerset_from_trajectories
from labeler.markerset_file import MarkerSetFileError, read_markerset, write_markerset
from labeler.search import Labeler

PARENT = np.array([[0.0, 0, 0], [130, 10, 0], [20, 90, 15], [60, 40, 80]])
CHILD = np.array([[0.0, 0, -150], [95, 5, -170], [10, 70, -260], [50, -30, -330]])
JOINT = np.array([30.0, 20.0, -80.0])  # in the parent's (and, at rest, the child's) world frame


def ball_joint_trial(rng, n_frames=150, noise_mm=0.0):
    """Parent moving freely, child turning about JOINT in every direction; (T, 8, 3) and the poses."""
    frames, poses = [], []
    for _ in range(n_frames):
        rp = Rotation.from_rotvec(rng.normal(size=3) * 0.4)
        rc = rp * Rotation.from_rotvec(rng.normal(size=3) * 0.7)
        tp = rng.normal(size=3) * 300
        child = rc.apply(CHILD - JOINT) + rp.apply(JOINT) + tp
        frames.append(np.concatenate([rp.apply(PARENT) + tp, child]))
        poses.append((rp, tp))
    x = np.array(frames)
    return x + noise_mm * rng.standard_normal(x.shape), poses


def fitted(rng, **kw):
    x, poses = ball_joint_trial(rng, **kw)
    names = [f"p{i}" for i in range(4)] + [f"c{i}" for i in range(4)]
    ms = markerset_from_trajectories(x, names, {"parent": names[:4], "child": names[4:]}, parents={"child": "parent"})
    return ms, x, poses


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_learned_joint_centre_is_the_true_one(seed):
    rng = np.random.default_rng(seed)
    ms, x, poses = fitted(rng)
    c = ms.group_index("child")
    assert np.isnan(ms.joint_spread_mm[ms.group_index("parent")])  # the root has no joint
    assert ms.joint_spread_mm[c] < 1e-6
    # placed from the parent's fitted pose in any frame, the learned centre is the true joint
    from labeler.rigid import rigid_poses

    p_idx = ms.group_members("parent")
    r, t = rigid_poses(ms.positions[p_idx], x[:, p_idx], np.ones((len(x), 4)))
    world = np.einsum("tij,j->ti", r, ms.joint_in_parent[c]) + t
    truth = np.array([rp.apply(JOINT) + tp for rp, tp in poses])
    np.testing.assert_allclose(world, truth, atol=1e-6)


def test_joint_spread_reflects_skin_noise():
    ms, _, _ = fitted(np.random.default_rng(1), noise_mm=2.0)
    spread = ms.joint_spread_mm[ms.group_index("child")]
    assert 1.0 < spread < 10.0


def test_joints_round_trip_through_the_file(tmp_path):
    ms, _, _ = fitted(np.random.default_rng(2), noise_mm=1.0)
    path = tmp_path / "ms.yaml"
    write_markerset(path, ms)
    assert "joints:" in path.read_text()
    back = read_markerset(path)
    for f in ("joint_in_parent", "joint_in_group", "joint_spread_mm"):
        np.testing.assert_allclose(getattr(back, f), getattr(ms, f), atol=1e-5, equal_nan=True)


def test_bad_joint_entries_are_refused_with_their_line(tmp_path):
    ms, _, _ = fitted(np.random.default_rng(3))
    path = tmp_path / "ms.yaml"
    write_markerset(path, ms)
    text = path.read_text()
    bad = text.replace("- {group: child,", "- {group: nosuch,")
    (tmp_path / "bad.yaml").write_text(bad)
    line = bad.splitlines().index(next(s for s in bad.splitlines() if "nosuch" in s)) + 1
    with pytest.raises(MarkerSetFileError, match=rf"bad.yaml, line {line}: joint: group: expected one of \['parent', 'child'\], got 'nosuch'"):
        read_markerset(tmp_path / "bad.yaml")
    neg = text.replace("spread_mm: 0", "spread_mm: -1")
    (tmp_path / "neg.yaml").write_text(neg)
    with pytest.raises(MarkerSetFileError, match="spread_mm: expected a non-negative number in mm, got -1"):
        read_markerset(tmp_path / "neg.yaml")


def test_a_joint_on_the_root_group_is_refused():
    ms, _, _ = fitted(np.random.default_rng(4))
    spread = np.array([1.0, 1.0])
    with pytest.raises(MarkerSetError, match="joint of group 'parent'"):
        dataclasses.replace(ms, joint_in_parent=np.zeros((2, 3)), joint_in_group=np.zeros((2, 3)),
                            joint_spread_mm=spread)


def test_a_copy_of_a_group_away_from_its_joint_is_not_labeled():
    """The child hidden, a congruent copy of it elsewhere: only the joint tells it is not the child."""
    rng = np.random.default_rng(5)
    ms, x, _ = fitted(rng, noise_mm=0.5)
    no_joints = dataclasses.replace(ms, joint_in_parent=None, joint_in_group=None, joint_spread_mm=None)
    frame = x[0].copy()
    decoy = frame[4:] + [400.0, 0, 0]  # the child's shape, 400 mm from where its joint must be
    pts = np.concatenate([frame[:4], decoy])
    with_joints = Labeler(ms).label_frame(pts).labels
    without = Labeler(no_joints).label_frame(pts).labels
    np.testing.assert_array_equal(without, np.arange(8))  # congruence alone takes the copy for the child
    # with the joint the copy is refused; parent and copy confirm 4 markers each, so which of the two
    # is wrong cannot be told: neither is named (no wrong label), rather than a guess
    np.testing.assert_array_equal(with_joints, [-1] * 8)
    # the real child, at its joint, is kept
    np.testing.assert_array_equal(Labeler(ms).label_frame(frame).labels, np.arange(8))


def test_a_group_seen_by_two_markers_is_placed_from_its_joint():
    """Two child markers and the joint centre the parent gives make a triangle of known shape."""
    rng = np.random.default_rng(6)
    ms, x, _ = fitted(rng, noise_mm=0.5)
    # without cross-group ranges only the joint can place a group seen by 2 markers
    across = ms.marker_group[:, None] != ms.marker_group[None, :]
    blind = {f: np.where(across, np.nan, getattr(ms, f)) for f in ("distance_mean", "distance_std", "distance_min",
                                                                  "distance_max")}
    joints_only = dataclasses.replace(ms, **blind)
    neither = dataclasses.replace(joints_only, joint_in_parent=None, joint_in_group=None, joint_spread_mm=None)
    hits = 0
    for t in range(1, 30):
        pts = np.concatenate([x[t, :4], x[t, [4, 6]]])  # the child shows markers c0 and c2 only
        labels = Labeler(joints_only).label_frame(pts).labels
        assert np.all((labels == -1) | (labels == [0, 1, 2, 3, 4, 6]))  # never a wrong name
        np.testing.assert_array_equal(labels[:4], np.arange(4))
        hits += bool(np.all(labels[4:] == [4, 6]))
        assert np.all(Labeler(neither).label_frame(pts).labels[4:] == -1)
    assert hits >= 25
