"""Allowed regions and weights (layoutopt.regions)."""
import textwrap

import numpy as np
import pytest
import trimesh
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import check_grad

from layoutopt.regions import (
    RegionError,
    allowed_mask,
    bounds_for_group,
    load_regions,
    parse_regions,
    region_weight,
)
from body_models.groups import GROUP_NAMES
from layoutopt.surface import chart_from_mesh, chart_points

DEFAULT = load_regions()


def tube_chart(group="thigh_l", length=400.0, radius=60.0, neighbours=None):
    mesh = trimesh.creation.cylinder(radius=radius, height=length, sections=64)
    mesh.apply_translation([0.0, 0.0, length / 2])
    return chart_from_mesh(mesh.vertices, mesh.faces, group=group, kind="cylinder", centre=np.zeros(3),
                           length_mm=length, side=(1.0, 0.0, 0.0), neighbour_points=neighbours,
                           joint_centres=[[0, 0, 0], [0, 0, length]])


def write(tmp_path, text):
    path = tmp_path / "regions.yaml"
    path.write_text(textwrap.dedent(text))
    return path


def test_default_file_covers_every_group():
    assert set(DEFAULT.groups) == set(GROUP_NAMES)
    thigh = DEFAULT.groups["thigh_l"]
    assert thigh.u_range == (0.12, 0.88)
    assert DEFAULT.groups["thigh_r"] == thigh.__class__(**{**thigh.__dict__, "group": "thigh_r"})
    names = {b.name for g in DEFAULT.groups.values() for b in g.bumps}
    assert {"tibial_crest", "asis_l", "asis_r", "sacrum", "c7", "forehead", "clavicle_l"} <= names
    assert all(b.weight > 0 for g in DEFAULT.groups.values() for b in g.bumps if b.kind == "bony")
    assert all(b.weight < 0 for g in DEFAULT.groups.values() for b in g.bumps if b.kind == "soft")


def test_arm_markers_keep_off_the_side_that_faces_the_body():
    # the medial side of the upper arm and forearm faces the thorax when the arms hang or swing: a
    # marker there was hidden from the cameras in 2 of 3 frames of the scoring motions
    for group in ("upperarm_l", "upperarm_r", "forearm_l", "forearm_r"):
        lo, hi = np.rad2deg(DEFAULT.groups[group].v_range)
        for medial in (-90.0, 270.0, -30.0 if group.startswith("upper") else -80.0):
            assert not lo <= medial <= hi, (group, medial)


def test_bounds_take_out_the_joint_bands():
    chart = tube_chart(length=400.0)
    lower, upper = bounds_for_group(DEFAULT, "thigh_l", chart)
    # thigh_l: along [0.12, 0.88], joint bands 70 mm (hip) and 50 mm (knee) on a 400 mm bone
    np.testing.assert_allclose(lower, [70 / 400, np.deg2rad(-40)])
    np.testing.assert_allclose(upper, [0.875, np.deg2rad(220)])
    # without a chart the bands are unknown
    np.testing.assert_allclose(bounds_for_group(DEFAULT, "thigh_l")[0], [0.12, np.deg2rad(-40)])
    with pytest.raises(RegionError, match=r"groups.thigh_l: expected room between the joint bands along a 100 mm bone"):
        bounds_for_group(DEFAULT, "thigh_l", tube_chart(length=100.0))
    with pytest.raises(RegionError, match=r"chart: expected the chart of 'shank_l', got that of 'thigh_l'"):
        bounds_for_group(DEFAULT, "shank_l", chart)


