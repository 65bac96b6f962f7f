"""Asymmetry margins of a marker layout: the exact figures a layout is judged by.

A layout is ``positions (M, 3)`` mm in each marker's group frame plus
``marker_group (M,)``. The index structures over it (triangles, triangle pairs,
4th-vertex combinations, group pairs, spacing pairs) are built once into a
frozen :class:`LayoutStructure` by :func:`build_layout_structure`;
:func:`layout_margins` then reports the exact margins (all mm):

- congruence: for every pair of triangles, within a group and across groups,
  ``max_i |a_(i) - b_(i)|`` over the sorted side lengths (the pair is confusable
  when all three sorted sides agree within the labeler's tolerance). Distances
  cannot tell a triangle from its mirror image, so this also covers mirrored
  triangles, and a left group that is a mirror copy of its right group scores 0;
- polyhedron distinctness between two groups: the smallest, over injective
  vertex correspondences, of the largest distance difference over corresponding
  pairs, with one marker of a group missing (``polyhedron_margin_mm``) or all
  present (``polyhedron_full_margin_mm``). It is bounded below by the
  cross-group triangle congruence, so the optimizer need not constrain it;
- mirror: for groups of 4 or more markers, the distance of each further vertex
  from the plane of each triangle of its group (a planar group equals its own
  mirror image);
- isosceles: the smaller of ``a_(2) - a_(1)`` and ``a_(3) - a_(2)`` per triangle;
- degeneracy: the smallest altitude of each triangle;
- spacing: centre-to-centre distances within a group and, in the rest pose, to
  the markers of neighbouring groups;
- accuracy: the RMS distance of a group's markers about their centroid.

The smooth constraints with analytic gradients used by the optimizer live in
:mod:`layoutopt.objective`.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numba
import numpy as np

from layoutopt.errors import LayoutoptError

__all__ = [
    "LayoutStructure",
    "LayoutStructureError",
    "MarginWitness",
    "Margins",
    "bottleneck_match",
    "build_layout_structure",
    "layout_margins",
    "polyhedron_distance",
    "world_positions",
]


class LayoutStructureError(LayoutoptError):
    """A layout's groups, markers or transforms are inconsistent."""


@dataclass(frozen=True)
class LayoutStructure:
    """Index structures over a layout, built once from its grouping.

    Attributes
    ----------
    group_names : (G,) str
    marker_names : (M,) str
    marker_group : (M,) int64
        Group index of each marker.
    pair_index : (D, 2) int64
        All within-group marker pairs ``i < j`` (the group's distances).
    triangles : (T, 3) int64
        All within-group marker triples, ascending.
    triangle_group : (T,) int64
    triangle_sides : (T, 3) int64
        Row of ``pair_index`` for the side opposite each triangle vertex.
    triangle_pairs : (P, 2) int64
        All pairs of triangles ``a < b``, within and across groups.
    mirror_combos : (Q, 4) int64
        ``(A, B, C, D)``: a triangle of a group with 4+ markers and a further
        vertex D of the same group.
    group_pairs : (H, 2) int64
        All pairs of distinct groups (polyhedron distinctness).
    left_right_pairs : (L, 2) int64
        ``(name_l, name_r)`` group pairs matched by the ``_l`` / ``_r`` suffix.
    neighbour_pairs : (N, 2) int64
        Neighbouring groups whose markers must keep the spacing in the rest pose.
    cross_spacing_pairs : (C, 2) int64
        Marker pairs ``(i, j)`` of neighbouring groups.
    spread_mm : (G,) float64, mm
        Expected spread of a group's distances (soft tissue); thigh > head.
    group_to_world : (G, 4, 4) float64, mm
        Rest-pose world-from-group transforms (identity when not given).
    pose_to_world : (P, G, 4, 4) float64, mm
        World-from-group transforms of poses in which markers of neighbouring
        groups must keep ``min_posed_spacing_mm`` apart (P may be 0).
    joint_centres : (J, 3) float64, mm
        Rest-pose joint centres (world) near which skin moves more (J may be 0:
        no such knowledge; see :func:`layoutopt.objective.joint_amplitude`).
    """

    group_names: tuple
    marker_names: tuple
    marker_group: np.ndarray
    pair_index: np.ndarray
    triangles: np.ndarray
    triangle_group: np.ndarray
    triangle_sides: np.ndarray
    triangle_pairs: np.ndarray
    mirror_combos: np.ndarray
    group_pairs: np.ndarray
    left_right_pairs: np.ndarray
    neighbour_pairs: np.ndarray
    cross_spacing_pairs: np.ndarray
    spread_mm: np.ndarray
    group_to_world: np.ndarray
    pose_to_world: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 4, 4)))
    joint_centres: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    @property
    def n_markers(self) -> int:
        return len(self.marker_names)

    @property
    def n_groups(self) -> int:
        return len(self.group_names)

    def group_members(self, group: int) -> np.ndarray:
        """Marker indices of group ``group``, ascending."""
        return np.flatnonzero(self.marker_group == group)


