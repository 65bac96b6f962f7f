"""Surface charts and the optimizer's parameterization (layoutopt.surface)."""
from types import SimpleNamespace

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import approx_fprime, check_grad

from layoutopt.regions import load_regions
from layoutopt.surface import (
    SurfaceError,
    SurfaceParameterization,
    build_chart,
    build_charts,
    chart_from_mesh,
    chart_jacobian,
    chart_points,
    face_groups,
    marker_offset,
    mirror_params,
    project_to_surface,
)

GROUPS = ("head", "thorax", "pelvis", "upperarm_l", "upperarm_r", "forearm_l", "forearm_r",
          "thigh_l", "thigh_r", "shank_l", "shank_r")
SEGMENTS = GROUPS + ("foot_l", "foot_r")
PARENTS = {"head": "thorax", "thorax": "pelvis", "pelvis": None, "upperarm_l": "thorax",
           "upperarm_r": "thorax", "forearm_l": "upperarm_l", "forearm_r": "upperarm_r",
           "thigh_l": "pelvis", "thigh_r": "pelvis", "shank_l": "thigh_l", "shank_r": "thigh_r",
           "foot_l": "shank_l", "foot_r": "shank_r"}
LIMB_R = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])  # columns: x, y (anterior = -Y), z (down)
TRUNK_R = np.array([[-1.0, 0, 0], [0, -1.0, 0], [0, 0, 1.0]])
MARKERS_PER_GROUP = [5, 6, 4, 4, 4, 4, 4, 5, 4, 4, 4]  # 48


def toy_body():
    """A mirror-symmetric body of tubes and a sphere, with Body's fields (frames as the conventions)."""
    parts, frames = [], {}

    def tube(name, x, z_top, z_bottom, rx, ry, rotation, origin, sections=64):
        mesh = trimesh.creation.cylinder(radius=1.0, height=z_top - z_bottom, sections=sections)
        mesh.apply_scale([rx, ry, 1.0])
        mesh.apply_translation([x, 0.0, (z_top + z_bottom) / 2])
        parts.append((name, mesh))
        frames[name] = (rotation, np.asarray(origin, dtype=float))

    for side, s in (("l", 1.0), ("r", -1.0)):
        tube(f"thigh_{side}", s * 100, 900, 480, 70, 70, LIMB_R, [s * 100, 0, 900])
        tube(f"shank_{side}", s * 100, 480, 80, 50, 50, LIMB_R, [s * 100, 0, 480])
        tube(f"upperarm_{side}", s * 230, 1400, 1120, 45, 45, LIMB_R, [s * 230, 0, 1400])
        tube(f"forearm_{side}", s * 230, 1120, 870, 35, 35, LIMB_R, [s * 230, 0, 1120])
        frames[f"foot_{side}"] = (LIMB_R, np.array([s * 100, 0.0, 80.0]))
    tube("pelvis", 0, 1050, 880, 170, 110, TRUNK_R, [0, 0, 950], sections=96)
    tube("thorax", 0, 1450, 1050, 170, 110, TRUNK_R, [0, 20, 1050], sections=96)
    head = trimesh.creation.icosphere(subdivisions=4, radius=100.0)
    head.apply_translation([0.0, 0.0, 1560.0])
    parts.append(("head", head))
    frames["head"] = (TRUNK_R, np.array([0.0, 0.0, 1460.0]))
    vertices, faces, vertex_group, n = [], [], [], 0
    for name, mesh in parts:
        vertices.append(mesh.vertices)
        faces.append(mesh.faces + n)
        vertex_group.append(np.full(len(mesh.vertices), GROUPS.index(name)))
        n += len(mesh.vertices)
    rest = np.zeros((len(SEGMENTS), 4, 4))
    for i, name in enumerate(SEGMENTS):
        rest[i, :3, :3], rest[i, :3, 3] = frames[name]
        rest[i, 3, 3] = 1.0
    skeleton = SimpleNamespace(
        segment_names=SEGMENTS, rest_transforms=rest,
        segment_parents=np.array([SEGMENTS.index(PARENTS[s]) if PARENTS[s] else -1 for s in SEGMENTS]))
    return SimpleNamespace(vertices=np.concatenate(vertices), faces=np.concatenate(faces),
                           group_names=GROUPS, vertex_group=np.concatenate(vertex_group),
                           group_segment=np.arange(len(GROUPS)), skeleton=skeleton)


_TOY = (lambda body: (body, build_charts(body)))(toy_body())


@pytest.fixture(scope="module")
def toy():
    return _TOY


@pytest.fixture(scope="module")
def real():
    from body_models.mesh import load_default_body

    body = load_default_body()
    return body, build_charts(body), load_regions()


