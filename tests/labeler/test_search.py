"""Tests of the polyhedron-search labeler (labeler.search, labeler.distances, labeler.selection)."""
from itertools import combinations, product

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from labeler.distances import frame_table
from labeler.markerset import markerset_from_positions, markerset_from_trajectories
from labeler.search import (
    STATUS_AMBIGUOUS,
    STATUS_ESTIMATED,
    STATUS_MISSING,
    STATUS_OBSERVED,
    FrameLabels,
    Labeler,
    LabelerError,
    TrialLabels,
)
from labeler.selection import near_optimal_packings

from asymmetric_sets import asymmetric, random_set


# ----------------------------------------------------------------------------- fixtures
def pose_frame(ms, centres, rng, *, noise_mm=0.0, dropout=0.0, jitter_mm=60.0):
    """Every group rigidly moved at random; returns points (K, 3) and truth (K,) in marker order."""
    pts, truth = [], []
    for g in range(ms.n_groups):
        mem = ms.group_members(g)
        rot = Rotation.random(random_state=rng.integers(1 << 31))
        world = rot.apply(ms.positions[mem]) + centres[g] + rng.normal(0, jitter_mm, 3)
        world += rng.normal(0, noise_mm, world.shape)
        keep = rng.random(len(mem)) >= dropout
        pts.append(world[keep])
        truth.append(mem[keep])
    return np.concatenate(pts), np.concatenate(truth)


seeds = st.integers(0, 2**31 - 1)


# ----------------------------------------------------------------------------- laws
@settings(max_examples=25, deadline=None)
@given(seed=seeds)
def test_noise_free_rigid_poses_labeled_perfectly(seed):
    rng = np.random.default_rng(seed)
    ms, centres = random_set(rng)
    pts, truth = pose_frame(ms, centres, rng)
    perm = rng.permutation(len(pts))
    res = Labeler(ms).label_frame(pts[perm])
    np.testing.assert_array_equal(res.labels, truth[perm])
    assert np.all(res.status == STATUS_OBSERVED)
    np.testing.assert_allclose(res.positions[truth[perm]], pts[perm])
    assert np.all((res.confidence > 0) & (res.confidence <= 1))


@settings(max_examples=25, deadline=None)
@given(seed=seeds)
def test_shuffling_points_shuffles_labels(seed):
    rng = np.random.default_rng(seed)
    ms, centres = random_set(rng)
    pts, _ = pose_frame(ms, centres, rng, noise_mm=1.0, dropout=0.25)
    ghosts = rng.uniform([-200, -300, 700], [1200, 300, 1300], (4, 3))
    pts = np.concatenate([pts, ghosts])
    lab = Labeler(ms)
    a = lab.label_frame(pts)
    perm = rng.permutation(len(pts))
    b = lab.label_frame(pts[perm])
    np.testing.assert_array_equal(b.labels, a.labels[perm])
    np.testing.assert_array_equal(b.status, a.status)
    np.testing.assert_allclose(b.positions, a.positions, atol=1e-9)


@settings(max_examples=20, deadline=None)
@given(seed=seeds)
def test_far_ghosts_change_nothing(seed):
    rng = np.random.default_rng(seed)
    ms, centres = random_set(rng)
    pts, _ = pose_frame(ms, centres, rng, noise_mm=0.5, dropout=0.2)
    lab = Labeler(ms)
    a = lab.label_frame(pts)
    # far away and sparse: no two ghosts are close enough to make a side of any group
    far = np.array([[i, j, k] for i in range(4) for j in range(3) for k in range(3)], float) * 1500.0
    far = far[rng.permutation(len(far))] + rng.uniform(-100, 100, far.shape) + [0, 20000, 0]
    b = lab.label_frame(np.concatenate([pts, far]))
    np.testing.assert_array_equal(b.labels[: len(pts)], a.labels)
    assert np.all(b.labels[len(pts):] == -1)
    np.testing.assert_array_equal(b.status, a.status)


