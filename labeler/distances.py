"""Distance tables and the vectorised triangle (side-side-side) search.

Two halves:

- per marker set, precomputed once (:func:`build_triangle_table`): every
  triangle of every rigid group (3 or more markers), ordered within its group
  by distinctiveness against all other triangles of the set, with the
  (s, t, u) coordinates of the group's further vertices in the triangle's
  frame ``D - A = s p + t q + u (p x q)``;
- per frame (:func:`frame_table`, :func:`triangle_candidates`): the distance
  table of the observed points and, for many (group, triangle) tasks at once,
  every congruent triple of points with its further vertices confirmed by
  distance and by the sign of u (mirror images rejected).

These are internal building blocks of :mod:`labeler.search`; the arrays are
plain numpy so that the fast path has no Python loop over points.
"""
from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np
from scipy.spatial.distance import cdist

from labeler.markerset import MarkerSet

__all__ = ["TriangleTable", "FrameTable", "build_triangle_table", "frame_table", "triangle_candidates"]


@dataclass(frozen=True, eq=False)
class TriangleTable:
    """All triangles of the rigid groups of a marker set (N triangles, O = max further vertices).

    Attributes
    ----------
    group : (N,) int64
        Group of each triangle.
    markers : (N, 3) int64
        Marker indices (a, b, c); ab is the side searched in the pair list.
    length : (N, 3) float64, mm
        Model lengths of ab, ac, bc.
    tol : (N, 3) float64, mm
        Tolerances of those sides.
    other : (N, O) int64
        Further vertices of the group (-1 padding).
    stu : (N, O, 3) float64
        (s, t, u) of each further vertex in the frame (p, q, p x q) of the triangle.
    other_length, other_tol : (N, O, 3) float64, mm
        Model distance (and tolerance) of each further vertex to a, b, c.
    gate : (N, O) float64, mm
        Largest distance from the predicted position that still confirms:
        the larger of ``gate_min`` and half the distance to the mirror image.
    gate_min : (N, O) float64, mm
        ``gate_scale`` times the vertex's largest distance tolerance to a, b, c.
    mirror_gap : (N, O) float64, mm
        Distance between the prediction and its mirror image, ``2 |u| |p x q|``.
    group_order : tuple of (n_g,) int64 arrays
        Per group, its triangles best (most distinctive) first; empty for
        groups of fewer than 3 markers.
    """

    group: np.ndarray
    markers: np.ndarray
    length: np.ndarray
    tol: np.ndarray
    other: np.ndarray
    stu: np.ndarray
    other_length: np.ndarray
    other_tol: np.ndarray
    gate: np.ndarray
    gate_min: np.ndarray
    mirror_gap: np.ndarray
    group_order: tuple


def _expand_ranges(starts: np.ndarray, counts: np.ndarray, total: int) -> np.ndarray:
    """Indices ``starts[r] .. starts[r] + counts[r] - 1`` of every range r, concatenated (total,).

    >>> _expand_ranges(np.array([5, 0]), np.array([2, 3]), 5).tolist()
    [5, 6, 0, 1, 2]
    """
    return np.repeat(starts - np.cumsum(counts) + counts, counts) + np.arange(total)


def _triangle_frame(a, b, c):
    p, q = b - a, c - a
    return np.stack([p, q, np.cross(p, q)], axis=-1)  # columns p, q, n


