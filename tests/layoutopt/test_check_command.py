"""``layoutopt check``: margins of a layout file, as JSON and as a summary; errors exit 2."""
import dataclasses
import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from layoutopt.layout_check import check_layout, layout_rest_transforms
from layoutopt.cli import main
from layoutopt.layout_file import BodyInfo, Layout, LayoutError, layout_to_yaml, marker_names_for_groups, write_layout
from layoutopt.margins import build_layout_structure, layout_margins

GROUPS = ("pelvis", "thigh_l", "thigh_r")
REQUIRED_KEYS = {"n_markers", "congruence_margin_mm", "polyhedron_margin_mm", "mirror_margin_mm",
                 "isosceles_margin_mm", "min_spacing_mm", "worst"}


def rest_transforms():
    rot = Rotation.from_euler("xyz", [[0, 0, 0], [170, 5, 3], [-175, 2, -4]], degrees=True).as_matrix()
    out = np.tile(np.eye(4), (3, 1, 1))
    out[:, :3, :3] = rot
    out[:, :3, 3] = [[0.0, 0.0, 950.0], [90.0, 0.0, 900.0], [-90.0, 0.0, 900.0]]
    return out


def consistent_layout(**changes) -> Layout:
    """Four markers per group whose surface records agree with the rest transforms."""
    rng = np.random.default_rng(7)
    mg = np.repeat(np.arange(3), 4)
    positions = rng.uniform(-90.0, 90.0, (12, 3)) + np.array([0.0, 0.0, 150.0]) * (mg[:, None] > 0)
    x = rest_transforms()[mg]
    centres = np.einsum("mij,mj->mi", x[:, :3, :3], positions) + x[:, :3, 3]
    normal = rng.normal(size=(12, 3))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    fields = dict(
        names=marker_names_for_groups(GROUPS, mg), group_names=GROUPS, group_parents=(None, "pelvis", "pelvis"),
        marker_group=mg, positions=positions, body=BodyInfo("default", "embedded", 1666.0),
        surface_face=np.arange(12), surface_barycentric=np.full((12, 3), 1 / 3),
        surface_point=centres - 7.0 * normal, surface_normal=normal, surface_offset_mm=np.full(12, 7.0),
        settings={"min_spacing_mm": 40.0}, margins={"congruence_margin_mm": 1.5},
    )
    fields.update(changes)
    return Layout(**fields)


def expected_margins(layout):
    structure = build_layout_structure(GROUPS, layout.marker_group, marker_names=layout.names,
                                       neighbour_pairs=[("pelvis", "thigh_l"), ("pelvis", "thigh_r")],
                                       group_to_world=rest_transforms())
    return layout_margins(layout.positions, structure).as_dict()


def test_rest_transforms_are_recovered_from_the_surface_records():
    x, source = layout_rest_transforms(consistent_layout())
    assert source == "surface"
    np.testing.assert_allclose(x, rest_transforms(), atol=1e-9)


