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
:func:`search_frame` is the engine's step 3 in one compiled call (the search,
the second pass of a crowded frame and :func:`group_candidates`), so that a
frame pays one call, not one per stage.
"""
from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np
from numba import njit

from labeler.markerset import MarkerSet

__all__ = ["TriangleTable", "FrameTable", "build_triangle_table", "frame_table", "triangle_candidates", "group_candidates",
           "search_frame"]


# the search's constants (:func:`triangle_candidates`): candidates kept per triangle, and the confirmation of
# a further vertex (each distance error within CONFIRM_MAX tolerances, their squares summing to CONFIRM_CHI2)
MAX_PER_TASK = 64
CONFIRM_MAX = 1.5
CONFIRM_CHI2 = 3.0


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
    bin_start, pair_i, pair_j : (B + 1,), (P,), (P,) int64
        The pairs (i < j) bucketed by distance in bins of ``_BIN_MM`` (bin b:
        ``pair_i[bin_start[b]:bin_start[b + 1]]``), for the range searches.
    """

    x: np.ndarray
    index: np.ndarray
    d: np.ndarray
    bin_start: np.ndarray
    pair_i: np.ndarray
    pair_j: np.ndarray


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
    >>> t.index.tolist(), t.d.tolist()
    ([0, 2], [[0.0, 5.0], [5.0, 0.0]])
    """
    pts = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3))
    return FrameTable(*_frame_table_arrays(pts, float(duplicate_mm)))


@njit(cache=True, nogil=True)
def _frame_table_arrays(pts, duplicate_mm):
    """The fields of :class:`FrameTable` in one compiled call (:func:`_frame_arrays`, :func:`_pair_buckets`)."""
    x, index, d = _frame_arrays(pts, duplicate_mm)
    bin_start, pair_i, pair_j = _pair_buckets(d)
    return x, index, d, bin_start, pair_i, pair_j


@njit(cache=True, nogil=True)
def _frame_arrays(pts, duplicate_mm):
    """(x, index, d) of :class:`FrameTable` for points (K, 3), compiled."""
    k = pts.shape[0]
    finite = np.empty(k, np.int64)
    n = 0
    for r in range(k):
        if np.isfinite(pts[r, 0]) and np.isfinite(pts[r, 1]) and np.isfinite(pts[r, 2]):
            finite[n] = r
            n += 1
    # a point closer than duplicate_mm to any earlier finite point is dropped (its label stays -1)
    keep = np.empty(n, np.int64)
    n_keep = 0
    for a in range(n):
        ra = finite[a]
        dup = False
        for b in range(a):
            rb = finite[b]
            dx = pts[ra, 0] - pts[rb, 0]
            dy = pts[ra, 1] - pts[rb, 1]
            dz = pts[ra, 2] - pts[rb, 2]
            if np.sqrt(dx * dx + dy * dy + dz * dz) < duplicate_mm:
                dup = True
                break
        if not dup:
            keep[n_keep] = ra
            n_keep += 1
    index = keep[:n_keep].copy()
    x = np.empty((n_keep, 3))
    for a in range(n_keep):
        x[a] = pts[index[a]]
    d = np.zeros((n_keep, n_keep))
    for a in range(n_keep):
        for b in range(a + 1, n_keep):
            dx = x[a, 0] - x[b, 0]
            dy = x[a, 1] - x[b, 1]
            dz = x[a, 2] - x[b, 2]
            v = np.sqrt(dx * dx + dy * dy + dz * dz)
            d[a, b] = v
            d[b, a] = v
    return x, index, d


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


_BIN_MM = 4.0
"""Width of the distance bins of a frame's pairs in the triangle search, mm."""


