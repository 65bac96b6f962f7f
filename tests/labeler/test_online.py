"""The causal labeler (labeler.online): streaming, causality, recovery, bounded state, bad frames."""
import tracemalloc

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from labeler.online import OnlineLabeler, label_trial_online
from labeler.search import STATUS_ESTIMATED, STATUS_OBSERVED, Labeler, LabelerError

from asymmetric_sets import random_set, smooth_motion

_SET_CACHE = {}


def _markerset(seed=0):
    if seed not in _SET_CACHE:
        _SET_CACHE[seed] = random_set(np.random.default_rng(seed))
    return _SET_CACHE[seed]


def _frames(truth, rng, *, dropout=0.0, ghosts=0, noise_mm=0.0):
    """Shuffled points of each frame with their true labels: (T, K, 3) NaN-padded, (T, K) -1 ghost/pad."""
    t, m = truth.shape[:2]
    k = m + ghosts
    pts = np.full((t, k, 3), np.nan)
    lab = np.full((t, k), -1, dtype=np.int64)
    hidden = np.zeros((t, m), dtype=bool)
    for i in range(t):  # bursts of dropout: a hidden marker stays hidden a few frames
        if i:
            hidden[i] = hidden[i - 1] & (rng.random(m) < 0.7)
        hidden[i] |= rng.random(m) < dropout * 0.3
        keep = np.flatnonzero(~hidden[i])
        x = truth[i, keep] + rng.normal(0, noise_mm, (len(keep), 3)) if noise_mm else truth[i, keep]
        g = truth[i].mean(axis=0) + rng.uniform(-400, 400, (ghosts, 3))
        allp = np.concatenate([x, g])
        alll = np.concatenate([keep, np.full(ghosts, -1)])
        order = rng.permutation(len(allp))
        pts[i, : len(allp)] = allp[order]
        lab[i, : len(allp)] = alll[order]
    return pts, lab


def _trial(seed=0, n_frames=60, **kw):
    ms, centres = _markerset(seed % 3)
    rng = np.random.default_rng(seed)
    truth = smooth_motion(ms, centres, rng, n_frames)
    pts, lab = _frames(truth, rng, **kw)
    return ms, truth, pts, lab


def _wrong(pred, lab):
    return (pred >= 0) & (pred != lab)


# ----------------------------------------------------------------------------- labeling
def test_smooth_trial_with_dropout_and_ghosts_is_labeled_and_never_wrong():
    ms, _, pts, lab = _trial(1, 80, dropout=0.2, ghosts=3)
    res = label_trial_online(Labeler(ms), pts)
    present = lab >= 0
    assert not _wrong(res.labels, lab).any()
    assert (res.labels[present] == lab[present]).mean() >= 0.97


def test_a_label_persists_on_its_trajectory_when_the_search_cannot_name_it():
    # two markers of a 4-marker group only: the search needs 3, the trajectory keeps what it learned
    ms, truth, pts, lab = _trial(2, 40)
    g0 = ms.group_members(0)
    online = OnlineLabeler(ms)
    for i in range(20):
        online.push(pts[i])
    few = truth[20:, g0[:2]]
    for i in range(20):
        r = online.push(few[i])
        assert r.labels.tolist() == g0[:2].tolist()


def test_hidden_markers_of_a_posed_group_are_estimated():
    ms, truth, _, _ = _trial(3, 10)
    online = OnlineLabeler(ms)
    g = ms.group_members(1)
    for i in range(10):
        r = online.push(truth[i, g[1:]])
    assert r.status[g[0]] == STATUS_ESTIMATED
    assert np.linalg.norm(r.positions[g[0]] - truth[9, g[0]]) < 1.0
    assert np.all(r.status[g[1:]] == STATUS_OBSERVED)


def _no_search(ms, k):
    """A per-frame search answer that names nothing: only the stream's own state can label."""
    from labeler.search import FrameLabels

    m = ms.n_markers
    return FrameLabels(np.full(k, -1, np.int64), np.full((m, 3), np.nan), np.full(m, 2, np.int8), np.zeros(m),
                       ms.names)


