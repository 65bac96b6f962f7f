"""layoutopt export: an OpenSim marker set on a model's bodies and a Vicon VSK (issue 13, part 3)."""
import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from layouts import ALL_GROUPS, full_layout

from body_models.mesh import load_default_body
from layoutopt.cli import main
from layoutopt.export import (
    LAYOUT_JOINTS,
    RAJAGOPAL_MAPPING,
    ExportError,
    opensim_markers,
    opensim_markerset_xml,
    read_export_layout,
    read_vsk,
    read_vsk_text,
    vsk_text,
)
from layoutopt.layout_file import write_layout

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data"
NICK01 = Path(__file__).parent / "data" / "Nick01_excerpt.vsk"
GROUPS = ALL_GROUPS


@pytest.fixture(scope="module")
def layout(body):
    return full_layout(body)


@pytest.fixture(scope="module")
def layout_file(layout, tmp_path_factory):
    p = tmp_path_factory.mktemp("export") / "layout.yaml"
    write_layout(p, layout)
    return p


def fake_model(scale=1.1, shift=(10.0, 900.0, -5.0)):
    """A model whose joint centres are the layout body's, turned to Y up / X anterior, scaled and shifted."""
    body = load_default_body()
    jc = dict(zip(body.skeleton.joint_centre_names, np.asarray(body.skeleton.joint_centres)))
    # layout world (x left, -y anterior, z up) -> OpenSim ground (x anterior, y up, z right)
    to_ground = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]])
    g = {k: to_ground @ v * scale + shift for k, v in jc.items()}
    joints = {"hip_l": g["hip_l"], "hip_r": g["hip_r"], "back": g["lumbar"], "acromial_l": g["shoulder_l"],
              "acromial_r": g["shoulder_r"]}
    for s in "lr":
        joints.update({f"walker_knee_{s}": g[f"knee_{s}"], f"ankle_{s}": g[f"ankle_{s}"],
                       f"elbow_{s}": g[f"elbow_{s}"], f"radius_hand_{s}": g[f"wrist_{s}"]})
    rot = np.eye(4)
    rot[:3, :3] = [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]  # 90 degrees about Y
    rot[:3, 3] = [5.0, 20.0, 30.0]
    bodies = {e["body"]: rot for e in RAJAGOPAL_MAPPING.values()}
    return joints, bodies, to_ground, scale, np.asarray(shift)


def test_opensim_registration_is_exact_for_a_similar_model(body, layout):
    """A model that is the layout's body turned, scaled and moved gets every marker where the body has it."""
    joints, bodies, to_ground, scale, shift = fake_model()
    markers = opensim_markers(layout, body, joints, bodies)
    from body_models.segments import segment_frames

    frames = segment_frames(body)
    index = {g: i for i, g in enumerate(body.group_names)}
    for i, m in enumerate(markers):
        g = layout.group_names[layout.marker_group[i]]
        assert m.body == RAJAGOPAL_MAPPING[g]["body"]
        world = (frames[index[g]] @ np.append(layout.positions[i], 1.0))[:3]
        expected = to_ground @ world * scale + shift
        x = bodies[m.body]
        ground = x[:3, :3] @ (np.asarray(m.location_m) * 1000.0) + x[:3, 3]
        np.testing.assert_allclose(ground, expected, atol=1e-6)


def test_opensim_mapping_errors_name_the_body_or_joint(body, layout):
    joints, bodies, *_ = fake_model()
    bad = dict(RAJAGOPAL_MAPPING, thigh_l={"body": "femur_x", "from": "hip_l", "to": "walker_knee_l"})
    with pytest.raises(ExportError, match="femur_x"):
        opensim_markers(layout, body, joints, bodies, bad)
    bad = dict(RAJAGOPAL_MAPPING, shank_r={"body": "tibia_r", "from": "knee_r", "to": "ankle_r"})
    with pytest.raises(ExportError, match=r"unknown \['knee_r'\]"):
        opensim_markers(layout, body, joints, bodies, bad)


def test_markerset_xml_is_an_opensim_document():
    joints, bodies, *_ = fake_model()
    body = load_default_body()
    text = opensim_markerset_xml(opensim_markers(full_layout(body, per_group=3), body, joints, bodies))
    root = ET.fromstring(text)
    assert root.tag == "OpenSimDocument" and root.get("Version") == "40000"
    markers = root.findall("./MarkerSet/objects/Marker")
    assert len(markers) == 33
    assert {m.find("socket_parent_frame").text for m in markers} == {f"/bodyset/{RAJAGOPAL_MAPPING[g]['body']}" for g in GROUPS}


