"""The per-frame engine: one frame of unordered points in, its labels out.

Where a label is born, in the order :func:`label_points` runs the steps, each
a plain function of the frozen tables (:class:`labeler.tables.SearchTables`,
built once per labeler) and the frame's state
(:class:`labeler.frame_state.FrameState`: distance table, points used,
groups assigned so far):

1. :func:`labeler.distances.frame_table`: the distance table of the finite,
   de-duplicated points, its pairs bucketed by distance;
2. optional tracking (:func:`labeler.tracking.track_groups`): the previous
   frame's groups verified first;
3. :func:`search_candidates`: the triangle search over every rigid group at
   once, further vertices predicted and confirmed, mirrors rejected, then the
   candidates per group, in one compiled call
   (:func:`labeler.distances.search_frame`);
4. :func:`select`: one consistent answer, the weighted set packing of
   :mod:`labeler.selection` in one compiled call
   (:func:`labeler.selection.packing_plan`); components with one best answer
   are accepted, the others pending (:class:`Tie`, each with its answers' arrays);
5. :mod:`labeler.neighbours`: pending ties and self-symmetric groups settled
   by the learned ranges to located markers and by the learned joints, the
   skeleton check, child groups, weak answers dropped, groups seen by 2
   markers placed with a joint centre, the leftovers; each step compiled
   below its Python call (the state's dicts in as arrays, decisions out);
6. :func:`assemble`: the answer (observed markers, the missing ones of each
   rigid group at its fitted pose, the children, ambiguous options), compiled
   where it loops.

:class:`labeler.search.Labeler` holds the tables and the tracking memory
and calls :func:`label_points`; the steps read nothing else.
"""
from __future__ import annotations

from dataclasses import dataclass
from itertools import accumulate, chain

import numpy as np
from numba import njit

from labeler.distances import CONFIRM_CHI2, CONFIRM_MAX, MAX_PER_TASK, FrameTable, frame_table, search_frame
from labeler.frame_state import FrameState
from labeler.joints import cached_pose
from labeler.neighbours import (check_joints, find_by_joints, find_children, find_leftovers, refine,
                                resolve_pending, validate_weak)
from labeler.rigid import fit_rigid, posed_coordinate
from labeler.selection import component_packings, packing_plan
from labeler.status import Status
from labeler.subset_search import accept_known
from labeler.tables import SearchTables
from labeler.tracking import track_groups

__all__ = ["FrameLabels", "Tie", "label_points", "empty_labels", "search_candidates", "select", "accept", "assemble"]


@dataclass(frozen=True, eq=False)
class FrameLabels:
    """Labels of one frame.

    Attributes
    ----------
    labels : (K,) int64
        Marker index of each input point; -1 for ghosts, unusable rows and
        points of ambiguous markers.
    positions : (M, 3) float64, mm
        Observed or estimated marker positions; NaN when missing or ambiguous.
    status : (M,) int8
        A :class:`labeler.status.Status` code: ``OBSERVED``, ``ESTIMATED``, ``MISSING`` or ``AMBIGUOUS``.
    confidence : (M,) float64
        0..1 (0 for missing markers).
    names : (M,) tuple of str
        Marker names.
    """

    labels: np.ndarray
    positions: np.ndarray
    status: np.ndarray
    confidence: np.ndarray
    names: tuple



_OBSERVED, _ESTIMATED, _MISSING, _AMBIGUOUS = (int(Status.OBSERVED), int(Status.ESTIMATED), int(Status.MISSING),
                                             int(Status.AMBIGUOUS))  # plain ints


_NONE_I = np.zeros(0, dtype=np.int64)
_NONE_F = np.zeros(0)
_NO_AGREE: dict = {}  # n_groups -> zeros


class _EmptyBySlots(dict):
    """slots -> the empty assignment arrays (never written)."""

    def __missing__(self, slots):
        out = (_NONE_I, np.zeros((0, slots), dtype=np.int64), _NONE_I, _NONE_F)
        self[slots] = out
        return out


_NO_ASSIGNED = _EmptyBySlots()


def _no_agree(n_groups):
    z = _NO_AGREE.get(n_groups)
    if z is None:
        z = np.zeros(n_groups, dtype=np.int64)  # never written
        _NO_AGREE[n_groups] = z
    return z


