"""BVH motion files: parsing, and retargeting CMU motions onto the skeleton.

:func:`parse_bvh` reads the HIERARCHY (joints, offsets, channels with each
joint's own rotation order, end sites) and the MOTION block as they are in the
file. :func:`load_bvh` retargets a CMU motion onto a
:class:`body_models.skeleton.Skeleton`:

1. Joint names in either CMU naming are accepted: the MotionBuilder names
   (``Hips, LHipJoint, LeftUpLeg, LeftLeg, LeftFoot, LeftToeBase, LowerBack,
   Spine, Spine1, Neck, Neck1, Head, LeftShoulder, LeftArm, LeftForeArm,
   LeftHand ...``, as in the MakeHuman CMU-MB rig) and the 3dsMax names
   (``LeftHip, LeftKnee, LeftAnkle, LeftToe, lowerback, Chest, Chest2,
   lowerneck, Neck, Head, LeftCollar, LeftShoulder, LeftElbow, LeftWrist ...``).
2. Lengths are in CMU units (1 unit = 56.444 mm, ``unit_mm``), Y up and
   facing +Z; they are turned into the package's Z-up frame facing -Y
   (``(x, y, z) -> (x, -z, y)``).
3. A second skeleton is built from the file's zero pose with the same frame
   rules as ours (its elbow axes estimated from the motion, since CMU zero
   poses hold the arms out or with the humerus rotated). Each frame, every
   segment of that skeleton is carried by the global rotation of the BVH joint
   driving its bone, and its joint angles are read by
   :func:`body_models.skeleton.transforms_to_q`. Anatomical angles (``q +
   rest_angles``) are transferred, so the different rest poses (the MakeHuman
   A-pose against the BVH T-pose) cancel; joints with fewer DOF than 3 keep
   their projection (the knee its flexion only); the result is clipped to the
   joint limits.
4. The root follows the BVH hip-joint midpoint scaled by the ratio of leg
   lengths (thigh plus shank) and is lifted so the feet touch Z = 0.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from body_models.errors import BodyModelError
from body_models import skeleton as _skeleton
from body_models.motion import Motion

logger = logging.getLogger(__name__)

CMU_UNIT_MM = 56.444
"""Length of one CMU BVH unit in mm (CMU FAQ: 0.056444 m)."""

# BVH (Y up, facing +Z, left at +X) to the package frame (Z up, facing -Y).
_BVH_TO_WORLD = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])

MOTIONBUILDER_NAMES = (
    "Hips", "LHipJoint", "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase",
    "RHipJoint", "RightUpLeg", "RightLeg", "RightFoot", "RightToeBase",
    "LowerBack", "Spine", "Spine1", "Neck", "Neck1", "Head",
    "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand", "LeftFingerBase", "LeftHandIndex1", "LeftHandFinger1", "LThumb",
    "RightShoulder", "RightArm", "RightForeArm", "RightHand", "RightFingerBase", "RightHandIndex1", "RightHandFinger1", "RThumb",
)
# 3dsMax naming -> MotionBuilder naming (SOURCES.md of the shared data).
MAX_TO_MOTIONBUILDER = {
    "Hips": "Hips", "LHipJoint": "LHipJoint", "RHipJoint": "RHipJoint",
    "LeftHip": "LeftUpLeg", "LeftKnee": "LeftLeg", "LeftAnkle": "LeftFoot", "LeftToe": "LeftToeBase",
    "RightHip": "RightUpLeg", "RightKnee": "RightLeg", "RightAnkle": "RightFoot", "RightToe": "RightToeBase",
    "lowerback": "LowerBack", "Chest": "Spine", "Chest2": "Spine1", "lowerneck": "Neck", "Neck": "Neck1", "Head": "Head",
    "LeftCollar": "LeftShoulder", "LeftShoulder": "LeftArm", "LeftElbow": "LeftForeArm", "LeftWrist": "LeftHand",
    "lhand": "LeftFingerBase", "LFingers": "LeftHandIndex1", "LThumb": "LThumb",
    "RightCollar": "RightShoulder", "RightShoulder": "RightArm", "RightElbow": "RightForeArm", "RightWrist": "RightHand",
    "rhand": "RightFingerBase", "RFingers": "RightHandIndex1", "RThumb": "RThumb",
}
_MAX_ONLY = set(MAX_TO_MOTIONBUILDER) - set(MOTIONBUILDER_NAMES)

# Our joint centre -> BVH joint (MotionBuilder name) at it.
_JOINT_AT = {
    "pelvis": "Hips", "lumbar": "LowerBack", "neck": "Neck",
    "shoulder_l": "LeftArm", "shoulder_r": "RightArm", "elbow_l": "LeftForeArm", "elbow_r": "RightForeArm",
    "wrist_l": "LeftHand", "wrist_r": "RightHand", "hip_l": "LeftUpLeg", "hip_r": "RightUpLeg",
    "knee_l": "LeftLeg", "knee_r": "RightLeg", "ankle_l": "LeftFoot", "ankle_r": "RightFoot",
    "toe_l": "LeftToeBase", "toe_r": "RightToeBase",
}
# Our segment -> BVH joint whose global rotation carries it.
# CMU puts the forearm's twist (pronation) in the wrist joint (LeftHand), the
# radius having flexion only: the forearm also takes the twist of the hand
# joint about the forearm's axis (see _forearm_twist).
_SEGMENT_DRIVER = {
    "pelvis": "Hips", "thorax": "Spine1", "head": "Head",
    "upperarm_l": "LeftArm", "upperarm_r": "RightArm", "forearm_l": "LeftForeArm", "forearm_r": "RightForeArm",
    "thigh_l": "LeftUpLeg", "thigh_r": "RightUpLeg", "shank_l": "LeftLeg", "shank_r": "RightLeg",
    "foot_l": "LeftFoot", "foot_r": "RightFoot",
}
_REQUIRED = tuple(sorted(set(_JOINT_AT.values()) | set(_SEGMENT_DRIVER.values()) | {"Head"}))

_CHANNELS = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")


class BVHError(BodyModelError):
    """A BVH file is malformed or cannot be retargeted (names the file and line)."""


@dataclass(frozen=True, eq=False)
class BVHData:
    """A BVH file as written.

    Attributes
    ----------
    path : str
    joint_names : tuple of str, (J,)
        In file order (parents first).
    joint_parents : (J,) int64
        -1 for the root.
    joint_lines : (J,) int64
        Line (1-based) declaring each joint.
    offsets : (J, 3) float64, file units
    channels : tuple of tuple of str, (J,)
        Channel names of each joint, in file order.
    channel_start : (J,) int64
        Column of each joint's first channel in ``values``.
    end_sites : (J, 3) float64, file units
        Offset of the joint's End Site; NaN where it has none.
    frame_time_s : float, s
    values : (T, C) float64
        Channel values (rotations in degrees, positions in file units).
    """

    path: str
    joint_names: tuple
    joint_parents: np.ndarray
    joint_lines: np.ndarray
    offsets: np.ndarray
    channels: tuple
    channel_start: np.ndarray
    end_sites: np.ndarray
    frame_time_s: float
    values: np.ndarray

    @property
    def n_frames(self) -> int:
        """T."""
        return len(self.values)

    @property
    def rate_hz(self) -> float:
        """Frame rate, ``1 / frame_time_s``."""
        return 1.0 / self.frame_time_s

    def channel_values(self, joint: str) -> np.ndarray:
        """(T, n) float64: the values of one joint's channels, in file order."""
        try:
            j = self.joint_names.index(joint)
        except ValueError:
            raise BVHError(f"{self.path}: expected a joint among {list(self.joint_names)}, got {joint!r}") from None
        start = self.channel_start[j]
        return self.values[:, start : start + len(self.channels[j])]


