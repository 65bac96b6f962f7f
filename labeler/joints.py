"""The skeleton check's core: where two located rigid groups put their learned joint centre.

A marker set fitted from trajectories knows, for a rigid group and its
rigid parent, the joint centre in both groups' model frames
(:class:`labeler.tables.SearchTables` ``joint_*``). Given the groups
located in a frame (their point per slot), :func:`joint_edges` fits each
group's pose to its points and tells, joint by joint, whether the two poses
place the centre within the joint's gate of each other. Compiled (numba):
:mod:`labeler.neighbours` calls it several times per frame, so the poses are
kept in a per-frame cache (:func:`pose_cache`, :func:`cached_pose`: a group's
pose is fitted once per assignment) that the answer's estimates
(:func:`labeler.engine.assemble`) read too. :func:`settle_joints` is the
whole skeleton check (:func:`labeler.neighbours.check_joints`) in one call.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from labeler.rigid import pose_fit
from labeler.tables import SearchTables

__all__ = ["joint_edges", "joint_tallies", "pose_cache", "cached_pose", "cached_poses", "settle_joints"]


def pose_cache(n_groups: int, slots: int):
    """An empty per-frame pose cache: ``(key (G, S) int64, rotation (G, 3, 3), translation (G, 3))``.

    ``key[g]`` is the assignment (point per slot) group g's pose was fitted to, -2 for none yet.
    """
    key = np.empty((n_groups, slots), dtype=np.int64)
    key.fill(-2)
    return key, np.zeros((n_groups, 3, 3)), np.zeros((n_groups, 3))


@njit(cache=True, nogil=True)
def cached_pose(g, a_row, model, member_table, x, key, rot, trans):
    """Make ``rot[g]``, ``trans[g]`` the pose of group ``g`` fitted to assignment ``a_row`` (S,) (compiled).

    The weighted fit (:func:`labeler.rigid.pose_fit`) of the group's model onto its observed points
    ``x[a_row]``, once per assignment: when ``key[g]`` already equals ``a_row`` nothing is fitted.
    """
    slots = member_table.shape[1]
    same = True
    for s in range(slots):
        if key[g, s] != a_row[s]:
            same = False
            break
    if same:
        return
    q = np.empty((slots, 3))
    w = np.zeros(slots)
    for s in range(slots):
        p = a_row[s]
        ok = p >= 0 and member_table[g, s] >= 0
        w[s] = 1.0 if ok else 0.0
        for c in range(3):
            q[s, c] = x[max(p, 0), c]
    rot[g], trans[g] = pose_fit(model[g], q, w)
    for s in range(slots):
        key[g, s] = a_row[s]


@njit(cache=True, nogil=True)
def cached_poses(groups, assign, model, member_table, x, key, rot, trans):
    """:func:`cached_pose` of each ``groups[r]`` with ``assign[r]``; their rotations (R, 3, 3) and translations (R, 3)."""
    out_r = np.empty((len(groups), 3, 3))
    out_t = np.empty((len(groups), 3))
    for r in range(len(groups)):
        cached_pose(groups[r], assign[r], model, member_table, x, key, rot, trans)
        out_r[r] = rot[groups[r]]
        out_t[r] = trans[groups[r]]
    return out_r, out_t


def joint_edges(tables: SearchTables, x: np.ndarray, groups: np.ndarray, assign: np.ndarray, cache=None):
    """The learned joints between located rigid groups, and which of them disagree.

    Parameters
    ----------
    tables : SearchTables
    x : (K, 3) float64, mm
        The frame's points.
    groups : (P,) int64
        Located groups (distinct); those of fewer than 3 markers, or showing
        fewer than 3, take no part.
    assign : (P, S) int64
        Point index per group slot, -1 unseen.
    cache : tuple, optional
        The frame's :func:`pose_cache` (poses fitted here are kept in it).

    Returns
    -------
    edges : (E,) int64
        Rows of the joint tables, ascending.
    bad : (E,) bool
        The two groups' poses put the joint centre farther apart than its gate.
    """
    key, rot, trans = cache if cache is not None else pose_cache(tables.n_groups, tables.slots)
    return _joint_edges(tables.n_g, tables.member_table, tables.model, x, groups, assign, tables.joint_child,
                        tables.joint_parent, tables.joint_in_group, tables.joint_in_parent, tables.joint_gate, key, rot,
                        trans)


@njit(cache=True, nogil=True)
def posable_rows(n_g, groups, assign, n_groups):
    """(n_groups,) int64: the row of ``groups``/``assign`` of each group able to pose (3 markers or more in
    its group, 3 or more of them located), -1 for the others.

    Parameters
    ----------
    n_g : (G,) int64
        Markers of each group.
    groups : (R,) int64
        Group of each located row.
    assign : (R, S) int64
        Point of each slot of the row's group (-1: none).
    n_groups : int
        G.
    """
    row = np.full(n_groups, -1, np.int64)
    for r in range(len(groups)):
        g = groups[r]
        seen = 0
        for s in range(assign.shape[1]):
            if assign[r, s] >= 0:
                seen += 1
        if n_g[g] >= 3 and seen >= 3:
            row[g] = r
    return row


@njit(cache=True, nogil=True)
def _joint_edges(n_g, member_table, model, x, groups, assign, joint_child, joint_parent, joint_in_group,
                 joint_in_parent, joint_gate, key, rot, trans):
    n_groups = len(n_g)
    row = posable_rows(n_g, groups, assign, n_groups)
    n_j = len(joint_child)
    is_edge = np.zeros(n_j, np.bool_)
    for k in range(n_j):
        is_edge[k] = row[joint_child[k]] >= 0 and row[joint_parent[k]] >= 0
    edges = np.flatnonzero(is_edge)
    bad = np.zeros(len(edges), np.bool_)
    if len(edges) == 0:
        return edges, bad
    for e in range(len(edges)):
        k = edges[e]
        for g in (joint_child[k], joint_parent[k]):
            cached_pose(g, assign[row[g]], model, member_table, x, key, rot, trans)
        c_, p_ = joint_child[k], joint_parent[k]
        dist2 = 0.0
        for i in range(3):
            xc = (rot[c_, i, 0] * joint_in_group[k, 0] + rot[c_, i, 1] * joint_in_group[k, 1]
                  + rot[c_, i, 2] * joint_in_group[k, 2]) + trans[c_, i]
            xp = (rot[p_, i, 0] * joint_in_parent[k, 0] + rot[p_, i, 1] * joint_in_parent[k, 1]
                  + rot[p_, i, 2] * joint_in_parent[k, 2]) + trans[p_, i]
            dist2 += (xc - xp) * (xc - xp)
        bad[e] = np.sqrt(dist2) > joint_gate[k]
    return edges, bad


def joint_tallies(tables: SearchTables, x: np.ndarray, groups: np.ndarray, assign: np.ndarray, sol_start: np.ndarray,
                  sol_groups: np.ndarray, sol_assign: np.ndarray, cache=None):
    """Per answer of a tied component, its (agreeing, broken) learned joints with the located groups.

    Parameters
    ----------
    tables : SearchTables
    x : (K, 3) float64, mm
    groups, assign : (P,), (P, S) int64
        The located groups and their points per slot.
    sol_start : (N + 1,) int64
        Answer n is the entries ``sol_start[n]:sol_start[n + 1]`` of ``sol_groups``, ``sol_assign``
        ((E,), (E, S)); an entry takes the place of the located answer of its group.
    cache : tuple, optional
        The frame's :func:`pose_cache`.

    Returns
    -------
    agree, broken : (N,) int64
        Counts over :func:`joint_edges` of the located groups with the answer's entries.
    """
    key, rot, trans = cache if cache is not None else pose_cache(tables.n_groups, tables.slots)
    return _joint_tallies(tables.n_g, tables.member_table, tables.model, x, groups, assign, sol_start, sol_groups,
                          sol_assign, tables.joint_child, tables.joint_parent, tables.joint_in_group,
                          tables.joint_in_parent, tables.joint_gate, key, rot, trans)


@njit(cache=True, nogil=True)
def _joint_tallies(n_g, member_table, model, x, groups, assign, sol_start, sol_groups, sol_assign, joint_child,
                   joint_parent, joint_in_group, joint_in_parent, joint_gate, key, rot, trans):
    """(agree, broken) per answer: :func:`_joint_edges` of the located groups with the answer's entries.

    The located groups' poses come from the frame's cache; each distinct entry (group, points) is
    fitted once for all the answers that hold it (the same fit :func:`cached_pose` makes), so that
    the answers of a tie do not refit each other's groups in turn.
    """
    n_sol = len(sol_start) - 1
    agree = np.zeros(n_sol, np.int64)
    broken = np.zeros(n_sol, np.int64)
    n_groups = len(n_g)
    s_n = member_table.shape[1]
    n_e = len(sol_groups)
    rep = np.empty(n_e, np.int64)  # first entry of the same group and points
    for e in range(n_e):
        rep[e] = e
        for f in range(e):
            if rep[f] == f and sol_groups[f] == sol_groups[e]:
                same = True
                for s in range(s_n):
                    if sol_assign[f, s] != sol_assign[e, s]:
                        same = False
                        break
                if same:
                    rep[e] = f
                    break
    e_rot = np.empty((n_e, 3, 3))
    e_trans = np.empty((n_e, 3))
    fitted = np.zeros(n_e, np.bool_)
    q = np.empty((s_n, 3))
    w = np.zeros(s_n)
    row_g = posable_rows(n_g, groups, assign, n_groups)  # located row of each group able to pose
    src = np.empty(n_groups, np.int64)  # per group in an answer: -1 none, r >= 0 located row, -2 - e entry e
    xc = np.empty(3)
    xp = np.empty(3)
    n_j = len(joint_child)
    for n in range(n_sol):
        src[:] = -1
        for g in range(n_groups):
            if row_g[g] >= 0:
                src[g] = row_g[g]
        for e in range(sol_start[n], sol_start[n + 1]):
            g = sol_groups[e]
            seen = 0
            for s in range(s_n):
                if sol_assign[e, s] >= 0:
                    seen += 1
            src[g] = -2 - e if (n_g[g] >= 3 and seen >= 3) else -1
        for k in range(n_j):
            c_, p_ = joint_child[k], joint_parent[k]
            if src[c_] == -1 or src[p_] == -1:
                continue
            dist2 = 0.0
            for side in range(2):
                g = c_ if side == 0 else p_
                if src[g] >= 0:
                    cached_pose(g, assign[src[g]], model, member_table, x, key, rot, trans)
                    rg, tg = rot[g], trans[g]
                else:
                    e = rep[-2 - src[g]]
                    if not fitted[e]:
                        w[:] = 0.0
                        for s in range(s_n):
                            p = sol_assign[e, s]
                            w[s] = 1.0 if (p >= 0 and member_table[g, s] >= 0) else 0.0
                            for c in range(3):
                                q[s, c] = x[max(p, 0), c]
                        e_rot[e], e_trans[e] = pose_fit(model[g], q, w)
                        fitted[e] = True
                    rg, tg = e_rot[e], e_trans[e]
                j = joint_in_group[k] if side == 0 else joint_in_parent[k]
                out = xc if side == 0 else xp
                for i in range(3):
                    out[i] = (rg[i, 0] * j[0] + rg[i, 1] * j[1] + rg[i, 2] * j[2]) + tg[i]
            for i in range(3):
                dist2 += (xc[i] - xp[i]) * (xc[i] - xp[i])
            if np.sqrt(dist2) > joint_gate[k]:
                broken[n] += 1
            else:
                agree[n] += 1
    return agree, broken


@njit(cache=True, nogil=True)
def settle_joints(keys, rows, n_conf, used, n_g, member_table, model, x, joint_child, joint_parent, joint_in_group,
                  joint_in_parent, joint_gate, key, rot, trans):
    """The skeleton check over the assigned groups (compiled; ``used`` and the pose cache updated in place).

    Parameters
    ----------
    keys, rows, n_conf : (A,), (A, S), (A,) int64
        The assigned groups in the order assigned, their points per slot, their confirmed markers.
    used : (K,) bool
        Points used; a dropped group's points are freed.

    Returns
    -------
    dropped : (A,) bool
        The groups dropped, one disagreeing joint after the other: of the two groups of the first
        joint whose centres disagree (:func:`joint_edges`), the one with fewer agreeing joints
        (then fewer confirmed markers), both when they tie.
    agree : (G,) int64
        Per group, its learned joints that agree with a located neighbour once every remaining
        joint agrees (all 0 when no joint is between two located groups).
    """
    n_groups = len(n_g)
    n_a, s_n = rows.shape
    alive = np.ones(n_a, np.bool_)
    row_of = np.full(n_groups, -1, np.int64)
    for r in range(n_a):
        row_of[keys[r]] = r
    agree = np.zeros(n_groups, np.int64)
    gs = np.empty(n_a, np.int64)
    aa = np.empty((n_a, s_n), np.int64)
    while True:
        n_l = 0
        for r in range(n_a):
            if alive[r]:
                gs[n_l] = keys[r]
                aa[n_l] = rows[r]
                n_l += 1
        edges, bad = _joint_edges(n_g, member_table, model, x, gs[:n_l], aa[:n_l], joint_child, joint_parent,
                                  joint_in_group, joint_in_parent, joint_gate, key, rot, trans)
        agree[:] = 0
        if len(edges) == 0:
            return ~alive, agree
        first = -1
        for e in range(len(edges)):
            k = edges[e]
            if bad[e]:
                if first < 0:
                    first = k
            else:
                agree[joint_child[k]] += 1
                agree[joint_parent[k]] += 1
        if first < 0:
            return ~alive, agree
        c, p = joint_child[first], joint_parent[first]
        rc, rp = row_of[c], row_of[p]
        if agree[c] != agree[p]:
            drop_c, drop_p = agree[c] < agree[p], agree[p] < agree[c]
        else:
            drop_c, drop_p = n_conf[rc] <= n_conf[rp], n_conf[rp] <= n_conf[rc]
        for r, drop in ((rc, drop_c), (rp, drop_p)):
            if drop:
                alive[r] = False
                for s in range(s_n):
                    if rows[r, s] >= 0:
                        used[rows[r, s]] = False
