"""Labeling metrics, as SOMA reports them.

Inputs are per observed point (T frames, K point slots per frame): the true
label of every point (a marker index, or -1 for a ghost) and the predicted
label; plus, per marker (M), the labeler's status and positions against the
true positions, and the time spent per frame.

Definitions (a *point* is a present slot: ``point_mask`` True; absent slots,
e.g. NaN padding rows, are ignored; a *marker sample* is a point whose true
label is a marker, a *ghost* one whose true label is -1):

- **accuracy**: fraction of marker samples given their true label. Ghosts
  are apart: a rejected ghost is not a correct answer here (counted so, a
  run with more ghosts would score higher), it is ``ghost_rejection``.
- **ghost_rejection**: ghosts left unlabeled divided by all ghosts; NaN when
  the trial has no ghost.
- **accuracy_all_points**: SOMA's accuracy, for comparison with the
  literature: fraction of all points, ghosts included, whose predicted
  label equals the true one (a ghost left unlabeled is correct).
- **precision, recall, f1**: per marker class c, over all points of all
  frames: TP = true c and predicted c, FP = predicted c but not true c (a
  ghost named c included), FN = true c but not predicted c (left unlabeled
  included); precision_c = TP / (TP + FP) over the classes predicted at
  least once, recall_c = TP / (TP + FN) over the classes that occur in the
  truth, f1_c = 2 TP / (2 TP + FP + FN) over the classes that occur in
  either. The reported values are these unweighted means (macro average);
  no class is empty, so a clean trial labeled perfectly scores 1; 1.0 when
  there is no class to average.
- **frames_fully_correct**: fraction of frames in which every point has its
  true label (a frame without points counts as correct).
- **wrong_label_rate**: marker samples given another marker's name,
  divided by all marker samples (ghosts apart, like accuracy); 0 when there
  are none. The worst failure: a wrong name is worse than no name. A ghost
  given a name lowers ``ghost_rejection`` (and ``precision``).
- **ambiguous_rate**: marker samples (t, m) with status AMBIGUOUS divided by
  all T * M marker samples.
- **missing_error_mm_median, missing_error_mm_p95**: over the marker samples
  with status ESTIMATED whose true position is known, the distance (mm)
  from the estimate to the truth; NaN when there are none.
- **median_ms_per_frame, p99_ms_per_frame**: of the per-frame labeling times.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from labeler.errors import LabelerError
from .status import STATUS_AMBIGUOUS, STATUS_ESTIMATED, STATUS_MISSING, STATUS_OBSERVED

__all__ = ["LabelingScore", "MetricsError", "score_labels", "SCORE_KEYS", "OUTCOMES", "point_outcomes"]


SCORE_KEYS = (
    "accuracy",
    "precision",
    "recall",
    "f1",
    "frames_fully_correct",
    "wrong_label_rate",
    "ambiguous_rate",
    "missing_error_mm_median",
    "missing_error_mm_p95",
    "median_ms_per_frame",
    "p99_ms_per_frame",
    "ghost_rejection",
    "accuracy_all_points",
)
"""The metric keys of :meth:`LabelingScore.as_dict`, in order (counts follow)."""


class MetricsError(LabelerError):
    """Arrays given to the metrics have inconsistent shapes or values."""


@dataclass(frozen=True)
class LabelingScore:
    """Labeling quality of a trial (see the module notes for the definitions).

    Rates are fractions in [0, 1]; errors in mm; times in ms; NaN where a
    quantity is undefined (no estimated markers, no times given).
    """

    accuracy: float
    precision: float
    recall: float
    f1: float
    frames_fully_correct: float
    wrong_label_rate: float
    ambiguous_rate: float
    missing_error_mm_median: float
    missing_error_mm_p95: float
    median_ms_per_frame: float
    p99_ms_per_frame: float
    ghost_rejection: float = math.nan
    accuracy_all_points: float = math.nan
    n_frames: int = 0
    n_markers: int = 0
    n_points: int = 0
    n_ghost_points: int = 0
    n_labeled: int = 0
    n_wrong: int = 0
    n_marker_points: int = 0
    n_ghosts_labeled: int = 0
    n_marker_points_unlabeled: int = 0
    n_estimated: int = 0
    n_estimated_scored: int = 0
    n_ambiguous: int = 0

    def as_dict(self) -> dict:
        """Metrics under the keys of :data:`SCORE_KEYS`, then the counts (``n_*``).

        Examples
        --------
        >>> import numpy as np
        >>> s = score_labels(np.array([[0, 1, -1]]), np.array([[0, 1, -1]]), n_markers=2)
        >>> d = s.as_dict()
        >>> list(d)[:4], d["accuracy"], d["wrong_label_rate"]
        (['accuracy', 'precision', 'recall', 'f1'], 1.0, 0.0)
        """
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def as_json_dict(self) -> dict:
        """:meth:`as_dict` with NaN replaced by None (valid JSON)."""
        return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in self.as_dict().items()}


def _as_labels(a, name):
    x = np.asarray(a)
    if x.ndim != 2:
        raise MetricsError(f"{name}: expected shape (T, K), got {x.shape}")
    if x.size and not np.issubdtype(x.dtype, np.integer):
        if not np.all(np.equal(np.mod(x, 1), 0)):
            raise MetricsError(f"{name}: expected integer labels (marker index or -1), got dtype {x.dtype}")
    return x.astype(np.int64)


def score_labels(
    true_labels,
    pred_labels,
    *,
    n_markers: int | None = None,
    point_mask=None,
    status=None,
    positions=None,
    true_positions=None,
    frame_ms=None,
) -> LabelingScore:
    """Score predicted labels of observed points against the truth.

    Parameters
    ----------
    true_labels, pred_labels : (T, K) int
        Marker index of each point slot, -1 for a ghost / unlabeled point.
    n_markers : int, optional
        M; default ``max label + 1``, or the width of ``status``.
    point_mask : (T, K) bool, optional
        Which slots hold a point (default all).
    status : (T, M) int8, optional
        The labeler's status per marker (0 observed, 1 estimated, 2 missing,
        3 ambiguous); needed for ``ambiguous_rate`` and the missing error.
    positions, true_positions : (T, M, 3) float, mm, optional
        The labeler's marker positions (estimates included) and the truth
        (NaN where unknown).
    frame_ms : (T,) float, optional
        Labeling time of each frame.

    Returns
    -------
    LabelingScore

    Examples
    --------
    >>> import numpy as np
    >>> true = np.array([[0, 1, 2, -1], [0, 1, 2, -1]])
    >>> pred = np.array([[0, 1, 2, -1], [0, 2, 1, -1]])
    >>> s = score_labels(true, pred)
    >>> s.accuracy, s.wrong_label_rate, s.ghost_rejection, s.accuracy_all_points
    (0.6666666666666666, 0.3333333333333333, 1.0, 0.75)
    """
    tl = _as_labels(true_labels, "true_labels")
    pl = _as_labels(pred_labels, "pred_labels")
    if tl.shape != pl.shape:
        raise MetricsError(f"pred_labels: expected shape {tl.shape} (as true_labels), got {pl.shape}")
    t, k = tl.shape
    mask = np.ones((t, k), dtype=bool) if point_mask is None else np.asarray(point_mask, dtype=bool)
    if mask.shape != tl.shape:
        raise MetricsError(f"point_mask: expected shape {tl.shape}, got {mask.shape}")
    st = None if status is None else np.asarray(status)
    if st is not None and (st.ndim != 2 or st.shape[0] != t):
        raise MetricsError(f"status: expected shape ({t}, M), got {st.shape}")
    if n_markers is None:
        n_markers = st.shape[1] if st is not None else int(max(tl.max(initial=-1), pl.max(initial=-1)) + 1)
    m = int(n_markers)
    if st is not None and st.shape[1] != m:
        raise MetricsError(f"status: expected shape ({t}, {m}), got {st.shape}")
    for name, x in (("true_labels", tl), ("pred_labels", pl)):
        bad = mask & ((x < -1) | (x >= m))
        if bad.any():
            raise MetricsError(f"{name}: expected labels in -1..{m - 1}, got {int(x[bad][0])}")

    tv, pv = tl[mask], pl[mask]
    n_points = int(tv.size)
    correct = tv == pv
    is_marker = tv >= 0
    n_marker_points = int(is_marker.sum())
    n_ghosts = n_points - n_marker_points
    accuracy = float(correct[is_marker].mean()) if n_marker_points else 1.0
    accuracy_all = float(correct.mean()) if n_points else 1.0
    n_ghosts_labeled = int((~is_marker & (pv >= 0)).sum())
    ghost_rejection = 1.0 - n_ghosts_labeled / n_ghosts if n_ghosts else math.nan
    # per marker class (ghosts apart), index c
    tp = np.bincount(tv[correct & is_marker], minlength=m)
    pred_n = np.bincount(pv[pv >= 0], minlength=m)
    true_n = np.bincount(tv[is_marker], minlength=m)
    fp, fn = pred_n - tp, true_n - tp
    with np.errstate(invalid="ignore", divide="ignore"):
        prec = tp / np.maximum(pred_n, 1)
        rec = tp / np.maximum(true_n, 1)
        f1c = 2 * tp / np.maximum(2 * tp + fp + fn, 1)
    predicted, present, either = pred_n > 0, true_n > 0, (pred_n + true_n) > 0
    precision = float(prec[predicted].mean()) if predicted.any() else 1.0
    recall = float(rec[present].mean()) if present.any() else 1.0
    f1 = float(f1c[either].mean()) if either.any() else 1.0
    frame_ok = np.all(~mask | (tl == pl), axis=1)
    frames_fully_correct = float(frame_ok.mean()) if t else 1.0
    labeled = pv >= 0
    n_labeled = int(labeled.sum())
    n_wrong = int((is_marker & labeled & ~correct).sum())
    wrong_label_rate = n_wrong / n_marker_points if n_marker_points else 0.0
    n_unl = int((is_marker & (pv < 0)).sum())

    n_amb = n_est = n_est_scored = 0
    ambiguous_rate = math.nan
    med_err = p95_err = math.nan
    if st is not None:
        n_amb = int((st == STATUS_AMBIGUOUS).sum())
        ambiguous_rate = n_amb / st.size if st.size else 0.0
        est = st == STATUS_ESTIMATED
        n_est = int(est.sum())
        if positions is not None and true_positions is not None:
            p = np.asarray(positions, dtype=np.float64)
            q = np.asarray(true_positions, dtype=np.float64)
            for name, x in (("positions", p), ("true_positions", q)):
                if x.shape != (t, m, 3):
                    raise MetricsError(f"{name}: expected shape ({t}, {m}, 3), got {x.shape}")
            err = np.linalg.norm(p - q, axis=2)
            use = est & np.isfinite(err)
            n_est_scored = int(use.sum())
            if n_est_scored:
                med_err = float(np.median(err[use]))
                p95_err = float(np.percentile(err[use], 95))
    med_ms = p99_ms = math.nan
    if frame_ms is not None:
        ms = np.asarray(frame_ms, dtype=np.float64).ravel()
        if ms.size:
            med_ms, p99_ms = float(np.median(ms)), float(np.percentile(ms, 99))
    return LabelingScore(
        accuracy=accuracy,
        precision=precision,
        recall=recall,
        f1=f1,
        frames_fully_correct=frames_fully_correct,
        wrong_label_rate=float(wrong_label_rate),
        ambiguous_rate=float(ambiguous_rate),
        missing_error_mm_median=med_err,
        missing_error_mm_p95=p95_err,
        median_ms_per_frame=med_ms,
        p99_ms_per_frame=p99_ms,
        ghost_rejection=float(ghost_rejection),
        accuracy_all_points=accuracy_all,
        n_frames=int(t),
        n_markers=m,
        n_points=n_points,
        n_ghost_points=int((tv < 0).sum()),
        n_labeled=n_labeled,
        n_wrong=n_wrong,
        n_marker_points=n_marker_points,
        n_ghosts_labeled=n_ghosts_labeled,
        n_marker_points_unlabeled=n_unl,
        n_estimated=n_est,
        n_estimated_scored=n_est_scored,
        n_ambiguous=n_amb,
    )


OUTCOMES = ("correct", "wrong", "ambiguous", "estimated_though_seen", "observed_elsewhere", "not_found")
"""Outcomes of a marker's point, see :func:`point_outcomes`."""


