"""Evaluate the labeler on a labeled trial: fit, strip, corrupt, shuffle, label, score.

The pipeline of ``labeler evaluate``:

1. the marker set is fitted (:func:`labeler.markerset.markerset_from_trajectories`)
   on the first ``fit_frames`` frames of the trial, with their labels;
2. the labels of the remaining frames are stripped: each frame becomes a
   set of points whose true label is the marker it came from, or -1 for a
   point of a label that is in no group (CMU's ``RBAC-1``, Vicon's ``*39``
   slots), which the labeler must leave unlabeled like any ghost;
3. the points are corrupted by :func:`corrupt_points` (random dropout in
   bursts, ghost points near the body and a few stray ones, Gaussian noise)
   and shuffled in every frame;
4. every frame is labeled by :class:`labeler.search.Labeler` and timed, then
   the labels are agreed along trajectories (``trajectories=False``, the CLI's
   ``--frame-independent``, scores each frame's own answer);
5. the result is scored by :func:`labeler.metrics.score_labels` against the
   file's own labels. A real gap of the file is missing truth, not an
   error: it is no point, and an estimate made there is not scored.

The full body-based observation simulation (occlusion by cameras,
soft-tissue artifact) is :mod:`labeler.simulation`; :func:`corrupt_points`
is the small corruption of recorded data used here.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from labeler.errors import LabelerError
from .marker_groups import GroupSpec, load_groups
from .markerset import MarkerSet, markerset_from_trajectories
from .metrics import LabelingScore, point_outcomes, score_labels
from .trials import Trial

__all__ = ["Observations", "Evaluation", "EvaluationError", "corrupt_points", "evaluate_trial", "default_fit_frames"]

_log = logging.getLogger(__name__)


class EvaluationError(LabelerError):
    """The trial or the options cannot be evaluated as asked."""


@dataclass(frozen=True, eq=False)
class Observations:
    """Unlabeled, shuffled point sets of a trial with their ground truth.

    Parameters
    ----------
    points : (T, K, 3) float64, mm
        Points of each frame in random order; rows past the frame's count are NaN.
    truth : (T, K) int64
        True marker index of each point, -1 for a ghost or padding.
    point_mask : (T, K) bool
        True where a row holds a point.
    """

    points: np.ndarray
    truth: np.ndarray
    point_mask: np.ndarray


@dataclass(frozen=True, eq=False)
class Evaluation:
    """Result of :func:`evaluate_trial`.

    Parameters
    ----------
    score : LabelingScore
    markerset : MarkerSet
        The marker set fitted on the first frames.
    fit_frames : int
        Number of frames used to fit.
    test_frames : int
        Number of frames labeled and scored.
    outcomes : dict
        What became of the marker points, per group
        (:func:`labeler.metrics.point_outcomes`).
    """

    score: LabelingScore
    markerset: MarkerSet
    fit_frames: int
    test_frames: int
    outcomes: dict


def _rng(rng) -> np.random.Generator:
    return rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)


def _burst_dropout(shape, rate: float, burst_frames: float, rng) -> np.ndarray:
    """(T, N) bool mask, True = dropped: a two-state Markov chain per column.

    Bursts last ``burst_frames`` frames on average (geometric); the
    stationary fraction of dropped samples is ``rate``.
    """
    t, n = shape
    if rate <= 0 or t == 0 or n == 0:
        return np.zeros((t, n), dtype=bool)
    if rate >= 1:
        return np.ones((t, n), dtype=bool)
    p_stop = 1.0 / max(1.0, float(burst_frames))
    p_start = min(1.0, rate * p_stop / (1.0 - rate))
    u = rng.random((t, n))
    out = np.empty((t, n), dtype=bool)
    state = u[0] < rate
    out[0] = state
    for f in range(1, t):
        state = np.where(state, u[f] >= p_stop, u[f] < p_start)
        out[f] = state
    return out


def corrupt_points(
    points,
    truth,
    *,
    dropout: float = 0.0,
    ghosts: int = 0,
    noise_mm: float = 0.0,
    burst_frames: float = 10.0,
    stray_fraction: float = 0.2,
    rng=None,
) -> Observations:
    """Drop, add ghosts to, add noise to and shuffle labeled points.

    Parameters
    ----------
    points : (T, N, 3) float, mm
        Clean points (NaN where absent).
    truth : (N,) int
        True marker index of each column, -1 for a ghost column.
    dropout : float
        Fraction of marker samples (truth >= 0) removed, in bursts of
        ``burst_frames`` frames on average.
    ghosts : int
        Ghost points added to every frame: uniform in the bounding box of the
        frame's points, except a ``stray_fraction`` of them uniform in that
        box grown by 1000 mm on every side (stray reflections).
    noise_mm : float
        Standard deviation of Gaussian noise added to every coordinate.
    rng : numpy.random.Generator, int or None

    Returns
    -------
    Observations

    Examples
    --------
    >>> import numpy as np
    >>> pts = np.arange(24, dtype=float).reshape(2, 4, 3)
    >>> obs = corrupt_points(pts, np.array([0, 1, 2, -1]), ghosts=2, rng=0)
    >>> obs.points.shape, int(obs.point_mask.sum()), sorted(obs.truth[0].tolist())
    ((2, 6, 3), 12, [-1, -1, -1, 0, 1, 2])
    """
    x = np.asarray(points, dtype=np.float64)
    tr = np.asarray(truth, dtype=np.int64)
    if x.ndim != 3 or x.shape[2] != 3:
        raise EvaluationError(f"points: expected shape (T, N, 3), got {x.shape}")
    if tr.shape != (x.shape[1],):
        raise EvaluationError(f"truth: expected shape ({x.shape[1]},), got {tr.shape}")
    if not 0.0 <= dropout <= 1.0:
        raise EvaluationError(f"dropout: expected a rate in [0, 1], got {dropout}")
    if int(ghosts) != ghosts or ghosts < 0:
        raise EvaluationError(f"ghosts: expected a non-negative integer, got {ghosts}")
    if not (np.isfinite(noise_mm) and noise_mm >= 0):
        raise EvaluationError(f"noise_mm: expected a non-negative number, got {noise_mm}")
    ghosts = int(ghosts)
    gen = _rng(rng)
    t, n = x.shape[:2]
    x = np.where(np.all(np.isfinite(x), axis=2, keepdims=True), x, np.nan)
    drop = _burst_dropout((t, n), float(dropout), burst_frames, gen) & (tr >= 0)[None, :]
    x[drop] = np.nan
    present = np.all(np.isfinite(x), axis=2)
    if ghosts:
        finite = x[present]
        glo, ghi = (finite.min(axis=0), finite.max(axis=0)) if finite.size else (np.zeros(3), np.full(3, 1000.0))
        g = np.empty((t, ghosts, 3))
        for f in range(t):
            pf = x[f][present[f]]
            lo, hi = (pf.min(axis=0), pf.max(axis=0)) if len(pf) else (glo, ghi)
            stray = gen.random(ghosts) < stray_fraction
            lo_g = np.where(stray[:, None], lo - 1000.0, lo)
            hi_g = np.where(stray[:, None], hi + 1000.0, hi)
            g[f] = lo_g + gen.random((ghosts, 3)) * (hi_g - lo_g)
        x = np.concatenate([x, g], axis=1)
        tr = np.concatenate([tr, np.full(ghosts, -1, dtype=np.int64)])
        present = np.concatenate([present, np.ones((t, ghosts), dtype=bool)], axis=1)
    if noise_mm > 0:
        x = x + gen.normal(0.0, noise_mm, size=x.shape)
    k = int(present.sum(axis=1).max()) if t else 0
    out = np.full((t, k, 3), np.nan)
    out_truth = np.full((t, k), -1, dtype=np.int64)
    mask = np.zeros((t, k), dtype=bool)
    for f in range(t):
        idx = np.flatnonzero(present[f])
        idx = idx[gen.permutation(len(idx))]
        out[f, : len(idx)] = x[f, idx]
        out_truth[f, : len(idx)] = tr[idx]
        mask[f, : len(idx)] = True
    return Observations(out, out_truth, mask)


def default_fit_frames(n_frames: int) -> int:
    """Frames used to fit by default: the first third, at least 60.

    Examples
    --------
    >>> default_fit_frames(2751), default_fit_frames(151)
    (917, 60)
    """
    return max(60, int(n_frames) // 3)


def evaluate_trial(
    trial: Trial,
    groups,
    *,
    fit_frames: int | None = None,
    dropout: float = 0.0,
    ghosts: int = 0,
    noise_mm: float = 0.0,
    tracking: bool = False,
    trajectories: bool = True,
    rng=0,
    labeler_options: dict | None = None,
    online: bool = False,
    lag: int = 0,
) -> Evaluation:
    """Fit on the first part of a labeled trial, label the rest unlabeled, score it.

    Parameters
    ----------
    trial : Trial
        A labeled trial (mm, Z up).
    groups : GroupSpec, or a preset name / groups file path
    fit_frames : int, optional
        Frames (from the start) used to fit; default :func:`default_fit_frames`.
        At least one frame must remain to be labeled.
    dropout, ghosts, noise_mm
        Corruption of the labeled part, see :func:`corrupt_points`.
    tracking : bool
        Label with the labeler's tracking mode.
    trajectories : bool
        Agree the labels along trajectories after the per-frame search
        (:meth:`labeler.search.Labeler.label_trial`); ``False`` scores the
        frame-independent labels.
    rng : numpy.random.Generator, int or None
        Seed of the corruption and shuffling (the CLI's ``--seed``).
    labeler_options : dict, optional
        Extra keyword arguments of :class:`labeler.search.Labeler`
        (``tolerance_floor_mm`` ...), for experiments.
    online : bool
        Score the causal labeler (:class:`labeler.online.OnlineLabeler`: the
        frames pushed one at a time) instead.
    lag : int
        With ``online``: the answer for frame t comes with frame t + lag.

    Returns
    -------
    Evaluation
        Its ``score`` holds the metrics of :mod:`labeler.metrics`.

    Raises
    ------
    EvaluationError
        Bad options or too few frames.
    GroupSpecError, MarkerSetError
        The groups do not fit the trial, or the fit frames do not show a
        group's markers together.
    """
    from .search import Labeler

    if not isinstance(trial, Trial):
        raise EvaluationError(f"trial: expected a Trial, got {type(trial).__name__}")
    spec = groups if isinstance(groups, GroupSpec) else load_groups(groups)
    cols = spec.marker_columns(trial.labels)
    t = trial.n_frames
    n_fit = default_fit_frames(t) if fit_frames is None else fit_frames
    if int(n_fit) != n_fit or n_fit < 1:
        raise EvaluationError(f"fit_frames: expected a positive integer, got {fit_frames}")
    n_fit = int(n_fit)
    if n_fit >= t:
        raise EvaluationError(
            f"fit_frames: expected fewer than the trial's {t} frames (some must remain to label), got {n_fit}"
        )
    markerset = markerset_from_trajectories(
        trial.points[:n_fit, cols], spec.markers, dict(spec.groups), parents=dict(spec.parents)
    )
    truth_col = np.full(trial.n_markers, -1, dtype=np.int64)
    truth_col[cols] = np.arange(len(cols))
    test = trial.points[n_fit:]
    obs = corrupt_points(test, truth_col, dropout=dropout, ghosts=ghosts, noise_mm=noise_mm, rng=rng)
    labeler = Labeler(markerset, tracking=tracking, **dict(labeler_options or {}))
    m = markerset.n_markers
    frames = [obs.points[f, obs.point_mask[f]] for f in range(obs.truth.shape[0])]
    result = labeler.label_trial(frames, trajectories=trajectories, online=online, lag=lag)
    tt, k = obs.truth.shape
    pred = np.full((tt, k), -1, dtype=np.int64)
    pred[:, : result.labels.shape[1]] = result.labels
    status, positions, frame_ms = result.status, result.positions, result.elapsed_ms
    score = score_labels(
        obs.truth,
        pred,
        n_markers=m,
        point_mask=obs.point_mask,
        status=status,
        positions=positions,
        true_positions=test[:, cols],
        frame_ms=frame_ms,
    )
    outcomes = point_outcomes(obs.truth, pred, status, markerset.marker_group, markerset.group_names,
                              point_mask=obs.point_mask)
    _log.info("evaluated %s: %d fit frames, %d labeled", trial.source, n_fit, tt)
    return Evaluation(score, markerset, n_fit, tt, outcomes)