@njit(cache=True, nogil=True)
def _pairs_in(bin_start, pair_i, pair_j, d, lo, hi, out_i, out_j):
    """The pairs (i < j) with lo <= d[i, j] <= hi, from the bucketed pairs; their count (written to out_i, out_j)."""
    n_bins = len(bin_start) - 1
    b0 = min(int(lo / _BIN_MM), n_bins - 1) if lo > 0 else 0
    b1 = min(max(int(hi / _BIN_MM), 0), n_bins - 1)
    n = 0
    for q in range(bin_start[b0], bin_start[b1 + 1]):
        i, j = pair_i[q], pair_j[q]
        if lo <= d[i, j] <= hi:
            out_i[n] = i
            out_j[n] = j
            n += 1
    return n


@njit(cache=True, nogil=True)
def _pair_buckets(d):
    """The pairs (i < j) of a distance table bucketed by distance (counting sort, bins of ``_BIN_MM``).

    Returns (bin_start (B + 1,), pair_i (P,), pair_j (P,)): bin b holds pairs
    ``bin_start[b]:bin_start[b + 1]``, in (i, j) order.
    """
    k_pts = d.shape[0]
    d_max = 0.0
    for i in range(k_pts):
        for j in range(i + 1, k_pts):
            d_max = max(d_max, d[i, j])
    n_bins = int(d_max / _BIN_MM) + 2
    bin_start = np.zeros(n_bins + 1, np.int64)
    for i in range(k_pts):
        for j in range(i + 1, k_pts):
            bin_start[int(d[i, j] / _BIN_MM) + 1] += 1
    for b in range(n_bins):
        bin_start[b + 1] += bin_start[b]
    n_pairs = bin_start[n_bins]
    fill = bin_start[:n_bins].copy()
    pair_i = np.empty(n_pairs, np.int64)
    pair_j = np.empty(n_pairs, np.int64)
    for i in range(k_pts):
        for j in range(i + 1, k_pts):
            b = int(d[i, j] / _BIN_MM)
            pair_i[fill[b]] = i
            pair_j[fill[b]] = j
            fill[b] += 1
    return bin_start, pair_i, pair_j


@njit(cache=True, nogil=True)
def _congruent_triples(d, bin_start, pair_i, pair_j, length, tol, max_per_task):
    """Every triple (i, j, k) with |ij|, |ik|, |jk| within tolerance of each task's (|ab|, |ac|, |bc|).

    The frame's pairs come bucketed by distance (:func:`_pair_buckets`); per task, the pairs at |ab| (both orientations, i then j)
    are joined on i with the pairs at |ac|, and |jk| is checked. At most
    ``max_per_task`` per task are kept, the smallest triangle residuals (sum
    of squared side errors in tolerances) first.

    Returns (task (C,), i, j, k (C,), residual (C,)).
    """
    n_tasks = length.shape[0]
    n_pairs = len(pair_i)
    k_pts = d.shape[0]
    ab_i = np.empty(n_pairs, np.int64)
    ab_j = np.empty(n_pairs, np.int64)
    ac_i = np.empty(n_pairs, np.int64)
    ac_j = np.empty(n_pairs, np.int64)
    # the pairs at |ac| by endpoint (CSR): the partners k of each point i
    nb_start = np.zeros(k_pts + 1, np.int64)
    nb_fill = np.zeros(k_pts, np.int64)
    nb = np.empty(2 * n_pairs, np.int64)
    cap = 256
    out_t = np.empty(cap, np.int64)
    out_i = np.empty(cap, np.int64)
    out_j = np.empty(cap, np.int64)
    out_k = np.empty(cap, np.int64)
    out_r = np.empty(cap, np.float64)
    n = 0
    for t in range(n_tasks):
        l0, l1, l2 = length[t, 0], length[t, 1], length[t, 2]
        t0, t1, t2 = tol[t, 0], tol[t, 1], tol[t, 2]
        start = n
        n_ab = _pairs_in(bin_start, pair_i, pair_j, d, l0 - t0, l0 + t0, ab_i, ab_j)
        if n_ab == 0:
            continue
        n_ac = _pairs_in(bin_start, pair_i, pair_j, d, l1 - t1, l1 + t1, ac_i, ac_j)
        if n_ac == 0:
            continue
        nb_start[:] = 0
        for r in range(n_ac):
            nb_start[ac_i[r] + 1] += 1
            nb_start[ac_j[r] + 1] += 1
        for i in range(k_pts):
            nb_start[i + 1] += nb_start[i]
            nb_fill[i] = nb_start[i]
        for r in range(n_ac):  # in pair order, each endpoint's partners
            a, b = ac_i[r], ac_j[r]
            nb[nb_fill[a]] = b
            nb_fill[a] += 1
            nb[nb_fill[b]] = a
            nb_fill[b] += 1
        for q in range(n_ab):
            for orient in range(2):  # both orientations of the pair
                i = ab_i[q] if orient == 0 else ab_j[q]
                j = ab_j[q] if orient == 0 else ab_i[q]
                for e in range(nb_start[i], nb_start[i + 1]):
                    k = nb[e]
                    if k == j:
                        continue
                    djk = d[j, k]
                    if abs(djk - l2) > t2:
                        continue
                    if n == cap:
                        cap *= 2
                        out_t = grow_int(out_t, cap)
                        out_i = grow_int(out_i, cap)
                        out_j = grow_int(out_j, cap)
                        out_k = grow_int(out_k, cap)
                        out_r = grow_float(out_r, cap)
                    e0 = (d[i, j] - l0) / t0
                    e1 = (d[i, k] - l1) / t1
                    e2 = (djk - l2) / t2
                    out_t[n] = t
                    out_i[n] = i
                    out_j[n] = j
                    out_k[n] = k
                    out_r[n] = e0 * e0 + e1 * e1 + e2 * e2
                    n += 1
        if n - start > max_per_task:  # keep the best triangle residuals of this task, in that order
            order = np.argsort(out_r[start:n], kind="mergesort")[:max_per_task] + start
            ti, ii, jj, kk, rr = out_t[order], out_i[order], out_j[order], out_k[order], out_r[order]
            out_t[start:start + max_per_task] = ti
            out_i[start:start + max_per_task] = ii
            out_j[start:start + max_per_task] = jj
            out_k[start:start + max_per_task] = kk
            out_r[start:start + max_per_task] = rr
            n = start + max_per_task
    return out_t[:n], out_i[:n], out_j[:n], out_k[:n], out_r[:n]


