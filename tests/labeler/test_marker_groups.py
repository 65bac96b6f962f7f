"""Tests of labeler.marker_groups: presets and groups files."""
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from labeler.marker_groups import PRESETS, GroupSpec, GroupSpecError, groups_from_mapping, load_groups, write_groups
from labeler.trials import read_trial

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data"
HERE = Path(__file__).resolve().parent


def shared(rel):
    p = SHARED / rel
    if not p.is_file():
        pytest.skip(f"../shared/data not found: {p}")
    return p


@pytest.mark.parametrize(
    "preset, rel, n_markers, left_out",
    [
        ("cmu41", "cmu_c3d/01_01.c3d", 41, ["RBAC-1"]),
        ("pig", "c3d_org_samples/vicon_zerowire.c3d", 39, [f"*{i}" for i in range(39, 55)]),
        ("gait2392", "opensim_core/subject01_walk1.trc", 41, []),
    ],
)
def test_presets_fit_their_trials(preset, rel, n_markers, left_out):
    trial = read_trial(shared(rel))
    spec = load_groups(preset, labels=trial.labels)
    assert spec.n_markers == n_markers
    assert sorted(set(trial.labels) - set(spec.markers)) == sorted(left_out)
    cols = spec.marker_columns(trial.labels)
    assert [trial.labels[c] for c in cols] == list(spec.markers)


def test_rajagopal_groups_file_fits_the_running_trial():
    trial = read_trial(shared("opensim_core/dataWithNaNsWithSpaces.trc"))
    spec = load_groups(HERE / "data" / "rajagopal_running_groups.yaml", labels=trial.labels)
    assert set(spec.markers) == set(trial.labels)


@pytest.mark.parametrize("preset", PRESETS)
def test_presets_are_valid_trees_with_joint_markers_in_one_group(preset):
    spec = load_groups(preset)
    for g, members in spec.groups.items():
        assert len(members) >= 3 or spec.parents[g] is not None
    # every marker in exactly one group (GroupSpec refuses otherwise); joint markers present once
    joint = [m for m in spec.markers if any(m.endswith(s) for s in ("KNE", "ELB", "ANK", "SHO"))]
    assert len(joint) == len(set(joint))
    assert {"pelvis", "thorax"} <= set(spec.groups)


def test_cmu_joint_markers_go_where_documented():
    spec = load_groups("cmu41")
    assert spec.group_of("LSHO") == "thorax"
    assert spec.group_of("LKNE") == "thigh_l"
    assert spec.group_of("LELB") == "forearm_l" and spec.group_of("LANK") == "foot_l"
    assert len(spec.groups["foot_l"]) == 4 and len(spec.groups["forearm_r"]) == 4
    assert spec.group_of("RFIN") == "hand_r" and spec.parents["hand_r"] == "forearm_r"


def test_prefixed_labels_match():
    spec = load_groups("cmu41")
    labels = ["Sub:" + m for m in reversed(spec.markers)]
    cols = spec.marker_columns(labels)
    assert [labels[c] for c in cols] == ["Sub:" + m for m in spec.markers]


def write(tmp_path, text):
    p = tmp_path / "g.yaml"
    p.write_text(text)
    return p


def test_marker_in_two_groups_is_refused_with_line(tmp_path):
    p = write(tmp_path, "groups:\n  a: [x, y, z]\n  b: [y, w, v]\n")
    with pytest.raises(GroupSpecError, match=r"g\.yaml: line 3: marker 'y' is in two groups \(in 'a' and 'b'\)"):
        load_groups(p)


def test_small_group_without_parent_is_refused(tmp_path):
    p = write(tmp_path, "groups:\n  a: [x, y, z]\n  b: [w, v]\n")
    with pytest.raises(
        GroupSpecError,
        match=r"line 3: group 'b' has 2 marker\(s\) and no parent: a group of fewer than 3 markers must name a parent",
    ):
        load_groups(p)


def test_unknown_names_vs_trial_labels_are_refused():
    with pytest.raises(GroupSpecError, match=r"preset 'cmu41': expected marker names found in the trial's labels, "
                                             r"got unknown names \['LFWT'"):
        load_groups("cmu41", labels=["LFHD", "RFHD"])


@pytest.mark.parametrize(
    "text, match",
    [
        ("groups:\n  a: [x, y, z]\n  b: {markers: [w], parent: c}\n", r"line 3: group 'b': parent 'c' is not a group"),
        ("groups:\n  a: [x, y\n", r"line 3: not valid YAML"),
        ("groups: 3\n", r"line 1: groups: expected a mapping of group name -> markers, got int"),
        ("groups:\n  a: {markers: [x], parent: b}\n  b: {markers: [y], parent: a}\n", r"expected a tree, got a cycle"),
        ("groups:\n  a: {marks: [x, y, z]}\n", r"line 2: group 'a': expected \{markers: \[...\], parent: name\}"),
        ("groups:\n  a: x\n", r"line 2: group 'a': expected a list of marker names, got 'x'"),
        ("schema: other/1\ngroups:\n  a: [x, y, z]\n", r"line 1: schema: expected 'asymmark-groups/1', got 'other/1'"),
        ("hello: 1\n", r"expected a mapping with a 'groups' key"),
        ("groups:\n  a: [x, y, z]\n  b: []\n", r"group 'b': expected at least one marker"),
    ],
)
def test_malformed_groups_files(tmp_path, text, match):
    with pytest.raises(GroupSpecError, match=match):
        load_groups(write(tmp_path, text))


def test_unknown_preset_or_file():
    with pytest.raises(GroupSpecError, match=r"expected a preset \(cmu41, gait2392, pig\) or a groups YAML file, got 'nope'"):
        load_groups("nope")


def test_spec_is_immutable():
    spec = load_groups("pig")
    with pytest.raises(TypeError):
        spec.groups["x"] = ("a",)
    with pytest.raises(AttributeError):
        spec.source = "x"


names = st.text(alphabet="ABCDEFGHIJKLMNOPQRSTUVWXYZ.*_0123456789", min_size=1, max_size=6)


@st.composite
def specs(draw):
    markers = draw(st.lists(names, min_size=3, max_size=20, unique=True))
    n_groups = draw(st.integers(1, max(1, len(markers) // 3)))
    cuts = [] if len(markers) < 4 else sorted(
        draw(st.lists(st.integers(3, len(markers) - 1), max_size=n_groups - 1, unique=True))
    )  # the root group (no parent) keeps at least 3 markers
    parts = [markers[a:b] for a, b in zip([0] + cuts, cuts + [len(markers)])]
    groups, parents = {}, {}
    for i, part in enumerate(parts):
        g = f"g{i}"
        groups[g] = part
        parents[g] = None if i == 0 else f"g{draw(st.integers(0, i - 1))}"
    return GroupSpec(groups, parents, "")


@settings(max_examples=30, deadline=None)
@given(spec=specs())
def test_groups_file_round_trip(tmp_path_factory, spec):
    p = tmp_path_factory.mktemp("g") / "g.yaml"
    write_groups(p, spec)
    back = load_groups(p)
    assert dict(back.groups) == dict(spec.groups)
    assert dict(back.parents) == dict(spec.parents)
    assert groups_from_mapping(spec.as_mapping()).markers == spec.markers
