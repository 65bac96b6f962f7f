"""Placing markers by the learned distance ranges to their neighbours.

The triangle search finds rigid groups by their own shape. What it cannot
settle is settled here, with the distances a fitted marker set learned
between markers of different groups (``distance_mean``, ``distance_std``,
``distance_min``, ``distance_max``): a self-symmetric group or two
mirror-image groups are told apart by their distances to the markers located
elsewhere (the left forehead marker is nearer the left shoulder), groups of
fewer than 3 markers are found from their located parent, triangle-only
groups that break the learned ranges, or (3-marker groups) whose points another
group explains as well, are dropped, and rigid groups with fewer than 3
markers seen are looked for like small groups (kept with 2 markers found or
more). Where the set learned the joint centres between rigid groups and
their parents, a group whose pose puts a joint centre far from where its
neighbour's pose puts it is dropped (the skeleton check of
:func:`check_joints`).

Every step is a plain function of the frozen tables
(:class:`labeler.tables.SearchTables`, its ``settings`` for the margins)
and the frame's mutable state (:class:`labeler.frame_state.FrameState`: the
distance table, the points used, the groups assigned or ambiguous so far and
the markers placed as children); :func:`labeler.engine.label_points` calls them
in order.
"""
from __future__ import annotations

import weakref
from itertools import accumulate

import numpy as np
from numba import njit

from labeler.joints import cached_pose, joint_tallies, posable_rows, settle_joints
from labeler.children import children_by_levels, leftover_children, place_group_children
from labeler.frame_state import FrameState
from labeler.status import STATUS_OBSERVED
from labeler.tables import SearchTables
from labeler.ties import settle_ties, solution_costs

_OBSERVED = int(STATUS_OBSERVED)

__all__ = ["resolve_pending", "check_joints", "validate_weak", "refine", "find_children", "find_by_joints",
           "find_leftovers", "assign_children"]


def resolve_pending(tables: SearchTables, state: FrameState, pending: list, *, final: bool = True) -> list:
    """Settle components with several near-best answers by the learned ranges to located markers.

    Each answer costs ``tolerance_scale**2`` times its residual sum plus
    the squared z-scores of its distances to every marker located outside
    the component; the cheapest wins when it beats the others by
    ``neighbour_margin``. Otherwise, when ``final``, each group of the
    component whose assignment differs between answers is ambiguous;
    when not, the component is returned undecided (its points stay reserved).

    ``pending`` and the result are lists of :class:`labeler.engine.Tie` (as :func:`labeler.engine.select` gives).
    """
    used, assigned, ambiguous = state.used, state.assigned, state.ambiguous
    none = tuple([-1] * tables.slots)
    chi = max(tables.settings.tolerance_scale, 1.0) ** 2
    undecided = []
    for tie in pending:
        groups = tie.groups
        lm = lp = ()
        if tables.any_ranges:  # everything located but the component's own groups
            lm, lp, n_a = state.located(tables.member_table)
            if any(g in assigned for g in groups):
                mine = np.zeros(tables.n_groups, dtype=bool)
                mine[groups] = True
                keep = np.ones(len(lm), dtype=bool)
                keep[:n_a] = ~mine[tables.marker_group[lm[:n_a]]]
                lm, lp = lm[keep], lp[keep]
        pick = None
        if tables.any_ranges and tie.same_presence and len(lm):
            costs, ok = solution_costs(tables.range_known, tables.mean, tables.zden, state.table.d,
                                       tables.member_table, tie.sol_start, tie.sol_groups, tie.sol_assign,
                                       tie.sol_res, lm, lp, float(chi))
            if ok:
                costs = costs.tolist()
                order = sorted(range(len(costs)), key=lambda j: costs[j])
                if costs[order[1]] - costs[order[0]] > tables.settings.neighbour_margin:
                    pick = order[0]
        if pick is None and len(tables.joint_child):
            pick = _pick_by_joints(tables, state, tie.sol_start, tie.sol_groups, tie.sol_assign)
        if pick is None and not final:
            undecided.append(tie)
            continue
        used[tie.points] = False
        comp = tie.solutions
        if pick is not None:
            for g, a, n, pe, _ in comp[pick]:
                assigned[g] = (a, n, pe)
            mine_pts = tie.sol_assign[tie.sol_start[pick]:tie.sol_start[pick + 1]]
            used[mine_pts[mine_pts >= 0]] = True
            continue
        taken = []
        by_group = [{x[0]: x for x in reversed(sol)} for sol in comp]  # each answer's first entry per group
        for g in groups:
            opts, info = [], None
            for entries in by_group:
                mine = entries.get(g)
                opt = mine[1] if mine is not None else none
                info = mine if mine is not None else info
                if opt not in opts:
                    opts.append(opt)
            if len(opts) == 1:
                assigned[g] = (opts[0], info[2], info[3])
            else:
                ambiguous[g] = opts
            taken += [p for opt in opts for p in opt if p >= 0]
        if taken:
            used[taken] = True
    return undecided