def to_world(body, group, points):
    X = body.skeleton.rest_transforms[body.group_segment[list(body.group_names).index(group)]]
    return points @ X[:3, :3].T + X[:3, 3]


def surface_distance(body, points_world):
    mesh = trimesh.Trimesh(body.vertices, body.faces, process=False)
    _, distance, face = trimesh.proximity.closest_point(mesh, points_world)
    return distance, face


def numeric_jacobian(param, x):
    jac = np.zeros((param.n_markers, 3, 2))
    for m in range(param.n_markers):
        for k in range(3):
            def f(uv, m=m, k=k):
                y = x.copy()
                y[2 * m:2 * m + 2] = uv
                return param.to_positions(y)[m, k]
            jac[m, k] = approx_fprime(x[2 * m:2 * m + 2], f, 1e-6)
    return jac


def test_toy_limb_chart_is_the_analytic_cylinder(toy):
    body, charts = toy
    chart = charts["thigh_l"]
    u = np.array([0.1, 0.5, 0.9, 0.5])
    v = np.array([0.0, 0.3, -2.0, np.pi])
    p = chart_points(chart, u, v)
    # Tube of radius 70 about the bone; a 64-gon's radius varies by < 70 (1 - cos(pi / 64)) = 0.08 mm.
    np.testing.assert_allclose(np.hypot(p[:, 0], p[:, 1]), 70.0, atol=0.1)
    np.testing.assert_allclose(p[:, 2], u * 420.0, atol=1e-9)
    # v = 0 is anterior (world -Y); v = +pi/2 lateral (world +X on the left, -X on the right).
    for group, lateral in (("thigh_l", 1.0), ("thigh_r", -1.0)):
        c = charts[group]
        front = to_world(body, group, chart_points(c, [0.5], [0.0]))[0] - [100 * lateral, 0, 690]
        side = to_world(body, group, chart_points(c, [0.5], [np.pi / 2]))[0] - [100 * lateral, 0, 690]
        np.testing.assert_allclose(front, [0, -70, 0], atol=0.2)
        np.testing.assert_allclose(side, [70 * lateral, 0, 0], atol=0.2)


def test_toy_head_chart_is_a_sphere(toy):
    body, charts = toy
    chart = charts["head"]
    u = np.deg2rad([0.0, 40.0, -30.0])
    v = np.deg2rad([0.0, 90.0, 180.0])
    world = to_world(body, "head", chart_points(chart, u, v))
    centre = np.array([0.0, 0.0, 1560.0])
    np.testing.assert_allclose(np.linalg.norm(world - centre, axis=1), 100.0, atol=0.3)
    # azimuth 0 anterior (-Y), +90 degrees toward the subject's left (+X), elevation up.
    np.testing.assert_allclose((world[0] - centre) / 100.0, [0, -1, 0], atol=0.01)
    assert (world[1] - centre)[0] > 70.0 and (world[1] - centre)[2] > 60.0


def test_positions_are_periodic_in_the_angle(toy):
    _, charts = toy
    for chart in charts.values():
        u = np.full(3, 0.5 * (chart.u_range[0] + chart.u_range[1]))
        v = np.array([np.pi - 1e-9, 0.7, -2.5])
        w = np.array([-np.pi + 1e-9, 0.7 + 2 * np.pi, -2.5 - 4 * np.pi])
        np.testing.assert_allclose(chart_points(chart, u, v), chart_points(chart, u, w), atol=1e-4)
        np.testing.assert_allclose(chart_jacobian(chart, u, v), chart_jacobian(chart, u, w), atol=1e-3)


@pytest.mark.parametrize("offset_mm", [0.0, 7.0])
def test_jacobian_matches_finite_differences_toy(toy, offset_mm):
    body, charts = toy
    rng = np.random.default_rng(1)
    mg = np.repeat(np.arange(11), MARKERS_PER_GROUP)
    param = SurfaceParameterization(body, mg, charts=charts, offset_mm=offset_mm)
    lower, upper = param.bounds
    x = rng.uniform(lower + 0.05, upper - 0.05)
    np.testing.assert_allclose(param.jacobian(x), numeric_jacobian(param, x), atol=2e-3 * 420)


