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


def _random_candidates(rng, n_groups, n_points, n_cands, slots, tie):
    """Candidates of a frame: groups, assignments (distinct points per row, -1 unseen), weights."""
    group = rng.integers(0, n_groups, n_cands)
    assign = np.full((n_cands, slots), -1, dtype=np.int64)
    for c in range(n_cands):
        k = rng.integers(3, slots + 1)
        assign[c, :k] = rng.choice(n_points, k, replace=False)
    residual = rng.choice([0.5, 1.25, 2.0], n_cands) if tie else rng.uniform(0, 6, n_cands)
    return group, assign, residual


@settings(max_examples=150, deadline=None)
@given(seed=seeds, n_groups=st.integers(1, 5), n_cands=st.integers(1, 14), tie=st.booleans())
def test_compiled_packing_is_the_reference_packing(seed, n_groups, n_cands, tie):
    """packing_plan's solutions are near_optimal_packings' (the Python reference), component by component."""
    from labeler.selection import component_packings, packing_plan, _component_order, selection_rows

    rng = np.random.default_rng(seed)
    slots = 5
    group, assign, residual = _random_candidates(rng, n_groups, 12, n_cands, slots, tie)
    taken = np.zeros(n_groups, dtype=bool)
    used = np.zeros(12, dtype=bool)
    min_conf = np.full(n_groups, 3, dtype=np.int64)
    penalty = np.zeros(n_cands)
    lam, margin = 0.05, 0.05 * rng.choice([0.0, 1.0, 20.0])
    g, a, pe, re, nc, w, order, start, sol_start, entry_start, entry, fallback = packing_plan(
        group, assign, penalty, residual, taken, used, min_conf, lam=lam, margin=margin)
    g0, a0, _, re0, nc0 = selection_rows(group, assign, penalty, residual, taken, np.zeros(12, dtype=bool), min_conf)
    assert np.array_equal(g, g0) and np.array_equal(a, a0) and np.array_equal(nc, nc0)
    np.testing.assert_array_equal(w, 1.0 + 5.0 * (nc0 - 3) - lam * np.minimum(re0, 12.0))
    if len(g) == 0:
        return
    o_ref, s_ref, settled = _component_order(g, a, w, margin)
    assert np.array_equal(order, o_ref) and np.array_equal(start, s_ref)
    marked = np.zeros(12, dtype=bool)
    for q in range(len(settled)):
        comp = order[start[q]:start[q + 1]].tolist()
        if fallback[q]:
            assert not settled[q]
            continue
        got = [tuple(entry[entry_start[n]:entry_start[n + 1]].tolist()) for n in range(sol_start[q], sol_start[q + 1])]
        ref = [(comp[0],)] if settled[q] else component_packings(g, a, w, comp, margin=margin)
        assert got == ref
        for sol in ref:
            for i in sol:
                marked[a[i][a[i] >= 0]] = True
    assert np.array_equal(used, marked)  # the points of every component solved here are used


def test_assignments_forget_their_arrays_on_any_change():
    from labeler.frame_state import Assignments

    for change in (lambda d: d.__setitem__(2, ((1,), 3, 0.0)), lambda d: d.__delitem__(0), lambda d: d.pop(0),
                   lambda d: d.popitem(), lambda d: d.update({5: ((2,), 3, 0.0)}), lambda d: d.clear(),
                   lambda d: d.setdefault(7, ((3,), 3, 0.0))):
        d = Assignments({0: ((4,), 3, 0.0)})
        d.arrays = ("groups", "assign", "n", "penalty")
        change(d)
        assert d.arrays is None
