"""Segment groups of a body surface: vertex groups, joint bands, areas, subdivision.

The groups (``head``, ``thorax``, ``pelvis``, ``upperarm_l`` ... ``shank_r``)
are defined as data (:mod:`body_models.groups`, ``body_models/data/groups.yaml``):
which rig bones each group holds, which skeleton segment carries it, which rig
bones drive each skeleton segment, and the bones used for meshes that come
with joint centres only. Functions here are plain functions over arrays;
:func:`subdivide_body` works on a :class:`body_models.mesh.Body`.
"""
from __future__ import annotations

import dataclasses
import logging

import numpy as np
import scipy.sparse
import trimesh
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from body_models.errors import BodyModelError
from body_models.groups import GroupDefinitionError, GroupDefinitions, load_group_definitions, parse_group_definitions

__all__ = [
    "GroupDefinitionError", "GroupDefinitions", "load_group_definitions", "parse_group_definitions",
    "segment_skin_weights", "top_weights", "vertex_groups_from_weights", "clean_label_islands",
    "point_segment_distances", "complete_joints", "vertex_groups_from_bones", "skin_weights_from_bones",
    "joint_band_mask", "vertex_areas", "segment_areas", "segment_frames", "subdivide_body",
]  # fmt: skip

logger = logging.getLogger(__name__)

N_INFLUENCES = 4


def segment_skin_weights(bone_names, skin_bone_index, skin_bone_weight, segment_names, definitions: GroupDefinitions):
    """Sum rig-bone skin weights into skeleton-segment skin weights.

    Parameters
    ----------
    bone_names : (B,) str
        Rig bone names.
    skin_bone_index : (V, N) int
        Rig bones influencing each vertex.
    skin_bone_weight : (V, N) float
        Their weights (rows sum to 1).
    segment_names : sequence of str, (S,)
        Skeleton segments.
    definitions : GroupDefinitions
        Gives the rig bones of each segment.

    Returns
    -------
    skin_index : (V, 4) int64
        Segment indices, largest weight first (unused slots repeat the first).
    skin_weight : (V, 4) float64
        Their weights, rows summing to 1.

    Raises
    ------
    GroupDefinitionError
        A rig bone belongs to no segment of the definitions.
    """
    bone_segment = _bone_to_segment(bone_names, segment_names, definitions)
    index = np.asarray(skin_bone_index, dtype=np.int64)
    weight = np.asarray(skin_bone_weight, dtype=np.float64)
    dense = np.zeros((len(index), len(segment_names)))
    rows = np.repeat(np.arange(len(index)), index.shape[1])
    np.add.at(dense, (rows, bone_segment[index].ravel()), weight.ravel())
    return top_weights(dense)


def _bone_to_segment(bone_names, segment_names, definitions):
    segment_index = {name: i for i, name in enumerate(segment_names)}
    owner = {bone: seg for seg, bones in definitions.skin_segments.items() for bone in bones}
    out = np.empty(len(bone_names), dtype=np.int64)
    for i, bone in enumerate(bone_names):
        seg = owner.get(str(bone))
        if seg is None or seg not in segment_index:
            raise GroupDefinitionError(
                f"{definitions.source}: skin_segments: expected rig bone {str(bone)!r} under one of the skeleton segments {list(segment_names)}, got "
                + ("no segment" if seg is None else f"segment {seg!r}, which the skeleton lacks")
            )
        out[i] = segment_index[seg]
    return out


def top_weights(dense: np.ndarray, n: int = N_INFLUENCES):
    """Keep the ``n`` largest weights of each row and renormalise.

    Parameters
    ----------
    dense : (V, S) float
        Non-negative weights, at least one positive per row.
    n : int
        Influences kept.

    Returns
    -------
    index : (V, n) int64
        Columns of the kept weights, largest first; slots with no weight repeat the first.
    weight : (V, n) float64
        Kept weights, rows summing to 1.

    Examples
    --------
    >>> index, weight = top_weights(np.array([[0.1, 0.6, 0.3]]), n=2)
    >>> index.tolist(), weight.round(3).tolist()
    ([[1, 2]], [[0.667, 0.333]])
    """
    dense = np.asarray(dense, dtype=np.float64)
    if dense.shape[1] < n:
        dense = np.pad(dense, ((0, 0), (0, n - dense.shape[1])))
    index = np.argsort(-dense, axis=1, kind="stable")[:, :n]
    weight = np.take_along_axis(dense, index, axis=1)
    total = weight.sum(axis=1, keepdims=True)
    weight = np.divide(weight, total, out=np.zeros_like(weight), where=total > 0)
    empty = weight == 0
    index[empty] = np.broadcast_to(index[:, :1], index.shape)[empty]
    return index.astype(np.int64), weight


