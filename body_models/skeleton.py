"""The 34-degree-of-freedom kinematic skeleton: segments, frames, joint limits, forward kinematics.

Segments (S = 13), parents first::

    pelvis (root) -> thorax -> head
                  |        -> upperarm_l -> forearm_l      upperarm_r -> forearm_r
                  -> thigh_l -> shank_l -> foot_l          thigh_r -> shank_r -> foot_r

Segment frames (``Skeleton.rest_transforms``, world-from-segment at rest) follow
docs/conventions.md: the origin at the proximal joint centre, z along the bone
from the proximal to the distal joint centre (upward for thorax and head),
y anterior, x = y cross z. In the default body, which faces -Y with its left
at +X, limb frames have x towards the subject's left and trunk frames (z up)
towards the right. Exceptions, needed because the bone itself points forward:

- ``pelvis``: origin at the rig's pelvis joint, x along the hip axis (towards
  the right hip), z upward, in the plane of that axis and of the line from the
  pelvis joint to the neck, y = z cross x (anterior).
- ``foot_l/r``: z from the ankle to the toe (MTP) joint, y dorsal (upward at
  rest), x = y cross z (towards the left).
- ``upperarm`` and ``forearm``: x is the elbow's flexion axis (the normal of the
  plane of the two bones, or a given axis), y = z cross x (the flexor side).

Degrees of freedom (D = 34). Each joint rotates its child segment in a *joint
frame* fixed in the parent. For most joints this is the child's rest frame; for
the shoulders, elbows, hips and knees it is the anatomical neutral frame (arm
hanging along the trunk, thigh along the pelvis' downward axis, forearm and
shank in line with the bone above), so that ``q + Skeleton.rest_angles`` is
the anatomical angle and the joint limits are the literature's. Rotations are
intrinsic, applied in the order listed (the first about a parent-fixed axis, the
last about the child's own axis); positive angles are the named motion:

==========  =====================  =====  ========================================
joint       dof (order)            axis   positive direction
==========  =====================  =====  ========================================
root        pelvis_tx, _ty, _tz    X,Y,Z  translation of the pelvis origin from its
                                          rest position, world axes, mm
            pelvis_rotation        +z     turn to the left (about world +Z)
            pelvis_tilt            -x     anterior tilt (top of the pelvis forward)
            pelvis_list            +y     top of the pelvis towards the right
lumbar      lumbar_flexion         -x     trunk forward
            lumbar_bending         -y     lateral bending to the left
            lumbar_rotation        +z     axial rotation to the left
neck        neck_flexion           -x     head forward
            neck_bending           -y     lateral bending to the left
            neck_rotation          +z     axial rotation to the left
shoulder_s  shoulder_s_flexion     -x     arm forward and up
            shoulder_s_abduction   +y/-y  arm out to the side (l/r)
            shoulder_s_rotation    +z/-z  internal rotation (l/r)
elbow_s     elbow_s_flexion        -x     forearm towards the upper arm
            elbow_s_pronation      +z/-z  pronation (l/r)
hip_s       hip_s_flexion          -x     knee forward and up
            hip_s_adduction        -y/+y  thigh towards the midline (l/r)
            hip_s_rotation         +z/-z  internal rotation (l/r)
knee_s      knee_s_flexion         +x     shank backwards
ankle_s     ankle_s_flexion        -x     dorsiflexion (toes up); negative: plantar
            ankle_s_inversion      -z/+z  sole towards the midline (l/r)
==========  =====================  =====  ========================================

The root rotation axes are those of a world-aligned pelvis frame (x = -X,
y = -Y, z = +Z), so ``pelvis_rotation`` is the heading about the vertical.
Joints with fewer than 3 DOF keep the remaining part of their rest rotation
fixed (``joint_residuals``), so q = 0 is exactly the rest pose.
"""
from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from body_models.errors import BodyModelError

logger = logging.getLogger(__name__)

DEG = np.pi / 180.0


class SkeletonError(BodyModelError):
    """Bad input to a skeleton function (names what was expected and what arrived)."""


# (segment, parent, proximal joint)
_SEGMENTS = (
    ("pelvis", None, "root"),
    ("thorax", "pelvis", "lumbar"),
    ("head", "thorax", "neck"),
    ("upperarm_l", "thorax", "shoulder_l"),
    ("upperarm_r", "thorax", "shoulder_r"),
    ("forearm_l", "upperarm_l", "elbow_l"),
    ("forearm_r", "upperarm_r", "elbow_r"),
    ("thigh_l", "pelvis", "hip_l"),
    ("thigh_r", "pelvis", "hip_r"),
    ("shank_l", "thigh_l", "knee_l"),
    ("shank_r", "thigh_r", "knee_r"),
    ("foot_l", "shank_l", "ankle_l"),
    ("foot_r", "shank_r", "ankle_r"),
)

SEGMENT_NAMES = tuple(s for s, _, _ in _SEGMENTS)

# Joint centres build_skeleton needs.
REQUIRED_JOINTS = (
    "pelvis", "lumbar", "neck", "head_top",
    "shoulder_l", "shoulder_r", "elbow_l", "elbow_r", "wrist_l", "wrist_r",
    "hip_l", "hip_r", "knee_l", "knee_r", "ankle_l", "ankle_r", "toe_l", "toe_r",
)