def build_triangle_table(ms: MarkerSet, tol: np.ndarray, *, gate_scale: float = 2.0) -> TriangleTable:
    """Precompute every triangle of every rigid group, ordered by distinctiveness.

    Parameters
    ----------
    ms : MarkerSet
    tol : (M, M) float64, mm
        Pair tolerances (finite within groups).
    gate_scale : float
        Confirmation gate of a predicted vertex, in units of its largest
        distance tolerance to the triangle.

    Returns
    -------
    TriangleTable
        Distinctiveness of a triangle: how many other triangles of the set are
        congruent to it within tolerance (fewer first), then whether it is
        near-isosceles (an orientation that a distance table cannot fix), then
        its nearest congruence gap (larger first), then its shape quality
        (near-degenerate triangles give an unstable frame, last).
    """
    pos = ms.positions
    d = ms.distance_mean
    rows = []
    for g in range(ms.n_groups):
        mem = ms.group_members(g)
        if len(mem) < 3:
            continue
        for tri in combinations(mem.tolist(), 3):
            rows.append((g, tri))
    n_tri = len(rows)
    o_max = max([len(ms.group_members(g)) - 3 for g in range(ms.n_groups)] + [0])
    group = np.array([r[0] for r in rows], dtype=np.int64)
    markers = np.zeros((n_tri, 3), dtype=np.int64)
    other = np.full((n_tri, max(o_max, 1)), -1, dtype=np.int64)
    stu = np.zeros((n_tri, max(o_max, 1), 3))
    if n_tri == 0:
        z = np.zeros((0, 3))
        e = other[:0] * 1.0
        return TriangleTable(group, markers, z, z, other[:0], stu[:0], stu[:0], stu[:0], e, e, e,
                             tuple(np.zeros(0, np.int64) for _ in range(ms.n_groups)))
    # all-pairs distances of the set (within groups known) for the side choice
    all_d = d[np.isfinite(d) & (d > 0)]
    sorted_sides = np.zeros((n_tri, 3))
    sorted_tol = np.zeros((n_tri, 3))
    quality = np.zeros(n_tri)
    iso_gap = np.zeros(n_tri)
    for r, (g, tri) in enumerate(rows):
        i, j, k = tri
        sides = {(i, j): d[i, j], (i, k): d[i, k], (j, k): d[j, k]}
        # search side ab: the length least common among the set's distances
        commonness = {e: np.sum(np.abs(all_d - L) < tol[e]) for e, L in sides.items()}
        ab = min(sides, key=lambda e: (commonness[e], -sides[e]))
        c = ({i, j, k} - set(ab)).pop()
        a, b = ab
        markers[r] = (a, b, c)
        lens = np.array([d[i, j], d[i, k], d[j, k]])
        tols = np.array([tol[i, j], tol[i, k], tol[j, k]])
        o = np.argsort(lens)
        sorted_sides[r], sorted_tol[r] = lens[o], tols[o]
        iso_gap[r] = np.min(np.diff(lens[o]) / np.maximum(tols[o][1:], tols[o][:-1]))
        s = (lens.sum()) / 2
        area = np.sqrt(max(s * (s - lens[0]) * (s - lens[1]) * (s - lens[2]), 0.0))
        quality[r] = area / max(lens.max() ** 2, 1e-12)
        mem = ms.group_members(g)
        rest = [m for m in mem.tolist() if m not in tri]
        frame = _triangle_frame(pos[a], pos[b], pos[c])
        frame_inv = np.linalg.pinv(frame)
        for oi, m in enumerate(rest):
            other[r, oi] = m
            stu[r, oi] = frame_inv @ (pos[m] - pos[a])
    # congruence counts among all triangles (sorted sides, within the larger tolerance)
    diff = np.abs(sorted_sides[:, None, :] - sorted_sides[None, :, :]) / np.maximum(
        sorted_tol[:, None, :], sorted_tol[None, :, :]
    )
    gap = diff.max(axis=2)
    np.fill_diagonal(gap, np.inf)
    n_congruent = np.sum(gap < 1.0, axis=1)
    nearest_gap = gap.min(axis=1) if n_tri > 1 else np.full(n_tri, np.inf)
    length = np.stack([d[markers[:, 0], markers[:, 1]], d[markers[:, 0], markers[:, 2]], d[markers[:, 1], markers[:, 2]]], 1)
    tol3 = np.stack([tol[markers[:, 0], markers[:, 1]], tol[markers[:, 0], markers[:, 2]], tol[markers[:, 1], markers[:, 2]]], 1)
    valid = other >= 0
    oth = np.where(valid, other, 0)
    other_length = np.stack([d[oth, markers[:, [v]]] for v in range(3)], axis=-1)
    other_tol = np.stack([tol[oth, markers[:, [v]]] for v in range(3)], axis=-1)
    other_length[~valid] = np.nan
    other_tol[~valid] = np.nan
    gate_min = np.where(valid, gate_scale * np.nanmax(np.where(valid[..., None], other_tol, 0.0), axis=-1), np.nan)
    normals = np.cross(pos[markers[:, 1]] - pos[markers[:, 0]], pos[markers[:, 2]] - pos[markers[:, 0]])
    mirror_gap = np.where(valid, 2 * np.abs(stu[..., 2]) * np.linalg.norm(normals, axis=1)[:, None], np.nan)
    # the distances already put a confirming point near the prediction or near its mirror image:
    # the gate only has to tell the two apart, so it reaches half-way to the mirror
    gate = np.fmax(gate_min, 0.5 * mirror_gap)
    order = []
    for g in range(ms.n_groups):
        idx = np.flatnonzero(group == g)
        key = np.lexsort((-quality[idx], -np.minimum(nearest_gap[idx], 1e6), iso_gap[idx] < 1.0, quality[idx] < 0.05,
                          n_congruent[idx]))
        order.append(idx[key].astype(np.int64))
    return TriangleTable(group, markers, length, tol3, other, stu, other_length, other_tol, gate, gate_min,
                         mirror_gap, tuple(order))


