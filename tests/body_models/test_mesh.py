"""The default body, scaling, and loading a user's mesh (body_models.mesh)."""
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from body_models.mesh import REQUIRED_JOINTS, Body, BodyModelError, default_body_arrays, load_body_mesh, load_default_body, scale_body
from body_models.meshfiles import check_height, read_joint_file, write_joint_file
from body_models.segments import segment_areas

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data"
MPFB2 = SHARED / "makehuman_mpfb2"

GROUPS = ("head", "thorax", "pelvis", "upperarm_l", "upperarm_r", "forearm_l", "forearm_r", "thigh_l", "thigh_r", "shank_l", "shank_r")
# Measured on the default body (vertices, area in cm^2), pinned within a tolerance.
EXPECTED = {
    "head": (4293, 1685), "thorax": (1351, 3703), "pelvis": (213, 987),
    "upperarm_l": (283, 614), "upperarm_r": (283, 614), "forearm_l": (248, 430), "forearm_r": (248, 430),
    "thigh_l": (338, 1920), "thigh_r": (339, 1924), "shank_l": (229, 992), "shank_r": (230, 994),
}  # fmt: skip


@pytest.fixture(scope="module")
def body():
    return load_default_body()


@pytest.fixture(scope="module")
def exported(body, tmp_path_factory):
    """The default body written as an OBJ with a joint-centre YAML file."""
    folder = tmp_path_factory.mktemp("exported")
    body.to_trimesh().export(folder / "body.obj")
    write_joint_file(folder / "joints.yaml", body.joint_centres)
    return folder


def test_package_data_has_the_documented_arrays():
    data = default_body_arrays()
    assert data["vertices"].shape == (13380, 3) and data["vertices"].dtype == np.float32
    assert data["faces"].dtype == np.int32 and data["faces"].shape[1] == 3 and data["faces"].max() == 13379
    assert data["bone_names"].shape == (31,) and "Hips" in data["bone_names"]
    assert data["bone_parents"].dtype == np.int32 and (data["bone_parents"] == -1).sum() == 1
    assert data["bone_heads"].shape == data["bone_tails"].shape == (31, 3)
    assert data["skin_bone_index"].dtype == np.int16 and data["skin_bone_index"].shape == (13380, 4)
    np.testing.assert_allclose(data["skin_bone_weight"].sum(axis=1), 1.0, atol=1e-5)
    assert len(data["joint_names"]) == len(data["joint_centres"]) > 100
    assert "joint-pelvis" in data["joint_names"]


def test_default_body_is_a_watertight_person_standing_on_the_floor(body):
    assert body.n_vertices == 13380
    assert body.group_names == GROUPS
    assert abs(body.height_mm - 1666.0) < 5.0
    mesh = body.to_trimesh()
    assert mesh.is_watertight and mesh.volume > 0  # outward-facing triangles
    assert 45e6 < mesh.volume < 70e6  # 45 to 70 litres
    assert body.vertices[:, 2].min() == pytest.approx(0.0, abs=1e-6)
    np.testing.assert_allclose(body.joint_centres["pelvis"][:2], 0.0, atol=1e-3)
    # Facing -Y: the face is in front of the back of the head; the left is at +X.
    head = body.vertices[body.group_mask("head")]
    assert head[:, 1].min() < -120 and head[:, 1].max() < 80
    assert body.vertices[body.group_mask("upperarm_l"), 0].min() > 100
    assert body.vertices[body.group_mask("thigh_r"), 0].max() < 0
    assert body.joint_centres["head_top"][2] > body.joint_centres["neck"][2] > body.joint_centres["pelvis"][2] > body.joint_centres["knee_l"][2]


def test_groups_have_the_measured_vertex_counts_and_areas(body):
    areas = segment_areas(body.vertices, body.faces, body.vertex_group, body.n_groups)
    for g, name in enumerate(body.group_names):
        n_expected, area_expected = EXPECTED[name]
        assert abs((body.vertex_group == g).sum() - n_expected) <= 0.03 * n_expected, name
        assert areas[g] / 100 == pytest.approx(area_expected, rel=0.03), name
    # Hands and feet carry no group.
    assert 4000 < (body.vertex_group < 0).sum() < 6000