def test_allowed_mask_excludes_joint_band_medial_thigh_crotch_and_folds():
    # a neighbouring group's skin touching the lateral mid-thigh (side = +x)
    neighbour = np.array([[70.0, 0.0, 200.0]])
    chart = tube_chart(length=400.0, neighbours=neighbour)
    mask = allowed_mask(DEFAULT, chart)
    uu, vv = np.meshgrid(chart.u_grid, chart.v_grid, indexing="ij")
    deg = np.rad2deg(vv)
    assert not mask[uu * 400 < 70].any() and not mask[(1 - uu) * 400 < 50].any()   # joint bands
    assert not mask[(deg > -130) & (deg < -50)].any()                               # inner thigh
    assert not mask[(uu < 0.4) & (deg > -60) & (deg < -20)].any()                   # crotch zone
    skin = chart_points(chart, uu.ravel(), vv.ravel()).reshape(*mask.shape, 3)
    near = np.linalg.norm(skin - neighbour, axis=2) < DEFAULT.groups["thigh_l"].fold_band_mm
    assert near.any() and not mask[near].any()                                       # fold band
    # and keeps the rest of the lateral and anterior mid-thigh
    assert mask[(np.abs(uu - 0.5) < 0.2) & (np.abs(deg - 90) < 60) & ~near].all()
    assert mask[(np.abs(uu - 0.5) < 0.2) & (deg > -15) & (deg < 30)].all()
    assert np.array_equal(mask | near, allowed_mask(DEFAULT, tube_chart(length=400.0)))
    # at given points the same answer as on the grid
    np.testing.assert_array_equal(allowed_mask(DEFAULT, chart, uu.ravel(), vv.ravel()), mask.ravel())


def test_allowed_mask_off_the_chart_coverage():
    chart = tube_chart(length=400.0)
    chart.valid[:, :60] = False  # as if the rays of these angles had missed the group
    mask = allowed_mask(DEFAULT, chart)
    assert not mask[:, :60].any() and mask[:, 60:].any()


@settings(max_examples=40, deadline=None)
@given(st.sampled_from(sorted(GROUP_NAMES)), st.floats(0.05, 0.95), st.floats(-4.0, 4.0))
def test_region_weight_gradient(group, u, v):
    if group == "head":
        u = np.deg2rad(-20 + 95 * u)
    for which in (0, 1):
        def f(x):
            return float(region_weight(DEFAULT, group, [x[0]], [x[1]])[0][0])

        def g(x):
            _, du, dv = region_weight(DEFAULT, group, [x[0]], [x[1]])
            return np.array([du[0], dv[0]])

        x = np.array([u, v])
        assert check_grad(f, g, x, epsilon=1e-7) < 1e-4 * max(1.0, np.linalg.norm(g(x)))


def test_region_weight_with_chart_penalises_what_the_mask_excludes():
    chart = tube_chart(length=400.0)
    mask = allowed_mask(DEFAULT, chart)
    uu, vv = np.meshgrid(chart.u_grid, chart.v_grid, indexing="ij")
    w_chart = region_weight(DEFAULT, "thigh_l", uu.ravel(), vv.ravel(), chart=chart)[0].reshape(mask.shape)
    (ulo, vlo), (uhi, vhi) = bounds_for_group(DEFAULT, "thigh_l", chart)
    in_box = (uu >= ulo) & (uu <= uhi) & (np.mod(vv - vlo, 2 * np.pi) <= vhi - vlo)
    crotch = in_box & ~mask  # the crotch zone: inside the box, not allowed
    assert crotch.sum() > 10
    assert np.median(w_chart[mask]) > np.median(w_chart[crotch]) + 1.0
    for u, v in [(0.5, 1.0), (0.3, -1.6)]:
        def f(x):
            return float(region_weight(DEFAULT, "thigh_l", [x[0]], [x[1]], chart=chart)[0][0])

        def g(x):
            _, du, dv = region_weight(DEFAULT, "thigh_l", [x[0]], [x[1]], chart=chart)
            return np.array([du[0], dv[0]])

        assert check_grad(f, g, np.array([u, v]), epsilon=1e-7) < 1e-3 * max(1.0, np.linalg.norm(g([u, v])))


def test_bony_landmarks_outweigh_soft_tissue():
    def w(group, u_deg_or_frac, v_deg):
        return region_weight(DEFAULT, group, [u_deg_or_frac], [np.deg2rad(v_deg)])[0][0]

    assert w("shank_l", 0.45, -20) > 0.5 > w("shank_l", 0.3, 180)              # tibial crest vs calf
    assert w("thigh_r", 0.88, 90) > 0 > w("thigh_r", 0.45, 180)                 # condyle vs hamstrings
    assert w("head", np.deg2rad(30), 0) > 0.8                                    # forehead
    assert w("thorax", 0.92, 180) > 0.8 and w("thorax", 0.1, 0) < -0.5           # C7 vs abdomen
    assert w("pelvis", 0.65, 180) > 0.8 and w("pelvis", 0.8, 40) > 0.8           # sacrum, ASIS