def _brute_force(ms, pts, tol):
    """Joint assignments of largest weight by enumeration of every injective partial assignment per group.

    A group assignment is valid with at least 3 points, all its pair distances within
    tolerance and, with 4 or more points, the same handedness as the model (no mirror).
    Weight as the labeler's: 1 + 5 per point beyond 3; points used at most once.
    Returns the assignments of top weight as (weight, residual, per-group choices),
    least residual (sum of squared distance errors / tolerance) first.
    """
    k = len(pts)
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    per_group = []
    for g in range(ms.n_groups):
        mem = ms.group_members(g)
        valid = [((-1,) * len(mem), 0.0, 0.0)]
        for choice in product(range(-1, k), repeat=len(mem)):
            used = [p for p in choice if p >= 0]
            if len(used) < 3 or len(set(used)) != len(used):
                continue
            ok = True
            idx = [i for i, p in enumerate(choice) if p >= 0]
            for i, j in combinations(idx, 2):
                if abs(d[choice[i], choice[j]] - ms.distance_mean[mem[i], mem[j]]) > tol[mem[i], mem[j]]:
                    ok = False
                    break
            if ok and len(idx) >= 4:
                for sub in combinations(idx, 4):
                    m4 = ms.positions[mem[list(sub)]]
                    p4 = pts[[choice[i] for i in sub]]
                    hand_m = np.linalg.det(m4[1:] - m4[0])
                    hand_p = np.linalg.det(p4[1:] - p4[0])
                    if np.sign(hand_m) != np.sign(hand_p) and abs(hand_m) > 1e4:
                        ok = False
                        break
            if ok:
                res = sum(((d[choice[i], choice[j]] - ms.distance_mean[mem[i], mem[j]]) / tol[mem[i], mem[j]]) ** 2
                          for i, j in combinations(idx, 2))
                valid.append((choice, 1.0 + 5.0 * (len(used) - 3), res))
        per_group.append(valid)
    scored = []
    for combo in product(*per_group):
        pts_used = [p for c, _, _ in combo for p in c if p >= 0]
        if len(set(pts_used)) != len(pts_used):
            continue
        scored.append((sum(x for _, x, _ in combo), sum(r for _, _, r in combo), combo))
    top = max(w for w, _, _ in scored)
    best = sorted([s for s in scored if s[0] == top], key=lambda s: s[1])
    return best


@settings(max_examples=20, deadline=None)
@given(seed=seeds, sizes=st.sampled_from([(3, 4), (4, 3), (4, 4), (3, 3)]))
def test_fast_search_agrees_with_brute_force(seed, sizes):
    rng = np.random.default_rng(seed)
    ms, centres = random_set(rng, sizes=sizes)
    centres = np.array([[0.0, 0, 1000], [180.0, 0, 1000]])  # groups close together
    pts, _ = pose_frame(ms, centres, rng, dropout=0.15, jitter_mm=20.0)
    pts = np.concatenate([pts, rng.uniform([-150, -150, 850], [330, 150, 1150], (2, 3))])
    lab = Labeler(ms)
    res = lab.label_frame(pts)
    best = _brute_force(ms, pts, lab.tables.tol)
    # where the best answer is clear (the runner-up of equal weight fits clearly worse), the labeler finds it
    assume(len(best) == 1 or best[1][1] - best[0][1] > 3.0)
    expected = np.full(len(pts), -1)
    for g, (choice, _, _) in enumerate(best[0][2]):
        for i, p in enumerate(choice):
            if p >= 0:
                expected[p] = ms.group_members(g)[i]
    np.testing.assert_array_equal(res.labels, expected)


def test_mirror_image_is_not_the_group():
    rng = np.random.default_rng(11)
    ms, centres = random_set(rng, sizes=(5, 4))
    mem = ms.group_members(0)
    mirrored = ms.positions[mem] * [-1, 1, 1]  # a reflection: same distances, opposite handedness
    other = ms.positions[ms.group_members(1)] + [400, 0, 0]
    lab = Labeler(ms)
    res = lab.label_frame(np.concatenate([mirrored + [0, 0, 1000], other + [0, 0, 1000]]))
    assert np.all(res.labels[: len(mem)] == -1)
    assert np.all(res.status[mem] != STATUS_OBSERVED)
    np.testing.assert_array_equal(res.labels[len(mem):], ms.group_members(1))
    # the unmirrored copy is found
    ok = lab.label_frame(np.concatenate([ms.positions[mem] + [0, 0, 1000], other + [0, 0, 1000]]))
    np.testing.assert_array_equal(ok.labels[: len(mem)], mem)


