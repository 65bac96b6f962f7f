"""Trajectories of a whole trial: points linked frame to frame, labels agreed along them.

A camera system delivers a trial, not independent frames: a marker seen in
consecutive frames moves little between them (8 ms at 120 Hz). The batch
labeler (:meth:`labeler.search.Labeler.label_trial`) uses that, the way
mocap software labels trajectories rather than points:

1. :func:`link_points` joins the points of consecutive frames into
   trajectories by a constant-velocity prediction and an optimal one-to-one
   assignment (``scipy.optimize.linear_sum_assignment``), and only where the
   link is unmistakable: the matched point is within the gate and every other
   point (of either frame) is clearly farther. A trajectory ends where a
   marker is hidden or a link is in doubt; linking never jumps a gap. A
   point that starts a trajectory next to one that just ended guesses its
   velocity from it; when the next frame confirms the guess (a fast marker,
   60 mm a frame in a quick range of motion), the two are one trajectory.
2. :func:`bridge_gaps` then joins a trajectory that ends and one that starts
   a few frames later (3 at most, by default) when each one's
   constant-velocity extrapolation lands on the other, and nothing else fits
   nearly as well: a marker hidden for a moment keeps one trajectory.
3. :func:`consensus_labels` gives every point of a trajectory the label most
   of its frames agree on (more than ``min_share``, default half, of the
   frames that labeled it), so a frame where the group was not found (too
   few markers visible, a tie) still gets its labels, and a stray wrong label
   is outvoted. A trajectory whose frames are split gets no label at all: its
   frames contradict each other, so some of them are wrong. Each marker is
   then given to at most one point per frame: the one backed by the most
   votes, none when two are backed equally; with ``exclusive`` (as the
   labeler calls it) the weaker trajectory loses that label altogether.
4. :func:`label_by_group_distances` names what is still unlabeled by its
   learned distances to the labeled markers of a group (and to the joint
   centres its posed neighbours place, :func:`joint_mates`), over many frames;
   :func:`label_by_group_pose` by where its group's rigid pose puts a hidden
   marker, in its frames or just beyond its ends.

The per-frame search stays frame-independent; this is a second pass over its
answers, never a replacement for it.
"""
from __future__ import annotations

import numpy as np
from numba import njit
from scipy.optimize import linear_sum_assignment

from labeler.assignment import solve_assignment
from labeler.errors import LabelerError
from labeler.rigid import rigid_poses

__all__ = ["TrajectoryError", "clear_matches", "clear_matches_kernel", "link_points", "bridge_gaps",
           "consensus_labels", "label_by_group_distances", "label_by_group_pose", "group_poses", "joint_mates"]

_BIG = 1e12


class TrajectoryError(LabelerError):
    """Bad arguments to trajectory linking or consensus (never raised for a frame's content)."""


def _positive(name, value):
    v = float(value)
    if not np.isfinite(v) or v <= 0:
        raise TrajectoryError(f"{name}: expected a positive finite number, got {value!r}")
    return v


def clear_matches(d, gate, *, separation: float, separation_mm: float):
    """The one-to-one links of a distance table that nothing else contests.

    The optimal assignment (``scipy.optimize.linear_sum_assignment``) of rows
    to columns within each row's gate, keeping a link only when every other
    candidate of its row and of its column is at least ``separation`` times
    and ``separation_mm`` farther: a link in doubt is no link. Used by the
    whole-trial linker (:func:`link_points`) and the causal one
    (:mod:`labeler.streaming`).

    Parameters
    ----------
    d : (N, K) float, mm
        Distances from N predictions to K points.
    gate : (N,) float, mm
        Largest distance each row may link over.
    separation : float
        Least ratio of the second-best candidate's distance to the link's.
    separation_mm : float, mm
        Least margin of the second-best candidate over the link.

    Returns
    -------
    rows, cols : (L,) int64
        The kept links.
    dist : (L,) float, mm
        Their distances.

    Examples
    --------
    >>> import numpy as np
    >>> d = np.array([[1.0, 50.0], [48.0, 2.0], [3.0, 90.0]])
    >>> r, c, dd = clear_matches(d, np.full(3, 20.0), separation=2.0, separation_mm=5.0)
    >>> r.tolist(), c.tolist()   # row 0 and row 2 both want column 0: only row 1's link is clear
    ([1], [1])
    """
    cost = np.where(d <= gate[:, None], d, _BIG)
    r, c = linear_sum_assignment(cost)
    keep = cost[r, c] < _BIG
    r, c = r[keep], c[keep]
    dd = d[r, c]
    if len(r):
        n = np.arange(len(r))
        rows = d[r]
        rows[n, c] = np.inf
        cols = d[:, c]
        cols[r, n] = np.inf
        second = np.minimum(rows.min(axis=1, initial=np.inf), cols.min(axis=0, initial=np.inf))
        good = second >= np.maximum(separation * dd, dd + separation_mm)
        r, c, dd = r[good], c[good], dd[good]
    return r, c, dd


