"""OpenSim marker sets from marker sets fitted by ``labeler fit``, registered by a static trial.

A fitted marker set (``asymmark-markerset/1``) holds each group's markers in
the group's own fitted frame (principal axes, not anatomical axes) and the
functional (SCoRE) centres of the joints between rigid groups. The joint
centres alone leave free the rotation of a segment about its long axis, the
pose of a group with one joint (a foot, the head), and everything about a
group of fewer than 3 markers (no frame at all); and a functional centre is
well fixed only across the joint's axis of motion: along a hinge's axis
(the knee's, the hip's in walking) it is a guess, typically far lateral.
So :func:`fitted_opensim_markers` registers the set with what the usual
OpenSim workflow uses, a **static trial** of the same subject standing:

1. **Static positions.** Each marker's position is its median over the static
   trial's frames; a group of 3 or more markers is fitted rigidly to them
   (so a marker hidden in the static trial is placed from its group), and
   the joint centres the set knows are placed in the lab from both
   neighbouring groups' poses (their mean).
2. **Standing = the model's default pose.** The lab is mapped onto the
   model's ground by a similarity that keeps the vertical vertical (lab Z ->
   ground Y): the facing direction and position by least squares over the
   horizontal positions of the joint centres the set knows (matched to the
   model's joints of the same :data:`~layoutopt.export.RAJAGOPAL_MAPPING`
   entry: ``pelvis``-``thigh_l`` is ``hip_l`` ...), the size by their
   heights (so the functional centres' lateral error, symmetric left and
   right, changes neither). Every segment's rotation about its long axis is
   the static trial's: the subject stands facing forward as the model does.
3. **Segments not in the default pose** (arms abducted in a T-pose, a bent
   knee) are rotated, with their children, about their proximal joint by the
   smallest rotation taking their long axis at the static trial onto the
   model's, when the two differ by more than ``repose_limit_deg`` (20 deg;
   below it the difference is mostly the functional centres' own error).
   A segment's axis runs from its proximal joint (the functional centre, or
   for a group without one the model's joint carried by the parent) to its
   distal joint when the set knows it; a group of fewer than 3 markers (no
   functional centres) is taken as straight with its child (the upper arm
   to the wrist markers of the forearm, compared with the model's shoulder
   to wrist), an end group of fewer than 3 markers to its own markers (the
   forearm: elbow to the wrist markers). A group of 3 or more markers with
   one functional centre (foot, head) keeps the static pose.
4. **Size.** Positions are scaled to the model's size (the model/subject
   ratio of step 2) as in :func:`~layoutopt.export.opensim_markers`, so the
   Scale tool scales them back with the bodies.

What cannot be done is refused (:class:`~layoutopt.export.ExportError`):
no static trial, a static trial without the set's markers, a set knowing
fewer than 2 joint centres the mapping names (no facing direction, no
size), a group mapped to a body the model lacks. A marker the static trial
never shows, of a group without a frame, or of a group without a model body
in the mapping, is left out and listed (``skipped``).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from body_models.files import write_text_atomic
from labeler.markerset_file import read_markerset
from labeler.rigid import rigid_align
from labeler.trials import read_trial
from layoutopt.export import (
    RAJAGOPAL_MAPPING,
    ExportError,
    OpenSimMarker,
    _point,
    model_joint_frames,
    opensim_markerset_xml,
)

__all__ = ["FittedExport", "REPOSE_LIMIT_DEG", "MAX_STATIC_MOTION_MM", "OUTLIER_JOINT_MM", "static_positions", "lab_joint_centres",
           "fitted_opensim_markers", "write_fitted_opensim_markers"]

_log = logging.getLogger(__name__)

REPOSE_LIMIT_DEG = 20.0
"""A segment whose long axis at the static trial differs from the model's by more than this is re-posed."""
OUTLIER_JOINT_MM = 100.0
"""A joint centre further than this (in the sagittal plane) from its model joint after registration is dropped."""
MAX_STATIC_MOTION_MM = 100.0
"""A static trial whose markers move more than this (5-95 % range of a marker) is reported as moving."""

# lab (Z up) -> OpenSim ground (Y up): (x, y, z) -> (x, z, -y), a proper rotation
_LAB_TO_GROUND = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


