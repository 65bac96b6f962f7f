"""Tests of the asymmetry margins (layoutopt.margins) and their smooth constraints (layoutopt.objective)."""
import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.optimize import check_grad
from scipy.spatial.transform import Rotation

from layoutopt.margins import (LayoutStructureError, build_layout_structure, layout_margins,
                               polyhedron_distance, tolerance_weights, world_positions)
from layoutopt.objective import (HARD_KINDS, POSITION_HARD_KINDS, SOFT_KINDS, LayoutProblem, ObjectiveSettings,
                                 crowding_rows,
                                 constraint_terms, dense_jacobian, evaluate_problem)
from layoutopt.optimize import CylinderParameterization, GroupShape

GROUPS = ["thigh_l", "thigh_r", "head"]
MARKER_GROUP = np.array([0] * 4 + [1] * 5 + [2] * 3)
INVARIANT_FIELDS = ["congruence_margin_mm", "polyhedron_margin_mm", "polyhedron_full_margin_mm",
                    "left_right_margin_mm", "mirror_margin_mm", "isosceles_margin_mm",
                    "min_altitude_mm", "min_spacing_mm", "min_rms_spread_mm", "tolerance_margin"]


def random_positions(rng, n=12, scale=80.0):
    return np.asarray(rng.normal(size=(n, 3)) * scale)


@pytest.fixture
def structure():
    return build_layout_structure(GROUPS, MARKER_GROUP, spread_mm=[5.0, 5.0, 1.0])


@pytest.fixture
def world_structure():
    x = np.stack([np.eye(4)] * 3)
    x[1, :3, 3] = [150.0, 0, 0]
    x[2, :3, :3] = Rotation.from_rotvec([0.3, -0.2, 1.0]).as_matrix()
    x[2, :3, 3] = [0, 60.0, 40]
    return build_layout_structure(GROUPS, MARKER_GROUP, neighbour_pairs=[("thigh_l", "head"),
                                                                         ("head", "thigh_r")],
                                  group_to_world=x, spread_mm=[2.0, 3.0, 1.0])


def margin_values(margins):
    return np.array([getattr(margins, f) for f in INVARIANT_FIELDS])


# --------------------------------------------------------------------------- structure
def test_structure_counts(structure):
    assert len(structure.triangles) == 4 + 10 + 1
    assert len(structure.triangle_pairs) == 15 * 14 // 2
    assert len(structure.mirror_combos) == 4 * 1 + 10 * 2
    assert structure.left_right_pairs.tolist() == [[0, 1]]
    assert len(structure.pair_index) == 6 + 10 + 3
    # side k is opposite vertex k
    for tri, sides in zip(structure.triangles, structure.triangle_sides):
        for k in range(3):
            assert set(structure.pair_index[sides[k]]) == set(np.delete(tri, k))


def test_structure_cross_spacing_pairs(world_structure):
    assert len(world_structure.cross_spacing_pairs) == 4 * 3 + 5 * 3
    assert world_structure.neighbour_pairs.tolist() == [[0, 2], [1, 2]]


@pytest.mark.parametrize("kwargs, match", [
    (dict(group_names=["a", "b"], marker_group=[0, 0, 0, 1, 1]), r"3 or more markers.*\['b'\]"),
    (dict(group_names=["a"], marker_group=[0, 0, 1]), r"indices in \[0, 1\), got \[0, 1\]"),
    (dict(group_names=["a", "a"], marker_group=[0, 0, 0]), "unique names"),
    (dict(group_names=["a"], marker_group=[0.0, 0, 0]), "integer array"),
    (dict(group_names=["a", "b"], marker_group=[0, 0, 0, 1, 1, 1], neighbour_pairs=[("a", "c")]),
     r"group names from \['a', 'b'\], got \('a', 'c'\)"),
    (dict(group_names=["a", "b"], marker_group=[0, 0, 0, 1, 1, 1], neighbour_pairs=[("a", "b")]),
     "rest transforms when neighbour_pairs are given"),
    (dict(group_names=["a"], marker_group=[0, 0, 0], spread_mm=[0.0]), r"positive values, got \[0.0\]"),
    (dict(group_names=["a"], marker_group=[0, 0, 0], group_to_world=np.eye(4)),
     r"shape \(1, 4, 4\), got \(4, 4\)"),
    (dict(group_names=["a"], marker_group=[0, 0, 0], marker_names=["x"]), "expected 3 names, got 1"),
])
def test_structure_errors(kwargs, match):
    with pytest.raises(LayoutStructureError, match=match):
        build_layout_structure(**kwargs)


