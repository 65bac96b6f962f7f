"""What the trial pass keeps of the frames' own labels: unanimous trajectories too short for support.

The whole-trial consensus (:func:`labeler.trajectories.consensus_labels`) gives a
trajectory a label when its frames' confidence-weighted votes (the confidence to
the power ``Labeler.vote_power``) reach ``Labeler.min_support``. A trajectory of
one or two frames cannot gather that support at the confidences the per-frame
search gives (two frames at confidence 0.7 weigh 0.48, under the default 0.6),
so in a short trial the consensus unlabeled points every frame had labeled alone:
the first 2 frames of OpenSim's subject01_walk1 with the gait2392 marker set
labeled 70 points in the trial pass against 82 frame by frame.

:func:`keep_unanimous_labels` restores them, last in the trial pass
(:meth:`labeler.search.Labeler.agree_trajectories`): a trajectory whose labeled frames all
gave the same label, and that the consensus and the group fills
(``label_by_group_distances``, ``label_by_group_pose``, which extend a label to the
trajectory's other frames) left unlabeled, keeps that label in
the frames that gave it (only those: the support threshold still decides where a
label spreads), where no other point holds that marker in the frame. It needs that
label from at least ``min(min_frames, T - 1)`` frames (2 by default): in a trial
of more frames, a single frame's weak vote is what a flickering ghost gives and
stays refused; in a 2-frame trial every fragment is one frame long.
"""
from __future__ import annotations

import numpy as np

from .trajectories import TrajectoryError

__all__ = ["keep_unanimous_labels"]

MIN_FRAMES = 2
"""Frames of a trajectory that must give it the same label, in trials longer than this."""


def keep_unanimous_labels(trajectory, own, agreed, support, *, weights=None, min_frames: int = MIN_FRAMES):
    """Give back the frames' own labels of unanimous trajectories the trial pass left unlabeled.

    Parameters
    ----------
    trajectory : (T, K) int
        Trajectory of each point, -1 for absent rows.
    own : (T, K) int
        Each frame's own label (marker index, -1 unlabeled).
    agreed : (T, K) int
        The trial pass's labels (-1 unlabeled).
    support : (T, K) float
        The support of each agreed label.
    weights : (T, K) float, optional
        Each frame's vote (default 1): a restored label's support is its
        trajectory's votes for it.
    min_frames : int
        Frames that must give the label, ``min(min_frames, T - 1)`` (at least 1).

    Returns
    -------
    labels : (T, K) int64
    support : (T, K) float64

    Examples
    --------
    >>> traj = np.array([[0, 1], [0, 1]])
    >>> own = np.array([[3, 4], [3, -1]])
    >>> agreed = np.array([[-1, -1], [-1, -1]])
    >>> keep_unanimous_labels(traj, own, agreed, np.zeros((2, 2)))[0].tolist()
    [[3, 4], [3, -1]]
    """
    tr = np.asarray(trajectory, dtype=np.int64)
    lab = np.asarray(own, dtype=np.int64)
    out = np.array(agreed, dtype=np.int64)
    sup = np.array(support, dtype=np.float64)
    for name, a in (("own", lab), ("agreed", out), ("support", sup)):
        if a.shape != tr.shape:
            raise TrajectoryError(f"{name}: expected the shape of trajectory {tr.shape}, got {a.shape}")
    n_frames = tr.shape[0]
    need = max(1, min(int(min_frames), n_frames - 1))
    t_i, k_i = np.nonzero(tr >= 0)
    if len(t_i) == 0:
        return out, sup
    w = np.ones(tr.shape) if weights is None else np.asarray(weights, dtype=np.float64)
    tid, ow, ag = tr[t_i, k_i], lab[t_i, k_i], out[t_i, k_i]
    n_traj = int(tid.max()) + 1
    voted = ow >= 0
    n_voted = np.bincount(tid[voted], minlength=n_traj)
    lo = np.full(n_traj, np.iinfo(np.int64).max)
    hi = np.full(n_traj, -1)
    np.minimum.at(lo, tid[voted], ow[voted])
    np.maximum.at(hi, tid[voted], ow[voted])
    labeled = np.bincount(tid[ag >= 0], minlength=n_traj) > 0
    keep = (n_voted >= need) & (lo == hi) & ~labeled
    pick = voted & keep[tid]
    if not np.any(pick):
        return out, sup
    m = int(max(lab.max(), out.max())) + 1
    held = np.unique(t_i[ag >= 0] * m + ag[ag >= 0])
    key = t_i[pick] * m + ow[pick]
    free = ~np.isin(key, held)
    votes = np.bincount(tid[voted], weights=np.where(np.isfinite(w[t_i, k_i]), w[t_i, k_i], 0.0)[voted],
                        minlength=n_traj)
    rows, cols = t_i[pick][free], k_i[pick][free]
    out[rows, cols] = ow[pick][free]
    sup[rows, cols] = votes[tid[pick][free]]
    return out, sup