def test_export_opensim_loads_in_the_rajagopal_model(layout_file, tmp_path, capsys):
    osim = pytest.importorskip("opensim", reason="the opensim package (pip install 'asymmark[opensim]') is not installed")
    model = SHARED / "opensim_core" / "Rajagopal_2015.osim"
    if not model.is_file():
        pytest.skip(f"../shared/data not found: {model}")
    out = tmp_path / "markers.xml"
    assert main(["export", str(layout_file), "--format", "opensim", "--model", str(model), "--out", str(out),
                 "--json"]) == 0
    j = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert j["n_markers"] == 44 and len(j["bodies"]) == 10
    m = osim.Model(str(model))
    m.updateMarkerSet(osim.MarkerSet(str(out)))
    state = m.initSystem()
    ms = m.getMarkerSet()
    assert ms.getSize() == 44
    assert len({ms.get(i).getParentFrameName() for i in range(ms.getSize())}) == 10
    # every marker sits near its body's bone in the default pose (skin offsets of a person, not metres off)
    for i in range(ms.getSize()):
        mk = ms.get(i)
        p = np.array(mk.getLocationInGround(state).to_numpy())
        assert 0.0 < p[1] < 1.9 and abs(p[2]) < 0.45 and abs(p[0]) < 0.4


def test_export_json_is_the_only_stdout_and_an_unused_mapping_entry_is_named(layout_file, tmp_path, capsys):
    pytest.importorskip("opensim", reason="the opensim package (pip install 'asymmark[opensim]') is not installed")
    model = SHARED / "opensim_core" / "Rajagopal_2015.osim"
    mapping = tmp_path / "map.yaml"
    mapping.write_text("thigh_L: {body: femur_l, from: hip_l, to: walker_knee_l}\n")
    assert main(["export", str(layout_file), "--format", "opensim", "--model", str(model), "--mapping", str(mapping),
                 "--out", str(tmp_path / "m.xml"), "--json"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["n_markers"] == 44    # OpenSim's log lines stay off stdout
    assert "--mapping" in captured.err and "thigh_L: not a group of the exported file" in captured.err


def test_export_opensim_needs_a_model(layout_file, tmp_path, capsys):
    assert main(["export", str(layout_file), "--format", "opensim", "--out", str(tmp_path / "m.xml")]) == 2
    assert "--model" in capsys.readouterr().err
    assert main(["export", str(layout_file), "--format", "opensim", "--model", str(tmp_path / "none.osim"),
                 "--out", str(tmp_path / "m.xml")]) == 2
    assert "no such file" in capsys.readouterr().err and not (tmp_path / "m.xml").exists()


def _vocabulary(root):
    tags, attrs = set(), {}
    for el in root.iter():
        tags.add(el.tag)
        attrs.setdefault(el.tag, set()).update(el.attrib)
    return tags, attrs


def test_vsk_uses_vicons_vocabulary_resolves_and_reads_back(layout, body, layout_file, tmp_path):
    out = tmp_path / "suit.vsk"
    assert main(["export", str(layout_file), "--format", "vsk", "--out", str(out)]) == 0
    ours = ET.parse(out).getroot()
    real = ET.parse(NICK01).getroot()
    tags, attrs = _vocabulary(ours)
    real_tags, real_attrs = _vocabulary(real)
    assert tags <= real_tags, tags - real_tags
    for tag in tags:
        assert attrs[tag] <= real_attrs[tag] | ({"MODEL"} if tag == "KinematicModel" else set()), (tag, attrs[tag])
    back = read_vsk(out)  # raises if a POSITION names a parameter that does not exist
    assert [m["name"] for m in back["markers"]] == list(layout.names)
    np.testing.assert_allclose([m["position"] for m in back["markers"]], layout.positions, atol=1e-4)
    assert [m["segment"] for m in back["markers"]] == [layout.group_names[g] for g in layout.marker_group]
    assert back["segments"] == {g: p for g, p in zip(layout.group_names, layout.group_parents)}
    assert len(back["sticks"]) == 11 * 6  # every pair within a group of 4
    # a segment's position in its parent is its proximal joint in the parent's frame
    from body_models.segments import segment_frames

    frames = {g: f for g, f in zip(body.group_names, segment_frames(body))}
    rel = np.linalg.inv(frames["thorax"]) @ frames["upperarm_l"]
    np.testing.assert_allclose(back["segment_positions"]["upperarm_l"], rel[:3, 3], atol=1e-3)


def test_the_real_vicon_file_reads_with_the_same_reader():
    vsk = read_vsk(NICK01)
    assert [m["name"] for m in vsk["markers"]] == ["LFWT", "LKNE"]
    assert vsk["markers"][1]["position"] == [58.0227, -420.533, 41.5222]
    assert vsk["segment_positions"]["LeftLeg"] == [0.0, -429.072, 0.0]
    assert vsk["segments"] == {"Hips": None, "LeftUpLeg": "Hips", "LeftLeg": "LeftUpLeg"}


def test_vsk_with_an_unknown_parameter_is_refused():
    text = NICK01.read_text().replace('POSITION="HipWidth 0 0"', 'POSITION="HipWide 0 0"')
    with pytest.raises(ExportError, match="HipWide"):
        read_vsk_text(text)


def test_layout_joints_cover_every_group():
    # the mapping also places the feet of fitted marker sets (a layout has none)
    assert set(LAYOUT_JOINTS) == set(GROUPS) == set(RAJAGOPAL_MAPPING) - {"foot_l", "foot_r"}
    assert "layoutopt" in vsk_text.__module__


def _fitted_markerset_file(tmp_path):
    """A marker set as ``labeler fit`` writes it: learned from a labeled trial of two rigid groups."""
    from labeler.markerset import markerset_from_trajectories
    from labeler.markerset_file import write_markerset

    rng = np.random.default_rng(3)
    pelvis = rng.uniform(-120, 120, (4, 3)) + [0, 0, 1000]
    thigh = rng.uniform(-60, 60, (3, 3)) + [90, 0, 700]
    frames = []
    for a in np.linspace(0, 1.0, 80):
        c, s = np.cos(a), np.sin(a)
        rot = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])  # the thigh swings about the hip
        hip = np.array([90.0, 0, 900])
        frames.append(np.concatenate([pelvis, (thigh - hip) @ rot.T + hip]))
    names = ["P1", "P2", "P3", "P4", "T1", "T2", "T3"]
    ms = markerset_from_trajectories(np.array(frames), names, {"pelvis": names[:4], "thigh_l": names[4:]},
                                     parents={"thigh_l": "pelvis"})
    path = tmp_path / "fitted.yaml"
    write_markerset(path, ms)
    return path


