"""Rigid group tracking of the causal labeler (:mod:`labeler.streaming`): each group's pose, moved on, names its points first.

:class:`TrackSteps` holds the steps of :class:`labeler.streaming.LabelStream`
that move each rigid group's pose on to the new frame and match it to the
frame's points before any vote (it is a mixin: the state lives in the
stream). A pose carries a linear velocity (of the group's model centroid,
mm per frame) and an angular one (a rotation vector, rad per frame), both
measured between successive fits: :meth:`TrackSteps._predicted_all` moves it
on by a constant velocity. :meth:`TrackSteps._track` predicts where every
marker of each tracked group sits now and assigns those predictions to the
frame's points one to one (``scipy.optimize.linear_sum_assignment``'s
algorithm, compiled: :func:`labeler.assignment.solve_assignment`, within a
gate, each link clear of every other candidate, as
:func:`labeler.trajectories.clear_matches`); those labels override the
trajectories' voted ones (:meth:`TrackSteps._track_override`), unless the
per-frame search contradicts the group's track with a confident labeling of
its own, in which case the track is dropped and the votes decide. All
distances in mm.

Each step's work on the frame's arrays is a compiled kernel (``*_kernel``,
numba, cached beside the sources and loaded when a stream is built), so a
push spends little time in Python: the per-frame latency target of the
online labeler (issue 12).
"""
from __future__ import annotations

from itertools import combinations

import numpy as np
from numba import njit

from labeler.rigid import pose_fit, posed_coordinate
from labeler.stream_poses import (
    _estimate_kernel,
    _new_labels_kernel,
    _pairs_kernel,
    _poses_kernel,
    _predict_kernel,
    _remember_kernel,
)
from labeler.trajectories import clear_matches_kernel

__all__ = ["TrackSteps", "link_kernel", "predicted_markers", "rotation_matrices", "rotation_vectors"]