def vertex_groups_from_weights(bone_names, skin_bone_index, skin_bone_weight, definitions: GroupDefinitions, *, faces=None):
    """Group of each vertex from rig skin weights: the group with the largest summed weight.

    A vertex whose largest weight is on a bone of no group (hands, feet) gets -1.
    With ``faces``, connected pieces of a label smaller than
    ``definitions.min_island_vertices`` take the label around them.

    Parameters
    ----------
    bone_names : (B,) str
    skin_bone_index : (V, N) int
    skin_bone_weight : (V, N) float
    definitions : GroupDefinitions
    faces : (F, 3) int, optional
        Triangles, for cleaning islands.

    Returns
    -------
    vertex_group : (V,) int64
        Index into ``definitions.group_names``, -1 for no group.
    """
    names = [str(b) for b in bone_names]
    n_groups = len(definitions.group_names)
    # Candidate columns: one per group, then one per rig bone of no group.
    column = np.full(len(names), -1, dtype=np.int64)
    for g, bones in enumerate(definitions.group_bones):
        for bone in bones:
            if bone in names:
                column[names.index(bone)] = g
    free = np.flatnonzero(column < 0)
    column[free] = n_groups + np.arange(len(free))
    index = np.asarray(skin_bone_index, dtype=np.int64)
    weight = np.asarray(skin_bone_weight, dtype=np.float64)
    dense = np.zeros((len(index), n_groups + len(free)))
    rows = np.repeat(np.arange(len(index)), index.shape[1])
    np.add.at(dense, (rows, column[index].ravel()), weight.ravel())
    best = np.argmax(dense, axis=1)
    vertex_group = np.where(best < n_groups, best, -1).astype(np.int64)
    if faces is not None and definitions.min_island_vertices > 0:
        vertex_group = clean_label_islands(vertex_group, faces, definitions.min_island_vertices)
    return vertex_group


def clean_label_islands(labels, faces, min_vertices: int, *, max_rounds: int = 5):
    """Give connected pieces of a label smaller than ``min_vertices`` the label around them.

    Parameters
    ----------
    labels : (V,) int
        A label per vertex (-1 allowed, treated as a label).
    faces : (F, 3) int
        Triangles.
    min_vertices : int
        Pieces with fewer vertices are relabelled with the most frequent
        label of the vertices adjacent to them.

    Returns
    -------
    (V,) int64
        Cleaned labels.

    Examples
    --------
    >>> faces = np.array([[0, 1, 2], [1, 2, 3], [2, 3, 4]])
    >>> clean_label_islands(np.array([5, 5, 7, 5, 5]), faces, 2).tolist()
    [5, 5, 5, 5, 5]
    """
    labels = np.asarray(labels, dtype=np.int64).copy()
    faces = np.asarray(faces, dtype=np.int64)
    n = len(labels)
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    edges = np.concatenate([edges, edges[:, ::-1]])
    for _ in range(max_rounds):
        same = labels[edges[:, 0]] == labels[edges[:, 1]]
        graph = scipy.sparse.coo_matrix((np.ones(same.sum()), (edges[same, 0], edges[same, 1])), shape=(n, n))
        _, component = connected_components(graph, directed=False)
        size = np.bincount(component)
        small = size[component] < min_vertices
        if not small.any():
            break
        changed = False
        for comp in np.unique(component[small]):
            members = component == comp
            border = edges[members[edges[:, 0]] & ~members[edges[:, 1]], 1]
            if len(border) == 0:
                continue
            values, counts = np.unique(labels[border], return_counts=True)
            labels[members] = values[np.argmax(counts)]
            changed = True
        if not changed:
            break
    return labels


def point_segment_distances(points, starts, ends):
    """Distance from each point to each line segment.

    Parameters
    ----------
    points : (P, 3) float
    starts, ends : (B, 3) float
        Segment end points.

    Returns
    -------
    (P, B) float64
        Euclidean distances to the closest point of each segment.

    Examples
    --------
    >>> point_segment_distances([[0, 1, 0], [2, 0, 0]], [[0, 0, 0]], [[1, 0, 0]]).round(3).tolist()
    [[1.0], [1.0]]
    """
    p = np.asarray(points, dtype=np.float64)[:, None, :]
    a = np.asarray(starts, dtype=np.float64)[None]
    d = np.asarray(ends, dtype=np.float64)[None] - a
    length2 = np.maximum((d * d).sum(-1), 1e-12)
    t = np.clip(((p - a) * d).sum(-1) / length2, 0.0, 1.0)
    return np.linalg.norm(p - (a + t[..., None] * d), axis=-1)