def test_positions_shape_error(structure):
    with pytest.raises(LayoutStructureError, match=r"positions: expected shape \(12, 3\), got \(11, 3\)"):
        layout_margins(np.zeros((11, 3)), structure)
    with pytest.raises(LayoutStructureError, match="finite"):
        constraint_terms(np.full((12, 3), np.nan), structure)


# --------------------------------------------------------------------------- exact margins
def naive_congruence(p, structure):
    best = math.inf
    for a, b in itertools.combinations(structure.triangles, 2):
        sa = sorted(np.linalg.norm(p[a[i]] - p[a[j]]) for i, j in [(0, 1), (0, 2), (1, 2)])
        sb = sorted(np.linalg.norm(p[b[i]] - p[b[j]]) for i, j in [(0, 1), (0, 2), (1, 2)])
        best = min(best, max(abs(x - y) for x, y in zip(sa, sb)))
    return best


def naive_polyhedron(da, db):
    if len(da) > len(db):
        da, db = db, da
    k = len(da)
    return min(max(abs(da[i, j] - db[s[i], s[j]]) for i, j in itertools.combinations(range(k), 2))
               for s in itertools.permutations(range(len(db)), k))


def test_margins_against_naive(structure):
    rng = np.random.default_rng(3)
    p = random_positions(rng)
    m = layout_margins(p, structure)
    assert m.congruence_margin_mm == pytest.approx(naive_congruence(p, structure))
    members = [structure.group_members(g) for g in range(3)]
    dist = np.linalg.norm(p[:, None] - p[None], axis=2)
    full = [naive_polyhedron(dist[np.ix_(members[a], members[a])], dist[np.ix_(members[b], members[b])])
            for a, b in itertools.combinations(range(3), 2)]
    assert m.polyhedron_full_margin_mm == pytest.approx(min(full))
    assert m.left_right_margin_mm == pytest.approx(full[0])
    # with a marker missing: thigh_l (4) loses one -> triangles; head (3) cannot lose one
    dropped = [naive_polyhedron(dist[np.ix_(members[0][list(s)], members[0][list(s)])],
                                dist[np.ix_(members[1], members[1])])
               for s in itertools.combinations(range(4), 3)]
    assert m.polyhedron_margin_mm == pytest.approx(min([min(dropped)] + full[1:]))
    # the missing-marker distinctness of two groups is bounded below by their triangle congruence
    assert m.polyhedron_margin_mm >= m.congruence_margin_mm - 1e-9
    kinds = {w.kind for w in m.worst}
    assert kinds == {"congruence", "isosceles", "altitude", "mirror", "spacing", "rms_spread",
                     "polyhedron", "left_right"}
    worst_congruence = next(w for w in m.worst if w.kind == "congruence")
    assert worst_congruence.value_mm == m.congruence_margin_mm
    assert len(worst_congruence.markers) == 6 and len(worst_congruence.groups) == 2


def test_margins_known_triangle():
    s = build_layout_structure(["a"], [0, 0, 0])
    m = layout_margins([[0, 0, 0], [30, 0, 0], [0, 40, 0]], s)
    assert (m.isosceles_margin_mm, m.min_altitude_mm, m.min_spacing_mm) == (10.0, 24.0, 30.0)
    assert math.isnan(m.mirror_margin_mm) and math.isnan(m.congruence_margin_mm)
    assert math.isnan(m.left_right_margin_mm)
    d = m.as_dict()
    assert d["n_markers"] == 3 and d["worst"][0]["kind"] == "isosceles"


