"""Answers of the causal labeler (:mod:`labeler.streaming`): the lag bookkeeping and each frame's answer.

With ``lag=L`` the answer for frame t is given when frame t + L is pushed: a
trajectory named or renamed since frame t gives its new label to its points
of frame t where frame t gave them none, or where frame t's own search agreed
(:meth:`AnswerSteps._emit`). :class:`StreamAnswer` is one frame's answer:
the labels of its points, each marker's position (observed, or estimated
from its group's pose), status and confidence (:meth:`AnswerSteps._assemble`).
:class:`AnswerSteps` is a mixin of :class:`labeler.streaming.LabelStream`.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from labeler.rigid import rigid_poses
from labeler.status import STATUS_AMBIGUOUS, STATUS_ESTIMATED, STATUS_MISSING, STATUS_OBSERVED

__all__ = ["AnswerSteps", "StreamAnswer"]

_log = logging.getLogger("labeler.streaming")


@dataclass(frozen=True, eq=False)
class StreamAnswer:
    """One frame's answer: ``labels (K,)``, ``positions (M, 3)`` mm, ``status (M,)``, ``confidence (M,)``."""

    labels: np.ndarray
    positions: np.ndarray
    status: np.ndarray
    confidence: np.ndarray



class AnswerSteps:
    """The lag and answer steps of :class:`labeler.streaming.LabelStream` (a mixin over its state)."""

    def _labels_now(self, ids):
        """The current label and its vote of each trajectory id (-1, 0 when unknown)."""
        now = np.full(len(ids), -1, dtype=np.int64)
        vote = np.zeros(len(ids))
        for tid, tlab, tvote in ((self._tr_id, self._tr_label, None), (self._ended_id, self._ended_label,
                                                                      self._ended_vote)):
            if not len(tid):
                continue
            order = np.argsort(tid, kind="stable")
            at = np.minimum(np.searchsorted(tid, ids, sorter=order), len(tid) - 1)
            hit = (ids >= 0) & (tid[order[at]] == ids)
            rows = order[at[hit]]
            now[hit] = tlab[rows]
            vote[hit] = (self._tr_score[rows, np.maximum(tlab[rows], 0)] if tvote is None else tvote[rows])
        return now, vote

    def _emit_safe(self, e: dict) -> StreamAnswer:
        try:
            return self._emit(e)
        except Exception:  # never raise because of a frame's content
            _log.exception("online labeling failed to answer a frame of %d points; returning it unlabeled", e["k"])
            return self._assemble(self._unlabeled_entry(e["points"]), np.full(e["k"], -1, np.int64), refit=False)

    def _emit(self, e: dict) -> StreamAnswer:
        labels = e["labels"].copy()
        if self.lag and len(labels):
            ids = e["ids"]
            known = ids >= 0
            now, vote = self._labels_now(ids)
            # a trajectory named or renamed since: its new label where frame t gave none, or where frame t's
            # own search said so too (a label frame t gave on its evidence is not overwritten by hindsight)
            changed = known & (now != e["track_label"]) & (now != labels) & ((labels < 0) | (e["search"] == now)) \
                & (vote >= self.backfill_vote)
            if changed.any():
                labels[changed] = now[changed]
                ok = np.flatnonzero(labels >= 0)
                lab = labels[ok]
                if len(np.unique(lab)) < len(lab):  # one point per marker: the best supported
                    order = np.lexsort((-vote[ok], lab))
                    dup = np.r_[False, lab[order][1:] == lab[order][:-1]]
                    labels[ok[order[dup]]] = -1
        return self._assemble(e, labels, refit=not np.array_equal(labels, e["labels"]))

    def _assemble(self, e, labels, refit: bool) -> StreamAnswer:
        m = self._m
        pts = e["points"]
        positions = np.full((m, 3), np.nan)
        status = np.full(m, STATUS_MISSING, dtype=np.int8)
        confidence = np.zeros(m)
        ok = np.flatnonzero(labels >= 0)
        positions[labels[ok]] = pts[ok]
        status[labels[ok]] = STATUS_OBSERVED
        confidence[labels[ok]] = np.maximum(e["conf"][labels[ok]], 0.05)
        seen = status == STATUS_OBSERVED
        # hidden markers of the rigid groups: refit where 3 or more are labeled, else the frame's pose
        est = e["est"].copy()
        est_conf = e["est_conf"].copy()
        assign = np.where(self._table >= 0, seen[np.maximum(self._table, 0)], False)
        n_lab = assign.sum(axis=1)
        refit = self._rigid[(n_lab[self._rigid] >= 3) & (n_lab[self._rigid] < self._n_g[self._rigid])] if refit \
            else self._rigid[:0]
        if len(refit):
            w = assign[refit].astype(np.float64)
            obs = np.where(assign[refit][..., None], positions[np.maximum(self._table[refit], 0)], 0.0)
            r, t = rigid_poses(self._model[refit], obs, w)
            fit = np.matmul(self._model[refit], r.transpose(0, 2, 1)) + t[:, None]
            for gi, f, n in zip(refit, fit, n_lab[refit]):
                mem = self._members[gi]
                est[mem] = f[: len(mem)]
                est_conf[mem] = 0.5 * n / len(mem)
        hide = ~seen & np.all(np.isfinite(est), axis=1)
        positions[hide] = est[hide]
        status[hide] = STATUS_ESTIMATED
        confidence[hide] = est_conf[hide]
        amb = ~seen & ~hide & (e["status"] == STATUS_AMBIGUOUS)
        status[amb] = STATUS_AMBIGUOUS
        return StreamAnswer(labels, positions, status, confidence)


