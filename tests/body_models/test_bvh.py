"""BVH parsing and retargeting of CMU motions (body_models.bvh)."""
from pathlib import Path

import numpy as np
import pytest

from body_models.bvh import BVHError, bvh_global_pose, load_bvh, motionbuilder_names, parse_bvh
from body_models.mesh import default_body_arrays
from body_models.skeleton import build_skeleton, forward_kinematics, joint_centres_from_rig, joint_positions

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data"
WALK = SHARED / "cmu_bvh" / "cmu_12_01_walk.bvh"
DANCE = SHARED / "cmu_bvh" / "131_01.bvh"


def need(path):
    if not path.exists():
        pytest.skip(f"../shared/data not found: {path}")
    return path


@pytest.fixture(scope="module")
def skeleton():
    data = default_body_arrays()
    return build_skeleton(joint_centres_from_rig(data["bone_names"], data["bone_heads"], data["bone_tails"]))


@pytest.fixture(scope="module")
def walk(skeleton):
    return load_bvh(need(WALK), skeleton)


def anatomical_deg(skeleton, motion, name):
    i = skeleton.dof_index(name)
    return np.degrees(motion.q[:, i] + skeleton.rest_angles[i])


def test_parse_the_cmu_walk_header_and_known_frames():
    data = parse_bvh(need(WALK))
    assert len(data.joint_names) == 31 and data.n_frames == 524 and data.values.shape == (524, 96)
    assert data.rate_hz == pytest.approx(120.0, rel=1e-4)
    assert data.joint_names[:3] == ("Hips", "LHipJoint", "LeftUpLeg") and data.joint_lines[:3].tolist() == [2, 6, 10]
    assert data.channels[0] == ("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation")
    np.testing.assert_allclose(data.offsets[data.joint_names.index("LeftLeg")], [2.03633, -5.59477, 0.0])
    np.testing.assert_allclose(data.end_sites[data.joint_names.index("Head")], [0.01403, 1.85203, -0.12607])
    assert np.isnan(data.end_sites[0]).all()
    np.testing.assert_allclose(data.channel_values("Hips")[0], [0.0265, 16.2134, -25.4911, 0, 0, 0])
    np.testing.assert_allclose(data.channel_values("LeftUpLeg")[0], [-21, 0, 0])
    np.testing.assert_allclose(data.channel_values("LeftUpLeg")[100], [-9.9597, -33.4018, -27.3698])
    np.testing.assert_allclose(data.channel_values("RightArm")[100], [83.1538, 3.3363, 27.8472])
    assert motionbuilder_names(data) == data.joint_names


def test_the_walk_retargets_plausibly(skeleton, walk):
    assert walk.name == "cmu_12_01_walk" and walk.n_frames == 524 and walk.rate_hz == 120.0
    lo, hi = skeleton.dof_limits[:, 0], skeleton.dof_limits[:, 1]
    assert np.all(walk.q >= lo - 1e-12) and np.all(walk.q <= hi + 1e-12)
    gait = slice(60, None)  # frame 0 is a T-pose
    for side in "lr":
        knee = anatomical_deg(skeleton, walk, f"knee_{side}_flexion")[gait]
        assert knee.min() < 5 and 60 < knee.max() < 85
        hip = anatomical_deg(skeleton, walk, f"hip_{side}_flexion")[gait]
        assert 20 < hip.max() < 45 and -35 < hip.min() < -5
        assert np.abs(anatomical_deg(skeleton, walk, f"shoulder_{side}_abduction")[gait]).max() < 30  # arms down
    # Frame 0, the T-pose: arms out, legs straight down.
    assert 70 < anatomical_deg(skeleton, walk, "shoulder_l_abduction")[0] < 90
    assert abs(anatomical_deg(skeleton, walk, "hip_l_adduction")[0]) < 5
    assert anatomical_deg(skeleton, walk, "knee_l_flexion")[0] == pytest.approx(0.0, abs=1e-6)
    # Walks forward (-Y) about 4 m; feet near the floor.
    travel = walk.q[-1, :3] - walk.q[0, :3]
    assert -5000 < travel[1] < -3000 and abs(travel[0]) < 300
    names = list(skeleton.joint_centre_names)
    points = joint_positions(skeleton, forward_kinematics(skeleton, walk.q))
    lowest = points[:, [names.index(n) for n in ("ankle_l", "toe_l", "ankle_r", "toe_r")], 2].min(axis=1)
    assert 0 < np.percentile(lowest, 5) < 40 and np.percentile(lowest, 95) < 100
    # The hip midpoint follows the BVH's (ratio of leg lengths about 1 for this subject).
    hips = 0.5 * (points[:, names.index("hip_l")] + points[:, names.index("hip_r")])
    assert 750 < np.median(hips[:, 2]) < 950