def test_rotation_vectors_and_matrices_match_scipy():
    from labeler.stream_tracker import rotation_matrices, rotation_vectors

    w = np.random.default_rng(0).normal(size=(50, 3))
    w[:5] *= 1e-9  # nearly no rotation
    want = Rotation.from_rotvec(w).as_matrix()
    np.testing.assert_allclose(rotation_matrices(w), want, atol=1e-12)
    np.testing.assert_allclose(rotation_matrices(rotation_vectors(want)), want, atol=1e-9)


def _slid(truth, g, mk, start, mm_per_frame):
    """The truth with marker ``mk`` of group ``g`` sliding off its place from frame ``start`` (the skin moving)."""
    out = truth.copy()
    away = truth[start, mk] - truth[start, g].mean(axis=0)
    away /= np.linalg.norm(away)
    n = np.arange(len(truth)) - start
    out[:, mk] += np.maximum(n, 0)[:, None] * mm_per_frame * away
    return out


@pytest.mark.parametrize("check, shape_rate", [(True, 0.0), (False, 0.0), (False, 0.5)])
def test_a_marker_sliding_slowly_off_its_group_keeps_its_label(check, shape_rate):
    # 1.5 mm a frame for 40 frames: 60 mm off where the group's learned shape puts it, far past pose_check_mm;
    # kept by the drift allowance, or by the live shape following the skin (without either it is lost)
    ms, truth, _, _ = _trial(5, 50)
    g = ms.group_members(0)
    assert len(g) >= 4
    slid = _slid(truth, g, g[0], 10, 1.5)
    online = OnlineLabeler(ms, drift_step_mm=8.0 if check else 0.0, shape_rate=shape_rate)
    for i in range(10):
        online.push(slid[i])
    kept = []
    for i in range(10, 50):
        r = online.push(slid[i], search=_no_search(ms, ms.n_markers))
        kept.append(r.labels[g[0]] == g[0])
        assert not _wrong(r.labels, np.arange(ms.n_markers)).any()
    assert all(kept) if check or shape_rate else not all(kept)


def test_a_new_label_is_checked_by_distances_where_the_group_shows_a_line():
    # three markers of the group on a line do not fix its turn about that line: a pose check from them would
    # refuse the fourth marker wherever it really is
    from labeler.stream_poses import _width

    assert _width(np.array([[0.0, 0, 0], [100, 0, 0], [200, 0.5, 0]])) < 1.0
    assert _width(np.array([[0.0, 0, 0], [100, 0, 0], [0, 80, 0]])) > 30.0


def test_a_tracked_group_names_a_marker_back_from_a_long_gap_without_the_search():
    # the marker's trajectory ends (gap > max_gap); the group's moved-on pose names it on its first frame back
    ms, truth, _, _ = _trial(5, 40)
    g = ms.group_members(0)
    online = OnlineLabeler(ms, max_gap=2)
    for i in range(10):
        online.push(truth[i])
    others = np.setdiff1d(np.arange(ms.n_markers), g[:1])
    for i in range(10, 20):
        r = online.push(truth[i, others], search=_no_search(ms, len(others)))
        assert r.labels.tolist() == others.tolist()
    r = online.push(truth[20], search=_no_search(ms, ms.n_markers))
    assert r.labels.tolist() == list(range(ms.n_markers))


@pytest.mark.parametrize("rescue", [True, False])
def test_a_group_lost_for_long_is_found_again_by_the_group_search(rescue):
    # group 0 hidden longer than its pose is kept, then back with a search that names nothing: only the
    # group search (a triangle of its markers among the free points) can name it again
    ms, truth, _, _ = _trial(6, 100)
    g = ms.group_members(0)
    rest = np.setdiff1d(np.arange(ms.n_markers), g)
    online = OnlineLabeler(ms, rescue=rescue, pose_max_age=10, track_age=5)
    for i in range(5):
        online.push(truth[i])
    for i in range(5, 30):
        online.push(truth[i, rest])
    named = []
    for i in range(30, 36):
        r = online.push(truth[i], search=_no_search(ms, ms.n_markers))
        assert not _wrong(r.labels, np.arange(ms.n_markers)).any()
        named.append(np.all(r.labels[g] == g))
    assert any(named) == rescue
    if rescue:
        assert all(named[2:])