@njit(cache=True, nogil=True)
def _place_children(ch_m, ch_p, ch_st, ch_c, x, index, labels, positions, status, confidence):
    """Write the children (marker, point or -1, status code, confidence) into a frame's answer (in place)."""
    for c in range(len(ch_m)):
        mk = ch_m[c]
        status[mk] = ch_st[c]
        confidence[mk] = ch_c[c]
        p = ch_p[c]
        if p >= 0:
            positions[mk] = x[p]
            labels[index[p]] = mk


@njit(cache=True, nogil=True)
def _place_ambiguous(groups, opt_start, opts, est, member_table, n_g, gate_pos, x, index, labels, positions, status,
                     confidence, ch_m, ch_p, ch_st, ch_c):
    """Write the ambiguous groups' markers, then the children, into a frame's answer (in place, compiled).

    Group ``groups[b]`` has the options ``opts[opt_start[b]:opt_start[b + 1]]`` (O, S) and their fitted
    marker positions ``est`` (O, S, 3). A marker on one point in every option is observed there, one
    unseen in every option and placed within ``gate_pos`` of the first option's place by every option is
    estimated there, any other marker ambiguous (confidence ``1 / options``, half that when estimated).
    """
    for b in range(len(groups)):
        g = groups[b]
        o0, o1 = opt_start[b], opt_start[b + 1]
        n_opt = o1 - o0
        for s in range(n_g[g]):
            mk = member_table[g, s]
            c0 = opts[o0, s]
            same = True
            unseen = True
            for o in range(o0, o1):
                if opts[o, s] != c0:
                    same = False
                if opts[o, s] >= 0:
                    unseen = False
            if same and c0 >= 0:
                positions[mk] = x[c0]
                status[mk] = _OBSERVED
                confidence[mk] = 1.0 / n_opt
                labels[index[c0]] = mk
                continue
            near = unseen
            if unseen:
                for o in range(o0, o1):
                    d0 = est[o, s, 0] - est[o0, s, 0]
                    d1 = est[o, s, 1] - est[o0, s, 1]
                    d2 = est[o, s, 2] - est[o0, s, 2]
                    if not (np.sqrt(d0 * d0 + d1 * d1 + d2 * d2) <= gate_pos[g]):
                        near = False
                        break
            if near:
                positions[mk] = est[o0, s]
                status[mk] = _ESTIMATED
                confidence[mk] = 0.5 / n_opt
            else:
                status[mk] = _AMBIGUOUS
                confidence[mk] = 1.0 / n_opt
    _place_children(ch_m, ch_p, ch_st, ch_c, x, index, labels, positions, status, confidence)


@njit(cache=True, nogil=True)
def _place_groups(groups, assign, n_conf, agree, penalty, member_table, n_g, model, x, index, labels, positions,
                  status, confidence, key, rot, trans, ch_m, ch_p, ch_st, ch_c):
    """Write the located rigid and small groups' markers, then the children, into a frame's answer (in place).

    Each observed marker takes its point (confidence ``n / n_g * (1 - penalty / 2)``, ``n`` its group's
    confirmed markers plus its agreeing joints ``agree[g]``, at most ``n_g``); a rigid
    group's unobserved markers are estimated at the pose fitted to its observed ones (half that
    confidence; the pose from the frame's cache ``key, rot, trans``, :func:`labeler.joints.cached_pose`).
    The children ``ch_*`` (marker, point or -1, status, confidence) last (:func:`_place_children`).
    """
    slots = member_table.shape[1]
    for r in range(len(groups)):
        g = groups[r]
        n = float(min(n_conf[r] + agree[g], n_g[g]))
        base = (n / n_g[g]) * (1.0 - 0.5 * penalty[r])
        need = False
        for s in range(slots):
            mk = member_table[g, s]
            if mk < 0:
                continue
            p = assign[r, s]
            if p >= 0:
                positions[mk] = x[p]
                status[mk] = _OBSERVED
                confidence[mk] = base
                labels[index[p]] = mk
            else:
                need = True
        if not need or n_g[g] < 3:
            continue
        cached_pose(g, assign[r], model, member_table, x, key, rot, trans)
        rot_g, t = rot[g], trans[g]
        for s in range(slots):
            mk = member_table[g, s]
            if mk < 0 or assign[r, s] >= 0:
                continue
            for c in range(3):
                positions[mk, c] = posed_coordinate(model[g, s], rot_g, t, c)
            status[mk] = _ESTIMATED
            confidence[mk] = 0.5 * base
    _place_children(ch_m, ch_p, ch_st, ch_c, x, index, labels, positions, status, confidence)


