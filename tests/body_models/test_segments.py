"""Group definitions, vertex groups, joint bands, areas and subdivision (body_models.segments)."""
import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from body_models import segments
from body_models.mesh import BodyModelError, load_default_body
from body_models.segments import (
    GroupDefinitionError,
    clean_label_islands,
    joint_band_mask,
    load_group_definitions,
    parse_group_definitions,
    point_segment_distances,
    segment_areas,
    segment_frames,
    skin_weights_from_bones,
    subdivide_body,
    top_weights,
    vertex_areas,
    vertex_groups_from_bones,
)
from body_models.skeleton import build_skeleton, demo_joint_centres


@pytest.fixture(scope="module")
def body():
    return load_default_body()


@pytest.fixture(scope="module")
def default_yaml():
    from importlib import resources

    return yaml.safe_load(resources.files("body_models").joinpath("data/groups.yaml").read_text())


def test_default_definitions_cover_every_rig_bone_once(body):
    definitions = load_group_definitions()
    from body_models.mesh import default_body_arrays

    bones = sorted(str(b) for b in default_body_arrays()["bone_names"])
    assert sorted(b for bs in definitions.skin_segments.values() for b in bs) == bones
    assert set(definitions.skin_segments) == set(body.skeleton.segment_names)
    assert definitions.group_segment == definitions.group_names  # each group on its own segment
    assert set(definitions.required_joints) <= set(body.joint_centres)


def test_groups_can_be_merged_and_added_in_the_yaml(tmp_path, default_yaml):
    data = dict(default_yaml)
    groups = dict(data["groups"])
    groups["leg_l"] = {"segment": "thigh_l", "bones": groups.pop("thigh_l")["bones"] + groups.pop("shank_l")["bones"]}
    groups["hand_l"] = {"segment": "forearm_l", "bones": ["LeftHand", "LeftFingerBase", "LeftHandFinger1", "LThumb"]}
    groups["foot_l"] = {"segment": "foot_l", "bones": ["LeftFoot", "LeftToeBase"]}
    data["groups"] = groups
    path = tmp_path / "groups.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    default = load_default_body()
    custom = load_default_body(groups=path)
    assert custom.group_names[-3:] == ("leg_l", "hand_l", "foot_l")
    leg = custom.group_mask("leg_l")
    assert leg.sum() == pytest.approx(default.group_mask("thigh_l").sum() + default.group_mask("shank_l").sum(), abs=20)
    assert custom.group_mask("hand_l").sum() > 1000 and custom.group_mask("foot_l").sum() > 800
    assert custom.group_segment[custom.group_names.index("hand_l")] == custom.skeleton.segment_names.index("forearm_l")
    assert (custom.vertex_group < 0).sum() < (default.vertex_group < 0).sum() - 2000
    np.testing.assert_allclose(segment_frames(custom)[custom.group_names.index("hand_l")], custom.skeleton.rest_transforms[5])


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d["skin_segments"]["thorax"].append("Hips"), r"skin_segments: rig bone 'Hips' listed under both 'pelvis' and 'thorax'; expected each bone once"),
        (lambda d: d["groups"]["head"].update(segment="skull"), r"groups.head.segment: expected one of \[.*'pelvis'.*\], got 'skull'"),
        (lambda d: d["groups"]["head"].pop("bones"), r"groups.head: expected a key 'bones', got \['segment'\]"),
        (lambda d: d.pop("skin_segments"), r"top level: expected a key 'skin_segments'"),
        (lambda d: d.update(joint_band_mm="wide"), r"top level.joint_band_mm: expected a number, got 'wide'"),
        (lambda d: d.update(ungrouped_bones=["tail"]), r"ungrouped_bones: expected names of joint_bones, got unknown \['tail'\]"),
    ],
)
def test_bad_group_definitions_are_named(default_yaml, change, message):
    data = yaml.safe_load(yaml.safe_dump(default_yaml))
    change(data)
    with pytest.raises(GroupDefinitionError, match=r"my.yaml: " + message):
        parse_group_definitions(data, "my.yaml")


def test_bad_group_files_are_named(tmp_path):
    (tmp_path / "broken.yaml").write_text("groups: [unclosed\n")
    with pytest.raises(GroupDefinitionError, match=r"broken.yaml: expected valid YAML, got a parse error"):
        load_group_definitions(tmp_path / "broken.yaml")
    with pytest.raises(GroupDefinitionError, match=r"absent.yaml: expected a readable groups YAML file"):
        load_group_definitions(tmp_path / "absent.yaml")
    (tmp_path / "list.yaml").write_text("- a\n")
    with pytest.raises(GroupDefinitionError, match=r"list.yaml: expected a mapping at the top level, got list"):
        load_group_definitions(tmp_path / "list.yaml")


