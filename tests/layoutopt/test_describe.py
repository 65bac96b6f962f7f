"""Marker descriptions for suit makers, checked on known positions."""
import math
import types

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from layoutopt.describe import DescribeError, bone_lengths_mm, describe_layout_markers, describe_marker


def around(radius, angle_deg, side):
    """Group-frame (x, y) at ``angle_deg`` from lateral towards anterior, on side 'l' or 'r'."""
    lateral = radius * math.cos(math.radians(angle_deg))
    y = radius * math.sin(math.radians(angle_deg))
    return (lateral if side == "l" else -lateral), y


@pytest.mark.parametrize("side", ["l", "r"])
def test_a_marker_38_percent_down_the_lateral_thigh(side):
    x, y = around(70.0, 0.0, side)
    text = describe_marker(f"thigh_{side}", [x, y, 0.38 * 420.0], bone_length_mm=420.0)
    assert text == f"thigh_{side}: 38 % of the way from hip to knee centre, lateral"


@pytest.mark.parametrize("angle, words", [
    (25.0, "25° anterior of lateral"),
    (-25.0, "25° posterior of lateral"),
    (90.0, "anterior"),
    (100.0, "10° medial of anterior"),
    (180.0, "medial"),
    (-150.0, "30° posterior of medial"),
    (-90.0, "posterior"),
    (-80.0, "10° lateral of posterior"),
])
@pytest.mark.parametrize("side", ["l", "r"])
def test_direction_around_the_limb(angle, words, side):
    x, y = around(50.0, angle, side)
    text = describe_marker(f"shank_{side}", [x, y, 120.0], bone_length_mm=400.0)
    assert text == f"shank_{side}: 30 % of the way from knee to ankle centre, {words}"


def test_arm_joints_and_no_length():
    assert describe_marker("upperarm_r", [-40.0, 0.0, 150.0], bone_length_mm=300.0) == \
        "upperarm_r: 50 % of the way from shoulder to elbow centre, lateral"
    assert describe_marker("forearm_l", [0.0, 30.0, 120.0]) == \
        "forearm_l: 120 mm from the elbow centre towards the wrist, anterior"
    # an explicit side overrides the name
    assert describe_marker("thigh_l", [-60.0, 0.0, 100.0], bone_length_mm=400.0, side="r").endswith("lateral")


@settings(max_examples=50, deadline=None)
@given(st.sampled_from(["upperarm", "forearm", "thigh", "shank"]),
       st.floats(-150, 150), st.floats(-150, 150), st.floats(0, 500), st.floats(200, 500))
def test_mirrored_positions_read_the_same_on_the_other_side(kind, x, y, z, length):
    left = describe_marker(f"{kind}_l", [x, y, z], bone_length_mm=length)
    right = describe_marker(f"{kind}_r", [-x, y, z], bone_length_mm=length)
    assert left.replace(f"{kind}_l", f"{kind}_r") == right


@pytest.mark.parametrize("position, expected", [
    ([-30.0, 90.0, 150.0], "head: front, 30 mm left of the midline, 150 mm above the neck joint centre"),
    ([25.0, 90.0, 150.0], "head: front, 25 mm right of the midline, 150 mm above the neck joint centre"),
    ([-80.0, 10.0, 120.0], "head: left side, 10 mm in front of the mid-coronal plane, 120 mm above the neck joint centre"),
    ([80.0, -20.0, 120.0], "head: right side, 20 mm behind the mid-coronal plane, 120 mm above the neck joint centre"),
    ([0.0, -90.0, 100.0], "head: back, on the midline, 100 mm above the neck joint centre"),
    ([10.0, 20.0, 200.0], "head: top, 10 mm right of the midline, 200 mm above the neck joint centre"),
])
def test_head_descriptions(position, expected):
    assert describe_marker("head", position) == expected


def test_head_measured_from_the_top_when_its_length_is_known():
    assert describe_marker("head", [-30.0, 90.0, 150.0], bone_length_mm=250.0) == \
        "head: front, 30 mm left of the midline, 100 mm below the top of the head"


def test_trunk_descriptions():
    assert describe_marker("thorax", [60.0, -100.0, 300.0], bone_length_mm=420.0) == \
        "thorax: back, 60 mm right of the midline (spine), 120 mm below the neck joint centre (base of the neck)"
    assert describe_marker("thorax", [-40.0, 120.0, 250.0]) == \
        "thorax: front, 40 mm left of the midline, 250 mm above the lumbar joint centre"
    assert describe_marker("pelvis", [-130.0, 20.0, -30.0]) == \
        "pelvis: left side, 20 mm in front of the mid-coronal plane, 30 mm below the pelvis joint centre"


def test_unknown_groups_get_group_frame_coordinates():
    assert describe_marker("foot_l", [10.4, -20.0, 5.0]) == "foot_l: x 10 mm, y -20 mm, z 5 mm in the group frame"


