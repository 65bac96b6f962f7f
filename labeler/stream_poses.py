"""Group poses of the causal labeler (:mod:`labeler.streaming`): the checks and namings a rigid pose makes.

:class:`PoseSteps` holds the steps of :class:`labeler.streaming.LabelStream`
that work on each rigid group's pose (it is a mixin: the state lives in the
stream): a label new to its trajectory must keep the learned distances to
its group's labeled points (:meth:`PoseSteps._check_pairs`) and sit where the
group's pose puts it (:meth:`PoseSteps._check_new_labels`); each group is
fitted to its labeled points, outliers dropped, groups showing 1-2 markers
posed from them, their predicted pose and their learned joints, and a free
point where a posed group puts a hidden marker is named so
(:meth:`PoseSteps._poses`). All distances in mm.
"""
from __future__ import annotations

import numpy as np
from numba import njit
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import cdist

from labeler.rigid import rigid_poses

__all__ = ["PoseSteps"]

_BIG = 1e12


class PoseSteps:
    """The group-pose steps of :class:`labeler.streaming.LabelStream` (a mixin over its state)."""

    def _check_pairs(self, x, row, out, before):
        """A label new to its trajectory must keep the learned distances to the group's labeled points: a new
        label in most broken pairs (then the less supported) loses its label in this frame."""
        ok = np.flatnonzero(out >= 0)
        if len(ok) < 2:
            return
        lab = out[ok]
        new = lab != before[ok]
        if not new.any():
            return
        mg = self._marker_group[lab]
        same = mg[:, None] == mg[None, :]
        if not same.any():
            return
        d = np.linalg.norm(x[ok][:, None] - x[ok][None], axis=2)
        either = new[:, None] | new[None, :]
        tol = self.pair_scale * self._tol[np.ix_(lab, lab)]
        bad = same & ((d < self._dmin[np.ix_(lab, lab)] - tol) | (d > self._dmax[np.ix_(lab, lab)] + tol))
        bad &= either
        if not bad.any():
            return
        vote = self._tr_score[row[ok], lab]
        while bad.any():
            n_bad = np.where(new, bad.sum(axis=1), -1)
            worst = np.flatnonzero(n_bad == n_bad.max())
            i = worst[np.argmin(vote[worst])]
            p = ok[i]
            out[p] = -1
            bad[i, :] = False
            bad[:, i] = False

    def _check_new_labels(self, x, row, out, before):
        """A label new to its trajectory must sit where its group's pose (from the labels it had) puts it."""
        refused = np.zeros(len(out), dtype=bool)
        new = np.flatnonzero((out >= 0) & (out != before))
        if not len(new):
            return refused
        point_of = np.full(self._m, -1, dtype=np.int64)
        old = np.flatnonzero((out >= 0) & (out == before))
        point_of[out[old]] = old
        mg = self.labeler.markerset.marker_group
        new_lab = out[new].copy()
        no_joints = np.zeros(len(self._n_g), dtype=bool)
        for gi in np.unique(mg[new_lab]):
            if self._n_g[gi] < 3:
                continue
            mem = self._members[gi]
            have = point_of[mem] >= 0
            model = self._model[gi, : len(mem)]
            # markers nearly on a line do not fix the turn about it: their fit cannot place the others
            spread = _width(model[have]) >= self.collinear_mm if have.sum() >= 3 else False
            if spread:
                r, t = _kabsch(model[have], x[point_of[mem[have]]], np.ones(int(have.sum())))
            elif have.sum() >= 3:  # (nor the pose they held: the learned distances to them only)
                r = None
            elif self.check_anchored and 0 <= self._pose_age[gi] <= self.check_anchored:
                pose = self._anchored_pose(gi, x, point_of, no_joints, self._pose_r, self._pose_t)
                if pose is None:
                    continue
                r, t = pose
            else:
                continue
            slot = {int(mk): s for s, mk in enumerate(mem)}
            lab_m = mem[have]
            for p, mk in zip(new[mg[new_lab] == gi], new_lab[mg[new_lab] == gi]):
                mk = int(mk)
                if r is None:
                    err = np.abs(np.linalg.norm(x[point_of[lab_m]] - x[p], axis=1) - self._mean[mk, lab_m])
                    off = bool(np.any(err > self._tol[mk, lab_m]))
                else:
                    off = np.linalg.norm(x[p] - (model[slot[mk]] @ r.T + t)) > self.new_label_gate_mm
                if off:
                    out[p] = -1
                    refused[p] = True
                    self._tr_score[row[p], mk] = 0.0
                    self._tr_label[row[p]] = before[p]
        return refused

    def _poses(self, x, row, out, est, est_conf, contra):
        self._pose_age[self._pose_age >= 0] += 1
        self._pose_seen += 1
        stale = self._pose_age > self.pose_max_age
        self._pose_age[stale] = -1
        point_of = np.full(self._m, -1, dtype=np.int64)
        ok = np.flatnonzero(out >= 0)
        point_of[out[ok]] = ok
        posed = np.zeros(len(self._n_g), dtype=bool)
        cur_r = self._pose_r.copy()
        cur_t = self._pose_t.copy()
        # rigid groups with 3 or more labeled points: fit, drop the outliers, refit
        last = None
        for _ in range(2):
            assign = np.where(self._table >= 0, point_of[np.maximum(self._table, 0)], -1)
            n_lab = (assign >= 0).sum(axis=1)
            strong = self._rigid[n_lab[self._rigid] >= 3]
            if not len(strong):
                break
            lab = assign[strong] >= 0
            # a trajectory that carried this label in the last fit may drift from it (``drift_step_mm`` a frame)
            tj = row[np.maximum(assign[strong], 0)]
            mk = self._table[strong]
            prev = np.where(lab & (self._tr_resid_mk[tj] == mk), self._tr_resid[tj], np.nan)
            allow = np.where(np.isfinite(prev), np.maximum(self.pose_check_mm, prev + self.drift_step_mm),
                             self.pose_check_mm)
            w = lab.astype(np.float64)
            obs = x[np.maximum(assign[strong], 0)]
            r, t = rigid_poses(self._model[strong], obs, w)
            fit = np.matmul(self._model[strong], r.transpose(0, 2, 1)) + t[:, None]
            res = np.where(lab, np.linalg.norm(fit - obs, axis=2), 0.0)
            drifted = lab & (res > self.pose_check_mm) & (res <= allow)
            drifted &= ((lab & ~drifted).sum(axis=1) >= 3)[:, None]
            over = np.where(lab, res - allow, -np.inf)  # (the drift is measured by the fit to all points)
            if drifted.any():  # the drifted points do not move the pose: refit without them
                r, t = rigid_poses(self._model[strong], obs, np.where(drifted, 0.0, w))
            worst = np.argmax(over, axis=1)
            bad = over[np.arange(len(strong)), worst] > 0
            last = (strong, tj, mk, lab, res)
            cur_r[strong], cur_t[strong] = r, t
            posed[strong] = True
            if not bad.any():
                break
            for gi, s in zip(strong[bad], worst[bad]):
                p = assign[gi, s]
                out[p] = -1
                point_of[self._table[gi, s]] = -1
                self._tr_score[row[p], self._table[gi, s]] *= 0.5
                self._tr_resid[row[p]] = np.nan
            posed[strong[bad]] = False  # refitted next round
        if last is not None:  # each fitted trajectory's distance to its pose, for the drift allowance
            strong, tj, mk, lab, res = last
            keep = lab & posed[strong][:, None]
            self._tr_resid[tj[keep]] = res[keep]
            self._tr_resid_mk[tj[keep]] = mk[keep]
        strong_mask = posed.copy()
        free = (out < 0) & ~contra
        if not self.rename_labeled:
            free &= self._tr_label[row] < 0  # only trajectories without a label are named by a pose
        for gi in self._rigid_order:  # parent first: a group held by a joint needs its neighbour posed
            if (posed[gi] and not self.anchor_fits) or self._pose_age[gi] < 0:  # (a fit too: joints fix its turn)
                continue
            pose = self._anchored_pose(gi, x, point_of, posed, cur_r, cur_t)
            if pose is not None:
                cur_r[gi], cur_t[gi] = pose
                posed[gi] = True
        gp = np.flatnonzero(posed)
        if len(gp):
            where_all = np.matmul(self._model[gp], cur_r[gp].transpose(0, 2, 1)) + cur_t[gp][:, None]
            slots = self._table[gp]
            hidden_all = (slots >= 0) & (point_of[np.maximum(slots, 0)] < 0)
            cand = np.flatnonzero(free)
            # a pose carried on by joints and its prediction alone does not name (it turns freely about them)
            # (unless it is young and the point sits close to where it puts the marker)
            held = strong_mask[gp] | ((slots >= 0) & ~hidden_all).any(axis=1)
            gate = np.where(held, self.pose_gate_mm,
                            np.where(self._pose_age[gp] <= self.young_age, 0.5 * self.pose_gate_mm, -1.0))
            may = hidden_all.any(axis=1) & (gate >= 0)
            if len(cand) and may.any():
                gr, sr = np.nonzero(hidden_all & may[:, None])
                near = cdist(where_all[gr, sr], x[cand]).min(axis=1) <= gate[gr]
                for a in np.unique(gr[near]):
                    gi = gp[a]
                    mem = self._members[gi]
                    hidden = point_of[mem] < 0
                    cand = np.flatnonzero(free)
                    if not len(cand):
                        break
                    where = where_all[a, : len(mem)]
                    d = cdist(where[hidden], x[cand])
                    if d.min() <= gate[a]:
                        self._name_by_pose(gi, mem, where, hidden, x, row, out, point_of, free, cand, d, gate[a])
                hidden_all = (slots >= 0) & (point_of[np.maximum(slots, 0)] < 0)
            n_seen = ((slots >= 0) & ~hidden_all).sum(axis=1)
            conf_g = n_seen / self._n_g[gp] * np.where(strong_mask[gp], 0.5, 0.25)
            r_, s_ = np.nonzero(hidden_all)
            est[slots[r_, s_]] = where_all[r_, s_]
            est_conf[slots[r_, s_]] = conf_g[r_]
        # remember the poses (velocity from fits to 3 or more markers)
        measured = np.flatnonzero(strong_mask & (self._pose_age >= 0))
        self._pose_velocities(measured, cur_r[measured], cur_t[measured], self._pose_seen[measured])
        started = np.flatnonzero(strong_mask & (self._pose_age < 0))
        self._pose_v[started] = 0.0
        self._pose_w[started] = 0.0
        self._pose_fresh[started] = False
        self._pose_age[strong_mask] = 0
        self._pose_r[posed], self._pose_t[posed] = cur_r[posed], cur_t[posed]
        self._pose_seen[posed] = 0
        return out

    def _anchored_pose(self, gi, x, point_of, posed, cur_r, cur_t):
        """The pose of a group with fewer than 3 labeled points from them, its prediction and its joints."""
        if self._pose_age[gi] < 0:
            return None
        arrays = self._anchor_arrays.get(gi)
        if arrays is None:
            jt = self._joints[gi]
            arrays = self._anchor_arrays[gi] = (
                np.array([j[0] for j in jt], dtype=np.int64),
                np.array([j[1] for j in jt], dtype=np.float64).reshape(-1, 3),
                np.array([j[2] for j in jt], dtype=np.float64).reshape(-1, 3))
        nb, here, there = arrays
        mem = self._members[gi]
        r_all, t_all = self._predicted_all(0)
        r, t, ok = _anchored_kernel(self._model[gi, : len(mem)], point_of[mem], x, nb, here, there, posed, cur_r, cur_t,
                                    r_all[gi], t_all[gi], 2.0 * self.pose_check_mm)
        return (r, t) if ok else None

    def _name_by_pose(self, gi, mem, where, hidden, x, row, out, point_of, free, cand, d, gate_mm):
        hm = np.flatnonzero(hidden)
        cost = np.where(d <= gate_mm, d, _BIG)
        r, c = linear_sum_assignment(cost)
        keep = cost[r, c] < _BIG
        if not keep.any():
            return
        dall = cdist(where[hm], x)
        lab_m = mem[~hidden]
        lab_x = x[point_of[lab_m]]
        for a, b in zip(r[keep], c[keep]):
            p = cand[b]
            dd = d[a, b]
            others = np.delete(dall[a], p)
            if len(others) and others.min() < max(self.separation * dd, dd + self.separation_mm):
                continue
            mk = mem[hm[a]]
            if len(lab_m):
                err = np.abs(np.linalg.norm(lab_x - x[p], axis=1) - self._mean[mk, lab_m])
                if np.any(err > self._tol[mk, lab_m]):
                    continue
            out[p] = mk
            point_of[mk] = p
            free[p] = False
            j = row[p]
            self._tr_score[j] *= self.decay
            self._tr_score[j, mk] += self.pose_vote
            lab = self._tr_label[j]
            if self._tr_score[j, mk] >= self.min_vote and (lab < 0 or self._tr_score[j, mk] > self._tr_score[j, lab]):
                self._tr_label[j] = mk