def test_a_rig_bone_without_segment_is_named(default_yaml):
    data = yaml.safe_load(yaml.safe_dump(default_yaml))
    data["skin_segments"]["head"].remove("Neck1")
    definitions = parse_group_definitions(data, "my.yaml")
    with pytest.raises(GroupDefinitionError, match=r"my.yaml: skin_segments: expected rig bone 'Neck1' under one of the skeleton segments"):
        segments.segment_skin_weights(["Neck1"], [[0]], [[1.0]], ["head"], definitions)


# --------------------------------------------------------------------------- laws of the helpers


@settings(max_examples=40, deadline=None)
# subnormal weights (5e-324) underflow to 0 when renormalised: a weight that small is no influence
@given(arrays(np.float64, st.tuples(st.integers(1, 6), st.integers(1, 9)),
              elements=st.floats(0.0, 1.0, allow_subnormal=False)))
def test_top_weights_keeps_the_largest_and_sums_to_one(dense):
    dense = dense.copy()
    dense[:, 0] += 1e-3  # at least one positive weight per row
    index, weight = top_weights(dense)
    np.testing.assert_allclose(weight.sum(axis=1), 1.0)
    assert np.all(np.diff(weight, axis=1) <= 1e-15)
    for row, idx, w in zip(dense, index, weight):
        used = w > 0
        positive = np.sort(row[row > 0])[::-1][:4]
        np.testing.assert_allclose(row[idx[used]], positive)  # the largest, largest first
        np.testing.assert_allclose(w[used], positive / positive.sum())
        assert np.all(idx[~used] == idx[0])  # unused slots repeat the first


@settings(max_examples=30, deadline=None)
@given(arrays(np.float64, (5, 3), elements=st.floats(-100, 100)), arrays(np.float64, (2, 3, 3), elements=st.floats(-100, 100)))
def test_point_segment_distances_match_dense_sampling(points, bones):
    starts, ends = bones[0], bones[1]
    got = point_segment_distances(points, starts, ends)
    t = np.linspace(0.0, 1.0, 4001)
    samples = starts[None] + t[:, None, None] * (ends - starts)[None]  # (N, B, 3)
    naive = np.linalg.norm(points[:, None, None] - samples[None], axis=-1).min(axis=1)
    assert np.all(got <= naive + 1e-9)
    step = np.linalg.norm(ends - starts, axis=1) / 4000
    assert np.all(naive - got <= step[None] + 1e-9)


def test_clean_label_islands_removes_small_pieces_only():
    # A strip of 12 vertices: labels 0 x5, 1 (an island of one), 0 x2, 2 x4.
    faces = np.array([[i, i + 1, i + 2] for i in range(10)])
    labels = np.array([0, 0, 0, 0, 0, 1, 0, 0, 2, 2, 2, 2])
    assert clean_label_islands(labels, faces, 2).tolist() == [0] * 8 + [2] * 4
    assert clean_label_islands(labels, faces, 1).tolist() == labels.tolist()


def test_areas_add_up_to_the_surface(body):
    mesh = body.to_trimesh()
    per_vertex = vertex_areas(body.vertices, body.faces)
    assert per_vertex.sum() == pytest.approx(mesh.area, rel=1e-9)
    groups = segment_areas(body.vertices, body.faces, body.vertex_group, body.n_groups)
    ungrouped = per_vertex[body.vertex_group < 0].sum()
    assert groups.sum() + ungrouped == pytest.approx(mesh.area, rel=1e-9)
    assert 1.4e6 < mesh.area < 1.9e6  # 1.4 to 1.9 m^2, an adult's skin area


def test_joint_band_width_zero_is_empty_and_grows_with_width(body):
    args = (body.vertices, body.vertex_group, body.skin_index[:, 0], body.group_segment, body.skeleton.segment_parents)
    assert not joint_band_mask(*args, 0.0).any()
    narrow, wide = joint_band_mask(*args, 15.0), joint_band_mask(*args, 45.0)
    assert narrow.sum() < wide.sum() and not (narrow & ~wide).any()


def test_joint_spheres_cover_the_skin_over_a_joint():
    # Two regions split along x = 0; a joint centre at depth 10 below a point at x = 20.
    x = np.linspace(-100, 100, 201)
    vertices = np.c_[x, np.zeros_like(x), np.zeros_like(x)]
    group = (x > 0).astype(int)
    centre = np.array([[20.0, 0.0, -10.0]])
    mask = joint_band_mask(vertices, group, group, [0, 1], [-1, 0], 5.0, joint_centres=centre)
    # Boundary band: within 5 of the other region (x = 0 | x = 1); the sphere reaches depth 10 + 5 = 15.
    inside = ((x >= -4) & (x <= 5)) | (np.hypot(x - 20.0, 10.0) <= 15.0)
    np.testing.assert_array_equal(mask, inside)


# --------------------------------------------------------------------------- nearest-bone segmentation