def test_dropout_gives_estimates_near_truth():
    rng = np.random.default_rng(5)
    ms, centres = random_set(rng, sizes=(5, 5, 4))
    lab = Labeler(ms)
    for _ in range(5):
        pts, truth = pose_frame(ms, centres, rng, noise_mm=0.3)
        full = lab.label_frame(pts)
        drop = rng.choice(len(pts), 2, replace=False)
        drop = drop[ms.marker_group[truth[drop]] != ms.marker_group[truth[drop[0]]]][:1].tolist() + [drop[0]]
        keep = np.setdiff1d(np.arange(len(pts)), drop)
        res = lab.label_frame(pts[keep])
        np.testing.assert_array_equal(res.labels, truth[keep])
        for p in drop:
            m = truth[p]
            assert res.status[m] == STATUS_ESTIMATED
            assert np.linalg.norm(res.positions[m] - pts[p]) < 3.0
            assert res.confidence[m] < full.confidence[m]


def _symmetric_set(rng, with_neighbour_data=False):
    """A rectangle 'head' (symmetric under a left/right swap) beside an asymmetric 'thorax'."""
    head = np.array([[-60.0, 50, 0], [60, 50, 0], [-60, -50, 0], [60, -50, 0]])
    placed = []
    while True:
        thorax = rng.uniform(-120, 120, (5, 3))
        if asymmetric(thorax, placed):
            break
    names = ["LF", "RF", "LB", "RB"] + [f"t{i}" for i in range(5)]
    groups = {"head": names[:4], "thorax": names[4:]}
    offset = np.array([0.0, 0, -350])
    if not with_neighbour_data:
        return markerset_from_positions(names, groups, np.concatenate([head, thorax]), spread_mm=1.0), head, thorax + offset
    # fit cross-group ranges from trajectories where the head turns a little on the thorax
    traj = []
    for i in range(60):
        rot = Rotation.from_rotvec(rng.normal(0, 0.1, 3))
        body = Rotation.random(random_state=i)
        frame = np.concatenate([rot.apply(head), thorax + offset])
        traj.append(body.apply(frame) + rng.normal(0, 0.3, frame.shape))
    return markerset_from_trajectories(np.array(traj), names, groups), head, thorax + offset


def test_symmetric_group_is_ambiguous_not_wrong():
    rng = np.random.default_rng(2)
    ms, head, thorax = _symmetric_set(rng)
    lab = Labeler(ms)
    for i in range(5):
        rot = Rotation.random(random_state=100 + i)
        pts = rot.apply(np.concatenate([head, thorax]))
        res = lab.label_frame(pts)
        assert np.all(res.labels[:4] == -1)
        assert np.all(res.status[:4] == STATUS_AMBIGUOUS)
        assert np.all(np.isnan(res.positions[:4]))
        np.testing.assert_array_equal(res.labels[4:], np.arange(4, 9))


def test_neighbours_break_a_symmetric_tie():
    rng = np.random.default_rng(2)
    ms, head, thorax = _symmetric_set(rng, with_neighbour_data=True)
    lab = Labeler(ms)
    for i in range(5):
        rot = Rotation.random(random_state=200 + i)
        pts = rot.apply(np.concatenate([head, thorax])) + rng.normal(0, 0.3, (9, 3))
        perm = rng.permutation(9)
        res = lab.label_frame(pts[perm])
        np.testing.assert_array_equal(res.labels, perm)
        assert np.all(res.status == STATUS_OBSERVED)


def test_child_group_found_from_parent_ranges():
    """A 2-marker 'thigh' hanging from a rigid 'pelvis', found with the learned ranges."""
    rng = np.random.default_rng(8)
    pelvis = np.array([[-120.0, 60, 0], [130, 70, 10], [-100, -80, 30], [90, -60, -20]])
    thigh = np.array([[40.0, 90, -250], [60, 30, -420]])
    hip = np.array([80.0, 0, -60])
    names = ["LF", "RF", "LB", "RB", "THI", "KNE"]
    groups = {"pelvis": names[:4], "thigh": names[4:]}

    def frame(i):
        flex = Rotation.from_rotvec([rng.uniform(-0.4, 0.4), 0, 0])
        leg = flex.apply(thigh - hip) + hip
        body = Rotation.from_rotvec([0, 0, rng.uniform(0, 2 * np.pi)])
        return body.apply(np.concatenate([pelvis, leg])) + rng.normal(0, 0.5, (6, 3)) + [0, 0, 1000]

    traj = np.array([frame(i) for i in range(80)])
    ms = markerset_from_trajectories(traj, names, groups, parents={"thigh": "pelvis"})
    lab = Labeler(ms)
    for i in range(10):
        pts = frame(i)
        perm = rng.permutation(6)
        res = lab.label_frame(np.concatenate([pts[perm], [[2000.0, 0, 0]]]))
        np.testing.assert_array_equal(res.labels, np.r_[perm, -1])
    # without the pelvis the thigh cannot be placed: missing, not guessed
    res = lab.label_frame(frame(0)[4:])
    assert np.all(res.labels == -1)
    assert np.all(res.status == STATUS_MISSING)


