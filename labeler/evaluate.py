"""Evaluate the labeler on a labeled trial: fit, strip, corrupt, shuffle, label, score.

The pipeline of ``labeler evaluate``:

1. the marker set is fitted (:func:`labeler.markerset.markerset_from_trajectories`)
   on the first ``fit_frames`` frames of the trial, with their labels;
2. the labels of the remaining frames are stripped: each frame becomes a
   set of points whose true label is the marker it came from, or -1 for a
   point of a label that is in no group (CMU's ``RBAC-1``, Vicon's ``*39``
   slots), which the labeler must leave unlabeled like any ghost;
3. the points are corrupted by :func:`corrupt_points`, the observation model
   of :mod:`labeler.observations` (dropout in bursts, a Poisson number of ghost
   points per frame, near the body and stray, Gaussian noise) and shuffled in
   every frame;
4. every frame is labeled by :class:`labeler.search.Labeler` and timed, then
   the labels are agreed along trajectories (``trajectories=False``, the CLI's
   ``--frame-independent``, scores each frame's own answer);
5. the result is scored by :func:`labeler.metrics.score_labels` against the
   file's own labels. A real gap of the file is missing truth, not an
   error: it is no point, and an estimate made there is not scored.

The body simulation (:mod:`labeler.simulation`, what ``layoutopt score``
labels) applies the same model, with its body parts too (occlusion by
cameras, soft-tissue artifact, ghosts inside the posed body), which a
recorded trial already carries.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from labeler.errors import LabelerError
from .marker_groups import GroupSpec, load_groups
from .markerset import MarkerSet, markerset_from_trajectories
from .metrics import LabelingScore, point_outcomes, score_labels
from .observations import BURST_FRAMES, GHOSTS_INSIDE_FRACTION, Observations, observe
from .search import Labeler
from .trials import Trial

__all__ = ["Evaluation", "EvaluationError", "corrupt_points", "evaluate_trial", "default_fit_frames"]

_log = logging.getLogger(__name__)


class EvaluationError(LabelerError):
    """The trial or the options cannot be evaluated as asked."""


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


def corrupt_points(
    points,
    truth,
    *,
    dropout: float = 0.0,
    ghosts: float = 0.0,
    noise_mm: float = 0.0,
    burst_frames=BURST_FRAMES,
    ghosts_inside_fraction: float = GHOSTS_INSIDE_FRACTION,
    rate_hz: float = np.nan,
    rng=None,
) -> Observations:
    """Drop, add ghosts to, add noise to and shuffle the points of a recorded, labeled trial.

    The observation model of :mod:`labeler.observations` (the one the body
    simulation uses), without its body parts: a recorded trial carries its
    own soft-tissue motion and occlusion (its gaps).

    Parameters
    ----------
    points : (T, N, 3) float, mm
        Clean points (NaN where absent).
    truth : (N,) int
        Marker index of each column (each marker once), -1 for a column of no
        marker (delivered, never dropped, truth -1 like a ghost).
    dropout : float in [0, 1]
        Share of the marker samples removed, in bursts (each marker's mean
        burst length uniform in ``burst_frames``).
    ghosts : float
        Mean ghost points added to each frame (Poisson): a
        ``ghosts_inside_fraction`` uniform in the bounding box of the frame's
        points (near the body), the others stray reflections, half in the
        capture volume (the area the trial sweeps, widened by 1 m, up to
        2.5 m) and half within 20 mm of the floor.
    noise_mm : float, mm
        Standard deviation of Gaussian noise added to every coordinate.
    rate_hz : float, Hz
        Recorded in the result.
    rng : numpy.random.Generator, int or None

    Returns
    -------
    Observations
        ``true_positions`` (T, M, 3) are the markers' clean points, M =
        ``truth.max() + 1``.

    Examples
    --------
    >>> pts = np.arange(24, dtype=float).reshape(2, 4, 3)
    >>> obs = corrupt_points(pts, np.array([0, 1, 2, -1]), ghosts=2, rng=0)
    >>> obs.points.shape[1] >= 4, obs.true_positions.shape, int((obs.true_labels >= 0).sum())
    (True, (2, 3, 3), 6)
    """
    x = np.asarray(points, dtype=np.float64)
    tr = np.asarray(truth, dtype=np.int64)
    if x.ndim != 3 or x.shape[2] != 3:
        raise EvaluationError(f"points: expected shape (T, N, 3), got {x.shape}")
    if tr.shape != (x.shape[1],):
        raise EvaluationError(f"truth: expected shape ({x.shape[1]},), got {tr.shape}")
    markers = tr[tr >= 0]
    if len(np.unique(markers)) != len(markers):
        raise EvaluationError(f"truth: expected each marker index once, got {np.sort(markers).tolist()}")
    if not 0.0 <= dropout <= 1.0:
        raise EvaluationError(f"dropout: expected a rate in [0, 1], got {dropout}")
    if not (np.isfinite(ghosts) and ghosts >= 0):
        raise EvaluationError(f"ghosts: expected a non-negative number, got {ghosts}")
    if not (np.isfinite(noise_mm) and noise_mm >= 0):
        raise EvaluationError(f"noise_mm: expected a non-negative number, got {noise_mm}")
    x = np.where(np.all(np.isfinite(x), axis=2, keepdims=True), x, np.nan)
    m = int(markers.max()) + 1 if len(markers) else 0
    true_positions = np.full((x.shape[0], m, 3), np.nan)
    true_positions[:, markers] = x[:, tr >= 0]
    return observe(true_positions, extra_points=x[:, tr < 0], dropout=float(dropout), burst_frames=burst_frames,
                   noise_mm=float(noise_mm), ghosts=float(ghosts), ghosts_inside_fraction=ghosts_inside_fraction,
                   shuffle=True, rate_hz=rate_hz, rng=rng)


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
    obs = corrupt_points(test, truth_col, dropout=dropout, ghosts=ghosts, noise_mm=noise_mm, rate_hz=trial.rate_hz,
                         rng=rng)
    labeler = Labeler(markerset, tracking=tracking, **dict(labeler_options or {}))
    m = markerset.n_markers
    frames = [obs.points[f, obs.point_mask[f]] for f in range(obs.true_labels.shape[0])]
    result = labeler.label_trial(frames, trajectories=trajectories, online=online, lag=lag)
    tt, k = obs.true_labels.shape
    pred = np.full((tt, k), -1, dtype=np.int64)
    pred[:, : result.labels.shape[1]] = result.labels
    status, positions, frame_ms = result.status, result.positions, result.elapsed_ms
    score = score_labels(
        obs.true_labels,
        pred,
        n_markers=m,
        point_mask=obs.point_mask,
        status=status,
        positions=positions,
        true_positions=test[:, cols],
        frame_ms=frame_ms,
    )
    outcomes = point_outcomes(obs.true_labels, pred, status, markerset.marker_group, markerset.group_names,
                              point_mask=obs.point_mask)
    _log.info("evaluated %s: %d fit frames, %d labeled", trial.source, n_fit, tt)
    return Evaluation(score, markerset, n_fit, tt, outcomes)
