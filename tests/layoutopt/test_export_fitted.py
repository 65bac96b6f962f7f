"""layoutopt export of a marker set fitted by labeler fit, registered by a static trial (issue 13, part 3)."""
import json
from pathlib import Path

import numpy as np
import pytest

from labeler.markerset import MarkerSet
from layoutopt.cli import main
from layoutopt.export import ExportError
from layoutopt.fitted_export import _LAB_TO_GROUND, fitted_opensim_markers, static_positions

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data"
OPENSIM = SHARED / "opensim_core"

# the Rajagopal model's joints in its default pose (mm, ground: X anterior, Y up, Z right)
JOINTS = {"hip_l": (-56.3, 861.5, -77.3), "hip_r": (-56.3, 861.5, 77.3),
          "walker_knee_l": (-64.4, 453.6, -74.5), "walker_knee_r": (-64.4, 453.6, 74.5),
          "ankle_l": (-66.3, 57.1, -76.0), "ankle_r": (-66.3, 57.1, 76.0),
          "mtp_l": (63.8, 13.1, -85.0), "mtp_r": (63.8, 13.1, 85.0)}
MAPPING = {"pelvis": {"body": "pelvis", "from": "hip_l", "to": "hip_r"},
           "thigh_l": {"body": "femur_l", "from": "hip_l", "to": "walker_knee_l"},
           "thigh_r": {"body": "femur_r", "from": "hip_r", "to": "walker_knee_r"},
           "shank_l": {"body": "tibia_l", "from": "walker_knee_l", "to": "ankle_l"},
           "shank_r": {"body": "tibia_r", "from": "walker_knee_r", "to": "ankle_r"},
           "foot_l": {"body": "calcn_l", "from": "ankle_l", "to": "mtp_l"},
           "foot_r": {"body": "calcn_r", "from": "ankle_r", "to": "mtp_r"}}
GROUPS = {"pelvis": None, "thigh_l": "pelvis", "thigh_r": "pelvis", "shank_l": "thigh_l", "shank_r": "thigh_r",
          "foot_l": "shank_l", "foot_r": "shank_r"}
ORIGIN = {"pelvis": (0.0, 940.0, 0.0), "femur_l": JOINTS["hip_l"], "femur_r": JOINTS["hip_r"],
          "tibia_l": JOINTS["walker_knee_l"], "tibia_r": JOINTS["walker_knee_r"],
          "calcn_l": JOINTS["ankle_l"], "calcn_r": JOINTS["ankle_r"]}


def _rot(axis, deg):
    a = np.radians(deg)
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(a) * kx + (1 - np.cos(a)) * kx @ kx


def _synthetic(rng, *, scale=0.9, yaw_deg=30.0, flex_shank_r_deg=0.0):
    """Markers on the model in its default pose, the subject = the model / scale, turned and moved in a Z-up lab.

    Returns the fitted set, its static trial (T, M, 3) and the markers' expected ground positions (mm).
    """
    bodies = {b: np.eye(4) for b in ORIGIN}
    for b, o in ORIGIN.items():
        bodies[b][:3, 3] = o
    names, ground, member = [], [], []
    for gi, g in enumerate(GROUPS):
        a, b = np.array(JOINTS[MAPPING[g]["from"]]), np.array(JOINTS[MAPPING[g]["to"]])
        for k in range(3):
            names.append(f"{g}{k}")
            ground.append(a + (b - a) * rng.uniform(0.2, 0.8) + rng.uniform(-60, 60, 3))
            member.append(gi)
    ground, member = np.array(ground), np.array(member)
    yaw = _rot([0, 1, 0], yaw_deg)
    shift = np.array([300.0, 0.0, -500.0])

    def to_lab(g):  # the inverse of the registration: ground -> subject's lab (Z up)
        return _LAB_TO_GROUND.T @ (yaw.T @ (g - ground.mean(axis=0)) / scale + shift)

    lab = np.array([to_lab(g) for g in ground])
    jlab = {j: to_lab(np.array(p)) for j, p in JOINTS.items()}
    if flex_shank_r_deg:  # the right knee bent at the static trial: shank and foot turn about the knee
        r = _rot(_LAB_TO_GROUND.T @ [0, 0, 1], flex_shank_r_deg)
        knee = jlab["walker_knee_r"]
        for gi in (list(GROUPS).index("shank_r"), list(GROUPS).index("foot_r")):
            lab[member == gi] = (lab[member == gi] - knee) @ r.T + knee
        jlab["ankle_r"] = r @ (jlab["ankle_r"] - knee) + knee
    frames = {gi: (_rot(rng.normal(size=3), rng.uniform(0, 180)), lab[member == gi].mean(axis=0))
              for gi in range(len(GROUPS))}
    pos = np.array([frames[member[i]][0].T @ (lab[i] - frames[member[i]][1]) for i in range(len(names))])
    g_names = list(GROUPS)
    jp, jg, js = np.full((len(g_names), 3), np.nan), np.full((len(g_names), 3), np.nan), np.full(len(g_names), np.nan)
    for gi, g in enumerate(g_names):
        p = GROUPS[g]
        if p is None:
            continue
        c = jlab[MAPPING[g]["from"]]
        rp, tp = frames[g_names.index(p)]
        rc, tc = frames[gi]
        jp[gi], jg[gi], js[gi] = rp.T @ (c - tp), rc.T @ (c - tc), 2.0
    d = np.linalg.norm(pos[:, None] - pos[None], axis=2)
    d = np.where(member[:, None] == member[None, :], d, np.nan)
    ms = MarkerSet(tuple(names), tuple(g_names), tuple(GROUPS.values()), member, pos, d, np.where(np.isnan(d), np.nan, 1.0),
                   d, d, jp, jg, js)
    static = np.repeat(lab[None], 4, axis=0) + rng.normal(0, 0.2, (4, len(names), 3))
    return ms, static, ground, bodies


