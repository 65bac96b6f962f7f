"""Markers placed one by one from their learned ranges to located markers: the compiled step.

:func:`place_children` is the whole of
:func:`labeler.neighbours.assign_children` below the Python call: which free
points fit which markers (every learned range to a located marker holds, at
least 2 known; cost the mean squared z-score), the least-cost assignment
(:func:`labeler.assignment.solve_assignment`, scipy's algorithm), then the
doubts: a marker whose next free point costs about as much, a point another
marker would take about as well, two markers of a group that could trade
points, two markers of a group off their learned distance, a group that needs
2 markers found. Inputs are the frozen tables' arrays and the frame's
distance table; nothing is allocated per call beyond the small tables of
the markers asked for.

Above it, whole steps of :mod:`labeler.neighbours` in one compiled call each:
:func:`place_group_children` (the markers of some groups not yet placed),
:func:`children_by_levels` (``find_children``: level by level down the
parent tree, each level's placements located for the next) and
:func:`leftover_children` (``find_leftovers``: the rigid groups the triangle
search missed, and the small groups still unplaced).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from labeler.assignment import solve_assignment
from labeler.status import Status

__all__ = ["place_children", "range_fits", "place_group_children", "children_by_levels", "leftover_children"]

_OBSERVED, _AMBIGUOUS = int(Status.OBSERVED), int(Status.AMBIGUOUS)  # plain ints for the compiled code


@njit(cache=True, nogil=True)
def range_fits(range_known, range_lo, range_hi, mean, zden, d, child, lm, free, lp):
    """Which free points fit which markers by the learned ranges to the located markers, and at what cost.

    Parameters
    ----------
    range_known, range_lo, range_hi, mean, zden : (M, M)
        The tables' learned cross-group ranges (:class:`labeler.tables.SearchTables`).
    d : (K, K) float64, mm
        The frame's distance table.
    child : (C,) int64
        Markers to place.
    lm, lp : (L,) int64
        Located markers and their points.
    free : (F,) int64
        Free points.

    Returns
    -------
    ok : (C, F) bool
        Every known range to a located marker holds (and at least 2 are known).
    cost : (C, F) float64
        Mean squared z-score of those distances where ``ok`` (inf elsewhere).
    n_known : (C,) int64
        Known ranges per marker.
    """
    n_c, n_f, n_l = len(child), len(free), len(lm)
    ok = np.zeros((n_c, n_f), np.bool_)
    cost = np.zeros((n_c, n_f))
    n_known = np.zeros(n_c, np.int64)
    known = np.empty(n_l, np.int64)
    for a in range(n_c):
        m = child[a]
        n_b = 0
        for b in range(n_l):
            if range_known[m, lm[b]]:
                known[n_b] = b
                n_b += 1
        n_known[a] = n_b
        if n_b < 2:
            continue
        for f in range(n_f):
            p = free[f]
            inside = True
            acc = 0.0
            for e in range(n_b):
                b = known[e]
                mb = lm[b]
                dv = d[p, lp[b]]
                if not (dv >= range_lo[m, mb] and dv <= range_hi[m, mb]):
                    inside = False
                    break  # the cost of a point that does not fit is never read
                z = (dv - mean[m, mb]) / zden[m, mb]
                acc += z * z
            ok[a, f] = inside
            cost[a, f] = acc / n_b if inside else np.inf
    return ok, cost, n_known


@njit(cache=True, nogil=True)
def place_children(range_known, range_lo, range_hi, mean, zden, tol, marker_group, d, child, lm, lp, used,
                   margin, accept, min_pair):
    """Place markers ``child`` on the free points by their learned ranges to ``lm`` (at ``lp``) (compiled).

    Parameters
    ----------
    range_known, range_lo, range_hi, mean, zden, tol : (M, M)
        The tables' learned ranges and pair tolerances.
    marker_group : (M,) int64
    d : (K, K) float64, mm
        The frame's distance table.
    child : (C,) int64
        Markers to place, group by group (each group's markers in slot order).
    lm, lp : (L,) int64
        Located markers and their points.
    used : (K,) bool
        Points taken; the points given or reserved here are set (in place).
    margin : float
        ``neighbour_margin``: how close in total squared z-score a rival must come to make a doubt.
    accept : (G,) bool
        Groups whose results are kept (the others take part, as rivals, but are given nothing).
    min_pair : (G,) bool
        Groups that keep their results only with at least 2 markers placed.

    Returns
    -------
    marker, point, status : (R,) int64
        The results, in the order of ``child``: the point (-1 for an ambiguous marker) and its status code.
    confidence : (R,) float64
    """
    n_k = len(used)
    n_free = 0
    for p in range(n_k):
        if not used[p]:
            n_free += 1
    free = np.empty(n_free, np.int64)
    q = 0
    for p in range(n_k):
        if not used[p]:
            free[q] = p
            q += 1
    e_i = np.zeros(0, np.int64)
    e_f = np.zeros(0)
    ok, cost, n_known = range_fits(range_known, range_lo, range_hi, mean, zden, d, child, lm, free, lp)
    n_c = len(child)
    # rows with a fitting point, columns fitted by one of them (in order)
    row_any = np.zeros(n_c, np.bool_)
    col_any = np.zeros(n_free, np.bool_)
    for a in range(n_c):
        for f in range(n_free):
            if ok[a, f]:
                row_any[a] = True
                col_any[f] = True
    rows = np.flatnonzero(row_any)
    cols = np.flatnonzero(col_any)
    nr, ncol = len(rows), len(cols)
    if nr == 0:
        return e_i, e_i, e_i, e_f
    sub_ok = np.zeros((nr, ncol), np.bool_)
    sub = np.empty((nr, ncol))
    full = np.empty((nr, ncol + nr))
    for r in range(nr):
        for c in range(ncol):
            sub_ok[r, c] = ok[rows[r], cols[c]]
            sub[r, c] = cost[rows[r], cols[c]] if sub_ok[r, c] else 1e9
            full[r, c] = sub[r, c]
        for c in range(nr):
            full[r, ncol + c] = 1e6
    _, col_of_row = solve_assignment(full)
    nk = np.empty(nr, np.int64)
    for r in range(nr):
        nk[r] = n_known[rows[r]]
    taken_col = np.full(nr, -1, np.int64)  # column of each row taken (inside, fitting), -1 none
    col_taken = np.zeros(ncol, np.bool_)
    for r in range(len(col_of_row)):
        c = col_of_row[r]
        if c < ncol and sub_ok[r, c]:
            taken_col[r] = c
            col_taken[c] = True
    # per row: point (-1 ambiguous), status, confidence, present; reserved points (alternatives)
    res_p = np.full(nr, -1, np.int64)
    res_st = np.zeros(nr, np.int64)
    res_c = np.zeros(nr)
    present = np.zeros(nr, np.bool_)
    alts = np.zeros((nr, ncol + 1), np.int64)  # column indices reserved with an ambiguous marker
    n_alt = np.zeros(nr, np.int64)
    for r in range(nr):
        c = taken_col[r]
        if c < 0:
            continue
        present[r] = True
        own = sub[r, c]
        near_alt = False
        for c2 in range(ncol):
            if sub_ok[r, c2] and not col_taken[c2] and sub[r, c2] - own <= margin / nk[r]:
                near_alt = True
                break
        near_rival = False
        if not near_alt:
            for r2 in range(nr):
                if r2 != r and sub_ok[r2, c] and sub[r2, c] * nk[r2] - own * nk[r] <= margin:
                    near_rival = True
                    break
        if near_alt:
            res_st[r], res_c[r] = _AMBIGUOUS, 0.5
            alts[r, 0] = c
            n = 1
            for c2 in range(ncol):
                if sub_ok[r, c2] and not col_taken[c2]:
                    alts[r, n] = c2
                    n += 1
            n_alt[r] = n
        elif near_rival:
            res_st[r], res_c[r] = _AMBIGUOUS, 0.5
            alts[r, 0] = c
            n_alt[r] = 1
        else:
            res_p[r], res_st[r], res_c[r] = free[cols[c]], _OBSERVED, np.exp(-0.5 * own)
    # two markers of one group that could trade points about as well: both ambiguous
    # (child is group by group: a group's rows are a contiguous run)
    start = 0
    while start < nr:
        g = marker_group[child[rows[start]]]
        end = start
        while end < nr and marker_group[child[rows[end]]] == g:
            end += 1
        cand = np.zeros(end - start, np.bool_)
        for r in range(start, end):
            cand[r - start] = present[r] and res_p[r] >= 0
        for ri in range(start, end):
            for rj in range(ri + 1, end):
                if not (cand[ri - start] and cand[rj - start]) or res_p[ri] < 0 or res_p[rj] < 0:
                    continue
                ci, cj = taken_col[ri], taken_col[rj]
                if sub_ok[ri, cj] and sub_ok[rj, ci]:
                    keep_cost = sub[ri, ci] * nk[ri] + sub[rj, cj] * nk[rj]
                    swap_cost = sub[ri, cj] * nk[ri] + sub[rj, ci] * nk[rj]
                    if swap_cost - keep_cost <= margin:
                        for r in (ri, rj):
                            res_p[r], res_st[r], res_c[r] = -1, _AMBIGUOUS, 0.5
                            alts[r, 0], alts[r, 1] = ci, cj
                            n_alt[r] = 2
        start = end
    # markers of one group must keep their learned distances to each other
    start = 0
    while start < nr:
        g = marker_group[child[rows[start]]]
        end = start
        while end < nr and marker_group[child[rows[end]]] == g:
            end += 1
        cand = np.zeros(end - start, np.bool_)
        for r in range(start, end):
            cand[r - start] = present[r] and res_p[r] >= 0
        for ri in range(start, end):
            for rj in range(ri + 1, end):
                if not (cand[ri - start] and cand[rj - start]) or not (present[ri] and present[rj]):
                    continue
                i, j = child[rows[ri]], child[rows[rj]]
                if abs(d[res_p[ri], res_p[rj]] - mean[i, j]) > tol[i, j]:
                    worse = ri if res_c[ri] < res_c[rj] else rj
                    present[worse] = False
        start = end
    found = np.zeros(len(accept), np.int64)
    for r in range(nr):
        if present[r] and res_p[r] >= 0:
            found[marker_group[child[rows[r]]]] += 1
    n_out = 0
    for r in range(nr):
        g = marker_group[child[rows[r]]]
        if present[r] and res_p[r] >= 0 and min_pair[g] and found[g] < 2:
            present[r] = False
        if present[r] and accept[g]:
            n_out += 1
    out_m = np.empty(n_out, np.int64)
    out_p = np.empty(n_out, np.int64)
    out_s = np.empty(n_out, np.int64)
    out_c = np.empty(n_out)
    o = 0
    for r in range(nr):
        if not (present[r] and accept[marker_group[child[rows[r]]]]):
            continue
        out_m[o], out_p[o], out_s[o], out_c[o] = child[rows[r]], res_p[r], res_st[r], res_c[r]
        o += 1
        if res_p[r] >= 0:
            used[res_p[r]] = True
        for a in range(n_alt[r]):
            used[free[cols[alts[r, a]]]] = True
    return out_m, out_p, out_s, out_c


@njit(cache=True, nogil=True)
def place_group_children(groups, placed, member_table, n_g, range_known, range_lo, range_hi, mean, zden, tol,
                         marker_group, d, lm, lp, used, margin, accept, min_pair):
    """:func:`place_children` of the markers of ``groups`` not yet ``placed`` (M,) bool (compiled).

    Nothing is placed with fewer than 2 located markers, no free point or no marker left to place.
    Returns what :func:`place_children` returns (empty arrays then).
    """
    e_i = np.zeros(0, np.int64)
    e_f = np.zeros(0)
    if len(lm) < 2:
        return e_i, e_i, e_i, e_f
    n_free = 0
    for p in range(len(used)):
        if not used[p]:
            n_free += 1
    if n_free == 0:
        return e_i, e_i, e_i, e_f
    n_c = 0
    for r in range(len(groups)):
        for s in range(n_g[groups[r]]):
            if not placed[member_table[groups[r], s]]:
                n_c += 1
    if n_c == 0:
        return e_i, e_i, e_i, e_f
    child = np.empty(n_c, np.int64)
    n_c = 0
    for r in range(len(groups)):
        for s in range(n_g[groups[r]]):
            mk = member_table[groups[r], s]
            if not placed[mk]:
                child[n_c] = mk
                n_c += 1
    return place_children(range_known, range_lo, range_hi, mean, zden, tol, marker_group, d, child, lm, lp, used,
                          margin, accept, min_pair)


@njit(cache=True, nogil=True)
def children_by_levels(level_groups, level_start, parent, placed, member_table, n_g, range_known, range_lo, range_hi,
                       mean, zden, tol, marker_group, d, lm, lp, used, margin, accept, min_pair):
    """The child groups placed level by level down the parent tree (compiled; ``placed``, ``used`` updated).

    Level ``v`` is ``level_groups[level_start[v]:level_start[v + 1]]``; its groups whose parent has
    a located marker (with the grandparent, at least 2) are placed at once
    (:func:`place_group_children`); what a level observes is located for the next (appended to
    ``lm``, ``lp`` in order). Returns the results of every level in order, as :func:`place_children`.
    """
    n_groups = len(n_g)
    counts = np.zeros(n_groups, np.int64)
    for b in range(len(lm)):
        counts[marker_group[lm[b]]] += 1
    cap = 0
    for e in range(len(level_groups)):
        cap += n_g[level_groups[e]]
    lm2 = np.empty(len(lm) + cap, np.int64)
    lp2 = np.empty(len(lm) + cap, np.int64)
    n_l = len(lm)
    lm2[:n_l] = lm
    lp2[:n_l] = lp
    out_m = np.empty(cap, np.int64)
    out_p = np.empty(cap, np.int64)
    out_s = np.empty(cap, np.int64)
    out_c = np.empty(cap)
    n_out = 0
    ready = np.empty(len(level_groups), np.int64)
    for v in range(len(level_start) - 1):
        n_r = 0
        for e in range(level_start[v], level_start[v + 1]):
            g = level_groups[e]
            p = parent[g]
            if p < 0:
                continue
            gp = parent[p]
            near = counts[p] + (counts[gp] if gp >= 0 else 0)
            if counts[p] >= 1 and near >= 2:
                ready[n_r] = g
                n_r += 1
        if n_r == 0:
            continue
        om, op, os, oc = place_group_children(ready[:n_r], placed, member_table, n_g, range_known, range_lo, range_hi,
                                              mean, zden, tol, marker_group, d, lm2[:n_l], lp2[:n_l], used, margin,
                                              accept, min_pair)
        for r in range(len(om)):
            out_m[n_out], out_p[n_out], out_s[n_out], out_c[n_out] = om[r], op[r], os[r], oc[r]
            n_out += 1
            placed[om[r]] = True
            if op[r] >= 0 and os[r] == _OBSERVED:
                lm2[n_l], lp2[n_l] = om[r], op[r]
                n_l += 1
                counts[marker_group[om[r]]] += 1
    return out_m[:n_out], out_p[:n_out], out_s[:n_out], out_c[:n_out]


@njit(cache=True, nogil=True)
def leftover_children(rigid, child_order, open_g, placed, near_flat, near_start, member_table, n_g, range_known,
                      range_lo, range_hi, mean, zden, tol, marker_group, d, lm, lp, used, margin):
    """:func:`labeler.neighbours.find_leftovers` below the Python call (compiled; ``used`` updated).

    The rigid groups ``open_g`` (neither assigned nor ambiguous), then the groups of
    ``child_order`` with a marker not yet ``placed``, take part; those whose near groups (group
    ``g``'s: ``near_flat[near_start[g]:near_start[g + 1]]``) hold 2 located markers or more keep
    their results, a rigid one only with 2 markers placed. Returns as :func:`place_children`.
    """
    e_i = np.zeros(0, np.int64)
    e_f = np.zeros(0)
    n_groups = len(n_g)
    todo = np.empty(len(rigid) + len(child_order), np.int64)
    n_t = 0
    for r in range(len(rigid)):
        if open_g[rigid[r]]:
            todo[n_t] = rigid[r]
            n_t += 1
    for r in range(len(child_order)):
        g = child_order[r]
        for s in range(n_g[g]):
            if not placed[member_table[g, s]]:
                todo[n_t] = g
                n_t += 1
                break
    if n_t == 0 or len(lm) < 2:
        return e_i, e_i, e_i, e_f
    counts = np.zeros(n_groups, np.int64)
    for b in range(len(lm)):
        counts[marker_group[lm[b]]] += 1
    accept = np.zeros(n_groups, np.bool_)
    min_pair = np.zeros(n_groups, np.bool_)
    n_ready = 0
    for r in range(n_t):
        g = todo[r]
        near = 0
        for e in range(near_start[g], near_start[g + 1]):
            near += counts[near_flat[e]]
        if near >= 2:
            accept[g] = True
            min_pair[g] = n_g[g] >= 3
            n_ready += 1
    if n_ready == 0:
        return e_i, e_i, e_i, e_f
    return place_group_children(todo[:n_t], placed, member_table, n_g, range_known, range_lo, range_hi, mean, zden,
                                tol, marker_group, d, lm, lp, used, margin, accept, min_pair)