def check_joints(tables: SearchTables, state: FrameState):
    """Drop rigid groups whose pose disagrees with a neighbour's about their joint centre.

    For every learned joint between two located rigid groups, the centre
    is placed from each group's fitted pose; when the two places are
    farther apart than the joint's gate (``joint_gate_mm`` plus
    ``joint_gate_scale`` learned spreads), one of the two answers is
    wrong. The group with fewer agreeing joints (then fewer located
    markers) is dropped, both when they tie, until every remaining joint
    agrees. Dropped groups free their points for the later steps.
    Compiled below the Python call (:func:`labeler.joints.settle_joints`).

    Returns
    -------
    None or (G,) int64
        Per group, the number of its learned joints that agree with a
        located neighbour (evidence like a confirmed marker); None when
        nothing was checked.
    """
    assigned = state.assigned
    if not len(tables.joint_child) or not assigned:  # a set without learned joints: nothing to check, every frame
        return None
    tb = tables
    keys, rows, n_conf, _ = assigned.as_arrays(tb.slots)
    dropped, agree = settle_joints(keys, rows, n_conf, state.used, tb.n_g, tb.member_table, tb.model, state.table.x,
                                   tb.joint_child, tb.joint_parent, tb.joint_in_group, tb.joint_in_parent,
                                   tb.joint_gate, *state.poses(tb.n_groups, tb.slots))
    if dropped.any():
        for g in keys[dropped].tolist():
            del assigned[g]
    return agree


def _pick_by_joints(tables, state, sol_start, sol_groups, sol_assign):
    """The answer of a component that agrees best with the learned joints, when it is clearly best.

    Each answer (the entries ``sol_start[n]:sol_start[n + 1]`` of
    ``sol_groups``, ``sol_assign``), together with the groups located outside the component,
    is checked joint by joint (:func:`labeler.joints.joint_tallies`); an answer that
    breaks no joint and has more agreeing joints than every other answer
    (which then break one, or explain less) is taken. None otherwise.
    """
    keys, rows = state.assigned.as_arrays(tables.slots)[:2]
    agree, broken = joint_tallies(tables, state.table.x, keys, rows, sol_start, sol_groups, sol_assign,
                                  cache=state.poses(tables.n_groups, tables.slots))
    tallies = list(zip(agree.tolist(), broken.tolist()))
    if not any(n for n, _ in tallies):
        return None
    score = [n - 3 * b for n, b in tallies]
    order = sorted(range(len(tallies)), key=lambda i: -score[i])
    best = order[0]
    if tallies[best][1] == 0 and score[best] >= score[order[1]] + 1:
        return best
    return None