# ------------------------------------------------------------------------- interfaces
@pytest.mark.parametrize("lag", [0, 3])
def test_streaming_equals_label_trial_online(lag):
    ms, _, pts, _ = _trial(4, 40, dropout=0.2, ghosts=2)
    lab = Labeler(ms)
    batch = lab.label_trial(pts, online=True, lag=lag)
    online = OnlineLabeler(Labeler(ms), lag=lag)
    answers = [online.push(f) for f in pts]
    assert all(a is None for a in answers[:lag]) and all(a is not None for a in answers[lag:])
    answers = [a for a in answers if a is not None] + online.flush()
    assert len(answers) == len(pts) and online.n_pending == 0
    for i, a in enumerate(answers):
        np.testing.assert_array_equal(a.labels, batch.labels[i])
        np.testing.assert_array_equal(a.status, batch.status[i])
        np.testing.assert_array_equal(a.positions, batch.positions[i])
    assert batch.elapsed_ms.shape == (len(pts),) and np.all(batch.elapsed_ms > 0)


def test_label_trial_online_reuses_the_search_answers_given():
    ms, _, pts, _ = _trial(5, 30, dropout=0.2, ghosts=2)
    lab = Labeler(ms)
    own = lab.label_trial(pts, trajectories=False)
    a = label_trial_online(lab, pts, search=own)
    b = label_trial_online(lab, pts)
    np.testing.assert_array_equal(a.labels, b.labels)
    with pytest.raises(LabelerError, match="TrialLabels of these 30 frames"):
        label_trial_online(lab, pts, search=lab.label_trial(pts[:5], trajectories=False))


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**16), t=st.integers(0, 25), lag=st.integers(0, 4))
def test_causality_the_answer_for_frame_t_ignores_frames_after_t_plus_lag(seed, t, lag):
    ms, truth, pts, _ = _trial(seed, 30, dropout=0.2, ghosts=2)
    rng = np.random.default_rng(seed + 1)
    other = pts.copy()
    cut = t + lag + 1
    if cut < len(pts):  # frames after t + lag: other points altogether (a jump, ghosts, fewer rows)
        other[cut:] = np.nan
        other[cut:, : 8] = truth[cut:, :8][:, rng.permutation(8)] + rng.uniform(-300, 300, 3)
    a = label_trial_online(Labeler(ms), pts, lag=lag)
    b = label_trial_online(Labeler(ms), other, lag=lag)
    np.testing.assert_array_equal(a.labels[: t + 1], b.labels[: t + 1])
    np.testing.assert_array_equal(a.positions[: t + 1], b.positions[: t + 1])
    np.testing.assert_array_equal(a.status[: t + 1], b.status[: t + 1])


def test_lag_names_a_trajectory_in_the_frames_before_its_name_was_known():
    # a group seen by 2 markers for 5 frames, then by all: with a lag, the first frames get the labels too
    ms, truth, _, _ = _trial(6, 20)
    g = ms.group_members(0)
    frames = [truth[i, g[:2]] for i in range(5)] + [truth[i, g] for i in range(5, 20)]
    live = label_trial_online(Labeler(ms), frames, lag=0).labels
    lagged = label_trial_online(Labeler(ms), frames, lag=6).labels
    assert np.all(live[:5, :2] == -1)
    assert lagged[:5, :2].tolist() == [g[:2].tolist()] * 5
    assert np.array_equal(lagged[5:], live[5:])


# --------------------------------------------------------------------------- recovery
def _resume_clean(ms, truth, online, start, n=30):
    """Push clean frames from ``start``: the last (relative) frame with a wrong label, -1 for none;
    and the frames after which every point has its label back."""
    rng = np.random.default_rng(0)
    last_wrong, last_short = -1, -1
    for i in range(n):
        order = rng.permutation(ms.n_markers)
        r = online.push(truth[start + i, order])
        if np.any(_wrong(r.labels, order)):
            last_wrong = i
        if np.any(r.labels != order):
            last_short = i
    return last_wrong, last_short + 1