def test_bad_arguments():
    with pytest.raises(DescribeError, match=r"position_mm: expected 3 finite numbers \(mm\), got \[1.0, 2.0\]"):
        describe_marker("head", [1.0, 2.0])
    with pytest.raises(DescribeError, match=r"side: expected 'l', 'r' or None, got 'x'"):
        describe_marker("thigh_l", [1.0, 2.0, 3.0], side="x")
    with pytest.raises(DescribeError, match=r"positions: expected shape \(2, 3\), got \(1, 3\)"):
        describe_layout_markers(["head"], [0, 0], [[0.0, 0.0, 0.0]])


def fake_skeleton():
    """pelvis (root) -> thigh_l -> shank_l, with rotated frames; thigh length 400, shank 380."""
    def frame(origin, z_axis):
        z = np.asarray(z_axis, float) / np.linalg.norm(z_axis)
        y = np.array([0.0, -1.0, 0.0])
        y = y - z * (y @ z)
        y /= np.linalg.norm(y)
        x = np.cross(y, z)
        out = np.eye(4)
        out[:3, :3] = np.column_stack([x, y, z])
        out[:3, 3] = origin
        return out

    hip = np.array([90.0, 0.0, 900.0])
    knee_dir = np.array([0.05, -0.1, -1.0]) / np.linalg.norm([0.05, -0.1, -1.0])
    knee = hip + 400.0 * knee_dir
    ankle = knee + 380.0 * np.array([0.0, 0.0, -1.0])
    rest = np.stack([frame([0.0, 0.0, 950.0], [0, 0, 1]), frame(hip, knee_dir), frame(knee, [0, 0, -1]),
                     frame(ankle, [0, -1, -0.2])])
    return types.SimpleNamespace(segment_names=("pelvis", "thigh_l", "shank_l", "foot_l"),
                                 segment_parents=np.array([-1, 0, 1, 2]), rest_transforms=rest)


def test_bone_lengths_from_the_skeleton():
    lengths = bone_lengths_mm(fake_skeleton(), ["thigh_l", "shank_l", "pelvis", "head"])
    np.testing.assert_allclose(lengths[:2], [400.0, 380.0], atol=1e-9)
    assert np.isnan(lengths[2])  # the pelvis's only child (the hip) lies below its origin
    assert np.isnan(lengths[3])  # not a segment


def test_layout_descriptions_use_the_skeleton():
    texts = describe_layout_markers(["thigh_l", "shank_l"], [0, 1, 0],
                                    [[60.0, 0.0, 152.0], [0.0, 50.0, 190.0], [0.0, -60.0, 300.0]],
                                    skeleton=fake_skeleton())
    assert texts == ("thigh_l: 38 % of the way from hip to knee centre, lateral",
                     "shank_l: 50 % of the way from knee to ankle centre, anterior",
                     "thigh_l: 75 % of the way from hip to knee centre, posterior")


@pytest.fixture(scope="module")
def default_skeleton():
    from body_models.mesh import load_default_body

    return load_default_body().skeleton


def test_bone_lengths_of_the_default_skeleton_are_joint_distances(default_skeleton):
    joints = dict(zip(default_skeleton.joint_centre_names, default_skeleton.joint_centres))
    lengths = dict(zip(["thigh_l", "shank_r", "upperarm_l", "forearm_r", "head"],
                       bone_lengths_mm(default_skeleton, ["thigh_l", "shank_r", "upperarm_l", "forearm_r", "head"])))
    for group, (a, b) in {"thigh_l": ("hip_l", "knee_l"), "shank_r": ("knee_r", "ankle_r"),
                          "upperarm_l": ("shoulder_l", "elbow_l"), "forearm_r": ("elbow_r", "wrist_r"),
                          "head": ("neck", "head_top")}.items():
        assert lengths[group] == pytest.approx(np.linalg.norm(joints[b] - joints[a]), rel=1e-3), group


def test_a_skin_point_on_the_default_thigh_reads_38_percent_lateral(default_skeleton):
    from body_models.mesh import load_default_body

    mesh = load_default_body().to_trimesh()
    names = list(default_skeleton.segment_names)
    x = default_skeleton.rest_transforms[names.index("thigh_l")]
    length = bone_lengths_mm(default_skeleton, ["thigh_l"])[0]
    outside = x[:3, :3] @ [300.0, 0.0, 0.38 * length] + x[:3, 3]  # lateral of the thigh, at 38 %
    inward = -x[:3, 0]
    hits, _, _ = mesh.ray.intersects_location([outside], [inward], multiple_hits=False)
    assert len(hits) == 1
    local = x[:3, :3].T @ (hits[0] - x[:3, 3])
    text = describe_layout_markers(["thigh_l"], [0], local[None], skeleton=default_skeleton)[0]
    assert text == "thigh_l: 38 % of the way from hip to knee centre, lateral"