class Tie:
    """A component of the selection left with several near-best answers (:func:`select`).

    Attributes
    ----------
    solutions : list of list of tuple
        Per answer, its entries ``(group, assignment (tuple of S ints), n_confirmed, penalty, residual)``.
    groups : list of int
        The component's groups, ascending.
    same_presence : bool
        Every answer holds the same groups.
    sol_start : (N + 1,) int64
        Answer n is the entries ``sol_start[n]:sol_start[n + 1]`` of the arrays below.
    sol_groups, sol_assign, sol_res : (E,), (E, S) int64, (E,) float64
        The entries' groups, points per slot and residuals.
    points : (P,) int64
        Every point of every answer (the component's reserved points), with repeats.
    """

    __slots__ = ("solutions", "groups", "same_presence", "sol_start", "sol_groups", "sol_assign", "sol_res", "points")

    @classmethod
    def of(cls, grp, assign, res, sols, grp_l, rows_l, n_l, pen_l, res_l) -> "Tie":
        """The tie of the answers ``sols`` (each a list of rows of the selection's arrays ``grp``, ``assign``,
        ``res``; ``*_l`` the same as lists)."""
        tie = cls()
        tie.solutions = [[(grp_l[i], tuple(rows_l[i]), n_l[i], pen_l[i], res_l[i]) for i in sol] for sol in sols]
        ent = list(chain.from_iterable(sols))
        group_of = grp_l.__getitem__
        presence = [frozenset(map(group_of, sol)) for sol in sols]
        tie.groups = sorted(presence[0].union(*presence[1:]))
        tie.same_presence = all(x == presence[0] for x in presence)
        tie.sol_start = np.array(list(accumulate([len(sol) for sol in sols], initial=0)), dtype=np.int64)
        ent_a = np.array(ent, dtype=np.int64)
        tie.sol_groups, tie.sol_assign, tie.sol_res = grp[ent_a], assign[ent_a], res[ent_a]
        tie.points = tie.sol_assign[tie.sol_assign >= 0]
        return tie


def search_candidates(tables: SearchTables, table: FrameTable, groups: np.ndarray):
    """Candidate assignments (C, S) of point indices for the given rigid groups.

    Parameters
    ----------
    tables : SearchTables
    table : FrameTable
    groups : (R,) int64
        Rigid groups to search.

    Returns
    -------
    None or tuple
        ``(group (C,), assign (C, S), n_confirmed (C,), penalty (C,),
        residual (C,), score (C,))``, sorted by group then best score first.
    """
    tris = tables.tris
    if len(groups) == 0 or len(table.x) < 3:
        return None
    two_pass = len(table.x) > tables.single_pass_max_points
    if two_pass:
        tasks = tables.first_task if len(groups) == len(tables.rigid) else tables.first_task[
            np.searchsorted(tables.rigid, groups)]
    else:
        tasks = tables.all_tasks_flat if len(groups) == len(tables.rigid) else np.concatenate(
            [tables.all_tasks[i] for i in groups])
    out = search_frame(table.x, table.d, table.bin_start, table.pair_i, table.pair_j, tasks, two_pass, tables.need,
                       tables.rest_start, tables.rest_flat, tris.length, tris.tol, tris.other, tris.stu,
                       tris.other_length, tris.other_tol, tris.gate, tris.gate_min, tris.mirror_gap, tris.group,
                       tables.tri_slot, tables.other_slot, tables.slots, tables.n_groups,
                       tables.settings.max_candidates, MAX_PER_TASK, CONFIRM_MAX, CONFIRM_CHI2)
    return out if len(out[0]) else None


