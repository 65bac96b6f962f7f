"""Rigid group tracking of the causal labeler (:mod:`labeler.streaming`): each group's pose, moved on, names its points first.

:class:`TrackSteps` holds the steps of :class:`labeler.streaming.LabelStream`
that move each rigid group's pose on to the new frame and match it to the
frame's points before any vote (it is a mixin: the state lives in the
stream). A pose carries a linear velocity (of the group's model centroid,
mm per frame) and an angular one (a rotation vector, rad per frame), both
measured between successive fits: :meth:`TrackSteps._pose_predict` moves it
on by a constant velocity. :meth:`TrackSteps._track` predicts where every
marker of each tracked group sits now and assigns those predictions to the
frame's points one to one (``scipy.optimize.linear_sum_assignment`` within
a gate, each link clear of every other candidate,
:func:`labeler.trajectories.clear_matches`); those labels override the
trajectories' voted ones (:meth:`TrackSteps._track_override`), unless the
per-frame search contradicts the group's track with a confident labeling of
its own, in which case the track is dropped and the votes decide. All
distances in mm.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.distance import cdist

from labeler.trajectories import clear_matches

__all__ = ["TrackSteps", "rotation_vectors", "rotation_matrices"]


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

    def _pose_predict(self, groups: np.ndarray, n: np.ndarray):
        """The poses of ``groups`` moved on ``n`` frames by their velocities: (G', 3, 3), (G', 3)."""
        n = np.asarray(n, dtype=np.float64)
        r0, t0 = self._pose_r[groups], self._pose_t[groups]
        cm = self._centroid_m[groups]
        c = np.einsum("gij,gj->gi", r0, cm) + t0 + self._pose_v[groups] * n[:, None]
        r = np.matmul(rotation_matrices(self._pose_w[groups] * n[:, None]), r0)
        return r, c - np.einsum("gij,gj->gi", r, cm)

    def _pose_velocity(self, gi: int, r_new: np.ndarray, t_new: np.ndarray, n: int) -> None:
        """Measure group ``gi``'s velocities from its last pose to (r_new, t_new), ``n`` frames later."""
        n = max(int(n), 1)
        cm = self._centroid_m[gi]
        dc = (r_new @ cm + t_new) - (self._pose_r[gi] @ cm + self._pose_t[gi])
        dw = rotation_vectors((r_new @ self._pose_r[gi].T)[None])[0]
        a = self.velocity_smoothing if self._pose_age[gi] >= 0 and self._pose_fresh[gi] else 0.0
        self._pose_v[gi] = a * self._pose_v[gi] + (1 - a) * dc / n
        self._pose_w[gi] = a * self._pose_w[gi] + (1 - a) * dw / n
        self._pose_fresh[gi] = True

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
        kx = len(x)
        labels = np.full(kx, -1, dtype=np.int64)
        where = np.full((self._m, 3), np.nan)
        g = self._tracked()
        if not len(g):
            return labels, where
        n = self._pose_seen[g] + 1
        r, t = self._pose_predict(g, n)
        at = np.matmul(self._model[g], r.transpose(0, 2, 1)) + t[:, None]
        slots = self._table[g]
        ok = slots >= 0
        marker = slots[ok]
        where[marker] = at[ok]
        if not kx:
            return labels, where
        gate = (self.track_gate_mm + self.track_gate_growth_mm * (n - 1))[np.nonzero(ok)[0]]
        d = cdist(at[ok], x)
        rr, cc, _ = clear_matches(d, gate, separation=self.track_separation, separation_mm=self.track_separation_mm)
        labels[cc] = marker[rr]
        return labels, where

    def _track_override(self, x, row, out, tk, where, flab, lab_conf):
        """The tracker's labels first; the votes' labels where they agree with the tracked poses.

        A group's track is dropped (and the votes decide) when the per-frame
        search labels at least ``track_contradict`` of its points otherwise,
        confidently, and agrees with the tracker on fewer of them.
        """
        if not (tk >= 0).any():
            return out
        mg = self._marker_group
        tk = tk.copy()
        conf_lab = (flab >= 0) & (lab_conf >= self.contradict_confidence)
        for gi in np.unique(mg[tk[tk >= 0]]):
            mine = (tk >= 0) & (mg[np.maximum(tk, 0)] == gi)
            against = mine & conf_lab & (flab != tk)
            agree = mine & conf_lab & (flab == tk)
            if against.sum() >= self.track_contradict and against.sum() > agree.sum():
                tk[mine] = -1
                self._pose_age[gi] = -1
                where[self._members[gi]] = np.nan
        out = out.copy()
        if self.track_fill_only:  # the tracker names only what the votes left unnamed
            used = np.zeros(self._m, dtype=bool)
            used[out[out >= 0]] = True
            fill = np.flatnonzero((out < 0) & (tk >= 0))
            fill = fill[~used[tk[fill]]]
            out[fill] = tk[fill]
            return out
        claimed = np.zeros(self._m, dtype=bool)
        claimed[tk[tk >= 0]] = True
        other = (tk < 0) & (out >= 0)
        # a voted label of a tracked group must sit where the track puts it, and not be the tracker's elsewhere
        lab = np.maximum(out, 0)
        at = where[lab]
        far = other & np.all(np.isfinite(at), axis=1) & (
            np.linalg.norm(np.where(np.isfinite(at), x - at, 0.0), axis=1) > self.new_label_gate_mm)
        out[other & (claimed[lab] | far)] = -1
        out[tk >= 0] = tk[tk >= 0]
        return out

    def _check_joints(self, x, out):
        """A labeled point must sit at its marker's learned distance from every joint centre a tracked
        neighbour of its group puts (within ``joint_check_mm``); a point that does not loses its label."""
        g = self._tracked()
        if not len(g) or not (out >= 0).any():
            return out
        r, t = self._pose_predict(g, self._pose_seen[g] + 1)
        pose = {int(gi): (r[i], t[i]) for i, gi in enumerate(g)}
        mg = self._marker_group
        for p in np.flatnonzero(out >= 0):
            mk = int(out[p])
            gi = int(mg[mk])
            for nb, c_here, c_there in self._joints[gi]:
                if int(nb) in pose:
                    rn, tn = pose[int(nb)]
                    reach = np.linalg.norm(self._model[gi, self._slot_of[mk]] - c_here)
                    if abs(np.linalg.norm(x[p] - (rn @ c_there + tn)) - reach) > self.joint_check_mm:
                        out[p] = -1
                        break
        return out

    def _rescue_tables(self) -> None:
        """Marker triples of each rigid group (the group search's seeds), computed once."""
        from itertools import combinations

        self._slot_of = np.full(self._m, -1, dtype=np.int64)
        for mem in self._members:
            self._slot_of[mem] = np.arange(len(mem))
        self._triples = {int(gi): np.array(list(combinations(self._members[gi], 3)), dtype=np.int64)
                         for gi in self._rigid}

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
        mg = self._marker_group
        for gi in self._rigid_order:
            if tracked[gi]:
                continue
            own = (out >= 0) & (mg[np.maximum(out, 0)] == gi)
            if own.sum() >= 3:
                continue
            cand = np.flatnonzero((out < 0) | own)
            if len(cand) < 3:
                continue
            best = self._search_group(int(gi), x[cand], tracked)
            if best is None:
                continue
            pts, mks = cand[best[0]], best[1]
            j = row[pts]
            self._tr_score[j] *= self.decay
            self._tr_score[j, mks] += self.rescue_vote
            if (self._tr_score[j, mks] >= self.rescue_label_vote).all():  # named once it has repeated
                out[own] = -1
                out[pts] = mks
        return out

    def _search_group(self, gi, xc, tracked):
        """The one clear assignment (point index (n,), marker (n,)) of group ``gi`` among points ``xc``, or None."""
        mem = self._members[gi]
        slot = {int(mk): s for s, mk in enumerate(mem)}
        model = self._model[gi, : len(mem)]
        d = np.linalg.norm(xc[:, None] - xc[None], axis=2)
        lo, hi = self._dmin - self._tol, self._dmax + self._tol
        # joint centres the tracked neighbours put (their moved-on poses)
        anchors = []
        for nb, c_here, c_there in self._joints[gi]:
            if tracked[nb]:
                r, t = self._pose_predict(np.array([nb]), np.array([self._pose_seen[nb] + 1]))
                anchors.append((c_here, r[0] @ c_there + t[0]))
        if anchors:  # a point must sit at a learned distance from each joint centre for some marker
            reach = np.linalg.norm(model[:, None] - np.array([a[0] for a in anchors])[None], axis=2)  # (S, A)
            dj = np.linalg.norm(xc[:, None] - np.array([a[1] for a in anchors])[None], axis=2)  # (K, A)
            fits = np.abs(dj[:, None, :] - reach[None]) <= self.rescue_joint_mm  # (K, S, A)
            allowed = fits.all(axis=2)  # (K, S)
        else:
            allowed = np.ones((len(xc), len(mem)), dtype=bool)
        found = {}
        for a, b, c in self._triples[gi]:
            sa, sb, sc = slot[int(a)], slot[int(b)], slot[int(c)]
            ab = (d >= lo[a, b]) & (d <= hi[a, b]) & allowed[:, sa][:, None] & allowed[:, sb][None]
            if not ab.any():
                continue
            bc = (d >= lo[b, c]) & (d <= hi[b, c]) & allowed[:, sc][None]
            ac = (d >= lo[a, c]) & (d <= hi[a, c])
            hit = ab[:, :, None] & bc[None] & ac[:, None, :]
            for i, j, k in zip(*np.nonzero(hit)):
                if len(found) > self.rescue_max_seeds:
                    return None  # too many: no clear answer in this frame
                sl = np.array([sa, sb, sc])
                r, t = _fit3(model[sl], xc[[i, j, k]])
                at = model @ r.T + t
                e = np.linalg.norm(xc[:, None] - at[None], axis=2)  # (K, S)
                if e[[i, j, k], sl].max() > self.pose_check_mm:
                    continue
                assign = np.full(len(mem), -1, dtype=np.int64)
                assign[sl] = [i, j, k]
                taken = np.zeros(len(xc), dtype=bool)
                taken[[i, j, k]] = True
                for s in np.flatnonzero(assign < 0):
                    col = np.where(taken | ~allowed[:, s], np.inf, e[:, s])
                    p = int(np.argmin(col))
                    if col[p] <= self.pose_check_mm:
                        assign[s], taken[p] = p, True
                key = tuple(assign)
                if key in found:
                    continue
                ok = assign >= 0
                r2, t2 = _fit3(model[ok], xc[assign[ok]]) if ok.sum() > 3 else (r, t)
                if anchors and any(np.linalg.norm(r2 @ ch + t2 - cw) > self.rescue_joint_mm for ch, cw in anchors):
                    continue
                rms = float(np.sqrt(np.mean(np.sum((model[ok] @ r2.T + t2 - xc[assign[ok]]) ** 2, axis=1))))
                found[key] = (int(ok.sum()), rms)
        if not found:
            return None
        ranked = sorted(found.items(), key=lambda kv: (-kv[1][0], kv[1][1]))
        (assign, (n, rms)), rest = ranked[0], ranked[1:]
        if n < self.rescue_min:
            return None
        if rest and rest[0][1][0] >= n and rest[0][1][1] < self.rescue_ratio * rms + self.rescue_margin_mm:
            return None
        assign = np.array(assign)
        ok = np.flatnonzero(assign >= 0)
        return assign[ok], mem[ok]


def _fit3(model: np.ndarray, observed: np.ndarray):
    """One proper rigid fit of a few model points onto observed ones (Kabsch): rotation (3, 3), translation (3,)."""
    cp, cq = model.mean(axis=0), observed.mean(axis=0)
    h = (model - cp).T @ (observed - cq)
    u, _, vt = np.linalg.svd(h)
    dd = np.eye(3)
    dd[2, 2] = -1.0 if np.linalg.det(u @ vt) < 0 else 1.0
    r = vt.T @ dd @ u.T
    return r, cq - r @ cp


def _joint_reach(self_, gi):
    """(S, A) mm: distance of each marker of group ``gi`` from each of its learned joint centres."""
    model = self_._model[gi, : len(self_._members[gi])]
    return np.stack([np.linalg.norm(model - c_here, axis=1) for _, c_here, _ in self_._joints[gi]], axis=1)
