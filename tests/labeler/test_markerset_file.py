"""Tests of labeler.markerset_file: marker-set and layout YAML."""
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from labeler.markerset import DEFAULT_TOLERANCE_SCALE, markerset_from_positions, markerset_from_trajectories
from labeler.markerset_file import MarkerSetFileError, read_markerset, write_markerset


def fitted_set(seed=0, t=30):
    """A fitted set: a 4-marker rigid group, a 2-marker child and a 1-marker grandchild."""
    rng = np.random.default_rng(seed)
    shape = rng.normal(size=(4, 3)) * 80
    traj = np.empty((t, 7, 3))
    for f in range(t):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        q *= np.sign(np.linalg.det(q))
        off = rng.normal(size=3) * 300
        traj[f, :4] = shape @ q.T + off
        traj[f, 4:6] = traj[f, :2] + [[0, 0, 200], [0, 50, 250]] + rng.normal(size=(2, 3)) * 5
        traj[f, 6] = traj[f, 5] + [0, 0, 100] + rng.normal(size=3) * 3
    traj[3, 2] = np.nan
    names = ["A", "B", "C", "D", "E", "F", "*G"]
    groups = {"g": ["A", "B", "C", "D"], "h": ["E", "F"], "k": ["*G"]}
    return markerset_from_trajectories(traj, names, groups, parents={"h": "g", "k": "h"})


def assert_same(a, b, atol=1e-5):
    assert a.names == b.names and a.group_names == b.group_names and a.group_parents == b.group_parents
    np.testing.assert_array_equal(a.marker_group, b.marker_group)
    for k in ("positions", "distance_mean", "distance_std", "distance_min", "distance_max"):
        x, y = getattr(a, k), getattr(b, k)
        np.testing.assert_array_equal(np.isnan(x), np.isnan(y), err_msg=k)
        np.testing.assert_allclose(x, y, atol=atol, equal_nan=True, err_msg=k)


def test_fitted_set_round_trip(tmp_path):
    ms = fitted_set()
    p = tmp_path / "ms.yaml"
    write_markerset(p, ms)
    text = p.read_text()
    assert text.startswith("schema: asymmark-markerset/1\n")
    assert "position_mm: null" in text  # 2-marker group: frame unknown
    assert "'*G'" in text  # names that YAML would misread are quoted
    assert_same(read_markerset(p), ms)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(3, 7), spread=st.floats(0.0, 5.0))
def test_positions_round_trip_property(tmp_path_factory, seed, n, spread):
    rng = np.random.default_rng(seed)
    names = [f"m{i}" for i in range(n)]
    pos = rng.normal(size=(n, 3)) * 100
    ms = markerset_from_positions(names, {"only": names}, pos, spread_mm=spread)
    p = tmp_path_factory.mktemp("ms") / "ms.yaml"
    write_markerset(p, ms)
    assert_same(read_markerset(p), ms)


LAYOUT = """\
schema: asymmark-layout/1
body: default
groups:
- {name: thigh_l, tolerance_mm: 6.0}
- {name: shank_l, parent: thigh_l}
markers:
- {name: TL1, group: thigh_l, position_mm: [0, 0, 0], face: 12}
- {name: TL2, group: thigh_l, position_mm: [100, 0, 0]}
- {name: TL3, group: thigh_l, position_mm: [0, 60, 10]}
- {name: SL1, group: shank_l, position_mm: [0, 0, 0]}
- {name: SL2, group: shank_l, position_mm: [80, 0, 0]}
- {name: SL3, group: shank_l, position_mm: [0, 0, 130]}
"""