def _frozen(array, dtype) -> np.ndarray:
    out = np.array(array, dtype=dtype)
    out.setflags(write=False)
    return out


def build_layout_structure(group_names, marker_group, *, marker_names=None,
                           neighbour_pairs=(), spread_mm=None,
                           group_to_world=None, pose_to_world=None, joint_centres=None) -> LayoutStructure:
    """Build the index structures of a layout from its grouping.

    Parameters
    ----------
    group_names : sequence of str, (G,)
    marker_group : (M,) int
        Group index of each marker; every group needs 3 or more markers.
    marker_names : sequence of str, (M,), optional
        Defaults to ``"<group><k>"``.
    neighbour_pairs : sequence of (str, str)
        Group-name pairs whose markers must keep the spacing in the rest pose.
    spread_mm : (G,) float, mm, optional
        Expected distance spread of each group (default 1 for all).
    group_to_world : (G, 4, 4) float, mm, optional
        Rest-pose world-from-group transforms; required for neighbour spacing.
    pose_to_world : (P, G, 4, 4) float, mm, optional
        Posed world-from-group transforms for the posed neighbour spacing.
    joint_centres : (J, 3) float, mm, optional
        Rest-pose joint centres (world); the objective counts a margin near them in the
        larger skin motion there (:func:`layoutopt.objective.joint_amplitude`).

    Returns
    -------
    LayoutStructure

    Examples
    --------
    >>> s = build_layout_structure(["a", "b"], [0, 0, 0, 1, 1, 1, 1])
    >>> s.triangles.shape, s.triangle_pairs.shape, s.mirror_combos.shape
    ((5, 3), (10, 2), (4, 4))
    """
    group_names = tuple(str(g) for g in group_names)
    n_groups = len(group_names)
    if len(set(group_names)) != n_groups:
        raise LayoutStructureError(f"group_names: expected unique names, got {list(group_names)}")
    marker_group = np.asarray(marker_group)
    if marker_group.ndim != 1 or not np.issubdtype(marker_group.dtype, np.integer):
        raise LayoutStructureError(
            f"marker_group: expected a (M,) integer array, got shape {marker_group.shape} "
            f"dtype {marker_group.dtype}")
    if marker_group.size and (marker_group.min() < 0 or marker_group.max() >= n_groups):
        raise LayoutStructureError(
            f"marker_group: expected indices in [0, {n_groups}), got "
            f"[{marker_group.min()}, {marker_group.max()}]")
    counts = np.bincount(marker_group, minlength=n_groups)
    if np.any(counts < 3):
        bad = [group_names[g] for g in np.flatnonzero(counts < 3)]
        raise LayoutStructureError(f"marker_group: expected 3 or more markers per group, got fewer in {bad}")
    n_markers = marker_group.size
    if marker_names is None:
        seen = {}
        marker_names = []
        for g in marker_group:
            seen[g] = seen.get(g, 0) + 1
            marker_names.append(f"{group_names[g]}{seen[g]}")
    marker_names = tuple(str(m) for m in marker_names)
    if len(marker_names) != n_markers:
        raise LayoutStructureError(
            f"marker_names: expected {n_markers} names, got {len(marker_names)}")

    pairs, triangles, tri_group, mirror = [], [], [], []
    for g in range(n_groups):
        members = np.flatnonzero(marker_group == g)
        pairs.extend(itertools.combinations(members, 2))
        for tri in itertools.combinations(members, 3):
            triangles.append(tri)
            tri_group.append(g)
            if members.size >= 4:
                mirror.extend((*tri, d) for d in members if d not in tri)
    pair_row = {p: k for k, p in enumerate(pairs)}
    sides = [(pair_row[(b, c)], pair_row[(a, c)], pair_row[(a, b)]) for a, b, c in triangles]
    tri_pairs = list(itertools.combinations(range(len(triangles)), 2))
    group_pairs = list(itertools.combinations(range(n_groups), 2))

    index = {name: g for g, name in enumerate(group_names)}
    lr = [(index[n], index[n[:-2] + "_r"]) for n in group_names
          if n.endswith("_l") and n[:-2] + "_r" in index]
    neighbours = []
    for pair in neighbour_pairs:
        try:
            a, b = (index[str(p)] for p in pair)
        except KeyError as exc:
            raise LayoutStructureError(
                f"neighbour_pairs: expected group names from {list(group_names)}, got {tuple(pair)}") from exc
        if a != b:
            neighbours.append((min(a, b), max(a, b)))
    neighbours = sorted(set(neighbours))
    cross = [(i, j) for a, b in neighbours
             for i in np.flatnonzero(marker_group == a) for j in np.flatnonzero(marker_group == b)]

    if spread_mm is None:
        spread_mm = np.ones(n_groups)
    spread_mm = np.asarray(spread_mm, dtype=float)
    if spread_mm.shape != (n_groups,) or not np.all(spread_mm > 0):
        raise LayoutStructureError(
            f"spread_mm: expected ({n_groups},) positive values, got {spread_mm.tolist()}")
    if group_to_world is None:
        if neighbours:
            raise LayoutStructureError(
                "group_to_world: expected (G, 4, 4) rest transforms when neighbour_pairs are given, got None")
        group_to_world = np.broadcast_to(np.eye(4), (n_groups, 4, 4))
    group_to_world = np.asarray(group_to_world, dtype=float)
    if group_to_world.shape != (n_groups, 4, 4):
        raise LayoutStructureError(
            f"group_to_world: expected shape ({n_groups}, 4, 4), got {group_to_world.shape}")

    pose_to_world = np.zeros((0, n_groups, 4, 4)) if pose_to_world is None else np.asarray(pose_to_world, float)
    if pose_to_world.ndim != 4 or pose_to_world.shape[1:] != (n_groups, 4, 4):
        raise LayoutStructureError(
            f"pose_to_world: expected shape (P, {n_groups}, 4, 4), got {pose_to_world.shape}")

    joint_centres = np.zeros((0, 3)) if joint_centres is None else np.asarray(joint_centres, float)
    if joint_centres.ndim != 2 or joint_centres.shape[1] != 3 or not np.all(np.isfinite(joint_centres)):
        raise LayoutStructureError(f"joint_centres: expected finite (J, 3) mm, got shape {joint_centres.shape}")

    def ints(rows, width):
        return _frozen(np.reshape(np.array(rows, dtype=np.int64), (-1, width)), np.int64)

    return LayoutStructure(
        group_names=group_names, marker_names=marker_names,
        marker_group=_frozen(marker_group, np.int64),
        pair_index=ints(pairs, 2), triangles=ints(triangles, 3),
        triangle_group=_frozen(tri_group, np.int64), triangle_sides=ints(sides, 3),
        triangle_pairs=ints(tri_pairs, 2), mirror_combos=ints(mirror, 4),
        group_pairs=ints(group_pairs, 2), left_right_pairs=ints(lr, 2),
        neighbour_pairs=ints(neighbours, 2), cross_spacing_pairs=ints(cross, 2),
        spread_mm=_frozen(spread_mm, float), group_to_world=_frozen(group_to_world, float),
        pose_to_world=_frozen(pose_to_world, float), joint_centres=_frozen(joint_centres, float))