def test_recovery_from_swapped_trajectory_labels():
    ms, truth, _, _ = _trial(7, 60)
    online = OnlineLabeler(ms)
    for i in range(20):
        online.push(truth[i])
    g = ms.group_members(1)
    state = online._stream  # corrupt the state: two trajectories' labels (and votes) swapped
    rows = [int(np.flatnonzero(state._tr_label == g[0])[0]), int(np.flatnonzero(state._tr_label == g[1])[0])]
    state._tr_label[rows] = state._tr_label[rows[::-1]]
    state._tr_score[rows] = state._tr_score[rows[::-1]]
    wrong, back = _resume_clean(ms, truth, online, 20)
    assert wrong < 10 and back <= 10


def test_recovery_from_a_teleported_group_pose_and_trajectories():
    ms, truth, _, _ = _trial(8, 60)
    online = OnlineLabeler(ms)
    for i in range(20):
        online.push(truth[i])
    g = 2
    # corrupt the state: the group's pose and trajectories elsewhere
    online._stream._pose_t[g] += [400.0, -250.0, 100.0]
    rows = np.isin(online._stream._tr_label, ms.group_members(g))
    online._stream._tr_pos[rows] += [400.0, -250.0, 100.0]
    wrong, back = _resume_clean(ms, truth, online, 20)
    assert wrong < 10 and back <= 10


def test_recovery_from_a_group_that_jumps_in_the_data():
    ms, truth, _, _ = _trial(9, 60)
    jumped = truth.copy()
    jumped[25:, ms.group_members(0)] += [300.0, 0, 0]
    online = OnlineLabeler(ms)
    for i in range(25):
        online.push(jumped[i])
    wrong, back = _resume_clean(ms, jumped, online, 25)
    assert wrong < 10 and back <= 10


def test_recovery_after_twenty_frames_of_ghosts_only():
    ms, truth, _, _ = _trial(10, 70)
    online = OnlineLabeler(ms)
    rng = np.random.default_rng(3)
    for i in range(20):
        online.push(truth[i])
    for i in range(20, 40):  # the markers hidden, ghosts where they were and around
        online.push(truth[i][rng.permutation(ms.n_markers)] + rng.normal(0, 40, (ms.n_markers, 3)))
    wrong, back = _resume_clean(ms, truth, online, 40)
    assert wrong < 10 and back <= 10


def test_reset_starts_again_from_the_search():
    ms, truth, _, _ = _trial(11, 30)
    online = OnlineLabeler(ms, lag=2)
    for i in range(10):
        online.push(truth[i])
    online.reset()
    assert online.n_pending == 0
    assert online.push(truth[10]) is None
    online.push(truth[11])
    assert online.push(truth[12]).labels.tolist() == list(range(ms.n_markers))


