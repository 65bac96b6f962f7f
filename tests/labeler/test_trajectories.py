"""Tests of trajectory linking and label consensus (labeler.trajectories, Labeler.label_trial)."""
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from labeler.search import STATUS_ESTIMATED, STATUS_OBSERVED, Labeler, LabelerError
from labeler.trajectories import (TrajectoryError, bridge_gaps, consensus_labels, joint_mates,
                                  label_by_group_distances, label_by_group_pose, link_points)

from asymmetric_sets import random_set

seeds = st.integers(0, 2**31 - 1)


# ----------------------------------------------------------------------------- fixtures
def smooth_trial(ms, centres, rng, n_frames=20):
    """Every group turning and drifting smoothly: true positions (T, M, 3) in marker order."""
    out = np.zeros((n_frames, ms.n_markers, 3))
    for g in range(ms.n_groups):
        mem = ms.group_members(g)
        rot0 = Rotation.random(random_state=rng.integers(1 << 31))
        axis = rng.normal(size=3)
        axis *= rng.uniform(0.01, 0.03) / np.linalg.norm(axis)  # rad per frame: a few mm per frame
        drift = rng.uniform(-3, 3, 3)
        for t in range(n_frames):
            out[t, mem] = (Rotation.from_rotvec(axis * t) * rot0).apply(ms.positions[mem]) + centres[g] + drift * t
    return out


def _random_trial(seed, n_frames):
    """A random asymmetric marker set moving smoothly: ``(rng, markerset, truth (T, M, 3))``."""
    rng = np.random.default_rng(seed)
    ms, centres = random_set(rng)
    return rng, ms, smooth_trial(ms, centres, rng, n_frames=n_frames)


def _no_swaps(ids, phys):
    """Every trajectory id is one physical point (over present rows): no trajectory jumps between points."""
    ok = ids >= 0
    pairs = set(zip(ids[ok].tolist(), phys[ok].tolist()))
    assert len({i for i, _ in pairs}) == len(pairs), "a trajectory jumps between physical points"


# ----------------------------------------------------------------------------- link_points
@settings(max_examples=40, deadline=None)
@given(seed=seeds, k=st.integers(1, 12), n_frames=st.integers(2, 25))
def test_shuffled_smooth_points_keep_one_trajectory_each(seed, k, n_frames):
    rng = np.random.default_rng(seed)
    start = rng.uniform(-300, 300, (k, 3))
    vel = rng.uniform(-8, 8, (k, 3))
    acc = rng.uniform(-0.5, 0.5, (k, 3))
    t = np.arange(n_frames)[:, None, None]
    truth = start + vel * t + 0.5 * acc * t**2  # (T, K, 3)
    if k > 1:
        d = np.linalg.norm(truth[:, :, None] - truth[:, None], axis=3)
        assume(np.min(d[:, ~np.eye(k, dtype=bool)]) > 40.0)
    plain = link_points(truth)
    np.testing.assert_array_equal(plain, np.broadcast_to(np.arange(k), (n_frames, k)))
    perms = np.array([rng.permutation(k) for _ in range(n_frames)])
    shuffled = np.take_along_axis(truth, perms[..., None], axis=1)
    ids = link_points(shuffled)
    # the ids follow the points through the shuffles: shuffling the rows shuffles the ids the same way
    by_point = np.empty_like(ids)
    np.put_along_axis(by_point, perms, ids, axis=1)
    np.testing.assert_array_equal(by_point, np.broadcast_to(by_point[0], ids.shape))
    assert sorted(by_point[0].tolist()) == list(range(k))
    assert ids.max() == k - 1


def test_nan_rows_are_absent_and_gaps_are_never_jumped():
    x = np.array([[3.0 * t, 0, 0] for t in range(8)])
    y = x + [0, 200, 0]
    pts = np.stack([x, y], axis=1)
    pts[4, 0] = np.nan  # hidden for one frame
    pts[2, 1, 2] = np.nan  # one coordinate missing is an absent row too
    pts[6, 1, 0] = np.inf
    ids = link_points(pts)
    assert ids[4, 0] == -1 and ids[2, 1] == -1 and ids[6, 1] == -1
    assert ids.dtype == np.int64
    # x: trajectory 0 until hidden, a new one when it comes back
    assert set(ids[:4, 0]) == {0}
    assert len(set(ids[5:, 0])) == 1 and ids[5, 0] not in ids[:5].ravel()
    # y ends at each absent row as well
    assert ids[1, 1] != ids[3, 1] and ids[5, 1] != ids[7, 1]
    assert np.all(link_points(np.full((3, 4, 3), np.nan)) == -1)


def test_a_jump_beyond_the_gate_starts_a_new_trajectory():
    steady = np.array([[[5.0 * t, 0, 0]] for t in range(6)])
    ids = link_points(steady)
    assert np.all(ids == 0)
    jumped = steady.copy()
    jumped[4:] += [0, 25.0, 0]  # 25 mm off the constant-velocity prediction, gate 20 mm
    ids = link_points(jumped)
    assert np.all(ids[:4] == 0) and np.all(ids[4:] == 1)
    assert np.all(link_points(jumped, gate_mm=30.0) == 0)
    # a trajectory seen once (no velocity yet) has the start gate
    two = np.array([[[0.0, 0, 0]], [[45.0, 0, 0]]])
    assert link_points(two).ravel().tolist() == [0, 1]
    assert link_points(two, start_gate_mm=50.0).ravel().tolist() == [0, 0]