def check_positions(positions, structure: LayoutStructure, name="positions") -> np.ndarray:
    """Coerce ``positions`` to a finite ``(M, 3)`` float array or raise."""
    positions = np.asarray(positions, dtype=float)
    if positions.shape != (structure.n_markers, 3):
        raise LayoutStructureError(
            f"{name}: expected shape ({structure.n_markers}, 3), got {positions.shape}")
    if not np.all(np.isfinite(positions)):
        raise LayoutStructureError(f"{name}: expected finite coordinates, got NaN or inf")
    return positions


def world_positions(positions, structure: LayoutStructure) -> np.ndarray:
    """Rest-pose world positions ``(M, 3)`` mm of group-frame ``positions (M, 3)`` mm."""
    x = structure.group_to_world[structure.marker_group]
    return np.einsum("mij,mj->mi", x[:, :3, :3], positions) + x[:, :3, 3]


@dataclass(frozen=True)
class MarginWitness:
    """One of the closest cases behind a margin.

    ``kind`` is the margin's name, ``value_mm`` its value, ``groups`` and
    ``markers`` the names involved (for congruence: the two triangles' markers).
    """

    kind: str
    value_mm: float
    groups: tuple
    markers: tuple

    def as_dict(self) -> dict:
        return {"kind": self.kind, "value_mm": float(self.value_mm),
                "groups": list(self.groups), "markers": list(self.markers)}