def link_points(points, *, gate_mm: float = 20.0, start_gate_mm: float = 40.0,
                separation: float = 2.0, separation_mm: float = 6.0) -> np.ndarray:
    """Link the points of consecutive frames into trajectories.

    Parameters
    ----------
    points : (T, K, 3) float, mm
        Unordered points of each frame; NaN rows are absent points.
    gate_mm : float
        Largest distance of a point from the constant-velocity prediction of
        a trajectory seen in its two previous frames.
    start_gate_mm : float
        Largest step of a trajectory seen in one frame only (no velocity yet).
    separation, separation_mm : float
        A link (distance d) is made only when every other candidate, point of
        the new frame or prediction of another trajectory, is at least
        ``max(separation * d, d + separation_mm)`` away.

    Returns
    -------
    (T, K) int64
        Trajectory number of each point (0, 1, ... in order of first
        appearance); -1 for absent rows.

    Examples
    --------
    >>> import numpy as np
    >>> a = np.array([[0., 0, 0], [100, 0, 0]])
    >>> frames = np.stack([a, a[::-1] + [2, 0, 0], a + [4, 0, 0]])
    >>> link_points(frames).tolist()
    [[0, 1], [1, 0], [0, 1]]
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.size == 0:
        pts = pts.reshape(len(pts), 0, 3) if pts.ndim < 3 else pts
    if pts.ndim != 3 or pts.shape[2] != 3:
        raise TrajectoryError(f"points: expected shape (T, K, 3), got {pts.shape}")
    gate_mm = _positive("gate_mm", gate_mm)
    start_gate_mm = _positive("start_gate_mm", start_gate_mm)
    separation = _positive("separation", separation)
    separation_mm = _positive("separation_mm", separation_mm)
    ids, root = _link_loop(np.ascontiguousarray(pts), gate_mm, start_gate_mm, separation, separation_mm)
    _, number = np.unique(root, return_inverse=True)  # roots numbered in order of first appearance
    seen = ids >= 0
    ids[seen] = number.reshape(-1)[ids[seen]]
    return ids


@njit(cache=True, nogil=True)
def _distances(a, b):
    """(N, K) Euclidean distances between rows of a (N, 3) and b (K, 3), as ``cdist``."""
    out = np.empty((a.shape[0], b.shape[0]))
    for i in range(a.shape[0]):
        for j in range(b.shape[0]):
            dx = a[i, 0] - b[j, 0]
            dy = a[i, 1] - b[j, 1]
            dz = a[i, 2] - b[j, 2]
            out[i, j] = np.sqrt(dx * dx + dy * dy + dz * dz)
    return out


@njit(cache=True, nogil=True)
def clear_matches_kernel(d, gate, separation, separation_mm):
    """:func:`clear_matches`, compiled (the same assignment: :func:`labeler.assignment.solve_assignment`).

    For compiled callers (the causal labeler's links and tracks): ``d`` (n, k) distances in mm,
    ``gate`` (n,) mm, ``separation`` a ratio, ``separation_mm`` mm; returns the kept rows, columns
    and distances.
    """
    n, k = d.shape
    cost = np.empty((n, k))
    for i in range(n):
        for j in range(k):
            cost[i, j] = d[i, j] if d[i, j] <= gate[i] else _BIG
    r, c = solve_assignment(cost)
    keep = np.zeros(len(r), np.bool_)
    for e in range(len(r)):
        if cost[r[e], c[e]] < _BIG:
            dd = d[r[e], c[e]]
            second = np.inf
            for j in range(k):
                if j != c[e] and d[r[e], j] < second:
                    second = d[r[e], j]
            for i in range(n):
                if i != r[e] and d[i, c[e]] < second:
                    second = d[i, c[e]]
            keep[e] = second >= max(separation * dd, dd + separation_mm)
    rk, ck = r[keep], c[keep]
    dk = np.empty(len(rk))
    for e in range(len(rk)):
        dk[e] = d[rk[e], ck[e]]
    return rk, ck, dk


@njit(cache=True, nogil=True)
def _link_loop(pts, gate_mm, start_gate_mm, separation, separation_mm):
    """The frame loop of :func:`link_points` (compiled): raw trajectory ids (T, K) and each one's root."""
    n_t, n_k = pts.shape[0], pts.shape[1]
    ids = np.full((n_t, n_k), -1, np.int64)
    parent = np.full(n_t * n_k + 1, -1, np.int64)  # per trajectory: the trajectory it continues, or -1
    n_traj = 0
    last = np.zeros((0, 3))
    vel = np.zeros((0, 3))
    moving = np.zeros(0, np.bool_)
    origin = np.zeros(0, np.int64)  # tentative rows: the ended trajectory the guess came from
    last_id = np.zeros(0, np.int64)
    for t in range(n_t):
        n_x = 0
        idx = np.empty(n_k, np.int64)
        for q in range(n_k):
            if np.isfinite(pts[t, q, 0]) and np.isfinite(pts[t, q, 1]) and np.isfinite(pts[t, q, 2]):
                idx[n_x] = q
                n_x += 1
        idx = idx[:n_x]
        x = np.empty((n_x, 3))
        for e in range(n_x):
            x[e] = pts[t, idx[e]]
        new_id = np.full(n_x, -1, np.int64)
        new_vel = np.zeros((n_x, 3))
        new_moving = np.zeros(n_x, np.bool_)
        new_origin = np.full(n_x, -1, np.int64)
        n_l = len(last)
        continued = np.zeros(n_l, np.bool_)
        if n_l and n_x:
            d_pred = _distances(last + vel, x)
            d = d_pred.copy()
            d_last = _distances(last, x)
            gate = np.empty(n_l)
            for i in range(n_l):
                if origin[i] >= 0:  # a guessed velocity: the prediction or the last position, whichever is nearer
                    for j in range(n_x):
                        d[i, j] = min(d[i, j], d_last[i, j])
                gate[i] = gate_mm if (moving[i] and origin[i] < 0) else start_gate_mm
            r, c, dd = clear_matches_kernel(d, gate, separation, separation_mm)
            for e in range(len(r)):
                ri, ci = r[e], c[e]
                new_id[ci] = last_id[ri]
                new_vel[ci] = x[ci] - last[ri]
                new_moving[ci] = True
                continued[ri] = True
                # a guessed velocity that predicted this point (within the gate) is confirmed: the
                # trajectory it was guessed from and this one are the same marker
                if origin[ri] >= 0 and d_pred[ri, ci] <= gate_mm and d_pred[ri, ci] <= dd[e]:
                    parent[last_id[ri]] = origin[ri]
        n_fresh = 0
        fresh = np.empty(n_x, np.int64)
        for e in range(n_x):
            if new_id[e] < 0:
                fresh[n_fresh] = e
                n_fresh += 1
                new_id[e] = n_traj
                n_traj += 1
        fresh = fresh[:n_fresh]
        ended = np.flatnonzero(~continued)
        if n_fresh and len(ended):
            # a fresh point of a fast marker (a link in doubt, or a step beyond the start gate) starts
            # a new trajectory, paired with a trajectory that ended in the previous frame (within
            # twice the start gate: 80 mm a frame is 9.6 m/s at 120 Hz); the step between them is a
            # tentative velocity: the next frame is matched to that prediction or to the point itself,
            # whichever is nearer (start gate), and when the prediction holds the two are joined
            xf = np.empty((n_fresh, 3))
            for e in range(n_fresh):
                xf[e] = x[fresh[e]]
            le = np.empty((len(ended), 3))
            for e in range(len(ended)):
                le[e] = last[ended[e]]
            dist = _distances(xf, le)
            cost = np.where(dist <= 2.0 * start_gate_mm, dist, _BIG)
            r, c = solve_assignment(cost)
            for e in range(len(r)):
                if cost[r[e], c[e]] < _BIG:
                    f, o = fresh[r[e]], ended[c[e]]
                    new_vel[f] = x[f] - last[o]
                    new_moving[f] = True
                    new_origin[f] = last_id[o]
        for e in range(n_x):
            ids[t, idx[e]] = new_id[e]
        last, vel, moving, origin, last_id = x, new_vel, new_moving, new_origin, new_id
    root = np.arange(n_traj)
    for i in range(n_traj):  # a parent is older than its child: one pass finds every root
        if parent[i] >= 0:
            root[i] = root[parent[i]]
    return ids, root


def bridge_gaps(points, trajectory, *, max_gap: int = 3, gate_mm_per_frame: float = 10.0,
                separation: float = 2.0, separation_mm: float = 6.0) -> np.ndarray:
    """Join trajectories across short gaps (a marker hidden for a few frames).

    A trajectory that ends at frame t and one that starts at frame t + g + 1
    (1 <= g <= ``max_gap`` frames unseen), both seen in at least 2 frames, are
    one marker when each one's constant-velocity extrapolation over the gap
    lands on the other: the larger of the two misses is within
    ``gate_mm_per_frame * (g + 1)``, the pair is the best for both, and every
    other candidate of either misses by at least
    ``max(separation * e, e + separation_mm)``. A ghost, seen in a single
    frame, has no velocity and is never joined.

    Parameters
    ----------
    points : (T, K, 3) float, mm
    trajectory : (T, K) int
        Trajectory of each point (:func:`link_points`), -1 for absent rows.
    max_gap : int
        Most frames a marker may be unseen inside one trajectory.
    gate_mm_per_frame, separation, separation_mm : float

    Returns
    -------
    (T, K) int64
        Trajectory numbers, joined trajectories sharing the earlier one's.

    Examples
    --------
    >>> import numpy as np
    >>> x = np.arange(6.0)[:, None] * [5.0, 0, 0]
    >>> pts = np.stack([x, x + [500.0, 0, 0]], axis=1)       # two markers moving along x
    >>> pts[2, 0] = np.nan                                    # the first hidden in frame 2
    >>> traj = link_points(pts)
    >>> traj[:, 0].tolist(), bridge_gaps(pts, traj)[:, 0].tolist()
    ([0, 0, -1, 2, 2, 2], [0, 0, -1, 0, 0, 0])
    """
    pts = np.asarray(points, dtype=np.float64)
    tr = np.asarray(trajectory, dtype=np.int64)
    if pts.ndim != 3 or pts.shape[2] != 3 or pts.shape[:2] != tr.shape:
        raise TrajectoryError(f"points: expected shape {tr.shape + (3,)} (as trajectory, with xyz), got {pts.shape}")
    if isinstance(max_gap, bool) or not isinstance(max_gap, (int, np.integer)) or max_gap < 0:
        raise TrajectoryError(f"max_gap: expected a non-negative integer, got {max_gap!r}")
    gate = _positive("gate_mm_per_frame", gate_mm_per_frame)
    separation = _positive("separation", separation)
    separation_mm = _positive("separation_mm", separation_mm)
    out = tr.copy()
    t_i, k_i = np.nonzero(tr >= 0)
    if max_gap == 0 or len(t_i) == 0:
        return out
    ids = tr[t_i, k_i]
    o = np.lexsort((t_i, ids))
    t_i, k_i, ids = t_i[o], k_i[o], ids[o]
    n = int(ids.max()) + 1
    length = np.bincount(ids, minlength=n)
    first = np.r_[True, ids[1:] != ids[:-1]]
    last = np.r_[ids[1:] != ids[:-1], True]
    two = length[ids] >= 2
    ends = np.flatnonzero(last & two)
    starts = np.flatnonzero(first & two)
    if len(ends) == 0 or len(starts) == 0:
        return out
    te, xe = t_i[ends], pts[t_i[ends], k_i[ends]]
    ve = xe - pts[t_i[ends - 1], k_i[ends - 1]]
    ts, xs = t_i[starts], pts[t_i[starts], k_i[starts]]
    vs = pts[t_i[starts + 1], k_i[starts + 1]] - xs
    so = np.argsort(ts, kind="stable")
    ts_sorted = ts[so]
    pa, pc, steps = [], [], []
    for g in range(1, int(max_gap) + 1):
        lo = np.searchsorted(ts_sorted, te + g + 1, side="left")
        hi = np.searchsorted(ts_sorted, te + g + 1, side="right")
        cnt = hi - lo
        a = np.repeat(np.arange(len(ends)), cnt)
        c = so[np.repeat(lo, cnt) + np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)]
        pa.append(a)
        pc.append(c)
        steps.append(np.full(len(a), g + 1))
    a, c, step = np.concatenate(pa), np.concatenate(pc), np.concatenate(steps)
    if len(a) == 0:
        return out
    miss = np.maximum(np.linalg.norm(xe[a] + ve[a] * step[:, None] - xs[c], axis=1),
                      np.linalg.norm(xs[c] - vs[c] * step[:, None] - xe[a], axis=1))

    def best_two(owner, size):
        """Smallest miss of each owner, the index of its pair, and the second smallest miss."""
        o2 = np.lexsort((miss, owner))
        head = np.r_[True, owner[o2][1:] != owner[o2][:-1]]
        best_pair = np.full(size, -1, dtype=np.int64)
        second = np.full(size, np.inf)
        best_pair[owner[o2][head]] = o2[head]
        nxt = np.flatnonzero(~head & np.r_[False, head[:-1]])
        second[owner[o2][nxt]] = miss[o2][nxt]
        return best_pair, second

    best_e, second_e = best_two(a, len(ends))
    best_s, second_s = best_two(c, len(starts))
    p = np.arange(len(a))
    e = miss
    ok = (e <= gate * step) & (best_e[a] == p) & (best_s[c] == p)
    need = np.maximum(separation * e, e + separation_mm)
    ok &= (second_e[a] >= need) & (second_s[c] >= need)
    parent = np.arange(n)
    for pe, ps in sorted(zip(ids[ends[a[ok]]].tolist(), ids[starts[c[ok]]].tolist())):
        parent[ps] = pe
    # chains (a joined trajectory joined again): follow to the first piece
    for _ in range(n):
        nxt_parent = parent[parent]
        if np.array_equal(nxt_parent, parent):
            break
        parent = nxt_parent
    valid = tr >= 0
    out[valid] = parent[tr[valid]]
    return out