@njit(cache=True, nogil=True)
def grow_int(a, cap):
    """``a`` (N,) int64 copied into a new (cap,) buffer, cap >= N; the rest unset (compiled growth of an output)."""
    b = np.empty(cap, np.int64)
    b[: len(a)] = a
    return b


@njit(cache=True, nogil=True)
def grow_float(a, cap):
    """As :func:`grow_int` for float64."""
    b = np.empty(cap, np.float64)
    b[: len(a)] = a
    return b


@njit(cache=True, nogil=True)
def _nearest(x, p0, p1, p2):
    """Index of the point of x nearest (p0, p1, p2) (the first of equals) and its distance."""
    best = np.inf
    arg = -1
    for r in range(x.shape[0]):
        a = x[r, 0] - p0
        b = x[r, 1] - p1
        c = x[r, 2] - p2
        dd = a * a + b * b + c * c
        if dd < best:
            best = dd
            arg = r
    return arg, np.sqrt(best)


@njit(cache=True, nogil=True)
def _confirm_vertices(x, d, tri, ci, cj, ck, tri_res, other, stu, other_length, other_tol, gate, gate_min,
                      mirror_gap, confirm_max, confirm_chi2):
    """Further vertices predicted in each candidate triangle's frame, confirmed by position and distances.

    Returns (alive (C,) bool, other_points (C, O), n_confirmed (C,), residual (C,), penalty (C,)).
    """
    n_c = len(tri)
    o_max = other.shape[1]
    alive = np.ones(n_c, np.bool_)
    other_pts = np.full((n_c, o_max), -1, np.int64)
    n_conf = np.full(n_c, 3, np.int64)
    res_sum = tri_res.copy()
    penalty = np.empty(n_c)
    offs = np.empty(o_max)
    for c in range(n_c):
        g = tri[c]
        i, j, k = ci[c], cj[c], ck[c]
        ax, ay, az = x[i, 0], x[i, 1], x[i, 2]
        px, py, pz = x[j, 0] - ax, x[j, 1] - ay, x[j, 2] - az
        qx, qy, qz = x[k, 0] - ax, x[k, 1] - ay, x[k, 2] - az
        nx, ny, nz = py * qz - pz * qy, pz * qx - px * qz, px * qy - py * qx
        n_ok = 0
        res_n = 3.0
        for o in range(o_max):
            if other[g, o] < 0:
                continue
            s, t, u = stu[g, o, 0], stu[g, o, 1], stu[g, o, 2]
            bx = ax + s * px + t * qx
            by = ay + s * py + t * qy
            bz = az + s * pz + t * qz
            near, off = _nearest(x, bx + u * nx, by + u * ny, bz + u * nz)
            r1 = (d[near, i] - other_length[g, o, 0]) / other_tol[g, o, 0]
            r2 = (d[near, j] - other_length[g, o, 1]) / other_tol[g, o, 1]
            r3 = (d[near, k] - other_length[g, o, 2]) / other_tol[g, o, 2]
            rr = r1 * r1 + r2 * r2 + r3 * r3
            conf = (off <= gate[g, o] and rr <= confirm_chi2 and abs(r1) <= confirm_max and abs(r2) <= confirm_max
                    and abs(r3) <= confirm_max and near != i and near != j and near != k)
            if conf:
                other_pts[c, o] = near
                offs[o] = off
                n_ok += 1
                res_sum[c] += rr
                res_n += 3.0
            elif mirror_gap[g, o] > 2.0 * gate_min[g, o]:
                # a point at the mirror image of an unconfirmed vertex: the triple is a mirror image
                _, off_m = _nearest(x, bx - u * nx, by - u * ny, bz - u * nz)
                if off_m <= gate_min[g, o]:
                    alive[c] = False
        n_conf[c] = 3 + n_ok
        penalty[c] = res_sum[c] / res_n
        if n_ok > 1:  # one point confirming two vertices of the candidate: the nearer keeps it
            for o in range(o_max):
                p = other_pts[c, o]
                if p < 0:
                    continue
                for o2 in range(o_max):
                    if o2 != o and other_pts[c, o2] == p and (offs[o2] < offs[o] or (offs[o2] == offs[o] and o2 < o)):
                        other_pts[c, o] = -1
                        n_conf[c] -= 1
                        break
    return alive, other_pts, n_conf, res_sum, penalty