@dataclass(frozen=True)
class Margins:
    """Exact asymmetry margins of a layout, all mm (NaN: nothing to measure)."""

    n_markers: int
    congruence_margin_mm: float
    polyhedron_margin_mm: float
    polyhedron_full_margin_mm: float
    left_right_margin_mm: float
    mirror_margin_mm: float
    isosceles_margin_mm: float
    min_altitude_mm: float
    min_spacing_mm: float
    min_rms_spread_mm: float
    tolerance_margin: float
    worst: tuple

    def as_dict(self) -> dict:
        """JSON-ready dict (the keys of ``layoutopt check --json``)."""
        out = {k: (float(v) if isinstance(v, float) else v) for k, v in self.__dict__.items()}
        out["worst"] = [w.as_dict() for w in self.worst]
        return out


def sorted_sides(positions, structure: LayoutStructure):
    """Sorted side lengths ``(T, 3)`` mm and the ``pair_index`` rows in that order."""
    i, j = structure.pair_index.T
    dist = np.linalg.norm(positions[i] - positions[j], axis=1)
    sides = dist[structure.triangle_sides]
    order = np.argsort(sides, axis=1, kind="stable")
    return np.take_along_axis(sides, order, 1), np.take_along_axis(structure.triangle_sides, order, 1)


@numba.njit(cache=True)
def _bottleneck_search(da, db, sa, sb, scaled, bound, drop_one):
    """Iterative depth-first search of :func:`bottleneck_match`: (value, mapping), mapping[0] == -2 when none.

    At each depth the point of A with the fewest places left below the best is placed (the lowest
    index among equals), its places tried in increasing cost (stable); a branch ends when a point
    has no place left.
    """
    n_a, n_b = da.shape[0], db.shape[0]
    n_p = n_b + 1 if drop_one else n_b            # the extra place: left out, constrained by nothing
    cost = np.empty((n_a + 1, n_a, n_p))
    cost[0] = -np.inf
    cur = np.empty(n_a + 1)
    cur[0] = -np.inf
    free = np.ones(n_p, np.bool_)
    todo = np.ones(n_a, np.bool_)
    point = np.zeros(n_a + 1, np.int64)
    places = np.zeros((n_a + 1, n_p), np.int64)
    n_places = np.zeros(n_a + 1, np.int64)
    ptr = np.zeros(n_a + 1, np.int64)
    chosen = np.full(n_a, -1, np.int64)
    best_map = np.full(n_a, -2, np.int64)
    best = bound
    d = 0
    select = True
    while True:
        back = False
        if select:
            select = False
            if d == n_a:
                if cur[d] < best:
                    best = cur[d]
                    best_map[:] = chosen
                back = True
            else:
                pick, fewest = -1, n_p + 1
                for i in range(n_a):
                    if todo[i]:
                        c = 0
                        for u in range(n_p):
                            if free[u] and cost[d, i, u] < best:
                                c += 1
                        if c < fewest:
                            pick, fewest = i, c
                if fewest == 0:
                    back = True
                else:
                    point[d] = pick
                    k = 0
                    for u in range(n_p):
                        if free[u] and cost[d, pick, u] < best:
                            j = k                     # insertion sort, stable
                            while j > 0 and cost[d, pick, places[d, j - 1]] > cost[d, pick, u]:
                                places[d, j] = places[d, j - 1]
                                j -= 1
                            places[d, j] = u
                            k += 1
                    n_places[d] = k
                    ptr[d] = 0
        if not back:
            i = point[d]
            if ptr[d] >= n_places[d] or cost[d, i, places[d, ptr[d]]] >= best:
                back = True                           # this depth is done: undo the one above
            else:
                u = places[d, ptr[d]]
                ptr[d] += 1
                chosen[i] = u if u < n_b else -1
                free[u] = False
                todo[i] = False
                cur[d + 1] = max(cur[d], cost[d, i, u])
                for j in range(n_a):
                    for v in range(n_p):
                        c = cost[d, j, v]
                        if u < n_b and v < n_b:
                            x = abs(db[u, v] - da[i, j])
                            if scaled:
                                x /= max(max(sa[i, j], sb[u, v]), 1e-9)
                            if x > c:
                                c = x
                        cost[d + 1, j, v] = c
                d += 1
                select = True
                continue
        d -= 1
        if d < 0:
            break
        free[places[d, ptr[d] - 1]] = True
        todo[point[d]] = True
        chosen[point[d]] = -1
    return best, best_map