def label_by_group_distances(points, trajectory, labels, marker_group, distance_mean, tolerance, *,
                             min_frames: int = 5, min_share: float = 0.9, min_mates: int = 2,
                             extra=None) -> np.ndarray:
    """Name unlabeled trajectories by their distances to the labeled markers of a group, frame after frame.

    A trajectory left unlabeled (its group never found in a frame with it) is
    given marker m when, in at least ``min_frames`` of its frames, m is
    unlabeled while ``min_mates`` or more markers of m's group are labeled,
    and the trajectory's point is within ``tolerance`` of m's learned
    distance to every one of them; and it so fits in more than ``min_share``
    of the frames where m could be checked that way (m labeled on another
    point counts against). One distance fits a sphere of places and two a
    circle, not one place; but many frames of a moving segment fit only the
    marker itself, and a ghost, seen once, never reaches ``min_frames``. A
    trajectory that fits two markers (every marker with enough labeled mates
    in the frame is tried), or a marker that two trajectories fit in one
    frame, is left alone.

    Parameters
    ----------
    points : (T, K, 3) float, mm
    trajectory : (T, K) int
        Trajectory of each point, -1 for absent rows.
    labels : (T, K) int
        Agreed labels (:func:`consensus_labels`), -1 unlabeled.
    marker_group : (M,) int
        Group of each marker.
    distance_mean, tolerance : (M, M) float, mm
        Learned pair distances and their tolerances (NaN unknown).
    min_frames : int
    min_share : float in [0.5, 1]
    min_mates : int
        Labeled markers of m's group a frame needs to be checked (default 2;
        the labeler's trial pass uses 1, where a group shows 2 markers).
    extra : tuple, optional
        Further mates that are not markers, ``(points (T, V, 3) mm, NaN where
        unknown; group (V,) int; distance_mean (M, V); tolerance (M, V))``:
        e.g. the joint centres that posed neighbour groups place
        (:func:`joint_mates`). They count as labeled mates of their group.

    Returns
    -------
    (T, K) int64
        ``labels`` with the trajectories so named.

    Examples
    --------
    >>> import numpy as np
    >>> model = np.array([[0., 0, 0], [100, 0, 0], [0, 70, 0], [30, 20, 90]])
    >>> d = np.linalg.norm(model[:, None] - model[None], axis=2)
    >>> angles = np.linspace(0, 1, 6)
    >>> rot = [np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]]) for a in angles]
    >>> pts = np.stack([model[[0, 1, 3]] @ r.T for r in rot])   # markers 0, 1 and 3 seen
    >>> traj = np.tile([0, 1, 2], (6, 1))
    >>> agreed = np.tile([0, 1, -1], (6, 1))                     # marker 3 never found
    >>> out = label_by_group_distances(pts, traj, agreed, np.zeros(4, int), d, np.full((4, 4), 5.0))
    >>> out[0].tolist()
    [0, 1, 3]
    """
    pts, tr, lab, grp = _trial_arrays(points, trajectory, labels, marker_group)
    m = len(grp)
    mean = np.asarray(distance_mean, dtype=np.float64)
    tol = np.asarray(tolerance, dtype=np.float64)
    if mean.shape != (m, m) or tol.shape != (m, m):
        raise TrajectoryError(f"distance_mean, tolerance: expected shape ({m}, {m}), got {mean.shape}, {tol.shape}")
    if isinstance(min_frames, bool) or not isinstance(min_frames, (int, np.integer)) or min_frames < 1:
        raise TrajectoryError(f"min_frames: expected a positive integer, got {min_frames!r}")
    if not 0.5 <= float(min_share) <= 1.0:
        raise TrajectoryError(f"min_share: expected a number in [0.5, 1], got {min_share!r}")
    if isinstance(min_mates, bool) or not isinstance(min_mates, (int, np.integer)) or min_mates < 1:
        raise TrajectoryError(f"min_mates: expected a positive integer, got {min_mates!r}")
    if extra is None:
        x_pts, x_grp, x_mean, x_tol = np.full((len(tr), 0, 3), np.nan), np.zeros(0, int), np.zeros((m, 0)), \
            np.zeros((m, 0))
    else:
        x_pts, x_grp, x_mean, x_tol = (np.asarray(a, dtype=np.float64) for a in extra)
        x_grp = x_grp.astype(np.int64)
        n_v = len(x_grp)
        if x_pts.shape != (len(tr), n_v, 3) or x_mean.shape != (m, n_v) or x_tol.shape != (m, n_v):
            raise TrajectoryError(f"extra: expected shapes ({len(tr)}, V, 3), (V,), ({m}, V), ({m}, V), got "
                                  f"{x_pts.shape}, {x_grp.shape}, {x_mean.shape}, {x_tol.shape}")
    out = lab.copy()
    open_traj = (tr >= 0) & (lab < 0)
    if not open_traj.any() or m == 0:
        return out
    n_traj = int(tr.max()) + 1
    labeled_traj = np.zeros(n_traj, dtype=bool)
    labeled_traj[tr[(tr >= 0) & (lab >= 0)]] = True
    n_fit, n_eval = _group_distance_counts(pts, tr, lab, open_traj, labeled_traj, grp, mean, tol,
                                           x_pts, x_grp, x_mean, x_tol, int(min_mates))
    uf = np.flatnonzero(n_fit)
    if len(uf) == 0:
        return out
    n_fit, n_ev = n_fit[uf], n_eval[uf]
    good = (n_fit >= int(min_frames)) & ((n_fit > float(min_share) * n_ev) | (n_fit == n_ev))
    gt, gm = uf[good] // m, uf[good] % m
    # one marker per trajectory: a trajectory that fits two is left alone
    one = np.bincount(gt, minlength=n_traj)[gt] == 1
    gt, gm = gt[one], gm[one]
    if len(gt) == 0:
        return out
    name = np.full(n_traj, -1, dtype=np.int64)
    name[gt] = gm
    return _named(tr, lab, name, m)


