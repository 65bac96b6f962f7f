"""The labeler's frozen tables: everything the per-frame search needs from a marker set, built once.

:class:`SearchSettings` holds the labeler's numeric options (tolerances,
gates, margins); :meth:`SearchTables.from_markerset` turns a marker set and
those settings into plain arrays: per group its members and slots, the rigid
model, the triangle table sorted for range search with the (s, t, u)
coordinates of the further vertices and the mirror gaps
(:func:`labeler.distances.build_triangle_table`), the pair tolerances and the
learned cross-group ranges, the child groups in parent-first order, the
learned joints. Every step of the search (:mod:`labeler.search`,
:mod:`labeler.engine`, :mod:`labeler.neighbours`, :mod:`labeler.tracking`) reads these tables and
nothing else of the marker set; nothing here changes after construction.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from labeler.distances import TriangleTable, build_triangle_table
from labeler.markerset import MarkerSet

__all__ = ["SearchSettings", "SearchTables"]


def _read_only(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class SearchSettings:
    """Numeric options of the per-frame search (see :class:`labeler.search.Labeler` for each)."""

    tolerance_scale: float = 3.0
    tolerance_floor_mm: float = 5.0
    gate_scale: float = 2.0
    tracking_gate_mm: float = 30.0
    max_candidates: int = 8
    max_triangles: int = 10
    tie_margin: float = 1.0
    neighbour_margin: float = 4.0
    joint_gate_mm: float = 10.0
    joint_gate_scale: float = 4.0
    duplicate_mm: float = 0.5


@dataclass(frozen=True, eq=False)
class SearchTables:
    """Precomputed tables of a marker set for the search (G groups, M markers, S = largest group).

    Attributes
    ----------
    n_markers, n_groups : int
    marker_group : (M,) int64
        Group of each marker.
    parent : (G,) int64
        Parent group of each group, -1 for a root.
    parent_list : tuple of int
        The same as plain Python ints.
    near_groups : tuple of tuple of int
        Per group, its parent, grandparent and child groups (those that exist), in that order.
    members : tuple of (n_g,) int64
        Markers of each group.
    member_lists : tuple of tuple of int
        The same as plain Python ints (for the per-frame steps that read them one by one).
    n_g : (G,) int64
        Group sizes.
    slots : int
        S, the largest group size.
    member_table : (G, S) int64
        Marker of each group slot, -1 padding.
    slot : (M,) int64
        Slot of each marker in its group.
    rigid : (R,) int64
        Groups of 3 or more markers (found by the triangle search).
    rigid_list : tuple of int
        The same as plain Python ints.
    need : (G,) int64
        Confirmed markers that make a group's first triangle enough (min(n_g, 4)).
    min_confirmed : (G,) int64
        Confirmed markers a group's answer needs: max(3, n_g - 3).
    model : (G, S, 3) float64, mm
        Model positions per group slot (0 padding).
    tol : (M, M) float64, mm
        Pair tolerances (``MarkerSet.tolerance_mm``).
    mean : (M, M) float64, mm
        Learned mean distances.
    zden : (M, M) float64, mm
        Spread for z-scores: ``max(distance_std, tolerance_floor_mm)``.
    range_lo, range_hi : (M, M) float64, mm
        Learned distance range widened by the tolerance.
    range_known : (M, M) bool
        A learned range between markers of different groups.
    any_ranges : bool
        The set learned cross-group ranges (fitted from trajectories).
    gate_pos : (G,) float64, mm
        Position gate per group (``gate_scale`` times its largest tolerance).
    tris : TriangleTable
        Every triangle of every rigid group.
    tri_slot, other_slot : (N, 3), (N, O) int64
        Group slot of each triangle's vertices and further vertices (-1 padding).
    first_task : (R,) int64
        Best triangle of each rigid group.
    all_tasks, rest_tasks : tuple of int64 arrays
        Per group, its first ``max_triangles`` triangles, and those but the first.
    all_tasks_flat : (N',) int64
        ``all_tasks`` of every rigid group, concatenated (the tasks of a frame with no group tracked).
    rest_start, rest_flat : (G + 1,), (N'',) int64
        ``rest_tasks`` concatenated: group g's are ``rest_flat[rest_start[g]:rest_start[g + 1]]``.
    single_pass_max_points : int
        Frames of at most this many points search every triangle at once.
    child_order : tuple of int
        Groups of fewer than 3 markers, parents first.
    child_levels : tuple of tuple of int
        The same, level by level down the parent tree.
    contest_pairs : (P, 3) int64
        (group, m1, m2) of every ordered within-group marker pair.
    joint_child, joint_parent : (J,) int64
        Learned joints between a rigid group and its rigid parent.
    joint_in_group, joint_in_parent : (J, 3) float64, mm
        The joint centre in the child's and in the parent's model frame.
    joint_gate : (J,) float64, mm
        ``joint_gate_mm + joint_gate_scale * joint_spread_mm``.
    joint_ends : (J, 2, 3) float64, mm
        ``joint_in_group`` and ``joint_in_parent`` side by side (index 0: the child's frame, 1: the parent's).
    joint_list : tuple of (int, int)
        ``(joint_child, joint_parent)`` of each joint as plain Python ints.
    joints_by_group : (parent (G,), centre in parent (G, 3), centre in group (G, 3))
        The same per group, as :func:`labeler.trajectories.joint_mates` takes them.
    all_groups, no_groups : (G,) bool
        All True, all False (read-only masks for the steps that take a mask of groups).
    settings : SearchSettings
        The options the tables were built with (the steps read their margins here).
    """

    n_markers: int
    n_groups: int
    marker_group: np.ndarray
    parent: np.ndarray
    parent_list: tuple
    near_groups: tuple
    members: tuple
    member_lists: tuple
    n_g: np.ndarray
    slots: int
    member_table: np.ndarray
    slot: np.ndarray
    rigid: np.ndarray
    rigid_list: tuple
    need: np.ndarray
    min_confirmed: np.ndarray
    model: np.ndarray
    tol: np.ndarray
    mean: np.ndarray
    zden: np.ndarray
    range_lo: np.ndarray
    range_hi: np.ndarray
    range_known: np.ndarray
    any_ranges: bool
    gate_pos: np.ndarray
    tris: TriangleTable
    tri_slot: np.ndarray
    other_slot: np.ndarray
    first_task: np.ndarray
    all_tasks: tuple
    rest_tasks: tuple
    all_tasks_flat: np.ndarray
    rest_start: np.ndarray
    rest_flat: np.ndarray
    single_pass_max_points: int
    child_order: tuple
    child_levels: tuple
    contest_pairs: np.ndarray
    joint_child: np.ndarray
    joint_parent: np.ndarray
    joint_in_group: np.ndarray
    joint_in_parent: np.ndarray
    joint_gate: np.ndarray
    joint_ends: np.ndarray
    joint_list: tuple
    joints_by_group: tuple
    all_groups: np.ndarray
    no_groups: np.ndarray
    settings: SearchSettings

    @classmethod
    def from_markerset(cls, ms: MarkerSet, settings: SearchSettings) -> "SearchTables":
        """Build the tables of ``ms`` for ``settings`` (once per labeler).

        Parameters
        ----------
        ms : MarkerSet
        settings : SearchSettings

        Returns
        -------
        SearchTables
        """
        m, g = ms.n_markers, ms.n_groups
        tol = ms.tolerance_mm(scale=settings.tolerance_scale, floor_mm=settings.tolerance_floor_mm)
        range_lo = ms.distance_min - tol
        range_hi = ms.distance_max + tol
        zden = np.maximum(ms.distance_std, settings.tolerance_floor_mm)
        range_known = np.isfinite(range_lo) & (ms.marker_group[:, None] != ms.marker_group[None, :])
        members = tuple(np.asarray(ms.group_members(i), dtype=np.int64) for i in range(g))
        n_g = np.array([len(x) for x in members], dtype=np.int64)
        s = int(n_g.max())
        table = np.full((g, s), -1, dtype=np.int64)
        slot = np.zeros(m, dtype=np.int64)
        for i, mem in enumerate(members):
            table[i, : len(mem)] = mem
            slot[mem] = np.arange(len(mem))
        parent = np.array([ms.parent_index(i) for i in range(g)], dtype=np.int64)
        rigid = np.flatnonzero(n_g >= 3)
        model = np.where(table[..., None] >= 0, ms.positions[np.maximum(table, 0)], 0.0)
        tris = build_triangle_table(ms, tol, gate_scale=settings.gate_scale)
        tri_slot = slot[tris.markers]
        other_slot = np.where(tris.other >= 0, slot[np.maximum(tris.other, 0)], -1)
        order = tris.group_order
        first_task = np.array([order[i][0] for i in rigid], dtype=np.int64)
        rest_tasks = tuple(order[i][1 : settings.max_triangles] for i in range(g))
        all_tasks = tuple(order[i][: settings.max_triangles] for i in range(g))
        # child groups in parent-first order
        child = [i for i in range(g) if n_g[i] < 3]
        done = set(int(i) for i in rigid)
        ordered = []
        while child:
            progress = False
            for c in list(child):
                p = int(parent[c])
                if p in done or p < 0:
                    ordered.append(c)
                    done.add(c)
                    child.remove(c)
                    progress = True
            if not progress:  # parents among children only through cycles, refused by MarkerSet
                ordered += child
                break
        level = {}
        for c in ordered:
            p = int(parent[c])
            level[c] = level.get(p, 0) + 1 if p >= 0 and n_g[p] < 3 else 1
        child_levels = tuple(tuple(c for c in ordered if level[c] == k) for k in sorted(set(level.values())))
        # within-group marker pairs (both orders) of every group: (group, m1, m2), for the contest check
        contest_pairs = np.array([(gi, a, b) for gi, mem in enumerate(members) for a in mem.tolist()
                                  for b in mem.tolist() if a != b], dtype=np.int64).reshape(-1, 3)
        # learned joints between rigid groups and their rigid parents (the skeleton check)
        jk = [c for c in range(g) if np.isfinite(ms.joint_spread_mm[c]) and n_g[c] >= 3
              and parent[c] >= 0 and n_g[parent[c]] >= 3]
        joint_child = np.array(jk, dtype=np.int64)
        joint_parent = parent[joint_child] if jk else np.zeros(0, dtype=np.int64)
        joint_in_group = ms.joint_in_group[jk].reshape(-1, 3)
        joint_in_parent = ms.joint_in_parent[jk].reshape(-1, 3)
        joint_gate = settings.joint_gate_mm + settings.joint_gate_scale * ms.joint_spread_mm[jk]
        jparent = np.full(g, -1, dtype=np.int64)
        jp, jg = np.full((g, 3), np.nan), np.full((g, 3), np.nan)
        jparent[jk], jp[jk], jg[jk] = joint_parent, joint_in_parent, joint_in_group
        gate_pos = settings.gate_scale * np.array(
            [np.nanmax(np.where(np.isfinite(tol[mem][:, mem]), tol[mem][:, mem], 0.0)) for mem in members]
        )
        parent_list = tuple(parent.tolist())
        near_groups = []
        for i in range(g):
            near = [parent_list[i]]
            if near[0] >= 0:
                near.append(parent_list[near[0]])
            near += [c for c in range(g) if parent_list[c] == i]
            near_groups.append(tuple(x for x in near if x >= 0))
        return cls(
            n_markers=m, n_groups=g, marker_group=np.asarray(ms.marker_group, dtype=np.int64), parent=parent,
            parent_list=parent_list, near_groups=tuple(near_groups), rigid_list=tuple(rigid.tolist()),
            joint_list=tuple(zip(joint_child.tolist(), joint_parent.tolist())),
            joint_ends=np.stack([joint_in_group, joint_in_parent], axis=1).reshape(-1, 2, 3),
            members=members, member_lists=tuple(tuple(x.tolist()) for x in members), n_g=n_g, slots=s, member_table=table, slot=slot, rigid=rigid,
            need=np.minimum(n_g, 4),
            # a large group seen by its triangle only is more likely a chance triple of other points than a
            # group with all but 3 of its markers hidden: a group of n markers needs max(3, n - 3) confirmed
            min_confirmed=np.maximum(3, n_g - 3),
            model=model, tol=tol, mean=ms.distance_mean, zden=zden, range_lo=range_lo, range_hi=range_hi,
            range_known=range_known, any_ranges=bool(range_known.any()), gate_pos=gate_pos, tris=tris,
            tri_slot=tri_slot, other_slot=other_slot, first_task=first_task, all_tasks=all_tasks,
            rest_tasks=rest_tasks,
            rest_start=np.concatenate([[0], np.cumsum([len(r) for r in rest_tasks])]).astype(np.int64),
            rest_flat=np.concatenate(list(rest_tasks) + [np.zeros(0, dtype=np.int64)]).astype(np.int64),
            all_tasks_flat=np.concatenate([all_tasks[i] for i in rigid] + [np.zeros(0, dtype=np.int64)]).astype(np.int64),
            # few points: every triangle at once (fewer calls); many points: the best triangle of each group
            # first, the others only for the groups it did not find with a 4th marker
            single_pass_max_points=80,
            child_order=tuple(ordered), child_levels=child_levels, contest_pairs=contest_pairs,
            joint_child=joint_child, joint_parent=joint_parent, joint_in_group=joint_in_group,
            joint_in_parent=joint_in_parent, joint_gate=joint_gate, joints_by_group=(jparent, jp, jg),
            all_groups=_read_only(np.ones(g, dtype=bool)), no_groups=_read_only(np.zeros(g, dtype=bool)),
            settings=settings,
        )