def _enumerated_polyhedron(da, db, drop_one, sa=None, sb=None):
    """Every injection of every subset, as the margins were computed before the pruned search."""
    n_a, n_b = len(da), len(db)
    subsets = list(itertools.combinations(range(n_a), n_a - 1)) if drop_one and n_a >= 4 else [tuple(range(n_a))]
    best = (math.inf, (), ())
    for sub in subsets:
        maps = np.array(list(itertools.permutations(range(n_b), len(sub))))
        pi, pj = np.triu_indices(len(sub), 1)
        s = np.array(sub)
        diff = np.abs(db[maps[:, pi], maps[:, pj]] - da[s[pi], s[pj]])
        if sa is not None:
            diff = diff / np.maximum(np.maximum(sa[s[pi], s[pj]], sb[maps[:, pi], maps[:, pj]]), 1e-9)
        diff = diff.max(axis=1)
        k = int(np.argmin(diff))
        if diff[k] < best[0]:
            best = (float(diff[k]), sub, tuple(int(v) for v in maps[k]))
    return best


@settings(max_examples=40, deadline=None)
@given(st.integers(3, 5), st.integers(0, 2), st.booleans(), st.booleans(), st.integers(0, 10 ** 6))
def test_pruned_polyhedron_search_equals_enumerating_every_map(n_a, extra, drop_one, scaled, seed):
    # the same distance as enumerating every injection, also with ties (points on a coarse grid) and with
    # spreads, and a correspondence that achieves it
    rng = np.random.default_rng(seed)
    a, b = (np.round(rng.normal(size=(n, 3)) * 3) * 10 for n in (n_a, n_a + extra))
    da, db = (np.linalg.norm(x[:, None] - x[None], axis=2) for x in (a, b))
    sa = sb = None
    if scaled:
        sa, sb = (np.abs(rng.normal(size=(len(d), len(d)))) + 0.5 for d in (da, db))
        sa, sb = (s + s.T for s in (sa, sb))
    value, ra, rb = polyhedron_distance(da, db, drop_one=drop_one, scale_a=sa, scale_b=sb)
    assert value == _enumerated_polyhedron(da, db, drop_one, sa, sb)[0]
    assert len(set(ra)) == len(ra) == len(rb) == len(set(rb)) == (n_a - 1 if drop_one and n_a >= 4 else n_a)
    diff = np.abs(da[np.ix_(ra, ra)] - db[np.ix_(rb, rb)])
    if sa is not None:
        diff = diff / np.maximum(np.maximum(sa[np.ix_(ra, ra)], sb[np.ix_(rb, rb)]), 1e-9)
    assert diff.max() == value


def test_polyhedron_distance_of_large_groups_is_fast():
    # 12 markers against 13: 6e9 injections to enumerate; the pruned search needs a fraction of a second
    rng = np.random.default_rng(3)
    a, b = rng.uniform(-150, 150, size=(12, 3)), rng.uniform(-150, 150, size=(13, 3))
    da, db = (np.linalg.norm(x[:, None] - x[None], axis=2) for x in (a, b))
    value, ra, rb = polyhedron_distance(da, db, drop_one=True)
    assert len(ra) == len(rb) == 11 and value > 0
    assert np.abs(da[np.ix_(ra, ra)] - db[np.ix_(rb, rb)]).max() == value
    # the same points relabelled are at distance 0
    perm = rng.permutation(12)
    assert polyhedron_distance(da, da[np.ix_(perm, perm)])[0] == 0.0


def test_rows_without_gradients_or_soft_rows_have_the_same_values():
    rng = np.random.default_rng(5)
    s = build_layout_structure(["a", "b"], [0, 0, 0, 0, 1, 1, 1, 1, 1], neighbour_pairs=[("a", "b")],
                               group_to_world=np.tile(np.eye(4), (2, 1, 1)))
    p = rng.normal(size=(9, 3)) * 60
    full = constraint_terms(p, s)
    bare = constraint_terms(p, s, with_gradient=False)
    np.testing.assert_array_equal(bare.values, full.values)
    np.testing.assert_array_equal(bare.exact, full.exact)
    np.testing.assert_array_equal(bare.weights, full.weights)
    assert bare.gradient.shape == (len(full.values), 0, 3)
    hard = constraint_terms(p, s, soft=False)
    np.testing.assert_array_equal(hard.values, full.values[~full.soft])
    assert not hard.soft.any()


