"""Margins in soft-tissue spreads, and the spreads measured under the soft-tissue model."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from layoutopt.design import build_design_problem, layout_from_params
from layoutopt.margins import build_layout_structure, layout_margins
from layoutopt.spreads import pair_distance_spreads, sigma_margins


@pytest.fixture(scope="module")
def layout(body):
    setup = build_design_problem(body, {"head": 3, "thigh_l": 4, "thigh_r": 4})
    return layout_from_params(setup, setup.parameterization.random_params(2))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10 ** 6), spread=st.floats(0.5, 20.0))
def test_equal_spreads_turn_mm_margins_into_spreads(seed, spread):
    rng = np.random.default_rng(seed)
    mg = np.repeat([0, 1], [4, 5])
    structure = build_layout_structure(["a", "b"], mg)
    p = rng.uniform(-100, 100, (9, 3))
    mm = layout_margins(p, structure)
    sigma = sigma_margins(p, structure, np.full((9, 9), spread))
    assert sigma["congruence_margin_sigma"] == pytest.approx(mm.congruence_margin_mm / spread)
    assert sigma["polyhedron_margin_sigma"] == pytest.approx(mm.polyhedron_margin_mm / spread)
    assert sigma["isosceles_margin_sigma"] == pytest.approx(mm.isosceles_margin_mm / spread)
    assert sigma["mirror_margin_sigma"] == pytest.approx(mm.mirror_margin_mm / spread)


def test_the_larger_spread_of_the_two_distances_counts():
    structure = build_layout_structure(["a"], [0, 0, 0])
    spreads = np.array([[0, 2.0, 4.0], [2.0, 0, 1.0], [4.0, 1.0, 0]])
    # sides 30 (0-1, spread 2), 40 (0-2, spread 4), 50 (1-2, spread 1): 10 / 4 and 10 / 4
    out = sigma_margins([[0, 0, 0], [30, 0, 0], [0, 40, 0]], structure, spreads)
    assert out["isosceles_margin_sigma"] == pytest.approx(2.5)
    assert np.isnan(out["mirror_margin_sigma"]) and np.isnan(out["congruence_margin_sigma"])
    with pytest.raises(ValueError, match=r"spreads: expected shape \(3, 3\), got \(2, 2\)"):
        sigma_margins([[0, 0, 0], [30, 0, 0], [0, 40, 0]], structure, np.ones((2, 2)))


def test_spreads_vanish_without_soft_tissue_and_the_thigh_moves_more_than_the_head(body, layout):
    rigid = pair_distance_spreads(layout, body, sta_mm=0.0, frames=40, seeds=(0,))
    mg = np.asarray(layout.marker_group)
    same = mg[:, None] == mg[None]
    assert np.all(np.isnan(rigid[~same])) and np.nanmax(rigid) < 1e-6
    soft = pair_distance_spreads(layout, body, sta_mm=5.0, frames=200, seeds=(0, 1))
    head = soft[np.ix_(mg == 0, mg == 0)][np.triu_indices(3, 1)]
    thigh = soft[np.ix_(mg == 1, mg == 1)][np.triu_indices(4, 1)]
    assert np.median(thigh) > 2 * np.median(head) > 0
    double = pair_distance_spreads(layout, body, sta_mm=10.0, frames=200, seeds=(0, 1))
    # the displacement field scales with sta_mm; a distance is close to linear in small displacements
    np.testing.assert_allclose(double[same], 2 * soft[same], rtol=0.1, atol=1e-9)
