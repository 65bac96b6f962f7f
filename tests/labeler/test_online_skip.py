"""The causal labeler skips the per-frame search where every group is tracked and confirmed (labeler.streaming)."""
import numpy as np

from labeler.online import OnlineLabeler, label_trial_online
from labeler.search import Labeler

from asymmetric_sets import random_set, smooth_motion


def _trial(seed, n_frames):
    """Every group of a random asymmetric set turning and drifting smoothly, all markers seen, shuffled:
    the set, true positions (T, M, 3), points (T, M, 3) and their true labels (T, M)."""
    rng = np.random.default_rng(seed)
    ms, centres = random_set(np.random.default_rng(seed % 3))
    truth = smooth_motion(ms, centres, rng, n_frames)
    lab = np.stack([rng.permutation(ms.n_markers) for _ in range(n_frames)])
    pts = np.take_along_axis(truth, lab[..., None], axis=1)
    return ms, truth, pts, lab


def _wrong(pred, lab):
    return (pred >= 0) & (pred != lab)


class _CountingLabeler(Labeler):
    """A Labeler that counts its per-frame searches."""

    calls = 0

    def label_frame(self, points):
        type(self).calls += 1
        return super().label_frame(points)


def test_a_clean_tracked_trial_skips_the_search_on_most_frames_and_labels_as_well():
    ms, _, pts, lab = _trial(1, 80)
    _CountingLabeler.calls = 0
    skipping = label_trial_online(_CountingLabeler(ms), pts)
    calls = _CountingLabeler.calls
    always = label_trial_online(Labeler(ms), pts, skip_search=0)
    assert calls <= 0.5 * len(pts)  # every group fitted on all its markers: 10 frames skipped in 11
    np.testing.assert_array_equal(skipping.labels, always.labels)
    assert not _wrong(skipping.labels, lab).any()


def test_the_search_runs_again_at_least_every_skip_search_plus_one_frames():
    ms, _, pts, _ = _trial(1, 60)
    online = OnlineLabeler(ms, skip_search=3)
    searched = []
    for f in pts:
        online.push(f)
        searched.append(online._stream.last_searched)
    runs = np.diff(np.flatnonzero(searched))
    assert searched[0] and runs.max() <= 4
    assert not all(searched)


def test_a_given_search_answer_is_not_used_on_a_skipped_frame():
    ms, _, pts, _ = _trial(1, 40)
    lab = Labeler(ms)
    own = lab.label_trial(pts, trajectories=False)
    own.elapsed_ms[:] = 1000.0  # a given search's time counts only where it was used
    res = label_trial_online(lab, pts, search=own)
    skipped = res.elapsed_ms < 1000.0
    assert skipped.any() and not skipped[0]
    np.testing.assert_array_equal(res.labels, label_trial_online(lab, pts).labels)


def test_a_group_that_shows_one_marker_brings_the_search_back_within_skip_age_frames():
    ms, truth, pts, lab = _trial(2, 60)
    online = OnlineLabeler(ms, skip_age=2)
    for f in pts[:30]:
        online.push(f)
    g0 = ms.group_members(0)
    keep = np.flatnonzero(~np.isin(np.arange(ms.n_markers), g0[:-1]))  # group 0 shows one marker only
    searched = []
    for i in range(30, 36):
        r = online.push(truth[i, keep])
        searched.append(online._stream.last_searched)
        assert not _wrong(r.labels, keep).any()
    assert any(searched[:4])  # its pose, no longer fitted to 3 markers, is not confirmed after skip_age frames
