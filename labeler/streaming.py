"""The engine of real-time labeling (:mod:`labeler.online`): one frame at a time, from the frames so far only.

:class:`LabelStream` (behind :class:`labeler.online.OnlineLabeler`) wraps the per-frame polyhedron search
(:meth:`labeler.search.Labeler.label_frame`) with what a live system
carries from frame to frame, all of it causal:

1. **Trajectories.** Each new frame's points are linked to the trajectories
   of the previous frames by a constant-velocity prediction and an optimal
   one-to-one assignment (``scipy.optimize.linear_sum_assignment``), only
   where the link is unmistakable (as :func:`labeler.trajectories.link_points`
   does for a whole trial); a trajectory survives a gap of up to ``max_gap``
   frames (its prediction carried on), but a labeled one comes back from a
   gap only to a point within ``relink_mm`` of where its group's pose puts
   its marker. Every point starts or continues one.
2. **A label per trajectory, with its evidence.** Each frame's own answer
   votes for the label of the trajectory of each point it labels, with its
   confidence to the power ``vote_power``; older votes decay by ``decay`` at
   each new vote, so the label persists while the trajectory does and
   follows the evidence when it changes (a label is corrected within a few
   frames of consistent contradiction). A label contradicted in the current
   frame by a confident answer of the search (``contradict_confidence``) is
   withheld at once: no wrong streak while the votes turn. The tracked poses
   are the prior: where a group's pose was fitted to 3 or more markers in the
   last ``prior_age`` frames, a label that pose (moved on by its velocity)
   puts farther than ``support_mm`` from the point needs the stronger vote
   ``unsupported_vote``, and a contradiction it does not support does not
   withhold a label the pose does support. In the first ``start_frames``
   frames after a start a label needs the vote ``start_vote``: no pose
   checks the search's answers yet.
3. **A rigid pose per group, with its velocity.** Each rigid group (3 or
   more markers) is fitted (Kabsch, :func:`labeler.rigid.rigid_poses`) to
   its labeled points (and, ``anchor_fits``, to the joint centres its posed
   neighbours put and its predicted pose: points near a line leave its turn
   loose); its shape is live: each fit to ``shape_min`` or more points
   moves the places of their markers in the group's frame toward where they
   sit (``shape_rate``), since the skin slides slowly; a labeled point far from where the fit puts it
   (``pose_check_mm``) loses its label in that frame, unless its trajectory
   carried the label in the last fit and drifted off by less than
   ``drift_step_mm`` since (a marker sliding on the skin; it then does not
   move the pose). A label new to its trajectory must sit where the pose of
   the group's other labeled markers puts it (``new_label_gate_mm``), or,
   where those lie nearly on a line (``collinear_mm``), at its learned
   distances from them. A group that shows 1
   or 2 labeled markers is posed from them, its predicted pose (last pose
   moved by its velocity) and the learned joint centres its posed
   neighbours place (``MarkerSet.joint_in_parent``/``joint_in_group``). A
   marker that appears unlabeled where a posed group puts one of its hidden
   markers (within ``pose_gate_mm``, clear of every other point, at its
   learned distances to the group's labeled markers) is named so.
4. **Group tracking** (:mod:`labeler.stream_tracker`). Each pose carries a
   linear velocity (of its model centroid) and an angular one, measured
   between fits; the tracked poses (fitted to 3 or more markers in the last
   ``track_age`` frames and posed in the previous one) moved on to the new
   frame are matched to its points (clear one-to-one links within
   ``track_gate_mm``), vote ``track_vote`` for those trajectories and name
   the points the votes left unnamed. Every label must sit at its marker's
   learned distance from the joint centres that tracked neighbours put
   (``joint_check_mm``). A group neither tracked nor labeled on 3 points is
   searched for among the free points (a compiled search): a triangle of
   its markers within the learned distance ranges, or two of them and a
   joint centre, seeds a rigid fit extended to its other markers; a clear
   best assignment (more markers, or a ``rescue_ratio`` times smaller
   residual than any other) votes ``rescue_vote`` and names its points once
   their votes reach ``rescue_label_vote`` (found again in a later frame).
5. **Lag.** With ``lag=L`` the answer for frame t comes when frame t + L is
   pushed: a trajectory whose label was given or corrected in between gives
   its new label to its points of frame t.

After a gap longer than ``max_gap`` frames, a jump (no link), or
:meth:`LabelStream.reset`, trajectories start again from the per-frame
search; poses older than ``pose_max_age`` frames are forgotten. The state is
bounded: the trajectories alive in the last ``max_gap`` frames, one pose per
group and the last ``lag`` frames; a trial of any length runs in constant
memory. :meth:`LabelStream.push` never raises because of a frame's content
(empty frames, NaN rows, duplicated points, many ghosts).

The pose steps (3) live in :mod:`labeler.stream_poses`, the tracking (4) in
:mod:`labeler.stream_tracker`, the lag and the assembly of each answer (5)
in :mod:`labeler.stream_answers`.

This module works on the search's answers and plain arrays and does not
import :mod:`labeler.search` (which calls it for ``label_trial(online=True)``).
"""
from __future__ import annotations

import inspect
import logging
import time
from collections import deque

import numpy as np

from labeler.errors import LabelerError, frame_points
from labeler.markerset import MarkerSet
from labeler.rigid import rigid_poses
from labeler.status import STATUS_MISSING
from labeler.stream_answers import AnswerSteps, StreamAnswer
from labeler.stream_poses import PoseSteps
from labeler.stream_tracker import TrackSteps, link_kernel, predicted_markers
from labeler.subset_search import known_assignment, split_known, without_known

__all__ = ["LabelStream", "StreamAnswer", "StreamError", "stream_trial", "ONLINE_DEFAULTS"]

_log = logging.getLogger(__name__)

