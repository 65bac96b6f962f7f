"""Tests of labeler.observations, the one observation model, and of labeler.evaluate.corrupt_points on it.

The laws: the stationary share of dropped samples is the dropout rate (with the variance of a
two-state Markov chain), bursts are geometric with the marker's mean length, ghost counts are
Poisson with the asked mean (mean and variance), and the near/stray split is binomial.
"""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from labeler.cameras import SimulationError
from labeler.evaluate import EvaluationError, corrupt_points
from labeler.observations import (
    burst_dropout,
    ghost_counts,
    ghosts_in_boxes,
    ghosts_stray,
    observation_streams,
    observe,
)


def _chain_variance_factor(rate: float, mean_burst: float) -> float:
    """(1 + lambda) / (1 - lambda): the variance inflation of a two-state chain's mean over its frames."""
    p_end = 1.0 / mean_burst
    p_start = rate / (1.0 - rate) * p_end
    if p_start > 1:
        p_start, p_end = 1.0, (1.0 - rate) / rate
    lam = 1.0 - p_start - p_end
    return (1.0 + lam) / (1.0 - lam)


def _runs(column: np.ndarray) -> np.ndarray:
    """Lengths of the complete runs of True (not touching either end)."""
    edges = np.diff(np.r_[0, column.astype(int), 0])
    start, stop = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    inner = (start > 0) & (stop < len(column))
    return (stop - start)[inner]


@settings(max_examples=40, deadline=None)
@given(rate=st.floats(0.02, 0.9), low=st.floats(1.0, 20.0), width=st.floats(0.0, 10.0),
       seed=st.integers(0, 2**31 - 1))
def test_dropout_share_is_the_rate(rate, low, width, seed):
    t, m = 3000, 8
    drop = burst_dropout(t, m, rate, (low, low + width), rng=seed)
    # each marker's chain: variance rate (1 - rate) / T times the inflation of its correlation (largest
    # for the longest bursts); markers independent
    sigma = np.sqrt(rate * (1 - rate) * _chain_variance_factor(rate, low + width) / (t * m))
    assert abs(drop.mean() - rate) <= 5 * sigma + 1e-9


@settings(max_examples=25, deadline=None)
@given(mean_burst=st.floats(1.5, 25.0), rate=st.floats(0.02, 0.3), seed=st.integers(0, 2**31 - 1))
def test_bursts_are_geometric_with_the_mean_length(mean_burst, rate, seed):
    drop = burst_dropout(20000, 4, rate, (mean_burst, mean_burst), rng=seed)
    runs = np.concatenate([_runs(drop[:, j]) for j in range(drop.shape[1])])
    p = 1.0 / mean_burst
    if rate / (1 - rate) * p > 1:  # lengthened bursts: another law, tested by the share above
        return
    assert len(runs) > 30
    # geometric on 1, 2, ...: mean 1 / p, variance (1 - p) / p^2; P(L = 1) = p
    assert abs(runs.mean() - mean_burst) <= 5 * np.sqrt((1 - p) / p**2 / len(runs)) + 1e-9
    assert abs(np.mean(runs == 1) - p) <= 5 * np.sqrt(p * (1 - p) / len(runs)) + 1e-9


def test_each_markers_mean_burst_lies_in_the_range():
    drop = burst_dropout(60000, 6, 0.1, (3, 15), rng=3)
    means = [_runs(drop[:, j]).mean() for j in range(6)]
    assert all(2.5 < b < 16 for b in means)
    assert max(means) - min(means) > 2  # drawn per marker, not one length for all


def test_dropout_extremes_and_errors():
    assert not burst_dropout(50, 3, 0.0, rng=0).any()
    assert burst_dropout(50, 3, 1.0, rng=0).all()
    assert burst_dropout(0, 3, 0.5, rng=0).shape == (0, 3)
    with pytest.raises(SimulationError, match=r"burst_frames: expected \(low, high\) mean burst lengths"):
        burst_dropout(10, 2, 0.1, (5, 2), rng=0)
    with pytest.raises(SimulationError, match=r"dropout: expected a finite number in \[0.0, 1.0\], got 1.5"):
        burst_dropout(10, 2, 1.5, rng=0)