def test_offset_moves_markers_along_the_normal(toy):
    body, charts = toy
    mg = np.array(["thigh_l", "head", "thorax"])
    skin = SurfaceParameterization(body, mg, charts=charts)
    centre = SurfaceParameterization(body, mg, charts=charts, offset_mm=7.0)
    x = np.array([0.4, 1.0, 0.3, -2.0, 0.5, 0.2])
    np.testing.assert_allclose(np.linalg.norm(centre.to_positions(x) - skin.to_positions(x), axis=1), 7.0)
    n = skin.normals(x)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0)
    # On the tube the normal is radial, horizontal.
    p = skin.to_positions(x)[0]
    np.testing.assert_allclose(n[0], [p[0] / 70, p[1] / 70, 0.0], atol=0.01)
    np.testing.assert_allclose(centre.to_positions(x), marker_offset(p[None].repeat(3, 0) * 0 + skin.to_positions(x), n,
                                                                     diameter_mm=14.0), atol=1e-9)


@settings(max_examples=25, deadline=None)
@given(st.floats(0.05, 0.95), st.floats(-np.pi, np.pi), st.sampled_from(["thigh", "shank", "upperarm", "forearm"]))
def test_mirror_params_give_the_mirror_image_on_a_symmetric_body(u, v, limb):
    body, charts = _TOY
    left = to_world(body, f"{limb}_l", chart_points(charts[f"{limb}_l"], [u], [v]))[0]
    group, mu, mv = mirror_params(f"{limb}_l", u, v)
    right = to_world(body, group, chart_points(charts[group], [mu], [mv]))[0]
    np.testing.assert_allclose(right, left * [-1, 1, 1], atol=0.3)


@settings(max_examples=25, deadline=None)
@given(st.floats(-0.3, 1.2), st.floats(-np.pi, np.pi))
def test_mirror_params_on_the_head(elevation, azimuth):
    body, charts = _TOY
    p = to_world(body, "head", chart_points(charts["head"], [elevation], [azimuth]))[0]
    group, mu, mv = mirror_params("head", elevation, azimuth)
    q = to_world(body, group, chart_points(charts[group], [mu], [mv]))[0]
    np.testing.assert_allclose(q, p * [-1, 1, 1], atol=0.3)


def test_project_to_surface_returns_face_barycentric_and_outward_normal(toy):
    body, charts = toy
    p = to_world(body, "thigh_l", chart_points(charts["thigh_l"], [0.3, 0.6], [0.5, 2.0]))
    proj = project_to_surface(body, p + [0.0, 0.0, 0.0])
    np.testing.assert_allclose(proj.points, p, atol=0.2)
    np.testing.assert_allclose(proj.barycentric.sum(axis=1), 1.0)
    assert np.all(proj.barycentric > -1e-6)
    rebuilt = np.einsum("ij,ijk->ik", proj.barycentric, body.vertices[body.faces[proj.face_index]])
    np.testing.assert_allclose(rebuilt, proj.points, atol=1e-6)
    assert np.all(face_groups(body)[proj.face_index] == GROUPS.index("thigh_l"))
    radial = p - [100.0, 0.0, 0.0]
    radial[:, 2] = 0
    # (the toy's vertex normals lean toward its caps, so only roughly radial)
    assert np.all(np.einsum("ij,ij->i", proj.normal, radial) > 0.5 * 70)
    off = project_to_surface(body, p + 5.0 / 70.0 * radial)
    np.testing.assert_allclose(off.points, p, atol=0.5)


def test_marker_offset_and_errors():
    np.testing.assert_allclose(marker_offset([[1.0, 2.0, 3.0]], [[0.0, 1.0, 0.0]], diameter_mm=10.0),
                               [[1.0, 7.0, 3.0]])
    with pytest.raises(SurfaceError, match=r"diameter_mm: expected a finite diameter >= 0, got -1"):
        marker_offset([[0.0, 0, 0]], [[0.0, 0, 1]], diameter_mm=-1.0)
    with pytest.raises(SurfaceError, match=r"skin_points and normals: expected two \(N, 3\) arrays"):
        marker_offset([[0.0, 0, 0]], [[0.0, 1]], diameter_mm=1.0)


def test_parameterization_errors(toy):
    body, charts = toy
    with pytest.raises(SurfaceError, match=r"marker_group: expected group names among .*got \['knee'\]"):
        SurfaceParameterization(body, np.array(["knee", "head"]), charts=charts)
    with pytest.raises(SurfaceError, match=r"marker_group: expected indices in 0..10, got 0..11"):
        SurfaceParameterization(body, np.array([0, 11]), charts=charts)
    param = SurfaceParameterization(body, np.array([0, 1]), charts=charts)
    with pytest.raises(SurfaceError, match=r"x: expected shape \(4,\), got \(3,\)"):
        param.to_positions(np.zeros(3))
    with pytest.raises(SurfaceError, match=r"region_weight: expected a parameterization built with regions"):
        param.region_weight(np.zeros(4))
    with pytest.raises(SurfaceError, match=r"group: expected one of .*got 'knee'"):
        build_chart(body, "knee")
    with pytest.raises(SurfaceError, match=r"chart 'x' faces: expected shape \(F, 3\) with F > 0, got \(0, 3\)"):
        chart_from_mesh(np.zeros((3, 3)), np.zeros((0, 3)), group="x", kind="sphere", centre=np.zeros(3))
    with pytest.raises(SurfaceError, match=r"chart 'x' kind: expected 'cylinder', 'trunk' or 'sphere', got 'box'"):
        chart_from_mesh(np.eye(3), [[0, 1, 2]], group="x", kind="box", centre=np.zeros(3))