def test_groups_are_mirror_symmetric(body):
    mirrored = body.vertices * [-1, 1, 1]
    _, partner = cKDTree(body.vertices).query(mirrored)
    pairs = {"upperarm_l": "upperarm_r", "forearm_l": "forearm_r", "thigh_l": "thigh_r", "shank_l": "shank_r"}
    for left, right in pairs.items():
        mask = body.group_mask(left)
        assert np.mean(body.vertex_group[partner[mask]] == body.group_names.index(right)) > 0.95


def test_skin_weights_are_over_skeleton_segments_and_sum_to_one(body):
    n_segments = len(body.skeleton.segment_names)
    assert body.skin_index.min() >= 0 and body.skin_index.max() < n_segments
    np.testing.assert_allclose(body.skin_weight.sum(axis=1), 1.0, atol=1e-9)
    assert np.all(np.diff(body.skin_weight, axis=1) <= 1e-12)  # largest first
    grouped = body.vertex_group >= 0
    dominant = body.skin_index[grouped, 0]
    assert np.mean(dominant == body.group_segment[body.vertex_group[grouped]]) > 0.97


def test_joint_bands_lie_at_group_boundaries(body):
    band = body.vertex_joint_band
    assert 0.05 < band.mean() < 0.3
    for g, name in enumerate(body.group_names):
        members = body.vertex_group == g
        assert 0 < band[members].sum() < members.sum(), name
    # Every band vertex is within the band width of a vertex of another region.
    tree = cKDTree(body.vertices[~band & (body.vertex_group >= 0)])
    knee = body.joint_centres["knee_l"]
    near_knee = body.group_mask("thigh_l") & (np.abs(body.vertices[:, 2] - knee[2]) < 15)
    assert band[near_knee].all()
    mid_thigh = body.group_mask("thigh_l") & (np.abs(body.vertices[:, 2] - 0.5 * (knee[2] + body.joint_centres["hip_l"][2])) < 15)
    assert not band[mid_thigh].any() and tree.n > 0


def test_body_is_frozen_and_checks_shapes(body):
    with pytest.raises(AttributeError):
        body.height_mm = 1.0
    with pytest.raises(ValueError):
        body.vertices[0, 0] = 1.0
    with pytest.raises(BodyModelError, match=r"Body: expected vertex_group of shape \(13380,\), got \(3,\)"):
        Body(body.vertices, body.faces, body.skeleton, body.group_names, np.zeros(3), body.vertex_joint_band, body.skin_index, body.skin_weight, 1.0, "x")
    with pytest.raises(BodyModelError, match=r"Body.group_mask: expected one of \['head'.*got 'hand_l'"):
        body.group_mask("hand_l")


# --------------------------------------------------------------------------- scaling


@settings(max_examples=8, deadline=None)
@given(height=st.floats(1000.0, 2200.0))
def test_scaling_to_a_height_gives_that_height_uniformly(height):
    base = load_default_body()
    scaled = load_default_body(height)
    assert scaled.height_mm == pytest.approx(height, abs=1e-6)
    factor = height / base.height_mm
    np.testing.assert_allclose(scaled.vertices, base.vertices * factor, atol=1e-6 * height)
    np.testing.assert_allclose(scaled.joint_centres["knee_l"], base.joint_centres["knee_l"] * factor, atol=1e-6 * height)
    np.testing.assert_array_equal(scaled.vertex_group, base.vertex_group)


def test_segment_scale_lengthens_a_segment_and_carries_its_children(body):
    knee, ankle = body.joint_centres["knee_l"], body.joint_centres["ankle_l"]
    shank = np.linalg.norm(ankle - knee)
    scaled = scale_body(body, segment_scale={"shank_l": 1.2, "shank_r": 1.2})
    assert scaled.height_mm == pytest.approx(body.height_mm + 0.2 * abs(knee[2] - ankle[2]), abs=2.0)
    new_shank = np.linalg.norm(scaled.joint_centres["ankle_l"] - scaled.joint_centres["knee_l"])
    assert new_shank == pytest.approx(1.2 * shank, rel=1e-6)
    # The thigh keeps its length; the foot keeps its shape.
    thigh = lambda b: np.linalg.norm(b.joint_centres["knee_l"] - b.joint_centres["hip_l"])  # noqa: E731
    assert thigh(scaled) == pytest.approx(thigh(body), rel=1e-6)
    foot = lambda b: np.linalg.norm(b.joint_centres["toe_l"] - b.joint_centres["ankle_l"])  # noqa: E731
    assert foot(scaled) == pytest.approx(foot(body), rel=1e-6)
    assert scaled.to_trimesh().is_watertight