# ----------------------------------------------------------------------------- robustness
@pytest.mark.parametrize(
    "points",
    [
        np.zeros((0, 3)),
        [],
        np.full((7, 3), np.nan),
        np.array([[0.0, 0, 0], [np.inf, 1, 1]]),
        np.ones((5, 3)),
        np.arange(30).reshape(10, 3),
    ],
    ids=["empty", "empty-list", "all-nan", "inf", "coincident", "integers"],
)
def test_frame_content_never_raises(points, caplog):
    rng = np.random.default_rng(0)
    ms, _ = random_set(rng)
    res = Labeler(ms).label_frame(points)
    n = np.asarray(points).reshape(-1, 3).shape[0] if np.asarray(points).size else 0
    assert res.labels.shape == (n,) and np.all(res.labels == -1)
    assert res.positions.shape == (ms.n_markers, 3)
    assert res.status.dtype == np.int8
    assert "labeling failed" not in caplog.text


def test_duplicated_points_and_nan_rows():
    rng = np.random.default_rng(1)
    ms, centres = random_set(rng)
    pts, truth = pose_frame(ms, centres, rng)
    k = len(pts)
    doubled = np.concatenate([pts, pts, np.full((3, 3), np.nan)])
    res = Labeler(ms).label_frame(doubled)
    np.testing.assert_array_equal(res.labels[:k], truth)
    assert np.all(res.labels[k:] == -1)


def test_thousand_ghosts(caplog):
    rng = np.random.default_rng(2)
    ms, centres = random_set(rng)
    pts, truth = pose_frame(ms, centres, rng, noise_mm=0.5)
    ghosts = rng.uniform([-500, -500, 500], [1500, 500, 1500], (1000, 3))
    res = Labeler(ms).label_frame(np.concatenate([pts, ghosts]))
    assert res.labels.shape == (len(pts) + 1000,)
    assert "labeling failed" not in caplog.text
    wrong = (res.labels[: len(pts)] >= 0) & (res.labels[: len(pts)] != truth)
    assert wrong.sum() <= 2  # a dense ghost cloud may fake a few vertices, but the groups are found
    assert np.mean(res.labels[: len(pts)] == truth) > 0.8


@settings(max_examples=25, deadline=None)
@given(seed=seeds, n_ghosts=st.integers(0, 60))
def test_triangle_search_finds_every_congruent_triple(seed, n_ghosts):
    """The compiled range search gives exactly the ordered triples a brute-force scan finds."""
    from labeler.distances import _congruent_triples

    rng = np.random.default_rng(seed)
    ms, centres = random_set(rng)
    lab = Labeler(ms)
    pts, _ = pose_frame(ms, centres, rng, noise_mm=1.0, dropout=0.2)
    pts = np.concatenate([pts, rng.uniform([-300, -300, 700], [1300, 300, 1300], (n_ghosts, 3))])
    table = frame_table(pts)
    tris = lab.tables.tris
    tasks = np.arange(len(tris.group))
    t, i, j, k, res = _congruent_triples(table.d, table.bin_start, table.pair_i, table.pair_j, tris.length[tasks],
                                          tris.tol[tasks], 10**9)
    got = set(zip(t.tolist(), i.tolist(), j.tolist(), k.tolist()))
    assert len(got) == len(t)
    d = table.d
    n = len(table.x)
    want = set()
    distinct = np.ones((n, n, n), dtype=bool)  # every ordered (a, b, c) of three different points
    index = np.arange(n)
    distinct[index, index, :] = distinct[index, :, index] = distinct[:, index, index] = False
    for task in tasks.tolist():  # brute force over all n**3 triples, as arrays
        L, T = tris.length[task], tris.tol[task]
        ab, ac, bc = (np.abs(d - L[0]) <= T[0]), (np.abs(d - L[1]) <= T[1]), (np.abs(d - L[2]) <= T[2])
        a, b, c = np.nonzero(ab[:, :, None] & ac[:, None, :] & bc[None, :, :] & distinct)
        want |= {(task, int(x), int(y), int(z)) for x, y, z in zip(a, b, c)}
    assert got == want
    expect = (((np.stack([d[i, j], d[i, k], d[j, k]], 1) - tris.length[t]) / tris.tol[t]) ** 2).sum(axis=1)
    np.testing.assert_allclose(res, expect)