@njit(cache=True, nogil=True)
def _group_distance_counts(pts, tr, lab, open_traj, labeled_traj, grp, mean, tol, x_pts, x_grp, x_mean, x_tol,
                           min_mates):
    """Frame after frame, how often each (trajectory, marker) pair was checked and fitted.

    The frame loop of :func:`label_by_group_distances`: in each frame with
    ``min_mates`` or more labeled mates (markers, or the extra mates), every
    open point of a trajectory that no frame labeled is checked against every
    marker with ``min_mates`` labeled mates of its group; it fits when its
    distance to each mate is within the tolerance of the learned one and the
    marker is on no other point of the frame.

    Returns
    -------
    n_fit, n_eval : (n_traj * M,) int64
        Counts keyed ``trajectory * M + marker``.
    """
    n_t, n_k = tr.shape
    m = len(grp)
    n_traj = 0
    for t in range(n_t):
        for k in range(n_k):
            if tr[t, k] + 1 > n_traj:
                n_traj = tr[t, k] + 1
    n_fit = np.zeros(n_traj * m, dtype=np.int64)
    n_eval = np.zeros(n_traj * m, dtype=np.int64)
    n_v = len(x_grp)
    lk = np.empty(n_k, dtype=np.int64)
    uk = np.empty(n_k, dtype=np.int64)
    vv = np.empty(n_v, dtype=np.int64)
    cand = np.empty(m, dtype=np.int64)
    on_point = np.zeros(m, dtype=np.bool_)
    for t in range(n_t):
        n_l = 0
        n_u = 0
        for k in range(n_k):
            if lab[t, k] >= 0:
                lk[n_l] = k
                n_l += 1
            if open_traj[t, k] and not labeled_traj[max(tr[t, k], 0)]:
                uk[n_u] = k
                n_u += 1
        n_vv = 0
        for v in range(n_v):
            if np.isfinite(x_pts[t, v, 0]):
                vv[n_vv] = v
                n_vv += 1
        if n_l + n_vv < min_mates or n_u == 0:
            continue
        for j in range(n_l):
            on_point[lab[t, lk[j]]] = True
        n_c = 0
        for c in range(m):
            n_m = 0
            for j in range(n_l):
                q = lab[t, lk[j]]
                if grp[q] == grp[c] and q != c:
                    n_m += 1
            for j in range(n_vv):
                if x_grp[vv[j]] == grp[c]:
                    n_m += 1
            if n_m >= min_mates:
                cand[n_c] = c
                n_c += 1
        for iu in range(n_u):
            k = uk[iu]
            key0 = tr[t, k] * m
            for ic in range(n_c):
                c = cand[ic]
                n_eval[key0 + c] += 1
                if on_point[c]:
                    continue  # the marker is on another point in this frame
                fit = True
                for j in range(n_l):
                    q = lab[t, lk[j]]
                    if grp[q] != grp[c] or q == c:
                        continue
                    dx = pts[t, k, 0] - pts[t, lk[j], 0]
                    dy = pts[t, k, 1] - pts[t, lk[j], 1]
                    dz = pts[t, k, 2] - pts[t, lk[j], 2]
                    if not np.abs(np.sqrt(dx * dx + dy * dy + dz * dz) - mean[c, q]) <= tol[c, q]:
                        fit = False
                        break
                if fit:
                    for j in range(n_vv):
                        v = vv[j]
                        if x_grp[v] != grp[c]:
                            continue
                        dx = pts[t, k, 0] - x_pts[t, v, 0]
                        dy = pts[t, k, 1] - x_pts[t, v, 1]
                        dz = pts[t, k, 2] - x_pts[t, v, 2]
                        if not np.abs(np.sqrt(dx * dx + dy * dy + dz * dz) - x_mean[c, v]) <= x_tol[c, v]:
                            fit = False
                            break
                if fit:
                    n_fit[key0 + c] += 1
        for j in range(n_l):
            on_point[lab[t, lk[j]]] = False
    return n_fit, n_eval