def complete_joints(joint_centres: dict, definitions: GroupDefinitions) -> dict:
    """Add the derived joints (e.g. the hands' ends) a joint dict lacks.

    Parameters
    ----------
    joint_centres : dict of str to (3,) float, mm
    definitions : GroupDefinitions

    Returns
    -------
    dict of str to (3,) float64
        A new dict with every derived joint present when its two source joints are.
    """
    out = {k: np.asarray(v, dtype=np.float64) for k, v in joint_centres.items()}
    for name, (at, away, fraction) in definitions.derived_joints.items():
        if name not in out and at in out and away in out:
            out[name] = out[at] + fraction * (out[at] - out[away])
    return out


def _joint_bone_arrays(joint_centres, definitions):
    joints = complete_joints(joint_centres, definitions)
    missing = sorted({j for a, b, _ in definitions.joint_bones.values() for j in (a, b) if j not in joints})
    if missing:
        raise GroupDefinitionError(f"joint centres: expected the joints {missing} used by the joint bones of {definitions.source}, got only {sorted(joints)}")
    names = list(definitions.joint_bones)
    starts = np.array([joints[definitions.joint_bones[b][0]] for b in names])
    ends = np.array([joints[definitions.joint_bones[b][1]] for b in names])
    return names, starts, ends


def vertex_groups_from_bones(vertices, joint_centres: dict, definitions: GroupDefinitions, *, faces=None):
    """Group of each vertex from its nearest joint bone (distance to the bone's line segment).

    Parameters
    ----------
    vertices : (V, 3) float, mm
    joint_centres : dict of str to (3,) float, mm
        Must hold :attr:`GroupDefinitions.required_joints`.
    definitions : GroupDefinitions
    faces : (F, 3) int, optional
        Triangles, for cleaning islands.

    Returns
    -------
    vertex_group : (V,) int64
        Index into ``definitions.group_names``, -1 for no group (hands, feet).
    """
    names, starts, ends = _joint_bone_arrays(joint_centres, definitions)
    nearest = np.argmin(point_segment_distances(vertices, starts, ends), axis=1)
    bone_group = np.full(len(names), -1, dtype=np.int64)
    for b, name in enumerate(names):
        if name in definitions.ungrouped_bones:
            continue
        segment = definitions.joint_bones[name][2]
        if segment in definitions.group_segment:
            bone_group[b] = definitions.group_segment.index(segment)
    vertex_group = bone_group[nearest]
    if faces is not None and definitions.min_island_vertices > 0:
        vertex_group = clean_label_islands(vertex_group, faces, definitions.min_island_vertices)
    return vertex_group


def skin_weights_from_bones(vertices, joint_centres: dict, segment_names, definitions: GroupDefinitions, *, blend_mm: float | None = None):
    """Skin weights over skeleton segments from distances to the joint bones.

    A vertex takes its nearest bone's segment; where the second-nearest bone of
    another segment is less than ``blend_mm`` farther away, the two blend
    linearly (0.5/0.5 on the equidistant surface), so posed skin stays continuous.

    Parameters
    ----------
    vertices : (V, 3) float, mm
    joint_centres : dict of str to (3,) float, mm
    segment_names : sequence of str, (S,)
    definitions : GroupDefinitions
    blend_mm : float, optional
        Blend width; default ``definitions.joint_band_mm``.

    Returns
    -------
    skin_index : (V, 4) int64
    skin_weight : (V, 4) float64
    """
    blend = definitions.joint_band_mm if blend_mm is None else float(blend_mm)
    names, starts, ends = _joint_bone_arrays(joint_centres, definitions)
    segment_index = {s: i for i, s in enumerate(segment_names)}
    missing = sorted({seg for _, _, seg in definitions.joint_bones.values() if seg not in segment_index})
    if missing:
        raise GroupDefinitionError(f"{definitions.source}: joint_bones: expected segments of the skeleton {list(segment_names)}, got {missing}")
    bone_segment = np.array([segment_index[definitions.joint_bones[b][2]] for b in names])
    distance = point_segment_distances(vertices, starts, ends)
    per_segment = np.full((len(distance), len(segment_names)), np.inf)
    for b, seg in enumerate(bone_segment):
        per_segment[:, seg] = np.minimum(per_segment[:, seg], distance[:, b])
    order = np.argsort(per_segment, axis=1)
    d1 = np.take_along_axis(per_segment, order[:, :1], axis=1)[:, 0]
    d2 = np.take_along_axis(per_segment, order[:, 1:2], axis=1)[:, 0]
    w2 = 0.5 * np.clip(1.0 - (d2 - d1) / blend, 0.0, 1.0) if blend > 0 else np.zeros_like(d1)
    dense = np.zeros_like(per_segment)
    rows = np.arange(len(dense))
    dense[rows, order[:, 0]] = 1.0 - w2
    dense[rows, order[:, 1]] += w2
    return top_weights(dense)