def validate_weak(tables: SearchTables, state: FrameState, *, max_violation: float = 0.25) -> None:
    """Drop triangle-only groups that break the learned ranges, or (3 markers) that another group contests.

    A group found by its triangle alone is dropped when more than
    ``max_violation`` of its distances to located markers with known
    ranges fall outside them, or, for a group of exactly 3 markers, when
    :func:`_contested` finds a second explanation of one of its points.
    """
    if not tables.any_ranges:
        return
    assigned, child_result = state.assigned, state.children
    if not any(n == 3 for _, n, _ in assigned.values()):
        return
    tb = tables
    keys, rows, n_conf, _ = assigned.as_arrays(tb.slots)
    ch_m, ch_p, ch_st, _ = child_result.as_arrays()
    ch_obs = (ch_p >= 0) & (ch_st == _OBSERVED)
    dropped = _validate_weak(keys, rows, n_conf, ch_m, ch_obs, ch_p, state.used, tb.member_table, tb.n_g,
                             tb.n_groups, tb.n_markers, tb.marker_group, tb.range_known, tb.range_lo, tb.range_hi,
                             tb.mean, tb.tol, tb.contest_pairs, state.table.d, float(max_violation))
    for g in keys[dropped].tolist():
        del assigned[g]


@njit(cache=True, nogil=True)
def _validate_weak(keys, rows, n_conf, ch_m, ch_obs, ch_p, used, member_table, n_g, n_groups, n_markers,
                   marker_group, range_known, range_lo, range_hi, mean, tol, contest_pairs, d, max_violation):
    """:func:`validate_weak` on arrays (compiled): which assigned groups (in ``keys`` order) are dropped.

    ``keys``, ``rows``, ``n_conf``: the assigned groups in the order decided; ``ch_*``: the children
    placed (marker, observed with a point, point). The points of a dropped group are freed in ``used``.
    """
    n_a, s_n = rows.shape
    alive = np.ones(n_a, np.bool_)
    lm = np.empty(n_a * s_n + len(ch_m), np.int64)
    lp = np.empty(n_a * s_n + len(ch_m), np.int64)
    for r0 in range(n_a):
        if n_conf[r0] != 3:
            continue
        g = keys[r0]
        # everything located (assigned groups still kept, then observed children), but g's own markers
        n_l = 0
        for r in range(n_a):
            if not alive[r] or keys[r] == g:
                continue
            for s in range(s_n):
                if rows[r, s] >= 0:
                    lm[n_l] = member_table[keys[r], s]
                    lp[n_l] = rows[r, s]
                    n_l += 1
        for c in range(len(ch_m)):
            if ch_obs[c]:
                lm[n_l] = ch_m[c]
                lp[n_l] = ch_p[c]
                n_l += 1
        if n_l == 0:
            continue
        lm_g, lp_g = lm[:n_l], lp[:n_l]
        n_known, n_bad = _range_violations(range_known, range_lo, range_hi, d, member_table[g], rows[r0], lm_g,
                                           lp_g)
        if n_known < 3:
            continue
        drop = n_bad > max_violation * n_known
        if not drop and n_g[g] == 3:
            drop = _contested(g, r0, keys, rows, alive, ch_m, used, n_groups, n_markers, contest_pairs, mean,
                                     tol, range_known, range_lo, range_hi, d, lm_g, lp_g)
        if drop:
            alive[r0] = False
            for s in range(s_n):
                if rows[r0, s] >= 0:
                    used[rows[r0, s]] = False
    return ~alive


