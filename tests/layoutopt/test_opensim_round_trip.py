"""A layout taken through OpenSim: export, simulated static and walking trials, labeling, scale tool, IK.

Issue 13: the exported marker set loads on the Rajagopal model; a simulated walk of the layout,
labeled by ``labeler label --out trial.trc``, runs through OpenSim's scale tool (a simulated
static trial) and inverse kinematics with marker RMS error <= 20 mm and maximum <= 40 mm, and
the knee and hip flexion from IK correlate >= 0.95 with the simulated motion's.
"""
from pathlib import Path

import numpy as np
import pytest

from body_models.motion import Motion, synthetic_motion
from labeler.cli import main as labeler_main
from labeler.markerset_file import read_markerset
from labeler.simulation import place_markers, simulate_observations
from labeler.trials import write_trc
from layoutopt.cli import main as layoutopt_main
from layoutopt.layout_file import read_layout
from layoutopt.commands.body import body_for_layout

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data"
LAYOUT = Path(__file__).parent / "data" / "seed0_layout.yaml"
RATE_HZ = 60.0
# the lab's frame: the subject walks along the lab's +X (OpenSim's forward) once the file is Y up
LAB = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # +90 degrees about Z


def scale_factors(body, model_joints):
    """Uniform scale of each Rajagopal body: the simulated body's bone length over the model's."""
    jc = dict(zip(body.skeleton.joint_centre_names, np.asarray(body.skeleton.joint_centres)))

    def ratio(a, b, ma, mb):
        pa = np.mean([model_joints[n] for n in np.atleast_1d(ma)], axis=0)
        pb = np.mean([model_joints[n] for n in np.atleast_1d(mb)], axis=0)
        la = np.mean([jc[n] for n in np.atleast_1d(a)], axis=0)
        lb = np.mean([jc[n] for n in np.atleast_1d(b)], axis=0)
        return float(np.linalg.norm(lb - la) / np.linalg.norm(pb - pa))

    out = {"pelvis": ratio("hip_l", "hip_r", "hip_l", "hip_r"),
           "torso": ratio("lumbar", ["shoulder_l", "shoulder_r"], "back", ["acromial_l", "acromial_r"])}
    for s in "lr":
        thigh = ratio(f"hip_{s}", f"knee_{s}", f"hip_{s}", f"walker_knee_{s}")
        shank = ratio(f"knee_{s}", f"ankle_{s}", f"walker_knee_{s}", f"ankle_{s}")
        upper = ratio(f"shoulder_{s}", f"elbow_{s}", f"acromial_{s}", f"elbow_{s}")
        fore = ratio(f"elbow_{s}", f"wrist_{s}", f"elbow_{s}", f"radius_hand_{s}")
        out.update({f"femur_{s}": thigh, f"patella_{s}": thigh, f"tibia_{s}": shank, f"talus_{s}": shank,
                    f"calcn_{s}": shank, f"toes_{s}": shank, f"humerus_{s}": upper, f"ulna_{s}": fore,
                    f"radius_{s}": fore, f"hand_{s}": fore})
    return out


def read_sto(path):
    """Columns of an OpenSim .sto/.mot text file (after 'endheader')."""
    lines = Path(path).read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.strip().lower() == "endheader") + 1
    names = lines[start].split("\t")
    data = np.array([[float(v) for v in line.split("\t")] for line in lines[start + 1:] if line.strip()])
    return {n.strip(): data[:, k] for k, n in enumerate(names)}


def marker_tasks(osim, names):
    tasks = osim.IKTaskSet()
    for n in names:
        t = osim.IKMarkerTask()
        t.setName(n)
        t.setApply(True)
        t.setWeight(1.0)
        tasks.cloneAndAppend(t)
    return tasks


