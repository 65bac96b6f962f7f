"""Motions and the synthetic motion library (body_models.motion)."""
import numpy as np
import pytest

from body_models.mesh import default_body_arrays
from body_models.motion import SYNTHETIC_MOTIONS, Motion, MotionError, synthetic_motion
from body_models.skeleton import build_skeleton, forward_kinematics, joint_centres_from_rig, joint_positions


@pytest.fixture(scope="module")
def skeleton():
    data = default_body_arrays()
    return build_skeleton(joint_centres_from_rig(data["bone_names"], data["bone_heads"], data["bone_tails"]))


@pytest.fixture(scope="module")
def library(skeleton):
    return {name: synthetic_motion(name, skeleton, duration_s=3.0, rate_hz=60.0, rng=7) for name in SYNTHETIC_MOTIONS}


def feet(skeleton, motion):
    names = list(skeleton.joint_centre_names)
    points = joint_positions(skeleton, forward_kinematics(skeleton, motion.q))
    return points[:, [names.index(n) for n in ("ankle_l", "toe_l", "ankle_r", "toe_r")]]


def anatomical_deg(skeleton, motion, name):
    i = skeleton.dof_index(name)
    return np.degrees(motion.q[:, i] + skeleton.rest_angles[i])


def test_the_library_names():
    assert SYNTHETIC_MOTIONS == ("walk", "run", "turn", "squat", "jump", "arm_raise", "reach", "rom")


@pytest.mark.parametrize("name", SYNTHETIC_MOTIONS)
def test_synthetic_motions_are_within_the_limits_and_deterministic(skeleton, library, name):
    motion = library[name]
    assert motion.name == name and motion.q.shape == (180, 34) and motion.rate_hz == 60.0
    assert motion.dof_names == skeleton.dof_names
    assert np.all(np.isfinite(motion.q))
    lo, hi = skeleton.dof_limits[:, 0], skeleton.dof_limits[:, 1]
    assert np.all(motion.q >= lo - 1e-12) and np.all(motion.q <= hi + 1e-12)
    again = synthetic_motion(name, skeleton, duration_s=3.0, rate_hz=60.0, rng=np.random.default_rng(7))
    np.testing.assert_array_equal(again.q, motion.q)
    other = synthetic_motion(name, skeleton, duration_s=3.0, rate_hz=60.0, rng=8)
    assert not np.array_equal(other.q, motion.q)
    # Smooth: no joint turns faster than about 1000 deg/s (0.3 rad between frames at 60 Hz).
    assert np.abs(np.diff(motion.q[:, 3:], axis=0)).max() < 0.3
    # Nothing goes through the floor.
    assert feet(skeleton, motion)[..., 2].min() > -1.0


@pytest.mark.parametrize("name", ["walk", "run"])
def test_gait_moves_forward_with_feet_on_the_floor(skeleton, library, name):
    motion = library[name]
    z = feet(skeleton, motion)[..., 2]
    rest = skeleton.joint_centres[[list(skeleton.joint_centre_names).index(n) for n in ("ankle_l", "toe_l", "ankle_r", "toe_r")], 2]
    lowest = (z - rest).min(axis=1)
    travel = motion.q[-1, :3] - motion.q[0, :3]
    speed = -travel[1] / motion.duration_s  # forward is -Y
    if name == "walk":
        np.testing.assert_allclose(lowest, 0.0, atol=1e-6)  # a foot on the floor every frame
        assert 0.8e3 < speed < 1.6e3, f"walk: forward speed {speed:.0f} mm/s"
    else:
        assert np.mean(lowest < 1e-6) > 0.5 and 30 < lowest.max() < 100  # flight phases
        assert 1.5e3 < speed < 3.5e3, f"run: forward speed {speed:.0f} mm/s"
    assert abs(travel[0]) < 100
    knee = anatomical_deg(skeleton, motion, "knee_l_flexion")
    hip = anatomical_deg(skeleton, motion, "hip_l_flexion")
    if name == "walk":
        assert 50 < knee.max() < 75 and knee.min() < 10 and 25 < hip.max() < 40 and -15 < hip.min() < -5
    else:
        assert knee.max() > 90 and knee.min() > 10
    # Left and right are half a cycle apart.
    right = anatomical_deg(skeleton, motion, "hip_r_flexion")
    assert np.corrcoef(hip, right)[0, 1] < -0.5