# ---------------------------------------------------------------------- bounded state
def test_state_stays_bounded_over_a_long_trial():
    ms, centres = _markerset(0)
    rng = np.random.default_rng(12)
    truth = smooth_motion(ms, centres, rng, 200)
    online = OnlineLabeler(Labeler(ms), lag=5)
    sizes = []
    tracemalloc.start()
    try:
        for i in range(1500):
            f = truth[i % 200] if (i // 200) % 2 == 0 else truth[199 - i % 200]  # back and forth, forever
            pts = np.concatenate([f, f.mean(axis=0) + rng.uniform(-500, 500, (4, 3))])  # fresh ghosts
            online.push(pts[rng.permutation(len(pts))])
            if i in (300, 1499):
                sizes.append(tracemalloc.get_traced_memory()[0])
            assert len(online._stream._tr_id) <= (online._stream.max_gap + 2) * len(pts)
            assert len(online._stream._ended_id) <= (online.lag + online._stream.max_gap + 4) * len(pts)
            assert online.n_pending <= online.lag
    finally:
        tracemalloc.stop()
    assert sizes[1] - sizes[0] < 200_000  # bytes: no growth with the trial's length


# ---------------------------------------------------------------------- never raises
def test_never_raises_on_bad_frames_and_labels_again_after_them():
    ms, truth, _, _ = _trial(13, 40)
    online = OnlineLabeler(ms, lag=1)
    rng = np.random.default_rng(0)
    bad = [
        np.zeros((0, 3)),
        np.full((5, 3), np.nan),
        np.concatenate([truth[2], np.full((3, 3), np.nan)]),
        np.concatenate([truth[3], truth[3]]),  # every point twice
        np.concatenate([truth[4], truth[4].mean(axis=0) + rng.uniform(-800, 800, (1000, 3))]),
        np.full((4, 3), np.inf),
        np.array([[1e300, -1e300, 0.0]] * 3),
    ]
    for i, f in enumerate([truth[0], truth[1]] + bad):
        r = online.push(f)
        if r is not None:
            assert r.labels.shape[0] in {len(x) for x in [truth[0], truth[1]] + bad}
    for i in range(10, 30):
        r = online.push(truth[i])
    assert r.labels.tolist() == list(range(ms.n_markers))


@pytest.mark.parametrize("points, match", [
    (np.zeros((4, 2)), r"expected shape \(K, 3\), got \(4, 2\)"),
    ("abc", "expected a \\(K, 3\\) float array"),
])
def test_a_frame_of_the_wrong_shape_is_refused_clearly(points, match):
    ms, _ = _markerset(0)
    with pytest.raises(LabelerError, match=match):
        OnlineLabeler(ms).push(points)


@pytest.mark.parametrize("kwargs, match", [
    ({"lag": -1}, r"lag=...\): expected a non-negative integer, got -1"),
    ({"lag": 1.5}, "lag"),
    ({"decay": 0.0}, r"decay=...\): expected a number in \(0, 1\]"),
    ({"pose_gate_mm": -3}, "pose_gate_mm"),
    ({"wobble": 1}, r"unknown options \['wobble'\]"),
    ({"velocity_smoothing": 1.0}, r"velocity_smoothing=...\): expected a number in \[0, 1\)"),
])
def test_bad_options_raise(kwargs, match):
    ms, _ = _markerset(0)
    with pytest.raises(LabelerError, match=match):
        OnlineLabeler(ms, **kwargs)


# ------------------------------------------------------------------------------- CLI
@pytest.fixture
def trial_files(tmp_path):
    import yaml

    from labeler.trials import Trial, write_c3d

    ms, truth, _, _ = _trial(14, 120)
    trial = Trial(tuple(ms.names), truth, 100.0, "synthetic")
    c3d = tmp_path / "trial.c3d"
    write_c3d(c3d, trial.labels, trial.points, rate_hz=trial.rate_hz)
    groups = tmp_path / "groups.yaml"
    spec = {"groups": {g: [ms.names[i] for i in ms.group_members(g)] for g in ms.group_names}}
    groups.write_text(yaml.safe_dump(spec))
    return c3d, groups, tmp_path


def test_cli_evaluate_and_label_online(trial_files, capsys):
    import json

    from labeler.cli import main

    c3d, groups, d = trial_files
    assert main(["evaluate", str(c3d), "--groups", str(groups), "--online", "--lag", "3", "--dropout", "0.1",
                 "--ghosts", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["online"] is True and out["lag"] == 3
    assert out["accuracy"] >= 0.97 and out["wrong_label_rate"] == 0.0
    ms_path = d / "ms.yaml"
    assert main(["fit", str(c3d), "--groups", str(groups), "--out", str(ms_path)]) == 0
    report = d / "report.json"
    assert main(["label", str(c3d), "--markers", str(ms_path), "--out", str(d / "out.trc"), "--online",
                 "--report", str(report)]) == 0
    rep = json.loads(report.read_text())
    assert rep["online"] is True and rep["n_points_labeled"] == rep["n_points"]


def test_cli_lag_needs_online(trial_files, capsys):
    from labeler.cli import main

    c3d, groups, _ = trial_files
    code = main(["evaluate", str(c3d), "--groups", str(groups), "--lag", "2"])
    assert code == 2
    assert "--lag: expected together with --online" in capsys.readouterr().err


@pytest.mark.parametrize("relink_mm", [30.0, 0.0])
def test_a_trajectory_back_from_a_gap_does_not_take_a_neighbours_point(relink_mm):
    # marker a hides for 3 frames; its neighbour b (40 mm away, hidden long enough for its own trajectory
    # to end) comes back while a is away: the gate of a's waiting trajectory reaches b's point, but its
    # group's pose (fitted to the three markers in view) puts a 40 mm from it
    from labeler.markerset import markerset_from_positions

    pos = np.array([[0.0, 0, 0], [40, 0, 0], [150, 20, 0], [10, 130, 10], [80, 60, 110]])
    ms = markerset_from_positions(list("abcde"), {"g": list("abcde")}, pos)
    frames = []
    for i in range(20):
        seen = [2, 3, 4] + ([] if 3 <= i < 13 else [1]) + ([] if 10 <= i < 16 else [0])
        frames.append(pos[seen] + [0.5 * i, 0, 0])
    online = OnlineLabeler(ms, relink_mm=relink_mm)
    for i in range(13):
        online.push(frames[i], search=None if i < 3 else _no_search(ms, len(frames[i])))
    r = online.push(frames[13], search=_no_search(ms, len(frames[13])))
    b = 3  # b's point in frame 13: the markers in view are c, d, e, b
    assert (r.labels[b] != 0) if relink_mm else (r.labels[b] == 0)


def _given(ms, k, named, conf):
    """A per-frame search answer naming the points ``named`` ({point: marker}) with confidence ``conf``."""
    from labeler.search import FrameLabels

    m = ms.n_markers
    labels = np.full(k, -1, np.int64)
    confidence = np.zeros(m)
    for p, mk in named.items():
        labels[p] = mk
        confidence[mk] = conf
    return FrameLabels(labels, np.full((m, 3), np.nan), np.full(m, 2, np.int8), confidence, ms.names)


@pytest.mark.parametrize("duel_min", [3, 0])
def test_a_wrong_group_gives_way_to_a_fuller_answer_of_the_search(duel_min):
    # the state corrupted soon after a start (as a wrong cold-start answer leaves it): two trajectories of
    # group h carry, with strong votes, two labels of group g, whose own trajectories lost theirs; then the
    # search names g's own points (3 or more, less confidently) and says nothing of h's: g's fuller answer
    # elsewhere drops the wrong labels at once (duel_min 0: they are given in that frame, and only the
    # group's later checks drop them)
    ms, truth, _, _ = _trial(12, 30)
    sizes = np.array([len(ms.group_members(i)) for i in range(ms.n_groups)])
    g = int(np.flatnonzero(sizes >= 3)[0])
    h = int(np.flatnonzero((sizes >= 2) & (np.arange(ms.n_groups) != g))[0])
    mg, mh = ms.group_members(g), ms.group_members(h)
    online = OnlineLabeler(ms, duel_min=duel_min, skip_search=0)
    every = np.arange(ms.n_markers)
    for i in range(3):
        online.push(truth[i])
    state = online._stream
    for mk in mg:
        state._tr_score[state._tr_label == mk] = 0.0
        state._tr_label[state._tr_label == mk] = -1
    for a, b in zip(mh[:2], mg[:2]):
        j = np.flatnonzero(state._tr_label == a)[0]
        state._tr_label[j] = b
        state._tr_score[j] = 0.0
        state._tr_score[j, b] = 5.0
        state._tr_hits[j] = 0  # no search named it so
    wrong_at = []
    for i in range(3, 9):
        r = online.push(truth[i], search=_given(ms, ms.n_markers, {int(p): int(p) for p in mg}, 0.75))
        if np.any(_wrong(r.labels, every)):
            wrong_at.append(i)
    if duel_min:
        assert not wrong_at and r.labels[mg].tolist() == mg.tolist()
    else:
        assert wrong_at[:1] == [3]
