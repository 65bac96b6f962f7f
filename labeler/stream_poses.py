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

from labeler.rigid import pose_fit, posed_coordinate

__all__ = ["PoseSteps"]

_BIG = 1e12


class PoseSteps:
    """The group-pose steps of :class:`labeler.streaming.LabelStream` (a mixin over its state)."""

    def _check_pairs(self, x, row, out, before):
        """A label new to its trajectory must keep the learned distances to the group's labeled points: a new
        label in most broken pairs (then the less supported) loses its label in this frame."""
        ok = np.flatnonzero(out >= 0)
        if len(ok) < 2 or not (out[ok] != before[ok]).any():
            return
        _pairs_kernel(x, row, out, before, self._marker_group, self._dmin, self._dmax, self._tol,
                      float(self.pair_scale), self._tr_score)

    def _check_new_labels(self, x, row, out, before):
        """A label new to its trajectory must sit where its group's pose (from the labels it had) puts it."""
        refused = np.zeros(len(out), dtype=bool)
        if not ((out >= 0) & (out != before)).any():
            return refused
        _new_labels_kernel(x, row, out, before, refused, self._marker_group, self._table, self._n_g, self._model,
                           self._slot_of, self._mean, self._tol, self._pose_age, self._pose_r, self._pose_t,
                           self._pose_seen, self._centroid_m, self._pose_v, self._pose_w, self._jt_start,
                           self._jt_nb_csr, self._jt_here_csr, self._jt_there_csr, self._tr_score, self._tr_label,
                           float(self.collinear_mm), int(self.check_anchored), float(self.new_label_gate_mm),
                           2.0 * self.pose_check_mm)
        return refused

    def _poses(self, x, row, out, est, est_conf, contra):
        """Fit each rigid group to its labeled points (outliers dropped), pose the groups showing 1-2 markers
        from them and their joints, name the free points a pose puts at a hidden marker, estimate the hidden
        markers and remember the poses (compiled kernels; the naming itself, rare, in Python)."""
        point_of, posed, strong_mask, cur_r, cur_t, where_all, gate, near, free = _poses_kernel(
            x, row, out, contra, self._tr_label, bool(self.rename_labeled), self._m, self._table, self._rigid,
            self._rigid_order, self._n_g, self._model, self._centroid_m,
            self._jt_start, self._jt_nb_csr, self._jt_here_csr, self._jt_there_csr, self._tr_score, self._tr_resid,
            self._tr_resid_mk, self._pose_age, self._pose_seen, self._pose_r, self._pose_t, self._pose_v,
            self._pose_w, int(self.pose_max_age), float(self.pose_check_mm), float(self.drift_step_mm),
            float(self.pose_gate_mm), float(self.young_age), bool(self.anchor_fits))
        if posed.any():
            for gi in np.flatnonzero(near):
                mem = self._members[gi]
                hidden = point_of[mem] < 0
                cand = np.flatnonzero(free)
                if not len(cand):
                    break
                where = where_all[gi, : len(mem)]
                d = cdist(where[hidden], x[cand])
                if d.min() <= gate[gi]:
                    self._name_by_pose(gi, mem, where, hidden, x, row, out, point_of, free, cand, d, gate[gi])
            _estimate_kernel(self._table, self._n_g, point_of, posed, strong_mask, where_all, est, est_conf)
        _remember_kernel(strong_mask, posed, self._pose_age, self._pose_seen, self._pose_fresh, self._pose_r,
                         self._pose_t, self._pose_v, self._pose_w, self._centroid_m, cur_r, cur_t,
                         float(self.velocity_smoothing))
        return out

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
    return float(_width_kernel(np.ascontiguousarray(points, dtype=np.float64)))