def bottleneck_match(dist_a, dist_b, *, scale_a=None, scale_b=None, bound=math.inf, drop_one=False):
    """The injective map of set A into set B with the smallest largest distance difference.

    Depth-first, each step placing the point of A with the fewest places left
    in B below the best map found so far (or ``bound``), its places tried best
    first, a branch ended as soon as some point has no place left: exact (the
    value is that of enumerating every injection; among equally good maps, the
    one returned may differ), at a small part of its cost for groups of many
    markers.

    Parameters
    ----------
    dist_a : (A, A) float, mm
    dist_b : (B, B) float, mm
        Distance matrices, ``A <= B``.
    scale_a, scale_b : (A, A), (B, B) float, optional
        Each difference is divided by ``max(scale_a[i, j], scale_b[u, v])`` (spreads).
    bound : float
        Only maps strictly better than this are looked for.
    drop_one : bool
        One point of A may be left out (mapped to -1): the best over every such
        choice, in one search.

    Returns
    -------
    value : float
        ``inf`` when no map beats ``bound`` (or A has fewer than 2 points).
    mapping : tuple of int
        ``mapping[i]``: B's point for A's point i, -1 for the point left out
        (empty when none is found).
    """
    da, db = np.asarray(dist_a, float), np.asarray(dist_b, float)
    n_a, n_b = len(da), len(db)
    if n_a > n_b:
        raise ValueError(f"dist_a: expected at most as many points as dist_b ({n_b}), got {n_a}")
    scaled = scale_a is not None
    sa = np.asarray(scale_a, float) if scaled else None
    sb = np.asarray(scale_b, float) if scaled else None
    best = [float(bound), ()]
    if n_a < 2:
        return math.inf, ()
    if not scaled:
        sa, sb = np.ones((1, 1)), np.ones((1, 1))
    value, mapping = _bottleneck_search(np.ascontiguousarray(da), np.ascontiguousarray(db),
                                        np.ascontiguousarray(sa), np.ascontiguousarray(sb),
                                        bool(scaled), float(bound), bool(drop_one))
    best = [float(value), tuple(int(v) for v in mapping) if mapping[0] > -2 else ()]
    if not best[1]:
        return math.inf, ()
    return best[0], best[1]


