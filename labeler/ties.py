"""Equally complete candidates of a group, settled by the learned ranges to its neighbours (compiled).

:func:`settle_ties` is the loop of :func:`labeler.neighbours.refine` over
the located (or ambiguous) groups: for a group with several candidates of
the same size on its own or free points (a self-symmetric group: the same
points relabeled), each costs ``chi`` times its residual sum plus the sum of
squared z-scores of its distances to the markers located in other groups;
the cheapest wins when it beats every other by ``margin``, otherwise the
group is ambiguous between those within the margin. The groups are settled
one after the other, each seeing the answers of those before it, exactly as
the dictionaries of :class:`labeler.frame_state.FrameState` would (the
located markers in the order the groups were assigned, then the children).
"""
from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["option_z2", "settle_ties"]


@njit(cache=True, nogil=True)
def option_z2(range_known, mean, zden, d, members, a, lm, lp, n_l):
    """Sum of squared z-scores of assignment ``a``'s distances to the first ``n_l`` located markers; -1 when none is known.

    ``members`` (S,) are the group's markers per slot, ``a`` (S,) its points
    (-1 unseen), ``lm``, ``lp`` (L,) the located markers and their points.
    """
    total = 0.0
    any_known = False
    for s in range(len(a)):
        p = a[s]
        if p < 0:
            continue
        m = members[s]
        for b in range(n_l):
            if range_known[m, lm[b]]:
                any_known = True
                z = (d[p, lp[b]] - mean[m, lm[b]]) / zden[m, lm[b]]
                total += z * z
    return total if any_known else -1.0


@njit(cache=True, nogil=True)
def solution_costs(range_known, mean, zden, d, member_table, sol_start, sol_groups, sol_assign, sol_res, lm, lp, chi):
    """Per answer of a tied component, ``chi`` times its residual sum plus its :func:`option_z2` (compiled).

    Answer n is the entries ``sol_start[n]:sol_start[n + 1]`` (group ``sol_groups``, points
    ``sol_assign`` (E, S), residual ``sol_res``), summed in order. Returns (costs (N,), ok): ok is
    False when some entry has no known range to the located markers ``lm`` (at ``lp``).
    """
    n_sol = len(sol_start) - 1
    costs = np.zeros(n_sol)
    for n in range(n_sol):
        total = 0.0
        for e in range(sol_start[n], sol_start[n + 1]):
            c = option_z2(range_known, mean, zden, d, member_table[sol_groups[e]], sol_assign[e], lm, lp, len(lm))
            if c < 0:
                return costs, False
            total += chi * sol_res[e] + c
        costs[n] = total
    return costs, True