def triangle_candidates(
    table: FrameTable,
    tris: TriangleTable,
    tasks: np.ndarray,
    *,
    max_per_task: int = MAX_PER_TASK,
    confirm_max: float = CONFIRM_MAX,
    confirm_chi2: float = CONFIRM_CHI2,
) -> TriangleCandidates:
    """Every triple of points congruent (SSS within tolerance) to the given triangles.

    For each task triangle (a, b, c): the pairs (i, j) at |ab| (both
    orientations) and the pairs (i, k) at |ac| come from the frame's pairs
    bucketed by distance, joined on i, and |jk| is checked against |bc|. Each further vertex D is predicted at
    ``A + s p + t q + u (p x q)``; the nearest observed point confirms D when
    it lies within the gate and its distances to i, j, k match |Da|, |Db|,
    |Dc| (``confirm_max``, ``confirm_chi2``). When D is not confirmed but a
    point lies at the mirror image of the prediction (``-u``, the other side
    of the triangle's plane), the triple is a mirror image and is dropped.
    Compiled loops (numba), no per-frame Python work per triple.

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
        Task by task, in the order of ``tasks``.
    """
    o_max = tris.other.shape[1]
    tasks = np.asarray(tasks, dtype=np.int64)
    if len(table.x) < 3 or len(tasks) == 0:
        return _empty_candidates(o_max)
    ct, ci, cj, ck, tri_res = _congruent_triples(table.d, table.bin_start, table.pair_i, table.pair_j,
                                                 tris.length[tasks], tris.tol[tasks], max_per_task)
    if len(ct) == 0:
        return _empty_candidates(o_max)
    tri = tasks[ct]
    alive, other_pts, n_conf, res_sum, penalty = _confirm_vertices(
        table.x, table.d, tri, ci, cj, ck, tri_res, tris.other, tris.stu, tris.other_length, tris.other_tol,
        tris.gate, tris.gate_min, tris.mirror_gap, confirm_max, confirm_chi2)
    pts = np.stack([ci, cj, ck], axis=1)
    return TriangleCandidates(tri[alive], pts[alive], other_pts[alive], n_conf[alive], penalty[alive],
                              res_sum[alive])