def test_girth_scale_widens_a_segment_about_its_bone(body):
    scaled = load_default_body(segment_scale=None, girth_scale={"thigh_l": 1.3})
    thigh = body.skeleton.segment_names.index("thigh_l")
    mask = (body.skin_index[:, 0] == thigh) & (body.skin_weight[:, 0] == 1.0)  # rigidly on the thigh
    assert mask.sum() > 50
    hip, knee = body.joint_centres["hip_l"], body.joint_centres["knee_l"]
    axis = (knee - hip) / np.linalg.norm(knee - hip)

    def radius(vertices):
        rel = vertices[mask] - hip
        return np.linalg.norm(rel - np.outer(rel @ axis, axis), axis=1)

    np.testing.assert_allclose(radius(scaled.vertices), 1.3 * radius(body.vertices), rtol=1e-6)
    assert scaled.height_mm == pytest.approx(body.height_mm, abs=1e-6)
    np.testing.assert_allclose(scaled.vertices[body.group_mask("thigh_r")], body.vertices[body.group_mask("thigh_r")], atol=1e-6)


def test_bad_scale_factors_are_named(body):
    with pytest.raises(BodyModelError, match=r"segment_scale: expected keys among the skeleton segments \[.*\], got unknown \['leg'\]"):
        scale_body(body, segment_scale={"leg": 1.1})
    with pytest.raises(BodyModelError, match=r"girth_scale: expected positive finite factors"):
        scale_body(body, girth_scale=-1.0)
    with pytest.raises(BodyModelError, match=r"height_mm: expected a positive height in mm, got -5"):
        load_default_body(-5)


# --------------------------------------------------------------------------- user meshes


def test_user_mesh_with_joint_file_segments_like_the_weights(body, exported):
    loaded = load_body_mesh(exported / "body.obj", joints=exported / "joints.yaml")
    assert loaded.n_vertices == body.n_vertices
    np.testing.assert_allclose(loaded.vertices, body.vertices, atol=1e-3)
    assert loaded.group_names == body.group_names
    assert np.mean(loaded.vertex_group == body.vertex_group) > 0.9
    for g in range(loaded.n_groups):
        assert (loaded.vertex_group == g).sum() > 0.6 * (body.vertex_group == g).sum()
    np.testing.assert_allclose(loaded.skin_weight.sum(axis=1), 1.0)
    assert np.mean(loaded.skin_index[:, 0] == body.skin_index[:, 0]) > 0.9
    np.testing.assert_allclose(loaded.skeleton.rest_transforms, body.skeleton.rest_transforms, atol=1e-3)
    assert 0.05 < loaded.vertex_joint_band.mean() < 0.4


@pytest.mark.parametrize("suffix", [".ply", ".stl", ".glb"])
def test_other_mesh_formats_load(body, exported, suffix):
    path = exported / f"body{suffix}"
    body.to_trimesh().export(path)
    loaded = load_body_mesh(path, joints=exported / "joints.yaml")
    assert loaded.height_mm == pytest.approx(body.height_mm, abs=0.01)
    _, nearest = cKDTree(body.vertices).query(loaded.vertices)
    assert np.mean(loaded.vertex_group == body.vertex_group[nearest]) > 0.9


def test_units_of_mesh_and_joint_file_are_converted(body, exported, tmp_path):
    mesh = body.to_trimesh()
    mesh.apply_scale(0.001)
    mesh.export(tmp_path / "metres.obj")
    write_joint_file(tmp_path / "joints_cm.yaml", body.joint_centres, units="cm")
    loaded = load_body_mesh(tmp_path / "metres.obj", joints=tmp_path / "joints_cm.yaml", units="m")
    assert loaded.height_mm == pytest.approx(body.height_mm, abs=0.01)
    assert np.mean(loaded.vertex_group == body.vertex_group) > 0.9