def test_tracking_recovers_after_a_corrupted_frame():
    rng = np.random.default_rng(6)
    ms, centres = random_set(rng, sizes=(4, 5, 4, 5))
    rots = [Rotation.random(random_state=i) for i in range(ms.n_groups)]
    frames, truths = [], []
    for t in range(12):
        pts, truth = [], []
        for g in range(ms.n_groups):
            mem = ms.group_members(g)
            r = Rotation.from_rotvec([0, 0, 0.05 * t]) * rots[g]
            pts.append(r.apply(ms.positions[mem]) + centres[g] + [3.0 * t, 0, 0])
            truth.append(mem)
        p, tr = np.concatenate(pts), np.concatenate(truth)
        perm = rng.permutation(len(p))
        frames.append(p[perm])
        truths.append(tr[perm])
    frames[5] = rng.uniform(-500, 2000, frames[5].shape)  # garbage
    frames[8] = frames[8] + [0, 0, 400.0]  # a jump far beyond the tracking gate
    tracker = Labeler(ms, tracking=True)
    cold = Labeler(ms)
    out = tracker.label_trial(np.array(frames))
    assert isinstance(out, TrialLabels) and out.labels.shape == (12, len(frames[0]))
    for t in range(12):
        if t == 5:
            continue
        np.testing.assert_array_equal(out.labels[t], truths[t], err_msg=f"frame {t}")
        np.testing.assert_array_equal(out.labels[t], cold.label_frame(frames[t]).labels)
    tracker.reset()
    np.testing.assert_array_equal(tracker.label_frame(frames[0]).labels, truths[0])


def test_label_trial_stacks_frames_and_ragged_input():
    rng = np.random.default_rng(3)
    ms, centres = random_set(rng)
    frames = [pose_frame(ms, centres, rng, noise_mm=0.5, dropout=0.2)[0] for _ in range(4)]
    lab = Labeler(ms)
    out = lab.label_trial(frames, trajectories=False)  # each frame's own answer
    k = max(len(f) for f in frames)
    assert out.labels.shape == (4, k) and out.positions.shape == (4, ms.n_markers, 3)
    assert out.elapsed_ms.shape == (4,) and np.all(out.elapsed_ms > 0)
    for t, f in enumerate(frames):
        one = lab.label_frame(f)
        np.testing.assert_array_equal(out.labels[t, : len(f)], one.labels)
        assert np.all(out.labels[t, len(f):] == -1)
        np.testing.assert_array_equal(out.status[t], one.status)
    assert out.names == ms.names
    empty = lab.label_trial(np.zeros((0, 5, 3)))
    assert empty.labels.shape == (0, 5)


def test_several_marker_sets():
    rng = np.random.default_rng(4)
    a, ca = random_set(rng)
    b, cb = random_set(rng)
    lab = Labeler([a, b])
    assert lab.names[0] == "a0_g0m0" and lab.markerset.n_markers == a.n_markers + b.n_markers
    pa, ta = pose_frame(a, ca, rng)
    pb, tb = pose_frame(b, cb + [0, 3000, 0], rng)
    res = lab.label_frame(np.concatenate([pa, pb]))
    np.testing.assert_array_equal(res.labels, np.r_[ta, tb + a.n_markers])
    assert isinstance(res, FrameLabels)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(tolerance_floor_mm=0), "tolerance_floor_mm=...\\): expected a positive"),
        (dict(tolerance_scale=-1), "tolerance_scale=...\\): expected a non-negative"),
        (dict(max_candidates=0), "max_candidates=...\\): expected a positive integer, got 0"),
        (dict(gate_scale="x"), "gate_scale=...\\): expected a number, got 'x'"),
        (dict(group_fill_frames=-1), "group_fill_frames=...\\): expected a non-negative integer, got -1"),
        (dict(group_pose_gate_mm=-2.0), "group_pose_gate_mm=...\\): expected a non-negative finite number, got -2.0"),
    ],
)
def test_bad_arguments_raise(kwargs, match):
    ms, _ = random_set(np.random.default_rng(0))
    with pytest.raises(LabelerError, match=match):
        Labeler(ms, **kwargs)