def rotation_vectors(r: np.ndarray) -> np.ndarray:
    """Rotation vectors of rotation matrices.

    Parameters
    ----------
    r : (B, 3, 3) float
        Proper rotations.

    Returns
    -------
    (B, 3) float, rad
        Axis times angle (angle in [0, pi]).

    Examples
    --------
    >>> import numpy as np
    >>> c, s = np.cos(0.3), np.sin(0.3)
    >>> rotation_vectors(np.array([[[c, -s, 0], [s, c, 0], [0, 0, 1]]])).round(6).tolist()
    [[0.0, 0.0, 0.3]]
    """
    cos = np.clip((np.trace(r, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos)
    axis = np.stack([r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0], r[:, 1, 0] - r[:, 0, 1]], axis=1)
    s = np.sin(angle)
    small = s < 1e-6
    scale = np.where(small, 0.5, angle / (2.0 * np.where(small, 1.0, s)))
    out = axis * scale[:, None]
    # near pi the skew part vanishes: the axis from the symmetric part
    flip = small & (cos < 0)
    for i in np.flatnonzero(flip):
        m = (r[i] + np.eye(3)) / 2.0
        k = int(np.argmax(np.diag(m)))
        a = m[:, k] / np.sqrt(max(m[k, k], 1e-12))
        out[i] = a * np.pi
    return out


def rotation_matrices(w: np.ndarray) -> np.ndarray:
    """Rotation matrices of rotation vectors (Rodrigues).

    Parameters
    ----------
    w : (B, 3) float, rad

    Returns
    -------
    (B, 3, 3) float
    """
    w = np.asarray(w, dtype=np.float64)
    angle = np.linalg.norm(w, axis=1)
    small = angle < 1e-12
    k = w / np.where(small, 1.0, angle)[:, None]
    kx = np.zeros((len(w), 3, 3))
    kx[:, 0, 1], kx[:, 0, 2] = -k[:, 2], k[:, 1]
    kx[:, 1, 0], kx[:, 1, 2] = k[:, 2], -k[:, 0]
    kx[:, 2, 0], kx[:, 2, 1] = -k[:, 1], k[:, 0]
    s, c = np.sin(angle)[:, None, None], (1.0 - np.cos(angle))[:, None, None]
    return np.eye(3)[None] + s * kx + c * np.matmul(kx, kx)


class TrackSteps:
    """The group-tracking steps of :class:`labeler.streaming.LabelStream` (a mixin over its state)."""

    def _predicted_all(self, offset: int):
        """Every group's pose moved on ``pose_seen + offset`` frames: (G, 3, 3), (G, 3); computed once per
        frame and state of ``pose_seen`` (the poses themselves change only between frames)."""
        key = (self._frame, int(offset), self._pose_seen.tobytes())
        hit = self._pred_cache.get(key)
        if hit is None:
            if len(self._pred_cache) > 4:
                self._pred_cache.clear()
            hit = self._pred_cache[key] = _predict_kernel(self._pose_r, self._pose_t, self._centroid_m, self._pose_v,
                                                          self._pose_w, (self._pose_seen + offset).astype(np.float64))
        return hit

    def _pose_velocities(self, groups: np.ndarray, r_new: np.ndarray, t_new: np.ndarray, n: np.ndarray) -> None:
        """Measure the velocities of ``groups`` from their last poses to (r_new, t_new), ``n`` frames later."""
        if not len(groups):
            return
        n = np.maximum(np.asarray(n, dtype=np.float64), 1.0)[:, None]
        cm = self._centroid_m[groups]
        r0, t0 = self._pose_r[groups], self._pose_t[groups]
        dc = (np.einsum("gij,gj->gi", r_new, cm) + t_new) - (np.einsum("gij,gj->gi", r0, cm) + t0)
        dw = rotation_vectors(np.matmul(r_new, r0.transpose(0, 2, 1)))
        a = np.where(self._pose_fresh[groups], self.velocity_smoothing, 0.0)[:, None]
        self._pose_v[groups] = a * self._pose_v[groups] + (1 - a) * dc / n
        self._pose_w[groups] = a * self._pose_w[groups] + (1 - a) * dw / n
        self._pose_fresh[groups] = True

    def _tracked(self) -> np.ndarray:
        """The rigid groups whose pose was fitted to 3 or more markers in the last ``track_age`` frames."""
        age = self._pose_age[self._rigid]
        return self._rigid[(age >= 0) & (age < self.track_age) & (self._pose_seen[self._rigid] <= self.track_unseen)]

    def _track(self, x: np.ndarray):
        """Each point's marker where a tracked group's moved-on pose puts one (clear links only), else -1.

        Returns
        -------
        labels : (Kx,) int64
        where : (M, 3) float, mm
            The predicted position of each tracked marker (NaN elsewhere).
        """
        labels = np.full(len(x), -1, dtype=np.int64)
        where = np.full((self._m, 3), np.nan)
        g = self._tracked()
        if not len(g):
            return labels, where
        r_all, t_all = self._predicted_all(1)
        _track_kernel(g, self._pose_seen, self._table, self._model, r_all, t_all, x, float(self.track_gate_mm),
                      float(self.track_gate_growth_mm), float(self.track_separation), float(self.track_separation_mm),
                      labels, where)
        return labels, where

    def _track_override(self, x, row, out, tk, where, flab, lab_conf):
        """The tracker's labels for the points the votes left unnamed (markers not named elsewhere).

        A group's track is dropped (and the votes decide) when the per-frame
        search labels at least ``track_contradict`` of its points otherwise,
        confidently, and agrees with the tracker on fewer of them.
        """
        if not (tk >= 0).any():
            return out
        out = out.copy()  # the tracker names only what the votes left unnamed
        _override_kernel(tk.copy(), out, flab, lab_conf, self._marker_group, self._table, where, self._pose_age,
                         float(self.contradict_confidence), int(self.track_contradict))
        return out

    def _check_joints(self, x, out):
        """A labeled point must sit at its marker's learned distance from every joint centre a tracked
        neighbour of its group puts (within ``joint_check_mm``); a point that does not loses its label."""
        g = self._tracked()
        if not len(g) or not len(self._jt_group) or not (out >= 0).any():
            return out
        tracked = np.zeros(len(self._n_g), dtype=bool)
        tracked[g] = True
        r, t = self._predicted_all(1)
        _joints_kernel(x, out, tracked, self._jt_group, self._jt_nb, self._jt_there, self._jt_reach,
                       self._marker_group, r, t, float(self.joint_check_mm), bool(self.joint_majority))
        return out

    def _rescue_tables(self) -> None:
        """Marker triples of each rigid group (the group search's seeds) and the joints as arrays, computed once;
        the compiled kernels are loaded here (not in the first frame's push)."""
        self._pair_lo, self._pair_hi = self._dmin - self._tol, self._dmax + self._tol

        self._slot_of = np.full(self._m, -1, dtype=np.int64)
        for mem in self._members:
            self._slot_of[mem] = np.arange(len(mem))
        # the learned joints as arrays: group, neighbour, centre in the neighbour's frame; (M, J) reach of each
        # marker of the group from the centre (its distance from it in the group's frame)
        jt = [(gi, nb, c_here, c_there) for gi in range(len(self._n_g)) for nb, c_here, c_there in self._joints[gi]]
        self._jt_group = np.array([j[0] for j in jt], dtype=np.int64)
        self._jt_nb = np.array([j[1] for j in jt], dtype=np.int64)
        self._jt_there = np.array([j[3] for j in jt], dtype=np.float64).reshape(-1, 3)
        self._jt_reach = np.full((self._m, len(jt)), np.nan)
        for k, (gi, _, c_here, _) in enumerate(jt):
            mem = self._members[gi]
            self._jt_reach[mem, k] = np.linalg.norm(self._model[gi, : len(mem)] - c_here, axis=1)
        # each group's joints in CSR form (rows jt_start[g]:jt_start[g + 1]), for the compiled anchored poses
        csr = [j for gi in range(len(self._n_g)) for j in self._joints[gi]]
        self._jt_start = np.r_[0, np.cumsum([len(self._joints[gi]) for gi in range(len(self._n_g))])].astype(np.int64)
        self._jt_nb_csr = np.array([j[0] for j in csr], dtype=np.int64)
        self._jt_here_csr = np.array([j[1] for j in csr], dtype=np.float64).reshape(-1, 3)
        self._jt_there_csr = np.array([j[2] for j in csr], dtype=np.float64).reshape(-1, 3)
        self._triple_slots = {int(gi): np.array(list(combinations(range(len(self._members[gi])), 3)),
                                                dtype=np.int64) for gi in self._rigid}
        # the same in CSR form (rows tri_start[g]:tri_start[g + 1]) and the pair ranges contiguous, compiled use
        tri = [self._triple_slots.get(gi, np.zeros((0, 3), dtype=np.int64)) for gi in range(len(self._n_g))]
        self._tri_start = np.r_[0, np.cumsum([len(a) for a in tri])].astype(np.int64)
        self._tri_csr = np.concatenate(tri).astype(np.int64).reshape(-1, 3)
        self._pair_lo = np.ascontiguousarray(self._pair_lo, dtype=np.float64)
        self._pair_hi = np.ascontiguousarray(self._pair_hi, dtype=np.float64)
        _warm_kernels(self)

    def _rescue(self, x, row, out):
        """Find each untracked rigid group among the frame's free points by its learned distances.

        A group neither tracked nor labeled on 3 points is searched for among
        the points without a label (or labeled as its own markers): every
        triangle of points whose sides match a triangle of its markers
        (within the learned ranges and the labeler's tolerance) seeds a rigid
        fit, extended to the group's other markers within ``pose_check_mm``;
        where a tracked neighbour holds a learned joint, the fit must put the
        joint centre within ``rescue_joint_mm`` of the neighbour's. The
        group is named when one assignment of at least ``rescue_min``
        markers beats every other (more markers, or the same ones); its
        labels vote ``rescue_vote``.
        """
        tracked = np.zeros(len(self._n_g), dtype=bool)
        tracked[self._tracked()] = True
        if tracked[self._rigid_order].all():
            return out
        r_all, t_all = self._predicted_all(1)
        _rescue_kernel(self._rigid_order, tracked, out, row, x, self._marker_group, self._table, self._n_g,
                       self._model, self._pair_lo, self._pair_hi, self._tri_start, self._tri_csr, self._jt_start,
                       self._jt_nb_csr, self._jt_here_csr, self._jt_there_csr, r_all, t_all, self._tr_score,
                       float(self.pose_check_mm), float(self.rescue_joint_mm), int(self.rescue_max_seeds),
                       bool(self.rescue_pairs), int(self.rescue_min), float(self.rescue_ratio),
                       float(self.rescue_margin_mm), float(self.decay), float(self.rescue_vote),
                       float(self.rescue_label_vote))
        return out


_WARM = []


def _warm_kernels(st) -> None:
    """Compile (or load from the cache) the kernels once per process, with the stream ``st``'s own tables
    and an empty frame (so that no push pays for it); no state of ``st`` is read or changed."""
    if _WARM:
        return
    g_n, m = len(st._n_g), st._m
    x = np.zeros((0, 3))
    none = np.zeros(0, dtype=np.int64)
    score, resid = np.zeros((0, m)), np.zeros(0)
    eye = np.tile(np.eye(3), (g_n, 1, 1))
    zero3 = np.zeros((g_n, 3))
    age = np.full(g_n, -1, dtype=np.int64)
    seen = np.zeros(g_n, dtype=np.int64)
    flags = np.zeros(g_n, dtype=bool)
    point_of = np.full(m, -1, dtype=np.int64)
    where = np.full((m, 3), np.nan)
    r, t = _predict_kernel(eye, zero3, st._centroid_m, zero3, zero3, np.ones(g_n))
    _poses_kernel(x, none, none.copy(), np.zeros(0, dtype=bool), none, True, m, st._table, st._rigid, st._rigid_order,
                  st._n_g, st._model, st._centroid_m, st._jt_start, st._jt_nb_csr, st._jt_here_csr, st._jt_there_csr,
                  score, resid, none.copy(), age.copy(), seen.copy(), eye.copy(), zero3.copy(), zero3.copy(),
                  zero3.copy(), 1, 1.0, 1.0, 1.0, 1.0, True)
    _estimate_kernel(st._table, st._n_g, point_of, flags, flags, np.empty_like(st._model), where.copy(), np.zeros(m))
    _remember_kernel(flags, flags, age.copy(), seen.copy(), flags.copy(), eye.copy(), zero3.copy(), zero3.copy(),
                     zero3.copy(), st._centroid_m, eye, zero3, 0.0)
    _pairs_kernel(x, none, none.copy(), none, st._marker_group, st._dmin, st._dmax, st._tol, 1.0, score)
    _new_labels_kernel(x, none, none.copy(), none, np.zeros(0, dtype=bool), st._marker_group, st._table, st._n_g,
                       st._model, st._slot_of, st._mean, st._tol, age, eye, zero3, seen, st._centroid_m, zero3, zero3,
                       st._jt_start, st._jt_nb_csr, st._jt_here_csr, st._jt_there_csr, score, none.copy(), 1.0, 1,
                       1.0, 1.0)
    _track_kernel(st._rigid, seen, st._table, st._model, r, t, x, 1.0, 1.0, 1.0, 1.0, none.copy(), where.copy())
    _override_kernel(none.copy(), none.copy(), none, resid, st._marker_group, st._table, where.copy(), age.copy(),
                     1.0, 1)
    _joints_kernel(x, none.copy(), flags, st._jt_group, st._jt_nb, st._jt_there, st._jt_reach, st._marker_group, r, t,
                   1.0, True)
    _rescue_kernel(st._rigid_order, flags, none.copy(), none, x, st._marker_group, st._table, st._n_g, st._model,
                   st._pair_lo, st._pair_hi, st._tri_start, st._tri_csr, st._jt_start, st._jt_nb_csr, st._jt_here_csr,
                   st._jt_there_csr, r, t, score, 1.0, 1.0, 1, True, 1, 1.0, 1.0, 1.0, 1.0, 1.0)
    link_kernel(x, x, np.zeros(0, dtype=bool), none, x, 1.0, 1.0, 1.0, 1.0)
    predicted_markers(st._rigid, age, 1, st._table, st._model, r, t, m)
    _WARM.append(True)


@njit(cache=True, nogil=True)
def _fit_rigid(model, observed):
    """Least-squares fit of a few model points onto observed ones: rotation (3, 3), translation (3,)."""
    return pose_fit(model, observed, np.ones(model.shape[0]))


@njit(cache=True, nogil=True, inline="always")
def _dist(a, i, b, j):
    """Distance between rows ``a[i]`` and ``b[j]`` (3,) mm, summed in order (as ``np.sqrt(np.sum(d ** 2))``)."""
    e = 0.0
    for c in range(3):
        e += (a[i, c] - b[j, c]) ** 2
    return np.sqrt(e)


@njit(cache=True, nogil=True)
def _group_candidates(xc, model, lo, hi, allowed, triples, gate_mm, a_here, a_world, joint_mm, max_found,
                      pair_seeds):
    """The distinct assignments of one group's markers to points that a matching triangle seeds.

    Every ordered triple of points whose sides fall in the learned ranges of
    a triangle of markers (``lo``..``hi``, (S, S) mm) and that ``allowed``
    ((K, S) bool) lets stand for them seeds a rigid fit, extended (slot by
    slot, nearest free allowed point within ``gate_mm``) to the other
    markers; an assignment whose fit puts a joint centre (``a_here`` in the
    group's frame) farther than ``joint_mm`` from where the neighbour puts it
    (``a_world``) is dropped. Returns the assignments (F, S) (point index,
    -1), their sizes (F,), their rms residuals (F,) mm, and F (-1 when more
    than ``max_found`` were found).
    """
    k = xc.shape[0]
    s = model.shape[0]
    cap = max_found + 1
    out_a = np.full((cap, s), -1, dtype=np.int64)
    out_n = np.zeros(cap, dtype=np.int64)
    out_r = np.zeros(cap)
    nf = 0
    d = np.zeros((k, k))
    for i in range(k):
        for j in range(k):
            d[i, j] = _dist(xc, i, xc, j)
    seed_m = np.zeros((3, 3))
    assign = np.empty(s, dtype=np.int64)  # (buffers reused by every seed)
    taken = np.empty(k, dtype=np.bool_)
    seed_x = np.zeros((3, 3))
    for q in range(triples.shape[0]):
        sa, sb, sc = triples[q, 0], triples[q, 1], triples[q, 2]
        for i in range(k):
            if not allowed[i, sa]:
                continue
            for j in range(k):
                if j == i or not allowed[j, sb] or d[i, j] < lo[sa, sb] or d[i, j] > hi[sa, sb]:
                    continue
                for c in range(k):
                    if c == i or c == j or not allowed[c, sc]:
                        continue
                    if d[j, c] < lo[sb, sc] or d[j, c] > hi[sb, sc] or d[i, c] < lo[sa, sc] or d[i, c] > hi[sa, sc]:
                        continue
                    if nf >= cap:
                        return out_a, out_n, out_r, -1
                    seed_m[0], seed_m[1], seed_m[2] = model[sa], model[sb], model[sc]
                    seed_x[0], seed_x[1], seed_x[2] = xc[i], xc[j], xc[c]
                    r, t = _fit_rigid(seed_m, seed_x)
                    at = model @ r.T
                    for z in range(s):
                        at[z] += t
                    bad = False
                    for z, p in ((sa, i), (sb, j), (sc, c)):
                        if _dist(at, z, xc, p) > gate_mm:
                            bad = True
                    if bad:
                        continue
                    assign[:] = -1
                    assign[sa], assign[sb], assign[sc] = i, j, c
                    taken[:] = False
                    taken[i] = taken[j] = taken[c] = True
                    for z in range(s):
                        if assign[z] >= 0:
                            continue
                        best, best_d = -1, np.inf
                        for p in range(k):
                            if taken[p] or not allowed[p, z]:
                                continue
                            e = _dist(at, z, xc, p)
                            if e < best_d:
                                best, best_d = p, e
                        if best >= 0 and best_d <= gate_mm:
                            assign[z] = best
                            taken[best] = True
                    dup = False
                    for f in range(nf):
                        same = True
                        for z in range(s):
                            if out_a[f, z] != assign[z]:
                                same = False
                                break
                        if same:
                            dup = True
                            break
                    if dup:
                        continue
                    n = 0
                    for z in range(s):
                        n += assign[z] >= 0
                    if n > 3:
                        mm = np.zeros((n, 3))
                        xx = np.zeros((n, 3))
                        w = 0
                        for z in range(s):
                            if assign[z] >= 0:
                                mm[w] = model[z]
                                xx[w] = xc[assign[z]]
                                w += 1
                        r, t = _fit_rigid(mm, xx)
                    far = False
                    for a in range(a_here.shape[0]):
                        if np.sqrt(np.sum((r @ a_here[a] + t - a_world[a]) ** 2)) > joint_mm:
                            far = True
                    if far:
                        continue
                    ss = 0.0
                    for z in range(s):
                        if assign[z] >= 0:
                            ss += np.sum((r @ model[z] + t - xc[assign[z]]) ** 2)
                    out_a[nf] = assign
                    out_n[nf] = n
                    out_r[nf] = np.sqrt(ss / n)
                    nf += 1
    if nf > 0 or a_here.shape[0] == 0 or not pair_seeds:
        return out_a, out_n, out_r, nf
    # no triangle: pairs of points with the joint centres the neighbours put as the third point
    na = a_here.shape[0]
    seed_m = np.zeros((2 + na, 3))
    seed_x = np.zeros((2 + na, 3))
    for a in range(na):
        seed_m[2 + a] = a_here[a]
        seed_x[2 + a] = a_world[a]
    for sa in range(s):
        for sb in range(sa + 1, s):
            for i in range(k):
                if not allowed[i, sa]:
                    continue
                for j in range(k):
                    if j == i or not allowed[j, sb] or d[i, j] < lo[sa, sb] or d[i, j] > hi[sa, sb]:
                        continue
                    if nf >= cap:
                        return out_a, out_n, out_r, -1
                    seed_m[0], seed_m[1] = model[sa], model[sb]
                    seed_x[0], seed_x[1] = xc[i], xc[j]
                    r, t = _fit_rigid(seed_m, seed_x)
                    bad = False
                    for z, p in ((sa, i), (sb, j)):
                        if np.sqrt(np.sum((r @ model[z] + t - xc[p]) ** 2)) > gate_mm:
                            bad = True
                    for a in range(na):
                        if np.sqrt(np.sum((r @ a_here[a] + t - a_world[a]) ** 2)) > joint_mm:
                            bad = True
                    if bad:
                        continue
                    assign = np.full(s, -1, dtype=np.int64)
                    assign[sa], assign[sb] = i, j
                    # a third marker where the fit puts one would have made a triangle: none is looked for
                    ss = 0.0
                    for z in range(s):
                        if assign[z] >= 0:
                            ss += np.sum((r @ model[z] + t - xc[assign[z]]) ** 2)
                    out_a[nf] = assign
                    out_n[nf] = 2
                    out_r[nf] = np.sqrt(ss / 2)
                    nf += 1
    return out_a, out_n, out_r, nf


@njit(cache=True, nogil=True)
def _track_kernel(groups, pose_seen, table, model, r_all, t_all, x, gate_mm, growth_mm, separation, separation_mm,
                  labels, where):
    """:meth:`TrackSteps._track` compiled: the markers of ``groups`` where their moved-on poses put them
    (``where`` (M, 3), filled), linked one to one to the points ``x`` (clear links within each group's gate,
    ``gate_mm`` plus ``growth_mm`` per frame unseen, as :func:`labeler.trajectories.clear_matches`); the
    linked points' markers written to ``labels`` (Kx,)."""
    s_n = table.shape[1]
    n_rows = 0
    for gi in groups:
        for s in range(s_n):
            if table[gi, s] >= 0:
                n_rows += 1
    at = np.empty((n_rows, 3))
    marker = np.empty(n_rows, dtype=np.int64)
    gate = np.empty(n_rows)
    e = 0
    for gi in groups:
        g_gate = gate_mm + growth_mm * pose_seen[gi]
        for s in range(s_n):
            mk = table[gi, s]
            if mk < 0:
                continue
            for c in range(3):
                at[e, c] = posed_coordinate(model[gi, s], r_all[gi], t_all[gi], c)
                where[mk, c] = at[e, c]
            marker[e] = mk
            gate[e] = g_gate
            e += 1
    kx = x.shape[0]
    if kx == 0:
        return
    d = np.empty((n_rows, kx))
    for i in range(n_rows):
        for j in range(kx):
            dx = at[i, 0] - x[j, 0]
            dy = at[i, 1] - x[j, 1]
            dz = at[i, 2] - x[j, 2]
            d[i, j] = np.sqrt(dx * dx + dy * dy + dz * dz)
    rr, cc, _ = clear_matches_kernel(d, gate, separation, separation_mm)
    for e in range(len(rr)):
        labels[cc[e]] = marker[rr[e]]


@njit(cache=True, nogil=True)
def _override_kernel(tk, out, flab, lab_conf, marker_group, table, where, pose_age, contradict_conf, contradict):
    """:meth:`TrackSteps._track_override` compiled: a group's track (``tk`` (Kx,), the tracker's marker of
    each point) dropped where the search confidently contradicts it on ``contradict`` or more points and
    agrees on fewer; then the tracker's markers fill the points ``out`` left unnamed (markers not named)."""
    g_n, s_n = table.shape
    kx = tk.shape[0]
    against = np.zeros(g_n, dtype=np.int64)
    agree = np.zeros(g_n, dtype=np.int64)
    hit = np.zeros(g_n, dtype=np.bool_)
    for p in range(kx):
        if tk[p] < 0:
            continue
        gi = marker_group[tk[p]]
        hit[gi] = True
        if flab[p] >= 0 and lab_conf[p] >= contradict_conf:
            if flab[p] != tk[p]:
                against[gi] += 1
            else:
                agree[gi] += 1
    for gi in range(g_n):
        if hit[gi] and against[gi] >= contradict and against[gi] > agree[gi]:
            for p in range(kx):
                if tk[p] >= 0 and marker_group[tk[p]] == gi:
                    tk[p] = -1
            pose_age[gi] = -1
            for s in range(s_n):
                if table[gi, s] >= 0:
                    where[table[gi, s]] = np.nan
    used = np.zeros(marker_group.shape[0], dtype=np.bool_)
    for p in range(kx):
        if out[p] >= 0:
            used[out[p]] = True
    for p in range(kx):
        if out[p] < 0 and tk[p] >= 0 and not used[tk[p]]:
            out[p] = tk[p]


@njit(cache=True, nogil=True)
def _joints_kernel(x, out, tracked, jt_group, jt_nb, jt_there, jt_reach, marker_group, r, t, check_mm, majority):
    """:meth:`TrackSteps._check_joints` compiled: a labeled point farther than ``check_mm`` from its learned
    distance to the joint centres its group's tracked neighbours put (all of them, or most with
    ``majority``) loses its label (``out`` in place)."""
    n_j = jt_group.shape[0]
    centre = np.empty((n_j, 3))
    for j in range(n_j):
        if not tracked[jt_nb[j]]:
            continue
        nb = jt_nb[j]
        for c in range(3):
            centre[j, c] = r[nb, c, 0] * jt_there[j, 0] + r[nb, c, 1] * jt_there[j, 1] + r[nb, c, 2] * jt_there[j, 2] \
                + t[nb, c]
    drop = np.zeros(out.shape[0], dtype=np.bool_)
    for p in range(out.shape[0]):
        mk = out[p]
        if mk < 0:
            continue
        g = marker_group[mk]
        n_mine = 0
        off = 0
        for j in range(n_j):
            if not tracked[jt_nb[j]] or jt_group[j] != g:
                continue
            n_mine += 1
            dist = np.sqrt((x[p, 0] - centre[j, 0]) ** 2 + (x[p, 1] - centre[j, 1]) ** 2
                           + (x[p, 2] - centre[j, 2]) ** 2)
            if abs(dist - jt_reach[mk, j]) > check_mm:
                off += 1
        need = n_mine // 2 + 1 if majority else 1
        drop[p] = off >= max(need, 1)
    for p in range(out.shape[0]):
        if drop[p]:
            out[p] = -1


@njit(cache=True, nogil=True)
def _rescue_kernel(order, tracked, out, row, x, marker_group, table, n_g, model, lo, hi, tri_start, tri, jt_start,
                   jt_nb, jt_here, jt_there, r_all, t_all, tr_score, gate_mm, joint_mm, max_seeds, pair_seeds,
                   rescue_min, ratio, margin_mm, decay, vote, label_vote):
    """:meth:`TrackSteps._rescue` compiled: each untracked
    rigid group in ``order`` with fewer than 3 labeled points searched for among the free points
    (:func:`_group_candidates`); its one clear assignment votes ``vote`` for its trajectories (``tr_score``
    in place) and names its points (``out`` in place) once their votes reach ``label_vote``."""
    kx = out.shape[0]
    for gi in order:
        if tracked[gi]:
            continue
        n_own = 0
        n_cand = 0
        for p in range(kx):
            own = out[p] >= 0 and marker_group[out[p]] == gi
            if own:
                n_own += 1
            if out[p] < 0 or own:
                n_cand += 1
        if n_own >= 3 or n_cand < 2:
            continue
        cand = np.empty(n_cand, dtype=np.int64)
        e = 0
        for p in range(kx):
            if out[p] < 0 or marker_group[out[p]] == gi:
                cand[e] = p
                e += 1
        s_n = n_g[gi]
        mem = table[gi, :s_n]
        mdl = np.ascontiguousarray(model[gi, :s_n])
        xc = np.empty((n_cand, 3))
        for i in range(n_cand):
            xc[i] = x[cand[i]]
        # joint centres the tracked neighbours put (their moved-on poses)
        a0, a1 = jt_start[gi], jt_start[gi + 1]
        n_a = 0
        for j in range(a0, a1):
            if tracked[jt_nb[j]]:
                n_a += 1
        a_here = np.zeros((n_a, 3))
        a_world = np.zeros((n_a, 3))
        e = 0
        for j in range(a0, a1):
            nb = jt_nb[j]
            if not tracked[nb]:
                continue
            a_here[e] = jt_here[j]
            for c in range(3):
                a_world[e, c] = (r_all[nb, c, 0] * jt_there[j, 0] + r_all[nb, c, 1] * jt_there[j, 1]
                                 + r_all[nb, c, 2] * jt_there[j, 2] + t_all[nb, c])
            e += 1
        # a point must sit at a learned distance from each joint centre for some marker
        allowed = np.ones((n_cand, s_n), dtype=np.bool_)
        for a in range(n_a):
            for z in range(s_n):
                reach = np.sqrt((mdl[z, 0] - a_here[a, 0]) ** 2 + (mdl[z, 1] - a_here[a, 1]) ** 2
                                + (mdl[z, 2] - a_here[a, 2]) ** 2)
                for i in range(n_cand):
                    dj = np.sqrt((xc[i, 0] - a_world[a, 0]) ** 2 + (xc[i, 1] - a_world[a, 1]) ** 2
                                 + (xc[i, 2] - a_world[a, 2]) ** 2)
                    if not abs(dj - reach) <= joint_mm:
                        allowed[i, z] = False
        lo_s = np.empty((s_n, s_n))
        hi_s = np.empty((s_n, s_n))
        for i in range(s_n):
            for j in range(s_n):
                lo_s[i, j] = lo[mem[i], mem[j]]
                hi_s[i, j] = hi[mem[i], mem[j]]
        assign_f, n_f, rms_f, n_found = _group_candidates(xc, mdl, lo_s, hi_s, allowed,
                                                          tri[tri_start[gi]:tri_start[gi + 1]], gate_mm, a_here,
                                                          a_world, joint_mm, max_seeds, pair_seeds)
        if n_found <= 0:
            continue  # none, or too many: no clear answer in this frame
        best = 0
        for f in range(1, n_found):
            if n_f[f] > n_f[best] or (n_f[f] == n_f[best] and rms_f[f] < rms_f[best]):
                best = f
        n, rms = n_f[best], rms_f[best]
        if n < (2 if pair_seeds and n == 2 and n_a > 0 else rescue_min):
            continue
        second = -1
        for f in range(n_found):
            if f == best:
                continue
            if second < 0 or n_f[f] > n_f[second] or (n_f[f] == n_f[second] and rms_f[f] < rms_f[second]):
                second = f
        if second >= 0 and n_f[second] >= n and rms_f[second] < ratio * rms + margin_mm:
            continue
        named = True
        for z in range(s_n):
            i = assign_f[best, z]
            if i < 0:
                continue
            j = row[cand[i]]
            for c in range(tr_score.shape[1]):
                tr_score[j, c] *= decay
        for z in range(s_n):
            i = assign_f[best, z]
            if i < 0:
                continue
            j = row[cand[i]]
            tr_score[j, mem[z]] += vote
            if not tr_score[j, mem[z]] >= label_vote:
                named = False
        if named:  # named once it has repeated
            for p in range(kx):
                if out[p] >= 0 and marker_group[out[p]] == gi:
                    out[p] = -1
            for z in range(s_n):
                i = assign_f[best, z]
                if i >= 0:
                    out[cand[i]] = mem[z]


@njit(cache=True, nogil=True)
def link_kernel(pos, vel, moving, age, x, gate_mm, start_gate_mm, separation, separation_mm):
    """The links of :meth:`labeler.streaming.LabelStream._link`, compiled: each trajectory's constant-velocity
    prediction (``pos + vel * age``; ``age`` frames since seen) matched to the points ``x`` by
    :func:`labeler.trajectories.clear_matches` within its gate (``gate_mm * age`` when moving, else
    ``start_gate_mm + gate_mm * (age - 1)``). Returns the linked rows and columns (L,)."""
    n, kx = pos.shape[0], x.shape[0]
    d = np.empty((n, kx))
    gate = np.empty(n)
    for i in range(n):
        p0, p1, p2 = pos[i, 0] + vel[i, 0] * age[i], pos[i, 1] + vel[i, 1] * age[i], pos[i, 2] + vel[i, 2] * age[i]
        gate[i] = gate_mm * age[i] if moving[i] else start_gate_mm + gate_mm * (age[i] - 1)
        for j in range(kx):
            dx, dy, dz = p0 - x[j, 0], p1 - x[j, 1], p2 - x[j, 2]
            d[i, j] = np.sqrt(dx * dx + dy * dy + dz * dz)
    r, c, _ = clear_matches_kernel(d, gate, separation, separation_mm)
    return r, c


@njit(cache=True, nogil=True)
def predicted_markers(rigid, pose_age, prior_age, table, model, r, t, m):
    """(M, 3) mm: where each rigid group's pose, fitted to 3 or more markers in the last ``prior_age`` frames
    (``0 <= pose_age < prior_age``) and moved on (``r``, ``t``: the poses of
    :meth:`TrackSteps._predicted_all`), puts its markers; NaN elsewhere (the prior of
    :meth:`labeler.streaming.LabelStream._predicted_markers`, compiled)."""
    pred = np.full((m, 3), np.nan)
    for gi in rigid:
        if pose_age[gi] < 0 or pose_age[gi] >= prior_age:
            continue
        for s in range(table.shape[1]):
            mk = table[gi, s]
            if mk < 0:
                continue
            for c in range(3):
                pred[mk, c] = posed_coordinate(model[gi, s], r[gi], t[gi], c)
    return pred