def test_y_up_mesh_is_turned_when_told(body, tmp_path, exported):
    mesh = body.to_trimesh()
    mesh.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0]))  # Z up -> Y up
    mesh.export(tmp_path / "yup.obj")
    with pytest.raises(BodyModelError, match=r"yup.obj: expected Z up .* it looks Y-up: pass --up y"):
        load_body_mesh(tmp_path / "yup.obj", joints=exported / "joints.yaml")
    loaded = load_body_mesh(tmp_path / "yup.obj", joints=exported / "joints.yaml", up="y")
    np.testing.assert_allclose(loaded.vertices, body.vertices, atol=1e-3)


@pytest.mark.skipif(not MPFB2.is_dir(), reason=f"../shared/data not found: {MPFB2}")
def test_makehuman_mesh_with_rig_and_weights_reproduces_the_default_body(body):
    loaded = load_body_mesh(MPFB2 / "base.obj", rig=MPFB2 / "rig.cmu_mb.json", weights=MPFB2 / "weights.cmu_mb.json", units="dm", up="y")
    np.testing.assert_allclose(loaded.vertices, body.vertices, atol=0.01)
    np.testing.assert_array_equal(loaded.vertex_group, body.vertex_group)
    np.testing.assert_allclose(loaded.skeleton.rest_transforms, body.skeleton.rest_transforms, atol=0.01)


# --------------------------------------------------------------------------- bad input


def test_height_check_names_the_units_it_looks_like():
    with pytest.raises(BodyModelError, match=r"scan.obj: expected a body 500 to 2500 mm tall, got 1.7 mm \(read as mm\); it looks like metres: pass --units m"):
        check_height(1.7, None, "scan.obj")
    with pytest.raises(BodyModelError, match=r"got 17 mm \(read as mm\); it looks like decimetres: pass --units dm"):
        check_height(17.0, None, "scan.obj")
    with pytest.raises(BodyModelError, match=r"got 1\.7e\+04 mm \(read as cm\); it looks like millimetres: pass --units mm"):
        check_height(17000.0, "cm", "scan.obj")
    check_height(1700.0, "mm", "scan.obj")


def test_mesh_in_metres_read_as_mm_says_so(body, exported, tmp_path):
    mesh = body.to_trimesh()
    mesh.apply_scale(0.001)
    mesh.export(tmp_path / "metres.ply")
    with pytest.raises(BodyModelError, match=r"metres.ply: expected a body 500 to 2500 mm tall, got 1.666 mm .* looks like metres: pass --units m"):
        load_body_mesh(tmp_path / "metres.ply", joints=exported / "joints.yaml")
    mesh = body.to_trimesh()
    mesh.apply_scale(0.01)
    mesh.export(tmp_path / "dm.ply")
    with pytest.raises(BodyModelError, match=r"got 16.66 mm .* looks like decimetres: pass --units dm"):
        load_body_mesh(tmp_path / "dm.ply", joints=exported / "joints.yaml")


def test_mesh_without_faces_is_refused(tmp_path, exported):
    trimesh.PointCloud(np.random.default_rng(0).random((10, 3))).export(tmp_path / "points.ply")
    with pytest.raises(BodyModelError, match=r"points.ply: expected a surface mesh with triangles, got \d+ vertices and no faces"):
        load_body_mesh(tmp_path / "points.ply", joints=exported / "joints.yaml")


def test_several_bodies_are_refused(body, tmp_path, exported):
    one = body.to_trimesh()
    two = one.copy()
    two.apply_translation([1500.0, 0, 0])
    trimesh.util.concatenate([one, two]).export(tmp_path / "two.obj")
    with pytest.raises(BodyModelError, match=r"two.obj: expected one connected body, got 2 disconnected pieces \(vertices per piece: \[13380, 13380\]\)"):
        load_body_mesh(tmp_path / "two.obj", joints=exported / "joints.yaml")