@njit(cache=True, nogil=True)
def _contested(g, r0, keys, rows, alive, ch_m, used, n_groups, n_markers, contest_pairs, mean, tol, range_known, range_lo, range_hi, d, lm, lp):
    """Whether a point of group ``g``'s triangle-only answer is as well explained by another group.

    True when one of its points ``p`` and a free point ``q`` are at the
    learned distance (within tolerance) of two not yet located markers of
    another group, both inside their learned ranges to at least 2 located
    markers each: a second, independent explanation of ``p`` (a triangle
    made of two markers of one segment and one of the next, across a
    joint, often fits a 3-marker group at some joint angle).
    """
    # (compiled; lm, lp: everything located but g)
    s_n = rows.shape[1]
    n_mine = 0
    for s in range(s_n):
        if rows[r0, s] >= 0:
            n_mine += 1
    mine = np.empty(n_mine, np.int64)
    e = 0
    for s in range(s_n):
        if rows[r0, s] >= 0:
            mine[e] = rows[r0, s]
            e += 1
    free = np.flatnonzero(~used)
    if len(free) == 0 or len(lm) < 2:
        return False
    open_g = np.ones(n_groups, np.bool_)  # another group, not located
    open_g[g] = False
    for r in range(len(keys)):
        if alive[r]:
            open_g[keys[r]] = False
    free_m = np.ones(n_markers, np.bool_)  # markers neither located nor placed as children
    for b in range(len(lm)):
        free_m[lm[b]] = False
    for c in range(len(ch_m)):
        free_m[ch_m[c]] = False
    n_ok = 0
    for e in range(len(contest_pairs)):
        if open_g[contest_pairs[e, 0]] and free_m[contest_pairs[e, 1]] and free_m[contest_pairs[e, 2]]:
            n_ok += 1
    if n_ok == 0:
        return False
    m1 = np.empty(n_ok, np.int64)
    m2 = np.empty(n_ok, np.int64)
    e2 = 0
    for e in range(len(contest_pairs)):
        if open_g[contest_pairs[e, 0]] and free_m[contest_pairs[e, 1]] and free_m[contest_pairs[e, 2]]:
            m1[e2], m2[e2] = contest_pairs[e, 1], contest_pairs[e, 2]
            e2 += 1
    return _second_explanation(mean, tol, range_known, range_lo, range_hi, d, m1, m2, mine, free, lm, lp)


def refine(tables: SearchTables, state: FrameState, cands) -> None:
    """Settle each rigid group among its equally complete candidates with its neighbours.

    For a group with several candidates of the same size on its own or free
    points (a self-symmetric group: the same points relabeled), the cost of
    each is ``tolerance_scale**2`` times its residual sum (a chi-square of
    its own distances) plus the squared z-scores of its distances to the
    markers located in other groups (learned means and spreads). The
    cheapest wins when it beats every other by ``neighbour_margin``;
    otherwise the group is ambiguous.
    """
    if not tables.any_ranges or cands is None:
        return
    assigned, ambiguous = state.assigned, state.ambiguous
    if not assigned and not ambiguous:
        return
    grp, assign, n_conf, pen, res, _ = cands
    s_n = tables.slots
    a_keys, a_rows = assigned.as_arrays(s_n)[:2] if assigned else _NO_ROWS[s_n]
    if ambiguous:
        amb_keys = np.array(list(ambiguous), dtype=np.int64)
        amb_opts = np.array([o for v in ambiguous.values() for o in v], dtype=np.int64).reshape(-1, s_n)
        amb_start = np.array(list(accumulate([len(v) for v in ambiguous.values()], initial=0)), dtype=np.int64)
    else:
        amb_keys, amb_opts = _NO_ROWS[s_n]
        amb_start = _ZERO_START
    no = _NO_ROWS[s_n][0]
    ch_m, ch_p = state.children.observed() if state.children else (no, no)
    chi = max(tables.settings.tolerance_scale, 1.0) ** 2
    todo, kind, opts, n_opts, n_best, pe_best = settle_ties(
        tables.member_table, tables.marker_group, tables.range_known, tables.mean, tables.zden, state.table.d,
        grp, assign, n_conf, pen, res, a_keys, a_rows, amb_keys, amb_start, amb_opts, ch_m, ch_p,
        state.used, float(chi), float(tables.settings.neighbour_margin))
    if not len(todo):
        return
    kind = kind.tolist()
    if not any(kind):
        return
    todo = todo.tolist()
    n_opts, n_best, pe_best = n_opts.tolist(), n_best.tolist(), pe_best.tolist()
    for t, k in enumerate(kind):
        if not k:
            continue
        g = todo[t]
        if k == 1:
            ambiguous.pop(g, None)
            value = (tuple(opts[t, 0].tolist()), n_best[t], pe_best[t])
            if assigned.get(g) != value:  # an unchanged answer keeps the arrays derived from the dict
                assigned[g] = value
        else:
            assigned.pop(g, None)
            ambiguous[g] = [tuple(o) for o in opts[t, : n_opts[t]].tolist()]


