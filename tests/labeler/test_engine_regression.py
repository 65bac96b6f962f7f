"""The labels of a small fixed trial, pinned: the engine's rewrites must give the same answers.

The trial is generated here, deterministically: an articulated two-legged
chain (pelvis, thighs, shanks, feet, a 2-marker toe group on each foot; the
right leg the mirror image of the left), fitted from clean frames with
:func:`labeler.markerset.markerset_from_trajectories` (so the cross-group
ranges and the joints are learned and every step of the search runs), then
labeled with noise, dropout, ghosts and shuffled points. The expected labels
and statuses in ``data/engine_regression.npz`` were produced by the labeler
as it stood before the engine rewrite (issue 11); regenerate them only for a
deliberate change of answers::

    PYTHONPATH=$PWD python tests/labeler/test_engine_regression.py --write
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from labeler.markerset import markerset_from_trajectories
from labeler.search import Labeler

DATA = Path(__file__).parent / "data" / "engine_regression.npz"

# group: (parent, joint centre in the parent's rest frame, number of markers, extent mm)
CHAIN = {
    "pelvis": (None, None, 5, 140.0),
    "thigh_l": ("pelvis", (90.0, 0, -60), 4, 120.0),
    "shank_l": ("thigh_l", (110.0, 0, -480), 4, 100.0),
    "foot_l": ("shank_l", (110.0, 0, -900), 3, 70.0),
    "toe_l": ("foot_l", (110.0, -120, -950), 2, 30.0),
}


def _rest_chain(rng):
    """Rest positions per group (left leg random, right leg its mirror image in x) and joint centres."""
    centres = {"pelvis": np.array([0.0, 0, 0])}
    for g, (parent, joint, _, _) in CHAIN.items():
        if parent is not None:
            centres[g] = np.array(joint) + [0.0, 0, -120 if g != "toe_l" else -10]
    pos, joints = {}, {}
    for g, (parent, joint, n, extent) in CHAIN.items():
        while True:
            p = rng.uniform(-extent, extent, (n, 3)) * [1.0, 1.0, 1.5 if n > 3 else 1.0]
            d = np.linalg.norm(p[:, None] - p[None], axis=2)[np.triu_indices(n, 1)]
            if d.min() > 35.0:
                break
        pos[g] = p + centres[g]
        if parent is not None:
            joints[g] = (parent, np.array(joint))
    for g in list(CHAIN)[1:]:
        r = g[:-2] + "_r"
        pos[r] = pos[g] * [-1.0, 1, 1]
        parent, joint = joints[g]
        joints[r] = (parent if parent == "pelvis" else parent[:-2] + "_r", joint * [-1.0, 1, 1])
    return pos, joints


def _pose(pos, joints, phase, rng):
    """World positions per group: each joint flexed by a smooth function of the phase, the pelvis moving."""
    world = {}
    rot = {}
    order = ["pelvis"] + [g for g in pos if g != "pelvis"]
    order.sort(key=lambda g: ["pelvis", "thigh", "shank", "foot", "toe"].index(g.split("_")[0]))
    for g in order:
        if g == "pelvis":
            r = Rotation.from_euler("zx", [0.6 * phase, 0.05 * np.sin(phase)])
            t = np.array([800.0 * np.cos(0.3 * phase), 800.0 * np.sin(0.3 * phase), 1000.0])
            rot[g] = (r, t)
        else:
            parent, joint = joints[g]
            side = 1.0 if g.endswith("_l") else -1.0
            depth = ["thigh", "shank", "foot", "toe"].index(g.split("_")[0])
            local = Rotation.from_euler("xy", [0.5 * np.sin(phase + side + depth), 0.15 * np.cos(1.3 * phase + depth)])
            pr, pt = rot[parent]
            # rotate about the joint centre (rest frame), composed with the parent's motion
            r = pr * local
            t = pr.apply(joint - local.apply(joint)) + pt
            rot[g] = (r, t)
        r, t = rot[g]
        world[g] = r.apply(pos[g]) + t
    return world


def fixed_trial():
    """(markerset, test frames (T, K, 3) with NaN rows, truth (T, K) marker index, -1 ghost, -2 empty)."""
    rng = np.random.default_rng(20261216)
    pos, joints = _rest_chain(rng)
    groups = {g: [f"{g}{i}" for i in range(len(p))] for g, p in pos.items()}
    names = [n for g in groups for n in groups[g]]
    parents = {g: joints[g][0] for g in joints}

    def frame(phase):
        w = _pose(pos, joints, phase, rng)
        return np.concatenate([w[g] for g in groups])

    fit = np.array([frame(0.05 * i) + rng.normal(0, 0.7, (len(names), 3)) for i in range(160)])
    ms = markerset_from_trajectories(fit, names, groups, parents=parents)
    n_frames, m, n_ghosts = 120, len(names), 4
    k = m + n_ghosts
    points = np.full((n_frames, k, 3), np.nan)
    truth = np.full((n_frames, k), -2, dtype=np.int64)
    hidden = np.zeros(m, dtype=int)
    for f in range(n_frames):
        x = frame(2.0 + 0.05 * f) + rng.normal(0, 1.0, (m, 3))
        # burst dropout: a marker hidden goes on hidden for a few frames
        hidden = np.where(hidden > 0, hidden - 1, np.where(rng.random(m) < 0.06, rng.integers(1, 6, m), 0))
        seen = hidden == 0
        centre = np.nanmean(x, axis=0)
        ghosts = centre + rng.uniform([-400, -400, -1000], [400, 400, 300], (n_ghosts, 3))
        pts = np.concatenate([x[seen], ghosts])
        lab = np.concatenate([np.flatnonzero(seen), np.full(n_ghosts, -1)])
        perm = rng.permutation(len(pts))
        points[f, : len(pts)] = pts[perm]
        truth[f, : len(pts)] = lab[perm]
    return ms, points, truth


def label_all():
    """The three answers pinned: frame-independent, trial (trajectories), tracking."""
    ms, points, truth = fixed_trial()
    lab = Labeler(ms)
    frames = [lab.label_frame(p) for p in points]
    trial = Labeler(ms).label_trial(points)
    tracked = Labeler(ms, tracking=True).label_trial(points, trajectories=False)
    return {
        "frame_labels": np.array([r.labels for r in frames]),
        "frame_status": np.array([r.status for r in frames]),
        "frame_confidence": np.array([r.confidence for r in frames]),
        "trial_labels": trial.labels,
        "trial_status": trial.status,
        "tracking_labels": tracked.labels,
        "tracking_status": tracked.status,
        "truth": truth,
    }


def test_fixed_trial_labels_are_pinned():
    expected = np.load(DATA)
    got = label_all()
    np.testing.assert_array_equal(got["truth"], expected["truth"])  # the trial itself did not change
    for key in ("frame_labels", "frame_status", "trial_labels", "trial_status", "tracking_labels",
                "tracking_status"):
        np.testing.assert_array_equal(got[key], expected[key], err_msg=key)
    np.testing.assert_allclose(got["frame_confidence"], expected["frame_confidence"], atol=1e-9)


def test_fixed_trial_is_a_real_test():
    """The pinned trial exercises the hard cases: ghosts, ambiguity or estimates, and mostly right labels."""
    expected = np.load(DATA)
    truth, lab = expected["truth"], expected["frame_labels"]
    marker = truth >= 0
    assert np.mean(lab[marker] == truth[marker]) > 0.8
    assert np.any(expected["frame_status"] == 1)  # estimated markers
    assert np.all(lab[truth == -1] == -1) or np.mean(lab[truth == -1] == -1) > 0.9


if __name__ == "__main__" and "--write" in sys.argv:
    out = label_all()
    DATA.parent.mkdir(exist_ok=True)
    np.savez_compressed(DATA, **out)
    m = out["truth"] >= 0
    for key in ("frame_labels", "trial_labels", "tracking_labels"):
        print(key, "accuracy on markers", round(float(np.mean(out[key][m] == out["truth"][m])), 4))
    for key in ("frame_status", "trial_status"):
        print(key, np.bincount(out[key].ravel(), minlength=4))