def test_a_fast_marker_keeps_one_trajectory_after_a_doubtful_link():
    # 35 mm a frame (4.2 m/s at 120 Hz), a second marker 60 mm beside it: the first link is in
    # doubt (the other candidate is not twice as far), the next ones follow the guessed velocity
    t = np.arange(12.0)[:, None]
    a = t * [35.0, 0, 0]
    pts = np.stack([a, a + [0, 60.0, 0]], axis=1)
    ids = link_points(pts)
    assert len(np.unique(ids[:, 0])) <= 2 and len(np.unique(ids[:, 1])) <= 2
    assert np.all(ids[2:, 0] == ids[2, 0]) and np.all(ids[2:, 1] == ids[2, 1])
    assert ids[2, 0] != ids[2, 1]


def test_a_fast_start_beside_another_marker_is_joined_once_the_next_frame_confirms_it():
    # two markers 60 mm a frame (7.2 m/s at 120 Hz), b 50 mm behind a and 50 mm aside: each step is
    # beyond the start gate, and b's nearest point of the previous frame is a's (51 mm away, its own
    # is 60); paired with the trajectories that ended (a with a, b with b), the guessed velocities hold
    t = np.arange(10.0)[:, None]
    a = t * [60.0, 0, 0]
    pts = np.stack([a, a + [-50.0, -50.0, 0]], axis=1)
    ids = link_points(pts)
    np.testing.assert_array_equal(ids, np.broadcast_to([0, 1], ids.shape))
    rows = np.array([np.random.default_rng(i).permutation(2) for i in range(10)])
    shuffled = np.take_along_axis(pts, rows[..., None], axis=1)
    by_marker = np.empty_like(ids)
    np.put_along_axis(by_marker, rows, link_points(shuffled), axis=1)
    assert len(np.unique(by_marker[:, 0])) == 1 and len(np.unique(by_marker[:, 1])) == 1
    assert by_marker[0, 0] != by_marker[0, 1]


def test_a_guessed_start_the_next_frame_does_not_confirm_stays_a_trajectory_of_its_own():
    # a marker still at the origin, hidden from frame 4; a point appears 50 mm away and stays there:
    # the guessed velocity (50 mm a frame) is not confirmed, so the two are never joined
    pts = np.full((9, 1, 3), np.nan)
    pts[:4, 0] = 0.0
    pts[4:, 0] = [50.0, 0, 0]
    ids = link_points(pts)
    assert set(ids[:4, 0]) == {0} and set(ids[4:, 0]) == {1}


@settings(max_examples=25, deadline=None)
@given(seed=seeds, gap=st.integers(1, 3))
def test_bridging_joins_a_marker_across_a_short_gap_and_never_two_markers(seed, gap):
    rng = np.random.default_rng(seed)
    n_t = 24
    start = rng.uniform(-500, 500, (5, 3))
    start[:, 0] = np.arange(5) * 120.0  # 120 mm apart
    vel = rng.uniform(-8, 8, (5, 3))  # up to 1.7 m/s
    pts = start[None] + np.arange(n_t)[:, None, None] * vel[None]
    hidden = rng.integers(0, 5)
    t0 = int(rng.integers(3, n_t - gap - 3))
    pts[t0 : t0 + gap, hidden] = np.nan
    traj = link_points(pts)
    assert traj[t0 - 1, hidden] != traj[t0 + gap, hidden]  # linking alone never jumps a gap
    joined = bridge_gaps(pts, traj)
    seen = ~np.isnan(pts[..., 0])
    for k in range(5):
        assert len(np.unique(joined[seen[:, k], k])) == 1  # every marker one trajectory
    assert len(np.unique(joined[0])) == 5  # and no two markers share one
    # a ghost seen in one frame of the gap, off the marker's path (beyond the link gate), is never
    # joined to anything (60 mm off: beyond the start gate too), and the marker is still joined across the gap
    ghost = np.concatenate([pts, np.full((n_t, 1, 3), np.nan)], axis=1)
    ghost[t0, 5] = start[hidden] + t0 * vel[hidden] + [0, 0, 60.0]
    joined = bridge_gaps(ghost, link_points(ghost))
    assert joined[t0, 5] not in joined[:, :5]
    assert len(np.unique(joined[seen[:, hidden], hidden])) == 1


def test_bridging_is_refused_when_two_continuations_fit():
    t = np.arange(10.0)[:, None]
    a = t * [5.0, 0, 0]
    pts = np.stack([a, np.full_like(a, np.nan)], axis=1)
    pts[5:, 0] = np.nan  # the marker disappears after frame 4 ...
    pts[6:, 0] = a[6:, 0:1] * [1, 0, 0] + [0, 4.0, 0]  # ... two points continue it, 8 mm apart
    pts[6:, 1] = a[6:, 0:1] * [1, 0, 0] + [0, -4.0, 0]
    traj = link_points(pts)
    joined = bridge_gaps(pts, traj)
    assert joined[4, 0] not in (joined[6, 0], joined[6, 1])
    with pytest.raises(TrajectoryError, match="max_gap"):
        bridge_gaps(pts, traj, max_gap=-1)
    with pytest.raises(TrajectoryError, match="points"):
        bridge_gaps(pts[:, :1], traj)


