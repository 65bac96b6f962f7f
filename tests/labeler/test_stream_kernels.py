"""The compiled kernels of the causal labeler (labeler.stream_poses, labeler.stream_tracker) against the
plain numpy formulas they replace."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.distance import cdist
from scipy.spatial.transform import Rotation

from labeler.stream_poses import (
    _predict_kernel,
    _rotation_vector,
    _width,
    _width_kernel,
)
from labeler.stream_tracker import (
    link_kernel,
    predicted_markers,
    rotation_matrices,
    rotation_vectors,
)
from labeler.trajectories import clear_matches


def _rotations(rng, n):
    r = Rotation.random(n, random_state=rng).as_matrix()
    # the special cases: none, a half turn (the axis from the symmetric part), nearly a half turn
    near_pi = Rotation.from_rotvec([[0.0, np.pi - 1e-9, 0.0]]).as_matrix()
    return np.concatenate([r, np.eye(3)[None], Rotation.from_rotvec([[np.pi, 0, 0]]).as_matrix(), near_pi])


def test_the_compiled_rotation_vector_is_rotation_vectors():
    r = _rotations(np.random.default_rng(0), 50)
    want = rotation_vectors(r)
    got = np.array([_rotation_vector(np.ascontiguousarray(m)) for m in r])
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_the_compiled_prediction_moves_each_pose_by_its_velocities():
    rng = np.random.default_rng(1)
    g = 7
    r0 = Rotation.random(g, random_state=rng).as_matrix()
    t0 = rng.normal(0, 500, (g, 3))
    cm = rng.normal(0, 50, (g, 3))
    v = rng.normal(0, 5, (g, 3))
    w = rng.normal(0, 0.05, (g, 3))
    w[0] = 0.0  # a group at rest turns by nothing
    n = rng.integers(0, 4, g).astype(np.float64)
    r, t = _predict_kernel(r0, t0, cm, v, w, n)
    rot = rotation_matrices(w * n[:, None])
    np.testing.assert_allclose(r, np.matmul(rot, r0), atol=1e-12)
    # the model centroid moves by v per frame
    centre = np.einsum("gij,gj->gi", r, cm) + t
    np.testing.assert_allclose(centre, np.einsum("gij,gj->gi", r0, cm) + t0 + v * n[:, None], atol=1e-9)


def test_the_compiled_links_are_clear_matches():
    rng = np.random.default_rng(2)
    for trial in range(30):
        n, k = rng.integers(0, 12), rng.integers(0, 12)
        pos = rng.uniform(0, 200, (n, 3))
        vel = rng.normal(0, 5, (n, 3))
        moving = rng.random(n) < 0.7
        age = rng.integers(1, 4, n).astype(np.int64)
        x = np.concatenate([pos + vel * age[:, None] + rng.normal(0, 3, (n, 3)), rng.uniform(0, 200, (k, 3))])
        x = x[rng.permutation(len(x))]
        r, c = link_kernel(pos, vel, moving, age, x, 25.0, 40.0, 2.0, 6.0)
        pred = pos + vel * age[:, None]
        gate = np.where(moving, 25.0 * age, 40.0 + 25.0 * (age - 1))
        if n and len(x):
            want_r, want_c, _ = clear_matches(cdist(pred, x), gate, separation=2.0, separation_mm=6.0)
        else:
            want_r = want_c = np.zeros(0, dtype=np.int64)
        assert r.tolist() == want_r.tolist() and c.tolist() == want_c.tolist(), trial


def test_the_compiled_prior_puts_each_fresh_group_marker_where_its_pose_does():
    rng = np.random.default_rng(3)
    table = np.array([[0, 1, 2, -1], [3, 4, 5, 6], [7, 8, 9, -1]])
    model = rng.normal(0, 60, (3, 4, 3))
    r = Rotation.random(3, random_state=rng).as_matrix()
    t = rng.normal(0, 300, (3, 3))
    pose_age = np.array([0, 5, 2])  # group 1 is too old for a prior of 3 frames
    pred = predicted_markers(np.arange(3), pose_age, 3, table, model, r, t, 10)
    want = np.full((10, 3), np.nan)
    for gi in (0, 2):
        ok = table[gi] >= 0
        want[table[gi][ok]] = (model[gi] @ r[gi].T + t[gi])[ok]
    np.testing.assert_allclose(pred, want, atol=1e-9)
    assert np.isnan(pred[[3, 4, 5, 6]]).all()


@pytest.mark.parametrize("points", [
    [[0.0, 0, 0], [100, 0, 0], [200, 0.5, 0]],
    [[0.0, 0, 0], [100, 0, 0], [0, 80, 0], [30, 20, 90]],
])
def test_the_compiled_width_is_the_second_singular_value(points):
    p = np.array(points)
    want = np.linalg.svd(p - p.mean(axis=0), compute_uv=False)[1]
    assert _width(p) == pytest.approx(want, abs=1e-9)
    assert _width_kernel(p[:2]) == 0.0