def test_check_json_has_the_keys_and_the_margins(tmp_path, capsys):
    layout = consistent_layout()
    path = write_layout(tmp_path / "l.yaml", layout)
    assert main(["check", str(path), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert REQUIRED_KEYS <= set(report)
    expected = expected_margins(layout)
    assert report["n_markers"] == 12
    for key in ("congruence_margin_mm", "polyhedron_margin_mm", "mirror_margin_mm", "isosceles_margin_mm",
                "min_spacing_mm"):
        assert report[key] == pytest.approx(expected[key], abs=1e-9), key
    assert report["rest_pose_from"] == "surface"
    assert report["neighbour_pairs"] == [["pelvis", "thigh_l"], ["pelvis", "thigh_r"]]
    assert report["recorded_margins"] == {"congruence_margin_mm": 1.5}
    spacing = [w for w in report["worst"] if w["kind"] == "spacing"]
    assert spacing and spacing[0]["value_mm"] == pytest.approx(report["min_spacing_mm"])
    assert all(g in GROUPS for g in spacing[0]["groups"]) and len(spacing[0]["markers"]) == 2


def test_cross_group_spacing_sees_a_marker_close_to_the_neighbour(tmp_path, capsys):
    layout = consistent_layout()
    # move RTHI1 onto PEL1's world position (in thigh_r's frame): spacing 0 across groups only
    x = rest_transforms()
    pel1_world = x[0, :3, :3] @ layout.positions[0] + x[0, :3, 3]
    p = layout.positions.copy()
    p[8] = x[2, :3, :3].T @ (pel1_world - x[2, :3, 3])
    normal = layout.surface_normal
    point = layout.surface_point.copy()
    point[8] = pel1_world - 7.0 * normal[8]
    moved = dataclasses.replace(layout, positions=p, surface_point=point)
    report = check_layout(moved)
    assert report["min_spacing_mm"] == pytest.approx(0.0, abs=1e-9)
    worst = [w for w in report["worst"] if w["kind"] == "spacing"][0]
    assert sorted(worst["groups"]) == ["pelvis", "thigh_r"] and sorted(worst["markers"]) == ["PEL1", "RTHI1"]


def test_recorded_neighbour_pairs_replace_the_parents():
    layout = consistent_layout(neighbour_pairs=[("thigh_l", "thigh_r")])
    report = check_layout(layout)
    assert report["neighbour_pairs"] == [["thigh_l", "thigh_r"]]


def test_human_summary(tmp_path, capsys):
    path = write_layout(tmp_path / "l.yaml", consistent_layout())
    assert main(["check", str(path)]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"{path}: 12 markers in 3 groups (body default, 1666 mm")
    assert "congruence" in out and "(file says 1.50)" in out and "worst cases:" in out
    assert "spacing setting min_spacing_mm = 40:" in out


def test_inconsistent_surface_records_are_an_error(tmp_path, capsys):
    layout = consistent_layout()
    point = layout.surface_point.copy()
    point[5] += [0.0, 0.0, 25.0]
    path = write_layout(tmp_path / "bad.yaml", dataclasses.replace(layout, surface_point=point))
    assert main(["check", str(path), "--json"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("layoutopt: error: group 'thigh_l': expected position_mm to match the surface records")


def test_bad_files_exit_2_with_the_line(tmp_path, capsys):
    text = layout_to_yaml(consistent_layout()).replace("group: thigh_r", "group: thigh_x", 1)
    path = tmp_path / "bad.yaml"
    path.write_text(text, encoding="utf-8")
    line = [i + 1 for i, s in enumerate(text.splitlines()) if "thigh_x" in s][0]
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert err == (f"layoutopt: error: {path} line {line}: markers[8].group: unknown group 'thigh_x' "
                   "(expected one of pelvis, thigh_l, thigh_r)\n")
    assert main(["check", str(tmp_path / "missing.yaml")]) == 2
    assert "missing.yaml: expected a readable layout file, got No such file or directory" in capsys.readouterr().err


def test_without_surface_records_another_body_is_refused():
    layout = consistent_layout(surface_face=None, surface_barycentric=None, surface_point=None,
                               surface_normal=None, surface_offset_mm=None,
                               body=BodyInfo("scan_07", "my.ply", 1700.0))
    with pytest.raises(LayoutError, match=r"body.name: the rest pose needs every marker's surface record or the "
                                          r"default body; got body 'scan_07' and 12 markers without surface"):
        check_layout(layout)


def test_without_surface_records_the_default_body_gives_the_rest_pose():
    from body_models.mesh import load_default_body

    body = load_default_body(1750.0)
    names = list(body.skeleton.segment_names)
    layout = consistent_layout(surface_face=None, surface_barycentric=None, surface_point=None,
                               surface_normal=None, surface_offset_mm=None,
                               body=BodyInfo("default", "embedded", 1750.0))
    x, source = layout_rest_transforms(layout)
    assert source == "body"
    np.testing.assert_allclose(x, body.skeleton.rest_transforms[[names.index(g) for g in GROUPS]], atol=1e-9)
    report = check_layout(layout)
    assert report["rest_pose_from"] == "body" and REQUIRED_KEYS <= set(report)


@pytest.mark.parametrize("keep", [1, 2])
def test_a_group_of_one_or_two_markers_fits_its_surface_records(keep):
    """1 or 2 markers fix no rotation: the fit turns their line (it used to report a 180 mm residual)."""
    full = consistent_layout()
    members = np.flatnonzero(full.marker_group == 1)
    drop = members[keep:]
    keep_idx = np.setdiff1d(np.arange(full.n_markers), drop)
    arrays = {f.name: getattr(full, f.name) for f in dataclasses.fields(full)}
    for name, value in arrays.items():
        if isinstance(value, np.ndarray) and value.shape[:1] == (full.n_markers,):
            arrays[name] = value[keep_idx]
        elif isinstance(value, tuple) and len(value) == full.n_markers:
            arrays[name] = tuple(value[i] for i in keep_idx)
    x, source = layout_rest_transforms(Layout(**arrays))
    layout = Layout(**arrays)
    world = np.einsum("mij,mj->mi", x[layout.marker_group, :3, :3], layout.positions) + x[layout.marker_group, :3, 3]
    np.testing.assert_allclose(world, layout.surface_centres_world(), atol=1e-9)
    np.testing.assert_allclose(x[[0, 2]], rest_transforms()[[0, 2]], atol=1e-9)


def test_check_reports_spreads_visibility_and_the_verdict(tmp_path, capsys):
    path = write_layout(tmp_path / "l.yaml", consistent_layout())
    assert main(["check", str(path), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    for kind in ("congruence", "polyhedron", "mirror", "isosceles"):
        verdict = report["verdict"][kind]
        assert verdict["margin_sigma"] == report[f"{kind}_margin_sigma"]
        assert verdict["margin_mm"] == report[f"{kind}_margin_mm"] and verdict["tolerance_sigma"] == 3.0
        assert verdict["ok"] == (verdict["margin_sigma"] >= 3.0)
    assert report["verdict_ok"] == all(v["ok"] for v in report["verdict"].values())
    assert set(report["group_3_visible_fraction"]) == set(GROUPS)
    assert all(0.0 <= v <= 1.0 for v in report["group_3_visible_fraction"].values())
    assert report["group_spread_mm"]["thigh_l"] > 0 and \
        report["soft_tissue"]["sta_mm"] == 5.0
    assert main(["check", str(path)]) == 0
    text = capsys.readouterr().out
    assert "congruence_margin_sigma" in text and "frames with 3 or more markers seen" in text and "verdict:" in text
    assert main(["check", str(path), "--json", "--no-simulation"]) == 0
    assert "verdict" not in json.loads(capsys.readouterr().out)
    assert main(["check", str(path), "--sta-mm", "-1"]) == 2
    assert "--sta-mm: expected a soft-tissue amplitude in (0, 100] mm, got -1" in capsys.readouterr().err