def find_children(tables: SearchTables, state: FrameState) -> None:
    """Markers of groups of fewer than 3 markers, from the learned ranges to located markers.

    Level by level down the parent tree (a group whose parent is itself
    such a group comes after it), the groups whose parent has a located
    marker (and, with the grandparent, at least 2) are placed all at
    once: a point is a candidate for a marker when its distances to every
    located marker with a known range lie in the range widened by the
    tolerance, at a cost of the mean squared z-score of those distances;
    the assignment of least total cost (scipy's ``linear_sum_assignment``, compiled,
    each point used once) is taken. A marker whose next best free point
    costs within ``neighbour_margin`` (in total squared z) is ambiguous.
    Every level in one compiled call (:func:`labeler.children.children_by_levels`).
    """
    if not tables.any_ranges or not tables.child_levels:
        return
    lm, lp, _ = state.located(tables.member_table)
    if len(lm) < 2:
        return
    tb = tables
    level_groups, level_start = _derived(tb)[:2]
    child_result = state.children
    out = children_by_levels(level_groups, level_start, tb.parent, _placed_markers(tb, child_result), tb.member_table,
                             tb.n_g, tb.range_known, tb.range_lo, tb.range_hi, tb.mean, tb.zden, tb.tol,
                             tb.marker_group, state.table.d, lm, lp, state.used, float(tb.settings.neighbour_margin),
                             tb.all_groups, tb.no_groups)
    _add_children(child_result, out)


def _placed_markers(tables, child_result):
    """(M,) bool: the markers placed as children so far."""
    placed = np.zeros(tables.n_markers, dtype=bool)
    if child_result:
        placed[list(child_result)] = True
    return placed


def _add_children(child_result, out):
    """Record a compiled step's children (marker, point, status, confidence arrays), in order."""
    out_m, out_p, out_s, out_c = out
    if len(out_m):
        for mk, p, st, c in zip(out_m.tolist(), out_p.tolist(), out_s.tolist(), out_c.tolist()):
            child_result[mk] = (p, st, c)


class _EmptyRows(dict):
    """slots -> (no groups (0,), no rows (0, S)) int64 (never written)."""

    def __missing__(self, slots):
        out = (np.zeros(0, dtype=np.int64), np.zeros((0, slots), dtype=np.int64))
        self[slots] = out
        return out


_NO_ROWS = _EmptyRows()
_ZERO_START = np.zeros(1, dtype=np.int64)  # never written
_DERIVED: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _derived(tables):
    """Flat arrays of the tables' tuples, built once per tables: ``(level_groups, level_start, child_order,
    near_flat, near_start)`` int64 (the child levels, the child groups, each group's near groups)."""
    got = _DERIVED.get(tables)
    if got is None:
        levels = tables.child_levels
        level_groups = np.array([g for lv in levels for g in lv], dtype=np.int64)
        level_start = np.array(list(accumulate([len(lv) for lv in levels], initial=0)), dtype=np.int64)
        near = tables.near_groups
        near_flat = np.array([x for n in near for x in n], dtype=np.int64)
        near_start = np.array(list(accumulate([len(n) for n in near], initial=0)), dtype=np.int64)
        got = (level_groups, level_start, np.array(tables.child_order, dtype=np.int64), near_flat, near_start)
        for a in got:
            a.setflags(write=False)
        _DERIVED[tables] = got
    return got