@njit(cache=True, nogil=True)
def _anchored_kernel(model, point_of, x, nb, here, there, posed, cur_r, cur_t, r0, t0, max_mm):
    """The pose of a group with fewer than 3 labeled points (``point_of`` (S,), -1: hidden): the labeled
    points and the joint centres of the posed neighbours (weight 1) and the predicted pose's markers (weight 0.05) fitted rigidly; ``ok`` False when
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
    r, t = pose_fit(mm, xx, w)
    return r, t, True


@njit(cache=True, nogil=True)
def _poses_kernel(x, row, out, contra, tr_label, rename_labeled, m, table, rigid, order, n_g, model, centroid,
                  jt_start, jt_nb, jt_here, jt_there, tr_score, tr_resid, tr_resid_mk, pose_age, pose_seen, pose_r, pose_t, pose_v, pose_w, max_age,
                  check_mm, drift_mm, gate_mm, young_age, anchor_fits):
    """The compiled part of :meth:`PoseSteps._poses` up to the naming: the poses age (forgotten after
    ``max_age`` frames); each rigid group is fitted (:func:`_fit_groups_kernel`), those showing fewer markers
    posed from their prediction and joints (:func:`_anchored_groups_kernel`), and where each posed group puts
    its markers tested against the free points (:func:`_pose_near_kernel`): unlabeled after the drops, not
    contradicted (``contra``), and without a trajectory label unless ``rename_labeled``.

    Returns
    -------
    point_of : (M,) int64
        The point of each marker (-1: hidden), as labeled after the outlier drops.
    posed, strong : (G,) bool
        Groups posed this frame; fitted to 3 or more markers.
    cur_r, cur_t : (G, 3, 3), (G, 3)
        This frame's poses (the previous ones where not posed).
    where_all, gate, near : (G, S, 3) mm, (G,) mm, (G,) bool
        As :func:`_pose_near_kernel`.
    free : (Kx,) bool
        The points a pose may name.
    """
    g_n = n_g.shape[0]
    for gi in range(g_n):
        if pose_age[gi] >= 0:
            pose_age[gi] += 1
        pose_seen[gi] += 1
        if pose_age[gi] > max_age:
            pose_age[gi] = -1
    point_of = np.full(m, -1, dtype=np.int64)
    for p in range(out.shape[0]):
        if out[p] >= 0:
            point_of[out[p]] = p
    posed = np.zeros(g_n, dtype=np.bool_)
    cur_r = pose_r.copy()
    cur_t = pose_t.copy()
    # rigid groups with 3 or more labeled points: fit, drop the outliers, refit
    # (a trajectory that carried its label in the last fit may drift from it, ``drift_step_mm`` a frame)
    _fit_groups_kernel(table, rigid, point_of, model, x, row, out, tr_score, tr_resid, tr_resid_mk, check_mm,
                       drift_mm, cur_r, cur_t, posed)
    strong = posed.copy()
    # groups showing fewer: posed from them, their prediction and their posed neighbours' joints
    need = False
    for gi in order:
        if (anchor_fits or not posed[gi]) and pose_age[gi] >= 0:
            need = True
    if need:
        r0, t0 = _predict_kernel(pose_r, pose_t, centroid, pose_v, pose_w, pose_seen.astype(np.float64))
        _anchored_groups_kernel(order, table, n_g, model, point_of, x, jt_start, jt_nb, jt_here, jt_there,
                                pose_age, posed, cur_r, cur_t, r0, t0, 2.0 * check_mm, anchor_fits)
    # a pose carried on by joints and its prediction alone does not name (it turns freely about them)
    # (unless it is young and the point sits close to where it puts the marker)
    free = np.empty(out.shape[0], dtype=np.bool_)
    for p in range(out.shape[0]):
        free[p] = out[p] < 0 and not contra[p] and (rename_labeled or tr_label[row[p]] < 0)
    where_all = np.empty_like(model)
    gate = np.full(g_n, -1.0)
    near = _pose_near_kernel(table, model, point_of, x, free, posed, strong, pose_age, gate_mm, young_age, cur_r,
                             cur_t, where_all, gate)
    return point_of, posed, strong, cur_r, cur_t, where_all, gate, near, free


@njit(cache=True, nogil=True)
def _fit_groups_kernel(table, rigid, point_of, model, x, row, out, tr_score, tr_resid, tr_resid_mk, check_mm,
                       drift_mm, cur_r, cur_t, posed):
    """:meth:`PoseSteps._poses`' fits, compiled: each rigid group with 3 or more labeled points (``point_of``
    (M,), the point of each marker or -1) fitted (:func:`labeler.rigid.pose_fit`), its worst point beyond
    ``check_mm`` (or its drift allowance) dropped and the group refitted, once; a point within its drift
    allowance does not move the pose. Updates ``out``, ``point_of``, the trajectories' votes of a dropped
    point and their residuals, ``cur_r``/``cur_t`` and ``posed`` (G,) in place."""
    s_n = table.shape[1]
    assign = np.empty(s_n, dtype=np.int64)
    obs = np.empty((s_n, 3))
    w = np.empty(s_n)
    w2 = np.empty(s_n)
    res = np.empty(s_n)
    over = np.empty(s_n)
    tj = np.empty(s_n, dtype=np.int64)
    for gi in rigid:
        for rnd in range(2):
            n_lab = 0
            for s in range(s_n):
                mk = table[gi, s]
                a = point_of[mk] if mk >= 0 else -1
                assign[s] = a
                if a >= 0:
                    n_lab += 1
            if n_lab < 3:
                break
            for s in range(s_n):
                p = max(assign[s], 0)
                obs[s] = x[p]
                w[s] = 1.0 if assign[s] >= 0 else 0.0
                tj[s] = row[p]
            r, t = pose_fit(model[gi], obs, w)
            any_drift = False
            n_keep = 0
            for s in range(s_n):
                if assign[s] < 0:
                    res[s] = 0.0
                    over[s] = -np.inf
                    w2[s] = 0.0
                    continue
                e = 0.0
                for c in range(3):
                    f = posed_coordinate(model[gi, s], r, t, c)
                    e += (f - obs[s, c]) ** 2
                res[s] = np.sqrt(e)
                allow = check_mm
                if tr_resid_mk[tj[s]] == table[gi, s]:
                    prev = tr_resid[tj[s]]
                    if np.isfinite(prev):
                        allow = max(check_mm, prev + drift_mm)
                over[s] = res[s] - allow
                w2[s] = 1.0
                if res[s] > check_mm and res[s] <= allow:
                    w2[s] = 0.0
                    any_drift = True
                else:
                    n_keep += 1
            if any_drift and n_keep >= 3:  # the drifted points do not move the pose: refit without them
                r, t = pose_fit(model[gi], obs, w2)
            worst = 0
            for s in range(1, s_n):
                if over[s] > over[worst]:
                    worst = s
            cur_r[gi] = r
            cur_t[gi] = t
            posed[gi] = True
            if not over[worst] > 0:
                break
            p = assign[worst]
            mk = table[gi, worst]
            out[p] = -1
            point_of[mk] = -1
            tr_score[row[p], mk] *= 0.5
            tr_resid[row[p]] = np.nan
            posed[gi] = False  # refitted next round
        if posed[gi]:  # each fitted trajectory's distance to its pose, for the drift allowance
            for s in range(s_n):
                if assign[s] >= 0:
                    tr_resid[tj[s]] = res[s]
                    tr_resid_mk[tj[s]] = table[gi, s]


@njit(cache=True, nogil=True)
def _anchored_groups_kernel(order, table, n_g, model, point_of, x, jt_start, jt_nb, jt_here, jt_there, pose_age,
                            posed, cur_r, cur_t, r0, t0, max_mm, anchor_fits):
    """Each rigid group not posed yet (in ``order``, parents first) posed by :func:`_anchored_kernel` from its
    labeled points, its predicted pose (``r0``, ``t0``) and the joints of its posed neighbours (CSR tables
    ``jt_start`` (G + 1,), ``jt_nb``, ``jt_here``, ``jt_there``); updates ``posed``, ``cur_r``, ``cur_t``.
    With ``anchor_fits`` a group already fitted to 3 or more points is posed so again (its joints fix
    the turn a near-collinear fit leaves free); where that fails its fit stays."""
    for gi in order:
        if (posed[gi] and not anchor_fits) or pose_age[gi] < 0:
            continue
        n = n_g[gi]
        a, b = jt_start[gi], jt_start[gi + 1]
        r, t, ok = _anchored_kernel(model[gi, :n], point_of[table[gi, :n]], x, jt_nb[a:b], jt_here[a:b],
                                    jt_there[a:b], posed, cur_r, cur_t, r0[gi], t0[gi], max_mm)
        if ok:
            cur_r[gi] = r
            cur_t[gi] = t
            posed[gi] = True


@njit(cache=True, nogil=True)
def _pose_near_kernel(table, model, point_of, x, free, posed, strong, pose_age, gate_mm, young_age, cur_r, cur_t,
                      where_all, gate):
    """Where each posed group puts its markers (``where_all`` (G, S, 3), filled) and the gate it names within
    (``gate`` (G,), -1: none): ``gate_mm`` for a group fitted or showing a marker, half of it for one posed
    by joints and prediction alone while young. Returns (G,) bool: a hidden marker of the group lies within
    its gate of a free point."""
    g_n, s_n = table.shape
    near = np.zeros(g_n, dtype=np.bool_)
    for gi in range(g_n):
        if not posed[gi]:
            continue
        any_hidden = False
        any_seen = False
        for s in range(s_n):
            for c in range(3):
                where_all[gi, s, c] = posed_coordinate(model[gi, s], cur_r[gi], cur_t[gi], c)
            mk = table[gi, s]
            if mk >= 0:
                if point_of[mk] < 0:
                    any_hidden = True
                else:
                    any_seen = True
        if strong[gi] or any_seen:
            gate[gi] = gate_mm
        elif pose_age[gi] <= young_age:
            gate[gi] = 0.5 * gate_mm
        if not any_hidden or gate[gi] < 0:
            continue
        for s in range(s_n):
            mk = table[gi, s]
            if mk < 0 or point_of[mk] >= 0:
                continue
            for p in range(x.shape[0]):
                if not free[p]:
                    continue
                e = 0.0
                for c in range(3):
                    e += (where_all[gi, s, c] - x[p, c]) ** 2
                if np.sqrt(e) <= gate[gi]:
                    near[gi] = True
                    break
            if near[gi]:
                break
    return near


@njit(cache=True, nogil=True)
def _estimate_kernel(table, n_g, point_of, posed, strong, where_all, est, est_conf):
    """Each hidden marker of a posed group where its pose puts it (``est`` (M, 3)), with the confidence
    (``est_conf`` (M,)) of the group's share of markers seen (times 0.5 when fitted, 0.25 when posed by
    joints)."""
    g_n, s_n = table.shape
    for gi in range(g_n):
        if not posed[gi]:
            continue
        n_seen = 0
        for s in range(s_n):
            mk = table[gi, s]
            if mk >= 0 and point_of[mk] >= 0:
                n_seen += 1
        conf = n_seen / n_g[gi] * (0.5 if strong[gi] else 0.25)
        for s in range(s_n):
            mk = table[gi, s]
            if mk >= 0 and point_of[mk] < 0:
                est[mk] = where_all[gi, s]
                est_conf[mk] = conf


@njit(cache=True, nogil=True)
def _rotation_vector(r):
    """The rotation vector (3,) rad of one rotation (3, 3), as :func:`labeler.stream_tracker.rotation_vectors`."""
    cos = min(max((r[0, 0] + r[1, 1] + r[2, 2] - 1.0) / 2.0, -1.0), 1.0)
    angle = np.arccos(cos)
    out = np.empty(3)
    out[0], out[1], out[2] = r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]
    s = np.sin(angle)
    small = s < 1e-6
    scale = 0.5 if small else angle / (2.0 * s)
    for c in range(3):
        out[c] *= scale
    if small and cos < 0:  # near pi the skew part vanishes: the axis from the symmetric part
        k = 0
        for c in range(1, 3):
            if (r[c, c] + 1.0) / 2.0 > (r[k, k] + 1.0) / 2.0:
                k = c
        norm = np.sqrt(max((r[k, k] + 1.0) / 2.0, 1e-12))
        for c in range(3):
            out[c] = (r[c, k] + (1.0 if c == k else 0.0)) / 2.0 / norm * np.pi
    return out


@njit(cache=True, nogil=True)
def _remember_kernel(strong, posed, pose_age, pose_seen, pose_fresh, pose_r, pose_t, pose_v, pose_w, centroid,
                     cur_r, cur_t, smoothing):
    """Remember this frame's poses: a group fitted again measures its velocities (centroid mm and rotation
    vector rad per frame, since its last pose ``pose_seen`` frames ago), one fitted for the first time starts
    at rest; every posed group's pose is kept."""
    for gi in range(strong.shape[0]):
        if strong[gi]:
            if pose_age[gi] >= 0:
                n = max(float(pose_seen[gi]), 1.0)
                a = smoothing if pose_fresh[gi] else 0.0
                rel = cur_r[gi] @ pose_r[gi].T
                dw = _rotation_vector(rel)
                for c in range(3):
                    new_c = 0.0
                    old_c = 0.0
                    for k in range(3):
                        new_c += cur_r[gi, c, k] * centroid[gi, k]
                        old_c += pose_r[gi, c, k] * centroid[gi, k]
                    dc = (new_c + cur_t[gi, c]) - (old_c + pose_t[gi, c])
                    pose_v[gi, c] = a * pose_v[gi, c] + (1 - a) * dc / n
                    pose_w[gi, c] = a * pose_w[gi, c] + (1 - a) * dw[c] / n
                pose_fresh[gi] = True
            else:
                pose_v[gi] = 0.0
                pose_w[gi] = 0.0
                pose_fresh[gi] = False
            pose_age[gi] = 0
        if posed[gi]:
            pose_r[gi] = cur_r[gi]
            pose_t[gi] = cur_t[gi]
            pose_seen[gi] = 0