@dataclass(frozen=True, eq=False)
class FrameTable:
    """The distance table of one frame's usable points.

    Attributes
    ----------
    x : (K', 3) float64, mm
        Finite, de-duplicated points.
    index : (K',) int64
        Row of each in the caller's (K, 3) array.
    d : (K', K') float64, mm
        Distance table.
    pair_d : (P,) float64
        Upper-triangle distances, ascending (empty for frames of many points,
        which use ``row_key`` instead).
    pair_i, pair_j : (P,) int64
        The two points of each of those distances.
    row_key, row_order : (K' * K',) float64 and int64, or None
        For frames of many points (more than ``ROW_SORT_MIN_POINTS``): each
        row of the table sorted, offset by ``row * row_big`` and flattened,
        with the column of each entry, so that the points at a given distance
        from a given point are found by binary search instead of a full row scan.
    """

    x: np.ndarray
    index: np.ndarray
    d: np.ndarray
    pair_d: np.ndarray
    pair_i: np.ndarray
    pair_j: np.ndarray
    row_key: np.ndarray | None = None
    row_order: np.ndarray | None = None
    row_big: float = 0.0


_TRIU_CACHE: dict[int, tuple[np.ndarray, np.ndarray]] = {}

ROW_SORT_MIN_POINTS = 80
"""Frames with more points than this get row-sorted tables (binary search for the third vertex)."""


def _triu(k: int):
    t = _TRIU_CACHE.get(k)
    if t is None:
        t = np.triu_indices(k, 1)
        if len(_TRIU_CACHE) < 64:
            _TRIU_CACHE[k] = t
    return t


