"""Descriptions of marker positions a suit maker can follow.

Each description is computed from the marker's position in its group frame
(``docs/conventions.md``: origin at the segment's proximal joint centre, z
along the bone from proximal to distal joint for limbs and upward for head,
thorax and pelvis, y anterior, x = y cross z) and, for limbs, the bone length
(proximal to distal joint centre, from the skeleton). Nothing else is assumed,
so every number can be measured on the subject from joint centres:

- limbs: ``"thigh_l: 38 % of the way from hip to knee centre, 25° anterior of
  lateral"``: the fraction along the bone axis from the proximal joint centre,
  then the direction around the axis, from the nearest of lateral, anterior,
  medial, posterior (in the rest pose of the body model; on the arms, whose
  frames take x along the elbow's flexion axis and y towards the flexor side,
  "lateral" is the side away from the trunk and "anterior" the flexor side,
  the front of the arm in the anatomical position);
- head: ``"head: front, 30 mm left of the midline, 100 mm below the top of the
  head"`` (front, back, left or right side, or top, from the direction seen
  from the frame's vertical axis);
- thorax and pelvis: ``"thorax: back, 60 mm right of the midline (spine), 120 mm
  below the neck joint centre (base of the neck)"``; the pelvis is measured
  from its frame origin, the rig's pelvis joint (a little above the hip joint
  centres).

With the bone length known (:func:`bone_lengths_mm`), the head is measured down
from the top of the head and the thorax down from the neck joint centre;
without it, both up from their frame origin.

Directions are the subject's: left is the subject's left. In every group frame
x points to the subject's left on the legs and on the left arm's lateral side,
and to the subject's right on head, thorax and pelvis (x = y cross z with z up);
for limbs the lateral direction is +x on ``_l`` groups and -x on ``_r`` groups.

Examples
--------
>>> describe_marker("thigh_l", [60.0, 0.0, 152.0], bone_length_mm=400.0)
'thigh_l: 38 % of the way from hip to knee centre, lateral'
>>> describe_marker("shank_r", [-69.3, 40.0, 100.0], bone_length_mm=400.0)
'shank_r: 25 % of the way from knee to ankle centre, 30° anterior of lateral'
"""
from __future__ import annotations

import logging
import math
import re
from typing import Sequence

import numpy as np

from layoutopt.errors import LayoutoptError

__all__ = [
    "DescribeError",
    "bone_lengths_mm",
    "describe_layout_markers",
    "describe_marker",
]

_log = logging.getLogger(__name__)

# Limb segment kind -> (proximal joint, distal joint), as a suit maker names them.
_LIMB_JOINTS = {
    "upperarm": ("shoulder", "elbow"),
    "forearm": ("elbow", "wrist"),
    "thigh": ("hip", "knee"),
    "shank": ("knee", "ankle"),
}
# Trunk segment kind -> (the frame origin, the distal end of its bone or None).
_TRUNK_JOINTS = {
    "head": ("neck joint centre", "top of the head"),
    "thorax": ("lumbar joint centre", "neck joint centre (base of the neck)"),
    "pelvis": ("pelvis joint centre", None),
}
_HEAD_TOP_RATIO = 0.35
_MIN_BONE_MM = 1.0
_CARDINALS = ("lateral", "anterior", "medial", "posterior")


class DescribeError(LayoutoptError):
    """Arguments of a description are malformed."""


def _split_group(group: str) -> tuple[str, str | None]:
    m = re.fullmatch(r"(.+)_([lr])", group)
    return (m.group(1), m.group(2)) if m else (group, None)


def _position(position_mm) -> np.ndarray:
    p = np.asarray(position_mm, dtype=np.float64)
    if p.shape != (3,) or not np.isfinite(p).all():
        raise DescribeError(f"position_mm: expected 3 finite numbers (mm), got {np.asarray(position_mm).tolist()!r}")
    return p


def _around_axis(angle_deg: float) -> str:
    """Words for an angle around a limb: 0 lateral, 90 anterior, 180 medial, 270 posterior."""
    a = angle_deg % 360.0
    k = int(math.floor((a + 45.0) / 90.0)) % 4
    offset = a - 90.0 * k
    if offset > 180.0:
        offset -= 360.0
    deg = int(round(abs(offset)))
    if deg == 0:
        return _CARDINALS[k]
    towards = _CARDINALS[(k + 1) % 4] if offset > 0 else _CARDINALS[(k - 1) % 4]
    return f"{deg}° {towards} of {_CARDINALS[k]}"


