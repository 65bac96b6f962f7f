"""The per-frame search for the groups not confirmed by their tracks (labeler.subset_search, skip_groups)."""
import numpy as np

from labeler.online import OnlineLabeler, label_trial_online
from labeler.search import STATUS_MISSING, Labeler
from labeler.subset_search import known_assignment, split_known, without_known

from asymmetric_sets import random_set, smooth_motion


def _trial(seed, n_frames, dropout=0.0):
    """A random asymmetric set moving smoothly, shuffled, some markers hidden: the set, points (T, M, 3) and
    their true labels (T, M)."""
    rng = np.random.default_rng(seed)
    ms, centres = random_set(np.random.default_rng(seed % 3))
    truth = smooth_motion(ms, centres, rng, n_frames)
    lab = np.stack([rng.permutation(ms.n_markers) for _ in range(n_frames)])
    pts = np.take_along_axis(truth, lab[..., None], axis=1).copy()
    pts[rng.random(pts.shape[:2]) < dropout] = np.nan
    return ms, pts, lab


def _tables(ms):
    return Labeler(ms).tables


def test_known_assignment_takes_each_confirmed_group_held_on_three_markers_once():
    ms, pts, lab = _trial(0, 1)
    tb = _tables(ms)
    g0, g1 = int(tb.rigid[0]), int(tb.rigid[1])
    held = lab[0].copy()
    confirmed = np.zeros(ms.n_groups, dtype=bool)
    confirmed[[g0, g1]] = True
    m1 = tb.members[g1]
    held[np.flatnonzero(held == m1[1])] = m1[0]  # group g1: a marker held by two points
    groups, assign = known_assignment(tb.member_table, tb.slot, tb.marker_group, confirmed, held)
    assert groups.tolist() == [g0]
    for s, m in enumerate(tb.members[g0]):
        assert assign[0, s] == int(np.flatnonzero(lab[0] == m)[0])
    held2 = np.where(np.isin(lab[0], tb.members[g0][2:]), -1, lab[0])  # g0 held on 2 markers only
    assert known_assignment(tb.member_table, tb.slot, tb.marker_group, confirmed & (np.arange(ms.n_groups) == g0),
                            held2) is None


def test_the_search_with_known_groups_finds_the_others_as_the_full_search_does():
    ms, pts, lab = _trial(1, 30)
    labeler = Labeler(ms)
    tb = labeler.tables
    confirmed = np.zeros(ms.n_groups, dtype=bool)
    confirmed[tb.rigid[::2]] = True
    for t in range(len(pts)):
        full = labeler.label_frame(pts[t])
        known = known_assignment(tb.member_table, tb.slot, tb.marker_group, confirmed, lab[t])
        sub = labeler.label_frame(pts[t], known=known)
        np.testing.assert_array_equal(sub.labels, lab[t])
        np.testing.assert_array_equal(sub.labels, full.labels)


def test_split_known_keeps_the_neighbours_of_searched_groups_and_removes_the_rest():
    # groups 0 <- 1 <- 2 (a chain), 3 alone, 4 a child of 3; groups 0, 2, 3 and 4 known, group 1 searched
    parent = np.array([-1, 0, 1, -1, 3])
    points = np.arange(30.0).reshape(10, 3)
    groups = np.array([0, 2, 3, 4])
    assign = np.array([[0, 1, 2], [3, 4, -1], [5, 6, 7], [8, 9, -1]])
    context, frame = split_known((groups, assign), parent, points)
    assert context[0].tolist() == [0, 2]  # the parent and the child of group 1
    np.testing.assert_array_equal(context[1], assign[:2])
    gone = ~np.all(np.isfinite(frame), axis=1)
    assert gone.tolist() == [False] * 5 + [True] * 5  # groups 3 and 4: nothing the search of group 1 needs
    assert np.all(np.isfinite(points))  # the frame given is not changed
    context, frame = split_known((groups[2:], assign[2:]), parent, points)  # 0, 1, 2 searched: 3, 4 far
    assert context is None and gone.tolist() == (~np.all(np.isfinite(frame), axis=1)).tolist()
    searched_child = split_known((np.array([3]), assign[2:3]), parent, points)  # group 4 searched: 3 is its parent
    assert searched_child[0][0].tolist() == [3] and searched_child[1] is points


def test_without_known_leaves_the_known_groups_points_unlabeled_and_markers_missing():
    ms, pts, lab = _trial(3, 1)
    labeler = Labeler(ms)
    tb = labeler.tables
    full = labeler.label_frame(pts[0])
    groups = tb.rigid[:1]
    out = without_known(full, groups, tb.member_table)
    mine = np.isin(lab[0], tb.members[int(groups[0])])
    assert (out.labels[mine] == -1).all()
    np.testing.assert_array_equal(out.labels[~mine], full.labels[~mine])
    assert (out.status[tb.members[int(groups[0])]] == STATUS_MISSING).all()
    assert (full.labels[mine] >= 0).all()  # the given answer is not changed


def test_the_online_labeler_searches_some_groups_only_and_labels_a_trial_with_dropout_as_well():
    ms, pts, lab = _trial(4, 120, dropout=0.25)
    online = OnlineLabeler(ms)
    full, subset, labels = [], [], []
    for f in pts:
        r = online.push(f)
        labels.append(r.labels)
        st = online._stream
        full.append(st.last_searched and st.last_search_full)
        subset.append(st.last_searched and not st.last_search_full)
    labels = np.array(labels)
    always = label_trial_online(Labeler(ms), pts, skip_groups=0)
    seen = np.all(np.isfinite(pts), axis=2)
    assert any(subset)
    assert np.diff(np.flatnonzero(full)).max() <= online._stream.skip_search + 1  # a full search in every 11 frames
    wrong = ((labels >= 0) & (labels != lab) & seen).sum()
    wrong_always = ((always.labels >= 0) & (always.labels != lab) & seen).sum()
    right = ((labels == lab) & seen).sum()
    right_always = ((always.labels == lab) & seen).sum()
    assert wrong <= wrong_always + 2 and right >= right_always - 0.005 * seen.sum()


def test_a_labeler_whose_label_frame_takes_no_known_groups_gets_the_full_search():
    ms, pts, lab = _trial(4, 40, dropout=0.25)

    class Plain(Labeler):
        def label_frame(self, points):
            return super().label_frame(points)

    plain = label_trial_online(Plain(ms), pts)
    full = label_trial_online(Labeler(ms), pts, skip_groups=0)
    np.testing.assert_array_equal(plain.labels, full.labels)