def joint_band_mask(vertices, vertex_group, vertex_segment, group_segment, segment_parents, width_mm: float, *, joint_centres=None):
    """The joint bands: vertices whose skin moves with two segments.

    Two rules, either suffices:

    - boundary: each vertex belongs to a region (its group, or for a vertex of
      no group the ungrouped part of its segment, e.g. the hand of the
      forearm); a vertex lies in a band when a vertex of another region is
      within ``width_mm`` (straight line) and the two regions' segments are the
      same or parent and child;
    - joint: a vertex lies in a band when it is within ``depth + width_mm`` of
      a joint centre, where ``depth`` is the distance from that centre to the
      nearest vertex (the skin's depth over the joint). This catches skin over
      a joint that the weights give to one side only (the knee cap).

    Parameters
    ----------
    vertices : (V, 3) float, mm
    vertex_group : (V,) int
        Group index, -1 for none.
    vertex_segment : (V,) int
        Dominant skeleton segment of each vertex.
    group_segment : (G,) int
        Segment of each group.
    segment_parents : (S,) int
        Parent segment, -1 for the root.
    width_mm : float, mm
    joint_centres : (J, 3) float, mm, optional
        Joint centres with a band around them.

    Returns
    -------
    (V,) bool

    Examples
    --------
    >>> x = np.arange(10.0)
    >>> vertices = np.c_[x, np.zeros(10), np.zeros(10)]
    >>> group = np.r_[np.zeros(5, int), np.ones(5, int)]
    >>> joint_band_mask(vertices, group, group, [0, 1], [-1, 0], 2.0).astype(int).tolist()
    [0, 0, 0, 1, 1, 1, 1, 0, 0, 0]
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    vertex_group = np.asarray(vertex_group, dtype=np.int64)
    vertex_segment = np.asarray(vertex_segment, dtype=np.int64)
    group_segment = np.asarray(group_segment, dtype=np.int64)
    parents = np.asarray(segment_parents, dtype=np.int64)
    n_groups = len(group_segment)
    region = np.where(vertex_group >= 0, vertex_group, n_groups + vertex_segment)
    region_segment = np.concatenate([group_segment, np.arange(len(parents))])
    mask = np.zeros(len(vertices), dtype=bool)
    if width_mm <= 0:
        return mask
    seg_of_vertex = region_segment[region]
    for r in np.unique(region):
        s = region_segment[r]
        near = (seg_of_vertex == s) | (parents[seg_of_vertex] == s) | (parents[s] == seg_of_vertex)
        others = near & (region != r)
        if not others.any():
            continue
        members = np.flatnonzero(region == r)
        bound = width_mm * (1.0 + 1e-12) + 1e-12  # the tree's bound is exclusive; the band includes width_mm
        distance, _ = cKDTree(vertices[others]).query(vertices[members], distance_upper_bound=bound)
        mask[members] = distance <= width_mm
    if joint_centres is not None and len(joint_centres):
        tree = cKDTree(vertices)
        centres = np.asarray(joint_centres, dtype=np.float64).reshape(-1, 3)
        depth, _ = tree.query(centres)
        for centre, radius in zip(centres, depth + width_mm):
            mask[tree.query_ball_point(centre, radius)] = True
    return mask


def vertex_areas(vertices, faces):
    """Surface area attributed to each vertex (a third of each adjacent triangle).

    Parameters
    ----------
    vertices : (V, 3) float, mm
    faces : (F, 3) int

    Returns
    -------
    (V,) float64, mm^2
        Sums to the total surface area.

    Examples
    --------
    >>> vertex_areas([[0, 0, 0], [2, 0, 0], [0, 3, 0]], [[0, 1, 2]]).tolist()
    [1.0, 1.0, 1.0]
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    area = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    out = np.zeros(len(v))
    np.add.at(out, f.ravel(), np.repeat(area / 3.0, 3))
    return out