ONLINE_DEFAULTS = {
    "max_gap": 5,
    "link_gate_mm": 25.0,
    "start_gate_mm": 40.0,
    "separation": 2.0,
    "separation_mm": 6.0,
    "vote_power": 4.0,
    "decay": 0.9,
    "min_vote": 0.4,
    "min_vote_small": 0.05,
    "min_vote_unposed": 0.05,
    "contradict_confidence": 0.9,
    "contradict_ratio": 0.5,
    "pose_check_mm": 25.0,
    "drift_step_mm": 8.0,
    "collinear_mm": 15.0,
    "pose_gate_mm": 55.0,
    "new_label_gate_mm": 40.0,
    "pose_vote": 0.6,
    "pose_max_age": 60,
    "young_age": 30,
    "max_points": 2000,
    "check_anchored": 3,
    "pair_scale": 1.0,
    "backfill_vote": 0.5,
    "rename_labeled": True,
    "unsupported_vote": 0.4,
    "support_mm": 20.0,
    "prior_age": 3,
    "track": True,
    "track_age": 5,
    "track_unseen": 0,
    "track_gate_mm": 20.0,
    "track_gate_growth_mm": 5.0,
    "track_separation": 1.5,
    "track_separation_mm": 4.0,
    "track_vote": 0.6,
    "track_veto_confidence": 0.5,
    "skip_search": 10,
    "skip_age": 4,
    "skip_groups": 3,
    "track_contradict": 2,
    "velocity_smoothing": 0.0,
    "rescue": True,
    "joint_check_mm": 60.0,
    "joint_majority": True,
    "rescue_min": 3,
    "rescue_vote": 0.3,
    "rescue_joint_mm": 40.0,
    "rescue_max_seeds": 40,
    "rescue_ratio": 2.0,
    "rescue_label_vote": 0.4,
    "rescue_pairs": True,
    "rescue_margin_mm": 2.0,
    "shape_rate": 0.5,
    "shape_min": 3,
    "shape_max_mm": 30.0,
    "shape_fit_mm": 15.0,
    "anchor_fits": True,
    "relink_mm": 30.0,
    "start_frames": 5,
    "start_vote": 0.6,
    "duel_min": 3,
    "duel_confidence": 0.5,
    "duel_frames": 10,
    "duel_hits": 1,
    "unposed_search_only": True,
}
"""Default options of :class:`LabelStream` (see its parameters)."""


class StreamError(LabelerError):
    """Bad arguments to the causal labeler (never raised for a frame's content)."""