def test_bad_inputs_raise():
    ms, _ = random_set(np.random.default_rng(0))
    with pytest.raises(LabelerError, match="expected a MarkerSet or a sequence"):
        Labeler(3)
    lab = Labeler(ms)
    with pytest.raises(LabelerError, match=r"expected shape \(K, 3\), got \(4, 2\)"):
        lab.label_frame(np.zeros((4, 2)))
    with pytest.raises(LabelerError, match=r"expected shape \(T, K, 3\), got \(4, 2\)"):
        lab.label_trial(np.zeros((4, 2)))


# ----------------------------------------------------------------------------- building blocks
@settings(max_examples=30, deadline=None)
@given(seed=seeds, k=st.integers(0, 40))
def test_frame_table_symmetric_zero_diagonal_sorted(seed, k):
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(k, 3)) * 100
    if k:
        pts[rng.random(k) < 0.2] = np.nan
    t = frame_table(pts)
    np.testing.assert_allclose(t.d, t.d.T)
    np.testing.assert_array_equal(np.diag(t.d), 0)
    np.testing.assert_allclose(t.d, np.linalg.norm(t.x[:, None] - t.x[None], axis=2))
    n = len(t.x)
    assert sorted(zip(t.pair_i.tolist(), t.pair_j.tolist())) == [(i, j) for i in range(n) for j in range(i + 1, n)]
    bins = np.repeat(np.arange(len(t.bin_start) - 1), np.diff(t.bin_start))
    np.testing.assert_array_equal(bins, (t.d[t.pair_i, t.pair_j] / 4.0).astype(int))
    np.testing.assert_array_equal(t.x, pts[t.index])


def test_status_codes_have_one_home():
    import labeler.c3d_files as c3d_files
    import labeler.metrics as metrics
    import labeler.neighbours as nb
    import labeler.stream_answers as stream_answers
    import labeler.streaming as streaming
    from labeler.status import Status

    # c3d_files: the statuses written as C3D residuals; each module's codes are labeler.status's own
    for mod in (nb, metrics, c3d_files, streaming, stream_answers):
        names = [n for n in ("STATUS_OBSERVED", "STATUS_ESTIMATED", "STATUS_MISSING", "STATUS_AMBIGUOUS") if hasattr(mod, n)]
        assert names, mod.__name__
        for n in names:
            assert getattr(mod, n) is Status[n.removeprefix("STATUS_")], (mod.__name__, n)
    assert STATUS_ESTIMATED is Status.ESTIMATED and STATUS_MISSING is Status.MISSING
    assert [int(s) for s in Status] == [0, 1, 2, 3]
    assert [s.name for s in Status] == ["OBSERVED", "ESTIMATED", "MISSING", "AMBIGUOUS"]


@settings(max_examples=60, deadline=None)
@given(seed=seeds, c=st.integers(1, 9))
def test_packing_agrees_with_enumeration(seed, c):
    rng = np.random.default_rng(seed)
    group = rng.integers(0, 3, c)
    assign = np.array([rng.permutation(8)[:3] for _ in range(c)])
    assign[rng.random((c, 3)) < 0.2] = -1
    weight = rng.integers(1, 4, c).astype(float)
    comps = near_optimal_packings(group, assign, weight, margin=0.5)
    chosen = set(i for sols in comps for i in sols[0])

    def ok(sub):
        ps = [p for i in sub for p in assign[i] if p >= 0]
        gs = [group[i] for i in sub]
        return len(set(ps)) == len(ps) and len(set(gs)) == len(gs)

    best = max(sum(weight[list(s)]) for r in range(c + 1) for s in combinations(range(c), r) if ok(s))
    assert ok(sorted(chosen))
    assert sum(weight[list(chosen)]) == pytest.approx(best)
    for sols in comps:
        top = sum(weight[list(sols[0])])
        for s in sols:
            assert ok(s) and sum(weight[list(s)]) >= top - 0.5