def segment_areas(vertices, faces, vertex_group, n_groups: int):
    """Surface area of each group.

    Parameters
    ----------
    vertices : (V, 3) float, mm
    faces : (F, 3) int
    vertex_group : (V,) int
        Group index, -1 for none.
    n_groups : int
        G.

    Returns
    -------
    (G,) float64, mm^2

    Examples
    --------
    >>> segment_areas([[0, 0, 0], [2, 0, 0], [0, 3, 0]], [[0, 1, 2]], [0, 0, -1], 2).tolist()
    [2.0, 0.0]
    """
    group = np.asarray(vertex_group, dtype=np.int64)
    area = vertex_areas(vertices, faces)
    keep = group >= 0
    return np.bincount(group[keep], weights=area[keep], minlength=n_groups)[:n_groups]


def segment_frames(body) -> np.ndarray:
    """Rest frames of the body's groups: the rest transforms of their skeleton segments.

    Parameters
    ----------
    body : Body

    Returns
    -------
    (G, 4, 4) float64
        World-from-group at rest (origin at the proximal joint centre, z along
        the bone, y anterior; built by :func:`body_models.skeleton.build_skeleton`).
    """
    return np.asarray(body.skeleton.rest_transforms)[np.asarray(body.group_segment)]


def subdivide_body(body, max_edge_mm: float):
    """Split the body's triangles until no edge is longer than ``max_edge_mm``.

    New vertices take skin weights interpolated from the original triangle they
    lie on (barycentric), and the group and joint-band flag most represented
    among that triangle's corners, weighted the same way.

    Parameters
    ----------
    body : Body
    max_edge_mm : float, mm
        Longest edge allowed (> 0).

    Returns
    -------
    Body
        A new body; the first V vertices are the original ones.

    Raises
    ------
    BodyModelError
        ``max_edge_mm`` is not positive.
    """
    if not max_edge_mm > 0:
        raise BodyModelError(f"subdivide_body: expected max_edge_mm > 0, got {max_edge_mm!r}")
    vertices, faces, face_index = trimesh.remesh.subdivide_to_size(body.vertices, body.faces, max_edge=max_edge_mm, max_iter=20, return_index=True)
    n_old = len(body.vertices)
    # Barycentric coordinates of every vertex of a new face in its original face.
    corner_owner = np.full(len(vertices), -1, dtype=np.int64)
    corner_owner[faces.ravel()] = np.repeat(face_index, 3)
    new = np.arange(n_old, len(vertices))
    owner = corner_owner[new]
    triangles = body.vertices[body.faces[owner]]
    bary = np.clip(trimesh.triangles.points_to_barycentric(triangles, vertices[new]), 0.0, 1.0)
    bary /= bary.sum(axis=1, keepdims=True)
    corners = body.faces[owner]  # (N, 3)
    n_segments = len(body.skeleton.segment_names)
    dense = np.zeros((len(new), n_segments))
    rows = np.repeat(np.arange(len(new)), N_INFLUENCES)
    for c in range(3):
        np.add.at(dense, (rows, body.skin_index[corners[:, c]].ravel()), (bary[:, c : c + 1] * body.skin_weight[corners[:, c]]).ravel())
    skin_index, skin_weight = top_weights(dense)
    n_groups = len(body.group_names)
    votes = np.zeros((len(new), n_groups + 1))
    for c in range(3):
        g = body.vertex_group[corners[:, c]]
        np.add.at(votes, (np.arange(len(new)), np.where(g >= 0, g, n_groups)), bary[:, c])
    best = np.argmax(votes, axis=1)
    group = np.where(best < n_groups, best, -1)
    vertex_group = np.concatenate([body.vertex_group, group])
    skin_index = np.concatenate([body.skin_index, skin_index])
    skin_weight = np.concatenate([body.skin_weight, skin_weight])
    band_votes = np.zeros(len(new))
    for c in range(3):
        band_votes += bary[:, c] * body.vertex_joint_band[corners[:, c]]
    band = np.concatenate([body.vertex_joint_band, band_votes >= 0.5])
    return dataclasses.replace(
        body,
        vertices=np.asarray(vertices, dtype=np.float64),
        faces=np.asarray(faces, dtype=np.int64),
        vertex_group=vertex_group,
        vertex_joint_band=band,
        skin_index=skin_index,
        skin_weight=skin_weight,
        source=f"{body.source} subdivided to {max_edge_mm:g} mm",
    )