@njit(cache=True, nogil=True)
def _pairs_kernel(x, row, out, before, marker_group, dmin, dmax, tol, scale, tr_score):
    """:meth:`PoseSteps._check_pairs` compiled: while a pair of labeled points of one group, one of them
    labeled anew, breaks its learned distance range, the new label in most broken pairs (then the one with
    the smaller vote) loses its label (``out`` in place)."""
    n_ok = 0
    for p in range(out.shape[0]):
        if out[p] >= 0:
            n_ok += 1
    ok = np.empty(n_ok, dtype=np.int64)
    e = 0
    for p in range(out.shape[0]):
        if out[p] >= 0:
            ok[e] = p
            e += 1
    lab = out[ok]
    new = np.empty(n_ok, dtype=np.bool_)
    for i in range(n_ok):
        new[i] = lab[i] != before[ok[i]]
    bad = np.zeros((n_ok, n_ok), dtype=np.bool_)
    any_bad = False
    for i in range(n_ok):
        for j in range(n_ok):
            if marker_group[lab[i]] != marker_group[lab[j]] or not (new[i] or new[j]):
                continue
            a, b = lab[i], lab[j]
            d = np.sqrt((x[ok[i], 0] - x[ok[j], 0]) ** 2 + (x[ok[i], 1] - x[ok[j], 1]) ** 2
                        + (x[ok[i], 2] - x[ok[j], 2]) ** 2)
            t = scale * tol[a, b]
            if d < dmin[a, b] - t or d > dmax[a, b] + t:
                bad[i, j] = True
                any_bad = True
    if not any_bad:
        return
    vote = np.empty(n_ok)
    for i in range(n_ok):
        vote[i] = tr_score[row[ok[i]], lab[i]]
    n_bad = np.empty(n_ok, dtype=np.int64)
    for _ in range(n_ok + 1):  # (each round clears a row: a symmetric table empties within n_ok rounds)
        if not any_bad:
            break
        top = -2
        for i in range(n_ok):
            n_bad[i] = -1
            if new[i]:
                n_bad[i] = 0
                for j in range(n_ok):
                    if bad[i, j]:
                        n_bad[i] += 1
            top = max(top, n_bad[i])
        worst = -1
        for i in range(n_ok):
            if n_bad[i] == top and (worst < 0 or vote[i] < vote[worst]):
                worst = i
        out[ok[worst]] = -1
        any_bad = False
        for j in range(n_ok):
            bad[worst, j] = False
            bad[j, worst] = False
        for i in range(n_ok):
            for j in range(n_ok):
                if bad[i, j]:
                    any_bad = True