def select(tables: SearchTables, state: FrameState, cands) -> list:
    """One consistent answer over all groups' candidates; the components left tied.

    The candidates (plus, for two candidates of different groups sharing
    one point, copies of each without it) are packed as
    :func:`labeler.selection.near_optimal_packings` packs them (compiled:
    :func:`labeler.selection.packing_plan`): compatible candidates
    of largest total weight (1 for the triangle, 5 per further confirmed
    marker, minus ``0.05`` per unit of residual), every solution within
    ``0.05 * tie_margin`` of the best kept. A component with one solution is
    accepted into ``state.assigned``. The components with several solutions
    (a self-symmetric group, a triangle fitting two groups) are returned,
    their points reserved in ``state.used``, for
    :func:`labeler.neighbours.resolve_pending` to settle with every located
    marker.

    Returns
    -------
    list of Tie
        The tied components.
    """
    if cands is None:
        return []
    used, assigned = state.used, state.assigned
    grp, assign, n_conf, pen, res, score = cands
    taken = np.zeros(tables.n_groups, dtype=bool)
    if assigned:
        taken[list(assigned)] = True
    lam = 0.05
    margin = lam * tables.settings.tie_margin
    # a triangle alone is weak evidence (among K points many triples match some triangle); every
    # further vertex confirmed at its predicted place is strong evidence: weight 1 + 5 (n - 3) - lam * residual
    grp, assign, pen, res, n_conf, weight, order, start, sol_start, entry_start, entry, fallback = packing_plan(
        grp, assign, pen, res, taken, used, tables.min_confirmed, lam=lam, margin=margin)
    if len(grp) == 0:
        return []
    n_comp = len(fallback)
    if sol_start[n_comp] == n_comp and not fallback.any():  # one solution each: accepted, in component order
        was_empty = not assigned
        g_e, a_e, n_e, pe_e = grp[entry], assign[entry], n_conf[entry], pen[entry]
        for g, a, n, pe in zip(g_e.tolist(), a_e.tolist(), n_e.tolist(), pe_e.tolist()):
            assigned[g] = (tuple(a), n, pe)
        if was_empty:  # the whole dict, as arrays (for assemble, until a later step changes it)
            assigned.arrays = (g_e, a_e, n_e, pe_e)
        return []
    grp_l, n_l, pen_l, res_l, rows_l = grp.tolist(), n_conf.tolist(), pen.tolist(), res.tolist(), assign.tolist()
    sol_l, es_l, ent_l = sol_start.tolist(), entry_start.tolist(), entry.tolist()
    pending = []
    taken_pts = []
    for q in range(n_comp):
        if fallback[q]:  # exact ties: the reference order (points marked used below)
            sols = component_packings(grp, assign, weight, order[start[q]:start[q + 1]].tolist(), margin=margin)
            if len(sols) > 1:
                for sol in sols:
                    for i in sol:
                        taken_pts += rows_l[i]
        else:
            sols = [ent_l[es_l[n]:es_l[n + 1]] for n in range(sol_l[q], sol_l[q + 1])]
        if len(sols) == 1:
            for i in sols[0]:
                assigned[grp_l[i]] = (tuple(rows_l[i]), n_l[i], pen_l[i])
                if fallback[q]:
                    taken_pts += rows_l[i]
        else:  # several equally good answers: decided later, with every located marker (children too)
            pending.append(Tie.of(grp, assign, res, sols, grp_l, rows_l, n_l, pen_l, res_l))
    if taken_pts:
        pts = np.array(taken_pts, dtype=np.int64)
        used[pts[pts >= 0]] = True
    return pending


def accept(state: FrameState, g: int, a: tuple, n: int, pe: float) -> None:
    """Group ``g`` takes assignment ``a`` (``n`` confirmed, penalty ``pe``); its points are used."""
    state.assigned[g] = (a, n, pe)
    used = state.used
    for p in a:
        if p >= 0:
            used[p] = True


def label_points(tables: SearchTables, points: np.ndarray, names: tuple, *, previous=None, known=None) -> FrameLabels:
    """Label one frame of unordered points (the steps of this module, in order).

    Parameters
    ----------
    tables : SearchTables
    points : (K, 3) float64, mm
        Observed points; NaN rows are ignored.
    names : (M,) tuple of str
        Marker names (the answer's ``names``).
    previous : (M, 3) float64, mm, optional
        Tracking: the previous frame's observed marker positions (NaN
        otherwise); its groups verified first (:func:`labeler.tracking.track_groups`).
    known : (groups (R,) int64, assign (R, S) int64), optional
        Rigid groups already located (by a caller that tracks them,
        :mod:`labeler.subset_search`): per group the index into ``points``
        of each slot's point (-1: none). They are accepted first, as
        ``previous``'s verified groups are, and only the other groups are
        searched for (the known ones are the context of the neighbour and
        joint steps).

    Returns
    -------
    FrameLabels
    """
    table = frame_table(points, duplicate_mm=tables.settings.duplicate_mm)
    state = FrameState.start(table)
    search_groups = tables.rigid
    if known is not None and len(table.x):
        search_groups = accept_known(tables, state, table, *known)
    if previous is not None and len(table.x):
        tracked = track_groups(tables, tables.model[tables.marker_group, tables.slot],
                               tables.settings.tracking_gate_mm, table, previous)
        for g, (a, n, pe) in tracked.items():
            accept(state, g, a, n, pe)
        search_groups = np.array([g for g in search_groups if g not in state.assigned], dtype=np.int64)
    cands = search_candidates(tables, table, search_groups)
    pending = select(tables, state, cands)
    if pending:
        pending = resolve_pending(tables, state, pending, final=False)
    refine(tables, state, cands)
    check_joints(tables, state)
    find_children(tables, state)
    while pending:  # each answer settled may settle the next (a located neighbour, a joint)
        left = resolve_pending(tables, state, pending, final=False)
        if len(left) == len(pending):
            resolve_pending(tables, state, left)
            break
        pending = left
    validate_weak(tables, state)
    if tables.child_order:
        find_children(tables, state)  # points freed since, parents placed since
    find_by_joints(tables, state)
    find_leftovers(tables, state)
    if state.children:
        refine(tables, state, cands)
    joints_agree = check_joints(tables, state)
    return assemble(tables, state, len(points), names, joints_agree)


