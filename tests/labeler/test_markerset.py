"""Tests of labeler.markerset: construction, validation, fitting from trajectories."""
from dataclasses import FrozenInstanceError

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from labeler.markerset import (
    MarkerSet,
    MarkerSetError,
    concatenate_markersets,
    markerset_from_positions,
    markerset_from_trajectories,
    rigid_align,
)

POS = np.array([[0, 0, 0], [120, 0, 0], [0, 70, 0], [30, 20, 90], [200, 10, 5], [210, 80, 0], [260, 0, 40]], float)
NAMES = ["a", "b", "c", "d", "e", "f", "g"]
GROUPS = {"one": ["a", "b", "c", "d"], "two": ["e", "f", "g"]}


def _pairwise(x):
    return np.linalg.norm(x[..., :, None, :] - x[..., None, :, :], axis=-1)


def test_from_positions_fields():
    ms = markerset_from_positions(NAMES, GROUPS, POS, spread_mm={"one": 1.0, "two": 2.0})
    assert ms.names == tuple(NAMES)
    assert ms.group_names == ("one", "two")
    assert ms.group_parents == (None, None)
    assert ms.marker_group.tolist() == [0, 0, 0, 0, 1, 1, 1]
    assert ms.n_markers == 7 and ms.n_groups == 2
    np.testing.assert_allclose(ms.distance_mean[:4, :4], _pairwise(POS[:4]))
    assert np.all(np.isnan(ms.distance_mean[:4, 4:]))
    np.testing.assert_array_equal(ms.distance_min[:4, :4], ms.distance_max[:4, :4])
    assert ms.distance_std[0, 1] == 1.0 and ms.distance_std[4, 5] == 2.0 and ms.distance_std[0, 0] == 0.0
    assert ms.group_members("two").tolist() == [4, 5, 6]
    assert ms.marker_index("f") == 5
    assert ms.parent_index("one") == -1


def test_marker_group_array_names_groups():
    ms = markerset_from_positions(NAMES, np.array([0, 0, 0, 0, 1, 1, 1]), POS)
    assert ms.group_names == ("group0", "group1")


def test_frozen_and_read_only():
    ms = markerset_from_positions(NAMES, GROUPS, POS)
    with pytest.raises(FrozenInstanceError):
        ms.names = ("x",)
    with pytest.raises(ValueError, match="read-only"):
        ms.positions[0, 0] = 1.0


def test_tolerance_floor_and_scale():
    ms = markerset_from_positions(NAMES, GROUPS, POS, spread_mm=0.5)
    tol = ms.tolerance_mm(scale=3.0, floor_mm=2.0)
    assert tol[0, 1] == 2.0
    assert ms.tolerance_mm(scale=10.0, floor_mm=2.0)[0, 1] == 5.0
    assert np.isnan(tol[0, 5])
    with pytest.raises(MarkerSetError, match="finite non-negative"):
        ms.tolerance_mm(scale=-1.0)


@pytest.mark.parametrize(
    "names, groups, parents, match",
    [
        (["a", "a", "c", "d", "e", "f", "g"], {"one": ["a", "c", "d"], "two": ["e", "f", "g"]}, None, "unique marker names"),
        (NAMES, {"one": ["a", "b", "c", "x"], "two": ["e", "f", "g"]}, None, "unknown marker 'x'"),
        (NAMES, {"one": ["a", "b", "c", "d"], "two": ["d", "e", "f", "g"]}, None, "already in 'one'"),
        (NAMES, {"one": ["a", "b", "c", "d", "e"], "two": ["f", "g"]}, None, "3 or more markers, or a parent group"),
        (NAMES, {"one": ["a", "b", "c", "d"], "two": ["e", "f"]}, None, "every marker in a group"),
        (NAMES, {"one": ["a", "b", "c", "d", "e"], "two": ["f", "g"]}, {"two": "three"}, "keys among|one of"),
    ],
)
def test_bad_groups_refused(names, groups, parents, match):
    with pytest.raises(MarkerSetError, match=match):
        markerset_from_positions(names, groups, POS, parents=parents)


def test_small_group_with_parent_allowed():
    ms = markerset_from_positions(NAMES, {"one": ["a", "b", "c", "d", "e"], "two": ["f", "g"]}, POS,
                                  parents={"two": "one"})
    assert ms.group_parents == (None, "one")
    assert ms.parent_index("two") == 0


def _direct(**over):
    ms = markerset_from_positions(NAMES, GROUPS, POS)
    fields = dict(names=ms.names, group_names=ms.group_names, group_parents=ms.group_parents,
                  marker_group=ms.marker_group, positions=ms.positions, distance_mean=ms.distance_mean,
                  distance_std=ms.distance_std, distance_min=ms.distance_min, distance_max=ms.distance_max)
    fields.update(over)
    return MarkerSet(**fields)


def test_direct_construction_validation():
    _direct()
    with pytest.raises(MarkerSetError, match=r"marker_group: expected group indices in 0\.\.1, got 5"):
        _direct(marker_group=np.array([0, 0, 0, 0, 1, 1, 5]))
    with pytest.raises(MarkerSetError, match=r"positions: expected shape \(7, 3\), got shape \(7, 2\)"):
        _direct(positions=np.zeros((7, 2)))
    bad = np.array(_direct().distance_mean)
    bad[0, 1] += 5
    with pytest.raises(MarkerSetError, match="symmetric"):
        _direct(distance_mean=bad)
    nan_in = np.array(_direct().distance_mean)
    nan_in[0, 1] = nan_in[1, 0] = np.nan
    with pytest.raises(MarkerSetError, match="finite value within a group"):
        _direct(distance_mean=nan_in)
    pos = np.array(POS)
    pos[0] = np.nan
    with pytest.raises(MarkerSetError, match="finite values for a group of 3 or more"):
        _direct(positions=pos)
    lo = np.array(_direct().distance_min)
    lo[0, 1] = lo[1, 0] = lo[0, 1] + 10
    with pytest.raises(MarkerSetError, match="distance_min <= distance_mean <= distance_max"):
        _direct(distance_min=lo)
    with pytest.raises(MarkerSetError, match="a tree"):
        _direct(group_parents=("two", "one"))