class LabelStream(TrackSteps, PoseSteps, AnswerSteps):
    """The state and the per-frame step of the causal labeler (the engine of :class:`labeler.online.OnlineLabeler`).

    Parameters
    ----------
    labeler : labeler.search.Labeler
        The per-frame search: its ``markerset``, ``label_frame``, ``reset``,
        ``tolerance_scale`` and ``tolerance_floor_mm`` are used.
    lag : int
        Answer for frame t when frame t + ``lag`` arrives (0: at once).
    max_gap : int
        Frames a trajectory may go unseen and still continue.
    link_gate_mm, start_gate_mm : float, mm
        Largest distance of a point from the prediction of a moving
        trajectory (per frame of its gap, plus one), or from the last point
        of a trajectory seen once.
    separation, separation_mm : float
        A link at distance d needs every other candidate at least
        ``max(separation * d, d + separation_mm)`` away.
    relink_mm : float, mm
        A labeled trajectory coming back from a gap is not linked to a point
        farther than this from where its group's pose of the last frame,
        moved on, puts its marker (across a gap the link gate is wide enough
        to reach a neighbouring marker); 0: off.
    vote_power, decay, min_vote, min_vote_small : float
        A frame's label votes ``confidence ** vote_power``; earlier votes are
        multiplied by ``decay`` at each new vote; a trajectory takes the
        label of its largest vote once that reaches ``min_vote``
        (``min_vote_small`` for a marker of a group of 1 or 2: the search
        finds those from their neighbours, with less confidence).
    start_frames, start_vote : int, float
        In the first ``start_frames`` frames after the start (or a
        :meth:`reset`) every label needs a vote of ``start_vote`` at least:
        no pose checks the search's answers yet, and a wrong one taken then
        is held by the trajectory (a single answer of confidence 0.88, or
        two of 0.75).
    min_vote_unposed : float
        The vote a label needs (if less than ``min_vote``) for a marker of a
        rigid group not posed yet whose tracked neighbour holds it by a
        learned joint (checked next, ``joint_check_mm``): the search's word,
        at the start of a trial, where no pose exists to check it.
    unposed_search_only : bool
        ``min_vote_unposed`` serves only where this frame's search names the
        trajectory so: votes of the group search (``rescue``) alone, on a
        group showing one or two markers, are not the search's word (a
        marker of the group taken for another of it).
    duel_min, duel_confidence, duel_frames, duel_hits : int, float, int, int
        A wrong cold start: a tracked group whose labels sit on trajectories
        that at most ``duel_hits`` frames' searches named so, while the search
        of one of the first ``duel_frames`` frames after a start names the
        group on ``duel_min`` or more other points (each with confidence
        ``duel_confidence``, none labeled otherwise, more points than the
        group's labels hold, and agreeing with the joint centres of its
        tracked neighbours within ``rescue_joint_mm``): the group's labels
        are dropped (their votes for its markers cleared) and its pose
        forgotten. Two markers of another group and a ghost taken for a
        group, at a start, are held by the group's own track otherwise
        (``duel_min`` 0: off).
    contradict_confidence, contradict_ratio : float
        A trajectory's label is withheld in a frame whose search gives its
        point another label with at least ``contradict_confidence``, or one
        whose votes on the trajectory reach ``contradict_ratio`` times the
        label's own (0: off).
    pose_check_mm : float, mm
        A labeled point farther than this from where its group's fitted pose
        puts its marker loses its label in that frame, unless its
        trajectory carried that label in the last fit and its distance grew
        by at most ``drift_step_mm`` since (a marker sliding on the skin
        keeps its label; a jump or a new label is checked). Such a drifted
        point does not move the pose.
    drift_step_mm : float, mm
    collinear_mm : float, mm
        A new label is checked against the pose its group's labeled markers
        give only where those spread this far off a line (second singular
        value); else against its learned distances to them (or, with fewer
        than 3 labeled, against a fresh pose moved on).
    pose_gate_mm : float, mm
        An unlabeled point within this distance of a hidden marker of a
        posed group (and clear of other points) is named that marker.
    pair_scale : float
        Two labeled points of one group whose distance is outside the
        learned range (``distance_min``..``distance_max``) by more than this
        many tolerances (the labeler's) break the pair: the one in most
        broken pairs loses its label in the frame.
    new_label_gate_mm : float, mm
        A label new to its trajectory is refused when the pose of its group
        (fitted to the points already labeled, or carried on) puts the
        marker farther than this from the point.
    unsupported_vote, support_mm : float, mm
        The tracked poses as the prior: where a group's pose was fitted to 3
        or more markers in the last ``prior_age`` frames, a label its moved-on
        pose (velocity) puts farther than ``support_mm`` from the point needs
        a vote of at least ``unsupported_vote`` (not ``min_vote``).
    prior_age : int
        Frames a fitted pose serves as that prior.
    backfill_vote : float
        With a lag: a trajectory named or renamed since frame t gives frame
        t its new label when its vote for it is at least this (and frame t
        gave the point no label, or its own search agreed).
    pose_vote : float
        The vote of a naming by the group pose.
    pose_max_age : int
        Frames a group's pose is carried on (by its velocity, 1–2 labeled
        markers and joints) since it was last fitted to 3 labeled markers.
    young_age : int
        A pose held by joints and its prediction only (no labeled marker of
        the group in the frame) names a point, within half ``pose_gate_mm``,
        only up to this many frames since it was fitted to 3 markers.
    max_points : int
        Frames with more finite points than this are linked by their first
        ``max_points`` only (the search still sees them all): bounded time.
    track : bool
        Track the rigid groups (:mod:`labeler.stream_tracker`): the tracker's
        links name the points the votes left unnamed.
    track_veto_confidence : float
        A tracked pose does not vote for a point the search labels otherwise
        with at least this confidence (a pose fitted to wrong labels would
        otherwise hold them against the search).
    track_age, track_unseen : int
        A pose is tracked for ``track_age`` frames after a fit to 3 or more
        markers, while it was posed in the last ``track_unseen + 1`` frames.
    track_gate_mm, track_gate_growth_mm, track_separation, track_separation_mm : float
        Gate of a tracked marker's link (plus the growth per unposed frame)
        and the margin it needs over every other candidate (as
        ``separation`` and ``separation_mm``).
    track_vote : float
        The vote of a tracker's link for its trajectory.
    track_contradict : int
        A track whose points the search labels otherwise, confidently, on at
        least this many points (more than it agrees on) is dropped.
    velocity_smoothing : float in [0, 1)
        Weight of the previous velocity in each new measurement.
    joint_check_mm : float, mm
        A label whose point is farther than this from its marker's learned
        distance to a joint centre that a tracked neighbour puts is dropped
        in the frame.
    joint_majority : bool
        Drop it only when it is so for most of the tracked neighbours of its
        group (one neighbour's pose may have drifted); False: for any.
    skip_search, skip_age : int
        Skip the per-frame search on a frame that follows one where every
        rigid group was posed (fitted to 3 or more markers within
        ``skip_age`` frames), every marker of a group of 1-2 was labeled and
        no trajectory's label was withheld, at most ``skip_search`` frames
        in a row (0: always search). A search answer given to :meth:`push`
        for a skipped frame is not used (:attr:`last_searched` tells).
    skip_groups : int
        On a frame that is not skipped, search only for the groups not
        confirmed in the last ``skip_groups`` frames in a row (a rigid group
        fitted to 3 or more markers within ``skip_age`` frames and posed,
        none of its labels withheld or changed; 0: search every group):
        the confirmed groups are given to the search as located
        where their trajectories' labels put them (:mod:`labeler.subset_search`),
        the context of its neighbour and joint steps, and their points get
        no vote of the search in that frame (their tracks vote). Such a frame
        counts as skipped for ``skip_search``: the full search runs at least
        every ``skip_search + 1`` frames, so that a wrong label a track holds
        meets the search's contradiction within that. A search answer given
        to :meth:`push` is used whole.
    rescue, rescue_pairs : bool
        Search for untracked groups among the free points; also from two
        points and a joint centre.
    rescue_min, rescue_max_seeds : int
        Markers an assignment from a triangle needs; distinct assignments
        past which a frame is too ambiguous to search.
    rescue_vote, rescue_label_vote : float
        The vote of a found assignment; the vote its points need to be named.
    rescue_joint_mm : float, mm
        A found assignment must put each joint centre within this distance
        of where the tracked neighbour puts it (and each point within this
        distance of its learned reach from it).
    rescue_ratio, rescue_margin_mm : float
        The best assignment is clear when every other of as many markers has
        a residual above ``rescue_ratio`` times its own plus ``rescue_margin_mm``.
    shape_rate, shape_min, shape_max_mm, shape_fit_mm : float, int, mm, mm
        Live group shapes: each group fitted to ``shape_min`` or more labeled
        points in a frame, all within ``shape_fit_mm`` of the fit, moves the
        place of each of those markers in its frame by ``shape_rate`` of the
        way to where it sits now (at most ``shape_max_mm`` from the learned
        place; 0: off). The skin slides slowly, so a marker's recent place
        in its group's frame puts it (and fits the group) better than the
        learned mean does; a hidden marker keeps its last place.
    anchor_fits : bool
        A group fitted to 3 or more labeled points is fitted again with the
        joint centres its posed neighbours put and its predicted pose (as a
        group showing 1-2 markers is), where the prediction agrees: three
        points near a line, or points sliding on the skin, leave the turn of
        the group loose, which hides its other markers far from where they
        are.

    """

    def __init__(self, labeler, *, lag: int = 0, **options):
        if not all(hasattr(labeler, a) for a in ("markerset", "label_frame", "reset", "tolerance_scale",
                                                  "tolerance_floor_mm")):
            raise StreamError(f"LabelStream(labeler): expected a labeler.search.Labeler, got {type(labeler).__name__}")
        self.labeler = labeler
        if isinstance(lag, bool) or not isinstance(lag, (int, np.integer)) or lag < 0:
            raise StreamError(f"OnlineLabeler(lag=...): expected a non-negative integer, got {lag!r}")
        self.lag = int(lag)
        unknown = set(options) - set(ONLINE_DEFAULTS)
        if unknown:
            raise StreamError(f"OnlineLabeler: unknown options {sorted(unknown)}; expected some of "
                               f"{sorted(ONLINE_DEFAULTS)}")
        opt = {**ONLINE_DEFAULTS, **options}
        for name in ("max_gap", "pose_max_age", "young_age", "max_points", "prior_age", "track_age", "track_unseen",
                     "rescue_min", "rescue_max_seeds",
                     "track_contradict", "duel_min", "duel_frames", "duel_hits", "skip_search", "skip_age",
                     "skip_groups", "shape_min", "start_frames"):
            v = opt[name]
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < (1 if name == "max_points" else 0):
                raise StreamError(f"OnlineLabeler({name}=...): expected a non-negative integer, got {v!r}")
            setattr(self, name, int(v))
        for name in ("link_gate_mm", "start_gate_mm", "separation", "separation_mm", "vote_power", "decay",
                     "min_vote", "min_vote_small", "min_vote_unposed", "contradict_confidence", "contradict_ratio", "pose_check_mm", "drift_step_mm", "collinear_mm", "pose_gate_mm", "pose_vote", "new_label_gate_mm", "pair_scale", "backfill_vote",
                     "unsupported_vote", "support_mm", "track_gate_mm", "track_gate_growth_mm",
                     "track_separation", "track_separation_mm", "track_vote", "track_veto_confidence", "velocity_smoothing",
                     "rescue_vote", "rescue_joint_mm", "joint_check_mm",
                     "rescue_ratio", "rescue_margin_mm", "rescue_label_vote", "shape_rate", "shape_max_mm",
                     "shape_fit_mm", "relink_mm", "start_vote", "duel_confidence"):
            try:
                v = float(opt[name])
            except (TypeError, ValueError):
                raise StreamError(f"OnlineLabeler({name}=...): expected a number, got {opt[name]!r}") from None
            if not np.isfinite(v) or v < 0:
                raise StreamError(f"OnlineLabeler({name}=...): expected a non-negative finite number, got {v!r}")
            setattr(self, name, v)
        if not 0 < self.decay <= 1:
            raise StreamError(f"OnlineLabeler(decay=...): expected a number in (0, 1], got {self.decay!r}")
        self.check_anchored = int(opt["check_anchored"])
        self.rename_labeled = bool(opt["rename_labeled"])
        self.track = bool(opt["track"])
        self.rescue = bool(opt["rescue"])
        self.rescue_pairs = bool(opt["rescue_pairs"])
        self.joint_majority = bool(opt["joint_majority"])
        self.anchor_fits = bool(opt["anchor_fits"])
        self.unposed_search_only = bool(opt["unposed_search_only"])
        if not 0 <= self.velocity_smoothing < 1:
            raise StreamError(f"OnlineLabeler(velocity_smoothing=...): expected a number in [0, 1), "
                               f"got {self.velocity_smoothing!r}")
        self._tables(self.labeler.markerset)
        try:  # a labeler whose label_frame takes no known groups gets the full search
            self._subset = "known" in inspect.signature(self.labeler.label_frame).parameters
        except (TypeError, ValueError):
            self._subset = False
        self._rescue_tables()
        self.reset()

    # ------------------------------------------------------------------ setup
    def _tables(self, ms: MarkerSet) -> None:
        """Group tables computed once from the marker set (no state)."""
        m, g = ms.n_markers, ms.n_groups
        members = [ms.group_members(i) for i in range(g)]
        s = max(len(x) for x in members)
        table = np.full((g, s), -1, dtype=np.int64)
        for i, mem in enumerate(members):
            table[i, : len(mem)] = mem
        self._members = members
        self._table = table
        self._n_g = np.array([len(x) for x in members])
        self._rigid = np.flatnonzero(self._n_g >= 3)
        pos = np.where(table[..., None] >= 0, ms.positions[np.maximum(table, 0)], 0.0)
        self._model_learned = np.where(np.isfinite(pos), pos, 0.0)
        self._model = self._model_learned.copy()  # the live shapes (the learned ones adapted, :meth:`_adapt_shapes`)
        self._centroid_m = self._model.sum(axis=1) / np.maximum(self._n_g, 1)[:, None]
        self._mean = ms.distance_mean
        self._marker_group = ms.marker_group
        self._dmin, self._dmax = ms.distance_min, ms.distance_max
        # the search finds a marker of a group of 1-2 from its neighbours, with a lower confidence
        self._min_vote_m = np.where(self._n_g[ms.marker_group] >= 3, self.min_vote, self.min_vote_small)
        self._tol = ms.tolerance_mm(scale=self.labeler.tolerance_scale, floor_mm=self.labeler.tolerance_floor_mm)
        # learned joints: (group, neighbour, centre in the group's frame, centre in the neighbour's frame)
        joints = []
        if ms.joint_in_group is not None and ms.joint_spread_mm is not None:
            for c in range(g):
                p = ms.parent_index(c)
                if p < 0 or not np.isfinite(ms.joint_spread_mm[c]) or self._n_g[c] < 3 or self._n_g[p] < 3:
                    continue
                jg, jp = ms.joint_in_group[c], ms.joint_in_parent[c]
                if np.all(np.isfinite(jg)) and np.all(np.isfinite(jp)):
                    joints.append((c, p, jg, jp))
                    joints.append((p, c, jp, jg))
        self._joints = {i: [(nb, a, b) for gi, nb, a, b in joints if gi == i] for i in range(g)}
        # rigid groups in parent-first order (a group posed from a joint needs its neighbour posed first)
        depth = np.zeros(g, dtype=np.int64)
        for i in range(g):
            p, d = ms.parent_index(i), 0
            while p >= 0 and d < g:
                p, d = ms.parent_index(p), d + 1
            depth[i] = d
        self._rigid_order = self._rigid[np.argsort(depth[self._rigid], kind="stable")]
        self._m = m
        self._small_markers = np.flatnonzero(self._n_g[ms.marker_group] < 3)
        self._parent = np.array([ms.parent_index(i) for i in range(g)], dtype=np.int64)

    def reset(self) -> None:
        """Forget every trajectory, pose and pending frame (call :meth:`flush` first to keep them)."""
        m, g = self._m, len(self._n_g)
        self._tr_id = np.zeros(0, dtype=np.int64)
        self._tr_pos = np.zeros((0, 3))
        self._tr_vel = np.zeros((0, 3))
        self._tr_moving = np.zeros(0, dtype=bool)
        self._tr_age = np.zeros(0, dtype=np.int64)
        self._tr_label = np.zeros(0, dtype=np.int64)
        self._tr_score = np.zeros((0, m))
        self._tr_resid = np.zeros(0)  # distance to the last fitted pose of the trajectory's label (NaN: none)
        self._tr_resid_mk = np.zeros(0, dtype=np.int64)  # the label that distance was measured for
        self._tr_hits = np.zeros(0, dtype=np.int64)  # frames whose search named the trajectory with its label
        self._next_id = 0
        self._model = self._model_learned.copy()
        self._pose_r = np.tile(np.eye(3), (g, 1, 1))
        self._pose_t = np.zeros((g, 3))
        self._pose_v = np.zeros((g, 3))  # velocity of the group's model centroid, mm per frame
        self._pose_w = np.zeros((g, 3))  # angular velocity, rotation vector per frame
        self._pose_fresh = np.zeros(g, dtype=bool)
        self._pred_cache = {}  # the velocities were measured (not set to 0 at a start)
        self._pose_age = np.full(g, -1, dtype=np.int64)  # frames since fitted to 3+ markers; -1: no pose
        self._pose_seen = np.zeros(g, dtype=np.int64)  # frames since the pose was last updated
        self._pending: deque = deque()
        # trajectories ended while frames that show them are pending (lag > 0): id, label, vote, frame
        self._ended_id = np.zeros(0, dtype=np.int64)
        self._ended_label = np.zeros(0, dtype=np.int64)
        self._ended_vote = np.zeros(0)
        self._ended_frame = np.zeros(0, dtype=np.int64)
        self._frame = 0
        self._confirmed = False  # the last frame had every rigid group fitted and no label withheld
        self._stable_groups = np.zeros(g, dtype=np.int64)  # per group: frames confirmed, its labels unchanged
        self._known_now = np.zeros(g, dtype=bool)  # the groups given to this frame's search as located
        self.last_search_full = True
        self._skipped = 0  # frames in a row without the per-frame search
        self._since_full = 0  # frames since the search last looked for every group
        self.last_searched = True
        self.labeler.reset()

    @property
    def names(self) -> tuple:
        """Marker names (M,)."""
        return self.labeler.markerset.names

    @property
    def n_pending(self) -> int:
        """Frames pushed whose answer has not been returned yet (at most ``lag``)."""
        return len(self._pending)

    # ------------------------------------------------------------ interface
    def push(self, points, *, search=None) -> StreamAnswer | None:
        """Label one more frame.

        Parameters
        ----------
        points : (K, 3) float, mm
            The frame's points in any order; NaN rows are ignored.
        search : labeler.search.FrameLabels, optional
            The per-frame search's answer for these points
            (``labeler.label_frame(points)``), when already computed; by
            default it is computed here.

        Returns
        -------
        StreamAnswer or None
            The answer for the frame pushed ``lag`` frames ago (this one when
            ``lag`` is 0); None while fewer than ``lag + 1`` frames were
            pushed since the start or the last :meth:`reset`.
        """
        pts = _as_points(points)
        if search is not None and not (all(hasattr(search, a) for a in ("labels", "status", "confidence"))
                                       and len(search.labels) == len(pts) and len(search.status) == self._m):
            raise StreamError(f"push(search=...): expected the FrameLabels of these {len(pts)} points, "
                               f"got {type(search).__name__}")
        skip = self._may_skip()
        if skip:  # every group tracked and confirmed: the per-frame search is not needed (nor its given answer)
            search = self._no_search(len(pts))
        self.last_searched = not skip
        self.last_search_full = not skip  # (a search of some groups only: _search says so)
        if skip:
            self._known_now[:] = True
        try:
            self._pending.append(self._step(pts, search))
        except Exception:  # never raise because of a frame's content
            _log.exception("online labeling failed for a frame of %d points; starting again", len(pts))
            self._drop_state()
            self._pending.append(self._unlabeled_entry(pts))
        self._frame += 1
        if len(self._pending) > self.lag:
            return self._emit_safe(self._pending.popleft())
        return None

    def flush(self) -> list:
        """The answers of the frames still pending (the last ``lag``), oldest first.

        The labeler keeps its trajectories: pushing may go on.

        Returns
        -------
        list of StreamAnswer
        """
        out = []
        while self._pending:
            out.append(self._emit_safe(self._pending.popleft()))
        return out

    # ------------------------------------------------------------ one frame
    def _may_skip(self) -> bool:
        """Whether this frame may go without the per-frame search: every rigid group was fitted to 3 or more
        of its markers in the previous frame with no label withheld, and the search ran in the last
        ``skip_search`` frames."""
        return bool(self.skip_search and self._confirmed and self._skipped < self.skip_search
                    and self._since_full < self.skip_search)

    def _no_search(self, k: int) -> StreamAnswer:
        m = self._m
        return StreamAnswer(np.full(k, -1, np.int64), np.full((m, 3), np.nan), np.full(m, STATUS_MISSING, np.int8),
                            np.zeros(m))

    def _drop_state(self):
        pending = self._pending
        frame = self._frame
        self.reset()
        self._pending, self._frame = pending, frame

    def _unlabeled_entry(self, pts):
        k = len(pts)
        return {"k": k, "ids": np.full(k, -1, np.int64), "labels": np.full(k, -1, np.int64),
                "search": np.full(k, -1, np.int64),
                "track_label": np.full(k, -1, np.int64), "points": pts,
                "est": np.full((self._m, 3), np.nan), "est_conf": np.zeros(self._m),
                "status": np.full(self._m, STATUS_MISSING, np.int8), "conf": np.zeros(self._m)}

    def _search(self, pts: np.ndarray, finite: np.ndarray, row: np.ndarray):
        """The per-frame search's answer: of every group, or (``skip_groups``) of the groups not confirmed
        by their tracks, the confirmed ones given as located (:mod:`labeler.subset_search`); a full
        search at least every ``skip_search + 1`` frames."""
        known = None
        stable = self._stable_groups >= self.skip_groups
        if self.skip_groups and self._subset and self._since_full < self.skip_search and stable.any():
            held = np.full(len(pts), -1, dtype=np.int64)
            held[finite] = self._tr_label[row]
            known = known_assignment(self._table, self._slot_of, self._marker_group, stable, held)
        self.last_search_full = known is None
        self._known_now[:] = False
        if known is None:
            return self.labeler.label_frame(pts)
        self._known_now[known[0]] = True
        context, pts = split_known(known, self._parent, pts)
        if context is None:
            return self.labeler.label_frame(pts)
        return without_known(self.labeler.label_frame(pts, known=context), context[0], self._table)

    def _step(self, pts: np.ndarray, fl) -> dict:
        k = len(pts)
        finite = np.flatnonzero(np.all(np.isfinite(pts), axis=1))[: self.max_points]
        x = pts[finite]
        row = self._link(x)  # track row of each finite point
        if fl is None:
            fl = self._search(pts, finite, row)
        # votes of the search's answer
        flab = fl.labels[finite]
        has = flab >= 0
        lab_conf = np.where(has, fl.confidence[np.maximum(flab, 0)], 0.0)
        rows = row[has]
        if len(rows):
            self._tr_score[rows] *= self.decay
            self._tr_score[rows, flab[has]] += lab_conf[has] ** self.vote_power
        if self.track:  # the tracked poses, moved on, name the points they reach first
            tk, tk_where = self._track(x)
            hit = tk >= 0
            # the track does not vote where the search names the point otherwise: a pose fitted to wrong
            # labels would otherwise keep them against the search
            hit &= ~(has & (flab != tk) & (lab_conf >= self.track_veto_confidence))
            if hit.any():
                self._tr_score[row[hit & ~has]] *= self.decay  # every vote decays the earlier ones
                self._tr_score[row[hit], tk[hit]] += self.track_vote
        if self.duel_min and self._frame < self.duel_frames:
            self._duel_groups(x, row, flab, lab_conf)
        before = self._tr_label[row].copy()
        pred = self._predicted_markers() if self.unsupported_vote > 0 else None
        self._relabel(row, x, pred, flab)
        out = self._tr_label[row].copy()
        contra = has & (out >= 0) & (flab != out) & (lab_conf >= self.contradict_confidence)
        if self.contradict_ratio > 0:  # or by a label of the search whose votes come near the trajectory's
            sc = self._tr_score[row]
            ix = np.arange(len(row))
            contra |= has & (out >= 0) & (flab != out) & (
                sc[ix, np.maximum(flab, 0)] >= self.contradict_ratio * sc[ix, np.maximum(out, 0)])
        if contra.any() and pred is not None:  # the prior: a pose-borne label outvotes a pose-free one
            near = self._near_prediction(pred, out, x) & ~self._near_prediction(pred, flab, x)
            contra &= ~near
        out[contra] = -1
        out = self._exclusive(row, out)
        if self.track:
            out = self._track_override(x, row, out, tk, tk_where, flab, lab_conf)
        if self.track:
            out = self._check_joints(x, out)
        if self.rescue:
            out = self._rescue(x, row, out)
        self._check_pairs(x, row, out, before)
        # group poses: check the labels, name what a pose puts at a hidden marker
        est = np.full((self._m, 3), np.nan)
        est_conf = np.zeros(self._m)
        self._check_new_labels(x, row, out, before)
        out = self._poses(x, row, out, est, est_conf, contra)
        if self.shape_rate > 0:
            self._adapt_shapes(x, out)
        # the evidence behind each label: how many frames' searches named it so (counted again when it changes)
        now = self._tr_label[row]
        self._tr_hits[row] = np.where(now == before, self._tr_hits[row], 0) + (has & (flab == now) & (now >= 0))
        self._skipped = 0 if self.last_searched else self._skipped + 1
        self._since_full = 0 if self.last_searched and self.last_search_full else self._since_full + 1
        if self.skip_search:
            held = self._tr_label[row]
            small_ok = True
            if len(self._small_markers):
                seen = np.zeros(self._m, dtype=bool)
                seen[out[out >= 0]] = True
                small_ok = bool(seen[self._small_markers].all())
            # per rigid group: fitted within skip_age frames, posed in this one, none of its labels withheld
            age, rigid = self._pose_age[self._rigid], self._rigid
            conf_g = np.zeros(len(self._n_g), dtype=bool)
            conf_g[rigid] = (age >= 0) & (age <= self.skip_age) & (self._pose_seen[rigid] == 0)
            withheld = (held >= 0) & (out != held)
            if withheld.any():
                conf_g[self._marker_group[held[withheld]]] = False
                other = out[withheld]
                conf_g[self._marker_group[other[other >= 0]]] = False
            self._confirmed = bool(len(rigid) and conf_g[rigid].all() and small_ok and not withheld.any())
            if self.skip_groups:  # and, for the subset search, with no label of the group changed in a while
                changed = held != before
                conf_g[self._marker_group[held[changed & (held >= 0)]]] = False
                conf_g[self._marker_group[before[changed & (before >= 0)]]] = False
                disputed = has & (flab != held)  # nor disputed by the search in this frame
                conf_g[self._marker_group[held[disputed & (held >= 0)]]] = False
                conf_g[self._marker_group[flab[disputed]]] = False
                # and found by the search, where it was searched for: 3 of its labels agreed
                agreed = np.bincount(self._marker_group[held[has & (flab == held)]], minlength=len(conf_g)) >= 3
                counts = conf_g & (agreed | self._known_now)
                self._stable_groups = np.where(conf_g, self._stable_groups + counts, 0)
        labels = np.full(k, -1, dtype=np.int64)
        labels[finite] = out
        ids = np.full(k, -1, dtype=np.int64)
        ids[finite] = self._tr_id[row]
        track_label = np.full(k, -1, dtype=np.int64)
        track_label[finite] = self._tr_label[row]
        # the search's own statuses where nothing was labeled (ambiguous stays ambiguous)
        return {"k": k, "ids": ids, "labels": labels, "track_label": track_label, "points": pts,
                "search": fl.labels, "est": est, "est_conf": est_conf, "status": fl.status,
                "conf": self._vote_confidence(row, out, labels, finite)}

    def _duel_groups(self, x, row, flab, lab_conf):
        """A rigid group the search names on ``duel_min`` or more points (each with ``duel_confidence``), none of
        them the points its trajectories' labels sit on, and on more points than those: the trajectories'
        labels of the group are dropped (their votes for its markers cleared) and its pose forgotten. A wrong
        start (two markers of another group and a ghost taken for the group) holds itself by its own track;
        the search's fuller answer elsewhere is the strong per-frame evidence that contradicts it."""
        has = (flab >= 0) & (lab_conf >= self.duel_confidence)
        if has.sum() < self.duel_min:
            return
        g_s = np.bincount(self._marker_group[flab[has]], minlength=len(self._n_g))
        cand = np.flatnonzero((g_s >= self.duel_min) & (self._n_g >= 3))
        if not len(cand):
            return
        cur = self._tr_label[row]
        tracked = set(self._tracked().tolist())  # a tracked pose holds its labels by its own votes
        g_cur = np.where(cur >= 0, self._marker_group[np.maximum(cur, 0)], -1)
        g_flab = np.where(has, self._marker_group[np.maximum(flab, 0)], -1)
        for gi in cand:
            mine = g_cur == gi
            n_mine = int(mine.sum())
            theirs = g_flab == gi
            if not n_mine or n_mine >= g_s[gi] or (mine & theirs).any():
                continue
            if ((cur >= 0) & theirs & (g_cur != gi)).any():  # the fuller answer takes points other labels hold
                continue
            r = row[mine]
            if self._tr_hits[r].max() > self.duel_hits:  # labels the search named so again: not a lone answer
                continue
            if gi not in tracked or not self._duel_joints_agree(gi, x, flab, theirs, tracked):
                continue
            self._tr_label[r] = -1
            self._tr_score[np.ix_(r, self._members[gi])] = 0.0
            self._tr_resid[r] = np.nan
            self._pose_age[gi] = -1

    def _duel_joints_agree(self, gi, x, flab, theirs, tracked):
        """Whether the search's answer for group ``gi`` (its points ``theirs``, labels ``flab``), fitted rigidly,
        puts each learned joint centre within ``rescue_joint_mm`` of where its tracked neighbours (``tracked``,
        a set of groups) put it by their moved-on poses (True without a tracked neighbour): a fuller answer
        may be a wrong one, confident."""
        nbs = [j for j in self._joints.get(gi, []) if j[0] in tracked]
        if not nbs:
            return True
        pts = np.flatnonzero(theirs)
        slots = self._slot_of[flab[pts]]
        model = self._model[gi, slots]
        r, t = rigid_poses(model, x[pts][None], np.ones((1, len(pts))))
        rr, tt = self._predicted_all(1)
        for nb, here, there in nbs:
            mine = r[0] @ here + t[0]
            other = rr[nb] @ there + tt[nb]
            if np.linalg.norm(mine - other) > self.rescue_joint_mm:
                return False
        return True

    def _adapt_shapes(self, x, out):
        """Each group fitted to ``shape_min`` or more labeled points in this frame, all within ``shape_fit_mm``
        of its fit, moves its live shape toward where they sit in its frame (by ``shape_rate``, at most
        ``shape_max_mm`` from the learned shape): the skin moves slowly, so a marker's recent place in its
        group's frame puts it better than the learned mean does (a hidden marker keeps its last place)."""
        point_of = np.full(self._m, -1, dtype=np.int64)
        ok = np.flatnonzero(out >= 0)
        point_of[out[ok]] = ok
        g = self._rigid[self._pose_age[self._rigid] == 0]
        if not len(g):
            return
        assign = np.where(self._table[g] >= 0, point_of[np.maximum(self._table[g], 0)], -1)
        lab = assign >= 0
        g_ok = lab.sum(axis=1) >= self.shape_min
        if not g_ok.any():
            return
        g, assign, lab = g[g_ok], assign[g_ok], lab[g_ok]
        r, t = self._pose_r[g], self._pose_t[g]
        obs = x[np.maximum(assign, 0)]
        local = np.einsum("gsj,gjk->gsk", obs - t[:, None], r)  # R^T (x - t), row vectors
        res = np.where(lab, np.linalg.norm(local - self._model[g], axis=2), 0.0)
        fine = (res <= self.shape_fit_mm).all(axis=1)
        if not fine.any():
            return
        g, local, lab = g[fine], local[fine], lab[fine]
        new = self._model[g] + self.shape_rate * (local - self._model[g])
        dev = new - self._model_learned[g]
        n = np.linalg.norm(dev, axis=2, keepdims=True)
        new = self._model_learned[g] + dev * np.minimum(1.0, self.shape_max_mm / np.maximum(n, 1e-12))
        self._model[g] = np.where(lab[..., None], new, self._model[g])

    def _near_prediction(self, pred, lab, x):
        """(Kx,) bool: the point sits within ``support_mm`` of where a fresh pose puts its label ``lab``."""
        at = pred[np.maximum(lab, 0)]
        known = (lab >= 0) & np.all(np.isfinite(at), axis=1)
        return known & (np.linalg.norm(np.where(known[:, None], x - at, 0.0), axis=1) <= self.support_mm)

    def _predicted_markers(self) -> np.ndarray:
        """(M, 3) mm: where the pose of each group fitted to 3+ markers in the last ``prior_age`` frames,
        moved on by its velocity, puts its markers now (NaN elsewhere)."""
        r, t = self._predicted_all(1)
        return predicted_markers(self._rigid, self._pose_age, int(self.prior_age), self._table, self._model, r, t, self._m)

    def _vote_confidence(self, row, out, labels, finite):
        conf = np.zeros(self._m)
        ok = out >= 0
        if ok.any():
            sc = self._tr_score[row[ok]]
            total = np.maximum(sc.sum(axis=1), 1e-12)
            mine = sc[np.arange(len(sc)), out[ok]]
            conf[out[ok]] = np.clip(mine / total * np.minimum(1.0, mine / max(self.min_vote * 10, 1e-12)), 0, 1)
        return conf

    def _link(self, x: np.ndarray) -> np.ndarray:
        """Link the frame's points to the trajectories; returns each point's track row."""
        self._tr_age += 1
        alive = self._tr_age <= self.max_gap + 1
        if self.lag:
            keep = self._ended_frame >= self._frame - self.lag - self.max_gap - 2
            if not keep.all():
                self._ended_id, self._ended_label = self._ended_id[keep], self._ended_label[keep]
                self._ended_vote, self._ended_frame = self._ended_vote[keep], self._ended_frame[keep]
        if not alive.all():
            if self.lag:
                dead = np.flatnonzero(~alive)
                lab = self._tr_label[dead]
                self._ended_id = np.concatenate([self._ended_id, self._tr_id[dead]])
                self._ended_label = np.concatenate([self._ended_label, lab])
                self._ended_vote = np.concatenate([self._ended_vote, self._tr_score[dead, np.maximum(lab, 0)]])
                self._ended_frame = np.concatenate([self._ended_frame, np.full(len(dead), self._frame)])
            for name in ("_tr_id", "_tr_pos", "_tr_vel", "_tr_moving", "_tr_age", "_tr_label", "_tr_score",
                         "_tr_resid", "_tr_resid_mk", "_tr_hits"):
                setattr(self, name, getattr(self, name)[alive])
        n, kx = len(self._tr_id), len(x)
        row = np.full(kx, -1, dtype=np.int64)
        if n and kx:
            age = self._tr_age
            r, c = link_kernel(self._tr_pos, self._tr_vel, self._tr_moving, age, x, float(self.link_gate_mm),
                               float(self.start_gate_mm), float(self.separation), float(self.separation_mm))
            if len(r) and self.relink_mm > 0:
                r, c = self._relinks_posed(x, r, c, age)
            if len(r):
                row[c] = r
                self._tr_vel[r] = (x[c] - self._tr_pos[r]) / age[r, None]
                self._tr_moving[r] = True
                self._tr_pos[r] = x[c]
                self._tr_age[r] = 0
        fresh = np.flatnonzero(row < 0)
        if len(fresh):
            nf = len(fresh)
            row[fresh] = np.arange(n, n + nf)
            self._tr_id = np.concatenate([self._tr_id, np.arange(self._next_id, self._next_id + nf)])
            self._next_id += nf
            self._tr_pos = np.concatenate([self._tr_pos, x[fresh]])
            self._tr_vel = np.concatenate([self._tr_vel, np.zeros((nf, 3))])
            self._tr_moving = np.concatenate([self._tr_moving, np.zeros(nf, bool)])
            self._tr_age = np.concatenate([self._tr_age, np.zeros(nf, np.int64)])
            self._tr_label = np.concatenate([self._tr_label, np.full(nf, -1, np.int64)])
            self._tr_score = np.concatenate([self._tr_score, np.zeros((nf, self._m))])
            self._tr_resid = np.concatenate([self._tr_resid, np.full(nf, np.nan)])
            self._tr_resid_mk = np.concatenate([self._tr_resid_mk, np.full(nf, -1, np.int64)])
            self._tr_hits = np.concatenate([self._tr_hits, np.zeros(nf, np.int64)])
        return row

    def _relinks_posed(self, x, r, c, age):
        """Links (r, c) less the links of labeled trajectories back from a gap to a point farther than
        ``relink_mm`` from where their group's pose of the last frame, moved on, puts their marker (a
        neighbour's point reached across the gap)."""
        gap = np.flatnonzero((age[r] > 1) & (self._tr_label[r] >= 0))
        if not len(gap):
            return r, c
        lab = self._tr_label[r[gap]]
        g = self._marker_group[lab]
        posed = (self._n_g[g] >= 3) & (self._pose_age[g] >= 0) & (self._pose_seen[g] == 0)
        if not posed.any():
            return r, c
        rr, tt = self._predicted_all(1)
        at = np.einsum("gij,gj->gi", rr[g], self._model[g, self._slot_of[lab]]) + tt[g]
        far = posed & (np.linalg.norm(at - x[c[gap]], axis=1) > self.relink_mm)
        keep = np.ones(len(r), dtype=bool)
        keep[gap[far]] = False
        return r[keep], c[keep]

    def _relabel(self, row, x, pred, flab=None):
        """Each trajectory of the frame takes the label of its largest vote (once it reaches ``min_vote``)."""
        if not len(row):
            return
        sc = self._tr_score[row]
        best = np.argmax(sc, axis=1)
        top = sc[np.arange(len(row)), best]
        cur = self._tr_label[row]
        need = self._min_vote_m[best]
        if self._frame < self.start_frames:  # a cold start: no pose checks the search's answers yet
            need = np.where(need >= self.min_vote, np.maximum(need, self.start_vote), need)
        if self.min_vote_unposed < self.min_vote and len(self._jt_group):
            # a group not posed yet, held by a tracked neighbour's joint (checked next): the search's word suffices
            held = np.zeros(len(self._n_g), dtype=bool)
            tracked = np.zeros(len(self._n_g), dtype=bool)
            tracked[self._tracked()] = True
            held[self._jt_group[tracked[self._jt_nb]]] = True
            held &= self._pose_age < 0
            word = held[self._marker_group[best]]
            if flab is not None and self.unposed_search_only:  # the search's word: not a vote of the group search
                word &= flab == best
            need = np.where(word, np.minimum(need, self.min_vote_unposed), need)
        if pred is not None:  # the prior: a label a fresh pose puts elsewhere needs more evidence
            known = np.all(np.isfinite(pred[best]), axis=1)
            need = np.where(self._near_prediction(pred, best, x) | ~known, need,
                            np.maximum(need, self.unsupported_vote))
        change = (top >= need) & (best != cur)
        if change.any():
            self._tr_label[row[change]] = best[change]

    def _exclusive(self, row, out):
        """One point per marker: the one with the largest vote for it; none when two tie."""
        ok = np.flatnonzero(out >= 0)
        if len(ok) < 2:
            return out
        lab = out[ok]
        if len(np.unique(lab)) == len(lab):
            return out
        vote = self._tr_score[row[ok], lab]
        order = np.lexsort((-vote, lab))
        lab_o, vote_o = lab[order], vote[order]
        first = np.r_[True, lab_o[1:] != lab_o[:-1]]
        tie = np.zeros(len(order), dtype=bool)
        nxt_same = np.r_[lab_o[1:] == lab_o[:-1], False]
        tie[first & nxt_same] = vote_o[np.flatnonzero(first & nxt_same) + 1] >= vote_o[first & nxt_same]
        drop = ~first | tie
        out = out.copy()
        out[ok[order[drop]]] = -1
        return out

    # ----------------------------------------------------------- group poses


