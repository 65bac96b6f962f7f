"""Tests of labeler.agreement: the trial pass keeps what unanimous short trajectories gave (issue 13).

A 2-frame trial labeled fewer points in the trial pass than each frame alone (70 against 82 on
the first 2 frames of OpenSim's subject01_walk1 with gait2392): its trajectories could not gather
the consensus's support.
"""
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from labeler.agreement import keep_unanimous_labels
from labeler.trajectories import TrajectoryError

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data"


def test_a_unanimous_unlabeled_trajectory_keeps_its_frames_labels():
    traj = np.array([[0, 1, 2], [0, 1, 2], [0, 1, -1]])
    own = np.array([[3, 4, 5], [3, -1, 5], [3, 7, -1]])  # 0 unanimous, 1 split (4 then 7), 2 unanimous
    agreed = np.full((3, 3), -1)
    out, sup = keep_unanimous_labels(traj, own, agreed, np.zeros((3, 3)), weights=np.full((3, 3), 0.25))
    assert out[:, 0].tolist() == [3, 3, 3] and np.allclose(sup[:, 0], 0.75)
    assert out[:, 1].tolist() == [-1, -1, -1]  # a split vote is the consensus's to decide
    assert out[:, 2].tolist() == [5, 5, -1] and np.allclose(sup[:2, 2], 0.5)


def test_agreed_labels_stay_and_win_the_marker():
    traj = np.array([[0, 1], [0, 1], [0, 1]])
    own = np.array([[3, -1], [3, 3], [3, -1]])  # trajectory 1 voted 3 in frame 1, where 0 holds it
    agreed = np.array([[3, -1], [3, -1], [3, -1]])
    sup = np.array([[2.0, 0], [2.0, 0], [2.0, 0]])
    out, new_sup = keep_unanimous_labels(traj, own, agreed, sup)
    assert out.tolist() == agreed.tolist() and np.array_equal(new_sup, sup)


def test_a_single_frame_vote_needs_company_in_longer_trials():
    traj = np.array([[0], [0], [0], [0]])
    own = np.array([[2], [-1], [-1], [-1]])
    out, _ = keep_unanimous_labels(traj, own, np.full((4, 1), -1), np.zeros((4, 1)))
    assert out[:, 0].tolist() == [-1] * 4  # one frame's weak vote: what a flickering ghost gives
    out, _ = keep_unanimous_labels(traj[:2], own[:2], np.full((2, 1), -1), np.zeros((2, 1)))
    assert out[:, 0].tolist() == [2, -1]  # in a 2-frame trial every fragment is one frame long


def test_shapes_are_checked():
    with pytest.raises(TrajectoryError, match=r"agreed: expected the shape of trajectory \(2, 2\), got \(2, 3\)"):
        keep_unanimous_labels(np.zeros((2, 2), int), np.zeros((2, 2), int), np.zeros((2, 3), int), np.zeros((2, 2)))


@settings(max_examples=60, deadline=None)
@given(t=st.integers(2, 6), k=st.integers(1, 6), m=st.integers(1, 5), seed=st.integers(0, 2**31 - 1))
def test_laws_one_point_per_marker_and_nothing_agreed_lost(t, k, m, seed):
    rng = np.random.default_rng(seed)
    traj = rng.integers(-1, 4, size=(t, k))
    own = np.full((t, k), -1)
    agreed = np.full((t, k), -1)
    for f in range(t):  # each frame labels each marker at most once, and so does the consensus
        own[f] = np.where(rng.random(k) < 0.7, rng.permutation(max(k, m))[:k] % (m + k), -1)
        own[f][traj[f] < 0] = -1
        agreed[f] = np.where(rng.random(k) < 0.3, own[f], -1)
    out, sup = keep_unanimous_labels(traj, own, agreed, np.where(agreed >= 0, 1.0, 0.0))
    assert np.all(out[agreed >= 0] == agreed[agreed >= 0])
    changed = out != agreed
    assert np.all(out[changed] == own[changed])  # only a frame's own label comes back
    for f in range(t):
        held = out[f][out[f] >= 0]
        assert len(held) == len(set(held.tolist()))


def test_two_frame_trial_labels_as_many_points_as_the_frames_alone():
    from labeler.marker_groups import load_groups
    from labeler.markerset import markerset_from_trajectories
    from labeler.search import Labeler
    from labeler.trials import read_trial

    path = SHARED / "opensim_core" / "subject01_walk1.trc"
    if not path.is_file():
        pytest.skip(f"shared data not found: {path}")
    trial = read_trial(path)
    spec = load_groups("gait2392", labels=trial.labels)
    cols = spec.marker_columns(trial.labels)
    ms = markerset_from_trajectories(trial.points[:, cols], spec.markers, dict(spec.groups),
                                     parents=dict(spec.parents))
    labeler = Labeler(ms)
    names = np.array(trial.labels)
    for start, n in ((0, 2), (40, 2), (0, 3), (100, 5)):
        pts = trial.points[start : start + n]
        seen = [np.flatnonzero(np.all(np.isfinite(p), axis=1)) for p in pts]
        frames = [p[s] for p, s in zip(pts, seen)]

        def correct(result):
            return sum(int(np.sum(np.array(ms.names)[result.labels[f, : len(s)][result.labels[f, : len(s)] >= 0]]
                                  == names[s][result.labels[f, : len(s)] >= 0]))
                       for f, s in enumerate(seen))

        alone = correct(labeler.label_trial(frames, trajectories=False))
        agreed = correct(labeler.label_trial(frames))
        assert agreed >= alone, (start, n, agreed, alone)
        if (start, n) == (0, 2):
            assert alone == 82 and agreed == 82  # was 70 in the trial pass
