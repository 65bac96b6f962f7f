"""Exports a lab's tools read: an OpenSim marker set and a Vicon labeling skeleton (VSK).

OpenSim
-------
:func:`opensim_markers` places a layout's markers on an OpenSim model's
bodies. Each layout group is registered to a model body by matching joint
centres: the group's two joint centres on the layout's body (e.g. hip and
knee for ``thigh_l``) are matched to the model's (``hip_l`` and
``walker_knee_l``) in the model's default pose, with a frame per side built
the same way from the bone axis and a reference direction (anterior, or the
subject's left for the pelvis); along the bone the marker keeps its fraction
of the bone's length, across it the offset scales with the leg length. The
pelvis uses the hip axis (width ratio), the trunk the line from the lumbar
joint to the shoulders (head markers go on the trunk body with it).

:data:`RAJAGOPAL_MAPPING` is the documented mapping of the 11 groups to the
Rajagopal 2015 model (head and thorax on ``torso``; pelvis, femur, tibia,
humerus and radius); another model gives its own as a YAML file
(``--mapping``, see :func:`read_mapping`). The model is read with the
``opensim`` package (``pip install 'asymmark[opensim]'``), the joint
centres from its joints' child frames in the default pose.

Vicon VSK
---------
:func:`vsk_text` writes a labeling skeleton template in the vocabulary of
Vicon's ``.vsk`` files (``KinematicModel`` with ``Parameters``, a
``Skeleton`` of ``Segment`` elements in a tree with their joint type and
parameter-referenced positions, a ``MarkerSet`` with ``Markers`` on
segments and ``Sticks`` between markers of a group). :func:`read_vsk`
reads one back (markers, their segments and positions).
"""
from __future__ import annotations

import logging
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np
from scipy.spatial.transform import Rotation

from body_models.files import write_text_atomic
from body_models.segments import segment_frames
from body_models.yamlfiles import load_yaml_file
from labeler.markerset_file import MARKERSET_SCHEMA
from layoutopt.errors import LayoutoptError
from layoutopt.layout_file import read_layout

__all__ = ["ExportError", "OpenSimMarker", "RAJAGOPAL_MAPPING", "LAYOUT_JOINTS", "read_export_layout", "file_schema", "read_mapping",
           "model_joint_frames", "opensim_markers", "opensim_markerset_xml", "write_opensim_markers",
           "vsk_text", "write_vsk", "read_vsk", "read_vsk_text"]

_log = logging.getLogger(__name__)


class ExportError(LayoutoptError):
    """A layout cannot be exported as asked (unknown model body or joint, missing mapping, bad file)."""


LAYOUT_JOINTS = {
    "pelvis": ("hip_l", "hip_r", "lateral"),
    "thorax": ("lumbar", ("shoulder_l", "shoulder_r"), "axis"),
    "head": ("lumbar", ("shoulder_l", "shoulder_r"), "axis"),
    "thigh_l": ("hip_l", "knee_l", "axis"), "thigh_r": ("hip_r", "knee_r", "axis"),
    "shank_l": ("knee_l", "ankle_l", "axis"), "shank_r": ("knee_r", "ankle_r", "axis"),
    "upperarm_l": ("shoulder_l", "elbow_l", "axis"), "upperarm_r": ("shoulder_r", "elbow_r", "axis"),
    "forearm_l": ("elbow_l", "wrist_l", "axis"), "forearm_r": ("elbow_r", "wrist_r", "axis"),
}
"""Per group: the layout body's joint centres (from, to) defining the registration, and its kind:
'axis' (z from -> to, anterior reference) or 'lateral' (x from -> to, up reference)."""

