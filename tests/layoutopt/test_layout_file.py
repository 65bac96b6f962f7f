"""Layout files: exact round trip, and bad files refused with their line."""
import dataclasses
import math
import re
import types

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from layoutopt.layout_file import (SCHEMA, BodyInfo, Layout, LayoutError, LayoutFileError, layout_from_yaml,
                                   layout_to_yaml, marker_names_for_groups, read_layout,
                                   validate_layout_on_body, write_layout)

GROUPS = ("head", "thorax", "thigh_l")


def small_layout(**changes) -> Layout:
    """Three groups of 4 markers, with a surface record on every marker."""
    rng = np.random.default_rng(1)
    mg = np.repeat(np.arange(3), 4)
    positions = rng.normal(0.0, 80.0, (12, 3))
    normal = rng.normal(size=(12, 3))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    bary = rng.uniform(0.1, 1.0, (12, 3))
    bary /= bary.sum(axis=1, keepdims=True)
    fields = dict(
        names=marker_names_for_groups(GROUPS, mg), group_names=GROUPS, group_parents=(None, None, "thorax"),
        marker_group=mg, positions=positions, body=BodyInfo("default", "embedded", 1666.0, {"height": 1.0}),
        surface_face=np.arange(12) * 7, surface_barycentric=bary, surface_point=positions + 500.0,
        surface_normal=normal, surface_offset_mm=np.full(12, 7.0), marker_diameter_mm=np.full(12, 14.0),
        descriptions=tuple(f"marker {i}" for i in range(12)), group_tolerance_mm=[3.0, 6.0, 12.0],
        neighbour_pairs=[("thigh_l", "thorax")], settings={"min_spacing_mm": 40.0, "seed": 0, "algorithm": "CCSAQ"},
        margins={"congruence_margin_mm": 11.25}, created="2026-12-13T17:00:00Z",
    )
    fields.update(changes)
    return Layout(**fields)


def line_of(text: str, needle: str, occurrence: int = 0) -> int:
    """1-based line number of the ``occurrence``-th line containing ``needle``."""
    hits = [i + 1 for i, line in enumerate(text.splitlines()) if needle in line]
    return hits[occurrence]


# --------------------------------------------------------------------------- round trip

names_text = st.text(st.characters(blacklist_categories=("Cs",)), min_size=1, max_size=12)
any_text = st.text(st.characters(blacklist_categories=("Cs",)), max_size=20)
finite = st.floats(allow_nan=False, allow_infinity=False)
scalars = st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), any_text)


@st.composite
def layouts(draw):
    n_groups = draw(st.integers(1, 4))
    group_names = draw(st.lists(names_text, min_size=n_groups, max_size=n_groups, unique=True))
    counts = draw(st.lists(st.integers(1, 4), min_size=n_groups, max_size=n_groups))
    mg = np.array(draw(st.permutations(np.repeat(np.arange(n_groups), counts).tolist())), dtype=np.int64)
    m = len(mg)
    parents = [None] + [draw(st.one_of(st.none(), st.sampled_from(group_names[:g]))) for g in range(1, n_groups)]
    names = draw(st.lists(names_text, min_size=m, max_size=m, unique=True))
    positions = np.array(draw(st.lists(st.tuples(finite, finite, finite), min_size=m, max_size=m)))
    has = np.array(draw(st.lists(st.booleans(), min_size=m, max_size=m)))
    face = np.where(has, np.array(draw(st.lists(st.integers(0, 10**6), min_size=m, max_size=m))), -1)
    unit = st.floats(0.01, 1.0)
    bary = np.array(draw(st.lists(st.tuples(unit, unit, unit), min_size=m, max_size=m)))
    bary /= bary.sum(axis=1, keepdims=True)
    normal = np.array(draw(st.lists(st.tuples(unit, unit, unit), min_size=m, max_size=m)))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    offset = np.array(draw(st.lists(st.floats(0, 50), min_size=m, max_size=m)))
    nan3 = np.full((m, 3), np.nan)
    point = np.array(draw(st.lists(st.tuples(finite, finite, finite), min_size=m, max_size=m)))
    pairs = draw(st.lists(st.tuples(st.sampled_from(group_names), st.sampled_from(group_names))
                          .filter(lambda p: p[0] != p[1]), max_size=3))
    return Layout(
        names=names, group_names=group_names, group_parents=parents, marker_group=mg, positions=positions,
        body=BodyInfo(draw(names_text), draw(any_text), draw(st.floats(1e-3, 1e6)),
                      draw(st.dictionaries(names_text, finite, max_size=3))),
        surface_face=face, surface_barycentric=np.where(has[:, None], bary, nan3),
        surface_point=np.where(has[:, None], point, nan3), surface_normal=np.where(has[:, None], normal, nan3),
        surface_offset_mm=np.where(has, offset, np.nan),
        marker_diameter_mm=np.array(draw(st.lists(st.floats(0.5, 40), min_size=m, max_size=m))),
        descriptions=draw(st.lists(any_text, min_size=m, max_size=m)),
        group_tolerance_mm=np.array(draw(st.lists(st.one_of(st.just(math.nan), st.floats(0, 100)),
                                                  min_size=n_groups, max_size=n_groups))),
        neighbour_pairs=pairs,
        settings=draw(st.dictionaries(names_text, scalars, max_size=5)),
        margins=draw(st.dictionaries(names_text, st.floats(), max_size=4)),
        software_version=draw(any_text), created=draw(st.one_of(st.none(), any_text)),
    )