def test_same_as_and_overrides(tmp_path):
    path = write(tmp_path, """
        version: 1
        groups:
          shank_l: {along: [0.2, 0.7], angle_deg: [-90, 90]}
          shank_r: {same_as: shank_l, along: [0.3, 0.6]}
    """)
    regions = load_regions(path)
    assert regions.groups["shank_r"].u_range == (0.3, 0.6)
    np.testing.assert_allclose(regions.groups["shank_r"].v_range, np.deg2rad([-90, 90]))
    assert regions.groups["head"].bumps == ()  # groups not named get the whole chart


@pytest.mark.parametrize("text, message", [
    ("version: 2\ngroups: {head: {}}\n", r"version: expected 1, got 2"),
    ("version: 1\ngroups: {knee: {}}\n", r"groups: expected group names among .*got \"unknown \['knee'\]\""),
    ("version: 1\ngroups: {thigh_l: {along: [0.9, 0.1]}}\n", r"groups.thigh_l.along: expected low < high, got \[0.9, 0.1\]"),
    ("version: 1\ngroups: {thigh_l: {along: 0.5}}\n", r"groups.thigh_l.along: expected a list \[low, high\] of two numbers, got 0.5"),
    ("version: 1\ngroups: {head: {along: [0, 1]}}\n", r"groups.head: expected keys among .*elevation_deg.*got \"unknown \['along'\]\""),
    ("version: 1\ngroups: {thigh_l: {angle_deg: [-180, 270]}}\n", r"groups.thigh_l.angle_deg: expected an interval of at most 360 degrees"),
    ("version: 1\ngroups: {thigh_l: {joint_band_mm: -5}}\n", r"groups.thigh_l.joint_band_mm: expected a number >= 0, got -5"),
    ("version: 1\ngroups: {thigh_l: {weights: [{name: x, kind: bony, along: 0.5, angle_deg: 0, sigma_along: 0.1, sigma_deg: 5}]}}\n",
     r"groups.thigh_l.weights\[0\]: expected a key 'weight'"),
    ("version: 1\ngroups: {thigh_l: {weights: [{name: x, kind: bone, along: 0.5, angle_deg: 0, sigma_along: 0.1, sigma_deg: 5, weight: 1}]}}\n",
     r"groups.thigh_l.weights\[0\].kind: expected 'bony' or 'soft', got 'bone'"),
    ("version: 1\ngroups: {thigh_l: {weights: [{name: x, kind: soft, along: 0.5, angle_deg: 0, sigma_along: 0, sigma_deg: 5, weight: 1}]}}\n",
     r"groups.thigh_l.weights\[0\].sigma_along: expected a number > 0, got 0"),
    ("version: 1\ngroups: {thigh_l: {exclude: [{name: x, along: [0, 1], angle_deg: oops}]}}\n",
     r"groups.thigh_l.exclude\[0\].angle_deg: expected a list \[low, high\] of two numbers, got 'oops'"),
    ("version: 1\ngroups: {thigh_l: {same_as: thigh_r}, thigh_r: {same_as: thigh_l}}\n",
     r"groups.thigh_r.same_as: expected another group of the file \(no cycle\), got 'thigh_l'"),
    ("version: 1\ngroups: {thigh_l: {same_as: head}, head: {}}\n",
     r"groups.thigh_l.same_as: expected a group with a cylinder chart, got 'head'"),
    ("version: 1\ndefaults: {joint_band: 3}\ngroups: {head: {}}\n", r"defaults: expected keys among .*unknown \['joint_band'\]"),
    ("version: 1\ngroups: {thigh_l: {fold_band_mm: true}}\n", r"groups.thigh_l.fold_band_mm: expected a finite number, got True"),
])
def test_bad_files_are_refused_with_file_and_key(tmp_path, text, message):
    path = write(tmp_path, text)
    with pytest.raises(RegionError, match=rf"^{tmp_path}/regions.yaml: {message}"):
        load_regions(path)