@njit(cache=True, nogil=True)
def _width_kernel(points):
    """:func:`_width` compiled: the second singular value (mm) of the centred (N, 3) points."""
    n = points.shape[0]
    if n < 3:
        return 0.0
    c = np.empty((n, 3))
    for k in range(3):
        m = 0.0
        for i in range(n):
            m += points[i, k]
        m /= n
        for i in range(n):
            c[i, k] = points[i, k] - m
    return np.linalg.svd(c, full_matrices=False)[1][1]


@njit(cache=True, nogil=True)
def _new_labels_kernel(x, row, out, before, refused, marker_group, table, n_g, model, slot_of, mean, tol, pose_age,
                       pose_r, pose_t, pose_seen, centroid, pose_v, pose_w, jt_start, jt_nb, jt_here, jt_there,
                       tr_score, tr_label, collinear_mm, check_anchored, gate_mm, max_mm):
    """:meth:`PoseSteps._check_new_labels` compiled: each label new to its trajectory (``out`` differs from
    ``before``) checked against the pose of its group's markers that kept their labels (a Kabsch fit to 3 or
    more spread ones, their learned distances when those lie nearly on a line, else the group's pose from
    1-2 of them, its prediction and no joint); one off loses its label and its vote for it."""
    m = marker_group.shape[0]
    kx = out.shape[0]
    point_of = np.full(m, -1, dtype=np.int64)
    for p in range(kx):
        if out[p] >= 0 and out[p] == before[p]:
            point_of[out[p]] = p
    g_n = table.shape[0]
    has_new = np.zeros(g_n, dtype=np.bool_)
    for p in range(kx):
        if out[p] >= 0 and out[p] != before[p]:
            has_new[marker_group[out[p]]] = True
    no_joints = np.zeros(g_n, dtype=np.bool_)
    for gi in range(g_n):
        if not has_new[gi] or n_g[gi] < 3:
            continue
        s_n = n_g[gi]
        mem = table[gi, :s_n]
        n_have = 0
        for z in range(s_n):
            if point_of[mem[z]] >= 0:
                n_have += 1
        mh = np.empty((n_have, 3))
        xh = np.empty((n_have, 3))
        lab_m = np.empty(n_have, dtype=np.int64)
        e = 0
        for z in range(s_n):
            if point_of[mem[z]] >= 0:
                mh[e] = model[gi, z]
                xh[e] = x[point_of[mem[z]]]
                lab_m[e] = mem[z]
                e += 1
        # markers nearly on a line do not fix the turn about it: their fit cannot place the others
        spread = _width_kernel(mh) >= collinear_mm if n_have >= 3 else False
        use_pose = True
        r = np.eye(3)
        t = np.zeros(3)
        if spread:
            r, t = pose_fit(mh, xh, np.ones(n_have))
        elif n_have >= 3:  # (nor the pose they held: the learned distances to them only)
            use_pose = False
        elif check_anchored and 0 <= pose_age[gi] <= check_anchored:
            n_now = np.array([float(pose_seen[gi])])
            r0, t0 = _predict_kernel(pose_r[gi:gi + 1], pose_t[gi:gi + 1], centroid[gi:gi + 1], pose_v[gi:gi + 1],
                                     pose_w[gi:gi + 1], n_now)
            a, b = jt_start[gi], jt_start[gi + 1]
            r, t, ok = _anchored_kernel(model[gi, :s_n], point_of[mem], x, jt_nb[a:b], jt_here[a:b], jt_there[a:b],
                                        no_joints, pose_r, pose_t, r0[0], t0[0], max_mm)
            if not ok:
                continue
        else:
            continue
        for p in range(kx):
            mk = out[p]
            if mk < 0 or mk == before[p] or marker_group[mk] != gi:
                continue
            off = False
            if not use_pose:
                for e in range(n_have):
                    q = point_of[lab_m[e]]
                    dist = np.sqrt((x[q, 0] - x[p, 0]) ** 2 + (x[q, 1] - x[p, 1]) ** 2 + (x[q, 2] - x[p, 2]) ** 2)
                    if abs(dist - mean[mk, lab_m[e]]) > tol[mk, lab_m[e]]:
                        off = True
            else:
                s = slot_of[mk]
                e2 = 0.0
                for c in range(3):
                    f = posed_coordinate(model[gi, s], r, t, c)
                    e2 += (x[p, c] - f) ** 2
                off = np.sqrt(e2) > gate_mm
            if off:
                out[p] = -1
                refused[p] = True
                tr_score[row[p], mk] = 0.0
                tr_label[row[p]] = before[p]