def _width(points: np.ndarray) -> float:
    """The second singular value (mm) of the centred (N, 3) points: near 0 when they lie on a line."""
    if len(points) < 3:
        return 0.0
    return float(np.linalg.svd(points - points.mean(axis=0), compute_uv=False)[1])


def _kabsch(model: np.ndarray, observed: np.ndarray, weight: np.ndarray):
    """One weighted proper rigid fit (as :func:`labeler.rigid.rigid_poses` for a single fit, compiled)."""
    return _kabsch_kernel(np.ascontiguousarray(model, dtype=np.float64),
                          np.ascontiguousarray(observed, dtype=np.float64),
                          np.ascontiguousarray(weight, dtype=np.float64))


@njit(cache=True, nogil=True)
def _kabsch_kernel(model, observed, weight):
    n = model.shape[0]
    total = max(weight.sum(), 1e-12)
    cp = np.zeros(3)
    cq = np.zeros(3)
    for i in range(n):
        cp += weight[i] / total * model[i]
        cq += weight[i] / total * observed[i]
    h = np.zeros((3, 3))
    for i in range(n):
        w = weight[i] / total
        for a in range(3):
            for b in range(3):
                h[a, b] += w * (model[i, a] - cp[a]) * (observed[i, b] - cq[b])
    u, _, vt = np.linalg.svd(h)
    d = np.eye(3)
    if np.linalg.det(u @ vt) < 0:
        d[2, 2] = -1.0
    r = vt.T @ d @ u.T
    return r, cq - r @ cp