RAJAGOPAL_MAPPING = {
    "pelvis": {"body": "pelvis", "from": "hip_l", "to": "hip_r"},
    "thorax": {"body": "torso", "from": "back", "to": ["acromial_l", "acromial_r"]},
    "head": {"body": "torso", "from": "back", "to": ["acromial_l", "acromial_r"]},
    "thigh_l": {"body": "femur_l", "from": "hip_l", "to": "walker_knee_l"},
    "thigh_r": {"body": "femur_r", "from": "hip_r", "to": "walker_knee_r"},
    "shank_l": {"body": "tibia_l", "from": "walker_knee_l", "to": "ankle_l"},
    "shank_r": {"body": "tibia_r", "from": "walker_knee_r", "to": "ankle_r"},
    "upperarm_l": {"body": "humerus_l", "from": "acromial_l", "to": "elbow_l"},
    "upperarm_r": {"body": "humerus_r", "from": "acromial_r", "to": "elbow_r"},
    "forearm_l": {"body": "radius_l", "from": "elbow_l", "to": "radius_hand_l"},
    "forearm_r": {"body": "radius_r", "from": "elbow_r", "to": "radius_hand_r"},
    "foot_l": {"body": "calcn_l", "from": "ankle_l", "to": "mtp_l"},
    "foot_r": {"body": "calcn_r", "from": "ankle_r", "to": "mtp_r"},
}
"""Group -> model body and the model joints (names of its JointSet) matched to the layout's
joint centres of :data:`LAYOUT_JOINTS`; a list of joints means their midpoint. For a marker set
fitted by ``labeler fit`` (:mod:`layoutopt.fitted_export`), ``from`` names the model joint matched
to the functional centre between the group and its parent (``pelvis``-``thigh_l``: ``hip_l``) and
``to`` the segment's distal joint; the feet (``foot_l``, ``foot_r``: a layout has none) go on ``calcn``."""

# OpenSim's ground: X anterior, Y up, Z to the subject's right. The layout world: Z up, facing -Y, left +X.
_MODEL_ANTERIOR, _MODEL_UP = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
_LAYOUT_ANTERIOR, _LAYOUT_UP = np.array([0.0, -1.0, 0.0]), np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class OpenSimMarker:
    """One exported marker: ``name``, ``body`` (model body), ``location_m`` (3,) in the body frame, m."""

    name: str
    body: str
    location_m: tuple


def read_mapping(path) -> dict:
    """Read a group -> model body mapping (YAML) in the shape of :data:`RAJAGOPAL_MAPPING`.

    Every entry needs ``body``, ``from`` and ``to`` (a joint name or a list of
    joint names); groups not named keep the Rajagopal mapping. Any group name
    is accepted (a fitted marker set names its own groups); a layout's export
    refuses a layout group without an entry.

    Raises
    ------
    ExportError
        Not a mapping, an unknown group, or an entry without its keys.
    """
    path = Path(path)
    data, _ = load_yaml_file(path, error=ExportError, what="mapping file",
                             syntax_message="{source}: expected YAML, got a syntax error at line {line}: {problem}")
    if not isinstance(data, Mapping):
        raise ExportError(f"{path}: expected a mapping group -> {{body, from, to}}, got {type(data).__name__}")
    out = dict(RAJAGOPAL_MAPPING)
    for group, entry in data.items():
        if not isinstance(entry, Mapping) or any(k not in entry for k in ("body", "from", "to")):
            raise ExportError(f"{path}: {group}: expected a mapping with body, from and to, got {entry!r:.80}")
        out[str(group)] = {"body": str(entry["body"]), "from": entry["from"], "to": entry["to"]}
    return out


def file_schema(path):
    """The ``schema`` a YAML file names, or None when it cannot tell (the readers then say what is wrong)."""
    try:
        data, _ = load_yaml_file(path, error=ExportError, what="YAML file")
    except ValueError:
        return None
    return data.get("schema") if isinstance(data, Mapping) else None