def _as_points(points) -> np.ndarray:
    return frame_points(points, "push(points)", StreamError)


def stream_trial(labeler, points, *, lag: int = 0, search=None, **options):
    """Label a trial as a live system would: the frames pushed one by one to a :class:`LabelStream`.

    Parameters
    ----------
    labeler : labeler.search.Labeler or LabelStream
        A stream is reset first and keeps its own lag and options.
    points : (T, K, 3) float, mm, or sequence of (K_t, 3) arrays
        Ragged frames are padded with NaN rows to the largest K.
    lag : int
    search : labeler.search.TrialLabels, optional
        Each frame's own search answer, already computed
        (``Labeler.label_trial(points, trajectories=False)`` with the same
        labeler, reset at the start): reused instead of searching again, and
        its ``elapsed_ms`` added to the push times. Each given answer is of
        every group: where the stream alone would search only the groups
        not confirmed (``skip_groups``), it takes the whole answer, so the
        labels may differ a little from those of pushing without it
        (``skip_groups=0``: the same).
    **options
        Further options of :class:`LabelStream`.

    Returns
    -------
    labels : (T, K) int64
    positions : (T, M, 3) float64, mm
    status : (T, M) int8
    confidence : (T, M) float64
    elapsed_ms : (T,) float64
        Wall time of the push of each frame (plus its given search time).
    """
    if isinstance(points, np.ndarray):
        if points.size == 0 and points.ndim != 3:
            points = points.reshape(0, 0, 3)
        if points.ndim != 3 or points.shape[2] != 3:
            raise StreamError(f"label_trial(points): expected shape (T, K, 3), got {points.shape}")
        frames = points
        k = points.shape[1]
    else:
        frames = [_as_points(f) for f in points]
        k = max([len(f) for f in frames] + [0])
    stream = labeler if isinstance(labeler, LabelStream) else LabelStream(labeler, lag=lag, **options)
    stream.reset()
    t = len(frames)
    m = stream._m
    labels = np.full((t, k), -1, dtype=np.int64)
    positions = np.full((t, m, 3), np.nan)
    status = np.full((t, m), STATUS_MISSING, dtype=np.int8)
    confidence = np.zeros((t, m))
    elapsed = np.zeros(t)
    answers = []
    if search is not None and not (hasattr(search, "labels") and len(search.labels) == t):
        raise StreamError(f"label_trial(search=...): expected the TrialLabels of these {t} frames, "
                          f"got {type(search).__name__}")
    for i, f in enumerate(frames):
        given = None
        if search is not None:
            given = StreamAnswer(search.labels[i, : len(f)], search.positions[i], search.status[i],
                                 search.confidence[i])
        t0 = time.perf_counter()
        r = stream.push(f, search=given)
        elapsed[i] = (time.perf_counter() - t0) * 1e3 + (search.elapsed_ms[i] if search is not None and stream.last_searched
                                                            else 0.0)
        if r is not None:
            answers.append(r)
    answers += stream.flush()
    for i, r in enumerate(answers):
        labels[i, : len(r.labels)] = r.labels
        positions[i], status[i], confidence[i] = r.positions, r.status, r.confidence
    return labels, positions, status, confidence, elapsed