def empty_labels(tables: SearchTables, k: int, names: tuple) -> FrameLabels:
    """The answer of a frame of ``k`` points with nothing found."""
    m = tables.n_markers
    return FrameLabels(np.full(k, -1, np.int64), np.full((m, 3), np.nan), np.full(m, _MISSING, np.int8),
                       np.zeros(m), names)


def assemble(tables: SearchTables, state: FrameState, k: int, names: tuple, joints_agree=None) -> FrameLabels:
    """The frame's answer from its final state.

    Observed markers take their points; the missing markers of each rigid
    group are estimated at the pose fitted to its observed ones (compiled);
    an ambiguous group's markers are observed where all its options agree,
    estimated where every option puts them at the same place, ambiguous
    otherwise; the children as placed. A learned joint that agrees with a
    located neighbour (``joints_agree`` (G,) int64, per group, or None) counts like one
    more confirmed marker in the confidence.
    """
    table, assigned, ambiguous, child_result = state.table, state.assigned, state.ambiguous, state.children
    tb = tables
    m = tb.n_markers
    labels = np.empty(k, dtype=np.int64)  # filled in place: what np.full does, without its overhead
    labels.fill(-1)
    positions = np.empty((m, 3))
    positions.fill(np.nan)
    status = np.empty(m, dtype=np.int8)
    status.fill(_MISSING)
    confidence = np.zeros(m)
    children_now = bool(child_result) and not ambiguous  # else written after the ambiguous groups (_place_ambiguous)
    if children_now:
        ch_m, ch_p, ch_st, ch_c = child_result.as_arrays()
    else:
        ch_m = ch_p = ch_st = _NONE_I
        ch_c = _NONE_F
    if assigned or children_now:
        ga, a_arr, n_c, pe_arr = assigned.as_arrays(tb.slots) if assigned else _NO_ASSIGNED[tb.slots]
        if joints_agree is None:
            joints_agree = _no_agree(tb.n_groups)
        _place_groups(ga, a_arr, n_c, joints_agree, pe_arr, tb.member_table, tb.n_g, tb.model, table.x, table.index,
                      labels, positions, status, confidence, *state.poses(tb.n_groups, tb.slots), ch_m, ch_p, ch_st,
                      ch_c)
    if ambiguous:  # batched weighted fits of the model onto each ambiguous option's points
        rows = [(g, o) for g, options in ambiguous.items() for o in options]
        gi = np.array([r[0] for r in rows])
        a = np.array([r[1] for r in rows], dtype=np.int64)
        w = (a >= 0) & (tb.member_table[gi] >= 0)
        est = fit_rigid(tb.model[gi], table.x[np.maximum(a, 0)], w)
        amb_g = np.fromiter(ambiguous, dtype=np.int64, count=len(ambiguous))
        opt_start = np.array(list(accumulate([len(v) for v in ambiguous.values()], initial=0)), dtype=np.int64)
        ch_m, ch_p, ch_st, ch_c = child_result.as_arrays() if child_result else (_NONE_I, _NONE_I, _NONE_I, _NONE_F)
        _place_ambiguous(amb_g, opt_start, a, est, tb.member_table, tb.n_g, tb.gate_pos, table.x, table.index, labels,
                         positions, status, confidence, ch_m, ch_p, ch_st, ch_c)
    return FrameLabels(labels, positions, status, confidence, names)