def _mm(x: float) -> int:
    return int(round(abs(x)))


def describe_marker(group: str, position_mm, *, bone_length_mm: float | None = None,
                    side: str | None = None) -> str:
    """Where a marker goes, in words a suit maker can follow.

    Parameters
    ----------
    group : str
        Group name (``head``, ``thorax``, ``pelvis``, ``upperarm_l`` ...
        ``shank_r``; other names get a plain group-frame description).
    position_mm : (3,) float, mm
        The marker in its group's frame.
    bone_length_mm : float, mm, optional
        Proximal to distal joint centre (limbs), or origin to top joint (thorax,
        pelvis). Without it limbs are described in mm from the proximal joint.
    side : {'l', 'r'}, optional
        The subject's side of a limb; default from the ``_l`` / ``_r`` suffix.

    Returns
    -------
    str

    Examples
    --------
    >>> describe_marker("upperarm_l", [0.0, -30.0, 100.0])
    'upperarm_l: 100 mm from the shoulder centre towards the elbow, posterior'
    >>> describe_marker("head", [-30.0, 90.0, 150.0])
    'head: front, 30 mm left of the midline, 150 mm above the neck joint centre'
    >>> describe_marker("thorax", [60.0, -100.0, 300.0], bone_length_mm=420.0)
    'thorax: back, 60 mm right of the midline (spine), 120 mm below the neck joint centre (base of the neck)'
    """
    if not isinstance(group, str) or not group:
        raise DescribeError(f"group: expected a group name, got {group!r}")
    p = _position(position_mm)
    if bone_length_mm is not None and not (math.isfinite(bone_length_mm) and bone_length_mm > 0):
        bone_length_mm = None
    base, suffix = _split_group(group)
    if side is None:
        side = suffix
    if side not in (None, "l", "r"):
        raise DescribeError(f"side: expected 'l', 'r' or None, got {side!r}")
    x, y, z = (float(v) for v in p)
    if base in _LIMB_JOINTS and side is not None:
        proximal, distal = _LIMB_JOINTS[base]
        lateral = x if side == "l" else -x
        if math.hypot(lateral, y) < 1e-9:
            around = "on the bone axis"
        else:
            around = _around_axis(math.degrees(math.atan2(y, lateral)))
        if bone_length_mm is None:
            along = f"{_mm(z)} mm from the {proximal} centre " + (
                f"towards the {distal}" if z >= 0 else f"away from the {distal}")
        else:
            along = f"{int(round(100.0 * z / bone_length_mm))} % of the way from {proximal} to {distal} centre"
        return f"{group}: {along}, {around}"
    if base in _TRUNK_JOINTS:
        origin, top = _TRUNK_JOINTS[base]
        left = -x  # x points to the subject's right on head, thorax and pelvis
        azimuth = math.degrees(math.atan2(left, y))  # 0 front, +90 subject's left
        horizontal = math.hypot(x, y)
        if base == "head" and horizontal < _HEAD_TOP_RATIO * z:  # steeper than about 70° up from the origin
            region = "top"
        elif abs(azimuth) <= 45.0:
            region = "front"
        elif abs(azimuth) >= 135.0:
            region = "back"
        else:
            region = "left side" if azimuth > 0 else "right side"
        if region in ("left side", "right side"):
            across = f"{_mm(y)} mm {'in front of' if y >= 0 else 'behind'} the mid-coronal plane"
        elif _mm(left) == 0:
            across = "on the midline"
        else:
            across = f"{_mm(left)} mm {'left' if left > 0 else 'right'} of the midline"
            if region == "back" and base != "head":
                across += " (spine)"
        if top is not None and bone_length_mm is not None:
            below = bone_length_mm - z
            height = f"{_mm(below)} mm {'below' if below >= 0 else 'above'} the {top}"
        else:
            height = f"{_mm(z)} mm {'above' if z >= 0 else 'below'} the {origin}"
        return f"{group}: {region}, {across}, {height}"
    return f"{group}: x {x:.0f} mm, y {y:.0f} mm, z {z:.0f} mm in the group frame"


