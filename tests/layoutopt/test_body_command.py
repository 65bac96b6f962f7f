"""``layoutopt body``: summary, JSON, motions, rendering and bad-input errors."""
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from body_models.mesh import load_default_body
from body_models.meshfiles import write_joint_file
from layoutopt.cli import build_parser, main

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data"
BVH = SHARED / "cmu_bvh"
GROUPS = ["head", "thorax", "pelvis", "upperarm_l", "upperarm_r", "forearm_l", "forearm_r", "thigh_l", "thigh_r", "shank_l", "shank_r"]


def run_json(capsys, *argv):
    assert main(["body", "--json", *argv]) == 0
    out = capsys.readouterr().out
    return json.loads(out)


@pytest.fixture(scope="module")
def user_mesh(tmp_path_factory):
    folder = tmp_path_factory.mktemp("user")
    body = load_default_body()
    mesh = body.to_trimesh()
    mesh.apply_scale(0.001)
    mesh.export(folder / "scan.ply")
    write_joint_file(folder / "joints.yaml", body.joint_centres, units="m")
    return folder


def test_body_json_has_the_eleven_groups(capsys):
    summary = run_json(capsys)
    assert [s["name"] for s in summary["segments"]] == GROUPS
    assert summary["dof"] == 34
    assert 1500 <= summary["height_mm"] <= 2000
    assert summary["n_vertices"] >= 5000
    for seg in summary["segments"]:
        assert seg["n_vertices"] > 150 and seg["area_mm2"] > 30000, seg
    assert "motion" not in summary


def test_body_text_summary_lists_groups(capsys):
    assert main(["body"]) == 0
    out = capsys.readouterr().out
    assert "height 1665.9 mm" in out and "34 degrees of freedom" in out
    for name in GROUPS:
        assert f"\n  {name} " in out


def test_height_scales_the_body(capsys):
    assert run_json(capsys, "--height-mm", "1800")["height_mm"] == pytest.approx(1800.0, abs=0.05)


def test_user_mesh_with_units_and_joints(capsys, user_mesh):
    summary = run_json(capsys, "--mesh", str(user_mesh / "scan.ply"), "--joints", str(user_mesh / "joints.yaml"), "--units", "m")
    assert [s["name"] for s in summary["segments"]] == GROUPS
    assert summary["height_mm"] == pytest.approx(1665.9, abs=0.1)
    assert "scan.ply" in summary["source"]


MPFB2 = SHARED / "makehuman_mpfb2"


@pytest.mark.skipif(not MPFB2.is_dir(), reason=f"../shared/data not found: {MPFB2}")
def test_makehuman_mesh_with_rig_and_weights(capsys):
    summary = run_json(capsys, "--mesh", str(MPFB2 / "base.obj"), "--rig", str(MPFB2 / "rig.cmu_mb.json"), "--weights", str(MPFB2 / "weights.cmu_mb.json"), "--units", "dm", "--up", "y")
    default = run_json(capsys)
    assert [(s["name"], s["n_vertices"]) for s in summary["segments"]] == [(s["name"], s["n_vertices"]) for s in default["segments"]]
    np.testing.assert_allclose([s["area_mm2"] for s in summary["segments"]], [s["area_mm2"] for s in default["segments"]], atol=1.0)
    assert summary["height_mm"] == pytest.approx(default["height_mm"], abs=0.05)


def test_synthetic_motion_summary(capsys):
    summary = run_json(capsys, "--motion", "walk")
    assert summary["motion"]["name"] == "walk"
    assert summary["motion"]["n_frames"] == pytest.approx(summary["motion"]["rate_hz"] * summary["motion"]["duration_s"], abs=1)