@njit(cache=True, nogil=True)
def group_candidates(tri, pts, opts, pen, tri_group, tri_slot, other_slot, slots, n_groups, max_candidates):
    """Rows of the candidates kept per group, sorted by group then best score first, and their assignments.

    Each candidate's assignment (point per group slot, -1 none) from its
    triangle and confirmed further vertices; identical assignments of a group
    kept once (the best scored); per group only the candidates within one
    confirmed marker of its best, at most ``max_candidates``.

    Parameters
    ----------
    tri : (C,) int64
        Triangle row of each candidate (``TriangleCandidates.triangle``).
    pts, opts : (C, 3), (C, O) int64
        Its points a, b, c and further vertices (-1 unconfirmed).
    pen : (C,) float64
        Its penalty; score = confirmed markers - 0.5 * penalty.
    tri_group, tri_slot, other_slot : (N,), (N, 3), (N, O) int64
        Group of each triangle and the group slots of its vertices.
    slots, n_groups, max_candidates : int

    Returns
    -------
    sel : (C',) int64
        Rows kept, by group then best score first.
    assign : (C, S) int64
    grp, n_conf : (C,) int64
    score : (C,) float64
    """
    n = len(tri)
    o_max = opts.shape[1]
    assign = np.full((n, slots), -1, np.int64)
    n_conf = np.zeros(n, np.int64)
    score = np.empty(n)
    grp = np.empty(n, np.int64)
    for c in range(n):
        t = tri[c]
        for v in range(3):
            assign[c, tri_slot[t, v]] = pts[c, v]
        for o in range(o_max):
            if other_slot[t, o] >= 0 and opts[c, o] >= 0:
                assign[c, other_slot[t, o]] = opts[c, o]
        cnt = 0
        for s in range(slots):
            if assign[c, s] >= 0:
                cnt += 1
        n_conf[c] = cnt
        score[c] = cnt - 0.5 * pen[c]
        grp[c] = tri_group[t]
    # by group, then best score first, stable (np.lexsort((-score, grp)))
    order = np.argsort(-score, kind="mergesort")
    order = order[np.argsort(grp[order], kind="mergesort")]
    keep = np.zeros(n, np.bool_)
    best = np.zeros(n_groups, np.int64)
    start = 0
    while start < n:
        g = grp[order[start]]
        end = start
        while end < n and grp[order[end]] == g:
            end += 1
        for a in range(start, end):  # first occurrence of each distinct assignment
            ra = order[a]
            dup = False
            for b in range(start, a):
                rb = order[b]
                if keep[rb]:
                    same = True
                    for s in range(slots):
                        if assign[ra, s] != assign[rb, s]:
                            same = False
                            break
                    if same:
                        dup = True
                        break
            if not dup:
                keep[ra] = True
                if n_conf[ra] > best[g]:
                    best[g] = n_conf[ra]
        start = end
    out = np.empty(n, np.int64)
    m = 0
    start = 0
    while start < n:
        g = grp[order[start]]
        rank = 0
        end = start
        while end < n and grp[order[end]] == g:
            r = order[end]
            if keep[r] and n_conf[r] >= best[g] - 1:
                if rank < max_candidates:
                    out[m] = r
                    m += 1
                rank += 1
            end += 1
        start = end
    sel = out[:m]
    return sel, assign, grp, n_conf, score