def test_jump_leaves_the_floor_and_turn_turns(skeleton, library):
    lowest = feet(skeleton, library["jump"])[..., 2].min(axis=1)
    assert lowest.max() > 150
    heading = np.degrees(library["turn"].q[:, 3])
    assert abs(heading[-1] - heading[0]) > 140
    assert np.ptp(library["turn"].q[:, :2], axis=0).max() < 250  # in place: the pelvis circles the feet
    raised = anatomical_deg(skeleton, library["arm_raise"], "shoulder_l_abduction")
    assert raised.max() > 140 and raised.min() < 15
    deep = anatomical_deg(skeleton, library["squat"], "knee_r_flexion")
    assert deep.max() > 100


def test_rom_visits_much_of_the_range(skeleton):
    motion = synthetic_motion("rom", skeleton, duration_s=10.0, rate_hz=30.0, rng=1)
    span = np.ptp(motion.q[:, 6:], axis=0) / np.diff(skeleton.dof_limits[6:], axis=1)[:, 0]
    assert np.median(span) > 0.6


def test_rom_body_height_changes_smoothly(skeleton):
    # where the lowest foot point passes from one foot to the other, the body must not change its
    # vertical speed at once (the bare minimum of the foot heights has a kink there)
    motion = synthetic_motion("rom", skeleton, duration_s=10.0, rate_hz=120.0, rng=1)
    z = motion.q[:, skeleton.dof_index("pelvis_tz")]
    accel = np.abs(np.diff(z, 2)) * 120.0**2 / 1000.0  # m/s^2
    assert accel.max() < 150.0
    # and a foot stays near the floor
    rest = feet(skeleton, Motion("rest", np.zeros((1, skeleton.n_dofs)), 120.0, skeleton.dof_names))[0, :, 2]
    lowest = (feet(skeleton, motion)[..., 2] - rest).min(axis=1)
    assert np.abs(lowest).max() < 40.0


def test_motion_properties_and_root(skeleton, library):
    motion = library["walk"]
    assert motion.n_frames == 180 and motion.duration_s == pytest.approx(3.0)
    np.testing.assert_allclose(motion.times_s[:3], [0, 1 / 60, 2 / 60])
    root = motion.root_transforms(skeleton)
    np.testing.assert_allclose(root, motion.transforms(skeleton)[:, 0], atol=1e-9)
    with pytest.raises(AttributeError):
        motion.name = "other"


def test_bad_names_and_motions(skeleton):
    with pytest.raises(MotionError, match=r"synthetic motion: expected one of \['walk', 'run', .*'rom'\], got 'moonwalk'"):
        synthetic_motion("moonwalk", skeleton)
    with pytest.raises(MotionError, match=r"expected duration_s > 0, got -1"):
        synthetic_motion("walk", skeleton, duration_s=-1)
    with pytest.raises(MotionError, match=r"Motion 'x': expected q of shape \(T, 34\), got \(10, 3\)"):
        Motion(name="x", q=np.zeros((10, 3)), rate_hz=100.0, dof_names=skeleton.dof_names)
    with pytest.raises(MotionError, match=r"expected rate_hz > 0, got 0"):
        Motion(name="x", q=np.zeros((10, 34)), rate_hz=0, dof_names=skeleton.dof_names)
    q = np.zeros((4, 34))
    q[2, 5] = np.nan
    with pytest.raises(MotionError, match=r"expected finite q, got NaN or inf in 1 frames"):
        Motion(name="x", q=q, rate_hz=100.0, dof_names=skeleton.dof_names)
    wrong = Motion(name="x", q=np.zeros((2, 34)), rate_hz=10.0, dof_names=tuple(f"d{i}" for i in range(34)))
    with pytest.raises(MotionError, match="expected the skeleton's 34 dof_names"):
        wrong.root_transforms(skeleton)