def test_a_static_trial_in_the_default_pose_puts_every_marker_where_it_is_on_the_model():
    ms, static, ground, bodies = _synthetic(np.random.default_rng(1))
    res = fitted_opensim_markers(ms, static, JOINTS, bodies, MAPPING)
    assert res.scale == pytest.approx(0.9, rel=1e-3) and res.reposed == {} and res.skipped == ()
    assert len(res.markers) == ms.n_markers and set(res.joints) == set(JOINTS) - {"mtp_l", "mtp_r"}
    for m, g in zip(res.markers, ground):
        assert m.body == MAPPING[m.name[:-1]]["body"]
        np.testing.assert_allclose(np.array(m.location_m) * 1000.0, g - bodies[m.body][:3, 3], atol=0.5)


def test_a_bent_knee_at_the_static_trial_is_re_posed_about_the_knee():
    ms, static, ground, bodies = _synthetic(np.random.default_rng(2), flex_shank_r_deg=50.0)
    res = fitted_opensim_markers(ms, static, JOINTS, bodies, MAPPING)
    assert list(res.reposed) == ["shank_r"] and res.reposed["shank_r"] == pytest.approx(50.0, abs=0.5)
    for m, g in zip(res.markers, ground):
        np.testing.assert_allclose(np.array(m.location_m) * 1000.0, g - bodies[m.body][:3, 3], atol=0.5)
    # without re-posing the bent shank's markers would sit far from the model's
    kept = fitted_opensim_markers(ms, static, JOINTS, bodies, MAPPING, repose_limit_deg=90.0)
    off = [np.linalg.norm(np.array(m.location_m) * 1000.0 - (g - bodies[m.body][:3, 3]))
           for m, g in zip(kept.markers, ground) if m.body in ("tibia_r", "calcn_r")]
    assert min(off) > 50.0


def test_what_cannot_be_registered_is_refused_or_listed():
    rng = np.random.default_rng(3)
    ms, static, ground, bodies = _synthetic(rng)
    with pytest.raises(ExportError, match=r"expected the marker set's markers .* got none"):
        fitted_opensim_markers(ms, np.full_like(static, np.nan), JOINTS, bodies, MAPPING)
    with pytest.raises(ExportError, match=r"expected at least 2 joint centres .* got 1 \(hip_l\)"):
        fitted_opensim_markers(ms, static, JOINTS, bodies, {k: MAPPING[k] for k in ("pelvis", "thigh_l")})
    bad = dict(MAPPING, foot_r={"body": "foot_r", "from": "ankle_r", "to": "mtp_r"})
    with pytest.raises(ExportError, match=r"mapping foot_r: body: expected one of the model's bodies .* got 'foot_r'"):
        fitted_opensim_markers(ms, static, JOINTS, bodies, bad)
    partial = {k: v for k, v in MAPPING.items() if k != "foot_l"}
    res = fitted_opensim_markers(ms, static, JOINTS, bodies, partial)
    assert [s[0] for s in res.skipped] == ["foot_l0", "foot_l1", "foot_l2"]
    assert "has no model body in the mapping" in res.skipped[0][2]
    hidden = static.copy()
    hidden[:, 0] = np.nan  # pelvis0 never seen (and its group of 3 has no pose: the hips are unknown)
    res = fitted_opensim_markers(ms, hidden, JOINTS, bodies, MAPPING)
    assert res.skipped == (("pelvis0", "pelvis", "never seen in the static trial"),)
    assert "hip_l" not in res.joints and len(res.markers) == ms.n_markers - 1