def test_converging_points_end_their_trajectories_rather_than_risk_a_swap():
    gap = np.r_[np.arange(120.0, 3.0, -10.0), [3.0, 3.0, 3.0]]  # approach to 3 mm apart and stay
    a = np.stack([-gap / 2, np.zeros_like(gap), np.zeros_like(gap)], axis=1)
    pts = np.stack([a, -a], axis=1)  # (T, 2, 3)
    ids = link_points(pts)
    far = gap >= 20.0
    np.testing.assert_array_equal(ids[far], np.broadcast_to([0, 1], (far.sum(), 2)))
    close = np.flatnonzero(gap <= 3.0)
    # at 3 mm neither link is unmistakable: both trajectories end there
    assert not set(ids[close[0]]) & set(ids[: close[0]].ravel())
    _no_swaps(ids, np.broadcast_to([0, 1], ids.shape))
    # the same two points swapping rows at that frame still never share a trajectory
    swap = pts.copy()
    swap[close[0]:] = swap[close[0]:, ::-1]
    _no_swaps(link_points(swap), np.where(np.arange(len(gap))[:, None] >= close[0], [1, 0], [0, 1]))


@pytest.mark.parametrize(
    "points, kwargs, match",
    [
        (np.zeros((4, 3)), {}, r"points: expected shape \(T, K, 3\), got \(4, 3\)"),
        (np.zeros((2, 4, 2)), {}, r"points: expected shape \(T, K, 3\), got \(2, 4, 2\)"),
        (np.zeros((2, 1, 3)), dict(gate_mm=0), "gate_mm: expected a positive finite number, got 0"),
        (np.zeros((2, 1, 3)), dict(start_gate_mm=np.inf), "start_gate_mm: expected a positive finite"),
        (np.zeros((2, 1, 3)), dict(separation=-1), "separation: expected a positive finite"),
        (np.zeros((2, 1, 3)), dict(separation_mm=np.nan), "separation_mm: expected a positive finite"),
    ],
)
def test_link_points_bad_arguments_raise(points, kwargs, match):
    with pytest.raises(TrajectoryError, match=match):
        link_points(points, **kwargs)
    assert issubclass(TrajectoryError, ValueError)


def test_link_points_empty_trial():
    assert link_points(np.zeros((0, 5, 3))).shape == (0, 5)
    assert link_points(np.zeros((4, 0, 3))).shape == (4, 0)


# ----------------------------------------------------------------------------- consensus_labels
def test_majority_label_fills_the_whole_trajectory():
    traj = np.zeros((10, 1), dtype=int)
    own = np.array([[4], [4], [-1], [4], [4], [7], [4], [4], [4], [-1]])
    # 7 of 8 labeled frames say 4: the unlabeled frames get it too, the stray 7 is outvoted
    lab, sup = consensus_labels(traj, own)
    assert np.all(lab == 4) and np.all(sup == 7)
    lab, sup = consensus_labels(traj, own, min_share=0.85)  # 0.875 > 0.85
    assert np.all(lab == 4)
    lab, sup = consensus_labels(traj, own, min_share=0.9)  # not enough agreement: no label at all
    assert np.all(lab == -1) and np.all(sup == 0)
    own[5] = 4
    lab, sup = consensus_labels(traj, own, min_share=0.9)
    assert np.all(lab == 4) and np.all(sup == 8)
    # absent rows stay unlabeled whatever the frame said
    traj[3] = -1
    lab, _ = consensus_labels(traj, own)
    assert lab[3, 0] == -1 and np.all(np.delete(lab[:, 0], 3) == 4)


def test_split_votes_give_the_trajectory_no_label():
    traj = np.array([[0, 1], [0, 1], [0, 1], [0, 1], [0, 1]])
    own = np.array([[2, 6], [2, -1], [5, 6], [5, 6], [-1, 6]])  # trajectory 0: 2/5 split 50/50
    lab, sup = consensus_labels(traj, own)
    assert np.all(lab[:, 0] == -1) and np.all(sup[:, 0] == 0)
    assert np.all(lab[:, 1] == 6) and np.all(sup[:, 1] == 4)


def test_equally_supported_claims_give_the_marker_to_neither():
    traj = np.array([[0, 1], [0, 1], [0, 1]])
    own = np.array([[3, -1], [-1, 3], [-1, -1]])  # each trajectory says 3 once
    lab, sup = consensus_labels(traj, own)
    assert np.all(lab == -1) and np.all(sup == 0)


def test_better_supported_claim_wins():
    traj = np.array([[0, 1], [0, 1], [0, 1], [0, 1]])
    own = np.array([[3, -1], [3, -1], [-1, 3], [-1, -1]])  # trajectory 0: two votes, 1: one
    lab, sup = consensus_labels(traj, own)
    np.testing.assert_array_equal(lab, [[3, -1]] * 4)
    np.testing.assert_array_equal(sup, [[2, 0]] * 4)


def test_weights_decide_the_majority_and_min_support_the_minimum():
    traj = np.zeros((3, 1), dtype=int)
    own = np.array([[2], [2], [5]])
    weak_twos = np.array([[0.1], [0.1], [1.0]])
    lab, sup = consensus_labels(traj, own, weights=weak_twos)
    assert np.all(lab == 5) and np.allclose(sup, 1.0)
    lab, _ = consensus_labels(traj, own, weights=weak_twos, min_support=1.5)
    assert np.all(lab == -1)
    with pytest.raises(TrajectoryError, match=r"weights: expected the shape of trajectory \(3, 1\), got \(3,\)"):
        consensus_labels(traj, own, weights=np.ones(3))