# Anatomical ranges of motion in degrees (lower, upper), positive = the named motion.
# Sources: AAOS = Greene & Heckman (eds.), The Clinical Measurement of Joint Motion,
# American Academy of Orthopaedic Surgeons 1994 (average adult values, also in
# Norkin & White, Measurement of Joint Motion); Kapandji, The Physiology of the
# Joints (vols. 1-3); OpenSim gait2392 (Delp et al. 1990) coordinate ranges.
_LIMITS_DEG = {
    # Free root: rotation and list over the whole circle, tilt within +-90 (the
    # middle angle of the ZXY sequence); translation within +-20 m.
    "pelvis_rotation": (-180.0, 180.0),
    "pelvis_tilt": (-90.0, 90.0),
    "pelvis_list": (-180.0, 180.0),
    # Thoracolumbar spine, AAOS: flexion 80, extension 25, lateral flexion 35, rotation 45.
    "lumbar_flexion": (-25.0, 80.0),
    "lumbar_bending": (-35.0, 35.0),
    "lumbar_rotation": (-45.0, 45.0),
    # Cervical spine, AAOS: flexion 45, extension 45, lateral flexion 45, rotation 60.
    "neck_flexion": (-45.0, 45.0),
    "neck_bending": (-45.0, 45.0),
    "neck_rotation": (-60.0, 60.0),
    # Shoulder, AAOS: flexion 180, extension 60, abduction 180, internal rotation 70,
    # external rotation 90; adduction across the body 30 (Kapandji vol. 1: 30-45).
    "shoulder_flexion": (-60.0, 180.0),
    "shoulder_abduction": (-30.0, 180.0),
    "shoulder_rotation": (-90.0, 70.0),
    # Elbow, AAOS: flexion 150; forearm pronation 80 / supination 80 (Kapandji: 85 / 90).
    "elbow_flexion": (0.0, 150.0),
    "elbow_pronation": (-90.0, 90.0),
    # Hip, AAOS: flexion 120, extension 30, abduction 45, adduction 30, internal and
    # external rotation 45 (gait2392: hip_flexion -30..120 in its default range of use).
    "hip_flexion": (-30.0, 120.0),
    "hip_adduction": (-45.0, 30.0),
    "hip_rotation": (-45.0, 45.0),
    # Knee, AAOS: flexion 135; Kapandji vol. 2: 140 active with the hip flexed.
    "knee_flexion": (0.0, 140.0),
    # Ankle, AAOS: plantarflexion 50, dorsiflexion 20 (raised to 30 for loaded
    # dorsiflexion, e.g. squats; gait2392 ankle_angle upper bound 30);
    # foot inversion 35, eversion 15 (AAOS).
    "ankle_flexion": (-50.0, 30.0),
    "ankle_inversion": (-15.0, 35.0),
}
_TRANSLATION_LIMIT_MM = 20000.0
_TRANSLATION_DOFS = ("pelvis_tx", "pelvis_ty", "pelvis_tz")

# Joint -> (rotation sequence, [(dof suffix, left/central sign, right sign)]).
_JOINTS = {
    "root": ("ZXY", [("rotation", 1, 1), ("tilt", -1, -1), ("list", 1, 1)]),
    "lumbar": ("XYZ", [("flexion", -1, -1), ("bending", -1, -1), ("rotation", 1, 1)]),
    "neck": ("XYZ", [("flexion", -1, -1), ("bending", -1, -1), ("rotation", 1, 1)]),
    "shoulder": ("XYZ", [("flexion", -1, -1), ("abduction", 1, -1), ("rotation", 1, -1)]),
    "elbow": ("XZ", [("flexion", -1, -1), ("pronation", 1, -1)]),
    "hip": ("XYZ", [("flexion", -1, -1), ("adduction", -1, 1), ("rotation", 1, -1)]),
    "knee": ("X", [("flexion", 1, 1)]),
    "ankle": ("XZ", [("flexion", -1, -1), ("inversion", -1, 1)]),
}
# Joints whose joint frame is the anatomical neutral frame (rest angles measured).
_NEUTRAL_JOINTS = ("shoulder", "elbow", "hip", "knee")

# Rig bone (CMU MotionBuilder names) and end giving each joint centre.
RIG_JOINTS = {
    "pelvis": ("Hips", "head"),
    "lumbar": ("LowerBack", "head"),
    "neck": ("Neck", "head"),
    "head_top": ("Head", "tail"),
    "shoulder_l": ("LeftArm", "head"),
    "shoulder_r": ("RightArm", "head"),
    "elbow_l": ("LeftForeArm", "head"),
    "elbow_r": ("RightForeArm", "head"),
    "wrist_l": ("LeftHand", "head"),
    "wrist_r": ("RightHand", "head"),
    "hip_l": ("LeftUpLeg", "head"),
    "hip_r": ("RightUpLeg", "head"),
    "knee_l": ("LeftLeg", "head"),
    "knee_r": ("RightLeg", "head"),
    "ankle_l": ("LeftFoot", "head"),
    "ankle_r": ("RightFoot", "head"),
    "toe_l": ("LeftToeBase", "head"),
    "toe_r": ("RightToeBase", "head"),
}
# Optional joints taken from the rig when its bones exist.
_RIG_OPTIONAL = {
    "hand_l": ("LeftHandFinger1", "tail"),
    "hand_r": ("RightHandFinger1", "tail"),
    "toe_tip_l": ("LeftToeBase", "tail"),
    "toe_tip_r": ("RightToeBase", "tail"),
    "clavicle_l": ("LeftShoulder", "head"),
    "clavicle_r": ("RightShoulder", "head"),
}