def find_by_joints(tables: SearchTables, state: FrameState, *, confidence: float = 0.8) -> None:
    """Rigid groups seen by 2 markers, placed with the joint centre a located neighbour gives.

    A located neighbour's pose puts the learned joint centre J in the
    frame; J is fixed in the missing group's frame too, so 2 of its
    markers and J make a triangle of known shape. Two free points at the
    markers' distances from J (within the joint's gate) and from each
    other (within tolerance) are taken, when they are the only such pair
    (and fit every other located neighbour's joint as well); any doubt
    leaves the group to the later steps. The whole step below the Python
    call is compiled (:func:`_place_by_joints`).
    """
    assigned, ambiguous, child_result = state.assigned, state.ambiguous, state.children
    if not len(tables.joint_child) or not assigned:
        return
    used = state.used
    if len(used) - np.count_nonzero(used) < 2:
        return
    tb = tables
    keys, rows = assigned.as_arrays(tb.slots)[:2]
    open_g = np.ones(tb.n_groups, dtype=bool)  # neither assigned nor ambiguous
    open_g[keys] = False
    if ambiguous:
        open_g[list(ambiguous)] = False
    placed_m = np.zeros(tb.n_markers, dtype=bool)
    if child_result:
        placed_m[list(child_result)] = True
    table = state.table
    out_m, out_p = _place_by_joints(table.x, table.d, used, placed_m, keys, rows, open_g, tb.joint_child,
                                    tb.joint_parent, tb.joint_ends, tb.joint_gate, tb.member_table, tb.n_g, tb.model,
                                    tb.mean, tb.tol, *state.poses(tb.n_groups, tb.slots))
    for mk, q in zip(out_m.tolist(), out_p.tolist()):
        child_result[mk] = (q, STATUS_OBSERVED, confidence)


@njit(cache=True, nogil=True)
def _place_by_joints(x, d, used, placed_m, keys, rows, open_g, joint_child, joint_parent, joint_ends, joint_gate,
                     member_table, n_g, model, mean, tol, key, rot, trans):
    """:func:`find_by_joints` below the Python call (compiled; ``used``, ``placed_m``, the pose cache updated).

    ``keys``, ``rows``: the assigned groups and their points per slot; ``open_g`` (G,) the groups
    neither assigned nor ambiguous. The wanted (joint, missing group, placed neighbour) entries in
    joint order, each missing group in the order first wanted, its joint centres placed by the
    neighbours' cached poses (:func:`labeler.joints.cached_pose`). Returns the markers placed and
    their points, pairs in order.
    """
    n_groups = len(n_g)
    row = posable_rows(n_g, keys, rows, n_groups)  # assigned row of a placed group (3 markers or more, 3 seen)
    n_j = len(joint_child)
    w_k = np.empty(2 * n_j, np.int64)
    w_g = np.empty(2 * n_j, np.int64)
    w_h = np.empty(2 * n_j, np.int64)
    w_s = np.empty(2 * n_j, np.int64)
    n_w = 0
    for k in range(n_j):
        for side in range(2):
            g = joint_child[k] if side == 0 else joint_parent[k]
            h = joint_parent[k] if side == 0 else joint_child[k]
            if row[h] >= 0 and open_g[g]:
                w_k[n_w], w_g[n_w], w_h[n_w], w_s[n_w] = k, g, h, side
                n_w += 1
    out_m = np.empty(2 * n_w, np.int64)
    out_p = np.empty(2 * n_w, np.int64)
    n_out = 0
    if n_w == 0:
        return out_m[:0], out_p[:0]
    done = np.zeros(n_groups, np.bool_)
    centre = np.empty((n_w, 3))
    mine = np.empty((n_w, 3))
    tol_j = np.empty(n_w)
    for e0 in range(n_w):
        g = w_g[e0]
        if done[g]:
            continue
        done[g] = True
        n_e = 0  # the joint centres of g, in the order wanted
        for e in range(e0, n_w):
            if w_g[e] != g:
                continue
            k, h, side = w_k[e], w_h[e], w_s[e]
            cached_pose(h, rows[row[h]], model, member_table, x, key, rot, trans)
            for c in range(3):
                centre[n_e, c] = (rot[h, c, 0] * joint_ends[k, 1 - side, 0] + rot[h, c, 1] * joint_ends[k, 1 - side, 1]
                                  + rot[h, c, 2] * joint_ends[k, 1 - side, 2]) + trans[h, c]
                mine[n_e, c] = joint_ends[k, side, c]
            tol_j[n_e] = 0.5 * joint_gate[k]
            n_e += 1
        n = n_g[g]
        mem = member_table[g, :n]
        free = np.flatnonzero(~used)  # points taken by a group placed just before are not free
        if len(free) < 2:
            continue
        seen_m = False
        for i in range(n):
            if placed_m[mem[i]]:
                seen_m = True
        if seen_m:
            continue
        # (markers, free points) at the right distance from every joint centre
        fits = np.ones((n, len(free)), np.bool_)
        for e in range(n_e):
            for i in range(n):
                a0 = model[g, i, 0] - mine[e, 0]
                a1 = model[g, i, 1] - mine[e, 1]
                a2 = model[g, i, 2] - mine[e, 2]
                radius = np.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
                for u in range(len(free)):
                    b0 = x[free[u], 0] - centre[e, 0]
                    b1 = x[free[u], 1] - centre[e, 1]
                    b2 = x[free[u], 2] - centre[e, 2]
                    if not abs(np.sqrt(b0 * b0 + b1 * b1 + b2 * b2) - radius) <= tol_j[e]:
                        fits[i, u] = False
        n_found, i, p_i, j, p_j = _joint_pair(fits, free, d, mem, mean, tol)
        if n_found != 1:
            continue
        for mk, q in ((mem[i], p_i), (mem[j], p_j)):
            out_m[n_out], out_p[n_out] = mk, q
            n_out += 1
            placed_m[mk] = True
            used[q] = True
    return out_m[:n_out], out_p[:n_out]