@njit(cache=True, nogil=True)
def settle_ties(member_table, marker_group, range_known, mean, zden, d, grp, assign, n_conf, pen, res,
                a_keys, a_rows, amb_keys, amb_start, amb_opts, ch_m, ch_p, used, chi, margin):
    """Decide, group by group in ``todo``, among its equally complete candidates (compiled).

    Parameters
    ----------
    member_table : (G, S) int64
    marker_group : (M,) int64
    range_known, mean, zden : (M, M)
    d : (K, K) float64, mm
    grp, assign, n_conf, pen, res : (C,), (C, S), (C,), (C,), (C,)
        The frame's candidates (:func:`labeler.engine.search_candidates`).
    a_keys, a_rows : (A,) int64, (A, S) int64
        The assigned groups in the order assigned, and their assignments.
    amb_keys, amb_start, amb_opts : (B,), (B + 1,), (O, S) int64
        The ambiguous groups and their options.
    ch_m, ch_p : (H,) int64
        Observed children and their points, in the order placed.
    used : (K,) bool
        Points used; updated in place.
    chi, margin : float

    Returns
    -------
    todo : (T,) int64
        The groups looked at, ascending: those assigned or ambiguous with 2 candidates or more.
    kind : (T,) int64
        0 nothing to settle, 1 assigned (the first option), 2 ambiguous (all options).
    opts : (T, C, S) int64
        Each decided group's options (cheapest first).
    n_opts : (T,) int64
    n_best : (T,) int64
        Confirmed markers of the first option.
    pe_best : (T,) float64
        Its penalty.
    """
    n_g, s_n = member_table.shape
    n_c = len(grp)
    # the assigned state: a row per group, its place in the assignment order (-1 absent)
    cur = np.full((n_g, s_n), -1, np.int64)
    place = np.full(n_g, -1, np.int64)
    next_place = 0
    for r in range(len(a_keys)):
        cur[a_keys[r]] = a_rows[r]
        place[a_keys[r]] = next_place
        next_place += 1
    amb_row = np.full(n_g, -1, np.int64)
    for r in range(len(amb_keys)):
        amb_row[amb_keys[r]] = r
    # candidates of each group in their order
    n_per = np.zeros(n_g, np.int64)
    for c in range(n_c):
        n_per[grp[c]] += 1
    start = np.zeros(n_g + 1, np.int64)
    for g in range(n_g):
        start[g + 1] = start[g] + n_per[g]
    n_t = 0
    todo = np.empty(n_g, np.int64)
    for g in range(n_g):
        if (place[g] >= 0 or amb_row[g] >= 0) and n_per[g] >= 2:
            todo[n_t] = g
            n_t += 1
    todo = todo[:n_t]
    if n_t == 0:
        return todo, np.zeros(0, np.int64), np.full((0, 1, s_n), -1, np.int64), np.zeros(0, np.int64), \
            np.zeros(0, np.int64), np.zeros(0)
    order = np.argsort(grp, kind="mergesort")
    n_pts = np.zeros(n_c, np.int64)
    for c in range(n_c):
        for s in range(s_n):
            if assign[c, s] >= 0:
                n_pts[c] += 1
    kind = np.zeros(n_t, np.int64)
    opts = np.full((n_t, max(n_c, 1), s_n), -1, np.int64)
    n_opts = np.zeros(n_t, np.int64)
    n_best = np.zeros(n_t, np.int64)
    pe_best = np.zeros(n_t)
    n_k = len(used)
    own = np.zeros(n_k, np.bool_)
    lm = np.empty(n_g * s_n + len(ch_m), np.int64)
    lp = np.empty(n_g * s_n + len(ch_m), np.int64)
    picked = np.empty(max(n_c, 1), np.int64)
    cost = np.empty(max(n_c, 1))
    for t in range(n_t):
        g = todo[t]
        if n_per[g] < 2:
            continue
        # the group's current options
        if place[g] >= 0:
            c_opts = cur[g : g + 1]
        else:
            r = amb_row[g]
            c_opts = amb_opts[amb_start[r] : amb_start[r + 1]]
            absent = False
            for o in range(len(c_opts)):
                empty = True
                for s in range(s_n):
                    if c_opts[o, s] >= 0:
                        empty = False
                if empty:
                    absent = True
            if absent:
                continue  # contested with another group: the group may be absent
        own[:] = False
        n_cur = 0
        for o in range(len(c_opts)):
            cnt = 0
            for s in range(s_n):
                if c_opts[o, s] >= 0:
                    own[c_opts[o, s]] = True
                    cnt += 1
            n_cur = max(n_cur, cnt)
        n_eq = 0
        for q in range(start[g], start[g + 1]):
            if n_pts[order[q]] == n_cur:
                n_eq += 1
        if n_eq < 2:
            continue  # one equally complete candidate at most: nothing to settle
        n_pick = 0
        for q in range(start[g], start[g + 1]):
            i = order[q]
            if n_pts[i] != n_cur:
                continue
            bad = False
            for s in range(s_n):
                p = assign[i, s]
                if p >= 0 and not own[p] and used[p]:
                    bad = True
                    break
            if bad:
                continue
            dup = False
            for u in range(n_pick):
                same = True
                for s in range(s_n):
                    if assign[picked[u], s] != assign[i, s]:
                        same = False
                        break
                if same:
                    dup = True
                    break
            if dup:
                continue
            picked[n_pick] = i
            n_pick += 1
        if n_pick < 2:
            continue
        in_current = False
        for u in range(n_pick):
            for o in range(len(c_opts)):
                same = True
                for s in range(s_n):
                    if assign[picked[u], s] != c_opts[o, s]:
                        same = False
                        break
                if same:
                    in_current = True
        if not in_current:
            continue  # nothing to settle: the costs are not needed
        # located markers but this group's: assigned groups in their order, then the observed children
        n_l = 0
        for pl in range(next_place):
            for h in range(n_g):
                if place[h] == pl and h != g:
                    for s in range(s_n):
                        if cur[h, s] >= 0 and member_table[h, s] >= 0:
                            lm[n_l] = member_table[h, s]
                            lp[n_l] = cur[h, s]
                            n_l += 1
        for e in range(len(ch_m)):
            lm[n_l] = ch_m[e]
            lp[n_l] = ch_p[e]
            n_l += 1
        if n_l == 0:
            continue
        known = True
        for u in range(n_pick):
            i = picked[u]
            c = option_z2(range_known, mean, zden, d, member_table[g], assign[i], lm, lp, n_l)
            if c < 0:
                known = False
                break
            cost[u] = chi * res[i] + c
        if not known:
            continue
        rank = np.argsort(cost[:n_pick], kind="mergesort")
        best = cost[rank[0]]
        n_tied = 0
        for u in range(n_pick):
            if cost[rank[u]] - best <= margin:
                n_tied += 1
        for p in range(n_k):
            if own[p]:
                used[p] = False
        for u in range(n_tied):
            i = picked[rank[u]]
            opts[t, u] = assign[i]
            for s in range(s_n):
                if assign[i, s] >= 0:
                    used[assign[i, s]] = True
        n_opts[t] = n_tied
        i0 = picked[rank[0]]
        n_best[t], pe_best[t] = n_conf[i0], pen[i0]
        if n_tied == 1:
            kind[t] = 1
            cur[g] = assign[i0]
            if place[g] < 0:
                place[g] = next_place
                next_place += 1
        else:
            kind[t] = 2
            place[g] = -1
    return todo, kind, opts, n_opts, n_best, pe_best