def test_polyhedron_distance_symmetric_and_drop():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(5, 3)) * 50, rng.normal(size=(4, 3)) * 50
    da, db = (np.linalg.norm(x[:, None] - x[None], axis=2) for x in (a, b))
    d_ab, ra, rb = polyhedron_distance(da, db)
    d_ba, rb2, ra2 = polyhedron_distance(db, da)
    assert d_ab == pytest.approx(d_ba) and (ra, rb) == (ra2, rb2)
    assert len(ra) == len(rb) == 4
    assert d_ab == pytest.approx(naive_polyhedron(da, db))
    assert polyhedron_distance(da, db, drop_one=True)[0] <= d_ab
    # the reported correspondence achieves the distance
    sub_a, sub_b = da[np.ix_(ra, ra)], db[np.ix_(rb, rb)]
    assert np.abs(sub_a - sub_b).max() == pytest.approx(d_ab)


rigid = st.tuples(st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
                  st.lists(st.floats(-500.0, 500.0), min_size=3, max_size=3))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2 ** 16), motion=rigid, group=st.integers(0, 2),
       mirror=st.booleans())
def test_margins_invariant_under_rigid_motion(seed, motion, group, mirror):
    structure = build_layout_structure(GROUPS, MARKER_GROUP, spread_mm=[5.0, 5.0, 1.0])
    p = random_positions(np.random.default_rng(seed))
    rot = Rotation.from_rotvec(motion[0]).as_matrix()
    if mirror:          # an improper motion: distances and |u| do not change either
        rot = rot @ np.diag([1.0, 1.0, -1.0])
    q = p.copy()
    m = MARKER_GROUP == group
    q[m] = p[m] @ rot.T + np.array(motion[1])
    np.testing.assert_allclose(margin_values(layout_margins(q, structure)),
                               margin_values(layout_margins(p, structure)), rtol=1e-7, atol=1e-7)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2 ** 16), perm_seed=st.integers(0, 2 ** 16))