@njit(cache=True, nogil=True)
def _anchored_kernel(model, point_of, x, nb, here, there, posed, cur_r, cur_t, r0, t0, max_mm):
    """:meth:`PoseSteps._anchored_pose` compiled: the labeled points and the joint centres of the posed
    neighbours (weight 1) and the predicted pose's markers (weight 0.05) fitted rigidly; ``ok`` False when
    there is no anchor or the prediction puts one farther than ``max_mm`` from where it is."""
    n = model.shape[0]
    n_a = 0
    for i in range(n):
        if point_of[i] >= 0:
            n_a += 1
    for j in range(nb.shape[0]):
        if posed[nb[j]]:
            n_a += 1
    mm = np.empty((n_a + n, 3))
    xx = np.empty((n_a + n, 3))
    w = np.empty(n_a + n)
    k = 0
    for i in range(n):
        if point_of[i] >= 0:
            mm[k] = model[i]
            xx[k] = x[point_of[i]]
            k += 1
    for j in range(nb.shape[0]):
        if posed[nb[j]]:
            mm[k] = here[j]
            xx[k] = cur_r[nb[j]] @ there[j] + cur_t[nb[j]]
            k += 1
    if n_a == 0:
        return r0, t0, False
    for a in range(n_a):  # the prediction must agree with the anchors: otherwise the group jumped (or was lost)
        p = r0 @ mm[a] + t0
        if np.sqrt(((p - xx[a]) ** 2).sum()) > max_mm:
            return r0, t0, False
    for i in range(n):
        mm[n_a + i] = model[i]
        xx[n_a + i] = r0 @ model[i] + t0
    w[:n_a] = 1.0
    w[n_a:] = 0.05
    r, t = _kabsch_kernel(mm, xx, w)
    return r, t, True