def point_outcomes(true_labels, pred_labels, status, marker_group, group_names, *, point_mask=None) -> dict:
    """What became of every marker point, counted per group (for diagnosis).

    Each present point whose true label is a marker m has one outcome:
    ``correct`` (labeled m); ``wrong`` (labeled another marker); or, left
    unlabeled, by m's status in that frame: ``ambiguous``,
    ``estimated_though_seen`` (m estimated although its point was there),
    ``observed_elsewhere`` (m matched to another point) or ``not_found``
    (m missing: its group was not found).

    Parameters
    ----------
    true_labels, pred_labels : (T, K) int
    status : (T, M) int8
    marker_group : (M,) int
    group_names : (G,) sequence of str
    point_mask : (T, K) bool, optional

    Returns
    -------
    dict
        ``{group: {outcome: count}}`` over :data:`OUTCOMES`, plus ``"all"``.

    Examples
    --------
    >>> import numpy as np
    >>> out = point_outcomes([[0, 1, -1]], [[0, -1, 1]], [[0, 3]], [0, 0], ["g"])
    >>> out["g"]["correct"], out["g"]["ambiguous"], out["all"]["wrong"]
    (1, 1, 0)
    """
    tl = _as_labels(true_labels, "true_labels")
    pl = _as_labels(pred_labels, "pred_labels")
    st = np.asarray(status)
    mg = np.asarray(marker_group, dtype=np.int64)
    names = [str(g) for g in group_names]
    if pl.shape != tl.shape or st.ndim != 2 or st.shape[0] != tl.shape[0] or st.shape[1] != len(mg):
        raise MetricsError(
            f"point_outcomes: expected true/pred (T, K), status (T, {len(mg)}), got {tl.shape}, {pl.shape}, {st.shape}"
        )
    mask = np.ones(tl.shape, dtype=bool) if point_mask is None else np.asarray(point_mask, dtype=bool)
    out = {g: dict.fromkeys(OUTCOMES, 0) for g in names + ["all"]}
    rows, cols = np.nonzero(mask & (tl >= 0))
    for f, k in zip(rows.tolist(), cols.tolist()):
        m, p = tl[f, k], pl[f, k]
        if p == m:
            o = "correct"
        elif p >= 0:
            o = "wrong"
        else:
            o = {STATUS_AMBIGUOUS: "ambiguous", STATUS_ESTIMATED: "estimated_though_seen",
                 STATUS_OBSERVED: "observed_elsewhere"}.get(int(st[f, m]), "not_found")
        out[names[mg[m]]][o] += 1
        out["all"][o] += 1
    return out