@dataclass(frozen=True)
class FittedExport:
    """An OpenSim marker set placed from a fitted marker set and a static trial.

    Attributes
    ----------
    markers : list of OpenSimMarker
        In the set's marker order, without the skipped ones.
    skipped : tuple of (marker, group, reason)
        Markers left out, and why.
    reposed : dict group -> float
        Segments rotated onto the model's default pose, by how much (deg).
    scale : float
        Model size / subject size (from the joint centres' heights).
    joints : tuple of str
        The model joints matched to the set's joint centres.
    notes : tuple of str
        Warnings about the static trial (a moving subject ...).
    """

    markers: list
    skipped: tuple
    reposed: dict
    scale: float
    joints: tuple
    notes: tuple = field(default=())


def static_positions(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Each marker's median position over a static trial, and how much the markers move.

    Parameters
    ----------
    points : (T, M, 3) float, mm
        The static trial's columns of the set's markers (NaN missing).

    Returns
    -------
    positions : (M, 3) float64, mm
        NaN for a marker never seen.
    motion_mm : float
        Largest 5-95 % range of one coordinate of one marker (0 for one frame).
    """
    x = np.asarray(points, dtype=np.float64)
    seen = np.all(np.isfinite(x), axis=2)
    med = np.full(x.shape[1:], np.nan)
    motion = 0.0
    for i in range(x.shape[1]):
        xi = x[seen[:, i], i]
        if len(xi):
            med[i] = np.median(xi, axis=0)
            if len(xi) > 1:
                lo, hi = np.percentile(xi, [5, 95], axis=0)
                motion = max(motion, float(np.max(hi - lo)))
    return med, motion


def _group_poses(ms, lab: np.ndarray) -> dict:
    """Rigid poses (R, t) at the static positions of the groups of 3 or more markers seen there."""

    poses = {}
    for gi in range(ms.n_groups):
        mem = ms.group_members(gi)
        if len(mem) < 3:
            continue
        ok = mem[np.all(np.isfinite(lab[mem]), axis=1) & np.all(np.isfinite(ms.positions[mem]), axis=1)]
        if len(ok) >= 3:
            poses[gi] = rigid_align(ms.positions[ok], lab[ok])
    return poses


def lab_joint_centres(ms, poses: Mapping) -> dict:
    """The set's joint centres in the lab at the static trial: group index -> (3,) mm.

    The mean of the centre carried by the parent's pose and by the group's
    (``joint_in_parent``, ``joint_in_group``); only where both poses are known.
    """
    out = {}
    for gi in range(ms.n_groups):
        pi = ms.parent_index(gi)
        if pi < 0 or not np.isfinite(ms.joint_spread_mm[gi]) or gi not in poses or pi not in poses:
            continue
        (rp, tp), (rc, tc) = poses[pi], poses[gi]
        out[gi] = 0.5 * ((rp @ ms.joint_in_parent[gi] + tp) + (rc @ ms.joint_in_group[gi] + tc))
    return out


def _register(sub: np.ndarray, mod: np.ndarray):
    """Similarity ground-from-lab keeping the vertical: size by the heights, yaw and position by least squares.

    Parameters
    ----------
    sub, mod : (n, 3) float, mm
        Subject joint centres (lab rotated to ground axes, Y up) and the model's.

    Returns
    -------
    scale : float
    yaw : (3, 3) rotation about Y
    cs, cm : (3,) centroids (subject, model)
    residual : (n,) mm, each joint's distance from its model joint after registration, in the sagittal plane
    """
    cs, cm = sub.mean(axis=0), mod.mean(axis=0)
    ds, dm = sub - cs, mod - cm
    if float(np.sum(ds[:, 1] ** 2)) < 1e-6:
        raise ExportError("marker set: expected joint centres at different heights (to find the subject's size), "
                          f"got {len(sub)} at one height")
    scale = float(np.sum(ds[:, 1] * dm[:, 1]) / np.sum(ds[:, 1] ** 2))
    h = ds[:, [0, 2]].T @ dm[:, [0, 2]]
    u, _, vt = np.linalg.svd(h)
    r2 = vt.T @ np.diag([1.0, np.sign(np.linalg.det(vt.T @ u.T))]) @ u.T
    yaw = np.array([[r2[0, 0], 0.0, r2[0, 1]], [0.0, 1.0, 0.0], [r2[1, 0], 0.0, r2[1, 1]]])
    # in the sagittal plane only: a functional centre's lateral error (along the hip's and the knee's
    # flexion axes) is expected, and symmetric left and right
    residual = np.linalg.norm((scale * ds @ yaw.T - dm)[:, :2], axis=1)
    return scale, yaw, cs, cm, residual


def _residual(fit, sub_point: np.ndarray, model_point: np.ndarray) -> float:
    """Sagittal-plane distance (mm) of a subject joint, registered by ``fit``, from the model's joint."""
    scale, yaw, cs, cm, _ = fit
    return float(np.linalg.norm((scale * yaw @ (sub_point - cs) + cm - model_point)[:2]))


def _rotation_between(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, float]:
    """Smallest rotation taking direction a onto direction b, and its angle (deg)."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    v = np.cross(a, b)
    c = float(np.clip(np.dot(a, b), -1.0, 1.0))
    s = float(np.linalg.norm(v))
    angle = float(np.degrees(np.arctan2(s, c)))
    if s < 1e-12:
        if c > 0:
            return np.eye(3), 0.0
        # opposite: half a turn about any axis perpendicular to a
        p = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        p /= np.linalg.norm(p)
        return 2.0 * np.outer(p, p) - np.eye(3), 180.0
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]]) / s
    return np.eye(3) + s * k + (1 - c) * (k @ k), angle


def _order(ms) -> list[int]:
    """Groups parents first."""
    out, done = [], set()
    while len(out) < ms.n_groups:
        for gi in range(ms.n_groups):
            pi = ms.parent_index(gi)
            if gi not in done and (pi < 0 or pi in done):
                out.append(gi)
                done.add(gi)
    return out


def fitted_opensim_markers(ms, static_points: np.ndarray, model_joints: Mapping, model_bodies: Mapping,
                           mapping: Mapping = RAJAGOPAL_MAPPING, *,
                           repose_limit_deg: float = REPOSE_LIMIT_DEG) -> FittedExport:
    """Place a fitted marker set on an OpenSim model's bodies, registered by a static trial.

    See the module docstring for the method.

    Parameters
    ----------
    ms : labeler.markerset.MarkerSet
        Fitted by ``labeler fit`` (with joint centres).
    static_points : (T, M, 3) float, mm, Z up
        The static trial's columns of ``ms.names`` (NaN where missing).
    model_joints : dict name -> (3,) mm, ground
    model_bodies : dict name -> (4, 4), ground-from-body, mm
        From :func:`layoutopt.export.model_joint_frames` (default pose).
    mapping : dict
        Group -> {body, from, to} (model body and joints); see
        :data:`~layoutopt.export.RAJAGOPAL_MAPPING`.
    repose_limit_deg : float
        Segments whose long axis differs from the model's by more than this are re-posed.

    Returns
    -------
    FittedExport

    Raises
    ------
    ExportError
        The static trial shows none of the set's markers, the set knows
        fewer than 2 joint centres that the mapping names, or a mapped body
        or joint is not in the model.
    """
    x = np.asarray(static_points, dtype=np.float64)
    if x.ndim != 3 or x.shape[1:] != (ms.n_markers, 3):
        raise ExportError(f"static trial: expected shape (T, {ms.n_markers}, 3), got {x.shape}")
    lab, motion = static_positions(x)
    if not np.any(np.all(np.isfinite(lab), axis=1)):
        raise ExportError(f"--static: expected the marker set's markers ({', '.join(ms.names[:5])} ...), got none")
    notes = []
    if motion > MAX_STATIC_MOTION_MM:
        notes.append(f"the static trial moves: a marker's coordinate spans {motion:.0f} mm (5-95 %), more than "
                     f"{MAX_STATIC_MOTION_MM:g} mm; the median pose is used (expected a subject standing still)")
    groups = [str(g) for g in ms.group_names]
    for g in groups:
        e = mapping.get(g)
        if e is None:
            continue
        if e["body"] not in model_bodies:
            raise ExportError(f"mapping {g}: body: expected one of the model's bodies {sorted(model_bodies)}, "
                              f"got {e['body']!r}")
        _point(model_joints, e["from"], f"mapping {g}: from")
        _point(model_joints, e["to"], f"mapping {g}: to")
    poses = _group_poses(ms, lab)
    jlab = lab_joint_centres(ms, poses)

    def body_of(gi):
        e = mapping.get(groups[gi])
        return None if e is None else e["body"]

    def proximal_joint(gi):
        """Model joint name of group gi's joint with its parent (None: same body, or unmapped)."""
        pi = ms.parent_index(gi)
        e = mapping.get(groups[gi])
        if pi < 0 or e is None or body_of(pi) is None or body_of(pi) == e["body"] or not isinstance(e["from"], str):
            return None
        return e["from"]

    matched = {gi: proximal_joint(gi) for gi in jlab if proximal_joint(gi) is not None}
    if len(matched) < 2:
        raise ExportError(
            "marker set: expected at least 2 joint centres (labeler fit learns them between groups of 3 or more "
            "markers and their parents) that the mapping names as model joints, to find the subject's facing "
            f"direction and size, got {len(matched)} ({', '.join(sorted(matched.values())) or 'none'})")
    used = list(matched)
    dropped = []
    while len(used) > 3:
        # each joint's error as predicted by the registration of the others (one bad centre cannot hide)
        loo = []
        for k in range(len(used)):
            rest = used[:k] + used[k + 1:]
            fit = _register(np.array([_LAB_TO_GROUND @ jlab[gi] for gi in rest]),
                            np.array([_point(model_joints, matched[gi], "") for gi in rest]))
            loo.append(_residual(fit, _LAB_TO_GROUND @ jlab[used[k]], _point(model_joints, matched[used[k]], "")))
        worst = int(np.argmax(loo))
        if loo[worst] <= OUTLIER_JOINT_MM:
            break
        dropped.append(f"{matched[used[worst]]} ({loo[worst]:.0f} mm off)")
        del used[worst]
    scale, yaw, cs, cm, _ = _register(np.array([_LAB_TO_GROUND @ jlab[gi] for gi in used]),
                                      np.array([_point(model_joints, matched[gi], "") for gi in used]))
    if dropped:
        notes.append("joint centres not used to register (off the others' registration by more than "
                     f"{OUTLIER_JOINT_MM:g} mm: a functional centre of a joint that moved too little in the fitted trial): " + ", ".join(dropped))
    if not (scale > 0.2 and scale < 5.0):
        raise ExportError(f"marker set and model: expected a subject of a human size for the model, got a size "
                          f"ratio model/subject of {scale:.3g} from the joint centres' heights")
    m0 = scale * yaw @ _LAB_TO_GROUND
    t0 = cm - m0 @ (_LAB_TO_GROUND.T @ cs)
    transforms, reposed, skipped, out, unplaced = {}, {}, [], {}, {}

    def mapped(tf, p):
        return tf[0] @ p + tf[1]

    for gi in _order(ms):
        g = groups[gi]
        pi = ms.parent_index(gi)
        tf = transforms.get(pi, (m0, t0)) if pi >= 0 else (m0, t0)
        e = mapping.get(g)
        mem = ms.group_members(gi)
        if e is None:
            skipped += [(ms.names[i], g, f"group {g!r} has no model body in the mapping") for i in mem]
            transforms[gi] = tf
            continue
        framed = len(mem) >= 3 and gi in poses
        frm = proximal_joint(gi)
        if frm is not None:
            prox = mapped(transforms.get(pi, tf), jlab[gi]) if gi in jlab else _point(model_joints, frm, g)
            dist = model_dist = None
            children = [c for c in range(ms.n_groups) if ms.parent_index(c) == gi and proximal_joint(c) is not None]
            to = e["to"]
            known = [c for c in children if c in jlab and proximal_joint(c) == to]
            if known:
                dist, model_dist = mapped(tf, jlab[known[0]]), _point(model_joints, to, g)
            elif not framed:
                kids = [c for c in children if np.any(np.all(np.isfinite(lab[ms.group_members(c)]), axis=1))]
                if kids:  # straight with the child: to the child's markers, the model's to the child's distal joint
                    c = kids[0]
                    pts = lab[ms.group_members(c)]
                    dist = mapped(tf, np.mean(pts[np.all(np.isfinite(pts), axis=1)], axis=0))
                    model_dist = _point(model_joints, mapping[groups[c]]["to"], groups[c])
                elif np.any(np.all(np.isfinite(lab[mem]), axis=1)):
                    pts = lab[mem]
                    dist = mapped(tf, np.mean(pts[np.all(np.isfinite(pts), axis=1)], axis=0))
                    model_dist = _point(model_joints, to, g)
            if dist is not None:
                model_from = _point(model_joints, frm, g)
                rot, angle = _rotation_between(dist - prox, model_dist - model_from)
                if angle > repose_limit_deg and not framed:
                    unplaced[gi] = (
                        f"group {g!r} of {len(mem)} marker(s) stands {angle:.0f} deg from the model's default pose in "
                        "the static trial, and re-posing it needs the centre of its joint with its parent, which the "
                        "set does not know (labeler fit learns joint centres only between groups of 3 or more "
                        "markers): give a static trial in the model's default pose (arms at the sides), or groups of "
                        "3 markers on this segment")
                elif angle > repose_limit_deg:
                    tf = (rot @ tf[0], rot @ (tf[1] - prox) + prox)
                    reposed[g] = round(angle, 1)
        if pi >= 0 and pi in unplaced and gi not in unplaced:
            unplaced[gi] = f"its parent group {groups[pi]!r} is not placed"
        if gi in unplaced:
            skipped += [(ms.names[k], g, unplaced[gi]) for k in mem]
            transforms[gi] = tf
            continue
        transforms[gi] = tf
        x_gb = np.asarray(model_bodies[e["body"]], dtype=np.float64)
        for k in mem:
            if framed and np.all(np.isfinite(ms.positions[k])):
                r, t = poses[gi]
                p = r @ ms.positions[k] + t
            else:
                p = lab[k]
            if not np.all(np.isfinite(p)):
                skipped.append((ms.names[k], g, "never seen in the static trial"))
                continue
            ground = mapped(tf, p)
            in_body = x_gb[:3, :3].T @ (ground - x_gb[:3, 3])
            out[k] = OpenSimMarker(str(ms.names[k]), e["body"], tuple(float(v) / 1000.0 for v in in_body))
    markers = [out[k] for k in sorted(out)]
    return FittedExport(markers, tuple(skipped), reposed, scale, tuple(sorted(matched[gi] for gi in used)), tuple(notes))


def write_fitted_opensim_markers(path, markerset_path, static_path, model_path, *,
                                 mapping: Mapping = RAJAGOPAL_MAPPING) -> FittedExport:
    """Export a fitted marker-set file as an OpenSim marker set on ``model_path``'s bodies (atomic write).

    Parameters
    ----------
    path : str or Path
        The MarkerSet XML to write.
    markerset_path : str or Path
        Written by ``labeler fit`` (``asymmark-markerset/1``).
    static_path : str or Path
        A static trial (C3D or TRC) labeled with the set's marker names.
    model_path : str or Path
        An OpenSim model (``.osim``).

    Returns
    -------
    FittedExport
    """

    ms = read_markerset(markerset_path)
    trial = read_trial(static_path)
    index = {}
    for i, s in enumerate(trial.labels):
        index.setdefault(s, i)
    present = [n for n in ms.names if n in index]
    if not present:
        raise ExportError(f"--static {static_path}: expected a trial labeled with the marker set's names "
                          f"({', '.join(ms.names[:6])} ...), got none of them (its labels: "
                          f"{', '.join(trial.labels[:6])} ...); label it first: labeler label {Path(static_path).name} "
                          f"--markers {Path(markerset_path).name} --out static.trc")
    pts = np.full((trial.n_frames, ms.n_markers, 3), np.nan)
    for k, n in enumerate(ms.names):
        if n in index:
            pts[:, k] = trial.points[:, index[n]]
    joints, bodies = model_joint_frames(model_path)
    result = fitted_opensim_markers(ms, pts, joints, bodies, mapping)
    if not result.markers:
        raise ExportError(f"{markerset_path}: expected markers that can be placed on the model, got none: "
                          + "; ".join(f"{m} ({why})" for m, _, why in result.skipped[:5]))
    write_text_atomic(path, opensim_markerset_xml(result.markers, name=Path(path).stem), option="--out")
    return result