def test_unparsable_and_missing_files(tmp_path):
    path = write(tmp_path, "version: 1\ngroups:\n  head: {elevation_deg: [0, 1]\n  thorax: {}\n")
    with pytest.raises(RegionError, match=r"regions.yaml: expected valid YAML, got a parse error at line \d"):
        load_regions(path)
    with pytest.raises(RegionError, match=r"nothere.yaml: expected a readable regions YAML file, got No such file"):
        load_regions(tmp_path / "nothere.yaml")
    with pytest.raises(RegionError, match=r"<regions>: top level: expected a mapping"):
        parse_regions(["a"])


def test_default_file_round_trips_through_yaml():
    from importlib import resources

    data = yaml.safe_load(resources.files("layoutopt").joinpath("data/regions.yaml").read_text())
    again = parse_regions(yaml.safe_load(yaml.safe_dump(data)))
    assert again.groups == DEFAULT.groups


# ------------------------------------------------------------------ the default body


@pytest.fixture(scope="module")
def real():
    from body_models.mesh import load_default_body
    from layoutopt.surface import build_charts

    body = load_default_body()
    return body, build_charts(body)


def test_real_allowed_regions(real):
    body, charts = real
    areas = {}
    for group, chart in charts.items():
        mask = allowed_mask(DEFAULT, chart)
        uu, vv = np.meshgrid(chart.u_grid, chart.v_grid, indexing="ij")
        deg = np.rad2deg(vv)
        if chart.kind == "cylinder":
            band = DEFAULT.groups[group].joint_band_mm
            assert not mask[uu * chart.length_mm < band[0]].any(), group
            assert not mask[(1 - uu) * chart.length_mm < band[1]].any(), group
        if group.startswith(("thigh", "upperarm")):
            assert not mask[(deg > -130) & (deg < -50)].any(), group   # medial side
        # skin too close to a neighbouring group's skin is excluded
        assert np.all(chart.neighbour_distance_mm[mask] >= DEFAULT.groups[group].fold_band_mm)
        # rough allowed area (mm^2) from the grid cells
        jac_u = np.gradient(chart_points(chart, uu.ravel(), vv.ravel()).reshape(*mask.shape, 3), axis=0)
        jac_v = np.gradient(chart_points(chart, uu.ravel(), vv.ravel()).reshape(*mask.shape, 3), axis=1)
        cell = np.linalg.norm(np.cross(jac_u, jac_v), axis=2)
        areas[group] = float(cell[mask].sum())
    # every group keeps room for several markers 40 mm apart (> 4 discs of 20 mm radius)
    assert min(areas.values()) > 4 * np.pi * 20 ** 2, areas
    # mirror twins get about the same room
    for g in ("upperarm", "forearm", "thigh", "shank"):
        assert abs(areas[f"{g}_l"] - areas[f"{g}_r"]) < 0.1 * areas[f"{g}_l"]


def test_region_margin_is_a_conservative_smooth_allowed_test(real):
    from layoutopt.regions import region_margin

    body, charts = real
    rng = np.random.default_rng(0)
    for group in ("pelvis", "thorax", "thigh_r", "head"):
        chart = charts[group]
        lower, upper = bounds_for_group(DEFAULT, group, chart)
        u = rng.uniform(lower[0], upper[0], 4000)
        v = rng.uniform(lower[1], upper[1], 4000)
        value, d_u, d_v = region_margin(DEFAULT, chart, u, v)
        inside = allowed_mask(DEFAULT, chart, u, v)
        assert np.mean(inside[value >= 0]) > 0.998, group      # >= 0 means allowed
        assert np.mean(value[inside] >= 0) > (0.6 if group == "pelvis" else 0.9), group  # keeps most
        assert value.min() < -0.3 and value.max() > 0.3
        for k in rng.choice(4000, 5, replace=False):
            def f(x):
                return float(region_margin(DEFAULT, chart, [x[0]], [x[1]])[0][0])

            def g(x):
                _, a, b = region_margin(DEFAULT, chart, [x[0]], [x[1]])
                return np.array([a[0], b[0]])

            x = np.array([u[k], v[k]])
            assert check_grad(f, g, x, epsilon=1e-7) < 1e-3 * max(1.0, np.linalg.norm(g(x)))