def read_export_layout(path, *, export_format: str = "opensim"):
    """The layout to export from ``path``; a marker set fitted by ``labeler fit`` is refused, saying why.

    A fitted marker set (schema ``asymmark-markerset/1``) cannot be placed on a
    model's bodies, nor written as a skeleton template, from what it holds:
    its group frames are the principal axes of each group's markers, not
    anatomical frames; the joint centres it learned give a bone's axis and
    length but not its rotation about that axis (nor the hands' and feet's
    distal joints); and a group of fewer than 3 markers has no frame at all.
    For OpenSim a static trial supplies what is missing (``layoutopt export
    MARKERSET.yaml --format opensim --static STATIC.trc``, see
    :mod:`layoutopt.fitted_export`); the message says so. For a VSK it says
    to export the layout the suit was designed as.

    Parameters
    ----------
    path : str or Path
        A layout file (``asymmark-layout/1``).
    export_format : {"opensim", "vsk"}
        Named in the refusal.

    Returns
    -------
    Layout

    Raises
    ------
    ExportError
        ``path`` is a fitted marker set.
    LayoutFileError
        Not a readable layout file.
    """
    path = Path(path)
    if file_schema(path) == MARKERSET_SCHEMA:
        why = ("its group frames are the principal axes of each group's markers, not anatomical frames, so where "
               "its markers sit on the model's bodies is unknown (the learned joint centres give a bone's axis and "
               "length, not its rotation about the axis, and a group of fewer than 3 markers has no frame)")
        if export_format == "opensim":
            raise ExportError(
                f"{path}: a marker set fitted by labeler fit ({MARKERSET_SCHEMA}) exports as an OpenSim marker set "
                f"only with a static trial: expected --static STATIC.trc|c3d (the subject standing, labeled with "
                f"this set: labeler label STATIC.c3d --markers {path.name} --out static.trc), got none; without "
                f"one, {why}")
        raise ExportError(
            f"{path}: expected a layout (schema asymmark-layout/1), got a marker set fitted by labeler fit "
            f"({MARKERSET_SCHEMA}), which cannot be exported as a Vicon skeleton template (VSK): {why}. Export "
            "the layout the suit was designed as (layoutopt export LAYOUT.yaml --format vsk ...), or the fitted "
            "set as an OpenSim marker set with a static trial (--format opensim --static STATIC.trc)")
    return read_layout(path)


def _import_opensim():
    try:
        import opensim
    except ImportError as exc:
        raise ExportError("--format opensim: expected the opensim package "
                          f"(pip install 'asymmark[opensim]'), got ImportError: {exc}") from None
    return opensim


def model_joint_frames(model_path) -> tuple[dict, dict]:
    """Joint centres and body frames of an OpenSim model in its default pose.

    Parameters
    ----------
    model_path : str or Path
        An ``.osim`` file.

    Returns
    -------
    joints : dict name -> (3,) float64, mm, ground
        Origin of each joint's child frame.
    bodies : dict name -> (4, 4) float64
        Ground-from-body transforms (translation in mm).
    """
    osim = _import_opensim()
    path = Path(model_path)
    if not path.is_file():
        raise ExportError(f"--model {path}: expected an OpenSim model file (.osim), got no such file")
    osim.Logger.setLevelString("error")  # its info lines go to stdout, where --json prints (left so: restoring logs)
    try:
        model = osim.Model(str(path))
        state = model.initSystem()
    except Exception as exc:  # OpenSim raises its own exception types
        raise ExportError(f"--model {path}: expected an OpenSim model, got {type(exc).__name__}: {exc}") from None
    joints = {}
    js = model.getJointSet()
    for i in range(js.getSize()):
        j = js.get(i)
        joints[j.getName()] = np.array(j.getChildFrame().getPositionInGround(state).to_numpy()) * 1000.0
    bodies = {}
    bs = model.getBodySet()
    for i in range(bs.getSize()):
        b = bs.get(i)
        tf = b.getTransformInGround(state)
        x = np.eye(4)
        rot = tf.R()
        x[:3, :3] = [[rot.get(r, c) for c in range(3)] for r in range(3)]
        x[:3, 3] = np.array(tf.p().to_numpy()) * 1000.0
        bodies[b.getName()] = x
    return joints, bodies


