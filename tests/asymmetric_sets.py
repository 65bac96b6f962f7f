"""Random asymmetric marker sets for the labeler's tests (shared by several test files).

``random_set`` draws groups that obey the seed paper's rules: markers spaced,
no near-isosceles or near-congruent triangles (within a group and across
groups), no flat group, no 4 markers matching themselves under a permutation.
"""
from itertools import combinations, permutations

import numpy as np
from scipy.spatial.transform import Rotation

from labeler.markerset import markerset_from_positions


def _sorted_triangles(p):
    d = np.linalg.norm(p[:, None] - p[None], axis=2)
    return np.array([np.sort([d[a, b], d[a, c], d[b, c]]) for a, b, c in combinations(range(len(p)), 3)])


def asymmetric(p, placed, gap=10.0):
    """The paper's rules: spaced, no near-isosceles/congruent triangles, not flat, no self-symmetric 4 markers."""
    n = len(p)
    d = np.linalg.norm(p[:, None] - p[None], axis=2)
    if np.min(d[np.triu_indices(n, 1)]) < 40:
        return False
    tris = _sorted_triangles(p)
    if np.min(np.diff(tris, axis=1)) < gap:
        return False
    for t1, t2 in combinations(tris, 2):
        if np.max(np.abs(t1 - t2)) < gap:
            return False
    for a, b, c in combinations(range(n), 3):
        nrm = np.cross(p[b] - p[a], p[c] - p[a])
        nrm /= np.linalg.norm(nrm)
        rest = [k for k in range(n) if k not in (a, b, c)]
        if rest and np.min(np.abs((p[rest] - p[a]) @ nrm)) < 15:
            return False
    for sub in combinations(range(n), 4):
        ds = d[np.ix_(sub, sub)]
        for perm in permutations(range(4)):
            if perm != (0, 1, 2, 3) and np.max(np.abs(ds - ds[np.ix_(perm, perm)])) < gap:
                return False
    if placed:
        theirs = np.concatenate([_sorted_triangles(q) for q in placed])
        if np.any(np.abs(tris[:, None] - theirs[None]).max(axis=2) < gap):
            return False
    return True


def random_set(rng, sizes=(4, 5, 4), extent=150.0, spread_mm=1.0):
    """Random asymmetric marker set; returns (MarkerSet, group centres (G, 3) mm)."""
    names, groups, pos, placed = [], {}, [], []
    for g, n in enumerate(sizes):
        for _ in range(20000):
            p = rng.uniform(-extent, extent, (n, 3))
            if asymmetric(p, placed):
                break
        else:  # pragma: no cover - the generator is generous
            raise RuntimeError("no asymmetric group found")
        placed.append(p)
        mem = [f"g{g}m{i}" for i in range(n)]
        names += mem
        groups[f"g{g}"] = mem
        pos.append(p)
    ms = markerset_from_positions(names, groups, np.concatenate(pos), spread_mm=spread_mm)
    centres = np.array([[500.0 * g, 0, 1000] for g in range(len(sizes))])
    return ms, centres


def smooth_motion(ms, centres, rng, n_frames):
    """Every group of ``ms`` turning and drifting smoothly about its centre: true positions (T, M, 3), mm.

    Per group, from ``rng``: a random start rotation, 0.01-0.03 rad per frame about a random
    axis and a drift of up to 3 mm per frame along each axis.
    """
    out = np.zeros((n_frames, ms.n_markers, 3))
    for g in range(ms.n_groups):
        mem = ms.group_members(g)
        rot0 = Rotation.random(random_state=rng.integers(1 << 31))
        axis = rng.normal(size=3)
        axis *= rng.uniform(0.01, 0.03) / np.linalg.norm(axis)
        drift = rng.uniform(-3, 3, 3)
        for i in range(n_frames):
            out[i, mem] = (Rotation.from_rotvec(axis * i) * rot0).apply(ms.positions[mem]) + centres[g] + drift * i
    return out