def _random_shape(rng, n):
    return rng.uniform(-100, 100, (n, 3))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_fit_recovers_rigid_shape(seed):
    """Noise-free rigid motions with dropout: distances exact, spread zero, positions congruent."""
    rng = np.random.default_rng(seed)
    shape = np.concatenate([_random_shape(rng, 4), _random_shape(rng, 3) + 400])
    t = 30
    rots = Rotation.random(t, random_state=rng.integers(1 << 31))
    traj = np.stack([rots[i].apply(shape) + rng.normal(0, 500, 3) for i in range(t)])
    traj[rng.random((t, 7)) < 0.2] = np.nan
    traj[:3] = np.stack([rots[i].apply(shape) for i in range(3)])  # every marker seen somewhere together
    ms = markerset_from_trajectories(traj, NAMES, GROUPS)
    true = _pairwise(shape)
    np.testing.assert_allclose(ms.distance_mean, true, atol=1e-6)
    np.testing.assert_allclose(ms.distance_std, 0, atol=1e-4)
    np.testing.assert_allclose(ms.distance_min, true, atol=1e-6)
    np.testing.assert_allclose(_pairwise(ms.positions[:4]), true[:4, :4], atol=1e-6)
    np.testing.assert_allclose(_pairwise(ms.positions[4:]), true[4:, 4:], atol=1e-6)
    # the fitted frame is the centroid frame
    np.testing.assert_allclose(ms.positions[:4].mean(axis=0), 0, atol=1e-6)


def _naive_stats(traj):
    t, m, _ = traj.shape
    out = np.full((4, m, m), np.nan)
    for i in range(m):
        for j in range(m):
            d = [np.linalg.norm(traj[f, i] - traj[f, j]) for f in range(t)
                 if np.all(np.isfinite(traj[f, i])) and np.all(np.isfinite(traj[f, j]))]
            if d:
                out[:, i, j] = np.mean(d), np.std(d), np.min(d), np.max(d)
    return out


def test_fit_statistics_match_naive_loop():
    rng = np.random.default_rng(3)
    shape = np.concatenate([_random_shape(rng, 4), _random_shape(rng, 3) + 300])
    traj = shape + rng.normal(0, 3, (40, 7, 3))
    traj[rng.random((40, 7)) < 0.3] = np.nan
    traj[0] = shape
    ms = markerset_from_trajectories(traj, NAMES, GROUPS, chunk_frames=7)
    naive = _naive_stats(traj)
    for k, f in enumerate(("distance_mean", "distance_std", "distance_min", "distance_max")):
        np.testing.assert_allclose(getattr(ms, f), naive[k], atol=1e-6, err_msg=f)


def test_fit_two_marker_child_group():
    rng = np.random.default_rng(4)
    traj = POS + rng.normal(0, 1, (20, 7, 3))
    ms = markerset_from_trajectories(traj, NAMES, {"one": NAMES[:5], "two": NAMES[5:]}, parents={"two": "one"})
    assert np.all(np.isnan(ms.positions[5:]))
    assert np.all(np.isfinite(ms.distance_mean))  # cross-group pairs were seen


def test_fit_errors():
    with pytest.raises(MarkerSetError, match=r"trajectories: expected shape \(T, 7, 3\)"):
        markerset_from_trajectories(np.zeros((5, 6, 3)), NAMES, GROUPS)
    traj = np.tile(POS, (5, 1, 1))
    traj[:, 0] = np.nan
    with pytest.raises(MarkerSetError, match=r"never for \['a'\]"):
        markerset_from_trajectories(traj, NAMES, GROUPS)


def test_concatenate():
    ms = markerset_from_positions(NAMES, GROUPS, POS, parents=None)
    child = markerset_from_positions(NAMES, {"one": NAMES[:5], "two": NAMES[5:]}, POS, parents={"two": "one"})
    both = concatenate_markersets([ms, child], ["p_", "q_"])
    assert both.n_markers == 14
    assert both.group_names == ("p_one", "p_two", "q_one", "q_two")
    assert both.group_parents == (None, None, None, "q_one")
    assert both.marker_group.tolist() == [0, 0, 0, 0, 1, 1, 1, 2, 2, 2, 2, 2, 3, 3]
    assert np.all(np.isnan(both.distance_mean[:7, 7:]))
    np.testing.assert_array_equal(both.distance_mean[7:, 7:], child.distance_mean)
    with pytest.raises(MarkerSetError, match="2 prefixes"):
        concatenate_markersets([ms, ms], ["x_"])
    with pytest.raises(MarkerSetError, match="unique marker names"):
        concatenate_markersets([ms, ms], ["", ""])


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_rigid_align_recovers_motion(seed):
    rng = np.random.default_rng(seed)
    src = rng.normal(size=(6, 3)) * 100
    rot = Rotation.random(random_state=seed).as_matrix()
    t = rng.normal(size=3) * 300
    r, tt = rigid_align(src, src @ rot.T + t)
    np.testing.assert_allclose(r, rot, atol=1e-8)
    np.testing.assert_allclose(tt, t, atol=1e-6)