def _point(table: Mapping, name, where: str) -> np.ndarray:
    names = [name] if isinstance(name, str) else list(name)
    missing = [n for n in names if n not in table]
    if missing:
        raise ExportError(f"{where}: expected joints among {sorted(table)}, got unknown {missing}")
    return np.mean([np.asarray(table[n], dtype=np.float64) for n in names], axis=0)


def _frame(a: np.ndarray, b: np.ndarray, ref: np.ndarray, kind: str) -> tuple[np.ndarray, float]:
    """Rotation (columns x, y, z) and length of the registration frame from a to b."""
    v = b - a
    length = float(np.linalg.norm(v))
    u = v / length
    r = ref - np.dot(ref, u) * u
    r /= np.linalg.norm(r)
    if kind == "axis":  # z along the bone, y the reference (anterior)
        z, y = u, r
        x = np.cross(y, z)
    else:  # 'lateral': x along the axis, z the reference (up)
        x, z = u, r
        y = np.cross(z, x)
    return np.column_stack([x, y, z]), length


def opensim_markers(layout, body, model_joints: Mapping, model_bodies: Mapping,
                    mapping: Mapping = RAJAGOPAL_MAPPING) -> list[OpenSimMarker]:
    """Place a layout's markers on an OpenSim model's bodies by matching joint centres.

    Parameters
    ----------
    layout : Layout
    body : body_models.mesh.Body
        The body the layout was designed on (its rest pose and joint centres).
    model_joints : dict name -> (3,) mm, ground
    model_bodies : dict name -> (4, 4), ground-from-body, mm
        From :func:`model_joint_frames`.
    mapping : dict
        Group -> {body, from, to}; see :data:`RAJAGOPAL_MAPPING`.

    Returns
    -------
    list of OpenSimMarker
        In layout order; locations in metres in the body frame.
    """
    jc = dict(zip(body.skeleton.joint_centre_names, np.asarray(body.skeleton.joint_centres)))
    frames = segment_frames(body)
    group_index = {str(g): i for i, g in enumerate(body.group_names)}
    # across the bones, offsets scale with the leg length (hip-knee-ankle) of model and layout
    leg_l = sum(np.linalg.norm(jc[b] - jc[a]) for a, b in (("hip_l", "knee_l"), ("knee_l", "ankle_l")))
    try:
        leg_m = sum(np.linalg.norm(_point(model_joints, mapping[b]["to"], "mapping") -
                                   _point(model_joints, mapping[b]["from"], "mapping"))
                    for b in ("thigh_l", "shank_l"))
    except KeyError as exc:
        raise ExportError(f"mapping: expected an entry for {exc}, got none") from None
    across = leg_m / leg_l
    out = []
    for i, name in enumerate(layout.names):
        group = layout.group_names[layout.marker_group[i]]
        if group not in LAYOUT_JOINTS or group not in mapping:
            raise ExportError(f"layout group {group!r}: expected one of {sorted(LAYOUT_JOINTS)} with a model mapping")
        if group not in group_index:
            raise ExportError(f"layout group {group!r}: not a group of the body {body.source!r}")
        a_name, b_name, kind = LAYOUT_JOINTS[group]
        entry = mapping[group]
        if entry["body"] not in model_bodies:
            raise ExportError(f"mapping {group}: body: expected one of the model's bodies {sorted(model_bodies)}, "
                              f"got {entry['body']!r}")
        la, lb = _point(jc, a_name, f"layout body {group}"), _point(jc, b_name, f"layout body {group}")
        ma = _point(model_joints, entry["from"], f"mapping {group}: from/to")
        mb = _point(model_joints, entry["to"], f"mapping {group}: from/to")
        ref_l, ref_m = (_LAYOUT_ANTERIOR, _MODEL_ANTERIOR) if kind == "axis" else (_LAYOUT_UP, _MODEL_UP)
        rl, len_l = _frame(la, lb, ref_l, kind)
        rm, len_m = _frame(ma, mb, ref_m, kind)
        x_world = frames[group_index[group]] @ np.append(np.asarray(layout.positions[i], dtype=np.float64), 1.0)
        local = rl.T @ (x_world[:3] - la)
        scale = np.full(3, across)
        scale[2 if kind == "axis" else 0] = len_m / len_l
        ground = ma + rm @ (local * scale)
        x_gb = np.asarray(model_bodies[entry["body"]], dtype=np.float64)
        in_body = x_gb[:3, :3].T @ (ground - x_gb[:3, 3])
        out.append(OpenSimMarker(str(name), entry["body"], tuple(float(v) / 1000.0 for v in in_body)))
    return out


