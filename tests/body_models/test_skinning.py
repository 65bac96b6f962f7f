"""Linear blend skinning (body_models.skinning)."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from body_models.mesh import load_default_body
from body_models.skeleton import build_skeleton, demo_joint_centres, forward_kinematics
from body_models.skinning import SkinningError, skin_points, surface_skin_weights


@pytest.fixture(scope="module")
def skeleton():
    return build_skeleton(demo_joint_centres())


def random_q(skeleton, seed, n):
    rng = np.random.default_rng(seed)
    lo, hi = skeleton.dof_limits[:, 0].copy(), skeleton.dof_limits[:, 1].copy()
    lo[:3], hi[:3] = -1000, 1000
    return rng.uniform(lo, hi, size=(n, skeleton.n_dofs))


def naive_skin(transforms, rest, points, index, weight):
    out = np.zeros((len(transforms), len(points), 3))
    for t in range(len(transforms)):
        for p in range(len(points)):
            total = 0.0
            for k in range(index.shape[1]):
                if index[p, k] < 0 or weight[p, k] == 0:
                    continue
                m = transforms[t, index[p, k]] @ np.linalg.inv(rest[index[p, k]])
                out[t, p] += weight[p, k] * (m @ np.r_[points[p], 1.0])[:3]
                total += weight[p, k]
            out[t, p] /= total
    return out


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), segment=st.integers(0, 12))
def test_a_point_on_one_segment_moves_rigidly_with_it(skeleton, seed, segment):
    rng = np.random.default_rng(seed)
    x = forward_kinematics(skeleton, random_q(skeleton, seed, 3))
    points = rng.uniform(-500, 1500, size=(5, 3))
    index = np.full((5, 4), -1)
    index[:, 0] = segment
    weight = np.zeros((5, 4))
    weight[:, 0] = 1.0
    posed = skin_points(x, skeleton.rest_transforms, points, index, weight)
    local = np.linalg.inv(skeleton.rest_transforms[segment]) @ np.c_[points, np.ones(5)].T
    expected = np.einsum("tij,jp->tpi", x[:, segment], local)[..., :3]
    np.testing.assert_allclose(posed, expected, atol=1e-9)
    # Distances between points on one segment are kept.
    d0 = np.linalg.norm(points[0] - points[1])
    np.testing.assert_allclose(np.linalg.norm(posed[:, 0] - posed[:, 1], axis=1), d0, rtol=1e-9)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_matches_a_naive_implementation(skeleton, seed):
    rng = np.random.default_rng(seed)
    x = forward_kinematics(skeleton, random_q(skeleton, seed, 2))
    points = rng.uniform(-500, 1500, size=(7, 3))
    index = rng.integers(-1, 13, size=(7, 4))
    index[:, 0] = rng.integers(0, 13, size=7)
    weight = rng.uniform(0.1, 1.0, size=(7, 4))
    np.testing.assert_allclose(skin_points(x, skeleton.rest_transforms, points, index, weight),
                               naive_skin(x, skeleton.rest_transforms, points, index, weight), atol=1e-8)  # fmt: skip


def test_rest_pose_leaves_points_in_place_and_single_frame_shape(skeleton):
    points = np.array([[0.0, 0, 900], [100, 0, 500], [10, 20, 30]])
    index = np.array([[0, 7, -1, -1], [9, 7, 0, 0], [3, 3, 5, -1]])
    weight = np.array([[0.5, 0.5, 0, 0], [0.7, 0.3, 0, 0], [0.2, 0.3, 0.5, 0]])
    np.testing.assert_allclose(skin_points(skeleton.rest_transforms, skeleton.rest_transforms, points, index, weight), points, atol=1e-9)
    many = skin_points(np.stack([skeleton.rest_transforms] * 3), skeleton.rest_transforms, points, index, weight)
    assert many.shape == (3, 3, 3)


def test_the_default_body_skins_at_rest_and_in_a_pose():
    body = load_default_body()
    s = body.skeleton
    np.testing.assert_allclose(skin_points(s.rest_transforms, s.rest_transforms, body.vertices, body.skin_index, body.skin_weight), body.vertices, atol=1e-6)
    q = np.zeros(34)
    q[s.dof_index("knee_l_flexion")] = np.pi / 2
    posed = skin_points(forward_kinematics(s, q), s.rest_transforms, body.vertices, body.skin_index, body.skin_weight)
    moved = np.linalg.norm(posed - body.vertices, axis=1) > 1.0
    shank = body.skin_weight[:, 0] * (body.skin_index[:, 0] == s.segment_index("shank_l")) > 0.99
    head = body.skin_index[:, 0] == s.segment_index("head")
    assert moved[shank].all() and not moved[head].any()


def test_surface_weights_interpolate_and_merge():
    index = np.array([[0, -1, -1, -1], [1, 2, -1, -1], [1, 3, -1, -1]])
    weight = np.array([[1.0, 0, 0, 0], [0.6, 0.4, 0, 0], [0.5, 0.5, 0, 0]])
    faces = np.array([[0, 1, 2]])
    i, w = surface_skin_weights(index, weight, faces, [0, 0, 0], [[1, 0, 0], [0, 0.5, 0.5], [0.2, 0.4, 0.4]])
    assert i.shape == w.shape == (3, 4)
    assert i[0].tolist() == [0, -1, -1, -1] and w[0].tolist() == [1.0, 0, 0, 0]  # at a vertex: its weights
    np.testing.assert_allclose(w.sum(axis=1), 1.0)
    # Point 1: segment 1 appears at two corners and is merged: 0.5*0.6 + 0.5*0.5 = 0.55.
    assert i[1, 0] == 1 and w[1, 0] == pytest.approx(0.55)
    assert set(i[2][w[2] > 0]) == {0, 1, 2, 3}
    i2, w2 = surface_skin_weights(index, weight, faces, [0], [[0.1, 0.45, 0.45]], n_influences=2)
    assert i2[0].tolist() == [1, 3] and w2[0].sum() == pytest.approx(1.0)  # keeps the 2 largest, renormalised


def test_surface_points_skin_between_their_vertices(skeleton):
    """A point inside a triangle whose corners lie on one segment moves rigidly with it."""
    rng = np.random.default_rng(0)
    vertices = rng.uniform(0, 100, size=(3, 3))
    index = np.array([[4, -1, -1, -1]] * 3)
    weight = np.array([[1.0, 0, 0, 0]] * 3)
    bary = np.array([[0.2, 0.3, 0.5]])
    i, w = surface_skin_weights(index, weight, [[0, 1, 2]], [0], bary)
    point = bary @ vertices
    x = forward_kinematics(skeleton, random_q(skeleton, 1, 2))
    posed_vertices = skin_points(x, skeleton.rest_transforms, vertices, index, weight)
    np.testing.assert_allclose(skin_points(x, skeleton.rest_transforms, point, i, w)[:, 0], np.einsum("p,tpi->ti", bary[0], posed_vertices), atol=1e-9)


def test_bad_input_is_named(skeleton):
    rest = skeleton.rest_transforms
    with pytest.raises(SkinningError, match=r"Expected `points` to have shape \(N, 3\), got \(4, 2\)"):
        skin_points(rest, rest, np.zeros((4, 2)), np.zeros((4, 4), int), np.ones((4, 4)))
    with pytest.raises(SkinningError, match=r"Expected `transforms` to have shape \(N, 13, 4, 4\), got \(1, 12, 4, 4\)"):
        skin_points(rest[:12], rest, np.zeros((1, 3)), np.zeros((1, 4), int), np.ones((1, 4)))
    with pytest.raises(SkinningError, match=r"Expected `skin_index` in \[-1, 12\], got max 13"):
        skin_points(rest, rest, np.zeros((1, 3)), [[13, 0, 0, 0]], [[1.0, 0, 0, 0]])
    with pytest.raises(SkinningError, match=r"Expected every point to have a positive weight, got none for points \[1\]"):
        skin_points(rest, rest, np.zeros((2, 3)), [[0, -1], [0, -1]], [[1.0, 0], [0, 0]])
    with pytest.raises(SkinningError, match="Expected `skin_weight` finite and >= 0"):
        skin_points(rest, rest, np.zeros((1, 3)), [[0, 1]], [[1.5, -0.5]])
    with pytest.raises(SkinningError, match=r"Expected `face_index` in \[0, 0\], got 0..3"):
        surface_skin_weights([[0]], [[1.0]], [[0, 0, 0]], [0, 3], [[1, 0, 0], [1, 0, 0]])
    with pytest.raises(SkinningError, match=r"Expected `barycentric` to have shape \(2, 3\), got \(1, 3\)"):
        surface_skin_weights([[0]], [[1.0]], [[0, 0, 0]], [0, 0], [[1, 0, 0]])
