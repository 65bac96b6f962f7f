"""The per-frame search for some groups only: the groups a caller already tracks are given, the others searched.

The causal labeler (:mod:`labeler.streaming`) tracks each rigid group from
frame to frame; on a frame where most groups are confirmed by their tracks
the full search (:func:`labeler.engine.label_points`) would mostly find them
again, at the cost of a triangle search over every group (many candidate
triangles at the wide tolerances learned under soft-tissue motion). The
subset search gives those groups to the engine as located (``known``):

1. :func:`known_assignment` builds the engine's ``known`` argument from the
   labels the caller's trajectories hold: each confirmed rigid group whose
   held labels name 3 or more of its markers, one point each;
2. :func:`accept_known` (called by :func:`labeler.engine.label_points`)
   accepts them into the frame's state, their points used, and returns the
   rigid groups left to search: the triangle search, the selection and the
   neighbour and joint steps then work on the points the known groups did
   not take, with the known groups located as context (a joint centre they
   place, the learned ranges to their markers);
3. :func:`without_known` removes the known groups from the answer: their
   points carry no label and their markers no status (the search did not
   find them, so they give no evidence of their own; their tracks label
   them).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from labeler.status import STATUS_MISSING

__all__ = ["known_assignment", "split_known", "accept_known", "without_known"]


def known_assignment(member_table: np.ndarray, slot: np.ndarray, marker_group: np.ndarray,
                     confirmed: np.ndarray, point_labels: np.ndarray):
    """The engine's ``known`` argument from the labels held by a frame's points.

    Parameters
    ----------
    member_table : (G, S) int64
        Marker of each group slot, -1 padding.
    slot : (M,) int64
        Slot of each marker in its group.
    marker_group : (M,) int64
        Group of each marker.
    confirmed : (G,) bool
        Groups confirmed by their tracks (rigid groups only).
    point_labels : (K,) int64
        Marker each point's trajectory holds (-1: none), index = point row.

    Returns
    -------
    None or (groups (R,) int64, assign (R, S) int64)
        Each confirmed group whose held labels name 3 or more of its
        markers, each on one point, with the point of each slot (-1: none);
        None when there is none.
    """
    lab = np.asarray(point_labels, dtype=np.int64)
    pts = np.flatnonzero(lab >= 0)
    if not len(pts) or not confirmed.any():
        return None
    mk = lab[pts]
    g = marker_group[mk]
    keep = confirmed[g]
    pts, mk, g = pts[keep], mk[keep], g[keep]
    if not len(pts):
        return None
    # a marker held by two points is not known (the search decides it)
    count = np.bincount(mk, minlength=len(slot))
    twice = np.zeros(len(confirmed), dtype=bool)
    twice[g[count[mk] > 1]] = True
    n = np.bincount(g[count[mk] == 1], minlength=len(confirmed))
    ok = (n >= 3) & ~twice & confirmed
    if not ok.any():
        return None
    groups = np.flatnonzero(ok)
    row = np.full(len(confirmed), -1, dtype=np.int64)
    row[groups] = np.arange(len(groups))
    assign = np.full((len(groups), member_table.shape[1]), -1, dtype=np.int64)
    sel = ok[g]
    assign[row[g[sel]], slot[mk[sel]]] = pts[sel]
    return groups, assign


def split_known(known, parent: np.ndarray, points: np.ndarray):
    """The known groups next to a searched one (the search's context) and the frame without the others.

    A known group that is neither the parent nor a child of a group left to
    search (every group not known, the groups of 1-2 markers among them)
    gives the search nothing it needs: its points are removed from the
    frame (NaN rows), so that the search neither sees them nor checks the
    searched groups against it.

    Parameters
    ----------
    known : (groups (R,) int64, assign (R, S) int64)
        :func:`known_assignment`'s answer.
    parent : (G,) int64
        Parent group of each group, -1 for a root.
    points : (K, 3) float64, mm
        The frame.

    Returns
    -------
    context : None or (groups (R',), assign (R', S))
        The known groups next to a searched one.
    points : (K, 3) float64, mm
        The frame without the other known groups' points (a copy where any
        is removed).
    """
    groups, assign = known
    n_groups = len(parent)
    searched = np.ones(n_groups, dtype=bool)
    searched[groups] = False
    near = np.zeros(n_groups, dtype=bool)
    s = np.flatnonzero(searched)
    near[parent[s][parent[s] >= 0]] = True  # parents of searched groups
    has_parent = parent >= 0
    near[np.flatnonzero(has_parent & searched[np.maximum(parent, 0)])] = True  # children of searched groups
    keep = near[groups]
    if keep.all():
        return known, points
    far = assign[~keep]
    points = points.copy()
    points[far[far >= 0]] = np.nan
    return ((groups[keep], assign[keep]) if keep.any() else None), points


def accept_known(tables, state, table, groups: np.ndarray, assign: np.ndarray) -> np.ndarray:
    """Accept the known groups into a frame's state; the rigid groups left to search.

    Parameters
    ----------
    tables : labeler.tables.SearchTables
    state : labeler.frame_state.FrameState
        Changed in place: each known group assigned (its points into the
        frame table, ``n_confirmed`` its points, the penalty the mean squared
        normalised error of its distances, at most 1), its points used.
    table : labeler.distances.FrameTable
        The frame's table (``index``: the input row of each table row).
    groups : (R,) int64
    assign : (R, S) int64
        Input row of each slot's point (-1: none); rows the table dropped
        (non-finite, duplicates) count as unseen. A group left with fewer
        than 3 points is searched as usual.

    Returns
    -------
    (R',) int64
        The rigid groups not accepted, in the order of ``tables.rigid``.
    """
    groups = np.asarray(groups, dtype=np.int64)
    assign = np.asarray(assign, dtype=np.int64)
    rows, n, pen = _known_rows(groups, assign, table.index, table.d, tables.member_table, tables.mean, tables.tol)
    ok = np.flatnonzero(n >= 3)
    done = np.zeros(tables.n_groups, dtype=bool)
    if len(ok):
        assigned = state.assigned
        for g, a, c, pe in zip(groups[ok].tolist(), rows[ok].tolist(), n[ok].tolist(), pen[ok].tolist()):
            assigned[g] = (tuple(a), c, pe)
        taken = rows[ok]
        state.used[taken[taken >= 0]] = True
        done[groups[ok]] = True
    return tables.rigid[~done[tables.rigid]]


def without_known(result, groups: np.ndarray, member_table: np.ndarray):
    """A frame's answer with the known groups' points unlabeled and their markers missing.

    Parameters
    ----------
    result : labeler.engine.FrameLabels
    groups : (R,) int64
        The known groups.
    member_table : (G, S) int64

    Returns
    -------
    FrameLabels
        A new answer (the given one is not changed).
    """
    mk = member_table[groups]
    mk = mk[mk >= 0]
    gone = np.zeros(len(result.status), dtype=bool)
    gone[mk] = True
    labels = result.labels.copy()
    labels[(labels >= 0) & gone[np.maximum(labels, 0)]] = -1
    positions = result.positions.copy()
    positions[mk] = np.nan
    status = result.status.copy()
    status[mk] = STATUS_MISSING
    confidence = result.confidence.copy()
    confidence[mk] = 0.0
    return type(result)(labels, positions, status, confidence, result.names)


@njit(cache=True, nogil=True)
def _known_rows(groups, assign, index, d, member_table, mean, tol):
    """Per known group: its points as frame-table rows (R, S), their number (R,) and the penalty (R,) of
    :func:`accept_known` (compiled)."""
    k = 0
    for i in range(len(index)):
        k = max(k, index[i] + 1)
    for r in range(assign.shape[0]):
        for s in range(assign.shape[1]):
            k = max(k, assign[r, s] + 1)
    to_row = np.full(k, -1, np.int64)
    for i in range(len(index)):
        to_row[index[i]] = i
    rows = np.full(assign.shape, -1, np.int64)
    n = np.zeros(len(groups), np.int64)
    pen = np.zeros(len(groups))
    for r in range(len(groups)):
        g = groups[r]
        for s in range(assign.shape[1]):
            if assign[r, s] >= 0:
                rows[r, s] = to_row[assign[r, s]]
                if rows[r, s] >= 0:
                    n[r] += 1
        tot, cnt = 0.0, 0
        for s in range(assign.shape[1]):
            a = rows[r, s]
            if a < 0:
                continue
            for u in range(s + 1, assign.shape[1]):
                b = rows[r, u]
                if b < 0:
                    continue
                m1, m2 = member_table[g, s], member_table[g, u]
                e = (d[a, b] - mean[m1, m2]) / tol[m1, m2]
                tot += e * e
                cnt += 1
        pen[r] = min(1.0, tot / cnt) if cnt else 0.0
    return rows, n, pen