def opensim_markerset_xml(markers, *, name: str = "asymmark") -> str:
    """An OpenSim 4 ``MarkerSet`` document (``OpenSimDocument Version="40000"``).

    Examples
    --------
    >>> text = opensim_markerset_xml([OpenSimMarker("LTH1", "femur_l", (0.01, -0.2, 0.05))])
    >>> "<socket_parent_frame>/bodyset/femur_l</socket_parent_frame>" in text
    True
    """
    doc = ET.Element("OpenSimDocument", Version="40000")
    ms = ET.SubElement(doc, "MarkerSet", name=str(name))
    objects = ET.SubElement(ms, "objects")
    for m in markers:
        el = ET.SubElement(objects, "Marker", name=m.name)
        ET.SubElement(el, "socket_parent_frame").text = f"/bodyset/{m.body}"
        ET.SubElement(el, "location").text = " ".join(f"{v:.8f}" for v in m.location_m)
        ET.SubElement(el, "fixed").text = "false"
    ET.SubElement(ms, "groups")
    ET.indent(doc)
    return '<?xml version="1.0" encoding="UTF-8" ?>\n' + ET.tostring(doc, encoding="unicode") + "\n"


def write_opensim_markers(path, layout, body, model_path, *, mapping: Mapping = RAJAGOPAL_MAPPING) -> list:
    """Export ``layout`` as an OpenSim marker set on ``model_path``'s bodies; returns the markers."""
    joints, bodies = model_joint_frames(model_path)
    markers = opensim_markers(layout, body, joints, bodies, mapping)
    write_text_atomic(path, opensim_markerset_xml(markers, name=Path(path).stem), option="--out")
    return markers


# --------------------------------------------------------------------------- Vicon VSK

def _param(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in str(name))


def _rgb(k: int) -> str:
    return " ".join(str(int(v)) for v in _colour(k))


_IDENTITY_COVARIANCE = "1.000000 0.000000 0.000000 0.000000 1.000000 0.000000 0.000000 0.000000 1.000000"