def _joint_kind(joint: str) -> str:
    return joint.rsplit("_", 1)[0] if joint.endswith(("_l", "_r")) else joint


def _dof_table():
    """Names, segment, sign, sequence letter and anatomical limits of the 34 DOF."""
    names, segment, sign, letter, limits = [], [], [], [], []
    for s, (seg, _, joint) in enumerate(_SEGMENTS):
        kind = _joint_kind(joint)
        right = joint.endswith("_r")
        seq, dofs = _JOINTS[kind]
        if joint == "root":
            for axis in "xyz":
                names.append(f"pelvis_t{axis}")
                segment.append(s)
                sign.append(1.0)
                letter.append("")
                limits.append((-_TRANSLATION_LIMIT_MM, _TRANSLATION_LIMIT_MM))
        for (suffix, sign_l, sign_r), axis in zip(dofs, seq):
            prefix = "pelvis" if joint == "root" else joint
            names.append(f"{prefix}_{suffix}")
            segment.append(s)
            sign.append(float(sign_r if right else sign_l))
            letter.append(axis)
            lo, hi = _LIMITS_DEG[f"{'pelvis' if joint == 'root' else kind}_{suffix}"]
            limits.append((lo * DEG, hi * DEG))
    return tuple(names), np.array(segment), np.array(sign), tuple(letter), np.array(limits)


DOF_NAMES, _DOF_SEGMENT, _DOF_SIGN, _DOF_LETTER, _ANATOMICAL_LIMITS = _dof_table()
N_DOF = len(DOF_NAMES)
N_SEGMENTS = len(SEGMENT_NAMES)


@dataclass(frozen=True, eq=False)
class Skeleton:
    """A kinematic tree of rigid segments with named degrees of freedom.

    Attributes
    ----------
    segment_names : tuple of str, (S,)
        Segments, parents before children (see the module docstring).
    segment_parents : (S,) int64
        Parent segment index, -1 for the root.
    joint_names : tuple of str, (S,)
        Joint at each segment's proximal end (``root`` for the pelvis).
    joint_sequences : tuple of str, (S,)
        Intrinsic rotation sequence of each joint (``"XYZ"``, ``"XZ"``, ``"X"``, root ``"ZXY"``).
    rest_transforms : (S, 4, 4) float64
        World-from-segment at rest (q = 0), mm.
    joint_transforms : (S, 4, 4) float64
        Parent-from-joint-frame (world-from-joint-frame for the root), mm.
    joint_residuals : (S, 3, 3) float64
        Fixed rotation from the rotated joint frame to the segment frame.
    dof_names : tuple of str, (D,)
    dof_segment : (D,) int64
        Segment each DOF moves.
    dof_signs : (D,) float64
        +1 or -1: the joint-frame axis of a rotation DOF is ``sign * axis``.
    dof_limits : (D, 2) float64
        Lower and upper limit of q, rad (mm for ``pelvis_t*``).
    rest_angles : (D,) float64, rad
        Anatomical angle of each DOF at rest: anatomical angle = q + rest_angles.
    joint_centre_names : tuple of str, (J,)
    joint_centres : (J, 3) float64, mm
        The joint centres the skeleton was built from, at rest.
    joint_centre_segment : (J,) int64
        Segment each joint centre moves with.
    """

    segment_names: tuple
    segment_parents: np.ndarray
    joint_names: tuple
    joint_sequences: tuple
    rest_transforms: np.ndarray
    joint_transforms: np.ndarray
    joint_residuals: np.ndarray
    dof_names: tuple
    dof_segment: np.ndarray
    dof_signs: np.ndarray
    dof_limits: np.ndarray
    rest_angles: np.ndarray
    joint_centre_names: tuple
    joint_centres: np.ndarray
    joint_centre_segment: np.ndarray

    def __post_init__(self):
        n_seg = len(self.segment_names)
        n_dof = len(self.dof_names)
        shapes = {
            "segment_parents": (n_seg,), "rest_transforms": (n_seg, 4, 4), "joint_transforms": (n_seg, 4, 4),
            "joint_residuals": (n_seg, 3, 3), "dof_segment": (n_dof,), "dof_signs": (n_dof,),
            "dof_limits": (n_dof, 2), "rest_angles": (n_dof,),
            "joint_centres": (len(self.joint_centre_names), 3), "joint_centre_segment": (len(self.joint_centre_names),),
        }
        for name, shape in shapes.items():
            value = np.array(getattr(self, name))
            if value.shape != shape:
                raise SkeletonError(f"Skeleton: expected {name} of shape {shape}, got {value.shape}")
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        parents = self.segment_parents
        if any(p >= s for s, p in enumerate(parents)):
            raise SkeletonError(f"Skeleton: expected every parent before its child, got segment_parents {parents.tolist()}")

    @property
    def n_segments(self) -> int:
        """S, the number of segments."""
        return len(self.segment_names)

    @property
    def n_dofs(self) -> int:
        """D, the number of degrees of freedom."""
        return len(self.dof_names)

    def dof_index(self, name: str) -> int:
        """Index of a DOF by name.

        Examples
        --------
        >>> skeleton = build_skeleton(demo_joint_centres())
        >>> skeleton.dof_index("knee_l_flexion")
        28
        """
        try:
            return self.dof_names.index(name)
        except ValueError:
            raise SkeletonError(f"dof name: expected one of {list(self.dof_names)}, got {name!r}") from None

    def segment_index(self, name: str) -> int:
        """Index of a segment by name."""
        try:
            return self.segment_names.index(name)
        except ValueError:
            raise SkeletonError(f"segment name: expected one of {list(self.segment_names)}, got {name!r}") from None

    def anatomical_limits(self) -> np.ndarray:
        """(D, 2) float64: the limits as anatomical angles (``dof_limits + rest_angles``)."""
        return self.dof_limits + self.rest_angles[:, None]