def polyhedron_distance(dist_a, dist_b, *, drop_one=False, scale_a=None, scale_b=None, bound=math.inf):
    """Distance between two point sets under the best vertex correspondence.

    The smaller set is mapped injectively into the larger; the distance is the
    smallest, over such maps, of the largest ``|d_a(i, j) - d_b(s(i), s(j))|``
    (each over ``max(scale_a, scale_b)`` of its pair when scales are given).
    With ``drop_one`` the smaller set (if it has 4 or more points) loses each
    one of its points in turn and the smallest result is taken. Exact, by
    :func:`bottleneck_match` (a pruned search, so groups of 10 or more markers
    take milliseconds where enumerating the injections would take hours).

    Parameters
    ----------
    dist_a : (A, A) float, mm
    dist_b : (B, B) float, mm
        Distance matrices of the two sets.
    drop_one : bool
    scale_a, scale_b : (A, A), (B, B) float, optional
    bound : float
        Only distances below it are looked for: ``(inf, (), ())`` when there is none.

    Returns
    -------
    distance_mm : float
    rows_a, rows_b : tuple of int
        The corresponding points of the best map (indices into each set).

    Examples
    --------
    >>> d = np.array([[0., 3, 4], [3, 0, 5], [4, 5, 0]])
    >>> polyhedron_distance(d, d[::-1, ::-1])[0]
    0.0
    """
    dist_a, dist_b = np.asarray(dist_a, float), np.asarray(dist_b, float)
    swapped = len(dist_a) > len(dist_b)
    if swapped:
        dist_a, dist_b = dist_b, dist_a
        scale_a, scale_b = scale_b, scale_a
    n_a = len(dist_a)
    drop = bool(drop_one and n_a >= 4)
    value, mapping = bottleneck_match(dist_a, dist_b, scale_a=scale_a, scale_b=scale_b, drop_one=drop,
                                      bound=bound)
    mapping = list(mapping)
    if drop and mapping and -1 not in mapping:   # a whole map as good as any with one point left out
        mapping[-1] = -1
    rows_a = tuple(i for i, u in enumerate(mapping) if u >= 0)
    best = (float(value), rows_a, tuple(int(mapping[i]) for i in rows_a))
    if swapped:
        return best[0], best[2], best[1]
    return best