@pytest.mark.parametrize("fmt", ["opensim", "vsk"])
def test_a_fitted_markerset_without_a_static_trial_is_refused_saying_why_and_what_to_use(tmp_path, capsys, fmt):
    fitted = _fitted_markerset_file(tmp_path)
    out = tmp_path / ("m.xml" if fmt == "opensim" else "m.vsk")
    model = ["--model", str(SHARED / "opensim_core" / "Rajagopal_2015.osim")] if fmt == "opensim" else []
    assert main(["export", str(fitted), "--format", fmt, *model, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "not anatomical frames" in err and not out.exists()
    if fmt == "opensim":
        assert "only with a static trial: expected --static STATIC.trc|c3d" in err and "labeler label" in err
        with pytest.raises(ExportError, match=r"fitted\.yaml: a marker set fitted by labeler fit"):
            read_export_layout(fitted, export_format=fmt)
    else:
        assert "got a marker set fitted by labeler fit" in err and "layoutopt export LAYOUT.yaml" in err
        assert "--static" in err
        with pytest.raises(ExportError, match=r"fitted\.yaml: expected a layout \(schema asymmark-layout/1\), got a "
                                              r"marker set fitted by labeler fit"):
            read_export_layout(fitted, export_format=fmt)


def test_static_is_only_for_a_fitted_markerset(layout_file, tmp_path, capsys):
    static = SHARED / "opensim_core" / "subject01_static.trc"
    assert main(["export", str(layout_file), "--format", "opensim", "--model",
                 str(SHARED / "opensim_core" / "Rajagopal_2015.osim"), "--static", str(static),
                 "--out", str(tmp_path / "m.xml")]) == 2
    assert "--static: expected only with a marker set fitted by labeler fit" in capsys.readouterr().err


def test_read_export_layout_reads_a_layout_and_leaves_bad_files_to_the_layout_reader(layout_file, tmp_path):
    from layoutopt.layout_file import LayoutFileError

    assert read_export_layout(layout_file).n_markers == 44
    bad = tmp_path / "bad.yaml"
    bad.write_text("schema: [unclosed\n")
    with pytest.raises(LayoutFileError):
        read_export_layout(bad)