def _trial_arrays(points, trajectory, labels, marker_group):
    """The arrays of a naming step, checked: points (T, K, 3), trajectory and labels (T, K), groups (M,)."""
    pts = np.asarray(points, dtype=np.float64)
    tr = np.asarray(trajectory, dtype=np.int64)
    lab = np.asarray(labels, dtype=np.int64)
    if tr.shape != lab.shape or pts.shape != tr.shape + (3,):
        raise TrajectoryError(f"points, trajectory, labels: expected shapes (T, K, 3), (T, K), (T, K), "
                              f"got {pts.shape}, {tr.shape}, {lab.shape}")
    return pts, tr, lab, np.asarray(marker_group, dtype=np.int64)


def _named(tr, lab, name, m):
    """``lab`` with each unlabeled point of trajectory i named ``name[i]`` (-1: left alone), but one
    point per marker and frame: not where the marker is already on a point, and neither of two
    trajectories named alike in a frame."""
    out = lab.copy()
    t_i, k_i = np.nonzero((tr >= 0) & (lab < 0))
    new = name[tr[t_i, k_i]]
    has = new >= 0
    t_i, k_i, new = t_i[has], k_i[has], new[has]
    key = t_i * m + new
    lt, lk = np.nonzero(lab >= 0)
    uniq, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    single = (cnt[inv.reshape(-1)] == 1) & ~np.isin(key, lt * m + lab[lt, lk])
    out[t_i[single], k_i[single]] = new[single]
    return out


def _turn_onto(u, v):
    """(B, 3, 3) smallest rotations taking the directions ``u`` onto ``v`` (B, 3); NaN where they are
    near opposite (no unique smallest rotation)."""
    u = u / np.linalg.norm(u, axis=1, keepdims=True)
    v = v / np.linalg.norm(v, axis=1, keepdims=True)
    # np.cross's own products and differences, without its generic axis handling (the same bits)
    k = np.empty_like(u)
    k[:, 0] = u[:, 1] * v[:, 2] - u[:, 2] * v[:, 1]
    k[:, 1] = u[:, 2] * v[:, 0] - u[:, 0] * v[:, 2]
    k[:, 2] = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
    c = np.einsum("bi,bi->b", u, v)
    kx = np.zeros((len(u), 3, 3))
    kx[:, 0, 1], kx[:, 0, 2], kx[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    kx -= kx.transpose(0, 2, 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.eye(3) + kx + kx @ kx / (1.0 + c)[:, None, None]
    r[c < -0.9] = np.nan
    return r


def group_poses(points, labels, marker_group, positions, *, gate_mm: float = 10.0, reuse=None) -> dict:
    """Per rigid group, its pose in every frame where 3 or more of its markers are labeled.

    The pose is fitted to the labeled markers (:func:`labeler.rigid.rigid_poses`) and kept
    where every one of them lies within ``gate_mm`` of it; NaN elsewhere. Only groups of 3
    or more markers with finite model positions are posed.

    Parameters
    ----------
    points : (T, K, 3) float64, mm
    labels : (T, K) int64
        Marker of each point, -1 unlabeled.
    marker_group : (M,) int64
    positions : (M, 3) float64, mm
        Each marker in its group's frame.
    gate_mm : float
    reuse : (dict, (T, K) int64), optional
        The result for the same points, positions and gate with other labels, and those
        labels: a group none of whose markers changed points keeps its entry (the same
        arrays, fitted once).

    Returns
    -------
    dict of int -> (members (n,), seen (T, n, 3), labeled (T, n) bool, rotation (T, 3, 3), shift (T, 3))
        ``seen`` the labeled points (NaN where unlabeled), in group order. Shared with
        ``reuse``: read them, do not change them.
    """
    pts, lab, grp, model_all = points, labels, marker_group, positions
    n_t = len(lab)
    groups = np.unique(grp).tolist()
    changed = None
    if reuse is not None:
        old, old_lab = reuse
        diff = lab != old_lab
        moved = np.zeros(len(grp) + 1, dtype=bool)  # markers that gained or lost a point (index -1: none)
        moved[lab[diff]] = True
        moved[old_lab[diff]] = True
        changed = set(grp[moved[:-1]].tolist())
    out = {}
    seen = None
    for g in groups:
        if changed is not None and g not in changed:
            if g in old:
                out[g] = old[g]
            continue
        mem = np.flatnonzero(grp == g)
        model = model_all[mem]
        if len(mem) < 3 or not np.all(np.isfinite(model)):
            continue
        if seen is None:
            t_l, k_l = np.nonzero(lab >= 0)
            seen = np.full((n_t, len(grp), 3), np.nan)
            seen[t_l, lab[t_l, k_l]] = pts[t_l, k_l]
        x = seen[:, mem]
        w = np.isfinite(x[..., 0])
        rot = np.full((n_t, 3, 3), np.nan)
        shift = np.full((n_t, 3), np.nan)
        full = np.flatnonzero(w.sum(axis=1) >= 3)
        if len(full):
            r, s = rigid_poses(model, np.where(w[full, :, None], x[full], 0.0), w[full].astype(np.float64))
            miss = np.linalg.norm(model @ r.transpose(0, 2, 1) + s[:, None] - x[full], axis=2)
            good = np.all((miss <= gate_mm) | ~w[full], axis=1)
            rot[full[good]], shift[full[good]] = r[good], s[good]
        out[g] = (mem, x, w, rot, shift)
    return out


def joint_mates(points, labels, marker_group, positions, group_parent, joint_in_parent, joint_in_group, *,
                gate_mm: float = 10.0, poses=None):
    """Joint centres placed by posed groups: mates for :func:`label_by_group_distances` (``extra``).

    Where a group is posed by 3 or more labeled markers (within ``gate_mm``
    of the fitted pose), the centre of each joint it shares with a
    neighbour (its parent or a child) is placed in the world; that point is
    at a fixed distance from each marker of the neighbour, as a labeled
    marker of the neighbour would be. A group that shows 1 or 2 markers
    then still has mates.

    Parameters
    ----------
    points : (T, K, 3) float, mm
    labels : (T, K) int
        Agreed labels, -1 unlabeled.
    marker_group : (M,) int
    positions : (M, 3) float, mm
        Each marker in its group's frame.
    group_parent : (G,) int
        Parent group of each group, -1 for none.
    joint_in_parent, joint_in_group : (G, 3) float, mm
        Centre of each group's joint with its parent in the parent's and in
        the group's frame (NaN unknown: no mate).
    gate_mm : float
    poses : dict, optional
        :func:`group_poses` of these points, labels, positions and gate, when already at hand.

    Returns
    -------
    points : (T, V, 3) float64, mm
        NaN where the placing group is not posed.
    group : (V,) int64
        The group each joint centre is a mate of.
    distance_mean : (M, V) float64, mm
        Distance of each marker of that group from it (NaN for other markers).
    joint : (V,) int64
        The group whose joint with its parent each one is.
    """
    pts = np.asarray(points, dtype=np.float64)
    lab = np.asarray(labels, dtype=np.int64)
    grp = np.asarray(marker_group, dtype=np.int64)
    pos = np.asarray(positions, dtype=np.float64)
    parent = np.asarray(group_parent, dtype=np.int64)
    jp = np.asarray(joint_in_parent, dtype=np.float64)
    jg = np.asarray(joint_in_group, dtype=np.float64)
    m, n_g = len(grp), len(parent)
    if pts.shape != lab.shape + (3,) or pos.shape != (m, 3) or jp.shape != (n_g, 3) or jg.shape != (n_g, 3):
        raise TrajectoryError(f"joint_mates: expected points (T, K, 3), labels (T, K), positions ({m}, 3), "
                              f"joints ({n_g}, 3), got {pts.shape}, {lab.shape}, {pos.shape}, {jp.shape}, "
                              f"{jg.shape}")
    gate_mm = _positive("gate_mm", gate_mm)
    if poses is None:
        poses = group_poses(pts, lab, grp, pos, gate_mm=gate_mm)
    poses = {g: (rot, shift) for g, (_, _, _, rot, shift) in poses.items()}
    where, owner, joint, dist = [], [], [], []
    for c in range(n_g):
        p = int(parent[c])
        if p < 0 or not (np.all(np.isfinite(jp[c])) and np.all(np.isfinite(jg[c]))):
            continue
        # placed by the parent, a mate of the child's markers; placed by the child, of the parent's
        for placer, mate, in_placer, in_mate in ((p, c, jp[c], jg[c]), (c, p, jg[c], jp[c])):
            if placer not in poses or not np.any(grp == mate):
                continue
            rot, shift = poses[placer]
            where.append(np.einsum("tij,j->ti", rot, in_placer) + shift)
            owner.append(mate)
            joint.append(c)
            dist.append(np.where(grp == mate, np.linalg.norm(pos - in_mate, axis=1), np.nan))
    n_v = len(owner)
    return (np.stack(where, axis=1) if n_v else np.full((len(lab), 0, 3), np.nan),
            np.asarray(owner, dtype=np.int64), np.stack(dist, axis=1) if n_v else np.zeros((m, 0)),
            np.asarray(joint, dtype=np.int64))


def _edge_votes(pts, tr, open_pt, pred, edge_frames, gate_mm, separation, separation_mm):
    """(trajectory, marker) votes of open trajectories whose ends, extrapolated at constant velocity
    1 to ``edge_frames`` frames beyond them, land on a hidden marker's predicted place there."""
    t_o, k_o = np.nonzero(open_pt)
    ids = tr[t_o, k_o]
    o = np.lexsort((t_o, ids))
    t_o, k_o, ids = t_o[o], k_o[o], ids[o]
    starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]])
    ends = np.r_[starts[1:], len(ids)] - 1
    return _edge_votes_loop(pts, pred, t_o, k_o, ids, starts, ends, int(edge_frames), float(gate_mm),
                            float(separation), float(separation_mm))