def _bits(a: np.ndarray) -> bytes:
    return np.where(np.isnan(a), 0.0, a).tobytes() + np.isnan(a).tobytes() if a.dtype.kind == "f" else a.tobytes()


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(layouts())
def test_yaml_round_trip_is_exact(layout):
    back = layout_from_yaml(layout_to_yaml(layout))
    assert back == layout
    for name in ("marker_group", "positions", "surface_face", "surface_barycentric", "surface_point",
                 "surface_normal", "surface_offset_mm", "marker_diameter_mm", "group_tolerance_mm"):
        a, b = getattr(layout, name), getattr(back, name)
        assert a.dtype == b.dtype and a.shape == b.shape
        assert _bits(a) == _bits(b), name  # bit for bit (NaN where NaN)
    assert back.names == layout.names and back.descriptions == layout.descriptions
    for key, value in layout.settings.items():  # same keys in the same order, same types
        assert type(back.settings[key]) is type(value)
    assert list(back.settings) == list(layout.settings) and list(back.margins) == list(layout.margins)


def test_round_trip_through_a_file_and_text_is_stable(tmp_path):
    layout = small_layout()
    path = write_layout(tmp_path / "layout.yaml", layout)
    text = path.read_text(encoding="utf-8")
    assert text.count("schema: asymmark-layout/1") == 1
    back = read_layout(path)
    assert back == layout
    assert layout_to_yaml(back) == text  # writing again gives the same bytes
    assert not (tmp_path / "layout.yaml.tmp").exists()


def test_equality_sees_a_one_ulp_change():
    layout = small_layout()
    p = layout.positions.copy()
    p[3, 1] = np.nextafter(p[3, 1], np.inf)
    assert small_layout(positions=p) != layout
    assert small_layout() == layout


def test_written_file_holds_the_fields_the_labeler_reads(tmp_path):
    from labeler.markerset_file import read_markerset

    path = write_layout(tmp_path / "layout.yaml", small_layout())
    ms = read_markerset(path)
    assert ms.names == small_layout().names
    assert ms.group_names == GROUPS
    assert ms.group_parents == (None, None, "thorax")
    np.testing.assert_array_equal(ms.positions, small_layout().positions)


def test_marker_names_are_short_and_numbered_per_group():
    names = marker_names_for_groups(
        ["head", "thorax", "pelvis", "upperarm_l", "forearm_r", "thigh_l", "shank_r"], [0, 1, 2, 3, 4, 5, 6, 5, 0])
    assert names == ("HEAD1", "TRX1", "PEL1", "LUPA1", "RFRA1", "LTHI1", "RSHN1", "LTHI2", "HEAD2")


# --------------------------------------------------------------------------- bad files