def test_static_positions_are_medians_and_report_motion():
    x = np.zeros((5, 2, 3))
    x[:, 0, 0] = [0, 0, 0, 0, 300]
    x[:, 1] = np.nan
    med, motion = static_positions(x)
    assert med[0, 0] == 0 and np.all(np.isnan(med[1])) and motion > 100


@pytest.fixture(scope="module")
def fitted_walk(tmp_path_factory):
    from labeler.cli import main as labeler_main

    d = tmp_path_factory.mktemp("fitted")
    assert labeler_main(["fit", str(OPENSIM / "subject01_walk1.trc"), "--groups", "gait2392",
                         "--out", str(d / "walk.yaml")]) == 0
    return d / "walk.yaml"


def test_export_of_a_fitted_set_tracks_the_walk_in_opensim_ik(fitted_walk, tmp_path, capsys):
    """Real data, real OpenSim: fit subject01_walk1, register by subject01_static, IK on the walk."""
    osim = pytest.importorskip("opensim", reason="the opensim package (pip install 'asymmark[opensim]') is not installed")
    model_path = OPENSIM / "Rajagopal_2015.osim"
    out = tmp_path / "markers.xml"
    capsys.readouterr()
    assert main(["export", str(fitted_walk), "--format", "opensim", "--model", str(model_path),
                 "--static", str(OPENSIM / "subject01_static.trc"), "--out", str(out), "--json"]) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out.strip().splitlines()[-1])
    # the arms are 2-marker groups (no joint centres) in a T-pose at the static trial: refused, saying why
    skipped = {s["group"] for s in summary["skipped"]}
    assert skipped == {"upperarm_l", "upperarm_r", "forearm_l", "forearm_r"} and summary["n_markers"] == 33
    assert "stands" in captured.err and "default pose" in captured.err
    assert 0.8 < summary["scale"] < 0.95 and {"hip_l", "walker_knee_r", "ankle_l"} <= set(summary["joints"])
    osim.Logger.setLevelString("error")
    model = osim.Model(str(model_path))
    for m in osim.MarkerSet(str(out)):
        model.addMarker(m.clone())
    model.finalizeConnections()
    state = model.initSystem()
    assert model.getMarkerSet().getSize() == 33
    scales = osim.ScaleSet()  # the subject's size, as the Scale tool would (uniform)
    for i in range(model.getBodySet().getSize()):
        s = osim.Scale()
        s.setSegmentName(model.getBodySet().get(i).getName())
        s.setScaleFactors(osim.Vec3(1.0 / summary["scale"]))
        s.setApply(True)
        scales.cloneAndAppend(s)
    model.scale(state, scales, True, 75.0)
    ik = osim.InverseKinematicsTool()
    ik.setModel(model)
    ik.setMarkerDataFileName(str(OPENSIM / "subject01_walk1.trc"))
    for i in range(model.getMarkerSet().getSize()):
        t = osim.IKMarkerTask()
        t.setName(model.getMarkerSet().get(i).getName())
        t.setWeight(1.0)
        ik.getIKTaskSet().cloneAndAppend(t)
    ik.setStartTime(0.0)
    ik.setEndTime(2.5)
    ik.setResultsDir(str(tmp_path))
    ik.setOutputMotionFileName(str(tmp_path / "ik.mot"))
    ik.set_report_errors(True)
    assert ik.run()
    err = osim.TimeSeriesTable(str(tmp_path / "_ik_marker_errors.sto"))
    rms = err.getDependentColumn("marker_error_RMS").to_numpy() * 1000.0
    worst = err.getDependentColumn("marker_error_max").to_numpy() * 1000.0
    assert len(rms) >= 140
    assert np.mean(rms) <= 25.0 and np.max(worst) <= 70.0, (np.mean(rms), np.max(worst))
