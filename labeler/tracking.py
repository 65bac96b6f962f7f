"""Tracking mode of the labeler: predict from the previous frame, verify by distances.

Each marker observed in the previous frame takes the nearest point of the new
frame within a gate (a point claimed by two markers goes to neither). A rigid
group is accepted when at least 3 of its markers are matched, every pair of
them keeps its learned distance within tolerance, and a proper rigid motion of
the group's model fits them within the confirmation gate (so a mirror image
is refused). Its unmatched markers are then looked for at the fitted pose.
Every group that fails goes back to the full search, so a bad frame (or a bad
previous answer) costs one full search, never a wrong streak.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.distance import cdist

from labeler.distances import FrameTable
from labeler.rigid import rigid_align
from labeler.tables import SearchTables

__all__ = ["track_groups"]


def track_groups(tables: SearchTables, positions: np.ndarray, tracking_gate_mm: float, table: FrameTable,
                 previous: np.ndarray) -> dict:
    """Rigid groups verified from the previous frame's positions.

    Parameters
    ----------
    tables : SearchTables
        The labeler's frozen tables (tolerances, gates, groups).
    positions : (M, 3) float64, mm
        The marker set's model positions.
    tracking_gate_mm : float
        Largest motion of a marker between frames.
    table : FrameTable
        The new frame.
    previous : (M, 3) float64, mm
        Positions of the markers observed in the previous frame (NaN otherwise).

    Returns
    -------
    dict of int -> (assignment tuple (S,), n_confirmed, penalty)
        Verified groups; the assignment gives a point index (into the frame
        table) per group slot, -1 where not observed.
    """
    out: dict = {}
    seen = np.flatnonzero(np.all(np.isfinite(previous), axis=1))
    if len(seen) < 3 or len(table.x) < 3:
        return out
    dist = cdist(previous[seen], table.x)
    nearest = np.argmin(dist, axis=1)
    ok = dist[np.arange(len(seen)), nearest] <= tracking_gate_mm
    claim = np.bincount(nearest[ok], minlength=len(table.x))
    ok &= claim[nearest] == 1
    match = np.full(tables.n_markers, -1, dtype=np.int64)
    match[seen[ok]] = nearest[ok]
    used = np.zeros(len(table.x), dtype=bool)
    tol, mean, d = tables.tol, tables.mean, table.d
    for g in tables.rigid:
        g = int(g)
        mem = tables.members[g]
        pts = match[mem]
        have = pts >= 0
        if have.sum() < 3:
            continue
        mk, pk = mem[have], pts[have]
        if used[pk].any():
            continue
        err = np.abs(d[pk[:, None], pk] - mean[mk[:, None], mk]) / tol[mk[:, None], mk]
        if np.any(err > 1.0):
            continue
        model = positions[mem]
        r, t = rigid_align(model[have], table.x[pk])
        fitted = model @ r.T + t
        if np.any(np.linalg.norm(fitted[have] - table.x[pk], axis=1) > tables.gate_pos[g]):
            continue
        assign = np.full(tables.slots, -1, dtype=np.int64)
        assign[tables.slot[mk]] = pk
        used[pk] = True
        # unmatched markers at the fitted pose
        for s in np.flatnonzero(~have):
            off = np.linalg.norm(table.x - fitted[s], axis=1)
            off[used] = np.inf
            p = int(np.argmin(off))
            if off[p] <= tables.gate_pos[g] and np.all(
                np.abs(d[p, pk] - mean[mem[s], mk]) <= tol[mem[s], mk]
            ):
                assign[s] = p
                used[p] = True
        n = int((assign >= 0).sum())
        pen = float(np.mean(err**2))
        out[g] = (tuple(int(p) for p in assign), n, pen)
    return out