@settings(max_examples=60, deadline=None)
@given(seed=seeds, t=st.integers(1, 8), k=st.integers(1, 8), share=st.floats(0.5, 0.99))
def test_consensus_one_point_per_marker_and_row_order_free(seed, t, k, share):
    rng = np.random.default_rng(seed)
    traj = rng.integers(-1, 5, (t, k))
    own = rng.integers(-1, 6, (t, k))
    lab, sup = consensus_labels(traj, own, min_share=share)
    assert lab.shape == sup.shape == (t, k) and lab.dtype == np.int64
    for row in lab:
        used = row[row >= 0]
        assert len(set(used.tolist())) == len(used)
    assert np.all((lab >= 0) == (sup > 0))
    assert np.all(lab[traj < 0] == -1)
    # each label is one that more than min_share of its trajectory's labeled frames voted for
    for ti, ki in zip(*np.nonzero(lab >= 0)):
        votes = own[(traj == traj[ti, ki]) & (own >= 0)]
        assert np.sum(votes == lab[ti, ki]) > share * len(votes)
        assert sup[ti, ki] == np.sum(votes == lab[ti, ki])
    # the labels are the same along a trajectory wherever it is labeled
    for tid in np.unique(traj[traj >= 0]):
        assert len(set(lab[(traj == tid) & (lab >= 0)].tolist())) <= 1
    perm = np.array([rng.permutation(k) for _ in range(t)])
    lab_p, sup_p = consensus_labels(np.take_along_axis(traj, perm, 1), np.take_along_axis(own, perm, 1),
                                    min_share=share)
    np.testing.assert_array_equal(lab_p, np.take_along_axis(lab, perm, 1))
    np.testing.assert_array_equal(sup_p, np.take_along_axis(sup, perm, 1))


def test_exclusive_consensus_takes_the_label_from_the_weaker_trajectory_in_all_its_frames():
    traj = np.array([[0, -1]] * 4 + [[0, 1]] * 2 + [[-1, 1]] * 4)
    own = np.full(traj.shape, -1)
    own[:6, 0] = 3  # trajectory 0, frames 0-5: 3, six votes
    own[6:9, 1] = 3  # trajectory 1, frames 4-9: 3 three times, 2 once; both seen in frames 4 and 5
    own[9, 1] = 2
    lab, _ = consensus_labels(traj, own)
    assert np.all(lab[:6, 0] == 3) and np.all(lab[4:6, 1] == -1) and np.all(lab[6:, 1] == 3)
    # a marker is one point: trajectory 1 cannot be 3 anywhere, and takes its next label
    lab, sup = consensus_labels(traj, own, exclusive=True)
    assert np.all(lab[:6, 0] == 3) and np.all(lab[4:, 1] == 2)
    np.testing.assert_array_equal(sup[4:, 1], 1.0)
    lab, _ = consensus_labels(traj, own, exclusive=True, min_support=1.5)  # one vote for 2 is too few
    assert np.all(lab[4:, 1] == -1) and np.all(lab[:6, 0] == 3)
    # equally backed (four votes each): neither keeps it
    own[9, 1] = 3
    own[:2, 0] = -1
    lab, _ = consensus_labels(traj, own, exclusive=True)
    assert np.all(lab == -1)


@settings(max_examples=60, deadline=None)
@given(seed=seeds, t=st.integers(1, 8), k=st.integers(1, 8))
def test_exclusive_consensus_never_gives_one_marker_to_two_trajectories_seen_together(seed, t, k):
    rng = np.random.default_rng(seed)
    traj = rng.integers(-1, 5, (t, k))
    for row in traj:  # a trajectory is one point per frame
        seen = set()
        for i, v in enumerate(row):
            if v in seen:
                row[i] = -1
            seen.add(v)
    own = rng.integers(-1, 6, (t, k))
    w = rng.uniform(0, 1, (t, k))
    lab, sup = consensus_labels(traj, own, weights=w, exclusive=True)
    label_of = {}
    for tid in np.unique(traj[traj >= 0]):
        on = set(lab[traj == tid].tolist())
        assert len(on) == 1  # labeled in every frame of the trajectory, or in none
        label_of[int(tid)] = on.pop()
    for row in traj:
        ids = [int(v) for v in row if v >= 0]
        names = [label_of[i] for i in ids if label_of[i] >= 0]
        assert len(names) == len(set(names))
    assert np.all((lab >= 0) == (sup > 0))


@pytest.mark.parametrize(
    "traj, own, kwargs, match",
    [
        (np.zeros((2, 3)), np.zeros((2, 4)), {}, r"labels: expected the shape of trajectory \(2, 3\), got \(2, 4\)"),
        (np.zeros((2, 3)), np.zeros((2, 3)), dict(min_share=0.4), r"min_share: expected a number in \[0.5, 1\), got 0.4"),
        (np.zeros((2, 3)), np.zeros((2, 3)), dict(min_share=1.0), r"min_share: expected a number in \[0.5, 1\), got 1.0"),
    ],
)
def test_consensus_bad_arguments_raise(traj, own, kwargs, match):
    with pytest.raises(TrajectoryError, match=match):
        consensus_labels(traj, own, **kwargs)


# ----------------------------------------------------------------------------- Labeler.label_trial
def _reflected(c, a, b):
    """c rotated half a turn about the line ab: the triangle (a, b, result) is congruent to (a, b, c)."""
    u = (b - a) / np.linalg.norm(b - a)
    foot = a + ((c - a) @ u) * u
    return 2 * foot - c