def vsk_text(layout, body=None, *, name: str = "asymmark") -> str:
    """A Vicon labeling skeleton template (VSK) of a layout.

    The vocabulary of Vicon's files: ``KinematicModel`` > ``Parameters``
    (``Parameter NAME VALUE``), ``Skeleton`` (nested ``Segment`` elements
    with ``POSITION``, ``ORIENTATION``, ``BOUNDS``, ``RGB`` and a joint:
    ``JointFree`` at the root, ``JointBall`` below), ``MarkerSet`` >
    ``Markers`` (``Marker NAME SEGMENT RGB POSITION COVARIANCE RADIUS``) and
    ``Sticks`` (``Stick MARKER1 MARKER2 RGB``). Segments follow the layout's
    group tree; a segment's position in its parent (mm) and each marker's
    position in its segment (mm, the group frame) are parameters
    (``{marker}_{segment}_X`` ...) that the positions refer to by name, as
    in Vicon's templates. Sticks join every pair of markers within a group.

    Parameters
    ----------
    layout : Layout
    body : body_models.mesh.Body, optional
        The layout's body: its rest frames give each segment's position and
        orientation (helical vector, radians) in its parent; without it they are 0.

    Examples
    --------
    >>> from layoutopt.layout_file import BodyInfo, Layout
    >>> lay = Layout(names=("A1", "A2", "A3"), group_names=("head",), group_parents=(None,),
    ...              marker_group=[0, 0, 0], positions=[[0, 90, 100], [60, 40, 120], [-50, -20, 150]],
    ...              body=BodyInfo("default", "", 1666.0))
    >>> [m["position"][1] for m in read_vsk_text(vsk_text(lay))["markers"]]
    [90.0, 40.0, -20.0]
    """

    groups = [str(g) for g in layout.group_names]
    parents = {g: (None if p is None or str(p) not in groups else str(p)) for g, p in zip(groups, layout.group_parents)}
    rest = {}
    if body is not None:
        frames = segment_frames(body)
        index = {str(g): i for i, g in enumerate(body.group_names)}
        rest = {g: frames[index[g]] for g in groups if g in index}
    root = ET.Element("KinematicModel", MODEL=str(name))
    params = ET.SubElement(root, "Parameters")
    relative = {}
    for g in groups:
        p = parents[g]
        x = np.eye(4)
        if g in rest:
            x = rest[g] if p is None or p not in rest else np.linalg.inv(rest[p]) @ rest[g]
        relative[g] = x
        for k, c in enumerate("XYZ"):
            ET.SubElement(params, "Parameter", NAME=f"{_param(g)}_Position_{c}", VALUE=f"{x[k, 3]:.4f}")
    for i, m in enumerate(layout.names):
        g = groups[layout.marker_group[i]]
        for k, c in enumerate("XYZ"):
            ET.SubElement(params, "Parameter", NAME=f"{_param(m)}_{_param(g)}_{c}", VALUE=f"{layout.positions[i][k]:.4f}")
    skeleton = ET.SubElement(root, "Skeleton")
    elements: dict = {}
    pending = list(groups)
    while pending:
        ready = [g for g in pending if parents[g] is None or parents[g] in elements]
        if not ready:
            raise ExportError(f"layout groups: expected a tree of parents, got a cycle among {pending}")
        for g in ready:
            host = skeleton if parents[g] is None else elements[parents[g]]
            gi = groups.index(g)
            members = np.asarray(layout.positions)[np.asarray(layout.marker_group) == gi]
            lo = members.min(axis=0) if len(members) else np.zeros(3)
            hi = members.max(axis=0) if len(members) else np.zeros(3)
            rotvec = Rotation.from_matrix(relative[g][:3, :3]).as_rotvec()
            el = ET.SubElement(host, "Segment", NAME=g,
                               POSITION=" ".join(f"{_param(g)}_Position_{c}" for c in "XYZ"),
                               ORIENTATION=" ".join(f"{v:.6f}" for v in rotvec),
                               BOUNDS=" ".join(f"{v:.3f}" for v in (*lo, *hi)), RGB=_rgb(gi))
            if parents[g] is None:
                ET.SubElement(el, "JointFree", MEAN="0 0 0 0 0 0",
                              COVARIANCE=" ".join("1" if r == c else "0" for r in range(6) for c in range(6)))
            else:
                ET.SubElement(el, "JointBall", MEAN="0 0 0", COVARIANCE=_IDENTITY_COVARIANCE)
            elements[g] = el
            pending.remove(g)
    marker_set = ET.SubElement(root, "MarkerSet", NAME="Markerset")
    markers = ET.SubElement(marker_set, "Markers")
    for i, m in enumerate(layout.names):
        gi = int(layout.marker_group[i])
        g = groups[gi]
        ET.SubElement(markers, "Marker", NAME=str(m), SEGMENT=g, RGB=_rgb(gi),
                      POSITION=" ".join(f"{_param(m)}_{_param(g)}_{c}" for c in "XYZ"),
                      COVARIANCE=_IDENTITY_COVARIANCE, RADIUS=f"{layout.marker_diameter_mm[i] / 2:g}")
    sticks = ET.SubElement(marker_set, "Sticks")
    for gi, g in enumerate(groups):
        members = [str(layout.names[i]) for i in range(layout.n_markers) if layout.marker_group[i] == gi]
        for a in range(len(members)):
            for b in range(a + 1, len(members)):
                ET.SubElement(sticks, "Stick", MARKER1=members[a], MARKER2=members[b], RGB=_rgb(gi))
    ET.indent(root, space="    ")
    return '<?xml version="1.0" standalone="yes"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _colour(k: int) -> tuple:
    h = (k * 0.61803398875) % 1.0
    r, g, b = (abs(math.sin(math.pi * (h + s))) for s in (0.0, 1 / 3, 2 / 3))
    return (round(255 * r), round(255 * g), round(255 * b))