# --------------------------------------------------------------------------- construction


def _unit(v, what):
    n = np.linalg.norm(v)
    if not n > 1e-9:
        raise SkeletonError(f"joint centres: expected distinct points for {what}, got a zero-length bone")
    return v / n


def _orthogonal(ref, z):
    """``ref`` made perpendicular to the unit vector ``z`` (None if nearly parallel)."""
    v = ref - np.dot(ref, z) * z
    n = np.linalg.norm(v)
    return v / n if n > 0.2 * np.linalg.norm(ref) else None


def _frame_from_zy(z, y_refs):
    for ref in y_refs:
        y = _orthogonal(ref, z)
        if y is not None:
            x = np.cross(y, z)
            return np.column_stack([x, y, z])
    raise SkeletonError("joint centres: expected bones not all parallel, got degenerate geometry")  # pragma: no cover


def _frame_from_zx(z, x_ref):
    x = _orthogonal(x_ref, z)
    if x is None:
        return None
    return np.column_stack([x, np.cross(z, x), z])


def _arm_frames(shoulder, elbow, wrist, anterior, up, hinge, side):
    z_u = _unit(elbow - shoulder, f"upperarm_{side}")
    z_f = _unit(wrist - elbow, f"forearm_{side}")
    a_u = _frame_from_zy(z_u, [anterior, up])
    a_f = _frame_from_zy(z_f, [anterior, up])
    if hinge is not None:
        axis = np.asarray(hinge, dtype=np.float64)
    else:
        axis = np.cross(z_f, z_u)
        if np.linalg.norm(axis) < np.sin(10 * DEG):
            return a_u, a_f  # straight arm: the anterior rule
        if np.dot(axis, a_u[:, 0]) < 0:
            axis = -axis
    frames = [_frame_from_zx(z_u, axis), _frame_from_zx(z_f, axis)]
    return (frames[0] if frames[0] is not None else a_u), (frames[1] if frames[1] is not None else a_f)


def _leg_frames(hip, knee, ankle, anterior, up, hinge, side):
    z_t = _unit(knee - hip, f"thigh_{side}")
    z_s = _unit(ankle - knee, f"shank_{side}")
    frames = [_frame_from_zy(z_t, [anterior, up]), _frame_from_zy(z_s, [anterior, up])]
    if hinge is not None:
        for i, z in enumerate((z_t, z_s)):
            f = _frame_from_zx(z, np.asarray(hinge, dtype=np.float64))
            if f is not None:
                frames[i] = f
    return frames