@settings(max_examples=15, deadline=None)
@given(seed=seeds)
def test_trial_labels_partial_groups_from_their_trajectories(seed):
    rng = np.random.default_rng(seed)
    ms, centres = random_set(rng)
    truth = smooth_trial(ms, centres, rng)
    g0, g1 = ms.group_members(0), ms.group_members(1)
    two = g0[:2]  # frames where group 0 shows only two markers: no triangle to find it by
    tri = g1[:3]  # frames where group 1 shows three and a congruent decoy of the third: a tie per frame
    frames, rows = [], []
    for t in range(len(truth)):
        show = np.arange(ms.n_markers)
        extra = np.zeros((0, 3))
        if t >= 8 and t % 3 == 0:
            show = np.setdiff1d(show, g0[2:])
        if t >= 8 and t % 3 == 1:
            show = np.setdiff1d(show, g1[3:])
            a, b, c = truth[t, tri]
            extra = _reflected(c, a, b)[None]
            assume(np.min(np.linalg.norm(truth[t] - extra, axis=1)) > 40.0)
        perm = rng.permutation(len(show) + len(extra))
        frames.append(np.concatenate([truth[t, show], extra])[perm])
        rows.append(np.r_[show, np.full(len(extra), -1)][perm])  # true marker of each row, -1 the decoy
    lab = Labeler(ms)
    cold = lab.label_trial(frames, trajectories=False)
    out = lab.label_trial(frames)
    # the trajectory pass on its own, over the frames' answers, is the same pass
    padded = np.full(cold.labels.shape + (3,), np.nan)
    for t, f in enumerate(frames):
        padded[t, : len(f)] = f
    again = lab.agree_trajectories(padded, cold)
    np.testing.assert_array_equal(again.labels, out.labels)
    np.testing.assert_array_equal(again.status, out.status)
    assert np.all(again.elapsed_ms >= cold.elapsed_ms)
    with pytest.raises(LabelerError, match=r"agree_trajectories\(points\): expected shape"):
        lab.agree_trajectories(padded[:, :-1], cold)
    for t, r in enumerate(rows):
        k = len(r)
        got = out.labels[t, :k]
        np.testing.assert_array_equal(got, r, err_msg=f"frame {t}")
        if t >= 8 and t % 3 == 0:
            # the frame alone cannot place the two markers: only their trajectories label them
            assert np.all(cold.labels[t, :k][np.isin(r, two)] == -1)
        # every labeled marker observed where its point is; hidden markers of a group seen by 3 estimated
        seen = r[r >= 0]
        assert np.all(out.status[t, seen] == STATUS_OBSERVED)
        np.testing.assert_allclose(out.positions[t, r[r >= 0]], frames[t][r >= 0])
        hidden = np.setdiff1d(np.arange(ms.n_markers), seen)
        for g in range(ms.n_groups):
            mem = ms.group_members(g)
            gone = np.intersect1d(mem, hidden)
            if len(gone) and len(mem) - len(gone) >= 3:
                assert np.all(out.status[t, gone] == STATUS_ESTIMATED), f"frame {t}"
                assert np.all(np.linalg.norm(out.positions[t, gone] - truth[t, gone], axis=1) < 1.0)
    # the decoy frames: alone, the frame cannot tell the third marker from its decoy (mostly: where the
    # decoy's pose puts a hidden vertex's prediction on some other point, the frame can)
    decoy_frames = [t for t in range(len(truth)) if t >= 8 and t % 3 == 1]
    assert sum(cold.status[t, tri[2]] != STATUS_OBSERVED for t in decoy_frames) >= len(decoy_frames) / 2
    assert all(out.status[t, g1[3]] == STATUS_ESTIMATED for t in decoy_frames)


@settings(max_examples=15, deadline=None)
@given(seed=seeds, n_ghosts=st.integers(1, 8))
def test_fresh_ghosts_never_get_a_label_through_consensus(seed, n_ghosts):
    rng = np.random.default_rng(seed)
    ms, centres = random_set(rng)
    truth = smooth_trial(ms, centres, rng)
    frames, rows = [], []
    for t in range(len(truth)):
        show = np.flatnonzero(rng.random(ms.n_markers) >= 0.1)
        ghosts = rng.uniform(centres.min(axis=0) - 250, centres.max(axis=0) + 250, (n_ghosts, 3))
        # clearly ghosts: not standing where any marker (seen or hidden) is
        near = np.linalg.norm(ghosts[:, None] - truth[t][None], axis=2).min(axis=1) < 50.0
        ghosts = ghosts[~near]
        perm = rng.permutation(len(show) + len(ghosts))
        frames.append(np.concatenate([truth[t, show], ghosts])[perm])
        rows.append(np.r_[show, np.full(len(ghosts), -1)][perm])
    lab = Labeler(ms)
    cold = lab.label_trial(frames, trajectories=False)
    out = lab.label_trial(frames)
    for t, r in enumerate(rows):
        k = len(r)
        ghost = r < 0
        assert np.all(out.labels[t, :k][ghost & (cold.labels[t, :k] < 0)] == -1), f"frame {t}"
        # nor does consensus give a real point a wrong label its own frame did not give it
        got = out.labels[t, :k]
        wrong = ~ghost & (got >= 0) & (got != r)
        np.testing.assert_array_equal(got[wrong], cold.labels[t, :k][wrong], err_msg=f"frame {t}")