def write_vsk(path, layout, body=None, *, name: str | None = None) -> Path:
    """Write :func:`vsk_text` of ``layout`` to ``path`` (atomic, checked)."""
    return write_text_atomic(path, vsk_text(layout, body, name=name or Path(path).stem), option="--out")


def read_vsk_text(text: str, *, source: str = "VSK") -> dict:
    """Read a VSK document: its parameters, segments (with parents) and markers with resolved positions.

    Returns
    -------
    dict
        ``parameters`` {name: value}, ``segments`` {name: parent or None},
        ``segment_positions`` {name: (3,) or None}, ``markers`` [{name, segment, position (3,) or None}], ``sticks`` [(a, b)].

    Raises
    ------
    ExportError
        Not a ``KinematicModel`` document, or a marker's position names an
        unknown parameter.
    """
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ExportError(f"{source}: expected XML, got {exc}") from None
    if root.tag != "KinematicModel":
        raise ExportError(f"{source}: expected a KinematicModel document, got <{root.tag}>")
    params = {}
    for p in root.iter("Parameter"):
        value = p.get("VALUE", p.get("PRIOR"))
        params[p.get("NAME")] = float(value) if value not in (None, "") else float("nan")
    def resolve(text, what):
        if text is None:
            return None
        out = []
        for part in text.split():
            try:
                out.append(float(part))
            except ValueError:
                name = part.lstrip("-")
                if name not in params:
                    raise ExportError(f"{source}: {what}: POSITION names parameter {name!r}, "
                                      "expected one of the Parameters") from None
                out.append(-params[name] if part.startswith("-") else params[name])
        return out

    segments, segment_positions = {}, {}

    def walk(el, parent):
        for s in el.findall("Segment"):
            segments[s.get("NAME")] = parent
            segment_positions[s.get("NAME")] = resolve(s.get("POSITION"), f"segment {s.get('NAME')!r}")
            walk(s, s.get("NAME"))

    for sk in root.iter("Skeleton"):
        walk(sk, None)
    markers = [{"name": m.get("NAME"), "segment": m.get("SEGMENT"),
                "position": resolve(m.get("POSITION"), f"marker {m.get('NAME')!r}")} for m in root.iter("Marker")]
    sticks = [(s.get("MARKER1"), s.get("MARKER2")) for s in root.iter("Stick")]
    return {"parameters": params, "segments": segments, "segment_positions": segment_positions,
            "markers": markers, "sticks": sticks}


def read_vsk(path) -> dict:
    """Read a VSK file (see :func:`read_vsk_text`)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise ExportError(f"{path}: expected a readable VSK file, got {exc.strerror or exc}") from None
    return read_vsk_text(text, source=str(path))