def test_protocol_shapes_and_one_pass_evaluation(toy):
    body, charts = toy
    mg = np.repeat(np.arange(11), MARKERS_PER_GROUP)
    param = SurfaceParameterization(body, mg, charts=charts)
    assert param.n_params == 96
    lower, upper = param.bounds
    assert lower.shape == upper.shape == (96,) and np.all(lower < upper)
    x = np.random.default_rng(0).uniform(lower, upper)
    pos, jac = param.positions_and_jacobian(x)
    assert pos.shape == (48, 3) and jac.shape == (48, 3, 2)
    np.testing.assert_allclose(pos, param.to_positions(x))
    np.testing.assert_allclose(jac, param.jacobian(x))
    # Markers of different groups do not share parameters.
    y = x.copy()
    y[0:2] += 0.01
    changed = np.any(param.to_positions(y) != pos, axis=1)
    assert changed.tolist() == [True] + [False] * 47


# ------------------------------------------------------------------ the default body


def test_real_positions_lie_on_the_group_surface(real):
    body, charts, regions = real
    from layoutopt.regions import allowed_mask

    fg = face_groups(body)
    rng = np.random.default_rng(0)
    for group, chart in charts.items():
        mask = allowed_mask(regions, chart)
        iu, iv = np.nonzero(mask)
        keep = rng.choice(len(iu), size=min(len(iu), 600), replace=False)
        iu, iv = iu[keep], iv[keep]
        u, v = chart.u_grid[iu], chart.v_grid[iv]
        world = to_world(body, group, chart_points(chart, u, v))
        distance, face = surface_distance(body, world)
        assert distance.max() < 0.5, (group, distance.max())
        # The closest face belongs to the group (positions are in the group's frame).
        assert np.mean(fg[face] == list(body.group_names).index(group)) > 0.99, group
        # Between grid nodes (the middle of each cell).
        du = 0.5 * (chart.u_grid[1] - chart.u_grid[0])
        dv = 0.5 * (chart.v_grid[1] - chart.v_grid[0])
        inner = (iu < len(chart.u_grid) - 1)
        mid = to_world(body, group, chart_points(chart, u[inner] + du, v[inner] + dv))
        distance, _ = surface_distance(body, mid)
        assert distance.max() < 2.0, (group, distance.max())
        assert np.median(distance) < 0.5, (group, np.median(distance))


def test_real_jacobian_matches_finite_differences(real):
    body, charts, regions = real
    mg = np.repeat(np.arange(11), MARKERS_PER_GROUP)
    param = SurfaceParameterization(body, mg, charts=charts, regions=regions)
    x = param.random_params(3)
    assert param.allowed(x).all()
    jac = param.jacobian(x)
    numeric = numeric_jacobian(param, x)
    scale = np.abs(jac).max(axis=(1, 2))[:, None, None]
    error = np.abs(jac - numeric)
    assert np.all(error < 1e-4 * scale + 1e-3), error.max()
    # scipy's check_grad on a scalar of all positions.
    weights = np.random.default_rng(0).normal(size=(48, 3))

    def f(y):
        return float(np.sum(weights * param.to_positions(y)))

    def g(y):
        return np.einsum("mk,mkp->mp", weights, param.jacobian(y)).ravel()

    assert check_grad(f, g, x, epsilon=1e-6) < 1e-3 * np.linalg.norm(g(x))


def test_real_region_weight_gradient(real):
    body, charts, regions = real
    mg = np.repeat(np.arange(11), MARKERS_PER_GROUP)
    param = SurfaceParameterization(body, mg, charts=charts, regions=regions)
    x = param.random_params(4)
    w, grad = param.region_weight(x)
    numeric = approx_fprime(x, lambda y: param.region_weight(y)[0].sum(), 1e-6).reshape(-1, 2)
    np.testing.assert_allclose(grad, numeric, atol=1e-3 * max(1.0, np.abs(grad).max()))


