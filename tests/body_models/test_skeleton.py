"""The 34-DOF skeleton: construction, frames, sign conventions and forward-kinematics laws."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from body_models.mesh import default_body_arrays
from body_models.skeleton import (
    DOF_NAMES,
    REQUIRED_JOINTS,
    SEGMENT_NAMES,
    SkeletonError,
    build_skeleton,
    clip_to_limits,
    demo_joint_centres,
    forward_kinematics,
    joint_centres_from_rig,
    joint_positions,
    transforms_to_q,
)

DEG = np.pi / 180


@pytest.fixture(scope="module")
def default_skeleton():
    data = default_body_arrays()
    return build_skeleton(joint_centres_from_rig(data["bone_names"], data["bone_heads"], data["bone_tails"]))


@pytest.fixture(scope="module")
def demo_skeleton():
    return build_skeleton(demo_joint_centres())


def random_q(skeleton, seed, n=1):
    """Random poses uniformly within the limits (root translation within +-2 m)."""
    rng = np.random.default_rng(seed)
    lo, hi = skeleton.dof_limits[:, 0].copy(), skeleton.dof_limits[:, 1].copy()
    lo[:3], hi[:3] = -2000, 2000
    return rng.uniform(lo, hi, size=(n, skeleton.n_dofs))


def test_segments_dofs_and_names(default_skeleton):
    s = default_skeleton
    assert s.segment_names == SEGMENT_NAMES
    assert len(s.segment_names) == 13 and s.n_dofs == 34 == len(DOF_NAMES)
    assert s.dof_names[:6] == ("pelvis_tx", "pelvis_ty", "pelvis_tz", "pelvis_rotation", "pelvis_tilt", "pelvis_list")
    assert {"hip_l_flexion", "hip_l_adduction", "hip_l_rotation", "knee_l_flexion", "ankle_r_inversion", "elbow_r_pronation"} <= set(s.dof_names)
    parents = {name: (s.segment_names[p] if p >= 0 else None) for name, p in zip(s.segment_names, s.segment_parents)}
    assert parents == {
        "pelvis": None, "thorax": "pelvis", "head": "thorax", "upperarm_l": "thorax", "upperarm_r": "thorax",
        "forearm_l": "upperarm_l", "forearm_r": "upperarm_r", "thigh_l": "pelvis", "thigh_r": "pelvis",
        "shank_l": "thigh_l", "shank_r": "thigh_r", "foot_l": "shank_l", "foot_r": "shank_r",
    }  # fmt: skip
    # DOF per joint: free root 6, lumbar 3, neck 3, shoulders 3+3, elbows 2+2, hips 3+3, knees 1+1, ankles 2+2.
    counts = np.bincount(s.dof_segment, minlength=13).tolist()
    assert counts == [6, 3, 3, 3, 3, 2, 2, 3, 3, 1, 1, 2, 2]
    assert s.dof_index("knee_r_flexion") == s.dof_names.index("knee_r_flexion")


def test_rest_frames_follow_the_conventions(default_skeleton):
    s = default_skeleton
    rest = s.rest_transforms
    centres = dict(zip(s.joint_centre_names, s.joint_centres))
    for seg, (a, b) in {"thigh_l": ("hip_l", "knee_l"), "shank_r": ("knee_r", "ankle_r"), "upperarm_l": ("shoulder_l", "elbow_l"),
                        "forearm_r": ("elbow_r", "wrist_r"), "thorax": ("lumbar", "neck"), "head": ("neck", "head_top"),
                        "foot_l": ("ankle_l", "toe_l")}.items():  # fmt: skip
        x = rest[s.segment_index(seg)]
        np.testing.assert_allclose(x[:3, 3], centres[a], atol=1e-9)  # origin at the proximal joint
        direction = (centres[b] - centres[a]) / np.linalg.norm(centres[b] - centres[a])
        np.testing.assert_allclose(x[:3, 2], direction, atol=1e-9)  # z along the bone
    for seg in ("pelvis", "thorax", "head", "thigh_l", "thigh_r", "shank_l", "shank_r", "upperarm_l", "upperarm_r"):
        x = rest[s.segment_index(seg)][:3, :3]
        assert x[1, 1] < -0.6, f"{seg}: y should point anterior (-Y), got {x[:, 1]}"
        np.testing.assert_allclose(np.cross(x[:, 1], x[:, 2]), x[:, 0], atol=1e-12)  # x = y cross z
    assert rest[s.segment_index("thorax")][2, 2] > 0.99 and rest[s.segment_index("thigh_l")][2, 2] < -0.98
    foot = rest[s.segment_index("foot_l")][:3, :3]
    assert foot[2, 1] > 0.9  # foot y dorsal (up)
    np.testing.assert_allclose(rest[0, :3, 3], centres["pelvis"])


def test_rest_angles_measure_the_a_pose(default_skeleton):
    s = default_skeleton
    rest = dict(zip(s.dof_names, np.degrees(s.rest_angles)))
    assert 30 < rest["shoulder_l_abduction"] < 50 and abs(rest["shoulder_l_abduction"] - rest["shoulder_r_abduction"]) < 1e-6
    assert 35 < rest["elbow_l_flexion"] < 60
    assert 0 <= rest["knee_l_flexion"] < 15
    assert rest["lumbar_flexion"] == rest["ankle_l_flexion"] == rest["pelvis_tilt"] == 0.0
    anatomical = np.degrees(s.anatomical_limits())
    np.testing.assert_allclose(anatomical[s.dof_index("elbow_l_flexion")], [0, 150], atol=1e-9)
    np.testing.assert_allclose(anatomical[s.dof_index("knee_r_flexion")], [0, 140], atol=1e-9)
    np.testing.assert_allclose(anatomical[s.dof_index("hip_l_flexion")], [-30, 120], atol=1e-9)
    np.testing.assert_allclose(anatomical[s.dof_index("ankle_l_flexion")], [-50, 30], atol=1e-9)
    assert np.all(s.dof_limits[:, 0] <= 0) and np.all(s.dof_limits[:, 1] >= 0)  # the rest pose is allowed


@pytest.mark.parametrize("which", ["default_skeleton", "demo_skeleton"])
def test_rest_pose_at_zero(which, request):
    s = request.getfixturevalue(which)
    np.testing.assert_allclose(forward_kinematics(s, np.zeros(34)), s.rest_transforms, atol=1e-9)
    np.testing.assert_allclose(forward_kinematics(s, np.zeros((3, 34))), np.broadcast_to(s.rest_transforms, (3, 13, 4, 4)), atol=1e-9)
    np.testing.assert_allclose(joint_positions(s, s.rest_transforms), s.joint_centres, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_transforms_are_rigid_and_bones_keep_their_length(default_skeleton, seed):
    s = default_skeleton
    q = random_q(s, seed, n=5)
    x = forward_kinematics(s, q)
    r = x[..., :3, :3]
    np.testing.assert_allclose(r @ np.swapaxes(r, -1, -2), np.broadcast_to(np.eye(3), r.shape), atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-9)
    np.testing.assert_allclose(x[..., 3, :], np.broadcast_to([0, 0, 0, 1.0], x[..., 3, :].shape))
    # Bone lengths (joint centre to joint centre) are those of the rest pose.
    names = list(s.joint_centre_names)
    posed = joint_positions(s, x)
    for a, b in [("hip_l", "knee_l"), ("knee_r", "ankle_r"), ("ankle_l", "toe_l"), ("shoulder_r", "elbow_r"),
                 ("elbow_l", "wrist_l"), ("lumbar", "neck"), ("neck", "head_top"), ("hip_l", "hip_r"), ("shoulder_l", "shoulder_r")]:  # fmt: skip
        ia, ib = names.index(a), names.index(b)
        rest_length = np.linalg.norm(s.joint_centres[ia] - s.joint_centres[ib])
        np.testing.assert_allclose(np.linalg.norm(posed[:, ia] - posed[:, ib], axis=1), rest_length, rtol=1e-9)
    # Each child's origin stays at its rest offset in its parent's frame.
    for c, p in enumerate(s.segment_parents):
        if p >= 0:
            local = np.einsum("tji,tj->ti", x[:, p, :3, :3], x[:, c, :3, 3] - x[:, p, :3, 3])
            np.testing.assert_allclose(local, np.broadcast_to(s.joint_transforms[c, :3, 3], local.shape), atol=1e-6)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_transforms_to_q_inverts_forward_kinematics(default_skeleton, seed):
    s = default_skeleton
    q = random_q(s, seed, n=4)
    x = forward_kinematics(s, q)
    q2 = transforms_to_q(s, x)
    np.testing.assert_allclose(forward_kinematics(s, q2), x, atol=1e-6)
    # Joints with fewer than 3 DOF have a unique decomposition.
    for name in ("knee_l_flexion", "elbow_r_flexion", "elbow_l_pronation", "ankle_r_flexion", "ankle_l_inversion"):
        i = s.dof_index(name)
        np.testing.assert_allclose(q2[:, i], q[:, i], atol=1e-7)


def test_forward_kinematics_is_vectorised_over_frames(demo_skeleton):
    q = random_q(demo_skeleton, 3, n=6)
    batch = forward_kinematics(demo_skeleton, q)
    assert batch.shape == (6, 13, 4, 4)
    for t in range(6):
        np.testing.assert_allclose(batch[t], forward_kinematics(demo_skeleton, q[t]), atol=1e-12)


def _posed(s, **angles):
    q = np.zeros(34)
    for name, value in angles.items():
        q[s.dof_index(name)] = value
    return dict(zip(s.joint_centre_names, joint_positions(s, forward_kinematics(s, q))))


def test_positive_angles_are_the_named_motions(default_skeleton):
    s = default_skeleton
    rest = dict(zip(s.joint_centre_names, s.joint_centres))
    d = 30 * DEG
    assert _posed(s, hip_l_flexion=d)["knee_l"][1] < rest["knee_l"][1] - 100  # knee forward (-Y)
    assert _posed(s, hip_r_flexion=d)["knee_r"][1] < rest["knee_r"][1] - 100
    assert _posed(s, knee_l_flexion=d)["ankle_l"][1] > rest["ankle_l"][1] + 100  # ankle backwards
    assert _posed(s, ankle_r_flexion=d)["toe_r"][2] > rest["toe_r"][2] + 30  # dorsiflexion lifts the toes
    assert _posed(s, hip_l_adduction=d)["knee_l"][0] < rest["knee_l"][0] - 100  # left knee towards the midline (-X)
    assert _posed(s, hip_r_adduction=d)["knee_r"][0] > rest["knee_r"][0] + 100  # right knee towards the midline (+X)
    assert _posed(s, shoulder_l_abduction=d)["elbow_l"][0] > rest["elbow_l"][0] + 50  # arm out to the left
    assert _posed(s, shoulder_r_abduction=d)["elbow_r"][0] < rest["elbow_r"][0] - 50
    assert _posed(s, shoulder_l_flexion=d)["elbow_l"][1] < rest["elbow_l"][1] - 50  # arm forward
    assert _posed(s, lumbar_flexion=d)["neck"][1] < rest["neck"][1] - 100  # trunk forward
    assert _posed(s, lumbar_bending=d)["neck"][0] > rest["neck"][0] + 100  # to the left (+X)
    assert _posed(s, neck_flexion=d)["head_top"][1] < rest["head_top"][1] - 50
    turned = _posed(s, pelvis_rotation=90 * DEG)  # turn to the left: the front (-Y) now faces +X
    foot = turned["toe_l"] - turned["ankle_l"]
    assert foot[0] > 100 and abs(foot[1]) < 30
    assert _posed(s, pelvis_tilt=d)["neck"][1] < rest["neck"][1] - 100  # anterior tilt
    elbow_flexed = _posed(s, elbow_l_flexion=d)["wrist_l"]
    forearm = s.rest_transforms[s.segment_index("forearm_l")]
    assert np.dot(elbow_flexed - rest["wrist_l"], forearm[:3, 1]) > 50  # towards the flexor side (y)
    moved = _posed(s, pelvis_tx=10.0, pelvis_ty=-20.0, pelvis_tz=30.0)
    np.testing.assert_allclose(moved["head_top"] - rest["head_top"], [10, -20, 30], atol=1e-9)


def test_pronation_and_rotations_spin_about_the_bone(default_skeleton):
    s = default_skeleton
    rest = dict(zip(s.joint_centre_names, s.joint_centres))
    for name, point in (("elbow_l_pronation", "wrist_l"), ("hip_r_rotation", "knee_r"), ("shoulder_l_rotation", "elbow_l"), ("ankle_l_inversion", "toe_l")):
        np.testing.assert_allclose(_posed(s, **{name: 0.7})[point], rest[point], atol=1e-6)


def test_clip_to_limits(default_skeleton):
    s = default_skeleton
    q = np.full((2, 34), 1e6)
    clipped = clip_to_limits(s, q)
    np.testing.assert_allclose(clipped, np.broadcast_to(s.dof_limits[:, 1], (2, 34)))
    assert clip_to_limits(s, -q[0]).tolist() == s.dof_limits[:, 0].tolist()


def test_missing_joints_are_named():
    joints = demo_joint_centres()
    del joints["knee_l"], joints["toe_r"]
    with pytest.raises(SkeletonError, match=r"joint_centres: expected the joints \[.*\], missing \['knee_l', 'toe_r'\]"):
        build_skeleton(joints)
    assert "knee_l" in REQUIRED_JOINTS


def test_bad_joint_values_and_shapes(demo_skeleton):
    joints = demo_joint_centres()
    joints["elbow_r"] = [1.0, np.nan, 2.0]
    with pytest.raises(SkeletonError, match=r"joint_centres\['elbow_r'\]: expected 3 finite numbers"):
        build_skeleton(joints)
    joints = demo_joint_centres()
    joints["knee_l"] = joints["hip_l"]
    with pytest.raises(SkeletonError, match="zero-length bone"):
        build_skeleton(joints)
    with pytest.raises(SkeletonError, match=r"q: expected shape \(T, 34\) or \(34,\), got \(5, 33\)"):
        forward_kinematics(demo_skeleton, np.zeros((5, 33)))
    with pytest.raises(SkeletonError, match=r"dof name: expected one of .*, got 'knee_flexion'"):
        demo_skeleton.dof_index("knee_flexion")
    with pytest.raises(SkeletonError, match=r"hinge_axes: expected keys among .*, got \['wrist_l'\]"):
        build_skeleton(demo_joint_centres(), hinge_axes={"wrist_l": [1, 0, 0]})


def test_rig_without_the_cmu_bones_is_refused():
    with pytest.raises(SkeletonError, match=r"rig: expected the CMU MotionBuilder bones .*missing \['Head', 'Hips'"):
        joint_centres_from_rig(["root", "spine"], np.zeros((2, 3)), np.ones((2, 3)))


def test_hinge_axis_sets_the_elbow_frames(demo_skeleton):
    axis = np.array([0.0, 0.0, 1.0])
    s = build_skeleton(demo_joint_centres(), hinge_axes={"elbow_l": axis})
    x = s.rest_transforms[s.segment_index("upperarm_l")][:3, 0]
    z = s.rest_transforms[s.segment_index("upperarm_l")][:3, 2]
    expected = axis - np.dot(axis, z) * z
    np.testing.assert_allclose(x, expected / np.linalg.norm(expected), atol=1e-12)
    np.testing.assert_allclose(forward_kinematics(s, np.zeros(34)), s.rest_transforms, atol=1e-9)
