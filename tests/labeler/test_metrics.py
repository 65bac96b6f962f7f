"""Tests of labeler.metrics."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from labeler import metrics
from labeler.metrics import SCORE_KEYS, LabelingScore, MetricsError, score_labels


def naive_scores(true, pred, mask, m):
    """Per-point loops, straight from the definitions in the module docstring."""
    pts = [(a, b) for ta, pa, ma in zip(true, pred, mask) for a, b, k in zip(ta, pa, ma) if k]
    markers = [(a, b) for a, b in pts if a >= 0]
    ghosts = [(a, b) for a, b in pts if a < 0]
    acc = sum(a == b for a, b in markers) / len(markers) if markers else 1.0
    precs, recs, f1s = [], [], []
    for c in range(m):
        tp = sum(a == c and b == c for a, b in pts)
        fp = sum(b == c and a != c for a, b in pts)
        fn = sum(a == c and b != c for a, b in pts)
        if tp + fp:
            precs.append(tp / (tp + fp))
        if tp + fn:
            recs.append(tp / (tp + fn))
        if tp + fp + fn:
            f1s.append(2 * tp / (2 * tp + fp + fn))
    mean = lambda v: sum(v) / len(v) if v else 1.0  # noqa: E731
    wrong = sum(b >= 0 and a != b for a, b in markers)
    frames_ok = [all(a == b for a, b, k in zip(ta, pa, ma) if k) for ta, pa, ma in zip(true, pred, mask)]
    return {
        "accuracy": acc,
        "accuracy_all_points": sum(a == b for a, b in pts) / len(pts) if pts else 1.0,
        "ghost_rejection": sum(b < 0 for a, b in ghosts) / len(ghosts) if ghosts else math.nan,
        "precision": mean(precs),
        "recall": mean(recs),
        "f1": mean(f1s),
        "wrong_label_rate": wrong / len(markers) if markers else 0.0,
        "frames_fully_correct": sum(frames_ok) / len(frames_ok) if frames_ok else 1.0,
    }


@st.composite
def labelings(draw):
    t = draw(st.integers(1, 6))
    k = draw(st.integers(1, 8))
    m = draw(st.integers(1, 5))
    lab = st.integers(-1, m - 1)
    true = np.array(draw(st.lists(st.lists(lab, min_size=k, max_size=k), min_size=t, max_size=t)))
    pred = np.array(draw(st.lists(st.lists(lab, min_size=k, max_size=k), min_size=t, max_size=t)))
    mask = np.array(draw(st.lists(st.lists(st.booleans(), min_size=k, max_size=k), min_size=t, max_size=t)))
    return true, pred, mask, m


@settings(max_examples=150, deadline=None)
@given(labelings())
def test_scores_agree_with_naive_definitions(case):
    true, pred, mask, m = case
    s = score_labels(true, pred, n_markers=m, point_mask=mask)
    for key, v in naive_scores(true, pred, mask, m).items():
        assert getattr(s, key) == pytest.approx(v, nan_ok=True), key


@settings(max_examples=60, deadline=None)
@given(labelings(), st.randoms(use_true_random=False))
def test_shuffling_points_within_frames_changes_nothing(case, rnd):
    true, pred, mask, m = case
    t2, p2, k2 = true.copy(), pred.copy(), mask.copy()
    for f in range(true.shape[0]):
        perm = list(range(true.shape[1]))
        rnd.shuffle(perm)
        t2[f], p2[f], k2[f] = true[f, perm], pred[f, perm], mask[f, perm]
    assert score_labels(true, pred, n_markers=m, point_mask=mask) == score_labels(t2, p2, n_markers=m, point_mask=k2)


def test_perfect_labeling():
    true = np.array([[0, 1, 2, -1, -1], [2, 1, 0, -1, -1]])
    s = score_labels(true, true)
    assert (s.accuracy, s.precision, s.recall, s.f1, s.frames_fully_correct, s.wrong_label_rate) == (1, 1, 1, 1, 1, 0)
    assert s.n_points == 10 and s.n_ghost_points == 4 and s.n_labeled == 6 and s.n_wrong == 0


def test_leaving_a_marker_unlabeled_is_not_a_wrong_label():
    true = np.array([[0, 1, 2, -1]])
    s = score_labels(true, np.array([[0, 1, -1, -1]]))
    assert s.wrong_label_rate == 0.0 and s.accuracy == pytest.approx(2 / 3) and s.n_marker_points_unlabeled == 1
    assert s.accuracy_all_points == 0.75 and s.ghost_rejection == 1.0
    # a ghost given a marker's name is no marker sample: it lowers ghost rejection and precision
    s = score_labels(true, np.array([[0, 1, 2, 2]]))
    assert s.wrong_label_rate == 0.0 and s.accuracy == 1.0 and s.ghost_rejection == 0.0
    assert s.n_ghosts_labeled == 1 and s.precision == pytest.approx((1 + 1 + 0.5) / 3)
    # a marker given another's name is a wrong label
    s = score_labels(true, np.array([[0, 2, -1, -1]]))
    assert s.wrong_label_rate == pytest.approx(1 / 3) and s.n_wrong == 1


def test_ghosts_rejected_do_not_raise_accuracy():
    """More ghosts, all rejected, leave accuracy where it was (SOMA's all-points figure rises)."""
    true = np.array([[0, 1, 2, 3]])
    pred = np.array([[0, 1, -1, -1]])
    few = score_labels(true, pred, n_markers=4)
    many = score_labels(np.hstack([true, -np.ones((1, 40), int)]), np.hstack([pred, -np.ones((1, 40), int)]),
                        n_markers=4)
    assert few.accuracy == many.accuracy == 0.5
    assert many.accuracy_all_points > few.accuracy_all_points
    assert math.isnan(few.ghost_rejection) and many.ghost_rejection == 1.0


def test_clean_trial_labeled_perfectly_scores_one_everywhere():
    """No ghost in the truth: no empty ghost class pulls precision and recall below 1."""
    true = np.array([[0, 1, 2], [0, 1, 2]])
    pred = np.array([[0, 1, 2], [0, 1, -1]])
    s = score_labels(true, pred, n_markers=3)
    assert s.precision == 1.0 and s.recall == pytest.approx((1 + 1 + 0.5) / 3)
    s = score_labels(true, true, n_markers=3)
    assert (s.precision, s.recall, s.f1, s.accuracy) == (1.0, 1.0, 1.0, 1.0)


def test_status_position_and_time_metrics():
    t, m = 4, 3
    status = np.zeros((t, m), dtype=np.int8)
    status[0, 0] = metrics.STATUS_AMBIGUOUS
    status[1, 1] = status[2, 1] = status[3, 2] = metrics.STATUS_ESTIMATED
    truth = np.zeros((t, m, 3))
    est = truth.copy()
    est[1, 1] = [3.0, 4.0, 0.0]  # 5 mm
    est[2, 1] = [0.0, 0.0, 1.0]  # 1 mm
    truth[3, 2] = np.nan  # a real gap: not scored
    labels = np.zeros((t, 1), dtype=np.int64)
    s = score_labels(labels, labels, status=status, positions=est, true_positions=truth,
                     frame_ms=[1.0, 2.0, 3.0, 100.0])
    assert s.ambiguous_rate == pytest.approx(1 / 12) and s.n_ambiguous == 1
    assert s.n_estimated == 3 and s.n_estimated_scored == 2
    assert s.missing_error_mm_median == pytest.approx(3.0)
    assert s.missing_error_mm_p95 == pytest.approx(1 + 0.95 * 4)
    assert s.median_ms_per_frame == 2.5 and s.p99_ms_per_frame == pytest.approx(np.percentile([1, 2, 3, 100], 99))


def test_as_dict_keys_and_json():
    s = score_labels(np.array([[0, -1]]), np.array([[0, -1]]))
    d = s.as_dict()
    assert tuple(d)[: len(SCORE_KEYS)] == SCORE_KEYS
    assert all(k.startswith("n_") for k in tuple(d)[len(SCORE_KEYS):])
    assert math.isnan(d["missing_error_mm_median"]) and math.isnan(d["ambiguous_rate"])
    j = s.as_json_dict()
    assert j["missing_error_mm_median"] is None and j["accuracy"] == 1.0
    assert isinstance(s, LabelingScore)
    with pytest.raises(AttributeError):
        s.accuracy = 0.5


def test_status_codes_agree_with_the_search():
    search = pytest.importorskip("labeler.search")
    assert (metrics.STATUS_OBSERVED, metrics.STATUS_ESTIMATED, metrics.STATUS_MISSING, metrics.STATUS_AMBIGUOUS) == (
        search.STATUS_OBSERVED, search.STATUS_ESTIMATED, search.STATUS_MISSING, search.STATUS_AMBIGUOUS)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(true_labels=np.zeros(3), pred_labels=np.zeros(3)), r"true_labels: expected shape \(T, K\), got \(3,\)"),
        (dict(true_labels=np.zeros((2, 3)), pred_labels=np.zeros((2, 2))), r"pred_labels: expected shape \(2, 3\)"),
        (dict(true_labels=np.zeros((1, 2)), pred_labels=np.full((1, 2), 5), n_markers=3),
         r"pred_labels: expected labels in -1..2, got 5"),
        (dict(true_labels=np.zeros((1, 2)), pred_labels=np.zeros((1, 2)), point_mask=np.ones(2)),
         r"point_mask: expected shape \(1, 2\)"),
        (dict(true_labels=np.full((1, 2), 0.5), pred_labels=np.zeros((1, 2))), r"expected integer labels"),
        (dict(true_labels=np.zeros((2, 2)), pred_labels=np.zeros((2, 2)), status=np.zeros((3, 1))),
         r"status: expected shape \(2, M\), got \(3, 1\)"),
    ],
)
def test_bad_inputs(kwargs, match):
    with pytest.raises(MetricsError, match=match):
        score_labels(**kwargs)


