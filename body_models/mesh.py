"""Body meshes: the embedded default body, a user's mesh, scaling to a subject.

A :class:`Body` is a triangle mesh in millimetres (Z up, facing -Y, left at
+X, feet on Z = 0) split into the segment groups of ``body_models/data/groups.yaml``,
with a kinematic skeleton and skin weights over the skeleton's segments.

Joint-centre files (YAML) for :func:`load_body_mesh`::

    units: mm            # mm, cm, dm or m (default: the mesh's units)
    up: z                # z or y (default: the mesh's up axis)
    joints:
      pelvis: [0, 0, 890]        # pelvis centre (between the hip joints)
      lumbar: [0, 24, 935]       # base of the lumbar spine (L5/S1)
      neck: [0, 8, 1406]         # base of the neck (C7/T1)
      head_top: [0, 6, 1657]     # vertex of the head
      shoulder_l: [168, 0, 1341] # gleno-humeral centres, _l is the subject's left (+X)
      elbow_l: ...
      wrist_l: ...
      hip_l: ...                 # hip joint centres
      knee_l: ...
      ankle_l: ...
      toe_l: ...                 # base of the toes (metatarsal heads)
      # the same for _r; optional: hand_l/hand_r (finger tips at rest)

The required names are :data:`REQUIRED_JOINTS`. The file readers are in
:mod:`body_models.meshfiles`.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from body_models.errors import BodyModelError
from body_models.meshfiles import default_body_arrays
from body_models.meshqueries import triangle_mesh

from body_models import meshfiles as _files
from body_models import segments as _segments
from body_models import skeleton as _skeleton

logger = logging.getLogger(__name__)

N_DEFAULT_BODY_VERTICES = 13380
"""Vertices of the MakeHuman hm08 body (the rest of the base mesh is helper geometry)."""


@dataclass(frozen=True, eq=False)
class Body:
    """A body mesh split into segment groups, with a skeleton and skin weights.

    Attributes
    ----------
    vertices : (V, 3) float64, mm
        Rest-pose vertices (Z up, facing -Y, left at +X).
    faces : (F, 3) int64
        Triangles, counter-clockwise seen from outside.
    skeleton : body_models.skeleton.Skeleton
        Kinematic skeleton; ``skeleton.rest_transforms`` are the segment frames at rest.
    group_names : tuple of str, (G,)
        The surface groups (the 11 groups for the default definitions).
    vertex_group : (V,) int64
        Group of each vertex, -1 for none (hands, feet).
    vertex_joint_band : (V,) bool
        True for vertices in a band around a joint (skin moving with two segments).
    skin_index : (V, 4) int64
        Skeleton segments influencing each vertex, largest weight first.
    skin_weight : (V, 4) float64
        Their weights, rows summing to 1.
    height_mm : float, mm
        Standing height (vertical extent of the vertices).
    source : str
        Where the body came from.
    group_segment : (G,) int64, optional
        Skeleton segment carrying each group (its frame is the group's frame);
        default: the segment of the same name.

    The joint centres the skeleton was built from are ``skeleton.joint_centres``
    (see :attr:`joint_centres` for them as a dict).
    """

    vertices: np.ndarray
    faces: np.ndarray
    skeleton: object
    group_names: tuple
    vertex_group: np.ndarray
    vertex_joint_band: np.ndarray
    skin_index: np.ndarray
    skin_weight: np.ndarray
    height_mm: float
    source: str
    group_segment: np.ndarray | None = None

    def __post_init__(self):
        vertices = np.asarray(self.vertices, dtype=np.float64)
        faces = np.asarray(self.faces, dtype=np.int64)
        if vertices.ndim != 2 or vertices.shape[1] != 3:
            raise BodyModelError(f"Body: expected vertices of shape (V, 3), got {vertices.shape}")
        if faces.ndim != 2 or faces.shape[1] != 3:
            raise BodyModelError(f"Body: expected faces of shape (F, 3), got {faces.shape}")
        n = len(vertices)
        if faces.size and (faces.min() < 0 or faces.max() >= n):
            raise BodyModelError(f"Body: expected face indices in [0, {n}), got [{faces.min()}, {faces.max()}]")
        arrays = {
            "vertex_group": (np.asarray(self.vertex_group, dtype=np.int64), (n,)),
            "vertex_joint_band": (np.asarray(self.vertex_joint_band, dtype=bool), (n,)),
            "skin_index": (np.asarray(self.skin_index, dtype=np.int64), (n, 4)),
            "skin_weight": (np.asarray(self.skin_weight, dtype=np.float64), (n, 4)),
        }
        for name, (array, shape) in arrays.items():
            if array.shape != shape:
                raise BodyModelError(f"Body: expected {name} of shape {shape}, got {array.shape}")
        group_names = tuple(str(g) for g in self.group_names)
        segment_names = [str(s) for s in self.skeleton.segment_names]
        if self.group_segment is None:
            missing = [g for g in group_names if g not in segment_names]
            if missing:
                raise BodyModelError(f"Body: expected group_segment for groups {missing}, which name no skeleton segment of {segment_names}")
            group_segment = np.array([segment_names.index(g) for g in group_names], dtype=np.int64)
        else:
            group_segment = np.asarray(self.group_segment, dtype=np.int64)
            if group_segment.shape != (len(group_names),):
                raise BodyModelError(f"Body: expected group_segment of shape ({len(group_names)},), got {group_segment.shape}")
        for name, value in [("vertices", vertices), ("faces", faces), ("group_names", group_names), ("group_segment", group_segment)] + [(k, v[0]) for k, v in arrays.items()]:
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
            object.__setattr__(self, name, value)
        object.__setattr__(self, "height_mm", float(self.height_mm))

    @property
    def joint_centres(self) -> dict:
        """The skeleton's joint centres at rest: dict of str to (3,) float64, mm."""
        return {str(n): np.array(c) for n, c in zip(self.skeleton.joint_centre_names, self.skeleton.joint_centres)}

    @property
    def n_vertices(self) -> int:
        """V."""
        return len(self.vertices)

    @property
    def n_groups(self) -> int:
        """G."""
        return len(self.group_names)

    def group_mask(self, name: str) -> np.ndarray:
        """(V,) bool mask of the vertices of group ``name``.

        Raises
        ------
        BodyModelError
            No group has that name.
        """
        if name not in self.group_names:
            raise BodyModelError(f"Body.group_mask: expected one of {list(self.group_names)}, got {name!r}")
        return self.vertex_group == self.group_names.index(name)

    def to_trimesh(self):
        """The rest-pose mesh as a new :class:`trimesh.Trimesh` (vertices in mm, not processed).

        For queries, :func:`body_models.meshqueries.body_mesh` keeps one per body.
        """
        return triangle_mesh(self.vertices.copy(), self.faces.copy())


# --------------------------------------------------------------------------- default body


def load_default_body(height_mm: float | None = None, *, segment_scale=None, girth_scale=None, groups=None) -> Body:
    """The embedded default body (MakeHuman CC0 base mesh, 1,666 mm tall), optionally scaled.

    Parameters
    ----------
    height_mm : float, optional, mm
        Scale the body uniformly to this standing height.
    segment_scale : float or dict of str to float, optional
        Length factor per skeleton segment (e.g. ``{"thigh_l": 1.1}``), applied before ``height_mm``.
    girth_scale : float or dict of str to float, optional
        Girth factor per skeleton segment (radial, about the bone axis).
    groups : str or Path, optional
        A groups YAML file (default: the package's ``groups.yaml``).

    Returns
    -------
    Body

    Examples
    --------
    >>> body = load_default_body()
    >>> body.n_vertices, round(body.height_mm)
    (13380, 1666)
    >>> round(load_default_body(1800.0).height_mm)
    1800
    """
    data = default_body_arrays()
    definitions = _segments.load_group_definitions(groups)
    joints = _skeleton.joint_centres_from_rig(list(data["bone_names"]), data["bone_heads"].astype(np.float64), data["bone_tails"].astype(np.float64))
    body = body_from_rig_weights(
        data["vertices"],
        data["faces"],
        data["bone_names"],
        data["skin_bone_index"],
        data["skin_bone_weight"],
        joints,
        definitions,
        source="default body (MakeHuman CC0 base mesh, CMU-MB rig)",
    )
    if height_mm is not None or segment_scale is not None or girth_scale is not None:
        body = scale_body(body, height_mm=height_mm, segment_scale=segment_scale, girth_scale=girth_scale)
    return body


def body_from_rig_weights(vertices, faces, bone_names, skin_bone_index, skin_bone_weight, joint_centres, definitions, *, source: str) -> Body:
    """Assemble a :class:`Body` from a mesh with rig-bone skin weights.

    Parameters
    ----------
    vertices : (V, 3) float, mm
    faces : (F, 3) int
    bone_names : (B,) str
        Rig bones (e.g. the 31 CMU-MB bones).
    skin_bone_index, skin_bone_weight : (V, N)
        Rig-bone skin weights.
    joint_centres : dict of str to (3,) float, mm
        Joint centres for :func:`body_models.skeleton.build_skeleton`.
    definitions : body_models.segments.GroupDefinitions
    source : str

    Returns
    -------
    Body
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    skeleton = _skeleton.build_skeleton(joint_centres)
    segment_names = [str(s) for s in skeleton.segment_names]
    skin_index, skin_weight = _segments.segment_skin_weights(bone_names, skin_bone_index, skin_bone_weight, segment_names, definitions)
    vertex_group = _segments.vertex_groups_from_weights(bone_names, skin_bone_index, skin_bone_weight, definitions, faces=faces)
    return _assemble(vertices, faces, skeleton, vertex_group, skin_index, skin_weight, definitions, source)


def _assemble(vertices, faces, skeleton, vertex_group, skin_index, skin_weight, definitions, source) -> Body:
    segment_names = [str(s) for s in skeleton.segment_names]
    missing = [s for s in definitions.group_segment if s not in segment_names]
    if missing:
        raise BodyModelError(f"{definitions.source}: groups: expected segments of the skeleton {segment_names}, got {missing}")
    group_segment = np.array([segment_names.index(s) for s in definitions.group_segment], dtype=np.int64)
    centres = dict(zip(skeleton.joint_centre_names, skeleton.joint_centres))
    missing = [j for j in definitions.band_joints if j not in centres]
    if missing:
        raise BodyModelError(f"{definitions.source}: band_joints: expected joint centres of the skeleton {list(centres)}, got {missing}")
    band_centres = np.array([centres[j] for j in definitions.band_joints]).reshape(-1, 3)
    band = _segments.joint_band_mask(vertices, vertex_group, skin_index[:, 0], group_segment, skeleton.segment_parents, definitions.joint_band_mm, joint_centres=band_centres)
    return Body(
        vertices=vertices,
        faces=faces,
        skeleton=skeleton,
        group_names=definitions.group_names,
        vertex_group=vertex_group,
        vertex_joint_band=band,
        skin_index=skin_index,
        skin_weight=skin_weight,
        height_mm=float(np.ptp(vertices[:, 2])),
        source=source,
        group_segment=group_segment,
    )


# --------------------------------------------------------------------------- scaling


def _per_segment(value, segment_names, what):
    factors = np.ones(len(segment_names))
    if value is None:
        return factors
    if isinstance(value, (int, float, np.floating, np.integer)):
        factors[:] = float(value)
    elif isinstance(value, dict):
        unknown = [k for k in value if k not in segment_names]
        if unknown:
            raise BodyModelError(f"{what}: expected keys among the skeleton segments {list(segment_names)}, got unknown {unknown}")
        for key, factor in value.items():
            factors[list(segment_names).index(key)] = float(factor)
    else:
        raise BodyModelError(f"{what}: expected a number or a dict segment -> factor, got {type(value).__name__}")
    if not np.all(np.isfinite(factors) & (factors > 0)):
        raise BodyModelError(f"{what}: expected positive finite factors, got {factors.tolist()}")
    return factors


def scale_body(body: Body, *, height_mm: float | None = None, segment_scale=None, girth_scale=None) -> Body:
    """Scale a body to a subject: segment lengths and girths, then standing height.

    Each segment is scaled in its rest frame (length along its z axis, girth
    across it) about its proximal joint, which moves with the parent segment;
    vertices blend these affine maps with their skin weights. The result is
    then scaled uniformly to ``height_mm`` and put back on the floor.

    Parameters
    ----------
    body : Body
    height_mm : float, optional, mm
        Target standing height.
    segment_scale, girth_scale : float or dict of str to float, optional
        Factors per skeleton segment (1 = unchanged).

    Returns
    -------
    Body

    Raises
    ------
    BodyModelError
        A factor or height is not positive, a height is not a person's (500 to 2500 mm),
        or a factor names an unknown segment.

    Examples
    --------
    >>> body = load_default_body()
    >>> longer = scale_body(body, segment_scale={"shank_l": 1.2, "shank_r": 1.2})
    >>> bool(longer.height_mm > body.height_mm)
    True
    """
    if height_mm is not None and not (np.isfinite(height_mm) and height_mm > 0):
        raise BodyModelError(f"height_mm: expected a positive height in mm, got {height_mm!r}")
    if height_mm is not None:
        low, high = _files.PLAUSIBLE_HEIGHT_MM
        if not low <= height_mm <= high:
            hint = next((f" (in {unit}? {height_mm:g} {unit} is {height_mm * f:g} mm)" for unit, f in
                         (("m", 1000.0), ("cm", 10.0)) if low <= height_mm * f <= high), "")
            raise BodyModelError(f"height_mm: expected a person's height, {low:.0f} to {high:.0f} mm, "
                                 f"got {height_mm:g} mm{hint}")
    skeleton = body.skeleton
    names = [str(s) for s in skeleton.segment_names]
    length = _per_segment(segment_scale, names, "segment_scale")
    girth = _per_segment(girth_scale, names, "girth_scale")
    rest = np.asarray(skeleton.rest_transforms, dtype=np.float64)
    parents = np.asarray(skeleton.segment_parents, dtype=np.int64)
    vertices = body.vertices
    joints = body.joint_centres
    joint_segment = dict(zip(skeleton.joint_centre_names, np.asarray(skeleton.joint_centre_segment)))
    if np.any(length != 1) or np.any(girth != 1):
        maps = np.zeros_like(rest)
        done = np.zeros(len(names), dtype=bool)
        while not done.all():
            for s in np.flatnonzero(~done):
                p = parents[s]
                if p >= 0 and not done[p]:
                    continue
                moved = rest[s].copy()
                if p >= 0:
                    moved[:3, 3] = maps[p][:3, :3] @ rest[s][:3, 3] + maps[p][:3, 3]
                maps[s] = moved @ np.diag([girth[s], girth[s], length[s], 1.0]) @ np.linalg.inv(rest[s])
                done[s] = True
        homogeneous = np.c_[vertices, np.ones(len(vertices))]
        per_influence = np.einsum("vkij,vj->vki", maps[body.skin_index], homogeneous)[..., :3]
        vertices = (body.skin_weight[..., None] * per_influence).sum(axis=1)
        joints = {k: maps[joint_segment[k]][:3, :3] @ v + maps[joint_segment[k]][:3, 3] for k, v in joints.items()}
    if height_mm is not None:
        factor = float(height_mm) / float(np.ptp(vertices[:, 2]))
        vertices = vertices * factor
        joints = {k: v * factor for k, v in joints.items()}
    floor = np.array([0.0, 0.0, vertices[:, 2].min()])
    vertices = vertices - floor
    joints = {k: v - floor for k, v in joints.items()}
    new_skeleton = _skeleton.build_skeleton(joints)
    parts = []
    if segment_scale is not None or girth_scale is not None:
        parts.append("segments scaled")
    if height_mm is not None:
        parts.append(f"scaled to {float(height_mm):g} mm")
    return Body(
        vertices=vertices,
        faces=body.faces,
        skeleton=new_skeleton,
        group_names=body.group_names,
        vertex_group=body.vertex_group,
        vertex_joint_band=body.vertex_joint_band,
        skin_index=body.skin_index,
        skin_weight=body.skin_weight,
        height_mm=float(np.ptp(vertices[:, 2])),
        source=f"{body.source}, {', '.join(parts)}" if parts else body.source,
        group_segment=body.group_segment,
    )


# --------------------------------------------------------------------------- user meshes

REQUIRED_JOINTS = _skeleton.REQUIRED_JOINTS
"""Joint names a joint-centre file must give (those :func:`body_models.skeleton.build_skeleton` needs)."""


def load_body_mesh(path, *, joints=None, rig=None, weights=None, units=None, up=None, groups=None) -> Body:
    """Load a user's body mesh and segment it into groups.

    Give either ``joints`` (a joint-centre YAML file: the vertices go to their
    nearest bone, skin weights blend near the joints) or ``rig`` and
    ``weights`` (an MPFB2 rig JSON and its weights JSON, for a mesh with the
    MakeHuman body topology: its first 13,380 vertices are the body).

    Parameters
    ----------
    path : str or Path
        OBJ, PLY, STL or GLB (anything trimesh reads).
    joints : str or Path, optional
        Joint-centre YAML file.
    rig, weights : str or Path, optional
        MPFB2 ``rig.*.json`` and ``weights.*.json``.
    units : {'mm', 'cm', 'dm', 'm'}, optional
        Units of the mesh (default mm; also the joint file's when it has no ``units``).
    up : {'z', 'y'}, optional
        Up axis of the mesh (default z).
    groups : str or Path, optional
        A groups YAML file (default: the package's).

    Returns
    -------
    Body

    Raises
    ------
    BodyModelError
        No faces, several disconnected bodies, an implausible height (with the
        units it looks like), missing joints, bad YAML or JSON.
    """

    where = str(path)
    if joints is None and (rig is None or weights is None):
        raise BodyModelError(f"{where}: expected a joint-centre file (joints=, --joints) or an MPFB2 rig and weights (rig=, weights=), got neither")
    vertices, faces = _files.read_mesh_file(path, units=units, up=up)
    definitions = _segments.load_group_definitions(groups)
    if joints is None:
        if len(vertices) < N_DEFAULT_BODY_VERTICES:
            raise BodyModelError(f"{where}: expected a mesh with the MakeHuman body topology for the rig (at least {N_DEFAULT_BODY_VERTICES} vertices), got {len(vertices)}")
        vertices = vertices[:N_DEFAULT_BODY_VERTICES]
        faces = faces[(faces < N_DEFAULT_BODY_VERTICES).all(axis=1)]
    used = np.unique(faces)
    extent = np.ptp(vertices[used], axis=0)
    if extent[1] > 1.5 * extent[2] and (up in (None, "z")):
        raise BodyModelError(f"{where}: expected Z up (a standing body, tallest along Z), got extents x {extent[0]:.4g}, y {extent[1]:.4g}, z {extent[2]:.4g}; it looks Y-up: pass --up y (up='y')")
    _files.check_height(float(extent[2]), units, where)
    _files.check_single_body(vertices, faces, where)
    faces = _files.outward_faces(vertices, faces, where)
    if joints is None:
        rig_data = _files.read_json_file(rig, "MPFB2 rig")
        if not isinstance(rig_data, dict) or not rig_data:
            raise BodyModelError(f"{rig}: expected a mapping bone -> {{head, tail, parent}}, got {type(rig_data).__name__}")
        bone_names, heads, tails = _files.rig_bone_ends(rig_data, vertices, str(rig))
        skin_bone_index, skin_bone_weight = _files.read_rig_weights(weights, bone_names, len(vertices))
        joint_centres = _skeleton.joint_centres_from_rig(bone_names, heads, tails)
        shift = np.array([joint_centres["pelvis"][0], joint_centres["pelvis"][1], vertices[used, 2].min()])
        joint_centres = {k: v - shift for k, v in joint_centres.items()}
        return body_from_rig_weights(vertices - shift, faces, bone_names, skin_bone_index, skin_bone_weight, joint_centres, definitions, source=f"{where} with rig {rig}")
    joint_centres = _files.read_joint_file(joints, default_units=units, default_up=up)
    low, high = vertices[used].min(axis=0), vertices[used].max(axis=0)
    margin = 0.1 * (high - low)
    outside = [k for k, v in joint_centres.items() if np.any(v < low - margin) or np.any(v > high + margin)]
    if outside:
        raise BodyModelError(f"{joints}: expected joint centres inside the mesh's bounds {low.round(1).tolist()}..{high.round(1).tolist()} mm, got {outside} outside; check the units of both files")
    shift = np.array([joint_centres["pelvis"][0], joint_centres["pelvis"][1], vertices[used, 2].min()])
    vertices = vertices - shift
    joint_centres = {k: v - shift for k, v in joint_centres.items()}
    skeleton = _skeleton.build_skeleton(joint_centres)
    segment_names = [str(s) for s in skeleton.segment_names]
    vertex_group = _segments.vertex_groups_from_bones(vertices, joint_centres, definitions, faces=faces)
    skin_index, skin_weight = _segments.skin_weights_from_bones(vertices, joint_centres, segment_names, definitions)
    return _assemble(vertices, faces, skeleton, vertex_group, skin_index, skin_weight, definitions, f"{where} with joints {joints}")