@settings(max_examples=30, deadline=None)
@given(mean=st.floats(0.1, 20.0), share=st.floats(0.0, 1.0), seed=st.integers(0, 2**31 - 1))
def test_ghost_counts_are_poisson_and_the_split_binomial(mean, share, seed):
    t = 4000
    count, inside = ghost_counts(t, mean, share, rng=seed)
    assert count.dtype == np.int64 and np.all((0 <= inside) & (inside <= count))
    assert abs(count.mean() - mean) <= 5 * np.sqrt(mean / t)
    # sample variance of a Poisson law: variance mean, and Var(s^2) = (mean + 2 mean^2) / T
    assert abs(count.var(ddof=1) - mean) <= 5 * np.sqrt((mean + 2 * mean**2) / t)
    n = int(count.sum())
    assert abs(inside.sum() - share * n) <= 5 * np.sqrt(n * share * (1 - share)) + 1e-9


def test_no_ghosts_and_bad_counts():
    count, inside = ghost_counts(10, 0.0, rng=0)
    assert not count.any() and not inside.any()
    with pytest.raises(SimulationError, match="ghosts: expected a finite number"):
        ghost_counts(10, -1.0, rng=0)


def test_stray_ghosts_in_the_volume_and_on_the_floor():
    g = ghosts_stray([-100, -200], [100, 200], 4000, rng=0)
    assert np.all((g[:, 0] >= -100) & (g[:, 0] <= 100) & (g[:, 1] >= -200) & (g[:, 1] <= 200))
    assert np.all((g[:, 2] >= 0) & (g[:, 2] <= 2500))
    floor = g[:, 2] <= 20
    assert 0.45 < floor.mean() < 0.56  # half on the floor band (and a few of the volume's)


def test_ghosts_in_boxes_stay_in_their_frames_box():
    x = np.full((3, 4, 3), np.nan)
    x[0, :2] = [[0, 0, 0], [10, 20, 30]]
    x[1, :3] = [[100, 100, 100], [110, 100, 100], [100, 130, 150]]
    frame = np.repeat([0, 1, 2], 200)
    g = ghosts_in_boxes(x, frame, rng=0)
    assert np.all((g[:200] >= 0) & (g[:200] <= [10, 20, 30]))
    assert np.all((g[200:400] >= 100) & (g[200:400] <= [110, 130, 150]))
    assert np.all((g[400:] >= 0) & (g[400:] <= [110, 130, 150]))  # no points: the whole trial's box


def test_observe_delivers_the_visible_markers_and_the_ghosts():
    x = np.zeros((400, 5, 3)) + np.arange(5)[:, None] * 100.0
    x[10:20, 2] = np.nan  # a gap: never delivered
    obs = observe(x, dropout=0.3, ghosts=2.0, noise_mm=0.0, rng=4)
    assert not obs.visible[10:20, 2].any()
    assert np.array_equal(((obs.true_labels >= 0) & obs.point_mask).sum(axis=1), obs.visible.sum(axis=1))
    streams = observation_streams(4)
    drop = burst_dropout(400, 5, 0.3, rng=streams.dropout)
    assert np.array_equal(obs.visible, ~drop & np.all(np.isfinite(x), axis=2))
    count, _ = ghost_counts(400, 2.0, rng=streams.ghosts)
    assert np.array_equal(((obs.true_labels < 0) & obs.point_mask).sum(axis=1), count)
    t, k = np.nonzero(obs.true_labels >= 0)
    np.testing.assert_array_equal(obs.points[t, k], x[t, obs.true_labels[t, k]])