@njit(cache=True, nogil=True)
def _edge_votes_loop(pts, pred, t_o, k_o, ids, starts, ends, edge_frames, gate_mm, separation, separation_mm):
    """The trajectory loop of :func:`_edge_votes` over the open points sorted by (trajectory, frame)."""
    n_t, n_m = pred.shape[0], pred.shape[1]
    n_out = 2 * len(starts) * max(edge_frames, 1)
    out_id = np.empty(n_out, dtype=np.int64)
    out_m = np.empty(n_out, dtype=np.int64)
    n = 0
    x0 = np.empty(3)
    v = np.empty(3)
    for s_i in range(len(starts)):
        a, b = starts[s_i], ends[s_i]
        for side in range(2):  # the first frame looking back, the last forward
            if side == 0:
                at, nxt, step = a, a + 1, -1
            else:
                at, nxt, step = b, b - 1, 1
            t0 = t_o[at]
            for c in range(3):
                x0[c] = pts[t0, k_o[at], c]
            if a != b and abs(t_o[nxt] - t0) == 1:
                for c in range(3):
                    v[c] = x0[c] - pts[t_o[nxt], k_o[nxt], c]  # per frame, outwards
                reach = edge_frames
            else:
                for c in range(3):
                    v[c] = 0.0
                reach = 1
            for j in range(1, reach + 1):
                f = t0 + step * j
                if not (0 <= f < n_t):
                    break
                best, second, i_best = np.inf, np.inf, -1
                for q in range(n_m):
                    if not np.isfinite(pred[f, q, 0]):
                        continue
                    dx = pred[f, q, 0] - (x0[0] + j * v[0])
                    dy = pred[f, q, 1] - (x0[1] + j * v[1])
                    dz = pred[f, q, 2] - (x0[2] + j * v[2])
                    dq = np.sqrt(dx * dx + dy * dy + dz * dz)
                    if dq < best:
                        second = best
                        best = dq
                        i_best = q
                    elif dq < second:
                        second = dq
                if i_best < 0:
                    continue
                if best <= gate_mm and second >= max(separation * best, best + separation_mm):
                    out_id[n] = ids[at]
                    out_m[n] = i_best
                    n += 1
    return out_id[:n], out_m[:n]