def test_real_projection_of_chart_points(real):
    body, charts, regions = real
    param = SurfaceParameterization(body, np.array(["shank_l", "pelvis", "head"]), charts=charts, regions=regions)
    x = param.random_params(5)
    local = param.to_positions(x)
    world = np.array([to_world(body, g, p[None])[0] for g, p in zip(["shank_l", "pelvis", "head"], local)])
    proj = project_to_surface(body, world)
    np.testing.assert_allclose(proj.points, world, atol=0.5)
    # The chart's smooth normal and the mesh's interpolated normal roughly agree.
    normals = np.array([to_world(body, g, n[None])[0] - to_world(body, g, np.zeros((1, 3)))[0]
                        for g, n in zip(["shank_l", "pelvis", "head"], param.normals(x))])
    assert np.all(np.einsum("ij,ij->i", normals, proj.normal) > 0.7)


def test_real_place_markers_is_consistent_with_the_layout_record(real):
    from layoutopt.surface import place_markers

    body, charts, regions = real
    mg = np.repeat(np.arange(11), MARKERS_PER_GROUP)
    param = SurfaceParameterization(body, mg, charts=charts, regions=regions, offset_mm=7.0)
    x = param.random_params(6)
    placed = place_markers(body, param, x)
    X = body.skeleton.rest_transforms[body.group_segment[mg]]
    centre_world = np.einsum("mij,mj->mi", X[:, :3, :3], placed.positions) + X[:, :3, 3]
    np.testing.assert_allclose(centre_world, placed.surface_point + 7.0 * placed.surface_normal, atol=1e-9)
    rebuilt = np.einsum("ij,ijk->ik", placed.surface_barycentric,
                        np.asarray(body.vertices)[np.asarray(body.faces)[placed.surface_face]])
    np.testing.assert_allclose(rebuilt, placed.surface_point, atol=1e-6)
    assert np.all(face_groups(body)[placed.surface_face] == mg)
    # close to what the optimizer saw
    assert np.linalg.norm(placed.positions - param.to_positions(x), axis=1).max() < 3.0
    np.testing.assert_allclose(placed.surface_offset_mm, 7.0)


def test_real_random_params_are_allowed_and_on_the_skin(real):
    body, charts, regions = real
    mg = np.repeat(np.arange(11), MARKERS_PER_GROUP)
    param = SurfaceParameterization(body, mg, charts=charts, regions=regions)
    x = param.random_params(np.random.default_rng(7))
    assert np.array_equal(x, param.random_params(7))               # same seed, same start
    lower, upper = param.bounds
    assert np.all((x >= lower) & (x <= upper))
    assert param.allowed(x).all() and np.all(param.region_margin(x)[0] >= 0)
    world = np.einsum("mij,mj->mi", body.skeleton.rest_transforms[body.group_segment[mg], :3, :3],
                      param.to_positions(x)) + body.skeleton.rest_transforms[body.group_segment[mg], :3, 3]
    distance, _ = surface_distance(body, world)
    assert distance.max() < 2.0


def test_real_random_params_test_only_the_redrawn_markers(real):
    # the reference: every marker tested after every redraw; random_params tests the redrawn ones only,
    # and must give the same draws from the same generator
    body, charts, regions = real
    mg = np.repeat(np.arange(11), MARKERS_PER_GROUP)
    param = SurfaceParameterization(body, mg, charts=charts, regions=regions)
    lower, upper = param.bounds
    for seed in (11, 12, 13):
        rng = np.random.default_rng(seed)
        x = rng.uniform(lower, upper)
        redraws = 0
        while True:
            bad = ~param.allowed(x) | (param.region_margin(x)[0] < 0)
            if not bad.any():
                break
            idx = np.concatenate([2 * np.flatnonzero(bad), 2 * np.flatnonzero(bad) + 1])
            x[idx] = rng.uniform(lower[idx], upper[idx])
            redraws += 1
        assert redraws > 0
        assert np.array_equal(param.random_params(seed), x)


def test_offset_cache_never_returns_stale_or_shared_arrays(toy):
    body, charts = toy
    param = SurfaceParameterization(body, np.array(["thigh_l", "head", "thorax"]), charts=charts, offset_mm=7.0)
    x = np.array([0.4, 1.0, 0.3, -2.0, 0.5, 0.2])
    first = param.to_positions(x)
    first += 1000.0                                       # the caller's copy
    np.testing.assert_allclose(param.to_positions(x), first - 1000.0)
    y = x.copy()
    y[0] += 0.1
    assert not np.allclose(param.to_positions(y)[0], param.to_positions(x)[0])
    np.testing.assert_allclose(param.positions_and_jacobian(y)[1], param.jacobian(y))
