"""Laws of the engine's compiled kernels: the rigid fit, the joint check, the frame table."""
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from labeler.distances import frame_table
from labeler.rigid import fit_rigid, rigid_poses

seeds = st.integers(0, 2**31 - 1)


def _svd_kabsch(p, q, w):
    """The textbook weighted Kabsch (SVD, determinant fixed), one fit."""
    cp = (p * w[:, None]).sum(0) / w.sum()
    cq = (q * w[:, None]).sum(0) / w.sum()
    h = ((p - cp) * w[:, None]).T @ (q - cq)
    u, _, vt = np.linalg.svd(h)
    dfix = np.diag([1.0, 1.0, np.sign(np.linalg.det(vt.T @ u.T))])
    r = vt.T @ dfix @ u.T
    return r, cq - r @ cp


@settings(max_examples=60, deadline=None)
@given(seed=seeds, n=st.integers(3, 7), mirror=st.booleans(), noise=st.sampled_from([0.0, 0.5, 20.0]))
def test_rigid_poses_match_the_svd_kabsch(seed, n, mirror, noise):
    rng = np.random.default_rng(seed)
    p = rng.uniform(-100, 100, (2, n, 3))
    rot = Rotation.random(random_state=seed)
    q = rot.apply(p.reshape(-1, 3)).reshape(p.shape) * (-1.0 if mirror else 1.0) + rng.normal(0, 300, 3)
    q = q + rng.normal(0, noise, q.shape)
    w = np.ones((2, n))
    w[1, 3:] = rng.random(n - 3) < 0.5
    q[1][w[1] == 0] = np.nan  # unweighted rows are never read
    r, t = rigid_poses(p, q, w)
    for b in range(2):
        keep = w[b] > 0
        r0, t0 = _svd_kabsch(p[b][keep], q[b][keep], w[b][keep])
        np.testing.assert_allclose(np.linalg.det(r[b]), 1.0, atol=1e-9)
        np.testing.assert_allclose(r[b], r0, atol=1e-7)
        np.testing.assert_allclose(t[b], t0, atol=1e-5)


def test_fit_rigid_moves_the_model_onto_a_rotated_copy():
    p = np.array([[[0.0, 0, 0], [100, 0, 0], [0, 60, 0], [20, 10, 50]]])
    q = Rotation.from_euler("xyz", [10, 20, 30], degrees=True).apply(p[0])[None] + 7.0
    np.testing.assert_allclose(fit_rigid(p, q, np.ones((1, 4))), q, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(seed=seeds, k=st.integers(0, 60), dup=st.integers(0, 5))
def test_frame_table_drops_nan_rows_and_later_duplicates(seed, k, dup):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-1000, 1000, (k, 3))
    if k:
        pts[rng.random(k) < 0.2] = np.nan
        for _ in range(dup):  # a point repeated later (within the duplicate distance) is dropped
            i, j = rng.integers(0, k, 2)
            if i < j and np.all(np.isfinite(pts[i])):
                pts[j] = pts[i] + 0.1
    t = frame_table(pts)
    finite = np.flatnonzero(np.all(np.isfinite(pts), axis=1))
    want = [i for n_i, i in enumerate(finite)
            if not any(np.linalg.norm(pts[i] - pts[j]) < 0.5 for j in finite[:n_i])]
    assert t.index.tolist() == want
    np.testing.assert_array_equal(t.x, pts[t.index])
    np.testing.assert_allclose(t.d, np.linalg.norm(t.x[:, None] - t.x[None], axis=2), atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(seed=seeds, r=st.integers(1, 7), extra=st.integers(0, 8), kind=st.sampled_from(["float", "ties", "padded"]),
       tall=st.booleans())
def test_compiled_assignment_is_scipys(seed, r, extra, kind, tall):
    # the port must give scipy's answer, ties included (the padded tables of the child step tie a lot)
    from scipy.optimize import linear_sum_assignment

    from labeler.assignment import solve_assignment

    rng = np.random.default_rng(seed)
    c = r + extra
    if kind == "float":
        cost = rng.random((r, c))
    elif kind == "ties":
        cost = rng.integers(0, 3, (r, c)).astype(float)
    else:
        sub = np.where(rng.random((r, c)) < 0.5, rng.random((r, c)), 1e9)
        cost = np.concatenate([sub, np.full((r, r), 1e6)], axis=1)
    if tall:
        cost = np.ascontiguousarray(cost.T)
    rows, cols = solve_assignment(cost)
    want_rows, want_cols = linear_sum_assignment(cost)
    np.testing.assert_array_equal(rows, want_rows)
    np.testing.assert_array_equal(cols, want_cols)