def label_by_group_pose(points, trajectory, labels, marker_group, positions, *, gate_mm: float = 10.0,
                        reference_frames: int = 10, edge_frames: int = 3, separation: float = 2.0,
                        separation_mm: float = 5.0, reuse=None) -> np.ndarray:
    """Name unlabeled trajectories that sit where their group's pose puts a hidden marker.

    In each frame, a rigid group with 3 or more labeled markers has its pose
    fitted to them (:func:`labeler.rigid.rigid_poses`); with 2, the pose of
    the nearest frame (at most ``reference_frames`` away) that had 3 or more,
    turned the least that brings its two markers' direction onto theirs and
    moved onto their midpoint. That pose predicts where the group's other
    markers are. An unlabeled point within ``gate_mm`` of a prediction, with
    every other point at least ``max(separation * d, d + separation_mm)``
    from it, and no other prediction that near, votes for that marker. So
    does a trajectory that starts (or ends) within ``edge_frames`` of a
    frame where a marker is hidden and predicted, when its constant-velocity
    extrapolation (from its first two frames; only 1 frame from a
    trajectory seen once) lands that near the prediction, and no other
    prediction does: a marker that reappears while the rest of its group is
    hidden. A trajectory still unlabeled everywhere whose votes all name one
    marker is given it in all its frames (one point per marker and frame). A
    pose that misses one of its own labeled markers by more than ``gate_mm``
    predicts nothing.

    Parameters
    ----------
    points : (T, K, 3) float, mm
    trajectory : (T, K) int
        Trajectory of each point, -1 for absent rows.
    labels : (T, K) int
        Agreed labels, -1 unlabeled.
    marker_group : (M,) int
    positions : (M, 3) float, mm
        Each marker in its group's frame (NaN for groups of fewer than 3).
    gate_mm, separation, separation_mm : float
    reference_frames, edge_frames : int
    reuse : (dict, (T, K) int64), optional
        :func:`group_poses` of these points and positions with this gate for other labels,
        and those labels (the groups whose points did not change are not fitted again).

    Returns
    -------
    (T, K) int64
        ``labels`` with the trajectories so named.

    Examples
    --------
    >>> import numpy as np
    >>> model = np.array([[0., 0, 0], [100, 0, 0], [0, 70, 0], [30, 20, 90]])
    >>> pts = np.stack([model + [5.0 * t, 0, 0] for t in range(4)])
    >>> agreed = np.tile([0, 1, 2, -1], (4, 1))                  # marker 3 never found
    >>> agreed[2:, 2] = -1                                       # marker 2 lost in frames 2 and 3
    >>> out = label_by_group_pose(pts, np.tile(np.arange(4), (4, 1)), agreed, np.zeros(4, int), model)
    >>> out[:, 3].tolist()
    [3, 3, 3, 3]
    """
    pts, tr, lab, grp = _trial_arrays(points, trajectory, labels, marker_group)
    m = len(grp)
    model_all = np.asarray(positions, dtype=np.float64)
    if model_all.shape != (m, 3):
        raise TrajectoryError(f"positions: expected shape ({m}, 3), got {model_all.shape}")
    gate_mm = _positive("gate_mm", gate_mm)
    separation = _positive("separation", separation)
    separation_mm = _positive("separation_mm", separation_mm)
    if isinstance(reference_frames, bool) or not isinstance(reference_frames, (int, np.integer)) \
            or reference_frames < 0:
        raise TrajectoryError(f"reference_frames: expected a non-negative integer, got {reference_frames!r}")
    if isinstance(edge_frames, bool) or not isinstance(edge_frames, (int, np.integer)) or edge_frames < 0:
        raise TrajectoryError(f"edge_frames: expected a non-negative integer, got {edge_frames!r}")
    n_t, n_k = tr.shape
    if m == 0 or n_t == 0 or not ((tr >= 0) & (lab < 0)).any():
        return lab.copy()
    n_traj = int(tr.max()) + 1
    labeled_traj = np.zeros(n_traj, dtype=bool)
    labeled_traj[tr[(tr >= 0) & (lab >= 0)]] = True
    open_pt = (tr >= 0) & (lab < 0) & ~labeled_traj[np.maximum(tr, 0)]
    if not open_pt.any():
        return lab.copy()
    pred = np.full((n_t, m, 3), np.nan)  # where each hidden marker of a posed group is predicted
    for g, (mem, x, w, rot, shift) in group_poses(pts, lab, grp, model_all, gate_mm=gate_mm, reuse=reuse).items():
        rot, shift = rot.copy(), shift.copy()  # completed below with the poses of 2-marker frames
        model = model_all[mem]
        n_seen = w.sum(axis=1)
        full = np.flatnonzero(np.isfinite(shift[:, 0]))
        pair = np.flatnonzero(n_seen == 2)
        if len(full) and len(pair) and reference_frames > 0:
            near = full[np.clip(np.searchsorted(full, pair), 0, len(full) - 1)]
            before = full[np.clip(np.searchsorted(full, pair) - 1, 0, len(full) - 1)]
            ref = np.where(np.abs(before - pair) < np.abs(near - pair), before, near)
            ok = np.abs(ref - pair) <= reference_frames
            pair, ref = pair[ok], ref[ok]
            two = np.argsort(~w[pair], axis=1, kind="stable")[:, :2]  # the two labeled members
            a = np.take_along_axis(model[None].repeat(len(pair), 0), two[..., None], axis=1)  # (P, 2, 3)
            b = np.take_along_axis(x[pair], two[..., None], axis=1)
            la, lb = np.linalg.norm(a[:, 1] - a[:, 0], axis=1), np.linalg.norm(b[:, 1] - b[:, 0], axis=1)
            turn = _turn_onto(np.einsum("pij,pj->pi", rot[ref], a[:, 1] - a[:, 0]), b[:, 1] - b[:, 0])
            r = turn @ rot[ref]
            s = b.mean(axis=1) - np.einsum("pij,pj->pi", r, a.mean(axis=1))
            ok = (np.abs(la - lb) <= gate_mm) & np.all(np.isfinite(r), axis=(1, 2))
            rot[pair[ok]], shift[pair[ok]] = r[ok], s[ok]
        posed = np.all(np.isfinite(shift), axis=1)
        p = model @ rot[posed].transpose(0, 2, 1) + shift[posed][:, None]  # (P, n, 3)
        p[w[posed]] = np.nan  # only the hidden markers are predicted
        pred[np.ix_(np.flatnonzero(posed), mem)] = p
    frames = np.flatnonzero(np.isfinite(pred[:, :, 0]).any(axis=1) & open_pt.any(axis=1))
    votes_t, votes_k, votes_m = _pose_votes(pred, pts, open_pt, frames, gate_mm, separation, separation_mm)
    vid = [tr[votes_t, votes_k]]
    vm = [votes_m]
    if edge_frames:
        e_id, e_m = _edge_votes(pts, tr, open_pt, pred, int(edge_frames), gate_mm, separation, separation_mm)
        vid.append(e_id)
        vm.append(e_m)
    vid = np.concatenate(vid) if vid else np.zeros(0, dtype=np.int64)
    vm = np.concatenate(vm) if vm else np.zeros(0, dtype=np.int64)
    if not len(vid):
        return lab.copy()
    name = np.full(n_traj, -1, dtype=np.int64)
    lo = np.full(n_traj, m, dtype=np.int64)
    hi = np.full(n_traj, -1, dtype=np.int64)
    np.minimum.at(lo, vid, vm)
    np.maximum.at(hi, vid, vm)
    one = (hi >= 0) & (lo == hi)  # every vote of the trajectory names one marker
    name[one] = hi[one]
    return _named(tr, lab, name, m)


@njit(cache=True, nogil=True)
def _pose_votes(pred, pts, open_pt, frames, gate_mm, separation, separation_mm):
    """The in-frame votes of :func:`label_by_group_pose` (compiled): (frame, point, marker) of each.

    In each of ``frames``, each predicted marker's nearest finite point votes for it when it is
    within ``gate_mm``, open, and clear of every other point and every other prediction.
    """
    m = pred.shape[1]
    n_k = pts.shape[1]
    cap = 16
    vt = np.empty(cap, np.int64)
    vk = np.empty(cap, np.int64)
    vm = np.empty(cap, np.int64)
    n_v = 0
    pm = np.empty(m, np.int64)
    ok_k = np.empty(n_k, np.int64)
    for t in frames:
        n_p = 0
        for q in range(m):
            if np.isfinite(pred[t, q, 0]):
                pm[n_p] = q
                n_p += 1
        n_o = 0
        for q in range(n_k):
            if np.isfinite(pts[t, q, 0]) and np.isfinite(pts[t, q, 1]) and np.isfinite(pts[t, q, 2]):
                ok_k[n_o] = q
                n_o += 1
        if n_p == 0 or n_o == 0:
            continue
        d = np.empty((n_p, n_o))
        for a in range(n_p):
            for b in range(n_o):
                dx = pred[t, pm[a], 0] - pts[t, ok_k[b], 0]
                dy = pred[t, pm[a], 1] - pts[t, ok_k[b], 1]
                dz = pred[t, pm[a], 2] - pts[t, ok_k[b], 2]
                d[a, b] = np.sqrt(dx * dx + dy * dy + dz * dz)
        best = np.empty(n_p, np.int64)
        for a in range(n_p):
            bb = 0
            for b in range(1, n_o):
                if d[a, b] < d[a, bb]:
                    bb = b
            best[a] = bb
        for a in range(n_p):
            dd = d[a, best[a]]
            second_pt = np.inf  # the next point from the prediction
            for b in range(n_o):
                if b != best[a] and d[a, b] < second_pt:
                    second_pt = d[a, b]
            second_pred = np.inf  # the next prediction from the point
            for q in range(n_p):
                if q != a and d[q, best[a]] < second_pred:
                    second_pred = d[q, best[a]]
            clear = max(separation * dd, dd + separation_mm)
            if dd <= gate_mm and second_pt >= clear and second_pred >= clear and open_pt[t, ok_k[best[a]]]:
                if n_v == cap:
                    cap *= 2
                    vt2, vk2, vm2 = np.empty(cap, np.int64), np.empty(cap, np.int64), np.empty(cap, np.int64)
                    vt2[:n_v], vk2[:n_v], vm2[:n_v] = vt[:n_v], vk[:n_v], vm[:n_v]
                    vt, vk, vm = vt2, vk2, vm2
                vt[n_v], vk[n_v], vm[n_v] = t, ok_k[best[a]], pm[a]
                n_v += 1
    return vt[:n_v], vk[:n_v], vm[:n_v]