def test_unknown_group_names_its_line_and_the_expected_groups():
    text = layout_to_yaml(small_layout())
    bad = text.replace("group: thigh_l", "group: thigh_x", 1)
    line = line_of(bad, "group: thigh_x")
    with pytest.raises(LayoutFileError, match=re.escape(
            f"layout.yaml line {line}: markers[8].group: unknown group 'thigh_x' "
            "(expected one of head, thorax, thigh_l)")):
        layout_from_yaml(bad, source="layout.yaml")


def test_missing_field_names_the_marker_entry_line():
    text = layout_to_yaml(small_layout())
    lines = text.splitlines()
    k = line_of(text, "position_mm:", 2) - 1
    del lines[k]
    bad = "\n".join(lines) + "\n"
    entry = line_of(bad, "name: HEAD3")
    with pytest.raises(LayoutFileError, match=re.escape(f"l.yaml line {entry}: markers[2]: missing field 'position_mm'")):
        layout_from_yaml(bad, source="l.yaml")


@pytest.mark.parametrize("value, got", [
    ("[1.0, 2.0]", "got a list of 2 items"),
    ("[1.0, 2.0, abc]", "got str 'abc'"),
    ("12.0", "got float 12.0"),
    ("[1.0, 2.0, true]", "got bool True"),
])
def test_wrong_position_type_is_refused_with_its_line(value, got):
    text = layout_to_yaml(small_layout())
    lines = text.splitlines()
    k = line_of(text, "position_mm:", 4) - 1
    lines[k] = re.sub(r"position_mm: .*", f"position_mm: {value}", lines[k])
    with pytest.raises(LayoutFileError, match=rf"f.yaml line {k + 1}: markers\[4\]\.position_mm(\[2\])?: expected .*{re.escape(got)}"):
        layout_from_yaml("\n".join(lines), source="f.yaml")


def test_yaml_syntax_error_names_its_line():
    text = layout_to_yaml(small_layout())
    lines = text.splitlines()
    k = line_of(text, "name: LTHI2") - 1
    lines[k] = lines[k].replace("name: LTHI2", "name: [LTHI2")
    with pytest.raises(LayoutFileError, match=r"^b\.yaml line \d+: YAML syntax error: ") as info:
        layout_from_yaml("\n".join(lines), source="b.yaml")
    line = int(re.search(r"line (\d+)", str(info.value)).group(1))
    assert k + 1 <= line <= k + 3


