"""Polyhedron-search labeling of unordered 3D points, one frame at a time.

The method of the seed paper (``docs/seed-method.md`` of the shared docs), in
full and beyond where the paper is silent:

1. the distance table of the frame's finite, de-duplicated points
   (:func:`labeler.distances.frame_table`);
2. per rigid group (3 or more markers) a side-side-side triangle search within
   tolerance over the group's triangles, most distinctive first (up to
   ``max_triangles``, so any 3 visible markers find the group), vectorised
   over all groups (:func:`labeler.distances.search_frame`): in one
   pass when the frame has at most 80 points, otherwise the best triangle of
   every group first and the others only for the groups it did not find
   with a confirmed 4th marker;
3. further vertices predicted from (s, t, u) in the found triangle's frame,
   confirmed when the observed point nearest the prediction lies within the
   gate and has the right distances (each within 1.5 tolerances, their
   squared errors in tolerances summing to at most 3), estimated otherwise;
   a point at the mirror image of the prediction (opposite sign of u) marks
   the triple as a mirror image;
4. one consistent answer for the whole frame: the compatible set of
   candidates (each point used at most once, one per group) of largest total
   weight (confirmed vertices, then residual), solved exactly per conflict
   component (:mod:`labeler.selection`); a group of n markers needs
   max(3, n - 3) of them confirmed (a 7-marker thorax seen by a triangle
   only is more likely a chance triple of other points);
5. where several answers fit equally (a self-symmetric group, a triangle
   that fits two groups, the mirror-image feet seen by 3 markers each) the
   learned distance ranges to the markers located elsewhere in the frame
   decide (``distance_mean``/``distance_std`` as z-scores, before and again
   after the small groups are placed), and what stays tied is reported as
   ambiguous, not guessed; a triangle-only group whose distances to located
   markers break the learned ranges is dropped, and so is a triangle-only
   group of 3 markers one of whose points, with a free point, is at the
   learned distance of two markers of another unplaced group inside their
   ranges (two markers of one segment and one of the next often fit a
   3-marker group at some joint angle);
6. groups of fewer than 3 markers are found from their located parent (and
   every other located marker) with the learned cross-group ranges, all at
   once by ``scipy.optimize.linear_sum_assignment``, level by level down the
   parent tree; rigid groups with fewer than 3 markers seen are then looked
   for the same way, and kept only when at least 2 of their markers are
   found, at their learned distance to each other (one point inside wide
   ranges across a joint proves nothing: a ghost fits them as well);
7. the skeleton check: where the marker set learned the joint centre
   between a rigid group and its rigid parent, the two answers' poses must
   place it at the same point (within ``joint_gate_mm`` plus
   ``joint_gate_scale`` learned spreads); otherwise the answer with fewer
   agreeing joints (then fewer markers) is dropped, both when they tie
   (:func:`labeler.neighbours.check_joints`). A joint
   that agrees counts like one more confirmed marker in the confidence, ties
   between answers are settled by their joints, and a rigid group seen by 2
   markers only is placed with the joint centre a located neighbour gives,
   when a single pair of free points fits;
8. an optional tracking mode verifies the previous frame's labels first
   (:mod:`labeler.tracking`) and falls back to the full search for every group
   that fails.

:meth:`Labeler.label_trial` then, by default, links the points of the trial
into trajectories and gives each the label its frames vote for, weighted by
their confidence (:mod:`labeler.trajectories`), then names a trajectory
still unlabeled by its learned distances to the labeled markers of a group,
over several frames; :meth:`Labeler.label_frame` stays frame-independent.

Steps 5 and 6 need cross-group ranges, step 7 learned joints, i.e. a marker set fitted from
trajectories (:func:`labeler.markerset.markerset_from_trajectories`); a set
built from positions alone has none, and they are skipped.

The labeler never raises because of a frame's content (empty, NaN rows,
duplicated points, many ghosts).

Where the code lives: this module holds the public API (:class:`Labeler`,
:class:`TrialLabels`, the trial pass); one frame is labeled by
:func:`labeler.engine.label_points`, whose module docstring lists the steps
in order. Everything taken from the marker set is built once into frozen
tables (:class:`labeler.tables.SearchTables`, ``Labeler.tables``); a frame's
state is a :class:`labeler.frame_state.FrameState` (the distance table, the
points used, the groups assigned so far); the steps are plain functions of
the two: :func:`labeler.distances.frame_table`,
:func:`labeler.engine.search_candidates` (steps 1-3, compiled in
:mod:`labeler.distances`), :func:`labeler.engine.select` (step 4,
:mod:`labeler.selection`), the functions of :mod:`labeler.neighbours`
(steps 5-7; compiled parts in :mod:`labeler.children`, :mod:`labeler.ties`,
:mod:`labeler.joints`), :func:`labeler.tracking.track_groups` (step 8) and
:func:`labeler.engine.assemble`. Status codes: :class:`labeler.status.Status`.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from labeler.agreement import keep_unanimous_labels
from labeler.engine import FrameLabels, empty_labels, label_points
from labeler.errors import LabelerError, frame_points
from labeler.markerset import MarkerSet, concatenate_markersets
from labeler.rigid import fit_rigid
from labeler.status import STATUS_AMBIGUOUS, STATUS_ESTIMATED, STATUS_MISSING, STATUS_NAMES, STATUS_OBSERVED, Status
from labeler.streaming import stream_trial
from labeler.tables import SearchSettings, SearchTables
from labeler.trajectories import (
    bridge_gaps,
    consensus_labels,
    group_poses,
    joint_mates,
    label_by_group_distances,
    label_by_group_pose,
    link_points,
)

_JOINT_MATES_GATE_MM = 10.0  # the pose gate of the joint centres placed as mates (joint_mates' default)

__all__ = [
    "Labeler",
    "FrameLabels",
    "TrialLabels",
    "LabelerError",
    "STATUS_OBSERVED",
    "STATUS_ESTIMATED",
    "STATUS_MISSING",
    "STATUS_AMBIGUOUS",
    "STATUS_NAMES",
    "Status",
]

_log = logging.getLogger(__name__)



@dataclass(frozen=True, eq=False)
class TrialLabels:
    """Labels of a trial, the :class:`FrameLabels` of each frame stacked.

    Attributes
    ----------
    labels : (T, K) int64
    positions : (T, M, 3) float64, mm
    status : (T, M) int8
    confidence : (T, M) float64
    names : (M,) tuple of str
    elapsed_ms : (T,) float64
        Wall time of each frame's labeling.
    """

    labels: np.ndarray
    positions: np.ndarray
    status: np.ndarray
    confidence: np.ndarray
    names: tuple
    elapsed_ms: np.ndarray


def _check_positive(name, value, *, allow_zero=False):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise LabelerError(f"Labeler({name}=...): expected a number, got {value!r}") from None
    if not np.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise LabelerError(f"Labeler({name}=...): expected a {'non-negative' if allow_zero else 'positive'} finite number, got {value!r}")
    return v


def _combine_markersets(markersets) -> MarkerSet:
    if isinstance(markersets, MarkerSet):
        return markersets
    try:
        sets = list(markersets)
    except TypeError:
        raise LabelerError(f"Labeler(markersets): expected a MarkerSet or a sequence of them, got {type(markersets).__name__}") from None
    if not sets or not all(isinstance(s, MarkerSet) for s in sets):
        raise LabelerError("Labeler(markersets): expected a MarkerSet or a non-empty sequence of MarkerSet objects, "
                           f"got {[type(s).__name__ for s in sets]}")
    if len(sets) == 1:
        return sets[0]
    names = [n for s in sets for n in s.names]
    groups = [n for s in sets for n in s.group_names]
    clash = len(set(names)) < len(names) or len(set(groups)) < len(groups)
    return concatenate_markersets(sets, None if clash else [""] * len(sets))


class Labeler:
    """Frame-by-frame polyhedron-search labeler for one or several marker sets.

    Parameters
    ----------
    markersets : MarkerSet or sequence of MarkerSet
        Several sets (several actors) are joined; their names are kept when
        unique, otherwise prefixed ``a0_``, ``a1_``, ...
    tolerance_scale : float
        Distance tolerance in standard deviations of the learned distances
        (default 3).
    tolerance_floor_mm : float
        Smallest distance tolerance, mm (default 5: real skin markers move
        more between trials than within the frames a set was fitted on).
    gate_scale : float
        A predicted vertex is confirmed within ``gate_scale`` times its
        largest distance tolerance of the prediction (or half-way to the
        prediction's mirror image, when that is farther).
    tracking : bool
        Verify the previous frame's labels first; full search only for the
        groups that fail.
    tracking_gate_mm : float
        Largest motion of a marker between frames accepted by tracking.
    max_candidates : int
        Candidates kept per group for the global selection.
    max_triangles : int
        Triangles of a group tried per frame.
    tie_margin : float
        Two candidates of a group with the same number of confirmed markers
        tie when the sums of their squared normalised distance residuals
        (error / tolerance) differ by at most this.
    neighbour_margin : float
        A tie is broken by neighbours only when the loser's sum of squared
        z-scores of the distances to located markers exceeds the winner's by this.
    joint_gate_mm, joint_gate_scale : float
        Where the marker set knows the joint centre between a rigid group and
        its parent, the two groups' poses must place it within
        ``joint_gate_mm + joint_gate_scale * joint_spread_mm`` of each other,
        or the weaker answer is dropped.
    vote_power, min_support : float
        :meth:`label_trial` with trajectories: each frame votes for its label
        with its confidence to the power ``vote_power`` (a frame that
        confirmed most of the group outweighs many triangle-only answers),
        and a trajectory needs votes of at least ``min_support`` for its
        majority label (one frame of confidence 0.88 with the defaults). A
        trajectory whose label a better supported trajectory holds in a frame
        they share loses it in all its frames (a marker is one point), and
        takes its next label if that one has the votes
        (``consensus_labels(exclusive=True)``).
    group_fill_frames : int
        :meth:`label_trial` with trajectories: a trajectory still unlabeled
        is named marker m when, in at least this many of its frames (and
        nearly all of those where it can be checked), it lies at m's learned
        distances from every labeled marker of m's group (1 or more) and from
        the learned centres of m's group's joints that posed neighbours place
        (:func:`labeler.trajectories.label_by_group_distances`); 0: never.
    group_pose_gate_mm : float
        :meth:`label_trial` with trajectories, last: a trajectory still
        unlabeled is named marker m when it lies within this distance of
        where its group's pose puts m (the pose fitted to 3 or more labeled
        markers, or to 2 and the pose of a frame close by), clear of other
        points (:func:`labeler.trajectories.label_by_group_pose`); 0: never.
    duplicate_mm : float
        Points closer than this are the same point.

    Examples
    --------
    >>> import numpy as np
    >>> from labeler.markerset import markerset_from_positions
    >>> pos = [[0, 0, 0], [120, 0, 0], [0, 70, 0], [30, 20, 90]]
    >>> ms = markerset_from_positions(list("abcd"), {"g": list("abcd")}, pos)
    >>> lab = Labeler(ms)
    >>> pts = np.array(pos, float)[[2, 0, 3, 1]] + [500.0, 0, 0]
    >>> lab.label_frame(pts).labels.tolist()
    [2, 0, 3, 1]
    """

    def __init__(
        self,
        markersets,
        *,
        tolerance_scale: float = 3.0,
        tolerance_floor_mm: float = 5.0,
        gate_scale: float = 2.0,
        tracking: bool = False,
        tracking_gate_mm: float = 30.0,
        max_candidates: int = 8,
        max_triangles: int = 10,
        tie_margin: float = 1.0,
        neighbour_margin: float = 4.0,
        joint_gate_mm: float = 10.0,
        joint_gate_scale: float = 4.0,
        vote_power: float = 4.0,
        min_support: float = 0.6,
        group_fill_frames: int = 3,
        group_pose_gate_mm: float = 10.0,
        duplicate_mm: float = 0.5,
    ):
        ms = _combine_markersets(markersets)
        self.markerset = ms
        self.tolerance_scale = _check_positive("tolerance_scale", tolerance_scale, allow_zero=True)
        self.tolerance_floor_mm = _check_positive("tolerance_floor_mm", tolerance_floor_mm)
        self.gate_scale = _check_positive("gate_scale", gate_scale)
        self.tracking = bool(tracking)
        self.tracking_gate_mm = _check_positive("tracking_gate_mm", tracking_gate_mm)
        for name, v in (("max_candidates", max_candidates), ("max_triangles", max_triangles)):
            if not isinstance(v, (int, np.integer)) or v < 1:
                raise LabelerError(f"Labeler({name}=...): expected a positive integer, got {v!r}")
        self.max_candidates = int(max_candidates)
        self.max_triangles = int(max_triangles)
        self.tie_margin = _check_positive("tie_margin", tie_margin, allow_zero=True)
        self.neighbour_margin = _check_positive("neighbour_margin", neighbour_margin, allow_zero=True)
        self.duplicate_mm = _check_positive("duplicate_mm", duplicate_mm, allow_zero=True)
        self.joint_gate_mm = _check_positive("joint_gate_mm", joint_gate_mm, allow_zero=True)
        self.joint_gate_scale = _check_positive("joint_gate_scale", joint_gate_scale, allow_zero=True)
        self.vote_power = _check_positive("vote_power", vote_power, allow_zero=True)
        self.min_support = _check_positive("min_support", min_support, allow_zero=True)
        if isinstance(group_fill_frames, bool) or not isinstance(group_fill_frames, (int, np.integer)) \
                or group_fill_frames < 0:
            raise LabelerError("Labeler(group_fill_frames=...): expected a non-negative integer, "
                               f"got {group_fill_frames!r}")
        self.group_fill_frames = int(group_fill_frames)
        self.group_pose_gate_mm = _check_positive("group_pose_gate_mm", group_pose_gate_mm, allow_zero=True)
        self._precompute()
        self._previous = None

    # ------------------------------------------------------------------ setup
    def _precompute(self):
        self.settings = SearchSettings(
            tolerance_scale=self.tolerance_scale, tolerance_floor_mm=self.tolerance_floor_mm,
            gate_scale=self.gate_scale, tracking_gate_mm=self.tracking_gate_mm,
            max_candidates=self.max_candidates, max_triangles=self.max_triangles, tie_margin=self.tie_margin,
            neighbour_margin=self.neighbour_margin, joint_gate_mm=self.joint_gate_mm,
            joint_gate_scale=self.joint_gate_scale, duplicate_mm=self.duplicate_mm)
        self.tables = SearchTables.from_markerset(self.markerset, self.settings)

    def reset(self) -> None:
        """Forget the previous frame (tracking mode)."""
        self._previous = None

    @property
    def names(self) -> tuple:
        """Marker names (M,)."""
        return self.markerset.names

    # ------------------------------------------------------------------ API
    def label_frame(self, points, *, known=None) -> FrameLabels:
        """Label one frame of unordered points.

        Parameters
        ----------
        points : (K, 3) float, mm
            Observed points in any order; NaN rows are ignored.
        known : (groups (R,) int64, assign (R, S) int64), optional
            Rigid groups already located by the caller (the row of ``points``
            of each group slot, -1: none; :func:`labeler.subset_search.known_assignment`):
            accepted as they are, only the other groups searched for
            (the subset search of :mod:`labeler.subset_search`; the answer
            includes the known groups).

        Returns
        -------
        FrameLabels
        """
        pts = frame_points(points, "label_frame(points)")
        previous = self._previous if self.tracking else None
        try:
            result = label_points(self.tables, pts, self.markerset.names, previous=previous, known=known)
        except Exception:  # never raise because of a frame's content
            _log.exception("labeling failed for a frame of %d points; returning it unlabeled", len(pts))
            result = empty_labels(self.tables, len(pts), self.markerset.names)
        if self.tracking:
            obs = result.status == STATUS_OBSERVED
            prev = np.where(obs[:, None], result.positions, np.nan)
            self._previous = prev if obs.any() else None
        return result

    def label_trial(self, points, *, trajectories: bool = True, online: bool = False, lag: int = 0) -> TrialLabels:
        """Label every frame of a trial, then agree the labels along trajectories.

        Parameters
        ----------
        points : (T, K, 3) float, mm, or sequence of (K_t, 3) arrays
            Ragged frames are padded with NaN rows to the largest K.
        trajectories : bool
            After labeling each frame on its own (or with ``tracking``), link
            the points into trajectories and give each trajectory the label
            its frames agree on (:mod:`labeler.trajectories`); the markers'
            positions and statuses follow the new labels. ``False``: the
            frames' own answers, untouched. The time of this pass is shared
            out equally over the frames' ``elapsed_ms``.
        online, lag
            ``online=True``: the causal labeler instead, the frames pushed one
            by one to a :class:`labeler.online.OnlineLabeler` with this ``lag``
            (``trajectories`` is then ignored).

        Returns
        -------
        TrialLabels
        """
        if online:  # the causal labeler (labeler.streaming, which does not import this module)

            labels, positions, status, confidence, elapsed = stream_trial(self, points, lag=lag)
            return TrialLabels(labels, positions, status, confidence, self.markerset.names, elapsed)
        if isinstance(points, np.ndarray):
            if points.ndim != 3 or points.shape[2] != 3:
                if points.size == 0:
                    points = points.reshape(0, 0, 3)
                else:
                    raise LabelerError(f"label_trial(points): expected shape (T, K, 3), got {points.shape}")
            frames: Sequence = points
            k = points.shape[1]
        else:
            frames = [np.asarray(f, dtype=np.float64).reshape(-1, 3) for f in points]
            k = max([len(f) for f in frames] + [0])
        t = len(frames)
        m = self.markerset.n_markers
        labels = np.full((t, k), -1, dtype=np.int64)
        positions = np.full((t, m, 3), np.nan)
        status = np.full((t, m), STATUS_MISSING, dtype=np.int8)
        confidence = np.zeros((t, m))
        elapsed = np.zeros(t)
        for i, f in enumerate(frames):
            t0 = time.perf_counter()
            r = self.label_frame(f)
            elapsed[i] = (time.perf_counter() - t0) * 1e3
            labels[i, : len(r.labels)] = r.labels
            positions[i], status[i], confidence[i] = r.positions, r.status, r.confidence
        own = TrialLabels(labels, positions, status, confidence, self.markerset.names, elapsed)
        if not trajectories:
            return own
        if isinstance(frames, np.ndarray):
            pts = np.asarray(frames, dtype=np.float64)
        else:
            pts = np.full((t, k, 3), np.nan)
            for i, f in enumerate(frames):
                pts[i, : len(f)] = f
        return self.agree_trajectories(pts, own)

    def agree_trajectories(self, points, frames: TrialLabels) -> TrialLabels:
        """The trajectory pass of :meth:`label_trial` over each frame's own answers.

        Parameters
        ----------
        points : (T, K, 3) float, mm
            The trial's points, NaN rows absent.
        frames : TrialLabels
            ``label_trial(points, trajectories=False)``.

        Returns
        -------
        TrialLabels
            What ``label_trial(points)`` returns: the labels agreed along
            trajectories, the positions, statuses and confidences to match,
            and ``elapsed_ms`` with the time of this pass shared out equally.
        """
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 3 or pts.shape[2] != 3 or pts.shape[:2] != frames.labels.shape:
            raise LabelerError(f"agree_trajectories(points): expected shape {frames.labels.shape + (3,)} "
                               f"(the frames' labels), got {pts.shape}")
        t, k = frames.labels.shape
        if t < 2 or not k:
            return frames
        t0 = time.perf_counter()
        labels, positions, status, confidence = self._agree_trajectories(pts, frames.labels, frames.positions,
                                                                         frames.status, frames.confidence)
        elapsed = frames.elapsed_ms + (time.perf_counter() - t0) * 1e3 / t
        return TrialLabels(labels, positions, status, confidence, self.markerset.names, elapsed)

    def _agree_trajectories(self, pts, labels, positions, status, confidence):
        """Labels agreed along trajectories (joined across short gaps); positions, statuses and
        confidences to match."""

        bad = ~np.all(np.isfinite(pts), axis=2)
        pts = np.where(bad[..., None], np.nan, pts)
        traj = bridge_gaps(pts, link_points(pts))
        ti, ki = np.nonzero(labels >= 0)
        vote = np.zeros(labels.shape)
        vote[ti, ki] = confidence[ti, labels[ti, ki]] ** self.vote_power
        new, support = consensus_labels(traj, labels, weights=vote, min_support=self.min_support,
                                        exclusive=True)
        ms = self.markerset
        reuse = None  # the groups' poses for joint_mates, refitted by label_by_group_pose only where labels changed
        if self.group_fill_frames:
            extra = None
            if len(self.tables.joint_child):  # the learned joint centres, placed by posed neighbours, are mates too
                poses = group_poses(pts, new, self.tables.marker_group, ms.positions, gate_mm=_JOINT_MATES_GATE_MM)
                reuse = (poses, new.copy())
                x_pts, x_grp, x_mean, x_joint = joint_mates(pts, new, ms.marker_group, ms.positions,
                                                            *self.tables.joints_by_group,
                                                            gate_mm=_JOINT_MATES_GATE_MM, poses=poses)
                # as a marker pair's: tolerance_scale times the spread (the joint's RMS disagreement), floored
                x_tol = np.broadcast_to(np.maximum(self.tolerance_floor_mm,
                                                   self.tolerance_scale * ms.joint_spread_mm[x_joint]), x_mean.shape)
                extra = (x_pts, x_grp, x_mean, x_tol)
            filled = label_by_group_distances(pts, traj, new, ms.marker_group, self.tables.mean, self.tables.tol,
                                              min_frames=self.group_fill_frames, min_mates=1, extra=extra)
            support = np.where((filled >= 0) & (new < 0), self.min_support, support)
            new = filled
        if self.group_pose_gate_mm:
            filled = label_by_group_pose(pts, traj, new, self.markerset.marker_group, self.markerset.positions,
                                         gate_mm=self.group_pose_gate_mm,
                                         reuse=reuse if self.group_pose_gate_mm == _JOINT_MATES_GATE_MM else None)
            support = np.where((filled >= 0) & (new < 0), self.min_support, support)
            new = filled
        # a unanimous trajectory too short to gather min_support, still unlabeled, keeps its frames' labels
        new, support = keep_unanimous_labels(traj, labels, new, support, weights=vote)
        t, m = status.shape
        obs = np.full((t, m, 3), np.nan)
        ti, ki = np.nonzero(new >= 0)
        obs[ti, new[ti, ki]] = pts[ti, ki]
        seen = np.zeros((t, m), dtype=bool)
        seen[ti, new[ti, ki]] = True
        positions = positions.copy()
        status = status.copy()
        confidence = confidence.copy()
        was = status == STATUS_OBSERVED
        lost = was & ~seen
        positions[lost] = np.nan
        status[lost] = STATUS_MISSING
        confidence[lost] = 0.0
        gained = seen & ~(was & np.all(positions == obs, axis=2))
        positions[seen] = obs[seen]
        status[seen] = STATUS_OBSERVED
        share = np.zeros((t, m))
        share[ti, new[ti, ki]] = np.minimum(support[ti, ki] / 3.0, 1.0)
        confidence[gained] = share[gained]
        for g in self.tables.rigid.tolist():
            mem = self.tables.members[g]
            ob = seen[:, mem]
            n_ob = ob.sum(axis=1)
            rows = np.flatnonzero((n_ob >= 3) & (n_ob < len(mem)))
            if len(rows) == 0:
                continue
            est = fit_rigid(np.broadcast_to(self.tables.model[g, : len(mem)], (len(rows), len(mem), 3)),
                            obs[rows][:, mem], ob[rows])
            miss = ~ob[rows]
            r_, s_ = np.nonzero(miss)
            positions[rows[r_], mem[s_]] = est[r_, s_]
            status[rows[r_], mem[s_]] = STATUS_ESTIMATED
            confidence[rows[r_], mem[s_]] = 0.5 * n_ob[rows[r_]] / len(mem)
        return new, positions, status, confidence