@settings(max_examples=20, deadline=None)
@given(seed=seeds)
def test_group_distances_name_a_trajectory_its_group_never_showed_with_it(seed):
    rng, ms, truth = _random_trial(seed, 12)
    g = int(rng.integers(ms.n_groups))
    mem = ms.group_members(g)
    late = mem[-1]
    # the group's other markers are agreed in every frame; its last marker is a trajectory of its own,
    # and a ghost trajectory moves 60 mm beside it (a point moving with the segment, off every marker)
    offset = np.array([0.0, 0.0, 60.0])
    pts = np.concatenate([truth, truth[:, [late]] + offset], axis=1)
    n_t, k = pts.shape[:2]
    traj = np.tile(np.arange(k), (n_t, 1))
    agreed = np.tile(np.r_[np.arange(ms.n_markers), -1], (n_t, 1))
    agreed[:, late] = -1
    tol = np.full((ms.n_markers, ms.n_markers), 5.0)
    ghost_fits = np.all(np.abs(np.linalg.norm(truth[:, [late]] + offset - truth[:, mem[:-1]], axis=2)
                               - ms.distance_mean[late, mem[:-1]]) <= 5.0)
    assume(not ghost_fits)
    out = label_by_group_distances(pts, traj, agreed, ms.marker_group, ms.distance_mean, tol, min_frames=3)
    assert np.all(out[:, late] == late)
    assert np.all(out[:, -1] == -1)
    np.testing.assert_array_equal(np.delete(out, [late, k - 1], axis=1), np.delete(agreed, [late, k - 1], axis=1))
    # seen in fewer frames than min_frames: left alone
    short = label_by_group_distances(pts[:2], traj[:2], agreed[:2], ms.marker_group, ms.distance_mean, tol,
                                     min_frames=3)
    assert np.all(short[:, late] == -1)
    # the marker already on another point in most frames: not given twice
    taken = agreed.copy()
    taken[:, -1] = late
    both = label_by_group_distances(pts, traj, taken, ms.marker_group, ms.distance_mean, tol, min_frames=3)
    assert np.all(both[:, late] == -1)


def test_group_distances_with_one_labeled_mate_when_allowed():
    # a group of 4: marker 0 labeled, marker 2 a trajectory of its own (1 and 3 hidden); 140 mm from
    # marker 0 fits marker 2 only (1 is 100 mm away, 3 is 180 mm)
    pos = np.array([[0.0, 0, 0], [100, 0, 0], [0, 140, 0], [0, 0, 180]])
    d = np.linalg.norm(pos[:, None] - pos[None], axis=2)
    angles = np.linspace(0, 0.5, 6)
    rot = [np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]]) for a in angles]
    pts = np.stack([pos[[0, 2]] @ r.T for r in rot]) + np.arange(6)[:, None, None] * [4.0, 0, 0]
    traj = np.tile([0, 1], (6, 1))
    agreed = np.tile([0, -1], (6, 1))
    tol = np.full((4, 4), 5.0)
    two = label_by_group_distances(pts, traj, agreed, np.zeros(4, int), d, tol, min_frames=3)
    assert np.all(two[:, 1] == -1)  # the default needs 2 labeled mates
    one = label_by_group_distances(pts, traj, agreed, np.zeros(4, int), d, tol, min_frames=3, min_mates=1)
    assert np.all(one[:, 1] == 2) and np.all(one[:, 0] == 0)
    # 100 mm from marker 0 would fit marker 1 only; halfway between 1 and 2's distances fits neither
    mid = pts.copy()
    mid[:, 1] = pts[:, 0] + (pts[:, 1] - pts[:, 0]) * (120.0 / 140.0)
    assert np.all(label_by_group_distances(mid, traj, agreed, np.zeros(4, int), d, tol, min_frames=3,
                                           min_mates=1)[:, 1] == -1)
    with pytest.raises(TrajectoryError, match=r"min_mates: expected a positive integer, got 0"):
        label_by_group_distances(pts, traj, agreed, np.zeros(4, int), d, tol, min_mates=0)


def test_group_distances_leave_a_trajectory_that_fits_two_markers():
    # markers 2 and 3 both 100 mm from markers 0 and 1: a point there fits either
    pos = np.array([[0.0, 0, 0], [120, 0, 0], [60, 80, 0], [60, -80, 0]])
    d = np.linalg.norm(pos[:, None] - pos[None], axis=2)
    pts = np.repeat(pos[None, :3], 6, axis=0) + np.arange(6)[:, None, None] * [3.0, 0, 0]
    traj = np.tile(np.arange(3), (6, 1))
    agreed = np.tile([0, 1, -1], (6, 1))
    out = label_by_group_distances(pts, traj, agreed, np.zeros(4, int), d, np.full((4, 4), 5.0), min_frames=3)
    assert np.all(out[:, 2] == -1)
    with pytest.raises(TrajectoryError, match="min_frames"):
        label_by_group_distances(pts, traj, agreed, np.zeros(4, int), d, d, min_frames=0)
    with pytest.raises(TrajectoryError, match="distance_mean"):
        label_by_group_distances(pts, traj, agreed, np.zeros(4, int), d[:3], d, min_frames=3)