def bone_lengths_mm(skeleton, group_names: Sequence[str]) -> np.ndarray:
    """Length of each group's bone: proximal joint to the next joint along z.

    The distal joint is the rest origin of the child segment lying farthest
    along the group frame's z axis (shank for the thigh, head for the thorax,
    thorax for the pelvis); for a segment without such a child, the nearest
    joint centre of the segment itself beyond its origin along z
    (``Skeleton.joint_centres`` with ``joint_centre_segment``: the wrist for
    the forearm, the top of the head for the head). The length is that joint's
    z coordinate in the group frame, i.e. the bone axis length.

    Parameters
    ----------
    skeleton : body_models.skeleton.Skeleton
        Needs ``segment_names (S,)``, ``segment_parents (S,)`` (parent index,
        -1 for the root) and ``rest_transforms (S, 4, 4)`` world-from-segment;
        optionally ``joint_centres (J, 3)`` mm and ``joint_centre_segment (J,)``.
    group_names : (G,) str

    Returns
    -------
    (G,) float64, mm
        NaN for a group that is no segment or has no joint along its axis.
    """
    names = [str(s) for s in skeleton.segment_names]
    parents = [(-1 if p is None else (names.index(str(p)) if isinstance(p, (str, np.str_)) else int(p)))
               for p in skeleton.segment_parents]
    rest = np.asarray(skeleton.rest_transforms, dtype=np.float64)
    joints = getattr(skeleton, "joint_centres", None)
    joint_segment = getattr(skeleton, "joint_centre_segment", None)
    if joints is not None and joint_segment is not None:
        joints = np.asarray(joints, dtype=np.float64).reshape(-1, 3)
        joint_segment = np.asarray(joint_segment, dtype=np.int64)
    else:
        joints = None
    out = np.full(len(group_names), np.nan)
    for gi, g in enumerate(group_names):
        if g not in names:
            continue
        s = names.index(g)
        inverse_r, origin = rest[s, :3, :3].T, rest[s, :3, 3]
        best = np.nan
        for c, parent in enumerate(parents):
            if parent != s:
                continue
            z = float((inverse_r @ (rest[c, :3, 3] - origin))[2])
            if z > 0 and not z <= best:
                best = z
        if np.isnan(best) and joints is not None:
            z = (joints[joint_segment == s] - origin) @ inverse_r.T
            z = z[:, 2][z[:, 2] > _MIN_BONE_MM]
            if z.size:
                best = float(z.min())
        out[gi] = best
    return out


def describe_layout_markers(group_names: Sequence[str], marker_group, positions, *,
                            skeleton=None) -> tuple[str, ...]:
    """Descriptions of every marker of a layout.

    Parameters
    ----------
    group_names : (G,) str
    marker_group : (M,) int
        Group index of each marker.
    positions : (M, 3) float, mm
        Markers in their group frames.
    skeleton : body_models.skeleton.Skeleton, optional
        Gives the bone lengths (:func:`bone_lengths_mm`); without it limbs are
        described in mm from the proximal joint.

    Returns
    -------
    (M,) tuple of str

    Examples
    --------
    >>> describe_layout_markers(["thigh_r"], [0], [[-50.0, -50.0, 80.0]])
    ('thigh_r: 80 mm from the hip centre towards the knee, 45° posterior of lateral',)
    """
    group_names = [str(g) for g in group_names]
    mg = np.asarray(marker_group, dtype=np.int64)
    p = np.asarray(positions, dtype=np.float64)
    if p.shape != (len(mg), 3):
        raise DescribeError(f"positions: expected shape ({len(mg)}, 3), got {p.shape}")
    if len(mg) and (mg.min() < 0 or mg.max() >= len(group_names)):
        raise DescribeError(f"marker_group: expected indices in 0..{len(group_names) - 1}, got {mg.tolist()}")
    lengths = bone_lengths_mm(skeleton, group_names) if skeleton is not None else np.full(len(group_names), np.nan)
    return tuple(
        describe_marker(group_names[g], p[i], bone_length_mm=None if np.isnan(lengths[g]) else float(lengths[g]))
        for i, g in enumerate(mg.tolist())
    )