def test_missing_file_and_missing_segmentation_source_are_named(tmp_path, exported):
    with pytest.raises(BodyModelError, match=r"nothing.obj: expected a mesh file, got no such file"):
        load_body_mesh(tmp_path / "nothing.obj", joints=exported / "joints.yaml")
    with pytest.raises(BodyModelError, match=r"body.obj: expected a joint-centre file \(joints=, --joints\) or an MPFB2 rig and weights"):
        load_body_mesh(exported / "body.obj")
    with pytest.raises(BodyModelError, match=r"expected units one of \['cm', 'dm', 'm', 'mm'\], got 'inch'"):
        load_body_mesh(exported / "body.obj", joints=exported / "joints.yaml", units="inch")


def test_joint_file_missing_joints_lists_them(tmp_path, body):
    joints = {k: v for k, v in body.joint_centres.items() if k not in ("knee_l", "toe_r")}
    write_joint_file(tmp_path / "j.yaml", joints)
    with pytest.raises(BodyModelError, match=r"j.yaml: expected the joints \[.*'pelvis'.*\]; missing \['knee_l', 'toe_r'\]"):
        read_joint_file(tmp_path / "j.yaml")
    assert set(REQUIRED_JOINTS) <= set(body.joint_centres)


def test_joint_file_bad_yaml_names_the_line(tmp_path):
    (tmp_path / "bad.yaml").write_text("units: mm\njoints:\n  pelvis: [0, 0, 900]\n  lumbar: [0, 0, 950\n  neck: [0, 0, 1400]\n")
    with pytest.raises(BodyModelError, match=r"bad.yaml: line \d+: expected valid YAML, got a parse error"):
        read_joint_file(tmp_path / "bad.yaml")
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    with pytest.raises(BodyModelError, match=r"list.yaml: expected a mapping with 'joints: \{name: \[x, y, z\]\}' .*got list"):
        read_joint_file(tmp_path / "list.yaml")
    (tmp_path / "two.yaml").write_text("joints:\n  pelvis: [0, 900]\n")
    with pytest.raises(BodyModelError, match=r"two.yaml: joints.pelvis: expected three numbers \[x, y, z\], got \[0, 900\]"):
        read_joint_file(tmp_path / "two.yaml")
    (tmp_path / "units.yaml").write_text("units: furlong\njoints:\n  pelvis: [0, 0, 900]\n")
    with pytest.raises(BodyModelError, match=r"units.yaml: units: expected units one of .* got 'furlong'"):
        read_joint_file(tmp_path / "units.yaml")


def test_joint_file_in_other_units_than_the_mesh_is_caught(body, exported, tmp_path):
    write_joint_file(tmp_path / "j.yaml", {k: v * 1000 for k, v in body.joint_centres.items()})  # says mm, is wrong
    with pytest.raises(BodyModelError, match=r"j.yaml: expected joint centres inside the mesh's bounds .* check the units of both files"):
        load_body_mesh(exported / "body.obj", joints=tmp_path / "j.yaml")


def test_rig_input_errors_are_named(exported, tmp_path):
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=850.0)
    sphere.apply_translation([0, 0, 850.0])
    sphere.export(tmp_path / "ball.obj")
    (tmp_path / "rig.json").write_text("{")
    (tmp_path / "weights.json").write_text("{}")
    with pytest.raises(BodyModelError, match=r"ball.obj: expected a mesh with the MakeHuman body topology for the rig \(at least 13380 vertices\), got 642"):
        load_body_mesh(tmp_path / "ball.obj", rig=tmp_path / "rig.json", weights=tmp_path / "weights.json")
    with pytest.raises(BodyModelError, match=r"rig.json: line 1: expected valid MPFB2 rig JSON, got Expecting property name"):
        load_body_mesh(exported / "body.obj", rig=tmp_path / "rig.json", weights=tmp_path / "weights.json")
    (tmp_path / "rig.json").write_text('{"Hips": {"head": {"strategy": "GUESS"}, "tail": {}}}')
    with pytest.raises(BodyModelError, match=r"rig.json: Hips.head: expected strategy CUBE, MEAN or VERTEX, got 'GUESS'"):
        load_body_mesh(exported / "body.obj", rig=tmp_path / "rig.json", weights=tmp_path / "weights.json")