@njit(cache=True, nogil=True)
def _alive_candidates(x, d, bin_start, pair_i, pair_j, tasks, length, tol, other, stu, other_length, other_tol, gate,
                      gate_min, mirror_gap, max_per_task, confirm_max, confirm_chi2):
    """:func:`triangle_candidates` on arrays: (triangle, points (C, 3), other points, n_confirmed, penalty, residual)."""
    ct, ci, cj, ck, tri_res = _congruent_triples(d, bin_start, pair_i, pair_j, length[tasks], tol[tasks],
                                                 max_per_task)
    tri = tasks[ct]
    alive, other_pts, n_conf, res_sum, penalty = _confirm_vertices(
        x, d, tri, ci, cj, ck, tri_res, other, stu, other_length, other_tol, gate, gate_min, mirror_gap, confirm_max,
        confirm_chi2)
    keep = np.flatnonzero(alive)
    pts = np.empty((len(keep), 3), np.int64)
    for r in range(len(keep)):
        c = keep[r]
        pts[r, 0], pts[r, 1], pts[r, 2] = ci[c], cj[c], ck[c]
    return tri[keep], pts, other_pts[keep], n_conf[keep], penalty[keep], res_sum[keep]


@njit(cache=True, nogil=True)
def search_frame(x, d, bin_start, pair_i, pair_j, tasks, two_pass, need, rest_start, rest_flat, length, tol, other,
                 stu, other_length, other_tol, gate, gate_min, mirror_gap, tri_group, tri_slot, other_slot, slots,
                 n_groups, max_candidates, max_per_task, confirm_max, confirm_chi2):
    """The triangle search of a frame and its candidates per group, in one compiled call.

    :func:`triangle_candidates` over ``tasks``, then (``two_pass``: the
    tasks are each group's best triangle) over the other triangles
    (``rest_flat[rest_start[g]:rest_start[g + 1]]``) of the groups whose
    best candidate confirmed fewer than ``need[g]`` markers, in the order of
    ``tasks``; then :func:`group_candidates`.

    Returns
    -------
    group, assign, n_confirmed, penalty, residual, score : (C,), (C, S), (C,) ...
        The kept candidates, by group then best score first (empty: none).
    """
    tri, pts, opts, n1, pen, res = _alive_candidates(x, d, bin_start, pair_i, pair_j, tasks, length, tol, other, stu,
                                                     other_length, other_tol, gate, gate_min, mirror_gap,
                                                     max_per_task, confirm_max, confirm_chi2)
    if two_pass:
        best = np.zeros(n_groups, np.int64)
        for c in range(len(tri)):
            g = tri_group[tri[c]]
            best[g] = max(best[g], n1[c])
        n_rest = 0
        for t in tasks:
            g = tri_group[t]
            if best[g] < need[g]:
                n_rest += rest_start[g + 1] - rest_start[g]
        if n_rest:
            rest = np.empty(n_rest, np.int64)
            e = 0
            for t in tasks:
                g = tri_group[t]
                if best[g] < need[g]:
                    m = rest_start[g + 1] - rest_start[g]
                    rest[e:e + m] = rest_flat[rest_start[g]:rest_start[g + 1]]
                    e += m
            tri2, pts2, opts2, _, pen2, res2 = _alive_candidates(x, d, bin_start, pair_i, pair_j, rest, length, tol,
                                                                 other, stu, other_length, other_tol, gate, gate_min,
                                                                 mirror_gap, max_per_task, confirm_max, confirm_chi2)
            tri = np.concatenate((tri, tri2))
            pts = np.concatenate((pts, pts2))
            opts = np.concatenate((opts, opts2))
            pen = np.concatenate((pen, pen2))
            res = np.concatenate((res, res2))
    sel, assign, grp, n_conf, score = group_candidates(tri, pts, opts, pen, tri_group, tri_slot, other_slot, slots,
                                                        n_groups, max_candidates)
    return grp[sel], assign[sel], n_conf[sel], pen[sel], res[sel], score[sel]