def test_layout_file_reads_as_markerset(tmp_path):
    p = tmp_path / "layout.yaml"
    p.write_text(LAYOUT)
    ms = read_markerset(p)
    assert ms.names == ("TL1", "TL2", "TL3", "SL1", "SL2", "SL3")
    assert ms.group_names == ("thigh_l", "shank_l") and ms.group_parents == (None, "thigh_l")
    assert ms.distance_mean[0, 1] == pytest.approx(100.0)
    assert np.isnan(ms.distance_mean[0, 3])
    # tolerance_mm: the labeler's default tolerance equals it; other groups get the default spread
    assert ms.distance_std[0, 1] == pytest.approx(6.0 / DEFAULT_TOLERANCE_SCALE)
    assert ms.tolerance_mm()[0, 1] == pytest.approx(6.0)
    assert ms.distance_std[3, 4] == pytest.approx(1.0)


def test_handwritten_markerset_takes_within_group_pairs_from_positions(tmp_path):
    p = tmp_path / "ms.yaml"
    p.write_text(
        "schema: asymmark-markerset/1\ngroups:\n- {name: g}\nmarkers:\n"
        "- {name: a, group: g, position_mm: [0, 0, 0]}\n- {name: b, group: g, position_mm: [30, 40, 0]}\n"
        "- {name: c, group: g, position_mm: [0, 0, 10]}\npairs:\n"
        "- {a: a, b: b, mean: 50.5, std: 1.0, min: 49.0, max: 52.0}\n"
    )
    ms = read_markerset(p)
    assert ms.distance_mean[0, 1] == 50.5 and ms.distance_max[1, 0] == 52.0
    assert ms.distance_mean[0, 2] == pytest.approx(10.0) and ms.distance_std[0, 2] == 0.0


@pytest.mark.parametrize(
    "text, match",
    [
        ("schema: nope/1\n", r"ms\.yaml, line 1: schema: expected 'asymmark-markerset/1' or 'asymmark-layout/1', got 'nope/1'"),
        ("schema: asymmark-layout/1\ngroups: [\n", r"ms\.yaml, line 3: not valid YAML"),
        ("schema: asymmark-layout/1\nmarkers: []\n", r"expected a top-level 'groups' list"),
        (
            "schema: asymmark-layout/1\ngroups:\n- {name: g}\nmarkers:\n- {name: a, group: h, position_mm: [0, 0, 0]}\n",
            r"line 5: marker 'a': group: expected one of \['g'\], got 'h'",
        ),
        (
            "schema: asymmark-layout/1\ngroups:\n- {name: g}\nmarkers:\n- {name: a, group: g, position_mm: [0, 0]}\n",
            r"line 5: marker 'a': position_mm: expected \[x, y, z\] numbers in mm, got \[0, 0\]",
        ),
        (
            "schema: asymmark-layout/1\ngroups:\n- {name: g}\nmarkers:\n- {name: a, group: g}\n",
            r"line 5: markers\[0\]: expected keys \['name', 'group', 'position_mm'\], missing \['position_mm'\]",
        ),
        (
            "schema: asymmark-layout/1\ngroups:\n- {name: g, parent: x}\nmarkers: []\n",
            r"line 3: group 'g': parent: expected one of \['g'\] or null, got 'x'",
        ),
        (
            "schema: asymmark-layout/1\ngroups:\n- {name: g, tolerance_mm: -1}\nmarkers: []\n",
            r"line 3: group 'g': tolerance_mm: expected a non-negative number, got -1",
        ),
        (
            "schema: asymmark-layout/1\ngroups:\n- {name: g}\nmarkers:\n- {name: a, group: g, position_mm: [0, 0, 0]}\n",
            r"ms\.yaml: group 'g': expected 3 or more markers, or a parent group",
        ),
        (
            "schema: asymmark-markerset/1\ngroups:\n- {name: g}\nmarkers:\n"
            "- {name: a, group: g, position_mm: [0, 0, 0]}\n- {name: b, group: g, position_mm: [1, 0, 0]}\n"
            "- {name: c, group: g, position_mm: [0, 1, 0]}\npairs:\n- {a: a, b: z, mean: 1, std: 0, min: 1, max: 1}\n",
            r"line 9: pair \('a', 'z'\): expected marker names of 'markers', got unknown 'z'",
        ),
        (
            "schema: asymmark-markerset/1\ngroups:\n- {name: g}\nmarkers:\n"
            "- {name: a, group: g, position_mm: [0, 0, 0]}\n- {name: b, group: g, position_mm: [1, 0, 0]}\n"
            "- {name: c, group: g, position_mm: [0, 1, 0]}\npairs:\n- {a: a, b: b, mean: 1, std: 0, min: 1, max: 1}\n"
            "- {a: a, b: c, mean: 1, std: x, min: 1, max: 1}\n",
            r"line 10: pair \('a', 'c'\): std: expected a non-negative number in mm, got 'x'",
        ),
    ],
)
def test_malformed_files_name_the_line(tmp_path, text, match):
    p = tmp_path / "ms.yaml"
    p.write_text(text)
    with pytest.raises(MarkerSetFileError, match=match):
        read_markerset(p)