class _Tokens:
    def __init__(self, path, lines, first_line=1):
        self.path = path
        self.items = [(tok, n + first_line) for n, line in enumerate(lines) for tok in line.split()]
        self.i = 0

    @property
    def line(self):
        return self.items[self.i][1] if self.i < len(self.items) else (self.items[-1][1] if self.items else 1)

    def next(self, what):
        if self.i >= len(self.items):
            raise BVHError(f"{self.path}: line {self.line}: expected {what}, got the end of the file")
        tok, line = self.items[self.i]
        self.i += 1
        return tok, line

    def expect(self, word):
        tok, line = self.next(repr(word))
        if tok != word:
            raise BVHError(f"{self.path}: line {line}: expected {word!r}, got {tok!r}")
        return line

    def number(self, what, kind=float):
        tok, line = self.next(what)
        try:
            return kind(tok), line
        except ValueError:
            raise BVHError(f"{self.path}: line {line}: expected a number for {what}, got {tok!r}") from None


def parse_bvh(path) -> BVHData:
    r"""Read a BVH file (hierarchy, channels and frames) without interpreting it.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    BVHData

    Raises
    ------
    BVHError
        Bad structure, a non-number, fewer frames or values than declared.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "one.bvh"
    >>> _ = path.write_text("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 3 Zrotation Xrotation Yrotation\n"
    ...                     " End Site\n {\n  OFFSET 0 1 0\n }\n}\nMOTION\nFrames: 1\nFrame Time: 0.01\n10 20 30\n")
    >>> data = parse_bvh(path)
    >>> data.joint_names, data.channels[0], data.values.tolist(), data.rate_hz
    (('Hips',), ('Zrotation', 'Xrotation', 'Yrotation'), [[10.0, 20.0, 30.0]], 100.0)
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise BVHError(f"{path}: expected a readable BVH file, got {exc.strerror}") from None
    lines = text.splitlines()
    motion_line = next((n for n, line in enumerate(lines) if line.strip() == "MOTION" or line.strip().startswith("MOTION")), None)
    if motion_line is None:
        raise BVHError(f"{path}: line {len(lines)}: expected a MOTION section, got none")
    tokens = _Tokens(path, lines[:motion_line])
    tokens.expect("HIERARCHY")
    names, parents, joint_lines, offsets, channels, end_sites = [], [], [], [], [], []

    def read_offset(what):
        tokens.expect("OFFSET")
        return [tokens.number(f"the OFFSET of {what}")[0] for _ in range(3)]

    def read_joint(parent):
        name, line = tokens.next("a joint name")
        index = len(names)
        names.append(name)
        parents.append(parent)
        joint_lines.append(line)
        end_sites.append([np.nan] * 3)
        tokens.expect("{")
        offsets.append(read_offset(f"joint {name!r}"))
        tok, line = tokens.next("CHANNELS")
        chans = []
        if tok == "CHANNELS":
            count, line = tokens.number(f"the CHANNELS count of joint {name!r}", int)
            for _ in range(count):
                ch, cline = tokens.next(f"a channel of joint {name!r}")
                if ch not in _CHANNELS:
                    raise BVHError(f"{path}: line {cline}: expected a channel among {list(_CHANNELS)} for joint {name!r}, got {ch!r}")
                chans.append(ch)
        else:
            tokens.i -= 1
        channels.append(tuple(chans))
        while True:
            tok, line = tokens.next(f"JOINT, End Site or '}}' in joint {name!r}")
            if tok == "}":
                return
            if tok == "JOINT":
                read_joint(index)
            elif tok == "End":
                tokens.expect("Site")
                tokens.expect("{")
                end_sites[index] = read_offset(f"the End Site of {name!r}")
                tokens.expect("}")
            else:
                raise BVHError(f"{path}: line {line}: expected JOINT, End Site or '}}' in joint {name!r}, got {tok!r}")

    tokens.expect("ROOT")
    read_joint(-1)
    if tokens.i < len(tokens.items):
        tok, line = tokens.items[tokens.i]
        raise BVHError(f"{path}: line {line}: expected MOTION after the root joint, got {tok!r}")

    # MOTION block
    head = _Tokens(path, lines[motion_line : motion_line + 3], first_line=motion_line + 1)
    head.expect("MOTION")
    tok, _ = head.next("Frames:")
    if tok == "Frames":
        head.expect(":")
    elif tok != "Frames:":
        raise BVHError(f"{path}: line {motion_line + 2}: expected 'Frames:', got {tok!r}")
    n_frames, frames_line = head.number("the number of frames", int)
    tok, _ = head.next("Frame Time:")
    if tok != "Frame":
        raise BVHError(f"{path}: line {motion_line + 3}: expected 'Frame Time:', got {tok!r}")
    head.expect("Time:")
    frame_time, time_line = head.number("the frame time")
    if not (frame_time > 0 and np.isfinite(frame_time)):
        raise BVHError(f"{path}: line {time_line}: expected a positive frame time, got {frame_time!r}")
    if n_frames < 0:
        raise BVHError(f"{path}: line {frames_line}: expected a number of frames >= 0, got {n_frames}")
    n_channels = sum(len(c) for c in channels)
    first = motion_line + 3  # index of the first frame line
    rows = [(n + 1, line.split()) for n, line in enumerate(lines[first:], start=first) if line.strip()]
    if len(rows) < n_frames:
        last = rows[-1][0] if rows else first
        raise BVHError(f"{path}: line {last}: expected {n_frames} frames (declared at line {frames_line}), got only {len(rows)}: the file is truncated")
    if len(rows) > n_frames:
        logger.warning("%s: %d frames declared, %d found; extra frames ignored", path, n_frames, len(rows))
        rows = rows[:n_frames]
    channel_start = np.cumsum([0] + [len(c) for c in channels])[:-1]
    values = np.empty((n_frames, n_channels))
    for f, (line_no, items) in enumerate(rows):
        if len(items) != n_channels:
            raise BVHError(f"{path}: line {line_no}: expected {n_channels} values in frame {f}, got {len(items)}")
        try:
            values[f] = np.array(items, dtype=np.float64)
        except ValueError:
            for c, item in enumerate(items):
                try:
                    float(item)
                except ValueError:
                    j = int(np.searchsorted(channel_start, c, side="right") - 1)
                    channel = channels[j][c - channel_start[j]]
                    raise BVHError(f"{path}: line {line_no}: expected a number for {channel} of joint {names[j]!r} in frame {f}, got {item!r}") from None
    if not np.all(np.isfinite(values)):
        bad = int(np.argwhere(~np.isfinite(values))[0, 0])
        raise BVHError(f"{path}: line {rows[bad][0]}: expected finite numbers in frame {bad}, got NaN or inf")
    return BVHData(
        path=str(path),
        joint_names=tuple(names),
        joint_parents=np.array(parents, dtype=np.int64),
        joint_lines=np.array(joint_lines, dtype=np.int64),
        offsets=np.array(offsets, dtype=np.float64).reshape(-1, 3),
        channels=tuple(channels),
        channel_start=channel_start.astype(np.int64),
        end_sites=np.array(end_sites, dtype=np.float64).reshape(-1, 3),
        frame_time_s=float(frame_time),
        values=values,
    )


def motionbuilder_names(data: BVHData) -> tuple:
    """The file's joints under their CMU MotionBuilder names.

    Raises
    ------
    BVHError
        A joint is in neither CMU naming (the message names its line).
    """
    names = data.joint_names
    use_max = any(n in _MAX_ONLY for n in names)
    known = MAX_TO_MOTIONBUILDER if use_max else {n: n for n in MOTIONBUILDER_NAMES}
    unknown = [(n, int(line)) for n, line in zip(names, data.joint_lines) if n not in known]
    if unknown:
        naming = "3dsMax" if use_max else "MotionBuilder"
        name, line = unknown[0]
        raise BVHError(
            f"{data.path}: line {line}: expected a CMU {naming} joint name ({', '.join(sorted(known))}), got unknown joint {name!r}"
            + (f" (unknown joints: {[n for n, _ in unknown]})" if len(unknown) > 1 else "")
        )
    return tuple(known[n] for n in names)


def bvh_global_pose(data: BVHData):
    """Global rotations and positions of every joint, in the BVH's own frame and units.

    Returns
    -------
    rotations : (T, J, 3, 3) float64
        World-from-joint (the zero pose is the identity for every joint).
    positions : (T, J, 3) float64, file units
    rest_positions : (J, 3) float64, file units
        Joint positions in the zero pose.
    """
    n = data.n_frames
    n_joints = len(data.joint_names)
    rotations = np.empty((n, n_joints, 3, 3))
    positions = np.empty((n, n_joints, 3))
    rest = np.empty((n_joints, 3))
    for j in range(n_joints):
        chans = data.channels[j]
        vals = data.channel_values(data.joint_names[j])
        rot_cols = [k for k, c in enumerate(chans) if c.endswith("rotation")]
        if rot_cols:
            seq = "".join(chans[k][0] for k in rot_cols)
            local = Rotation.from_euler(seq, vals[:, rot_cols], degrees=True).as_matrix().reshape(n, 3, 3)
        else:
            local = np.broadcast_to(np.eye(3), (n, 3, 3))
        translation = np.broadcast_to(data.offsets[j], (n, 3)).copy()
        for k, c in enumerate(chans):
            if c.endswith("position"):
                translation[:, "XYZ".index(c[0])] += vals[:, k]
        p = data.joint_parents[j]
        if p < 0:
            rotations[:, j] = local
            positions[:, j] = translation
            rest[j] = data.offsets[j]
        else:
            rotations[:, j] = rotations[:, p] @ local
            positions[:, j] = positions[:, p] + np.einsum("tik,tk->ti", rotations[:, p], translation)
            rest[j] = rest[p] + data.offsets[j]
    return rotations, positions, rest


def _forearm_twist(data, rotations, index, side):
    """(T, 3, 3): the hand joint's rotation about the forearm's axis (swing-twist split), BVH frame."""
    fore, hand = index[f"{side}ForeArm"], index[f"{side}Hand"]
    axis = data.offsets[hand]
    norm = np.linalg.norm(axis)
    if norm < 1e-9:
        return np.broadcast_to(np.eye(3), rotations[:, 0].shape)
    axis = axis / norm
    local = np.swapaxes(rotations[:, fore], 1, 2) @ rotations[:, hand]
    quat = Rotation.from_matrix(local).as_quat()  # (x, y, z, w)
    angle = 2.0 * np.arctan2(quat[:, :3] @ axis, quat[:, 3])
    return Rotation.from_rotvec(angle[:, None] * axis).as_matrix().reshape(-1, 3, 3)


def _elbow_axis(rotations, index, side):
    """Flexion axis of an elbow in the zero pose from the motion (BVH frame), or None."""
    upper, fore = index[f"{side}Arm"], index[f"{side}ForeArm"]
    local = np.swapaxes(rotations[:, upper], 1, 2) @ rotations[:, fore]
    rotvec = Rotation.from_matrix(local).as_rotvec()
    if len(rotvec) == 0 or np.sqrt(np.mean((rotvec**2).sum(axis=1))) < np.radians(5.0):
        return None
    axis = np.linalg.svd(rotvec, full_matrices=False)[2][0]
    if np.mean(rotvec @ axis) < 0:
        axis = -axis
    return -axis  # flexion is a rotation about -x


def load_bvh(path, skeleton, *, unit_mm: float = CMU_UNIT_MM) -> Motion:
    """Load a CMU BVH motion retargeted onto a skeleton.

    Parameters
    ----------
    path : str or Path
        A BVH file with CMU MotionBuilder or 3dsMax joint names.
    skeleton : body_models.skeleton.Skeleton
        Target skeleton (its feet on Z = 0 at rest).
    unit_mm : float, keyword-only
        Length of one file unit in mm (CMU: 56.444).

    Returns
    -------
    Motion
        Named after the file's stem, within the joint limits, at the file's frame
        rate (rounded to whole Hz when the frame time is a rounded decimal of it,
        e.g. ``.0083333`` s -> 120 Hz).

    Raises
    ------
    BVHError
        The file is malformed (see :func:`parse_bvh`), has a joint in neither
        CMU naming, or lacks a joint the retargeting needs.
    """
    data = parse_bvh(path)
    names = motionbuilder_names(data)
    index = {n: j for j, n in enumerate(names)}
    missing = [n for n in _REQUIRED if n not in index]
    if missing:
        raise BVHError(f"{data.path}: expected the joints {list(_REQUIRED)} (MotionBuilder names), missing {missing}")
    if data.n_frames == 0:
        raise BVHError(f"{data.path}: expected at least one frame, got 0")
    rotations, positions, rest = bvh_global_pose(data)
    c = _BVH_TO_WORLD
    rest_mm = rest @ c.T * unit_mm
    centres = {ours: rest_mm[index[theirs]] for ours, theirs in _JOINT_AT.items()}
    head = index["Head"]
    if np.all(np.isfinite(data.end_sites[head])):
        centres["head_top"] = rest_mm[head] + c @ data.end_sites[head] * unit_mm
    else:
        centres["head_top"] = rest_mm[head] + (rest_mm[head] - rest_mm[index["Neck"]])
    hinges = {}
    for side, tag in (("Left", "l"), ("Right", "r")):
        axis = _elbow_axis(rotations, index, side)
        if axis is not None:
            hinges[f"elbow_{tag}"] = c @ axis
    try:
        source = _skeleton.build_skeleton(centres, hinge_axes=hinges)
    except _skeleton.SkeletonError as exc:
        raise BVHError(f"{data.path}: expected a CMU body in the zero pose, got unusable joint positions: {exc}") from None

    world_rot = c @ rotations @ c.T  # (T, J, 3, 3) in the package frame
    n = data.n_frames
    transforms = np.tile(np.eye(4), (n, source.n_segments, 1, 1))
    for s, seg in enumerate(source.segment_names):
        transforms[:, s, :3, :3] = world_rot[:, index[_SEGMENT_DRIVER[seg]]] @ source.rest_transforms[s, :3, :3]
    for side, tag in (("Left", "l"), ("Right", "r")):
        s = source.segment_index(f"forearm_{tag}")
        twist = _forearm_twist(data, rotations, index, side)
        transforms[:, s, :3, :3] = world_rot[:, index[f"{side}ForeArm"]] @ (c @ twist @ c.T) @ source.rest_transforms[s, :3, :3]
    transforms[:, 0, :3, 3] = positions[:, index["Hips"]] @ c.T * unit_mm
    q = _skeleton.transforms_to_q(source, transforms)
    rotational = np.array([d not in _skeleton._TRANSLATION_DOFS for d in skeleton.dof_names])
    q[:, rotational] += (source.rest_angles - skeleton.rest_angles)[rotational]
    q = _skeleton.clip_to_limits(skeleton, q)

    # Root: the hip midpoint, scaled by the ratio of leg lengths.
    def leg_length(centres_of):
        return np.mean([np.linalg.norm(centres_of(f"hip_{s}") - centres_of(f"knee_{s}")) + np.linalg.norm(centres_of(f"knee_{s}") - centres_of(f"ankle_{s}")) for s in "lr"])

    ours = dict(zip(skeleton.joint_centre_names, skeleton.joint_centres))
    scale = leg_length(ours.get) / leg_length(centres.get)
    hips_bvh = 0.5 * (positions[:, index["LeftUpLeg"]] + positions[:, index["RightUpLeg"]]) @ c.T * unit_mm
    root_q = np.zeros_like(q)
    root = np.flatnonzero(np.asarray(skeleton.dof_segment) == 0)
    root_q[:, root] = q[:, root]
    root_q[:, ~rotational] = 0.0
    pelvis = _skeleton.forward_kinematics(skeleton, root_q)[:, 0]
    rest_pelvis = skeleton.rest_transforms[0]
    hip_mid = 0.5 * (ours["hip_l"] + ours["hip_r"])
    hip_local = rest_pelvis[:3, :3].T @ (hip_mid - rest_pelvis[:3, 3])
    origin = scale * hips_bvh - pelvis[:, :3, :3] @ hip_local
    q[:, ~rotational] = origin - rest_pelvis[:3, 3]
    q = _lift_to_floor(skeleton, q)
    q = _skeleton.clip_to_limits(skeleton, q)
    logger.info("%s: %d frames at %.1f Hz retargeted (scale %.3f)", data.path, n, data.rate_hz, scale)
    return Motion(name=Path(data.path).stem, q=q, rate_hz=_nominal_rate(data.rate_hz), dof_names=skeleton.dof_names)


def _nominal_rate(rate_hz: float) -> float:
    """The whole number of Hz a rounded frame time stands for (``.0083333`` s: 120 Hz), else the rate."""
    nearest = round(rate_hz)
    return float(nearest) if nearest > 0 and abs(rate_hz - nearest) < 1e-4 * rate_hz else float(rate_hz)


def _lift_to_floor(skeleton, q):
    """Shift the root vertically so the feet's lowest points rest on their rest height.

    The offset is one constant for the motion: the 5th percentile over frames of
    the lowest foot joint's rise above its rest height is brought to zero.
    """
    names = list(skeleton.joint_centre_names)
    contacts = [names.index(n) for n in ("ankle_l", "toe_l", "ankle_r", "toe_r")]
    points = _skeleton.joint_positions(skeleton, _skeleton.forward_kinematics(skeleton, q))[:, contacts]
    rise = (points[:, :, 2] - skeleton.joint_centres[contacts, 2]).min(axis=1)
    q = q.copy()
    q[:, skeleton.dof_index("pelvis_tz")] -= float(np.percentile(rise, 5))
    return q