def _overlapped(frame, tid, agreed, votes):
    """Trajectories whose agreed label another, better supported trajectory holds in a frame they
    share (both, on a tie for the best)."""
    lab = agreed[tid]
    has = lab >= 0
    f, tr, la = frame[has], tid[has], lab[has]
    if len(f) < 2:
        return np.zeros(0, dtype=np.int64)
    o = np.lexsort((-votes[tr], la, f))
    f, tr, la, v = f[o], tr[o], la[o], votes[tr[o]]
    same = (f[1:] == f[:-1]) & (la[1:] == la[:-1])  # entry i+1 claims what entry i claims
    head = np.r_[True, ~same]
    tied_head = head & np.r_[same & (v[1:] == v[:-1]), False]
    return np.unique(tr[~head | tied_head])


def consensus_labels(trajectory, labels, *, weights=None, min_share: float = 0.5, min_support: float = 0.0,
                     exclusive: bool = False):
    """Labels agreed along each trajectory, one point per marker and frame.

    Parameters
    ----------
    trajectory : (T, K) int
        Trajectory of each point (:func:`link_points`), -1 for absent rows.
    labels : (T, K) int
        Each frame's own labels (marker index, -1 unlabeled).
    weights : (T, K) float, optional
        Weight of each frame's vote (e.g. the labeler's confidence); default 1.
    min_share : float in [0.5, 1)
        A trajectory gets a marker's label when more than this share of its
        labeled frames' weight gave it that label; otherwise none.
    min_support : float
        ... and when those frames weigh at least this much together.
    exclusive : bool
        A marker is one point: a trajectory whose agreed label a better
        supported trajectory also holds, in a frame where both are seen,
        loses that label in every frame (on a tie both lose it) and takes its
        best remaining label if that one meets ``min_share`` (of its votes for
        labels it can still have) and ``min_support``; repeated until no two
        trajectories seen together share a label. ``False``: only the frames they share lose it.

    Returns
    -------
    labels : (T, K) int64
        The agreed labels (-1 unlabeled).
    support : (T, K) float64
        Weight backing each label (of the agreeing frames of its trajectory);
        0 where unlabeled.

    Examples
    --------
    >>> import numpy as np
    >>> traj = np.array([[0, 1], [0, 1], [0, 1]])
    >>> own = np.array([[3, 4], [-1, -1], [3, 5]])
    >>> consensus_labels(traj, own)[0].tolist()
    [[3, -1], [3, -1], [3, -1]]
    """
    tr = np.asarray(trajectory, dtype=np.int64)
    lab = np.asarray(labels, dtype=np.int64)
    if tr.ndim != 2:
        raise TrajectoryError(f"trajectory: expected shape (T, K), got {tr.shape}")
    if tr.shape != lab.shape:
        raise TrajectoryError(f"labels: expected the shape of trajectory {tr.shape}, got {lab.shape}")
    share = float(min_share)
    if not 0.5 <= share < 1.0:
        raise TrajectoryError(f"min_share: expected a number in [0.5, 1), got {min_share!r}")
    out = np.full(lab.shape, -1, dtype=np.int64)
    support = np.zeros(lab.shape)
    t_i, k_i = np.nonzero(tr >= 0)
    if len(t_i) == 0:
        return out, support
    tid, own = tr[t_i, k_i], lab[t_i, k_i]
    if weights is None:
        wt = np.ones(len(tid))
    else:
        wv = np.asarray(weights, dtype=np.float64)
        if wv.shape != tr.shape:
            raise TrajectoryError(f"weights: expected the shape of trajectory {tr.shape}, got {wv.shape}")
        wt = np.where(np.isfinite(wv[t_i, k_i]), np.maximum(wv[t_i, k_i], 0.0), 0.0)
    n_traj = int(tid.max()) + 1
    m = int(max(own.max(), 0)) + 1
    voted = own >= 0
    key, inv = np.unique(tid[voted] * m + own[voted], return_inverse=True)
    counts = np.bincount(inv.reshape(-1), weights=wt[voted], minlength=len(key))
    kt, kl = key // m, key % m
    refuted = np.zeros(len(key), dtype=bool)
    for _ in range(len(key) + 1 if exclusive else 1):  # each round refutes a label or ends it
        total = np.bincount(kt, weights=np.where(refuted, 0.0, counts), minlength=n_traj)
        order = np.lexsort((-counts, refuted, kt))  # per trajectory: unrefuted labels first, most votes first
        first = order[np.r_[True, kt[order][1:] != kt[order][:-1]]] if len(order) else order
        agreed = np.full(n_traj, -1, dtype=np.int64)
        votes = np.zeros(n_traj)
        ok = ~refuted[first] & (counts[first] > share * total[kt[first]]) & (counts[first] >= float(min_support))
        agreed[kt[first][ok]] = kl[first][ok]
        votes[kt[first][ok]] = counts[first][ok]
        if not exclusive:
            break
        lost = _overlapped(t_i, tid, agreed, votes)
        if not len(lost):
            break
        refuted[np.searchsorted(key, lost * m + agreed[lost])] = True
    lab_p = agreed[tid]
    sup_p = votes[tid]
    # one point per (frame, marker): the best supported; a tie for the best gives it to neither
    has = lab_p >= 0
    ti, ki, li, si = t_i[has], k_i[has], lab_p[has], sup_p[has]
    o = np.lexsort((-si, li, ti))
    ti, ki, li, si = ti[o], ki[o], li[o], si[o]
    head = np.r_[True, (ti[1:] != ti[:-1]) | (li[1:] != li[:-1])]
    nxt_same = np.r_[~head[1:], False]
    tied = nxt_same & (np.r_[si[1:], -1.0] == si)
    win = head & ~tied
    out[ti[win], ki[win]] = li[win]
    support[ti[win], ki[win]] = si[win]
    return out, support