def test_point_outcomes_classifies_every_marker_point():
    from labeler.metrics import OUTCOMES, point_outcomes

    # markers 0, 1 in group a; 2, 3 in group b; one frame, 6 slots (the last is padding)
    true = np.array([[0, 1, 2, 3, -1, 0]])
    pred = np.array([[0, 2, -1, -1, 3, -1]])
    status = np.array([[0, 0, 1, 3]], dtype=np.int8)  # 2 estimated, 3 ambiguous
    mask = np.array([[True, True, True, True, True, False]])
    out = point_outcomes(true, pred, status, [0, 0, 1, 1], ["a", "b"], point_mask=mask)
    assert out["a"] == dict(zip(OUTCOMES, [1, 1, 0, 0, 0, 0]))
    assert out["b"] == dict(zip(OUTCOMES, [0, 0, 1, 1, 0, 0]))
    assert sum(out["all"].values()) == 4  # ghosts and padding are no marker points
    status[0, 1] = 2  # marker 1 missing: its point was not found
    out = point_outcomes(true, np.array([[0, -1, 2, 3, -1, -1]]), status, [0, 0, 1, 1], ["a", "b"], point_mask=mask)
    assert out["a"]["not_found"] == 1 and out["b"]["correct"] == 2
    with pytest.raises(MetricsError, match=r"point_outcomes: expected true/pred \(T, K\), status \(T, 4\)"):
        point_outcomes(true, pred, status[:, :3], [0, 0, 1, 1], ["a", "b"])