def test_points_on_a_bone_go_to_that_bone():
    joints = demo_joint_centres()
    definitions = load_group_definitions()
    skeleton = build_skeleton(joints)
    mid = lambda a, b: 0.5 * (joints[a] + joints[b])  # noqa: E731
    points = np.array([mid("hip_l", "knee_l"), mid("knee_r", "ankle_r"), mid("shoulder_l", "elbow_l"), mid("neck", "head_top"), mid("ankle_l", "toe_l"), joints["wrist_r"] + [0, -30, -60]])
    groups = vertex_groups_from_bones(points, joints, definitions)
    names = [definitions.group_names[g] if g >= 0 else None for g in groups]
    assert names == ["thigh_l", "shank_r", "upperarm_l", "head", None, None]
    index, weight = skin_weights_from_bones(points, joints, skeleton.segment_names, definitions)
    segs = [skeleton.segment_names[i] for i in index[:, 0]]
    assert segs == ["thigh_l", "shank_r", "upperarm_l", "head", "foot_l", "forearm_r"]
    np.testing.assert_allclose(weight[:4, 0], 1.0)


def test_bone_skin_weights_blend_continuously_across_a_joint():
    joints = demo_joint_centres()
    definitions = load_group_definitions()
    skeleton = build_skeleton(joints)
    knee = joints["knee_l"]
    thigh_dir = (joints["hip_l"] - knee) / np.linalg.norm(joints["hip_l"] - knee)
    # Points 60 mm in front of the bones, from 100 mm above the knee to 100 mm below it.
    offsets = np.linspace(-100.0, 100.0, 201)
    points = knee + offsets[:, None] * np.array([0, 0, 1.0]) + [0, -60.0, 0]
    index, weight = skin_weights_from_bones(points, joints, skeleton.segment_names, definitions)
    thigh = skeleton.segment_names.index("thigh_l")
    w_thigh = np.where(index == thigh, weight, 0).sum(axis=1)
    assert w_thigh[0] == 0.0 and w_thigh[-1] == 1.0
    assert np.all(np.diff(w_thigh) >= -1e-12)  # monotone from shank to thigh
    assert np.max(np.abs(np.diff(w_thigh))) < 0.05  # no jump
    assert thigh_dir[2] > 0.9


def test_missing_joints_for_bones_are_named():
    joints = demo_joint_centres()
    del joints["toe_l"]
    with pytest.raises(GroupDefinitionError, match=r"joint centres: expected the joints \['toe_l'\] used by the joint bones"):
        vertex_groups_from_bones(np.zeros((1, 3)), joints, load_group_definitions())


# --------------------------------------------------------------------------- subdivision


def test_subdivide_body_keeps_groups_weights_and_surface(body):
    fine = subdivide_body(body, 12.0)
    mesh = fine.to_trimesh()
    edges = np.linalg.norm(np.diff(mesh.vertices[mesh.edges_unique], axis=1)[:, 0], axis=1)
    assert edges.max() <= 12.0 + 1e-9
    assert fine.n_vertices > 2 * body.n_vertices
    np.testing.assert_array_equal(fine.vertices[: body.n_vertices], body.vertices)
    np.testing.assert_array_equal(fine.vertex_group[: body.n_vertices], body.vertex_group)
    np.testing.assert_array_equal(fine.vertex_joint_band[: body.n_vertices], body.vertex_joint_band)
    assert mesh.area == pytest.approx(body.to_trimesh().area, rel=1e-9)
    assert mesh.is_watertight
    np.testing.assert_allclose(fine.skin_weight.sum(axis=1), 1.0)
    before = segment_areas(body.vertices, body.faces, body.vertex_group, body.n_groups)
    after = segment_areas(fine.vertices, fine.faces, fine.vertex_group, fine.n_groups)
    np.testing.assert_allclose(after, before, rtol=0.06)
    assert fine.skeleton is body.skeleton and "subdivided to 12 mm" in fine.source


def test_subdivided_vertices_skin_like_the_surface_they_lie_on(body):
    """A new vertex at an edge midpoint skins to the midpoint of the skinned edge ends."""
    from body_models.skeleton import forward_kinematics
    from body_models.skinning import skin_points

    fine = subdivide_body(body, 20.0)
    rng = np.random.default_rng(0)
    q = np.zeros((1, len(body.skeleton.dof_names)))
    q[0, body.skeleton.dof_index("knee_l_flexion")] = 0.8
    transforms = forward_kinematics(body.skeleton, q)
    posed = skin_points(transforms, fine.skeleton.rest_transforms, fine.vertices, fine.skin_index, fine.skin_weight)[0]
    rigid = np.flatnonzero((fine.skin_weight[:, 0] == 1.0) & (np.arange(fine.n_vertices) >= body.n_vertices))
    pick = rng.choice(rigid, 50, replace=False)
    seg = fine.skin_index[pick, 0]
    expected = np.einsum("pij,pj->pi", (transforms[0] @ np.linalg.inv(fine.skeleton.rest_transforms))[seg], np.c_[fine.vertices[pick], np.ones(50)])[:, :3]
    np.testing.assert_allclose(posed[pick], expected, atol=1e-6)


def test_subdivide_rejects_a_bad_edge_length(body):
    with pytest.raises(BodyModelError, match=r"subdivide_body: expected max_edge_mm > 0, got 0"):
        subdivide_body(body, 0)