def test_hand_broken_indentation_in_a_file(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("schema: asymmark-layout/1\nbody:\n  name: default\n height_mm: 1666\n", encoding="utf-8")
    with pytest.raises(LayoutFileError, match=re.escape(f"{path} line 4: YAML syntax error")):
        read_layout(path)


@pytest.mark.parametrize("edit, message", [
    (("schema: asymmark-layout/1", "schema: asymmark-layout/2"),
     "schema: unsupported schema 'asymmark-layout/2' (expected 'asymmark-layout/1')"),
    (("  height_mm: 1666.0", "  height_mm: tall"), "body.height_mm: expected a positive number (mm), got str 'tall'"),
    (("    face: 0\n", "    face: -3\n"), "markers[0].surface.face: expected a face index >= 0, got -3"),
    (("  marker_diameter_mm: 14.0", "  marker_diamter_mm: 14.0"),
     "markers[0].marker_diamter_mm: unknown field"),
    (("  parent: thorax", "  parent: thighs"), "groups[2].parent: unknown parent group 'thighs'"),
    (("  n_markers: 4\n  tolerance_mm: 12.0", "  n_markers: 5\n  tolerance_mm: 12.0"),
     "groups[2].n_markers: says 5 markers but the file lists 4 in group 'thigh_l'"),
    (("- name: TRX1", "- name: HEAD1"), "markers[4].name: duplicate marker name 'HEAD1' (first on line"),
])
def test_bad_fields_are_refused_with_their_line(edit, message):
    text = layout_to_yaml(small_layout())
    old, new = edit
    assert old in text
    bad = text.replace(old, new, 1)
    needle = new.strip().splitlines()[0]
    line = line_of(bad, needle, 1 if "HEAD1" in new else 0)
    message = message.format(first=line_of(bad, needle, 0))
    with pytest.raises(LayoutFileError, match=re.escape(f"x.yaml line {line}: {message}")):
        layout_from_yaml(bad, source="x.yaml")


def test_missing_file_and_empty_document(tmp_path):
    with pytest.raises(LayoutFileError, match=r"nope\.yaml: expected a readable layout file, got No such file or directory"):
        read_layout(tmp_path / "nope.yaml")
    with pytest.raises(LayoutFileError, match=r"e\.yaml line 1: expected a layout \(asymmark-layout/1\), got an empty"):
        layout_from_yaml("# nothing\n", source="e.yaml")
    with pytest.raises(LayoutFileError, match=r"line 1: missing field 'markers'"):
        layout_from_yaml(f"schema: {SCHEMA}\nbody: {{name: default, height_mm: 1666}}\ngroups: [{{name: head}}]\n")


def test_a_minimal_hand_written_file_reads_with_defaults():
    text = (f"schema: {SCHEMA}\n"
            "body: {name: default, height_mm: 1666}\n"
            "groups:\n- {name: head}\n"
            "markers:\n"
            "- {name: A, group: head, position_mm: [0, 90, 100]}\n"
            "- {name: B, group: head, position_mm: [60, 40, 120]}\n"
            "- {name: C, group: head, position_mm: [-50, -20, 150]}\n")
    layout = layout_from_yaml(text)
    assert layout.n_markers == 3 and layout.software_version == "unknown"
    assert layout.marker_diameter_mm.tolist() == [14.0] * 3
    assert (layout.surface_face == -1).all() and np.isnan(layout.surface_point).all()
    assert layout.positions.dtype == np.float64 and layout.positions[1].tolist() == [60.0, 40.0, 120.0]


def test_layout_constructor_refuses_inconsistent_fields():
    with pytest.raises(LayoutError, match=r"Layout.positions: expected shape \(12, 3\), got shape \(12, 2\)"):
        small_layout(positions=np.zeros((12, 2)))
    with pytest.raises(LayoutError, match=r"Layout.names: expected unique marker names, got duplicates \['X'\]"):
        small_layout(names=("X",) * 2 + tuple(f"N{i}" for i in range(10)))
    with pytest.raises(LayoutError, match=r"group 'thigh_l': expected at least one marker"):
        small_layout(marker_group=np.repeat([0, 1, 1], 4))
    bad_normal = small_layout().surface_normal * 2.0
    with pytest.raises(LayoutError, match=r"Layout.surface_normal\[0\]: expected a unit vector"):
        small_layout(surface_normal=bad_normal)
    with pytest.raises(LayoutError, match=r"Layout.neighbour_pairs\[0\]: expected two different groups"):
        small_layout(neighbour_pairs=[("head", "head")])


# --------------------------------------------------------------------------- on the body


def sphere_body(radius=100.0, centre=(0.0, 0.0, 1000.0)):
    """A duck-typed body: an icosphere with one segment 'head' whose frame is shifted and rotated."""
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=radius)
    vertices = mesh.vertices + np.asarray(centre)
    rest = np.eye(4)
    c, s = math.cos(0.3), math.sin(0.3)
    rest[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    rest[:3, 3] = [0.0, 0.0, 900.0]
    skeleton = types.SimpleNamespace(segment_names=("head",), segment_parents=(-1,), rest_transforms=rest[None])
    return types.SimpleNamespace(vertices=vertices, faces=mesh.faces, skeleton=skeleton, source="test sphere")


def layout_on_sphere(body, offset_mm=7.0, n=4):
    """Markers on the sphere with correct surface records."""
    from layoutopt.surface import project_to_surface

    rng = np.random.default_rng(3)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    proj = project_to_surface(body, np.array([0.0, 0.0, 1000.0]) + 100.0 * d)
    centres = proj.points + offset_mm * proj.normal
    rest = body.skeleton.rest_transforms[0]
    positions = (centres - rest[:3, 3]) @ rest[:3, :3]
    return Layout(names=[f"HEAD{i + 1}" for i in range(n)], group_names=["head"], group_parents=[None],
                  marker_group=np.zeros(n, dtype=np.int64), positions=positions,
                  body=BodyInfo("sphere", "test", 200.0), surface_face=proj.face_index,
                  surface_barycentric=proj.barycentric, surface_point=proj.points, surface_normal=proj.normal,
                  surface_offset_mm=np.full(n, offset_mm))


def test_markers_on_the_surface_pass_the_body_check():
    body = sphere_body()
    layout = layout_on_sphere(body)
    validate_layout_on_body(layout, body, tol_mm=2.0)


def test_a_marker_off_the_surface_is_refused_with_its_line():
    body = sphere_body()
    layout = layout_on_sphere(body)
    p = layout.positions.copy()
    p[2] *= 1.3  # about 30 mm farther out from the frame origin
    moved = dataclasses.replace(layout, positions=p)
    with pytest.raises(LayoutError, match=r"markers\[2\] \(HEAD3\): marker centre is \d+\.\d mm outside"):
        validate_layout_on_body(moved, body)
    text = layout_to_yaml(moved)
    line = line_of(text, "- name: HEAD3")
    with pytest.raises(LayoutFileError, match=rf"s\.yaml line {line}: markers\[2\] \(HEAD3\): marker centre is "
                                              r"\d+\.\d mm outside the body surface of test sphere "
                                              r"\(expected 7\.0 mm outside, within 2 mm\)"):
        layout_from_yaml(text, source="s.yaml", body=body)
    assert layout_from_yaml(layout_to_yaml(layout), body=body) == layout


def test_a_wrong_face_record_is_refused():
    body = sphere_body()
    layout = layout_on_sphere(body)
    face = layout.surface_face.copy()
    face[1] = (face[1] + len(body.faces) // 2) % len(body.faces)
    with pytest.raises(LayoutError, match=r"markers\[1\] \(HEAD2\): surface.point_mm is \d+\.\d mm from face"):
        validate_layout_on_body(dataclasses.replace(layout, surface_face=face), body)
    face[1] = len(body.faces) + 5
    with pytest.raises(LayoutError, match=r"surface.face \d+ does not exist"):
        validate_layout_on_body(dataclasses.replace(layout, surface_face=face), body)


def test_a_marker_inside_the_body_is_refused():
    body = sphere_body()
    layout = layout_on_sphere(body, offset_mm=0.0)
    validate_layout_on_body(layout, body)
    rest = body.skeleton.rest_transforms[0]
    inside = (np.array([0.0, 0.0, 1000.0]) - rest[:3, 3]) @ rest[:3, :3]
    p = layout.positions.copy()
    p[0] = inside
    nan3 = np.full(3, np.nan)
    lay = dataclasses.replace(
        layout, positions=p, surface_face=np.r_[-1, layout.surface_face[1:]],
        surface_barycentric=np.vstack([nan3, layout.surface_barycentric[1:]]),
        surface_point=np.vstack([nan3, layout.surface_point[1:]]),
        surface_normal=np.vstack([nan3, layout.surface_normal[1:]]),
        surface_offset_mm=np.r_[np.nan, layout.surface_offset_mm[1:]])
    with pytest.raises(LayoutError, match=r"markers\[0\] \(HEAD1\): marker centre is (99\.\d|100\.\d) mm inside"):
        validate_layout_on_body(lay, body)


def test_groups_unknown_to_the_body_are_refused():
    body = sphere_body()
    with pytest.raises(LayoutError, match=r"groups among the body's segments \['head'\]"):
        validate_layout_on_body(small_layout(), body)


# --------------------------------------------------------------------------- the default body


@pytest.fixture(scope="module")
def default_body():
    from body_models.mesh import load_default_body

    return load_default_body()


def thigh_layout(body, offset_mm=7.0):
    """Four markers on the default body's left thigh, placed by closest point, with surface records."""
    from layoutopt.surface import project_to_surface

    names = [str(s) for s in body.skeleton.segment_names]
    x = body.skeleton.rest_transforms[names.index("thigh_l")]
    angles = np.radians([0.0, 70.0, 150.0, 250.0])
    local = np.column_stack([200 * np.cos(angles), 200 * np.sin(angles), [100.0, 160.0, 220.0, 300.0]])
    world = local @ x[:3, :3].T + x[:3, 3]
    thigh_faces = np.all(body.vertex_group[body.faces] == list(body.group_names).index("thigh_l"), axis=1)
    proj = project_to_surface(body, world, faces_mask=thigh_faces)
    centres = proj.points + offset_mm * proj.normal
    positions = (centres - x[:3, 3]) @ x[:3, :3]
    return Layout(names=marker_names_for_groups(["thigh_l"], [0] * 4), group_names=["thigh_l"],
                  group_parents=[None], marker_group=[0, 0, 0, 0], positions=positions,
                  body=BodyInfo("default", body.source, body.height_mm), surface_face=proj.face_index,
                  surface_barycentric=proj.barycentric, surface_point=proj.points, surface_normal=proj.normal,
                  surface_offset_mm=np.full(4, offset_mm))


def test_a_layout_on_the_default_body_passes_and_a_moved_marker_fails(default_body, tmp_path):
    layout = thigh_layout(default_body)
    path = write_layout(tmp_path / "thigh.yaml", layout)
    assert read_layout(path, body=default_body) == layout
    p = layout.positions.copy()
    p[1, :2] *= 0.8  # pushed about 20 mm into the thigh
    text = layout_to_yaml(dataclasses.replace(layout, positions=p))
    with pytest.raises(LayoutFileError, match=rf"line {line_of(text, '- name: LTHI2')}: markers\[1\] \(LTHI2\): "
                                              r"marker centre is \d+\.\d mm (inside|outside) the body surface"):
        layout_from_yaml(text, body=default_body)


def test_build_layout_fills_parents_offsets_descriptions(default_body, tmp_path):
    from layoutopt.layout_file import build_layout

    base = thigh_layout(default_body)
    surface = types.SimpleNamespace(face_index=base.surface_face, barycentric=base.surface_barycentric,
                                    normal=base.surface_normal, points=base.surface_point)
    layout = build_layout(default_body, ["thigh_l"], [0, 0, 0, 0], base.positions, surface=surface,
                          settings={"seed": 3}, margins={"congruence_margin_mm": 2.0}, created=None)
    np.testing.assert_allclose(layout.surface_offset_mm, 7.0, atol=1e-6)
    assert layout.group_parents == (None,)  # the pelvis is not a group of this layout
    assert layout.descriptions[0].startswith("thigh_l: ") and "% of the way from hip to knee centre" in \
        layout.descriptions[0]
    assert layout.body.height_mm == default_body.height_mm and layout.body.name == "default"
    validate_layout_on_body(layout, default_body)
    assert read_layout(write_layout(tmp_path / "b.yaml", layout), body=default_body) == layout
    with pytest.raises(LayoutError, match=r"surface\[2\]: expected the marker centre on the skin normal"):
        moved = base.positions.copy()
        moved[2, 2] += 10.0
        build_layout(default_body, ["thigh_l"], [0, 0, 0, 0], moved, surface=surface)


def test_build_layout_takes_group_parents_from_the_skeleton(default_body):
    from layoutopt.layout_file import build_layout

    groups = ["pelvis", "thorax", "head", "thigh_l", "shank_l", "forearm_r"]
    layout = build_layout(default_body, groups, np.repeat(np.arange(6), 3),
                          np.random.default_rng(0).normal(0, 50, (18, 3)), created=None)
    assert layout.group_parents == (None, "pelvis", "thorax", "pelvis", "thigh_l", "thorax")


def test_numpy_typed_inputs_are_written_as_plain_yaml():
    layout = Layout(names=np.array(["A", "B", "C"]), group_names=np.array(["head"]), group_parents=[None],
                    marker_group=np.zeros(3, dtype=np.int32), positions=np.eye(3, dtype=np.float32) * 50,
                    body=BodyInfo(np.str_("default"), "", np.float32(1666.0)),
                    settings={"algorithm": np.str_("LD_CCSAQ"), "seed": np.int64(3), "ok": np.bool_(True)},
                    margins={"congruence_margin_mm": np.float32(1.5)})
    text = layout_to_yaml(layout)
    assert "!!python" not in text and "seed: 3\n" in text and "algorithm: LD_CCSAQ\n" in text
    back = layout_from_yaml(text)
    assert back == layout and back.marker_group.dtype == np.int64 and back.positions.dtype == np.float64