@njit(cache=True, nogil=True)
def _predict_kernel(r0, t0, cm, v, w, n):
    """Poses (r0, t0) moved on n frames: centroid ``cm`` by ``v`` per frame, rotation by ``w`` per frame
    (Rodrigues' formula, written out: no allocation per group)."""
    g = r0.shape[0]
    r = np.empty((g, 3, 3))
    t = np.empty((g, 3))
    rot = np.empty((3, 3))
    kx = np.empty((3, 3))
    for i in range(g):
        a0, a1, a2 = w[i, 0] * n[i], w[i, 1] * n[i], w[i, 2] * n[i]
        angle = np.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
        for p in range(3):
            for q in range(3):
                rot[p, q] = 1.0 if p == q else 0.0
        if angle > 1e-12:
            k0, k1, k2 = a0 / angle, a1 / angle, a2 / angle
            kx[0, 0], kx[0, 1], kx[0, 2] = 0.0, -k2, k1
            kx[1, 0], kx[1, 1], kx[1, 2] = k2, 0.0, -k0
            kx[2, 0], kx[2, 1], kx[2, 2] = -k1, k0, 0.0
            s, c = np.sin(angle), 1.0 - np.cos(angle)
            for p in range(3):
                for q in range(3):
                    rot[p, q] = (rot[p, q] + s * kx[p, q]) + c * (kx[p, 0] * kx[0, q] + kx[p, 1] * kx[1, q]
                                                                  + kx[p, 2] * kx[2, q])
        for p in range(3):
            for q in range(3):
                r[i, p, q] = rot[p, 0] * r0[i, 0, q] + rot[p, 1] * r0[i, 1, q] + rot[p, 2] * r0[i, 2, q]
        for p in range(3):
            c_p = r0[i, p, 0] * cm[i, 0] + r0[i, p, 1] * cm[i, 1] + r0[i, p, 2] * cm[i, 2] + t0[i, p] + v[i, p] * n[i]
            t[i, p] = c_p - (r[i, p, 0] * cm[i, 0] + r[i, p, 1] * cm[i, 1] + r[i, p, 2] * cm[i, 2])
    return r, t