def find_leftovers(tables: SearchTables, state: FrameState) -> None:
    """Rigid groups the triangle search could not place (fewer than 3 of their markers seen).

    Their markers are looked for like those of small groups, from the learned
    ranges to located markers, when the group's parent, grandparent and
    children hold at least 2 located markers between them; a group is kept
    only when at least 2 of its markers are found (at their learned
    distance to each other, checked by :func:`labeler.children.place_children`).
    The groups not ready take part too, so that a point that fits one of their
    markers as well is seen as ambiguous, but they are given no point. A rigid
    group seen by a single marker is too weak a clue (the ranges to markers
    across a joint are wide, a ghost or a group-mate fits them as well).
    Compiled below the Python call (:func:`labeler.children.leftover_children`).
    """
    if not tables.any_ranges:
        return
    assigned, ambiguous, child_result = state.assigned, state.ambiguous, state.children
    tb = tables
    lm, lp, _ = state.located(tb.member_table)
    if len(lm) < 2:
        return
    open_g = np.ones(tb.n_groups, dtype=bool)
    if assigned:
        open_g[assigned.as_arrays(tb.slots)[0]] = False
    if ambiguous:
        open_g[list(ambiguous)] = False
    d = _derived(tb)
    out = leftover_children(tb.rigid, d[2], open_g, _placed_markers(tb, child_result), d[3], d[4], tb.member_table,
                            tb.n_g, tb.range_known, tb.range_lo, tb.range_hi, tb.mean, tb.zden, tb.tol,
                            tb.marker_group, state.table.d, lm, lp, state.used, float(tb.settings.neighbour_margin))
    _add_children(child_result, out)


def assign_children(tables: SearchTables, state: FrameState, groups, lm, lp, accept=None, min_pair=()) -> None:
    """Place the markers of ``groups`` on free points by their learned ranges to ``lm`` (at ``lp``).

    Results go to ``state.children`` (marker -> (point, status, confidence))
    for the groups in ``accept`` (all when None); a group in ``min_pair``
    keeps its results only when at least 2 of its markers are placed. The
    step is compiled (:func:`labeler.children.place_group_children`): the least-cost
    assignment of free points to markers, a marker ambiguous when another
    free point, another marker or a trade with a group-mate fits about as
    well (within ``neighbour_margin``), group-mates at their learned distance.
    """
    tb = tables
    acc = tb.all_groups  # read only below
    if accept is not None:
        acc = np.zeros(tb.n_groups, dtype=bool)
        acc[list(accept)] = True
    pair = tb.no_groups
    if min_pair:
        pair = np.zeros(tb.n_groups, dtype=bool)
        pair[list(min_pair)] = True
    child_result = state.children
    out = place_group_children(np.asarray(list(groups), dtype=np.int64), _placed_markers(tb, child_result),
                               tb.member_table, tb.n_g, tb.range_known, tb.range_lo, tb.range_hi, tb.mean, tb.zden,
                               tb.tol, tb.marker_group, state.table.d, np.asarray(lm, dtype=np.int64),
                               np.asarray(lp, dtype=np.int64), state.used, float(tb.settings.neighbour_margin), acc,
                               pair)
    _add_children(child_result, out)