def test_margins_invariant_under_vertex_order(seed, perm_seed):
    structure = build_layout_structure(GROUPS, MARKER_GROUP, spread_mm=[5.0, 5.0, 1.0])
    p = random_positions(np.random.default_rng(seed))
    order = np.random.default_rng(perm_seed).permutation(len(p))
    permuted = build_layout_structure(GROUPS, MARKER_GROUP[order], spread_mm=[5.0, 5.0, 1.0])
    np.testing.assert_allclose(margin_values(layout_margins(p[order], permuted)),
                               margin_values(layout_margins(p, structure)), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("mirror", [False, True])
def test_congruent_and_mirrored_copies_score_zero(mirror):
    structure = build_layout_structure(["shank_l", "shank_r"], [0] * 4 + [1] * 4)
    rng = np.random.default_rng(5)
    left = rng.normal(size=(4, 3)) * 60
    rot = Rotation.from_rotvec([0.4, 1.1, -0.3]).as_matrix()
    if mirror:
        rot = rot @ np.diag([-1.0, 1.0, 1.0])   # the right group is the left one's mirror image
    right = left[[2, 0, 3, 1]] @ rot.T + [10.0, 20.0, 30.0]
    m = layout_margins(np.vstack([left, right]), structure)
    assert m.congruence_margin_mm == pytest.approx(0.0, abs=1e-9)
    assert m.polyhedron_full_margin_mm == pytest.approx(0.0, abs=1e-9)
    assert m.polyhedron_margin_mm == pytest.approx(0.0, abs=1e-9)
    assert m.left_right_margin_mm == pytest.approx(0.0, abs=1e-9)
    assert m.mirror_margin_mm > 1.0


def test_planar_group_has_zero_mirror_margin():
    structure = build_layout_structure(["a"], [0] * 5)
    rng = np.random.default_rng(2)
    p = np.column_stack([rng.normal(size=(5, 2)) * 50, np.zeros(5)])
    assert layout_margins(p, structure).mirror_margin_mm == pytest.approx(0.0, abs=1e-9)
    p[4, 2] = 7.0                       # four markers stay coplanar
    assert layout_margins(p, structure).mirror_margin_mm == pytest.approx(0.0, abs=1e-9)
    tetra = build_layout_structure(["a"], [0] * 4)
    assert layout_margins(p[[0, 1, 2, 4]], tetra).mirror_margin_mm > 0.1


def test_isosceles_triangle_has_zero_isosceles_margin():
    structure = build_layout_structure(["a"], [0] * 3)
    p = np.array([[-40.0, 0, 0], [40.0, 0, 0], [0, 90.0, 0]])
    assert layout_margins(p, structure).isosceles_margin_mm == pytest.approx(0.0, abs=1e-12)
    assert constraint_terms(p, structure).values[:2].min() == pytest.approx(0.0, abs=1e-12)


def test_world_spacing(world_structure):
    p = random_positions(np.random.default_rng(8))
    w = world_positions(p, world_structure)
    dist = np.linalg.norm(w[:, None] - w[None], axis=2)
    same = MARKER_GROUP[:, None] == MARKER_GROUP[None]
    near = (MARKER_GROUP[:, None] == 2) ^ (MARKER_GROUP[None] == 2)   # thigh_l/r - head pairs
    expected = dist[np.triu((same | near), 1)].min()
    assert layout_margins(p, world_structure).min_spacing_mm == pytest.approx(expected)


def test_tolerance_weights(structure):
    w = tolerance_weights(structure)
    assert w.min() == pytest.approx(1.0)
    assert w[0, 0] > w[0, 2] > w[2, 2]          # thigh pairs need more than head pairs
    plain = layout_margins(random_positions(np.random.default_rng(1)), structure, tolerance_aware=False)
    aware = layout_margins(random_positions(np.random.default_rng(1)), structure)
    assert aware.tolerance_margin <= plain.tolerance_margin


# --------------------------------------------------------------------------- smooth constraints
def test_constraint_rows_match_exact_margins(world_structure):
    p = random_positions(np.random.default_rng(4))
    settings_ = ObjectiveSettings(min_spacing_mm=40.0, min_altitude_mm=15.0, min_rms_spread_mm=20.0,
                                  tolerance_aware=False)
    t = constraint_terms(p, world_structure, settings_)
    m = layout_margins(p, world_structure)
    soft = {k: t.exact[t.soft & (t.kind == i)] for i, k in enumerate(SOFT_KINDS)}
    hard = {k: t.values[~t.soft & (t.kind == i)] for i, k in enumerate(HARD_KINDS)}
    assert soft["congruence"].min() == pytest.approx(m.congruence_margin_mm)
    assert soft["isosceles"].min() == pytest.approx(m.isosceles_margin_mm)
    assert soft["mirror"].min() == pytest.approx(m.mirror_margin_mm)
    assert hard["spacing"].min() + 40.0 == pytest.approx(m.min_spacing_mm)
    assert hard["altitude"].min() + 15.0 == pytest.approx(m.min_altitude_mm)
    assert hard["rms_spread"].min() + 20.0 == pytest.approx(m.min_rms_spread_mm)
    # the p-norm bounds the exact congruence from above, within 3**(1/p)
    smooth, exact = t.values[t.soft & (t.kind == 0)], soft["congruence"]
    assert np.all(smooth >= exact - 1e-12)
    assert np.all(smooth <= exact * 3 ** (1 / settings_.p_norm) + 1e-12)
    assert np.all(t.weights[~t.soft] == 1.0)


def numeric_position_jacobian(p, structure, settings_, h=1e-6):
    out = []
    for m in range(len(p)):
        for c in range(3):
            hi, lo = p.copy(), p.copy()
            hi[m, c] += h
            lo[m, c] -= h
            out.append((constraint_terms(hi, structure, settings_).values
                        - constraint_terms(lo, structure, settings_).values) / (2 * h))
    return np.array(out).T.reshape(-1, len(p), 3)


def test_position_gradients_match_finite_differences(world_structure):
    # crowding on, with a tolerance that keeps its rows uncapped at these spread-out positions
    settings_ = ObjectiveSettings(min_rms_spread_mm=10.0, crowding_mm=150.0)
    p = random_positions(np.random.default_rng(11))
    t = constraint_terms(p, world_structure, settings_)
    analytic = np.zeros((len(t.values), len(p), 3))
    for k in range(t.markers.shape[1]):
        np.add.at(analytic, (np.arange(len(t.values)), t.markers[:, k]), t.gradient[:, k])
    numeric = numeric_position_jacobian(p, world_structure, settings_)
    for soft, kinds in ((True, SOFT_KINDS), (False, POSITION_HARD_KINDS)):
        for i, kind in enumerate(kinds):
            rows = (t.soft == soft) & (t.kind == i)
            assert rows.any(), kind
            np.testing.assert_allclose(analytic[rows], numeric[rows], atol=1e-5, err_msg=kind)


@pytest.fixture
def cylinder_problem(world_structure):
    shapes = [GroupShape.limb(80.0, 420.0), GroupShape.limb(80.0, 420.0),
              GroupShape("sphere", (95.0, 95.0), (-math.pi, math.pi), (-0.3, 1.2), (0, 0, 120.0))]
    param = CylinderParameterization.from_shapes(shapes, MARKER_GROUP)
    return LayoutProblem(world_structure, param, ObjectiveSettings(min_rms_spread_mm=10.0))


def test_parameter_gradients_check_grad(cylinder_problem):
    """Every row's gradient w.r.t. x, checked with scipy's check_grad at a generic layout."""
    param = cylinder_problem.parameterization
    lower, upper = param.bounds
    x0 = np.random.default_rng(6).uniform(lower, upper)
    v = evaluate_problem(cylinder_problem, x0)
    scale = np.linalg.norm(np.vstack([v.soft_jac, v.hard_jac]), axis=1)

    def row(k):
        def f(x):
            w = evaluate_problem(cylinder_problem, x, with_jacobian=False)
            return np.concatenate([w.soft_values, w.hard_values])[k]

        def g(x):
            w = evaluate_problem(cylinder_problem, x)
            return np.vstack([w.soft_jac, w.hard_jac])[k]
        return f, g

    n_rows = len(v.soft_values) + len(v.hard_values)
    kinds = np.concatenate([v.soft_kind, v.hard_kind + len(SOFT_KINDS)])
    # two rows of every kind, plus a few at random
    picks = {int(np.flatnonzero(kinds == k)[j]) for k in np.unique(kinds) for j in (0, -1)}
    picks |= set(np.random.default_rng(0).choice(n_rows, 8, replace=False).tolist())
    for k in sorted(picks):
        f, g = row(k)
        err = check_grad(f, g, x0, epsilon=1e-6)
        assert err <= 1e-4 * max(1.0, scale[k]), (k, kinds[k], err)


def test_row_subset_jacobian(cylinder_problem):
    x0 = np.random.default_rng(7).uniform(*cylinder_problem.parameterization.bounds)
    full = evaluate_problem(cylinder_problem, x0)
    soft_rows, hard_rows = np.array([3, 0, 17]), np.array([5, 1])
    part = evaluate_problem(cylinder_problem, x0, soft_rows=soft_rows, hard_rows=hard_rows)
    np.testing.assert_array_equal(part.soft_jac, full.soft_jac[soft_rows])
    np.testing.assert_array_equal(part.hard_jac, full.hard_jac[hard_rows])
    assert part.score == full.score and part.violation_mm == full.violation_mm
    # gradients are computed for the asked rows only; congruence, isosceles and mirror rows alike
    n_soft = len(full.soft_values)
    first = [int(np.flatnonzero(full.soft_kind == k)[0]) for k in (0, 1, 2)]
    some = np.array([n_soft - 1, first[1] + 1, 2, *first, n_soft // 3])
    part = evaluate_problem(cylinder_problem, x0, soft_rows=some)
    assert set(full.soft_kind[some].tolist()) == {0, 1, 2}
    np.testing.assert_array_equal(part.soft_jac, full.soft_jac[some])
    np.testing.assert_array_equal(part.soft_values, full.soft_values)


def test_dense_jacobian(cylinder_problem):
    param = cylinder_problem.parameterization
    x0 = np.random.default_rng(2).uniform(*param.bounds)
    dense = dense_jacobian(param, x0)
    assert dense.shape == (12, 3, param.n_params)
    np.testing.assert_array_equal(dense[:, :, param.param_index[:, 0]].diagonal(axis1=0, axis2=2).T,
                                  param.jacobian(x0)[:, :, 0])


def test_settings_errors(structure):
    with pytest.raises(ValueError, match=r"p_norm: expected >= 2 \(smooth\), got 1"):
        ObjectiveSettings(p_norm=1)
    with pytest.raises(ValueError, match="family_scale"):
        ObjectiveSettings(family_scale=(("congruence", 1.0),))
    with pytest.raises(LayoutStructureError, match="expected a Parameterization, got int"):
        LayoutProblem(structure, 3)


def test_posed_spacing_rows_and_gradients(world_structure):
    """Neighbouring groups' markers keep their distance in the fold poses too; gradients exact."""
    poses = np.stack([world_structure.group_to_world] * 2)
    poses[0, 1, :3, :3] = Rotation.from_rotvec([0, 1.2, 0]).as_matrix()   # head turned about y
    poses[1, 2, :3, 3] += [0, -30.0, 0]                                    # thigh_r moved
    posed = build_layout_structure(GROUPS, MARKER_GROUP, neighbour_pairs=[("thigh_l", "head"), ("head", "thigh_r")],
                                   group_to_world=world_structure.group_to_world, pose_to_world=poses,
                                   spread_mm=[2.0, 3.0, 1.0])
    p = random_positions(np.random.default_rng(12))
    plain = ObjectiveSettings()
    with_poses = ObjectiveSettings(min_posed_spacing_mm=25.0)
    base = constraint_terms(p, posed, plain)
    t = constraint_terms(p, posed, with_poses)
    cp = posed.cross_spacing_pairs
    n = 2 * len(cp)
    assert len(t.values) == len(base.values) + n
    # the posed rows follow the rest-pose spacing rows; everything else is unchanged
    i0 = int(np.flatnonzero(np.r_[t.values[: len(base.values)] != base.values, True])[0])
    extra = t.values[i0 : i0 + n]
    np.testing.assert_array_equal(np.r_[t.values[:i0], t.values[i0 + n:]], base.values)
    assert np.all(~t.soft[i0 : i0 + n]) and np.all(t.kind[i0 : i0 + n] == HARD_KINDS.index("spacing"))
    mg = MARKER_GROUP
    for k, pose in enumerate(poses):
        w = np.einsum("mij,mj->mi", pose[mg, :3, :3], p) + pose[mg, :3, 3]
        expected = np.linalg.norm(w[cp[:, 0]] - w[cp[:, 1]], axis=1) - 25.0
        np.testing.assert_allclose(extra[k * len(cp):(k + 1) * len(cp)], expected)
    analytic = np.zeros((len(t.values), len(p), 3))
    for k in range(t.markers.shape[1]):
        np.add.at(analytic, (np.arange(len(t.values)), t.markers[:, k]), t.gradient[:, k])
    numeric = numeric_position_jacobian(p, posed, with_poses)
    rows = slice(i0, i0 + n)
    np.testing.assert_allclose(analytic[rows], numeric[rows], atol=1e-5)


# --------------------------------------------------------------------------- crowding (opt-in)
def test_crowding_is_off_by_default_and_rejects_bad_settings():
    p = random_positions(np.random.default_rng(2), n=9)
    s = build_layout_structure(["a", "b"], [0] * 4 + [1] * 5)
    off = constraint_terms(p, s)
    assert not (off.kind[off.soft] == SOFT_KINDS.index("crowding")).any()
    on = constraint_terms(p, s, ObjectiveSettings(crowding_mm=25.0))
    n = (on.kind[on.soft] == SOFT_KINDS.index("crowding")).sum()
    assert n == 3                                   # (a, a), (a, b), (b, b)
    np.testing.assert_array_equal(on.values[~on.soft], off.values[~off.soft])
    with pytest.raises(ValueError, match="crowding_mm"):
        ObjectiveSettings(crowding_mm=0.0)
    with pytest.raises(ValueError, match="crowding_power"):
        ObjectiveSettings(crowding_mm=25.0, crowding_power=-1.0)


def test_crowding_one_pair_reads_as_its_distance_and_far_pairs_are_capped():
    tri = np.array([[0.0, 0, 0], [50, 0, 0], [0, 70, 0]])
    s = build_layout_structure(["a", "b"], [0, 0, 0, 1, 1, 1])
    for delta, expect in ((8.0, None), (90.0, 100.0)):
        other = tri.copy()
        other[2, 1] += delta                        # sides 50, 70 + delta, hypotenuse grows less
        sides_a = np.sort([50, 70, np.hypot(50, 70)])
        sides_b = np.sort([50, 70 + delta, np.hypot(50, 70 + delta)])
        gap = np.abs(sides_a - sides_b).max()
        c, pairs, _, _ = crowding_rows(np.concatenate([tri, other]), s, ObjectiveSettings(crowding_mm=25.0))
        assert pairs.tolist() == [[0, 1]]
        if expect is None:                          # one near pair: about its own congruence distance
            assert gap <= c[0] <= 1.08 * gap
        else:                                       # beyond the tolerance: the cap, 4 * tau
            assert c[0] == expect


def test_crowding_adds_up_the_pairs_of_two_groups():
    """c**-q is the sum over triangle pairs of the one-pair terms: more near pairs, lower row."""
    rng = np.random.default_rng(4)
    a = rng.normal(size=(3, 3)) * 40
    b = a[[0, 1, 2, 0]] + rng.normal(size=(4, 3)) * 6      # near-copies (and degenerate ones), all within tau
    settings_ = ObjectiveSettings(crowding_mm=200.0)
    s = build_layout_structure(["a", "b"], [0] * 3 + [1] * 4)
    c, pairs, _, _ = crowding_rows(np.concatenate([a, b]), s, settings_)
    cross = c[pairs.tolist().index([0, 1])]
    q = settings_.crowding_power
    singles = []
    two = build_layout_structure(["a", "b"], [0] * 3 + [1] * 3)
    for k in itertools.combinations(range(4), 3):
        one, _, _, _ = crowding_rows(np.concatenate([a, b[list(k)]]), two, settings_)
        singles.append(one[0])
    singles = np.array(singles)
    np.testing.assert_allclose(cross ** -q, np.sum(singles ** -q), rtol=1e-9)
    assert (singles < 4 * settings_.crowding_mm).all() and cross < singles.min()


# --------------------------------------------------------------------------- skin motion near joints
def joint_structure(world_structure, joints):
    s = world_structure
    return build_layout_structure(GROUPS, MARKER_GROUP, neighbour_pairs=[("thigh_l", "head"), ("head", "thigh_r")],
                                  group_to_world=s.group_to_world, spread_mm=s.spread_mm, joint_centres=joints)


def test_joint_amplitude_is_the_soft_tissue_models_factor(world_structure):
    from layoutopt.objective import joint_amplitude

    s = joint_structure(world_structure, [[150.0, 0, 0], [0, 0, 0]])
    # thigh_r's frame sits at (150, 0, 0): its marker at the origin is on the first joint
    p = np.zeros((12, 3))
    p[:4] = [[-100.0, 0, 0]] * 4
    h, dh = joint_amplitude(p, s)
    np.testing.assert_allclose(h[:4], 1 + np.exp(-1.0))
    np.testing.assert_allclose(h[4:9], 2.0)
    np.testing.assert_allclose(dh[4:9], 0.0, atol=1e-12)
    h0, dh0 = joint_amplitude(p, world_structure)   # no joint centres: no factor
    assert np.all(h0 == 1) and np.all(dh0 == 0)


def test_margins_near_joints_count_less_and_gradients_stay_exact(world_structure):
    p = random_positions(np.random.default_rng(5))
    s = joint_structure(world_structure, [[0.0, 0, 0], [150.0, 0, 0], [20.0, 80.0, 60.0]])
    on = ObjectiveSettings(amplitude_aware=True)
    t = constraint_terms(p, s, on)
    plain = constraint_terms(p, s, ObjectiveSettings())
    soft = t.soft
    ratio = t.values[soft] / plain.values[soft]
    assert np.all(ratio <= 1 + 1e-12) and ratio.min() < 0.9      # divided by a factor >= 1, some near joints
    np.testing.assert_array_equal(t.values[~soft], plain.values[~soft])   # hard rows untouched
    np.testing.assert_allclose(t.exact[soft] / plain.exact[soft], ratio)
    analytic = np.zeros((len(t.values), len(p), 3))
    for k in range(t.markers.shape[1]):
        np.add.at(analytic, (np.arange(len(t.values)), t.markers[:, k]), t.gradient[:, k])
    numeric = numeric_position_jacobian(p, s, on)
    np.testing.assert_allclose(analytic[soft], numeric[soft], atol=1e-5)
    # a subset of congruence rows gets the same gradients
    sel = np.array([1, 4, 9])
    sub = constraint_terms(p, s, on, gradient_soft_rows=sel)
    np.testing.assert_allclose(sub.gradient[:3], t.gradient[sel])