def test_missing_file_and_bad_argument(tmp_path):
    with pytest.raises(MarkerSetFileError, match=r"none\.yaml: no such file"):
        read_markerset(tmp_path / "none.yaml")
    with pytest.raises(MarkerSetFileError, match=r"markerset: expected a MarkerSet, got dict"):
        write_markerset(tmp_path / "x.yaml", {})


def test_fit_of_a_real_trial_round_trips(tmp_path):
    shared = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "opensim_core" / "subject01_walk1.trc"
    if not shared.is_file():
        pytest.skip(f"../shared/data not found: {shared}")
    from labeler.marker_groups import load_groups
    from labeler.trials import read_trial

    trial = read_trial(shared)
    spec = load_groups("gait2392", labels=trial.labels)
    cols = spec.marker_columns(trial.labels)
    ms = markerset_from_trajectories(trial.points[:, cols], spec.markers, dict(spec.groups), parents=dict(spec.parents))
    write_markerset(tmp_path / "ms.yaml", ms)
    assert_same(read_markerset(tmp_path / "ms.yaml"), ms)


def test_layout_with_layoutopt_fields(tmp_path):
    """A layout as docs/layout-format.md shows it: extra top-level, group and marker fields are ignored."""
    p = tmp_path / "layout.yaml"
    p.write_text(
        "# asymmark marker layout\nschema: asymmark-layout/1\nsoftware_version: 0.1.0\n"
        "body:\n  name: default\n  height_mm: 1665.9\ngroups:\n- name: pelvis\n  n_markers: 3\n  tolerance_mm: 4.5\n"
        "neighbour_pairs:\n- [pelvis, pelvis]\nsettings:\n  seed: 0\nmargins:\n  congruence_margin_mm: 12.1\n"
        "markers:\n"
        "- name: PEL1\n  group: pelvis\n  position_mm: [75.93112558714195, 37.178635768141575, 108.0733294197722]\n"
        "  marker_diameter_mm: 14.0\n  surface:\n    face: 21665\n    barycentric: [1.0, 0.0, 0.0]\n"
        "    point_mm: [191.05, -39.7, 767.1]\n    normal: [1.0, 0.0, 0.0]\n    offset_mm: 7.0\n"
        "  description: 'pelvis: front'\n"
        "- {name: PEL2, group: pelvis, position_mm: [-80.0, 30.0, 100.0]}\n"
        "- {name: PEL3, group: pelvis, position_mm: [0.0, -90.0, 60.0]}\n"
    )
    ms = read_markerset(p)
    assert ms.names == ("PEL1", "PEL2", "PEL3")
    np.testing.assert_array_equal(ms.positions[0], [75.93112558714195, 37.178635768141575, 108.0733294197722])
    assert ms.tolerance_mm()[0, 1] == pytest.approx(4.5)


def test_file_format_covers_every_markerset_field():
    """A new MarkerSet field must be added to the file format (this test then needs updating)."""
    import dataclasses

    from labeler.markerset import MarkerSet

    assert [f.name for f in dataclasses.fields(MarkerSet)] == [
        "names", "group_names", "group_parents", "marker_group", "positions",
        "distance_mean", "distance_std", "distance_min", "distance_max",
        "joint_in_parent", "joint_in_group", "joint_spread_mm",
    ]
