"""One consistent answer for a frame: weighted set packing over group candidates.

Each candidate gives one group an assignment of observed points. Two
candidates conflict when they are of the same group or share a point. The
answer is the set of pairwise compatible candidates of largest total weight
(weight = confirmed markers minus a small residual term), found exactly by
branch and bound inside each connected component of the conflict graph
(components are small: a group's own alternatives, and congruent triangles
across groups), with every solution within ``margin`` of the best kept, so
that ties (self-symmetric groups, triangles that fit two groups) are seen and
never guessed.

:func:`packing_plan` is the engine's whole step 4 in one compiled call (the
rows, their weights, the components and every component's solutions, in
the order :func:`near_optimal_packings` gives them); the Python
:func:`component_packings` is the reference it follows, and orders the
rare components whose weights or totals tie exactly (Python orders those by
set iteration).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from labeler.distances import grow_int

__all__ = ["near_optimal_packings", "component_packings", "packing_plan", "selection_rows"]


def near_optimal_packings(
    group: np.ndarray,
    assign: np.ndarray,
    weight: np.ndarray,
    *,
    margin: float,
    max_solutions: int = 32,
    max_nodes: int = 5000,
) -> list[list[tuple[int, ...]]]:
    """Best and near-best compatible sets of candidates, per conflict component.

    Parameters
    ----------
    group : (C,) int64
        Group of each candidate.
    assign : (C, S) int64
        Point index per group slot, -1 where none.
    weight : (C,) float64
        Positive weight of each candidate.
    margin : float
        Solutions whose total weight is within ``margin`` of the component's
        best are returned too.
    max_solutions, max_nodes : int
        Bounds on the search per component; when ``max_nodes`` is reached the
        best found so far (greedy order first) is returned.

    Returns
    -------
    list of list of tuple of int
        Per component (strongest first: by its best candidate's weight), its
        solutions (best first), each a tuple of candidate indices; a
        component whose best is unique has one solution.

    Examples
    --------
    >>> import numpy as np
    >>> g = np.array([0, 0, 1])
    >>> a = np.array([[0, 1, 2], [3, 4, 5], [2, 6, 7]])
    >>> near_optimal_packings(g, a, np.array([3.0, 2.5, 3.0]), margin=0.1)
    [[(1, 2)]]
    """
    if len(group) == 0:
        return []
    # components of the conflict graph (same group, or a shared point): compiled union-find, the
    # components strongest first (their best candidate's weight), each best candidate first
    group = np.asarray(group, dtype=np.int64)
    assign = np.asarray(assign, dtype=np.int64)
    weight = np.asarray(weight, dtype=np.float64)
    order, start, settled = _component_order(group, assign, weight, float(margin))
    order_l, start_l, settled_l = order.tolist(), start.tolist(), settled.tolist()
    out = []
    for q in range(len(settled_l)):
        comp = order_l[start_l[q]:start_l[q + 1]]
        if settled_l[q]:  # one candidate, or one group's alternatives with a clear winner
            out.append([(comp[0],)])
        else:
            out.append(component_packings(group, assign, weight, comp, margin=margin, max_solutions=max_solutions,
                                          max_nodes=max_nodes))
    return out


def component_packings(group, assign, weight, comp, *, margin, max_solutions=32, max_nodes=5000):
    """The best and near-best packings of one conflict component (branch and bound, compiled).

    Parameters
    ----------
    group, assign, weight
        As :func:`near_optimal_packings`.
    comp : list of int
        The component's candidates, best (largest weight) first, as
        :func:`packing_plan` orders them.
    margin, max_solutions, max_nodes
        As :func:`near_optimal_packings`.

    Returns
    -------
    list of tuple of int
        Its solutions (best first), each a sorted tuple of candidate indices.
    """
    idx = comp
    k = len(idx)
    grp = group[idx].tolist()
    w = weight[idx].tolist()
    # branch group by group (best groups first): each of its unblocked candidates, or none;
    # bound: the total so far plus the best unblocked candidate of every group still open
    of_group: dict = {}
    for t in range(k):
        of_group.setdefault(grp[t], []).append(t)
    # the component is weight-descending: each group's first candidate is its best
    best_w = {x: w[ts[0]] for x, ts in of_group.items()}
    order_g = sorted(set(grp), key=lambda x: -best_w[x])
    cand_of = [of_group[x] for x in order_g]  # positions, weight-descending
    lv_start = np.cumsum([0] + [len(c) for c in cand_of])
    ia = np.asarray(idx, dtype=np.int64)
    f_tot, f_sol, f_len = _branch_and_bound(group[ia], assign[ia], np.asarray(w), lv_start,
                                            np.asarray([t for c in cand_of for t in c], dtype=np.int64),
                                            float(margin), int(max_nodes), 8 * int(max_solutions))
    found = [(tt, tuple(row[:n])) for tt, row, n in zip(f_tot.tolist(), f_sol.tolist(), f_len.tolist())]
    top = max(s for s, _ in found)
    sols = sorted({sol for s, sol in found if s >= top - margin}, key=lambda sol: -sum(w[t] for t in sol))
    # drop non-maximal duplicates of a better solution (a subset of another kept solution)
    keep = []
    for sol in sols:
        ss = set(sol)
        if not any(ss < set(o) for o in sols):
            keep.append(tuple(sorted(idx[t] for t in sol)))
    return keep[:max_solutions]


def packing_plan(group, assign, penalty, residual, taken_group, used, min_confirmed, *, lam, margin,
                 max_solutions=32, max_nodes=5000):
    """The packings of a frame's candidates, in one compiled pass.

    :func:`selection_rows`, then each row's weight ``1 + 5 (n_confirmed - 3)
    - lam * min(residual, 12)``, then the components of
    :func:`near_optimal_packings` (strongest first, each best candidate
    first), each solved: one solution for a component settled alone (a
    single candidate, or one group's alternatives with a clear winner),
    otherwise the solutions of :func:`component_packings`, computed
    compiled. A component whose groups' best weights, or whose kept
    solutions' totals, tie exactly is left to :func:`component_packings`
    (``fallback``): Python orders such ties by set iteration, and the answer
    must not depend on which code ordered them. The points of every
    component solved here are marked in ``used`` (in place).

    Returns
    -------
    group, assign, penalty, residual, n_confirmed, weight : (C,) arrays, assign (C, S)
        The rows (:func:`selection_rows`) and their weights.
    order, start : (C,), (Q + 1,) int64
        Component q's candidates are ``order[start[q]:start[q + 1]]``, best first.
    sol_start : (Q + 1,) int64
        Component q's solutions are ``sol_start[q]:sol_start[q + 1]`` (none when ``fallback[q]``).
    entry_start, entry : (N + 1,), (E,) int64
        Solution n's candidates are ``entry[entry_start[n]:entry_start[n + 1]]`` (ascending).
    fallback : (Q,) bool
    """
    return _packing_plan(np.asarray(group, dtype=np.int64), np.asarray(assign, dtype=np.int64),
                         np.asarray(penalty, dtype=np.float64), np.asarray(residual, dtype=np.float64),
                         taken_group, used, np.asarray(min_confirmed, dtype=np.int64), float(lam), float(margin),
                         int(max_solutions), int(max_nodes))


@njit(cache=True, nogil=True)
def _packing_plan(group, assign, penalty, residual, taken_group, used, min_confirmed, lam, margin, max_solutions,
                  max_nodes):
    g, a, pe, re, nc = _selection_rows(group, assign, penalty, residual, taken_group, used, min_confirmed)
    n = len(g)
    weight = np.empty(n)
    for i in range(n):
        weight[i] = 1.0 + 5.0 * (nc[i] - 3) - lam * min(re[i], 12.0)
    if n == 0:
        z = np.zeros(0, np.int64)
        return g, a, pe, re, nc, weight, z, np.zeros(1, np.int64), np.zeros(1, np.int64), np.zeros(1, np.int64), z, \
            np.zeros(0, np.bool_)
    order, start, settled = _component_order(g, a, weight, margin)
    n_comp = len(settled)
    s_n = a.shape[1]
    sol_start = np.zeros(n_comp + 1, np.int64)
    entry_start = np.zeros(n + 1, np.int64)  # grown below when needed
    entry = np.empty(n, np.int64)
    fallback = np.zeros(n_comp, np.bool_)
    n_sol = 0
    n_ent = 0
    for q in range(n_comp):
        comp = order[start[q]:start[q + 1]]
        if settled[q]:
            sols_e, sols_s = comp[:1].copy(), np.array([0, 1], np.int64)
        else:
            sols_e, sols_s, ok = _solve_component(g, a, weight, comp, margin, max_nodes, max_solutions)
            if not ok:
                fallback[q] = True
                sol_start[q + 1] = n_sol
                continue
        m = len(sols_s) - 1
        while n_sol + m + 1 > len(entry_start):
            entry_start = grow_int(entry_start, 2 * len(entry_start))
        while n_ent + len(sols_e) > len(entry):
            entry = grow_int(entry, 2 * len(entry) + 1)
        for j in range(m):
            entry_start[n_sol + j + 1] = n_ent + sols_s[j + 1]
        entry[n_ent:n_ent + len(sols_e)] = sols_e
        for r in sols_e:
            for s in range(s_n):
                if a[r, s] >= 0:
                    used[a[r, s]] = True
        n_sol += m
        n_ent += len(sols_e)
        sol_start[q + 1] = n_sol
    return g, a, pe, re, nc, weight, order, start, sol_start, entry_start[:n_sol + 1].copy(), entry[:n_ent].copy(), \
        fallback


@njit(cache=True, nogil=True)
def _solve_component(group, assign, weight, comp, margin, max_nodes, max_solutions):
    """:func:`component_packings` compiled: (entries, solution starts, ok); ok False on an exact tie."""
    k = len(comp)
    # groups in order of first appearance (the component is weight-descending: a group's first is its best)
    grp_ids = np.empty(k, np.int64)
    best_w = np.empty(k)
    lv_of = np.empty(k, np.int64)
    n_grp = 0
    for t in range(k):
        x = group[comp[t]]
        j = -1
        for u in range(n_grp):
            if grp_ids[u] == x:
                j = u
                break
        if j < 0:
            j = n_grp
            grp_ids[j] = x
            best_w[j] = weight[comp[t]]
            n_grp += 1
        lv_of[t] = j
    for u in range(n_grp):  # exact ties between groups' best weights: Python's set order decides
        for v in range(u):
            if best_w[u] == best_w[v]:
                return np.zeros(0, np.int64), np.zeros(1, np.int64), False
    lv_order = np.argsort(-best_w[:n_grp])
    lv_rank = np.empty(n_grp, np.int64)
    for r in range(n_grp):
        lv_rank[lv_order[r]] = r
    lv_start = np.zeros(n_grp + 1, np.int64)
    for t in range(k):
        lv_start[lv_rank[lv_of[t]] + 1] += 1
    for r in range(n_grp):
        lv_start[r + 1] += lv_start[r]
    fill = lv_start[:n_grp].copy()
    lv_cand = np.empty(k, np.int64)
    for t in range(k):
        r = lv_rank[lv_of[t]]
        lv_cand[fill[r]] = t
        fill[r] += 1
    w = weight[comp]
    f_tot, f_sol, f_len = _branch_and_bound(group[comp], assign[comp], w, lv_start, lv_cand, margin, max_nodes,
                                            8 * max_solutions)
    nf = len(f_tot)
    top = -np.inf
    for i in range(nf):
        top = max(top, f_tot[i])
    kept = np.empty(nf, np.int64)
    n_kept = 0
    for i in range(nf):
        if f_tot[i] >= top - margin:
            dup = False
            for j in range(n_kept):
                e = kept[j]
                if f_len[e] == f_len[i]:
                    same = True
                    for c in range(f_len[i]):
                        if f_sol[e, c] != f_sol[i, c]:
                            same = False
                            break
                    if same:
                        dup = True
                        break
            if not dup:
                kept[n_kept] = i
                n_kept += 1
    kept = kept[:n_kept]
    tots = f_tot[kept]
    for u in range(n_kept):  # exact ties between totals: Python's set order decides
        for v in range(u):
            if tots[u] == tots[v]:
                return np.zeros(0, np.int64), np.zeros(1, np.int64), False
    kept = kept[np.argsort(-tots)]
    # drop a solution that is a strict subset of another kept solution
    member = np.zeros((n_kept, k), np.bool_)
    for u in range(n_kept):
        for c in range(f_len[kept[u]]):
            member[u, f_sol[kept[u], c]] = True
    out_e = np.empty(n_kept * max(n_grp, 1), np.int64)
    out_s = np.zeros(n_kept + 1, np.int64)
    m = 0
    e = 0
    for u in range(n_kept):
        if m == max_solutions:
            break
        lu = f_len[kept[u]]
        strict_sub = False
        for v in range(n_kept):
            lv = f_len[kept[v]]
            if v == u or lv <= lu:
                continue
            sub = True
            for c in range(lu):
                if not member[v, f_sol[kept[u], c]]:
                    sub = False
                    break
            if sub:
                strict_sub = True
                break
        if strict_sub:
            continue
        rows = np.sort(comp[f_sol[kept[u], :lu]])
        out_e[e:e + lu] = rows
        e += lu
        m += 1
        out_s[m] = e
    return out_e[:e], out_s[:m + 1], True


@njit(cache=True, nogil=True)
def _component_order(group, assign, weight, margin):
    """Conflict components, strongest first, each best candidate first; which are settled alone.

    Returns ``order (C,)`` (the candidates, component by component), ``start (n + 1,)`` (where
    each component begins) and ``settled (n,)`` (a single candidate, or one group's alternatives
    whose best beats the next by more than ``margin``). Components are ordered by their best
    weight (larger first), then by their best candidate's index; within one, by weight (larger
    first), then index.
    """
    c = len(group)
    roots = _components(group, assign)
    # members of each component, in index order, components in order of first member
    comp_of = np.full(c, -1, np.int64)
    n_comp = 0
    root_comp = np.full(c, -1, np.int64)
    for i in range(c):
        r = roots[i]
        if root_comp[r] < 0:
            root_comp[r] = n_comp
            n_comp += 1
        comp_of[i] = root_comp[r]
    size = np.zeros(n_comp + 1, np.int64)
    for i in range(c):
        size[comp_of[i] + 1] += 1
    for q in range(n_comp):
        size[q + 1] += size[q]
    fill = size[:n_comp].copy()
    flat = np.empty(c, np.int64)
    for i in range(c):
        flat[fill[comp_of[i]]] = i
        fill[comp_of[i]] += 1
    # within each component: weight descending, stable
    for q in range(n_comp):
        seg = flat[size[q]:size[q + 1]]
        o = np.argsort(-weight[seg], kind="mergesort")
        flat[size[q]:size[q + 1]] = seg[o]
    # components by (-best weight, best index)
    first = np.empty(n_comp, np.int64)
    for q in range(n_comp):
        first[q] = flat[size[q]]
    o = np.argsort(first, kind="mergesort")
    o = o[np.argsort(-weight[first[o]], kind="mergesort")]
    order = np.empty(c, np.int64)
    start = np.zeros(n_comp + 1, np.int64)
    settled = np.zeros(n_comp, np.bool_)
    pos = 0
    for e in range(n_comp):
        q = o[e]
        n = size[q + 1] - size[q]
        order[pos:pos + n] = flat[size[q]:size[q + 1]]
        if n == 1:
            settled[e] = True
        else:
            one = True
            for t in range(size[q] + 1, size[q + 1]):
                if group[flat[t]] != group[flat[size[q]]]:
                    one = False
                    break
            settled[e] = one and weight[flat[size[q]]] - weight[flat[size[q] + 1]] > margin
        pos += n
        start[e + 1] = pos
    return order, start, settled


@njit(cache=True, nogil=True)
def _components(group, assign):
    """Component root of each candidate (C,) in the conflict graph: same group, or a shared point."""
    c = len(group)
    parent = np.arange(c)
    g_owner = np.full(group.max() + 1 if c else 1, -1, np.int64)
    p_owner = np.full(assign.max() + 2 if c else 1, -1, np.int64)
    for i in range(c):
        for k in range(assign.shape[1] + 1):
            if k == 0:
                owner = g_owner
                key = group[i]
            else:
                key = assign[i, k - 1]
                if key < 0:
                    continue
                owner = p_owner
            j = owner[key]
            if j < 0:
                owner[key] = i
                continue
            ri = i
            while parent[ri] != ri:
                parent[ri] = parent[parent[ri]]
                ri = parent[ri]
            rj = j
            while parent[rj] != rj:
                parent[rj] = parent[parent[rj]]
                rj = parent[rj]
            if ri != rj:
                parent[ri] = rj
    roots = np.empty(c, np.int64)
    for i in range(c):
        r = i
        while parent[r] != r:
            r = parent[r]
        roots[i] = r
    return roots


def selection_rows(group, assign, penalty, residual, taken_group, used, min_confirmed):
    """The candidates that enter the packing, and their copies without a point another group's candidate shares.

    Parameters
    ----------
    group : (C,) int64
    assign : (C, S) int64
        Point per group slot (-1 none).
    penalty, residual : (C,) float64
    taken_group : (G,) bool
        Groups already settled (their candidates are dropped).
    used : (K,) bool
        Points already taken (dropped from every assignment).
    min_confirmed : (G,) int64
        Markers a candidate of each group must keep.

    Returns
    -------
    group, assign, penalty, residual, n_confirmed
        The candidates left (in their order), then, for two candidates of
        different groups sharing one point, a copy of each (with more than
        3 markers) without it; identical (group, assignment) rows once (the
        first).
    """
    return _selection_rows(np.asarray(group, dtype=np.int64), np.asarray(assign, dtype=np.int64),
                           np.asarray(penalty, dtype=np.float64), np.asarray(residual, dtype=np.float64),
                           taken_group, used, np.asarray(min_confirmed, dtype=np.int64))


@njit(cache=True, nogil=True)
def _selection_rows(group, assign, penalty, residual, taken_group, used, min_confirmed):
    n, s_n = assign.shape
    a = assign.copy()
    nc = np.zeros(n, np.int64)
    keep = np.zeros(n, np.bool_)
    n_keep = 0
    for i in range(n):
        for s in range(s_n):
            p = a[i, s]
            if p >= 0 and used[p]:
                a[i, s] = -1
            if a[i, s] >= 0:
                nc[i] += 1
        keep[i] = not taken_group[group[i]] and nc[i] >= min_confirmed[group[i]]
        if keep[i]:
            n_keep += 1
    idx = np.flatnonzero(keep)
    g1, a1, pe1, re1, nc1 = group[idx], a[idx], penalty[idx], residual[idx], nc[idx]
    # occurrences of points, row-major, sorted by point (stable)
    n_occ = 0
    for i in range(n_keep):
        for s in range(s_n):
            if a1[i, s] >= 0:
                n_occ += 1
    occ_r = np.empty(n_occ, np.int64)
    occ_c = np.empty(n_occ, np.int64)
    occ_p = np.empty(n_occ, np.int64)
    o = 0
    for i in range(n_keep):
        for s in range(s_n):
            if a1[i, s] >= 0:
                occ_r[o], occ_c[o], occ_p[o] = i, s, a1[i, s]
                o += 1
    order = np.argsort(occ_p, kind="mergesort")
    src = np.empty(2 * n_occ, np.int64)
    col = np.empty(2 * n_occ, np.int64)
    n_extra = 0
    for t in range(n_occ - 1):
        u, v = order[t], order[t + 1]
        if occ_p[u] != occ_p[v] or g1[occ_r[u]] == g1[occ_r[v]]:
            continue
        for w in (u, v):
            r = occ_r[w]
            if nc1[r] > 3:
                src[n_extra], col[n_extra] = r, occ_c[w]
                n_extra += 1
    if n_extra == 0:
        return g1, a1, pe1, re1, nc1
    m = n_keep + n_extra
    g2 = np.empty(m, np.int64)
    a2 = np.empty((m, s_n), np.int64)
    pe2 = np.empty(m)
    re2 = np.empty(m)
    g2[:n_keep], a2[:n_keep], pe2[:n_keep], re2[:n_keep] = g1, a1, pe1, re1
    for e in range(n_extra):
        r = src[e]
        g2[n_keep + e] = g1[r]
        a2[n_keep + e] = a1[r]
        a2[n_keep + e, col[e]] = -1
        pe2[n_keep + e] = pe1[r]
        re2[n_keep + e] = re1[r]
    first = np.ones(m, np.bool_)
    for i in range(m):
        for j in range(i):
            if first[j] and g2[j] == g2[i]:
                same = True
                for s in range(s_n):
                    if a2[i, s] != a2[j, s]:
                        same = False
                        break
                if same:
                    first[i] = False
                    break
    sel = np.flatnonzero(first)
    nc2 = np.zeros(len(sel), np.int64)
    for q in range(len(sel)):
        for s in range(s_n):
            if a2[sel[q], s] >= 0:
                nc2[q] += 1
    return g2[sel], a2[sel], pe2[sel], re2[sel], nc2


@njit(cache=True, nogil=True)
def _branch_and_bound(group, assign, w, lv_start, lv_cand, margin, max_nodes, max_found):
    """Depth-first branch and bound over one conflict component (compiled).

    Level by level (``lv_cand[lv_start[l]:lv_start[l + 1]]`` are level l's
    candidates, weight-descending): each unblocked candidate, then none; a
    branch is cut when its total plus the best unblocked candidate of every
    open level falls below the best found minus ``margin``. Leaves within
    ``margin`` of the best so far are recorded, in the order found (at most
    ``max_found``); after ``max_nodes`` nodes every node is a leaf.

    Returns (totals (F,), chosen candidate positions (F, levels) padded, their counts (F,)).
    """
    k = len(w)
    n_lv = len(lv_start) - 1
    s_n = assign.shape[1]
    # conflicts (same group, or a shared point) as adjacency lists (CSR), from the candidates of each key
    n_keys_p = 0
    for t in range(k):
        for a in range(s_n):
            n_keys_p = max(n_keys_p, assign[t, a] + 1)
    conf = np.zeros((k, k), np.bool_)
    for t in range(k):  # same group
        for u in range(t):
            if group[u] == group[t]:
                conf[t, u] = True
                conf[u, t] = True
    of_point_start = np.zeros(n_keys_p + 1, np.int64)
    for t in range(k):
        for a in range(s_n):
            if assign[t, a] >= 0:
                of_point_start[assign[t, a] + 1] += 1
    for p in range(n_keys_p):
        of_point_start[p + 1] += of_point_start[p]
    fill = of_point_start[:n_keys_p].copy()
    of_point = np.empty(max(of_point_start[n_keys_p], 1), np.int64)
    for t in range(k):
        for a in range(s_n):
            p = assign[t, a]
            if p >= 0:
                of_point[fill[p]] = t
                fill[p] += 1
    for p in range(n_keys_p):
        for x in range(of_point_start[p], of_point_start[p + 1]):
            for y in range(x + 1, of_point_start[p + 1]):
                t, u = of_point[x], of_point[y]
                if t != u:
                    conf[t, u] = True
                    conf[u, t] = True
    adj_start = np.zeros(k + 1, np.int64)
    for t in range(k):
        c = 0
        for u in range(k):
            if conf[t, u]:
                c += 1
        adj_start[t + 1] = adj_start[t] + c
    adj = np.empty(max(adj_start[k], 1), np.int64)
    for t in range(k):
        e = adj_start[t]
        for u in range(k):
            if conf[t, u]:
                adj[e] = u
                e += 1
    cnt = np.zeros(k, np.int64)
    chosen = np.empty(max(n_lv, 1), np.int64)
    n_chosen = 0
    pos = np.zeros(n_lv + 1, np.int64)
    picked = np.full(n_lv + 1, -1, np.int64)
    tot = np.zeros(n_lv + 2)
    f_tot = np.empty(max_found)
    f_sol = np.full((max_found, max(n_lv, 1)), -1, np.int64)
    f_len = np.zeros(max_found, np.int64)
    nf = 0
    best = -np.inf
    nodes = 0
    level = 0
    entering = True
    while True:
        if entering:
            entering = False
            nodes += 1
            leaf = level == n_lv or nodes > max_nodes
            if leaf:
                if tot[level] >= best - margin and nf < max_found:
                    f_tot[nf] = tot[level]
                    for c in range(n_chosen):
                        f_sol[nf, c] = chosen[c]
                    f_len[nf] = n_chosen
                    nf += 1
                best = max(best, tot[level])
                level -= 1
                if level < 0:
                    break
                continue
            bnd = 0.0
            for lv in range(level, n_lv):
                for q in range(lv_start[lv], lv_start[lv + 1]):
                    t = lv_cand[q]
                    if cnt[t] == 0:
                        bnd += w[t]
                        break
            if tot[level] + bnd < best - margin:
                level -= 1
                if level < 0:
                    break
                continue
            pos[level] = 0
            picked[level] = -1
        t = picked[level]
        if t >= 0:  # back from the branch that took t
            for e in range(adj_start[t], adj_start[t + 1]):
                cnt[adj[e]] -= 1
            n_chosen -= 1
            picked[level] = -1
        n_here = lv_start[level + 1] - lv_start[level]
        moved = False
        while pos[level] < n_here:
            t = lv_cand[lv_start[level] + pos[level]]
            pos[level] += 1
            if cnt[t] == 0:
                for e in range(adj_start[t], adj_start[t + 1]):
                    cnt[adj[e]] += 1
                chosen[n_chosen] = t
                n_chosen += 1
                picked[level] = t
                tot[level + 1] = tot[level] + w[t]
                level += 1
                entering = True
                moved = True
                break
        if moved:
            continue
        if pos[level] == n_here:  # the branch without this level's group
            pos[level] = n_here + 1
            tot[level + 1] = tot[level]
            level += 1
            entering = True
            continue
        level -= 1
        if level < 0:
            break
    return f_tot[:nf], f_sol[:nf], f_len[:nf]