def _hinge_angles(data, a, b, c):
    _, positions, _ = bvh_global_pose(data)
    index = {n: i for i, n in enumerate(motionbuilder_names(data))}
    u = positions[:, index[b]] - positions[:, index[a]]
    v = positions[:, index[c]] - positions[:, index[b]]
    cos = (u * v).sum(axis=1) / np.linalg.norm(u, axis=1) / np.linalg.norm(v, axis=1)
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))


@pytest.mark.parametrize("path", [WALK, DANCE], ids=["12_01", "131_01"])
def test_hinge_angles_equal_the_bvh_bone_angles(skeleton, path):
    """Knee and elbow flexion are the angles between the BVH's bones (within the limits)."""
    motion = load_bvh(need(path), skeleton)
    data = parse_bvh(path)
    for side, tag in (("Left", "l"), ("Right", "r")):
        for dof, bones in ((f"knee_{tag}_flexion", ("UpLeg", "Leg", "Foot")), (f"elbow_{tag}_flexion", ("Arm", "ForeArm", "Hand"))):
            expected = _hinge_angles(data, *(side + b for b in bones))
            lo, hi = np.degrees(skeleton.anatomical_limits()[skeleton.dof_index(dof)])
            np.testing.assert_allclose(anatomical_deg(skeleton, motion, dof), np.clip(expected, lo, hi), atol=0.05)


def test_the_3dsmax_naming_loads(skeleton):
    motion = load_bvh(need(DANCE), skeleton)
    assert motion.n_frames == 994 and motion.rate_hz == 120.0
    data = parse_bvh(DANCE)
    names = motionbuilder_names(data)
    assert names[data.joint_names.index("LeftShoulder")] == "LeftArm" and names[data.joint_names.index("Neck")] == "Neck1"
    assert np.isfinite(motion.q).all()


def _header(path):
    text = path.read_text()
    return text[: text.index("MOTION")]


def test_known_rotations_of_a_written_frame(skeleton, tmp_path):
    """Frames written with known channel values give the expected joint angles."""
    header = _header(need(WALK))
    data = parse_bvh(WALK)
    frames = np.zeros((3, 96))
    frames[:, 1] = 16.0
    start = {n: data.channel_start[data.joint_names.index(n)] for n in ("LeftLeg", "LeftUpLeg", "RightUpLeg", "LeftForeArm", "Hips")}
    frames[1, start["LeftLeg"] + 2] = 45.0  # Xrotation: knee flexion 45
    frames[1, start["LeftUpLeg"] + 2] = -30.0  # Xrotation -30: thigh forward
    frames[1, start["LeftForeArm"] + 1] = -60.0  # Yrotation: elbow flexion in the T-pose
    frames[2, start["Hips"] + 3] = 90.0  # Hips Zrotation: about the BVH's forward axis
    path = tmp_path / "known.bvh"
    path.write_text(header + "MOTION\nFrames: 3\nFrame Time: 0.01\n" + "\n".join(" ".join(f"{v:g}" for v in row) for row in frames) + "\n")
    motion = load_bvh(path, skeleton)
    assert motion.rate_hz == pytest.approx(100.0)
    knee = anatomical_deg(skeleton, motion, "knee_l_flexion")
    # The CMU knee's X axis is not perpendicular to its (abducted) zero-pose bone: 45 degrees
    # about it bend the leg by 42.2 degrees, which the hinge reads (within its projection).
    geometric = _hinge_angles(parse_bvh(path), "LeftUpLeg", "LeftLeg", "LeftFoot")
    assert geometric[1] == pytest.approx(42.16, abs=0.01)
    np.testing.assert_allclose(knee, geometric, atol=0.5)
    # The zero pose holds the thighs 20 degrees abducted (the CMU offsets), the trunk 2.4 degrees back.
    hip = anatomical_deg(skeleton, motion, "hip_l_flexion")
    assert hip[0] == pytest.approx(-2.4, abs=0.1) and hip[1] - hip[0] == pytest.approx(30.0, abs=0.01)
    assert anatomical_deg(skeleton, motion, "hip_l_adduction")[0] == pytest.approx(-20.0, abs=0.3)
    np.testing.assert_allclose(anatomical_deg(skeleton, motion, "elbow_l_flexion")[:2], [0, 60], atol=1e-6)
    # A 90 degree roll of the whole body about the BVH's forward axis is a pelvis list of 90 degrees.
    assert abs(abs(anatomical_deg(skeleton, motion, "pelvis_list")[2]) - 90) < 1