@pytest.mark.skipif(not BVH.is_dir(), reason=f"../shared/data not found: {BVH}")
@pytest.mark.parametrize("name", ["cmu_12_01_walk.bvh", "131_01.bvh"])
def test_cmu_bvh_motion_summary(capsys, name):
    motion = run_json(capsys, "--motion", str(BVH / name))["motion"]
    assert motion["n_frames"] > 100
    assert motion["rate_hz"] == pytest.approx(120.0, abs=0.01)
    assert motion["duration_s"] == pytest.approx(motion["n_frames"] / motion["rate_hz"], rel=1e-3)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--mesh", "scan.ply"], r"--mesh scan.ply: expected a joint-centre file with --joints \(or --rig and --weights\), got none"),
        (["--mesh", "scan.ply", "--rig", "r.json"], r"--mesh scan.ply: expected a joint-centre file with --joints \(or --rig and --weights\), got none"),
        (["--mesh", "s.ply", "--joints", "j.yaml", "--rig", "r.json", "--weights", "w.json"], r"--joints: expected either --joints or --rig and --weights, got both"),
        (["--joints", "j.yaml"], r"--joints: expected together with --mesh, got --joints alone"),
        (["--motion", "moonwalk"], r"--motion: expected a synthetic motion \(walk, run, .*\) or a .bvh file, got 'moonwalk'"),
        (["--motion", "missing.bvh"], r"missing.bvh: expected a readable BVH file"),
        (["--units", "m"], r"--units/--up: expected together with --mesh"),
        (["--height-mm", "-3"], r"height_mm: expected a positive height in mm, got -3"),
    ],
)
def test_bad_input_prints_one_error_line_and_exits_2(capsys, argv, message):
    assert main(["body", *argv]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.startswith("layoutopt: error: ")
    assert len(captured.err.strip().splitlines()) == 1
    import re

    assert re.search(message, captured.err), captured.err


def test_mesh_in_metres_without_units_points_to_units(capsys, user_mesh):
    assert main(["body", "--mesh", str(user_mesh / "scan.ply"), "--joints", str(user_mesh / "joints.yaml")]) == 2
    err = capsys.readouterr().err
    assert "scan.ply: expected a body 500 to 2500 mm tall, got 1.666 mm (read as mm); it looks like metres: pass --units m" in err


def test_bad_joint_yaml_is_an_error_not_a_traceback(capsys, user_mesh, tmp_path):
    (tmp_path / "bad.yaml").write_text("joints:\n  pelvis: [0, 0\n")
    assert main(["body", "--mesh", str(user_mesh / "scan.ply"), "--joints", str(tmp_path / "bad.yaml"), "--units", "m"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("layoutopt: error: ") and "bad.yaml: line" in err and "expected valid YAML" in err


def test_parser_registers_subcommands_from_modules():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert "body" in sub.choices
    assert main([]) == 2  # no subcommand: help on stderr


@pytest.mark.render
def test_render_writes_a_png_coloured_by_group(tmp_path, capsys):
    out = tmp_path / "body.png"
    summary = run_json(capsys, "--render", str(out))
    assert summary["render"] == str(out)
    image = _read_png(out)
    assert image.shape[0] >= 500 and image.shape[1] >= 1000
    from body_models.viz import group_colours

    body_colours = np.round(group_colours(GROUPS) * 255)
    pixels = image[..., :3].reshape(-1, 3).astype(float)
    # Shading changes brightness, not hue: count pixels near each group colour's direction.
    direction = pixels / np.maximum(np.linalg.norm(pixels, axis=1, keepdims=True), 1)
    for colour in body_colours[[0, 1, 7]]:  # head, thorax, thigh_l
        target = colour / np.linalg.norm(colour)
        assert np.mean(direction @ target > 0.995) > 0.002


@pytest.mark.render
@pytest.mark.skipif(not BVH.is_dir(), reason=f"../shared/data not found: {BVH}")
def test_render_pose_strip_of_the_cmu_walk(tmp_path, capsys):
    out = tmp_path / "walk.png"
    summary = run_json(capsys, "--motion", str(BVH / "cmu_12_01_walk.bvh"), "--render", str(out))
    assert summary["motion"]["n_frames"] == 524
    image = _read_png(out)
    assert image.shape[1] >= 6 * 250  # six poses side by side


def _read_png(path):
    import matplotlib.image

    return matplotlib.image.imread(str(path)) * 255


@pytest.mark.skipif(shutil.which("layoutopt") is None, reason="the layoutopt console script is not installed")
def test_console_script_reports_errors_without_traceback(tmp_path):
    result = subprocess.run(["layoutopt", "body", "--mesh", str(tmp_path / "none.obj"), "--joints", str(tmp_path / "j.yaml")], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    assert result.stderr.startswith("layoutopt: error: ") and "Traceback" not in result.stderr
    assert "none.obj: expected a mesh file, got no such file" in result.stderr


def test_module_runs_as_a_script():
    result = subprocess.run([sys.executable, "-m", "layoutopt.cli", "body", "--json"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["dof"] == 34