# ----------------------------------------------------------------------------- label_by_group_pose
@settings(max_examples=25, deadline=None)
@given(seed=seeds)
def test_group_pose_names_a_hidden_markers_trajectory_where_the_pose_puts_it(seed):
    rng, ms, truth = _random_trial(seed, 12)
    g = int(np.argmax([len(ms.group_members(i)) for i in range(ms.n_groups)]))
    mem = ms.group_members(g)
    assume(len(mem) >= 4)
    late = mem[-1]
    # the last marker of the group is a trajectory of its own, never labeled; a ghost trajectory
    # drifts 40 mm from it; from frame 6 only two of the group's other markers are labeled
    pts = np.concatenate([truth, truth[:, [late]] + [0.0, 40.0, 0.0]], axis=1)
    n_t, k = pts.shape[:2]
    traj = np.tile(np.arange(k), (n_t, 1))
    agreed = np.tile(np.r_[np.arange(ms.n_markers), -1], (n_t, 1))
    agreed[:, late] = -1
    agreed[6:, mem[2:-1]] = -1
    out = label_by_group_pose(pts, traj, agreed, ms.marker_group, ms.positions)
    assert np.all(out[:, late] == late)
    assert np.all(out[:, -1] == -1)
    np.testing.assert_array_equal(np.delete(out, late, axis=1), np.delete(agreed, late, axis=1))
    # the point's rows shuffled in each frame: the names follow the points
    perm = np.array([rng.permutation(k) for _ in range(n_t)])
    shuffled = label_by_group_pose(np.take_along_axis(pts, perm[..., None], 1), np.take_along_axis(traj, perm, 1),
                                   np.take_along_axis(agreed, perm, 1), ms.marker_group, ms.positions)
    np.testing.assert_array_equal(shuffled, np.take_along_axis(out, perm, 1))


def test_group_pose_leaves_a_crowded_or_distant_point_and_a_pose_that_misses_its_markers():
    model = np.array([[0.0, 0, 0], [100, 0, 0], [0, 70, 0], [30, 20, 90]])
    n_t = 5
    pts = np.stack([np.vstack([model + [4.0 * t, 0, 0], model[3] + [4.0 * t + 4, 0, 0]]) for t in range(n_t)])
    traj = np.tile(np.arange(5), (n_t, 1))
    agreed = np.tile([0, 1, 2, -1, -1], (n_t, 1))
    # two points 4 mm apart at marker 3's place: neither is named
    out = label_by_group_pose(pts, traj, agreed, np.zeros(4, int), model)
    np.testing.assert_array_equal(out, agreed)
    alone = pts.copy()
    alone[:, 4] += [0.0, 300.0, 0.0]  # the second point far away: marker 3's point is named, it is not
    out = label_by_group_pose(alone, traj, agreed, np.zeros(4, int), model)
    assert np.all(out[:, 3] == 3) and np.all(out[:, 4] == -1)
    out = label_by_group_pose(alone, traj, agreed, np.zeros(4, int), model + [[0, 0, 0], [0, 0, 0], [0, 0, 0], [25, 0, 0]])
    assert np.all(out[:, 3] == -1)  # 25 mm from where the pose puts marker 3: beyond the gate
    # from frame 2 only markers 0 and 1 are labeled; marker 3 seen in frames 3 and 4 only: named from
    # the pose of frame 1 (turned onto markers 0 and 1) when that is within reference_frames
    two = agreed.copy()
    two[2:, 2] = -1
    late = traj.copy()
    late[:3, 3] = -1
    assert np.all(label_by_group_pose(alone, late, two, np.zeros(4, int), model, reference_frames=1,
                                      edge_frames=0)[:, 3] == -1)
    out = label_by_group_pose(alone, late, two, np.zeros(4, int), model, reference_frames=2, edge_frames=0)
    np.testing.assert_array_equal(out[:, 3], [-1, -1, -1, 3, 3])
    # marker 3 reappears in frame 3 when no marker of its group is labeled any more: its trajectory,
    # extrapolated back, meets where the pose of frame 2 put it (1 frame, or 2 with edge_frames=2)
    gone = agreed.copy()
    gone[3:, :3] = -1
    out = label_by_group_pose(alone, late, gone, np.zeros(4, int), model)
    np.testing.assert_array_equal(out[:, 3], [-1, -1, -1, 3, 3])
    assert np.all(label_by_group_pose(alone, late, gone, np.zeros(4, int), model, edge_frames=0)[:, 3] == -1)
    later = late.copy()
    later[3, 3] = -1  # seen in frame 4 only: one frame back from it is frame 3, where nothing is posed
    assert np.all(label_by_group_pose(alone, later, gone, np.zeros(4, int), model)[:, 3] == -1)
    far_off = alone.copy()
    far_off[3:, 3] += [0.0, 0.0, 15.0]  # 15 mm off where the pose put it: beyond the gate
    assert np.all(label_by_group_pose(far_off, late, gone, np.zeros(4, int), model)[:, 3] == -1)
    bent = alone.copy()
    bent[:, 2] += [0.0, 0.0, 30.0]  # a labeled marker 30 mm off its place: the pose predicts nothing
    assert np.all(label_by_group_pose(bent, traj, agreed, np.zeros(4, int), model)[:, 3] == -1)
    with pytest.raises(TrajectoryError, match=r"positions: expected shape \(4, 3\), got \(3, 3\)"):
        label_by_group_pose(pts, traj, agreed, np.zeros(4, int), model[:3])
    with pytest.raises(TrajectoryError, match="reference_frames: expected a non-negative integer"):
        label_by_group_pose(pts, traj, agreed, np.zeros(4, int), model, reference_frames=-1)
    with pytest.raises(TrajectoryError, match="gate_mm"):
        label_by_group_pose(pts, traj, agreed, np.zeros(4, int), model, gate_mm=0)
    with pytest.raises(TrajectoryError, match="edge_frames: expected a non-negative integer, got 1.5"):
        label_by_group_pose(pts, traj, agreed, np.zeros(4, int), model, edge_frames=1.5)


