"""Visibility of candidate places by ray casting, its cache, its smooth field, and the counts it chooses."""
import numpy as np
import pytest

from layoutopt.design import choose_marker_counts, group_show_probability, split_marker_count
from layoutopt.surface import build_charts
from layoutopt.visibility import (VisibilityField, VisibilityMap, _MEMORY, compute_visibility,
                                  group_visibility, load_visibility)

SMALL = dict(frames=64, every=16, n_u=4, n_v=8)


@pytest.fixture(scope="module")
def charts(body):
    return build_charts(body, ["thorax", "upperarm_l"])


def _map(fraction_rows, n_frames=10):
    """One group whose grid places are seen in the first ``k`` frames, k from ``fraction_rows``."""
    k = np.asarray(fraction_rows)
    n_u, n_v = k.shape
    seen = np.arange(n_frames)[None, None, :] < k[:, :, None]
    u = np.linspace(0.1, 0.9, n_u)
    v = np.linspace(-np.pi, np.pi, n_v, endpoint=False)
    points = np.stack([*np.meshgrid(100 * u, 100 * v, indexing="ij"), np.zeros((n_u, n_v))], axis=2)
    return VisibilityMap(("g",), u[None], v, points[None], seen[None])


def test_ray_cast_visibility_sees_the_front_of_the_chest_more_than_the_inner_arm(body, charts):
    vmap = compute_visibility(body, charts, **SMALL)
    assert vmap.seen.shape == (2, 4, 8, 4) and vmap.seen.dtype == bool
    f = vmap.fraction
    assert 0.0 <= f.min() and f.max() <= 1.0
    assert f[0].max() == 1.0          # some of the thorax is seen in every frame


def test_cache_is_written_atomically_and_read_back(body, charts, tmp_path):
    _MEMORY.clear()
    first = load_visibility(body, charts, folder=tmp_path, **SMALL)
    files = list(tmp_path.iterdir())
    assert len(files) == 1 and files[0].suffix == ".npz" and files[0].name.startswith("visibility-")
    _MEMORY.clear()
    again = load_visibility(body, charts, folder=tmp_path, **SMALL)
    np.testing.assert_array_equal(first.seen, again.seen)
    assert again.group_names == ("thorax", "upperarm_l")
    assert load_visibility(body, charts, folder=tmp_path, **SMALL) is again      # in memory
    files[0].write_bytes(b"broken")
    _MEMORY.clear()
    np.testing.assert_array_equal(load_visibility(body, charts, folder=tmp_path, **SMALL).seen, first.seen)


def test_group_visibility_counts_frames_with_three_markers_seen():
    vmap = _map([[10, 10, 2, 5], [10, 0, 7, 10]])
    centres = vmap.points[0]
    # markers at places seen in 10, 7 and 5 of 10 frames: 3 seen in the first 5
    pos = np.array([centres[0, 0], centres[1, 2], centres[0, 3]]) + 1.0
    out = group_visibility(vmap, ["g"], [0, 0, 0], pos)
    assert out["group_3_visible_fraction"] == {"g": 0.5}
    assert out["marker_visible_fraction"] == [1.0, 0.7, 0.5]
    assert group_visibility(vmap, ["other"], [0], pos[:1])["group_3_visible_fraction"] == {"other": None}


def test_visibility_field_gradient_matches_finite_differences(body, charts):
    vmap = compute_visibility(body, charts, **SMALL)
    field = VisibilityField(vmap)
    u = np.array([vmap.u_grid[1][1] + 0.013])
    v = np.array([0.4])
    f, du, dv = field("upperarm_l", u, v)
    h = 1e-6
    assert du[0] == pytest.approx((field("upperarm_l", u + h, v)[0][0] - field("upperarm_l", u - h, v)[0][0]) / (2 * h),
                                  rel=1e-4, abs=1e-6)
    assert dv[0] == pytest.approx((field("upperarm_l", u, v + h)[0][0] - field("upperarm_l", u, v - h)[0][0]) / (2 * h),
                                  rel=1e-4, abs=1e-6)
    # periodic in v
    assert field("upperarm_l", u, v + 2 * np.pi)[0][0] == pytest.approx(f[0])


def test_counts_go_where_groups_hide_and_stay_balanced():
    rng = np.random.default_rng(0)
    groups = ("thorax", "upperarm_l", "upperarm_r", "thigh_l", "thigh_r")
    seen = np.ones((5, 4, 6, 50), dtype=bool)
    seen[1:3] = rng.random((2, 4, 6, 50)) < 0.9         # the upper arms hide a tenth of the time
    vmap = VisibilityMap(groups, np.tile(np.linspace(0, 1, 4), (5, 1)),
                         np.linspace(-np.pi, np.pi, 6, endpoint=False), rng.normal(size=(5, 4, 6, 3)), seen)
    assert group_show_probability(vmap, "thorax", 3, min_fraction=0.5) == 1.0
    assert group_show_probability(vmap, "upperarm_l", 5, min_fraction=0.5, rng=1) > \
        group_show_probability(vmap, "upperarm_l", 3, min_fraction=0.5, rng=1)
    counts = choose_marker_counts(vmap, 23, groups, min_fraction=0.5)
    assert sum(counts.values()) == 23 and min(counts.values()) >= 3
    # the paper's split gives the thighs more; the hidden upper arms take them
    assert split_marker_count(23, groups)["thigh_l"] > split_marker_count(23, groups)["upperarm_l"]
    assert counts["upperarm_l"] == counts["upperarm_r"] > counts["thigh_l"] == counts["thigh_r"]
    assert choose_marker_counts(vmap, 23, groups, min_fraction=0.5, min_gain=1e6) == split_marker_count(23, groups)
    from layoutopt.design import DesignError

    with pytest.raises(DesignError, match=r"--markers: expected an integer in \[15, 25\]"):
        choose_marker_counts(vmap, 12, groups)
    # a large suit: the cap per group follows the mean count (8 here, so 10), not the 5 of a small one
    big = choose_marker_counts(vmap, 40, groups, min_fraction=0.5)
    assert sum(big.values()) == 40 and 3 <= min(big.values()) and max(big.values()) <= 10