@pytest.mark.skipif(not MPFB2.is_dir(), reason=f"../shared/data not found: {MPFB2}")
def test_weights_for_unknown_bones_are_named(exported, tmp_path):
    (tmp_path / "weights.json").write_text('{"weights": {"Tail": [[0, 1.0]]}}')
    with pytest.raises(BodyModelError, match=r"weights.json: expected weights for the rig's bones, got unknown bones \['Tail'\]"):
        load_body_mesh(exported / "body.obj", rig=MPFB2 / "rig.cmu_mb.json", weights=tmp_path / "weights.json")
    (tmp_path / "weights.json").write_text('{"weights": {"Head": [[0, 1.0]]}}')
    with pytest.raises(BodyModelError, match=r"weights.json: expected a weight on every body vertex, got 13379 vertices without \(first: \[1, 2, 3, 4, 5\]\)"):
        load_body_mesh(exported / "body.obj", rig=MPFB2 / "rig.cmu_mb.json", weights=tmp_path / "weights.json")


@settings(max_examples=3, deadline=None)
@given(offset=st.tuples(*[st.floats(-2000, 2000)] * 3), seed=st.integers(0, 2**16))
def test_joint_file_segmentation_is_invariant_to_translation_and_vertex_order(offset, seed, tmp_path_factory):
    body = load_default_body()
    folder = tmp_path_factory.mktemp("moved")
    order = np.random.default_rng(seed).permutation(body.n_vertices)
    inverse = np.argsort(order)
    mesh = trimesh.Trimesh(body.vertices[order] + offset, inverse[body.faces], process=False)
    mesh.export(folder / "moved.ply")
    write_joint_file(folder / "moved.yaml", {k: v + offset for k, v in body.joint_centres.items()})
    reference = load_body_mesh_cached(body)
    moved = load_body_mesh(folder / "moved.ply", joints=folder / "moved.yaml")
    np.testing.assert_allclose(moved.vertices, reference.vertices[order], atol=1e-3)  # put back on the floor, pelvis over the origin
    # Float rounding of the files (PLY float32) may tip a small label island at a threshold of
    # the island cleaning (seen: 84 foot vertices for a 1.2 mm shift), never more.
    assert np.mean(moved.vertex_group != reference.vertex_group[order]) < 0.01
    assert np.mean(moved.vertex_joint_band != reference.vertex_joint_band[order]) < 0.01


_REFERENCE = {}


def load_body_mesh_cached(body):
    """The default body reloaded through its OBJ and joint file (once per session)."""
    if "body" not in _REFERENCE:
        import tempfile

        with tempfile.TemporaryDirectory() as folder:
            body.to_trimesh().export(Path(folder) / "b.ply")
            write_joint_file(Path(folder) / "b.yaml", body.joint_centres)
            _REFERENCE["body"] = load_body_mesh(Path(folder) / "b.ply", joints=Path(folder) / "b.yaml")
    return _REFERENCE["body"]


@pytest.mark.parametrize("height, hint", [(10.0, ""), (1.75, r" \(in m\? 1.75 m is 1750 mm\)"),
                                          (175.0, r" \(in cm\? 175 cm is 1750 mm\)"), (90000.0, "")])
def test_a_height_that_is_no_persons_is_refused_naming_the_parameter(height, hint):
    """--height-mm 10 used to fail deep in the regions file; now the height itself is refused."""
    with pytest.raises(BodyModelError, match=rf"^height_mm: expected a person's height, 500 to 2500 mm, got {height:g} mm{hint}$"):
        load_default_body(height)


def test_an_inward_wound_mesh_is_turned_outward(body, exported, tmp_path):
    """A mesh whose winding is reversed used to put every marker 7 mm inside the skin."""
    import trimesh

    inward = trimesh.Trimesh(body.vertices, body.faces[:, ::-1], process=False)
    inward.export(tmp_path / "inward.obj")
    with pytest.warns(UserWarning, match=r"inward.obj: the faces were wound inward .* flipped"):
        loaded = load_body_mesh(tmp_path / "inward.obj", joints=exported / "joints.yaml")
    np.testing.assert_array_equal(loaded.faces, body.faces)  # the default body's own outward winding
    assert loaded.to_trimesh().volume > 0