def _decompose(seq, signs, matrices):
    """Joint angles (N, n) of rotations (N, 3, 3) for an intrinsic sequence of n <= 3 axes.

    With fewer than 3 axes the rotation is projected: decomposed with the
    missing axes inserted (second place for two axes, after for one) and those
    angles dropped.
    """
    missing = [a for a in "XYZ" if a not in seq]
    if len(seq) == 3:
        full, keep = seq, [0, 1, 2]
    elif len(seq) == 2:
        full, keep = seq[0] + missing[0] + seq[1], [0, 2]
    else:
        full, keep = seq + "".join(missing), [0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gimbal lock is harmless here
        angles = Rotation.from_matrix(matrices).as_euler(full)
    return angles[:, keep] / np.asarray(signs)


def build_skeleton(joint_centres: dict, *, hinge_axes: dict | None = None) -> Skeleton:
    """Build the 34-DOF skeleton from joint centres (mm, Z up, body facing -Y).

    Parameters
    ----------
    joint_centres : dict of str to (3,) float, mm
        Must hold ``pelvis, lumbar, neck, head_top, shoulder_l/r, elbow_l/r,
        wrist_l/r, hip_l/r, knee_l/r, ankle_l/r, toe_l/r`` (``REQUIRED_JOINTS``);
        other names are kept as extra joint centres.
    hinge_axes : dict of str to (3,) float, optional
        World flexion axis for ``elbow_l/r`` or ``knee_l/r`` (the x axis of the
        two segments at the joint); by default the elbow's is the normal of the
        plane of the arm's bones, the knee's the anterior rule.

    Returns
    -------
    Skeleton

    Raises
    ------
    SkeletonError
        Joint centres are missing, not finite 3-vectors, or coincide.

    Examples
    --------
    >>> skeleton = build_skeleton(demo_joint_centres())
    >>> skeleton.n_segments, skeleton.n_dofs
    (13, 34)
    >>> skeleton.rest_transforms[skeleton.segment_index("thigh_l")][:3, 2].round(1).tolist()
    [0.0, -0.0, -1.0]
    """
    if not isinstance(joint_centres, dict):
        raise SkeletonError(f"joint_centres: expected a dict name -> (3,) mm, got {type(joint_centres).__name__}")
    missing = [n for n in REQUIRED_JOINTS if n not in joint_centres]
    if missing:
        raise SkeletonError(f"joint_centres: expected the joints {list(REQUIRED_JOINTS)}, missing {missing}")
    jc = {}
    for name, value in joint_centres.items():
        v = np.asarray(value, dtype=np.float64)
        if v.shape != (3,) or not np.all(np.isfinite(v)):
            raise SkeletonError(f"joint_centres[{name!r}]: expected 3 finite numbers (mm), got {np.asarray(value).tolist()!r}")
        jc[str(name)] = v
    hinge_axes = dict(hinge_axes or {})
    unknown = [k for k in hinge_axes if k not in ("elbow_l", "elbow_r", "knee_l", "knee_r")]
    if unknown:
        raise SkeletonError(f"hinge_axes: expected keys among elbow_l, elbow_r, knee_l, knee_r, got {unknown}")

    # Pelvis frame from the hip axis and the trunk's upward line.
    x_p = _unit(jc["hip_r"] - jc["hip_l"], "the hip axis")
    z_p = _orthogonal(jc["neck"] - jc["pelvis"], x_p)
    if z_p is None:
        raise SkeletonError("joint_centres: expected the neck above the pelvis, got it on the hip axis")
    pelvis = np.column_stack([x_p, np.cross(z_p, x_p), z_p])
    anterior, up = pelvis[:, 1], pelvis[:, 2]
    frames = {"pelvis": pelvis}
    frames["thorax"] = _frame_from_zy(_unit(jc["neck"] - jc["lumbar"], "thorax"), [anterior, -x_p])
    frames["head"] = _frame_from_zy(_unit(jc["head_top"] - jc["neck"], "head"), [anterior, -x_p])
    for side in "lr":
        frames[f"upperarm_{side}"], frames[f"forearm_{side}"] = _arm_frames(
            jc[f"shoulder_{side}"], jc[f"elbow_{side}"], jc[f"wrist_{side}"], anterior, up, hinge_axes.get(f"elbow_{side}"), side
        )
        frames[f"thigh_{side}"], frames[f"shank_{side}"] = _leg_frames(
            jc[f"hip_{side}"], jc[f"knee_{side}"], jc[f"ankle_{side}"], anterior, up, hinge_axes.get(f"knee_{side}"), side
        )
        frames[f"foot_{side}"] = _frame_from_zy(_unit(jc[f"toe_{side}"] - jc[f"ankle_{side}"], f"foot_{side}"), [up, anterior])
    origin_joint = {"pelvis": "pelvis"} | {seg: joint for seg, _, joint in _SEGMENTS[1:]}

    names = SEGMENT_NAMES
    parents = np.array([-1 if p is None else names.index(p) for _, p, _ in _SEGMENTS], dtype=np.int64)
    rest = np.tile(np.eye(4), (N_SEGMENTS, 1, 1))
    for s, name in enumerate(names):
        rest[s, :3, :3] = frames[name]
        rest[s, :3, 3] = jc[origin_joint[name]]

    # Neutral joint frames (world rotation) and rest angles.
    world_neutral = np.column_stack([[-1.0, 0, 0], [0, -1.0, 0], [0, 0, 1.0]])
    flip = np.diag([-1.0, 1.0, -1.0])  # 180 degrees about y: z down, x mirrored
    joint_tf = np.tile(np.eye(4), (N_SEGMENTS, 1, 1))
    residual = np.tile(np.eye(3), (N_SEGMENTS, 1, 1))
    rest_angles = np.zeros(N_DOF)
    for s, (seg, _, joint) in enumerate(_SEGMENTS):
        kind = _joint_kind(joint)
        a = rest[s, :3, :3]
        if joint == "root":
            neutral = world_neutral
        elif kind in ("shoulder", "hip"):
            neutral = rest[parents[s], :3, :3] @ flip
        elif kind in ("elbow", "knee"):
            neutral = rest[parents[s], :3, :3]
        else:
            neutral = a
        rot = np.flatnonzero((_DOF_SEGMENT == s) & (np.array(_DOF_LETTER) != ""))
        seq = _JOINTS[kind][0]
        if kind in _NEUTRAL_JOINTS:
            relative = neutral.T @ a
            angles = _decompose(seq, _DOF_SIGN[rot], relative[None])[0]
            rest_angles[rot] = angles
            generated = _euler_matrices(seq, (angles * _DOF_SIGN[rot])[None])[0]
            residual[s] = generated.T @ relative
        else:
            residual[s] = neutral.T @ a
        if parents[s] < 0:
            joint_tf[s, :3, :3] = neutral
            joint_tf[s, :3, 3] = rest[s, :3, 3]
        else:
            p = rest[parents[s]]
            joint_tf[s, :3, :3] = p[:3, :3].T @ neutral
            joint_tf[s, :3, 3] = p[:3, :3].T @ (rest[s, :3, 3] - p[:3, 3])
    limits = _ANATOMICAL_LIMITS.copy()
    rotational = np.array(_DOF_LETTER) != ""
    limits[rotational] -= rest_angles[rotational, None]
    # The rest pose is always allowed, even when a body's rest angle lies outside the literature range.
    limits[:, 0] = np.minimum(limits[:, 0], 0.0)
    limits[:, 1] = np.maximum(limits[:, 1], 0.0)

    centre_names = tuple(jc)
    centre_segment = np.array([_centre_segment(n, jc[n], rest) for n in centre_names], dtype=np.int64)
    return Skeleton(
        segment_names=names,
        segment_parents=parents,
        joint_names=tuple(j for _, _, j in _SEGMENTS),
        joint_sequences=tuple(_JOINTS[_joint_kind(j)][0] for _, _, j in _SEGMENTS),
        rest_transforms=rest,
        joint_transforms=joint_tf,
        joint_residuals=residual,
        dof_names=DOF_NAMES,
        dof_segment=_DOF_SEGMENT.astype(np.int64),
        dof_signs=_DOF_SIGN.astype(np.float64),
        dof_limits=limits,
        rest_angles=rest_angles,
        joint_centre_names=centre_names,
        joint_centres=np.array([jc[n] for n in centre_names]),
        joint_centre_segment=centre_segment,
    )


# Segment each named joint centre moves with (the segment it starts, or ends for end points).
_CENTRE_SEGMENT = {
    "pelvis": "pelvis", "lumbar": "thorax", "neck": "head", "head_top": "head",
    "shoulder_l": "upperarm_l", "shoulder_r": "upperarm_r", "elbow_l": "forearm_l", "elbow_r": "forearm_r",
    "wrist_l": "forearm_l", "wrist_r": "forearm_r", "hand_l": "forearm_l", "hand_r": "forearm_r",
    "hip_l": "thigh_l", "hip_r": "thigh_r", "knee_l": "shank_l", "knee_r": "shank_r",
    "ankle_l": "foot_l", "ankle_r": "foot_r", "toe_l": "foot_l", "toe_r": "foot_r",
    "toe_tip_l": "foot_l", "toe_tip_r": "foot_r", "clavicle_l": "thorax", "clavicle_r": "thorax",
}


def _centre_segment(name, point, rest):
    if name in _CENTRE_SEGMENT:
        return SEGMENT_NAMES.index(_CENTRE_SEGMENT[name])
    # Other points: the segment whose bone (origin to child origin) is nearest.
    best, best_d = 0, np.inf
    for s in range(len(rest)):
        a = rest[s, :3, 3]
        children = [c for c, (_, p, _) in enumerate(_SEGMENTS) if p == SEGMENT_NAMES[s]]
        ends = [rest[c, :3, 3] for c in children] or [a]
        for b in ends:
            d = b - a
            t = np.clip(np.dot(point - a, d) / max(np.dot(d, d), 1e-12), 0, 1)
            dist = np.linalg.norm(point - (a + t * d))
            if dist < best_d:
                best, best_d = s, dist
    return best


def joint_centres_from_rig(bone_names, bone_heads, bone_tails) -> dict:
    """Joint centres of the skeleton from a CMU MotionBuilder-named rig (MakeHuman CMU-MB).

    Parameters
    ----------
    bone_names : (B,) str
        Rig bones (``Hips, LowerBack, Spine, Spine1, Neck, Neck1, Head,
        LeftShoulder, LeftArm, LeftForeArm, LeftHand, LeftUpLeg, LeftLeg,
        LeftFoot, LeftToeBase`` and the right side are used).
    bone_heads, bone_tails : (B, 3) float, mm
        Bone ends.

    Returns
    -------
    dict of str to (3,) float64, mm
        ``REQUIRED_JOINTS`` (``lumbar`` is the head of LowerBack, ``neck`` that
        of Neck, ``head_top`` the tail of Head), plus ``hand_l/r`` (finger tip),
        ``toe_tip_l/r`` and ``clavicle_l/r`` when the rig has those bones.

    Raises
    ------
    SkeletonError
        A needed bone is missing or the arrays do not match.

    Examples
    --------
    >>> names = ["Hips", "Head"]
    >>> joint_centres_from_rig(names, [[0, 0, 900], [0, 0, 1500]], [[0, 0, 1000], [0, 0, 1700]])  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    body_models.skeleton.SkeletonError: rig: expected the CMU MotionBuilder bones [...], missing ['LeftArm', ...
    """
    names = [str(n) for n in bone_names]
    heads = np.asarray(bone_heads, dtype=np.float64)
    tails = np.asarray(bone_tails, dtype=np.float64)
    if heads.shape != (len(names), 3) or tails.shape != (len(names), 3):
        raise SkeletonError(f"rig: expected bone_heads and bone_tails of shape ({len(names)}, 3), got {heads.shape} and {tails.shape}")
    index = {n: i for i, n in enumerate(names)}
    needed = sorted({bone for bone, _ in RIG_JOINTS.values()})
    missing = [b for b in needed if b not in index]
    if missing:
        raise SkeletonError(f"rig: expected the CMU MotionBuilder bones {needed}, missing {missing}")
    out = {}
    for joint, (bone, end) in (RIG_JOINTS | _RIG_OPTIONAL).items():
        if bone in index:
            out[joint] = (heads if end == "head" else tails)[index[bone]].copy()
    return out


def demo_joint_centres() -> dict:
    """A small synthetic standing body's joint centres (mm), for examples and tests.

    Arms hang slightly abducted with the elbows a little bent, feet point
    forward (-Y); the body is about 1.7 m tall with the soles on Z = 0.

    Returns
    -------
    dict of str to (3,) float64, mm
    """
    jc = {
        "pelvis": [0, 0, 950], "lumbar": [0, 10, 1010], "neck": [0, 0, 1450], "head_top": [0, 0, 1700],
        "hip_l": [90, 0, 900], "knee_l": [95, -10, 480], "ankle_l": [100, 0, 80], "toe_l": [105, -140, 20],
        "shoulder_l": [180, 0, 1400], "elbow_l": [240, 10, 1110], "wrist_l": [270, -60, 870],
    }
    for name in list(jc):
        if name.endswith("_l"):
            x, y, z = jc[name]
            jc[name[:-2] + "_r"] = [-x, y, z]
    return {k: np.asarray(v, dtype=np.float64) for k, v in jc.items()}


# --------------------------------------------------------------------------- kinematics


def _check_q(skeleton: Skeleton, q, what="q"):
    q = np.asarray(q, dtype=np.float64)
    single = q.ndim == 1
    if q.ndim not in (1, 2) or q.shape[-1] != skeleton.n_dofs:
        raise SkeletonError(f"{what}: expected shape (T, {skeleton.n_dofs}) or ({skeleton.n_dofs},), got {q.shape}")
    return (q[None] if single else q), single


def _joint_rotations(skeleton: Skeleton, q: np.ndarray, s: int) -> np.ndarray:
    """Rotation (T, 3, 3) of segment s's joint for joint angles q (T, D)."""
    rot = np.flatnonzero((skeleton.dof_segment == s) & _rotational_mask(skeleton))
    angles = (q[:, rot] + skeleton.rest_angles[rot]) * skeleton.dof_signs[rot]
    return _euler_matrices(skeleton.joint_sequences[s], angles)


def _euler_matrices(seq: str, angles: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) of intrinsic Euler angles (N, len(seq))."""
    angles = np.asarray(angles, dtype=np.float64)
    return Rotation.from_euler(seq, angles).as_matrix().reshape(len(angles), 3, 3)


def _rotational_mask(skeleton: Skeleton) -> np.ndarray:
    return np.array([n not in _TRANSLATION_DOFS for n in skeleton.dof_names])


def forward_kinematics(skeleton: Skeleton, q) -> np.ndarray:
    """World-from-segment transforms for joint angles.

    Parameters
    ----------
    skeleton : Skeleton
    q : (T, D) or (D,) float
        Root translation (mm) and rotations then joint angles (rad), in the
        order of ``skeleton.dof_names``; q = 0 is the rest pose.

    Returns
    -------
    (T, S, 4, 4) or (S, 4, 4) float64
        World-from-segment transforms, mm.

    Raises
    ------
    SkeletonError
        q has the wrong shape.

    Examples
    --------
    >>> skeleton = build_skeleton(demo_joint_centres())
    >>> bool(np.allclose(forward_kinematics(skeleton, np.zeros(34)), skeleton.rest_transforms))
    True
    >>> q = np.zeros(34); q[skeleton.dof_index("knee_l_flexion")] = np.pi / 2
    >>> shank = forward_kinematics(skeleton, q)[skeleton.segment_index("shank_l")]
    >>> shank[:3, 2].round(1).tolist()  # the shank now points backwards (+Y)
    [0.0, 1.0, 0.0]
    """
    q, single = _check_q(skeleton, q)
    n = len(q)
    out = np.zeros((n, skeleton.n_segments, 4, 4))
    out[..., 3, 3] = 1.0
    translation = np.flatnonzero(~_rotational_mask(skeleton))
    for s in range(skeleton.n_segments):
        joint = skeleton.joint_transforms[s]
        local = joint[:3, :3] @ _joint_rotations(skeleton, q, s) @ skeleton.joint_residuals[s]
        p = skeleton.segment_parents[s]
        if p < 0:
            out[:, s, :3, :3] = local
            out[:, s, :3, 3] = joint[:3, 3] + q[:, translation]
        else:
            parent = out[:, p]
            out[:, s, :3, :3] = parent[:, :3, :3] @ local
            out[:, s, :3, 3] = parent[:, :3, :3] @ joint[:3, 3] + parent[:, :3, 3]
    return out[0] if single else out


def transforms_to_q(skeleton: Skeleton, transforms, *, choose_within_limits: bool = True) -> np.ndarray:
    """Joint angles whose forward kinematics best match given segment orientations.

    The root translation comes from the pelvis origin; every joint's rotation
    is the relative rotation of its segment and its parent, decomposed in the
    joint's sequence (projected onto the joint's DOF for joints with fewer
    than 3). Positions of the other segments are not used.

    Parameters
    ----------
    skeleton : Skeleton
    transforms : (T, S, 4, 4) or (S, 4, 4) float
        World-from-segment (only the pelvis translation and the rotations are used).
    choose_within_limits : bool, keyword-only
        For 3-DOF joints pick, of the two equivalent Euler solutions, the one
        closer to the joint limits (default True).

    Returns
    -------
    (T, D) or (D,) float64
        Not clipped to the limits.

    Examples
    --------
    >>> skeleton = build_skeleton(demo_joint_centres())
    >>> q = np.zeros(34); q[skeleton.dof_index("hip_r_flexion")] = 0.5
    >>> round(float(transforms_to_q(skeleton, forward_kinematics(skeleton, q))[skeleton.dof_index("hip_r_flexion")]), 6)
    0.5
    """
    x = np.asarray(transforms, dtype=np.float64)
    single = x.ndim == 3
    if single:
        x = x[None]
    if x.ndim != 4 or x.shape[1:] != (skeleton.n_segments, 4, 4):
        raise SkeletonError(f"transforms: expected shape (T, {skeleton.n_segments}, 4, 4), got {np.asarray(transforms).shape}")
    n = len(x)
    q = np.zeros((n, skeleton.n_dofs))
    rotational = _rotational_mask(skeleton)
    q[:, ~rotational] = x[:, 0, :3, 3] - skeleton.joint_transforms[0, :3, 3]
    for s in range(skeleton.n_segments):
        p = skeleton.segment_parents[s]
        local = x[:, s, :3, :3] if p < 0 else np.swapaxes(x[:, p, :3, :3], 1, 2) @ x[:, s, :3, :3]
        joint_rot = skeleton.joint_transforms[s, :3, :3].T @ local @ skeleton.joint_residuals[s].T
        rot = np.flatnonzero((skeleton.dof_segment == s) & rotational)
        seq = skeleton.joint_sequences[s]
        angles = _decompose(seq, skeleton.dof_signs[rot], joint_rot)
        if len(seq) == 3 and choose_within_limits:
            signed = angles * skeleton.dof_signs[rot]
            alt = signed + np.array([np.pi, 0.0, np.pi])
            alt[:, 1] = np.pi - signed[:, 1]
            alt = (alt + np.pi) % (2 * np.pi) - np.pi
            alt /= skeleton.dof_signs[rot]
            lo, hi = skeleton.dof_limits[rot, 0] + skeleton.rest_angles[rot], skeleton.dof_limits[rot, 1] + skeleton.rest_angles[rot]
            def violation(a):
                return (np.maximum(lo - a, 0) + np.maximum(a - hi, 0)).sum(axis=1)
            use_alt = violation(alt) < violation(angles) - 1e-12
            angles = np.where(use_alt[:, None], alt, angles)
        q[:, rot] = angles - skeleton.rest_angles[rot]
    return q[0] if single else q


def clip_to_limits(skeleton: Skeleton, q) -> np.ndarray:
    """Clip joint angles to ``skeleton.dof_limits``.

    Parameters
    ----------
    skeleton : Skeleton
    q : (T, D) or (D,) float

    Returns
    -------
    ndarray, same shape as q

    Examples
    --------
    >>> skeleton = build_skeleton(demo_joint_centres())
    >>> q = np.zeros(34); q[skeleton.dof_index("elbow_l_flexion")] = 10.0
    >>> bool(clip_to_limits(skeleton, q)[skeleton.dof_index("elbow_l_flexion")] < 3)
    True
    """
    q2, single = _check_q(skeleton, q)
    out = np.clip(q2, skeleton.dof_limits[:, 0], skeleton.dof_limits[:, 1])
    return out[0] if single else out


def joint_positions(skeleton: Skeleton, transforms) -> np.ndarray:
    """Posed joint centres.

    Parameters
    ----------
    skeleton : Skeleton
    transforms : (T, S, 4, 4) or (S, 4, 4) float
        From :func:`forward_kinematics`.

    Returns
    -------
    (T, J, 3) or (J, 3) float64, mm
        ``skeleton.joint_centres`` carried by their segments, in the order of
        ``skeleton.joint_centre_names``.

    Examples
    --------
    >>> skeleton = build_skeleton(demo_joint_centres())
    >>> bool(np.allclose(joint_positions(skeleton, skeleton.rest_transforms), skeleton.joint_centres))
    True
    """
    x = np.asarray(transforms, dtype=np.float64)
    if x.shape[-3:] != (skeleton.n_segments, 4, 4) or x.ndim not in (3, 4):
        raise SkeletonError(f"transforms: expected shape (T, {skeleton.n_segments}, 4, 4), got {x.shape}")
    seg = skeleton.joint_centre_segment
    rest = skeleton.rest_transforms[seg]
    local = np.einsum("jki,jk->ji", rest[:, :3, :3], skeleton.joint_centres - rest[:, :3, 3])
    posed = x[..., seg, :, :]
    return np.einsum("...jik,jk->...ji", posed[..., :3, :3], local) + posed[..., :3, 3]