def layout_margins(positions, structure: LayoutStructure, *, tolerance_aware=True,
                   n_worst=3) -> Margins:
    """Exact asymmetry margins of a layout.

    Parameters
    ----------
    positions : (M, 3) float, mm
        Marker centres in their group frames.
    structure : LayoutStructure
    tolerance_aware : bool
        Whether ``tolerance_margin`` divides each congruence, isosceles and
        mirror value by the distance spread of its groups (relative to the
        smallest spread, :func:`tolerance_weights`).
    n_worst : int
        How many closest cases to keep per margin in ``worst``.

    Returns
    -------
    Margins

    Examples
    --------
    >>> s = build_layout_structure(["a"], [0, 0, 0])
    >>> m = layout_margins([[0, 0, 0], [30, 0, 0], [0, 40, 0]], s)
    >>> m.isosceles_margin_mm, m.min_altitude_mm, m.min_spacing_mm
    (10.0, 24.0, 30.0)
    """
    p = check_positions(positions, structure)
    names, groups = structure.marker_names, structure.group_names
    mg = structure.marker_group
    worst = []

    def keep(kind, values, describe):
        for r in np.argsort(values, kind="stable")[:n_worst]:
            g, m = describe(int(r))
            worst.append(MarginWitness(kind, float(values[r]), tuple(groups[k] for k in g),
                                       tuple(names[k] for k in m)))
        return float(values.min()) if values.size else math.nan

    weight = tolerance_weights(structure)
    ratios = []
    sides, _ = sorted_sides(p, structure)
    tri, tg = structure.triangles, structure.triangle_group
    ta, tb = structure.triangle_pairs.T
    congruence = np.abs(sides[ta] - sides[tb]).max(axis=1)
    congruence_mm = keep("congruence", congruence,
                         lambda r: ((tg[ta[r]], tg[tb[r]]), (*tri[ta[r]], *tri[tb[r]])))
    ratios.append(congruence / weight[tg[ta], tg[tb]])
    iso = np.minimum(sides[:, 1] - sides[:, 0], sides[:, 2] - sides[:, 1])
    isosceles_mm = keep("isosceles", iso, lambda r: ((tg[r],), tuple(tri[r])))
    ratios.append(iso / weight[tg, tg])
    cross = np.cross(p[tri[:, 1]] - p[tri[:, 0]], p[tri[:, 2]] - p[tri[:, 0]])
    twice_area = np.linalg.norm(cross, axis=1)
    altitude = twice_area / np.maximum(sides[:, 2], 1e-12)
    altitude_mm = keep("altitude", altitude, lambda r: ((tg[r],), tuple(tri[r])))

    mc = structure.mirror_combos
    if mc.size:
        normal = np.cross(p[mc[:, 1]] - p[mc[:, 0]], p[mc[:, 2]] - p[mc[:, 0]])
        normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
        mirror = np.abs(np.einsum("qi,qi->q", p[mc[:, 3]] - p[mc[:, 0]], normal))
        mirror_mm = keep("mirror", mirror, lambda r: ((mg[mc[r, 0]],), tuple(mc[r])))
        ratios.append(mirror / weight[mg[mc[:, 0]], mg[mc[:, 0]]])
    else:
        mirror_mm = math.nan

    pi, pj = structure.pair_index.T
    spacing = [np.linalg.norm(p[pi] - p[pj], axis=1)]
    spacing_pairs = [structure.pair_index]
    if structure.cross_spacing_pairs.size:
        w = world_positions(p, structure)
        ci, cj = structure.cross_spacing_pairs.T
        spacing.append(np.linalg.norm(w[ci] - w[cj], axis=1))
        spacing_pairs.append(structure.cross_spacing_pairs)
    spacing, spacing_pairs = np.concatenate(spacing), np.concatenate(spacing_pairs)
    spacing_mm = keep("spacing", spacing,
                      lambda r: ((mg[spacing_pairs[r, 0]], mg[spacing_pairs[r, 1]]), tuple(spacing_pairs[r])))

    rms = np.array([np.sqrt(np.mean(np.sum((p[m] - p[m].mean(0)) ** 2, axis=1)))
                    for m in (structure.group_members(g) for g in range(structure.n_groups))])
    rms_mm = keep("rms_spread", rms, lambda r: ((r,), tuple(structure.group_members(r))))

    dist = np.linalg.norm(p[:, None] - p[None], axis=2)
    members = [structure.group_members(g) for g in range(structure.n_groups)]
    poly = {True: [], False: []}
    for drop in (True, False):
        for a, b in structure.group_pairs:
            ma, mb = members[a], members[b]
            # only the n_worst smallest are reported: a pair cannot enter them unless below the
            # n_worst-th so far (the search stops at once above it; inf stands for "larger")
            found, k = sorted(v[0] for v in poly[drop]), max(int(n_worst), 1) if drop else 1
            bound = found[k - 1] if len(found) >= k else math.inf
            d, ra, rb = polyhedron_distance(dist[np.ix_(ma, ma)], dist[np.ix_(mb, mb)], drop_one=drop,
                                            bound=bound)
            poly[drop].append((d, (a, b), tuple(ma[list(ra)]) + tuple(mb[list(rb)])))
    poly_values = np.array([v[0] for v in poly[True]] or [math.nan])
    polyhedron_mm = keep("polyhedron", poly_values, lambda r: poly[True][r][1:]) \
        if poly[True] else math.nan
    polyhedron_full_mm = min((v[0] for v in poly[False]), default=math.nan)
    lr = []
    for a, b in structure.left_right_pairs:
        ma, mb = members[a], members[b]
        lr.append((polyhedron_distance(dist[np.ix_(ma, ma)], dist[np.ix_(mb, mb)])[0], (a, b)))
    lr_values = np.array([v[0] for v in lr])
    left_right_mm = keep("left_right", lr_values, lambda r: (lr[r][1], ())) if lr else math.nan

    if not tolerance_aware:
        ratios = [congruence, iso] + ([mirror] if mc.size else [])
    return Margins(
        n_markers=structure.n_markers, congruence_margin_mm=congruence_mm,
        polyhedron_margin_mm=polyhedron_mm, polyhedron_full_margin_mm=polyhedron_full_mm,
        left_right_margin_mm=left_right_mm, mirror_margin_mm=mirror_mm,
        isosceles_margin_mm=isosceles_mm, min_altitude_mm=altitude_mm,
        min_spacing_mm=spacing_mm, min_rms_spread_mm=rms_mm,
        tolerance_margin=float(min(r.min() for r in ratios if r.size)), worst=tuple(worst))


def tolerance_weights(structure: LayoutStructure) -> np.ndarray:
    """Pairwise tolerance weights ``(G, G)``: the spread of a difference of two distances.

    ``w[g, h] = sqrt((s_g**2 + s_h**2) / 2) / min(s)``: at least 1, so a margin
    divided by ``w`` never exceeds the margin in mm, and a thigh (large ``s``)
    needs a larger margin than a head for the same ratio. All ones for equal
    spreads.
    """
    s = structure.spread_mm
    return np.sqrt((s[:, None] ** 2 + s[None] ** 2) / 2) / s.min()