def test_observe_errors():
    with pytest.raises(SimulationError, match=r"true_positions: expected shape \(T, M, 3\), got shape \(4, 3\)"):
        observe(np.zeros((4, 3)))
    with pytest.raises(SimulationError, match=r"occluded: expected shape \(2, 3\), got shape \(3,\)"):
        observe(np.zeros((2, 3, 3)), occluded=np.zeros(3, bool))
    with pytest.raises(SimulationError, match="rng: expected a numpy Generator, an int seed or None, got str"):
        observe(np.zeros((2, 3, 3)), rng="0")


# --------------------------------------------------------------------------- corrupt_points (labeler evaluate)

def test_corrupt_points_rates_ghosts_and_shuffle():
    rng = np.random.default_rng(0)
    t, n = 4000, 10
    pts = rng.uniform(0, 1000, size=(t, n, 3))
    truth = np.array(list(range(9)) + [-1])
    obs = corrupt_points(pts, truth, dropout=0.2, ghosts=3, noise_mm=0.0, rng=5)
    kept_markers = ((obs.true_labels >= 0) & obs.point_mask).sum()
    assert kept_markers / (t * 9) == pytest.approx(0.8, abs=0.02)
    # the column of no marker never drops; ghosts: Poisson of mean 3 per frame
    others = ((obs.true_labels < 0) & obs.point_mask).sum(axis=1) - 1
    assert others.min() >= 0 and abs(others.mean() - 3) < 5 * np.sqrt(3 / t)
    assert abs(others.var() - 3) < 5 * np.sqrt((3 + 18) / t)
    # the dropout is the model's: the same mask as burst_dropout on the dropout stream
    drop = burst_dropout(t, 9, 0.2, rng=observation_streams(5).dropout)
    assert np.array_equal(obs.visible, ~drop)
    # bursts: drops come in runs (mean length 3..15 frames), not single frames
    assert _runs(~obs.visible[:, 0]).mean() > 2.5
    # the marker points are the same points, shuffled
    f = 7
    for k in np.flatnonzero(obs.point_mask[f] & (obs.true_labels[f] >= 0)):
        np.testing.assert_array_equal(obs.points[f, k], pts[f, obs.true_labels[f, k]])
    assert not all(np.array_equal(obs.true_labels[f][obs.point_mask[f]][:9], np.arange(9)) for f in range(20))
    # same seed, same result
    again = corrupt_points(pts, truth, dropout=0.2, ghosts=3, rng=5)
    np.testing.assert_array_equal(again.true_labels, obs.true_labels)


def test_corrupt_points_ghosts_near_the_body_and_noise():
    pts = np.zeros((200, 5, 3)) + np.array([[0, 0, 0], [100, 0, 0], [0, 100, 0], [0, 0, 1000], [50, 50, 500]])
    obs = corrupt_points(pts, np.arange(5), ghosts=5, noise_mm=2.0, ghosts_inside_fraction=1.0, rng=1)
    g = obs.points[(obs.true_labels < 0) & obs.point_mask]
    assert len(g) > 800 and g.min() >= -10 and g[:, 2].max() <= 1010 and g[:, 0].max() <= 110
    m = obs.points[(obs.true_labels == 3) & obs.point_mask]
    assert np.std(m - [0, 0, 1000]) == pytest.approx(2.0, rel=0.15)
    stray = corrupt_points(pts, np.arange(5), ghosts=5, ghosts_inside_fraction=0.0, rng=1)
    g = stray.points[(stray.true_labels < 0) & stray.point_mask]
    assert g[:, 0].min() < -500 and g[:, 0].max() > 600 and np.mean(g[:, 2] <= 20) > 0.4


def test_corrupt_points_errors():
    with pytest.raises(EvaluationError, match=r"truth: expected shape \(3,\), got \(2,\)"):
        corrupt_points(np.zeros((2, 3, 3)), np.zeros(2, int))
    with pytest.raises(EvaluationError, match=r"ghosts: expected a non-negative number, got -1"):
        corrupt_points(np.zeros((2, 3, 3)), np.arange(3), ghosts=-1)
    with pytest.raises(EvaluationError, match=r"truth: expected each marker index once, got \[0, 0, 1\]"):
        corrupt_points(np.zeros((2, 3, 3)), np.array([0, 0, 1]))