@njit(cache=True, nogil=True)
def _joint_pair(fits, free, d, mem, mean, tol):
    """The pairs of a group's markers on free points that fit the joint centres and their own distance (compiled).

    Marker pairs (i, j) in order, their points (``free[u]`` fitting marker i,
    ``free[v]`` marker j, ``u != v``) row by row: the count found (stopping
    at 2) and the first, ``(n, i, point of i, j, point of j)``.
    """
    n = len(mem)
    found = 0
    fi = fpi = fj = fpj = -1
    for i in range(n):
        for j in range(i + 1, n):
            mu, tl = mean[mem[i], mem[j]], tol[mem[i], mem[j]]
            for u in range(len(free)):
                if not fits[i, u]:
                    continue
                for v in range(len(free)):
                    if not fits[j, v] or abs(d[free[u], free[v]] - mu) > tl or u == v:
                        continue
                    found += 1
                    if found > 1:
                        return found, fi, fpi, fj, fpj
                    fi, fpi, fj, fpj = i, free[u], j, free[v]
    return found, fi, fpi, fj, fpj


@njit(cache=True, nogil=True)
def _fits_ranges(range_known, range_lo, range_hi, d, mk, pt, lm, lp):
    """Point ``pt`` lies inside marker ``mk``'s learned ranges to every located marker (2 or more known)."""
    n_known = 0
    for b in range(len(lm)):
        if range_known[mk, lm[b]]:
            n_known += 1
            dv = d[pt, lp[b]]
            if not (dv >= range_lo[mk, lm[b]] and dv <= range_hi[mk, lm[b]]):
                return False
    return n_known >= 2


@njit(cache=True, nogil=True)
def _second_explanation(mean, tol, range_known, range_lo, range_hi, d, m1, m2, mine, free, lm, lp):
    """Some pair (m1, m2) of another group fits a point of ``mine`` and a free point (compiled).

    True when a point p of ``mine`` and a free point q are at the learned
    distance of m1 and m2 (within tolerance), p inside m1's learned ranges
    and q inside m2's to the located markers ``lm`` (at ``lp``).
    """
    for e in range(len(m1)):
        a, b = m1[e], m2[e]
        mu, tl = mean[a, b], tol[a, b]
        for r in range(len(mine)):
            p = mine[r]
            p_fits = -1
            for f in range(len(free)):
                q = free[f]
                if abs(d[p, q] - mu) > tl:
                    continue
                if p_fits < 0:
                    p_fits = 1 if _fits_ranges(range_known, range_lo, range_hi, d, a, p, lm, lp) else 0
                if p_fits == 0:
                    break
                if _fits_ranges(range_known, range_lo, range_hi, d, b, q, lm, lp):
                    return True
    return False


@njit(cache=True, nogil=True)
def _range_violations(range_known, range_lo, range_hi, d, members, a, lm, lp):
    """(known, broken) learned ranges between assignment ``a``'s markers and the located markers."""
    n_known = 0
    n_bad = 0
    for s in range(len(a)):
        p = a[s]
        if p < 0:
            continue
        m = members[s]
        for b in range(len(lm)):
            if range_known[m, lm[b]]:
                n_known += 1
                dv = d[p, lp[b]]
                if dv < range_lo[m, lm[b]] or dv > range_hi[m, lm[b]]:
                    n_bad += 1
    return n_known, n_bad
