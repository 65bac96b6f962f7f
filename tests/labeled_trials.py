"""A small synthetic labeled trial for the labeler's file and CLI tests (shared by several test files).

Three rigid asymmetric groups stacked along Z, moving smoothly, plus one label in no group.
"""
import numpy as np

from labeler.trials import Trial

GROUPS = {
    "groups": {
        "low": ["L1", "L2", "L3", "L4"],
        "mid": {"markers": ["M1", "M2", "M3", "M4", "M5"], "parent": "low"},
        "top": {"markers": ["T1", "T2", "T3", "T4"], "parent": "mid"},
    }
}


def synthetic_trial(t=90, seed=0):
    """Three rigid asymmetric groups stacked along Z (a 'person' 1.6 m tall), moving smoothly, plus one stray label."""
    rng = np.random.default_rng(seed)
    names = []
    centres = {"low": 150.0, "mid": 900.0, "top": 1600.0}
    shapes = {g: rng.uniform(-90, 90, size=(len(v if isinstance(v, list) else v["markers"]), 3)) * [1.0, 0.7, 1.3]
              for g, v in GROUPS["groups"].items()}
    frames = np.empty((t, 14, 3))
    for f in range(t):
        cols = []
        drift = np.array([3.0 * f, 1.0 * f, 0.0])
        for g, shape in shapes.items():
            a = 0.02 * f + len(cols)
            rot = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
            cols.append(shape @ rot.T + [0, 0, centres[g]] + drift)
        cols.append(np.array([[400.0, 300.0, 50.0 + f]]))  # a label in no group: a ghost to leave unlabeled
        frames[f] = np.concatenate(cols)
    for v in GROUPS["groups"].values():
        names += v if isinstance(v, list) else v["markers"]
    names.append("STRAY")
    return Trial(tuple(names), frames, 100.0, "synthetic")