def frame_table(points: np.ndarray, *, duplicate_mm: float = 0.5) -> FrameTable:
    """Distance table of a frame: drop non-finite rows, merge duplicates.

    Parameters
    ----------
    points : (K, 3) float, mm
    duplicate_mm : float
        Points closer than this to an earlier point are dropped (their label
        stays -1).

    Returns
    -------
    FrameTable

    Examples
    --------
    >>> import numpy as np
    >>> t = frame_table(np.array([[0., 0, 0], [np.nan, 0, 0], [3, 4, 0], [3, 4, 0]]))
    >>> t.index.tolist(), t.pair_d.tolist()
    ([0, 2], [5.0])
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    index = np.flatnonzero(np.all(np.isfinite(pts), axis=1))
    x = pts[index]
    d = cdist(x, x) if len(x) else np.zeros((0, 0))
    near = d < duplicate_mm
    if len(x) > 1 and np.count_nonzero(near) > (len(x) if duplicate_mm > 0 else 0):  # beyond the zero diagonal
        keep = ~np.triu(near, 1).any(axis=0)
        index, x = index[keep], x[keep]
        d = d[np.ix_(keep, keep)]
    if len(x) > ROW_SORT_MIN_POINTS:
        # many points: rows sorted instead of the pair list (which would cost a sort of K^2/2 values)
        big = 2.0 * float(d.max()) + 1.0
        row_order = np.argsort(d, axis=1)
        row_key = (np.take_along_axis(d, row_order, axis=1) + big * np.arange(len(x))[:, None]).ravel()
        e = np.zeros(0, dtype=np.int64)
        return FrameTable(x, index.astype(np.int64), d, np.zeros(0), e, e, row_key,
                          row_order.ravel().astype(np.int64), big)
    iu, ju = _triu(len(x))
    dv = d[iu, ju]
    order = np.argsort(dv, kind="stable")
    return FrameTable(x, index.astype(np.int64), d, dv[order], iu[order].astype(np.int64), ju[order].astype(np.int64))


@dataclass(frozen=True, eq=False)
class TriangleCandidates:
    """Candidates found by :func:`triangle_candidates` (C candidates).

    Attributes
    ----------
    triangle : (C,) int64
        Row of the triangle table.
    points : (C, 3) int64
        Points (into the frame table) taken as a, b, c.
    other_points : (C, O) int64
        Point confirming each further vertex, -1 when none.
    n_confirmed : (C,) int64
        3 + number of confirmed further vertices.
    penalty : (C,) float64
        Mean squared normalised residual of the checked distances (0..1).
    residual : (C,) float64
        Sum of the squared normalised residuals (distance error / tolerance).
    """

    triangle: np.ndarray
    points: np.ndarray
    other_points: np.ndarray
    n_confirmed: np.ndarray
    penalty: np.ndarray
    residual: np.ndarray


def _empty_candidates(o: int) -> TriangleCandidates:
    z = np.zeros(0, dtype=np.int64)
    return TriangleCandidates(z, np.zeros((0, 3), np.int64), np.zeros((0, o), np.int64), z, np.zeros(0), np.zeros(0))


def triangle_candidates(
    table: FrameTable,
    tris: TriangleTable,
    tasks: np.ndarray,
    *,
    max_per_task: int = 64,
    confirm_max: float = 1.5,
    confirm_chi2: float = 3.0,
) -> TriangleCandidates:
    """Every triple of points congruent (SSS within tolerance) to the given triangles.

    For each task triangle (a, b, c): the pairs (i, j) whose distance matches
    |ab| come from the sorted pair list; rows i and j of the table give the
    points k matching |ac| and |bc| (the "crossing lines"). Each further
    vertex D is predicted at ``A + s p + t q + u (p x q)``; the nearest
    observed point confirms D when it lies within the gate and its distances
    to i, j, k match |Da|, |Db|, |Dc| (``confirm_max``, ``confirm_chi2``). When D is not confirmed but a point
    lies at the mirror image of the prediction (``-u``, the other side of the
    triangle's plane), the triple is a mirror image and is dropped.

    Parameters
    ----------
    table : FrameTable
    tris : TriangleTable
    tasks : (N,) int64
        Triangle rows to search.
    max_per_task : int
        Keep at most this many candidates per task (best triangle residual first).
    confirm_max, confirm_chi2 : float
        A further vertex is confirmed when each of its 3 distance errors is
        at most ``confirm_max`` tolerances and the sum of their squares (in
        tolerances) at most ``confirm_chi2``: one distance a little out (a
        skin marker drifting after the fitting frames) is outweighed by the
        others, and the point must still lie within the gate of the
        prediction.

    Returns
    -------
    TriangleCandidates
    """
    o_max = tris.other.shape[1]
    k = len(table.x)
    tasks = np.asarray(tasks, dtype=np.int64)
    if k < 3 or len(tasks) == 0:
        return _empty_candidates(o_max)
    L = tris.length[tasks]
    T = tris.tol[tasks]
    if table.row_key is not None:
        # ordered pairs (i, j) at |ab| straight from the sorted rows (both orientations come by themselves)
        t_all = np.repeat(np.arange(len(tasks)), k)
        i_all = np.tile(np.arange(k), len(tasks))
        base = i_all * table.row_big
        lo = np.searchsorted(table.row_key, base + L[t_all, 0] - T[t_all, 0], side="left")
        hi = np.searchsorted(table.row_key, base + L[t_all, 0] + T[t_all, 0], side="right")
        counts = hi - lo
        total = int(counts.sum())
        if total == 0:
            return _empty_candidates(o_max)
        offs = _expand_ranges(lo, counts, total)
        row_task = np.repeat(t_all, counts)
        ri = np.repeat(i_all, counts)
        rj = table.row_order[offs]
    else:
        lo = np.searchsorted(table.pair_d, L[:, 0] - T[:, 0], side="left")
        hi = np.searchsorted(table.pair_d, L[:, 0] + T[:, 0], side="right")
        counts = hi - lo
        total = int(counts.sum())
        if total == 0:
            return _empty_candidates(o_max)
        task_of = np.repeat(np.arange(len(tasks)), counts)
        offs = _expand_ranges(lo, counts, total)
        pi, pj = table.pair_i[offs], table.pair_j[offs]
        # both orientations of the pair
        row_task = np.concatenate([task_of, task_of])
        ri = np.concatenate([pi, pj])
        rj = np.concatenate([pj, pi])
    d = table.d
    if table.row_key is not None:
        # many points: the points at |ac| from i by binary search in i's sorted row, then |bc| checked
        base = ri * table.row_big
        lo_k = np.searchsorted(table.row_key, base + L[row_task, 1] - T[row_task, 1], side="left")
        hi_k = np.searchsorted(table.row_key, base + L[row_task, 1] + T[row_task, 1], side="right")
        cnt = hi_k - lo_k
        tot = int(cnt.sum())
        rows_rep = np.repeat(np.arange(len(ri)), cnt)
        pos = _expand_ranges(lo_k, cnt, tot)
        kk = table.row_order[pos]
        t_ = row_task[rows_rep]
        ok = np.abs(d[rj[rows_rep], kk] - L[t_, 2]) <= T[t_, 2]
        fr, fk = rows_rep[ok], kk[ok]
    else:
        # the points k at |ac| from i: the pairs at |ac| from the sorted pair list (both orientations),
        # joined with the pairs at |ab| on (task, i) by binary search, then |bc| checked; a few calls on
        # arrays of the size of the answer instead of a scan of every row of the table
        lo2 = np.searchsorted(table.pair_d, L[:, 1] - T[:, 1], side="left")
        hi2 = np.searchsorted(table.pair_d, L[:, 1] + T[:, 1], side="right")
        c2 = hi2 - lo2
        tot2 = int(c2.sum())
        if tot2 == 0:
            return _empty_candidates(o_max)
        t2 = np.repeat(np.arange(len(tasks)), c2)
        o2 = _expand_ranges(lo2, c2, tot2)
        qi, qk = table.pair_i[o2], table.pair_j[o2]
        key2 = np.concatenate([t2 * k + qi, t2 * k + qk])
        srt = np.argsort(key2, kind="stable")
        key2s = key2[srt]
        kk2s = np.concatenate([qk, qi])[srt]
        key1 = row_task * k + ri
        per_key = np.bincount(key2s, minlength=len(tasks) * k)
        cnt = per_key[key1]
        a0 = (np.cumsum(per_key) - per_key)[key1]
        tot = int(cnt.sum())
        rows_rep = np.repeat(np.arange(len(ri)), cnt)
        pos = _expand_ranges(a0, cnt, tot)
        kk = kk2s[pos]
        t_ = row_task[rows_rep]
        ok = np.abs(d[rj[rows_rep], kk] - L[t_, 2]) <= T[t_, 2]
        fr, fk = rows_rep[ok], kk[ok]
    if len(fr) == 0:
        return _empty_candidates(o_max)
    ctask = row_task[fr]
    ci, cj, ck = ri[fr], rj[fr], fk
    keep = (ck != ci) & (ck != cj)
    ctask, ci, cj, ck = ctask[keep], ci[keep], cj[keep], ck[keep]
    sides = np.stack([d[ci, cj], d[ci, ck], d[cj, ck]], axis=1)
    tri_res = (((sides - L[ctask]) / T[ctask]) ** 2).sum(axis=1)
    # cap per task, best triangle residual first
    n_c = len(ctask)
    if n_c == 0:
        return _empty_candidates(o_max)
    if np.bincount(ctask, minlength=len(tasks)).max() > max_per_task:
        order = np.lexsort((tri_res, ctask))
        st = ctask[order]
        first = np.searchsorted(st, st, side="left")
        rank = np.arange(n_c) - first
        sel = order[rank < max_per_task]
        ctask, ci, cj, ck, tri_res = ctask[sel], ci[sel], cj[sel], ck[sel], tri_res[sel]
        n_c = len(ctask)
    tri = tasks[ctask]
    x = table.x
    valid_o = tris.other[tri] >= 0  # (C, O)
    if valid_o.any():
        A = x[ci]
        p = x[cj] - A
        q = x[ck] - A
        nrm = np.stack([p[:, 1] * q[:, 2] - p[:, 2] * q[:, 1], p[:, 2] * q[:, 0] - p[:, 0] * q[:, 2],
                        p[:, 0] * q[:, 1] - p[:, 1] * q[:, 0]], axis=1)
        st = tris.stu[tri]  # (C, O, 3)
        inplane = A[:, None, :] + st[..., 0, None] * p[:, None, :] + st[..., 1, None] * q[:, None, :]
        normal_part = st[..., 2, None] * nrm[:, None, :]
        pred = inplane + normal_part
        mirror_pred = inplane - normal_part
        # nearest observed point to each prediction and to its mirror image
        dd = cdist(np.concatenate([pred.reshape(-1, 3), mirror_pred.reshape(-1, 3)]), x)
        near = np.argmin(dd, axis=1)
        off = dd[np.arange(len(near)), near]
        half = n_c * o_max
        near_p, off_p = near[:half].reshape(n_c, o_max), off[:half].reshape(n_c, o_max)
        off_m = off[half:].reshape(n_c, o_max)
        ol = tris.other_length[tri]  # (C, O, 3)
        ot = tris.other_tol[tri]
        r1 = (d[near_p, ci[:, None]] - ol[..., 0]) / ot[..., 0]
        r2 = (d[near_p, cj[:, None]] - ol[..., 1]) / ot[..., 1]
        r3 = (d[near_p, ck[:, None]] - ol[..., 2]) / ot[..., 2]
        rr = r1 * r1 + r2 * r2 + r3 * r3
        with np.errstate(invalid="ignore"):
            conf = valid_o & (off_p <= tris.gate[tri]) & (rr <= confirm_chi2)
            conf &= (np.abs(r1) <= confirm_max) & (np.abs(r2) <= confirm_max) & (np.abs(r3) <= confirm_max)
            conf &= (near_p != ci[:, None]) & (near_p != cj[:, None]) & (near_p != ck[:, None])
            # a point at the mirror image of an unconfirmed vertex: the triple is a mirror image
            mirror = valid_o & ~conf & (off_m <= tris.gate_min[tri]) & (tris.mirror_gap[tri] > 2 * tris.gate_min[tri])
        alive = ~mirror.any(axis=1)
        other_pts = np.where(conf, near_p, -1)
        n_conf = 3 + conf.sum(axis=1)
        res_sum = tri_res + np.where(conf, rr, 0.0).sum(axis=1)
        res_n = 3.0 + 3.0 * conf.sum(axis=1)
        # one point confirming two vertices of the same candidate: keep the nearer only
        if o_max > 1:
            op = np.where(conf, near_p, -1 - np.arange(o_max)[None, :])
            srt = np.sort(op, axis=1)
            dup_rows = np.flatnonzero((srt[:, 1:] == srt[:, :-1]).any(axis=1))
            for r in dup_rows.tolist():
                order = np.argsort(np.where(conf[r], off_p[r], np.inf))
                seen = set()
                for o in order.tolist():
                    pnt = other_pts[r, o]
                    if pnt >= 0:
                        if pnt in seen:
                            other_pts[r, o] = -1
                            n_conf[r] -= 1
                        seen.add(pnt)
    else:
        other_pts = np.full((n_c, o_max), -1, dtype=np.int64)
        n_conf = np.full(n_c, 3, dtype=np.int64)
        res_sum = tri_res
        res_n = np.full(n_c, 3.0)
        alive = np.ones(n_c, dtype=bool)
    pts = np.stack([ci, cj, ck], axis=1)
    penalty = res_sum / res_n
    return TriangleCandidates(tri[alive], pts[alive], other_pts[alive], n_conf[alive], penalty[alive], res_sum[alive])