# ----------------------------------------------------------------------------- joint_mates
def _hinged_trial(n_t=8, child_radii=(80.0, 140.0, 200.0)):
    """A parent group (markers 0-2) and a child group (3-5) hinged at a joint 100 mm below the parent's
    origin; the child swings about the joint. Returns points (T, 6, 3) in marker order and the model."""
    parent = np.array([[0.0, 0, 0], [90, 0, 0], [0, 60, 30]])
    joint_p = np.array([0.0, 0, -100])  # in the parent's frame
    dirs = np.array([[0.0, 0, -1], [0.6, 0, -0.8], [0, 0.6, -0.8]])
    child = np.asarray(child_radii)[:, None] * dirs  # in the child's frame, origin at the joint
    frames = []
    for t in range(n_t):
        rp = Rotation.from_rotvec([0.0, 0.0, 0.05 * t])
        rc = rp * Rotation.from_rotvec([0.08 * t, 0.0, 0.0])
        origin = np.array([3.0 * t, 0, 1000])
        j = rp.apply(joint_p) + origin
        frames.append(np.vstack([rp.apply(parent) + origin, rc.apply(child) + j]))
    return np.stack(frames), np.vstack([parent, child]), joint_p


def test_joint_mates_place_the_joint_centre_from_either_side():
    pts, model, joint_p = _hinged_trial()
    grp = np.array([0, 0, 0, 1, 1, 1])
    parent = np.array([-1, 0])
    jp = np.array([[np.nan] * 3, joint_p])
    jg = np.array([[np.nan] * 3, [0.0, 0, 0]])
    labels = np.tile(np.arange(6), (len(pts), 1))
    labels[4:, 3:] = -1  # the child unlabeled from frame 4: only the parent places the joint there
    where, owner, dist, joint = joint_mates(pts, labels, grp, model, parent, jp, jg)
    assert owner.tolist() == [1, 0] and joint.tolist() == [1, 1]
    rp = [Rotation.from_rotvec([0.0, 0.0, 0.05 * t]) for t in range(len(pts))]
    true_joint = np.stack([r.apply(joint_p) + [3.0 * t, 0, 1000] for t, r in enumerate(rp)])
    np.testing.assert_allclose(where[:, 0], true_joint, atol=1e-9)  # placed by the parent
    np.testing.assert_allclose(where[:4, 1], true_joint[:4], atol=1e-9)  # placed by the child ...
    assert np.all(np.isnan(where[4:, 1]))  # ... only where it is posed
    np.testing.assert_allclose(dist[3:, 0], [80.0, 140.0, 200.0])
    assert np.all(np.isnan(dist[:3, 0])) and np.all(np.isnan(dist[3:, 1]))
    np.testing.assert_allclose(dist[:3, 1], np.linalg.norm(model[:3] - joint_p, axis=1))
    with pytest.raises(TrajectoryError, match="joint_mates: expected"):
        joint_mates(pts, labels, grp, model[:5], parent, jp, jg)


def test_a_child_marker_seen_alone_is_named_by_its_distance_from_the_joint():
    pts, model, joint_p = _hinged_trial()
    grp = np.array([0, 0, 0, 1, 1, 1])
    d = np.linalg.norm(model[:, None] - model[None], axis=2)
    d[:3, 3:] = d[3:, :3] = np.nan  # distances across the joint are not rigid
    tol = np.full((6, 6), 5.0)
    seen = pts[:, [0, 1, 2, 4]]  # the child shows one marker (4), a trajectory of its own
    traj = np.tile(np.arange(4), (len(pts), 1))
    agreed = np.tile([0, 1, 2, -1], (len(pts), 1))
    args = (np.array([-1, 0]), np.array([[np.nan] * 3, joint_p]), np.array([[np.nan] * 3, [0.0, 0, 0]]))
    x_pts, x_grp, x_mean, _ = joint_mates(seen, agreed, grp, model, *args)
    extra = (x_pts, x_grp, x_mean, np.full(x_mean.shape, 5.0))
    alone = label_by_group_distances(seen, traj, agreed, grp, d, tol, min_frames=3, min_mates=1)
    assert np.all(alone[:, 3] == -1)  # no labeled mate of its own group
    named = label_by_group_distances(seen, traj, agreed, grp, d, tol, min_frames=3, min_mates=1, extra=extra)
    assert np.all(named[:, 3] == 4) and np.all(named[:, :3] == agreed[:, :3])
    # two child markers at one distance from the joint: the point fits both and is left alone
    pts2, model2, _ = _hinged_trial(child_radii=(80.0, 140.0, 140.0))
    seen2 = pts2[:, [0, 1, 2, 4]]
    x2 = joint_mates(seen2, agreed, grp, model2, *args)
    out = label_by_group_distances(seen2, traj, agreed, grp, d, tol, min_frames=3, min_mates=1,
                                   extra=(x2[0], x2[1], x2[2], np.full(x2[2].shape, 5.0)))
    assert np.all(out[:, 3] == -1)
    with pytest.raises(TrajectoryError, match="extra: expected shapes"):
        label_by_group_distances(seen, traj, agreed, grp, d, tol, extra=(x_pts[:, :1], x_grp, x_mean, x_mean))