@pytest.mark.slow
def test_opensim_scale_and_ik_of_a_labeled_simulated_walk(tmp_path):
    osim = pytest.importorskip("opensim", reason="the opensim package (pip install 'asymmark[opensim]') is not installed")
    model_path = SHARED / "opensim_core" / "Rajagopal_2015.osim"
    if not model_path.is_file():
        pytest.skip(f"../shared/data not found: {model_path}")
    from layoutopt.export import model_joint_frames

    layout = read_layout(LAYOUT)
    body = body_for_layout(layout)
    markers_xml = tmp_path / "markers.xml"
    assert layoutopt_main(["export", str(LAYOUT), "--format", "opensim", "--model", str(model_path),
                           "--out", str(markers_xml)]) == 0

    # simulated captures of the layout: a static standing trial (labeled: the names are known) and a walk
    ms = read_markerset(LAYOUT)
    placed = place_markers(body, ms, marker_radius_mm=7.0, skinning="rigid")
    sk = body.skeleton
    static_q = np.tile(-np.asarray(sk.rest_angles), (30, 1))  # anatomical zero: upright, arms down
    static = simulate_observations(body, placed, Motion("static", static_q, RATE_HZ, sk.dof_names),
                                   cameras=0, shuffle=False, rng=1)
    static_trc = tmp_path / "static.trc"
    write_trc(static_trc, ms.names, static.true_positions @ LAB.T, rate_hz=RATE_HZ, up="y")
    walk = synthetic_motion("walk", sk, duration_s=3.0, rate_hz=RATE_HZ, rng=0)
    obs = simulate_observations(body, placed, walk, noise_mm=0.5, sta_mm=2.0, cameras=0, ghosts=0, shuffle=True,
                                rng=2)
    raw = tmp_path / "walk_raw.trc"
    write_trc(raw, [f"p{i}" for i in range(obs.points.shape[1])], obs.points @ LAB.T, rate_hz=RATE_HZ, up="y")
    trial = tmp_path / "trial.trc"
    assert labeler_main(["label", str(raw), "--markers", str(LAYOUT), "--out", str(trial)]) == 0

    # OpenSim's scale tool: bones scaled to the subject, markers placed on the static trial
    joints, _ = model_joint_frames(model_path)
    tool = osim.ScaleTool()
    tool.setSubjectMass(70.0)
    tool.getGenericModelMaker().setModelFileName(str(model_path))
    tool.getGenericModelMaker().setMarkerSetFileName(str(markers_xml))
    time_range = osim.ArrayDouble()
    time_range.append(0.0)
    time_range.append(0.4)
    scaler = tool.getModelScaler()
    scaler.setApply(True)
    order = osim.ArrayStr()
    order.append("manualScale")
    scaler.setScalingOrder(order)
    for name, f in scale_factors(body, joints).items():
        s = osim.Scale()
        s.setSegmentName(name)
        s.setScaleFactors(osim.Vec3(f, f, f))
        s.setApply(True)
        scaler.getScaleSet().cloneAndAppend(s)
    scaler.setMarkerFileName(str(static_trc))
    scaler.setTimeRange(time_range)
    scaler.setPreserveMassDist(True)
    scaler.setOutputModelFileName(str(tmp_path / "scaled_only.osim"))
    placer = tool.getMarkerPlacer()
    placer.setApply(True)
    placer.setStaticPoseFileName(str(static_trc))
    placer.setTimeRange(time_range)
    placer.setMoveModelMarkers(True)
    placer.getIKTaskSet().assign(marker_tasks(osim, ms.names))
    placer.setOutputModelFileName(str(tmp_path / "scaled.osim"))
    assert tool.run()

    # inverse kinematics of the labeled walk
    scaled = osim.Model(str(tmp_path / "scaled.osim"))
    ik = osim.InverseKinematicsTool()
    ik.setModel(scaled)
    ik.setName("walk")
    ik.setMarkerDataFileName(str(trial))
    ik.setStartTime(0.0)
    ik.setEndTime((walk.q.shape[0] - 1) / RATE_HZ)
    ik.set_IKTaskSet(marker_tasks(osim, ms.names))
    ik.set_report_errors(True)
    ik.setResultsDir(str(tmp_path))
    ik.setOutputMotionFileName(str(tmp_path / "walk_ik.mot"))
    assert ik.run()
    errors = read_sto(tmp_path / "walk_ik_marker_errors.sto")
    coords = read_sto(tmp_path / "walk_ik.mot")
    rms_mm, max_mm = errors["marker_error_RMS"] * 1000.0, errors["marker_error_max"] * 1000.0
    dofs = list(sk.dof_names)
    flexion = {}
    for ours, theirs in (("knee_r_flexion", "knee_angle_r"), ("knee_l_flexion", "knee_angle_l"),
                         ("hip_r_flexion", "hip_flexion_r"), ("hip_l_flexion", "hip_flexion_l")):
        truth = walk.q[:, dofs.index(ours)] + sk.rest_angles[dofs.index(ours)]
        n = min(len(truth), len(coords[theirs]))
        flexion[ours] = float(np.corrcoef(truth[:n], coords[theirs][:n])[0, 1])
    print(f"IK marker RMS median {np.median(rms_mm):.1f} mm, worst frame {rms_mm.max():.1f} mm; "
          f"max {max_mm.max():.1f} mm; flexion correlations {flexion}")
    assert rms_mm.max() <= 20.0 and max_mm.max() <= 40.0
    assert min(flexion.values()) >= 0.95