SMALL = """HIERARCHY
ROOT Hips
{{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT {joint}
  {{
    OFFSET 0 1 0
    CHANNELS 3 Zrotation Yrotation Xrotation
    End Site
    {{
      OFFSET 0 1 0
    }}
  }}
}}
MOTION
Frames: {frames}
Frame Time: 0.01
{rows}
"""


def _small(tmp_path, *, joint="LowerBack", frames=3, rows=("0 0 0 0 0 0 0 0 0",) * 3):
    path = tmp_path / "small.bvh"
    path.write_text(SMALL.format(joint=joint, frames=frames, rows="\n".join(rows)))
    return path


def test_small_file_parses(tmp_path):
    data = parse_bvh(_small(tmp_path))
    assert data.joint_names == ("Hips", "LowerBack") and data.joint_parents.tolist() == [-1, 0]
    assert data.values.shape == (3, 9) and data.end_sites[1].tolist() == [0, 1, 0]


def test_truncated_frames_are_reported(skeleton, tmp_path):
    path = _small(tmp_path, frames=3, rows=("0 0 0 0 0 0 0 0 0",) * 2)
    with pytest.raises(BVHError, match=r"small\.bvh: line 20: expected 3 frames \(declared at line 17\), got only 2: the file is truncated"):
        load_bvh(path, skeleton)
    path = _small(tmp_path, rows=("0 0 0 0 0 0 0 0 0", "0 0 0 0 0 0 0 0 0", "0 0 0 0 0 0 0 0"))
    with pytest.raises(BVHError, match=r"small\.bvh: line 21: expected 9 values in frame 2, got 8"):
        parse_bvh(path)


def test_non_numbers_are_reported(skeleton, tmp_path):
    path = _small(tmp_path, rows=("0 0 0 0 0 0 0 0 0", "0 0 0 abc 0 0 0 0 0", "0 0 0 0 0 0 0 0 0"))
    with pytest.raises(BVHError, match=r"small\.bvh: line 20: expected a number for Zrotation of joint 'Hips' in frame 1, got 'abc'"):
        load_bvh(path, skeleton)
    path = tmp_path / "offset.bvh"
    path.write_text(SMALL.format(joint="LowerBack", frames=1, rows="0 0 0 0 0 0 0 0 0").replace("OFFSET 0 1 0", "OFFSET 0 x 0", 1))
    with pytest.raises(BVHError, match=r"offset\.bvh: line 8: expected a number for the OFFSET of joint 'LowerBack', got 'x'"):
        parse_bvh(path)


def test_unknown_and_missing_joints_are_reported(skeleton, tmp_path):
    with pytest.raises(BVHError, match=r"small\.bvh: line 6: expected a CMU MotionBuilder joint name \(.*\), got unknown joint 'Tail'"):
        load_bvh(_small(tmp_path, joint="Tail"), skeleton)
    with pytest.raises(BVHError, match=r"small\.bvh: expected the joints \[.*\] \(MotionBuilder names\), missing \['Head', 'LeftArm'"):
        load_bvh(_small(tmp_path), skeleton)


def test_structure_errors_are_reported(tmp_path):
    path = tmp_path / "bad.bvh"
    path.write_text("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 1 Wrotation\n}\nMOTION\nFrames: 0\nFrame Time: 0.01\n")
    with pytest.raises(BVHError, match=r"bad\.bvh: line 5: expected a channel among \[.*\] for joint 'Hips', got 'Wrotation'"):
        parse_bvh(path)
    path.write_text("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n}\n")
    with pytest.raises(BVHError, match=r"bad\.bvh: line 5: expected a MOTION section, got none"):
        parse_bvh(path)
    with pytest.raises(BVHError, match=r"missing\.bvh: expected a readable BVH file"):
        parse_bvh(tmp_path / "missing.bvh")
